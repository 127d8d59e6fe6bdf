//! Finite-time sliding-mode stance controller of the paper, eqs. (13)–(23), for any fully
//! actuated stance (see [`applies`]).
//!
//! - `q̃ = q − q_d` (13), with `q_d(t)` the passive gait's stance trajectory (continued past
//!   its takeoff time by the passive stance dynamics, so a longer stance still has a reference);
//! - `v(t)` the cubic of (17)–(18) on `[0, T_cs]`, zero after; `w = q̃ − v` (15);
//! - `s = q̃̇ + A q̃ − v̇ − A v` (14), `q̇_r = q̇_d − A q̃ + v̇ + A v` (16),
//!   `q̈_r = q̈_d − A q̃̇ + v̈ + A v̇` (20);
//! - `u = B⁺ (M q̈_r + h q̇_r + G − M K1 s − M K2 sig^γ(s))` (22), `sig^γ` of (23).
//!
//! The controller computes M, h, G and B from its own copy of the model, which may differ
//! from the simulated robot's (model error). `sig^γ` is made linear inside `|s| < ε`
//! (ε = 1e-2 by default, a boundary layer as usual in sliding-mode control: with ε = 1e-9 a
//! 10-step run takes ~50 s instead of ~0.1 s, for the same results to 1e-10 with an exact model)
//! so the closed loop stays Lipschitz and not too stiff for the adaptive integrator.

use crate::control::ControlError;
use crate::gaits::poincare::PoincareMap;
use crate::model::phase::{ModelParams, Phase};
use crate::model::robot::Robot;
use crate::numerics::integrate::{
    interpolate, DenseStep, Integration, JacobianSource, Method, State, Stats, Stop, Tolerances,
};
use crate::sim::hybrid::{join, split, Hybrid, StanceControl};
use nalgebra::{SMatrix, SVector, Vector2};
use std::ops::AddAssign;

/// The desired stance trajectory `q_d(t)`, `q̇_d(t)`, `q̈_d(t)`.
pub struct Reference<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>
where
    R: Robot<NS, US, NF, UF>,
{
    steps: Vec<DenseStep<NS, 2>>,
    /// Each step's end time (a contiguous copy for the search in [`Reference::at`]).
    ends: Vec<f64>,
    _r: std::marker::PhantomData<fn() -> R>,
    /// The passive gait's stance duration (its takeoff time), s.
    pub stance_duration: f64,
    /// How far the reference extends, s.
    pub horizon: f64,
}

/// How much tighter than the simulation the reference trajectory is integrated (q̈_d is the
/// derivative of its interpolant; with 1e-2 the inputs that hold the robot on the gait
/// stay at the 1e-6 N m level).
const REFERENCE_TIGHTENING: f64 = 1e-2;

/// The stance's `[q̇ q̈]` at `y = [q q̇]` under input `u`.
fn stance_rhs<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    model: &R::Model,
    y: &State<NS, 2>,
    u: &SVector<f64, US>,
) -> State<NS, 2>
where
    R: Robot<NS, US, NF, UF>,
{
    let (q, qd) = split(y);
    let qdd = R::Stance::dynamics(model, &q, &qd)
        .acceleration(&qd, u)
        .unwrap_or(SVector::from_element(f64::NAN));
    join(&qd, &qdd)
}

impl<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>
    Reference<R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    /// The passive stance from `(q0, q̇0)` under `model`, integrated with `method` over
    /// `horizon` seconds (no takeoff event: the passive dynamics continue past takeoff).
    pub fn passive(
        model: &R::Model,
        q0: SVector<f64, NS>,
        qd0: SVector<f64, NS>,
        stance_duration: f64,
        horizon: f64,
        tol: &Tolerances,
        method: Method,
    ) -> Result<Self, ControlError> {
        let zero = |_t: f64| SVector::zeros();
        let stance = (q0, qd0, stance_duration);
        Self::open_loop(model, stance, &zero, horizon, tol, method)
    }

    /// The stance from `(q0, q̇0)` under the open-loop input `input(t)` (an active gait's
    /// schedule, whose stance lasts `stance_duration`), integrated like [`Reference::passive`]
    /// over `horizon` seconds. On the gait the finite-time law's input (22) is then this
    /// input: it is its feedforward.
    pub fn open_loop(
        model: &R::Model,
        (q0, qd0, stance_duration): (SVector<f64, NS>, SVector<f64, NS>, f64),
        input: &dyn Fn(f64) -> SVector<f64, US>,
        horizon: f64,
        tol: &Tolerances,
        method: Method,
    ) -> Result<Self, ControlError> {
        let mut steps = Vec::new();
        let mut stats = Stats::default();
        // q̈_d is the interpolant's derivative, an order less accurate than the states:
        // a tighter reference keeps it as accurate as the dynamics at the simulation's
        // tolerance
        let tol = &Tolerances {
            rtol: tol.rtol * REFERENCE_TIGHTENING,
            atol: tol.atol * REFERENCE_TIGHTENING,
            ..*tol
        };
        let stop = Integration {
            method,
            jacobian: &JacobianSource::ForwardDifferences,
            t0: 0.0,
            y0: join(&q0, &qd0),
            t_end: horizon,
            guards: &[],
            tol,
            dense: true,
        }
        .run(
            |t, y| stance_rhs::<R, NS, US, NF, UF>(model, y, &input(t)),
            |a| steps.extend(a.dense.cloned()),
            &mut stats,
        )
        .map_err(|e| ControlError::Reference {
            detail: format!("{e:?}"),
        })?;
        let horizon = match stop {
            Stop::End { t, .. } | Stop::Event { t, .. } => t,
        };
        Ok(Reference {
            ends: steps.iter().map(|d| d.t1()).collect(),
            steps,
            _r: std::marker::PhantomData,
            stance_duration,
            horizon,
        })
    }

    /// `(q_d, q̇_d, q̈_d)` at time `t` from the stance start; q̈_d is the time derivative of
    /// the interpolated q̇_d (the passive trajectory was integrated with the generated
    /// dynamics once; no evaluation here).
    pub fn at(&self, t: f64) -> (SVector<f64, NS>, SVector<f64, NS>, SVector<f64, NS>) {
        let t = t.clamp(0.0, self.horizon);
        let (y, dy) = match self.steps.len().checked_sub(1) {
            Some(last) => {
                let i = self.ends.partition_point(|&t1| t1 < t).min(last);
                self.steps[i].at_with_rate(t)
            }
            None => (State::from_element(f64::NAN), State::from_element(f64::NAN)),
        };
        let (q, qd) = split(&y);
        (q, qd, dy.column(1).into_owned())
    }
}

