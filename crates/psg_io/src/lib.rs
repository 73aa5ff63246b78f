//! `psg_io`: the pure-Rust core of the psg host bridge.
//!
//! Layers, bottom up (see docs/protocol.md for the wire contract):
//! - [`protocol`]: frame layout, message types, CRC and COBS (pure, no I/O);
//! - [`codec`]: the chunk-fed stream decoder with its error counters;
//! - [`sensors`]: raw ADC counts to physical units, per-unit calibration files;
//! - `transport`: serial tty / pty, TCP, in-memory pair (the only layer that touches the OS);
//! - `clock`, `source`, `sampler`: the fixed-rate deadline sampler that fuses every source.
//!
//! Nothing here links Python: `cargo test -p psg_io` runs without libpython.

pub mod clock;
pub mod codec;
pub mod error;
pub mod external_source;
pub mod features;
pub mod loadcell;
pub mod open;
pub mod protocol;
pub mod psoc;
pub mod sampler;
pub mod sensors;
pub mod sequence;
pub mod source;
pub mod sources;
pub mod transport;
mod unwrap;

pub use open::{open_source, SUPPORTED_SCHEMES};
