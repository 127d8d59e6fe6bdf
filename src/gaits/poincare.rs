//! Poincaré map of one running step and passive periodic gaits (paper section 4.1).
//!
//! Section: just after touchdown and relabeling. The section state `x` is the stance state
//! `[q; q̇]` without the coordinates the touchdown always fixes (for the paper's biped,
//! `x = [q1, q2, q̇1, q̇2, ḃ]` with `b = b0`). `P(x)` runs one passive step.
//!
//! The passive system conserves energy and a periodic gait must lose none at touchdown,
//! so fixed points come in families: `P(x) − x = 0` alone has a rank-deficient Jacobian.
//! We fix the family's parameter to be the forward speed `v = step length / step duration`
//! and solve the overdetermined system `[P(x) − x; w (v(x) − v*)] = 0` by
//! Levenberg–Marquardt. Its Jacobian `∂P/∂x` (also the multipliers') comes from the step's
//! variational equations ([`crate::sim::variational`]) by default, or from central differences
//! ([`JacobianMethod`]).

use crate::model::phase::Phase;
use crate::model::robot::Robot;
use crate::numerics::integrate::State;
use crate::sim::hybrid::{Failure, Hybrid, NoRecord, Passive};
use nalgebra::{DMatrix, DVector, SVector};

/// One passive step seen from the section.
#[derive(Clone, Debug, PartialEq)]
pub struct StepSummary {
    /// The section state after the step.
    pub x_next: Vec<f64>,
    /// Stance duration, s.
    pub stance_duration: f64,
    /// Flight duration, s.
    pub flight_duration: f64,
    /// Horizontal distance between successive stance feet, m.
    pub step_length: f64,
    /// Forward speed: step length / step duration, m/s.
    pub speed: f64,
    /// Energy at the start of the step, J.
    pub energy_start: f64,
    /// Energy after the next touchdown, J.
    pub energy_end: f64,
    /// Smallest stance leg length (the stance coordinate `b`), m.
    pub min_leg_length: f64,
    /// Smallest ground normal force in the stance (at the integrator's accepted steps; the
    /// finite-time reports refine theirs over continuous time), N.
    pub min_normal_force: f64,
    /// Right-hand-side evaluations used.
    pub rhs_evals: usize,
}

/// Why a gait search failed.
#[derive(Clone, Debug, PartialEq)]
pub enum GaitError {
    /// A step from an iterate failed.
    StepFailed {
        /// The section state.
        x: Vec<f64>,
        /// What happened.
        failure: Failure,
    },
    /// The solver did not converge.
    NoConvergence {
        /// Best residual ‖P(x) − x‖ reached (with the speed error folded in).
        residual: f64,
        /// Iterations used.
        iterations: usize,
        /// Best iterate.
        x: Vec<f64>,
    },
}

impl std::fmt::Display for GaitError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            GaitError::StepFailed { failure, .. } => {
                write!(f, "a step failed during the search: {failure}")
            }
            GaitError::NoConvergence {
                residual,
                iterations,
                ..
            } => {
                write!(f, "the gait search did not converge: residual {residual:.3e} after {iterations} iterations")
            }
        }
    }
}

impl std::error::Error for GaitError {}

/// A periodic passive gait.
#[derive(Clone, Debug, PartialEq)]
pub struct Gait {
    /// The fixed point `x*`.
    pub x: Vec<f64>,
    /// ‖P(x*) − x*‖.
    pub residual: f64,
    /// The step from `x*`.
    pub step: StepSummary,
    /// Eigenvalues of ∂P/∂x at `x*` (re, im).
    pub multipliers: Vec<(f64, f64)>,
    /// Largest modulus among them.
    pub max_abs_multiplier: f64,
    /// `∂P/∂x` at `x*` (by [`SearchOptions::jacobian`]), whose Floquet modes
    /// [`crate::numerics::floquet`] gives.
    pub jacobian: DMatrix<f64>,
    /// Solver iterations.
    pub iterations: usize,
}