/// How eq. (18) is read.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Cubic {
    /// As printed: `p1 = q̃̇(0)` (then s(0) = 0).
    #[default]
    Paper,
    /// The sentence before it ("start with slope zero"): `p1 = 0`, so s(0) ≠ 0.
    ZeroSlope,
}

impl std::str::FromStr for Cubic {
    type Err = ControlError;
    fn from_str(s: &str) -> Result<Cubic, ControlError> {
        match s {
            "paper" => Ok(Cubic::Paper),
            "zero-slope" => Ok(Cubic::ZeroSlope),
            other => Err(ControlError::UnknownCubic { text: other.into() }),
        }
    }
}

/// Controller settings. `k1`, `k2` and `a_diag` have one entry per stance coordinate.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Gains {
    /// K1 diagonal (eq. 22).
    pub k1: Vec<f64>,
    /// K2 diagonal.
    pub k2: Vec<f64>,
    /// A diagonal (eq. 14).
    pub a_diag: Vec<f64>,
    /// γ of sig^γ, in (0, 1).
    pub gamma: f64,
    /// Convergence time as a fraction of the desired stance duration.
    pub t_cs_fraction: f64,
    /// Reading of eq. (18).
    pub cubic: Cubic,
    /// Width of the linear core of sig^γ.
    pub sig_epsilon: f64,
}

/// The paper's optimum gains, eq. (26): k11, k12, k13, k21, k22, k23.
pub const PAPER_GAINS: [f64; 6] = [190.0, 150.0, 90.0, 40.0, 150.0, 210.0];

impl Gains {
    /// The defaults for a robot with `n` stance coordinates. With 3 (the paper's robot) these
    /// are the paper's optimum K1 = diag(190, 150, 90), K2 = diag(40, 150, 210) (eq. 26); for
    /// other robots every k1j and k2j is 150 (the paper's gains rounded to their mean). Always
    /// A = diag(10), which the paper does not give, γ = 0.5 and T_cs = 0.3 × stance.
    pub fn for_coordinates(n: usize) -> Gains {
        let (k1, k2) = if n == 3 {
            (PAPER_GAINS[..3].to_vec(), PAPER_GAINS[3..].to_vec())
        } else {
            (vec![150.0; n], vec![150.0; n])
        };
        Gains {
            k1,
            k2,
            a_diag: vec![10.0; n],
            gamma: 0.5,
            t_cs_fraction: 0.3,
            cubic: Cubic::Paper,
            sig_epsilon: 1e-2,
        }
    }

    /// K1 and K2 as one list (k11 … k1n, k21 … k2n), as `--gains` takes them.
    pub fn k(&self) -> Vec<f64> {
        self.k1.iter().chain(&self.k2).copied().collect()
    }

    /// The same settings with K1 and K2 from one list of 2n values.
    pub fn with_k(&self, k: &[f64]) -> Gains {
        let n = k.len() / 2;
        Gains {
            k1: k[..n].to_vec(),
            k2: k[n..].to_vec(),
            ..self.clone()
        }
    }

    /// Checks the settings for `n` stance coordinates; the message says what is wrong.
    pub fn validate(&self, n: usize, stance_duration: f64) -> Result<(), ControlError> {
        if self.k1.len() != n || self.k2.len() != n || self.a_diag.len() != n {
            return Err(ControlError::GainCounts {
                n,
                got: [self.k1.len(), self.k2.len(), self.a_diag.len()],
            });
        }
        if !(self.gamma > 0.0 && self.gamma < 1.0) {
            return Err(ControlError::Gamma { value: self.gamma });
        }
        if self
            .k1
            .iter()
            .chain(&self.k2)
            .any(|k| !(k.is_finite() && *k > 0.0))
        {
            return Err(ControlError::NonPositiveGain);
        }
        if self.a_diag.iter().any(|a| !(a.is_finite() && *a >= 0.0)) {
            return Err(ControlError::NegativeA);
        }
        let t_cs = self.t_cs_fraction * stance_duration;
        if !(t_cs > 0.0) || self.t_cs_fraction >= 1.0 {
            return Err(ControlError::Tcs {
                t_cs,
                stance_duration,
            });
        }
        Ok(())
    }
}

/// The controller for one stance (errors taken at its start).
pub struct FiniteTime<'a, R, const NS: usize, const US: usize, const NF: usize, const UF: usize>
where
    R: Robot<NS, US, NF, UF>,
{
    reference: &'a Reference<R, NS, US, NF, UF>,
    model: &'a R::Model,
    gains: &'a Gains,
    t_cs: f64,
    p: [SVector<f64, NS>; 4],
    a: SVector<f64, NS>,
    k1: SVector<f64, NS>,
    k2: SVector<f64, NS>,
    b_pinv: SMatrix<f64, US, NS>,
    plant_model: bool,
    /// ε^(γ−1), the slope of sig^γ inside its linear core.
    core_slope: f64,
}

/// What [`FiniteTime::signals_given`] and [`FiniteTime::input_jacobian`] share at one
/// instant: q̃, q̃̇, v, s, q̇_r and the commanded acceleration `q̈_r − K1 s − K2 sig^γ(s)`.
struct Sliding<const NS: usize> {
    e: SVector<f64, NS>,
    ed: SVector<f64, NS>,
    v: SVector<f64, NS>,
    s: SVector<f64, NS>,
    qd_r: SVector<f64, NS>,
    acc: SVector<f64, NS>,
}

/// Quantities of eqs. (13)–(20) at one instant, for tests and plots.
#[derive(Clone, Debug, PartialEq)]
pub struct Signals<const NS: usize, const US: usize> {
    /// q̃.
    pub q_err: SVector<f64, NS>,
    /// q̃̇.
    pub qd_err: SVector<f64, NS>,
    /// v.
    pub v: SVector<f64, NS>,
    /// w = q̃ − v.
    pub w: SVector<f64, NS>,
    /// s.
    pub s: SVector<f64, NS>,
    /// u.
    pub u: SVector<f64, US>,
}

