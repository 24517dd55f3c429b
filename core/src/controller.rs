//! The switching state machine: which force to apply, for how long, and whether the
//! switch worked (DESIGN.md section 4).
//!
//! [`Controller::step`] is a pure function of the controller's state, the time the caller
//! passes in and the latest sensor reading; it returns the force to command and, once a
//! switch has ended, its outcome. It owns no clock and touches no hardware: the blocking
//! driver [`crate::hardware::switch_to`], the simulator and the firmware do the I/O.
//!
//! Promises: no call panics, allocates or blocks; every `f32` input (NaN and infinities
//! included) has a defined answer; the commanded force always lies within the
//! [`ActuatorLimits`] the controller was built with (a NaN never leaves it).
//!
//! # Modes
//!
//! - [`Mode::OpenLoop`] (no sensor): each leg applies one force inside the transition's
//!   window, kept [`ControllerConfig::force_margin_un`] plus half the actuator's
//!   resolution away from each edge (the middle of a bounded window; for an unbounded
//!   one the threshold plus margin plus half the resolution, capped by the actuator),
//!   for `hold_us`; then it releases and waits
//!   `settle_us`. When the table carries robust windows
//!   ([`DeviceTable::robust_windows`], the forces that switched every device of a sampled
//!   population) open loop uses those instead of the nominal device's, and refuses a
//!   transition whose robust window is empty ([`ConfigReason::RobustWindowEmpty`]). The state reached is *assumed*: the log records
//!   [`Event::Unverified`]. In an underdamped device (Q ~ 10) a held step of force can
//!   overshoot a narrow window (up -> center) into the far state; only a sensor tells.
//! - [`Mode::ClosedLoop`] (position sensor): every switch starts by locating the shuttle
//!   (the first fresh reading is classified; a command to where it already rests ends
//!   verified at once). Each leg drives with the weakest usable force of its window
//!   (threshold + margin + half the resolution) until the shuttle passes the point of no
//!   return (the unstable equilibrium between the two states, plus 5 % of the distance
//!   from it to the target's stable point), or will pass it before the next step at its
//!   measured speed (a snapping shuttle moves several um per 2 us period); then it
//!   releases. While the shuttle settles, once it has been seen past the point of no
//!   return, the controller brakes: outside `verify_tolerance_um` of the target's stable
//!   point it applies `-brake_gain_un_us_per_um * v` (v from the last two readings),
//!   capped at 80 % of the threshold that would pull the state of the basin it is in
//!   away, and by the actuator. A force against
//!   the velocity only takes energy out, so the brake cannot carry the shuttle over a
//!   barrier; a proportional (not bang-bang) brake keeps the sampled loop from reversing
//!   the shuttle within a period and pumping energy in. In the tests' Q = 10 plant,
//!   up -> center without braking overshoots through center into down on every try;
//!   with it, it verifies on the first. The shuttle has settled when its readings stayed
//!   within `verify_tolerance_um` of each other for `settle_us / 5`, or `settle_us` after
//!   the release; it is verified when it then lies in the target's basin within
//!   `verify_tolerance_um` of the target's stable point. A failed try (no point of no
//!   return within `timeout_us`, the wrong state, or off the stable point) is retried from
//!   wherever the shuttle is, with the force stepped within the window by
//!   `1 / max_tries` of its usable range: stronger after no progress or falling short,
//!   weaker after an overshoot. After `max_tries` failed tries of a leg (or three times
//!   that over a whole command) the switch ends in [`Fault::TriesExhausted`]. A reading
//!   that is NaN, outside the table's range widened by 25 % of its span on each side
//!   (the outer wells are soft: a legitimate overshoot can leave the table's range),
//!   time-stamped in the future, or older than `stale_after_us` (or none at all for that
//!   long) is a fault at once ([`Fault::SensorNotFinite`], [`Fault::SensorOutOfRange`],
//!   [`Fault::SensorFromFuture`], [`Fault::SensorStale`]), never a position; the force
//!   is released at the same step.
//!
//! # Up <-> down
//!
//! [`Route::Direct`] pushes once beyond both thresholds; [`Route::ThroughCenter`] makes
//! two switches. [`Route::Auto`] always goes through center, in both modes. The direct
//! push must exceed the center-leaving threshold (35 uN for the paper's device) all the
//! way from up to past u-: it does about 1 nJ of work against a barrier of 0.14 nJ, and
//! an underdamped shuttle (Q ~ 10, a soft outer well) arrives in the far state fast
//! enough to overshoot far beyond its stable point (in the tests' damped plant: beyond
//! the table's range, even with braking). Through center, each leg releases at its own
//! point of no return, and the settle between the legs takes the energy out. The
//! direct push is there for a stiffer or better damped design, by explicit choice.
//!
//! # Event log
//!
//! Events go into a fixed-capacity log of [`EVENT_CAPACITY`] entries; when it is full
//! the oldest entry is dropped and counted ([`Controller::events_dropped`]).

use core::fmt;

use heapless::Deque;

use crate::calibration::{CalibratedEquilibria, CalibrationError};
use crate::math;
use crate::table::{DeviceTable, Equilibria, State, SwitchWindow};

/// Entries the event log keeps before it drops the oldest (31, not 32: the 24 bytes of
/// the 32nd pay for the calibrated equilibria within the controller's 1 KiB budget).
pub const EVENT_CAPACITY: usize = 31;

/// Fraction of the distance from the point of no return to the target's stable point
/// that the shuttle must pass beyond the point of no return before the release.
const PASS_FRACTION: f32 = 0.05;
/// Braking stays below this fraction of the threshold that would pull the target away.
const BRAKE_FRACTION: f32 = 0.8;
/// The plausible range of readings is the table's range widened by this fraction of
/// its span on each side.
const RANGE_SLACK_FRACTION: f32 = 0.25;
/// The settle dwell is `settle_us / DWELL_DIVISOR`.
const DWELL_DIVISOR: u32 = 5;
/// Failed tries of one command, over all its legs, are limited to this many times
/// `max_tries` (a guard against a plant that keeps changing its mind).
const TOTAL_TRIES_FACTOR: u8 = 3;

/// What the actuator can do, whole-device uN.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ActuatorLimits {
    /// Largest upward force, uN (> 0).
    pub max_up_un: f32,
    /// Largest downward force as a magnitude, uN (> 0).
    pub max_down_un: f32,
    /// Largest gap between two forces the actuator can make, uN (>= 0): a commanded force
    /// comes out within half of it.
    pub resolution_un: f32,
}

/// Whether the controller has a position sensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Mode {
    /// No sensor: timed force pulses, outcome assumed.
    OpenLoop,
    /// A position sensor: drive to the point of no return, release, verify.
    ClosedLoop,
}

/// How to go between up and down.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Route {
    /// The safe route for an underdamped design: through center (see the module docs).
    Auto,
    /// One push beyond both thresholds (required to be possible).
    Direct,
    /// Two switches, through center.
    ThroughCenter,
}

