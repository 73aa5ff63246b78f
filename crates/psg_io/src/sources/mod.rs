//! The external instruments of the rig as sampler [`Source`](crate::source::Source)s:
//! the ATI Axia80 load cell over RDT/UDP, the OptiTrack mocap over NatNet/UDP,
//! and the Net F/T CAN layout (decoded here, read through python-can).
//!
//! Each protocol has a pure codec file (`rdt`, `natnet` + `natnet_frame`,
//! `netft_can`) that only turns bytes into values and rejects what does not
//! parse with a typed error; the `*_source` files add the sockets (the UDP
//! client side they share is `udp_client`).
pub mod natnet;
pub mod natnet_frame;
pub mod natnet_source;
pub mod netft_can;
pub mod rdt;
pub mod rdt_source;
mod udp_client;

pub use natnet_source::{NatNetSource, NatNetSourceConfig};
pub use rdt_source::{RdtSource, RdtSourceConfig};

use std::net::{SocketAddr, ToSocketAddrs};

use crate::sequence::SequenceCounter;
use crate::source::{SourceError, SourceStats};
pub(crate) use crate::unwrap::Unwrap32;

/// Copies the sequence counters into a source's stats (`gaps` = frames really missing).
pub(crate) fn sequence_into_stats(counter: &SequenceCounter, stats: &mut SourceStats) {
    let s = counter.stats();
    stats.gaps = s.missing;
    stats.duplicates = s.duplicates;
    stats.reordered = s.reordered;
}

/// Counts of `[Fx, Fy, Fz, Tx, Ty, Tz]` to N and N·m: forces divide by `counts_per_force`,
/// torques by `counts_per_torque` (the RDT and Net F/T CAN scalings differ only in width).
pub(crate) fn counts_to_wrench<C: Copy + Into<f64>>(
    counts: &[C; 6],
    counts_per_force: f64,
    counts_per_torque: f64,
) -> [f64; 6] {
    std::array::from_fn(|i| {
        let per = if i < 3 {
            counts_per_force
        } else {
            counts_per_torque
        };
        counts[i].into() / per
    })
}

/// A wrench in counts, rounded but not yet narrowed: the caller's `as` cast
/// saturates to its integer width and maps NaN to 0, as a sensor at its rail does.
pub(crate) fn wrench_to_counts(
    force_n: &[f64; 3],
    torque_nm: &[f64; 3],
    counts_per_force: f64,
    counts_per_torque: f64,
) -> [f64; 6] {
    std::array::from_fn(|i| {
        let (value, per) = if i < 3 {
            (force_n[i], counts_per_force)
        } else {
            (torque_nm[i - 3], counts_per_torque)
        };
        (value * per).round()
    })
}

/// A parsed `scheme://HOST[:PORT][?key=value&...]` source URL.
#[derive(Clone, Debug)]
pub(crate) struct SourceUrl {
    pub(crate) addr: SocketAddr,
    pub(crate) query: Vec<(String, String)>,
    url: String,
}

impl SourceUrl {
    /// Parse `url` whose scheme is `scheme`, defaulting the port to `default_port`.
    pub(crate) fn parse(url: &str, scheme: &str, default_port: u16) -> Result<Self, SourceError> {
        let bad = |reason: String| SourceError::BadUrl {
            url: url.to_string(),
            reason,
        };
        let rest = url
            .strip_prefix(scheme)
            .and_then(|r| r.strip_prefix("://"))
            .ok_or_else(|| bad(format!("expected {scheme}://HOST[:PORT]")))?;
        let (authority, query) = rest.split_once('?').unwrap_or((rest, ""));
        let authority = authority.trim_end_matches('/');
        if authority.is_empty() {
            return Err(bad("missing host".into()));
        }
        let with_port = if authority
            .rsplit_once(':')
            .is_some_and(|(_, p)| p.chars().all(|c| c.is_ascii_digit()))
        {
            authority.to_string()
        } else {
            format!("{authority}:{default_port}")
        };
        let addr = with_port
            .to_socket_addrs()
            .map_err(|e| bad(format!("cannot resolve {with_port}: {e}")))?
            .find(SocketAddr::is_ipv4)
            .ok_or_else(|| bad(format!("{with_port} has no IPv4 address")))?;
        let query = query
            .split('&')
            .filter(|kv| !kv.is_empty())
            .map(|kv| {
                let (k, v) = kv
                    .split_once('=')
                    .ok_or_else(|| bad(format!("query item {kv:?} is not key=value")))?;
                Ok((k.to_string(), v.to_string()))
            })
            .collect::<Result<_, SourceError>>()?;
        Ok(SourceUrl {
            addr,
            query,
            url: url.to_string(),
        })
    }

    /// A numeric query value, or `default` when absent; every key must be in `known`.
    pub(crate) fn number(&self, key: &str, default: f64) -> Result<f64, SourceError> {
        match self.query.iter().find(|(k, _)| k == key) {
            None => Ok(default),
            Some((_, v)) => v
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite() && *x > 0.0)
                .ok_or_else(|| SourceError::BadUrl {
                    url: self.url.clone(),
                    reason: format!("{key}={v} is not a positive number"),
                }),
        }
    }

    /// Reject query keys the source does not know (a typo must not pass silently).
    pub(crate) fn only_keys(&self, known: &[&str]) -> Result<(), SourceError> {
        match self
            .query
            .iter()
            .find(|(k, _)| !known.contains(&k.as_str()))
        {
            None => Ok(()),
            Some((k, _)) => Err(SourceError::BadUrl {
                url: self.url.clone(),
                reason: format!("unknown parameter {k:?} (known: {})", known.join(", ")),
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_parse_with_default_port_and_query() {
        let u = SourceUrl::parse("rdt://127.0.0.1?cpf=1000", "rdt", 49152).unwrap();
        assert_eq!(u.addr, "127.0.0.1:49152".parse().unwrap());
        assert_eq!(u.number("cpf", 1.0).unwrap(), 1000.0);
        assert_eq!(u.number("cpt", 7.0).unwrap(), 7.0);
        assert!(u.only_keys(&["cpt"]).is_err());
        assert!(SourceUrl::parse("rdt://127.0.0.1:5?cpf=-1", "rdt", 1)
            .unwrap()
            .number("cpf", 1.0)
            .is_err());
        assert!(SourceUrl::parse("natnet://", "natnet", 1510).is_err());
        assert_eq!(
            SourceUrl::parse("natnet://localhost:1600/", "natnet", 1510)
                .unwrap()
                .addr
                .port(),
            1600
        );
    }
}
