//! Fuzzing the model compiler (issue 13): mutated copies of the shipped model files
//! must be refused with a real location or accepted, never panic and never hang.
//!
//! Each input is a shipped model with one to four mutations: characters and
//! tokens inserted, deleted or replaced, string contents spliced from elsewhere
//! in the file, numbers replaced by random ones, and unicode. The run is
//! deterministic (a fixed seed) and bounded, so it runs in CI with `cargo test`:
//! 256 inputs by default, `STRIDE_FUZZ_CASES=N` for a longer run and
//! `STRIDE_FUZZ_SEED=0..255` for other inputs.

use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestCaseError, TestRng, TestRunner};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{channel, RecvTimeoutError};
use std::time::Duration;
use stride_codegen::{compile, Diagnostic};

const SEEDS: &[(&str, &str)] = &[
    (
        "model/telescopic_biped.toml",
        include_str!("../../model/telescopic_biped.toml"),
    ),
    (
        "model/spring_mass_hopper.toml",
        include_str!("../../model/spring_mass_hopper.toml"),
    ),
    (
        "model/torso_biped.toml",
        include_str!("../../model/torso_biped.toml"),
    ),
    (
        "tests/fixtures/spring_pendulum.toml",
        include_str!("fixtures/spring_pendulum.toml"),
    ),
];

/// Fragments that past bugs were made of, and ordinary model syntax.
const TOKENS: &[&str] = &[
    "pow(",
    "pow(pow(pow(pow(a,64),64),64),64)",
    "pow(m_h + m + a + k, 4)",
    "sqrt(",
    "sqrt(-k)",
    "sqrt(a - 1)",
    "sin(",
    "cos(",
    ")",
    "(",
    "//",
    "/*",
    "*/",
    "#",
    "#[cfg(any())] ",
    "-",
    "+",
    "*",
    "/",
    "^",
    ",",
    ".",
    ".x",
    ".y",
    "1e20",
    "1e-20",
    "0.123456789012345678901",
    "1/0",
    "0",
    "-1",
    "nan",
    "inf",
    "Default",
    "Option",
    "Vec",
    "models",
    "Model",
    "ENTRY",
    "f64",
    "pelvis",
    "hip",
    "ankle2",
    "thigh1",
    "q1",
    "b",
    "all",
    "\"all\"",
    "[]",
    "{}",
    "[",
    "]",
    "{",
    "}",
    "=",
    "\"",
    "'",
    "\n",
    " ",
    "\u{2212}",
    "\u{d7}",
    "\u{1F600}",
    "\u{feff}",
    "\u{3bc}",
    "\u{e9}",
    "\u{a0}",
    "[[links]]\n",
    "[phases.x]\n",
    "[events.e]\n",
    "swap = [[\"pelvis\", \"thigh1\"]]\n",
    "along = [\"hip\", \"hip\"]",
    "of = []",
    "r#fn",
    "fn",
    "self",
    "super::",
    "panic!()",
];

/// Paths the inputs are compiled as (the file stem names the generated module).
const PATHS: &[&str] = &[
    "model/fuzz.toml",
    "model/models.toml",
    "model/Option.toml",
    "model/bad-name.toml",
];

#[derive(Clone, Debug)]
enum Mutation {
    Insert(usize, String),
    Delete(usize, usize),
    Replace(usize, usize, String),
    /// Replaces the contents of the k-th quoted string.
    Quoted(usize, String),
    /// Replaces the contents of the k-th quoted string by those of the j-th.
    Splice(usize, usize),
    /// Replaces the k-th number.
    Number(usize, String),
}

fn snippet() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => prop::sample::select(TOKENS).prop_map(String::from),
        2 => any::<char>().prop_map(String::from),
        2 => number(),
        1 => "[a-z_]{1,8}",
    ]
}

