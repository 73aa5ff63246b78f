//! Raw ADC counts → physical units, with per-unit calibration from a file.
//!
//! - [`PressureSensor`]: MPXH6400A, ratiometric on the measured supply, gauge
//!   against a captured or configured atmosphere, saturation flagged;
//! - [`FlexSensor`]: divider volts → resistance → bend angle;
//! - [`Regulator`]: ITV1030 duty → command volts → set pressure, monitor volts → pressure;
//! - [`Calibration`]: the whole board, loaded from TOML or JSON, hashed for the dataset;
//! - [`SensorModel`]: a calibration bound to a board's INFO; converts [`RawSample`]s.
mod calibration;
mod flex;
mod pressure;
mod regulator;

pub use calibration::{Calibration, ChannelCalibration, DEFAULT_MAX_PRESSURE_KPA};
pub use flex::{FlexPoint, FlexReading, FlexSensor};
pub use pressure::{PressureReading, PressureSensor};
pub use regulator::Regulator;

use crate::error::CalibrationError;
use crate::protocol::{Info, RawSample, MAX_CHANNELS};

/// Standard atmosphere, kPa: the gauge reference until one is captured or configured.
pub const STANDARD_ATMOSPHERE_KPA: f64 = 101.325;

/// Absolute pressures, kPa, that a vented sensor may read and still be taken
/// for the atmosphere (sea level to high mountains, with margin); outside it
/// the sensor or its supply is wrong.
pub const PLAUSIBLE_ATMOSPHERE_KPA: std::ops::RangeInclusive<f64> = 50.0..=110.0;

/// Where the gauge reference (atmospheric pressure) came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AtmosphericSource {
    /// `atmospheric_kpa` in the calibration file.
    Configured,
    /// Averaged over this many vented samples at start.
    Captured { samples: usize },
    /// Neither: [`STANDARD_ATMOSPHERE_KPA`] (gauge readings are then ±a few kPa).
    Standard,
}

/// One sample in physical units. Entries `>= n_channels` are 0 / false.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PhysicalSample {
    pub n_channels: u8,
    /// [`crate::protocol::sample_flags`] as sent by the device.
    pub flags: u8,
    /// Measured board supply, volts.
    pub supply_v: f64,
    /// Gauge pressure, kPa.
    pub pressure_kpa: [f64; MAX_CHANNELS],
    /// Absolute pressure, kPa.
    pub pressure_abs_kpa: [f64; MAX_CHANNELS],
    /// Pressure reading at/above saturation or at a rail: do not trust it.
    pub pressure_saturated: [bool; MAX_CHANNELS],
    /// Flex divider output, volts.
    pub flex_v: [f64; MAX_CHANNELS],
    /// Flex sensor resistance, ohms.
    pub flex_ohm: [f64; MAX_CHANNELS],
    /// Bend angle, degrees (NaN when the divider reads open/short).
    pub bend_deg: [f64; MAX_CHANNELS],
    /// Regulator monitor output converted to kPa gauge.
    pub monitor_kpa: [f64; MAX_CHANNELS],
    /// Applied duty, 0..1.
    pub duty: [f64; MAX_CHANNELS],
    /// Regulator set point for the applied duty, kPa gauge.
    pub set_kpa: [f64; MAX_CHANNELS],
}

impl PhysicalSample {
    /// Bit `c` set when channel `c`'s pressure reading is saturated.
    pub fn saturated_mask(&self) -> u8 {
        self.pressure_saturated
            .iter()
            .enumerate()
            .fold(0, |m, (c, &s)| m | (u8::from(s) << c))
    }
}

/// A calibration bound to one board (its INFO) and a gauge reference.
#[derive(Clone, Debug)]
pub struct SensorModel {
    calibration: Calibration,
    info: Info,
    atmospheric_kpa: [f64; MAX_CHANNELS],
    atmospheric_source: AtmosphericSource,
}

impl SensorModel {
    /// Fails when the calibration covers fewer channels than the board reports.
    pub fn new(calibration: Calibration, info: Info) -> Result<SensorModel, CalibrationError> {
        let board = usize::from(info.n_channels);
        if board == 0 || board > MAX_CHANNELS || calibration.channels.len() < board {
            return Err(CalibrationError::ChannelCount {
                calibrated: calibration.channels.len(),
                board,
            });
        }
        let (atm, source) = match calibration.atmospheric_kpa {
            Some(p) => (p, AtmosphericSource::Configured),
            None => (STANDARD_ATMOSPHERE_KPA, AtmosphericSource::Standard),
        };
        Ok(SensorModel {
            calibration,
            info,
            atmospheric_kpa: [atm; MAX_CHANNELS],
            atmospheric_source: source,
        })
    }

