//! `--shard K/N`, `--jsonl` and `--previous` of the sweeps: reading and writing the shards'
//! JSON Lines files (the checks themselves are the library's, [`stride::experiments::shard`]).

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use stride::experiments::controlled::{Refinement, SweepRow, ThresholdSearch, TuneSearch};
use stride::experiments::shard::{Collection, PointRecord, Shard, Stage};

/// Options that run one shard of a sweep.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct ShardArgs {
    /// Run only shard K of N (0 <= K < N <= 10000): the points i of the sweep's next stage with
    /// i mod N = K. Needs --jsonl; merge the N files with `stride merge`.
    #[arg(long, value_name = "K/N", requires = "jsonl")]
    pub shard: Option<Shard>,
    /// Write one JSON object per point (with its index) to this file instead of printing the
    /// result; without --shard, every remaining stage's points (`stride merge --json` then
    /// prints what --json would).
    #[arg(long, value_name = "FILE", conflicts_with = "json")]
    pub jsonl: Option<PathBuf>,
    /// JSON Lines files of the stages already run (every shard of each); this run computes
    /// the first stage they do not hold.
    #[arg(long, value_name = "FILE", num_args = 1.., requires = "jsonl")]
    pub previous: Vec<PathBuf>,
}

impl ShardArgs {
    /// Whether the run writes records rather than its result.
    pub fn active(&self) -> bool {
        self.jsonl.is_some()
    }

    /// The shard (the whole sweep if none was given).
    pub fn shard(&self) -> Shard {
        self.shard.unwrap_or(Shard::WHOLE)
    }
}

/// Largest JSON Lines file `--previous` and `stride merge` read, bytes (a shard of the
/// largest sweep, 100 000 points, takes a few MB).
pub const MAX_SHARD_FILE: u64 = 64 << 20;

/// Reads a whole file of at most [`MAX_SHARD_FILE`] bytes (a device such as /dev/zero is
/// refused when it passes that, instead of being read for ever).
pub fn read_bounded(f: &Path) -> Result<String, String> {
    use std::io::Read as _;
    let file = std::fs::File::open(f).map_err(|e| format!("cannot read {}: {e}", f.display()))?;
    let mut bytes = Vec::new();
    file.take(MAX_SHARD_FILE + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| format!("cannot read {}: {e}", f.display()))?;
    if bytes.len() as u64 > MAX_SHARD_FILE {
        return Err(format!(
            "{} is larger than {MAX_SHARD_FILE} bytes: not a shard's JSON Lines file",
            f.display()
        ));
    }
    String::from_utf8(bytes).map_err(|_| format!("{} is not UTF-8 text", f.display()))
}

impl ShardArgs {
    /// Refuses an output file that is also an input (it would overwrite what it reads).
    pub fn check(&self) -> Result<(), String> {
        let same = |a: &Path, b: &Path| match (a.canonicalize(), b.canonicalize()) {
            (Ok(x), Ok(y)) => x == y,
            _ => a == b,
        };
        if let Some(out) = &self.jsonl {
            if let Some(p) = self.previous.iter().find(|p| same(p, out)) {
                return Err(format!(
                    "--jsonl {} is also a --previous file: this run would overwrite an input; write to a new file",
                    p.display()
                ));
            }
        }
        Ok(())
    }
}

/// Reads JSON Lines files into one checked collection.
pub fn load(files: &[PathBuf]) -> Result<Collection, String> {
    let mut c = Collection::new();
    for f in files {
        let text = read_bounded(f)?;
        c.add(&f.display().to_string(), &text)
            .map_err(|e| e.to_string())?;
    }
    Ok(c)
}

/// Writes the records, one JSON object a line.
pub fn write_records(path: &Path, records: &[PointRecord]) -> Result<(), String> {
    let mut s = String::new();
    for r in records {
        s.push_str(&serde_json::to_string(r).map_err(|e| e.to_string())?);
        s.push('\n');
    }
    std::fs::write(path, s).map_err(|e| format!("cannot write {}: {e}", path.display()))
}

/// The value of one point of the gain search.
#[derive(Serialize, Deserialize)]
pub struct TunePoint {
    /// k11 … k1n, k21 … k2n.
    pub gains: Vec<f64>,
    /// Its foot length, m (left out where the run failed; a `null` is refused).
    #[serde(
        default = "stride::experiments::shard::infinity",
        skip_serializing_if = "stride::experiments::shard::is_failed"
    )]
    pub foot_length: f64,
}

/// The settings every record of a gain search carries.
pub fn tune_settings(
    run: serde_json::Value,
    search: &TuneSearch,
    steps: usize,
) -> serde_json::Value {
    serde_json::json!({"run": run, "search": search, "steps": steps})
}

