//! `stride design`: which values of one or two parameters give a passive gait at a target
//! speed (the family found and continued at each value of a grid), whole or one shard of the
//! grid; its table, JSON, `design.csv` and map figure; exit status 2 if no value reaches the
//! target.

use serde_json::json;
use stride::experiments::controlled::Methods;
use stride::experiments::design::{DesignOptions, DesignPoint, DesignReport};
use stride::model::registry::ModelEntry;
use stride::model::robot::Robot;

use crate::options::{parse_assignment, JsonArg, ModelArg};
use crate::robot::{on_robot, RobotCommand};
use crate::shards::ShardArgs;
use crate::text::readable;

/// `stride design`.
#[derive(clap::Args)]
pub struct DesignArgs {
    /// Target speed, m/s.
    #[arg(long)]
    speed: f64,
    /// A free parameter (one or two; repeat the flag for two).
    #[arg(long, required = true)]
    free: Vec<String>,
    /// The range of each free parameter, `NAME=LOW..HIGH` (repeatable).
    #[arg(long = "range", value_parser = parse_named_range, allow_hyphen_values = true)]
    ranges: Vec<(String, (f64, f64))>,
    /// Grid points per free parameter (at most 64 in all; log-spaced over wide positive ranges).
    #[arg(long, default_value_t = 8)]
    points: usize,
    /// Largest speed step of the family continuation, m/s.
    #[arg(long, default_value_t = 0.25)]
    step: f64,
    /// Seeds per seed set (short flights, long flights up to 8 m/s sink) of the search for
    /// other branches right at the target speed, at values whose family misses it (0: none).
    #[arg(long, default_value_t = stride::experiments::design::BRANCH_TRIES, value_parser = clap::builder::TypedValueParser::map(clap::value_parser!(u16).range(0..=64), usize::from))]
    branch_tries: usize,
    /// Do not run the one search of `stride gaits` (the family along its curve, the
    /// families that branch off it, the symmetric seeds' families) at values whose family
    /// misses the target (it costs 1 to 20 s per such value).
    #[arg(long)]
    no_branch_points: bool,
    #[command(flatten)]
    robot: ModelArg,
    /// Override another parameter: name=value (repeatable).
    #[arg(long = "param", value_parser = parse_assignment)]
    params: Vec<(String, f64)>,
    /// Also write design.csv and the map figure (design_map.svg, .png) into this folder.
    #[arg(long)]
    out: Option<std::path::PathBuf>,
    #[command(flatten)]
    output: JsonArg,
    #[command(flatten)]
    shard: ShardArgs,
}

/// Runs `stride design`.
pub fn run(args: &DesignArgs, methods: Methods) -> Result<(), String> {
    let model = &args.robot.model;
    let opts = DesignOptions {
        target_speed: args.speed,
        free: design_free(model, &args.free, &args.ranges)?,
        points: args.points,
        params: args.params.clone(),
        step: args.step,
        branch_tries: args.branch_tries,
        follow_branches: !args.no_branch_points,
        methods,
    };
    on_robot(model, &Design { args, opts }, methods)
}

/// `stride design` with its query checked.
struct Design<'a> {
    args: &'a DesignArgs,
    opts: DesignOptions,
}

