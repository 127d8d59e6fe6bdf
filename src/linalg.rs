//! Small fixed-size linear solves for the hot path (no allocation, any size).
//!
//! nalgebra's decompositions need dimension bounds that generic `const N` code
//! cannot state, so the generic runtime uses these instead.

use nalgebra::{SMatrix, SVector};

/// Solves `a x = b` by Gaussian elimination with partial pivoting.
/// Returns `None` if `a` is singular to working precision or the result is not finite.
pub fn solve<const N: usize>(a: SMatrix<f64, N, N>, b: SVector<f64, N>) -> Option<SVector<f64, N>> {
    if N == 3 {
        return solve3(&a, &b);
    }
    // row-major copies: the elimination below then works on plain arrays
    let mut m = [[0.0f64; N]; N];
    let mut r = [0.0f64; N];
    let mut scale = 0.0f64;
    for i in 0..N {
        for j in 0..N {
            m[i][j] = a[(i, j)];
            scale = scale.max(m[i][j].abs());
        }
        r[i] = b[i];
    }
    if !(scale > 0.0) || !scale.is_finite() {
        return None;
    }
    for col in 0..N {
        let mut piv = col;
        for row in col + 1..N {
            if m[row][col].abs() > m[piv][col].abs() {
                piv = row;
            }
        }
        if !(m[piv][col].abs() > 1e-14 * scale) {
            return None;
        }
        m.swap(piv, col);
        r.swap(piv, col);
        let inv = 1.0 / m[col][col];
        for row in col + 1..N {
            let f = m[row][col] * inv;
            for c in col..N {
                m[row][c] -= f * m[col][c];
            }
            r[row] -= f * r[col];
        }
    }
    let mut x = SVector::<f64, N>::zeros();
    for i in (0..N).rev() {
        let mut s = r[i];
        for c in i + 1..N {
            s -= m[i][c] * x[c];
        }
        x[i] = s / m[i][i];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_and_detects_singular() {
        let a = SMatrix::<f64, 3, 3>::new(0.0, 2.0, 1.0, 1.0, 1.0, 0.0, 3.0, 0.0, 1.0);
        let x = SVector::<f64, 3>::new(1.0, -2.0, 0.5);
        let got = solve(a, a * x).unwrap();
        assert!((got - x).norm() < 1e-14);
        let s = SMatrix::<f64, 2, 2>::new(1.0, 2.0, 2.0, 4.0);
        assert!(solve(s, SVector::<f64, 2>::new(1.0, 1.0)).is_none());
        let s3 = SMatrix::<f64, 3, 3>::new(1.0, 2.0, 3.0, 2.0, 4.0, 6.0, 0.0, 1.0, 1.0);
        assert!(solve(s3, SVector::<f64, 3>::new(1.0, 1.0, 1.0)).is_none());
        // 4 × 4 goes through the pivoted elimination
        let a4 = SMatrix::<f64, 4, 4>::from_fn(|i, j| {
            if i == j {
                4.0
            } else {
                (i + 2 * j) as f64 * 0.1
            }
        });
        let x4 = SVector::<f64, 4>::new(1.0, -1.0, 0.5, 2.0);
        assert!((solve(a4, a4 * x4).unwrap() - x4).norm() < 1e-13);
    }
}

/// Cramer's rule for 3 × 3 (the impact map's hot path), with the same relative singularity test.
fn solve3<const N: usize>(a: &SMatrix<f64, N, N>, b: &SVector<f64, N>) -> Option<SVector<f64, N>> {
    let m = |i: usize, j: usize| a[(i, j)];
    let c00 = m(1, 1) * m(2, 2) - m(1, 2) * m(2, 1);
    let c01 = m(1, 2) * m(2, 0) - m(1, 0) * m(2, 2);
    let c02 = m(1, 0) * m(2, 1) - m(1, 1) * m(2, 0);
    let det = m(0, 0) * c00 + m(0, 1) * c01 + m(0, 2) * c02;
    let row = |i: usize| (m(i, 0).powi(2) + m(i, 1).powi(2) + m(i, 2).powi(2)).sqrt();
    let scale = row(0) * row(1) * row(2);
    if !(det.abs() > 1e-13 * scale) || !scale.is_finite() {
        return None;
    }
    let inv = 1.0 / det;
    let (b0, b1, b2) = (b[0], b[1], b[2]);
    let mut x = SVector::<f64, N>::zeros();
    x[0] = inv
        * (c00 * b0
            + (m(0, 2) * m(2, 1) - m(0, 1) * m(2, 2)) * b1
            + (m(0, 1) * m(1, 2) - m(0, 2) * m(1, 1)) * b2);
    x[1] = inv
        * (c01 * b0
            + (m(0, 0) * m(2, 2) - m(0, 2) * m(2, 0)) * b1
            + (m(0, 2) * m(1, 0) - m(0, 0) * m(1, 2)) * b2);
    x[2] = inv
        * (c02 * b0
            + (m(0, 1) * m(2, 0) - m(0, 0) * m(2, 1)) * b1
            + (m(0, 0) * m(1, 1) - m(0, 1) * m(1, 0)) * b2);
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Solves `a x = b` for a symmetric positive definite `a` by Cholesky factorization
/// (the mass matrix in the hot path). Returns `None` if `a` is not positive definite.
pub fn solve_spd<const N: usize>(
    a: &SMatrix<f64, N, N>,
    b: &SVector<f64, N>,
) -> Option<SVector<f64, N>> {
    if N == 3 {
        return solve_spd3(a, b);
    }
    let mut l = [[0.0f64; N]; N];
    for i in 0..N {
        for j in 0..=i {
            let mut s = a[(i, j)];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            if i == j {
                if !(s > 0.0) {
                    return None;
                }
                l[i][i] = s.sqrt();
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    let mut y = [0.0f64; N];
    for i in 0..N {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i][k] * y[k];
        }
        y[i] = s / l[i][i];
    }
    let mut x = SVector::<f64, N>::zeros();
    for i in (0..N).rev() {
        let mut s = y[i];
        for k in i + 1..N {
            s -= l[k][i] * x[k];
        }
        x[i] = s / l[i][i];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Unrolled LDLᵀ for 3 × 3 (the stance mass matrix in the hot path): the Cholesky
/// factorization without its square roots, three reciprocals instead of three roots and
/// nine divisions. `a` is positive definite exactly when every pivot `d_i` is positive.
#[inline]
fn solve_spd3<const N: usize>(
    a: &SMatrix<f64, N, N>,
    b: &SVector<f64, N>,
) -> Option<SVector<f64, N>> {
    let (a00, a10, a11, a20, a21, a22) = (
        a[(0, 0)],
        a[(1, 0)],
        a[(1, 1)],
        a[(2, 0)],
        a[(2, 1)],
        a[(2, 2)],
    );
    let d0 = a00;
    if !(d0 > 0.0) {
        return None;
    }
    let i0 = 1.0 / d0;
    let l10 = a10 * i0;
    let l20 = a20 * i0;
    let d1 = a11 - l10 * a10;
    if !(d1 > 0.0) {
        return None;
    }
    let i1 = 1.0 / d1;
    let e21 = a21 - l20 * a10;
    let l21 = e21 * i1;
    let d2 = a22 - l20 * a20 - l21 * e21;
    if !(d2 > 0.0) {
        return None;
    }
    let i2 = 1.0 / d2;
    // L z = b, then Lᵀ x = D⁻¹ z
    let z1 = b[1] - l10 * b[0];
    let z2 = b[2] - l20 * b[0] - l21 * z1;
    let mut x = SVector::<f64, N>::zeros();
    x[2] = z2 * i2;
    x[1] = z1 * i1 - l21 * x[2];
    x[0] = b[0] * i0 - l10 * x[1] - l20 * x[2];
    x.iter().all(|v| v.is_finite()).then_some(x)
}

#[cfg(test)]
mod spd_tests {
    use super::*;

    #[test]
    fn cholesky_solves_spd_and_refuses_indefinite() {
        let a = SMatrix::<f64, 3, 3>::new(4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0);
        let x = SVector::<f64, 3>::new(0.3, -1.0, 2.0);
        assert!((solve_spd(&a, &(a * x)).unwrap() - x).norm() < 1e-14);
        let bad = SMatrix::<f64, 2, 2>::new(1.0, 2.0, 2.0, 1.0);
        assert!(solve_spd(&bad, &SVector::<f64, 2>::new(1.0, 0.0)).is_none());
        let bad3 = SMatrix::<f64, 3, 3>::new(1.0, 0.0, 2.0, 0.0, 1.0, 0.0, 2.0, 0.0, 1.0);
        assert!(solve_spd(&bad3, &SVector::<f64, 3>::new(1.0, 0.0, 0.0)).is_none());
        let a4 = SMatrix::<f64, 4, 4>::from_fn(|i, j| if i == j { 4.0 } else { 0.3 });
        let x4 = SVector::<f64, 4>::new(1.0, -1.0, 0.5, 2.0);
        assert!((solve_spd(&a4, &(a4 * x4)).unwrap() - x4).norm() < 1e-13);
    }
}
