//! The vent latch: why the device is held vented, and the device-side
//! vents (watchdog, overpressure, reconnect) that set it.
use crate::psoc::LinkCounters;

/// Why the sampler holds the device vented.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VentReason {
    /// `SamplerHandle::vent()`.
    Requested,
    /// The device reported FAULT(WATCHDOG_VENTED) or flagged its watchdog.
    DeviceWatchdog,
    /// The device reported FAULT(OVERPRESSURE) and vented.
    DeviceOverpressure,
    /// The link came back; a device that reappears is vented.
    Reconnected,
}

/// Counters of the vents a device did by itself (see `PsocLink::counters`).
#[derive(Clone, Copy, Default)]
pub(super) struct DeviceVents {
    pub(super) watchdog: u64,
    pub(super) overpressure: u64,
    pub(super) reconnects: u64,
}

impl DeviceVents {
    pub(super) fn of(c: &LinkCounters) -> Self {
        DeviceVents {
            watchdog: c.faults_watchdog,
            overpressure: c.faults_overpressure,
            reconnects: c.reconnects,
        }
    }
}
