//! The switching state machine: which force to apply, for how long, and whether the
//! switch worked (docs/switching.md).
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
//! # The interrupt step and the service
//!
//! The work of a sample and the work of a leg are apart. [`Controller::isr_step`] (the
//! control interrupt, every period) takes the reading and checks it, follows the ramp,
//! compares with the release point, brakes and counts the dwell, from what the leg's
//! plan worked out: it neither loops nor plans, and leaves what the log must say as
//! notes and what needs more (locating the shuttle, judging a rest, assuming an
//! open-loop leg done) as a request, holding the force released until it is taken.
//! [`Controller::service`] (the main loop, when [`Controller::needs_service`]) logs the
//! notes and takes the request: it locates, judges, learns and plans the next leg.
//! [`Controller::step`] is the two in one call. A late service pauses a switch
//! (released, readings still checked, a waiting rest judged only while it lasts); it
//! never makes the interrupt claim a state (docs/firmware.md).
//!
//! # The state machine in the types
//!
//! What the controller does is one `Activity` (private), each with the data that only it
//! has: at rest in a state, faulted, or running a `Job` in one of its phases. Open loop
//! ([`open_loop`]): *holding* a force, then *waiting* out the settle time, then the
//! service's *arrival*. Closed loop ([`closed_loop`]): *locating* the shuttle (a first
//! reading waits for the service to *locate* it), a planned leg *starting*, *driving* a
//! leg to its release point, *settling* (braking on the first swing, waiting for the
//! shuttle to be still), and the rest waiting to be *judged*, which starts the next leg,
//! retries or ends the switch. No value stands for "not valid now": the motion estimated
//! from the readings is a struct whose velocity exists once two readings do, a dwell
//! exists once a reading opened it. What the closed loop learns on the way is kept
//! across switches ([`learning`]).
//!
//! # Modes
//!
//! - [`Mode::OpenLoop`] (no sensor): each leg applies one force inside the transition's
//!   window, kept [`ControllerConfig::force_margin_un`] plus half the actuator's
//!   resolution away from each edge (the middle of a bounded window; for an unbounded
//!   one the threshold plus margin plus half the resolution, capped by the actuator),
//!   for `hold_us`; then it releases and waits `settle_us`. When the table carries
//!   robust windows ([`DeviceTable::robust_windows`]) open loop uses those instead of the
//!   nominal device's, and refuses a transition whose robust window is empty
//!   ([`ConfigReason::RobustWindowEmpty`]). The state reached is *assumed*: the log
//!   records [`Event::Unverified`]. In an underdamped device (Q ~ 10) a held step of
//!   force can overshoot a narrow window (up -> center) into the far state; only a sensor
//!   tells. When the table's dynamics say so ([`DeviceTable::open_loop_verdict`], the
//!   generator's analysis), [`Controller::command`] refuses a command whose route needs
//!   such a leg ([`CommandError::OpenLoopCannot`]) instead of starting it and assuming it
//!   done; a table without dynamics has no verdict, and open loop then tries every
//!   switch, unverified.
//! - [`Mode::ClosedLoop`] (position sensor): see [`closed_loop`]. In short: locate the
//!   shuttle from its readings; drive each leg with the weakest usable force of its
//!   window, ramped, until the shuttle reaches the leg's release point; release; brake
//!   on the first swing; and judge the switch by where the shuttle comes to **rest** (its
//!   readings still, in the target's basin as the device's own ordering of states tells),
//!   not by its distance to the table's stable point. The device's real stable points and
//!   release points are learned from the switches it makes ([`learning`]). No fault
//!   sticks: every command, also after a fault or a [`Controller::reset`], starts from
//!   where the readings say the shuttle is.
//!
//! # Up <-> down
//!
//! [`Route::Direct`] pushes once beyond both thresholds; [`Route::ThroughCenter`] makes
//! two switches. [`Route::Auto`] always goes through center, in both modes. The direct
//! push must exceed the center-leaving threshold (35 uN for the paper's device) all the
//! way from up to past u-: it does about 1 nJ of work against a barrier of 0.14 nJ, and
//! an underdamped shuttle (Q ~ 10, a soft outer well) arrives in the far state fast
//! enough to overshoot far beyond its stable point. Through center, each leg releases at
//! its own point of no return, and the settle between the legs takes the energy out. The
//! direct push is there for a stiffer or better damped design, by explicit choice.
//!
//! # Event log
//!
//! Events go into a fixed-capacity log of [`EVENT_CAPACITY`] entries; when it is full
//! the oldest entry is dropped and counted ([`Controller::events_dropped`]).
//!
//! # Code size
//!
//! The service's functions that the optimizer would copy into each of their callers (or
//! into a caller's loop) are kept out of line (`#[inline(never)]`): the service runs once
//! a leg, so a call costs it a few instructions where a copy costs flash. Each was
//! measured alone with the firmware's footprint image (docs/firmware.md); those that
//! grew it are left to the optimizer (`Controller::new` and the configuration's checks,
//! which fold against a table it can see).

