//! Commissioning: measure the device the firmware was soldered to, once, and keep what
//! was measured (docs/commissioning.md).
//!
//! A [`Commissioner`] is pure and step-driven like the controller: the caller steps it
//! every `period_us` with the newest position reading and applies the force it returns;
//! it owns no clock, touches no hardware, never allocates or panics, and every `f32` input
//! (NaN and infinities included) has a defined answer. It ends, in bounded time and
//! steps, with a [`Record`] or a [`CommissionError`].
//!
//! # What it measures, and how
//!
//! Starting at rest in any state, at every rest (zero force, the readings still) it
//! classifies the rest by the nearest stable point known (measured, else the table's)
//! and does what that state still needs:
//!
//! 1. **The stable point**: the mean of the readings of every zero-force rest in the
//!    state (each averaged over `average_us` once the readings stayed within
//!    `still_tolerance_um` for `dwell_us`).
//! 2. **The stiffness**: the rests under `+stiffness_step_un` and `-stiffness_step_un`
//!    (each reached by a ramp), `k = 2 step / (x+ - x-)`.
//! 3. **The static thresholds**: a slow ramp of force (`ramp_rate_un_per_us`) from zero
//!    until the shuttle leaves its well (its speed over four readings passes
//!    `depart_speed_um_per_us` in the ramp's direction); the threshold is the force at
//!    that step, and the force is released at once, so the shuttle (just past the
//!    extreme of the curve, far from its point of no return) falls back.
//! 4. **The points of no return**: pulses of force of `pulse_us` and rising amplitude,
//!    then release: a pulse that fell back (the shuttle rests where it started) reached
//!    short of the leg's point of no return, one that went on reached beyond. The
//!    amplitude is bisected between the strongest that fell back and the weakest that
//!    went on until they lie `pulse_tolerance_un` apart. The weakest pulse that went on
//!    crossed the saddle (the potential's maximum along the path) at its slowest: where
//!    its speed after release (centred over two readings, short of the target's stable
//!    point) was lowest, refined by the vertex of a parabola through that speed and its
//!    neighbours', is the leg's point of no return, never short of the farthest point a
//!    pulse that fell back reached (a one-sided bound: the drive's coarse steps can leave
//!    that pulse well short). A pulse that went on puts the shuttle in the next
//!    state, whose own measurements and leg then continue: the legs of one side
//!    (center -> up and up -> center) converge together.
//!
//! When everything is measured it returns to center and ends with a [`Record`].
//!
//! # Refusals
//!
//! A device that does not behave as a tristable device is reported as such, never
//! measured: [`CommissionError::Stuck`] (no displacement under the stiffness step: a
//! stuck shuttle, or an actuator that delivers nothing; a position sensor cannot tell
//! the two apart), [`CommissionError::ActuatorFault`] (the caller's driver reported one),
//! [`CommissionError::BeyondReach`] (no force within the limits leaves a well),
//! [`CommissionError::NotTristable`] (a pulse that reached beyond the table's next
//! stable point still fell back, a stable point with no stiffness, or points out of
//! order), the sensor faults ([`CommissionError::SensorSaturated`],
//! [`CommissionError::SensorNotFinite`], [`CommissionError::SensorStale`]),
//! [`CommissionError::NotAtRest`] and [`CommissionError::NoConvergence`].
//!
//! # The record
//!
//! [`Record`] is 84 bytes in non-volatile storage ([`Record::to_bytes`],
//! [`Record::from_bytes`]): a magic, a version, the fingerprint of the tables it was
//! measured against, the figures, and a CRC-32 (IEEE, the `crc32fast` crate) over all
//! the bytes before it. With the `serde` feature it serialises (to JSON, for instance).
//! [`Record::commissioned_table`] makes the [`DeviceTable`] of the measured device that
//! the controller classifies, releases and verifies by; [`Commissioned`] keeps the two
//! together for [`Controller::calibrate_from`], the controller's entry point for the
//! whole measurement; [`Record::calibrated_equilibria`] gives what
//! [`crate::controller::Controller::calibrate`] takes (the points alone).

use crate::calibration::{CalibratedEquilibria, CalibrationError};
use crate::controller::{ActuatorLimits, CalibrateError, Controller, Reading};
use crate::math;
use crate::table::{
    transition_index, DeviceTable, Equilibria, ReturnPath, State, SwitchWindow, TRANSITIONS,
};

/// The record's version ([`Record::version`]).
pub const RECORD_VERSION: u16 = 1;
/// Bytes of a stored record ([`Record::to_bytes`]).
pub const RECORD_BYTES: usize = 84;
/// The first four bytes of a stored record.
pub const RECORD_MAGIC: [u8; 4] = *b"DTCM";

/// The four legs a commissioning measures, in this order in every per-leg array:
/// center -> up, center -> down, up -> center, down -> center.
/// (The first four of [`TRANSITIONS`].)
pub const LEGS: [(State, State); 4] = [
    TRANSITIONS[0],
    TRANSITIONS[1],
    TRANSITIONS[2],
    TRANSITIONS[3],
];

/// Readings kept for the speed over four readings.
const SPEED_SPAN: usize = 4;
/// The longest pulse, as a multiple of `pulse_us`, before a leg is beyond reach.
const MAX_PULSE_DOUBLINGS: u32 = 5;
/// Until a pulse goes on, each is this many times the last that fell back.
const GROWTH: f32 = 1.3;
/// A move (a pulse known to switch) is this much stronger than the weakest pulse that
/// switched, and this much more after each move that did not.
const MOVE_BOOST: f32 = 0.03;
/// Moves that did not switch before the commissioning gives up.
const MAX_FAILED_MOVES: u8 = 4;

fn leg_index(from: State, to: State) -> Option<usize> {
    transition_index(from, to).filter(|&i| i < LEGS.len())
}

/// How a commissioning runs: its pace, its tolerances and what it may ask of the
/// actuator.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct CommissionConfig {
    /// The actuator's force limits; no commanded force leaves them.
    pub limits: ActuatorLimits,
    /// The caller steps the commissioner every this many us.
    pub period_us: u32,
    /// Slope of the threshold ramps, uN per us.
    pub ramp_rate_un_per_us: f32,
    /// The force of the stiffness steps, uN (either way).
    pub stiffness_step_un: f32,
    /// Every change of a held force is ramped over this many us.
    pub force_ramp_us: u32,
    /// The shuttle is still when its readings stay within this, um, for `dwell_us`.
    pub still_tolerance_um: f32,
    /// See `still_tolerance_um`, us.
    pub dwell_us: u32,
    /// A rest position is the mean of the readings over this long, us, once still.
    pub average_us: u32,
    /// A rest not reached within this long, us, is [`CommissionError::NotAtRest`].
    pub settle_timeout_us: u32,
    /// The shuttle has left its well when its speed over four readings passes this, um/us.
    pub depart_speed_um_per_us: f32,
    /// The first length of the pulses that find the points of no return, us.
    pub pulse_us: u32,
    /// The bisection of a leg's pulse amplitude ends this close, uN.
    pub pulse_tolerance_un: f32,
    /// Pulses per leg before [`CommissionError::NoConvergence`].
    pub max_trials: u16,
    /// A reading at or beyond this magnitude, um, is the sensor's full scale:
    /// [`CommissionError::SensorSaturated`].
    pub sensor_full_scale_um: f32,
    /// No reading for this long, us, is [`CommissionError::SensorStale`].
    pub stale_after_us: u32,
    /// The whole commissioning ends within this many us ([`CommissionError::Timeout`]).
    pub max_duration_us: u32,
}