/// The settings every record of a threshold search carries.
pub fn threshold_settings(run: serde_json::Value, search: &ThresholdSearch) -> serde_json::Value {
    serde_json::json!({"run": run, "search": search})
}

pub fn bad_value(stage: &str, e: impl std::fmt::Display) -> String {
    format!("a record of stage `{stage}` does not hold this sweep's point: {e}")
}

/// The foot lengths of complete tune stages, checked against the gains the search gives.
pub fn tune_values(search: &TuneSearch, stages: &[Stage]) -> Result<Vec<Vec<f64>>, String> {
    let mut values: Vec<Vec<f64>> = Vec::new();
    for (i, stage) in stages.iter().enumerate() {
        let points = search.points(i, &values);
        if points.len() != stage.values.len() {
            return Err(format!("stage `{}` holds {} points, the search has {}: the files come from another version of stride", stage.name, stage.values.len(), points.len()));
        }
        let mut v = Vec::new();
        for (j, (raw, gains)) in stage.values.iter().zip(&points).enumerate() {
            let p: TunePoint =
                serde_json::from_value(raw.clone()).map_err(|e| bad_value(&stage.name, e))?;
            if p.gains != *gains {
                return Err(format!("point {j} of stage `{}` has other gains than the search's: the files come from another version of stride", stage.name));
            }
            if !(p.foot_length >= 0.0) {
                return Err(format!(
                    "point {j} of stage `{}` has foot length {}: a foot length is not negative",
                    stage.name, p.foot_length
                ));
            }
            v.push(p.foot_length);
        }
        values.push(v);
    }
    Ok(values)
}

/// The rows of a complete sweep stage and, if present, the refinement, each checked against
/// `search`: a row's deviation is the one its index gives, its foot length is not negative
/// (infinite where its run failed).
pub fn threshold_values(
    search: &ThresholdSearch,
    stages: &[Stage],
) -> Result<(Vec<SweepRow>, Option<Refinement>), String> {
    let rows = match stages.first() {
        Some(s) => s
            .values
            .iter()
            .map(|v| serde_json::from_value(v.clone()).map_err(|e| bad_value(&s.name, e)))
            .collect::<Result<Vec<SweepRow>, String>>()?,
        None => Vec::new(),
    };
    let grid = search.deviations();
    if !rows.is_empty() && rows.len() != grid.len() {
        return Err(format!(
            "the sweep stage holds {} points, the search has {}: the files come from another version of stride",
            rows.len(),
            grid.len()
        ));
    }
    for (i, (row, want)) in rows.iter().zip(&grid).enumerate() {
        if row.deviation.to_bits() != want.to_bits() {
            return Err(format!(
                "point {i} of stage `sweep` has deviation {} where the search's is {want}: a record was edited or comes from another sweep",
                row.deviation
            ));
        }
        if !(row.foot_length >= 0.0) {
            return Err(format!(
                "point {i} of stage `sweep` has foot length {}: a foot length is not negative",
                row.foot_length
            ));
        }
        if row.failed != row.foot_length.is_infinite() {
            return Err(format!(
                "point {i} of stage `sweep` says failed = {} but {} a foot length: a record was edited",
                row.failed,
                if row.foot_length.is_infinite() { "has no" } else { "has" }
            ));
        }
    }
    let refined = match stages.get(1) {
        Some(s) => {
            Some(serde_json::from_value(s.values[0].clone()).map_err(|e| bad_value(&s.name, e))?)
        }
        None => None,
    };
    Ok((rows, refined))
}

/// What to run after the stages `done` of `order`: the next stage's name, or a message when
/// every stage is done.
pub fn next_stage<'a>(order: &[&'a str], done: usize) -> Result<&'a str, String> {
    order.get(done).copied().ok_or_else(|| {
        "every stage of this sweep is in the --previous files already: `stride merge` them".into()
    })
}

/// One line for the user after a shard's run.
pub fn summary(
    sweep: &str,
    shard: Shard,
    stages: &[(&str, usize, usize)],
    path: &Path,
    order: &[&str],
) -> String {
    let ran: Vec<String> = stages
        .iter()
        .map(|(name, mine, total)| format!("stage `{name}`: {mine} of {total} points"))
        .collect();
    let last = stages
        .last()
        .map_or(0, |s| order.iter().position(|n| *n == s.0).unwrap_or(0));
    let next = match order.get(last + 1) {
        Some(n) => format!(
            "; stage `{n}` comes next: run every shard again with --previous and all files so far"
        ),
        None => "; merge every shard's files with `stride merge`".into(),
    };
    format!(
        "stride {sweep}, shard {shard}: {} written to {}{next}",
        ran.join(", "),
        path.display()
    )
}
