//! The PSoC device session over a [`Transport`]: handshake, streaming
//! control, safe duty commands, heartbeat, ACK/NACK and FAULT bookkeeping,
//! and the sample stream as a [`Source`] in physical units.
//!
//! ```text
//! let mut link = PsocLink::open("/dev/ttyACM0", PsocConfig::default(), &*clock)?;  // GET_INFO handshake
//! link.start_stream(100, &*clock)?;              // VENT, START, wait for still pressure, capture the atmosphere
//! link.set_duty(&[0.2, 0.2, 0.0], now_ns)?;      // validated, clamped, sent
//! link.poll(now_ns)?; link.latest();             // Source: kPa gauge, V, duties
//! link.shutdown(now_ns);                          // VENT then STOP
//! ```
//!
//! Every wait goes through the [`Clock`], so the same code runs against the
//! emulator in virtual time (the clock's hook steps the device).
//! [`Clock`]: crate::clock::Clock

mod arrival;
mod config;
mod counters;
mod duties;
mod error;
mod handshake;
mod link;
mod reading;
mod reference;

pub use config::PsocConfig;
pub use counters::{LinkCounters, LinkEvent};
pub use duties::validate_duties;
pub use error::{NotSettled, PsocError};
pub use link::{PsocLink, Reopen};
pub use reading::channel_names;
pub use reference::AtmosphericReference;
