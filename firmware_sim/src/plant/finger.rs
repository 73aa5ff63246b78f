//! PneuNet finger bending: pressure drives the bending angle through second-
//! order dynamics with nonlinear stiffening (K(θ) = θ + aθ³) and a creeping
//! (viscoelastic) share of the drive, which gives rate-dependent hysteresis.
//! In Tip Contact the bulb stops the tip and the excess drive becomes force.
use crate::config::FingerConfig;

/// One unit's fabrication: the nominal parameters times its spread factors.
#[derive(Clone, Copy, Debug)]
pub struct FingerParams {
    pub gain_rad_per_kpa: f64,
    pub stiffening: f64,
    pub omega: f64,
    pub damping_ratio: f64,
    pub creep_fraction: f64,
    pub creep_tau_s: f64,
}

impl FingerParams {
    /// `factors`: relative deviations of gain, stiffening and natural frequency.
    pub fn from_config(cfg: &FingerConfig, factors: [f64; 3]) -> FingerParams {
        FingerParams {
            gain_rad_per_kpa: cfg.gain_rad_per_kpa * factors[0],
            stiffening: cfg.stiffening * factors[1],
            omega: std::f64::consts::TAU * cfg.natural_hz * factors[2],
            damping_ratio: cfg.damping_ratio,
            creep_fraction: cfg.creep_fraction,
            creep_tau_s: cfg.creep_tau_s,
        }
    }
}

pub struct Finger {
    pub params: FingerParams,
    /// Bending angle of the whole finger, rad.
    pub theta: f64,
    /// dθ/dt, rad/s.
    pub theta_dot: f64,
    /// Slow (creeping) share of the pressure, kPa.
    creep_kpa: f64,
    /// Angle at which the bulb stops the tip (None in Free Bending or out of reach).
    pub contact_theta: Option<f64>,
    /// Tip contact force magnitude, N (0 when free).
    pub contact_force_n: f64,
}

impl Finger {
    pub fn new(params: FingerParams) -> Finger {
        Finger { params, theta: 0.0, theta_dot: 0.0, creep_kpa: 0.0, contact_theta: None, contact_force_n: 0.0 }
    }

    /// Elastic restoring "drive" of a bend: K(θ) = θ + aθ³ (stiffens as it bends).
    pub fn stiffness(&self, theta: f64) -> f64 {
        theta + self.params.stiffening * theta * theta * theta
    }

    /// Angle the finger settles at under a constant pressure (free bending).
    pub fn static_angle(&self, p_kpa: f64) -> f64 {
        let drive = self.params.gain_rad_per_kpa * p_kpa;
        // K is monotonic: Newton from the linear guess converges in a few steps.
        let mut theta = drive;
        for _ in 0..30 {
            let a = self.params.stiffening;
            theta -= (self.stiffness(theta) - drive) / (1.0 + 3.0 * a * theta * theta);
        }
        theta
    }

    /// Advance one plant step under pressure `p_kpa`; `force_n_per_rad` turns the
    /// excess drive against the bulb into contact force.
    pub fn step(&mut self, p_kpa: f64, dt: f64, force_n_per_rad: f64) {
        let p = &self.params;
        self.creep_kpa += (p_kpa - self.creep_kpa) * (1.0 - (-dt / p.creep_tau_s).exp());
        let effective = (1.0 - p.creep_fraction) * p_kpa + p.creep_fraction * self.creep_kpa;
        let drive = p.gain_rad_per_kpa * effective;
        // Semi-implicit Euler: velocity first, then position (stable for ω·dt ≪ 1).
        let accel = p.omega * p.omega * (drive - self.stiffness(self.theta)) - 2.0 * p.damping_ratio * p.omega * self.theta_dot;
        self.theta_dot += accel * dt;
        self.theta += self.theta_dot * dt;
        self.contact_force_n = 0.0;
        if let Some(stop) = self.contact_theta {
            if self.theta >= stop {
                // The rigid bulb stops the tip: an inelastic stop, the excess drive pushes.
                self.theta = stop;
                self.theta_dot = self.theta_dot.min(0.0);
                self.contact_force_n = force_n_per_rad * (drive - self.stiffness(stop)).max(0.0);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn finger() -> Finger {
        Finger::new(FingerParams::from_config(&FingerConfig::default(), [1.0; 3]))
    }

    #[test]
    fn settles_at_the_static_angle() {
        let mut f = finger();
        for _ in 0..20_000 {
            f.step(200.0, 0.001, 4.0);
        }
        assert!((f.theta - f.static_angle(200.0)).abs() < 1e-3);
        assert_eq!(f.contact_force_n, 0.0);
    }

    #[test]
    fn stiffening_makes_bending_sublinear() {
        let f = finger();
        let (a, b) = (f.static_angle(100.0), f.static_angle(200.0));
        assert!(b < 2.0 * a && b > a);
    }

    #[test]
    fn loading_and_unloading_differ_with_rate() {
        // Ramp up then down; the angle at the same pressure differs (hysteresis).
        let mut f = finger();
        let (mut up, mut down) = (0.0, 0.0);
        for k in 0..2000 {
            let p = 0.1 * k as f64;
            f.step(p, 0.001, 0.0);
            if k == 1000 {
                up = f.theta;
            }
        }
        for k in (0..2000).rev() {
            let p = 0.1 * k as f64;
            f.step(p, 0.001, 0.0);
            if k == 1000 {
                down = f.theta;
            }
        }
        assert!(down > up + 0.01, "up {up} down {down}");
    }

    #[test]
    fn the_bulb_stops_the_tip_and_builds_force() {
        let mut f = finger();
        f.contact_theta = Some(0.8);
        for _ in 0..5000 {
            f.step(250.0, 0.001, 10.0);
        }
        assert_eq!(f.theta, 0.8);
        assert!(f.contact_force_n > 10.0, "force {}", f.contact_force_n);
    }
}
