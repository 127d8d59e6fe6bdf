//! `stride optimize`: the optimal active gait at a speed, its checks, and the family of
//! optimal gaits from a passive gait to the target speed.
//!
//! One solve ([`solve_at`]) runs the SQP of [`crate::active::sqp`] on the program of
//! [`crate::active::problem`] from a start, then re-simulates the step with the ordinary
//! simulator at [`ActiveOptions::check_samples`] instants per phase. Where a path constraint
//! fails between the marks, the instants where the violation peaks (each local maximum beyond
//! the tolerance) become marks and the program is solved again (at most
//! [`ActiveOptions::refinements`] times). The family ([`continue_to`]) steps the
//! speed from the start's towards the target, each solve warm-started from the last (its
//! schedule regridded to the new stance), halving the step where a solve fails.

use crate::active::problem::{input_scales, Cost, GaitProblem, Limits};
use crate::active::schedule::Schedule;
use crate::active::sqp::{solve, Kkt, SqpError, SqpOptions};
use crate::active::step::{ActiveMap, Check};
use crate::sim::hybrid::Failure;
use nalgebra::DMatrix;
use std::time::Instant;

/// What the optimizer runs.
#[derive(Clone, Debug, PartialEq)]
pub struct ActiveOptions {
    /// Nodes per stance input.
    pub nodes: usize,
    /// Stance marks where the path constraints are imposed (equally spaced, ends included).
    pub marks: usize,
    /// Flight inputs held at zero (the paper's premise).
    pub passive_flight: bool,
    /// Overrides the model file's smallest normal force (fraction of the weight).
    pub min_normal_fraction: Option<f64>,
    /// Overrides the model file's friction coefficient (`f64::INFINITY`: no friction limit).
    pub friction: Option<f64>,
    /// Overrides the model file's smallest spring coordinate.
    pub min_spring: Option<f64>,
    /// Overrides the touchdown guard's smallest crossing speed
    /// ([`crate::active::problem::DEFAULT_MIN_TOUCHDOWN_SPEED`]).
    pub min_touchdown_speed: Option<f64>,
    /// Whether the ZMP must stay on the foot (true by default, where the robot has a flat
    /// foot; it implies N ≥ 0).
    pub zmp: bool,
    /// The SQP's settings.
    pub sqp: SqpOptions,
    /// Re-simulated samples per phase in the check.
    pub check_samples: usize,
    /// Re-solves with marks added where the check finds a violation.
    pub refinements: usize,
    /// A constraint counts as violated in the check beyond this (relative to its scale).
    pub check_tolerance: f64,
    /// First speed step of the continuation, m/s.
    pub speed_step: f64,
    /// Bound on the continuation's solves.
    pub max_solves: usize,
    /// SQP iterations of each relaxed stage of [`solve_staged`].
    pub stage_iterations: usize,
    /// What each solve minimizes.
    pub cost: Cost,
}

impl Default for ActiveOptions {
    /// 9 nodes, 21 marks, passive flight, the model file's limits, 1000 check samples,
    /// 3 refinements at 1e-6, speed steps from 0.5 m/s, at most 60 solves, 400 SQP
    /// iterations per relaxed stage, least effort.
    fn default() -> Self {
        ActiveOptions {
            nodes: 9,
            marks: 21,
            passive_flight: true,
            min_normal_fraction: None,
            friction: None,
            min_spring: None,
            min_touchdown_speed: None,
            zmp: true,
            sqp: SqpOptions::default(),
            check_samples: 1000,
            refinements: 3,
            check_tolerance: 1e-6,
            speed_step: 0.5,
            max_solves: 60,
            stage_iterations: 400,
            cost: Cost::Effort,
        }
    }
}

/// Where a solve starts: a section state and a schedule.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Start {
    /// The section state.
    pub x: Vec<f64>,
    /// The schedule.
    pub schedule: Schedule,
}

