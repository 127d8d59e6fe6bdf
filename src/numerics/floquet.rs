//! Floquet modes of a Poincaré map: the eigendecomposition of the Jacobian `∂P/∂x` at a fixed
//! point with right and left eigenvectors (faer's dense eigensolver).
//!
//! A mode is a multiplier `μ` with a right eigenvector `v` (`J v = μ v`: the direction in
//! which a deviation is scaled by `μ` each step) and a left eigenvector `w` (`wᵀ J = μ wᵀ`:
//! the linear functional that measures how much of a deviation lies along `v`). They are
//! normalized so that `‖v‖₂ = 1` with its largest-modulus entry real and positive, and
//! `wᵀ v = 1` (the bilinear product, no conjugation), so `v wᵀ` is the spectral projector of
//! the mode. For a real multiplier both vectors are real.
//!
//! For the passive map, one multiplier is 1: its right eigenvector is the direction of the
//! gait family (the fixed points' curve) and its left eigenvector measures the motion along
//! the family; [`crate::control::lqr`] uses both for the unit multiplier's treatment.
//!
//! Every numerical failure is a [`FloquetError`]: a non-square or non-finite Jacobian, an
//! eigensolver that does not converge, a multiplier whose left and right eigenvectors are
//! (numerically) orthogonal (a defective matrix, where the modes do not exist), or an
//! eigenpair whose residual is not small.

use faer::diag::Diag;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::evd::{evd_real, evd_scratch, ComputeEigenvectors};
use faer::{Mat, Par};
use nalgebra::{Complex, DMatrix, DVector};

/// `|wᵀ v|` for unit `v` and unit `w` below this: the multiplier is treated as defective.
pub const DEFECTIVE_OVERLAP: f64 = 1e-12;

/// Largest accepted eigenpair residual `‖J v − μ v‖`, `‖wᵀ J − μ wᵀ‖ / ‖w‖`, relative to `‖J‖_F`.
pub const MAX_RELATIVE_RESIDUAL: f64 = 1e-8;

/// Why no modes were returned.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum FloquetError {
    /// The matrix is not square (or empty).
    NotSquare {
        /// Rows.
        rows: usize,
        /// Columns.
        cols: usize,
    },
    /// The matrix holds a NaN or an infinity.
    NonFinite,
    /// The eigensolver did not converge.
    NoConvergence,
    /// Left and right eigenvectors of a multiplier are orthogonal to working precision:
    /// the matrix is (numerically) defective there and the mode has no projector.
    Defective {
        /// Real part of the multiplier.
        re: f64,
        /// Imaginary part.
        im: f64,
        /// `|wᵀ v|` of the unit-norm vectors.
        overlap: f64,
    },
    /// An eigenpair does not satisfy its equation to [`MAX_RELATIVE_RESIDUAL`].
    Inaccurate {
        /// Real part of the multiplier.
        re: f64,
        /// Imaginary part.
        im: f64,
        /// The larger of the right and left relative residuals.
        residual: f64,
    },
}

impl std::fmt::Display for FloquetError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FloquetError::NotSquare { rows, cols } => {
                write!(f, "Floquet modes need a non-empty square matrix, got {rows}×{cols}")
            }
            FloquetError::NonFinite => write!(f, "Floquet modes: the matrix holds a non-finite value"),
            FloquetError::NoConvergence => write!(f, "Floquet modes: the eigensolver did not converge"),
            FloquetError::Defective { re, im, overlap } => write!(
                f,
                "Floquet modes: the multiplier {re:.6}{im:+.6}i is defective (|wᵀv| = {overlap:e})"
            ),
            FloquetError::Inaccurate { re, im, residual } => write!(
                f,
                "Floquet modes: the eigenpair of {re:.6}{im:+.6}i has relative residual {residual:e}"
            ),
        }
    }
}

impl std::error::Error for FloquetError {}

/// One Floquet mode: a multiplier with its right and left eigenvectors (module docs for the
/// normalization). Complex numbers are stored as separate real and imaginary parts.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FloquetMode {
    /// Real part of the multiplier `μ`.
    pub multiplier_re: f64,
    /// Imaginary part of `μ`.
    pub multiplier_im: f64,
    /// `|μ|`.
    pub modulus: f64,
    /// Real part of the right eigenvector `v` (`J v = μ v`, `‖v‖₂ = 1`).
    pub right_re: Vec<f64>,
    /// Imaginary part of `v`.
    pub right_im: Vec<f64>,
    /// Real part of the left eigenvector `w` (`wᵀ J = μ wᵀ`, `wᵀ v = 1`).
    pub left_re: Vec<f64>,
    /// Imaginary part of `w`.
    pub left_im: Vec<f64>,
    /// The multiplier's condition number `‖w‖₂ ‖v‖₂ / |wᵀ v|` (1 for a normal matrix).
    pub condition: f64,
}

