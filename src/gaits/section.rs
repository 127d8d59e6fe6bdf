//! The Poincaré map of a running robot as an object-safe trait: what the gait search, the
//! family, its continuation and the atlas ask of the map. They are written once, on
//! `dyn SectionMap` (the section state is a slice), not once per robot: only the map's own
//! step and seeds, here behind the trait, are generic over the robot.
//!
//! A [`crate::gaits::poincare::PoincareMap`] dereferences to `dyn SectionMap`, so
//! `map.find_gait(…)` calls the one search on any robot's map.

use crate::gaits::poincare::{SearchOptions, StepSummary};
use crate::gaits::symmetric::SymmetricOptions;
use crate::model::robot::Roles;
use crate::sim::hybrid::{Failure, Limits};
use nalgebra::{DMatrix, DVector};

/// `P(x)` of one robot: one passive step from the section state `x`, its derivatives, and the
/// robot facts the search needs.
pub trait SectionMap: Sync {
    /// The robot's name.
    fn name(&self) -> &'static str;
    /// Dimension of the section state.
    fn dim(&self) -> usize;
    /// Names of the section state's components (`q1`, `q2`, `q1_dot`, ...).
    fn names(&self) -> Vec<String>;
    /// `P(x)`: one passive step.
    fn apply(&self, x: &[f64]) -> Result<StepSummary, Failure>;
    /// `∂P/∂x` and `∂v/∂x` by `opts.jacobian`, with the step at `x`.
    fn jacobian_with(
        &self,
        x: &[f64],
        opts: &SearchOptions,
    ) -> Result<(DMatrix<f64>, DVector<f64>, StepSummary), Failure>;
    /// The roles the model file declares.
    fn roles(&self) -> Roles;
    /// The integration's relative tolerance (what limits a fixed point's residual).
    fn rtol(&self) -> f64;
    /// The phases' time limits.
    fn limits(&self) -> Limits;
    /// The robot's weight m g, N.
    fn weight(&self) -> f64;
    /// Seeds at `speed` with the hip sinking at each of `sink_rates` at touchdown, best first
    /// ([`crate::gaits::poincare::PoincareMap::seeds_sinking`]).
    fn seeds_sinking(&self, speed: f64, sink_rates: &[f64]) -> Vec<(f64, Vec<f64>)>;
    /// Whether the stance mirrors about mid-stance ([`crate::gaits::symmetric`]).
    fn has_mirror(&self) -> bool;
    /// The section states of the gaits symmetric about mid-stance that the shooting from
    /// mid-stance solves, before the full search polishes them (empty without a mirror;
    /// [`crate::gaits::poincare::PoincareMap::symmetric_starts`]).
    fn symmetric_starts(&self, o: &SymmetricOptions) -> Vec<Vec<f64>>;
    /// The section state of the mirror image of `x` (the same motion run the other way), if
    /// the robot mirrors.
    fn mirror_image(&self, x: &[f64]) -> Option<Vec<f64>>;
}
