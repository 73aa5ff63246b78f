//! The non-stationary plant (plant::wear, plant::hysteresis): in tip contact
//! the force at equal pressure falls over an episode and is higher deflating
//! than inflating; free bending stays stationary; the wear carries across
//! episodes (and starts fresh when the config says so); a seed still fixes it.
use std::sync::{Arc, Mutex};

use firmware_sim::plant::{ContactWear, Rig, SharedWear};
use firmware_sim::{Behaviour, SimConfig, VirtualRig};

/// Wear on a time scale of seconds, so a short episode shows what a real rig shows in minutes.
fn fast_wear(behaviour: Behaviour) -> SimConfig {
    let mut cfg = SimConfig {
        behaviour,
        ..SimConfig::default()
    };
    cfg.wear.slip_tau_s = 60.0;
    cfg.wear.slip_max_mm = 12.0;
    cfg.wear.softening_tau_s = 20.0;
    cfg.wear.flex_drift_tau_s = 60.0;
    cfg
}

/// The load cell's reading less its power-up offset.
fn tared_force(rig: &Rig) -> f64 {
    let offset = rig.config().load_cell.offset_n;
    let f = rig.snapshot().force_n;
    (0..3)
        .map(|a| (f[a] - offset[a]).powi(2))
        .sum::<f64>()
        .sqrt()
}

fn flex_volts(rig: &Rig, ch: usize) -> f64 {
    5.0 * 47.0 / (47.0 + rig.flex_resistance_kohm(ch))
}

/// What one slow triangle of duty (0.5 → 0.78 → 0.5, `period_s`) shows when
/// channel 0's pressure crosses `band` kPa: (force inflating, force deflating,
/// flex inflating, tip x inflating), each a mean over the crossing.
fn triangle(rig: &mut Rig, period_s: f64, band: (f64, f64)) -> (f64, f64, f64, f64) {
    let steps = (period_s * 1000.0) as u64;
    let mut sums = [0.0f64; 6];
    for k in 0..steps {
        let phase = k as f64 / steps as f64;
        let tri = if phase < 0.5 {
            2.0 * phase
        } else {
            2.0 - 2.0 * phase
        };
        for ch in 0..rig.n_channels() {
            rig.set_command_v(ch, (0.5 + 0.28 * tri) * 5.0);
        }
        rig.step();
        let p = rig.pressure_kpa(0);
        if (band.0..band.1).contains(&p) {
            let f = tared_force(rig);
            if phase < 0.5 {
                sums[0] += f;
                sums[2] += flex_volts(rig, 0);
                sums[3] += rig.tip_mm(0)[0];
                sums[4] += 1.0;
            } else {
                sums[1] += f;
                sums[5] += 1.0;
            }
        }
    }
    assert!(
        sums[4] > 0.0 && sums[5] > 0.0,
        "the band is crossed both ways"
    );
    (
        sums[0] / sums[4],
        sums[1] / sums[5],
        sums[2] / sums[4],
        sums[3] / sums[4],
    )
}

const BAND: (f64, f64) = (165.0, 175.0);

#[test]
fn tip_contact_force_falls_at_equal_pressure_while_the_tip_slides_and_flex_drifts() {
    let mut rig = Rig::new(&fast_wear(Behaviour::Tip), 3).unwrap();
    let first = triangle(&mut rig, 20.0, BAND);
    for _ in 0..4 {
        triangle(&mut rig, 20.0, BAND);
    }
    let last = triangle(&mut rig, 20.0, BAND);
    assert!(
        last.0 < 0.85 * first.0,
        "force at equal pressure falls: {:.2} → {:.2} N",
        first.0,
        last.0
    );
    assert!(
        (last.2 - first.2).abs() > 0.02,
        "flex drifts: {:.3} → {:.3} V",
        first.2,
        last.2
    );
    assert!(
        (last.3 - first.3).abs() > 1.0,
        "the tip moves: {:.2} → {:.2} mm",
        first.3,
        last.3
    );
    let w = rig.wear();
    assert!(w.iter().all(|w| w.exposure_s > 0.0), "{w:?}");
}

#[test]
fn without_wear_the_same_episode_is_stationary() {
    let mut cfg = fast_wear(Behaviour::Tip);
    cfg.wear.slip_max_mm = 0.0;
    cfg.wear.softening_max = 0.0;
    cfg.wear.flex_drift_max = 0.0;
    let mut rig = Rig::new(&cfg, 3).unwrap();
    let first = triangle(&mut rig, 20.0, BAND);
    for _ in 0..4 {
        triangle(&mut rig, 20.0, BAND);
    }
    let last = triangle(&mut rig, 20.0, BAND);
    assert!(
        (last.0 - first.0).abs() < 0.03 * first.0,
        "no wear: {:.2} → {:.2} N",
        first.0,
        last.0
    );
}