/// Every constraint's worst value along the re-simulated step.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Margins {
    /// Smallest normal force in stance, N.
    pub min_normal_force: f64,
    /// The smallest allowed, N.
    pub min_normal_allowed: f64,
    /// Largest |F_t| / N in stance.
    pub max_friction_ratio: f64,
    /// μ.
    pub friction: f64,
    /// Largest |ZMP| from the ankle, m (0 without a flat foot).
    pub max_abs_zmp: f64,
    /// Half the foot, m (`None` without a flat foot).
    pub half_foot: Option<f64>,
    /// Largest |u| over |limit| among the inputs (≤ 1 within the limits; 0 where none).
    pub max_input_ratio: f64,
    /// Largest |u| of each stance input.
    pub peak_stance_inputs: Vec<f64>,
    /// Largest |u| of each flight input.
    pub peak_flight_inputs: Vec<f64>,
    /// Smallest spring coordinate in stance (the leg length), `None` without one.
    pub min_spring: Option<f64>,
    /// The smallest allowed.
    pub min_spring_allowed: f64,
    /// The touchdown guard's crossing speed (m/s for a foot's height).
    pub touchdown_speed: f64,
    /// The smallest allowed.
    pub min_touchdown_speed: f64,
}

/// How a gait was found.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Found {
    /// SQP iterations of the last solve (with [`solve_staged`], those of its stages too).
    pub iterations: usize,
    /// Problem evaluations (steps with their variational equations) of all solves.
    pub evaluations: usize,
    /// The KKT residual at the end, and its parts.
    pub kkt_residual: f64,
    /// Its parts.
    pub kkt: Kkt,
    /// Re-solves with added marks.
    pub refinements: usize,
    /// Marks at the end.
    pub marks: usize,
    /// Wall time, s.
    pub seconds: f64,
}

/// The shortest step, m, whose cost of transport is reported: below it the gait hops in
/// place and the cost per distance has no value (+∞).
pub const MIN_TRANSPORT_LENGTH: f64 = 1e-9;

/// The mechanical cost of transport of a step: `work / (weight |length|)`, or +∞ for a step
/// shorter than [`MIN_TRANSPORT_LENGTH`].
pub fn cost_of_transport(work: f64, weight: f64, length: f64) -> f64 {
    if length.abs() < MIN_TRANSPORT_LENGTH {
        f64::INFINITY
    } else {
        work / (weight * length.abs())
    }
}

/// An optimal active gait.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ActiveGait {
    /// The robot.
    pub robot: String,
    /// Names of the section state's components.
    pub names: Vec<String>,
    /// The section state at touchdown.
    pub x: Vec<f64>,
    /// The input schedule.
    pub schedule: Schedule,
    /// Stance input names.
    pub stance_inputs: Vec<String>,
    /// Flight input names.
    pub flight_inputs: Vec<String>,
    /// Forward speed of the re-simulated step, m/s.
    pub speed: f64,
    /// Flight inputs held at zero.
    pub passive_flight: bool,
    /// What was minimized.
    pub cost_function: Cost,
    /// The program's cost at the optimum: `∫ Σ (uᵢ/sᵢ)² dt` over the step, s, for
    /// [`Cost::Effort`]; the smoothed cost of transport of the quadrature for
    /// [`Cost::Transport`].
    pub cost: f64,
    /// The mechanical cost of transport of the re-simulated step, whatever was minimized:
    /// `∫ Σᵢ |uᵢ (Bᵀq̇)ᵢ| dt / (m g |L|)` ([`Check::absolute_work`], unsmoothed); +∞ for a
    /// step of no length (a hop in place, [`MIN_TRANSPORT_LENGTH`]).
    pub cost_of_transport: f64,
    /// The input scales `sᵢ` of the cost (stance, then flight).
    pub input_scales: Vec<f64>,
    /// `‖P(x) − x‖∞` of the re-simulated step.
    pub residual: f64,
    /// Stance duration, s.
    pub stance_duration: f64,
    /// Flight duration, s.
    pub flight_duration: f64,
    /// Step length, m.
    pub step_length: f64,
    /// The constraints along the re-simulated step.
    pub margins: Margins,
    /// The limits they are held to.
    pub limits: Limits,
    /// Eigenvalues of `∂P/∂x` under the schedule held fixed (re, im), largest modulus first.
    pub multipliers: Vec<(f64, f64)>,
    /// How it was found.
    pub found: Found,
}

/// Why no optimal gait was found.
#[derive(Clone, Debug)]
pub enum ActiveError {
    /// The start's step failed.
    Start(Failure),
    /// The SQP's QP failed.
    Qp {
        /// The speed.
        speed: f64,
        /// Why.
        reason: String,
    },
    /// The SQP did not converge.
    NoConvergence {
        /// The speed.
        speed: f64,
        /// Iterations.
        iterations: usize,
        /// KKT residual at the last point.
        kkt_residual: f64,
    },
    /// The optimum's re-simulated step failed or breaks a constraint beyond the tolerance
    /// after every refinement.
    CheckFailed {
        /// The speed.
        speed: f64,
        /// What broke.
        reason: String,
    },
    /// The continuation could not reach the target.
    Stalled {
        /// The fastest (or slowest) speed reached.
        reached: f64,
        /// The target.
        target: f64,
        /// The last failure.
        last: Box<ActiveError>,
    },
    /// No start: the robot has no passive gait and no seed to start from.
    NoStart {
        /// Why.
        reason: String,
    },
}