impl Gait {
    /// The gait at fixed point `x` with its step, residual and `∂P/∂x`; the multipliers are
    /// that Jacobian's eigenvalues, largest modulus first.
    pub fn new(
        x: Vec<f64>,
        residual: f64,
        step: StepSummary,
        jacobian: DMatrix<f64>,
        iterations: usize,
    ) -> Gait {
        let eig = jacobian.clone().complex_eigenvalues();
        let mut multipliers: Vec<(f64, f64)> = eig.iter().map(|c| (c.re, c.im)).collect();
        multipliers.sort_by(|a, b| (b.0.hypot(b.1)).total_cmp(&a.0.hypot(a.1)));
        let max_abs_multiplier = multipliers
            .iter()
            .map(|(re, im)| re.hypot(*im))
            .fold(0.0, f64::max);
        Gait {
            x,
            residual,
            step,
            multipliers,
            max_abs_multiplier,
            jacobian,
            iterations,
        }
    }
}

/// A search that stalls (no Levenberg–Marquardt step improves) within this factor of
/// [`SearchOptions::residual_tol`], or within 100 rtol (1 + |x|) of the integration's
/// accuracy, has converged as far as the integration allows.
pub const STALL_FACTOR: f64 = 10.0;

/// One Levenberg–Marquardt step for the residual `r` with Jacobian `jac` at `x`: solves
/// `(JᵀJ + λ diag(JᵀJ)) Δx = −Jᵀr` for `λ` = `lambda`, 10 `lambda`, … (`tries` values) and
/// returns the first `x + Δx` at which `trial` gives a smaller residual norm than `|r|`, with
/// what `trial` returned there; `lambda` is left a tenth of the accepted value (at least
/// 1e-12), or as large as tried when none improves (then `None`).
pub fn damped_step<T>(
    jac: &DMatrix<f64>,
    r: &DVector<f64>,
    x: &[f64],
    lambda: &mut f64,
    tries: usize,
    mut trial: impl FnMut(&[f64]) -> Option<(f64, T)>,
) -> Option<(Vec<f64>, T)> {
    let n = x.len();
    let jtj = jac.transpose() * jac;
    let jtr = jac.transpose() * r;
    for _ in 0..tries {
        let mut a = jtj.clone();
        for i in 0..n {
            a[(i, i)] += *lambda * jtj[(i, i)].max(1e-12);
        }
        if let Some(dx) = a.lu().solve(&(-&jtr)) {
            let xn: Vec<f64> = x.iter().zip(dx.iter()).map(|(a, b)| a + b).collect();
            if let Some((norm, t)) = trial(&xn) {
                if norm < r.norm() {
                    *lambda = (*lambda / 10.0).max(1e-12);
                    return Some((xn, t));
                }
            }
        }
        *lambda *= 10.0;
    }
    None
}

/// How `∂P/∂x` is computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum JacobianMethod {
    /// The step's variational equations with the saltation at its events: one recorded
    /// step ([`crate::sim::variational`]).
    Variational,
    /// Central differences of whole steps: `2 n` more steps, relative step
    /// [`SearchOptions::fd_step`].
    CentralDifferences,
}

/// Search settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SearchOptions {
    /// Target ‖P(x) − x‖.
    pub residual_tol: f64,
    /// Largest number of LM iterations.
    pub max_iterations: usize,
    /// How the Jacobians are computed.
    pub jacobian: JacobianMethod,
    /// Relative finite-difference step for Jacobians by central differences.
    pub fd_step: f64,
    /// Weight of the speed equation.
    pub speed_weight: f64,
}

impl Default for SearchOptions {
    /// Residual 1e-10, 60 iterations, variational Jacobians (FD step 1e-6 for central
    /// differences), speed weight 1.
    fn default() -> SearchOptions {
        SearchOptions {
            residual_tol: 1e-10,
            max_iterations: 60,
            jacobian: JacobianMethod::Variational,
            fd_step: 1e-6,
            speed_weight: 1.0,
        }
    }
}

/// The Poincaré map of a running robot.
pub struct PoincareMap<'a, R, const NS: usize, const US: usize, const NF: usize, const UF: usize>
where
    R: Robot<NS, US, NF, UF>,
{
    /// The simulator.
    pub robot: &'a Hybrid<R, NS, US, NF, UF>,
    free: Vec<usize>,
    fixed: [f64; NS],
}

