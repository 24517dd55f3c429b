//! Cross-crate tests of dttm live in `tests/`, one file per behaviour:
//!
//! - `table_vs_solver.rs`: dttm-core's build-time table against the full solver of
//!   dttm-tables, point by point on a dense grid, naming the worst point.
//! - `physics.rs`: the model against the paper's table 4 and against itself (force is
//!   the derivative of energy, equilibria are zeros, minima have a positive Hessian).
//! - `random_designs.rs`: property tests over random valid designs.
//! - `independent_plants.rs`: the closed loop on [`independent`]'s plant (adaptive
//!   Dormand-Prince, actuator lag, a rough sensor, stops, a hysteretic curve) across
//!   devices unlike the tables.
#![deny(missing_docs)]

use dttm_tables::design::Design;

/// The paper's device with the given frame arm length `a` on both parts.
pub fn paper_with_frame_arm(a_um: f64) -> Design {
    let mut d = Design::paper_2009();
    d.upper.a_um = a_um;
    d.lower.a_um = a_um;
    d
}

pub mod foreign;
pub mod independent;
pub mod warped;
