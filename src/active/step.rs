//! One active step of a robot behind the object-safe [`ActiveMap`]: the step from a section
//! state under a [`Schedule`], with the derivatives of everything the optimizer constrains
//! (the next section state, the durations, the step length, and at marks in the stance the
//! ground force of eq. 24, the ankle torque that places the ZMP of eq. 25, and the spring
//! coordinate) from the step's variational equations ([`crate::sim::variational`]); and the
//! same step re-simulated by the ordinary simulator and sampled densely ([`ActiveMap::check`]).
//!
//! The decision vector is `z = [x; c; f]`: the section state, the stance coefficients
//! ([`Schedule::stance`], node-major) and, unless the flight is passive, the flight inputs.
//!
//! On request ([`WorkQuadrature`]) the evaluation also gives the actuators' absolute
//! mechanical work `∫ Σᵢ |uᵢ (Bᵀq̇)ᵢ| dt` over the step (`Bᵀq̇` is the rate of each actuator's
//! virtual-work coordinate, from the generated input matrix `B(q)` of each phase), smoothed
//! and by a quadrature at fixed fractions of each phase, with its gradient from the states'
//! sensitivities at the quadrature's nodes.

use crate::active::schedule::Schedule;
use crate::gaits::poincare::PoincareMap;
use crate::gaits::section::SectionMap;
use crate::model::phase::{Event, Phase};
use crate::model::robot::{Robot, Roles};
use crate::numerics::integrate::{Crossing, DenseStep, State};
use crate::sim::hybrid::{join, split, Failure, Hybrid, StanceControl};
use crate::sim::variational::{Collect, Directions};
use nalgebra::{DMatrix, SVector};

/// The smallest node spacing at which the stance's integration restarts at every node, s.
pub const MIN_NODE_SPACING: f64 = 1e-4;

/// The stance input of a [`Schedule`]: a function of stance time alone (open loop).
pub struct Scheduled<'a> {
    /// The schedule.
    pub schedule: &'a Schedule,
}

impl<const NS: usize, const US: usize> StanceControl<NS, US> for Scheduled<'_> {
    fn input(&mut self, t: f64, _q: &SVector<f64, NS>, _qd: &SVector<f64, NS>) -> SVector<f64, US> {
        SVector::from_fn(|i, _| self.schedule.stance_input(i, t))
    }
    fn open_loop(&self) -> bool {
        true
    }
    /// The node spacing: the stance's integration restarts at every node, so that no step
    /// straddles a kink of the input (whose error estimate would not see it).
    /// Not below [`MIN_NODE_SPACING`]: a schedule that fine is integrated across its kinks
    /// (so a stance of at most [`crate::sim::hybrid::MAX_PHASE_TIME`] has a bounded number of
    /// restarts whatever the schedule).
    fn sample_period(&self) -> Option<f64> {
        let s = self.schedule;
        let spacing = s.horizon / (s.nodes - 1) as f64;
        (spacing >= MIN_NODE_SPACING).then_some(spacing)
    }
    fn samples_state(&self) -> bool {
        false
    }
}

/// A scalar and its gradient in `z`.
#[derive(Clone, Debug, PartialEq)]
pub struct Quantity {
    /// The value.
    pub value: f64,
    /// `∂value/∂z`.
    pub gradient: Vec<f64>,
}

/// What the optimizer constrains at one mark `t = s T` of the stance.
#[derive(Clone, Debug, PartialEq)]
pub struct MarkValues {
    /// The fraction `s` of the stance duration.
    pub fraction: f64,
    /// The ground's normal force N, N (eq. 24).
    pub normal: Quantity,
    /// Its tangential force F_t, N.
    pub tangential: Quantity,
    /// The torque the flat foot carries (`[robot] ankle_torque`; the ZMP is it over N, eq. 25),
    /// N m; zero without one.
    pub ankle: Quantity,
    /// The spring coordinate (`[robot] spring`); `None` without one.
    pub spring: Option<Quantity>,
    /// Whether this is the extra mark at the spring coordinate's minimum (where only the
    /// spring's row holds: the instant itself moves with `z`, and only the minimum's value
    /// has the derivative given here, by the envelope theorem).
    pub at_spring_minimum: bool,
}

