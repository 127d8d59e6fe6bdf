//! Optimal active gaits of the other robots in `model/` (`stride::active`): the spring-mass
//! hopper's, which needs the leg stop of its model file and the refinement that marks every
//! peak of the re-simulated violation (its ZMP is at the foot's edge over most of the stance);
//! the hopper at 1 m/s on a longer foot and the torso biped at 3 m/s on stiffer springs, the
//! parameter changes under which their families reach the speeds the model files do not.

use stride::active::optimize::{
    active_start, continue_to, passive_start, solve_at, ActiveGait, ActiveOptions,
};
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

/// The family of `model` with `params` from its passive gait at `from` (the default gait
/// where `None`) to `speed`, passive flight; its last gait, checked.
fn family_end(model: &str, params: &[(&str, f64)], from: Option<f64>, speed: f64) -> ActiveGait {
    let entry = stride::catalog::find_model(model).unwrap();
    let overrides: Vec<(String, f64)> = params.iter().map(|(k, v)| (k.to_string(), *v)).collect();
    let values = entry.params_with(&overrides).unwrap();
    let robot = RobotHandle::with_values(model, &values).unwrap();
    let map = robot.active();
    let o = ActiveOptions {
        passive_flight: true,
        ..ActiveOptions::default()
    };
    let search = SearchOptions::default();
    let passive = match from {
        Some(v) => robot.gait_at(v, &search).unwrap(),
        None => robot.default_gait(&search).unwrap(),
    };
    let start = passive_start(map, &passive.x, &o).unwrap();
    let family = continue_to(map, passive.step.speed, start, speed, &o, |_| {});
    assert!(family.stopped.is_none(), "{model}: {:?}", family.stopped);
    let g = family.gaits.last().unwrap().clone();
    assert!((g.speed - speed).abs() < 1e-8, "{model}: {}", g.speed);
    assert_holds(map, &g, robot.weight());
    // the family's speeds are distinct: no gait is solved twice
    for w in family.gaits.windows(2) {
        assert!(w[1].speed != w[0].speed, "{model}: {} twice", w[0].speed);
    }
    g
}

#[test]
fn the_hopper_hops_forward_at_1_m_s_on_a_0_6_m_foot() {
    // on its 0.2 m foot the family stops near 0.28 m/s with the ZMP at the foot's edge; on a
    // 0.6 m foot it reaches 1 m/s, the ZMP again at the edge
    let g = family_end("spring_mass_hopper", &[("foot_length", 0.6)], None, 1.0);
    assert!(g.cost > 0.0 && g.margins.max_abs_zmp <= 0.3 * (1.0 + 1e-6));
    assert!(g.margins.min_spring.unwrap() >= 0.25 - 1e-6);
}

#[test]
fn the_torso_biped_runs_at_3_m_s_on_stiffer_springs() {
    // with k = 1000 N/m its passive gaits compress the leg far below the 0.4 m stop; with
    // k = 4000 N/m it has a passive gait at 3 m/s within it, and the optimum is near it
    let g = family_end("torso_biped", &[("k", 4000.0)], Some(3.0), 3.0);
    assert!(g.margins.min_spring.unwrap() >= 0.4 - 1e-6);
    assert!(g.cost < 1e-3, "cost {}", g.cost);
}
