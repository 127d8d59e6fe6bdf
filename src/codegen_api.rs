//! The items generated code names; nothing else in the crate is named by `codegen/`'s output,
//! so the runtime can be reorganized without touching codegen.
//!
//! Every path that `stride-codegen` emits into `models::*` is `<runtime>::codegen_api::<item>`
//! (`crate::codegen_api::…` inside stride, `::stride::codegen_api::…` in another crate); the
//! codegen test `generated_code_names_only_codegen_api` checks that. Moving one of these items
//! to another module means changing only its `pub use` line here.

// The fixed-size vectors and matrices of the generated dynamics, through the runtime, so that
// a crate with generated models needs no nalgebra dependency of its own (nor the same version).
pub use nalgebra;

pub use crate::gaits::poincare::PoincareMap;
pub use crate::model::phase::{
    resolve_impact, Crossing, Dynamics, DynamicsDerivatives, Event, EventOutcome, GuardGradient,
    ImpactMatrices, Latex, ModelParams, Phase, PointKinematics, SingularImpact,
};
pub use crate::model::registry::{
    apply_event, eval_derivatives, eval_guard, eval_guard_gradient, eval_phase, inertia_values,
    mass_values, phase_positions, BodyEntry, EventEntry, EventLatex, ModelEntry, PhaseEntry,
};
pub use crate::model::robot::{Robot, RobotVisitor, Roles};
pub use crate::sim::hybrid::Hybrid;
pub use crate::sim::trajectory::Trajectory;
