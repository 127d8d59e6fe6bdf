//! Names that become Rust modules: phases, events (inside the model's module)
//! and the model file's stem (inside `stride::models`).
//!
//! [`crate::lower::check_identifier`] makes every name a plain identifier that is
//! no Rust keyword. A module's name must also not shadow what the generated code
//! refers to by its bare name: the prelude and the primitive types (`mod Default`
//! breaks `impl Default for Params`, `mod f64` breaks every `f64`), the crates it
//! paths through (`std`, `nalgebra`) and the items it defines (`Model`, `Params`,
//! `Phase`, …). The file stem `models` would also overwrite the index file
//! `models.rs`.

use crate::diagnostic::{Diagnostic, Source};
use crate::schema::SStr;

/// Names a generated module may not take, beyond Rust keywords.
pub const RESERVED_MODULE_NAMES: &[&str] = &[
    // the prelude (types, traits, variants and macros named in generated code or
    // likely to be one day)
    "Option",
    "Some",
    "None",
    "Result",
    "Ok",
    "Err",
    "Vec",
    "String",
    "Box",
    "ToString",
    "ToOwned",
    "Default",
    "Clone",
    "Copy",
    "Debug",
    "PartialEq",
    "Eq",
    "PartialOrd",
    "Ord",
    "Hash",
    "Send",
    "Sync",
    "Sized",
    "Unpin",
    "Drop",
    "Fn",
    "FnMut",
    "FnOnce",
    "Iterator",
    "IntoIterator",
    "DoubleEndedIterator",
    "ExactSizeIterator",
    "Extend",
    "From",
    "Into",
    "TryFrom",
    "TryInto",
    "AsRef",
    "AsMut",
    "FromIterator",
    // primitive types
    "bool",
    "char",
    "str",
    "f32",
    "f64",
    "i8",
    "i16",
    "i32",
    "i64",
    "i128",
    "isize",
    "u8",
    "u16",
    "u32",
    "u64",
    "u128",
    "usize",
    // crates and runtime modules the generated code paths through
    "std",
    "core",
    "alloc",
    "nalgebra",
    "phase",
    "registry",
    "models",
    "MODELS",
    "ROBOTS",
    "robot",
    "visit_robot",
    // items of the generated module and of its phase and event modules
    "Model",
    "Robot",
    "Hybrid",
    "PoincareMap",
    "Trajectory",
    "Params",
    "Phase",
    "Event",
    "Dynamics",
    "ModelParams",
    "ModelEntry",
    "PhaseEntry",
    "Latex",
    "PointKinematics",
    "EventOutcome",
    "ImpactMatrices",
    "Crossing",
    "SMatrix",
    "SVector",
    "Vector2",
    "NAME",
    "FILE",
    "MASSES",
    "BODIES",
    "ENTRY",
    "OPERATION_COUNTS",
    "coefficients",
];

/// Checks that `name`, already a valid identifier, can name a generated module.
pub fn check_module_name(source: &Source, name: &SStr, what: &str) -> Result<(), Diagnostic> {
    let n = name.get_ref();
    if !RESERVED_MODULE_NAMES.contains(&n.as_str()) {
        return Ok(());
    }
    Err(source
        .error(
            name.span(),
            format!("{what} name `{n}` is reserved: it names a Rust module that would hide `{n}` from the generated code"),
        )
        .help(format!(
            "choose another name, e.g. `{}_phase`; phase and event names and the file name may not be Rust prelude or primitive type names ({}, …) nor the generated items {}",
            n.to_lowercase(),
            "Option, Result, Vec, Default, f64",
            "Model, Params, Phase, ENTRY, models"
        )))
}

/// Checks the model file's stem, which names the model's module; the error names the file.
pub fn check_file_stem(source: &Source, stem: &str) -> Result<(), Diagnostic> {
    let name = toml::Spanned::new(0..1, stem.to_string());
    check_module_name(source, &name, "model").map_err(|mut d| {
        d.message = format!(
            "the model file's name `{stem}` is reserved: it names the generated module `{stem}`{}",
            if stem == "models" {
                ", and `models.rs` is the index of all models"
            } else {
                ""
            }
        );
        d.help = Some(format!(
            "rename {} to, e.g., model/{}_robot.toml",
            source.path,
            stem.to_lowercase()
        ));
        d
    })
}
