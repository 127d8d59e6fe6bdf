//! Each robot's [`PoincareMap`] as a [`SectionMap`]: its step, derivatives, seeds and
//! symmetric shooting (generic over the robot) behind the object-safe trait, and the `Deref`
//! that gives every map the one search written on `dyn SectionMap`.

use crate::gaits::poincare::{PoincareMap, SearchOptions, StepSummary};
use crate::gaits::section::SectionMap;
use crate::gaits::symmetric::SymmetricOptions;
use crate::model::robot::Robot;
use crate::sim::hybrid::Failure;
use nalgebra::{DMatrix, DVector};

impl<R, const NS: usize, const US: usize, const NF: usize, const UF: usize> SectionMap
    for PoincareMap<'_, R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    fn name(&self) -> &'static str {
        R::NAME
    }
    fn dim(&self) -> usize {
        PoincareMap::dim(self)
    }
    fn names(&self) -> Vec<String> {
        PoincareMap::names(self)
    }
    fn apply(&self, x: &[f64]) -> Result<StepSummary, Failure> {
        PoincareMap::apply(self, x)
    }
    fn jacobian_with(
        &self,
        x: &[f64],
        opts: &SearchOptions,
    ) -> Result<(DMatrix<f64>, DVector<f64>, StepSummary), Failure> {
        PoincareMap::jacobian_with(self, x, opts)
    }
    fn roles(&self) -> crate::model::robot::Roles {
        R::ROLES
    }
    fn rtol(&self) -> f64 {
        self.robot.tol.rtol
    }
    fn limits(&self) -> crate::sim::hybrid::Limits {
        self.robot.limits
    }
    fn weight(&self) -> f64 {
        self.robot.total_mass() * self.robot.gravity()
    }
    fn seeds_sinking(&self, speed: f64, sink_rates: &[f64]) -> Vec<(f64, Vec<f64>)> {
        PoincareMap::seeds_sinking(self, speed, sink_rates)
    }
    fn has_mirror(&self) -> bool {
        self.mirror().is_some()
    }
    fn symmetric_starts(&self, o: &SymmetricOptions) -> Vec<Vec<f64>> {
        PoincareMap::symmetric_starts(self, o)
    }
    fn mirror_image(&self, x: &[f64]) -> Option<Vec<f64>> {
        PoincareMap::mirror_image(self, x)
    }
}

/// The one gait search, family and atlas of [`SectionMap`] on this robot's map:
/// `map.find_gait(…)`.
impl<'a, R, const NS: usize, const US: usize, const NF: usize, const UF: usize> std::ops::Deref
    for PoincareMap<'a, R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    type Target = dyn SectionMap + 'a;
    fn deref(&self) -> &Self::Target {
        self
    }
}

/// A robot's simulator as its own map (a [`PoincareMap`] made for each call, which costs
/// next to nothing beside a step): what a [`crate::catalog::RobotHandle`] owns.
impl<R, const NS: usize, const US: usize, const NF: usize, const UF: usize> SectionMap
    for crate::sim::hybrid::Hybrid<R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    fn name(&self) -> &'static str {
        R::NAME
    }
    fn dim(&self) -> usize {
        PoincareMap::new(self).dim()
    }
    fn names(&self) -> Vec<String> {
        PoincareMap::new(self).names()
    }
    fn apply(&self, x: &[f64]) -> Result<StepSummary, Failure> {
        PoincareMap::new(self).apply(x)
    }
    fn jacobian_with(
        &self,
        x: &[f64],
        opts: &SearchOptions,
    ) -> Result<(DMatrix<f64>, DVector<f64>, StepSummary), Failure> {
        PoincareMap::new(self).jacobian_with(x, opts)
    }
    fn roles(&self) -> crate::model::robot::Roles {
        R::ROLES
    }
    fn rtol(&self) -> f64 {
        self.tol.rtol
    }
    fn limits(&self) -> crate::sim::hybrid::Limits {
        self.limits
    }
    fn weight(&self) -> f64 {
        self.total_mass() * self.gravity()
    }
    fn seeds_sinking(&self, speed: f64, sink_rates: &[f64]) -> Vec<(f64, Vec<f64>)> {
        PoincareMap::new(self).seeds_sinking(speed, sink_rates)
    }
    fn has_mirror(&self) -> bool {
        PoincareMap::new(self).mirror().is_some()
    }
    fn symmetric_starts(&self, o: &SymmetricOptions) -> Vec<Vec<f64>> {
        PoincareMap::new(self).symmetric_starts(o)
    }
    fn mirror_image(&self, x: &[f64]) -> Option<Vec<f64>> {
        PoincareMap::new(self).mirror_image(x)
    }
}
