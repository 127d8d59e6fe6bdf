//! The regions of the three stance controllers (issue 12, part 2): over seeded random
//! deviation directions at each deviation size, the fraction of runs each controller
//! recovers with the ZMP on a foot of a given length and the contact kept.
//!
//! Starts: `x0 = x* + δ`, `‖δ‖ = p‖x*‖`, along `directions` random directions drawn with
//! `seed` ([`crate::sim::deviation::deviated_starts`]; the same directions at every size).
//!
//! **Recovered** (one definition for the three): the run completes `steps` steps (default
//! [`DEFAULT_STEPS`]) without a failure, its last touchdown error is within `tolerance` of the
//! gait (`‖x_K − x*‖ ≤ tolerance · ‖x*‖`, default [`DEFAULT_TOLERANCE`] = 0.1 %), and in every
//! stance
//! - the paper's finite-time law ([`crate::control::ftc`]): its ZMP, checked after the fact as
//!   `stride threshold` does (wherever N ≥ 5 % of the weight), stays on the
//!   foot, and the contact stays feasible (N ≥ −1 % of the weight). One run serves every foot;
//! - the constrained controller ([`crate::control::constrained`], one run per foot, default
//!   constraints): every sample has an input (an infeasible sample is a failure, `no_input`),
//!   so the ZMP, the margin, the friction cone and the limits hold at the samples; the
//!   simulated robot's contact check (N ≥ −1 % of the weight) holds on the whole trajectory;
//! - the LQR ([`crate::control::lqr`], default design, as `stride lqr-region`): its point foot carries
//!   no ankle torque, so its ZMP is at the ankle, inside any foot; its runs have the contact
//!   check on.
//!
//! All three control the exact model (no model error) toward the model's default passive gait,
//! or toward an active gait of `stride optimize` (`stride regions --active-gait`,
//! [`RegionsSetup::new`] with `active`): then the LQR corrects the gait's schedule
//! ([`crate::control::lqr::design_about`]; its ankle carries the schedule's torque, so its
//! ZMP is no longer at the ankle, and is not checked), and the finite-time law and the
//! constrained controller track the stance under the schedule
//! ([`crate::control::ftc::Reference::open_loop`]); the gait's flight must be passive.

use crate::control::constrained::{
    run_constrained, BindingCounts, ConstrainedController, SampleError, Settings, Violations,
};
use crate::control::ftc::{
    applies, run_controlled, Disturbance, FtcController, Gains, Reference, ZmpSettings,
};
use crate::control::lqr::{design_about, run_lqr, Lqr, LqrSettings};
use crate::experiments::ExperimentError;
use crate::gaits::poincare::PoincareMap;
use crate::gaits::poincare::{Gait, SearchOptions};
use crate::model::robot::Robot;
use crate::sim::deviation::{deviated_starts, Direction};
use crate::sim::hybrid::Hybrid;
use std::collections::BTreeMap;

/// Default tolerance of "back on the gait": 0.1 % of ‖x*‖, a tenth of the paper's smallest
/// deviation (1 %). An absolute tolerance, not `stride lqr-region`'s "1 % of the initial
/// error": the constrained controller cannot sit exactly on the passive gait, whose N → 0 at
/// touchdown and takeoff (the spring at rest) while the thigh masses keep a tangential force,
/// so the gait itself leaves the friction cone and the margin there, and each step ends a
/// little off it (about 0.03 % of ‖x*‖ on the paper's robot, whatever the start).
pub const DEFAULT_TOLERANCE: f64 = 1e-3;

/// Default steps per run (10: the finite-time law and the constrained controller are back on
/// the gait within one or two stances, the LQR's closed loop shrinks the error by its spectral
/// radius per step).
pub const DEFAULT_STEPS: usize = 10;

