//! Constant-curvature kinematics of a finger's inextensible layer in the
//! gripper frame (mm): origin at the holder centre, z up, fingers hanging
//! down (−z) from a circle of `mount_radius` and bending towards the axis.

/// Vector helpers on `[f64; 3]`.
pub fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

pub fn scale(a: [f64; 3], k: f64) -> [f64; 3] {
    [a[0] * k, a[1] * k, a[2] * k]
}

pub fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

pub fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// Where one finger is mounted and which way it bends.
#[derive(Clone, Copy, Debug)]
pub struct FingerFrame {
    /// Base point on the holder, mm.
    pub base: [f64; 3],
    /// Unit vector from the base towards the gripper axis (the bending direction).
    pub inward: [f64; 3],
    /// Length of the inextensible layer, mm.
    pub length: f64,
}

impl FingerFrame {
    /// Finger `i` of `n`, at azimuth 360°·i/n.
    pub fn new(i: usize, n: usize, mount_radius: f64, length: f64) -> FingerFrame {
        let phi = std::f64::consts::TAU * i as f64 / n as f64;
        let (s, c) = phi.sin_cos();
        FingerFrame { base: [mount_radius * c, mount_radius * s, 0.0], inward: [-c, -s, 0.0], length }
    }

    /// Point at arc length `s` (mm) when the whole finger bends by `theta` rad.
    pub fn point(&self, theta: f64, s: f64) -> [f64; 3] {
        let kappa = theta / self.length;
        let (u, w) = if kappa.abs() < 1e-9 {
            (0.5 * kappa * s * s, s) // small-angle limit, no 0/0
        } else {
            let (sn, cs) = (kappa * s).sin_cos();
            ((1.0 - cs) / kappa, sn / kappa)
        };
        [self.base[0] + u * self.inward[0], self.base[1] + u * self.inward[1], self.base[2] - w]
    }

    /// Tip position.
    pub fn tip(&self, theta: f64) -> [f64; 3] {
        self.point(theta, self.length)
    }

    /// Smallest bending angle in (0, max_theta] at which the tip touches a sphere
    /// (centre, radius), if any: the contact angle of Tip Contact.
    pub fn contact_angle(&self, centre: [f64; 3], radius: f64, max_theta: f64) -> Option<f64> {
        let inside = |theta: f64| norm(sub(self.tip(theta), centre)) <= radius;
        if inside(0.0) {
            return Some(0.0);
        }
        let steps = 2000;
        let mut lo = 0.0;
        for k in 1..=steps {
            let hi = max_theta * k as f64 / steps as f64;
            if inside(hi) {
                let mut hi = hi;
                for _ in 0..50 {
                    let mid = 0.5 * (lo + hi);
                    if inside(mid) {
                        hi = mid;
                    } else {
                        lo = mid;
                    }
                }
                return Some(hi);
            }
            lo = hi;
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_and_quarter_circle() {
        let f = FingerFrame::new(0, 3, 30.0, 100.0);
        let t = f.tip(0.0);
        assert!((t[0] - 30.0).abs() < 1e-9 && (t[2] + 100.0).abs() < 1e-9);
        // 90°: the tip is r = L/(π/2) inwards and down.
        let r = 100.0 / std::f64::consts::FRAC_PI_2;
        let t = f.tip(std::f64::consts::FRAC_PI_2);
        assert!((t[0] - (30.0 - r)).abs() < 1e-9 && (t[2] + r).abs() < 1e-9);
        // Inextensible: the polyline length stays L.
        let theta = 2.0;
        let pts: Vec<_> = (0..=1000).map(|k| f.point(theta, 100.0 * k as f64 / 1000.0)).collect();
        let len: f64 = pts.windows(2).map(|w| norm(sub(w[1], w[0]))).sum();
        assert!((len - 100.0).abs() < 1e-3);
    }

    #[test]
    fn contact_angle_on_the_bulb() {
        let f = FingerFrame::new(1, 3, 60.0, 100.0);
        let centre = [0.0, 0.0, -95.0];
        let theta = f.contact_angle(centre, 20.0, 6.0).expect("the bulb is in reach");
        assert!((norm(sub(f.tip(theta), centre)) - 20.0).abs() < 1e-6);
        assert!(theta > 0.6 && theta < 1.2, "theta = {theta}");
        assert_eq!(f.contact_angle([0.0, 0.0, -300.0], 20.0, 6.0), None);
    }
}
