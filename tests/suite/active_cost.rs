//! The mechanical cost of transport as the optimal gait's cost (`stride::active`, `--cost
//! transport`): the program's cost and its gradient (from the step's sensitivities at the
//! quadrature's nodes) equal central differences of the program, with a passive and with an
//! active flight; the smoothed work of the quadrature agrees with the re-simulated step's
//! unsmoothed work; and the transport-optimal gait re-simulates periodic and spends no more
//! mechanical work per weight and distance than the gait of least effort at the same speed.

use stride::active::optimize::{passive_start, solve_at, ActiveOptions};
use stride::active::problem::{input_scales, Cost, GaitProblem, Limits, TRANSPORT_SMOOTHING};
use stride::active::sqp::Problem;
use stride::catalog::RobotHandle;
use stride::gaits::poincare::SearchOptions;

fn biped() -> RobotHandle {
    RobotHandle::load("telescopic_biped").unwrap()
}

/// The transport program at 3 m/s about the passive gait with a schedule of non-zero inputs
/// (flight inputs too unless `passive_flight`).
fn transport_problem<'a>(
    robot: &'a RobotHandle,
    passive_flight: bool,
) -> (GaitProblem<'a>, Vec<f64>) {
    let passive = robot.default_gait(&SearchOptions::default()).unwrap();
    let map = robot.active();
    let o = ActiveOptions::default();
    let mut start = passive_start(map, &passive.x, &o).unwrap();
    for (j, c) in start.schedule.stance.iter_mut().enumerate() {
        *c = 3.0 * (j as f64 * 0.37).sin();
    }
    if !passive_flight {
        for (i, f) in start.schedule.flight.iter_mut().enumerate() {
            *f = 0.5 + 0.3 * i as f64;
        }
    }
    let limits = Limits::of(map, None);
    let w = robot.weight();
    let p = GaitProblem {
        map,
        speed: 3.0,
        grid: start.schedule.clone(),
        passive_flight,
        marks: (0..11).map(|j| j as f64 / 10.0).collect(),
        limits: limits.clone(),
        stance_scale: input_scales(&limits.stance, w),
        flight_scale: input_scales(&limits.flight, w),
        cost: Cost::Transport,
        evaluations: 0,
    };
    let z = p.pack(&start.x, &start.schedule);
    (p, z)
}

#[test]
fn the_cost_of_transport_s_gradient_equals_central_differences() {
    let robot = biped();
    for passive_flight in [true, false] {
        let (mut p, z) = transport_problem(&robot, passive_flight);
        let at = p.evaluate(&z).unwrap();
        assert!(at.f > 0.0, "{}", at.f);
        let mut worst: f64 = 0.0;
        // Richardson's extrapolation of central differences at h and h/2: the smoothed |p|
        // has curvature 1/ε where a power changes sign, so the differences' h² error is
        // larger than the effort's
        let mut central = |k: usize, h: f64| {
            let (mut zp, mut zm) = (z.clone(), z.clone());
            zp[k] += h;
            zm[k] -= h;
            (p.evaluate(&zp).unwrap().f - p.evaluate(&zm).unwrap().f) / (2.0 * h)
        };
        let mut at_worst = 0;
        for (k, zk) in z.iter().enumerate() {
            let h = 1e-5 * zk.abs().max(1.0);
            let fd = (4.0 * central(k, 0.5 * h) - central(k, h)) / 3.0;
            let rel = (fd - at.grad[k]).abs() / fd.abs().max(1e-3);
            if rel > worst {
                (worst, at_worst) = (rel, k);
            }
        }
        assert!(
            worst < 1e-5,
            "passive flight {passive_flight}: largest relative difference {worst:e} (unknown {at_worst})"
        );
    }
}

