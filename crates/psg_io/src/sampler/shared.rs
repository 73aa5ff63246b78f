//! What the sampler thread and its handle share: the row buffer, the
//! statistics, and the commands sent to the thread.
use std::sync::{Condvar, Mutex};

use super::batch::Batch;
use super::histogram::Jitter;
use super::stats::SamplerStats;

/// Shared between the thread and the handle.
pub(super) struct Shared {
    pub(super) buffer: Mutex<Buffered>,
    pub(super) ready: Condvar,
    /// The counters and the lateness histogram.
    pub(super) stats: Mutex<(SamplerStats, Jitter)>,
}

pub(super) struct Buffered {
    pub(super) batch: Batch,
    pub(super) running: bool,
}

pub(super) enum Command {
    /// Duties, and how many device vents the caller's `stats()` had reported
    /// when it sent them: a device vent newer than that is not lifted.
    SetDuty(Vec<f64>, u64),
    Vent,
    Tare,
    Stop,
}

/// The next duty frame for the device.
pub(super) enum DutyCommand {
    Set(Vec<f64>),
    Vent,
}