impl<'a, R, const NS: usize, const US: usize, const NF: usize, const UF: usize>
    PoincareMap<'a, R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    /// The map of `robot`, with the section fixed by its touchdown event.
    pub fn new(robot: &'a Hybrid<R, NS, US, NF, UF>) -> Self {
        let (is_fixed, fixed) = robot.section_fixed();
        let free = (0..2 * NS).filter(|&i| i >= NS || !is_fixed[i]).collect();
        PoincareMap { robot, free, fixed }
    }

    /// Dimension of the section state.
    pub fn dim(&self) -> usize {
        self.free.len()
    }

    /// Names of the section state's components (`q1`, `q2`, `q1_dot`, ...).
    pub fn names(&self) -> Vec<String> {
        self.free
            .iter()
            .map(|&i| {
                if i < NS {
                    R::Stance::COORDINATES[i].to_string()
                } else {
                    format!("{}_dot", R::Stance::COORDINATES[i - NS])
                }
            })
            .collect()
    }

    /// The stance state for a section state.
    pub fn state(&self, x: &[f64]) -> (SVector<f64, NS>, SVector<f64, NS>) {
        let mut q = SVector::<f64, NS>::from_column_slice(&self.fixed);
        let mut qd = SVector::<f64, NS>::zeros();
        for (k, &i) in self.free.iter().enumerate() {
            if i < NS {
                q[i] = x[k];
            } else {
                qd[i - NS] = x[k];
            }
        }
        (q, qd)
    }

    /// The section state of a stance state.
    pub fn section(&self, q: &SVector<f64, NS>, qd: &SVector<f64, NS>) -> Vec<f64> {
        self.free
            .iter()
            .map(|&i| if i < NS { q[i] } else { qd[i - NS] })
            .collect()
    }

    /// The stance-state direction `[δq; δq̇]` of the section's `k`-th unit vector (zero in
    /// the coordinates the section fixes).
    pub fn unit_direction(&self, k: usize) -> State<NS, 2> {
        let mut d = State::<NS, 2>::zeros();
        d.as_mut_slice()[self.free[k]] = 1.0;
        d
    }

    /// The section components of a stance-state direction `[δq; δq̇]`.
    pub fn section_direction(&self, d: &State<NS, 2>) -> Vec<f64> {
        self.free.iter().map(|&i| d.as_slice()[i]).collect()
    }

    /// `P(x)`: one passive step.
    pub fn apply(&self, x: &[f64]) -> Result<StepSummary, Failure> {
        let (q, qd) = self.state(x);
        let s = self
            .robot
            .step(q, qd, &mut Passive, 0.0, 0.0, &mut NoRecord)?;
        Ok(self.summary(&s))
    }

    /// A step as seen from the section.
    pub fn summary(&self, s: &crate::sim::hybrid::Step<NS, NF>) -> StepSummary {
        let duration = s.stance_duration + s.flight_duration;
        StepSummary {
            x_next: self.section(&s.next.0, &s.next.1),
            stance_duration: s.stance_duration,
            flight_duration: s.flight_duration,
            step_length: s.step_vector.x,
            speed: s.step_vector.x / duration,
            energy_start: s.energy[0],
            energy_end: s.energy[2],
            min_leg_length: R::ROLES.spring.map_or(f64::NAN, |b| s.stance_min[b]),
            min_normal_force: s.min_normal_force,
            rhs_evals: s.stats.rhs_evals,
        }
    }

    /// `∂P/∂x` and `∂v/∂x` by central differences, with the step at `x`.
    pub fn jacobian(
        &self,
        x: &[f64],
        rel_step: f64,
    ) -> Result<(DMatrix<f64>, DVector<f64>, StepSummary), Failure> {
        let n = x.len();
        let center = self.apply(x)?;
        // rows: the next section state, then the speed
        let both = crate::numerics::jacobian::central_differences(
            x,
            n + 1,
            |_, xj| rel_step * xj.abs().max(1.0),
            |v| {
                let s = self.apply(v)?;
                Ok(s.x_next.iter().copied().chain([s.speed]).collect())
            },
        )?;
        let jac = both.rows(0, n).into_owned();
        let dv = both.row(n).transpose();
        Ok((jac, dv, center))
    }

    /// `∂P/∂x` and `∂v/∂x` from the step's variational equations ([`crate::sim::variational`]),
    /// with the step at `x`.
    pub fn variational_jacobian(
        &self,
        x: &[f64],
    ) -> Result<(DMatrix<f64>, DVector<f64>, StepSummary), Failure> {
        let n = x.len();
        let start: Vec<State<NS, 2>> = (0..n).map(|k| self.unit_direction(k)).collect();
        let dirs = crate::sim::variational::Directions {
            start,
            stance_input: &|_, _| SVector::zeros(),
            flight_input: &|_| SVector::zeros(),
            breakpoints: Vec::new(),
            stance_marks: Vec::new(),
            mark_minimum_of: None,
            flight_marks: Vec::new(),
        };
        let sens =
            self.robot
                .step_sensitivity(self.state(x), &mut Passive, SVector::zeros(), &dirs)?;
        let summary = self.summary(&sens.step);
        let mut jac = DMatrix::zeros(n, n);
        let mut dv = DVector::zeros(n);
        let duration = sens.step.stance_duration + sens.step.flight_duration;
        for k in 0..n {
            jac.set_column(k, &DVector::from_vec(self.section_direction(&sens.next[k])));
            let d_duration = sens.stance_duration[k] + sens.flight_duration[k];
            dv[k] = (sens.step_vector[k].x - summary.speed * d_duration) / duration;
        }
        Ok((jac, dv, summary))
    }

    /// `∂P/∂x` and `∂v/∂x` by `opts.jacobian`, with the step at `x`. Where the step is not
    /// differentiable (a grazing event: [`Failure::NotDifferentiable`]) the variational
    /// method falls back to central differences, which still give a slope across it.
    pub fn jacobian_with(
        &self,
        x: &[f64],
        opts: &SearchOptions,
    ) -> Result<(DMatrix<f64>, DVector<f64>, StepSummary), Failure> {
        match opts.jacobian {
            JacobianMethod::Variational => match self.variational_jacobian(x) {
                Err(Failure::NotDifferentiable { .. }) => self.jacobian(x, opts.fd_step),
                other => other,
            },
            JacobianMethod::CentralDifferences => self.jacobian(x, opts.fd_step),
        }
    }
}

