//! Every generated model by name, with slice-based entry points for the CLI and generic tests.
//!
//! The hot path uses the fixed-size generated functions directly; this layer
//! trades a few allocations for being able to pick a model and phase at run time.

use crate::model::phase::{Event, Latex, ModelParams, Phase};
use nalgebra::SVector;
use std::fmt;

/// One generated model.
pub struct ModelEntry {
    /// Name (model file stem).
    pub name: &'static str,
    /// Model file path.
    pub file: &'static str,
    /// Parameter names.
    pub param_names: &'static [&'static str],
    /// Parameter units.
    pub param_units: &'static [&'static str],
    /// Parameter values from the model file.
    pub param_defaults: &'static [f64],
    /// Names of the point masses.
    pub masses: &'static [&'static str],
    /// Values of the point masses for given parameters.
    pub mass_values: fn(&[f64]) -> Result<Vec<f64>, EvalError>,
    /// The link each point (masses first, then massless points; not `com`) is on.
    pub point_links: &'static [&'static str],
    /// Rigid bodies: each is a point mass at its centre plus a moment of inertia.
    pub bodies: &'static [BodyEntry],
    /// Moments of inertia of the bodies for given parameters, in [`ModelEntry::bodies`] order.
    pub inertia_values: fn(&[f64]) -> Result<Vec<f64>, EvalError>,
    /// Phases.
    pub phases: &'static [PhaseEntry],
    /// Events.
    pub events: &'static [EventEntry],
}

impl ModelEntry {
    /// A phase by name.
    pub fn phase(&self, name: &str) -> Option<&PhaseEntry> {
        self.phases.iter().find(|p| p.name == name)
    }

    /// An event by name.
    pub fn event(&self, name: &str) -> Option<&EventEntry> {
        self.events.iter().find(|e| e.name == name)
    }

    /// Default parameter values, with `overrides` (`name=value`) applied (each checked as
    /// [`ModelEntry::values_with`] says).
    pub fn params_with(&self, overrides: &[(String, f64)]) -> Result<Vec<f64>, EvalError> {
        self.values_with(self.param_defaults, overrides)
    }

    /// `base` (values in the model file's order) with `overrides` (`name=value`) applied.
    /// The model file's rule holds: masses (kg) and lengths (m) are positive, every value
    /// finite. A value given at run time must also lie in [`sane_range`] of the model file's
    /// value: a typo such as `k=1e300` or a sign flip such as `g=-9.8` is refused at once
    /// instead of sending a search into integrations that cannot end well.
    pub fn values_with(
        &self,
        base: &[f64],
        overrides: &[(String, f64)],
    ) -> Result<Vec<f64>, EvalError> {
        let mut v = base.to_vec();
        for (name, value) in overrides {
            let i = self
                .param_names
                .iter()
                .position(|n| n == name)
                .ok_or_else(|| EvalError::UnknownParameter {
                    name: name.clone(),
                    known: self.param_names.join(", "),
                })?;
            let unit = self.param_units[i];
            if !value.is_finite() || ((unit == "kg" || unit == "m") && *value <= 0.0) {
                return Err(EvalError::InvalidParameter {
                    name: name.clone(),
                    value: *value,
                    unit: unit.to_string(),
                });
            }
            let (low, high) = sane_range(self.param_defaults[i]);
            if !(low <= *value && *value <= high) {
                return Err(EvalError::OutOfRange {
                    name: name.clone(),
                    value: *value,
                    unit: unit.to_string(),
                    default: self.param_defaults[i],
                    low,
                    high,
                });
            }
            v[i] = *value;
        }
        Ok(v)
    }
}

/// How far (as a factor) a run-time parameter value may lie from the model file's value.
pub const PARAMETER_FACTOR: f64 = 1e4;

/// The values a run-time override of a parameter whose model-file value is `default` may take:
/// the same sign, within a factor of [`PARAMETER_FACTOR`] either way (`[d/10⁴, 10⁴ d]` for a
/// positive `d`); for a model-file value of 0, `[−10⁴, 10⁴]`.
pub fn sane_range(default: f64) -> (f64, f64) {
    if default > 0.0 {
        (default / PARAMETER_FACTOR, default * PARAMETER_FACTOR)
    } else if default < 0.0 {
        (default * PARAMETER_FACTOR, default / PARAMETER_FACTOR)
    } else {
        (-PARAMETER_FACTOR, PARAMETER_FACTOR)
    }
}

