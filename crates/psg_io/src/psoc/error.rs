//! Why a device operation failed.
use std::time::Duration;

use crate::error::CalibrationError;
use crate::protocol::NackCode;
use crate::transport::TransportError;

/// What the wait for still vented pressure saw when it gave up
/// ([`PsocError::NotSettled`]; boxed, so that every `Result` stays small).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("device {port}: the vented pressure was not still ({still_kpa} kPa over {still:?}) within {after:?} for the atmospheric reference (last change {last_change_kpa:.2} kPa, mean {last_mean_kpa:.1?} kPa absolute; expected {plausible}): is a valve or the supply leaking, or a sensor stuck?")]
pub struct NotSettled {
    pub port: String,
    /// The stillness threshold and window it waited for.
    pub still_kpa: f64,
    pub still: Duration,
    /// The timeout.
    pub after: Duration,
    /// The last full window's largest half-to-half change (NaN: never a full window).
    pub last_change_kpa: f64,
    /// The last full window's newer-half mean per channel, kPa absolute.
    pub last_mean_kpa: Vec<f64>,
    /// The range a reference must lie in.
    pub plausible: String,
}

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
    #[error(transparent)]
    NotSettled(Box<NotSettled>),
    /// The board that answered after a reconnect reports a different INFO
    /// (another board, other firmware or calibration constants): the
    /// calibration and duty limits no longer apply, so no duty is sent.
    #[error("device {port}: the board changed across a reconnect: {detail}; duties are refused (reopen the port with the right calibration)")]
    BoardChanged { port: String, detail: String },
    /// The link is down (unplugged); it is retried on every poll.
    #[error("device {port} is disconnected")]
    Disconnected { port: String },
}
