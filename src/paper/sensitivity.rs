//! What sets the foot length: the 1 / 4 / 8 % cases of `stride reproduce` rerun with one
//! setting changed at a time (the ZMP's normal-force threshold, T_cs, the reading of eq. (18),
//! the deviation's direction, the gait speed, A, γ and the model error), recording the first
//! stance's required foot length, peak ankle torque and smallest normal force. Every "why" of
//! the report's comparison with the paper points at a row of this table.

use super::cases::{base_options, CASES};
use crate::control::ftc::Cubic;
use crate::experiments::controlled::{FtcOptions, Setup};
use crate::model::registry::ModelEntry;
use crate::model::robot::Robot;
use crate::sim::deviation::{deviated_starts, Direction};
use serde::{Deserialize, Serialize};

/// One setting changed from the baseline, and what the three cases give with it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SensitivityRow {
    /// What is varied (`baseline` for the reference row).
    pub factor: String,
    /// Its value in this row.
    pub setting: String,
    /// T_cs of this row, s (none if the row could not be set up).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t_cs: Option<f64>,
    /// The 1 / 4 / 8 % cases (empty if the row could not be set up).
    pub cases: Vec<SensitivityCase>,
    /// Why the row could not be set up (no gait at its speed, say).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

/// One case's first stance under a row's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SensitivityCase {
    /// The deviation.
    pub deviation: f64,
    /// The first stance, or why there was none.
    #[serde(flatten)]
    pub outcome: FirstStance,
}

/// What the first stance needed, or why the run ended before its first takeoff.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum FirstStance {
    /// The stance reached takeoff.
    Reached {
        /// Required foot length (ZMP range), m.
        foot_length: f64,
        /// Largest |ankle torque|, N m.
        peak_ankle_torque: f64,
        /// Smallest normal force, N.
        min_normal_force: f64,
    },
    /// The run ended first.
    Ended {
        /// Why, in a sentence.
        ended: String,
    },
}

/// The sensitivity table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SensitivitySection {
    /// The deviations of the cases.
    pub deviations: Vec<f64>,
    /// The baseline first, then one row per changed setting.
    pub rows: Vec<SensitivityRow>,
}

/// One row's settings: factor, setting, options of the row, deviation direction.
type Variant = (String, String, FtcOptions, Direction);

/// A variant with the factor `factor`, from its parts.
fn variant(factor: &str, setting: String, o: FtcOptions, d: Direction) -> Variant {
    (factor.to_string(), setting, o, d)
}

/// The controller's settings varied from `base`: the ZMP threshold, T_cs and eq. (18)'s reading.
fn controller_variants(base: &FtcOptions) -> Vec<Variant> {
    let scale = Direction::Scale;
    let mut v = Vec::new();
    for n in [0.02, 0.10] {
        v.push(variant(
            "ZMP threshold N / weight",
            format!("{n}"),
            FtcOptions {
                zmp_min_normal: n,
                ..base.clone()
            },
            scale.clone(),
        ));
    }
    for t in [0.2, 0.5, 0.9] {
        v.push(variant(
            "T_cs / stance",
            format!("{t}"),
            FtcOptions {
                t_cs: t,
                ..base.clone()
            },
            scale.clone(),
        ));
    }
    v.push(variant(
        "eq. (18) reading",
        "zero slope".into(),
        FtcOptions {
            cubic: Cubic::ZeroSlope,
            ..base.clone()
        },
        scale.clone(),
    ));
    v
}

/// The start varied from `base`: the deviation's direction and the gait speed around `speed`.
fn start_variants(base: &FtcOptions, speed: f64) -> Vec<Variant> {
    let mut v = Vec::new();
    for seed in [1u64, 2] {
        v.push(variant(
            "deviation direction",
            format!("random, seed {seed}"),
            base.clone(),
            Direction::Random { seed, samples: 1 },
        ));
    }
    for s in [speed - 0.3, speed + 0.5].into_iter().filter(|s| *s >= 0.0) {
        v.push(variant(
            "gait speed, m/s",
            format!("{s:.2}"),
            FtcOptions {
                speed: Some(s),
                ..base.clone()
            },
            Direction::Scale,
        ));
    }
    v
}