/// What is measured.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RegionsSearch {
    /// Deviation sizes (fractions of ‖x*‖).
    pub sizes: Vec<f64>,
    /// Random directions per size.
    pub directions: usize,
    /// Their seed.
    pub seed: u64,
    /// Foot lengths, m.
    pub feet: Vec<f64>,
    /// Steps per run.
    pub steps: usize,
    /// A recovered run's last touchdown error is at most this fraction of ‖x*‖.
    pub tolerance: f64,
    /// The constrained controller's normal-force margin, fraction of the weight (default
    /// [`crate::control::constrained::DEFAULT_MIN_NORMAL_FRACTION`]).
    pub min_normal_fraction: f64,
    /// The constrained controller's QP solver (default: the active-set method, also for a
    /// search written before this field existed, although that one ran Clarabel).
    #[serde(default)]
    pub qp_solver: crate::control::constrained::QpSolver,
}

impl RegionsSearch {
    /// The defaults for `sizes` and `feet`: 100 directions, seed 1, [`DEFAULT_STEPS`] steps,
    /// [`DEFAULT_TOLERANCE`].
    pub fn new(sizes: Vec<f64>, feet: Vec<f64>) -> RegionsSearch {
        RegionsSearch {
            sizes,
            directions: 100,
            seed: 1,
            feet,
            steps: DEFAULT_STEPS,
            tolerance: DEFAULT_TOLERANCE,
            min_normal_fraction: crate::control::constrained::DEFAULT_MIN_NORMAL_FRACTION,
            qp_solver: crate::control::constrained::QpSolver::default(),
        }
    }

    /// Checks the search; the message says what is wrong.
    pub fn validate(&self) -> Result<(), ExperimentError> {
        if self.sizes.is_empty() || self.feet.is_empty() {
            return Err(ExperimentError::NoSizesOrFeet);
        }
        if self
            .sizes
            .iter()
            .any(|p| !(p.is_finite() && *p > 0.0 && *p <= crate::sim::deviation::MAX_DEVIATION))
        {
            return Err(ExperimentError::Size);
        }
        if self.feet.iter().any(|l| !(l.is_finite() && *l > 0.0)) {
            return Err(ExperimentError::FootLength);
        }
        if self.directions == 0 || self.directions > crate::sim::deviation::MAX_SAMPLES {
            return Err(ExperimentError::Directions {
                max: crate::sim::deviation::MAX_SAMPLES,
            });
        }
        if self.steps == 0 || self.steps > crate::experiments::controlled::MAX_STEPS {
            return Err(ExperimentError::Steps {
                max: crate::experiments::controlled::MAX_STEPS,
                got: self.steps,
            });
        }
        if !(self.min_normal_fraction.is_finite() && (0.0..1.0).contains(&self.min_normal_fraction))
        {
            return Err(ExperimentError::NormalMargin);
        }
        if !(self.tolerance > 0.0 && self.tolerance < 1.0) {
            return Err(ExperimentError::Tolerance);
        }
        Ok(())
    }

    /// The constrained controller's settings on a foot of length `foot`.
    pub fn settings(&self, foot: f64) -> Settings {
        let mut s = Settings::with_foot(foot);
        s.constraints.min_normal_fraction = self.min_normal_fraction;
        s.solver = self.qp_solver;
        s
    }

    /// The points (size index, direction index), size-major.
    pub fn points(&self) -> Vec<(usize, usize)> {
        (0..self.sizes.len())
            .flat_map(|i| (0..self.directions).map(move |j| (i, j)))
            .collect()
    }
}

/// The three controllers.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum Controller {
    /// The paper's finite-time law, ZMP checked after the fact.
    FiniteTime,
    /// The constrained (QP) controller.
    Constrained,
    /// The event-based discrete LQR (point foot).
    Lqr,
}

impl Controller {
    /// The three, in table order.
    pub const ALL: [Controller; 3] = [
        Controller::FiniteTime,
        Controller::Constrained,
        Controller::Lqr,
    ];

    /// A name for tables and legends.
    pub fn label(&self) -> &'static str {
        match self {
            Controller::FiniteTime => "finite-time law (paper)",
            Controller::Constrained => "constrained QP",
            Controller::Lqr => "LQR",
        }
    }
}

