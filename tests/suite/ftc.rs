//! The finite-time controller: eq. (19), gain independence under an exact model, the role of
//! the gains under model error, the ZMP formula, recovery where the passive robot fails, and
//! refused options.

use nalgebra::Vector3;
use std::sync::OnceLock;
use stride::control::ftc::{ground_reaction, Cubic, FiniteTime, Gains};
use stride::experiments::controlled::FtcOptions;
use stride::models::telescopic_biped::{stance, Params};
use stride::models::telescopic_biped::{
    Hybrid as Biped, Model, PoincareMap as BipedMap, Robot, Trajectory as BipedTrajectory,
};
use stride::sim::deviation::deviate_along;

type Setup = stride::experiments::controlled::Setup<Robot, 3, 3, 4, 1>;

fn entry() -> &'static stride::model::registry::ModelEntry {
    stride::catalog::find_model("telescopic_biped").unwrap()
}

fn options() -> FtcOptions {
    FtcOptions::paper_case(0.04, 3)
}

fn setup() -> &'static Setup {
    static S: OnceLock<Setup> = OnceLock::new();
    S.get_or_init(|| Setup::from_options(entry(), &options()).expect("default set-up"))
}

#[test]
fn eq_19_holds_at_every_stance_start() {
    let s = setup();
    let model = s.controller_model.clone();
    for p in [0.0, 0.01, 0.04, 0.08] {
        let x0 = deviate_along(&s.gait.x, p);
        let map_robot = s.plant();
        let map = BipedMap::new(&map_robot);
        let (q, qd) = map.state(&x0);
        let c = FiniteTime::start(&s.reference, &model, &s.gains, &q, &qd);
        let sig = c.signals(0.0, &q, &qd);
        assert!(sig.s.norm() < 1e-12, "s(0) = {}", sig.s);
        assert!(sig.w.norm() < 1e-12, "w(0) = {}", sig.w);
        assert!((sig.v - sig.q_err).norm() < 1e-12, "v(0) = q̃(0)");
        let (_, vd, _) = c.desired_error(0.0);
        assert!((vd - sig.qd_err).norm() < 1e-12, "v̇(0) = q̃̇(0)");
        // v reaches zero with zero slope at T_cs
        let (v, vd, _) = c.desired_error(c.t_cs() * (1.0 - 1e-12));
        assert!(
            v.norm() < 1e-9 && vd.norm() < 1e-6,
            "v(T_cs) = {v}, v̇ = {vd}"
        );
    }
    // the zero-slope reading breaks s(0) = 0 whenever the velocity error is not zero
    let gains = Gains {
        cubic: Cubic::ZeroSlope,
        ..s.gains.clone()
    };
    let x0 = deviate_along(&s.gait.x, 0.04);
    let robot = s.plant();
    let map = BipedMap::new(&robot);
    let (q, qd) = map.state(&x0);
    let c = FiniteTime::start(&s.reference, &model, &gains, &q, &qd);
    assert!(c.signals(0.0, &q, &qd).s.norm() > 1e-3);
}

#[test]
fn with_an_exact_model_the_gains_drop_out() {
    let s = setup();
    let robot = s.plant();
    let x0 = deviate_along(&s.gait.x, 0.04);
    let a = s.run(&robot, &x0, 3);
    let mut other = Setup::from_options(
        entry(),
        &FtcOptions {
            gains: vec![50.0, 60.0, 70.0, 80.0, 90.0, 100.0],
            ..options()
        },
    )
    .unwrap();
    other.gains.a_diag = vec![3.0, 4.0, 5.0];
    let b = other.run(&robot, &x0, 3);
    // A enters v's tracking only through s, which stays zero: the same trajectory
    for (x, y) in a.steps.iter().zip(&b.steps) {
        // the ZMP extreme is τ1/N near the N threshold, which amplifies integration noise
        assert!(
            (x.foot_length - y.foot_length).abs() < 1e-5 * x.foot_length + 1e-6,
            "{} vs {}",
            x.foot_length,
            y.foot_length
        );
        assert!(
            (x.max_abs_inputs[0] - y.max_abs_inputs[0]).abs() < 1e-5 * x.max_abs_inputs[0].max(1.0),
            "{:?} vs {:?}",
            x.max_abs_inputs,
            y.max_abs_inputs
        );
        assert!((x.touchdown_error_norm - y.touchdown_error_norm).abs() < 1e-8);
    }
    assert_eq!(a.steps.len(), 3);
    assert!(a.steps[0].converged, "tracking error below 1e-6 at T_cs");
}

