//! Sweeps larger than one machine: the `--shard K/N` slice of a sweep's points, the JSON Lines
//! record each shard writes per point, and the merge that checks the shards are one complete
//! sweep before joining them.
//!
//! A sweep is a sequence of *stages* (the gain search's coarse grid, fine grid and curves; the
//! threshold's sweep and its refinement); each stage's points follow from the results of the
//! stages before it, so a stage is sharded only once those are merged. Point `i` of a stage
//! belongs to shard `i mod N`. Within one shard, rayon runs the points in parallel.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Most shards a sweep is split into.
pub const MAX_SHARDS: usize = 10_000;

/// Shard `index` of `count`: the points `i` with `i mod count == index`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// K, in `0..count`.
    pub index: usize,
    /// N, in `1..=MAX_SHARDS`.
    pub count: usize,
}

impl Shard {
    /// The whole sweep (shard 0 of 1).
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// Whether point `i` belongs to this shard.
    pub fn owns(&self, i: usize) -> bool {
        i % self.count == self.index
    }

    /// Whether this is the whole sweep.
    pub fn is_whole(&self) -> bool {
        self.count == 1
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// A `--shard` value that is not a shard.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ShardError {
    /// Not of the form `K/N` with two whole numbers.
    Syntax {
        /// What was given.
        spec: String,
    },
    /// N is zero.
    NoShards,
    /// N is above [`MAX_SHARDS`].
    TooMany {
        /// The N given.
        count: usize,
    },
    /// K is not below N.
    IndexTooLarge {
        /// The K given.
        index: usize,
        /// The N given.
        count: usize,
    },
}

impl std::fmt::Display for ShardError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ShardError::Syntax { spec } => write!(
                f,
                "a shard is K/N with whole numbers 0 <= K < N (e.g. 0/4), got `{spec}`"
            ),
            ShardError::NoShards => write!(f, "a sweep needs at least one shard (N >= 1)"),
            ShardError::TooMany { count } => {
                write!(f, "at most {MAX_SHARDS} shards, got {count}")
            }
            ShardError::IndexTooLarge { index, count } => write!(
                f,
                "shard {index}/{count} does not exist: K counts from 0 and must be below N = {count}"
            ),
        }
    }
}

impl std::error::Error for ShardError {}

impl std::str::FromStr for Shard {
    type Err = ShardError;

    fn from_str(s: &str) -> Result<Shard, ShardError> {
        let syntax = || ShardError::Syntax {
            spec: s.to_string(),
        };
        let (k, n) = s.split_once('/').ok_or_else(syntax)?;
        let whole = |t: &str| -> Result<usize, ShardError> {
            let t = t.trim();
            if t.is_empty() || !t.bytes().all(|b| b.is_ascii_digit()) {
                return Err(syntax());
            }
            // more digits than fit: certainly too many
            t.parse().or(Ok(usize::MAX))
        };
        let (index, count) = (whole(k)?, whole(n)?);
        if count == 0 {
            return Err(ShardError::NoShards);
        }
        if count > MAX_SHARDS {
            return Err(ShardError::TooMany { count });
        }
        if index >= count {
            return Err(ShardError::IndexTooLarge { index, count });
        }
        Ok(Shard { index, count })
    }
}

/// One line of a shard's output: one point of one stage of a sweep.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PointRecord {
    /// The sweep's command (`tune`, `threshold`).
    pub sweep: String,
    /// Everything that determines the sweep's results; shards of one sweep agree on it.
    pub settings: serde_json::Value,
    /// The stage's name.
    pub stage: String,
    /// Points in the stage.
    pub total: usize,
    /// This point's index in the stage, in `0..total`.
    pub index: usize,
    /// The shard that ran it.
    pub shard: Shard,
    /// Wall time of the point's run(s), s.
    pub seconds: f64,
    /// The point's result.
    pub value: serde_json::Value,
}

