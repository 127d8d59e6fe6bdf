//! Optimal active gaits (`stride::active`): the optimum re-simulated by the ordinary
//! simulator is periodic and keeps every constraint at 1000 samples per phase, its first-order
//! conditions hold, the program's derivatives equal central differences, and where the
//! passive gait is feasible it is the optimum.

use stride::active::optimize::{continue_to, passive_start, solve_at, ActiveGait, ActiveOptions};
use stride::active::problem::{input_scales, Cost, GaitProblem, Limits};
use stride::active::sqp::Problem;
use stride::catalog::RobotHandle;
use stride::gaits::poincare::SearchOptions;

#[allow(dead_code)]
#[path = "../../examples/active_seed.rs"]
pub(crate) mod active_seed;

fn biped() -> RobotHandle {
    RobotHandle::load("telescopic_biped").unwrap()
}

#[test]
fn the_optimal_gait_re_simulated_is_periodic_and_keeps_every_constraint() {
    let robot = biped();
    let passive = robot.default_gait(&SearchOptions::default()).unwrap();
    let map = robot.active();
    let o = ActiveOptions::default();
    let start = passive_start(map, &passive.x, &o).unwrap();
    let g = solve_at(map, passive.step.speed, &start, &o, |_, _, _| {}).unwrap();
    assert!(g.residual < 1e-8, "periodicity {}", g.residual);
    assert!((g.speed - passive.step.speed).abs() < 1e-8, "{}", g.speed);
    assert!(g.found.kkt_residual <= 1e-6, "{:?}", g.found.kkt);
    // the passive gait breaks N ≥ 5 % of the weight (N is 0 at touchdown): the optimum pays
    assert!(g.cost > 0.0);
    keeps_every_constraint(&robot, &g);
}

/// Every constraint along the re-simulated step of `g`, 1000 samples per phase.
fn keeps_every_constraint(robot: &RobotHandle, g: &ActiveGait) {
    let map = robot.active();
    let check = map.check(&g.x, &g.schedule, 1000).unwrap();
    let l = &g.limits;
    let slack = 1e-6 * robot.weight();
    for s in &check.stance {
        assert!(
            s.normal >= l.min_normal - slack,
            "N = {} at {}",
            s.normal,
            s.t
        );
        assert!(
            s.tangential.abs() <= l.friction * s.normal + slack,
            "friction at {}",
            s.t
        );
        let h = l.half_foot.unwrap();
        assert!(s.zmp.abs() <= h * (1.0 + 1e-6), "ZMP {} at {}", s.zmp, s.t);
        assert!(
            s.spring >= l.min_spring - 1e-9,
            "leg {} at {}",
            s.spring,
            s.t
        );
        for (u, lim) in s.u.iter().zip(&l.stance) {
            assert!(u.abs() <= lim * (1.0 + 1e-9));
        }
    }
    assert!(
        check.flight.iter().all(|s| s.u.iter().all(|u| *u == 0.0)),
        "passive flight"
    );
    assert_eq!(check.stance.len(), 1000);
    // the swing foot meets the ground descending, not grazing it
    assert!(
        check.touchdown_speed >= l.min_touchdown_speed - 1e-9 && l.min_touchdown_speed > 0.0,
        "touchdown at {} m/s",
        check.touchdown_speed
    );
    assert_eq!(g.margins.touchdown_speed, check.touchdown_speed);
    assert!(
        (g.margins.min_normal_force
            - check
                .stance
                .iter()
                .map(|s| s.normal)
                .fold(f64::INFINITY, f64::min))
        .abs()
            < 1e-9
    );
}

