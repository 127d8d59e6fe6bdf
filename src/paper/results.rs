//! The typed results of `stride reproduce`: [`Results`], one struct per section (model, gait,
//! gait family, passive run, finite-time cases, threshold, gain search, LQR, regions, the
//! paper's figures, the files written, timing). `results.json` is its serialization; `report.md`
//! is rendered from it ([`crate::paper::report::render`]); `stride reproduce --only` loads it back
//! with serde, so a missing or renamed field is an error that names the field, never a blank.
//!
//! [`Traces`] (`traces.json`) holds the time series the figures draw and `results.json` does
//! not: the first stances of the three cases, the phase-diagram curves and the passive q1(t).
//!
//! Records that the library hands over as typed values are held as they are (failures, LQR
//! steps) or converted field by field with `From` (passive steps, sweep rows, curve points).
//! The settings echoes that the library writes as JSON
//! (the same `settings` as the individual commands print) are typed in the fields the report
//! reads; their other fields are kept as they are in `rest`.

use serde::{de::DeserializeOwned, Deserialize, Serialize};
use serde_json::Value;
use std::collections::BTreeMap;

/// Fields of a settings echo that the report does not read, kept as the command wrote them.
pub type Rest = BTreeMap<String, Value>;

/// A curve in pieces: each piece is a run of (x, y) points; a line breaks between pieces.
pub type Pieces = Vec<Vec<[f64; 2]>>;

/// A number that is finite, or `None` (a failed run's infinite objective, a NaN): JSON `null`.
pub fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

/// Everything `stride reproduce` computed (`results.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Results {
    /// The stride version that computed it.
    pub stride_version: String,
    /// Whether this was the `--quick` run.
    pub quick: bool,
    /// The robot.
    pub model: ModelSection,
    /// The default gait.
    pub gait: GaitRecord,
    /// The family of passive gaits through it.
    pub gait_family: FamilySection,
    /// The passive run from a small deviation.
    pub passive: PassiveSection,
    /// The finite-time controller from 1 %, 4 % and 8 %.
    pub ftc: FtcSection,
    /// The cases with one setting changed at a time.
    pub sensitivity: super::sensitivity::SensitivitySection,
    /// The deviation threshold for a 30 cm foot.
    pub threshold: ThresholdSection,
    /// The gain search (Fig. 2).
    pub tune: TuneSection,
    /// The event-based LQR; absent for a robot whose section map it cannot stabilize.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lqr: Option<LqrSection>,
    /// Regions of attraction of both controllers; absent with the LQR.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lqr_region: Option<RegionSection>,
    /// Why the LQR sections are absent (the design's refusal), if they are.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lqr_skipped: Option<String>,
    /// The regions of the three stance controllers on real feet (`stride regions`).
    pub regions: RegionsSection,
    /// Which spring stiffness gives a passive gait at the paper's speed (`stride design`);
    /// absent for a model without a parameter `k`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub design_map: Option<DesignMapSection>,
    /// The finite-time experiments again on an active gait (`stride reproduce --active-gait`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub active: Option<ActiveSection>,
    /// The paper's numbers.
    pub paper: Paper,
    /// The figures written.
    pub figures: Vec<FigureEntry>,
    /// The animations written.
    pub animations: Vec<AnimationEntry>,
    /// Wall times.
    pub timing: Timing,
}

/// A named number (a parameter and its value).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NamedValue {
    /// Name.
    pub name: String,
    /// Value.
    pub value: f64,
}

/// The robot.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelSection {
    /// Model name.
    pub name: String,
    /// Its model file.
    pub file: String,
    /// Parameters at their defaults.
    pub params: BTreeMap<String, f64>,
    /// kg.
    pub total_mass: f64,
    /// N.
    pub weight: f64,
    /// The model error of the gain search (the simulated robot's parameters that differ).
    pub model_error: Vec<NamedValue>,
}

/// A Floquet multiplier.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Complex {
    /// Real part.
    pub re: f64,
    /// Imaginary part.
    pub im: f64,
}

