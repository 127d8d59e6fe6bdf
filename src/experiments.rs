//! The experiments: the paper's controlled runs, the eq. (25) gain search and the section 4.3
//! threshold; the regions of the three stance controllers; design queries over model
//! parameters; sweeps split into shards across machines; and the robot they run on behind an
//! object-safe trait.

pub mod controlled;
pub mod design;
pub mod error;
pub mod regions;
pub mod robot;
pub mod shard;

pub use error::ExperimentError;
