//! Sensor streams that the sampler fuses: the PSoC link, the load cell, the
//! motion capture. Every one implements [`Source`].
//!
//! The contract (others code against it; keep it in sync with the code):
//!
//! ```text
//! #[derive(Clone, Debug)]
//! pub struct Reading { pub host_ns: u64, pub device_us: Option<u64>, pub values: Vec<f64>, pub flags: u32 }
//! #[derive(Clone, Debug, Default)]
//! pub struct SourceStats { pub packets: u64, pub malformed: u64, pub gaps: u64, pub crc_errors: u64, pub disconnects: u64,
//!                          pub duplicates: u64, pub reordered: u64, pub tares: u64 }
//! pub trait Source: Send {
//!     fn name(&self) -> &str;                 // "psoc", "loadcell", "mocap": column prefix
//!     fn channels(&self) -> &[String];        // fixed for the source's lifetime
//!     fn poll(&mut self, now_ns: u64) -> Result<(), SourceError>;  // non-blocking
//!     fn latest(&self) -> Option<&Reading>;
//!     fn stats(&self) -> SourceStats;
//! }
//! pub fn open_source(url: &str) -> Result<Box<dyn Source>, SourceError>;  // crate::open
//! ```
//!
//! Rules for implementers:
//! - `poll(now_ns)` takes in everything that has arrived (read with a zero
//!   timeout, decode every complete packet, keep the newest) and returns at
//!   once. Periodic requests a protocol needs (an RDT request, a NatNet
//!   keep-alive) are sent from `poll` too: it runs once per sampler tick.
//! - `now_ns` is the sampler clock (monotonic, or virtual under the
//!   emulator): stamp `Reading::host_ns` with it, never with the wall clock,
//!   so the same code runs in virtual time.
//! - `values.len() == channels().len()` always; a value that is missing in a
//!   packet (an occluded marker) is `f64::NAN` and sets [`flags::MISSING`].
//! - A malformed or truncated packet is counted in `stats().malformed` and
//!   never changes `latest()`.
//! - A lost link is `Err(SourceError::Disconnected)` from `poll` (the sampler
//!   flags the row and keeps ticking, calling `poll` again later), never a
//!   panic or a blocking wait.
use std::fmt;

use crate::transport::TransportError;

/// Quality bits of one [`Reading`] (`Reading::flags`). Bits 0-15 are shared
/// by every source and map onto the sampler's row flags; bits 16-31 are free
/// for source-specific detail.
pub mod flags {
    /// A sensor reads at or beyond its range (the value is not clipped).
    pub const SATURATED: u32 = 1 << 0;
    /// The device reports its valves vented (duty forced to 0).
    pub const VENTED: u32 = 1 << 1;
    /// The device reported a fault with or before this reading.
    pub const FAULT: u32 = 1 << 2;
    /// At least one value is NaN (occluded marker, absent channel).
    pub const MISSING: u32 = 1 << 3;
    /// The device's own watchdog tripped since the previous reading.
    pub const WATCHDOG: u32 = 1 << 4;
    /// Mask of the bits shared by all sources.
    pub const SHARED_MASK: u32 = 0xFFFF;
}

/// The newest decoded sample of one source, already in physical units.
#[derive(Clone, Debug)]
pub struct Reading {
    /// Sampler-clock nanoseconds when this reading was taken in (the `now_ns`
    /// of the `poll` that received it).
    pub host_ns: u64,
    /// The device's own timestamp in microseconds, unwrapped to 64 bits, when
    /// the protocol carries one.
    pub device_us: Option<u64>,
    /// One value per entry of `Source::channels()`; NaN = missing.
    pub values: Vec<f64>,
    /// [`flags`] bits.
    pub flags: u32,
}

