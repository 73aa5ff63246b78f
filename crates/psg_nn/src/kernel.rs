//! What the recurrent kernels share: the call's sizes and their typed errors, a strided matrix
//! product, the vectorisable activations, and the choice of instruction set at run time.
use thiserror::Error;

#[derive(Debug, Error, PartialEq, Eq)]
pub enum ShapeError {
    #[error("{name} has {got} values; (B={batch}, T={steps}, H={hidden}) needs {want}")]
    Size {
        name: &'static str,
        got: usize,
        want: usize,
        batch: usize,
        steps: usize,
        hidden: usize,
    },
    #[error("batch, steps and hidden must all be > 0, got {0:?}")]
    Empty(Shape),
}

/// Sizes of one call: B windows of T steps, H hidden units per step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shape {
    pub batch: usize,
    pub steps: usize,
    pub hidden: usize,
}

impl Shape {
    pub(crate) fn check(
        &self,
        name: &'static str,
        got: usize,
        want: usize,
    ) -> Result<(), ShapeError> {
        if got == want {
            return Ok(());
        }
        let Shape {
            batch,
            steps,
            hidden,
        } = *self;
        Err(ShapeError::Size {
            name,
            got,
            want,
            batch,
            steps,
            hidden,
        })
    }

    /// Sizes > 0, and recurrent weights (G·H, H) and bias (G·H) for a cell of `gates` gates.
    pub(crate) fn check_weights(
        &self,
        gates: usize,
        w_hh: &[f32],
        b_hh: &[f32],
    ) -> Result<(), ShapeError> {
        let Shape {
            batch,
            steps,
            hidden,
        } = *self;
        if batch == 0 || steps == 0 || hidden == 0 {
            return Err(ShapeError::Empty(*self));
        }
        self.check("w_hh", w_hh.len(), gates * hidden * hidden)?;
        self.check("b_hh", b_hh.len(), gates * hidden)
    }
}

/// The multiply-add of the activations' polynomials: fused (one instruction, one rounding) in the
/// code compiled for FMA, a product and a sum in the baseline code, where a fused one would be a libm
/// call per value. Fused, the gate loops of a GRU step take about a third less time.
pub(crate) trait MulAdd {
    /// a · b + c
    fn mul_add(a: f32, b: f32, c: f32) -> f32;
}

/// [`MulAdd`] as the FMA instruction.
pub(crate) enum Fused {}

/// [`MulAdd`] as a product and a sum (instruction sets without FMA).
pub(crate) enum Separate {}

impl MulAdd for Fused {
    #[inline(always)]
    fn mul_add(a: f32, b: f32, c: f32) -> f32 {
        a.mul_add(b, c)
    }
}

impl MulAdd for Separate {
    #[inline(always)]
    fn mul_add(a: f32, b: f32, c: f32) -> f32 {
        a * b + c
    }
}

/// Runs `fused` compiled for AVX2 + FMA where the CPU has them, else `separate` compiled for the
/// baseline (aarch64 has FMA in its baseline and runs `fused`). The loops inside each are vectorised
/// for the chosen set only if they are inlined into it (`#[inline(always)]`); the two closures are
/// the same kernel instantiated with [`Fused`] and with [`Separate`].
#[inline(always)]
pub(crate) fn best_simd<R>(fused: impl FnOnce() -> R, separate: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
        #[target_feature(enable = "avx2,fma")]
        unsafe fn avx2<R>(f: impl FnOnce() -> R) -> R {
            f()
        }
        // SAFETY: the CPU has the features that `avx2` is compiled for.
        return unsafe { avx2(fused) };
    }
    if cfg!(target_arch = "aarch64") {
        return fused();
    }
    separate()
}

/// A row-major view of a matrix in a slice, with arbitrary strides (so a strided row set costs nothing).
#[derive(Clone, Copy)]
pub(crate) struct View<'a> {
    pub data: &'a [f32],
    pub row_stride: usize,
    pub col_stride: usize,
}

impl<'a> View<'a> {
    pub fn rows(data: &'a [f32], cols: usize) -> Self {
        View {
            data,
            row_stride: cols,
            col_stride: 1,
        }
    }
    fn fits(&self, rows: usize, cols: usize) -> bool {
        rows == 0
            || cols == 0
            || (rows - 1) * self.row_stride + (cols - 1) * self.col_stride < self.data.len()
    }
}

