//! A stance controller that keeps its foot on the ground: the finite-time law's acceleration
//! tracked, at each sample, by a small quadratic program under the constraints a real foot and
//! real actuators impose (issue 12, part 2).
//!
//! The controller is sampled-data: every `T_s` ([`DEFAULT_SAMPLE_PERIOD`], 0.5 ms) it reads the
//! state, solves one QP and holds the input until the next sample, as a real robot does
//! ([`StanceControl::sample_period`]; [`Hybrid::stance`] restarts its integration at each
//! sample instant, so every segment is as smooth as a passive stance). The QP is solved by
//! the dense dual active-set method of [`crate::numerics::qp`] ([`QpSolver::ActiveSet`], the default:
//! exact up to rounding, with its optimality checked) or by the interior-point solver
//! Clarabel ([`QpSolver::Clarabel`]; one solver serves a stance's samples: set up at the
//! first, given each later sample's data in place, and set up anew where it does not solve a
//! sample). A test checks that both give the same inputs along a stance.
//!
//! At a state `(q, q̇)` the stance dynamics `M q̈ + h q̇ + G = B u` make the accelerations
//! affine in the input, `q̈(u) = a0 + A u` with `a0 = −M⁻¹ (h q̇ + G)` and `A = M⁻¹ B`, and so
//! is the ground's force on the foot, `F(u) = m (J_cm q̈(u) + J̇_cm q̇ + (0, g))`
//! ([`Hybrid::ground_force`]): tangential `F_t(u)`, normal `N(u)`. Everything here comes from
//! the generated dynamics of the controller's model; nothing is written for one robot.
//!
//! **Decision variable:** the stance inputs `u` (the stance phase's `INPUTS`, e.g. τ1, τ2, F1).
//!
//! **Objective:** `‖q̈(u) − q̈_law‖²_M + ρ ‖u‖²`, where `q̈_law = q̈(u_law)` is the
//! acceleration the paper's finite-time law (eqs. 13–23, [`FiniteTime`]) would produce at
//! this state with its input `u_law`. The norm is the mass matrix's (`eᵀ M e`): the metric
//! of kinetic energy, so angles and lengths weigh consistently and the objective equals
//! `(u − u_law)ᵀ Bᵀ M⁻¹ B (u − u_law)`. `ρ` is [`DEFAULT_REGULARIZATION`] (1e-8) times the
//! mean diagonal of `Bᵀ M⁻¹ B`: it only makes the problem strictly convex if `B` loses rank.
//!
//! **Constraints** (all linear in `u`; defaults in [`Constraints`]):
//! - ZMP inside the foot `[−L/2, L/2]` about the ankle. The ZMP is the ankle torque over N
//!   (`x_zmp = u_ankle / N`, the convention of [`crate::control::ftc`]), so `−(L/2) N ≤ u_ankle ≤
//!   (L/2) N`: symmetric, so the sign convention of the torque does not matter, and the
//!   constraint also forces `N ≥ 0`;
//! - `N ≥ n_min · m g` (a margin, fraction of the weight);
//! - friction cone `|F_t| ≤ μ N`;
//! - actuator limits `|u_i| ≤ u_max,i` (one limit for the torques, one for the forces: the
//!   model files declare none).
//!
//! A sample whose QP is infeasible, or whose solver stops without a solution, is a typed
//! [`SampleError`]; the stance then ends with [`Failure::NoInput`]. Numbers are checked
//! finite before the solver sees them.

use crate::control::ftc::{FiniteTime, Gains, Reference};
use crate::control::ControlError;
use crate::gaits::poincare::PoincareMap;
use crate::model::phase::{Dynamics, Phase};
use crate::model::robot::{Robot, Roles};
use crate::numerics::integrate::DenseStep;
use crate::numerics::linalg::solve_spd;
use crate::sim::hybrid::{split, Failure, Hybrid, Recorder, Sample, StanceControl};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::{SMatrix, SVector};

/// Default sample period `T_s`, s: 0.5 ms (2 kHz).
///
/// A held input is stable only if the law's fastest rate times `T_s` stays below 2: inside
/// its boundary layer the finite-time law makes `ṡ = −(K1 + K2 ε^(γ−1)) s`, and with the
/// paper's gains (k23 = 210, k13 = 90, ε = 1e-2, γ = 0.5) that rate is 2 190 s⁻¹, so 1 ms
/// (2.19) chatters: on a 2 % deviation of the paper's robot the leg force peaks at 453 N
/// instead of the continuous law's 41 N and 40 % of the samples would need the ground to
/// pull, while 0.5 ms (1.10) and 0.25 ms give the continuous law's peaks
/// (`tests/suite/constrained.rs`).
pub const DEFAULT_SAMPLE_PERIOD: f64 = 5e-4;
/// Default normal-force margin, as a fraction of the weight (0.05: the threshold below which
/// [`crate::control::ftc::ZmpSettings`] already calls a contact too light to carry a ZMP).
pub const DEFAULT_MIN_NORMAL_FRACTION: f64 = 0.05;
/// Default friction coefficient μ (0.8: rubber on dry concrete is about 0.6–0.9).
pub const DEFAULT_FRICTION: f64 = 0.8;
/// Default limit of every torque input, N m.
pub const DEFAULT_MAX_TORQUE: f64 = 50.0;
/// Default limit of every force input, N (2.5 times the paper robot's weight of 196 N).
pub const DEFAULT_MAX_FORCE: f64 = 500.0;
/// Default regularization ρ, relative to the mean diagonal of `Bᵀ M⁻¹ B`.
pub const DEFAULT_REGULARIZATION: f64 = 1e-8;
/// Default bound on the solver's iterations per sample (interior-point iterations of
/// Clarabel, whose own default this is, or active-set steps): 200. The 8 of 1 200 constrained runs of `stride regions` (1–6 %, 100 directions)
/// that end on a solver stop end there with a bound of 50 and of 200 alike: their sample does
/// not converge, it is not cut short.
pub const DEFAULT_MAX_ITERATIONS: u32 = 200;