impl CommissionConfig {
    /// Defaults for `table` and `limits`: the controller's period for the table (the
    /// longest whole period its dynamics allow, 1 us without dynamics), ramps of
    /// 0.01 uN/us, a stiffness step of 5 % of the weakest table threshold, force changes
    /// over 50 us, still within 0.1 um for 100 us, rests averaged over 200 us, 20 ms to
    /// come to rest, departure at 0.05 um/us, pulses of two periods bisected to 0.01 uN
    /// (an actuator coarser than that ends between two of its adjacent levels), 48
    /// pulses per leg, the sensor's full scale at the
    /// table's range widened by a quarter, stale after 20 us, 2 s in all.
    pub fn default_for(table: &DeviceTable, limits: ActuatorLimits) -> CommissionConfig {
        let period_us = match &table.dynamics {
            Some(d) if d.max_period_us.is_finite() && d.max_period_us >= 1.0 => {
                // `as` saturates.
                math::max_u32(d.max_period_us as u32, 1)
            }
            _ => 1,
        };
        let mut weakest = f32::INFINITY;
        for w in table.windows.iter() {
            for b in [w.force_min_un, w.force_max_un].into_iter().flatten() {
                let b = math::abs(b);
                if b.is_finite() && b > 0.0 && b < weakest {
                    weakest = b;
                }
            }
        }
        let mut step = 0.05 * weakest;
        if !step.is_finite() || step <= 0.0 {
            step = 1.0;
        }
        let res = if limits.resolution_un.is_finite() {
            math::abs(limits.resolution_un)
        } else {
            0.0
        };
        step = math::max(step, 4.0 * res);
        let f = &table.force;
        let span = math::max(math::abs(f.x_min_um), math::abs(f.x_max_um()));
        let full_scale = if span.is_finite() && span > 0.0 {
            1.25 * span
        } else {
            100.0
        };
        CommissionConfig {
            limits,
            period_us,
            ramp_rate_un_per_us: 0.01,
            stiffness_step_un: step,
            force_ramp_us: 50,
            still_tolerance_um: 0.1,
            dwell_us: 100,
            average_us: 200,
            settle_timeout_us: 20_000,
            depart_speed_um_per_us: 0.05,
            pulse_us: 2 * period_us,
            pulse_tolerance_un: 0.01,
            max_trials: 48,
            sensor_full_scale_um: full_scale,
            stale_after_us: 20,
            max_duration_us: 2_000_000,
        }
    }

    fn check(&self) -> Result<(), CommissionError> {
        let l = &self.limits;
        let pos = |x: f32| x.is_finite() && x > 0.0;
        let ok = pos(l.max_up_un)
            && pos(l.max_down_un)
            && l.resolution_un.is_finite()
            && l.resolution_un >= 0.0
            && pos(self.ramp_rate_un_per_us)
            && pos(self.stiffness_step_un)
            && self.stiffness_step_un < math::min(l.max_up_un, l.max_down_un)
            && pos(self.still_tolerance_um)
            && pos(self.depart_speed_um_per_us)
            && pos(self.pulse_tolerance_un)
            && pos(self.sensor_full_scale_um)
            && self.period_us > 0
            && self.dwell_us > 0
            && self.average_us > 0
            && self.settle_timeout_us > 0
            && self.pulse_us > 0
            && self.max_trials > 0
            && self.stale_after_us > 0
            && self.max_duration_us > 0;
        if ok {
            Ok(())
        } else {
            Err(CommissionError::BadConfig)
        }
    }
}

/// Why a commissioning measured nothing. None of these is ever stored as a measurement.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum CommissionError {
    /// A configuration number is NaN, infinite, zero or negative, or the stiffness step
    /// is beyond the actuator.
    #[error("the commissioning configuration is not usable")]
    BadConfig,
    /// The shuttle did not move under the stiffness step: it is stuck, or the actuator
    /// delivers no force (a position sensor cannot tell the two apart).
    #[error("the shuttle does not move in {state} at {x_um} um: stuck, or the actuator delivers no force")]
    Stuck {
        /// The state it rests in.
        state: State,
        /// Where, um.
        x_um: f32,
    },
    /// The caller's actuator driver reported a fault ([`Commissioner::actuator_fault`]).
    #[error("the actuator reported a fault")]
    ActuatorFault,
    /// No force within the actuator's limits (nor the longest pulse) leaves `from`
    /// towards `to`.
    #[error("no force within the actuator's limits switches {from} -> {to}")]
    BeyondReach {
        /// Starting state.
        from: State,
        /// Target state.
        to: State,
    },
    /// The device is not tristable: a pulse carried the shuttle beyond the table's
    /// stable point of `to` and it still fell back; or a stable point with no positive
    /// stiffness; or measured points out of the order D < u- < C < u+ < U.
    #[error("the device is not tristable (no {to} state found from {from})")]
    NotTristable {
        /// Where the search started.
        from: State,
        /// The state not found (or out of order).
        to: State,
    },
    /// A reading at or beyond the sensor's full scale.
    #[error("the sensor reads {x_um} um, at or beyond its full scale")]
    SensorSaturated {
        /// The reading, um.
        x_um: f32,
    },
    /// A reading that is NaN.
    #[error("the sensor reading is not a number")]
    SensorNotFinite,
    /// No reading for longer than `stale_after_us`, or one from the future.
    #[error("no fresh sensor reading")]
    SensorStale,
    /// The shuttle did not come to rest within `settle_timeout_us`.
    #[error("the shuttle did not come to rest (last reading {x_um} um)")]
    NotAtRest {
        /// The last reading, um.
        x_um: f32,
    },
    /// A leg's bisection did not end within `max_trials` pulses, or moves that should
    /// switch kept failing.
    #[error("the {from} -> {to} point of no return was not found within the trials allowed")]
    NoConvergence {
        /// Starting state.
        from: State,
        /// Target state.
        to: State,
    },
    /// The commissioning took longer than `max_duration_us`.
    #[error("the commissioning took longer than allowed")]
    Timeout,
    /// The record was made against other tables ([`Record::commissioned_table`]).
    #[error("the record was measured against other tables")]
    OtherTables,
}

/// Why stored bytes are no record ([`Record::from_bytes`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum RecordError {
    /// Fewer than [`RECORD_BYTES`] bytes.
    #[error("a commissioning record is {RECORD_BYTES} bytes")]
    TooShort,
    /// Not [`RECORD_MAGIC`]: erased or never written.
    #[error("no commissioning record (bad magic)")]
    NoRecord,
    /// A version this firmware does not read.
    #[error("commissioning record version {0} is not supported")]
    Version(u16),
    /// The CRC does not match: the record is damaged.
    #[error("the commissioning record's check does not match")]
    BadCheck,
    /// The figures are not finite or not in the order a tristable device has.
    #[error("the commissioning record's figures are not a tristable device's")]
    Invalid,
}

/// A figure per stable state.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct PerState {
    /// Down.
    pub down: f32,
    /// Center.
    pub center: f32,
    /// Up.
    pub up: f32,
}

impl PerState {
    fn from_array(a: [f32; 3]) -> PerState {
        let [down, center, up] = a;
        PerState { down, center, up }
    }

    /// The figure of `s`.
    pub const fn get(&self, s: State) -> f32 {
        match s {
            State::Down => self.down,
            State::Center => self.center,
            State::Up => self.up,
        }
    }

    const fn array(&self) -> [f32; 3] {
        [self.down, self.center, self.up]
    }
}

/// A figure per measured leg ([`LEGS`]).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct PerLeg {
    /// Center -> up.
    pub center_up: f32,
    /// Center -> down.
    pub center_down: f32,
    /// Up -> center.
    pub up_center: f32,
    /// Down -> center.
    pub down_center: f32,
}

impl PerLeg {
    fn from_array(a: [f32; 4]) -> PerLeg {
        let [center_up, center_down, up_center, down_center] = a;
        PerLeg {
            center_up,
            center_down,
            up_center,
            down_center,
        }
    }

    /// The figure of the leg `from -> to`; `None` for a leg not measured.
    pub fn get(&self, from: State, to: State) -> Option<f32> {
        leg_index(from, to).and_then(|i| self.array().get(i).copied())
    }

    const fn array(&self) -> [f32; 4] {
        [
            self.center_up,
            self.center_down,
            self.up_center,
            self.down_center,
        ]
    }
}

/// What a commissioning measured: small, fixed-size, for non-volatile storage.
///
/// Forces are whole-device, uN, positive upwards; positions um; stiffness uN/um.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Record {
    /// [`RECORD_VERSION`].
    pub version: u16,
    /// [`DeviceTable::fingerprint`] of the tables the device was measured against.
    pub table_fingerprint: u64,
    /// The stable points: the mean zero-force rest of each state, um.
    pub stable_um: PerState,
    /// The stiffness at each stable point, uN/um.
    pub stiffness_un_per_um: PerState,
    /// The static threshold of each leg: the force at which a slow ramp took the shuttle
    /// out of its well, uN (signed).
    pub threshold_un: PerLeg,
    /// The point of no return of each leg, um: where the weakest pulse that went on was
    /// slowest after its release (the saddle), never short of the farthest point a pulse
    /// that fell back reached.
    pub point_of_no_return_um: PerLeg,
    /// Time the commissioning took, us.
    pub duration_us: u32,
    /// Pulses it made (every leg).
    pub pulses: u16,
}

