//! Optimal active gaits of the other robots in `model/` (`stride::active`): the spring-mass
//! hopper's, which needs the leg stop of its model file and the refinement that marks every
//! peak of the re-simulated violation (its ZMP is at the foot's edge over most of the stance).

use stride::active::optimize::{active_start, passive_start, solve_at, ActiveGait, ActiveOptions};
use stride::active::step::ActiveMap;
use stride::catalog::RobotHandle;
use stride::gaits::poincare::SearchOptions;

/// Periodic to 1e-8, first-order conditions to 1e-6, and every constraint along the step
/// re-simulated at 1000 samples per phase.
fn assert_holds(map: &dyn ActiveMap, g: &ActiveGait, weight: f64) {
    assert!(g.residual < 1e-8, "periodicity {}", g.residual);
    assert!(g.found.kkt_residual <= 1e-6, "{:?}", g.found.kkt);
    let check = map.check(&g.x, &g.schedule, 1000).unwrap();
    assert_eq!(check.stance.len(), 1000);
    let l = &g.limits;
    let slack = 1e-6 * weight;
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
        if let Some(h) = l.half_foot {
            assert!(s.zmp.abs() <= h * (1.0 + 1e-6), "ZMP {} at {}", s.zmp, s.t);
        }
        assert!(
            s.spring >= l.min_spring - 1e-6,
            "leg {} at {}",
            s.spring,
            s.t
        );
    }
    assert!(
        check.touchdown_speed >= l.min_touchdown_speed - 1e-9,
        "touchdown at {} m/s",
        check.touchdown_speed
    );
}

#[test]
fn the_hopper_hops_forward_within_its_leg_stop() {
    let robot = RobotHandle::load("spring_mass_hopper").unwrap();
    let map = robot.active();
    let o = ActiveOptions::default();
    // the model file's stop: half the shank's rest length of 0.5 m
    assert_eq!(map.section().roles().min_spring, 0.25);
    let passive = robot.default_gait(&SearchOptions::default()).unwrap();
    let start = passive_start(map, &passive.x, &o).unwrap();
    let hop = solve_at(map, passive.step.speed, &start, &o, |_, _, _| {}).unwrap();
    assert_holds(map, &hop, robot.weight());
    // the passive hop in place compresses the shank below its stop: the optimum pays
    assert!(hop.cost > 0.0);
    // forward, from the hop in place (the speed the continuation's steps reach first)
    let speed = 0.1875;
    let g = solve_at(map, speed, &active_start(&hop, &o), &o, |_, _, _| {}).unwrap();
    assert_holds(map, &g, robot.weight());
    assert!((g.speed - speed).abs() < 1e-8, "{}", g.speed);
    assert!(g.margins.min_spring.unwrap() >= 0.25 - 1e-6);
    assert!(g.passive_flight && g.flight_inputs.is_empty());
}
