//! The hybrid running simulator: stance → takeoff → flight → touchdown → next stance,
//! in world coordinates, with every failure a typed outcome (paper sections 2.3, 2.4, 3.2).
//!
//! Stance states are `[q_s; q̇_s]` in the stance frame (stance foot pinned at the frame
//! origin, which sits at world `(foot_x, 0)`); flight states `[q_f; q̇_f]` in the same
//! frame as the stance before it. A touchdown moves the frame origin to the new foot.

use crate::integrate::{integrate, DenseStep, Guard, IntegrationError, Stats, Stop, Tolerances};
use crate::phase::{Crossing, Event, ModelParams, Phase};
use nalgebra::{SVector, Vector2};
use std::marker::PhantomData;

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

impl Default for Limits {
    /// 2 s per phase; the ground may "pull" at most 1 % of the robot's weight.
    ///
    /// The tolerance is needed: with a point mass on the stance thigh, the ground must
    /// pull slightly near touchdown and takeoff, where the spring force vanishes (about
    /// −0.5 N, 0.25 % of the weight, in the biped's 3 m/s passive gait).
    fn default() -> Limits {
        Limits {
            max_stance: 2.0,
            max_flight: 2.0,
            min_normal_fraction: -0.01,
        }
    }
}

/// Which phase a failure happened in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PhaseKind {
    /// Stance.
    Stance,
    /// Flight.
    Flight,
}

/// Why a step failed. Every variant carries the time (from the start of the step's phase
/// sequence, in s) and the state where it happened.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
#[allow(missing_docs)]
pub enum Failure {
    /// The hip reached the ground: the robot fell.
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
    /// The stance shank length `b` reached zero: the leg would be shorter than its thigh.
    LegCollapsed { t: f64, state: Vec<f64> },
    /// The integrator's step size collapsed.
    StepSizeCollapse {
        t: f64,
        h: f64,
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
}

impl Failure {
    /// A one-line description for people.
    pub fn describe(&self) -> String {
        match self {
            Failure::HipOnGround { t, phase, .. } => format!("the robot fell: the hip reached the ground in {phase:?} at t = {t:.4} s"),
            Failure::NoTakeoff { t, .. } => format!("no takeoff within {t:.2} s of stance"),
            Failure::NoTouchdown { t, .. } => format!("no touchdown within {t:.2} s of flight"),
            Failure::NegativeNormalForce { t, normal_force, .. } => format!("the ground would have to pull on the foot (N = {normal_force:.3} N) at t = {t:.4} s"),
            Failure::LegCollapsed { t, .. } => format!("the stance leg collapsed (shank length b reached 0) at t = {t:.4} s"),
            Failure::StepSizeCollapse { t, h, phase, .. } => format!("the integrator's step size collapsed to {h:e} s in {phase:?} at t = {t:.4} s"),
            Failure::NonFinite { t, phase, .. } => format!("the dynamics became non-finite in {phase:?} at t = {t:.4} s"),
            Failure::SingularImpact { t, .. } => format!("the touchdown equations were singular at t = {t:.4} s"),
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
            Failure::NonFinite { .. } => "non_finite",
            Failure::SingularImpact { .. } => "singular_impact",
        }
    }
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.describe())
    }
}

impl std::error::Error for Failure {}

/// What the recorder is told about each accepted integration step.
pub struct Sample<'a, const D: usize> {
    /// Stance or flight.
    pub phase: PhaseKind,
    /// Time at the start of this phase (from the start of the run).
    pub phase_start: f64,
    /// World x of the phase frame's origin.
    pub origin_x: f64,
    /// The step's interpolant in phase-local time.
    pub dense: &'a DenseStep<D>,
}