/// Shards that are not one complete sweep, or a line that is not a record.
#[derive(Clone, Debug, PartialEq)]
pub enum MergeError {
    /// No records at all.
    Empty,
    /// A line that is not a point record.
    Parse {
        /// `file:line`.
        at: String,
        /// The parser's message.
        message: String,
    },
    /// A record of another sweep.
    OtherSweep {
        /// `file:line`.
        at: String,
        /// The first record's sweep.
        expected: String,
        /// This record's.
        found: String,
    },
    /// A record with other settings.
    OtherSettings {
        /// `file:line`.
        at: String,
        /// The first setting that differs (a JSON pointer).
        key: String,
    },
    /// A stage whose records disagree on its number of points.
    OtherTotal {
        /// `file:line`.
        at: String,
        /// The stage.
        stage: String,
        /// The first record's total.
        expected: usize,
        /// This record's.
        found: usize,
    },
    /// An index outside `0..total`.
    OutOfRange {
        /// `file:line`.
        at: String,
        /// The index.
        index: usize,
        /// The stage's total.
        total: usize,
    },
    /// A record whose fields cannot be what a shard wrote.
    BadRecord {
        /// `file:line`.
        at: String,
        /// Why, in a sentence.
        reason: String,
    },
    /// The same point twice.
    Duplicate {
        /// The stage.
        stage: String,
        /// The point's index.
        index: usize,
        /// Where it first appeared.
        first: String,
        /// Where it appeared again.
        again: String,
    },
    /// A stage with points missing.
    Missing {
        /// The stage.
        stage: String,
        /// The missing indices.
        missing: Vec<usize>,
        /// The stage's total.
        total: usize,
        /// The shards that would hold them, if the records present agree on N.
        shards: Vec<Shard>,
    },
    /// Earlier stages' records (`--previous`) of a run with other settings than this one.
    NotThisRun {
        /// `file:line`.
        at: String,
        /// The first setting that differs (a JSON pointer).
        key: String,
    },
    /// A stage the sweep does not have.
    UnknownStage {
        /// `file:line`.
        at: String,
        /// The stage.
        stage: String,
    },
    /// A later stage without an earlier one.
    StageBeforeMissing {
        /// The stage present.
        present: String,
        /// The earlier stage absent.
        absent: String,
    },
}

/// `3, 7, 11–20`: indices as runs, at most 20 runs (then "and N more").
fn ranges(v: &[usize]) -> String {
    let mut runs: Vec<(usize, usize)> = Vec::new();
    for &i in v {
        match runs.last_mut() {
            Some((_, hi)) if *hi + 1 == i => *hi = i,
            _ => runs.push((i, i)),
        }
    }
    let shown: Vec<String> = runs
        .iter()
        .take(20)
        .map(|&(a, b)| {
            if a == b {
                a.to_string()
            } else {
                format!("{a}–{b}")
            }
        })
        .collect();
    let mut s = shown.join(", ");
    if runs.len() > 20 {
        s.push_str(&format!(" and {} more ranges", runs.len() - 20));
    }
    s
}

impl std::fmt::Display for MergeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            MergeError::Empty => write!(f, "the files hold no point records"),
            MergeError::Parse { at, message } => {
                write!(f, "{at} is not a point record of a sharded sweep: {message}")
            }
            MergeError::OtherSweep {
                at,
                expected,
                found,
            } => write!(
                f,
                "{at} is a record of `stride {found}`, the first file's of `stride {expected}`: merge one sweep at a time"
            ),
            MergeError::OtherSettings { at, key } => write!(
                f,
                "{at} comes from a sweep with other settings ({key} differs from the first record's): merge shards of one sweep only"
            ),
            MergeError::OtherTotal {
                at,
                stage,
                expected,
                found,
            } => write!(
                f,
                "{at} says stage `{stage}` has {found} points, an earlier record {expected}"
            ),
            MergeError::BadRecord { at, reason } => write!(f, "{at}: {reason}"),
            MergeError::OutOfRange { at, index, total } => {
                write!(f, "{at} has index {index}, outside 0..{total}")
            }
            MergeError::Duplicate {
                stage,
                index,
                first,
                again,
            } => write!(
                f,
                "point {index} of stage `{stage}` appears twice ({first} and {again}): give each shard's file once"
            ),
            MergeError::Missing {
                stage,
                missing,
                total,
                shards,
            } => {
                write!(
                    f,
                    "stage `{stage}` is incomplete: {} of its {total} points are missing (indices {})",
                    missing.len(),
                    ranges(missing)
                )?;
                if shards.is_empty() {
                    write!(f, "; run the shards that hold them and merge again")
                } else {
                    let names: Vec<String> = shards.iter().map(Shard::to_string).collect();
                    write!(
                        f,
                        "; they belong to shard{} {}: run {} and merge again",
                        if names.len() == 1 { "" } else { "s" },
                        names.join(", "),
                        if names.len() == 1 { "it" } else { "them" }
                    )
                }
            }
            MergeError::NotThisRun { at, key } => write!(
                f,
                "{at} (--previous) comes from a sweep with other settings than this run's ({key} differs): give the files of this sweep's earlier stages"
            ),
            MergeError::UnknownStage { at, stage } => {
                write!(f, "{at} is of a stage `{stage}` this sweep does not have")
            }
            MergeError::StageBeforeMissing { present, absent } => write!(
                f,
                "stage `{present}` is given but the stage before it, `{absent}`, is not: give its files too"
            ),
        }
    }
}

