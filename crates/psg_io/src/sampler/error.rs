//! Why the sampler could not be built, started or commanded.
use crate::psoc::PsocError;
use crate::source::SourceError;

/// Why the sampler could not be built, started or commanded.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SamplerError {
    #[error("invalid sampler setting: {0}")]
    Config(String),
    #[error(transparent)]
    Device(#[from] PsocError),
    #[error(transparent)]
    Source(#[from] SourceError),
    #[error("the sampler is not running")]
    NotRunning,
    #[error("no device is attached to this sampler")]
    NoDevice,
}
