//! PneuNet finger bending, as two constant-curvature halves (proximal,
//! distal). Per half, the moment balance: the pressure moment (uniform along
//! the finger) against the elastic moment, stiffening as it bends
//! (K(φ) = φ + aφ³ of the half's curvature as a whole-finger angle φ), and
//! the contact forces' moments, with second-order dynamics. A creeping
//! (viscoelastic) share of the drive gives rate-dependent hysteresis. Free,
//! both halves bend alike (constant curvature); against the bulb they differ:
//! the finger bows and keeps responding to pressure.
use super::geometry::Bend;
use super::hysteresis::DahlFriction;
use crate::config::{FingerConfig, HysteresisConfig};

/// One unit's fabrication: the nominal parameters times its spread factors.
#[derive(Clone, Copy, Debug)]
pub struct FingerParams {
    pub gain_rad_per_kpa: f64,
    pub stiffening: f64,
    pub omega: f64,
    pub damping_ratio: f64,
    pub creep_fraction: f64,
    pub creep_tau_s: f64,
    /// Elastic moment per rad of whole-finger bend (EI/L), N·mm/rad.
    pub bending_stiffness_nmm: f64,
}

impl FingerParams {
    /// `factors`: relative deviations of gain, stiffening, natural frequency and bending stiffness.
    pub fn from_config(cfg: &FingerConfig, factors: [f64; 4]) -> FingerParams {
        FingerParams {
            gain_rad_per_kpa: cfg.gain_rad_per_kpa * factors[0],
            stiffening: cfg.stiffening * factors[1],
            omega: std::f64::consts::TAU * cfg.natural_hz * factors[2],
            damping_ratio: cfg.damping_ratio,
            creep_fraction: cfg.creep_fraction,
            creep_tau_s: cfg.creep_tau_s,
            bending_stiffness_nmm: cfg.bending_stiffness_nmm_per_rad * factors[3],
        }
    }
}

pub struct Finger {
    pub params: FingerParams,
    /// Bending angle of each half, rad.
    pub bend: Bend,
    /// Its rate, rad/s.
    pub rate: Bend,
    /// Slow (creeping) share of the pressure, kPa.
    creep_kpa: f64,
    /// Internal friction of the silicone (rate-independent hysteresis); None: frictionless.
    friction: Option<HysteresisConfig>,
    /// Its state per half (proximal, distal).
    dahl: [DahlFriction; 2],
}

impl Finger {
    pub fn new(params: FingerParams) -> Finger {
        Finger {
            params,
            bend: Bend::default(),
            rate: Bend::default(),
            creep_kpa: 0.0,
            friction: None,
            dahl: [DahlFriction::default(); 2],
        }
    }

    /// The same finger with the silicone's internal friction (plant::hysteresis).
    pub fn with_friction(mut self, cfg: &HysteresisConfig) -> Finger {
        self.friction = (cfg.friction_fraction > 0.0).then(|| cfg.clone());
        self
    }

    /// Bending angle of the whole finger, rad.
    pub fn theta(&self) -> f64 {
        self.bend.total()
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

    /// Advance one plant step under pressure `p_kpa`, with the contact forces'
    /// generalised moments on the proximal and distal bend (N·mm; 0 when free).
    pub fn step(&mut self, p_kpa: f64, dt: f64, contact_nmm: [f64; 2]) {
        let p = &self.params;
        self.creep_kpa += (p_kpa - self.creep_kpa) * (1.0 - (-dt / p.creep_tau_s).exp());
        let effective = (1.0 - p.creep_fraction) * p_kpa + p.creep_fraction * self.creep_kpa;
        let drive = p.gain_rad_per_kpa * effective;
        // Per half, in units of the bending stiffness: inertia 2/ω² (so that a
        // uniform bend has the whole finger's natural frequency ω), elastic
        // moment K(2θᵢ) (the half's curvature as a whole-finger angle).
        let (w2, c) = (0.5 * p.omega * p.omega, 2.0 * p.damping_ratio * p.omega);
        let inv_k = 1.0 / p.bending_stiffness_nmm;
        let friction = match &self.friction {
            Some(h) => [self.dahl[0].moment(h, drive), self.dahl[1].moment(h, drive)],
            None => [0.0; 2],
        };
        let accel_prox = w2
            * (drive - self.stiffness(2.0 * self.bend.proximal)
                + friction[0]
                + contact_nmm[0] * inv_k)
            - c * self.rate.proximal;
        let accel_dist = w2
            * (drive - self.stiffness(2.0 * self.bend.distal) + friction[1] + contact_nmm[1] * inv_k)
            - c * self.rate.distal;
        // Semi-implicit Euler: velocity first, then position (stable for ω·dt ≪ 1).
        self.rate.proximal += accel_prox * dt;
        self.rate.distal += accel_dist * dt;
        self.bend.proximal += self.rate.proximal * dt;
        self.bend.distal += self.rate.distal * dt;
        if let Some(h) = &self.friction {
            self.dahl[0].follow(h, self.rate.proximal * dt);
            self.dahl[1].follow(h, self.rate.distal * dt);
        }
    }

    /// Hold the finger still in shape `bend` (the bulb placed over it).
    pub fn place(&mut self, bend: Bend) {
        self.bend = bend;
        self.rate = Bend::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn finger() -> Finger {
        Finger::new(FingerParams::from_config(
            &FingerConfig::default(),
            [1.0; 4],
        ))
    }

    #[test]
    fn settles_at_the_static_angle_with_constant_curvature() {
        let mut f = finger();
        for _ in 0..20_000 {
            f.step(200.0, 0.001, [0.0; 2]);
        }
        assert!((f.theta() - f.static_angle(200.0)).abs() < 1e-3);
        assert!(
            (f.bend.proximal - f.bend.distal).abs() < 1e-9,
            "free: both halves alike"
        );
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
            f.step(p, 0.001, [0.0; 2]);
            if k == 1000 {
                up = f.theta();
            }
        }
        for k in (0..2000).rev() {
            let p = 0.1 * k as f64;
            f.step(p, 0.001, [0.0; 2]);
            if k == 1000 {
                down = f.theta();
            }
        }
        assert!(down > up + 0.01, "up {up} down {down}");
    }

    #[test]
    fn a_moment_on_the_distal_half_bows_the_finger() {
        // A restoring moment on the distal half only (a force near the tip
        // pushing it back) leaves the proximal half to bend as before.
        let mut f = finger();
        let k = f.params.bending_stiffness_nmm;
        for _ in 0..20_000 {
            f.step(200.0, 0.001, [0.0, -0.5 * k]);
        }
        let free_half = 0.5 * f.static_angle(200.0);
        assert!((f.bend.proximal - free_half).abs() < 1e-3);
        assert!(f.bend.distal < free_half - 0.1, "{:?}", f.bend);
    }
}
