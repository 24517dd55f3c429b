//! Closed-loop calibration: where this device's stable points really are, and where its
//! basin edges are therefore expected to lie.
//!
//! A device off the process's nominal (over-etch, film thickness) rests a little away
//! from the table's stable points, and its unstable points, the edges between basins,
//! move with them; a sensor with an offset sees all of them shifted. [`Calibration`]
//! collects the settled positions of verified switches (the `x_um` of
//! [`Event::Verified`]), averages them per state, and makes calibrated [`Equilibria`]
//! by one bounded rule, which [`Controller::calibrate`] then classifies, releases and
//! verifies with.
//!
//! # The rule
//!
//! With `T` the table's positions and `o_s` the mean measured offset of stable state `s`
//! (measured position minus `T_s`; 0 for a state never measured):
//!
//! - each stable point moves by its offset: `D' = T_D + o_D`, and so on;
//! - each unstable point (basin edge) between stable points `a` and `b` moves by the
//!   offset of its neighbours interpolated linearly at the edge's position,
//!   `o_a + (T_u - T_a) / (T_b - T_a) * (o_b - o_a)` (the mean of the two for an edge
//!   halfway between them): a device whose curve is stretched or shifted in x has its
//!   edges stretched or shifted the same way;
//! - that shift is bounded to ±[`MAX_SHIFT_FRACTION`] (25 %) of the distance from the
//!   edge to its nearest stable point in the table; a larger one is clamped and
//!   reported ([`CalibratedEquilibria::clamped`]).
//!
//! A measurement is refused with a [`CalibrationError`] when it is NaN or infinite, or
//! lies farther from its state's table position than [`MAX_SHIFT_FRACTION`] of the
//! distance from that position to the nearest unstable point (a settled position that
//! far off is a sensor fault or a different device, not a calibration). Offsets are
//! always measured against the table, never against an earlier calibration, so repeated
//! calibrations cannot walk the edges away.
//!
//! Promises: no call panics, allocates or loops over more than the three states.
//!
//! This module builds on the tables only: the controller depends on it, not the other
//! way round. What joins the two, feeding the log's events in
//! ([`Calibration::record_event`]) and switching with the result
//! ([`Controller::calibrate`]), is defined on the controller's side.
//!
//! [`Event::Verified`]: crate::controller::Event::Verified
//! [`Controller::calibrate`]: crate::controller::Controller::calibrate

use crate::math;
use crate::table::{DeviceTable, Equilibria, State};

/// The bound of every shift, as a fraction of the distance from the point to its nearest
/// neighbour of the other kind (stable to unstable, unstable to stable) in the table.
pub const MAX_SHIFT_FRACTION: f32 = 0.25;

/// Why a measurement or a calibration was refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum CalibrationError {
    /// The measured position is NaN or infinite.
    #[error("the {state} settle position is not a finite number")]
    NotFinite {
        /// The state it was reported for.
        state: State,
    },
    /// The measured position lies too far from its state's table position.
    #[error("the {state} settle position {x_um} um lies more than {bound_um} um from the table's")]
    OutOfBounds {
        /// The state the position was reported for.
        state: State,
        /// The position, um.
        x_um: f32,
        /// Largest accepted |position - table position|, um.
        bound_um: f32,
    },
    /// No state has been measured yet.
    #[error("no settle position was measured")]
    NoMeasurements,
    /// The calibrated equilibria do not suit the controller (out of order, or a basin
    /// too narrow for its `verify_tolerance_um`).
    #[error("the calibrated equilibria do not suit the controller")]
    Unusable,
    /// A commissioned device's tables were made from other tables than the controller's
    /// ([`crate::controller::Controller::calibrate_from`]).
    #[error("the commissioning was measured against other tables than the controller's")]
    OtherTables,
}

/// Calibrated equilibria and what the rule did.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct CalibratedEquilibria {
    /// The calibrated positions, um.
    pub equilibria: Equilibria,
    /// Whether the shift of u- (index 0) or u+ (index 1) was clamped to its bound.
    pub clamped: [bool; 2],
}

/// Running means of the settled positions of verified switches, per state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    nominal: Equilibria,
    /// Mean offset from the table position, um, per state (down, center, up).
    mean_offset_um: [f32; 3],
    count: [u32; 3],
}

fn index(s: State) -> usize {
    match s {
        State::Down => 0,
        State::Center => 1,
        State::Up => 2,
    }
}

