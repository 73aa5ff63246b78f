//! Multi-head self-attention over short windows, forward and backward, for TTGAN's Transformers.
//!
//! The mathematics is PyTorch's `scaled_dot_product_attention` without dropout, per head h of width
//! d (scale s = 1/sqrt(d)):
//!
//! ```text
//! S = s Q_h K_h^T          (T, T); with `causal`, S_ij = -inf for j > i
//! P = softmax(S) by rows
//! O_h = P V_h              (T, d)
//! ```
//!
//! At TTGAN's `cpu` width (T 24, 4 heads of 8) each head is a few thousand multiply-adds, and torch's
//! kernels (flash attention, or batched matrix products and a softmax) spend most of their time on the
//! per-head set-up: 1.5 ms forward and 2.4 ms backward at B 64 on one thread. Here one call walks every
//! window and head with the products written as short vectorised loops.
//!
//! Layouts (row-major f32): `qkv` is the input projection's output (B, T, 3D), [Q | K | V] along the
//! last axis with head h at columns h·d..(h+1)·d of each third (what `Linear(D, 3D)` gives and
//! `view(B, T, heads, d)` reads); the output is (B, T, D), heads side by side, ready for the output
//! projection. The trace keeps P, (B, heads, T, T).
use thiserror::Error;

use crate::kernel::{best_simd, exp, Fused, MulAdd, Separate};

/// Sizes of one call: B windows of T steps, `heads` heads of `head_dim` values (D = heads · head_dim).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AttentionShape {
    pub batch: usize,
    pub steps: usize,
    pub heads: usize,
    pub head_dim: usize,
}

#[derive(Debug, Error, PartialEq, Eq)]
pub enum AttentionError {
    #[error("{name} has {got} values; {shape:?} needs {want}")]
    Size {
        name: &'static str,
        got: usize,
        want: usize,
        shape: AttentionShape,
    },
    #[error("batch, steps, heads and head_dim must all be > 0, got {0:?}")]
    Empty(AttentionShape),
}

impl AttentionShape {
    fn width(&self) -> usize {
        self.heads * self.head_dim
    }

    /// The scores' scale, 1/sqrt(d).
    fn scale(&self) -> f32 {
        1.0 / (self.head_dim as f32).sqrt()
    }

    fn check(&self, name: &'static str, got: usize, want: usize) -> Result<(), AttentionError> {
        if got == want {
            return Ok(());
        }
        Err(AttentionError::Size {
            name,
            got,
            want,
            shape: *self,
        })
    }

    fn check_qkv(&self, qkv: &[f32]) -> Result<(), AttentionError> {
        if self.batch == 0 || self.steps == 0 || self.heads == 0 || self.head_dim == 0 {
            return Err(AttentionError::Empty(*self));
        }
        self.check("qkv", qkv.len(), self.batch * self.steps * 3 * self.width())
    }
}

/// What forward keeps for backward.
#[derive(Debug, Clone)]
pub struct AttentionTrace {
    pub shape: AttentionShape,
    pub causal: bool,
    /// (B, heads, T, T): the attention weights; zero above the diagonal when causal.
    pub p: Vec<f32>,
}

/// One head's Q, K and V of one window, gathered from `qkv` into plain row-major blocks, with K and V
/// also transposed (d, T) where a product runs along T.
struct Head {
    q: Vec<f32>,   // (T, d)
    k: Vec<f32>,   // (T, d)
    k_t: Vec<f32>, // (d, T)
    v_t: Vec<f32>, // (d, T)
    v: Vec<f32>,   // (T, d)
}

impl Head {
    fn new(shape: AttentionShape) -> Self {
        let n = shape.steps * shape.head_dim;
        Head {
            q: vec![0.0; n],
            k: vec![0.0; n],
            k_t: vec![0.0; n],
            v_t: vec![0.0; n],
            v: vec![0.0; n],
        }
    }

