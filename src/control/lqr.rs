//! The comparison controller of the paper's section 4.2: an event-based discrete LQR on the
//! Poincaré map (Dadashzadeh et al., the paper's reference \[4\]), for any robot, with point feet.
//!
//! This module owns the per-step actuation parametrization, the controlled Poincaré map
//! `P(x, u)`, its linearization, the LQR design (gain from [`crate::numerics::dare`]), multi-step
//! controlled runs, the bisection for the region of attraction (also for the finite-time
//! controller of [`crate::control::ftc`], for the comparison), and the JSON of `stride lqr` and
//! `stride lqr-region`.
//!
//! **Parametrization.** Feedback is taken once per step, at the section just after touchdown
//! (`x = [q1, q2, q̇1, q̇2, ḃ]`, as in [`crate::gaits::poincare`]). The step's actuation `u_k` is held
//! constant over each phase, as in reference \[4\]: in stance every stance input but the
//! ankle torque (zero: point feet; the model file's `ankle_torque` role), in flight every
//! flight input. For the paper's robot `u = [τ2_stance, F1_stance, τ2_flight]` (N m, N, N m).
//! Reference \[4\]'s second option, splitting the stance into `n` equal intervals of the
//! nominal stance duration, each with its own values (the last one lasting until takeoff), is
//! [`Parametrization::stance_intervals`]; then `u = [τ2_1, F1_1, …, τ2_n, F1_n, τ2_flight]`.
//!
//! **About an active gait.** The nominal input above is zero, right for a passive gait. About
//! an active gait of `stride optimize` ([`design_about`], [`LqrSetup::about`]) the nominal
//! input is the gait's [`Schedule`] ([`Parametrization::nominal`]): the step applies the
//! schedule's stance input plus the held correction `u` (the schedule's ankle torque
//! included, so the foot is no longer a point foot: the correction only leaves the ankle
//! alone), and the schedule's flight input plus the flight parameters. The gait is then the
//! fixed point at `u = 0`, and `A`, `B` come from the same code, the variational equations
//! splitting the stance at the schedule's nodes too ([`Parametrization::breakpoints`]).
//!
//! **Linearization.** `A = ∂P/∂x`, `B = ∂P/∂u` at `(x*, 0)` from the step's variational
//! equations with the held inputs as forcing ([`crate::sim::variational`]), or, where
//! [`LqrSettings::linearization`] asks for it, by central differences on the full nonlinear
//! step (relative step `1e-5` in `x`, absolute step `1e-3` N or N m in `u`).
//!
//! **LQR.** `K` solves the DARE with weights `Q`, `R` (defaults: `Q = I` on the section state,
//! the same Euclidean norm the deviations and `touchdown_error_norm` use; `R = 1e-4 I`,
//! i.e. 1 rad or 1 rad/s of error costs as much as 100 N m or 100 N of actuation). The
//! feedback `u_k = −K (x_k − x*)` is applied at every touchdown, each component optionally
//! clipped to actuator limits.
//!
//! **The multiplier at 1.** The passive map conserves energy, so its fixed points form a
//! one-parameter family and `A` has an eigenvalue at 1 along it. The leg force F1 does work
//! on the robot, so the inputs can move the gait along the family: the unit mode is then
//! controllable, `(A, B)` is stabilizable, and the full LQR pulls the robot back to the chosen
//! gait `x*` itself (its speed included). This is checked, not assumed: the PBH margin of the
//! unit mode is computed and reported. If it is below [`LqrSettings::unit_mode_tol`] (or if
//! [`UnitMode::Complement`] is asked for), the design is restricted to the complement of the
//! family direction: with `v`, `w` the right and left eigenvectors of the unit mode (the
//! Floquet mode nearest 1, from [`crate::numerics::floquet`]), the
//! deviation is projected by `Π = I − v wᵀ / (wᵀ v)` onto the `A`-invariant subspace `wᵀ δ = 0`,
//! the DARE is solved there, and the family component is left alone (the robot may settle
//! on a neighbouring gait of the family).

use crate::active::schedule::Schedule;
use crate::active::step::Scheduled;
use crate::control::ftc::{
    applies, run_controlled, Disturbance, FtcController, Gains, Reference, ZmpSettings,
};
use crate::control::ControlError;
use crate::gaits::poincare::{Gait, JacobianMethod, PoincareMap, SearchOptions, StepSummary};
use crate::gaits::section::SectionMap;
use crate::model::phase::Phase;
use crate::model::registry::ModelEntry;
use crate::model::robot::Robot;
use crate::numerics::dare::{
    eigenvalues, pbh_margin, solve_dare_with, DareError, DareOptions, DareSolution,
};
use crate::numerics::floquet::{floquet_modes, nearest, FloquetError};
use crate::sim::deviation::{deviated_starts, dist, Direction};
use crate::sim::hybrid::{Failure, Hybrid, NoRecord, StanceControl};
use crate::sim::trajectory::Trajectory;
use nalgebra::{Complex, DMatrix, DVector, SVector};
use serde_json::json;

/// How the step's actuation is parametrized (module docs).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Parametrization {
    /// Number of equal stance intervals, each with its own constant inputs; 1 = constant over the stance.
    pub stance_intervals: usize,
    /// Length of one interval, s (nominal stance duration / `stance_intervals`); the last lasts until takeoff.
    pub interval: f64,
    /// The stance inputs driven (indices among the stance inputs): all but the ankle torque.
    pub stance_inputs: Vec<usize>,
    /// Their names.
    pub stance_names: Vec<String>,
    /// The stance inputs held at zero (the ankle torque: point feet).
    pub zero_inputs: Vec<String>,
    /// The flight inputs' names.
    pub flight_names: Vec<String>,
    /// Whether each parameter is a torque (else a force), in parameter order.
    torque: Vec<bool>,
    /// The nominal input the parameters correct: `None` about a passive gait (the nominal
    /// input is zero), an active gait's schedule about that gait. The step's stance input is
    /// then the schedule's plus the held correction, its flight input the schedule's flight
    /// input plus the flight parameters.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub nominal: Option<Schedule>,
}