#[test]
fn under_model_error_the_gains_matter() {
    let base = FtcOptions {
        plant_params: vec![("m".into(), 5.5)],
        deviation: 0.04,
        steps: 2,
        ..options()
    };
    let s1 = Setup::from_options(entry(), &base).unwrap();
    let s2 = Setup::from_options(
        entry(),
        &FtcOptions {
            gains: vec![20.0, 20.0, 20.0, 5.0, 5.0, 5.0],
            ..base.clone()
        },
    )
    .unwrap();
    let robot = s1.plant();
    let x0 = deviate_along(&s1.gait.x, 0.04);
    let (a, b) = (s1.run(&robot, &x0, 2), s2.run(&robot, &x0, 2));
    let (ea, eb) = (
        a.steps[0].position_error_at_takeoff,
        b.steps[0].position_error_at_takeoff,
    );
    assert!(ea > 1e-6, "a heavier thigh leaves an error: {ea}");
    assert!(
        (ea - eb).abs() > 1e-6 * ea.max(eb),
        "different gains, different tracking under model error: {ea} vs {eb}"
    );
}

#[test]
fn zmp_equals_ankle_torque_over_the_independent_ground_reaction() {
    // N and F_t from the CoM acceleration; the ankle torque from the control law; check the
    // moment balance of the massless foot about the ankle against a free-body computation:
    // the ground force on the leg equals m·a_cm − m·g, and its moment about the ankle equals τ1.
    let s = setup();
    let robot = s.plant();
    let model = s.controller_model.clone();
    let map = BipedMap::new(&robot);
    let x0 = deviate_along(&s.gait.x, 0.04);
    let (q0, qd0) = map.state(&x0);
    let c = FiniteTime::start(&s.reference, &model, &s.gains, &q0, &qd0);
    let (q, qd) = (q0, qd0);
    let sig = c.signals(0.02, &q, &qd);
    let qdd = robot.stance_acceleration(&q, &qd, &sig.u).unwrap();
    let (n, ft) = ground_reaction(&robot, &q, &qd, &qdd);
    // independent: the total moment of gravity and inertia of the point masses about the ankle
    // equals the moment of the ground force, which is τ1 transmitted by the foot (x_zmp·N = τ1)
    let masses = robot.model.point_masses();
    let mut moment = 0.0;
    for (i, m) in masses.iter().enumerate() {
        let k = stance::point(&robot.model, &q, &qd, i).unwrap();
        let a = k.jacobian * qdd + k.jdot_qd;
        let f = nalgebra::Vector2::new(m * a.x, m * (a.y + robot.gravity()));
        moment += k.position.x * f.y - k.position.y * f.x;
    }
    // moment of (rate of angular momentum + gravity) about the ankle = ground force moment,
    // with the ground force applied at (x_zmp, 0): x_zmp·N
    let x_zmp = sig.u[0] / n;
    assert!(
        (moment - x_zmp * n).abs() < 1e-8 * moment.abs().max(1.0),
        "moment {moment} vs τ1 {}",
        sig.u[0]
    );
    assert!(n > 0.0 && ft.is_finite());
}

#[test]
fn zero_deviation_needs_almost_no_input() {
    let s = setup();
    let robot = s.plant();
    let run = s.run(&robot, &s.gait.x, 2);
    for st in &run.steps {
        assert!(
            st.max_abs_inputs[0] < 1e-3
                && st.max_abs_inputs[1] < 1e-3
                && st.max_abs_inputs[2] < 1e-2,
            "{st:?}"
        );
        assert!(st.contact_feasible);
    }
}