/// How the controller switches.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ControllerConfig {
    /// The actuator's reach and resolution.
    pub limits: ActuatorLimits,
    /// With or without a position sensor.
    pub mode: Mode,
    /// Up <-> down route.
    pub route: Route,
    /// Distance kept from each edge of a force window, uN (>= 0).
    pub force_margin_un: f32,
    /// Open loop: how long each force is held, us (> 0).
    pub hold_us: u32,
    /// Wait after a release before the outcome is judged, us (> 0). Closed loop: the
    /// longest wait; it ends earlier once the shuttle is still for `settle_us / 5`.
    pub settle_us: u32,
    /// Closed loop: longest drive of one try before it counts as no progress, us (> 0).
    pub timeout_us: u32,
    /// Closed loop: tries of one leg before a fault (>= 1).
    pub max_tries: u8,
    /// Closed loop: a reading older than this is a fault, us (> 0).
    pub stale_after_us: u32,
    /// Closed loop: the settled position must lie this close to the target's stable
    /// point, um (> 0, less than the distance from any stable point to its basin's edge).
    pub verify_tolerance_um: f32,
    /// Closed loop: the control period the caller steps at, us (> 0); used for
    /// [`Outputs::next_step_at_us`].
    pub period_us: u32,
    /// Closed loop: braking gain while settling, uN per (um/us) (>= 0; 0 disables
    /// braking). The brake is `-gain * v`, capped (see the module docs); keep
    /// `gain * period_us` well below the moving mass in ng, or the sampled brake can
    /// reverse the shuttle within one period and pump energy instead of taking it out.
    pub brake_gain_un_us_per_um: f32,
    /// Closed loop: the drive force rises linearly to the leg's force over this time, us
    /// (0: a step). A step flings the underdamped shuttle through the point of no return
    /// with far more kinetic energy than the switch needs; a ramp of a few of its periods
    /// lets it follow its force curve up to the threshold and snap from there.
    pub ramp_us: u32,
}

impl ControllerConfig {
    /// A configuration for `table` that suits the paper's device and similar ones:
    /// a margin of 10 % of the narrowest bounded window (at least four times the table's
    /// error), hold 300 us (about five ring-down times of a Q ~ 10, tens-of-kHz shuttle),
    /// settle 500 us, timeout 300 us, 3 tries, stale after 20 us, a tolerance of 10 % of
    /// the shortest distance from a stable point to its basin's edge, a 1 us period, a
    /// braking gain of 5 uN per um/us (a quarter of the velocity per period for a 20 ng
    /// shuttle, on the first swing after the release only) and a 30 us ramp (about two of
    /// the paper device's periods at center).
    ///
    /// The period, gain and ramp were chosen on the host simulator (dttm-firmware-sim):
    /// the paper's 20 ng shuttle crosses its center well in about 3 us, and at a 2 us
    /// period no gain/ramp pair switched reliably to center on every device (66-99 %);
    /// at 1 us every one of 6 000 random closed-loop switches ended verified on nominal
    /// devices, on both corners of the tolerances and on randomly drawn ones. At about
    /// 250 instructions a step, a 1 us period wants a core of 250 MHz or more.
    pub fn default_for(table: &DeviceTable, limits: ActuatorLimits, mode: Mode) -> Self {
        let mut narrowest = f32::INFINITY;
        for w in table.windows.iter() {
            let width = w.width_un();
            if width.is_finite() && width > 0.0 && width < narrowest {
                narrowest = width;
            }
        }
        let table_error = if table.max_table_error_un.is_finite() {
            math::abs(table.max_table_error_un)
        } else {
            0.0
        };
        let mut margin = 4.0 * table_error;
        if narrowest.is_finite() && 0.1 * narrowest > margin {
            margin = 0.1 * narrowest;
        }
        if !margin.is_finite() || margin <= 0.0 {
            margin = 1.0;
        }
        let basin = shortest_basin_half_width(table);
        let tolerance = if basin.is_finite() && basin > 0.0 {
            0.1 * basin
        } else {
            1.0
        };
        ControllerConfig {
            limits,
            mode,
            route: Route::Auto,
            force_margin_un: margin,
            hold_us: 300,
            settle_us: 500,
            timeout_us: 300,
            max_tries: 3,
            stale_after_us: 20,
            verify_tolerance_um: tolerance,
            period_us: 1,
            brake_gain_un_us_per_um: 5.0,
            ramp_us: 30,
        }
    }
}

/// The shortest distance from a stable point to the nearest unstable one, um.
fn shortest_basin_half_width(table: &DeviceTable) -> f32 {
    let e = &table.equilibria;
    let d = [
        e.unstable_low_um - e.down_um,
        e.center_um - e.unstable_low_um,
        e.unstable_high_um - e.center_um,
        e.up_um - e.unstable_high_um,
    ];
    let mut m = f32::INFINITY;
    for x in d {
        if x < m {
            m = x;
        }
    }
    m
}

/// Why a configuration was refused.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum ConfigReason {
    /// A number is NaN, infinite, negative or zero where it must not be.
    BadNumber {
        /// The field's name.
        field: &'static str,
    },
    /// The switch needs more force than the actuator has.
    BeyondReach {
        /// Force the switch needs with margin and resolution, uN (signed).
        needed_un: f32,
        /// The actuator's largest force in that direction, uN (signed).
        available_un: f32,
    },
    /// The window is narrower than the actuator's resolution plus twice the margin.
    WindowTooNarrow {
        /// The window's width, uN.
        width_un: f32,
        /// Resolution + 2 * margin, uN.
        needed_un: f32,
    },
    /// The device table is inconsistent (equilibria out of order, a window that admits
    /// zero force, a missing transition).
    BadTable,
    /// Open loop with robust windows: the transition's robust window is empty, so no
    /// single constant force switches every device of the population the table was made
    /// for (its bounds cross: `force_min_un >= force_max_un`).
    RobustWindowEmpty {
        /// The largest lower bound over the population, uN.
        force_min_un: f32,
        /// The smallest upper bound, uN.
        force_max_un: f32,
    },
}

/// A refused configuration: which transition (if the reason concerns one) and why.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ConfigError {
    /// The transition `(from, to)` that cannot be made, or `None` for a number or a
    /// table fault that concerns no single transition.
    pub transition: Option<(State, State)>,
    /// Why.
    pub reason: ConfigReason,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some((from, to)) = self.transition {
            write!(f, "{from} -> {to}: ")?;
        }
        match self.reason {
            ConfigReason::BadNumber { field } => {
                write!(f, "{field} is not a finite number in its allowed range")
            }
            ConfigReason::BeyondReach {
                needed_un,
                available_un,
            } => write!(
                f,
                "needs {needed_un} uN but the actuator reaches only {available_un} uN"
            ),
            ConfigReason::WindowTooNarrow {
                width_un,
                needed_un,
            } => write!(
                f,
                "force window is {width_un} uN wide, narrower than resolution + 2 * margin = {needed_un} uN"
            ),
            ConfigReason::BadTable => f.write_str("the device table is inconsistent"),
            ConfigReason::RobustWindowEmpty {
                force_min_un,
                force_max_un,
            } => write!(
                f,
                "the robust window is empty ({force_min_un} .. {force_max_un} uN): no single constant force switches every device of the table's population open-loop"
            ),
        }
    }
}

impl core::error::Error for ConfigError {}

/// Why a command was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum CommandError {
    /// A switch is running.
    Busy,
    /// Open loop after a fault: the state is unknown; call [`Controller::reset`].
    UnknownState,
}

