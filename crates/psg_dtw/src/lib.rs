//! Banded dynamic time warping with the exact rules of the augmentation
//! reference (Iwana & Uchida, `utils/dtw.py`), used by random guided warping
//! and SPAWNER.
//!
//! - Step pattern *symmetric* (dtw-python's `symmetric1`): `D[i,j] = c(i,j) +
//!   min(D[i-1,j-1], D[i,j-1], D[i-1,j])`, no double weight on the diagonal,
//!   distance `D[P-1,S-1]`, not normalised.
//! - Local cost `c(i,j)` = Euclidean norm (not squared) over channels.
//! - Sakoe-Chiba band `|i - j| <= window`; by default `window = ceil(max(P,S)/10)`.
//! - Traceback from the end to `(0,0)`: first minimum of (diagonal, up = `(i-1,j)`,
//!   left = `(i,j-1)`) wins, so ties resolve diagonal > up > left.
//!
//! Series are row-major `(len, channels)` slices. A [`Dtw`] keeps its buffers
//! between calls, so a batch of equal-sized pairs allocates once.

use thiserror::Error;

/// Why a DTW could not be computed. Every variant is a caller error.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum DtwError {
    /// One of the two series has no time step.
    #[error("empty series: prototype has {prototype} steps, sample has {sample}")]
    Empty { prototype: usize, sample: usize },
    /// Zero channels, or a slice length that is not a multiple of the channel count.
    #[error("bad shape: {len} values cannot be split into rows of {channels} channels")]
    BadShape { len: usize, channels: usize },
    /// The two series have different channel counts.
    #[error("channel mismatch: prototype has {prototype} channels, sample has {sample}")]
    ChannelMismatch { prototype: usize, sample: usize },
    /// The band is narrower than the length difference, so no path reaches the end.
    #[error(
        "no warping path: lengths {prototype} and {sample} differ by more than the band {window}"
    )]
    NoPath {
        prototype: usize,
        sample: usize,
        window: usize,
    },
    /// A NaN or infinity in the input would make every comparison meaningless.
    #[error("non-finite value in the {which} at step {step}, channel {channel}")]
    NonFinite {
        which: &'static str,
        step: usize,
        channel: usize,
    },
}

/// Width of the Sakoe-Chiba band.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Band {
    /// `ceil(max(P, S) / 10)`, the augmenters' default (5 at T = 50).
    #[default]
    Auto,
    /// `|i - j| <= w`. `usize::MAX` (or anything >= the lengths) means unconstrained.
    Width(usize),
}

impl Band {
    /// The window in steps for series of lengths `p` and `s`.
    pub fn window(self, p: usize, s: usize) -> usize {
        match self {
            Band::Auto => p.max(s).div_ceil(10),
            Band::Width(w) => w,
        }
    }
}

/// A borrowed `(len, channels)` row-major series.
#[derive(Debug, Clone, Copy)]
pub struct Series<'a> {
    data: &'a [f64],
    channels: usize,
}

impl<'a> Series<'a> {
    /// Wrap `data` as rows of `channels` values. Checks the shape, not the values.
    pub fn new(data: &'a [f64], channels: usize) -> Result<Self, DtwError> {
        if channels == 0 || data.len() % channels != 0 {
            return Err(DtwError::BadShape {
                len: data.len(),
                channels,
            });
        }
        Ok(Series { data, channels })
    }

    /// Number of time steps.
    pub fn len(&self) -> usize {
        self.data.len() / self.channels
    }

    /// True when the series has no time step.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Number of channels.
    pub fn channels(&self) -> usize {
        self.channels
    }

    fn row(&self, t: usize) -> &'a [f64] {
        &self.data[t * self.channels..(t + 1) * self.channels]
    }

    fn check_finite(&self, which: &'static str) -> Result<(), DtwError> {
        match self.data.iter().position(|v| !v.is_finite()) {
            None => Ok(()),
            Some(k) => Err(DtwError::NonFinite {
                which,
                step: k / self.channels,
                channel: k % self.channels,
            }),
        }
    }
}

