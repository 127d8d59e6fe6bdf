//! `stride reproduce`: every experiment of the paper on a robot (the paper's by default), in one call, with
//! its figures ([`crate::figures`]), two animations, `results.json` and `report.md`
//! ([`crate::report`], filled from `results.json` only).
//!
//! The parts, in order: the default gait and its family; the passive run from a small
//! deviation; the finite-time controller from 1 %, 4 % and 8 % (10 steps each); the threshold
//! for a 30 cm foot; the gain search (Fig. 2) under the model file's `model_error` (for the
//! paper's robot: thighs 10 % heavier than the controller believes) and the same curves with
//! the exact model; the
//! event-based LQR from the same starts and the regions of attraction of both controllers.
//! `quick` coarsens the gain search (one-gain curves only, no grids), the gait family, the
//! threshold sweep and the region bisection; the numbers of the controlled cases are the same.

use crate::experiments::{
    foot_objective, gain_names, model_error, threshold, tune, CurvePoint, FtcOptions, Setup, Tune,
};
use crate::figures::{self, AnimationPoints, CaseSeries, FamilyPoint, GainCurve, PhaseCurve};
use crate::ftc::{ground_reaction, ControlledRun, FiniteTime};
use crate::gait::{Gait, PoincareMap, SearchOptions};
use crate::hybrid::{Hybrid, PhaseKind};
use crate::lqr::{lqr_json, lqr_region_json, LqrSettings, LqrSetup, RegionOptions};
use crate::phase::{Event, Phase};
use crate::registry::ModelEntry;
use crate::robot::Robot;
use crate::simulate::{deviated_starts, run_passive, Direction};
use crate::trajectory::{Row, Trajectory};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What a reproduction wrote and how long it took.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Summary {
    /// The output directory.
    pub out_dir: PathBuf,
    /// Every file written (figures as SVG and PNG, animations, results.json, report.md).
    pub files: Vec<PathBuf>,
    /// Wall time of the whole run, s.
    pub seconds: f64,
    /// Wall time of each part, s.
    pub parts: Vec<(String, f64)>,
    /// Whether this was the `--quick` run.
    pub quick: bool,
}

/// The paper's deviation cases.
pub const CASES: [f64; 3] = [0.01, 0.04, 0.08];
/// Steps per controlled case.
pub const CASE_STEPS: usize = 10;
/// Deviation of the passive divergence run.
pub const PASSIVE_DEVIATION: f64 = 0.001;

fn pct(p: f64) -> String {
    format!("{} %", (p * 100.0 * 1000.0).round() / 1000.0)
}

fn base_options() -> FtcOptions {
    FtcOptions {
        deviation: 0.0,
        direction: Direction::Scale,
        steps: CASE_STEPS,
        gamma: 0.5,
        t_cs: 0.3,
        zmp_min_normal: 0.05,
        ..Default::default()
    }
}

/// A gait as JSON, its fixed point keyed by the section state's component `names`.
pub fn gait_json_named(g: &Gait, names: &[String], weight: f64) -> Value {
    let fixed_point: serde_json::Map<String, Value> = names
        .iter()
        .cloned()
        .zip(g.x.iter().map(|v| json!(v)))
        .collect();
    let mut v = json!({
        "speed": g.step.speed,
        "fixed_point": fixed_point,
        "residual": g.residual,
        "stance_duration": g.step.stance_duration,
        "flight_duration": g.step.flight_duration,
        "step_length": g.step.step_length,
        "energy": g.step.energy_start,
        "min_leg_length": g.step.min_leg_length,
        "min_normal_force": g.step.min_normal_force,
        "contact_feasible": g.step.min_normal_force >= -0.01 * weight,
        "multipliers": g.multipliers.iter().map(|(re, im)| json!({"re": re, "im": im})).collect::<Vec<_>>(),
        "max_abs_multiplier": g.max_abs_multiplier,
        "iterations": g.iterations,
    });
    // a robot without a spring coordinate has no leg length: the key is left out, not null
    if !g.step.min_leg_length.is_finite() {
        if let Some(o) = v.as_object_mut() {
            o.remove("min_leg_length");
        }
    }
    v
}

