//! The constrained stance controller on the paper's robot: every sample keeps the constraints
//! it claims (and how far the dense trajectory strays between samples), the QP's affine
//! ground force against the plant's, loose constraints give back the finite-time law, and
//! infeasible, unsolvable and refused cases are typed.

use nalgebra::SVector;
use std::sync::OnceLock;
use stride::control::constrained::{
    run_constrained, Constrained, ConstrainedController, QpSolver, SampleError, SampleRecord,
    Settings, Violations,
};
use stride::experiments::controlled::FtcOptions;
use stride::models::telescopic_biped::{Hybrid as Biped, PoincareMap as BipedMap, Robot};
use stride::sim::deviation::{deviated_starts, Direction};
use stride::Robot as _;

type Setup = stride::experiments::controlled::Setup<Robot, 3, 3, 4, 1>;

fn setup() -> &'static Setup {
    static S: OnceLock<Setup> = OnceLock::new();
    S.get_or_init(|| {
        let entry = stride::catalog::find_model("telescopic_biped").unwrap();
        let o = FtcOptions::paper_case(0.0, 3);
        Setup::from_options(entry, &o).expect("default set-up")
    })
}

/// The controller's model as a simulator, and the simulated robot (contact check on).
fn robots() -> (Biped, Biped) {
    let s = setup();
    let belief = Biped::new(s.controller_model.clone()).without_contact_check();
    let plant = Biped::from_values(&s.plant_values).unwrap();
    (belief, plant)
}

/// Solver tolerance on each constraint, in its units (N m, N, N, fraction of the limit).
const SOLVER_TOL: f64 = 1e-6;

#[test]
fn every_sample_keeps_the_constraints_it_claims() {
    let s = setup();
    let (belief, plant) = robots();
    let map = BipedMap::new(&plant);
    let settings = Settings::with_foot(0.30);
    let dir = Direction::Random {
        seed: 7,
        samples: 4,
    };
    let mut completed = 0;
    let mut samples = 0;
    let mut zmp_bound = 0;
    let mut between = Violations::NONE;
    for p in [0.01, 0.03] {
        for x0 in deviated_starts(&s.gait.x, p, &dir) {
            let run = run_constrained(
                &map,
                &ConstrainedController {
                    belief: &belief,
                    reference: &s.reference,
                    gains: &s.gains,
                    settings: &settings,
                },
                &x0,
                &s.gait.x,
                3,
            )
            .expect("the robot has an ankle torque");
            for (step, r) in &run.log {
                samples += 1;
                assert!(
                    r.violations.within(SOLVER_TOL),
                    "p = {p}, step {step}, t = {}: {:?}",
                    r.t,
                    r.violations
                );
                // the claim in the ZMP's own terms: inside the foot, N above its margin
                assert!(r.normal >= 0.05 * belief.total_mass() * belief.gravity() - 1e-6);
                let zmp = r.u[0] / r.normal;
                assert!(zmp.abs() <= 0.15 + 1e-6, "ZMP {zmp} m at t = {}", r.t);
                assert!(r.tangential.abs() <= 0.8 * r.normal + 1e-6);
                assert!(r.u.iter().all(|u| u.abs() <= 500.0 + 1e-6));
                assert!(r.u[0].abs() <= 50.0 + 1e-6 && r.u[1].abs() <= 50.0 + 1e-6);
                zmp_bound += r.binding.zmp as usize;
            }
            for st in &run.steps {
                between = between.worst(&st.between_samples);
            }
            match (&run.failure, &run.sample_error) {
                (None, _) => completed += 1,
                (Some(f), Some(e)) => {
                    assert_eq!(f.kind(), "no_input", "{f}");
                    println!("p = {p}: stance {} has no input: {e}", run.steps.len() + 1);
                }
                (Some(f), None) => println!("p = {p}: {f}"),
            }
        }
    }
    println!(
        "{samples} samples, the ZMP at the foot's edge at {zmp_bound}; worst between samples on the dense trajectory: ZMP moment {:.3e} N m, normal {:.3e} N, friction {:.3e} N, limit {:.3e}",
        between.zmp_moment, between.normal, between.friction, between.limit
    );
    assert!(completed >= 4, "only {completed} of 8 runs completed");
    assert!(
        zmp_bound > 0,
        "the ZMP constraint never bound: the test would not see it"
    );
}

