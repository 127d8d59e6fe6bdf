//! `stride simulate`: passive steps from the gait's fixed point (optionally deviated) or from
//! the model file's touchdown pose, as a table, JSON or a CSV time series; exit status 2 when
//! the robot fails before the last step.

use serde_json::json;
use stride::experiments::controlled::Methods;
use stride::gaits::poincare::PoincareMap;
use stride::model::registry::ModelEntry;
use stride::model::robot::Robot;

use crate::options::{JsonArg, ModelArg, ParamArgs};
use crate::robot::{
    check_speed, find_located, on_robot, robot_with, search_options, settings_json, RobotCommand,
};

/// `stride simulate`.
#[derive(clap::Args)]
pub struct SimulateArgs {
    /// Number of steps (1 to 10000).
    #[arg(long, default_value_t = 10)]
    steps: usize,
    /// Gait speed, m/s (default: the default gait).
    #[arg(long, allow_hyphen_values = true)]
    speed: Option<f64>,
    #[command(flatten)]
    robot: ModelArg,
    /// Initial deviation: 0.01 or 1% (along x*).
    #[arg(long, default_value = "0", allow_hyphen_values = true, value_parser = stride::sim::deviation::parse_deviation)]
    deviation: f64,
    /// Start at the passive gait (`gait`) or at the model file's touchdown pose (`pose`, for
    /// robots without a passive gait), the hip moving at --speed (default: the model's speed).
    #[arg(long, value_enum, default_value = "gait")]
    start: StartKind,
    /// Lean of the touchdown pose for --start pose, rad.
    #[arg(long, default_value_t = 0.2, allow_hyphen_values = true)]
    lean: f64,
    #[command(flatten)]
    overrides: ParamArgs,
    /// Write the time series as CSV to this file.
    #[arg(long)]
    csv: Option<std::path::PathBuf>,
    #[command(flatten)]
    output: JsonArg,
}

/// `stride simulate --start`.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum StartKind {
    /// The passive gait's fixed point.
    Gait,
    /// The model file's touchdown pose.
    Pose,
}

/// Most steps one `simulate` may run.
const MAX_STEPS: usize = 10_000;

/// Runs `stride simulate`.
pub fn run(args: &SimulateArgs, methods: Methods) -> Result<(), String> {
    on_robot(&args.robot.model, args, methods)
}

/// Where a run starts: the reference the errors are measured from, its speed, and the start.
struct Start {
    x_ref: Vec<f64>,
    speed: f64,
    x0: Vec<f64>,
}

impl RobotCommand for SimulateArgs {
    fn run_on<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
        &self,
        entry: &'static ModelEntry,
        methods: Methods,
    ) -> Result<(), String>
    where
        R: Robot<NS, US, NF, UF>,
    {
        if self.steps == 0 || self.steps > MAX_STEPS {
            return Err(format!(
                "--steps must be at least 1 and at most {MAX_STEPS}, got {}",
                self.steps
            ));
        }
        check_speed(self.speed)?;
        let (values, robot) =
            robot_with::<R, NS, US, NF, UF>(entry, &self.overrides.params, methods)?;
        let opts = search_options(methods);
        let map = PoincareMap::new(&robot);
        let Start { x_ref, speed, x0 } = match self.start {
            StartKind::Gait => {
                let search = robot.clone().without_contact_check();
                self.gait_start(&PoincareMap::new(&search), &opts)?
            }
            StartKind::Pose => self.pose_start(&map)?,
        };
        let mut traj =
            stride::sim::trajectory::Trajectory::<R, NS, US, NF, UF>::new(&robot.model, 3);
        let run = stride::gaits::passive_run::run_passive(&map, &x0, &x_ref, self.steps, &mut traj);
        if let Some(path) = &self.csv {
            std::fs::write(path, traj.csv())
                .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        }
        if self.output.json {
            let v = json!({
                "settings": {"model": entry.name, "speed": speed, "deviation": self.deviation, "direction": "scale", "steps": self.steps, "start": self.start_json(), "params": settings_json(entry, &values, &opts, methods.integrator)["params"]},
                "reference": x_ref, "start": run.start, "start_error_norm": run.start_error_norm,
                "steps": run.steps, "failure": run.failure,
            });
            out!("{}", serde_json::to_string_pretty(&v).unwrap());
        } else {
            self.print_table(entry, speed, &run);
        }
        match &run.failure {
            Some(f) => Err(format!(
                "the run failed after {} of {} steps: {f}",
                run.steps.len(),
                self.steps
            )),
            None => Ok(()),
        }
    }
}

