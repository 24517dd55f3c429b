//! dttm-core: what actuator firmware needs to know about a double tensural tristable
//! mechanism (DTTM), without an allocator, an operating system or a panic path.
//!
//! # Layers, bottom up
//!
//! - **Tables and lookup** ([`table`], [`devices`]): whole-device force (uN),
//!   stiffness (uN/um) and energy (pJ) against shuttle position (um) from build-time
//!   cubic tables ([`table::ForceTable`]); every lookup answers, out of range and NaN
//!   with a [`table::TableError`]. [`devices::PAPER_2009`] is the paper's device,
//!   generated from `designs/paper-2009.toml` with the full solver of `dttm-tables` and
//!   checked in ([`devices`] says why).
//! - **Equilibria and windows** ([`table::DeviceTable`], [`calibration`]): the five
//!   equilibria D < u- < C < u+ < U, the classification of a position into the state
//!   whose basin holds it, the constant-force windows of the six transitions (nominal and,
//!   when generated, robust over a population), the points of no return, and the
//!   device's real stable points measured from verified switches, with the basin edges
//!   moved by a bounded rule ([`controller::Controller::calibrate`]).
//! - **Controller** ([`controller`]): the switching state machine, a pure
//!   `step(now_us, inputs) -> outputs` that owns no clock and touches no hardware. Open
//!   loop, it holds a force inside a window and assumes the outcome; closed loop, it
//!   drives to the point of no return, releases, brakes and verifies where the shuttle
//!   comes to rest, and learns the device's stable and release points on the way.
//! - **Hardware traits** ([`hardware`]): [`hardware::ForceActuator`] and
//!   [`hardware::PositionSensor`], a comb-drive pair over embedded-hal PWM channels
//!   ([`hardware::CombDrivePair`]) and a blocking driver ([`hardware::switch_to`]).
//! - **Memory** ([`memory`]): N cells of mechanical ternary memory with verified writes,
//!   a queue an interrupt can fill, and a journal that reports a write cut short by power
//!   loss.
//!
//! [`math`] holds the square root of the selected math backend (the rest of the crate's
//! arithmetic is exact or plain `f32`). docs/firmware.md is the integration guide,
//! docs/switching.md the switching rules and what the controller guarantees.
//!
//! # A table lookup
//!
//! ```
//! use dttm_core::{devices::PAPER_2009, table::State};
//! let dev = &PAPER_2009;
//! assert_eq!(dev.classify(20.0), Ok(State::Up)); // 20 um lies in the up basin
//! let f = dev.force.force_un(4.7).unwrap(); // uN to hold the shuttle at 4.7 um
//! assert!((f - 35.07).abs() < 0.05); // the peak: the center -> up threshold
//! assert!(dev.force.force_un(f32::NAN).is_err()); // never a panic, never a NaN
//! let w = dev.window(State::Center, State::Up).unwrap();
//! assert!(w.admits(40.0) && !w.admits(30.0)); // a constant 40 uN switches, 30 does not
//! ```
//!
//! # A control loop
//!
//! A closed-loop switch from center to up, the way a firmware runs it from a timer
//! interrupt: each period, read the position, call [`controller::Controller::step`] and
//! command the force it returns. The plant here is a stand-in, the shuttle as a
//! mass-spring-damper on the table's own force curve with the mass and damping the table
//! carries; on a device the force goes to a [`hardware::ForceActuator`] and the position
//! comes from a [`hardware::PositionSensor`] ([`hardware::switch_to`] is this loop as a
//! blocking call).
//!
//! ```
//! use dttm_core::controller::{
//!     ActuatorLimits, Controller, ControllerConfig, ControllerState, Event, Inputs, Mode, Reading,
//! };
//! use dttm_core::devices::PAPER_2009;
//! use dttm_core::table::State;
//!
//! let table = &PAPER_2009;
//! let f = &table.force;
//! // A 45 uN actuator each way that sets a force to within 0.1 uN (0.2 uN steps).
//! let limits = ActuatorLimits { max_up_un: 45.0, max_down_un: 45.0, resolution_un: 0.2 };
//! let cfg = ControllerConfig::default_for(table, limits, Mode::ClosedLoop);
//! let mut ctrl = Controller::new(table, cfg, State::Center)?;
//!
//! // Stand-in plant: m x'' + c x' + F(x) = f, with the table's own mass (ng), damping
//! // (uN us/um) and force (uN); x in um, t in us.
//! let d = table.dynamics.ok_or("the paper's table has dynamics")?;
//! let (mut x_um, mut v_um_per_us) = (table.equilibria.center_um, 0.0_f32);
//! let period_us = u64::from(ctrl.config().period_us); // 2 us for this device
//! let mut now_us = 0_u64;
//!
//! ctrl.command(State::Up, now_us)?;
//! let outcome = loop {
//!     // The timer interrupt: read the sensor, step the controller, set the force.
//!     let reading = Reading { x_um, at_us: now_us };
//!     let out = ctrl.step(now_us, Inputs { position: Some(reading) });
//!     if let Some(done) = out.done {
//!         break done;
//!     }
//!     // The plant moves for one period under that force (semi-implicit Euler).
//!     let h = 0.02_f32;
//!     for _ in 0..(period_us as f32 / h) as u32 {
//!         // The table's force, carried on linearly past its range (the soft outer wells
//!         // let a shuttle overshoot it).
//!         let edge_um = x_um.clamp(f.x_min_um, f.x_max_um());
//!         let spring_un =
//!             f.force_un(edge_um)? + f.stiffness_un_per_um(edge_um)? * (x_um - edge_um);
//!         v_um_per_us += (out.force_un - spring_un - d.damping_un_us_per_um * v_um_per_us)
//!             / d.mass_ng * h;
//!         x_um += v_um_per_us * h;
//!     }
//!     now_us += period_us;
//!     assert!(now_us < 100_000, "a switch ends well within 0.1 s");
//! };
//! assert_eq!(outcome, Ok(State::Up));
//! assert_eq!(ctrl.state(), ControllerState::Idle(State::Up));
//! // The log tells where it came to rest; the plant agrees.
//! let rest = ctrl.events().iter().find_map(|e| match e {
//!     Event::Verified { x_um, .. } => Some(*x_um),
//!     _ => None,
//! });
//! assert!(rest.is_some_and(|r| (r - x_um).abs() < cfg.verify_tolerance_um));
//! println!("up at {x_um:.2} um after {now_us} us");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! # Features
//!
//! - `libm` (default) or `micromath`: the math backend of the few transcendental calls
//!   (today one: the square root that turns a comb-drive force into a duty cycle).
//!   `libm` is correctly rounded; `micromath` is a few instructions and about 6 % off.
//!   With both enabled `micromath` wins (features stay additive); with neither the crate
//!   refuses to build (`compile_error!`). A firmware that wants micromath depends on
//!   dttm-core with `default-features = false, features = ["micromath"]`.
//! - `defmt`: derives `defmt::Format` on the public types.
//!
//! Non-test code denies `clippy::{panic, unwrap_used, expect_used, indexing_slicing}`.
//!
//! A firmware crate makes tables for its own design in its build script with
//! `dttm_tables::codegen::write_table_for_build` and `include!`s them.
#![cfg_attr(not(test), no_std)]
#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    deny(
        clippy::panic,
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::indexing_slicing
    )
)]

pub mod calibration;
pub mod commissioning;
pub mod controller;
pub mod drive;
pub mod hardware;
pub mod math;
pub mod memory;
pub mod table;

pub use commissioning::{CommissionConfig, CommissionError, Commissioner, Record};

/// Tables of known devices, generated by `dttm-tables` and checked in.
///
/// `tables/paper_2009.rs` is the output of `dttm table` for `designs/paper-2009.toml`
/// (its `@generated` header says so), checked in rather than made by a build script so
/// that building dttm-core (for the host, or cross-built for a firmware) compiles no
/// host solver. dttm-tables' test `shipped_tables` regenerates it and names the first
/// entry that differs, with the command that regenerates it:
///
/// ```text
/// cargo run -p dttm-tables --bin dttm -- table --design designs/paper-2009.toml \
///     --ident PAPER_2009 --crate-path crate --out core/src/tables/paper_2009.rs
/// ```
pub mod devices {
    include!("tables/paper_2009.rs");
}
