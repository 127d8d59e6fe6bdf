//! `stride reproduce`: every experiment of the paper on a robot (the paper's by default), in one
//! call, as typed [`Results`] (`results.json`), with its figures ([`plots`], drawn with
//! [`crate::paper::figures`]), two animations, the time series the figures draw ([`Traces`],
//! `traces.json`) and `report.md` ([`crate::paper::report`], rendered from the typed results).
//! [`redraw`] draws one figure or the report again from those saved files.
//!
//! The parts, in order, one function each: the default gait and its family; the passive run
//! from a small deviation; the finite-time controller from 1 %, 4 % and 8 % (10 steps each);
//! the event-based LQR from the same starts; then, in parallel, the threshold for a 30 cm foot,
//! the regions of attraction of both controllers, and the gain search (Fig. 2) under the model
//! file's `model_error` (for the paper's robot: thighs 10 % heavier than the controller
//! believes) with the same curves for the exact model. `quick` coarsens the gain search
//! (one-gain curves only, no grids), the gait family, the threshold sweep and the region
//! bisection; the numbers of the controlled cases are the same.

use super::cases::base_options;
pub use super::cases::{pct, CASES, CASE_STEPS, PASSIVE_DEVIATION, THRESHOLD_FOOT};
pub use super::results::{Results, Traces};
use super::{plots, results, sensitivity};

use super::PaperError;
use crate::active::optimize::Start;
use crate::control::ftc::{ground_reaction, ControlledRun, FiniteTime};
use crate::control::lqr::{lqr_region_json, LqrSettings, LqrSetup, RegionOptions};
use crate::experiments::controlled::{
    foot_objective, model_error, threshold, tune, CurvePoint, FtcOptions, Methods, Setup, Tune,
};
use crate::gaits::passive_run::run_passive;
use crate::gaits::poincare::{Gait, PoincareMap, SearchOptions};
use crate::model::phase::{Event, Phase};
use crate::model::registry::ModelEntry;
use crate::model::robot::Robot;
use crate::paper::figures::{self, AnimationPoints};
use crate::sim::deviation::{deviated_starts, Direction};
use crate::sim::hybrid::{Hybrid, PhaseKind};
use crate::sim::trajectory::{Row, Trajectory};
use results::*;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What a reproduction wrote and how long it took.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Summary {
    /// The output directory.
    pub out_dir: PathBuf,
    /// Every file written (figures as SVG and PNG, animations, results.json, traces.json, report.md).
    pub files: Vec<PathBuf>,
    /// Wall time of the whole run, s.
    pub seconds: f64,
    /// Wall time of each part, s.
    pub parts: Vec<(String, f64)>,
    /// Whether this was the `--quick` run.
    pub quick: bool,
}

/// A gait as JSON ([`GaitRecord`]), its fixed point keyed by the section state's `names`.
pub fn gait_json_named(g: &Gait, names: &[String], weight: f64) -> Value {
    json!(GaitRecord::new(g, names, weight))
}

/// A typed record from a JSON value the library wrote: a missing field is an error naming it.
fn typed<T: serde::de::DeserializeOwned>(what: &'static str, v: Value) -> Result<T, PaperError> {
    serde_json::from_value(v).map_err(|source| PaperError::Json { what, source })
}

/// Splits points at non-finite coordinates into pieces, each thinned to at most
/// [`figures::MAX_POINTS`] as the figures draw them.
pub fn pieces(points: &[(f64, f64)]) -> Pieces {
    split(points).iter().map(|p| figures::thin(p)).collect()
}

/// Splits points at non-finite coordinates into pieces.
fn split(points: &[(f64, f64)]) -> Pieces {
    let mut out: Pieces = vec![Vec::new()];
    for &(x, y) in points {
        if x.is_finite() && y.is_finite() {
            out.last_mut().map(|p| p.push([x, y]));
        } else if out.last().is_some_and(|p| !p.is_empty()) {
            out.push(Vec::new());
        }
    }
    out.retain(|p| !p.is_empty());
    out
}

struct Timer {
    t0: Instant,
    last: Instant,
    parts: Vec<(String, f64)>,
}

impl Timer {
    fn new() -> Timer {
        let now = Instant::now();
        Timer {
            t0: now,
            last: now,
            parts: Vec::new(),
        }
    }
    fn start(&mut self, what: &str) {
        eprintln!("[{:>5.1} s] {what} ...", self.t0.elapsed().as_secs_f64());
    }
    fn done(&mut self, what: &str) {
        let now = Instant::now();
        self.parts
            .push((what.to_string(), (now - self.last).as_secs_f64()));
        self.last = now;
    }
}

fn write(files: &mut Vec<PathBuf>, path: PathBuf, text: &str) -> Result<(), PaperError> {
    if let Err(source) = std::fs::write(&path, text) {
        return Err(PaperError::Write { path, source });
    }
    files.push(path);
    Ok(())
}

fn json_text(what: &'static str, v: &impl serde::Serialize) -> Result<String, PaperError> {
    // through a `Value`: its maps are sorted, so every object's keys come in a stable order
    let json = |source| PaperError::Json { what, source };
    let v = serde_json::to_value(v).map_err(json)?;
    serde_json::to_string_pretty(&v).map_err(json)
}

// --- the model and the gait family -------------------------------------------------------------

fn model_section<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    entry: &ModelEntry,
    plant: &Hybrid<R, NS, US, NF, UF>,
    error: &[(String, f64)],
) -> ModelSection
where
    R: Robot<NS, US, NF, UF>,
{
    ModelSection {
        name: entry.name.to_string(),
        file: entry.file.to_string(),
        params: entry
            .param_names
            .iter()
            .zip(entry.param_defaults.iter())
            .map(|(n, v)| (n.to_string(), *v))
            .collect(),
        total_mass: plant.total_mass(),
        weight: plant.total_mass() * plant.gravity(),
        model_error: error
            .iter()
            .map(|(name, value)| NamedValue {
                name: name.clone(),
                value: *value,
            })
            .collect(),
    }
}

fn family_section<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    map: &PoincareMap<'_, R, NS, US, NF, UF>,
    gait: &Gait,
    weight: f64,
    quick: bool,
    methods: Methods,
) -> Result<FamilySection, PaperError>
where
    R: Robot<NS, US, NF, UF>,
{
    let dv = if quick { 0.25 } else { 0.1 };
    let opts = SearchOptions {
        jacobian: methods.jacobian,
        ..SearchOptions::default()
    };
    let fam = map.family_through(gait, dv, &opts, |_| {});
    let (lo, hi) = fam.range();
    let names = map.names();
    Ok(FamilySection {
        range: [lo, hi],
        low_end: family_end(fam.low_end),
        high_end: family_end(fam.high_end),
        dv,
        gaits: fam
            .gaits
            .iter()
            .map(|g| GaitRecord::new(g, &names, weight))
            .collect(),
    })
}

