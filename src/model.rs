//! The model interface: what generated code implements and what the runtime reads of it.
//!
//! [`phase`] holds the traits every generated phase and event implements, eqs. (1)–(5)
//! (`M q̈ + h q̇ + G = B u`) and the impact of eqs. (7)–(12); [`robot`] the bundle of one
//! running robot (phases, events, declared roles); [`registry`] the slice-based entries of
//! every model; [`linearize`] the closed-form Jacobians assembled from generated derivatives.

pub mod linearize;
pub mod phase;
pub mod registry;
pub mod robot;