/// A warping path: pairs `(prototype[k], sample[k])`, from `(0,0)` to `(P-1,S-1)`.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct WarpPath {
    /// Prototype (first series) index of each path step.
    pub prototype: Vec<usize>,
    /// Sample (second series) index of each path step.
    pub sample: Vec<usize>,
}

impl WarpPath {
    /// Number of path steps, in `[max(P,S), P+S-1]`.
    pub fn len(&self) -> usize {
        self.prototype.len()
    }

    /// True for the empty path (never returned by a successful DTW).
    pub fn is_empty(&self) -> bool {
        self.prototype.is_empty()
    }
}

/// Reusable DTW workspace: the banded cumulative-cost matrix lives here.
#[derive(Debug, Default)]
pub struct Dtw {
    /// Row-major banded matrix, `rows x stride`; cell (i, j) sits at `i*stride + j - lo(i)`.
    cumulative: Vec<f64>,
    /// Local costs of the row being filled.
    row_cost: Vec<f64>,
    stride: usize,
    window: usize,
    rows: usize,
    cols: usize,
}

impl Dtw {
    /// An empty workspace; buffers grow on first use and are then reused.
    pub fn new() -> Self {
        Self::default()
    }

    /// DTW distance of `prototype` and `sample`.
    pub fn distance(
        &mut self,
        prototype: Series<'_>,
        sample: Series<'_>,
        band: Band,
    ) -> Result<f64, DtwError> {
        self.fill(prototype, sample, band)
    }

    /// DTW distance, with the warping path written into `path` (its vectors are reused).
    pub fn align(
        &mut self,
        prototype: Series<'_>,
        sample: Series<'_>,
        band: Band,
        path: &mut WarpPath,
    ) -> Result<f64, DtwError> {
        let distance = self.fill(prototype, sample, band)?;
        self.traceback(path);
        Ok(distance)
    }

    fn lo(&self, i: usize) -> usize {
        i.saturating_sub(self.window)
    }

    fn hi(&self, i: usize) -> usize {
        i.saturating_add(self.window).min(self.cols - 1)
    }

    /// Cumulative cost at (i, j); +inf outside the band.
    #[inline]
    fn at(&self, i: usize, j: usize) -> f64 {
        if j < self.lo(i) || j > self.hi(i) {
            f64::INFINITY
        } else {
            self.cumulative[i * self.stride + j - self.lo(i)]
        }
    }

    fn fill(
        &mut self,
        prototype: Series<'_>,
        sample: Series<'_>,
        band: Band,
    ) -> Result<f64, DtwError> {
        let (p, s) = (prototype.len(), sample.len());
        if p == 0 || s == 0 {
            return Err(DtwError::Empty {
                prototype: p,
                sample: s,
            });
        }
        if prototype.channels() != sample.channels() {
            return Err(DtwError::ChannelMismatch {
                prototype: prototype.channels(),
                sample: sample.channels(),
            });
        }
        let window = band.window(p, s);
        if p.abs_diff(s) > window {
            return Err(DtwError::NoPath {
                prototype: p,
                sample: s,
                window,
            });
        }

        self.rows = p;
        self.cols = s;
        self.window = window.min(p.max(s));
        self.stride = (2 * self.window + 1).min(s);
        let needed = p * self.stride;
        if self.cumulative.len() < needed {
            self.cumulative.resize(needed, f64::INFINITY);
        }

        let stride = self.stride;
        if self.row_cost.len() < stride {
            self.row_cost.resize(stride, 0.0);
        }
        // A NaN or infinity anywhere makes every cost of its row or column non-finite,
        // so one flag in the loop replaces a separate scan of both inputs.
        let mut all_finite = true;
        for i in 0..p {
            let proto_row = prototype.row(i);
            let (lo, hi) = (self.lo(i), self.hi(i));
            let width = hi - lo + 1;
            let (prev_lo, prev_hi) = if i > 0 {
                (self.lo(i - 1), self.hi(i - 1))
            } else {
                (0, 0)
            };
            // Costs first, in their own pass: the square roots then vectorise and stay
            // off the dependency chain of the recurrence below.
            let costs = &mut self.row_cost[..width];
            for (k, cost) in costs.iter_mut().enumerate() {
                *cost = squared_euclidean(proto_row, sample.row(lo + k));
            }
            for cost in costs.iter_mut() {
                *cost = cost.sqrt();
                all_finite &= cost.is_finite();
            }
            let (before, current) = self.cumulative.split_at_mut(i * stride);
            let prev_row: &[f64] = if i > 0 {
                &before[(i - 1) * stride..]
            } else {
                &[]
            };
            let row = &mut current[..width];
            let mut left = f64::INFINITY; // D[i, j-1], carried along the row
            for (k, (cell, &cost)) in row.iter_mut().zip(costs.iter()).enumerate() {
                let j = lo + k;
                let best = if i == 0 {
                    if j == 0 {
                        0.0
                    } else {
                        left
                    }
                } else {
                    // The bands only move right: lo(i-1) <= lo(i) <= j and j-1 <= hi(i-1).
                    let up = if j <= prev_hi {
                        prev_row[j - prev_lo]
                    } else {
                        f64::INFINITY
                    };
                    let diag = if j > prev_lo {
                        prev_row[j - 1 - prev_lo]
                    } else {
                        f64::INFINITY
                    };
                    diag.min(up).min(left)
                };
                left = cost + best;
                *cell = left;
            }
        }
        if !all_finite {
            // Name the culprit; if both inputs are finite the cost merely overflowed.
            prototype.check_finite("prototype")?;
            sample.check_finite("sample")?;
        }
        Ok(self.at(p - 1, s - 1))
    }