fn put(buf: &mut [u8; RECORD_BYTES], at: usize, bytes: &[u8]) {
    if let Some(dst) = buf.get_mut(at..at + bytes.len()) {
        dst.copy_from_slice(bytes);
    }
}

fn get4(b: &[u8], at: usize) -> [u8; 4] {
    let mut out = [0; 4];
    if let Some(src) = b.get(at..at + 4) {
        out.copy_from_slice(src);
    }
    out
}

fn crc32(bytes: &[u8]) -> u32 {
    let mut h = crc32fast::Hasher::new();
    h.update(bytes);
    h.finalize()
}

impl Record {
    /// The 84 bytes of non-volatile storage, little-endian: magic `DTCM` (0..4), version
    /// u16 (4), length u16 (6), table fingerprint u64 (8), stable points D, C, U f32
    /// (16..28), stiffnesses (28..40), thresholds in [`LEGS`] order (40..56), points of
    /// no return (56..72), duration us u32 (72), pulses u16 (76), reserved u16 (78),
    /// CRC-32 (IEEE) of bytes 0..80 (80..84).
    pub fn to_bytes(&self) -> [u8; RECORD_BYTES] {
        let mut b = [0u8; RECORD_BYTES];
        put(&mut b, 0, &RECORD_MAGIC);
        put(&mut b, 4, &self.version.to_le_bytes());
        put(&mut b, 6, &(RECORD_BYTES as u16).to_le_bytes());
        put(&mut b, 8, &self.table_fingerprint.to_le_bytes());
        let mut at = 16;
        let figures = self
            .stable_um
            .array()
            .into_iter()
            .chain(self.stiffness_un_per_um.array())
            .chain(self.threshold_un.array())
            .chain(self.point_of_no_return_um.array());
        for x in figures {
            put(&mut b, at, &x.to_le_bytes());
            at += 4;
        }
        put(&mut b, 72, &self.duration_us.to_le_bytes());
        put(&mut b, 76, &self.pulses.to_le_bytes());
        let crc = crc32(b.get(..80).unwrap_or(&[]));
        put(&mut b, 80, &crc.to_le_bytes());
        b
    }

    /// A record from stored bytes (the first [`RECORD_BYTES`] of `bytes`), refused when
    /// too short, erased, of another version, damaged (CRC) or not a tristable device's.
    pub fn from_bytes(bytes: &[u8]) -> Result<Record, RecordError> {
        let b = bytes.get(..RECORD_BYTES).ok_or(RecordError::TooShort)?;
        if get4(b, 0) != RECORD_MAGIC {
            return Err(RecordError::NoRecord);
        }
        let [v0, v1, _, _] = get4(b, 4);
        let version = u16::from_le_bytes([v0, v1]);
        let crc = u32::from_le_bytes(get4(b, 80));
        if crc != crc32(b.get(..80).unwrap_or(&[])) {
            return Err(RecordError::BadCheck);
        }
        if version != RECORD_VERSION {
            return Err(RecordError::Version(version));
        }
        let f = |at: usize| f32::from_le_bytes(get4(b, at));
        let [a, bb, c, d] = get4(b, 8);
        let [e, g, h, i] = get4(b, 12);
        let [p0, p1, _, _] = get4(b, 76);
        let r = Record {
            version,
            table_fingerprint: u64::from_le_bytes([a, bb, c, d, e, g, h, i]),
            stable_um: PerState::from_array([f(16), f(20), f(24)]),
            stiffness_un_per_um: PerState::from_array([f(28), f(32), f(36)]),
            threshold_un: PerLeg::from_array([f(40), f(44), f(48), f(52)]),
            point_of_no_return_um: PerLeg::from_array([f(56), f(60), f(64), f(68)]),
            duration_us: u32::from_le_bytes(get4(b, 72)),
            pulses: u16::from_le_bytes([p0, p1]),
        };
        if r.is_valid() {
            Ok(r)
        } else {
            Err(RecordError::Invalid)
        }
    }

    /// Whether every figure is finite, the points in the order D < u- < C < u+ < U (both
    /// legs' points of no return of each side), the stiffnesses positive and the
    /// thresholds of the sign their legs need.
    pub fn is_valid(&self) -> bool {
        let s = &self.stable_um;
        let p = &self.point_of_no_return_um;
        let t = &self.threshold_un;
        let all_finite = s
            .array()
            .into_iter()
            .chain(self.stiffness_un_per_um.array())
            .chain(t.array())
            .chain(p.array())
            .all(f32::is_finite);
        let ordered = |u_lo: f32, u_hi: f32| {
            s.down < u_lo && u_lo < s.center && s.center < u_hi && u_hi < s.up
        };
        all_finite
            && ordered(p.center_down, p.center_up)
            && ordered(p.down_center, p.up_center)
            && self.stiffness_un_per_um.array().iter().all(|&k| k > 0.0)
            && t.center_up > 0.0
            && t.down_center > 0.0
            && t.center_down < 0.0
            && t.up_center < 0.0
    }

    /// The measured device's equilibria: its stable points, and each side's unstable
    /// point halfway between the two legs' points of no return (the leg from center
    /// reaches it from center's side, the leg from the outer state from the other).
    pub fn equilibria(&self) -> Equilibria {
        let s = &self.stable_um;
        let p = &self.point_of_no_return_um;
        Equilibria {
            down_um: s.down,
            unstable_low_um: 0.5 * (p.center_down + p.down_center),
            center_um: s.center,
            unstable_high_um: 0.5 * (p.center_up + p.up_center),
            up_um: s.up,
        }
    }

    /// The measured device's six windows, in the table's order, by the switching rules
    /// (docs/switching.md) from the measured thresholds.
    pub fn windows(&self) -> [SwitchWindow; 6] {
        let t = &self.threshold_un;
        let w = |from, to, lo, hi| SwitchWindow {
            from,
            to,
            force_min_un: lo,
            force_max_un: hi,
        };
        use State::{Center as C, Down as D, Up as U};
        [
            w(C, U, Some(t.center_up), None),
            w(C, D, None, Some(t.center_down)),
            w(U, C, Some(t.center_down), Some(t.up_center)),
            w(D, C, Some(t.down_center), Some(t.center_up)),
            w(U, D, None, Some(t.center_down)),
            w(D, U, Some(t.center_up), None),
        ]
    }

    /// The equilibria for [`crate::controller::Controller::calibrate`] (nothing
    /// clamped). The controller judges rests against its table's positions, so a device
    /// far from its table needs [`Record::commissioned_table`] instead.
    pub fn calibrated_equilibria(&self) -> CalibratedEquilibria {
        CalibratedEquilibria {
            equilibria: self.equilibria(),
            clamped: [false, false],
        }
    }

    /// The measured device as a table: `base` with the measured equilibria and windows
    /// (no robust windows: the measured device's own supersede a population's) and, for a
    /// design whose parts snap, the return path's points of no return from the legs
    /// leaving the outer states. The force curve, dynamics and open-loop verdicts stay
    /// the base's. Refused for a record of other tables or an invalid one. A firmware
    /// keeps the result in a `static` (the controller takes `&'static DeviceTable`).
    pub fn commissioned_table(&self, base: &DeviceTable) -> Result<DeviceTable, CommissionError> {
        if self.table_fingerprint != base.fingerprint {
            return Err(CommissionError::OtherTables);
        }
        if !self.is_valid() {
            return Err(CommissionError::NotTristable {
                from: State::Center,
                to: State::Center,
            });
        }
        let p = &self.point_of_no_return_um;
        let (equilibria, return_path) = match &base.return_path {
            None => (self.equilibria(), None),
            Some(r) => (
                Equilibria {
                    unstable_low_um: p.center_down,
                    unstable_high_um: p.center_up,
                    ..self.equilibria()
                },
                Some(ReturnPath {
                    unstable_low_um: p.down_center,
                    unstable_high_um: p.up_center,
                    ..*r
                }),
            ),
        };
        Ok(DeviceTable {
            equilibria,
            windows: self.windows(),
            robust_windows: None,
            return_path,
            ..*base
        })
    }
}