impl Parametrization {
    /// `n` intervals of a nominal stance lasting `stance_duration` seconds, for robot `R`.
    pub fn new<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
        stance_intervals: usize,
        stance_duration: f64,
    ) -> Parametrization
    where
        R: Robot<NS, US, NF, UF>,
    {
        let roles = R::ROLES;
        let stance_inputs: Vec<usize> =
            (0..US).filter(|&i| Some(i) != roles.ankle_torque).collect();
        let name = |i: usize| R::Stance::INPUTS[i].to_string();
        let mut torque = Vec::new();
        for _ in 0..stance_intervals {
            torque.extend(stance_inputs.iter().map(|&i| roles.stance_torque[i]));
        }
        torque.extend(roles.flight_torque.iter().copied());
        Parametrization {
            stance_intervals,
            interval: stance_duration / stance_intervals as f64,
            stance_names: stance_inputs.iter().map(|&i| name(i)).collect(),
            zero_inputs: roles.ankle_torque.map(name).into_iter().collect(),
            stance_inputs,
            flight_names: R::Flight::INPUTS.iter().map(|s| s.to_string()).collect(),
            torque,
            nominal: None,
        }
    }

    /// The same parametrization as a correction of the nominal input `schedule` (an active
    /// gait's; its sizes those of the robot's stance and flight inputs).
    pub fn about(mut self, schedule: Schedule) -> Parametrization {
        self.nominal = Some(schedule);
        self
    }

    /// Number of parameters per step.
    pub fn dim(&self) -> usize {
        self.stance_inputs.len() * self.stance_intervals + self.flight_names.len()
    }

    /// Names of the parameters, in order.
    pub fn names(&self) -> Vec<String> {
        let mut v = Vec::new();
        for j in 0..self.stance_intervals {
            for n in &self.stance_names {
                v.push(if self.stance_intervals == 1 {
                    format!("{n}_stance")
                } else {
                    format!("{n}_stance_{}", j + 1)
                });
            }
        }
        v.extend(self.flight_names.iter().map(|n| format!("{n}_flight")));
        v
    }

    /// Whether parameter `i` is a torque (else a force).
    pub fn is_torque(&self, i: usize) -> bool {
        self.torque.get(i).copied().unwrap_or(false)
    }

    /// The stance input at time `t` from the stance start: the nominal input plus the
    /// correction `u` ([`Parametrization::stance_correction`]).
    pub fn stance_input<const US: usize>(&self, u: &[f64], t: f64) -> SVector<f64, US> {
        let mut out = self.stance_correction::<US>(u, t);
        if let Some(s) = &self.nominal {
            for (i, v) in out.iter_mut().enumerate().take(s.stance_inputs) {
                *v += s.stance_input(i, t);
            }
        }
        out
    }

    /// The correction `u` alone at stance time `t` (linear in `u`: what the variational
    /// equations force each parameter's direction with).
    pub fn stance_correction<const US: usize>(&self, u: &[f64], t: f64) -> SVector<f64, US> {
        let j = if self.stance_intervals == 1 {
            0
        } else {
            ((t / self.interval).floor().max(0.0) as usize).min(self.stance_intervals - 1)
        };
        let m = self.stance_inputs.len();
        let mut out = SVector::<f64, US>::zeros();
        for (k, &i) in self.stance_inputs.iter().enumerate() {
            out[i] = u[m * j + k];
        }
        out
    }

    /// The flight input: the nominal flight input plus the correction.
    pub fn flight_input<const UF: usize>(&self, u: &[f64]) -> SVector<f64, UF> {
        let mut out = self.flight_correction::<UF>(u);
        if let Some(s) = &self.nominal {
            for (v, n) in out.iter_mut().zip(&s.flight) {
                *v += n;
            }
        }
        out
    }

    /// The flight correction alone.
    pub fn flight_correction<const UF: usize>(&self, u: &[f64]) -> SVector<f64, UF> {
        let first = self.dim() - self.flight_names.len();
        SVector::<f64, UF>::from_iterator(u[first..].iter().copied())
    }

    /// Stance times where the step's stance input has a kink or a jump: the interval
    /// boundaries and the nominal schedule's interior nodes, ascending.
    pub fn breakpoints(&self) -> Vec<f64> {
        let mut b: Vec<f64> = (1..self.stance_intervals)
            .map(|j| j as f64 * self.interval)
            .collect();
        if let Some(s) = &self.nominal {
            b.extend(s.kinks());
        }
        b.sort_by(f64::total_cmp);
        b.dedup();
        b
    }

    /// A description for the `settings` echo.
    pub fn json(&self) -> serde_json::Value {
        let held = self.stance_names.join(" and ");
        json!({
            "stance": if self.stance_intervals == 1 { format!("constant {held} over the stance") } else { format!("piecewise constant {held} on {} equal intervals of {:.6} s (the last lasts until takeoff)", self.stance_intervals, self.interval) },
            "flight": format!("constant {} over the flight", self.flight_names.join(" and ")),
            "zero": self.zero_inputs,
            "stance_intervals": self.stance_intervals,
            "interval": self.interval,
            "names": self.names(),
            "nominal": match &self.nominal {
                None => json!("zero (a passive gait)"),
                Some(s) => json!({"about": "the active gait's schedule, the parameters added to it", "schedule": s}),
            },
        })
    }
}

/// The stance input of one step: held values.
struct Held<'a> {
    p: &'a Parametrization,
    u: &'a [f64],
}

impl<const NS: usize, const US: usize> StanceControl<NS, US> for Held<'_> {
    fn input(&mut self, t: f64, _q: &SVector<f64, NS>, _qd: &SVector<f64, NS>) -> SVector<f64, US> {
        self.p.stance_input(self.u, t)
    }
    fn open_loop(&self) -> bool {
        true
    }
    /// About an active gait, its schedule's node spacing, as [`Scheduled`] has: the stance's
    /// integration restarts at each node (a kink of the nominal input). None about a passive gait.
    fn sample_period(&self) -> Option<f64> {
        let s = self.p.nominal.as_ref()?;
        StanceControl::<NS, US>::sample_period(&Scheduled { schedule: s })
    }
    fn samples_state(&self) -> bool {
        false
    }
}

/// The controlled Poincaré map `P(x, u)`.
pub struct ControlledMap<
    'm,
    'r,
    R,
    const NS: usize,
    const US: usize,
    const NF: usize,
    const UF: usize,
> where
    R: Robot<NS, US, NF, UF>,
{
    /// The passive map (section, robot).
    pub map: &'m PoincareMap<'r, R, NS, US, NF, UF>,
    /// The parametrization of `u`.
    pub param: Parametrization,
}

impl<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>
    ControlledMap<'_, '_, R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    /// One step from section state `x` with parameters `u`.
    pub fn apply(&self, x: &[f64], u: &[f64]) -> Result<StepSummary, Failure> {
        assert_eq!(
            u.len(),
            self.param.dim(),
            "u has the parametrization's size"
        );
        let (q, qd) = self.map.state(x);
        let s = self.map.robot.step_with_flight(
            (q, qd),
            &mut Held { p: &self.param, u },
            self.param.flight_input(u),
            0.0,
            0.0,
            &mut NoRecord,
        )?;
        Ok(self.map.summary(&s))
    }
}

/// The controlled Poincaré map `P(x, u)` of one robot as an object-safe trait: what the
/// linearization and the LQR design ask of it. They are written once, on
/// `dyn ControlledSection` (the section state and the parameters are slices); only the step
/// and its variational equations, behind the trait, are generic over the robot
/// ([`ControlledMap`] implements it for every robot).
pub trait ControlledSection: Sync {
    /// The passive map whose section it shares.
    fn section(&self) -> &dyn SectionMap;
    /// The parametrization of `u`.
    fn param(&self) -> &Parametrization;
    /// One step from section state `x` with parameters `u`.
    fn apply(&self, x: &[f64], u: &[f64]) -> Result<StepSummary, Failure>;
    /// `A` and `B` at `(x*, 0)` from one step's variational equations
    /// ([`linearize_variational`]).
    fn linearize_variational(&self, x_star: &[f64]) -> Result<Linearization, Failure>;
}

impl<R, const NS: usize, const US: usize, const NF: usize, const UF: usize> ControlledSection
    for ControlledMap<'_, '_, R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    fn section(&self) -> &dyn SectionMap {
        self.map
    }
    fn param(&self) -> &Parametrization {
        &self.param
    }
    fn apply(&self, x: &[f64], u: &[f64]) -> Result<StepSummary, Failure> {
        ControlledMap::apply(self, x, u)
    }
    fn linearize_variational(&self, x_star: &[f64]) -> Result<Linearization, Failure> {
        linearize_variational(self, x_star)
    }
}

