//! `cargo run --release -p firmware_sim --example contact_drift [MINUTES] [tip|free]`:
//! the drift table of docs/emulator.md. A tip-contact run with a slow triangle of
//! pressure; prints per window the force, flex and tip at one pressure band,
//! rising and falling.
use firmware_sim::plant::Rig;
use firmware_sim::{Behaviour, SimConfig};

fn main() {
    let minutes: f64 = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(20.0);
    let behaviour = std::env::args().nth(2).unwrap_or("tip".into());
    let mut cfg = SimConfig::default();
    cfg.behaviour = if behaviour == "tip" { Behaviour::Tip } else { Behaviour::Free };
    // Optional overrides: WEAR="slip_max_mm,slip_tau_s,softening_max,softening_tau_s,flex_drift_max,flex_drift_tau_s,exposure_ref_n"
    if let Ok(v) = std::env::var("WEAR") {
        let x: Vec<f64> = v.split(',').map(|a| a.parse().unwrap()).collect();
        let w = &mut cfg.wear;
        (w.slip_max_mm, w.slip_tau_s, w.softening_max, w.softening_tau_s, w.flex_drift_max, w.flex_drift_tau_s, w.exposure_ref_n) =
            (x[0], x[1], x[2], x[3], x[4], x[5], x[6]);
    }
    if let Ok(v) = std::env::var("HYST") {
        cfg.hysteresis.friction_fraction = v.parse().unwrap();
    }
    let mut rig = Rig::new(&cfg, 1).unwrap();
    let period = 40.0; // s, triangle 0.5..0.78 duty
    let total = (minutes * 60.0 * 1000.0) as u64;
    let (mut acc_up, mut acc_dn) = (Vec::new(), Vec::new());
    let win = 240_000u64;
    let mut w = [0.0f64; 8];
    let (mut tipz, mut tipn) = (0.0, 0.0);
    for k in 0..total {
        let t = k as f64 * 1e-3;
        let ph = (t / period).fract();
        let tri = if ph < 0.5 { 2.0 * ph } else { 2.0 - 2.0 * ph };
        let duty = 0.5 + 0.28 * tri;
        for ch in 0..rig.n_channels() {
            rig.set_command_v(ch, duty * 5.0);
        }
        rig.step();
        if k % 100 == 0 {
            let p = rig.pressure_kpa(0);
            let f = rig.snapshot().force_n;
            let off = cfg.load_cell.offset_n;
            let fm = ((f[0] - off[0]).powi(2) + (f[1] - off[1]).powi(2) + (f[2] - off[2]).powi(2)).sqrt();
            let v = 5.0 * 47.0 / (47.0 + rig.flex_resistance_kohm(0));
            let tip = rig.tip_mm(0);
            if (170.0..175.0).contains(&p) {
                let up = ph < 0.5;
                let i = if up { 0 } else { 4 };
                if up { tipz += tip[2]; tipn += 1.0; }
                w[i] += fm; w[i + 1] += v; w[i + 2] += tip[0]; w[i + 3] += 1.0;
            }
        }
        if (k + 1) % win == 0 {
            acc_up.push((w[0] / w[3], w[1] / w[3], w[2] / w[3], tipz / tipn));
            tipz = 0.0; tipn = 0.0;
            acc_dn.push((w[4] / w[7], w[5] / w[7], w[6] / w[7], 0.0));
            w = [0.0; 8];
        }
    }
    for (i, (u, d)) in acc_up.iter().zip(&acc_dn).enumerate() {
        println!("min {:3}: up |F| {:6.2} flex {:.3} tipx {:6.2} z {:6.2} | down |F| {:6.2} flex {:.3} | dn-up {:+.2} N  exposure {:.0}",
            i * 4, u.0, u.1, u.2, u.3, d.0, d.1, d.0 - u.0, rig.wear()[0].exposure_s);
    }
    println!("final normal/finger via exposure rate: {:.1} s exposure over {:.0} s", rig.wear()[0].exposure_s, minutes * 60.0);
}
