//! Passive gaits (section 4.1): the Poincaré map of one step, the fixed-point search, the gait
//! family and its continuation, the seeds from the robot's mirror symmetry, and the one search
//! (the atlas) that `stride gait`, `gaits` and `design` run.

pub mod atlas;
pub mod continuation;
pub mod passive_run;
pub mod poincare;
pub mod robot_map;
pub mod search;
pub mod section;
pub mod symmetric;
