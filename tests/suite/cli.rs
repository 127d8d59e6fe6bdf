//! The `stride` binary: JSON interfaces, human output, and clear errors with exit status 2.

use crate::common;
use common::stride;

fn json(args: &[&str]) -> serde_json::Value {
    let (code, out, err) = stride(args);
    assert_eq!(code, 0, "{err}");
    serde_json::from_str(&out).expect("valid JSON")
}

#[test]
fn dynamics_json_has_the_interface_fields() {
    let v = json(&[
        "dynamics",
        "--phase",
        "stance",
        "--q",
        "1.2,0.6,0.78",
        "--qd",
        "-2.0,1.5,-0.3",
        "--json",
    ]);
    for f in [
        "phase",
        "q",
        "qd",
        "M",
        "h",
        "G",
        "B",
        "kinetic_energy",
        "potential_energy",
    ] {
        assert!(v.get(f).is_some(), "missing {f}");
    }
    assert_eq!(v["phase"], "stance");
    assert_eq!(v["M"].as_array().unwrap().len(), 3);
    assert_eq!(v["B"][0].as_array().unwrap().len(), 3);
    // M[2][2] is the total mass, 20 kg
    assert!((v["M"][2][2].as_f64().unwrap() - 20.0).abs() < 1e-12);
    let f = json(&[
        "dynamics",
        "--phase",
        "flight",
        "--q",
        "1.2,0.6,0,1.2",
        "--qd",
        "0,0,1,0",
        "--json",
    ]);
    assert_eq!(f["B"].as_array().unwrap().len(), 4);
    assert!(
        (f["kinetic_energy"].as_f64().unwrap() - 10.0).abs() < 1e-12,
        "½·20·1²"
    );
}

#[test]
fn touchdown_json_reports_conserved_momenta() {
    let v = json(&[
        "dynamics",
        "--phase",
        "touchdown",
        "--q",
        "1.2,0.6,0,1.2",
        "--qd",
        "-2,1.5,3,-1",
        "--json",
    ]);
    let (b, a) = (
        v["momenta_before"].as_array().unwrap(),
        v["momenta_after"].as_array().unwrap(),
    );
    assert_eq!(b.len(), 3);
    for (x, y) in b.iter().zip(a) {
        let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
        assert!((x - y).abs() <= 1e-12 * x.abs().max(1.0));
    }
    let q = v["post_q"].as_array().unwrap();
    assert!(
        (q[0].as_f64().unwrap() - 1.8).abs() < 1e-12
            && (q[1].as_f64().unwrap() + 0.6).abs() < 1e-12
    );
    assert_eq!(v["post_qd"].as_array().unwrap().len(), 3);
}

#[test]
fn parameters_can_be_overridden_without_rebuilding() {
    let base = json(&["dynamics", "--q", "1.2,0.6,0.78", "--qd", "0,0,0", "--json"]);
    let heavy = json(&[
        "dynamics",
        "--q",
        "1.2,0.6,0.78",
        "--qd",
        "0,0,0",
        "--param",
        "m_h=12",
        "--json",
    ]);
    let d = heavy["M"][2][2].as_f64().unwrap() - base["M"][2][2].as_f64().unwrap();
    assert!((d - 2.0).abs() < 1e-12);
}

