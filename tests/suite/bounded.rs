//! Every input bounded and validated: each finding of the hostile-invocation review, as a
//! command that must refuse at once (exit 2, a sentence naming the option and its range) or
//! finish, under a hang guard, and a property run of hostile values over numeric options.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Runs `stride args` and kills it past `limit`: (exit code, stdout, stderr); a run that
/// needs the limit fails the test (a hang guard, not a speed measurement).
fn guarded(args: &[&str], limit: Duration) -> (i32, String, String) {
    use std::io::Read as _;
    let mut child = Command::new(env!("CARGO_BIN_EXE_stride"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run stride");
    // drain both pipes while waiting, so that a long output cannot block the child
    let drain = |mut r: Box<dyn std::io::Read + Send>| {
        std::thread::spawn(move || {
            let mut s = String::new();
            let _ = r.read_to_string(&mut s);
            s
        })
    };
    let out = drain(Box::new(child.stdout.take().expect("stdout")));
    let err = drain(Box::new(child.stderr.take().expect("stderr")));
    let start = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().expect("wait") {
            break status;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            panic!("`stride {}` ran past {limit:?}", args.join(" "));
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    (
        status.code().unwrap_or(-1),
        out.join().expect("stdout reader"),
        err.join().expect("stderr reader"),
    )
}

/// A command that must be refused at once with exit 2 and a message holding every `words`.
fn refused(args: &[&str], words: &[&str]) {
    let (code, _, err) = guarded(args, Duration::from_secs(20));
    assert_eq!(code, 2, "`stride {}` exited {code}: {err}", args.join(" "));
    for w in words {
        assert!(
            err.contains(w),
            "`stride {}`: `{w}` not in: {err}",
            args.join(" ")
        );
    }
    assert!(
        err.len() < 2000 && !err.contains("00000000000000000000"),
        "`stride {}`: unreadable message: {err}",
        args.join(" ")
    );
}

#[test]
fn parameters_outside_their_sane_range_are_refused_at_once() {
    for p in ["k=1e300", "m_h=1e-300", "k=-1000", "g=0", "g=-9.8"] {
        refused(
            &["gait", "--param", p],
            &["outside the range", "model file"],
        );
    }
    refused(
        &[
            "design",
            "--speed",
            "10",
            "--free",
            "k",
            "--range",
            "k=500..1e300",
        ],
        &["outside the range"],
    );
    refused(&["ftc", "--param", "k=1e10"], &["outside the range"]);
}

#[test]
fn speed_ranges_and_design_parameters_are_checked() {
    refused(&["gaits", "--from", "5", "--to", "1"], &["--from", "--to"]);
    refused(&["gaits", "--from", "1e300"], &["--from", "at most 100"]);
    refused(&["gait", "--speed", "1e300"], &["--speed", "1e300"]);
    refused(
        &[
            "design", "--speed", "3", "--free", "k", "--free", "k", "--range", "k=1..2",
        ],
        &["twice"],
    );
    refused(
        &[
            "design",
            "--speed",
            "3",
            "--free",
            "nope",
            "--range",
            "nope=1..2",
        ],
        &["unknown parameter `nope`"],
    );
    refused(&["tune", "--coarse", "1e300"], &["--coarse"]);
}

#[test]
fn pushes_kicks_and_step_counts_must_act_within_the_run() {
    refused(
        &["ftc", "--push", "100,0,0.1,99999"],
        &["--push", "stance number"],
    );
    refused(
        &["ftc", "--kick", "0.1,99999"],
        &["--kick", "stance number"],
    );
    refused(&["ftc", "--kick", "0.1,1.5"], &["--kick", "whole number"]);
    refused(&["ftc", "--steps", "100000"], &["--steps", "10000"]);
    refused(&["regions", "--steps", "100000"], &["--steps", "10000"]);
    refused(&["tune", "--steps", "1000"], &["--steps", "100"]);
    refused(&["threshold", "--steps", "1000"], &["--steps", "100"]);
    // a run that fails in its first stance computes no more steps than it reports
    let (code, out, err) = guarded(
        &["ftc", "--deviation", "4%", "--steps", "1000", "--json"],
        Duration::from_secs(30),
    );
    assert_eq!(code, 2, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["steps"].as_array().unwrap().len(), 1, "{}", v["steps"]);
}

#[test]
fn negative_numbers_reach_the_range_checks() {
    refused(&["simulate", "--steps", "-1"], &["--steps"]);
    refused(&["ftc", "--foot", "-1"], &["--foot"]);
    refused(
        &[
            "design", "--speed", "-3", "--free", "k", "--range", "k=1..2",
        ],
        &["speed"],
    );
    for (_, _, err) in [guarded(
        &["simulate", "--steps", "-1"],
        Duration::from_secs(20),
    )] {
        assert!(!err.contains("unexpected argument"), "{err}");
    }
}

#[test]
fn states_outside_the_model_are_refused() {
    refused(
        &[
            "dynamics", "--phase", "stance", "--q", "1.5,0,0", "--qd", "0,0,0",
        ],
        &["outside the model's domain", "b"],
    );
    refused(
        &[
            "dynamics", "--phase", "stance", "--q", "1.5,0,-1", "--qd", "0,0,0",
        ],
        &["outside the model's domain"],
    );
    refused(
        &[
            "dynamics",
            "--phase",
            "touchdown",
            "--q",
            "1.5,0.5,0,1",
            "--qd",
            "0,0,1e308,0",
        ],
        &["--qd", "overflow"],
    );
}

#[test]
fn outputs_inputs_and_hints_are_checked_before_the_work() {
    let dir = std::env::temp_dir().join(format!("stride-bounded-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("a-file");
    std::fs::write(&file, "x").unwrap();
    let f = file.to_str().unwrap();
    // --out names a file, not a folder: refused before the grid is searched
    refused(
        &[
            "design",
            "--speed",
            "3",
            "--free",
            "k",
            "--range",
            "k=900..1100",
            "--points",
            "2",
            "--out",
            f,
        ],
        &["--out", "cannot create"],
    );
    // an output that is also an input
    let a0 = dir.join("a0.jsonl");
    let a0 = a0.to_str().unwrap();
    refused(
        &[
            "threshold",
            "--shard",
            "0/2",
            "--jsonl",
            a0,
            "--previous",
            a0,
        ],
        &["also a --previous file"],
    );
    // --previous needs --jsonl
    let (code, _, _) = guarded(&["threshold", "--previous", a0], Duration::from_secs(20));
    assert_eq!(code, 2);
    // a device that never ends is not read for ever
    if std::path::Path::new("/dev/zero").exists() {
        refused(&["merge", "--json", "/dev/zero"], &["larger than"]);
    }
    // the hint of a robot without a passive gait is given once
    let (code, _, err) = guarded(
        &["simulate", "--model", "kneed_runner"],
        Duration::from_secs(20),
    );
    assert_eq!(code, 2);
    assert_eq!(err.matches("--start pose").count(), 1, "{err}");
}

#[test]
fn help_written_to_a_full_device_is_an_error() {
    let Ok(full) = std::fs::OpenOptions::new().write(true).open("/dev/full") else {
        return;
    };
    let status = Command::new(env!("CARGO_BIN_EXE_stride"))
        .arg("--help")
        .stdout(full)
        .stderr(Stdio::null())
        .status()
        .unwrap();
    assert!(!status.success());
}

/// Hostile values for numeric options: huge, tiny, negative, not a number, empty, zero.
const HOSTILE: [&str; 8] = ["1e300", "1e-300", "-1", "-1e300", "NaN", "", "0", "inf"];

/// `(command with its fixed arguments, numeric option)` pairs the property run drives: every
/// numeric option of the commands that answer in about a second. (`tune`, `regions` and
/// `threshold` run for many seconds on legitimate values, tiny or zero ones among them; their
/// bounds are checked one by one above.)
const NUMERIC_OPTIONS: &[(&[&str], &str)] = &[
    (&["gait"], "--speed"),
    (&["gait"], "--max-phase-time"),
    (&["gaits"], "--from"),
    (&["gaits"], "--to"),
    (&["gaits"], "--step"),
    (&["gaits"], "--max-phase-time"),
    (&["simulate"], "--steps"),
    (&["simulate"], "--speed"),
    (&["simulate"], "--deviation"),
    (&["ftc"], "--deviation"),
    (&["ftc"], "--steps"),
    (&["ftc"], "--gamma"),
    (&["ftc"], "--t-cs"),
    (&["ftc"], "--foot"),
    (&["ftc"], "--zmp-min-normal"),
    (&["lqr"], "--deviation"),
    (&["lqr"], "--steps"),
    (&["lqr"], "--intervals"),
    (
        &[
            "design",
            "--free",
            "k",
            "--range",
            "k=900..1100",
            "--points",
            "1",
        ],
        "--speed",
    ),
    (
        &[
            "design",
            "--speed",
            "3",
            "--free",
            "k",
            "--range",
            "k=900..1100",
        ],
        "--points",
    ),
    (&["regions"], "--directions"),
    (&["regions"], "--steps"),
];

#[test]
fn hostile_numbers_in_every_numeric_option_finish_or_are_refused_without_a_panic() {
    let mut slow = Vec::new();
    for (base, option) in NUMERIC_OPTIONS {
        for value in HOSTILE {
            let assignment = format!("{option}={value}");
            let mut args: Vec<&str> = base.to_vec();
            args.push(&assignment);
            args.push("--json");
            let start = Instant::now();
            let (code, out, err) = guarded(&args, Duration::from_secs(60));
            let line = format!("`stride {}`", args.join(" "));
            assert!(code == 0 || code == 2, "{line} exited {code}: {err}");
            assert!(!err.contains("panicked"), "{line} panicked: {err}");
            if code == 0 {
                let v: serde_json::Value = serde_json::from_str(&out)
                    .unwrap_or_else(|e| panic!("{line}: not JSON ({e}): {out}"));
                assert!(!v.is_null(), "{line}");
            } else {
                assert!(!err.trim().is_empty(), "{line}: refused without a sentence");
            }
            if start.elapsed() > Duration::from_secs(15) {
                slow.push(format!("{line}: {:.1?}", start.elapsed()));
            }
        }
    }
    assert!(slow.is_empty(), "runs past 15 s: {slow:#?}");
}