/// A gait (the fields of `stride gait --json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GaitRecord {
    /// m/s.
    pub speed: f64,
    /// The fixed point, keyed by the section state's component names.
    pub fixed_point: BTreeMap<String, f64>,
    /// Residual of the fixed-point equation.
    pub residual: f64,
    /// s.
    pub stance_duration: f64,
    /// s.
    pub flight_duration: f64,
    /// m.
    pub step_length: f64,
    /// Total energy at the start of the step, J.
    pub energy: f64,
    /// Smallest spring coordinate over the stance, m (absent for a robot without a spring).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_leg_length: Option<f64>,
    /// N.
    pub min_normal_force: f64,
    /// The smallest normal force is at least −1 % of the weight.
    pub contact_feasible: bool,
    /// Floquet multipliers.
    pub multipliers: Vec<Complex>,
    /// Largest modulus.
    pub max_abs_multiplier: f64,
    /// Newton iterations.
    pub iterations: usize,
    /// The Floquet modes of `∂P/∂x` at the fixed point, largest modulus first (filled by
    /// [`GaitRecord::with_floquet_modes`], as `stride gait --json` does; absent when empty).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub floquet_modes: Vec<crate::numerics::floquet::FloquetMode>,
    /// Why the Floquet modes could not be computed, where they were asked for and failed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub floquet_error: Option<crate::numerics::floquet::FloquetError>,
}

impl GaitRecord {
    /// The record with the Floquet modes of the gait's Jacobian (or why there are none).
    pub fn with_floquet_modes(mut self, g: &crate::gaits::poincare::Gait) -> GaitRecord {
        match crate::numerics::floquet::floquet_modes(&g.jacobian) {
            Ok(modes) => self.floquet_modes = modes,
            Err(e) => self.floquet_error = Some(e),
        }
        self
    }

    /// A gait's record, its fixed point keyed by `names`; `weight` decides `contact_feasible`.
    pub fn new(g: &crate::gaits::poincare::Gait, names: &[String], weight: f64) -> GaitRecord {
        GaitRecord {
            speed: g.step.speed,
            fixed_point: names.iter().cloned().zip(g.x.iter().copied()).collect(),
            residual: g.residual,
            stance_duration: g.step.stance_duration,
            flight_duration: g.step.flight_duration,
            step_length: g.step.step_length,
            energy: g.step.energy_start,
            min_leg_length: finite(g.step.min_leg_length),
            min_normal_force: g.step.min_normal_force,
            contact_feasible: g.step.min_normal_force >= -0.01 * weight,
            multipliers: g
                .multipliers
                .iter()
                .map(|&(re, im)| Complex { re, im })
                .collect(),
            max_abs_multiplier: g.max_abs_multiplier,
            iterations: g.iterations,
            floquet_modes: Vec::new(),
            floquet_error: None,
        }
    }
}

/// The gait family.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FamilySection {
    /// Slowest and fastest speed found, m/s.
    pub range: [f64; 2],
    /// Why the family ends at its slow end.
    pub low_end: String,
    /// Why it ends at its fast end.
    pub high_end: String,
    /// Continuation step in speed, m/s.
    pub dv: f64,
    /// The gaits, slowest first.
    pub gaits: Vec<GaitRecord>,
}

/// Why a run failed: the simulator's [`crate::sim::hybrid::Failure`] (`kind`, the time, and
/// the variant's other fields).
pub type FailureRecord = crate::sim::hybrid::Failure;

/// The name of a family end as `results.json` spells it (its serde name).
pub fn family_end(end: crate::gaits::poincare::FamilyEnd) -> String {
    use crate::gaits::poincare::FamilyEnd as E;
    match end {
        E::FlightVanishes => "flight_vanishes",
        E::LegCollapses => "leg_collapses",
        E::ContactLost => "contact_lost",
        E::Stalled => "stalled",
    }
    .to_string()
}

/// One passive step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PassiveStep {
    /// From 1.
    pub step: usize,
    /// Section state at the touchdown that ends it.
    pub touchdown_state: Vec<f64>,
    /// ‖x_k − x*‖.
    pub error_norm: f64,
    /// s.
    pub stance_duration: f64,
    /// s.
    pub flight_duration: f64,
    /// m.
    pub step_length: f64,
}

