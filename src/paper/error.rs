//! [`PaperError`]: why `stride reproduce` (or a redraw) could not finish.

use crate::control::ControlError;
use crate::experiments::ExperimentError;
use std::path::PathBuf;

/// Why the paper's outputs could not be computed or written.
#[derive(Debug)]
pub enum PaperError {
    /// An output directory could not be created.
    CreateDir {
        /// The directory.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// A file could not be written.
    Write {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// A saved file of `stride reproduce` could not be read.
    Read {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// A saved file does not hold what this version writes.
    Stale {
        /// The file.
        path: PathBuf,
        /// The parser's error.
        source: serde_json::Error,
    },
    /// A record could not be turned into JSON.
    Json {
        /// What was serialized.
        what: &'static str,
        /// The error.
        source: serde_json::Error,
    },
    /// The embedded font could not be read.
    Font,
    /// A drawing backend failed.
    Draw {
        /// The backend's error.
        message: String,
    },
    /// A PNG could not be encoded.
    Png {
        /// The encoder's error.
        message: String,
    },
    /// A figure's file could not be drawn or written.
    Plot {
        /// The file.
        figure: PathBuf,
        /// What went wrong.
        source: Box<PaperError>,
    },
    /// `--only` names no figure.
    UnknownFigure {
        /// The name given.
        name: String,
    },
    /// `--only` names a figure of the active gait, and the run had none.
    NoActiveGait {
        /// The figure's stem.
        name: String,
    },
    /// `--only` names the start of several figures.
    AmbiguousFigure {
        /// The name given.
        name: String,
    },
    /// A `--only` name that fits no figure, with the names there are.
    Only {
        /// Why the name fits none.
        source: Box<PaperError>,
        /// The names.
        names: Vec<&'static str>,
    },
    /// A stance report without the peak of one input.
    MissingInput {
        /// The key looked for.
        key: String,
        /// The input.
        input: &'static str,
    },
    /// The robot has no ankle torque (the sensitivity section needs one).
    NoAnkle,
    /// An experiment could not run.
    Experiment(ExperimentError),
}

impl std::fmt::Display for PaperError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        use PaperError::*;
        match self {
            CreateDir { path, source } => write!(f, "cannot create {}: {source}", path.display()),
            Write { path, source } => write!(f, "cannot write {}: {source}", path.display()),
            Read { path, source } => write!(
                f,
                "cannot read {} ({source}): run `stride reproduce --out {}` first",
                path.display(),
                path.parent()
                    .map_or(".".into(), |d| d.display().to_string())
            ),
            Stale { path, source } => write!(
                f,
                "{} does not hold what this stride version writes ({source}); run `stride reproduce` again",
                path.display()
            ),
            Json { what, source } => write!(f, "{what}: {source}"),
            Font => write!(f, "the embedded font could not be read"),
            Draw { message } => write!(f, "drawing failed: {message}"),
            Png { message } => write!(f, "{message}"),
            Plot { figure, source } => write!(f, "{}: {source}", figure.display()),
            UnknownFigure { name } => write!(f, "no figure is named `{name}`"),
            NoActiveGait { name } => write!(
                f,
                "`{name}` is a figure of the active gait, and this run had none (run `stride reproduce --active-gait FILE`)"
            ),
            AmbiguousFigure { name } => {
                write!(f, "`{name}` starts the names of several figures")
            }
            Only { source, names } => {
                write!(f, "{source}; the names are: {}", names.join(", "))
            }
            MissingInput { key, input } => write!(
                f,
                "the stance report has no number `{key}` for input {input}"
            ),
            NoAnkle => write!(f, "the robot declares no ankle torque"),
            Experiment(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for PaperError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            PaperError::CreateDir { source, .. }
            | PaperError::Write { source, .. }
            | PaperError::Read { source, .. } => Some(source),
            PaperError::Stale { source, .. } | PaperError::Json { source, .. } => Some(source),
            PaperError::Plot { source, .. } | PaperError::Only { source, .. } => Some(&**source),
            PaperError::Experiment(e) => Some(e),
            _ => None,
        }
    }
}

impl From<ExperimentError> for PaperError {
    fn from(e: ExperimentError) -> Self {
        PaperError::Experiment(e)
    }
}

impl From<ControlError> for PaperError {
    fn from(e: ControlError) -> Self {
        PaperError::Experiment(ExperimentError::Control(e))
    }
}

impl From<crate::model::registry::EvalError> for PaperError {
    fn from(e: crate::model::registry::EvalError) -> Self {
        PaperError::Experiment(ExperimentError::Eval(e))
    }
}
