//! The binary's commands that run on a robot (`gait`, `gaits`, `simulate`, the controller
//! experiments, the LQR, `reproduce`): each is a [`RobotVisitor`] that `models::visit_robot`
//! calls with the robot named by `--model`.

use serde_json::json;
use std::path::PathBuf;
use stride::gaits::poincare::{Family, Gait, PoincareMap, SearchOptions};
use stride::model::registry::ModelEntry;
use stride::model::robot::{Robot, RobotVisitor};
use stride::paper::reproduce::gait_json_named;
use stride::paper::results::GaitRecord;
use stride::sim::hybrid::Hybrid;

/// Implements [`RobotVisitor`] for a command type: `$body` runs with the robot type `R`, its
/// sizes `NS, US, NF, UF`, the command as `$cmd` and its registry entry as `$entry`.
macro_rules! robot_command {
    ($t:ty, |$cmd:ident, $entry:ident| $body:block) => {
        impl RobotVisitor for $t {
            type Output = Result<(), String>;
            #[allow(unused_mut)]
            fn visit<
                R: Robot<NS, US, NF, UF>,
                const NS: usize,
                const US: usize,
                const NF: usize,
                const UF: usize,
            >(
                self,
                $entry: &'static ModelEntry,
            ) -> Self::Output {
                let mut $cmd = self;
                $body
            }
        }
    };
}

/// Runs `visitor` on the robot `model`, or says which models are running robots.
pub fn on_robot<V: RobotVisitor<Output = Result<(), String>>>(
    model: &str,
    visitor: V,
) -> Result<(), String> {
    stride::models::visit_robot(model, visitor).unwrap_or_else(|_| {
        let known = stride::models::ROBOTS.join(", ");
        Err(match stride::catalog::find_model(model) {
            Some(_) => format!(
                "model `{model}` has no [robot] table, so it cannot run (running robots: {known})"
            ),
            None => format!("unknown model `{model}` (running robots: {known})"),
        })
    })
}

/// The parameter values (the model file's, with `overrides`) and the robot built from them.
fn robot_with<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    entry: &ModelEntry,
    overrides: &[(String, f64)],
    methods: stride::experiments::controlled::Methods,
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

fn settings_json(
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

pub use crate::text::readable;

fn check_speed(speed: Option<f64>) -> Result<(), String> {
    match speed {
        Some(v) if !(v.is_finite() && (0.0..=100.0).contains(&v)) => Err(format!(
            "--speed must be a number of m/s from 0 to 100, got {}",
            readable(v)
        )),
        _ => Ok(()),
    }
}

/// The gait at `speed`, or the default gait: shared by `gait` and `simulate`.
fn find<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    map: &PoincareMap<'_, R, NS, US, NF, UF>,
    speed: Option<f64>,
    opts: &SearchOptions,
) -> Result<Gait, stride::gaits::poincare::NoGait>
where
    R: Robot<NS, US, NF, UF>,
{
    find_located(map, speed, opts).map(|(g, _)| g)
}

/// [`find`] with where the gait was found (`None` for the default gait).
fn find_located<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    map: &PoincareMap<'_, R, NS, US, NF, UF>,
    speed: Option<f64>,
    opts: &SearchOptions,
) -> Result<(Gait, Option<stride::gaits::atlas::GaitOrigin>), stride::gaits::poincare::NoGait>
where
    R: Robot<NS, US, NF, UF>,
{
    match speed {
        Some(v) => map.gait_at_located(v, opts).map(|(g, o)| (g, Some(o))),
        None => map.default_gait(opts).map(|g| (g, None)),
    }
}

/// Checks `--max-phase-time` and sets the robot's phase limits from it.
fn with_phase_limit<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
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

/// `stride gait`.
pub struct GaitCmd {
    /// The integrator and Jacobian method (`--integrator`, `--jacobian`).
    pub methods: stride::experiments::controlled::Methods,
    /// Requested speed (default: the model's default gait).
    pub speed: Option<f64>,
    /// Parameter overrides.
    pub params: Vec<(String, f64)>,
    /// JSON output.
    pub json: bool,
    /// Longest stance and longest flight of a step, s.
    pub max_phase_time: f64,
    /// A gait file to follow through the parameter change.
    pub follow: Option<PathBuf>,
}

