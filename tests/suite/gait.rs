//! Passive gaits of the paper's biped: fixed points, periodicity, energy, multipliers, the
//! unit Floquet mode along the family, sensitivity to parameters, every typed failure, and
//! event location.

use nalgebra::{Complex, Vector2, Vector3};
use std::sync::OnceLock;
use stride::gaits::poincare::{Gait, SearchOptions};
use stride::models::telescopic_biped::{flight, stance, Params};
use stride::models::telescopic_biped::{
    Hybrid as Biped, Model, PoincareMap as BipedMap, Trajectory as BipedTrajectory,
};
use stride::numerics::floquet::{floquet_modes, nearest, FloquetMode};
use stride::sim::hybrid::{Failure, NoRecord, Recorder, Sample, StanceControl};

/// The paper's robot's default gait speed (its model file's `[robot.gait] speed`).
const DEFAULT_SPEED: f64 = 3.0;

fn search_robot(p: Params) -> Biped {
    let mut b = Biped::new(Model::new(p));
    b.limits.min_normal_fraction = f64::NEG_INFINITY;
    b
}

fn default_gait() -> &'static Gait {
    static G: OnceLock<Gait> = OnceLock::new();
    G.get_or_init(|| {
        let p = Params::default();
        let robot = search_robot(p.clone());
        let map = BipedMap::new(&robot);
        map.gait_at(DEFAULT_SPEED, &SearchOptions::default())
            .expect("a gait at the default speed")
    })
}

#[test]
fn the_fixed_point_maps_to_itself() {
    let g = default_gait();
    assert!(g.residual <= 1e-10, "residual {}", g.residual);
    assert!((g.step.speed - DEFAULT_SPEED).abs() < 1e-9);
    let robot = search_robot(Params::default());
    let map = BipedMap::new(&robot);
    let s = map.apply(&g.x).unwrap();
    let err: f64 = s
        .x_next
        .iter()
        .zip(&g.x)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(err <= 1e-10, "‖P(x*) − x*‖ = {err}");
    assert!(
        s.flight_duration > 0.05 && s.stance_duration > 0.1,
        "a running gait with a real flight"
    );
}

#[test]
fn the_gait_is_periodic_in_world_coordinates() {
    let g = default_gait();
    let robot = search_robot(Params::default());
    let map = BipedMap::new(&robot);
    let (q, qd) = map.state(&g.x);
    let s1 = robot.passive_step(q, qd).unwrap();
    // the hip one step later is where it started, shifted by the step length
    let hip0 = robot.stance_hip(&q);
    let hip1 = robot.stance_hip(&s1.next.0) + s1.step_vector;
    assert!((hip1 - hip0 - Vector2::new(s1.step_vector.x, 0.0)).norm() < 1e-9);
    assert!(s1.step_vector.y.abs() < 1e-12, "level ground");
    // and the second step repeats the first
    let s2 = robot.passive_step(s1.next.0, s1.next.1).unwrap();
    assert!((s2.stance_duration - s1.stance_duration).abs() < 1e-8);
    assert!((s2.step_vector - s1.step_vector).norm() < 1e-8);
}

#[test]
fn energy_is_the_same_after_a_step_at_the_fixed_point() {
    let g = default_gait();
    assert!(
        (g.step.energy_end - g.step.energy_start).abs() <= 1e-8 * g.step.energy_start,
        "{} -> {}",
        g.step.energy_start,
        g.step.energy_end
    );
    // away from it, the touchdown dissipates
    let robot = search_robot(Params::default());
    let map = BipedMap::new(&robot);
    let mut x = g.x.clone();
    x[3] += 0.3;
    let s = map.apply(&x).unwrap();
    assert!(
        s.energy_end < s.energy_start - 1e-6,
        "an impact away from the gait loses energy"
    );
}

