//! A dense solver for small strictly convex quadratic programs,
//! `min ½ xᵀ P x + cᵀ x` subject to `rᵢ·x ≤ bᵢ`: the dual active-set method of Goldfarb and
//! Idnani (1983), for the constrained stance controller's per-sample QP ([`crate::control::constrained`]:
//! one variable per stance input, a dozen rows).
//!
//! The method starts at the unconstrained minimum and adds the most violated row at a time,
//! keeping every iterate optimal for the rows it holds active (their multipliers stay
//! non-negative, dropping a row whose multiplier would turn negative). It ends at the optimum
//! in finitely many steps, or proves the rows infeasible (a violated row that no step can
//! satisfy). Each step rebuilds the active set's projections from `P⁻¹` (the problems are a few
//! variables wide, so nothing is updated in place), and the answer is checked at the end
//! against the optimality conditions: feasibility, non-negative multipliers, and stationarity
//! `P x + c + Σ uᵢ rᵢ = 0`. Failures are typed (`QpError`), with a bound on the steps.

use nalgebra::{DMatrix, DVector};

/// A solution with its multipliers.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct QpSolution {
    /// The minimizer.
    pub x: DVector<f64>,
    /// One multiplier per row (zero for the inactive ones).
    pub multipliers: Vec<f64>,
    /// The active-set steps taken (added or dropped rows).
    pub iterations: u32,
}

/// Why a QP has no solution here.
#[derive(Clone, Debug, PartialEq)]
pub enum QpError {
    /// No point satisfies every row (row `row` is violated by every point that keeps the
    /// rows active before it).
    Infeasible {
        /// The row that cannot be satisfied.
        row: usize,
        /// Farkas' certificate: `y ≥ 0` with `Σ yᵢ rᵢ = 0` and `Σ yᵢ bᵢ < 0` (adding the rows
        /// with these weights gives `0 ≤ negative`).
        certificate: Vec<f64>,
    },
    /// `P` is not positive definite, or a number is not finite.
    NotStrictlyConvex,
    /// The step bound was reached.
    IterationLimit {
        /// Steps taken.
        iterations: u32,
    },
    /// The end point fails the optimality conditions by more than the tolerance.
    Inaccurate {
        /// Largest violation of feasibility, multiplier sign or stationarity (relative).
        residual: f64,
    },
}

impl std::fmt::Display for QpError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            QpError::Infeasible { row, .. } => {
                write!(f, "infeasible (row {row} cannot be met)")
            }
            QpError::NotStrictlyConvex => write!(f, "the objective is not strictly convex"),
            QpError::IterationLimit { iterations } => {
                write!(f, "no solution after {iterations} active-set steps")
            }
            QpError::Inaccurate { residual } => {
                write!(
                    f,
                    "the solution misses the optimality conditions by {residual:.1e}"
                )
            }
        }
    }
}

impl std::error::Error for QpError {}

/// Relative tolerance of the optimality check and of a row's violation.
pub(crate) const QP_TOLERANCE: f64 = 1e-9;

/// A new row whose normal keeps less than this fraction of its `P⁻¹`-norm off the active
/// rows' span counts as depending on them.
pub(crate) const DEPENDENT: f64 = 1e-10;

/// Solves `min ½ xᵀ P x + cᵀ x` subject to `rows[i].0 · x ≤ rows[i].1`, in at most
/// `max_iterations` active-set steps.
pub(crate) fn solve_qp(
    p: &DMatrix<f64>,
    c: &DVector<f64>,
    rows: &[(DVector<f64>, f64)],
    max_iterations: u32,
) -> Result<QpSolution, QpError> {
    let n = c.len();
    let finite = p.iter().chain(c.iter()).all(|v| v.is_finite())
        && rows
            .iter()
            .all(|(r, b)| r.len() == n && b.is_finite() && r.iter().all(|v| v.is_finite()));
    if p.shape() != (n, n) || !finite {
        return Err(QpError::NotStrictlyConvex);
    }
    let p_inv = p
        .clone()
        .cholesky()
        .ok_or(QpError::NotStrictlyConvex)?
        .inverse();
    let mut set = ActiveSet {
        x: -(&p_inv * c),
        p_inv,
        rows,
        active: Vec::new(),
        u: Vec::new(),
        iterations: 0,
    };
    while let Some(row) = set.most_violated() {
        set.add(row, max_iterations)?;
    }
    set.polish(c);
    set.solution(p, c)
}

