//! Active running gaits: the periodic gait at a speed that minimizes the actuators' effort
//! under contact (N, friction), ZMP (eq. 25), leg and actuator limits, with the stance inputs
//! a schedule in time and the flight passive or not; found by SQP with gradients from the
//! step's variational equations, and followed in speed from a passive gait
//! (`stride optimize`). The paper's experiments run on the one at its 10 m/s.

pub mod optimize;
pub mod problem;
pub mod schedule;
pub mod sqp;
pub mod step;
