//! The robot bundle: what the runtime needs of one generated running model.
//!
//! Codegen emits, for each model file with a `[robot]` table, a type `Robot` that implements
//! [`Robot`]: its stance and flight phases, its takeoff and touchdown events, and the roles
//! the model file declares ([`Roles`]). The simulator, the Poincaré map, gait search and the
//! controllers take `R: Robot<NS, US, NF, UF>` (stance and flight coordinate and input
//! counts), so a new model file needs no hand-written code. [`RobotVisitor`] picks a robot by
//! name at run time (`crate::models::visit_robot`).

use crate::model::phase::{Event, ModelParams, Phase};
use crate::model::registry::ModelEntry;
use nalgebra::SVector;

/// The roles a model file's `[robot]` table declares.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Roles {
    /// The point (index in the phases' `POINTS`) whose reaching the ground means a fall.
    pub fall_point: usize,
    /// The stance foot: the point the stance phase pins at its origin.
    pub stance_foot: usize,
    /// The centre of mass (index in `POINTS`).
    pub com: usize,
    /// The stance coordinate that must stay positive (a telescopic leg's length).
    pub spring: Option<usize>,
    /// The stance input that the flat foot carries (its ZMP is this torque over N).
    pub ankle_torque: Option<usize>,
    /// Which stance inputs are torques (the others are forces).
    pub stance_torque: &'static [bool],
    /// Which flight inputs are torques.
    pub flight_torque: &'static [bool],
    /// The largest |u| of each stance input (its actuator's `limit`; `f64::INFINITY`: none).
    pub stance_limits: &'static [f64],
    /// The largest |u| of each flight input.
    pub flight_limits: &'static [f64],
    /// Friction coefficient μ of the stance foot: |F_t| ≤ μ N (`[robot.limits] friction`, default 1).
    pub friction: f64,
    /// Smallest normal force in stance as a fraction of the weight
    /// (`[robot.limits] min_normal_fraction`, default 0.05).
    pub min_normal_fraction: f64,
    /// Smallest value of the spring coordinate in stance (`[robot.limits] min_spring`, default 0).
    pub min_spring: f64,
    /// The default gait speed, m/s.
    pub default_speed: Option<f64>,
    /// False if the model file declares that the robot has no passive gait to search for
    /// (`passive = false` in `[robot.gait]`): gait searches refuse at once.
    pub passive_gait: bool,
    /// The model error of the controller experiments: parameters and their factors.
    pub model_error: &'static [(&'static str, f64)],
}

/// A generated running robot with `NS` stance coordinates, `US` stance inputs, `NF` flight
/// coordinates and `UF` flight inputs.
pub trait Robot<const NS: usize, const US: usize, const NF: usize, const UF: usize>:
    'static
{
    /// Parameters and precomputed coefficients.
    type Model: ModelParams + Clone + Send + Sync + 'static;
    /// The stance phase (the foot pinned at the frame's origin).
    type Stance: Phase<NS, US, Model = Self::Model>;
    /// The flight phase.
    type Flight: Phase<NF, UF, Model = Self::Model>;
    /// Stance to flight.
    type Takeoff: Event<NS, NF, Model = Self::Model>;
    /// Flight to stance (an impact, with relabeling).
    type Touchdown: Event<NF, NS, Model = Self::Model>;
    /// The model's name.
    const NAME: &'static str;
    /// Its roles.
    const ROLES: Roles;
    /// Stance coordinates of the touchdown pose with the stance leg leaning back by `alpha`
    /// from the vertical (the model file's `[robot.gait] pose`; coordinates it leaves out
    /// are 0 here, and the coordinates the touchdown fixes are set by the caller).
    fn seed_pose(model: &Self::Model, alpha: f64) -> SVector<f64, NS>;
    /// Gravitational acceleration.
    fn gravity(model: &Self::Model) -> f64;
    /// The flat foot's length (the model file's `[robot] foot_length`), if it has one.
    fn foot_length(model: &Self::Model) -> Option<f64>;
}

/// A computation generic over the running robot, run on a robot picked by name
/// (`crate::models::visit_robot`).
pub trait RobotVisitor {
    /// What the computation returns.
    type Output;
    /// Runs on robot `R`; `entry` is its registry entry (names, units, defaults).
    fn visit<
        R: Robot<NS, US, NF, UF>,
        const NS: usize,
        const US: usize,
        const NF: usize,
        const UF: usize,
    >(
        self,
        entry: &'static ModelEntry,
    ) -> Self::Output;
}
