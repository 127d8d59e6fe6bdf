//! The commands that run on a robot: finding the robot `--model` names (`RobotCommand` and
//! `on_robot` for the commands generic over it, `robot_handle` for those that are not),
//! building it with the overrides and methods, and what `gait`, `gaits` and `simulate`
//! share (the speed check, the gait lookup, `--follow FILE`, the settings JSON).

use serde_json::json;
use stride::catalog::{CatalogError, RobotHandle};
use stride::experiments::controlled::Methods;
use stride::gaits::atlas::GaitOrigin;
use stride::gaits::poincare::{Gait, NoGait, PoincareMap, SearchOptions};
use stride::model::registry::ModelEntry;
use stride::model::robot::{Robot, RobotVisitor};
use stride::sim::hybrid::Hybrid;

use crate::text::readable;

/// A command that runs on the robot type of its `--model` (the robot's sizes are const
/// generics, so each command is compiled once per robot of the build).
pub trait RobotCommand {
    /// Runs the command on robot `R`, whose registry entry is `entry`.
    fn run_on<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
        &self,
        entry: &'static ModelEntry,
        methods: Methods,
    ) -> Result<(), String>
    where
        R: Robot<NS, US, NF, UF>;
}

/// The [`RobotVisitor`] that runs a [`RobotCommand`].
struct Visit<'a, C> {
    command: &'a C,
    methods: Methods,
}

impl<C: RobotCommand> RobotVisitor for Visit<'_, C> {
    type Output = Result<(), String>;
    fn visit<
        R: Robot<NS, US, NF, UF>,
        const NS: usize,
        const US: usize,
        const NF: usize,
        const UF: usize,
    >(
        self,
        entry: &'static ModelEntry,
    ) -> Self::Output {
        self.command
            .run_on::<R, NS, US, NF, UF>(entry, self.methods)
    }
}

/// Runs `command` on the robot `model`, or says which models are running robots.
pub fn on_robot<C: RobotCommand>(model: &str, command: &C, methods: Methods) -> Result<(), String> {
    stride::models::visit_robot(model, Visit { command, methods }).unwrap_or_else(|_| {
        let known = stride::models::ROBOTS.join(", ");
        Err(match stride::catalog::find_model(model) {
            Some(_) => format!(
                "model `{model}` has no [robot] table, so it cannot run (running robots: {known})"
            ),
            None => format!("unknown model `{model}` (running robots: {known})"),
        })
    })
}

/// The robot `model` found by name with the parameter values of its model file, with
/// `overrides` (or why there is none, in the words of [`on_robot`]), and those values.
pub fn robot_handle(
    model: &str,
    overrides: &[(String, f64)],
) -> Result<(Vec<f64>, RobotHandle), String> {
    let known = stride::models::ROBOTS.join(", ");
    let entry = stride::catalog::find_model(model)
        .ok_or_else(|| format!("unknown model `{model}` (running robots: {known})"))?;
    let values = entry.params_with(overrides).map_err(|e| e.to_string())?;
    let handle = RobotHandle::with_values(model, &values).map_err(|e| match e {
        CatalogError::NotARobot { .. } => format!(
            "model `{model}` has no [robot] table, so it cannot run (running robots: {known})"
        ),
        other => other.to_string(),
    })?;
    Ok((values, handle))
}

/// The parameter values (the model file's, with `overrides`) and the robot built from them.
pub fn robot_with<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    entry: &ModelEntry,
    overrides: &[(String, f64)],
    methods: Methods,
) -> Result<(Vec<f64>, Hybrid<R, NS, US, NF, UF>), String>
where
    R: Robot<NS, US, NF, UF>,
{
    let values = entry.params_with(overrides).map_err(|e| e.to_string())?;
    let mut robot: Hybrid<R, NS, US, NF, UF> =
        Hybrid::from_values(&values).ok_or("internal error: parameter count")?;
    robot.integrator = methods.integrator;
    Ok((values, robot))
}

/// The search options of the gait commands: the defaults with the `--jacobian` method.
pub fn search_options(methods: Methods) -> SearchOptions {
    SearchOptions {
        jacobian: methods.jacobian,
        ..SearchOptions::default()
    }
}

/// The model, its parameter values, the search's tolerances and the integrator, as the
/// `settings` of a gait command's JSON.
pub fn settings_json(
    entry: &ModelEntry,
    values: &[f64],
    opts: &SearchOptions,
    integrator: stride::numerics::integrate::Integrator,
) -> serde_json::Value {
    let params: serde_json::Map<String, serde_json::Value> = entry
        .param_names
        .iter()
        .zip(values)
        .map(|(n, v)| (n.to_string(), json!(v)))
        .collect();
    let tol = stride::numerics::integrate::Tolerances::default();
    json!({"model": entry.name, "params": params, "residual_tol": opts.residual_tol, "rtol": tol.rtol, "atol": tol.atol, "event_tol": tol.event_tol, "integrator": integrator})
}

/// Refuses a `--speed` outside 0 to 100 m/s.
pub fn check_speed(speed: Option<f64>) -> Result<(), String> {
    match speed {
        Some(v) if !(v.is_finite() && (0.0..=100.0).contains(&v)) => Err(format!(
            "--speed must be a number of m/s from 0 to 100, got {}",
            readable(v)
        )),
        _ => Ok(()),
    }
}

