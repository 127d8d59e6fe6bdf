//! The discrete algebraic Riccati equation (DARE) and the discrete LQR gain, on nalgebra
//! `DMatrix` (paper section 4.2: the event-based LQR of Dadashzadeh et al., reference \[4\],
//! needs `K` from the DARE; neither nalgebra nor our dependencies provide a solver).
//!
//! For `x_{k+1} = A x_k + B u_k` and the cost `Σ x_kᵀ Q x_k + u_kᵀ R u_k`, the stabilizing
//! solution `P = Pᵀ ⪰ 0` of
//!
//! ```text
//! P = Aᵀ P A − Aᵀ P B (R + Bᵀ P B)⁻¹ Bᵀ P A + Q
//! ```
//!
//! gives the optimal feedback `u = −K x`, `K = (R + Bᵀ P B)⁻¹ Bᵀ P A`, with every eigenvalue
//! of `A − B K` inside the unit circle.
//!
//! Method: the structure-preserving doubling algorithm (SDA) of Chu, Fan, Lin and Wang
//! (2004/2005): with `A₀ = A`, `G₀ = B R⁻¹ Bᵀ`, `H₀ = Q` and `W_k = I + G_k H_k`,
//!
//! ```text
//! A_{k+1} = A_k W_k⁻¹ A_k,   G_{k+1} = G_k + A_k W_k⁻¹ G_k A_kᵀ,   H_{k+1} = H_k + A_kᵀ H_k W_k⁻¹ A_k,
//! ```
//!
//! `H_k → P` quadratically (the error falls like `ρ(A − BK)^{2^{k+1}}`). Before iterating, the
//! inputs are checked (dimensions, finiteness, `R ≻ 0`, `Q = Qᵀ ⪰ 0`) and `(A, B)` is tested for
//! stabilizability (PBH: `[A − λI, B]` has full row rank for every eigenvalue `|λ| ≥ 1`).
//! After it, the answer is verified: a finite `P`, the closed loop's spectral radius below 1.
//! Every failure is a [`DareError`] value.
//!
//! The doubling iteration converges to the stabilizing solution when `(A, B)` is stabilizable
//! and `(A, Q)` is detectable (e.g. `Q ≻ 0`). Without detectability it may converge to another
//! solution (for `Q = 0` and an unstable `A`: `P = 0`); the closed-loop check then reports
//! [`DareError::ClosedLoopUnstable`] rather than returning a gain that does not stabilize.

use nalgebra::{Complex, DMatrix};

/// Why no stabilizing solution was returned.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum DareError {
    /// The matrices do not fit together (`A` n×n, `B` n×m, `Q` n×n, `R` m×m, n, m ≥ 1).
    Dimensions {
        /// What is wrong.
        message: String,
    },
    /// An input holds a NaN or an infinity.
    NonFiniteInput {
        /// Which matrix.
        matrix: &'static str,
    },
    /// `R` is not symmetric positive definite.
    RNotPositiveDefinite,
    /// `Q` is not symmetric positive semidefinite.
    QNotPositiveSemidefinite {
        /// Smallest eigenvalue of the symmetric part.
        min_eigenvalue: f64,
    },
    /// An eigenvalue of `A` on or outside the unit circle that `B` cannot move:
    /// no feedback stabilizes the pair.
    NotStabilizable {
        /// Real part of the eigenvalue.
        re: f64,
        /// Imaginary part.
        im: f64,
        /// Its smallest PBH singular value, relative to `‖[A, B]‖`.
        margin: f64,
    },
    /// The doubling iteration hit a singular `I + G H` or produced a non-finite value.
    Breakdown {
        /// Iteration number.
        iteration: usize,
    },
    /// The doubling iteration did not settle.
    NoConvergence {
        /// Iterations used.
        iterations: usize,
        /// Last relative change of `H`.
        change: f64,
    },
    /// A solution was found but `A − B K` is not stable (e.g. `(A, Q)` not detectable).
    ClosedLoopUnstable {
        /// Spectral radius of `A − B K`.
        spectral_radius: f64,
    },
}

