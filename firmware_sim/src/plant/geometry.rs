//! Kinematics of a finger's inextensible layer, piecewise constant curvature:
//! two halves (proximal, distal), each a circular arc. Positions live in the
//! finger's bending plane, (u, w) in mm: u from the base towards the gripper
//! axis, w downwards; the gripper frame has its origin at the holder centre,
//! z up, fingers hanging down (−z) from a circle of `mount_radius`.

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
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Dot product in the bending plane.
pub fn dot2(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

/// A finger's shape: the bending angle of each half, rad. Free bending keeps
/// them equal (constant curvature); a blocked tip lets them differ (the finger bows).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Bend {
    pub proximal: f64,
    pub distal: f64,
}

impl Bend {
    /// Constant curvature: the whole finger bent by `theta`.
    pub fn uniform(theta: f64) -> Bend {
        Bend {
            proximal: 0.5 * theta,
            distal: 0.5 * theta,
        }
    }

    /// Bending angle of the whole finger (tip orientation), rad: what a flex
    /// sensor along the finger integrates.
    pub fn total(&self) -> f64 {
        self.proximal + self.distal
    }

    pub fn scaled(&self, k: f64) -> Bend {
        Bend {
            proximal: k * self.proximal,
            distal: k * self.distal,
        }
    }
}

/// End of an arc of length `len` bent by `angle`, in the arc's own frame
/// (`along` its start heading, `across` towards the bend), and the
/// derivatives of both with respect to the angle.
struct Arc {
    across: f64,
    along: f64,
    d_across: f64,
    d_along: f64,
}

fn arc(angle: f64, len: f64) -> Arc {
    if angle.abs() < 1e-3 {
        return arc_series(angle, len);
    }
    let (s, c) = angle.sin_cos();
    arc_with(angle, len, s, c)
}

/// Series to O(angle⁴): no 0/0 at a straight finger.
fn arc_series(angle: f64, len: f64) -> Arc {
    let a2 = angle * angle;
    Arc {
        across: len * angle * (0.5 - a2 / 24.0),
        along: len * (1.0 - a2 / 6.0),
        d_across: len * (0.5 - a2 / 8.0),
        d_along: -len * angle / 3.0,
    }
}

/// [`arc`] with the angle's sine and cosine already known.
fn arc_with(angle: f64, len: f64, s: f64, c: f64) -> Arc {
    if angle.abs() < 1e-3 {
        return arc_series(angle, len);
    }
    let inv = 1.0 / angle;
    Arc {
        across: len * (1.0 - c) * inv,
        along: len * s * inv,
        d_across: len * (angle * s - (1.0 - c)) * inv * inv,
        d_along: len * (angle * c - s) * inv * inv,
    }
}

/// A point of the inextensible layer in the bending plane (u, w), mm, and its
/// Jacobian: how it moves per rad of each half's bend (mm/rad).
#[derive(Clone, Copy, Debug)]
pub struct PlanarPoint {
    pub pos: [f64; 2],
    pub d_proximal: [f64; 2],
    pub d_distal: [f64; 2],
}

impl PlanarPoint {
    /// Velocity of this material point for bend rates `rate`, mm/s.
    pub fn velocity(&self, rate: Bend) -> [f64; 2] {
        [
            self.d_proximal[0] * rate.proximal + self.d_distal[0] * rate.distal,
            self.d_proximal[1] * rate.proximal + self.d_distal[1] * rate.distal,
        ]
    }

    /// Generalised forces (N·mm on each half's bend) of a force `f` (N, plane) acting here.
    pub fn moments(&self, f: [f64; 2]) -> [f64; 2] {
        [dot2(self.d_proximal, f), dot2(self.d_distal, f)]
    }
}

/// Which half of a finger.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Half {
    Proximal,
    Distal,
}