impl Calibration {
    /// An empty calibration of the device of `table`.
    pub const fn new(table: &DeviceTable) -> Calibration {
        Calibration {
            nominal: table.equilibria,
            mean_offset_um: [0.0; 3],
            count: [0; 3],
        }
    }

    /// The table's equilibria the offsets are measured against.
    pub const fn nominal(&self) -> &Equilibria {
        &self.nominal
    }

    /// The largest accepted |measured - table| position of `s`, um: [`MAX_SHIFT_FRACTION`]
    /// of the distance from its table position to the nearest unstable point.
    pub fn bound_um(&self, s: State) -> f32 {
        let e = &self.nominal;
        let d = match s {
            State::Down => e.unstable_low_um - e.down_um,
            State::Center => math::min(
                e.center_um - e.unstable_low_um,
                e.unstable_high_um - e.center_um,
            ),
            State::Up => e.up_um - e.unstable_high_um,
        };
        MAX_SHIFT_FRACTION * math::abs(d)
    }

    /// Adds one settled position of `state`, um (the sensor's reading after a verified
    /// switch). Refused (and not counted) when not finite or out of bounds.
    pub fn record(&mut self, state: State, x_um: f32) -> Result<(), CalibrationError> {
        if !x_um.is_finite() {
            return Err(CalibrationError::NotFinite { state });
        }
        let offset = x_um - self.nominal.position_um(state);
        let bound = self.bound_um(state);
        let within = math::abs(offset) <= bound;
        if !within {
            return Err(CalibrationError::OutOfBounds {
                state,
                x_um,
                bound_um: bound,
            });
        }
        let i = index(state);
        let (Some(n), Some(mean)) = (self.count.get_mut(i), self.mean_offset_um.get_mut(i)) else {
            return Ok(()); // unreachable: `index` is 0..=2
        };
        if *n == u32::MAX {
            return Ok(()); // saturated: the mean is as good as it gets
        }
        *n += 1;
        // A running mean: no sum to overflow or to lose precision in.
        *mean += (offset - *mean) / *n as f32;
        Ok(())
    }

    /// Measurements recorded for `s`.
    pub fn count(&self, s: State) -> u32 {
        self.count.get(index(s)).copied().unwrap_or(0)
    }

    /// The mean measured offset of `s` from its table position, um; `None` when never
    /// measured.
    pub fn offset_um(&self, s: State) -> Option<f32> {
        let i = index(s);
        match (self.count.get(i), self.mean_offset_um.get(i)) {
            (Some(&n), Some(&m)) if n > 0 => Some(m),
            _ => None,
        }
    }

    /// The calibrated equilibria by the rule of the module docs.
    pub fn equilibria(&self) -> Result<CalibratedEquilibria, CalibrationError> {
        if self.count.iter().all(|&n| n == 0) {
            return Err(CalibrationError::NoMeasurements);
        }
        let e = &self.nominal;
        let o = |s| self.offset_um(s).unwrap_or(0.0);
        let (od, oc, ou) = (o(State::Down), o(State::Center), o(State::Up));
        let (lo, lo_clamped) = shift_edge(e.down_um, e.unstable_low_um, e.center_um, od, oc);
        let (hi, hi_clamped) = shift_edge(e.center_um, e.unstable_high_um, e.up_um, oc, ou);
        let c = Equilibria {
            down_um: e.down_um + od,
            unstable_low_um: lo,
            center_um: e.center_um + oc,
            unstable_high_um: hi,
            up_um: e.up_um + ou,
        };
        if !c.is_ordered(0.0) {
            return Err(CalibrationError::Unusable);
        }
        Ok(CalibratedEquilibria {
            equilibria: c,
            clamped: [lo_clamped, hi_clamped],
        })
    }
}

/// The edge `u` between stable points `a < u < b` moved by the offsets `oa`, `ob`
/// interpolated at `u`, bounded; and whether the bound clamped it.
fn shift_edge(a: f32, u: f32, b: f32, oa: f32, ob: f32) -> (f32, bool) {
    let span = b - a;
    let t = if span > 0.0 { (u - a) / span } else { 0.5 };
    let want = oa + t * (ob - oa);
    let bound = MAX_SHIFT_FRACTION * math::min(u - a, b - u);
    if want > bound {
        (u + bound, true)
    } else if want < -bound {
        (u - bound, true)
    } else {
        (u + want, false)
    }
}