pub mod closed_loop;
mod config;
mod events;
mod interrupt;
pub mod learning;
pub mod open_loop;

use heapless::Deque;

use crate::calibration::{CalibratedEquilibria, CalibrationError};
use crate::math;
use crate::table::{DeviceTable, Equilibria, State};

pub use config::{
    ActuatorLimits, ConfigError, ConfigReason, ControllerConfig, Mode, Route, DEFAULT_PERIOD_US,
};
pub use events::{CalibrateError, CommandError, Event, Fault, EVENT_CAPACITY};
pub use learning::{
    Learned, MAX_LOOK_AHEAD_HALVINGS, PASS_FRACTION, RELEASE_LIMIT_FRACTION, RELEASE_STEP_FRACTION,
    REST_BAND_FRACTION,
};

use config::ForceRange;
use events::EventLog;

/// Braking stays below this fraction of the threshold that would pull the target away.
const BRAKE_FRACTION: f32 = 0.8;
/// With a known mass, the braking gain is at most this fraction of mass / period: the
/// sampled brake then at most halves the speed in one period.
pub(super) const BRAKE_GAIN_PER_MASS_PERIOD: f32 = 0.5;
/// The plausible range of readings is the table's range widened by this fraction of
/// its span on each side.
const RANGE_SLACK_FRACTION: f32 = 0.25;
/// The settle dwell is `settle_us / DWELL_DIVISOR`.
const DWELL_DIVISOR: u32 = 5;
/// Tries of one command, over all its legs and counting releases moved after a fall
/// back, are limited to this many times `max_tries` (a guard against a plant that keeps
/// changing its mind).
const TOTAL_TRIES_FACTOR: u8 = 3;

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

/// Where a switch is (as [`Controller::state`] reports it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Phase {
    /// Closed loop: waiting for a reading to learn the start state.
    Locating,
    /// Force applied (open loop: held; closed loop: until the release point).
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
    /// A switch runs. `from -> to` is the current leg (while locating or settling without
    /// a leg: the last known state, or the target, and the target).
    Switching {
        /// The state the leg starts from.
        from: State,
        /// The state the leg drives towards.
        to: State,
        /// Whether the controller is locating the shuttle, driving or settling.
        phase: Phase,
    },
    /// The last switch failed; the state is unknown.
    Fault(Fault),
}

/// One leg of a switch, with what its samples need worked out when it is planned (in
/// [`Controller::service`]: the interrupt step only reads it).
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)] // A fixed, word-aligned layout: a leg moves between phases by word copies.
struct Leg {
    force_un: f32,
    /// The drive is released beyond this position (the learned release point).
    release_um: f32,
    /// How far ahead of the reading the release looks, us: the period, halved for each
    /// early release of this leg that fell back.
    horizon_us: f32,
    /// The drive force rises over this time, us (`ramp_us`, longer after a try that
    /// brought too much energy at the weakest force); 0: a step.
    ramp_us: u32,
    from: State,
    to: State,
    /// `to` lies above `from`.
    upwards: bool,
}

/// The leg a switch is trying and where in its usable force range it drives.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Aim {
    /// The leg's target (the level and the failures are its).
    to: State,
    /// 0 (weak) ..= 1 (strong).
    level: f32,
}

/// A running switch: what holds over all its phases.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Job {
    target: State,
    /// Where the shuttle last rested, as far as this switch knows (`None` until a
    /// closed-loop switch has located it after a fault).
    known: Option<State>,
    /// The leg being tried (`None` until the first leg is planned).
    aim: Option<Aim>,
    /// Failed tries towards the aim.
    failures: u8,
    /// Tries of the whole command that did not end it (failures and moved releases).
    total: u8,
    /// An early release (made because the shuttle would pass the release point within
    /// the coming period at its speed) of this leg fell back this many times in this
    /// command: up to [`closed_loop::MAX_EARLY_FALL_BACKS`] are no failed tries, and each
    /// halves how far ahead the leg's later tries in this command look (not kept across
    /// commands: see `plan_leg`).
    early_fell_back: u8,
    /// The ramp is `ramp_us` times 2 to this power: each try that brought too much
    /// energy at the weakest force doubles it (at most 8 times the configured ramp).
    slower: u8,
    /// The failed try that the next leg retries: logged when that leg starts.
    retry: Option<Fault>,
    started_us: u64,
}

