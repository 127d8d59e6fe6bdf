//! The `stride` command line: verbs over the generated models.
//!
//! `stride dynamics` prints M, h, G, B and the energies at a state (or the
//! touchdown map), `stride equations` prints them in LaTeX, `stride models`
//! lists the models and their parameters. Human tables by default, `--json`
//! for machines.

use clap::{Parser, Subcommand};
use serde_json::json;
use std::process::ExitCode;
use stride::registry::{find_model, ModelEntry};

#[derive(Parser)]
#[command(name = "stride", version, about = "Closed-form dynamics, simulation and control of running bipeds")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// M, h, G, B and energies of a phase at a state; or an event's map (e.g. --phase touchdown).
    Dynamics {
        /// Phase (stance, flight) or event (touchdown, takeoff).
        #[arg(long, default_value = "stance")]
        phase: String,
        /// Coordinates, comma separated (e.g. 1.2,0.6,0.78).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        q: Vec<f64>,
        /// Velocities, comma separated.
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        qd: Vec<f64>,
        /// Model name (a file stem in model/).
        #[arg(long, default_value = "telescopic_biped")]
        model: String,
        /// Override a parameter: name=value (repeatable).
        #[arg(long = "param", value_parser = parse_assignment)]
        params: Vec<(String, f64)>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// The symbolic M, h, G and B of a phase.
    Equations {
        /// Phase name.
        #[arg(long, default_value = "stance")]
        phase: String,
        /// Model name.
        #[arg(long, default_value = "telescopic_biped")]
        model: String,
        /// LaTeX (the only format for now; kept explicit for scripts).
        #[arg(long)]
        latex: bool,
    },
    /// The generated models, their parameters, phases and events.
    Models {
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
}

fn parse_assignment(s: &str) -> Result<(String, f64), String> {
    let (name, value) = s.split_once('=').ok_or_else(|| format!("expected name=value, got `{s}`"))?;
    let v: f64 = value.trim().parse().map_err(|_| format!("`{value}` is not a number"))?;
    if !v.is_finite() {
        return Err(format!("`{value}` is not finite"));
    }
    Ok((name.trim().to_string(), v))
}

fn model_or_err(name: &str) -> Result<&'static ModelEntry, String> {
    find_model(name).ok_or_else(|| {
        let known: Vec<&str> = stride::models::MODELS.iter().map(|m| m.name).collect();
        format!("unknown model `{name}`; the models are: {}", known.join(", "))
    })
}

fn fmt_row(v: &[f64]) -> String {
    v.iter().map(|x| format!("{x:>14.8}")).collect::<Vec<_>>().join(" ")
}

fn print_matrix(name: &str, rows: &[Vec<f64>]) {
    println!("{name} =");
    for r in rows {
        println!("  [{}]", fmt_row(r));
    }
}

fn dynamics(phase: &str, q: &[f64], qd: &[f64], model: &str, params: &[(String, f64)], as_json: bool) -> Result<(), String> {
    let m = model_or_err(model)?;
    let p = m.params_with(params).map_err(|e| e.to_string())?;
    if let Some(ph) = m.phase(phase) {
        check_len("--q", q, ph.coordinates)?;
        check_len("--qd", qd, ph.coordinates)?;
        let r = (ph.eval)(&p, q, qd).map_err(|e| e.to_string())?;
        if as_json {
            let out = json!({
                "model": m.name, "phase": ph.name, "coordinates": ph.coordinates, "inputs": ph.inputs,
                "q": q, "qd": qd, "M": r.mass, "h": r.coriolis, "G": r.gravity, "B": r.input,
                "kinetic_energy": r.kinetic_energy, "potential_energy": r.potential_energy,
            });
            println!("{}", serde_json::to_string_pretty(&out).unwrap());
        } else {
            println!("model {}, phase {}: coordinates [{}], inputs [{}]", m.name, ph.name, ph.coordinates.join(", "), ph.inputs.join(", "));
            println!("q  = [{}]\nqd = [{}]", fmt_row(q), fmt_row(qd));
            print_matrix("M", &r.mass);
            print_matrix("h", &r.coriolis);
            println!("G =\n  [{}]", fmt_row(&r.gravity));
            print_matrix("B", &r.input);
            println!("kinetic energy   = {:.10} J", r.kinetic_energy);
            println!("potential energy = {:.10} J (gravity from y = 0, plus springs)", r.potential_energy);
        }
        return Ok(());
    }
    if let Some(ev) = m.event(phase) {
        let from = m.phase(ev.from).expect("event phases exist");
        check_len("--q", q, from.coordinates)?;
        check_len("--qd", qd, from.coordinates)?;
        let r = (ev.apply)(&p, q, qd).map_err(|e| e.to_string())?;
        let (before, after) = r.momenta.clone().unwrap_or_default();
        if as_json {
            let out = json!({
                "model": m.name, "phase": ev.name, "from": ev.from, "to": ev.to, "q": q, "qd": qd,
                "post_q": r.q, "post_qd": r.qd, "frame_shift": r.frame_shift,
                "momenta_before": before, "momenta_after": after, "laws": ev.laws,
            });
            println!("{}", serde_json::to_string_pretty(&out).unwrap());
        } else {
            let to = m.phase(ev.to).expect("event phases exist");
            println!("model {}, event {}: {} [{}] -> {} [{}]", m.name, ev.name, ev.from, from.coordinates.join(", "), ev.to, to.coordinates.join(", "));
            println!("q-  = [{}]\nqd- = [{}]", fmt_row(q), fmt_row(qd));
            println!("q+  = [{}]\nqd+ = [{}]", fmt_row(&r.q), fmt_row(&r.qd));
            println!("new frame origin in the old frame = [{}]", fmt_row(&r.frame_shift));
            for (i, law) in ev.laws.iter().enumerate() {
                println!("{law}: before {:.12}, after {:.12}", before[i], after[i]);
            }
        }
        return Ok(());
    }
    let names: Vec<&str> = m.phases.iter().map(|p| p.name).chain(m.events.iter().map(|e| e.name)).collect();
    Err(format!("model `{}` has no phase or event `{phase}`; it has: {}", m.name, names.join(", ")))
}