/// The hip's sink rates at touchdown (m/s) that [`PoincareMap::seeds`] tries: 0 … 1.8 in
/// steps of 0.2, flights up to about 2 · 1.8 / g ≈ 0.37 s.
pub const SHORT_FLIGHT_SINKS: [f64; 10] = [0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.4, 1.6, 1.8];

/// The sink rates (m/s) that seed the branches with long flights (`SectionMap::branches_at`):
/// 2 … 8 in steps of 0.5, ballistic flights of about 2w/g ≈ 0.4 … 1.6 s.
pub const LONG_FLIGHT_SINKS: [f64; 13] = [
    2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0, 5.5, 6.0, 6.5, 7.0, 7.5, 8.0,
];

/// Why no gait could be reported at a requested speed.
#[derive(Clone, Debug, PartialEq)]
pub struct NoGait {
    /// The requested speed.
    pub requested: f64,
    /// The speeds the family found covers, if a family was found at all.
    pub range: Option<(f64, f64)>,
    /// The gait nearest in speed.
    pub nearest: Option<Gait>,
    /// The speeds at which seeds were tried, m/s.
    pub searched: Vec<f64>,
    /// The model file declares that the robot has no passive gait (nothing was searched).
    pub declared_none: bool,
}

impl std::fmt::Display for NoGait {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.declared_none {
            return write!(f, "the model file declares that this robot has no passive gait (`passive = false` in [robot.gait]); run it from its touchdown pose with `stride simulate --start pose`");
        }
        match self.range {
            Some((lo, hi)) => write!(
                f,
                "no passive gait at {:.3} m/s: the gait family found covers {lo:.3} to {hi:.3} m/s",
                self.requested
            ),
            None => {
                let (lo, hi) = self
                    .searched
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                        (a.min(v), b.max(v))
                    });
                if self.searched.is_empty() {
                    write!(f, "no passive gait found near {:.3} m/s", self.requested)
                } else {
                    write!(
                        f,
                        "no passive gait found: seeds at {} speeds from {lo:.2} to {hi:.2} m/s (touchdown leans 0 to 0.60 rad, {SEEDS_PER_SPEED_HINT}) converged nowhere",
                        self.searched.len()
                    )
                }
            }
        }
    }
}

impl std::error::Error for NoGait {}

impl NoGait {
    /// The refusal for a robot whose model file declares no passive gait.
    pub fn declared(requested: f64) -> NoGait {
        NoGait {
            requested,
            range: None,
            nearest: None,
            searched: Vec::new(),
            declared_none: true,
        }
    }
}

const SEEDS_PER_SPEED_HINT: &str =
    "hip sink rates 0 to 1.8 m/s and swing rates along the null space of the hip's Jacobian";

