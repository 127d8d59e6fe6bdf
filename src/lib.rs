//! stride: closed-form dynamics generated at build time from declarative robot models,
//! for simulating, analysing and controlling running bipeds.
//!
//! Each file in `model/` becomes a module of [`models`] (see `codegen/`):
//! `models::<model>::stance::dynamics(&model, &q, &qd)` returns M, h, G and B
//! of the paper's stance phase; [`registry`] finds models and phases by name.
#![warn(missing_docs)]

pub mod dare;
pub mod experiments;
pub mod figures;
pub mod ftc;
pub mod gait;
pub mod hybrid;
pub mod integrate;
pub mod linalg;
pub mod lqr;
pub mod phase;
pub mod registry;
pub mod report;
pub mod reproduce;
pub mod robot;
pub mod simulate;
pub mod trajectory;

/// The generated models, one module per file in `model/`.
pub mod models {
    include!(concat!(env!("OUT_DIR"), "/models.rs"));
}

pub use phase::{
    Crossing, Dynamics, Event, EventOutcome, ImpactMatrices, ModelParams, Phase, PointKinematics,
};
pub use registry::{find_model, ModelEntry};
