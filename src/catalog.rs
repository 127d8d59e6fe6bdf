//! The models of this build by name: lookups over the generated [`crate::models`], the one
//! place below the crate root that names them (the generated code sits above the runtime it
//! implements, so nothing in the runtime's layers may reach up to it).

use crate::model::registry::ModelEntry;

/// A model by name.
pub fn find_model(name: &str) -> Option<&'static ModelEntry> {
    crate::models::MODELS.iter().find(|m| m.name == name)
}