impl std::fmt::Display for DareError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DareError::Dimensions { message } => write!(f, "DARE: {message}"),
            DareError::NonFiniteInput { matrix } => write!(f, "DARE: {matrix} holds a non-finite value"),
            DareError::RNotPositiveDefinite => write!(f, "DARE: R must be symmetric positive definite"),
            DareError::QNotPositiveSemidefinite { min_eigenvalue } => {
                write!(f, "DARE: Q must be symmetric positive semidefinite (smallest eigenvalue {min_eigenvalue:e})")
            }
            DareError::NotStabilizable { re, im, margin } => write!(
                f,
                "DARE: (A, B) is not stabilizable: the eigenvalue {re:.6}{im:+.6}i (|λ| = {:.6}) cannot be moved by B (PBH margin {margin:e})",
                re.hypot(*im)
            ),
            DareError::Breakdown { iteration } => write!(f, "DARE: the doubling iteration broke down at iteration {iteration}"),
            DareError::NoConvergence { iterations, change } => {
                write!(f, "DARE: no convergence after {iterations} doubling iterations (last relative change {change:e})")
            }
            DareError::ClosedLoopUnstable { spectral_radius } => {
                write!(f, "DARE: the solution does not stabilize A − BK (spectral radius {spectral_radius:.6})")
            }
        }
    }
}

impl std::error::Error for DareError {}

/// Solver settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DareOptions {
    /// Stop when `‖H_{k+1} − H_k‖_F ≤ tol ‖H_{k+1}‖_F`.
    pub tol: f64,
    /// Largest number of doubling iterations (each squares the convergence factor).
    pub max_iterations: usize,
    /// PBH test: a mode counts as uncontrollable when the smallest singular value of
    /// `[A − λI, B]` is below this fraction of `‖[A, B]‖_F`.
    pub stabilizability_tol: f64,
    /// Eigenvalues with `|λ| ≥ 1 − unit_margin` are PBH-tested.
    pub unit_margin: f64,
}

impl Default for DareOptions {
    /// tol 1e-14, 80 iterations, PBH tolerance 1e-10, modes with |λ| ≥ 1 − 1e-9 tested.
    fn default() -> DareOptions {
        DareOptions {
            tol: 1e-14,
            max_iterations: 80,
            stabilizability_tol: 1e-10,
            unit_margin: 1e-9,
        }
    }
}

/// The stabilizing solution and its gain.
#[derive(Clone, Debug, PartialEq)]
pub struct DareSolution {
    /// `P`, symmetric positive semidefinite.
    pub p: DMatrix<f64>,
    /// `K = (R + Bᵀ P B)⁻¹ Bᵀ P A`.
    pub k: DMatrix<f64>,
    /// Eigenvalues of `A − B K` (re, im), largest modulus first.
    pub closed_loop_eigenvalues: Vec<(f64, f64)>,
    /// Their largest modulus (< 1).
    pub closed_loop_spectral_radius: f64,
    /// `‖DARE residual‖_F / ‖P‖_F`.
    pub residual: f64,
    /// Doubling iterations used.
    pub iterations: usize,
}

/// Eigenvalues of a square matrix (re, im), largest modulus first.
pub fn eigenvalues(m: &DMatrix<f64>) -> Vec<(f64, f64)> {
    let mut ev: Vec<(f64, f64)> = m
        .clone()
        .complex_eigenvalues()
        .iter()
        .map(|c| (c.re, c.im))
        .collect();
    ev.sort_by(|a, b| b.0.hypot(b.1).total_cmp(&a.0.hypot(a.1)));
    ev
}

/// Largest eigenvalue modulus.
pub fn spectral_radius(m: &DMatrix<f64>) -> f64 {
    eigenvalues(m).first().map_or(0.0, |(re, im)| re.hypot(*im))
}

