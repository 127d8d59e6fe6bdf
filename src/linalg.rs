//! Small fixed-size linear solves for the hot path (no allocation, any size).
//!
//! nalgebra's decompositions need dimension bounds that generic `const N` code
//! cannot state, so the generic runtime uses these instead.

use nalgebra::{SMatrix, SVector};

/// Solves `a x = b` by Gaussian elimination with partial pivoting.
/// Returns `None` if `a` is singular to working precision or the result is not finite.
pub fn solve<const N: usize>(a: SMatrix<f64, N, N>, b: SVector<f64, N>) -> Option<SVector<f64, N>> {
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
    }
}

/// Solves `a x = b` for a symmetric positive definite `a` by Cholesky factorization
/// (the mass matrix in the hot path). Returns `None` if `a` is not positive definite.
pub fn solve_spd<const N: usize>(a: &SMatrix<f64, N, N>, b: &SVector<f64, N>) -> Option<SVector<f64, N>> {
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
    }
}