// --- the passive runs --------------------------------------------------------------------------

/// The passive runs: the periodic gait (4 steps, for its animation and reference curves) and the
/// run from [`PASSIVE_DEVIATION`] under the simulator's contact check.
struct PassiveRuns<'m, R, const NS: usize, const US: usize, const NF: usize, const UF: usize>
where
    R: Robot<NS, US, NF, UF>,
{
    section: PassiveSection,
    gait_traj: Trajectory<'m, R, NS, US, NF, UF>,
    dev_traj: Trajectory<'m, R, NS, US, NF, UF>,
}

fn passive_runs<'m, R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    map: &PoincareMap<'_, R, NS, US, NF, UF>,
    model: &'m R::Model,
    gait: &Gait,
    methods: Methods,
) -> Result<PassiveRuns<'m, R, NS, US, NF, UF>, PaperError>
where
    R: Robot<NS, US, NF, UF>,
{
    let mut gait_traj = Trajectory::<R, NS, US, NF, UF>::new(model, 6);
    let _ = run_passive(map, &gait.x, &gait.x, 4, &mut gait_traj);
    let mut dev_traj = Trajectory::<R, NS, US, NF, UF>::new(model, 6);
    let x_dev = deviated_starts(&gait.x, PASSIVE_DEVIATION, &Direction::Scale).remove(0);
    // the contact check of the simulator (1 % of the weight) applies to the passive run
    let mut checked = Hybrid::<R, NS, US, NF, UF>::new(model.clone());
    checked.integrator = methods.integrator;
    let checked_map = PoincareMap::new(&checked);
    let run = run_passive(&checked_map, &x_dev, &gait.x, 20, &mut dev_traj);
    let section = PassiveSection {
        deviation: PASSIVE_DEVIATION,
        start_error_norm: run.start_error_norm,
        steps: run.steps.iter().map(PassiveStep::from).collect(),
        failure: run.failure.clone(),
        steps_completed: run.steps.len(),
        growth_per_step: run
            .steps
            .windows(2)
            .map(|w| w[1].error_norm / w[0].error_norm)
            .collect(),
    };
    Ok(PassiveRuns {
        section,
        gait_traj,
        dev_traj,
    })
}

// --- the finite-time controller, 1 / 4 / 8 % -----------------------------------------------------

/// A controlled case with the field names of `stride ftc --json`; every step is kept and
/// `zmp_left_foot` marks the stances whose ZMP leaves the model's foot (`stride ftc` stops its
/// report at the first of them; here the run goes on, so the recovery can be seen).
fn ftc_case<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    setup: &Setup<R, NS, US, NF, UF>,
    run: &ControlledRun<NS, US>,
    deviation: f64,
) -> Result<FtcCase, PaperError>
where
    R: Robot<NS, US, NF, UF>,
{
    let steps = run
        .steps
        .iter()
        .map(|s| {
            let mut v = setup.report_json(s);
            v["zmp_left_foot"] = json!(s.zmp_left_foot(setup.foot));
            typed("finite-time step", v)
        })
        .collect::<Result<Vec<FtcStep>, PaperError>>()?;
    let first_stance = match run.steps.first() {
        None => None,
        Some(s) => {
            let mut peak_inputs = std::collections::BTreeMap::new();
            for (i, name) in R::Stance::INPUTS.iter().enumerate() {
                let key = format!("max_abs_{}", name.to_lowercase());
                // a peak that is not a number would be `null` in the JSON
                let v = s
                    .max_abs_inputs
                    .get(i)
                    .copied()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| PaperError::MissingInput {
                        key: key.clone(),
                        input: name,
                    })?;
                peak_inputs.insert(key, v);
            }
            Some(FirstStance {
                zmp_min: s.zmp_min,
                zmp_max: s.zmp_max,
                foot_length: s.foot_length,
                min_normal_force: s.min_normal_force,
                contact_feasible: s.contact_feasible,
                peak_inputs,
            })
        }
    };
    Ok(FtcCase {
        deviation,
        start_error_norm: run.start_error_norm,
        steps,
        failure: run.failure.clone(),
        steps_completed: run.steps.len(),
        first_zmp_left_foot_step: run
            .steps
            .iter()
            .find(|s| s.zmp_left_foot(setup.foot))
            .map(|s| s.step),
        all_converged: run.steps.iter().all(|s| s.converged),
        final_touchdown_error_norm: run.steps.last().map(|s| s.touchdown_error_norm),
        first_stance,
    })
}

fn ftc_section<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    setup: &Setup<R, NS, US, NF, UF>,
    plant: &Hybrid<R, NS, US, NF, UF>,
) -> Result<(FtcSection, Vec<ControlledRun<NS, US>>), PaperError>
where
    R: Robot<NS, US, NF, UF>,
{
    use rayon::prelude::*;
    let runs: Vec<ControlledRun<NS, US>> = CASES
        .par_iter()
        .map(|p| {
            let x0 = &deviated_starts(&setup.gait.x, *p, &Direction::Scale)[0];
            setup.run(plant, x0, CASE_STEPS)
        })
        .collect();
    let cases = runs
        .iter()
        .zip(CASES)
        .map(|(r, p)| ftc_case(setup, r, p))
        .collect::<Result<Vec<_>, PaperError>>()?;
    let mut controller: ControllerSettings = typed("ftc settings", setup.settings(0.0, &[]))?;
    controller.rest.remove("deviation");
    let settings = FtcSettings {
        steps: CASE_STEPS,
        deviation: CASES.to_vec(),
        controller,
    };
    Ok((FtcSection { settings, cases }, runs))
}

