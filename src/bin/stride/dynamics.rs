//! `stride dynamics`: M, h, G, B and the energies of a phase at a state, or an event's map
//! with the conserved momenta, as a table or JSON; states outside the model's domain or
//! results that are not finite are refused.

use serde_json::json;
use stride::model::registry::{EventEntry, ModelEntry, PhaseEntry};

use crate::options::{model_or_err, no_phase_or_event, parse_assignment, JsonArg};

/// `stride dynamics`.
#[derive(clap::Args)]
pub struct DynamicsArgs {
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
    #[arg(long, default_value = stride::models::DEFAULT_MODEL)]
    model: String,
    /// Override a parameter: name=value (repeatable).
    #[arg(long = "param", value_parser = parse_assignment)]
    params: Vec<(String, f64)>,
    #[command(flatten)]
    output: JsonArg,
}

/// Runs `stride dynamics`.
pub fn run(args: &DynamicsArgs) -> Result<(), String> {
    let m = model_or_err(&args.model)?;
    let p = m.params_with(&args.params).map_err(|e| e.to_string())?;
    if let Some(ph) = m.phase(&args.phase) {
        return phase_dynamics(args, m, ph, &p);
    }
    if let Some(ev) = m.event(&args.phase) {
        return event_map(args, m, ev, &p);
    }
    Err(no_phase_or_event(m, &args.phase))
}

/// M, h, G, B and the energies of phase `ph` at the state `--q`, `--qd`.
fn phase_dynamics(
    args: &DynamicsArgs,
    m: &ModelEntry,
    ph: &PhaseEntry,
    p: &[f64],
) -> Result<(), String> {
    let (q, qd, as_json) = (&args.q, &args.qd, args.output.json);
    check_len("--q", q, ph.coordinates)?;
    check_len("--qd", qd, ph.coordinates)?;
    if let Ok(Some((stance, i))) = stride::models::visit_robot(&args.model, StanceSpring) {
        if stance == ph.name && q[i] <= 0.0 {
            return Err(format!(
                "the state is outside the model's domain: {} = {} must be positive (the stance leg's spring coordinate; a simulation stops there with leg_collapsed)",
                ph.coordinates[i], q[i]
            ));
        }
    }
    let r = (ph.eval)(p, q, qd).map_err(|e| e.to_string())?;
    let out = json!({
        "model": m.name, "phase": ph.name, "coordinates": ph.coordinates, "inputs": ph.inputs,
        "q": q, "qd": qd, "M": r.mass, "h": r.coriolis, "G": r.gravity, "B": r.input,
        "kinetic_energy": r.kinetic_energy, "potential_energy": r.potential_energy,
    });
    finite_or_err(&out, "the phase's dynamics")?;
    if as_json {
        out!("{}", serde_json::to_string_pretty(&out).unwrap());
    } else {
        out!(
            "model {}, phase {}: coordinates [{}], inputs [{}]",
            m.name,
            ph.name,
            ph.coordinates.join(", "),
            ph.inputs.join(", ")
        );
        out!("q  = [{}]\nqd = [{}]", fmt_row(q), fmt_row(qd));
        print_matrix("M", &r.mass);
        print_matrix("h", &r.coriolis);
        out!("G =\n  [{}]", fmt_row(&r.gravity));
        print_matrix("B", &r.input);
        out!("kinetic energy   = {:.10} J", r.kinetic_energy);
        out!(
            "potential energy = {:.10} J (gravity from y = 0, plus springs)",
            r.potential_energy
        );
    }
    Ok(())
}