    fn traceback(&self, path: &mut WarpPath) {
        path.prototype.clear();
        path.sample.clear();
        let (mut i, mut j) = (self.rows - 1, self.cols - 1);
        path.prototype.push(i);
        path.sample.push(j);
        while i > 0 || j > 0 {
            let diag = if i > 0 && j > 0 {
                self.at(i - 1, j - 1)
            } else {
                f64::INFINITY
            };
            let up = if i > 0 {
                self.at(i - 1, j)
            } else {
                f64::INFINITY
            };
            let left = if j > 0 {
                self.at(i, j - 1)
            } else {
                f64::INFINITY
            };
            // First minimum wins: diagonal, then up, then left (strict < keeps the earlier).
            if diag <= up && diag <= left {
                i -= 1;
                j -= 1;
            } else if up <= left {
                i -= 1;
            } else {
                j -= 1;
            }
            path.prototype.push(i);
            path.sample.push(j);
        }
        path.prototype.reverse();
        path.sample.reverse();
    }
}

/// Squared Euclidean norm of `a - b`; four independent sums let the compiler vectorise.
#[inline]
fn squared_euclidean(a: &[f64], b: &[f64]) -> f64 {
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let tail: f64 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| (x - y) * (x - y))
        .sum();
    let mut acc = [0.0f64; 4];
    for (x, y) in ca.zip(cb) {
        for k in 0..4 {
            let d = x[k] - y[k];
            acc[k] += d * d;
        }
    }
    acc[0] + acc[1] + acc[2] + acc[3] + tail
}

/// One-shot DTW distance (allocates a workspace; use [`Dtw`] in loops).
pub fn dtw_distance(
    prototype: Series<'_>,
    sample: Series<'_>,
    band: Band,
) -> Result<f64, DtwError> {
    Dtw::new().distance(prototype, sample, band)
}

