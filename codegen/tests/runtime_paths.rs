//! Generated code names the runtime through one module only: every path into the runtime
//! crate is `<runtime>::codegen_api::<item>` (`src/codegen_api.rs`), so that the runtime can
//! be reorganized without touching the code generator.
//!
//! The check walks the tokens of the emitted code (doc comments are string literals there,
//! so prose such as "`stride::linearize`" is not a path) for the fixture, every model in
//! `model/` and the `models.rs` index, with the runtime at `crate` and at `::stride`.

use proc_macro2::{TokenStream, TokenTree};
use std::path::{Path, PathBuf};
use stride_codegen::{compile_with, Config};

const FIXTURE_PATH: &str = "tests/fixtures/spring_pendulum.toml";
const FIXTURE: &str = include_str!("fixtures/spring_pendulum.toml");

/// The one module of the runtime that generated code may name.
const API: &str = "codegen_api";

fn models_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../model")
}

/// Every model file in `model/`, with its text.
fn shipped_models() -> Vec<(String, String)> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(models_dir())
        .expect("model/ is readable")
        .map(|e| e.expect("a directory entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no models in model/");
    files
        .into_iter()
        .map(|p| {
            let text = std::fs::read_to_string(&p).expect("a readable model file");
            (
                format!("model/{}", p.file_name().unwrap().to_string_lossy()),
                text,
            )
        })
        .collect()
}

/// A flat list of the tokens, groups opened (their delimiters dropped).
fn flatten(tokens: TokenStream, out: &mut Vec<TokenTree>) {
    for t in tokens {
        match t {
            TokenTree::Group(g) => flatten(g.stream(), out),
            t => out.push(t),
        }
    }
}

fn is_ident(t: Option<&TokenTree>, name: &str) -> bool {
    matches!(t, Some(TokenTree::Ident(i)) if i == name)
}

fn is_colon(t: Option<&TokenTree>) -> bool {
    matches!(t, Some(TokenTree::Punct(p)) if p.as_char() == ':')
}

/// Each path segment that follows `root::` in `code` (`root` as a path segment: `crate`
/// for the runtime inside stride, `stride` for the runtime `::stride`).
fn segments_after(code: &str, root: &str) -> Vec<String> {
    let file: TokenStream = code.parse().expect("generated code tokenizes");
    let mut flat = Vec::new();
    flatten(file, &mut flat);
    (0..flat.len())
        .filter(|&i| {
            is_ident(flat.get(i), root) && is_colon(flat.get(i + 1)) && is_colon(flat.get(i + 2))
        })
        .map(|i| match flat.get(i + 3) {
            Some(TokenTree::Ident(n)) => n.to_string(),
            other => format!("{other:?}"),
        })
        .collect()
}

/// Each place in `code` where `root::` is followed by something other than `codegen_api`
/// and the `allowed` segments, as `root::next`.
fn stray_paths(code: &str, root: &str, allowed: &[&str]) -> Vec<String> {
    segments_after(code, root)
        .into_iter()
        .filter(|s| s != API && !allowed.contains(&s.as_str()))
        .map(|s| format!("{root}::{s}"))
        .collect()
}

/// Fails with every stray path of `code` (generated from `what`) for runtime `runtime`.
fn check(what: &str, code: &str, runtime: &str) {
    let (root, other) = if runtime == "crate" {
        ("crate", "stride")
    } else {
        ("stride", "crate")
    };
    // No legitimate exceptions today: generated code names nothing in the runtime outside
    // the API, and nothing of `models` by path (a model module names its own items plainly,
    // the index names each model module by its bare name).
    let mut stray = stray_paths(code, root, &[]);
    // the other root must not be named at all: `crate::` in code for `::stride` names the
    // including crate, `stride::` in code for `crate` another copy of the runtime
    stray.extend(
        segments_after(code, other)
            .into_iter()
            .map(|s| format!("{other}::{s}")),
    );
    assert!(
        stray.is_empty(),
        "the code generated from {what} (runtime `{runtime}`) names runtime paths outside \
         `{API}`: {stray:?}"
    );
}

#[test]
fn stray_paths_finds_paths_outside_the_api() {
    let code = "fn f() -> crate::phase::Dynamics<2, 0> { crate::codegen_api::eval_phase(); \
                let x = crate :: registry :: X; }\n/// see `crate::gait`\nstruct S;";
    assert_eq!(
        stray_paths(code, "crate", &[]),
        ["crate::phase", "crate::registry"]
    );
    assert_eq!(
        stray_paths(code, "crate", &["phase", "registry"]),
        Vec::<String>::new()
    );
    assert_eq!(
        stray_paths("pub(crate) fn f() {}", "crate", &[]),
        Vec::<String>::new()
    );
}

#[test]
fn generated_code_names_only_codegen_api() {
    let mut models = vec![(FIXTURE_PATH.to_string(), FIXTURE.to_string())];
    models.extend(shipped_models());
    for runtime in ["crate", "::stride"] {
        for (path, text) in &models {
            let compiled = compile_with(path, text, runtime)
                .unwrap_or_else(|d| panic!("{path} should compile:\n{d}"));
            check(path, &compiled.code, runtime);
            assert!(
                compiled.code.contains(&format!("::{API}::")),
                "{path}: the generated code names no runtime item at all"
            );
        }
    }
}

#[test]
fn the_models_index_names_only_codegen_api() {
    for runtime in ["crate", "::stride"] {
        let out = std::env::temp_dir().join(format!(
            "stride-codegen-runtime-paths-{}-{}",
            std::process::id(),
            runtime.trim_start_matches(':')
        ));
        std::fs::create_dir_all(&out).expect("a temporary folder");
        Config::new()
            .models(models_dir())
            .out_dir(&out)
            .runtime_path(runtime)
            .generate()
            .unwrap_or_else(|e| panic!("the shipped models should generate: {e:?}"));
        let index = std::fs::read_to_string(out.join("models.rs")).expect("models.rs written");
        check("models.rs", &index, runtime);
        assert!(index.contains(&format!("::{API}::ModelEntry")), "{index}");
        assert!(index.contains(&format!("::{API}::RobotVisitor")), "{index}");
        std::fs::remove_dir_all(&out).expect("the temporary folder removed");
    }
}
