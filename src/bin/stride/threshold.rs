//! `stride threshold`: the largest deviation the finite-time controller handles within a foot
//! (paper section 4.3): the sweep and its bisection, whole or one shard of it, and its text
//! and JSON (which `stride merge` prints too).

use serde_json::json;
use std::fmt::Write as _;
use stride::experiments::controlled::{
    FtcExperiments, Methods, Threshold, ThresholdSearch, MIN_RESOLUTION, THRESHOLD_STAGES,
};
use stride::experiments::shard::PointRecord;

use crate::options::{sweep_steps, CtrlArgs, JsonArg};
use crate::robot::robot_handle;
use crate::shards::{
    load, next_stage, summary, threshold_settings, threshold_values, write_records, ShardArgs,
};

/// `stride threshold`.
#[derive(clap::Args)]
pub struct ThresholdArgs {
    /// Steps per run (the largest foot length over them counts).
    #[arg(long, default_value_t = 2)]
    steps: usize,
    /// Largest deviation of the sweep.
    #[arg(long, default_value = "10%", value_parser = stride::sim::deviation::parse_deviation)]
    max: f64,
    /// Sweep step.
    #[arg(long, default_value = "0.5%", value_parser = stride::sim::deviation::parse_deviation)]
    step: f64,
    /// Resolution of the bisection refinement (absolute).
    #[arg(long, default_value = "0.001%", value_parser = stride::sim::deviation::parse_deviation)]
    resolution: f64,
    #[command(flatten)]
    ctrl: CtrlArgs,
    #[command(flatten)]
    output: JsonArg,
    #[command(flatten)]
    shards: ShardArgs,
}

/// The foot of the paper's section 4.3, m, where `--foot` is not given.
const PAPER_FOOT: f64 = 0.30;

/// Runs `stride threshold`.
pub fn run(args: &ThresholdArgs, methods: Methods) -> Result<(), String> {
    let mut o = args.ctrl.options(0.0, args.steps, methods)?;
    o.foot = Some(o.foot.unwrap_or(PAPER_FOOT));
    let (_, robot) = robot_handle(&args.ctrl.run.robot.model, &[])?;
    let (max, step, resolution) = (args.max, args.step, args.resolution);
    if !(max > 0.0 && step > 0.0 && step <= max && resolution >= MIN_RESOLUTION) {
        return Err("need --max > 0, 0 < --step <= --max and --resolution >= 0.00001%".into());
    }
    if max / step > 400.0 {
        return Err("the sweep has more than 400 points; raise --step".into());
    }
    sweep_steps(o.steps)?;
    let setup = robot
        .controlled()
        .ftc_setup(robot.entry(), &o)
        .map_err(|e| e.to_string())?;
    let search = ThresholdSearch {
        foot: setup.foot(),
        steps: o.steps,
        max,
        step,
        resolution,
    };
    let run_settings = setup.settings(0.0, &o.plant_params);
    let progress = |n: usize| eprint!("\r  run {n}");
    let text = if args.shards.active() {
        threshold_shard(
            setup.as_ref(),
            &search,
            run_settings,
            &args.shards,
            &progress,
        )?
    } else {
        let t0 = std::time::Instant::now();
        let r = setup.threshold(search.foot, o.steps, (max, step, resolution), &progress);
        eprintln!();
        render_threshold(
            &r,
            run_settings,
            search.foot,
            t0.elapsed().as_secs_f64(),
            args.output.json,
        )
    };
    out!("{text}");
    Ok(())
}

/// One shard of `stride threshold`: the sweep's rows it owns, or (once the sweep is in
/// `--previous`) the refinement, which is one point (shard 0's).
fn threshold_shard(
    setup: &dyn FtcExperiments,
    search: &ThresholdSearch,
    run_settings: serde_json::Value,
    shards: &ShardArgs,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<String, String> {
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
        let mine = setup.threshold_sweep(search, shard, progress);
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
            let refined = setup.refine(search, &rows, progress);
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
pub fn render_threshold(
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
