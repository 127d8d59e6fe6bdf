//! One evaluation of M, h, G and B of an n-link chain of bodies (median, criterion).
use criterion::{black_box, criterion_group, criterion_main, Criterion};

fn chains(c: &mut Criterion) {
    let x = [0.3, -0.7, 1.1, 0.4, -1.3, 0.9, 0.2];
    for (n, eval) in stride_chain_bench::CHAINS {
        c.bench_function(&format!("chain{n}: M, h, G, B"), |b| b.iter(|| eval(black_box(&x))));
    }
}

criterion_group!(benches, chains);
criterion_main!(benches);
