//! [`ExperimentError`]: why an experiment (controlled runs, regions, design queries) cannot run
//! with the options given.

use crate::control::ControlError;
use crate::gaits::poincare::NoGait;
use crate::model::registry::EvalError;
use crate::sim::deviation::DeviationError;

/// Why an experiment cannot run; the message says what is wrong.
#[derive(Debug)]
pub enum ExperimentError {
    /// A controller cannot be set up.
    Control(ControlError),
    /// A bad deviation or direction.
    Deviation(DeviationError),
    /// Bad parameter overrides.
    Eval(EvalError),
    /// No gait where one was asked for.
    NoGait(Box<NoGait>),
    /// The parameter values do not fit the model (an internal error).
    ParameterCount,
    /// A negative or non-finite `--speed`.
    BadSpeed {
        /// The value given, m/s.
        value: f64,
    },
    /// `--steps` outside 1..=max.
    Steps {
        /// The largest allowed.
        max: usize,
        /// The value given.
        got: usize,
    },
    /// `--gains` with the wrong number of values.
    GainCount {
        /// Stance coordinates.
        coordinates: usize,
        /// The model.
        model: &'static str,
        /// Values given.
        got: usize,
    },
    /// `--a-diag` with the wrong number of values.
    ADiagCount {
        /// Stance coordinates.
        coordinates: usize,
        /// Values given.
        got: usize,
    },
    /// `--zmp-min-normal` outside [0, 1).
    ZmpMinNormal {
        /// The value given.
        value: f64,
    },
    /// `--push` not `force,start,duration[,step]`.
    PushFormat,
    /// `--push` values out of range.
    PushRange,
    /// `--kick` not `dv[,step]`.
    KickFormat,
    /// `--kick` out of range.
    KickRange,
    /// A push's or kick's stance number.
    StanceNumber {
        /// `--push` or `--kick`.
        flag: String,
        /// Steps of the run.
        steps: usize,
        /// The number given.
        got: f64,
    },
    /// The active gait to track is not one the controlled run can follow.
    ActiveGait {
        /// Why.
        reason: String,
    },
    /// The model declares no foot length and none was given.
    NoFoot {
        /// The model.
        model: &'static str,
    },
    /// A foot length that is not positive and finite.
    Foot {
        /// The value given, m.
        value: f64,
    },
    /// Design: not one or two free parameters.
    FreeCount {
        /// How many were given.
        got: usize,
    },
    /// Design: a free parameter the model does not have.
    NotAParameter {
        /// The name given.
        name: String,
        /// The model.
        model: &'static str,
        /// Its parameters.
        params: Vec<&'static str>,
    },
    /// Design: a range that is not finite.
    RangeNotFinite {
        /// The parameter.
        name: String,
        /// Low end.
        lo: f64,
        /// High end.
        hi: f64,
    },
    /// Design: a negative or non-finite target speed.
    TargetSpeed {
        /// The value given, m/s.
        value: f64,
    },
    /// Design: too many or no grid points.
    GridPoints {
        /// Points the grid would have.
        total: usize,
        /// The largest allowed.
        max: usize,
    },
    /// Design: a continuation step outside [0.001, 5] m/s.
    ContinuationStep {
        /// The value given, m/s.
        value: f64,
    },
    /// Regions: no size or no foot.
    NoSizesOrFeet,
    /// Regions: a size outside (0, 100] %.
    Size,
    /// Regions: a foot length that is not positive.
    FootLength,
    /// Regions: `--directions` outside 1..=max.
    Directions {
        /// The largest allowed.
        max: usize,
    },
    /// Regions: a normal-force margin outside [0, 1).
    NormalMargin,
    /// Regions: a tolerance outside (0, 1).
    Tolerance,
}

