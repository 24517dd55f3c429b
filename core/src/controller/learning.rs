//! What the closed loop learns about the device it drives, and the rules it learns by.
//!
//! A fabricated device differs from its tables by more than process tolerances
//! (docs/model.md): its stable points lie 1-3 um from the table's, its points of no
//! return up to 2 um off either way. The tables give a first guess and the ordering of
//! the states D < C < U; the rest the controller learns from the switches it makes:
//!
//! - **Where a state rests.** A rest (the shuttle still, see [`super::closed_loop`]) is
//!   classified by the device's own ordering: it belongs to the state whose learned stable
//!   point is nearest (the midpoints between neighbours divide them). It is accepted as
//!   that state only within [`REST_BAND_FRACTION`] of the distance from the state's
//!   table position to its nearest unstable point: a shuttle at rest farther away than
//!   any device can differ from its table is stuck or held, not in a stable state. Each
//!   accepted rest moves the state's learned stable point by a running mean (weight
//!   `1 / min(n, 8)` for the n-th rest: the first rest replaces the table's guess, later
//!   ones average the sensor's noise; the window keeps following a slow drift).
//! - **Where a leg must release.** A leg releases its drive at its release point, at first
//!   the point of no return of the table (the loading path's leaving center, the return
//!   path's leaving an outer state) moved on by [`PASS_FRACTION`] of the distance to the
//!   target. A release that falls back (the shuttle came to rest where it started) proves
//!   the device's point of no return lies beyond the farthest point the shuttle reached:
//!   the release moves there plus [`RELEASE_STEP_FRACTION`] of that distance (at least
//!   that step beyond the old release), never farther than [`RELEASE_LIMIT_FRACTION`] of
//!   the way from the table's point of no return to the target's learned stable point.
//!   The moved release is kept for every later switch of that leg. Only a shuttle that got
//!   past the release point teaches this (one released a little before it, because it
//!   would pass it within the period, that never got there says nothing of the device),
//!   and only a reach within that limit (a shuttle that came back from deeper was sent back by something
//!   else). A release that overshoots the target moves a moved release back one step,
//!   so that it cannot only ever move on.
//!
//! What has been learned is [`Learned`], reported by [`super::Controller::learned`]; a
//! calibration ([`super::Controller::calibrate`]) replaces it, and
//! [`super::Controller::clear_calibration`] returns to the table's.

use crate::math;
use crate::table::{DeviceTable, Equilibria, State, TRANSITIONS};

use crate::table::transition_index;

/// Fraction of the distance from the point of no return to the target's stable point that
/// the first release lies beyond the point of no return.
pub const PASS_FRACTION: f32 = 0.05;
/// A rest is a state's only within this fraction of the distance from the state's table
/// position to the nearest unstable point of the table.
pub const REST_BAND_FRACTION: f32 = 0.4;
/// A fall-back moves the release this fraction of the distance from the table's point of
/// no return to the target beyond the farthest point reached (and the old release).
pub const RELEASE_STEP_FRACTION: f32 = 0.1;
/// A release never lies farther than this fraction of the way from the table's point of
/// no return to the target's stable point.
pub const RELEASE_LIMIT_FRACTION: f32 = 0.3;
/// A leg's look-ahead is halved at most this many times within one command (a sixteenth
/// of the period).
pub const MAX_LOOK_AHEAD_HALVINGS: u8 = 4;
/// The running mean of the rest positions weighs the n-th rest `1 / min(n, this)`.
const REST_WINDOW: u16 = 8;

/// What the controller knows of the device beyond its tables.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Learned {
    /// D, u-, C, u+, U as the controller uses them: the stable points where the shuttle
    /// came to rest (the table's until it has), the unstable points the table's (or a
    /// calibration's).
    pub equilibria: Equilibria,
    /// Accepted rests per state (down, center, up), saturating.
    pub rests: [u16; 3],
    /// Release point of each leg, um, in the table's window order (C->U, C->D, U->C,
    /// D->C, U->D, D->U).
    pub release_um: [f32; 6],
    /// Releases that fell back, per leg (saturating).
    pub fell_back: [u8; 6],
    /// The force level each leg starts at, in steps of `1 / max_tries` of its usable
    /// range (0: the weakest force): the level of the leg's last verified try, so that a
    /// device that needs more force than its table says does not pay for it with failed
    /// tries on every switch.
    pub level_steps: [u8; 6],
}

/// Whether a leg from `from` to `to` moves upwards (by the table's ordering).
pub(super) fn upwards(e: &Equilibria, from: State, to: State) -> bool {
    e.position_um(to) > e.position_um(from)
}

impl Learned {
    /// Nothing learned yet: the table's (or `equilibria`'s, for a calibration) positions
    /// and first releases.
    pub(super) fn from(table: &DeviceTable, equilibria: Equilibria) -> Learned {
        let mut release_um = [0.0; 6];
        for (slot, &(from, to)) in release_um.iter_mut().zip(&TRANSITIONS) {
            *slot = first_release(table, &equilibria, from, to);
        }
        Learned {
            equilibria,
            rests: [0; 3],
            release_um,
            fell_back: [0; 6],
            level_steps: [0; 6],
        }
    }

    /// The level steps the leg `from -> to` starts at.
    pub(super) fn level_steps(&self, from: State, to: State) -> u8 {
        transition_index(from, to)
            .and_then(|i| self.level_steps.get(i).copied())
            .unwrap_or(0)
    }

