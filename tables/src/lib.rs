//! dttm-tables: the full pseudo-rigid-body model of the double tensural tristable
//! mechanism (Chen, Wilcox & Howell 2009), its design files, and the generator of the
//! lookup tables that `dttm-core` evaluates on the firmware.
//!
//! Layers, bottom up:
//! - [`design`]: TOML design files, validated; every error names the file and the key.
//! - [`model`]: the PRBM of each part as an energy minimum in its two free angles, with
//!   exact derivatives; continuation in the shuttle displacement; whole-device force.
//! - [`analysis`]: equilibria to 1e-6 um, tristability, switching thresholds and windows.
//! - [`beam`]: the independent check of the PRBM: each part as co-rotational beam
//!   elements (the frame as its own members), solved by Newton along the displacement.
//! - [`force_model`]: one interface over both models ([`force_model::ForceModel`]), and
//!   the run-time choice between them ([`force_model::Model`], `[model] kind`).
//! - [`compare`]: the PRBM against the beam model on one design (`dttm compare`).
//! - [`dynamics`]: the shuttle's motion from the design file's `[dynamics]` (mass and
//!   damping): natural frequencies, ring-down, the center-well crossing time, the
//!   longest control period, and whether open-loop switching to center can work.
//! - [`curve`] and [`ode`]: the cubic Hermite table of a curve and the RK4 step of a
//!   shuttle's motion, shared by [`dynamics`] and the simulator's plant.
//! - [`table`]: the one builder of `dttm-core` table values; [`codegen`] prints them as
//!   Rust source (build scripts).
//! - [`random`]: the one convention for seeded random streams (Monte Carlo, simulator).
//! - [`explore`]: design exploration: maps over two parameters, Monte Carlo over process
//!   tolerances with robust switching windows, calibration to a measured device.
//!
//! ```
//! use dttm_tables::{analysis, design::Design, model::Device};
//! let device = Device::new(&Design::paper_2009());
//! let a = analysis::analyse(&device).unwrap();
//! let t = a.tristable.expect("the paper's device is tristable");
//! assert!((t.up_um - 21.1).abs() < 0.2);
//! ```
#![deny(missing_docs)]

pub mod analysis;
pub mod beam;
#[cfg(feature = "cli")]
pub mod cli;
pub mod codegen;
pub mod compare;
pub mod curve;
pub mod design;
pub mod device;
pub mod dynamics;
pub mod explore;
pub(crate) mod fold;
pub mod force_model;
pub mod model;
pub mod ode;
pub mod path;
pub mod plot;
pub mod random;
pub mod report;
pub mod solver;
pub mod table;