impl std::error::Error for MergeError {}

/// The first JSON pointer at which `a` and `b` differ (`""`: they are equal).
fn first_difference(a: &serde_json::Value, b: &serde_json::Value, at: String) -> Option<String> {
    use serde_json::Value;
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            for (k, va) in x {
                match y.get(k) {
                    Some(vb) => {
                        if let Some(d) = first_difference(va, vb, format!("{at}/{k}")) {
                            return Some(d);
                        }
                    }
                    None => return Some(format!("{at}/{k}")),
                }
            }
            y.keys()
                .find(|k| !x.contains_key(*k))
                .map(|k| format!("{at}/{k}"))
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => x
            .iter()
            .zip(y)
            .enumerate()
            .find_map(|(i, (va, vb))| first_difference(va, vb, format!("{at}/{i}"))),
        _ if a == b => None,
        _ => Some(if at.is_empty() { "/".into() } else { at }),
    }
}

/// One stage's points, each with where it came from.
#[derive(Clone, Debug, Default)]
struct StagePoints {
    total: usize,
    points: BTreeMap<usize, (String, PointRecord)>,
}

/// Records gathered from shards' files, checked as they are added.
#[derive(Clone, Debug, Default)]
pub struct Collection {
    first: Option<(String, serde_json::Value)>,
    stages: BTreeMap<String, StagePoints>,
}

/// One complete stage, its points' values in index order.
#[derive(Clone, Debug, PartialEq)]
pub struct Stage {
    /// The stage's name.
    pub name: String,
    /// Each point's value, index 0 first.
    pub values: Vec<serde_json::Value>,
    /// The points' summed wall time, s.
    pub seconds: f64,
}

impl Collection {
    /// An empty collection.
    pub fn new() -> Collection {
        Collection::default()
    }

    /// Adds the JSON Lines `text` of the file `source` (blank lines are skipped).
    pub fn add(&mut self, source: &str, text: &str) -> Result<(), MergeError> {
        for (n, line) in text.lines().enumerate() {
            if line.trim().is_empty() {
                continue;
            }
            let at = format!("{source}:{}", n + 1);
            let r: PointRecord = serde_json::from_str(line).map_err(|e| MergeError::Parse {
                at: at.clone(),
                message: e.to_string(),
            })?;
            self.push(at, r)?;
        }
        Ok(())
    }

