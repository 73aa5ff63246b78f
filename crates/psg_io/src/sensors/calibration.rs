//! The board calibration file: every per-unit number lives here, never in code.
//! See crates/psg_io/calibration/default.toml for a documented example.
use super::{FlexSensor, PressureSensor, Regulator};
use crate::error::CalibrationError;
use crate::protocol::MAX_CHANNELS;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::Path;

/// Default safe pressure limit, kPa gauge: below the MPXH6400A's ≈300 kPa saturation.
pub const DEFAULT_MAX_PRESSURE_KPA: f64 = 290.0;

/// The sensors and regulator of one channel (finger).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ChannelCalibration {
    pub pressure: PressureSensor,
    pub flex: FlexSensor,
    pub regulator: Regulator,
}

/// The whole board. Missing fields take their documented defaults; unknown
/// fields are an error (a misspelt trim must not silently fall back).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Calibration {
    /// Free text naming the board/rig this file belongs to (e.g. its serial).
    pub board: String,
    /// Gauge reference, kPa absolute; `None` (omitted) = capture it vented at start.
    pub atmospheric_kpa: Option<f64>,
    /// Safety limit: no duty is sent whose set point exceeds this, kPa gauge.
    pub max_pressure_kpa: f64,
    /// One entry per channel, in channel order.
    pub channels: Vec<ChannelCalibration>,
}

impl Default for Calibration {
    fn default() -> Self {
        Calibration::default_gripper(3)
    }
}

impl Calibration {
    /// Datasheet-nominal calibration for `n_channels` channels (1..=6).
    pub fn default_gripper(n_channels: usize) -> Calibration {
        Calibration {
            board: "nominal".into(),
            atmospheric_kpa: None,
            max_pressure_kpa: DEFAULT_MAX_PRESSURE_KPA,
            channels: vec![ChannelCalibration::default(); n_channels.clamp(1, MAX_CHANNELS)],
        }
    }

    pub fn from_toml_str(text: &str) -> Result<Calibration, CalibrationError> {
        let cal: Calibration = toml::from_str(text).map_err(|e| CalibrationError::Parse {
            source_name: "TOML".into(),
            message: e.to_string(),
        })?;
        cal.validate()?;
        Ok(cal)
    }

    pub fn from_json_str(text: &str) -> Result<Calibration, CalibrationError> {
        // serde_json's own errors give only line/column: add the field path.
        let mut de = serde_json::Deserializer::from_str(text);
        let cal: Calibration =
            serde_path_to_error::deserialize(&mut de).map_err(|e| CalibrationError::Parse {
                source_name: "JSON".into(),
                message: format!("field `{}`: {}", e.path(), e.inner()),
            })?;
        de.end().map_err(|e| CalibrationError::Parse {
            source_name: "JSON".into(),
            message: e.to_string(),
        })?;
        cal.validate()?;
        Ok(cal)
    }