#[test]
fn the_qp_ground_force_is_the_plants() {
    let s = setup();
    let (belief, plant) = robots();
    let map = BipedMap::new(&plant);
    let settings = Settings::with_foot(0.30);
    for x0 in deviated_starts(
        &s.gait.x,
        0.02,
        &Direction::Random {
            seed: 3,
            samples: 3,
        },
    ) {
        let (q, qd) = map.state(&x0);
        let c = Constrained::start(&s.reference, &belief, &s.gains, &settings, &q, &qd).unwrap();
        for t in [0.0, 0.01] {
            let r = c.solve(t, &q, &qd).expect("a solution at the stance start");
            // independently: the plant's accelerations under u, then m (J q̈ + J̇ q̇ + g)
            let n = plant.normal_force(&q, &qd, &r.u).unwrap();
            let qdd = plant.stance_acceleration(&q, &qd, &r.u).unwrap();
            let f = plant.ground_force(&q, &qd, &qdd);
            assert!(
                (r.normal - n).abs() < 1e-9 * (1.0 + n.abs()),
                "{} {n}",
                r.normal
            );
            assert!((r.tangential - f.x).abs() < 1e-9 * (1.0 + f.x.abs()));
            // and the law's input is the finite-time law's
            let law = c.law().signals(t, &q, &qd).u;
            assert!((r.u_law - law).amax() < 1e-9 * (1.0 + law.amax()));
        }
    }
}

#[test]
fn loose_constraints_give_the_finite_time_law() {
    let s = setup();
    let (belief, plant) = robots();
    let loose_plant = plant.without_contact_check();
    let map = BipedMap::new(&loose_plant);
    let mut settings = Settings::with_foot(10.0);
    settings.constraints.min_normal_fraction = -1.0;
    settings.constraints.friction = 10.0;
    settings.constraints.max_torque = 1e4;
    settings.constraints.max_force = 1e4;
    let x0 = &deviated_starts(&s.gait.x, 0.02, &Direction::Scale)[0];
    let run = run_constrained(
        &map,
        &ConstrainedController {
            belief: &belief,
            reference: &s.reference,
            gains: &s.gains,
            settings: &settings,
        },
        x0,
        &s.gait.x,
        2,
    )
    .unwrap();
    assert!(run.failure.is_none(), "{:?}", run.failure);
    let (mut feasible, mut worst) = (0usize, 0.0f64);
    for (_, r) in &run.log {
        // where the law's own input keeps the (loose) constraints, the QP returns it
        if r.law_violations.within(-1e-3) {
            feasible += 1;
            let d = (r.u - r.u_law).amax() / (1.0 + r.u_law.amax());
            worst = worst.max(d);
        }
    }
    println!(
        "{feasible} of {} samples with the law feasible; largest |u − u_law| / (1 + |u_law|) there: {worst:.2e}",
        run.log.len()
    );
    assert!(feasible as f64 >= 0.9 * run.log.len() as f64);
    assert!(worst < 1e-5, "{worst}");
    // the sampled law brings the robot back as the continuous one does, with the same peaks
    let last = run.steps.last().unwrap().touchdown_error_norm;
    assert!(last < 1e-3 * run.start_error_norm, "{last}");
    let ftc = s.run(&loose_plant, x0, 1);
    let (sampled, continuous) = (&run.steps[0].max_abs_inputs, &ftc.steps[0].max_abs_inputs);
    println!("peak inputs: sampled {sampled:?}, continuous {continuous:?}");
    for (a, b) in sampled.iter().zip(continuous) {
        assert!((a - b).abs() < 0.02 * b.abs() + 0.1, "{a} vs {b}");
    }
    // held for 1 ms the law chatters (its boundary-layer rate 2 190 /s times 1 ms exceeds 2)
    let slow = Settings {
        sample_period: 1e-3,
        ..settings
    };
    let run = run_constrained(
        &map,
        &ConstrainedController {
            belief: &belief,
            reference: &s.reference,
            gains: &s.gains,
            settings: &slow,
        },
        x0,
        &s.gait.x,
        1,
    )
    .unwrap();
    let leg = run.steps[0].max_abs_inputs[2];
    println!("held for 1 ms: peak leg force {leg:.1} N");
    assert!(leg > 5.0 * continuous[2], "{leg}");
}

