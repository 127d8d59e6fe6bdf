//! How code generation scales with the robot, for both backends: the chain and branched-tree
//! families of `stride_codegen::chain` (n links, each a body with inertia). For each model
//! and backend: codegen time (derive, then emit + format), operation counts of `dynamics`
//! (M, h, G, B in one function, shared subexpressions), `derivatives`, `kinetic_energy` and
//! the chain's impact matrices, and the generated source size.
//!
//! `cargo bench -p stride-codegen --bench scaling`. Environment:
//! - `STRIDE_CHAIN_SIZES` (default `2,4,6,8,10,12`), e.g. `2,4,6,8,10,12,16,20,24,30`;
//! - `STRIDE_EXPANDED_MAX` (default 16): the largest n derived in the expanded form (n = 24
//!   takes minutes);
//! - `STRIDE_TREES=0` leaves the branched trees out;
//! - `STRIDE_SCALING_DUMP=dir` writes each generated file there;
//! - `STRIDE_SCALING_CSV=path` writes the rows as CSV, `STRIDE_SCALING_SVG=path` the
//!   log-log plot of docs/scaling.svg.
//!
//! One timing per model: codegen of large models takes seconds, so criterion's repetitions
//! are not used here.

use std::time::Instant;

/// One measured model.
struct Row {
    family: &'static str,
    n: usize,
    backend: &'static str,
    derive_s: f64,
    total_s: f64,
    ops_dynamics: usize,
    ops_derivatives: usize,
    ops_kinetic: usize,
    ops_impact: usize,
    source_kb: f64,
}

fn measure(family: &'static str, n: usize, backend: &'static str, text: &str) -> Row {
    let path = format!("model/{family}{n}.toml");
    let t0 = Instant::now();
    let derived = stride_codegen::derive(&path, text).expect("the model derives");
    let derive_s = t0.elapsed().as_secs_f64();
    drop(derived);
    let t1 = Instant::now();
    let c = stride_codegen::compile(&path, text).expect("the model compiles");
    let total_s = t1.elapsed().as_secs_f64();
    if let Ok(dir) = std::env::var("STRIDE_SCALING_DUMP") {
        let f = std::path::Path::new(&dir).join(format!("{family}{n}_{backend}.rs"));
        std::fs::write(&f, &c.code).expect("write the generated code");
    }
    let ops = |f: &str| -> usize {
        c.costs
            .iter()
            .filter(|k| k.name.ends_with(f))
            .map(|k| k.ops.total())
            .sum()
    };
    Row {
        family,
        n,
        backend,
        derive_s,
        total_s,
        ops_dynamics: ops("swing::dynamics"),
        ops_derivatives: ops("swing::derivatives"),
        ops_kinetic: ops("swing::kinetic_energy"),
        ops_impact: ops("strike::matrices"),
        source_kb: c.code.len() as f64 / 1e3,
    }
}

fn main() {
    let env_list = |k: &str, d: &str| -> Vec<usize> {
        std::env::var(k)
            .unwrap_or_else(|_| d.into())
            .split(',')
            .filter_map(|s| s.trim().parse().ok())
            .collect()
    };
    let sizes = env_list("STRIDE_CHAIN_SIZES", "2,4,6,8,10,12");
    let expanded_max = env_list("STRIDE_EXPANDED_MAX", "16")
        .first()
        .copied()
        .unwrap_or(16);
    let trees = std::env::var("STRIDE_TREES").map_or(true, |v| v != "0");
    println!(
        "{:<6} {:>3} {:<9} {:>9} {:>9} {:>10} {:>12} {:>9} {:>10} {:>10}",
        "model",
        "n",
        "backend",
        "derive_s",
        "total_s",
        "ops_dyn",
        "ops_derivs",
        "ops_T",
        "ops_impact",
        "source_kB"
    );
    let mut rows = Vec::new();
    for &n in &sizes {
        for backend in ["expanded", "recursive"] {
            if backend == "expanded" && n > expanded_max {
                continue;
            }
            let mut cases = vec![(
                "chain",
                stride_codegen::chain::chain_model_with(n, Some(backend)),
            )];
            if trees {
                cases.push(("tree", stride_codegen::chain::tree_model(n, Some(backend))));
            }
            for (family, text) in cases {
                let r = measure(family, n, backend, &text);
                println!(
                    "{:<6} {:>3} {:<9} {:>9.3} {:>9.3} {:>10} {:>12} {:>9} {:>10} {:>10.1}",
                    r.family,
                    r.n,
                    r.backend,
                    r.derive_s,
                    r.total_s,
                    r.ops_dynamics,
                    r.ops_derivatives,
                    r.ops_kinetic,
                    r.ops_impact,
                    r.source_kb
                );
                rows.push(r);
            }
        }
    }
    if let Ok(path) = std::env::var("STRIDE_SCALING_CSV") {
        let mut s = String::from("family,n,backend,derive_s,codegen_s,ops_dynamics,ops_derivatives,ops_kinetic,ops_impact,source_kb\n");
        for r in &rows {
            s += &format!(
                "{},{},{},{:.4},{:.4},{},{},{},{},{:.1}\n",
                r.family,
                r.n,
                r.backend,
                r.derive_s,
                r.total_s,
                r.ops_dynamics,
                r.ops_derivatives,
                r.ops_kinetic,
                r.ops_impact,
                r.source_kb
            );
        }
        std::fs::write(&path, s).expect("write the CSV");
        eprintln!("wrote {path}");
    }
    if let Ok(path) = std::env::var("STRIDE_SCALING_SVG") {
        std::fs::write(&path, svg(&rows)).expect("write the plot");
        eprintln!("wrote {path}");
    }
}

