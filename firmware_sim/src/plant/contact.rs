//! Compliant contact of a finger with the rigid bulb of Tip Contact.
//!
//! The finger's soft pad indents by δ where its inextensible layer reaches
//! inside the bulb (the nearest point of each half to the bulb centre: the
//! tip first, then, as the finger curls on, a point further back: the contact
//! rolls). Normal force: Hunt–Crossley, F_n = k·δⁿ·(1 + α·δ̇) (Hertz for
//! n = 1.5). Tangential: an elastic stick spring on the slip of the material
//! point, capped by Coulomb friction μ·F_n (then it slides). The forces act on
//! the finger's bending through the point's Jacobian (moment balance).
use super::geometry::{dot2, Bend, FingerFrame, Half, PlanarPoint, Shape};
use crate::config::ContactConfig;

/// The contact law's parameters (from `[contact]`).
#[derive(Clone, Copy, Debug)]
pub struct ContactLaw {
    /// k of k·δⁿ, N/mmⁿ.
    pub stiffness: f64,
    /// n of k·δⁿ.
    pub exponent: f64,
    /// Hunt–Crossley α, s/mm.
    pub damping_s_per_mm: f64,
    /// Stick stiffness against slip, N/mm.
    pub tangential_n_per_mm: f64,
    /// Coulomb coefficient.
    pub friction: f64,
}

impl ContactLaw {
    pub fn from_config(c: &ContactConfig) -> ContactLaw {
        ContactLaw {
            stiffness: c.normal_stiffness,
            exponent: c.normal_exponent,
            damping_s_per_mm: c.normal_damping_s_per_mm,
            tangential_n_per_mm: c.tangential_stiffness_n_per_mm,
            friction: c.friction,
        }
    }

    /// Normal force for indentation `delta` (mm) growing at `delta_rate` (mm/s), N (never pulls).
    pub fn normal_force(&self, delta: f64, delta_rate: f64) -> f64 {
        let elastic = if self.exponent == 1.5 {
            self.stiffness * delta * delta.sqrt()
        } else {
            self.stiffness * delta.powf(self.exponent)
        };
        (elastic * (1.0 + self.damping_s_per_mm * delta_rate)).max(0.0)
    }
}

/// One finger–bulb contact as it acts now.
#[derive(Clone, Copy, Debug, Default)]
pub struct ContactForce {
    /// Contact point on the finger, plane coordinates (u, w), mm.
    pub point: [f64; 2],
    /// Force of the bulb on the finger, plane components (u, w), N.
    pub force: [f64; 2],
    /// Its normal part, N.
    pub normal_n: f64,
    /// Its generalised forces on the proximal and distal bend, N·mm.
    pub moments: [f64; 2],
}

/// The bulb as one finger sees it: a circle in the finger's plane, and the
/// slip state of a contact on each half.
#[derive(Clone, Debug)]
pub struct BulbContact {
    /// Bulb centre in the finger's plane (u, w), mm, as the finger meets it
    /// now: the placed centre less the fingertip's slide along it (plant::wear).
    centre: [f64; 2],
    /// Where the bulb was placed, in the finger's plane, mm.
    placed: [f64; 2],
    radius: f64,
    /// Stick-spring elongation per half (proximal, distal), mm.
    slip_mm: [f64; 2],
    /// The contacts acting now (proximal, distal half).
    pub active: [Option<ContactForce>; 2],
}

impl BulbContact {
    pub fn new(frame: &FingerFrame, centre: [f64; 3], radius: f64) -> BulbContact {
        let placed = frame.to_plane(centre);
        BulbContact {
            centre: placed,
            placed,
            radius,
            slip_mm: [0.0; 2],
            active: [None; 2],
        }
    }

    /// The fingertip has slid `slip_mm` past the bulb in the direction
    /// `along` (unit, plane): the finger meets the bulb that much further on,
    /// as if the bulb had receded by that much ahead of the tip.
    pub fn set_slip(&mut self, along: [f64; 2], slip_mm: f64) {
        self.centre = [
            self.placed[0] + slip_mm * along[0],
            self.placed[1] + slip_mm * along[1],
        ];
    }

