//! Non-stationary Tip Contact: what a soft finger's contact with the bulb does
//! over minutes (docs/emulator.md, "Contact wear").
//!
//! A real finger held against the bulb slides along it, its silicone pad
//! relaxes and softens (Mullins-like), and its flex sensor's reading creeps, so
//! the same pressure gives ever less force. Each finger accrues a contact
//! exposure E, in seconds at the reference load: dE/dt = F_n / F_ref while it
//! touches. Each effect saturates with E: x(E) = x_max·(1 − e^(−E/τ)). The
//! exposure is the whole of this state: it carries across the episodes of a run
//! (as the finger does) unless the configuration asks for a fresh finger.
use crate::config::WearConfig;

/// One finger's accumulated contact exposure and what it does.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ContactWear {
    /// Contact exposure, s at the reference load.
    pub exposure_s: f64,
}

fn saturating(max: f64, tau_s: f64, exposure_s: f64) -> f64 {
    max * (1.0 - (-exposure_s / tau_s).exp())
}

impl ContactWear {
    /// Accrue `dt` s of contact under a total normal load `normal_n` N.
    pub fn accrue(&mut self, cfg: &WearConfig, normal_n: f64, dt: f64) {
        if normal_n > 0.0 {
            self.exposure_s += normal_n / cfg.exposure_ref_n * dt;
        }
    }

    /// How far the fingertip has slid along the bulb, mm.
    pub fn slip_mm(&self, cfg: &WearConfig) -> f64 {
        saturating(cfg.slip_max_mm, cfg.slip_tau_s, self.exposure_s)
    }

    /// The pad's normal stiffness now, as a fraction of the fresh pad's.
    pub fn stiffness_factor(&self, cfg: &WearConfig) -> f64 {
        1.0 - saturating(cfg.softening_max, cfg.softening_tau_s, self.exposure_s)
    }

    /// Relative rise of the flex sensor's resistance (its baseline drift).
    pub fn flex_drift(&self, cfg: &WearConfig) -> f64 {
        saturating(cfg.flex_drift_max, cfg.flex_drift_tau_s, self.exposure_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wear_grows_with_load_and_saturates() {
        let cfg = WearConfig::default();
        let mut light = ContactWear::default();
        let mut heavy = ContactWear::default();
        light.accrue(&cfg, 0.5 * cfg.exposure_ref_n, 100.0);
        heavy.accrue(&cfg, 2.0 * cfg.exposure_ref_n, 100.0);
        assert!((light.exposure_s - 50.0).abs() < 1e-9 && (heavy.exposure_s - 200.0).abs() < 1e-9);
        assert!(heavy.slip_mm(&cfg) > light.slip_mm(&cfg));
        assert!(heavy.stiffness_factor(&cfg) < light.stiffness_factor(&cfg));
        let mut none = ContactWear::default();
        none.accrue(&cfg, 0.0, 1e6);
        assert_eq!(none, ContactWear::default(), "no contact, no wear");
        let worn = ContactWear { exposure_s: 1e9 };
        assert!((worn.slip_mm(&cfg) - cfg.slip_max_mm).abs() < 1e-9);
        assert!((worn.stiffness_factor(&cfg) - (1.0 - cfg.softening_max)).abs() < 1e-9);
    }
}
