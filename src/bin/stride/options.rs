//! The option groups several commands share (`#[command(flatten)]`): the methods of every
//! simulation, the model and its parameter overrides, `--json`, the controlled run's options,
//! the LQR's; and the parsers of their values.

use stride::catalog::find_model;
use stride::experiments::controlled::{FtcOptions, Methods};
use stride::model::registry::ModelEntry;

/// `--integrator` and `--jacobian`: global flags of every command.
#[derive(clap::Args)]
pub struct MethodArgs {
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
}

impl MethodArgs {
    /// The library's choice of methods the flags name.
    pub fn methods(&self) -> Methods {
        Methods {
            integrator: self.integrator.into(),
            jacobian: self.jacobian.into(),
        }
    }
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

/// `--model`: the running robot a command runs on.
#[derive(clap::Args, Clone)]
pub struct ModelArg {
    /// Model name (a running robot in model/).
    #[arg(long, default_value = stride::models::DEFAULT_MODEL)]
    pub model: String,
}

/// `--param name=value`: overrides of the model file's parameters.
#[derive(clap::Args, Clone, Debug)]
pub struct ParamArgs {
    /// Override a parameter: name=value (repeatable).
    #[arg(long = "param", value_parser = parse_assignment)]
    pub params: Vec<(String, f64)>,
}

/// `--json`: JSON instead of the human table.
#[derive(clap::Args, Clone)]
pub struct JsonArg {
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// `--follow FILE` and `--max-phase-time` of the passive gait searches (`gait`, `gaits`).
#[derive(clap::Args, Clone)]
pub struct FollowArgs {
    /// A gait file of `stride gait --json` (of another parameter set, say before an edit
    /// of the model file): that gait is followed through the change from its parameters
    /// to these, as one more seed.
    #[arg(long, value_name = "FILE")]
    pub follow: Option<std::path::PathBuf>,
    /// Longest stance and longest flight of a step, s (0.1 to 100): a step that runs
    /// longer fails, and a family whose phases reach it ends there.
    #[arg(long, default_value_t = stride::sim::hybrid::MAX_PHASE_TIME)]
    pub max_phase_time: f64,
}

/// The robot, its parameters, the gait and the deviation's direction: what every controlled
/// run starts from (the controller experiments and the LQR).
#[derive(clap::Args, Clone)]
pub struct RunArgs {
    #[command(flatten)]
    pub robot: ModelArg,
    /// Direction of the deviation: scale (along x*), axis:i, or random.
    #[arg(long, default_value = "scale")]
    pub direction: String,
    /// Seed of --direction random.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Number of random directions.
    #[arg(long, default_value_t = 20)]
    pub samples: usize,
    /// Gait speed, m/s (default: the model's default gait).
    #[arg(long, allow_hyphen_values = true)]
    pub speed: Option<f64>,
    /// Override a parameter of robot and controller alike: name=value (repeatable).
    #[arg(long = "param", value_parser = parse_assignment)]
    pub params: Vec<(String, f64)>,
}

impl RunArgs {
    /// The deviation's direction `--direction`, `--seed` and `--samples` name.
    pub fn direction(&self) -> Result<stride::sim::deviation::Direction, String> {
        stride::sim::deviation::parse_direction(&self.direction, self.seed, self.samples)
            .map_err(|e| e.to_string())
    }
}

/// Controller, disturbance and analysis options shared by the controller experiments
/// (`ftc`, `threshold`, `tune`).
#[derive(clap::Args, Clone)]
pub struct CtrlArgs {
    #[command(flatten)]
    pub run: RunArgs,
    /// k11,k12,k13,k21,k22,k23 (default: the paper's eq. 26).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub gains: Vec<f64>,
    /// Diagonal of A (default 10,10,10).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub a_diag: Vec<f64>,
    /// γ of sig^γ, in (0, 1).
    #[arg(long, default_value_t = 0.5, allow_hyphen_values = true)]
    pub gamma: f64,
    /// T_cs as a fraction of the desired stance duration.
    #[arg(long, default_value_t = 0.3, allow_hyphen_values = true)]
    pub t_cs: f64,
    /// Reading of eq. (18): paper (p1 = q̃̇(0)) or zero-slope (p1 = 0).
    #[arg(long, default_value = "paper")]
    pub cubic: String,
    /// Override a parameter of the simulated robot only (model error): name=value.
    #[arg(long = "plant-param", value_parser = parse_assignment)]
    pub plant_params: Vec<(String, f64)>,
    /// Horizontal push on the hip: force,start,duration[,step] (N, s, s, stance number).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub push: Vec<f64>,
    /// Hip velocity kick at a touchdown: dv[,step] (m/s, stance number).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub kick: Vec<f64>,
    /// ZMP samples need N above this fraction of the weight.
    #[arg(long, default_value_t = 0.05)]
    pub zmp_min_normal: f64,
    /// Foot length, m (default: the model's foot_length; 0.30 for threshold); ZMP outside it is a failure.
    #[arg(long)]
    pub foot: Option<f64>,
    /// Track this active gait (the JSON of `stride optimize --json`, with passive flight)
    /// instead of the model's passive gait.
    #[arg(long, value_name = "FILE")]
    pub active_gait: Option<std::path::PathBuf>,
    /// Let `ftc` runs go on when the contact is lost (N below −1 % of the weight); the
    /// output echoes it.
    #[arg(long)]
    pub ignore_contact: bool,
}

impl CtrlArgs {
    /// The library's options of a controlled run from these flags, at `deviation` for `steps`.
    pub fn options(
        &self,
        deviation: f64,
        steps: usize,
        methods: Methods,
    ) -> Result<FtcOptions, String> {
        Ok(FtcOptions {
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
            active: match &self.active_gait {
                Some(file) => Some(crate::gait_file::active_gait_file(
                    file,
                    &self.run.robot.model,
                )?),
                None => None,
            },
        })
    }
}

/// Most steps of each run of a sweep (`tune`, `threshold`): each of its hundreds of runs
/// takes them all unless it fails.
const MAX_SWEEP_STEPS: usize = 100;

/// Refuses more than [`MAX_SWEEP_STEPS`] steps per run of a sweep.
pub fn sweep_steps(steps: usize) -> Result<(), String> {
    if steps > MAX_SWEEP_STEPS {
        return Err(format!(
            "--steps of a sweep must be from 1 to {MAX_SWEEP_STEPS} per run (each of its hundreds of runs takes them), got {steps}"
        ));
    }
    Ok(())
}

/// Options of the LQR commands (`lqr`, `lqr-region`).
#[derive(clap::Args, Clone)]
pub struct LqrArgs {
    #[command(flatten)]
    pub run: RunArgs,
    /// Diagonal of Q, one per section component (default 1 each).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub q: Vec<f64>,
    /// Diagonal of R, one per parameter (default 1e-4 each).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub r: Vec<f64>,
    /// Constant intervals per stance (1: constant over the stance).
    #[arg(long, default_value_t = 1)]
    pub intervals: usize,
    /// Largest |u| of every torque parameter, N m.
    #[arg(long, alias = "max-hip-torque", allow_hyphen_values = true)]
    pub max_torque: Option<f64>,
    /// Largest |u| of every force parameter, N.
    #[arg(long, alias = "max-leg-force", allow_hyphen_values = true)]
    pub max_force: Option<f64>,
    /// Run without the contact check: the ground may pull on the point foot (echoed in the
    /// output's settings as contact_check: false).
    #[arg(long)]
    pub ignore_contact: bool,
    /// Design the LQR about this active gait (the JSON of `stride optimize --json`): its
    /// parameters then correct the gait's schedule.
    #[arg(long, value_name = "FILE")]
    pub active_gait: Option<std::path::PathBuf>,
}

/// `name=value` of `--param` and `--plant-param`: a finite value.
pub fn parse_assignment(s: &str) -> Result<(String, f64), String> {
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

/// The model `name` of this build (any model, running or not), or which models there are.
pub fn model_or_err(name: &str) -> Result<&'static ModelEntry, String> {
    find_model(name).ok_or_else(|| {
        let known: Vec<&str> = stride::models::MODELS.iter().map(|m| m.name).collect();
        format!(
            "unknown model `{name}`; the models are: {}",
            known.join(", ")
        )
    })
}

/// The refusal of a `--phase` that names neither a phase nor an event of `m`.
pub fn no_phase_or_event(m: &ModelEntry, phase: &str) -> String {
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
}