/// Central-difference steps.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct FdSteps {
    /// Relative step in `x`: `h_j = x_rel · max(|x_j|, 1)`.
    pub x_rel: f64,
    /// Absolute step in `u`, N or N m.
    pub u_abs: f64,
}

impl Default for FdSteps {
    /// `x_rel = 1e-5`, `u_abs = 1e-3`: truncation error O(h²) well below the integrator's
    /// noise amplified by 1/h (tolerances 1e-10).
    fn default() -> FdSteps {
        FdSteps {
            x_rel: 1e-5,
            u_abs: 1e-3,
        }
    }
}

/// `P(x, u) ≈ x* + A (x − x*) + B u` near `(x*, 0)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Linearization {
    /// The fixed point.
    pub x_star: Vec<f64>,
    /// `∂P/∂x`.
    pub a: DMatrix<f64>,
    /// `∂P/∂u`.
    pub b: DMatrix<f64>,
    /// `‖P(x*, 0) − x*‖`.
    pub fixed_point_residual: f64,
    /// Eigenvalues of `A` (re, im), largest modulus first.
    pub open_loop_multipliers: Vec<(f64, f64)>,
}

/// Linearizes the controlled map at `(x*, 0)` by central differences (2 (n + m) + 1 steps).
pub fn linearize(
    cmap: &dyn ControlledSection,
    x_star: &[f64],
    fd: &FdSteps,
) -> Result<Linearization, Failure> {
    let n = x_star.len();
    let m = cmap.param().dim();
    let u0 = vec![0.0; m];
    let center = cmap.apply(x_star, &u0)?;
    let fixed_point_residual = dist(&center.x_next, x_star);
    use crate::numerics::jacobian::central_differences;
    let a = central_differences(
        x_star,
        n,
        |_, xj| fd.x_rel * xj.abs().max(1.0),
        |x| Ok(cmap.apply(x, &u0)?.x_next),
    )?;
    let b = central_differences(
        &u0,
        n,
        |_, _| fd.u_abs,
        |u| Ok(cmap.apply(x_star, u)?.x_next),
    )?;
    let open_loop_multipliers = eigenvalues(&a);
    Ok(Linearization {
        x_star: x_star.to_vec(),
        a,
        b,
        fixed_point_residual,
        open_loop_multipliers,
    })
}

/// Linearizes the controlled map at `(x*, 0)` from one recorded step's variational
/// equations: the section directions start as unit perturbations, each parameter's enters as
/// the forcing `[0; M⁻¹ B ∂u/∂p]` of the phase (and stance interval) it is held over.
pub fn linearize_variational<
    R,
    const NS: usize,
    const US: usize,
    const NF: usize,
    const UF: usize,
>(
    cmap: &ControlledMap<'_, '_, R, NS, US, NF, UF>,
    x_star: &[f64],
) -> Result<Linearization, Failure>
where
    R: Robot<NS, US, NF, UF>,
{
    let n = x_star.len();
    let m = cmap.param.dim();
    let u0 = vec![0.0; m];
    // each parameter's unit vector, for the parametrization's (linear) inputs
    let units: Vec<Vec<f64>> = (0..m)
        .map(|j| (0..m).map(|i| (i == j) as u8 as f64).collect())
        .collect();
    // the section's unit directions in the stance state, then the parameters' (from zero)
    let start = (0..n + m)
        .map(|k| {
            if k < n {
                cmap.map.unit_direction(k)
            } else {
                crate::numerics::integrate::State::zeros()
            }
        })
        .collect();
    let p = &cmap.param;
    let stance_input = |k: usize, t: f64| -> SVector<f64, US> {
        if k < n {
            SVector::zeros()
        } else {
            p.stance_correction(&units[k - n], t)
        }
    };
    let flight_input = |k: usize| -> SVector<f64, UF> {
        if k < n {
            SVector::zeros()
        } else {
            p.flight_correction(&units[k - n])
        }
    };
    let dirs = crate::sim::variational::Directions {
        start,
        stance_input: &stance_input,
        flight_input: &flight_input,
        breakpoints: p.breakpoints(),
        stance_marks: Vec::new(),
        mark_minimum_of: None,
        flight_marks: Vec::new(),
    };
    let (q, qd) = cmap.map.state(x_star);
    let sens = cmap.map.robot.step_sensitivity(
        (q, qd),
        &mut Held { p, u: &u0 },
        p.flight_input(&u0),
        &dirs,
    )?;
    let center = cmap.map.summary(&sens.step);
    let fixed_point_residual = dist(&center.x_next, x_star);
    let rows = |k: usize| cmap.map.section_direction(&sens.next[k]);
    let a = DMatrix::from_fn(n, n, |i, j| rows(j)[i]);
    let b = DMatrix::from_fn(n, m, |i, j| rows(n + j)[i]);
    let open_loop_multipliers = eigenvalues(&a);
    Ok(Linearization {
        x_star: x_star.to_vec(),
        a,
        b,
        fixed_point_residual,
        open_loop_multipliers,
    })
}

/// [`linearize_variational`] or [`linearize`] (central differences with steps `fd`), by
/// `method`; the variational method falls back to central differences where the step is not
/// differentiable ([`Failure::NotDifferentiable`]: a grazing event).
pub fn linearize_with(
    cmap: &dyn ControlledSection,
    x_star: &[f64],
    method: JacobianMethod,
    fd: &FdSteps,
) -> Result<Linearization, Failure> {
    match method {
        JacobianMethod::Variational => match cmap.linearize_variational(x_star) {
            Err(Failure::NotDifferentiable { .. }) => linearize(cmap, x_star, fd),
            other => other,
        },
        JacobianMethod::CentralDifferences => linearize(cmap, x_star, fd),
    }
}

/// How the multiplier at 1 (the family / energy direction) is treated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum UnitMode {
    /// Full design if the unit mode is controllable (PBH margin ≥ `unit_mode_tol`), else `Complement`.
    Auto,
    /// LQR on the full section state: the robot is driven back to `x*` itself.
    Full,
    /// LQR on the complement of the family direction; the family component is left alone.
    Complement,
}

/// Symmetric actuator limits; `None` = unlimited.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct ActuatorLimits {
    /// Largest |u| of every torque parameter (stance and flight), N m.
    pub torque: Option<f64>,
    /// Largest |u| of every force parameter, N.
    pub force: Option<f64>,
}

