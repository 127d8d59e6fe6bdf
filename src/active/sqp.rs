//! A small dense SQP method for `min f(z)` subject to `e(z) = 0` and `g(z) ≤ 0`, on stride's
//! QP ([`crate::numerics::qp`]): each iteration solves the QP of a damped-BFGS model of the
//! Lagrangian within a box on the step (an elastic QP, whose slacks are paid at a large
//! price, where the linearized rows cannot all be met inside the box), then a backtracking
//! line search on the ℓ₁ merit `f + ν (Σ|e| + Σ max(0, g))` (a point whose evaluation fails,
//! a robot that falls, counts as no descent).
//!
//! Converged when the first-order conditions hold to the tolerance at the current point with
//! the QP's multipliers: stationarity `‖∇f + Σ λᵢ ∇eᵢ + Σ μⱼ ∇gⱼ‖∞`, feasibility
//! `max(|e|, g⁺)` and complementarity `max |μⱼ gⱼ|`, the KKT residual is their largest.

use crate::numerics::qp::{solve_qp, QpError};
use nalgebra::{DMatrix, DVector};

/// The problem's values and first derivatives at one point.
#[derive(Clone, Debug)]
pub struct Point {
    /// The objective.
    pub f: f64,
    /// Its gradient.
    pub grad: DVector<f64>,
    /// The equality rows `e(z)`.
    pub eq: DVector<f64>,
    /// Their Jacobian (rows × variables).
    pub eq_jac: DMatrix<f64>,
    /// The inequality rows `g(z) ≤ 0`.
    pub ineq: DVector<f64>,
    /// Their Jacobian.
    pub ineq_jac: DMatrix<f64>,
}

impl Point {
    /// `max(|e|, g⁺)`.
    pub fn infeasibility(&self) -> f64 {
        self.eq
            .iter()
            .map(|v| v.abs())
            .chain(self.ineq.iter().map(|v| v.max(0.0)))
            .fold(0.0, f64::max)
    }

    /// `Σ|e| + Σ g⁺`.
    fn violation(&self) -> f64 {
        self.eq.iter().map(|v| v.abs()).sum::<f64>()
            + self.ineq.iter().map(|v| v.max(0.0)).sum::<f64>()
    }

    /// The Lagrangian's gradient with multipliers `(λ, μ)`.
    fn lagrangian_gradient(&self, lambda: &DVector<f64>, mu: &DVector<f64>) -> DVector<f64> {
        &self.grad + self.eq_jac.transpose() * lambda + self.ineq_jac.transpose() * mu
    }
}

/// A problem the method solves: its values and derivatives at `z`, or why they are not
/// defined there (the step failed).
pub trait Problem {
    /// Why a point could not be evaluated.
    type Error;
    /// The values and derivatives at `z`.
    fn evaluate(&mut self, z: &[f64]) -> Result<Point, Self::Error>;
}

/// The method's settings.
#[derive(Clone, Debug, PartialEq)]
pub struct SqpOptions {
    /// Iteration bound.
    pub max_iterations: usize,
    /// KKT residual at which it stops.
    pub tolerance: f64,
    /// Largest step per variable (the box), at the start; it shrinks after short steps.
    pub max_step: f64,
    /// The price of a unit of slack in the elastic QP.
    pub elastic_price: f64,
}

impl Default for SqpOptions {
    /// 150 iterations, KKT residual 1e-7, box 0.3, slack price 1e4.
    fn default() -> Self {
        SqpOptions {
            max_iterations: 150,
            tolerance: 1e-7,
            max_step: 0.3,
            elastic_price: 1e4,
        }
    }
}

/// A point satisfying the first-order conditions.
#[derive(Clone, Debug)]
pub struct Solution {
    /// The minimizer.
    pub z: Vec<f64>,
    /// The problem's values and derivatives there.
    pub point: Point,
    /// Multipliers of the equality rows.
    pub lambda: DVector<f64>,
    /// Multipliers of the inequality rows (non-negative).
    pub mu: DVector<f64>,
    /// The KKT residual there.
    pub kkt: Kkt,
    /// Iterations.
    pub iterations: usize,
    /// Evaluations of the problem.
    pub evaluations: usize,
}

/// The parts of the KKT residual.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Kkt {
    /// `‖∇f + Eᵀλ + Gᵀμ‖∞`.
    pub stationarity: f64,
    /// `max(|e|, g⁺)`.
    pub feasibility: f64,
    /// `max |μⱼ gⱼ|`.
    pub complementarity: f64,
}

impl Kkt {
    /// The largest part.
    pub fn residual(&self) -> f64 {
        self.stationarity
            .max(self.feasibility)
            .max(self.complementarity)
    }

