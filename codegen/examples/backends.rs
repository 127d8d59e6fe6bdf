//! Operations per call of each phase's `dynamics` (M, h, G, B) by both backends, and the one
//! `"auto"` picks: `cargo run -p stride-codegen --release --example backends -- model/*.toml`.

fn main() {
    let files: Vec<String> = std::env::args().skip(1).collect();
    if files.is_empty() {
        eprintln!("usage: backends MODEL.toml...");
        std::process::exit(2);
    }
    println!(
        "{:<40} {:<10} {:>4} {:>9} {:>9}  auto",
        "model", "phase", "dof", "expanded", "recursive"
    );
    for f in files {
        let text = match std::fs::read_to_string(&f) {
            Ok(t) => t,
            Err(e) => {
                eprintln!("cannot read {f}: {e}");
                std::process::exit(1);
            }
        };
        let d = match stride_codegen::derive(&f, &text) {
            Ok(d) => d,
            Err(e) => {
                eprintln!("{e}");
                std::process::exit(1);
            }
        };
        for (pi, ph) in d.system.phases.iter().enumerate() {
            let (e, r) = stride_codegen::backend::dynamics_costs(&d.model, &d.arena, &d.system, pi);
            let e = e.map_or("-".to_string(), |e| e.to_string());
            println!(
                "{:<40} {:<10} {:>4} {:>9} {:>9}  {:?}",
                f,
                ph.name,
                ph.coords.len(),
                e,
                r,
                ph.backend
            );
        }
    }
}
