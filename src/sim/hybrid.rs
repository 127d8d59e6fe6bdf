//! The hybrid running simulator: stance → takeoff → flight → touchdown → next stance,
//! in world coordinates, with every failure a typed outcome (paper sections 2.3, 2.4, 3.2).
//!
//! Stance states are `N × 2` matrices `[q_s q̇_s]` in the stance frame (stance foot pinned at
//! the frame origin, which sits at world `(foot_x, 0)`); flight states `[q_f q̇_f]` in the
//! same frame as the stance before it. A touchdown moves the frame origin to the new foot.
//! The robot's roles ([`Robot::ROLES`]) say which point's height means a fall and which
//! stance coordinate must stay positive. A Rosenbrock method gets each phase's Jacobian in
//! closed form ([`Hybrid::stance_jacobian`]: the generated derivatives and the controller's
//! [`StanceControl::input_jacobian`]; in flight the derivatives at the held input).

use crate::model::phase::{Crossing, Dynamics, Event, ModelParams, Phase};
use crate::model::robot::Robot;
use crate::numerics::integrate::{
    Accepted, DenseStep, Guard, Integration, IntegrationError, Integrator, JacobianSource, State,
    Stats, Stop, Tolerances,
};
use nalgebra::{DMatrix, SMatrix, SVector, Vector2};
use std::marker::PhantomData;
use std::ops::AddAssign;

/// Time bounds of one phase; past them the step fails.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// Longest stance, in s.
    pub max_stance: f64,
    /// Longest flight, in s.
    pub max_flight: f64,
    /// Smallest normal force allowed in stance, as a fraction of the robot's weight;
    /// `f64::NEG_INFINITY` turns the contact check off
    /// (negative: the ground may pull this much before the contact counts as lost;
    /// N is exactly zero at touchdown and takeoff, where the spring is at rest).
    pub min_normal_fraction: f64,
}

/// The default longest stance and longest flight, s: long enough for the passive gaits
/// with long flights (the paper's robot with k = 4000 N/m has running gaits with 2 s flights),
/// and a bound on the work of a step that never lands.
pub const MAX_PHASE_TIME: f64 = 10.0;

impl Default for Limits {
    /// [`MAX_PHASE_TIME`] per phase; the ground may "pull" at most 1 % of the robot's weight.
    ///
    /// The tolerance is needed: with a point mass on the stance thigh, the ground must
    /// pull slightly near touchdown and takeoff, where the spring force vanishes (about
    /// −0.5 N, 0.25 % of the weight, in the biped's 3 m/s passive gait).
    fn default() -> Limits {
        Limits {
            max_stance: MAX_PHASE_TIME,
            max_flight: MAX_PHASE_TIME,
            min_normal_fraction: -0.01,
        }
    }
}

/// Which phase a failure happened in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PhaseKind {
    /// Stance.
    Stance,
    /// Flight.
    Flight,
}

impl std::fmt::Display for PhaseKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            PhaseKind::Stance => "stance",
            PhaseKind::Flight => "flight",
        })
    }
}

/// Why a step failed. Every variant carries the time (from the start of the step's phase
/// sequence, in s) and the state where it happened.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
#[allow(missing_docs)]
pub enum Failure {
    /// The fall point (the hip) reached the ground: the robot fell.
    HipOnGround {
        t: f64,
        phase: PhaseKind,
        state: Vec<f64>,
    },
    /// The stance leg did not return to its rest length within the time bound.
    NoTakeoff { t: f64, state: Vec<f64> },
    /// The swing foot did not reach the ground within the time bound.
    NoTouchdown { t: f64, state: Vec<f64> },
    /// The ground would have to pull on the foot: the contact model no longer holds.
    NegativeNormalForce {
        t: f64,
        normal_force: f64,
        state: Vec<f64>,
    },
    /// The spring coordinate (the stance shank length `b`) reached zero: the leg collapsed.
    LegCollapsed { t: f64, state: Vec<f64> },
    /// The integrator's step size collapsed.
    StepSizeCollapse {
        t: f64,
        h: f64,
        phase: PhaseKind,
        state: Vec<f64>,
    },
    /// The integrator needed more steps than its budget.
    TooManySteps {
        t: f64,
        steps: usize,
        phase: PhaseKind,
        state: Vec<f64>,
    },
    /// The dynamics produced a non-finite value (singular mass matrix or a blow-up).
    NonFinite {
        t: f64,
        phase: PhaseKind,
        state: Vec<f64>,
    },
    /// The touchdown's momentum equations were singular.
    SingularImpact { t: f64, state: Vec<f64> },
    /// A sampled-data stance controller found no input at a sample instant (its
    /// optimization was infeasible or its solver failed; `reason` says which).
    NoInput {
        t: f64,
        reason: String,
        state: Vec<f64>,
    },
    /// The step's outcome is not differentiable here (a grazing event, or a Jacobian that
    /// cannot be formed): [`crate::sim::variational`] found no derivative.
    NotDifferentiable {
        t: f64,
        reason: String,
        state: Vec<f64>,
    },
}

impl Failure {
    /// A one-line description for people.
    pub fn describe(&self) -> String {
        match self {
            Failure::HipOnGround { t, phase, .. } => format!("the robot fell: its fall point reached the ground in {phase} at t = {t:.4} s"),
            Failure::NoTakeoff { t, .. } => format!("no takeoff within {t:.2} s of stance"),
            Failure::NoTouchdown { t, .. } => format!("no touchdown within {t:.2} s of flight"),
            Failure::NegativeNormalForce { t, normal_force, .. } => format!("the ground would have to pull on the foot (N = {normal_force:.3} N) at t = {t:.4} s"),
            Failure::LegCollapsed { t, .. } => format!("the stance leg collapsed (its spring coordinate reached 0) at t = {t:.4} s"),
            Failure::StepSizeCollapse { t, h, phase, .. } => format!("the integrator's step size collapsed to {h:e} s in {phase} at t = {t:.4} s"),
            Failure::TooManySteps { t, steps, phase, .. } => format!("the integrator gave up after {steps} steps in {phase} at t = {t:.4} s (the motion became too fast to follow)"),
            Failure::NonFinite { t, phase, .. } => format!("the dynamics became non-finite in {phase} at t = {t:.4} s"),
            Failure::SingularImpact { t, .. } => format!("the touchdown equations were singular at t = {t:.4} s"),
            Failure::NoInput { t, reason, .. } => format!("the stance controller found no input at t = {t:.4} s: {reason}"),
            Failure::NotDifferentiable { t, reason, .. } => format!("the step is not differentiable at t = {t:.4} s: {reason}"),
        }
    }

