//! The one central-difference Jacobian of stride: the event maps' derivatives inside
//! [`crate::sim::variational`], and the Poincaré map's `∂P/∂x` and the LQR's `A`, `B` where
//! central differences are asked for (or a step is not differentiable).

use nalgebra::DMatrix;

/// `∂f/∂x` at `x` by central differences: column `j` is `(f(x + h eⱼ) − f(x − h eⱼ)) / 2h`
/// with `h = step(j, xⱼ)`. `f` returns `outputs` values; its first failure is returned.
pub fn central_differences<E>(
    x: &[f64],
    outputs: usize,
    step: impl Fn(usize, f64) -> f64,
    mut f: impl FnMut(&[f64]) -> Result<Vec<f64>, E>,
) -> Result<DMatrix<f64>, E> {
    let mut jac = DMatrix::zeros(outputs, x.len());
    for j in 0..x.len() {
        let h = step(j, x[j]);
        let (mut xp, mut xm) = (x.to_vec(), x.to_vec());
        xp[j] += h;
        xm[j] -= h;
        let (p, m) = (f(&xp)?, f(&xm)?);
        for i in 0..outputs {
            jac[(i, j)] = (p[i] - m[i]) / (2.0 * h);
        }
    }
    Ok(jac)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_quadratic_map_s_jacobian_is_exact() {
        // f(x, y) = (x² y, sin x + 3 y): central differences of a quadratic in each variable
        // are exact up to rounding
        let f =
            |v: &[f64]| -> Result<Vec<f64>, ()> { Ok(vec![v[0] * v[0] * v[1], 3.0 * v[1] + v[0]]) };
        let j = central_differences(&[2.0, -1.5], 2, |_, x| 1e-3 * x.abs().max(1.0), f).unwrap();
        let expect = [[2.0 * 2.0 * -1.5, 4.0], [1.0, 3.0]];
        for r in 0..2 {
            for c in 0..2 {
                assert!((j[(r, c)] - expect[r][c]).abs() < 1e-9, "{j}");
            }
        }
        let failing = |_: &[f64]| -> Result<Vec<f64>, &str> { Err("fell") };
        assert_eq!(
            central_differences(&[1.0], 1, |_, _| 1e-6, failing).unwrap_err(),
            "fell"
        );
    }
}