impl From<&crate::gaits::passive_run::StepRecord> for PassiveStep {
    fn from(s: &crate::gaits::passive_run::StepRecord) -> PassiveStep {
        PassiveStep {
            step: s.step,
            touchdown_state: s.touchdown_state.clone(),
            error_norm: s.error_norm,
            stance_duration: s.stance_duration,
            flight_duration: s.flight_duration,
            step_length: s.step_length,
        }
    }
}

/// The passive run from a small deviation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PassiveSection {
    /// Deviation (fraction).
    pub deviation: f64,
    /// ‖x_0 − x*‖.
    pub start_error_norm: f64,
    /// Completed steps.
    pub steps: Vec<PassiveStep>,
    /// How it ended.
    pub failure: Option<FailureRecord>,
    /// Number of completed steps.
    pub steps_completed: usize,
    /// Ratio of successive touchdown errors.
    pub growth_per_step: Vec<f64>,
}

/// The finite-time controller's settings echo (as `stride ftc --json` prints it).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ControllerSettings {
    /// Model name.
    pub model: String,
    /// Gait speed, m/s.
    pub speed: f64,
    /// A = diag(a_diag).
    pub a_diag: Vec<f64>,
    /// γ.
    pub gamma: f64,
    /// T_cs, s.
    pub t_cs: f64,
    /// T_cs as a fraction of the stance.
    pub t_cs_fraction: f64,
    /// K1 = diag(k1).
    pub k1: Vec<f64>,
    /// K2 = diag(k2).
    pub k2: Vec<f64>,
    /// The cubic v(t).
    pub cubic: String,
    /// sig^γ is linear inside |s| < sig_epsilon.
    pub sig_epsilon: f64,
    /// The integrator choice (`auto`, `dp5`, `dop853`).
    pub integrator: String,
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance.
    pub atol: f64,
    /// Event tolerance.
    pub event_tol: f64,
    /// The simulated robot's parameters that differ from the controller's model.
    pub plant_params: Vec<NamedValue>,
    /// The ZMP counts where N is at least this fraction of the weight.
    pub zmp_min_normal: f64,
    /// The contact counts as feasible while N ≥ −this fraction of the weight.
    pub contact_tolerance: f64,
    /// Foot length, m.
    pub foot: f64,
    /// Contact not checked.
    pub ignore_contact: bool,
    /// The other fields (direction, deviation, push, kick).
    #[serde(flatten)]
    pub rest: Rest,
}

/// The finite-time controller's cases and threshold on an active gait (an optimal gait of
/// `stride optimize`, tracked with its schedule as the law's feedforward).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ActiveSection {
    /// Forward speed of the gait under its schedule, m/s.
    pub speed: f64,
    /// Stance duration, s.
    pub stance_duration: f64,
    /// Flight duration, s.
    pub flight_duration: f64,
    /// Largest |u| of each stance input's schedule (its nodes), by input name.
    pub peak_schedule: BTreeMap<String, f64>,
    /// The finite-time controller from 1 %, 4 % and 8 %.
    pub ftc: FtcSection,
    /// The deviation threshold for a 30 cm foot.
    pub threshold: ThresholdSection,
    /// The LQR's region about the active gait (absent where it cannot be designed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lqr_region: Option<RegionSection>,
    /// Why there is no LQR about the active gait.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lqr_skipped: Option<String>,
    /// The three stance controllers' regions about the active gait.
    pub regions: RegionsSection,
}

/// The settings of the three controlled cases.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FtcSettings {
    /// Steps per case.
    pub steps: usize,
    /// The cases' deviations.
    pub deviation: Vec<f64>,
    /// The controller's settings.
    #[serde(flatten)]
    pub controller: ControllerSettings,
}