impl std::fmt::Display for ActiveError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ActiveError::Start(e) => write!(f, "the starting step failed: {e}"),
            ActiveError::Qp { speed, reason } => write!(f, "at {speed:.3} m/s the SQP's subproblem failed: {reason}"),
            ActiveError::NoConvergence { speed, iterations, kkt_residual } => write!(
                f,
                "at {speed:.3} m/s the SQP did not converge: KKT residual {kkt_residual:.2e} after {iterations} iterations"
            ),
            ActiveError::CheckFailed { speed, reason } => write!(f, "at {speed:.3} m/s the optimum fails its re-simulation: {reason}"),
            ActiveError::Stalled { reached, target, last } => write!(
                f,
                "the family of optimal gaits stops at {reached:.3} m/s, short of {target:.3} m/s: {last}"
            ),
            ActiveError::NoStart { reason } => write!(f, "no gait to start from: {reason}"),
        }
    }
}

impl std::error::Error for ActiveError {}

/// Equally spaced fractions of the stance, ends included.
fn uniform_marks(n: usize) -> Vec<f64> {
    let n = n.max(2);
    (0..n).map(|j| j as f64 / (n - 1) as f64).collect()
}

/// The worst violation of the path constraints along a check, relative to its scale, and the
/// stance fraction where it is.
fn worst_violation(c: &Check, l: &Limits, weight: f64) -> (f64, f64) {
    sample_violations(c, l, weight)
        .into_iter()
        .fold(
            (f64::NEG_INFINITY, 0.0),
            |w, v| if v.0 > w.0 { v } else { w },
        )
}

/// The instants where a check's violation has a local maximum above `tolerance`, as stance
/// fractions, worst first. Where a constraint is active over much of the stance, the check
/// breaks it between every pair of marks: each such bump is its own local maximum, and marking
/// only the worst moves the worst to the next bump at each refinement.
fn violated_peaks(c: &Check, l: &Limits, weight: f64, tolerance: f64) -> Vec<(f64, f64)> {
    let v = sample_violations(c, l, weight);
    let mut peaks: Vec<(f64, f64)> = (0..v.len())
        .filter(|&i| {
            v[i].0 > tolerance
                && (i == 0 || v[i].0 >= v[i - 1].0)
                && (i + 1 == v.len() || v[i].0 > v[i + 1].0)
        })
        .map(|i| v[i])
        .collect();
    peaks.sort_by(|a, b| b.0.total_cmp(&a.0));
    peaks
}

/// Each stance sample's worst violation of the path constraints (relative to its scale) and
/// its stance fraction.
fn sample_violations(c: &Check, l: &Limits, weight: f64) -> Vec<(f64, f64)> {
    let ts = c.stance_duration;
    let mut out = Vec::with_capacity(c.stance.len());
    for s in &c.stance {
        let mut v = (l.min_normal - s.normal) / weight;
        if l.friction.is_finite() {
            v = v.max((s.tangential.abs() - l.friction * s.normal) / weight);
        }
        if let Some(h) = l.half_foot {
            let tau = s.zmp * s.normal;
            v = v.max((tau.abs() - h * s.normal) / (weight * h));
        }
        if l.min_spring > 0.0 || s.spring != 0.0 {
            v = v.max(l.min_spring - s.spring);
        }
        if !v.is_finite() {
            v = f64::INFINITY;
        }
        out.push((v, if ts > 0.0 { s.t / ts } else { 0.0 }));
    }
    out
}