/// The dual active-set method's iterate: the point, the active rows and their multipliers.
struct ActiveSet<'a> {
    p_inv: DMatrix<f64>,
    rows: &'a [(DVector<f64>, f64)],
    x: DVector<f64>,
    /// The active rows.
    active: Vec<usize>,
    /// Their multipliers, in the same order.
    u: Vec<f64>,
    /// Active-set steps so far.
    iterations: u32,
}

impl ActiveSet<'_> {
    /// Row `i`'s slack `b − r·x` at `x`.
    fn slack(&self, i: usize, x: &DVector<f64>) -> f64 {
        self.rows[i].1 - self.rows[i].0.dot(x)
    }

    /// Row `i`'s size at `x`, that its slack is measured against.
    fn size(&self, i: usize, x: &DVector<f64>) -> f64 {
        1.0 + self.rows[i].1.abs() + self.rows[i].0.norm() * x.norm()
    }

    /// The most violated inactive row, by its distance (beyond the tolerance of its size).
    fn most_violated(&self) -> Option<usize> {
        let x = &self.x;
        let rows = self.rows;
        (0..rows.len())
            .filter(|i| !self.active.contains(i))
            .filter(|&i| self.slack(i, x) < -(QP_TOLERANCE * self.size(i, x)))
            .min_by(|&i, &j| {
                let di = self.slack(i, x) / rows[i].0.norm().max(f64::MIN_POSITIVE);
                let dj = self.slack(j, x) / rows[j].0.norm().max(f64::MIN_POSITIVE);
                di.total_cmp(&dj)
            })
    }

    /// Adds `row` to the active set, dropping active rows whose multipliers would turn
    /// negative on the way.
    fn add(&mut self, row: usize, max_iterations: u32) -> Result<(), QpError> {
        let n = self.x.len();
        let rows = self.rows;
        let mut u_row = 0.0;
        loop {
            self.iterations += 1;
            if self.iterations > max_iterations {
                return Err(QpError::IterationLimit {
                    iterations: self.iterations,
                });
            }
            // in the ≥ form: normals −r, and the step z in x, rvec in the multipliers
            let normal = -&rows[row].0;
            let (z, rvec) = directions(&self.p_inv, rows, &self.active, &normal);
            // the largest dual step that keeps the active multipliers non-negative
            let mut partial = f64::INFINITY;
            let mut leaving = None;
            for (k, rk) in rvec.iter().enumerate() {
                if *rk > 1e-12 {
                    let ratio = self.u[k] / rk;
                    if ratio < partial {
                        partial = ratio;
                        leaving = Some(k);
                    }
                }
            }
            // the primal step that satisfies `row`; none where its normal depends on the
            // active ones (n active rows in n variables leave no room)
            let curvature = z.dot(&normal);
            let scale = normal.dot(&(&self.p_inv * &normal));
            let full = if self.active.len() < n && curvature > DEPENDENT * scale {
                -self.slack(row, &self.x) / curvature
            } else {
                f64::INFINITY
            };
            let step = partial.min(full);
            if !step.is_finite() {
                return Err(self.infeasible(row, &rvec));
            }
            if full.is_finite() {
                self.x += &z * step;
            }
            for (uk, rk) in self.u.iter_mut().zip(rvec.iter()) {
                *uk -= step * rk;
            }
            u_row += step;
            if full <= partial {
                self.active.push(row);
                self.u.push(u_row);
                return Ok(());
            }
            let k = leaving.expect("a finite partial step has a leaving row");
            self.active.remove(k);
            self.u.remove(k);
        }
    }

    /// The refusal of `row`, which no step can satisfy: `rᵣₒᵥ = Σ rvecⱼ rⱼ` with every
    /// `rvecⱼ ≤ 0`, and the active rows hold with equality: weights 1 on the row and
    /// `−rvecⱼ` on the active ones.
    fn infeasible(&self, row: usize, rvec: &DVector<f64>) -> QpError {
        let mut certificate = vec![0.0; self.rows.len()];
        certificate[row] = 1.0;
        for (k, &j) in self.active.iter().enumerate() {
            certificate[j] = (-rvec[k]).max(0.0);
        }
        QpError::Infeasible { row, certificate }
    }

    /// The steps' updates accumulate rounding: the end point and its multipliers anew from
    /// the active rows alone, `x = P⁻¹ (N λ − c)` with `Nᵀ x = b'` (the ≥ form).
    fn polish(&mut self, c: &DVector<f64>) {
        if self.active.is_empty() {
            return;
        }
        let (n, rows, p_inv) = (self.x.len(), self.rows, &self.p_inv);
        let active = &self.active;
        let big_n = DMatrix::from_fn(n, active.len(), |r, k| -rows[active[k]].0[r]);
        let offsets = DVector::from_iterator(active.len(), active.iter().map(|&i| -rows[i].1));
        let pinv_n = p_inv * &big_n;
        let w = big_n.transpose() * &pinv_n;
        if let Some(ch) = w.cholesky() {
            let lambda = ch.solve(&(offsets + big_n.transpose() * (p_inv * c)));
            self.x = &pinv_n * &lambda - p_inv * c;
            self.u = lambda.iter().copied().collect();
        }
    }

    /// The solution, where it meets the optimality conditions relative to the problem's
    /// size.
    fn solution(self, p: &DMatrix<f64>, c: &DVector<f64>) -> Result<QpSolution, QpError> {
        let (rows, x) = (self.rows, &self.x);
        let mut multipliers = vec![0.0; rows.len()];
        for (&i, &ui) in self.active.iter().zip(&self.u) {
            multipliers[i] = ui.max(0.0);
        }
        let mut gradient = p * x + c;
        for (i, (r, _)) in rows.iter().enumerate() {
            gradient += r * multipliers[i];
        }
        let scale = 1.0 + c.norm() + (p * x).norm();
        let stationarity = gradient.norm() / scale;
        let feasibility = (0..rows.len())
            .map(|i| (-self.slack(i, x)).max(0.0) / self.size(i, x))
            .fold(0.0, f64::max);
        let sign = self.u.iter().map(|v| (-v).max(0.0)).fold(0.0, f64::max) / scale;
        let residual = stationarity.max(feasibility).max(sign);
        if !(residual <= 1e3 * QP_TOLERANCE) {
            return Err(QpError::Inaccurate { residual });
        }
        Ok(QpSolution {
            x: self.x,
            multipliers,
            iterations: self.iterations,
        })
    }
}