/// The paper's experiments on an active gait: the finite-time controller's 1 / 4 / 8 % cases
/// (with their first stances' traces for the figures), the 30 cm threshold, the LQR's region
/// about the gait (or why there is none) and the three controllers' regions.
fn active_section<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    run: &RunSettings,
    start: &Start,
) -> Result<(ActiveSection, Vec<CaseTrace>), PaperError>
where
    R: Robot<NS, US, NF, UF>,
{
    let RunSettings {
        entry,
        quick,
        regions_directions,
        methods,
    } = *run;
    let setup = Setup::<R, NS, US, NF, UF>::from_options(
        entry,
        &FtcOptions {
            active: Some(start.clone()),
            ..base_options(methods)
        },
    )?;
    let plant = setup.plant();
    let (ftc, runs) = ftc_section(&setup, &plant)?;
    let traces = runs.iter().map(case_trace).collect();
    let threshold = threshold_section::<R, NS, US, NF, UF>(entry, quick, methods, Some(start))?;
    // the LQR about the active gait (its schedule corrected per step), or why it cannot be
    let settings = LqrSettings {
        linearization: methods.jacobian,
        integrator: methods.integrator,
        ..LqrSettings::for_robot::<R, NS, US, NF, UF>(start.x.len(), 1)
    };
    let values = entry.param_defaults.to_vec();
    let (lqr_region, lqr_skipped) =
        match LqrSetup::<R, NS, US, NF, UF>::about(entry, &values, None, Some(start), &settings) {
            Ok(lqr) => (Some(region_section(&lqr, quick)?), None),
            Err(reason) => (None, Some(reason.to_string())),
        };
    let regions = regions_section::<R, NS, US, NF, UF>(
        entry,
        quick,
        regions_directions,
        methods,
        Some(start),
    )?;
    let s = &start.schedule;
    let m = s.stance_inputs;
    let peak_schedule = <R::Stance as Phase<NS, US>>::INPUTS
        .iter()
        .enumerate()
        .filter(|(i, _)| *i < m)
        .map(|(i, name)| {
            let peak = (0..s.nodes)
                .map(|k| s.stance[k * m + i].abs())
                .fold(0.0, f64::max);
            (name.to_string(), peak)
        })
        .collect();
    let section = ActiveSection {
        speed: setup.gait.step.speed,
        stance_duration: setup.gait.step.stance_duration,
        flight_duration: setup.gait.step.flight_duration,
        peak_schedule,
        ftc,
        threshold,
        lqr_region,
        lqr_skipped,
        regions,
    };
    Ok((section, traces))
}

/// A finite-time-controlled run recorded in world coordinates (as `run_controlled` runs it,
/// without disturbances), with the ZMP's world x per row (NaN in flight or where N is small).
fn ftc_trajectory<'m, R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    setup: &Setup<R, NS, US, NF, UF>,
    plant: &Hybrid<R, NS, US, NF, UF>,
    traj_model: &'m R::Model,
    x0: &[f64],
    steps: usize,
) -> (Trajectory<'m, R, NS, US, NF, UF>, Vec<f64>)
where
    R: Robot<NS, US, NF, UF>,
{
    let map = PoincareMap::new(plant);
    let weight = plant.total_mass() * plant.gravity();
    let ankle = R::ROLES.ankle_torque;
    let (mut q, mut qd) = map.state(x0);
    let mut traj = Trajectory::new(traj_model, 6);
    let mut zmp = Vec::new();
    let (mut origin, mut t0) = (0.0, 0.0);
    for _ in 0..steps {
        let mut ctrl = FiniteTime::start(
            &setup.reference,
            &setup.controller_model,
            &setup.gains,
            &q,
            &qd,
        );
        let from = traj.rows.len();
        let Ok(s) = plant.step(q, qd, &mut ctrl, origin, t0, &mut traj) else {
            break;
        };
        for r in &traj.rows[from..] {
            let z = match (r.phase, ankle) {
                (PhaseKind::Stance, Some(a)) => {
                    let qs = nalgebra::SVector::<f64, NS>::from_column_slice(&r.q);
                    let qds = nalgebra::SVector::<f64, NS>::from_column_slice(&r.qd);
                    let u = ctrl.signals(r.t - t0, &qs, &qds).u;
                    let qdd = plant
                        .stance_acceleration(&qs, &qds, &u)
                        .unwrap_or(nalgebra::SVector::from_element(f64::NAN));
                    let (n, _) = ground_reaction(plant, &qs, &qds, &qdd);
                    if n >= setup.zmp.min_normal_fraction * weight {
                        origin + u[a] / n
                    } else {
                        f64::NAN
                    }
                }
                _ => f64::NAN,
            };
            zmp.push(z);
        }
        t0 += s.stance_duration + s.flight_duration;
        origin += s.step_vector.x;
        (q, qd) = s.next;
        traj.touchdown();
    }
    (traj, zmp)
}

// --- the event-based LQR -----------------------------------------------------------------------

/// The LQR design and its runs: with the contact enforced (as `stride lqr`), and not enforced
/// (the ground may pull), as the paper's Fig. 15 shows them diverging, with their trajectories.
struct LqrRuns<'m, R, const NS: usize, const US: usize, const NF: usize, const UF: usize>
where
    R: Robot<NS, US, NF, UF>,
{
    section: LqrSection,
    setup: LqrSetup<R, NS, US, NF, UF>,
    free_trajs: Vec<Trajectory<'m, R, NS, US, NF, UF>>,
}

/// An LQR case with the contact enforced, as `stride lqr --json` runs it (the plant of the
/// setup, a deviation along x*), without the design, which the LQR section holds once.
fn lqr_case<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    setup: &LqrSetup<R, NS, US, NF, UF>,
    deviation: f64,
) -> Result<LqrCase, PaperError>
where
    R: Robot<NS, US, NF, UF>,
{
    let plant = setup.plant();
    let map = PoincareMap::new(&plant);
    let x0 = deviated_starts(&setup.gait.x, deviation, &Direction::Scale).remove(0);
    let run = crate::control::lqr::run_lqr(&map, &setup.lqr, &x0, CASE_STEPS, None);
    let mut settings = setup.settings_json(Some(deviation), &Direction::Scale);
    settings["steps"] = json!(CASE_STEPS);
    let rest: Rest = [
        ("start".to_string(), json!(run.start)),
        ("fixed_point".to_string(), json!(setup.gait.x)),
        ("u_names".to_string(), json!(setup.lqr.param.names())),
    ]
    .into_iter()
    .collect();
    Ok(LqrCase {
        deviation,
        start_error_norm: run.start_error_norm,
        final_error_norm: run.final_error_norm(),
        failure: run.failure.clone(),
        failed_u: run.failed_u.clone(),
        steps: run.steps,
        settings: typed("lqr settings", settings)?,
        rest,
    })
}