    /// The leg `from -> to` verified at `steps`.
    pub(super) fn verified_at(&mut self, from: State, to: State, steps: u8) {
        if let Some(l) = transition_index(from, to).and_then(|i| self.level_steps.get_mut(i)) {
            *l = steps;
        }
    }

    /// The release point of the leg `from -> to`, um (`None` for `from == to`).
    pub(super) fn release_um(&self, from: State, to: State) -> Option<f32> {
        transition_index(from, to).and_then(|i| self.release_um.get(i).copied())
    }

    /// The state a rest at `x_um` belongs to by the learned ordering, and whether it lies
    /// within that state's band around the table position (`table`).
    pub(super) fn rest_state(&self, table: &Equilibria, x_um: f32) -> (State, bool) {
        let e = &self.equilibria;
        let s = if x_um < 0.5 * (e.down_um + e.center_um) {
            State::Down
        } else if x_um > 0.5 * (e.center_um + e.up_um) {
            State::Up
        } else {
            State::Center
        };
        let band = REST_BAND_FRACTION * basin_half_width(table, s);
        (s, math::abs(x_um - table.position_um(s)) <= band)
    }

    /// Records an accepted rest of `s` at `x_um`.
    pub(super) fn record_rest(&mut self, s: State, x_um: f32) {
        let Some(n) = self.rests.get_mut(s.index()) else {
            return;
        };
        *n = n.saturating_add(1);
        let w = 1.0 / f32::from(if *n < REST_WINDOW { *n } else { REST_WINDOW });
        let e = &mut self.equilibria;
        let slot = match s {
            State::Down => &mut e.down_um,
            State::Center => &mut e.center_um,
            State::Up => &mut e.up_um,
        };
        *slot += (x_um - *slot) * w;
    }

    /// A release of `from -> to` made at its release point fell back after reaching
    /// `reach_um`: moves the release beyond it (see the module docs) and returns the new
    /// release. `None` when it cannot move: at its limit already, or the reach lies
    /// beyond the limit (the shuttle came back from deeper than any point of no return
    /// of the device can lie: something else sent it back, nothing is learned).
    pub(super) fn fell_back(
        &mut self,
        table: &DeviceTable,
        from: State,
        to: State,
        reach_um: f32,
    ) -> Option<f32> {
        let i = transition_index(from, to)?;
        let pnr = table.point_of_no_return_um(from, to)?;
        let span = self.equilibria.position_um(to) - pnr;
        let step = RELEASE_STEP_FRACTION * span;
        let limit = pnr + RELEASE_LIMIT_FRACTION * span;
        let old = *self.release_um.get(i)?;
        // `span` is signed: "beyond" means larger along the travel.
        if (reach_um - limit) * span > 0.0 {
            return None;
        }
        if let Some(n) = self.fell_back.get_mut(i) {
            *n = n.saturating_add(1);
        }
        let mut new = old + step;
        if (reach_um + step - new) * span > 0.0 {
            new = reach_um + step;
        }
        if (new - limit) * span > 0.0 {
            new = limit;
        }
        if (new - old) * span <= 0.0 || new.is_nan() {
            return None;
        }
        *self.release_um.get_mut(i)? = new;
        Some(new)
    }

    /// A release of `from -> to` overshot the target: if an earlier fall-back had moved
    /// the release on, moves it back one step (never before the first release), so that
    /// the release cannot only ever move on. Returns the new release when it moved.
    pub(super) fn overshot(&mut self, table: &DeviceTable, from: State, to: State) -> Option<f32> {
        let i = transition_index(from, to)?;
        let first = first_release(table, &self.equilibria, from, to);
        let pnr = table.point_of_no_return_um(from, to)?;
        let step = RELEASE_STEP_FRACTION * (self.equilibria.position_um(to) - pnr);
        let old = *self.release_um.get(i)?;
        if (old - first) * step <= 0.0 {
            return None;
        }
        let mut new = old - step;
        if (new - first) * step < 0.0 {
            new = first;
        }
        *self.release_um.get_mut(i)? = new;
        Some(new)
    }
}

/// The distance from `s`'s table position to its nearest unstable point, um.
fn basin_half_width(e: &Equilibria, s: State) -> f32 {
    match s {
        State::Down => e.unstable_low_um - e.down_um,
        State::Center => math::min(
            e.center_um - e.unstable_low_um,
            e.unstable_high_um - e.center_um,
        ),
        State::Up => e.up_um - e.unstable_high_um,
    }
}

/// The first release of a leg: its point of no return (the calibration's unstable points
/// where they differ from the table's loading path) moved on by [`PASS_FRACTION`].
fn first_release(table: &DeviceTable, e: &Equilibria, from: State, to: State) -> f32 {
    let Some(mut pnr) = table.point_of_no_return_um(from, to) else {
        // `None` only for `from == to`, which none of the six legs is: a leg that went
        // nowhere would be released where it already rests.
        return e.position_um(to);
    };
    // A calibration moves the unstable points; the return path's move with them.
    let t = &table.equilibria;
    pnr += if pnr > t.center_um {
        e.unstable_high_um - t.unstable_high_um
    } else {
        e.unstable_low_um - t.unstable_low_um
    };
    let target = e.position_um(to);
    pnr + PASS_FRACTION * (target - pnr)
}
