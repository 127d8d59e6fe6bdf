//! `stride reproduce`: everything the paper reports (figures, animations, report.md,
//! results.json) into one folder; or, with `--only`, one figure or the report redrawn from
//! the results already there.

use stride::experiments::controlled::Methods;
use stride::model::registry::ModelEntry;
use stride::model::robot::Robot;

use crate::options::ModelArg;
use crate::robot::{on_robot, RobotCommand};

/// `stride reproduce`.
#[derive(clap::Args)]
pub struct ReproduceArgs {
    /// Output folder.
    #[arg(long, default_value = "results")]
    out: std::path::PathBuf,
    /// Coarser gain search and fewer steps (under 15 s).
    #[arg(long)]
    quick: bool,
    #[command(flatten)]
    robot: ModelArg,
    /// Redraw one figure (its file stem, or a prefix of one such as `fig15`) or `report`
    /// from the results.json and traces.json already in --out, without running anything.
    #[arg(long, value_name = "FIG", conflicts_with = "quick")]
    only: Option<String>,
    /// Random deviation directions per size in the regions section (1 to 1000; default 10,
    /// 6 with --quick; 100 takes about 16–22 minutes on 2 cores).
    #[arg(long, value_parser = clap::builder::TypedValueParser::map(clap::value_parser!(u16).range(1..=1000), usize::from))]
    regions_directions: Option<usize>,
    /// Run the finite-time controller's cases and threshold a second time on this active
    /// gait (a file of `stride optimize --json` with a passive flight), beside the passive
    /// gait's, in results.json (`active`) and report.md.
    #[arg(long, value_name = "FILE", conflicts_with = "only")]
    active_gait: Option<std::path::PathBuf>,
}

/// Runs `stride reproduce`.
pub fn run(args: &ReproduceArgs, methods: Methods) -> Result<(), String> {
    match &args.only {
        Some(name) => redraw(&args.out, name),
        None => on_robot(&args.robot.model, args, methods),
    }
}

impl RobotCommand for ReproduceArgs {
    fn run_on<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
        &self,
        entry: &'static ModelEntry,
        methods: Methods,
    ) -> Result<(), String>
    where
        R: Robot<NS, US, NF, UF>,
    {
        let active = match &self.active_gait {
            Some(file) => Some(crate::gait_file::active_gait_file(file, &self.robot.model)?),
            None => None,
        };
        let s = stride::paper::reproduce::reproduce::<R, NS, US, NF, UF>(
            entry,
            &self.out,
            self.quick,
            self.regions_directions,
            methods,
            active.as_ref(),
        )
        .map_err(|e| e.to_string())?;
        out!(
            "wrote {} files to {} in {:.1} s",
            s.files.len(),
            s.out_dir.display(),
            s.seconds
        );
        Ok(())
    }
}

/// `stride reproduce --only FIG`: one figure or the report again, from the saved results.
fn redraw(out: &std::path::Path, name: &str) -> Result<(), String> {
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