fn lqr_runs<'m, R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    entry: &'static ModelEntry,
    model: &'m R::Model,
    gait: &Gait,
    methods: Methods,
) -> Result<Result<LqrRuns<'m, R, NS, US, NF, UF>, crate::control::ControlError>, PaperError>
where
    R: Robot<NS, US, NF, UF>,
{
    let values = entry.param_defaults.to_vec();
    let settings = LqrSettings {
        linearization: methods.jacobian,
        integrator: methods.integrator,
        ..LqrSettings::for_robot::<R, NS, US, NF, UF>(gait.x.len(), 1)
    };
    // a robot whose section map the LQR cannot stabilize has no LQR sections (its reason
    // is kept in `lqr_skipped`); every other error is the run's
    let setup = match LqrSetup::<R, NS, US, NF, UF>::new(entry, &values, None, &settings) {
        Ok(setup) => setup,
        Err(reason) => return Ok(Err(reason)),
    };
    let cases = CASES
        .iter()
        .map(|&p| lqr_case(&setup, p))
        .collect::<Result<Vec<_>, _>>()?;
    let mut free_robot = Hybrid::<R, NS, US, NF, UF>::new(model.clone()).without_contact_check();
    free_robot.integrator = methods.integrator;
    let free_map = PoincareMap::new(&free_robot);
    let mut free = Vec::new();
    let mut free_trajs = Vec::new();
    for p in CASES {
        let mut tr = Trajectory::<R, NS, US, NF, UF>::new(model, 6);
        let x0 = deviated_starts(&gait.x, p, &Direction::Scale).remove(0);
        let run =
            crate::control::lqr::run_lqr(&free_map, &setup.lqr, &x0, CASE_STEPS, Some(&mut tr));
        free.push(LqrFreeCase {
            deviation: p,
            start_error_norm: run.start_error_norm,
            steps: run.steps.clone(),
            failure: run.failure.clone(),
            failed_u: run.failed_u.clone(),
            final_error_norm: run.final_error_norm(),
            steps_completed: run.steps.len(),
            min_normal_force: run
                .steps
                .iter()
                .map(|s| s.min_normal_force)
                .reduce(f64::min),
        });
        free_trajs.push(tr);
    }
    let section = LqrSection {
        design: typed("lqr design", setup.design_json())?,
        settings: typed("lqr settings", setup.settings_json(None, &Direction::Scale))?,
        u_names: setup.lqr.param.names(),
        cases,
        cases_contact_not_enforced: free,
    };
    Ok(Ok(LqrRuns {
        section,
        setup,
        free_trajs,
    }))
}

// --- threshold, regions, gain search (the long parts, in parallel) ------------------------------

/// The one-gain-at-a-time gains around `center`: ±`half` in steps of `step`.
fn curve_gains(center: &[f64], half: f64, step: f64) -> Vec<(usize, Vec<f64>)> {
    let n = (half / step).round() as i64;
    let mut out = Vec::new();
    for j in 0..center.len() {
        for k in -n..=n {
            let mut g = center.to_vec();
            g[j] = center[j] + k as f64 * step;
            if g[j] > 0.0 {
                out.push((j, g));
            }
        }
    }
    out
}

fn eval_curves<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    setup: &Setup<R, NS, US, NF, UF>,
    gains: &[(usize, Vec<f64>)],
    deviation: f64,
    steps: usize,
    bar: &indicatif::ProgressBar,
) -> Vec<CurvePoint>
where
    R: Robot<NS, US, NF, UF>,
{
    use rayon::prelude::*;
    let plant = setup.plant();
    let x0 = deviated_starts(&setup.gait.x, deviation, &Direction::Scale).remove(0);
    gains
        .par_iter()
        .map(|(j, g)| {
            let v = foot_objective(setup, &plant, &x0, steps, g);
            bar.inc(1);
            CurvePoint {
                gain: *j,
                value: g[*j],
                foot_length: v,
            }
        })
        .collect()
}

fn spread(points: &[CurvePoint]) -> f64 {
    let finite: Vec<f64> = points
        .iter()
        .map(|c| c.foot_length)
        .filter(|v| v.is_finite())
        .collect();
    finite.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
        - finite.iter().cloned().fold(f64::INFINITY, f64::min)
}

/// The reduced search of `--quick`: the one-gain curves around the default gains (the
/// paper's for its robot; coarse steps), the best point on them taken as the optimum; no grids.
fn quick_tune<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    setup: &Setup<R, NS, US, NF, UF>,
    deviation: f64,
    steps: usize,
    bar: &indicatif::ProgressBar,
) -> Tune
where
    R: Robot<NS, US, NF, UF>,
{
    let t0 = Instant::now();
    let paper = setup.gains.k();
    let gains = curve_gains(&paper, 60.0, 20.0);
    let curves = eval_curves(setup, &gains, deviation, steps, bar);
    let (mut best, mut best_f) = (paper.clone(), f64::INFINITY);
    let mut paper_f = f64::NAN;
    for ((_, g), c) in gains.iter().zip(&curves) {
        if c.foot_length < best_f {
            best_f = c.foot_length;
            best = g.clone();
        }
        if *g == paper {
            paper_f = c.foot_length;
        }
    }
    Tune {
        best_gains: best,
        best_foot_length: best_f,
        paper_foot_length: paper_f,
        coarse_spread: spread(&curves),
        runs: curves.len(),
        seconds: t0.elapsed().as_secs_f64(),
        curves,
    }
}

fn bar(len: u64, what: &str) -> indicatif::ProgressBar {
    let b = indicatif::ProgressBar::new(len);
    if let Ok(style) =
        indicatif::ProgressStyle::with_template("  {msg:<28} {bar:30} {pos}/{len}, {elapsed}")
    {
        b.set_style(style);
    }
    b.set_message(what.to_string());
    b
}

fn threshold_section<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    entry: &'static ModelEntry,
    quick: bool,
    methods: Methods,
    active: Option<&Start>,
) -> Result<ThresholdSection, PaperError>
where
    R: Robot<NS, US, NF, UF>,
{
    let setup = Setup::<R, NS, US, NF, UF>::from_options(
        entry,
        &FtcOptions {
            foot: Some(THRESHOLD_FOOT),
            steps: 2,
            active: active.cloned(),
            ..base_options(methods)
        },
    )?;
    let (sweep_step, resolution) = if quick { (0.01, 1e-4) } else { (0.005, 1e-5) };
    let t0 = Instant::now();
    let thr = threshold(
        &setup,
        THRESHOLD_FOOT,
        2,
        0.10,
        sweep_step,
        resolution,
        |_| {},
    );
    Ok(ThresholdSection {
        threshold: thr.threshold,
        threshold_contact_feasible: thr.threshold_contact_feasible,
        spline_estimate: thr.spline_estimate,
        sweep: thr.sweep.iter().map(SweepRecord::from).collect(),
        runs: thr.runs,
        seconds: t0.elapsed().as_secs_f64(),
        settings: ThresholdSettings {
            sweep_step,
            resolution,
            steps: 2,
            controller: typed("threshold settings", setup.settings(0.0, &[]))?,
        },
    })
}

fn region_section<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    lqr: &LqrSetup<R, NS, US, NF, UF>,
    quick: bool,
) -> Result<RegionSection, PaperError>
where
    R: Robot<NS, US, NF, UF>,
{
    let opts = if quick {
        RegionOptions {
            steps: 10,
            resolution: 1e-3,
            ..RegionOptions::default()
        }
    } else {
        RegionOptions::default()
    };
    typed("regions", lqr_region_json(lqr, &Direction::Scale, &opts))
}

/// Random directions per deviation size of `stride reproduce`'s regions section (1–6 %, both
/// feet): ten, so that the whole reproduction stays about a minute on 2 cores. The issue's
/// sweep of 100 directions per size (`--regions-directions 100`, or `stride regions`, whose
/// default it is) takes about 16–22 minutes there.
pub const REGIONS_DIRECTIONS: usize = 10;

