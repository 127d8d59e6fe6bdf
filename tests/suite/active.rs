//! Optimal active gaits (`stride::active`): the optimum re-simulated by the ordinary
//! simulator is periodic and keeps every constraint at 1000 samples per phase, its first-order
//! conditions hold, the program's derivatives equal central differences, and where the
//! passive gait is feasible it is the optimum.

use stride::active::optimize::{passive_start, solve_at, ActiveOptions};
use stride::active::problem::{input_scales, GaitProblem, Limits};
use stride::active::sqp::Problem;
use stride::catalog::RobotHandle;
use stride::gaits::poincare::SearchOptions;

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
    // every constraint along the re-simulated step, 1000 samples per phase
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
