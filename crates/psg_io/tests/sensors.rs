//! Sensor models against datasheet numbers, and calibration files.
mod common;

use psg_io::error::CalibrationError;
use psg_io::protocol::{Info, RawSample};
use psg_io::sensors::*;

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

/// The shared test board (12-bit ADC at 5 V, 1:2 supply divider, 10 V PWM).
fn info() -> Info {
    Info {
        fw_version: [1, 0, 0],
        overpressure_counts: 3944,
        serial: 7,
        ..common::test_info()
    }
}

fn volts_to_counts(v: f64) -> u16 {
    (v / 5.0 * 4095.0).round() as u16
}

#[test]
fn mpxh6400a_matches_the_datasheet_at_5v() {
    let s = PressureSensor::default();
    assert!(close(s.vout(101.325, 5.0), 1.18, 0.005), "≈1.18 V at rest");
    assert!(close(s.vout(20.0, 5.0), 0.2, 1e-3));
    assert!(close(s.vout(400.0, 5.0), 4.8, 1e-3));
    assert!(
        close(
            (s.vout(200.0, 5.0) - s.vout(100.0, 5.0)) / 100.0 * 1000.0,
            12.1,
            0.01
        ),
        "12.1 mV/kPa"
    );
    assert!(close(s.abs_kpa(1.1844, 5.0), 101.325, 0.01));
    // Ratiometric: the same pressure at a 4.8 V supply gives a lower voltage but the same reading.
    let v48 = s.vout(150.0, 4.8);
    assert!(v48 < s.vout(150.0, 5.0));
    assert!(close(s.abs_kpa(v48, 4.8), 150.0, 1e-9));
}

#[test]
fn per_unit_trims_shift_the_reading() {
    let trimmed = PressureSensor {
        offset_trim_v: 0.05,
        gain_trim: 1.02,
        ..PressureSensor::default()
    };
    let v = trimmed.vout(180.0, 5.0);
    assert!(close(trimmed.abs_kpa(v, 5.0), 180.0, 1e-9));
    assert!(
        !close(PressureSensor::default().abs_kpa(v, 5.0), 180.0, 1.0),
        "the nominal model reads this unit wrong"
    );
}

#[test]
fn saturation_is_flagged_not_clipped() {
    let s = PressureSensor::default();
    let atm = 101.325;
    let ok = s.read(s.vout(atm + 289.0, 5.0), 5.0, atm, false);
    assert!(!ok.saturated && close(ok.gauge_kpa, 289.0, 1e-9));
    let sat = s.read(s.vout(atm + 310.0, 5.0), 5.0, atm, false);
    assert!(sat.saturated);
    assert!(
        close(sat.gauge_kpa, 310.0, 1e-9),
        "value kept as measured: {}",
        sat.gauge_kpa
    );
    assert!(s.read(4.95, 5.0, atm, false).saturated, "high output rail");
    assert!(
        s.read(0.05, 5.0, atm, false).saturated,
        "low rail / open wire"
    );
    assert!(s.read(2.0, 5.0, atm, true).saturated, "ADC rail");
}

#[test]
fn flex_divider_matches_the_hardware_table() {
    let f = FlexSensor::default();
    for (r, v) in [
        (10_000.0, 4.12),
        (30_000.0, 3.05),
        (37_300.0, 2.79),
        (70_000.0, 2.01),
        (90_000.0, 1.72),
        (110_000.0, 1.50),
    ] {
        assert!(
            close(f.volts(r, 5.0), v, 0.006),
            "{r} ohm -> {} V, table {v}",
            f.volts(r, 5.0)
        );
        assert!(close(f.resistance_ohm(f.volts(r, 5.0), 5.0), r, 1e-6));
    }
    let flat = f.read(f.volts(37_300.0, 5.0), 5.0);
    assert!(flat.valid && close(flat.angle_deg, 0.0, 1e-9));
    let bent = f.read(f.volts(90_000.0, 5.0), 5.0);
    assert!(close(bent.angle_deg, 90.0, 1e-9));
    assert!(close(
        f.read(f.volts(f.resistance_at(45.0), 5.0), 5.0).angle_deg,
        45.0,
        1e-9
    ));
    let open = f.read(0.0, 5.0);
    assert!(!open.valid && open.angle_deg.is_nan() && open.resistance_ohm.is_infinite());
    // A configured divider supply overrides the measured one.
    let fixed = FlexSensor {
        vcc_v: Some(3.3),
        ..FlexSensor::default()
    };
    assert!(close(
        fixed.read(fixed.volts(50_000.0, 3.3), 5.0).resistance_ohm,
        50_000.0,
        1e-6
    ));
}