impl<'a, R, const NS: usize, const US: usize, const NF: usize, const UF: usize>
    FiniteTime<'a, R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    /// Starts a stance at `(q0, q̇0)`: the cubic v takes the errors found there. `gains` must
    /// have been validated for `NS` coordinates.
    pub fn start(
        reference: &'a Reference<R, NS, US, NF, UF>,
        model: &'a R::Model,
        gains: &'a Gains,
        q0: &SVector<f64, NS>,
        qd0: &SVector<f64, NS>,
    ) -> Self {
        let t_cs = gains.t_cs_fraction * reference.stance_duration;
        let (qd_0, qdd_0, _) = reference.at(0.0);
        let e0 = q0 - qd_0;
        let ed0 = qd0 - qdd_0;
        let p1 = match gains.cubic {
            Cubic::Paper => ed0,
            Cubic::ZeroSlope => SVector::zeros(),
        };
        let p2 = -e0 * (3.0 / t_cs.powi(2)) - p1 * (2.0 / t_cs);
        let p3 = e0 * (2.0 / t_cs.powi(3)) + p1 * (1.0 / t_cs.powi(2));
        let d = R::Stance::dynamics(model, q0, qd0);
        let b = nalgebra::DMatrix::from_fn(NS, US, |r, c| d.input[(r, c)]);
        let b_pinv = b
            .pseudo_inverse(1e-12)
            .map_or(SMatrix::zeros(), |p| SMatrix::from_fn(|r, c| p[(r, c)]));
        let diag = |v: &[f64]| SVector::<f64, NS>::from_iterator(v.iter().copied());
        FiniteTime {
            reference,
            model,
            gains,
            t_cs,
            p: [e0, p1, p2, p3],
            a: diag(&gains.a_diag),
            k1: diag(&gains.k1),
            k2: diag(&gains.k2),
            b_pinv,
            plant_model: false,
            core_slope: gains.sig_epsilon.powf(gains.gamma - 1.0),
        }
    }

    /// The same controller told whether its model is the simulated robot's (then it takes
    /// M, h, G from the plant's evaluation instead of making its own: the same numbers).
    pub fn with_plant_model(mut self, same: bool) -> Self {
        self.plant_model = same;
        self
    }

    /// The convergence time T_cs, s.
    pub fn t_cs(&self) -> f64 {
        self.t_cs
    }

    /// v, v̇, v̈ at t.
    pub fn desired_error(&self, t: f64) -> (SVector<f64, NS>, SVector<f64, NS>, SVector<f64, NS>) {
        if t >= self.t_cs {
            return (SVector::zeros(), SVector::zeros(), SVector::zeros());
        }
        let [p0, p1, p2, p3] = self.p;
        (
            p0 + p1 * t + p2 * t * t + p3 * t * t * t,
            p1 + p2 * (2.0 * t) + p3 * (3.0 * t * t),
            p2 * 2.0 + p3 * (6.0 * t),
        )
    }

    /// The slope of [`Self::sig`] at `s`.
    fn sig_slope(&self, s: f64) -> f64 {
        let (g, eps) = (self.gains.gamma, self.gains.sig_epsilon);
        if s.abs() < eps {
            self.core_slope
        } else {
            g * s.abs().powf(g - 1.0)
        }
    }

    /// `(∂u/∂q, ∂u/∂q̇)` of eq. (22) at (t, q, q̇), in closed form from the generated
    /// derivatives of the controller's model. With `a = q̈_r − K1 s − K2 sig^γ(s)` and
    /// `∂s/∂q = A`, `∂s/∂q̇ = I`, `∂q̇_r/∂q = −A`, `∂q̈_r/∂q̇ = −A`:
    /// `∂(B u)/∂q_k = ∂M/∂q_k a + M ∂a/∂q_k + ∂(h(q, q̇) q̇_r)/∂q_k − h A e_k + ∂G/∂q_k` and
    /// `∂(B u)/∂q̇ = M ∂a/∂q̇ + h(q, q̇_r)`. The Coriolis terms use that `h(q, v) w` is
    /// bilinear and symmetric in (v, w) (h from Christoffel symbols): two evaluations at
    /// `v = q̇ ± q̇_r` give `h(q, q̇)`, `h(q, q̇_r)` and `∂(h(q, q̇) q̇_r)/∂q` by polarization.
    pub fn input_jacobian(
        &self,
        t: f64,
        q: &SVector<f64, NS>,
        qd: &SVector<f64, NS>,
    ) -> (SMatrix<f64, US, NS>, SMatrix<f64, US, NS>) {
        let Sliding { s, qd_r, acc, .. } = self.sliding(t, q, qd);
        let a = &self.a;
        // ∂a/∂s = −(K1 + K2 sig'(s)), diagonal
        let gain = self.k1 + self.k2.component_mul(&s.map(|x| self.sig_slope(x)));
        let (plus, d_plus) = R::Stance::derivatives(self.model, q, &(qd + qd_r));
        let (minus, d_minus) = R::Stance::derivatives(self.model, q, &(qd - qd_r));
        let h = (plus.coriolis + minus.coriolis) * 0.5;
        let h_r = (plus.coriolis - minus.coriolis) * 0.5;
        let dh_q = (d_plus.coriolis_q - d_minus.coriolis_q) * 0.25;
        let m = &plus.mass;
        let mut d_q = dh_q + d_plus.gravity;
        for k in 0..NS {
            // ∂M/∂q_k a, M ∂a/∂q_k = −M e_k gain_k A_k, and h ∂q̇_r/∂q_k = −h e_k A_k
            let col = d_plus.mass[k] * acc - m.column(k) * (gain[k] * a[k]) - h.column(k) * a[k];
            d_q.column_mut(k).add_assign(&col);
        }
        // M ∂a/∂q̇ = −M (A + diag(gain)), plus h(q, q̇_r)
        let d_qd = h_r - m * SMatrix::<f64, NS, NS>::from_diagonal(&(a + gain));
        (self.b_pinv * d_q, self.b_pinv * d_qd)
    }

    fn sig(&self, s: f64) -> f64 {
        let (g, eps) = (self.gains.gamma, self.gains.sig_epsilon);
        if s.abs() < eps {
            s * self.core_slope
        } else if g == 0.5 {
            s.abs().sqrt() * s.signum()
        } else {
            s.abs().powf(g) * s.signum()
        }
    }

    /// Everything the control law computes at (t, q, q̇).
    pub fn signals(&self, t: f64, q: &SVector<f64, NS>, qd: &SVector<f64, NS>) -> Signals<NS, US> {
        self.signals_given(t, q, qd, &R::Stance::dynamics(self.model, q, qd))
    }

    /// [`FiniteTime::signals`] with M, h, G of the controller's model at (q, q̇) given.
    pub fn signals_given(
        &self,
        t: f64,
        q: &SVector<f64, NS>,
        qd: &SVector<f64, NS>,
        d: &crate::model::phase::Dynamics<NS, US>,
    ) -> Signals<NS, US> {
        let Sliding {
            e,
            ed,
            v,
            s,
            qd_r,
            acc,
        } = self.sliding(t, q, qd);
        let u = self.b_pinv * (d.mass * acc + d.coriolis * qd_r + d.gravity);
        Signals {
            q_err: e,
            qd_err: ed,
            w: e - v,
            v,
            s,
            u,
        }
    }

    /// Eqs. (13)–(20) at (t, q, q̇), and the acceleration the law commands (22).
    fn sliding(&self, t: f64, q: &SVector<f64, NS>, qd: &SVector<f64, NS>) -> Sliding<NS> {
        let (q_d, qd_d, qdd_d) = self.reference.at(t);
        let (v, vd, vdd) = self.desired_error(t);
        let a = &self.a;
        let e = q - q_d;
        let ed = qd - qd_d;
        let s = ed + a.component_mul(&e) - vd - a.component_mul(&v);
        let qd_r = qd_d - a.component_mul(&e) + vd + a.component_mul(&v);
        let qdd_r = qdd_d - a.component_mul(&ed) + vdd + a.component_mul(&vd);
        let acc =
            qdd_r - self.k1.component_mul(&s) - self.k2.component_mul(&s.map(|x| self.sig(x)));
        Sliding {
            e,
            ed,
            v,
            s,
            qd_r,
            acc,
        }
    }
}