/// A commissioned device: its [`Record`] and the table made from it
/// ([`Record::commissioned_table`]), what [`Controller::calibrate_from`] takes.
///
/// The controller keeps a `&'static` reference to its table, so a `Commissioned` lives
/// as long as the controller uses it: a firmware keeps it in a `static` it owns (written
/// once at start, after loading the record), a host leaks a `Box`.
///
/// ```
/// use dttm_core::commissioning::{Commissioned, Record};
/// use dttm_core::controller::{ActuatorLimits, Controller, ControllerConfig, Mode};
/// use dttm_core::devices::PAPER_2009;
/// use dttm_core::table::State;
///
/// fn controller_from(
///     stored: &[u8],
///     slot: &'static mut Option<Commissioned>,
///     limits: ActuatorLimits,
/// ) -> Option<Controller> {
///     let cfg = ControllerConfig::default_for(&PAPER_2009, limits, Mode::ClosedLoop);
///     let mut ctrl = Controller::new(&PAPER_2009, cfg, State::Center).ok()?;
///     let record = Record::from_bytes(stored).ok()?; // damaged, erased: commission again
///     let c: &'static Commissioned = slot.insert(Commissioned::new(record, &PAPER_2009).ok()?);
///     ctrl.calibrate_from(c).ok()?; // measured against other tables: again
///     Some(ctrl)
/// }
/// let limits = ActuatorLimits { max_up_un: 57.0, max_down_un: 57.0, resolution_un: 0.11 };
/// let slot = Box::leak(Box::new(None));
/// assert!(controller_from(&[0xff; 84], slot, limits).is_none()); // nothing stored
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Commissioned {
    record: Record,
    table: DeviceTable,
}

impl Commissioned {
    /// The device `record` measured against `base`; refused for a record of other tables
    /// ([`CommissionError::OtherTables`]) or an invalid one.
    pub fn new(record: Record, base: &DeviceTable) -> Result<Commissioned, CommissionError> {
        let table = record.commissioned_table(base)?;
        Ok(Commissioned { record, table })
    }

    /// What was measured.
    pub const fn record(&self) -> &Record {
        &self.record
    }

    /// The measured device as a table: the base's force curve and dynamics, the measured
    /// equilibria, windows and points of no return.
    pub const fn table(&self) -> &DeviceTable {
        &self.table
    }
}

impl Controller {
    /// Classify, release and verify by the measured device from now on: its stable
    /// points (the rest bands around them), its windows (the forces each leg drives
    /// with, the brake's bounds) and its points of no return (where each leg releases),
    /// all from `c`'s table. The configuration stays the controller's and is checked
    /// against the measured device; what was learned is forgotten.
    /// [`Controller::calibrate`], by contrast, moves the stable and unstable points alone
    /// and keeps judging rests by the table's positions and driving by its windows.
    ///
    /// Refused while a switch runs ([`CommandError::Busy`]), for a record measured
    /// against other tables than the controller's ([`CalibrationError::OtherTables`]),
    /// and when the configuration does not suit the measured device (a basin too narrow
    /// for `verify_tolerance_um`, a window too narrow for the margins:
    /// [`CalibrationError::Unusable`]). [`Controller::table`] then returns `c.table()`,
    /// and [`Controller::clear_calibration`] returns to its equilibria.
    ///
    /// [`CommandError::Busy`]: crate::controller::CommandError::Busy
    pub fn calibrate_from(&mut self, c: &'static Commissioned) -> Result<(), CalibrateError> {
        // The commissioned table keeps its base's fingerprint, the record's.
        if c.table.fingerprint != self.table().fingerprint {
            return Err(CalibrationError::OtherTables.into());
        }
        self.retable(&c.table)
    }
}

/// What [`Commissioner::step`] asks for.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct CommissionOutputs {
    /// Force to command now, uN; always within the configured limits.
    pub force_un: f32,
    /// `Some` exactly once, at the step that ends the commissioning.
    pub done: Option<Result<Record, CommissionError>>,
    /// When the next step is due, us (`u64::MAX` once done).
    pub next_step_at_us: u64,
}

/// Per-leg state of the pulse bisection.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Leg {
    /// The measured static threshold, uN (signed), once measured.
    threshold_un: Option<f32>,
    /// |amplitude| of the strongest pulse that fell back (0: none), uN.
    lo_un: f32,
    /// |amplitude| of the weakest pulse that went on (infinity: none), uN.
    hi_un: f32,
    /// Pulse length, us.
    pulse_us: u32,
    /// Farthest point reached by a pulse that fell back, um (`None`: none did).
    reach_um: Option<f32>,
    /// Where the weakest pulse that went on was slowest after its release, short of the
    /// target's stable point, um (`None`: not seen): the saddle, the potential's maximum
    /// along the path.
    slow_um: Option<f32>,
    trials: u16,
    failed_moves: u8,
}

impl Leg {
    const NEW: Leg = Leg {
        threshold_un: None,
        lo_un: 0.0,
        hi_un: f32::INFINITY,
        pulse_us: 0,
        reach_um: None,
        slow_um: None,
        trials: 0,
        failed_moves: 0,
    };
}

/// What a zero-force rest follows.
#[derive(Debug, Clone, Copy, PartialEq)]
enum After {
    Start,
    Stiffness,
    Ramp,
    Trial { leg: usize, amplitude_un: f32 },
    Move { leg: usize },
}

/// What a rest is for.
#[derive(Debug, Clone, Copy, PartialEq)]
enum RestFor {
    /// Zero force: classify and plan.
    Judge(After),
    /// Under +step: then -step.
    StiffPlus(State),
    /// Under -step, with the rest under +step.
    StiffMinus(State, f32),
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Action {
    /// Hold `target_un` (ramped from `from_un` over `force_ramp_us` from `since_us`),
    /// wait until still, average.
    Rest {
        purpose: RestFor,
        from_un: f32,
        target_un: f32,
        since_us: u64,
        /// Still window: its start (u64::MAX: not started), min and max reading.
        window_us: u64,
        lo_um: f32,
        hi_um: f32,
        /// Averaging: start (u64::MAX: not yet), sum and count.
        avg_us: u64,
        sum_um: f32,
        n: u32,
    },
    /// A threshold ramp of leg `leg`.
    Ramp {
        leg: usize,
        since_us: u64,
        start_um: f32,
    },
    /// A pulse of `amplitude_un` (signed) until `until_us`.
    Pulse {
        after: After,
        amplitude_un: f32,
        until_us: u64,
    },
    Done,
}

/// The commissioning routine (see the module docs).
#[derive(Debug, Clone)]
pub struct Commissioner<'t> {
    table: &'t DeviceTable,
    cfg: CommissionConfig,
    action: Action,
    force_un: f32,
    legs: [Leg; 4],
    /// Mean zero-force rest per state, and how many.
    stable_sum: [f32; 3],
    stable_n: [u32; 3],
    /// The stiffness at each stable point, uN/um, once measured.
    stiffness: [Option<f32>; 3],
    /// The last readings (newest last), for the speed over four.
    recent: [(f32, u64); SPEED_SPAN + 1],
    recent_n: usize,
    last_reading_us: u64,
    started_us: Option<u64>,
    /// Farthest reading in each direction since the last pulse began.
    reach_max_um: f32,
    reach_min_um: f32,
    /// Where the shuttle moved slowest after the last trial pulse's release.
    slow: Slow,
    pulses: u16,
    result: Option<Result<Record, CommissionError>>,
    reported: bool,
}