/// For active rows with normals `N` (columns `−rᵢ`) and a new normal `n`: the primal step
/// `z = H n` with `H = P⁻¹ − P⁻¹N (NᵀP⁻¹N)⁻¹ NᵀP⁻¹` (the step that keeps the active rows
/// fixed) and `rvec = (NᵀP⁻¹N)⁻¹ NᵀP⁻¹ n` (how their multipliers change per unit of the
/// new one).
fn directions(
    p_inv: &DMatrix<f64>,
    rows: &[(DVector<f64>, f64)],
    active: &[usize],
    normal: &DVector<f64>,
) -> (DVector<f64>, DVector<f64>) {
    let pn = p_inv * normal;
    if active.is_empty() {
        return (pn, DVector::zeros(0));
    }
    let n = normal.len();
    let big_n = DMatrix::from_fn(n, active.len(), |r, k| -rows[active[k]].0[r]);
    let pinv_n = p_inv * &big_n;
    let w = big_n.transpose() * &pinv_n;
    // W is positive definite while the active normals are independent (the method keeps
    // them so); a dependent set makes rvec undefined, and the step then counts as none
    let rvec = match w.clone().cholesky() {
        Some(ch) => ch.solve(&(big_n.transpose() * &pn)),
        None => return (DVector::zeros(n), DVector::zeros(active.len())),
    };
    let z = &pn - &pinv_n * &rvec;
    (z, rvec)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: &[f64]) -> DVector<f64> {
        DVector::from_column_slice(x)
    }

    #[test]
    fn a_box_constrained_minimum_is_the_clipped_one() {
        // ½|x|² − (3, −2, 0.5)·x on |xᵢ| ≤ 1: x = (1, −1, 0.5), multipliers 2 and 1
        let p = DMatrix::identity(3, 3);
        let c = v(&[-3.0, 2.0, -0.5]);
        let mut rows = Vec::new();
        for i in 0..3 {
            let mut e = DVector::zeros(3);
            e[i] = 1.0;
            rows.push((e.clone(), 1.0));
            rows.push((-e, 1.0));
        }
        let s = solve_qp(&p, &c, &rows, 50).unwrap();
        assert!((&s.x - v(&[1.0, -1.0, 0.5])).norm() < 1e-14, "{}", s.x);
        assert!((s.multipliers[0] - 2.0).abs() < 1e-14 && (s.multipliers[3] - 1.0).abs() < 1e-14);
        assert_eq!(s.multipliers.iter().filter(|m| **m > 0.0).count(), 2);
        // two rows to add: one step is not enough
        assert_eq!(
            solve_qp(&p, &c, &rows, 1),
            Err(QpError::IterationLimit { iterations: 2 })
        );
    }

    /// The optimality conditions, checked here independently of the solver's own check.
    fn assert_kkt(
        p: &DMatrix<f64>,
        c: &DVector<f64>,
        rows: &[(DVector<f64>, f64)],
        s: &QpSolution,
    ) {
        let mut g = p * &s.x + c;
        for (i, (r, b)) in rows.iter().enumerate() {
            let slack = b - r.dot(&s.x);
            let size = 1.0 + b.abs() + r.norm() * s.x.norm();
            assert!(slack > -1e-9 * size, "row {i} violated by {slack:e}");
            assert!(s.multipliers[i] >= 0.0);
            if s.multipliers[i] > 0.0 {
                assert!(
                    slack.abs() < 1e-9 * size,
                    "row {i}: active, slack {slack:e}"
                );
            }
            g += r * s.multipliers[i];
        }
        let size = 1.0 + c.norm() + (p * &s.x).norm();
        assert!(g.norm() < 1e-9 * size, "stationarity {:e}", g.norm());
    }

    #[test]
    fn a_far_unconstrained_minimum_is_brought_back_accurately() {
        // a sample of the constrained controller (6 % deviation, 0.25 m foot): the
        // unconstrained minimum lies 10⁴ away, and before the end point was recomputed from
        // its active rows the steps' rounding left stationarity off by 6e-6
        let p = DMatrix::from_row_slice(
            3,
            3,
            &[
                0.1152265334235763,
                0.07671702496634192,
                -0.011360701099284595,
                0.07671702496634189,
                8.300668706714266,
                -0.49583841151218305,
                -0.011360701099284594,
                -0.49583841151218305,
                0.13001999070702844,
            ],
        );
        let c = v(&[1712.8792548242384, -1.9987719899936565, 47.45520423635844]);
        let r = |a: [f64; 3], b: f64| (v(&a), b);
        let mut rows = vec![
            r(
                [0.9999868658699, 1.2004771264173542e-5, -0.12499993252799868],
                36.7776902231321,
            ),
            r(
                [
                    -1.0000131341301,
                    1.2004771264173542e-5,
                    -0.12499993252799868,
                ],
                36.7776902231321,
            ),
            r(
                [
                    -0.00010507304079965252,
                    9.603817011338833e-5,
                    -0.9999994602239894,
                ],
                284.42152178505677,
            ),
            r(
                [-1.048455016000299, 0.9583019628072507, -0.7945638166926472],
                231.46632376022345,
            ),
            r(
                [1.0482868991350194, -0.9581483017350692, -0.805435319665736],
                239.28811109586744,
            ),
        ];
        for (i, limit) in [50.0, 50.0, 500.0].into_iter().enumerate() {
            let mut e = [0.0; 3];
            e[i] = 1.0;
            rows.push(r(e, limit));
            rows.push(r([-e[0], -e[1], -e[2]], limit));
        }
        let s = solve_qp(&p, &c, &rows, 200).unwrap();
        assert_kkt(&p, &c, &rows, &s);
        assert!(
            (s.x[0] + 50.0).abs() < 1e-9,
            "the torque limit binds: {}",
            s.x
        );
    }

    #[test]
    fn random_problems_meet_the_optimality_conditions_or_are_infeasible() {
        // a deterministic generator: P = LLᵀ + I/10, rows through random normals
        let mut seed = 12345u64;
        let mut rand = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        let (mut solved, mut infeasible) = (0, 0);
        for _ in 0..400 {
            let n = 3;
            let l = DMatrix::from_fn(n, n, |_, _| rand());
            let p = &l * l.transpose() + DMatrix::identity(n, n) * 0.1;
            let c = DVector::from_fn(n, |_, _| 3.0 * rand());
            let rows: Vec<(DVector<f64>, f64)> = (0..11)
                .map(|_| (DVector::from_fn(n, |_, _| rand()), rand() + 0.6))
                .collect();
            match solve_qp(&p, &c, &rows, 200) {
                Ok(s) => {
                    solved += 1;
                    assert_kkt(&p, &c, &rows, &s);
                }
                Err(QpError::Infeasible { certificate: y, .. }) => {
                    infeasible += 1;
                    // Farkas: y ≥ 0, Σ yᵢ rᵢ = 0, Σ yᵢ bᵢ < 0
                    let mut combination = DVector::zeros(n);
                    let mut offset = 0.0;
                    for ((r, b), yi) in rows.iter().zip(&y) {
                        assert!(*yi >= 0.0);
                        combination += r * *yi;
                        offset += yi * b;
                    }
                    let weight: f64 = y.iter().sum();
                    assert!(
                        combination.norm() < 1e-9 * weight,
                        "{:e}",
                        combination.norm()
                    );
                    assert!(offset < -1e-12 * weight, "Σ yᵢ bᵢ = {offset:e}");
                }
                Err(e) => panic!("{e}"),
            }
        }
        eprintln!("{solved} solved, {infeasible} infeasible");
        assert!(
            solved > 50 && infeasible > 10,
            "{solved} solved, {infeasible} infeasible"
        );
    }

    #[test]
    fn contradictory_rows_are_infeasible_and_bad_input_is_typed() {
        let p = DMatrix::identity(1, 1);
        let c = v(&[0.0]);
        let rows = [(v(&[1.0]), -1.0), (v(&[-1.0]), -1.0)];
        assert!(matches!(
            solve_qp(&p, &c, &rows, 10),
            Err(QpError::Infeasible { .. })
        ));
        let not_convex = DMatrix::from_row_slice(1, 1, &[-1.0]);
        assert_eq!(
            solve_qp(&not_convex, &c, &[], 10),
            Err(QpError::NotStrictlyConvex)
        );
        let nan = [(v(&[f64::NAN]), 1.0)];
        assert_eq!(solve_qp(&p, &c, &nan, 10), Err(QpError::NotStrictlyConvex));
    }
}
