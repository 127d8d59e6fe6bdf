//! How code generation scales with the robot: the chain family of `stride_codegen::chain`
//! (n links, each a body with inertia), for each n: codegen time (derive, emit + format),
//! operation counts of M, h, G and B together (one generated function, shared subexpressions),
//! of the same with their derivatives (`derivatives`)
//! and of the impact matrices, and the generated source size.
//!
//! `cargo bench -p stride-codegen --bench scaling` (sizes from STRIDE_CHAIN_SIZES, e.g.
//! `2,4,8,12,16,20,24,30`; default `2,4,6,8,10,12`). One timing per size: codegen of large
//! chains takes seconds, so criterion's repetitions are not used here. With
//! STRIDE_SCALING_SVG=path it also draws the log-log plot of the README (operation counts and
//! codegen time against n, with n² and n³ for reference).

use std::time::Instant;

fn main() {
    let sizes: Vec<usize> = std::env::var("STRIDE_CHAIN_SIZES")
        .unwrap_or_else(|_| "2,4,6,8,10,12".into())
        .split(',')
        .filter_map(|s| s.trim().parse().ok())
        .collect();
    println!(
        "{:>3} {:>10} {:>10} {:>10} {:>12} {:>12} {:>11} {:>10}",
        "n",
        "derive_s",
        "emit_s",
        "total_s",
        "ops_M_h_G_B",
        "ops_derivs",
        "ops_impact",
        "source_kB"
    );
    let mut rows: Vec<(f64, f64, f64)> = Vec::new();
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
            "{n:>3} {t_derive:>10.3} {:>10.3} {t_compile:>10.3} {:>12} {:>12} {:>11} {:>10.1}",
            t_compile - t_derive,
            ops("swing::dynamics"),
            ops("swing::derivatives"),
            ops("strike::matrices"),
            c.code.len() as f64 / 1e3
        );
        rows.push((n as f64, ops("swing::dynamics") as f64, t_compile));
    }
    if let Ok(path) = std::env::var("STRIDE_SCALING_SVG") {
        std::fs::write(&path, svg(&rows)).expect("write the plot");
        eprintln!("wrote {path}");
    }
}

/// A log-log plot: operations of M, h, G, B (solid) and codegen seconds (dashed) against n,
/// with n² and n³ through the first point (dotted).
fn svg(rows: &[(f64, f64, f64)]) -> String {
    let (w, h, pad) = (640.0, 420.0, 60.0);
    let (x0, x1) = (1.0f64.ln(), 40.0f64.ln());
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
    if let Some(&(n0, o0, _)) = rows.first() {
        let ns: Vec<f64> = (2..=40).map(|n| n as f64).collect();
        s += &line(
            ns.iter().map(|&n| (n, o0 * (n / n0).powi(2))).collect(),
            "stroke=\"#999\" stroke-dasharray=\"2,3\"",
        );
        s += &line(
            ns.iter().map(|&n| (n, o0 * (n / n0).powi(3))).collect(),
            "stroke=\"#555\" stroke-dasharray=\"2,3\"",
        );
    }
    s += &line(
        rows.iter().map(|r| (r.0, r.1)).collect(),
        "stroke=\"#0072B2\" stroke-width=\"2\"",
    );
    s += &line(
        rows.iter().map(|r| (r.0, r.2)).collect(),
        "stroke=\"#D55E00\" stroke-width=\"2\" stroke-dasharray=\"8,4\"",
    );
    s += &format!("<text x=\"{pad}\" y=\"20\">chain of n bodies: operations of M, h, G, B (solid blue), codegen seconds (dashed orange); dotted: n², n³</text>\n<text x=\"{}\" y=\"{}\">n (links)</text>\n</svg>\n", w / 2.0, h - 12.0);
    s
}
