//! The fused GRU recurrence against a plain f64 transcription of the equations (forward) and against
//! finite differences of that transcription (backward).
mod common;

use common::{check_against_finite_differences, f64s, values, weight_grads, worst_difference};
use psg_nn::{Gru, Shape, ShapeError};

struct Case {
    shape: Shape,
    gi: Vec<f32>,
    w_hh: Vec<f32>,
    b_hh: Vec<f32>,
}

impl Case {
    fn new(batch: usize, steps: usize, hidden: usize) -> Self {
        let shape = Shape {
            batch,
            steps,
            hidden,
        };
        Case {
            shape,
            gi: values(batch * steps * 3 * hidden, 1)
                .iter()
                .map(|v| 2.0 * v)
                .collect(),
            w_hh: values(3 * hidden * hidden, 3),
            b_hh: values(3 * hidden, 5),
        }
    }
    fn rec(&self) -> Gru<'_> {
        Gru {
            w_hh: &self.w_hh,
            b_hh: &self.b_hh,
        }
    }
}

/// The equations as written, in f64: output (T, B, H) from gi (T, B, 3H).
fn naive(shape: Shape, gi: &[f64], w_hh: &[f64], b_hh: &[f64]) -> Vec<f64> {
    let Shape {
        batch: b,
        steps: t,
        hidden: h,
    } = shape;
    let sig = |v: f64| 1.0 / (1.0 + (-v).exp());
    let mut out = vec![0.0; b * t * h];
    for w in 0..b {
        let mut hs = vec![0.0; h];
        for s in 0..t {
            let g = &gi[(s * b + w) * 3 * h..(s * b + w + 1) * 3 * h];
            let rec = |row: usize| -> f64 {
                (0..h).map(|c| w_hh[row * h + c] * hs[c]).sum::<f64>() + b_hh[row]
            };
            let next: Vec<f64> = (0..h)
                .map(|j| {
                    let r = sig(g[j] + rec(j));
                    let z = sig(g[h + j] + rec(h + j));
                    let n = (g[2 * h + j] + r * rec(2 * h + j)).tanh();
                    (1.0 - z) * n + z * hs[j]
                })
                .collect();
            hs = next;
            out[(s * b + w) * h..(s * b + w + 1) * h].copy_from_slice(&hs);
        }
    }
    out
}

#[test]
fn forward_matches_the_equations() {
    for (b, t, h) in [(1, 1, 1), (3, 5, 4), (7, 11, 24), (5, 3, 13)] {
        let c = Case::new(b, t, h);
        let (out, trace) = c.rec().forward(c.shape, &c.gi).unwrap();
        let want = naive(c.shape, &f64s(&c.gi), &f64s(&c.w_hh), &f64s(&c.b_hh));
        let worst = worst_difference(&out, &want);
        assert!(
            worst < 1e-5,
            "shape {:?}: worst difference {worst}",
            c.shape
        );
        assert_eq!(trace.h.len(), (t + 1) * b * h);
        assert!(trace.h[..b * h].iter().all(|&v| v == 0.0), "h_0 is zero");
    }
}

/// Every gradient against central differences of L = sum(dout * out) on the f64 equations.
#[test]
fn backward_matches_finite_differences() {
    let c = Case::new(3, 4, 3);
    let dout = values(3 * 4 * 3, 9);
    let (_, trace) = c.rec().forward(c.shape, &c.gi).unwrap();
    let grads = c.rec().backward(&trace, &dout).unwrap();
    let (dw_hh, db_hh) = weight_grads(&trace.h, &grads.dgh, c.shape.hidden, 3);
    let got = [&grads.dgi[..], &dw_hh[..], &db_hh[..]];
    let base = [f64s(&c.gi), f64s(&c.w_hh), f64s(&c.b_hh)];
    let loss = |p: &[Vec<f64>; 3]| -> f64 {
        naive(c.shape, &p[0], &p[1], &p[2])
            .iter()
            .zip(&dout)
            .map(|(o, d)| o * *d as f64)
            .sum()
    };
    check_against_finite_differences(got, base, loss);
}

/// The gate gradients of the input and recurrent parts differ only in n's third, by the factor r.
#[test]
fn gate_gradients_differ_only_in_the_candidate_third() {
    let c = Case::new(2, 3, 5);
    let (_, trace) = c.rec().forward(c.shape, &c.gi).unwrap();
    let g = c.rec().backward(&trace, &values(2 * 3 * 5, 11)).unwrap();
    for (row_i, row_h) in g.dgi.chunks(15).zip(g.dgh.chunks(15)) {
        assert_eq!(row_i[..10], row_h[..10]);
        assert!(row_i[10..].iter().zip(&row_h[10..]).any(|(a, b)| a != b));
    }
}

#[test]
fn wrong_sizes_are_typed_errors() {
    let c = Case::new(2, 3, 5);
    let err = c.rec().forward(c.shape, &c.gi[1..]).unwrap_err();
    assert!(
        matches!(
            err,
            ShapeError::Size {
                name: "gi",
                got: 89,
                want: 90,
                ..
            }
        ),
        "{err}"
    );
    let short = Gru {
        w_hh: &c.w_hh[..10],
        ..c.rec()
    };
    assert!(matches!(
        short.forward(c.shape, &c.gi),
        Err(ShapeError::Size { name: "w_hh", .. })
    ));
    let empty = Shape {
        steps: 0,
        ..c.shape
    };
    assert_eq!(
        c.rec().forward(empty, &[]).unwrap_err(),
        ShapeError::Empty(empty)
    );
    let (_, trace) = c.rec().forward(c.shape, &c.gi).unwrap();
    let err = c.rec().backward(&trace, &[0.0; 7]).unwrap_err();
    assert!(err.to_string().contains("dout has 7 values"), "{err}");
}