robot_command!(GaitCmd, |cmd, entry| {
    check_speed(cmd.speed)?;
    let (values, robot) = robot_with::<R, NS, US, NF, UF>(entry, &cmd.params, cmd.methods)?;
    let robot = with_phase_limit(robot.without_contact_check(), cmd.max_phase_time)?;
    let map = PoincareMap::new(&robot);
    let names = map.names();
    let opts = SearchOptions {
        jacobian: cmd.methods.jacobian,
        ..SearchOptions::default()
    };
    let weight = robot.total_mass() * robot.gravity();
    let found = match &cmd.follow {
        Some(file) => {
            let g = followed_gait::<R, NS, US, NF, UF>(
                entry,
                &values,
                file,
                cmd.max_phase_time,
                &opts,
                cmd.methods.integrator,
            )?;
            let origin = Some(stride::gaits::atlas::GaitOrigin::Followed);
            match cmd.speed {
                None => Ok((g, origin)),
                Some(v) => {
                    // along the followed gait's family to the speed asked
                    let fam = map.continue_family(&g, v, 0.5, &opts, |_| {});
                    match fam.last() {
                        Some(last) if (last.step.speed - v).abs() < 1e-9 => {
                            Ok((last.clone(), origin))
                        }
                        _ => find_located(&map, cmd.speed, &opts),
                    }
                }
            }
        }
        None => find_located(&map, cmd.speed, &opts),
    };
    match found {
        Ok((g, origin)) => {
            if cmd.json {
                let record = GaitRecord::new(&g, &names, weight).with_floquet_modes(&g);
                let mut v = json!(record);
                v["settings"] = settings_json(entry, &values, &opts, cmd.methods.integrator);
                v["settings"]["max_phase_time"] = json!(cmd.max_phase_time);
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
            if cmd.json {
                let v = json!({
                    "model": entry.name,
                    "requested_speed": if e.requested.is_finite() { json!(e.requested) } else { json!("default") },
                    "found": false,
                    "searched_speeds": e.searched,
                    "range": e.range.map(|(a, b)| json!([a, b])),
                    "nearest": e.nearest.as_ref().map(|g| gait_json_named(g, &names, weight)),
                });
                out!("{}", serde_json::to_string_pretty(&v).unwrap());
            } else if let Some(g) = &e.nearest {
                out!("nearest gait:");
                print_gait(g, &names);
            }
            Err(e.to_string())
        }
    }
});

/// `stride gaits`.
pub struct GaitsCmd {
    /// The integrator and Jacobian method (`--integrator`, `--jacobian`).
    pub methods: stride::experiments::controlled::Methods,
    /// Lowest speed to report, m/s (default: wherever the family ends).
    pub from: Option<f64>,
    /// Highest speed to report, m/s.
    pub to: Option<f64>,
    /// Continuation step, m/s.
    pub step: f64,
    /// Parameter overrides.
    pub params: Vec<(String, f64)>,
    /// JSON output.
    pub json: bool,
    /// CSV file.
    pub csv: Option<PathBuf>,
    /// Pseudo-arclength continuation instead of steps in the speed.
    pub arclength: bool,
    /// Longest stance and longest flight of a step, s.
    pub max_phase_time: f64,
    /// A gait file to follow through the parameter change.
    pub follow: Option<PathBuf>,
}

/// One family of the whole search as JSON.
fn mapped_family_json(
    f: &stride::gaits::atlas::MappedFamily,
    names: &[String],
    weight: f64,
) -> serde_json::Value {
    let tidy = |v: f64| if v.abs() < 1e-9 { 0.0 } else { v };
    let (lo, hi) = f.range();
    let first = f.gaits.first().expect("a family has a gait");
    let last = f.gaits.last().expect("a family has a gait");
    json!({
        "source": f.source,
        "range": [tidy(lo), tidy(hi)],
        "ends": [
            {"speed": tidy(first.step.speed), "energy": first.step.energy_start, "flight_duration": first.step.flight_duration, "why": f.ends[0].describe()},
            {"speed": tidy(last.step.speed), "energy": last.step.energy_start, "flight_duration": last.step.flight_duration, "why": f.ends[1].describe()},
        ],
        "folds": f.folds,
        "branch_points": f.branch_points,
        "points": f.gaits.len(),
        "gaits": f.gaits.iter().map(|g| gait_json_named(g, names, weight)).collect::<Vec<_>>(),
    })
}

fn family_csv(fam: &Family, names: &[String]) -> String {
    let mut s = format!(
        "speed,{},residual,stance_duration,flight_duration,step_length,energy,min_leg_length,min_normal_force,max_abs_multiplier\n",
        names.join(",")
    );
    for g in &fam.gaits {
        let x: Vec<String> = g.x.iter().map(|v| v.to_string()).collect();
        s.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{}\n",
            g.step.speed,
            x.join(","),
            g.residual,
            g.step.stance_duration,
            g.step.flight_duration,
            g.step.step_length,
            g.step.energy_start,
            if g.step.min_leg_length.is_finite() {
                g.step.min_leg_length.to_string()
            } else {
                String::new()
            },
            g.step.min_normal_force,
            g.max_abs_multiplier
        ));
    }
    s
}

