//! The DARE solver against known solutions and against the pencil solver, and the event-based
//! LQR on the biped's Poincaré map: linearization against the nonlinear map, the unit mode's
//! vectors, recovery at the closed-loop rate, typed failures, actuator limits, the region
//! bisection and the JSON interface.

use nalgebra::{Complex, DMatrix, DVector, Vector3};
use std::sync::OnceLock;
use stride::control::lqr::{
    design, linearize, lqr_region, run_lqr, ControlledMap, Lqr, LqrSettings, Parametrization,
    RegionOptions, UnitMode,
};
use stride::gaits::poincare::{Gait, SearchOptions};
use stride::models::telescopic_biped::Params;
use stride::models::telescopic_biped::{
    Hybrid as Biped, Model, PoincareMap as BipedMap, Robot, Trajectory as BipedTrajectory,
};
use stride::numerics::dare::{
    eigenvalues, residual_matrix, solve_dare, spectral_radius, DareError,
};
use stride::numerics::dare_pencil::solve_dare_pencil;
use stride::numerics::floquet::{floquet_modes, nearest};
use stride::sim::deviation::{deviate_along, Direction};
use stride::sim::hybrid::{Failure, NoRecord, Passive};

/// The paper's robot's default gait speed (its model file's `[robot.gait] speed`).
const DEFAULT_SPEED: f64 = 3.0;

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

fn check_solution(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    s: &stride::numerics::dare::DareSolution,
) {
    let res = residual_matrix(a, b, q, r, &s.p).unwrap();
    assert!(
        res.norm() <= 1e-10 * s.p.norm().max(1.0),
        "DARE residual {:e}",
        res.norm()
    );
    assert!(s.residual <= 1e-10, "reported residual {:e}", s.residual);
    let rho = spectral_radius(&(a - b * &s.k));
    assert!(rho < 1.0, "A − BK must be stable: spectral radius {rho}");
    assert!((rho - s.closed_loop_spectral_radius).abs() < 1e-12);
    assert!(
        (&s.p - s.p.transpose()).norm() <= 1e-12 * s.p.norm().max(1.0),
        "P symmetric"
    );
    assert!(
        s.p.clone()
            .symmetric_eigenvalues()
            .iter()
            .all(|e| *e >= -1e-10 * s.p.norm()),
        "P ⪰ 0"
    );
}

#[test]
fn dare_scalar_matches_the_closed_form() {
    // p = a²p − a²b²p²/(r + b²p) + q  ⇔  b²p² + (r − a²r − qb²) p − qr = 0, positive root
    let cases: [(f64, f64, f64, f64); 5] = [
        (0.5, 1.0, 1.0, 1.0),
        (2.0, 1.0, 1.0, 1.0),
        (-4.93, 0.3, 2.0, 0.01),
        (1.0, 0.5, 1.0, 3.0),
        (0.7, 2.0, 0.0, 1.0),
    ];
    for &(a, b, q, r) in &cases {
        let c1 = r - a * a * r - q * b * b;
        let p = (-c1 + (c1 * c1 + 4.0 * b * b * q * r).sqrt()) / (2.0 * b * b);
        let (am, bm, qm, rm) = (
            DMatrix::from_element(1, 1, a),
            DMatrix::from_element(1, 1, b),
            DMatrix::from_element(1, 1, q),
            DMatrix::from_element(1, 1, r),
        );
        let s = solve_dare(&am, &bm, &qm, &rm).unwrap();
        assert!(
            (s.p[(0, 0)] - p).abs() <= 1e-12 * p.max(1.0),
            "a={a}: P = {} vs {p}",
            s.p[(0, 0)]
        );
        let k = a * b * p / (r + b * b * p);
        assert!((s.k[(0, 0)] - k).abs() <= 1e-12 * k.abs().max(1.0));
        check_solution(&am, &bm, &qm, &rm, &s);
    }
    // q = 0 with |a| > 1: (A, Q) is not detectable; the doubling iteration finds P = 0, which
    // does not stabilize, and says so
    let one = DMatrix::from_element(1, 1, 1.0);
    match solve_dare(
        &DMatrix::from_element(1, 1, 1.2),
        &one,
        &DMatrix::zeros(1, 1),
        &one,
    ) {
        Err(DareError::ClosedLoopUnstable { spectral_radius }) => {
            assert!((spectral_radius - 1.2).abs() < 1e-12)
        }
        other => panic!("expected ClosedLoopUnstable, got {other:?}"),
    }
}