#[test]
fn infeasible_and_unsolvable_samples_are_typed() {
    let s = setup();
    let (belief, plant) = robots();
    let map = BipedMap::new(&plant);
    let (q, qd) = map.state(&s.gait.x);
    // N at 90 % of the weight with 1 N of leg force cannot be had at touchdown
    let mut tight = Settings::with_foot(0.30);
    tight.constraints.min_normal_fraction = 0.9;
    tight.constraints.max_force = 1.0;
    let c = Constrained::start(&s.reference, &belief, &s.gains, &tight, &q, &qd).unwrap();
    match c.solve(0.0, &q, &qd) {
        Err(SampleError::Infeasible {
            t,
            status,
            relieved_by,
        }) => {
            assert_eq!(t, 0.0);
            assert!(status.contains("Infeasible"), "{status}");
            // dropping the limits makes it feasible; dropping the ZMP constraint does not
            println!("feasible without: {relieved_by:?}");
            assert!(
                relieved_by.contains(&"limit".to_string()),
                "{relieved_by:?}"
            );
            assert!(!relieved_by.contains(&"zmp".to_string()), "{relieved_by:?}");
        }
        other => panic!("expected Infeasible, got {other:?}"),
    }
    let run = run_constrained(
        &map,
        &ConstrainedController {
            belief: &belief,
            reference: &s.reference,
            gains: &s.gains,
            settings: &tight,
        },
        &s.gait.x,
        &s.gait.x,
        2,
    )
    .unwrap();
    let f = run.failure.expect("the run stops");
    assert_eq!(f.kind(), "no_input");
    assert!(f.describe().contains("no input keeps the ZMP"), "{f}");
    assert!(matches!(
        run.sample_error,
        Some(SampleError::Infeasible { .. })
    ));
    assert!(run.steps.is_empty());
    // one interior-point iteration is not enough: the solver's stop is typed too
    let mut short = Settings::with_foot(0.30);
    short.max_iterations = 1;
    short.solver = QpSolver::Clarabel;
    let c = Constrained::start(&s.reference, &belief, &s.gains, &short, &q, &qd).unwrap();
    match c.solve(0.0, &q, &qd) {
        Err(SampleError::SolverFailed { status, .. }) => {
            assert!(status.contains("MaxIterations"), "{status}")
        }
        other => panic!("expected SolverFailed, got {other:?}"),
    }
    // a non-finite state never reaches the solver
    let bad = q.map(|_| f64::NAN);
    let c = Constrained::start(&s.reference, &belief, &s.gains, &short, &q, &qd).unwrap();
    assert!(matches!(
        c.solve(0.0, &bad, &qd),
        Err(SampleError::NonFinite { .. })
    ));
}

#[test]
fn refused_robots_and_settings_have_messages() {
    let s = setup();
    let (belief, plant) = robots();
    let map = BipedMap::new(&plant);
    let (q, qd) = map.state(&s.gait.x);
    let no_ankle = stride::Roles {
        ankle_torque: None,
        ..Robot::ROLES
    };
    let e = Constrained::start_with_roles(
        &s.reference,
        &belief,
        &s.gains,
        &Settings::with_foot(0.3),
        &no_ankle,
        &q,
        &qd,
    )
    .err()
    .expect("refused")
    .to_string();
    assert!(
        e.contains("ankle_torque") && e.contains("telescopic_biped"),
        "{e}"
    );
    for (what, edit) in [
        (
            "foot length",
            (|s: &mut Settings| s.constraints.foot = -0.3) as fn(&mut Settings),
        ),
        ("friction", |s| s.constraints.friction = 0.0),
        ("sample period", |s| s.sample_period = 0.0),
        ("torque limit", |s| s.constraints.max_torque = f64::NAN),
        ("margin", |s| s.constraints.min_normal_fraction = 1.5),
    ] {
        let mut bad = Settings::with_foot(0.3);
        edit(&mut bad);
        let e = bad
            .validate()
            .err()
            .unwrap_or_else(|| panic!("{what} accepted"));
        assert!(!e.to_string().is_empty());
    }
}

/// The state at stance time `t` of the reference shifted to start at `(q0, q̇0)`: samples
/// along a stance from a deviated start.
fn shifted_reference(
    s: &Setup,
    (q0, qd0): (&SVector<f64, 3>, &SVector<f64, 3>),
    t: f64,
) -> (SVector<f64, 3>, SVector<f64, 3>) {
    let (q, qd, _) = s.reference.at(t);
    let (r0, rd0, _) = s.reference.at(0.0);
    (q + (q0 - r0), qd + (qd0 - rd0))
}

/// Two solves of the same sample agree: equal inputs to 1e-5 (relative), or the same kind of
/// error. Returns both records where both solved.
fn assert_same_sample(
    t: f64,
    names: (&str, &str),
    a: Result<SampleRecord<3>, SampleError>,
    b: Result<SampleRecord<3>, SampleError>,
) -> Option<(SampleRecord<3>, SampleRecord<3>)> {
    match (a, b) {
        (Ok(x), Ok(y)) => {
            let scale = y.u.norm().max(1.0);
            assert!(
                (x.u - y.u).norm() <= 1e-5 * scale,
                "t = {t}: {} {:?}, {} {:?}",
                names.0,
                x.u,
                names.1,
                y.u
            );
            Some((x, y))
        }
        (Err(x), Err(y)) => {
            assert_eq!(
                std::mem::discriminant(&x),
                std::mem::discriminant(&y),
                "t = {t}: {x:?} against {y:?}"
            );
            None
        }
        (x, y) => panic!("t = {t}: {} {x:?}, {} {y:?}", names.0, names.1),
    }
}

