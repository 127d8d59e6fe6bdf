//! The paper's outputs (`stride reproduce`): every experiment in one run, its typed results,
//! `report.md`, the figures and the animations.

pub mod cases;
pub mod error;
pub mod figures;
pub mod plots;
pub mod report;
pub mod reproduce;
pub mod results;
pub mod sensitivity;

pub use error::PaperError;