#[test]
fn dare_matches_a_published_example() {
    // Jonckheere (1981), the first example of the DAREX collection: X = (1 + √5)/2 · Q
    let a = DMatrix::from_row_slice(2, 2, &[4.0, 3.0, -4.5, -3.5]);
    let b = DMatrix::from_row_slice(2, 1, &[1.0, -1.0]);
    let q = DMatrix::from_row_slice(2, 2, &[9.0, 6.0, 6.0, 4.0]);
    let r = DMatrix::from_element(1, 1, 1.0);
    let s = solve_dare(&a, &b, &q, &r).unwrap();
    let x = &q * ((1.0 + 5f64.sqrt()) / 2.0);
    assert!(
        (&s.p - &x).norm() <= 1e-10 * x.norm(),
        "P = {} expected {}",
        s.p,
        x
    );
    check_solution(&a, &b, &q, &r, &s);
}

#[test]
fn dare_recovers_a_constructed_solution() {
    // choose P ≻ 0 and an unstable A; Q = P − Aᵀ (P⁻¹ + B R⁻¹ Bᵀ)⁻¹ A makes P solve the DARE
    let a = DMatrix::from_row_slice(3, 3, &[1.2, 0.4, -0.3, 0.1, -1.5, 0.2, 0.0, 0.3, 0.8]);
    let b = DMatrix::from_row_slice(3, 3, &[1.0, 0.2, 0.0, 0.0, 1.0, 0.1, 0.3, 0.0, 1.0]);
    let r = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![0.1, 0.2, 0.05]));
    let p = DMatrix::from_row_slice(3, 3, &[2.0, 0.3, 0.1, 0.3, 1.5, -0.2, 0.1, -0.2, 1.0]);
    let inner = (p.clone().try_inverse().unwrap()
        + &b * r.clone().try_inverse().unwrap() * b.transpose())
    .try_inverse()
    .unwrap();
    let mut q = &p - a.transpose() * inner * &a;
    q = (&q + q.transpose()) * 0.5;
    assert!(
        q.clone().symmetric_eigenvalues().min() > 0.0,
        "the construction needs Q ≻ 0"
    );
    assert!(spectral_radius(&a) > 1.0, "an unstable open loop");
    let s = solve_dare(&a, &b, &q, &r).unwrap();
    assert!(
        (&s.p - &p).norm() <= 1e-10 * p.norm(),
        "P = {} expected {}",
        s.p,
        p
    );
    check_solution(&a, &b, &q, &r, &s);
}

#[test]
fn dare_refuses_unstabilizable_pairs_with_a_typed_error() {
    let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
    let q = DMatrix::identity(2, 2);
    let r = DMatrix::identity(1, 1);
    // the first mode (2, then exactly 1) is decoupled from the input
    for lam in [2.0, 1.0, -1.0] {
        let a = DMatrix::from_row_slice(2, 2, &[lam, 0.0, 0.0, 0.5]);
        match solve_dare(&a, &b, &q, &r) {
            Err(DareError::NotStabilizable { re, im, margin }) => {
                assert!((re - lam).abs() < 1e-12 && im == 0.0 && margin < 1e-12);
            }
            other => panic!("λ = {lam}: expected NotStabilizable, got {other:?}"),
        }
    }
    // an uncontrollable but stable mode is fine
    let a = DMatrix::from_row_slice(2, 2, &[0.9, 0.0, 0.0, 3.0]);
    let s = solve_dare(&a, &b, &q, &r).unwrap();
    check_solution(&a, &b, &q, &r, &s);
    // the error is a value that describes itself
    let e = solve_dare(
        &DMatrix::from_row_slice(2, 2, &[2.0, 0.0, 0.0, 0.5]),
        &b,
        &q,
        &r,
    )
    .unwrap_err();
    assert!(e.to_string().contains("not stabilizable"));
    assert_eq!(
        serde_json::to_value(&e).unwrap()["kind"],
        "not_stabilizable"
    );
}

// ---- the biped

fn search_robot() -> Biped {
    let mut b = Biped::new(Model::new(Params::default()));
    b.limits.min_normal_fraction = f64::NEG_INFINITY;
    b
}

fn gait() -> &'static Gait {
    static G: OnceLock<Gait> = OnceLock::new();
    G.get_or_init(|| {
        let robot = search_robot();
        let map = BipedMap::new(&robot);
        map.gait_at(DEFAULT_SPEED, &SearchOptions::default())
            .expect("the default gait")
    })
}

