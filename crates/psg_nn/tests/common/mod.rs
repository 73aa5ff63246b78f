//! Helpers shared by the kernel tests.
#![allow(dead_code)] // each test binary includes this module and uses only part of it

/// Deterministic values in [-1, 1) (a small LCG: the test needs no rand crate).
pub fn values(n: usize, seed: u64) -> Vec<f32> {
    let mut s = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (0..n)
        .map(|_| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        })
        .collect()
}

/// The values in f64, for the reference equations.
pub fn f64s(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&x| x as f64).collect()
}

/// dW_hh = sum over steps and windows of d^T h_prev, and db_hh = sum of d (what the caller does), from
/// the time-major gate gradients `d` (T, B, G·H) and the states `h` (T+1, B, H), h_0 first.
pub fn weight_grads(h: &[f32], d: &[f32], hidden: usize, gates: usize) -> (Vec<f32>, Vec<f32>) {
    let g = gates * hidden;
    let (mut dw, mut db) = (vec![0.0; g * hidden], vec![0.0; g]);
    for (row, d_row) in d.chunks_exact(g).enumerate() {
        let hp = &h[row * hidden..(row + 1) * hidden]; // the same (step, window) of the states one step back
        for o in 0..g {
            db[o] += d_row[o];
            for k in 0..hidden {
                dw[o * hidden + k] += d_row[o] * hp[k];
            }
        }
    }
    (dw, db)
}

/// The largest |a - b| of two equally long sequences.
pub fn worst_difference(a: &[f32], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (*x as f64 - y).abs())
        .fold(0.0, f64::max)
}

/// Every value of `got` (the kernel's gradients of gi, W_hh and b_hh) against central differences of
/// `loss` at `base`, to 1e-4.
pub fn check_against_finite_differences(
    got: [&[f32]; 3],
    base: [Vec<f64>; 3],
    loss: impl Fn(&[Vec<f64>; 3]) -> f64,
) {
    for (which, g) in got.iter().enumerate() {
        assert_eq!(g.len(), base[which].len());
        for k in 0..g.len() {
            let eps = 1e-6;
            let (mut plus, mut minus) = (base.clone(), base.clone());
            plus[which][k] += eps;
            minus[which][k] -= eps;
            let numeric = (loss(&plus) - loss(&minus)) / (2.0 * eps);
            assert!(
                (g[k] as f64 - numeric).abs() < 1e-4,
                "input {which} index {k}: fused {} numeric {numeric}",
                g[k]
            );
        }
    }
}
