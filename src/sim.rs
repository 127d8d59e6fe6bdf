//! Simulation of the hybrid running step (the paper's section 2: stance → takeoff (eq. 6) →
//! flight → touchdown (eqs. 7–12)), its failures, recorded trajectories, the step's
//! variational equations, and the deviations the experiments start from.

pub mod deviation;
pub mod hybrid;
pub mod trajectory;
pub mod variational;
