//! Model files are untrusted input: every broken variant of the reference model
//! must be refused with a diagnostic that points at the offending fragment
//! (file, line, column) and says what is wrong, and must never panic or generate code.
//!
//! Each case replaces one precise fragment of `model/telescopic_biped.toml`. The
//! expected line and column are computed from where the fragment sits in the mutated
//! text, so the cases survive edits elsewhere in the reference model.

use std::path::PathBuf;
use stride_codegen::{compile, Config, Diagnostic};

const BIPED: &str = include_str!("../../model/telescopic_biped.toml");
const PATH: &str = "model/bad.toml";

/// `text` with its only occurrence of `from` replaced by `to`.
fn replace_in(text: &str, from: &str, to: &str) -> String {
    assert_eq!(
        text.matches(from).count(),
        1,
        "the fragment {from:?} must occur exactly once"
    );
    text.replacen(from, to, 1)
}

/// The reference model with its only occurrence of `from` replaced by `to`.
fn mutate(from: &str, to: &str) -> String {
    replace_in(BIPED, from, to)
}

/// Byte offset of `needle` inside the only occurrence of `context` in `text`.
fn offset_of(text: &str, context: &str, needle: &str) -> usize {
    assert_eq!(
        text.matches(context).count(),
        1,
        "the context {context:?} must occur exactly once"
    );
    let inner = context
        .find(needle)
        .unwrap_or_else(|| panic!("{needle:?} is not in {context:?}"));
    text.find(context).unwrap() + inner
}

/// 1-based line and column (in characters) of a byte offset.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    (line, before[line_start..].chars().count() + 1)
}

/// Compiles `text` as `path`, expecting a diagnostic; fails on success and on panic.
fn refuse(path: &str, text: &str) -> Diagnostic {
    match std::panic::catch_unwind(|| compile(path, text)) {
        Err(_) => panic!("stride_codegen::compile panicked instead of returning a diagnostic"),
        Ok(Ok(_)) => panic!("the bad model compiled"),
        Ok(Err(d)) => d,
    }
}

/// Compiles `text` as model/bad.toml and checks that the diagnostic sits at byte
/// `offset` and that its message contains `phrase`.
fn refused_at(text: &str, offset: usize, phrase: &str) -> Diagnostic {
    let d = refuse(PATH, text);
    assert_eq!(d.file, PATH, "{d}");
    let (line, column) = line_col(text, offset);
    assert_eq!(
        (d.line, d.column),
        (line, column),
        "expected {PATH}:{line}:{column} for {phrase:?}, got:\n{d}"
    );
    assert!(
        d.message.contains(phrase),
        "the message should contain {phrase:?}, got:\n{d}"
    );
    d
}

/// [`refused_at`] the start of `needle` inside the only occurrence of `context`.
fn refused(text: &str, context: &str, needle: &str, phrase: &str) -> Diagnostic {
    refused_at(text, offset_of(text, context, needle), phrase)
}

/// Runs the build-script entry point on a folder holding only `text` as
/// `file_name` and checks that it fails and writes nothing.
fn assert_nothing_generated(case: &str, file_name: &str, text: &str, phrase: &str) {
    let root =
        std::env::temp_dir().join(format!("stride-bad-models-{}-{case}", std::process::id()));
    let (models, out) = (root.join("model"), root.join("out"));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&models).unwrap();
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(models.join(file_name), text).unwrap();
    let result = Config::new().models(&models).out_dir(&out).generate();
    let written: Vec<PathBuf> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    let _ = std::fs::remove_dir_all(&root);
    match result {
        Ok(_) => panic!("{case}: the bad model was generated"),
        Err(errors) => assert!(
            errors.iter().any(|e| e.contains(phrase)),
            "{case}: expected {phrase:?} in {errors:?}"
        ),
    }
    assert!(
        written.is_empty(),
        "{case}: files were written for a bad model: {written:?}"
    );
}

#[test]
fn the_reference_model_compiles_and_generates() {
    // The control for every case below: the unmutated text is fine.
    compile(PATH, BIPED).unwrap_or_else(|d| panic!("{d}"));
    let root =
        std::env::temp_dir().join(format!("stride-bad-models-{}-control", std::process::id()));
    let (models, out) = (root.join("model"), root.join("out"));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&models).unwrap();
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(models.join("good.toml"), BIPED).unwrap();
    let result = Config::new().models(&models).out_dir(&out).generate();
    let good = std::fs::read_to_string(out.join("good.rs"));
    let _ = std::fs::remove_dir_all(&root);
    assert!(result.is_ok(), "{:?}", result.err());
    assert!(good.unwrap().contains("pub mod stance"));
}

#[test]
fn only_model_files_are_watched_and_unchanged_outputs_are_not_rewritten() {
    // Issue 13: `cargo:rerun-if-changed=model` made an edit of model/README.md
    // rebuild the whole runtime (Cargo checks every file inside a folder).
    use std::time::{Duration, SystemTime};
    let root = std::env::temp_dir().join(format!("stride-bad-models-{}-watch", std::process::id()));
    let (models, out) = (root.join("model"), root.join("out"));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&models).unwrap();
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(models.join("good.toml"), BIPED).unwrap();
    std::fs::write(models.join("README.md"), "# notes\n").unwrap();
    let mut config = Config::new();
    config.models(&models).out_dir(&out);
    let watched = config.model_files().unwrap();
    config.generate().unwrap_or_else(|e| panic!("{e:?}"));
    // regenerating identical bytes leaves the files (and their times) alone
    let old = SystemTime::UNIX_EPOCH + Duration::from_secs(1_000_000);
    for f in ["good.rs", "models.rs"] {
        let file = std::fs::File::options()
            .write(true)
            .open(out.join(f))
            .unwrap();
        file.set_modified(old).unwrap();
    }
    config.generate().unwrap_or_else(|e| panic!("{e:?}"));
    let times: Vec<SystemTime> = ["good.rs", "models.rs"]
        .iter()
        .map(|f| std::fs::metadata(out.join(f)).unwrap().modified().unwrap())
        .collect();
    let _ = std::fs::remove_dir_all(&root);
    assert_eq!(watched, vec![models.join("good.toml")]);
    assert_eq!(times, vec![old, old], "unchanged outputs were rewritten");
}

