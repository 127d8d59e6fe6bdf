//! The Jacobian of the state right-hand side `[q̇; q̈]` of the paper's robot: closed form from
//! the generated derivatives (`stride::model::linearize::rhs_jacobian`) against central differences
//! of the right-hand side (`stride::numerics::jacobian::central_differences`, 4N dynamics evaluations).
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use nalgebra::{SVector, Vector1, Vector3, Vector4};
use stride::model::phase::Phase;
use stride::models::telescopic_biped::{flight, stance, Model};

/// `[q̇; q̈]` at `x = [q; q̇]` through the generated dynamics.
fn rhs<P: Phase<N, U>, const N: usize, const U: usize>(
    model: &P::Model,
    x: &[f64],
    u: &SVector<f64, U>,
) -> Result<Vec<f64>, ()> {
    let (q, qd) = (
        SVector::<f64, N>::from_column_slice(&x[..N]),
        SVector::<f64, N>::from_column_slice(&x[N..]),
    );
    let a = P::dynamics(model, &q, &qd).acceleration(&qd, u).ok_or(())?;
    Ok(qd.iter().chain(a.iter()).copied().collect())
}

fn by_differences<P: Phase<N, U>, const N: usize, const U: usize>(
    model: &P::Model,
    x: &[f64],
    u: &SVector<f64, U>,
) -> nalgebra::DMatrix<f64> {
    stride::numerics::jacobian::central_differences(
        x,
        2 * N,
        |_, v| 1e-6 * v.abs().max(1.0),
        |y| rhs::<P, N, U>(model, y, u),
    )
    .unwrap()
}

fn bench(c: &mut Criterion) {
    let model = Model::default();
    let (qs, qds) = (Vector3::new(1.2, 0.6, 0.78), Vector3::new(-2.0, 1.5, -0.3));
    let us = Vector3::new(3.0, -5.0, 1.0);
    let xs: Vec<f64> = qs.iter().chain(qds.iter()).copied().collect();
    let (qf, qdf) = (
        Vector4::new(1.2, 0.6, 0.0, 1.2),
        Vector4::new(-2.0, 1.5, 3.0, -1.0),
    );
    let uf = Vector1::new(2.0);
    let xf: Vec<f64> = qf.iter().chain(qdf.iter()).copied().collect();
    c.bench_function(
        "stance derivatives (M, h, G, B and their derivatives)",
        |b| b.iter(|| stance::derivatives(black_box(&model), black_box(&qs), black_box(&qds))),
    );
    c.bench_function("stance rhs Jacobian 6x6, closed form", |b| {
        b.iter(|| {
            stride::model::linearize::rhs_jacobian::<stance::Phase, 3, 3>(
                black_box(&model),
                black_box(&qs),
                black_box(&qds),
                black_box(&us),
            )
        })
    });
    let (mut js, mut ju) = (
        nalgebra::DMatrix::zeros(6, 6),
        nalgebra::DMatrix::zeros(6, 3),
    );
    c.bench_function("stance rhs Jacobian 6x6, closed form, into storage", |b| {
        b.iter(|| {
            stride::model::linearize::rhs_jacobian_into::<stance::Phase, 3, 3>(
                black_box(&model),
                black_box(&qs),
                black_box(&qds),
                black_box(&us),
                &mut js,
                &mut ju,
            )
        })
    });
    c.bench_function("stance rhs Jacobian 6x6, central differences", |b| {
        b.iter(|| by_differences::<stance::Phase, 3, 3>(black_box(&model), black_box(&xs), &us))
    });
    c.bench_function("flight rhs Jacobian 8x8, closed form", |b| {
        b.iter(|| {
            stride::model::linearize::rhs_jacobian::<flight::Phase, 4, 1>(
                black_box(&model),
                black_box(&qf),
                black_box(&qdf),
                black_box(&uf),
            )
        })
    });
    c.bench_function("flight rhs Jacobian 8x8, central differences", |b| {
        b.iter(|| by_differences::<flight::Phase, 4, 1>(black_box(&model), black_box(&xf), &uf))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
