//! What the session reports: device events and its counters.
use crate::protocol::{FaultCode, NackCode};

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
}

impl LinkCounters {
    pub fn faults(&self) -> u64 {
        self.faults_watchdog + self.faults_overpressure + self.faults_adc + self.faults_supply
    }
}
