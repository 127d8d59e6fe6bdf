//! Deviations from a gait: the section states the experiments start from, and their distance.
//!
//! A deviation `p` means `x0 = x* + δ` with `‖δ‖ = p·‖x*‖` (Euclidean norm on the section
//! state, for the paper's biped `x = [q1, q2, q̇1, q̇2, ḃ]`); by default `δ` points along `x*`.

/// The largest deviation a command takes: 100 % of ‖x*‖.
pub const MAX_DEVIATION: f64 = 1.0;

/// Why a deviation or a direction was refused.
#[derive(Clone, Debug, PartialEq)]
pub enum DeviationError {
    /// The text is not a number (with or without `%`).
    NotANumber {
        /// The text given.
        text: String,
    },
    /// A bare number of 1 or more (it would mean 100 % or more).
    BareNumber {
        /// The text given.
        text: String,
        /// Its value.
        value: f64,
    },
    /// Negative or not finite.
    BadDeviation {
        /// The text given.
        text: String,
    },
    /// More than [`MAX_DEVIATION`].
    TooLarge {
        /// The text given.
        text: String,
    },
    /// The number of random directions is outside `1..=MAX_SAMPLES`.
    Samples {
        /// The number given.
        samples: usize,
    },
    /// Not `scale`, `axis:i` or `random`.
    UnknownDirection {
        /// The text given.
        text: String,
    },
    /// `axis:i` beyond the section state's dimension.
    NoSuchAxis {
        /// The axis given.
        axis: usize,
        /// The section state's dimension.
        dim: usize,
    },
}

impl std::fmt::Display for DeviationError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DeviationError::NotANumber { text } => {
                write!(f, "`{text}` is not a deviation (write 0.04 or 4%)")
            }
            DeviationError::BareNumber { text, value } => write!(
                f,
                "`{text}` would mean {} %: write a fraction below 1 (0.04) or a percentage (4%)",
                value * 100.0
            ),
            DeviationError::BadDeviation { text } => {
                write!(f, "a deviation must be a non-negative number, got `{text}`")
            }
            DeviationError::TooLarge { text } => {
                write!(f, "a deviation is at most 100 % of |x*|, got `{text}`")
            }
            DeviationError::Samples { .. } => {
                write!(f, "--samples must lie in 1..={MAX_SAMPLES}")
            }
            DeviationError::UnknownDirection { text } => {
                write!(f, "--direction is scale, axis:i or random, got `{text}`")
            }
            DeviationError::NoSuchAxis { axis, dim } => write!(
                f,
                "--direction axis:{axis} names no axis: the section state has {dim} (axis:0 to axis:{})",
                dim.saturating_sub(1)
            ),
        }
    }
}

impl std::error::Error for DeviationError {}

/// Parses a deviation: `0.04`, `4%` and `4 %` all mean 4 %. Refuses negatives, non-numbers,
/// more than [`MAX_DEVIATION`], and a bare number of 1 or more (`4` would silently mean 400 %:
/// write `4%`).
pub fn parse_deviation(s: &str) -> Result<f64, DeviationError> {
    let t = s.trim();
    let (num, scale) = match t.strip_suffix('%') {
        Some(n) => (n.trim(), 0.01),
        None => (t, 1.0),
    };
    let v: f64 = num
        .parse()
        .map_err(|_| DeviationError::NotANumber { text: s.into() })?;
    if scale == 1.0 && v >= 1.0 {
        return Err(DeviationError::BareNumber {
            text: s.into(),
            value: v,
        });
    }
    let v = v * scale;
    if !(v.is_finite() && v >= 0.0) {
        return Err(DeviationError::BadDeviation { text: s.into() });
    }
    if v > MAX_DEVIATION {
        return Err(DeviationError::TooLarge { text: s.into() });
    }
    Ok(v)
}

/// The direction of a deviation on the section state.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// Along x* (the default): `x0 = (1 + p) x*`.
    Scale,
    /// Along axis `i` of the section state (0-based: q1, q2, q1_dot, q2_dot, b_dot).
    Axis(usize),
    /// Uniformly random directions, seeded.
    Random {
        /// Seed.
        seed: u64,
        /// Number of directions.
        samples: usize,
    },
}

impl std::fmt::Display for Direction {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Direction::Scale => write!(f, "along x*"),
            Direction::Axis(i) => write!(f, "along axis {i}"),
            Direction::Random { seed, samples } => {
                write!(f, "{samples} random directions, seed {seed}")
            }
        }
    }
}

/// Most random directions one command takes.
pub const MAX_SAMPLES: usize = 10_000;

/// Parses `scale`, `axis:i` or `random` (seed and samples given separately); the axis is
/// checked against the section with [`Direction::validate`].
pub fn parse_direction(s: &str, seed: u64, samples: usize) -> Result<Direction, DeviationError> {
    match s.trim() {
        "scale" => Ok(Direction::Scale),
        "random" => {
            if samples == 0 || samples > MAX_SAMPLES {
                return Err(DeviationError::Samples { samples });
            }
            Ok(Direction::Random { seed, samples })
        }
        t => match t.strip_prefix("axis:").map(|i| i.parse::<usize>()) {
            Some(Ok(i)) => Ok(Direction::Axis(i)),
            _ => Err(DeviationError::UnknownDirection { text: s.into() }),
        },
    }
}

impl Direction {
    /// Checks the direction against a section state of dimension `dim`.
    pub fn validate(&self, dim: usize) -> Result<(), DeviationError> {
        match self {
            Direction::Axis(i) if *i >= dim => Err(DeviationError::NoSuchAxis { axis: *i, dim }),
            Direction::Random { samples, .. } if *samples == 0 || *samples > MAX_SAMPLES => {
                Err(DeviationError::Samples { samples: *samples })
            }
            _ => Ok(()),
        }
    }
}

impl Default for Direction {
    /// Along x*.
    fn default() -> Direction {
        Direction::Scale
    }
}

/// The starting states of a deviation `p` in a direction (one for scale and axis, `samples` for random).
pub fn deviated_starts(x_star: &[f64], p: f64, direction: &Direction) -> Vec<Vec<f64>> {
    let norm = x_star.iter().map(|v| v * v).sum::<f64>().sqrt();
    let along = |d: &[f64]| -> Vec<f64> {
        let dn = d.iter().map(|v| v * v).sum::<f64>().sqrt();
        x_star
            .iter()
            .zip(d)
            .map(|(x, di)| x + p * norm * di / dn)
            .collect()
    };
    match direction {
        Direction::Scale => vec![deviate_along(x_star, p)],
        Direction::Axis(i) => {
            let mut d = vec![0.0; x_star.len()];
            d[*i] = 1.0;
            vec![along(&d)]
        }
        Direction::Random { seed, samples } => {
            use rand::{Rng, SeedableRng};
            let mut rng = rand::rngs::StdRng::seed_from_u64(*seed);
            (0..*samples)
                .map(|_| {
                    // Gaussian components give a uniform direction
                    let d: Vec<f64> = (0..x_star.len())
                        .map(|_| {
                            let (u1, u2): (f64, f64) =
                                (rng.gen_range(1e-12..1.0), rng.gen_range(0.0..1.0));
                            (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
                        })
                        .collect();
                    along(&d)
                })
                .collect()
        }
    }
}

/// `x* + δ` with `‖δ‖ = p‖x*‖` along `x*`.
pub fn deviate_along(x_star: &[f64], p: f64) -> Vec<f64> {
    x_star.iter().map(|v| v * (1.0 + p)).collect()
}

/// Euclidean distance between two section states.
pub fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}
