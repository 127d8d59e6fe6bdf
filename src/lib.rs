//! stride: closed-form dynamics generated at build time from declarative robot models,
//! for simulating, analysing and controlling running bipeds.
//!
//! Each file in `model/` becomes a module of [`models`] (see `codegen/`):
//! `models::<model>::stance::dynamics(&model, &q, &qd)` returns M, h, G and B of its stance
//! phase, and a model with a `[robot]` table gets a type `models::<model>::Robot` implementing
//! [`model::robot::Robot`], which every algorithm below takes; [`model::registry`] finds models by name and
//! `models::visit_robot` runs generic code on a robot picked by name.
//!
//! A passive gait of the paper's robot and one step from it, on a robot found by name
//! ([`catalog::RobotHandle`]: no type parameters above the Poincaré section):
//!
//! ```
//! use stride::catalog::RobotHandle;
//! use stride::gaits::poincare::SearchOptions;
//!
//! let robot = RobotHandle::load("telescopic_biped").unwrap();
//! let gait = robot.gait_at(3.0, &SearchOptions::default()).unwrap();
//! // a fixed point of the stride-to-stride map: P(x*) = x*
//! let step = robot.apply(&gait.x).unwrap();
//! let miss = stride::sim::deviation::dist(&step.x_next, &gait.x);
//! assert!(miss < 1e-7, "{miss}");
//! assert!((step.speed - 3.0).abs() < 1e-9);
//! ```
//!
//! `examples/` has runnable programs (`cargo run --release --example passive_gait`).
//! Robots of your own, in your own crate: generate them with `stride-codegen` and
//! `runtime_path("::stride")`, and make their handles with [`catalog::RobotHandle::from_robot`]
//! (`templates/robot` in the repository is such a crate).
//!
//! Features: `paper` (default) builds the paper's outputs ([`paper::reproduce`], [`paper::figures`],
//! [`paper::report`]: plotters, the embedded font, progress bars); `cli` (default, needs `paper`)
//! builds the `stride` binary (clap). A library user who needs neither writes
//! `stride = { version = "…", default-features = false }` and compiles none of those crates.
//!
//! Where the paper *Finite-time control strategy for the running of a telescopic leg biped
//! robot* lives in the code:
//!
//! | paper | module |
//! |---|---|
//! | eqs. (1)–(5): Lagrange, `M q̈ + h q̇ + G = B u` | generated (`codegen/src/mechanics.rs`), [`model::phase`] |
//! | eq. (6): takeoff; eqs. (7)–(12): touchdown relabeling and momenta | generated events, [`model::phase::resolve_impact`] |
//! | section 2: the hybrid step, its failures | [`sim::hybrid`], [`numerics::integrate`] (Dormand–Prince 5(4), DOP853, Rosenbrock Rodas4 / Rodas5P, events) |
//! | section 4.1: Poincaré map, passive gaits and their family | [`gaits::poincare`] |
//! | Floquet modes of the Poincaré Jacobian (multipliers, right and left eigenvectors; faer) | [`numerics::floquet`] |
//! | the central-difference Jacobian (the check of the variational one; the gait search's option) | [`numerics::jacobian`] |
//! | closed-form Jacobians of q̈ and of the state right-hand side, from generated derivatives | [`model::linearize`] |
//! | the derivatives of a whole step by its variational equations and the saltation at its events (∂P/∂x, the LQR's A and B) | [`sim::variational`] |
//! | eqs. (13)–(23): the finite-time controller; ZMP and ground reaction | [`control::ftc`] |
//! | section 4.1: the 1 / 4 / 8 % runs, eq. (25) gain search, section 4.3 threshold | [`experiments::controlled`] |
//! | section 4.2: the event-based discrete LQR | [`control::lqr`], [`numerics::dare`] (checked by [`numerics::dare_pencil`]) |
//! | beyond the paper: a sampled stance controller that keeps the ZMP in the foot, the contact and the friction cone (a QP per sample: a dense active-set method, [`numerics::qp`], or Clarabel) | [`control::constrained`] |
//! | beyond the paper: the regions the three stance controllers recover on a real foot | [`experiments::regions`] |
//! | deviations and directions | [`sim::deviation`] |
//! | beyond the paper: which parameter values give a passive gait at a target speed | [`experiments::design`] |
//! | beyond the paper: gaits symmetric about mid-stance, found by shooting from mid-stance (seeds wherever the robot mirrors) | [`gaits::symmetric`] |
//! | beyond the paper: the one gait search behind `gait`, `gaits` and `design` (every seed source, every family, branches, parameter continuation) | [`gaits::atlas`] |
//! | beyond the paper: following a gait family along its curve, its folds and branch points (faer) | [`gaits::continuation`] |
//! | beyond the paper: what sets the foot length (one setting changed at a time) | [`paper::sensitivity`] |
//! | `--shard K/N` and `stride merge`: sweeps split across machines | [`experiments::shard`] |
//! | the figures, animations and `report.md` of `stride reproduce` | [`paper::reproduce`], [`paper::figures`], [`paper::report`], [`sim::trajectory`] |
#![warn(missing_docs)]

// The runtime's own unit tests need no generated model (the suite in tests/ runs every
// model), so their build leaves the generated code and its lookups out.
pub mod active;
#[cfg(not(test))]
pub mod catalog;
#[doc(hidden)]
pub mod codegen_api;
pub mod control;
pub mod experiments;
pub mod gaits;
pub mod model;
pub mod numerics;
#[cfg(feature = "paper")]
pub mod paper;
pub mod sim;

/// The generated models, one module per file in `model/`.
#[cfg(not(test))]
pub mod models {
    include!(concat!(env!("OUT_DIR"), "/models.rs"));
}

#[cfg(not(test))]
pub use catalog::find_model;
pub use model::phase::{
    Crossing, Dynamics, DynamicsDerivatives, Event, EventOutcome, GuardGradient, ImpactMatrices,
    ModelParams, Phase, PointKinematics,
};
pub use model::registry::ModelEntry;
pub use model::robot::{Robot, RobotVisitor, Roles};