/// Speeds scanned for a first gait when none is known: 0.5 to 12 m/s in steps of 0.5, then
/// 0 (hopping in place).
pub fn scan_speeds() -> Vec<f64> {
    (1..=24).map(|i| 0.5 * i as f64).chain([0.0]).collect()
}

/// Why a gait family ends where it does.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FamilyEnd {
    /// The flight time goes to zero (the gait becomes a walk-like bounce).
    FlightVanishes,
    /// The stance leg's spring coordinate goes to zero.
    LegCollapses,
    /// The ground would have to pull on the foot.
    ContactLost,
    /// The continuation could not go on (a turning point or a failed step nearby).
    Stalled,
}

impl FamilyEnd {
    /// Why the family ends at `last` (the last gait found towards that end): the flight is
    /// under 2 % of the step period, or the spring coordinate's minimum under 0.02 (m), or
    /// the ground pulls more than 1 % of the weight (the simulator's contact tolerance);
    /// else the continuation stalled.
    pub fn of(last: &Gait, weight: f64) -> FamilyEnd {
        if last.step.flight_duration
            < 0.02 * (last.step.stance_duration + last.step.flight_duration)
        {
            FamilyEnd::FlightVanishes
        } else if last.step.min_leg_length.is_finite() && last.step.min_leg_length < 0.02 {
            FamilyEnd::LegCollapses
        } else if last.step.min_normal_force < -0.01 * weight {
            FamilyEnd::ContactLost
        } else {
            FamilyEnd::Stalled
        }
    }

    /// A few words for people.
    pub fn describe(&self) -> &'static str {
        match self {
            FamilyEnd::FlightVanishes => "the flight time goes to zero",
            FamilyEnd::LegCollapses => {
                "the stance leg collapses (its spring coordinate goes to zero)"
            }
            FamilyEnd::ContactLost => "the ground would have to pull on the foot",
            FamilyEnd::Stalled => "the continuation stalls",
        }
    }
}

/// A passive gait family, ordered by speed (by `SectionMap::family_through`; along its curve
/// by `SectionMap::family_arclength`), with why it ends at each side.
#[derive(Clone, Debug)]
pub struct Family {
    /// The gaits, slowest first.
    pub gaits: Vec<Gait>,
    /// Why the family ends at its slow end.
    pub low_end: FamilyEnd,
    /// Why it ends at its fast end.
    pub high_end: FamilyEnd,
}

impl Family {
    /// The speeds it covers (NaN for an empty family).
    pub fn range(&self) -> (f64, f64) {
        if self.gaits.is_empty() {
            return (f64::NAN, f64::NAN);
        }
        let speeds = self.gaits.iter().map(|g| g.step.speed);
        (
            speeds.clone().fold(f64::INFINITY, f64::min),
            speeds.fold(f64::NEG_INFINITY, f64::max),
        )
    }

    /// The gait nearest to the middle of the family's speed range.
    pub fn middle(&self) -> &Gait {
        let (lo, hi) = self.range();
        let mid = 0.5 * (lo + hi);
        self.gaits
            .iter()
            .min_by(|a, b| {
                (a.step.speed - mid)
                    .abs()
                    .total_cmp(&(b.step.speed - mid).abs())
            })
            .expect("a family has at least one gait")
    }
}