/// One controlled stance (the fields of `stride ftc --json`'s steps).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FtcStep {
    /// From 1.
    pub step: usize,
    /// The error reached zero by T_cs.
    pub converged: bool,
    /// ‖x_k − x*‖ at the touchdown that ends the step.
    pub touchdown_error_norm: f64,
    /// The ZMP left the model's foot in this stance.
    pub zmp_left_foot: bool,
    /// The other fields (ZMP range, foot length, peak inputs, forces, errors).
    #[serde(flatten)]
    pub rest: Rest,
}

/// The first stance of a case, the numbers the paper gives.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FirstStance {
    /// m, relative to the ankle.
    pub zmp_min: f64,
    /// m.
    pub zmp_max: f64,
    /// Required foot length, m.
    pub foot_length: f64,
    /// N.
    pub min_normal_force: f64,
    /// N ≥ −1 % of the weight throughout.
    pub contact_feasible: bool,
    /// Peak |input| per stance input (`max_abs_<name>`), N m or N.
    #[serde(flatten)]
    pub peak_inputs: BTreeMap<String, f64>,
}

/// One controlled case.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FtcCase {
    /// Deviation (fraction).
    pub deviation: f64,
    /// ‖x_0 − x*‖.
    pub start_error_norm: f64,
    /// Every stance (the run goes on after the ZMP leaves the foot).
    pub steps: Vec<FtcStep>,
    /// How the run ended early, if it did.
    pub failure: Option<FailureRecord>,
    /// Completed steps.
    pub steps_completed: usize,
    /// The first step whose ZMP left the foot.
    pub first_zmp_left_foot_step: Option<usize>,
    /// Every stance converged by T_cs.
    pub all_converged: bool,
    /// The last touchdown error.
    pub final_touchdown_error_norm: Option<f64>,
    /// The first stance.
    pub first_stance: Option<FirstStance>,
}

/// The controlled cases.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FtcSection {
    /// Settings.
    pub settings: FtcSettings,
    /// 1 %, 4 %, 8 %.
    pub cases: Vec<FtcCase>,
}

/// One row of the threshold sweep.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepRecord {
    /// Deviation (fraction).
    pub deviation: f64,
    /// Required foot length, m (`None`: the run failed).
    pub foot_length: Option<f64>,
    /// Contact feasible in every stance.
    pub contact_feasible: bool,
}

impl From<&crate::experiments::controlled::SweepRow> for SweepRecord {
    fn from(r: &crate::experiments::controlled::SweepRow) -> SweepRecord {
        SweepRecord {
            deviation: r.deviation,
            foot_length: finite(r.foot_length),
            contact_feasible: r.contact_feasible,
        }
    }
}

/// The threshold's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ThresholdSettings {
    /// Sweep step (fraction).
    pub sweep_step: f64,
    /// Bisection resolution (fraction).
    pub resolution: f64,
    /// Steps per run.
    pub steps: usize,
    /// The controller's settings.
    #[serde(flatten)]
    pub controller: ControllerSettings,
}

/// The deviation threshold for a 30 cm foot.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ThresholdSection {
    /// Largest deviation whose required foot length fits the foot (fraction).
    pub threshold: f64,
    /// The same with a feasible contact.
    pub threshold_contact_feasible: f64,
    /// The spline estimate before bisection.
    pub spline_estimate: f64,
    /// The sweep.
    pub sweep: Vec<SweepRecord>,
    /// Simulations run.
    pub runs: usize,
    /// Wall time, s.
    pub seconds: f64,
    /// Settings.
    pub settings: ThresholdSettings,
}

/// One point of a one-gain curve.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CurveRecord {
    /// Which gain (0..n: k11..k1n, n..2n: k21..k2n).
    pub gain: usize,
    /// Its value.
    pub value: f64,
    /// Required foot length, m (`None`: the run failed).
    pub foot_length: Option<f64>,
}

impl From<&crate::experiments::controlled::CurvePoint> for CurveRecord {
    fn from(c: &crate::experiments::controlled::CurvePoint) -> CurveRecord {
        CurveRecord {
            gain: c.gain,
            value: c.value,
            foot_length: finite(c.foot_length),
        }
    }
}

