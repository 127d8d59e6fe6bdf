//! The paper's experiments with the finite-time controller (section 4.1), on any robot the
//! controller applies to: set-up from command-line options, runs, and their JSON / table /
//! CSV output.

use crate::control::ftc::{
    applies, run_controlled, ControlledRun, Cubic, Disturbance, FtcController, Gains, Kick, Push,
    Reference, ZmpSettings,
};
use crate::experiments::ExperimentError;
use crate::gaits::poincare::{Gait, PoincareMap, SearchOptions};
use crate::model::phase::{ModelParams, Phase};
use crate::model::registry::ModelEntry;
use crate::model::robot::Robot;
use crate::sim::deviation::{deviated_starts, Direction};
use crate::sim::hybrid::Hybrid;
use nalgebra::SVector;
use serde_json::json;

/// The numerical methods an experiment's simulators and gait searches use (the `stride`
/// binary's `--integrator` and `--jacobian`); the default is auto and variational.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Methods {
    /// The integration method of every simulator.
    pub integrator: crate::numerics::integrate::Integrator,
    /// How gait searches and LQR designs compute `∂P/∂x`.
    pub jacobian: crate::gaits::poincare::JacobianMethod,
}

impl Default for Methods {
    /// Auto integrator, variational Jacobians.
    fn default() -> Methods {
        Methods {
            integrator: crate::numerics::integrate::Integrator::Auto,
            jacobian: crate::gaits::poincare::JacobianMethod::Variational,
        }
    }
}

/// Options of `stride ftc`, as given on the command line.
#[derive(Clone, Debug, Default)]
pub struct FtcOptions {
    /// Deviation fraction.
    pub deviation: f64,
    /// The deviation's direction.
    pub direction: Direction,
    /// Steps per run.
    pub steps: usize,
    /// 2n gains (k11 … k1n, k21 … k2n) or none.
    pub gains: Vec<f64>,
    /// n entries of A or none.
    pub a_diag: Vec<f64>,
    /// γ.
    pub gamma: f64,
    /// T_cs fraction.
    pub t_cs: f64,
    /// The reading of eq. (18).
    pub cubic: Cubic,
    /// Gait speed (default: the model's default gait).
    pub speed: Option<f64>,
    /// Parameters of robot and controller.
    pub params: Vec<(String, f64)>,
    /// Parameters of the robot only.
    pub plant_params: Vec<(String, f64)>,
    /// `force,start,duration[,step]`.
    pub push: Vec<f64>,
    /// `dv[,step]`.
    pub kick: Vec<f64>,
    /// ZMP threshold fraction.
    pub zmp_min_normal: f64,
    /// Foot length (default: the model's `[robot] foot_length`).
    pub foot: Option<f64>,
    /// Uniform ZMP samples per stance (default 1000).
    pub zmp_samples: Option<usize>,
    /// Do not count a lost contact (N below the tolerance) as a failure of `stride ftc`.
    pub ignore_contact: bool,
    /// The integrator of every simulator and the gait search's Jacobian method.
    pub methods: Methods,
    /// An active gait (`stride optimize`) to track instead of the passive gait: its section
    /// state and schedule, with a passive flight. The finite-time law's reference is then
    /// the stance under the schedule ([`Reference::open_loop`]).
    pub active: Option<crate::active::optimize::Start>,
}

impl FtcOptions {
    /// The settings of the paper's cases as `stride reproduce` runs them: `deviation` along x*,
    /// `steps` steps, γ = 0.5, T_cs = 0.3 of the stance, the ZMP wherever N is at
    /// least 5 % of the weight; everything else the model's defaults.
    pub fn paper_case(deviation: f64, steps: usize) -> FtcOptions {
        FtcOptions {
            deviation,
            direction: Direction::Scale,
            steps,
            gamma: 0.5,
            t_cs: 0.3,
            zmp_min_normal: 0.05,
            ..Default::default()
        }
    }
}

/// The model error of the model file's `[robot] model_error`: `name=value` overrides of the
/// default parameters, each scaled by its factor.
pub fn model_error<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    entry: &ModelEntry,
) -> Vec<(String, f64)>
where
    R: Robot<NS, US, NF, UF>,
{
    R::ROLES
        .model_error
        .iter()
        .filter_map(|(name, factor)| {
            let i = entry.param_names.iter().position(|n| n == name)?;
            Some((name.to_string(), factor * entry.param_defaults[i]))
        })
        .collect()
}

/// The controller's gains from the options: the paper's for `NS` stance coordinates, with
/// `--gains` and `--a-diag` where given (in the robot's counts), γ, T_cs and the cubic.
fn gains_of<const NS: usize>(
    o: &FtcOptions,
    model: &'static str,
) -> Result<Gains, ExperimentError> {
    let mut gains = Gains::for_coordinates(NS);
    match o.gains.len() {
        0 => {}
        n if n == 2 * NS => gains = gains.with_k(&o.gains),
        n => {
            return Err(ExperimentError::GainCount {
                coordinates: NS,
                model,
                got: n,
            })
        }
    }
    match o.a_diag.len() {
        0 => {}
        n if n == NS => gains.a_diag = o.a_diag.clone(),
        n => {
            return Err(ExperimentError::ADiagCount {
                coordinates: NS,
                got: n,
            })
        }
    }
    gains.gamma = o.gamma;
    gains.t_cs_fraction = o.t_cs;
    gains.cubic = o.cubic;
    Ok(gains)
}

