//! The plant's signals in realistic ranges, the compliant Tip Contact (flex and
//! force keep following pressure, net forces of unequal fingers), determinism
//! under a seed, and the result independent of how a caller slices time.
use firmware_sim::device::Device;
use firmware_sim::plant::Rig;
use firmware_sim::{Behaviour, SimConfig};
use psg_io::codec::StreamDecoder;
use psg_io::protocol::{Duties, Frame, Message, RawSample};

/// Hold every channel at `duty` (0..1) for `seconds` on a rig, return the last state.
fn settle(rig: &mut Rig, duty: f64, seconds: f64) {
    for ch in 0..rig.n_channels() {
        rig.set_command_v(ch, duty * 5.0);
    }
    let until = rig.t_us() + (seconds * 1e6) as u64;
    rig.advance_to(until);
}

/// The load cell's reading less its power-up offset: what a tared sensor reads.
fn tared_force(rig: &Rig) -> [f64; 3] {
    let offset = SimConfig::default().load_cell.offset_n;
    let f = rig.snapshot().force_n;
    std::array::from_fn(|a| f[a] - offset[a])
}

fn divider_volts(rig: &Rig, ch: usize) -> f64 {
    5.0 * 47.0 / (47.0 + rig.flex_resistance_kohm(ch))
}

#[test]
fn pressure_flex_and_force_ranges_in_free_bending() {
    let cfg = SimConfig::default();
    for seed in 0..5 {
        let mut rig = Rig::new(&cfg, seed).unwrap();
        settle(&mut rig, 0.0, 0.5);
        for ch in 0..3 {
            assert_eq!(rig.pressure_kpa(ch), 0.0);
            let v = divider_volts(&rig, ch);
            assert!((3.7..=4.45).contains(&v), "flat flex {v} V");
        }
        settle(&mut rig, 1.0, 5.0);
        for ch in 0..3 {
            let p = rig.pressure_kpa(ch);
            assert!(
                (240.0..=260.0).contains(&p),
                "100 % duty ≈ 250 kPa, got {p}"
            );
            let v = divider_volts(&rig, ch);
            assert!((1.2..=2.2).contains(&v), "fully bent flex {v} V");
        }
        let f = tared_force(&rig);
        assert!(
            f.iter().all(|c| c.abs() < 0.5),
            "free bending force ≈ 0: {f:?}"
        );
    }
}

#[test]
fn nominal_unit_spans_the_flex_range_of_the_brief() {
    let mut cfg = SimConfig::default();
    cfg.flex.unit_spread = 0.0;
    cfg.finger.spread = 0.0;
    cfg.regulator.gain_error_fs = 0.0;
    let mut rig = Rig::new(&cfg, 0).unwrap();
    let flat = divider_volts(&rig, 0);
    settle(&mut rig, 1.0, 5.0);
    let bent = divider_volts(&rig, 0);
    assert!(
        (4.0..4.2).contains(&flat) && (1.4..1.65).contains(&bent),
        "flat {flat} bent {bent}"
    );
}