impl<'t> Commissioner<'t> {
    /// A commissioning of the device `table` describes, with `cfg`; the shuttle should be
    /// at rest (in any state). A bad configuration ends it at the first step
    /// ([`CommissionError::BadConfig`]).
    pub fn new(table: &'t DeviceTable, cfg: CommissionConfig) -> Commissioner<'t> {
        let mut legs = [Leg::NEW; 4];
        for l in legs.iter_mut() {
            l.pulse_us = cfg.pulse_us;
        }
        let mut c = Commissioner {
            table,
            cfg,
            action: Action::Done,
            force_un: 0.0,
            legs,
            stable_sum: [0.0; 3],
            stable_n: [0; 3],
            stiffness: [None; 3],
            recent: [(0.0, 0); SPEED_SPAN + 1],
            recent_n: 0,
            last_reading_us: 0,
            started_us: None,
            reach_max_um: f32::NEG_INFINITY,
            reach_min_um: f32::INFINITY,
            slow: Slow::NONE,
            pulses: 0,
            result: None,
            reported: false,
        };
        match cfg.check() {
            Ok(()) => c.action = c.rest(RestFor::Judge(After::Start), 0.0, 0),
            Err(e) => c.result = Some(Err(e)),
        }
        c
    }

    /// The configuration.
    pub fn config(&self) -> &CommissionConfig {
        &self.cfg
    }

    /// Whether it has ended (with a record or an error).
    pub fn is_done(&self) -> bool {
        self.result.is_some()
    }

    /// The record, or why there is none; `None` while it runs.
    pub fn result(&self) -> Option<Result<Record, CommissionError>> {
        self.result
    }

    /// The caller's actuator driver reported a fault: the commissioning ends with
    /// [`CommissionError::ActuatorFault`] and releases the force.
    pub fn actuator_fault(&mut self) {
        self.fail(CommissionError::ActuatorFault);
    }

    fn fail(&mut self, e: CommissionError) {
        if self.result.is_none() {
            self.result = Some(Err(e));
        }
        self.action = Action::Done;
        self.force_un = 0.0;
    }

    fn rest(&self, purpose: RestFor, target_un: f32, now_us: u64) -> Action {
        Action::Rest {
            purpose,
            from_un: self.force_un,
            target_un,
            since_us: now_us,
            window_us: u64::MAX,
            lo_um: 0.0,
            hi_um: 0.0,
            avg_us: u64::MAX,
            sum_um: 0.0,
            n: 0,
        }
    }

    /// The force held within the limits (less half the resolution); NaN gives 0.
    fn clamp(&self, f: f32) -> f32 {
        let l = &self.cfg.limits;
        let half = 0.5 * l.resolution_un;
        let up = math::max(l.max_up_un - half, 0.0);
        let down = math::max(l.max_down_un - half, 0.0);
        if f.is_nan() {
            0.0
        } else if f > up {
            up
        } else if f < -down {
            -down
        } else {
            f
        }
    }

    fn limit_towards(&self, upwards: bool) -> f32 {
        let l = &self.cfg.limits;
        let half = 0.5 * l.resolution_un;
        if upwards {
            l.max_up_un - half
        } else {
            l.max_down_un - half
        }
    }

    /// The stable point of `s` as known: the measured mean, else the table's.
    fn stable_um(&self, s: State) -> f32 {
        let i = s.index();
        match (self.stable_n.get(i), self.stable_sum.get(i)) {
            (Some(&n), Some(&sum)) if n > 0 => sum / n as f32,
            _ => self.table.equilibria.position_um(s),
        }
    }

    fn classify(&self, x: f32) -> State {
        let (d, c, u) = (
            self.stable_um(State::Down),
            self.stable_um(State::Center),
            self.stable_um(State::Up),
        );
        if x < 0.5 * (d + c) {
            State::Down
        } else if x > 0.5 * (c + u) {
            State::Up
        } else {
            State::Center
        }
    }

    /// One step: `reading` is the newest position reading (or `None`). Returns the force
    /// to command and, once, the result.
    pub fn step(&mut self, now_us: u64, reading: Option<Reading>) -> CommissionOutputs {
        if self.result.is_none() {
            self.advance(now_us, reading);
        }
        if self.result.is_some() {
            self.force_un = 0.0;
            self.action = Action::Done;
            let done = if self.reported {
                None
            } else {
                self.reported = true;
                self.result
            };
            return CommissionOutputs {
                force_un: 0.0,
                done,
                next_step_at_us: u64::MAX,
            };
        }
        self.force_un = self.clamp(self.force_un);
        CommissionOutputs {
            force_un: self.force_un,
            done: None,
            next_step_at_us: now_us.saturating_add(u64::from(self.cfg.period_us)),
        }
    }

    fn advance(&mut self, now_us: u64, reading: Option<Reading>) {
        let started = *self.started_us.get_or_insert(now_us);
        if now_us.saturating_sub(started) > u64::from(self.cfg.max_duration_us) {
            return self.fail(CommissionError::Timeout);
        }
        let x = match reading {
            Some(r) if r.at_us > now_us => return self.fail(CommissionError::SensorStale),
            Some(r) if r.x_um.is_nan() => return self.fail(CommissionError::SensorNotFinite),
            Some(r) if math::abs(r.x_um) >= self.cfg.sensor_full_scale_um => {
                return self.fail(CommissionError::SensorSaturated { x_um: r.x_um })
            }
            Some(r) => {
                self.last_reading_us = r.at_us;
                self.push_reading(r.x_um, r.at_us);
                r.x_um
            }
            None => {
                let since = if self.recent_n == 0 {
                    started
                } else {
                    self.last_reading_us
                };
                if now_us.saturating_sub(since) > u64::from(self.cfg.stale_after_us) {
                    return self.fail(CommissionError::SensorStale);
                }
                return; // hold the force until a reading comes
            }
        };
        if now_us.saturating_sub(self.last_reading_us) > u64::from(self.cfg.stale_after_us) {
            return self.fail(CommissionError::SensorStale);
        }
        self.reach_max_um = math::max(self.reach_max_um, x);
        self.reach_min_um = math::min(self.reach_min_um, x);
        if self.slow.watch.is_some() && matches!(self.action, Action::Rest { .. }) {
            self.watch_slowest();
        }
        match self.action {
            Action::Rest { .. } => self.step_rest(now_us, x),
            Action::Ramp {
                leg,
                since_us,
                start_um,
            } => self.step_ramp(now_us, x, leg, since_us, start_um),
            Action::Pulse {
                after,
                amplitude_un,
                until_us,
            } => {
                if now_us >= until_us {
                    self.force_un = 0.0;
                    self.action = self.rest(RestFor::Judge(after), 0.0, now_us);
                    if let After::Trial { leg, .. } = after {
                        let (from, to) =
                            LEGS.get(leg).copied().unwrap_or((State::Center, State::Up));
                        let eq = &self.table.equilibria;
                        let dir = if eq.position_um(to) > eq.position_um(from) {
                            1.0
                        } else {
                            -1.0
                        };
                        self.slow = Slow {
                            watch: Some((dir, self.stable_um(to))),
                            ..Slow::NONE
                        };
                    }
                } else {
                    self.force_un = amplitude_un;
                }
            }
            Action::Done => {}
        }
    }

    fn push_reading(&mut self, x: f32, at: u64) {
        if self.recent_n <= SPEED_SPAN {
            if let Some(slot) = self.recent.get_mut(self.recent_n) {
                *slot = (x, at);
            }
            self.recent_n += 1;
        } else {
            self.recent.rotate_left(1);
            if let Some(slot) = self.recent.last_mut() {
                *slot = (x, at);
            }
        }
    }

    /// The reading `back` readings before the newest (0: the newest).
    fn recent_at(&self, back: usize) -> Option<(f32, u64)> {
        let len = if self.recent_n < SPEED_SPAN + 1 {
            self.recent_n
        } else {
            SPEED_SPAN + 1
        };
        len.checked_sub(1 + back)
            .and_then(|i| self.recent.get(i))
            .copied()
    }

    /// After a trial pulse's release: the reading before the newest, with its speed
    /// centred over its two neighbours, is the slowest yet if it is; the watch ends when
    /// the shuttle turns or reaches the target's stable point (as known).
    fn watch_slowest(&mut self) {
        let Some((dir, target_um)) = self.slow.watch else {
            return;
        };
        let (Some((x0, t0)), Some((x1, _)), Some((x2, t2))) =
            (self.recent_at(2), self.recent_at(1), self.recent_at(0))
        else {
            return;
        };
        if t2 <= t0 {
            return;
        }
        let v = dir * (x2 - x0) / (t2 - t0) as f32;
        if v.is_nan() || v <= 0.0 || (x1 - target_um) * dir >= 0.0 {
            self.slow.watch = None;
            return;
        }
        let w = &mut self.slow;
        // The reading after the slowest is its right neighbour.
        if let Some(m) = &mut w.slowest {
            if m.right.is_none() {
                m.right = Some((x1, v));
            }
        }
        if w.slowest.is_none_or(|m| v < m.speed) {
            w.slowest = Some(Slowest {
                x_um: x1,
                speed: v,
                left: w.prev,
                right: None,
            });
        }
        w.prev = Some((x1, v));
    }

    /// Where the speed was lowest: the vertex of the parabola through the slowest
    /// reading and its two neighbours (speed against position), if it lies between the
    /// neighbours; else the slowest reading (`None`: none was seen).
    fn slowest_um(&self) -> Option<f32> {
        let m = self.slow.slowest?;
        let (xb, vb) = (m.x_um, m.speed);
        let (Some((xa, va)), Some((xc, vc))) = (m.left, m.right) else {
            return Some(xb);
        };
        let num = (xb - xa) * (xb - xa) * (vb - vc) - (xb - xc) * (xb - xc) * (vb - va);
        let den = (xb - xa) * (vb - vc) - (xb - xc) * (vb - va);
        let x = xb - 0.5 * num / den;
        let (lo, hi) = (math::min(xa, xc), math::max(xa, xc));
        Some(if x.is_finite() && x >= lo && x <= hi {
            x
        } else {
            xb
        })
    }

    /// Speed over the last four readings, um/us (`None`: fewer).
    fn speed(&self) -> Option<f32> {
        if self.recent_n <= SPEED_SPAN {
            return None;
        }
        match (self.recent.first(), self.recent.last()) {
            (Some(&(x0, t0)), Some(&(x1, t1))) if t1 > t0 => Some((x1 - x0) / (t1 - t0) as f32),
            _ => None,
        }
    }

    fn step_rest(&mut self, now_us: u64, x: f32) {
        let Action::Rest {
            purpose,
            from_un,
            target_un,
            since_us,
            mut window_us,
            mut lo_um,
            mut hi_um,
            mut avg_us,
            mut sum_um,
            mut n,
        } = self.action
        else {
            return;
        };
        let elapsed = now_us.saturating_sub(since_us);
        if elapsed > u64::from(self.cfg.settle_timeout_us) {
            return self.fail(CommissionError::NotAtRest { x_um: x });
        }
        let ramp = u64::from(self.cfg.force_ramp_us);
        let brake = if matches!(purpose, RestFor::Judge(_)) {
            self.outward_brake(x)
        } else {
            0.0
        };
        if elapsed < ramp && ramp > 0 {
            let t = elapsed as f32 / ramp as f32;
            self.force_un = from_un + (target_un - from_un) * t + brake;
            return; // the still window starts once the force is held
        }
        self.force_un = target_un + brake;
        let tol = self.cfg.still_tolerance_um;
        if avg_us == u64::MAX {
            if window_us == u64::MAX || math::max(hi_um, x) - math::min(lo_um, x) > tol {
                window_us = now_us;
                lo_um = x;
                hi_um = x;
            } else {
                lo_um = math::min(lo_um, x);
                hi_um = math::max(hi_um, x);
            }
            if now_us.saturating_sub(window_us) >= u64::from(self.cfg.dwell_us) {
                avg_us = now_us;
            }
        }
        if avg_us != u64::MAX {
            sum_um += x;
            n += 1;
            if now_us.saturating_sub(avg_us) >= u64::from(self.cfg.average_us) {
                let mean = sum_um / n as f32;
                return self.rest_done(now_us, purpose, mean);
            }
        }
        self.action = Action::Rest {
            purpose,
            from_un,
            target_un,
            since_us,
            window_us,
            lo_um,
            hi_um,
            avg_us,
            sum_um,
            n,
        };
    }

    /// A brake on a shuttle beyond an outer stable point (as known) moving outward: the
    /// outer wells are soft beyond their stable points, and a pulse that went on with
    /// energy to spare would fly far out. It acts only beyond the stable point, never
    /// where it could decide whether a pulse went on; `-gain * v` with the gain of half
    /// the table's mass over the period (5 uN per um/us for 20 ng at 2 us).
    fn outward_brake(&self, x: f32) -> f32 {
        let v = match (
            self.recent_n
                .checked_sub(2)
                .and_then(|i| self.recent.get(i)),
            self.recent_n
                .checked_sub(1)
                .and_then(|i| self.recent.get(i)),
        ) {
            (Some(&(x0, t0)), Some(&(x1, t1))) if t1 > t0 => (x1 - x0) / (t1 - t0) as f32,
            _ => return 0.0,
        };
        if v.is_nan() || math::abs(v) <= self.cfg.depart_speed_um_per_us {
            return 0.0;
        }
        let outward = (x > self.stable_um(State::Up) && v > 0.0)
            || (x < self.stable_um(State::Down) && v < 0.0);
        if !outward {
            return 0.0;
        }
        let mass = self.table.dynamics.map_or(20.0, |d| d.mass_ng);
        let gain = 0.5 * mass / self.cfg.period_us as f32;
        let f = -gain * v;
        if f.is_finite() {
            f
        } else {
            0.0
        }
    }

    fn step_ramp(&mut self, now_us: u64, x: f32, leg: usize, since_us: u64, start_um: f32) {
        let Some(&(from, to)) = LEGS.get(leg) else {
            return self.fail(CommissionError::BadConfig);
        };
        let upwards =
            self.table.equilibria.position_um(to) > self.table.equilibria.position_um(from);
        let dir = if upwards { 1.0 } else { -1.0 };
        if self
            .speed()
            .is_some_and(|v| v * dir > self.cfg.depart_speed_um_per_us)
        {
            if let Some(l) = self.legs.get_mut(leg) {
                l.threshold_un = Some(self.force_un);
            }
            // Released at once (no ramp down): the shuttle falls back into its well.
            self.force_un = 0.0;
            self.action = self.rest(RestFor::Judge(After::Ramp), 0.0, now_us);
            return;
        }
        let f = dir * self.cfg.ramp_rate_un_per_us * now_us.saturating_sub(since_us) as f32;
        let limit = self.limit_towards(upwards);
        if math::abs(f) > limit {
            self.force_un = 0.0;
            // Pushed beyond the table's point of no return with no departure: no
            // barrier there, a device with no such state.
            let beyond = self
                .table
                .point_of_no_return_um(from, to)
                .is_some_and(|p| (x - p) * dir > 0.0);
            if beyond {
                return self.fail(CommissionError::NotTristable { from, to });
            }
            return self.fail(if math::abs(x - start_um) < self.cfg.still_tolerance_um {
                CommissionError::Stuck {
                    state: from,
                    x_um: x,
                }
            } else {
                CommissionError::BeyondReach { from, to }
            });
        }
        self.force_un = f;
    }

    fn rest_done(&mut self, now_us: u64, purpose: RestFor, mean: f32) {
        let step = self.cfg.stiffness_step_un;
        match purpose {
            RestFor::StiffPlus(s) => {
                self.action = self.rest(RestFor::StiffMinus(s, mean), -step, now_us);
            }
            RestFor::StiffMinus(s, plus) => {
                let dx = plus - mean;
                if dx.is_nan() || dx <= self.cfg.still_tolerance_um {
                    return self.fail(CommissionError::Stuck {
                        state: s,
                        x_um: mean,
                    });
                }
                if let Some(k) = self.stiffness.get_mut(s.index()) {
                    *k = Some(2.0 * step / dx);
                }
                self.action = self.rest(RestFor::Judge(After::Stiffness), 0.0, now_us);
            }
            RestFor::Judge(after) => self.judge(now_us, after, mean),
        }
    }

    fn judge(&mut self, now_us: u64, after: After, mean: f32) {
        let s = self.classify(mean);
        let i = s.index();
        if let (Some(sum), Some(n)) = (self.stable_sum.get_mut(i), self.stable_n.get_mut(i)) {
            *sum += mean;
            *n += 1;
        }
        match after {
            After::Trial { leg, amplitude_un } => {
                let Some(&(from, to)) = LEGS.get(leg) else {
                    return self.fail(CommissionError::BadConfig);
                };
                let upwards =
                    self.table.equilibria.position_um(to) > self.table.equilibria.position_um(from);
                let reach = if upwards {
                    self.reach_max_um
                } else {
                    self.reach_min_um
                };
                let a = math::abs(amplitude_un);
                let Some(l) = self.legs.get_mut(leg) else {
                    return;
                };
                // Beyond the table's stable point of the target is beyond the point of
                // no return, whatever brought the shuttle back (a travel stop, say).
                let target = self.table.equilibria.position_um(to);
                let beyond = if upwards {
                    reach > target
                } else {
                    reach < target
                };
                if s == from && !beyond {
                    l.lo_un = math::max(l.lo_un, a);
                    let farther =
                        l.reach_um
                            .is_none_or(|r| if upwards { reach > r } else { reach < r });
                    if farther {
                        l.reach_um = Some(reach);
                    }
                } else {
                    let slow = self.slowest_um();
                    let Some(l) = self.legs.get_mut(leg) else {
                        return;
                    };
                    if a <= l.hi_un && slow.is_some() {
                        l.slow_um = slow;
                    }
                    l.hi_un = math::min(l.hi_un, a);
                }
            }
            After::Move { leg } => {
                if let (Some(l), Some(&(from, to))) = (self.legs.get_mut(leg), LEGS.get(leg)) {
                    if s == from {
                        l.failed_moves = l.failed_moves.saturating_add(1);
                        if l.failed_moves > MAX_FAILED_MOVES {
                            return self.fail(CommissionError::NoConvergence { from, to });
                        }
                    }
                }
            }
            After::Start | After::Stiffness | After::Ramp => {}
        }
        self.plan(now_us, s);
    }

    fn converged(&self, leg: usize) -> bool {
        self.legs.get(leg).is_some_and(|l| {
            l.hi_un.is_finite()
                && l.hi_un - l.lo_un <= self.cfg.pulse_tolerance_un
                && l.reach_um.is_some()
        })
    }

    fn measured(&self, s: State) -> bool {
        self.stiffness.get(s.index()).is_some_and(Option::is_some)
    }

    fn legs_from(s: State) -> &'static [usize] {
        match s {
            State::Center => &[0, 1],
            State::Up => &[2],
            State::Down => &[3],
        }
    }