/// Receives the trajectory as it is computed (both phases); no-op by default.
pub trait Recorder<const DS: usize, const DF: usize> {
    /// A stance step.
    fn stance(&mut self, _s: &Sample<'_, DS>) {}
    /// A flight step.
    fn flight(&mut self, _s: &Sample<'_, DF>) {}
}

/// Records nothing.
pub struct NoRecord;
impl<const DS: usize, const DF: usize> Recorder<DS, DF> for NoRecord {}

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
}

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

/// A running robot assembled from one generated model's phases and events.
/// `DS = 2·NS` and `DF = 2·NF` are the stance and flight state sizes (checked in `new`).
pub struct Hybrid<
    M,
    S,
    F,
    TO,
    TD,
    const NS: usize,
    const US: usize,
    const NF: usize,
    const UF: usize,
    const DS: usize,
    const DF: usize,
> {
    /// The generated model (parameters and coefficients).
    pub model: M,
    /// Integration settings.
    pub tol: Tolerances,
    /// Phase time bounds and the contact tolerance.
    pub limits: Limits,
    hip_stance: usize,
    hip_flight: usize,
    com_stance: usize,
    total_mass: f64,
    gravity: f64,
    spring_coordinate: Option<usize>,
    _p: PhantomData<(S, F, TO, TD)>,
}

/// The paper's biped.
pub type Biped = Hybrid<
    crate::models::telescopic_biped::Model,
    crate::models::telescopic_biped::stance::Phase,
    crate::models::telescopic_biped::flight::Phase,
    crate::models::telescopic_biped::takeoff::Event,
    crate::models::telescopic_biped::touchdown::Event,
    3,
    3,
    4,
    1,
    6,
    8,
>;

impl Biped {
    /// The paper's biped with the given parameters.
    pub fn with_params(p: crate::models::telescopic_biped::Params) -> Biped {
        let g = p.g;
        Biped::new(crate::models::telescopic_biped::Model::new(p), g)
    }

    /// The paper's biped with the contact check off: gait searches and controller experiments
    /// report the smallest normal force instead of failing on it.
    pub fn without_contact_check(p: crate::models::telescopic_biped::Params) -> Biped {
        let mut b = Biped::with_params(p);
        b.limits.min_normal_fraction = f64::NEG_INFINITY;
        b
    }
}

fn split<const N: usize, const D: usize>(
    y: &SVector<f64, D>,
) -> (SVector<f64, N>, SVector<f64, N>) {
    (
        y.fixed_rows::<N>(0).into_owned(),
        y.fixed_rows::<N>(N).into_owned(),
    )
}

fn join<const N: usize, const D: usize>(
    q: &SVector<f64, N>,
    qd: &SVector<f64, N>,
) -> SVector<f64, D> {
    let mut y = SVector::<f64, D>::zeros();
    y.fixed_rows_mut::<N>(0).copy_from(q);
    y.fixed_rows_mut::<N>(N).copy_from(qd);
    y
}

fn to_vec<const D: usize>(y: &SVector<f64, D>) -> Vec<f64> {
    y.iter().copied().collect()
}

/// The typed failure of an integration that could not go on, at run time `t0 + t`.
fn integration_failure<const D: usize>(
    e: IntegrationError<D>,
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
        IntegrationError::NonFinite { t, state } => Failure::NonFinite {
            t: t0 + t,
            phase,
            state: to_vec(&state),
        },
    }
}

impl<
        M,
        S,
        F,
        TO,
        TD,
        const NS: usize,
        const US: usize,
        const NF: usize,
        const UF: usize,
        const DS: usize,
        const DF: usize,
    > Hybrid<M, S, F, TO, TD, NS, US, NF, UF, DS, DF>
