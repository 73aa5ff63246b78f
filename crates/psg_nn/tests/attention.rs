//! The fused self-attention against a plain f64 transcription of softmax(s Q K^T) V per head
//! (forward) and against finite differences of that transcription (backward).
mod common;

use common::{check_against_finite_differences, f64s, values, worst_difference};
use psg_nn::{attention_backward, attention_forward, AttentionError, AttentionShape};

fn shape(batch: usize, steps: usize, heads: usize, head_dim: usize) -> AttentionShape {
    AttentionShape {
        batch,
        steps,
        heads,
        head_dim,
    }
}

/// The equations as written, in f64: output (B, T, D) from qkv (B, T, 3D).
fn naive(s: AttentionShape, qkv: &[f64], causal: bool) -> Vec<f64> {
    let (t, d) = (s.steps, s.head_dim);
    let w = s.heads * d;
    let at = |b: usize, step: usize, part: usize, h: usize, c: usize| {
        qkv[(b * t + step) * 3 * w + part * w + h * d + c]
    };
    let mut out = vec![0.0; s.batch * t * w];
    for b in 0..s.batch {
        for h in 0..s.heads {
            for i in 0..t {
                let n = if causal { i + 1 } else { t };
                let scores: Vec<f64> = (0..n)
                    .map(|j| {
                        (0..d)
                            .map(|c| at(b, i, 0, h, c) * at(b, j, 1, h, c))
                            .sum::<f64>()
                            / (d as f64).sqrt()
                    })
                    .collect();
                let top = scores.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                let e: Vec<f64> = scores.iter().map(|v| (v - top).exp()).collect();
                let total: f64 = e.iter().sum();
                for c in 0..d {
                    out[(b * t + i) * w + h * d + c] =
                        (0..n).map(|j| e[j] / total * at(b, j, 2, h, c)).sum();
                }
            }
        }
    }
    out
}

#[test]
fn forward_matches_the_equations() {
    for (b, t, heads, d) in [(1, 1, 1, 1), (2, 5, 2, 3), (3, 24, 4, 8), (1, 7, 3, 16)] {
        let s = shape(b, t, heads, d);
        let qkv: Vec<f32> = values(b * t * 3 * heads * d, 1)
            .iter()
            .map(|v| 3.0 * v)
            .collect();
        for causal in [false, true] {
            let (out, trace) = attention_forward(s, &qkv, causal).unwrap();
            let worst = worst_difference(&out, &naive(s, &f64s(&qkv), causal));
            assert!(
                worst < 1e-5,
                "{s:?} causal {causal}: worst difference {worst}"
            );
            // every row of P sums to 1, and a causal row has nothing after its own step
            for (r, row) in trace.p.chunks(t).enumerate() {
                assert!((row.iter().sum::<f32>() - 1.0).abs() < 1e-5);
                if causal {
                    assert!(row[r % t + 1..].iter().all(|&v| v == 0.0));
                }
            }
        }
    }
}

/// Every gradient against central differences of L = sum(dy * out) on the f64 equations.
#[test]
fn backward_matches_finite_differences() {
    let s = shape(2, 4, 2, 3);
    let qkv = values(2 * 4 * 18, 7);
    let dy = values(2 * 4 * 6, 9);
    for causal in [false, true] {
        let (_, trace) = attention_forward(s, &qkv, causal).unwrap();
        let dqkv = attention_backward(&trace, &qkv, &dy).unwrap();
        let loss = |p: &[Vec<f64>; 3]| -> f64 {
            naive(s, &p[0], causal)
                .iter()
                .zip(&dy)
                .map(|(o, g)| o * *g as f64)
                .sum()
        };
        check_against_finite_differences([&dqkv, &[], &[]], [f64s(&qkv), vec![], vec![]], loss);
    }
}

#[test]
fn wrong_sizes_are_typed_errors() {
    let s = shape(2, 3, 2, 4);
    let qkv = values(2 * 3 * 24, 3);
    let err = attention_forward(s, &qkv[1..], false).unwrap_err();
    assert!(
        matches!(
            err,
            AttentionError::Size {
                name: "qkv",
                got: 143,
                want: 144,
                ..
            }
        ),
        "{err}"
    );
    let empty = AttentionShape { heads: 0, ..s };
    assert_eq!(
        attention_forward(empty, &[], false).unwrap_err(),
        AttentionError::Empty(empty)
    );
    let (_, trace) = attention_forward(s, &qkv, false).unwrap();
    let err = attention_backward(&trace, &qkv, &[0.0; 5]).unwrap_err();
    assert!(err.to_string().contains("dy has 5 values"), "{err}");
    assert!(attention_backward(&trace, &qkv[..10], &[0.0; 48]).is_err());
}
