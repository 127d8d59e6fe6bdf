//! The constrained stance controller: one sample's QP (at the stance start from a 4 %
//! deviation, with the ZMP constraint binding) by the active-set method and by Clarabel, and
//! one controlled step from 1 % on a 0.30 m foot with each.
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use stride::control::constrained::{
    run_constrained, Constrained, ConstrainedController, QpSolver, Settings,
};
use stride::experiments::controlled::{FtcOptions, Setup};
use stride::models::telescopic_biped::{Hybrid, PoincareMap, Robot};
use stride::sim::deviation::deviate_along;

fn bench(c: &mut Criterion) {
    let o = FtcOptions::paper_case(0.04, 1);
    let entry = stride::catalog::find_model("telescopic_biped").unwrap();
    let s = Setup::<Robot, 3, 3, 4, 1>::from_options(entry, &o).unwrap();
    let belief = Hybrid::new(s.controller_model.clone()).without_contact_check();
    let plant = Hybrid::from_values(&s.plant_values).unwrap();
    let map = PoincareMap::new(&plant);
    let x4 = deviate_along(&s.gait.x, 0.04);
    let (q, qd) = map.state(&x4);
    let x1 = deviate_along(&s.gait.x, 0.01);
    let mut g = c.benchmark_group("constrained");
    for (name, solver) in [
        ("active set", QpSolver::ActiveSet),
        ("Clarabel", QpSolver::Clarabel),
    ] {
        let settings = Settings {
            solver,
            ..Settings::with_foot(0.30)
        };
        let ctrl = Constrained::start(&s.reference, &belief, &s.gains, &settings, &q, &qd).unwrap();
        let r = ctrl.solve(0.0, &q, &qd).unwrap();
        eprintln!(
            "{name}, sample at 4 %: {} iterations, ZMP binding {}, u = {:?}, law {:?}",
            r.iterations,
            r.binding.zmp,
            r.u.as_slice(),
            r.u_law.as_slice()
        );
        g.sample_size(100);
        g.bench_function(
            format!("one sample's QP, stance start from 4 % ({name})"),
            |b| b.iter(|| ctrl.solve(0.0, black_box(&q), black_box(&qd))),
        );
        g.sample_size(10);
        g.bench_function(format!("one step from 1 %, 0.30 m foot ({name})"), |b| {
            b.iter(|| {
                run_constrained(
                    &map,
                    &ConstrainedController {
                        belief: &belief,
                        reference: &s.reference,
                        gains: &s.gains,
                        settings: &settings,
                    },
                    black_box(&x1),
                    &s.gait.x,
                    1,
                )
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
