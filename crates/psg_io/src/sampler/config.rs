//! The sampler's settings.
use std::time::Duration;

/// Sampler settings.
#[derive(Clone, Debug)]
pub struct SamplerConfig {
    /// Tick rate, Hz (1-1000).
    pub rate_hz: f64,
    /// Rows kept for `read`; beyond this new rows are dropped and counted.
    pub buffer_rows: usize,
    /// Send HEARTBEAT when no other frame went out for `heartbeat_interval`.
    pub heartbeat: bool,
    /// Longest gap between two frames to the device (watchdog is 500 ms).
    pub heartbeat_interval: Duration,
    /// SAMPLE rate asked of the device; `None` = max(tick rate, 100 Hz),
    /// capped at the board's maximum, so the fused value is fresh.
    pub device_rate_hz: Option<u16>,
    /// A value older than this is flagged stale; `None` = max(2 ticks, 50 ms).
    pub stale_after: Option<Duration>,
    /// Lower the sampler thread's timer slack to 1 ns.
    pub reduce_timer_slack: bool,
    /// Stop by itself after this many ticks (virtual-time data generation).
    pub max_ticks: Option<u64>,
    /// Opt-in SCHED_FIFO priority (1-99) for the sampler thread on a real
    /// clock; refused quietly without the privilege (see `stats().realtime`).
    pub realtime_priority: Option<i32>,
}

impl Default for SamplerConfig {
    fn default() -> Self {
        SamplerConfig {
            rate_hz: 10.0,
            buffer_rows: 100_000,
            heartbeat: true,
            heartbeat_interval: Duration::from_millis(100),
            device_rate_hz: None,
            stale_after: None,
            reduce_timer_slack: true,
            max_ticks: None,
            realtime_priority: None,
        }
    }
}
