//! The fused LSTM recurrence against a plain f64 transcription of the equations (forward) and against
//! finite differences of that transcription (backward).
mod common;

use common::{check_against_finite_differences, f64s, values, weight_grads, worst_difference};
use psg_nn::{Lstm, Shape, ShapeError};

struct Case {
    shape: Shape,
    gi: Vec<f32>,
    w_hh: Vec<f32>,
    b_hh: Vec<f32>,
}

impl Case {
    fn new(batch: usize, steps: usize, hidden: usize) -> Self {
        Case {
            shape: Shape {
                batch,
                steps,
                hidden,
            },
            gi: values(batch * steps * 4 * hidden, 2)
                .iter()
                .map(|v| 2.0 * v)
                .collect(),
            w_hh: values(4 * hidden * hidden, 4),
            b_hh: values(4 * hidden, 6),
        }
    }
    fn lstm(&self) -> Lstm<'_> {
        Lstm {
            w_hh: &self.w_hh,
            b_hh: &self.b_hh,
        }
    }
}

/// The equations as written, in f64: output (T, B, H) from gi (T, B, 4H).
fn naive(shape: Shape, gi: &[f64], w_hh: &[f64], b_hh: &[f64]) -> Vec<f64> {
    let Shape {
        batch: b,
        steps: t,
        hidden: h,
    } = shape;
    let sig = |v: f64| 1.0 / (1.0 + (-v).exp());
    let mut out = vec![0.0; b * t * h];
    for w in 0..b {
        let (mut hs, mut cs) = (vec![0.0; h], vec![0.0; h]);
        for s in 0..t {
            let x = &gi[(s * b + w) * 4 * h..(s * b + w + 1) * 4 * h];
            let a = |row: usize| -> f64 {
                x[row] + (0..h).map(|k| w_hh[row * h + k] * hs[k]).sum::<f64>() + b_hh[row]
            };
            let mut next_h = vec![0.0; h];
            for j in 0..h {
                let (i, f, g, o) = (
                    sig(a(j)),
                    sig(a(h + j)),
                    a(2 * h + j).tanh(),
                    sig(a(3 * h + j)),
                );
                cs[j] = f * cs[j] + i * g;
                next_h[j] = o * cs[j].tanh();
            }
            hs = next_h;
            out[(s * b + w) * h..(s * b + w + 1) * h].copy_from_slice(&hs);
        }
    }
    out
}

#[test]
fn forward_matches_the_equations() {
    for (b, t, h) in [(1, 1, 1), (3, 5, 4), (7, 11, 32), (5, 3, 13)] {
        let c = Case::new(b, t, h);
        let (out, trace) = c.lstm().forward(c.shape, &c.gi).unwrap();
        let want = naive(c.shape, &f64s(&c.gi), &f64s(&c.w_hh), &f64s(&c.b_hh));
        let worst = worst_difference(&out, &want);
        assert!(
            worst < 1e-5,
            "shape {:?}: worst difference {worst}",
            c.shape
        );
        assert!(
            trace.h[..b * h]
                .iter()
                .chain(&trace.c[..b * h])
                .all(|&v| v == 0.0),
            "h_0 = c_0 = 0"
        );
    }
}

/// Every gradient against central differences of L = sum(dout * out) on the f64 equations.
#[test]
fn backward_matches_finite_differences() {
    let c = Case::new(3, 4, 3);
    let dout = values(3 * 4 * 3, 9);
    let (_, trace) = c.lstm().forward(c.shape, &c.gi).unwrap();
    let da = c.lstm().backward(&trace, &dout).unwrap();
    let (dw_hh, db_hh) = weight_grads(&trace.h, &da, c.shape.hidden, 4);
    let got = [&da[..], &dw_hh[..], &db_hh[..]];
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

#[test]
fn wrong_sizes_are_typed_errors() {
    let c = Case::new(2, 3, 5);
    let err = c.lstm().forward(c.shape, &c.gi[1..]).unwrap_err();
    assert!(
        matches!(
            err,
            ShapeError::Size {
                name: "gi",
                got: 119,
                want: 120,
                ..
            }
        ),
        "{err}"
    );
    // GRU-sized weights (3H rows) are not an LSTM's (4H).
    let gru_sized = Lstm {
        w_hh: &c.w_hh[..75],
        ..c.lstm()
    };
    assert!(matches!(
        gru_sized.forward(c.shape, &c.gi),
        Err(ShapeError::Size {
            name: "w_hh",
            want: 100,
            ..
        })
    ));
    let empty = Shape {
        batch: 0,
        ..c.shape
    };
    assert_eq!(
        c.lstm().forward(empty, &[]).unwrap_err(),
        ShapeError::Empty(empty)
    );
    let (_, trace) = c.lstm().forward(c.shape, &c.gi).unwrap();
    let err = c.lstm().backward(&trace, &[0.0; 7]).unwrap_err();
    assert!(err.to_string().contains("dout has 7 values"), "{err}");
}