/// Everything the design and the runs need.
#[derive(Clone, Debug, PartialEq)]
pub struct LqrSettings {
    /// Diagonal of Q (length = section dimension).
    pub q: Vec<f64>,
    /// Diagonal of R (length = parametrization dimension).
    pub r: Vec<f64>,
    /// Stance intervals of the parametrization (1: constant over the stance).
    pub stance_intervals: usize,
    /// Actuator limits.
    pub limits: ActuatorLimits,
    /// How `A` and `B` are computed (default: the variational equations); the gait search
    /// of [`LqrSetup::new`] uses the same method.
    pub linearization: JacobianMethod,
    /// The integration method of the simulated robots (default: auto).
    pub integrator: crate::numerics::integrate::Integrator,
    /// Central-difference steps (where `linearization` is central differences).
    pub fd: FdSteps,
    /// Treatment of the unit multiplier.
    pub unit_mode: UnitMode,
    /// PBH margin below which `Auto` treats the unit mode as uncontrollable.
    pub unit_mode_tol: f64,
    /// DARE solver settings.
    pub dare: DareOptions,
    /// Contact check of the simulated robot in runs: the ground may pull at most this fraction
    /// of the weight (`f64::NEG_INFINITY`: off). Default −0.01, the simulator's default: with
    /// point feet the LQR has no ankle torque to keep the contact, so it must keep N ≥ 0 itself.
    pub min_normal_fraction: f64,
}

/// Default `Q` diagonal entry (one per section component).
pub const DEFAULT_Q: f64 = 1.0;
/// Default `R` diagonal entry.
pub const DEFAULT_R: f64 = 1e-4;

impl LqrSettings {
    /// The documented defaults for robot `R` with a section of dimension `n` and
    /// `stance_intervals` intervals.
    pub fn for_robot<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
        n: usize,
        stance_intervals: usize,
    ) -> LqrSettings
    where
        R: Robot<NS, US, NF, UF>,
    {
        let m = Parametrization::new::<R, NS, US, NF, UF>(stance_intervals.max(1), 1.0).dim();
        LqrSettings {
            q: vec![DEFAULT_Q; n],
            r: vec![DEFAULT_R; m],
            stance_intervals,
            limits: ActuatorLimits::default(),
            linearization: JacobianMethod::Variational,
            integrator: crate::numerics::integrate::Integrator::Auto,
            fd: FdSteps::default(),
            unit_mode: UnitMode::Auto,
            unit_mode_tol: 1e-6,
            dare: DareOptions::default(),
            min_normal_fraction: crate::sim::hybrid::Limits::default().min_normal_fraction,
        }
    }

    /// Checks sizes and signs; the message says what is wrong.
    /// `n` is the section's dimension, `m` the parametrization's.
    pub fn validate(&self, n: usize, m: usize) -> Result<(), ControlError> {
        if self.stance_intervals == 0 {
            return Err(ControlError::NoIntervals);
        }
        if self.q.len() != n {
            return Err(ControlError::QWeights {
                n,
                got: self.q.len(),
            });
        }
        if self.r.len() != m {
            return Err(ControlError::RWeights {
                m,
                got: self.r.len(),
            });
        }
        if self.q.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(ControlError::BadQ);
        }
        if self.r.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(ControlError::BadR);
        }
        for (name, l) in [("torque", self.limits.torque), ("force", self.limits.force)] {
            if let Some(value) = l {
                if !(value.is_finite() && value > 0.0) {
                    return Err(ControlError::Limit { name, value });
                }
            }
        }
        if !(self.fd.x_rel > 0.0 && self.fd.u_abs > 0.0) {
            return Err(ControlError::FdSteps);
        }
        Ok(())
    }
}

/// What was found about the multiplier at 1 and what was done with it.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct UnitMultiplier {
    /// The open-loop multiplier nearest 1 (re, im).
    pub value: (f64, f64),
    /// Its PBH margin (0: the inputs cannot move it).
    pub pbh_margin: f64,
    /// `‖wᵀ B‖ / (‖w‖ ‖B‖)` with `w` its left eigenvector: how much the inputs reach it.
    pub input_coupling: f64,
    /// `full` or `complement`.
    pub handling: UnitMode,
}

/// Why no controller could be designed.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum LqrError {
    /// The settings are invalid.
    Settings {
        /// What is wrong.
        message: String,
    },
    /// A step of the linearization failed.
    Linearization {
        /// The failure.
        failure: Failure,
    },
    /// The DARE has no stabilizing solution.
    Dare {
        /// Why.
        error: DareError,
    },
    /// The open-loop Jacobian's Floquet modes could not be computed.
    Floquet {
        /// Why.
        error: FloquetError,
    },
}

impl std::fmt::Display for LqrError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LqrError::Settings { message } => write!(f, "LQR settings: {message}"),
            LqrError::Linearization { failure } => {
                write!(f, "a step of the linearization failed: {failure}")
            }
            LqrError::Dare { error } => write!(f, "{error}"),
            LqrError::Floquet { error } => write!(f, "{error}"),
        }
    }
}

impl std::error::Error for LqrError {}

/// A designed event-based LQR.
#[derive(Clone, Debug, PartialEq)]
pub struct Lqr {
    /// The gait it regulates to.
    pub x_star: Vec<f64>,
    /// The parametrization.
    pub param: Parametrization,
    /// The linearization.
    pub lin: Linearization,
    /// The gain, `u = −K (x − x*)` (m × n).
    pub k: DMatrix<f64>,
    /// The DARE solution (of the reduced problem for `complement`).
    pub dare: DareSolution,
    /// Eigenvalues of `A − B K` on the full section (re, im), largest modulus first.
    pub closed_loop_eigenvalues: Vec<(f64, f64)>,
    /// Spectral radius of the regulated part of `A − B K` (the family multiplier excluded for `complement`).
    pub closed_loop_spectral_radius: f64,
    /// The unit multiplier.
    pub unit: UnitMultiplier,
    /// The settings used.
    pub settings: LqrSettings,
}

/// Designs the LQR at the gait `x*` from the map `design` (typically a robot without contact
/// check, as for gait searches) and the nominal stance duration.
pub fn design<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    design: &PoincareMap<'_, R, NS, US, NF, UF>,
    x_star: &[f64],
    stance_duration: f64,
    settings: &LqrSettings,
) -> Result<Lqr, LqrError>
where
    R: Robot<NS, US, NF, UF>,
{
    design_about(design, x_star, stance_duration, None, settings)
}

/// [`design`] about the gait `x*` of the nominal input `nominal` (an active gait's schedule,
/// `None` for a passive gait): the controlled map applies the schedule plus the correction
/// `u`, its fixed point is `x*` at `u = 0`, and `A`, `B` are its derivatives there.
pub fn design_about<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    design: &PoincareMap<'_, R, NS, US, NF, UF>,
    x_star: &[f64],
    stance_duration: f64,
    nominal: Option<&Schedule>,
    settings: &LqrSettings,
) -> Result<Lqr, LqrError>
where
    R: Robot<NS, US, NF, UF>,
{
    let mut param = Parametrization::new::<R, NS, US, NF, UF>(
        settings.stance_intervals.max(1),
        stance_duration,
    );
    if let Some(s) = nominal {
        param = param.about(s.clone());
    }
    design_on(&ControlledMap { map: design, param }, x_star, settings)
}