    /// Adds one record found at `at`.
    pub fn push(&mut self, at: String, r: PointRecord) -> Result<(), MergeError> {
        match &self.first {
            None => self.first = Some((r.sweep.clone(), r.settings.clone())),
            Some((sweep, settings)) => {
                if *sweep != r.sweep {
                    return Err(MergeError::OtherSweep {
                        at,
                        expected: sweep.clone(),
                        found: r.sweep,
                    });
                }
                if let Some(key) = first_difference(settings, &r.settings, String::new()) {
                    return Err(MergeError::OtherSettings { at, key });
                }
            }
        }
        let stage = self
            .stages
            .entry(r.stage.clone())
            .or_insert_with(|| StagePoints {
                total: r.total,
                points: BTreeMap::new(),
            });
        if stage.total != r.total {
            return Err(MergeError::OtherTotal {
                at,
                stage: r.stage,
                expected: stage.total,
                found: r.total,
            });
        }
        let shard_ok = (1..=MAX_SHARDS).contains(&r.shard.count)
            && r.shard.index < r.shard.count
            && r.shard.owns(r.index);
        if !shard_ok {
            return Err(MergeError::BadRecord {
                at,
                reason: format!(
                    "its shard {}/{} cannot hold point {} (a shard K/N has 0 <= K < N <= {MAX_SHARDS} and holds the points i with i mod N = K)",
                    r.shard.index, r.shard.count, r.index
                ),
            });
        }
        if !(r.seconds.is_finite() && r.seconds >= 0.0) {
            return Err(MergeError::BadRecord {
                at,
                reason: format!("its wall time {} s is not a duration", r.seconds),
            });
        }
        if r.index >= r.total {
            return Err(MergeError::OutOfRange {
                at,
                index: r.index,
                total: r.total,
            });
        }
        if let Some((first, _)) = stage.points.get(&r.index) {
            return Err(MergeError::Duplicate {
                stage: r.stage,
                index: r.index,
                first: first.clone(),
                again: at,
            });
        }
        stage.points.insert(r.index, (at, r));
        Ok(())
    }

    /// Checks that the records gathered are of `sweep` with `settings` (true when empty): what
    /// a shard of a later stage checks of the earlier stages' files it is given.
    pub fn expect(&self, sweep: &str, settings: &serde_json::Value) -> Result<(), MergeError> {
        let Some((found, theirs)) = &self.first else {
            return Ok(());
        };
        let at = self
            .stages
            .values()
            .flat_map(|s| s.points.values())
            .next()
            .map_or(String::new(), |p| p.0.clone());
        if found != sweep {
            return Err(MergeError::OtherSweep {
                at,
                expected: sweep.to_string(),
                found: found.clone(),
            });
        }
        match first_difference(settings, theirs, String::new()) {
            Some(key) => Err(MergeError::NotThisRun { at, key }),
            None => Ok(()),
        }
    }

    /// The sweep's command and settings (`None`: nothing added yet).
    pub fn sweep(&self) -> Option<(&str, &serde_json::Value)> {
        self.first.as_ref().map(|(s, v)| (s.as_str(), v))
    }

    /// The complete stages, in the sweep's order `order`: every stage given must be known,
    /// complete, and come after the stages before it in `order`. A sweep whose stages are all
    /// present gives `order.len()` stages.
    pub fn stages(&self, order: &[&str]) -> Result<Vec<Stage>, MergeError> {
        if let Some((name, s)) = self
            .stages
            .iter()
            .find(|(n, _)| !order.contains(&n.as_str()))
        {
            let at = s
                .points
                .values()
                .next()
                .map_or(String::new(), |p| p.0.clone());
            return Err(MergeError::UnknownStage {
                at,
                stage: name.clone(),
            });
        }
        let mut out = Vec::new();
        for (i, name) in order.iter().enumerate() {
            let Some(s) = self.stages.get(*name) else {
                if let Some(later) = order[i + 1..]
                    .iter()
                    .find(|n| self.stages.contains_key(**n))
                {
                    return Err(MergeError::StageBeforeMissing {
                        present: later.to_string(),
                        absent: name.to_string(),
                    });
                }
                break;
            };
            let missing: Vec<usize> = (0..s.total).filter(|i| !s.points.contains_key(i)).collect();
            if !missing.is_empty() {
                let counts: std::collections::BTreeSet<usize> =
                    s.points.values().map(|(_, r)| r.shard.count).collect();
                let shards = match counts.into_iter().collect::<Vec<_>>()[..] {
                    [n] => {
                        let ks: std::collections::BTreeSet<usize> =
                            missing.iter().map(|i| i % n).collect();
                        ks.into_iter()
                            .map(|index| Shard { index, count: n })
                            .collect()
                    }
                    _ => Vec::new(),
                };
                return Err(MergeError::Missing {
                    stage: name.to_string(),
                    missing,
                    total: s.total,
                    shards,
                });
            }
            out.push(Stage {
                name: name.to_string(),
                values: s.points.values().map(|(_, r)| r.value.clone()).collect(),
                seconds: s.points.values().map(|(_, r)| r.seconds).sum(),
            });
        }
        Ok(out)
    }
}