/// c (m x n, row-major) = a (m x k) . b (k x n) + beta c. With beta = 0, c's old values are ignored.
pub(crate) fn gemm(
    m: usize,
    k: usize,
    n: usize,
    a: View<'_>,
    b: View<'_>,
    beta: f32,
    c: &mut [f32],
) {
    assert!(
        a.fits(m, k) && b.fits(k, n) && c.len() >= m * n,
        "gemm operand out of bounds"
    );
    // SAFETY: the asserts above keep every index sgemm reads or writes inside the three slices, and
    // c cannot alias a or b (it is the only &mut).
    unsafe {
        matrixmultiply::sgemm(
            m,
            k,
            n,
            1.0,
            a.data.as_ptr(),
            a.row_stride as isize,
            a.col_stride as isize,
            b.data.as_ptr(),
            b.row_stride as isize,
            b.col_stride as isize,
            beta,
            c.as_mut_ptr(),
            n as isize,
            1,
        );
    }
}

/// The forward pass's recurrent product: W_hh^T transposed once per call, for every step's product.
pub(crate) struct GateWeights<'a> {
    b_hh: &'a [f32],
    hidden: usize,
    /// W_hh^T (H, G·H), row-major: a plain operand packs faster than a strided view of W_hh
    w_t: Vec<f32>,
}

impl<'a> GateWeights<'a> {
    pub fn new(w_hh: &[f32], b_hh: &'a [f32], hidden: usize) -> Self {
        let g = b_hh.len();
        let mut w_t = vec![0.0; w_hh.len()];
        for (r, row) in w_hh.chunks_exact(hidden).enumerate() {
            for (c, v) in row.iter().enumerate() {
                w_t[c * g + r] = *v;
            }
        }
        GateWeights { b_hh, hidden, w_t }
    }

    /// `rows` (B, G·H) = b_hh + h . W_hh^T: the recurrent part of every gate for one step, from h (B, H).
    pub fn forward(&self, h: &[f32], rows: &mut [f32]) {
        let (hd, g) = (self.hidden, self.b_hh.len());
        rows.chunks_exact_mut(g)
            .for_each(|row| row.copy_from_slice(self.b_hh));
        gemm(
            h.len() / hd,
            hd,
            g,
            View::rows(h, hd),
            View::rows(&self.w_t, g),
            1.0,
            rows,
        );
    }
}

/// `dh` (B, H) = d . W_hh + beta dh, from one step's pre-activation gradients `d` (B, G·H): the
/// gradient that flows to h_{t-1} through the recurrent product (W_hh as PyTorch stores it, (G·H, H)).
pub(crate) fn recurrent_backward(
    d: &[f32],
    w_hh: &[f32],
    hidden: usize,
    beta: f32,
    dh: &mut [f32],
) {
    let g = w_hh.len() / hidden;
    gemm(
        dh.len() / hidden,
        g,
        hidden,
        View::rows(d, g),
        View::rows(w_hh, hidden),
        beta,
        dh,
    );
}

/// e^x in f32 (Cephes' expf: range reduction by ln 2 and a degree-6 polynomial, relative error
/// about 2e-7). Written branch-free so that the gate loops vectorise; libm's call per value is
/// most of a step's time otherwise.
#[inline(always)]
pub(crate) fn exp<M: MulAdd>(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    const ROUND: f32 = 12_582_912.0; // 1.5 * 2^23: adding and subtracting it rounds to an integer
    let x = x.clamp(-87.0, 88.0);
    let k_round = M::mul_add(x, LOG2E, ROUND); // k + ROUND, k = round(x log2 e)
    let k = k_round - ROUND;
    let r = M::mul_add(-k, LN2_LO, M::mul_add(-k, LN2_HI, x));
    let mut p = 1.987_569_1e-4;
    p = M::mul_add(p, r, 1.398_199_9e-3);
    p = M::mul_add(p, r, 8.333_452e-3);
    p = M::mul_add(p, r, 4.166_579_6e-2);
    p = M::mul_add(p, r, 1.666_666_5e-1);
    p = M::mul_add(p, r, 0.5); // Cephes: 5.0000001201e-1, which is 0.5 in f32
    let e_r = M::mul_add(p * r, r, r + 1.0);
    // 2^k from k's integer in the mantissa of k + ROUND (no float-to-int cast, which blocks vectorising)
    let k_int = k_round.to_bits().wrapping_sub(ROUND.to_bits());
    e_r * f32::from_bits(k_int.wrapping_add(127) << 23)
}

