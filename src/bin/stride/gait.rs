//! `stride gait`: one passive periodic gait (at `--speed`, the model's default, or followed
//! from a gait file), as a table or JSON; the nearest gait when none is found.

use serde_json::json;
use stride::experiments::controlled::Methods;
use stride::gaits::atlas::GaitOrigin;
use stride::gaits::poincare::{Gait, NoGait, PoincareMap, SearchOptions};
use stride::model::registry::ModelEntry;
use stride::model::robot::Robot;
use stride::paper::reproduce::gait_json_named;
use stride::paper::results::GaitRecord;

use crate::options::{FollowArgs, JsonArg, ModelArg, ParamArgs};
use crate::robot::{
    check_speed, find_located, followed_gait, on_robot, robot_with, search_options, settings_json,
    with_phase_limit, RobotCommand,
};

/// `stride gait`.
#[derive(clap::Args)]
pub struct GaitArgs {
    #[command(flatten)]
    follow: FollowArgs,

    /// Forward speed, m/s (default: the model file's `[robot.gait] speed`, else the
    /// middle of the gait family found).
    #[arg(long, allow_hyphen_values = true)]
    speed: Option<f64>,
    #[command(flatten)]
    robot: ModelArg,
    #[command(flatten)]
    overrides: ParamArgs,
    #[command(flatten)]
    output: JsonArg,
}

/// Runs `stride gait`.
pub fn run(args: &GaitArgs, methods: Methods) -> Result<(), String> {
    on_robot(&args.robot.model, args, methods)
}

impl RobotCommand for GaitArgs {
    fn run_on<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
        &self,
        entry: &'static ModelEntry,
        methods: Methods,
    ) -> Result<(), String>
    where
        R: Robot<NS, US, NF, UF>,
    {
        check_speed(self.speed)?;
        let max_phase_time = self.follow.max_phase_time;
        let (values, robot) =
            robot_with::<R, NS, US, NF, UF>(entry, &self.overrides.params, methods)?;
        let robot = with_phase_limit(robot.without_contact_check(), max_phase_time)?;
        let map = PoincareMap::new(&robot);
        let names = map.names();
        let opts = search_options(methods);
        let weight = robot.total_mass() * robot.gravity();
        let found = match &self.follow.follow {
            Some(file) => {
                let g = followed_gait::<R, NS, US, NF, UF>(
                    entry,
                    &values,
                    file,
                    max_phase_time,
                    &opts,
                    methods.integrator,
                )?;
                match at_speed_along(&map, g, self.speed, &opts) {
                    Some(found) => Ok(found),
                    None => find_located(&map, self.speed, &opts),
                }
            }
            None => find_located(&map, self.speed, &opts),
        };
        let json = self.output.json;
        match found {
            Ok((g, origin)) => {
                if json {
                    let record = GaitRecord::new(&g, &names, weight).with_floquet_modes(&g);
                    let mut v = json!(record);
                    v["settings"] = settings_json(entry, &values, &opts, methods.integrator);
                    v["settings"]["max_phase_time"] = json!(max_phase_time);
                    if let Some(o) = origin {
                        v["origin"] = json!(o);
                    }
                    out!("{}", serde_json::to_string_pretty(&v).unwrap());
                } else {
                    out!("model              {}", entry.name);
                    print_gait(&g, &names);
                    if let Some(o) = origin {
                        out!("found              {}", o.describe());
                    }
                }
                Ok(())
            }
            Err(e) => {
                print_no_gait(entry, &e, &names, weight, json);
                Err(e.to_string())
            }
        }
    }
}

/// The followed gait `g`, or its family's gait at `speed` (`None` where the family does
/// not reach it: the search by speed then decides).
fn at_speed_along<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    map: &PoincareMap<'_, R, NS, US, NF, UF>,
    g: Gait,
    speed: Option<f64>,
    opts: &SearchOptions,
) -> Option<(Gait, Option<GaitOrigin>)>
where
    R: Robot<NS, US, NF, UF>,
{
    let origin = Some(GaitOrigin::Followed);
    match speed {
        None => Some((g, origin)),
        Some(v) => {
            // along the followed gait's family to the speed asked
            let fam = map.continue_family(&g, v, 0.5, opts, |_| {});
            match fam.last() {
                Some(last) if (last.step.speed - v).abs() < 1e-9 => Some((last.clone(), origin)),
                _ => None,
            }
        }
    }
}

/// What `stride gait` prints when no gait is found: the search as JSON, or the nearest gait.
fn print_no_gait(entry: &ModelEntry, e: &NoGait, names: &[String], weight: f64, json: bool) {
    if json {
        let v = json!({
            "model": entry.name,
            "requested_speed": if e.requested.is_finite() { json!(e.requested) } else { json!("default") },
            "found": false,
            "searched_speeds": e.searched,
            "range": e.range.map(|(a, b)| json!([a, b])),
            "nearest": e.nearest.as_ref().map(|g| gait_json_named(g, names, weight)),
        });
        out!("{}", serde_json::to_string_pretty(&v).unwrap());
    } else if let Some(g) = &e.nearest {
        out!("nearest gait:");
        print_gait(g, names);
    }
}

/// The human table of one gait.
fn print_gait(g: &Gait, names: &[String]) {
    out!("speed              {:.6} m/s", g.step.speed);
    let fp: Vec<String> = names
        .iter()
        .zip(&g.x)
        .map(|(n, v)| format!("{n} = {v:.9}"))
        .collect();
    out!("fixed point        {}", fp.join(", "));
    out!("residual           {:.3e}", g.residual);
    out!(
        "stance / flight    {:.6} s / {:.6} s",
        g.step.stance_duration,
        g.step.flight_duration
    );
    out!("step length        {:.6} m", g.step.step_length);
    out!("energy             {:.6} J", g.step.energy_start);
    if g.step.min_leg_length.is_finite() {
        out!("min leg length     {:.6} m", g.step.min_leg_length);
    }
    out!("min normal force   {:.3} N", g.step.min_normal_force);
    let m: Vec<String> = g
        .multipliers
        .iter()
        .map(|(re, im)| {
            if im.abs() > 0.0 {
                format!("{re:.6}{im:+.6}i")
            } else {
                format!("{re:.6}")
            }
        })
        .collect();
    out!("multipliers        {}", m.join(", "));
    out!(
        "max |multiplier|   {:.6} ({})",
        g.max_abs_multiplier,
        if g.max_abs_multiplier > 1.0 + 1e-6 {
            "unstable"
        } else {
            "not unstable"
        }
    );
}