/// The push (`force,start,duration[,step]`) and kick (`dv[,step]`) of the options, checked.
fn disturbance_of(o: &FtcOptions) -> Result<Disturbance, ExperimentError> {
    let push = match o.push.len() {
        0 => None,
        3 | 4 => {
            let step = stance_number(o.push.get(3).copied(), o.steps, "--push")?;
            let p = Push {
                force: o.push[0],
                start: o.push[1],
                duration: o.push[2],
                step,
            };
            if !(p.start >= 0.0
                && p.start <= 10.0
                && p.duration > 0.0
                && p.duration <= 10.0
                && p.force.is_finite()
                && p.force.abs() <= 1e5)
            {
                return Err(ExperimentError::PushRange);
            }
            Some(p)
        }
        _ => return Err(ExperimentError::PushFormat),
    };
    let kick = match o.kick.len() {
        0 => None,
        1 | 2 => {
            let k = Kick {
                dv: o.kick[0],
                step: stance_number(o.kick.get(1).copied(), o.steps, "--kick")?,
            };
            if !(k.dv.is_finite() && k.dv.abs() <= 100.0) {
                return Err(ExperimentError::KickRange);
            }
            Some(k)
        }
        _ => return Err(ExperimentError::KickFormat),
    };
    Ok(Disturbance { push, kick })
}

/// The passive gait the controller tracks (at `speed`, or the default gait), found with
/// its model, and the stance reference through it; `gains` are checked against its stance.
fn gait_and_reference<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    controller_model: &R::Model,
    gains: &Gains,
    (speed, active): (Option<f64>, Option<&crate::active::optimize::Start>),
    methods: Methods,
) -> Result<(Gait, Reference<R, NS, US, NF, UF>), ExperimentError>
where
    R: Robot<NS, US, NF, UF>,
{
    let mut search =
        Hybrid::<R, NS, US, NF, UF>::new(controller_model.clone()).without_contact_check();
    search.integrator = methods.integrator;
    let map = PoincareMap::new(&search);
    let opts = SearchOptions {
        jacobian: methods.jacobian,
        ..SearchOptions::default()
    };
    if let Some(active) = active {
        return active_gait_and_reference(&search, active, gains);
    }
    let gait = match speed {
        Some(v) => map.gait_at(v, &opts),
        None => map.default_gait(&opts),
    }?;
    let (q, qd) = map.state(&gait.x);
    applies::<R, NS, US, NF, UF>(controller_model, &q)?;
    gains.validate(NS, gait.step.stance_duration)?;
    let reference = Reference::passive(
        controller_model,
        q,
        qd,
        gait.step.stance_duration,
        3.0 * gait.step.stance_duration,
        &search.tol,
        search.integrator.method(true),
    )?;
    Ok((gait, reference))
}

/// Largest periodicity error of an active gait the controlled runs accept.
const ACTIVE_GAIT_RESIDUAL: f64 = 1e-6;

/// An active gait as the controlled runs' gait (its step and `∂P/∂x` under its schedule,
/// whose eigenvalues are the open-loop multipliers) and the stance under its schedule as the
/// reference.
fn active_gait_and_reference<
    R,
    const NS: usize,
    const US: usize,
    const NF: usize,
    const UF: usize,
>(
    search: &Hybrid<R, NS, US, NF, UF>,
    active: &crate::active::optimize::Start,
    gains: &Gains,
) -> Result<(Gait, Reference<R, NS, US, NF, UF>), ExperimentError>
where
    R: Robot<NS, US, NF, UF>,
{
    use crate::active::step::{ActiveMap, Scheduled};
    let bad = |reason: String| ExperimentError::ActiveGait { reason };
    let map = PoincareMap::new(search);
    let schedule = &active.schedule;
    if active.x.len() != map.dim()
        || schedule.stance_inputs != US
        || schedule.stance.len() != schedule.nodes * US
        || schedule.flight.len() != UF
    {
        return Err(bad(format!("its sizes are not those of {}", R::NAME)));
    }
    if schedule.flight.iter().any(|u| *u != 0.0) {
        return Err(bad(
            "its flight is not passive: the controlled runs hold every flight input at zero".into(),
        ));
    }
    let (q, qd) = map.state(&active.x);
    applies::<R, NS, US, NF, UF>(&search.model, &q)?;
    let step = search
        .step_with_flight(
            (q, qd),
            &mut Scheduled { schedule },
            SVector::zeros(),
            0.0,
            0.0,
            &mut crate::sim::hybrid::NoRecord,
        )
        .map_err(|f| bad(format!("its step fails: {f}")))?;
    let summary = map.summary(&step);
    let residual = crate::sim::deviation::dist(&summary.x_next, &active.x);
    if !(residual <= ACTIVE_GAIT_RESIDUAL) {
        return Err(bad(format!(
            "its step is not periodic: |P(x) - x| = {residual:.2e} > {ACTIVE_GAIT_RESIDUAL:e}"
        )));
    }
    let d = map.dim();
    let e = search
        .evaluate(&active.x, schedule, true, &[], None)
        .map_err(|f| bad(format!("its derivatives: {f}")))?;
    let jacobian = e.d_x_next.columns(0, d).into_owned();
    gains.validate(NS, summary.stance_duration)?;
    let input = |t: f64| SVector::<f64, US>::from_fn(|i, _| schedule.stance_input(i, t));
    let reference = Reference::open_loop(
        &search.model,
        (q, qd, summary.stance_duration),
        &input,
        3.0 * summary.stance_duration,
        &search.tol,
        search.integrator.method(true),
    )?;
    Ok((
        Gait::new(active.x.clone(), residual, summary, jacobian, 0),
        reference,
    ))
}