    /// Unit direction in which the tip moves, at the point where `bend`
    /// touches the bulb, as the finger bends on: where a slide takes it (the
    /// tip creeps past the bulb, the finger curls on).
    pub fn slide_direction(&self, frame: &FingerFrame, bend: Bend) -> [f64; 2] {
        let shape = frame.shape(bend);
        let p = shape.planar(shape.nearest_on(Half::Distal, self.centre));
        let v = p.velocity(Bend {
            proximal: 1.0,
            distal: 1.0,
        });
        let n = v[0].hypot(v[1]).max(1e-9);
        [v[0] / n, v[1] / n]
    }

    /// Total normal force of the bulb on the finger now, N.
    pub fn normal_n(&self) -> f64 {
        self.active.iter().flatten().map(|c| c.normal_n).sum()
    }

    /// Deepest indentation of the finger into the bulb now, mm (≤ 0: no contact).
    pub fn indentation(&self, frame: &FingerFrame, bend: Bend) -> f64 {
        let shape = frame.shape(bend);
        [Half::Proximal, Half::Distal]
            .iter()
            .map(|&h| {
                let p = shape.planar(shape.nearest_on(h, self.centre)).pos;
                self.radius - (p[0] - self.centre[0]).hypot(p[1] - self.centre[1])
            })
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// Evaluate both halves' contacts for the shape `bend` moving at `rate`,
    /// advance their slip by `dt`; returns the total generalised force, N·mm.
    pub fn update(
        &mut self,
        law: &ContactLaw,
        shape: &Shape,
        rate: Bend,
        dt: f64,
        half_len: f64,
    ) -> [f64; 2] {
        let mut moments = [0.0; 2];
        for (k, half) in [Half::Proximal, Half::Distal].into_iter().enumerate() {
            self.active[k] = None;
            // Cheap reject: the half cannot reach the bulb from where it starts.
            let start = if half == Half::Proximal {
                [0.0, 0.0]
            } else {
                shape.middle()
            };
            let (du, dw, reach) = (
                start[0] - self.centre[0],
                start[1] - self.centre[1],
                self.radius + half_len,
            );
            if du * du + dw * dw > reach * reach {
                self.slip_mm[k] = 0.0;
                continue;
            }
            let point = shape.planar(shape.nearest_on(half, self.centre));
            match self.force_at(law, &point, rate, dt, k) {
                Some(c) => {
                    moments[0] += c.moments[0];
                    moments[1] += c.moments[1];
                    self.active[k] = Some(c);
                }
                None => self.slip_mm[k] = 0.0,
            }
        }
        moments
    }

    fn force_at(
        &mut self,
        law: &ContactLaw,
        point: &PlanarPoint,
        rate: Bend,
        dt: f64,
        k: usize,
    ) -> Option<ContactForce> {
        let rel = [point.pos[0] - self.centre[0], point.pos[1] - self.centre[1]];
        let dist = (rel[0] * rel[0] + rel[1] * rel[1]).sqrt(); // not hypot: slow, and mm never overflow
        let delta = self.radius - dist;
        if delta <= 0.0 || dist < 1e-9 {
            return None;
        }
        let normal = [rel[0] / dist, rel[1] / dist]; // outward from the bulb
        let tangent = [-normal[1], normal[0]];
        let v = point.velocity(rate);
        let normal_n = law.normal_force(delta, -dot2(v, normal));
        // Stick spring on the material point's slip, saturating at Coulomb friction.
        self.slip_mm[k] += dot2(v, tangent) * dt;
        let mut tangential = -law.tangential_n_per_mm * self.slip_mm[k];
        let limit = law.friction * normal_n;
        if tangential.abs() > limit {
            tangential = limit.copysign(tangential);
            self.slip_mm[k] = -tangential / law.tangential_n_per_mm;
        }
        let force = [
            normal_n * normal[0] + tangential * tangent[0],
            normal_n * normal[1] + tangential * tangent[1],
        ];
        Some(ContactForce {
            point: point.pos,
            force,
            normal_n,
            moments: point.moments(force),
        })
    }

    /// Magnitude of the bulb's total force on the finger, N.
    pub fn force_magnitude(&self) -> f64 {
        let mut f = [0.0; 2];
        for c in self.active.iter().flatten() {
            f[0] += c.force[0];
            f[1] += c.force[1];
        }
        f[0].hypot(f[1])
    }

    /// Forget the contacts (the bulb is placed anew).
    pub fn reset(&mut self) {
        self.slip_mm = [0.0; 2];
        self.active = [None; 2];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn law() -> ContactLaw {
        ContactLaw::from_config(&ContactConfig::default())
    }

    #[test]
    fn hertz_normal_force_stiffens_and_never_pulls() {
        let l = law();
        let (f1, f2) = (l.normal_force(1.0, 0.0), l.normal_force(2.0, 0.0));
        assert!((f2 / f1 - 2f64.powf(1.5)).abs() < 1e-9, "F ∝ δ^1.5");
        assert!(
            l.normal_force(1.0, 10.0) > f1,
            "pressing in adds damping force"
        );
        assert_eq!(l.normal_force(1.0, -1e6), 0.0, "a fast release never pulls");
        let linear = ContactLaw { exponent: 1.0, ..l };
        assert!(
            (linear.normal_force(2.0, 0.0) - 2.0 * linear.normal_force(1.0, 0.0)).abs() < 1e-12
        );
    }

    #[test]
    fn a_straight_finger_misses_a_bulb_in_its_path_and_a_bent_one_touches_it() {
        let frame = FingerFrame::new(0, 3, 60.0, 100.0);
        let mut bulb = BulbContact::new(&frame, [0.0, 0.0, -75.0], 20.0);
        assert!(bulb.indentation(&frame, Bend::default()) < 0.0);
        let bent = Bend::uniform(1.2);
        assert!(bulb.indentation(&frame, bent) > 0.0);
        let m = bulb.update(&law(), &frame.shape(bent), Bend::default(), 1e-3, 50.0);
        let c = bulb.active[1].expect("the distal half touches");
        assert!(
            bulb.active[0].is_none(),
            "the proximal half is far from the bulb"
        );
        // The bulb pushes the finger back: it opposes further bending of both halves.
        assert!(m[0] < 0.0 && m[1] < 0.0, "{m:?}");
        assert!(
            c.normal_n > 0.0
                && (bulb.force_magnitude() - c.force[0].hypot(c.force[1])).abs() < 1e-12
        );
    }

    #[test]
    fn friction_sticks_then_slides() {
        let frame = FingerFrame::new(0, 3, 60.0, 100.0);
        let l = law();
        let mut bulb = BulbContact::new(&frame, [0.0, 0.0, -75.0], 20.0);
        let bent = Bend::uniform(1.2);
        // A slow slip: the stick spring carries a tangential force below μ·F_n.
        bulb.update(
            &l,
            &frame.shape(bent),
            Bend {
                proximal: 0.0,
                distal: 0.01,
            },
            1e-3,
            50.0,
        );
        let c = bulb.active[1].unwrap();
        let tangential = |c: &ContactForce| {
            let n = c.normal_n;
            let f = c.force;
            ((f[0] * f[0] + f[1] * f[1]) - n * n).max(0.0).sqrt()
        };
        assert!(tangential(&c) > 0.0 && tangential(&c) < l.friction * c.normal_n);
        // A long slip saturates at Coulomb friction.
        for _ in 0..10_000 {
            bulb.update(
                &l,
                &frame.shape(bent),
                Bend {
                    proximal: 0.0,
                    distal: 1.0,
                },
                1e-3,
                50.0,
            );
        }
        let c = bulb.active[1].unwrap();
        assert!(
            (tangential(&c) - l.friction * c.normal_n).abs() < 1e-6 * c.normal_n.max(1.0),
            "{c:?} t {}",
            tangential(&c)
        );
    }
}
