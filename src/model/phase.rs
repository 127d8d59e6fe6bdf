//! The interface every generated phase and event implements, and the types they return.
//!
//! A phase's equations of motion are `M(q) q̈ + h(q, q̇) q̇ + G(q) = B(q) u`
//! (paper eqs. 3 and 5); an event maps the state at its guard's zero crossing
//! into the next phase (eqs. 6–12).

use nalgebra::{SMatrix, SVector, Vector2};

/// M, h, G and B of one phase at one state.
#[derive(Clone, Debug, PartialEq)]
pub struct Dynamics<const N: usize, const U: usize> {
    /// Mass matrix M(q), symmetric positive definite.
    pub mass: SMatrix<f64, N, N>,
    /// Coriolis/centrifugal matrix h(q, q̇) from Christoffel symbols: Ṁ − 2h is skew-symmetric.
    pub coriolis: SMatrix<f64, N, N>,
    /// Gradient of the potential energy (gravity and springs), G(q).
    pub gravity: SVector<f64, N>,
    /// Input matrix B(q) from the actuators' virtual work.
    pub input: SMatrix<f64, N, U>,
}

impl<const N: usize, const U: usize> Dynamics<N, U> {
    /// Generalized accelerations `q̈ = M⁻¹ (B u − h q̇ − G)`, or `None` if M is not positive definite.
    pub fn acceleration(
        &self,
        qd: &SVector<f64, N>,
        u: &SVector<f64, U>,
    ) -> Option<SVector<f64, N>> {
        let rhs = self.input * u - self.coriolis * qd - self.gravity;
        crate::numerics::linalg::solve_spd(&self.mass, &rhs)
    }

    /// `q̈ = M⁻¹ (B u + f_ext − h q̇ − G)` with an external generalized force `f_ext`.
    pub fn acceleration_with(
        &self,
        qd: &SVector<f64, N>,
        u: &SVector<f64, U>,
        ext: &SVector<f64, N>,
    ) -> Option<SVector<f64, N>> {
        let rhs = self.input * u + ext - self.coriolis * qd - self.gravity;
        crate::numerics::linalg::solve_spd(&self.mass, &rhs)
    }
}

/// The derivatives of one phase's M, h q̇, G and B at one state (generated with
/// [`Phase::derivatives`]): the pieces of the closed-form Jacobians of
/// `q̈ = M⁻¹ (B u − h q̇ − G)` that `crate::model::linearize` assembles.
#[derive(Clone, Debug, PartialEq)]
pub struct DynamicsDerivatives<const N: usize, const U: usize> {
    /// `mass[k] = ∂M/∂q_k`.
    pub mass: [SMatrix<f64, N, N>; N],
    /// `∂(h q̇)/∂q`: column `k` is `∂(h(q, q̇) q̇)/∂q_k`.
    pub coriolis_q: SMatrix<f64, N, N>,
    /// `∂(h q̇)/∂q̇`, which is `2h` for h from Christoffel symbols.
    pub coriolis_qd: SMatrix<f64, N, N>,
    /// `∂G/∂q` (the Hessian of the potential energy, symmetric): column `k` is `∂G/∂q_k`.
    pub gravity: SMatrix<f64, N, N>,
    /// `input[k] = ∂B/∂q_k`, or `None` when the model's B does not depend on q.
    pub input: Option<[SMatrix<f64, N, U>; N]>,
}

/// The gradient of an event's guard `g(q, q̇)`.
#[derive(Clone, Debug, PartialEq)]
pub struct GuardGradient<const N: usize> {
    /// `∂g/∂q`.
    pub q: SVector<f64, N>,
    /// `∂g/∂q̇`.
    pub qd: SVector<f64, N>,
}

/// Position, velocity Jacobian and J̇·q̇ of a point in a phase's frame.
#[derive(Clone, Debug, PartialEq)]
pub struct PointKinematics<const N: usize> {
    /// Position (x, y).
    pub position: Vector2<f64>,
    /// ∂position/∂q; the point's velocity is `jacobian · q̇`.
    pub jacobian: SMatrix<f64, 2, N>,
    /// J̇ q̇; the point's acceleration is `jacobian · q̈ + jdot_qd`.
    pub jdot_qd: Vector2<f64>,
}

/// LaTeX of one phase's matrices.
#[derive(Clone, Copy, Debug)]
pub struct Latex {
    /// M(q).
    pub mass: &'static str,
    /// h(q, q̇).
    pub coriolis: &'static str,
    /// G(q).
    pub gravity: &'static str,
    /// B.
    pub input: &'static str,
}

pub use crate::numerics::integrate::Crossing;

/// The state just after an event.
#[derive(Clone, Debug, PartialEq)]
pub struct EventOutcome<const N: usize> {
    /// Coordinates in the new phase.
    pub q: SVector<f64, N>,
    /// Velocities in the new phase.
    pub qd: SVector<f64, N>,
    /// Where the new phase's frame origin is, in the old phase's frame
    /// (the new stance foot after a touchdown; zero when the frame is kept).
    pub frame_shift: Vector2<f64>,
    /// For impacts: the conserved quantities before and after.
    pub momenta: Option<(SVector<f64, N>, SVector<f64, N>)>,
}

