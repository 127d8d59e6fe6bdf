//! The integration tests, in one binary: the generic code they instantiate (the simulator,
//! the integrators, the controllers for the paper's robot) compiles once instead of once per
//! file (`cargo test --workspace --release` builds in about a minute less on 2 cores).

mod biped_events;
mod cli;
#[allow(dead_code)]
mod common;
mod constrained;
mod ftc;
mod gait;
mod generated_dynamics;
mod integrators;
mod jacobians;
mod lqr;
mod reproduce;
mod robots;
mod rosenbrock;
mod shards;