/// A log-log plot against n of the chains: operations of `dynamics` (solid) and codegen
/// seconds (dashed), expanded (orange) and recursive (blue), with n² and n³ (dotted).
fn svg(rows: &[Row]) -> String {
    let (w, h, pad) = (680.0, 440.0, 64.0);
    let (x0, x1) = (1.5f64.ln(), 40.0f64.ln());
    let (y0, y1) = (1e-3f64.ln(), 1e7f64.ln());
    let px = |x: f64| pad + (x.ln() - x0) / (x1 - x0) * (w - 2.0 * pad);
    let py = |y: f64| h - pad - (y.max(1e-3).ln() - y0) / (y1 - y0) * (h - 2.0 * pad);
    let line = |pts: Vec<(f64, f64)>, style: &str| {
        let p: Vec<String> = pts
            .iter()
            .map(|(x, y)| format!("{:.1},{:.1}", px(*x), py(*y)))
            .collect();
        format!(
            "<polyline fill=\"none\" {style} points=\"{}\"/>\n",
            p.join(" ")
        )
    };
    let mut s = format!("<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n");
    for d in [1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0, 1e3, 1e4, 1e5, 1e6, 1e7] {
        s += &format!("<line x1=\"{pad}\" x2=\"{}\" y1=\"{y:.1}\" y2=\"{y:.1}\" stroke=\"#ddd\"/><text x=\"4\" y=\"{:.1}\">{d:e}</text>\n", w - pad, py(d) + 4.0, y = py(d));
    }
    for n in [2.0, 4.0, 8.0, 16.0, 32.0] {
        s += &format!("<line y1=\"{pad}\" y2=\"{}\" x1=\"{x:.1}\" x2=\"{x:.1}\" stroke=\"#ddd\"/><text x=\"{:.1}\" y=\"{}\">{n}</text>\n", h - pad, px(n) - 6.0, h - pad + 16.0, x = px(n));
    }
    let chain = |backend: &str| -> Vec<&Row> {
        rows.iter()
            .filter(|r| r.family == "chain" && r.backend == backend)
            .collect()
    };
    if let Some(first) = chain("recursive").first() {
        let (n0, o0) = (first.n as f64, first.ops_dynamics as f64);
        let ns: Vec<f64> = (2..=40).map(|n| n as f64).collect();
        for (k, grey) in [(2, "#999"), (3, "#555")] {
            s += &line(
                ns.iter().map(|&n| (n, o0 * (n / n0).powi(k))).collect(),
                &format!("stroke=\"{grey}\" stroke-dasharray=\"2,3\""),
            );
        }
    }
    for (backend, colour) in [("expanded", "#D55E00"), ("recursive", "#0072B2")] {
        let rs = chain(backend);
        s += &line(
            rs.iter()
                .map(|r| (r.n as f64, r.ops_dynamics as f64))
                .collect(),
            &format!("stroke=\"{colour}\" stroke-width=\"2\""),
        );
        s += &line(
            rs.iter().map(|r| (r.n as f64, r.total_s)).collect(),
            &format!("stroke=\"{colour}\" stroke-width=\"2\" stroke-dasharray=\"8,4\""),
        );
    }
    s += &format!("<text x=\"{pad}\" y=\"18\">chain of n bodies: operations of M, h, G, B (solid), codegen seconds (dashed)</text>\n<text x=\"{pad}\" y=\"34\"><tspan fill=\"#D55E00\">expanded</tspan>, <tspan fill=\"#0072B2\">recursive</tspan>; dotted: n², n³</text>\n<text x=\"{}\" y=\"{}\">n (links)</text>\n</svg>\n", w / 2.0, h - 12.0);
    s
}
