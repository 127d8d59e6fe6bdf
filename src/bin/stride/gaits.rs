//! `stride gaits`: the family of passive gaits through the first one found, continued in
//! the speed or along its curve, and every family the one search of the atlas finds; as a
//! table, JSON or CSV.

use serde_json::json;
use stride::experiments::controlled::Methods;
use stride::gaits::atlas::{Atlas, MappedFamily, SeedSource};
use stride::gaits::continuation::{ArcEnd, Branch};
use stride::gaits::poincare::{Family, Gait, NoGait, PoincareMap, SearchOptions};
use stride::model::registry::ModelEntry;
use stride::model::robot::Robot;
use stride::paper::reproduce::gait_json_named;
use stride::sim::hybrid::Hybrid;

use crate::options::{FollowArgs, JsonArg, ModelArg, ParamArgs};
use crate::robot::{
    followed_gait, on_robot, passive_search_robot, robot_with, search_options, settings_json,
    with_phase_limit, RobotCommand,
};
use crate::text::readable;

/// `stride gaits`.
#[derive(clap::Args)]
pub struct GaitsArgs {
    #[command(flatten)]
    follow: FollowArgs,

    /// Lowest speed to report, m/s (default: the family's slow end).
    #[arg(long, allow_hyphen_values = true)]
    from: Option<f64>,
    /// Highest speed to report, m/s (default: the family's fast end).
    #[arg(long, allow_hyphen_values = true)]
    to: Option<f64>,
    /// Largest continuation step, m/s (0.01 to 5).
    #[arg(long, default_value_t = 0.25, allow_hyphen_values = true)]
    step: f64,
    #[command(flatten)]
    robot: ModelArg,
    #[command(flatten)]
    overrides: ParamArgs,
    #[command(flatten)]
    output: JsonArg,
    /// Write the rows as CSV to this file.
    #[arg(long)]
    csv: Option<std::path::PathBuf>,
    /// Follow the family along its curve (pseudo-arclength continuation, steps of 0.1 in
    /// the section state) instead of in steps of the speed: passes folds in the speed and
    /// follows families of constant speed, such as hops in place, in energy.
    #[arg(long, conflicts_with_all = ["from", "to"])]
    arclength: bool,
}

/// Runs `stride gaits`.
pub fn run(args: &GaitsArgs, methods: Methods) -> Result<(), String> {
    on_robot(&args.robot.model, args, methods)
}

/// A speed within 1e-9 of 0 is a hop in place: 0.000, not -0.000.
fn tidy(v: f64) -> f64 {
    if v.abs() < 1e-9 {
        0.0
    } else {
        v
    }
}

/// The family through the seed gait, as `stride gaits` reports it.
struct MappedCurve {
    /// The family's gaits (those within `--from`, `--to`).
    family: Family,
    /// Its speed range before the rows were cut to `--from`, `--to`.
    range: (f64, f64),
    /// The speeds where the speed turns back along the curve (`--arclength`).
    folds: Vec<f64>,
    /// What ended the curve at each end.
    ends: [ArcEnd; 2],
    /// The families that branch off it (`--arclength`).
    branches: Vec<Branch>,
}

impl RobotCommand for GaitsArgs {
    fn run_on<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
        &self,
        entry: &'static ModelEntry,
        methods: Methods,
    ) -> Result<(), String>
    where
        R: Robot<NS, US, NF, UF>,
    {
        self.check_speeds()?;
        let (values, robot) =
            robot_with::<R, NS, US, NF, UF>(entry, &self.overrides.params, methods)?;
        let robot = with_phase_limit(robot.without_contact_check(), self.follow.max_phase_time)?;
        let map = PoincareMap::new(&robot);
        let names = map.names();
        let opts = search_options(methods);
        let weight = robot.total_mass() * robot.gravity();
        // every family the one search finds (its first is the speed scan's, mapped along its
        // curve), from the speed scan, the symmetric seeds and the model file's gait followed
        // through the parameter change
        let extra = self.extra_seeds::<R, NS, US, NF, UF>(entry, &values, &opts, methods)?;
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
        let seed = self.seed_gait(entry, &map, &atlas, &opts)?;
        eprintln!(
            "mapping the gait family of {} from {:.3} m/s ...",
            entry.name, seed.step.speed
        );
        let curve = self.curve(&map, &seed, &opts);
        if let Some(path) = &self.csv {
            std::fs::write(path, family_csv(&curve.family, &names))
                .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        }
        if self.output.json {
            let mut settings = settings_json(entry, &values, &opts, methods.integrator);
            settings["max_phase_time"] = json!(self.follow.max_phase_time);
            let v = self.json(entry, &curve, &atlas, &names, weight, settings);
            out!("{}", serde_json::to_string_pretty(&v).unwrap());
        } else {
            print_table(&curve.family, &names);
            self.print_curve(&curve);
            self.print_atlas(&atlas);
        }
        let (lo, hi) = curve.range;
        if self.from.is_some_and(|a| lo > a + 1e-9) || self.to.is_some_and(|b| hi < b - 1e-9) {
            eprintln!("note: the requested range is not fully covered");
        }
        Ok(())
    }
}