impl<R, const NS: usize, const US: usize, const NF: usize, const UF: usize> StanceControl<NS, US>
    for FiniteTime<'_, R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    fn input(&mut self, t: f64, q: &SVector<f64, NS>, qd: &SVector<f64, NS>) -> SVector<f64, US> {
        self.signals(t, q, qd).u
    }
    fn input_given(
        &mut self,
        t: f64,
        q: &SVector<f64, NS>,
        qd: &SVector<f64, NS>,
        plant: &crate::model::phase::Dynamics<NS, US>,
    ) -> SVector<f64, US> {
        if self.plant_model {
            self.signals_given(t, q, qd, plant).u
        } else {
            self.signals(t, q, qd).u
        }
    }
    fn has_input_jacobian(&self) -> bool {
        true
    }
    fn input_jacobian(
        &mut self,
        t: f64,
        q: &SVector<f64, NS>,
        qd: &SVector<f64, NS>,
    ) -> (SMatrix<f64, US, NS>, SMatrix<f64, US, NS>) {
        FiniteTime::input_jacobian(self, t, q, qd)
    }
}

/// Whether the finite-time law applies to robot `R`: it needs as many independent stance
/// inputs as stance coordinates (rank B = NS at the state given) and a flat foot (the
/// `ankle_torque` role) for its ZMP. The message says which requirement is missing.
pub fn applies<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    model: &R::Model,
    q: &SVector<f64, NS>,
) -> Result<(), ControlError>
where
    R: Robot<NS, US, NF, UF>,
{
    let b = R::Stance::dynamics(model, q, &SVector::zeros()).input;
    let rank = nalgebra::DMatrix::from_fn(NS, US, |r, c| b[(r, c)]).rank(1e-9);
    if US < NS || rank < NS {
        return Err(ControlError::NotFullyActuated {
            model: R::NAME,
            coordinates: NS,
            inputs: US,
            rank,
        });
    }
    if R::ROLES.ankle_torque.is_none() {
        return Err(ControlError::NoFlatFoot { model: R::NAME });
    }
    Ok(())
}

/// Per-stance results of a controlled step (JSON field names are an interface).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct StanceReport {
    /// Step number, from 1.
    pub step: usize,
    /// ‖q̃‖ ≤ 1e-6 and ‖q̃̇‖ ≤ 1e-4 at T_cs.
    pub converged: bool,
    /// ‖q̃‖ at T_cs.
    pub position_error_at_t_cs: f64,
    /// ‖q̃‖ at takeoff.
    pub position_error_at_takeoff: f64,
    /// ‖q̃̇‖ at takeoff.
    pub velocity_error_at_takeoff: f64,
    /// Smallest ZMP position relative to the ankle while N is at or above the threshold, m
    /// (over continuous time: the samples' extremes refined between them).
    pub zmp_min: f64,
    /// Largest ZMP position, m.
    pub zmp_max: f64,
    /// Required foot length, zmp_max − zmp_min (eq. 25), m.
    pub foot_length: f64,
    /// Fraction of the stance excluded by the normal-force threshold.
    pub zmp_excluded_fraction: f64,
    /// N ≥ −(tolerance) throughout the stance (see [`ZmpSettings::contact_tolerance_fraction`]).
    pub contact_feasible: bool,
    /// Smallest normal force over the whole stance, N.
    pub min_normal_force: f64,
    /// Largest |F_t| / N while N is at or above the threshold.
    pub max_friction_coefficient: f64,
    /// Peak |u_j| of each stance input (in the stance phase's `INPUTS` order), N m or N; in
    /// JSON as `max_abs_<input>` (lower case): `max_abs_tau1`, `max_abs_tau2`, `max_abs_f1`
    /// for the paper's robot.
    #[serde(skip)]
    pub max_abs_inputs: Vec<f64>,
    /// Stance duration, s.
    pub stance_duration: f64,
    /// ‖x_k − x*‖ at the next section.
    pub touchdown_error_norm: f64,
}

