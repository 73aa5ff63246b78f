//! The atmospheric (gauge) reference, taken only once the vented pressure is
//! still, so that a chamber still venting after a pressurised run is never
//! read as the atmosphere.
//!
//! The rule (docs/protocol.md, "Atmospheric reference"): vented SAMPLEs (every
//! applied duty 0) are kept for the last `still` of device time. The pressure
//! is still when that window spans `still`, and on every channel the mean
//! absolute pressure of the window's first half and that of its second half
//! differ by at most `still_kpa` (a venting chamber falls by far more; the
//! sensor's noise averages out over the halves), and each channel's mean lies
//! in [`PLAUSIBLE_ATMOSPHERE_KPA`] (a stuck or saturated sensor is still, but
//! not the atmosphere). The reference is then the mean of the window's newer
//! half per channel (for an exponential vent the newer half is the closer to
//! the atmosphere: with a 0.2 s time constant and a 1 s window, within 0.1 kPa
//! at a 1 kPa threshold).
//! A sample that is not vented, a device clock that runs backwards (a
//! reboot) or a gap of more than a fifth of the window between two samples
//! (a stall) empties the window.
use std::collections::VecDeque;

use crate::protocol::{RawSample, MAX_CHANNELS};
use crate::sensors::PLAUSIBLE_ATMOSPHERE_KPA;

/// A reference that was taken: what it is and how long it took.
#[derive(Clone, Debug, PartialEq)]
pub struct AtmosphericReference {
    /// kPa absolute, one per channel.
    pub atmospheric_kpa: Vec<f64>,
    /// Host seconds from the start of the wait (VENT at start, or the
    /// reconnect) until the pressure had been still for the window.
    pub settle_s: f64,
    /// Vented samples averaged (the still window's newer half).
    pub samples: usize,
    /// Host ns when it was taken.
    pub taken_ns: u64,
    /// Which take this is: 1 at start, +1 after each reconnect.
    pub index: u64,
}

/// The wait for still vented pressure.
pub(super) struct Settler {
    still_kpa: f64,
    still_us: u64,
    n: usize,
    /// `(device µs, absolute kPa per channel, raw)` of the vented samples in the window.
    window: VecDeque<(u64, [f64; MAX_CHANNELS], RawSample)>,
    /// Host ns when the wait began.
    pub(super) began_ns: u64,
    /// The largest half-to-half change on the last full window, kPa (NaN before one).
    pub(super) last_change_kpa: f64,
    /// The last full window's newer-half mean, kPa absolute, per channel (for the error message).
    pub(super) last_mean_kpa: Vec<f64>,
}

impl Settler {
    pub(super) fn new(n: usize, still_kpa: f64, still_us: u64, began_ns: u64) -> Settler {
        Settler {
            still_kpa,
            still_us: still_us.max(1),
            n,
            window: VecDeque::new(),
            began_ns,
            last_change_kpa: f64::NAN,
            last_mean_kpa: Vec::new(),
        }
    }

    /// A sample that is not vented breaks the run: start over.
    pub(super) fn interrupt(&mut self) {
        self.window.clear();
    }

    /// Take in one vented sample; once the pressure is still, the samples of
    /// the window's newer half (the reference's).
    pub(super) fn push(
        &mut self,
        device_us: u64,
        abs_kpa: [f64; MAX_CHANNELS],
        raw: RawSample,
    ) -> Option<Vec<RawSample>> {
        if let Some(&(t, _, _)) = self.window.back() {
            // A reboot, or samples missing (a stall): stillness is not known across it.
            if device_us < t || device_us - t > self.still_us / 5 {
                self.interrupt();
            }
        }
        self.window.push_back((device_us, abs_kpa, raw));
        // Keep one sample at or before the window's start, so that the span
        // says whether the window covers `still`.
        while self.window.len() > 1 && self.window[1].0 + self.still_us <= device_us {
            self.window.pop_front();
        }
        let span = device_us - self.window.front().map_or(device_us, |w| w.0);
        if span < self.still_us || self.window.len() < 4 {
            return None;
        }
        let half = self.window.len() / 2;
        let mean = |range: std::ops::Range<usize>, c: usize| {
            let len = range.len() as f64;
            range.map(|i| self.window[i].1[c]).sum::<f64>() / len
        };
        let mut change: f64 = 0.0;
        let mut means = Vec::with_capacity(self.n);
        let mut plausible = true;
        for c in 0..self.n {
            let (first, second) = (mean(0..half, c), mean(half..self.window.len(), c));
            change = change.max((second - first).abs());
            plausible &= PLAUSIBLE_ATMOSPHERE_KPA.contains(&second);
            means.push(second);
        }
        self.last_change_kpa = change;
        self.last_mean_kpa = means;
        (change <= self.still_kpa && plausible)
            .then(|| self.window.iter().skip(half).map(|w| w.2).collect())
    }
}