#[test]
fn the_quadrature_s_smoothed_work_agrees_with_the_re_simulated_step() {
    let robot = biped();
    let map = robot.active();
    for passive_flight in [true, false] {
        let (p, z) = transport_problem(&robot, passive_flight);
        let (x, s) = p.unpack(&z);
        let q = p.work_quadrature().unwrap();
        let e = map
            .evaluate(&x, &s, passive_flight, &p.marks, Some(&q))
            .unwrap();
        let smoothed = e.work.unwrap().value;
        let check = map.check(&x, &s, 4000).unwrap();
        let exact = check.absolute_work();
        // the smoothing lowers each actuator's |p| by less than ε; the rest is the rules' error
        let inputs = (s.stance_inputs + if passive_flight { 0 } else { s.flight.len() }) as f64;
        let bias = q.smoothing * inputs * (check.stance_duration + check.flight_duration);
        assert!(
            exact > 0.0 && smoothed <= exact + 1e-3 * exact,
            "{smoothed} vs {exact}"
        );
        assert!(
            (exact - smoothed).abs() <= bias + 1e-2 * exact,
            "passive flight {passive_flight}: smoothed {smoothed} J, re-simulated {exact} J (bias bound {bias} J)"
        );
        if passive_flight {
            assert!(check.flight.iter().all(|f| f.power == 0.0));
        } else {
            assert!(check.flight.iter().any(|f| f.power > 0.0));
        }
    }
}

#[test]
fn the_transport_optimal_gait_is_periodic_and_spends_no_more_than_the_effort_optimal() {
    let robot = biped();
    let passive = robot.default_gait(&SearchOptions::default()).unwrap();
    let map = robot.active();
    let speed = 3.375;
    let effort = ActiveOptions::default();
    let start = passive_start(map, &passive.x, &effort).unwrap();
    let e = solve_at(map, speed, &start, &effort, |_, _, _| {}).unwrap();
    let transport = ActiveOptions {
        cost: Cost::Transport,
        ..ActiveOptions::default()
    };
    let t = solve_at(map, speed, &start, &transport, |_, _, _| {}).unwrap();
    for g in [&e, &t] {
        assert!(g.residual < 1e-8, "periodicity {}", g.residual);
        assert!((g.speed - speed).abs() < 1e-8, "{}", g.speed);
        assert!(g.found.kkt_residual <= 1e-6, "{:?}", g.found.kkt);
        assert!(g.cost_of_transport.is_finite() && g.cost_of_transport > 0.0);
    }
    assert_eq!(t.cost_function, Cost::Transport);
    // the reported cost of transport is the re-simulated step's
    let check = map.check(&t.x, &t.schedule, 1000).unwrap();
    let cot = check.absolute_work() / (robot.weight() * check.step_length);
    assert!(
        (cot - t.cost_of_transport).abs() <= 1e-12 * cot,
        "{cot} vs {}",
        t.cost_of_transport
    );
    // the smoothed quadrature's optimum against the exact work of the re-simulated step: the
    // smoothing lowers it by less than ε = TRANSPORT_SMOOTHING m g (1 m/s) per input and
    // second, TRANSPORT_SMOOTHING × inputs / V of the cost of transport
    let bias = TRANSPORT_SMOOTHING * t.schedule.stance_inputs as f64 / speed;
    let gap = t.cost_of_transport - t.cost;
    assert!(
        gap >= -0.02 * t.cost_of_transport && gap <= bias + 0.02 * t.cost_of_transport,
        "program {} vs re-simulated {} (bias bound {bias})",
        t.cost,
        t.cost_of_transport
    );
    assert!(
        t.cost_of_transport <= e.cost_of_transport * (1.0 + 0.01),
        "transport-optimal {} against effort-optimal {}",
        t.cost_of_transport,
        e.cost_of_transport
    );
    eprintln!(
        "3.375 m/s: cost of transport {:.6} (transport-optimal, {} iterations) against {:.6} (effort-optimal, {} iterations)",
        t.cost_of_transport, t.found.iterations, e.cost_of_transport, e.found.iterations
    );
}

#[test]
fn a_hop_in_place_has_no_cost_of_transport() {
    use stride::active::optimize::{cost_of_transport, MIN_TRANSPORT_LENGTH};
    // work over weight and distance, whichever way the robot runs
    assert!((cost_of_transport(2.0, 10.0, 0.5) - 0.4).abs() < 1e-15);
    assert!((cost_of_transport(2.0, 10.0, -0.5) - 0.4).abs() < 1e-15);
    // a step of no length: no finite cost per distance (left out of the JSON, "-" in the table)
    assert!(cost_of_transport(2.0, 10.0, 0.0).is_infinite());
    assert!(cost_of_transport(2.0, 10.0, 0.5 * MIN_TRANSPORT_LENGTH).is_infinite());
}
