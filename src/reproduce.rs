//! `stride reproduce`: every experiment of the paper on the default model, in one call, with
//! its figures ([`crate::figures`]), two animations, `results.json` and `report.md`
//! ([`crate::report`], filled from `results.json` only).
//!
//! The parts, in order: the default gait and its family; the passive run from a small
//! deviation; the finite-time controller from 1 %, 4 % and 8 % (10 steps each); the threshold
//! for a 30 cm foot; the gain search (Fig. 2) under the documented model error (thighs 10 %
//! heavier than the controller believes) and the same curves with the exact model; the
//! event-based LQR from the same starts and the regions of attraction of both controllers.
//! `quick` coarsens the gain search (one-gain curves only, no grids), the gait family, the
//! threshold sweep and the region bisection; the numbers of the controlled cases are the same.

use crate::experiments::{foot_objective, threshold, tune, CurvePoint, FtcOptions, Setup, Tune};
use crate::figures::{self, CaseSeries, FamilyPoint, GainCurve, PhaseCurve};
use crate::ftc::{ground_reaction, ControlledRun, FiniteTime};
use crate::gait::{BipedMap, Gait, SearchOptions};
use crate::hybrid::{Biped, PhaseKind};
use crate::lqr::{lqr_json, lqr_region_json, LqrSettings, LqrSetup, RegionOptions};
use crate::models::telescopic_biped::{Model, Params};
use crate::simulate::{deviated_starts, run_passive, Direction};
use crate::trajectory::{BipedTrajectory, Row};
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
/// The documented model error of the gain search: thigh masses ×1.1 in the simulated robot.
pub const THIGH_MASS_ERROR: f64 = 1.1;

fn pct(p: f64) -> String {
    format!("{} %", (p * 100.0 * 1000.0).round() / 1000.0)
}

fn base_options() -> FtcOptions {
    FtcOptions {
        deviation: 0.0,
        direction: "scale".into(),
        seed: 1,
        samples: 1,
        steps: CASE_STEPS,
        gamma: 0.5,
        t_cs: 0.3,
        cubic: "paper".into(),
        zmp_min_normal: 0.05,
        ..Default::default()
    }
}

/// The paper's biped's gait as JSON, with the field names of `stride gait --json`.
pub fn gait_json(g: &Gait, weight: f64) -> Value {
    let names: Vec<String> = ["q1", "q2", "q1_dot", "q2_dot", "b_dot"]
        .map(String::from)
        .to_vec();
    gait_json_named(g, &names, weight)
}

/// A gait as JSON, its fixed point keyed by the section state's component `names`.
pub fn gait_json_named(g: &Gait, names: &[String], weight: f64) -> Value {
    let fixed_point: serde_json::Map<String, Value> = names
        .iter()
        .cloned()
        .zip(g.x.iter().map(|v| json!(v)))
        .collect();
    json!({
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
    })
}

/// A controlled run's JSON with the field names of `stride ftc --json`; every step is kept and
/// `zmp_left_foot` marks the stances whose ZMP leaves the model's foot (`stride ftc` stops its
/// report at the first of them; here the run goes on, so the recovery can be seen).
fn ftc_case_json(setup: &Setup, run: &ControlledRun, deviation: f64) -> Value {
    let half = setup.foot / 2.0;
    let steps: Vec<Value> = run
        .steps
        .iter()
        .map(|s| {
            let mut v = serde_json::to_value(s).unwrap();
            v["zmp_left_foot"] = json!(s.zmp_min < -half || s.zmp_max > half);
            v
        })
        .collect();
    let first_left = run
        .steps
        .iter()
        .find(|s| s.zmp_min < -half || s.zmp_max > half)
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
        "first_stance": first.map(|s| json!({
            "zmp_min": s.zmp_min, "zmp_max": s.zmp_max, "foot_length": s.foot_length,
            "max_abs_tau1": s.max_abs_tau1, "max_abs_tau2": s.max_abs_tau2, "max_abs_f1": s.max_abs_f1,
            "min_normal_force": s.min_normal_force, "contact_feasible": s.contact_feasible,
        })),
    })
}

