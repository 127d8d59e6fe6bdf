//! `stride models`: the generated models of this build, their parameters, phases and
//! events, as a table or JSON.

use serde_json::json;

use crate::options::JsonArg;

/// `stride models`.
#[derive(clap::Args)]
pub struct ModelsArgs {
    #[command(flatten)]
    output: JsonArg,
}

/// Runs `stride models`.
pub fn run(args: &ModelsArgs) {
    let as_json = args.output.json;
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
        out!("{}", serde_json::to_string_pretty(&list).unwrap());
        return;
    }
    for m in stride::models::MODELS {
        out!("{} ({})", m.name, m.file);
        for ((n, u), v) in m
            .param_names
            .iter()
            .zip(m.param_units)
            .zip(m.param_defaults)
        {
            out!("  {n:<14} = {v:<10} {u}");
        }
        for p in m.phases {
            out!(
                "  phase {:<8} q = [{}], u = [{}]",
                p.name,
                p.coordinates.join(", "),
                p.inputs.join(", ")
            );
        }
        for e in m.events {
            out!("  event {:<10} {} -> {}", e.name, e.from, e.to);
        }
    }
}