impl fmt::Display for CommandError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            CommandError::Busy => "a switch is running",
            CommandError::UnknownState => "the state is unknown after a fault",
        })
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
    /// A try drove for `timeout_us` without passing the point of no return.
    NoProgress {
        /// Leg start.
        from: State,
        /// Leg target.
        to: State,
    },
    /// A try settled in the wrong state.
    WrongState {
        /// The leg's target.
        expected: State,
        /// Where the shuttle settled.
        found: State,
    },
    /// A try settled in the right basin but not near its stable point.
    NotAtStablePoint {
        /// The state.
        state: State,
        /// The settled position, um.
        x_um: f32,
    },
    /// `max_tries` tries of a leg failed.
    TriesExhausted {
        /// The leg's target.
        target: State,
        /// Where the shuttle was after the last try.
        found: State,
        /// Tries made.
        tries: u8,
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
                write!(
                    f,
                    "{from} -> {to}: no point of no return within the timeout"
                )
            }
            Fault::WrongState { expected, found } => {
                write!(f, "settled {found}, expected {expected}")
            }
            Fault::NotAtStablePoint { state, x_um } => {
                write!(f, "settled at {x_um} um, off the {state} stable point")
            }
            Fault::TriesExhausted {
                target,
                found,
                tries,
            } => write!(f, "{tries} tries to reach {target} failed; at {found}"),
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
        /// Start state.
        from: State,
        /// Leg target.
        to: State,
        /// Force applied, uN.
        force_un: f32,
        /// Time, us.
        at_us: u64,
    },
    /// Closed loop: the shuttle passed the point of no return.
    PointOfNoReturn {
        /// Position, um.
        x_um: f32,
        /// Time, us.
        at_us: u64,
    },
    /// The drive force was released.
    Released {
        /// Position (closed loop), um.
        x_um: Option<f32>,
        /// Time, us.
        at_us: u64,
    },
    /// Closed loop: the shuttle settled.
    Settled {
        /// Position, um.
        x_um: f32,
        /// Time, us.
        at_us: u64,
    },
    /// Closed loop: the state was measured.
    Verified {
        /// The state reached.
        state: State,
        /// Position, um.
        x_um: f32,
        /// Time, us.
        at_us: u64,
    },
    /// Open loop: the leg ended; its state is assumed, not measured.
    Unverified {
        /// The state assumed.
        state: State,
        /// Time, us.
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
        /// Time, us.
        at_us: u64,
    },
    /// The switch ended in a fault.
    Fault {
        /// The fault.
        fault: Fault,
        /// Time, us.
        at_us: u64,
    },
}

/// One position reading.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Reading {
    /// Shuttle position, um.
    pub x_um: f32,
    /// When it was taken, us (the caller's clock).
    pub at_us: u64,
}

/// What the caller hands to [`Controller::step`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Inputs {
    /// The newest reading, or `None` (open loop, or no new reading since the last step).
    pub position: Option<Reading>,
}

/// What [`Controller::step`] asks for.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Outputs {
    /// Force to command now, uN; always within the configured limits, 0.0 releases.
    pub force_un: f32,
    /// `Some` exactly once, at the step that ends a switch.
    pub done: Option<Result<State, Fault>>,
    /// The latest time the next step is needed, us (`u64::MAX` when idle); stepping
    /// earlier is always fine.
    pub next_step_at_us: u64,
}

/// Where a switch is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Phase {
    /// Closed loop: waiting for a reading to learn the start state.
    Locating,
    /// Force applied (open loop: held; closed loop: until the point of no return).
    Driving,
    /// Force released (closed loop: braking), waiting for the shuttle to come to rest.
    Settling,
}

/// What the controller is doing.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ControllerState {
    /// At rest in a state (measured in closed loop, assumed in open loop).
    Idle(State),
    /// A switch runs. `from -> to` is the current leg (while locating or settling after
    /// a failed try: the last known state, or the target, and the target).
    Switching {
        /// Leg start.
        from: State,
        /// Leg target.
        to: State,
        /// Phase.
        phase: Phase,
    },
    /// The last switch failed; the state is unknown.
    Fault(Fault),
}

/// The usable forces of one transition: `weak_un` is the edge nearest zero force. A NaN
/// `weak_un` marks a transition the configuration cannot make (no `Option`: 8 bytes a
/// transition instead of 12).
#[derive(Debug, Clone, Copy, PartialEq)]
struct ForceRange {
    weak_un: f32,
    strong_un: f32,
}

/// The range of a transition that cannot be made.
const NO_RANGE: ForceRange = ForceRange {
    weak_un: f32::NAN,
    strong_un: f32::NAN,
};

impl ForceRange {
    fn at(&self, level: f32) -> f32 {
        self.weak_un + level * (self.strong_un - self.weak_un)
    }
}

/// One leg of a switch, with what its steps need worked out when it is planned.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Leg {
    from: State,
    to: State,
    upwards: bool,
    /// The point of no return is the upper unstable zero u+ (else u-).
    pnr_high: bool,
    force_un: f32,
    /// The drive is released beyond this position: the point of no return moved on by
    /// `PASS_FRACTION` of the distance from it to `to`'s stable point.
    release_um: f32,
}

/// A running switch. It lives in the controller (with a `running` flag, not in an
/// `Option`) and is changed in place: no step moves it in or out.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Job {
    target: State,
    /// The state the current try aims at (the leg's target, or `target`).
    aim: State,
    leg: Option<Leg>,
    phase: Phase,
    phase_since_us: u64,
    started_us: u64,
    /// Failed tries towards `aim`.
    failures: u8,
    /// Failed tries of the whole command.
    total: u8,
    /// Where in the usable force range the next leg drives, 0 (weak) ..= 1 (strong).
    level: f32,
    /// The settle dwell: the readings since `dwell_since_us` lay within
    /// `dwell_min_um ..= dwell_max_um`; a NaN `dwell_min_um` means no dwell is open.
    dwell_since_us: u64,
    dwell_min_um: f32,
    dwell_max_um: f32,
    /// Settling after a drive that timed out (no braking): the leg `(from, to)` that made
    /// no progress, the pending reason.
    no_progress: Option<(State, State)>,
    /// The shuttle has been seen past the leg's point of no return: braking may act.
    armed: bool,
    /// After the release the shuttle has turned back once: braking is over for this leg.
    turned: bool,
}

impl Job {
    /// A job towards `target` commanded at `now_us`, locating the shuttle first.
    const fn new(target: State, now_us: u64) -> Job {
        Job {
            target,
            aim: target,
            leg: None,
            phase: Phase::Locating,
            phase_since_us: now_us,
            started_us: now_us,
            failures: 0,
            total: 0,
            level: 0.0,
            dwell_since_us: 0,
            dwell_min_um: f32::NAN,
            dwell_max_um: f32::NAN,
            no_progress: None,
            armed: false,
            turned: false,
        }
    }

    /// Enter `phase` at `now_us` with no settle dwell open.
    fn enter(&mut self, phase: Phase, now_us: u64) {
        self.phase = phase;
        self.phase_since_us = now_us;
        self.dwell_min_um = f32::NAN;
    }
}

/// The largest braking forces, uN (magnitudes): [`BRAKE_FRACTION`] of the threshold that
/// would pull the basin's state away, capped by the actuator less half its resolution.
/// Where no state lies beyond (braking up in up, down in down) only the actuator caps.
#[derive(Debug, Clone, Copy, PartialEq)]
struct BrakeLimits {
    up_in_down_un: f32,
    up_in_center_un: f32,
    down_in_center_un: f32,
    down_in_up_un: f32,
}