/// The margins of a check.
fn margins(c: &Check, l: &Limits, has_spring: bool) -> Margins {
    let nu = c.stance.first().map_or(0, |s| s.u.len());
    let nf = c.flight.first().map_or(0, |s| s.u.len());
    let peak = |samples: &[crate::active::step::CheckSample], n: usize| -> Vec<f64> {
        (0..n)
            .map(|i| samples.iter().map(|s| s.u[i].abs()).fold(0.0, f64::max))
            .collect()
    };
    let (ps, pf) = (peak(&c.stance, nu), peak(&c.flight, nf));
    let ratio = |p: &[f64], lim: &[f64]| {
        p.iter()
            .zip(lim)
            .map(|(p, l)| if l.is_finite() { p / l } else { 0.0 })
            .fold(0.0, f64::max)
    };
    Margins {
        min_normal_force: c
            .stance
            .iter()
            .map(|s| s.normal)
            .fold(f64::INFINITY, f64::min),
        min_normal_allowed: l.min_normal,
        max_friction_ratio: c
            .stance
            .iter()
            .map(|s| s.tangential.abs() / s.normal)
            .fold(0.0, f64::max),
        friction: l.friction,
        max_abs_zmp: if l.half_foot.is_some() {
            c.stance.iter().map(|s| s.zmp.abs()).fold(0.0, f64::max)
        } else {
            0.0
        },
        half_foot: l.half_foot,
        max_input_ratio: ratio(&ps, &l.stance).max(ratio(&pf, &l.flight)),
        peak_stance_inputs: ps,
        peak_flight_inputs: pf,
        min_spring: has_spring.then(|| {
            c.stance
                .iter()
                .map(|s| s.spring)
                .fold(f64::INFINITY, f64::min)
        }),
        min_spring_allowed: l.min_spring,
        touchdown_speed: c.touchdown_speed,
        min_touchdown_speed: l.min_touchdown_speed,
    }
}

/// A schedule's grid for a stance of duration `stance_duration`: the nodes span 98 % of it.
pub fn grid_for(
    stance_duration: f64,
    nodes: usize,
    stance_inputs: usize,
    flight_inputs: usize,
) -> Schedule {
    Schedule::zero(0.98 * stance_duration, nodes, stance_inputs, flight_inputs)
}

/// The SQP's iteration bound of a cost-of-transport solve, as a multiple of the effort's: the
/// quasi-Newton model converges more slowly on the smoothed |p|, whose curvature is large
/// where a power changes sign.
pub const TRANSPORT_ITERATIONS: usize = 4;