    /// At rest in `s` with zero force: the next action.
    fn plan(&mut self, now_us: u64, s: State) {
        if !self.measured(s) {
            self.action = self.rest(RestFor::StiffPlus(s), self.cfg.stiffness_step_un, now_us);
            return;
        }
        for &leg in Self::legs_from(s) {
            if self.legs.get(leg).is_some_and(|l| l.threshold_un.is_none()) {
                return self.start_ramp(now_us, leg);
            }
        }
        for &leg in Self::legs_from(s) {
            if !self.converged(leg) {
                return self.start_trial(now_us, leg);
            }
        }
        let all_done = (0..LEGS.len()).all(|l| self.converged(l))
            && State::ALL.iter().all(|&s| self.measured(s));
        match s {
            State::Center if all_done => self.finish(now_us),
            State::Up => self.start_move(now_us, 2),
            State::Down => self.start_move(now_us, 3),
            State::Center => {
                let up_side = !self.measured(State::Up) || !self.converged(2);
                self.start_move(now_us, if up_side { 0 } else { 1 });
            }
        }
    }

    fn start_ramp(&mut self, now_us: u64, leg: usize) {
        let start_um = self
            .recent_n
            .checked_sub(1)
            .and_then(|i| self.recent.get(i))
            .map_or(0.0, |r| r.0);
        self.recent_n = 0; // the speed over readings of the ramp only
        self.action = Action::Ramp {
            leg,
            since_us: now_us,
            start_um,
        };
    }