/// A controlled run's JSON with the field names of `stride ftc --json`; every step is kept and
/// `zmp_left_foot` marks the stances whose ZMP leaves the model's foot (`stride ftc` stops its
/// report at the first of them; here the run goes on, so the recovery can be seen).
fn ftc_case_json<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    setup: &Setup<R, NS, US, NF, UF>,
    run: &ControlledRun<NS, US>,
    deviation: f64,
) -> Value
where
    R: Robot<NS, US, NF, UF>,
{
    let steps: Vec<Value> = run
        .steps
        .iter()
        .map(|s| {
            let mut v = setup.report_json(s);
            v["zmp_left_foot"] = json!(s.zmp_left_foot(setup.foot));
            v
        })
        .collect();
    let first_left = run
        .steps
        .iter()
        .find(|s| s.zmp_left_foot(setup.foot))
        .map(|s| s.step);
    let first = run.steps.first();
    json!({
        "deviation": deviation,
        "start_error_norm": run.start_error_norm,
        "steps": steps,
        "failure": run.failure,
        "steps_completed": run.steps.len(),
        "first_zmp_left_foot_step": first_left,
        "all_converged": run.steps.iter().all(|s| s.converged),
        "final_touchdown_error_norm": run.steps.last().map(|s| s.touchdown_error_norm),
        "first_stance": first.map(|s| {
            let mut v = json!({
                "zmp_min": s.zmp_min, "zmp_max": s.zmp_max, "foot_length": s.foot_length,
                "min_normal_force": s.min_normal_force, "contact_feasible": s.contact_feasible,
            });
            let full = setup.report_json(s);
            for name in R::Stance::INPUTS {
                let key = format!("max_abs_{}", name.to_lowercase());
                v[&key] = full[&key].clone();
            }
            v
        }),
    })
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

/// (q1, q̇1) of a trajectory, broken (NaN) at each touchdown where the labels swap.
fn phase_points(rows: &[Row]) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(rows.len());
    let mut last = PhaseKind::Stance;
    for r in rows {
        if last == PhaseKind::Flight && r.phase == PhaseKind::Stance {
            out.push((f64::NAN, f64::NAN));
        }
        last = r.phase;
        out.push((r.q[0], r.qd[0]));
    }
    out
}

fn case_series<const NS: usize, const US: usize>(
    label: &str,
    run: &ControlledRun<NS, US>,
) -> CaseSeries {
    let s: Vec<_> = run.samples.iter().filter(|s| s.step == 1).collect();
    let rows = |f: &dyn Fn(&crate::ftc::StanceSample<NS, US>) -> Vec<f64>| {
        s.iter().map(|x| f(x)).collect()
    };
    CaseSeries {
        label: label.to_string(),
        t: s.iter().map(|x| x.t).collect(),
        q_err: rows(&|x| x.q_err.iter().copied().collect()),
        qd_err: rows(&|x| x.qd_err.iter().copied().collect()),
        u: rows(&|x| x.u.iter().copied().collect()),
        zmp: s.iter().map(|x| x.zmp).collect(),
        normal: s.iter().map(|x| x.normal).collect(),
    }
}

fn curves_of(points: &[CurvePoint], names: &[String]) -> Vec<GainCurve> {
    names
        .iter()
        .enumerate()
        .map(|(j, name)| GainCurve {
            name: name.clone(),
            points: points
                .iter()
                .filter(|c| c.gain == j)
                .map(|c| (c.value, c.foot_length))
                .collect(),
        })
        .collect()
}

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
    let finite: Vec<f64> = curves
        .iter()
        .map(|c| c.foot_length)
        .filter(|v| v.is_finite())
        .collect();
    let spread = finite.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
        - finite.iter().cloned().fold(f64::INFINITY, f64::min);
    Tune {
        best_gains: best,
        best_foot_length: best_f,
        paper_foot_length: paper_f,
        coarse_spread: spread,
        runs: curves.len(),
        seconds: t0.elapsed().as_secs_f64(),
        curves,
    }
}