/// The outputs of a step that commands nothing and needs no further step.
const IDLE_OUTPUTS: Outputs = Outputs {
    force_un: 0.0,
    done: None,
    next_step_at_us: u64::MAX,
};

/// The switching controller of one device.
///
/// Its size is a budget (1 KiB on the Cortex-M4F image, `controller_state_ram`): most of
/// it is the event log ([`EVENT_CAPACITY`] entries of 24 bytes); everything else is kept
/// without `Option` wrappers where a sentinel does (NaN ranges, a reading count).
#[derive(Debug, Clone)]
pub struct Controller {
    table: &'static DeviceTable,
    cfg: ControllerConfig,
    /// The equilibria it classifies, releases and verifies with: the table's, or a
    /// calibration's ([`Controller::calibrate`]).
    equilibria: Equilibria,
    /// Usable force ranges, in the table's window order (C->U, C->D, U->C, D->C, U->D,
    /// D->U); [`NO_RANGE`] where not needed and not possible.
    ranges: [ForceRange; 6],
    direct: bool,
    /// The plausible readings: the table's range widened by `RANGE_SLACK_FRACTION`.
    plausible_lo_um: f32,
    plausible_hi_um: f32,
    brake: BrakeLimits,
    known: Option<State>,
    fault: Option<Fault>,
    /// The switch in progress; meaningful only while `running`.
    job: Job,
    running: bool,
    /// The newest accepted reading and the one before; `readings` of them (0 ..= 2) are
    /// valid.
    last: Reading,
    prev: Reading,
    readings: u8,
    events: Deque<Event, EVENT_CAPACITY>,
    dropped: u32,
}

/// Index of a transition in the table's window order.
fn window_index(from: State, to: State) -> Option<usize> {
    use State::*;
    match (from, to) {
        (Center, Up) => Some(0),
        (Center, Down) => Some(1),
        (Up, Center) => Some(2),
        (Down, Center) => Some(3),
        (Up, Down) => Some(4),
        (Down, Up) => Some(5),
        _ => None,
    }
}

fn finite_positive(x: f32) -> bool {
    x.is_finite() && x > 0.0
}

fn finite_non_negative(x: f32) -> bool {
    x.is_finite() && x >= 0.0
}

fn bad(field: &'static str) -> ConfigError {
    ConfigError {
        transition: None,
        reason: ConfigReason::BadNumber { field },
    }
}

fn check_config(table: &DeviceTable, cfg: &ControllerConfig) -> Result<(), ConfigError> {
    let l = &cfg.limits;
    if !finite_positive(l.max_up_un) {
        return Err(bad("limits.max_up_un"));
    }
    if !finite_positive(l.max_down_un) {
        return Err(bad("limits.max_down_un"));
    }
    if !finite_non_negative(l.resolution_un) {
        return Err(bad("limits.resolution_un"));
    }
    if !finite_non_negative(cfg.force_margin_un) {
        return Err(bad("force_margin_un"));
    }
    if !finite_non_negative(cfg.brake_gain_un_us_per_um) {
        return Err(bad("brake_gain_un_us_per_um"));
    }
    if cfg.hold_us == 0 {
        return Err(bad("hold_us"));
    }
    if cfg.settle_us == 0 {
        return Err(bad("settle_us"));
    }
    if cfg.timeout_us == 0 {
        return Err(bad("timeout_us"));
    }
    if cfg.max_tries == 0 {
        return Err(bad("max_tries"));
    }
    if cfg.stale_after_us == 0 {
        return Err(bad("stale_after_us"));
    }
    if cfg.period_us == 0 {
        return Err(bad("period_us"));
    }
    let e = &table.equilibria;
    let order = [
        e.down_um,
        e.unstable_low_um,
        e.center_um,
        e.unstable_high_um,
        e.up_um,
    ];
    let mut ordered = order.iter().all(|x| x.is_finite());
    for pair in order.windows(2) {
        if let [a, b] = pair {
            ordered &= a < b;
        }
    }
    let f = &table.force;
    if !ordered || !f.x_min_um.is_finite() || !f.x_max_um().is_finite() {
        return Err(ConfigError {
            transition: None,
            reason: ConfigReason::BadTable,
        });
    }
    let basin = shortest_basin_half_width(table);
    if !finite_positive(cfg.verify_tolerance_um) || cfg.verify_tolerance_um >= basin {
        return Err(bad("verify_tolerance_um"));
    }
    Ok(())
}

/// The usable force range of a window, or why there is none; `robust`: the window is a
/// robust one (an empty one is refused as such).
fn usable_range(
    w: &SwitchWindow,
    cfg: &ControllerConfig,
    robust: bool,
) -> Result<ForceRange, ConfigReason> {
    let l = &cfg.limits;
    let lo = w.force_min_un;
    let hi = w.force_max_un;
    let finite_or_none = |b: Option<f32>| b.is_none_or(|x| x.is_finite());
    if !finite_or_none(lo) || !finite_or_none(hi) {
        return Err(ConfigReason::BadTable);
    }
    if let (true, Some(a), Some(b)) = (robust, lo, hi) {
        if a >= b {
            return Err(ConfigReason::RobustWindowEmpty {
                force_min_un: a,
                force_max_un: b,
            });
        }
    }
    // A stable state is never left at zero force.
    if lo.unwrap_or(f32::NEG_INFINITY) < 0.0 && hi.unwrap_or(f32::INFINITY) > 0.0 {
        return Err(ConfigReason::BadTable);
    }
    let keep = cfg.force_margin_un + 0.5 * l.resolution_un;
    if let (Some(a), Some(b)) = (lo, hi) {
        let needed = l.resolution_un + 2.0 * cfg.force_margin_un;
        if b - a < needed {
            return Err(ConfigReason::WindowTooNarrow {
                width_un: b - a,
                needed_un: needed,
            });
        }
    }
    let lo_k = lo.map(|a| a + keep);
    let hi_k = hi.map(|b| b - keep);
    let lo_u = math::max(lo_k.unwrap_or(f32::NEG_INFINITY), -l.max_down_un);
    let hi_u = math::min(hi_k.unwrap_or(f32::INFINITY), l.max_up_un);
    if lo_u > hi_u || !lo_u.is_finite() || !hi_u.is_finite() {
        return Err(match (lo_k, hi_k) {
            (Some(a), _) if a > l.max_up_un => ConfigReason::BeyondReach {
                needed_un: a,
                available_un: l.max_up_un,
            },
            (_, Some(b)) if b < -l.max_down_un => ConfigReason::BeyondReach {
                needed_un: b,
                available_un: -l.max_down_un,
            },
            _ => ConfigReason::BadTable,
        });
    }
    Ok(if lo_u >= 0.0 {
        ForceRange {
            weak_un: lo_u,
            strong_un: hi_u,
        }
    } else {
        ForceRange {
            weak_un: hi_u,
            strong_un: lo_u,
        }
    })
}

/// Whether the robust windows list the nominal windows' transitions in the same order
/// (the controller indexes both alike).
fn robust_matches_nominal(table: &DeviceTable) -> bool {
    match &table.robust_windows {
        None => true,
        Some(r) => r
            .iter()
            .zip(table.windows.iter())
            .all(|(a, b)| a.from == b.from && a.to == b.to),
    }
}