fn default_lqr() -> &'static Lqr {
    static L: OnceLock<Lqr> = OnceLock::new();
    L.get_or_init(|| {
        let robot = search_robot();
        let map = BipedMap::new(&robot);
        let g = gait();
        design(
            &map,
            &g.x,
            g.step.stance_duration,
            &LqrSettings::for_robot::<Robot, 3, 3, 4, 1>(5, 1),
        )
        .expect("an LQR at the default gait")
    })
}

#[test]
fn a_zero_flight_input_is_the_passive_step_and_a_torque_changes_the_touchdown() {
    let robot = search_robot();
    let map = BipedMap::new(&robot);
    let (q, qd) = map.state(&gait().x);
    let a = robot
        .step(q, qd, &mut Passive, 0.0, 0.0, &mut NoRecord)
        .unwrap();
    let b = robot
        .step_with_flight(
            (q, qd),
            &mut Passive,
            nalgebra::SVector::<f64, 1>::zeros(),
            0.0,
            0.0,
            &mut NoRecord,
        )
        .unwrap();
    assert_eq!(a, b);
    let c = robot
        .step_with_flight(
            (q, qd),
            &mut Passive,
            nalgebra::SVector::<f64, 1>::new(0.5),
            0.0,
            0.0,
            &mut NoRecord,
        )
        .unwrap();
    assert_eq!(a.takeoff_flight, c.takeoff_flight, "the stance is the same");
    assert!(
        (a.touchdown_flight.0[1] - c.touchdown_flight.0[1]).abs() > 1e-4,
        "the hip torque moves the legs apart in flight"
    );
}

#[test]
fn the_linearization_predicts_the_nonlinear_map() {
    let g = gait();
    let lqr = default_lqr();
    let robot = search_robot();
    let map = BipedMap::new(&robot);
    let cmap = ControlledMap {
        map: &map,
        param: lqr.param.clone(),
    };
    assert!(lqr.lin.fixed_point_residual < 1e-9);
    // A agrees with the passive map's own Jacobian (other code path, other step size)
    let (jac, _, _) = map.jacobian(&g.x, 1e-6).unwrap();
    assert!(
        (&lqr.lin.a - &jac).norm() <= 1e-4 * jac.norm(),
        "‖A − J‖ = {:e}",
        (&lqr.lin.a - &jac).norm()
    );
    // Taylor test on the full nonlinear step, in a mixed state/input direction:
    // ‖P(x* + εδ, εw) − P(x*, 0) − ε (Aδ + Bw)‖ must fall like ε²
    let dx = [0.3, -0.5, 0.8, 0.4, -0.6];
    let du = [2.0, -5.0, 1.0];
    let p0 = cmap.apply(&g.x, &[0.0; 3]).unwrap().x_next;
    let lin_dir: Vec<f64> = (0..5)
        .map(|i| {
            (0..5).map(|j| lqr.lin.a[(i, j)] * dx[j]).sum::<f64>()
                + (0..3).map(|j| lqr.lin.b[(i, j)] * du[j]).sum::<f64>()
        })
        .collect();
    let rem = |eps: f64| {
        let x: Vec<f64> = g.x.iter().zip(&dx).map(|(a, d)| a + eps * d).collect();
        let u: Vec<f64> = du.iter().map(|d| eps * d).collect();
        let p = cmap.apply(&x, &u).unwrap().x_next;
        let pred: Vec<f64> = p0.iter().zip(&lin_dir).map(|(a, l)| a + eps * l).collect();
        dist(&p, &pred)
    };
    let norm_lin = lin_dir.iter().map(|v| v * v).sum::<f64>().sqrt();
    let eps = [4e-3, 2e-3, 1e-3];
    let r: Vec<f64> = eps.iter().map(|&e| rem(e)).collect();
    for (e, ri) in eps.iter().zip(&r) {
        assert!(
            *ri <= 0.05 * e * norm_lin,
            "ε = {e}: remainder {ri:e} vs first-order change {:e}",
            e * norm_lin
        );
    }
    for w in r.windows(2) {
        let ratio = w[0] / w[1];
        assert!(
            (3.0..5.5).contains(&ratio),
            "second-order remainder: halving ε divides it by {ratio} (expected ≈ 4), {r:?}"
        );
    }
    // and a central-difference check of one input column against B at another step
    let h = 1e-2;
    let pp = cmap.apply(&g.x, &[0.0, h, 0.0]).unwrap().x_next;
    let pm = cmap.apply(&g.x, &[0.0, -h, 0.0]).unwrap().x_next;
    for i in 0..5 {
        let fd = (pp[i] - pm[i]) / (2.0 * h);
        assert!(
            (fd - lqr.lin.b[(i, 1)]).abs() <= 1e-4 * lqr.lin.b.column(1).norm(),
            "B[{i},1] {} vs {fd}",
            lqr.lin.b[(i, 1)]
        );
    }
}