/// The gain search.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TuneSection {
    /// The best gains found.
    pub best_gains: Vec<f64>,
    /// Foot length there, m.
    pub best_foot_length: f64,
    /// Foot length at the default gains, m (`None`: not on the searched points, or failed).
    pub paper_foot_length: Option<f64>,
    /// Largest minus smallest foot length over the coarse grid (curves in `--quick`), m.
    pub coarse_spread: f64,
    /// Simulations run.
    pub runs: usize,
    /// Wall time, s.
    pub seconds: f64,
    /// One-gain curves under the model error.
    pub curves: Vec<CurveRecord>,
    /// The spread is zero: the gains do not matter.
    pub flat: bool,
    /// How the search ran.
    pub mode: String,
    /// Settings (with the model error as `plant_params`).
    pub settings: ControllerSettings,
    /// The same curves with the exact model.
    pub exact_curves: Vec<CurveRecord>,
    /// Their spread, m.
    pub exact_spread: f64,
}

/// The LQR's settings echo (as `stride lqr --json` prints it).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LqrSettingsRecord {
    /// Q = diag(q).
    pub q: Vec<f64>,
    /// R = diag(r).
    pub r: Vec<f64>,
    /// How A and B were computed (`variational` or `central_differences`; absent in results
    /// written before the variational equations).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub linearization: Option<String>,
    /// The other fields.
    #[serde(flatten)]
    pub rest: Rest,
}

/// How the design treats the gait family's unit multiplier.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UnitMultiplier {
    /// e.g. `full`.
    pub handling: String,
    /// The other fields.
    #[serde(flatten)]
    pub rest: Rest,
}

/// The LQR design.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LqrDesign {
    /// Gain rows.
    pub k: Vec<Vec<f64>>,
    /// Of A − B K.
    pub closed_loop_spectral_radius: f64,
    /// The unit multiplier.
    pub unit_multiplier: UnitMultiplier,
    /// The other fields (A, B, eigenvalues, DARE residual).
    #[serde(flatten)]
    pub rest: Rest,
}

/// One LQR step: the library's [`crate::control::lqr::LqrStep`].
pub type LqrStepRecord = crate::control::lqr::LqrStep;

/// An LQR case with the contact enforced (the fields of `stride lqr --json`, less the design).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LqrCase {
    /// Deviation (fraction).
    pub deviation: f64,
    /// ‖x_0 − x*‖.
    pub start_error_norm: f64,
    /// The last touchdown error (the start's if no step completed).
    pub final_error_norm: f64,
    /// Completed steps.
    pub steps: Vec<LqrStepRecord>,
    /// How it ended early.
    pub failure: Option<FailureRecord>,
    /// The parameters of the failing step.
    pub failed_u: Option<Vec<f64>>,
    /// Settings.
    pub settings: LqrSettingsRecord,
    /// The other fields (start, fixed point, u names).
    #[serde(flatten)]
    pub rest: Rest,
}

/// An LQR case with the contact not enforced (the ground may pull), as Fig. 15 shows them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LqrFreeCase {
    /// Deviation (fraction).
    pub deviation: f64,
    /// ‖x_0 − x*‖.
    pub start_error_norm: f64,
    /// Completed steps.
    pub steps: Vec<LqrStepRecord>,
    /// How it ended early.
    pub failure: Option<FailureRecord>,
    /// The parameters of the failing step.
    pub failed_u: Option<Vec<f64>>,
    /// The last touchdown error.
    pub final_error_norm: f64,
    /// Completed steps.
    pub steps_completed: usize,
    /// Smallest normal force over the completed stances, N (`None`: no stance completed).
    pub min_normal_force: Option<f64>,
}

/// The LQR section.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LqrSection {
    /// The design.
    pub design: LqrDesign,
    /// Settings.
    pub settings: LqrSettingsRecord,
    /// Names of the parameters u.
    pub u_names: Vec<String>,
    /// 1 %, 4 %, 8 %, contact enforced.
    pub cases: Vec<LqrCase>,
    /// The same, contact not enforced.
    pub cases_contact_not_enforced: Vec<LqrFreeCase>,
}