#[test]
fn tip_contact_stops_the_tips_and_builds_tens_of_newtons() {
    let cfg = SimConfig {
        behaviour: Behaviour::Tip,
        ..SimConfig::default()
    };
    let mut rig = Rig::new(&cfg, 3).unwrap();
    settle(&mut rig, 0.3, 3.0);
    let low = tared_force(&rig);
    settle(&mut rig, 1.0, 5.0);
    let high = tared_force(&rig);
    let magnitude = |f: [f64; 3]| (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
    assert!(
        magnitude(high) > 15.0 && magnitude(high) < 100.0,
        "force {high:?}"
    );
    eprintln!("tip contact: 30 % duty {low:?} N, 100 % duty {high:?} N");
    assert!(
        magnitude(high) > magnitude(low) + 5.0,
        "force grows with pressure: {low:?} -> {high:?}"
    );
    // Radial parts nearly cancel: the resultant is mostly vertical.
    assert!(high[2].abs() > high[0].abs().max(high[1].abs()));
    // The tips sit on the bulb, bent less than in free bending.
    let mut free = Rig::new(&SimConfig::default(), 3).unwrap();
    settle(&mut free, 1.0, 5.0);
    for ch in 0..3 {
        assert!(rig.bend_rad(ch) < free.bend_rad(ch) - 0.5);
        assert!(rig.contact_force_n(ch) > 5.0);
    }
    // Removing the bulb releases the force.
    rig.set_behaviour(Behaviour::Free);
    settle(&mut rig, 1.0, 1.0);
    assert!(magnitude(tared_force(&rig)) < 0.5);
}

#[test]
fn markers_follow_the_fingers_with_occlusions() {
    let mut cfg = SimConfig::default();
    cfg.mocap.occlusion_rate_hz = 2.0; // frequent, to see some in a short run
    let mut rig = Rig::new(&cfg, 1).unwrap();
    settle(&mut rig, 0.0, 0.1);
    let s = rig.snapshot().clone();
    assert_eq!(s.markers_mm.len(), 30);
    // Straight fingers: the tip markers hang 100 mm below the holder, 60 mm out.
    for f in 0..3 {
        let tip = s.markers_mm[f * 10 + 9];
        if s.marker_visible[f * 10 + 9] {
            assert!(
                (tip[2] + 100.0).abs() < 1.0 && ((tip[0].hypot(tip[1])) - 60.0).abs() < 1.0,
                "{tip:?}"
            );
        }
    }
    let mut hidden = 0;
    for _ in 0..100 {
        settle(&mut rig, 0.8, 0.05);
        hidden += rig
            .snapshot()
            .marker_visible
            .iter()
            .filter(|v| !**v)
            .count();
    }
    assert!(hidden > 0, "some occlusions at 2 Hz per marker");
    let tip = rig.snapshot().markers_mm[9];
    assert!(
        tip[2] > -95.0 && tip[0] < 40.0,
        "bent tip moves up and in: {tip:?}"
    );
}

/// Drive a device through its byte interface; return the decoded samples.
fn run_device(cfg: &SimConfig, seed: u64, slice_us: u64) -> Vec<RawSample> {
    let mut dev = Device::new(cfg, seed).unwrap();
    let mut wire = vec![];
    Frame::new(0, 0, Message::Start { rate_hz: 100 }).encode(&mut wire);
    Frame::new(
        1,
        0,
        Message::SetDuty(Duties::new(&[40000, 45000, 50000]).unwrap()),
    )
    .encode(&mut wire);
    dev.receive(&wire);
    let mut decoder = StreamDecoder::new();
    let mut samples = vec![];
    let mut out = vec![];
    let mut t = 0;
    let mut next_heartbeat = 0;
    while t < 3_000_000 {
        t += slice_us;
        if t >= next_heartbeat {
            // Heartbeats at fixed plant times, whatever the slicing.
            let mut hb = vec![];
            Frame::new(2, 0, Message::Heartbeat).encode(&mut hb);
            dev.advance_to_us(next_heartbeat);
            dev.receive(&hb);
            next_heartbeat += 100_000;
        }
        dev.advance_to_us(t);
        dev.take_output(&mut out);
    }
    decoder.feed(&out, |f| {
        if let Message::Sample(s) = f.msg {
            samples.push(s)
        }
    });
    samples
}

#[test]
fn same_seed_same_samples_independent_of_slicing() {
    let cfg = SimConfig::default();
    let a = run_device(&cfg, 7, 1_000);
    let b = run_device(&cfg, 7, 33_000);
    let c = run_device(&cfg, 8, 1_000);
    assert_eq!(a.len(), 301);
    assert_eq!(a, b, "same seed and commands: identical samples");
    assert_ne!(a, c, "another seed: other noise");
    // Pressure counts rise from ≈1.18 V at rest towards the set point.
    let first = a[0].pressure[0];
    let last = a[300].pressure[0];
    assert!((930..1010).contains(&first), "rest counts {first}");
    assert!(last > first + 900, "pressurised counts {last}");
}

#[test]
fn overpressure_trips_with_a_gain_stage() {
    // pwm_high 10 V lets 100 % duty ask 500 kPa: the sensor saturates, the firmware vents.
    let mut cfg = SimConfig::default();
    cfg.board.pwm_high_mv = 10_000;
    let mut dev = Device::new(&cfg, 0).unwrap();
    let mut wire = vec![];
    Frame::new(0, 0, Message::SetDuty(Duties::new(&[65535, 0, 0]).unwrap())).encode(&mut wire);
    dev.receive(&wire);
    let mut out = vec![];
    for k in 1..=20 {
        let mut hb = vec![];
        Frame::new(k, 0, Message::Heartbeat).encode(&mut hb);
        dev.receive(&hb);
        dev.advance_to_us(k as u64 * 100_000);
    }
    dev.take_output(&mut out);
    let mut faults = vec![];
    StreamDecoder::new().feed(&out, |f| {
        if let Message::Fault { code, channel, .. } = f.msg {
            faults.push((code, channel))
        }
    });
    assert_eq!(faults, vec![(psg_io::protocol::FaultCode::Overpressure, 0)]);
    assert!(
        dev.rig().pressure_kpa(0) < 300.0,
        "vented before 300 kPa is exceeded for long"
    );
    assert!(dev.firmware().is_vented());
}

/// One channel's settled state at one pressure level.
#[derive(Clone, Copy, Debug)]
struct Level {
    p_kpa: f64,
    flex_v: f64,
    tip_mm: [f64; 3],
    force_n: f64,
}

/// Settle every channel at each duty in turn; per channel, its levels.
fn sweep(cfg: &SimConfig, seed: u64, duties: &[f64]) -> Vec<Vec<Level>> {
    let mut rig = Rig::new(cfg, seed).unwrap();
    let mut per_channel = vec![vec![]; rig.n_channels()];
    for &d in duties {
        settle(&mut rig, d, 4.0);
        for (ch, levels) in per_channel.iter_mut().enumerate() {
            levels.push(Level {
                p_kpa: rig.pressure_kpa(ch),
                flex_v: divider_volts(&rig, ch),
                tip_mm: rig.tip_mm(ch),
                force_n: rig.contact_force_n(ch),
            });
        }
    }
    per_channel
}

#[test]
fn in_tip_contact_the_finger_still_bends_with_pressure_and_pushes_harder() {
    // A compliant contact: against the bulb the finger bows, its pad indents and
    // slides, so flex and tip keep following pressure (less than free), and the
    // contact force rises with every pressure step.
    let duties = [0.45, 0.55, 0.65, 0.75, 0.85, 1.0]; // ≈110 to 250 kPa, all past first touch
    let tip_cfg = SimConfig {
        behaviour: Behaviour::Tip,
        ..SimConfig::default()
    };
    for seed in [0, 3] {
        let free = sweep(&SimConfig::default(), seed, &duties);
        let tip = sweep(&tip_cfg, seed, &duties);
        for (ch, (free, tip)) in free.iter().zip(&tip).enumerate() {
            let span = |l: &[Level]| l[0].flex_v - l[l.len() - 1].flex_v;
            let ratio = span(tip) / span(free);
            assert!(
                span(tip) > 0.1 && (0.15..0.8).contains(&ratio),
                "seed {seed} ch {ch}: flex span in contact {:.3} V vs free {:.3} V",
                span(tip),
                span(free)
            );
            for w in tip.windows(2) {
                assert!(
                    w[1].p_kpa > w[0].p_kpa + 10.0,
                    "the sweep raises the pressure"
                );
                assert!(
                    w[1].flex_v < w[0].flex_v - 0.01,
                    "seed {seed} ch {ch}: flex keeps falling in contact: {:.3} -> {:.3} V",
                    w[0].flex_v,
                    w[1].flex_v
                );
                assert!(
                    w[1].force_n > w[0].force_n + 1.0,
                    "seed {seed} ch {ch}: force rises with pressure: {:.2} -> {:.2} N",
                    w[0].force_n,
                    w[1].force_n
                );
            }
            let last = tip[tip.len() - 1].force_n;
            assert!(
                tip[0].force_n > 1.0 && last > 15.0 && last < 60.0,
                "seed {seed} ch {ch}: contact force {tip:?}"
            );
            // The tip moves on the bulb (indents, slides) but far less than in free bending.
            let travel = |l: &[Level]| {
                let (a, b) = (l[0].tip_mm, l[l.len() - 1].tip_mm);
                ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
            };
            assert!(
                travel(tip) > 1.0 && travel(tip) < 0.3 * travel(free),
                "seed {seed} ch {ch}: tip travel {:.1} mm vs free {:.1} mm",
                travel(tip),
                travel(free)
            );
            assert!(
                free.iter().all(|l| l.force_n == 0.0),
                "free bending touches nothing"
            );
        }
    }
}

#[test]
fn a_bulb_placed_over_a_bent_finger_pushes_it_out_without_a_jolt() {
    let mut rig = Rig::new(&SimConfig::default(), 2).unwrap();
    settle(&mut rig, 1.0, 4.0);
    rig.set_behaviour(Behaviour::Tip);
    // Just touching, not buried: the first step's force stays moderate.
    rig.step();
    assert!(
        rig.snapshot().force_n.iter().all(|f| f.abs() < 100.0),
        "{:?}",
        rig.snapshot().force_n
    );
    settle(&mut rig, 1.0, 4.0);
    for ch in 0..3 {
        assert!(rig.contact_force_n(ch) > 10.0);
    }
}

#[test]
fn a_coarse_plant_step_sub_steps_the_contact_to_the_same_grip() {
    let fine = SimConfig {
        behaviour: Behaviour::Tip,
        ..SimConfig::default()
    };
    let mut coarse = fine.clone();
    coarse.plant.step_us = 5000;
    assert!(coarse.contact_substeps() > 1);
    let (a, b) = (sweep(&fine, 1, &[0.8]), sweep(&coarse, 1, &[0.8]));
    for (x, y) in a.iter().zip(&b) {
        let (x, y) = (x[0], y[0]);
        assert!(
            x.force_n > 10.0 && (x.force_n - y.force_n).abs() < 0.05 * x.force_n,
            "{x:?} vs {y:?}"
        );
        assert!((x.flex_v - y.flex_v).abs() < 0.02, "{x:?} vs {y:?}");
    }
}

#[test]
fn unequal_fingers_push_the_bulb_sideways_away_from_the_strongest() {
    let cfg = SimConfig {
        behaviour: Behaviour::Tip,
        ..SimConfig::default()
    };
    let mut rig = Rig::new(&cfg, 4).unwrap();
    // Equal commands: the radial parts nearly cancel (fabrication spread leaves a little).
    settle(&mut rig, 0.7, 4.0);
    let (even, _) = rig.contact_wrench();
    assert!(
        even[2] > 20.0 && even[0].hypot(even[1]) < 0.25 * even[2],
        "{even:?}"
    );
    // Finger 0 (azimuth 0, pushing towards −x) much harder than the others.
    rig.set_command_v(0, 5.0);
    rig.set_command_v(1, 2.5);
    rig.set_command_v(2, 2.5);
    let until = rig.t_us() + 4_000_000;
    rig.advance_to(until);
    let (uneven, _) = rig.contact_wrench();
    let radial = uneven[0].hypot(uneven[1]);
    assert!(
        radial > 2.0 && radial > 2.0 * even[0].hypot(even[1]),
        "{even:?} -> {uneven:?}"
    );
    assert!(
        uneven[0] < -0.8 * radial,
        "pushed along finger 0's inward direction (−x): {uneven:?}"
    );
    // The load cell reads that resultant (plus its noise and drift).
    let measured = tared_force(&rig);
    assert!(
        (0..3).all(|a| (measured[a] - uneven[a]).abs() < 1.0),
        "{measured:?} vs {uneven:?}"
    );
}

/// Watchdog FAULTs a board sends when, after 0.3 s of steady heartbeats, the
/// next `gap_us` reach it through `deliver` (the bytes the host sent meanwhile).
fn watchdog_faults_after(
    gap_us: u64,
    host_kept_sending: bool,
    deliver: fn(&mut Device, u64, &[u8]),
) -> usize {
    let mut dev = Device::new(&SimConfig::default(), 0).unwrap();
    let heartbeat = |seq: u16| {
        let mut hb = vec![];
        Frame::new(seq, 0, Message::Heartbeat).encode(&mut hb);
        hb
    };
    let mut t = 0;
    for seq in 0..3 {
        t += 100_000;
        dev.advance_receiving(t, &heartbeat(seq));
    }
    let mut piled = vec![];
    if host_kept_sending {
        (0..gap_us / 100_000).for_each(|k| piled.extend(heartbeat(3 + k as u16)));
    }
    deliver(&mut dev, t + gap_us, &piled);
    let (mut out, mut faults) = (vec![], 0);
    dev.take_output(&mut out);
    StreamDecoder::new().feed(&out, |f| {
        if let Message::Fault { code, .. } = f.msg {
            faults += usize::from(code == psg_io::protocol::FaultCode::WatchdogVented);
        }
    });
    faults
}

#[test]
fn a_stall_of_the_emulator_is_not_taken_for_a_silent_host() {
    // The host sent a heartbeat every 0.1 s while the emulator's thread was not
    // scheduled for 0.7 s: spread over the catch-up, they keep the watchdog fed.
    assert_eq!(
        watchdog_faults_after(700_000, true, Device::advance_receiving),
        0
    );
    // Taken in at once, at the plant time the stall began, they would not.
    let at_once: fn(&mut Device, u64, &[u8]) = |dev, t, bytes| {
        dev.receive(bytes);
        dev.advance_to_us(t);
    };
    assert_eq!(watchdog_faults_after(700_000, true, at_once), 1);
    // A host that really went quiet for 0.7 s trips it (watchdog_ms 500), once.
    assert_eq!(
        watchdog_faults_after(700_000, false, Device::advance_receiving),
        1
    );
    assert_eq!(
        watchdog_faults_after(300_000, false, Device::advance_receiving),
        0
    );
}
