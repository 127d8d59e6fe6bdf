//! `stride reproduce --quick` into a temporary directory (run once, shared by the tests here):
//! every file it writes is checked, `results.json` is the typed results' serialization, a
//! missing field is an error naming it, `--only` redraws the same bytes, the PNG text sits on
//! its baseline, and the numbers the README quotes from `results.json` are what the run gives.

use crate::common;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use stride::paper::reproduce::{Results, Summary};

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("stride-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// The quick run, once for every test of this file.
fn quick_run() -> &'static (PathBuf, Summary) {
    static RUN: OnceLock<(PathBuf, Summary)> = OnceLock::new();
    RUN.get_or_init(|| {
        let dir = tmpdir("reproduce-quick");
        let t0 = std::time::Instant::now();
        let entry = stride::catalog::find_model("telescopic_biped").unwrap();
        let summary = stride::paper::reproduce::reproduce::<
            stride::models::telescopic_biped::Robot,
            3,
            3,
            4,
            1,
        >(entry, &dir, true, None, Default::default(), None)
        .expect("reproduce --quick");
        eprintln!(
            "reproduce --quick: {:.1} s ({:?})",
            t0.elapsed().as_secs_f64(),
            summary.parts
        );
        (dir, summary)
    })
}

fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn check_png(path: &Path) {
    let file = std::fs::File::open(path).unwrap();
    let decoder = png::Decoder::new(file);
    let mut reader = decoder
        .read_info()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader
        .next_frame(&mut buf)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        info.width >= 400 && info.height >= 300,
        "{}: {}x{}",
        path.display(),
        info.width,
        info.height
    );
    let data = &buf[..info.buffer_size()];
    let px = info.color_type.samples();
    // not blank: a good share of the pixels differ from the background (white), and there is colour
    let non_white = data
        .chunks(px)
        .filter(|p| p.iter().take(3).any(|&c| c < 200))
        .count();
    let coloured = data
        .chunks(px)
        .filter(|p| p.len() >= 3 && (p[0] as i32 - p[2] as i32).abs() > 60)
        .count();
    let total = data.len() / px;
    assert!(
        non_white * 200 > total,
        "{} looks blank ({non_white} of {total} pixels drawn)",
        path.display()
    );
    assert!(
        coloured > 200,
        "{} has no coloured curves ({coloured} pixels)",
        path.display()
    );
}

fn check_svg(path: &Path) {
    let text = std::fs::read_to_string(path).unwrap();
    let doc = roxmltree::Document::parse(&text)
        .unwrap_or_else(|e| panic!("{} is not XML: {e}", path.display()));
    assert_eq!(doc.root_element().tag_name().name(), "svg");
    let n_paths = doc
        .descendants()
        .filter(|n| matches!(n.tag_name().name(), "polyline" | "path" | "line"))
        .count();
    let n_text = doc
        .descendants()
        .filter(|n| n.tag_name().name() == "text")
        .count();
    assert!(
        n_paths > 10 && n_text > 10,
        "{}: {n_paths} lines, {n_text} texts",
        path.display()
    );
}

