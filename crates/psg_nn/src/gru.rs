//! The sequential part of one GRU layer over a batch of windows, forward and backward
//! (back-propagation through time).
//!
//! The mathematics is PyTorch's `nn.GRU` (gate order r, z, n in the weight rows):
//!
//! ```text
//! gi_t = W_ih x_t + b_ih                               (input projection: all steps at once, outside)
//! r_t = sigmoid(gi_r + W_hr h_{t-1} + b_hr)
//! z_t = sigmoid(gi_z + W_hz h_{t-1} + b_hz)
//! n_t = tanh(gi_n + r_t * (W_hn h_{t-1} + b_hn))
//! h_t = (1 - z_t) * n_t + z_t * h_{t-1}                h_0 = 0
//! ```
//!
//! [`Recurrence`] is the function `gi -> h` with the recurrent weights. The input projection and the
//! weight gradients are large matrix products with no sequential dependence; the caller does them
//! with its own BLAS (PyTorch's, multi-threaded), so this crate holds only the loop over time, which is
//! what a framework runs slowly.
//!
//! Layouts (row-major f32): `gi` is (B, T, 3H) batch-first, the output (B, T, H); `w_hh` is (3H, H),
//! `b_hh` (3H). The trace is time-major, so each step's rows are one contiguous (B, ·) block.
use thiserror::Error;

#[derive(Debug, Error, PartialEq, Eq)]
pub enum GruError {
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
    Empty(GruShape),
}

/// Sizes of one call: B windows of T steps, H hidden units per step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GruShape {
    pub batch: usize,
    pub steps: usize,
    pub hidden: usize,
}

/// The recurrent parameters of a layer, borrowed (PyTorch's `weight_hh_l{k}` and `bias_hh_l{k}`).
#[derive(Debug, Clone, Copy)]
pub struct Recurrence<'a> {
    pub w_hh: &'a [f32],
    pub b_hh: &'a [f32],
}

/// What forward keeps for backward, time-major.
#[derive(Debug, Clone)]
pub struct GruTrace {
    pub shape: GruShape,
    /// (T+1, B, H): h_0 = 0, then each step's hidden state.
    pub h: Vec<f32>,
    /// (T, B, 2H): the r and z gates.
    pub rz: Vec<f32>,
    /// (T, B, H): the candidate n.
    pub n: Vec<f32>,
    /// (T, B, H): W_hn h_{t-1} + b_hn, the part of n's pre-activation that r scales.
    pub ghn: Vec<f32>,
}

/// Gradients of the loss with respect to the gate pre-activations, both (B, T, 3H) batch-first:
/// `dgi` of the input part gi (so dL/dgi, from which dx, dW_ih and db_ih are products), `dgh` of the
/// recurrent part W_hh h_{t-1} + b_hh (dW_hh = dgh^T h_prev, db_hh = its sum). They differ only in
/// n's third, which r scales on the recurrent side.
#[derive(Debug, Clone)]
pub struct GruGrads {
    pub dgi: Vec<f32>,
    pub dgh: Vec<f32>,
}

/// A row-major view of a matrix in a slice, with arbitrary strides (so a transpose costs nothing).
#[derive(Clone, Copy)]
struct View<'a> {
    data: &'a [f32],
    row_stride: usize,
    col_stride: usize,
}

impl<'a> View<'a> {
    fn rows(data: &'a [f32], cols: usize) -> Self {
        View {
            data,
            row_stride: cols,
            col_stride: 1,
        }
    }
    fn transposed(data: &'a [f32], cols: usize) -> Self {
        View {
            data,
            row_stride: 1,
            col_stride: cols,
        }
    }
    fn fits(&self, rows: usize, cols: usize) -> bool {
        rows == 0
            || cols == 0
            || (rows - 1) * self.row_stride + (cols - 1) * self.col_stride < self.data.len()
    }
}