impl<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>
    PoincareMap<'_, R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    /// Section states that seed the gait search at `speed`, best first (by how close `P(x)`
    /// comes to `x` and its speed to `speed`).
    ///
    /// Positions: the model file's touchdown poses for leans `alpha` = 0 … 0.60 rad, with the
    /// coordinates the touchdown fixes at their values. Velocities: the fall point (hip) moving
    /// at `(speed, −w)` for sink rates `w` = 0 … 1.8 m/s (the least-norm solution through the
    /// hip's Jacobian), plus a grid along that Jacobian's null space (swing rates) in units of
    /// `speed / L`, `L` the foot-to-hip distance.
    pub fn seeds(&self, speed: f64) -> Vec<(f64, Vec<f64>)> {
        self.seeds_sinking(speed, &SHORT_FLIGHT_SINKS)
    }

    /// [`PoincareMap::seeds`] with the hip sinking at the touchdown at each of `sink_rates`
    /// (m/s) instead of [`SHORT_FLIGHT_SINKS`]: [`LONG_FLIGHT_SINKS`] seeds the branches
    /// with long flights.
    pub fn seeds_sinking(&self, speed: f64, sink_rates: &[f64]) -> Vec<(f64, Vec<f64>)> {
        use rayon::prelude::*;
        let model = &self.robot.model;
        let (is_fixed, fixed) = self.robot.section_fixed();
        let mut candidates: Vec<Vec<f64>> = Vec::new();
        for ai in 0..13 {
            let alpha = 0.05 * ai as f64;
            let mut q = R::seed_pose(model, alpha);
            for i in 0..NS {
                if is_fixed[i] {
                    q[i] = fixed[i];
                }
            }
            let zero = SVector::<f64, NS>::zeros();
            let Some(hip) = R::Stance::point(model, &q, &zero, R::ROLES.fall_point) else {
                continue;
            };
            let foot = R::Stance::position(model, &q, R::ROLES.stance_foot).unwrap_or_default();
            let leg = (hip.position - foot).norm();
            if !(hip.position.y > 0.0 && leg.is_finite() && leg > 0.0) {
                continue;
            }
            let j = DMatrix::from_fn(2, NS, |r, c| hip.jacobian[(r, c)]);
            let eig = (j.transpose() * &j).symmetric_eigen();
            let top = eig.eigenvalues.iter().copied().fold(0.0, f64::max);
            let null: Vec<DVector<f64>> = (0..NS)
                .filter(|&k| eig.eigenvalues[k].abs() <= 1e-9 * top.max(1e-300))
                .map(|k| eig.eigenvectors.column(k).into_owned())
                .collect();
            let Ok(pinv) = j.pseudo_inverse(1e-12) else {
                continue;
            };
            let per_dim: usize = match null.len() {
                0 => 1,
                1 => 11,
                2 => 5,
                _ => 3,
            };
            let unit = speed / leg;
            for &w in sink_rates {
                let base = &pinv * DVector::from_vec(vec![speed, -w]);
                let combos = per_dim.pow(null.len() as u32);
                for k in 0..combos {
                    let mut qd = base.clone();
                    let mut rest = k;
                    for n in &null {
                        let c = (rest % per_dim) as f64;
                        rest /= per_dim;
                        let amp = if per_dim == 1 {
                            0.0
                        } else {
                            -2.5 + 5.0 * c / (per_dim - 1) as f64
                        };
                        qd += n * (amp * unit);
                    }
                    let qd = SVector::<f64, NS>::from_iterator(qd.iter().copied());
                    candidates.push(self.section(&q, &qd));
                }
            }
        }
        let mut out: Vec<(f64, Vec<f64>)> = candidates
            .into_par_iter()
            .filter_map(|x| {
                let st = self.apply(&x).ok()?;
                let r = st
                    .x_next
                    .iter()
                    .zip(&x)
                    .map(|(a, b)| (a - b).powi(2))
                    .sum::<f64>()
                    .sqrt()
                    + (st.speed - speed).abs();
                r.is_finite().then_some((r, x))
            })
            .collect();
        out.sort_by(|a, b| a.0.total_cmp(&b.0));
        out
    }

    /// The section state of the model file's touchdown pose at lean `alpha` with the fall point
    /// (hip) moving at `(speed, 0)` (the least-norm velocities through its Jacobian): where
    /// `stride simulate --start pose` starts when no gait is wanted or none exists. `None` if the
    /// pose puts the hip at or below the ground or the state is not finite.
    pub fn pose_start(&self, speed: f64, alpha: f64) -> Option<Vec<f64>> {
        let model = &self.robot.model;
        let (is_fixed, fixed) = self.robot.section_fixed();
        let mut q = R::seed_pose(model, alpha);
        for i in 0..NS {
            if is_fixed[i] {
                q[i] = fixed[i];
            }
        }
        let zero = SVector::<f64, NS>::zeros();
        let hip = R::Stance::point(model, &q, &zero, R::ROLES.fall_point)?;
        if !(hip.position.y > 0.0) {
            return None;
        }
        let j = DMatrix::from_fn(2, NS, |r, c| hip.jacobian[(r, c)]);
        let qd = j.pseudo_inverse(1e-12).ok()? * DVector::from_vec(vec![speed, 0.0]);
        let qd = SVector::<f64, NS>::from_iterator(qd.iter().copied());
        let x = self.section(&q, &qd);
        x.iter().all(|v| v.is_finite()).then_some(x)
    }
}