/// |force| that pulls `s` out of its basin upwards (or downwards); infinity if none.
fn leave_threshold(table: &DeviceTable, s: State, upwards: bool) -> f32 {
    let next = match (s, upwards) {
        (State::Down, true) => Some(State::Center),
        (State::Center, true) => Some(State::Up),
        (State::Center, false) => Some(State::Down),
        (State::Up, false) => Some(State::Center),
        _ => None,
    };
    let w = next.and_then(|n| table.window(s, n));
    let t = match (w, upwards) {
        (Some(w), true) => w.force_min_un,
        (Some(w), false) => w.force_max_un,
        (None, _) => None,
    };
    match t {
        Some(t) if t.is_finite() => math::abs(t),
        _ => f32::INFINITY,
    }
}

fn brake_limits(table: &DeviceTable, l: &ActuatorLimits) -> BrakeLimits {
    let half_res = 0.5 * l.resolution_un;
    let up = |s| {
        math::min(
            l.max_up_un - half_res,
            BRAKE_FRACTION * leave_threshold(table, s, true),
        )
    };
    let down = |s| {
        math::min(
            l.max_down_un - half_res,
            BRAKE_FRACTION * leave_threshold(table, s, false),
        )
    };
    BrakeLimits {
        up_in_down_un: up(State::Down),
        up_in_center_un: up(State::Center),
        down_in_center_un: down(State::Center),
        down_in_up_un: down(State::Up),
    }
}

/// `x as f32`, out of line: the branch that needs it is never hot.
#[cold]
#[inline(never)]
fn wide_to_f32(x: u64) -> f32 {
    x as f32
}

/// The smaller of two numbers neither of which is NaN (cheaper than [`math::min`]).
#[inline(always)]
fn min_num(a: f32, b: f32) -> f32 {
    if b < a {
        b
    } else {
        a
    }
}

/// The larger of two numbers neither of which is NaN.
#[inline(always)]
fn max_num(a: f32, b: f32) -> f32 {
    if b > a {
        b
    } else {
        a
    }
}

