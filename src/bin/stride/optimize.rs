//! `stride optimize`: the optimal active gait at a speed (`stride::active`), followed from the
//! robot's passive gait (or a gait file) to the target speed; a table or JSON of the family,
//! and a non-zero exit where the family stops short of the target.

use serde_json::{json, Value};
use std::path::PathBuf;
use stride::active::optimize::{continue_to, passive_start, ActiveGait, ActiveOptions, Start};
use stride::active::problem::Cost;
use stride::catalog::RobotHandle;
use stride::gaits::poincare::SearchOptions;

/// Arguments of `stride optimize`.
#[derive(clap::Args, Debug)]
pub struct OptimizeArgs {
    /// Target forward speed, m/s (0 to 50).
    #[arg(long)]
    pub speed: f64,
    /// Model name (a running robot in model/).
    #[arg(long, default_value = stride::models::DEFAULT_MODEL)]
    pub model: String,
    #[command(flatten)]
    pub params: crate::options::ParamArgs,
    /// Hold every flight input at zero (the paper's passive flight); without it the flight's
    /// inputs are constants the optimizer chooses.
    #[arg(long)]
    pub passive_flight: bool,
    /// Nodes of each stance input's piecewise-linear schedule (2 to 64).
    #[arg(long, default_value_t = 9)]
    pub nodes: usize,
    /// Stance instants where contact, ZMP and leg limits are imposed (2 to 400; more are
    /// added where the 1000-sample re-simulation finds a violation).
    #[arg(long, default_value_t = 21)]
    pub marks: usize,
    /// The swing foot's smallest speed across the ground at touchdown (the touchdown guard's
    /// crossing speed, m/s for a foot's height), so that the gait does not graze the ground.
    #[arg(long, default_value_t = stride::active::problem::DEFAULT_MIN_TOUCHDOWN_SPEED)]
    pub min_touchdown_speed: f64,
    /// Start from this gait file (`stride optimize --json` or `stride gait --json`) instead
    /// of the model's passive gait.
    #[arg(long, value_name = "FILE")]
    pub from: Option<PathBuf>,
    /// What the optimal gait minimizes: `effort` (∫ Σ (u/s)² dt) or `transport` (the
    /// mechanical cost of transport ∫ Σ |u · actuated joint rate| dt / (m g L), smoothed).
    #[arg(long, value_enum, default_value_t = CostArg::Effort)]
    pub cost: CostArg,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// The values of `--cost`.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum CostArg {
    /// ∫ Σ (uᵢ/sᵢ)² dt over the step.
    Effort,
    /// The mechanical cost of transport.
    Transport,
}

impl From<CostArg> for Cost {
    fn from(c: CostArg) -> Cost {
        match c {
            CostArg::Effort => Cost::Effort,
            CostArg::Transport => Cost::Transport,
        }
    }
}

/// Numbers that JSON can hold (no NaN, no infinity) or nothing.
fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// One gait as JSON: its state, schedule, cost, margins, multipliers and how it was found.
/// A quantity the robot does not have (no foot, no spring, no friction limit) is left out,
/// never `null`.
pub fn gait_json(g: &ActiveGait) -> Value {
    let mut v = gait_fields(g);
    if let Value::Object(map) = &mut v {
        map.retain(|_, x| !x.is_null());
    }
    v
}

/// [`gait_json`]'s fields, `null` where a quantity does not apply.
fn gait_fields(g: &ActiveGait) -> Value {
    let m = &g.margins;
    let limits: Vec<(String, f64)> = g
        .stance_inputs
        .iter()
        .zip(&g.limits.stance)
        .chain(g.flight_inputs.iter().zip(&g.limits.flight))
        .filter(|(_, l)| l.is_finite())
        .map(|(n, l)| (n.clone(), *l))
        .collect();
    json!({
        "robot": g.robot,
        "speed": g.speed,
        "residual": g.residual,
        "cost_function": g.cost_function.name(),
        "cost": g.cost,
        "cost_of_transport": finite(g.cost_of_transport),
        "passive_flight": g.passive_flight,
        "names": g.names,
        "x": g.x,
        "schedule": g.schedule,
        "stance_inputs": g.stance_inputs,
        "flight_inputs": g.flight_inputs,
        "input_scales": g.input_scales,
        "stance_duration": g.stance_duration,
        "flight_duration": g.flight_duration,
        "step_length": g.step_length,
        "min_normal_force": m.min_normal_force,
        "min_normal_allowed": m.min_normal_allowed,
        "max_friction_ratio": finite(m.max_friction_ratio),
        "friction": finite(m.friction),
        "max_abs_zmp": m.max_abs_zmp,
        "half_foot": m.half_foot,
        "max_input_ratio": m.max_input_ratio,
        "peak_stance_inputs": m.peak_stance_inputs,
        "peak_flight_inputs": m.peak_flight_inputs,
        "min_leg_length": m.min_spring,
        "min_leg_allowed": m.min_spring_allowed,
        "touchdown_speed": finite(m.touchdown_speed),
        "min_touchdown_speed": m.min_touchdown_speed,
        "input_limits": limits.into_iter().map(|(n, l)| (n, json!(l))).collect::<serde_json::Map<String, Value>>(),
        "multipliers": g.multipliers.iter().map(|(re, im)| json!([re, im])).collect::<Vec<_>>(),
        "found": g.found,
    })
}