/// Everything a controlled experiment needs, set up once.
pub struct Setup<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>
where
    R: Robot<NS, US, NF, UF>,
{
    /// The model's registry entry (names, units, defaults).
    pub entry: &'static ModelEntry,
    /// What the controller believes, in the model file's parameter order.
    pub controller_values: Vec<f64>,
    /// The simulated robot's parameters.
    pub plant_values: Vec<f64>,
    /// The controller's model.
    pub controller_model: R::Model,
    /// The desired gait (found with the controller's model).
    pub gait: Gait,
    /// Its stance trajectory.
    pub reference: Reference<R, NS, US, NF, UF>,
    /// Controller settings.
    pub gains: Gains,
    /// Disturbances.
    pub disturbance: Disturbance,
    /// ZMP settings.
    pub zmp: ZmpSettings,
    /// Deviation direction.
    pub direction: Direction,
    /// Foot length, m.
    pub foot: f64,
    /// Whether `stride ftc` lets a run go on when the contact is lost.
    pub ignore_contact: bool,
    /// The integration method of the simulated robot.
    pub integrator: crate::numerics::integrate::Integrator,
}

impl<R, const NS: usize, const US: usize, const NF: usize, const UF: usize> Setup<R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    /// Validates the options and finds the gait and its reference.
    pub fn from_options(
        entry: &'static ModelEntry,
        o: &FtcOptions,
    ) -> Result<Self, ExperimentError> {
        let controller_values = entry.params_with(&o.params)?;
        let plant_values = entry.values_with(&controller_values, &o.plant_params)?;
        if let Some(speed) = o.speed {
            if !(speed.is_finite() && speed >= 0.0) {
                return Err(ExperimentError::BadSpeed { value: speed });
            }
        }
        if o.steps == 0 || o.steps > MAX_STEPS {
            return Err(ExperimentError::Steps {
                max: MAX_STEPS,
                got: o.steps,
            });
        }
        let gains = gains_of::<NS>(o, entry.name)?;
        if !(o.zmp_min_normal.is_finite() && (0.0..1.0).contains(&o.zmp_min_normal)) {
            return Err(ExperimentError::ZmpMinNormal {
                value: o.zmp_min_normal,
            });
        }
        let disturbance = disturbance_of(o)?;
        let controller_model =
            R::Model::from_values(&controller_values).ok_or(ExperimentError::ParameterCount)?;
        let foot = o
            .foot
            .or_else(|| R::foot_length(&controller_model))
            .ok_or(ExperimentError::NoFoot { model: entry.name })?;
        if !(foot.is_finite() && foot > 0.0) {
            return Err(ExperimentError::Foot { value: foot });
        }
        let (gait, reference) = gait_and_reference::<R, NS, US, NF, UF>(
            &controller_model,
            &gains,
            (o.speed, o.active.as_ref()),
            o.methods,
        )?;
        o.direction.validate(gait.x.len())?;
        let direction = o.direction;
        Ok(Setup {
            entry,
            controller_values,
            plant_values,
            controller_model,
            gait,
            reference,
            gains,
            disturbance,
            zmp: ZmpSettings {
                min_normal_fraction: o.zmp_min_normal,
                samples: o.zmp_samples.unwrap_or(1000).max(10),
                ..Default::default()
            },
            direction,
            foot,
            ignore_contact: o.ignore_contact,
            integrator: o.methods.integrator,
        })
    }

    /// The simulated robot (contact feasibility is reported, not enforced).
    pub fn plant(&self) -> Hybrid<R, NS, US, NF, UF> {
        let mut plant = Hybrid::from_values(&self.plant_values)
            .expect("the plant's values were checked")
            .without_contact_check();
        plant.integrator = self.integrator;
        plant
    }

    /// Runs from one start.
    pub fn run(
        &self,
        plant: &Hybrid<R, NS, US, NF, UF>,
        x0: &[f64],
        steps: usize,
    ) -> ControlledRun<NS, US> {
        self.run_with(plant, x0, steps, &self.gains)
    }

    /// Runs from one start with other gains.
    pub(crate) fn run_with(
        &self,
        plant: &Hybrid<R, NS, US, NF, UF>,
        x0: &[f64],
        steps: usize,
        gains: &Gains,
    ) -> ControlledRun<NS, US> {
        let controller = FtcController {
            model: &self.controller_model,
            reference: &self.reference,
            gains,
            zmp: &self.zmp,
            disturbance: &self.disturbance,
        };
        run_controlled(
            &PoincareMap::new(plant),
            &controller,
            x0,
            &self.gait.x,
            steps,
        )
    }

    /// The JSON `settings` echo.
    pub fn settings(&self, deviation: f64, plant_overrides: &[(String, f64)]) -> serde_json::Value {
        let tol = crate::numerics::integrate::Tolerances::default();
        json!({
            "model": self.entry.name,
            "speed": self.gait.step.speed,
            "a_diag": self.gains.a_diag, "gamma": self.gains.gamma,
            "t_cs": self.gains.t_cs_fraction * self.gait.step.stance_duration, "t_cs_fraction": self.gains.t_cs_fraction,
            "k1": self.gains.k1, "k2": self.gains.k2, "cubic": self.gains.cubic, "sig_epsilon": self.gains.sig_epsilon,
            "direction": self.direction, "deviation": deviation,
            "rtol": tol.rtol, "atol": tol.atol, "event_tol": tol.event_tol,
            "integrator": self.integrator, "dop853_scale": tol.dop853_scale, "h_max": tol.h_max, "guard_spacing": tol.guard_spacing,
            "plant_params": plant_overrides.iter().map(|(n, v)| json!({"name": n, "value": v})).collect::<Vec<_>>(),
            "push": self.disturbance.push, "kick": self.disturbance.kick,
            "zmp_min_normal": self.zmp.min_normal_fraction, "contact_tolerance": self.zmp.contact_tolerance_fraction, "foot": self.foot,
            "ignore_contact": self.ignore_contact,
        })
    }

    /// A stance report as JSON (peak inputs keyed by the stance inputs' names).
    pub fn report_json(&self, r: &crate::control::ftc::StanceReport) -> serde_json::Value {
        r.json(&R::Stance::INPUTS)
    }
}