/// The gait at `speed`, or the default gait, with where it was found (`None` for the
/// default gait): shared by `gait` and `simulate`.
pub fn find_located<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    map: &PoincareMap<'_, R, NS, US, NF, UF>,
    speed: Option<f64>,
    opts: &SearchOptions,
) -> Result<(Gait, Option<GaitOrigin>), NoGait>
where
    R: Robot<NS, US, NF, UF>,
{
    match speed {
        Some(v) => map.gait_at_located(v, opts).map(|(g, o)| (g, Some(o))),
        None => map.default_gait(opts).map(|g| (g, None)),
    }
}

/// Checks `--max-phase-time` and sets the robot's phase limits from it.
pub fn with_phase_limit<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    mut robot: Hybrid<R, NS, US, NF, UF>,
    seconds: f64,
) -> Result<Hybrid<R, NS, US, NF, UF>, String>
where
    R: Robot<NS, US, NF, UF>,
{
    if !(seconds.is_finite() && (0.1..=100.0).contains(&seconds)) {
        return Err(format!(
            "--max-phase-time must be a number of seconds from 0.1 to 100, got {seconds}"
        ));
    }
    robot.limits.max_stance = seconds;
    robot.limits.max_flight = seconds;
    Ok(robot)
}

/// A passive robot for the gait searches: the `integrator`, no contact check, and the
/// phase limit `max_phase_time` (checked before by [`with_phase_limit`]).
pub fn passive_search_robot<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    integrator: stride::numerics::integrate::Integrator,
    max_phase_time: f64,
) -> impl Fn(Hybrid<R, NS, US, NF, UF>) -> Hybrid<R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    move |mut r: Hybrid<R, NS, US, NF, UF>| {
        r.integrator = integrator;
        with_phase_limit(r.without_contact_check(), max_phase_time).expect("checked")
    }
}

/// Largest gait file `--follow` reads, bytes.
const MAX_GAIT_FILE: u64 = 1 << 20;

/// `--follow FILE`: the gait that `stride gait --json` wrote to `file` (its parameters and
/// fixed point), found again at its own parameters and followed through the change to
/// `values` ([`stride::gaits::atlas::continue_in_parameter`]).
pub fn followed_gait<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    entry: &ModelEntry,
    values: &[f64],
    file: &std::path::Path,
    max_phase_time: f64,
    opts: &SearchOptions,
    integrator: stride::numerics::integrate::Integrator,
) -> Result<Gait, String>
where
    R: Robot<NS, US, NF, UF>,
{
    let name = file.display();
    let v = read_gait_file(entry, file)?;
    let number = |x: &serde_json::Value, what: &str| {
        x.as_f64()
            .filter(|f| f.is_finite())
            .ok_or_else(|| format!("--follow: {name} has no finite number at {what}"))
    };
    let from: Vec<f64> = entry
        .param_names
        .iter()
        .map(|p| {
            number(
                &v["settings"]["params"][*p],
                &format!("settings.params.{p}"),
            )
        })
        .collect::<Result<_, _>>()?;
    let configure = passive_search_robot::<R, NS, US, NF, UF>(integrator, max_phase_time);
    let base = configure(
        Hybrid::<R, NS, US, NF, UF>::from_values(&from).ok_or("internal error: parameter count")?,
    );
    let map = PoincareMap::new(&base);
    let x: Vec<f64> = map
        .names()
        .iter()
        .map(|n| number(&v["fixed_point"][n.as_str()], &format!("fixed_point.{n}")))
        .collect::<Result<_, _>>()?;
    let speed = number(&v["speed"], "speed")?;
    let g = map.find_gait(speed, &x, opts).map_err(|e| {
        format!("--follow: the fixed point in {name} is not a gait of its own parameters ({e})")
    })?;
    stride::gaits::atlas::continue_in_parameter(&g, &from, values, configure, opts).ok_or_else(|| {
        format!("--follow: the gait of {name} at {speed:.3} m/s is lost on the way from its parameters to these (steps down to 1/640 of the way)")
    })
}

/// The JSON of a gait file of `entry`'s robot: at most [`MAX_GAIT_FILE`] bytes, JSON, and
/// written for this model.
fn read_gait_file(entry: &ModelEntry, file: &std::path::Path) -> Result<serde_json::Value, String> {
    let name = file.display();
    let size = std::fs::metadata(file)
        .map_err(|e| format!("--follow: cannot read {name}: {e}"))?
        .len();
    if size > MAX_GAIT_FILE {
        return Err(format!(
            "--follow: {name} has {size} bytes; a gait file of `stride gait --json` has a few kB (at most {MAX_GAIT_FILE} bytes are read)"
        ));
    }
    let text =
        std::fs::read_to_string(file).map_err(|e| format!("--follow: cannot read {name}: {e}"))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| format!("--follow: {name} is not JSON: {e}"))?;
    let model = v["settings"]["model"].as_str().unwrap_or("");
    if model != entry.name {
        return Err(format!(
            "--follow: {name} holds a gait of `{model}`, not of `{}` (write one with `stride gait --model {} --json > FILE`)",
            entry.name, entry.name
        ));
    }
    Ok(v)
}