#[test]
fn in_contact_the_force_is_higher_deflating_than_inflating() {
    let cfg = SimConfig {
        behaviour: Behaviour::Tip,
        ..SimConfig::default()
    };
    let mut rig = Rig::new(&cfg, 3).unwrap();
    triangle(&mut rig, 20.0, BAND);
    let (up, down, _, _) = triangle(&mut rig, 20.0, BAND);
    let with = down - up;
    // The real rig: 0.6-1.7 N more deflating at equal pressure.
    assert!(
        (0.5..4.0).contains(&with),
        "deflating − inflating {with:.2} N"
    );
    let mut frictionless = cfg.clone();
    frictionless.hysteresis.friction_fraction = 0.0;
    let mut rig = Rig::new(&frictionless, 3).unwrap();
    triangle(&mut rig, 20.0, BAND);
    let (up, down, _, _) = triangle(&mut rig, 20.0, BAND);
    assert!(
        down - up < with - 0.3,
        "the silicone's friction adds to it: {:.2} N without, {with:.2} N with",
        down - up
    );
}

#[test]
fn free_bending_stays_stationary_and_accrues_no_wear() {
    let mut rig = Rig::new(&fast_wear(Behaviour::Free), 3).unwrap();
    let first = triangle(&mut rig, 20.0, BAND);
    for _ in 0..4 {
        triangle(&mut rig, 20.0, BAND);
    }
    let last = triangle(&mut rig, 20.0, BAND);
    assert!(
        (last.2 - first.2).abs() < 0.02,
        "free flex at equal pressure: {:.3} → {:.3} V",
        first.2,
        last.2
    );
    assert!(rig.wear().iter().all(|w| *w == ContactWear::default()));
}

#[test]
fn wear_carries_to_a_new_rig_and_a_fresh_config_forgets_it() {
    let cfg = fast_wear(Behaviour::Tip);
    let mut worn = Rig::new(&cfg, 3).unwrap();
    for _ in 0..4 {
        triangle(&mut worn, 20.0, BAND);
    }
    let fresh_force = triangle(&mut Rig::new(&cfg, 3).unwrap(), 20.0, BAND).0;
    let mut next = Rig::new(&cfg, 3).unwrap();
    next.set_wear(worn.wear());
    let carried_force = triangle(&mut next, 20.0, BAND).0;
    assert!(
        carried_force < 0.9 * fresh_force,
        "the next episode starts worn: {carried_force:.2} N against {fresh_force:.2} N fresh"
    );
    // Placing the bulb again (a new episode on a real-time rig) keeps it…
    let before = worn.wear().to_vec();
    worn.set_behaviour(Behaviour::Tip);
    assert_eq!(worn.wear(), &before[..]);
    // …unless the config asks for a fresh finger every episode.
    let mut forget = cfg.clone();
    forget.wear.carry_across_episodes = false;
    let mut rig = Rig::new(&forget, 3).unwrap();
    triangle(&mut rig, 5.0, BAND);
    assert!(rig.wear()[0].exposure_s > 0.0);
    rig.set_behaviour(Behaviour::Tip);
    assert!(rig.wear().iter().all(|w| *w == ContactWear::default()));
}

/// Tip-contact staircase in virtual time through the byte path; returns the
/// mean force of the last rows and the wear left in `shared`.
fn virtual_episode(cfg: &SimConfig, seed: u64, shared: &SharedWear) -> (f64, Vec<ContactWear>) {
    let rig = VirtualRig::new(cfg, seed).unwrap();
    rig.carry_wear(shared.clone());
    let controller: psg_io::sampler::Controller =
        Box::new(|tick, _now, _row| (tick == 0).then(|| vec![0.7, 0.7, 0.7]));
    let force = Arc::new(Mutex::new(Vec::new()));
    let sink = force.clone();
    rig.on_step(Box::new(move |snap| {
        sink.lock().unwrap().push(snap.force_n[2]);
    }));
    rig.run(10.0, 300, Some(controller), vec![]).unwrap();
    let f = force.lock().unwrap();
    let tail = &f[f.len() - 50..];
    let wear = shared.lock().unwrap().clone();
    (tail.iter().sum::<f64>() / tail.len() as f64, wear)
}

#[test]
fn a_run_carries_the_wear_from_episode_to_episode_in_virtual_time() {
    let cfg = fast_wear(Behaviour::Tip);
    let shared: SharedWear = Default::default();
    let (f1, w1) = virtual_episode(&cfg, 5, &shared);
    let (f2, w2) = virtual_episode(&cfg, 5, &shared);
    assert!(w1[0].exposure_s > 0.0 && w2[0].exposure_s > 1.5 * w1[0].exposure_s);
    assert!(
        f2 < f1 - 0.5,
        "the second episode starts worn: {f1:.2} → {f2:.2} N"
    );
    // Determinism under a seed: the same run again gives the same episodes.
    let again: SharedWear = Default::default();
    let (g1, v1) = virtual_episode(&cfg, 5, &again);
    let (g2, v2) = virtual_episode(&cfg, 5, &again);
    assert_eq!((f1, f2), (g1, g2));
    assert_eq!((w1, w2), (v1, v2));
    // Without carrying, each episode is the first.
    let mut forget = cfg.clone();
    forget.wear.carry_across_episodes = false;
    let none: SharedWear = Default::default();
    let (h1, _) = virtual_episode(&forget, 5, &none);
    let (h2, _) = virtual_episode(&forget, 5, &none);
    assert_eq!(h1, f1);
    assert_eq!(h2, h1);
    assert!(none.lock().unwrap().is_empty(), "nothing is carried");
}