/// The sizes, directions and feet of the regions section: the full run measures 1–6 % over
/// `directions` (default [`REGIONS_DIRECTIONS`]); `--quick` 2 and 6 % over 6 (about 8 s on
/// 2 cores) unless `directions` is given.
fn regions_search(
    quick: bool,
    directions: Option<usize>,
) -> crate::experiments::regions::RegionsSearch {
    let sizes = if quick {
        vec![0.02, 0.06]
    } else {
        vec![0.01, 0.02, 0.03, 0.04, 0.05, 0.06]
    };
    let mut search = crate::experiments::regions::RegionsSearch::new(sizes, vec![0.25, 0.30]);
    search.directions = directions.unwrap_or(if quick { 6 } else { REGIONS_DIRECTIONS });
    search
}

fn regions_section<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    entry: &'static ModelEntry,
    quick: bool,
    directions: Option<usize>,
    methods: Methods,
    active: Option<&Start>,
) -> Result<RegionsSection, PaperError>
where
    R: Robot<NS, US, NF, UF>,
{
    let t0 = std::time::Instant::now();
    let values = entry.params_with(&[])?;
    let setup = crate::experiments::regions::RegionsSetup::<R, NS, US, NF, UF>::new(
        &values, methods, active,
    )?;
    let search = regions_search(quick, directions);
    let regions = crate::experiments::regions::regions(&setup, &search, |_| {});
    let list = |v: &[f64], k: f64| {
        v.iter()
            .map(|x| format!("{}", (x * k * 1e6).round() / 1e6))
            .collect::<Vec<_>>()
            .join(",")
    };
    Ok(RegionsSection {
        command: format!(
            "stride regions --sizes {} --directions {} --feet {} --seed {} --steps {}{}",
            list(&search.sizes, 100.0),
            search.directions,
            list(&search.feet, 1.0),
            search.seed,
            search.steps,
            if active.is_some() {
                " --active-gait GAIT.json"
            } else {
                ""
            }
        ),
        regions,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// The design map's grid: the spring stiffness k over 700 … 7000 N/m, log-spaced, 6 values
/// (3 with `--quick`), at the paper's speed; families continued in steps of 0.5 m/s, no
/// search of other branches at the target speed (`stride design` does it by default), but the
/// families branching off each family followed.
pub const DESIGN_MAP_RANGE: (f64, f64) = (700.0, 7000.0);

fn design_map_section<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    entry: &'static ModelEntry,
    target_speed: f64,
    quick: bool,
    methods: Methods,
) -> Option<Result<DesignMapSection, PaperError>>
where
    R: Robot<NS, US, NF, UF>,
{
    let k = entry.param_names.iter().position(|n| *n == "k")?;
    let t0 = std::time::Instant::now();
    let points = if quick { 3 } else { 6 };
    let o = crate::experiments::design::DesignOptions {
        target_speed,
        free: vec![("k".into(), DESIGN_MAP_RANGE)],
        points,
        params: Vec::new(),
        step: 0.5,
        branch_tries: 0,
        follow_branches: true,
        methods,
    };
    let report = match crate::experiments::design::design::<R, NS, US, NF, UF>(entry, &o, &|_| {}) {
        Ok(r) => r,
        Err(e) => return Some(Err(e.into())),
    };
    Some(Ok(DesignMapSection {
        command: format!(
            "stride design --speed {target_speed} --free k --range k={}..{} --points {points} --step 0.5 --branch-tries 0",
            DESIGN_MAP_RANGE.0, DESIGN_MAP_RANGE.1
        ),
        target_speed,
        free: "k".into(),
        unit: entry.param_units[k].to_string(),
        points: report
            .points
            .iter()
            .map(|p| DesignMapPoint {
                value: p.values[0],
                range: p.family.as_ref().map(|f| f.range),
                ends: p
                    .family
                    .as_ref()
                    .map(|f| [f.low_end.to_string(), f.high_end.to_string()]),
                gait_at_target: p.gait.is_some(),
                branches: p.branches.clone(),
            })
            .collect(),
        fastest_speed: report.fastest_speed,
        fastest_at: report.fastest_at.and_then(|v| v.first().copied()),
        seconds: t0.elapsed().as_secs_f64(),
    }))
}

/// Simulations of the gain search (for its progress bar).
fn tune_runs(center: &[f64], quick: bool) -> usize {
    let n = if quick {
        curve_gains(center, 60.0, 20.0).len()
    } else {
        2 * 3usize.pow(center.len() as u32)
            + curve_gains(&vec![300.0; center.len()], 60.0, 5.0).len()
    };
    2 * n
}

fn tune_section<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    entry: &'static ModelEntry,
    error: &[(String, f64)],
    quick: bool,
    bar: &indicatif::ProgressBar,
    methods: Methods,
) -> Result<TuneSection, PaperError>
where
    R: Robot<NS, US, NF, UF>,
{
    let err_setup = Setup::<R, NS, US, NF, UF>::from_options(
        entry,
        &FtcOptions {
            steps: 2,
            plant_params: error.to_vec(),
            ..base_options(methods)
        },
    )?;
    let exact_setup = Setup::<R, NS, US, NF, UF>::from_options(
        entry,
        &FtcOptions {
            steps: 2,
            ..base_options(methods)
        },
    )?;
    let tuned = if quick {
        quick_tune(&err_setup, 0.04, 2, bar)
    } else {
        tune(&err_setup, 0.04, 2, 30.0, 5.0, 60.0, &|k| bar.inc(k))
    };
    let gains: Vec<(usize, Vec<f64>)> = tuned
        .curves
        .iter()
        .map(|c| {
            let mut g = tuned.best_gains.clone();
            g[c.gain] = c.value;
            (c.gain, g)
        })
        .collect();
    let exact = eval_curves(&exact_setup, &gains, 0.04, 2, bar);
    let grids = format!("3^{}", 2 * NS);
    Ok(TuneSection {
        best_gains: tuned.best_gains.clone(),
        best_foot_length: tuned.best_foot_length,
        paper_foot_length: finite(tuned.paper_foot_length),
        coarse_spread: tuned.coarse_spread,
        runs: tuned.runs,
        seconds: tuned.seconds,
        curves: tuned.curves.iter().map(CurveRecord::from).collect(),
        flat: tuned.coarse_spread.abs() <= 1e-6 * tuned.best_foot_length.abs().max(1e-3),
        mode: if quick {
            format!(
                "quick: one-gain curves around the default gains (step 20, +-60), no {grids} grids"
            )
        } else {
            format!("full: {grids} grid at resolution 30 around the default gains, {grids} grid at 5 around the best, curves +-60 in steps of 5")
        },
        settings: typed("gain search settings", err_setup.settings(0.04, error))?,
        exact_spread: spread(&exact),
        exact_curves: exact.iter().map(CurveRecord::from).collect(),
    })
}

// --- traces and animations ----------------------------------------------------------------------

/// (q1, q̇1) of a trajectory, broken at each touchdown where the labels swap.
fn phase_pieces(rows: &[Row]) -> Pieces {
    let mut out = Vec::with_capacity(rows.len());
    let mut last = PhaseKind::Stance;
    for r in rows {
        if last == PhaseKind::Flight && r.phase == PhaseKind::Stance {
            out.push((f64::NAN, f64::NAN));
        }
        last = r.phase;
        out.push((r.q[0], r.qd[0]));
    }
    pieces(&out)
}

fn case_trace<const NS: usize, const US: usize>(run: &ControlledRun<NS, US>) -> CaseTrace {
    // every sample: the ZMP's extremes are in a few of them (lines are thinned when drawn)
    let s: Vec<_> = run.samples.iter().filter(|s| s.step == 1).collect();
    CaseTrace {
        t: s.iter().map(|x| x.t).collect(),
        q_err: s
            .iter()
            .map(|x| x.q_err.iter().copied().collect())
            .collect(),
        qd_err: s
            .iter()
            .map(|x| x.qd_err.iter().copied().collect())
            .collect(),
        u: s.iter().map(|x| x.u.iter().copied().collect()).collect(),
        zmp: split(&s.iter().map(|x| (x.t, x.zmp)).collect::<Vec<_>>()),
        normal: s.iter().map(|x| x.normal).collect(),
    }
}

/// (t, q1) of the periodic gait repeated over `t_end`.
fn repeated_gait_q1(gait: &Gait, rows: &[Row], t_end: f64) -> Pieces {
    let period = gait.step.stance_duration + gait.step.flight_duration;
    let one: Vec<&Row> = rows.iter().filter(|r| r.t <= period).collect();
    let mut v = Vec::new();
    let mut k = 0.0;
    while k * period < t_end {
        v.extend(one.iter().map(|r| (r.t + k * period, r.q[0])));
        k += 1.0;
    }
    pieces(&v)
}

/// The series the figures draw that `results.json` does not hold.
fn traces<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    gait: &Gait,
    passive: &PassiveRuns<'_, R, NS, US, NF, UF>,
    ftc_runs: &[ControlledRun<NS, US>],
    ftc_rows: &[&[Row]],
    lqr_rows: &[&[Row]],
) -> Traces
where
    R: Robot<NS, US, NF, UF>,
{
    let gait_rows = &passive.gait_traj.rows;
    let period = gait.step.stance_duration + gait.step.flight_duration;
    let one_period = gait_rows
        .iter()
        .position(|r| r.t > period)
        .unwrap_or(gait_rows.len());
    let dev_rows = &passive.dev_traj.rows;
    Traces {
        coordinates: R::Stance::COORDINATES
            .iter()
            .map(|c| c.to_string())
            .collect(),
        inputs: R::Stance::INPUTS.iter().map(|c| c.to_string()).collect(),
        cases: ftc_runs.iter().map(case_trace).collect(),
        lqr_phase: lqr_rows.iter().map(|rows| phase_pieces(rows)).collect(),
        ftc_phase: ftc_rows.iter().map(|rows| phase_pieces(rows)).collect(),
        passive_phase: phase_pieces(&gait_rows[..one_period]),
        passive_q1: pieces(&dev_rows.iter().map(|r| (r.t, r.q[0])).collect::<Vec<_>>()),
        gait_q1: repeated_gait_q1(gait, gait_rows, dev_rows.last().map_or(0.0, |r| r.t)),
        active_cases: Vec::new(),
    }
}