/// A rigid body of a model.
#[derive(Clone, Copy, Debug)]
pub struct BodyEntry {
    /// Name.
    pub name: &'static str,
    /// The link it is fixed to.
    pub link: &'static str,
    /// Index of its centre of mass among the points (it is a point mass there).
    pub point: usize,
}

/// One generated phase.
pub struct PhaseEntry {
    /// Name.
    pub name: &'static str,
    /// Coordinate names.
    pub coordinates: &'static [&'static str],
    /// Input names.
    pub inputs: &'static [&'static str],
    /// Point names (masses first, `com` last).
    pub points: &'static [&'static str],
    /// LaTeX of M, h, G, B.
    pub latex: Latex,
    /// Dynamics at (params, q, q̇).
    pub eval: fn(&[f64], &[f64], &[f64]) -> Result<DynamicsReport, EvalError>,
    /// Generated derivatives and the closed-form acceleration Jacobians at (params, q, q̇, u).
    pub derivatives: fn(&[f64], &[f64], &[f64], &[f64]) -> Result<DerivativesReport, EvalError>,
    /// All point positions at (params, q).
    pub positions: fn(&[f64], &[f64]) -> Result<Vec<[f64; 2]>, EvalError>,
}

/// LaTeX of an event's equations (in the coordinates before and after it).
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct EventLatex {
    /// The guard, zero at the event.
    pub guard: &'static str,
    /// q⁺ as a function of q⁻.
    pub q_plus: &'static str,
    /// q̇⁺ of a continuous event (empty for an impact).
    pub qd_plus: &'static str,
    /// A⁻(q⁻) of an impact's momenta `A⁺ q̇⁺ = A⁻ q̇⁻` (empty for a continuous event).
    pub a_minus: &'static str,
    /// A⁺(q⁺) of an impact (empty for a continuous event).
    pub a_plus: &'static str,
}

/// One generated event.
pub struct EventEntry {
    /// Name.
    pub name: &'static str,
    /// Phase before.
    pub from: &'static str,
    /// Phase after.
    pub to: &'static str,
    /// Conserved quantities (impacts only).
    pub laws: &'static [&'static str],
    /// Its equations in LaTeX.
    pub latex: EventLatex,
    /// Guard at (params, q, q̇).
    pub guard: fn(&[f64], &[f64], &[f64]) -> Result<f64, EvalError>,
    /// Guard gradient (∂g/∂q, ∂g/∂q̇) at (params, q, q̇).
    pub guard_gradient: fn(&[f64], &[f64], &[f64]) -> Result<(Vec<f64>, Vec<f64>), EvalError>,
    /// Map at (params, q, q̇).
    pub apply: fn(&[f64], &[f64], &[f64]) -> Result<EventReport, EvalError>,
}

/// A phase's dynamics as plain vectors (rows of matrices).
#[derive(Clone, Debug, PartialEq)]
pub struct DynamicsReport {
    /// M, by rows.
    pub mass: Vec<Vec<f64>>,
    /// h, by rows.
    pub coriolis: Vec<Vec<f64>>,
    /// G.
    pub gravity: Vec<f64>,
    /// B, by rows.
    pub input: Vec<Vec<f64>>,
    /// Kinetic energy.
    pub kinetic_energy: f64,
    /// Potential energy.
    pub potential_energy: f64,
}

/// A phase's generated derivatives and the acceleration Jacobians assembled from them, as
/// plain vectors (matrices by rows).
#[derive(Clone, Debug, PartialEq)]
pub struct DerivativesReport {
    /// `∂M/∂q_k` for each k.
    pub mass_q: Vec<Vec<Vec<f64>>>,
    /// `∂(h q̇)/∂q`.
    pub coriolis_q: Vec<Vec<f64>>,
    /// `∂(h q̇)/∂q̇`.
    pub coriolis_qd: Vec<Vec<f64>>,
    /// `∂G/∂q`.
    pub gravity_q: Vec<Vec<f64>>,
    /// `∂B/∂q_k` for each k (zero matrices when B is constant).
    pub input_q: Vec<Vec<Vec<f64>>>,
    /// The accelerations q̈ at the given input, or `None` if M is not positive definite there.
    pub acceleration: Option<AccelerationReport>,
}