/// Where the distal half starts: its position, its heading and the normal
/// towards the bend, with their derivatives on the proximal bend.
struct DistalStart {
    pos: [f64; 2],
    d_pos: [f64; 2],
    heading: [f64; 2],
    normal: [f64; 2],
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
        FingerFrame {
            base: [mount_radius * c, mount_radius * s, 0.0],
            inward: [-c, -s, 0.0],
            length,
        }
    }

    /// Length of each half, mm.
    pub fn half_length(&self) -> f64 {
        0.5 * self.length
    }

    /// The finger bent to `bend`, ready for point queries.
    pub fn shape(&self, bend: Bend) -> Shape {
        let half = self.half_length();
        let (s, c) = bend.proximal.sin_cos();
        let p = arc_with(bend.proximal, half, s, c);
        let distal = DistalStart {
            pos: [p.across, p.along],
            d_pos: [p.d_across, p.d_along],
            heading: [s, c],
            normal: [c, -s],
        };
        Shape { bend, half, distal }
    }

    /// Point at arc length `s` (mm from the base) with its Jacobian.
    pub fn planar(&self, bend: Bend, s: f64) -> PlanarPoint {
        self.shape(bend).planar(s)
    }

    /// A plane point (u, w) in the gripper frame, mm.
    pub fn to_gripper(&self, p: [f64; 2]) -> [f64; 3] {
        [
            self.base[0] + p[0] * self.inward[0],
            self.base[1] + p[0] * self.inward[1],
            self.base[2] - p[1],
        ]
    }

    /// A plane vector (u, w) as a gripper-frame vector.
    pub fn vector_to_gripper(&self, v: [f64; 2]) -> [f64; 3] {
        [v[0] * self.inward[0], v[0] * self.inward[1], -v[1]]
    }

    /// A gripper-frame point in this finger's plane coordinates (its off-plane part dropped).
    pub fn to_plane(&self, p: [f64; 3]) -> [f64; 2] {
        let rel = sub(p, self.base);
        [rel[0] * self.inward[0] + rel[1] * self.inward[1], -rel[2]]
    }

    /// Point at arc length `s` (mm) in the gripper frame.
    pub fn point(&self, bend: Bend, s: f64) -> [f64; 3] {
        self.to_gripper(self.planar(bend, s).pos)
    }

    /// Tip position.
    pub fn tip(&self, bend: Bend) -> [f64; 3] {
        self.point(bend, self.length)
    }
}

/// A finger's shape with the start of its distal half worked out once, for
/// many point queries (contact, markers) in the same plant step.
pub struct Shape {
    bend: Bend,
    half: f64,
    distal: DistalStart,
}

impl Shape {
    /// Where the distal half starts (the finger's middle), plane coordinates, mm.
    pub fn middle(&self) -> [f64; 2] {
        self.distal.pos
    }

    /// Point at arc length `s` (mm from the base) with its Jacobian.
    pub fn planar(&self, s: f64) -> PlanarPoint {
        let (half, bend) = (self.half, self.bend);
        if s <= half {
            let r = s / half;
            let a = arc(bend.proximal * r, s);
            return PlanarPoint {
                pos: [a.across, a.along],
                d_proximal: [r * a.d_across, r * a.d_along],
                d_distal: [0.0, 0.0],
            };
        }
        let st = &self.distal;
        let (d, n) = (st.heading, st.normal);
        let s2 = s - half;
        let r = s2 / half;
        let a = arc(bend.distal * r, s2);
        PlanarPoint {
            pos: [
                st.pos[0] + a.along * d[0] + a.across * n[0],
                st.pos[1] + a.along * d[1] + a.across * n[1],
            ],
            // d(heading)/dθ₁ = normal, d(normal)/dθ₁ = −heading: the distal half turns with the proximal end.
            d_proximal: [
                st.d_pos[0] + a.along * n[0] - a.across * d[0],
                st.d_pos[1] + a.along * n[1] - a.across * d[1],
            ],
            d_distal: [
                r * (a.d_along * d[0] + a.d_across * n[0]),
                r * (a.d_along * d[1] + a.d_across * n[1]),
            ],
        }
    }

