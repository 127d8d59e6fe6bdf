//! The integration tests, in one binary: the generic code they instantiate (the simulator,
//! the integrators, the controllers for the paper's robot) compiles once instead of once per
//! file (the 13 binaries took 196 s of compile time together in a clean build, this one
//! builds in 43 s on a warm one).

mod active;
mod active_control;
mod active_cost;
mod active_robots;
mod biped_events;
mod bounded;
mod cli;
#[allow(dead_code)]
mod common;
mod constrained;
mod ftc;
mod gait;
mod generated_dynamics;
mod integrators;
mod jacobians;
mod layers;
mod lqr;
mod reproduce;
mod robots;
mod rosenbrock;
mod shards;
mod symmetric;
mod variational;
