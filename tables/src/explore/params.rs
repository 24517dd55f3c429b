//! Names for the design parameters that a study moves: [`crate::design::params`],
//! re-exported here, where the studies (map axes, tolerances, calibration) name them.

pub use crate::design::params::{known_names, Param, Parts, Scalar};