/// One row of the threshold sweep.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SweepRow {
    /// Deviation (fraction).
    pub deviation: f64,
    /// Largest required foot length over the run's stances, m (infinite if a run failed:
    /// then left out of the JSON, and `failed` says so).
    #[serde(
        default = "crate::experiments::shard::infinity",
        skip_serializing_if = "crate::experiments::shard::is_failed"
    )]
    pub foot_length: f64,
    /// Whether a run failed (then the foot length is left out).
    #[serde(default)]
    pub failed: bool,
    /// Contact feasible in every stance.
    pub contact_feasible: bool,
}

/// The result of `stride threshold`.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Threshold {
    /// Largest deviation whose required foot length stays within the foot (fraction).
    pub threshold: f64,
    /// The same, with the contact feasible as well.
    pub threshold_contact_feasible: f64,
    /// The cubic-spline estimate before refinement.
    pub spline_estimate: f64,
    /// The sweep.
    pub sweep: Vec<SweepRow>,
    /// Simulations run.
    pub runs: usize,
}

/// Natural cubic spline through `(x, y)` (x increasing), evaluated at `t`.
pub(crate) fn natural_spline(x: &[f64], y: &[f64], t: f64) -> f64 {
    let n = x.len();
    if n < 3 {
        // linear
        let (x0, x1, y0, y1) = (x[0], x[n - 1], y[0], y[n - 1]);
        return y0 + (y1 - y0) * (t - x0) / (x1 - x0);
    }
    // second derivatives by the tridiagonal system (Thomas algorithm)
    let h: Vec<f64> = (0..n - 1).map(|i| x[i + 1] - x[i]).collect();
    let mut a = vec![0.0; n];
    let mut b = vec![1.0; n];
    let mut c = vec![0.0; n];
    let mut d = vec![0.0; n];
    for i in 1..n - 1 {
        a[i] = h[i - 1];
        b[i] = 2.0 * (h[i - 1] + h[i]);
        c[i] = h[i];
        d[i] = 6.0 * ((y[i + 1] - y[i]) / h[i] - (y[i] - y[i - 1]) / h[i - 1]);
    }
    for i in 1..n {
        let m = a[i] / b[i - 1];
        b[i] -= m * c[i - 1];
        d[i] -= m * d[i - 1];
    }
    let mut m2 = vec![0.0; n];
    m2[n - 1] = d[n - 1] / b[n - 1];
    for i in (0..n - 1).rev() {
        m2[i] = (d[i] - c[i] * m2[i + 1]) / b[i];
    }
    let i = x.partition_point(|v| *v <= t).clamp(1, n - 1) - 1;
    let (hi, u, w) = (h[i], x[i + 1] - t, t - x[i]);
    m2[i] * u.powi(3) / (6.0 * hi)
        + m2[i + 1] * w.powi(3) / (6.0 * hi)
        + (y[i] / hi - m2[i] * hi / 6.0) * u
        + (y[i + 1] / hi - m2[i + 1] * hi / 6.0) * w
}

/// The threshold search's settings and its two stages: the sweep of the deviation from 0 to
/// `max` in steps of `step` (one point per deviation), then the refinement of both thresholds
/// by bisection on the simulation itself to `resolution` (one point: it is sequential).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ThresholdSearch {
    /// Foot length, m.
    pub foot: f64,
    /// Steps per run.
    pub steps: usize,
    /// Largest deviation of the sweep (fraction).
    pub max: f64,
    /// Sweep step (fraction).
    pub step: f64,
    /// Bisection resolution (absolute, fraction).
    pub resolution: f64,
}

/// The stages of [`ThresholdSearch`], in order.
pub const THRESHOLD_STAGES: [&str; 2] = ["sweep", "refine"];

/// The refinement stage's result.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Refinement {
    /// Largest deviation whose required foot length stays within the foot (fraction).
    pub threshold: f64,
    /// The same, with the contact feasible as well.
    pub threshold_contact_feasible: f64,
    /// Simulations the bisections ran.
    pub runs: usize,
}

impl ThresholdSearch {
    /// The sweep's deviations: `0, step, …, max`.
    pub fn deviations(&self) -> Vec<f64> {
        let n = (self.max / self.step).round() as usize;
        (0..=n).map(|i| i as f64 * self.step).collect()
    }

    /// The cubic-spline estimate of the first crossing L(p) = foot.
    fn spline_estimate(&self, sweep: &[SweepRow]) -> f64 {
        let xs: Vec<f64> = sweep.iter().map(|r| r.deviation).collect();
        let ys: Vec<f64> = sweep.iter().map(|r| r.foot_length.min(1e6)).collect();
        match sweep.iter().position(|r| r.foot_length > self.foot) {
            None => self.max,
            Some(0) => 0.0,
            Some(j) => {
                let (lo, hi) = (xs[j - 1], xs[j]);
                let mut e = lo;
                for k in 0..=1000 {
                    let t = lo + (hi - lo) * k as f64 / 1000.0;
                    if natural_spline(&xs, &ys, t) > self.foot {
                        break;
                    }
                    e = t;
                }
                e
            }
        }
    }

    /// The result from the sweep's rows (in deviation order) and the refinement.
    pub fn finish(&self, sweep: Vec<SweepRow>, refined: Refinement) -> Threshold {
        Threshold {
            threshold: refined.threshold,
            threshold_contact_feasible: refined.threshold_contact_feasible,
            spline_estimate: self.spline_estimate(&sweep),
            runs: sweep.len() + refined.runs,
            sweep,
        }
    }
}

