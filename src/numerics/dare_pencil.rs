//! An independent DARE solver: the stable deflating subspace of the symplectic pencil, from
//! faer's generalized eigendecomposition. It exists to check [`crate::numerics::dare`]'s doubling
//! solver by a different method (the tests compare the two), not to replace it.
//!
//! For `x_{k+1} = A x_k + B u_k` with weights `Q`, `R` and `G = B R⁻¹ Bᵀ`, the pencil
//!
//! ```text
//! L − λ M,   L = [ A  0 ]    M = [ I  G  ]
//!                [ −Q I ]        [ 0  Aᵀ ]
//! ```
//!
//! has its `2n` eigenvalues in reciprocal pairs `(λ, 1/λ)`. If `[X₁; X₂]` spans the
//! deflating subspace of the `n` eigenvalues inside the unit circle, `P = X₂ X₁⁻¹` is the
//! stabilizing solution of the DARE (the first block row gives `(I + G P)⁻¹ A = X₁ Λ X₁⁻¹`,
//! the closed loop `A − B K`; the second is the DARE itself).
//!
//! The textbook method (Pappas, Laub and Sandell, 1980; Van Dooren, 1981) takes that
//! subspace from an *ordered* QZ decomposition. faer 0.24 computes the QZ decomposition
//! inside its generalized eigensolver but exposes no reordering of it (its Schur routines
//! are hidden from its public API), so here the subspace is spanned by the generalized
//! eigenvectors of the stable eigenvalues instead. That is exact for a diagonalizable pencil
//! and loses accuracy as the stable eigenvalues approach a defective one; the returned
//! [`PencilSolution::residual`] says how well the result satisfies the DARE.

use crate::numerics::dare::{check_inputs, eigenvalues, residual_matrix, DareError};
use faer::linalg::solvers::GeneralizedEigen;
use faer::Mat;
use nalgebra::{Complex, DMatrix};

/// Largest accepted `‖Im P‖_F / ‖P‖_F` (the stable subspace of a real pencil gives a real `P`).
pub const MAX_IMAGINARY: f64 = 1e-8;

/// Why the pencil gave no solution.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum PencilError {
    /// The inputs are invalid (the same checks as the doubling solver's).
    Input {
        /// What is wrong.
        error: DareError,
    },
    /// The generalized eigensolver did not converge.
    NoConvergence,
    /// Not exactly `n` eigenvalues inside the unit circle (some on it): no stabilizing solution.
    NoSplitting {
        /// Eigenvalues found inside.
        stable: usize,
        /// The state dimension.
        n: usize,
    },
    /// `X₁` is singular: the stable subspace is not a graph over the state.
    SingularBasis,
    /// `P = X₂ X₁⁻¹` has a significant imaginary part.
    NotReal {
        /// `‖Im P‖_F / ‖P‖_F`.
        imaginary: f64,
    },
    /// `A − B K` is not stable with the `P` found.
    ClosedLoopUnstable {
        /// Its spectral radius.
        spectral_radius: f64,
    },
}

impl std::fmt::Display for PencilError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PencilError::Input { error } => write!(f, "{error}"),
            PencilError::NoConvergence => {
                write!(
                    f,
                    "DARE pencil: the generalized eigensolver did not converge"
                )
            }
            PencilError::NoSplitting { stable, n } => write!(
                f,
                "DARE pencil: {stable} eigenvalues inside the unit circle, {n} needed"
            ),
            PencilError::SingularBasis => write!(f, "DARE pencil: X₁ is singular"),
            PencilError::NotReal { imaginary } => {
                write!(
                    f,
                    "DARE pencil: P has relative imaginary part {imaginary:e}"
                )
            }
            PencilError::ClosedLoopUnstable { spectral_radius } => write!(
                f,
                "DARE pencil: A − BK has spectral radius {spectral_radius:.6}"
            ),
        }
    }
}

impl std::error::Error for PencilError {}

/// The stabilizing solution from the pencil.
#[derive(Clone, Debug, PartialEq)]
pub struct PencilSolution {
    /// `P`, symmetrized.
    pub p: DMatrix<f64>,
    /// `K = (R + Bᵀ P B)⁻¹ Bᵀ P A`.
    pub k: DMatrix<f64>,
    /// Spectral radius of `A − B K`.
    pub closed_loop_spectral_radius: f64,
    /// `‖DARE residual‖_F / ‖P‖_F`.
    pub residual: f64,
    /// `‖Im X₂ X₁⁻¹‖_F / ‖P‖_F` before it was dropped.
    pub imaginary: f64,
}