/// [`design`] on the controlled map `cmap` (its parametrization given): the settings
/// checked against it, the linearization, the unit multiplier's treatment and the DARE.
pub fn design_on(
    cmap: &dyn ControlledSection,
    x_star: &[f64],
    settings: &LqrSettings,
) -> Result<Lqr, LqrError> {
    let n = x_star.len();
    let param = cmap.param().clone();
    settings
        .validate(n, param.dim())
        .map_err(|e| LqrError::Settings {
            message: e.to_string(),
        })?;
    let lin = linearize_with(cmap, x_star, settings.linearization, &settings.fd)
        .map_err(|failure| LqrError::Linearization { failure })?;
    let (a, b) = (&lin.a, &lin.b);
    let q = DMatrix::from_diagonal(&DVector::from_vec(settings.q.clone()));
    let r = DMatrix::from_diagonal(&DVector::from_vec(settings.r.clone()));
    // the Floquet mode nearest 1: its right eigenvector is the family direction, its left
    // eigenvector the functional that measures motion along the family
    let modes = floquet_modes(a).map_err(|error| LqrError::Floquet { error })?;
    let unit_mode = nearest(&modes, Complex::new(1.0, 0.0)).ok_or(LqrError::Floquet {
        error: FloquetError::NotSquare { rows: 0, cols: 0 },
    })?;
    let value = (unit_mode.multiplier_re, unit_mode.multiplier_im);
    let margin = pbh_margin(a, b, value);
    let (v, w) = unit_mode.real_vectors();
    let input_coupling = (w.transpose() * b).norm() / (w.norm() * b.norm()).max(f64::MIN_POSITIVE);
    let handling = match settings.unit_mode {
        UnitMode::Auto if margin >= settings.unit_mode_tol => UnitMode::Full,
        UnitMode::Auto => UnitMode::Complement,
        other => other,
    };
    let unit = UnitMultiplier {
        value,
        pbh_margin: margin,
        input_coupling,
        handling,
    };
    let dare_err = |error| LqrError::Dare { error };
    let (k, dare, rho) = match handling {
        UnitMode::Full | UnitMode::Auto => {
            let sol = solve_dare_with(a, b, &q, &r, &settings.dare).map_err(dare_err)?;
            (sol.k.clone(), sol.clone(), sol.closed_loop_spectral_radius)
        }
        UnitMode::Complement => {
            // Π projects onto {δ : wᵀ δ = 0} along v; S is an orthonormal basis of that subspace
            let wv = (w.transpose() * &v)[0];
            let pi = DMatrix::identity(n, n) - &v * w.transpose() / wv;
            let wn = &w / w.norm();
            let pw = DMatrix::identity(n, n) - &wn * wn.transpose();
            let eig = pw.symmetric_eigen();
            let cols: Vec<DVector<f64>> = (0..n)
                .filter(|&i| eig.eigenvalues[i] > 0.5)
                .map(|i| eig.eigenvectors.column(i).into_owned())
                .collect();
            let s = DMatrix::from_columns(&cols);
            let ar = s.transpose() * a * &s;
            let br = s.transpose() * &pi * b;
            let qr = s.transpose() * &q * &s;
            let sol = solve_dare_with(&ar, &br, &qr, &r, &settings.dare).map_err(dare_err)?;
            let k = &sol.k * s.transpose() * &pi;
            let rho = sol.closed_loop_spectral_radius;
            (k, sol, rho)
        }
    };
    let closed_loop_eigenvalues = eigenvalues(&(a - b * &k));
    Ok(Lqr {
        x_star: x_star.to_vec(),
        param,
        lin,
        k,
        dare,
        closed_loop_eigenvalues,
        closed_loop_spectral_radius: rho,
        unit,
        settings: settings.clone(),
    })
}

impl Lqr {
    /// `u = −K (x − x*)`, clipped to the actuator limits; `true` if a limit was hit.
    pub fn control(&self, x: &[f64]) -> (Vec<f64>, bool) {
        let dx = DVector::from_iterator(x.len(), x.iter().zip(&self.x_star).map(|(a, b)| a - b));
        let u = -(&self.k * dx);
        let mut saturated = false;
        let out = u
            .iter()
            .enumerate()
            .map(|(i, &v)| {
                let lim = if self.param.is_torque(i) {
                    self.settings.limits.torque
                } else {
                    self.settings.limits.force
                };
                match lim {
                    Some(l) if v.abs() > l => {
                        saturated = true;
                        v.clamp(-l, l)
                    }
                    _ => v,
                }
            })
            .collect();
        (out, saturated)
    }

    /// The gain as a list of rows (JSON `k`).
    pub fn k_rows(&self) -> Vec<Vec<f64>> {
        (0..self.k.nrows())
            .map(|i| self.k.row(i).iter().copied().collect())
            .collect()
    }
}

/// One completed step of an LQR run (JSON field names are an interface; `results.json` of
/// `stride reproduce` holds it as it is, and reads it back).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LqrStep {
    /// Step number, from 1.
    pub step: usize,
    /// The step's parameters `u_k` (see the parametrization's names).
    pub u: Vec<f64>,
    /// Whether an actuator limit clipped `u_k`.
    pub saturated: bool,
    /// Section state at the touchdown that ends the step.
    pub touchdown_state: Vec<f64>,
    /// ‖x_{k+1} − x*‖ at that touchdown.
    pub touchdown_error_norm: f64,
    /// Stance duration, s.
    pub stance_duration: f64,
    /// Flight duration, s.
    pub flight_duration: f64,
    /// Step length, m.
    pub step_length: f64,
    /// Smallest normal force in the stance (at the integrator's steps), N.
    pub min_normal_force: f64,
}

/// An LQR run.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct LqrRun {
    /// Section state at the start.
    pub start: Vec<f64>,
    /// ‖x_0 − x*‖.
    pub start_error_norm: f64,
    /// The completed steps.
    pub steps: Vec<LqrStep>,
    /// The failure that ended the run early (the `u` it happened under is `failed_u`).
    pub failure: Option<Failure>,
    /// The parameters of the step that failed.
    pub failed_u: Option<Vec<f64>>,
}

impl LqrRun {
    /// The last touchdown error (the start's if no step completed).
    pub fn final_error_norm(&self) -> f64 {
        self.steps
            .last()
            .map_or(self.start_error_norm, |s| s.touchdown_error_norm)
    }
}

/// Runs up to `steps` LQR-controlled steps of `plant` from `x0`, optionally recording the trajectory.
pub fn run_lqr<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    plant: &PoincareMap<'_, R, NS, US, NF, UF>,
    lqr: &Lqr,
    x0: &[f64],
    steps: usize,
    mut traj: Option<&mut Trajectory<'_, R, NS, US, NF, UF>>,
) -> LqrRun
where
    R: Robot<NS, US, NF, UF>,
{
    let robot = plant.robot;
    let (mut q, mut qd) = plant.state(x0);
    let mut x = x0.to_vec();
    let (mut origin, mut t) = (0.0, 0.0);
    let mut out = LqrRun {
        start: x0.to_vec(),
        start_error_norm: dist(x0, &lqr.x_star),
        steps: Vec::new(),
        failure: None,
        failed_u: None,
    };
    for k in 1..=steps {
        let (u, saturated) = lqr.control(&x);
        let mut held = Held {
            p: &lqr.param,
            u: &u,
        };
        let fu = lqr.param.flight_input(&u);
        let result = match traj.as_deref_mut() {
            Some(tr) => robot.step_with_flight((q, qd), &mut held, fu, origin, t, tr),
            None => robot.step_with_flight((q, qd), &mut held, fu, origin, t, &mut NoRecord),
        };
        match result {
            Ok(s) => {
                x = plant.section(&s.next.0, &s.next.1);
                out.steps.push(LqrStep {
                    step: k,
                    touchdown_error_norm: dist(&x, &lqr.x_star),
                    touchdown_state: x.clone(),
                    u,
                    saturated,
                    stance_duration: s.stance_duration,
                    flight_duration: s.flight_duration,
                    step_length: s.step_vector.x,
                    min_normal_force: s.min_normal_force,
                });
                t += s.stance_duration + s.flight_duration;
                origin += s.step_vector.x;
                (q, qd) = s.next;
                if let Some(tr) = traj.as_deref_mut() {
                    tr.touchdown();
                }
            }
            Err(f) => {
                out.failure = Some(f);
                out.failed_u = Some(u);
                break;
            }
        }
    }
    out
}