#[test]
fn the_unit_multiplier_is_reachable_and_the_closed_loop_is_stable() {
    let lqr = default_lqr();
    // the passive family direction
    let (re, im) = lqr.unit.value;
    assert!((re - 1.0).abs() < 1e-6 && im == 0.0, "{:?}", lqr.unit);
    // the leg force does work: the inputs reach that mode, so the full design is used
    assert!(
        lqr.unit.pbh_margin > 1e-5 && lqr.unit.input_coupling > 1e-3,
        "{:?}",
        lqr.unit
    );
    assert_eq!(lqr.unit.handling, UnitMode::Full);
    let closed = eigenvalues(&(&lqr.lin.a - &lqr.lin.b * &lqr.k));
    assert!(
        closed.iter().all(|(re, im)| re.hypot(*im) < 1.0),
        "{closed:?}"
    );
    assert!(lqr.closed_loop_spectral_radius < 0.9 && lqr.dare.residual <= 1e-10);
    // the complement design leaves the family multiplier at 1 and stabilizes the rest
    let robot = search_robot();
    let map = BipedMap::new(&robot);
    let g = gait();
    let s = LqrSettings {
        unit_mode: UnitMode::Complement,
        ..LqrSettings::for_robot::<Robot, 3, 3, 4, 1>(5, 1)
    };
    let c = design(&map, &g.x, g.step.stance_duration, &s).unwrap();
    assert_eq!(c.unit.handling, UnitMode::Complement);
    let near_one = c
        .closed_loop_eigenvalues
        .iter()
        .filter(|(re, im)| (re - 1.0).hypot(*im) < 1e-6)
        .count();
    assert_eq!(near_one, 1, "{:?}", c.closed_loop_eigenvalues);
    assert_eq!(
        c.closed_loop_eigenvalues
            .iter()
            .filter(|(re, im)| re.hypot(*im) < 1.0 - 1e-3)
            .count(),
        4
    );
}

#[test]
fn the_pencil_solver_agrees_with_the_doubling_solver_on_the_robots_lqr() {
    let lqr = default_lqr();
    assert_eq!(lqr.unit.handling, UnitMode::Full);
    let (a, b) = (&lqr.lin.a, &lqr.lin.b);
    let q = DMatrix::from_diagonal(&DVector::from_vec(lqr.settings.q.clone()));
    let r = DMatrix::from_diagonal(&DVector::from_vec(lqr.settings.r.clone()));
    let pen = solve_dare_pencil(a, b, &q, &r).unwrap();
    let dp = (&pen.p - &lqr.dare.p).norm() / lqr.dare.p.norm();
    let dk = (&pen.k - &lqr.k).norm() / lqr.k.norm();
    assert!(
        dp < 1e-10 && dk < 1e-10, // measured: 5e-14 and 1.5e-14
        "‖ΔP‖/‖P‖ = {dp:e}, ‖ΔK‖/‖K‖ = {dk:e}"
    );
    assert!(pen.residual < 1e-12, "pencil residual {:e}", pen.residual);
    assert!(
        lqr.dare.residual < 1e-12,
        "doubling residual {:e}",
        lqr.dare.residual
    );
    assert!((pen.closed_loop_spectral_radius - lqr.closed_loop_spectral_radius).abs() < 1e-8);
}

