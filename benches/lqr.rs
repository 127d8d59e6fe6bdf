//! The event-based LQR's design cost at the default gait: one linearization of the controlled
//! Poincaré map (variational: one recorded step; central differences: 2 (5 + 3) + 1 = 17
//! full steps) and one DARE solve on its (A, B).
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use nalgebra::DMatrix;
use stride::control::lqr::{
    linearize, linearize_variational, ControlledMap, FdSteps, Parametrization, DEFAULT_Q, DEFAULT_R,
};
use stride::gaits::poincare::SearchOptions;
use stride::models::telescopic_biped::Params;
use stride::models::telescopic_biped::{Hybrid as Biped, Model, PoincareMap as BipedMap, Robot};
use stride::numerics::dare::solve_dare;

/// The paper's robot's default gait speed (its model file's `[robot.gait] speed`).
const DEFAULT_SPEED: f64 = 3.0;

fn bench(c: &mut Criterion) {
    let p = Params::default();
    let mut robot = Biped::new(Model::new(p.clone()));
    robot.limits.min_normal_fraction = f64::NEG_INFINITY;
    let map = BipedMap::new(&robot);
    let g = map
        .gait_at(DEFAULT_SPEED, &SearchOptions::default())
        .unwrap();
    let cmap = ControlledMap {
        map: &map,
        param: Parametrization::new::<Robot, 3, 3, 4, 1>(1, g.step.stance_duration),
    };
    let fd = FdSteps::default();
    let lin = linearize(&cmap, &g.x, &fd).unwrap();
    let q = DMatrix::identity(5, 5) * DEFAULT_Q;
    let r = DMatrix::identity(3, 3) * DEFAULT_R;
    let sol = solve_dare(&lin.a, &lin.b, &q, &r).unwrap();
    eprintln!("DARE at the default gait: {} doubling iterations, residual {:.1e}, closed-loop spectral radius {:.4}", sol.iterations, sol.residual, sol.closed_loop_spectral_radius);
    let mut group = c.benchmark_group("lqr");
    group.sample_size(30);
    group.bench_function(
        "linearization of P(x, u) at the default gait (17 steps)",
        |b| b.iter(|| linearize(&cmap, black_box(&g.x), &fd).unwrap()),
    );
    group.bench_function(
        "linearization of P(x, u) at the default gait (variational, 1 step)",
        |b| b.iter(|| linearize_variational(&cmap, black_box(&g.x)).unwrap()),
    );
    group.finish();
    c.bench_function("DARE solve, 5 states x 3 inputs (doubling)", |b| {
        b.iter(|| solve_dare(black_box(&lin.a), black_box(&lin.b), &q, &r).unwrap())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
