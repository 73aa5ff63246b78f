//! The statistics snapshot, and the bounded lists it keeps.
use crate::psoc::{AtmosphericReference, LinkCounters, LinkEvent};
use crate::source::SourceStats;

use super::latch::VentReason;

/// Statistics readable at any time.
#[derive(Clone, Debug, Default)]
pub struct SamplerStats {
    /// Ticks executed (rows produced, buffered or dropped).
    pub ticks: u64,
    /// Ticks skipped because their deadline had passed.
    pub overruns: u64,
    /// Rows dropped because the buffer was full.
    pub dropped_rows: u64,
    /// Lateness (wake − deadline) percentiles and maximum, ms.
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
    /// Lateness of the latest tick, ms (the drift of the time line).
    pub last_lateness_ms: f64,
    /// Index of the latest tick.
    pub last_tick: u64,
    /// Whether `prctl(PR_SET_TIMERSLACK, 1)` was accepted.
    pub timer_slack_reduced: bool,
    /// Whether the thread runs under SCHED_FIFO.
    pub realtime: bool,
    /// `(name, stats)` of every source, device first.
    pub sources: Vec<(String, SourceStats)>,
    /// Device session counters (faults, NACKs, clamps), if a device is attached.
    pub link: Option<LinkCounters>,
    /// Last device events (faults, NACKs, disconnects), oldest first.
    pub events: Vec<LinkEvent>,
    /// Errors from sources or commands, oldest first (bounded).
    pub errors: Vec<String>,
    /// The thread is running.
    pub running: bool,
    /// Why the device is held vented, if it is: set by `vent()`, by a device
    /// FAULT that vented it (watchdog, overpressure) or by a reconnect; lifted
    /// only by an explicit `set_duty`.
    pub vent_latch: Option<VentReason>,
    /// A controller is attached and still commanding (a vent turns it off).
    pub controller_active: bool,
    /// Vents the device did by itself since start (FAULT watchdog or
    /// overpressure, watchdog bit, reconnect). A `set_duty` lifts such a vent
    /// only once a `stats()` has reported it (see `SamplerHandle::set_duty`).
    pub device_vents: u64,
    /// The atmospheric reference in use, as last taken from still vented
    /// pressure (re-taken after each reconnect); None when configured.
    pub reference: Option<AtmosphericReference>,
}

const MAX_ERRORS: usize = 64;

pub(super) fn set_source_stats(
    all: &mut Vec<(String, SourceStats)>,
    i: usize,
    name: &str,
    stats: SourceStats,
) {
    match all.get_mut(i) {
        Some(slot) => slot.1 = stats,
        None => all.push((name.to_string(), stats)),
    }
}

pub(super) fn push_bounded<T>(list: &mut Vec<T>, item: T) {
    if list.len() >= MAX_ERRORS {
        list.remove(0);
    }
    list.push(item);
}