/// One-shot DTW distance and warping path.
pub fn dtw_path(
    prototype: Series<'_>,
    sample: Series<'_>,
    band: Band,
) -> Result<(f64, WarpPath), DtwError> {
    let mut path = WarpPath::default();
    let distance = Dtw::new().align(prototype, sample, band, &mut path)?;
    Ok((distance, path))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn euclidean(a: &[f64], b: &[f64]) -> f64 {
        squared_euclidean(a, b).sqrt()
    }

    /// Full-matrix textbook DTW with the same rules, for cross-checking the banded storage.
    fn naive(p: &[f64], s: &[f64], c: usize, w: usize) -> (f64, Vec<(usize, usize)>) {
        let (np, ns) = (p.len() / c, s.len() / c);
        let mut d = vec![vec![f64::INFINITY; ns + 1]; np + 1];
        d[0][0] = 0.0;
        for i in 1..=np {
            for j in 1..=ns {
                if (i as i64 - j as i64).unsigned_abs() as usize > w {
                    continue;
                }
                let cost = euclidean(&p[(i - 1) * c..i * c], &s[(j - 1) * c..j * c]);
                d[i][j] = cost + d[i - 1][j - 1].min(d[i][j - 1]).min(d[i - 1][j]);
            }
        }
        let (mut i, mut j) = (np, ns);
        let mut path = vec![(i - 1, j - 1)];
        while i > 1 || j > 1 {
            let c3 = [d[i - 1][j - 1], d[i - 1][j], d[i][j - 1]];
            let k = (0..3).fold(0, |k, m| if c3[m] < c3[k] { m } else { k });
            match k {
                0 => {
                    i -= 1;
                    j -= 1
                }
                1 => i -= 1,
                _ => j -= 1,
            }
            path.push((i - 1, j - 1));
        }
        path.reverse();
        (d[np][ns], path)
    }

    /// Deterministic pseudo-random walk (xorshift), no rand dependency needed.
    fn walk(len: usize, c: usize, seed: u64) -> Vec<f64> {
        let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        let mut acc = vec![0.0; c];
        let mut out = Vec::with_capacity(len * c);
        for _ in 0..len {
            for a in acc.iter_mut() {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                *a += (x >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
                out.push(*a);
            }
        }
        out
    }

    #[test]
    fn identical_series_have_zero_distance_and_diagonal_path() {
        let a = walk(20, 3, 1);
        let s = Series::new(&a, 3).unwrap();
        let (d, path) = dtw_path(s, s, Band::Auto).unwrap();
        assert_eq!(d, 0.0);
        assert_eq!(path.prototype, (0..20).collect::<Vec<_>>());
        assert_eq!(path.sample, (0..20).collect::<Vec<_>>());
    }

    #[test]
    fn hand_computed_univariate_case() {
        // proto 0 1 2, sample 0 0 1 2 (unconstrained): best path repeats proto[0], cost 0.
        let (d, path) = dtw_path(
            Series::new(&[0.0, 1.0, 2.0], 1).unwrap(),
            Series::new(&[0.0, 0.0, 1.0, 2.0], 1).unwrap(),
            Band::Width(9),
        )
        .unwrap();
        assert_eq!(d, 0.0);
        assert_eq!(path.prototype, vec![0, 0, 1, 2]);
        assert_eq!(path.sample, vec![0, 1, 2, 3]);
    }

    #[test]
    fn cost_is_euclidean_not_squared() {
        // One step, 2 channels: (0,0) vs (3,4) costs 5.
        let d = dtw_distance(
            Series::new(&[0.0, 0.0], 2).unwrap(),
            Series::new(&[3.0, 4.0], 2).unwrap(),
            Band::Auto,
        )
        .unwrap();
        assert_eq!(d, 5.0);
    }

    #[test]
    fn matches_full_matrix_dtw_across_shapes_and_bands() {
        let mut dtw = Dtw::new();
        let mut path = WarpPath::default();
        for (seed, (lp, ls, c, w)) in [
            (50, 50, 24, 5),
            (30, 33, 2, 3),
            (33, 30, 1, 4),
            (10, 10, 1, 0),
            (7, 12, 3, 100),
            (1, 1, 1, 0),
            (1, 4, 2, 3),
        ]
        .into_iter()
        .enumerate()
        {
            let (a, b) = (
                walk(lp, c, seed as u64 * 2 + 1),
                walk(ls, c, seed as u64 * 2 + 2),
            );
            let (sa, sb) = (Series::new(&a, c).unwrap(), Series::new(&b, c).unwrap());
            let d = dtw.align(sa, sb, Band::Width(w), &mut path).unwrap();
            let (dn, pn) = naive(&a, &b, c, w);
            assert!((d - dn).abs() < 1e-9 * dn.max(1.0), "distance {d} vs {dn}");
            let got: Vec<_> = path
                .prototype
                .iter()
                .copied()
                .zip(path.sample.iter().copied())
                .collect();
            assert_eq!(got, pn, "path for {lp}x{ls}x{c} w={w}");
            assert!(path.len() >= lp.max(ls) && path.len() < lp + ls);
            assert_eq!(dtw.distance(sa, sb, Band::Width(w)).unwrap(), d);
        }
    }

    #[test]
    fn ties_prefer_diagonal_then_up_then_left() {
        // Constant series: every cost is 0, so every predecessor ties; diagonal must win.
        let a = [1.0; 6];
        let b = [1.0; 4];
        let (d, path) = dtw_path(
            Series::new(&a, 1).unwrap(),
            Series::new(&b, 1).unwrap(),
            Band::Width(6),
        )
        .unwrap();
        assert_eq!(d, 0.0);
        // From (5,3): diag to (4,2),(3,1),(2,0); then only up remains.
        assert_eq!(path.prototype, vec![0, 1, 2, 3, 4, 5]);
        assert_eq!(path.sample, vec![0, 0, 0, 1, 2, 3]);
    }

    #[test]
    fn auto_band_is_ceil_of_a_tenth() {
        assert_eq!(Band::Auto.window(50, 50), 5);
        assert_eq!(Band::Auto.window(51, 49), 6);
        assert_eq!(Band::Auto.window(1, 1), 1);
        assert_eq!(Band::Width(3).window(50, 50), 3);
    }

    #[test]
    fn bad_inputs_give_typed_errors() {
        let a = [0.0; 6];
        assert_eq!(
            Series::new(&a, 4).unwrap_err(),
            DtwError::BadShape {
                len: 6,
                channels: 4
            }
        );
        assert_eq!(
            Series::new(&a, 0).unwrap_err(),
            DtwError::BadShape {
                len: 6,
                channels: 0
            }
        );
        let two = Series::new(&a, 2).unwrap();
        let three = Series::new(&a, 3).unwrap();
        assert_eq!(
            dtw_distance(two, three, Band::Auto).unwrap_err(),
            DtwError::ChannelMismatch {
                prototype: 2,
                sample: 3
            }
        );
        let empty = Series::new(&[], 2).unwrap();
        assert_eq!(
            dtw_distance(empty, two, Band::Auto).unwrap_err(),
            DtwError::Empty {
                prototype: 0,
                sample: 3
            }
        );
        let long = [0.0; 40];
        let e = dtw_distance(
            Series::new(&long, 1).unwrap(),
            Series::new(&a, 1).unwrap(),
            Band::Auto,
        )
        .unwrap_err();
        assert_eq!(
            e,
            DtwError::NoPath {
                prototype: 40,
                sample: 6,
                window: 4
            }
        );
        let mut nan = [0.0; 6];
        nan[5] = f64::NAN;
        let e = dtw_distance(two, Series::new(&nan, 2).unwrap(), Band::Auto).unwrap_err();
        assert_eq!(
            e,
            DtwError::NonFinite {
                which: "sample",
                step: 2,
                channel: 1
            }
        );
    }

    #[test]
    fn workspace_reuse_across_sizes_is_clean() {
        // A big call leaves stale cells; a smaller one after it must not read them.
        let mut dtw = Dtw::new();
        let (a, b) = (walk(40, 2, 7), walk(40, 2, 8));
        dtw.distance(
            Series::new(&a, 2).unwrap(),
            Series::new(&b, 2).unwrap(),
            Band::Width(40),
        )
        .unwrap();
        let (c, d) = (walk(9, 2, 9), walk(11, 2, 10));
        let got = dtw
            .distance(
                Series::new(&c, 2).unwrap(),
                Series::new(&d, 2).unwrap(),
                Band::Width(2),
            )
            .unwrap();
        assert!((got - naive(&c, &d, 2, 2).0).abs() < 1e-12);
    }
}