fn number() -> impl Strategy<Value = String> {
    prop_oneof![
        any::<i64>().prop_map(|n| n.to_string()),
        any::<f64>().prop_map(|f| format!("{f:e}")),
        any::<f64>().prop_map(|f| format!("{f}")),
        (1usize..40).prop_map(|n| "9".repeat(n)),
        (-40i32..40).prop_map(|e| format!("1e{e}")),
    ]
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (any::<usize>(), snippet()).prop_map(|(p, s)| Mutation::Insert(p, s)),
        (any::<usize>(), 1usize..12).prop_map(|(p, n)| Mutation::Delete(p, n)),
        (any::<usize>(), 1usize..6, snippet()).prop_map(|(p, n, s)| Mutation::Replace(p, n, s)),
        (any::<usize>(), snippet()).prop_map(|(k, s)| Mutation::Quoted(k, s)),
        (any::<usize>(), any::<usize>()).prop_map(|(k, j)| Mutation::Splice(k, j)),
        (any::<usize>(), number()).prop_map(|(k, s)| Mutation::Number(k, s)),
    ]
}

/// The largest character boundary of `text` at or before `p % (len + 1)`.
fn boundary(text: &str, p: usize) -> usize {
    let mut p = p % (text.len() + 1);
    while !text.is_char_boundary(p) {
        p -= 1;
    }
    p
}

/// Byte ranges of the contents of the basic strings `"..."` of `text`, line by line.
fn quoted(text: &str) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut open = None;
    for (i, c) in text.char_indices() {
        match (c, open) {
            ('"', None) => open = Some(i + 1),
            ('"', Some(s)) => {
                out.push((s, i));
                open = None;
            }
            ('\n', _) => open = None,
            _ => {}
        }
    }
    out
}

/// Byte ranges of the numbers of `text`.
fn numbers(text: &str) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = None;
    for (i, c) in text.char_indices().chain([(text.len(), ' ')]) {
        let part = c.is_ascii_digit() || (start.is_some() && (c == '.' || c == 'e'));
        match (part, start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                out.push((s, i));
                start = None;
            }
            _ => {}
        }
    }
    out
}

impl Mutation {
    fn apply(&self, text: &mut String) {
        let replace_nth = |text: &mut String, ranges: Vec<(usize, usize)>, k: usize, s: &str| {
            if let Some(&(a, b)) = ranges.get(k % ranges.len().max(1)) {
                text.replace_range(a..b, s);
            }
        };
        match self {
            Mutation::Insert(p, s) => {
                let p = boundary(text, *p);
                text.insert_str(p, s);
            }
            Mutation::Delete(p, n) => {
                let a = boundary(text, *p);
                let b = boundary(text, a + n).max(a);
                text.replace_range(a..b, "");
            }
            Mutation::Replace(p, n, s) => {
                let a = boundary(text, *p);
                let b = boundary(text, a + n).max(a);
                text.replace_range(a..b, s);
            }
            Mutation::Quoted(k, s) => replace_nth(text, quoted(text), *k, s),
            Mutation::Splice(k, j) => {
                let q = quoted(text);
                if let Some(&(a, b)) = q.get(j % q.len().max(1)) {
                    let from = text[a..b].to_string();
                    replace_nth(text, q, *k, &from);
                }
            }
            Mutation::Number(k, s) => replace_nth(text, numbers(text), *k, s),
        }
    }
}

/// A path and a mutated model text.
fn mutated_model() -> impl Strategy<Value = (String, String)> {
    (
        0..SEEDS.len(),
        prop::collection::vec(mutation(), 1..5),
        prop_oneof![8 => Just(None), 1 => prop::sample::select(PATHS).prop_map(Some)],
    )
        .prop_map(|(i, mutations, path)| {
            let (seed_path, seed) = SEEDS[i];
            let mut text = seed.to_string();
            for m in &mutations {
                m.apply(&mut text);
            }
            (path.unwrap_or(seed_path).to_string(), text)
        })
}

/// Errors about the whole file, which may sit at 1:1.
fn about_the_whole_file(d: &Diagnostic) -> bool {
    [
        "invalid model file",
        "the model has no",
        "the model file's name",
    ]
    .iter()
    .any(|p| d.message.contains(p))
}

