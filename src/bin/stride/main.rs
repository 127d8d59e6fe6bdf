//! The `stride` command line: verbs over the generated models.
//!
//! `stride dynamics` prints M, h, G, B and the energies at a state (or the
//! touchdown map), `stride equations` prints them in LaTeX, `stride models`
//! lists the models and their parameters. Human tables by default, `--json`
//! for machines.

use clap::{Parser, Subcommand};
use serde_json::json;
use std::process::ExitCode;
use stride::catalog::find_model;
use stride::model::registry::ModelEntry;

/// `println!` that ignores a closed pipe (`stride gaits | head` must not panic) and records
/// any other failure to write (a full disk): the command then exits non-zero.
macro_rules! out {
    ($($arg:tt)*) => {{
        $crate::write_stdout(&format!($($arg)*));
    }};
}

mod commands;
mod experiments_output;
mod merge;
mod optimize;
mod regions_output;
mod shards;
mod text;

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

/// Refuses a result holding a number that is not finite (JSON would write it as null).
fn finite_or_err(v: &serde_json::Value, what: &str) -> Result<(), String> {
    fn has_null(v: &serde_json::Value) -> bool {
        match v {
            serde_json::Value::Null => true,
            serde_json::Value::Array(a) => a.iter().any(has_null),
            serde_json::Value::Object(o) => o.values().any(has_null),
            _ => false,
        }
    }
    if has_null(v) {
        return Err(format!("{what} is not finite at this input (an overflow or a singular matrix): check the state and the parameters"));
    }
    Ok(())
}

#[derive(Parser)]
#[command(
    name = "stride",
    version,
    about = "Closed-form dynamics, simulation and control of running bipeds"
)]
struct Cli {
    /// Integration method of every simulation: dp5 (Dormand–Prince 5(4)), dop853 (Hairer's
    /// 8(5,3)), rodas4 or rodas5p (Rosenbrock methods for stiff problems) or auto (DOP853 for
    /// passive phases, about twice as fast there at equal accuracy in `cargo bench --bench
    /// integrate`; Rodas5P for stances under feedback, whose closed loop is stiff: about 1.8
    /// times faster than DP5(4) there in `cargo bench --bench ftc`).
    #[arg(long, global = true, value_enum, default_value_t = IntegratorArg::Auto)]
    integrator: IntegratorArg,
    /// How ∂P/∂x (gait searches, multipliers, continuation) and the LQR's A and B are
    /// computed: from one recorded step's variational equations, or by central differences of
    /// whole steps (2n more steps; for checking).
    #[arg(long, global = true, value_enum, default_value_t = JacobianArg::Variational)]
    jacobian: JacobianArg,
    #[command(subcommand)]
    command: Command,
}

/// `--integrator`: the choices of [`stride::numerics::integrate::Integrator`].
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum IntegratorArg {
    /// Dormand–Prince 5(4) everywhere.
    Dp5,
    /// DOP853 everywhere.
    Dop853,
    /// Rodas4 (Rosenbrock, order 4, for stiff problems) everywhere.
    Rodas4,
    /// Rodas5P (Rosenbrock, order 5, for stiff problems) everywhere.
    Rodas5p,
    /// DOP853 for passive phases, Rodas5P for stances under feedback.
    Auto,
}

impl From<IntegratorArg> for stride::numerics::integrate::Integrator {
    fn from(a: IntegratorArg) -> Self {
        match a {
            IntegratorArg::Dp5 => stride::numerics::integrate::Integrator::Dp5,
            IntegratorArg::Dop853 => stride::numerics::integrate::Integrator::Dop853,
            IntegratorArg::Rodas4 => stride::numerics::integrate::Integrator::Rodas4,
            IntegratorArg::Rodas5p => stride::numerics::integrate::Integrator::Rodas5p,
            IntegratorArg::Auto => stride::numerics::integrate::Integrator::Auto,
        }
    }
}

/// `--qp`: the choices of [`stride::control::constrained::QpSolver`].
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum QpArg {
    /// The dense dual active-set method (`stride::numerics::qp`).
    ActiveSet,
    /// Clarabel's interior-point method.
    Clarabel,
}

/// `--jacobian`: the choices of [`stride::gaits::poincare::JacobianMethod`].
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum JacobianArg {
    /// The step's variational equations with the saltation at its events.
    Variational,
    /// Central differences of whole steps.
    CentralDifferences,
}

impl From<JacobianArg> for stride::gaits::poincare::JacobianMethod {
    fn from(a: JacobianArg) -> Self {
        match a {
            JacobianArg::Variational => stride::gaits::poincare::JacobianMethod::Variational,
            JacobianArg::CentralDifferences => {
                stride::gaits::poincare::JacobianMethod::CentralDifferences
            }
        }
    }
}

