//! Work-precision of stride's integrators: for a passive step at the default gait and for its
//! stance phase alone (until the takeoff event), the error against a tight reference
//! solution (DOP853 at rtol = atol = 1e-14, events to 1e-15 s) and the time per run, over
//! tolerances 1e-6 … 1e-12 for DP5(4) and DOP853 (the default DOP853 is its 1e-11 row). The
//! errors and evaluation counts are printed on stderr before criterion's medians; the README's
//! integration table is this.
use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion};
use nalgebra::Vector3;
use std::time::Duration;
use stride::gait::SearchOptions;
use stride::hybrid::{NoRecord, Passive};
use stride::integrate::{Integrator, Tolerances};
use stride::models::telescopic_biped::{Hybrid as Biped, Model, PoincareMap as BipedMap};

/// The paper's robot's default gait speed (its model file's `[robot.gait] speed`).
const DEFAULT_SPEED: f64 = 3.0;
const TOLERANCES: [f64; 5] = [1e-6, 1e-8, 1e-10, 1e-11, 1e-12];
const METHODS: [(&str, Integrator); 2] = [("dp5", Integrator::Dp5), ("dop853", Integrator::Dop853)];

fn robot(integrator: Integrator, rtol: f64, event_tol: f64) -> Biped {
    let mut r = Biped::new(Model::default()).without_contact_check();
    r.integrator = integrator;
    r.tol = Tolerances {
        rtol,
        atol: rtol,
        event_tol,
        // each method at the tolerance printed
        dop853_scale: 1.0,
        ..Tolerances::default()
    };
    r
}

/// Largest difference of two stance states `(q, q̇)`.
fn diff(a: &(Vector3<f64>, Vector3<f64>), b: &(Vector3<f64>, Vector3<f64>)) -> f64 {
    (a.0 - b.0).amax().max((a.1 - b.1).amax())
}

fn bench(c: &mut Criterion) {
    let search = Biped::new(Model::default()).without_contact_check();
    let gait = BipedMap::new(&search)
        .gait_at(DEFAULT_SPEED, &SearchOptions::default())
        .expect("the default gait exists");
    let (q0, qd0) = BipedMap::new(&search).state(&gait.x);
    let tight = robot(Integrator::Dop853, 1e-14, 1e-15);
    let step_ref = tight.passive_step(q0, qd0).expect("reference step").next;
    let st = tight
        .stance(q0, qd0, &mut Passive, 0.0, 0.0, &mut NoRecord)
        .expect("reference stance");
    let stance_ref = (st.q, st.qd);
    eprintln!("work-precision at the {DEFAULT_SPEED} m/s gait: max |error| of (q, q̇) against DOP853 at 1e-14");
    eprintln!(
        "{:>8} {:>7} {:>12} {:>7} {:>12} {:>7}",
        "method", "rtol", "step error", "evals", "stance err", "evals"
    );
    for (name, m) in METHODS {
        for rtol in TOLERANCES {
            let r = robot(m, rtol, 1e-12);
            let s = r.passive_step(q0, qd0).expect("a passive step");
            let e = r
                .stance(q0, qd0, &mut Passive, 0.0, 0.0, &mut NoRecord)
                .expect("a stance");
            eprintln!(
                "{name:>8} {rtol:>7.0e} {:>12.2e} {:>7} {:>12.2e} {:>7}",
                diff(&s.next, &step_ref),
                s.stats.rhs_evals,
                diff(&(e.q, e.qd), &stance_ref),
                e.stats.rhs_evals
            );
        }
    }
    for (what, stance_only) in [("passive step", false), ("stance to takeoff", true)] {
        let mut g = c.benchmark_group(format!("work-precision {what}"));
        g.sample_size(20)
            .warm_up_time(Duration::from_millis(500))
            .measurement_time(Duration::from_secs(2));
        for (name, m) in METHODS {
            for rtol in TOLERANCES {
                let r = robot(m, rtol, 1e-12);
                g.bench_with_input(BenchmarkId::new(name, rtol), &r, |b, r| {
                    if stance_only {
                        b.iter(|| {
                            r.stance(black_box(q0), qd0, &mut Passive, 0.0, 0.0, &mut NoRecord)
                                .unwrap()
                        })
                    } else {
                        b.iter(|| r.passive_step(black_box(q0), qd0).unwrap())
                    }
                });
            }
        }
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
