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
    let cfg = SimConfig {
        behaviour,
        ..SimConfig::default()
    };
    let options = VirtualSessionOptions {
        rate_hz: 10.0,
        ticks: TICKS,
        loadcell: true,
        mocap: true,
        psoc: PsocConfig::default(),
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