#[test]
fn itv1030_duty_set_point_and_monitor() {
    let r = Regulator::default();
    assert!(close(r.set_kpa(0.58, 10.0), 290.0, 1e-9));
    assert!(close(r.set_kpa(1.0, 10.0), 500.0, 1e-9));
    assert!(
        close(r.set_kpa(0.0, 10.0), 5.0, 1e-9),
        "clipped up to the 5 kPa minimum"
    );
    assert!(
        close(r.set_kpa(1.0, 5.0), 250.0, 1e-9),
        "a 5 V output stage reaches half scale"
    );
    assert!(close(r.duty_for_kpa(290.0, 10.0), 0.58, 1e-12));
    assert!(
        r.duty_for_kpa(400.0, 5.0) > 1.0,
        "unreachable set points are not clamped silently"
    );
    assert!(close(r.monitor_kpa(1.0), 0.0, 1e-12));
    assert!(close(r.monitor_kpa(3.0), 250.0, 1e-12));
    assert!(close(r.monitor_kpa(5.0), 500.0, 1e-12));
    assert!(close(r.monitor_kpa(r.monitor_volts(123.0)), 123.0, 1e-9));
}

#[test]
fn sensor_model_converts_a_raw_sample() {
    let cal = Calibration::default_gripper(3);
    let ch = &cal.channels[0];
    let vs = 5.0;
    let atm = 101.325;
    let p_counts = [0.0, 100.0, 250.0].map(|g| volts_to_counts(ch.pressure.vout(atm + g, vs)));
    let f_counts = [37_300.0, 60_000.0, 90_000.0].map(|r| volts_to_counts(ch.flex.volts(r, vs)));
    let m_counts = [0.0, 100.0, 250.0].map(|k| volts_to_counts(ch.regulator.monitor_volts(k)));
    let pad = |a: [u16; 3]| [a[0], a[1], a[2], 0, 0, 0];
    let raw = RawSample {
        n_channels: 3,
        flags: 0,
        supply: volts_to_counts(vs / 2.0),
        pressure: pad(p_counts),
        flex: pad(f_counts),
        monitor: pad(m_counts),
        duty: [0, 13107, 65535, 0, 0, 0],
    };
    let mut model = SensorModel::new(cal.clone(), info()).unwrap();
    assert_eq!(model.atmospheric_source(), AtmosphericSource::Standard);
    let p = model.convert(&raw);
    assert!(close(p.supply_v, 5.0, 0.003));
    for (c, want) in [0.0, 100.0, 250.0].into_iter().enumerate() {
        assert!(
            close(p.pressure_kpa[c], want, 0.7),
            "ch{c} {} kPa",
            p.pressure_kpa[c]
        ); // 12-bit step ≈ 0.1 kPa
        assert!(close(p.monitor_kpa[c], want, 0.7));
    }
    assert!(close(p.bend_deg[0], 0.0, 0.5) && close(p.bend_deg[2], 90.0, 0.5));
    assert!(close(p.duty[1], 0.2, 1e-9) && close(p.set_kpa[1], 100.0, 1e-6));
    assert_eq!(p.saturated_mask(), 0);

    // Capture the gauge reference vented: channel 1 reads 100 kPa above it only when pressurised.
    let vented = RawSample {
        pressure: pad([p_counts[0]; 3]),
        duty: [0; 6],
        ..raw
    };
    let atm_captured = model.capture_atmospheric(&[vented, vented]).unwrap();
    assert!(close(atm_captured[0], atm, 0.7));
    assert_eq!(
        model.atmospheric_source(),
        AtmosphericSource::Captured { samples: 2 }
    );
    assert!(close(model.convert(&vented).pressure_kpa[2], 0.0, 1e-9));
    let err = model.capture_atmospheric(&[raw]).unwrap_err();
    assert!(err.to_string().contains("non-zero duty"), "{err}");
    assert!(model.capture_atmospheric(&[]).is_err());
}

#[test]
fn a_saturated_channel_shows_in_the_mask() {
    let cal = Calibration::default_gripper(3);
    let raw = RawSample {
        n_channels: 3,
        supply: 2048,
        pressure: [970, 4095, 970, 0, 0, 0],
        flex: [2500; 6],
        monitor: [819; 6],
        ..RawSample::default()
    };
    let p = SensorModel::new(cal, info()).unwrap().convert(&raw);
    assert_eq!(p.saturated_mask(), 0b010);
    assert!(
        p.pressure_kpa[1] > 290.0,
        "reported as measured, not clipped"
    );
}

#[test]
fn model_refuses_a_calibration_with_too_few_channels() {
    let err = SensorModel::new(Calibration::default_gripper(1), info()).unwrap_err();
    assert!(
        matches!(
            err,
            CalibrationError::ChannelCount {
                calibrated: 1,
                board: 3
            }
        ),
        "{err}"
    );
}

