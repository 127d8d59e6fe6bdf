//! One passive step at the default gait, one Poincaré Jacobian (variational and by central
//! differences), one gait search from a nearby guess (with either Jacobian), one symmetric
//! search (every seed of `stride::gaits::symmetric`, at the defaults and at k = 4000 N/m) and one
//! whole search of every family (`stride::gaits::atlas`, what `stride gaits` runs).
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use stride::gaits::poincare::SearchOptions;
use stride::models::telescopic_biped::Params;
use stride::models::telescopic_biped::{Hybrid as Biped, Model, PoincareMap as BipedMap};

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
    eprintln!(
        "rhs evaluations per passive step at the default gait (rtol 1e-10): {}",
        g.step.rhs_evals
    );
    let x = g.x.clone();
    c.bench_function("passive step at the default gait (rtol 1e-10)", |b| {
        b.iter(|| map.apply(black_box(&x)).unwrap())
    });
    c.bench_function("Poincaré Jacobian (central differences, 11 steps)", |b| {
        b.iter(|| map.jacobian(black_box(&x), 1e-6).unwrap())
    });
    c.bench_function(
        "Poincaré Jacobian (variational equations, 1 recorded step)",
        |b| b.iter(|| map.variational_jacobian(black_box(&x)).unwrap()),
    );
    // a guess 1 % off the fixed point
    let guess: Vec<f64> = x.iter().map(|v| v * 1.01).collect();
    let mut group = c.benchmark_group("gait search");
    group.sample_size(20);
    group.bench_function("LM from a 1 % guess, with multipliers", |b| {
        b.iter(|| {
            map.find_gait(DEFAULT_SPEED, black_box(&guess), &SearchOptions::default())
                .unwrap()
        })
    });
    let differences = SearchOptions {
        jacobian: stride::gaits::poincare::JacobianMethod::CentralDifferences,
        ..SearchOptions::default()
    };
    group.bench_function("LM from a 1 % guess, central-difference Jacobians", |b| {
        b.iter(|| {
            map.find_gait(DEFAULT_SPEED, black_box(&guess), &differences)
                .unwrap()
        })
    });
    group.finish();
    let mut group = c.benchmark_group("symmetric and whole search");
    group.sample_size(10);
    for k in [1000.0, 4000.0] {
        let mut stiff = Biped::new(Model::new(Params { k, ..p.clone() }));
        stiff.limits.min_normal_fraction = f64::NEG_INFINITY;
        let map = BipedMap::new(&stiff);
        group.bench_function(format!("symmetric gaits, k = {k} N/m"), |b| {
            b.iter(|| map.symmetric_gaits(&Default::default(), &SearchOptions::default()))
        });
        group.bench_function(format!("every family (atlas), k = {k} N/m"), |b| {
            b.iter(|| {
                map.atlas(
                    &Default::default(),
                    &SearchOptions::default(),
                    Vec::new(),
                    |_| {},
                )
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
