//! `stride merge FILE...`: a sharded sweep rendered exactly as the unsharded command prints it.

use crate::shards::{bad_value, load, threshold_values, tune_values};
use crate::threshold::render_threshold;
use crate::tune::{render_tune, tune_csv};
use std::path::{Path, PathBuf};
use stride::experiments::controlled::{ThresholdSearch, TuneSearch, THRESHOLD_STAGES, TUNE_STAGES};
use stride::experiments::shard::Collection;

/// `stride merge`.
#[derive(clap::Args)]
pub struct MergeArgs {
    /// The shards' files (every shard of every stage).
    #[arg(required = true, num_args = 1..)]
    files: Vec<PathBuf>,
    /// Print JSON instead of a table (as the sweep's --json).
    #[arg(long)]
    json: bool,
    /// Write the gain search's one-gain curves as CSV (as `stride tune --csv`).
    #[arg(long)]
    csv: Option<PathBuf>,
}

/// Runs `stride merge`.
pub fn run(args: &MergeArgs) -> Result<(), String> {
    let text = merge_command(&args.files, args.json, args.csv.as_deref())?;
    out!("{text}");
    Ok(())
}

/// The points of the one stage `name` of a sweep, read as `T`; `incomplete` words the error
/// when the files hold none of it.
fn one_stage<T: serde::de::DeserializeOwned>(
    c: &Collection,
    name: &str,
    incomplete: impl Fn(&str) -> String,
) -> Result<Vec<T>, String> {
    let stages = c.stages(&[name]).map_err(|e| e.to_string())?;
    let stage = stages.first().ok_or_else(|| incomplete(name))?;
    stage
        .values
        .iter()
        .map(|v| serde_json::from_value(v.clone()).map_err(|e| bad_value(&stage.name, e)))
        .collect()
}

/// `stride merge FILE...`: the output of the sweep the files hold, as the unsharded command
/// prints it (`seconds` is then the points' summed run time).
fn merge_command(files: &[PathBuf], as_json: bool, csv: Option<&Path>) -> Result<String, String> {
    let c = load(files)?;
    let (sweep, settings) = c
        .sweep()
        .ok_or_else(|| stride::experiments::shard::MergeError::Empty.to_string())?;
    let incomplete = |stage: &str| {
        format!("stage `{stage}` of the {sweep} sweep is not in these files: run every shard of it (with --previous and the files of the stages before it), then merge all the files")
    };
    match sweep {
        "tune" => {
            let search: TuneSearch = serde_json::from_value(settings["search"].clone())
                .map_err(|e| format!("the records' settings are not a gain search's: {e}"))?;
            let stages = c.stages(&TUNE_STAGES).map_err(|e| e.to_string())?;
            if stages.len() < TUNE_STAGES.len() {
                return Err(incomplete(TUNE_STAGES[stages.len()]));
            }
            let values = tune_values(&search, &stages)?;
            let seconds = stages.iter().map(|s| s.seconds).sum();
            let r = search.finish(&values, seconds);
            if let Some(path) = csv {
                std::fs::write(path, tune_csv(&r))
                    .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
            }
            Ok(render_tune(&r, settings["run"].clone(), as_json))
        }
        "threshold" => {
            if csv.is_some() {
                return Err(
                    "--csv is for the gain search's curves; a threshold sweep has none".into(),
                );
            }
            let search: ThresholdSearch = serde_json::from_value(settings["search"].clone())
                .map_err(|e| format!("the records' settings are not a threshold search's: {e}"))?;
            let stages = c.stages(&THRESHOLD_STAGES).map_err(|e| e.to_string())?;
            if stages.len() < THRESHOLD_STAGES.len() {
                return Err(incomplete(THRESHOLD_STAGES[stages.len()]));
            }
            let (rows, refined) = threshold_values(&search, &stages)?;
            let refined = refined.expect("two stages");
            let seconds = stages.iter().map(|s| s.seconds).sum();
            let r = search.finish(rows, refined);
            Ok(render_threshold(
                &r,
                settings["run"].clone(),
                search.foot,
                seconds,
                as_json,
            ))
        }
        "design" => {
            if csv.is_some() {
                return Err("--csv is for the gain search's curves; use `stride design --out DIR` for design.csv".into());
            }
            let o: stride::experiments::design::DesignOptions =
                serde_json::from_value(settings["options"].clone())
                    .map_err(|e| format!("the records' settings are not a design query's: {e}"))?;
            let points: Vec<stride::experiments::design::DesignPoint> = one_stage(
                &c,
                stride::experiments::design::DESIGN_STAGES[0],
                incomplete,
            )?;
            let report = stride::experiments::design::finish(&o, points);
            Ok(crate::design::render_design(&report, as_json))
        }
        "regions" => {
            if csv.is_some() {
                return Err(
                    "--csv is for the gain search's curves; a regions sweep has none".into(),
                );
            }
            let points: Vec<stride::experiments::regions::Point> = one_stage(
                &c,
                stride::experiments::regions::REGIONS_STAGES[0],
                incomplete,
            )?;
            crate::regions::merged(settings, &points, as_json)
        }
        other => Err(format!(
            "the files hold records of `stride {other}`, which stride merge does not know"
        )),
    }
}
