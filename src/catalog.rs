//! The models of this build by name: lookups over the generated [`crate::models`], the one
//! place below the crate root that names them (the generated code sits above the runtime it
//! implements, so nothing in the runtime's layers may reach up to it), and [`RobotHandle`], a
//! running robot found by name with no type parameters.

use crate::active::step::ActiveMap;
use crate::control::lqr::LqrRobot;
use crate::experiments::robot::ControlledRobot;
use crate::gaits::section::SectionMap;
use crate::model::registry::ModelEntry;
use crate::model::robot::{Robot, RobotVisitor};
use crate::sim::hybrid::Hybrid;

/// A model by name.
pub fn find_model(name: &str) -> Option<&'static ModelEntry> {
    crate::models::MODELS.iter().find(|m| m.name == name)
}

/// Why [`RobotHandle::load`] found no robot.
#[derive(Clone, Debug, PartialEq)]
pub enum CatalogError {
    /// No model file of that name.
    UnknownModel {
        /// The name asked for.
        name: String,
        /// The running robots of this build.
        robots: Vec<&'static str>,
    },
    /// The model has no `[robot]` table, so it cannot run.
    NotARobot {
        /// The model's name.
        name: String,
    },
    /// The parameter values are not the model's (wrong count, or a value its derived
    /// quantities cannot take).
    BadValues {
        /// The model's name.
        name: String,
        /// How many values it takes.
        expected: usize,
    },
}

impl std::fmt::Display for CatalogError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CatalogError::UnknownModel { name, robots } => write!(
                f,
                "no model `{name}` (running robots: {})",
                robots.join(", ")
            ),
            CatalogError::NotARobot { name } => {
                write!(f, "model `{name}` has no [robot] table, so it cannot run")
            }
            CatalogError::BadValues { name, expected } => write!(
                f,
                "these are not parameter values of `{name}` (it takes {expected}, all finite)"
            ),
        }
    }
}

impl std::error::Error for CatalogError {}

/// A running robot of this build found by name: its registry entry, its passive Poincaré
/// map behind the object-safe [`SectionMap`], which it dereferences to, so the gait search,
/// the family and the atlas are its methods, its active step behind [`ActiveMap`], its
/// event-based LQR behind [`LqrRobot`] and its controlled experiments behind
/// [`ControlledRobot`]:
///
/// ```
/// use stride::catalog::RobotHandle;
/// use stride::gaits::poincare::SearchOptions;
///
/// let robot = RobotHandle::load("telescopic_biped").unwrap();
/// let gait = robot.gait_at(3.0, &SearchOptions::default()).unwrap();
/// let step = robot.apply(&gait.x).unwrap(); // P(x*) = x*
/// assert!(stride::sim::deviation::dist(&step.x_next, &gait.x) < 1e-7);
/// ```
pub struct RobotHandle {
    entry: &'static ModelEntry,
    map: Box<dyn ActiveMap>,
    lqr: Box<dyn LqrRobot>,
    controlled: Box<dyn ControlledRobot>,
}

impl RobotHandle {
    /// The robot `name` with its model file's parameter values.
    pub fn load(name: &str) -> Result<RobotHandle, CatalogError> {
        let entry = entry(name)?;
        RobotHandle::with_values(name, entry.param_defaults)
    }

    /// The robot `name` with parameter values `values` (in the order of
    /// [`ModelEntry::param_names`]).
    pub fn with_values(name: &str, values: &[f64]) -> Result<RobotHandle, CatalogError> {
        entry(name)?;
        crate::models::visit_robot(name, Load { values }).map_err(|_| CatalogError::NotARobot {
            name: name.to_string(),
        })?
    }

    /// The running robot `R` with parameter values `values` (in the order of
    /// [`ModelEntry::param_names`]; `entry.param_defaults` for the model file's), from any
    /// crate's generated models: `entry` and `R` are a model module's `ENTRY` and `Robot`.
    /// A crate that generates its own models (`stride_codegen::Config::runtime_path("::stride")`,
    /// as `templates/robot` does) makes its handles with this; [`RobotHandle::load`] is this on
    /// the models compiled into stride. The sizes (stance and flight coordinates and inputs)
    /// follow from `R`: write them as `_`.
    ///
    /// ```
    /// use stride::catalog::RobotHandle;
    /// use stride::gaits::poincare::SearchOptions;
    /// use stride::models::telescopic_biped::{Robot, ENTRY};
    ///
    /// let robot = RobotHandle::from_robot::<Robot, _, _, _, _>(&ENTRY, ENTRY.param_defaults).unwrap();
    /// let gait = robot.default_gait(&SearchOptions::default()).unwrap();
    /// assert!((gait.step.speed - 3.0).abs() < 1e-9);
    /// // values that are not the model's are refused, not a panic
    /// assert!(RobotHandle::from_robot::<Robot, _, _, _, _>(&ENTRY, &[1.0]).is_err());
    /// ```
    pub fn from_robot<R, const NS: usize, const US: usize, const NF: usize, const UF: usize>(
        entry: &'static ModelEntry,
        values: &[f64],
    ) -> Result<RobotHandle, CatalogError>
    where
        R: Robot<NS, US, NF, UF>,
    {
        let bad = || CatalogError::BadValues {
            name: entry.name.to_string(),
            expected: entry.param_names.len(),
        };
        if values.len() != entry.param_names.len() || values.iter().any(|v| !v.is_finite()) {
            return Err(bad());
        }
        let robot = Hybrid::<R, NS, US, NF, UF>::from_values(values).ok_or_else(bad)?;
        Ok(RobotHandle {
            entry,
            map: Box::new(robot.clone()),
            lqr: Box::new(robot.clone()),
            controlled: Box::new(robot),
        })
    }

    /// Its registry entry: names, units, defaults.
    pub fn entry(&self) -> &'static ModelEntry {
        self.entry
    }

    /// Its active step ([`crate::active`]: the optimizer's view of the robot).
    pub fn active(&self) -> &dyn ActiveMap {
        self.map.as_ref()
    }

    /// Its event-based LQR ([`crate::control::lqr`]).
    pub fn lqr(&self) -> &dyn LqrRobot {
        self.lqr.as_ref()
    }

    /// Its controlled experiments ([`crate::experiments`]: the finite-time controller's and
    /// the regions').
    pub fn controlled(&self) -> &dyn ControlledRobot {
        self.controlled.as_ref()
    }
}

impl std::ops::Deref for RobotHandle {
    type Target = dyn SectionMap;
    fn deref(&self) -> &Self::Target {
        self.map.section()
    }
}

fn entry(name: &str) -> Result<&'static ModelEntry, CatalogError> {
    find_model(name).ok_or_else(|| CatalogError::UnknownModel {
        name: name.to_string(),
        robots: crate::models::ROBOTS.to_vec(),
    })
}

/// Builds the handle of the robot picked by name.
struct Load<'a> {
    values: &'a [f64],
}

impl RobotVisitor for Load<'_> {
    type Output = Result<RobotHandle, CatalogError>;
    fn visit<
        R: Robot<NS, US, NF, UF>,
        const NS: usize,
        const US: usize,
        const NF: usize,
        const UF: usize,
    >(
        self,
        entry: &'static ModelEntry,
    ) -> Self::Output {
        RobotHandle::from_robot::<R, NS, US, NF, UF>(entry, self.values)
    }
}
