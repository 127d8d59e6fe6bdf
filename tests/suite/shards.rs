//! Sharded sweeps: `--shard K/N` slices merged by `stride merge` print what the unsharded run
//! prints, and bad shard specs and incomplete or mixed merges are refused with a sentence.

use crate::common;
use common::stride;
use std::path::PathBuf;

/// A fresh folder for one test's files.
fn folder(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("stride-shards-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn ok(args: &[&str]) -> String {
    let (code, out, err) = stride(args);
    assert_eq!(code, 0, "stride {args:?}: {err}");
    out
}

/// Exit status 2 and the error, which must be one line of text.
fn refused(args: &[&str]) -> String {
    let (code, out, err) = stride(args);
    assert_eq!(code, 2, "stride {args:?} should fail: {out}{err}");
    assert!(err.starts_with("error: "), "{err}");
    err
}

/// The JSON with every `seconds` (wall time) removed.
fn without_seconds(text: &str) -> serde_json::Value {
    let mut v: serde_json::Value = serde_json::from_str(text).expect("JSON");
    v.as_object_mut().unwrap().remove("seconds");
    v
}

/// The text with the run time (the number before the last ` s`) removed.
fn without_time(text: &str) -> String {
    let cut = text.rfind(" in ").or_else(|| text.rfind(", ")).unwrap();
    text[..cut].to_string()
}

/// Runs every stage of `sweep` as `n` shards (each stage given the files of those before),
/// returning every file written.
fn run_shards(dir: &std::path::Path, sweep: &[&str], stages: usize, n: usize) -> Vec<String> {
    let mut files: Vec<String> = Vec::new();
    for stage in 0..stages {
        let before = files.clone();
        for k in 0..n {
            let f = dir
                .join(format!("s{stage}.{k}.jsonl"))
                .display()
                .to_string();
            let shard = format!("{k}/{n}");
            let mut args: Vec<&str> = sweep.to_vec();
            args.extend(["--shard", &shard, "--jsonl", &f]);
            if !before.is_empty() {
                args.push("--previous");
                args.extend(before.iter().map(String::as_str));
            }
            let out = ok(&args);
            assert!(out.contains(&format!("shard {k}/{n}")), "{out}");
            files.push(f);
        }
    }
    files
}

const TUNE: [&str; 7] = [
    "tune",
    "--model",
    "spring_mass_hopper",
    "--half-width",
    "10",
    "--steps",
    "1",
];

#[test]
fn tune_in_three_shards_merges_to_the_unsharded_search() {
    let dir = folder("tune");
    let sweep = TUNE.to_vec();
    let whole_json = ok(&[&sweep[..], &["--json"]].concat());
    let whole_text = ok(&sweep);
    let files = run_shards(&dir, &sweep, 3, 3);
    let files: Vec<&str> = files.iter().map(String::as_str).collect();
    // the three coarse shards hold 81 distinct points between them
    let coarse_lines: usize = files[..3]
        .iter()
        .map(|f| std::fs::read_to_string(f).unwrap().lines().count())
        .sum();
    assert_eq!(coarse_lines, 81);
    let merged_json = ok(&[&["merge", "--json"][..], &files].concat());
    assert_eq!(without_seconds(&merged_json), without_seconds(&whole_json));
    let v = without_seconds(&merged_json);
    assert_eq!(v["runs"], 81 + 81 + 20);
    let merged_text = ok(&[&["merge"][..], &files].concat());
    assert_eq!(without_time(&merged_text), without_time(&whole_text));
    // the files in any order merge alike
    let mut reversed = files.clone();
    reversed.reverse();
    let again = ok(&[&["merge", "--json"][..], &reversed].concat());
    assert_eq!(without_seconds(&again), without_seconds(&whole_json));
}

const THRESHOLD: [&str; 7] = [
    "threshold",
    "--model",
    "spring_mass_hopper",
    "--max",
    "2%",
    "--step",
    "0.25%",
];

#[test]
fn threshold_in_four_shards_merges_to_the_unsharded_sweep() {
    let dir = folder("threshold");
    let whole_json = ok(&[&THRESHOLD[..], &["--json"]].concat());
    let whole_text = ok(&THRESHOLD);
    let files = run_shards(&dir, &THRESHOLD, 2, 4);
    // the refinement is one point, shard 0's; the other shards' refine files are empty
    assert!(std::fs::read_to_string(&files[5]).unwrap().is_empty());
    let files: Vec<&str> = files.iter().map(String::as_str).collect();
    let merged_json = ok(&[&["merge", "--json"][..], &files].concat());
    assert_eq!(without_seconds(&merged_json), without_seconds(&whole_json));
    let v = without_seconds(&merged_json);
    assert_eq!(v["sweep"].as_array().unwrap().len(), 9);
    let merged_text = ok(&[&["merge"][..], &files].concat());
    assert_eq!(without_time(&merged_text), without_time(&whole_text));
}

#[test]
fn one_machine_writes_every_stage_with_jsonl_alone() {
    let dir = folder("whole");
    let f = dir.join("all.jsonl").display().to_string();
    let whole_json = ok(&[&THRESHOLD[..], &["--json"]].concat());
    ok(&[&THRESHOLD[..], &["--jsonl", &f]].concat());
    let merged = ok(&["merge", "--json", &f]);
    assert_eq!(without_seconds(&merged), without_seconds(&whole_json));
    // nothing is left to run
    let err = refused(&[&THRESHOLD[..], &["--jsonl", "/dev/null", "--previous", &f]].concat());
    assert!(err.contains("stride merge"), "{err}");
}

#[test]
fn bad_shard_specs_are_refused() {
    for (spec, says) in [
        ("3/3", "must be below N = 3"),
        ("1/0", "at least one shard"),
        ("0/10001", "at most 10000 shards"),
        ("a/3", "K/N with whole numbers"),
        ("-1/3", "K/N with whole numbers"),
        ("2", "K/N with whole numbers"),
        ("1/2/3", "K/N with whole numbers"),
    ] {
        let arg = format!("--shard={spec}");
        let err = refused(&["tune", &arg, "--jsonl", "/dev/null"]);
        assert!(err.contains(says), "{spec}: {err}");
    }
    // a shard writes records: --jsonl is required
    let err = refused(&["threshold", "--shard", "0/2"]);
    assert!(err.contains("--jsonl"), "{err}");
    // records or a result, not both
    let err = refused(&["tune", "--jsonl", "/dev/null", "--json"]);
    assert!(err.contains("cannot be used with"), "{err}");
}

#[test]
fn incomplete_duplicate_and_mixed_merges_are_refused() {
    let dir = folder("refused");
    let sweep = THRESHOLD.to_vec();
    let files = run_shards(&dir, &sweep, 1, 3);
    let f: Vec<&str> = files.iter().map(String::as_str).collect();
    // shard 1 missing: the sentence names its indices and the shard
    let err = refused(&["merge", f[0], f[2]]);
    assert!(err.contains("3 of its 9 points are missing"), "{err}");
    assert!(err.contains("indices 1, 4, 7"), "{err}");
    assert!(err.contains("shard 1/3"), "{err}");
    // every sweep shard present, the refinement not run yet
    let err = refused(&["merge", f[0], f[1], f[2]]);
    assert!(err.contains("stage `refine`"), "{err}");
    // a file given twice
    let err = refused(&["merge", f[0], f[1], f[2], f[1]]);
    assert!(err.contains("appears twice"), "{err}");
    // a shard of a sweep with other settings
    let other = dir.join("other.jsonl").display().to_string();
    ok(&[
        "threshold",
        "--model",
        "spring_mass_hopper",
        "--max",
        "2%",
        "--step",
        "0.5%",
        "--shard",
        "1/3",
        "--jsonl",
        &other,
    ]);
    let err = refused(&["merge", f[0], &other, f[2]]);
    assert!(err.contains("other settings"), "{err}");
    assert!(err.contains("/search/step"), "{err}");
    // and as --previous of a run with other settings
    let err = refused(
        &[
            &sweep[..],
            &[
                "--steps",
                "1",
                "--shard",
                "0/3",
                "--jsonl",
                "/dev/null",
                "--previous",
            ],
            &f,
        ]
        .concat(),
    );
    assert!(err.contains("--previous"), "{err}");
    // a file that is not records, and one with none
    let junk = dir.join("junk.jsonl");
    std::fs::write(&junk, "{\"not\": \"a record\"}\n").unwrap();
    let err = refused(&["merge", junk.to_str().unwrap()]);
    assert!(err.contains("junk.jsonl:1 is not a point record"), "{err}");
    let empty = dir.join("empty.jsonl");
    std::fs::write(&empty, "").unwrap();
    let err = refused(&["merge", empty.to_str().unwrap()]);
    assert!(err.contains("no point records"), "{err}");
    let err = refused(&["merge", dir.join("absent.jsonl").to_str().unwrap()]);
    assert!(err.contains("cannot read"), "{err}");
}

#[test]
fn lqr_region_says_it_is_not_shardable() {
    let (code, out, _) = stride(&["lqr-region", "--help"]);
    assert_eq!(code, 0);
    assert!(out.contains("Not shardable"), "{out}");
    let err = refused(&["lqr-region", "--shard", "0/2"]);
    assert!(err.contains("--shard"), "{err}");
}

const REGIONS: [&str; 5] = ["regions", "--sizes", "1", "--directions", "3"];

#[test]
fn regions_in_two_shards_merge_to_the_unsharded_table() {
    let dir = folder("regions");
    let whole_json = ok(&[&REGIONS[..], &["--json"]].concat());
    let whole_text = ok(&REGIONS);
    let files = run_shards(&dir, &REGIONS, 1, 2);
    let files: Vec<&str> = files.iter().map(String::as_str).collect();
    let merged_json = ok(&[&["merge", "--json"][..], &files].concat());
    assert_eq!(merged_json, whole_json);
    let v: serde_json::Value = serde_json::from_str(&merged_json).unwrap();
    assert!(!v["rows"].as_array().unwrap().is_empty());
    assert_eq!(ok(&[&["merge"][..], &files].concat()), whole_text);
    // one shard alone is refused, naming what is missing
    let err = refused(&["merge", files[0]]);
    assert!(
        err.contains("missing") && err.contains("shard 1/2"),
        "{err}"
    );
    // a regions sweep has one stage
    let f = dir.join("again.jsonl").display().to_string();
    let err = refused(&[&REGIONS[..], &["--jsonl", &f, "--previous", files[0]]].concat());
    assert!(err.contains("one stage"), "{err}");
}

const DESIGN: [&str; 9] = [
    "design",
    "--speed",
    "3",
    "--free",
    "k",
    "--range",
    "k=950..1050",
    "--points",
    "3",
];

#[test]
fn design_in_two_shards_merges_to_the_unsharded_query() {
    let dir = folder("design");
    let whole_json = ok(&[&DESIGN[..], &["--json"]].concat());
    let whole_text = ok(&DESIGN);
    let files = run_shards(&dir, &DESIGN, 1, 2);
    let files: Vec<&str> = files.iter().map(String::as_str).collect();
    assert_eq!(ok(&[&["merge", "--json"][..], &files].concat()), whole_json);
    assert_eq!(ok(&[&["merge"][..], &files].concat()), whole_text);
    let v: serde_json::Value = serde_json::from_str(&whole_json).unwrap();
    assert_eq!(v["points"].as_array().unwrap().len(), 3);
    let err = refused(&["merge", files[1]]);
    assert!(
        err.contains("missing") && err.contains("shard 0/2"),
        "{err}"
    );
}

#[test]
fn a_merge_refuses_records_whose_values_cannot_be_the_sweeps() {
    let dir = folder("tampered");
    let f = dir.join("all.jsonl").display().to_string();
    ok(&[&THRESHOLD[..], &["--jsonl", &f]].concat());
    let text = std::fs::read_to_string(&f).unwrap();
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    // the first point of the sweep stage, edited one way at a time
    let edits: [(&str, fn(&mut serde_json::Value), &str); 5] = [
        (
            "null",
            |r| r["value"]["foot_length"] = serde_json::Value::Null,
            "null",
        ),
        (
            "negative",
            |r| r["value"]["foot_length"] = serde_json::json!(-1.0),
            "not negative",
        ),
        (
            "deviation",
            |r| r["value"]["deviation"] = serde_json::json!(0.5),
            "where the search's is",
        ),
        (
            "count",
            |r| r["shard"]["count"] = serde_json::json!(0),
            "cannot hold point",
        ),
        (
            "seconds",
            |r| r["seconds"] = serde_json::json!(-3.0),
            "not a duration",
        ),
    ];
    for (name, edit, says) in edits {
        let mut edited = lines.clone();
        let i = edited
            .iter()
            .position(|r| r["stage"] == "sweep" && r["index"] == 0)
            .expect("the sweep's first point");
        edit(&mut edited[i]);
        let out = dir.join(format!("{name}.jsonl"));
        let body: String = edited.iter().map(|r| format!("{r}\n")).collect();
        std::fs::write(&out, body).unwrap();
        let err = refused(&["merge", "--json", out.to_str().unwrap()]);
        assert!(err.contains(says), "{name}: {err}");
    }
}
