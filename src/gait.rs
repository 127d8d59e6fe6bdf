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
//! Levenberg–Marquardt with a central-difference Jacobian.

use crate::hybrid::{Failure, Hybrid, NoRecord, Passive};
use crate::phase::{Event, ModelParams, Phase};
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
    /// Smallest ground normal force in the stance (at the integrator's steps), N.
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
    /// Solver iterations.
    pub iterations: usize,
}

/// Search settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SearchOptions {
    /// Target ‖P(x) − x‖.
    pub residual_tol: f64,
    /// Largest number of LM iterations.
    pub max_iterations: usize,
    /// Relative finite-difference step for Jacobians.
    pub fd_step: f64,
    /// Weight of the speed equation.
    pub speed_weight: f64,
}

impl Default for SearchOptions {
    /// Residual 1e-10, 60 iterations, FD step 1e-6 (central differences), speed weight 1.
    fn default() -> SearchOptions {
        SearchOptions {
            residual_tol: 1e-10,
            max_iterations: 60,
            fd_step: 1e-6,
            speed_weight: 1.0,
        }
    }
}

/// The Poincaré map of a running robot.
pub struct PoincareMap<
    'a,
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
    /// The simulator.
    pub robot: &'a Hybrid<M, S, F, TO, TD, NS, US, NF, UF, DS, DF>,
    free: Vec<usize>,
    fixed: [f64; NS],
    spring: Option<usize>,
}

impl<
        'a,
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
    > PoincareMap<'a, M, S, F, TO, TD, NS, US, NF, UF, DS, DF>
