//! `stride regions`: the regions of the three stance controllers (the finite-time law, the
//! constrained QP controller, the LQR) on each foot, whole or one shard of the sweep, as a
//! table or JSON (which `stride merge` prints too), with a progress bar on stderr.

use stride::experiments::controlled::Methods;
use stride::experiments::regions::{
    Controller, Regions, RegionsExperiments, RegionsSearch, REGIONS_STAGES,
};
use stride::experiments::shard::PointRecord;
use stride::model::registry::ModelEntry;

use crate::options::{JsonArg, ModelArg, ParamArgs};
use crate::robot::robot_handle;
use crate::shards::ShardArgs;

/// `stride regions`.
#[derive(clap::Args)]
pub struct RegionsArgs {
    /// Deviation sizes, in % of |x*| (comma separated).
    #[arg(long, value_delimiter = ',', default_value = "1,2,3,4,5,6")]
    sizes: Vec<f64>,
    /// Random directions per size.
    #[arg(long, default_value_t = 100)]
    directions: usize,
    /// Their seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Foot lengths, m (comma separated).
    #[arg(long, value_delimiter = ',', default_value = "0.25,0.30")]
    feet: Vec<f64>,
    /// Steps per run.
    #[arg(long, default_value_t = stride::experiments::regions::DEFAULT_STEPS)]
    steps: usize,
    /// The constrained controller's normal-force margin, a fraction of the weight.
    #[arg(long, default_value_t = stride::control::constrained::DEFAULT_MIN_NORMAL_FRACTION)]
    min_normal: f64,
    /// The constrained controller's QP solver: the dense active-set method, or Clarabel's
    /// interior-point method (for checking; about 15 times slower per sample).
    #[arg(long, value_enum, default_value_t = QpArg::ActiveSet)]
    qp: QpArg,
    #[command(flatten)]
    robot: ModelArg,
    #[command(flatten)]
    overrides: ParamArgs,
    #[command(flatten)]
    output: JsonArg,
    #[command(flatten)]
    shard: ShardArgs,
    /// Run the three controllers about this active gait (the JSON of `stride optimize
    /// --json`, with passive flight) instead of the model's default passive gait.
    #[arg(long, value_name = "FILE")]
    active_gait: Option<std::path::PathBuf>,
}

/// `--qp`: the choices of [`stride::control::constrained::QpSolver`].
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum QpArg {
    /// The dense dual active-set method (`stride::numerics::qp`).
    ActiveSet,
    /// Clarabel's interior-point method.
    Clarabel,
}

/// Most starts one command runs (sizes × directions).
const MAX_POINTS: usize = 100_000;

impl RegionsArgs {
    /// What the flags ask to measure.
    fn search(&self) -> RegionsSearch {
        let mut search = RegionsSearch::new(
            self.sizes.iter().map(|p| p / 100.0).collect(),
            self.feet.clone(),
        );
        search.directions = self.directions;
        search.seed = self.seed;
        search.steps = self.steps;
        search.min_normal_fraction = self.min_normal;
        search.qp_solver = match self.qp {
            QpArg::ActiveSet => stride::control::constrained::QpSolver::ActiveSet,
            QpArg::Clarabel => stride::control::constrained::QpSolver::Clarabel,
        };
        search
    }
}

/// What every shard of one regions sweep must agree on (and `stride merge` needs).
fn sweep_settings(
    entry: &'static ModelEntry,
    values: &[f64],
    search: &RegionsSearch,
    lqr_spectral_radius: Option<f64>,
    active: Option<&stride::active::optimize::Start>,
) -> serde_json::Value {
    let mut v = serde_json::json!({
        "model": entry.name,
        "params": values,
        "search": search,
    });
    // the active gait the controllers ran about (no key about the passive gait)
    if let Some(a) = active {
        v["active_gait"] = serde_json::json!(a);
    }
    // no key (not null) where the robot's LQR could not be designed
    if let Some(radius) = lqr_spectral_radius {
        v["lqr_spectral_radius"] = radius.into();
    }
    v
}

/// The merged sweep as `stride regions` prints it (without the final newline) (`settings` as [`sweep_settings`] wrote).
pub fn merged(
    settings: &serde_json::Value,
    points: &[stride::experiments::regions::Point],
    as_json: bool,
) -> Result<String, String> {
    let search: RegionsSearch = serde_json::from_value(settings["search"].clone())
        .map_err(|e| format!("the records' settings are not a regions search's: {e}"))?;
    // absent where the robot's LQR could not be designed
    let radius = settings["lqr_spectral_radius"].as_f64();
    if points.len() != search.points().len() {
        return Err(format!(
            "the files hold {} starts, the search has {}: the files come from another version of stride",
            points.len(),
            search.points().len()
        ));
    }
    let r = stride::experiments::regions::finish(&search, points, radius);
    render(&r, settings["model"].clone(), as_json)
}

fn render(r: &Regions, model: serde_json::Value, as_json: bool) -> Result<String, String> {
    if as_json {
        let mut v = serde_json::to_value(r).map_err(|e| e.to_string())?;
        v["model"] = model;
        Ok(serde_json::to_string_pretty(&v).unwrap())
    } else {
        Ok(table(r).trim_end().to_string())
    }
}

