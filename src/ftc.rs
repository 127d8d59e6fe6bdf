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
//! (ε = 1e-2 by default, a boundary layer as usual in sliding-mode control: with ε = 1e-9 a
//! 10-step run takes ~50 s instead of ~0.1 s, for the same results to 1e-10 with an exact model)
//! so the closed loop stays Lipschitz and not too stiff for the adaptive integrator.

use crate::hybrid::StanceControl;
use crate::integrate::{integrate, DenseStep, Stats, Stop, Tolerances};
use crate::models::telescopic_biped::{stance, Model};
use nalgebra::{Matrix3, SVector, Vector3};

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
    let qdd = d
        .acceleration(&qd, &Vector3::zeros())
        .unwrap_or(Vector3::from_element(f64::NAN));
    let mut out = SVector::<f64, 6>::zeros();
    out.fixed_rows_mut::<3>(0).copy_from(&qd);
    out.fixed_rows_mut::<3>(3).copy_from(&qdd);
    out
}

impl Reference {
    /// The passive stance from `(q0, q̇0)` under `model`, integrated over `horizon` seconds
    /// (no takeoff event: the passive dynamics continue past `b = b0`).
    pub fn passive(
        model: &Model,
        q0: Vector3<f64>,
        qd0: Vector3<f64>,
        stance_duration: f64,
        horizon: f64,
        tol: &Tolerances,
    ) -> Result<Reference, String> {
        let mut y0 = SVector::<f64, 6>::zeros();
        y0.fixed_rows_mut::<3>(0).copy_from(&q0);
        y0.fixed_rows_mut::<3>(3).copy_from(&qd0);
        let mut steps = Vec::new();
        let mut stats = Stats::default();
        let stop = integrate(
            |_t, y| passive_rhs(model, y),
            0.0,
            y0,
            horizon,
            &[],
            tol,
            |d| steps.push(d.clone()),
            &mut stats,
        )
        .map_err(|e| format!("the reference trajectory could not be integrated: {e:?}"))?;
        let horizon = match stop {
            Stop::End { t, .. } | Stop::Event { t, .. } => t,
        };
        Ok(Reference {
            steps,
            model: model.clone(),
            stance_duration,
            horizon,
        })
    }

    fn state(&self, t: f64) -> SVector<f64, 6> {
        let t = t.clamp(0.0, self.horizon);
        let i = self
            .steps
            .partition_point(|d| d.t1() < t)
            .min(self.steps.len() - 1);
        self.steps[i].at(t)
    }

    /// `(q_d, q̇_d, q̈_d)` at time `t` from the stance start; q̈_d from the generated dynamics.
    pub fn at(&self, t: f64) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        let y = self.state(t);
        let f = passive_rhs(&self.model, &y);
        (
            y.fixed_rows::<3>(0).into_owned(),
            y.fixed_rows::<3>(3).into_owned(),
            f.fixed_rows::<3>(3).into_owned(),
        )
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
        Gains {
            k1: [190.0, 150.0, 90.0],
            k2: [40.0, 150.0, 210.0],
            a_diag: [10.0; 3],
            gamma: 0.5,
            t_cs_fraction: 0.3,
            cubic: Cubic::Paper,
            sig_epsilon: 1e-2,
        }
    }
}