#[test]
fn one_multiplier_is_one_and_the_gait_is_unstable() {
    let g = default_gait();
    assert_eq!(g.multipliers.len(), 5);
    let nearest_one = g
        .multipliers
        .iter()
        .map(|(re, im)| ((re - 1.0).powi(2) + im * im).sqrt())
        .fold(f64::INFINITY, f64::min);
    assert!(
        nearest_one < 1e-6,
        "a multiplier at 1 (the family direction): {:?}",
        g.multipliers
    );
    assert!(
        g.max_abs_multiplier > 1.0,
        "the passive gait is unstable: {:?}",
        g.multipliers
    );
}

#[test]
fn the_unit_multipliers_right_eigenvector_is_the_family_direction() {
    let g = default_gait();
    let robot = search_robot(Params::default());
    let map = BipedMap::new(&robot);
    // the family's tangent at the default gait: the central difference of two nearby gaits
    let h = 0.005;
    let near = |v: f64| map.find_gait(v, &g.x, &SearchOptions::default()).unwrap();
    let (lo, hi) = (near(DEFAULT_SPEED - h), near(DEFAULT_SPEED + h));
    let t: Vec<f64> = hi.x.iter().zip(&lo.x).map(|(a, b)| a - b).collect();
    let tn = t.iter().map(|x| x * x).sum::<f64>().sqrt();
    let modes = floquet_modes(&g.jacobian).unwrap();
    let cosine = |m: &FloquetMode| {
        let (v, _) = m.real_vectors();
        let dot: f64 = v.iter().zip(&t).map(|(a, b)| a * b).sum();
        (dot / (v.norm() * tn)).abs()
    };
    let unit = nearest(&modes, Complex::new(1.0, 0.0)).unwrap();
    assert!((unit.multiplier_re - 1.0).abs() < 1e-6 && unit.multiplier_im == 0.0);
    let c = cosine(unit);
    // measured: 1 − |cos| ≈ 5e-12 for h = 0.005 (1e-9 for h = 0.02: the secant's O(h²) error)
    assert!(c > 1.0 - 1e-8, "|cos(v, family tangent)| = {c}");
    // and no other mode is that close to the tangent: the test singles out the unit mode
    for m in modes.iter().filter(|m| !std::ptr::eq(*m, unit)) {
        assert!(cosine(m) < 0.99, "{m:?}: {}", cosine(m));
    }
    // the left eigenvector measures motion along the family: t ≈ (wᵀ t) v with ‖v‖ = 1
    let (_, w) = unit.real_vectors();
    let wt: f64 = w.iter().zip(&t).map(|(a, b)| a * b).sum();
    assert!((wt.abs() - tn).abs() < 1e-4 * tn, "wᵀt = {wt}, ‖t‖ = {tn}");
}

#[test]
fn changing_a_parameter_moves_the_fixed_point() {
    let g = default_gait();
    let p = Params {
        k: 1100.0,
        ..Params::default()
    };
    let robot = search_robot(p.clone());
    let map = BipedMap::new(&robot);
    let g2 = map
        .find_gait(DEFAULT_SPEED, &g.x, &SearchOptions::default())
        .unwrap();
    let d: f64 =
        g2.x.iter()
            .zip(&g.x)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt();
    assert!(d > 1e-3, "k = 1100 must give another gait: moved by {d}");
    assert!(
        g2.residual <= 1e-10,
        "residual {:e} after {} iterations",
        g2.residual,
        g2.iterations
    );
}

#[test]
fn a_deviated_passive_run_diverges_until_it_fails() {
    let g = default_gait();
    let robot = Biped::new(Model::new(Params::default()));
    let map = BipedMap::new(&robot);
    let x0 = stride::sim::deviation::deviate_along(&g.x, 0.01);
    let mut traj = BipedTrajectory::new(&robot.model, 0);
    let run = stride::gaits::passive_run::run_passive(&map, &x0, &g.x, 30, &mut traj);
    assert!(
        run.failure.is_some(),
        "the passive gait is unstable: a 1 % deviation ends in a failure"
    );
    let errs: Vec<f64> = std::iter::once(run.start_error_norm)
        .chain(run.steps.iter().map(|s| s.error_norm))
        .collect();
    assert!(
        errs.len() >= 2 && errs[1] > errs[0],
        "the error grows: {errs:?}"
    );
    assert!(!traj.rows.is_empty());
}

