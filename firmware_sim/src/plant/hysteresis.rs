//! Rate-independent hysteresis of the bending: internal friction of the
//! silicone as a Dahl element (docs/emulator.md, "Hysteresis").
//!
//! The friction moment is M_f = −H·z, opposing the bend's motion, with
//! H = `friction_fraction` × the pressure moment (losses grow with the strain),
//! and z ∈ [−1, 1] following the bend φ: dz/dφ = (sgn(φ̇) − z)/φ_s, so z
//! reverses within about `switch_rad` after the motion changes direction.
//! Integrated exactly per step: z ← s + (z − s)·e^(−|Δφ|/φ_s), s = sgn(Δφ).
//! Pressed against the bulb, the friction holds back the push while the finger
//! inflates and keeps it pushing while it deflates: at equal pressure the force
//! is higher deflating.
use crate::config::HysteresisConfig;

/// The Dahl friction state of one bend coordinate.
#[derive(Clone, Copy, Debug, Default)]
pub struct DahlFriction {
    /// Normalised friction state, −1 (moving back) to 1 (moving on).
    pub z: f64,
}

impl DahlFriction {
    /// Follow a bend change `d_phi` (rad) of one step.
    pub fn follow(&mut self, cfg: &HysteresisConfig, d_phi: f64) {
        if d_phi != 0.0 {
            let s = d_phi.signum();
            self.z = s + (self.z - s) * (-d_phi.abs() / cfg.switch_rad).exp();
        }
    }

    /// Friction moment for a pressure drive `drive` (rad of bend, in units of the bending stiffness).
    pub fn moment(&self, cfg: &HysteresisConfig, drive: f64) -> f64 {
        -cfg.friction_fraction * drive.abs() * self.z
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn opposes_motion_and_reverses_with_it() {
        let cfg = HysteresisConfig::default();
        let mut f = DahlFriction::default();
        for _ in 0..100 {
            f.follow(&cfg, 0.001);
        }
        assert!(f.z > 0.99 && f.moment(&cfg, 1.0) < 0.0, "bending on: resists");
        for _ in 0..100 {
            f.follow(&cfg, -0.001);
        }
        assert!(f.z < -0.99 && f.moment(&cfg, 1.0) > 0.0, "bending back: resists that");
        let z = f.z;
        f.follow(&cfg, 0.0);
        assert_eq!(f.z, z, "at rest the state holds");
    }
}
