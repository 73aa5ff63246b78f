//! Virtual time: emulator and host sampler in lockstep over the in-memory
//! byte path, deterministic, one row per tick.
use firmware_sim::{Behaviour, SimConfig, VirtualRig};

/// A staircase of duties, the same on every run: new level every 2 s.
fn staircase() -> psg_io::sampler::Controller {
    Box::new(|tick, _now, _row| {
        if tick % 20 == 0 {
            let level = 0.5 + 0.07 * ((tick / 20) % 5) as f64;
            Some(vec![level, level * 0.95, level * 0.9])
        } else {
            None
        }
    })
}

fn run(seed: u64, behaviour: Behaviour, ticks: u64) -> firmware_sim::virtual_rig::VirtualRun {
    let cfg = SimConfig {
        behaviour,
        ..SimConfig::default()
    };
    VirtualRig::new(&cfg, seed)
        .unwrap()
        .run(10.0, ticks, Some(staircase()), vec![])
        .unwrap()
}

fn column(run: &firmware_sim::virtual_rig::VirtualRun, name: &str) -> Vec<f64> {
    let k = run
        .columns
        .iter()
        .position(|c| c == name)
        .unwrap_or_else(|| panic!("no column {name} in {:?}", run.columns));
    let width = run.columns.len();
    run.batch.values.chunks(width).map(|row| row[k]).collect()
}

#[test]
fn rows_cross_the_byte_path_in_lockstep() {
    let r = run(1, Behaviour::Free, 300);
    assert_eq!(r.batch.len(), 300, "one row per tick, none lost");
    assert_eq!(r.stats.overruns, 0, "virtual time never overruns");
    let link = r.stats.link.clone().expect("device attached");
    eprintln!("columns {:?}\nlink {link:?}", r.columns);
    let p = r
        .columns
        .iter()
        .find(|c| c.contains("pressure"))
        .cloned()
        .unwrap();
    let pressure = column(&r, &p);
    // The staircase starts at 50 % duty ≈ 125 kPa; the rig follows with its lag.
    let late = pressure[15];
    assert!(
        (110.0..140.0).contains(&late),
        "pressure after 1.5 s: {late} kPa ({p})"
    );
    for w in r.batch.tick.windows(2) {
        assert_eq!(w[1], w[0] + 1);
    }
}

#[test]
fn same_seed_same_rows() {
    let a = run(4, Behaviour::Tip, 120);
    let b = run(4, Behaviour::Tip, 120);
    let c = run(5, Behaviour::Tip, 120);
    assert_eq!(a.batch.values, b.batch.values);
    assert_eq!(a.batch.device_time_us, b.batch.device_time_us);
    assert_ne!(a.batch.values, c.batch.values);
}

#[test]
fn a_long_run_keeps_one_row_per_tick_and_never_overruns() {
    // How fast this runs is a figure, not a test: `python -m psg.bench sim`.
    let r = run(2, Behaviour::Free, 3000);
    assert_eq!(r.batch.len(), 3000);
    assert_eq!(r.stats.overruns, 0);
    assert_eq!(r.batch.tick.last(), Some(&2999));
    let link = r.stats.link.expect("device attached");
    assert_eq!(link.faults(), 0, "the staircase stays within the limits");
}