/// One point of the threshold sweep: the worst foot length over the direction's starts at
/// deviation `p` (infinite if a run fails).
pub(crate) fn sweep_row<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    setup: &Setup<R, NS, US, NF, UF>,
    plant: &Hybrid<R, NS, US, NF, UF>,
    steps: usize,
    p: f64,
) -> SweepRow
where
    R: Robot<NS, US, NF, UF>,
{
    let starts = deviated_starts(&setup.gait.x, p, &setup.direction);
    let mut worst = SweepRow {
        deviation: p,
        foot_length: 0.0,
        failed: false,
        contact_feasible: true,
    };
    for x0 in &starts {
        let run = setup.run(plant, x0, steps);
        let failed = run.failure.is_some() || run.steps.len() < steps;
        let l = run.steps.iter().map(|s| s.foot_length).fold(0.0, f64::max);
        worst.foot_length = worst
            .foot_length
            .max(if failed { f64::INFINITY } else { l });
        worst.contact_feasible &= !failed && run.steps.iter().all(|s| s.contact_feasible);
        worst.failed |= failed;
    }
    worst
}

/// The refinement stage: both thresholds by bisection between the sweep's last good row and
/// its first bad one. `progress` gets the number of runs so far.
pub fn refine<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    setup: &Setup<R, NS, US, NF, UF>,
    search: &ThresholdSearch,
    sweep: &[SweepRow],
    progress: &(dyn Fn(usize) + Sync),
) -> Refinement
where
    R: Robot<NS, US, NF, UF>,
{
    let plant = setup.plant();
    let foot = search.foot;
    let mut runs = 0usize;
    let mut eval = |p: f64| -> SweepRow {
        runs += 1;
        progress(sweep.len() + runs);
        sweep_row(setup, &plant, search.steps, p)
    };
    let ok = |r: &SweepRow| r.foot_length <= foot;
    let ok_c = |r: &SweepRow| r.foot_length <= foot && r.contact_feasible;
    let refine = |good: &dyn Fn(&SweepRow) -> bool, eval: &mut dyn FnMut(f64) -> SweepRow| -> f64 {
        let Some(j) = sweep.iter().position(|r| !good(r)) else {
            return search.max;
        };
        if j == 0 {
            // even zero deviation fails: nothing to refine
            return 0.0;
        }
        let (mut lo, mut hi) = (sweep[j - 1].deviation, sweep[j].deviation);
        while hi - lo > search.resolution {
            let mid = 0.5 * (lo + hi);
            if good(&eval(mid)) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        lo
    };
    let threshold = refine(&ok, &mut eval);
    let threshold_contact_feasible = refine(&ok_c, &mut eval);
    Refinement {
        threshold,
        threshold_contact_feasible,
        runs,
    }
}

/// The sweep stage's rows that `shard` owns, as (index, row), run in parallel.
pub fn threshold_sweep<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    setup: &Setup<R, NS, US, NF, UF>,
    search: &ThresholdSearch,
    shard: crate::experiments::shard::Shard,
    progress: &(dyn Fn(usize) + Sync),
) -> Vec<(usize, SweepRow, f64)>
where
    R: Robot<NS, US, NF, UF>,
{
    use rayon::prelude::*;
    use std::sync::atomic::{AtomicUsize, Ordering};
    let plant = setup.plant();
    let done = AtomicUsize::new(0);
    let owned: Vec<(usize, f64)> = search
        .deviations()
        .into_iter()
        .enumerate()
        .filter(|(i, _)| shard.owns(*i))
        .collect();
    owned
        .par_iter()
        .map(|&(i, p)| {
            let t0 = std::time::Instant::now();
            let row = sweep_row(setup, &plant, search.steps, p);
            progress(done.fetch_add(1, Ordering::Relaxed) + 1);
            (i, row, t0.elapsed().as_secs_f64())
        })
        .collect()
}

/// Sweeps the deviation from 0 to `max` in steps of `step` (in parallel), then refines both
/// thresholds by bisection on the simulation itself to `resolution` (absolute, as a fraction).
pub fn threshold<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    setup: &Setup<R, NS, US, NF, UF>,
    foot: f64,
    steps: usize,
    max: f64,
    step: f64,
    resolution: f64,
    progress: impl Fn(usize) + Sync,
) -> Threshold
where
    R: Robot<NS, US, NF, UF>,
{
    let search = ThresholdSearch {
        foot,
        steps,
        max,
        step,
        resolution,
    };
    let sweep: Vec<SweepRow> = threshold_sweep(
        setup,
        &search,
        crate::experiments::shard::Shard::WHOLE,
        &progress,
    )
    .into_iter()
    .map(|(_, row, _)| row)
    .collect();
    let refined = refine(setup, &search, &sweep, &progress);
    search.finish(sweep, refined)
}

/// The finest bisection resolution `threshold` takes (1e-7 = 0.00001 %): each halving costs a
/// run, and below the integration's accuracy the bisection would only chase noise.
pub const MIN_RESOLUTION: f64 = 1e-7;

/// One point of a one-gain-at-a-time curve (the paper's Fig. 2).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct CurvePoint {
    /// Which gain: 0..n are k11..k1n, n..2n are k21..k2n.
    pub gain: usize,
    /// Its value.
    pub value: f64,
    /// Required foot length, m (left out of the JSON where the run failed).
    #[serde(skip_serializing_if = "crate::experiments::shard::is_failed")]
    pub foot_length: f64,
}

