//! The `stride` command line: verbs over the generated models, one file per command.
//!
//! This file holds the verbs (`Command`), their dispatch and the exit status (2 for any
//! error, with its message on stderr); each command's flags and run are in its own module,
//! the option groups several share in `options`. Human tables by default, `--json` for
//! machines.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// `println!` that ignores a closed pipe (`stride gaits | head` must not panic) and records
/// any other failure to write (a full disk): the command then exits non-zero.
macro_rules! out {
    ($($arg:tt)*) => {{
        $crate::write_stdout(&format!($($arg)*));
    }};
}

mod design;
mod dynamics;
mod equations;
mod ftc;
mod gait;
mod gait_file;
mod gaits;
mod lqr;
mod lqr_region;
mod merge;
mod models;
mod optimize;
mod options;
mod regions;
mod reproduce;
mod robot;
mod shards;
mod simulate;
mod text;
mod threshold;
mod tune;

/// The first failure to write standard output, other than a closed pipe.
static STDOUT_ERROR: std::sync::OnceLock<String> = std::sync::OnceLock::new();

/// Writes one line to standard output (see [`out!`]).
fn write_stdout(line: &str) {
    use std::io::Write as _;
    let mut o = std::io::stdout().lock();
    if let Err(e) = writeln!(o, "{line}").and_then(|()| o.flush()) {
        if e.kind() != std::io::ErrorKind::BrokenPipe {
            let _ = STDOUT_ERROR.set(e.to_string());
        }
    }
}

#[derive(Parser)]
#[command(
    name = "stride",
    version,
    about = "Closed-form dynamics, simulation and control of running bipeds"
)]
struct Cli {
    #[command(flatten)]
    methods: options::MethodArgs,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// M, h, G, B and energies of a phase at a state; or an event's map (e.g. --phase touchdown).
    #[command(allow_negative_numbers = true)]
    Dynamics(dynamics::DynamicsArgs),
    /// The symbolic M, h, G and B of a phase.
    #[command(allow_negative_numbers = true)]
    Equations(equations::EquationsArgs),
    /// The optimal active gait at a forward speed, followed from a passive gait: least effort
    /// under contact, friction, ZMP, leg and actuator limits.
    #[command(allow_negative_numbers = true)]
    Optimize(optimize::OptimizeArgs),
    /// A passive periodic gait at a forward speed (default: the model's default gait).
    #[command(allow_negative_numbers = true)]
    Gait(gait::GaitArgs),
    /// Map the family of passive gaits (by default wherever it lies, to both its ends).
    #[command(allow_negative_numbers = true)]
    Gaits(gaits::GaitsArgs),
    /// Run passive steps from the gait's fixed point, optionally deviated (exit status 2
    /// when the robot fails before the last step).
    #[command(allow_negative_numbers = true)]
    Simulate(simulate::SimulateArgs),
    /// The finite-time stance controller from a deviated start (paper section 4.1).
    #[command(allow_negative_numbers = true)]
    Ftc(ftc::FtcArgs),
    /// The largest deviation the controller handles within a foot (paper section 4.3).
    #[command(allow_negative_numbers = true)]
    Threshold(threshold::ThresholdArgs),
    /// The paper's gain search: 3⁶ grids, coarse then fine, and one-gain curves (Fig. 2).
    #[command(allow_negative_numbers = true)]
    Tune(tune::TuneArgs),
    /// The event-based discrete LQR of Dadashzadeh et al. (paper section 4.2), point feet.
    #[command(allow_negative_numbers = true)]
    Lqr(lqr::LqrRunArgs),
    /// The largest deviation the LQR brings back within 20 steps, beside the finite-time controller's.
    ///
    /// Not shardable (no --shard): each region is one bisection, a sequence of trials each
    /// depending on the one before, and with --direction random every trial runs all the
    /// samples together (a deviation counts only if every sample comes back).
    #[command(allow_negative_numbers = true)]
    LqrRegion(lqr_region::LqrRegionArgs),
    /// The regions of the three stance controllers (finite-time law, constrained QP, LQR): the
    /// fraction of seeded random deviations each recovers with the ZMP on the foot and the
    /// contact kept (definition: `stride::experiments::regions`).
    #[command(allow_negative_numbers = true)]
    Regions(regions::RegionsArgs),
    /// Which values of one parameter give a passive gait at a target speed: the family is
    /// found and continued at each value of a grid (exit status 2 if none reaches the target).
    #[command(allow_negative_numbers = true)]
    Design(design::DesignArgs),
    /// Everything the paper reports: figures (SVG, PNG), animations, report.md, results.json.
    #[command(allow_negative_numbers = true)]
    Reproduce(reproduce::ReproduceArgs),
    /// Join the JSON Lines files of a sharded sweep (`tune` or `threshold` with --shard K/N
    /// --jsonl FILE) and print what the unsharded command prints; refuses files of different
    /// sweeps or settings, duplicate points and missing ones (naming their indices).
    #[command(allow_negative_numbers = true)]
    Merge(merge::MergeArgs),
    /// The generated models, their parameters, phases and events.
    #[command(allow_negative_numbers = true)]
    Models(models::ModelsArgs),
}

/// Runs the command; `Err` is the message for the user.
fn run(cli: &Cli) -> Result<(), String> {
    let methods = cli.methods.methods();
    match &cli.command {
        Command::Dynamics(args) => dynamics::run(args),
        Command::Equations(args) => equations::run(args),
        Command::Optimize(args) => optimize::run(&args),
        Command::Gait(args) => gait::run(args, methods),
        Command::Gaits(args) => gaits::run(args, methods),
        Command::Simulate(args) => simulate::run(args, methods),
        Command::Ftc(args) => ftc::run(args, methods),
        Command::Threshold(args) => threshold::run(args, methods),
        Command::Tune(args) => tune::run(args, methods),
        Command::Lqr(args) => lqr::run(args, methods),
        Command::LqrRegion(args) => lqr_region::run(args, methods),
        Command::Regions(args) => regions::run(args, methods),
        Command::Design(args) => design::run(args, methods),
        Command::Reproduce(args) => reproduce::run(args, methods),
        Command::Merge(args) => merge::run(args),
        Command::Models(args) => {
            models::run(args);
            Ok(())
        }
    }
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // help and version go to standard output: a failed write is an error too
            let printed = e.print();
            if !e.use_stderr() {
                if let Err(w) = printed.and_then(|()| {
                    use std::io::Write as _;
                    std::io::stdout().flush()
                }) {
                    if w.kind() != std::io::ErrorKind::BrokenPipe {
                        eprintln!("error: cannot write to standard output: {w}");
                        return ExitCode::from(2);
                    }
                }
                return ExitCode::SUCCESS;
            }
            return ExitCode::from(2);
        }
    };
    let result = run(&cli);
    let result = result.and_then(|()| match STDOUT_ERROR.get() {
        Some(e) => Err(format!("cannot write to standard output: {e}")),
        None => Ok(()),
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}