/// The gains varied from `base`: γ and every entry of A (`ns` of them).
fn gain_variants(base: &FtcOptions, ns: usize) -> Vec<Variant> {
    let mut v = Vec::new();
    for g in [0.3, 0.7] {
        v.push(variant(
            "gamma",
            format!("{g}"),
            FtcOptions {
                gamma: g,
                ..base.clone()
            },
            Direction::Scale,
        ));
    }
    for a in [5.0, 20.0] {
        v.push(variant(
            "A (each entry)",
            format!("{a}"),
            FtcOptions {
                a_diag: vec![a; ns],
                ..base.clone()
            },
            Direction::Scale,
        ));
    }
    v
}

/// The plant with the model's parameter `error`, if there is one.
fn model_error_variant(base: &FtcOptions, error: &[(String, f64)]) -> Option<Variant> {
    if error.is_empty() {
        return None;
    }
    let text: Vec<String> = error.iter().map(|(n, x)| format!("{n} = {x}")).collect();
    Some(variant(
        "model error (plant)",
        text.join(", "),
        FtcOptions {
            plant_params: error.to_vec(),
            ..base.clone()
        },
        Direction::Scale,
    ))
}

/// The settings varied, for a robot with `ns` stance coordinates: (factor, setting, options
/// of the row (one stance per run), deviation direction).
fn variants(
    error: &[(String, f64)],
    speed: f64,
    ns: usize,
    methods: crate::experiments::controlled::Methods,
) -> Vec<Variant> {
    let base = FtcOptions {
        steps: 1,
        ..base_options(methods)
    };
    let mut v = vec![variant(
        "baseline",
        "as reproduced".to_string(),
        base.clone(),
        Direction::Scale,
    )];
    v.extend(controller_variants(&base));
    v.extend(start_variants(&base, speed));
    v.extend(gain_variants(&base, ns));
    v.extend(model_error_variant(&base, error));
    v
}

/// Runs the three cases under every variant (first stance only: that is where the paper's
/// controller asks for its largest ankle torque).
pub fn sensitivity_section<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
    entry: &'static ModelEntry,
    error: &[(String, f64)],
    speed: f64,
    methods: crate::experiments::controlled::Methods,
) -> Result<SensitivitySection, crate::paper::PaperError>
where
    R: Robot<NS, US, NF, UF>,
{
    use rayon::prelude::*;
    let ankle = R::ROLES
        .ankle_torque
        .ok_or(crate::paper::PaperError::NoAnkle)?;
    let rows = variants(error, speed, NS, methods)
        .into_par_iter()
        .map(
            |(factor, setting, o, direction)| -> Result<SensitivityRow, crate::paper::PaperError> {
                let setup = match Setup::<R, NS, US, NF, UF>::from_options(entry, &o) {
                    Ok(s) => s,
                    Err(e) => {
                        return Ok(SensitivityRow {
                            factor,
                            setting,
                            t_cs: None,
                            cases: Vec::new(),
                            note: Some(e.to_string()),
                        })
                    }
                };
                let plant = setup.plant();
                let cases = CASES
                    .iter()
                    .map(|&p| {
                        let x0 = &deviated_starts(&setup.gait.x, p, &direction)[0];
                        let run = setup.run(&plant, x0, 1);
                        let outcome = match (run.steps.first(), &run.failure) {
                            (Some(st), _) if st.foot_length.is_finite() => FirstStance::Reached {
                                foot_length: st.foot_length,
                                peak_ankle_torque: st.max_abs_inputs[ankle],
                                min_normal_force: st.min_normal_force,
                            },
                            (_, Some(f)) => FirstStance::Ended {
                                ended: f.to_string(),
                            },
                            _ => FirstStance::Ended {
                                ended: "no ZMP sample had enough normal force".into(),
                            },
                        };
                        SensitivityCase {
                            deviation: p,
                            outcome,
                        }
                    })
                    .collect();
                Ok(SensitivityRow {
                    factor,
                    setting,
                    t_cs: Some(setup.gains.t_cs_fraction * setup.gait.step.stance_duration),
                    cases,
                    note: None,
                })
            },
        )
        .collect::<Result<Vec<_>, _>>()?;
    Ok(SensitivitySection {
        deviations: CASES.to_vec(),
        rows,
    })
}