/// How [`ActiveMap::evaluate`] integrates the actuators' absolute mechanical work
/// `W = ∫ Σᵢ |pᵢ| dt`, `pᵢ = uᵢ (Bᵀq̇)ᵢ` the power of actuator `i`: `|p|` is replaced by the
/// smooth `ψ(p) = √(p² + ε²) − ε` (zero at `p = 0`, below `|p|` by less than `ε`, with
/// curvature `1/ε` at `p = 0` instead of a kink the SQP's derivatives cannot see), and the
/// integral by a composite Gauss–Legendre rule on each phase's fractions (fixed fractions of
/// the phase's duration, so the rule's nodes are marks of the variational equations).
#[derive(Clone, Debug, PartialEq)]
pub struct WorkQuadrature {
    /// The smoothing power `ε`, W.
    pub smoothing: f64,
    /// The stance rule: `(fraction, weight)`, the weights summing to 1.
    pub stance: Vec<(f64, f64)>,
    /// The flight rule (empty for a passive flight, whose work is zero).
    pub flight: Vec<(f64, f64)>,
}

impl WorkQuadrature {
    /// Three-point Gauss–Legendre on `stance_pieces` equal pieces of the stance and on
    /// `flight_pieces` of the flight (exact for each piece's quintics; the stance input's kinks
    /// at the nodes fall inside pieces, where the rule is of second order).
    pub fn gauss(smoothing: f64, stance_pieces: usize, flight_pieces: usize) -> WorkQuadrature {
        let rule = |pieces: usize| -> Vec<(f64, f64)> {
            let r = (0.6f64).sqrt();
            let nodes = [
                (0.5 * (1.0 - r), 5.0 / 18.0),
                (0.5, 8.0 / 18.0),
                (0.5 * (1.0 + r), 5.0 / 18.0),
            ];
            let h = 1.0 / pieces.max(1) as f64;
            (0..pieces)
                .flat_map(|k| nodes.iter().map(move |(x, w)| ((k as f64 + x) * h, w * h)))
                .collect()
        };
        WorkQuadrature {
            smoothing,
            stance: rule(stance_pieces),
            flight: if flight_pieces == 0 {
                Vec::new()
            } else {
                rule(flight_pieces)
            },
        }
    }
}

/// `ψ(p) = √(p² + ε²) − ε` and `ψ'(p)` ([`WorkQuadrature`]).
fn smooth_abs(p: f64, eps: f64) -> (f64, f64) {
    let r = p.hypot(eps);
    (r - eps, p / r)
}

/// The smoothed power `Σᵢ ψ(uᵢ (Bᵀq̇)ᵢ)` of phase `P` at `(q, q̇)` under `u`, and its gradient
/// in `[q; q̇; u]` (from the generated `B` and `∂B/∂q`).
fn phase_power<P: Phase<N, U>, const N: usize, const U: usize>(
    model: &P::Model,
    q: &SVector<f64, N>,
    qd: &SVector<f64, N>,
    u: &SVector<f64, U>,
    eps: f64,
) -> (f64, Vec<f64>) {
    let (d, der) = P::derivatives(model, q, qd);
    let rate = d.input.transpose() * qd;
    let mut total = 0.0;
    let mut grad = vec![0.0; 2 * N + U];
    for i in 0..U {
        let (v, slope) = smooth_abs(u[i] * rate[i], eps);
        total += v;
        if let Some(db) = &der.input {
            for (k, dbk) in db.iter().enumerate() {
                grad[k] += slope * u[i] * dbk.column(i).dot(qd);
            }
        }
        for r in 0..N {
            grad[N + r] += slope * u[i] * d.input[(r, i)];
        }
        grad[2 * N + i] += slope * rate[i];
    }
    (total, grad)
}