#[test]
fn the_unit_modes_vectors_are_the_null_vectors_of_a_minus_lambda_i() {
    // the directions the SVD null-space computation used to give, from nalgebra
    let lqr = default_lqr();
    let a = &lqr.lin.a;
    let lambda = lqr.unit.value.0;
    let null = |m: DMatrix<f64>| -> DVector<f64> {
        let svd = m.svd(false, true);
        let (imin, _) =
            svd.singular_values
                .iter()
                .enumerate()
                .fold(
                    (0, f64::INFINITY),
                    |acc, (i, s)| {
                        if *s < acc.1 {
                            (i, *s)
                        } else {
                            acc
                        }
                    },
                );
        svd.v_t.unwrap().row(imin).transpose()
    };
    let m = a - DMatrix::identity(5, 5) * lambda;
    let (v_svd, w_svd) = (null(m.clone()), null(m.transpose()));
    let modes = floquet_modes(a).unwrap();
    let unit = nearest(&modes, Complex::new(1.0, 0.0)).unwrap();
    let (v, w) = unit.real_vectors();
    let cos = |x: &DVector<f64>, y: &DVector<f64>| (x.dot(y) / (x.norm() * y.norm())).abs();
    assert!(cos(&v, &v_svd) > 1.0 - 1e-10, "{}", cos(&v, &v_svd));
    assert!(cos(&w, &w_svd) > 1.0 - 1e-10, "{}", cos(&w, &w_svd));
    assert!((w.dot(&v) - 1.0).abs() < 1e-12);
}

#[test]
fn a_small_deviation_comes_back_at_the_closed_loop_rate() {
    let g = gait();
    let lqr = default_lqr();
    let plant = Biped::new(Model::new(Params::default()));
    let map = BipedMap::new(&plant);
    let x0 = deviate_along(&g.x, 0.001);
    let run = run_lqr(&map, lqr, &x0, 20, None);
    assert!(run.failure.is_none(), "{:?}", run.failure);
    assert_eq!(run.steps.len(), 20);
    let e: Vec<f64> = run.steps.iter().map(|s| s.touchdown_error_norm).collect();
    assert!(e[19] < 1e-6 * run.start_error_norm, "errors {e:?}");
    // geometric decay at the spectral radius of A − BK (fitted over steps 4..19)
    let rate = (e[18] / e[3]).powf(1.0 / 15.0);
    let rho = lqr.closed_loop_spectral_radius;
    assert!(
        (rate - rho).abs() <= 0.3 * rho,
        "observed rate {rate}, spectral radius {rho}, errors {e:?}"
    );
    // the same start without control falls
    let mut traj = BipedTrajectory::new(&plant.model, 0);
    let passive = stride::gaits::passive_run::run_passive(&map, &x0, &g.x, 20, &mut traj);
    assert!(
        passive.failure.is_some()
            || passive.steps.last().unwrap().error_norm > 10.0 * run.start_error_norm
    );
    // u_k = −K (x_k − x*): the first step's parameters
    let (u, sat) = lqr.control(&x0);
    assert!(!sat);
    assert_eq!(run.steps[0].u, u);
    let du: Vec<f64> = x0.iter().zip(&g.x).map(|(a, b)| a - b).collect();
    for i in 0..3 {
        let want = -(0..5).map(|j| lqr.k[(i, j)] * du[j]).sum::<f64>();
        assert!((u[i] - want).abs() <= 1e-12 * want.abs().max(1.0));
    }
}

#[test]
fn a_large_deviation_ends_in_a_typed_failure() {
    let g = gait();
    let lqr = default_lqr();
    let x0 = deviate_along(&g.x, 0.04);
    // with point feet and the simulator's contact check, the leg force pulls the foot off the ground
    let plant = Biped::new(Model::new(Params::default()));
    let run = run_lqr(&BipedMap::new(&plant), lqr, &x0, 20, None);
    match &run.failure {
        Some(Failure::NegativeNormalForce { normal_force, .. }) => assert!(
            *normal_force < plant.limits.min_normal_fraction * plant.total_mass() * plant.gravity()
        ),
        other => panic!("expected a negative normal force, got {other:?}"),
    }
    assert!(
        run.failed_u.as_ref().unwrap()[1] < 0.0,
        "the leg force pulls: {:?}",
        run.failed_u
    );
    // without the contact check the robot still does not come back: it falls or its leg collapses
    let mut relaxed = Biped::new(Model::new(Params::default()));
    relaxed.limits.min_normal_fraction = f64::NEG_INFINITY;
    let run = run_lqr(&BipedMap::new(&relaxed), lqr, &x0, 20, None);
    let f = run.failure.as_ref().expect("a failure");
    assert!(
        matches!(
            f,
            Failure::LegCollapsed { .. } | Failure::HipOnGround { .. }
        ),
        "{f:?}"
    );
    assert!(run.steps.len() < 20);
    assert!(run
        .steps
        .iter()
        .all(|s| s.touchdown_error_norm.is_finite() && s.u.iter().all(|v| v.is_finite())));
    assert_eq!(serde_json::to_value(f).unwrap()["kind"], f.kind());
}