#[test]
fn quick_reproduction_writes_every_file() {
    let (dir, summary) = quick_run();
    let dir = dir.as_path();
    assert!(summary.quick);
    assert!(dir.join("traces.json").exists(), "traces.json missing");
    for f in &summary.files {
        assert!(f.exists(), "{} missing", f.display());
    }
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("results.json")).unwrap()).unwrap();
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();

    // figures: both formats, valid, referenced by the report
    let figures = results["figures"].as_array().expect("figures");
    let stems: Vec<&str> = figures
        .iter()
        .map(|f| f["stem"].as_str().unwrap())
        .collect();
    for want in [
        "fig02_gain_curves",
        "fig03_07_11_position_error",
        "fig04_08_12_velocity_error",
        "fig05_09_13_zmp",
        "fig06_10_14_inputs",
        "fig15_phase_diagram",
        "fig_gait_family",
        "fig_passive_divergence",
        "fig_touchdown_errors",
        "fig_threshold",
        "fig_regions",
        "design_map",
    ] {
        assert!(stems.contains(&want), "figure {want} missing");
    }
    for s in &stems {
        check_svg(&dir.join(format!("{s}.svg")));
        check_png(&dir.join(format!("{s}.png")));
        assert!(
            report.contains(&format!("({s}.png)")),
            "report.md does not embed {s}.png"
        );
        assert!(
            report.contains(&format!("({s}.svg)")),
            "report.md does not link {s}.svg"
        );
    }
    // every file in the directory is either a figure, an animation, results.json or report.md, and is listed
    for entry in std::fs::read_dir(&dir).unwrap() {
        let p = entry.unwrap().path();
        assert!(
            summary.files.contains(&p),
            "{} written but not listed",
            p.display()
        );
    }

    // animations: self-contained HTML with controls and frames
    for a in ["animation_passive.html", "animation_ftc_4pct.html"] {
        let html = std::fs::read_to_string(dir.join(a)).unwrap();
        assert!(
            html.contains("id=\"play\"")
                && html.contains("type=\"range\"")
                && html.contains("const F=[["),
            "{a}"
        );
        assert!(
            !html.contains("src=\"http") && !html.contains("__FRAMES__"),
            "{a} is not self-contained"
        );
        assert!(report.contains(a), "report.md does not link {a}");
    }
    assert!(
        std::fs::read_to_string(dir.join("animation_ftc_4pct.html"))
            .unwrap()
            .matches("],[")
            .count()
            > 500
    );

    // results.json: the interface fields of the individual commands
    let ptrs = [
        "/model/params/m_h",
        "/model/params/foot_length",
        "/gait/speed",
        "/gait/stance_duration",
        "/gait/flight_duration",
        "/gait/fixed_point/q1",
        "/gait/multipliers",
        "/gait/max_abs_multiplier",
        "/gait_family/range/0",
        "/gait_family/range/1",
        "/gait_family/gaits/0/speed",
        "/passive/steps/0/error_norm",
        "/passive/steps_completed",
        "/ftc/settings/speed",
        "/ftc/settings/a_diag",
        "/ftc/settings/gamma",
        "/ftc/settings/t_cs",
        "/ftc/settings/k1",
        "/ftc/settings/k2",
        "/ftc/settings/direction",
        "/ftc/settings/deviation",
        "/ftc/settings/rtol",
        "/threshold/threshold",
        "/threshold/threshold_contact_feasible",
        "/threshold/sweep/0/deviation",
        "/threshold/sweep/0/foot_length",
        "/threshold/sweep/0/contact_feasible",
        "/tune/best_gains",
        "/tune/best_foot_length",
        "/tune/runs",
        "/tune/seconds",
        "/tune/curves/0/foot_length",
        "/tune/exact_curves/0/foot_length",
        "/lqr/design/k",
        "/lqr/design/closed_loop_spectral_radius",
        "/lqr/settings/q",
        "/lqr/settings/r",
        "/lqr_region/region",
        "/lqr_region/ftc_region",
        "/lqr_region/ftc_region_feasible",
        "/lqr_region/closed_loop_spectral_radius",
        "/lqr_region/trials",
        "/paper/threshold_30cm",
        "/regions/command",
        "/regions/seconds",
        "/regions/regions/rows/0/fraction",
        "/regions/regions/binding/0/samples",
        "/regions/regions/between_samples/0/zmp_moment",
        "/regions/regions/constrained_settings/sample_period",
        "/timing/parts",
    ];
    for p in ptrs {
        assert!(
            results.pointer(p).is_some_and(|v| !v.is_null()),
            "results.json lacks {p}"
        );
    }
    let step_fields = [
        "converged",
        "position_error_at_takeoff",
        "velocity_error_at_takeoff",
        "zmp_min",
        "zmp_max",
        "foot_length",
        "zmp_excluded_fraction",
        "contact_feasible",
        "max_abs_tau1",
        "max_abs_tau2",
        "max_abs_f1",
        "min_normal_force",
        "max_friction_coefficient",
        "touchdown_error_norm",
    ];
    for (i, p) in [0.01, 0.04, 0.08].iter().enumerate() {
        let c = &results["ftc"]["cases"][i];
        assert_eq!(c["deviation"].as_f64(), Some(*p));
        assert_eq!(
            c["steps"].as_array().map(|a| a.len()),
            Some(10),
            "ftc case {p}: 10 steps"
        );
        for f in step_fields {
            assert!(!c["steps"][0][f].is_null(), "ftc step lacks {f}");
        }
        let l = &results["lqr"]["cases"][i];
        assert_eq!(l["deviation"].as_f64(), Some(*p));
        assert!(
            l["steps"].is_array() && l.get("failure").is_some() && l["settings"]["q"].is_array()
        );
        if let Some(s0) = l["steps"].as_array().and_then(|a| a.first()) {
            assert!(s0["touchdown_error_norm"].is_number() && s0["u"].is_array());
        }
    }
    // the report's numbers come from results.json
    let foot4 = results["ftc"]["cases"][1]["first_stance"]["foot_length"]
        .as_f64()
        .unwrap();
    assert!(
        report.contains(&format!("{foot4:.3}")),
        "report.md lacks the 4 % foot length {foot4:.3}"
    );
    let speed = results["gait"]["speed"].as_f64().unwrap();
    assert!(report.contains(&format!("{speed:.2} m/s")));
}