/// `Σᵢ |uᵢ (Bᵀq̇)ᵢ|` of phase `P` at `(q, q̇)` under `u`, W: the actuators' absolute power.
fn absolute_power<P: Phase<N, U>, const N: usize, const U: usize>(
    model: &P::Model,
    q: &SVector<f64, N>,
    qd: &SVector<f64, N>,
    u: &SVector<f64, U>,
) -> f64 {
    let rate = P::dynamics(model, q, qd).input.transpose() * qd;
    (0..U).map(|i| (u[i] * rate[i]).abs()).sum()
}

/// One step under a schedule, with derivatives in `z`.
#[derive(Clone, Debug, PartialEq)]
pub struct Evaluation {
    /// The next section state.
    pub x_next: Vec<f64>,
    /// `∂x_next/∂z` (rows: section components).
    pub d_x_next: DMatrix<f64>,
    /// Stance duration, s, and its gradient.
    pub stance_duration: Quantity,
    /// Flight duration, s, and its gradient.
    pub flight_duration: Quantity,
    /// Horizontal step length, m, and its gradient.
    pub step_length: Quantity,
    /// The stance at each mark.
    pub marks: Vec<MarkValues>,
    /// The touchdown guard's crossing speed (its rate at touchdown, positive in its declared
    /// direction; guard units per second), and its gradient.
    pub touchdown_speed: Quantity,
    /// The actuators' smoothed absolute work over the step, J ([`WorkQuadrature`]), where
    /// it was asked for.
    pub work: Option<Quantity>,
}

/// One densely sampled instant of a re-simulated step.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct CheckSample {
    /// Time from the start of the step, s.
    pub t: f64,
    /// The inputs there (stance or flight inputs).
    pub u: Vec<f64>,
    /// Normal force, N (stance; NaN-free: 0 in flight).
    pub normal: f64,
    /// Tangential force, N (0 in flight).
    pub tangential: f64,
    /// The ZMP's distance from the ankle, m (0 in flight).
    pub zmp: f64,
    /// The spring coordinate (stance; 0 in flight or without one).
    pub spring: f64,
    /// The actuators' absolute power `Σᵢ |uᵢ (Bᵀq̇)ᵢ|` there, W.
    pub power: f64,
}

/// A step re-simulated by the ordinary simulator under a schedule and sampled densely.
#[derive(Clone, Debug, PartialEq)]
pub struct Check {
    /// The next section state.
    pub x_next: Vec<f64>,
    /// Stance duration, s.
    pub stance_duration: f64,
    /// Flight duration, s.
    pub flight_duration: f64,
    /// Step length, m.
    pub step_length: f64,
    /// Samples of the stance, equally spaced, ends included.
    pub stance: Vec<CheckSample>,
    /// Samples of the flight, equally spaced, ends included.
    pub flight: Vec<CheckSample>,
    /// The touchdown guard's crossing speed (NaN where the flight's mass matrix is singular).
    pub touchdown_speed: f64,
}

impl Check {
    /// The actuators' absolute work over the step, J: the trapezoidal rule on the samples'
    /// [`CheckSample::power`] (unsmoothed).
    pub fn absolute_work(&self) -> f64 {
        let trapezoid = |s: &[CheckSample]| -> f64 {
            s.windows(2)
                .map(|w| 0.5 * (w[1].t - w[0].t) * (w[0].power + w[1].power))
                .sum()
        };
        trapezoid(&self.stance) + trapezoid(&self.flight)
    }
}