    /// The failure's kind as a short name.
    pub fn kind(&self) -> &'static str {
        match self {
            Failure::HipOnGround { .. } => "hip_on_ground",
            Failure::NoTakeoff { .. } => "no_takeoff",
            Failure::NoTouchdown { .. } => "no_touchdown",
            Failure::NegativeNormalForce { .. } => "negative_normal_force",
            Failure::LegCollapsed { .. } => "leg_collapsed",
            Failure::StepSizeCollapse { .. } => "step_size_collapse",
            Failure::TooManySteps { .. } => "too_many_steps",
            Failure::NonFinite { .. } => "non_finite",
            Failure::SingularImpact { .. } => "singular_impact",
            Failure::NoInput { .. } => "no_input",
            Failure::NotDifferentiable { .. } => "not_differentiable",
        }
    }
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.describe())
    }
}

impl std::error::Error for Failure {}

/// What the recorder is told about each accepted integration step of a phase with `N`
/// coordinates (states are `N × 2`: columns q and q̇).
pub struct Sample<'a, const N: usize> {
    /// Stance or flight.
    pub phase: PhaseKind,
    /// Time at the start of this phase (from the start of the run).
    pub phase_start: f64,
    /// World x of the phase frame's origin.
    pub origin_x: f64,
    /// The step's interpolant in phase-local time.
    pub dense: &'a DenseStep<N, 2>,
}

/// Receives the trajectory as it is computed (both phases); no-op by default.
pub trait Recorder<const NS: usize, const NF: usize> {
    /// Whether this recorder looks at the steps: a step for one that does not skips
    /// building interpolants that cost evaluations (DOP853's). True by default.
    fn records(&self) -> bool {
        true
    }
    /// A stance step.
    fn stance(&mut self, _s: &Sample<'_, NS>) {}
    /// A flight step.
    fn flight(&mut self, _s: &Sample<'_, NF>) {}
}

/// Records nothing.
pub struct NoRecord;
impl<const NS: usize, const NF: usize> Recorder<NS, NF> for NoRecord {
    fn records(&self) -> bool {
        false
    }
}

/// The stance input: `u = control(t, q, q̇)` with `t` from the start of the stance.
pub trait StanceControl<const NS: usize, const US: usize> {
    /// The input at this instant.
    fn input(&mut self, t: f64, q: &SVector<f64, NS>, qd: &SVector<f64, NS>) -> SVector<f64, US>;
    /// A generalized force from outside the robot (a push), added to `B u`; zero by default.
    fn external(
        &mut self,
        _t: f64,
        _q: &SVector<f64, NS>,
        _qd: &SVector<f64, NS>,
    ) -> SVector<f64, NS> {
        SVector::zeros()
    }
    /// The input at this instant, given the plant's dynamics there: a controller whose
    /// model is the plant's uses them instead of evaluating its own (one dynamics
    /// evaluation per right-hand side). By default [`StanceControl::input`].
    fn input_given(
        &mut self,
        t: f64,
        q: &SVector<f64, NS>,
        qd: &SVector<f64, NS>,
        _plant: &Dynamics<NS, US>,
    ) -> SVector<f64, US> {
        self.input(t, q, qd)
    }
    /// Whether the stance is unactuated (the input is always zero and there is no push):
    /// the right-hand side then skips the controller. False by default.
    fn is_passive(&self) -> bool {
        false
    }
    /// Whether the input is fixed in advance, a function of time alone (as the event-based
    /// LQR's held inputs): such a stance is as smooth as a passive one, and
    /// [`Integrator::Auto`] integrates it like one. By default [`StanceControl::is_passive`],
    /// or true for a sampled-data controller (its held input makes each segment smooth).
    fn open_loop(&self) -> bool {
        self.is_passive() || self.sample_period().is_some()
    }
    /// Whether [`StanceControl::input_jacobian`] gives the input's derivatives in closed
    /// form (then a Rosenbrock method's Jacobian of the closed loop is assembled from the
    /// generated derivatives instead of differences of the whole right-hand side). By default
    /// [`StanceControl::open_loop`]: an input fixed in advance or held does not depend on the
    /// state.
    fn has_input_jacobian(&self) -> bool {
        self.open_loop()
    }
    /// `(∂u/∂q, ∂u/∂q̇)` at this instant (only asked where
    /// [`StanceControl::has_input_jacobian`] is true): zero by default, right for an input
    /// fixed in advance or held.
    fn input_jacobian(
        &mut self,
        _t: f64,
        _q: &SVector<f64, NS>,
        _qd: &SVector<f64, NS>,
    ) -> (SMatrix<f64, US, NS>, SMatrix<f64, US, NS>) {
        (SMatrix::zeros(), SMatrix::zeros())
    }
    /// The sample period of a sampled-data controller, s: [`Hybrid::stance`] calls
    /// [`StanceControl::sample`] at t = 0, T, 2T, … and restarts its integration there, and
    /// [`StanceControl::input`] returns the input held since the last sample. `None` (the
    /// default): the input is evaluated at every right-hand side.
    fn sample_period(&self) -> Option<f64> {
        None
    }
    /// Whether what [`StanceControl::sample`] holds depends on the state at the sample (a
    /// feedback law), so that the step's derivatives cannot be carried through it. By
    /// default whenever there is a sample period; false for a schedule fixed in advance whose
    /// samples only split the integration at its kinks.
    fn samples_state(&self) -> bool {
        self.sample_period().is_some()
    }
    /// At a sample instant `t`: computes the input to hold until the next one; `Err(reason)`
    /// if there is none (the stance then fails with [`Failure::NoInput`]). Nothing by default.
    fn sample(
        &mut self,
        _t: f64,
        _q: &SVector<f64, NS>,
        _qd: &SVector<f64, NS>,
    ) -> Result<(), NoInputError> {
        Ok(())
    }
}

/// Why a sampled-data controller has no input at a sample instant (its own error, boxed:
/// the simulator only reports its message in [`Failure::NoInput`]).
pub type NoInputError = Box<dyn std::error::Error + Send + Sync>;

/// No actuation.
pub struct Passive;
impl<const NS: usize, const US: usize> StanceControl<NS, US> for Passive {
    fn input(
        &mut self,
        _t: f64,
        _q: &SVector<f64, NS>,
        _qd: &SVector<f64, NS>,
    ) -> SVector<f64, US> {
        SVector::zeros()
    }
    fn is_passive(&self) -> bool {
        true
    }
}

/// The result of one running step.
#[derive(Clone, Debug, PartialEq)]
pub struct Step<const NS: usize, const NF: usize> {
    /// Stance state at the start.
    pub start: (SVector<f64, NS>, SVector<f64, NS>),
    /// Stance state just before takeoff.
    pub takeoff_stance: (SVector<f64, NS>, SVector<f64, NS>),
    /// Flight state just after takeoff.
    pub takeoff_flight: (SVector<f64, NF>, SVector<f64, NF>),
    /// Flight state just before touchdown.
    pub touchdown_flight: (SVector<f64, NF>, SVector<f64, NF>),
    /// Stance state just after touchdown and relabeling (the next step's start).
    pub next: (SVector<f64, NS>, SVector<f64, NS>),
    /// Stance duration, s.
    pub stance_duration: f64,
    /// Flight duration, s.
    pub flight_duration: f64,
    /// Displacement of the stance foot (new minus old), m.
    pub step_vector: Vector2<f64>,
    /// Total energy at the start, before touchdown, and after it.
    pub energy: [f64; 3],
    /// Smallest value of each stance coordinate during the stance.
    pub stance_min: SVector<f64, NS>,
    /// Smallest ground normal force at the accepted integration steps of the stance, N.
    pub min_normal_force: f64,
    /// Integration counters.
    pub stats: Stats,
}

/// A passive half step from mid-stance to the flight's apex ([`Hybrid::stance_to_apex`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Apex<const NS: usize, const NF: usize> {
    /// Stance state just before takeoff.
    pub takeoff: (SVector<f64, NS>, SVector<f64, NS>),
    /// Flight state at the apex.
    pub apex: (SVector<f64, NF>, SVector<f64, NF>),
    /// Flight time from takeoff to the apex, s.
    pub flight_time: f64,
}

/// The end of one stance ([`Hybrid::stance`]).
#[derive(Clone, Debug, PartialEq)]
pub struct StanceEnd<const NS: usize> {
    /// Coordinates just before takeoff.
    pub q: SVector<f64, NS>,
    /// Velocities just before takeoff.
    pub qd: SVector<f64, NS>,
    /// Stance duration, s.
    pub duration: f64,
    /// Total energy at the start.
    pub energy: f64,
    /// Smallest value of each stance coordinate during the stance.
    pub stance_min: SVector<f64, NS>,
    /// Smallest ground normal force at the accepted integration steps, N.
    pub min_normal_force: f64,
    /// Integration counters.
    pub stats: Stats,
}

/// A running robot: the hybrid simulator of one generated model (see [`Robot`]).
pub struct Hybrid<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>
where
    R: Robot<NS, US, NF, UF>,
{
    /// The generated model (parameters and coefficients).
    pub model: R::Model,
    /// Integration settings.
    pub tol: Tolerances,
    /// Phase time bounds and the contact tolerance.
    pub limits: Limits,
    /// The integration method of each phase (by default [`Integrator::Auto`]).
    pub integrator: Integrator,
    total_mass: f64,
    gravity: f64,
    _r: PhantomData<fn() -> R>,
}

impl<R, const NS: usize, const US: usize, const NF: usize, const UF: usize> Clone
    for Hybrid<R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    fn clone(&self) -> Self {
        Hybrid {
            model: self.model.clone(),
            tol: self.tol,
            limits: self.limits,
            integrator: self.integrator,
            total_mass: self.total_mass,
            gravity: self.gravity,
            _r: PhantomData,
        }
    }
}