/// Counters of one source's input, monotonically increasing.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct SourceStats {
    /// Packets/frames accepted.
    pub packets: u64,
    /// Packets rejected as malformed or truncated.
    pub malformed: u64,
    /// Packets known lost, counted in packets: sequence numbers jumped over
    /// that did not arrive late (the rule is [`crate::sequence`]).
    pub gaps: u64,
    /// Packets rejected by their checksum.
    pub crc_errors: u64,
    /// Times the link was lost.
    pub disconnects: u64,
    /// Packets whose sequence number had already arrived (not data, not lost).
    pub duplicates: u64,
    /// Packets that arrived after a higher sequence number (stale, not lost).
    pub reordered: u64,
    /// Tare (bias) commands sent to the sensor.
    pub tares: u64,
}

/// One sensor stream.
pub trait Source: Send {
    /// Short name, used as the column prefix (`"psoc"`, `"loadcell"`, `"mocap"`).
    fn name(&self) -> &str;
    /// Column names of `Reading::values`, fixed for the source's lifetime.
    fn channels(&self) -> &[String];
    /// Take in everything that has arrived, without blocking.
    fn poll(&mut self, now_ns: u64) -> Result<(), SourceError>;
    /// The newest reading, if any arrived yet.
    fn latest(&self) -> Option<&Reading>;
    /// Input counters.
    fn stats(&self) -> SourceStats;
    /// Zero the sensor at its present load (a load cell's software bias), if
    /// it can be: `Ok(true)` = the command was sent (counted in `stats().tares`).
    fn tare(&mut self) -> Result<bool, SourceError> {
        Ok(false)
    }
}

/// Why a source could not be opened or polled.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SourceError {
    /// The URL's scheme has no source behind it.
    #[error("unsupported source URL {url:?}: expected one of {supported}")]
    UnsupportedScheme {
        url: String,
        supported: &'static str,
    },
    /// The URL has the right scheme but cannot be parsed.
    #[error("bad source URL {url:?}: {reason}")]
    BadUrl { url: String, reason: String },
    /// The link to the device is gone; polling again later may recover.
    #[error("source {name:?} disconnected")]
    Disconnected { name: String },
    /// The device did not answer in time.
    #[error("source {name:?} timed out: {what}")]
    Timeout { name: String, what: String },
    /// The device answered with something the protocol does not allow.
    #[error("source {name:?}: protocol error: {detail}")]
    Protocol { name: String, detail: String },
    /// A byte-stream transport failed.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// A socket or file operation failed.
    #[error("source I/O error: {0}")]
    Io(#[from] std::io::Error),
}

/// A source that needs no device: channel `c` is a sine of `c + 1` Hz,
/// computed from the poll time. For benchmarks and self-checks of the
/// sampler, which then measure the sampler alone.
pub struct SyntheticSource {
    name: String,
    channels: Vec<String>,
    latest: Option<Reading>,
    polls: u64,
}

impl SyntheticSource {
    pub fn new(name: &str, n_channels: usize) -> Self {
        SyntheticSource {
            name: name.to_string(),
            channels: (0..n_channels).map(|c| format!("sine{c}")).collect(),
            latest: None,
            polls: 0,
        }
    }
}

impl Source for SyntheticSource {
    fn name(&self) -> &str {
        &self.name
    }
    fn channels(&self) -> &[String] {
        &self.channels
    }
    fn poll(&mut self, now_ns: u64) -> Result<(), SourceError> {
        let t = now_ns as f64 / 1e9;
        let values = (0..self.channels.len())
            .map(|c| (std::f64::consts::TAU * (c + 1) as f64 * t).sin())
            .collect();
        self.polls += 1;
        self.latest = Some(Reading {
            host_ns: now_ns,
            device_us: Some(now_ns / 1000),
            values,
            flags: 0,
        });
        Ok(())
    }
    fn latest(&self) -> Option<&Reading> {
        self.latest.as_ref()
    }
    fn stats(&self) -> SourceStats {
        SourceStats {
            packets: self.polls,
            ..SourceStats::default()
        }
    }
}

impl fmt::Display for Reading {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "@{} ns {:?} flags {:#x}",
            self.host_ns, self.values, self.flags
        )
    }
}