#[test]
fn equations_print_latex_matrices() {
    let (code, out, _) = stride(&["equations", "--phase", "stance", "--latex"]);
    assert_eq!(code, 0);
    assert_eq!(out.matches("\\begin{bmatrix}").count(), 4);
    assert!(out.contains("\\cos\\left(q_{2}\\right)"), "{out}");
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    for args in [
        &["dynamics", "--q", "1,2", "--qd", "0,0,0"][..],
        &[
            "dynamics", "--phase", "hover", "--q", "1,2,3", "--qd", "0,0,0",
        ][..],
        &[
            "dynamics", "--model", "nope", "--q", "1,2,3", "--qd", "0,0,0",
        ][..],
        &[
            "dynamics", "--q", "1,2,3", "--qd", "0,0,0", "--param", "mass=3",
        ][..],
        &["equations", "--phase", "hover"][..],
    ] {
        let (code, _, err) = stride(args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.starts_with("error: "), "{err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    let (code, _, err) = stride(&["dynamics", "--q", "1,x,3", "--qd", "0,0,0"]);
    assert_ne!(code, 0);
    assert!(err.contains("invalid"), "{err}");
}

#[test]
fn models_lists_every_model() {
    let v = json(&["models", "--json"]);
    let names: Vec<&str> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["name"].as_str().unwrap())
        .collect();
    assert!(names.contains(&"telescopic_biped"));
    assert!(names.len() >= 2);
}

#[test]
fn the_rosenbrock_integrators_are_chosen_by_flag_and_find_the_same_gait() {
    let auto = json(&["gait", "--json"]);
    let rodas = json(&["--integrator", "rodas5p", "gait", "--json"]);
    assert_eq!(auto["settings"]["integrator"], "auto");
    assert_eq!(rodas["settings"]["integrator"], "rodas5p");
    for f in ["q1", "q2", "q1_dot", "q2_dot", "b_dot"] {
        let (a, r) = (
            auto["fixed_point"][f].as_f64().unwrap(),
            rodas["fixed_point"][f].as_f64().unwrap(),
        );
        // each fixed point to its integration's accuracy (about 1e-9 per step)
        assert!((a - r).abs() < 1e-6, "{f}: {a} vs {r}");
    }
    let (code, _, err) = stride(&["--integrator", "rodas4", "gait", "--json"]);
    assert_eq!(code, 0, "{err}");
}

#[test]
fn gait_json_has_the_interface_fields() {
    let v = json(&["gait", "--json"]);
    for f in [
        "speed",
        "fixed_point",
        "residual",
        "stance_duration",
        "flight_duration",
        "step_length",
        "energy",
        "min_leg_length",
        "multipliers",
        "max_abs_multiplier",
        "settings",
    ] {
        assert!(v.get(f).is_some(), "missing {f}");
    }
    for f in ["q1", "q2", "q1_dot", "q2_dot", "b_dot"] {
        assert!(v["fixed_point"][f].is_f64(), "fixed_point.{f}");
    }
    assert!(v["residual"].as_f64().unwrap() <= 1e-10);
    assert_eq!(v["multipliers"].as_array().unwrap().len(), 5);
    assert!(v["multipliers"][0]["re"].is_f64() && v["multipliers"][0]["im"].is_f64());
    // the Floquet modes: one per multiplier, every number a number, wᵀ v = 1
    let modes = v["floquet_modes"].as_array().expect("floquet_modes");
    assert_eq!(modes.len(), 5);
    let nums = |m: &serde_json::Value, f: &str| -> Vec<f64> {
        m[f].as_array()
            .unwrap_or_else(|| panic!("{f}"))
            .iter()
            .map(|x| x.as_f64().unwrap_or_else(|| panic!("{f}: {x}")))
            .collect()
    };
    for (k, m) in modes.iter().enumerate() {
        for f in ["multiplier_re", "multiplier_im", "modulus", "condition"] {
            assert!(m[f].is_f64(), "floquet_modes[{k}].{f} = {}", m[f]);
        }
        let mu = (
            m["multiplier_re"].as_f64().unwrap(),
            m["multiplier_im"].as_f64().unwrap(),
        );
        let listed = &v["multipliers"][k];
        let d =
            (mu.0 - listed["re"].as_f64().unwrap()).hypot(mu.1 - listed["im"].as_f64().unwrap());
        assert!(
            d < 1e-8 * mu.0.hypot(mu.1).max(1.0),
            "mode {k}: {mu:?} vs {listed}"
        );
        let (vr, vi, wr, wi) = (
            nums(m, "right_re"),
            nums(m, "right_im"),
            nums(m, "left_re"),
            nums(m, "left_im"),
        );
        assert!(vr.len() == 5 && vi.len() == 5 && wr.len() == 5 && wi.len() == 5);
        let re: f64 = (0..5).map(|i| wr[i] * vr[i] - wi[i] * vi[i]).sum();
        let im: f64 = (0..5).map(|i| wr[i] * vi[i] + wi[i] * vr[i]).sum();
        assert!(
            (re - 1.0).abs() < 1e-12 && im.abs() < 1e-12,
            "mode {k}: wᵀv = {re}{im:+}i"
        );
    }
}

#[test]
fn a_speed_without_a_gait_is_reported_with_the_range_and_a_nonzero_exit() {
    let (code, out, err) = stride(&["gait", "--speed", "10", "--json"]);
    assert_ne!(code, 0, "{err}");
    assert!(err.contains("no passive gait at 10.000 m/s"), "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["found"], false);
    let r = v["range"].as_array().unwrap();
    assert!(r[0].as_f64().unwrap() < r[1].as_f64().unwrap() && r[1].as_f64().unwrap() < 10.0);
    assert!(v["nearest"]["speed"].as_f64().unwrap() <= r[1].as_f64().unwrap() + 1e-9);
}

#[test]
fn simulate_writes_a_time_series_and_reports_the_divergence() {
    let dir = std::env::temp_dir().join(format!("stride-sim-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("run.csv");
    let (code, out, err) = stride(&[
        "simulate",
        "--steps",
        "20",
        "--deviation",
        "1%",
        "--csv",
        csv.to_str().unwrap(),
        "--json",
    ]);
    // the passive gait is unstable: the run fails, says so and exits non-zero
    assert_ne!(code, 0);
    assert!(err.contains("the run failed after"), "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).expect("valid JSON");
    assert_eq!(v["settings"]["deviation"], 0.01);
    assert!(
        v["failure"]["kind"].is_string(),
        "a passive run from 1 % fails: {}",
        v["failure"]
    );
    let steps = v["steps"].as_array().unwrap();
    assert!(
        !steps.is_empty()
            && steps[0]["error_norm"].as_f64().unwrap() > v["start_error_norm"].as_f64().unwrap()
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let header = text.lines().next().unwrap();
    for col in [
        "t",
        "phase",
        "q1",
        "hip_x",
        "ankle1_x",
        "ankle2_y",
        "com_y",
        "energy",
        "leg1_angle",
    ] {
        assert!(header.split(',').any(|c| c == col), "{col}");
    }
    assert!(text.lines().count() > 100);
    let (code, _, err) = stride(&["simulate", "--deviation", "-1%"]);
    assert_ne!(code, 0);
    assert!(err.contains("non-negative"), "{err}");
}

#[test]
fn lqr_commands_report_their_interface_fields() {
    let v = json(&["lqr", "--deviation", "0.1%", "--steps", "5", "--json"]);
    for f in ["settings", "k", "steps", "failure"] {
        assert!(v.get(f).is_some(), "missing {f}");
    }
    let steps = v["steps"].as_array().unwrap();
    assert_eq!(steps.len(), 5);
    assert!(
        steps[4]["touchdown_error_norm"].as_f64().unwrap()
            < steps[0]["touchdown_error_norm"].as_f64().unwrap()
    );
    assert_eq!(steps[0]["u"].as_array().unwrap().len(), 3);
    let (code, _, err) = stride(&["lqr", "--q", "1,2"]);
    assert_eq!(code, 2);
    assert!(err.contains("q needs 5 weights"), "{err}");
}

#[test]
fn non_physical_parameter_overrides_are_refused() {
    for args in [
        &[
            "dynamics", "--param", "m=0", "--q", "1,1,1", "--qd", "0,0,0",
        ][..],
        &["gait", "--param", "a=-0.5"][..],
        &["ftc", "--plant-param", "m_h=0"][..],
        &["simulate", "--steps", "0"][..],
    ] {
        let (code, _, err) = stride(args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(
            err.contains("not allowed") || err.contains("at least 1"),
            "{args:?}: {err}"
        );
    }
}

#[test]
fn bad_input_is_refused_with_its_limit_and_failed_runs_exit_non_zero() {
    for (args, phrase) in [
        (&["ftc", "--deviation", "4"][..], "would mean 400 %"),
        (&["ftc", "--deviation", "1e300%"][..], "at most 100 %"),
        (
            &["ftc", "--direction", "random", "--samples", "100000000"][..],
            "--samples must lie in 1..=10000",
        ),
        (
            &["threshold", "--resolution", "1e-300"][..],
            "--resolution >= 0.00001%",
        ),
        (
            &["lqr", "--steps", "100000000"][..],
            "--steps must be at least 1 and at most 10000",
        ),
        (
            &["lqr", "--intervals", "1000000"][..],
            "--intervals must lie in 1..=50",
        ),
        (
            &["gaits", "--step", "inf"][..],
            "--step must lie in [0.01, 5]",
        ),
        (
            &["gaits", "--step", "1e-9"][..],
            "--step must lie in [0.01, 5]",
        ),
        (&["gait", "--speed", "-1"][..], "--speed must be"),
        (
            &["ftc", "--foot", "inf"][..],
            "--foot must be positive and finite",
        ),
        (
            &["dynamics", "--q", "1,1,1", "--qd", "1e200,0,0", "--json"][..],
            "overflow the energies",
        ),
        (
            &[
                "dynamics", "--q", "1,1,1", "--qd", "0,0,0", "--param", "a=1e300", "--json",
            ][..],
            "outside the range",
        ),
    ] {
        let (code, _, err) = stride(args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(phrase), "{args:?}: {err}");
    }
    // a lost contact ends an ftc run unless asked to go on, and the output says which
    let (code, _, err) = stride(&["ftc", "--deviation", "8%", "--foot", "1000", "--steps", "1"]);
    assert_eq!(code, 2);
    assert!(err.contains("the contact was lost in stance 1"), "{err}");
    let v = json(&[
        "ftc",
        "--deviation",
        "8%",
        "--foot",
        "1000",
        "--steps",
        "1",
        "--ignore-contact",
        "--json",
    ]);
    assert_eq!(v["settings"]["ignore_contact"], true);
    assert_eq!(v["steps"][0]["contact_feasible"], false);
    assert!(v["failure"].is_null());
}

#[test]
fn a_failed_write_to_standard_output_is_an_error() {
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .expect("/dev/full");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_stride"))
        .args(["models", "--json"])
        .stdout(full)
        .output()
        .expect("run stride");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot write to standard output"));
}

#[test]
fn equations_print_phases_and_events_as_latex_or_json() {
    let (code, out, err) = stride(&["equations", "--phase", "stance", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["coordinates"], serde_json::json!(["q1", "q2", "b"]));
    assert!(v["latex"]["M"]
        .as_str()
        .unwrap()
        .starts_with("\\begin{bmatrix}"));
    // the touchdown: its guard, the relabeling and both momentum matrices, one row per law
    let (code, out, err) = stride(&["equations", "--phase", "touchdown", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["conserved"].as_array().unwrap().len(), 3);
    let a_minus = v["latex"]["a_minus"].as_str().unwrap();
    assert_eq!(a_minus.matches("\\\\").count(), 2, "three rows: {a_minus}");
    assert!(v["latex"]["q_plus"]
        .as_str()
        .unwrap()
        .contains("q_{1} + q_{2}"));
    let (code, out, err) = stride(&["equations", "--phase", "takeoff"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("guard = -b_{0} + b"), "{out}");
    assert!(out.contains("\\dot q^+ = "), "{out}");
    let (code, _, err) = stride(&["equations", "--phase", "swing"]);
    assert_eq!(code, 2);
    assert!(
        err.contains("no phase or event `swing`") && err.contains("touchdown"),
        "{err}"
    );
}

#[test]
fn optimize_json_names_the_gait_s_margins_and_how_it_was_found() {
    let v = json(&["optimize", "--speed", "3.5", "--passive-flight", "--json"]);
    assert_eq!(v["reached_target"], true);
    let g = &v["gait"];
    for f in [
        "speed",
        "residual",
        "cost",
        "cost_function",
        "cost_of_transport",
        "min_normal_force",
        "max_abs_zmp",
        "max_input_ratio",
        "min_leg_length",
        "x",
        "schedule",
        "multipliers",
        "found",
    ] {
        assert!(g.get(f).is_some(), "missing {f}");
    }
    assert!((g["speed"].as_f64().unwrap() - 3.5).abs() < 1e-8);
    assert!(g["residual"].as_f64().unwrap() < 1e-8);
    assert!(g["found"]["kkt_residual"].as_f64().unwrap() <= 1e-6);
    // N ≥ 5 % of the 196 N weight and the ZMP on the 0.25 m foot
    assert!(g["min_normal_force"].as_f64().unwrap() >= 0.05 * 196.0 * (1.0 - 1e-6));
    assert!(g["max_abs_zmp"].as_f64().unwrap() <= 0.125 * (1.0 + 1e-6));
    // no number is null (a quantity that does not apply is left out)
    for (k, x) in g.as_object().unwrap() {
        assert!(!x.is_null(), "{k} is null");
    }
    // the passive flight's input is zero
    assert!(g["peak_flight_inputs"]
        .as_array()
        .unwrap()
        .iter()
        .all(|p| p.as_f64() == Some(0.0)));
}

#[test]
fn optimize_refuses_bad_input_with_exit_status_2() {
    for (args, phrase) in [
        (vec!["optimize", "--speed", "-1"], "--speed must lie in"),
        (
            vec!["optimize", "--speed", "3", "--nodes", "1"],
            "--nodes must lie in",
        ),
        (
            vec!["optimize", "--speed", "3", "--model", "nope"],
            "unknown model `nope`",
        ),
        (
            vec!["optimize", "--speed", "3", "--param", "nosuch=1"],
            "unknown parameter `nosuch`",
        ),
        (
            vec!["optimize", "--speed", "3", "--cost", "speed"],
            "invalid value 'speed' for '--cost",
        ),
        (
            vec![
                "optimize",
                "--speed",
                "3",
                "--from",
                "/nonexistent/gait.json",
            ],
            "--from /nonexistent/gait.json",
        ),
    ] {
        let (code, _, err) = stride(&args);
        assert_eq!(code, 2, "{args:?}");
        assert!(err.contains(phrase), "{args:?}: {err}");
    }
}

#[test]
fn optimize_starts_from_its_own_gait_file() {
    let v = json(&["optimize", "--speed", "3.5", "--passive-flight", "--json"]);
    let dir = std::env::temp_dir().join(format!("stride-optimize-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("gait.json");
    std::fs::write(&file, serde_json::to_string(&v).unwrap()).unwrap();
    let w = json(&[
        "optimize",
        "--speed",
        "3.6",
        "--passive-flight",
        "--json",
        "--from",
        file.to_str().unwrap(),
    ]);
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(w["reached_target"], true);
    assert!((w["gait"]["speed"].as_f64().unwrap() - 3.6).abs() < 1e-8);
}
