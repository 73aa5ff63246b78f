//! Motion capture of the finger markers: true positions by the fingers'
//! piecewise-constant-curvature kinematics, measured at the mocap rate with Gaussian noise and occasional
//! occlusions (a hidden marker keeps its last position and reads not visible).
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::geometry::{Bend, FingerFrame};
use super::rng::gauss;
use crate::config::MocapConfig;

pub struct Mocap {
    cfg: MocapConfig,
    markers_per_finger: usize,
    /// Measured positions, finger-major, mm.
    pub measured_mm: Vec<[f64; 3]>,
    pub visible: Vec<bool>,
    /// Mocap frames left for each occluded marker.
    hidden_frames: Vec<u32>,
    /// Index of the last mocap frame taken.
    frame: Option<u64>,
}

impl Mocap {
    pub fn new(cfg: &MocapConfig, n_fingers: usize, markers_per_finger: usize) -> Mocap {
        let n = n_fingers * markers_per_finger;
        Mocap {
            cfg: cfg.clone(),
            markers_per_finger,
            measured_mm: vec![[0.0; 3]; n],
            visible: vec![true; n],
            hidden_frames: vec![0; n],
            frame: None,
        }
    }

    /// Arc lengths of the markers along the inextensible layer, mm: evenly
    /// spaced, the last one at the tip.
    fn arc_length(&self, j: usize, length: f64) -> f64 {
        length * (j + 1) as f64 / self.markers_per_finger as f64
    }

    /// Take a new mocap frame if plant time `t_us` has entered one; returns true if it did.
    pub fn update(
        &mut self,
        t_us: u64,
        frames: &[FingerFrame],
        bends: &[Bend],
        planar: bool,
        rng: &mut ChaCha8Rng,
    ) -> bool {
        let frame = (t_us as f64 * self.cfg.rate_hz / 1e6).floor() as u64;
        if self.frame == Some(frame) {
            return false;
        }
        self.frame = Some(frame);
        let p_occlude = self.cfg.occlusion_rate_hz / self.cfg.rate_hz;
        let mean_frames = (self.cfg.occlusion_mean_s * self.cfg.rate_hz).max(1.0);
        for (f, (geom, &bend)) in frames.iter().zip(bends).enumerate() {
            let shape = geom.shape(bend);
            for j in 0..self.markers_per_finger {
                let k = f * self.markers_per_finger + j;
                if self.hidden_frames[k] > 0 {
                    self.hidden_frames[k] -= 1;
                    if self.hidden_frames[k] > 0 {
                        continue; // still hidden: stale position, not visible
                    }
                } else if p_occlude > 0.0 && rng.gen::<f64>() < p_occlude {
                    // Exponential duration, in whole frames.
                    let u: f64 = rng.gen::<f64>().max(1e-12);
                    self.hidden_frames[k] = ((-u.ln()) * mean_frames).ceil() as u32;
                    self.visible[k] = false;
                    continue;
                }
                let truth = geom.to_gripper(shape.planar(self.arc_length(j, geom.length)).pos);
                let sigma = self.cfg.noise_mm;
                let y = if planar {
                    truth[1]
                } else {
                    truth[1] + gauss(rng, sigma)
                };
                self.measured_mm[k] = [
                    truth[0] + gauss(rng, sigma),
                    y,
                    truth[2] + gauss(rng, sigma),
                ];
                self.visible[k] = true;
            }
        }
        true
    }
}