/// The optimal gait at `speed` from `start`: SQP, re-simulation, refinement (module docs).
/// For [`Cost::Transport`] the solve starts from the least-effort gait at `speed` (solved
/// from `start` first; from `start` itself if that fails).
/// `progress` sees each SQP iteration's `(iteration, cost, KKT)`.
pub fn solve_at(
    map: &dyn ActiveMap,
    speed: f64,
    start: &Start,
    o: &ActiveOptions,
    mut progress: impl FnMut(usize, f64, &Kkt),
) -> Result<ActiveGait, ActiveError> {
    let began = Instant::now();
    let weight = map.section().weight();
    let limits = limits_of(map, o);
    let (mut problem, mut z) = program(map, speed, start, o, limits.clone());
    let mut sqp = o.sqp.clone();
    if o.cost == Cost::Transport {
        // the least-effort gait first: a passive start has every power at the kink of
        // |p| (u = 0), where the smoothed cost's curvature is 1/ε and the first QPs fail
        problem.cost = Cost::Effort;
        let hessian = initial_hessian(&problem);
        if let Ok(s) = solve(&mut problem, &z, hessian, &o.sqp, |_, _, _| {}) {
            z = s.z;
        }
        problem.cost = Cost::Transport;
        sqp.max_iterations *= TRANSPORT_ITERATIONS;
    }
    let mut refinements = 0;
    loop {
        let hessian = initial_hessian(&problem);
        let solution =
            solve(&mut problem, &z, hessian, &sqp, &mut progress).map_err(|e| match e {
                SqpError::Start(f) => ActiveError::Start(f),
                SqpError::Qp { error, .. } => ActiveError::Qp {
                    speed,
                    reason: error.to_string(),
                },
                SqpError::NoConvergence {
                    iterations, kkt, ..
                } => ActiveError::NoConvergence {
                    speed,
                    iterations,
                    kkt_residual: kkt.residual(),
                },
            })?;
        let solution = polish(&mut problem, solution);
        z = solution.z.clone();
        let (x, schedule) = problem.unpack(&z);
        let check =
            map.check(&x, &schedule, o.check_samples)
                .map_err(|f| ActiveError::CheckFailed {
                    speed,
                    reason: f.to_string(),
                })?;
        let touchdown = limits.min_touchdown_speed - check.touchdown_speed;
        if !(touchdown <= o.check_tolerance) {
            return Err(ActiveError::CheckFailed {
                speed,
                reason: format!(
                    "the touchdown's crossing speed is {:.3e}, below {:.3e}",
                    check.touchdown_speed, limits.min_touchdown_speed
                ),
            });
        }
        let (violation, at) = worst_violation(&check, &limits, weight);
        if violation > o.check_tolerance {
            if refinements >= o.refinements {
                return Err(ActiveError::CheckFailed {
                    speed,
                    reason: format!(
                        "a path constraint is broken by {violation:.2e} (relative) at {:.1} % of the stance after {refinements} refinements",
                        100.0 * at
                    ),
                });
            }
            refinements += 1;
            // the worst instant becomes a mark, and so does every other local maximum of the
            // violation that is not next to a mark (marks closer than the check's spacing
            // would give nearly parallel rows, which the QP cannot tell apart)
            let spacing = 1.0 / (o.check_samples.max(2) - 1) as f64;
            let near = |marks: &[f64], t: f64| marks.iter().any(|m| (m - t).abs() < 0.5 * spacing);
            if near(&problem.marks, at) {
                return Err(ActiveError::CheckFailed {
                    speed,
                    reason: format!(
                        "a path constraint is broken by {violation:.2e} (relative) at {:.1} % of the stance, next to a mark",
                        100.0 * at
                    ),
                });
            }
            for (_, t) in violated_peaks(&check, &limits, weight, o.check_tolerance) {
                if !near(&problem.marks, t) {
                    problem.marks.push(t);
                }
            }
            problem.marks.sort_by(f64::total_cmp);
            continue;
        }
        let residual = check
            .x_next
            .iter()
            .zip(&x)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let duration = check.stance_duration + check.flight_duration;
        let multipliers = open_loop_multipliers(&solution.point.eq_jac, x.len());
        let mut scales = problem.stance_scale.clone();
        scales.extend(problem.flight_scale.iter().copied());
        let kkt = solution.kkt;
        return Ok(ActiveGait {
            robot: map.section().name().to_string(),
            names: map.section().names(),
            x,
            schedule,
            stance_inputs: map.stance_inputs().iter().map(|s| s.to_string()).collect(),
            flight_inputs: map.flight_inputs().iter().map(|s| s.to_string()).collect(),
            speed: check.step_length / duration,
            passive_flight: o.passive_flight,
            cost_function: o.cost,
            cost: solution.point.f,
            cost_of_transport: cost_of_transport(check.absolute_work(), weight, check.step_length),
            input_scales: scales,
            residual,
            stance_duration: check.stance_duration,
            flight_duration: check.flight_duration,
            step_length: check.step_length,
            margins: margins(&check, &limits, map.section().roles().spring.is_some()),
            limits,
            multipliers,
            found: Found {
                iterations: solution.iterations,
                evaluations: problem.evaluations,
                kkt_residual: kkt.residual(),
                kkt,
                refinements,
                marks: problem.marks.len(),
                seconds: began.elapsed().as_secs_f64(),
            },
        });
    }
}

/// The limits the options ask for: the model file's, with the options' overrides.
fn limits_of(map: &dyn ActiveMap, o: &ActiveOptions) -> Limits {
    let mut limits = Limits::of(map, o.min_normal_fraction);
    limits.friction = o.friction.unwrap_or(limits.friction);
    limits.min_spring = o.min_spring.unwrap_or(limits.min_spring);
    limits.min_touchdown_speed = o.min_touchdown_speed.unwrap_or(limits.min_touchdown_speed);
    if !o.zmp {
        limits.half_foot = None;
    }
    limits
}

/// The program at `speed` under `limits`, and the start packed as its unknowns.
fn program<'a>(
    map: &'a dyn ActiveMap,
    speed: f64,
    start: &Start,
    o: &ActiveOptions,
    limits: Limits,
) -> (GaitProblem<'a>, Vec<f64>) {
    let weight = map.section().weight();
    let mut grid = start.schedule.clone();
    if o.passive_flight {
        grid.flight.iter_mut().for_each(|f| *f = 0.0);
    }
    let problem = GaitProblem {
        map,
        speed,
        grid: grid.clone(),
        passive_flight: o.passive_flight,
        marks: uniform_marks(o.marks),
        stance_scale: input_scales(&limits.stance, weight),
        flight_scale: input_scales(&limits.flight, weight),
        limits,
        cost: o.cost,
        evaluations: 0,
    };
    let z = problem.pack(&start.x, &grid);
    (problem, z)
}

/// The largest infeasibility (in the program's scaled rows) of a relaxed stage's point that
/// [`solve_staged`] passes on as the next stage's start.
pub const STAGE_FEASIBILITY: f64 = 1e-3;

