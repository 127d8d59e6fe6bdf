//! Text, JSON and CSV of the controller experiments (`stride ftc`, `threshold`, `tune`): the
//! library runs them and returns typed results; this module only renders them.

use crate::shards::{
    load, next_stage, summary, threshold_settings, threshold_values, tune_settings, tune_values,
    write_records, ShardArgs, TunePoint,
};
use serde_json::json;
use std::fmt::Write as _;
use stride::control::ftc::ControlledRun;
use stride::experiments::controlled::{
    gain_names, refine, threshold, threshold_sweep, tune, tune_stage, FtcOptions, Setup, Threshold,
    ThresholdSearch, Tune, TuneSearch, MAX_TUNE_COORDINATES, MIN_RESOLUTION, THRESHOLD_STAGES,
    TUNE_STAGES,
};
use stride::experiments::shard::PointRecord;
use stride::model::phase::Phase;
use stride::model::registry::ModelEntry;
use stride::model::robot::Robot;
use stride::sim::deviation::deviated_starts;

/// The run's reports with the foot-length check applied: the first stance whose ZMP leaves
/// a foot centred on the ankle ends the run with failure `zmp_left_foot`.
pub(crate) fn run_json<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    setup: &Setup<R, NS, US, NF, UF>,
    run: &ControlledRun<NS, US>,
) -> serde_json::Value
where
    R: Robot<NS, US, NF, UF>,
{
    let mut steps = Vec::new();
    let mut failure = run
        .failure
        .as_ref()
        .map(|f| serde_json::to_value(f).unwrap());
    for s in &run.steps {
        let left = s.zmp_left_foot(setup.foot);
        let lost = !s.contact_feasible && !setup.ignore_contact;
        let mut v = setup.report_json(s);
        v["zmp_left_foot"] = json!(left);
        steps.push(v);
        if left {
            failure = Some(
                json!({"kind": "zmp_left_foot", "step": s.step, "zmp_min": s.zmp_min, "zmp_max": s.zmp_max, "foot": setup.foot}),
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

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        f64::NAN
    } else {
        v[v.len() / 2]
    }
}

/// What ended a run, as a sentence: its typed failure, or the first stance whose ZMP left
/// the setup's foot (the check of [`run_json`]).
pub(crate) fn failure_sentence<
    R,
    const NS: usize,
    const US: usize,
    const NF: usize,
    const UF: usize,
>(
    setup: &Setup<R, NS, US, NF, UF>,
    run: &ControlledRun<NS, US>,
) -> Option<String>
where
    R: Robot<NS, US, NF, UF>,
{
    let lost =
        |s: &stride::control::ftc::StanceReport| !s.contact_feasible && !setup.ignore_contact;
    if let Some(s) = run
        .steps
        .iter()
        .find(|s| s.zmp_left_foot(setup.foot) || lost(s))
    {
        return Some(if s.zmp_left_foot(setup.foot) {
            format!(
                "the ZMP left the {} m foot in stance {} (it ranged from {:.4} to {:.4} m about the ankle)",
                crate::text::readable(setup.foot), s.step, s.zmp_min, s.zmp_max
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

/// Most steps of each run of a sweep (`tune`, `threshold`): each of its hundreds of runs
/// takes them all unless it fails.
const MAX_SWEEP_STEPS: usize = 100;

/// Refuses more than [`MAX_SWEEP_STEPS`] steps per run of a sweep.
fn sweep_steps(steps: usize) -> Result<(), String> {
    if steps > MAX_SWEEP_STEPS {
        return Err(format!(
            "--steps of a sweep must be from 1 to {MAX_SWEEP_STEPS} per run (each of its hundreds of runs takes them), got {steps}"
        ));
    }
    Ok(())
}

/// Most points of one one-gain curve of `stride tune` (each is a controlled run).
const MAX_CURVE_POINTS: usize = 1000;

/// The text of `stride ftc` and, if a run failed, what failed as a sentence.
pub(crate) struct FtcOutput {
    /// JSON or a table.
    pub text: String,
    /// The first failed run's failure, as a sentence.
    pub failure: Option<String>,
}

/// `stride ftc`: the output text (JSON or a table), or a message for the user.
pub(crate) fn ftc_command<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    entry: &'static ModelEntry,
    o: &FtcOptions,
    as_json: bool,
    csv: Option<&std::path::Path>,
) -> Result<FtcOutput, String>
where
    R: Robot<NS, US, NF, UF>,
{
    let mut setup =
        Setup::<R, NS, US, NF, UF>::from_options(entry, o).map_err(|e| e.to_string())?;
    // a run ends where its report says it failed: no steps past that are computed
    setup.zmp.stop_outside_foot = Some((setup.foot, !setup.ignore_contact));
    let plant = setup.plant();
    let starts = deviated_starts(&setup.gait.x, o.deviation, &setup.direction);
    let runs: Vec<ControlledRun<NS, US>> = starts
        .iter()
        .map(|x0| setup.run(&plant, x0, o.steps))
        .collect();
    if let Some(path) = csv {
        let coords = R::Stance::COORDINATES;
        let mut s = String::from("run,step,t");
        for c in coords {
            let _ = write!(s, ",{c}_err");
        }
        for c in coords {
            let _ = write!(s, ",{c}_dot_err");
        }
        for u in R::Stance::INPUTS {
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
        std::fs::write(path, s).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    }
    let settings = setup.settings(o.deviation, &o.plant_params);
    let runs_json: Vec<serde_json::Value> = runs.iter().map(|r| run_json(&setup, r)).collect();
    let failure = runs.iter().enumerate().find_map(|(i, r)| {
        let which = if runs.len() > 1 {
            format!("run {i}: ")
        } else {
            String::new()
        };
        failure_sentence(&setup, r).map(|f| format!("{which}{f}"))
    });
    if as_json {
        let mut v = if runs_json.len() == 1 {
            runs_json[0].clone()
        } else {
            json!({"runs": runs_json})
        };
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
        v["settings"] = settings;
        v["fixed_point"] = json!(setup.gait.x);
        return Ok(FtcOutput {
            text: serde_json::to_string_pretty(&v).unwrap(),
            failure,
        });
    }
    let mut s = String::new();
    let inputs = R::Stance::INPUTS;
    let _ = writeln!(s, "{}: gait {:.4} m/s, deviation {:.3} % ({}), gains k1 = {:?}, k2 = {:?}, A = {:?}, gamma = {}, T_cs = {:.4} s", entry.name, setup.gait.step.speed, o.deviation * 100.0, setup.direction, setup.gains.k1, setup.gains.k2, setup.gains.a_diag, setup.gains.gamma, setup.gains.t_cs_fraction * setup.gait.step.stance_duration);
    for (r, run) in runs_json.iter().enumerate() {
        if runs_json.len() > 1 {
            let _ = writeln!(s, "run {r}:");
        }
        let _ = write!(
            s,
            "{:>4} {:>5} {:>10} {:>9} {:>9} {:>8} {:>6} {:>8}",
            "step", "conv", "e(T_cs)", "zmp_min", "zmp_max", "L_foot", "feas", "min N"
        );
        for u in inputs {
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
            for u in inputs {
                let _ = write!(s, " {:>8.2}", f(&format!("max_abs_{}", u.to_lowercase())));
            }
            let _ = writeln!(s, " {:>10.2e}", f("touchdown_error_norm"));
        }
    }
    Ok(FtcOutput {
        text: s.trim_end().to_string(),
        failure,
    })
}

/// `stride threshold`: the output text, or a message. With `shards` active, runs its part of
/// the sweep and writes its records instead.
#[allow(clippy::too_many_arguments)]
pub(crate) fn threshold_command<
    R,
    const NS: usize,
    const US: usize,
    const NF: usize,
    const UF: usize,
>(
    entry: &'static ModelEntry,
    o: &FtcOptions,
    max: f64,
    step: f64,
    resolution: f64,
    as_json: bool,
    shards: &ShardArgs,
) -> Result<String, String>
where
    R: Robot<NS, US, NF, UF>,
{
    if !(max > 0.0 && step > 0.0 && step <= max && resolution >= MIN_RESOLUTION) {
        return Err("need --max > 0, 0 < --step <= --max and --resolution >= 0.00001%".into());
    }
    if max / step > 400.0 {
        return Err("the sweep has more than 400 points; raise --step".into());
    }
    sweep_steps(o.steps)?;
    let setup = Setup::<R, NS, US, NF, UF>::from_options(entry, o).map_err(|e| e.to_string())?;
    let search = ThresholdSearch {
        foot: setup.foot,
        steps: o.steps,
        max,
        step,
        resolution,
    };
    let run_settings = setup.settings(0.0, &o.plant_params);
    let progress = |n: usize| eprint!("\r  run {n}");
    if shards.active() {
        return threshold_shard(&setup, &search, run_settings, shards, &progress);
    }
    let t0 = std::time::Instant::now();
    let r = threshold(
        &setup,
        search.foot,
        o.steps,
        max,
        step,
        resolution,
        progress,
    );
    eprintln!();
    Ok(render_threshold(
        &r,
        run_settings,
        search.foot,
        t0.elapsed().as_secs_f64(),
        as_json,
    ))
}

/// One shard of `stride threshold`: the sweep's rows it owns, or (once the sweep is in
/// `--previous`) the refinement, which is one point (shard 0's).
fn threshold_shard<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    setup: &Setup<R, NS, US, NF, UF>,
    search: &ThresholdSearch,
    run_settings: serde_json::Value,
    shards: &ShardArgs,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<String, String>
where
    R: Robot<NS, US, NF, UF>,
{
    let settings = threshold_settings(run_settings, search);
    shards.check()?;
    let previous = load(&shards.previous)?;
    previous
        .expect("threshold", &settings)
        .map_err(|e| e.to_string())?;
    let done = previous
        .stages(&THRESHOLD_STAGES)
        .map_err(|e| e.to_string())?;
    let first = next_stage(&THRESHOLD_STAGES, done.len())?;
    let (mut rows, _) = threshold_values(search, &done)?;
    let shard = shards.shard();
    let record = |stage: &str, total: usize, index: usize, seconds: f64, value| PointRecord {
        sweep: "threshold".into(),
        settings: settings.clone(),
        stage: stage.into(),
        total,
        index,
        shard,
        seconds,
        value,
    };
    let mut records = Vec::new();
    let mut ran = Vec::new();
    if first == "sweep" {
        let total = search.deviations().len();
        let mine = threshold_sweep(setup, search, shard, progress);
        ran.push(("sweep", mine.len(), total));
        for (i, row, seconds) in &mine {
            records.push(record("sweep", total, *i, *seconds, json!(row)));
        }
        rows = mine.into_iter().map(|(_, row, _)| row).collect();
    }
    if shard.is_whole() || first == "refine" {
        let mine = usize::from(shard.owns(0));
        if mine == 1 {
            let t0 = std::time::Instant::now();
            let refined = refine(setup, search, &rows, progress);
            records.push(record(
                "refine",
                1,
                0,
                t0.elapsed().as_secs_f64(),
                json!(refined),
            ));
        }
        ran.push(("refine", mine, 1));
    }
    eprintln!();
    let path = shards.jsonl.as_deref().expect("active");
    write_records(path, &records)?;
    Ok(summary("threshold", shard, &ran, path, &THRESHOLD_STAGES))
}

/// The text of `stride threshold` (JSON or a table) from its result; `seconds` is the run time.
pub(crate) fn render_threshold(
    r: &Threshold,
    settings: serde_json::Value,
    foot: f64,
    seconds: f64,
    as_json: bool,
) -> String {
    if as_json {
        let v = json!({
            "threshold": r.threshold, "threshold_contact_feasible": r.threshold_contact_feasible,
            "spline_estimate": r.spline_estimate, "sweep": r.sweep, "runs": r.runs, "seconds": seconds,
            "settings": settings,
        });
        return serde_json::to_string_pretty(&v).unwrap();
    }
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:>10} {:>12} {:>10}",
        "deviation", "foot length", "contact"
    );
    for row in &r.sweep {
        let _ = writeln!(
            s,
            "{:>9.2}% {:>12.4} {:>10}",
            row.deviation * 100.0,
            row.foot_length,
            if row.contact_feasible {
                "feasible"
            } else {
                "pulls"
            }
        );
    }
    let _ = writeln!(s, "foot {foot:.3} m: threshold {:.4} % (spline estimate {:.4} %), with a feasible contact {:.4} % ({} runs, {seconds:.1} s)", r.threshold * 100.0, r.spline_estimate * 100.0, r.threshold_contact_feasible * 100.0, r.runs);
    s.trim_end().to_string()
}

/// `stride tune`: output text, or a message. Writes the curves as CSV when asked. With
/// `shards` active, runs its part of the search and writes its records instead.
#[allow(clippy::too_many_arguments)]
pub(crate) fn tune_command<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    entry: &'static ModelEntry,
    o: &FtcOptions,
    coarse: f64,
    fine: f64,
    half_width: f64,
    as_json: bool,
    csv: Option<&std::path::Path>,
    shards: &ShardArgs,
) -> Result<String, String>
where
    R: Robot<NS, US, NF, UF>,
{
    sweep_steps(o.steps)?;
    if !((0.0..=1e3).contains(&coarse)
        && coarse > 0.0
        && (0.0..=1e3).contains(&fine)
        && fine > 0.0
        && (0.0..=1e4).contains(&half_width))
    {
        return Err(
            "need 0 < --coarse <= 1000, 0 < --fine <= 1000 and 0 <= --half-width <= 10000 (gains)"
                .into(),
        );
    }
    // each one-gain curve has 2 half-width / fine + 1 points
    let curve_points = 2.0 * half_width / fine + 1.0;
    if curve_points > MAX_CURVE_POINTS as f64 {
        return Err(format!(
            "--half-width {} over --fine {} makes {} points per one-gain curve; at most {MAX_CURVE_POINTS} (raise --fine or lower --half-width)",
            crate::text::readable(half_width),
            crate::text::readable(fine),
            crate::text::readable(curve_points.floor())
        ));
    }
    if NS > MAX_TUNE_COORDINATES {
        return Err(format!("the grid search takes robots with at most {MAX_TUNE_COORDINATES} stance coordinates (3^{} runs per grid); `{}` has {NS}", 2 * MAX_TUNE_COORDINATES, entry.name));
    }
    if shards.active() && csv.is_some() {
        return Err("--csv goes with `stride merge` when the search is sharded (--jsonl)".into());
    }
    let setup = Setup::<R, NS, US, NF, UF>::from_options(entry, o).map_err(|e| e.to_string())?;
    let names = gain_names(NS);
    let n = (half_width / fine).round() as u64;
    let per_grid = 3u64.pow(2 * NS as u32);
    let total = per_grid * 2 + names.len() as u64 * (2 * n + 1);
    if total > 100_000 {
        return Err(format!(
            "the search would run {total} simulations; raise --fine or lower --half-width"
        ));
    }
    let bar = indicatif::ProgressBar::new(total);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} runs, {elapsed} elapsed, {eta} left",
        )
        .unwrap(),
    );
    let run_settings = setup.settings(o.deviation, &o.plant_params);
    if shards.active() {
        let search = TuneSearch {
            center: setup.gains.k(),
            coarse,
            fine,
            half_width,
        };
        let out = tune_shard(&setup, o, &search, run_settings, shards, &|k| bar.inc(k));
        bar.finish_and_clear();
        return out;
    }
    let r = tune(
        &setup,
        o.deviation,
        o.steps,
        coarse,
        fine,
        half_width,
        &|k| bar.inc(k),
    );
    bar.finish_and_clear();
    if let Some(path) = csv {
        std::fs::write(path, tune_csv(&r))
            .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    }
    Ok(render_tune(&r, run_settings, as_json))
}

/// One shard of `stride tune`: its points of the first stage not in `--previous` (of every
/// remaining stage for the whole search).
fn tune_shard<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    setup: &Setup<R, NS, US, NF, UF>,
    o: &FtcOptions,
    search: &TuneSearch,
    run_settings: serde_json::Value,
    shards: &ShardArgs,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<String, String>
where
    R: Robot<NS, US, NF, UF>,
{
    let settings = tune_settings(run_settings, search, o.steps);
    shards.check()?;
    let previous = load(&shards.previous)?;
    previous
        .expect("tune", &settings)
        .map_err(|e| e.to_string())?;
    let done = previous.stages(&TUNE_STAGES).map_err(|e| e.to_string())?;
    next_stage(&TUNE_STAGES, done.len())?;
    let mut values = tune_values(search, &done)?;
    let shard = shards.shard();
    let mut records = Vec::new();
    let mut ran = Vec::new();
    for (stage, name) in TUNE_STAGES.iter().enumerate().skip(done.len()) {
        let points = search.points(stage, &values);
        let mine = tune_stage(setup, o.deviation, o.steps, &points, shard, progress);
        ran.push((*name, mine.len(), points.len()));
        for (i, v, seconds) in &mine {
            let value = TunePoint {
                gains: points[*i].clone(),
                foot_length: *v,
            };
            records.push(PointRecord {
                sweep: "tune".into(),
                settings: settings.clone(),
                stage: name.to_string(),
                total: points.len(),
                index: *i,
                shard,
                seconds: *seconds,
                value: json!(value),
            });
        }
        if !shard.is_whole() {
            break;
        }
        values.push(mine.into_iter().map(|(_, v, _)| v).collect());
    }
    let path = shards.jsonl.as_deref().expect("active");
    write_records(path, &records)?;
    Ok(summary("tune", shard, &ran, path, &TUNE_STAGES))
}

/// The one-gain curves as CSV.
pub(crate) fn tune_csv(r: &Tune) -> String {
    let names = gain_names(r.best_gains.len() / 2);
    let mut s = String::from("gain,value,foot_length\n");
    for c in &r.curves {
        let _ = writeln!(s, "{},{},{}", names[c.gain], c.value, c.foot_length);
    }
    s
}

/// The text of `stride tune` (JSON or text) from its result.
pub(crate) fn render_tune(r: &Tune, settings: serde_json::Value, as_json: bool) -> String {
    let ns = r.best_gains.len() / 2;
    let flat = r.coarse_spread.abs() <= 1e-6 * r.best_foot_length.abs().max(1e-3);
    let note = if flat {
        "the objective is flat in the gains: with an exact model the tracking error is exactly v(t), so K1, K2 drop out (add --plant-param to search under a model error)"
    } else {
        "the gains matter here because the controller's model differs from the robot (or the robot is pushed)"
    };
    if as_json {
        let mut v = serde_json::to_value(r).unwrap();
        v["flat"] = json!(flat);
        v["note"] = json!(note);
        v["settings"] = settings;
        return serde_json::to_string_pretty(&v).unwrap();
    }
    let fmt = |g: &[f64]| {
        g.iter()
            .map(|v| format!("{v:.0}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    format!(
        "best gains k1 = ({}), k2 = ({}): foot length {:.4} m (default gains: {:.4} m)\ncoarse-grid spread {:.3e} m; {note}\n{} runs in {:.1} s",
        fmt(&r.best_gains[..ns]), fmt(&r.best_gains[ns..]), r.best_foot_length, r.paper_foot_length, r.coarse_spread, r.runs, r.seconds
    )
}