#[test]
fn actuator_limits_clip_the_parameters() {
    let g = gait();
    let robot = search_robot();
    let map = BipedMap::new(&robot);
    let mut s = LqrSettings::for_robot::<Robot, 3, 3, 4, 1>(5, 1);
    s.limits.force = Some(0.5);
    s.limits.torque = Some(0.01);
    let lqr = design(&map, &g.x, g.step.stance_duration, &s).unwrap();
    let x0 = deviate_along(&g.x, 0.003);
    let (u, sat) = lqr.control(&x0);
    assert!(
        sat && u[1].abs() == 0.5 && u[0].abs() == 0.01 && u[2].abs() <= 0.01,
        "{u:?}"
    );
    let run = run_lqr(&map, &lqr, &x0, 3, None);
    assert!(run
        .steps
        .iter()
        .all(|st| st.u[1].abs() <= 0.5 && st.u[0].abs() <= 0.01));
    assert!(run.steps[0].saturated);
    // invalid settings are refused as values
    let bad = LqrSettings {
        r: vec![1.0, -1.0, 1.0],
        ..LqrSettings::for_robot::<Robot, 3, 3, 4, 1>(5, 1)
    };
    assert!(matches!(
        design(&map, &g.x, g.step.stance_duration, &bad),
        Err(stride::control::lqr::LqrError::Settings { .. })
    ));
}

#[test]
fn piecewise_constant_stance_inputs_also_stabilize() {
    let g = gait();
    let robot = search_robot();
    let map = BipedMap::new(&robot);
    let lqr = design(
        &map,
        &g.x,
        g.step.stance_duration,
        &LqrSettings::for_robot::<Robot, 3, 3, 4, 1>(5, 2),
    )
    .unwrap();
    assert_eq!(lqr.k.shape(), (5, 5));
    assert_eq!(
        lqr.param.names(),
        [
            "tau2_stance_1",
            "F1_stance_1",
            "tau2_stance_2",
            "F1_stance_2",
            "tau2_flight"
        ]
    );
    assert!(lqr.closed_loop_spectral_radius < 1.0);
    // the held input switches at the interval boundary
    let p = Parametrization::new::<Robot, 3, 3, 4, 1>(2, g.step.stance_duration);
    let u = [1.0, 2.0, 3.0, 4.0, 5.0];
    assert_eq!(
        p.stance_input::<3>(&u, 0.1 * p.interval),
        Vector3::new(0.0, 1.0, 2.0)
    );
    assert_eq!(
        p.stance_input::<3>(&u, 1.5 * p.interval),
        Vector3::new(0.0, 3.0, 4.0)
    );
    assert_eq!(
        p.stance_input::<3>(&u, 5.0 * p.interval),
        Vector3::new(0.0, 3.0, 4.0),
        "the last interval lasts until takeoff"
    );
    let run = run_lqr(&map, &lqr, &deviate_along(&g.x, 0.001), 12, None);
    assert!(
        run.failure.is_none() && run.steps[11].touchdown_error_norm < 1e-4 * run.start_error_norm,
        "{:?}",
        run.steps
            .iter()
            .map(|s| s.touchdown_error_norm)
            .collect::<Vec<_>>()
    );
}

#[test]
fn the_region_is_bracketed_by_its_trials() {
    let g = gait();
    let lqr = default_lqr();
    let plant = Biped::new(Model::new(Params::default()));
    let map = BipedMap::new(&plant);
    let opts = RegionOptions::default();
    let reg = lqr_region(&map, lqr, &Direction::Scale, &opts);
    let fails_at = reg.fails_at.expect("a 20 % deviation is not recovered");
    assert!(reg.region > 0.0 && reg.region < opts.max_deviation);
    assert!(fails_at - reg.region <= opts.resolution);
    let at = |p: f64| reg.trials.iter().find(|t| t.deviation == p).unwrap();
    assert!(at(reg.region).returned && at(reg.region).steps_completed == 20);
    assert!(!at(fails_at).returned && at(fails_at).reason.is_some());
    // re-running the bracket's ends reproduces them
    let x_in = deviate_along(&g.x, reg.region);
    let run = run_lqr(&map, lqr, &x_in, 20, None);
    assert!(
        run.failure.is_none() && run.final_error_norm() <= opts.return_ratio * run.start_error_norm
    );
    let x_out = deviate_along(&g.x, fails_at);
    let run = run_lqr(&map, lqr, &x_out, 20, None);
    assert!(
        run.failure.is_some() || run.final_error_norm() > opts.return_ratio * run.start_error_norm
    );
    // along an axis too
    let reg = lqr_region(&map, lqr, &Direction::Axis(3), &opts);
    assert!(
        reg.trials.len() >= 2
            && reg
                .trials
                .iter()
                .all(|t| t.deviation > 0.0 && t.deviation <= opts.max_deviation)
    );
}