/// c (m x n, row-major) = a (m x k) . b (k x n) + beta c. With beta = 0, c's old values are ignored.
fn gemm(m: usize, k: usize, n: usize, a: View<'_>, b: View<'_>, beta: f32, c: &mut [f32]) {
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

/// e^x in f32 (Cephes' expf: range reduction by ln 2 and a degree-6 polynomial, relative error
/// about 2e-7). Written branch-free so that the gate loops vectorise; libm's call per value is
/// most of a step's time otherwise.
#[inline(always)]
fn exp(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    const ROUND: f32 = 12_582_912.0; // 1.5 * 2^23: adding and subtracting it rounds to an integer
    let x = x.clamp(-87.0, 88.0);
    let k = (x * LOG2E + ROUND) - ROUND;
    let r = x - k * LN2_HI - k * LN2_LO;
    let mut p = 1.987_569_1e-4;
    p = p * r + 1.398_199_9e-3;
    p = p * r + 8.333_452e-3;
    p = p * r + 4.166_579_6e-2;
    p = p * r + 1.666_666_5e-1;
    p = p * r + 0.5; // Cephes: 5.0000001201e-1, which is 0.5 in f32
    let e_r = p * r * r + r + 1.0;
    // 2^k from k's integer in the mantissa of k + ROUND (no float-to-int cast, which blocks vectorising)
    let k_int = (k + ROUND).to_bits().wrapping_sub(ROUND.to_bits());
    e_r * f32::from_bits(k_int.wrapping_add(127) << 23)
}

#[inline(always)]
fn sigmoid(v: f32) -> f32 {
    1.0 / (1.0 + exp(-v))
}

/// tanh v = 2 sigmoid(2v) - 1 (absolute error about 1e-7).
#[inline(always)]
fn tanh(v: f32) -> f32 {
    2.0 / (1.0 + exp(-2.0 * v)) - 1.0
}

impl GruShape {
    fn check(&self, name: &'static str, got: usize, want: usize) -> Result<(), GruError> {
        if got == want {
            return Ok(());
        }
        let GruShape {
            batch,
            steps,
            hidden,
        } = *self;
        Err(GruError::Size {
            name,
            got,
            want,
            batch,
            steps,
            hidden,
        })
    }

    /// Sizes > 0 and weights of this width.
    fn check_weights(&self, rec: &Recurrence<'_>) -> Result<(), GruError> {
        let GruShape {
            batch,
            steps,
            hidden,
        } = *self;
        if batch == 0 || steps == 0 || hidden == 0 {
            return Err(GruError::Empty(*self));
        }
        self.check("w_hh", rec.w_hh.len(), 3 * hidden * hidden)?;
        self.check("b_hh", rec.b_hh.len(), 3 * hidden)
    }
}

impl Recurrence<'_> {
    /// The output sequence (B, T, H) from the input projections `gi` (B, T, 3H), and the trace for
    /// [`Recurrence::backward`].
    pub fn forward(&self, shape: GruShape, gi: &[f32]) -> Result<(Vec<f32>, GruTrace), GruError> {
        shape.check_weights(self)?;
        shape.check("gi", gi.len(), shape.batch * shape.steps * 3 * shape.hidden)?;
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU has the features that forward_avx2 is compiled for.
            return Ok(unsafe { self.forward_avx2(shape, gi) });
        }
        Ok(self.forward_in(shape, gi))
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn forward_avx2(&self, shape: GruShape, gi: &[f32]) -> (Vec<f32>, GruTrace) {
        self.forward_in(shape, gi)
    }

    /// The forward pass; inlined into each instruction-set variant (AVX2 + FMA, and the baseline),
    /// so that its gate loops vectorise for it.
    #[inline(always)]
    fn forward_in(&self, shape: GruShape, gi: &[f32]) -> (Vec<f32>, GruTrace) {
        let GruShape {
            batch: b,
            steps: t,
            hidden: h,
        } = shape;
        let g = 3 * h;

        let mut trace = GruTrace {
            shape,
            h: vec![0.0; (t + 1) * b * h],
            rz: vec![0.0; t * b * 2 * h],
            n: vec![0.0; t * b * h],
            ghn: vec![0.0; t * b * h],
        };
        let mut gh = vec![0.0; b * g];
        for s in 0..t {
            let (past, future) = trace.h.split_at_mut((s + 1) * b * h);
            let h_prev = &past[s * b * h..];
            let h_next = &mut future[..b * h];
            // gh = b_hh + h_prev . W_hh^T
            gh.chunks_exact_mut(g)
                .for_each(|row| row.copy_from_slice(self.b_hh));
            gemm(
                b,
                h,
                g,
                View::rows(h_prev, h),
                View::transposed(self.w_hh, h),
                1.0,
                &mut gh,
            );
            let rz = &mut trace.rz[s * b * 2 * h..(s + 1) * b * 2 * h];
            let n = &mut trace.n[s * b * h..(s + 1) * b * h];
            let ghn = &mut trace.ghn[s * b * h..(s + 1) * b * h];
            for w in 0..b {
                let gi_w = &gi[(w * t + s) * g..(w * t + s + 1) * g];
                let gh_w = &gh[w * g..(w + 1) * g];
                let rz_w = &mut rz[w * 2 * h..(w + 1) * 2 * h];
                // r and z side by side: (B, 2H) in the trace, one vectorised loop.
                for ((v, a), c) in rz_w.iter_mut().zip(&gi_w[..2 * h]).zip(&gh_w[..2 * h]) {
                    *v = sigmoid(a + c);
                }
                let (r, z) = rz_w.split_at(h);
                let rows = w * h..(w + 1) * h;
                ghn[rows.clone()].copy_from_slice(&gh_w[2 * h..]);
                let n_w = &mut n[rows.clone()];
                for (((v, a), c), r) in n_w
                    .iter_mut()
                    .zip(&gi_w[2 * h..])
                    .zip(&gh_w[2 * h..])
                    .zip(r)
                {
                    *v = tanh(a + r * c);
                }
                let h_next_w = &mut h_next[rows.clone()];
                for (((v, cand), z), hp) in h_next_w.iter_mut().zip(&*n_w).zip(z).zip(&h_prev[rows])
                {
                    *v = cand + z * (hp - cand);
                }
            }
        }
        let mut out = vec![0.0; b * t * h];
        for s in 0..t {
            let h_s = &trace.h[(s + 1) * b * h..(s + 2) * b * h];
            for w in 0..b {
                out[(w * t + s) * h..(w * t + s + 1) * h].copy_from_slice(&h_s[w * h..(w + 1) * h]);
            }
        }
        (out, trace)
    }

    /// Gate gradients given `dout`, the loss's gradient with respect to the output sequence
    /// (B, T, H). The weights must be the ones `trace` came from.
    pub fn backward(&self, trace: &GruTrace, dout: &[f32]) -> Result<GruGrads, GruError> {
        let shape = trace.shape;
        shape.check_weights(self)?;
        shape.check("dout", dout.len(), shape.batch * shape.steps * shape.hidden)?;
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU has the features that backward_avx2 is compiled for.
            return Ok(unsafe { self.backward_avx2(trace, dout) });
        }
        Ok(self.backward_in(trace, dout))
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn backward_avx2(&self, trace: &GruTrace, dout: &[f32]) -> GruGrads {
        self.backward_in(trace, dout)
    }

    #[inline(always)]
    fn backward_in(&self, trace: &GruTrace, dout: &[f32]) -> GruGrads {
        let GruShape {
            batch: b,
            steps: t,
            hidden: h,
        } = trace.shape;
        let g = 3 * h;
        let mut dgh = vec![0.0; b * t * g];
        let mut dgi = vec![0.0; b * t * g];
        let mut dh = vec![0.0; b * h]; // dL/dh_s, flowing back through time
        let mut d_row = vec![0.0; h];
        for s in (0..t).rev() {
            let h_prev = &trace.h[s * b * h..(s + 1) * b * h];
            let rz = &trace.rz[s * b * 2 * h..(s + 1) * b * 2 * h];
            let n = &trace.n[s * b * h..(s + 1) * b * h];
            let ghn = &trace.ghn[s * b * h..(s + 1) * b * h];
            for w in 0..b {
                let rows = w * h..(w + 1) * h;
                let (r, z) = rz[w * 2 * h..(w + 1) * 2 * h].split_at(h);
                let dgi_w = &mut dgi[(w * t + s) * g..(w * t + s + 1) * g];
                let dgh_w = &mut dgh[(w * t + s) * g..(w * t + s + 1) * g];
                let dout_w = &dout[(w * t + s) * h..(w * t + s + 1) * h];
                let (dgi_r, rest) = dgi_w.split_at_mut(h);
                let (dgi_z, dgi_n) = rest.split_at_mut(h);
                let (dgh_r, rest) = dgh_w.split_at_mut(h);
                let (dgh_z, dgh_n) = rest.split_at_mut(h);
                let dh_w = &mut dh[rows.clone()];
                let (hp, n, hn) = (&h_prev[rows.clone()], &n[rows.clone()], &ghn[rows]);
                // One short loop per quantity (each vectorises; one loop writing six slices would not).
                let d = &mut d_row[..];
                for ((d, a), c) in d.iter_mut().zip(&*dh_w).zip(dout_w) {
                    *d = a + c; // dL/dh_s: from later steps plus this step's output
                }
                for (((dn, d), z), n) in dgi_n.iter_mut().zip(&*d).zip(z).zip(n) {
                    *dn = d * (1.0 - z) * (1.0 - n * n);
                }
                for ((((dz, d), z), n), hp) in dgi_z.iter_mut().zip(&*d).zip(z).zip(n).zip(hp) {
                    *dz = d * (hp - n) * z * (1.0 - z);
                }
                for (((dr, dn), r), hn) in dgi_r.iter_mut().zip(&*dgi_n).zip(r).zip(hn) {
                    *dr = dn * hn * r * (1.0 - r);
                }
                dgh_r.copy_from_slice(dgi_r);
                dgh_z.copy_from_slice(dgi_z);
                for ((v, dn), r) in dgh_n.iter_mut().zip(&*dgi_n).zip(r) {
                    *v = dn * r;
                }
                for ((v, d), z) in dh_w.iter_mut().zip(&*d).zip(z) {
                    *v = d * z; // the direct path h_s = ... + z h_{s-1}
                }
            }
            // ... plus the path through the recurrent product: dh_{s-1} += dgh_s . W_hh, where step
            // s's rows of dgh are every T-th row (stride T * 3H)
            let dgh_s = View {
                data: &dgh[s * g..],
                row_stride: t * g,
                col_stride: 1,
            };
            gemm(b, g, h, dgh_s, View::rows(self.w_hh, h), 1.0, &mut dh);
        }
        GruGrads { dgi, dgh }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The baseline build of the loops (what a CPU without AVX2 runs) gives the dispatched results.
    #[test]
    fn baseline_and_dispatched_variants_agree() {
        let (b, t, h) = (4, 6, 10);
        let shape = GruShape {
            batch: b,
            steps: t,
            hidden: h,
        };
        let v = |n: usize, k: usize| {
            (0..n)
                .map(|i| ((i * 37 + k) % 101) as f32 / 50.0 - 1.0)
                .collect::<Vec<f32>>()
        };
        let (gi, w_hh, b_hh, dout) = (
            v(b * t * 3 * h, 1),
            v(3 * h * h, 2),
            v(3 * h, 3),
            v(b * t * h, 4),
        );
        let rec = Recurrence {
            w_hh: &w_hh,
            b_hh: &b_hh,
        };
        let (out, trace) = rec.forward(shape, &gi).unwrap();
        let (out_base, trace_base) = rec.forward_in(shape, &gi);
        let close = |a: &[f32], b: &[f32]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6);
        assert!(close(&out, &out_base) && close(&trace.n, &trace_base.n));
        let (g, g_base) = (
            rec.backward(&trace, &dout).unwrap(),
            rec.backward_in(&trace, &dout),
        );
        assert!(close(&g.dgi, &g_base.dgi) && close(&g.dgh, &g_base.dgh));
    }
}