    /// Window `b`, head `h` of `qkv` (B, T, 3D).
    fn gather(&mut self, shape: AttentionShape, qkv: &[f32], b: usize, h: usize) {
        let (t, d, w) = (shape.steps, shape.head_dim, shape.width());
        for s in 0..t {
            let row = &qkv[(b * t + s) * 3 * w..(b * t + s + 1) * 3 * w];
            let (q, k, v) = (
                &row[h * d..(h + 1) * d],
                &row[w + h * d..w + (h + 1) * d],
                &row[2 * w + h * d..2 * w + (h + 1) * d],
            );
            self.q[s * d..(s + 1) * d].copy_from_slice(q);
            self.k[s * d..(s + 1) * d].copy_from_slice(k);
            self.v[s * d..(s + 1) * d].copy_from_slice(v);
            for c in 0..d {
                self.k_t[c * t + s] = k[c];
                self.v_t[c * t + s] = v[c];
            }
        }
    }
}

/// Lanes of one vector register (AVX2, f32).
const LANES: usize = 8;

/// out[c] = sum_k coef[k] mat[k · stride + c] for c < out.len(): a row vector times a matrix, every
/// product of the kernels. Each 8-column chunk of `out` is summed in registers, over even and odd k
/// in two accumulators (one would wait on each multiply-add's latency); a column past the last full
/// chunk is summed plainly. A plain loop over a head's 8 values or a window's 24 steps is too short
/// for the compiler's vector loop (it unrolls to 32 values), and a chunk updated in place in memory
/// compiles to scalar code: each took the kernels 2-3x longer.
#[inline(always)]
fn combine<M: MulAdd>(coef: &[f32], mat: &[f32], stride: usize, out: &mut [f32]) {
    let n = out.len();
    let lanes = |k: usize, start: usize| -> [f32; LANES] {
        mat[k * stride + start..k * stride + start + LANES]
            .try_into()
            .expect("a full chunk")
    };
    let mut start = 0;
    while start + LANES <= n {
        let (mut even, mut odd) = ([0.0f32; LANES], [0.0f32; LANES]);
        let mut k = 0;
        while k + 1 < coef.len() {
            let (a, b) = (lanes(k, start), lanes(k + 1, start));
            for l in 0..LANES {
                even[l] = M::mul_add(coef[k], a[l], even[l]);
                odd[l] = M::mul_add(coef[k + 1], b[l], odd[l]);
            }
            k += 2;
        }
        if k < coef.len() {
            let a = lanes(k, start);
            for l in 0..LANES {
                even[l] = M::mul_add(coef[k], a[l], even[l]);
            }
        }
        for (o, (e, d)) in out[start..start + LANES]
            .iter_mut()
            .zip(even.iter().zip(odd))
        {
            *o = e + d;
        }
        start += LANES;
    }
    for (c, o) in out.iter_mut().enumerate().skip(start) {
        *o = coef
            .iter()
            .enumerate()
            .fold(0.0, |acc, (k, &a)| M::mul_add(a, mat[k * stride + c], acc));
    }
}

/// The row's largest value, lane by lane over 8-value chunks (`f32::max`'s NaN rule keeps a plain
/// fold scalar; a score is never NaN for finite inputs).
#[inline(always)]
fn row_max(row: &[f32]) -> f32 {
    let mut top = [f32::NEG_INFINITY; LANES];
    let mut chunks = row.chunks_exact(LANES);
    for chunk in &mut chunks {
        for (t, &v) in top.iter_mut().zip(chunk) {
            *t = if v > *t { v } else { *t };
        }
    }
    let larger = |a: f32, &v: &f32| if v > a { v } else { a };
    let rest = chunks.remainder().iter().fold(f32::NEG_INFINITY, larger);
    top.iter().fold(rest, larger)
}

