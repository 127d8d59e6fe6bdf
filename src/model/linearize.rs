//! Closed-form Jacobians of a phase's dynamics, assembled from its generated derivatives
//! ([`Phase::derivatives`]): `∂q̈/∂q`, `∂q̈/∂q̇` and `∂q̈/∂u` of
//! `q̈ = M⁻¹ (B u + f − h q̇ − G)` (paper eqs. 3 and 5), and the Jacobian of the first-order
//! right-hand side `[q̇; q̈]` of the state `x = [q; q̇]` that a stiff integrator or a
//! variational equation needs.
//!
//! Differentiating `M q̈ = B u + f − h q̇ − G` by `q_k` gives
//! `M ∂q̈/∂q_k = ∂B/∂q_k u − ∂(h q̇)/∂q_k − ∂G/∂q_k − ∂M/∂q_k q̈`; by `q̇`,
//! `M ∂q̈/∂q̇ = −∂(h q̇)/∂q̇`; by `u`, `M ∂q̈/∂u = B`. The generalized force `f` is held
//! fixed: a caller whose `f` depends on the state adds `M⁻¹ ∂f/∂x` (M⁻¹ is returned).

use crate::model::phase::{Dynamics, DynamicsDerivatives, Phase};
use nalgebra::{DMatrix, DVector, SMatrix, SVector};

/// `q̈` and its Jacobians at one state and input.
#[derive(Clone, Debug, PartialEq)]
pub struct AccelerationJacobians<const N: usize, const U: usize> {
    /// `q̈ = M⁻¹ (B u + f − h q̇ − G)`.
    pub qdd: SVector<f64, N>,
    /// `∂q̈/∂q`.
    pub d_q: SMatrix<f64, N, N>,
    /// `∂q̈/∂q̇`.
    pub d_qd: SMatrix<f64, N, N>,
    /// `∂q̈/∂u = M⁻¹ B`.
    pub d_u: SMatrix<f64, N, U>,
    /// `M⁻¹`, which is `∂q̈/∂f` for an external generalized force `f`.
    pub mass_inverse: SMatrix<f64, N, N>,
}

/// Why the Jacobians could not be assembled.
#[derive(Clone, Debug, PartialEq)]
pub enum LinearizeError {
    /// The mass matrix is not positive definite (or not finite) at this state.
    MassNotPositiveDefinite,
    /// A Jacobian entry is not finite (the state or input was not finite, or overflowed).
    NotFinite,
}

impl std::fmt::Display for LinearizeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LinearizeError::MassNotPositiveDefinite => {
                write!(f, "the mass matrix is not positive definite at this state")
            }
            LinearizeError::NotFinite => write!(f, "a Jacobian entry is not finite"),
        }
    }
}

impl std::error::Error for LinearizeError {}

/// M⁻¹ by one symmetric positive definite solve per column.
fn spd_inverse<const N: usize>(
    mass: &SMatrix<f64, N, N>,
) -> Result<SMatrix<f64, N, N>, LinearizeError> {
    let mut inv = SMatrix::<f64, N, N>::zeros();
    for j in 0..N {
        let mut unit = SVector::<f64, N>::zeros();
        unit[j] = 1.0;
        let col = crate::numerics::linalg::solve_spd(mass, &unit)
            .ok_or(LinearizeError::MassNotPositiveDefinite)?;
        inv.set_column(j, &col);
    }
    Ok(inv)
}

/// `q̈` and its Jacobians with respect to `q`, `q̇` and `u`, from a phase's dynamics and
/// derivatives at one state (both from [`Phase::derivatives`]).
pub fn acceleration_jacobians<const N: usize, const U: usize>(
    dynamics: &Dynamics<N, U>,
    derivatives: &DynamicsDerivatives<N, U>,
    qd: &SVector<f64, N>,
    u: &SVector<f64, U>,
) -> Result<AccelerationJacobians<N, U>, LinearizeError> {
    acceleration_jacobians_with(dynamics, derivatives, qd, u, &SVector::zeros())
}