#[test]
fn the_json_interface_has_its_fields() {
    let settings = LqrSettings::for_robot::<Robot, 3, 3, 4, 1>(5, 1);
    let entry = stride::catalog::find_model("telescopic_biped").unwrap();
    let setup = stride::control::lqr::LqrSetup::<Robot, 3, 3, 4, 1>::new(
        entry,
        entry.param_defaults,
        None,
        &settings,
    )
    .unwrap();
    let (v, failure) = stride::control::lqr::lqr_json(&setup, 0.002, &Direction::Scale, 4, None);
    assert!(failure.is_none(), "{failure:?}");
    let s = &v["settings"];
    for key in [
        "speed",
        "q",
        "r",
        "parametrization",
        "deviation",
        "direction",
        "actuator_limits",
        "steps",
    ] {
        assert!(!s[key].is_null(), "settings.{key} missing: {s}");
    }
    assert_eq!(s["deviation"], 0.002);
    assert_eq!(s["q"].as_array().unwrap().len(), 5);
    assert_eq!(v["k"].as_array().unwrap().len(), 3);
    assert_eq!(v["k"][0].as_array().unwrap().len(), 5);
    let steps = v["steps"].as_array().unwrap();
    assert_eq!(steps.len(), 4);
    for st in steps {
        assert!(st["touchdown_error_norm"].as_f64().unwrap() >= 0.0);
        assert_eq!(st["u"].as_array().unwrap().len(), 3);
    }
    assert!(v["failure"].is_null());
    assert!(v["closed_loop_spectral_radius"].as_f64().unwrap() < 1.0);
    // a failing run reports its failure's kind
    let (v, failure) = stride::control::lqr::lqr_json(&setup, 0.04, &Direction::Scale, 4, None);
    assert!(failure.is_some_and(|f| f.starts_with("step 1 failed:")));
    assert_eq!(v["failure"]["kind"], "negative_normal_force");
    // the region command's fields, with a coarse bisection to stay quick
    let opts = RegionOptions {
        resolution: 0.02,
        ..RegionOptions::default()
    };
    let r = stride::control::lqr::lqr_region_json(&setup, &Direction::Scale, &opts);
    for key in [
        "region",
        "ftc_region",
        "ftc_region_feasible",
        "closed_loop_spectral_radius",
        "trials",
        "settings",
        "k",
    ] {
        assert!(!r[key].is_null(), "{key} missing");
    }
    let trials = r["trials"].as_array().unwrap();
    assert!(
        !trials.is_empty()
            && trials
                .iter()
                .all(|t| t["deviation"].is_number() && t["returned"].is_boolean())
    );
    let (lqr_r, ftc_r) = (
        r["region"].as_f64().unwrap(),
        r["ftc_region"].as_f64().unwrap(),
    );
    assert!(
        (0.0..=opts.max_deviation).contains(&lqr_r) && (0.0..=opts.max_deviation).contains(&ftc_r)
    );
}

#[test]
fn linearize_reports_a_failing_step_as_a_value() {
    let g = gait();
    let mut robot = search_robot();
    robot.limits.max_flight = 0.01;
    let map = BipedMap::new(&robot);
    let cmap = ControlledMap {
        map: &map,
        param: Parametrization::new::<Robot, 3, 3, 4, 1>(1, g.step.stance_duration),
    };
    assert!(matches!(
        linearize(&cmap, &g.x, &Default::default()),
        Err(Failure::NoTouchdown { .. })
    ));
    assert!(matches!(
        design(
            &map,
            &g.x,
            g.step.stance_duration,
            &LqrSettings::for_robot::<Robot, 3, 3, 4, 1>(5, 1)
        ),
        Err(stride::control::lqr::LqrError::Linearization { .. })
    ));
}
