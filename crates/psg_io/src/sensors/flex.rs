//! SparkFun 4.5" flex sensor (Spectra Symbol FS-L-0095-103-ST) in a voltage divider.
//!
//! Wiring (docs/hardware.md): the sensor from Vcc to the ADC pin, `R_div` from the pin
//! to ground, so `V = Vcc · R_div / (R_div + R)` and `R = R_div · (Vcc / V − 1)`.
//! Bend angle is linear in resistance between two per-unit calibration points.
use serde::{Deserialize, Serialize};

/// A calibration point: the resistance measured at a known bend angle.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlexPoint {
    /// Sensor resistance at this angle, ohms.
    pub resistance_ohm: f64,
    /// Bend angle, degrees (0 = flat).
    pub angle_deg: f64,
}

/// One flex sensor and its divider. Units vary 10–37 kΩ flat: calibrate each.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FlexSensor {
    /// Fixed divider resistor from the ADC pin to ground, ohms (47 kΩ).
    pub r_div_ohm: f64,
    /// Divider supply in volts; `None` = the measured board supply (ratiometric).
    pub vcc_v: Option<f64>,
    /// Calibration point with the finger flat (SparkFun typical 37.3 kΩ at 0°).
    pub flat: FlexPoint,
    /// Calibration point bent (SparkFun typical 90 kΩ at 90°).
    pub bent: FlexPoint,
}

impl Default for FlexSensor {
    fn default() -> Self {
        FlexSensor {
            r_div_ohm: 47_000.0,
            vcc_v: None,
            flat: FlexPoint {
                resistance_ohm: 37_300.0,
                angle_deg: 0.0,
            },
            bent: FlexPoint {
                resistance_ohm: 90_000.0,
                angle_deg: 90.0,
            },
        }
    }
}

/// A converted flex reading.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlexReading {
    /// Divider output, volts.
    pub volts: f64,
    /// Sensor resistance, ohms (infinite for an open sensor).
    pub resistance_ohm: f64,
    /// Bend angle, degrees (NaN when `valid` is false).
    pub angle_deg: f64,
    /// False when the output is at 0 V (open sensor) or at/above Vcc (shorted).
    pub valid: bool,
}

impl FlexSensor {
    /// Sensor resistance from the divider output `v` and its supply `vcc`.
    pub fn resistance_ohm(&self, v: f64, vcc: f64) -> f64 {
        if v <= 0.0 {
            return f64::INFINITY;
        }
        self.r_div_ohm * (vcc / v - 1.0)
    }

    /// Divider output for a sensor resistance (the inverse; tests and emulator).
    pub fn volts(&self, resistance_ohm: f64, vcc: f64) -> f64 {
        vcc * self.r_div_ohm / (self.r_div_ohm + resistance_ohm)
    }

    /// Bend angle for a resistance: linear through the flat and bent points.
    pub fn angle_deg(&self, resistance_ohm: f64) -> f64 {
        let (a, b) = (self.flat, self.bent);
        a.angle_deg
            + (resistance_ohm - a.resistance_ohm) * (b.angle_deg - a.angle_deg)
                / (b.resistance_ohm - a.resistance_ohm)
    }

    /// Resistance at a bend angle (inverse of [`angle_deg`](Self::angle_deg)).
    pub fn resistance_at(&self, angle_deg: f64) -> f64 {
        let (a, b) = (self.flat, self.bent);
        a.resistance_ohm
            + (angle_deg - a.angle_deg) * (b.resistance_ohm - a.resistance_ohm)
                / (b.angle_deg - a.angle_deg)
    }

    /// Full reading; `board_supply_v` is used unless `vcc_v` is configured.
    pub fn read(&self, v: f64, board_supply_v: f64) -> FlexReading {
        let vcc = self.vcc_v.unwrap_or(board_supply_v);
        let valid = v > 0.0 && v < vcc;
        let resistance_ohm = self.resistance_ohm(v, vcc);
        let angle_deg = if valid {
            self.angle_deg(resistance_ohm)
        } else {
            f64::NAN
        };
        FlexReading {
            volts: v,
            resistance_ohm,
            angle_deg,
            valid,
        }
    }
}