/// Settings of the region search.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct RegionOptions {
    /// Steps per trial run (default 20).
    pub steps: usize,
    /// Largest deviation tried (fraction, default 0.2 = 20 %).
    pub max_deviation: f64,
    /// Bisection stops when the bracket is narrower than this (fraction, default 1e-4 = 0.01 %).
    pub resolution: f64,
    /// A run "comes back" if it completes every step and its last touchdown error is at most
    /// this fraction of its initial error (default 0.01).
    pub return_ratio: f64,
}

impl Default for RegionOptions {
    fn default() -> RegionOptions {
        RegionOptions {
            steps: 20,
            max_deviation: 0.2,
            resolution: 1e-4,
            return_ratio: 0.01,
        }
    }
}

/// One bisection trial (over every start of the direction).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Trial {
    /// Deviation tried (fraction).
    pub deviation: f64,
    /// Whether every start came back.
    pub returned: bool,
    /// Fewest steps completed over the starts.
    pub steps_completed: usize,
    /// Largest last touchdown error over the starts that completed every step (NaN-free: `None` if none).
    pub final_error_norm: Option<f64>,
    /// Why the first start that did not come back failed: a failure kind, `zmp_left_foot`,
    /// `contact_infeasible`, or `not_returned` (all steps done, error not reduced enough).
    pub reason: Option<String>,
}

/// The largest deviation that comes back, and the trials that found it.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Region {
    /// Largest deviation that came back (fraction); a lower bound on the region.
    pub region: f64,
    /// Smallest deviation tried that did not come back (`None`: even `max_deviation` came back).
    pub fails_at: Option<f64>,
    /// Every trial, in order.
    pub trials: Vec<Trial>,
}

/// Bisection on the deviation, assuming the set that comes back is an interval `[0, region]`.
pub fn bisect_region(opts: &RegionOptions, mut trial: impl FnMut(f64) -> Trial) -> Region {
    let mut trials = Vec::new();
    let top = trial(opts.max_deviation);
    let top_ok = top.returned;
    trials.push(top);
    if top_ok {
        return Region {
            region: opts.max_deviation,
            fails_at: None,
            trials,
        };
    }
    let (mut lo, mut hi) = (0.0, opts.max_deviation);
    while hi - lo > opts.resolution {
        let mid = 0.5 * (lo + hi);
        let t = trial(mid);
        if t.returned {
            lo = mid;
        } else {
            hi = mid;
        }
        trials.push(t);
    }
    Region {
        region: lo,
        fails_at: Some(hi),
        trials,
    }
}

/// Whether one run's errors count as "came back".
fn came_back(start: f64, last: f64, completed: usize, opts: &RegionOptions) -> bool {
    completed == opts.steps && last.is_finite() && last <= opts.return_ratio * start
}

fn summarize(
    p: f64,
    outcomes: &[(usize, f64, Option<String>)],
    start_errs: &[f64],
    opts: &RegionOptions,
) -> Trial {
    let mut returned = true;
    let mut reason = None;
    let mut worst: Option<f64> = None;
    for ((done, last, why), e0) in outcomes.iter().zip(start_errs) {
        if *done == opts.steps {
            worst = Some(worst.map_or(*last, |w: f64| w.max(*last)));
        }
        if why.is_some() || !came_back(*e0, *last, *done, opts) {
            returned = false;
            if reason.is_none() {
                reason = Some(why.clone().unwrap_or_else(|| "not_returned".into()));
            }
        }
    }
    Trial {
        deviation: p,
        returned,
        steps_completed: outcomes.iter().map(|o| o.0).min().unwrap_or(0),
        final_error_norm: worst,
        reason,
    }
}

/// The LQR's region along `direction` on `plant`.
pub fn lqr_region<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    plant: &PoincareMap<'_, R, NS, US, NF, UF>,
    lqr: &Lqr,
    direction: &Direction,
    opts: &RegionOptions,
) -> Region
where
    R: Robot<NS, US, NF, UF>,
{
    bisect_region(opts, |p| {
        let starts = deviated_starts(&lqr.x_star, p, direction);
        let mut outcomes = Vec::new();
        let mut errs = Vec::new();
        for x0 in &starts {
            let run = run_lqr(plant, lqr, x0, opts.steps, None);
            errs.push(run.start_error_norm);
            outcomes.push((
                run.steps.len(),
                run.final_error_norm(),
                run.failure.as_ref().map(|f| f.kind().to_string()),
            ));
            if run.failure.is_some() {
                break;
            }
        }
        summarize(p, &outcomes, &errs, opts)
    })
}

/// The finite-time controller's region along `direction` (same criterion as [`lqr_region`]).
///
/// `plant` should have its contact check off (as [`run_controlled`] expects). With `foot =
/// Some(L)` a run also has to keep the ZMP on a foot of length `L` centred on the ankle and the
/// contact feasible (N > 0) in every stance: the fair comparison with the point-footed LQR.
pub fn ftc_region<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    plant: &PoincareMap<'_, R, NS, US, NF, UF>,
    controller: &FtcController<'_, R, NS, US, NF, UF>,
    x_star: &[f64],
    direction: &Direction,
    foot: Option<f64>,
    opts: &RegionOptions,
) -> Region
where
    R: Robot<NS, US, NF, UF>,
{
    bisect_region(opts, |p| {
        let starts = deviated_starts(x_star, p, direction);
        let mut outcomes = Vec::new();
        let mut errs = Vec::new();
        for x0 in &starts {
            let run = run_controlled(plant, controller, x0, x_star, opts.steps);
            errs.push(run.start_error_norm);
            let mut why = run.failure.as_ref().map(|f| f.kind().to_string());
            if let (None, Some(l)) = (&why, foot) {
                for s in &run.steps {
                    if s.zmp_left_foot(l) {
                        why = Some("zmp_left_foot".into());
                        break;
                    }
                    if !s.contact_feasible {
                        why = Some("contact_infeasible".into());
                        break;
                    }
                }
            }
            let last = run
                .steps
                .last()
                .map_or(run.start_error_norm, |s| s.touchdown_error_norm);
            let stop = why.is_some();
            outcomes.push((run.steps.len(), last, why));
            if stop {
                break;
            }
        }
        summarize(p, &outcomes, &errs, opts)
    })
}

/// A designed LQR at a gait, ready for runs (what `stride lqr` and `stride lqr-region` share).
pub struct LqrSetup<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>
where
    R: Robot<NS, US, NF, UF>,
{
    /// The model's registry entry.
    pub entry: &'static ModelEntry,
    /// The robot's parameter values, in the model file's order.
    pub values: Vec<f64>,
    /// The gait.
    pub gait: Gait,
    /// The controller.
    pub lqr: Lqr,
    /// The active gait the controller regulates to (`None`: the passive gait).
    pub active: Option<crate::active::optimize::Start>,
    _r: std::marker::PhantomData<fn() -> R>,
}