/// q̈ and its Jacobians as plain vectors.
#[derive(Clone, Debug, PartialEq)]
pub struct AccelerationReport {
    /// q̈.
    pub qdd: Vec<f64>,
    /// ∂q̈/∂q.
    pub d_q: Vec<Vec<f64>>,
    /// ∂q̈/∂q̇.
    pub d_qd: Vec<Vec<f64>>,
    /// ∂q̈/∂u.
    pub d_u: Vec<Vec<f64>>,
}

/// An event's result as plain vectors.
#[derive(Clone, Debug, PartialEq)]
pub struct EventReport {
    /// Coordinates after.
    pub q: Vec<f64>,
    /// Velocities after.
    pub qd: Vec<f64>,
    /// New frame origin in the old frame.
    pub frame_shift: [f64; 2],
    /// Conserved quantities before and after (impacts).
    pub momenta: Option<(Vec<f64>, Vec<f64>)>,
}

/// Why a by-name evaluation could not run.
#[derive(Clone, Debug, PartialEq)]
pub enum EvalError {
    /// A state vector of the wrong length.
    WrongLength {
        /// What was given.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Given length.
        found: usize,
    },
    /// A parameter name the model does not have.
    UnknownParameter {
        /// The name given.
        name: String,
        /// The model's parameters.
        known: String,
    },
    /// A parameter value the model file's rules forbid (masses and lengths are positive).
    InvalidParameter {
        /// The name given.
        name: String,
        /// The value given.
        value: f64,
        /// Its unit.
        unit: String,
    },
    /// A parameter value outside [`sane_range`] of the model file's value.
    OutOfRange {
        /// The name given.
        name: String,
        /// The value given.
        value: f64,
        /// Its unit.
        unit: String,
        /// The model file's value.
        default: f64,
        /// The smallest value allowed.
        low: f64,
        /// The largest value allowed.
        high: f64,
    },
    /// The impact equations were singular.
    SingularImpact(String),
}

impl fmt::Display for EvalError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EvalError::WrongLength {
                what,
                expected,
                found,
            } => write!(f, "{what} needs {expected} values, got {found}"),
            EvalError::UnknownParameter { name, known } => {
                write!(f, "unknown parameter `{name}` (the model has: {known})")
            }
            EvalError::InvalidParameter { name, value, unit } => {
                write!(f, "parameter `{name}` = {value} is not allowed: a value in {unit} must be positive and finite")
            }
            EvalError::OutOfRange {
                name,
                value,
                unit,
                default,
                low,
                high,
            } => write!(
                f,
                "parameter `{name}` = {value:e} {unit} is outside the range a run may change it in: from {low:e} to {high:e} {unit} (the model file's {default} {unit}, with the same sign and within a factor of {PARAMETER_FACTOR:e}); edit the model file for a robot beyond that"
            ),
            EvalError::SingularImpact(s) => write!(f, "{s}"),
        }
    }
}

impl std::error::Error for EvalError {}

fn vector<const N: usize>(what: &'static str, v: &[f64]) -> Result<SVector<f64, N>, EvalError> {
    if v.len() != N {
        return Err(EvalError::WrongLength {
            what,
            expected: N,
            found: v.len(),
        });
    }
    Ok(SVector::from_column_slice(v))
}

fn model<M: ModelParams>(params: &[f64]) -> Result<M, EvalError> {
    M::from_values(params).ok_or(EvalError::WrongLength {
        what: "parameters",
        expected: M::PARAM_NAMES.len(),
        found: params.len(),
    })
}

fn rows<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> Vec<Vec<f64>> {
    (0..R)
        .map(|r| (0..C).map(|c| m[(r, c)]).collect())
        .collect()
}

/// [`PhaseEntry::eval`] for a generated phase.
pub fn eval_phase<P: Phase<N, U>, const N: usize, const U: usize>(
    params: &[f64],
    q: &[f64],
    qd: &[f64],
) -> Result<DynamicsReport, EvalError> {
    let m: P::Model = model(params)?;
    let (q, qd) = (vector::<N>("q", q)?, vector::<N>("qd", qd)?);
    let d = P::dynamics(&m, &q, &qd);
    Ok(DynamicsReport {
        mass: rows(&d.mass),
        coriolis: rows(&d.coriolis),
        gravity: d.gravity.iter().copied().collect(),
        input: rows(&d.input),
        kinetic_energy: P::kinetic_energy(&m, &q, &qd),
        potential_energy: P::potential_energy(&m, &q),
    })
}