struct Pull(f64);
impl StanceControl<3, 3> for Pull {
    fn input(&mut self, _t: f64, _q: &Vector3<f64>, _qd: &Vector3<f64>) -> Vector3<f64> {
        Vector3::new(0.0, 0.0, self.0)
    }
}

#[test]
fn every_failure_is_a_typed_outcome() {
    let g = default_gait();
    let p = Params::default();
    let map_robot = Biped::new(Model::new(p.clone()));
    let map = BipedMap::new(&map_robot);
    let (q, qd) = map.state(&g.x);
    let run = |robot: &Biped, q: Vector3<f64>, qd: Vector3<f64>, u: f64| {
        robot.step(q, qd, &mut Pull(u), 0.0, 0.0, &mut NoRecord)
    };

    let mut short = Biped::new(Model::new(p.clone()));
    short.limits.max_stance = 0.05;
    assert!(matches!(
        run(&short, q, qd, 0.0),
        Err(Failure::NoTakeoff { .. })
    ));

    let mut short = Biped::new(Model::new(p.clone()));
    short.limits.max_flight = 0.01;
    short.limits.min_normal_fraction = f64::NEG_INFINITY;
    assert!(matches!(
        run(&short, q, qd, 0.0),
        Err(Failure::NoTouchdown { .. })
    ));

    let robot = Biped::new(Model::new(p.clone()));
    // the leg actuator pulls the hip down hard: the ground would have to pull on the foot
    assert!(
        matches!(run(&robot, q, qd, -400.0), Err(Failure::NegativeNormalForce { normal_force, .. }) if normal_force < 0.0)
    );

    let mut relaxed = Biped::new(Model::new(p.clone()));
    relaxed.limits.min_normal_fraction = f64::NEG_INFINITY;
    // a hard downward start compresses the shank to nothing
    let crash = Vector3::new(qd[0], qd[1], -12.0);
    assert!(
        matches!(
            run(&relaxed, q, crash, 0.0),
            Err(Failure::LegCollapsed { .. })
        ),
        "{:?}",
        run(&relaxed, q, crash, 0.0)
    );
    // an almost horizontal stance leg falling over: the hip hits the ground
    let fall = Vector3::new(std::f64::consts::PI - 0.15, -0.3, p.b0);
    let r = run(&relaxed, fall, Vector3::new(-0.5, 0.0, 0.0), 0.0);
    assert!(matches!(r, Err(Failure::HipOnGround { .. })), "{r:?}");

    let mut coarse = Biped::new(Model::new(p.clone()));
    coarse.tol.h_min = 0.5;
    coarse.tol.h_max = 1.0;
    let r = run(&coarse, q, qd, 0.0);
    assert!(matches!(r, Err(Failure::StepSizeCollapse { .. })), "{r:?}");

    for f in [run(&short, q, qd, 0.0).unwrap_err(), r.unwrap_err()] {
        assert!(!f.describe().is_empty());
        let j = serde_json::to_value(&f).unwrap();
        assert_eq!(j["kind"], f.kind());
    }
}

/// Records the guard values at the ends of both phases.
struct Ends {
    takeoff_b: Option<f64>,
    flight_first: Option<[f64; 8]>,
}
impl Recorder<3, 4> for Ends {
    fn stance(&mut self, s: &Sample<'_, 3>) {
        self.takeoff_b = Some(s.dense.at(s.dense.t1())[(2, 0)]);
    }
    fn flight(&mut self, s: &Sample<'_, 4>) {
        if self.flight_first.is_none() {
            let (q, qd) = stride::sim::hybrid::split(&s.dense.at(s.dense.t0));
            self.flight_first = Some(std::array::from_fn(
                |i| if i < 4 { q[i] } else { qd[i - 4] },
            ));
        }
    }
}