/// `[q q̇]` as one `N × 2` state.
pub fn join<const N: usize>(q: &SVector<f64, N>, qd: &SVector<f64, N>) -> State<N, 2> {
    State::<N, 2>::from_columns(&[*q, *qd])
}

/// The columns q and q̇ of a state.
pub fn split<const N: usize>(y: &State<N, 2>) -> (SVector<f64, N>, SVector<f64, N>) {
    (y.column(0).into_owned(), y.column(1).into_owned())
}

fn to_vec<const N: usize>(y: &State<N, 2>) -> Vec<f64> {
    let (q, qd) = split(y);
    q.iter().chain(qd.iter()).copied().collect()
}

/// The minimum `(t, p(t))` of the quintic `p` on `[t0, t0 + h]` with value, slope and
/// curvature `(p, ṗ, p̈)` given at both ends, if the slope turns from negative to
/// non-negative (located by bisection on `ṗ`; the quintic matches the trajectory to O(h⁶)).
fn interior_min(t0: f64, h: f64, a: (f64, f64, f64), b: (f64, f64, f64)) -> Option<(f64, f64)> {
    let turns = a.1 < 0.0 && b.1 >= 0.0 && h > 0.0;
    if !turns {
        return None;
    }
    // the quintic Hermite basis in θ = (t − t0) / h and its θ-derivative
    let value = |th: f64| {
        let (t2, t3) = (th * th, th * th * th);
        let (t4, t5) = (t3 * th, t3 * t2);
        a.0 * (1.0 - 10.0 * t3 + 15.0 * t4 - 6.0 * t5)
            + h * a.1 * (th - 6.0 * t3 + 8.0 * t4 - 3.0 * t5)
            + h * h * a.2 * 0.5 * (t2 - 3.0 * t3 + 3.0 * t4 - t5)
            + b.0 * (10.0 * t3 - 15.0 * t4 + 6.0 * t5)
            + h * b.1 * (-4.0 * t3 + 7.0 * t4 - 3.0 * t5)
            + h * h * b.2 * 0.5 * (t3 - 2.0 * t4 + t5)
    };
    let slope = |th: f64| {
        let (t2, t3, t4) = (th * th, th * th * th, th * th * th * th);
        (a.0 - b.0) * (-30.0 * t2 + 60.0 * t3 - 30.0 * t4)
            + h * a.1 * (1.0 - 18.0 * t2 + 32.0 * t3 - 15.0 * t4)
            + h * h * a.2 * 0.5 * (2.0 * th - 9.0 * t2 + 12.0 * t3 - 5.0 * t4)
            + h * b.1 * (-12.0 * t2 + 28.0 * t3 - 15.0 * t4)
            + h * h * b.2 * 0.5 * (3.0 * t2 - 8.0 * t3 + 5.0 * t4)
    };
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..50 {
        let mid = 0.5 * (lo + hi);
        if slope(mid) < 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let m = value(hi);
    m.is_finite().then_some((t0 + hi * h, m))
}

/// The typed failure of an integration that could not go on, at run time `t0 + t`.
fn integration_failure<const N: usize>(
    e: IntegrationError<N, 2>,
    t0: f64,
    phase: PhaseKind,
) -> Failure {
    match e {
        IntegrationError::StepSizeCollapse { t, h, state } => Failure::StepSizeCollapse {
            t: t0 + t,
            h,
            phase,
            state: to_vec(&state),
        },
        IntegrationError::TooManySteps { t, steps, state } => Failure::TooManySteps {
            t: t0 + t,
            steps,
            phase,
            state: to_vec(&state),
        },
        IntegrationError::NonFinite { t, state } => Failure::NonFinite {
            t: t0 + t,
            phase,
            state: to_vec(&state),
        },
    }
}

/// The smallest value of each stance coordinate and the smallest normal force seen so far
/// in a stance.
struct StanceExtremes<const NS: usize> {
    stance_min: SVector<f64, NS>,
    min_normal: f64,
}

/// One stance's integration ([`Hybrid::stance`]): the robot, its controller (borrowed in
/// turn by the right-hand side, the guards and the sampling) and the contact threshold.
struct StanceRun<'h, 'c, R, const NS: usize, const US: usize, const NF: usize, const UF: usize>
where
    R: Robot<NS, US, NF, UF>,
{
    robot: &'h Hybrid<R, NS, US, NF, UF>,
    control: std::cell::RefCell<&'c mut dyn StanceControl<NS, US>>,
    /// Run time at the stance's start.
    t_start: f64,
    /// The smallest normal force the contact check allows, N.
    min_n: f64,
    /// Whether the contact is checked (`min_n` is finite).
    check_contact: bool,
}

impl<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>
    StanceRun<'_, '_, R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    /// The takeoff guard.
    fn takeoff(&self, y: &State<NS, 2>) -> f64 {
        let (q, qd) = split::<NS>(y);
        R::Takeoff::guard(&self.robot.model, &q, &qd)
    }

    /// The height of the point whose touching the ground is a fall.
    fn hip(&self, y: &State<NS, 2>) -> f64 {
        let (q, _) = split::<NS>(y);
        R::Stance::position(&self.robot.model, &q, R::ROLES.fall_point).map_or(f64::NAN, |p| p.y)
    }

    /// The ground's normal force under the actual input and any push.
    fn ground(&self, t: f64, y: &State<NS, 2>) -> f64 {
        let (q, qd) = split::<NS>(y);
        let (u, ext) = {
            let mut c = self.control.borrow_mut();
            (c.input(t, &q, &qd), c.external(t, &q, &qd))
        };
        self.robot
            .stance_acceleration_with(&q, &qd, &u, &ext)
            .map_or(f64::NAN, |qdd| self.robot.normal_force_with(&q, &qd, &qdd))
    }

    /// The contact guard: the normal force above the threshold (1 without the check).
    fn normal(&self, t: f64, y: &State<NS, 2>) -> f64 {
        if self.check_contact {
            self.ground(t, y) - self.min_n
        } else {
            1.0
        }
    }

    /// [`StanceRun::normal`] from the right-hand side's q̈ where the integrator has it (each
    /// step's end): no second evaluation of the controller and the dynamics there.
    fn normal_from_rate(&self, y: &State<NS, 2>, dy: &State<NS, 2>) -> f64 {
        if self.check_contact {
            let (q, qd) = split::<NS>(y);
            self.robot
                .normal_force_with(&q, &qd, &dy.column(1).into_owned())
                - self.min_n
        } else {
            1.0
        }
    }

    /// The normal force at `(t, y)`, or the failure where the contact check refuses it.
    fn contact(&self, t: f64, y: &State<NS, 2>) -> Result<f64, Failure> {
        let n = self.ground(t, y);
        if self.check_contact && n < self.min_n {
            return Err(Failure::NegativeNormalForce {
                t: self.t_start + t,
                normal_force: n,
                state: to_vec(y),
            });
        }
        Ok(n)
    }

    /// A sampled-data controller's input at sample instant `t` (held until the next one).
    fn sample(&self, t: f64, y: &State<NS, 2>) -> Result<(), Failure> {
        let (q, qd) = split::<NS>(y);
        let held = self.control.borrow_mut().sample(t, &q, &qd);
        held.map_err(|reason| Failure::NoInput {
            t: self.t_start + t,
            reason: reason.to_string(),
            state: to_vec(y),
        })
    }

    /// Takes an accepted step's minima into `ext`: only states still in stance (the step
    /// may end past the takeoff); the accelerations there are the next step's first stage.
    fn observe(&self, a: &Accepted<'_, NS, 2>, ext: &mut StanceExtremes<NS>) {
        // a coordinate's minimum inside the step, where its velocity turns from
        // negative to positive: on the quintic through both ends' q, q̇, q̈
        let t_stance = a.dense.map_or(a.t, |d| d.t1());
        for i in 0..NS {
            let end = |y: &State<NS, 2>, dy: &State<NS, 2>| (y[(i, 0)], y[(i, 1)], dy[(i, 1)]);
            let (p0, p1) = (end(a.y0, a.dy0), end(a.y, a.dy));
            if let Some((tm, m)) = interior_min(a.t0, a.t - a.t0, p0, p1) {
                if tm <= t_stance {
                    ext.stance_min[i] = ext.stance_min[i].min(m);
                }
            }
        }
        if self.takeoff(a.y) < 0.0 {
            let (q1, qd1) = split::<NS>(a.y);
            ext.stance_min = ext.stance_min.inf(&q1);
            let qdd1 = a.dy.column(1).into_owned();
            ext.min_normal = ext
                .min_normal
                .min(self.robot.normal_force_with(&q1, &qd1, &qdd1));
        }
    }

    /// Integrates the stance from `y0` to its first event: in one integration, or for a
    /// sampled-data controller in one per sample period (the contact checked after each
    /// sample, where the held input jumps).
    fn integrate(
        &self,
        y0: State<NS, 2>,
        ext: &mut StanceExtremes<NS>,
        origin_x: f64,
        rec: &mut dyn Recorder<NS, NF>,
        stats: &mut Stats,
    ) -> Result<Stop<NS, 2>, Failure> {
        let robot = self.robot;
        let rhs = |t: f64, y: &State<NS, 2>| -> State<NS, 2> {
            robot.stance_rhs(*self.control.borrow_mut(), t, y)
        };
        let closed_form = |t: f64, y: &State<NS, 2>, jac: &mut DMatrix<f64>| {
            robot.stance_jacobian(*self.control.borrow_mut(), t, y, jac)
        };
        let takeoff = |_t: f64, y: &State<NS, 2>| self.takeoff(y);
        let hip_s = |_t: f64, y: &State<NS, 2>| self.hip(y);
        let normal = |t: f64, y: &State<NS, 2>| self.normal(t, y);
        let normal_from_rate =
            |_t: f64, y: &State<NS, 2>, dy: &State<NS, 2>| self.normal_from_rate(y, dy);
        let spring = R::ROLES.spring;
        let shank = |_t: f64, y: &State<NS, 2>| spring.map_or(1.0, |i| y[(i, 0)]);
        let guards = [
            Guard::new(&takeoff, R::Takeoff::DIRECTION),
            Guard::new(&hip_s, Crossing::Falling),
            Guard {
                with_rate: Some(&normal_from_rate),
                ..Guard::new(&normal, Crossing::Falling)
            },
            Guard::new(&shank, Crossing::Falling),
        ];
        let (period, open_loop, given) = {
            let c = self.control.borrow();
            (
                c.sample_period(),
                c.open_loop(),
                c.is_passive() || c.has_input_jacobian(),
            )
        };
        // a Rosenbrock method's Jacobian from the generated derivatives where the
        // controller's are known in closed form
        let jacobian = if given {
            JacobianSource::Given(&closed_form)
        } else {
            JacobianSource::ForwardDifferences
        };
        let method = robot.integrator.method(open_loop);
        let records = rec.records();
        let (t_start, max_stance) = (self.t_start, robot.limits.max_stance);
        let segment_end = |k: usize| period.map_or(max_stance, |p| (p * k as f64).min(max_stance));
        let integration = |t0: f64, y0: State<NS, 2>, t_end: f64| Integration {
            method,
            jacobian: &jacobian,
            t0,
            y0,
            t_end,
            guards: &guards,
            tol: &robot.tol,
            dense: records,
        };
        let mut on_step = |a: &Accepted<'_, NS, 2>| {
            self.observe(a, ext);
            if let Some(d) = a.dense {
                rec.stance(&Sample {
                    phase: PhaseKind::Stance,
                    phase_start: t_start,
                    origin_x,
                    dense: d,
                });
            }
        };
        let mut stop = integration(0.0, y0, segment_end(1)).run(&rhs, &mut on_step, stats);
        let mut k = 1;
        while let (Some(_), Ok(Stop::End { t, state })) = (period, &stop) {
            let (t, state) = (*t, *state);
            if t >= max_stance {
                break;
            }
            self.sample(t, &state)?;
            // the held input jumps at a sample: the contact must hold right after it too
            self.contact(t, &state)?;
            k += 1;
            stop = integration(t, state, segment_end(k)).run(&rhs, &mut on_step, stats);
        }
        stop.map_err(|e| integration_failure(e, t_start, PhaseKind::Stance))
    }

    /// The takeoff that ended the stance, or the failure its other events and its end are.
    fn takeoff_of(&self, stop: Stop<NS, 2>) -> Result<(f64, State<NS, 2>), Failure> {
        let t_start = self.t_start;
        match stop {
            Stop::Event { index: 0, t, state } => Ok((t, state)),
            Stop::Event { index: 1, t, state } => Err(Failure::HipOnGround {
                t: t_start + t,
                phase: PhaseKind::Stance,
                state: to_vec(&state),
            }),
            Stop::Event { index: 3, t, state } => Err(Failure::LegCollapsed {
                t: t_start + t,
                state: to_vec(&state),
            }),
            Stop::Event { t, state, .. } => Err(Failure::NegativeNormalForce {
                t: t_start + t,
                normal_force: self.ground(t, &state),
                state: to_vec(&state),
            }),
            Stop::End { t, state } => Err(Failure::NoTakeoff {
                t: t_start + t,
                state: to_vec(&state),
            }),
        }
    }
}

