//! Errors of the calibration layer. Frame errors live with the frame layout
//! in [`crate::protocol`] (re-exported here); transport and sampler errors
//! live next to their code.
pub use crate::protocol::FrameError;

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