/// One run's outcome: `None` if recovered, else why not (a failure kind, `zmp_left_foot`,
/// `contact_infeasible`, `not_returned`, or for a sample without input
/// `infeasible:<constraints whose removal alone makes it feasible>` or
/// `solver_failed:<the solver's status>`).
pub type Outcome = Option<String>;

/// The outcomes of one start.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Point {
    /// Size index.
    pub size: usize,
    /// Direction index.
    pub direction: usize,
    /// The finite-time law's, per foot.
    pub finite_time: Vec<Outcome>,
    /// The constrained controller's, per foot.
    pub constrained: Vec<Outcome>,
    /// The LQR's.
    pub lqr: Outcome,
    /// Last touchdown error over ‖x*‖ of each run that completed every step
    /// (finite-time law, constrained per foot, LQR); `None` for a run that failed.
    pub final_ratio: Vec<Option<f64>>,
    /// Samples at which each constraint bound, per foot (constrained controller).
    pub binding: Vec<BindingCounts>,
    /// The worst violation between samples on the dense trajectory, per foot.
    pub between_samples: Vec<Violations>,
}

/// One table row: a controller on a foot at a size.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RegionRow {
    /// The controller.
    pub controller: Controller,
    /// Foot length, m.
    pub foot: f64,
    /// Deviation size (fraction).
    pub size: f64,
    /// Runs.
    pub runs: usize,
    /// Runs recovered.
    pub recovered: usize,
    /// `recovered / runs`.
    pub fraction: f64,
    /// Why the others were not, with counts.
    pub reasons: BTreeMap<String, usize>,
    /// The median, over the runs that completed every step, of their last touchdown error
    /// over ‖x*‖ (`None`: no run completed).
    pub median_final_error: Option<f64>,
    /// The constrained controller's binding counts over this row's runs that were not
    /// recovered (what held it back; `None` for the other controllers).
    pub binding_unrecovered: Option<BindingCounts>,
}

/// The result of `stride regions`.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Regions {
    /// What was measured.
    pub search: RegionsSearch,
    /// Controller × foot × size, in that order.
    pub rows: Vec<RegionRow>,
    /// The constrained controller's binding counts per foot (all runs, all samples).
    pub binding: Vec<BindingCounts>,
    /// The constrained controller's worst violation between samples per foot (all runs;
    /// `None` where it took no sample on that foot).
    pub between_samples: Vec<Option<Violations>>,
    /// The constrained controller's settings (the first foot's; only the foot differs).
    pub constrained_settings: Settings,
    /// The LQR's closed-loop spectral radius; absent where no LQR could be designed (its
    /// runs then count as `no_design`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lqr_spectral_radius: Option<f64>,
    /// Runs in all.
    pub runs: usize,
}

impl Regions {
    /// The largest size at which at least `fraction` of the runs of `controller` on `foot`
    /// recovered (`None`: at no size).
    pub fn largest_size(&self, controller: Controller, foot: f64, fraction: f64) -> Option<f64> {
        self.rows
            .iter()
            .filter(|r| r.controller == controller && r.foot == foot && r.fraction >= fraction)
            .map(|r| r.size)
            .fold(None, |m, s| Some(m.map_or(s, |m: f64| m.max(s))))
    }
}

/// Everything the runs need, set up once.
pub struct RegionsSetup<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>
where
    R: Robot<NS, US, NF, UF>,
{
    gait: Gait,
    /// The LQR designed at the gait, or why it could not be (a robot whose section map it
    /// cannot stabilize: its runs then count as `no_design`).
    lqr: Result<Lqr, crate::control::lqr::LqrError>,
    reference: Reference<R, NS, US, NF, UF>,
    gains: Gains,
    zmp: ZmpSettings,
    belief: Hybrid<R, NS, US, NF, UF>,
    ftc_plant: Hybrid<R, NS, US, NF, UF>,
    plant: Hybrid<R, NS, US, NF, UF>,
    lqr_plant: Hybrid<R, NS, US, NF, UF>,
}

