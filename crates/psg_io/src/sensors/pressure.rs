//! NXP MPXH6400A absolute pressure sensor, ratiometric on its supply.
//!
//! Datasheet transfer function: `Vout = Vs · (0.002421 · P_abs − 0.00842)`, P in kPa,
//! valid 20–400 kPa. On the rig the sensor saturates near 300 kPa gauge.
use serde::{Deserialize, Serialize};

/// One MPXH6400A unit. Defaults are the datasheet nominal values.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PressureSensor {
    /// Slope of Vout/Vs per kPa absolute (datasheet 0.002421).
    pub sensitivity_per_kpa: f64,
    /// Vout/Vs at 0 kPa absolute (datasheet −0.00842).
    pub offset_ratio: f64,
    /// Per-unit offset trim in volts, subtracted from the measured output
    /// (datasheet tolerance ±1.5 % of V_FSS ≈ ±69 mV).
    pub offset_trim_v: f64,
    /// Per-unit gain trim: the measured output is divided by it (1 = nominal).
    pub gain_trim: f64,
    /// Lowest absolute pressure of the specified range, kPa (20).
    pub min_abs_kpa: f64,
    /// Highest absolute pressure of the specified range, kPa (400).
    pub max_abs_kpa: f64,
    /// Gauge pressure at and above which a reading counts as saturated (300 kPa).
    pub saturation_gauge_kpa: f64,
    /// Output at or below this (V) is the low rail: open wire or saturation (0.1 V).
    pub rail_low_v: f64,
    /// Output at or above this (V) is the high rail (4.9 V).
    pub rail_high_v: f64,
}

impl Default for PressureSensor {
    fn default() -> Self {
        PressureSensor {
            sensitivity_per_kpa: 0.002421,
            offset_ratio: -0.00842,
            offset_trim_v: 0.0,
            gain_trim: 1.0,
            min_abs_kpa: 20.0,
            max_abs_kpa: 400.0,
            saturation_gauge_kpa: 300.0,
            rail_low_v: 0.1,
            rail_high_v: 4.9,
        }
    }
}

/// A converted pressure reading. The values are never clipped: a reading
/// outside the trustworthy range is reported as measured and flagged.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PressureReading {
    /// Absolute pressure, kPa.
    pub abs_kpa: f64,
    /// Gauge pressure (absolute − atmospheric), kPa.
    pub gauge_kpa: f64,
    /// At/above the saturation gauge pressure, outside 20–400 kPa abs, or at an output/ADC rail.
    pub saturated: bool,
}

impl PressureSensor {
    /// Absolute pressure (kPa) from the output voltage and the measured supply `vs`.
    pub fn abs_kpa(&self, vout: f64, vs: f64) -> f64 {
        let v = (vout - self.offset_trim_v) / self.gain_trim;
        (v / vs - self.offset_ratio) / self.sensitivity_per_kpa
    }

    /// Output voltage of this unit at `abs_kpa` and supply `vs` (the inverse; used by tests and the emulator).
    pub fn vout(&self, abs_kpa: f64, vs: f64) -> f64 {
        vs * (self.sensitivity_per_kpa * abs_kpa + self.offset_ratio) * self.gain_trim
            + self.offset_trim_v
    }

    /// Full reading. `at_adc_rail` is true when the raw counts are 0 or full scale.
    pub fn read(
        &self,
        vout: f64,
        vs: f64,
        atmospheric_kpa: f64,
        at_adc_rail: bool,
    ) -> PressureReading {
        let abs_kpa = self.abs_kpa(vout, vs);
        let gauge_kpa = abs_kpa - atmospheric_kpa;
        let saturated = at_adc_rail
            || !gauge_kpa.is_finite()
            || gauge_kpa >= self.saturation_gauge_kpa
            || abs_kpa < self.min_abs_kpa
            || abs_kpa > self.max_abs_kpa
            || vout <= self.rail_low_v
            || vout >= self.rail_high_v;
        PressureReading {
            abs_kpa,
            gauge_kpa,
            saturated,
        }
    }
}