impl FloquetMode {
    /// The multiplier `μ`.
    pub fn multiplier(&self) -> Complex<f64> {
        Complex::new(self.multiplier_re, self.multiplier_im)
    }

    /// The right eigenvector `v`.
    pub fn right(&self) -> DVector<Complex<f64>> {
        join(&self.right_re, &self.right_im)
    }

    /// The left eigenvector `w`.
    pub fn left(&self) -> DVector<Complex<f64>> {
        join(&self.left_re, &self.left_im)
    }

    /// The real parts of `v` and `w` (the vectors themselves for a real multiplier).
    pub fn real_vectors(&self) -> (DVector<f64>, DVector<f64>) {
        (
            DVector::from_column_slice(&self.right_re),
            DVector::from_column_slice(&self.left_re),
        )
    }
}

fn join(re: &[f64], im: &[f64]) -> DVector<Complex<f64>> {
    DVector::from_iterator(
        re.len(),
        re.iter().zip(im).map(|(&a, &b)| Complex::new(a, b)),
    )
}

/// The Floquet modes of `j`, largest modulus first.
pub fn floquet_modes(j: &DMatrix<f64>) -> Result<Vec<FloquetMode>, FloquetError> {
    let (n, cols) = j.shape();
    if n == 0 || cols != n {
        return Err(FloquetError::NotSquare { rows: n, cols });
    }
    if j.iter().any(|v| !v.is_finite()) {
        return Err(FloquetError::NonFinite);
    }
    let a = Mat::<f64>::from_fn(n, n, |r, c| j[(r, c)]);
    let mut s_re = Diag::<f64>::zeros(n);
    let mut s_im = Diag::<f64>::zeros(n);
    let mut u_left = Mat::<f64>::zeros(n, n);
    let mut u_right = Mat::<f64>::zeros(n, n);
    let par = Par::Seq;
    let mut buf = MemBuffer::new(evd_scratch::<f64>(
        n,
        ComputeEigenvectors::Yes,
        ComputeEigenvectors::Yes,
        par,
        Default::default(),
    ));
    evd_real(
        a.as_ref(),
        s_re.as_mut(),
        s_im.as_mut(),
        Some(u_left.as_mut()),
        Some(u_right.as_mut()),
        par,
        MemStack::new(&mut buf),
        Default::default(),
    )
    .map_err(|_| FloquetError::NoConvergence)?;
    let finite = |m: &Mat<f64>| (0..n).all(|c| (0..n).all(|r| m[(r, c)].is_finite()));
    let (s_re, s_im) = (s_re.as_ref(), s_im.as_ref());
    if !((0..n).all(|k| s_re[k].is_finite() && s_im[k].is_finite())
        && finite(&u_left)
        && finite(&u_right))
    {
        return Err(FloquetError::NoConvergence);
    }
    let scale = j.norm().max(f64::MIN_POSITIVE);
    let jc = j.map(|v| Complex::new(v, 0.0));
    let mut modes = Vec::with_capacity(n);
    let mut k = 0;
    while k < n {
        // faer packs a complex pair (μ, μ̄) as columns k (real part) and k + 1 (imaginary part),
        // with μ = s_re[k] + i s_im[k]; faer's left vector u satisfies uᴴ J = μ uᴴ, so w = ū.
        let pair = s_im[k] != 0.0 && k + 1 < n;
        let column = |u: &Mat<f64>, sign: f64| -> DVector<Complex<f64>> {
            DVector::from_fn(n, |i, _| {
                if pair {
                    Complex::new(u[(i, k)], sign * u[(i, k + 1)])
                } else {
                    Complex::new(u[(i, k)], 0.0)
                }
            })
        };
        let mu = Complex::new(s_re[k], if pair { s_im[k] } else { 0.0 });
        let v = column(&u_right, 1.0);
        let w = column(&u_left, -1.0);
        modes.push(mode(&jc, scale, mu, v, w)?);
        if pair {
            let conj = |x: &[f64]| x.iter().map(|v| -v).collect::<Vec<f64>>();
            let last = modes.last().expect("just pushed").clone();
            modes.push(FloquetMode {
                multiplier_im: -last.multiplier_im,
                right_im: conj(&last.right_im),
                left_im: conj(&last.left_im),
                ..last
            });
            k += 2;
        } else {
            k += 1;
        }
    }
    modes.sort_by(|a, b| b.modulus.total_cmp(&a.modulus));
    Ok(modes)
}

