//! When a sample reached the host, from the device's own clock.

/// Host/device clock drift the arrival-time estimator follows (200 ppm).
const MAX_DRIFT: f64 = 200e-6;

/// Estimates when a sample reached the host: device time plus the smallest
/// delay seen so far (the least-delayed frame bounds the clock offset),
/// allowed to grow at `MAX_DRIFT` so that a slower device crystal is tracked.
/// Without it every frame taken in by one poll would look equally fresh.
#[derive(Default)]
pub(super) struct ArrivalEstimator {
    /// (offset ns = host − device, host ns when it was last updated)
    offset: Option<(i128, u64)>,
}

impl ArrivalEstimator {
    pub(super) fn arrival_ns(&mut self, device_us: u64, now_ns: u64) -> u64 {
        let device_ns = i128::from(device_us) * 1000;
        let observed = i128::from(now_ns) - device_ns;
        let offset = match self.offset {
            Some((off, at)) => {
                let relaxed = off + (now_ns.saturating_sub(at) as f64 * MAX_DRIFT) as i128;
                relaxed.min(observed)
            }
            None => observed,
        };
        self.offset = Some((offset, now_ns));
        (device_ns + offset).clamp(0, i128::from(now_ns)) as u64
    }
}
