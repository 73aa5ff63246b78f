//! Settings of one device session.
use std::time::Duration;

use crate::sensors::Calibration;

/// Settings of one device session.
#[derive(Clone, Debug)]
pub struct PsocConfig {
    /// Board calibration; `None` = the nominal gripper calibration for the
    /// channel count INFO reports.
    pub calibration: Option<Calibration>,
    /// Overrides the calibration's pressure limit (kPa gauge) that duties are
    /// clamped to.
    pub max_pressure_kpa: Option<f64>,
    /// How long GET_INFO and the first samples may take.
    pub handshake_timeout: Duration,
    /// The atmospheric reference is taken once the vented pressure has been
    /// still for this long (device time): on every channel the means of the
    /// window's two halves differ by at most `atmosphere_still_kpa`. Its
    /// newer half is averaged into the reference. 1 s: a vented finger (time
    /// constant about 0.2 s) is then within ~0.1 kPa of the atmosphere, one
    /// venting with 1 s within ~1.5 kPa.
    pub atmosphere_still: Duration,
    /// The largest half-to-half change of the still window, kPa: above the
    /// noise of two 50-sample means of a sensor with ~2 kPa of noise
    /// (~0.4 kPa), far below a venting chamber.
    pub atmosphere_still_kpa: f64,
    /// Give up waiting for still pressure after this long (host time), with
    /// `PsocError::NotSettled`; at start, and after each reconnect.
    pub atmosphere_timeout: Duration,
    /// Least time between two reconnect attempts after the link is lost.
    pub reconnect_interval: Duration,
}

impl Default for PsocConfig {
    fn default() -> Self {
        PsocConfig {
            calibration: None,
            max_pressure_kpa: None,
            handshake_timeout: Duration::from_secs(2),
            atmosphere_still: Duration::from_secs(1),
            atmosphere_still_kpa: 1.0,
            atmosphere_timeout: Duration::from_secs(10),
            reconnect_interval: Duration::from_millis(500),
        }
    }
}
