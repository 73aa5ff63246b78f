//! SMC ITV1030 electro-pneumatic regulator (0–10 V input, 1–5 V monitor output).
//!
//! duty (0..1) → command volts (`duty · pwm_high_v`, from INFO) → set pressure,
//! linear 0–10 V ↔ 0–500 kPa gauge, clipped to the set range 5–500 kPa.
//! The monitor output reads 1–5 V ↔ 0–500 kPa.
use serde::{Deserialize, Serialize};

/// One regulator. Defaults are the ITV1030-31 nominal values.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Regulator {
    /// Command voltage that sets full-scale pressure, volts (10 for the 0–10 V input).
    pub input_full_scale_v: f64,
    /// Set pressure at full-scale input, kPa gauge (500).
    pub full_scale_kpa: f64,
    /// Lowest set pressure, kPa gauge (5); commands below it are clipped up.
    pub min_set_kpa: f64,
    /// Monitor output at 0 kPa, volts (1).
    pub monitor_zero_v: f64,
    /// Monitor output at full scale, volts (5).
    pub monitor_full_v: f64,
    /// Per-unit gain trim of the set point (measured/nominal; 1 = nominal).
    pub gain_trim: f64,
}

impl Default for Regulator {
    fn default() -> Self {
        Regulator {
            input_full_scale_v: 10.0,
            full_scale_kpa: 500.0,
            min_set_kpa: 5.0,
            monitor_zero_v: 1.0,
            monitor_full_v: 5.0,
            gain_trim: 1.0,
        }
    }
}

impl Regulator {
    /// Command voltage for a duty in 0..1 and the INFO `pwm_high_v`.
    pub fn command_volts(&self, duty: f64, pwm_high_v: f64) -> f64 {
        duty * pwm_high_v
    }

    /// Set pressure (kPa gauge) the regulator holds for a command voltage.
    pub fn set_kpa_for_volts(&self, volts: f64) -> f64 {
        let kpa = volts / self.input_full_scale_v * self.full_scale_kpa * self.gain_trim;
        kpa.clamp(self.min_set_kpa, self.full_scale_kpa)
    }

    /// Set pressure (kPa gauge) for a duty in 0..1.
    pub fn set_kpa(&self, duty: f64, pwm_high_v: f64) -> f64 {
        self.set_kpa_for_volts(self.command_volts(duty, pwm_high_v))
    }

    /// Duty that commands `kpa` gauge (inverse of [`set_kpa`](Self::set_kpa) inside the set range).
    /// Not clamped: a value above 1 means the output stage cannot reach `kpa`.
    pub fn duty_for_kpa(&self, kpa: f64, pwm_high_v: f64) -> f64 {
        kpa / (self.full_scale_kpa * self.gain_trim) * self.input_full_scale_v / pwm_high_v
    }

    /// Pressure (kPa gauge) from the monitor output voltage. Not clipped.
    pub fn monitor_kpa(&self, volts: f64) -> f64 {
        (volts - self.monitor_zero_v) / (self.monitor_full_v - self.monitor_zero_v)
            * self.full_scale_kpa
    }

    /// Monitor voltage for a pressure (inverse; tests and emulator).
    pub fn monitor_volts(&self, kpa: f64) -> f64 {
        self.monitor_zero_v
            + kpa / self.full_scale_kpa * (self.monitor_full_v - self.monitor_zero_v)
    }
}