#[test]
fn the_controller_keeps_a_gait_the_passive_robot_loses() {
    let s = setup();
    let x0 = deviate_along(&s.gait.x, 0.01);
    let passive_robot = Biped::new(Model::new(Params::default()));
    let pmap = BipedMap::new(&passive_robot);
    let mut traj = BipedTrajectory::new(&passive_robot.model, 0);
    let passive = stride::gaits::passive_run::run_passive(&pmap, &x0, &s.gait.x, 10, &mut traj);
    assert!(
        passive.failure.is_some(),
        "the passive robot falls from 1 %"
    );
    let robot = s.plant();
    let run = s.run(&robot, &x0, 10);
    assert!(run.failure.is_none(), "{:?}", run.failure);
    assert_eq!(
        run.steps.len(),
        10,
        "ten controlled steps without a step-size collapse"
    );
    assert!(run.steps.last().unwrap().touchdown_error_norm < 1e-6);
    assert!(
        run.steps[0].converged,
        "the 1 % case is on the reference by T_cs"
    );
    assert!(run.steps[0].position_error_at_t_cs < 1e-6);
}

#[test]
fn bad_options_are_refused_with_a_message() {
    let cases: Vec<(FtcOptions, &str)> = vec![
        (
            FtcOptions {
                gamma: 1.0,
                ..options()
            },
            "gamma",
        ),
        (
            FtcOptions {
                gamma: 0.0,
                ..options()
            },
            "gamma",
        ),
        (
            FtcOptions {
                t_cs: 0.0,
                ..options()
            },
            "T_cs",
        ),
        (
            FtcOptions {
                t_cs: 1.2,
                ..options()
            },
            "T_cs",
        ),
        (
            FtcOptions {
                gains: vec![1.0, 2.0],
                ..options()
            },
            "takes 6 values",
        ),
        (
            FtcOptions {
                gains: vec![1.0, 2.0, 3.0, 4.0, 5.0, -6.0],
                ..options()
            },
            "positive",
        ),
        (
            FtcOptions {
                direction: stride::sim::deviation::Direction::Axis(9),
                ..options()
            },
            "axis",
        ),
        (
            FtcOptions {
                plant_params: vec![("mass".into(), 1.0)],
                ..options()
            },
            "unknown parameter",
        ),
    ];
    for (o, key) in cases {
        match Setup::from_options(entry(), &o) {
            Ok(_) => panic!("accepted: {o:?}"),
            Err(e) => assert!(e.to_string().contains(key), "`{e}` should mention {key}"),
        }
    }
    // option strings are parsed before a set-up sees them
    let e = "linear".parse::<Cubic>().unwrap_err().to_string();
    assert!(e.contains("--cubic is paper or zero-slope"), "{e}");
    let e = stride::sim::deviation::parse_direction("diagonal", 1, 1)
        .unwrap_err()
        .to_string();
    assert!(e.contains("--direction is scale, axis:i or random"), "{e}");
    assert!(stride::sim::deviation::parse_deviation("-0.01").is_err());
    assert_eq!(stride::sim::deviation::parse_deviation("4%").unwrap(), 0.04);
    assert_eq!(
        stride::sim::deviation::parse_deviation("0.04").unwrap(),
        0.04
    );
    let _ = Vector3::<f64>::zeros();
}

#[test]
fn the_gain_search_is_no_worse_than_the_papers_gains_on_its_own_grid() {
    // a cheap configuration: one step, 100 ZMP samples, a small curve
    let o = FtcOptions {
        plant_params: vec![("m".into(), 5.5)],
        steps: 1,
        zmp_samples: Some(100),
        ..options()
    };
    let s = Setup::from_options(entry(), &o).unwrap();
    let r = stride::experiments::controlled::tune(&s, 0.04, 1, 30.0, 5.0, 5.0, &|_| {});
    assert!(
        r.best_foot_length <= r.paper_foot_length,
        "{} > {}",
        r.best_foot_length,
        r.paper_foot_length
    );
    assert_eq!(r.runs, 729 * 2 + 6 * 3);
    assert!(
        r.coarse_spread > 0.0,
        "under model error the objective depends on the gains"
    );
    assert_eq!(r.curves.len(), 18);
}