/// The constraints the controller keeps at every sample.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Constraints {
    /// Foot length L, m (ankle at its middle).
    pub foot: f64,
    /// N ≥ this fraction of the weight (default [`DEFAULT_MIN_NORMAL_FRACTION`]).
    pub min_normal_fraction: f64,
    /// Friction coefficient μ (default [`DEFAULT_FRICTION`]).
    pub friction: f64,
    /// Largest |u| of a torque input, N m (default [`DEFAULT_MAX_TORQUE`]).
    pub max_torque: f64,
    /// Largest |u| of a force input, N (default [`DEFAULT_MAX_FORCE`]).
    pub max_force: f64,
}

impl Constraints {
    /// The defaults with a foot of length `foot`.
    pub fn with_foot(foot: f64) -> Constraints {
        Constraints {
            foot,
            min_normal_fraction: DEFAULT_MIN_NORMAL_FRACTION,
            friction: DEFAULT_FRICTION,
            max_torque: DEFAULT_MAX_TORQUE,
            max_force: DEFAULT_MAX_FORCE,
        }
    }
}

/// Which solver solves each sample's QP.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QpSolver {
    /// The dense dual active-set method of [`crate::numerics::qp`] (Goldfarb–Idnani).
    #[default]
    ActiveSet,
    /// Clarabel's interior-point method.
    Clarabel,
}

/// The controller's settings.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Settings {
    /// Sample period `T_s`, s (default [`DEFAULT_SAMPLE_PERIOD`]).
    pub sample_period: f64,
    /// The constraints.
    pub constraints: Constraints,
    /// ρ relative to the mean diagonal of `Bᵀ M⁻¹ B` (default [`DEFAULT_REGULARIZATION`]).
    pub regularization: f64,
    /// Solver iterations per sample (default [`DEFAULT_MAX_ITERATIONS`]).
    pub max_iterations: u32,
    /// The QP solver (default [`QpSolver::ActiveSet`], also for settings written before this
    /// field existed, although those ran Clarabel: its inputs equal the active set's to its
    /// tolerance).
    #[serde(default)]
    pub solver: QpSolver,
}

impl Settings {
    /// The defaults with a foot of length `foot`.
    pub fn with_foot(foot: f64) -> Settings {
        Settings {
            sample_period: DEFAULT_SAMPLE_PERIOD,
            constraints: Constraints::with_foot(foot),
            regularization: DEFAULT_REGULARIZATION,
            max_iterations: DEFAULT_MAX_ITERATIONS,
            solver: QpSolver::ActiveSet,
        }
    }

    /// Checks the settings; the message says what is wrong. A negative normal-force margin
    /// is allowed (the ground may then pull; only to test the controller without it).
    pub fn validate(&self) -> Result<(), ControlError> {
        let c = &self.constraints;
        let positive = |name: &'static str, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(ControlError::NotPositive { name, value })
            }
        };
        positive("the foot length", c.foot)?;
        positive("the friction coefficient", c.friction)?;
        positive("the torque limit", c.max_torque)?;
        positive("the force limit", c.max_force)?;
        if !(self.sample_period > 0.0 && self.sample_period <= 0.1) {
            return Err(ControlError::SamplePeriod {
                value: self.sample_period,
            });
        }
        if !(c.min_normal_fraction.is_finite() && c.min_normal_fraction < 1.0) {
            return Err(ControlError::NormalMargin {
                value: c.min_normal_fraction,
            });
        }
        if !(self.regularization.is_finite() && self.regularization >= 0.0) {
            return Err(ControlError::Regularization {
                value: self.regularization,
            });
        }
        if self.max_iterations == 0 {
            return Err(ControlError::NoIterations);
        }
        Ok(())
    }
}