/// The map of event `ev` at the state `--q`, `--qd` before it, with the momenta it conserves.
fn event_map(
    args: &DynamicsArgs,
    m: &ModelEntry,
    ev: &EventEntry,
    p: &[f64],
) -> Result<(), String> {
    let (q, qd, as_json) = (&args.q, &args.qd, args.output.json);
    let from = m.phase(ev.from).expect("event phases exist");
    check_len("--q", q, from.coordinates)?;
    check_len("--qd", qd, from.coordinates)?;
    let r = (ev.apply)(p, q, qd).map_err(|e| e.to_string())?;
    let (before, after) = r.momenta.clone().unwrap_or_default();
    let out = json!({
        "model": m.name, "phase": ev.name, "from": ev.from, "to": ev.to, "q": q, "qd": qd,
        "post_q": r.q, "post_qd": r.qd, "frame_shift": r.frame_shift,
        "momenta_before": before, "momenta_after": after, "laws": ev.laws,
    });
    finite_or_err(&out, "the event's map")?;
    if as_json {
        out!("{}", serde_json::to_string_pretty(&out).unwrap());
    } else {
        let to = m.phase(ev.to).expect("event phases exist");
        out!(
            "model {}, event {}: {} [{}] -> {} [{}]",
            m.name,
            ev.name,
            ev.from,
            from.coordinates.join(", "),
            ev.to,
            to.coordinates.join(", ")
        );
        out!("q-  = [{}]\nqd- = [{}]", fmt_row(q), fmt_row(qd));
        out!("q+  = [{}]\nqd+ = [{}]", fmt_row(&r.q), fmt_row(&r.qd));
        out!(
            "new frame origin in the old frame = [{}]",
            fmt_row(&r.frame_shift)
        );
        for (i, law) in ev.laws.iter().enumerate() {
            out!("{law}: before {:.12}, after {:.12}", before[i], after[i]);
        }
    }
    Ok(())
}

/// Refuses a result holding a number that is not finite (JSON would write it as null).
fn finite_or_err(v: &serde_json::Value, what: &str) -> Result<(), String> {
    fn has_null(v: &serde_json::Value) -> bool {
        match v {
            serde_json::Value::Null => true,
            serde_json::Value::Array(a) => a.iter().any(has_null),
            serde_json::Value::Object(o) => o.values().any(has_null),
            _ => false,
        }
    }
    if has_null(v) {
        return Err(format!("{what} is not finite at this input (an overflow or a singular matrix): check the state and the parameters"));
    }
    Ok(())
}

/// Refuses a `--q` or `--qd` of the wrong length, or with a value not finite or too large.
fn check_len(flag: &str, v: &[f64], coords: &[&str]) -> Result<(), String> {
    if v.len() != coords.len() {
        return Err(format!(
            "{flag} needs {} values ({}), got {}",
            coords.len(),
            coords.join(", "),
            v.len()
        ));
    }
    if let Some(x) = v.iter().find(|x| !x.is_finite()) {
        return Err(format!("{flag} contains a non-finite value {x}"));
    }
    if let Some(x) = v.iter().find(|x| x.abs() > MAX_STATE) {
        return Err(format!(
            "{flag} contains {x:e}: values beyond {MAX_STATE:e} overflow the energies and momenta (squares of rates times masses); give a state in the model's units"
        ));
    }
    Ok(())
}

/// Largest magnitude of a state component `stride dynamics` takes.
const MAX_STATE: f64 = 1e6;

/// The running robot's stance phase and its spring coordinate, for the domain check of
/// `stride dynamics`.
struct StanceSpring;

impl stride::model::robot::RobotVisitor for StanceSpring {
    type Output = Option<(&'static str, usize)>;
    fn visit<
        R: stride::model::robot::Robot<NS, US, NF, UF>,
        const NS: usize,
        const US: usize,
        const NF: usize,
        const UF: usize,
    >(
        self,
        _entry: &'static ModelEntry,
    ) -> Self::Output {
        use stride::model::phase::Phase as _;
        R::ROLES.spring.map(|i| (R::Stance::NAME, i))
    }
}

/// A row of numbers, 14 wide.
fn fmt_row(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x:>14.8}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// A matrix, one row a line.
fn print_matrix(name: &str, rows: &[Vec<f64>]) {
    out!("{name} =");
    for r in rows {
        out!("  [{}]", fmt_row(r));
    }
}
