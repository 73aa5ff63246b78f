//! The physical model of the rig (docs/hardware.md): regulators, fingers, flex and
//! pressure sensors, markers, load cell, composed in [`rig::Rig`].
pub mod contact;
pub mod finger;
pub mod flex;
pub mod geometry;
pub mod hysteresis;
pub mod load_cell;
pub mod mocap;
pub mod pressure_sensor;
pub mod regulator;
pub mod rig;
pub mod rng;
pub mod snapshot;
pub mod wear;

pub use rig::{Analog, Rig};
pub use snapshot::{RigSnapshot, SharedSnapshot};
pub use wear::ContactWear;
