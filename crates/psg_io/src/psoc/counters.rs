//! What the session reports: device events and its counters.
use crate::protocol::{FaultCode, NackCode};

use super::reference::AtmosphericReference;

/// Something the device reported that the user should see.
#[derive(Clone, Debug, PartialEq)]
pub enum LinkEvent {
    /// A FAULT frame.
    Fault {
        host_ns: u64,
        code: FaultCode,
        channel: u8,
        detail: u16,
    },
    /// A NACK for one of our commands.
    Nack {
        host_ns: u64,
        msg_type: u8,
        code: NackCode,
    },
    /// The transport was lost.
    Disconnected { host_ns: u64 },
    /// The transport came back; duties were reset to 0.
    Reconnected { host_ns: u64 },
    /// The atmospheric reference was (re-)taken from still vented pressure.
    ReferenceTaken {
        host_ns: u64,
        reference: AtmosphericReference,
    },
    /// The vented pressure was not still within the timeout after a
    /// reconnect: the previous reference stays in use.
    ReferenceNotSettled { host_ns: u64, last_change_kpa: f64 },
    /// The INFO after a reconnect differs from the session's (see
    /// `PsocError::BoardChanged`); `detail` names the fields.
    BoardChanged { host_ns: u64, detail: String },
}

/// Counters of the session (beyond the decoder's).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct LinkCounters {
    pub acks: u64,
    pub nacks: u64,
    /// FAULT frames by code: watchdog, overpressure, ADC, supply.
    pub faults_watchdog: u64,
    pub faults_overpressure: u64,
    pub faults_adc: u64,
    pub faults_supply: u64,
    /// Commands still unacknowledged one second after they were sent.
    pub unacked: u64,
    /// Duty values lowered to the safe maximum.
    pub clamped: u64,
    pub frames_sent: u64,
    pub disconnects: u64,
    pub reconnects: u64,
    /// Atmospheric references taken (1 at start, then one per reconnect).
    pub references_taken: u64,
    /// Waits for still pressure that timed out (`PsocError::NotSettled`;
    /// after a reconnect the old reference stays in use).
    pub reference_timeouts: u64,
    /// Reconnects after which the board reported a different INFO.
    pub board_changes: u64,
}

impl LinkCounters {
    pub fn faults(&self) -> u64 {
        self.faults_watchdog + self.faults_overpressure + self.faults_adc + self.faults_supply
    }
}
