//! Seeded UDP packet loss for the load cell and mocap servers: the same seed
//! drops the same packets, so a faulty run is reproducible.
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// How many datagrams a server throws away instead of sending.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PacketLossConfig {
    /// Probability in [0, 1] that one datagram is dropped (0 = none).
    pub rate: f64,
    /// Seed of the drop decisions.
    pub seed: u64,
}

impl Default for PacketLossConfig {
    fn default() -> Self {
        PacketLossConfig { rate: 0.0, seed: 0 }
    }
}

/// The drop decisions of one stream, with counts of what it did.
#[derive(Clone, Debug)]
pub struct PacketLoss {
    rate: f64,
    rng: ChaCha8Rng,
    /// Datagrams dropped so far.
    pub dropped: u64,
    /// Datagrams let through so far.
    pub passed: u64,
}

impl PacketLoss {
    /// Fails on a rate outside [0, 1] (or NaN).
    pub fn new(cfg: PacketLossConfig) -> Result<Self, String> {
        if !(0.0..=1.0).contains(&cfg.rate) {
            return Err(format!("packet loss rate {} is outside [0, 1]", cfg.rate));
        }
        Ok(PacketLoss {
            rate: cfg.rate,
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
            dropped: 0,
            passed: 0,
        })
    }

    /// Decide the fate of the next datagram: `true` = drop it.
    pub fn drop_next(&mut self) -> bool {
        // Draw even at rate 0 so that changing the rate keeps the other draws aligned.
        let drop = self.rng.gen::<f64>() < self.rate;
        if drop {
            self.dropped += 1;
        } else {
            self.passed += 1;
        }
        drop
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_drops_and_rate_is_respected() {
        let cfg = PacketLossConfig {
            rate: 0.25,
            seed: 7,
        };
        let a: Vec<bool> = (0..1000)
            .scan(PacketLoss::new(cfg).unwrap(), |l, _| Some(l.drop_next()))
            .collect();
        let b: Vec<bool> = (0..1000)
            .scan(PacketLoss::new(cfg).unwrap(), |l, _| Some(l.drop_next()))
            .collect();
        assert_eq!(a, b);
        let dropped = a.iter().filter(|d| **d).count();
        assert!((200..300).contains(&dropped), "{dropped} of 1000 at 25 %");
        assert!(PacketLoss::new(PacketLossConfig { rate: 1.5, seed: 0 }).is_err());
        assert!(PacketLoss::new(PacketLossConfig {
            rate: f64::NAN,
            seed: 0
        })
        .is_err());
    }
}