/// The region bisection's options.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RegionOptionsRecord {
    /// Largest deviation tried.
    pub max_deviation: f64,
    /// Bisection resolution.
    pub resolution: f64,
    /// A run comes back if its last touchdown error is at most this fraction of its first.
    pub return_ratio: f64,
    /// Steps per trial.
    pub steps: usize,
}

/// The region's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RegionSettings {
    /// The bisection's options.
    pub region: RegionOptionsRecord,
    /// The other fields (the LQR's settings, the finite-time controller's).
    #[serde(flatten)]
    pub rest: Rest,
}

/// One trial of a bisection.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Trial {
    /// Deviation (fraction).
    pub deviation: f64,
    /// The last touchdown error (`None`: no step completed).
    pub final_error_norm: Option<f64>,
    /// Why it did not come back.
    pub reason: Option<String>,
    /// It came back.
    pub returned: bool,
    /// Completed steps.
    pub steps_completed: usize,
}

/// The regions of the three stance controllers (the finite-time law, the constrained QP
/// controller, the LQR): `stride regions --json`, with its cost.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RegionsSection {
    /// The measurement.
    pub regions: crate::experiments::regions::Regions,
    /// Its wall time, s.
    pub seconds: f64,
    /// The command that measures the same (`--quick` measures fewer sizes and directions).
    pub command: String,
}

/// The passive family's speeds against one parameter at the paper's target speed: the answer
/// of `stride design` over a grid, with its cost.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DesignMapSection {
    /// The command that computes the same.
    pub command: String,
    /// The target speed, m/s.
    pub target_speed: f64,
    /// The free parameter.
    pub free: String,
    /// Its unit.
    pub unit: String,
    /// One per grid value, in order.
    pub points: Vec<DesignMapPoint>,
    /// The fastest speed any family (or family branching off one) reached, m/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fastest_speed: Option<f64>,
    /// Where.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fastest_at: Option<f64>,
    /// Wall time, s.
    pub seconds: f64,
}

/// One grid value of the design map.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DesignMapPoint {
    /// The parameter's value.
    pub value: f64,
    /// Slowest and fastest speed of the family found, m/s (absent if none was found).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range: Option<[f64; 2]>,
    /// Why it ends at the slow end and at the fast end.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ends: Option<[String; 2]>,
    /// Whether a gait at the target speed was found.
    pub gait_at_target: bool,
    /// Speed ranges of the other families the one search found (branch points, symmetric
    /// seeds), m/s.
    pub branches: Vec<[f64; 2]>,
}

/// Regions of attraction (the fields of `stride lqr-region --json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RegionSection {
    /// Settings.
    pub settings: RegionSettings,
    /// The LQR's region (fraction).
    pub region: f64,
    /// The smallest deviation where it failed.
    pub fails_at: Option<f64>,
    /// Of the LQR design.
    pub closed_loop_spectral_radius: f64,
    /// The LQR's trials.
    pub trials: Vec<Trial>,
    /// The finite-time controller's region, ankle torque unlimited (absent if it does not apply).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ftc_region: Option<f64>,
    /// Where it failed (`None`: no failure found up to the largest deviation tried).
    #[serde(default)]
    pub ftc_fails_at: Option<f64>,
    /// Its trials.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub ftc_trials: Vec<Trial>,
    /// The finite-time controller's region with the ZMP on the foot and N > 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ftc_region_feasible: Option<f64>,
    /// Where it failed.
    #[serde(default)]
    pub ftc_feasible_fails_at: Option<f64>,
    /// Its trials.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub ftc_feasible_trials: Vec<Trial>,
    /// Why the finite-time controller does not apply, if it does not.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ftc_error: Option<String>,
    /// The other fields (gain rows, unit multiplier).
    #[serde(flatten)]
    pub rest: Rest,
}

/// A number per deviation case, keyed as in the paper ("1", "4", "8" %).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PerCase {
    /// 1 %.
    #[serde(rename = "1")]
    pub p1: f64,
    /// 4 %.
    #[serde(rename = "4")]
    pub p4: f64,
    /// 8 %.
    #[serde(rename = "8")]
    pub p8: f64,
}