impl StanceReport {
    /// Whether this stance's ZMP left a foot of length `foot` centred on the ankle.
    pub fn zmp_left_foot(&self, foot: f64) -> bool {
        self.zmp_min < -foot / 2.0 || self.zmp_max > foot / 2.0
    }

    /// The report as JSON, the peak inputs keyed `max_abs_<input>` by the stance's `inputs`.
    pub fn json(&self, inputs: &[&str]) -> serde_json::Value {
        let mut v = serde_json::to_value(self).expect("a report serializes");
        for (name, peak) in inputs.iter().zip(&self.max_abs_inputs) {
            v[format!("max_abs_{}", name.to_lowercase())] = serde_json::json!(peak);
        }
        v
    }
}

/// One sample of a controlled stance (the data of the paper's Figs. 3–14).
#[derive(Clone, Debug, PartialEq)]
pub struct StanceSample<const NS: usize, const US: usize> {
    /// Step number.
    pub step: usize,
    /// Time from the stance start, s.
    pub t: f64,
    /// q̃.
    pub q_err: SVector<f64, NS>,
    /// q̃̇.
    pub qd_err: SVector<f64, NS>,
    /// u, in the stance's `INPUTS` order.
    pub u: SVector<f64, US>,
    /// Normal force, N.
    pub normal: f64,
    /// Tangential force, N.
    pub tangential: f64,
    /// ZMP relative to the ankle, m (NaN where N is below the threshold).
    pub zmp: f64,
}

/// Settings of the ZMP analysis.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct ZmpSettings {
    /// Samples with N below this fraction of the weight are excluded (default 0.05).
    pub min_normal_fraction: f64,
    /// Uniform samples per stance (default 1000); the extremes (ZMP, N, friction, inputs) are
    /// refined between them, so they do not depend on the integrator's steps.
    pub samples: usize,
    /// The contact counts as feasible while N ≥ −this fraction of the weight (default 0.01):
    /// N is exactly zero at touchdown and takeoff, and the stance thigh's mass makes it dip
    /// slightly below zero there even in the passive gait (about −0.5 N of 196 N).
    pub contact_tolerance_fraction: f64,
    /// Where set, a run stops after the first stance whose ZMP leaves a foot of this length
    /// (m), or, with the flag, whose contact is lost: what `stride ftc` reports as the end
    /// of a run, so that its cost follows the steps it shows, not the steps asked for
    /// (default none: the sweeps measure every step).
    #[serde(skip)]
    pub stop_outside_foot: Option<(f64, bool)>,
}

impl Default for ZmpSettings {
    fn default() -> ZmpSettings {
        ZmpSettings {
            min_normal_fraction: 0.05,
            samples: 1000,
            contact_tolerance_fraction: 0.01,
            stop_outside_foot: None,
        }
    }
}

struct StanceSteps<const NS: usize> {
    steps: Vec<DenseStep<NS, 2>>,
}

impl<const NS: usize, const NF: usize> crate::sim::hybrid::Recorder<NS, NF> for StanceSteps<NS> {
    fn stance(&mut self, s: &crate::sim::hybrid::Sample<'_, NS>) {
        self.steps.push(s.dense.clone());
    }
}

/// A horizontal force pulse on the fall point (the hip) during one stance.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Push {
    /// Force, N (positive forward).
    pub force: f64,
    /// Start, s from the stance start.
    pub start: f64,
    /// Duration, s.
    pub duration: f64,
    /// Which stance (1 = the first).
    pub step: usize,
}

/// A change of the fall point's (the hip's) horizontal velocity at the touchdown that starts
/// a stance.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Kick {
    /// Velocity change, m/s (applied through the minimum-norm change of q̇).
    pub dv: f64,
    /// Which stance it starts (1 = the first).
    pub step: usize,
}

/// Disturbances of a controlled run.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Disturbance {
    /// A push during a stance.
    pub push: Option<Push>,
    /// A velocity kick at a touchdown.
    pub kick: Option<Kick>,
}

struct Pushed<'a, 'r, R, const NS: usize, const US: usize, const NF: usize, const UF: usize>
where
    R: Robot<NS, US, NF, UF>,
{
    inner: FiniteTime<'r, R, NS, US, NF, UF>,
    plant: &'a R::Model,
    push: Option<Push>,
}

/// The generalized force of a push at time `t`: `Jᵀ (F, 0)` at the fall point.
fn push_force<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    plant: &R::Model,
    push: &Option<Push>,
    t: f64,
    q: &SVector<f64, NS>,
) -> SVector<f64, NS>
where
    R: Robot<NS, US, NF, UF>,
{
    match push {
        Some(p) if t >= p.start && t < p.start + p.duration => {
            R::Stance::point(plant, q, &SVector::zeros(), R::ROLES.fall_point)
                .map_or(SVector::zeros(), |k| {
                    k.jacobian.transpose() * Vector2::new(p.force, 0.0)
                })
        }
        _ => SVector::zeros(),
    }
}

impl<R, const NS: usize, const US: usize, const NF: usize, const UF: usize> StanceControl<NS, US>
    for Pushed<'_, '_, R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    fn input(&mut self, t: f64, q: &SVector<f64, NS>, qd: &SVector<f64, NS>) -> SVector<f64, US> {
        self.inner.input(t, q, qd)
    }
    fn input_given(
        &mut self,
        t: f64,
        q: &SVector<f64, NS>,
        qd: &SVector<f64, NS>,
        plant: &crate::model::phase::Dynamics<NS, US>,
    ) -> SVector<f64, US> {
        self.inner.input_given(t, q, qd, plant)
    }
    fn has_input_jacobian(&self) -> bool {
        true
    }
    fn input_jacobian(
        &mut self,
        t: f64,
        q: &SVector<f64, NS>,
        qd: &SVector<f64, NS>,
    ) -> (SMatrix<f64, US, NS>, SMatrix<f64, US, NS>) {
        self.inner.input_jacobian(t, q, qd)
    }
    fn external(
        &mut self,
        t: f64,
        q: &SVector<f64, NS>,
        _qd: &SVector<f64, NS>,
    ) -> SVector<f64, NS> {
        push_force::<R, NS, US, NF, UF>(self.plant, &self.push, t, q)
    }
}

