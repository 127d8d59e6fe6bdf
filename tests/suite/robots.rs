//! Every running robot in `model/`, through the generic robot bundle: a passive gait that is
//! periodic and conserves energy, a step whose events are located on their guards and whose
//! phases conserve energy, the CLI's `gait`, `gaits` and `simulate` on each model, and gait
//! search over a grid of parameter edits of the paper's robot, cross-checked by continuation.

use crate::common;
use common::stride;
use stride::gaits::poincare::{PoincareMap, SearchOptions};
use stride::model::phase::Event;
use stride::model::registry::ModelEntry;
use stride::model::robot::{Robot, RobotVisitor};
use stride::sim::hybrid::Hybrid;

/// What one robot's checks found, or what failed.
struct Checks;

impl RobotVisitor for Checks {
    type Output = Result<String, String>;
    fn visit<
        R: Robot<NS, US, NF, UF>,
        const NS: usize,
        const US: usize,
        const NF: usize,
        const UF: usize,
    >(
        self,
        entry: &'static ModelEntry,
    ) -> Self::Output {
        let robot = Hybrid::<R, NS, US, NF, UF>::from_values(entry.param_defaults)
            .ok_or("parameters")?
            .without_contact_check();
        let map = PoincareMap::new(&robot);
        let opts = SearchOptions::default();
        if !R::ROLES.passive_gait {
            // a robot declared without a passive gait: refused at once, and it still runs
            // from its touchdown pose with every event located and energy kept in each phase
            let e = map
                .default_gait(&opts)
                .expect_err("declared without a gait");
            if !e.declared_none {
                return Err(format!("{}: {e}", entry.name));
            }
            let x = map
                .pose_start(R::ROLES.default_speed.unwrap_or(0.0), 0.2)
                .ok_or("pose")?;
            let (q, qd) = map.state(&x);
            step_is_located_and_conservative(&robot, q, qd, entry.name)?;
            return Ok(format!("{} (no passive gait, pose step)", entry.name));
        }
        let g = map
            .default_gait(&opts)
            .map_err(|e| format!("{}: {e}", entry.name))?;
        // periodic: P(x*) = x*
        let s = map.apply(&g.x).map_err(|f| f.to_string())?;
        let err = stride::sim::deviation::dist(&s.x_next, &g.x);
        if err > 1e-7 {
            return Err(format!("{}: |P(x*) - x*| = {err:e}", entry.name));
        }
        // a passive gait loses no energy over its step
        let de = (s.energy_end - s.energy_start).abs() / s.energy_start.abs().max(1.0);
        if de > 1e-7 {
            return Err(format!(
                "{}: energy changes by {de:e} over the step",
                entry.name
            ));
        }
        // energy is a family parameter: one multiplier at 1
        if !g
            .multipliers
            .iter()
            .any(|(re, im)| (re - 1.0).abs() < 1e-4 && im.abs() < 1e-4)
        {
            return Err(format!(
                "{}: no multiplier at 1: {:?}",
                entry.name, g.multipliers
            ));
        }
        // the variational ∂P/∂x and ∂v/∂x agree with central differences
        let (jv, dvv, _) = map.variational_jacobian(&g.x).map_err(|f| f.to_string())?;
        let (jc, dvc, _) = map.jacobian(&g.x, 1e-6).map_err(|f| f.to_string())?;
        let scale = jc.amax().max(dvc.amax());
        let gap = (&jv - &jc).amax().max((&dvv - &dvc).amax()) / scale;
        if gap > 1e-6 {
            return Err(format!(
                "{}: variational and central-difference Jacobians differ by {gap:e}",
                entry.name
            ));
        }
        let (q, qd) = map.state(&g.x);
        step_is_located_and_conservative(&robot, q, qd, entry.name)?;
        Ok(format!("{} {:.3} m/s", entry.name, g.step.speed))
    }
}

/// One passive step from `(q, qd)`: its events lie on their guards, and each phase (and the
/// continuous takeoff) conserves energy.
fn step_is_located_and_conservative<
    R: Robot<NS, US, NF, UF>,
    const NS: usize,
    const US: usize,
    const NF: usize,
    const UF: usize,