/// [`acceleration_jacobians`] with an external generalized force `ext` (held fixed).
pub fn acceleration_jacobians_with<const N: usize, const U: usize>(
    dynamics: &Dynamics<N, U>,
    derivatives: &DynamicsDerivatives<N, U>,
    qd: &SVector<f64, N>,
    u: &SVector<f64, U>,
    ext: &SVector<f64, N>,
) -> Result<AccelerationJacobians<N, U>, LinearizeError> {
    let mass_inverse = spd_inverse(&dynamics.mass)?;
    let force = dynamics.input * u + ext - dynamics.coriolis * qd - dynamics.gravity;
    let qdd = mass_inverse * force;
    // column k: ∂B/∂q_k u − ∂(h q̇)/∂q_k − ∂G/∂q_k − ∂M/∂q_k q̈
    let mut rhs_q = -derivatives.coriolis_q - derivatives.gravity;
    for k in 0..N {
        let mut col = -(derivatives.mass[k] * qdd);
        if let Some(db) = &derivatives.input {
            col += db[k] * u;
        }
        let mut c = rhs_q.column_mut(k);
        c += col;
    }
    let out = AccelerationJacobians {
        qdd,
        d_q: mass_inverse * rhs_q,
        d_qd: -(mass_inverse * derivatives.coriolis_qd),
        d_u: mass_inverse * dynamics.input,
        mass_inverse,
    };
    let finite = out.qdd.iter().all(|v| v.is_finite())
        && out.d_q.iter().all(|v| v.is_finite())
        && out.d_qd.iter().all(|v| v.is_finite())
        && out.d_u.iter().all(|v| v.is_finite());
    if finite {
        Ok(out)
    } else {
        Err(LinearizeError::NotFinite)
    }
}

/// The first-order right-hand side `f(x, u) = [q̇; q̈]` of the state `x = [q; q̇]` and its
/// Jacobians, in the state's ordering (the `q` block, then the `q̇` block).
#[derive(Clone, Debug, PartialEq)]
pub struct RhsJacobian {
    /// `f(x, u) = [q̇; q̈]`, length 2N.
    pub rhs: DVector<f64>,
    /// `∂f/∂x = [[0, I], [∂q̈/∂q, ∂q̈/∂q̇]]`, 2N × 2N.
    pub state: DMatrix<f64>,
    /// `∂f/∂u = [0; M⁻¹ B]`, 2N × U.
    pub input: DMatrix<f64>,
}

impl RhsJacobian {
    /// Lays out the acceleration Jacobians at velocities `qd` as the right-hand side's.
    pub fn from_acceleration<const N: usize, const U: usize>(
        qd: &SVector<f64, N>,
        acc: &AccelerationJacobians<N, U>,
    ) -> RhsJacobian {
        let mut rhs = DVector::zeros(2 * N);
        rhs.rows_mut(0, N).copy_from(qd);
        rhs.rows_mut(N, N).copy_from(&acc.qdd);
        let mut state = DMatrix::zeros(2 * N, 2 * N);
        let mut input = DMatrix::zeros(2 * N, U);
        write_blocks(acc, &mut state, &mut input);
        RhsJacobian { rhs, state, input }
    }
}

/// Writes `∂f/∂x` and `∂f/∂u` of [`RhsJacobian`] into 2N × 2N and 2N × U matrices (the
/// zero blocks too), so that a caller can reuse its storage.
fn write_blocks<const N: usize, const U: usize>(
    acc: &AccelerationJacobians<N, U>,
    state: &mut DMatrix<f64>,
    input: &mut DMatrix<f64>,
) {
    write_state_jacobian(&acc.d_q, &acc.d_qd, state);
    input.view_mut((0, 0), (N, U)).fill(0.0);
    input.view_mut((N, 0), (N, U)).copy_from(&acc.d_u);
}

/// Writes `∂f/∂x = [[0, I], [d_q, d_qd]]` of `f = [q̇; q̈]` into a 2N × 2N matrix (the zero
/// blocks too), given `d_q = ∂q̈/∂q` and `d_qd = ∂q̈/∂q̇` (of the open loop, or of a closed
/// loop with the input's derivatives folded in).
///
/// # Panics
/// If `state` is not 2N × 2N.
pub fn write_state_jacobian<const N: usize>(
    d_q: &SMatrix<f64, N, N>,
    d_qd: &SMatrix<f64, N, N>,
    state: &mut DMatrix<f64>,
) {
    assert_eq!(state.shape(), (2 * N, 2 * N), "∂f/∂x must be 2N × 2N");
    state.view_mut((0, 0), (N, N)).fill(0.0);
    state
        .view_mut((0, N), (N, N))
        .copy_from(&SMatrix::<f64, N, N>::identity());
    state.view_mut((N, 0), (N, N)).copy_from(d_q);
    state.view_mut((N, N), (N, N)).copy_from(d_qd);
}