#[test]
fn where_the_passive_gait_is_feasible_it_is_the_optimum() {
    let robot = biped();
    let passive = robot.default_gait(&SearchOptions::default()).unwrap();
    let map = robot.active();
    // limits the passive gait keeps: the ground may pull (as the simulator allows), any
    // friction, any leg length, the ZMP anywhere (with N ≈ 0 at touchdown it asks N ≥ 0)
    let o = ActiveOptions {
        min_normal_fraction: Some(-0.05),
        friction: Some(f64::INFINITY),
        min_spring: Some(0.0),
        zmp: false,
        ..ActiveOptions::default()
    };
    let start = passive_start(map, &passive.x, &o).unwrap();
    let g = solve_at(map, passive.step.speed, &start, &o, |_, _, _| {}).unwrap();
    assert!(g.cost <= 1e-8, "effort {}", g.cost);
    let dx =
        g.x.iter()
            .zip(&passive.x)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
    assert!(dx < 1e-6, "{:?} vs {:?}", g.x, passive.x);
}

#[test]
fn the_program_s_derivatives_equal_central_differences() {
    let robot = biped();
    let passive = robot.default_gait(&SearchOptions::default()).unwrap();
    let map = robot.active();
    let o = ActiveOptions::default();
    let mut start = passive_start(map, &passive.x, &o).unwrap();
    for (j, c) in start.schedule.stance.iter_mut().enumerate() {
        *c = 3.0 * (j as f64 * 0.37).sin();
    }
    let limits = Limits::of(map, None);
    let w = robot.weight();
    let mut p = GaitProblem {
        map,
        speed: 3.0,
        grid: start.schedule.clone(),
        passive_flight: true,
        marks: (0..11).map(|j| j as f64 / 10.0).collect(),
        limits: limits.clone(),
        stance_scale: input_scales(&limits.stance, w),
        flight_scale: input_scales(&limits.flight, w),
        cost: Cost::Effort,
        evaluations: 0,
    };
    let z = p.pack(&start.x, &start.schedule);
    let at = p.evaluate(&z).unwrap();
    let mut worst: f64 = 0.0;
    for k in 0..z.len() {
        let h = 1e-5 * z[k].abs().max(1.0);
        let (mut zp, mut zm) = (z.clone(), z.clone());
        zp[k] += h;
        zm[k] -= h;
        let (a, b) = (p.evaluate(&zp).unwrap(), p.evaluate(&zm).unwrap());
        let rel = |fd: f64, an: f64, floor: f64| (fd - an).abs() / fd.abs().max(floor);
        worst = worst.max(rel((a.f - b.f) / (2.0 * h), at.grad[k], 1e-3));
        for r in 0..at.eq.len() {
            worst = worst.max(rel(
                (a.eq[r] - b.eq[r]) / (2.0 * h),
                at.eq_jac[(r, k)],
                1e-2,
            ));
        }
        for r in 0..at.ineq.len() {
            worst = worst.max(rel(
                (a.ineq[r] - b.ineq[r]) / (2.0 * h),
                at.ineq_jac[(r, k)],
                1e-2,
            ));
        }
    }
    assert!(worst < 1e-5, "largest relative difference {worst:e}");
}

/// The finite-time law of eqs. (13)–(23) tracking an active gait: its reference is the stance
/// under the gait's schedule ([`Reference::open_loop`]), so on the gait the law's input is the
/// schedule itself, and from 1 % and 4 % deviations the robot is back on the gait at the first
/// stance's end (the finite-time convergence at `T_cs`), its touchdown error falling.
#[test]
fn the_finite_time_law_returns_to_an_active_gait_within_the_first_stance() {
    let robot = biped();
    let passive = robot.gait_at(3.5, &SearchOptions::default()).unwrap();
    let map = robot.active();
    let o = ActiveOptions::default();
    let start = passive_start(map, &passive.x, &o).unwrap();
    let family = continue_to(map, passive.step.speed, start, 4.0, &o, |_| {});
    assert!(family.stopped.is_none(), "{:?}", family.stopped);
    let gait = family.gaits.last().unwrap();
    assert!((gait.speed - 4.0).abs() < 1e-8 && gait.cost > 1e-5);
    the_law_returns_to(gait);
}