    /// Loads a `.json` file as JSON, anything else as TOML.
    pub fn from_path(path: impl AsRef<Path>) -> Result<Calibration, CalibrationError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| CalibrationError::Io {
            path: path.display().to_string(),
            source,
        })?;
        let is_json = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("json"));
        let parsed = if is_json {
            Self::from_json_str(&text)
        } else {
            Self::from_toml_str(&text)
        };
        parsed.map_err(|e| match e {
            CalibrationError::Parse { message, .. } => CalibrationError::Parse {
                source_name: path.display().to_string(),
                message,
            },
            other => other,
        })
    }

    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).expect("a Calibration always serialises to TOML")
    }

    /// Canonical JSON: every field (defaults filled in) in declaration order.
    pub fn canonical_json(&self) -> String {
        serde_json::to_string(self).expect("a Calibration always serialises to JSON")
    }

    /// SHA-256 (lower-case hex) of [`canonical_json`](Self::canonical_json): the
    /// dataset records it, so two files meaning the same calibration hash the same.
    pub fn hash(&self) -> String {
        Sha256::digest(self.canonical_json().as_bytes())
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    }

    /// Highest duty for channel `c`: the duty whose set point is `max_pressure_kpa`, capped at 1.
    pub fn max_safe_duty(&self, c: usize, pwm_high_v: f64) -> f64 {
        let reg = self
            .channels
            .get(c)
            .map(|ch| &ch.regulator)
            .cloned()
            .unwrap_or_default();
        reg.duty_for_kpa(self.max_pressure_kpa, pwm_high_v)
            .clamp(0.0, 1.0)
    }

    /// Checks every value is usable; the error names the field.
    pub fn validate(&self) -> Result<(), CalibrationError> {
        let bad = |field: String, reason: &str| {
            Err(CalibrationError::Invalid {
                field,
                reason: reason.into(),
            })
        };
        if self.channels.is_empty() || self.channels.len() > MAX_CHANNELS {
            return bad("channels".into(), "must list 1 to 6 channels");
        }
        if let Some(p) = self.atmospheric_kpa {
            if !(50.0..=110.0).contains(&p) {
                return bad(
                    "atmospheric_kpa".into(),
                    "must be 50-110 kPa absolute (omit it to capture at start)",
                );
            }
        }
        if !(self.max_pressure_kpa.is_finite() && self.max_pressure_kpa > 0.0) {
            return bad(
                "max_pressure_kpa".into(),
                "must be a positive number of kPa",
            );
        }
        for (i, ch) in self.channels.iter().enumerate() {
            let f = |name: &str| format!("channels[{i}].{name}");
            let p = &ch.pressure;
            for (name, v) in [
                ("pressure.sensitivity_per_kpa", p.sensitivity_per_kpa),
                ("pressure.gain_trim", p.gain_trim),
            ] {
                if !(v.is_finite() && v > 0.0) {
                    return bad(f(name), "must be positive");
                }
            }
            for (name, v) in [
                ("pressure.offset_ratio", p.offset_ratio),
                ("pressure.offset_trim_v", p.offset_trim_v),
                ("pressure.saturation_gauge_kpa", p.saturation_gauge_kpa),
            ] {
                if !v.is_finite() {
                    return bad(f(name), "must be a finite number");
                }
            }
            if p.min_abs_kpa.partial_cmp(&p.max_abs_kpa) != Some(std::cmp::Ordering::Less) {
                return bad(f("pressure.max_abs_kpa"), "must exceed min_abs_kpa");
            }
            if p.rail_low_v.partial_cmp(&p.rail_high_v) != Some(std::cmp::Ordering::Less) {
                return bad(f("pressure.rail_high_v"), "must exceed rail_low_v");
            }
            if self.max_pressure_kpa >= p.saturation_gauge_kpa {
                return bad(
                    "max_pressure_kpa".into(),
                    &format!(
                        "must stay below channel {i}'s pressure sensor saturation ({} kPa)",
                        p.saturation_gauge_kpa
                    ),
                );
            }
            let x = &ch.flex;
            if !(x.r_div_ohm.is_finite() && x.r_div_ohm > 0.0) {
                return bad(f("flex.r_div_ohm"), "must be positive");
            }
            if x.vcc_v.is_some_and(|v| !(v.is_finite() && v > 0.0)) {
                return bad(
                    f("flex.vcc_v"),
                    "must be positive (omit it to use the measured supply)",
                );
            }
            for (name, pt) in [("flex.flat", x.flat), ("flex.bent", x.bent)] {
                if !(pt.resistance_ohm.is_finite()
                    && pt.resistance_ohm > 0.0
                    && pt.angle_deg.is_finite())
                {
                    return bad(
                        f(name),
                        "needs a positive resistance_ohm and a finite angle_deg",
                    );
                }
            }
            if x.flat.resistance_ohm == x.bent.resistance_ohm
                || x.flat.angle_deg == x.bent.angle_deg
            {
                return bad(
                    f("flex.bent"),
                    "must differ from flex.flat in both resistance and angle",
                );
            }
            let r = &ch.regulator;
            for (name, v) in [
                ("regulator.input_full_scale_v", r.input_full_scale_v),
                ("regulator.full_scale_kpa", r.full_scale_kpa),
                ("regulator.gain_trim", r.gain_trim),
            ] {
                if !(v.is_finite() && v > 0.0) {
                    return bad(f(name), "must be positive");
                }
            }
            if !(r.min_set_kpa >= 0.0 && r.min_set_kpa < r.full_scale_kpa) {
                return bad(f("regulator.min_set_kpa"), "must be in 0..full_scale_kpa");
            }
            if !(r.monitor_zero_v.is_finite()
                && r.monitor_full_v.is_finite()
                && r.monitor_full_v > r.monitor_zero_v)
            {
                return bad(f("regulator.monitor_full_v"), "must exceed monitor_zero_v");
            }
        }
        Ok(())
    }
}