/// Why a sample has no input.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum SampleError {
    /// No input keeps every constraint at this state (the solver found a certificate of
    /// primal infeasibility). `status` is the solver's.
    Infeasible {
        /// Time from the stance start, s.
        t: f64,
        /// The solver's status.
        status: String,
        /// The constraints (`zmp`, `normal`, `friction`, `limit`) whose removal alone makes
        /// the sample feasible: the ones in conflict with the rest.
        relieved_by: Vec<String>,
    },
    /// The solver stopped with neither a solution nor a certificate (iteration limit,
    /// numerical trouble).
    SolverFailed {
        /// Time from the stance start, s.
        t: f64,
        /// The solver's status.
        status: String,
    },
    /// The dynamics, the law or the solver gave a non-finite number.
    NonFinite {
        /// Time from the stance start, s.
        t: f64,
    },
}

impl std::fmt::Display for SampleError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SampleError::Infeasible {
                status,
                relieved_by,
                ..
            } => write!(
                f,
                "no input keeps the ZMP in the foot, N above its margin, the friction cone and the actuator limits (solver: {status}; feasible without: {})",
                if relieved_by.is_empty() { "none alone".to_string() } else { relieved_by.join(", ") }
            ),
            SampleError::SolverFailed { status, .. } => {
                write!(f, "the QP solver stopped without a solution ({status})")
            }
            SampleError::NonFinite { .. } => {
                f.write_str("the dynamics or the finite-time law gave a non-finite number")
            }
        }
    }
}

impl std::error::Error for SampleError {}

/// How far each constraint is violated (positive) or kept (zero or negative) at an instant,
/// in its own units.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Violations {
    /// `|u_ankle| − (L/2) N`, N m: the ankle moment beyond what the foot's edge carries.
    pub zmp_moment: f64,
    /// `n_min m g − N`, N.
    pub normal: f64,
    /// `|F_t| − μ N`, N.
    pub friction: f64,
    /// `max_i |u_i| / u_max,i − 1` (a fraction of the limit).
    pub limit: f64,
}

impl Violations {
    /// Nothing measured yet: every entry −∞ (so that [`Violations::worst`] takes the other).
    pub const NONE: Violations = Violations {
        zmp_moment: f64::NEG_INFINITY,
        normal: f64::NEG_INFINITY,
        friction: f64::NEG_INFINITY,
        limit: f64::NEG_INFINITY,
    };

    /// The larger of each entry.
    pub fn worst(&self, o: &Violations) -> Violations {
        Violations {
            zmp_moment: self.zmp_moment.max(o.zmp_moment),
            normal: self.normal.max(o.normal),
            friction: self.friction.max(o.friction),
            limit: self.limit.max(o.limit),
        }
    }

    /// Whether every entry is at most `tol` (in each one's units).
    pub fn within(&self, tol: f64) -> bool {
        self.zmp_moment <= tol && self.normal <= tol && self.friction <= tol && self.limit <= tol
    }
}

/// Which constraints bind at a sample (the QP's slack is at the solver's tolerance).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Binding {
    /// The ZMP is at the toe or the heel.
    pub zmp: bool,
    /// N is at its margin.
    pub normal: bool,
    /// The ground force is on the friction cone.
    pub friction: bool,
    /// Some input is at its limit.
    pub limit: bool,
}

/// How many samples each constraint bound at.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct BindingCounts {
    /// Samples with the ZMP at the foot's edge.
    pub zmp: usize,
    /// Samples with N at its margin.
    pub normal: usize,
    /// Samples on the friction cone.
    pub friction: usize,
    /// Samples with an input at its limit.
    pub limit: usize,
    /// Samples in all.
    pub samples: usize,
}

impl BindingCounts {
    /// Adds one sample.
    pub fn add(&mut self, b: &Binding) {
        self.zmp += b.zmp as usize;
        self.normal += b.normal as usize;
        self.friction += b.friction as usize;
        self.limit += b.limit as usize;
        self.samples += 1;
    }

    /// The sums of two counts.
    pub fn plus(&self, o: &BindingCounts) -> BindingCounts {
        BindingCounts {
            zmp: self.zmp + o.zmp,
            normal: self.normal + o.normal,
            friction: self.friction + o.friction,
            limit: self.limit + o.limit,
            samples: self.samples + o.samples,
        }
    }
}

/// What one sample's QP gave (all in the controller's model).
#[derive(Clone, Debug, PartialEq)]
pub struct SampleRecord<const US: usize> {
    /// Time from the stance start, s.
    pub t: f64,
    /// The input held until the next sample.
    pub u: SVector<f64, US>,
    /// The finite-time law's input at this state.
    pub u_law: SVector<f64, US>,
    /// Normal force under `u`, N.
    pub normal: f64,
    /// Tangential force under `u`, N.
    pub tangential: f64,
    /// The constraints' violations under `u` (≤ solver tolerance when solved).
    pub violations: Violations,
    /// The constraints' violations the law's input would have had.
    pub law_violations: Violations,
    /// Which constraints bind.
    pub binding: Binding,
    /// The solver's iterations.
    pub iterations: u32,
}