/// The relaxed stages of [`solve_staged`], loosest first: the path constraints off (the
/// actuator limits, periodicity and speed kept), then the leg stop, the smallest normal force,
/// friction and the ZMP added one at a time. The last stage is `full` itself.
fn stages(full: &Limits) -> Vec<Limits> {
    let mut loose = full.clone();
    loose.min_spring = 0.0;
    loose.min_normal = 0.0;
    loose.friction = f64::INFINITY;
    loose.half_foot = None;
    let mut out = vec![loose.clone()];
    loose.min_spring = full.min_spring;
    out.push(loose.clone());
    loose.min_normal = full.min_normal;
    out.push(loose.clone());
    loose.friction = full.friction;
    out.push(loose.clone());
    out.push(full.clone());
    out.dedup();
    out
}

/// The optimal gait at `speed` from a start far from it (a rough seed): the program is solved
/// under looser path constraints first ([`stages`]), each stage started from the last one's
/// point, then by [`solve_at`] under the full limits. A stage may stop short of its optimum
/// ([`ActiveOptions::stage_iterations`]), but its point must meet that stage's constraints to
/// [`STAGE_FEASIBILITY`]: a stage only brings the next one a start, and only the last solve
/// (by [`solve_at`], to its full tolerance) is the result.
pub fn solve_staged(
    map: &dyn ActiveMap,
    speed: f64,
    start: &Start,
    o: &ActiveOptions,
    mut progress: impl FnMut(usize, f64, &Kkt),
) -> Result<ActiveGait, ActiveError> {
    let began = Instant::now();
    let full = limits_of(map, o);
    let mut current = start.clone();
    let (mut evaluations, mut iterations) = (0, 0);
    for limits in stages(&full) {
        let (mut problem, z) = program(map, speed, &current, o, limits);
        let sqp = SqpOptions {
            max_iterations: o.stage_iterations,
            ..o.sqp.clone()
        };
        let hessian = initial_hessian(&problem);
        let z = match solve(&mut problem, &z, hessian, &sqp, &mut progress) {
            Ok(s) => {
                iterations += s.iterations;
                s.z
            }
            Err(SqpError::NoConvergence {
                kkt,
                z,
                iterations: used,
            }) if kkt.feasibility <= STAGE_FEASIBILITY => {
                iterations += used;
                z
            }
            Err(SqpError::NoConvergence {
                iterations, kkt, ..
            }) => {
                return Err(ActiveError::NoConvergence {
                    speed,
                    iterations,
                    kkt_residual: kkt.residual(),
                })
            }
            Err(SqpError::Start(f)) => return Err(ActiveError::Start(f)),
            Err(SqpError::Qp { error, .. }) => {
                return Err(ActiveError::Qp {
                    speed,
                    reason: error.to_string(),
                })
            }
        };
        evaluations += problem.evaluations;
        let (x, schedule) = problem.unpack(&z);
        let step = map
            .check(&x, &schedule, 2)
            .map_err(|f| ActiveError::CheckFailed {
                speed,
                reason: f.to_string(),
            })?;
        current = Start {
            x,
            schedule: schedule.regrid(0.98 * step.stance_duration, o.nodes),
        };
    }
    let mut g = solve_at(map, speed, &current, o, progress)?;
    g.found.evaluations += evaluations;
    g.found.iterations += iterations;
    g.found.seconds = began.elapsed().as_secs_f64();
    Ok(g)
}

/// The SQP's optimum with its equality rows (periodicity and speed) met more closely: up to
/// three minimum-norm Newton steps `δ = −Eᵀ (E Eᵀ)⁻¹ e`, each kept only if it lowers `max |e|`.
/// The SQP stops at a KKT residual of 1e-7, which leaves the rows at about that; a gait must
/// re-simulate periodic to 1e-8, which asks them to about 1e-10. The steps are of the rows'
/// size, so the optimality the SQP reached is not disturbed beyond its tolerance.
fn polish(
    problem: &mut GaitProblem<'_>,
    mut s: crate::active::sqp::Solution,
) -> crate::active::sqp::Solution {
    use crate::active::sqp::Problem;
    let size = |e: &nalgebra::DVector<f64>| e.amax();
    for _ in 0..3 {
        let (e, jac) = (&s.point.eq, &s.point.eq_jac);
        if e.is_empty() || size(e) <= 1e-13 {
            break;
        }
        let Some(w) = (jac * jac.transpose()).cholesky() else {
            break;
        };
        let step = -(jac.transpose() * w.solve(e));
        let z: Vec<f64> = s.z.iter().zip(step.iter()).map(|(a, b)| a + b).collect();
        match problem.evaluate(&z) {
            Ok(p) if size(&p.eq) < size(e) => {
                s.z = z;
                s.point = p;
            }
            _ => break,
        }
    }
    s
}