impl<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>
    RegionsSetup<R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    /// The default gait of the robot with parameter `values` (or the active gait `active`,
    /// checked by [`crate::control::active::scheduled_gait`]), the LQR designed there
    /// (defaults), and the finite-time law's reference; refuses a robot the finite-time law
    /// or the constrained controller does not apply to, and an active gait whose flight is
    /// not passive.
    pub fn new(
        values: &[f64],
        methods: crate::experiments::controlled::Methods,
        active: Option<&crate::active::optimize::Start>,
    ) -> Result<Self, ExperimentError> {
        let hybrid = || {
            let mut h = Hybrid::<R, NS, US, NF, UF>::from_values(values)
                .ok_or(ExperimentError::ParameterCount)?;
            h.integrator = methods.integrator;
            Ok::<_, ExperimentError>(h)
        };
        let belief = hybrid()?.without_contact_check();
        crate::control::constrained::ankle_input(&R::ROLES, R::NAME)?;
        let map = PoincareMap::new(&belief);
        let gait = match active {
            Some(a) => {
                if a.schedule.flight.iter().any(|u| *u != 0.0) {
                    return Err(ExperimentError::ActiveGait {
                        reason: "its flight is not passive: the controlled runs hold every flight input at zero".into(),
                    });
                }
                crate::control::active::scheduled_gait(&belief, a)?
            }
            None => map.default_gait(&SearchOptions {
                jacobian: methods.jacobian,
                ..SearchOptions::default()
            })?,
        };
        let lqr_settings = LqrSettings {
            linearization: methods.jacobian,
            integrator: methods.integrator,
            ..LqrSettings::for_robot::<R, NS, US, NF, UF>(map.dim(), 1)
        };
        let lqr = design_about(
            &map,
            &gait.x,
            gait.step.stance_duration,
            active.map(|a| &a.schedule),
            &lqr_settings,
        );
        let (q, qd) = map.state(&gait.x);
        applies::<R, NS, US, NF, UF>(&belief.model, &q)?;
        let gains = Gains::for_coordinates(NS);
        let stance = gait.step.stance_duration;
        gains.validate(NS, stance)?;
        let reference = match active {
            None => Reference::passive(
                &belief.model,
                q,
                qd,
                stance,
                3.0 * stance,
                &belief.tol,
                belief.integrator.method(true),
            )?,
            Some(a) => {
                let input = |t: f64| {
                    nalgebra::SVector::<f64, US>::from_fn(|i, _| a.schedule.stance_input(i, t))
                };
                Reference::open_loop(
                    &belief.model,
                    (q, qd, stance),
                    &input,
                    3.0 * stance,
                    &belief.tol,
                    belief.integrator.method(true),
                )?
            }
        };
        // the LQR's plant: its contact check as the LQR's settings ask
        let mut lqr_plant = hybrid()?;
        if let Ok(l) = &lqr {
            lqr_plant.limits.min_normal_fraction = l.settings.min_normal_fraction;
        }
        Ok(RegionsSetup {
            gait,
            reference,
            gains,
            zmp: ZmpSettings::default(),
            ftc_plant: belief.clone(),
            plant: hybrid()?,
            belief,
            lqr_plant,
            lqr,
        })
    }

    /// The gait's section state x*.
    pub(crate) fn x_star(&self) -> &[f64] {
        &self.gait.x
    }

    /// Runs the three controllers from one start.
    pub fn point(&self, search: &RegionsSearch, size: usize, direction: usize) -> Point {
        let x_star = self.x_star();
        let dir = Direction::Random {
            seed: search.seed,
            samples: search.directions,
        };
        let x0 = &deviated_starts(x_star, search.sizes[size], &dir)[direction];
        let trial = Trial {
            x0,
            steps: search.steps,
            norm: x_star.iter().map(|v| v * v).sum::<f64>().sqrt(),
            tolerance: search.tolerance,
        };
        let (finite_time, ftc_ratio) = self.finite_time(search, &trial);
        let constrained = self.constrained(search, &trial);
        let (lqr, lqr_ratio) = self.lqr(&trial);
        let mut final_ratio = vec![ftc_ratio];
        final_ratio.extend(constrained.ratios);
        final_ratio.push(lqr_ratio);
        Point {
            size,
            direction,
            finite_time,
            constrained: constrained.reasons,
            lqr,
            final_ratio,
            binding: constrained.binding,
            between_samples: constrained.between_samples,
        }
    }

    /// The finite-time law from the trial's start: one run, its ZMP checked on each foot
    /// afterwards; why it failed on each foot, and its last error over |x*|.
    fn finite_time(
        &self,
        search: &RegionsSearch,
        trial: &Trial<'_>,
    ) -> (Vec<Option<String>>, Option<f64>) {
        let x_star = self.x_star();
        let controller = FtcController {
            model: &self.belief.model,
            reference: &self.reference,
            gains: &self.gains,
            zmp: &self.zmp,
            disturbance: &Disturbance::default(),
        };
        let run = run_controlled(
            &PoincareMap::new(&self.ftc_plant),
            &controller,
            trial.x0,
            x_star,
            trial.steps,
        );
        let last = run
            .steps
            .last()
            .map_or(run.start_error_norm, |s| s.touchdown_error_norm);
        let ratio = trial.ratio(run.failure.is_some(), run.steps.len(), last);
        let reasons = search
            .feet
            .iter()
            .map(|&l| {
                if let Some(f) = &run.failure {
                    return Some(f.kind().to_string());
                }
                for s in &run.steps {
                    if s.zmp_left_foot(l) {
                        return Some("zmp_left_foot".to_string());
                    }
                    if !s.contact_feasible {
                        return Some("contact_infeasible".to_string());
                    }
                }
                (!trial.back(last, run.steps.len())).then(|| "not_returned".to_string())
            })
            .collect();
        (reasons, ratio)
    }

    /// The constrained controller from the trial's start: one run per foot.
    fn constrained(&self, search: &RegionsSearch, trial: &Trial<'_>) -> ConstrainedRuns {
        let map = PoincareMap::new(&self.plant);
        let mut runs = ConstrainedRuns::default();
        for &l in &search.feet {
            let settings = search.settings(l);
            let outcome = match run_constrained(
                &map,
                &ConstrainedController {
                    belief: &self.belief,
                    reference: &self.reference,
                    gains: &self.gains,
                    settings: &settings,
                },
                trial.x0,
                self.x_star(),
                trial.steps,
            ) {
                Err(e) => {
                    runs.reasons.push(Some(e.to_string()));
                    runs.ratios.push(None);
                    runs.binding.push(BindingCounts::default());
                    runs.between_samples.push(Violations::NONE);
                    continue;
                }
                Ok(r) => r,
            };
            runs.ratios.push(trial.ratio(
                outcome.failure.is_some(),
                outcome.steps.len(),
                outcome.final_error_norm(),
            ));
            runs.binding.push(
                outcome
                    .steps
                    .iter()
                    .fold(BindingCounts::default(), |b, s| b.plus(&s.binding)),
            );
            runs.between_samples.push(
                outcome
                    .steps
                    .iter()
                    .fold(Violations::NONE, |v, s| v.worst(&s.between_samples)),
            );
            runs.reasons
                .push(match (&outcome.failure, &outcome.sample_error) {
                    (_, Some(SampleError::Infeasible { relieved_by, .. })) => {
                        Some(format!("infeasible:{}", relieved_by.join("+")))
                    }
                    (_, Some(SampleError::SolverFailed { status, .. })) => {
                        Some(format!("solver_failed:{status}"))
                    }
                    (Some(f), _) => Some(f.kind().to_string()),
                    (None, _) => (!trial.back(outcome.final_error_norm(), outcome.steps.len()))
                        .then(|| "not_returned".to_string()),
                });
        }
        runs
    }

    /// The LQR from the trial's start (point foot: its ZMP is at the ankle): why it failed
    /// (`no_design` where it could not be designed), and its last error over |x*|.
    fn lqr(&self, trial: &Trial<'_>) -> (Option<String>, Option<f64>) {
        let Ok(lqr) = &self.lqr else {
            return (Some("no_design".to_string()), None);
        };
        let run = run_lqr(
            &PoincareMap::new(&self.lqr_plant),
            lqr,
            trial.x0,
            trial.steps,
            None,
        );
        let ratio = trial.ratio(
            run.failure.is_some(),
            run.steps.len(),
            run.final_error_norm(),
        );
        let reason = match &run.failure {
            Some(f) => Some(f.kind().to_string()),
            None => (!trial.back(run.final_error_norm(), run.steps.len()))
                .then(|| "not_returned".to_string()),
        };
        (reason, ratio)
    }

    /// The points `shard` owns, in parallel; `progress` gets the number done.
    pub fn points(
        &self,
        search: &RegionsSearch,
        shard: crate::experiments::shard::Shard,
        progress: &(dyn Fn(usize) + Sync),
    ) -> Vec<Point> {
        use rayon::prelude::*;
        use std::sync::atomic::{AtomicUsize, Ordering};
        let done = AtomicUsize::new(0);
        let owned: Vec<(usize, usize)> = search
            .points()
            .into_iter()
            .enumerate()
            .filter(|(i, _)| shard.owns(*i))
            .map(|(_, p)| p)
            .collect();
        owned
            .par_iter()
            .map(|&(i, j)| {
                let p = self.point(search, i, j);
                progress(done.fetch_add(1, Ordering::Relaxed) + 1);
                p
            })
            .collect()
    }

    /// The closed-loop spectral radius of the LQR designed at the gait.
    pub fn lqr_spectral_radius(&self) -> Option<f64> {
        self.lqr
            .as_ref()
            .ok()
            .map(|l| l.closed_loop_spectral_radius)
    }

    /// The table from every point of the search.
    pub fn finish(&self, search: &RegionsSearch, points: &[Point]) -> Regions {
        finish(search, points, self.lqr_spectral_radius())
    }
}

