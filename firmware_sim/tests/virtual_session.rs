//! A virtual-time session with every source: the PSoC over the in-memory byte
//! path, the load cell over RDT/UDP and the mocap over NatNet/UDP on
//! 127.0.0.1, all in lockstep with the host sampler.
use std::time::Duration;

use firmware_sim::virtual_session::{virtual_sampler, VirtualSessionOptions};
use firmware_sim::{Behaviour, SimConfig};
use psg_io::psoc::PsocConfig;
use psg_io::sampler::Batch;

const TICKS: u64 = 200;

fn session(seed: u64, behaviour: Behaviour) -> (Vec<String>, Batch) {
    session_tared(seed, behaviour, true)
}

fn session_tared(seed: u64, behaviour: Behaviour, tare: bool) -> (Vec<String>, Batch) {
    let cfg = SimConfig {
        behaviour,
        ..SimConfig::default()
    };
    let options = VirtualSessionOptions {
        rate_hz: 10.0,
        ticks: TICKS,
        loadcell: true,
        mocap: true,
        tare,
        psoc: PsocConfig::default(),
        wear: None,
    };
    let controller: psg_io::sampler::Controller =
        Box::new(|tick, _now, _row| (tick == 0).then(|| vec![0.7, 0.7, 0.7]));
    let sampler =
        virtual_sampler(&cfg, seed, options, Some(controller)).expect("session assembles");
    let columns = sampler.columns().to_vec();
    let handle = sampler.start().expect("session starts");
    let mut all = Batch::default();
    loop {
        let mut part = handle.read(Some(Duration::from_secs(5)));
        if part.is_empty() && !handle.is_running() {
            break;
        }
        all.tick.append(&mut part.tick);
        all.values.append(&mut part.values);
        all.flags.append(&mut part.flags);
    }
    handle.stop();
    (columns, all)
}

fn column(columns: &[String], batch: &Batch, name: &str) -> Vec<f64> {
    let k = columns
        .iter()
        .position(|c| c == name)
        .unwrap_or_else(|| panic!("no column {name} in {columns:?}"));
    batch
        .values
        .chunks(columns.len())
        .map(|row| row[k])
        .collect()
}

#[test]
fn every_source_delivers_through_its_byte_path() {
    let (columns, batch) = session(2, Behaviour::Tip);
    assert_eq!(batch.len() as u64, TICKS);
    let fz = column(&columns, &batch, "loadcell.fz_n");
    let x = column(&columns, &batch, "mocap.f2_m10_x_mm");
    // From the second tick on every value has arrived (tick 0 precedes the first packets).
    assert!(
        fz[1..].iter().all(|v| v.is_finite()),
        "load cell rows missing"
    );
    assert!(
        fz[100..].iter().any(|v| v.abs() > 3.0),
        "tip contact builds a force"
    );
    let seen = x[1..].iter().filter(|v| v.is_finite()).count();
    assert!(
        seen as f64 > 0.9 * (TICKS - 1) as f64,
        "mocap markers missing: {seen}"
    );
    let (_, free) = session(2, Behaviour::Free);
    let fz_free = column(&columns, &free, "loadcell.fz_n");
    assert!(
        fz_free
            .iter()
            .filter(|v| v.is_finite())
            .all(|v| v.abs() < 1.0),
        "free bending touches nothing"
    );
}

#[test]
fn same_seed_same_rows() {
    let (_, a) = session(9, Behaviour::Tip);
    let (_, b) = session(9, Behaviour::Tip);
    let bits = |x: &Batch| x.values.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&a), bits(&b));
    assert_eq!(a.flags, b.flags);
}

/// |F| of each row with a load-cell reading.
fn force_magnitude(columns: &[String], batch: &Batch) -> Vec<f64> {
    let axes: Vec<Vec<f64>> = ["loadcell.fx_n", "loadcell.fy_n", "loadcell.fz_n"]
        .iter()
        .map(|c| column(columns, batch, c))
        .collect();
    (0..batch.len())
        .map(|i| (axes[0][i].powi(2) + axes[1][i].powi(2) + axes[2][i].powi(2)).sqrt())
        .filter(|f| f.is_finite())
        .collect()
}

#[test]
fn the_power_up_offset_reads_about_5_n_untared_and_a_tare_removes_it() {
    let default_offset_n = SimConfig::default().load_cell.offset_n;
    let (columns, raw) = session_tared(4, Behaviour::Free, false);
    let untared = force_magnitude(&columns, &raw);
    let offset = default_offset_n.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!((offset - 5.0).abs() < 0.1, "default offset |F| {offset}");
    // Free bending touches nothing: the reading is the offset plus noise (0.05 N per axis).
    assert!(untared.len() > 150);
    assert!(
        untared.iter().all(|f| (f - offset).abs() < 0.5),
        "untared |F| near {offset}"
    );
    let (columns, tared) = session_tared(4, Behaviour::Free, true);
    let zeroed = force_magnitude(&columns, &tared);
    assert!(zeroed.len() > 150);
    let stats = |v: &[f64]| {
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        (mean, v.iter().copied().fold(0.0, f64::max))
    };
    eprintln!(
        "free bending at rest, |F| mean / max over {} rows: untared {:.3} / {:.3} N, tared {:.3} / {:.3} N",
        zeroed.len(),
        stats(&untared).0,
        stats(&untared).1,
        stats(&zeroed).0,
        stats(&zeroed).1
    );
    assert!(
        zeroed.iter().all(|f| *f < 0.5),
        "tared |F| within the noise of 0, max {}",
        zeroed.iter().copied().fold(0.0, f64::max)
    );
}