impl Job {
    /// The state the current leg aims at (the target before a leg is planned).
    fn aim_state(&self) -> State {
        self.aim.map_or(self.target, |a| a.to)
    }
}

/// Extremes of readings, um.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
struct Spread {
    min_um: f32,
    max_um: f32,
}

impl Spread {
    const fn at(x: f32) -> Spread {
        Spread {
            min_um: x,
            max_um: x,
        }
    }

    fn middle(&self) -> f32 {
        0.5 * (self.min_um + self.max_um)
    }
}

/// Readings that stayed within a spread since `since_us`: the test of "still". `late`
/// holds the extremes of the dwell's second half (`None` before it): the rest position
/// is their middle, where the ringing has decayed most.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
struct Dwell {
    since_us: u64,
    all: Spread,
    late: Option<Spread>,
}

impl Dwell {
    /// Where the shuttle rests: the middle of the second half's readings (of all of
    /// them when the second half has none).
    fn rest_um(&self) -> f32 {
        match self.late {
            Some(l) => l.middle(),
            None => self.all.middle(),
        }
    }
}

/// What a closed-loop settle follows.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(u8)] // tag, then the variant's fields word-aligned: cheap copies
enum After {
    /// Nothing: the shuttle was found moving or off its stable points when the command
    /// came (or after a failed try that planned no leg); wait for it to rest.
    Locating,
    /// A leg released at its release point (`early`: a little before it, the shuttle
    /// being about to pass it within the period). `reach_um` is the farthest point
    /// along the travel seen since.
    Released {
        leg: Leg,
        early: bool,
        reach_um: f32,
        brake: Brake,
    },
    /// A leg drove for `timeout_us` without reaching its release point.
    TimedOut { leg: Leg },
}

/// The brake of the first swing after a release.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Brake {
    /// Released just before the release point (it would be passed within the period):
    /// the brake waits until the shuttle is past it.
    Pending,
    /// Braking until the shuttle first turns back.
    On,
    /// The first swing is over.
    Off,
}

/// How a settle ended, for [`Controller::service`] to judge.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(u8)] // tag, then the variant's fields word-aligned: cheap copies
enum Rest {
    /// Still: the readings stayed within the tolerance for the dwell; at this position.
    Still { rest_um: f32, dwell: Spread },
    /// Not still within the settle time; the last reading.
    NotStill { x_um: f32 },
}

/// The phases of a closed-loop switch, each with its own data. `Locate` and a settle's
/// `Wait::Judge` are requests: the interrupt step holds the force released until
/// [`Controller::service`] has taken them.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(u8)] // tag, then the variant's fields word-aligned: cheap copies
enum ClosedPhase {
    /// Waiting for the command's first fresh reading.
    Locating,
    /// The command's first fresh reading, at `x_um` (its velocity, when known): the
    /// service decides where the shuttle is.
    Locate {
        x_um: f32,
        v_um_per_us: Option<f32>,
        at_us: u64,
    },
    /// At rest in `job.known`: `leg` (planned by the service) starts at the next step;
    /// `None`: the shuttle rests in the target already, and the next step ends the switch.
    Starting { leg: Option<Leg> },
    /// Driving `leg` since `since_us`.
    Driving { leg: Leg, since_us: u64 },
    /// Force released since `since_us`, after `after`: waiting for the shuttle to be
    /// still, then for the service to judge the rest (`wait`).
    Settling {
        after: After,
        since_us: u64,
        wait: Wait,
    },
}

/// What a settle waits for. One field of the settle, so that the step that ends the
/// dwell changes it alone (what the settle follows stays in place).
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(u8)] // tag, then the variant's fields word-aligned: cheap copies
enum Wait {
    /// The shuttle to be still (`extended`: the wait was given a second `settle_us`, the
    /// shuttle still ringing in the basin it should rest in). `dwell`: `None` until the
    /// first reading.
    Dwelling {
        dwell: Option<Dwell>,
        extended: bool,
    },
    /// The settle ended (`rest`) at `at_us` (a request): the service judges it.
    Judge { rest: Rest, at_us: u64 },
}

/// The start of a settle: no reading yet, not extended.
const DWELLING: Wait = Wait::Dwelling {
    dwell: None,
    extended: false,
};

/// The phases of an open-loop switch.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(u8)] // tag, then the variant's fields word-aligned: cheap copies
enum OpenPhase {
    /// Holding `leg`'s force since `since_us`.
    Holding { leg: Leg, since_us: u64 },
    /// Playing the table's shaped profile to center for `leg` since `since_us`
    /// ([`DeviceTable::shaped_to_center`]): its push, then its brake.
    Shaped { leg: Leg, since_us: u64 },
    /// Released since `since_us`: waiting `settle_us` before assuming `leg.to` (no leg:
    /// the command asked for where the shuttle already is).
    Waiting { leg: Option<Leg>, since_us: u64 },
    /// The wait ended at `at_us` (a request): the service assumes `leg.to` (or the
    /// target) and plans the next leg.
    Arrived { leg: Option<Leg>, at_us: u64 },
}

