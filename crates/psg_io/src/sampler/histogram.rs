//! The lateness histogram behind the p50/p99/max figures.

/// Lateness histogram: 1 µs bins up to 50 ms, above that only the maximum.
pub(super) struct Jitter {
    pub(super) bins: Vec<u64>,
    pub(super) over: u64,
    pub(super) count: u64,
    pub(super) max_ns: u64,
}

const JITTER_BIN_NS: u64 = 1_000;
const JITTER_BINS: usize = 50_000;

impl Jitter {
    pub(super) fn new() -> Self {
        Jitter {
            bins: vec![0; JITTER_BINS],
            over: 0,
            count: 0,
            max_ns: 0,
        }
    }
    pub(super) fn record(&mut self, lateness_ns: u64) {
        let bin = (lateness_ns / JITTER_BIN_NS) as usize;
        match self.bins.get_mut(bin) {
            Some(b) => *b += 1,
            None => self.over += 1,
        }
        self.count += 1;
        self.max_ns = self.max_ns.max(lateness_ns);
    }
    /// The `q`-quantile, ms (upper edge of its bin).
    pub(super) fn quantile_ms(&self, q: f64) -> f64 {
        if self.count == 0 {
            return f64::NAN;
        }
        let rank = ((q * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (i, &b) in self.bins.iter().enumerate() {
            seen += b;
            if seen >= rank {
                return ((i as u64 + 1) * JITTER_BIN_NS).min(self.max_ns) as f64 / 1e6;
            }
        }
        self.max_ns as f64 / 1e6
    }
}
