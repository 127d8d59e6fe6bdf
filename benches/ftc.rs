//! One controlled step of the finite-time controller (from a 4 % deviation and on the gait),
//! and from 4 % with each integration method for the stance (DP5(4), DOP853, Rodas4, Rodas5P,
//! each at the default tolerances), and with auto at rtol = atol = 1e-8 and 1e-9.
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use stride::experiments::controlled::{FtcOptions, Setup};
use stride::models::telescopic_biped::Robot;
use stride::sim::deviation::deviate_along;

fn bench(c: &mut Criterion) {
    let o = FtcOptions::paper_case(0.04, 1);
    let entry = stride::catalog::find_model("telescopic_biped").unwrap();
    let s = Setup::<Robot, 3, 3, 4, 1>::from_options(entry, &o).unwrap();
    let plant = s.plant();
    let x4 = deviate_along(&s.gait.x, 0.04);
    let mut g = c.benchmark_group("controlled step");
    g.sample_size(20);
    g.bench_function("from 4 %, with the 1000-sample ZMP analysis", |b| {
        b.iter(|| s.run(&plant, black_box(&x4), 1))
    });
    g.bench_function("on the gait, with the 1000-sample ZMP analysis", |b| {
        b.iter(|| s.run(&plant, black_box(&s.gait.x), 1))
    });
    // the plant's integrator (`--integrator`; the default auto is Rodas5P for a stance under feedback)
    for (name, integrator) in [
        ("dp5", stride::numerics::integrate::Integrator::Dp5),
        ("dop853", stride::numerics::integrate::Integrator::Dop853),
        ("rodas4", stride::numerics::integrate::Integrator::Rodas4),
        ("rodas5p", stride::numerics::integrate::Integrator::Rodas5p),
    ] {
        let mut p = s.plant();
        p.integrator = integrator;
        let run = s.run(&p, &x4, 1);
        eprintln!(
            "{name}: touchdown error {:.3e}, position error at T_cs {:.3e}, foot length {:.6} m",
            run.steps[0].touchdown_error_norm,
            run.steps[0].position_error_at_t_cs,
            run.steps[0].foot_length
        );
        g.bench_function(format!("from 4 %, stance with {name}"), |b| {
            b.iter(|| s.run(&p, black_box(&x4), 1))
        });
    }
    // auto's method at looser tolerances: what the 1 ms per controlled step costs in
    // accuracy (the touchdown state against the default run's)
    let reference_run = s.run(&plant, &x4, 1);
    for rtol in [1e-8, 1e-9] {
        let mut p = s.plant();
        p.tol.rtol = rtol;
        p.tol.atol = rtol;
        let run = s.run(&p, &x4, 1);
        let (a, b) = (&run.steps[0], &reference_run.steps[0]);
        eprintln!(
            "auto at rtol {rtol:.0e}: touchdown error {:.3e} (default {:.3e}), foot length {:.6} m (default {:.6} m)",
            a.touchdown_error_norm, b.touchdown_error_norm, a.foot_length, b.foot_length
        );
        g.bench_function(format!("from 4 %, auto at rtol {rtol:.0e}"), |bch| {
            bch.iter(|| s.run(&p, black_box(&x4), 1))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