/// The violations of input `u` with ground force `(f_t, n)`.
fn violations<const US: usize>(
    c: &Constraints,
    ankle: usize,
    limits: &[f64; US],
    weight: f64,
    u: &SVector<f64, US>,
    f_t: f64,
    n: f64,
) -> Violations {
    Violations {
        zmp_moment: u[ankle].abs() - 0.5 * c.foot * n,
        normal: c.min_normal_fraction * weight - n,
        friction: f_t.abs() - c.friction * n,
        limit: (0..US)
            .map(|i| u[i].abs() / limits[i] - 1.0)
            .fold(f64::NEG_INFINITY, f64::max),
    }
}

/// The ankle input's index from the robot's roles, or why the controller cannot run.
pub(crate) fn ankle_input(roles: &Roles, name: &str) -> Result<usize, ControlError> {
    roles
        .ankle_torque
        .ok_or_else(|| ControlError::ConstrainedNoFlatFoot { model: name.into() })
}

/// The constrained controller for one stance (the finite-time law started at its first state).
pub struct Constrained<'a, R, const NS: usize, const US: usize, const NF: usize, const UF: usize>
where
    R: Robot<NS, US, NF, UF>,
{
    law: FiniteTime<'a, R, NS, US, NF, UF>,
    belief: &'a Hybrid<R, NS, US, NF, UF>,
    settings: Settings,
    solver_settings: DefaultSettings<f64>,
    /// The full QP's solver, set up at the first sample and given each later sample's data
    /// (same sizes and dense sparsity pattern: no new setup, ordering or allocation).
    solver: std::cell::RefCell<Option<DefaultSolver<f64>>>,
    ankle: usize,
    limits: [f64; US],
    weight: f64,
    held: SVector<f64, US>,
    /// Every sample's record, in time order.
    pub log: Vec<SampleRecord<US>>,
    /// The error of the sample that had no input, if one had none.
    pub error: Option<SampleError>,
}