/// A running robot's active step: what the optimizer of [`crate::active`] asks.
pub trait ActiveMap: Sync {
    /// The robot's passive Poincaré map (names, roles, warm starts).
    fn section(&self) -> &(dyn SectionMap + 'static);
    /// Stance input names.
    fn stance_inputs(&self) -> Vec<&'static str>;
    /// Flight input names.
    fn flight_inputs(&self) -> Vec<&'static str>;
    /// The flat foot's length, m, if the robot has one.
    fn foot_length(&self) -> Option<f64>;
    /// The stance start `[q q̇]` of a section state (flattened: q then q̇).
    fn stance_start(&self, x: &[f64]) -> Vec<f64>;
    /// The step from `x` under `schedule`, with derivatives in `z` (flight inputs free unless
    /// `passive_flight`), at the stance fractions `marks`; with the actuators' work by `work`
    /// where given.
    fn evaluate(
        &self,
        x: &[f64],
        schedule: &Schedule,
        passive_flight: bool,
        marks: &[f64],
        work: Option<&WorkQuadrature>,
    ) -> Result<Evaluation, Failure>;
    /// The step from `x` under `schedule`, re-simulated (no variational equations) and sampled
    /// at `samples` equally spaced instants per phase.
    fn check(&self, x: &[f64], schedule: &Schedule, samples: usize) -> Result<Check, Failure>;
}

/// The recorded state at phase time `t` (the step whose interval holds it).
fn at<const N: usize>(steps: &[DenseStep<N, 2>], t: f64) -> Option<State<N, 2>> {
    let i = steps
        .partition_point(|d| d.t1() < t)
        .min(steps.len().checked_sub(1)?);
    Some(steps[i].at(t))
}

/// Relative step of the central differences of the ground force in `(q, q̇, u)`: an
/// algebraic function, so about ε^(1/3).
const FORCE_STEP: f64 = 6e-6;

impl<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>
    Hybrid<R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    /// The ground force `(F_t, N)` under input `u` at `(q, q̇)`.
    fn ground_under(
        &self,
        q: &SVector<f64, NS>,
        qd: &SVector<f64, NS>,
        u: &SVector<f64, US>,
    ) -> Option<(f64, f64)> {
        let qdd = self.stance_acceleration(q, qd, u)?;
        let f = self.ground_force(q, qd, &qdd);
        Some((f.x, f.y))
    }

    /// The ground force and its derivatives in `[q; q̇; u]` (central differences).
    fn ground_gradient(
        &self,
        y: &State<NS, 2>,
        u: &SVector<f64, US>,
    ) -> Option<((f64, f64), Vec<(f64, f64)>)> {
        let (q, qd) = split::<NS>(y);
        let centre = self.ground_under(&q, &qd, u)?;
        let mut v: Vec<f64> = q.iter().chain(qd.iter()).chain(u.iter()).copied().collect();
        let mut grad = Vec::with_capacity(v.len());
        for k in 0..v.len() {
            let v0 = v[k];
            let h = FORCE_STEP * v0.abs().max(1.0);
            let eval = |x: f64, v: &mut Vec<f64>| {
                v[k] = x;
                let q = SVector::<f64, NS>::from_column_slice(&v[..NS]);
                let qd = SVector::<f64, NS>::from_column_slice(&v[NS..2 * NS]);
                let u = SVector::<f64, US>::from_column_slice(&v[2 * NS..]);
                self.ground_under(&q, &qd, &u)
            };
            let plus = eval(v0 + h, &mut v)?;
            let minus = eval(v0 - h, &mut v)?;
            v[k] = v0;
            grad.push((
                (plus.0 - minus.0) / (2.0 * h),
                (plus.1 - minus.1) / (2.0 * h),
            ));
        }
        Some((centre, grad))
    }

    /// The touchdown guard's crossing speed at the flight state `(q, q̇)` under flight input
    /// `u`: its rate `∇g · (q̇, q̈)`, signed so that it is positive when the guard crosses in
    /// its declared direction (`|rate|` for `either`). A touchdown whose crossing speed is
    /// near zero grazes the ground: the smallest disturbance makes the foot miss it.
    fn crossing_speed(
        &self,
        q: &SVector<f64, NF>,
        qd: &SVector<f64, NF>,
        u: &SVector<f64, UF>,
    ) -> Option<f64> {
        let qdd = R::Flight::dynamics(&self.model, q, qd).acceleration(qd, u)?;
        let g = R::Touchdown::guard_gradient(&self.model, q, qd);
        let rate = g.q.dot(qd) + g.qd.dot(&qdd);
        let speed = match R::Touchdown::DIRECTION {
            Crossing::Rising => rate,
            Crossing::Falling => -rate,
            Crossing::Either => rate.abs(),
        };
        speed.is_finite().then_some(speed)
    }