impl GaitsArgs {
    /// Refuses a `--step`, `--from` or `--to` out of range, and `--from` above `--to`.
    fn check_speeds(&self) -> Result<(), String> {
        if !(self.step.is_finite() && self.step >= 0.01 && self.step <= 5.0) {
            return Err(format!(
                "--step must lie in [0.01, 5] m/s, got {}",
                self.step
            ));
        }
        for (flag, v) in [("--from", self.from), ("--to", self.to)] {
            if let Some(v) = v {
                if !(v.is_finite() && v > 0.0 && v <= 100.0) {
                    return Err(format!(
                        "{flag} must be a number of m/s above 0 and at most 100, got {}",
                        readable(v)
                    ));
                }
            }
        }
        if let (Some(a), Some(b)) = (self.from, self.to) {
            if a > b {
                return Err(format!(
                    "--from ({}) must not be above --to ({}): the rows reported run from --from up to --to",
                    readable(a),
                    readable(b)
                ));
            }
        }
        Ok(())
    }

    /// The seeds of the atlas besides its own: the model file's gait followed to these
    /// parameters, and the `--follow` file's gait first.
    fn extra_seeds<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
        &self,
        entry: &ModelEntry,
        values: &[f64],
        opts: &SearchOptions,
        methods: Methods,
    ) -> Result<Vec<(Gait, SeedSource)>, String>
    where
        R: Robot<NS, US, NF, UF>,
    {
        let max_phase_time = self.follow.max_phase_time;
        let mut extra = parameter_seed::<R, NS, US, NF, UF>(
            entry,
            values,
            max_phase_time,
            opts,
            methods.integrator,
        );
        if let Some(file) = &self.follow.follow {
            let g = followed_gait::<R, NS, US, NF, UF>(
                entry,
                values,
                file,
                max_phase_time,
                opts,
                methods.integrator,
            )?;
            extra.insert(0, (g, SeedSource::ParameterContinuation));
        }
        Ok(extra)
    }

    /// The gait the family is mapped from: the one in the middle of `--from`, `--to`, else
    /// the speed scan's first, else the middle of the atlas's first family.
    fn seed_gait<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
        &self,
        entry: &ModelEntry,
        map: &PoincareMap<'_, R, NS, US, NF, UF>,
        atlas: &Atlas,
        opts: &SearchOptions,
    ) -> Result<Gait, String>
    where
        R: Robot<NS, US, NF, UF>,
    {
        if let Some((a, b)) = self.from.zip(self.to) {
            if let Ok(g) = map.gait_at(0.5 * (a + b), opts) {
                return Ok(g);
            }
        }
        map.any_gait(opts)
            .or_else(|searched| {
                // no first gait from the speed scan: the first family of the whole search
                atlas
                    .families
                    .first()
                    .and_then(|f| f.gaits.get(f.gaits.len() / 2).cloned())
                    .ok_or(searched)
            })
            .map_err(|searched| {
                if !R::ROLES.passive_gait {
                    return format!("`{}`: {}", entry.name, NoGait::declared(0.0));
                }
                format!(
                    "no passive gait found for `{}`: seeds at {} speeds from {:.2} to {:.2} m/s converged nowhere",
                    entry.name,
                    searched.len(),
                    searched.iter().copied().fold(f64::INFINITY, f64::min),
                    searched.iter().copied().fold(f64::NEG_INFINITY, f64::max)
                )
            })
    }

    /// The family through `seed`, in steps of the speed or along its curve
    /// (`--arclength`), its rows cut to `--from`, `--to`.
    fn curve<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
        &self,
        map: &PoincareMap<'_, R, NS, US, NF, UF>,
        seed: &Gait,
        opts: &SearchOptions,
    ) -> MappedCurve
    where
        R: Robot<NS, US, NF, UF>,
    {
        let show = |g: &Gait| {
            eprint!(
                "\r  {:.3} m/s, {:.2} J   ",
                tidy(g.step.speed),
                g.step.energy_start
            )
        };
        let (mut family, folds, ends, branches) = if self.arclength {
            let a = map.family_arclength(
                seed,
                &stride::gaits::continuation::ArclengthOptions::default(),
                opts,
                show,
            );
            (a.family, a.folds, a.ends, a.branches)
        } else {
            let fam = map.family_through(seed, self.step, opts, show);
            let ends = [fam.low_end, fam.high_end].map(ArcEnd::Family);
            (fam, Vec::new(), ends, Vec::new())
        };
        eprintln!();
        let (lo, hi) = family.range();
        family.gaits.retain(|g| {
            self.from.is_none_or(|a| g.step.speed >= a - 1e-9)
                && self.to.is_none_or(|b| g.step.speed <= b + 1e-9)
        });
        MappedCurve {
            family,
            range: (tidy(lo), tidy(hi)),
            folds,
            ends,
            branches,
        }
    }

    /// `stride gaits --json`.
    fn json(
        &self,
        entry: &ModelEntry,
        curve: &MappedCurve,
        atlas: &Atlas,
        names: &[String],
        weight: f64,
        settings: serde_json::Value,
    ) -> serde_json::Value {
        let fam = &curve.family;
        let branches: Vec<serde_json::Value> = curve
            .branches
            .iter()
            .map(|b| {
                let (lo, hi) = b.range();
                let last = b.arc.gaits.last().expect("a branch starts with a gait");
                json!({
                    "at": {"speed": tidy(b.at[0]), "energy": b.at[1]},
                    "range": [tidy(lo), tidy(hi)],
                    "end": b.arc.end.describe(),
                    "gaits": b.arc.gaits.len(),
                    "last": gait_json_named(last, names, weight),
                })
            })
            .collect();
        json!({
            "model": entry.name,
            "range": [curve.range.0, curve.range.1],
            "low_end": fam.low_end, "high_end": fam.high_end,
            "requested": [self.from, self.to],
            "continuation": if self.arclength { "arclength" } else { "speed" },
            "curve_ends": curve.ends.map(|e| e.describe()),
            "branches": branches,
            "folds": curve.folds,
            "gaits": fam.gaits.iter().map(|g| gait_json_named(g, names, weight)).collect::<Vec<_>>(),
            "families": atlas.families.iter().map(|f| mapped_family_json(f, names, weight)).collect::<Vec<_>>(),
            "symmetric_seeds_searched": atlas.symmetric_searched,
            "settings": settings,
        })
    }

    /// The range of the family and what ended it (with `--arclength`: the curve's ends,
    /// its folds and the families branching off it).
    fn print_curve(&self, curve: &MappedCurve) {
        let (lo, hi) = curve.range;
        let fam = &curve.family;
        out!("the family found covers {lo:.3} to {hi:.3} m/s");
        if !self.arclength {
            out!("  at {lo:.3} m/s {}", fam.low_end.describe());
            out!("  at {hi:.3} m/s {}", fam.high_end.describe());
            return;
        }
        // the ends of the curve, which need not be the slowest and fastest gaits
        for (g, end) in [
            (fam.gaits.first(), curve.ends[0]),
            (fam.gaits.last(), curve.ends[1]),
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
        if curve.folds.is_empty() {
            out!("  no fold in the speed along the curve");
        }
        for v in &curve.folds {
            out!("  the speed turns back at {v:.3} m/s (a fold)");
        }
        for b in &curve.branches {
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
    }

    /// Every family of the atlas, with its range, source and ends.
    fn print_atlas(&self, atlas: &Atlas) {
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
                    if end == ArcEnd::PhaseTimeLimit {
                        format!(
                            "{} ({} s, --max-phase-time)",
                            end.describe(),
                            self.follow.max_phase_time
                        )
                    } else {
                        end.describe().to_string()
                    }
                );
            }
        }
    }
}