>(
    robot: &Hybrid<R, NS, US, NF, UF>,
    q: nalgebra::SVector<f64, NS>,
    qd: nalgebra::SVector<f64, NS>,
    name: &str,
) -> Result<(), String> {
    let st = robot
        .passive_step(q, qd)
        .map_err(|f| format!("{name}: {f}"))?;
    let (qs, qds) = st.takeoff_stance;
    let (qf, qdf) = st.takeoff_flight;
    let (qt, qdt) = st.touchdown_flight;
    let to = R::Takeoff::guard(&robot.model, &qs, &qds).abs();
    let td = R::Touchdown::guard(&robot.model, &qt, &qdt).abs();
    if to > 1e-9 || td > 1e-9 {
        return Err(format!("{name}: guards at their events {to:e}, {td:e}"));
    }
    let e_stance = [robot.stance_energy(&q, &qd), robot.stance_energy(&qs, &qds)];
    let e_flight = [
        robot.flight_energy(&qf, &qdf),
        robot.flight_energy(&qt, &qdt),
    ];
    for (what, a, b) in [
        ("stance", e_stance[0], e_stance[1]),
        ("takeoff", e_stance[1], e_flight[0]),
        ("flight", e_flight[0], e_flight[1]),
    ] {
        if (a - b).abs() > 1e-7 * a.abs().max(1.0) {
            return Err(format!("{name}: {what} energy {a} -> {b}"));
        }
    }
    Ok(())
}

#[test]
fn every_running_robot_has_a_periodic_gait_with_conserved_energy_and_located_events() {
    assert!(stride::models::ROBOTS.len() >= 3);
    for name in stride::models::ROBOTS {
        let r = stride::models::visit_robot(name, Checks)
            .unwrap_or_else(|_| panic!("{name} is not a robot"));
        r.unwrap();
    }
}

