//! What a switch can end in ([`Fault`]), why the controller refuses a command or a
//! calibration ([`CommandError`], [`CalibrateError`]) and what it tells its log
//! ([`Event`], kept in a fixed-capacity [`EventLog`] that drops its oldest entry when full
//! and counts what it dropped), and how a [`Calibration`] takes the log's verified rests
//! ([`Calibration::record_event`]).

use heapless::Deque;

use crate::calibration::{Calibration, CalibrationError};
use crate::table::{OpenLoopVerdict, State};

/// Entries the event log keeps before it drops the oldest (25: with what the closed loop
/// learns, what each leg's samples need and the interrupt step's notes, the controller
/// keeps within its 1 KiB on the Cortex-M4F).
pub const EVENT_CAPACITY: usize = 25;

/// Why a command was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum CommandError {
    /// A switch is running (also why [`super::Controller::calibrate`] refuses then, as
    /// [`CalibrateError::Command`]).
    #[error("a switch is running")]
    Busy,
    /// Open loop after a fault: the state is unknown; call [`super::Controller::reset`].
    #[error("the state is unknown after a fault")]
    UnknownState,
    /// Open loop: the command's route has a leg `from -> to` that the table says open
    /// loop cannot make ([`crate::table::DeviceTable::open_loop_verdict`]), so nothing
    /// was started and the controller stays where it was.
    #[error("open loop cannot make {from} -> {to}: {why}")]
    OpenLoopCannot {
        /// The leg's start.
        from: State,
        /// The leg's target.
        to: State,
        /// Why not.
        why: OpenLoopVerdict,
    },
    /// Open loop: the table makes the leg `from -> to` with a shaped profile
    /// ([`crate::table::OpenLoopVerdict::Shaped`]) that this controller cannot play: its
    /// push or brake lies beyond the actuator's limits, or its durations are not whole
    /// multiples of the control period. Nothing was started.
    #[error("open loop cannot play the shaped profile of {from} -> {to}: it needs forces within the actuator's limits and durations of whole control periods (DeviceTable::shaped_to_center)")]
    ShapedNotPlayable {
        /// The leg's start.
        from: State,
        /// The leg's target.
        to: State,
    },
}

/// Why [`super::Controller::calibrate`] refused calibrated equilibria. Each variant
/// wraps the error of its kind and displays as it does.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum CalibrateError {
    /// A switch is running ([`CommandError::Busy`]): the controller takes a calibration
    /// only when idle.
    #[error(transparent)]
    Command(#[from] CommandError),
    /// The equilibria do not suit the controller ([`CalibrationError::Unusable`]): not
    /// finite, or two neighbours of D < u- < C < u+ < U no more than
    /// `verify_tolerance_um` apart.
    #[error(transparent)]
    Calibration(#[from] CalibrationError),
}

/// Why a switch failed.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum Fault {
    /// A reading was NaN.
    #[error("position reading is not a number")]
    SensorNotFinite,
    /// A reading lay outside the plausible range.
    #[error("position reading is implausible")]
    SensorOutOfRange,
    /// The latest reading is older than `stale_after_us` (or none came).
    #[error("position reading is stale")]
    SensorStale,
    /// A reading was time-stamped after `now_us`.
    #[error("position reading is from the future")]
    SensorFromFuture,
    /// The sensor returned an error (reported by the drivers, not by `step`).
    #[error("position sensor failed")]
    SensorFailed,
    /// The actuator returned an error (reported by the drivers, not by `step`).
    #[error("actuator failed")]
    ActuatorFailed,
    /// The caller's clock stopped advancing (reported by [`crate::hardware::switch_to`]).
    #[error("clock stopped advancing")]
    ClockStalled,
    /// The command was refused.
    #[error("command refused: {0}")]
    Command(CommandError),
    /// A try drove for `timeout_us` without reaching its release point.
    #[error("{from} -> {to}: no release point within the timeout")]
    NoProgress {
        /// The state the leg started from.
        from: State,
        /// The state the leg drove towards.
        to: State,
    },
    /// A try came to rest in the wrong state.
    #[error("came to rest {found}, expected {expected}")]
    WrongState {
        /// The leg's target.
        expected: State,
        /// Where the shuttle came to rest.
        found: State,
    },
    /// The shuttle came to rest where no stable point of the device can be (farther from
    /// every state's table position than the device can differ from its table): stuck,
    /// or held.
    #[error("came to rest at {x_um} um, too far from the {state} stable point")]
    NotAtStablePoint {
        /// The state whose position is nearest.
        state: State,
        /// The rest position, um.
        x_um: f32,
    },
    /// `max_tries` tries of a leg failed.
    #[error("{tries} tries to reach {target} failed; at {found}")]
    TriesExhausted {
        /// The leg's target.
        target: State,
        /// Where the shuttle was after the last try.
        found: State,
        /// Tries of the leg made, the last one included.
        tries: u8,
    },
    /// The shuttle did not come to rest within `settle_us`.
    #[error("the shuttle did not come to rest (last at {x_um} um)")]
    NotAtRest {
        /// The last accepted reading, um.
        x_um: f32,
    },
}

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
    // Out of line (see "Code size" in the controller's module docs): `Controller::log`
    // puts it at every event's call site.
    #[inline(never)]
    pub(super) fn push(&mut self, e: Event) {
        if self.events.is_full() {
            self.events.pop_front();
            self.dropped = self.dropped.saturating_add(1);
        }
        // Cannot fail: there is room now.
        let _ = self.events.push_back(e);
    }
}

/// Fed from the controller's log. Defined here, with [`Event`], so that the calibration
/// module needs nothing of the controller.
impl Calibration {
    /// Feeds an event of the controller's log: a [`Event::Verified`] is recorded (its
    /// result returned), any other event is ignored (`Ok(false)`).
    pub fn record_event(&mut self, event: &Event) -> Result<bool, CalibrationError> {
        match *event {
            Event::Verified { state, x_um, .. } => self.record(state, x_um).map(|()| true),
            _ => Ok(false),
        }
    }
}