    /// Arc length (mm from the base) of the point of `half` nearest to `target`
    /// (plane coordinates): closed form on the half's circle, clamped to its ends.
    pub fn nearest_on(&self, half: Half, target: [f64; 2]) -> f64 {
        let len = self.half;
        let (start, heading, normal, angle, s0) = match half {
            Half::Proximal => ([0.0, 0.0], [0.0, 1.0], [1.0, 0.0], self.bend.proximal, 0.0),
            Half::Distal => (
                self.distal.pos,
                self.distal.heading,
                self.distal.normal,
                self.bend.distal,
                len,
            ),
        };
        let rel = [target[0] - start[0], target[1] - start[1]];
        let kappa = angle / len;
        let s = if kappa.abs() < 1e-9 {
            dot2(rel, heading).clamp(0.0, len)
        } else {
            // The arc is centre + (1/κ)(−normal·cos ψ + heading·sin ψ), ψ = κ·s.
            let centre = [normal[0] / kappa, normal[1] / kappa];
            let e = [rel[0] - centre[0], rel[1] - centre[1]];
            let sg = kappa.signum();
            let psi = (sg * dot2(e, heading)).atan2(-sg * dot2(e, normal));
            let (lo, hi) = (angle.min(0.0), angle.max(0.0));
            // The distance is unimodal in ψ around the circle: outside the arc
            // the nearer end is the one angularly closer to ψ.
            let psi = if (lo..=hi).contains(&psi) {
                psi
            } else if (psi - lo).cos() >= (psi - hi).cos() {
                lo
            } else {
                hi
            };
            (psi / kappa).clamp(0.0, len)
        };
        s0 + s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_and_quarter_circle() {
        let f = FingerFrame::new(0, 3, 30.0, 100.0);
        let t = f.tip(Bend::default());
        assert!((t[0] - 30.0).abs() < 1e-9 && (t[2] + 100.0).abs() < 1e-9);
        // 90° of constant curvature: the tip is r = L/(π/2) inwards and down.
        let r = 100.0 / std::f64::consts::FRAC_PI_2;
        let t = f.tip(Bend::uniform(std::f64::consts::FRAC_PI_2));
        assert!((t[0] - (30.0 - r)).abs() < 1e-9 && (t[2] + r).abs() < 1e-9);
        // Inextensible, also when the halves differ: the polyline length stays L.
        for bend in [
            Bend::uniform(2.0),
            Bend {
                proximal: 0.3,
                distal: 1.4,
            },
            Bend {
                proximal: 0.9,
                distal: -0.2,
            },
        ] {
            let pts: Vec<_> = (0..=1000)
                .map(|k| f.point(bend, 100.0 * k as f64 / 1000.0))
                .collect();
            let len: f64 = pts.windows(2).map(|w| norm(sub(w[1], w[0]))).sum();
            assert!((len - 100.0).abs() < 1e-3, "{bend:?}: {len}");
        }
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let f = FingerFrame::new(1, 3, 60.0, 100.0);
        let h = 1e-6;
        for bend in [
            Bend::default(),
            Bend {
                proximal: 0.4,
                distal: 0.9,
            },
            Bend {
                proximal: 1.2,
                distal: -0.3,
            },
        ] {
            for s in [20.0, 50.0, 75.0, 100.0] {
                let p = f.planar(bend, s);
                let dp = f
                    .planar(
                        Bend {
                            proximal: bend.proximal + h,
                            ..bend
                        },
                        s,
                    )
                    .pos;
                let dd = f
                    .planar(
                        Bend {
                            distal: bend.distal + h,
                            ..bend
                        },
                        s,
                    )
                    .pos;
                for k in 0..2 {
                    assert!(
                        ((dp[k] - p.pos[k]) / h - p.d_proximal[k]).abs() < 1e-4,
                        "{bend:?} s {s}"
                    );
                    assert!(
                        ((dd[k] - p.pos[k]) / h - p.d_distal[k]).abs() < 1e-4,
                        "{bend:?} s {s}"
                    );
                }
            }
        }
    }

    #[test]
    fn nearest_point_agrees_with_a_search() {
        let f = FingerFrame::new(0, 3, 60.0, 100.0);
        let targets = [[60.0, 75.0], [20.0, 95.0], [-10.0, 30.0], [80.0, 120.0]];
        for bend in [
            Bend::default(),
            Bend {
                proximal: 0.4,
                distal: 1.1,
            },
            Bend {
                proximal: 0.8,
                distal: -0.4,
            },
            Bend::uniform(4.0),
        ] {
            for half in [Half::Proximal, Half::Distal] {
                for t in targets {
                    let dist = |s: f64| {
                        let p = f.planar(bend, s).pos;
                        (p[0] - t[0]).hypot(p[1] - t[1])
                    };
                    let s0 = if half == Half::Proximal { 0.0 } else { 50.0 };
                    let best = (0..=5000)
                        .map(|k| dist(s0 + 50.0 * k as f64 / 5000.0))
                        .fold(f64::INFINITY, f64::min);
                    let s = f.shape(bend).nearest_on(half, t);
                    assert!((s0..=s0 + 50.0).contains(&s));
                    assert!(
                        dist(s) <= best + 1e-6,
                        "{bend:?} {half:?} {t:?}: {} vs {best}",
                        dist(s)
                    );
                }
            }
        }
    }

    #[test]
    fn plane_and_gripper_frames_round_trip() {
        let f = FingerFrame::new(2, 3, 60.0, 100.0);
        let p = [12.5, 70.0];
        let q = f.to_plane(f.to_gripper(p));
        assert!((q[0] - p[0]).abs() < 1e-12 && (q[1] - p[1]).abs() < 1e-12);
        // The gripper axis is 60 mm inwards of every base.
        let axis = f.to_plane([0.0, 0.0, -75.0]);
        assert!((axis[0] - 60.0).abs() < 1e-9 && (axis[1] - 75.0).abs() < 1e-9);
    }
}