/// [`PhaseEntry::derivatives`] for a generated phase.
pub fn eval_derivatives<P: Phase<N, U>, const N: usize, const U: usize>(
    params: &[f64],
    q: &[f64],
    qd: &[f64],
    u: &[f64],
) -> Result<DerivativesReport, EvalError> {
    let m: P::Model = model(params)?;
    let (q, qd) = (vector::<N>("q", q)?, vector::<N>("qd", qd)?);
    let u = vector::<U>("u", u)?;
    let (d, der) = P::derivatives(&m, &q, &qd);
    let input_q = match &der.input {
        Some(b) => b.iter().map(rows).collect(),
        None => vec![vec![vec![0.0; U]; N]; N],
    };
    let acceleration = crate::model::linearize::acceleration_jacobians(&d, &der, &qd, &u)
        .ok()
        .map(|a| AccelerationReport {
            qdd: a.qdd.iter().copied().collect(),
            d_q: rows(&a.d_q),
            d_qd: rows(&a.d_qd),
            d_u: rows(&a.d_u),
        });
    Ok(DerivativesReport {
        mass_q: der.mass.iter().map(rows).collect(),
        coriolis_q: rows(&der.coriolis_q),
        coriolis_qd: rows(&der.coriolis_qd),
        gravity_q: rows(&der.gravity),
        input_q,
        acceleration,
    })
}

/// [`PhaseEntry::positions`] for a generated phase.
pub fn phase_positions<P: Phase<N, U>, const N: usize, const U: usize>(
    params: &[f64],
    q: &[f64],
) -> Result<Vec<[f64; 2]>, EvalError> {
    let m: P::Model = model(params)?;
    let q = vector::<N>("q", q)?;
    Ok((0..P::POINTS.len())
        .filter_map(|i| P::position(&m, &q, i))
        .map(|p| [p.x, p.y])
        .collect())
}

/// [`EventEntry::guard`] for a generated event.
pub fn eval_guard<E: Event<NA, NB>, const NA: usize, const NB: usize>(
    params: &[f64],
    q: &[f64],
    qd: &[f64],
) -> Result<f64, EvalError> {
    let m: E::Model = model(params)?;
    Ok(E::guard(
        &m,
        &vector::<NA>("q", q)?,
        &vector::<NA>("qd", qd)?,
    ))
}

/// [`EventEntry::guard_gradient`] for a generated event.
pub fn eval_guard_gradient<E: Event<NA, NB>, const NA: usize, const NB: usize>(
    params: &[f64],
    q: &[f64],
    qd: &[f64],
) -> Result<(Vec<f64>, Vec<f64>), EvalError> {
    let m: E::Model = model(params)?;
    let g = E::guard_gradient(&m, &vector::<NA>("q", q)?, &vector::<NA>("qd", qd)?);
    Ok((
        g.q.iter().copied().collect(),
        g.qd.iter().copied().collect(),
    ))
}

/// [`EventEntry::apply`] for a generated event.
pub fn apply_event<E: Event<NA, NB>, const NA: usize, const NB: usize>(
    params: &[f64],
    q: &[f64],
    qd: &[f64],
) -> Result<EventReport, EvalError> {
    let m: E::Model = model(params)?;
    let out = E::apply(&m, &vector::<NA>("q", q)?, &vector::<NA>("qd", qd)?)
        .map_err(|e| EvalError::SingularImpact(e.to_string()))?;
    Ok(EventReport {
        q: out.q.iter().copied().collect(),
        qd: out.qd.iter().copied().collect(),
        frame_shift: [out.frame_shift.x, out.frame_shift.y],
        momenta: out
            .momenta
            .map(|(b, a)| (b.iter().copied().collect(), a.iter().copied().collect())),
    })
}

/// [`ModelEntry::mass_values`] for a generated model.
pub fn mass_values<M: ModelParams>(params: &[f64]) -> Result<Vec<f64>, EvalError> {
    Ok(model::<M>(params)?.masses())
}

/// The bodies' moments of inertia for given parameters.
pub fn inertia_values<M: ModelParams>(params: &[f64]) -> Result<Vec<f64>, EvalError> {
    Ok(model::<M>(params)?.inertias())
}
