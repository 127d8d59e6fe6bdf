//! `stride lqr`: runs of the event-based discrete LQR of Dadashzadeh et al. (paper section
//! 4.2) from a deviated start, as a table, JSON or a CSV time series; and the LQR's design
//! from the shared options, which `stride lqr-region` uses too.

use stride::control::lqr::LqrDesign;
use stride::experiments::controlled::Methods;
use stride::model::registry::ModelEntry;
use stride::sim::deviation::Direction;

use crate::options::{JsonArg, LqrArgs};
use crate::robot::robot_handle;

/// `stride lqr`.
#[derive(clap::Args)]
pub struct LqrRunArgs {
    /// Initial deviation: 0.004 or 0.4%.
    #[arg(long, default_value = "0.4%", allow_hyphen_values = true, value_parser = stride::sim::deviation::parse_deviation)]
    deviation: f64,
    /// Steps to run.
    #[arg(long, default_value_t = 20)]
    steps: usize,
    #[command(flatten)]
    lqr: LqrArgs,
    #[command(flatten)]
    output: JsonArg,
    /// Write the time series (with leg 1's angle and rate: the phase diagram) as CSV.
    #[arg(long)]
    csv: Option<std::path::PathBuf>,
}

/// Most steps and stance intervals an LQR command takes.
const MAX_LQR_STEPS: usize = 10_000;
const MAX_LQR_INTERVALS: usize = 50;

/// Runs `stride lqr`.
pub fn run(args: &LqrRunArgs, methods: Methods) -> Result<(), String> {
    let direction = args.lqr.run.direction()?;
    let (entry, setup) = lqr_setup(&args.lqr, methods, &direction)?;
    if args.steps == 0 || args.steps > MAX_LQR_STEPS {
        return Err(format!(
            "--steps must be at least 1 and at most {MAX_LQR_STEPS}"
        ));
    }
    let runs = setup.runs(args.deviation, &direction, args.steps);
    if let Some(path) = &args.csv {
        std::fs::write(path, &runs.csv)
            .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    }
    if args.output.json {
        out!("{}", serde_json::to_string_pretty(&runs.json).unwrap());
    } else {
        print_table(
            entry,
            setup.as_ref(),
            args.deviation,
            &direction,
            &runs.json,
        );
    }
    match &runs.failure {
        Some(f) => Err(format!("the LQR run failed: {f}")),
        None => Ok(()),
    }
}

/// The LQR the options `o` design for the robot of `--model` (at its gait of `--speed`, or
/// about the active gait of `--active-gait`),
/// with the direction checked against its section; and the robot's registry entry.
pub fn lqr_setup(
    o: &LqrArgs,
    methods: Methods,
    direction: &Direction,
) -> Result<(&'static ModelEntry, Box<dyn LqrDesign>), String> {
    if o.intervals == 0 || o.intervals > MAX_LQR_INTERVALS {
        return Err(format!("--intervals must lie in 1..={MAX_LQR_INTERVALS}"));
    }
    let (values, robot) = robot_handle(&o.run.robot.model, &o.run.params)?;
    // the section's dimension: every stance velocity plus the coordinates the touchdown leaves free
    let n = robot.dim();
    let mut settings = robot.lqr().lqr_settings(n, o.intervals);
    settings.linearization = methods.jacobian;
    settings.integrator = methods.integrator;
    if !o.q.is_empty() {
        settings.q = o.q.clone();
    }
    if !o.r.is_empty() {
        settings.r = o.r.clone();
    }
    settings.limits.torque = o.max_torque;
    settings.limits.force = o.max_force;
    if o.ignore_contact {
        settings.min_normal_fraction = f64::NEG_INFINITY;
    }
    let active = match &o.active_gait {
        Some(file) => Some(crate::gait_file::active_gait_file(
            file,
            &o.run.robot.model,
        )?),
        None => None,
    };
    let setup = robot
        .lqr()
        .lqr_setup(
            robot.entry(),
            &values,
            o.run.speed,
            active.as_ref(),
            &settings,
        )
        .map_err(|e| match &o.active_gait {
            Some(file) => format!("--active-gait {}: {e}", file.display()),
            None => e.to_string(),
        })?;
    direction
        .validate(setup.gait().x.len())
        .map_err(|e| e.to_string())?;
    Ok((robot.entry(), setup))
}

/// The human table: the gait and the closed loop, then one row per step of each run.
fn print_table(
    entry: &ModelEntry,
    setup: &dyn LqrDesign,
    deviation: f64,
    direction: &Direction,
    v: &serde_json::Value,
) {
    out!(
        "{}: gait {:.4} m/s, deviation {:.3} % ({direction}), closed-loop spectral radius {:.4}",
        entry.name,
        setup.gait().step.speed,
        deviation * 100.0,
        setup.lqr().closed_loop_spectral_radius
    );
    let names = setup.lqr().param.names();
    let runs: Vec<&serde_json::Value> = match v.get("runs") {
        Some(r) => r.as_array().into_iter().flatten().collect(),
        None => vec![v],
    };
    for run in runs {
        out!(
            "{:>5} {:>14} {}",
            "step",
            "‖x_k − x*‖",
            names.iter().map(|n| format!("{n:>14}")).collect::<String>()
        );
        for st in run["steps"].as_array().into_iter().flatten() {
            let u: String = st["u"]
                .as_array()
                .into_iter()
                .flatten()
                .map(|x| format!("{:>14.4}", x.as_f64().unwrap_or(f64::NAN)))
                .collect();
            out!(
                "{:>5} {:>14.4e} {u}",
                st["step"].as_u64().unwrap_or(0),
                st["touchdown_error_norm"].as_f64().unwrap_or(f64::NAN)
            );
        }
    }
}
