//! `firmware_sim`: the software PSoC emulator and the rig's physical model.
//!
//! - [`firmware`]: the PSoC firmware (protocol v1 state machine) over a small HAL,
//!   and the HAL emulated on the plant;
//! - [`plant`]: the physics of the rig (docs/hardware.md);
//! - [`device`]: firmware + emulated HAL + plant, stepped in plant time;
//! - [`serve`]: the PSoC link on a pty or TCP, stream faults, the real-time runner;
//! - [`virtual_rig`]: lockstep stepping with the host sampler's virtual clock;
//! - [`virtual_session`]: a virtual rig with its load cell and mocap servers and the host sampler.
pub mod config;
pub mod device;
pub mod emulator;
pub mod firmware;
pub mod plant;
pub mod schedule;
pub mod serve;
pub mod virtual_rig;
pub mod virtual_session;

pub use config::{Behaviour, ConfigError, Robot, SimConfig};
pub use schedule::{DutySchedule, ScheduleError};
pub use virtual_rig::VirtualRig;
