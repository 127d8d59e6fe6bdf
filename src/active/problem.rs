//! The optimal periodic gait as a nonlinear program over `z = [x; c; f]` (section state,
//! stance coefficients, flight inputs), in scaled variables (inputs over their scale):
//!
//! - cost ([`Cost`]) either the effort `∫ Σᵢ (uᵢ/sᵢ)² dt` over the step (stance and flight),
//!   `sᵢ` the input's scale ([`input_scales`]), or the mechanical cost of transport
//!   `∫ Σᵢ |uᵢ (Bᵀq̇)ᵢ| dt / (m g L)` (smoothed: [`WorkQuadrature`]);
//! - equalities: periodicity `P(x, c, f) − x = 0` and the speed `L / (T_s + T_f) − V = 0`;
//! - at each stance mark: `N ≥ N_min`, `|F_t| ≤ μ N`, `|τ_ankle| ≤ (L_foot/2) N` (the ZMP on
//!   the foot, eq. 25) and the spring coordinate `≥ b_min`, each over its scale (the weight,
//!   the weight times the half foot, 1);
//! - the touchdown guard's crossing speed `≥ v_min` (a touchdown that grazes the ground is
//!   lost to the smallest disturbance, and the step's derivatives end there);
//! - bounds `|c|, |f| ≤` the actuator limits.

use crate::active::schedule::Schedule;
use crate::active::sqp::{Point, Problem};
use crate::active::step::{ActiveMap, Evaluation, Quantity, WorkQuadrature};
use crate::sim::hybrid::Failure;
use nalgebra::{DMatrix, DVector};

/// The limits the gait must respect (from the model file's `[robot.limits]` and actuator
/// limits, which [`Limits::of`] reads).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Limits {
    /// Friction coefficient μ.
    pub friction: f64,
    /// Smallest normal force, N.
    pub min_normal: f64,
    /// Smallest spring coordinate (when the robot has one).
    pub min_spring: f64,
    /// Half the foot's length, m (`None`: no ZMP constraint; it asks N ≥ 0 too).
    pub half_foot: Option<f64>,
    /// Smallest crossing speed of the touchdown guard (guard units per second; m/s for a
    /// foot's height): a touchdown slower than this grazes the ground.
    pub min_touchdown_speed: f64,
    /// Largest |u| of each stance input.
    pub stance: Vec<f64>,
    /// Largest |u| of each flight input.
    pub flight: Vec<f64>,
}

impl Limits {
    /// The robot's declared limits; `min_normal_fraction` overrides the model file's.
    pub fn of(map: &dyn ActiveMap, min_normal_fraction: Option<f64>) -> Limits {
        let roles = map.section().roles();
        let fraction = min_normal_fraction.unwrap_or(roles.min_normal_fraction);
        Limits {
            friction: roles.friction,
            min_normal: fraction * map.section().weight(),
            min_spring: roles.min_spring,
            half_foot: roles.ankle_torque.and(map.foot_length()).map(|l| 0.5 * l),
            min_touchdown_speed: DEFAULT_MIN_TOUCHDOWN_SPEED,
            stance: roles.stance_limits.to_vec(),
            flight: roles.flight_limits.to_vec(),
        }
    }
}

/// The touchdown guard's smallest crossing speed unless the caller sets another (guard units
/// per second: 0.1 m/s for a foot's height, so that a 1 mm error in the ground's height moves
/// the touchdown by at most 10 ms).
pub const DEFAULT_MIN_TOUCHDOWN_SPEED: f64 = 0.1;

/// What the program minimizes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Cost {
    /// `∫ Σᵢ (uᵢ/sᵢ)² dt` over the step, s.
    #[default]
    Effort,
    /// The mechanical cost of transport: the actuators' absolute work over the step
    /// `∫ Σᵢ |uᵢ (Bᵀq̇)ᵢ| dt` per weight and step length, `/(m g L)` (dimensionless), with
    /// `|p|` smoothed as [`WorkQuadrature`] says, `ε` = [`TRANSPORT_SMOOTHING`] × m g × 1 m/s.
    Transport,
}

impl Cost {
    /// Its name on the command line and in JSON.
    pub fn name(self) -> &'static str {
        match self {
            Cost::Effort => "effort",
            Cost::Transport => "transport",
        }
    }
}