/// The start of the SQP's Hessian model: the effort's own curvature `2 ∫ φₖ² dt ≈ (4/3) Δt`
/// on each coefficient (hat `φₖ`, node spacing `Δt`), and 1e-2 on the rest.
pub fn initial_hessian(p: &GaitProblem<'_>) -> DMatrix<f64> {
    let n = p.dim();
    let d = p.dim_x();
    let spacing = p.grid.horizon / (p.grid.nodes - 1) as f64;
    let nc = p.grid.stance.len();
    DMatrix::from_fn(n, n, |i, j| match (i == j, i) {
        (false, _) => 0.0,
        (true, i) if i >= d && i < d + nc => (4.0 / 3.0 * spacing).max(1e-3),
        _ => 1e-2,
    })
}

/// The eigenvalues of `∂P/∂x` with the schedule held (the periodicity rows' first block plus
/// the identity), largest modulus first.
fn open_loop_multipliers(eq_jac: &DMatrix<f64>, d: usize) -> Vec<(f64, f64)> {
    let mut jac = eq_jac.view((0, 0), (d, d)).into_owned();
    for i in 0..d {
        jac[(i, i)] += 1.0;
    }
    let mut m: Vec<(f64, f64)> = jac
        .complex_eigenvalues()
        .iter()
        .map(|c| (c.re, c.im))
        .collect();
    m.sort_by(|a, b| b.0.hypot(b.1).total_cmp(&a.0.hypot(a.1)));
    m
}

/// The start for a passive gait: its section state and zero inputs on a grid for its stance.
pub fn passive_start(
    map: &dyn ActiveMap,
    x: &[f64],
    o: &ActiveOptions,
) -> Result<Start, ActiveError> {
    let step = map.section().apply(x).map_err(ActiveError::Start)?;
    Ok(Start {
        x: x.to_vec(),
        schedule: grid_for(
            step.stance_duration,
            o.nodes,
            map.stance_inputs().len(),
            map.flight_inputs().len(),
        ),
    })
}

/// The start of an active gait, regridded for its stance.
pub fn active_start(g: &ActiveGait, o: &ActiveOptions) -> Start {
    Start {
        x: g.x.clone(),
        schedule: g.schedule.regrid(0.98 * g.stance_duration, o.nodes),
    }
}

/// The secant predictor of the continuation: the start at speed `next` on the line through
/// the starts of two gaits `(speed, start)` (state, schedule values and horizon); `None` where
/// their shapes differ, their speeds coincide or the horizon would not be positive.
fn secant_start(a: (f64, &Start), b: (f64, &Start), next: f64) -> Option<Start> {
    let ((v0, p), (v1, q)) = (a, b);
    let (sp, sq) = (&p.schedule, &q.schedule);
    let same = p.x.len() == q.x.len()
        && sp.nodes == sq.nodes
        && sp.fits(sq.stance_inputs, sq.flight.len())
        && sq.fits(sq.stance_inputs, sq.flight.len());
    if !same || (v1 - v0).abs() < 1e-12 {
        return None;
    }
    let t = (next - v1) / (v1 - v0);
    let line = |p: &[f64], q: &[f64]| -> Vec<f64> {
        q.iter().zip(p).map(|(q, p)| q + t * (q - p)).collect()
    };
    let horizon = sq.horizon + t * (sq.horizon - sp.horizon);
    let start = Start {
        x: line(&p.x, &q.x),
        schedule: Schedule {
            horizon,
            nodes: sq.nodes,
            stance_inputs: sq.stance_inputs,
            stance: line(&sp.stance, &sq.stance),
            flight: line(&sp.flight, &sq.flight),
        },
    };
    let finite = start.x.iter().all(|v| v.is_finite()) && start.schedule.is_finite();
    finite.then_some(start)
}

/// The optimal gaits from a start towards a target speed, and why they stop short of it (if
/// they do).
#[derive(Clone, Debug)]
pub struct ActiveFamily {
    /// The gaits, in the order found.
    pub gaits: Vec<ActiveGait>,
    /// `None` if the last gait is at the target; else why the family stops.
    pub stopped: Option<ActiveError>,
}