#[test]
fn the_active_set_solver_gives_what_clarabel_gives() {
    // along stances from 3 % and 6 % with a short foot (so that the ZMP rows bind), every
    // sample's input from the active-set method equals Clarabel's to Clarabel's tolerance,
    // and the same samples fail the same way
    let s = setup();
    let (belief, plant) = robots();
    let map = BipedMap::new(&plant);
    let active = Settings::with_foot(0.10);
    let interior = Settings {
        solver: QpSolver::Clarabel,
        ..active
    };
    let (mut compared, mut binding) = (0, 0);
    for size in [0.03, 0.06] {
        let x0 = stride::sim::deviation::deviate_along(&s.gait.x, size);
        let (q0, qd0) = map.state(&x0);
        let a = Constrained::start(&s.reference, &belief, &s.gains, &active, &q0, &qd0).unwrap();
        let b = Constrained::start(&s.reference, &belief, &s.gains, &interior, &q0, &qd0).unwrap();
        for k in 0..40 {
            let t = 0.005 * k as f64;
            let (q, qd) = shifted_reference(s, (&q0, &qd0), t);
            let solved = (a.solve(t, &q, &qd), b.solve(t, &q, &qd));
            if let Some((x, y)) =
                assert_same_sample(t, ("active set", "Clarabel"), solved.0, solved.1)
            {
                compared += 1;
                binding += (x.binding.zmp || x.binding.normal || x.binding.friction) as usize;
                assert_eq!(x.binding, y.binding, "t = {t}");
            }
        }
    }
    assert!(
        compared >= 40 && binding >= 5,
        "{compared} solved, {binding} binding"
    );
}

#[test]
fn a_reused_solver_gives_what_a_fresh_one_gives() {
    // the full QP's solver is set up at a stance's first sample and then given each later
    // sample's data; along a passive stance from 3 %, every sample's input equals that of a
    // controller that solves the same sample first (a fresh solver), to the solver's tolerance
    let s = setup();
    let (belief, plant) = robots();
    let map = BipedMap::new(&plant);
    let settings = Settings {
        solver: QpSolver::Clarabel,
        ..Settings::with_foot(0.30)
    };
    let x0 = stride::sim::deviation::deviate_along(&s.gait.x, 0.03);
    let (q0, qd0) = map.state(&x0);
    let reused = Constrained::start(&s.reference, &belief, &s.gains, &settings, &q0, &qd0).unwrap();
    let mut compared = 0;
    for k in 0..40 {
        let t = 0.005 * k as f64;
        let (q, qd) = shifted_reference(s, (&q0, &qd0), t);
        let fresh =
            Constrained::start(&s.reference, &belief, &s.gains, &settings, &q0, &qd0).unwrap();
        let solved = (reused.solve(t, &q, &qd), fresh.solve(t, &q, &qd));
        if assert_same_sample(t, ("reused", "fresh"), solved.0, solved.1).is_some() {
            compared += 1;
        }
    }
    assert!(compared >= 20, "only {compared} samples solved");
}

#[test]
fn the_regions_command_runs_with_either_qp_solver_to_the_same_table() {
    use crate::common::stride;
    let fractions = |extra: &[&str]| -> (Vec<f64>, String) {
        let mut args = vec![
            "regions",
            "--sizes",
            "2,5",
            "--directions",
            "2",
            "--feet",
            "0.25",
            "--steps",
            "3",
            "--json",
        ];
        args.extend_from_slice(extra);
        let (code, out, err) = stride(&args);
        assert_eq!(code, 0, "{err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        let rows = v["rows"].as_array().unwrap();
        let f = rows
            .iter()
            .map(|r| r["fraction"].as_f64().unwrap())
            .collect();
        (f, v["constrained_settings"]["solver"].to_string())
    };
    let (active, a_name) = fractions(&[]);
    let (interior, c_name) = fractions(&["--qp", "clarabel"]);
    assert_eq!(active, interior);
    assert_eq!(
        (a_name.as_str(), c_name.as_str()),
        ("\"active_set\"", "\"clarabel\"")
    );
}
