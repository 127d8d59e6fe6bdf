//! Exact constants that overflow 128 bits are an ordinary, located diagnostic: the
//! arithmetic is checked (`Rational`'s operations return `Result<_, Overflow>`), so no
//! panic happens anywhere on the way, not even one caught inside the code generator.
//!
//! Its own test binary, so that the panic hook below sees every panic of the process.

use std::sync::atomic::{AtomicUsize, Ordering};
use stride_codegen::{compile, Config, Diagnostic};

const BIPED: &str = include_str!("../../model/telescopic_biped.toml");
const PATH: &str = "model/bad.toml";

static PANICS: AtomicUsize = AtomicUsize::new(0);

/// Counts every panic of the process (caught or not) from now on.
fn count_panics() {
    static INSTALL: std::sync::Once = std::sync::Once::new();
    INSTALL.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            PANICS.fetch_add(1, Ordering::SeqCst);
            previous(info);
        }));
    });
}

/// The reference model with one more line after the hip's point definition.
fn hip_at(at: &str) -> String {
    let point = "name = \"hip\"\nlink = \"pelvis\"";
    assert_eq!(BIPED.matches(point).count(), 1);
    BIPED.replacen(point, &format!("{point}\nat = {at}"), 1)
}

/// 1-based line and column (in characters) of the only occurrence of `needle`.
fn line_col_of(text: &str, needle: &str) -> (usize, usize) {
    assert_eq!(text.matches(needle).count(), 1, "{needle:?}");
    let before = &text[..text.find(needle).unwrap()];
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    (
        before.matches('\n').count() + 1,
        before[line_start..].chars().count() + 1,
    )
}

fn refused_without_panicking(text: &str) -> Diagnostic {
    count_panics();
    let before = PANICS.load(Ordering::SeqCst);
    let d = match compile(PATH, text) {
        Ok(_) => panic!("the overflowing model compiled"),
        Err(d) => d,
    };
    assert_eq!(
        PANICS.load(Ordering::SeqCst),
        before,
        "compiling panicked (and caught it) on the way to:\n{d}"
    );
    d
}

#[test]
fn an_overflow_in_the_mechanics_is_located_at_the_expression_without_a_panic() {
    // each number is within the literal limits; their products overflow while the
    // mechanics derives the equations
    let text = hip_at("[\"0.123456789 * 1e-3\", 1e9]");
    let d = refused_without_panicking(&text);
    assert_eq!(d.file, PATH);
    assert_eq!(
        (d.line, d.column),
        line_col_of(&text, "0.123456789 * 1e-3"),
        "{d}"
    );
    assert!(
        d.message.contains("too large or too precise"),
        "{}",
        d.message
    );
}

#[test]
fn an_overflow_while_lowering_an_expression_is_located_at_it_without_a_panic() {
    // 10^64 is computed exactly while the expression is lowered
    assert_eq!(BIPED.matches("mass = \"m_h\"").count(), 1);
    let text = BIPED.replacen("mass = \"m_h\"", "mass = \"pow(10, 64) * m_h\"", 1);
    let d = refused_without_panicking(&text);
    assert_eq!(
        (d.line, d.column),
        line_col_of(&text, "pow(10, 64) * m_h"),
        "{d}"
    );
    assert!(d.message.contains("too large or too precise"), "{d}");
}

#[test]
fn the_build_script_entry_point_reports_an_overflow_without_a_panic() {
    count_panics();
    let root = std::env::temp_dir().join(format!("stride-overflow-{}", std::process::id()));
    let (models, out) = (root.join("model"), root.join("out"));
    std::fs::create_dir_all(&models).unwrap();
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(
        models.join("bad.toml"),
        hip_at("[\"0.123456789 * 1e-3\", 1e9]"),
    )
    .unwrap();
    let before = PANICS.load(Ordering::SeqCst);
    let result = Config::new().models(&models).out_dir(&out).generate();
    let written = std::fs::read_dir(&out).unwrap().count();
    std::fs::remove_dir_all(&root).unwrap();
    assert_eq!(PANICS.load(Ordering::SeqCst), before, "generate panicked");
    let errors = result.err().expect("the overflowing model is refused");
    assert!(
        errors
            .iter()
            .any(|e| e.contains("bad.toml:") && e.contains("too large or too precise")),
        "{errors:?}"
    );
    assert_eq!(written, 0, "nothing is written for a bad model");
}