/// The family of optimal gaits from `start` (at speed `from`) to `target`: each solve
/// warm-started from the last, the step halved where one fails (at most
/// [`ActiveOptions::max_solves`]). `on_gait` sees each gait found.
pub fn continue_to(
    map: &dyn ActiveMap,
    from: f64,
    start: Start,
    target: f64,
    o: &ActiveOptions,
    mut on_gait: impl FnMut(&ActiveGait),
) -> ActiveFamily {
    let mut family: Vec<ActiveGait> = Vec::new();
    // a start at the target to the last digits (a passive gait found there) is at the target
    let mut speed = if (from - target).abs() <= 1e-9 * target.abs().max(1.0) {
        target
    } else {
        from
    };
    let mut current = start;
    let direction = if target >= from { 1.0 } else { -1.0 };
    let mut step = o.speed_step.abs().max(1e-3);
    let mut last_error = None;
    for _ in 0..o.max_solves {
        // the last solve was at the target (its re-simulated speed meets it to the solver's
        // tolerance, not to the last digit)
        let done = !family.is_empty() && speed == target;
        if done {
            return ActiveFamily {
                gaits: family,
                stopped: None,
            };
        }
        let next = if family.is_empty() {
            speed
        } else {
            let s = speed + direction * step;
            if direction * (s - target) > 0.0 {
                target
            } else {
                s
            }
        };
        // from the secant through the last two gaits (where there are two); where that fails,
        // from the last gait, and then from it under looser path constraints first (for the
        // first solve, the start may be a rough seed). The secant first: to 10 m/s it halves
        // the solves; the optimum it reaches may be another local one than the last gait's
        let secant = family.len().checked_sub(2).and_then(|k| {
            let before = &family[k];
            secant_start(
                (before.speed, &active_start(before, o)),
                (speed, &current),
                next,
            )
        });
        let solved = match secant.map(|s| solve_at(map, next, &s, o, |_, _, _| {})) {
            Some(Ok(g)) => Ok(g),
            _ => solve_at(map, next, &current, o, |_, _, _| {})
                .or_else(|_| solve_staged(map, next, &current, o, |_, _, _| {})),
        };
        match solved {
            Ok(g) => {
                on_gait(&g);
                current = active_start(&g, o);
                speed = next;
                family.push(g);
                step = (step * 1.5).min(2.0 * o.speed_step.abs());
            }
            Err(e) => {
                if family.is_empty() {
                    return ActiveFamily {
                        gaits: family,
                        stopped: Some(e),
                    };
                }
                step *= 0.5;
                last_error = Some(e);
                if step < 1e-3 {
                    break;
                }
            }
        }
    }
    let reached = family.last().map_or(from, |g| g.speed);
    let stopped = (family.is_empty() || speed != target).then(|| ActiveError::Stalled {
        reached,
        target,
        last: Box::new(last_error.unwrap_or(ActiveError::NoStart {
            reason: "the solve bound was reached".into(),
        })),
    });
    ActiveFamily {
        gaits: family,
        stopped,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn start(x: f64, u: f64, horizon: f64) -> Start {
        Start {
            x: vec![x, 2.0 * x],
            schedule: Schedule {
                horizon,
                nodes: 2,
                stance_inputs: 1,
                stance: vec![u, -u],
                flight: vec![0.0],
            },
        }
    }

    #[test]
    fn the_secant_extends_the_line_through_two_starts() {
        let (a, b) = (start(1.0, 3.0, 0.2), start(2.0, 5.0, 0.3));
        let s = secant_start((1.0, &a), (1.5, &b), 2.5).unwrap();
        // two speed steps of 0.5 past b: b + 2 (b − a)
        assert_eq!(s.x, vec![4.0, 8.0]);
        assert_eq!(s.schedule.stance, vec![9.0, -9.0]);
        assert!((s.schedule.horizon - 0.5).abs() < 1e-15);
        assert_eq!(s.schedule.flight, vec![0.0]);
        // no secant through one speed, between different shapes, or to a horizon ≤ 0
        assert!(secant_start((1.0, &a), (1.0, &b), 2.0).is_none());
        let mut c = b.clone();
        c.schedule.nodes = 3;
        c.schedule.stance = vec![1.0, 2.0, 3.0];
        assert!(secant_start((1.0, &a), (1.5, &c), 2.0).is_none());
        assert!(secant_start((1.0, &b), (1.5, &a), 3.0).is_none());
    }
}
