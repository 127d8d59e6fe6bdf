//! `stride ftc`: runs of the finite-time stance controller from deviated starts (paper
//! section 4.1), with the foot-length and contact checks, as a table, JSON or a CSV of the
//! stance signals.

use serde_json::json;
use std::fmt::Write as _;
use stride::control::ftc::StanceReport;
use stride::experiments::controlled::{FtcExperiments, FtcRun, Methods};
use stride::model::registry::ModelEntry;

use crate::options::{CtrlArgs, JsonArg};
use crate::robot::robot_handle;

/// `stride ftc`.
#[derive(clap::Args)]
pub struct FtcArgs {
    /// Initial deviation: 0.04 or 4%.
    #[arg(long, default_value = "4%", allow_hyphen_values = true, value_parser = stride::sim::deviation::parse_deviation)]
    deviation: f64,
    /// Steps to run.
    #[arg(long, default_value_t = 10)]
    steps: usize,
    #[command(flatten)]
    ctrl: CtrlArgs,
    #[command(flatten)]
    output: JsonArg,
    /// Write the stance time series (errors, inputs, forces, ZMP) as CSV.
    #[arg(long)]
    csv: Option<std::path::PathBuf>,
}

/// Runs `stride ftc`.
pub fn run(args: &FtcArgs, methods: Methods) -> Result<(), String> {
    let o = args.ctrl.options(args.deviation, args.steps, methods)?;
    let (_, robot) = robot_handle(&args.ctrl.run.robot.model, &[])?;
    let entry = robot.entry();
    let mut setup = robot
        .controlled()
        .ftc_setup(entry, &o)
        .map_err(|e| e.to_string())?;
    let runs = setup.ftc_runs(o.deviation, o.steps);
    let setup = setup.as_ref();
    if let Some(path) = &args.csv {
        std::fs::write(path, stance_csv(setup, &runs))
            .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    }
    let runs_json: Vec<serde_json::Value> = runs.iter().map(|r| run_json(setup, r)).collect();
    let text = if args.output.json {
        let mut v = runs_summary_json(&runs, &runs_json);
        v["settings"] = setup.settings(o.deviation, &o.plant_params);
        v["fixed_point"] = json!(setup.gait().x);
        serde_json::to_string_pretty(&v).unwrap()
    } else {
        table(entry, setup, o.deviation, &runs_json)
    };
    out!("{text}");
    match first_failure(setup, &runs) {
        Some(f) => Err(format!("the controlled run failed: {f}")),
        None => Ok(()),
    }
}

/// `--csv`: the stance samples of every run (errors, inputs, forces, ZMP), one row each.
fn stance_csv(setup: &dyn FtcExperiments, runs: &[FtcRun]) -> String {
    let (coords, inputs) = setup.stance_names();
    let mut s = String::from("run,step,t");
    for c in &coords {
        let _ = write!(s, ",{c}_err");
    }
    for c in &coords {
        let _ = write!(s, ",{c}_dot_err");
    }
    for u in &inputs {
        let _ = write!(s, ",{u}");
    }
    s.push_str(",normal,tangential,zmp\n");
    for (r, run) in runs.iter().enumerate() {
        for x in &run.samples {
            let _ = write!(s, "{r},{},{}", x.step, x.t);
            for v in x.q_err.iter().chain(x.qd_err.iter()).chain(x.u.iter()) {
                let _ = write!(s, ",{v}");
            }
            let zmp = if x.zmp.is_nan() {
                String::new()
            } else {
                x.zmp.to_string()
            };
            let _ = writeln!(s, ",{},{},{zmp}", x.normal, x.tangential);
        }
    }
    s
}

/// The run's reports with the foot-length check applied: the first stance whose ZMP leaves
/// a foot centred on the ankle ends the run with failure `zmp_left_foot`.
fn run_json(setup: &dyn FtcExperiments, run: &FtcRun) -> serde_json::Value {
    let mut steps = Vec::new();
    let mut failure = run
        .failure
        .as_ref()
        .map(|f| serde_json::to_value(f).unwrap());
    for s in &run.steps {
        let left = s.zmp_left_foot(setup.foot());
        let lost = !s.contact_feasible && !setup.ignore_contact();
        let mut v = setup.report_json(s);
        v["zmp_left_foot"] = json!(left);
        steps.push(v);
        if left {
            failure = Some(
                json!({"kind": "zmp_left_foot", "step": s.step, "zmp_min": s.zmp_min, "zmp_max": s.zmp_max, "foot": setup.foot()}),
            );
            break;
        }
        if lost {
            failure = Some(
                json!({"kind": "contact_lost", "step": s.step, "min_normal_force": s.min_normal_force}),
            );
            break;
        }
    }
    json!({"start_error_norm": run.start_error_norm, "steps": steps, "failure": failure})
}

