//! What a switch of the simulation gives back ([`SwitchOutcome`], judged by the drive
//! loop's one [`Verdict`]) and what a trace records every control period.

use crate::fault::FaultKind;
use dttm_core::controller::{Event, Fault, Phase};
use dttm_core::table::State;
use std::fmt;

/// How a switch ended, judged against the truth: the drive loop's one outcome
/// ([`dttm_core::drive::Outcome`]), under the simulator's name.
pub use dttm_core::drive::Outcome as Verdict;

/// One switch.
#[derive(Debug, Clone, PartialEq)]
pub struct SwitchOutcome {
    /// Its number in the run (0-based).
    pub index: usize,
    /// Where the shuttle truly was at the start.
    pub from: State,
    /// The target.
    pub to: State,
    /// What the controller reported (`None`: it had not finished at the watchdog).
    pub reported: Option<Result<State, Fault>>,
    /// Where the shuttle truly is at the end (the simulated device's basin).
    pub actual: State,
    /// Its position then, um.
    pub actual_x_um: f64,
    /// The verdict.
    pub verdict: Verdict,
    /// Start time, us.
    pub start_us: u64,
    /// Duration, us.
    pub duration_us: u64,
    /// Largest |actuator force| on the shuttle, uN.
    pub peak_force_un: f64,
    /// Largest |force| the controller commanded, uN.
    pub peak_command_un: f64,
    /// Work the actuator force did on the shuttle, pJ.
    pub actuator_work_pj: f64,
    /// Tries (1 + the retries the controller logged).
    pub tries: u32,
    /// Faults that started during this switch.
    pub faults: Vec<FaultKind>,
    /// Times power came back during this switch.
    pub restarts: u32,
    /// Closed loop: the settled reading of the last `Event::Verified` of this switch, um
    /// (what a calibration records).
    pub verified_x_um: Option<f32>,
    /// The controller's events during this switch, in order (its log, drained every
    /// step).
    pub events: Vec<Event>,
    /// Every closed-loop release of this switch and what it led to, judged by the truth
    /// ([`crate::releases`]).
    pub releases: Vec<crate::releases::Release>,
    /// Times a part of the device snapped during this switch (a device whose parts
    /// snap), and the energy those snaps released, pJ.
    pub snaps: (u64, f64),
}

/// One trace point (every control period).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TracePoint {
    /// Time, us.
    pub t_us: f64,
    /// Shuttle position, um.
    pub x_um: f64,
    /// Actuator force on the shuttle, uN.
    pub force_un: f64,
    /// The controller's commanded force, uN.
    pub command_un: f64,
    /// What the controller was doing.
    pub state: TraceState,
    /// The sensor reading the controller was given at this step, um: `None` when it had
    /// none (a dropout, open loop, no power), NaN for a corrupted sample.
    pub sensor_um: Option<f32>,
    /// The switch running (its [`SwitchOutcome::index`]); `None` between switches.
    pub switch: Option<usize>,
}

/// The controller's activity in a trace.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TraceState {
    /// At rest in a state.
    Idle(State),
    /// Switching: leg and phase.
    Switching(State, State, Phase),
    /// Ended in a fault.
    Fault,
    /// No power.
    Off,
}

impl fmt::Display for TraceState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TraceState::Idle(s) => write!(f, "idle-{s}"),
            TraceState::Switching(a, b, p) => {
                let p = match p {
                    Phase::Locating => "locating",
                    Phase::Driving => "driving",
                    Phase::Settling => "settling",
                };
                write!(f, "{a}->{b}-{p}")
            }
            TraceState::Fault => f.write_str("fault"),
            TraceState::Off => f.write_str("off"),
        }
    }
}