/// v = e^{(v - top) s} for every v, in 8-value chunks copied into registers (see [`combine`]); returns
/// their sum.
#[inline(always)]
fn exp_shifted<M: MulAdd>(row: &mut [f32], top: f32, s: f32) -> f32 {
    let mut sums = [0.0f32; LANES];
    let mut chunks = row.chunks_exact_mut(LANES);
    for chunk in &mut chunks {
        let mut v: [f32; LANES] = (*chunk).try_into().expect("a full chunk");
        for (v, sum) in v.iter_mut().zip(sums.iter_mut()) {
            *v = exp::<M>((*v - top) * s);
            *sum += *v;
        }
        chunk.copy_from_slice(&v);
    }
    let mut total: f32 = sums.iter().sum();
    for v in chunks.into_remainder() {
        *v = exp::<M>((*v - top) * s);
        total += *v;
    }
    total
}

/// v = v a for every v, in 8-value chunks.
#[inline(always)]
fn scale_row(row: &mut [f32], a: f32) {
    let mut chunks = row.chunks_exact_mut(LANES);
    for chunk in &mut chunks {
        let mut v: [f32; LANES] = (*chunk).try_into().expect("a full chunk");
        v.iter_mut().for_each(|v| *v *= a);
        chunk.copy_from_slice(&v);
    }
    chunks.into_remainder().iter_mut().for_each(|v| *v *= a);
}

/// The columns a query row attends to: every step, or with `causal` the steps up to its own.
fn attended(causal: bool, row: usize, steps: usize) -> usize {
    if causal {
        row + 1
    } else {
        steps
    }
}

/// The output (B, T, D) and the trace, from `qkv` (B, T, 3D).
pub fn attention_forward(
    shape: AttentionShape,
    qkv: &[f32],
    causal: bool,
) -> Result<(Vec<f32>, AttentionTrace), AttentionError> {
    shape.check_qkv(qkv)?;
    Ok(best_simd(
        || forward_in::<Fused>(shape, qkv, causal),
        || forward_in::<Separate>(shape, qkv, causal),
    ))
}

#[inline(always)]
fn forward_in<M: MulAdd>(
    shape: AttentionShape,
    qkv: &[f32],
    causal: bool,
) -> (Vec<f32>, AttentionTrace) {
    let AttentionShape {
        batch,
        steps: t,
        heads,
        head_dim: d,
    } = shape;
    let (w, scale) = (shape.width(), shape.scale());
    let mut y = vec![0.0; batch * t * w];
    let mut p = vec![0.0; batch * heads * t * t];
    let mut head = Head::new(shape);
    for b in 0..batch {
        for h in 0..heads {
            head.gather(shape, qkv, b, h);
            let p_head = &mut p[(b * heads + h) * t * t..(b * heads + h + 1) * t * t];
            for i in 0..t {
                let n = attended(causal, i, t);
                let row = &mut p_head[i * t..i * t + n]; // the rest stays 0
                combine::<M>(&head.q[i * d..(i + 1) * d], &head.k_t, t, row); // q_i K^T
                let total = exp_shifted::<M>(row, row_max(row), scale);
                scale_row(row, 1.0 / total);
                // O_i = P_i V
                let out = &mut y[(b * t + i) * w + h * d..(b * t + i) * w + (h + 1) * d];
                combine::<M>(row, &head.v, d, out);
            }
        }
    }
    let trace = AttentionTrace { shape, causal, p };
    (y, trace)
}

/// dL/d(qkv) (B, T, 3D) given `dy` = dL/d(output) (B, T, D); `qkv` must be the forward's input.
pub fn attention_backward(
    trace: &AttentionTrace,
    qkv: &[f32],
    dy: &[f32],
) -> Result<Vec<f32>, AttentionError> {
    let shape = trace.shape;
    shape.check_qkv(qkv)?;
    shape.check("dy", dy.len(), shape.batch * shape.steps * shape.width())?;
    Ok(best_simd(
        || backward_in::<Fused>(trace, qkv, dy),
        || backward_in::<Separate>(trace, qkv, dy),
    ))
}