#[test]
fn results_json_is_the_typed_results_and_the_report_is_rendered_from_them() {
    let (dir, _) = quick_run();
    let file = read_json(&dir.join("results.json"));
    let results: Results =
        stride::paper::results::load(&dir.join("results.json")).expect("typed results");
    // lossless: the typed value serializes back to the very same JSON
    assert_eq!(serde_json::to_value(&results).unwrap(), file);
    // report.md is the rendering of exactly these results, and has no blanks
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert_eq!(stride::paper::report::render(&results), report);
    assert!(
        !report.contains("NaN") && !report.contains("inf "),
        "report.md prints a non-number"
    );
    // one entry per figure, in the table's order
    let stems: Vec<&str> = results.figures.iter().map(|f| f.stem.as_str()).collect();
    let table: Vec<&str> = stride::paper::plots::FIGURES
        .iter()
        .map(|f| f.stem)
        .collect();
    assert_eq!(stems, table);
    // the paper's numbers have no null: a value the paper does not give is left out
    assert!(file["paper"]
        .as_object()
        .unwrap()
        .values()
        .all(|v| !v.is_null()));
}

#[test]
fn a_missing_or_null_field_is_an_error_naming_it() {
    let (dir, _) = quick_run();
    let file = read_json(&dir.join("results.json"));
    let out = tmpdir("reproduce-missing");
    std::fs::create_dir_all(&out).unwrap();
    let path = out.join("results.json");
    let cases: [(&str, &str, Option<serde_json::Value>); 4] = [
        ("/gait", "speed", None),
        ("/ftc/cases/1/first_stance", "zmp_min", None),
        ("/threshold", "threshold_contact_feasible", None),
        ("/lqr_region", "region", Some(serde_json::Value::Null)),
    ];
    for (parent, field, replacement) in cases {
        let mut v = file.clone();
        let obj = v.pointer_mut(parent).unwrap().as_object_mut().unwrap();
        match &replacement {
            None => {
                obj.remove(field).expect("the field is there");
            }
            Some(r) => {
                obj.insert(field.into(), r.clone());
            }
        }
        std::fs::write(&path, serde_json::to_string(&v).unwrap()).unwrap();
        let err = stride::paper::results::load::<Results>(&path)
            .expect_err("an incomplete results.json must not load")
            .to_string();
        if replacement.is_none() {
            assert!(
                err.contains(&format!("missing field `{field}`")),
                "{parent}/{field}: {err}"
            );
        } else {
            assert!(err.contains("null"), "{parent}/{field}: {err}");
        }
        // and --only refuses it with that sentence
        let e = stride::paper::reproduce::redraw(&out, "report")
            .expect_err("redraw")
            .to_string();
        assert_eq!(e, err);
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn only_redraws_each_figure_and_the_report_from_the_saved_files() {
    let (dir, _) = quick_run();
    let out = tmpdir("reproduce-only");
    std::fs::create_dir_all(&out).unwrap();
    for f in ["results.json", "traces.json"] {
        std::fs::copy(dir.join(f), out.join(f)).unwrap();
    }
    let active: Vec<&str> = stride::paper::plots::ACTIVE_FIGURES
        .iter()
        .map(|f| f.stem)
        .collect();
    for name in stride::paper::reproduce::redraw_names() {
        if active.contains(&name) {
            // this run had no active gait: its figures are refused, saying why
            let e = stride::paper::reproduce::redraw(&out, name)
                .expect_err(name)
                .to_string();
            assert!(e.contains("--active-gait"), "{name}: {e}");
            continue;
        }
        let files = stride::paper::reproduce::redraw(&out, name).expect(name);
        assert!(!files.is_empty(), "{name}: nothing written");
        for f in files {
            let want = dir.join(f.file_name().unwrap());
            assert_eq!(
                std::fs::read(&f).unwrap(),
                std::fs::read(&want).unwrap(),
                "{} differs from the full run's",
                f.display()
            );
        }
    }
    // a prefix of one name is that figure; an unknown or ambiguous name lists the names
    let files = stride::paper::reproduce::redraw(&out, "fig15").unwrap();
    assert!(files[0].ends_with("fig15_phase_diagram.svg"));
    for bad in ["fig99", "fig0", ""] {
        let e = stride::paper::reproduce::redraw(&out, bad)
            .expect_err(bad)
            .to_string();
        assert!(
            e.contains("fig15_phase_diagram") && e.contains("report"),
            "{bad}: {e}"
        );
    }
    // the binary: exit 0 with a sentence, or exit 2 with the names
    let o = out.to_str().unwrap();
    let (code, stdout, _) = common::stride(&["reproduce", "--only", "fig05", "--out", o]);
    assert_eq!(code, 0);
    assert!(stdout.contains("fig05_09_13_zmp.png"), "{stdout}");
    let (code, _, stderr) = common::stride(&["reproduce", "--only", "nope", "--out", o]);
    assert_eq!(code, 2);
    assert!(
        stderr.contains("no figure is named `nope`") && stderr.contains("fig_gait_family"),
        "{stderr}"
    );
    let empty = tmpdir("reproduce-only-empty");
    let (code, _, stderr) = common::stride(&[
        "reproduce",
        "--only",
        "report",
        "--out",
        empty.to_str().unwrap(),
    ]);
    assert_eq!(code, 2);
    assert!(stderr.contains("run `stride reproduce --out"), "{stderr}");
    let _ = std::fs::remove_dir_all(&out);
}

/// Rows (top to bottom) with dark ink of `text` drawn at 13 px by the PNG backend.
fn ink_rows(text: &str) -> (i32, i32) {
    use plotters::prelude::*;
    stride::paper::figures::init_font().unwrap();
    let (w, h) = (60u32, 40u32);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = stride::paper::figures::Png::new(BitMapBackend::with_buffer(&mut buf, (w, h)))
            .unwrap()
            .into_drawing_area();
        root.draw(&Text::new(
            text.to_string(),
            (10, 10),
            ("sans-serif", 13).into_font().color(&BLACK),
        ))
        .unwrap();
        root.present().unwrap();
    }
    let rows: Vec<i32> = (0..h as i32)
        .filter(|y| (0..w as usize).any(|x| buf[(*y as usize * w as usize + x) * 3] < 128))
        .collect();
    (*rows.first().unwrap(), *rows.last().unwrap())
}

#[test]
fn png_text_puts_points_and_commas_on_the_baseline() {
    let (digit_top, digit_bottom) = ink_rows("1");
    let (dot_top, dot_bottom) = ink_rows(".");
    let (_, comma_bottom) = ink_rows(",");
    // the period's ink ends where the digit's does (the baseline), and starts low in the line
    assert!(
        (dot_bottom - digit_bottom).abs() <= 1,
        "'.' ends at row {dot_bottom}, '1' at {digit_bottom}"
    );
    assert!(
        dot_top > digit_top + (digit_bottom - digit_top) / 2,
        "'.' starts at row {dot_top}, in the upper half of '1' ({digit_top}..{digit_bottom})"
    );
    // the comma reaches down to the baseline or below it
    assert!(comma_bottom >= digit_bottom, "',' ends at {comma_bottom}");
}

#[test]
fn clip_cuts_lines_at_the_box_and_breaks_them() {
    let c = stride::paper::figures::clip(
        &[(0.0, 0.0), (2.0, 0.0), (2.0, 10.0), (0.5, 0.5)],
        (-1.0, 3.0),
        (-1.0, 1.0),
    );
    let finite: Vec<(f64, f64)> = c.iter().copied().filter(|p| p.0.is_finite()).collect();
    assert!(finite
        .iter()
        .all(|p| p.1 <= 1.0 + 1e-12 && p.1 >= -1.0 - 1e-12));
    // it leaves at (2, 1), breaks, and comes back on the last segment's edge crossing
    assert!(finite.contains(&(2.0, 1.0)), "{c:?}");
    assert!(c.iter().any(|p| p.0.is_nan()), "no break: {c:?}");
    assert_eq!(*finite.last().unwrap(), (0.5, 0.5));
}

/// The numbers the README quotes with a `<!--= SOURCE /field [%] -->` marker after them:
/// (quoted text, source, JSON pointer, scale).
fn readme_quotes(text: &str) -> Vec<(String, String, String, f64)> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(at) = rest.find("<!--= ") {
        let before = &rest[..at];
        let after = &rest[at + 6..];
        let end = after.find("-->").expect("a marker ends with -->");
        let spec: Vec<&str> = after[..end].split_whitespace().collect();
        assert!(
            (2..=3).contains(&spec.len()) && (spec.len() == 2 || spec[2] == "%"),
            "bad README marker {:?}",
            &after[..end]
        );
        // the number right before the marker
        let quoted: String = before
            .chars()
            .rev()
            .take_while(|c| c.is_ascii_digit() || *c == '.' || *c == '-' || *c == '−')
            .collect::<Vec<_>>()
            .into_iter()
            .rev()
            .collect();
        assert!(
            !quoted.is_empty(),
            "no number before the marker {:?}",
            &after[..end]
        );
        let scale = if spec.len() == 3 { 100.0 } else { 1.0 };
        out.push((quoted, spec[0].to_string(), spec[1].to_string(), scale));
        rest = &after[end..];
    }
    out
}

