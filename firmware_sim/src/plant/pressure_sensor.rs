//! NXP MPXH6400A absolute pressure sensor (docs/hardware.md §2): ratiometric on its
//! supply, V = Vs·(0.002421·P_abs − 0.00842) + unit offset, clipped near the
//! rails (so it saturates above ≈300 kPa gauge), plus noise.
use rand_chacha::ChaCha8Rng;

use super::rng::gauss;
use crate::config::PressureSensorConfig;

pub struct PressureSensor {
    cfg: PressureSensorConfig,
    /// This unit's output offset, volts (±1.5 % V_FSS by default).
    pub offset_v: f64,
}

impl PressureSensor {
    pub fn new(cfg: &PressureSensorConfig, offset_v: f64) -> PressureSensor {
        PressureSensor {
            cfg: cfg.clone(),
            offset_v,
        }
    }

    /// Noise-free output at absolute pressure `p_abs_kpa` on supply `vs`, volts.
    pub fn ideal_volts(&self, p_abs_kpa: f64, vs: f64) -> f64 {
        let v = vs * (self.cfg.sensitivity * p_abs_kpa - self.cfg.offset) + self.offset_v;
        v.clamp(self.cfg.clip_low_v, self.cfg.clip_high_v)
    }

    /// Output with read noise, volts.
    pub fn volts(&self, p_abs_kpa: f64, vs: f64, rng: &mut ChaCha8Rng) -> f64 {
        self.ideal_volts(p_abs_kpa, vs) + gauss(rng, self.cfg.noise_fs * self.cfg.full_span_v)
    }

    /// The rail a saturated sensor sits at.
    pub fn clip_high_v(&self) -> f64 {
        self.cfg.clip_high_v
    }
}