fn animations<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    out_dir: &Path,
    files: &mut Vec<PathBuf>,
    gait: &Gait,
    gait_rows: &[Row],
    ftc4: (&[Row], &[f64]),
    foot_length: f64,
) -> Result<Vec<AnimationEntry>, PaperError>
where
    R: Robot<NS, US, NF, UF>,
{
    let foot = R::ROLES.stance_foot;
    let points = AnimationPoints {
        hip: R::ROLES.fall_point,
        feet: [
            foot,
            R::Touchdown::RELABEL.get(foot).copied().unwrap_or(foot),
        ],
        com: R::ROLES.com,
    };
    // passive: no ankle torque, so the ZMP sits at the stance ankle
    let gait_zmp: Vec<f64> = gait_rows
        .iter()
        .map(|r| {
            if r.phase == PhaseKind::Stance {
                let (a1, a2) = (r.points[points.feet[0]], r.points[points.feet[1]]);
                if a1.y.abs() <= a2.y.abs() {
                    a1.x
                } else {
                    a2.x
                }
            } else {
                f64::NAN
            }
        })
        .collect();
    let passive_title = format!(
        "Passive periodic gait, {:.1} m/s (4 steps)",
        gait.step.speed
    );
    let html = figures::animation_html(&passive_title, gait_rows, &gait_zmp, points, foot_length);
    write(files, out_dir.join("animation_passive.html"), &html)?;
    let html = figures::animation_html(
        "Finite-time controller: recovery from a 4 % deviation (10 steps; red: the ZMP)",
        ftc4.0,
        ftc4.1,
        points,
        foot_length,
    );
    write(files, out_dir.join("animation_ftc_4pct.html"), &html)?;
    Ok(vec![
        AnimationEntry {
            file: "animation_passive.html".into(),
            title: "passive gait".into(),
        },
        AnimationEntry {
            file: "animation_ftc_4pct.html".into(),
            title: "controlled recovery from 4 %".into(),
        },
    ])
}

/// Writes `results.json` (sorted keys), `traces.json` (compact) and `report.md`.
fn write_results(
    out_dir: &Path,
    files: &mut Vec<PathBuf>,
    results: &Results,
    traces: &Traces,
) -> Result<(), PaperError> {
    write(
        files,
        out_dir.join("results.json"),
        &json_text("results.json", results)?,
    )?;
    let traces = serde_json::to_string(traces).map_err(|source| PaperError::Json {
        what: "traces.json",
        source,
    })?;
    write(files, out_dir.join("traces.json"), &traces)?;
    write(
        files,
        out_dir.join("report.md"),
        &crate::paper::report::render(results),
    )
}

// --- the whole run -------------------------------------------------------------------------------

/// What one `stride reproduce` run was asked for: the model and the run's options.
struct RunSettings {
    entry: &'static ModelEntry,
    quick: bool,
    regions_directions: Option<usize>,
    methods: Methods,
}

/// The sections found in parallel, each still with its own error: the threshold, the LQR
/// region (if there is an LQR design), the regions and the gain search.
struct Searches {
    threshold: Result<ThresholdSection, PaperError>,
    lqr_region: Result<Option<RegionSection>, PaperError>,
    regions: Result<RegionsSection, PaperError>,
    tune: Result<TuneSection, PaperError>,
}