/// The stages of a regions sweep (one: every start), for `--shard` and `stride merge`.
pub const REGIONS_STAGES: [&str; 1] = ["starts"];

/// The table from every point of the search (in any order), the LQR's closed-loop spectral
/// radius given: what [`RegionsSetup::finish`] makes, and `stride merge` from the shards'
/// points.
pub fn finish(
    search: &RegionsSearch,
    points: &[Point],
    lqr_spectral_radius: Option<f64>,
) -> Regions {
    let mut rows = Vec::new();
    for c in Controller::ALL {
        for (f, &foot) in search.feet.iter().enumerate() {
            for (i, &size) in search.sizes.iter().enumerate() {
                let mut row = RegionRow {
                    controller: c,
                    foot,
                    size,
                    runs: 0,
                    recovered: 0,
                    fraction: 0.0,
                    reasons: BTreeMap::new(),
                    median_final_error: None,
                    binding_unrecovered: (c == Controller::Constrained)
                        .then(BindingCounts::default),
                };
                let slot = match c {
                    Controller::FiniteTime => 0,
                    Controller::Constrained => 1 + f,
                    Controller::Lqr => 1 + search.feet.len(),
                };
                let mut ratios: Vec<f64> = points
                    .iter()
                    .filter(|p| p.size == i)
                    .filter_map(|p| p.final_ratio[slot])
                    .collect();
                ratios.sort_by(f64::total_cmp);
                row.median_final_error = ratios.get(ratios.len() / 2).copied();
                for p in points.iter().filter(|p| p.size == i) {
                    let o = match c {
                        Controller::FiniteTime => &p.finite_time[f],
                        Controller::Constrained => &p.constrained[f],
                        Controller::Lqr => &p.lqr,
                    };
                    row.runs += 1;
                    match o {
                        None => row.recovered += 1,
                        Some(why) => {
                            *row.reasons.entry(why.clone()).or_default() += 1;
                            if let Some(b) = &mut row.binding_unrecovered {
                                *b = b.plus(&p.binding[f]);
                            }
                        }
                    }
                }
                row.fraction = if row.runs > 0 {
                    row.recovered as f64 / row.runs as f64
                } else {
                    0.0
                };
                rows.push(row);
            }
        }
    }
    let per_foot = |f: usize| {
        points
            .iter()
            .fold((BindingCounts::default(), Violations::NONE), |(b, v), p| {
                (b.plus(&p.binding[f]), v.worst(&p.between_samples[f]))
            })
    };
    // no sample, no worst violation (rather than −∞)
    let (binding, between_samples) = (0..search.feet.len())
        .map(per_foot)
        .map(|(b, v)| (b, (b.samples > 0).then_some(v)))
        .unzip();
    Regions {
        search: search.clone(),
        rows,
        binding,
        between_samples,
        constrained_settings: search.settings(search.feet[0]),
        lqr_spectral_radius,
        runs: points.len() * (2 + search.feet.len()),
    }
}

