//! Generates the chain benchmark models (sizes from STRIDE_CHAIN_EVAL_SIZES, default 2,4,8,12).
use std::fmt::Write;

fn main() {
    let out = std::path::PathBuf::from(std::env::var("OUT_DIR").unwrap());
    println!("cargo:rerun-if-env-changed=STRIDE_CHAIN_EVAL_SIZES");
    let sizes: Vec<usize> = std::env::var("STRIDE_CHAIN_EVAL_SIZES")
        .unwrap_or_else(|_| "2,4,8,12".into())
        .split(',')
        .filter_map(|s| s.trim().parse().ok())
        .collect();
    let mut index = String::new();
    let mut list = String::from("/// (links, evaluation of M, h, G and B at a state)\npub const CHAINS: &[(usize, fn(&[f64]) -> f64)] = &[\n");
    for n in &sizes {
        let path = format!("model/chain{n}.toml");
        let c = stride_codegen::compile_with(&path, &stride_codegen::chain::chain_model(*n), "::stride")
            .unwrap_or_else(|d| panic!("{d}"));
        std::fs::write(out.join(format!("chain{n}.rs")), c.code).unwrap();
        writeln!(index, "#[allow(clippy::all, unused_parens, missing_docs, non_snake_case, dead_code)]\npub mod chain{n} {{ include!(concat!(env!(\"OUT_DIR\"), \"/chain{n}.rs\")); }}").unwrap();
        writeln!(list, "    ({n}, |x| {{ use stride::model::phase::Phase as _; let m = chain{n}::Model::default(); let q = nalgebra::SVector::<f64, {n}>::from_fn(|i, _| x[i % x.len()]); let d = chain{n}::swing::Phase::dynamics(&m, &q, &q); d.mass[(0, 0)] + d.coriolis[(0, {last})] + d.gravity[0] }}),", last = n - 1).unwrap();
    }
    list.push_str("];\n");
    std::fs::write(out.join("chains.rs"), index + &list).unwrap();
}