impl<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>
    Hybrid<R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    /// A simulator for `model` with default tolerances and limits.
    pub fn new(model: R::Model) -> Self {
        let total_mass = model.masses().iter().sum();
        let gravity = R::gravity(&model);
        Hybrid {
            model,
            tol: Tolerances::default(),
            limits: Limits::default(),
            integrator: Integrator::Auto,
            total_mass,
            gravity,
            _r: PhantomData,
        }
    }

    /// The same robot with the contact check off: gait searches and controller experiments
    /// report the smallest normal force instead of failing on it.
    pub fn without_contact_check(mut self) -> Self {
        self.limits.min_normal_fraction = f64::NEG_INFINITY;
        self
    }

    /// The robot with parameter values in the model file's order, or `None` if their number
    /// is wrong.
    pub fn from_values(values: &[f64]) -> Option<Self> {
        Some(Self::new(R::Model::from_values(values)?))
    }

    /// Total mass of the robot.
    pub fn total_mass(&self) -> f64 {
        self.total_mass
    }

    /// Gravitational acceleration used for the normal force.
    pub fn gravity(&self) -> f64 {
        self.gravity
    }

    /// Stance energy at a state.
    pub fn stance_energy(&self, q: &SVector<f64, NS>, qd: &SVector<f64, NS>) -> f64 {
        R::Stance::kinetic_energy(&self.model, q, qd) + R::Stance::potential_energy(&self.model, q)
    }

    /// Flight energy at a state.
    pub fn flight_energy(&self, q: &SVector<f64, NF>, qd: &SVector<f64, NF>) -> f64 {
        R::Flight::kinetic_energy(&self.model, q, qd) + R::Flight::potential_energy(&self.model, q)
    }

    /// Stance accelerations for an input.
    pub fn stance_acceleration(
        &self,
        q: &SVector<f64, NS>,
        qd: &SVector<f64, NS>,
        u: &SVector<f64, US>,
    ) -> Option<SVector<f64, NS>> {
        self.stance_acceleration_with(q, qd, u, &SVector::zeros())
    }

    /// The stance's right-hand side `[q̇, q̈]` at `y = [q, q̇]` under `control` (one dynamics
    /// evaluation, shared with the controller; NaN where M is not positive definite). An
    /// unactuated control ([`StanceControl::is_passive`]) is not asked for an input.
    pub fn stance_rhs(
        &self,
        control: &mut dyn StanceControl<NS, US>,
        t: f64,
        y: &State<NS, 2>,
    ) -> State<NS, 2> {
        let (q, qd) = split::<NS>(y);
        let d = R::Stance::dynamics(&self.model, &q, &qd);
        let rhs = if control.is_passive() {
            -(d.coriolis * qd) - d.gravity
        } else {
            let u = control.input_given(t, &q, &qd, &d);
            d.input * u + control.external(t, &q, &qd) - d.coriolis * qd - d.gravity
        };
        match crate::numerics::linalg::solve_spd(&d.mass, &rhs) {
            Some(qdd) => join::<NS>(&qd, &qdd),
            None => State::from_element(f64::NAN),
        }
    }

    /// The Jacobian of [`Hybrid::stance_rhs`] with respect to `y` (storage order: q, then
    /// q̇) into `jac` (2NS × 2NS), from the generated derivatives and the controller's
    /// [`StanceControl::input_jacobian`]; an external force (a push) is differentiated by
    /// differences, as it is cheap and not generated. NaN entries where it cannot be formed.
    pub fn stance_jacobian(
        &self,
        control: &mut dyn StanceControl<NS, US>,
        t: f64,
        y: &State<NS, 2>,
        jac: &mut DMatrix<f64>,
    ) {
        let (q, qd) = split::<NS>(y);
        let (d, der) = R::Stance::derivatives(&self.model, &q, &qd);
        let passive = control.is_passive();
        let (u, ext) = if passive {
            (SVector::zeros(), SVector::zeros())
        } else {
            (
                control.input_given(t, &q, &qd, &d),
                control.external(t, &q, &qd),
            )
        };
        let Ok(acc) = crate::model::linearize::acceleration_jacobians_with(&d, &der, &qd, &u, &ext)
        else {
            jac.fill(f64::NAN);
            return;
        };
        let (mut d_q, mut d_qd) = (acc.d_q, acc.d_qd);
        if !passive {
            let (du_q, du_qd) = control.input_jacobian(t, &q, &qd);
            d_q += acc.d_u * du_q;
            d_qd += acc.d_u * du_qd;
            if ext.iter().any(|v| *v != 0.0) {
                for k in 0..2 * NS {
                    let (mut qp, mut qdp) = (q, qd);
                    let x = if k < NS { &mut qp[k] } else { &mut qdp[k - NS] };
                    let h = f64::EPSILON.sqrt() * x.abs().max(1.0);
                    let x0 = *x;
                    *x += h;
                    let h = *x - x0;
                    let col = acc.mass_inverse * (control.external(t, &qp, &qdp) - ext) / h;
                    if k < NS {
                        d_q.column_mut(k).add_assign(&col);
                    } else {
                        d_qd.column_mut(k - NS).add_assign(&col);
                    }
                }
            }
        }
        crate::model::linearize::write_state_jacobian(&d_q, &d_qd, jac);
    }

    /// Stance accelerations for an input and an external generalized force.
    pub fn stance_acceleration_with(
        &self,
        q: &SVector<f64, NS>,
        qd: &SVector<f64, NS>,
        u: &SVector<f64, US>,
        ext: &SVector<f64, NS>,
    ) -> Option<SVector<f64, NS>> {
        R::Stance::dynamics(&self.model, q, qd).acceleration_with(qd, u, ext)
    }

    /// Ground normal force in stance, `N = m_total (ÿ_cm + g)`, given the accelerations.
    pub fn normal_force_with(
        &self,
        q: &SVector<f64, NS>,
        qd: &SVector<f64, NS>,
        qdd: &SVector<f64, NS>,
    ) -> f64 {
        self.ground_force(q, qd, qdd).y
    }

    /// The ground's force on the stance foot, `m_total (ẍ_cm, ÿ_cm + g)` (tangential, normal),
    /// given the accelerations.
    pub fn ground_force(
        &self,
        q: &SVector<f64, NS>,
        qd: &SVector<f64, NS>,
        qdd: &SVector<f64, NS>,
    ) -> Vector2<f64> {
        let com = R::Stance::point(&self.model, q, qd, R::ROLES.com)
            .expect("the roles name a point of the stance phase");
        let acc = com.jacobian * qdd + com.jdot_qd;
        Vector2::new(acc.x, acc.y + self.gravity) * self.total_mass
    }

    /// Ground normal force in stance for an input (`None` if M is singular).
    pub fn normal_force(
        &self,
        q: &SVector<f64, NS>,
        qd: &SVector<f64, NS>,
        u: &SVector<f64, US>,
    ) -> Option<f64> {
        let qdd = self.stance_acceleration(q, qd, u)?;
        Some(self.normal_force_with(q, qd, &qdd))
    }

    /// Runs one step from a stance state (foot at world `origin_x`), with the stance input
    /// from `control` and a passive flight. `t_start` is the run time at the step's start.
    pub fn step(
        &self,
        q0: SVector<f64, NS>,
        qd0: SVector<f64, NS>,
        control: &mut dyn StanceControl<NS, US>,
        origin_x: f64,
        t_start: f64,
        rec: &mut dyn Recorder<NS, NF>,
    ) -> Result<Step<NS, NF>, Failure> {
        self.step_with_flight((q0, qd0), control, SVector::zeros(), origin_x, t_start, rec)
    }

    /// Runs one stance from `(q0, q̇0)` (foot at world `origin_x`, run time `t_start`) with the
    /// input from `control`, until takeoff or a failure.
    pub fn stance(
        &self,
        q0: SVector<f64, NS>,
        qd0: SVector<f64, NS>,
        control: &mut dyn StanceControl<NS, US>,
        origin_x: f64,
        t_start: f64,
        rec: &mut dyn Recorder<NS, NF>,
    ) -> Result<StanceEnd<NS>, Failure> {
        let min_n = self.limits.min_normal_fraction * self.total_mass * self.gravity;
        let run = StanceRun {
            robot: self,
            control: std::cell::RefCell::new(control),
            t_start,
            min_n,
            check_contact: min_n.is_finite(),
        };
        let y0 = join::<NS>(&q0, &qd0);
        if run.control.borrow().sample_period().is_some() {
            run.sample(0.0, &y0)?;
        }
        // the contact must be feasible from the first instant (a guard that starts
        // below zero would never cross)
        let n0 = run.contact(0.0, &y0)?;
        let mut extremes = StanceExtremes {
            stance_min: q0,
            min_normal: n0,
        };
        let e0 = self.stance_energy(&q0, &qd0);
        let mut stats = Stats::default();
        let stop = run.integrate(y0, &mut extremes, origin_x, rec, &mut stats)?;
        let (t_to, y_to) = run.takeoff_of(stop)?;
        let (qs, qds) = split::<NS>(&y_to);
        let stance_min = extremes.stance_min.inf(&qs);
        let min_normal = extremes.min_normal.min(run.ground(t_to, &y_to));
        Ok(StanceEnd {
            q: qs,
            qd: qds,
            duration: t_to,
            energy: e0,
            stance_min,
            min_normal_force: min_normal,
            stats,
        })
    }

    /// [`Hybrid::step`] with a constant flight input `flight_input` (for the biped: the hip
    /// torque τ2, held over the whole flight; the event-based LQR of [`crate::control::lqr`] uses it).
    pub fn step_with_flight(
        &self,
        (q0, qd0): (SVector<f64, NS>, SVector<f64, NS>),
        control: &mut dyn StanceControl<NS, US>,
        flight_input: SVector<f64, UF>,
        origin_x: f64,
        t_start: f64,
        rec: &mut dyn Recorder<NS, NF>,
    ) -> Result<Step<NS, NF>, Failure> {
        let model = &self.model;
        let st = self.stance(q0, qd0, control, origin_x, t_start, rec)?;
        let (qs, qds, t_to, mut stats) = (st.q, st.qd, st.duration, st.stats);
        let y_to = join::<NS>(&qs, &qds);
        let lift = R::Takeoff::apply(model, &qs, &qds).map_err(|_| Failure::SingularImpact {
            t: t_start + t_to,
            state: to_vec(&y_to),
        })?;
        // ---- flight (passive unless `flight_input` is nonzero)
        let t_fl0 = t_start + t_to;
        let yf0 = join::<NF>(&lift.q, &lift.qd);
        let origin_f = origin_x + lift.frame_shift.x;
        let (t_td, y_td) = self.flight(yf0, flight_input, (t_fl0, origin_f), rec, &mut stats)?;
        let (qf, qdf) = split::<NF>(&y_td);
        let land = R::Touchdown::apply(model, &qf, &qdf).map_err(|_| Failure::SingularImpact {
            t: t_fl0 + t_td,
            state: to_vec(&y_td),
        })?;
        let e_before = self.flight_energy(&qf, &qdf);
        let e_after = self.stance_energy(&land.q, &land.qd);
        Ok(Step {
            start: (q0, qd0),
            takeoff_stance: (qs, qds),
            takeoff_flight: (lift.q, lift.qd),
            touchdown_flight: (qf, qdf),
            next: (land.q, land.qd),
            stance_duration: t_to,
            flight_duration: t_td,
            step_vector: lift.frame_shift + land.frame_shift,
            energy: [st.energy, e_before, e_after],
            stance_min: st.stance_min,
            min_normal_force: st.min_normal_force,
            stats,
        })
    }

    /// The flight from `yf0` under the held `flight_input` to its touchdown: the flight time
    /// and the state there. `t_fl0` is the run time at takeoff, `origin_f` the world x of the
    /// flight frame's origin (for the recorder).
    fn flight(
        &self,
        yf0: State<NF, 2>,
        flight_input: SVector<f64, UF>,
        (t_fl0, origin_f): (f64, f64),
        rec: &mut dyn Recorder<NS, NF>,
        stats: &mut Stats,
    ) -> Result<(f64, State<NF, 2>), Failure> {
        let model = &self.model;
        let rhs_f = |_t: f64, y: &State<NF, 2>| -> State<NF, 2> {
            let (q, qd) = split::<NF>(y);
            match R::Flight::dynamics(model, &q, &qd).acceleration(&qd, &flight_input) {
                Some(qdd) => join::<NF>(&qd, &qdd),
                None => State::from_element(f64::NAN),
            }
        };
        // a Rosenbrock method's Jacobian: the generated derivatives at the held input
        let jacobian_f = |_t: f64, y: &State<NF, 2>, jac: &mut DMatrix<f64>| {
            let (q, qd) = split::<NF>(y);
            let (d, der) = R::Flight::derivatives(model, &q, &qd);
            match crate::model::linearize::acceleration_jacobians(&d, &der, &qd, &flight_input) {
                Ok(acc) => crate::model::linearize::write_state_jacobian(&acc.d_q, &acc.d_qd, jac),
                Err(_) => jac.fill(f64::NAN),
            }
        };
        let touch = |_t: f64, y: &State<NF, 2>| {
            let (q, qd) = split::<NF>(y);
            R::Touchdown::guard(model, &q, &qd)
        };
        let hip_f = |_t: f64, y: &State<NF, 2>| {
            let (q, _) = split::<NF>(y);
            R::Flight::position(model, &q, R::ROLES.fall_point).map_or(f64::NAN, |p| p.y)
        };
        let guards_f = [
            Guard::new(&touch, R::Touchdown::DIRECTION),
            Guard::new(&hip_f, Crossing::Falling),
        ];
        let stop = Integration {
            method: self.integrator.method(true),
            jacobian: &JacobianSource::Given(&jacobian_f),
            t0: 0.0,
            y0: yf0,
            t_end: self.limits.max_flight,
            guards: &guards_f,
            tol: &self.tol,
            dense: rec.records(),
        }
        .run(
            rhs_f,
            |a| {
                if let Some(d) = a.dense {
                    rec.flight(&Sample {
                        phase: PhaseKind::Flight,
                        phase_start: t_fl0,
                        origin_x: origin_f,
                        dense: d,
                    })
                }
            },
            stats,
        );
        match stop {
            Ok(Stop::Event { index: 0, t, state }) => Ok((t, state)),
            Ok(Stop::Event { t, state, .. }) => Err(Failure::HipOnGround {
                t: t_fl0 + t,
                phase: PhaseKind::Flight,
                state: to_vec(&state),
            }),
            Ok(Stop::End { t, state }) => Err(Failure::NoTouchdown {
                t: t_fl0 + t,
                state: to_vec(&state),
            }),
            Err(e) => Err(integration_failure(e, t_fl0, PhaseKind::Flight)),
        }
    }

    /// The passive stance from `(q0, q̇0)` to takeoff, then the passive flight to its apex
    /// (the centre of mass's vertical velocity falling through zero): the flight state there
    /// ([`Apex`]). Fails as a step would (a fall, no takeoff), and with
    /// [`Failure::NoTouchdown`] if the swing foot lands before the apex or the flight reaches
    /// no apex within [`Limits::max_flight`]. The symmetric gait search
    /// ([`crate::gaits::symmetric`]) shoots to it.
    pub fn stance_to_apex(
        &self,
        q0: SVector<f64, NS>,
        qd0: SVector<f64, NS>,
    ) -> Result<Apex<NS, NF>, Failure> {
        let model = &self.model;
        let st = self.stance(q0, qd0, &mut Passive, 0.0, 0.0, &mut NoRecord)?;
        let lift =
            R::Takeoff::apply(model, &st.q, &st.qd).map_err(|_| Failure::SingularImpact {
                t: st.duration,
                state: to_vec(&join::<NS>(&st.q, &st.qd)),
            })?;
        let zero = SVector::<f64, UF>::zeros();
        let rhs = |_t: f64, y: &State<NF, 2>| -> State<NF, 2> {
            let (q, qd) = split::<NF>(y);
            match R::Flight::dynamics(model, &q, &qd).acceleration(&qd, &zero) {
                Some(qdd) => join::<NF>(&qd, &qdd),
                None => State::from_element(f64::NAN),
            }
        };
        let rise = |_t: f64, y: &State<NF, 2>| {
            let (q, qd) = split::<NF>(y);
            R::Flight::point(model, &q, &qd, R::ROLES.com).map_or(f64::NAN, |p| (p.jacobian * qd).y)
        };
        let touch = |_t: f64, y: &State<NF, 2>| {
            let (q, qd) = split::<NF>(y);
            R::Touchdown::guard(model, &q, &qd)
        };
        let guards = [
            Guard::new(&rise, Crossing::Falling),
            Guard::new(&touch, R::Touchdown::DIRECTION),
        ];
        let mut stats = st.stats;
        let stop = Integration {
            method: self.integrator.method(true),
            jacobian: &JacobianSource::ForwardDifferences,
            t0: 0.0,
            y0: join::<NF>(&lift.q, &lift.qd),
            t_end: self.limits.max_flight,
            guards: &guards,
            tol: &self.tol,
            dense: false,
        }
        .run(rhs, |_| {}, &mut stats);
        let t_fl0 = st.duration;
        match stop {
            Ok(Stop::Event { index: 0, t, state }) => Ok(Apex {
                takeoff: (st.q, st.qd),
                apex: split::<NF>(&state),
                flight_time: t,
            }),
            Ok(Stop::Event { t, state, .. } | Stop::End { t, state }) => {
                Err(Failure::NoTouchdown {
                    t: t_fl0 + t,
                    state: to_vec(&state),
                })
            }
            Err(e) => Err(integration_failure(e, t_fl0, PhaseKind::Flight)),
        }
    }

    /// Runs a passive step (no stance input, nothing recorded).
    pub fn passive_step(
        &self,
        q0: SVector<f64, NS>,
        qd0: SVector<f64, NS>,
    ) -> Result<Step<NS, NF>, Failure> {
        self.step(q0, qd0, &mut Passive, 0.0, 0.0, &mut NoRecord)
    }

    /// The touchdown map's fixed coordinates (e.g. b = b0) and their values.
    pub fn section_fixed(&self) -> ([bool; NS], [f64; NS]) {
        (R::Touchdown::FIXED, R::Touchdown::fixed_values(&self.model))
    }

    /// Position of the stance phase's fall point (the hip), for world trajectories.
    pub fn stance_hip(&self, q: &SVector<f64, NS>) -> Vector2<f64> {
        R::Stance::position(&self.model, q, R::ROLES.fall_point)
            .expect("the roles name a point of the stance phase")
    }
}

#[cfg(test)]
mod tests {
    use super::interior_min;

    #[test]
    fn the_quintic_minimum_is_exact_for_a_quintic() {
        // p(t) = (t − 1.3)² + (t − 1.3)⁵ on [1, 2]: minimum 0 at t = 1.3
        let p = |t: f64| {
            let x = t - 1.3;
            (
                x * x + x.powi(5),
                2.0 * x + 5.0 * x.powi(4),
                2.0 + 20.0 * x.powi(3),
            )
        };
        let (t, m) = interior_min(1.0, 1.0, p(1.0), p(2.0)).unwrap();
        assert!((t - 1.3).abs() < 1e-12 && m.abs() < 1e-14, "{t} {m}");
        // no turn from falling to rising inside: nothing
        assert!(interior_min(1.0, 1.0, p(1.5), p(2.0)).is_none());
        assert!(interior_min(1.0, 1.0, (0.0, 1.0, 0.0), (1.0, -1.0, 0.0)).is_none());
    }
}