/// The whole search on this machine.
pub fn regions<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    setup: &RegionsSetup<R, NS, US, NF, UF>,
    search: &RegionsSearch,
    progress: impl Fn(usize) + Sync,
) -> Regions
where
    R: Robot<NS, US, NF, UF>,
{
    let points = setup.points(search, crate::experiments::shard::Shard::WHOLE, &progress);
    setup.finish(search, &points)
}
/// One start of the regions: the state, the steps each controller runs, and what counts as
/// back (within `tolerance` of |x*| = `norm` after every step).
struct Trial<'a> {
    x0: &'a [f64],
    steps: usize,
    norm: f64,
    tolerance: f64,
}

impl Trial<'_> {
    /// Whether a run that took `done` steps ended back near the gait (its last error `last`).
    fn back(&self, last: f64, done: usize) -> bool {
        done == self.steps && last.is_finite() && last <= self.tolerance * self.norm
    }

    /// A run's last error over |x*|, where it took every step without failing.
    fn ratio(&self, failed: bool, done: usize, last: f64) -> Option<f64> {
        (!failed && done == self.steps).then_some(last / self.norm)
    }
}

/// The constrained controller's runs from one start, one per foot.
#[derive(Default)]
struct ConstrainedRuns {
    reasons: Vec<Option<String>>,
    ratios: Vec<Option<f64>>,
    binding: Vec<BindingCounts>,
    between_samples: Vec<Violations>,
}

/// A [`RegionsSetup`] of one robot behind an object-safe trait: what `stride regions` asks
/// of it (implemented for every robot's [`RegionsSetup`]).
pub trait RegionsExperiments: Sync {
    /// [`RegionsSetup::point`].
    fn point(&self, search: &RegionsSearch, size: usize, direction: usize) -> Point;
    /// [`RegionsSetup::lqr_spectral_radius`].
    fn lqr_spectral_radius(&self) -> Option<f64>;
    /// [`regions`]: the whole search on this machine.
    fn regions(&self, search: &RegionsSearch, progress: &(dyn Fn(usize) + Sync)) -> Regions;
}

impl<R, const NS: usize, const US: usize, const NF: usize, const UF: usize> RegionsExperiments
    for RegionsSetup<R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    fn point(&self, search: &RegionsSearch, size: usize, direction: usize) -> Point {
        RegionsSetup::point(self, search, size, direction)
    }
    fn lqr_spectral_radius(&self) -> Option<f64> {
        RegionsSetup::lqr_spectral_radius(self)
    }
    fn regions(&self, search: &RegionsSearch, progress: &(dyn Fn(usize) + Sync)) -> Regions {
        regions(self, search, progress)
    }
}
