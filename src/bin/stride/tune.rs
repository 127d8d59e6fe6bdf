//! `stride tune`: the paper's gain search (3⁶ grids, coarse then fine, and the one-gain
//! curves of Fig. 2), whole or one shard of it, with a progress bar; its text, JSON and CSV
//! (which `stride merge` prints too).

use serde_json::json;
use std::fmt::Write as _;
use stride::experiments::controlled::{
    gain_names, FtcExperiments, FtcOptions, Methods, Tune, TuneSearch, MAX_TUNE_COORDINATES,
    TUNE_STAGES,
};
use stride::experiments::shard::PointRecord;

use crate::options::{sweep_steps, CtrlArgs};
use crate::robot::robot_handle;
use crate::shards::{load, next_stage, summary, tune_settings, tune_values, write_records};
use crate::shards::{ShardArgs, TunePoint};
use crate::text::readable;

/// `stride tune`.
#[derive(clap::Args)]
pub struct TuneArgs {
    /// Deviation the foot length is measured at.
    #[arg(long, default_value = "4%", value_parser = stride::sim::deviation::parse_deviation)]
    deviation: f64,
    /// Steps per run.
    #[arg(long, default_value_t = 2)]
    steps: usize,
    /// Coarse grid resolution.
    #[arg(long, default_value_t = 30.0)]
    coarse: f64,
    /// Fine grid resolution (and the curves' step).
    #[arg(long, default_value_t = 5.0)]
    fine: f64,
    /// Half width of the one-gain curves.
    #[arg(long, default_value_t = 60.0)]
    half_width: f64,
    /// Search with the exact model (the objective is then flat: see the output).
    #[arg(long)]
    exact: bool,
    #[command(flatten)]
    ctrl: CtrlArgs,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
    /// Write the one-gain curves as CSV.
    #[arg(long)]
    csv: Option<std::path::PathBuf>,
    #[command(flatten)]
    shards: ShardArgs,
}

/// Most points of one one-gain curve of `stride tune` (each is a controlled run).
const MAX_CURVE_POINTS: usize = 1000;

/// Most simulations one gain search runs.
const MAX_RUNS: u64 = 100_000;

/// Runs `stride tune`.
pub fn run(args: &TuneArgs, methods: Methods) -> Result<(), String> {
    let mut o = args.ctrl.options(args.deviation, args.steps, methods)?;
    let (_, robot) = robot_handle(&args.ctrl.run.robot.model, &[])?;
    let entry = robot.entry();
    // by default the plant carries the model file's model error: with an exact
    // model the gains drop out and the search would mean nothing
    if !args.exact && o.plant_params.is_empty() && o.push.is_empty() && o.kick.is_empty() {
        o.plant_params = robot.controlled().model_error(entry);
    }
    sweep_steps(o.steps)?;
    args.check_grid()?;
    let ns = robot.controlled().stance_coordinates();
    if ns > MAX_TUNE_COORDINATES {
        return Err(format!("the grid search takes robots with at most {MAX_TUNE_COORDINATES} stance coordinates (3^{} runs per grid); `{}` has {ns}", 2 * MAX_TUNE_COORDINATES, entry.name));
    }
    if args.shards.active() && args.csv.is_some() {
        return Err("--csv goes with `stride merge` when the search is sharded (--jsonl)".into());
    }
    let setup = robot
        .controlled()
        .ftc_setup(entry, &o)
        .map_err(|e| e.to_string())?;
    let bar = progress_bar(args.runs(ns)?);
    let run_settings = setup.settings(o.deviation, &o.plant_params);
    let text = if args.shards.active() {
        let search = TuneSearch {
            center: setup.gains().k(),
            coarse: args.coarse,
            fine: args.fine,
            half_width: args.half_width,
        };
        let out = tune_shard(
            setup.as_ref(),
            &o,
            &search,
            run_settings,
            &args.shards,
            &|k| bar.inc(k),
        );
        bar.finish_and_clear();
        out?
    } else {
        let r = setup.tune(
            (o.deviation, o.steps),
            (args.coarse, args.fine, args.half_width),
            &|k| bar.inc(k),
        );
        bar.finish_and_clear();
        if let Some(path) = &args.csv {
            std::fs::write(path, tune_csv(&r))
                .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        }
        render_tune(&r, run_settings, args.json)
    };
    out!("{text}");
    Ok(())
}

impl TuneArgs {
    /// Refuses grid resolutions and curve widths out of range, and curves of too many points.
    fn check_grid(&self) -> Result<(), String> {
        let (coarse, fine, half_width) = (self.coarse, self.fine, self.half_width);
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
                readable(half_width),
                readable(fine),
                readable(curve_points.floor())
            ));
        }
        Ok(())
    }

    /// The simulations of the whole search on a robot of `ns` stance coordinates (two
    /// grids and the curves), refused above [`MAX_RUNS`].
    fn runs(&self, ns: usize) -> Result<u64, String> {
        let n = (self.half_width / self.fine).round() as u64;
        let per_grid = 3u64.pow(2 * ns as u32);
        let total = per_grid * 2 + gain_names(ns).len() as u64 * (2 * n + 1);
        if total > MAX_RUNS {
            return Err(format!(
                "the search would run {total} simulations; raise --fine or lower --half-width"
            ));
        }
        Ok(total)
    }
}

/// The progress bar of `total` runs on stderr.
fn progress_bar(total: u64) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(total);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} runs, {elapsed} elapsed, {eta} left",
        )
        .unwrap(),
    );
    bar
}

/// One shard of `stride tune`: its points of the first stage not in `--previous` (of every
/// remaining stage for the whole search).
fn tune_shard(
    setup: &dyn FtcExperiments,
    o: &FtcOptions,
    search: &TuneSearch,
    run_settings: serde_json::Value,
    shards: &ShardArgs,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<String, String> {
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
        let mine = setup.tune_stage((o.deviation, o.steps), &points, shard, progress);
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
pub fn tune_csv(r: &Tune) -> String {
    let names = gain_names(r.best_gains.len() / 2);
    let mut s = String::from("gain,value,foot_length\n");
    for c in &r.curves {
        let _ = writeln!(s, "{},{},{}", names[c.gain], c.value, c.foot_length);
    }
    s
}

/// The text of `stride tune` (JSON or text) from its result.
pub fn render_tune(r: &Tune, settings: serde_json::Value, as_json: bool) -> String {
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
