//! The sequential part of one LSTM layer over a batch of windows, forward and backward
//! (back-propagation through time). The inference model is a stacked LSTM; see [`crate::gru`] for
//! why only the loop over time lives here.
//!
//! The mathematics is PyTorch's `nn.LSTM` without projections (gate order i, f, g, o in the rows):
//!
//! ```text
//! a_t = gi_t + W_hh h_{t-1} + b_hh                     gi_t = W_ih x_t + b_ih, outside
//! i_t = sigmoid(a_i)   f_t = sigmoid(a_f)   g_t = tanh(a_g)   o_t = sigmoid(a_o)
//! c_t = f_t * c_{t-1} + i_t * g_t                      c_0 = 0
//! h_t = o_t * tanh(c_t)                                h_0 = 0
//! ```
//!
//! Both biases and both products enter a_t the same way, so one gradient, dL/da (B, T, 4H), serves
//! the input and the recurrent side (dx, dW_ih, dW_hh and the biases are the caller's products).
//!
//! Layouts (row-major f32), all time-major so that each step's rows are one contiguous block: `gi`
//! is (T, B, 4H), the output (T, B, H); `w_hh` is (4H, H), `b_hh` (4H).
use crate::kernel::{
    best_simd, recurrent_backward, sigmoid, tanh, Fused, GateWeights, MulAdd, Separate, Shape,
    ShapeError,
};

/// The recurrent parameters of a layer, borrowed (PyTorch's `weight_hh_l{k}` and `bias_hh_l{k}`).
#[derive(Debug, Clone, Copy)]
pub struct Lstm<'a> {
    pub w_hh: &'a [f32],
    pub b_hh: &'a [f32],
}

/// What forward keeps for backward, time-major.
#[derive(Debug, Clone)]
pub struct LstmTrace {
    pub shape: Shape,
    /// (T+1, B, H): h_0 = 0, then each step's hidden state.
    pub h: Vec<f32>,
    /// (T+1, B, H): c_0 = 0, then each step's cell state.
    pub c: Vec<f32>,
    /// (T, B, 4H): the gates after their activations, i f g o.
    pub gates: Vec<f32>,
    /// (T, B, H): tanh(c_t).
    pub tanh_c: Vec<f32>,
}