/// Compiles on another thread within `limit`: `Ok(None)` if accepted, `Ok(Some(d))` if refused.
fn compile_within(path: &str, text: &str, limit: Duration) -> Result<Option<Diagnostic>, String> {
    let (tx, rx) = channel();
    let (p, t) = (path.to_string(), text.to_string());
    std::thread::spawn(move || {
        let r = std::panic::catch_unwind(|| compile(&p, &t).err());
        let _ = tx.send(r.map_err(|_| ()));
    });
    match rx.recv_timeout(limit) {
        Ok(Ok(d)) => Ok(d),
        Ok(Err(())) => Err("stride_codegen::compile panicked".into()),
        Err(RecvTimeoutError::Timeout) => Err(format!("compile took more than {limit:?}")),
        Err(RecvTimeoutError::Disconnected) => Err("the compiling thread died".into()),
    }
}

/// Why a refusal's location is not real, if it is not.
fn location_problem(text: &str, d: &Diagnostic) -> Option<String> {
    let lines: Vec<&str> = text
        .strip_prefix('\u{feff}')
        .unwrap_or(text)
        .split('\n')
        .collect();
    if d.line < 1 || d.column < 1 {
        return Some("a line or column below 1".into());
    }
    let Some(line) = lines.get(d.line - 1) else {
        return Some(format!(
            "line {} past the end ({} lines)",
            d.line,
            lines.len()
        ));
    };
    if d.column > line.chars().count() + 1 {
        return Some(format!(
            "column {} past the end of line {}",
            d.column, d.line
        ));
    }
    if ["could not derive", "internal error"]
        .iter()
        .any(|p| d.message.contains(p))
    {
        return Some("an internal error".into());
    }
    if (d.line, d.column) == (1, 1) && !about_the_whole_file(d) {
        return Some("the 1:1 fallback for an error that is not about the whole file".into());
    }
    None
}

#[test]
fn mutated_models_never_panic_hang_or_lose_their_location() {
    let cases = std::env::var("STRIDE_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(256);
    let config = Config {
        cases,
        failure_persistence: None,
        max_shrink_iters: 200,
        ..Config::default()
    };
    // A fixed seed by default, so CI runs the same inputs; STRIDE_FUZZ_SEED=N explores others.
    let rng = match std::env::var("STRIDE_FUZZ_SEED")
        .ok()
        .and_then(|v| v.parse::<u8>().ok())
    {
        Some(seed) => TestRng::from_seed(RngAlgorithm::ChaCha, &[seed; 32]),
        None => TestRng::deterministic_rng(RngAlgorithm::ChaCha),
    };
    let mut runner = TestRunner::new_with_rng(config, rng);
    let (tried, refused) = (AtomicUsize::new(0), AtomicUsize::new(0));
    let result = runner.run(&mutated_model(), |(path, text)| {
        tried.fetch_add(1, Ordering::Relaxed);
        let outcome = compile_within(&path, &text, Duration::from_secs(2))
            .map_err(|e| TestCaseError::fail(format!("{path}: {e}")))?;
        if let Some(d) = outcome {
            refused.fetch_add(1, Ordering::Relaxed);
            if let Some(problem) = location_problem(&text, &d) {
                return Err(TestCaseError::fail(format!("{path}: {problem}:\n{d}")));
            }
        }
        Ok(())
    });
    let (tried, refused) = (tried.into_inner(), refused.into_inner());
    eprintln!(
        "fuzz: {tried} inputs (including shrinking), {refused} refused, {} accepted",
        tried - refused
    );
    if let Err(e) = result {
        panic!("{e}");
    }
}

#[test]
fn the_shipped_models_compile() {
    // The control: the unmutated seeds are accepted.
    for (path, text) in SEEDS {
        compile(path, text).unwrap_or_else(|d| panic!("{d}"));
    }
}