where
    M: ModelParams,
    S: Phase<NS, US, Model = M>,
    F: Phase<NF, UF, Model = M>,
    TO: Event<NS, NF, Model = M>,
    TD: Event<NF, NS, Model = M>,
{
    /// The map of `robot`, with the section fixed by its touchdown event.
    pub fn new(robot: &'a Hybrid<M, S, F, TO, TD, NS, US, NF, UF, DS, DF>) -> Self {
        let (is_fixed, fixed) = robot.section_fixed();
        let free = (0..2 * NS).filter(|&i| i >= NS || !is_fixed[i]).collect();
        let spring = S::COORDINATES.iter().position(|c| *c == "b");
        PoincareMap {
            robot,
            free,
            fixed,
            spring,
        }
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
                    S::COORDINATES[i].to_string()
                } else {
                    format!("{}_dot", S::COORDINATES[i - NS])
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

    /// `P(x)`: one passive step.
    pub fn apply(&self, x: &[f64]) -> Result<StepSummary, Failure> {
        let (q, qd) = self.state(x);
        let s = self
            .robot
            .step(q, qd, &mut Passive, 0.0, 0.0, &mut NoRecord)?;
        let duration = s.stance_duration + s.flight_duration;
        Ok(StepSummary {
            x_next: self.section(&s.next.0, &s.next.1),
            stance_duration: s.stance_duration,
            flight_duration: s.flight_duration,
            step_length: s.step_vector.x,
            speed: s.step_vector.x / duration,
            energy_start: s.energy[0],
            energy_end: s.energy[2],
            min_leg_length: self.spring.map_or(f64::NAN, |b| s.stance_min[b]),
            min_normal_force: s.min_normal_force,
            rhs_evals: s.stats.rhs_evals,
        })
    }

    /// `∂P/∂x` and `∂v/∂x` by central differences, with the step at `x`.
    pub fn jacobian(
        &self,
        x: &[f64],
        rel_step: f64,
    ) -> Result<(DMatrix<f64>, DVector<f64>, StepSummary), Failure> {
        let n = x.len();
        let center = self.apply(x)?;
        let mut jac = DMatrix::zeros(n, n);
        let mut dv = DVector::zeros(n);
        for j in 0..n {
            let h = rel_step * x[j].abs().max(1.0);
            let mut xp = x.to_vec();
            let mut xm = x.to_vec();
            xp[j] += h;
            xm[j] -= h;
            let (p, m) = (self.apply(&xp)?, self.apply(&xm)?);
            for i in 0..n {
                jac[(i, j)] = (p.x_next[i] - m.x_next[i]) / (2.0 * h);
            }
            dv[j] = (p.speed - m.speed) / (2.0 * h);
        }
        Ok((jac, dv, center))
    }

    /// Finds a fixed point with forward speed `speed`, starting from `guess`.
    pub fn find_gait(
        &self,
        speed: f64,
        guess: &[f64],
        opts: &SearchOptions,
    ) -> Result<Gait, GaitError> {
        let n = guess.len();
        let mut x = guess.to_vec();
        let fail = |x: &[f64], failure: Failure| GaitError::StepFailed {
            x: x.to_vec(),
            failure,
        };
        let residual_vec = |s: &StepSummary, x: &[f64]| -> DVector<f64> {
            let mut r = DVector::zeros(n + 1);
            for i in 0..n {
                r[i] = s.x_next[i] - x[i];
            }
            r[n] = opts.speed_weight * (s.speed - speed);
            r
        };
        let mut step = self.apply(&x).map_err(|f| fail(&x, f))?;
        let mut r = residual_vec(&step, &x);
        let mut lambda = 1e-3;
        let mut iterations = 0;
        while iterations < opts.max_iterations {
            let fixed_res = r.rows(0, n).norm();
            if fixed_res <= opts.residual_tol && r[n].abs() <= opts.residual_tol {
                break;
            }
            iterations += 1;
            let (jp, dv, _) = self.jacobian(&x, opts.fd_step).map_err(|f| fail(&x, f))?;
            let mut jac = DMatrix::zeros(n + 1, n);
            for i in 0..n {
                for j in 0..n {
                    jac[(i, j)] = jp[(i, j)] - if i == j { 1.0 } else { 0.0 };
                }
            }
            for j in 0..n {
                jac[(n, j)] = opts.speed_weight * dv[j];
            }
            let jtj = jac.transpose() * &jac;
            let jtr = jac.transpose() * &r;
            let mut improved = false;
            for _ in 0..12 {
                let mut a = jtj.clone();
                for i in 0..n {
                    a[(i, i)] += lambda * (jtj[(i, i)].max(1e-12));
                }
                let Some(dx) = a.lu().solve(&(-&jtr)) else {
                    lambda *= 10.0;
                    continue;
                };
                let xn: Vec<f64> = x.iter().zip(dx.iter()).map(|(a, b)| a + b).collect();
                if let Ok(sn) = self.apply(&xn) {
                    let rn = residual_vec(&sn, &xn);
                    if rn.norm() < r.norm() {
                        x = xn;
                        step = sn;
                        r = rn;
                        lambda = (lambda / 10.0).max(1e-12);
                        improved = true;
                        break;
                    }
                }
                lambda *= 10.0;
            }
            if !improved {
                break;
            }
        }
        let residual = r.rows(0, n).norm();
        if !(residual <= opts.residual_tol && r[n].abs() <= opts.residual_tol.max(1e-9)) {
            return Err(GaitError::NoConvergence {
                residual: r.norm(),
                iterations,
                x,
            });
        }
        let (jac, _, _) = self.jacobian(&x, opts.fd_step).map_err(|f| fail(&x, f))?;
        let eig = jac.complex_eigenvalues();
        let mut multipliers: Vec<(f64, f64)> = eig.iter().map(|c| (c.re, c.im)).collect();
        multipliers.sort_by(|a, b| (b.0.hypot(b.1)).total_cmp(&a.0.hypot(a.1)));
        let max_abs_multiplier = multipliers
            .iter()
            .map(|(re, im)| re.hypot(*im))
            .fold(0.0, f64::max);
        Ok(Gait {
            x,
            residual,
            step,
            multipliers,
            max_abs_multiplier,
            iterations,
        })
    }

    /// Continues the gait family from `start` towards speed `to`, in steps of at most `dv`
    /// (halved on failure, down to `dv / 64`), extrapolating each guess linearly from the
    /// last two gaits. Returns the gaits found, in order; the last one is as far as the
    /// family reaches towards `to`.
    pub fn continue_family(
        &self,
        start: &Gait,
        to: f64,
        dv: f64,
        opts: &SearchOptions,
        mut progress: impl FnMut(&Gait),
    ) -> Vec<Gait> {
        let dir = (to - start.step.speed).signum();
        let mut out: Vec<Gait> = vec![start.clone()];
        let mut h = dv.abs();
        let min_h = dv.abs() / 64.0;
        while (to - out.last().unwrap().step.speed) * dir > 1e-12 {
            let last = out.last().unwrap();
            let v0 = last.step.speed;
            let target = if (to - v0).abs() <= h {
                to
            } else {
                v0 + dir * h
            };
            let guess: Vec<f64> = if out.len() >= 2 {
                let prev = &out[out.len() - 2];
                let t = (target - v0) / (v0 - prev.step.speed);
                last.x
                    .iter()
                    .zip(&prev.x)
                    .map(|(a, b)| a + t * (a - b))
                    .collect()
            } else {
                last.x.clone()
            };
            match self
                .find_gait(target, &guess, opts)
                .or_else(|_| self.find_gait(target, &last.x, opts))
            {
                Ok(g) => {
                    progress(&g);
                    out.push(g);
                    h = (h * 1.5).min(dv.abs());
                }
                Err(_) => {
                    h /= 2.0;
                    if h < min_h {
                        break;
                    }
                }
            }
        }
        out
    }
}

/// The paper's biped's Poincaré map.
pub type BipedMap<'a> = PoincareMap<
    'a,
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

/// The speed of the default gait, m/s: inside the default robot's passive family
/// (2.64–4.81 m/s), with a real flight phase and the stance leg well away from collapse.
pub const DEFAULT_SPEED: f64 = 3.0;

/// Why no gait could be reported at a requested speed.
#[derive(Clone, Debug, PartialEq)]
pub struct NoGait {
    /// The requested speed.
    pub requested: f64,
    /// The speeds the family found covers, if a family was found at all.
    pub range: Option<(f64, f64)>,
    /// The gait nearest in speed.
    pub nearest: Option<Gait>,
}

impl std::fmt::Display for NoGait {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.range {
            Some((lo, hi)) => write!(
                f,
                "no passive gait at {:.3} m/s: the gait family found covers {lo:.3} to {hi:.3} m/s",
                self.requested
            ),
            None => write!(f, "no passive gait found near {:.3} m/s", self.requested),
        }
    }
}