    /// The residual of `p` with multipliers `(λ, μ)`.
    pub fn at(p: &Point, lambda: &DVector<f64>, mu: &DVector<f64>) -> Kkt {
        Kkt {
            stationarity: p.lagrangian_gradient(lambda, mu).amax(),
            feasibility: p.infeasibility(),
            complementarity: p
                .ineq
                .iter()
                .zip(mu.iter())
                .map(|(g, m)| (g * m).abs())
                .fold(0.0, f64::max),
        }
    }
}

/// Why the method stopped without a solution.
#[derive(Clone, Debug)]
pub enum SqpError<E> {
    /// The starting point could not be evaluated.
    Start(E),
    /// The QP of an iteration failed.
    Qp {
        /// The iteration.
        iteration: usize,
        /// Why.
        error: QpError,
    },
    /// The iteration bound or a line search that found no descent: the best point so far.
    NoConvergence {
        /// Iterations used.
        iterations: usize,
        /// The KKT residual at the last point.
        kkt: Kkt,
        /// The last point.
        z: Vec<f64>,
    },
}

/// The QP step at `p`: `(step, λ, μ)`, from the plain QP if it is feasible in the box, else
/// from the elastic one.
fn qp_step(
    p: &Point,
    hessian: &DMatrix<f64>,
    radius: f64,
    price: f64,
) -> Result<(DVector<f64>, DVector<f64>, DVector<f64>), QpError> {
    qp_step_with(p, &p.eq, &p.ineq, hessian, radius, price)
}

/// [`qp_step`] with the rows' constants `eq0`, `ineq0` in place of `e(z)`, `g(z)` (a second
/// order correction passes `e(z + s) − E s`).
fn qp_step_with(
    p: &Point,
    eq0: &DVector<f64>,
    ineq0: &DVector<f64>,
    hessian: &DMatrix<f64>,
    radius: f64,
    price: f64,
) -> Result<(DVector<f64>, DVector<f64>, DVector<f64>), QpError> {
    let n = p.grad.len();
    let (me, mi) = (p.eq.len(), p.ineq.len());
    let row = |v: DVector<f64>, b: f64| (v, b);
    let box_rows = |width: usize| -> Vec<(DVector<f64>, f64)> {
        (0..n)
            .flat_map(|i| {
                let mut up = DVector::zeros(width);
                up[i] = 1.0;
                let down = -&up;
                [row(up, radius), row(down, radius)]
            })
            .collect()
    };
    // plain: E s ≤ −e, −E s ≤ e, G s ≤ −g, |s| ≤ radius
    let mut rows = Vec::with_capacity(2 * me + mi + 2 * n);
    for i in 0..me {
        let r = p.eq_jac.row(i).transpose();
        rows.push(row(r.clone(), -eq0[i]));
        rows.push(row(-r, eq0[i]));
    }
    for j in 0..mi {
        rows.push(row(p.ineq_jac.row(j).transpose(), -ineq0[j]));
    }
    rows.extend(box_rows(n));
    let iterations = 50 * (rows.len() as u32 + 10);
    match solve_qp(hessian, &p.grad, &rows, iterations) {
        Ok(sol) => {
            let u = &sol.multipliers;
            let lambda = DVector::from_fn(me, |i, _| u[2 * i] - u[2 * i + 1]);
            let mu = DVector::from_fn(mi, |j, _| u[2 * me + j]);
            return Ok((sol.x, lambda, mu));
        }
        // infeasible in the box, or lost to the rounding of degenerate rows: the elastic
        // QP (its slacks make every row independent)
        Err(
            QpError::Infeasible { .. }
            | QpError::Inaccurate { .. }
            | QpError::IterationLimit { .. },
        ) => {}
        Err(e) => return Err(e),
    }
    // elastic: one slack t ≥ 0 per row, |e + E s| ≤ t, g + G s ≤ t, price Σ t + ½ε|t|²
    let nt = me + mi;
    let width = n + nt;
    let mut h = DMatrix::zeros(width, width);
    h.view_mut((0, 0), (n, n)).copy_from(hessian);
    for k in 0..nt {
        h[(n + k, n + k)] = 1e-6 * price;
    }
    let mut c = DVector::zeros(width);
    c.rows_mut(0, n).copy_from(&p.grad);
    for k in 0..nt {
        c[n + k] = price;
    }
    let mut rows = Vec::with_capacity(2 * me + mi + nt + 2 * n);
    let widen = |r: DVector<f64>, slack: usize| {
        let mut w = DVector::zeros(width);
        w.rows_mut(0, n).copy_from(&r);
        w[n + slack] = -1.0;
        w
    };
    for i in 0..me {
        let r = p.eq_jac.row(i).transpose();
        rows.push(row(widen(r.clone(), i), -eq0[i]));
        rows.push(row(widen(-r, i), eq0[i]));
    }
    for j in 0..mi {
        rows.push(row(widen(p.ineq_jac.row(j).transpose(), me + j), -ineq0[j]));
    }
    for k in 0..nt {
        let mut w = DVector::zeros(width);
        w[n + k] = -1.0;
        rows.push(row(w, 0.0));
    }
    rows.extend(box_rows(width).into_iter().take(2 * n));
    let iterations = 50 * (rows.len() as u32 + 10);
    let sol = solve_qp(&h, &c, &rows, iterations)?;
    let u = &sol.multipliers;
    let lambda = DVector::from_fn(me, |i, _| u[2 * i] - u[2 * i + 1]);
    let mu = DVector::from_fn(mi, |j, _| u[2 * me + j]);
    Ok((sol.x.rows(0, n).into_owned(), lambda, mu))
}