/// The linear system of an impact, `A⁺(q⁺) q̇⁺ = A⁻(q⁻) q̇⁻`.
#[derive(Clone, Debug, PartialEq)]
pub struct ImpactMatrices<const NA: usize, const NB: usize> {
    /// Coordinates after the impact and relabeling.
    pub q_plus: SVector<f64, NB>,
    /// Momenta as functions of the velocities before the impact.
    pub a_minus: SMatrix<f64, NB, NA>,
    /// Momenta as functions of the velocities after the impact.
    pub a_plus: SMatrix<f64, NB, NB>,
    /// The new frame's origin in the old frame.
    pub frame_shift: Vector2<f64>,
}

/// The impact's momentum matrix A⁺ was singular at this configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct SingularImpact {
    /// Coordinates after relabeling, where A⁺ is singular.
    pub q_plus: Vec<f64>,
}

impl std::fmt::Display for SingularImpact {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "the impact's momentum equations are singular at q+ = {:?}",
            self.q_plus
        )
    }
}

impl std::error::Error for SingularImpact {}

/// Solves an impact's momentum balance for the velocities after it.
pub fn resolve_impact<const NA: usize, const NB: usize>(
    m: &ImpactMatrices<NA, NB>,
    qd_minus: &SVector<f64, NA>,
) -> Result<EventOutcome<NB>, SingularImpact> {
    let before = m.a_minus * qd_minus;
    let singular = || SingularImpact {
        q_plus: m.q_plus.iter().copied().collect(),
    };
    let qd = crate::numerics::linalg::solve(m.a_plus, before).ok_or_else(singular)?;
    let after = m.a_plus * qd;
    Ok(EventOutcome {
        q: m.q_plus,
        qd,
        frame_shift: m.frame_shift,
        momenta: Some((before, after)),
    })
}

/// A generated model: parameter values and the masses of its points.
pub trait ModelParams: Sized {
    /// Parameter names, in model-file order.
    const PARAM_NAMES: &'static [&'static str];
    /// Builds the model from values in [`ModelParams::PARAM_NAMES`] order.
    fn from_values(values: &[f64]) -> Option<Self>;
    /// The parameter values.
    fn values(&self) -> Vec<f64>;
    /// Point masses, in the order of the phases' first points.
    fn masses(&self) -> Vec<f64>;
    /// Moments of inertia of the rigid bodies about their centres, in `BODIES` order.
    fn inertias(&self) -> Vec<f64>;
}

/// A generated phase with `N` coordinates and `U` inputs.
pub trait Phase<const N: usize, const U: usize> {
    /// The generated model type.
    type Model: ModelParams;
    /// Phase name.
    const NAME: &'static str;
    /// Coordinate names.
    const COORDINATES: [&'static str; N];
    /// Input names.
    const INPUTS: [&'static str; U];
    /// Points: masses, then massless points, then `com`.
    const POINTS: &'static [&'static str];
    /// LaTeX of the matrices.
    const LATEX: Latex;
    /// M, h, G, B.
    fn dynamics(model: &Self::Model, q: &SVector<f64, N>, qd: &SVector<f64, N>) -> Dynamics<N, U>;
    /// M, h, G, B and their derivatives, computed together (shared subexpressions); see
    /// `crate::model::linearize` for the Jacobians they give.
    fn derivatives(
        model: &Self::Model,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
    ) -> (Dynamics<N, U>, DynamicsDerivatives<N, U>);
    /// Kinetic energy.
    fn kinetic_energy(model: &Self::Model, q: &SVector<f64, N>, qd: &SVector<f64, N>) -> f64;
    /// Potential energy (gravity from y = 0, springs).
    fn potential_energy(model: &Self::Model, q: &SVector<f64, N>) -> f64;
    /// Kinematics of point `index`.
    fn point(
        model: &Self::Model,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        index: usize,
    ) -> Option<PointKinematics<N>>;
    /// Position of point `index`.
    fn position(model: &Self::Model, q: &SVector<f64, N>, index: usize) -> Option<Vector2<f64>>;
    /// Index of a point by name.
    fn point_index(name: &str) -> Option<usize> {
        Self::POINTS.iter().position(|p| *p == name)
    }
}

/// A generated event from a phase with `NA` coordinates to one with `NB`.
pub trait Event<const NA: usize, const NB: usize> {
    /// The generated model type.
    type Model: ModelParams;
    /// Event name.
    const NAME: &'static str;
    /// Phase before.
    const FROM: &'static str;
    /// Phase after.
    const TO: &'static str;
    /// Crossing direction of the guard.
    const DIRECTION: Crossing;
    /// The point (index in the phases' `POINTS`) that each point is after the event's
    /// relabeling (legs swap at a touchdown).
    const RELABEL: &'static [usize];
    /// Coordinates of the new phase that the event always sets to the same value.
    const FIXED: [bool; NB];
    /// Those values (NaN for the others).
    fn fixed_values(model: &Self::Model) -> [f64; NB];
    /// The guard function.
    fn guard(model: &Self::Model, q: &SVector<f64, NA>, qd: &SVector<f64, NA>) -> f64;
    /// The guard's gradient.
    fn guard_gradient(
        model: &Self::Model,
        q: &SVector<f64, NA>,
        qd: &SVector<f64, NA>,
    ) -> GuardGradient<NA>;
    /// The map into the next phase.
    fn apply(
        model: &Self::Model,
        q: &SVector<f64, NA>,
        qd: &SVector<f64, NA>,
    ) -> Result<EventOutcome<NB>, SingularImpact>;
}
