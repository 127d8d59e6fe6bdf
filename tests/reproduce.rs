//! `stride reproduce --quick` into a temporary directory: every file it writes is checked.

use std::path::Path;

fn tmpdir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("stride-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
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
    let dir = tmpdir("reproduce-quick");
    let t0 = std::time::Instant::now();
    let entry = stride::registry::find_model("telescopic_biped").unwrap();
    let summary =
        stride::reproduce::reproduce::<stride::models::telescopic_biped::Robot, 3, 3, 4, 1>(
            entry, &dir, true,
        )
        .expect("reproduce --quick");
    eprintln!(
        "reproduce --quick: {:.1} s ({:?})",
        t0.elapsed().as_secs_f64(),
        summary.parts
    );
    assert!(summary.quick);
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
    let _ = std::fs::remove_dir_all(&dir);
}