/// `f(x, u) = [q̇; q̈]` and its Jacobians `∂f/∂x` (2N × 2N) and `∂f/∂u` (2N × U) for phase
/// `P` at `x = [q; q̇]` and input `u`: one generated [`Phase::derivatives`] call, one M⁻¹.
pub fn rhs_jacobian<P: Phase<N, U>, const N: usize, const U: usize>(
    model: &P::Model,
    q: &SVector<f64, N>,
    qd: &SVector<f64, N>,
    u: &SVector<f64, U>,
) -> Result<RhsJacobian, LinearizeError> {
    let (d, der) = P::derivatives(model, q, qd);
    let acc = acceleration_jacobians(&d, &der, qd, u)?;
    Ok(RhsJacobian::from_acceleration(qd, &acc))
}

/// [`rhs_jacobian`] into the caller's matrices (no allocation; for an integrator that
/// factors `I − γ h ∂f/∂x` every step): `state` must be 2N × 2N and `input` 2N × U.
/// Returns q̈ (the lower half of `f`; the upper half is `qd`).
///
/// # Panics
/// If `state` or `input` has the wrong shape.
pub fn rhs_jacobian_into<P: Phase<N, U>, const N: usize, const U: usize>(
    model: &P::Model,
    q: &SVector<f64, N>,
    qd: &SVector<f64, N>,
    u: &SVector<f64, U>,
    state: &mut DMatrix<f64>,
    input: &mut DMatrix<f64>,
) -> Result<SVector<f64, N>, LinearizeError> {
    assert_eq!(state.shape(), (2 * N, 2 * N), "∂f/∂x must be 2N × 2N");
    assert_eq!(input.shape(), (2 * N, U), "∂f/∂u must be 2N × U");
    let (d, der) = P::derivatives(model, q, qd);
    let acc = acceleration_jacobians(&d, &der, qd, u)?;
    write_blocks(&acc, state, input);
    Ok(acc.qdd)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pendulum_s_jacobians_are_its_own() {
        // a pendulum m l² q̈ = −m g l sin q + u: ∂q̈/∂q = −(g/l) cos q, ∂q̈/∂u = 1/(m l²)
        let (m, l, g, q) = (2.0, 0.5, 9.8, 0.4f64);
        let i = m * l * l;
        let dynamics = Dynamics::<1, 1> {
            mass: SMatrix::from_element(i),
            coriolis: SMatrix::zeros(),
            gravity: SVector::from_element(m * g * l * q.sin()),
            input: SMatrix::from_element(1.0),
        };
        let derivatives = DynamicsDerivatives::<1, 1> {
            mass: [SMatrix::zeros()],
            coriolis_q: SMatrix::zeros(),
            coriolis_qd: SMatrix::zeros(),
            gravity: SMatrix::from_element(m * g * l * q.cos()),
            input: None,
        };
        let u = SVector::from_element(0.3);
        let a = acceleration_jacobians(&dynamics, &derivatives, &SVector::zeros(), &u).unwrap();
        assert!((a.qdd[0] - (0.3 - m * g * l * q.sin()) / i).abs() < 1e-14);
        assert!((a.d_q[(0, 0)] + g / l * q.cos()).abs() < 1e-13);
        assert!((a.d_u[(0, 0)] - 1.0 / i).abs() < 1e-14);
        let r = RhsJacobian::from_acceleration(&SVector::zeros(), &a);
        assert_eq!(r.state[(0, 1)], 1.0);
        assert_eq!(r.state[(0, 0)], 0.0);
        assert_eq!(r.state[(1, 0)], a.d_q[(0, 0)]);
        assert_eq!(r.input[(0, 0)], 0.0);
        // a mass matrix that is not positive definite is a typed outcome
        let mut bad = dynamics.clone();
        bad.mass = SMatrix::from_element(-1.0);
        assert_eq!(
            acceleration_jacobians(&bad, &derivatives, &SVector::zeros(), &u),
            Err(LinearizeError::MassNotPositiveDefinite)
        );
        let nan = SVector::from_element(f64::NAN);
        assert!(acceleration_jacobians(&dynamics, &derivatives, &SVector::zeros(), &nan).is_err());
    }
}