/// The smoothing power of the cost of transport's `|p| ≈ √(p² + ε²) − ε`, as a fraction of
/// the weight times 1 m/s (on the paper's robot ε ≈ 0.2 W, against actuator powers of tens to
/// hundreds of W). The smoothed work is below the true one by less than `ε` per actuator and
/// second: less than 1e-3 × (inputs) / V of the cost of transport at speed V (m/s). Smaller
/// values sharpen the curvature `1/ε` where a power changes sign, which the quadrature's nodes
/// and the SQP's quasi-Newton model resolve worse.
pub const TRANSPORT_SMOOTHING: f64 = 1e-3;

/// Pieces of the stance (and of an active flight) in the cost of transport's quadrature: three
/// Gauss–Legendre nodes each ([`WorkQuadrature::gauss`]).
pub const TRANSPORT_PIECES: usize = 16;

/// Each input's scale: its limit, or where it has none the robot's weight (for a force, N)
/// or the weight times 1 m (for a torque, N m).
pub fn input_scales(limits: &[f64], weight: f64) -> Vec<f64> {
    limits
        .iter()
        .map(|l| if l.is_finite() { *l } else { weight })
        .collect()
}

/// The program at one speed.
pub struct GaitProblem<'a> {
    /// The robot.
    pub map: &'a dyn ActiveMap,
    /// The target speed, m/s.
    pub speed: f64,
    /// The schedule's grid (its coefficients are overwritten from `z`).
    pub grid: Schedule,
    /// Flight inputs held at zero.
    pub passive_flight: bool,
    /// Stance fractions where the path constraints are imposed.
    pub marks: Vec<f64>,
    /// The limits.
    pub limits: Limits,
    /// Stance input scales.
    pub stance_scale: Vec<f64>,
    /// Flight input scales.
    pub flight_scale: Vec<f64>,
    /// What is minimized.
    pub cost: Cost,
    /// Evaluations so far.
    pub evaluations: usize,
}