fn ext_force(push: &Option<Push>, t: f64) -> f64 {
    match push {
        Some(p) if t >= p.start && t < p.start + p.duration => p.force,
        _ => 0.0,
    }
}

/// q̇ after a kick: the minimum-norm Δq̇ with J Δq̇ = (dv, 0) at the fall point.
fn kick<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    plant: &R::Model,
    q: &SVector<f64, NS>,
    qd: &SVector<f64, NS>,
    dv: f64,
) -> SVector<f64, NS>
where
    R: Robot<NS, US, NF, UF>,
{
    let Some(k) = R::Stance::point(plant, q, qd, R::ROLES.fall_point) else {
        return *qd;
    };
    let j = k.jacobian;
    let y = (j * j.transpose())
        .try_inverse()
        .map(|inv| inv * Vector2::new(dv, 0.0))
        .unwrap_or_default();
    qd + j.transpose() * y
}

/// A controlled run: per-stance reports, samples, and the failure if any.
#[derive(Clone, Debug, PartialEq)]
pub struct ControlledRun<const NS: usize, const US: usize> {
    /// One report per completed step.
    pub steps: Vec<StanceReport>,
    /// Stance samples of every step.
    pub samples: Vec<StanceSample<NS, US>>,
    /// What ended the run early.
    pub failure: Option<crate::sim::hybrid::Failure>,
    /// ‖x_0 − x*‖.
    pub start_error_norm: f64,
}

/// The finite-time controller of a controlled run: its model (its belief, which may differ
/// from the plant's), the reference of the gait it tracks, its gains, the ZMP settings of the
/// stance checks and the disturbance of the run.
pub struct FtcController<'a, R, const NS: usize, const US: usize, const NF: usize, const UF: usize>
where
    R: Robot<NS, US, NF, UF>,
{
    /// The controller's model.
    pub model: &'a R::Model,
    /// The stance reference.
    pub reference: &'a Reference<R, NS, US, NF, UF>,
    /// The gains.
    pub gains: &'a Gains,
    /// The ZMP and contact checks.
    pub zmp: &'a ZmpSettings,
    /// The push and kick.
    pub disturbance: &'a Disturbance,
}

/// Runs `steps` steps of the finite-time `controller` on `map`'s robot from section state
/// `x0`.
///
/// The controller uses its own model (its belief) and the reference of the gait `x_star`;
/// the plant's contact check should be off: feasibility is reported per stance instead.
/// The ZMP is the `ankle_torque` input over N (see [`applies`]; without that role the ZMP
/// fields stay empty: `zmp_min` = +∞, `zmp_max` = −∞, foot length 0).
pub fn run_controlled<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    map: &PoincareMap<'_, R, NS, US, NF, UF>,
    controller: &FtcController<'_, R, NS, US, NF, UF>,
    x0: &[f64],
    x_star: &[f64],
    steps: usize,
) -> ControlledRun<NS, US>
where
    R: Robot<NS, US, NF, UF>,
{
    let plant = map.robot;
    let dist = crate::sim::deviation::dist;
    let (mut q, mut qd) = map.state(x0);
    let mut out = ControlledRun {
        steps: Vec::new(),
        samples: Vec::new(),
        failure: None,
        start_error_norm: dist(x0, x_star),
    };
    let (mut origin, mut t0) = (0.0, 0.0);
    let plant_model = controller.model.values() == plant.model.values();
    let (disturbance, zmp) = (controller.disturbance, controller.zmp);
    for k in 1..=steps {
        if let Some(kk) = disturbance.kick.filter(|kk| kk.step == k) {
            qd = kick::<R, NS, US, NF, UF>(&plant.model, &q, &qd, kk.dv);
        }
        let push = disturbance.push.filter(|p| p.step == k);
        let law = FiniteTime::start(
            controller.reference,
            controller.model,
            controller.gains,
            &q,
            &qd,
        );
        let mut ctrl = Pushed {
            inner: law.with_plant_model(plant_model),
            plant: &plant.model,
            push,
        };
        let mut rec = StanceSteps { steps: Vec::new() };
        let result = plant.step(q, qd, &mut ctrl, origin, t0, &mut rec);
        let s = match result {
            Ok(s) => s,
            Err(f) => {
                out.failure = Some(f);
                break;
            }
        };
        let check = StanceCheck {
            plant,
            law: &ctrl.inner,
            step: &s,
            dense: &rec.steps,
            push,
            plant_model,
            k,
        };
        let (mut rep, grid) = check.report(zmp);
        out.samples.extend(grid);
        check.errors(&mut rep);
        let x_next = map.section(&s.next.0, &s.next.1);
        rep.touchdown_error_norm = dist(&x_next, x_star);
        let stop = zmp.stop_outside_foot.is_some_and(|(foot, contact)| {
            rep.zmp_left_foot(foot) || (contact && !rep.contact_feasible)
        });
        out.steps.push(rep);
        if stop {
            break;
        }
        t0 += s.stance_duration + s.flight_duration;
        origin += s.step_vector.x;
        (q, qd) = s.next;
    }
    out
}

/// One completed stance of a controlled run, to be checked: the plant, the law that ran
/// it, the step, the stance's dense output, the push, whether the law's model is the
/// plant's, and the stance's number.
struct StanceCheck<'a, 'r, R, const NS: usize, const US: usize, const NF: usize, const UF: usize>
where
    R: Robot<NS, US, NF, UF>,
{
    plant: &'a Hybrid<R, NS, US, NF, UF>,
    law: &'a FiniteTime<'r, R, NS, US, NF, UF>,
    step: &'a crate::sim::hybrid::Step<NS, NF>,
    dense: &'a [DenseStep<NS, 2>],
    push: Option<Push>,
    plant_model: bool,
    k: usize,
}

