//! `stride equations`: the symbolic M, h, G and B of a phase, or an event's guard and maps,
//! as LaTeX or JSON.

use serde_json::json;

use crate::options::{model_or_err, no_phase_or_event};

/// `stride equations`.
#[derive(clap::Args)]
pub struct EquationsArgs {
    /// Phase (M, h, G, B) or event (guard, q⁺ and the velocity map) name.
    #[arg(long, default_value = "stance")]
    phase: String,
    /// Model name.
    #[arg(long, default_value = stride::models::DEFAULT_MODEL)]
    model: String,
    /// LaTeX on standard output (the default).
    #[arg(long, conflicts_with = "json")]
    latex: bool,
    /// The LaTeX strings as JSON, with coordinates, inputs and conserved quantities.
    #[arg(long)]
    json: bool,
}

/// Runs `stride equations`.
pub fn run(args: &EquationsArgs) -> Result<(), String> {
    let (phase, as_json) = (args.phase.as_str(), args.json);
    let m = model_or_err(&args.model)?;
    if let Some(ev) = m.event(phase) {
        return event_equations(m, ev, as_json);
    }
    let ph = m.phase(phase).ok_or_else(|| no_phase_or_event(m, phase))?;
    if as_json {
        let v = json!({
            "model": m.name, "phase": ph.name, "coordinates": ph.coordinates, "inputs": ph.inputs,
            "equation": "M(q) qdd + h(q, qd) qd + G(q) = B u",
            "latex": {"M": ph.latex.mass, "h": ph.latex.coriolis, "G": ph.latex.gravity, "B": ph.latex.input},
        });
        out!("{}", serde_json::to_string_pretty(&v).unwrap());
        return Ok(());
    }
    out!(
        "% model {}, phase {}: M(q) qdd + h(q, qd) qd + G(q) = B u",
        m.name,
        ph.name
    );
    out!(
        "% q = [{}], u = [{}]",
        ph.coordinates.join(", "),
        ph.inputs.join(", ")
    );
    for (name, tex) in [
        ("M", ph.latex.mass),
        ("h", ph.latex.coriolis),
        ("G", ph.latex.gravity),
        ("B", ph.latex.input),
    ] {
        out!("{name} = {tex}\n");
    }
    Ok(())
}

/// `stride equations --phase EVENT`: the event's guard and map.
fn event_equations(
    m: &stride::model::registry::ModelEntry,
    ev: &stride::model::registry::EventEntry,
    as_json: bool,
) -> Result<(), String> {
    let (from, to) = (
        m.phase(ev.from).ok_or("event phase")?,
        m.phase(ev.to).ok_or("event phase")?,
    );
    let impact = !ev.laws.is_empty();
    if as_json {
        let v = json!({
            "model": m.name, "event": ev.name, "from": ev.from, "to": ev.to,
            "coordinates_before": from.coordinates, "coordinates_after": to.coordinates,
            "conserved": ev.laws, "latex": ev.latex,
            "velocity_map": if impact { "A+(q+) qd+ = A-(q-) qd-" } else { "qd+ = (dq+/dq-) qd-" },
        });
        out!("{}", serde_json::to_string_pretty(&v).unwrap());
        return Ok(());
    }
    out!(
        "% model {}, event {}: {} -> {} where the guard crosses zero",
        m.name,
        ev.name,
        ev.from,
        ev.to
    );
    out!(
        "% q- = [{}], q+ = [{}]",
        from.coordinates.join(", "),
        to.coordinates.join(", ")
    );
    out!("guard = {}\n", ev.latex.guard);
    out!("q^+ = {}\n", ev.latex.q_plus);
    if impact {
        out!("% A^+(q^+) \\dot q^+ = A^-(q^-) \\dot q^-, one row per conserved quantity:");
        for law in ev.laws {
            out!("%   {law}");
        }
        out!("A^- = {}\n", ev.latex.a_minus);
        out!("A^+ = {}\n", ev.latex.a_plus);
    } else {
        out!("\\dot q^+ = {}\n", ev.latex.qd_plus);
    }
    Ok(())
}