/// What the controller is doing, with the data that only that activity has.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Activity {
    /// At rest in a state.
    Idle(State),
    /// The last switch ended in a fault.
    Faulted(Fault),
    /// An open-loop switch.
    Open { job: Job, phase: OpenPhase },
    /// A closed-loop switch.
    Closed { job: Job, phase: ClosedPhase },
}

/// The shuttle's velocity from the readings, um/us.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
struct Velocity {
    /// The mean over the last two readings.
    last_um_per_us: f32,
    /// The mean foreseen over the coming period: the last carried on by its change since
    /// the pair before, when the readings lay one period apart (else the last).
    ahead_um_per_us: f32,
}

/// The motion estimated from the accepted readings, worked out once per reading.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
struct Motion {
    /// The newest accepted reading.
    last: Reading,
    /// `None` until two readings were accepted.
    velocity: Option<Velocity>,
}

/// What the interrupt step saw that the service logs (in this order, at these times).
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(u8)] // tag, then the variant's fields word-aligned: cheap copies
enum Note {
    /// A planned leg started driving (the service logs the job's pending retry, then
    /// [`Event::SwitchStarted`]).
    Began {
        from: State,
        to: State,
        force_un: f32,
        at_us: u64,
    },
    /// [`Event::PointOfNoReturn`].
    PointOfNoReturn { x_um: f32, at_us: u64 },
    /// [`Event::Released`] at `x_um` (closed loop: a drive that timed out).
    Released { x_um: f32, at_us: u64 },
    /// [`Event::Released`] with no position (open loop: the hold ended).
    HoldEnded { at_us: u64 },
}

/// Notes the interrupt step can leave before the service must run: a leg's start and
/// its release; after that it holds (a request waits). A fault the interrupt step ends
/// a switch in is logged at once, after the notes before it.
const NOTE_CAPACITY: usize = 2;

