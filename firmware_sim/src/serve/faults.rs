//! Faults injected on the device → host byte stream of the PSoC link: byte
//! corruption and drops at a rate, and a stall window. Every draw comes from
//! the link-fault stream of the run seed, one per byte, so a run replays.
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::config::FaultConfig;
use crate::plant::rng::{stream, Stream};

/// What the injector did so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FaultStats {
    pub bytes_in: u64,
    pub corrupted: u64,
    pub dropped: u64,
    /// Bytes discarded during a stall.
    pub stalled: u64,
}

pub struct StreamFaults {
    corrupt_rate: f64,
    drop_rate: f64,
    stall: Option<(f64, f64)>,
    /// Plant-time window of the stall once armed, µs.
    stall_window: Option<(u64, u64)>,
    rng: ChaCha8Rng,
    stats: FaultStats,
}

impl StreamFaults {
    pub fn new(cfg: &FaultConfig, seed: u64) -> StreamFaults {
        StreamFaults {
            corrupt_rate: cfg.corrupt_rate,
            drop_rate: cfg.drop_rate,
            stall: cfg.stall_at_s.map(|at| (at, cfg.stall_s)),
            stall_window: None,
            rng: stream(seed, Stream::LinkFaults),
            stats: FaultStats::default(),
        }
    }

    /// Fix the stall window once the first START is known (fault times count from it).
    pub fn arm(&mut self, first_start_us: u64) {
        if let (Some((at, len)), None) = (self.stall, self.stall_window) {
            let from = first_start_us + (at * 1e6) as u64;
            self.stall_window = Some((from, from + (len * 1e6) as u64));
        }
    }

    /// True while the stream is stalled at plant time `now_us`.
    pub fn stalled(&self, now_us: u64) -> bool {
        matches!(self.stall_window, Some((from, to)) if now_us >= from && now_us < to)
    }

    /// Pass `bytes` sent at plant time `now_us` through the faults into `out`.
    /// A stalled link loses what the firmware sends, as a USB endpoint the host
    /// stopped polling does once the firmware's buffer is full.
    pub fn apply(&mut self, now_us: u64, bytes: &[u8], out: &mut Vec<u8>) {
        self.stats.bytes_in += bytes.len() as u64;
        if self.stalled(now_us) {
            self.stats.stalled += bytes.len() as u64;
            return;
        }
        if self.corrupt_rate == 0.0 && self.drop_rate == 0.0 {
            out.extend_from_slice(bytes);
            return;
        }
        for &b in bytes {
            let u: f64 = self.rng.gen();
            if u < self.drop_rate {
                self.stats.dropped += 1;
            } else if u < self.drop_rate + self.corrupt_rate {
                self.stats.corrupted += 1;
                out.push(b ^ self.rng.gen_range(1..=255u8));
            } else {
                out.push(b);
            }
        }
    }

    pub fn stats(&self) -> FaultStats {
        self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_and_replay() {
        let cfg = FaultConfig {
            corrupt_rate: 0.01,
            drop_rate: 0.02,
            ..FaultConfig::default()
        };
        let bytes: Vec<u8> = (0..100_000u32).map(|i| (i % 251) as u8 + 1).collect();
        let run = || {
            let mut f = StreamFaults::new(&cfg, 5);
            let mut out = vec![];
            f.apply(0, &bytes, &mut out);
            (out, f.stats())
        };
        let (a, sa) = run();
        let (b, _) = run();
        assert_eq!(a, b, "same seed, same faults");
        assert_eq!(a.len() as u64, 100_000 - sa.dropped);
        assert!((1500..2500).contains(&sa.dropped), "{sa:?}");
        assert!((700..1300).contains(&sa.corrupted), "{sa:?}");
    }

    #[test]
    fn stall_window_counts_from_the_first_start() {
        let cfg = FaultConfig {
            stall_at_s: Some(1.0),
            stall_s: 0.5,
            ..FaultConfig::default()
        };
        let mut f = StreamFaults::new(&cfg, 0);
        assert!(!f.stalled(1_500_000), "not armed before START");
        f.arm(2_000_000);
        assert!(
            !f.stalled(2_999_999)
                && f.stalled(3_000_000)
                && f.stalled(3_499_999)
                && !f.stalled(3_500_000)
        );
        let mut out = vec![];
        f.apply(3_100_000, b"lost", &mut out);
        f.apply(3_600_000, b"kept", &mut out);
        assert_eq!(out, b"kept");
        assert_eq!(f.stats().stalled, 4);
    }
}