#[test]
fn events_are_located_precisely_and_in_the_right_direction() {
    let g = default_gait();
    let p = Params::default();
    let robot = search_robot(p.clone());
    let map = BipedMap::new(&robot);
    let (q, qd) = map.state(&g.x);
    let mut ends = Ends {
        takeoff_b: None,
        flight_first: None,
    };
    let s = robot
        .step(
            q,
            qd,
            &mut stride::sim::hybrid::Passive,
            0.0,
            0.0,
            &mut ends,
        )
        .unwrap();
    // takeoff: b back at b0 while extending
    let (qs, qds) = s.takeoff_stance;
    assert!((qs[2] - p.b0).abs() < 1e-9, "b at takeoff = {}", qs[2]);
    assert!(qds[2] > 0.0);
    assert!(ends.takeoff_b.is_some());
    // touchdown: the swing foot on the ground, moving down; the trailing foot, which just
    // left the ground at takeoff, did not trigger it
    let (qf, qdf) = s.touchdown_flight;
    let a2 = flight::POINTS.iter().position(|n| *n == "ankle2").unwrap();
    let a1 = flight::POINTS.iter().position(|n| *n == "ankle1").unwrap();
    let k = flight::point(&robot.model, &qf, &qdf, a2).unwrap();
    assert!(
        k.position.y.abs() < 1e-9,
        "ankle2 height at touchdown {}",
        k.position.y
    );
    assert!((k.jacobian * qdf).y < 0.0, "descending");
    let first = ends.flight_first.unwrap();
    let qf0 = nalgebra::Vector4::new(first[0], first[1], first[2], first[3]);
    assert!(
        flight::position(&robot.model, &qf0, a1).unwrap().y.abs() < 1e-9,
        "the trailing foot starts the flight on the ground"
    );
    assert!(s.flight_duration > 0.05);
    // the stance foot stays pinned: its position is the frame origin throughout
    let ank = stance::POINTS.iter().position(|n| *n == "ankle1").unwrap();
    assert!(stance::position(&robot.model, &qs, ank).unwrap().norm() < 1e-12);
}

#[test]
fn the_branch_search_returns_distinct_periodic_gaits_at_the_speed_asked() {
    // seeds with short and with long flights (sink rates up to 8 m/s) at 3 m/s: every gait
    // returned is periodic at 3 m/s, no two are the same, shortest flight first, and the
    // default gait's branch is among them
    let robot = search_robot(Params::default());
    let map = BipedMap::new(&robot);
    let branches = map.branches_at(3.0, 6, &SearchOptions::default());
    assert!(!branches.is_empty());
    for g in &branches {
        let s = map.apply(&g.x).unwrap();
        assert!(stride::sim::deviation::dist(&s.x_next, &g.x) < 1e-8);
        assert!((s.speed - 3.0).abs() < 1e-8, "{} m/s", s.speed);
    }
    for (i, a) in branches.iter().enumerate() {
        for b in &branches[i + 1..] {
            assert!(stride::sim::deviation::dist(&a.x, &b.x) > 1e-6);
            assert!(a.step.flight_duration <= b.step.flight_duration);
        }
    }
    let d = default_gait();
    assert!(branches
        .iter()
        .any(|g| stride::sim::deviation::dist(&g.x, &d.x) < 1e-6));
    // the long-flight seeds are what they say: the hip sinks at 2 m/s or more at touchdown
    let long = map.seeds_sinking(3.0, &stride::gaits::poincare::LONG_FLIGHT_SINKS);
    assert!(!long.is_empty());
    for (_, x) in long.iter().take(20) {
        let (q, qd) = map.state(x);
        let hip = stance::point(&robot.model, &q, &qd, stance::point::hip).unwrap();
        let sink = -(hip.jacobian * qd).y;
        assert!(sink >= 2.0 - 1e-9, "the hip sinks at {sink} m/s");
    }
}