impl std::fmt::Display for ExperimentError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        use ExperimentError::*;
        match self {
            Control(e) => write!(f, "{e}"),
            Deviation(e) => write!(f, "{e}"),
            Eval(e) => write!(f, "{e}"),
            NoGait(e) => write!(f, "{e}"),
            ParameterCount => write!(f, "internal error: parameter count"),
            BadSpeed { value } => write!(
                f,
                "--speed must be a non-negative number of m/s, got {value}"
            ),
            Steps { max, got } => write!(f, "--steps must be from 1 to {max}, got {got}"),
            GainCount {
                coordinates: n,
                model,
                got,
            } => write!(
                f,
                "--gains takes {} values k11..k1{n},k21..k2{n} (two per stance coordinate of `{model}`), got {got}",
                2 * n
            ),
            ADiagCount { coordinates, got } => write!(
                f,
                "--a-diag takes {coordinates} values (one per stance coordinate), got {got}"
            ),
            ZmpMinNormal { value } => write!(
                f,
                "--zmp-min-normal is a fraction of the weight in [0, 1), got {value}"
            ),
            PushFormat => write!(f, "--push is force,start,duration[,step]"),
            PushRange => write!(f, "--push is force,start,duration[,step] with |force| <= 1e5 N, 0 <= start <= 10 s, 0 < duration <= 10 s"),
            KickFormat => write!(f, "--kick is dv[,step]"),
            KickRange => write!(f, "--kick is dv[,step] with |dv| <= 100 m/s"),
            StanceNumber { flag, steps, got } => write!(
                f,
                "{flag}: the stance number must be a whole number from 1 to the run's {steps} steps (--steps), got {got}"
            ),
            ActiveGait { reason } => write!(f, "the active gait: {reason}"),
            NoFoot { model } => write!(
                f,
                "`{model}` declares no foot_length in its [robot] table: give --foot"
            ),
            Foot { value } => write!(f, "--foot must be positive and finite, got {value}"),
            FreeCount { got } => write!(f, "one or two free parameters, got {got}"),
            NotAParameter {
                name,
                model,
                params,
            } => write!(
                f,
                "`{name}` is not a parameter of {model}; it has: {}",
                params.join(", ")
            ),
            RangeNotFinite { name, lo, hi } => {
                write!(f, "the range of {name} must be finite, got {lo}..{hi}")
            }
            TargetSpeed { value } => write!(
                f,
                "the target speed must be finite and not negative, got {value}"
            ),
            GridPoints { total, max } => write!(
                f,
                "the grid would have {total} points; it may have 1 to {max} (--points is per free parameter)"
            ),
            ContinuationStep { value } => write!(
                f,
                "the continuation step must be between 0.001 and 5 m/s, got {value}"
            ),
            NoSizesOrFeet => write!(f, "give at least one size and one foot"),
            Size => write!(f, "every size must lie in (0, 100] % of |x*|"),
            FootLength => write!(f, "every foot length must be positive"),
            Directions { max } => write!(f, "--directions must lie in 1..={max}"),
            NormalMargin => write!(
                f,
                "the normal-force margin is a fraction of the weight in [0, 1)"
            ),
            Tolerance => write!(f, "the tolerance lies in (0, 1) (a fraction of |x*|)"),
        }
    }
}

impl std::error::Error for ExperimentError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ExperimentError::Control(e) => Some(e),
            ExperimentError::Deviation(e) => Some(e),
            _ => None,
        }
    }
}

impl From<ControlError> for ExperimentError {
    fn from(e: ControlError) -> Self {
        ExperimentError::Control(e)
    }
}

impl From<DeviationError> for ExperimentError {
    fn from(e: DeviationError) -> Self {
        ExperimentError::Deviation(e)
    }
}

impl From<EvalError> for ExperimentError {
    fn from(e: EvalError) -> Self {
        ExperimentError::Eval(e)
    }
}

impl From<NoGait> for ExperimentError {
    fn from(e: NoGait) -> Self {
        ExperimentError::NoGait(Box::new(e))
    }
}

impl From<crate::control::lqr::LqrError> for ExperimentError {
    fn from(e: crate::control::lqr::LqrError) -> Self {
        ExperimentError::Control(ControlError::Lqr(e))
    }
}