#[test]
fn pushes_and_kicks_disturb_the_robot_and_the_gains_then_matter() {
    // a 40 N forward push on the hip for 50 ms in the first stance, from the gait itself
    let pushed = FtcOptions {
        deviation: 0.0,
        push: vec![40.0, 0.05, 0.05, 1.0],
        steps: 3,
        ..options()
    };
    let s1 = Setup::from_options(entry(), &pushed).unwrap();
    let s2 = Setup::from_options(
        entry(),
        &FtcOptions {
            gains: vec![20.0, 20.0, 20.0, 5.0, 5.0, 5.0],
            ..pushed.clone()
        },
    )
    .unwrap();
    let robot = s1.plant();
    let (a, b) = (s1.run(&robot, &s1.gait.x, 3), s2.run(&robot, &s1.gait.x, 3));
    assert!(
        a.failure.is_none() && b.failure.is_none(),
        "{:?} {:?}",
        a.failure,
        b.failure
    );
    let (ea, eb) = (
        a.steps[0].position_error_at_takeoff,
        b.steps[0].position_error_at_takeoff,
    );
    assert!(
        ea > 1e-8 && eb > 1e-8,
        "the push leaves a tracking error: {ea}, {eb}"
    );
    assert!(
        (ea - eb).abs() > 0.1 * ea.min(eb),
        "the gains decide how much: {ea} vs {eb}"
    );
    assert!(
        a.steps[0].max_abs_inputs[0] > 1e-2,
        "the controller answers the push"
    );
    // a kick of the hip's forward velocity at the second touchdown
    let kicked = FtcOptions {
        deviation: 0.0,
        kick: vec![0.1, 2.0],
        steps: 3,
        ..options()
    };
    let s3 = Setup::from_options(entry(), &kicked).unwrap();
    let c = s3.run(&robot, &s3.gait.x, 3);
    assert!(c.failure.is_none(), "{:?}", c.failure);
    assert!(
        c.steps[0].max_abs_inputs[0] < 1e-3,
        "nothing happens before the kick"
    );
    assert!(
        c.steps[1].max_abs_inputs[0] > 1e-2,
        "the kicked stance needs the ankle: {}",
        c.steps[1].max_abs_inputs[0]
    );
    assert!(c.steps[1].converged, "and converges by T_cs");
    // refused disturbance options
    assert!(Setup::from_options(
        entry(),
        &FtcOptions {
            push: vec![40.0, 0.05],
            ..options()
        }
    )
    .is_err());
    assert!(Setup::from_options(
        entry(),
        &FtcOptions {
            push: vec![40.0, -0.1, 0.05],
            ..options()
        }
    )
    .is_err());
}

#[test]
fn the_stance_extremes_do_not_depend_on_the_integrator_or_the_sample_count() {
    // the extremes are refined between the samples (threshold crossings by bisection, peaks by
    // golden sections), so three methods with different steps, and 100 samples against 1000,
    // agree to what the integration error allows; the samples' own extremes only bound them
    use stride::numerics::integrate::Integrator;
    let base = setup();
    let x = deviate_along(&base.gait.x, 0.05);
    let mut reports = Vec::new();
    for (integrator, samples) in [
        (Integrator::Dp5, 1000),
        (Integrator::Dop853, 1000),
        (Integrator::Rodas5p, 1000),
        (Integrator::Dp5, 100),
    ] {
        let mut s = Setup::from_options(entry(), &options()).unwrap();
        s.zmp.samples = samples;
        let mut plant = s.plant();
        plant.integrator = integrator;
        let run = s.run(&plant, &x, 1);
        assert!(run.failure.is_none(), "{integrator:?}: {:?}", run.failure);
        let r = run.steps[0].clone();
        // the samples' extremes never exceed the refined ones
        let zs: Vec<f64> = run
            .samples
            .iter()
            .map(|p| p.zmp)
            .filter(|z| !z.is_nan())
            .collect();
        let sample_max = zs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let sample_min_n = run
            .samples
            .iter()
            .map(|p| p.normal)
            .fold(f64::INFINITY, f64::min);
        assert!(sample_max <= r.zmp_max && r.min_normal_force <= sample_min_n);
        reports.push((integrator, samples, r));
    }
    let (_, _, first) = &reports[0];
    assert!(
        first.foot_length > 0.5,
        "a 5 % start needs a long foot: {}",
        first.foot_length
    );
    for (integrator, samples, r) in &reports[1..] {
        // the interpolants carry the integration error, which the law's high gains amplify in u
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-5 * a.abs().max(1.0);
        assert!(
            close(r.foot_length, first.foot_length)
                && close(r.zmp_min, first.zmp_min)
                && close(r.min_normal_force, first.min_normal_force)
                && close(r.max_friction_coefficient, first.max_friction_coefficient)
                && r.max_abs_inputs
                    .iter()
                    .zip(&first.max_abs_inputs)
                    .all(|(a, b)| close(*a, *b)),
            "{integrator:?} with {samples} samples: {r:?} against DP5(4) with 1000: {first:?}"
        );
    }
}