/// `+∞`: what a failed run's foot length reads as where the record leaves it out (records
/// and outputs write no foot length for a failed run, never `null`; a `null` is refused).
pub fn infinity() -> f64 {
    f64::INFINITY
}

/// Whether a foot length is left out of a record or an output: a failed run's (infinite).
pub fn is_failed(v: &f64) -> bool {
    v.is_infinite()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_are_compact() {
        assert_eq!(ranges(&[3, 7, 11, 12, 13]), "3, 7, 11–13");
    }

    #[test]
    fn shard_specs_parse_or_say_why_not() {
        assert_eq!("2/5".parse(), Ok(Shard { index: 2, count: 5 }));
        assert_eq!(
            "5/5".parse::<Shard>(),
            Err(ShardError::IndexTooLarge { index: 5, count: 5 })
        );
        assert_eq!("0/0".parse::<Shard>(), Err(ShardError::NoShards));
        assert_eq!(
            "0/99999999999999999999999".parse::<Shard>(),
            Err(ShardError::TooMany { count: usize::MAX })
        );
        assert!(matches!(
            "+1/2".parse::<Shard>(),
            Err(ShardError::Syntax { .. })
        ));
    }

    fn record(stage: &str, index: usize, total: usize, step: f64) -> PointRecord {
        PointRecord {
            sweep: "threshold".into(),
            settings: serde_json::json!({"search": {"step": step}}),
            stage: stage.into(),
            total,
            index,
            shard: Shard {
                index: index % 2,
                count: 2,
            },
            seconds: 0.5,
            value: serde_json::json!(index),
        }
    }

    #[test]
    fn a_collection_orders_points_and_refuses_gaps() {
        let mut c = Collection::new();
        for i in [3, 0, 2, 1] {
            c.push(format!("f:{i}"), record("sweep", i, 4, 0.1))
                .unwrap();
        }
        let stages = c.stages(&["sweep", "refine"]).unwrap();
        assert_eq!(stages.len(), 1);
        assert_eq!(stages[0].values, [0, 1, 2, 3].map(|i| serde_json::json!(i)));
        assert_eq!(stages[0].seconds, 2.0);
        let mut gap = Collection::new();
        gap.push("g:1".into(), record("sweep", 0, 4, 0.1)).unwrap();
        gap.push("g:2".into(), record("sweep", 2, 4, 0.1)).unwrap();
        let e = gap.stages(&["sweep"]).unwrap_err();
        assert!(
            matches!(&e, MergeError::Missing { missing, .. } if *missing == [1, 3]),
            "{e}"
        );
        assert!(e.to_string().contains("shard 1/2"), "{e}");
        let e = gap
            .push("g:3".into(), record("sweep", 1, 4, 0.2))
            .unwrap_err();
        assert_eq!(
            e,
            MergeError::OtherSettings {
                at: "g:3".into(),
                key: "/search/step".into()
            }
        );
        let e = gap
            .push("g:4".into(), record("sweep", 4, 4, 0.1))
            .unwrap_err();
        assert!(matches!(e, MergeError::OutOfRange { index: 4, .. }));
        let mut late = Collection::new();
        late.push("h:1".into(), record("refine", 0, 1, 0.1))
            .unwrap();
        assert!(matches!(
            late.stages(&["sweep", "refine"]),
            Err(MergeError::StageBeforeMissing { .. })
        ));
    }

    #[test]
    fn every_point_has_one_shard() {
        let shards: Vec<Shard> = (0..7).map(|k| Shard { index: k, count: 7 }).collect();
        for i in 0..100 {
            assert_eq!(shards.iter().filter(|s| s.owns(i)).count(), 1);
        }
    }
}