impl Controller {
    /// A controller for `table`, at rest in `initial` (closed loop: the first reading of
    /// every switch tells where the shuttle really is).
    ///
    /// Refuses, naming the transition, a configuration in which a switch it needs is
    /// impossible: the four switches to and from center always, up <-> down directly with
    /// [`Route::Direct`]. Refuses bad numbers (NaN, infinite, negative, zero times).
    pub fn new(
        table: &'static DeviceTable,
        cfg: ControllerConfig,
        initial: State,
    ) -> Result<Controller, ConfigError> {
        check_config(table, &cfg)?;
        let mut ranges = [NO_RANGE; 6];
        // Open loop switches with the robust windows when the table has them; closed
        // loop drives by the nominal curve and measures where the shuttle went.
        let robust = cfg.mode == Mode::OpenLoop && table.robust_windows.is_some();
        let windows = match cfg.mode {
            Mode::OpenLoop => table.open_loop_windows(),
            Mode::ClosedLoop => &table.windows,
        };
        if robust && !robust_matches_nominal(table) {
            return Err(ConfigError {
                transition: None,
                reason: ConfigReason::BadTable,
            });
        }
        for (slot, w) in ranges.iter_mut().zip(windows.iter()) {
            let needed = match (w.from, w.to) {
                (State::Up, State::Down) | (State::Down, State::Up) => cfg.route == Route::Direct,
                _ => true,
            };
            match usable_range(w, &cfg, robust) {
                Ok(r) => *slot = r,
                Err(reason) if needed => {
                    return Err(ConfigError {
                        transition: Some((w.from, w.to)),
                        reason,
                    })
                }
                Err(_) => {}
            }
        }
        // Every needed transition must be present in the table.
        let required: &[(State, State)] = if cfg.route == Route::Direct {
            &[
                (State::Center, State::Up),
                (State::Center, State::Down),
                (State::Up, State::Center),
                (State::Down, State::Center),
                (State::Up, State::Down),
                (State::Down, State::Up),
            ]
        } else {
            &[
                (State::Center, State::Up),
                (State::Center, State::Down),
                (State::Up, State::Center),
                (State::Down, State::Center),
            ]
        };
        for &(from, to) in required {
            let present = table.window(from, to).is_some()
                && window_index(from, to)
                    .and_then(|i| ranges.get(i))
                    .is_some_and(|r| !r.weak_un.is_nan());
            if !present {
                return Err(ConfigError {
                    transition: Some((from, to)),
                    reason: ConfigReason::BadTable,
                });
            }
        }
        let direct = cfg.route == Route::Direct;
        let lo = table.force.x_min_um;
        let hi = table.force.x_max_um();
        let slack = RANGE_SLACK_FRACTION * (hi - lo);
        let brake = brake_limits(table, &cfg.limits);
        Ok(Controller {
            table,
            cfg,
            equilibria: table.equilibria,
            ranges,
            direct,
            plausible_lo_um: lo - slack,
            plausible_hi_um: hi + slack,
            brake,
            known: Some(initial),
            fault: None,
            job: Job::new(initial, 0),
            running: false,
            last: Reading {
                x_um: 0.0,
                at_us: 0,
            },
            prev: Reading {
                x_um: 0.0,
                at_us: 0,
            },
            readings: 0,
            events: Deque::new(),
            dropped: 0,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &ControllerConfig {
        &self.cfg
    }

    /// The device's tables.
    pub fn table(&self) -> &'static DeviceTable {
        self.table
    }

    /// The equilibria the controller classifies with, releases at (the unstable points
    /// are the points of no return) and verifies against: the table's until
    /// [`Controller::calibrate`].
    pub fn equilibria(&self) -> &Equilibria {
        &self.equilibria
    }

    /// Classify, release and verify with calibrated equilibria from now on (see
    /// [`crate::calibration`]). Refused while a switch runs, and when the equilibria are
    /// not finite, or two neighbours of D < u- < C < u+ < U lie no more than
    /// `verify_tolerance_um` apart (out of order, or a basin too narrow to verify in).
    /// The force windows stay the table's.
    pub fn calibrate(&mut self, c: &CalibratedEquilibria) -> Result<(), CalibrationError> {
        if self.running {
            return Err(CalibrationError::Busy);
        }
        let e = c.equilibria;
        let order = [
            e.down_um,
            e.unstable_low_um,
            e.center_um,
            e.unstable_high_um,
            e.up_um,
        ];
        let mut ok = order.iter().all(|x| x.is_finite());
        for pair in order.windows(2) {
            if let [a, b] = pair {
                ok &= *b - *a > self.cfg.verify_tolerance_um;
            }
        }
        if !ok {
            return Err(CalibrationError::Unusable);
        }
        self.equilibria = e;
        Ok(())
    }

    /// Back to the table's equilibria.
    pub fn clear_calibration(&mut self) {
        self.equilibria = self.table.equilibria;
    }

    /// Whether up <-> down goes in one push (the resolved [`Route`]).
    pub fn goes_direct(&self) -> bool {
        self.direct
    }

    /// The last known state (`None` after a fault or while it is unknown).
    pub fn known_state(&self) -> Option<State> {
        self.known
    }

    /// The force the first try of `from -> to` applies, uN; `None` for `from == to` or
    /// a transition the configuration cannot make.
    pub fn planned_force_un(&self, from: State, to: State) -> Option<f32> {
        let r = self.range(from, to)?;
        Some(self.clamp(r.at(self.initial_level(from, to))))
    }

    /// The usable forces of `from -> to` as `(weakest, strongest)`, uN: inside the window
    /// by the margin plus half the resolution, within the actuator's reach.
    pub fn force_range_un(&self, from: State, to: State) -> Option<(f32, f32)> {
        self.range(from, to).map(|r| (r.weak_un, r.strong_un))
    }

    /// What the controller is doing.
    pub fn state(&self) -> ControllerState {
        if self.running {
            let job = &self.job;
            let (from, to) = match job.leg {
                Some(l) => (l.from, l.to),
                None => (self.known.unwrap_or(job.target), job.aim),
            };
            return ControllerState::Switching {
                from,
                to,
                phase: job.phase,
            };
        }
        if let Some(f) = self.fault {
            return ControllerState::Fault(f);
        }
        match self.known {
            Some(s) => ControllerState::Idle(s),
            // Unreachable by construction (a fault clears `known`); a defined answer.
            None => ControllerState::Fault(Fault::Command(CommandError::UnknownState)),
        }
    }

    /// The event log, oldest first; pop from the front to consume.
    pub fn events(&mut self) -> &mut Deque<Event, EVENT_CAPACITY> {
        &mut self.events
    }

    /// The oldest logged event, removed from the log.
    pub fn pop_event(&mut self) -> Option<Event> {
        self.events.pop_front()
    }

    /// Events dropped because the log was full (saturating).
    pub fn events_dropped(&self) -> u32 {
        self.dropped
    }

    /// Forget any switch and fault: the shuttle is known to rest in `state`.
    pub fn reset(&mut self, state: State) {
        self.running = false;
        self.fault = None;
        self.known = Some(state);
    }

    /// Start a switch to `target`. Closed loop: also after a fault (the first reading
    /// tells where the shuttle is). Open loop: refused after a fault until [`reset`].
    ///
    /// [`reset`]: Controller::reset
    pub fn command(&mut self, target: State, now_us: u64) -> Result<(), CommandError> {
        if self.running {
            return Err(CommandError::Busy);
        }
        match self.cfg.mode {
            Mode::ClosedLoop => {
                self.fault = None;
                self.job = Job::new(target, now_us);
                self.running = true;
            }
            Mode::OpenLoop => {
                let Some(from) = self.known else {
                    return Err(CommandError::UnknownState);
                };
                self.fault = None;
                self.job = Job::new(target, now_us);
                self.running = true;
                if let Some(leg) = self.plan_leg(from, target) {
                    self.start_leg(leg, now_us);
                } else {
                    // Already there (no leg): the next step reports it.
                    self.job.phase = Phase::Settling;
                }
            }
        }
        Ok(())
    }

    /// End a running switch with `fault` (a driver saw the sensor or actuator fail).
    /// The next force to command is 0.
    pub fn abort(&mut self, fault: Fault, now_us: u64) {
        if self.running {
            self.fail(fault, now_us);
        }
    }

    /// One control step at `now_us` with the newest reading (if any): the force to
    /// command now and, once, the outcome of the switch.
    pub fn step(&mut self, now_us: u64, inputs: Inputs) -> Outputs {
        if !self.running {
            if let Some(r) = inputs.position {
                if self.check_reading(r, now_us).is_ok() {
                    self.accept(r);
                }
            }
            return IDLE_OUTPUTS;
        }
        // The job is changed in place; `fail` and `finish` end it.
        let out = match self.cfg.mode {
            Mode::OpenLoop => self.step_open(now_us),
            Mode::ClosedLoop => self.step_closed(now_us, inputs),
        };
        Outputs {
            force_un: self.clamp(out.force_un),
            ..out
        }
    }

    // ---- open loop ----

    fn step_open(&mut self, now_us: u64) -> Outputs {
        let elapsed = now_us.saturating_sub(self.job.phase_since_us);
        match self.job.phase {
            Phase::Driving => {
                let force = self.job.leg.map_or(0.0, |l| l.force_un);
                if elapsed >= u64::from(self.cfg.hold_us) {
                    self.log(Event::Released {
                        x_um: None,
                        at_us: now_us,
                    });
                    self.job.phase = Phase::Settling;
                    self.job.phase_since_us = now_us;
                    return self.waiting(now_us.saturating_add(u64::from(self.cfg.settle_us)));
                }
                Outputs {
                    force_un: force,
                    done: None,
                    next_step_at_us: self
                        .job
                        .phase_since_us
                        .saturating_add(u64::from(self.cfg.hold_us)),
                }
            }
            Phase::Settling | Phase::Locating => {
                if elapsed < u64::from(self.cfg.settle_us) && self.job.leg.is_some() {
                    return self.waiting(
                        self.job
                            .phase_since_us
                            .saturating_add(u64::from(self.cfg.settle_us)),
                    );
                }
                let reached = self.job.leg.map_or(self.job.target, |l| l.to);
                self.log(Event::Unverified {
                    state: reached,
                    at_us: now_us,
                });
                self.known = Some(reached);
                match self.plan_leg(reached, self.job.target) {
                    Some(leg) => {
                        self.start_leg(leg, now_us);
                        Outputs {
                            force_un: leg.force_un,
                            done: None,
                            next_step_at_us: now_us.saturating_add(u64::from(self.cfg.hold_us)),
                        }
                    }
                    None => self.finish(reached),
                }
            }
        }
    }

    // ---- closed loop ----

    fn step_closed(&mut self, now_us: u64, inputs: Inputs) -> Outputs {
        if let Some(r) = inputs.position {
            if let Err(f) = self.check_reading(r, now_us) {
                return self.fail(f, now_us);
            }
            self.accept(r);
        }
        let reading = self.last;
        let fresh = self.readings > 0
            && (reading.at_us >= self.job.started_us || self.age_ok(reading.at_us, now_us));
        let since = if fresh {
            reading.at_us
        } else {
            self.job.started_us
        };
        if now_us.saturating_sub(since) > u64::from(self.cfg.stale_after_us) {
            return self.fail(Fault::SensorStale, now_us);
        }
        let next = now_us.saturating_add(u64::from(self.cfg.period_us));
        if !fresh {
            // No reading yet since the command: wait (released).
            return self.waiting(next);
        }
        let x = reading.x_um;
        match self.job.phase {
            Phase::Locating => {
                let found = self.classify(x);
                self.known = Some(found);
                let near = self.near_stable(found, x);
                if found == self.job.target && near {
                    self.log(Event::Verified {
                        state: found,
                        x_um: x,
                        at_us: now_us,
                    });
                    return self.finish(found);
                }
                if near {
                    if let Some(leg) = self.plan_leg(found, self.job.target) {
                        self.start_leg(leg, now_us);
                        return self.driving(self.ramped(leg.force_un, 0), next);
                    }
                }
                // Moving or off its stable point: let it settle first.
                self.job.enter(Phase::Settling, now_us);
                self.job.aim = found;
                self.waiting(next)
            }
            Phase::Driving => {
                let Some(leg) = self.job.leg else {
                    self.job.phase = Phase::Settling;
                    self.job.phase_since_us = now_us;
                    return self.waiting(next);
                };
                // Released when past the point of no return, or when it will be past it
                // before the next step (at 2 us a snapping shuttle moves several um).
                let ahead = x + self.velocity().unwrap_or(0.0) * self.cfg.period_us as f32;
                let passed = if leg.upwards {
                    x > leg.release_um || ahead > leg.release_um
                } else {
                    x < leg.release_um || ahead < leg.release_um
                };
                if passed {
                    self.log(Event::PointOfNoReturn {
                        x_um: x,
                        at_us: now_us,
                    });
                    self.log(Event::Released {
                        x_um: Some(x),
                        at_us: now_us,
                    });
                    let armed = self.past_pnr(&leg, x);
                    let job = &mut self.job;
                    job.enter(Phase::Settling, now_us);
                    job.no_progress = None;
                    job.armed = armed;
                    let brake = match (armed, self.velocity()) {
                        (true, Some(v)) => self.brake_force(self.job.aim, v),
                        _ => 0.0,
                    };
                    return self.driving(brake, next);
                }
                if now_us.saturating_sub(self.job.phase_since_us) >= u64::from(self.cfg.timeout_us)
                {
                    self.log(Event::Released {
                        x_um: Some(x),
                        at_us: now_us,
                    });
                    self.job.enter(Phase::Settling, now_us);
                    self.job.no_progress = Some((leg.from, leg.to));
                    return self.waiting(next);
                }
                let driven_us = now_us.saturating_sub(self.job.phase_since_us);
                self.driving(self.ramped(leg.force_un, driven_us), next)
            }
            Phase::Settling => {
                let dwell_us = u64::from(math::max_u32(self.cfg.settle_us / DWELL_DIVISOR, 1));
                let tol = self.cfg.verify_tolerance_um;
                let job = &mut self.job;
                // `x` is never NaN here, so a NaN minimum means no dwell is open.
                let min_um = min_num(job.dwell_min_um, x);
                let max_um = max_num(job.dwell_max_um, x);
                if job.dwell_min_um.is_nan() || max_um - min_um > tol {
                    job.dwell_since_us = reading.at_us;
                    job.dwell_min_um = x;
                    job.dwell_max_um = x;
                } else {
                    job.dwell_min_um = min_um;
                    job.dwell_max_um = max_um;
                }
                let still = reading.at_us.saturating_sub(job.dwell_since_us) >= dwell_us;
                let timed_out =
                    now_us.saturating_sub(job.phase_since_us) >= u64::from(self.cfg.settle_us);
                if !(still || timed_out) {
                    let Some(leg) = self.job.leg else {
                        return self.waiting(next);
                    };
                    let armed = self.job.armed || self.past_pnr(&leg, x);
                    self.job.armed = armed;
                    // Brake only on the first swing after the release: once the shuttle
                    // turns back, a brake sampled every period lags the fast swing in
                    // the well and would pump energy in instead of taking it out.
                    let v = if armed && !self.job.turned {
                        self.velocity()
                    } else {
                        None
                    };
                    if let Some(v) = v {
                        if (leg.upwards && v < 0.0) || (!leg.upwards && v > 0.0) {
                            self.job.turned = true;
                        }
                    }
                    let f = match v {
                        Some(v) if self.job.no_progress.is_none() && !self.job.turned => {
                            self.brake_force(self.job.aim, v)
                        }
                        _ => 0.0,
                    };
                    return self.driving(f, next);
                }
                self.log(Event::Settled {
                    x_um: x,
                    at_us: now_us,
                });
                self.judge(x, now_us)
            }
        }
    }

    /// The shuttle has settled at `x`: verified, next leg, retry or fault.
    fn judge(&mut self, x: f32, now_us: u64) -> Outputs {
        let next = now_us.saturating_add(u64::from(self.cfg.period_us));
        let found = self.classify(x);
        self.known = Some(found);
        let near = self.near_stable(found, x);
        if near && (found == self.job.target || found == self.job.aim) {
            self.log(Event::Verified {
                state: found,
                x_um: x,
                at_us: now_us,
            });
            if found == self.job.target {
                return self.finish(found);
            }
            self.job.failures = 0;
            return match self.plan_leg(found, self.job.target) {
                Some(leg) => {
                    self.start_leg(leg, now_us);
                    self.driving(self.ramped(leg.force_un, 0), next)
                }
                None => self.finish(found),
            };
        }
        let aim = self.job.aim;
        let reason = match self.job.no_progress {
            Some((from, to)) => Fault::NoProgress { from, to },
            None if found != aim => Fault::WrongState {
                expected: aim,
                found,
            },
            None => Fault::NotAtStablePoint {
                state: found,
                x_um: x,
            },
        };
        let job = &mut self.job;
        job.failures = job.failures.saturating_add(1);
        job.total = job.total.saturating_add(1);
        let total_limit = self.cfg.max_tries.saturating_mul(TOTAL_TRIES_FACTOR);
        if job.failures >= self.cfg.max_tries || job.total >= total_limit {
            let tries = job.failures;
            return self.fail(
                Fault::TriesExhausted {
                    target: aim,
                    found,
                    tries,
                },
                now_us,
            );
        }
        // Step the force: weaker after overshooting the aim, stronger otherwise.
        let step = 1.0 / f32::from(math::max_u8(self.cfg.max_tries, 1));
        if let Some(leg) = self.job.leg {
            let overshot = match reason {
                Fault::WrongState { found, .. } => {
                    let xf = self.equilibria.position_um(found);
                    let xt = self.equilibria.position_um(leg.to);
                    if leg.upwards {
                        xf > xt
                    } else {
                        xf < xt
                    }
                }
                _ => false,
            };
            let job = &mut self.job;
            job.level = if overshot {
                math::max(job.level - step, 0.0)
            } else {
                math::min(job.level + step, 1.0)
            };
        }
        self.job.no_progress = None;
        let leg = if near {
            self.plan_leg(found, self.job.target)
        } else {
            None
        };
        self.log(Event::Retry {
            try_no: self.job.failures.saturating_add(1),
            force_un: leg.map_or(0.0, |l| l.force_un),
            after: reason,
            at_us: now_us,
        });
        match leg {
            Some(leg) => {
                self.start_leg(leg, now_us);
                self.driving(self.ramped(leg.force_un, 0), next)
            }
            None => {
                // Off a stable point: settle again before driving.
                self.job.leg = None;
                self.job.enter(Phase::Settling, now_us);
                self.waiting(next)
            }
        }
    }

    // ---- helpers ----

    fn range(&self, from: State, to: State) -> Option<ForceRange> {
        let r = *self.ranges.get(window_index(from, to)?)?;
        if r.weak_un.is_nan() {
            None
        } else {
            Some(r)
        }
    }

    fn initial_level(&self, from: State, to: State) -> f32 {
        if self.cfg.mode == Mode::ClosedLoop {
            // The weakest force first: the least energy at the release; no progress
            // steps it up.
            return 0.0;
        }
        let w = match window_index(from, to) {
            Some(i) => self.table.open_loop_windows().get(i),
            None => None,
        };
        match w {
            Some(w) if w.force_min_un.is_some() && w.force_max_un.is_some() => 0.5,
            _ => 0.0,
        }
    }

    /// The next leg from `from` towards `target`, at the job's force level (reset when
    /// the aim changes).
    fn plan_leg(&mut self, from: State, target: State) -> Option<Leg> {
        if from == target {
            return None;
        }
        let to = match (from, target) {
            (State::Up, State::Down) | (State::Down, State::Up) if !self.direct => State::Center,
            _ => target,
        };
        let r = self.range(from, to)?;
        if self.job.aim != to || self.job.leg.is_none() && self.job.failures == 0 {
            if self.job.aim != to {
                self.job.failures = 0;
            }
            self.job.aim = to;
            self.job.level = self.initial_level(from, to);
        }
        let e = &self.equilibria;
        let upwards = e.position_um(to) > e.position_um(from);
        let pnr_high = matches!((upwards, to), (true, State::Up) | (false, State::Center));
        let pnr_um = if pnr_high {
            e.unstable_high_um
        } else {
            e.unstable_low_um
        };
        let pass = PASS_FRACTION * math::abs(e.position_um(to) - pnr_um);
        Some(Leg {
            from,
            to,
            upwards,
            pnr_high,
            force_un: self.clamp(r.at(self.job.level)),
            release_um: if upwards {
                pnr_um + pass
            } else {
                pnr_um - pass
            },
        })
    }

    fn start_leg(&mut self, leg: Leg, now_us: u64) {
        let job = &mut self.job;
        job.leg = Some(leg);
        job.aim = leg.to;
        job.enter(Phase::Driving, now_us);
        job.no_progress = None;
        job.armed = false;
        job.turned = false;
        self.log(Event::SwitchStarted {
            from: leg.from,
            to: leg.to,
            force_un: leg.force_un,
            at_us: now_us,
        });
    }

    /// Closed loop: the drive force `driven_us` into a leg, ramped linearly up to
    /// `force_un` over `ramp_us` so that the shuttle follows its curve up to the
    /// threshold instead of being flung at the point of no return by a step.
    fn ramped(&self, force_un: f32, driven_us: u64) -> f32 {
        let ramp = self.cfg.ramp_us;
        if self.cfg.mode != Mode::ClosedLoop || ramp == 0 || driven_us >= u64::from(ramp) {
            return force_un;
        }
        // driven_us < ramp_us <= u32::MAX here.
        let t = driven_us as u32 as f32 + self.cfg.period_us as f32;
        force_un * math::min(1.0, t / ramp as f32)
    }

    /// Whether `x` lies beyond the leg's point of no return.
    fn past_pnr(&self, leg: &Leg, x: f32) -> bool {
        let e = &self.equilibria;
        let pnr_um = if leg.pnr_high {
            e.unstable_high_um
        } else {
            e.unstable_low_um
        };
        if leg.upwards {
            x > pnr_um
        } else {
            x < pnr_um
        }
    }

    /// The shuttle's speed from the last two readings, um/us.
    fn velocity(&self) -> Option<f32> {
        if self.readings < 2 {
            return None;
        }
        let dt = self.last.at_us.saturating_sub(self.prev.at_us);
        if dt == 0 {
            return None;
        }
        // The same rounding as `dt as f32`, without the software u64 conversion (tens of
        // instructions on a 32-bit MCU) for the gaps that fit in 32 bits.
        let dt_us = if dt <= u64::from(u32::MAX) {
            dt as u32 as f32
        } else {
            wide_to_f32(dt)
        };
        Some((self.last.x_um - self.prev.x_um) / dt_us)
    }

    /// Closed loop braking once past the point of no return (see the module docs); 0
    /// when not needed. Acts in whichever basin the shuttle is in, capped by what would
    /// pull that basin's state away, and not within the tolerance of `aim`'s point. `v` is
    /// the shuttle's velocity from the last two readings, um/us (the caller has it).
    fn brake_force(&self, aim: State, v: f32) -> f32 {
        if self.cfg.brake_gain_un_us_per_um <= 0.0 {
            return 0.0;
        }
        let x = self.last.x_um;
        let tol = self.cfg.verify_tolerance_um;
        let v_min = tol / (4.0 * self.cfg.period_us as f32);
        let d = x - self.equilibria.position_um(aim);
        if math::abs(d) <= tol || math::abs(v) <= v_min {
            return 0.0;
        }
        let here = self.classify(x);
        let l = &self.cfg.limits;
        let b = &self.brake;
        // Oppose the velocity: the brake only ever takes energy out. `want` and the caps
        // are finite (a finite gain, a finite speed, limits checked by `new`).
        let want = self.cfg.brake_gain_un_us_per_um * math::abs(v);
        if v > 0.0 {
            let cap = match here {
                State::Center => b.down_in_center_un,
                State::Up => b.down_in_up_un,
                State::Down => l.max_down_un - 0.5 * l.resolution_un,
            };
            -min_num(want, cap)
        } else {
            let cap = match here {
                State::Center => b.up_in_center_un,
                State::Down => b.up_in_down_un,
                State::Up => l.max_up_un - 0.5 * l.resolution_un,
            };
            min_num(want, cap)
        }
    }

    fn classify(&self, x: f32) -> State {
        // `x` is finite here (checked on entry); the fallback keeps this total.
        self.equilibria.classify(x).unwrap_or(State::Center)
    }

    fn near_stable(&self, s: State, x: f32) -> bool {
        math::abs(x - self.equilibria.position_um(s)) <= self.cfg.verify_tolerance_um
    }

    fn check_reading(&self, r: Reading, now_us: u64) -> Result<(), Fault> {
        if r.x_um.is_nan() {
            return Err(Fault::SensorNotFinite);
        }
        if !(r.x_um >= self.plausible_lo_um && r.x_um <= self.plausible_hi_um) {
            return Err(Fault::SensorOutOfRange);
        }
        if r.at_us > now_us {
            return Err(Fault::SensorFromFuture);
        }
        if !self.age_ok(r.at_us, now_us) {
            return Err(Fault::SensorStale);
        }
        Ok(())
    }

    fn age_ok(&self, at_us: u64, now_us: u64) -> bool {
        now_us.saturating_sub(at_us) <= u64::from(self.cfg.stale_after_us)
    }

    fn accept(&mut self, r: Reading) {
        if self.readings > 0 && r.at_us <= self.last.at_us {
            if r.at_us == self.last.at_us {
                self.last = r;
            }
        } else {
            self.prev = self.last;
            self.last = r;
            self.readings = if self.readings == 0 { 1 } else { 2 };
        }
    }

    fn clamp(&self, f: f32) -> f32 {
        if f.is_nan() {
            return 0.0;
        }
        min_num(
            max_num(f, -self.cfg.limits.max_down_un),
            self.cfg.limits.max_up_un,
        )
    }

    fn log(&mut self, e: Event) {
        if self.events.is_full() {
            self.events.pop_front();
            self.dropped = self.dropped.saturating_add(1);
        }
        // Cannot fail: there is room now.
        let _ = self.events.push_back(e);
    }

    fn fail(&mut self, fault: Fault, now_us: u64) -> Outputs {
        self.log(Event::Fault {
            fault,
            at_us: now_us,
        });
        self.fault = Some(fault);
        self.known = None;
        self.running = false;
        Outputs {
            force_un: 0.0,
            done: Some(Err(fault)),
            next_step_at_us: u64::MAX,
        }
    }

    fn finish(&mut self, s: State) -> Outputs {
        self.known = Some(s);
        self.running = false;
        Outputs {
            force_un: 0.0,
            done: Some(Ok(s)),
            next_step_at_us: u64::MAX,
        }
    }

    fn waiting(&self, next: u64) -> Outputs {
        Outputs {
            force_un: 0.0,
            done: None,
            next_step_at_us: next,
        }
    }

    fn driving(&self, force_un: f32, next: u64) -> Outputs {
        Outputs {
            force_un,
            done: None,
            next_step_at_us: next,
        }
    }
}