    /// The crossing speed and its derivatives in `[q; q̇; u]` (central differences).
    fn crossing_gradient(
        &self,
        q: &SVector<f64, NF>,
        qd: &SVector<f64, NF>,
        u: &SVector<f64, UF>,
    ) -> Option<(f64, Vec<f64>)> {
        let centre = self.crossing_speed(q, qd, u)?;
        let v: Vec<f64> = q.iter().chain(qd.iter()).chain(u.iter()).copied().collect();
        let jac = crate::numerics::jacobian::central_differences(
            &v,
            1,
            |_, vk| FORCE_STEP * vk.abs().max(1.0),
            |v| {
                let q = SVector::<f64, NF>::from_column_slice(&v[..NF]);
                let qd = SVector::<f64, NF>::from_column_slice(&v[NF..2 * NF]);
                let u = SVector::<f64, UF>::from_column_slice(&v[2 * NF..]);
                self.crossing_speed(&q, &qd, &u).map(|s| vec![s]).ok_or(())
            },
        )
        .ok()?;
        Some((centre, jac.row(0).iter().copied().collect()))
    }

    /// The smoothed work of [`WorkQuadrature`] and its gradient in `z`: on each phase of
    /// duration `T`, `W = T Σⱼ wⱼ φ(y(sⱼT), u(sⱼT))`, so `δW = δT Σⱼ wⱼ φⱼ + T Σⱼ wⱼ δφⱼ`, with
    /// `δy(sⱼT)` from the marks (which count their move with `T`) and `δu` from the schedule.
    fn work_quantity(
        &self,
        w: &WorkQuadrature,
        schedule: &Schedule,
        sens: &crate::sim::variational::StepSensitivity<NS, NF>,
        stance_nodes: &[crate::sim::variational::StanceMark<NS>],
        flight_u: SVector<f64, UF>,
        offset: usize,
    ) -> Result<Quantity, Failure> {
        // the flight inputs' directions follow the section state's and the coefficients'
        let first_flight = offset + schedule.stance.len();
        let flight_input = |k: usize| -> SVector<f64, UF> {
            let mut du = SVector::<f64, UF>::zeros();
            if k >= first_flight && k - first_flight < UF {
                du[k - first_flight] = 1.0;
            }
            du
        };
        let nz = sens.stance_duration.len();
        let ts = sens.step.stance_duration;
        let tf = sens.step.flight_duration;
        let mut value = 0.0;
        let mut gradient = vec![0.0; nz];
        let (mut sum_s, mut sum_f) = (0.0, 0.0);
        for (mk, &(_, weight)) in stance_nodes.iter().zip(&w.stance) {
            let u = SVector::<f64, US>::from_fn(|i, _| schedule.stance_input(i, mk.t));
            let (q, qd) = split::<NS>(&mk.state);
            let (phi, partials) =
                phase_power::<R::Stance, NS, US>(&self.model, &q, &qd, &u, w.smoothing);
            sum_s += weight * phi;
            let du: Vec<Vec<f64>> = (0..US)
                .map(|i| {
                    Self::mark_input_gradient(
                        schedule,
                        i,
                        mk.t,
                        mk.fraction,
                        &sens.stance_duration,
                        offset,
                    )
                })
                .collect();
            for (k, g) in gradient.iter_mut().enumerate() {
                let dy = mk.directions[k].as_slice();
                let mut dphi: f64 = (0..2 * NS).map(|j| partials[j] * dy[j]).sum();
                dphi += (0..US)
                    .map(|i| partials[2 * NS + i] * du[i][k])
                    .sum::<f64>();
                *g += ts * weight * dphi;
            }
        }
        value += ts * sum_s;
        for (g, dt) in gradient.iter_mut().zip(&sens.stance_duration) {
            *g += sum_s * dt;
        }
        for (mk, &(_, weight)) in sens.flight_marks.iter().zip(&w.flight) {
            let (q, qd) = split::<NF>(&mk.state);
            let (phi, partials) =
                phase_power::<R::Flight, NF, UF>(&self.model, &q, &qd, &flight_u, w.smoothing);
            sum_f += weight * phi;
            for (k, g) in gradient.iter_mut().enumerate() {
                let dy = mk.directions[k].as_slice();
                let du = flight_input(k);
                let mut dphi: f64 = (0..2 * NF).map(|j| partials[j] * dy[j]).sum();
                dphi += (0..UF).map(|i| partials[2 * NF + i] * du[i]).sum::<f64>();
                *g += tf * weight * dphi;
            }
        }
        value += tf * sum_f;
        for (g, dt) in gradient.iter_mut().zip(&sens.flight_duration) {
            *g += sum_f * dt;
        }
        if !(value.is_finite() && gradient.iter().all(|g| g.is_finite())) {
            return Err(Failure::NotDifferentiable {
                t: 0.0,
                reason: "the actuators' work is not finite".into(),
                state: Vec::new(),
            });
        }
        Ok(Quantity { value, gradient })
    }