/// The human table of the family's gaits (the first two section coordinates shown).
fn print_table(fam: &Family, names: &[String]) {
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
}

/// One family of the whole search as JSON.
fn mapped_family_json(f: &MappedFamily, names: &[String], weight: f64) -> serde_json::Value {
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

/// `--csv`: the family's gaits, one row each.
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

/// The model file's default gait followed through the parameter change to `values`, as a
/// seed of the whole search (none where the values are the model file's, or it is lost).
fn parameter_seed<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    entry: &ModelEntry,
    values: &[f64],
    max_phase_time: f64,
    opts: &SearchOptions,
    integrator: stride::numerics::integrate::Integrator,
) -> Vec<(Gait, SeedSource)>
where
    R: Robot<NS, US, NF, UF>,
{
    if values == entry.param_defaults {
        return Vec::new();
    }
    let configure = passive_search_robot::<R, NS, US, NF, UF>(integrator, max_phase_time);
    let Some(base) = Hybrid::<R, NS, US, NF, UF>::from_values(entry.param_defaults) else {
        return Vec::new();
    };
    let base = configure(base);
    let Ok(g) = PoincareMap::new(&base).default_gait(opts) else {
        return Vec::new();
    };
    stride::gaits::atlas::continue_in_parameter(&g, entry.param_defaults, values, configure, opts)
        .map(|g| vec![(g, SeedSource::ParameterContinuation)])
        .unwrap_or_default()
}
