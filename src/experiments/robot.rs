//! A robot the controllers' experiments run on, behind an object-safe trait
//! ([`ControlledRobot`], implemented for every robot's [`Hybrid`]; a
//! [`crate::catalog::RobotHandle`] holds one): the finite-time controller's setup and the
//! regions' setup of a robot found by name, with no type parameters above it.

use crate::experiments::controlled::{model_error, FtcExperiments, FtcOptions, Methods, Setup};
use crate::experiments::regions::{RegionsExperiments, RegionsSetup};
use crate::experiments::ExperimentError;
use crate::model::registry::ModelEntry;
use crate::model::robot::Robot;
use crate::sim::hybrid::Hybrid;

/// What the controlled experiments ask of a robot before they are set up.
pub trait ControlledRobot: Sync {
    /// The number of stance coordinates.
    fn stance_coordinates(&self) -> usize;
    /// The model error of the model file ([`model_error`]).
    fn model_error(&self, entry: &ModelEntry) -> Vec<(String, f64)>;
    /// [`Setup::from_options`] for this robot.
    fn ftc_setup(
        &self,
        entry: &'static ModelEntry,
        o: &FtcOptions,
    ) -> Result<Box<dyn FtcExperiments>, ExperimentError>;
    /// [`RegionsSetup::new`] for this robot with parameter values `values`, about the active
    /// gait `active` where given.
    fn regions_setup(
        &self,
        values: &[f64],
        methods: Methods,
        active: Option<&crate::active::optimize::Start>,
    ) -> Result<Box<dyn RegionsExperiments>, ExperimentError>;
}

impl<R, const NS: usize, const US: usize, const NF: usize, const UF: usize> ControlledRobot
    for Hybrid<R, NS, US, NF, UF>
where
    R: Robot<NS, US, NF, UF>,
{
    fn stance_coordinates(&self) -> usize {
        NS
    }
    fn model_error(&self, entry: &ModelEntry) -> Vec<(String, f64)> {
        model_error::<R, NS, US, NF, UF>(entry)
    }
    fn ftc_setup(
        &self,
        entry: &'static ModelEntry,
        o: &FtcOptions,
    ) -> Result<Box<dyn FtcExperiments>, ExperimentError> {
        let setup = Setup::<R, NS, US, NF, UF>::from_options(entry, o)?;
        Ok(Box::new(setup))
    }
    fn regions_setup(
        &self,
        values: &[f64],
        methods: Methods,
        active: Option<&crate::active::optimize::Start>,
    ) -> Result<Box<dyn RegionsExperiments>, ExperimentError> {
        let setup = RegionsSetup::<R, NS, US, NF, UF>::new(values, methods, active)?;
        Ok(Box::new(setup))
    }
}
