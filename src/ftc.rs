//! Finite-time sliding-mode stance controller of the paper, eqs. (13)–(23), for the biped.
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
//! (ε = 1e-9 by default) so the closed loop stays Lipschitz for the adaptive integrator.

use crate::hybrid::StanceControl;
use crate::integrate::{integrate, DenseStep, Stats, Stop, Tolerances};
use crate::models::telescopic_biped::{stance, Model};
use nalgebra::{Matrix3, Vector3, SVector};

/// The desired stance trajectory `q_d(t)`, `q̇_d(t)`, `q̈_d(t)`.
pub struct Reference {
    steps: Vec<DenseStep<6>>,
    model: Model,
    /// The passive gait's stance duration (its takeoff time), s.
    pub stance_duration: f64,
    /// How far the reference extends, s.
    pub horizon: f64,
}

fn passive_rhs(model: &Model, y: &SVector<f64, 6>) -> SVector<f64, 6> {
    let q = y.fixed_rows::<3>(0).into_owned();
    let qd = y.fixed_rows::<3>(3).into_owned();
    let d = stance::dynamics(model, &q, &qd);
    let qdd = d.acceleration(&qd, &Vector3::zeros()).unwrap_or(Vector3::from_element(f64::NAN));
    let mut out = SVector::<f64, 6>::zeros();
    out.fixed_rows_mut::<3>(0).copy_from(&qd);
    out.fixed_rows_mut::<3>(3).copy_from(&qdd);
    out
}

impl Reference {
    /// The passive stance from `(q0, q̇0)` under `model`, integrated over `horizon` seconds
    /// (no takeoff event: the passive dynamics continue past `b = b0`).
    pub fn passive(model: &Model, q0: Vector3<f64>, qd0: Vector3<f64>, stance_duration: f64, horizon: f64, tol: &Tolerances) -> Result<Reference, String> {
        let mut y0 = SVector::<f64, 6>::zeros();
        y0.fixed_rows_mut::<3>(0).copy_from(&q0);
        y0.fixed_rows_mut::<3>(3).copy_from(&qd0);
        let mut steps = Vec::new();
        let mut stats = Stats::default();
        let stop = integrate(|_t, y| passive_rhs(model, y), 0.0, y0, horizon, &[], tol, |d| steps.push(d.clone()), &mut stats)
            .map_err(|e| format!("the reference trajectory could not be integrated: {e:?}"))?;
        let horizon = match stop {
            Stop::End { t, .. } | Stop::Event { t, .. } => t,
        };
        Ok(Reference { steps, model: model.clone(), stance_duration, horizon })
    }

    fn state(&self, t: f64) -> SVector<f64, 6> {
        let t = t.clamp(0.0, self.horizon);
        let i = self.steps.partition_point(|d| d.t1() < t).min(self.steps.len() - 1);
        self.steps[i].at(t)
    }

    /// `(q_d, q̇_d, q̈_d)` at time `t` from the stance start; q̈_d from the generated dynamics.
    pub fn at(&self, t: f64) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        let y = self.state(t);
        let f = passive_rhs(&self.model, &y);
        (y.fixed_rows::<3>(0).into_owned(), y.fixed_rows::<3>(3).into_owned(), f.fixed_rows::<3>(3).into_owned())
    }
}

/// How eq. (18) is read.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Cubic {
    /// As printed: `p1 = q̃̇(0)` (then s(0) = 0).
    Paper,
    /// The sentence before it ("start with slope zero"): `p1 = 0`, so s(0) ≠ 0.
    ZeroSlope,
}

/// Controller settings.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Gains {
    /// K1 diagonal (eq. 22).
    pub k1: [f64; 3],
    /// K2 diagonal.
    pub k2: [f64; 3],
    /// A diagonal (eq. 14).
    pub a_diag: [f64; 3],
    /// γ of sig^γ, in (0, 1).
    pub gamma: f64,
    /// Convergence time as a fraction of the desired stance duration.
    pub t_cs_fraction: f64,
    /// Reading of eq. (18).
    pub cubic: Cubic,
    /// Width of the linear core of sig^γ.
    pub sig_epsilon: f64,
}

impl Default for Gains {
    /// The paper's optimum K1 = diag(190, 150, 90), K2 = diag(40, 150, 210) (eq. 26);
    /// A = diag(10, 10, 10) and γ = 0.5, which the paper does not give; T_cs = 0.3 × stance.
    fn default() -> Gains {
        Gains { k1: [190.0, 150.0, 90.0], k2: [40.0, 150.0, 210.0], a_diag: [10.0; 3], gamma: 0.5, t_cs_fraction: 0.3, cubic: Cubic::Paper, sig_epsilon: 1e-9 }
    }
}