where
    M: ModelParams,
    S: Phase<NS, US, Model = M>,
    F: Phase<NF, UF, Model = M>,
    TO: Event<NS, NF, Model = M>,
    TD: Event<NF, NS, Model = M>,
{
    /// A simulator for `model` with default tolerances and limits.
    /// `gravity` is the model's gravitational acceleration (for the normal force).
    pub fn new(model: M, gravity: f64) -> Self {
        assert!(
            DS == 2 * NS && DF == 2 * NF,
            "state sizes must be twice the coordinate counts"
        );
        let total_mass = model.masses().iter().sum();
        Hybrid {
            model,
            tol: Tolerances::default(),
            limits: Limits::default(),
            hip_stance: S::point_index("hip").expect("models name their base point `hip`"),
            hip_flight: F::point_index("hip").expect("models name their base point `hip`"),
            com_stance: S::point_index("com").expect("every phase has `com`"),
            total_mass,
            gravity,
            spring_coordinate: S::COORDINATES.iter().position(|c| *c == "b"),
            _p: PhantomData,
        }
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
        S::kinetic_energy(&self.model, q, qd) + S::potential_energy(&self.model, q)
    }

    /// Flight energy at a state.
    pub fn flight_energy(&self, q: &SVector<f64, NF>, qd: &SVector<f64, NF>) -> f64 {
        F::kinetic_energy(&self.model, q, qd) + F::potential_energy(&self.model, q)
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

    /// Stance accelerations for an input and an external generalized force.
    pub fn stance_acceleration_with(
        &self,
        q: &SVector<f64, NS>,
        qd: &SVector<f64, NS>,
        u: &SVector<f64, US>,
        ext: &SVector<f64, NS>,
    ) -> Option<SVector<f64, NS>> {
        let d = S::dynamics(&self.model, q, qd);
        crate::linalg::solve_spd(&d.mass, &(d.input * u + ext - d.coriolis * qd - d.gravity))
    }

    /// Ground normal force in stance, `N = m_total (ÿ_cm + g)`, given the accelerations.
    pub fn normal_force_with(
        &self,
        q: &SVector<f64, NS>,
        qd: &SVector<f64, NS>,
        qdd: &SVector<f64, NS>,
    ) -> f64 {
        let com = S::point(&self.model, q, qd, self.com_stance).expect("com exists");
        let ydd = (com.jacobian.row(1) * qdd)[0] + com.jdot_qd.y;
        self.total_mass * (ydd + self.gravity)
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
        rec: &mut dyn Recorder<DS, DF>,
    ) -> Result<Step<NS, NF>, Failure> {
        self.step_with_flight(q0, qd0, control, SVector::zeros(), origin_x, t_start, rec)
    }

    /// [`Hybrid::step`] with a constant flight input `flight_input` (for the biped: the hip
    /// torque τ2, held over the whole flight; the event-based LQR of [`crate::lqr`] uses it).
    #[allow(clippy::too_many_arguments)]
    pub fn step_with_flight(
        &self,
        q0: SVector<f64, NS>,
        qd0: SVector<f64, NS>,
        control: &mut dyn StanceControl<NS, US>,
        flight_input: SVector<f64, UF>,
        origin_x: f64,
        t_start: f64,
        rec: &mut dyn Recorder<DS, DF>,
    ) -> Result<Step<NS, NF>, Failure> {
        let model = &self.model;
        let mut stats = Stats::default();
        let control = std::cell::RefCell::new(control);
        // ---- stance
        let rhs = |t: f64, y: &SVector<f64, DS>| -> SVector<f64, DS> {
            let (q, qd) = split::<NS, DS>(y);
            let (u, ext) = {
                let mut c = control.borrow_mut();
                (c.input(t, &q, &qd), c.external(t, &q, &qd))
            };
            let d = S::dynamics(model, &q, &qd);
            let rhs = d.input * u + ext - d.coriolis * qd - d.gravity;
            match crate::linalg::solve_spd(&d.mass, &rhs) {
                Some(qdd) => join::<NS, DS>(&qd, &qdd),
                None => SVector::from_element(f64::NAN),
            }
        };
        let takeoff = |_t: f64, y: &SVector<f64, DS>| {
            let (q, qd) = split::<NS, DS>(y);
            TO::guard(model, &q, &qd)
        };
        let hip_s = |_t: f64, y: &SVector<f64, DS>| {
            let (q, _) = split::<NS, DS>(y);
            S::position(model, &q, self.hip_stance).map_or(f64::NAN, |p| p.y)
        };
        let min_n = self.limits.min_normal_fraction * self.total_mass * self.gravity;
        let check_contact = min_n.is_finite();
        // the ground's normal force under the actual input and any push
        let ground = |t: f64, y: &SVector<f64, DS>| {
            let (q, qd) = split::<NS, DS>(y);
            let (u, ext) = {
                let mut c = control.borrow_mut();
                (c.input(t, &q, &qd), c.external(t, &q, &qd))
            };
            self.stance_acceleration_with(&q, &qd, &u, &ext)
                .map_or(f64::NAN, |qdd| self.normal_force_with(&q, &qd, &qdd))
        };
        let normal = |t: f64, y: &SVector<f64, DS>| {
            if check_contact {
                ground(t, y) - min_n
            } else {
                1.0
            }
        };
        let spring = self.spring_coordinate;
        let shank = |_t: f64, y: &SVector<f64, DS>| spring.map_or(1.0, |i| y[i]);
        let guards = [
            Guard {
                f: &takeoff,
                direction: TO::DIRECTION,
            },
            Guard {
                f: &hip_s,
                direction: Crossing::Falling,
            },
            Guard {
                f: &normal,
                direction: Crossing::Falling,
            },
            Guard {
                f: &shank,
                direction: Crossing::Falling,
            },
        ];
        let y0 = join::<NS, DS>(&q0, &qd0);
        // the contact must be feasible from the first instant (a guard that starts
        // below zero would never cross)
        let n0 = ground(0.0, &y0);
        if check_contact && n0 < min_n {
            return Err(Failure::NegativeNormalForce {
                t: t_start,
                normal_force: n0,
                state: to_vec(&y0),
            });
        }
        let mut stance_min = q0;
        let mut min_normal = n0;
        let e0 = self.stance_energy(&q0, &qd0);
        let stop = integrate(
            rhs,
            0.0,
            y0,
            self.limits.max_stance,
            &guards,
            &self.tol,
            |d| {
                let y1 = d.at(d.t1());
                stance_min = stance_min.inf(&split::<NS, DS>(&y1).0);
                // only states still in stance (the step may end past the takeoff)
                if takeoff(d.t1(), &y1) < 0.0 {
                    min_normal = min_normal.min(ground(d.t1(), &y1));
                }
                rec.stance(&Sample {
                    phase: PhaseKind::Stance,
                    phase_start: t_start,
                    origin_x,
                    dense: d,
                });
            },
            &mut stats,
        );
        let (t_to, y_to) = match stop {
            Ok(Stop::Event { index: 0, t, state }) => (t, state),
            Ok(Stop::Event { index: 1, t, state }) => {
                return Err(Failure::HipOnGround {
                    t: t_start + t,
                    phase: PhaseKind::Stance,
                    state: to_vec(&state),
                })
            }
            Ok(Stop::Event { index: 3, t, state }) => {
                return Err(Failure::LegCollapsed {
                    t: t_start + t,
                    state: to_vec(&state),
                })
            }
            Ok(Stop::Event { t, state, .. }) => {
                return Err(Failure::NegativeNormalForce {
                    t: t_start + t,
                    normal_force: ground(t, &state),
                    state: to_vec(&state),
                });
            }
            Ok(Stop::End { t, state }) => {
                return Err(Failure::NoTakeoff {
                    t: t_start + t,
                    state: to_vec(&state),
                })
            }
            Err(e) => return Err(integration_failure(e, t_start, PhaseKind::Stance)),
        };
        let (qs, qds) = split::<NS, DS>(&y_to);
        stance_min = stance_min.inf(&qs);
        min_normal = min_normal.min(ground(t_to, &y_to));
        let lift = TO::apply(model, &qs, &qds).map_err(|_| Failure::SingularImpact {
            t: t_start + t_to,
            state: to_vec(&y_to),
        })?;
        // ---- flight (passive unless `flight_input` is nonzero)
        let t_fl0 = t_start + t_to;
        let rhs_f = |_t: f64, y: &SVector<f64, DF>| -> SVector<f64, DF> {
            let (q, qd) = split::<NF, DF>(y);
            match F::dynamics(model, &q, &qd).acceleration(&qd, &flight_input) {
                Some(qdd) => join::<NF, DF>(&qd, &qdd),
                None => SVector::from_element(f64::NAN),
            }
        };
        let touch = |_t: f64, y: &SVector<f64, DF>| {
            let (q, qd) = split::<NF, DF>(y);
            TD::guard(model, &q, &qd)
        };
        let hip_f = |_t: f64, y: &SVector<f64, DF>| {
            let (q, _) = split::<NF, DF>(y);
            F::position(model, &q, self.hip_flight).map_or(f64::NAN, |p| p.y)
        };
        let guards_f = [
            Guard {
                f: &touch,
                direction: TD::DIRECTION,
            },
            Guard {
                f: &hip_f,
                direction: Crossing::Falling,
            },
        ];
        let yf0 = join::<NF, DF>(&lift.q, &lift.qd);
        let origin_f = origin_x + lift.frame_shift.x;
        let stop = integrate(
            rhs_f,
            0.0,
            yf0,
            self.limits.max_flight,
            &guards_f,
            &self.tol,
            |d| {
                rec.flight(&Sample {
                    phase: PhaseKind::Flight,
                    phase_start: t_fl0,
                    origin_x: origin_f,
                    dense: d,
                })
            },
            &mut stats,
        );
        let (t_td, y_td) = match stop {
            Ok(Stop::Event { index: 0, t, state }) => (t, state),
            Ok(Stop::Event { t, state, .. }) => {
                return Err(Failure::HipOnGround {
                    t: t_fl0 + t,
                    phase: PhaseKind::Flight,
                    state: to_vec(&state),
                })
            }
            Ok(Stop::End { t, state }) => {
                return Err(Failure::NoTouchdown {
                    t: t_fl0 + t,
                    state: to_vec(&state),
                })
            }
            Err(e) => return Err(integration_failure(e, t_fl0, PhaseKind::Flight)),
        };
        let (qf, qdf) = split::<NF, DF>(&y_td);
        let land = TD::apply(model, &qf, &qdf).map_err(|_| Failure::SingularImpact {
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
            energy: [e0, e_before, e_after],
            stance_min,
            min_normal_force: min_normal,
            stats,
        })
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
        (TD::FIXED, TD::fixed_values(&self.model))
    }

    /// Position of the stance hip (for world trajectories).
    pub fn stance_hip(&self, q: &SVector<f64, NS>) -> Vector2<f64> {
        S::position(&self.model, q, self.hip_stance).expect("hip")
    }
}