impl GaitProblem<'_> {
    /// Section dimension.
    pub fn dim_x(&self) -> usize {
        self.map.section().dim()
    }

    /// Number of decision variables.
    pub fn dim(&self) -> usize {
        self.dim_x()
            + self.grid.stance.len()
            + if self.passive_flight {
                0
            } else {
                self.grid.flight.len()
            }
    }

    /// The scaled vector of a section state and a schedule.
    pub fn pack(&self, x: &[f64], s: &Schedule) -> Vec<f64> {
        let m = s.stance_inputs;
        let mut z = x.to_vec();
        z.extend(
            s.stance
                .iter()
                .enumerate()
                .map(|(j, c)| c / self.stance_scale[j % m]),
        );
        if !self.passive_flight {
            z.extend(
                s.flight
                    .iter()
                    .zip(&self.flight_scale)
                    .map(|(f, sc)| f / sc),
            );
        }
        z
    }

    /// The section state and schedule of a scaled vector.
    pub fn unpack(&self, z: &[f64]) -> (Vec<f64>, Schedule) {
        let d = self.dim_x();
        let m = self.grid.stance_inputs;
        let nc = self.grid.stance.len();
        let mut s = self.grid.clone();
        for j in 0..nc {
            s.stance[j] = z[d + j] * self.stance_scale[j % m];
        }
        if self.passive_flight {
            s.flight.iter_mut().for_each(|f| *f = 0.0);
        } else {
            for (i, f) in s.flight.iter_mut().enumerate() {
                *f = z[d + nc + i] * self.flight_scale[i];
            }
        }
        (z[..d].to_vec(), s)
    }

    /// The chain factor of each variable: `∂(unscaled)/∂(scaled)`.
    fn variable_scale(&self) -> Vec<f64> {
        let m = self.grid.stance_inputs;
        let mut v = vec![1.0; self.dim_x()];
        v.extend((0..self.grid.stance.len()).map(|j| self.stance_scale[j % m]));
        if !self.passive_flight {
            v.extend(self.flight_scale.iter().copied());
        }
        v
    }

    /// The quadrature of the actuators' work, for the cost of transport.
    pub fn work_quadrature(&self) -> Option<WorkQuadrature> {
        (self.cost == Cost::Transport).then(|| {
            WorkQuadrature::gauss(
                TRANSPORT_SMOOTHING * self.map.section().weight(),
                TRANSPORT_PIECES,
                if self.passive_flight {
                    0
                } else {
                    TRANSPORT_PIECES
                },
            )
        })
    }

    /// The cost and its gradient (in unscaled variables) of an evaluation.
    fn cost(&self, s: &Schedule, e: &Evaluation) -> (f64, Vec<f64>) {
        match (self.cost, &e.work) {
            (Cost::Transport, Some(w)) => {
                // W / (m g L): δ = (δW − CoT m g δL) / (m g L)
                let mg = self.map.section().weight();
                let l = e.step_length.value;
                let cot = w.value / (mg * l);
                let grad = w
                    .gradient
                    .iter()
                    .zip(&e.step_length.gradient)
                    .map(|(dw, dl)| (dw - cot * mg * dl) / (mg * l))
                    .collect();
                (cot, grad)
            }
            _ => self.effort(s, e),
        }
    }

    /// The effort and its gradient (in unscaled variables) of an evaluation.
    fn effort(&self, s: &Schedule, e: &Evaluation) -> (f64, Vec<f64>) {
        let n = self.dim();
        let d = self.dim_x();
        let w: Vec<f64> = self.stance_scale.iter().map(|v| 1.0 / (v * v)).collect();
        let mut gc = vec![0.0; s.stance.len()];
        let (stance, rate) = s.stance_effort(&w, e.stance_duration.value, &mut gc);
        let mut grad = vec![0.0; n];
        for (k, g) in grad.iter_mut().enumerate() {
            *g += rate * e.stance_duration.gradient[k];
        }
        for (j, g) in gc.iter().enumerate() {
            grad[d + j] += g;
        }
        let wf: Vec<f64> = self.flight_scale.iter().map(|v| 1.0 / (v * v)).collect();
        let power: f64 = s.flight.iter().zip(&wf).map(|(f, w)| w * f * f).sum();
        let tf = e.flight_duration.value;
        for (k, g) in grad.iter_mut().enumerate() {
            *g += power * e.flight_duration.gradient[k];
        }
        if !self.passive_flight {
            let off = d + s.stance.len();
            for (i, (f, w)) in s.flight.iter().zip(&wf).enumerate() {
                grad[off + i] += 2.0 * w * f * tf;
            }
        }
        (stance + power * tf, grad)
    }

    /// Rows `g ≤ 0` of one quantity: `sign · q − bound`, over `scale`.
    fn push_row(
        rows: &mut Vec<(f64, Vec<f64>)>,
        q: &Quantity,
        other: Option<(&Quantity, f64)>,
        sign: f64,
        bound: f64,
        scale: f64,
    ) {
        let mut value = sign * q.value - bound;
        let mut grad: Vec<f64> = q.gradient.iter().map(|g| sign * g).collect();
        if let Some((o, factor)) = other {
            value -= factor * o.value;
            for (g, og) in grad.iter_mut().zip(&o.gradient) {
                *g -= factor * og;
            }
        }
        rows.push((value / scale, grad.into_iter().map(|g| g / scale).collect()));
    }

    /// The path-constraint rows of the marks (unscaled variables).
    fn path_rows(&self, e: &Evaluation) -> Vec<(f64, Vec<f64>)> {
        let l = &self.limits;
        let weight = self.map.section().weight();
        let mut rows = Vec::new();
        for m in &e.marks {
            if m.at_spring_minimum {
                if let Some(b) = &m.spring {
                    Self::push_row(&mut rows, b, None, -1.0, -l.min_spring, 1.0);
                }
                continue;
            }
            // N_min − N ≤ 0
            Self::push_row(&mut rows, &m.normal, None, -1.0, -l.min_normal, weight);
            if l.friction.is_finite() {
                // ±F_t − μ N ≤ 0
                for sign in [1.0, -1.0] {
                    Self::push_row(
                        &mut rows,
                        &m.tangential,
                        Some((&m.normal, l.friction)),
                        sign,
                        0.0,
                        weight,
                    );
                }
            }
            if let Some(h) = l.half_foot {
                // ±τ − (L/2) N ≤ 0
                for sign in [1.0, -1.0] {
                    Self::push_row(
                        &mut rows,
                        &m.ankle,
                        Some((&m.normal, h)),
                        sign,
                        0.0,
                        weight * h,
                    );
                }
            }
            if let Some(b) = &m.spring {
                Self::push_row(&mut rows, b, None, -1.0, -l.min_spring, 1.0);
            }
        }
        // v_min − (the touchdown's crossing speed) ≤ 0
        Self::push_row(
            &mut rows,
            &e.touchdown_speed,
            None,
            -1.0,
            -l.min_touchdown_speed,
            1.0,
        );
        rows
    }
}