/// Solves the DARE from the symplectic pencil's stable generalized eigenvectors (module docs).
pub fn solve_dare_pencil(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<PencilSolution, PencilError> {
    check_inputs(a, b, q, r).map_err(|error| PencilError::Input { error })?;
    let n = a.nrows();
    let g = b * r
        .clone()
        .cholesky()
        .ok_or(PencilError::Input {
            error: DareError::RNotPositiveDefinite,
        })?
        .solve(&b.transpose());
    let l = Mat::<f64>::from_fn(2 * n, 2 * n, |i, j| match (i < n, j < n) {
        (true, true) => a[(i, j)],
        (true, false) => 0.0,
        (false, true) => -q[(i - n, j)],
        (false, false) => f64::from(u8::from(i == j)),
    });
    let m = Mat::<f64>::from_fn(2 * n, 2 * n, |i, j| match (i < n, j < n) {
        (true, true) => f64::from(u8::from(i == j)),
        (true, false) => g[(i, j - n)],
        (false, true) => 0.0,
        (false, false) => a[(j - n, i - n)],
    });
    let eig = GeneralizedEigen::new_from_real(l.as_ref(), m.as_ref())
        .map_err(|_| PencilError::NoConvergence)?;
    let (alpha, beta, u) = (eig.S_a(), eig.S_b(), eig.U());
    let stable: Vec<usize> = (0..2 * n)
        .filter(|&k| {
            let (al, be) = (alpha[k], beta[k]);
            al.norm().is_finite() && be.norm().is_finite() && al.norm() < be.norm()
        })
        .collect();
    if stable.len() != n {
        return Err(PencilError::NoSplitting {
            stable: stable.len(),
            n,
        });
    }
    let x1 = DMatrix::from_fn(n, n, |i, j| u[(i, stable[j])]);
    let x2 = DMatrix::from_fn(n, n, |i, j| u[(n + i, stable[j])]);
    // P X₁ = X₂  ⇔  X₁ᵀ Pᵀ = X₂ᵀ
    let pt: DMatrix<Complex<f64>> = x1
        .transpose()
        .lu()
        .solve(&x2.transpose())
        .ok_or(PencilError::SingularBasis)?;
    if pt.iter().any(|c| !(c.re.is_finite() && c.im.is_finite())) {
        return Err(PencilError::SingularBasis);
    }
    let pc = pt.transpose();
    let re = pc.map(|c| c.re);
    let scale = re.norm().max(f64::MIN_POSITIVE);
    let imaginary = pc.map(|c| c.im).norm() / scale;
    let real_enough = imaginary <= MAX_IMAGINARY; // false for NaN
    if !real_enough {
        return Err(PencilError::NotReal { imaginary });
    }
    let p = (&re + re.transpose()) * 0.5;
    let s = r + b.transpose() * &p * b;
    let k = s
        .lu()
        .solve(&(b.transpose() * &p * a))
        .ok_or(PencilError::SingularBasis)?;
    let rho = eigenvalues(&(a - b * &k))
        .first()
        .map_or(0.0, |(re, im)| re.hypot(*im));
    let stable = rho < 1.0; // false for NaN
    if !stable {
        return Err(PencilError::ClosedLoopUnstable {
            spectral_radius: rho,
        });
    }
    let res = residual_matrix(a, b, q, r, &p).ok_or(PencilError::SingularBasis)?;
    Ok(PencilSolution {
        residual: res.norm() / p.norm().max(f64::MIN_POSITIVE),
        p,
        k,
        closed_loop_spectral_radius: rho,
        imaginary,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::numerics::dare::solve_dare;
    use rand::{Rng, SeedableRng};

    fn rel(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
        (a - b).norm() / b.norm().max(f64::MIN_POSITIVE)
    }

    #[test]
    fn scalar_case_matches_the_closed_form() {
        // a = 2, b = 1, q = 1, r = 1: p² − 4p − 1 = 0 ⇒ p = 2 + √5
        let one = DMatrix::from_element(1, 1, 1.0);
        let s = solve_dare_pencil(&DMatrix::from_element(1, 1, 2.0), &one, &one, &one).unwrap();
        assert!((s.p[(0, 0)] - (2.0 + 5f64.sqrt())).abs() < 1e-12, "{}", s.p);
    }

    #[test]
    fn agrees_with_the_doubling_solver_on_random_stabilizable_pairs() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(12);
        let mut checked = 0;
        for trial in 0..40 {
            let n = rng.gen_range(2..=6);
            let m = rng.gen_range(1..=3.min(n));
            let mut u = |r: usize, c: usize, s: f64| {
                DMatrix::from_fn(r, c, |_, _| s * rng.gen_range(-1.0..1.0))
            };
            // unstable open loops (spectral radius up to ~2), generic B: stabilizable
            let a = u(n, n, 1.2);
            let b = u(n, m, 1.0);
            let c = u(n, n, 1.0);
            let d = u(m, m, 1.0);
            let q = c.transpose() * &c + DMatrix::identity(n, n) * 0.1;
            let r = d.transpose() * &d + DMatrix::identity(m, m) * 0.5;
            let sda = solve_dare(&a, &b, &q, &r).unwrap();
            let pen = solve_dare_pencil(&a, &b, &q, &r).unwrap();
            let d_p = rel(&pen.p, &sda.p);
            assert!(d_p < 1e-9, "trial {trial}: ‖ΔP‖/‖P‖ = {d_p:e}");
            assert!(rel(&pen.k, &sda.k) < 1e-8, "trial {trial}");
            assert!(pen.residual < 1e-11, "trial {trial}: {:e}", pen.residual);
            assert!(sda.residual < 1e-11, "trial {trial}: {:e}", sda.residual);
            assert!(pen.closed_loop_spectral_radius < 1.0);
            checked += usize::from(crate::numerics::dare::spectral_radius(&a) > 1.0);
        }
        assert!(
            checked >= 10,
            "only {checked} unstable open loops among the trials"
        );
    }

    #[test]
    fn failures_are_typed() {
        // the unit mode cannot be moved: eigenvalues on the unit circle, no splitting
        let a = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 0.5]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let q = DMatrix::<f64>::identity(2, 2);
        let r = DMatrix::<f64>::identity(1, 1);
        let got = solve_dare_pencil(&a, &b, &q, &r);
        assert!(
            matches!(
                got,
                Err(PencilError::NoSplitting { .. }
                    | PencilError::SingularBasis
                    | PencilError::NotReal { .. }
                    | PencilError::ClosedLoopUnstable { .. })
            ),
            "{got:?}"
        );
        assert!(matches!(
            solve_dare_pencil(&a, &b, &q, &(-&r)),
            Err(PencilError::Input {
                error: DareError::RNotPositiveDefinite
            })
        ));
    }
}
