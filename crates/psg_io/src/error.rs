//! Errors of the framing, codec and calibration layers. Transport and sampler
//! errors live next to their code.
use crate::protocol::{MsgType, NackCode};

/// Why one received frame (the bytes between two `0x00` delimiters) was rejected.
/// See docs/protocol.md, "Receiver rules", for the order in which they are checked.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum FrameError {
    /// The COBS encoding is invalid (a code byte points past the end of the frame).
    #[error("invalid COBS encoding")]
    Cobs,
    /// The decoded frame is shorter than header + CRC (10 bytes).
    #[error("frame too short: {len} bytes (minimum 10)")]
    TooShort { len: usize },
    /// The frame (encoded or decoded) exceeds what fits in one 64-byte USB packet.
    #[error("frame too long: {len} bytes (maximum 62 decoded, 63 encoded)")]
    TooLong { len: usize },
    /// The CRC-16/IBM-3740 over header and payload does not match the trailer.
    #[error("CRC mismatch: computed {expected:#06x}, frame carries {found:#06x}")]
    Crc { expected: u16, found: u16 },
    /// The version byte is not [`crate::protocol::VERSION`].
    #[error("unsupported protocol version {0} (this build speaks 1)")]
    Version(u8),
    /// The type byte names no v1 message.
    #[error("unknown message type {0:#04x}")]
    UnknownType(u8),
    /// The payload length does not fit the message type.
    #[error("payload of {len} bytes is invalid for {msg_type:?}")]
    PayloadLength { msg_type: MsgType, len: usize },
    /// A payload field holds a value the protocol does not define
    /// (e.g. a channel count of 0 or above 6, an unknown NACK or FAULT code).
    #[error("{msg_type:?}.{field} = {value} is invalid")]
    InvalidField {
        msg_type: MsgType,
        field: &'static str,
        value: u32,
    },
}

impl FrameError {
    /// The NACK code a device answers this error with, when the frame's header
    /// could be trusted (CRC valid); `None` for framing/CRC errors, which are
    /// dropped silently because the sender's seq is unknown.
    pub fn nack_code(&self) -> Option<NackCode> {
        match self {
            FrameError::Version(_) => Some(NackCode::BadVersion),
            FrameError::UnknownType(_) => Some(NackCode::UnknownType),
            FrameError::PayloadLength { .. } => Some(NackCode::BadLength),
            FrameError::InvalidField { .. } => Some(NackCode::BadArgument),
            FrameError::Cobs
            | FrameError::TooShort { .. }
            | FrameError::TooLong { .. }
            | FrameError::Crc { .. } => None,
        }
    }

    /// True for a CRC mismatch (counted as `crc_errors`); every other error is `malformed`.
    pub fn is_crc(&self) -> bool {
        matches!(self, FrameError::Crc { .. })
    }
}

/// A calibration file or value that cannot be used. `field` is the dotted path
/// of the offending entry (e.g. `channels[1].flex.r_div_ohm`).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CalibrationError {
    /// The file is not valid TOML/JSON or a field has the wrong type or name.
    /// The message comes from the parser and names the key and position.
    #[error("cannot parse calibration {source_name}: {message}")]
    Parse {
        source_name: String,
        message: String,
    },
    /// A field parsed but its value is unusable.
    #[error("calibration field `{field}` {reason}")]
    Invalid { field: String, reason: String },
    /// The file could not be read.
    #[error("cannot read calibration file {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// The calibration does not cover the board (INFO reports more channels).
    #[error("calibration has {calibrated} channels but the board reports {board}")]
    ChannelCount { calibrated: usize, board: usize },
}