#[test]
fn gait_gaits_and_simulate_run_on_every_model() {
    for name in stride::models::ROBOTS {
        let (code, out, err) = stride(&["gait", "--model", name, "--json"]);
        if code != 0 && err.contains("declares that this robot has no passive gait") {
            // it still simulates from its pose: one step or more, and a sentence on failure
            let (code, out, err) = stride(&[
                "simulate", "--model", name, "--start", "pose", "--steps", "3", "--json",
            ]);
            let v: serde_json::Value = serde_json::from_str(&out).unwrap();
            assert_eq!(v["settings"]["start"]["pose"]["lean"], 0.2);
            assert!(
                code == 0 || (code == 2 && err.contains("the run failed after")),
                "simulate --start pose --model {name}: {code} {err}"
            );
            continue;
        }
        assert_eq!(code, 0, "gait --model {name}: {err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert_eq!(v["settings"]["model"], *name);
        let (code, _, err) = stride(&["simulate", "--model", name, "--steps", "3"]);
        assert_eq!(code, 0, "simulate --model {name}: {err}");
    }
    let (code, _, err) = stride(&["simulate", "--model", "kneed_runner"]);
    assert_eq!(code, 2);
    assert!(err.contains("--start pose"), "{err}");
    let (code, out, err) = stride(&["gaits", "--model", "torso_biped", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let r = v["range"].as_array().unwrap();
    assert!(r[0].as_f64().unwrap() < r[1].as_f64().unwrap(), "{r:?}");
    assert!(v["gaits"].as_array().unwrap().len() > 3);
    let (code, _, err) = stride(&["gait", "--model", "no_such_robot"]);
    assert_eq!(code, 2);
    assert!(
        err.contains("unknown model") && err.contains("telescopic_biped"),
        "{err}"
    );
}

/// The paper's robot with one parameter set to `value`.
fn edited(name: &str, value: f64) -> stride::models::telescopic_biped::Hybrid {
    let entry = stride::catalog::find_model("telescopic_biped").unwrap();
    let values = entry.params_with(&[(name.to_string(), value)]).unwrap();
    stride::models::telescopic_biped::Hybrid::from_values(&values)
        .unwrap()
        .without_contact_check()
}

#[test]
fn gait_search_survives_parameter_edits() {
    use rayon::prelude::*;
    let d = stride::models::telescopic_biped::Params::default();
    let edits: Vec<(&str, f64)> = vec![
        ("k", 500.0),
        ("k", 2000.0),
        ("k", 30000.0),
        ("m_h", 0.5 * d.m_h),
        ("m_h", 1.5 * d.m_h),
        ("m", 0.5 * d.m),
        ("m", 1.5 * d.m),
        ("a", 0.8 * d.a),
        ("a", 1.2 * d.a),
        ("b0", 0.8 * d.b0),
        ("b0", 1.2 * d.b0),
    ];
    let outcomes: Vec<String> = edits
        .par_iter()
        .map(|&(name, value)| {
            let robot = edited(name, value);
            let map = PoincareMap::new(&robot);
            match map.default_gait(&SearchOptions::default()) {
                Ok(g) => {
                    let s = map.apply(&g.x).unwrap();
                    let err = stride::sim::deviation::dist(&s.x_next, &g.x);
                    assert!(err < 1e-7, "{name}={value}: |P(x*) - x*| = {err:e}");
                    format!("{name}={value}: gait at {:.3} m/s", g.step.speed)
                }
                Err(e) => {
                    // no gait: the search says plainly what it searched
                    assert!(!e.searched.is_empty(), "{name}={value}: {e}");
                    assert!(e.to_string().contains("m/s"), "{e}");
                    format!("{name}={value}: {e}")
                }
            }
        })
        .collect();
    let found = outcomes.iter().filter(|o| o.contains("gait at")).count();
    assert!(found >= 8, "{outcomes:#?}");
}

#[test]
fn a_gait_after_a_parameter_edit_is_the_one_continued_from_the_default_robot() {
    let opts = SearchOptions::default();
    let base = edited("k", 1000.0);
    let map = PoincareMap::new(&base);
    let mut g = map.gait_at(3.0, &opts).unwrap();
    // continuation in k at 3 m/s: each robot's gait from the previous one's fixed point
    for k in [1100.0, 1200.0, 1300.0] {
        let robot = edited("k", k);
        g = PoincareMap::new(&robot)
            .find_gait(3.0, &g.x, &opts)
            .unwrap();
    }
    let target = edited("k", 1300.0);
    let direct = PoincareMap::new(&target).gait_at(3.0, &opts).unwrap();
    let d = stride::sim::deviation::dist(&direct.x, &g.x);
    assert!(d < 1e-6, "continued {:?} vs direct {:?}", g.x, direct.x);
}

#[test]
fn the_controllers_run_on_another_robot_and_say_when_they_cannot() {
    let (code, out, err) = stride(&[
        "ftc",
        "--model",
        "torso_biped",
        "--deviation",
        "1%",
        "--steps",
        "2",
        "--foot",
        "10",
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["settings"]["model"], "torso_biped");
    let steps = v["steps"].as_array().unwrap();
    assert_eq!(steps.len(), 2);
    assert_eq!(steps[0]["converged"], true);
    assert!(
        steps[0]["max_abs_tau1"].as_f64().unwrap() > 1.0,
        "the ankle works: {}",
        steps[0]
    );
    let (code, out, err) = stride(&[
        "lqr",
        "--model",
        "torso_biped",
        "--deviation",
        "0.1%",
        "--steps",
        "5",
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let e: Vec<f64> = v["steps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["touchdown_error_norm"].as_f64().unwrap())
        .collect();
    assert!(e[4] < 0.1 * e[0], "{e:?}");
    assert_eq!(
        v["u_names"],
        serde_json::json!([
            "tau_h1_stance",
            "tau_h2_stance",
            "F1_stance",
            "tau_h1_flight",
            "tau_h2_flight"
        ])
    );
    // the hopper's leg force cannot stop it falling over: a typed refusal, not a run
    let (code, _, err) = stride(&["lqr", "--model", "spring_mass_hopper", "--steps", "3"]);
    assert_eq!(code, 2);
    assert!(err.contains("not stabilizable"), "{err}");
    // the paper's controller from 4 % leaves the 0.25 m foot: a sentence and a non-zero exit
    let (code, _, err) = stride(&["ftc", "--steps", "1"]);
    assert_ne!(code, 0);
    assert!(
        err.contains("the ZMP left the 0.25 m foot in stance 1"),
        "{err}"
    );
}

#[test]
fn the_equations_of_the_bodies_models_show_their_inertias() {
    // the torso's inertia about its centre enters M with the parallel-axis term m d²
    let (code, out, err) = stride(&["equations", "--model", "torso_biped", "--latex"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("M = "), "{out}");
    assert!(out.contains("I_{t} + m_{t} d_{t}^{2}"), "{out}");
    // the kneed runner's flight has 7 coordinates, and its links' inertias appear in M
    let (code, out, err) = stride(&[
        "equations",
        "--model",
        "kneed_runner",
        "--phase",
        "flight",
        "--latex",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("q = [q1, c1, q2, c2, q3, x_cm, y_cm]"),
        "{}",
        &out[..200.min(out.len())]
    );
    for inertia in ["I_{t}", "I_{1}", "I_{2}"] {
        assert!(
            out.contains(inertia),
            "{inertia} missing from the kneed runner's M"
        );
    }
}

#[test]
fn design_finds_parameter_values_whose_gait_runs_at_the_target_speed() {
    let dir = std::env::temp_dir().join(format!("stride-design-{}", std::process::id()));
    // the paper's robot at 3 m/s with k free around its value: every gait returned is
    // periodic at the target speed with the parameter value returned (checked here by a
    // fresh step of a robot built with that value)
    let (code, out, err) = stride(&[
        "design",
        "--speed",
        "3",
        "--free",
        "k",
        "--range",
        "k=950..1050",
        "--points",
        "2",
        "--json",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let points = v["points"].as_array().unwrap();
    assert_eq!(points.len(), 2);
    for p in points {
        let k = p["values"][0].as_f64().unwrap();
        let x: Vec<f64> = p["gait"]["x"]
            .as_array()
            .unwrap_or_else(|| panic!("no gait at k = {k}: {p}"))
            .iter()
            .map(|c| c.as_f64().unwrap())
            .collect();
        let robot = edited("k", k).without_contact_check();
        let map = PoincareMap::new(&robot);
        let s = map.apply(&x).unwrap();
        assert!(
            stride::sim::deviation::dist(&s.x_next, &x) < 1e-7,
            "k = {k}"
        );
        assert!((s.speed - 3.0).abs() < 1e-6, "k = {k}: {} m/s", s.speed);
    }
    // the map: one CSV row per point, the figure as SVG and PNG
    let csv = std::fs::read_to_string(dir.join("design.csv")).unwrap();
    assert!(csv.starts_with("k,slowest_m_s,fastest_m_s,"), "{csv}");
    assert_eq!(csv.lines().count(), 3, "{csv}");
    assert!(csv.lines().skip(1).all(|l| l.contains(",true,")), "{csv}");
    for f in ["design_map.svg", "design_map.png"] {
        assert!(std::fs::metadata(dir.join(f)).unwrap().len() > 1000, "{f}");
    }
    // a stiff spring: the seeds find only hops in place, and the gait at 1 m/s lies on the
    // family of running gaits that branches off them (followed along its curve)
    let (code, out, err) = stride(&[
        "design",
        "--speed",
        "1",
        "--free",
        "k",
        "--range",
        "k=5000..5000",
        "--points",
        "1",
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let p = &v["points"][0];
    assert_eq!(p["branch"], "branch_point", "{p}");
    assert_eq!(p["family"]["range"][1].as_f64(), Some(0.0), "{p}");
    let x: Vec<f64> = p["gait"]["x"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_f64().unwrap())
        .collect();
    let robot = edited("k", 5000.0).without_contact_check();
    let s = PoincareMap::new(&robot).apply(&x).unwrap();
    assert!(stride::sim::deviation::dist(&s.x_next, &x) < 1e-7);
    assert!((s.speed - 1.0).abs() < 1e-6, "{} m/s", s.speed);
    // an unreachable target is a sentence and a non-zero exit, with what was searched
    let (code, _, err) = stride(&[
        "design",
        "--speed",
        "30",
        "--free",
        "k",
        "--range",
        "k=900..1100",
        "--points",
        "1",
    ]);
    assert_eq!(code, 2);
    assert!(
        err.contains("no point of k in 900..1100 (1 in all) has a passive gait at 30 m/s")
            && err.contains("the fastest family reached")
            && err.contains("no other branch at 30 m/s from 16 seeds with short and long flights"),
        "{err}"
    );
    let (code, _, err) = stride(&[
        "design", "--speed", "3", "--free", "kk", "--range", "kk=1..2",
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("unknown parameter `kk`"), "{err}");
}