#[test]
fn max_safe_duty_follows_the_pressure_limit() {
    let cal = Calibration::default_gripper(3);
    assert!(close(cal.max_safe_duty(0, 10.0), 0.58, 1e-12));
    assert_eq!(
        cal.max_safe_duty(0, 5.0),
        1.0,
        "the 5 V stage cannot reach 290 kPa"
    );
    let model = SensorModel::new(cal, info()).unwrap();
    assert!(close(model.max_safe_duty(2), 0.58, 1e-12));
}

const DEFAULT_TOML: &str = include_str!("../calibration/default.toml");

#[test]
fn the_shipped_example_file_is_the_documented_default() {
    let cal = Calibration::from_toml_str(DEFAULT_TOML).unwrap();
    assert_eq!(cal, Calibration::default_gripper(3));
    assert_eq!(cal.hash(), Calibration::default_gripper(3).hash());
    assert_eq!(cal.hash().len(), 64);
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/calibration/default.toml");
    assert_eq!(Calibration::from_path(path).unwrap(), cal);
}

#[test]
fn toml_json_round_trips_keep_the_hash_and_trims_change_it() {
    let mut cal = Calibration::default_gripper(3);
    cal.channels[1].pressure.offset_trim_v = 0.031;
    cal.atmospheric_kpa = Some(99.8);
    let from_toml = Calibration::from_toml_str(&cal.to_toml_string()).unwrap();
    let from_json = Calibration::from_json_str(&cal.canonical_json()).unwrap();
    assert_eq!(from_toml, cal);
    assert_eq!(from_json.hash(), cal.hash());
    assert_ne!(cal.hash(), Calibration::default_gripper(3).hash());
}

#[test]
fn minimal_file_takes_defaults() {
    let cal = Calibration::from_toml_str(
        "[[channels]]\n[channels.flex]\nflat = { resistance_ohm = 25000.0, angle_deg = 0.0 }\n",
    )
    .unwrap();
    assert_eq!(cal.channels.len(), 1);
    assert_eq!(cal.channels[0].flex.flat.resistance_ohm, 25_000.0);
    assert_eq!(cal.channels[0].pressure, PressureSensor::default());
    assert_eq!(cal.max_pressure_kpa, 290.0);
}

#[test]
fn parse_errors_name_the_field() {
    let unknown =
        Calibration::from_toml_str("[[channels]]\n[channels.pressure]\ngain_trimm = 1.0\n")
            .unwrap_err();
    assert!(matches!(unknown, CalibrationError::Parse { .. }));
    assert!(unknown.to_string().contains("gain_trimm"), "{unknown}");
    let wrong_type =
        Calibration::from_toml_str("max_pressure_kpa = \"high\"\n[[channels]]\n").unwrap_err();
    assert!(
        wrong_type.to_string().contains("max_pressure_kpa"),
        "{wrong_type}"
    );
    let json =
        Calibration::from_json_str(r#"{"channels": [{"flex": {"r_div_ohm": "x"}}]}"#).unwrap_err();
    assert!(
        json.to_string().contains("channels[0].flex.r_div_ohm"),
        "{json}"
    );
}

#[test]
fn invalid_values_name_the_field_path() {
    let e = Calibration::from_toml_str(
        "[[channels]]\n[[channels]]\n[channels.flex]\nr_div_ohm = -5.0\n",
    )
    .unwrap_err();
    assert!(e.to_string().contains("channels[1].flex.r_div_ohm"), "{e}");
    let e = Calibration::from_toml_str("max_pressure_kpa = 320.0\n[[channels]]\n").unwrap_err();
    assert!(
        e.to_string().contains("max_pressure_kpa") && e.to_string().contains("saturation"),
        "{e}"
    );
    let e = Calibration::from_toml_str("atmospheric_kpa = 1013.0\n[[channels]]\n").unwrap_err();
    assert!(e.to_string().contains("atmospheric_kpa"), "{e}");
    let e = Calibration::from_toml_str("channels = []\n").unwrap_err();
    assert!(e.to_string().contains("channels"), "{e}");
    let e = Calibration::from_toml_str(
        "[[channels]]\n[channels.flex]\nbent = { resistance_ohm = 37300.0, angle_deg = 90.0 }\n",
    )
    .unwrap_err();
    assert!(e.to_string().contains("channels[0].flex.bent"), "{e}");
}

#[test]
fn a_missing_file_is_an_io_error_naming_the_path() {
    let e = Calibration::from_path("/nonexistent/cal.toml").unwrap_err();
    assert!(
        matches!(e, CalibrationError::Io { .. }) && e.to_string().contains("/nonexistent/cal.toml"),
        "{e}"
    );
}