robot_command!(GaitsCmd, |cmd, entry| {
    if !(cmd.step.is_finite() && cmd.step >= 0.01 && cmd.step <= 5.0) {
        return Err(format!(
            "--step must lie in [0.01, 5] m/s, got {}",
            cmd.step
        ));
    }
    for (flag, v) in [("--from", cmd.from), ("--to", cmd.to)] {
        if let Some(v) = v {
            if !(v.is_finite() && v > 0.0 && v <= 100.0) {
                return Err(format!(
                    "{flag} must be a number of m/s above 0 and at most 100, got {}",
                    readable(v)
                ));
            }
        }
    }
    if let (Some(a), Some(b)) = (cmd.from, cmd.to) {
        if a > b {
            return Err(format!(
                "--from ({}) must not be above --to ({}): the rows reported run from --from up to --to",
                readable(a),
                readable(b)
            ));
        }
    }
    let (values, robot) = robot_with::<R, NS, US, NF, UF>(entry, &cmd.params, cmd.methods)?;
    let robot = with_phase_limit(robot.without_contact_check(), cmd.max_phase_time)?;
    let map = PoincareMap::new(&robot);
    let names = map.names();
    let opts = SearchOptions {
        jacobian: cmd.methods.jacobian,
        ..SearchOptions::default()
    };
    let weight = robot.total_mass() * robot.gravity();
    // every family the one search finds (its first is the speed scan's, mapped along its
    // curve), from the speed scan, the symmetric seeds and the model file's gait followed
    // through the parameter change
    let mut extra = parameter_seed::<R, NS, US, NF, UF>(
        entry,
        &values,
        cmd.max_phase_time,
        &opts,
        cmd.methods.integrator,
    );
    if let Some(file) = &cmd.follow {
        let g = followed_gait::<R, NS, US, NF, UF>(
            entry,
            &values,
            file,
            cmd.max_phase_time,
            &opts,
            cmd.methods.integrator,
        )?;
        extra.insert(
            0,
            (g, stride::gaits::atlas::SeedSource::ParameterContinuation),
        );
    }
    eprintln!(
        "searching every family of passive gaits of {} ...",
        entry.name
    );
    let atlas = map.atlas(
        &stride::gaits::atlas::AtlasOptions::default(),
        &opts,
        extra,
        |_| {},
    );
    let start = match cmd.from.zip(cmd.to) {
        Some((a, b)) => map.gait_at(0.5 * (a + b), &opts).ok(),
        None => None,
    };
    let seed = match start {
        Some(g) => g,
        None => map.any_gait(&opts).or_else(|searched| {
            // no first gait from the speed scan: the first family of the whole search
            atlas
                .families
                .first()
                .and_then(|f| f.gaits.get(f.gaits.len() / 2).cloned())
                .ok_or(searched)
        }).map_err(|searched| {
            if !R::ROLES.passive_gait {
                return format!("`{}`: {}", entry.name, stride::gaits::poincare::NoGait::declared(0.0));
            }
            format!(
                "no passive gait found for `{}`: seeds at {} speeds from {:.2} to {:.2} m/s converged nowhere",
                entry.name,
                searched.len(),
                searched.iter().copied().fold(f64::INFINITY, f64::min),
                searched.iter().copied().fold(f64::NEG_INFINITY, f64::max)
            )
        })?,
    };
    eprintln!(
        "mapping the gait family of {} from {:.3} m/s ...",
        entry.name, seed.step.speed
    );
    // a hop in place has speed 0 to the search's precision: print 0.000, not -0.000
    let tidy = |v: f64| if v.abs() < 1e-9 { 0.0 } else { v };
    let show = |g: &stride::gaits::poincare::Gait| {
        eprint!(
            "\r  {:.3} m/s, {:.2} J   ",
            tidy(g.step.speed),
            g.step.energy_start
        )
    };
    let (mut fam, folds, arc_ends, branches) = if cmd.arclength {
        let a = map.family_arclength(
            &seed,
            &stride::gaits::continuation::ArclengthOptions::default(),
            &opts,
            show,
        );
        (a.family, a.folds, a.ends, a.branches)
    } else {
        let fam = map.family_through(&seed, cmd.step, &opts, show);
        let ends = [fam.low_end, fam.high_end].map(stride::gaits::continuation::ArcEnd::Family);
        (fam, Vec::new(), ends, Vec::new())
    };
    let branches_json: Vec<serde_json::Value> = branches
        .iter()
        .map(|b| {
            let (lo, hi) = b.range();
            let last = b.arc.gaits.last().expect("a branch starts with a gait");
            json!({
                "at": {"speed": tidy(b.at[0]), "energy": b.at[1]},
                "range": [tidy(lo), tidy(hi)],
                "end": b.arc.end.describe(),
                "gaits": b.arc.gaits.len(),
                "last": gait_json_named(last, &names, weight),
            })
        })
        .collect();
    eprintln!();
    let (lo, hi) = fam.range();
    let (lo, hi) = (tidy(lo), tidy(hi));
    fam.gaits.retain(|g| {
        cmd.from.is_none_or(|a| g.step.speed >= a - 1e-9)
            && cmd.to.is_none_or(|b| g.step.speed <= b + 1e-9)
    });
    if let Some(path) = &cmd.csv {
        std::fs::write(path, family_csv(&fam, &names))
            .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    }
    if cmd.json {
        let mut settings = settings_json(entry, &values, &opts, cmd.methods.integrator);
        settings["max_phase_time"] = json!(cmd.max_phase_time);
        let v = json!({
            "model": entry.name,
            "range": [lo, hi],
            "low_end": fam.low_end, "high_end": fam.high_end,
            "requested": [cmd.from, cmd.to],
            "continuation": if cmd.arclength { "arclength" } else { "speed" },
            "curve_ends": arc_ends.map(|e| e.describe()),
            "branches": branches_json,
            "folds": folds,
            "gaits": fam.gaits.iter().map(|g| gait_json_named(g, &names, weight)).collect::<Vec<_>>(),
            "families": atlas.families.iter().map(|f| mapped_family_json(f, &names, weight)).collect::<Vec<_>>(),
            "symmetric_seeds_searched": atlas.symmetric_searched,
            "settings": settings,
        });
        out!("{}", serde_json::to_string_pretty(&v).unwrap());
    } else {
        let shown: Vec<&String> = names
            .iter()
            .filter(|n| !n.ends_with("_dot"))
            .take(2)
            .collect();
        out!(
            "{:>8} {:>10} {:>10} {:>8} {:>8} {:>8} {:>9} {:>9} {:>10} {:>9}",
            "speed",
            shown.first().map_or("", |s| s.as_str()),
            shown.get(1).map_or("", |s| s.as_str()),
            "stance",
            "flight",
            "step",
            "min leg",
            "min N",
            "max|mult|",
            "energy"
        );
        for g in &fam.gaits {
            out!(
                "{:>8.3} {:>10.5} {:>10.5} {:>8.4} {:>8.4} {:>8.4} {:>9.4} {:>9.3} {:>10.3} {:>9.2}",
                tidy(g.step.speed),
                g.x[0],
                if shown.len() > 1 { g.x[1] } else { f64::NAN },
                g.step.stance_duration,
                g.step.flight_duration,
                g.step.step_length,
                g.step.min_leg_length,
                g.step.min_normal_force,
                g.max_abs_multiplier,
                g.step.energy_start
            );
        }
        out!("the family found covers {lo:.3} to {hi:.3} m/s");
        if cmd.arclength {
            // the ends of the curve, which need not be the slowest and fastest gaits
            for (g, end) in [
                (fam.gaits.first(), arc_ends[0]),
                (fam.gaits.last(), arc_ends[1]),
            ] {
                if let Some(g) = g {
                    out!(
                        "  at {:.3} m/s, {:.2} J, {}",
                        tidy(g.step.speed),
                        g.step.energy_start,
                        end.describe()
                    );
                }
            }
            if folds.is_empty() {
                out!("  no fold in the speed along the curve");
            }
            for v in &folds {
                out!("  the speed turns back at {v:.3} m/s (a fold)");
            }
            for b in &branches {
                let (lo, hi) = b.range();
                let last = b.arc.gaits.last().expect("a branch starts with a gait");
                out!(
                    "  another family meets it at {:.3} m/s, {:.2} J: it covers {:.3} to {:.3} m/s and ends at {:.3} m/s ({:.3} s flights) where {}",
                    tidy(b.at[0]),
                    b.at[1],
                    tidy(lo),
                    tidy(hi),
                    tidy(last.step.speed),
                    last.step.flight_duration,
                    b.arc.end.describe()
                );
            }
        } else {
            out!("  at {lo:.3} m/s {}", fam.low_end.describe());
            out!("  at {hi:.3} m/s {}", fam.high_end.describe());
        }
    }
    if !cmd.json {
        out!(
            "every family found ({} in all{}):",
            atlas.families.len(),
            if atlas.symmetric_searched {
                ", with the mid-stance symmetric seeds"
            } else {
                "; the stance does not mirror, so no symmetric seeds"
            }
        );
        for (k, f) in atlas.families.iter().enumerate() {
            let (flo, fhi) = f.range();
            let first = f.gaits.first().expect("a family has a gait");
            let last = f.gaits.last().expect("a family has a gait");
            out!(
                "  {}. {:.3} to {:.3} m/s, {} gaits, found by {}",
                k + 1,
                tidy(flo),
                tidy(fhi),
                f.gaits.len(),
                f.source.describe()
            );
            for (g, end) in [(first, f.ends[0]), (last, f.ends[1])] {
                out!(
                    "     ends at {:.3} m/s, {:.2} J, {:.3} s flights: {}",
                    tidy(g.step.speed),
                    g.step.energy_start,
                    g.step.flight_duration,
                    if end == stride::gaits::continuation::ArcEnd::PhaseTimeLimit {
                        format!(
                            "{} ({} s, --max-phase-time)",
                            end.describe(),
                            cmd.max_phase_time
                        )
                    } else {
                        end.describe().to_string()
                    }
                );
            }
        }
    }
    if cmd.from.is_some_and(|a| lo > a + 1e-9) || cmd.to.is_some_and(|b| hi < b - 1e-9) {
        eprintln!("note: the requested range is not fully covered");
    }
    Ok(())
});