impl PerCase {
    /// The three values in case order.
    pub fn values(&self) -> [f64; 3] {
        [self.p1, self.p4, self.p8]
    }
}

/// A peak per case; at 8 % the paper gives an upper bound only.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PerCaseBound {
    /// The values.
    #[serde(flatten)]
    pub values: PerCase,
    /// What the 8 % value means.
    #[serde(rename = "8_note")]
    pub note_8: String,
}

/// The paper's reported numbers (its section 4: Figs. 5, 6, 9, 10, 13, 14, eq. 26, Table 3).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Paper {
    /// m/s.
    pub gait_speed: f64,
    /// Required foot length per case, m.
    pub foot_length: PerCase,
    /// Peak torque per case, N m.
    pub max_torque: PerCaseBound,
    /// Peak leg force per case, N.
    pub max_force: PerCaseBound,
    /// Foot length at the optimal gains, m.
    pub optimal_foot_length: f64,
    /// k11..k23.
    pub optimal_gains: Vec<f64>,
    /// Threshold for a 30 cm foot (fraction).
    pub threshold_30cm: f64,
    /// The LQR's region (fraction).
    pub lqr_region: f64,
    /// What the paper says of it.
    pub lqr_region_note: String,
    /// Where these come from.
    pub source: String,
}

/// A figure written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FigureEntry {
    /// File stem.
    pub stem: String,
    /// `stem.svg`.
    pub svg: String,
    /// `stem.png`.
    pub png: String,
    /// Heading in the report.
    pub title: String,
    /// Caption in the report.
    pub caption: String,
}

/// An animation written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AnimationEntry {
    /// File name.
    pub file: String,
    /// Link text.
    pub title: String,
}

/// Wall time of one part.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TimingPart {
    /// Name.
    pub part: String,
    /// s.
    pub seconds: f64,
}

/// Wall times.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Per part.
    pub parts: Vec<TimingPart>,
    /// Up to the writing of results.json, s.
    pub seconds_before_report: f64,
}

/// The first stance of one controlled case, sampled (Figs. 3–14).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CaseTrace {
    /// Time from touchdown, s.
    pub t: Vec<f64>,
    /// Position error per sample, one entry per stance coordinate.
    pub q_err: Vec<Vec<f64>>,
    /// Velocity error per sample.
    pub qd_err: Vec<Vec<f64>>,
    /// Inputs per sample.
    pub u: Vec<Vec<f64>>,
    /// (t, ZMP relative to the ankle) where N is large enough to count, m.
    pub zmp: Pieces,
    /// Normal force per sample, N.
    pub normal: Vec<f64>,
}

/// The time series the figures draw (`traces.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Traces {
    /// Stance coordinate names.
    pub coordinates: Vec<String>,
    /// Stance input names.
    pub inputs: Vec<String>,
    /// The finite-time controller's first stances, 1 %, 4 %, 8 %.
    pub cases: Vec<CaseTrace>,
    /// (q1, q̇1) of the LQR runs (contact not enforced), 10 steps, broken at touchdowns.
    pub lqr_phase: Vec<Pieces>,
    /// (q1, q̇1) of the finite-time runs.
    pub ftc_phase: Vec<Pieces>,
    /// (q1, q̇1) of one period of the passive gait.
    pub passive_phase: Pieces,
    /// (t, q1) of the deviated passive run.
    pub passive_q1: Pieces,
    /// (t, q1) of the periodic gait over the same time.
    pub gait_q1: Pieces,
    /// The finite-time controller's first stances on the active gait (`--active-gait`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub active_cases: Vec<CaseTrace>,
}

/// Reads a saved file of `stride reproduce` (`results.json`, `traces.json`) back, typed.
pub fn load<T: DeserializeOwned>(path: &std::path::Path) -> Result<T, super::PaperError> {
    let text = std::fs::read_to_string(path).map_err(|source| super::PaperError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|source| super::PaperError::Stale {
        path: path.to_path_buf(),
        source,
    })
}