/// Normalizes one eigenpair and checks it.
fn mode(
    jc: &DMatrix<Complex<f64>>,
    scale: f64,
    mu: Complex<f64>,
    v: DVector<Complex<f64>>,
    w: DVector<Complex<f64>>,
) -> Result<FloquetMode, FloquetError> {
    let (re, im) = (mu.re, mu.im);
    let (vn, wn) = (v.norm(), w.norm());
    if !(vn > 0.0 && wn > 0.0 && vn.is_finite() && wn.is_finite()) {
        return Err(FloquetError::Defective {
            re,
            im,
            overlap: 0.0,
        });
    }
    // ‖v‖ = 1, largest entry real positive
    let big = v
        .iter()
        .copied()
        .max_by(|a, b| a.norm().total_cmp(&b.norm()))
        .expect("n ≥ 1");
    let v = v * (big.conj() / (big.norm() * vn));
    let w = w / Complex::new(wn, 0.0);
    let wv = w.transpose() * &v;
    let overlap = wv[0].norm();
    let distinct = overlap > DEFECTIVE_OVERLAP; // false for NaN
    if !distinct {
        return Err(FloquetError::Defective { re, im, overlap });
    }
    let w = w / wv[0];
    let right_res = (jc * &v - &v * mu).norm();
    let left_res = (w.transpose() * jc - w.transpose() * mu).norm() / w.norm();
    let residual = right_res.max(left_res) / scale;
    let accurate = residual <= MAX_RELATIVE_RESIDUAL; // false for NaN
    if !accurate {
        return Err(FloquetError::Inaccurate { re, im, residual });
    }
    let parts = |x: &DVector<Complex<f64>>| -> (Vec<f64>, Vec<f64>) {
        (
            x.iter().map(|c| c.re).collect(),
            x.iter().map(|c| c.im).collect(),
        )
    };
    let (right_re, right_im) = parts(&v);
    let (left_re, left_im) = parts(&w);
    Ok(FloquetMode {
        multiplier_re: re,
        multiplier_im: im,
        modulus: mu.norm(),
        right_re,
        right_im,
        left_re,
        left_im,
        condition: w.norm(),
    })
}