/// The PBH margin of an eigenvalue `λ` of `A`: the smallest singular value of `[A − λI, B]`
/// divided by `‖[A, B]‖_F`. Zero means the mode cannot be moved by the inputs.
pub fn pbh_margin(a: &DMatrix<f64>, b: &DMatrix<f64>, lambda: (f64, f64)) -> f64 {
    let n = a.nrows();
    let m = b.ncols();
    let lam = Complex::new(lambda.0, lambda.1);
    let mut c = DMatrix::<Complex<f64>>::zeros(n, n + m);
    for i in 0..n {
        for j in 0..n {
            c[(i, j)] =
                Complex::new(a[(i, j)], 0.0) - if i == j { lam } else { Complex::new(0.0, 0.0) };
        }
        for j in 0..m {
            c[(i, n + j)] = Complex::new(b[(i, j)], 0.0);
        }
    }
    let scale = (a.norm_squared() + b.norm_squared())
        .sqrt()
        .max(f64::MIN_POSITIVE);
    let sv = c.svd(false, false).singular_values;
    sv.iter().copied().fold(f64::INFINITY, f64::min) / scale
}

/// The residual matrix `Aᵀ P A − P − Aᵀ P B (R + Bᵀ P B)⁻¹ Bᵀ P A + Q` (`None` if `R + BᵀPB` is singular).
pub fn residual_matrix(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> Option<DMatrix<f64>> {
    let s = r + b.transpose() * p * b;
    let bpa = b.transpose() * p * a;
    let k = s.lu().solve(&bpa)?;
    Some(a.transpose() * p * a - p - bpa.transpose() * k + q)
}

fn symmetrize(m: &mut DMatrix<f64>) {
    let t = (&*m + m.transpose()) * 0.5;
    *m = t;
}

pub(crate) fn check_inputs(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<(), DareError> {
    let (n, m) = (a.nrows(), b.ncols());
    let dim = |message: String| Err(DareError::Dimensions { message });
    if n == 0 || m == 0 {
        return dim(format!(
            "need n, m ≥ 1, got A {}×{}, B {}×{}",
            a.nrows(),
            a.ncols(),
            b.nrows(),
            b.ncols()
        ));
    }
    if a.ncols() != n {
        return dim(format!("A must be square, got {}×{}", a.nrows(), a.ncols()));
    }
    if b.nrows() != n {
        return dim(format!("B must have {n} rows, got {}", b.nrows()));
    }
    if q.shape() != (n, n) {
        return dim(format!(
            "Q must be {n}×{n}, got {}×{}",
            q.nrows(),
            q.ncols()
        ));
    }
    if r.shape() != (m, m) {
        return dim(format!(
            "R must be {m}×{m}, got {}×{}",
            r.nrows(),
            r.ncols()
        ));
    }
    for (name, mat) in [("A", a), ("B", b), ("Q", q), ("R", r)] {
        if mat.iter().any(|v| !v.is_finite()) {
            return Err(DareError::NonFiniteInput { matrix: name });
        }
    }
    let sym_err =
        |x: &DMatrix<f64>| (x - x.transpose()).norm() > 1e-12 * x.norm().max(f64::MIN_POSITIVE);
    if sym_err(r) || r.clone().cholesky().is_none() {
        return Err(DareError::RNotPositiveDefinite);
    }
    let qs = (q + q.transpose()) * 0.5;
    let min_eig = qs
        .clone()
        .symmetric_eigenvalues()
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    if sym_err(q) || min_eig < -1e-12 * q.norm().max(1.0) {
        return Err(DareError::QNotPositiveSemidefinite {
            min_eigenvalue: min_eig,
        });
    }
    Ok(())
}

/// Solves the DARE with the default options.
pub fn solve_dare(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<DareSolution, DareError> {
    solve_dare_with(a, b, q, r, &DareOptions::default())
}

/// Solves the DARE for its stabilizing solution by the doubling algorithm (module docs).
pub fn solve_dare_with(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    opts: &DareOptions,
) -> Result<DareSolution, DareError> {
    check_inputs(a, b, q, r)?;
    let n = a.nrows();
    // stabilizability: every mode on or outside the unit circle must be reachable from B
    for (re, im) in eigenvalues(a) {
        if re.hypot(im) >= 1.0 - opts.unit_margin {
            let margin = pbh_margin(a, b, (re, im));
            if !(margin > opts.stabilizability_tol) {
                return Err(DareError::NotStabilizable { re, im, margin });
            }
        }
    }
    let rinv_bt = r.clone().cholesky().expect("checked").solve(&b.transpose());
    let mut ak = a.clone();
    let mut gk = b * rinv_bt;
    symmetrize(&mut gk);
    let mut hk = (q + q.transpose()) * 0.5;
    let id = DMatrix::<f64>::identity(n, n);
    let mut iterations = 0;
    let mut change = f64::INFINITY;
    while iterations < opts.max_iterations {
        iterations += 1;
        let w = &id + &gk * &hk;
        let lu = w.lu();
        let (Some(x1), Some(x2)) = (lu.solve(&ak), lu.solve(&gk)) else {
            return Err(DareError::Breakdown {
                iteration: iterations,
            });
        };
        let a_next = &ak * &x1;
        let mut g_next = &gk + &ak * x2 * ak.transpose();
        let mut h_next = &hk + ak.transpose() * &hk * &x1;
        symmetrize(&mut g_next);
        symmetrize(&mut h_next);
        if a_next
            .iter()
            .chain(g_next.iter())
            .chain(h_next.iter())
            .any(|v| !v.is_finite())
        {
            return Err(DareError::Breakdown {
                iteration: iterations,
            });
        }
        let hn = h_next.norm();
        change = (&h_next - &hk).norm() / hn.max(f64::MIN_POSITIVE);
        ak = a_next;
        gk = g_next;
        hk = h_next;
        if change <= opts.tol || hn == 0.0 {
            break;
        }
    }
    if !(change <= opts.tol || hk.norm() == 0.0) {
        return Err(DareError::NoConvergence { iterations, change });
    }
    let p = hk;
    let s = r + b.transpose() * &p * b;
    let k = s
        .lu()
        .solve(&(b.transpose() * &p * a))
        .ok_or(DareError::Breakdown {
            iteration: iterations,
        })?;
    if k.iter().any(|v| !v.is_finite()) {
        return Err(DareError::Breakdown {
            iteration: iterations,
        });
    }
    let closed = a - b * &k;
    let closed_loop_eigenvalues = eigenvalues(&closed);
    let rho = closed_loop_eigenvalues
        .first()
        .map_or(0.0, |(re, im)| re.hypot(*im));
    if !(rho < 1.0) {
        return Err(DareError::ClosedLoopUnstable {
            spectral_radius: rho,
        });
    }
    let res = residual_matrix(a, b, q, r, &p).ok_or(DareError::Breakdown {
        iteration: iterations,
    })?;
    let residual = res.norm() / p.norm().max(f64::MIN_POSITIVE);
    Ok(DareSolution {
        p,
        k,
        closed_loop_eigenvalues,
        closed_loop_spectral_radius: rho,
        residual,
        iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stable_system_with_zero_q_has_zero_solution() {
        let a = DMatrix::from_row_slice(2, 2, &[0.5, 0.1, 0.0, 0.3]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let s = solve_dare(&a, &b, &DMatrix::zeros(2, 2), &DMatrix::identity(1, 1)).unwrap();
        assert!(s.p.norm() < 1e-14 && s.k.norm() < 1e-14);
        assert!((s.closed_loop_spectral_radius - 0.5).abs() < 1e-12);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let a = DMatrix::<f64>::identity(2, 2);
        let b = DMatrix::from_row_slice(2, 1, &[1.0, 1.0]);
        let q = DMatrix::<f64>::identity(2, 2);
        assert!(matches!(
            solve_dare(&a, &b, &q, &DMatrix::from_element(1, 1, -1.0)),
            Err(DareError::RNotPositiveDefinite)
        ));
        assert!(matches!(
            solve_dare(&a, &b, &(-&q), &DMatrix::identity(1, 1)),
            Err(DareError::QNotPositiveSemidefinite { .. })
        ));
        assert!(matches!(
            solve_dare(&a, &b, &DMatrix::identity(3, 3), &DMatrix::identity(1, 1)),
            Err(DareError::Dimensions { .. })
        ));
        let mut an = a.clone();
        an[(0, 1)] = f64::NAN;
        assert!(matches!(
            solve_dare(&an, &b, &q, &DMatrix::identity(1, 1)),
            Err(DareError::NonFiniteInput { matrix: "A" })
        ));
    }
}
