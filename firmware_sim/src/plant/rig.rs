//! The whole rig: N regulators and fingers on the holder, their flex and
//! pressure sensors, the bulb of Tip Contact, the load cell and the mocap.
//!
//! It integrates with a fixed internal step (`plant.step_us`), so its state
//! at a given plant time never depends on how a caller slices time, and every
//! random draw comes from a seeded stream of its own.
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::contact::{BulbContact, ContactLaw};
use super::finger::{Finger, FingerParams};
use super::flex::FlexSensor;
use super::geometry::{add, cross, scale, sub, Bend, FingerFrame};
use super::load_cell::LoadCell;
use super::mocap::Mocap;
use super::pressure_sensor::PressureSensor;
use super::regulator::Regulator;
use super::rng::{gauss, stream, Stream};
use super::snapshot::RigSnapshot;
use super::wear::ContactWear;
use crate::config::{Behaviour, ConfigError, Robot, SimConfig};

/// The analog signals the PSoC's ADC can read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Analog {
    /// The sensor supply rail (before the board's supply divider).
    Supply,
    /// MPXH6400A output of channel i.
    Pressure(usize),
    /// Flex divider output of channel i.
    Flex(usize),
    /// ITV1030 monitor output of channel i.
    Monitor(usize),
}

pub struct Rig {
    cfg: SimConfig,
    step_us: u64,
    dt: f64,
    t_us: u64,
    frames: Vec<FingerFrame>,
    regulators: Vec<Regulator>,
    fingers: Vec<Finger>,
    flex: Vec<FlexSensor>,
    pressure: Vec<PressureSensor>,
    mocap: Mocap,
    load_cell: LoadCell,
    /// Regulator command voltage per channel (after the PWM output stage).
    input_v: Vec<f64>,
    behaviour: Behaviour,
    bulb_centre: [f64; 3],
    contact_law: ContactLaw,
    /// Finger and contact integration steps per plant step (a stiff contact needs several).
    finger_substeps: u32,
    /// Each finger's contact with the bulb (Tip Contact); None in Free Bending.
    contacts: Vec<Option<BulbContact>>,
    /// Each finger's accumulated contact wear (slip, softening, flex drift).
    wear: Vec<ContactWear>,
    /// Per finger, which way its tip slides along the bulb (plane unit vector).
    slide_along: Vec<[f64; 2]>,
    rng_load_cell: ChaCha8Rng,
    rng_mocap: ChaCha8Rng,
    bends: Vec<Bend>,
    snapshot: RigSnapshot,
}