impl Lstm<'_> {
    /// The output sequence (T, B, H) from the input projections `gi` (T, B, 4H), and the trace for
    /// [`Lstm::backward`].
    pub fn forward(&self, shape: Shape, gi: &[f32]) -> Result<(Vec<f32>, LstmTrace), ShapeError> {
        shape.check_weights(4, self.w_hh, self.b_hh)?;
        shape.check("gi", gi.len(), shape.batch * shape.steps * 4 * shape.hidden)?;
        Ok(best_simd(
            || self.forward_in::<Fused>(shape, gi),
            || self.forward_in::<Separate>(shape, gi),
        ))
    }

    /// The forward pass; inlined into each instruction-set variant so that its gate loops vectorise.
    #[inline(always)]
    fn forward_in<M: MulAdd>(&self, shape: Shape, gi: &[f32]) -> (Vec<f32>, LstmTrace) {
        let Shape {
            batch: b,
            steps: t,
            hidden: h,
        } = shape;
        let (g, bh) = (4 * h, b * h);
        let weights = GateWeights::new(self.w_hh, self.b_hh, h);
        let mut trace = LstmTrace {
            shape,
            h: vec![0.0; (t + 1) * bh],
            c: vec![0.0; (t + 1) * bh],
            gates: vec![0.0; t * b * g],
            tanh_c: vec![0.0; t * bh],
        };
        for s in 0..t {
            let (h_past, h_future) = trace.h.split_at_mut((s + 1) * bh);
            let (h_prev, h_next) = (&h_past[s * bh..], &mut h_future[..bh]);
            let (c_past, c_future) = trace.c.split_at_mut((s + 1) * bh);
            let (c_prev, c_next) = (&c_past[s * bh..], &mut c_future[..bh]);
            let gates = &mut trace.gates[s * b * g..(s + 1) * b * g];
            let tanh_c = &mut trace.tanh_c[s * bh..(s + 1) * bh];
            weights.forward(h_prev, gates); // (B, 4H): b_hh + h_prev . W_hh^T
            for (v, x) in gates.iter_mut().zip(&gi[s * b * g..(s + 1) * b * g]) {
                *v += x;
            }
            for w in 0..b {
                let (i_f, rest) = gates[w * g..(w + 1) * g].split_at_mut(2 * h);
                let (gg, o) = rest.split_at_mut(h);
                i_f.iter_mut().for_each(|v| *v = sigmoid::<M>(*v));
                gg.iter_mut().for_each(|v| *v = tanh::<M>(*v));
                o.iter_mut().for_each(|v| *v = sigmoid::<M>(*v));
                let (i, f) = i_f.split_at(h);
                let rows = w * h..(w + 1) * h;
                let c_w = &mut c_next[rows.clone()];
                for ((((c, f), cp), i), gg) in c_w
                    .iter_mut()
                    .zip(f)
                    .zip(&c_prev[rows.clone()])
                    .zip(i)
                    .zip(&*gg)
                {
                    *c = f * cp + i * gg;
                }
                let tc = &mut tanh_c[rows.clone()];
                for (v, c) in tc.iter_mut().zip(&*c_w) {
                    *v = tanh::<M>(*c);
                }
                for ((v, o), tc) in h_next[rows].iter_mut().zip(&*o).zip(&*tc) {
                    *v = o * tc;
                }
            }
        }
        (trace.h[bh..].to_vec(), trace)
    }

    /// dL/da (T, B, 4H), the gradient of the gate pre-activations, given `dout`, the loss's
    /// gradient with respect to the output sequence (T, B, H). The weights must be the ones
    /// `trace` came from.
    pub fn backward(&self, trace: &LstmTrace, dout: &[f32]) -> Result<Vec<f32>, ShapeError> {
        let shape = trace.shape;
        shape.check_weights(4, self.w_hh, self.b_hh)?;
        shape.check("dout", dout.len(), shape.batch * shape.steps * shape.hidden)?;
        // no activations in the backward pass: one code for both instruction sets
        Ok(best_simd(
            || self.backward_in(trace, dout),
            || self.backward_in(trace, dout),
        ))
    }

    #[inline(always)]
    fn backward_in(&self, trace: &LstmTrace, dout: &[f32]) -> Vec<f32> {
        let Shape {
            batch: b,
            steps: t,
            hidden: h,
        } = trace.shape;
        let (g, bh) = (4 * h, b * h);
        let mut da = vec![0.0; t * b * g];
        let mut dh = vec![0.0; bh]; // dL/dh_s through later steps (the recurrent product)
        let mut dc = vec![0.0; bh]; // dL/dc_s through later steps
        let mut d_row = vec![0.0; h];
        for s in (0..t).rev() {
            let c_prev = &trace.c[s * bh..(s + 1) * bh];
            let gates = &trace.gates[s * b * g..(s + 1) * b * g];
            let tanh_c = &trace.tanh_c[s * bh..(s + 1) * bh];
            let da_s = &mut da[s * b * g..(s + 1) * b * g];
            let dout_s = &dout[s * bh..(s + 1) * bh];
            for w in 0..b {
                let rows = w * h..(w + 1) * h;
                let (i, rest) = gates[w * g..(w + 1) * g].split_at(h);
                let (f, rest) = rest.split_at(h);
                let (gg, o) = rest.split_at(h);
                let (da_i, rest) = da_s[w * g..(w + 1) * g].split_at_mut(h);
                let (da_f, rest) = rest.split_at_mut(h);
                let (da_g, da_o) = rest.split_at_mut(h);
                let (tc, cp) = (&tanh_c[rows.clone()], &c_prev[rows.clone()]);
                let dc_w = &mut dc[rows.clone()];
                // One short loop per quantity (each vectorises; one loop writing five slices would not).
                let d = &mut d_row[..];
                for ((d, a), c) in d.iter_mut().zip(&dh[rows.clone()]).zip(&dout_s[rows]) {
                    *d = a + c; // dL/dh_s: from later steps plus this step's output
                }
                for (((v, d), o), tc) in da_o.iter_mut().zip(&*d).zip(o).zip(tc) {
                    *v = d * tc * o * (1.0 - o);
                }
                for (((dc, d), o), tc) in dc_w.iter_mut().zip(&*d).zip(o).zip(tc) {
                    *dc += d * o * (1.0 - tc * tc); // now dL/dc_s in full
                }
                for (((v, dc), i), gg) in da_i.iter_mut().zip(&*dc_w).zip(i).zip(gg) {
                    *v = dc * gg * i * (1.0 - i);
                }
                for (((v, dc), i), gg) in da_g.iter_mut().zip(&*dc_w).zip(i).zip(gg) {
                    *v = dc * i * (1.0 - gg * gg);
                }
                for (((v, dc), f), cp) in da_f.iter_mut().zip(&*dc_w).zip(f).zip(cp) {
                    *v = dc * cp * f * (1.0 - f);
                }
                for (dc, f) in dc_w.iter_mut().zip(f) {
                    *dc *= f; // dL/dc_{s-1} through c_s = f c_{s-1} + ...
                }
            }
            recurrent_backward(da_s, self.w_hh, h, 0.0, &mut dh); // dh_{s-1} = da_s . W_hh
        }
        da
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::testing::{close, inputs, SHAPE};

    /// The baseline build of the loops (what a CPU without AVX2 runs) gives the dispatched results.
    #[test]
    fn baseline_and_dispatched_variants_agree() {
        let [gi, w_hh, b_hh, dout] = inputs(4);
        let rec = Lstm {
            w_hh: &w_hh,
            b_hh: &b_hh,
        };
        let (out, trace) = rec.forward(SHAPE, &gi).unwrap();
        let (out_base, trace_base) = rec.forward_in::<Separate>(SHAPE, &gi);
        assert!(close(&out, &out_base) && close(&trace.c, &trace_base.c));
        let (da, da_base) = (
            rec.backward(&trace, &dout).unwrap(),
            rec.backward_in(&trace, &dout),
        );
        assert!(close(&da, &da_base));
    }
}