/// `Hybrid::stance_jacobian` under `control` at (t, y) against central differences of
/// `Hybrid::stance_rhs`, entry by entry to `tol` relative (absolute below 1).
fn assert_stance_jacobian(
    plant: &Biped,
    control: &mut dyn stride::sim::hybrid::StanceControl<3, 3>,
    t: f64,
    y: &stride::numerics::integrate::State<3, 2>,
    tol: f64,
    what: &str,
) {
    let mut jac = nalgebra::DMatrix::zeros(6, 6);
    plant.stance_jacobian(control, t, y, &mut jac);
    for j in 0..6 {
        let h = 1e-6 * y[j].abs().max(1.0);
        let (mut yp, mut ym) = (*y, *y);
        yp[j] += h;
        ym[j] -= h;
        let fd =
            (plant.stance_rhs(control, t, &yp) - plant.stance_rhs(control, t, &ym)) / (2.0 * h);
        for i in 0..6 {
            assert!(
                (jac[(i, j)] - fd[i]).abs() <= tol * fd[i].abs().max(1.0),
                "t = {t}, {what}: ∂f{i}/∂y{j} = {} closed form, {} by differences",
                jac[(i, j)],
                fd[i]
            );
        }
    }
}

#[test]
fn the_closed_loop_jacobian_is_the_difference_quotient_of_the_closed_loop() {
    // Hybrid::stance_jacobian (generated derivatives and the law's closed-form ∂u/∂x, what
    // the Rosenbrock methods use) against central differences of Hybrid::stance_rhs, under
    // the exact model and with a heavier plant thigh, inside and outside sig's linear core
    use stride::numerics::integrate::State;
    let heavier = Setup::from_options(
        entry(),
        &FtcOptions {
            plant_params: vec![("m".into(), 5.5)],
            ..options()
        },
    )
    .unwrap();
    let (mut inside, mut outside) = (0, 0);
    for s in [setup(), &heavier] {
        let plant = s.plant();
        let map = BipedMap::new(&plant);
        let (q0, qd0) = map.state(&deviate_along(&s.gait.x, 0.04));
        let mut c = FiniteTime::start(&s.reference, &s.controller_model, &s.gains, &q0, &qd0);
        for (t, scale) in [
            (0.02, 0.0),
            (0.05, 1e-4),
            (0.1, 0.05),
            (0.3, 2e-4),
            (0.3, 0.1),
        ] {
            let (qr, qdr, _) = s.reference.at(t);
            let q = qr + Vector3::new(1.0, -0.5, 0.3) * scale;
            let qd = qdr + Vector3::new(-0.4, 1.0, 0.7) * (10.0 * scale);
            let sig = c.signals(t, &q, &qd);
            if sig.s.amax() < s.gains.sig_epsilon {
                inside += 1;
            } else {
                outside += 1;
            }
            let y = State::<3, 2>::from_columns(&[q, qd]);
            assert_stance_jacobian(&plant, &mut c, t, &y, 1e-5, &format!("scale {scale}"));
        }
    }
    assert!(
        inside > 0 && outside > 0,
        "inside {inside}, outside {outside}"
    );
}

#[test]
fn the_passive_stance_jacobian_is_the_difference_quotient_of_the_passive_stance() {
    // what a Rosenbrock method gets in an unactuated stance: the generated derivatives alone
    use stride::numerics::integrate::State;
    use stride::sim::hybrid::Passive;
    let s = setup();
    let plant = s.plant();
    for t in [0.01, 0.1, 0.25] {
        let (q, qd, _) = s.reference.at(t);
        let y = State::<3, 2>::from_columns(&[q, qd]);
        assert_stance_jacobian(&plant, &mut Passive, t, &y, 1e-6, "passive");
    }
}