impl Problem for GaitProblem<'_> {
    type Error = Failure;

    fn evaluate(&mut self, z: &[f64]) -> Result<Point, Failure> {
        self.evaluations += 1;
        let (x, s) = self.unpack(z);
        let work = self.work_quadrature();
        let e = self
            .map
            .evaluate(&x, &s, self.passive_flight, &self.marks, work.as_ref())?;
        let n = self.dim();
        let d = self.dim_x();
        let chain = self.variable_scale();
        let scaled = |g: &[f64]| DVector::from_fn(n, |k, _| g[k] * chain[k]);
        let (f, grad) = self.cost(&s, &e);
        // equalities: periodicity, then the speed
        let mut eq = DVector::zeros(d + 1);
        let mut eq_jac = DMatrix::zeros(d + 1, n);
        for r in 0..d {
            eq[r] = e.x_next[r] - x[r];
            for k in 0..n {
                eq_jac[(r, k)] = e.d_x_next[(r, k)] * chain[k] - if k == r { 1.0 } else { 0.0 };
            }
        }
        let duration = e.stance_duration.value + e.flight_duration.value;
        let v = e.step_length.value / duration;
        eq[d] = v - self.speed;
        for k in 0..n {
            let dd = e.stance_duration.gradient[k] + e.flight_duration.gradient[k];
            eq_jac[(d, k)] = (e.step_length.gradient[k] - v * dd) / duration * chain[k];
        }
        // inequalities: the path rows, then the bounds |z| ≤ limit / scale
        let path = self.path_rows(&e);
        let m = self.grid.stance_inputs;
        let mut bounds: Vec<(usize, f64)> = Vec::new();
        for j in 0..s.stance.len() {
            let l = self.limits.stance[j % m];
            if l.is_finite() {
                bounds.push((d + j, l / self.stance_scale[j % m]));
            }
        }
        if !self.passive_flight {
            for (i, l) in self.limits.flight.iter().enumerate() {
                if l.is_finite() {
                    bounds.push((d + s.stance.len() + i, l / self.flight_scale[i]));
                }
            }
        }
        let rows = path.len() + 2 * bounds.len();
        let mut ineq = DVector::zeros(rows);
        let mut ineq_jac = DMatrix::zeros(rows, n);
        for (r, (value, g)) in path.iter().enumerate() {
            ineq[r] = *value;
            for k in 0..n {
                ineq_jac[(r, k)] = g[k] * chain[k];
            }
        }
        for (b, &(k, bound)) in bounds.iter().enumerate() {
            let r = path.len() + 2 * b;
            ineq[r] = z[k] - bound;
            ineq_jac[(r, k)] = 1.0;
            ineq[r + 1] = -z[k] - bound;
            ineq_jac[(r + 1, k)] = -1.0;
        }
        let point = Point {
            f,
            grad: scaled(&grad),
            eq,
            eq_jac,
            ineq,
            ineq_jac,
        };
        let finite = point.f.is_finite()
            && point
                .grad
                .iter()
                .chain(point.eq.iter())
                .chain(point.ineq.iter())
                .all(|v| v.is_finite())
            && point
                .eq_jac
                .iter()
                .chain(point.ineq_jac.iter())
                .all(|v| v.is_finite());
        if !finite {
            return Err(Failure::NotDifferentiable {
                t: 0.0,
                reason: "the gait problem's values or derivatives are not finite".into(),
                state: x,
            });
        }
        Ok(point)
    }
}