impl<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>
    StanceCheck<'_, '_, R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    /// The stance's state at time `t`, from the dense output up to takeoff.
    fn state_at(&self, t: f64) -> (SVector<f64, NS>, SVector<f64, NS>) {
        if t >= self.step.stance_duration {
            self.step.takeoff_stance
        } else {
            split(&interpolate(self.dense, t).expect("a completed stance has steps"))
        }
    }

    /// The stance's quantities at time `t`: errors, inputs, ground reaction and ZMP.
    fn instant(&self, t: f64, zmp: &ZmpSettings) -> StanceSample<NS, US> {
        let plant = self.plant;
        let weight = plant.total_mass() * plant.gravity();
        let (qs, qds) = self.state_at(t);
        // one evaluation of the plant's dynamics, shared with an exact-model controller
        let d = R::Stance::dynamics(&plant.model, &qs, &qds);
        let sig = if self.plant_model {
            self.law.signals_given(t, &qs, &qds, &d)
        } else {
            self.law.signals(t, &qs, &qds)
        };
        let ext = push_force::<R, NS, US, NF, UF>(&plant.model, &self.push, t, &qs);
        let qdd = d
            .acceleration_with(&qds, &sig.u, &ext)
            .unwrap_or(SVector::from_element(f64::NAN));
        let (n, mut ft) = ground_reaction(plant, &qs, &qds, &qdd);
        ft -= ext_force(&self.push, t);
        // ZMP relative to the ankle: the massless foot balances x_zmp·N = τ_ankle
        let zmp_x = match R::ROLES.ankle_torque {
            Some(a) if n >= zmp.min_normal_fraction * weight => sig.u[a] / n,
            _ => f64::NAN,
        };
        StanceSample {
            step: self.k,
            t,
            q_err: sig.q_err,
            qd_err: sig.qd_err,
            u: sig.u,
            normal: n,
            tangential: ft,
            zmp: zmp_x,
        }
    }

    /// The stance's report from `zmp.samples` instants and the extremes between them (its
    /// tracking errors still to be filled in by [`StanceCheck::errors`]), and the samples.
    fn report(&self, zmp: &ZmpSettings) -> (StanceReport, Vec<StanceSample<NS, US>>) {
        let t_end = self.step.stance_duration;
        let weight = self.plant.total_mass() * self.plant.gravity();
        let instant = |t: f64| self.instant(t, zmp);
        let grid: Vec<StanceSample<NS, US>> = (0..=zmp.samples)
            .map(|i| instant(t_end * i as f64 / zmp.samples as f64))
            .collect();
        let ext = stance_extremes(&grid, &instant);
        let excluded = grid.iter().filter(|p| p.zmp.is_nan()).count();
        let rep = StanceReport {
            step: self.k,
            converged: false,
            position_error_at_t_cs: f64::NAN,
            position_error_at_takeoff: 0.0,
            velocity_error_at_takeoff: 0.0,
            zmp_min: ext.zmp_min,
            zmp_max: ext.zmp_max,
            foot_length: if ext.zmp_max >= ext.zmp_min {
                ext.zmp_max - ext.zmp_min
            } else {
                0.0
            },
            zmp_excluded_fraction: excluded as f64 / grid.len() as f64,
            contact_feasible: ext.min_normal >= -zmp.contact_tolerance_fraction * weight,
            min_normal_force: ext.min_normal,
            max_friction_coefficient: ext.max_friction,
            max_abs_inputs: ext.max_abs_inputs,
            stance_duration: t_end,
            touchdown_error_norm: f64::NAN,
        };
        (rep, grid)
    }

    /// The tracking errors at T_cs (and whether they converged) and at takeoff.
    fn errors(&self, rep: &mut StanceReport) {
        let t_end = self.step.stance_duration;
        let t_cs = self.law.t_cs().min(t_end);
        let (q_cs, qd_cs) = self.state_at(t_cs);
        let sig_cs = self.law.signals(t_cs, &q_cs, &qd_cs);
        rep.position_error_at_t_cs = sig_cs.q_err.norm();
        rep.converged = sig_cs.q_err.norm() <= 1e-6 && sig_cs.qd_err.norm() <= 1e-4;
        let (q_to, qd_to) = self.step.takeoff_stance;
        let sig_to = self.law.signals(t_end, &q_to, &qd_to);
        rep.position_error_at_takeoff = sig_to.q_err.norm();
        rep.velocity_error_at_takeoff = sig_to.qd_err.norm();
    }
}

/// The extremes of one controlled stance over continuous time (not only at the samples).
struct Extremes {
    zmp_min: f64,
    zmp_max: f64,
    min_normal: f64,
    max_friction: f64,
    max_abs_inputs: Vec<f64>,
}

/// Golden-section iterations that refine an extreme found between three samples (the bracket
/// shrinks by 0.618 each: 40 take a bracket of two sample spacings, 1 ms for a 0.5 s stance
/// with 1000 samples, to about 4e-12 s).
const GOLDEN_ITERATIONS: usize = 40;
/// Bisections that locate where N crosses the ZMP threshold between two samples.
const THRESHOLD_BISECTIONS: usize = 50;
/// Local extremes on the samples refined per quantity, the largest first (two peaks closer
/// in value than the samples resolve are both refined).
const REFINED_PEAKS: usize = 2;

/// The largest value over continuous time of `g` along the stance (`None` where it is not
/// defined): the samples' largest, then each of the [`REFINED_PEAKS`] largest local maxima on
/// the samples refined by golden sections between its neighbours, and the values at
/// `boundaries` (where the set `g` is defined on begins or ends). `-∞` if `g` is nowhere
/// defined.
fn continuous_max<const NS: usize, const US: usize>(
    grid: &[StanceSample<NS, US>],
    at: &impl Fn(f64) -> StanceSample<NS, US>,
    boundaries: &[StanceSample<NS, US>],
    g: impl Fn(&StanceSample<NS, US>) -> Option<f64>,
) -> f64 {
    let value = |p: &StanceSample<NS, US>| g(p).unwrap_or(f64::NEG_INFINITY);
    let values: Vec<f64> = grid.iter().map(value).collect();
    let mut best = boundaries
        .iter()
        .map(value)
        .chain(values.iter().copied())
        .fold(f64::NEG_INFINITY, f64::max);
    let mut peaks: Vec<usize> = (0..values.len())
        .filter(|&i| {
            values[i] > f64::NEG_INFINITY
                && (i == 0 || values[i] >= values[i - 1])
                && (i + 1 == values.len() || values[i] >= values[i + 1])
        })
        .collect();
    peaks.sort_by(|&a, &b| values[b].total_cmp(&values[a]));
    let inv_phi = (5f64.sqrt() - 1.0) / 2.0;
    for &i in peaks.iter().take(REFINED_PEAKS) {
        let (mut a, mut b) = (
            grid[i.saturating_sub(1)].t,
            grid[(i + 1).min(grid.len() - 1)].t,
        );
        let mut c = b - inv_phi * (b - a);
        let mut d = a + inv_phi * (b - a);
        let (mut fc, mut fd) = (value(&at(c)), value(&at(d)));
        for _ in 0..GOLDEN_ITERATIONS {
            if fc >= fd {
                (b, d, fd) = (d, c, fc);
                c = b - inv_phi * (b - a);
                fc = value(&at(c));
            } else {
                (a, c, fc) = (c, d, fd);
                d = a + inv_phi * (b - a);
                fd = value(&at(d));
            }
        }
        best = best.max(fc).max(fd);
    }
    best
}