    fn pulse(&mut self, now_us: u64, leg: usize, magnitude_un: f32, pulse_us: u32, after: After) {
        let Some(&(from, to)) = LEGS.get(leg) else {
            return self.fail(CommissionError::BadConfig);
        };
        let upwards =
            self.table.equilibria.position_um(to) > self.table.equilibria.position_um(from);
        let a = if upwards { magnitude_un } else { -magnitude_un };
        self.pulses = self.pulses.saturating_add(1);
        self.reach_max_um = f32::NEG_INFINITY;
        self.reach_min_um = f32::INFINITY;
        self.slow.watch = None;
        self.force_un = self.clamp(a);
        self.action = Action::Pulse {
            after,
            amplitude_un: self.force_un,
            until_us: now_us.saturating_add(u64::from(pulse_us)),
        };
    }

    fn start_trial(&mut self, now_us: u64, leg: usize) {
        let Some(&(from, to)) = LEGS.get(leg) else {
            return self.fail(CommissionError::BadConfig);
        };
        let upwards =
            self.table.equilibria.position_um(to) > self.table.equilibria.position_um(from);
        let limit = self.limit_towards(upwards);
        let max_trials = self.cfg.max_trials;
        let first = self.cfg.pulse_us;
        let Some(l) = self.legs.get_mut(leg) else {
            return;
        };
        if l.trials >= max_trials {
            return self.fail(CommissionError::NoConvergence { from, to });
        }
        // The first pulse of a leg (and of a longer pulse length): a quarter of its
        // static threshold, within the limit.
        let opening = 0.25
            * l.threshold_un
                .map_or(limit, |t| math::min(math::abs(t), limit));
        let a = if l.hi_un.is_finite() {
            0.5 * (l.lo_un + l.hi_un)
        } else if l.lo_un >= limit {
            // The strongest pulse fell back: a longer pulse, from the start.
            let longer = l.pulse_us.saturating_mul(2);
            if longer > first.saturating_mul(1 << MAX_PULSE_DOUBLINGS) {
                return self.fail(CommissionError::BeyondReach { from, to });
            }
            l.pulse_us = longer;
            l.lo_un = 0.0;
            opening
        } else if l.lo_un > 0.0 {
            math::min(GROWTH * l.lo_un, limit)
        } else {
            opening
        };
        l.trials += 1;
        let pulse_us = l.pulse_us;
        self.pulse(
            now_us,
            leg,
            a,
            pulse_us,
            After::Trial {
                leg,
                amplitude_un: a,
            },
        );
    }

    fn start_move(&mut self, now_us: u64, leg: usize) {
        let Some(l) = self.legs.get(leg).copied() else {
            return;
        };
        let boost = 1.0 + MOVE_BOOST * (1.0 + f32::from(l.failed_moves));
        let a = l.hi_un * boost + self.cfg.pulse_tolerance_un;
        self.pulse(now_us, leg, a, l.pulse_us, After::Move { leg });
    }

    fn finish(&mut self, now_us: u64) {
        let started = self.started_us.unwrap_or(now_us);
        let leg = |i: usize| self.legs.get(i).copied().unwrap_or(Leg::NEW);
        // The weakest pulse that went on was slowest at the saddle; the saddle lies no
        // nearer than where a pulse that fell back turned.
        let pnr = |i: usize| {
            let l = leg(i);
            let dir = LEGS.get(i).map_or(1.0, |&(from, to)| {
                if self.table.equilibria.position_um(to) > self.table.equilibria.position_um(from) {
                    1.0
                } else {
                    -1.0
                }
            });
            match (l.slow_um, l.reach_um) {
                (Some(slow), Some(reach)) if (slow - reach) * dir > 0.0 => Some(slow),
                (_, reach) => reach,
            }
        };
        // Every figure is measured by now (`plan` finishes only then); one that is not
        // makes no record, as one out of order does not.
        let measured = (
            every(self.stiffness),
            every([0, 1, 2, 3].map(|i| leg(i).threshold_un)),
            every([0, 1, 2, 3].map(pnr)),
        );
        let record = match measured {
            (Some(stiffness), Some(thresholds), Some(pnrs)) => Some(Record {
                version: RECORD_VERSION,
                table_fingerprint: self.table.fingerprint,
                stable_um: PerState::from_array([
                    self.stable_um(State::Down),
                    self.stable_um(State::Center),
                    self.stable_um(State::Up),
                ]),
                stiffness_un_per_um: PerState::from_array(stiffness),
                threshold_un: PerLeg::from_array(thresholds),
                point_of_no_return_um: PerLeg::from_array(pnrs),
                // `as` saturates.
                duration_us: now_us.saturating_sub(started).min(u64::from(u32::MAX)) as u32,
                pulses: self.pulses,
            }),
            _ => None,
        };
        self.action = Action::Done;
        self.force_un = 0.0;
        self.result = Some(match record {
            Some(r) if r.is_valid() => Ok(r),
            _ => Err(CommissionError::NotTristable {
                from: State::Center,
                to: State::Center,
            }),
        });
    }
}

/// Every value, when none is missing.
fn every<const N: usize>(v: [Option<f32>; N]) -> Option<[f32; N]> {
    let mut out = [0.0; N];
    for (o, x) in out.iter_mut().zip(v) {
        *o = x?;
    }
    Some(out)
}

/// After a trial pulse's release, while the shuttle moves on towards the target (short of
/// its stable point): where its speed, centred over its two neighbours, was lowest.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Slow {
    /// While watching: +1 or -1 towards the target, and the target's stable point (as
    /// known), um. The watch ends when the shuttle turns or reaches it; what it found
    /// stays until the next trial pulse's release.
    watch: Option<(f32, f32)>,
    /// The slowest reading so far.
    slowest: Option<Slowest>,
    /// The last reading watched and its centred speed (um, um/us).
    prev: Option<(f32, f32)>,
}

impl Slow {
    const NONE: Slow = Slow {
        watch: None,
        slowest: None,
        prev: None,
    };
}

