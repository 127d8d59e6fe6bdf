//! [`ControlError`]: why a stance controller (the finite-time law, the constrained QP
//! controller, the event-based LQR) cannot be set up with the settings given.

use crate::gaits::poincare::NoGait;

/// Why a controller cannot be set up; the message says what is wrong.
#[derive(Debug)]
pub enum ControlError {
    /// `--cubic` names no reading of eq. (18).
    UnknownCubic {
        /// The text given.
        text: String,
    },
    /// K1, K2 and A need one entry per stance coordinate.
    GainCounts {
        /// Stance coordinates.
        n: usize,
        /// Entries of K1, K2 and A.
        got: [usize; 3],
    },
    /// γ outside (0, 1).
    Gamma {
        /// The value given.
        value: f64,
    },
    /// A gain k1j or k2j that is not positive.
    NonPositiveGain,
    /// A negative entry of A.
    NegativeA,
    /// T_cs not positive or not shorter than the stance.
    Tcs {
        /// T_cs, s.
        t_cs: f64,
        /// The stance's duration, s.
        stance_duration: f64,
    },
    /// The reference trajectory could not be integrated.
    Reference {
        /// The integrator's error (its debug form).
        detail: String,
    },
    /// The stance is not fully actuated.
    NotFullyActuated {
        /// The model.
        model: &'static str,
        /// Stance coordinates.
        coordinates: usize,
        /// Stance inputs.
        inputs: usize,
        /// Rank of the input matrix.
        rank: usize,
    },
    /// The finite-time experiments need an ankle torque (`ankle_torque` role).
    NoFlatFoot {
        /// The model.
        model: &'static str,
    },
    /// The constrained controller needs an ankle torque.
    ConstrainedNoFlatFoot {
        /// The model.
        model: String,
    },
    /// A constrained-controller setting that must be positive and finite.
    NotPositive {
        /// Which setting.
        name: &'static str,
        /// The value given.
        value: f64,
    },
    /// The sample period outside (0, 0.1] s.
    SamplePeriod {
        /// The value given, s.
        value: f64,
    },
    /// The normal-force margin is not a fraction below 1.
    NormalMargin {
        /// The value given.
        value: f64,
    },
    /// A negative regularization.
    Regularization {
        /// The value given.
        value: f64,
    },
    /// Zero solver iterations.
    NoIterations,
    /// The QP solver refused its settings.
    SolverSettings {
        /// The solver's message.
        message: String,
    },
    /// LQR: zero stance intervals.
    NoIntervals,
    /// LQR: the q weights' number.
    QWeights {
        /// Section components.
        n: usize,
        /// Weights given.
        got: usize,
    },
    /// LQR: the r weights' number.
    RWeights {
        /// Parameters.
        m: usize,
        /// Weights given.
        got: usize,
    },
    /// LQR: a negative or non-finite q weight.
    BadQ,
    /// LQR: a non-positive or non-finite r weight.
    BadR,
    /// LQR: an actuator limit that is not positive.
    Limit {
        /// `torque` or `force`.
        name: &'static str,
        /// The value given.
        value: f64,
    },
    /// LQR: a finite-difference step that is not positive.
    FdSteps,
    /// A negative or non-finite speed.
    BadSpeed {
        /// The value given, m/s.
        value: f64,
    },
    /// The parameter values do not fit the model (an internal error).
    ParameterCount,
    /// No gait at the speed asked for.
    NoGait(Box<NoGait>),
    /// The LQR design failed.
    Lqr(crate::control::lqr::LqrError),
    /// An active gait a controller cannot regulate to (its sizes, its step, or its
    /// periodicity under its schedule).
    ActiveGait {
        /// Why.
        reason: String,
    },
}

impl std::fmt::Display for ControlError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        use ControlError::*;
        match self {
            UnknownCubic { text } => write!(f, "--cubic is paper or zero-slope, got `{text}`"),
            GainCounts { n, got } => write!(
                f,
                "K1, K2 and A need {n} entries each (one per stance coordinate): got {}, {}, {}",
                got[0], got[1], got[2]
            ),
            Gamma { value } => write!(f, "gamma must lie in (0, 1), got {value}"),
            NonPositiveGain => write!(f, "every gain k1j, k2j must be positive"),
            NegativeA => write!(f, "the diagonal of A must be non-negative"),
            Tcs {
                t_cs,
                stance_duration,
            } => write!(
                f,
                "T_cs must be positive and shorter than the stance ({stance_duration:.4} s): got {t_cs:.4} s"
            ),
            Reference { detail } => {
                write!(f, "the reference trajectory could not be integrated: {detail}")
            }
            NotFullyActuated {
                model,
                coordinates,
                inputs,
                rank,
            } => write!(
                f,
                "the finite-time controller needs the stance to be fully actuated: `{model}` has {coordinates} stance coordinates but {inputs} stance inputs (rank {rank})"
            ),
            NoFlatFoot { model } => write!(
                f,
                "the finite-time experiments need a flat foot: `{model}` declares no `ankle_torque` in its [robot] table (the ZMP is that torque over N)"
            ),
            ConstrainedNoFlatFoot { model } => write!(
                f,
                "the constrained controller needs a flat foot: `{model}` declares no `ankle_torque` in its [robot] table (the ZMP is that torque over N)"
            ),
            NotPositive { name, value } => {
                write!(f, "{name} must be positive and finite, got {value}")
            }
            SamplePeriod { value } => {
                write!(f, "the sample period must lie in (0, 0.1] s, got {value}")
            }
            NormalMargin { value } => write!(
                f,
                "the normal-force margin is a fraction of the weight below 1, got {value}"
            ),
            Regularization { value } => {
                write!(f, "the regularization must be non-negative, got {value}")
            }
            NoIterations => write!(f, "the solver needs at least one iteration"),
            SolverSettings { message } => write!(f, "the QP solver's settings: {message}"),
            NoIntervals => write!(f, "the stance needs at least one interval"),
            QWeights { n, got } => write!(
                f,
                "q needs {n} weights (one per section component), got {got}"
            ),
            RWeights { m, got } => {
                write!(f, "r needs {m} weights (one per parameter), got {got}")
            }
            BadQ => write!(f, "the q weights must be finite and non-negative"),
            BadR => write!(f, "the r weights must be finite and positive"),
            Limit { name, value } => write!(f, "the {name} limit must be positive, got {value}"),
            FdSteps => write!(f, "finite-difference steps must be positive"),
            BadSpeed { value } => write!(
                f,
                "--speed must be a non-negative number of m/s, got {value}"
            ),
            ParameterCount => write!(f, "internal error: parameter count"),
            NoGait(e) => write!(f, "{e}"),
            Lqr(e) => write!(f, "{e}"),
            ActiveGait { reason } => write!(f, "the active gait: {reason}"),
        }
    }
}

impl std::error::Error for ControlError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ControlError::Lqr(e) => Some(e),
            _ => None,
        }
    }
}

impl From<NoGait> for ControlError {
    fn from(e: NoGait) -> Self {
        ControlError::NoGait(Box::new(e))
    }
}

impl From<crate::control::lqr::LqrError> for ControlError {
    fn from(e: crate::control::lqr::LqrError) -> Self {
        ControlError::Lqr(e)
    }
}
