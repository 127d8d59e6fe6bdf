//! `stride lqr`: runs of the event-based discrete LQR of Dadashzadeh et al. (paper section
//! 4.2) from a deviated start, as a table, JSON or a CSV time series; and the LQR's design
//! from the shared options, which `stride lqr-region` uses too.

use stride::control::lqr::{lqr_json, LqrSettings, LqrSetup};
use stride::experiments::controlled::Methods;
use stride::gaits::poincare::PoincareMap;
use stride::model::registry::ModelEntry;
use stride::model::robot::Robot;
use stride::sim::deviation::Direction;
use stride::sim::hybrid::Hybrid;

use crate::options::{JsonArg, LqrArgs};
use crate::robot::{on_robot, RobotCommand};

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
    on_robot(
        &args.lqr.run.robot.model,
        &LqrRun { args, direction },
        methods,
    )
}

/// `stride lqr` with its deviation's direction parsed.
struct LqrRun<'a> {
    args: &'a LqrRunArgs,
    direction: Direction,
}

/// The LQR the options `o` design for robot `R` (at its gait of `--speed`), with the
/// direction checked against its section.
pub fn lqr_setup<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    entry: &'static ModelEntry,
    o: &LqrArgs,
    methods: Methods,
    direction: &Direction,
) -> Result<LqrSetup<R, NS, US, NF, UF>, String>
where
    R: Robot<NS, US, NF, UF>,
{
    if o.intervals == 0 || o.intervals > MAX_LQR_INTERVALS {
        return Err(format!("--intervals must lie in 1..={MAX_LQR_INTERVALS}"));
    }
    let values = entry
        .params_with(&o.run.params)
        .map_err(|e| e.to_string())?;
    // the section's dimension: every stance velocity plus the coordinates the touchdown leaves free
    let probe = Hybrid::<R, NS, US, NF, UF>::from_values(&values)
        .ok_or("internal error: parameter count")?;
    let n = PoincareMap::new(&probe).dim();
    let mut settings = LqrSettings::for_robot::<R, NS, US, NF, UF>(n, o.intervals);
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
    let setup = LqrSetup::<R, NS, US, NF, UF>::new(entry, &values, o.run.speed, &settings)
        .map_err(|e| e.to_string())?;
    direction
        .validate(setup.gait.x.len())
        .map_err(|e| e.to_string())?;
    Ok(setup)
}

impl RobotCommand for LqrRun<'_> {
    fn run_on<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
        &self,
        entry: &'static ModelEntry,
        methods: Methods,
    ) -> Result<(), String>
    where
        R: Robot<NS, US, NF, UF>,
    {
        let (a, direction) = (self.args, &self.direction);
        let setup = lqr_setup::<R, NS, US, NF, UF>(entry, &a.lqr, methods, direction)?;
        if a.steps == 0 || a.steps > MAX_LQR_STEPS {
            return Err(format!(
                "--steps must be at least 1 and at most {MAX_LQR_STEPS}"
            ));
        }
        let plant = setup.plant();
        let mut traj =
            stride::sim::trajectory::Trajectory::<R, NS, US, NF, UF>::new(&plant.model, 3);
        let (v, failure) = lqr_json(&setup, a.deviation, direction, a.steps, Some(&mut traj));
        if let Some(path) = &a.csv {
            std::fs::write(path, traj.csv())
                .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        }
        if a.output.json {
            out!("{}", serde_json::to_string_pretty(&v).unwrap());
        } else {
            print_table(entry, &setup, a.deviation, direction, &v);
        }
        match &failure {
            Some(f) => Err(format!("the LQR run failed: {f}")),
            None => Ok(()),
        }
    }
}

/// The human table: the gait and the closed loop, then one row per step of each run.
fn print_table<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    entry: &ModelEntry,
    setup: &LqrSetup<R, NS, US, NF, UF>,
    deviation: f64,
    direction: &Direction,
    v: &serde_json::Value,
) where
    R: Robot<NS, US, NF, UF>,
{
    out!(
        "{}: gait {:.4} m/s, deviation {:.3} % ({direction}), closed-loop spectral radius {:.4}",
        entry.name,
        setup.gait.step.speed,
        deviation * 100.0,
        setup.lqr.closed_loop_spectral_radius
    );
    let names = setup.lqr.param.names();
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
