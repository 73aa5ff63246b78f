//! The shipped config documents the defaults; partial files work; bad ones are
//! refused with an error that names the key.
use firmware_sim::{Behaviour, ConfigError, Robot, SimConfig};

const SHIPPED: &str = include_str!("../config/psg.toml");

#[test]
fn shipped_file_equals_the_defaults() {
    let parsed = SimConfig::from_toml_str(SHIPPED, "psg.toml").unwrap();
    // Debug output covers every field: the file and the code cannot drift apart.
    assert_eq!(format!("{parsed:?}"), format!("{:?}", SimConfig::default()));
}

#[test]
fn partial_file_keeps_other_defaults() {
    let cfg =
        SimConfig::from_toml_str("behaviour = \"tip\"\n[regulator]\ntau_s = 0.5\n", "x").unwrap();
    assert_eq!(cfg.behaviour, Behaviour::Tip);
    assert_eq!(cfg.regulator.tau_s, 0.5);
    assert_eq!(cfg.regulator.dead_time_s, 0.03);
    assert_eq!(cfg.n_channels(), 3);
    assert_eq!(SimConfig::for_robot(Robot::Psf).n_channels(), 1);
}

fn error_of(text: &str) -> String {
    SimConfig::from_toml_str(text, "test.toml")
        .unwrap_err()
        .to_string()
}

#[test]
fn unknown_keys_are_named() {
    let e = error_of("[regulator]\ntau = 0.2\n");
    assert!(
        e.contains("unknown field `tau`") && e.contains("tau_s"),
        "{e}"
    );
    let e = error_of("[regulatr]\n");
    assert!(e.contains("unknown field `regulatr`"), "{e}");
}

#[test]
fn wrong_types_and_values_are_named() {
    let e = error_of("[finger]\nlength_mm = \"long\"\n");
    assert!(e.contains("length_mm") || e.contains("line 2"), "{e}");
    let e = error_of("robot = \"octopus\"\n");
    assert!(e.contains("octopus"), "{e}");
    match SimConfig::from_toml_str("[regulator]\ntau_s = -1.0\n", "t") {
        Err(ConfigError::Invalid { key, .. }) => assert_eq!(key, "regulator.tau_s"),
        other => panic!("{other:?}"),
    }
    let e = error_of("[faults]\ndrop_rate = 1.5\n");
    assert!(
        e.contains("faults.drop_rate") && e.contains("0 to 1"),
        "{e}"
    );
    let e = error_of("[board]\nn_channels = 9\n");
    assert!(e.contains("board.n_channels"), "{e}");
    let e = error_of("[faults]\nsaturate_channel = 3\n");
    assert!(e.contains("faults.saturate_channel"), "{e}");
    let e = error_of("[finger]\nnatural_hz = 200.0\n");
    assert!(e.contains("finger.natural_hz"), "{e}");
    let e = error_of("[contact]\nnormal_exponent = 5.0\n");
    assert!(
        e.contains("contact.normal_exponent") && e.contains("1 to 3"),
        "{e}"
    );
    // A coarse plant step sub-steps the fingers; a contact needing over 100 sub-steps is refused.
    let coarse = SimConfig::from_toml_str("[plant]\nstep_us = 5000\n", "t").unwrap();
    assert!(coarse.contact_substeps() > 1 && SimConfig::default().contact_substeps() == 1);
    let e = error_of("[plant]\nstep_us = 5000\n[contact]\nnormal_stiffness = 1e6\n");
    assert!(
        e.contains("contact.normal_stiffness") && e.contains("step"),
        "{e}"
    );
    // The rigid stop's gain is gone: its key is named as unknown.
    let e = error_of("[contact]\nforce_n_per_rad = 15.0\n");
    assert!(e.contains("unknown field `force_n_per_rad`"), "{e}");
}

#[test]
fn missing_file_is_an_io_error_with_the_path() {
    let e = SimConfig::from_file(std::path::Path::new("/nonexistent/psg.toml")).unwrap_err();
    assert!(matches!(e, ConfigError::Io { .. }) && e.to_string().contains("/nonexistent/psg.toml"));
}

#[test]
fn overrides_merge_over_the_file_and_are_validated() {
    let o = serde_json::json!({"robot": "psf", "faults": {"drop_rate": 0.25, "stall_at_s": 1.5}, "regulator": {"tau_s": 0.3}});
    let cfg = SimConfig::load(None, &o).unwrap();
    assert_eq!(cfg.robot, Robot::Psf);
    assert_eq!(cfg.n_channels(), 1);
    assert_eq!(cfg.faults.drop_rate, 0.25);
    assert_eq!(cfg.faults.stall_at_s, Some(1.5));
    assert_eq!(cfg.regulator.tau_s, 0.3);
    assert_eq!(cfg.regulator.dead_time_s, 0.03);
    let e = SimConfig::load(None, &serde_json::json!({"faults": {"drop": 0.1}}))
        .unwrap_err()
        .to_string();
    assert!(e.contains("unknown field `drop`"), "{e}");
    let e = SimConfig::load(None, &serde_json::json!({"faults": {"corrupt_rate": 2}}))
        .unwrap_err()
        .to_string();
    assert!(e.contains("faults.corrupt_rate"), "{e}");
}
