//! Why a device operation failed.
use std::time::Duration;

use crate::error::CalibrationError;
use crate::protocol::NackCode;
use crate::transport::TransportError;

/// Why a device operation failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PsocError {
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// The device did not answer in time.
    #[error("device {port} did not answer {what} within {after:?}")]
    Timeout {
        port: String,
        what: &'static str,
        after: Duration,
    },
    /// The device refused a command.
    #[error("device refused {msg_type}: NACK {code:?}")]
    Nack {
        msg_type: &'static str,
        code: NackCode,
    },
    /// The device said something protocol v1 does not allow here.
    #[error("protocol error from {port}: {detail}")]
    Protocol { port: String, detail: String },
    /// A duty command was refused before anything was sent.
    #[error("unsafe duty command refused (nothing sent): {0}")]
    Safety(String),
    #[error(transparent)]
    Calibration(#[from] CalibrationError),
    /// The vented pressure was never still (or never plausible) for the
    /// atmospheric reference within the timeout: a leaking valve, a supply
    /// still connected, a stuck sensor. No reference was taken.
    #[error("device {port}: the vented pressure was not still ({still_kpa} kPa over {still:?}) within {after:?} for the atmospheric reference (last change {last_change_kpa:.2} kPa, mean {last_mean_kpa:.1?} kPa absolute; expected {plausible}): is a valve or the supply leaking, or a sensor stuck?")]
    NotSettled {
        port: String,
        still_kpa: f64,
        still: Duration,
        after: Duration,
        last_change_kpa: f64,
        last_mean_kpa: Vec<f64>,
        plausible: String,
    },
    /// The board that answered after a reconnect reports a different INFO
    /// (another board, other firmware or calibration constants): the
    /// calibration and duty limits no longer apply, so no duty is sent.
    #[error("device {port}: the board changed across a reconnect: {detail}; duties are refused (reopen the port with the right calibration)")]
    BoardChanged { port: String, detail: String },
    /// The link is down (unplugged); it is retried on every poll.
    #[error("device {port} is disconnected")]
    Disconnected { port: String },
}
