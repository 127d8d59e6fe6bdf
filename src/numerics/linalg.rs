//! Small fixed-size linear solves for the hot path (no allocation, any size), and an LU
//! factorization in place for the Rosenbrock methods' `n × n` iteration matrix, whose size
//! (`D × C`) a const generic cannot spell.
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

/// An LU factorization with partial pivoting of an `n × n` matrix, in place: `a` holds it
/// column-major (entry `(i, j)` at `a[i + j n]`) and is overwritten by L (unit diagonal,
/// below) and U (above the diagonal; the diagonal holds `1 / U_kk`, so that the solves
/// multiply instead of divide); `piv[k]` is the row swapped with row `k` at step `k`.
/// Returns false if a pivot is zero or not finite (singular to working precision).
pub fn lu_in_place(a: &mut [f64], n: usize, piv: &mut [usize]) -> bool {
    debug_assert!(a.len() == n * n && piv.len() == n);
    for k in 0..n {
        let col_k = &a[k * n..(k + 1) * n];
        let mut p = k;
        for (i, v) in col_k.iter().enumerate().skip(k + 1) {
            if v.abs() > col_k[p].abs() {
                p = i;
            }
        }
        piv[k] = p;
        let pivot = col_k[p];
        if !(pivot != 0.0 && pivot.is_finite()) {
            return false;
        }
        if p != k {
            for col in a.chunks_exact_mut(n) {
                col.swap(k, p);
            }
        }
        let inv = 1.0 / pivot;
        // the multipliers below the pivot, then the update of the columns to the right
        let (left, right) = a.split_at_mut((k + 1) * n);
        let col_k = &mut left[k * n..];
        for v in &mut col_k[k + 1..] {
            *v *= inv;
        }
        let col_k = &col_k[k + 1..];
        for col in right.chunks_exact_mut(n) {
            let akj = col[k];
            if akj != 0.0 {
                for (v, l) in col[k + 1..].iter_mut().zip(col_k) {
                    *v -= l * akj;
                }
            }
        }
    }
    for k in 0..n {
        a[k + k * n] = 1.0 / a[k + k * n];
    }
    true
}