/// The JSON of the runs: the one run's, or every run's with a summary of their first stances.
fn runs_summary_json(runs: &[FtcRun], runs_json: &[serde_json::Value]) -> serde_json::Value {
    if runs_json.len() == 1 {
        return runs_json[0].clone();
    }
    let mut v = json!({ "runs": runs_json });
    if runs.len() > 1 {
        let first_foot: Vec<f64> = runs
            .iter()
            .filter_map(|r| r.steps.first().map(|s| s.foot_length))
            .collect();
        v["summary"] = json!({
            "samples": runs.len(),
            "worst_foot_length": first_foot.iter().cloned().fold(f64::NAN, f64::max),
            "median_foot_length": median(first_foot.clone()),
            "failures": runs_json.iter().filter(|r| !r["failure"].is_null()).count(),
        });
    }
    v
}

/// The upper median (NaN for none).
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        f64::NAN
    } else {
        v[v.len() / 2]
    }
}

/// The first failed run's failure as a sentence (naming the run where there are several).
fn first_failure(setup: &dyn FtcExperiments, runs: &[FtcRun]) -> Option<String> {
    runs.iter().enumerate().find_map(|(i, r)| {
        let which = if runs.len() > 1 {
            format!("run {i}: ")
        } else {
            String::new()
        };
        failure_sentence(setup, r).map(|f| format!("{which}{f}"))
    })
}

/// What ended a run, as a sentence: its typed failure, or the first stance whose ZMP left
/// the setup's foot (the check of [`run_json`]).
fn failure_sentence(setup: &dyn FtcExperiments, run: &FtcRun) -> Option<String> {
    let lost = |s: &StanceReport| !s.contact_feasible && !setup.ignore_contact();
    if let Some(s) = run
        .steps
        .iter()
        .find(|s| s.zmp_left_foot(setup.foot()) || lost(s))
    {
        return Some(if s.zmp_left_foot(setup.foot()) {
            format!(
                "the ZMP left the {} m foot in stance {} (it ranged from {:.4} to {:.4} m about the ankle)",
                crate::text::readable(setup.foot()), s.step, s.zmp_min, s.zmp_max
            )
        } else {
            format!(
                "the contact was lost in stance {}: the ground would have to pull with {:.1} N (--ignore-contact lets the run go on)",
                s.step, -s.min_normal_force
            )
        });
    }
    run.failure.as_ref().map(|f| f.describe())
}

/// The human table: the settings, then one row per stance of each run.
fn table(
    entry: &ModelEntry,
    setup: &dyn FtcExperiments,
    deviation: f64,
    runs_json: &[serde_json::Value],
) -> String {
    let mut s = String::new();
    let (_, inputs) = setup.stance_names();
    let (gait, gains) = (setup.gait(), setup.gains());
    let _ = writeln!(s, "{}: gait {:.4} m/s, deviation {:.3} % ({}), gains k1 = {:?}, k2 = {:?}, A = {:?}, gamma = {}, T_cs = {:.4} s", entry.name, gait.step.speed, deviation * 100.0, setup.direction(), gains.k1, gains.k2, gains.a_diag, gains.gamma, gains.t_cs_fraction * gait.step.stance_duration);
    for (r, run) in runs_json.iter().enumerate() {
        if runs_json.len() > 1 {
            let _ = writeln!(s, "run {r}:");
        }
        let _ = write!(
            s,
            "{:>4} {:>5} {:>10} {:>9} {:>9} {:>8} {:>6} {:>8}",
            "step", "conv", "e(T_cs)", "zmp_min", "zmp_max", "L_foot", "feas", "min N"
        );
        for u in &inputs {
            let _ = write!(s, " {:>8}", format!("|{u}|"));
        }
        let _ = writeln!(s, " {:>10}", "e(td)");
        for st in run["steps"].as_array().unwrap() {
            let f = |k: &str| st[k].as_f64().unwrap_or(f64::NAN);
            let _ = write!(
                s,
                "{:>4} {:>5} {:>10.2e} {:>9.4} {:>9.4} {:>8.4} {:>6} {:>8.2}",
                st["step"].as_u64().unwrap_or(0),
                st["converged"].as_bool().unwrap_or(false),
                f("position_error_at_t_cs"),
                f("zmp_min"),
                f("zmp_max"),
                f("foot_length"),
                st["contact_feasible"].as_bool().unwrap_or(false),
                f("min_normal_force")
            );
            for u in &inputs {
                let _ = write!(s, " {:>8.2}", f(&format!("max_abs_{}", u.to_lowercase())));
            }
            let _ = writeln!(s, " {:>10.2e}", f("touchdown_error_norm"));
        }
    }
    s.trim_end().to_string()
}