#[test]
fn the_arclength_continuation_follows_the_family_the_hops_in_place_and_their_running_branch() {
    use stride::gaits::continuation::{ArcEnd, ArclengthOptions};
    let opts = SearchOptions::default();
    let robot = search_robot(Params::default());
    let map = BipedMap::new(&robot);
    let start = default_gait();
    let a = map.family_arclength(start, &ArclengthOptions::default(), &opts, |_| {});
    let (fam, folds, ends) = (a.family, a.folds, a.ends);
    assert!(a.branch_points.is_empty() && a.branches.is_empty());
    // the paper's robot's family has no fold: the ends are the physical ones the speed
    // continuation finds, and every point is a periodic gait on that family
    assert!(folds.is_empty(), "{folds:?}");
    assert_eq!(
        ends,
        [
            ArcEnd::Family(stride::gaits::poincare::FamilyEnd::FlightVanishes),
            ArcEnd::Family(stride::gaits::poincare::FamilyEnd::LegCollapses)
        ]
    );
    let (lo, hi) = fam.range();
    assert!(lo < 2.7 && hi > 4.7, "{lo}..{hi}");
    for g in fam.gaits.iter().step_by(7) {
        let s = map.apply(&g.x).unwrap();
        assert!(stride::sim::deviation::dist(&s.x_next, &g.x) < 1e-8);
        // the speed continuation's gait at the same speed is the same gait
        let same = map.find_gait(g.step.speed, &g.x, &opts).unwrap();
        assert!(stride::sim::deviation::dist(&same.x, &g.x) < 1e-6);
    }
    // with a stiff spring the seeds find a hop in place, which steps in the speed cannot
    // follow; along the curve, the energy (and flight) grows at a speed of zero
    let mut p = Params::default();
    p.set("k", 5000.0);
    let stiff = search_robot(p);
    let map = BipedMap::new(&stiff);
    let hop = map.any_gait(&opts).unwrap();
    assert!(hop.step.speed.abs() < 1e-9);
    let o = ArclengthOptions {
        max_points: 45,
        ..ArclengthOptions::default()
    };
    let arc = map.continue_arclength(&hop, true, &o, &opts, |_| {});
    assert_eq!(arc.gaits.len(), 45);
    assert_eq!(arc.end, ArcEnd::MaxPoints);
    // on the way a second multiplier crosses +1: a family of running gaits meets the hops
    // there, forward and backward (mirror images), each gait periodic and moving
    assert_eq!(arc.branch_points.len(), 1, "{:?}", arc.branch_points);
    let near = &arc.gaits[arc.branch_points[0]];
    let t = stride::gaits::continuation::tangent(&near.jacobian).unwrap();
    let switched = map.switch_branch(
        near,
        &t,
        stride::gaits::continuation::BRANCH_STEP,
        &o,
        &opts,
    );
    assert_eq!(switched.len(), 2);
    let mut speeds = Vec::new();
    for (g, dir) in &switched {
        let short = ArclengthOptions { max_points: 6, ..o };
        let b = map.continue_along(g, dir.clone(), &short, &opts, |_| {});
        for g in &b.gaits {
            let s = map.apply(&g.x).unwrap();
            assert!(stride::sim::deviation::dist(&s.x_next, &g.x) < 1e-8);
            assert!(g.step.speed.abs() > 1e-3, "{} m/s", g.step.speed);
        }
        let last = b.gaits.last().unwrap().step.speed;
        assert!(
            last.abs() > g.step.speed.abs(),
            "the branch runs away from the hops"
        );
        speeds.push(g.step.speed);
    }
    assert!((speeds[0] + speeds[1]).abs() < 1e-6, "{speeds:?}");
    assert!(arc
        .gaits
        .windows(2)
        .all(|w| w[1].step.energy_start > w[0].step.energy_start));
    assert!(arc.arclength.windows(2).all(|w| w[1] > w[0]));
    for g in arc.gaits.iter().step_by(4) {
        assert!(g.step.speed.abs() < 1e-9);
        let s = map.apply(&g.x).unwrap();
        assert!(stride::sim::deviation::dist(&s.x_next, &g.x) < 1e-8);
    }
}