/// Solves `A x = b` in place (`b` becomes x) with the factorization of [`lu_in_place`].
/// Returns false if the solution is not finite.
pub fn lu_solve_in_place(lu: &[f64], n: usize, piv: &[usize], b: &mut [f64]) -> bool {
    for (k, &p) in piv.iter().enumerate() {
        b.swap(k, p);
    }
    // L y = P b (unit diagonal), column by column
    for (j, col) in lu.chunks_exact(n).enumerate() {
        let (head, tail) = b.split_at_mut(j + 1);
        let bj = head[j];
        if bj != 0.0 {
            for (v, l) in tail.iter_mut().zip(&col[j + 1..]) {
                *v -= l * bj;
            }
        }
    }
    // U x = y
    for (j, col) in lu.chunks_exact(n).enumerate().rev() {
        let (head, tail) = b.split_at_mut(j);
        tail[0] *= col[j];
        let bj = tail[0];
        for (v, u) in head.iter_mut().zip(&col[..j]) {
            *v -= u * bj;
        }
    }
    b.iter().all(|v| v.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lu_in_place_solves_with_pivoting_and_detects_singular() {
        // a matrix that needs row swaps (zero leading entry), against nalgebra's solve
        let n = 7;
        let a = nalgebra::DMatrix::<f64>::from_fn(n, n, |i, j| {
            if i == j {
                0.0
            } else {
                ((i * 7 + j * 3) % 11) as f64 - 5.0 + 0.1 * (i as f64)
            }
        });
        let x = nalgebra::DVector::<f64>::from_fn(n, |i, _| i as f64 - 2.5);
        let b = &a * &x;
        let mut lu = a.as_slice().to_vec();
        let mut piv = vec![0; n];
        assert!(lu_in_place(&mut lu, n, &mut piv));
        let mut got = b.as_slice().to_vec();
        assert!(lu_solve_in_place(&lu, n, &piv, &mut got));
        let err = got
            .iter()
            .zip(x.iter())
            .map(|(g, x)| (g - x).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-12, "error {err}");
        // rank one: singular
        let mut s = vec![1.0, 2.0, 2.0, 4.0];
        assert!(!lu_in_place(&mut s, 2, &mut [0, 0]));
        let mut nan = vec![f64::NAN, 0.0, 0.0, 1.0];
        assert!(!lu_in_place(&mut nan, 2, &mut [0, 0]));
    }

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

/// Solves `a x = b` for a symmetric positive definite `a` by an LDLᵀ factorization (the
/// mass matrix in the hot path: Cholesky without its square roots). Returns `None` if `a` is
/// not positive definite.
pub fn solve_spd<const N: usize>(
    a: &SMatrix<f64, N, N>,
    b: &SVector<f64, N>,
) -> Option<SVector<f64, N>> {
    if N == 3 {
        return solve_spd3(a, b);
    }
    // l[i][j] (j < i) the unit lower factor, d the pivots, inv_d their reciprocals
    let mut l = [[0.0f64; N]; N];
    let mut dk = [0.0f64; N];
    let mut inv_d = [0.0f64; N];
    for i in 0..N {
        for j in 0..i {
            // e = d_j l_ij
            let mut e = a[(i, j)];
            for k in 0..j {
                e -= l[i][k] * l[j][k] * dk[k];
            }
            l[i][j] = e * inv_d[j];
        }
        let mut d = a[(i, i)];
        for k in 0..i {
            d -= l[i][k] * l[i][k] * dk[k];
        }
        let positive = d > 0.0;
        if !positive {
            return None;
        }
        dk[i] = d;
        inv_d[i] = 1.0 / d;
    }
    let mut z = [0.0f64; N];
    for i in 0..N {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i][k] * z[k];
        }
        z[i] = s;
    }
    let mut x = SVector::<f64, N>::zeros();
    for i in (0..N).rev() {
        let mut s = z[i] * inv_d[i];
        for k in i + 1..N {
            s -= l[k][i] * x[k];
        }
        x[i] = s;
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// 3 × 3 symmetric positive definite solve by the adjugate (the stance mass matrix in the
/// hot path): one division and independent products, instead of a factorization's chain of
/// three divisions. Positive definiteness by Sylvester's criterion (the leading minors
/// a00, a00 a11 − a10² and det a are positive). Its error grows with the condition number
/// like a factorization's; the stance mass matrices here have condition numbers below 1e3.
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
    let c00 = a11 * a22 - a21 * a21;
    let c01 = a21 * a20 - a10 * a22;
    let c02 = a10 * a21 - a11 * a20;
    let c11 = a00 * a22 - a20 * a20;
    let c12 = a20 * a10 - a00 * a21;
    let c22 = a00 * a11 - a10 * a10;
    let det = a00 * c00 + a10 * c01 + a20 * c02;
    let definite = a00 > 0.0 && c22 > 0.0 && det > 0.0;
    if !definite {
        return None;
    }
    let inv = 1.0 / det;
    let (b0, b1, b2) = (b[0], b[1], b[2]);
    let mut x = SVector::<f64, N>::zeros();
    x[0] = (c00 * b0 + c01 * b1 + c02 * b2) * inv;
    x[1] = (c01 * b0 + c11 * b1 + c12 * b2) * inv;
    x[2] = (c02 * b0 + c12 * b1 + c22 * b2) * inv;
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
        // the 3 × 3 adjugate agrees with the general LDLᵀ (through a 4 × 4 with a decoupled
        // fourth row) on a nearly singular matrix (condition number ~1e3)
        let ill = SMatrix::<f64, 3, 3>::new(1.0, 0.999, 0.5, 0.999, 1.0, 0.5, 0.5, 0.5, 2.0);
        let b3 = SVector::<f64, 3>::new(1.0, -0.5, 0.25);
        let x3 = solve_spd(&ill, &b3).unwrap();
        let big = SMatrix::<f64, 4, 4>::from_fn(|i, j| match (i, j) {
            (3, 3) => 1.0,
            (3, _) | (_, 3) => 0.0,
            _ => ill[(i, j)],
        });
        let x4 = solve_spd(&big, &SVector::<f64, 4>::new(1.0, -0.5, 0.25, 0.0)).unwrap();
        let rel = (x3 - x4.fixed_rows::<3>(0)).norm() / x3.norm();
        assert!(rel < 1e-11, "relative difference {rel:e}");
        assert!((ill * x3 - b3).norm() < 1e-12 * b3.norm() * 1e3);
        let a4 = SMatrix::<f64, 4, 4>::from_fn(|i, j| if i == j { 4.0 } else { 0.3 });
        let x4 = SVector::<f64, 4>::new(1.0, -1.0, 0.5, 2.0);
        assert!((solve_spd(&a4, &(a4 * x4)).unwrap() - x4).norm() < 1e-13);
    }
}