/// The robot, its parameters, the gait and the deviation's direction: what every controlled
/// run starts from (the controller experiments and the LQR).
#[derive(clap::Args, Clone)]
struct RunArgs {
    /// Model name (a running robot in model/).
    #[arg(long, default_value = stride::models::DEFAULT_MODEL)]
    model: String,
    /// Direction of the deviation: scale (along x*), axis:i, or random.
    #[arg(long, default_value = "scale")]
    direction: String,
    /// Seed of --direction random.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Number of random directions.
    #[arg(long, default_value_t = 20)]
    samples: usize,
    /// Gait speed, m/s (default: the model's default gait).
    #[arg(long, allow_hyphen_values = true)]
    speed: Option<f64>,
    /// Override a parameter of robot and controller alike: name=value (repeatable).
    #[arg(long = "param", value_parser = parse_assignment)]
    params: Vec<(String, f64)>,
}

impl RunArgs {
    fn direction(&self) -> Result<stride::sim::deviation::Direction, String> {
        stride::sim::deviation::parse_direction(&self.direction, self.seed, self.samples)
            .map_err(|e| e.to_string())
    }
}

/// Controller, disturbance and analysis options shared by the controller experiments.
#[derive(clap::Args, Clone)]
struct CtrlArgs {
    #[command(flatten)]
    run: RunArgs,
    /// k11,k12,k13,k21,k22,k23 (default: the paper's eq. 26).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    gains: Vec<f64>,
    /// Diagonal of A (default 10,10,10).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    a_diag: Vec<f64>,
    /// γ of sig^γ, in (0, 1).
    #[arg(long, default_value_t = 0.5, allow_hyphen_values = true)]
    gamma: f64,
    /// T_cs as a fraction of the desired stance duration.
    #[arg(long, default_value_t = 0.3, allow_hyphen_values = true)]
    t_cs: f64,
    /// Reading of eq. (18): paper (p1 = q̃̇(0)) or zero-slope (p1 = 0).
    #[arg(long, default_value = "paper")]
    cubic: String,
    /// Override a parameter of the simulated robot only (model error): name=value.
    #[arg(long = "plant-param", value_parser = parse_assignment)]
    plant_params: Vec<(String, f64)>,
    /// Horizontal push on the hip: force,start,duration[,step] (N, s, s, stance number).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    push: Vec<f64>,
    /// Hip velocity kick at a touchdown: dv[,step] (m/s, stance number).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    kick: Vec<f64>,
    /// ZMP samples need N above this fraction of the weight.
    #[arg(long, default_value_t = 0.05)]
    zmp_min_normal: f64,
    /// Foot length, m (default: the model's foot_length; 0.30 for threshold); ZMP outside it is a failure.
    #[arg(long)]
    foot: Option<f64>,
    /// Let `ftc` runs go on when the contact is lost (N below −1 % of the weight); the
    /// output echoes it.
    #[arg(long)]
    ignore_contact: bool,
}

impl CtrlArgs {
    fn options(
        &self,
        deviation: f64,
        steps: usize,
        methods: stride::experiments::controlled::Methods,
    ) -> Result<stride::experiments::controlled::FtcOptions, String> {
        Ok(stride::experiments::controlled::FtcOptions {
            deviation,
            direction: self.run.direction()?,
            steps,
            gains: self.gains.clone(),
            a_diag: self.a_diag.clone(),
            gamma: self.gamma,
            t_cs: self.t_cs,
            cubic: self
                .cubic
                .parse::<stride::control::ftc::Cubic>()
                .map_err(|e| e.to_string())?,
            speed: self.run.speed,
            params: self.run.params.clone(),
            plant_params: self.plant_params.clone(),
            push: self.push.clone(),
            kick: self.kick.clone(),
            zmp_min_normal: self.zmp_min_normal,
            foot: self.foot,
            zmp_samples: None,
            ignore_contact: self.ignore_contact,
            methods,
        })
    }
}

/// Options of the LQR commands.
#[derive(clap::Args, Clone)]
struct LqrArgs {
    #[command(flatten)]
    run: RunArgs,
    /// Diagonal of Q, one per section component (default 1 each).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    q: Vec<f64>,
    /// Diagonal of R, one per parameter (default 1e-4 each).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    r: Vec<f64>,
    /// Constant intervals per stance (1: constant over the stance).
    #[arg(long, default_value_t = 1)]
    intervals: usize,
    /// Largest |u| of every torque parameter, N m.
    #[arg(long, alias = "max-hip-torque", allow_hyphen_values = true)]
    max_torque: Option<f64>,
    /// Largest |u| of every force parameter, N.
    #[arg(long, alias = "max-leg-force", allow_hyphen_values = true)]
    max_force: Option<f64>,
    /// Run without the contact check: the ground may pull on the point foot (echoed in the
    /// output's settings as contact_check: false).
    #[arg(long)]
    ignore_contact: bool,
}

impl LqrArgs {
    fn options(
        &self,
        methods: stride::experiments::controlled::Methods,
    ) -> Result<commands::LqrOptions, String> {
        Ok(commands::LqrOptions {
            methods,
            direction: self.run.direction()?,
            speed: self.run.speed,
            params: self.run.params.clone(),
            q: self.q.clone(),
            r: self.r.clone(),
            intervals: self.intervals,
            max_torque: self.max_torque,
            max_force: self.max_force,
            ignore_contact: self.ignore_contact,
        })
    }
}

