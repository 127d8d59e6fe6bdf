//! How code generation scales with the robot: the chain family of `stride_codegen::chain`
//! (n links, each a body with inertia), for each n: codegen time (derive, emit + format),
//! operation counts of M, h, G and B together (one generated function, shared subexpressions)
//! and of the impact matrices, and the generated source size.
//!
//! `cargo bench -p stride-codegen --bench scaling` (sizes from STRIDE_CHAIN_SIZES, e.g.
//! `2,4,8,12,16,20,24,30`; default `2,4,6,8,10,12`). One timing per size: codegen of large
//! chains takes seconds, so criterion's repetitions are not used here.

use std::time::Instant;

fn main() {
    let sizes: Vec<usize> = std::env::var("STRIDE_CHAIN_SIZES")
        .unwrap_or_else(|_| "2,4,6,8,10,12".into())
        .split(',')
        .filter_map(|s| s.trim().parse().ok())
        .collect();
    println!(
        "{:>3} {:>10} {:>10} {:>10} {:>12} {:>11} {:>10}",
        "n", "derive_s", "emit_s", "total_s", "ops_M_h_G_B", "ops_impact", "source_kB"
    );
    for n in sizes {
        let text = stride_codegen::chain::chain_model(n);
        let path = format!("model/chain{n}.toml");
        let t0 = Instant::now();
        let derived = stride_codegen::derive(&path, &text).expect("the chain model derives");
        let t_derive = t0.elapsed().as_secs_f64();
        drop(derived);
        let t1 = Instant::now();
        let c = stride_codegen::compile(&path, &text).expect("the chain model compiles");
        let t_compile = t1.elapsed().as_secs_f64();
        let ops = |f: &str| -> usize {
            c.costs
                .iter()
                .filter(|k| k.name.ends_with(f))
                .map(|k| k.ops.total())
                .sum()
        };
        println!(
            "{n:>3} {t_derive:>10.3} {:>10.3} {t_compile:>10.3} {:>12} {:>11} {:>10.1}",
            t_compile - t_derive,
            ops("swing::dynamics"),
            ops("strike::matrices"),
            c.code.len() as f64 / 1e3
        );
    }
}