impl<'a, R, const NS: usize, const US: usize, const NF: usize, const UF: usize>
    Constrained<'a, R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    /// Starts a stance at `(q0, q̇0)`. `belief` is the controller's model as a simulator
    /// (its dynamics, total mass and gravity make the QP); `gains` must have been validated.
    /// Refuses a robot without an ankle torque, and invalid settings.
    pub fn start(
        reference: &'a Reference<R, NS, US, NF, UF>,
        belief: &'a Hybrid<R, NS, US, NF, UF>,
        gains: &'a Gains,
        settings: &Settings,
        q0: &SVector<f64, NS>,
        qd0: &SVector<f64, NS>,
    ) -> Result<Self, ControlError> {
        Self::start_with_roles(reference, belief, gains, settings, &R::ROLES, q0, qd0)
    }

    /// [`Constrained::start`] with the roles given (the robot's are [`Robot::ROLES`]).
    pub fn start_with_roles(
        reference: &'a Reference<R, NS, US, NF, UF>,
        belief: &'a Hybrid<R, NS, US, NF, UF>,
        gains: &'a Gains,
        settings: &Settings,
        roles: &Roles,
        q0: &SVector<f64, NS>,
        qd0: &SVector<f64, NS>,
    ) -> Result<Self, ControlError> {
        let ankle = ankle_input(roles, R::NAME)?;
        settings.validate()?;
        let c = &settings.constraints;
        let limits = std::array::from_fn(|i| {
            if roles.stance_torque.get(i).copied().unwrap_or(true) {
                c.max_torque
            } else {
                c.max_force
            }
        });
        let solver_settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .max_iter(settings.max_iterations)
            // no presolve, so that later samples may update the data in place
            .presolve_enable(false)
            .build()
            .map_err(|e| ControlError::SolverSettings {
                message: e.to_string(),
            })?;
        Ok(Constrained {
            law: FiniteTime::start(reference, &belief.model, gains, q0, qd0),
            belief,
            settings: *settings,
            solver_settings,
            solver: std::cell::RefCell::new(None),
            ankle,
            limits,
            weight: belief.total_mass() * belief.gravity(),
            held: SVector::zeros(),
            log: Vec::new(),
            error: None,
        })
    }

    /// The finite-time law this controller tracks.
    pub fn law(&self) -> &FiniteTime<'a, R, NS, US, NF, UF> {
        &self.law
    }

    /// The input held now.
    pub fn held(&self) -> SVector<f64, US> {
        self.held
    }

    /// The violations of input `u` at `(q, q̇)` with the plant `plant` (for checks of the
    /// trajectory between samples).
    pub(crate) fn violations_on(
        &self,
        plant: &Hybrid<R, NS, US, NF, UF>,
        q: &SVector<f64, NS>,
        qd: &SVector<f64, NS>,
        u: &SVector<f64, US>,
    ) -> Option<(Violations, f64)> {
        let qdd = plant.stance_acceleration(q, qd, u)?;
        let f = plant.ground_force(q, qd, &qdd);
        let v = violations(
            &self.settings.constraints,
            self.ankle,
            &self.limits,
            self.weight,
            u,
            f.x,
            f.y,
        );
        Some((v, f.y))
    }

    /// Solves the sample at `(t, q, q̇)`: the input to hold and its record.
    pub fn solve(
        &self,
        t: f64,
        q: &SVector<f64, NS>,
        qd: &SVector<f64, NS>,
    ) -> Result<SampleRecord<US>, SampleError> {
        let nonfinite = SampleError::NonFinite { t };
        let qp = self.sample_qp(t, q, qd)?;
        let (status, x, iterations) = self.qp(&qp.p, &qp.lin, &qp.rows);
        if infeasible(status) {
            return Err(SampleError::Infeasible {
                t,
                status: format!("{status:?}"),
                relieved_by: self.relieved_by(&qp),
            });
        }
        if !solved(status) {
            return Err(SampleError::SolverFailed {
                t,
                status: format!("{status:?}"),
            });
        }
        if x.len() != US || !all_finite(&x) {
            return Err(nonfinite);
        }
        let u = SVector::<f64, US>::from_iterator(x.iter().copied());
        let (u_law, force) = (qp.u_law, &qp.force);
        let (ft, n) = force.at(&u);
        let (ft_law, n_law) = force.at(&u_law);
        let c = &self.settings.constraints;
        let viol = |u: &SVector<f64, US>, ft: f64, n: f64| {
            violations(c, self.ankle, &self.limits, self.weight, u, ft, n)
        };
        Ok(SampleRecord {
            t,
            u,
            u_law,
            normal: n,
            tangential: ft,
            violations: viol(&u, ft, n),
            law_violations: viol(&u_law, ft_law, n_law),
            binding: binding(&qp.rows, &u),
            iterations,
        })
    }

    /// The sample's QP at `(t, q, q̇)`: the objective `(u − u_law)ᵀ H (u − u_law) + ρ |u|²`
    /// with `H = Aᵀ M A` (the law's input `u_law` in the acceleration's metric), and the
    /// rows `A_c u ≤ b_c` (ZMP in the foot, normal force margin, friction cone, input limits).
    fn sample_qp(
        &self,
        t: f64,
        q: &SVector<f64, NS>,
        qd: &SVector<f64, NS>,
    ) -> Result<SampleQp<US>, SampleError> {
        let nonfinite = SampleError::NonFinite { t };
        let d: Dynamics<NS, US> = R::Stance::dynamics(&self.belief.model, q, qd);
        let u_law = self.law.signals_given(t, q, qd, &d).u;
        let (a, force) = self.affine_in_input(q, qd, &d).ok_or(nonfinite.clone())?;
        let h = a.transpose() * d.mass * a;
        let rho = self.settings.regularization * h.trace() / US as f64;
        let p = (h + SMatrix::<f64, US, US>::identity() * rho) * 2.0;
        let lin = -(h * u_law) * 2.0;
        let rows = self.rows(&force);
        if !(all_finite(p.as_slice())
            && all_finite(lin.as_slice())
            && all_finite(u_law.as_slice())
            && rows
                .iter()
                .all(|(r, b)| all_finite(r.as_slice()) && b.is_finite()))
        {
            return Err(nonfinite);
        }
        Ok(SampleQp {
            u_law,
            p,
            lin,
            rows,
            force,
        })
    }

    /// `q̈(u) = a0 + A u` and the ground force `F(u) = f0 + Fu u` at `(q, q̇)`: `A`, and the
    /// force's tangential and normal parts (`None` where `M` is not positive definite).
    fn affine_in_input(
        &self,
        q: &SVector<f64, NS>,
        qd: &SVector<f64, NS>,
        d: &Dynamics<NS, US>,
    ) -> Option<(SMatrix<f64, NS, US>, ForceInInput<US>)> {
        let a0 = solve_spd(&d.mass, &(-(d.coriolis * qd) - d.gravity))?;
        let mut a = SMatrix::<f64, NS, US>::zeros();
        for i in 0..US {
            let col = solve_spd(&d.mass, &d.input.column(i).into_owned())?;
            a.set_column(i, &col);
        }
        let f0 = self.belief.ground_force(q, qd, &a0);
        let mut fu = SMatrix::<f64, 2, US>::zeros();
        for i in 0..US {
            let col = self.belief.ground_force(q, qd, &(a0 + a.column(i))) - f0;
            fu.set_column(i, &col);
        }
        let force = ForceInInput {
            tangential: (f0.x, fu.row(0).transpose()),
            normal: (f0.y, fu.row(1).transpose()),
        };
        Some((a, force))
    }

    /// The rows `r·u ≤ b`: the ZMP within half the foot either side (rows 0, 1), the normal
    /// force's margin (2), the friction cone (3, 4), then each input's limit both ways.
    fn rows(&self, force: &ForceInInput<US>) -> Vec<(SVector<f64, US>, f64)> {
        let c = &self.settings.constraints;
        let half = 0.5 * c.foot;
        let ((t0, tu), (n0, nu)) = (force.tangential, force.normal);
        let e_a = SVector::<f64, US>::from_fn(|i, _| (i == self.ankle) as u8 as f64);
        let mut rows: Vec<(SVector<f64, US>, f64)> = vec![
            (e_a - nu * half, half * n0),
            (-e_a - nu * half, half * n0),
            (-nu, n0 - c.min_normal_fraction * self.weight),
            (tu - nu * c.friction, c.friction * n0 - t0),
            (-tu - nu * c.friction, c.friction * n0 + t0),
        ];
        for i in 0..US {
            let e = SVector::<f64, US>::from_fn(|r, _| (r == i) as u8 as f64);
            rows.push((e, self.limits[i]));
            rows.push((-e, self.limits[i]));
        }
        rows
    }

    /// Which constraint, dropped alone, makes an infeasible sample feasible.
    fn relieved_by(&self, qp: &SampleQp<US>) -> Vec<String> {
        let kinds: [(&str, &[usize]); 4] = [
            ("zmp", &[0, 1]),
            ("normal", &[2]),
            ("friction", &[3, 4]),
            ("limit", &[]),
        ];
        kinds
            .iter()
            .filter(|(name, idx)| {
                let kept: Vec<(SVector<f64, US>, f64)> = qp
                    .rows
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| {
                        if *name == "limit" {
                            *i < 5
                        } else {
                            !idx.contains(i)
                        }
                    })
                    .map(|(_, r)| *r)
                    .collect();
                solved(self.qp(&qp.p, &qp.lin, &kept).0)
            })
            .map(|(name, _)| name.to_string())
            .collect()
    }

    /// One solve of `min ½ uᵀ P u + linᵀ u` subject to `r·u ≤ b` for each row: its status
    /// (Clarabel's, or the active-set outcome in Clarabel's terms), solution and iterations.
    /// With Clarabel the full problem (every row) reuses the solver
    /// of the stance's earlier samples with this sample's data, and sets up a new one (scaled
    /// for this sample) where that one does not solve it; a reduced one (the infeasibility
    /// diagnosis) gets a solver of its own.
    fn qp(
        &self,
        p: &SMatrix<f64, US, US>,
        lin: &SVector<f64, US>,
        rows: &[(SVector<f64, US>, f64)],
    ) -> (SolverStatus, Vec<f64>, u32) {
        if self.settings.solver == QpSolver::ActiveSet {
            let p = nalgebra::DMatrix::from_column_slice(US, US, p.as_slice());
            let c = nalgebra::DVector::from_column_slice(lin.as_slice());
            let rows: Vec<_> = rows
                .iter()
                .map(|(r, b)| (nalgebra::DVector::from_column_slice(r.as_slice()), *b))
                .collect();
            return match crate::numerics::qp::solve_qp(&p, &c, &rows, self.settings.max_iterations)
            {
                Ok(sol) => (
                    SolverStatus::Solved,
                    sol.x.as_slice().to_vec(),
                    sol.iterations,
                ),
                Err(crate::numerics::qp::QpError::Infeasible { .. }) => {
                    (SolverStatus::PrimalInfeasible, Vec::new(), 0)
                }
                Err(crate::numerics::qp::QpError::IterationLimit { iterations }) => {
                    (SolverStatus::MaxIterations, Vec::new(), iterations)
                }
                // not strictly convex, or the optimality check failed
                Err(_) => (SolverStatus::NumericalError, Vec::new(), 0),
            };
        }
        // dense patterns, zeros stored: P's upper triangle and A, column by column
        let p_values: Vec<f64> = (0..US)
            .flat_map(|c| (0..=c).map(move |r| p[(r, c)]))
            .collect();
        let a_values: Vec<f64> = (0..US)
            .flat_map(|c| rows.iter().map(move |(r, _)| r[c]))
            .collect();
        let b: Vec<f64> = rows.iter().map(|(_, b)| *b).collect();
        let m = rows.len();
        let fresh = || {
            let p_csc = CscMatrix::new(
                US,
                US,
                (0..=US).map(|c| c * (c + 1) / 2).collect(),
                (0..US).flat_map(|c| 0..=c).collect(),
                p_values.clone(),
            );
            let a_csc = CscMatrix::new(
                m,
                US,
                (0..=US).map(|c| c * m).collect(),
                (0..US).flat_map(|_| 0..m).collect(),
                a_values.clone(),
            );
            let cones = [SupportedConeT::NonnegativeConeT(m)];
            DefaultSolver::new(
                &p_csc,
                lin.as_slice(),
                &a_csc,
                &b,
                &cones,
                self.solver_settings.clone(),
            )
        };
        let outcome = |solver: &mut DefaultSolver<f64>| {
            solver.solve();
            let sol = &solver.solution;
            (sol.status, sol.x.clone(), sol.iterations)
        };
        if rows.len() != 5 + 2 * US {
            return outcome(&mut fresh());
        }
        let mut cached = self.solver.borrow_mut();
        if let Some(solver) = cached.as_mut() {
            if solver
                .update_data(&p_values, &lin.as_slice().to_vec(), &a_values, &b)
                .is_ok()
            {
                let result = outcome(solver);
                // the reused solver keeps the first sample's scaling: where that does not
                // solve this sample, a fresh setup (scaled for it) decides
                if matches!(result.0, SolverStatus::Solved | SolverStatus::AlmostSolved) {
                    return result;
                }
            }
        }
        let solver = cached.insert(fresh());
        outcome(solver)
    }
}