/// `stride design`'s output (the table or `--json`), from its report.
pub fn render_design(report: &DesignReport, as_json: bool) -> String {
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
fn design_verdict(report: &DesignReport) -> Result<(), String> {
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
fn write_design(dir: &std::path::Path, r: &DesignReport) -> Result<(), String> {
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

/// `stride design`'s free parameters with their ranges: each a parameter of the model, named
/// once, with one `--range`; a `--range` of a parameter that is not free is refused too.
fn design_free(
    model: &str,
    free: &[String],
    ranges: &[(String, (f64, f64))],
) -> Result<Vec<(String, (f64, f64))>, String> {
    if let Some(entry) = stride::catalog::find_model(model) {
        for n in free.iter().chain(ranges.iter().map(|(n, _)| n)) {
            if !entry.param_names.contains(&n.as_str()) {
                return Err(format!(
                    "unknown parameter `{n}` of {model}; it has: {}",
                    entry.param_names.join(", ")
                ));
            }
        }
    }
    for (i, n) in free.iter().enumerate() {
        if free[..i].contains(n) {
            return Err(format!(
                "--free {n} is given twice: name each free parameter once"
            ));
        }
    }
    for (n, _) in ranges {
        if !free.contains(n) {
            return Err(format!(
                "--range {n}=… names a parameter that is not --free"
            ));
        }
        if ranges.iter().filter(|(m, _)| m == n).count() > 1 {
            return Err(format!("--range {n}=… is given twice"));
        }
    }
    free.iter()
        .map(|n| {
            ranges
                .iter()
                .find(|(m, _)| m == n)
                .map(|(_, r)| (n.clone(), *r))
                .ok_or_else(|| format!("--free {n} needs --range {n}=LOW..HIGH"))
        })
        .collect()
}

/// `--range NAME=LOW..HIGH`.
fn parse_named_range(s: &str) -> Result<(String, (f64, f64)), String> {
    let (name, range) = s
        .split_once('=')
        .ok_or_else(|| format!("expected NAME=LOW..HIGH, got `{s}`"))?;
    Ok((name.trim().to_string(), parse_range(range)?))
}

/// `LOW..HIGH`: two finite numbers.
fn parse_range(s: &str) -> Result<(f64, f64), String> {
    let (a, b) = s
        .split_once("..")
        .ok_or_else(|| format!("expected LOW..HIGH, got `{s}`"))?;
    let num = |t: &str| -> Result<f64, String> {
        let v: f64 = t
            .trim()
            .parse()
            .map_err(|_| format!("`{t}` is not a number"))?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(format!("`{t}` is not finite"))
        }
    };
    Ok((num(a)?, num(b)?))
}

impl RobotCommand for Design<'_> {
    fn run_on<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
        &self,
        entry: &'static ModelEntry,
        _methods: Methods,
    ) -> Result<(), String>
    where
        R: Robot<NS, US, NF, UF>,
    {
        let opts = &self.opts;
        // both ends of every range are values a run may take, checked before anything is said
        for (n, (a, b)) in &opts.free {
            for end in [a, b] {
                entry
                    .params_with(&[(n.clone(), *end)])
                    .map_err(|e| format!("--range {n}: {e}"))?;
            }
        }
        let ranges: Vec<String> = opts
            .free
            .iter()
            .map(|(n, (a, b))| format!("{n} in {}..{}", readable(*a), readable(*b)))
            .collect();
        let n = opts.points.pow(opts.free.len() as u32);
        eprintln!(
            "searching {n} points ({}) for a passive gait at {} m/s ...",
            ranges.join(", "),
            opts.target_speed
        );
        let progress = point_progress(opts, n);
        if let Some(path) = &self.args.shard.jsonl {
            return self.run_shard::<R, NS, US, NF, UF>(entry, path, &progress);
        }
        if let Some(dir) = &self.args.out {
            // before the work: a folder that cannot be made is refused at once
            std::fs::create_dir_all(dir)
                .map_err(|e| format!("--out: cannot create {}: {e}", dir.display()))?;
        }
        let report =
            stride::experiments::design::design::<R, NS, US, NF, UF>(entry, opts, &progress)
                .map_err(|e| e.to_string())?;
        if let Some(dir) = &self.args.out {
            write_design(dir, &report)?;
        }
        out!("{}", render_design(&report, self.args.output.json));
        design_verdict(&report)
    }
}

impl Design<'_> {
    /// `--jsonl FILE`: this shard's grid points as records.
    fn run_shard<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
        &self,
        entry: &'static ModelEntry,
        path: &std::path::Path,
        progress: &(dyn Fn(&DesignPoint) + Sync),
    ) -> Result<(), String>
    where
        R: Robot<NS, US, NF, UF>,
    {
        if !self.args.shard.previous.is_empty() {
            return Err("a design sweep has one stage: --previous has nothing to add".into());
        }
        let shard = self.args.shard.shard();
        let (total, points) = stride::experiments::design::design_points::<R, NS, US, NF, UF>(
            entry, &self.opts, shard, progress,
        )
        .map_err(|e| e.to_string())?;
        let settings = json!({"model": entry.name, "options": &self.opts});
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
        Ok(())
    }
}

/// The progress line on stderr after each of the `n` grid points: its values and what was
/// found there.
fn point_progress(opts: &DesignOptions, n: usize) -> impl Fn(&DesignPoint) + Sync + '_ {
    let done = std::sync::atomic::AtomicUsize::new(0);
    move |p: &DesignPoint| {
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
        let at: Vec<String> = opts
            .free
            .iter()
            .zip(&p.values)
            .map(|((name, _), x)| format!("{name} = {x:.6}"))
            .collect();
        eprintln!("  [{k}/{n}] {}: {what}", at.join(", "));
    }
}
