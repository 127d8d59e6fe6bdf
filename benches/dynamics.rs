//! One evaluation of the generated dynamics: stance M+h+G(+B), flight M+h+G(+B), the touchdown map.
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use nalgebra::{Vector3, Vector4};
use stride::models::telescopic_biped::{flight, stance, touchdown, Model};

fn bench(c: &mut Criterion) {
    let model = Model::default();
    let (qs, qds) = (Vector3::new(1.2, 0.6, 0.78), Vector3::new(-2.0, 1.5, -0.3));
    let (qf, qdf) = (
        Vector4::new(1.2, 0.6, 0.0, 1.2),
        Vector4::new(-2.0, 1.5, 3.0, -1.0),
    );
    c.bench_function("stance dynamics (M, h, G, B)", |b| {
        b.iter(|| stance::dynamics(black_box(&model), black_box(&qs), black_box(&qds)))
    });
    c.bench_function("flight dynamics (M, h, G, B)", |b| {
        b.iter(|| flight::dynamics(black_box(&model), black_box(&qf), black_box(&qdf)))
    });
    c.bench_function("touchdown map (relabel, A-, A+, solve)", |b| {
        b.iter(|| touchdown::apply(black_box(&model), black_box(&qf), black_box(&qdf)))
    });
    c.bench_function("touchdown matrices only", |b| {
        b.iter(|| touchdown::matrices(black_box(&model), black_box(&qf)))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