impl SimulateArgs {
    /// `--start gait`: the gait at `--speed` (or the default gait), deviated along x*.
    fn gait_start<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
        &self,
        search: &PoincareMap<'_, R, NS, US, NF, UF>,
        opts: &stride::gaits::poincare::SearchOptions,
    ) -> Result<Start, String>
    where
        R: Robot<NS, US, NF, UF>,
    {
        let (gait, _) = find_located(search, self.speed, opts).map_err(|e| {
            if e.declared_none {
                // its sentence already names `--start pose`
                e.to_string()
            } else {
                format!("{e}; `--start pose` runs from the model's touchdown pose instead")
            }
        })?;
        let x0 = stride::sim::deviation::deviate_along(&gait.x, self.deviation);
        Ok(Start {
            speed: gait.step.speed,
            x_ref: gait.x,
            x0,
        })
    }

    /// `--start pose`: the model file's touchdown pose at `--lean`, the hip moving at
    /// `--speed` (or the model's speed); it is its own reference.
    fn pose_start<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
        &self,
        map: &PoincareMap<'_, R, NS, US, NF, UF>,
    ) -> Result<Start, String>
    where
        R: Robot<NS, US, NF, UF>,
    {
        let lean = self.lean;
        if self.deviation != 0.0 {
            return Err("--deviation applies to --start gait only".into());
        }
        if !(lean.is_finite() && lean.abs() <= 1.5) {
            return Err(format!(
                "--lean must be between -1.5 and 1.5 rad, got {lean}"
            ));
        }
        let speed = self.speed.or(R::ROLES.default_speed).unwrap_or(0.0);
        let x0 = map.pose_start(speed, lean).ok_or_else(|| {
            format!("the touchdown pose at lean {lean} rad puts the hip at or below the ground")
        })?;
        Ok(Start {
            x_ref: x0.clone(),
            speed,
            x0,
        })
    }

    /// The `start` of the JSON settings.
    fn start_json(&self) -> serde_json::Value {
        match self.start {
            StartKind::Gait => json!("gait"),
            StartKind::Pose => json!({"pose": {"lean": self.lean}}),
        }
    }

    /// The human table: the start, then one row per step.
    fn print_table(&self, entry: &ModelEntry, speed: f64, run: &stride::gaits::passive_run::Run) {
        match self.start {
            StartKind::Gait => out!(
                "{}: gait {:.4} m/s, deviation {:.3} % along x*, ‖x0 − x*‖ = {:.3e}",
                entry.name,
                speed,
                self.deviation * 100.0,
                run.start_error_norm
            ),
            StartKind::Pose => out!(
                "{}: from the touchdown pose at lean {} rad, hip at {speed:.4} m/s; x* below is that start",
                entry.name,
                self.lean
            ),
        }
        out!(
            "{:>5} {:>12} {:>10} {:>10} {:>10}",
            "step",
            "‖x_k − x*‖",
            "stance",
            "flight",
            "length"
        );
        for s in &run.steps {
            out!(
                "{:>5} {:>12.4e} {:>10.5} {:>10.5} {:>10.5}",
                s.step,
                s.error_norm,
                s.stance_duration,
                s.flight_duration,
                s.step_length
            );
        }
        if run.failure.is_none() {
            out!("completed {} steps", run.steps.len());
        }
    }
}
