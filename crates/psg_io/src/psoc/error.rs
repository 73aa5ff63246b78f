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
    /// The link is down (unplugged); it is retried on every poll.
    #[error("device {port} is disconnected")]
    Disconnected { port: String },
}