/// The mode whose multiplier is nearest `target` (`None` for no modes).
pub fn nearest(modes: &[FloquetMode], target: Complex<f64>) -> Option<&FloquetMode> {
    modes.iter().min_by(|a, b| {
        (a.multiplier() - target)
            .norm()
            .total_cmp(&(b.multiplier() - target).norm())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `J = V D V⁻¹` with known `V` and a block for the pair `0.3 ± 0.4i`.
    fn known() -> (DMatrix<f64>, DMatrix<f64>) {
        // columns: eigenvector of 2, of 0.5, real and imaginary parts of the pair's vector
        let v = DMatrix::from_row_slice(
            4,
            4,
            &[
                1.0, 0.0, 1.0, 0.5, //
                1.0, 1.0, 0.0, 0.0, //
                0.0, 1.0, 2.0, 1.0, //
                0.5, 0.0, 1.0, -1.0,
            ],
        );
        // real block form: with D's block [a b; −b a] on columns (x, y), J (x + i y) = (a + i b)(x + i y)
        let d = DMatrix::from_row_slice(
            4,
            4,
            &[
                2.0, 0.0, 0.0, 0.0, //
                0.0, 0.5, 0.0, 0.0, //
                0.0, 0.0, 0.3, 0.4, //
                0.0, 0.0, -0.4, 0.3,
            ],
        );
        let j = &v * d * v.clone().try_inverse().unwrap();
        (j, v)
    }

    /// `|cos|` of the angle between two complex vectors.
    fn alignment(a: &DVector<Complex<f64>>, b: &DVector<Complex<f64>>) -> f64 {
        (a.adjoint() * b)[0].norm() / (a.norm() * b.norm())
    }

    #[test]
    fn known_eigenvalues_and_eigenvectors_are_recovered() {
        let (j, v) = known();
        let modes = floquet_modes(&j).unwrap();
        let mus: Vec<Complex<f64>> = modes.iter().map(|m| m.multiplier()).collect();
        assert!((mus[0] - Complex::new(2.0, 0.0)).norm() < 1e-12, "{mus:?}");
        assert!((mus[1] - Complex::new(0.5, 0.0)).norm() < 1e-12, "{mus:?}");
        // the pair: modulus 0.5 as well; both signs of the imaginary part present
        let pair: Vec<&FloquetMode> = modes.iter().filter(|m| m.multiplier_im != 0.0).collect();
        assert_eq!(pair.len(), 2);
        for m in &pair {
            assert!(
                (m.multiplier_re - 0.3).abs() < 1e-12
                    && (m.multiplier_im.abs() - 0.4).abs() < 1e-12
            );
        }
        let col = |k: usize| v.column(k).map(|x| Complex::new(x, 0.0));
        assert!(alignment(&modes[0].right(), &col(0)) > 1.0 - 1e-12);
        // real multipliers have real vectors
        assert!(modes[0]
            .right_im
            .iter()
            .chain(&modes[0].left_im)
            .all(|x| *x == 0.0));
        let m05 = nearest(&modes, Complex::new(0.5, 0.0)).unwrap();
        assert!(alignment(&m05.right(), &col(1)) > 1.0 - 1e-12);
        // μ = 0.3 + 0.4i has the eigenvector x + i y of columns 2, 3; its conjugate the conjugate
        let plus = nearest(&modes, Complex::new(0.3, 0.4)).unwrap();
        let z = DVector::from_fn(4, |i, _| Complex::new(v[(i, 2)], v[(i, 3)]));
        assert!(alignment(&plus.right(), &z) > 1.0 - 1e-12);
        let minus = nearest(&modes, Complex::new(0.3, -0.4)).unwrap();
        assert!(alignment(&minus.right(), &z.map(|c| c.conj())) > 1.0 - 1e-12);
        // the left eigenvectors are the rows of V⁻¹ (up to scale)
        let vinv = v.clone().try_inverse().unwrap();
        let row = |k: usize| vinv.row(k).transpose().map(|x| Complex::new(x, 0.0));
        assert!(alignment(&modes[0].left(), &row(0)) > 1.0 - 1e-12);
        assert!(alignment(&m05.left(), &row(1)) > 1.0 - 1e-12);
    }

    #[test]
    fn left_and_right_eigenvectors_are_biorthonormal() {
        // a non-normal matrix with a complex pair
        let j = DMatrix::from_row_slice(
            5,
            5,
            &[
                0.9, 2.0, -0.3, 0.0, 0.1, //
                -0.7, 0.4, 1.5, 0.2, 0.0, //
                0.0, -0.2, 1.1, 3.0, -1.0, //
                0.3, 0.0, -0.8, 0.2, 0.6, //
                1.0, 0.5, 0.0, -0.4, -0.5,
            ],
        );
        let modes = floquet_modes(&j).unwrap();
        assert_eq!(modes.len(), 5);
        assert!(
            modes.iter().any(|m| m.multiplier_im != 0.0),
            "the test wants a complex pair"
        );
        let jc = j.map(|x| Complex::new(x, 0.0));
        for (a, ma) in modes.iter().enumerate() {
            let (v, w, mu) = (ma.right(), ma.left(), ma.multiplier());
            assert!((&jc * &v - &v * mu).norm() < 1e-12 * j.norm());
            assert!(
                (w.transpose() * &jc - w.transpose() * mu).norm() < 1e-12 * j.norm() * w.norm()
            );
            assert!((v.norm() - 1.0).abs() < 1e-14);
            for (b, mb) in modes.iter().enumerate() {
                let d = (mb.left().transpose() * &v)[0];
                let want = if a == b { 1.0 } else { 0.0 };
                assert!(
                    (d - Complex::new(want, 0.0)).norm() < 1e-10,
                    "w{b}ᵀ v{a} = {d}"
                );
            }
        }
        // Σ v wᵀ = I: the projectors resolve the identity
        let sum = modes
            .iter()
            .fold(DMatrix::<Complex<f64>>::zeros(5, 5), |s, m| {
                s + m.right() * m.left().transpose()
            });
        assert!((sum - DMatrix::identity(5, 5)).norm() < 1e-10);
    }

    #[test]
    fn failures_are_typed() {
        assert!(matches!(
            floquet_modes(&DMatrix::zeros(2, 3)),
            Err(FloquetError::NotSquare { rows: 2, cols: 3 })
        ));
        assert!(matches!(
            floquet_modes(&DMatrix::zeros(0, 0)),
            Err(FloquetError::NotSquare { .. })
        ));
        let mut j = DMatrix::<f64>::identity(3, 3);
        j[(1, 2)] = f64::NAN;
        assert_eq!(floquet_modes(&j), Err(FloquetError::NonFinite));
        // a Jordan block: left and right eigenvectors are orthogonal
        let jordan = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 0.0, 1.0]);
        assert!(matches!(
            floquet_modes(&jordan),
            Err(FloquetError::Defective { .. })
        ));
    }
}