impl<R, const NS: usize, const US: usize, const NF: usize, const UF: usize> StanceControl<NS, US>
    for Constrained<'_, R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    fn input(
        &mut self,
        _t: f64,
        _q: &SVector<f64, NS>,
        _qd: &SVector<f64, NS>,
    ) -> SVector<f64, US> {
        self.held
    }
    fn sample_period(&self) -> Option<f64> {
        Some(self.settings.sample_period)
    }
    fn sample(
        &mut self,
        t: f64,
        q: &SVector<f64, NS>,
        qd: &SVector<f64, NS>,
    ) -> Result<(), crate::sim::hybrid::NoInputError> {
        match self.solve(t, q, qd) {
            Ok(r) => {
                self.held = r.u;
                self.log.push(r);
                Ok(())
            }
            Err(e) => {
                self.error = Some(e.clone());
                Err(Box::new(e))
            }
        }
    }
}

/// Per-stance results of a constrained run (JSON field names are an interface).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ConstrainedStance {
    /// Step number, from 1.
    pub step: usize,
    /// Samples (QPs) in the stance.
    pub samples: usize,
    /// Stance duration, s.
    pub stance_duration: f64,
    /// ‖q̃‖ at takeoff (against the finite-time law's reference).
    pub position_error_at_takeoff: f64,
    /// ‖q̃̇‖ at takeoff.
    pub velocity_error_at_takeoff: f64,
    /// ‖x_k − x*‖ at the next section.
    pub touchdown_error_norm: f64,
    /// The worst violation of each constraint over the sample instants (the QP's claim, in
    /// the controller's model; ≤ the solver's tolerance).
    pub at_samples: Violations,
    /// The worst violation of each constraint on the simulated robot between the samples,
    /// where the held input meets a moving state (the dense trajectory, at five points per
    /// integration step).
    pub between_samples: Violations,
    /// The smallest normal force on the simulated robot over the dense trajectory, N.
    pub min_normal_force: f64,
    /// Samples at which each constraint bound.
    pub binding: BindingCounts,
    /// Largest |u − u_law| over the samples (how far the constraints moved the input).
    pub max_abs_input_change: f64,
    /// Largest |u_i| of each input (in the stance's `INPUTS` order).
    pub max_abs_inputs: Vec<f64>,
}