impl<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>
    LqrSetup<R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    /// Finds the passive gait at `speed` (default: the model's default gait) and designs the
    /// LQR there.
    pub fn new(
        entry: &'static ModelEntry,
        values: &[f64],
        speed: Option<f64>,
        settings: &LqrSettings,
    ) -> Result<Self, ControlError> {
        Self::about(entry, values, speed, None, settings)
    }

    /// [`LqrSetup::new`], or with `active` the LQR about that active gait
    /// ([`crate::control::active::scheduled_gait`], [`design_about`]; `speed` is then unused).
    pub fn about(
        entry: &'static ModelEntry,
        values: &[f64],
        speed: Option<f64>,
        active: Option<&crate::active::optimize::Start>,
        settings: &LqrSettings,
    ) -> Result<Self, ControlError> {
        if let Some(v) = speed {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ControlError::BadSpeed { value: v });
            }
        }
        let mut robot = Hybrid::<R, NS, US, NF, UF>::from_values(values)
            .ok_or(ControlError::ParameterCount)?
            .without_contact_check();
        robot.integrator = settings.integrator;
        let map = PoincareMap::new(&robot);
        let opts = SearchOptions {
            jacobian: settings.linearization,
            ..SearchOptions::default()
        };
        let gait = match (active, speed) {
            (Some(a), _) => crate::control::active::scheduled_gait(&robot, a)?,
            (None, Some(v)) => map.gait_at(v, &opts)?,
            (None, None) => map.default_gait(&opts)?,
        };
        let lqr = design_about(
            &map,
            &gait.x,
            gait.step.stance_duration,
            active.map(|a| &a.schedule),
            settings,
        )?;
        Ok(LqrSetup {
            entry,
            values: values.to_vec(),
            gait,
            lqr,
            active: active.cloned(),
            _r: std::marker::PhantomData,
        })
    }

    /// The simulated robot of the runs (contact check per [`LqrSettings::min_normal_fraction`]).
    pub fn plant(&self) -> Hybrid<R, NS, US, NF, UF> {
        let mut b = Hybrid::from_values(&self.values).expect("the values were checked");
        b.limits.min_normal_fraction = self.lqr.settings.min_normal_fraction;
        b.integrator = self.lqr.settings.integrator;
        b
    }

    /// The `settings` echo.
    pub fn settings_json(
        &self,
        deviation: Option<f64>,
        direction: &Direction,
    ) -> serde_json::Value {
        let s = &self.lqr.settings;
        let tol = crate::numerics::integrate::Tolerances::default();
        json!({
            "model": self.entry.name,
            "speed": self.gait.step.speed,
            "gait": if self.active.is_some() { "active" } else { "passive" },
            "q": s.q, "r": s.r,
            "parametrization": self.lqr.param.json(),
            "deviation": deviation,
            "direction": direction,
            "actuator_limits": {"torque": s.limits.torque, "force": s.limits.force},
            "unit_mode": s.unit_mode,
            "linearization": s.linearization,
            "fd_steps": s.fd,
            "contact_check": s.min_normal_fraction.is_finite(),
            "min_normal_fraction": if s.min_normal_fraction.is_finite() { json!(s.min_normal_fraction) } else { json!("off") },
            "rtol": tol.rtol, "atol": tol.atol, "event_tol": tol.event_tol,
            "integrator": s.integrator, "dop853_scale": tol.dop853_scale, "h_max": tol.h_max, "guard_spacing": tol.guard_spacing,
        })
    }
    /// The design's summary: gain, eigenvalues, the unit multiplier.
    pub fn design_json(&self) -> serde_json::Value {
        let l = &self.lqr;
        let rows = |m: &DMatrix<f64>| {
            (0..m.nrows())
                .map(|i| m.row(i).iter().copied().collect::<Vec<f64>>())
                .collect::<Vec<_>>()
        };
        let ev = |v: &[(f64, f64)]| {
            v.iter()
                .map(|(re, im)| json!({"re": re, "im": im}))
                .collect::<Vec<_>>()
        };
        json!({
            "k": l.k_rows(),
            "a": rows(&l.lin.a), "b": rows(&l.lin.b),
            "open_loop_multipliers": ev(&l.lin.open_loop_multipliers),
            "closed_loop_eigenvalues": ev(&l.closed_loop_eigenvalues),
            "closed_loop_spectral_radius": l.closed_loop_spectral_radius,
            "unit_multiplier": l.unit,
            "dare_residual": l.dare.residual,
            "dare_iterations": l.dare.iterations,
            "fixed_point_residual": l.lin.fixed_point_residual,
        })
    }
}

fn run_json(run: &LqrRun) -> serde_json::Value {
    json!({
        "start": run.start, "start_error_norm": run.start_error_norm,
        "steps": run.steps, "failure": run.failure, "failed_u": run.failed_u,
        "final_error_norm": run.final_error_norm(),
    })
}

/// `stride lqr --deviation p [--direction ...] [--steps N]`: the JSON (`settings`, `k`, per
/// step `touchdown_error_norm` and `u`, `failure`) and the first failure as a sentence. One start gives the run's fields at the top
/// level; several (random directions) give `runs`. `traj` records the first run.
pub fn lqr_json<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    setup: &LqrSetup<R, NS, US, NF, UF>,
    deviation: f64,
    direction: &Direction,
    steps: usize,
    traj: Option<&mut Trajectory<'_, R, NS, US, NF, UF>>,
) -> (serde_json::Value, Option<String>)
where
    R: Robot<NS, US, NF, UF>,
{
    let plant = setup.plant();
    let map = PoincareMap::new(&plant);
    let starts = deviated_starts(&setup.gait.x, deviation, direction);
    let mut traj = traj;
    let runs: Vec<LqrRun> = starts
        .iter()
        .enumerate()
        .map(|(i, x0)| {
            run_lqr(
                &map,
                &setup.lqr,
                x0,
                steps,
                if i == 0 { traj.as_deref_mut() } else { None },
            )
        })
        .collect();
    let mut v = if runs.len() == 1 {
        run_json(&runs[0])
    } else {
        json!({"runs": runs.iter().map(run_json).collect::<Vec<_>>()})
    };
    let mut settings = setup.settings_json(Some(deviation), direction);
    settings["steps"] = json!(steps);
    v["settings"] = settings;
    v["fixed_point"] = json!(setup.gait.x);
    v["u_names"] = json!(setup.lqr.param.names());
    for (key, val) in setup.design_json().as_object().expect("object") {
        v[key] = val.clone();
    }
    let failure = runs.iter().enumerate().find_map(|(i, r)| {
        let which = if runs.len() > 1 {
            format!("run {i}: ")
        } else {
            String::new()
        };
        r.failure
            .as_ref()
            .map(|f| format!("{which}step {} failed: {f}", r.steps.len() + 1))
    });
    (v, failure)
}

