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
    /// Vented samples averaged for the atmospheric reference at start.
    pub atmosphere_samples: usize,
    /// Least time between two reconnect attempts after the link is lost.
    pub reconnect_interval: Duration,
}

impl Default for PsocConfig {
    fn default() -> Self {
        PsocConfig {
            calibration: None,
            max_pressure_kpa: None,
            handshake_timeout: Duration::from_secs(2),
            atmosphere_samples: 5,
            reconnect_interval: Duration::from_millis(500),
        }
    }
}
