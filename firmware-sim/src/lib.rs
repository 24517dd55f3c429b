//! dttm-firmware-sim: a host simulator of a double tensural tristable mechanism (DTTM)
//! that runs dttm-core's switching controller against a simulated device.
//!
//! Layers, bottom up:
//! - [`force_table`]: the simulated device's force-deflection curve, solved once by either
//!   model of dttm-tables (the paper's PRBM, or the beam model) on a dense grid (0.01 um)
//!   and interpolated by cubic Hermite polynomials (within 1e-8 uN of the PRBM solver,
//!   2e-6 uN of the beam solver); the model itself beyond. The plant's design and model
//!   need not be the firmware tables' ([`sim::SimConfig::device_design`],
//!   [`sim::SimConfig::device_model`]).
//! - [`hysteresis`]: a device whose parts snap: each branch exact up to the model's snap
//!   x, the integration step split there, the energy a snap releases counted, the true
//!   state judged on the branch the parts are on; [`releases`]: what each closed-loop
//!   release did (went on, or fell back), judged by the truth.
//! - [`plant`]: `m x'' + c x' + F(x) = f_actuator + f_disturbance`, integrated by RK4 in
//!   fixed steps of 0.025 us; the module docs justify the step, the default mass (20 ng),
//!   the Couette damping (Q ~ 16 at center) and the travel stops (+/-30 um); a device
//!   design's `[dynamics]` replaces mass and damping ([`sim::plant_dynamics`]). Units:
//!   um, us, uN, ng, pJ, consistent with no factor (1 ng um/us^2 = 1 uN).
//! - [`actuator`] and [`sensor`]: a comb-drive pair (PWM duty -> voltage -> `k V^2`,
//!   quantized, saturating only with an error, first-order lag) and a capacitive readout
//!   (offset, noise, ADC, dropouts, NaN), implementing dttm-core's `ForceActuator` and
//!   `PositionSensor`, so that the controller runs here as on hardware.
//! - [`variation`]: devices drawn around the device design (over-etch, E, thickness),
//!   seeded; the tolerance corners.
//! - [`fault`]: stuck shuttle, dead actuator, sensor dropout, power loss at any instant
//!   (then a rebuilt controller), mechanical shock.
//! - [`sim`]: [`sim::Simulation`]: commands, steps, integrates, and judges each switch
//!   against the truth ([`sim::Verdict`], dttm-core's one drive loop and outcome,
//!   `dttm_core::drive`); [`tally`]: the one tally of a run's outcomes (the host tests'
//!   plants count with it too); [`trace`]: CSV and SVG of a run.
//!
//! ```
//! use dttm_core::{controller::Mode, table::State};
//! use dttm_firmware_sim::sim::{SimConfig, Simulation, Verdict};
//! let mut sim = Simulation::new(SimConfig::paper(Mode::ClosedLoop)).unwrap();
//! let out = sim.run_sequence(&[State::Up, State::Center]);
//! assert_eq!(out[0].verdict, Verdict::Verified);
//! assert_eq!(sim.true_state(), out[1].actual); // the truth, whatever was reported
//! assert!(out.iter().all(|o| !o.verdict.is_false_claim()));
//! ```
#![deny(missing_docs)]

pub mod actuator;
pub mod fault;
pub mod force_table;
pub mod hysteresis;
pub mod plant;
pub mod releases;
pub mod rng;
pub mod sensor;
pub mod sim;
pub mod tally;
pub mod trace;
pub mod variation;