/// The start in a gait file: its `x` and, for an active gait, its `schedule` regridded.
fn start_from_file(
    file: &PathBuf,
    robot: &RobotHandle,
    o: &ActiveOptions,
) -> Result<Start, String> {
    match crate::gait_file::read_gait_file(file, robot, "--from")? {
        (x, Some(schedule)) => Ok(Start {
            x,
            schedule: schedule.regrid(schedule.horizon, o.nodes),
        }),
        (x, None) => passive_start(robot.active(), &x, o).map_err(|e| e.to_string()),
    }
}

/// Runs `stride optimize`.
pub fn run(a: &OptimizeArgs) -> Result<(), String> {
    if !(a.speed.is_finite() && a.speed > 0.0 && a.speed <= 50.0) {
        return Err(format!("--speed must lie in (0, 50] m/s, not {}", a.speed));
    }
    if !(a.min_touchdown_speed.is_finite() && (0.0..=100.0).contains(&a.min_touchdown_speed)) {
        return Err(format!(
            "--min-touchdown-speed must lie in [0, 100] m/s, not {}",
            a.min_touchdown_speed
        ));
    }
    if !(2..=64).contains(&a.nodes) || !(2..=400).contains(&a.marks) {
        return Err("--nodes must lie in 2..=64 and --marks in 2..=400".into());
    }
    let (_, robot) = crate::robot::robot_handle(&a.model, &a.params.params)?;
    let map = robot.active();
    if map.stance_inputs().is_empty() {
        return Err(format!(
            "{} has no stance inputs: it has nothing to optimize",
            a.model
        ));
    }
    let o = ActiveOptions {
        nodes: a.nodes,
        marks: a.marks,
        passive_flight: a.passive_flight,
        min_touchdown_speed: Some(a.min_touchdown_speed),
        cost: a.cost.into(),
        ..ActiveOptions::default()
    };
    let (from, start) = match &a.from {
        Some(file) => {
            let start = start_from_file(file, &robot, &o)?;
            let step = map
                .check(&start.x, &start.schedule, 2)
                .map_err(|e| format!("--from: its step fails: {e}"))?;
            let speed = step.step_length / (step.stance_duration + step.flight_duration);
            (speed, start)
        }
        None => {
            let g = robot
                .gait_at(a.speed, &SearchOptions::default())
                .or_else(|_| robot.default_gait(&SearchOptions::default()))
                .map_err(|e| format!("no passive gait to start from: {e}"))?;
            (
                g.step.speed,
                passive_start(map, &g.x, &o).map_err(|e| e.to_string())?,
            )
        }
    };
    let bar = (!a.json).then(|| {
        let b = indicatif::ProgressBar::new_spinner();
        b.set_message(format!(
            "optimal gaits from {from:.3} m/s towards {:.3} m/s",
            a.speed
        ));
        b
    });
    let on_gait = |g: &stride::active::optimize::ActiveGait| {
        if let Some(b) = &bar {
            b.set_message(format!("{:.3} m/s: cost {:.3e}", g.speed, g.cost));
            b.tick();
        }
    };
    let mut family = continue_to(map, from, start, a.speed, &o, on_gait);
    // a passive gait at the target speed that the solve cannot turn into an optimum: the
    // family from the model's default passive gait instead
    if family.gaits.is_empty() && a.from.is_none() {
        if let Ok(g) = robot.default_gait(&SearchOptions::default()) {
            if (g.step.speed - from).abs() > 1e-9 {
                let start = passive_start(map, &g.x, &o).map_err(|e| e.to_string())?;
                family = continue_to(map, g.step.speed, start, a.speed, &o, on_gait);
            }
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let stopped = family.stopped.as_ref().map(|e| e.to_string());
    if a.json {
        let mut v = json!({
            "reached_target": stopped.is_none(),
            "target_speed": a.speed,
            "family": family.gaits.iter().map(gait_json).collect::<Vec<_>>(),
        });
        if let Some(last) = family.gaits.last() {
            v["gait"] = gait_json(last);
        }
        if let Some(s) = &stopped {
            v["stopped"] = json!(s);
        }
        out!(
            "{}",
            serde_json::to_string_pretty(&v).map_err(|e| e.to_string())?
        );
    } else {
        let inputs = map.stance_inputs().join(", ");
        let (what, unit) = match o.cost {
            Cost::Effort => ("∫ Σ (u/s)² dt", "cost s"),
            Cost::Transport => ("the smoothed cost of transport", "cost"),
        };
        out!(
            "optimal active gaits of {} (cost {what}; CoT the re-simulated step's cost of transport; peaks of |{inputs}|)",
            a.model
        );
        out!(
            "{:>8} {:>11} {:>9} {:>9} {:>9} {:>8} {:>9} {:>9}  peaks",
            "v m/s",
            unit,
            "CoT",
            "min N",
            "|ZMP| m",
            "leg m",
            "KKT",
            "resid"
        );
        for g in &family.gaits {
            let m = &g.margins;
            let peaks: Vec<String> = m
                .peak_stance_inputs
                .iter()
                .map(|p| format!("{p:.2}"))
                .collect();
            out!(
                "{:>8.4} {:>11.4e} {:>9} {:>9.2} {:>9.4} {:>8} {:>9.1e} {:>9.1e}  {}",
                g.speed,
                g.cost,
                // no cost per distance for a hop in place
                finite(g.cost_of_transport).map_or("-".into(), |c| format!("{c:.4}")),
                m.min_normal_force,
                m.max_abs_zmp,
                m.min_spring.map_or("-".into(), |b| format!("{b:.4}")),
                g.found.kkt_residual,
                g.residual,
                peaks.join(" ")
            );
        }
    }
    match stopped {
        None => Ok(()),
        Some(s) => Err(s),
    }
}
