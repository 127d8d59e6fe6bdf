//! The experiments: the paper's controlled runs, the eq. (25) gain search and the section 4.3
//! threshold; the regions of the three stance controllers; design queries over model
//! parameters; and sweeps split into shards across machines.

pub mod controlled;
pub mod design;
pub mod error;
pub mod regions;
pub mod shard;

pub use error::ExperimentError;