/// A finite-time-controlled run recorded in world coordinates (as `run_controlled` runs it,
/// without disturbances), with the ZMP's world x per row (NaN in flight or where N is small).
fn ftc_trajectory<'m>(
    setup: &Setup,
    plant: &Biped,
    traj_model: &'m Model,
    x0: &[f64],
    steps: usize,
) -> (BipedTrajectory<'m>, Vec<f64>) {
    let map = BipedMap::new(plant);
    let ctrl_model = Model::new(setup.controller_params.clone());
    let weight = plant.total_mass() * plant.gravity();
    let (mut q, mut qd) = map.state(x0);
    let mut traj = BipedTrajectory::new(traj_model, 6);
    let mut zmp = Vec::new();
    let (mut origin, mut t0) = (0.0, 0.0);
    for _ in 0..steps {
        let mut ctrl = FiniteTime::start(&setup.reference, &ctrl_model, &setup.gains, &q, &qd);
        let from = traj.rows.len();
        let Ok(s) = plant.step(q, qd, &mut ctrl, origin, t0, &mut traj) else {
            break;
        };
        for r in &traj.rows[from..] {
            let z = if r.phase == PhaseKind::Stance {
                let (qs, qds) = (
                    nalgebra::Vector3::new(r.q[0], r.q[1], r.q[2]),
                    nalgebra::Vector3::new(r.qd[0], r.qd[1], r.qd[2]),
                );
                let u = ctrl.signals(r.t - t0, &qs, &qds).u;
                let qdd = plant.stance_acceleration(&qs, &qds, &u).unwrap_or_default();
                let (n, _) = ground_reaction(plant, &qs, &qds, &qdd);
                if n >= setup.zmp.min_normal_fraction * weight {
                    origin + u[0] / n
                } else {
                    f64::NAN
                }
            } else {
                f64::NAN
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

fn case_series(label: &str, run: &ControlledRun) -> CaseSeries {
    let s: Vec<_> = run.samples.iter().filter(|s| s.step == 1).collect();
    CaseSeries {
        label: label.to_string(),
        t: s.iter().map(|x| x.t).collect(),
        q_err: s
            .iter()
            .map(|x| [x.q_err[0], x.q_err[1], x.q_err[2]])
            .collect(),
        qd_err: s
            .iter()
            .map(|x| [x.qd_err[0], x.qd_err[1], x.qd_err[2]])
            .collect(),
        u: s.iter().map(|x| [x.u[0], x.u[1], x.u[2]]).collect(),
        zmp: s.iter().map(|x| x.zmp).collect(),
        normal: s.iter().map(|x| x.normal).collect(),
    }
}

const GAIN_NAMES: [&str; 6] = ["k11", "k12", "k13", "k21", "k22", "k23"];

fn curves_of(points: &[CurvePoint]) -> Vec<GainCurve> {
    (0..6)
        .map(|j| GainCurve {
            name: GAIN_NAMES[j].into(),
            points: points
                .iter()
                .filter(|c| c.gain == j)
                .map(|c| (c.value, c.foot_length))
                .collect(),
        })
        .collect()
}

/// The one-gain-at-a-time gains around `center`: ±`half` in steps of `step`.
fn curve_gains(center: &[f64; 6], half: f64, step: f64) -> Vec<(usize, [f64; 6])> {
    let n = (half / step).round() as i64;
    let mut out = Vec::new();
    for j in 0..6 {
        for k in -n..=n {
            let mut g = *center;
            g[j] = center[j] + k as f64 * step;
            if g[j] > 0.0 {
                out.push((j, g));
            }
        }
    }
    out
}

fn eval_curves(
    setup: &Setup,
    gains: &[(usize, [f64; 6])],
    deviation: f64,
    steps: usize,
    bar: &indicatif::ProgressBar,
) -> Vec<CurvePoint> {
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

/// The reduced search of `--quick`: the one-gain curves around the paper's gains (coarse
/// steps), the best point on them taken as the optimum; no 3⁶ grids.
fn quick_tune(setup: &Setup, deviation: f64, steps: usize, bar: &indicatif::ProgressBar) -> Tune {
    let t0 = Instant::now();
    let paper = [190.0, 150.0, 90.0, 40.0, 150.0, 210.0];
    let gains = curve_gains(&paper, 60.0, 20.0);
    let curves = eval_curves(setup, &gains, deviation, steps, bar);
    let (mut best, mut best_f) = (paper, f64::INFINITY);
    let mut paper_f = f64::NAN;
    for ((_, g), c) in gains.iter().zip(&curves) {
        if c.foot_length < best_f {
            best_f = c.foot_length;
            best = *g;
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
pub fn reproduce(out_dir: &Path, quick: bool) -> Result<Summary, String> {
    std::fs::create_dir_all(out_dir)
        .map_err(|e| format!("cannot create {}: {e}", out_dir.display()))?;
    figures::init_font()?;
    let mut tm = Timer::new();
    let mut files = Vec::new();
    let params = Params::default();

    // --- the gait, the FTC set-up, the family -------------------------------------------
    tm.start("the default gait");
    let setup = Setup::from_options(&base_options())?;
    let gait = setup.gait.clone();
    let plant = setup.plant();
    let weight = plant.total_mass() * plant.gravity();
    let map = BipedMap::new(&plant);
    tm.done("gait");

    tm.start("the gait family");
    let opts = SearchOptions::default();
    let dv = if quick { 0.25 } else { 0.1 };
    let down = map.continue_family(&gait, 2.0, dv, &opts, |_| {});
    let up = map.continue_family(&gait, 10.0, dv, &opts, |_| {});
    let mut family: Vec<Gait> = down
        .into_iter()
        .rev()
        .chain(up.into_iter().skip(1))
        .collect();
    family.sort_by(|a, b| a.step.speed.total_cmp(&b.step.speed));
    let range = (
        family.first().map_or(f64::NAN, |g| g.step.speed),
        family.last().map_or(f64::NAN, |g| g.step.speed),
    );
    tm.done("gait family");

    // --- passive runs ---------------------------------------------------------------------
    tm.start("passive runs");
    let model = Model::new(params.clone());
    let mut gait_traj = BipedTrajectory::new(&model, 6);
    let _ = run_passive(&map, &gait.x, &gait.x, 4, &mut gait_traj);
    let mut dev_traj = BipedTrajectory::new(&model, 6);
    let x_dev = deviated_starts(&gait.x, PASSIVE_DEVIATION, &Direction::Scale).remove(0);
    // the contact check of the simulator (1 % of the weight) applies to the passive run
    let checked = Biped::with_params(params.clone());
    let checked_map = BipedMap::new(&checked);
    let dev_run = run_passive(&checked_map, &x_dev, &gait.x, 20, &mut dev_traj);
    tm.done("passive runs");

    // --- the finite-time controller, 1 / 4 / 8 % ------------------------------------------
    tm.start("finite-time controller, 1 / 4 / 8 %");
    let runs: Vec<ControlledRun> = {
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
    let ftc_trajs: Vec<(BipedTrajectory<'_>, Vec<f64>)> = CASES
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
    let lqr_settings = LqrSettings::with_intervals(gait.x.len(), 1);
    let lqr_setup = LqrSetup::new(&params, None, &lqr_settings)?;
    let mut lqr_cases = Vec::new();
    for p in CASES {
        let mut v = lqr_json(&lqr_setup, p, &Direction::Scale, CASE_STEPS, None);
        v["deviation"] = json!(p);
        lqr_cases.push(v);
    }
    // the same runs with the contact not enforced (the ground may pull), as the paper's Fig. 15
    // shows them diverging: with the contact enforced they all fail at once (see the report)
    let free_robot = Biped::with_params(params.clone()).without_contact_check();
    let free_map = BipedMap::new(&free_robot);
    let mut lqr_free = Vec::new();
    let mut lqr_trajs = Vec::new();
    for p in CASES {
        let mut tr = BipedTrajectory::new(&model, 6);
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
    let thr_setup = Setup::from_options(&FtcOptions {
        foot: Some(0.30),
        steps: 2,
        ..base_options()
    })?;
    let err_setup = Setup::from_options(&FtcOptions {
        steps: 2,
        plant_params: vec![("m".into(), THIGH_MASS_ERROR * params.m)],
        ..base_options()
    })?;
    let exact_setup = Setup::from_options(&FtcOptions {
        steps: 2,
        ..base_options()
    })?;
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
    let n_curve = if quick {
        curve_gains(&[190.0, 150.0, 90.0, 40.0, 150.0, 210.0], 60.0, 20.0).len()
    } else {
        729 * 2 + curve_gains(&[300.0; 6], 60.0, 5.0).len()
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
            let gains: Vec<(usize, [f64; 6])> = tuned
                .curves
                .iter()
                .map(|c| {
                    let mut g = tuned.best_gains;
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
    let params_json: serde_json::Map<String, Value> = Params::NAMES
        .iter()
        .map(|n| (n.to_string(), json!(params.get(n).unwrap())))
        .collect();
    let mut tune_json = serde_json::to_value(&tuned).unwrap();
    tune_json["flat"] = json!(flat);
    tune_json["mode"] = json!(if quick {
        "quick: one-gain curves around the paper's gains (step 20, +-60), no 3^6 grids"
    } else {
        "full: 3^6 grid at resolution 30 around the paper's gains, 3^6 grid at 5 around the best, curves +-60 in steps of 5"
    });
    tune_json["settings"] = err_setup.settings(0.04, &[("m".into(), THIGH_MASS_ERROR * params.m)]);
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
        "dv": dv,
        "gaits": family.iter().map(|g| gait_json(g, weight)).collect::<Vec<_>>(),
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
        "thighs +{:.0} % (m = {} kg)",
        (THIGH_MASS_ERROR - 1.0) * 100.0,
        THIGH_MASS_ERROR * params.m
    );
    add(&mut files, figures::fig02_gain_curves(out_dir, &curves_of(&exact_curves), &curves_of(&tuned.curves), &tuned.best_gains, &err_label), "fig02_gain_curves", "Fig. 2: foot length against each gain", "Required foot length at 4 % against one gain at a time, the others at the optimum, as the change from its value at the optimum (mm). With the exact model the curve is flat to integration accuracy (s ≡ 0: the gains drop out); under the model error the gains matter, but only by fractions of a millimetre on a foot length of metres, and the search's optimum need not be a minimum of these curves: the objective keeps falling slowly beyond the grids the paper's procedure searches.")?;
    let labels: Vec<String> = CASES.iter().map(|p| pct(*p)).collect();
    let cases: Vec<CaseSeries> = runs
        .iter()
        .zip(&labels)
        .map(|(r, l)| case_series(l, r))
        .collect();
    add(
        &mut files,
        figures::fig03_position_error(out_dir, &cases),
        "fig03_07_11_position_error",
        "Figs. 3, 7, 11: position error",
        "Tracking error of q1, q2 and b in the first stance; it follows the cubic v(t) exactly and is zero from T_cs on.",
    )?;
    add(
        &mut files,
        figures::fig04_velocity_error(out_dir, &cases),
        "fig04_08_12_velocity_error",
        "Figs. 4, 8, 12: velocity error",
        "Velocity tracking error in the first stance; zero from T_cs on.",
    )?;
    add(
        &mut files,
        figures::fig05_zmp(out_dir, &cases, params.foot_length),
        "fig05_09_13_zmp",
        "Figs. 5, 9, 13: ZMP",
        "ZMP relative to the ankle over the samples where N is at least 5 % of the weight, one panel per case, with the model's foot edges; last panel: the normal force.",
    )?;
    add(
        &mut files,
        figures::fig06_inputs(out_dir, &cases),
        "fig06_10_14_inputs",
        "Figs. 6, 10, 14: control inputs",
        "Ankle torque, hip torque and leg force in the first stance.",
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
        figures::fig_gait_family(out_dir, &fam, crate::gait::DEFAULT_SPEED),
        "fig_gait_family",
        "The gait family",
        "Stance and flight durations, the smallest shank length and the largest Floquet multiplier along the family of passive gaits, with the default 3.0 m/s gait marked.",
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
    // passive: τ1 = 0, so the ZMP sits at the stance ankle
    let gait_zmp: Vec<f64> = gait_traj
        .rows
        .iter()
        .map(|r| {
            if r.phase == PhaseKind::Stance {
                use crate::models::telescopic_biped::stance::point;
                let (a1, a2) = (r.points[point::ankle1], r.points[point::ankle2]);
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
            "Passive periodic gait, 3.0 m/s (4 steps)",
            &gait_traj.rows,
            &gait_zmp,
            &params,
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
            &params,
        ),
    )?;

    // --- results.json and report.md ---------------------------------------------------------
    tm.done("figures and animations");
    let seconds_so_far = tm.t0.elapsed().as_secs_f64();
    let results = json!({
        "stride_version": env!("CARGO_PKG_VERSION"),
        "quick": quick,
        "model": {"name": "telescopic_biped", "params": params_json, "total_mass": plant.total_mass(), "weight": weight},
        "gait": gait_json(&gait, weight),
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