/// The result of the gain search.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Tune {
    /// k11 … k1n, k21 … k2n.
    pub best_gains: Vec<f64>,
    /// Foot length at the best gains, m (left out of the JSON where every run failed).
    #[serde(skip_serializing_if = "crate::experiments::shard::is_failed")]
    pub best_foot_length: f64,
    /// Foot length at the grid's centre (the default gains: the paper's, eq. 26, for its
    /// robot), m (left out of the JSON where its run failed).
    #[serde(skip_serializing_if = "crate::experiments::shard::is_failed")]
    pub paper_foot_length: f64,
    /// Largest minus smallest foot length over the coarse grid, m (zero: the gains do not matter).
    pub coarse_spread: f64,
    /// Simulations run.
    pub runs: usize,
    /// Wall time, s.
    pub seconds: f64,
    /// One-gain-at-a-time curves around the optimum.
    pub curves: Vec<CurvePoint>,
}

/// The objective: the largest required foot length over the run (infinite if the run fails).
pub(crate) fn foot_objective<
    R,
    const NS: usize,
    const US: usize,
    const NF: usize,
    const UF: usize,
>(
    setup: &Setup<R, NS, US, NF, UF>,
    plant: &Hybrid<R, NS, US, NF, UF>,
    x0: &[f64],
    steps: usize,
    k: &[f64],
) -> f64
where
    R: Robot<NS, US, NF, UF>,
{
    let run = setup.run_with(plant, x0, steps, &setup.gains.with_k(k));
    if run.failure.is_some() || run.steps.len() < steps {
        return f64::INFINITY;
    }
    run.steps.iter().map(|s| s.foot_length).fold(0.0, f64::max)
}

/// The 3^m grid (m = `center.len()`) of `center ± step` (a value that would not be positive
/// is replaced by half the centre).
pub fn grid(center: &[f64], step: f64) -> Vec<Vec<f64>> {
    let vals = |c: f64| [c - step, c, c + step].map(|v| if v > 0.0 { v } else { c / 2.0 });
    let m = center.len() as u32;
    (0..3usize.pow(m))
        .map(|i| {
            let mut r = i;
            center
                .iter()
                .map(|&c| {
                    let v = vals(c)[r % 3];
                    r /= 3;
                    v
                })
                .collect()
        })
        .collect()
}

/// Largest number of stance coordinates the grid search takes (3^8 = 6561 runs per grid).
pub const MAX_TUNE_COORDINATES: usize = 4;

/// The gain search's settings and its three stages: a 3^2n grid at resolution `coarse`
/// around `center`, a 3^2n grid at `fine` around the best of the first, then one-gain-at-a-time
/// curves (±`half_width` in steps of `fine`) around the best of both. Each stage's points
/// follow from the foot lengths of the stages before it.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TuneSearch {
    /// The coarse grid's centre: k11 … k1n, k21 … k2n.
    pub center: Vec<f64>,
    /// Coarse grid resolution.
    pub coarse: f64,
    /// Fine grid resolution and the curves' step.
    pub fine: f64,
    /// Half width of the curves.
    pub half_width: f64,
}

/// The stages of [`TuneSearch`], in order.
pub const TUNE_STAGES: [&str; 3] = ["coarse", "fine", "curves"];

/// The point with the smallest value (the first of equals).
fn best_of(gs: &[Vec<f64>], vs: &[f64]) -> (Vec<f64>, f64) {
    let i = (0..vs.len())
        .min_by(|&a, &b| vs[a].total_cmp(&vs[b]))
        .expect("a grid has points");
    (gs[i].clone(), vs[i])
}

impl TuneSearch {
    /// The best of the two grids, from their foot lengths.
    fn best(&self, coarse: &[f64], fine: &[f64]) -> (Vec<f64>, f64) {
        let (b1, f1) = best_of(&grid(&self.center, self.coarse), coarse);
        let (b2, f2) = best_of(&grid(&b1, self.fine), fine);
        if f2 <= f1 {
            (b2, f2)
        } else {
            (b1, f1)
        }
    }

    /// The curves' points around `best`, each with the gain it varies.
    fn curve_points(&self, best: &[f64]) -> Vec<(usize, Vec<f64>)> {
        let n = (self.half_width / self.fine).round() as i64;
        let mut out = Vec::new();
        for j in 0..best.len() {
            for k in -n..=n {
                let mut g = best.to_vec();
                g[j] = best[j] + k as f64 * self.fine;
                if g[j] > 0.0 {
                    out.push((j, g));
                }
            }
        }
        out
    }

    /// The gains of stage `stage` (an index into [`TUNE_STAGES`]), given the foot lengths of
    /// every stage before it (`earlier.len() >= stage`).
    pub fn points(&self, stage: usize, earlier: &[Vec<f64>]) -> Vec<Vec<f64>> {
        match stage {
            0 => grid(&self.center, self.coarse),
            1 => grid(
                &best_of(&grid(&self.center, self.coarse), &earlier[0]).0,
                self.fine,
            ),
            _ => {
                let (best, _) = self.best(&earlier[0], &earlier[1]);
                self.curve_points(&best)
                    .into_iter()
                    .map(|(_, g)| g)
                    .collect()
            }
        }
    }

    /// The result from the three stages' foot lengths and the search's wall time.
    pub fn finish(&self, values: &[Vec<f64>], seconds: f64) -> Tune {
        let g1 = grid(&self.center, self.coarse);
        let v1 = &values[0];
        let finite: Vec<f64> = v1.iter().copied().filter(|v| v.is_finite()).collect();
        let coarse_spread = finite.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
            - finite.iter().cloned().fold(f64::INFINITY, f64::min);
        let paper_foot_length = v1[g1.iter().position(|g| *g == self.center).unwrap()];
        let (best, best_f) = self.best(&values[0], &values[1]);
        let curves = self
            .curve_points(&best)
            .iter()
            .zip(&values[2])
            .map(|((j, g), v)| CurvePoint {
                gain: *j,
                value: g[*j],
                foot_length: *v,
            })
            .collect();
        Tune {
            best_gains: best,
            best_foot_length: best_f,
            paper_foot_length,
            coarse_spread,
            runs: values.iter().map(Vec::len).sum(),
            seconds,
            curves,
        }
    }
}

