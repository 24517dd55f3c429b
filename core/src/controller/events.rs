//! What a switch can end in ([`Fault`], [`CommandError`]) and what the controller tells
//! its log ([`Event`], kept in a fixed-capacity [`EventLog`] that drops its oldest entry
//! when full and counts what it dropped).

use core::fmt;

use heapless::Deque;

use crate::table::{OpenLoopVerdict, State};

/// Entries the event log keeps before it drops the oldest (28: with what the closed loop
/// learns and precomputes for its worst step, the controller keeps within its 1 KiB on
/// the Cortex-M4F).
pub const EVENT_CAPACITY: usize = 28;

/// Why a command was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum CommandError {
    /// A switch is running.
    Busy,
    /// Open loop after a fault: the state is unknown; call [`super::Controller::reset`].
    UnknownState,
    /// Open loop: the command's route has a leg `from -> to` that the table says open
    /// loop cannot make ([`crate::table::DeviceTable::open_loop_verdict`]), so nothing
    /// was started and the controller stays where it was.
    OpenLoopCannot {
        /// The leg's start.
        from: State,
        /// The leg's target.
        to: State,
        /// Why not.
        why: OpenLoopVerdict,
    },
}

impl fmt::Display for CommandError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CommandError::Busy => f.write_str("a switch is running"),
            CommandError::UnknownState => f.write_str("the state is unknown after a fault"),
            CommandError::OpenLoopCannot { from, to, why } => {
                write!(f, "open loop cannot make {from} -> {to}: {why}")
            }
        }
    }
}

impl core::error::Error for CommandError {}

/// Why a switch failed.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum Fault {
    /// A reading was NaN.
    SensorNotFinite,
    /// A reading lay outside the plausible range.
    SensorOutOfRange,
    /// The latest reading is older than `stale_after_us` (or none came).
    SensorStale,
    /// A reading was time-stamped after `now_us`.
    SensorFromFuture,
    /// The sensor returned an error (reported by the drivers, not by `step`).
    SensorFailed,
    /// The actuator returned an error (reported by the drivers, not by `step`).
    ActuatorFailed,
    /// The caller's clock stopped advancing (reported by [`crate::hardware::switch_to`]).
    ClockStalled,
    /// The command was refused.
    Command(CommandError),
    /// A try drove for `timeout_us` without reaching its release point.
    NoProgress {
        /// The state the leg started from.
        from: State,
        /// The state the leg drove towards.
        to: State,
    },
    /// A try came to rest in the wrong state.
    WrongState {
        /// The leg's target.
        expected: State,
        /// Where the shuttle came to rest.
        found: State,
    },
    /// The shuttle came to rest where no stable point of the device can be (farther from
    /// every state's table position than the device can differ from its table): stuck,
    /// or held.
    NotAtStablePoint {
        /// The state whose position is nearest.
        state: State,
        /// The rest position, um.
        x_um: f32,
    },
    /// `max_tries` tries of a leg failed.
    TriesExhausted {
        /// The leg's target.
        target: State,
        /// Where the shuttle was after the last try.
        found: State,
        /// Tries of the leg made, the last one included.
        tries: u8,
    },
    /// The shuttle did not come to rest within `settle_us`.
    NotAtRest {
        /// The last accepted reading, um.
        x_um: f32,
    },
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Fault::SensorNotFinite => f.write_str("position reading is not a number"),
            Fault::SensorOutOfRange => f.write_str("position reading is implausible"),
            Fault::SensorStale => f.write_str("position reading is stale"),
            Fault::SensorFromFuture => f.write_str("position reading is from the future"),
            Fault::SensorFailed => f.write_str("position sensor failed"),
            Fault::ActuatorFailed => f.write_str("actuator failed"),
            Fault::ClockStalled => f.write_str("clock stopped advancing"),
            Fault::Command(e) => write!(f, "command refused: {e}"),
            Fault::NoProgress { from, to } => {
                write!(f, "{from} -> {to}: no release point within the timeout")
            }
            Fault::WrongState { expected, found } => {
                write!(f, "came to rest {found}, expected {expected}")
            }
            Fault::NotAtStablePoint { state, x_um } => {
                write!(
                    f,
                    "came to rest at {x_um} um, too far from the {state} stable point"
                )
            }
            Fault::TriesExhausted {
                target,
                found,
                tries,
            } => write!(f, "{tries} tries to reach {target} failed; at {found}"),
            Fault::NotAtRest { x_um } => {
                write!(f, "the shuttle did not come to rest (last at {x_um} um)")
            }
        }
    }
}