/// The finite-time controller's trajectory (and ZMP) from each case's deviated start.
fn ftc_case_trajectories<
    'm,
    R,
    const NS: usize,
    const US: usize,
    const NF: usize,
    const UF: usize,
>(
    setup: &Setup<R, NS, US, NF, UF>,
    plant: &Hybrid<R, NS, US, NF, UF>,
    model: &'m R::Model,
    gait: &Gait,
) -> Vec<(Trajectory<'m, R, NS, US, NF, UF>, Vec<f64>)>
where
    R: Robot<NS, US, NF, UF>,
{
    CASES
        .iter()
        .map(|p| {
            let x0 = &deviated_starts(&gait.x, *p, &Direction::Scale)[0];
            ftc_trajectory(setup, plant, model, x0, CASE_STEPS)
        })
        .collect()
}

/// Runs the threshold, the LQR region of `lqr` (if any) and the regions alongside the gain
/// search around `center`, with a progress bar for the search.
fn searches<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    run: &RunSettings,
    error: &[(String, f64)],
    lqr: Option<&LqrSetup<R, NS, US, NF, UF>>,
    center: &[f64],
) -> Searches
where
    R: Robot<NS, US, NF, UF>,
{
    let RunSettings {
        entry,
        quick,
        regions_directions,
        methods,
    } = *run;
    let tune_bar = bar(tune_runs(center, quick) as u64, "gain search (runs)");
    let ((threshold, lqr_region, regions), tune) = rayon::join(
        || {
            (
                threshold_section::<R, NS, US, NF, UF>(entry, quick, methods, None),
                lqr.map(|l| region_section(l, quick)).transpose(),
                regions_section::<R, NS, US, NF, UF>(
                    entry,
                    quick,
                    regions_directions,
                    methods,
                    None,
                ),
            )
        },
        || tune_section::<R, NS, US, NF, UF>(entry, error, quick, &tune_bar, methods),
    );
    tune_bar.finish_and_clear();
    Searches {
        threshold,
        lqr_region,
        regions,
        tune,
    }
}

/// The traces of the passive runs, the finite-time controller's cases and the free LQR runs.
fn traces_of_runs<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    gait: &Gait,
    passive: &PassiveRuns<'_, R, NS, US, NF, UF>,
    ftc_runs: &[ControlledRun<NS, US>],
    ftc_trajs: &[(Trajectory<'_, R, NS, US, NF, UF>, Vec<f64>)],
    lqr: Option<&LqrRuns<'_, R, NS, US, NF, UF>>,
) -> Traces
where
    R: Robot<NS, US, NF, UF>,
{
    let ftc_rows: Vec<&[Row]> = ftc_trajs.iter().map(|(t, _)| t.rows.as_slice()).collect();
    let lqr_rows: Vec<&[Row]> = lqr
        .iter()
        .flat_map(|l| l.free_trajs.iter().map(|t| t.rows.as_slice()))
        .collect();
    traces::<R, NS, US, NF, UF>(gait, passive, ftc_runs, &ftc_rows, &lqr_rows)
}

/// Lists every figure in `results` and draws them all into `out_dir`, adding their files.
fn draw_figures(
    out_dir: &Path,
    files: &mut Vec<PathBuf>,
    results: &mut Results,
    traces: &Traces,
) -> Result<(), PaperError> {
    // the active gait's figures only where there is an active gait
    let active: &[plots::FigureSpec] = if results.active.is_some() {
        &plots::ACTIVE_FIGURES
    } else {
        &[]
    };
    results.figures = plots::FIGURES
        .iter()
        .chain(active)
        .map(|f| plots::entry(f, results))
        .collect();
    for f in plots::FIGURES.iter().chain(active) {
        files.extend((f.draw)(out_dir, results, traces)?);
    }
    Ok(())
}

/// The timer's parts so far and the seconds since it started.
fn timing_of(tm: &Timer) -> Timing {
    Timing {
        parts: tm
            .parts
            .iter()
            .map(|(part, seconds)| TimingPart {
                part: part.clone(),
                seconds: *seconds,
            })
            .collect(),
        seconds_before_report: tm.t0.elapsed().as_secs_f64(),
    }
}

/// Creates `out_dir` (if needed) and registers the figures' font.
fn prepare_out_dir(out_dir: &Path) -> Result<(), PaperError> {
    std::fs::create_dir_all(out_dir).map_err(|source| PaperError::CreateDir {
        path: out_dir.to_path_buf(),
        source,
    })?;
    figures::init_font()
}

/// The event-based LQR runs, or (if the design fails) why the LQR sections are skipped.
fn lqr_runs_or_skipped<'m, R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    run: &RunSettings,
    model: &'m R::Model,
    gait: &Gait,
) -> Result<(Option<LqrRuns<'m, R, NS, US, NF, UF>>, Option<String>), PaperError>
where
    R: Robot<NS, US, NF, UF>,
{
    Ok(
        match lqr_runs::<R, NS, US, NF, UF>(run.entry, model, gait, run.methods)? {
            Ok(runs) => (Some(runs), None),
            Err(reason) => (None, Some(reason.to_string())),
        },
    )
}

/// The design map at the paper's gait speed (none for a model without a parameter `k`).
fn paper_speed_design_map<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    run: &RunSettings,
) -> Result<Option<DesignMapSection>, PaperError>
where
    R: Robot<NS, US, NF, UF>,
{
    design_map_section::<R, NS, US, NF, UF>(
        run.entry,
        crate::paper::report::paper().gait_speed,
        run.quick,
        run.methods,
    )
    .transpose()
}

/// What the timer says while the threshold, regions and gain search run.
fn searches_title(quick: bool) -> &'static str {
    if quick {
        "threshold, regions and the reduced gain search"
    } else {
        "threshold, regions and the gain search"
    }
}