/// The model file's default gait followed through the parameter change to `values`, as a
/// seed of the whole search (none where the values are the model file's, or it is lost).
fn parameter_seed<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    entry: &ModelEntry,
    values: &[f64],
    max_phase_time: f64,
    opts: &SearchOptions,
    integrator: stride::numerics::integrate::Integrator,
) -> Vec<(Gait, stride::gaits::atlas::SeedSource)>
where
    R: Robot<NS, US, NF, UF>,
{
    if values == entry.param_defaults {
        return Vec::new();
    }
    let configure = |mut r: Hybrid<R, NS, US, NF, UF>| {
        r.integrator = integrator;
        with_phase_limit(r.without_contact_check(), max_phase_time).expect("checked")
    };
    let Some(base) = Hybrid::<R, NS, US, NF, UF>::from_values(entry.param_defaults) else {
        return Vec::new();
    };
    let base = configure(base);
    let Ok(g) = PoincareMap::new(&base).default_gait(opts) else {
        return Vec::new();
    };
    stride::gaits::atlas::continue_in_parameter(&g, entry.param_defaults, values, configure, opts)
        .map(|g| vec![(g, stride::gaits::atlas::SeedSource::ParameterContinuation)])
        .unwrap_or_default()
}

/// Largest gait file `--follow` reads, bytes.
const MAX_GAIT_FILE: u64 = 1 << 20;

/// `--follow FILE`: the gait that `stride gait --json` wrote to `file` (its parameters and
/// fixed point), found again at its own parameters and followed through the change to
/// `values` ([`stride::gaits::atlas::continue_in_parameter`]).
fn followed_gait<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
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
    let configure = |mut r: Hybrid<R, NS, US, NF, UF>| {
        r.integrator = integrator;
        with_phase_limit(r.without_contact_check(), max_phase_time).expect("checked")
    };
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

/// `stride simulate`.
pub struct SimulateCmd {
    /// The integrator and Jacobian method (`--integrator`, `--jacobian`).
    pub methods: stride::experiments::controlled::Methods,
    /// Steps to run.
    pub steps: usize,
    /// Gait speed (default: the default gait).
    pub speed: Option<f64>,
    /// Deviation along x*.
    pub deviation: f64,
    /// Where the run starts.
    pub start: Start,
    /// Parameter overrides.
    pub params: Vec<(String, f64)>,
    /// CSV file of the time series.
    pub csv: Option<PathBuf>,
    /// JSON output.
    pub json: bool,
}