/// `stride lqr-region [--direction ...]`: `region` (the LQR's), `ftc_region` (the finite-time
/// controller's, with its ankle torque and no contact requirement), `ftc_region_feasible` (the
/// finite-time controller's when its ZMP must stay on the model's foot and its contact must
/// stay feasible), `closed_loop_spectral_radius`, and each bisection's `trials`.
pub fn lqr_region_json<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    setup: &LqrSetup<R, NS, US, NF, UF>,
    direction: &Direction,
    opts: &RegionOptions,
) -> serde_json::Value
where
    R: Robot<NS, US, NF, UF>,
{
    let plant = setup.plant();
    let map = PoincareMap::new(&plant);
    let lqr = lqr_region(&map, &setup.lqr, direction, opts);
    // the finite-time controller on the same gait, as in `stride ftc` (contact reported, not enforced)
    let mut fplant = Hybrid::<R, NS, US, NF, UF>::from_values(&setup.values)
        .expect("the values were checked")
        .without_contact_check();
    fplant.integrator = setup.lqr.settings.integrator;
    let fmap = PoincareMap::new(&fplant);
    let model = fplant.model.clone();
    let foot = R::foot_length(&model);
    let (q, qd) = fmap.state(&setup.gait.x);
    let gains = Gains::for_coordinates(NS);
    let zmp = ZmpSettings::default();
    let stance = setup.gait.step.stance_duration;
    let ftc = applies::<R, NS, US, NF, UF>(&model, &q)
        .and_then(|()| match &setup.active {
            None => Reference::passive(
                &model,
                q,
                qd,
                stance,
                3.0 * stance,
                &fplant.tol,
                fplant.integrator.method(true),
            ),
            // about an active gait: the stance under its schedule (its flight must be passive,
            // as the finite-time runs hold every flight input at zero)
            Some(a) if a.schedule.flight.iter().any(|u| *u != 0.0) => {
                Err(ControlError::ActiveGait {
                    reason: "its flight is not passive: the finite-time runs hold every flight input at zero".into(),
                })
            }
            Some(a) => {
                let input =
                    |t: f64| SVector::<f64, US>::from_fn(|i, _| a.schedule.stance_input(i, t));
                Reference::open_loop(
                    &model,
                    (q, qd, stance),
                    &input,
                    3.0 * stance,
                    &fplant.tol,
                    fplant.integrator.method(true),
                )
            }
        })
        .map(|reference| {
            let controller = FtcController {
                model: &model,
                reference: &reference,
                gains: &gains,
                zmp: &zmp,
                disturbance: &Disturbance::default(),
            };
            let region =
                |foot| ftc_region(&fmap, &controller, &setup.gait.x, direction, foot, opts);
            (region(None), foot.map(|l| region(Some(l))))
        });
    let mut settings = setup.settings_json(None, direction);
    settings["region"] = json!(opts);
    settings["ftc"] =
        json!({"gains": gains, "zmp_min_normal": zmp.min_normal_fraction, "foot": foot});
    let mut v = json!({
        "settings": settings,
        "region": lqr.region,
        "fails_at": lqr.fails_at,
        "closed_loop_spectral_radius": setup.lqr.closed_loop_spectral_radius,
        "k": setup.lqr.k_rows(),
        "unit_multiplier": setup.lqr.unit,
        "trials": lqr.trials,
    });
    match ftc {
        Ok((free, fair)) => {
            v["ftc_region"] = json!(free.region);
            v["ftc_fails_at"] = json!(free.fails_at);
            v["ftc_trials"] = json!(free.trials);
            if let Some(fair) = fair {
                v["ftc_region_feasible"] = json!(fair.region);
                v["ftc_feasible_fails_at"] = json!(fair.fails_at);
                v["ftc_feasible_trials"] = json!(fair.trials);
            }
        }
        Err(e) => {
            v["ftc_error"] = json!(e.to_string());
        }
    }
    v
}

/// What `stride lqr` gives: the JSON of [`lqr_json`], its first failure as a sentence, and
/// the first run's trajectory as CSV.
pub struct LqrRuns {
    /// The JSON.
    pub json: serde_json::Value,
    /// The first failure, as a sentence.
    pub failure: Option<String>,
    /// The first run's time series ([`Trajectory::csv`]).
    pub csv: String,
}

/// A designed LQR at a gait of one robot behind an object-safe trait: what the LQR commands
/// ask of it ([`LqrSetup`] implements it for every robot).
pub trait LqrDesign {
    /// The gait.
    fn gait(&self) -> &Gait;
    /// The controller.
    fn lqr(&self) -> &Lqr;
    /// Runs from the starts at `deviation` along `direction`, `steps` steps each
    /// ([`lqr_json`]), the first one recorded.
    fn runs(&self, deviation: f64, direction: &Direction, steps: usize) -> LqrRuns;
    /// The regions of the LQR and of the finite-time controller ([`lqr_region_json`]).
    fn region_json(&self, direction: &Direction, opts: &RegionOptions) -> serde_json::Value;
}

impl<R, const NS: usize, const US: usize, const NF: usize, const UF: usize> LqrDesign
    for LqrSetup<R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    fn gait(&self) -> &Gait {
        &self.gait
    }
    fn lqr(&self) -> &Lqr {
        &self.lqr
    }
    fn runs(&self, deviation: f64, direction: &Direction, steps: usize) -> LqrRuns {
        let plant = self.plant();
        let mut traj = Trajectory::<R, NS, US, NF, UF>::new(&plant.model, 3);
        let (json, failure) = lqr_json(self, deviation, direction, steps, Some(&mut traj));
        LqrRuns {
            json,
            failure,
            csv: traj.csv(),
        }
    }
    fn region_json(&self, direction: &Direction, opts: &RegionOptions) -> serde_json::Value {
        lqr_region_json(self, direction, opts)
    }
}

/// A robot whose event-based LQR can be designed, behind an object-safe trait (implemented
/// for every robot's [`Hybrid`]; a [`crate::catalog::RobotHandle`] holds one).
pub trait LqrRobot: Sync {
    /// The documented defaults ([`LqrSettings::for_robot`]) for a section of dimension `n`.
    fn lqr_settings(&self, n: usize, stance_intervals: usize) -> LqrSettings;
    /// [`LqrSetup::about`]: the LQR of `settings` about the active gait `active`, else at the
    /// passive gait of `speed` (the default gait without), of the robot with parameter values
    /// `values`.
    fn lqr_setup(
        &self,
        entry: &'static ModelEntry,
        values: &[f64],
        speed: Option<f64>,
        active: Option<&crate::active::optimize::Start>,
        settings: &LqrSettings,
    ) -> Result<Box<dyn LqrDesign>, ControlError>;
}

impl<R, const NS: usize, const US: usize, const NF: usize, const UF: usize> LqrRobot
    for Hybrid<R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    fn lqr_settings(&self, n: usize, stance_intervals: usize) -> LqrSettings {
        LqrSettings::for_robot::<R, NS, US, NF, UF>(n, stance_intervals)
    }
    fn lqr_setup(
        &self,
        entry: &'static ModelEntry,
        values: &[f64],
        speed: Option<f64>,
        active: Option<&crate::active::optimize::Start>,
        settings: &LqrSettings,
    ) -> Result<Box<dyn LqrDesign>, ControlError> {
        let setup = LqrSetup::<R, NS, US, NF, UF>::about(entry, values, speed, active, settings)?;
        Ok(Box::new(setup))
    }
}