/// A constrained run.
#[derive(Clone, Debug, PartialEq)]
pub struct ConstrainedRun<const US: usize> {
    /// One report per completed step.
    pub steps: Vec<ConstrainedStance>,
    /// Every sample of every stance, with its step number (the failed stance's too).
    pub log: Vec<(usize, SampleRecord<US>)>,
    /// What ended the run early.
    pub failure: Option<Failure>,
    /// The sample error behind a [`Failure::NoInput`].
    pub sample_error: Option<SampleError>,
    /// ‖x_0 − x*‖.
    pub start_error_norm: f64,
}

impl<const US: usize> ConstrainedRun<US> {
    /// The last touchdown error (the start's if no step completed).
    pub fn final_error_norm(&self) -> f64 {
        self.steps
            .last()
            .map_or(self.start_error_norm, |s| s.touchdown_error_norm)
    }
}

struct DenseSteps<const NS: usize>(Vec<DenseStep<NS, 2>>);

impl<const NS: usize, const NF: usize> Recorder<NS, NF> for DenseSteps<NS> {
    fn stance(&mut self, s: &Sample<'_, NS>) {
        self.0.push(s.dense.clone());
    }
}

/// One sample's QP: the law's input, the objective `½ uᵀ P u + linᵀ u`, the rows
/// `r·u ≤ b` ([`Constrained::solve`]'s order) and the ground force as a function of the input.
struct SampleQp<const US: usize> {
    u_law: SVector<f64, US>,
    p: SMatrix<f64, US, US>,
    lin: SVector<f64, US>,
    rows: Vec<(SVector<f64, US>, f64)>,
    force: ForceInInput<US>,
}

/// The ground force at a sample as an affine function of the input: its tangential and
/// normal parts, each `(value at u = 0, gradient in u)`.
struct ForceInInput<const US: usize> {
    tangential: (f64, SVector<f64, US>),
    normal: (f64, SVector<f64, US>),
}

impl<const US: usize> ForceInInput<US> {
    /// The tangential and normal force at input `u`.
    fn at(&self, u: &SVector<f64, US>) -> (f64, f64) {
        let ((t0, tu), (n0, nu)) = (self.tangential, self.normal);
        (t0 + tu.dot(u), n0 + nu.dot(u))
    }
}

fn all_finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// A status of a solved QP.
fn solved(s: SolverStatus) -> bool {
    matches!(s, SolverStatus::Solved | SolverStatus::AlmostSolved)
}

/// A status of an infeasible QP.
fn infeasible(s: SolverStatus) -> bool {
    matches!(
        s,
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible
    )
}