impl core::error::Error for Fault {}

/// What the event log records.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum Event {
    /// A leg started.
    SwitchStarted {
        /// The state the leg starts from.
        from: State,
        /// The state the leg drives towards.
        to: State,
        /// The leg's force, uN (closed loop: reached at the end of the ramp).
        force_un: f32,
        /// When, us: the `now_us` of the call that logged it (the caller's clock).
        at_us: u64,
    },
    /// Closed loop: the shuttle reached the leg's release point (the point of no return
    /// as the controller knows it), or would pass it within the coming period, and the
    /// drive was released there (a release for any other reason logs [`Event::Released`]).
    PointOfNoReturn {
        /// The reading the drive was released at, um.
        x_um: f32,
        /// When, us: the `now_us` of the call that logged it (the caller's clock).
        at_us: u64,
    },
    /// The drive force was released: open loop at the end of the hold, closed loop after
    /// a drive that reached no release point within `timeout_us`.
    Released {
        /// Position (closed loop), um.
        x_um: Option<f32>,
        /// When, us: the `now_us` of the call that logged it (the caller's clock).
        at_us: u64,
    },
    /// Closed loop: a settle ended without verifying the try: the shuttle came to rest
    /// outside the target's band, or not at all within the settle time (a rest that
    /// verifies logs [`Event::Verified`] only, with the same position and time).
    Settled {
        /// Rest position (the middle of the readings while still), um; when the shuttle
        /// did not come to rest within the settle time, the last reading.
        x_um: f32,
        /// When, us: the `now_us` of the call that logged it (the caller's clock).
        at_us: u64,
    },
    /// Closed loop: the shuttle came to rest in this state (what a calibration records).
    Verified {
        /// The state reached.
        state: State,
        /// Rest position, um.
        x_um: f32,
        /// When, us: the `now_us` of the call that logged it (the caller's clock).
        at_us: u64,
    },
    /// Open loop: the leg ended; its state is assumed, not measured.
    Unverified {
        /// The state assumed.
        state: State,
        /// When, us: the `now_us` of the call that logged it (the caller's clock).
        at_us: u64,
    },
    /// A try failed and another starts.
    Retry {
        /// Number of the try that starts (2 for the first retry).
        try_no: u8,
        /// Its force, uN.
        force_un: f32,
        /// Why the previous one failed.
        after: Fault,
        /// When, us: the `now_us` of the call that logged it (the caller's clock).
        at_us: u64,
    },
    /// Closed loop: a release fell back (the shuttle returned to where it started), so
    /// the point of no return lies beyond the farthest point it reached; this leg now
    /// releases later, from this switch on.
    ReleaseMoved {
        /// The state the leg starts from.
        from: State,
        /// The state the leg drives towards.
        to: State,
        /// The new release point, um.
        release_um: f32,
        /// When, us: the `now_us` of the call that logged it (the caller's clock).
        at_us: u64,
    },
    /// The switch ended in a fault.
    Fault {
        /// What the switch ended in.
        fault: Fault,
        /// When, us: the `now_us` of the call that logged it (the caller's clock).
        at_us: u64,
    },
}

/// The event log: the newest [`EVENT_CAPACITY`] events, oldest first.
#[derive(Debug, Clone)]
pub(super) struct EventLog {
    pub(super) events: Deque<Event, EVENT_CAPACITY>,
    pub(super) dropped: u32,
}

impl EventLog {
    pub(super) const fn new() -> EventLog {
        EventLog {
            events: Deque::new(),
            dropped: 0,
        }
    }

    /// Appends `e`, dropping (and counting) the oldest entry when full.
    pub(super) fn push(&mut self, e: Event) {
        if self.events.is_full() {
            self.events.pop_front();
            self.dropped = self.dropped.saturating_add(1);
        }
        // Cannot fail: there is room now.
        let _ = self.events.push_back(e);
    }
}