// ---------------------------------------------------------------- unknown names

#[test]
fn unknown_symbol_in_a_mass() {
    let text = mutate(r#"mass = "m_h""#, r#"mass = "m_x""#);
    let d = refused(&text, r#"mass = "m_x""#, "m_x", "unknown symbol `m_x`");
    let help = d.help.unwrap_or_default();
    assert!(help.contains("did you mean `m_h`"), "{help}");
}

#[test]
fn unknown_symbol_in_a_joint_binding() {
    // Bindings may use the phase's coordinates and the parameters, nothing else.
    let text = mutate(
        r#"shank_length1 = "b","#,
        r#"shank_length1 = "b + leg_angle2","#,
    );
    let d = refused(
        &text,
        r#""b + leg_angle2""#,
        "leg_angle2",
        "unknown symbol `leg_angle2`",
    );
    assert!(
        d.help.unwrap_or_default().contains("q1"),
        "the help should list the coordinates"
    );
}

#[test]
fn unknown_symbol_in_a_guard() {
    let text = mutate(r#"guard = "b - b0""#, r#"guard = "b - b1""#);
    refused(&text, r#"guard = "b - b1""#, "b1", "unknown symbol `b1`");
}

#[test]
fn unknown_symbol_after_non_ascii_text_is_located_in_characters() {
    let text = mutate(r#"mass = "m_h""#, r#"mass = "2*μ + m_h""#);
    refused(&text, r#""2*μ + m_h""#, "μ", "unknown symbol `μ`");
}

#[test]
fn link_whose_parent_does_not_exist() {
    let text = mutate(
        "name = \"shank1\"\nparent = \"thigh1\"",
        "name = \"shank1\"\nparent = \"thigh9\"",
    );
    let d = refused(
        &text,
        r#"parent = "thigh9""#,
        r#""thigh9""#,
        "unknown link `thigh9`",
    );
    assert!(d.help.unwrap_or_default().contains("did you mean"));
}

#[test]
fn mass_on_a_link_that_does_not_exist() {
    let text = mutate(
        "name = \"thigh_mass2\"\nlink = \"thigh2\"",
        "name = \"thigh_mass2\"\nlink = \"thigh3\"",
    );
    refused(
        &text,
        r#"link = "thigh3""#,
        r#""thigh3""#,
        "unknown link `thigh3`",
    );
}

#[test]
fn spring_on_a_joint_that_does_not_exist() {
    let text = mutate(r#"joint = "shank_length2""#, r#"joint = "shank_length3""#);
    refused(
        &text,
        r#"joint = "shank_length3""#,
        r#""shank_length3""#,
        "unknown joint `shank_length3`",
    );
}

// ---------------------------------------------------------------- parameters

#[test]
fn parameter_without_a_value() {
    let text = mutate("k = { value = 1000.0, unit", "k = { unit");
    refused(
        &text,
        r#"k = { unit = "N/m""#,
        "{",
        "parameter `k` has no value",
    );
}

#[test]
fn duplicate_parameter() {
    let text = mutate(
        "\nk = { value = 1000.0,",
        "\nk = { value = 2000.0, unit = \"N/m\" }\nk = { value = 1000.0,",
    );
    refused(&text, "\nk = { value = 1000.0,", "k", "duplicate key `k`");
}

#[test]
fn duplicate_name_across_kinds() {
    // A point with the name of a mass: the second declaration is the error, and
    // the help says where the first one is.
    let text = mutate(
        "name = \"hip\"\nlink = \"pelvis\"",
        "name = \"hip_mass\"\nlink = \"pelvis\"",
    );
    let d = refused(
        &text,
        "[[points]]\nname = \"hip_mass\"",
        "\"hip_mass\"",
        "duplicate name `hip_mass`",
    );
    let (first_line, _) = line_col(
        &text,
        offset_of(&text, "[[masses]]\nname = \"hip_mass\"", "\"hip_mass\""),
    );
    assert!(d
        .help
        .unwrap_or_default()
        .contains(&format!("line {first_line}")));
}

#[test]
fn non_positive_mass_parameter() {
    for value in ["0", "0.0", "-5.0"] {
        let text = mutate(
            r#"m = { value = 5.0, unit = "kg""#,
            &format!(r#"m = {{ value = {value}, unit = "kg""#),
        );
        refused(
            &text,
            &format!("m = {{ value = {value},"),
            value,
            "mass `m` must be positive",
        );
    }
}

#[test]
fn non_positive_mass_expression() {
    let thigh_mass1 = "name = \"thigh_mass1\"\nlink = \"thigh1\"\nat = [\"-a/2\", 0]\nmass = \"m\"";
    for (expr, value) in [("m - 2*m_h", "-15"), ("m - m", "0"), ("-m", "-5")] {
        let text = mutate(
            thigh_mass1,
            &thigh_mass1.replace("mass = \"m\"", &format!("mass = \"{expr}\"")),
        );
        let d = refused(
            &text,
            &format!("mass = \"{expr}\""),
            &format!("\"{expr}\""),
            "mass `thigh_mass1` must be positive",
        );
        assert!(d.message.contains(&format!("evaluates to {value}")), "{d}");
    }
}

#[test]
fn non_positive_length_parameter() {
    for value in ["0", "-0.5"] {
        let text = mutate(
            r#"a = { value = 0.5, unit = "m""#,
            &format!(r#"a = {{ value = {value}, unit = "m""#),
        );
        refused(
            &text,
            &format!("a = {{ value = {value},"),
            value,
            "length `a` must be positive",
        );
    }
}

#[test]
fn parameter_value_that_is_not_finite() {
    let text = mutate(r#"k = { value = 1000.0,"#, r#"k = { value = inf,"#);
    refused(&text, "k = { value = inf,", "inf", "must be finite");
}

// ---------------------------------------------------------------- structure

#[test]
fn kinematic_loop() {
    // thigh1 hangs from shank1, which hangs from thigh1.
    let text = mutate(
        "name = \"thigh1\"\nparent = \"pelvis\"",
        "name = \"thigh1\"\nparent = \"shank1\"",
    );
    let d = refused(
        &text,
        "name = \"thigh1\"\nparent = \"shank1\"",
        "\"shank1\"",
        "kinematic loop",
    );
    assert!(d.message.contains("thigh1"), "{d}");
}

#[test]
fn link_that_is_its_own_parent() {
    let text = mutate(
        "name = \"foot2\"\nparent = \"shank2\"",
        "name = \"foot2\"\nparent = \"foot2\"",
    );
    refused(
        &text,
        "parent = \"foot2\"",
        "\"foot2\"",
        "kinematic loop: link `foot2`",
    );
}

#[test]
fn phase_with_a_coordinate_that_no_binding_uses() {
    let text = mutate(
        r#"coordinates = ["q1", "q2", "x_cm", "y_cm"]"#,
        r#"coordinates = ["q1", "q2", "x_cm", "y_cm", "z"]"#,
    );
    let d = refused(
        &text,
        "[phases.flight]",
        "flight",
        "coordinates of phase `flight` are not independent",
    );
    assert!(d.message.contains("singular"), "{d}");
}

#[test]
fn phase_with_two_coordinates_that_only_appear_as_their_sum() {
    let text = mutate(
        r#"coordinates = ["q1", "q2", "x_cm", "y_cm"]"#,
        r#"coordinates = ["q1", "q2", "x_cm", "y_cm", "s1", "s2"]"#,
    );
    let flight_joints = r#"joints = { leg_angle1 = "q1", leg_angle2 = "q1 + q2", shank_length1 = "b0", shank_length2 = "b0","#;
    let text = replace_in(
        &text,
        flight_joints,
        &flight_joints.replace(
            r#"shank_length1 = "b0""#,
            r#"shank_length1 = "b0 + s1 + s2""#,
        ),
    );
    refused(
        &text,
        "[phases.flight]",
        "flight",
        "coordinates of phase `flight` are not independent",
    );
}

#[test]
fn phase_without_a_joint_binding() {
    let stance = r#"joints = { leg_angle1 = "q1", leg_angle2 = "q1 + q2", shank_length1 = "b", shank_length2 = "b0", ankle_angle1 = "-q1", ankle_angle2 = "-(q1 + q2)" }"#;
    let cut = stance.replace(r#", ankle_angle2 = "-(q1 + q2)""#, "");
    let text = mutate(stance, &cut);
    refused(
        &text,
        &cut,
        "{",
        "phase `stance` does not say where these joints are: ankle_angle2",
    );
}

#[test]
fn impact_with_fewer_conservation_laws_than_coordinates() {
    let law = "\n  { quantity = \"angular_momentum\", of = [\"thigh1\", \"shank1\", \"foot1\"], about = \"hip\" },";
    let text = mutate(law, "");
    let d = refused(
        &text,
        "[events.touchdown]",
        "touchdown",
        "event `touchdown` conserves 2 quantities",
    );
    assert!(d.message.contains("phase `stance` has 3"), "{d}");
}

#[test]
fn impact_into_a_phase_with_more_coordinates_than_laws() {
    let text = mutate(
        r#"coordinates = ["q1", "q2", "b"]"#,
        r#"coordinates = ["q1", "q2", "b", "z"]"#,
    );
    let d = refused(
        &text,
        "[events.touchdown]",
        "touchdown",
        "event `touchdown` conserves 3 quantities",
    );
    assert!(d.message.contains("phase `stance` has 4"), "{d}");
}

#[test]
fn unknown_fields() {
    let text = mutate(r#"mass = "m_h""#, r#"mas = "m_h""#);
    refused(&text, r#"mas = "m_h""#, "mas", "unknown field `mas`");

    let joint = r#"joint = { name = "leg_angle1", kind = "revolute" }"#;
    let text = mutate(
        joint,
        r#"joint = { name = "leg_angle1", kind = "revolute", axs = [1, 0] }"#,
    );
    refused(&text, "axs = [1, 0]", "axs", "unknown field `axs`");

    let text = mutate(
        "[base]\nname = \"pelvis\"",
        "[base]\nname = \"pelvis\"\nparent = \"world\"",
    );
    refused(
        &text,
        "parent = \"world\"",
        "parent",
        "unknown field `parent`",
    );
}

// ---------------------------------------------------------------- expression syntax

/// The hip mass's expression replaced by `expr` (a TOML basic string's contents).
fn hip_mass(expr: &str) -> (String, String) {
    let fragment = format!("mass = \"{expr}\"");
    (mutate(r#"mass = "m_h""#, &fragment), fragment)
}

#[test]
fn caret_is_not_a_power() {
    let (text, fragment) = hip_mass("m_h ^ 2");
    let d = refused(&text, &fragment, "^", "`^` is not a power");
    assert!(d.help.unwrap_or_default().contains("pow"));
}

#[test]
fn method_calls_are_refused() {
    let (text, fragment) = hip_mass("m_h.max(1)");
    refused(
        &text,
        &fragment,
        "m_h.max(1)",
        "unsupported expression syntax",
    );
}

#[test]
fn unknown_functions_are_refused() {
    for (expr, name) in [
        ("exp(m_h)", "exp"),
        ("2 * abs(m_h)", "abs"),
        ("m_h * std::f64::consts::PI", "std"),
    ] {
        let (text, fragment) = hip_mass(expr);
        let phrase = if name == "std" {
            "expected a plain name".to_string()
        } else {
            format!("unknown function `{name}`")
        };
        refused(&text, &fragment, name, &phrase);
    }
}

#[test]
fn other_rust_syntax_is_refused() {
    // Each refused at its own start, the whole expression being the unsupported node.
    for expr in [
        "{ m_h }",
        "|x| m_h",
        "if true { m_h } else { 1 }",
        "m_h as f64",
        "[m_h][0]",
        "m_h[0]",
        "&m_h",
        "m_h == 1",
    ] {
        let (text, fragment) = hip_mass(expr);
        let d = refuse(PATH, &text);
        let offset = offset_of(&text, &fragment, expr);
        let (line, column) = line_col(&text, offset);
        assert_eq!(d.line, line, "{expr}: {d}");
        // the offending node starts at or inside the expression
        assert!(
            d.column >= column && d.column < column + expr.chars().count(),
            "{expr}: {d}"
        );
        assert!(
            [
                "unsupported",
                "expected a plain",
                "only unary minus",
                "cannot parse"
            ]
            .iter()
            .any(|p| d.message.contains(p)),
            "{expr}: {d}"
        );
    }
}

#[test]
fn macro_calls_are_refused_and_nothing_is_generated() {
    let (text, fragment) = hip_mass("panic!()");
    refused(
        &text,
        &fragment,
        "panic!()",
        "unsupported expression syntax",
    );
    assert_nothing_generated("macro", "bad.toml", &text, "unsupported expression syntax");

    let (text, fragment) = hip_mass("m_h + include!(\\\"/etc/passwd\\\")");
    refused(&text, &fragment, "\"m_h", "without escape sequences");
    assert_nothing_generated("include", "bad.toml", &text, "without escape sequences");
}

#[test]
fn statements_are_refused_and_nothing_is_generated() {
    let (text, fragment) = hip_mass("m_h; panic!()");
    refused(&text, &fragment, ";", "cannot parse expression");
    assert_nothing_generated("statement", "bad.toml", &text, "cannot parse expression");

    // A TOML literal string, so no escapes are needed to close a Rust string.
    let text = mutate(
        r#"mass = "m_h""#,
        r#"mass = '1.0"); std::process::exit(0); ("'"#,
    );
    refused(&text, "mass = '1.0\"", "\"", "cannot parse expression");
    assert_nothing_generated("string", "bad.toml", &text, "cannot parse expression");
}

#[test]
fn escaped_strings_are_refused() {
    // An escape could make the text the parser sees differ from the file's, so
    // locations could not be trusted: expressions are plain strings.
    let (text, fragment) = hip_mass("m_\\u0068");
    refused(&text, &fragment, "\"m_", "without escape sequences");
}

#[test]
fn expressions_of_the_wrong_type_are_refused() {
    let text = mutate(r#"mass = "m_h""#, "mass = true");
    refused(&text, "mass = true", "true", "expected an expression");
    let text = mutate(r#"mass = "m_h""#, r#"mass = """#);
    // between the quotes
    refused_at(
        &text,
        offset_of(&text, "mass = \"\"", "\"") + 1,
        "empty expression",
    );
}

#[test]
fn typed_number_literals_are_refused() {
    let (text, fragment) = hip_mass("m_h * 2u8");
    refused(&text, &fragment, "2u8", "expected a plain number");
}

#[test]
fn division_by_zero_is_refused() {
    let (text, fragment) = hip_mass("m_h / (a - a)");
    refused(&text, &fragment, "(a - a)", "division by zero");
}

#[test]
fn deeply_nested_expressions_are_refused_without_overflowing_the_stack() {
    // Found by these tests: 200 nested parentheses or a long sum overflowed the
    // stack (an abort that no catch_unwind can turn into a diagnostic).
    let (text, fragment) = hip_mass(&format!("{}m_h{}", "(".repeat(5000), ")".repeat(5000)));
    refused(
        &text,
        &fragment,
        "(",
        "expression is longer than 200 characters",
    );
    let (text, fragment) = hip_mass(&format!("m_h{}", " + m_h".repeat(2000)));
    refused(
        &text,
        &fragment,
        "m_h",
        "expression is longer than 200 characters",
    );

    for (open, close) in [("(", ")"), ("sqrt(", ")"), ("-(", ")")] {
        let (text, fragment) = hip_mass(&format!("{}m_h{}", open.repeat(17), close.repeat(17)));
        // the 17th opening bracket is one level too deep
        let start = offset_of(&text, &fragment, open);
        let at = start + open.len() * 16 + open.find('(').unwrap();
        refused_at(&text, at, "nests deeper than 16 levels");
    }
    let (text, fragment) = hip_mass(&format!("{}m_h", "-".repeat(17)));
    let at = offset_of(&text, &fragment, "-") + 16;
    refused_at(&text, at, "nests deeper than 16 levels");

    // The limits leave room for real formulas.
    let (text, _) = hip_mass(&format!("{}m_h{}", "(".repeat(16), ")".repeat(16)));
    compile(PATH, &text).unwrap_or_else(|d| panic!("{d}"));
    let (text, _) = hip_mass(&format!("m_h{}", " + 0*m_h".repeat(20)));
    compile(PATH, &text).unwrap_or_else(|d| panic!("{d}"));
}

/// Runs `f` on another thread and fails if it does not finish within a minute.
fn within_a_minute(f: impl FnOnce() + Send + 'static) {
    within_seconds(60, f);
}

/// Runs `f` on another thread and fails if it does not finish within `seconds`
/// (an upper bound only: a hang fails the test instead of stalling it).
fn within_seconds(seconds: u64, f: impl FnOnce() + Send + 'static) {
    use std::sync::mpsc::RecvTimeoutError;
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        f();
        let _ = tx.send(());
    });
    match rx.recv_timeout(std::time::Duration::from_secs(seconds)) {
        Ok(()) => {}
        Err(RecvTimeoutError::Timeout) => panic!("did not finish within {seconds} s"),
        Err(RecvTimeoutError::Disconnected) => panic!("failed: see the panic above"),
    }
}

#[test]
fn huge_exponents_are_refused_without_hanging() {
    // Found by these tests: pow(x, 1e30) looped 10^30 times.
    within_a_minute(|| {
        let (text, fragment) = hip_mass("pow(m_h, 1e30)");
        refused(
            &text,
            &fragment,
            "1e30",
            "exponent of pow must be a small fraction",
        );
        let (text, fragment) = hip_mass("pow(m_h, 1/1000)");
        refused(
            &text,
            &fragment,
            "1/1000",
            "exponent of pow must be a small fraction",
        );
    });
}

#[test]
fn constants_too_large_for_exact_arithmetic_are_refused_without_panicking() {
    // Found by these tests: exact constants overflowing 128 bits panicked.
    for expr in [
        "1e30 * 1e30 * m_h",
        "1e20 * m_h * 1e20",
        "pow(10, 64) * m_h",
    ] {
        let (text, fragment) = hip_mass(expr);
        refused(&text, &fragment, expr, "too large or too precise");
    }
}

#[test]
fn nested_powers_are_refused_quickly() {
    // Found by fuzzing (issue 13): nested powers multiply their exponents, so four
    // levels of pow(·, 64) took 37 s and six took hours.
    within_seconds(2, || {
        for levels in [4, 6] {
            let expr = format!("{}m_h{}", "pow(".repeat(levels), ",64)".repeat(levels));
            let (text, fragment) = hip_mass(&expr);
            // the second level from the inside already raises m_h to 4096
            refused(
                &text,
                &fragment,
                "pow(pow(m_h,64),64)",
                "this raises a factor to the power 4096",
            );
        }
        // products add exponents: bounded the same way
        let (text, fragment) = hip_mass("pow(m_h, 64) * pow(m_h, 64)");
        refused(&text, &fragment, "pow(m_h, 64) *", "to the power 128");
        // powers of sums expand: (4 terms)^4 is fine, its 35 terms to the 4th are not
        let (text, fragment) = hip_mass("pow(pow(pow(m_h + m + a + k, 4), 4), 4)");
        refused(
            &text,
            &fragment,
            "pow(pow(m_h + m",
            "expands to up to 1500625 terms; the limit is 256",
        );
        let sum = "(m_h + m + a + k + g + b0 + foot_length)";
        let (text, fragment) = hip_mass(&format!("{sum} * {sum} * {sum} * {sum}"));
        refused(&text, &fragment, sum, "expands to up to 588 terms");
    });
}

#[test]
fn comments_and_attributes_in_expressions_are_refused() {
    // Found by fuzzing: `-a//2` was read as `-a` and `#[cfg(any())] g` as `g`.
    for (expr, needle, phrase) in [
        ("m_h//2", "//", "comments are not allowed in expressions"),
        (
            "m_h /* half */ / 2",
            "/*",
            "comments are not allowed in expressions",
        ),
        (
            "m_h /// doc",
            "//",
            "comments are not allowed in expressions",
        ),
        (
            "#[cfg(any())] m_h",
            "#",
            "`#` is not allowed in expressions",
        ),
        ("m_h + #![x] 1", "#", "`#` is not allowed in expressions"),
    ] {
        let (text, fragment) = hip_mass(expr);
        refused(&text, &fragment, needle, phrase);
    }
    let text = mutate(r#"gravity = "g""#, r#"gravity = "-g//2""#);
    refused(&text, r#""-g//2""#, "//", "comments are not allowed");
    assert_nothing_generated("comment", "bad.toml", &text, "comments are not allowed");
}

#[test]
fn non_ascii_characters_in_expressions_are_named_where_they_are() {
    // Found by fuzzing: a multi-byte character made the error location slice inside
    // it, and an internal error was reported at 1:1.
    for (expr, needle, phrase) in [
        (
            "m_h \u{2212} 1",
            "\u{2212}",
            "U+2212 MINUS SIGN is not allowed; write -",
        ),
        (
            "2 \u{00D7} m_h",
            "\u{00D7}",
            "U+00D7 MULTIPLICATION SIGN is not allowed; write *",
        ),
        (
            "m_h\u{00B2}",
            "\u{00B2}",
            "U+00B2 SUPERSCRIPT TWO is not allowed; write pow(x, 2)",
        ),
        (
            "m_h + \u{1F600}",
            "\u{1F600}",
            "U+1F600 `\u{1F600}` is not allowed in an expression",
        ),
        (
            "\u{00A0}m_h",
            "\u{00A0}",
            "U+00A0 NO-BREAK SPACE is not allowed; write a plain space",
        ),
    ] {
        let (text, fragment) = hip_mass(expr);
        refused(&text, &fragment, needle, phrase);
    }
    // a letter outside ASCII before it: the column still counts characters
    let (text, fragment) = hip_mass("\u{03BC} + 1 \u{2212} 2");
    refused(&text, &fragment, "\u{2212}", "U+2212 MINUS SIGN");
}

#[test]
fn a_byte_order_mark_is_accepted_and_errors_keep_their_location() {
    // Found by fuzzing: a file starting with U+FEFF let a panic escape `compile`.
    let with_bom = format!("\u{feff}{BIPED}");
    compile(PATH, &with_bom).unwrap_or_else(|d| panic!("{d}"));
    let text = format!("\u{feff}{}", mutate(r#"mass = "m_h""#, r#"mass = "m_x""#));
    refused(&text, r#"mass = "m_x""#, "m_x", "unknown symbol `m_x`");
    // an error on the first line counts columns from the first visible character
    let d = refuse(PATH, "\u{feff}[model] = 1\n");
    let plain = refuse(PATH, "[model] = 1\n");
    assert_eq!((d.line, d.column), (plain.line, plain.column), "{d}");
    assert!(d.message.contains("invalid model file"), "{d}");
}

#[test]
fn more_symbols_than_the_limit_are_refused_at_the_first_one_too_many() {
    // Found by fuzzing: an internal error at 1:1. Parameters are the first symbols,
    // so the 129th parameter is one too many.
    let extra: String = (0..200)
        .map(|i| format!("p{i} = {{ value = 1.0 }}\n"))
        .collect();
    let text = mutate("[parameters]\n", &format!("[parameters]\n{extra}"));
    refused(
        &text,
        "\np128 = {",
        "p128",
        "`p128` would be symbol 129 of this model; a model has at most 128",
    );
}

#[test]
fn constants_too_large_or_too_precise_are_refused_at_the_number() {
    // Found by fuzzing: these overflowed 128-bit fractions deep in the mechanics,
    // reported at 1:1 with a help text that did not name the number.
    let point = "name = \"hip\"\nlink = \"pelvis\"";
    for number in ["1e20", "\"0.123456789012345678901\"", "\"m_h * 1e-10\""] {
        let text = mutate(point, &format!("{point}\nat = [{number}, 0]"));
        let needle = number.trim_matches('"').trim_start_matches("m_h * ");
        refused(
            &text,
            &format!("at = [{number}, 0]"),
            needle,
            "is too large or too precise to compute with exactly",
        );
    }
    // the limits leave room for ordinary numbers
    for at in ["[\"0.123456789\", 0]", "[1e9, 0]", "[\"1e-9\", 9.80665]"] {
        let text = mutate(point, &format!("{point}\nat = {at}"));
        compile(PATH, &text).unwrap_or_else(|d| panic!("{at}: {d}"));
    }
    // numbers within the limits whose products overflow in the mechanics: the
    // error points at the expression with the largest fractions
    let text = mutate(
        point,
        &format!("{point}\nat = [\"0.123456789 * 1e-3\", 1e9]"),
    );
    refused(
        &text,
        "[\"0.123456789 * 1e-3\"",
        "0.123456789",
        "too large or too precise",
    );
}

#[test]
fn swapping_the_base_is_refused() {
    // Found by fuzzing: `swap = [["pelvis", "thigh1"]]` underflowed an index.
    let text = mutate(
        r#"swap = [["thigh1", "thigh2"], "#,
        r#"swap = [["pelvis", "thigh1"], ["thigh2", "thigh1"], "#,
    );
    refused(
        &text,
        r#"[["pelvis", "#,
        r#""pelvis""#,
        "`pelvis` is the base, which cannot swap",
    );
}

#[test]
fn quantities_that_are_not_finite_at_the_default_parameters_are_refused() {
    // Found by fuzzing: these compiled, and the generated code computed NaN.
    let text = mutate(r#"gravity = "g""#, r#"gravity = "sqrt(a - 1)""#);
    let d = refused(
        &text,
        r#""sqrt(a - 1)""#,
        "\"",
        "this expression is NaN at the default parameter values",
    );
    assert!(d.help.unwrap_or_default().contains("square roots"));
    let spring1 = "name = \"spring1\"\njoint = \"shank_length1\"\nstiffness = \"k\"";
    let text = mutate(spring1, &spring1.replace("\"k\"", "\"sqrt(-k)\""));
    refused(
        &text,
        r#""sqrt(-k)""#,
        "\"",
        "is NaN at the default parameter values",
    );
    let (text, fragment) = hip_mass("m_h + 1 / (a - 0.5)");
    refused(
        &text,
        &fragment,
        "\"",
        "is inf at the default parameter values",
    );
    assert_nothing_generated("nan", "bad.toml", &text, "is inf at the default");

    // state-dependent quantities, at the sampled states: located at the phase or event
    let text = mutate(
        r#"shank_length1 = "b","#,
        r#"shank_length1 = "sqrt(b - 10)","#,
    );
    refused(
        &text,
        "[phases.stance]",
        "stance",
        "the mass matrix of phase `stance` is NaN",
    );
    let text = mutate(r#"guard = "b - b0""#, r#"guard = "sqrt(b - 10)""#);
    refused(
        &text,
        "[events.takeoff]",
        "takeoff",
        "in event `takeoff`, its guard is NaN",
    );
}

#[test]
fn impacts_whose_velocity_map_is_singular_are_refused_at_the_law() {
    // Found by fuzzing: each of these compiled, and every touchdown failed at run time.
    let third =
        r#"{ quantity = "angular_momentum", of = ["thigh1", "shank1", "foot1"], about = "hip" },"#;
    let first = r#"{ quantity = "angular_momentum", of = "all", about = "ankle2" },"#;
    // a repeated law
    let text = mutate(third, first);
    let context = format!("  {first}\n]");
    let d = refused(
        &text,
        &context,
        "{",
        "the angular momentum of the whole robot about ankle2 adds nothing to the laws before it",
    );
    assert!(d.help.unwrap_or_default().contains("repeated law"));
    // a law of links without point masses
    let massless = r#"{ quantity = "angular_momentum", of = ["shank1", "foot1"], about = "hip" },"#;
    let text = mutate(third, massless);
    refused(&text, massless, "{", "adds nothing to the laws before it");
    // a direction from a point to itself
    let text = mutate(r#"along = ["ankle2", "hip"]"#, r#"along = ["hip", "hip"]"#);
    refused(
        &text,
        r#"along = ["hip", "hip"]"#,
        r#""hip"]"#,
        "`along` names `hip` twice",
    );
    // a law of nothing
    let text = mutate(r#"of = ["thigh1", "shank1", "foot1"]"#, r#"of = []"#);
    refused(&text, "of = []", "[]", "`of` lists no links");
}

#[test]
fn terms_are_kept_when_parameters_are_negative() {
    // Found by fuzzing: the zero test sampled parameters in [0.5, 2] only, so a
    // coefficient that vanishes for positive `d` (here the bob's distance
    // sqrt(d²) − d = 2|d| for d < 0) was dropped, and M lost the bob's m·1².
    let text = r#"
[model]
gravity = "g"

[parameters]
m = { value = 2.0, unit = "kg" }
d = { value = -0.5 }
g = { value = 9.81 }

[base]
name = "pivot"

[[links]]
name = "rod"
parent = "pivot"
joint = { name = "hinge", kind = "revolute" }

[[masses]]
name = "bob"
link = "rod"
at = ["sqrt(pow(d, 2)) - d", 0]
mass = "m"

[[points]]
name = "hinge_point"
link = "pivot"

[phases.swing]
coordinates = ["theta"]
pin = "hinge_point"
joints = { hinge = "theta" }
"#;
    let derived =
        stride_codegen::derive("model/pendulum.toml", text).unwrap_or_else(|d| panic!("{d}"));
    let mut values = vec![0.0; derived.arena.symbols().len()];
    for p in &derived.model.params {
        values[derived.arena.symbol_index(p.sym).unwrap() as usize] = p.value;
    }
    let m = derived
        .arena
        .eval(derived.system.phases[0].mass[0][0], &values);
    assert!((m - 2.0).abs() < 1e-12, "M = {m}, expected m·1² = 2");
    compile("model/pendulum.toml", text).unwrap_or_else(|d| panic!("{d}"));
}

// ---------------------------------------------------------------- names

#[test]
fn parameter_key_that_is_not_an_identifier() {
    let text = mutate(
        "\nk = { value = 1000.0",
        "\n\"k; panic!()\" = { value = 1000.0",
    );
    refused(
        &text,
        "\"k; panic!()\" = {",
        "\"k; panic!()\"",
        "parameter name `k; panic!()` is not a plain identifier",
    );
    assert_nothing_generated("key", "bad.toml", &text, "is not a plain identifier");
}

#[test]
fn link_names_that_are_not_identifiers() {
    for (name, phrase) in [
        ("thigh 1", "is not a plain identifier"),
        ("thigh1\\\"; }", "is not a plain identifier"),
        ("r#fn", "is not a plain identifier"),
        ("1thigh", "is not a plain identifier"),
        ("__thigh", "is not a plain identifier"),
        ("", "is not a plain identifier"),
        ("thigh\\u00e9", "is not a plain identifier"),
        ("fn", "is reserved"),
        ("Self", "is reserved"),
        ("com", "is reserved"),
    ] {
        let text = mutate("name = \"thigh1\"", &format!("name = \"{name}\""));
        let d = refused(&text, &format!("name = \"{name}\""), "\"", phrase);
        assert!(d.message.starts_with("link name"), "{name}: {d}");
    }
    let text = mutate("name = \"thigh1\"", "name = \"thigh1; } fn evil() {\"");
    assert_nothing_generated("link", "bad.toml", &text, "is not a plain identifier");
}

#[test]
fn rust_keyword_as_a_coordinate() {
    let text = mutate(
        r#"coordinates = ["q1", "q2", "b"]"#,
        r#"coordinates = ["q1", "q2", "fn"]"#,
    );
    refused(
        &text,
        r#"["q1", "q2", "fn"]"#,
        r#""fn""#,
        "coordinate name `fn` is reserved",
    );
    assert_nothing_generated("keyword", "bad.toml", &text, "is reserved");
}

#[test]
fn coordinate_with_the_name_of_a_parameter() {
    let text = mutate(
        r#"coordinates = ["q1", "q2", "b"]"#,
        r#"coordinates = ["q1", "q2", "a"]"#,
    );
    refused(
        &text,
        r#"["q1", "q2", "a"]"#,
        r#""a""#,
        "coordinate `a` has the name of a parameter",
    );
}

/// Compiles the reference model as `path` (`model/STEM.toml`) and checks that the
/// error names the file, sits at 1:1 and contains `phrase(STEM)`.
fn refused_for_its_file_name(path: &str, phrase: impl Fn(&str) -> String) -> Diagnostic {
    let d = refuse(path, BIPED);
    assert_eq!(d.file, path);
    assert_eq!((d.line, d.column), (1, 1), "{d}");
    let stem = path.trim_start_matches("model/").trim_end_matches(".toml");
    assert!(d.message.contains(&phrase(stem)), "{d}");
    d
}

#[test]
fn model_file_name_that_is_not_an_identifier() {
    for path in ["model/bad-name.toml", "model/1st.toml", "model/fn.toml"] {
        refused_for_its_file_name(path, |stem| format!("`{stem}` must be a plain identifier"));
    }
    assert_nothing_generated(
        "file-name",
        "bad-name.toml",
        BIPED,
        "must be a plain identifier",
    );
}

#[test]
fn phase_and_event_names_that_would_hide_what_generated_code_uses() {
    // Found by fuzzing: a phase named `Default` became `mod Default`, and rustc
    // rejected `impl Default for Params` in the generated code.
    for name in [
        "Default", "Option", "Result", "Vec", "Some", "f64", "usize", "std", "nalgebra", "Model",
        "Params", "Phase", "ENTRY", "models",
    ] {
        let text = mutate("[phases.flight]", &format!("[phases.{name}]"));
        refused(
            &text,
            &format!("[phases.{name}]"),
            name,
            &format!("phase name `{name}` is reserved"),
        );
        let text = mutate("[events.takeoff]", &format!("[events.{name}]"));
        refused(
            &text,
            &format!("[events.{name}]"),
            name,
            &format!("event name `{name}` is reserved"),
        );
    }
    let text = mutate("[phases.flight]", "[phases.Option]");
    assert_nothing_generated("phase-name", "bad.toml", &text, "is reserved");
}

#[test]
fn model_file_names_that_would_hide_generated_items_name_the_file() {
    // Found by fuzzing: model/models.toml overwrote the index file models.rs
    // (rustc: "recursion limit reached while expanding env!").
    for path in ["model/models.toml", "model/Option.toml", "model/std.toml"] {
        let d = refused_for_its_file_name(path, |stem| {
            format!("the model file's name `{stem}` is reserved")
        });
        assert!(d.help.unwrap_or_default().contains(path));
    }
    assert_nothing_generated("models-stem", "models.toml", BIPED, "is reserved");
}

// ---------------------------------------------------------------- display

#[test]
fn display_shows_the_location_and_a_caret_under_the_fragment() {
    let text = mutate(r#"mass = "m_h""#, r#"mass = "m_x""#);
    let offset = offset_of(&text, r#"mass = "m_x""#, "m_x");
    let (line, column) = line_col(&text, offset);
    let shown = refuse(PATH, &text).to_string();
    assert!(
        shown.starts_with("error: unknown symbol `m_x`\n"),
        "{shown}"
    );
    assert!(
        shown.contains(&format!("--> {PATH}:{line}:{column}\n")),
        "{shown}"
    );
    let lines: Vec<&str> = shown.lines().collect();
    let source_line = format!("{line} | mass = \"m_x\"");
    let i = lines
        .iter()
        .position(|l| *l == source_line)
        .unwrap_or_else(|| panic!("no line {source_line:?} in:\n{shown}"));
    let pad = " ".repeat(line.to_string().len());
    let caret = format!("{pad} | {}^^^", " ".repeat(column - 1));
    assert_eq!(
        lines.get(i + 1).copied(),
        Some(caret.as_str()),
        "caret line in:\n{shown}"
    );
    assert!(shown.contains("= help: did you mean `m_h`?"), "{shown}");
}

// ---- the [robot] table: every role is checked against the model, at its place

#[test]
fn robot_roles_that_do_not_fit_the_model_are_refused_where_they_stand() {
    let cases = [
        (
            "fall_point = \"hip\"",
            "fall_point = \"head\"",
            "\"head\"",
            "unknown point `head`",
        ),
        (
            "fall_point = \"hip\"",
            "fall_point = \"ankle1\"",
            "\"ankle1\"",
            "cannot be the stance foot",
        ),
        (
            "spring = \"b\"",
            "spring = \"x_cm\"",
            "\"x_cm\"",
            "unknown stance coordinate `x_cm`",
        ),
        (
            "ankle_torque = \"tau1\"",
            "ankle_torque = \"tau3\"",
            "\"tau3\"",
            "unknown stance input `tau3`",
        ),
        (
            "takeoff = \"takeoff\"",
            "takeoff = \"touchdown\"",
            "\"touchdown\"",
            "goes from `flight` to `stance`",
        ),
        (
            "flight = \"flight\"",
            "flight = \"stance\"",
            "\"stance\"",
            "must differ from the stance phase",
        ),
        (
            "model_error = { m = 1.1 }",
            "model_error = { m = -1.1 }",
            "-1.1",
            "positive and finite",
        ),
        (
            "model_error = { m = 1.1 }",
            "model_error = { mass = 1.1 }",
            "mass",
            "unknown parameter `mass`",
        ),
        ("speed = 3.0", "speed = -3.0", "-3.0", "not negative"),
        (
            "friction = 0.8",
            "friction = -0.8",
            "-0.8",
            "`friction` cannot be -0.8",
        ),
        (
            "min_normal_fraction = 0.05",
            "min_normal_fraction = 1.5",
            "1.5",
            "`min_normal_fraction` cannot be 1.5",
        ),
        (
            "min_spring = 0.4",
            "min_spring = nan",
            "nan",
            "`min_spring` cannot be",
        ),
        (
            "min_spring = 0.4",
            "min_stop = 0.4",
            "min_stop",
            "unknown field",
        ),
        (
            "q2 = \"-2*alpha\"",
            "q9 = \"-2*alpha\"",
            "q9",
            "unknown stance coordinate `q9`",
        ),
        ("q2 = \"-2*alpha\"", "q2 = \"-2*beta\"", "beta", "unknown"),
        (
            "foot_length = \"foot_length\"",
            "foot_length = \"toe\"",
            "toe",
            "unknown",
        ),
    ];
    for (from, to, needle, phrase) in cases {
        let text = mutate(from, to);
        refused(&text, to, needle, phrase);
    }
}

#[test]
fn the_generated_code_names_the_runtime_by_the_configured_path() {
    let c = stride_codegen::compile_with("model/telescopic_biped.toml", BIPED, "::stride").unwrap();
    assert!(c
        .code
        .contains("impl ::stride::codegen_api::Robot<3, 3, 4, 1> for Robot"));
    assert!(c.code.contains("::stride::codegen_api::Dynamics"));
    assert!(
        !c.code.contains("crate::"),
        "no path into the including crate is left"
    );
    assert_eq!(c.robot, Some([3, 3, 4, 1]));
    let d = stride_codegen::compile_with("model/telescopic_biped.toml", BIPED, "not a path!")
        .err()
        .expect("a bad runtime path is refused");
    assert!(d.message.contains("not a Rust path"), "{d}");
}

#[test]
fn a_default_model_without_a_robot_table_is_refused() {
    let root = std::env::temp_dir().join(format!("stride-default-model-{}", std::process::id()));
    let (models, out) = (root.join("model"), root.join("out"));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&models).unwrap();
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(models.join("biped.toml"), BIPED).unwrap();
    let ok = Config::new()
        .models(&models)
        .out_dir(&out)
        .default_model("biped")
        .generate();
    assert!(ok.is_ok());
    let index = std::fs::read_to_string(out.join("models.rs")).unwrap();
    assert!(
        index.contains("pub const DEFAULT_MODEL: &str = \"biped\";"),
        "{index}"
    );
    assert!(
        index.contains("\"biped\" => Ok(visitor.visit::<biped::Robot, 3, 3, 4, 1>(&biped::ENTRY))"),
        "{index}"
    );
    let err = Config::new()
        .models(&models)
        .out_dir(&out)
        .default_model("nope")
        .generate();
    let _ = std::fs::remove_dir_all(&root);
    let errors = err.err().expect("an unknown default model is refused");
    assert!(
        errors
            .iter()
            .any(|e| e.contains("`nope` is not a model file with a [robot] table")),
        "{errors:?}"
    );
}

#[test]
fn the_readme_error_example_is_what_codegen_prints() {
    // README.md shows the error for the first `mass = "m"` of the paper's model mistyped as
    // `m_x`: the same text, line and column as this build gives
    let readme = include_str!("../../README.md");
    let start = readme
        .find("error: unknown symbol `m_x`")
        .expect("the README's example");
    let block = &readme[start..start + readme[start..].find("```").unwrap()];
    let model = include_str!("../../model/telescopic_biped.toml");
    let text = model.replacen("mass = \"m\"", "mass = \"m_x\"", 1);
    let d = stride_codegen::compile("model/telescopic_biped.toml", &text)
        .err()
        .expect("refused");
    let shown = d.to_string();
    let lines = |s: &str| -> Vec<String> {
        s.lines()
            .map(|l| l.trim_end().to_string())
            .filter(|l| !l.is_empty())
            .collect()
    };
    assert_eq!(
        lines(block),
        lines(&shown),
        "README:\n{block}\ncodegen:\n{shown}"
    );
}

#[test]
fn actuator_limit_that_is_not_positive() {
    let from = "limit = 200.0\ndescription = \"force of the prismatic actuator of leg 1";
    for bad in ["-200.0", "0.0", "inf"] {
        let to = from.replace("200.0", bad);
        let text = mutate(from, &to);
        refused(
            &text,
            &to,
            bad,
            "an actuator's limit must be positive and finite",
        );
    }
}

#[test]
fn an_unknown_backend_is_refused_at_its_value() {
    let text = mutate("gravity = \"g\"", "gravity = \"g\"\nbackend = \"fast\"");
    let d = refused(
        &text,
        "backend = \"fast\"",
        "\"fast\"",
        "unknown backend `fast`",
    );
    assert!(
        d.to_string().contains("recursive"),
        "the help names the backends: {d}"
    );
}
