//! ATI Axia80 under the bulb: the resultant of the tip contact forces, with
//! its power-up offset (removed only by a tare), white noise, a random-walk
//! bias drift, and the overload flag.
use rand_chacha::ChaCha8Rng;

use super::rng::gauss;
use crate::config::LoadCellConfig;

pub struct LoadCell {
    cfg: LoadCellConfig,
    bias_n: [f64; 3],
    bias_nm: [f64; 3],
    pub force_n: [f64; 3],
    pub torque_nm: [f64; 3],
    pub overload: bool,
}

impl LoadCell {
    pub fn new(cfg: &LoadCellConfig) -> LoadCell {
        LoadCell {
            cfg: cfg.clone(),
            bias_n: [0.0; 3],
            bias_nm: [0.0; 3],
            force_n: [0.0; 3],
            torque_nm: [0.0; 3],
            overload: false,
        }
    }

    /// Measure the true wrench (force N, torque N·m) for one plant step of `dt` s.
    pub fn measure(&mut self, force: [f64; 3], torque: [f64; 3], dt: f64, rng: &mut ChaCha8Rng) {
        let walk_n = self.cfg.bias_drift_n_per_sqrt_s * dt.sqrt();
        let walk_nm = self.cfg.bias_drift_nm_per_sqrt_s * dt.sqrt();
        for a in 0..3 {
            self.bias_n[a] += gauss(rng, walk_n);
            self.bias_nm[a] += gauss(rng, walk_nm);
            self.force_n[a] =
                force[a] + self.cfg.offset_n[a] + self.bias_n[a] + gauss(rng, self.cfg.noise_n);
            self.torque_nm[a] =
                torque[a] + self.cfg.offset_nm[a] + self.bias_nm[a] + gauss(rng, self.cfg.noise_nm);
        }
        // Axia80: bit 30 when a component exceeds 105 % of its range.
        self.overload = (0..3).any(|a| {
            force[a].abs() > 1.05 * self.cfg.range_n[a]
                || torque[a].abs() > 1.05 * self.cfg.range_nm[a]
        });
    }
}
