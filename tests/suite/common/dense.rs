//! Dense helpers shared by the physics tests that check generated quantities against their
//! own computations (independent of stride's solvers), and the list of every phase.

use stride::model::registry::{ModelEntry, PhaseEntry};
use stride::models::MODELS;

/// A dense matrix, row by row.
pub type Mat = Vec<Vec<f64>>;

/// Solves `m x = b` by Gaussian elimination with partial pivoting.
pub fn solve(m: &Mat, b: &[f64]) -> Vec<f64> {
    let n = b.len();
    let mut a: Mat = m
        .iter()
        .zip(b)
        .map(|(r, v)| r.iter().copied().chain([*v]).collect())
        .collect();
    for c in 0..n {
        let p = (c..n)
            .max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))
            .unwrap();
        a.swap(c, p);
        for r in 0..n {
            if r != c {
                let f = a[r][c] / a[c][c];
                for k in c..=n {
                    a[r][k] -= f * a[c][k];
                }
            }
        }
    }
    (0..n).map(|i| a[i][n] / a[i][i]).collect()
}

/// Every phase of every generated model.
pub fn all_phases() -> Vec<(&'static ModelEntry, &'static PhaseEntry)> {
    MODELS
        .iter()
        .flat_map(|m| m.phases.iter().map(move |p| (m, p)))
        .collect()
}
