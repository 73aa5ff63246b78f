//! Opening a sensor stream by URL: the one place that knows every source
//! kind (the kinds depend on [`crate::source`], never the other way round).
use crate::source::{Source, SourceError};
use crate::sources::{NatNetSource, NatNetSourceConfig, RdtSource, RdtSourceConfig};

/// The URL schemes [`open_source`] understands, for error messages.
pub const SUPPORTED_SCHEMES: &str = "rdt://HOST[:PORT], natnet://HOST[:PORT]";

/// Open a sensor stream by URL (`rdt://127.0.0.1:49152`, `natnet://...`).
/// The PSoC is not opened here: it is a device session
/// ([`crate::psoc::PsocLink`]) with commands, opened by port path.
pub fn open_source(url: &str) -> Result<Box<dyn Source>, SourceError> {
    match url.split_once("://").map(|(scheme, _)| scheme) {
        // Source kinds add their arm here.
        Some("rdt") => Ok(Box::new(RdtSource::open(RdtSourceConfig::from_url(url)?)?)),
        Some("natnet") => Ok(Box::new(NatNetSource::open(NatNetSourceConfig::from_url(
            url,
        )?)?)),
        _ => Err(SourceError::UnsupportedScheme {
            url: url.to_string(),
            supported: SUPPORTED_SCHEMES,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_scheme_is_a_typed_error_naming_the_url() {
        let err = open_source("carrier-pigeon://coop")
            .err()
            .expect("must fail");
        assert!(matches!(err, SourceError::UnsupportedScheme { .. }));
        assert!(err.to_string().contains("carrier-pigeon://coop"));
    }
}