/// The foot lengths at the `points` that `shard` owns, as (index, foot length, seconds), run in
/// parallel from the first start of the deviation's direction (for `random`, its first sample).
pub fn tune_stage<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    setup: &Setup<R, NS, US, NF, UF>,
    deviation: f64,
    steps: usize,
    points: &[Vec<f64>],
    shard: crate::experiments::shard::Shard,
    progress: &(dyn Fn(u64) + Sync),
) -> Vec<(usize, f64, f64)>
where
    R: Robot<NS, US, NF, UF>,
{
    use rayon::prelude::*;
    let plant = setup.plant();
    let x0 = deviated_starts(&setup.gait.x, deviation, &setup.direction).remove(0);
    let owned: Vec<usize> = (0..points.len()).filter(|i| shard.owns(*i)).collect();
    owned
        .par_iter()
        .map(|&i| {
            let t0 = std::time::Instant::now();
            let v = foot_objective(setup, &plant, &x0, steps, &points[i]);
            progress(1);
            (i, v, t0.elapsed().as_secs_f64())
        })
        .collect()
}

/// The paper's search ([`TuneSearch`] around the setup's gains), every stage on this machine.
pub fn tune<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    setup: &Setup<R, NS, US, NF, UF>,
    deviation: f64,
    steps: usize,
    coarse: f64,
    fine: f64,
    half_width: f64,
    progress: &(dyn Fn(u64) + Sync),
) -> Tune
where
    R: Robot<NS, US, NF, UF>,
{
    let t0 = std::time::Instant::now();
    let search = TuneSearch {
        center: setup.gains.k(),
        coarse,
        fine,
        half_width,
    };
    let mut values: Vec<Vec<f64>> = Vec::new();
    for stage in 0..TUNE_STAGES.len() {
        let points = search.points(stage, &values);
        let done = tune_stage(
            setup,
            deviation,
            steps,
            &points,
            crate::experiments::shard::Shard::WHOLE,
            progress,
        );
        values.push(done.into_iter().map(|(_, v, _)| v).collect());
    }
    search.finish(&values, t0.elapsed().as_secs_f64())
}

/// The gains' names: k11 … k1n, k21 … k2n.
pub fn gain_names(n: usize) -> Vec<String> {
    (1..=2)
        .flat_map(|i| (1..=n).map(move |j| format!("k{i}{j}")))
        .collect()
}

/// Most steps one controlled run may take (as `stride simulate` and `stride lqr`).
pub const MAX_STEPS: usize = 10_000;

/// The stance a `--push` or `--kick` acts in: `given` (default 1) must be a whole number from
/// 1 to the run's `steps`, else nothing would act and the run would say nothing of it.
fn stance_number(given: Option<f64>, steps: usize, flag: &str) -> Result<usize, ExperimentError> {
    let s = given.unwrap_or(1.0);
    if !(s.fract() == 0.0 && s >= 1.0 && s <= steps as f64) {
        return Err(ExperimentError::StanceNumber {
            flag: flag.into(),
            steps,
            got: s,
        });
    }
    Ok(s as usize)
}

/// One stance sample of an [`FtcRun`]: a [`crate::control::ftc::StanceSample`] with its
/// vectors as lists.
#[derive(Clone, Debug, PartialEq)]
pub struct SampleRow {
    /// Step number.
    pub step: usize,
    /// Time from the stance start, s.
    pub t: f64,
    /// q̃.
    pub q_err: Vec<f64>,
    /// q̃̇.
    pub qd_err: Vec<f64>,
    /// u, in the stance's `INPUTS` order.
    pub u: Vec<f64>,
    /// Normal force, N.
    pub normal: f64,
    /// Tangential force, N.
    pub tangential: f64,
    /// ZMP relative to the ankle, m (NaN where N is below the threshold).
    pub zmp: f64,
}

/// A [`ControlledRun`] with no type parameters ([`FtcExperiments::ftc_runs`]).
#[derive(Clone, Debug, PartialEq)]
pub struct FtcRun {
    /// One report per completed step.
    pub steps: Vec<crate::control::ftc::StanceReport>,
    /// Stance samples of every step.
    pub samples: Vec<SampleRow>,
    /// What ended the run early.
    pub failure: Option<crate::sim::hybrid::Failure>,
    /// ‖x_0 − x*‖.
    pub start_error_norm: f64,
}

impl<const NS: usize, const US: usize> From<ControlledRun<NS, US>> for FtcRun {
    fn from(r: ControlledRun<NS, US>) -> FtcRun {
        let list = |v: &[f64]| v.to_vec();
        FtcRun {
            steps: r.steps,
            samples: r
                .samples
                .iter()
                .map(|x| SampleRow {
                    step: x.step,
                    t: x.t,
                    q_err: list(x.q_err.as_slice()),
                    qd_err: list(x.qd_err.as_slice()),
                    u: list(x.u.as_slice()),
                    normal: x.normal,
                    tangential: x.tangential,
                    zmp: x.zmp,
                })
                .collect(),
            failure: r.failure,
            start_error_norm: r.start_error_norm,
        }
    }
}