/// Runs `stride regions`.
pub fn run(args: &RegionsArgs, methods: Methods) -> Result<(), String> {
    let (values, robot) = robot_handle(&args.robot.model, &args.overrides.params)?;
    let search = &args.search();
    search.validate().map_err(|e| e.to_string())?;
    let points = search.sizes.len() * search.directions;
    if points > MAX_POINTS {
        return Err(format!(
            "{points} starts (sizes × directions) is more than {MAX_POINTS}"
        ));
    }
    let entry = robot.entry();
    let active = match &args.active_gait {
        Some(file) => Some(crate::gait_file::active_gait_file(file, &args.robot.model)?),
        None => None,
    };
    let setup = robot
        .controlled()
        .regions_setup(&values, methods, active.as_ref())
        .map_err(|e| match &args.active_gait {
            Some(file) => format!("--active-gait {}: {e}", file.display()),
            None => e.to_string(),
        })?;
    let bar = indicatif::ProgressBar::new(points as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} starts, {elapsed} elapsed, {eta} left",
        )
        .unwrap(),
    );
    if let Some(path) = &args.shard.jsonl {
        if !args.shard.previous.is_empty() {
            return Err("a regions sweep has one stage: --previous has nothing to add".into());
        }
        let settings = sweep_settings(
            entry,
            &values,
            search,
            setup.lqr_spectral_radius(),
            active.as_ref(),
        );
        let shard = args.shard.shard();
        let all = search.points();
        let owned: Vec<usize> = (0..all.len()).filter(|i| shard.owns(*i)).collect();
        bar.set_length(owned.len() as u64);
        let records = shard_records(setup.as_ref(), search, settings, &owned, shard, &|| {
            bar.inc(1)
        });
        bar.finish_and_clear();
        crate::shards::write_records(path, &records)?;
        out!(
            "{}",
            crate::shards::summary(
                "regions",
                shard,
                &[(REGIONS_STAGES[0], owned.len(), all.len())],
                path,
                &REGIONS_STAGES
            )
        );
        return Ok(());
    }
    let r = setup.regions(search, &|_| bar.inc(1));
    bar.finish_and_clear();
    out!(
        "{}",
        render(&r, serde_json::json!(entry.name), args.output.json)?
    );
    Ok(())
}

/// The records of the starts `owned` of this shard (run in parallel; `done` after each).
fn shard_records(
    setup: &dyn RegionsExperiments,
    search: &RegionsSearch,
    settings: serde_json::Value,
    owned: &[usize],
    shard: stride::experiments::shard::Shard,
    done: &(dyn Fn() + Sync),
) -> Vec<PointRecord> {
    use rayon::prelude::*;
    let all = search.points();
    owned
        .par_iter()
        .map(|&k| {
            let (i, j) = all[k];
            let t0 = std::time::Instant::now();
            let p = setup.point(search, i, j);
            done();
            PointRecord {
                sweep: "regions".into(),
                settings: settings.clone(),
                stage: REGIONS_STAGES[0].into(),
                total: all.len(),
                index: k,
                shard,
                seconds: t0.elapsed().as_secs_f64(),
                value: serde_json::to_value(&p).expect("a start serializes"),
            }
        })
        .collect()
}

/// The human table: one line per controller and foot, the recovered percentage per size.
pub fn table(r: &Regions) -> String {
    let s = &r.search;
    let mut out = format!(
        "recovered runs (% of {} seeded random directions, seed {}; after {} steps within {} % of |x*| of the gait, no failure, ZMP on the foot, contact kept)\n",
        s.directions,
        s.seed,
        s.steps,
        s.tolerance * 100.0
    );
    out += &format!("{:<26} {:>6}", "controller", "foot");
    for p in &s.sizes {
        out += &format!(" {:>7}", format!("{:.3}%", p * 100.0));
    }
    out += "\n";
    for c in Controller::ALL {
        for &foot in &s.feet {
            out += &format!("{:<26} {:>5.2}m", c.label(), foot);
            for row in r
                .rows
                .iter()
                .filter(|row| row.controller == c && row.foot == foot)
            {
                out += &format!(" {:>7.1}", row.fraction * 100.0);
            }
            out += "\n";
        }
    }
    for (f, &foot) in s.feet.iter().enumerate() {
        let b = &r.binding[f];
        let Some(v) = &r.between_samples[f] else {
            out += &format!("constrained, {foot:.2} m foot: no stance of its runs was sampled\n");
            continue;
        };
        out += &format!(
            "constrained, {foot:.2} m foot: of {} samples the ZMP bound at {}, N's margin at {}, friction at {}, a limit at {}; worst between samples: ZMP moment {:+.3} N m, N {:+.3} N below the margin, friction {:+.3} N\n",
            b.samples, b.zmp, b.normal, b.friction, b.limit, v.zmp_moment, v.normal, v.friction
        );
    }
    for row in r.rows.iter().filter(|row| !row.reasons.is_empty()) {
        let why: Vec<String> = row
            .reasons
            .iter()
            .map(|(k, n)| format!("{k} {n}"))
            .collect();
        out += &format!(
            "  {} {:.2} m at {:.3} %: {}{}\n",
            row.controller.label(),
            row.foot,
            row.size * 100.0,
            why.join(", "),
            row.median_final_error.map_or(String::new(), |m| format!(
                " (median last error {:.3} % of |x*|)",
                m * 100.0
            ))
        );
    }
    out
}