/// `stride simulate --start`.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
enum StartKind {
    /// The passive gait's fixed point.
    Gait,
    /// The model file's touchdown pose.
    Pose,
}

#[derive(Subcommand)]
enum Command {
    /// M, h, G, B and energies of a phase at a state; or an event's map (e.g. --phase touchdown).
    #[command(allow_negative_numbers = true)]
    Dynamics {
        /// Phase (stance, flight) or event (touchdown, takeoff).
        #[arg(long, default_value = "stance")]
        phase: String,
        /// Coordinates, comma separated (e.g. 1.2,0.6,0.78).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        q: Vec<f64>,
        /// Velocities, comma separated.
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        qd: Vec<f64>,
        /// Model name (a file stem in model/).
        #[arg(long, default_value = stride::models::DEFAULT_MODEL)]
        model: String,
        /// Override a parameter: name=value (repeatable).
        #[arg(long = "param", value_parser = parse_assignment)]
        params: Vec<(String, f64)>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// The symbolic M, h, G and B of a phase.
    #[command(allow_negative_numbers = true)]
    Equations {
        /// Phase (M, h, G, B) or event (guard, q⁺ and the velocity map) name.
        #[arg(long, default_value = "stance")]
        phase: String,
        /// Model name.
        #[arg(long, default_value = stride::models::DEFAULT_MODEL)]
        model: String,
        /// LaTeX on standard output (the default).
        #[arg(long, conflicts_with = "json")]
        latex: bool,
        /// The LaTeX strings as JSON, with coordinates, inputs and conserved quantities.
        #[arg(long)]
        json: bool,
    },
    /// The optimal active gait at a forward speed, followed from a passive gait: least effort
    /// under contact, friction, ZMP, leg and actuator limits.
    Optimize(optimize::OptimizeArgs),
    /// A passive periodic gait at a forward speed (default: the model's default gait).
    #[command(allow_negative_numbers = true)]
    Gait {
        /// A gait file of `stride gait --json` (of another parameter set, say before an edit
        /// of the model file): that gait is followed through the change from its parameters
        /// to these, as one more seed.
        #[arg(long, value_name = "FILE")]
        follow: Option<std::path::PathBuf>,
        /// Longest stance and longest flight of a step, s (0.1 to 100): a step that runs
        /// longer fails, and a family whose phases reach it ends there.
        #[arg(long, default_value_t = stride::sim::hybrid::MAX_PHASE_TIME)]
        max_phase_time: f64,

        /// Forward speed, m/s (default: the model file's `[robot.gait] speed`, else the
        /// middle of the gait family found).
        #[arg(long, allow_hyphen_values = true)]
        speed: Option<f64>,
        /// Model name (a running robot in model/).
        #[arg(long, default_value = stride::models::DEFAULT_MODEL)]
        model: String,
        /// Override a parameter: name=value (repeatable).
        #[arg(long = "param", value_parser = parse_assignment)]
        params: Vec<(String, f64)>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Map the family of passive gaits (by default wherever it lies, to both its ends).
    #[command(allow_negative_numbers = true)]
    Gaits {
        /// A gait file of `stride gait --json` (of another parameter set, say before an edit
        /// of the model file): that gait is followed through the change from its parameters
        /// to these, as one more seed.
        #[arg(long, value_name = "FILE")]
        follow: Option<std::path::PathBuf>,
        /// Longest stance and longest flight of a step, s (0.1 to 100): a step that runs
        /// longer fails, and a family whose phases reach it ends there.
        #[arg(long, default_value_t = stride::sim::hybrid::MAX_PHASE_TIME)]
        max_phase_time: f64,

        /// Lowest speed to report, m/s (default: the family's slow end).
        #[arg(long, allow_hyphen_values = true)]
        from: Option<f64>,
        /// Highest speed to report, m/s (default: the family's fast end).
        #[arg(long, allow_hyphen_values = true)]
        to: Option<f64>,
        /// Largest continuation step, m/s (0.01 to 5).
        #[arg(long, default_value_t = 0.25, allow_hyphen_values = true)]
        step: f64,
        /// Model name (a running robot in model/).
        #[arg(long, default_value = stride::models::DEFAULT_MODEL)]
        model: String,
        /// Override a parameter: name=value (repeatable).
        #[arg(long = "param", value_parser = parse_assignment)]
        params: Vec<(String, f64)>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// Write the rows as CSV to this file.
        #[arg(long)]
        csv: Option<std::path::PathBuf>,
        /// Follow the family along its curve (pseudo-arclength continuation, steps of 0.1 in
        /// the section state) instead of in steps of the speed: passes folds in the speed and
        /// follows families of constant speed, such as hops in place, in energy.
        #[arg(long, conflicts_with_all = ["from", "to"])]
        arclength: bool,
    },
    /// Run passive steps from the gait's fixed point, optionally deviated (exit status 2
    /// when the robot fails before the last step).
    #[command(allow_negative_numbers = true)]
    Simulate {
        /// Number of steps (1 to 10000).
        #[arg(long, default_value_t = 10)]
        steps: usize,
        /// Gait speed, m/s (default: the default gait).
        #[arg(long, allow_hyphen_values = true)]
        speed: Option<f64>,
        /// Model name (a running robot in model/).
        #[arg(long, default_value = stride::models::DEFAULT_MODEL)]
        model: String,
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
        /// Override a parameter: name=value (repeatable).
        #[arg(long = "param", value_parser = parse_assignment)]
        params: Vec<(String, f64)>,
        /// Write the time series as CSV to this file.
        #[arg(long)]
        csv: Option<std::path::PathBuf>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// The finite-time stance controller from a deviated start (paper section 4.1).
    #[command(allow_negative_numbers = true)]
    Ftc {
        /// Initial deviation: 0.04 or 4%.
        #[arg(long, default_value = "4%", allow_hyphen_values = true, value_parser = stride::sim::deviation::parse_deviation)]
        deviation: f64,
        /// Steps to run.
        #[arg(long, default_value_t = 10)]
        steps: usize,
        #[command(flatten)]
        ctrl: CtrlArgs,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// Write the stance time series (errors, inputs, forces, ZMP) as CSV.
        #[arg(long)]
        csv: Option<std::path::PathBuf>,
    },
    /// The largest deviation the controller handles within a foot (paper section 4.3).
    #[command(allow_negative_numbers = true)]
    Threshold {
        /// Steps per run (the largest foot length over them counts).
        #[arg(long, default_value_t = 2)]
        steps: usize,
        /// Largest deviation of the sweep.
        #[arg(long, default_value = "10%", value_parser = stride::sim::deviation::parse_deviation)]
        max: f64,
        /// Sweep step.
        #[arg(long, default_value = "0.5%", value_parser = stride::sim::deviation::parse_deviation)]
        step: f64,
        /// Resolution of the bisection refinement (absolute).
        #[arg(long, default_value = "0.001%", value_parser = stride::sim::deviation::parse_deviation)]
        resolution: f64,
        #[command(flatten)]
        ctrl: CtrlArgs,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        shards: shards::ShardArgs,
    },
    /// The paper's gain search: 3⁶ grids, coarse then fine, and one-gain curves (Fig. 2).
    #[command(allow_negative_numbers = true)]
    Tune {
        /// Deviation the foot length is measured at.
        #[arg(long, default_value = "4%", value_parser = stride::sim::deviation::parse_deviation)]
        deviation: f64,
        /// Steps per run.
        #[arg(long, default_value_t = 2)]
        steps: usize,
        /// Coarse grid resolution.
        #[arg(long, default_value_t = 30.0)]
        coarse: f64,
        /// Fine grid resolution (and the curves' step).
        #[arg(long, default_value_t = 5.0)]
        fine: f64,
        /// Half width of the one-gain curves.
        #[arg(long, default_value_t = 60.0)]
        half_width: f64,
        /// Search with the exact model (the objective is then flat: see the output).
        #[arg(long)]
        exact: bool,
        #[command(flatten)]
        ctrl: CtrlArgs,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
        /// Write the one-gain curves as CSV.
        #[arg(long)]
        csv: Option<std::path::PathBuf>,
        #[command(flatten)]
        shards: shards::ShardArgs,
    },
    /// The event-based discrete LQR of Dadashzadeh et al. (paper section 4.2), point feet.
    #[command(allow_negative_numbers = true)]
    Lqr {
        /// Initial deviation: 0.004 or 0.4%.
        #[arg(long, default_value = "0.4%", allow_hyphen_values = true, value_parser = stride::sim::deviation::parse_deviation)]
        deviation: f64,
        /// Steps to run.
        #[arg(long, default_value_t = 20)]
        steps: usize,
        #[command(flatten)]
        lqr: LqrArgs,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// Write the time series (with leg 1's angle and rate: the phase diagram) as CSV.
        #[arg(long)]
        csv: Option<std::path::PathBuf>,
    },
    /// The largest deviation the LQR brings back within 20 steps, beside the finite-time controller's.
    ///
    /// Not shardable (no --shard): each region is one bisection, a sequence of trials each
    /// depending on the one before, and with --direction random every trial runs all the
    /// samples together (a deviation counts only if every sample comes back).
    #[command(allow_negative_numbers = true)]
    LqrRegion {
        #[command(flatten)]
        lqr: LqrArgs,
        /// Largest deviation tried.
        #[arg(long, default_value = "20%", value_parser = stride::sim::deviation::parse_deviation)]
        max: f64,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// The regions of the three stance controllers (finite-time law, constrained QP, LQR): the
    /// fraction of seeded random deviations each recovers with the ZMP on the foot and the
    /// contact kept (definition: `stride::experiments::regions`).
    #[command(allow_negative_numbers = true)]
    Regions {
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
        /// Model name (a running robot in model/).
        #[arg(long, default_value = stride::models::DEFAULT_MODEL)]
        model: String,
        /// Override a parameter: name=value (repeatable).
        #[arg(long = "param", value_parser = parse_assignment)]
        params: Vec<(String, f64)>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        shard: shards::ShardArgs,
    },
    /// Which values of one parameter give a passive gait at a target speed: the family is
    /// found and continued at each value of a grid (exit status 2 if none reaches the target).
    #[command(allow_negative_numbers = true)]
    Design {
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
        /// Model name (a running robot in model/).
        #[arg(long, default_value = stride::models::DEFAULT_MODEL)]
        model: String,
        /// Override another parameter: name=value (repeatable).
        #[arg(long = "param", value_parser = parse_assignment)]
        params: Vec<(String, f64)>,
        /// Also write design.csv and the map figure (design_map.svg, .png) into this folder.
        #[arg(long)]
        out: Option<std::path::PathBuf>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        shard: shards::ShardArgs,
    },
    /// Everything the paper reports: figures (SVG, PNG), animations, report.md, results.json.
    #[command(allow_negative_numbers = true)]
    Reproduce {
        /// Output folder.
        #[arg(long, default_value = "results")]
        out: std::path::PathBuf,
        /// Coarser gain search and fewer steps (under 15 s).
        #[arg(long)]
        quick: bool,
        /// Model name (a running robot in model/).
        #[arg(long, default_value = stride::models::DEFAULT_MODEL)]
        model: String,
        /// Redraw one figure (its file stem, or a prefix of one such as `fig15`) or `report`
        /// from the results.json and traces.json already in --out, without running anything.
        #[arg(long, value_name = "FIG", conflicts_with = "quick")]
        only: Option<String>,
        /// Random deviation directions per size in the regions section (1 to 1000; default 10,
        /// 6 with --quick; 100 takes about 16–22 minutes on 2 cores).
        #[arg(long, value_parser = clap::builder::TypedValueParser::map(clap::value_parser!(u16).range(1..=1000), usize::from))]
        regions_directions: Option<usize>,
    },
    /// Join the JSON Lines files of a sharded sweep (`tune` or `threshold` with --shard K/N
    /// --jsonl FILE) and print what the unsharded command prints; refuses files of different
    /// sweeps or settings, duplicate points and missing ones (naming their indices).
    #[command(allow_negative_numbers = true)]
    Merge {
        /// The shards' files (every shard of every stage).
        #[arg(required = true, num_args = 1..)]
        files: Vec<std::path::PathBuf>,
        /// Print JSON instead of a table (as the sweep's --json).
        #[arg(long)]
        json: bool,
        /// Write the gain search's one-gain curves as CSV (as `stride tune --csv`).
        #[arg(long)]
        csv: Option<std::path::PathBuf>,
    },
    /// The generated models, their parameters, phases and events.
    #[command(allow_negative_numbers = true)]
    Models {
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
}

/// `stride design`'s free parameters with their ranges: each a parameter of the model, named
/// once, with one `--range`; a `--range` of a parameter that is not free is refused too.
fn design_free(
    model: &str,
    free: &[String],
    ranges: &[(String, (f64, f64))],
) -> Result<Vec<(String, (f64, f64))>, String> {
    if let Some(entry) = find_model(model) {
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

fn parse_named_range(s: &str) -> Result<(String, (f64, f64)), String> {
    let (name, range) = s
        .split_once('=')
        .ok_or_else(|| format!("expected NAME=LOW..HIGH, got `{s}`"))?;
    Ok((name.trim().to_string(), parse_range(range)?))
}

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

fn parse_assignment(s: &str) -> Result<(String, f64), String> {
    let (name, value) = s
        .split_once('=')
        .ok_or_else(|| format!("expected name=value, got `{s}`"))?;
    let v: f64 = value
        .trim()
        .parse()
        .map_err(|_| format!("`{value}` is not a number"))?;
    if !v.is_finite() {
        return Err(format!("`{value}` is not finite"));
    }
    Ok((name.trim().to_string(), v))
}

fn model_or_err(name: &str) -> Result<&'static ModelEntry, String> {
    find_model(name).ok_or_else(|| {
        let known: Vec<&str> = stride::models::MODELS.iter().map(|m| m.name).collect();
        format!(
            "unknown model `{name}`; the models are: {}",
            known.join(", ")
        )
    })
}

fn fmt_row(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x:>14.8}"))
        .collect::<Vec<_>>()
        .join(" ")
}

fn print_matrix(name: &str, rows: &[Vec<f64>]) {
    out!("{name} =");
    for r in rows {
        out!("  [{}]", fmt_row(r));
    }
}

fn dynamics(
    phase: &str,
    q: &[f64],
    qd: &[f64],
    model: &str,
    params: &[(String, f64)],
    as_json: bool,
) -> Result<(), String> {
    let m = model_or_err(model)?;
    let p = m.params_with(params).map_err(|e| e.to_string())?;
    if let Some(ph) = m.phase(phase) {
        check_len("--q", q, ph.coordinates)?;
        check_len("--qd", qd, ph.coordinates)?;
        if let Ok(Some((stance, i))) = stride::models::visit_robot(model, StanceSpring) {
            if stance == ph.name && q[i] <= 0.0 {
                return Err(format!(
                    "the state is outside the model's domain: {} = {} must be positive (the stance leg's spring coordinate; a simulation stops there with leg_collapsed)",
                    ph.coordinates[i], q[i]
                ));
            }
        }
        let r = (ph.eval)(&p, q, qd).map_err(|e| e.to_string())?;
        let out = json!({
            "model": m.name, "phase": ph.name, "coordinates": ph.coordinates, "inputs": ph.inputs,
            "q": q, "qd": qd, "M": r.mass, "h": r.coriolis, "G": r.gravity, "B": r.input,
            "kinetic_energy": r.kinetic_energy, "potential_energy": r.potential_energy,
        });
        finite_or_err(&out, "the phase's dynamics")?;
        if as_json {
            out!("{}", serde_json::to_string_pretty(&out).unwrap());
        } else {
            out!(
                "model {}, phase {}: coordinates [{}], inputs [{}]",
                m.name,
                ph.name,
                ph.coordinates.join(", "),
                ph.inputs.join(", ")
            );
            out!("q  = [{}]\nqd = [{}]", fmt_row(q), fmt_row(qd));
            print_matrix("M", &r.mass);
            print_matrix("h", &r.coriolis);
            out!("G =\n  [{}]", fmt_row(&r.gravity));
            print_matrix("B", &r.input);
            out!("kinetic energy   = {:.10} J", r.kinetic_energy);
            out!(
                "potential energy = {:.10} J (gravity from y = 0, plus springs)",
                r.potential_energy
            );
        }
        return Ok(());
    }
    if let Some(ev) = m.event(phase) {
        let from = m.phase(ev.from).expect("event phases exist");
        check_len("--q", q, from.coordinates)?;
        check_len("--qd", qd, from.coordinates)?;
        let r = (ev.apply)(&p, q, qd).map_err(|e| e.to_string())?;
        let (before, after) = r.momenta.clone().unwrap_or_default();
        let out = json!({
            "model": m.name, "phase": ev.name, "from": ev.from, "to": ev.to, "q": q, "qd": qd,
            "post_q": r.q, "post_qd": r.qd, "frame_shift": r.frame_shift,
            "momenta_before": before, "momenta_after": after, "laws": ev.laws,
        });
        finite_or_err(&out, "the event's map")?;
        if as_json {
            out!("{}", serde_json::to_string_pretty(&out).unwrap());
        } else {
            let to = m.phase(ev.to).expect("event phases exist");
            out!(
                "model {}, event {}: {} [{}] -> {} [{}]",
                m.name,
                ev.name,
                ev.from,
                from.coordinates.join(", "),
                ev.to,
                to.coordinates.join(", ")
            );
            out!("q-  = [{}]\nqd- = [{}]", fmt_row(q), fmt_row(qd));
            out!("q+  = [{}]\nqd+ = [{}]", fmt_row(&r.q), fmt_row(&r.qd));
            out!(
                "new frame origin in the old frame = [{}]",
                fmt_row(&r.frame_shift)
            );
            for (i, law) in ev.laws.iter().enumerate() {
                out!("{law}: before {:.12}, after {:.12}", before[i], after[i]);
            }
        }
        return Ok(());
    }
    let names: Vec<&str> = m
        .phases
        .iter()
        .map(|p| p.name)
        .chain(m.events.iter().map(|e| e.name))
        .collect();
    Err(format!(
        "model `{}` has no phase or event `{phase}`; it has: {}",
        m.name,
        names.join(", ")
    ))
}

fn check_len(flag: &str, v: &[f64], coords: &[&str]) -> Result<(), String> {
    if v.len() != coords.len() {
        return Err(format!(
            "{flag} needs {} values ({}), got {}",
            coords.len(),
            coords.join(", "),
            v.len()
        ));
    }
    if let Some(x) = v.iter().find(|x| !x.is_finite()) {
        return Err(format!("{flag} contains a non-finite value {x}"));
    }
    if let Some(x) = v.iter().find(|x| x.abs() > MAX_STATE) {
        return Err(format!(
            "{flag} contains {x:e}: values beyond {MAX_STATE:e} overflow the energies and momenta (squares of rates times masses); give a state in the model's units"
        ));
    }
    Ok(())
}

/// Largest magnitude of a state component `stride dynamics` takes.
const MAX_STATE: f64 = 1e6;

/// The running robot's stance phase and its spring coordinate, for the domain check of
/// `stride dynamics`.
struct StanceSpring;

impl stride::model::robot::RobotVisitor for StanceSpring {
    type Output = Option<(&'static str, usize)>;
    fn visit<
        R: stride::model::robot::Robot<NS, US, NF, UF>,
        const NS: usize,
        const US: usize,
        const NF: usize,
        const UF: usize,
    >(
        self,
        _entry: &'static ModelEntry,
    ) -> Self::Output {
        use stride::model::phase::Phase as _;
        R::ROLES.spring.map(|i| (R::Stance::NAME, i))
    }
}

fn equations(phase: &str, model: &str, as_json: bool) -> Result<(), String> {
    let m = model_or_err(model)?;
    if let Some(ev) = m.event(phase) {
        return event_equations(m, ev, as_json);
    }
    let ph = m.phase(phase).ok_or_else(|| {
        let names: Vec<&str> = m
            .phases
            .iter()
            .map(|p| p.name)
            .chain(m.events.iter().map(|e| e.name))
            .collect();
        format!(
            "model `{}` has no phase or event `{phase}`; it has: {}",
            m.name,
            names.join(", ")
        )
    })?;
    if as_json {
        let v = json!({
            "model": m.name, "phase": ph.name, "coordinates": ph.coordinates, "inputs": ph.inputs,
            "equation": "M(q) qdd + h(q, qd) qd + G(q) = B u",
            "latex": {"M": ph.latex.mass, "h": ph.latex.coriolis, "G": ph.latex.gravity, "B": ph.latex.input},
        });
        out!("{}", serde_json::to_string_pretty(&v).unwrap());
        return Ok(());
    }
    out!(
        "% model {}, phase {}: M(q) qdd + h(q, qd) qd + G(q) = B u",
        m.name,
        ph.name
    );
    out!(
        "% q = [{}], u = [{}]",
        ph.coordinates.join(", "),
        ph.inputs.join(", ")
    );
    for (name, tex) in [
        ("M", ph.latex.mass),
        ("h", ph.latex.coriolis),
        ("G", ph.latex.gravity),
        ("B", ph.latex.input),
    ] {
        out!("{name} = {tex}\n");
    }
    Ok(())
}

/// `stride equations --phase EVENT`: the event's guard and map.
fn event_equations(
    m: &stride::model::registry::ModelEntry,
    ev: &stride::model::registry::EventEntry,
    as_json: bool,
) -> Result<(), String> {
    let (from, to) = (
        m.phase(ev.from).ok_or("event phase")?,
        m.phase(ev.to).ok_or("event phase")?,
    );
    let impact = !ev.laws.is_empty();
    if as_json {
        let v = json!({
            "model": m.name, "event": ev.name, "from": ev.from, "to": ev.to,
            "coordinates_before": from.coordinates, "coordinates_after": to.coordinates,
            "conserved": ev.laws, "latex": ev.latex,
            "velocity_map": if impact { "A+(q+) qd+ = A-(q-) qd-" } else { "qd+ = (dq+/dq-) qd-" },
        });
        out!("{}", serde_json::to_string_pretty(&v).unwrap());
        return Ok(());
    }
    out!(
        "% model {}, event {}: {} -> {} where the guard crosses zero",
        m.name,
        ev.name,
        ev.from,
        ev.to
    );
    out!(
        "% q- = [{}], q+ = [{}]",
        from.coordinates.join(", "),
        to.coordinates.join(", ")
    );
    out!("guard = {}\n", ev.latex.guard);
    out!("q^+ = {}\n", ev.latex.q_plus);
    if impact {
        out!("% A^+(q^+) \\dot q^+ = A^-(q^-) \\dot q^-, one row per conserved quantity:");
        for law in ev.laws {
            out!("%   {law}");
        }
        out!("A^- = {}\n", ev.latex.a_minus);
        out!("A^+ = {}\n", ev.latex.a_plus);
    } else {
        out!("\\dot q^+ = {}\n", ev.latex.qd_plus);
    }
    Ok(())
}

fn models(as_json: bool) {
    if as_json {
        let list: Vec<_> = stride::models::MODELS
            .iter()
            .map(|m| {
                json!({
                    "name": m.name, "file": m.file,
                    "parameters": m.param_names.iter().zip(m.param_units).zip(m.param_defaults)
                        .map(|((n, u), v)| json!({"name": n, "unit": u, "value": v})).collect::<Vec<_>>(),
                    "phases": m.phases.iter().map(|p| json!({"name": p.name, "coordinates": p.coordinates, "inputs": p.inputs})).collect::<Vec<_>>(),
                    "events": m.events.iter().map(|e| json!({"name": e.name, "from": e.from, "to": e.to})).collect::<Vec<_>>(),
                })
            })
            .collect();
        out!("{}", serde_json::to_string_pretty(&list).unwrap());
        return;
    }
    for m in stride::models::MODELS {
        out!("{} ({})", m.name, m.file);
        for ((n, u), v) in m
            .param_names
            .iter()
            .zip(m.param_units)
            .zip(m.param_defaults)
        {
            out!("  {n:<14} = {v:<10} {u}");
        }
        for p in m.phases {
            out!(
                "  phase {:<8} q = [{}], u = [{}]",
                p.name,
                p.coordinates.join(", "),
                p.inputs.join(", ")
            );
        }
        for e in m.events {
            out!("  event {:<10} {} -> {}", e.name, e.from, e.to);
        }
    }
}

/// Runs the command; `Err` is the message for the user.
fn run(cli: Cli) -> Result<(), String> {
    let methods = stride::experiments::controlled::Methods {
        integrator: cli.integrator.into(),
        jacobian: cli.jacobian.into(),
    };
    match cli.command {
        Command::Optimize(a) => optimize::run(&a),
        Command::Dynamics {
            phase,
            q,
            qd,
            model,
            params,
            json,
        } => dynamics(&phase, &q, &qd, &model, &params, json),
        Command::Equations {
            phase,
            model,
            latex: _,
            json,
        } => equations(&phase, &model, json),
        Command::Gait {
            follow,
            max_phase_time,
            speed,
            model,
            params,
            json,
        } => commands::on_robot(
            &model,
            commands::GaitCmd {
                methods,
                speed,
                params,
                json,
                max_phase_time,
                follow,
            },
        ),
        Command::Gaits {
            follow,
            max_phase_time,
            from,
            to,
            step,
            model,
            params,
            json,
            csv,
            arclength,
        } => commands::on_robot(
            &model,
            commands::GaitsCmd {
                methods,
                from,
                to,
                step,
                params,
                json,
                csv,
                arclength,
                max_phase_time,
                follow,
            },
        ),
        Command::Simulate {
            steps,
            speed,
            model,
            deviation,
            start,
            lean,
            params,
            csv,
            json,
        } => commands::on_robot(
            &model,
            commands::SimulateCmd {
                methods,
                steps,
                speed,
                deviation,
                start: match start {
                    StartKind::Gait => commands::Start::Gait,
                    StartKind::Pose => commands::Start::Pose { lean },
                },
                params,
                csv,
                json,
            },
        ),
        Command::Ftc {
            deviation,
            steps,
            ctrl,
            json,
            csv,
        } => commands::on_robot(
            &ctrl.run.model,
            commands::CtrlCmd {
                opts: ctrl.options(deviation, steps, methods)?,
                json,
                kind: commands::CtrlKind::Ftc { csv },
            },
        ),
        Command::Threshold {
            steps,
            max,
            step,
            resolution,
            mut ctrl,
            json,
            shards,
        } => {
            // the paper's section 4.3: a 30 cm foot
            ctrl.foot = Some(ctrl.foot.unwrap_or(0.30));
            commands::on_robot(
                &ctrl.run.model,
                commands::CtrlCmd {
                    opts: ctrl.options(0.0, steps, methods)?,
                    json,
                    kind: commands::CtrlKind::Threshold {
                        max,
                        step,
                        resolution,
                        shards,
                    },
                },
            )
        }
        Command::Tune {
            deviation,
            steps,
            coarse,
            fine,
            half_width,
            exact,
            ctrl,
            json,
            csv,
            shards,
        } => commands::on_robot(
            &ctrl.run.model,
            commands::CtrlCmd {
                opts: ctrl.options(deviation, steps, methods)?,
                json,
                kind: commands::CtrlKind::Tune {
                    coarse,
                    fine,
                    half_width,
                    exact,
                    csv,
                    shards,
                },
            },
        ),
        Command::Lqr {
            deviation,
            steps,
            lqr,
            json,
            csv,
        } => commands::on_robot(
            &lqr.run.model,
            commands::LqrCmd {
                opts: lqr.options(methods)?,
                json,
                kind: commands::LqrKind::Run {
                    deviation,
                    steps,
                    csv,
                },
            },
        ),
        Command::LqrRegion { lqr, max, json } => commands::on_robot(
            &lqr.run.model,
            commands::LqrCmd {
                opts: lqr.options(methods)?,
                json,
                kind: commands::LqrKind::Region { max },
            },
        ),
        Command::Regions {
            sizes,
            directions,
            seed,
            feet,
            steps,
            min_normal,
            qp,
            model,
            params,
            json,
            shard,
        } => {
            let mut search = stride::experiments::regions::RegionsSearch::new(
                sizes.iter().map(|p| p / 100.0).collect(),
                feet,
            );
            search.directions = directions;
            search.seed = seed;
            search.steps = steps;
            search.min_normal_fraction = min_normal;
            search.qp_solver = match qp {
                QpArg::ActiveSet => stride::control::constrained::QpSolver::ActiveSet,
                QpArg::Clarabel => stride::control::constrained::QpSolver::Clarabel,
            };
            commands::on_robot(
                &model,
                regions_output::RegionsCmd {
                    methods,
                    search,
                    params,
                    json,
                    shard,
                },
            )
        }
        Command::Design {
            speed,
            free,
            ranges,
            points,
            step,
            branch_tries,
            no_branch_points,
            model,
            params,
            out,
            json,
            shard,
        } => commands::on_robot(
            &model,
            commands::DesignCmd {
                out,
                shard,
                opts: stride::experiments::design::DesignOptions {
                    target_speed: speed,
                    free: design_free(&model, &free, &ranges)?,
                    points,
                    params,
                    step,
                    branch_tries,
                    follow_branches: !no_branch_points,
                    methods,
                },
                json,
            },
        ),
        Command::Reproduce {
            out,
            quick,
            model,
            only,
            regions_directions,
        } => match only {
            Some(name) => commands::redraw(&out, &name),
            None => commands::on_robot(
                &model,
                commands::ReproduceCmd {
                    methods,
                    out,
                    quick,
                    regions_directions,
                },
            ),
        },
        Command::Merge { files, json, csv } => {
            let text = merge::merge_command(&files, json, csv.as_deref())?;
            out!("{text}");
            Ok(())
        }
        Command::Models { json } => {
            models(json);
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
    let result = run(cli);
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