impl Rig {
    /// A rig at rest (vented, straight fingers) at plant time 0.
    pub fn new(cfg: &SimConfig, seed: u64) -> Result<Rig, ConfigError> {
        cfg.validate()?;
        let n = cfg.n_channels();
        let mut fab = stream(cfg.fabrication_seed.unwrap_or(seed), Stream::Fabrication);
        let spread = cfg.finger.spread;
        // Fabrication spread: Gaussian (clipped to ±3σ) for the fingers and the
        // regulators' gain error, uniform within tolerance for the sensors.
        let factor = |rng: &mut ChaCha8Rng, s: f64| 1.0 + gauss(rng, s).clamp(-3.0 * s, 3.0 * s);
        let mut frames = Vec::new();
        let mut regulators = Vec::new();
        let mut fingers = Vec::new();
        let mut flex = Vec::new();
        let mut pressure = Vec::new();
        let dt = f64::from(cfg.plant.step_us) * 1e-6;
        for i in 0..n {
            frames.push(FingerFrame::new(
                i,
                n,
                cfg.finger.mount_radius_mm,
                cfg.finger.length_mm,
            ));
            let gain = 1.0 + cfg.regulator.gain_error_fs * fab.gen_range(-1.0..=1.0);
            regulators.push(Regulator::new(
                &cfg.regulator,
                cfg.plant.supply_kpa,
                gain,
                dt,
            ));
            let factors = [
                factor(&mut fab, spread),
                factor(&mut fab, spread),
                factor(&mut fab, spread),
                factor(&mut fab, spread),
            ];
            fingers.push(
                Finger::new(FingerParams::from_config(&cfg.finger, factors))
                    .with_friction(&cfg.hysteresis),
            );
            let r_flat =
                cfg.flex.r_flat_kohm * (1.0 + cfg.flex.unit_spread * fab.gen_range(-1.0..=1.0));
            flex.push(FlexSensor::new(&cfg.flex, r_flat));
            let ps = &cfg.pressure_sensor;
            pressure.push(PressureSensor::new(
                ps,
                ps.offset_spread_fs * ps.full_span_v * fab.gen_range(-1.0..=1.0),
            ));
        }
        let markers = cfg.finger.markers;
        let mut rig = Rig {
            cfg: cfg.clone(),
            step_us: u64::from(cfg.plant.step_us),
            dt,
            t_us: 0,
            frames,
            regulators,
            fingers,
            flex,
            pressure,
            mocap: Mocap::new(&cfg.mocap, n, markers),
            load_cell: LoadCell::new(&cfg.load_cell),
            input_v: vec![0.0; n],
            behaviour: Behaviour::Free,
            bulb_centre: [0.0, 0.0, -cfg.contact.bulb_depth_mm],
            contact_law: ContactLaw::from_config(&cfg.contact),
            finger_substeps: cfg.contact_substeps(),
            contacts: (0..n).map(|_| None).collect(),
            wear: vec![ContactWear::default(); n],
            slide_along: vec![[0.0; 2]; n],
            rng_load_cell: stream(seed, Stream::LoadCell),
            rng_mocap: stream(seed, Stream::Mocap),
            bends: vec![Bend::default(); n],
            snapshot: RigSnapshot {
                markers_mm: vec![[0.0; 3]; n * markers],
                marker_visible: vec![true; n * markers],
                ..RigSnapshot::default()
            },
        };
        rig.set_behaviour(cfg.behaviour);
        rig.observe();
        Ok(rig)
    }

    pub fn n_channels(&self) -> usize {
        self.fingers.len()
    }

    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    /// Plant time, µs since boot.
    pub fn t_us(&self) -> u64 {
        self.t_us
    }

    pub fn step_us(&self) -> u64 {
        self.step_us
    }

    /// Place (Tip) or remove (Free) the bulb. A finger bent past its first
    /// touch (inside the bulb, or curled beyond it) is unbent to that touch and
    /// held still, as placing the bulb between the fingers would push it.
    pub fn set_behaviour(&mut self, behaviour: Behaviour) {
        self.behaviour = behaviour;
        let radius = self.cfg.contact.bulb_radius_mm;
        for i in 0..self.fingers.len() {
            self.contacts[i] = match behaviour {
                Behaviour::Free => None,
                Behaviour::Tip => Some(BulbContact::new(&self.frames[i], self.bulb_centre, radius)),
            };
            if let Some(bulb) = &mut self.contacts[i] {
                let (frame, finger) = (&self.frames[i], &mut self.fingers[i]);
                // The tip slides along the bulb from where a free finger first meets it.
                let first = Bend::uniform(std::f64::consts::PI);
                if let Some(k) = first_touch(|k| bulb.indentation(frame, first.scaled(k)) > 0.0) {
                    self.slide_along[i] = bulb.slide_direction(frame, first.scaled(k));
                }
                bulb.set_slip(self.slide_along[i], self.wear[i].slip_mm(&self.cfg.wear));
                // Unbend along the shape's path from straight: the first factor that touches.
                let bend = finger.bend;
                if let Some(k) = first_touch(|k| bulb.indentation(frame, bend.scaled(k)) > 0.0) {
                    finger.place(bend.scaled(k));
                }
            }
            self.bends[i] = self.fingers[i].bend;
        }
    }

    /// Each finger's accumulated contact wear (what carries across episodes).
    pub fn wear(&self) -> &[ContactWear] {
        &self.wear
    }

    /// Take over a finger's wear from an earlier episode (extra entries are
    /// ignored, missing ones stay fresh).
    pub fn set_wear(&mut self, wear: &[ContactWear]) {
        for (mine, theirs) in self.wear.iter_mut().zip(wear) {
            *mine = *theirs;
        }
        self.apply_wear();
    }