/// Which constraints bind at `u`: slack at the solver's tolerance (relative to the row's
/// size), by kind in the rows' order of [`Constrained::solve`].
fn binding<const US: usize>(rows: &[(SVector<f64, US>, f64)], u: &SVector<f64, US>) -> Binding {
    let slack_small = |(r, b): &(SVector<f64, US>, f64)| {
        let slack = b - r.dot(u);
        slack <= 1e-6 * (1.0 + b.abs() + r.norm() * u.norm())
    };
    let bind: Vec<bool> = rows.iter().map(slack_small).collect();
    Binding {
        zmp: bind[0] || bind[1],
        normal: bind[2],
        friction: bind[3] || bind[4],
        limit: bind[5..].iter().any(|b| *b),
    }
}

/// The constrained controller of a run: its model (its belief, which may differ from the
/// plant's), the stance reference of the gait it tracks, the law's gains and its settings.
pub struct ConstrainedController<
    'a,
    R,
    const NS: usize,
    const US: usize,
    const NF: usize,
    const UF: usize,
> where
    R: Robot<NS, US, NF, UF>,
{
    /// The controller's model.
    pub belief: &'a Hybrid<R, NS, US, NF, UF>,
    /// The stance reference.
    pub reference: &'a Reference<R, NS, US, NF, UF>,
    /// The finite-time law's gains.
    pub gains: &'a Gains,
    /// The constraints and the QP.
    pub settings: &'a Settings,
}

/// Runs `steps` steps of the constrained `controller` on `map`'s robot from section state
/// `x0`, toward the gait `x_star` whose stance is the controller's reference. Err only if the
/// controller refuses the robot or the settings.
pub fn run_constrained<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    map: &PoincareMap<'_, R, NS, US, NF, UF>,
    controller: &ConstrainedController<'_, R, NS, US, NF, UF>,
    x0: &[f64],
    x_star: &[f64],
    steps: usize,
) -> Result<ConstrainedRun<US>, ControlError>
where
    R: Robot<NS, US, NF, UF>,
{
    let plant = map.robot;
    let dist = crate::sim::deviation::dist;
    let (mut q, mut qd) = map.state(x0);
    let mut out = ConstrainedRun {
        steps: Vec::new(),
        log: Vec::new(),
        failure: None,
        sample_error: None,
        start_error_norm: dist(x0, x_star),
    };
    let (mut origin, mut t0) = (0.0, 0.0);
    for k in 1..=steps {
        let c = controller;
        let mut ctrl = Constrained::start(c.reference, c.belief, c.gains, c.settings, &q, &qd)?;
        let mut rec = DenseSteps(Vec::new());
        let result = plant.step(q, qd, &mut ctrl, origin, t0, &mut rec);
        let s = match result {
            Ok(s) => s,
            Err(f) => {
                out.sample_error = ctrl.error.take();
                out.log.extend(ctrl.log.drain(..).map(|r| (k, r)));
                out.failure = Some(f);
                break;
            }
        };
        let mut rep = ConstrainedStance {
            step: k,
            samples: ctrl.log.len(),
            stance_duration: s.stance_duration,
            position_error_at_takeoff: 0.0,
            velocity_error_at_takeoff: 0.0,
            touchdown_error_norm: dist(&map.section(&s.next.0, &s.next.1), x_star),
            at_samples: Violations::NONE,
            between_samples: Violations::NONE,
            min_normal_force: f64::INFINITY,
            binding: BindingCounts::default(),
            max_abs_input_change: 0.0,
            max_abs_inputs: vec![0.0; US],
        };
        for r in &ctrl.log {
            rep.at_samples = rep.at_samples.worst(&r.violations);
            rep.binding.add(&r.binding);
            rep.max_abs_input_change = rep.max_abs_input_change.max((r.u - r.u_law).amax());
            for (peak, u) in rep.max_abs_inputs.iter_mut().zip(r.u.iter()) {
                *peak = peak.max(u.abs());
            }
        }
        // between the samples: the held input of the segment each integration step lies in
        for d in &rec.0 {
            let i = ctrl.log.partition_point(|r| r.t <= d.t0);
            let Some(held) = i.checked_sub(1).map(|i| ctrl.log[i].u) else {
                continue;
            };
            for j in 0..=4 {
                let t = d.t0 + d.span * j as f64 / 4.0;
                let (qs, qds) = split(&d.at(t));
                match ctrl.violations_on(plant, &qs, &qds, &held) {
                    Some((v, n)) => {
                        rep.between_samples = rep.between_samples.worst(&v);
                        rep.min_normal_force = rep.min_normal_force.min(n);
                    }
                    None => rep.min_normal_force = f64::NEG_INFINITY,
                }
            }
        }
        let law = ctrl.law();
        let (q_to, qd_to) = s.takeoff_stance;
        let sig = law.signals(s.stance_duration, &q_to, &qd_to);
        rep.position_error_at_takeoff = sig.q_err.norm();
        rep.velocity_error_at_takeoff = sig.qd_err.norm();
        out.log.extend(ctrl.log.drain(..).map(|r| (k, r)));
        out.steps.push(rep);
        t0 += s.stance_duration + s.flight_duration;
        origin += s.step_vector.x;
        (q, qd) = s.next;
    }
    Ok(out)
}