impl Gains {
    /// Checks the settings; the message says what is wrong.
    pub fn validate(&self, stance_duration: f64) -> Result<(), String> {
        if !(self.gamma > 0.0 && self.gamma < 1.0) {
            return Err(format!("gamma must lie in (0, 1), got {}", self.gamma));
        }
        if self
            .k1
            .iter()
            .chain(&self.k2)
            .any(|k| !(k.is_finite() && *k > 0.0))
        {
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
    pub fn start(
        reference: &'a Reference,
        model: &'a Model,
        gains: &Gains,
        q0: &Vector3<f64>,
        qd0: &Vector3<f64>,
    ) -> FiniteTime<'a> {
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
        FiniteTime {
            reference,
            model,
            gains: gains.clone(),
            t_cs,
            p: [e0, p1, p2, p3],
            b_pinv,
        }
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
        (
            p0 + p1 * t + p2 * t * t + p3 * t * t * t,
            p1 + p2 * (2.0 * t) + p3 * (3.0 * t * t),
            p2 * 2.0 + p3 * (6.0 * t),
        )
    }

    fn sig(&self, s: f64) -> f64 {
        let (g, eps) = (self.gains.gamma, self.gains.sig_epsilon);
        if s.abs() < eps {
            s * eps.powf(g - 1.0)
        } else if g == 0.5 {
            s.abs().sqrt() * s.signum()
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
        let inner = d.mass * qdd_r + d.coriolis * qd_r + d.gravity
            - d.mass * k1.component_mul(&s)
            - d.mass * k2.component_mul(&sig);
        let u = self.b_pinv * inner;
        Signals {
            q_err: e,
            qd_err: ed,
            w: e - v,
            v,
            s,
            u,
        }
    }
}

impl StanceControl<3, 3> for FiniteTime<'_> {
    fn input(&mut self, t: f64, q: &Vector3<f64>, qd: &Vector3<f64>) -> Vector3<f64> {
        self.signals(t, q, qd).u
    }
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
    /// Smallest ZMP position relative to the ankle (over the samples with N above the threshold), m.
    pub zmp_min: f64,
    /// Largest ZMP position, m.
    pub zmp_max: f64,
    /// Required foot length, zmp_max − zmp_min (eq. 25), m.
    pub foot_length: f64,
    /// Fraction of the stance excluded by the normal-force threshold.
    pub zmp_excluded_fraction: f64,
    /// N ≥ −(tolerance) at every sample (see [`ZmpSettings::contact_tolerance_fraction`]).
    pub contact_feasible: bool,
    /// Smallest normal force over the whole stance, N.
    pub min_normal_force: f64,
    /// Largest |F_t| / N over the samples with N above the threshold.
    pub max_friction_coefficient: f64,
    /// Peak |τ1|, N m.
    pub max_abs_tau1: f64,
    /// Peak |τ2|, N m.
    pub max_abs_tau2: f64,
    /// Peak |F1|, N.
    pub max_abs_f1: f64,
    /// Stance duration, s.
    pub stance_duration: f64,
    /// ‖x_k − x*‖ at the next section.
    pub touchdown_error_norm: f64,
}

/// One sample of a controlled stance (the data of the paper's Figs. 3–14).
#[derive(Clone, Debug, PartialEq)]
pub struct StanceSample {
    /// Step number.
    pub step: usize,
    /// Time from the stance start, s.
    pub t: f64,
    /// q̃.
    pub q_err: Vector3<f64>,
    /// q̃̇.
    pub qd_err: Vector3<f64>,
    /// u = [τ1, τ2, F1].
    pub u: Vector3<f64>,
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
    /// Uniform samples per stance (default 1000), besides the integrator's own steps.
    pub samples: usize,
    /// The contact counts as feasible while N ≥ −this fraction of the weight (default 0.01):
    /// N is exactly zero at touchdown and takeoff, and the stance thigh's mass makes it dip
    /// slightly below zero there even in the passive gait (about −0.5 N of 196 N).
    pub contact_tolerance_fraction: f64,
}

impl Default for ZmpSettings {
    fn default() -> ZmpSettings {
        ZmpSettings {
            min_normal_fraction: 0.05,
            samples: 1000,
            contact_tolerance_fraction: 0.01,
        }
    }
}

struct StanceSteps {
    steps: Vec<DenseStep<3, 2>>,
}

impl crate::hybrid::Recorder<3, 4> for StanceSteps {
    fn stance(&mut self, s: &crate::hybrid::Sample<'_, 3>) {
        self.steps.push(s.dense.clone());
    }
}

/// A horizontal force pulse on the hip during one stance.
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

/// A change of the hip's horizontal velocity at the touchdown that starts a stance.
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

struct Pushed<'a, 'r> {
    inner: FiniteTime<'r>,
    plant: &'a Model,
    push: Option<Push>,
}

fn hip_force(plant: &Model, push: &Option<Push>, t: f64, q: &Vector3<f64>) -> Vector3<f64> {
    match push {
        Some(p) if t >= p.start && t < p.start + p.duration => {
            let hip =
                <crate::models::telescopic_biped::Robot as crate::robot::Robot<3, 3, 4, 1>>::ROLES
                    .fall_point;
            let k = stance::point(plant, q, &Vector3::zeros(), hip).expect("hip kinematics");
            k.jacobian.transpose() * nalgebra::Vector2::new(p.force, 0.0)
        }
        _ => Vector3::zeros(),
    }
}

impl StanceControl<3, 3> for Pushed<'_, '_> {
    fn input(&mut self, t: f64, q: &Vector3<f64>, qd: &Vector3<f64>) -> Vector3<f64> {
        self.inner.input(t, q, qd)
    }
    fn external(&mut self, t: f64, q: &Vector3<f64>, _qd: &Vector3<f64>) -> Vector3<f64> {
        hip_force(self.plant, &self.push, t, q)
    }
}

fn ext_force(push: &Option<Push>, t: f64) -> f64 {
    match push {
        Some(p) if t >= p.start && t < p.start + p.duration => p.force,
        _ => 0.0,
    }
}

fn kick(plant: &Model, q: &Vector3<f64>, qd: &Vector3<f64>, dv: f64) -> Vector3<f64> {
    let hip = <crate::models::telescopic_biped::Robot as crate::robot::Robot<3, 3, 4, 1>>::ROLES
        .fall_point;
    let k = stance::point(plant, q, qd, hip).expect("hip kinematics");
    let j = k.jacobian;
    // minimum-norm Δq̇ with J Δq̇ = (dv, 0)
    let jjt = j * j.transpose();
    let y = jjt
        .try_inverse()
        .map(|inv| inv * nalgebra::Vector2::new(dv, 0.0))
        .unwrap_or_default();
    qd + j.transpose() * y
}

/// A controlled run: per-stance reports, samples, and the failure if any.
#[derive(Clone, Debug, PartialEq)]
pub struct ControlledRun {
    /// One report per completed step.
    pub steps: Vec<StanceReport>,
    /// Stance samples of every step.
    pub samples: Vec<StanceSample>,
    /// What ended the run early.
    pub failure: Option<crate::hybrid::Failure>,
    /// ‖x_0 − x*‖.
    pub start_error_norm: f64,
}

/// Runs `steps` steps of the finite-time controller on `plant` from section state `x0`.
///
/// The controller uses `ctrl_model` (its belief) and the reference of the gait `x_star`;
/// the plant's contact check should be off: feasibility is reported per stance instead.
pub fn run_controlled(
    map: &crate::gait::BipedMap<'_>,
    ctrl_model: &Model,
    reference: &Reference,
    gains: &Gains,
    zmp: &ZmpSettings,
    disturbance: &Disturbance,
    x0: &[f64],
    x_star: &[f64],
    steps: usize,
) -> ControlledRun {
    let plant = map.robot;
    let weight = plant.total_mass() * plant.gravity();
    let dist = crate::simulate::dist;
    let (mut q, mut qd) = map.state(x0);
    let mut out = ControlledRun {
        steps: Vec::new(),
        samples: Vec::new(),
        failure: None,
        start_error_norm: dist(x0, x_star),
    };
    let (mut origin, mut t0) = (0.0, 0.0);
    for k in 1..=steps {
        if let Some(kk) = disturbance.kick.filter(|kk| kk.step == k) {
            qd = kick(&plant.model, &q, &qd, kk.dv);
        }
        let push = disturbance.push.filter(|p| p.step == k);
        let mut ctrl = Pushed {
            inner: FiniteTime::start(reference, ctrl_model, gains, &q, &qd),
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
        // sample the stance: uniform points plus the integrator's steps, up to takeoff
        let ctrl = FiniteTime::start(reference, ctrl_model, gains, &q, &qd);
        let t_end = s.stance_duration;
        let mut times: Vec<f64> = (0..=zmp.samples)
            .map(|i| t_end * i as f64 / zmp.samples as f64)
            .collect();
        times.extend(rec.steps.iter().map(|d| d.t1()).filter(|t| *t < t_end));
        times.sort_by(f64::total_cmp);
        let state_at = |t: f64| -> crate::integrate::State<3, 2> {
            let i = rec
                .steps
                .partition_point(|d| d.t1() < t)
                .min(rec.steps.len() - 1);
            rec.steps[i].at(t)
        };
        let mut rep = StanceReport {
            step: k,
            converged: false,
            position_error_at_t_cs: f64::NAN,
            position_error_at_takeoff: 0.0,
            velocity_error_at_takeoff: 0.0,
            zmp_min: f64::INFINITY,
            zmp_max: f64::NEG_INFINITY,
            foot_length: 0.0,
            zmp_excluded_fraction: 0.0,
            contact_feasible: true,
            min_normal_force: f64::INFINITY,
            max_friction_coefficient: 0.0,
            max_abs_tau1: 0.0,
            max_abs_tau2: 0.0,
            max_abs_f1: 0.0,
            stance_duration: t_end,
            touchdown_error_norm: f64::NAN,
        };
        let mut excluded = 0usize;
        for &t in &times {
            let y = if t >= t_end {
                crate::hybrid::join(&s.takeoff_stance.0, &s.takeoff_stance.1)
            } else {
                state_at(t)
            };
            let (qs, qds) = crate::hybrid::split(&y);
            let sig = ctrl.signals(t, &qs, &qds);
            let ext = hip_force(&plant.model, &push, t, &qs);
            let qdd = plant
                .stance_acceleration_with(&qs, &qds, &sig.u, &ext)
                .unwrap_or(Vector3::from_element(f64::NAN));
            let (n, mut ft) = ground_reaction(plant, &qs, &qds, &qdd);
            ft -= ext_force(&push, t);
            rep.min_normal_force = rep.min_normal_force.min(n);
            if n < -zmp.contact_tolerance_fraction * weight {
                rep.contact_feasible = false;
            }
            rep.max_abs_tau1 = rep.max_abs_tau1.max(sig.u[0].abs());
            rep.max_abs_tau2 = rep.max_abs_tau2.max(sig.u[1].abs());
            rep.max_abs_f1 = rep.max_abs_f1.max(sig.u[2].abs());
            // ZMP relative to the ankle: the massless foot balances x_zmp·N = τ1
            let zmp_x = if n >= zmp.min_normal_fraction * weight {
                let z = sig.u[0] / n;
                rep.zmp_min = rep.zmp_min.min(z);
                rep.zmp_max = rep.zmp_max.max(z);
                rep.max_friction_coefficient = rep.max_friction_coefficient.max(ft.abs() / n);
                z
            } else {
                excluded += 1;
                f64::NAN
            };
            out.samples.push(StanceSample {
                step: k,
                t,
                q_err: sig.q_err,
                qd_err: sig.qd_err,
                u: sig.u,
                normal: n,
                tangential: ft,
                zmp: zmp_x,
            });
        }
        rep.zmp_excluded_fraction = excluded as f64 / times.len() as f64;
        rep.foot_length = if rep.zmp_max >= rep.zmp_min {
            rep.zmp_max - rep.zmp_min
        } else {
            0.0
        };
        let t_cs = ctrl.t_cs().min(t_end);
        let y_cs = state_at(t_cs);
        let (q_cs, qd_cs) = crate::hybrid::split(&y_cs);
        let sig_cs = ctrl.signals(t_cs, &q_cs, &qd_cs);
        rep.position_error_at_t_cs = sig_cs.q_err.norm();
        rep.converged = sig_cs.q_err.norm() <= 1e-6 && sig_cs.qd_err.norm() <= 1e-4;
        let sig_to = ctrl.signals(t_end, &s.takeoff_stance.0, &s.takeoff_stance.1);
        rep.position_error_at_takeoff = sig_to.q_err.norm();
        rep.velocity_error_at_takeoff = sig_to.qd_err.norm();
        let x_next = map.section(&s.next.0, &s.next.1);
        rep.touchdown_error_norm = dist(&x_next, x_star);
        out.steps.push(rep);
        t0 += s.stance_duration + s.flight_duration;
        origin += s.step_vector.x;
        (q, qd) = s.next;
    }
    out
}

/// Ground reaction (normal, tangential) from the CoM acceleration: `m (ÿ_cm + g)`, `m ẍ_cm`.
pub fn ground_reaction(
    plant: &crate::hybrid::Biped,
    q: &Vector3<f64>,
    qd: &Vector3<f64>,
    qdd: &Vector3<f64>,
) -> (f64, f64) {
    let com =
        <crate::models::telescopic_biped::Robot as crate::robot::Robot<3, 3, 4, 1>>::ROLES.com;
    let k = stance::point(&plant.model, q, qd, com).expect("com kinematics");
    let acc = k.jacobian * qdd + k.jdot_qd;
    (
        plant.total_mass() * (acc.y + plant.gravity()),
        plant.total_mass() * acc.x,
    )
}