/// Section states of symmetric guesses for the biped at a speed: touchdown angle
/// `q1 = π/2 + α`, legs symmetric (`q2 = −2α`), hip velocity `(speed, −w)`, swing rate `q̇2`,
/// over a grid of `α`, `w` and `q̇2`, sorted by how close `P(x)` comes to `x`.
pub fn biped_seeds(map: &BipedMap<'_>, speed: f64, leg_length: f64) -> Vec<(f64, Vec<f64>)> {
    let mut out = Vec::new();
    for ai in 0..12 {
        for wi in 0..10 {
            for qi in 0..12 {
                let alpha = 0.05 + 0.05 * ai as f64;
                let w = 0.2 * wi as f64;
                let q2d = -6.0 + qi as f64;
                let q1 = std::f64::consts::FRAC_PI_2 + alpha;
                // hip velocity = ḃ e(q1) + L q̇1 e⊥(q1)
                let (c, s) = (q1.cos(), q1.sin());
                let bd = speed * c - w * s;
                let lq = -speed * s - w * c;
                let x = vec![q1, -2.0 * alpha, lq / leg_length, q2d, bd];
                if let Ok(st) = map.apply(&x) {
                    let r = st
                        .x_next
                        .iter()
                        .zip(&x)
                        .map(|(a, b)| (a - b).powi(2))
                        .sum::<f64>()
                        .sqrt()
                        + (st.speed - speed).abs();
                    out.push((r, x));
                }
            }
        }
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out
}

/// Finds the biped's passive gait at `speed`: from seeds at that speed, else by
/// continuation of the family from the default speed's gait.
pub fn find_biped_gait(
    map: &BipedMap<'_>,
    speed: f64,
    leg_length: f64,
    opts: &SearchOptions,
) -> Result<Gait, NoGait> {
    for (_, x) in biped_seeds(map, speed, leg_length).into_iter().take(4) {
        if let Ok(g) = map.find_gait(speed, &x, opts) {
            return Ok(g);
        }
    }
    let mut seed = None;
    for (_, x) in biped_seeds(map, DEFAULT_SPEED, leg_length)
        .into_iter()
        .take(4)
    {
        if let Ok(g) = map.find_gait(DEFAULT_SPEED, &x, opts) {
            seed = Some(g);
            break;
        }
    }
    let Some(seed) = seed else {
        return Err(NoGait {
            requested: speed,
            range: None,
            nearest: None,
        });
    };
    let fam = map.continue_family(&seed, speed, 0.5, opts, |_| {});
    let last = fam.last().unwrap().clone();
    if (last.step.speed - speed).abs() < 1e-9 {
        return Ok(last);
    }
    // the family ends before the requested speed: map the other end too
    let other = map.continue_family(
        &seed,
        if speed > DEFAULT_SPEED { 0.0 } else { 100.0 },
        0.5,
        opts,
        |_| {},
    );
    let ends = [last.step.speed, other.last().unwrap().step.speed];
    let range = (ends[0].min(ends[1]), ends[0].max(ends[1]));
    Err(NoGait {
        requested: speed,
        range: Some(range),
        nearest: Some(last),
    })
}
