//! One `dynamics` call (M, h, G, B) and one `derivatives` call of every generated chain and
//! tree, by backend (criterion medians).
use criterion::{black_box, criterion_group, criterion_main, Criterion};

fn eval(c: &mut Criterion) {
    let x = [0.3, -0.7, 1.1, 0.4, -1.3, 0.9, 0.2];
    for case in stride_scaling_bench::CASES {
        let id = format!("{}{} {}", case.family, case.n, case.backend);
        c.bench_function(&format!("{id}: dynamics"), |b| b.iter(|| (case.dynamics)(black_box(&x))));
        c.bench_function(&format!("{id}: derivatives"), |b| b.iter(|| (case.derivatives)(black_box(&x))));
    }
}

criterion_group!(benches, eval);
criterion_main!(benches);
