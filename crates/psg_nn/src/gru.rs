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
//! [`Gru`] is the function `gi -> h` with the recurrent weights. The input projection and the
//! weight gradients are large matrix products with no sequential dependence; the caller does them
//! with its own BLAS (PyTorch's, multi-threaded), so this crate holds only the loop over time, which is
//! what a framework runs slowly.
//!
//! Layouts (row-major f32), all time-major so that each step's rows are one contiguous block: `gi`
//! is (T, B, 3H), the output (T, B, H); `w_hh` is (3H, H), `b_hh` (3H).
use crate::kernel::{
    best_simd, recurrent_backward, sigmoid, tanh, Fused, GateWeights, MulAdd, Separate, Shape,
    ShapeError,
};

/// The recurrent parameters of a layer, borrowed (PyTorch's `weight_hh_l{k}` and `bias_hh_l{k}`).
#[derive(Debug, Clone, Copy)]
pub struct Gru<'a> {
    pub w_hh: &'a [f32],
    pub b_hh: &'a [f32],
}

/// What forward keeps for backward, time-major.
#[derive(Debug, Clone)]
pub struct GruTrace {
    pub shape: Shape,
    /// (T+1, B, H): h_0 = 0, then each step's hidden state.
    pub h: Vec<f32>,
    /// (T, B, 2H): the r and z gates.
    pub rz: Vec<f32>,
    /// (T, B, H): the candidate n.
    pub n: Vec<f32>,
    /// (T, B, H): W_hn h_{t-1} + b_hn, the part of n's pre-activation that r scales.
    pub ghn: Vec<f32>,
}

/// Gradients of the loss with respect to the gate pre-activations, both (T, B, 3H): `dgi` of the
/// input part gi (so dL/dgi, from which dx, dW_ih and db_ih are products), `dgh` of the recurrent
/// part W_hh h_{t-1} + b_hh (dW_hh = dgh^T h_prev, db_hh = its sum). They differ only in n's third,
/// which r scales on the recurrent side.
#[derive(Debug, Clone)]
pub struct GruGrads {
    pub dgi: Vec<f32>,
    pub dgh: Vec<f32>,
}