/// The animations of the passive gait (`gait_rows`) and of the 4 % case (`ftc_trajs[1]`), adding their files.
fn case_animations<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    out_dir: &Path,
    files: &mut Vec<PathBuf>,
    gait: &Gait,
    gait_rows: &[Row],
    ftc_trajs: &[(Trajectory<'_, R, NS, US, NF, UF>, Vec<f64>)],
    foot: f64,
) -> Result<Vec<AnimationEntry>, PaperError>
where
    R: Robot<NS, US, NF, UF>,
{
    let (tr4, z4) = &ftc_trajs[1];
    animations::<R, NS, US, NF, UF>(out_dir, files, gait, gait_rows, (&tr4.rows, z4), foot)
}

/// Records the timing in `results`, writes `results.json`, `traces.json` and `report.md`,
/// and sums the run up.
fn finish_run(
    out_dir: &Path,
    mut files: Vec<PathBuf>,
    mut results: Results,
    traces: &Traces,
    mut tm: Timer,
    quick: bool,
) -> Result<Summary, PaperError> {
    results.timing = timing_of(&tm);
    write_results(out_dir, &mut files, &results, traces)?;
    tm.done("results and report");
    let seconds = tm.t0.elapsed().as_secs_f64();
    eprintln!(
        "[{seconds:>5.1} s] wrote {} files to {}",
        files.len(),
        out_dir.display()
    );
    Ok(Summary {
        out_dir: out_dir.to_path_buf(),
        files,
        seconds,
        parts: tm.parts,
        quick,
    })
}

/// Runs everything and writes the figures, animations, `results.json`, `traces.json` and
/// `report.md` into `out_dir` (created if needed). `quick`: coarser gain search, family, sweep
/// and bisection. `regions_directions`: random directions per size of the regions section
/// (default [`REGIONS_DIRECTIONS`], 6 with `quick`). `methods`: the integrator and Jacobian
/// method of every simulation and search (`Methods::default()` for the paper's numbers).
pub fn reproduce<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    entry: &'static ModelEntry,
    out_dir: &Path,
    quick: bool,
    regions_directions: Option<usize>,
    methods: Methods,
    active: Option<&Start>,
) -> Result<Summary, PaperError>
where
    R: Robot<NS, US, NF, UF>,
{
    prepare_out_dir(out_dir)?;
    let mut tm = Timer::new();
    let mut files = Vec::new();
    let error = model_error::<R, NS, US, NF, UF>(entry);
    let run = RunSettings {
        entry,
        quick,
        regions_directions,
        methods,
    };

    tm.start("the default gait");
    let setup = Setup::<R, NS, US, NF, UF>::from_options(entry, &base_options(methods))?;
    let gait = setup.gait.clone();
    let plant = setup.plant();
    let model_sec = model_section(entry, &plant, &error);
    let weight = model_sec.weight;
    let map = PoincareMap::new(&plant);
    let gait_rec = GaitRecord::new(&gait, &map.names(), weight).with_floquet_modes(&gait);
    tm.done("gait");

    tm.start("the gait family");
    let family = family_section(&map, &gait, weight, quick, methods)?;
    tm.done("gait family");

    tm.start("passive runs");
    let model = plant.model.clone();
    let passive = passive_runs(&map, &model, &gait, methods)?;
    tm.done("passive runs");

    tm.start("finite-time controller, 1 / 4 / 8 %");
    let (ftc, ftc_runs) = ftc_section(&setup, &plant)?;
    let ftc_trajs = ftc_case_trajectories(&setup, &plant, &model, &gait);
    tm.done("ftc cases");

    let mut active_traces = Vec::new();
    let active = match active {
        Some(start) => {
            tm.start(
                "finite-time controller, threshold, LQR region and regions on the active gait",
            );
            let (a, traces) = active_section::<R, NS, US, NF, UF>(&run, start)?;
            active_traces = traces;
            tm.done("active gait");
            Some(a)
        }
        None => None,
    };

    tm.start("sensitivity of the foot length");
    let sensitivity = sensitivity::sensitivity_section::<R, NS, US, NF, UF>(
        entry,
        &error,
        gait.step.speed,
        methods,
    )?;
    tm.done("sensitivity");

    tm.start("event-based LQR design and runs");
    let (lqr, lqr_skipped) = lqr_runs_or_skipped::<R, NS, US, NF, UF>(&run, &model, &gait)?;
    tm.done("lqr cases");

    tm.start("design map: the family against k at the paper's speed");
    let design_map = paper_speed_design_map::<R, NS, US, NF, UF>(&run)?;
    tm.done("design map");

    tm.start(searches_title(quick));
    let found = searches::<R, NS, US, NF, UF>(
        &run,
        &error,
        lqr.as_ref().map(|l| &l.setup),
        &setup.gains.k(),
    );
    tm.done("threshold, regions, gain search");

    tm.start("figures, animations, results.json, report.md");
    let mut traces = traces_of_runs(&gait, &passive, &ftc_runs, &ftc_trajs, lqr.as_ref());
    traces.active_cases = active_traces;
    let mut results = Results {
        stride_version: env!("CARGO_PKG_VERSION").to_string(),
        quick,
        model: model_sec,
        gait: gait_rec,
        gait_family: family,
        passive: passive.section,
        ftc,
        sensitivity,
        threshold: found.threshold?,
        tune: found.tune?,
        lqr: lqr.map(|l| l.section),
        lqr_region: found.lqr_region?,
        lqr_skipped,
        regions: found.regions?,
        design_map,
        active,
        paper: crate::paper::report::paper(),
        figures: Vec::new(),
        animations: Vec::new(),
        timing: Timing {
            parts: Vec::new(),
            seconds_before_report: 0.0,
        },
    };
    draw_figures(out_dir, &mut files, &mut results, &traces)?;
    results.animations = case_animations(
        out_dir,
        &mut files,
        &gait,
        &passive.gait_traj.rows,
        &ftc_trajs,
        setup.foot,
    )?;
    tm.done("figures and animations");
    finish_run(out_dir, files, results, &traces, tm, quick)
}

// --- redrawing from saved results ------------------------------------------------------------------

/// What `--only` may name: every figure's stem, and `report`.
pub fn redraw_names() -> Vec<&'static str> {
    let mut v: Vec<&str> = plots::FIGURES
        .iter()
        .chain(&plots::ACTIVE_FIGURES)
        .map(|f| f.stem)
        .collect();
    v.push("report");
    v
}

/// Draws one figure (by its stem, or a prefix of exactly one stem such as `fig15`) or
/// `report.md` again from the `results.json` and `traces.json` that `stride reproduce` left in
/// `out_dir`, without running anything; returns the files written.
pub fn redraw(out_dir: &Path, only: &str) -> Result<Vec<PathBuf>, PaperError> {
    let spec = if only == "report" {
        None
    } else {
        Some(plots::find(only).map_err(|e| PaperError::Only {
            source: Box::new(e),
            names: redraw_names(),
        })?)
    };
    let results: Results = results::load(&out_dir.join("results.json"))?;
    let Some(spec) = spec else {
        let mut files = Vec::new();
        write(
            &mut files,
            out_dir.join("report.md"),
            &crate::paper::report::render(&results),
        )?;
        return Ok(files);
    };
    if results.active.is_none() && plots::ACTIVE_FIGURES.iter().any(|f| f.stem == spec.stem) {
        return Err(PaperError::NoActiveGait {
            name: spec.stem.into(),
        });
    }
    let traces: Traces = results::load(&out_dir.join("traces.json"))?;
    figures::init_font()?;
    (spec.draw)(out_dir, &results, &traces)
}