/// The largest braking forces, uN (magnitudes), per basin (down, center, up):
/// [`BRAKE_FRACTION`] of the threshold that would pull the basin's state away, capped by
/// the actuator less half its resolution. Where no state lies beyond (braking up in up,
/// down in down) only the actuator caps. `v_min_um_per_us`: slower than this, no brake
/// (a quarter of the verify tolerance per period: noise, not motion).
#[derive(Debug, Clone, Copy, PartialEq)]
struct BrakeLimits {
    up_un: [f32; 3],
    down_un: [f32; 3],
    v_min_um_per_us: f32,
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
/// it is the event log ([`EVENT_CAPACITY`] entries of 24 bytes).
#[derive(Debug, Clone)]
pub struct Controller {
    table: &'static DeviceTable,
    cfg: ControllerConfig,
    direct: bool,
    /// The plausible readings: the table's range widened by `RANGE_SLACK_FRACTION`.
    plausible_lo_um: f32,
    plausible_hi_um: f32,
    brake: BrakeLimits,
    /// The braking gain in use (the configured one, bounded by the mass when known).
    brake_gain: f32,
    /// `period_us` as f32.
    period: f32,
    /// `period_us / mass_ng` and `mass_ng`, when the table knows the mass: the brake's
    /// foresight of the shuttle's turn.
    turn: Option<Turn>,
    learned: Learned,
    activity: Activity,
    /// From the accepted readings (`None` before the first, and after the caller's clock
    /// went back).
    motion: Option<Motion>,
    /// `settle_us / DWELL_DIVISOR` (at least 1), us.
    dwell_us: u32,
    /// What the interrupt step saw, for the service to log.
    notes: Deque<Note, NOTE_CAPACITY>,
    log: EventLog,
}

/// What the brake needs of the table's dynamics.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Turn {
    per_mass: f32,
    mass_ng: f32,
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

fn brake_limits(table: &DeviceTable, cfg: &ControllerConfig) -> BrakeLimits {
    let l = &cfg.limits;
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
        up_un: [up(State::Down), up(State::Center), up(State::Up)],
        down_un: [down(State::Down), down(State::Center), down(State::Up)],
        v_min_um_per_us: cfg.verify_tolerance_um / (4.0 * cfg.period_us as f32),
    }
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

/// `x as f32`, out of line: the branch that needs it is never hot.
#[cold]
#[inline(never)]
fn wide_to_f32(x: u64) -> f32 {
    x as f32
}

impl Controller {
    /// A controller for `table`, at rest in `initial` (closed loop: the first reading of
    /// every switch tells where the shuttle really is).
    ///
    /// Refuses, naming the transition, a configuration in which a switch it needs is
    /// impossible: the four switches to and from center always, up <-> down directly with
    /// [`Route::Direct`]. Refuses bad numbers (NaN, infinite, negative, zero times), and
    /// in closed loop a period longer than the table's dynamics allow
    /// ([`ConfigReason::PeriodTooLong`]; a table without dynamics refuses no period for
    /// its length).
    pub fn new(
        table: &'static DeviceTable,
        cfg: ControllerConfig,
        initial: State,
    ) -> Result<Controller, ConfigError> {
        config::check(table, &cfg)?;
        config::ranges(table, &cfg)?;
        let lo = table.force.x_min_um;
        let hi = table.force.x_max_um();
        let slack = RANGE_SLACK_FRACTION * (hi - lo);
        let mut brake_gain = cfg.brake_gain_un_us_per_um;
        let period = cfg.period_us as f32;
        if let Some(d) = &table.dynamics {
            // Checked by `config::check`: a finite positive mass.
            let bound = BRAKE_GAIN_PER_MASS_PERIOD * d.mass_ng / period;
            brake_gain = min_num(brake_gain, bound);
        }
        Ok(Controller {
            table,
            cfg,
            direct: cfg.route == Route::Direct,
            plausible_lo_um: lo - slack,
            plausible_hi_um: hi + slack,
            brake: brake_limits(table, &cfg),
            brake_gain,
            period,
            turn: table.dynamics.as_ref().map(|d| Turn {
                per_mass: period / d.mass_ng,
                mass_ng: d.mass_ng,
            }),
            learned: Learned::from(table, table.equilibria),
            activity: Activity::Idle(initial),
            motion: None,
            dwell_us: math::max_u32(cfg.settle_us / DWELL_DIVISOR, 1),
            notes: Deque::new(),
            log: EventLog::new(),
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

    /// The equilibria the controller classifies and brakes with: the stable points where
    /// the shuttle has come to rest (the table's until it has), the table's unstable
    /// points (or a calibration's). The release points are [`Controller::learned`]'s.
    pub fn equilibria(&self) -> &Equilibria {
        &self.learned.equilibria
    }

    /// What the closed loop has learned of the device: stable points, rests counted,
    /// release points and the releases that fell back (see [`learning`]).
    pub fn learned(&self) -> &Learned {
        &self.learned
    }

    /// Classify, release and verify with calibrated equilibria from now on (see
    /// [`crate::calibration`]): the learned stable points become the calibration's, the
    /// release points follow its unstable points, and what was learned before is
    /// forgotten. Refused while a switch runs ([`CommandError::Busy`]), and when the
    /// equilibria are not finite, or two neighbours of D < u- < C < u+ < U lie no more
    /// than `verify_tolerance_um` apart (out of order, or a basin too narrow to verify in;
    /// [`CalibrationError::Unusable`]): [`Equilibria::is_ordered`] with that tolerance.
    /// The force windows stay the table's.
    pub fn calibrate(&mut self, c: &CalibratedEquilibria) -> Result<(), CalibrateError> {
        if self.running() {
            return Err(CommandError::Busy.into());
        }
        let e = c.equilibria;
        if !e.is_ordered(self.cfg.verify_tolerance_um) {
            return Err(CalibrationError::Unusable.into());
        }
        self.learned = Learned::from(self.table, e);
        Ok(())
    }

    /// Back to the table's equilibria and release points (forgets what was learned too).
    pub fn clear_calibration(&mut self) {
        self.learned = Learned::from(self.table, self.table.equilibria);
    }

    /// Switch by `table` from now on (same configuration, re-checked against it), with
    /// what was learned forgotten: the commissioning's entry point
    /// ([`crate::commissioning`], `Controller::calibrate_from`). Refused while running.
    pub(crate) fn retable(&mut self, table: &'static DeviceTable) -> Result<(), CalibrateError> {
        if self.running() {
            return Err(CommandError::Busy.into());
        }
        let usable = config::check(table, &self.cfg).and(config::ranges(table, &self.cfg));
        if usable.is_err() {
            return Err(CalibrationError::Unusable.into());
        }
        self.table = table;
        self.brake = brake_limits(table, &self.cfg);
        self.learned = Learned::from(table, table.equilibria);
        Ok(())
    }

    /// Whether up <-> down goes in one push (the resolved [`Route`]).
    pub fn goes_direct(&self) -> bool {
        self.direct
    }

    /// The last known state (`None` after a fault, or while a closed-loop switch has not
    /// yet located the shuttle).
    pub fn known_state(&self) -> Option<State> {
        match self.activity {
            Activity::Idle(s) => Some(s),
            Activity::Faulted(_) => None,
            Activity::Open { job, .. } | Activity::Closed { job, .. } => job.known,
        }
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
        let switching =
            |from: State, to: State, phase| ControllerState::Switching { from, to, phase };
        let of_leg = |leg: &Leg, phase| switching(leg.from, leg.to, phase);
        match &self.activity {
            Activity::Idle(s) => ControllerState::Idle(*s),
            Activity::Faulted(f) => ControllerState::Fault(*f),
            Activity::Open { job, phase } => match phase {
                OpenPhase::Holding { leg, .. } | OpenPhase::Shaped { leg, .. } => {
                    of_leg(leg, Phase::Driving)
                }
                OpenPhase::Waiting { leg: Some(leg), .. }
                | OpenPhase::Arrived { leg: Some(leg), .. } => of_leg(leg, Phase::Settling),
                OpenPhase::Waiting { leg: None, .. } | OpenPhase::Arrived { leg: None, .. } => {
                    switching(job.target, job.target, Phase::Settling)
                }
            },
            Activity::Closed { job, phase } => {
                let from = job.known.unwrap_or(job.target);
                match phase {
                    ClosedPhase::Locating
                    | ClosedPhase::Locate { .. }
                    | ClosedPhase::Starting { .. } => switching(from, job.target, Phase::Locating),
                    ClosedPhase::Driving { leg, .. } => of_leg(leg, Phase::Driving),
                    ClosedPhase::Settling { after, .. } => match after {
                        After::Released { leg, .. } | After::TimedOut { leg } => {
                            of_leg(leg, Phase::Settling)
                        }
                        After::Locating => switching(from, job.target, Phase::Settling),
                    },
                }
            }
        }
    }

    /// The event log, oldest first; pop from the front to consume. (Logs what the
    /// interrupt step saw first, as [`Controller::service`] would.)
    pub fn events(&mut self) -> &mut Deque<Event, EVENT_CAPACITY> {
        self.log_notes();
        &mut self.log.events
    }

    /// The oldest logged event, removed from the log. (Logs what the interrupt step saw
    /// first, as [`Controller::service`] would.)
    pub fn pop_event(&mut self) -> Option<Event> {
        self.log_notes();
        self.log.events.pop_front()
    }

    /// Events dropped because the log was full (saturating).
    pub fn events_dropped(&self) -> u32 {
        self.log.dropped
    }

    /// Forget any switch and fault: the shuttle is known to rest in `state`. What the
    /// closed loop has learned of the device is kept. (Closed loop: the next command
    /// still starts from where the readings say the shuttle is.)
    pub fn reset(&mut self, state: State) {
        self.log_notes();
        self.activity = Activity::Idle(state);
    }

    /// Start a switch to `target`. Closed loop: also after a fault (the readings tell
    /// where the shuttle is). Open loop: refused after a fault until [`reset`], and
    /// refused before anything starts ([`CommandError::OpenLoopCannot`], naming the leg
    /// and why) when a leg of the route is one the table's dynamics say open loop cannot
    /// make ([`DeviceTable::open_loop_verdict`]). A main-loop call (it plans).
    ///
    /// [`reset`]: Controller::reset
    // Out of line (see "Code size" in the module docs): the optimizer copied it into a caller's loop.
    #[inline(never)]
    pub fn command(&mut self, target: State, now_us: u64) -> Result<(), CommandError> {
        let known = match self.activity {
            Activity::Open { .. } | Activity::Closed { .. } => return Err(CommandError::Busy),
            Activity::Idle(s) => Some(s),
            Activity::Faulted(_) => None,
        };
        self.log_notes();
        let job = Job {
            target,
            known,
            aim: None,
            failures: 0,
            total: 0,
            early_fell_back: 0,
            slower: 0,
            retry: None,
            started_us: now_us,
        };
        match self.cfg.mode {
            Mode::ClosedLoop => {
                self.activity = Activity::Closed {
                    job,
                    phase: ClosedPhase::Locating,
                };
            }
            Mode::OpenLoop => {
                let Some(from) = known else {
                    return Err(CommandError::UnknownState);
                };
                self.open_route_possible(from, target)?;
                self.start_open(job, from, now_us);
            }
        }
        Ok(())
    }

    /// End a running switch with `fault` (a driver saw the sensor or actuator fail).
    /// The next force to command is 0. A main-loop call (it logs); from an interrupt,
    /// command 0 and call it from the main loop.
    pub fn abort(&mut self, fault: Fault, now_us: u64) {
        self.log_notes();
        if self.running() {
            self.fail(fault, now_us);
        }
    }

    /// One control step at `now_us` with the newest reading (if any): the force to
    /// command now and, once, the outcome of the switch. The same as
    /// [`Controller::isr_step`] followed, when it left work, by [`Controller::service`]
    /// at the same time: for a caller that runs both in one place (a blocking driver, a
    /// simulator).
    pub fn step(&mut self, now_us: u64, inputs: Inputs) -> Outputs {
        let out = self.isr_step(now_us, inputs);
        if !self.needs_service() {
            return out;
        }
        if let Some(done) = self.service(now_us) {
            return Outputs {
                force_un: 0.0,
                done: Some(done),
                next_step_at_us: u64::MAX,
            };
        }
        match &self.activity {
            // The service started an open-loop leg now: its force applies at once.
            Activity::Open {
                phase: OpenPhase::Holding { leg, since_us },
                ..
            } if *since_us == now_us => driving(
                self.clamp(leg.force_un),
                now_us.saturating_add(u64::from(self.cfg.hold_us)),
            ),
            Activity::Open {
                phase: OpenPhase::Shaped { leg, since_us },
                ..
            } if *since_us == now_us => match self.table.shaped_to_center(leg.from) {
                Some(p) => driving(
                    self.clamp(p.push_un),
                    now_us.saturating_add(u64::from(p.push_us)),
                ),
                None => out,
            },
            _ => out,
        }
    }

    /// Whether the interrupt step left work for [`Controller::service`]: a request (a
    /// rest to judge, a first reading to locate, an open-loop leg that ended) or events
    /// to log. Cheap: an interrupt can use it to wake the main loop.
    pub fn needs_service(&self) -> bool {
        !self.notes.is_empty()
            || matches!(
                self.activity,
                Activity::Closed {
                    phase: ClosedPhase::Locate { .. }
                        | ClosedPhase::Settling {
                            wait: Wait::Judge { .. },
                            ..
                        },
                    ..
                } | Activity::Open {
                    phase: OpenPhase::Arrived { .. },
                    ..
                }
            )
    }

    /// The main loop's share of a switch (docs/firmware.md): logs what the interrupt step
    /// saw, and takes its request, if any: locates the shuttle from a command's first
    /// reading, judges a rest (verified, next leg, moved release, retry or fault: what is
    /// learned is learned here), or assumes an open-loop leg's state and plans the next.
    /// Each leg is planned here with what its samples need, so that
    /// [`Controller::isr_step`] only reads it. Returns the outcome when the switch ended
    /// in this call (an outcome is reported once: by the interrupt step that ended the
    /// switch on a sensor fault, or by this call). Never blocks; its time grows with
    /// nothing but the few events it logs. Calling it with nothing to do is cheap.
    ///
    /// `now_us` is the caller's clock: an open-loop leg planned here holds from it.
    // Out of line (see "Code size" in the module docs): the main loop's call, which the optimizer copied into a caller's loop.
    #[inline(never)]
    pub fn service(&mut self, now_us: u64) -> Option<Result<State, Fault>> {
        self.log_notes();
        match self.activity {
            Activity::Closed {
                job,
                phase:
                    ClosedPhase::Locate {
                        x_um,
                        v_um_per_us,
                        at_us,
                    },
            } => self.locate(job, x_um, v_um_per_us, at_us),
            Activity::Closed {
                job,
                phase:
                    ClosedPhase::Settling {
                        after,
                        wait: Wait::Judge { rest, at_us },
                        ..
                    },
            } => self.judge_rest(job, after, rest, at_us),
            Activity::Open {
                job,
                phase: OpenPhase::Arrived { leg, at_us },
            } => self.arrived_open(job, leg, at_us, now_us),
            _ => None,
        }
    }

    // ---- shared by both modes ----

    fn running(&self) -> bool {
        matches!(
            self.activity,
            Activity::Open { .. } | Activity::Closed { .. }
        )
    }

    /// The usable forces of `from -> to`, or `None` when the configuration cannot make it
    /// (worked out when a leg is planned, in the service: not kept, to keep the
    /// controller small).
    // Out of line (see "Code size" in the module docs): three callers.
    #[inline(never)]
    fn range(&self, from: State, to: State) -> Option<ForceRange> {
        config::range(
            self.table,
            &self.cfg,
            crate::table::transition_index(from, to)?,
        )
    }

    fn initial_level(&self, from: State, to: State) -> f32 {
        if self.cfg.mode == Mode::ClosedLoop {
            // The weakest force first (the least energy at the release; no progress
            // steps it up), or the level the leg last verified at.
            let steps = f32::from(self.learned.level_steps(from, to));
            return math::min(steps / f32::from(math::max_u8(self.cfg.max_tries, 1)), 1.0);
        }
        let w = match crate::table::transition_index(from, to) {
            Some(i) => self.table.open_loop_windows().get(i),
            None => None,
        };
        match w {
            Some(w) if w.force_min_un.is_some() && w.force_max_un.is_some() => 0.5,
            _ => 0.0,
        }
    }

    /// The next leg from `from` towards `job.target`, at the job's force level (reset
    /// when the aim changes), with what its samples need; `None` when already there.
    fn plan_leg(&self, job: &mut Job, from: State) -> Option<Leg> {
        let target = job.target;
        if from == target {
            return None;
        }
        let to = match (from, target) {
            (State::Up, State::Down) | (State::Down, State::Up) if !self.direct => State::Center,
            _ => target,
        };
        let r = self.range(from, to)?;
        let level = match job.aim {
            Some(a) if a.to == to => a.level,
            _ => {
                job.failures = 0;
                job.early_fell_back = 0;
                let level = self.initial_level(from, to);
                job.aim = Some(Aim { to, level });
                level
            }
        };
        // Halved for each early release of this leg that fell back in this command, and
        // for this command only. A fall-back says the forecast overstated one approach
        // (its velocity, its phase in the ramp's ringing), not the device; a look-ahead
        // too short costs a snapping leg a whole period more of drive in the snap, which
        // at a period of the device's own time scale flings the shuttle past the far
        // stable point (the 200 ng design at 7 us: a C -> U leg that looked 3.5 us ahead
        // stayed driven from 8.1 to 16.5 um at 36 uN and flew out to 48 um).
        let halvings = job.early_fell_back.min(MAX_LOOK_AHEAD_HALVINGS);
        Some(Leg {
            from,
            to,
            upwards: learning::upwards(&self.learned.equilibria, from, to),
            force_un: self.clamp(r.at(level)),
            release_um: self.learned.release_um(from, to)?,
            ramp_us: self.cfg.ramp_us.saturating_mul(1 << job.slower.min(3)),
            horizon_us: self.period / f32::from(1u8 << halvings),
        })
    }

    /// `f` within the actuator's limits (NaN: 0). Two tests for a force within them.
    fn clamp(&self, f: f32) -> f32 {
        let (up, down) = (self.cfg.limits.max_up_un, -self.cfg.limits.max_down_un);
        if f > up {
            up
        } else if f >= down {
            f
        } else if f < down {
            down
        } else {
            0.0 // NaN
        }
    }

    fn log(&mut self, e: Event) {
        self.log.push(e);
    }

    /// Logs what the interrupt step saw, oldest first.
    // Out of line (see "Code size" in the module docs): seven callers: the service, the event accessors, a fault.
    #[inline(never)]
    pub(super) fn log_notes(&mut self) {
        while let Some(n) = self.notes.pop_front() {
            match n {
                Note::Began {
                    from,
                    to,
                    force_un,
                    at_us,
                } => {
                    let retry = match &mut self.activity {
                        Activity::Closed { job, .. } | Activity::Open { job, .. } => {
                            job.retry.take().map(|after| (after, job.failures))
                        }
                        _ => None,
                    };
                    if let Some((after, failures)) = retry {
                        self.log(Event::Retry {
                            try_no: failures.saturating_add(1),
                            force_un,
                            after,
                            at_us,
                        });
                    }
                    self.log(Event::SwitchStarted {
                        from,
                        to,
                        force_un,
                        at_us,
                    });
                }
                Note::PointOfNoReturn { x_um, at_us } => {
                    self.log(Event::PointOfNoReturn { x_um, at_us })
                }
                Note::Released { x_um, at_us } => self.log(Event::Released {
                    x_um: Some(x_um),
                    at_us,
                }),
                Note::HoldEnded { at_us } => self.log(Event::Released { x_um: None, at_us }),
            }
        }
    }

    /// Ends the switch in `fault`, logged now.
    // Out of line (see "Code size" in the module docs): its callers include the interrupt step's cold fault path.
    #[inline(never)]
    pub(super) fn fail(&mut self, fault: Fault, now_us: u64) -> Option<Result<State, Fault>> {
        self.log(Event::Fault {
            fault,
            at_us: now_us,
        });
        self.activity = Activity::Faulted(fault);
        Some(Err(fault))
    }

    /// Ends the switch at rest in `s`.
    fn finish(&mut self, s: State) -> Option<Result<State, Fault>> {
        self.activity = Activity::Idle(s);
        Some(Ok(s))
    }
}

/// Outputs that command `force_un` until `next`.
const fn driving(force_un: f32, next: u64) -> Outputs {
    Outputs {
        force_un,
        done: None,
        next_step_at_us: next,
    }
}

/// Outputs that command nothing until `next`.
const fn waiting(next: u64) -> Outputs {
    driving(0.0, next)
}