/// The slowest reading of a watch: where, its centred speed, and its neighbours' (um,
/// um/us; the right one comes with the next reading).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Slowest {
    x_um: f32,
    speed: f32,
    left: Option<(f32, f32)>,
    right: Option<(f32, f32)>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::{Controller, ControllerConfig, Mode};
    use crate::devices::PAPER_2009;

    const LIMITS: ActuatorLimits = ActuatorLimits {
        max_up_un: 57.0,
        max_down_un: 57.0,
        resolution_un: 0.11,
    };

    /// A record with the table's own figures.
    fn table_record() -> Record {
        let e = &PAPER_2009.equilibria;
        let w = |from, to| *PAPER_2009.window(from, to).unwrap();
        use State::{Center as C, Down as D, Up as U};
        Record {
            version: RECORD_VERSION,
            table_fingerprint: PAPER_2009.fingerprint,
            stable_um: PerState::from_array([e.down_um, e.center_um, e.up_um]),
            stiffness_un_per_um: PerState::from_array([0.74, 2.69, 0.74]),
            threshold_un: PerLeg::from_array([
                w(C, U).force_min_un.unwrap(),
                w(C, D).force_max_un.unwrap(),
                w(U, C).force_max_un.unwrap(),
                w(D, C).force_min_un.unwrap(),
            ]),
            point_of_no_return_um: PerLeg::from_array([
                e.unstable_high_um,
                e.unstable_low_um,
                e.unstable_high_um,
                e.unstable_low_um,
            ]),
            duration_us: 60_000,
            pulses: 70,
        }
    }

    /// The table's record with the stable points and points of no return 25 % inward.
    fn inward_record() -> Record {
        let mut r = table_record();
        for x in [&mut r.stable_um.down, &mut r.stable_um.up] {
            *x *= 0.75;
        }
        let p = &mut r.point_of_no_return_um;
        for x in [
            &mut p.center_up,
            &mut p.center_down,
            &mut p.up_center,
            &mut p.down_center,
        ] {
            *x *= 0.8;
        }
        r
    }

    #[test]
    fn calibrate_from_switches_by_the_measured_device() {
        let cfg = ControllerConfig::default_for(&PAPER_2009, LIMITS, Mode::ClosedLoop);
        let mut ctrl = Controller::new(&PAPER_2009, cfg, State::Center).unwrap();
        let r = inward_record();
        let c: &'static Commissioned = std::boxed::Box::leak(std::boxed::Box::new(
            Commissioned::new(r, &PAPER_2009).unwrap(),
        ));
        assert_eq!(ctrl.calibrate_from(c), Ok(()));
        assert_eq!(ctrl.table().equilibria, r.equilibria());
        assert_eq!(*ctrl.equilibria(), r.equilibria());
        assert_eq!(ctrl.table().windows, r.windows());
        // Again (the controller's table is now the commissioned one, same fingerprint).
        assert_eq!(ctrl.calibrate_from(c), Ok(()));
        // Another table's controller refuses it.
        let other: &'static DeviceTable =
            std::boxed::Box::leak(std::boxed::Box::new(DeviceTable {
                fingerprint: PAPER_2009.fingerprint ^ 1,
                ..PAPER_2009
            }));
        let mut o = Controller::new(other, cfg, State::Center).unwrap();
        assert_eq!(
            o.calibrate_from(c),
            Err(CalibrationError::OtherTables.into())
        );
        assert_eq!(o.table().equilibria, PAPER_2009.equilibria);
        // A configuration whose verify tolerance the measured basins cannot hold.
        let mut narrow = r;
        narrow.stable_um.up = narrow.point_of_no_return_um.up_center + 0.5;
        narrow.stable_um.down = narrow.point_of_no_return_um.down_center - 0.5;
        let n: &'static Commissioned = std::boxed::Box::leak(std::boxed::Box::new(
            Commissioned::new(narrow, &PAPER_2009).unwrap(),
        ));
        let mut ctrl = Controller::new(&PAPER_2009, cfg, State::Center).unwrap();
        assert_eq!(
            ctrl.calibrate_from(n),
            Err(CalibrationError::Unusable.into())
        );
        assert_eq!(ctrl.table().equilibria, PAPER_2009.equilibria, "unchanged");
        // Busy while a switch runs.
        ctrl.command(State::Up, 0).unwrap();
        assert_eq!(
            ctrl.calibrate_from(c),
            Err(crate::controller::CommandError::Busy.into())
        );
    }

    #[test]
    fn record_bytes_round_trip_and_refusals() {
        let r = table_record();
        assert!(r.is_valid());
        let b = r.to_bytes();
        assert_eq!(&b[..4], b"DTCM");
        assert_eq!(Record::from_bytes(&b), Ok(r));
        let mut bad = b;
        bad[30] ^= 0x01;
        assert_eq!(Record::from_bytes(&bad), Err(RecordError::BadCheck));
        assert_eq!(Record::from_bytes(&b[..10]), Err(RecordError::TooShort));
        assert_eq!(Record::from_bytes(&[0; 84]), Err(RecordError::NoRecord));
        let mut nan = r;
        nan.stable_um.up = f32::NAN;
        assert!(!nan.is_valid());
        assert_eq!(
            Record::from_bytes(&nan.to_bytes()),
            Err(RecordError::Invalid)
        );
        let mut v2 = r;
        v2.version = 2;
        assert_eq!(
            Record::from_bytes(&v2.to_bytes()),
            Err(RecordError::Version(2))
        );
    }

    #[test]
    fn the_table_own_record_makes_the_table_windows_and_a_usable_controller() {
        let r = table_record();
        let t = r.commissioned_table(&PAPER_2009).unwrap();
        assert_eq!(t.equilibria, PAPER_2009.equilibria);
        assert_eq!(t.windows, PAPER_2009.windows);
        let t: &'static DeviceTable = Box::leak(Box::new(t));
        let cfg = ControllerConfig::default_for(t, LIMITS, Mode::ClosedLoop);
        assert!(Controller::new(t, cfg, State::Center).is_ok());
        let mut other = PAPER_2009;
        other.fingerprint ^= 1;
        assert_eq!(
            r.commissioned_table(&other),
            Err(CommissionError::OtherTables)
        );
    }

    #[test]
    fn a_bad_configuration_ends_at_the_first_step_once() {
        let mut cfg = CommissionConfig::default_for(&PAPER_2009, LIMITS);
        cfg.stiffness_step_un = 100.0; // beyond the actuator
        let mut c = Commissioner::new(&PAPER_2009, cfg);
        let out = c.step(0, None);
        assert_eq!(out.done, Some(Err(CommissionError::BadConfig)));
        assert_eq!(out.force_un, 0.0);
        let out = c.step(2, None);
        assert_eq!(out.done, None);
        assert_eq!(out.next_step_at_us, u64::MAX);
        assert!(c.is_done());
    }

    #[test]
    fn every_reading_has_an_answer_within_the_limits() {
        let cfg = CommissionConfig::default_for(&PAPER_2009, LIMITS);
        let odd = [
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            1e30,
            -1e30,
            0.0,
            49.0,
        ];
        for (i, &x) in odd.iter().enumerate() {
            let mut c = Commissioner::new(&PAPER_2009, cfg);
            let mut ended = 0;
            for k in 0..5_000_u64 {
                let now = 2 * k;
                let x = if k < 3 { 0.0 } else { x };
                let out = c.step(
                    now,
                    Some(Reading {
                        x_um: x,
                        at_us: now,
                    }),
                );
                assert!(out.force_un.is_finite(), "{i}");
                assert!(out.force_un.abs() <= 57.0, "{i}");
                ended += usize::from(out.done.is_some());
            }
            // A NaN, an infinity, a reading beyond full scale end it; a shuttle that
            // never moves is stuck.
            assert_eq!(ended, 1, "reading {x}");
            assert!(c.result().is_some_and(|r| r.is_err()), "reading {x}");
        }
    }

    #[test]
    fn no_reading_is_a_stale_sensor() {
        let cfg = CommissionConfig::default_for(&PAPER_2009, LIMITS);
        let mut c = Commissioner::new(&PAPER_2009, cfg);
        let mut done = None;
        for k in 0..100_u64 {
            if let Some(d) = c.step(2 * k, None).done {
                done = Some(d);
                break;
            }
        }
        assert_eq!(done, Some(Err(CommissionError::SensorStale)));
        let mut c = Commissioner::new(&PAPER_2009, cfg);
        let out = c.step(
            0,
            Some(Reading {
                x_um: 0.0,
                at_us: 10,
            }),
        );
        assert_eq!(out.done, Some(Err(CommissionError::SensorStale)));
    }
}