impl Gains {
    /// Checks the settings; the message says what is wrong.
    pub fn validate(&self, stance_duration: f64) -> Result<(), String> {
        if !(self.gamma > 0.0 && self.gamma < 1.0) {
            return Err(format!("gamma must lie in (0, 1), got {}", self.gamma));
        }
        if self.k1.iter().chain(&self.k2).any(|k| !(k.is_finite() && *k > 0.0)) {
            return Err("every gain k1j, k2j must be positive".into());
        }
        if self.a_diag.iter().any(|a| !(a.is_finite() && *a >= 0.0)) {
            return Err("the diagonal of A must be non-negative".into());
        }
        let t_cs = self.t_cs_fraction * stance_duration;
        if !(t_cs > 0.0) || self.t_cs_fraction >= 1.0 {
            return Err(format!("T_cs must be positive and shorter than the stance ({stance_duration:.4} s): got {t_cs:.4} s"));
        }
        Ok(())
    }
}

/// The controller for one stance (errors taken at its start).
pub struct FiniteTime<'a> {
    reference: &'a Reference,
    model: &'a Model,
    gains: Gains,
    t_cs: f64,
    p: [Vector3<f64>; 4],
    b_pinv: Matrix3<f64>,
}

/// Quantities of eqs. (13)–(20) at one instant, for tests and plots.
#[derive(Clone, Debug, PartialEq)]
pub struct Signals {
    /// q̃.
    pub q_err: Vector3<f64>,
    /// q̃̇.
    pub qd_err: Vector3<f64>,
    /// v.
    pub v: Vector3<f64>,
    /// w = q̃ − v.
    pub w: Vector3<f64>,
    /// s.
    pub s: Vector3<f64>,
    /// u.
    pub u: Vector3<f64>,
}

impl<'a> FiniteTime<'a> {
    /// Starts a stance at `(q0, q̇0)`: the cubic v takes the errors found there.
    pub fn start(reference: &'a Reference, model: &'a Model, gains: &Gains, q0: &Vector3<f64>, qd0: &Vector3<f64>) -> FiniteTime<'a> {
        let t_cs = gains.t_cs_fraction * reference.stance_duration;
        let (qd_0, qdd_0, _) = reference.at(0.0);
        let e0 = q0 - qd_0;
        let ed0 = qd0 - qdd_0;
        let p1 = match gains.cubic {
            Cubic::Paper => ed0,
            Cubic::ZeroSlope => Vector3::zeros(),
        };
        let p2 = -e0 * (3.0 / t_cs.powi(2)) - p1 * (2.0 / t_cs);
        let p3 = e0 * (2.0 / t_cs.powi(3)) + p1 * (1.0 / t_cs.powi(2));
        let d = stance::dynamics(model, q0, qd0);
        let b_pinv = d.input.pseudo_inverse(1e-12).unwrap_or(Matrix3::identity());
        FiniteTime { reference, model, gains: gains.clone(), t_cs, p: [e0, p1, p2, p3], b_pinv }
    }

    /// The convergence time T_cs, s.
    pub fn t_cs(&self) -> f64 {
        self.t_cs
    }

    /// v, v̇, v̈ at t.
    pub fn desired_error(&self, t: f64) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        if t >= self.t_cs {
            return (Vector3::zeros(), Vector3::zeros(), Vector3::zeros());
        }
        let [p0, p1, p2, p3] = self.p;
        (p0 + p1 * t + p2 * t * t + p3 * t * t * t, p1 + p2 * (2.0 * t) + p3 * (3.0 * t * t), p2 * 2.0 + p3 * (6.0 * t))
    }

    fn sig(&self, s: f64) -> f64 {
        let (g, eps) = (self.gains.gamma, self.gains.sig_epsilon);
        if s.abs() < eps {
            s * eps.powf(g - 1.0)
        } else {
            s.abs().powf(g) * s.signum()
        }
    }

    /// Everything the control law computes at (t, q, q̇).
    pub fn signals(&self, t: f64, q: &Vector3<f64>, qd: &Vector3<f64>) -> Signals {
        let (q_d, qd_d, qdd_d) = self.reference.at(t);
        let (v, vd, vdd) = self.desired_error(t);
        let a = Matrix3::from_diagonal(&Vector3::from(self.gains.a_diag));
        let e = q - q_d;
        let ed = qd - qd_d;
        let s = ed + a * e - vd - a * v;
        let qd_r = qd_d - a * e + vd + a * v;
        let qdd_r = qdd_d - a * ed + vdd + a * vd;
        let d = stance::dynamics(self.model, q, qd);
        let k1 = Vector3::from(self.gains.k1);
        let k2 = Vector3::from(self.gains.k2);
        let sig = s.map(|x| self.sig(x));
        let inner = d.mass * qdd_r + d.coriolis * qd_r + d.gravity - d.mass * k1.component_mul(&s) - d.mass * k2.component_mul(&sig);
        let u = self.b_pinv * inner;
        Signals { q_err: e, qd_err: ed, w: e - v, v, s, u }
    }
}

impl StanceControl<3, 3> for FiniteTime<'_> {
    fn input(&mut self, t: f64, q: &Vector3<f64>, qd: &Vector3<f64>) -> Vector3<f64> {
        self.signals(t, q, qd).u
    }
}