fn check_len(flag: &str, v: &[f64], coords: &[&str]) -> Result<(), String> {
    if v.len() != coords.len() {
        return Err(format!("{flag} needs {} values ({}), got {}", coords.len(), coords.join(", "), v.len()));
    }
    if let Some(x) = v.iter().find(|x| !x.is_finite()) {
        return Err(format!("{flag} contains a non-finite value {x}"));
    }
    Ok(())
}

fn equations(phase: &str, model: &str) -> Result<(), String> {
    let m = model_or_err(model)?;
    let ph = m.phase(phase).ok_or_else(|| {
        format!("model `{}` has no phase `{phase}`; it has: {}", m.name, m.phases.iter().map(|p| p.name).collect::<Vec<_>>().join(", "))
    })?;
    println!("% model {}, phase {}: M(q) qdd + h(q, qd) qd + G(q) = B u", m.name, ph.name);
    println!("% q = [{}], u = [{}]", ph.coordinates.join(", "), ph.inputs.join(", "));
    for (name, tex) in [("M", ph.latex.mass), ("h", ph.latex.coriolis), ("G", ph.latex.gravity), ("B", ph.latex.input)] {
        println!("{name} = {tex}\n");
    }
    Ok(())
}

fn models(as_json: bool) {
    if as_json {
        let list: Vec<_> = stride::models::MODELS
            .iter()
            .map(|m| {
                json!({
                    "name": m.name, "file": m.file,
                    "parameters": m.param_names.iter().zip(m.param_units).zip(m.param_defaults)
                        .map(|((n, u), v)| json!({"name": n, "unit": u, "value": v})).collect::<Vec<_>>(),
                    "phases": m.phases.iter().map(|p| json!({"name": p.name, "coordinates": p.coordinates, "inputs": p.inputs})).collect::<Vec<_>>(),
                    "events": m.events.iter().map(|e| json!({"name": e.name, "from": e.from, "to": e.to})).collect::<Vec<_>>(),
                })
            })
            .collect();
        println!("{}", serde_json::to_string_pretty(&list).unwrap());
        return;
    }
    for m in stride::models::MODELS {
        println!("{} ({})", m.name, m.file);
        for ((n, u), v) in m.param_names.iter().zip(m.param_units).zip(m.param_defaults) {
            println!("  {n:<14} = {v:<10} {u}");
        }
        for p in m.phases {
            println!("  phase {:<8} q = [{}], u = [{}]", p.name, p.coordinates.join(", "), p.inputs.join(", "));
        }
        for e in m.events {
            println!("  event {:<10} {} -> {}", e.name, e.from, e.to);
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Dynamics { phase, q, qd, model, params, json } => dynamics(&phase, &q, &qd, &model, &params, json),
        Command::Equations { phase, model, latex: _ } => equations(&phase, &model),
        Command::Models { json } => {
            models(json);
            Ok(())
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}