#[inline(always)]
fn backward_in<M: MulAdd>(trace: &AttentionTrace, qkv: &[f32], dy: &[f32]) -> Vec<f32> {
    let shape = trace.shape;
    let AttentionShape {
        batch,
        steps: t,
        heads,
        head_dim: d,
    } = shape;
    let (w, scale) = (shape.width(), shape.scale());
    let mut dqkv = vec![0.0; batch * t * 3 * w];
    let mut head = Head::new(shape);
    // the head's dL/dO (T, d)
    let mut d_out = vec![0.0; t * d];
    // dS and P transposed (T, T): column j of each contiguous, for dK_j = dS^T_j Q and dV_j = P^T_j dO
    let (mut ds_t, mut p_t) = (vec![0.0; t * t], vec![0.0; t * t]);
    let mut ds = vec![0.0; t]; // one row of dL/dS
    for b in 0..batch {
        for h in 0..heads {
            head.gather(shape, qkv, b, h);
            for s in 0..t {
                let row = (b * t + s) * w + h * d;
                d_out[s * d..(s + 1) * d].copy_from_slice(&dy[row..row + d]);
            }
            let p_head = &trace.p[(b * heads + h) * t * t..(b * heads + h + 1) * t * t];
            for i in 0..t {
                let n = attended(trace.causal, i, t);
                let p_row = &p_head[i * t..i * t + n];
                let do_i = &d_out[i * d..(i + 1) * d];
                // dP_i = dO_i V^T
                let dp = &mut ds[..n];
                combine::<M>(do_i, &head.v_t, t, dp);
                // softmax backward: dS_ij = P_ij (dP_ij - sum_j' P_ij' dP_ij'), times s for S's scale
                let dot: f32 = p_row.iter().zip(&*dp).map(|(p, g)| p * g).sum();
                for (g, p) in dp.iter_mut().zip(p_row) {
                    *g = p * (*g - dot) * scale;
                }
                // dQ_i = dS_i K
                let base = (b * t + i) * 3 * w;
                combine::<M>(dp, &head.k, d, &mut dqkv[base + h * d..base + (h + 1) * d]);
                for j in 0..t {
                    let (g, pj) = if j < n { (dp[j], p_row[j]) } else { (0.0, 0.0) };
                    ds_t[j * t + i] = g;
                    p_t[j * t + i] = pj;
                }
            }
            // dK_j = sum_i dS_ij q_i and dV_j = sum_i P_ij dO_i, written straight into dqkv
            for j in 0..t {
                let base = (b * t + j) * 3 * w;
                let (dk, dv) = dqkv[base + w..base + 3 * w].split_at_mut(w);
                combine::<M>(
                    &ds_t[j * t..(j + 1) * t],
                    &head.q,
                    d,
                    &mut dk[h * d..(h + 1) * d],
                );
                combine::<M>(
                    &p_t[j * t..(j + 1) * t],
                    &d_out,
                    d,
                    &mut dv[h * d..(h + 1) * d],
                );
            }
        }
    }
    dqkv
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::testing::close;

    /// The baseline build of the loops (what a CPU without AVX2 runs) gives the dispatched results.
    #[test]
    fn baseline_and_dispatched_variants_agree() {
        let shape = AttentionShape {
            batch: 2,
            steps: 5,
            heads: 2,
            head_dim: 3,
        };
        let v = |n: usize, k: usize| -> Vec<f32> {
            (0..n)
                .map(|i| ((i * 37 + k) % 101) as f32 / 50.0 - 1.0)
                .collect()
        };
        let (qkv, dy) = (v(2 * 5 * 18, 1), v(2 * 5 * 6, 2));
        for causal in [false, true] {
            let (y, trace) = attention_forward(shape, &qkv, causal).unwrap();
            let (y_base, trace_base) = forward_in::<Separate>(shape, &qkv, causal);
            assert!(close(&y, &y_base) && close(&trace.p, &trace_base.p));
            let g = attention_backward(&trace, &qkv, &dy).unwrap();
            assert!(close(&g, &backward_in::<Separate>(&trace, &qkv, &dy)));
        }
    }
}