#[test]
fn the_readme_and_docs_quote_what_the_commands_give() {
    // the README and every page of docs/
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let mut pages: Vec<_> = std::fs::read_dir(root.join("docs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    pages.sort();
    assert!(pages.len() >= 5, "docs/ has {} pages", pages.len());
    for page in &pages {
        readme.push_str(&std::fs::read_to_string(page).unwrap());
    }
    let quotes = readme_quotes(&readme);
    assert!(
        quotes.len() >= 20,
        "only {} quoted numbers found",
        quotes.len()
    );
    let mut sources: std::collections::BTreeMap<String, serde_json::Value> = Default::default();
    for (_, source, _, _) in &quotes {
        if sources.contains_key(source) {
            continue;
        }
        let v = match source.as_str() {
            "reproduce" => read_json(&quick_run().0.join("results.json")),
            "reproduce-active-10" => reproduce_on_the_10_m_s_gait(),
            cmd @ ("gaits" | "threshold" | "lqr-region" | "lqr-region-without-contact") => {
                let args: &[&str] = match cmd {
                    "lqr-region-without-contact" => &["lqr-region", "--ignore-contact", "--json"],
                    _ => &[cmd, "--json"],
                };
                let (code, out, err) = common::stride(args);
                assert_eq!(code, 0, "stride {args:?}: {err}");
                serde_json::from_str(&out).unwrap()
            }
            other => panic!("README marker names an unknown source `{other}`"),
        };
        sources.insert(source.clone(), v);
    }
    let wrong = wrong_quotes(&quotes, &sources);
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

/// The README's three commands for the paper's experiments at 10 m/s: the example's seed,
/// `stride optimize --speed 10 --passive-flight --from` it, and `stride reproduce --quick
/// --active-gait` the result; its `results.json`.
fn reproduce_on_the_10_m_s_gait() -> serde_json::Value {
    let dir = tmpdir("reproduce-active-10");
    std::fs::create_dir_all(&dir).unwrap();
    let seed = crate::active::active_seed::seed(10.0).unwrap();
    let (seed_file, gait_file) = (dir.join("seed10.json"), dir.join("g10.json"));
    std::fs::write(&seed_file, serde_json::to_string(&seed).unwrap()).unwrap();
    let (code, out, err) = common::stride(&[
        "optimize",
        "--speed",
        "10",
        "--passive-flight",
        "--from",
        seed_file.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(code, 0, "stride optimize: {err}");
    std::fs::write(&gait_file, out).unwrap();
    let out_dir = dir.join("out");
    let (code, err) = reproduce_quick_on(&out_dir, &gait_file);
    assert_eq!(code, 0, "stride reproduce --active-gait: {err}");
    read_json(&out_dir.join("results.json"))
}

/// `stride reproduce --quick --out OUT --active-gait GAIT`: its exit code and standard error.
fn reproduce_quick_on(out: &Path, gait: &Path) -> (i32, String) {
    let (code, _, err) = common::stride(&[
        "reproduce",
        "--quick",
        "--out",
        out.to_str().unwrap(),
        "--active-gait",
        gait.to_str().unwrap(),
    ]);
    (code, err)
}

/// The quotes whose number is not the source's field at the quoted precision.
fn wrong_quotes(
    quotes: &[(String, String, String, f64)],
    sources: &std::collections::BTreeMap<String, serde_json::Value>,
) -> Vec<String> {
    let mut wrong = Vec::new();
    for (quoted, source, ptr, scale) in quotes {
        let Some(value) = sources[source].pointer(ptr).and_then(|v| v.as_f64()) else {
            wrong.push(format!("{source} has no number at {ptr}"));
            continue;
        };
        let q = quoted.replace('−', "-");
        let digits = q.split('.').nth(1).map_or(0, str::len);
        let want = format!("{:.digits$}", value * scale);
        // -0.00 and 0.00 are the same quote
        let same = want == q || (want.trim_start_matches('-') == q && (value * scale).abs() < 1.0);
        if !same {
            wrong.push(format!(
                "README says {quoted} for {source} {ptr}, the command gives {want}"
            ));
        }
    }
    wrong
}

#[test]
fn a_drifted_readme_quote_is_caught() {
    let text = "foot 65.4<!--= reproduce /a --> m, 2.23<!--= reproduce /b --> m, \
                −114<!--= reproduce /c --> N, 0.020<!--= reproduce /d % --> %, 3<!--= reproduce /e -->";
    let quotes = readme_quotes(text);
    assert_eq!(quotes.len(), 5);
    let sources = [(
        "reproduce".to_string(),
        serde_json::json!({"a": 65.30006, "b": 2.2328, "c": -114.34, "d": 0.0001953125}),
    )]
    .into_iter()
    .collect();
    let wrong = wrong_quotes(&quotes, &sources);
    assert_eq!(wrong.len(), 2, "{wrong:?}");
    assert!(
        wrong[0].contains("65.4") && wrong[0].contains("65.3"),
        "{wrong:?}"
    );
    assert!(wrong[1].contains("no number at /e"), "{wrong:?}");
}

#[test]
fn the_sensitivity_table_starts_from_the_reproduced_cases_and_each_row_changes_one_thing() {
    let (dir, _) = quick_run();
    let results = read_json(&dir.join("results.json"));
    let rows = results["sensitivity"]["rows"].as_array().unwrap();
    assert!(rows.len() >= 10, "{} rows", rows.len());
    assert_eq!(rows[0]["factor"], "baseline");
    // the baseline's first stances are the reproduced 1 / 4 / 8 % cases' first stances
    for (i, case) in rows[0]["cases"].as_array().unwrap().iter().enumerate() {
        let reproduced = results["ftc"]["cases"][i]["first_stance"]["foot_length"]
            .as_f64()
            .unwrap();
        let here = case["foot_length"].as_f64().unwrap();
        assert!(
            (here - reproduced).abs() <= 1e-9 * reproduced.abs(),
            "case {i}: {here} vs {reproduced}"
        );
    }
    // the longer T_cs asks for less ankle torque at 4 % than the baseline (the controller
    // spreads its correction): a property of the law, not a fixed number
    let peak = |row: &serde_json::Value| row["cases"][1]["peak_ankle_torque"].as_f64().unwrap();
    let t_cs = |v: &str| {
        rows.iter()
            .find(|r| r["factor"] == "T_cs / stance" && r["setting"] == v)
            .unwrap()
    };
    assert!(peak(t_cs("0.5")) < peak(&rows[0]) && peak(&rows[0]) < peak(t_cs("0.2")));
    // every row has the three cases, each a stance's numbers or a sentence, never null
    for r in rows {
        for c in r["cases"].as_array().unwrap() {
            assert!(c["foot_length"].is_f64() || c["ended"].is_string(), "{r}");
        }
    }
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(report.contains("## What sets the foot length"));
}

#[test]
fn results_carry_the_default_gait_s_floquet_modes() {
    let (dir, _) = quick_run();
    let results = read_json(&dir.join("results.json"));
    let modes = results["gait"]["floquet_modes"].as_array().unwrap();
    let multipliers = results["gait"]["multipliers"].as_array().unwrap();
    assert_eq!(modes.len(), multipliers.len());
    // each mode's multiplier is one of the listed multipliers, and its left vector is scaled
    // against its right one (w·v = 1 for the real modes)
    for m in modes {
        let (re, im) = (
            m["multiplier_re"].as_f64().unwrap(),
            m["multiplier_im"].as_f64().unwrap(),
        );
        assert!(
            multipliers.iter().any(|c| {
                (c["re"].as_f64().unwrap() - re).abs() < 1e-9
                    && (c["im"].as_f64().unwrap() - im).abs() < 1e-9
            }),
            "{m}"
        );
        if im == 0.0 {
            let v: Vec<f64> = m["right_re"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            let w: Vec<f64> = m["left_re"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            let dot: f64 = v.iter().zip(&w).map(|(a, b)| a * b).sum();
            assert!((dot - 1.0).abs() < 1e-6, "w·v = {dot}");
        }
    }
}

#[test]
fn the_regions_table_covers_every_controller_foot_and_size_with_fractions() {
    let (dir, _) = quick_run();
    let results = read_json(&dir.join("results.json"));
    let reg = &results["regions"]["regions"];
    let search = &reg["search"];
    let directions = search["directions"].as_u64().unwrap() as usize;
    assert!(directions >= 6, "{directions} directions");
    let sizes: Vec<f64> = serde_json::from_value(search["sizes"].clone()).unwrap();
    let feet: Vec<f64> = serde_json::from_value(search["feet"].clone()).unwrap();
    assert_eq!(feet, vec![0.25, 0.30]);
    let rows = reg["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 3 * feet.len() * sizes.len());
    for ctl in ["finite_time", "constrained", "lqr"] {
        for &foot in &feet {
            for &size in &sizes {
                let row = rows
                    .iter()
                    .find(|r| {
                        r["controller"] == ctl
                            && r["foot"].as_f64() == Some(foot)
                            && r["size"].as_f64() == Some(size)
                    })
                    .unwrap_or_else(|| panic!("no row for {ctl}, {foot} m, {size}"));
                let fraction = row["fraction"].as_f64().unwrap();
                let (runs, recovered) = (
                    row["runs"].as_u64().unwrap() as usize,
                    row["recovered"].as_u64().unwrap() as usize,
                );
                assert!((0.0..=1.0).contains(&fraction), "{fraction}");
                assert_eq!(runs, directions);
                assert!((fraction - recovered as f64 / runs as f64).abs() < 1e-12);
                let reasons: usize = row["reasons"]
                    .as_object()
                    .unwrap()
                    .values()
                    .map(|v| v.as_u64().unwrap() as usize)
                    .sum();
                assert_eq!(
                    reasons + recovered,
                    runs,
                    "every unrecovered run has a reason"
                );
            }
        }
    }
    // the constrained controller's samples are counted and its binding counts fit in them
    for b in reg["binding"].as_array().unwrap() {
        let n = b["samples"].as_u64().unwrap();
        assert!(n > 0);
        for k in ["zmp", "normal", "friction", "limit"] {
            assert!(b[k].as_u64().unwrap() <= n);
        }
    }
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(report.contains("## The regions of the three stance controllers"));
    assert!(report.contains(results["regions"]["command"].as_str().unwrap()));
}

#[test]
fn the_design_map_is_the_design_command_at_the_papers_speed() {
    // the section's numbers are what `stride design` prints for the command it names, and the
    // report's table and the figure come from them
    let (dir, _) = quick_run();
    let results = read_json(&dir.join("results.json"));
    let d = &results["design_map"];
    assert_eq!(d["target_speed"].as_f64(), Some(10.0));
    let command = d["command"].as_str().unwrap();
    let args: Vec<&str> = command
        .split_whitespace()
        .skip(1)
        .chain(["--json"])
        .collect();
    let (code, out, err) = common::stride(&args);
    assert_eq!(code, 2, "no value reaches 10 m/s: {err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let points = d["points"].as_array().unwrap();
    assert_eq!(points.len(), 3);
    for (mine, theirs) in points.iter().zip(v["points"].as_array().unwrap()) {
        assert_eq!(mine["value"], theirs["values"][0]);
        assert_eq!(mine["range"], theirs["family"]["range"]);
        assert_eq!(
            mine["gait_at_target"].as_bool(),
            Some(theirs["gait"].is_object())
        );
    }
    assert_eq!(d["fastest_speed"], v["fastest_speed"]);
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(report.contains("## Which spring gives a passive gait at the paper's speed"));
    assert!(report.contains(command));
}

#[test]
fn a_robot_the_lqr_cannot_stabilize_gets_everything_else_and_the_reason() {
    // the spring-mass hopper's section map has an eigenvalue its LQR inputs cannot move: the
    // LQR sections are left out with the design's refusal, its region runs count as
    // `no_design`, and the rest of reproduce runs
    let dir = tmpdir("reproduce-hopper");
    let out = dir.to_str().unwrap();
    let (code, _, err) = common::stride(&[
        "reproduce",
        "--model",
        "spring_mass_hopper",
        "--quick",
        "--out",
        out,
    ]);
    assert_eq!(code, 0, "{err}");
    let r = read_json(&dir.join("results.json"));
    assert!(r.get("lqr").is_none() && r.get("lqr_region").is_none());
    let why = r["lqr_skipped"].as_str().expect("the reason is kept");
    assert!(why.contains("stabilizable"), "{why}");
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(report.contains("not run on this robot"));
    let rows = r["regions"]["regions"]["rows"].as_array().unwrap();
    let lqr_rows: Vec<_> = rows
        .iter()
        .filter(|row| row["controller"] == "lqr")
        .collect();
    assert!(!lqr_rows.is_empty());
    for row in lqr_rows {
        assert_eq!(row["recovered"], 0);
        assert_eq!(row["reasons"]["no_design"], row["runs"]);
    }
    assert!(r["regions"]["regions"].get("lqr_spectral_radius").is_none());
    // the other controllers ran
    assert!(rows
        .iter()
        .any(|row| row["controller"] != "lqr" && row["runs"].as_u64() > Some(0)));
    assert!(r["ftc"]["cases"].as_array().is_some_and(|c| !c.is_empty()));
}

#[test]
fn reproduce_runs_the_finite_time_cases_again_on_an_active_gait() {
    use stride::active::optimize::{continue_to, passive_start, ActiveOptions, Start};
    use stride::gaits::poincare::SearchOptions;
    // an optimal active gait at 3.375 m/s from the 3 m/s passive gait (two quick solves)
    let robot = stride::catalog::RobotHandle::load("telescopic_biped").unwrap();
    let passive = robot.default_gait(&SearchOptions::default()).unwrap();
    let map = robot.active();
    let o = ActiveOptions::default();
    let start = passive_start(map, &passive.x, &o).unwrap();
    let family = continue_to(map, passive.step.speed, start, 3.375, &o, |_| {});
    assert!(family.stopped.is_none(), "{:?}", family.stopped);
    let g = family.gaits.last().unwrap();
    let dir = tmpdir("reproduce-active");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("gait.json");
    let gait = Start {
        x: g.x.clone(),
        schedule: g.schedule.clone(),
    };
    std::fs::write(&file, serde_json::to_string(&gait).unwrap()).unwrap();
    let out = dir.join("out");
    let (code, err) = reproduce_quick_on(&out, &file);
    assert_eq!(code, 0, "{err}");
    let results: Results =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let a = results.active.expect("an `active` section");
    assert!(
        (a.speed - g.speed).abs() < 1e-6,
        "{} against {}",
        a.speed,
        g.speed
    );
    assert_eq!(a.ftc.cases.len(), 3);
    // the cases differ from the passive gait's: another gait, another reference
    for (c, p) in a.ftc.cases.iter().zip(&results.ftc.cases) {
        let (fa, fp) = (
            c.first_stance.as_ref().unwrap(),
            p.first_stance.as_ref().unwrap(),
        );
        assert!(c.steps[0].converged, "{}: not converged", c.deviation);
        assert!((fa.foot_length - fp.foot_length).abs() > 1e-6);
    }
    assert!(a.threshold.threshold.is_finite() && a.threshold.threshold >= 0.0);
    // the LQR about the active gait: designed, with its region, or the reason
    match (&a.lqr_region, &a.lqr_skipped) {
        (Some(reg), None) => {
            assert!(reg.closed_loop_spectral_radius < 1.0);
            assert!(reg.region >= 0.0 && reg.region <= reg.fails_at.unwrap_or(f64::INFINITY));
        }
        (None, Some(why)) => assert!(!why.is_empty()),
        other => panic!("an LQR region and a reason at once, or neither: {other:?}"),
    }
    // the regions ran about the active gait: every controller, size and foot has its runs
    let reg = &a.regions.regions;
    assert_eq!(
        reg.rows.len(),
        3 * reg.search.sizes.len() * reg.search.feet.len()
    );
    assert!(reg.rows.iter().all(|row| row.runs == reg.search.directions));
    assert!(a.regions.command.contains("--active-gait"));
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("## The paper's experiments on an active gait"));
    let section = report
        .split("## The paper's experiments on an active gait")
        .nth(1)
        .unwrap();
    assert!(section.contains("| LQR region (point feet) |"));
    assert!(section.contains("| controller | foot |"));
    // the active gait's figures: drawn, listed after the others, and redrawn from the files
    let stems: Vec<&str> = results.figures.iter().map(|f| f.stem.as_str()).collect();
    let active: Vec<&str> = stride::paper::plots::ACTIVE_FIGURES
        .iter()
        .map(|f| f.stem)
        .collect();
    assert_eq!(stems[stems.len() - active.len()..], active[..]);
    for stem in &active {
        assert!(out.join(format!("{stem}.svg")).exists(), "{stem}.svg");
        assert!(
            report.contains(&format!("({stem}.png)")),
            "{stem} not in the report"
        );
    }
    let (code, _, err) = common::stride(&[
        "reproduce",
        "--out",
        out.to_str().unwrap(),
        "--only",
        "active_zmp",
    ]);
    assert_eq!(code, 0, "{err}");
    // a file that is not a gait is refused, naming it
    std::fs::write(&file, "{}").unwrap();
    let (code, err) = reproduce_quick_on(&out, &file);
    assert_ne!(code, 0);
    assert!(err.contains("gait.json"), "{err}");
}