/// On `gait` the finite-time law's input is the schedule, and from 1 % and 4 % the first
/// stance converges and the touchdown error falls tenfold.
fn the_law_returns_to(gait: &ActiveGait) {
    use stride::control::ftc::{
        run_controlled, Disturbance, FtcController, Gains, Reference, ZmpSettings,
    };
    use stride::models::telescopic_biped::{Hybrid as Biped, Model, PoincareMap as BipedMap};
    let plant = Biped::new(Model::default()).without_contact_check();
    let pmap = BipedMap::new(&plant);
    let (q0, qd0) = pmap.state(&gait.x);
    let schedule = gait.schedule.clone();
    let input = move |t: f64| nalgebra::Vector3::from_fn(|i, _| schedule.stance_input(i, t));
    let reference = Reference::open_loop(
        &plant.model,
        (q0, qd0, gait.stance_duration),
        &input,
        3.0 * gait.stance_duration,
        &plant.tol,
        plant.integrator.method(true),
    )
    .unwrap();
    let gains = Gains::for_coordinates(3);
    let zmp = ZmpSettings::default();
    let disturbance = Disturbance::default();
    let controller = FtcController {
        model: &plant.model,
        reference: &reference,
        gains: &gains,
        zmp: &zmp,
        disturbance: &disturbance,
    };
    // on the gait the law's input is the schedule: the step returns to the gait
    let on = run_controlled(&pmap, &controller, &gait.x, &gait.x, 2);
    assert!(on.failure.is_none(), "{:?}", on.failure);
    for s in &on.steps {
        assert!(s.touchdown_error_norm < 1e-6, "{}", s.touchdown_error_norm);
    }
    let peaks = &gait.margins.peak_stance_inputs;
    for s in &on.samples {
        for i in 0..3 {
            let want = gait.schedule.stance_input(i, s.t);
            assert!(
                (s.u[i] - want).abs() < 1e-3 * peaks[i].max(1.0),
                "input {i} at {}: {} against the schedule's {want}",
                s.t,
                s.u[i]
            );
        }
    }
    for p in [0.01, 0.04] {
        let x0 = stride::sim::deviation::deviate_along(&gait.x, p);
        let run = run_controlled(&pmap, &controller, &x0, &gait.x, 3);
        assert!(run.failure.is_none(), "{p}: {:?}", run.failure);
        let first = &run.steps[0];
        assert!(
            first.converged,
            "{p}: not converged within the first stance"
        );
        assert!(
            first.position_error_at_takeoff < 1e-6,
            "{p}: {}",
            first.position_error_at_takeoff
        );
        assert!(
            first.touchdown_error_norm < 0.1 * run.start_error_norm,
            "{p}: {} after {}",
            first.touchdown_error_norm,
            run.start_error_norm
        );
    }
}

#[test]
fn the_paper_s_robot_runs_at_10_m_s_with_a_passive_flight_and_the_law_returns_to_it() {
    // the example's rough seed, then the family from its speed to 10 m/s
    let seed = active_seed::seed(10.0).unwrap();
    let robot = biped();
    let map = robot.active();
    let o = ActiveOptions::default();
    let step = map.check(&seed.x, &seed.schedule, 2).unwrap();
    let from = step.step_length / (step.stance_duration + step.flight_duration);
    let family = continue_to(map, from, seed, 10.0, &o, |_| {});
    assert!(family.stopped.is_none(), "{:?}", family.stopped);
    let g = family.gaits.last().unwrap();
    assert!((g.speed - 10.0).abs() < 1e-6, "{}", g.speed);
    assert!(g.passive_flight && g.schedule.flight.iter().all(|u| *u == 0.0));
    assert!(g.residual < 1e-8, "periodicity {}", g.residual);
    assert!(g.found.kkt_residual <= 1e-6, "{:?}", g.found.kkt);
    assert!(g.cost > 0.0);
    keeps_every_constraint(&robot, g);
    the_law_returns_to(g);
}