/// The stance's extremes from its samples `grid`, refined between them with `at`: the ZMP
/// and the friction coefficient over the set where the ZMP is counted (N at or above the
/// threshold; its ends located by bisection), the smallest N and the largest |u_j|.
fn stance_extremes<const NS: usize, const US: usize>(
    grid: &[StanceSample<NS, US>],
    at: &impl Fn(f64) -> StanceSample<NS, US>,
) -> Extremes {
    let counted = |p: &StanceSample<NS, US>| !p.zmp.is_nan();
    // where N crosses the threshold between two samples: the last instant inside the set
    let boundaries: Vec<StanceSample<NS, US>> = grid
        .windows(2)
        .filter(|w| counted(&w[0]) != counted(&w[1]))
        .map(|w| {
            let (mut inside, mut outside) = if counted(&w[0]) {
                (w[0].clone(), w[1].t)
            } else {
                (w[1].clone(), w[0].t)
            };
            for _ in 0..THRESHOLD_BISECTIONS {
                let mid = at(0.5 * (inside.t + outside));
                if counted(&mid) {
                    inside = mid;
                } else {
                    outside = mid.t;
                }
            }
            inside
        })
        .collect();
    let zmp = |p: &StanceSample<NS, US>| counted(p).then_some(p.zmp);
    Extremes {
        zmp_max: continuous_max(grid, at, &boundaries, zmp),
        zmp_min: -continuous_max(grid, at, &boundaries, |p| zmp(p).map(|z| -z)),
        max_friction: continuous_max(grid, at, &boundaries, |p| {
            counted(p).then_some(p.tangential.abs() / p.normal)
        })
        .max(0.0),
        min_normal: -continuous_max(grid, at, &[], |p| Some(-p.normal)),
        max_abs_inputs: (0..US)
            .map(|j| continuous_max(grid, at, &[], |p| Some(p.u[j].abs())))
            .collect(),
    }
}

/// Ground reaction (normal, tangential) from the CoM acceleration: `m (ÿ_cm + g)`, `m ẍ_cm`
/// (paper eqs. 24–25 use them for the ZMP).
pub fn ground_reaction<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    plant: &Hybrid<R, NS, US, NF, UF>,
    q: &SVector<f64, NS>,
    qd: &SVector<f64, NS>,
    qdd: &SVector<f64, NS>,
) -> (f64, f64)
where
    R: Robot<NS, US, NF, UF>,
{
    let f = plant.ground_force(q, qd, qdd);
    (f.y, f.x)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A synthetic stance of length 1 s: N = 200 sin(π t), the ankle torque 10 N m (so the
    /// ZMP 10 / N is largest where N crosses the 20 N threshold, 0.5 m, and smallest at
    /// t = 1/2, 0.05 m), and a second input with a narrow peak of height 3 at t = 0.537,
    /// between the samples.
    fn synthetic(t: f64) -> StanceSample<1, 2> {
        let normal = 200.0 * (std::f64::consts::PI * t).sin();
        let peak = 3.0 * (-((t - 0.537) / 0.02).powi(2)).exp();
        StanceSample {
            step: 1,
            t,
            q_err: SVector::zeros(),
            qd_err: SVector::zeros(),
            u: SVector::<f64, 2>::new(10.0, -peak),
            normal,
            tangential: 0.3 * normal,
            zmp: if normal >= 20.0 {
                10.0 / normal
            } else {
                f64::NAN
            },
        }
    }

    #[test]
    fn the_extremes_are_refined_between_the_samples() {
        let grid: Vec<StanceSample<1, 2>> = (0..=10).map(|i| synthetic(i as f64 / 10.0)).collect();
        let sampled_max = grid
            .iter()
            .map(|p| p.zmp)
            .filter(|z| !z.is_nan())
            .fold(f64::NEG_INFINITY, f64::max);
        let e = stance_extremes(&grid, &synthetic);
        // the samples alone see 10 / (200 sin 0.1π) = 0.162 m; the threshold's crossing 0.5 m
        assert!(sampled_max < 0.17);
        assert!((e.zmp_max - 0.5).abs() < 1e-9, "zmp max {}", e.zmp_max);
        assert!((e.zmp_min - 0.05).abs() < 1e-9, "zmp min {}", e.zmp_min);
        assert!(
            (e.max_abs_inputs[1] - 3.0).abs() < 1e-9,
            "peak {}",
            e.max_abs_inputs[1]
        );
        assert!((e.max_abs_inputs[0] - 10.0).abs() < 1e-12);
        assert!((e.max_friction - 0.3).abs() < 1e-12);
        assert!(e.min_normal.abs() < 1e-9, "N at the ends {}", e.min_normal);
        // nowhere counted: the ZMP's extremes stay empty
        let none = |t: f64| StanceSample {
            zmp: f64::NAN,
            ..synthetic(t)
        };
        let grid: Vec<StanceSample<1, 2>> = (0..=10).map(|i| none(i as f64 / 10.0)).collect();
        let e = stance_extremes(&grid, &none);
        assert!(e.zmp_max == f64::NEG_INFINITY && e.zmp_min == f64::INFINITY);
        assert_eq!(e.max_friction, 0.0);
    }
}
