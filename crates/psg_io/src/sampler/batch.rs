//! The rows a `read` hands out, column-major.

/// Rows in column-major buffers, moved out whole by `read` (no copy).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Batch {
    /// Tick index of each row (gaps = skipped ticks or dropped rows).
    pub tick: Vec<u64>,
    /// Host clock at the tick's wake-up, seconds.
    pub host_time_s: Vec<f64>,
    /// Device timestamp of the PSoC's latest sample, µs; NaN if none.
    pub device_time_us: Vec<f64>,
    /// Row-major `rows x columns` values.
    pub values: Vec<f64>,
    /// Row-major `rows x sources` ages of each source's value, ms; NaN if none.
    pub ages_ms: Vec<f64>,
    /// [`row_flags`] of each row.
    pub flags: Vec<u32>,
}

impl Batch {
    pub fn len(&self) -> usize {
        self.tick.len()
    }
    pub fn is_empty(&self) -> bool {
        self.tick.is_empty()
    }
}