#[inline(always)]
pub(crate) fn sigmoid<M: MulAdd>(v: f32) -> f32 {
    1.0 / (1.0 + exp::<M>(-v))
}

/// tanh in f32 (Cephes' tanhf: an odd polynomial below |v| = 0.625, 1 - 2 / (e^{2|v|} + 1) above,
/// relative error about 2e-7). Both branches are computed and one is selected, so that the loops
/// vectorise; the exp form alone loses the relative precision of small values to cancellation.
#[inline(always)]
pub(crate) fn tanh<M: MulAdd>(v: f32) -> f32 {
    let a = v.abs();
    let s = v * v;
    let mut p = -5.704_988_7e-3;
    p = M::mul_add(p, s, 2.063_909e-2);
    p = M::mul_add(p, s, -5.373_971_6e-2);
    p = M::mul_add(p, s, 1.333_144_2e-1);
    p = M::mul_add(p, s, -3.333_328e-1);
    let small = M::mul_add(p * s, v, v);
    let large = (1.0 - 2.0 / (exp::<M>(a + a) + 1.0)).copysign(v);
    // select by mask, not by branch, so that a compiler cannot split the loop into two paths
    let mask = ((a < 0.625) as u32).wrapping_neg();
    f32::from_bits((small.to_bits() & mask) | (large.to_bits() & !mask))
}

/// What the kernels' unit tests share: deterministic inputs for one call of a cell with `gates` gates,
/// and the comparison of the baseline build against the dispatched one.
#[cfg(test)]
pub(crate) mod testing {
    use super::Shape;

    pub const SHAPE: Shape = Shape {
        batch: 4,
        steps: 6,
        hidden: 10,
    };

    /// (gi, w_hh, b_hh, dout) for SHAPE, values in [-1, 1).
    pub fn inputs(gates: usize) -> [Vec<f32>; 4] {
        let Shape {
            batch: b,
            steps: t,
            hidden: h,
        } = SHAPE;
        let v = |n: usize, k: usize| {
            (0..n)
                .map(|i| ((i * 37 + k) % 101) as f32 / 50.0 - 1.0)
                .collect()
        };
        [
            v(t * b * gates * h, 1),
            v(gates * h * h, 2),
            v(gates * h, 3),
            v(t * b * h, 4),
        ]
    }

    /// Equal to 1e-6 (the two builds may round the exp polynomial differently, FMA or not).
    pub fn close(a: &[f32], b: &[f32]) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6)
    }
}

#[cfg(test)]
mod tests {
    use super::{sigmoid, tanh, Fused, MulAdd, Separate};

    /// The largest error of sigmoid and tanh against f64 on [-12, 12], for one multiply-add.
    fn worst<M: MulAdd>() -> (f64, f64) {
        let xs = (-120_000..=120_000).map(|i| i as f32 * 1e-4);
        xs.fold((0.0, 0.0), |(s, t), x| {
            let v = f64::from(x);
            let s_err = (f64::from(sigmoid::<M>(x)) - 1.0 / (1.0 + (-v).exp())).abs();
            // tanh relative, small values included (the polynomial branch keeps their precision)
            let t_ref = v.tanh();
            let t_err =
                (f64::from(tanh::<M>(x)) - t_ref).abs() / t_ref.abs().max(f64::MIN_POSITIVE);
            (s.max(s_err), t.max(t_err))
        })
    }

    #[test]
    fn activations_are_f32_accurate_fused_or_not() {
        for (name, (s, t)) in [
            ("fused", worst::<Fused>()),
            ("separate", worst::<Separate>()),
        ] {
            assert!(s < 3e-7 && t < 3e-7, "{name}: sigmoid {s:e}, tanh {t:e}");
        }
    }
}
