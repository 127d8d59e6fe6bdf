//! The model file's raw TOML schema (serde), with byte spans for error messages.
//!
//! The meaning of each field is documented for users in `model/README.md`;
//! [`crate::lower`] turns this into a validated, typed model.

use indexmap::IndexMap;
use serde::Deserialize;
use toml::Spanned;

/// A string with its span.
pub type SStr = Spanned<String>;
/// An expression: a TOML string (`"a/2"`) or number (`0.5`), with its span.
pub type SExpr = Spanned<toml::Value>;

/// The whole file.
#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct File {
    pub model: ModelSection,
    pub parameters: IndexMap<SStr, Spanned<Parameter>>,
    /// Required unless `[urdf]` gives the links (its root link is then the base).
    #[serde(default)]
    pub base: Option<Base>,
    /// The links, joints, masses and inertias from a URDF file (see [`crate::urdf`]).
    #[serde(default)]
    pub urdf: Option<Spanned<UrdfSection>>,
    #[serde(default)]
    pub links: Vec<Spanned<Link>>,
    #[serde(default)]
    pub masses: Vec<Spanned<Mass>>,
    #[serde(default)]
    pub bodies: Vec<Spanned<Body>>,
    #[serde(default)]
    pub points: Vec<Spanned<Point>>,
    #[serde(default)]
    pub springs: Vec<Spanned<Spring>>,
    #[serde(default)]
    pub actuators: Vec<Spanned<Actuator>>,
    pub phases: IndexMap<SStr, Spanned<Phase>>,
    #[serde(default)]
    pub events: IndexMap<SStr, Spanned<Event>>,
    /// The running robot's phases, events and roles (see [`crate::robot`]).
    #[serde(default)]
    pub robot: Option<Spanned<RobotSection>>,
}

/// `[robot]`: which phases and events make the running step, and the roles the runtime needs.
#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct RobotSection {
    pub stance: SStr,
    pub flight: SStr,
    pub takeoff: SStr,
    pub touchdown: SStr,
    pub fall_point: SStr,
    #[serde(default)]
    pub spring: Option<SStr>,
    #[serde(default)]
    pub ankle_torque: Option<SStr>,
    #[serde(default)]
    pub foot_length: Option<SExpr>,
    #[serde(default)]
    pub model_error: Option<Spanned<IndexMap<SStr, Spanned<f64>>>>,
    #[serde(default)]
    pub gait: Option<Spanned<GaitSection>>,
    #[serde(default)]
    pub limits: Option<Spanned<LimitsSection>>,
}

/// `[robot.limits]`: the contact and leg limits an active gait must respect.
#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct LimitsSection {
    /// Friction coefficient μ of the foot on the ground: |F_t| ≤ μ N.
    #[serde(default)]
    pub friction: Option<Spanned<f64>>,
    /// Smallest normal force in stance, as a fraction of the robot's weight.
    #[serde(default)]
    pub min_normal_fraction: Option<Spanned<f64>>,
    /// Smallest value of the spring coordinate (`spring`) in stance.
    #[serde(default)]
    pub min_spring: Option<Spanned<f64>>,
}

/// `[robot.gait]`: the default gait speed and the touchdown poses that seed the gait search.
#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct GaitSection {
    #[serde(default)]
    pub speed: Option<Spanned<f64>>,
    /// `false`: the robot has no passive gait to search for (commands that need one refuse).
    #[serde(default)]
    pub passive: Option<bool>,
    pub pose: Spanned<IndexMap<SStr, SExpr>>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct ModelSection {
    #[serde(default)]
    pub description: Option<String>,
    pub gravity: SExpr,
    /// `"auto"` (default), `"expanded"` or `"recursive"`: how the phases' dynamics are emitted.
    #[serde(default)]
    pub backend: Option<SStr>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct Parameter {
    pub value: Option<SExpr>,
    #[serde(default)]
    pub unit: Option<String>,
    #[serde(default)]
    pub description: Option<String>,
}

/// `[urdf]`: the URDF file the links, joints, masses and inertias come from, and the plane.
#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct UrdfSection {
    /// Path relative to the model file's folder.
    pub file: SStr,
    /// Two URDF axes: stride's x (horizontal) and y (up), e.g. `"xz"`.
    pub plane: SStr,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct Base {
    pub name: SStr,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct Link {
    pub name: SStr,
    pub parent: SStr,
    pub joint: Spanned<Joint>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct Joint {
    pub name: SStr,
    pub kind: SStr,
    #[serde(default)]
    pub at: Option<Spanned<Vec<SExpr>>>,
    #[serde(default)]
    pub axis: Option<Spanned<Vec<SExpr>>>,
    #[serde(default)]
    pub angle: Option<SExpr>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct Mass {
    pub name: SStr,
    pub link: SStr,
    #[serde(default)]
    pub at: Option<Spanned<Vec<SExpr>>>,
    pub mass: SExpr,
}

/// `[[bodies]]`: a rigid body on a link: its mass, centre of mass in the link frame and
/// moment of inertia about the centre of mass (planar: one scalar).
#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct Body {
    pub name: SStr,
    pub link: SStr,
    /// Centre of mass in the link frame.
    #[serde(default)]
    pub at: Option<Spanned<Vec<SExpr>>>,
    pub mass: SExpr,
    /// Moment of inertia about the centre of mass, kg m^2.
    pub inertia: SExpr,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct Point {
    pub name: SStr,
    pub link: SStr,
    #[serde(default)]
    pub at: Option<Spanned<Vec<SExpr>>>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct Spring {
    pub name: SStr,
    pub joint: SStr,
    pub stiffness: SExpr,
    pub rest_length: SExpr,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct Actuator {
    pub name: SStr,
    pub kind: SStr,
    pub acts_on: SExpr,
    /// The largest |u| the actuator can give (N m or N); none: unbounded.
    #[serde(default)]
    pub limit: Option<Spanned<f64>>,
    #[serde(default)]
    pub description: Option<String>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct Phase {
    pub coordinates: Spanned<Vec<SStr>>,
    #[serde(default)]
    pub pin: Option<SStr>,
    #[serde(default)]
    pub com: Option<Spanned<Vec<SStr>>>,
    #[serde(default)]
    pub base_position: Option<Spanned<Vec<SStr>>>,
    #[serde(default)]
    pub inputs: Vec<SStr>,
    pub joints: Spanned<IndexMap<SStr, SExpr>>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct Event {
    pub from: SStr,
    pub to: SStr,
    pub guard: SExpr,
    pub direction: SStr,
    #[serde(default)]
    pub swap: Vec<Spanned<Vec<SStr>>>,
    #[serde(default)]
    pub conserve: Vec<Spanned<Law>>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct Law {
    pub quantity: SStr,
    pub of: Spanned<toml::Value>,
    #[serde(default)]
    pub about: Option<SStr>,
    #[serde(default)]
    pub along: Option<Spanned<Vec<SStr>>>,
}