impl Gru<'_> {
    /// The output sequence (T, B, H) from the input projections `gi` (T, B, 3H), and the trace for
    /// [`Gru::backward`].
    pub fn forward(&self, shape: Shape, gi: &[f32]) -> Result<(Vec<f32>, GruTrace), ShapeError> {
        shape.check_weights(3, self.w_hh, self.b_hh)?;
        shape.check("gi", gi.len(), shape.batch * shape.steps * 3 * shape.hidden)?;
        Ok(best_simd(
            || self.forward_in::<Fused>(shape, gi),
            || self.forward_in::<Separate>(shape, gi),
        ))
    }

    /// The forward pass; inlined into each instruction-set variant (AVX2 + FMA, and the baseline),
    /// so that its gate loops vectorise for it.
    #[inline(always)]
    fn forward_in<M: MulAdd>(&self, shape: Shape, gi: &[f32]) -> (Vec<f32>, GruTrace) {
        let Shape {
            batch: b,
            steps: t,
            hidden: h,
        } = shape;
        let (g, bh) = (3 * h, b * h);
        let weights = GateWeights::new(self.w_hh, self.b_hh, h);
        let mut trace = GruTrace {
            shape,
            h: vec![0.0; (t + 1) * bh],
            rz: vec![0.0; t * 2 * bh],
            n: vec![0.0; t * bh],
            ghn: vec![0.0; t * bh],
        };
        let mut gh = vec![0.0; b * g];
        for s in 0..t {
            let (past, future) = trace.h.split_at_mut((s + 1) * bh);
            let (h_prev, h_next) = (&past[s * bh..], &mut future[..bh]);
            weights.forward(h_prev, &mut gh); // (B, 3H): b_hh + h_prev . W_hh^T
            let gi_s = &gi[s * b * g..(s + 1) * b * g];
            let rz = &mut trace.rz[s * 2 * bh..(s + 1) * 2 * bh];
            let n = &mut trace.n[s * bh..(s + 1) * bh];
            let ghn = &mut trace.ghn[s * bh..(s + 1) * bh];
            for w in 0..b {
                let (gi_w, gh_w) = (&gi_s[w * g..(w + 1) * g], &gh[w * g..(w + 1) * g]);
                let rz_w = &mut rz[w * 2 * h..(w + 1) * 2 * h];
                // r and z side by side: (B, 2H) in the trace, one vectorised loop.
                for ((v, a), c) in rz_w.iter_mut().zip(&gi_w[..2 * h]).zip(&gh_w[..2 * h]) {
                    *v = sigmoid::<M>(a + c);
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
                    *v = tanh::<M>(M::mul_add(*r, *c, *a));
                }
                for (((v, cand), z), hp) in h_next[rows.clone()]
                    .iter_mut()
                    .zip(&*n_w)
                    .zip(z)
                    .zip(&h_prev[rows])
                {
                    *v = cand + z * (hp - cand);
                }
            }
        }
        (trace.h[bh..].to_vec(), trace)
    }

    /// Gate gradients given `dout`, the loss's gradient with respect to the output sequence
    /// (T, B, H). The weights must be the ones `trace` came from.
    pub fn backward(&self, trace: &GruTrace, dout: &[f32]) -> Result<GruGrads, ShapeError> {
        let shape = trace.shape;
        shape.check_weights(3, self.w_hh, self.b_hh)?;
        shape.check("dout", dout.len(), shape.batch * shape.steps * shape.hidden)?;
        // no activations in the backward pass: one code for both instruction sets
        Ok(best_simd(
            || self.backward_in(trace, dout),
            || self.backward_in(trace, dout),
        ))
    }

    #[inline(always)]
    fn backward_in(&self, trace: &GruTrace, dout: &[f32]) -> GruGrads {
        let Shape {
            batch: b,
            steps: t,
            hidden: h,
        } = trace.shape;
        let (g, bh) = (3 * h, b * h);
        let mut dgh = vec![0.0; t * b * g];
        let mut dgi = vec![0.0; t * b * g];
        let mut dh = vec![0.0; bh]; // dL/dh_s, flowing back through time
        let mut d_row = vec![0.0; h];
        for s in (0..t).rev() {
            let h_prev = &trace.h[s * bh..(s + 1) * bh];
            let rz = &trace.rz[s * 2 * bh..(s + 1) * 2 * bh];
            let n = &trace.n[s * bh..(s + 1) * bh];
            let ghn = &trace.ghn[s * bh..(s + 1) * bh];
            let dgi_s = &mut dgi[s * b * g..(s + 1) * b * g];
            let dgh_s = &mut dgh[s * b * g..(s + 1) * b * g];
            let dout_s = &dout[s * bh..(s + 1) * bh];
            for w in 0..b {
                let rows = w * h..(w + 1) * h;
                let (r, z) = rz[w * 2 * h..(w + 1) * 2 * h].split_at(h);
                let (dgi_r, rest) = dgi_s[w * g..(w + 1) * g].split_at_mut(h);
                let (dgi_z, dgi_n) = rest.split_at_mut(h);
                let (dgh_r, rest) = dgh_s[w * g..(w + 1) * g].split_at_mut(h);
                let (dgh_z, dgh_n) = rest.split_at_mut(h);
                let dh_w = &mut dh[rows.clone()];
                let (hp, n, hn, dout_w) = (
                    &h_prev[rows.clone()],
                    &n[rows.clone()],
                    &ghn[rows.clone()],
                    &dout_s[rows],
                );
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
            recurrent_backward(dgh_s, self.w_hh, h, 1.0, &mut dh); // ... plus the path through the recurrent product
        }
        GruGrads { dgi, dgh }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::testing::{close, inputs, SHAPE};

    /// The baseline build of the loops (what a CPU without AVX2 runs) gives the dispatched results.
    #[test]
    fn baseline_and_dispatched_variants_agree() {
        let [gi, w_hh, b_hh, dout] = inputs(3);
        let rec = Gru {
            w_hh: &w_hh,
            b_hh: &b_hh,
        };
        let (out, trace) = rec.forward(SHAPE, &gi).unwrap();
        let (out_base, trace_base) = rec.forward_in::<Separate>(SHAPE, &gi);
        assert!(close(&out, &out_base) && close(&trace.n, &trace_base.n));
        let (g, g_base) = (
            rec.backward(&trace, &dout).unwrap(),
            rec.backward_in(&trace, &dout),
        );
        assert!(close(&g.dgi, &g_base.dgi) && close(&g.dgh, &g_base.dgh));
    }
}