    /// Bring the slip and the flex drift up to each finger's wear.
    fn apply_wear(&mut self) {
        let w = &self.cfg.wear;
        for i in 0..self.fingers.len() {
            if let Some(bulb) = &mut self.contacts[i] {
                bulb.set_slip(self.slide_along[i], self.wear[i].slip_mm(w));
            }
            self.flex[i].drift = self.wear[i].flex_drift(w);
        }
    }

    pub fn behaviour(&self) -> Behaviour {
        self.behaviour
    }

    /// Command voltage into regulator `ch` (from the PWM and its output stage).
    pub fn set_command_v(&mut self, ch: usize, volts: f64) {
        if let Some(v) = self.input_v.get_mut(ch) {
            *v = volts;
        }
    }

    /// Advance by one fixed plant step.
    pub fn step(&mut self) {
        let dt = self.dt;
        for i in 0..self.fingers.len() {
            self.regulators[i].step(self.input_v[i], dt);
            let p = self.regulators[i].pressure_kpa();
            let finger = &mut self.fingers[i];
            let sub_dt = dt / f64::from(self.finger_substeps);
            let law = ContactLaw {
                stiffness: self.contact_law.stiffness
                    * self.wear[i].stiffness_factor(&self.cfg.wear),
                ..self.contact_law
            };
            for _ in 0..self.finger_substeps {
                // The contact forces of the current shape load this step's moment balance.
                let moments = match &mut self.contacts[i] {
                    Some(bulb) => {
                        let frame = &self.frames[i];
                        bulb.update(
                            &law,
                            &frame.shape(finger.bend),
                            finger.rate,
                            sub_dt,
                            frame.half_length(),
                        )
                    }
                    None => [0.0; 2],
                };
                finger.step(p, sub_dt, moments);
            }
            self.bends[i] = finger.bend;
            if let Some(bulb) = &mut self.contacts[i] {
                let normal = bulb.normal_n();
                if normal > 0.0 {
                    let w = &self.cfg.wear;
                    self.wear[i].accrue(w, normal, dt);
                    bulb.set_slip(self.slide_along[i], self.wear[i].slip_mm(w));
                    self.flex[i].drift = self.wear[i].flex_drift(w);
                }
            }
            self.flex[i].step(finger.theta(), dt);
        }
        self.t_us += self.step_us;
        self.observe();
    }

    /// Step until plant time reaches `t_us` (whole steps; the remainder waits).
    pub fn advance_to(&mut self, t_us: u64) {
        while self.t_us + self.step_us <= t_us {
            self.step();
        }
    }

    /// The true wrench on the bulb: (force N, torque N·m about the load cell).
    pub fn contact_wrench(&self) -> ([f64; 3], [f64; 3]) {
        let c = &self.cfg.contact;
        let origin = [
            self.bulb_centre[0],
            self.bulb_centre[1],
            self.bulb_centre[2] - c.bulb_radius_mm - c.stem_mm,
        ];
        let mut force = [0.0; 3];
        let mut torque = [0.0; 3];
        for (bulb, frame) in self.contacts.iter().zip(&self.frames) {
            for contact in bulb.iter().flat_map(|b| b.active.iter().flatten()) {
                // Reaction: the finger pushes the bulb with the opposite of the bulb's force on it.
                let f = scale(frame.vector_to_gripper(contact.force), -1.0);
                let at = frame.to_gripper(contact.point);
                force = add(force, f);
                torque = add(torque, cross(scale(sub(at, origin), 1e-3), f));
            }
        }
        (force, torque)
    }

    /// Sensor supply rail now, volts (with its ripple).
    pub fn supply_v(&self) -> f64 {
        let b = &self.cfg.board;
        let t = self.t_us as f64 * 1e-6;
        b.supply_v
            + b.supply_ripple_mv * 1e-3 * (std::f64::consts::TAU * b.supply_ripple_hz * t).sin()
    }

