//! The integration methods on the paper's biped: DP5(4) and DOP853 give the same passive step
//! to the tolerance, locate its events, and DOP853's lazily built interpolant changes nothing
//! but the evaluation count.

use nalgebra::Vector3;
use stride::gaits::poincare::SearchOptions;
use stride::models::telescopic_biped::{flight, Hybrid as Biped, Model, Params, PoincareMap};
use stride::numerics::integrate::{Integrator, Tolerances};
use stride::sim::hybrid::{NoRecord, Passive, Recorder, Sample, Step};

/// The paper's robot's default gait speed (its model file's `[robot.gait] speed`).
const DEFAULT_SPEED: f64 = 3.0;

fn robot(integrator: Integrator, rtol: f64) -> Biped {
    let mut r = Biped::new(Model::default()).without_contact_check();
    r.integrator = integrator;
    r.tol = Tolerances {
        rtol,
        atol: rtol,
        dop853_scale: 1.0,
        ..Tolerances::default()
    };
    r
}

fn gait_start() -> (Vector3<f64>, Vector3<f64>) {
    let r = robot(Integrator::Auto, 1e-10);
    let map = PoincareMap::new(&r);
    let g = map
        .gait_at(DEFAULT_SPEED, &SearchOptions::default())
        .expect("the default gait");
    map.state(&g.x)
}

/// Largest difference between the states just after touchdown of two steps.
fn diff(a: &Step<3, 4>, b: &Step<3, 4>) -> f64 {
    (a.next.0 - b.next.0)
        .amax()
        .max((a.next.1 - b.next.1).amax())
}

#[test]
fn both_methods_give_the_same_passive_step_to_the_tolerance() {
    let (q, qd) = gait_start();
    let tight = robot(Integrator::Dop853, 1e-13)
        .passive_step(q, qd)
        .unwrap();
    let dp5 = robot(Integrator::Dp5, 1e-10).passive_step(q, qd).unwrap();
    let dop853 = robot(Integrator::Dop853, 1e-10)
        .passive_step(q, qd)
        .unwrap();
    // a global error of 1e-8 at rtol 1e-10 would be a broken method (both are near 1e-9)
    assert!(diff(&dp5, &tight) < 1e-8, "DP5: {:e}", diff(&dp5, &tight));
    assert!(
        diff(&dop853, &tight) < 1e-8,
        "DOP853: {:e}",
        diff(&dop853, &tight)
    );
    assert!(
        diff(&dp5, &dop853) < 1e-8,
        "DP5 vs DOP853: {:e}",
        diff(&dp5, &dop853)
    );
    assert!((dp5.stance_duration - dop853.stance_duration).abs() < 1e-9);
    assert!((dp5.flight_duration - dop853.flight_duration).abs() < 1e-9);
    // DOP853 needs fewer evaluations at this tolerance
    assert!(
        dop853.stats.rhs_evals < dp5.stats.rhs_evals,
        "{:?} vs {:?}",
        dop853.stats,
        dp5.stats
    );
    // tightening the tolerance converges: each method's error falls with rtol
    for m in [Integrator::Dp5, Integrator::Dop853] {
        let loose = robot(m, 1e-8).passive_step(q, qd).unwrap();
        let fine = robot(m, 1e-11).passive_step(q, qd).unwrap();
        assert!(
            diff(&fine, &tight) < diff(&loose, &tight) / 10.0,
            "{m:?}: {:e} at 1e-11 vs {:e} at 1e-8",
            diff(&fine, &tight),
            diff(&loose, &tight)
        );
    }
}

/// Records every step's interpolant and checks that consecutive steps join.
#[derive(Default)]
struct Joins {
    stance_end: Option<(f64, Vector3<f64>)>,
    worst_gap: f64,
    steps: usize,
    last_t1: Option<f64>,
}

impl Recorder<3, 4> for Joins {
    fn stance(&mut self, s: &Sample<'_, 3>) {
        if let Some((t, y)) = self.stance_end {
            assert!((s.dense.t0 - t).abs() < 1e-15, "steps are contiguous");
            let gap = (s.dense.at(s.dense.t0).column(0) - y).amax();
            self.worst_gap = self.worst_gap.max(gap);
        }
        self.stance_end = Some((s.dense.t1(), s.dense.at(s.dense.t1()).column(0).into()));
        self.last_t1 = Some(s.dense.t1());
        self.steps += 1;
    }
}

#[test]
fn dop853_locates_the_events_and_its_lazy_interpolant_changes_nothing() {
    let (q, qd) = gait_start();
    let p = Params::default();
    let r = robot(Integrator::Dop853, 1e-10);
    let quiet = r.passive_step(q, qd).unwrap();
    let mut joins = Joins::default();
    let recorded = r.step(q, qd, &mut Passive, 0.0, 0.0, &mut joins).unwrap();
    // the same trajectory, only the interpolants' evaluations added
    assert_eq!(quiet.next, recorded.next);
    assert_eq!(quiet.stance_duration, recorded.stance_duration);
    assert!(recorded.stats.rhs_evals > quiet.stats.rhs_evals);
    assert_eq!(recorded.stats.accepted, quiet.stats.accepted);
    // the interpolants join, and the last one ends at the takeoff
    assert!(
        joins.steps > 5 && joins.worst_gap < 1e-13,
        "gap {}",
        joins.worst_gap
    );
    assert!((joins.last_t1.unwrap() - recorded.stance_duration).abs() < 1e-15);
    // takeoff: the leg back at its rest length b0, extending; touchdown: the swing foot on
    // the ground, descending
    let (qs, qds) = recorded.takeoff_stance;
    assert!((qs[2] - p.b0).abs() < 1e-10, "b at takeoff {}", qs[2]);
    assert!(qds[2] > 0.0);
    let (qf, qdf) = recorded.touchdown_flight;
    let a2 = flight::POINTS.iter().position(|n| *n == "ankle2").unwrap();
    let k = flight::point(&r.model, &qf, &qdf, a2).unwrap();
    assert!(k.position.y.abs() < 1e-10, "ankle2 height {}", k.position.y);
    assert!((k.jacobian * qdf).y < 0.0);
    // and a stance alone ends where the step's stance ended
    let alone = r
        .stance(q, qd, &mut Passive, 0.0, 0.0, &mut NoRecord)
        .unwrap();
    assert_eq!((alone.q, alone.qd), recorded.takeoff_stance);
}

#[test]
fn at_the_default_tolerances_dop853_is_more_accurate_with_fewer_evaluations() {
    let (q, qd) = gait_start();
    let tight = robot(Integrator::Dop853, 1e-13)
        .passive_step(q, qd)
        .unwrap();
    let default = |m| {
        let mut r = Biped::new(Model::default()).without_contact_check();
        r.integrator = m;
        r.passive_step(q, qd).unwrap()
    };
    let (dp5, dop853) = (default(Integrator::Dp5), default(Integrator::Dop853));
    assert!(
        diff(&dop853, &tight) < diff(&dp5, &tight) && diff(&dop853, &tight) < 1e-9,
        "errors DP5 {:e}, DOP853 {:e}",
        diff(&dp5, &tight),
        diff(&dop853, &tight)
    );
    assert!(dop853.stats.rhs_evals < dp5.stats.rhs_evals);
}