fn start_json(s: Start) -> serde_json::Value {
    match s {
        Start::Gait => json!("gait"),
        Start::Pose { lean } => json!({"pose": {"lean": lean}}),
    }
}

/// Where `stride simulate` starts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Start {
    /// At the passive gait's fixed point (deviated by `--deviation`).
    Gait,
    /// At the model file's touchdown pose with this lean (rad), the hip moving at the speed.
    Pose {
        /// Lean `alpha` of the pose, rad.
        lean: f64,
    },
}

/// Most steps one `simulate` may run.
pub const MAX_STEPS: usize = 10_000;

robot_command!(SimulateCmd, |cmd, entry| {
    if cmd.steps == 0 || cmd.steps > MAX_STEPS {
        return Err(format!(
            "--steps must be at least 1 and at most {MAX_STEPS}, got {}",
            cmd.steps
        ));
    }
    check_speed(cmd.speed)?;
    let (values, robot) = robot_with::<R, NS, US, NF, UF>(entry, &cmd.params, cmd.methods)?;
    let search = robot.clone().without_contact_check();
    let smap = PoincareMap::new(&search);
    let opts = SearchOptions {
        jacobian: cmd.methods.jacobian,
        ..SearchOptions::default()
    };
    let map = PoincareMap::new(&robot);
    // the reference the errors are measured from, its speed, and the start
    let (x_ref, speed, x0) = match cmd.start {
        Start::Gait => {
            let gait = find(&smap, cmd.speed, &opts).map_err(|e| {
                if e.declared_none {
                    // its sentence already names `--start pose`
                    e.to_string()
                } else {
                    format!("{e}; `--start pose` runs from the model's touchdown pose instead")
                }
            })?;
            let x0 = stride::sim::deviation::deviate_along(&gait.x, cmd.deviation);
            (gait.x, gait.step.speed, x0)
        }
        Start::Pose { lean } => {
            if cmd.deviation != 0.0 {
                return Err("--deviation applies to --start gait only".into());
            }
            if !(lean.is_finite() && lean.abs() <= 1.5) {
                return Err(format!(
                    "--lean must be between -1.5 and 1.5 rad, got {lean}"
                ));
            }
            let speed = cmd.speed.or(R::ROLES.default_speed).unwrap_or(0.0);
            let x0 = map.pose_start(speed, lean).ok_or_else(|| {
                format!("the touchdown pose at lean {lean} rad puts the hip at or below the ground")
            })?;
            (x0.clone(), speed, x0)
        }
    };
    let mut traj = stride::sim::trajectory::Trajectory::<R, NS, US, NF, UF>::new(&robot.model, 3);
    let run = stride::gaits::passive_run::run_passive(&map, &x0, &x_ref, cmd.steps, &mut traj);
    if let Some(path) = &cmd.csv {
        std::fs::write(path, traj.csv())
            .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    }
    if cmd.json {
        let v = json!({
            "settings": {"model": entry.name, "speed": speed, "deviation": cmd.deviation, "direction": "scale", "steps": cmd.steps, "start": start_json(cmd.start), "params": settings_json(entry, &values, &opts, cmd.methods.integrator)["params"]},
            "reference": x_ref, "start": run.start, "start_error_norm": run.start_error_norm,
            "steps": run.steps, "failure": run.failure,
        });
        out!("{}", serde_json::to_string_pretty(&v).unwrap());
    } else {
        match cmd.start {
            Start::Gait => out!(
                "{}: gait {:.4} m/s, deviation {:.3} % along x*, ‖x0 − x*‖ = {:.3e}",
                entry.name,
                speed,
                cmd.deviation * 100.0,
                run.start_error_norm
            ),
            Start::Pose { lean } => out!(
                "{}: from the touchdown pose at lean {lean} rad, hip at {speed:.4} m/s; x* below is that start",
                entry.name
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
    match &run.failure {
        Some(f) => Err(format!(
            "the run failed after {} of {} steps: {f}",
            run.steps.len(),
            cmd.steps
        )),
        None => Ok(()),
    }
});

/// Which controller experiment (`ftc`, `threshold`, `tune`).
pub enum CtrlKind {
    /// `stride ftc`.
    Ftc {
        /// CSV of the stance signals.
        csv: Option<PathBuf>,
    },
    /// `stride threshold`.
    Threshold {
        /// Largest deviation.
        max: f64,
        /// Sweep step.
        step: f64,
        /// Bisection resolution.
        resolution: f64,
        /// `--shard`, `--jsonl`, `--previous`.
        shards: crate::shards::ShardArgs,
    },
    /// `stride tune`.
    Tune {
        /// Coarse grid resolution.
        coarse: f64,
        /// Fine grid resolution.
        fine: f64,
        /// Half width of the curves.
        half_width: f64,
        /// Search with the exact model.
        exact: bool,
        /// CSV of the curves.
        csv: Option<PathBuf>,
        /// `--shard`, `--jsonl`, `--previous`.
        shards: crate::shards::ShardArgs,
    },
}

/// `stride ftc`, `stride threshold`, `stride tune`.
pub struct CtrlCmd {
    /// The controller and disturbance options.
    pub opts: stride::experiments::controlled::FtcOptions,
    /// JSON output.
    pub json: bool,
    /// Which experiment.
    pub kind: CtrlKind,
}

robot_command!(CtrlCmd, |cmd, entry| {
    use crate::experiments_output as ex;
    use stride::experiments::controlled::model_error;
    let text = match cmd.kind {
        CtrlKind::Ftc { csv } => {
            let o =
                ex::ftc_command::<R, NS, US, NF, UF>(entry, &cmd.opts, cmd.json, csv.as_deref())?;
            out!("{}", o.text);
            return match o.failure {
                Some(f) => Err(format!("the controlled run failed: {f}")),
                None => Ok(()),
            };
        }
        CtrlKind::Threshold {
            max,
            step,
            resolution,
            shards,
        } => ex::threshold_command::<R, NS, US, NF, UF>(
            entry, &cmd.opts, max, step, resolution, cmd.json, &shards,
        )?,
        CtrlKind::Tune {
            coarse,
            fine,
            half_width,
            exact,
            csv,
            shards,
        } => {
            // by default the plant carries the model file's model error: with an exact
            // model the gains drop out and the search would mean nothing
            let o = &mut cmd.opts;
            if !exact && o.plant_params.is_empty() && o.push.is_empty() && o.kick.is_empty() {
                o.plant_params = model_error::<R, NS, US, NF, UF>(entry);
            }
            ex::tune_command::<R, NS, US, NF, UF>(
                entry,
                &cmd.opts,
                coarse,
                fine,
                half_width,
                cmd.json,
                csv.as_deref(),
                &shards,
            )?
        }
    };
    out!("{text}");
    Ok(())
});

/// Options of the LQR commands.
pub struct LqrOptions {
    /// The integrator and Jacobian method (`--integrator`, `--jacobian`).
    pub methods: stride::experiments::controlled::Methods,
    /// The deviation's direction.
    pub direction: stride::sim::deviation::Direction,
    /// Gait speed (default: the default gait).
    pub speed: Option<f64>,
    /// Parameter overrides.
    pub params: Vec<(String, f64)>,
    /// Q diagonal (empty: defaults).
    pub q: Vec<f64>,
    /// R diagonal (empty: defaults).
    pub r: Vec<f64>,
    /// Stance intervals.
    pub intervals: usize,
    /// Torque limit.
    pub max_torque: Option<f64>,
    /// Force limit.
    pub max_force: Option<f64>,
    /// Let the ground pull on the point foot (no contact check in the runs).
    pub ignore_contact: bool,
}

/// Which LQR command.
pub enum LqrKind {
    /// `stride lqr`.
    Run {
        /// Deviation.
        deviation: f64,
        /// Steps.
        steps: usize,
        /// CSV of the time series.
        csv: Option<PathBuf>,
    },
    /// `stride lqr-region`.
    Region {
        /// Largest deviation tried.
        max: f64,
    },
}

/// `stride lqr`, `stride lqr-region`.
pub struct LqrCmd {
    /// Options.
    pub opts: LqrOptions,
    /// JSON output.
    pub json: bool,
    /// Which command.
    pub kind: LqrKind,
}

/// Most steps and stance intervals an LQR command takes.
const MAX_LQR_STEPS: usize = 10_000;
const MAX_LQR_INTERVALS: usize = 50;

robot_command!(LqrCmd, |cmd, entry| {
    use stride::control::lqr::{lqr_json, lqr_region_json, LqrSettings, LqrSetup, RegionOptions};
    let o = &cmd.opts;
    if o.intervals == 0 || o.intervals > MAX_LQR_INTERVALS {
        return Err(format!("--intervals must lie in 1..={MAX_LQR_INTERVALS}"));
    }
    let values = entry.params_with(&o.params).map_err(|e| e.to_string())?;
    // the section's dimension: every stance velocity plus the coordinates the touchdown leaves free
    let probe = Hybrid::<R, NS, US, NF, UF>::from_values(&values)
        .ok_or("internal error: parameter count")?;
    let n = PoincareMap::new(&probe).dim();
    let mut settings = LqrSettings::for_robot::<R, NS, US, NF, UF>(n, o.intervals);
    settings.linearization = o.methods.jacobian;
    settings.integrator = o.methods.integrator;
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
    let setup = LqrSetup::<R, NS, US, NF, UF>::new(entry, &values, o.speed, &settings)
        .map_err(|e| e.to_string())?;
    let direction = o.direction;
    direction
        .validate(setup.gait.x.len())
        .map_err(|e| e.to_string())?;
    match cmd.kind {
        LqrKind::Run {
            deviation,
            steps,
            csv,
        } => {
            if steps == 0 || steps > MAX_LQR_STEPS {
                return Err(format!(
                    "--steps must be at least 1 and at most {MAX_LQR_STEPS}"
                ));
            }
            let plant = setup.plant();
            let mut traj =
                stride::sim::trajectory::Trajectory::<R, NS, US, NF, UF>::new(&plant.model, 3);
            let (v, failure) = lqr_json(&setup, deviation, &direction, steps, Some(&mut traj));
            if let Some(path) = &csv {
                std::fs::write(path, traj.csv())
                    .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
            }
            let failed = || match &failure {
                Some(f) => Err(format!("the LQR run failed: {f}")),
                None => Ok(()),
            };
            if cmd.json {
                out!("{}", serde_json::to_string_pretty(&v).unwrap());
                return failed();
            }
            out!(
                "{}: gait {:.4} m/s, deviation {:.3} % ({direction}), closed-loop spectral radius {:.4}",
                entry.name,
                setup.gait.step.speed,
                deviation * 100.0,
                setup.lqr.closed_loop_spectral_radius
            );
            let names = setup.lqr.param.names();
            let runs: Vec<&serde_json::Value> = match v.get("runs") {
                Some(r) => r.as_array().unwrap().iter().collect(),
                None => vec![&v],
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
            return failed();
        }
        LqrKind::Region { max } => {
            let opts = RegionOptions {
                max_deviation: max,
                ..Default::default()
            };
            eprintln!("bisecting the regions of the LQR and of the finite-time controller ...");
            let v = lqr_region_json(&setup, &direction, &opts);
            if cmd.json {
                out!("{}", serde_json::to_string_pretty(&v).unwrap());
                return Ok(());
            }
            let pct = |k: &str| {
                v[k].as_f64()
                    .map_or("-".to_string(), |x| format!("{:.3} %", x * 100.0))
            };
            out!(
                "closed-loop spectral radius {:.4}",
                v["closed_loop_spectral_radius"]
                    .as_f64()
                    .unwrap_or(f64::NAN)
            );
            out!(
                "LQR region (back within 20 steps):                      {}",
                pct("region")
            );
            out!(
                "finite-time controller region:                          {}",
                pct("ftc_region")
            );
            out!(
                "finite-time controller, ZMP on the foot, contact kept:  {}",
                pct("ftc_region_feasible")
            );
            if let Some(e) = v["ftc_error"].as_str() {
                out!("the finite-time controller does not apply: {e}");
            }
        }
    }
    Ok(())
});

/// `stride reproduce`.
pub struct ReproduceCmd {
    /// The integrator and Jacobian method (`--integrator`, `--jacobian`).
    pub methods: stride::experiments::controlled::Methods,
    /// Output folder.
    pub out: PathBuf,
    /// Coarser search.
    pub quick: bool,
    /// Directions per size of the regions section.
    pub regions_directions: Option<usize>,
}

robot_command!(ReproduceCmd, |cmd, entry| {
    let s = stride::paper::reproduce::reproduce::<R, NS, US, NF, UF>(
        entry,
        &cmd.out,
        cmd.quick,
        cmd.regions_directions,
        cmd.methods,
    )
    .map_err(|e| e.to_string())?;
    out!(
        "wrote {} files to {} in {:.1} s",
        s.files.len(),
        s.out_dir.display(),
        s.seconds
    );
    Ok(())
});

/// `stride reproduce --only FIG`: one figure or the report again, from the saved results.
pub fn redraw(out: &std::path::Path, name: &str) -> Result<(), String> {
    let files = stride::paper::reproduce::redraw(out, name).map_err(|e| e.to_string())?;
    out!(
        "redrew {} from {}",
        files
            .iter()
            .map(|f| f.display().to_string())
            .collect::<Vec<_>>()
            .join(", "),
        out.join("results.json").display()
    );
    Ok(())
}

/// `stride design`.
pub struct DesignCmd {
    /// The query.
    pub opts: stride::experiments::design::DesignOptions,
    /// JSON output.
    pub json: bool,
    /// Folder for the map (`design_map.svg`, `.png`) and `design.csv`.
    pub out: Option<PathBuf>,
    /// `--shard K/N` and `--jsonl FILE`: write this shard's grid points as records instead.
    pub shard: crate::shards::ShardArgs,
}

/// `stride design`'s output (the table or `--json`), from its report.
pub fn render_design(report: &stride::experiments::design::DesignReport, as_json: bool) -> String {
    if as_json {
        return serde_json::to_string_pretty(report).unwrap();
    }
    let mut lines = Vec::new();
    let head: Vec<String> = report.free.iter().map(|n| format!("{n:>14}")).collect();
    lines.push(format!(
        "{} {:>10} {:>10}  {:<6} ends (low / high) or why",
        head.join(" "),
        "low m/s",
        "high m/s",
        "target"
    ));
    // speeds within 1e-9 of 0 are hops in place: 0.000, not -0.000
    let tidy = |v: f64| if v.abs() < 1e-9 { 0.0 } else { v };
    for p in &report.points {
        let vals: Vec<String> = p.values.iter().map(|v| format!("{v:>14.6}")).collect();
        lines.push(match &p.family {
            Some(f) => format!(
                "{} {:>10.3} {:>10.3}  {:<6} {} / {}",
                vals.join(" "),
                tidy(f.range[0]),
                tidy(f.range[1]),
                if p.gait.is_some() { "gait" } else { "-" },
                f.low_end,
                f.high_end
            ),
            None => format!(
                "{} {:>10} {:>10}  {:<6} {}",
                vals.join(" "),
                "-",
                "-",
                "-",
                p.note.clone().unwrap_or_default()
            ),
        });
    }
    lines.join("\n")
}

/// The error (exit status 2) of a design query no point of which reaches the target.
pub fn design_verdict(report: &stride::experiments::design::DesignReport) -> Result<(), String> {
    if !report.found.is_empty() {
        return Ok(());
    }
    let show = |v: &[f64]| -> String {
        report
            .free
            .iter()
            .zip(v)
            .map(|(n, x)| format!("{n} = {x:.6}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let ranges: Vec<String> = report
        .free
        .iter()
        .zip(&report.ranges)
        .map(|(n, [a, b])| format!("{n} in {a}..{b}"))
        .collect();
    let fastest = match (report.fastest_speed, &report.fastest_at) {
        (Some(v), Some(at)) => format!("; the fastest family reached {v:.3} m/s, at {}", show(at)),
        _ => "; no point had a passive gait".into(),
    };
    Err(format!(
        "no point of {} ({} in all) has a passive gait at {} m/s{fastest}",
        ranges.join(", "),
        report.points.len(),
        report.target_speed
    ))
}

/// Writes `design.csv` and the map figure of a design query into `dir`.
fn write_design(
    dir: &std::path::Path,
    r: &stride::experiments::design::DesignReport,
) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let mut csv = r.free.join(",")
        + ",slowest_m_s,fastest_m_s,low_end,high_end,gait_at_target,branch,residual\n";
    for p in &r.points {
        let vals: Vec<String> = p.values.iter().map(|v| format!("{v}")).collect();
        let (lo, hi, le, he) = match &p.family {
            Some(f) => (
                format!("{}", f.range[0] + 0.0),
                format!("{}", f.range[1] + 0.0),
                f.low_end.as_str(),
                f.high_end.as_str(),
            ),
            None => (String::new(), String::new(), "", ""),
        };
        let res = p
            .gait
            .as_ref()
            .map_or(String::new(), |g| format!("{:e}", g.residual));
        csv += &format!(
            "{},{lo},{hi},\"{le}\",\"{he}\",{},{},{res}\n",
            vals.join(","),
            p.gait.is_some(),
            p.branch.as_deref().unwrap_or("")
        );
    }
    let path = dir.join("design.csv");
    std::fs::write(&path, csv).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    // one group per value of the second parameter (or one group)
    let mut groups: Vec<(String, Vec<(f64, f64, f64)>)> = Vec::new();
    for p in &r.points {
        let label = match (r.free.get(1), p.values.get(1)) {
            (Some(n), Some(v)) => format!("{n} = {v:.4}"),
            _ => String::new(),
        };
        let (lo, hi) = p
            .family
            .as_ref()
            .map_or((f64::NAN, f64::NAN), |f| (f.range[0], f.range[1]));
        match groups.iter_mut().find(|g| g.0 == label) {
            Some(g) => g.1.push((p.values[0], lo, hi)),
            None => groups.push((label, vec![(p.values[0], lo, hi)])),
        }
    }
    let [a, b] = r.ranges[0];
    let log_x = a > 0.0 && b > 0.0 && (b / a > 4.0 || a / b > 4.0);
    stride::paper::figures::fig_design_map(dir, &r.free[0], log_x, r.target_speed, &groups)
        .map_err(|e| e.to_string())?;
    eprintln!(
        "wrote {}, design_map.svg and design_map.png in {}",
        path.display(),
        dir.display()
    );
    Ok(())
}

robot_command!(DesignCmd, |cmd, entry| {
    let names: Vec<&str> = cmd.opts.free.iter().map(|(n, _)| n.as_str()).collect();
    // both ends of every range are values a run may take, checked before anything is said
    for (n, (a, b)) in &cmd.opts.free {
        for end in [a, b] {
            entry
                .params_with(&[(n.clone(), *end)])
                .map_err(|e| format!("--range {n}: {e}"))?;
        }
    }
    let ranges: Vec<String> = cmd
        .opts
        .free
        .iter()
        .map(|(n, (a, b))| format!("{n} in {}..{}", readable(*a), readable(*b)))
        .collect();
    let n = cmd.opts.points.pow(names.len() as u32);
    eprintln!(
        "searching {n} points ({}) for a passive gait at {} m/s ...",
        ranges.join(", "),
        cmd.opts.target_speed
    );
    let show = |v: &[f64]| -> String {
        names
            .iter()
            .zip(v)
            .map(|(n, x)| format!("{n} = {x:.6}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let done = std::sync::atomic::AtomicUsize::new(0);
    let progress = |p: &stride::experiments::design::DesignPoint| {
        let k = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        let what = match (&p.family, &p.note) {
            (Some(f), _) if p.branch.as_deref() == Some("family") => format!(
                "family {:.3}..{:.3} m/s, gait at the target",
                f.range[0], f.range[1]
            ),
            _ if p.gait.is_some() => "gait at the target found by the search there".into(),
            (_, Some(note)) => note.clone(),
            _ => String::new(),
        };
        eprintln!("  [{k}/{n}] {}: {what}", show(&p.values));
    };
    if let Some(path) = &cmd.shard.jsonl {
        if !cmd.shard.previous.is_empty() {
            return Err("a design sweep has one stage: --previous has nothing to add".into());
        }
        let shard = cmd.shard.shard();
        let (total, points) = stride::experiments::design::design_points::<R, NS, US, NF, UF>(
            entry, &cmd.opts, shard, &progress,
        )
        .map_err(|e| e.to_string())?;
        let settings = json!({"model": entry.name, "options": &cmd.opts});
        let stage = stride::experiments::design::DESIGN_STAGES[0];
        let records: Vec<stride::experiments::shard::PointRecord> = points
            .iter()
            .map(|(i, p, seconds)| stride::experiments::shard::PointRecord {
                sweep: "design".into(),
                settings: settings.clone(),
                stage: stage.into(),
                total,
                index: *i,
                shard,
                seconds: *seconds,
                value: serde_json::to_value(p).expect("a design point serializes"),
            })
            .collect();
        crate::shards::write_records(path, &records)?;
        out!(
            "{}",
            crate::shards::summary(
                "design",
                shard,
                &[(stage, records.len(), total)],
                path,
                &stride::experiments::design::DESIGN_STAGES
            )
        );
        return Ok(());
    }
    if let Some(dir) = &cmd.out {
        // before the work: a folder that cannot be made is refused at once
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("--out: cannot create {}: {e}", dir.display()))?;
    }
    let report =
        stride::experiments::design::design::<R, NS, US, NF, UF>(entry, &cmd.opts, &progress)
            .map_err(|e| e.to_string())?;
    if let Some(dir) = &cmd.out {
        write_design(dir, &report)?;
    }
    out!("{}", render_design(&report, cmd.json));
    design_verdict(&report)?;
    Ok(())
});