    pub fn calibration(&self) -> &Calibration {
        &self.calibration
    }

    pub fn info(&self) -> &Info {
        &self.info
    }

    /// The gauge reference per channel, kPa absolute.
    pub fn atmospheric_kpa(&self) -> [f64; MAX_CHANNELS] {
        self.atmospheric_kpa
    }

    pub fn atmospheric_source(&self) -> AtmosphericSource {
        self.atmospheric_source
    }

    /// Captures the gauge reference from samples taken with every valve vented
    /// (all applied duties 0): the mean absolute pressure per channel. Per-channel
    /// averaging also cancels each unit's residual offset at 0 kPa gauge.
    /// A configured `atmospheric_kpa` is replaced.
    pub fn capture_atmospheric(
        &mut self,
        vented: &[RawSample],
    ) -> Result<[f64; MAX_CHANNELS], CalibrationError> {
        let invalid = |reason: String| CalibrationError::Invalid {
            field: "atmospheric_kpa (capture)".into(),
            reason,
        };
        if vented.is_empty() {
            return Err(invalid("needs at least one vented sample".into()));
        }
        let n = usize::from(self.info.n_channels);
        let mut sum = [0.0; MAX_CHANNELS];
        for (i, s) in vented.iter().enumerate() {
            if s.duty[..n].iter().any(|&d| d != 0) {
                return Err(invalid(format!(
                    "sample {i} has a non-zero duty: the fingers are not vented"
                )));
            }
            let vs = self.info.supply_volts(s.supply);
            for (c, acc) in sum.iter_mut().enumerate().take(n) {
                *acc += self.calibration.channels[c]
                    .pressure
                    .abs_kpa(self.info.counts_to_volts(s.pressure[c]), vs);
            }
        }
        let mut atm = self.atmospheric_kpa;
        for c in 0..n {
            let p = sum[c] / vented.len() as f64;
            if !PLAUSIBLE_ATMOSPHERE_KPA.contains(&p) {
                let (lo, hi) = PLAUSIBLE_ATMOSPHERE_KPA.into_inner();
                return Err(invalid(format!("channel {c} reads {p:.1} kPa absolute when vented (expected {lo}-{hi}): check sensor and supply")));
            }
            atm[c] = p;
        }
        self.atmospheric_kpa = atm;
        self.atmospheric_source = AtmosphericSource::Captured {
            samples: vented.len(),
        };
        Ok(atm)
    }

    /// Sets the gauge reference per channel (kPa absolute), e.g. one captured
    /// earlier in the session and stored with the dataset.
    pub fn set_atmospheric_kpa(&mut self, atmospheric_kpa: [f64; MAX_CHANNELS]) {
        self.atmospheric_kpa = atmospheric_kpa;
        self.atmospheric_source = AtmosphericSource::Configured;
    }

    /// Converts one raw sample. Channels beyond the calibration are left 0.
    pub fn convert(&self, raw: &RawSample) -> PhysicalSample {
        let info = &self.info;
        let n = raw.channels().min(self.calibration.channels.len());
        let supply_v = info.supply_volts(raw.supply);
        let adc_max = info.adc_max_counts();
        let pwm_high_v = info.pwm_high_volts();
        let mut out = PhysicalSample {
            n_channels: n as u8,
            flags: raw.flags,
            supply_v,
            ..PhysicalSample::default()
        };
        for c in 0..n {
            let ch = &self.calibration.channels[c];
            let counts = raw.pressure[c];
            let p = ch.pressure.read(
                info.counts_to_volts(counts),
                supply_v,
                self.atmospheric_kpa[c],
                counts == 0 || counts >= adc_max,
            );
            out.pressure_kpa[c] = p.gauge_kpa;
            out.pressure_abs_kpa[c] = p.abs_kpa;
            out.pressure_saturated[c] = p.saturated;
            let f = ch.flex.read(info.counts_to_volts(raw.flex[c]), supply_v);
            out.flex_v[c] = f.volts;
            out.flex_ohm[c] = f.resistance_ohm;
            out.bend_deg[c] = f.angle_deg;
            out.monitor_kpa[c] = ch
                .regulator
                .monitor_kpa(info.counts_to_volts(raw.monitor[c]));
            out.duty[c] = f64::from(raw.duty[c]) / f64::from(u16::MAX);
            out.set_kpa[c] = ch.regulator.set_kpa(out.duty[c], pwm_high_v);
        }
        out
    }

    /// Highest duty (0..1) channel `c` may be commanded: the duty whose set point is
    /// `max_pressure_kpa`, capped at 1.
    pub fn max_safe_duty(&self, c: usize) -> f64 {
        self.calibration
            .max_safe_duty(c, self.info.pwm_high_volts())
    }
}
