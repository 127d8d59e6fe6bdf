//! Generates the chain and tree models of `stride_codegen::chain` with both backends
//! (sizes from STRIDE_EVAL_SIZES, the expanded backend up to STRIDE_EVAL_EXPANDED_MAX) and
//! `cases.rs`, the list of them with closures that evaluate each through the runtime.
use std::fmt::Write;

fn main() {
    let out = std::path::PathBuf::from(std::env::var("OUT_DIR").unwrap());
    println!("cargo:rerun-if-env-changed=STRIDE_EVAL_SIZES");
    println!("cargo:rerun-if-env-changed=STRIDE_EVAL_EXPANDED_MAX");
    println!("cargo:rerun-if-env-changed=STRIDE_EVAL_FAMILIES");
    let list = |k: &str, d: &str| -> Vec<usize> {
        std::env::var(k)
            .unwrap_or_else(|_| d.into())
            .split(',')
            .filter_map(|s| s.trim().parse().ok())
            .collect()
    };
    let sizes = list("STRIDE_EVAL_SIZES", "2,4,8,12,16,24,30");
    let expanded_max = list("STRIDE_EVAL_EXPANDED_MAX", "12").first().copied().unwrap_or(12);
    let families = std::env::var("STRIDE_EVAL_FAMILIES").unwrap_or_else(|_| "chain,tree".into());
    let mut index = String::new();
    let mut cases = String::from("/// Every generated model.\npub static CASES: &[Case] = &[\n");
    for family in ["chain", "tree"] {
        if !families.split(',').any(|f| f.trim() == family) {
            continue;
        }
        for &n in &sizes {
            for backend in ["expanded", "recursive"] {
                if backend == "expanded" && n > expanded_max {
                    continue;
                }
                let text = match family {
                    "chain" => stride_codegen::chain::chain_model_with(n, Some(backend)),
                    _ => stride_codegen::chain::tree_model(n, Some(backend)),
                };
                let name = format!("{family}{n}_{backend}");
                let c = stride_codegen::compile_with(&format!("model/{family}{n}.toml"), &text, "::stride")
                    .unwrap_or_else(|d| panic!("{d}"));
                std::fs::write(out.join(format!("{name}.rs")), c.code).unwrap();
                writeln!(index, "#[allow(clippy::all, unused_parens, missing_docs, non_snake_case, dead_code)]\npub mod {name} {{ include!(concat!(env!(\"OUT_DIR\"), \"/{name}.rs\")); }}").unwrap();
                let impact = if family == "chain" {
                    format!("Some({{ let i = {name}::strike::matrices(&m, &q); (i.a_minus.iter().copied().collect(), i.a_plus.iter().copied().collect()) }})")
                } else {
                    "None".to_string()
                };
                let last = n - 1;
                writeln!(
                    cases,
                    "    Case {{ family: \"{family}\", n: {n}, backend: \"{backend}\",
        dynamics: |x| {{ let m = {name}::Model::default(); let q = nalgebra::SVector::<f64, {n}>::from_fn(|i, _| x[i % x.len()]); let d = <{name}::swing::Phase as Phase<{n}, 0>>::dynamics(&m, &q, &q); d.mass[(0, 0)] + d.coriolis[(0, {last})] + d.gravity[0] }},
        derivatives: |x| {{ let m = {name}::Model::default(); let q = nalgebra::SVector::<f64, {n}>::from_fn(|i, _| x[i % x.len()]); let (d, dd) = <{name}::swing::Phase as Phase<{n}, 0>>::derivatives(&m, &q, &q); d.mass[(0, 0)] + dd.mass[{last}][(0, {last})] + dd.coriolis_q[(0, {last})] + dd.gravity[(0, 0)] }},
        sample: |qv, qdv| {{ let m = {name}::Model::default(); let q = nalgebra::SVector::<f64, {n}>::from_column_slice(qv); let qd = nalgebra::SVector::<f64, {n}>::from_column_slice(qdv);
            let (d, dd) = <{name}::swing::Phase as Phase<{n}, 0>>::derivatives(&m, &q, &qd);
            let tip = <{name}::swing::Phase as Phase<{n}, 0>>::point(&m, &q, &qd, {name}::swing::POINTS.len() - 1).unwrap();
            Sample {{ mass: d.mass.iter().copied().collect(), coriolis: d.coriolis.iter().copied().collect(), gravity: d.gravity.iter().copied().collect(),
                dmass: dd.mass.iter().map(|x| x.iter().copied().collect()).collect(), coriolis_q: dd.coriolis_q.iter().copied().collect(), gravity_q: dd.gravity.iter().copied().collect(),
                kinetic: <{name}::swing::Phase as Phase<{n}, 0>>::kinetic_energy(&m, &q, &qd), potential: <{name}::swing::Phase as Phase<{n}, 0>>::potential_energy(&m, &q),
                com: tip.position.iter().chain(tip.jacobian.iter()).chain(tip.jdot_qd.iter()).copied().collect(),
                impact: {impact} }} }} }},"
                )
                .unwrap();
            }
        }
    }
    cases.push_str("];\n");
    std::fs::write(out.join("cases.rs"), index + &cases).unwrap();
}
