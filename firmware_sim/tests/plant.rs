//! The plant's signals in realistic ranges, Tip Contact forces, determinism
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
            assert!((240.0..=260.0).contains(&p), "100 % duty ≈ 250 kPa, got {p}");
            let v = divider_volts(&rig, ch);
            assert!((1.2..=2.2).contains(&v), "fully bent flex {v} V");
        }
        let f = rig.snapshot().force_n;
        assert!(f.iter().all(|c| c.abs() < 0.5), "free bending force ≈ 0: {f:?}");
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
    assert!((4.0..4.2).contains(&flat) && (1.4..1.65).contains(&bent), "flat {flat} bent {bent}");
}

#[test]
fn tip_contact_stops_the_tips_and_builds_tens_of_newtons() {
    let cfg = SimConfig { behaviour: Behaviour::Tip, ..SimConfig::default() };
    let mut rig = Rig::new(&cfg, 3).unwrap();
    settle(&mut rig, 0.3, 3.0);
    let low = rig.snapshot().force_n;
    settle(&mut rig, 1.0, 5.0);
    let high = rig.snapshot().force_n;
    let magnitude = |f: [f64; 3]| (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
    assert!(magnitude(high) > 15.0 && magnitude(high) < 100.0, "force {high:?}");
    eprintln!("tip contact: 30 % duty {low:?} N, 100 % duty {high:?} N");
    assert!(magnitude(high) > magnitude(low) + 5.0, "force grows with pressure: {low:?} -> {high:?}");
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
    assert!(magnitude(rig.snapshot().force_n) < 0.5);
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
            assert!((tip[2] + 100.0).abs() < 1.0 && ((tip[0].hypot(tip[1])) - 60.0).abs() < 1.0, "{tip:?}");
        }
    }
    let mut hidden = 0;
    for _ in 0..100 {
        settle(&mut rig, 0.8, 0.05);
        hidden += rig.snapshot().marker_visible.iter().filter(|v| !**v).count();
    }
    assert!(hidden > 0, "some occlusions at 2 Hz per marker");
    let tip = rig.snapshot().markers_mm[9];
    assert!(tip[2] > -95.0 && tip[0] < 40.0, "bent tip moves up and in: {tip:?}");
}

/// Drive a device through its byte interface; return the decoded samples.
fn run_device(cfg: &SimConfig, seed: u64, slice_us: u64) -> Vec<RawSample> {
    let mut dev = Device::new(cfg, seed).unwrap();
    let mut wire = vec![];
    Frame::new(0, 0, Message::Start { rate_hz: 100 }).encode(&mut wire);
    Frame::new(1, 0, Message::SetDuty(Duties::new(&[40000, 45000, 50000]).unwrap())).encode(&mut wire);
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
    assert!(dev.rig().pressure_kpa(0) < 300.0, "vented before 300 kPa is exceeded for long");
    assert!(dev.firmware().is_vented());
}