/// A finite-time-controlled [`Setup`] of one robot behind an object-safe trait: what the
/// threshold and the gain search ask of it (implemented for every robot's [`Setup`]).
pub trait FtcExperiments: Sync {
    /// The foot length, m.
    fn foot(&self) -> f64;
    /// The gait the controller tracks.
    fn gait(&self) -> &Gait;
    /// The deviation's direction.
    fn direction(&self) -> &Direction;
    /// Whether `stride ftc` lets a run go on when the contact is lost.
    fn ignore_contact(&self) -> bool;
    /// The names of the stance coordinates and of the stance inputs.
    fn stance_names(&self) -> (Vec<&'static str>, Vec<&'static str>);
    /// The JSON of one stance report ([`Setup::report_json`]).
    fn report_json(&self, r: &crate::control::ftc::StanceReport) -> serde_json::Value;
    /// The runs of `stride ftc`: from each start at `deviation` along the direction, `steps`
    /// steps, each ending at the first stance whose report says it failed (the ZMP off the
    /// foot or, unless the contact is ignored, the contact lost): no steps past that are
    /// computed.
    fn ftc_runs(&mut self, deviation: f64, steps: usize) -> Vec<FtcRun>;
    /// The number of stance coordinates (the gains' `2 ×` it).
    fn stance_coordinates(&self) -> usize;
    /// The controller's gains.
    fn gains(&self) -> &Gains;
    /// The JSON `settings` echo ([`Setup::settings`]).
    fn settings(&self, deviation: f64, plant_overrides: &[(String, f64)]) -> serde_json::Value;
    /// [`threshold`] on this setup, the sweep `(max, step, resolution)`.
    fn threshold(
        &self,
        foot: f64,
        steps: usize,
        sweep: (f64, f64, f64),
        progress: &(dyn Fn(usize) + Sync),
    ) -> Threshold;
    /// [`threshold_sweep`] on this setup.
    fn threshold_sweep(
        &self,
        search: &ThresholdSearch,
        shard: crate::experiments::shard::Shard,
        progress: &(dyn Fn(usize) + Sync),
    ) -> Vec<(usize, SweepRow, f64)>;
    /// [`refine`] on this setup.
    fn refine(
        &self,
        search: &ThresholdSearch,
        sweep: &[SweepRow],
        progress: &(dyn Fn(usize) + Sync),
    ) -> Refinement;
    /// [`tune`] on this setup: the runs `(deviation, steps)`, the grids of resolutions
    /// `(coarse, fine)` and the curves of half width `half_width`.
    fn tune(
        &self,
        runs: (f64, usize),
        grids: (f64, f64, f64),
        progress: &(dyn Fn(u64) + Sync),
    ) -> Tune;
    /// [`tune_stage`] on this setup, the runs `(deviation, steps)`.
    fn tune_stage(
        &self,
        runs: (f64, usize),
        points: &[Vec<f64>],
        shard: crate::experiments::shard::Shard,
        progress: &(dyn Fn(u64) + Sync),
    ) -> Vec<(usize, f64, f64)>;
}

impl<R, const NS: usize, const US: usize, const NF: usize, const UF: usize> FtcExperiments
    for Setup<R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    fn foot(&self) -> f64 {
        self.foot
    }
    fn gait(&self) -> &Gait {
        &self.gait
    }
    fn direction(&self) -> &Direction {
        &self.direction
    }
    fn ignore_contact(&self) -> bool {
        self.ignore_contact
    }
    fn stance_names(&self) -> (Vec<&'static str>, Vec<&'static str>) {
        (R::Stance::COORDINATES.to_vec(), R::Stance::INPUTS.to_vec())
    }
    fn report_json(&self, r: &crate::control::ftc::StanceReport) -> serde_json::Value {
        Setup::report_json(self, r)
    }
    fn ftc_runs(&mut self, deviation: f64, steps: usize) -> Vec<FtcRun> {
        self.zmp.stop_outside_foot = Some((self.foot, !self.ignore_contact));
        let plant = self.plant();
        deviated_starts(&self.gait.x, deviation, &self.direction)
            .iter()
            .map(|x0| FtcRun::from(self.run(&plant, x0, steps)))
            .collect()
    }
    fn stance_coordinates(&self) -> usize {
        NS
    }
    fn gains(&self) -> &Gains {
        &self.gains
    }
    fn settings(&self, deviation: f64, plant_overrides: &[(String, f64)]) -> serde_json::Value {
        Setup::settings(self, deviation, plant_overrides)
    }
    fn threshold(
        &self,
        foot: f64,
        steps: usize,
        (max, step, resolution): (f64, f64, f64),
        progress: &(dyn Fn(usize) + Sync),
    ) -> Threshold {
        threshold(self, foot, steps, max, step, resolution, progress)
    }
    fn threshold_sweep(
        &self,
        search: &ThresholdSearch,
        shard: crate::experiments::shard::Shard,
        progress: &(dyn Fn(usize) + Sync),
    ) -> Vec<(usize, SweepRow, f64)> {
        threshold_sweep(self, search, shard, progress)
    }
    fn refine(
        &self,
        search: &ThresholdSearch,
        sweep: &[SweepRow],
        progress: &(dyn Fn(usize) + Sync),
    ) -> Refinement {
        refine(self, search, sweep, progress)
    }
    fn tune(
        &self,
        (deviation, steps): (f64, usize),
        (coarse, fine, half_width): (f64, f64, f64),
        progress: &(dyn Fn(u64) + Sync),
    ) -> Tune {
        tune(self, deviation, steps, coarse, fine, half_width, progress)
    }
    fn tune_stage(
        &self,
        (deviation, steps): (f64, usize),
        points: &[Vec<f64>],
        shard: crate::experiments::shard::Shard,
        progress: &(dyn Fn(u64) + Sync),
    ) -> Vec<(usize, f64, f64)> {
        tune_stage(self, deviation, steps, points, shard, progress)
    }
}