/// Powell's damped BFGS update of `b` with step `s` and gradient change `y`.
fn bfgs(b: &mut DMatrix<f64>, s: &DVector<f64>, y: &DVector<f64>) {
    let bs = &*b * s;
    let sbs = s.dot(&bs);
    if !(sbs > 0.0) || !sbs.is_finite() {
        return;
    }
    let sy = s.dot(y);
    let theta = if sy >= 0.2 * sbs {
        1.0
    } else {
        0.8 * sbs / (sbs - sy)
    };
    let r = y * theta + &bs * (1.0 - theta);
    let sr = s.dot(&r);
    if !(sr > 1e-14 * sbs) {
        return;
    }
    *b -= &bs * bs.transpose() / sbs;
    *b += &r * r.transpose() / sr;
}

/// Minimizes `problem` from `z0`, with `hessian0` the start of the Lagrangian's Hessian model
/// (symmetric positive definite). `progress` sees each iteration's `(iteration, f, KKT)`.
pub fn solve<P: Problem>(
    problem: &mut P,
    z0: &[f64],
    hessian0: DMatrix<f64>,
    o: &SqpOptions,
    mut progress: impl FnMut(usize, f64, &Kkt),
) -> Result<Solution, SqpError<P::Error>> {
    let mut z = DVector::from_column_slice(z0);
    let mut p = problem.evaluate(z.as_slice()).map_err(SqpError::Start)?;
    let mut evaluations = 1;
    let mut b = hessian0;
    let mut nu: f64;
    let mut radius = o.max_step;
    let mut last_kkt = Kkt::at(
        &p,
        &DVector::zeros(p.eq.len()),
        &DVector::zeros(p.ineq.len()),
    );
    for iteration in 0..o.max_iterations {
        let (step, lambda, mu) = match qp_step(&p, &b, radius, o.elastic_price) {
            Ok(s) => s,
            // a model that lost its conditioning: restart it from its diagonal
            Err(_) => {
                b = DMatrix::from_diagonal(&b.diagonal().map(|v| v.abs().max(1e-6)));
                qp_step(&p, &b, radius, o.elastic_price)
                    .map_err(|error| SqpError::Qp { iteration, error })?
            }
        };
        let kkt = Kkt::at(&p, &lambda, &mu);
        progress(iteration, p.f, &kkt);
        last_kkt = kkt;
        if kkt.residual() <= o.tolerance {
            return Ok(Solution {
                z: z.as_slice().to_vec(),
                point: p,
                lambda,
                mu,
                kkt,
                iterations: iteration,
                evaluations,
            });
        }
        // the penalty follows the multipliers (a fixed floor would let the infeasibility's
        // rounding outweigh the descent of a small cost near the solution)
        nu = 2.0 * lambda.amax().max(mu.amax()) + 1e-6;
        let merit = |q: &Point| q.f + nu * q.violation();
        let m0 = merit(&p);
        let slope = p.grad.dot(&step) - nu * p.violation();
        let mut alpha = 1.0;
        let mut accepted = None;
        // the full step, then its second-order correction (against the Maratos effect: the
        // rows' curvature can make a good step look worse in the merit)
        evaluations += 1;
        let full = &z + &step;
        if let Ok(q) = problem.evaluate(full.as_slice()) {
            if merit(&q) <= m0 + 1e-4 * slope.min(0.0) {
                accepted = Some((full, q));
            } else {
                let eq0 = &q.eq - &p.eq_jac * &step;
                let ineq0 = &q.ineq - &p.ineq_jac * &step;
                if let Ok((corrected, _, _)) =
                    qp_step_with(&p, &eq0, &ineq0, &b, radius, o.elastic_price)
                {
                    let trial = &z + &corrected;
                    evaluations += 1;
                    if let Ok(qc) = problem.evaluate(trial.as_slice()) {
                        if merit(&qc) <= m0 + 1e-4 * slope.min(0.0) {
                            accepted = Some((trial, qc));
                        }
                    }
                }
            }
        }
        if accepted.is_none() {
            alpha = 0.5;
        }
        for _ in 0..12 {
            if accepted.is_some() {
                break;
            }
            let trial = &z + &step * alpha;
            evaluations += 1;
            if let Ok(q) = problem.evaluate(trial.as_slice()) {
                let descent = merit(&q) <= m0 + 1e-4 * alpha * slope.min(0.0);
                // at the solution's scale the merit's rounding hides descent: accept a step
                // that does not worsen it and lowers the infeasibility
                let tiny = (merit(&q) - m0).abs() <= 1e-12 * m0.abs().max(1.0)
                    && q.infeasibility() <= p.infeasibility();
                if descent || tiny {
                    accepted = Some((trial, q));
                    break;
                }
            }
            alpha *= 0.5;
        }
        let Some((z_new, q)) = accepted else {
            return Err(SqpError::NoConvergence {
                iterations: iteration,
                kkt,
                z: z.as_slice().to_vec(),
            });
        };
        // the box follows the step the merit accepted: doubled after a full step, the
        // accepted length after a cut one
        let taken = (&z_new - &z).amax();
        radius = if alpha == 1.0 {
            (radius * 2.0).min(o.max_step)
        } else {
            taken.max(1e-10)
        };
        let s = &z_new - &z;
        let y = q.lagrangian_gradient(&lambda, &mu) - p.lagrangian_gradient(&lambda, &mu);
        bfgs(&mut b, &s, &y);
        z = z_new;
        p = q;
    }
    Err(SqpError::NoConvergence {
        iterations: o.max_iterations,
        kkt: last_kkt,
        z: z.as_slice().to_vec(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Hock–Schittkowski 71: min x1 x4 (x1 + x2 + x3) + x3 s.t. x1 x2 x3 x4 ≥ 25,
    /// Σ xᵢ² = 40, 1 ≤ xᵢ ≤ 5; optimum 17.0140173 at (1, 4.7429994, 3.8211503, 1.3794082).
    struct Hs71;
    impl Problem for Hs71 {
        type Error = ();
        fn evaluate(&mut self, z: &[f64]) -> Result<Point, ()> {
            let [a, b, c, d] = [z[0], z[1], z[2], z[3]];
            let f = a * d * (a + b + c) + c;
            let grad = DVector::from_vec(vec![
                d * (2.0 * a + b + c),
                a * d,
                a * d + 1.0,
                a * (a + b + c),
            ]);
            let eq = DVector::from_vec(vec![a * a + b * b + c * c + d * d - 40.0]);
            let eq_jac = DMatrix::from_row_slice(1, 4, &[2.0 * a, 2.0 * b, 2.0 * c, 2.0 * d]);
            let mut ineq = vec![25.0 - a * b * c * d];
            let mut rows = vec![-b * c * d, -a * c * d, -a * b * d, -a * b * c];
            for i in 0..4 {
                ineq.push(1.0 - z[i]);
                ineq.push(z[i] - 5.0);
                let mut lo = vec![0.0; 4];
                lo[i] = -1.0;
                let mut hi = vec![0.0; 4];
                hi[i] = 1.0;
                rows.extend(lo);
                rows.extend(hi);
            }
            Ok(Point {
                f,
                grad,
                eq,
                eq_jac,
                ineq: DVector::from_vec(ineq),
                ineq_jac: DMatrix::from_row_slice(9, 4, &rows),
            })
        }
    }

    #[test]
    fn hock_schittkowski_71_is_solved_to_its_known_optimum() {
        let s = solve(
            &mut Hs71,
            &[1.0, 5.0, 5.0, 1.0],
            DMatrix::identity(4, 4),
            &SqpOptions::default(),
            |_, _, _| {},
        )
        .unwrap();
        assert!((s.point.f - 17.014_017_3).abs() < 1e-6, "{}", s.point.f);
        let want = [1.0, 4.742_999_4, 3.821_150_3, 1.379_408_2];
        for (z, w) in s.z.iter().zip(want) {
            assert!((z - w).abs() < 1e-5, "{:?}", s.z);
        }
        assert!(s.kkt.residual() <= 1e-7);
        assert!(s.mu.iter().all(|m| *m >= 0.0));
    }

    #[test]
    fn an_infeasible_start_is_pulled_onto_the_constraints() {
        // from a point inside the sphere that breaks the product bound (16 < 25)
        let s = solve(
            &mut Hs71,
            &[2.0, 2.0, 2.0, 2.0],
            DMatrix::identity(4, 4),
            &SqpOptions::default(),
            |_, _, _| {},
        )
        .unwrap();
        assert!(s.point.infeasibility() < 1e-8);
        assert!((s.point.f - 17.014_017_3).abs() < 1e-5, "{}", s.point.f);
    }
}