    /// One analog signal now, volts, with its sensor's read noise from `rng`.
    pub fn analog_volts(&self, which: Analog, rng: &mut ChaCha8Rng) -> f64 {
        let vs = self.supply_v();
        match which {
            Analog::Supply => vs,
            Analog::Pressure(i) => {
                let p_abs = self.cfg.plant.atmosphere_kpa + self.regulators[i].pressure_kpa();
                self.pressure[i].volts(p_abs, vs, rng)
            }
            Analog::Flex(i) => self.flex[i].volts(vs, rng),
            Analog::Monitor(i) => {
                self.regulators[i].monitor_v()
                    + gauss(rng, self.cfg.regulator.monitor_noise_mv * 1e-3)
            }
        }
    }

    /// The voltage a saturated sensor of this kind sits at.
    pub fn rail_volts(&self, which: Analog) -> f64 {
        match which {
            Analog::Pressure(i) => self.pressure[i].clip_high_v(),
            Analog::Flex(_) => self.supply_v(), // an open sensor pulls the divider to the rail
            Analog::Monitor(_) => 5.0,          // monitor beyond full scale
            Analog::Supply => self.supply_v(),
        }
    }

    pub fn pressure_kpa(&self, ch: usize) -> f64 {
        self.regulators[ch].pressure_kpa()
    }

    /// Bending angle of the whole finger (what its flex sensor integrates), rad.
    pub fn bend_rad(&self, ch: usize) -> f64 {
        self.fingers[ch].theta()
    }

    /// Shape of finger `ch`: each half's bend, rad.
    pub fn bend(&self, ch: usize) -> Bend {
        self.fingers[ch].bend
    }

    /// Magnitude of the bulb's force on finger `ch`, N (0 when it touches nothing).
    pub fn contact_force_n(&self, ch: usize) -> f64 {
        self.contacts[ch]
            .as_ref()
            .map_or(0.0, |b| b.force_magnitude())
    }

    /// Finger `ch`'s tip in the gripper frame, mm (ground truth, no mocap noise).
    pub fn tip_mm(&self, ch: usize) -> [f64; 3] {
        self.frames[ch].tip(self.fingers[ch].bend)
    }

    pub fn flex_resistance_kohm(&self, ch: usize) -> f64 {
        self.flex[ch].resistance_kohm()
    }

    /// What the load cell and the mocap measure now.
    pub fn snapshot(&self) -> &RigSnapshot {
        &self.snapshot
    }

    /// Update the instruments' measurements (load cell every step, mocap at its rate).
    fn observe(&mut self) {
        let (force, torque) = self.contact_wrench();
        self.load_cell
            .measure(force, torque, self.dt, &mut self.rng_load_cell);
        let planar = self.cfg.robot == Robot::Psf;
        let s = &mut self.snapshot;
        s.t_s = self.t_us as f64 * 1e-6;
        s.force_n = self.load_cell.force_n;
        s.torque_nm = self.load_cell.torque_nm;
        if planar {
            // A single finger bends in the x-z plane: a 2-axis force (Fx, Fz) and moment Ty.
            s.force_n[1] = 0.0;
            s.torque_nm[0] = 0.0;
            s.torque_nm[2] = 0.0;
        }
        s.overload = self.load_cell.overload;
        if self.mocap.update(
            self.t_us,
            &self.frames,
            &self.bends,
            planar,
            &mut self.rng_mocap,
        ) {
            s.markers_mm.copy_from_slice(&self.mocap.measured_mm);
            s.marker_visible.copy_from_slice(&self.mocap.visible);
        }
    }
}

/// The smallest k in (0, 1] at which `touches(k)` holds, if any: a coarse scan
/// then bisection (to the last factor that does not touch, within 2⁻⁴⁰).
fn first_touch(touches: impl Fn(f64) -> bool) -> Option<f64> {
    const SCAN: usize = 64;
    let k = (1..=SCAN).find(|&k| touches(k as f64 / SCAN as f64))?;
    let (mut lo, mut hi) = ((k - 1) as f64 / SCAN as f64, k as f64 / SCAN as f64);
    for _ in 0..40 {
        let mid = 0.5 * (lo + hi);
        if touches(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Some(lo)
}
