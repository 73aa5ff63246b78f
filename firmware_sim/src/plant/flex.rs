//! SparkFun 4.5" flex sensor (docs/hardware.md §3): R(θ) = R_flat·(1 + kθ) with a
//! per-unit R_flat, a slow relaxation towards a lagged angle (viscoelastic
//! creep of the sensor), a slow baseline drift in contact (R·(1 + d), d from
//! plant::wear), in a divider: sensor to the supply, R_div to ground.
use rand_chacha::ChaCha8Rng;

use super::rng::gauss;
use crate::config::FlexConfig;

pub struct FlexSensor {
    cfg: FlexConfig,
    /// This unit's flat resistance, kΩ.
    pub r_flat_kohm: f64,
    /// The slowly following angle the sensor relaxes towards, rad.
    lagged_theta: f64,
    /// Angle the sensor currently reports (mechanical + relaxation), rad.
    sensed_theta: f64,
    /// Relative rise of the resistance from the sensor's creep under a held bend (plant::wear).
    pub drift: f64,
}

impl FlexSensor {
    pub fn new(cfg: &FlexConfig, r_flat_kohm: f64) -> FlexSensor {
        FlexSensor {
            cfg: cfg.clone(),
            r_flat_kohm,
            lagged_theta: 0.0,
            sensed_theta: 0.0,
            drift: 0.0,
        }
    }

    /// Follow the finger's bending angle for one plant step.
    pub fn step(&mut self, theta: f64, dt: f64) {
        self.lagged_theta +=
            (theta - self.lagged_theta) * (1.0 - (-dt / self.cfg.relax_tau_s).exp());
        let rho = self.cfg.relax_fraction;
        self.sensed_theta = (1.0 - rho) * theta + rho * self.lagged_theta;
    }

    /// Sensor resistance now, kΩ.
    pub fn resistance_kohm(&self) -> f64 {
        self.r_flat_kohm * (1.0 + self.cfg.k_per_rad * self.sensed_theta.max(0.0)) * (1.0 + self.drift)
    }

    /// Divider output for supply `vcc`, volts, with read noise.
    pub fn volts(&self, vcc: f64, rng: &mut ChaCha8Rng) -> f64 {
        let r_div = self.cfg.r_divider_kohm;
        vcc * r_div / (r_div + self.resistance_kohm()) + gauss(rng, self.cfg.noise_mv * 1e-3)
    }
}