fn bar(len: u64, what: &str) -> indicatif::ProgressBar {
    let b = indicatif::ProgressBar::new(len);
    b.set_style(
        indicatif::ProgressStyle::with_template("  {msg:<28} {bar:30} {pos}/{len}, {elapsed}")
            .unwrap(),
    );
    b.set_message(what.to_string());
    b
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

fn write(files: &mut Vec<PathBuf>, path: PathBuf, text: &str) -> Result<(), String> {
    std::fs::write(&path, text).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    files.push(path);
    Ok(())
}

/// Runs everything and writes the figures, animations, `results.json` and `report.md` into
/// `out_dir` (created if needed). `quick`: coarser gain search, family, sweep and bisection.
pub fn reproduce<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    entry: &'static ModelEntry,
    out_dir: &Path,
    quick: bool,
) -> Result<Summary, String>
where
    R: Robot<NS, US, NF, UF>,
{
    std::fs::create_dir_all(out_dir)
        .map_err(|e| format!("cannot create {}: {e}", out_dir.display()))?;
    figures::init_font()?;
    let mut tm = Timer::new();
    let mut files = Vec::new();
    let values = entry.param_defaults.to_vec();
    let error = model_error::<R, NS, US, NF, UF>(entry);

    // --- the gait, the FTC set-up, the family -------------------------------------------
    tm.start("the default gait");
    let setup = Setup::<R, NS, US, NF, UF>::from_options(entry, &base_options())?;
    let gait = setup.gait.clone();
    let plant = setup.plant();
    let weight = plant.total_mass() * plant.gravity();
    let map = PoincareMap::new(&plant);
    let names = map.names();
    tm.done("gait");

    tm.start("the gait family");
    let opts = SearchOptions::default();
    let dv = if quick { 0.25 } else { 0.1 };
    let fam_all = map.family_through(&gait, dv, &opts, |_| {});
    let range = fam_all.range();
    let family: Vec<Gait> = fam_all.gaits.clone();
    tm.done("gait family");

    // --- passive runs ---------------------------------------------------------------------
    tm.start("passive runs");
    let model = plant.model.clone();
    let mut gait_traj = Trajectory::<R, NS, US, NF, UF>::new(&model, 6);
    let _ = run_passive(&map, &gait.x, &gait.x, 4, &mut gait_traj);
    let mut dev_traj = Trajectory::<R, NS, US, NF, UF>::new(&model, 6);
    let x_dev = deviated_starts(&gait.x, PASSIVE_DEVIATION, &Direction::Scale).remove(0);
    // the contact check of the simulator (1 % of the weight) applies to the passive run
    let checked = Hybrid::<R, NS, US, NF, UF>::new(model.clone());
    let checked_map = PoincareMap::new(&checked);
    let dev_run = run_passive(&checked_map, &x_dev, &gait.x, 20, &mut dev_traj);
    tm.done("passive runs");

    // --- the finite-time controller, 1 / 4 / 8 % ------------------------------------------
    tm.start("finite-time controller, 1 / 4 / 8 %");
    let runs: Vec<ControlledRun<NS, US>> = {
        use rayon::prelude::*;
        CASES
            .par_iter()
            .map(|p| {
                setup.run(
                    &plant,
                    &deviated_starts(&gait.x, *p, &Direction::Scale)[0],
                    CASE_STEPS,
                )
            })
            .collect()
    };
    let ftc_cases: Vec<Value> = runs
        .iter()
        .zip(CASES)
        .map(|(r, p)| ftc_case_json(&setup, r, p))
        .collect();
    let ftc_trajs: Vec<(Trajectory<'_, R, NS, US, NF, UF>, Vec<f64>)> = CASES
        .iter()
        .map(|p| {
            ftc_trajectory(
                &setup,
                &plant,
                &model,
                &deviated_starts(&gait.x, *p, &Direction::Scale)[0],
                CASE_STEPS,
            )
        })
        .collect();
    tm.done("ftc cases");

    // --- the LQR --------------------------------------------------------------------------
    tm.start("event-based LQR design and runs");
    let lqr_settings = LqrSettings::for_robot::<R, NS, US, NF, UF>(gait.x.len(), 1);
    let lqr_setup = LqrSetup::<R, NS, US, NF, UF>::new(entry, &values, None, &lqr_settings)?;
    let mut lqr_cases = Vec::new();
    for p in CASES {
        let (mut v, _) = lqr_json(&lqr_setup, p, &Direction::Scale, CASE_STEPS, None);
        v["deviation"] = json!(p);
        lqr_cases.push(v);
    }
    // the same runs with the contact not enforced (the ground may pull), as the paper's Fig. 15
    // shows them diverging: with the contact enforced they all fail at once (see the report)
    let free_robot = Hybrid::<R, NS, US, NF, UF>::new(model.clone()).without_contact_check();
    let free_map = PoincareMap::new(&free_robot);
    let mut lqr_free = Vec::new();
    let mut lqr_trajs = Vec::new();
    for p in CASES {
        let mut tr = Trajectory::<R, NS, US, NF, UF>::new(&model, 6);
        let x0 = deviated_starts(&gait.x, p, &Direction::Scale).remove(0);
        let run = crate::lqr::run_lqr(&free_map, &lqr_setup.lqr, &x0, CASE_STEPS, Some(&mut tr));
        lqr_free.push(json!({
            "deviation": p, "start_error_norm": run.start_error_norm, "steps": run.steps, "failure": run.failure,
            "failed_u": run.failed_u, "final_error_norm": run.final_error_norm(), "steps_completed": run.steps.len(),
            "min_normal_force": run.steps.iter().map(|s| s.min_normal_force).fold(f64::INFINITY, f64::min),
        }));
        lqr_trajs.push(tr);
    }
    tm.done("lqr cases");

    // --- threshold, regions, gain search (the long parts, in parallel) ----------------------
    tm.start(if quick {
        "threshold, regions and the reduced gain search"
    } else {
        "threshold, regions and the gain search"
    });
    let thr_setup = Setup::<R, NS, US, NF, UF>::from_options(
        entry,
        &FtcOptions {
            foot: Some(0.30),
            steps: 2,
            ..base_options()
        },
    )?;
    let err_setup = Setup::<R, NS, US, NF, UF>::from_options(
        entry,
        &FtcOptions {
            steps: 2,
            plant_params: error.clone(),
            ..base_options()
        },
    )?;
    let exact_setup = Setup::<R, NS, US, NF, UF>::from_options(
        entry,
        &FtcOptions {
            steps: 2,
            ..base_options()
        },
    )?;
    let (t_step, t_res) = if quick { (0.01, 1e-4) } else { (0.005, 1e-5) };
    let region_opts = if quick {
        RegionOptions {
            steps: 10,
            resolution: 1e-3,
            ..RegionOptions::default()
        }
    } else {
        RegionOptions::default()
    };
    let center = setup.gains.k();
    let n_curve = if quick {
        curve_gains(&center, 60.0, 20.0).len()
    } else {
        2 * 3usize.pow(center.len() as u32)
            + curve_gains(&vec![300.0; center.len()], 60.0, 5.0).len()
    };
    let tune_bar = bar((2 * n_curve) as u64, "gain search (runs)");
    let ((thr, region), (tuned, exact_curves)) = rayon::join(
        || {
            let t0 = Instant::now();
            let thr = threshold(&thr_setup, 0.30, 2, 0.10, t_step, t_res, |_| {});
            let thr_s = t0.elapsed().as_secs_f64();
            let region = lqr_region_json(&lqr_setup, &Direction::Scale, &region_opts);
            ((thr, thr_s), region)
        },
        || {
            let tuned = if quick {
                quick_tune(&err_setup, 0.04, 2, &tune_bar)
            } else {
                tune(&err_setup, 0.04, 2, 30.0, 5.0, 60.0, &|k| tune_bar.inc(k))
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
            let exact = eval_curves(&exact_setup, &gains, 0.04, 2, &tune_bar);
            (tuned, exact)
        },
    );
    tune_bar.finish_and_clear();
    tm.done("threshold, regions, gain search");

    // --- results.json -----------------------------------------------------------------------
    tm.start("figures, animations, results.json, report.md");
    let (thr, thr_seconds) = thr;
    let flat = tuned.coarse_spread.abs() <= 1e-6 * tuned.best_foot_length.abs().max(1e-3);
    let exact_spread = {
        let f: Vec<f64> = exact_curves
            .iter()
            .map(|c| c.foot_length)
            .filter(|v| v.is_finite())
            .collect();
        f.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
            - f.iter().cloned().fold(f64::INFINITY, f64::min)
    };
    let params_json: serde_json::Map<String, Value> = entry
        .param_names
        .iter()
        .zip(&values)
        .map(|(n, v)| (n.to_string(), json!(v)))
        .collect();
    let gains_n = gain_names(NS);
    let grids = format!("3^{}", 2 * NS);
    let mut tune_json = serde_json::to_value(&tuned).unwrap();
    tune_json["flat"] = json!(flat);
    tune_json["mode"] = json!(if quick {
        format!("quick: one-gain curves around the default gains (step 20, +-60), no {grids} grids")
    } else {
        format!("full: {grids} grid at resolution 30 around the default gains, {grids} grid at 5 around the best, curves +-60 in steps of 5")
    });
    tune_json["settings"] = err_setup.settings(0.04, &error);
    tune_json["exact_curves"] = json!(exact_curves);
    tune_json["exact_spread"] = json!(exact_spread);
    let mut thr_json = json!({
        "threshold": thr.threshold, "threshold_contact_feasible": thr.threshold_contact_feasible,
        "spline_estimate": thr.spline_estimate, "sweep": thr.sweep, "runs": thr.runs, "seconds": thr_seconds,
        "settings": thr_setup.settings(0.0, &[]),
    });
    thr_json["settings"]["sweep_step"] = json!(t_step);
    thr_json["settings"]["resolution"] = json!(t_res);
    thr_json["settings"]["steps"] = json!(2);
    let mut ftc_settings = setup.settings(0.0, &[]);
    ftc_settings["steps"] = json!(CASE_STEPS);
    ftc_settings["deviation"] = json!(CASES);
    let passive_json = json!({
        "deviation": PASSIVE_DEVIATION,
        "start_error_norm": dev_run.start_error_norm,
        "steps": dev_run.steps,
        "failure": dev_run.failure,
        "steps_completed": dev_run.steps.len(),
        "growth_per_step": dev_run.steps.windows(2).map(|w| w[1].error_norm / w[0].error_norm).collect::<Vec<_>>(),
    });
    let family_json = json!({
        "range": [range.0, range.1],
        "low_end": fam_all.low_end, "high_end": fam_all.high_end,
        "dv": dv,
        "gaits": family.iter().map(|g| gait_json_named(g, &names, weight)).collect::<Vec<_>>(),
    });

    // --- figures ------------------------------------------------------------------------------
    let mut figs: Vec<(String, String, String)> = Vec::new(); // (stem, title, caption)
    let mut add = |files: &mut Vec<PathBuf>,
                   r: Result<Vec<PathBuf>, String>,
                   stem: &str,
                   title: &str,
                   caption: &str|
     -> Result<(), String> {
        files.extend(r?);
        figs.push((stem.into(), title.into(), caption.into()));
        Ok(())
    };
    let err_label = format!(
        "model error ({})",
        error
            .iter()
            .map(|(n, v)| format!("{n} = {v}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    add(&mut files, figures::fig02_gain_curves(out_dir, &curves_of(&exact_curves, &gains_n), &curves_of(&tuned.curves, &gains_n), &tuned.best_gains, &err_label), "fig02_gain_curves", "Fig. 2: foot length against each gain", "Required foot length at 4 % against one gain at a time, the others at the optimum, as the change from its value at the optimum (mm). With the exact model the curve is flat to integration accuracy (s ≡ 0: the gains drop out); under the model error the gains matter, but only by fractions of a millimetre on a foot length of metres, and the search's optimum need not be a minimum of these curves: the objective keeps falling slowly beyond the grids the paper's procedure searches.")?;
    let labels: Vec<String> = CASES.iter().map(|p| pct(*p)).collect();
    let cases: Vec<CaseSeries> = runs
        .iter()
        .zip(&labels)
        .map(|(r, l)| case_series(l, r))
        .collect();
    add(
        &mut files,
        figures::fig03_position_error(out_dir, &cases, &R::Stance::COORDINATES),
        "fig03_07_11_position_error",
        "Figs. 3, 7, 11: position error",
        "Tracking error of each stance coordinate in the first stance; it follows the cubic v(t) exactly and is zero from T_cs on.",
    )?;
    add(
        &mut files,
        figures::fig04_velocity_error(out_dir, &cases, &R::Stance::COORDINATES),
        "fig04_08_12_velocity_error",
        "Figs. 4, 8, 12: velocity error",
        "Velocity tracking error in the first stance; zero from T_cs on.",
    )?;
    add(
        &mut files,
        figures::fig05_zmp(out_dir, &cases, setup.foot),
        "fig05_09_13_zmp",
        "Figs. 5, 9, 13: ZMP",
        "ZMP relative to the ankle over the samples where N is at least 5 % of the weight, one panel per case, with the model's foot edges; last panel: the normal force.",
    )?;
    add(
        &mut files,
        figures::fig06_inputs(out_dir, &cases, &R::Stance::INPUTS),
        "fig06_10_14_inputs",
        "Figs. 6, 10, 14: control inputs",
        "The stance inputs in the first stance.",
    )?;
    let lqr_phase: Vec<PhaseCurve> = lqr_trajs
        .iter()
        .zip(&lqr_free)
        .zip(&labels)
        .map(|((tr, v), l)| {
            let n = v["steps"].as_array().map_or(0, |a| a.len());
            let how = match v["failure"]["kind"].as_str() {
                Some(k) => format!("{l}: fails in step {} ({k})", n + 1),
                None => format!("{l}: {n} steps"),
            };
            PhaseCurve {
                label: how,
                points: phase_points(&tr.rows),
            }
        })
        .collect();
    let ftc_phase: Vec<PhaseCurve> = ftc_trajs
        .iter()
        .zip(&labels)
        .map(|((tr, _), l)| PhaseCurve {
            label: l.clone(),
            points: phase_points(&tr.rows),
        })
        .collect();
    let passive_phase = phase_points(
        &gait_traj.rows[..gait_traj
            .rows
            .iter()
            .position(|r| r.t > gait.step.stance_duration + gait.step.flight_duration)
            .unwrap_or(gait_traj.rows.len())],
    );
    add(&mut files, figures::fig15_phase(out_dir, &lqr_phase, &ftc_phase, &passive_phase), "fig15_phase_diagram", "Fig. 15: phase diagram of leg 1", "q1 against its rate over 10 steps (stance and flight; the line breaks at each touchdown, where the legs swap labels), the LQR with point feet beside the finite-time controller; grey: the passive gait. The LQR runs are drawn with the contact not enforced (the ground may pull), as the paper shows them diverging: with the contact enforced, all three fail at the first instant of the first stance, because the constant leg force the LQR asks for pulls the foot off the ground while the spring force is still zero.")?;
    let fam: Vec<FamilyPoint> = family
        .iter()
        .map(|g| FamilyPoint {
            speed: g.step.speed,
            stance: g.step.stance_duration,
            flight: g.step.flight_duration,
            max_multiplier: g.max_abs_multiplier,
            min_leg: g.step.min_leg_length,
        })
        .collect();
    add(
        &mut files,
        figures::fig_gait_family(out_dir, &fam, gait.step.speed),
        "fig_gait_family",
        "The gait family",
        &format!("Stance and flight durations, the smallest spring coordinate and the largest Floquet multiplier along the family of passive gaits, with the default {:.1} m/s gait marked.", gait.step.speed),
    )?;
    let mut errs: Vec<(f64, f64)> = vec![(0.0, dev_run.start_error_norm)];
    errs.extend(dev_run.steps.iter().map(|s| (s.step as f64, s.error_norm)));
    let q1 = |rows: &[Row]| rows.iter().map(|r| (r.t, r.q[0])).collect::<Vec<_>>();
    let dev_fail = match &dev_run.failure {
        Some(f) => format!("(fails in step {}: {})", dev_run.steps.len() + 1, f.kind()),
        None => format!("({} steps)", dev_run.steps.len()),
    };
    let t_dev_end = dev_traj.rows.last().map_or(0.0, |r| r.t);
    let gait_rows: Vec<Row> = {
        // repeat the periodic gait's q1 over the deviated run's duration
        let period = gait.step.stance_duration + gait.step.flight_duration;
        let one: Vec<&Row> = gait_traj.rows.iter().filter(|r| r.t <= period).collect();
        let mut v = Vec::new();
        let mut k = 0.0;
        while k * period < t_dev_end {
            v.extend(one.iter().map(|r| Row {
                t: r.t + k * period,
                ..(*r).clone()
            }));
            k += 1.0;
        }
        v
    };
    add(
        &mut files,
        figures::fig_passive_divergence(out_dir, &errs, &q1(&dev_traj.rows), &q1(&gait_rows), &pct(PASSIVE_DEVIATION), &dev_fail),
        "fig_passive_divergence",
        "Passive divergence",
        "The passive robot from a 0.1 % deviation: the touchdown error grows by about the largest multiplier per step until the run fails; right: q1 against the periodic gait.",
    )?;
    let ftc_td: Vec<(String, Vec<(f64, f64)>)> = runs
        .iter()
        .zip(&labels)
        .map(|(r, l)| {
            let mut p = vec![(0.0, r.start_error_norm)];
            p.extend(
                r.steps
                    .iter()
                    .map(|s| (s.step as f64, s.touchdown_error_norm.max(1e-16))),
            );
            (l.clone(), p)
        })
        .collect();
    let lqr_td: Vec<(String, Vec<(f64, f64)>)> = lqr_free
        .iter()
        .zip(&lqr_phase)
        .map(|(v, ph)| {
            let mut p = vec![(0.0, v["start_error_norm"].as_f64().unwrap_or(f64::NAN))];
            for s in v["steps"].as_array().into_iter().flatten() {
                p.push((
                    s["step"].as_f64().unwrap_or(f64::NAN),
                    s["touchdown_error_norm"]
                        .as_f64()
                        .unwrap_or(f64::NAN)
                        .max(1e-16),
                ));
            }
            (ph.label.clone(), p)
        })
        .collect();
    add(&mut files, figures::fig_touchdown_errors(out_dir, &ftc_td, &lqr_td), "fig_touchdown_errors", "Touchdown errors", "‖x_k − x*‖ at each touchdown (log scale; values below 1e-16 drawn at 1e-16): the finite-time controller removes the error within the first stance; the LQR (contact not enforced, as in Fig. 15) cannot, and its runs end where a curve stops.")?;

    // --- animations ---------------------------------------------------------------------------
    let anim_passive = out_dir.join("animation_passive.html");
    // passive: no ankle torque, so the ZMP sits at the stance ankle
    let foot = R::ROLES.stance_foot;
    let points = AnimationPoints {
        hip: R::ROLES.fall_point,
        feet: [
            foot,
            R::Touchdown::RELABEL.get(foot).copied().unwrap_or(foot),
        ],
        com: R::ROLES.com,
    };
    let gait_zmp: Vec<f64> = gait_traj
        .rows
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
    write(
        &mut files,
        anim_passive,
        &figures::animation_html(
            &format!(
                "Passive periodic gait, {:.1} m/s (4 steps)",
                gait.step.speed
            ),
            &gait_traj.rows,
            &gait_zmp,
            points,
            setup.foot,
        ),
    )?;
    let (tr4, z4) = &ftc_trajs[1];
    let anim_ftc = out_dir.join("animation_ftc_4pct.html");
    write(
        &mut files,
        anim_ftc,
        &figures::animation_html(
            "Finite-time controller: recovery from a 4 % deviation (10 steps; red: the ZMP)",
            &tr4.rows,
            z4,
            points,
            setup.foot,
        ),
    )?;

    // --- results.json and report.md ---------------------------------------------------------
    tm.done("figures and animations");
    let seconds_so_far = tm.t0.elapsed().as_secs_f64();
    let results = json!({
        "stride_version": env!("CARGO_PKG_VERSION"),
        "quick": quick,
        "model": {"name": entry.name, "file": entry.file, "params": params_json, "total_mass": plant.total_mass(), "weight": weight, "model_error": error.iter().map(|(n, v)| json!({"name": n, "value": v})).collect::<Vec<_>>()},
        "gait": gait_json_named(&gait, &names, weight),
        "gait_family": family_json,
        "passive": passive_json,
        "ftc": {"settings": ftc_settings, "cases": ftc_cases},
        "threshold": thr_json,
        "tune": tune_json,
        "lqr": {"design": lqr_setup.design_json(), "settings": lqr_setup.settings_json(None, &Direction::Scale), "u_names": lqr_setup.lqr.param.names(), "cases": lqr_cases.iter().map(|v| {
            let mut c = v.clone();
            for k in ["a", "b", "open_loop_multipliers", "closed_loop_eigenvalues", "k", "unit_multiplier", "dare_residual", "dare_iterations", "fixed_point_residual", "closed_loop_spectral_radius"] {
                if let Some(o) = c.as_object_mut() { o.remove(k); }
            }
            c
        }).collect::<Vec<_>>(), "cases_contact_not_enforced": lqr_free},
        "lqr_region": region,
        "paper": crate::report::paper_json(),
        "figures": figs.iter().map(|(s, t, c)| json!({"stem": s, "svg": format!("{s}.svg"), "png": format!("{s}.png"), "title": t, "caption": c})).collect::<Vec<_>>(),
        "animations": [{"file": "animation_passive.html", "title": "passive gait"}, {"file": "animation_ftc_4pct.html", "title": "controlled recovery from 4 %"}],
        "timing": {"parts": tm.parts.iter().map(|(n, s)| json!({"part": n, "seconds": s})).collect::<Vec<_>>(), "seconds_before_report": seconds_so_far},
    });
    write(
        &mut files,
        out_dir.join("results.json"),
        &serde_json::to_string_pretty(&results).unwrap(),
    )?;
    write(
        &mut files,
        out_dir.join("report.md"),
        &crate::report::render(&results),
    )?;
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