    /// `∂u(sT)/∂z_k` of stance input `i` at a mark: the hat weights of the coefficients at
    /// that time, plus the move of the time with the stance duration.
    fn mark_input_gradient(
        schedule: &Schedule,
        i: usize,
        t: f64,
        fraction: f64,
        d_duration: &[f64],
        offset: usize,
    ) -> Vec<f64> {
        let rate = schedule.stance_rate(i, t);
        let mut g: Vec<f64> = d_duration.iter().map(|dt| rate * fraction * dt).collect();
        let (k, a, b) = schedule.weights(t);
        let m = schedule.stance_inputs;
        g[offset + k * m + i] += a;
        g[offset + (k + 1) * m + i] += b;
        g
    }
}

impl<R, const NS: usize, const US: usize, const NF: usize, const UF: usize> ActiveMap
    for Hybrid<R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    fn section(&self) -> &(dyn SectionMap + 'static) {
        self
    }
    fn stance_inputs(&self) -> Vec<&'static str> {
        R::Stance::INPUTS.to_vec()
    }
    fn flight_inputs(&self) -> Vec<&'static str> {
        R::Flight::INPUTS.to_vec()
    }
    fn foot_length(&self) -> Option<f64> {
        R::foot_length(&self.model)
    }
    fn stance_start(&self, x: &[f64]) -> Vec<f64> {
        let (q, qd) = PoincareMap::new(self).state(x);
        q.iter().chain(qd.iter()).copied().collect()
    }

    fn evaluate(
        &self,
        x: &[f64],
        schedule: &Schedule,
        passive_flight: bool,
        marks: &[f64],
        work: Option<&WorkQuadrature>,
    ) -> Result<Evaluation, Failure> {
        let map = PoincareMap::new(self);
        let d = map.dim();
        let nc = schedule.stance.len();
        let nf = if passive_flight { 0 } else { UF };
        let nz = d + nc + nf;
        let m = schedule.stance_inputs;
        let start: Vec<State<NS, 2>> = (0..nz)
            .map(|k| {
                if k < d {
                    map.unit_direction(k)
                } else {
                    State::zeros()
                }
            })
            .collect();
        let stance_input = |k: usize, t: f64| -> SVector<f64, US> {
            let mut du = SVector::<f64, US>::zeros();
            if k >= d && k < d + nc {
                let (node, input) = ((k - d) / m, (k - d) % m);
                let (j, a, b) = schedule.weights(t);
                let w = if node == j {
                    a
                } else if node == j + 1 {
                    b
                } else {
                    0.0
                };
                du[input] = w;
            }
            du
        };
        let flight_input = |k: usize| -> SVector<f64, UF> {
            let mut du = SVector::<f64, UF>::zeros();
            if k >= d + nc {
                du[k - d - nc] = 1.0;
            }
            du
        };
        // the work's quadrature nodes follow the path marks (the spring's minimum comes last)
        let mut stance_marks = marks.to_vec();
        let mut flight_marks = Vec::new();
        if let Some(w) = work {
            stance_marks.extend(w.stance.iter().map(|(s, _)| *s));
            if !passive_flight {
                flight_marks.extend(w.flight.iter().map(|(s, _)| *s));
            }
        }
        let dirs = Directions {
            start,
            stance_input: &stance_input,
            flight_input: &flight_input,
            breakpoints: schedule.kinks(),
            stance_marks,
            mark_minimum_of: R::ROLES.spring,
            flight_marks,
        };
        let flight_u =
            SVector::<f64, UF>::from_fn(|i, _| schedule.flight.get(i).copied().unwrap_or(0.0));
        let mut control = Scheduled { schedule };
        let sens = self.step_sensitivity(map.state(x), &mut control, flight_u, &dirs)?;
        let step = &sens.step;
        let mut d_x_next = DMatrix::zeros(d, nz);
        for k in 0..nz {
            for (r, v) in map.section_direction(&sens.next[k]).into_iter().enumerate() {
                d_x_next[(r, k)] = v;
            }
        }
        let not_differentiable = |t: f64, what: &str| Failure::NotDifferentiable {
            t,
            reason: format!("the ground force at a mark ({what})"),
            state: Vec::new(),
        };
        let roles: Roles = R::ROLES;
        let n_work = work.map_or(0, |w| w.stance.len());
        let mut mark_values = Vec::with_capacity(sens.marks.len());
        for (index, mk) in sens.marks.iter().enumerate() {
            if index >= marks.len() && index < marks.len() + n_work {
                continue;
            }
            let u = SVector::<f64, US>::from_fn(|i, _| schedule.stance_input(i, mk.t));
            let ((ft, n), partials) = self
                .ground_gradient(&mk.state, &u)
                .ok_or_else(|| not_differentiable(mk.t, "singular mass matrix"))?;
            let du: Vec<Vec<f64>> = (0..US)
                .map(|i| {
                    Self::mark_input_gradient(
                        schedule,
                        i,
                        mk.t,
                        mk.fraction,
                        &sens.stance_duration,
                        d,
                    )
                })
                .collect();
            let chain = |pick: &dyn Fn(&(f64, f64)) -> f64| -> Vec<f64> {
                (0..nz)
                    .map(|k| {
                        let dy = mk.directions[k].as_slice();
                        let mut g: f64 = (0..2 * NS).map(|j| pick(&partials[j]) * dy[j]).sum();
                        g += (0..US)
                            .map(|i| pick(&partials[2 * NS + i]) * du[i][k])
                            .sum::<f64>();
                        g
                    })
                    .collect()
            };
            let ankle = match roles.ankle_torque {
                Some(i) => Quantity {
                    value: u[i],
                    gradient: du[i].clone(),
                },
                None => Quantity {
                    value: 0.0,
                    gradient: vec![0.0; nz],
                },
            };
            let spring = roles.spring.map(|b| Quantity {
                value: mk.state[(b, 0)],
                gradient: (0..nz).map(|k| mk.directions[k][(b, 0)]).collect(),
            });
            mark_values.push(MarkValues {
                fraction: mk.fraction,
                normal: Quantity {
                    value: n,
                    gradient: chain(&|p| p.1),
                },
                tangential: Quantity {
                    value: ft,
                    gradient: chain(&|p| p.0),
                },
                ankle,
                spring,
                at_spring_minimum: index >= marks.len(),
            });
        }
        let work = work
            .map(|w| {
                self.work_quantity(
                    w,
                    schedule,
                    &sens,
                    &sens.marks[marks.len()..marks.len() + n_work],
                    flight_u,
                    d,
                )
            })
            .transpose()?;
        let (qf, qdf) = step.touchdown_flight;
        let (speed, partials) = self
            .crossing_gradient(&qf, &qdf, &flight_u)
            .ok_or_else(|| Failure::NotDifferentiable {
                t: step.stance_duration + step.flight_duration,
                reason: "the touchdown's crossing speed (singular mass matrix)".into(),
                state: Vec::new(),
            })?;
        let touchdown_speed = Quantity {
            value: speed,
            gradient: (0..nz)
                .map(|k| {
                    let dy = sens.touchdown[k].as_slice();
                    let du = flight_input(k);
                    (0..2 * NF).map(|j| partials[j] * dy[j]).sum::<f64>()
                        + (0..UF).map(|i| partials[2 * NF + i] * du[i]).sum::<f64>()
                })
                .collect(),
        };
        Ok(Evaluation {
            touchdown_speed,
            x_next: map.section(&step.next.0, &step.next.1),
            d_x_next,
            stance_duration: Quantity {
                value: step.stance_duration,
                gradient: sens.stance_duration.clone(),
            },
            flight_duration: Quantity {
                value: step.flight_duration,
                gradient: sens.flight_duration.clone(),
            },
            step_length: Quantity {
                value: step.step_vector.x,
                gradient: sens.step_vector.iter().map(|v| v.x).collect(),
            },
            marks: mark_values,
            work,
        })
    }

    fn check(&self, x: &[f64], schedule: &Schedule, samples: usize) -> Result<Check, Failure> {
        let map = PoincareMap::new(self);
        let (q0, qd0) = map.state(x);
        let flight_u =
            SVector::<f64, UF>::from_fn(|i, _| schedule.flight.get(i).copied().unwrap_or(0.0));
        let mut rec = Collect::<NS, NF>::default();
        let mut control = Scheduled { schedule };
        let step = self.step_with_flight((q0, qd0), &mut control, flight_u, 0.0, 0.0, &mut rec)?;
        let n = samples.max(2);
        let roles = R::ROLES;
        let ts = step.stance_duration;
        let mut stance = Vec::with_capacity(n);
        for j in 0..n {
            let t = ts * j as f64 / (n - 1) as f64;
            let y = if j == n - 1 {
                join::<NS>(&step.takeoff_stance.0, &step.takeoff_stance.1)
            } else {
                at(&rec.stance, t).unwrap_or_else(|| join::<NS>(&q0, &qd0))
            };
            let (q, qd) = split::<NS>(&y);
            let u = SVector::<f64, US>::from_fn(|i, _| schedule.stance_input(i, t));
            let (ft, nf) = self
                .ground_under(&q, &qd, &u)
                .unwrap_or((f64::NAN, f64::NAN));
            let tau = roles.ankle_torque.map_or(0.0, |i| u[i]);
            stance.push(CheckSample {
                t,
                u: u.iter().copied().collect(),
                normal: nf,
                tangential: ft,
                zmp: if nf != 0.0 { tau / nf } else { f64::INFINITY },
                spring: roles.spring.map_or(0.0, |b| q[b]),
                power: absolute_power::<R::Stance, NS, US>(&self.model, &q, &qd, &u),
            });
        }
        let tf = step.flight_duration;
        let (qf, qdf) = step.touchdown_flight;
        let touchdown_speed = self
            .crossing_speed(&qf, &qdf, &flight_u)
            .unwrap_or(f64::NAN);
        let passive_flight = flight_u.iter().all(|v| *v == 0.0);
        let flight = (0..n)
            .map(|j| {
                let tj = tf * j as f64 / (n - 1) as f64;
                let power = if passive_flight {
                    0.0
                } else {
                    let y = if j == n - 1 {
                        join::<NF>(&qf, &qdf)
                    } else {
                        at(&rec.flight, tj).unwrap_or_else(|| {
                            join::<NF>(&step.takeoff_flight.0, &step.takeoff_flight.1)
                        })
                    };
                    let (q, qd) = split::<NF>(&y);
                    absolute_power::<R::Flight, NF, UF>(&self.model, &q, &qd, &flight_u)
                };
                CheckSample {
                    t: ts + tj,
                    u: flight_u.iter().copied().collect(),
                    normal: 0.0,
                    tangential: 0.0,
                    zmp: 0.0,
                    spring: 0.0,
                    power,
                }
            })
            .collect();
        Ok(Check {
            x_next: map.section(&step.next.0, &step.next.1),
            stance_duration: ts,
            flight_duration: tf,
            step_length: step.step_vector.x,
            stance,
            flight,
            touchdown_speed,
        })
    }
}
