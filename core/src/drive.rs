//! The one loop that drives a switch: command the controller, step it once a period
//! against a [`Plant`], apply its force, until the switch ends or a time limit; and the
//! one [`Outcome`] a switch is judged by.
//!
//! A [`Plant`] is whatever the controller works against: the hardware
//! ([`crate::hardware::switch_to`]: a sensor, an actuator, a clock and a delay), or a
//! simulated shuttle (the simulator, the independent plants of the host tests). What a
//! plant must do for the loop is small: tell the time, give the controller's inputs at a
//! time, take a force, and advance to the next step. Its physics, its sensor and its
//! faults stay its own; a plant that can lose power says so ([`Plant::powered`],
//! [`Plant::restore`]), and one that wants to see every step (a trace, the controller's
//! events) looks in [`Plant::observe`].
//!
//! [`switch`] ends in an [`Ended`]: what the controller reported, a timeout, or the plant
//! failing. [`Outcome::judge`] compares that with the truth (where the shuttle really is,
//! which only a plant that knows it can say) into the one verdict every tally counts.
//!
//! Promises: nothing here panics, allocates or blocks (a plant's `advance` may block: the
//! hardware's waits on its delay); every exit of [`switch`] after a started command
//! leaves the controller ended (reported, or aborted with the fault returned, or at the
//! time limit aborted with [`Fault::ClockStalled`]) and the last force applied 0 unless
//! the controller's own last step released it.

use core::convert::Infallible;
use core::fmt;

use crate::controller::{CommandError, Controller, Fault, Inputs, Mode, Outputs};
use crate::table::State;

/// Steps without a new clock value before [`switch`] gives up with
/// [`Fault::ClockStalled`].
pub const CLOCK_STALL_STEPS: u32 = 10_000;

/// What the controller works against, as the drive loop sees it.
pub trait Plant {
    /// Why the plant could not go on (a simulated plant's integrator giving up;
    /// [`Infallible`] for hardware).
    type Error: fmt::Debug;

    /// Now, us: the plant's clock (monotonic).
    fn now_us(&mut self) -> u64;

    /// The controller's inputs at `now_us` (closed loop: a reading; open loop: none).
    /// `Err`: a fault that ends the switch (hardware: the sensor failed); a plant whose
    /// sensor error is a missing reading gives no position instead.
    fn inputs(&mut self, now_us: u64) -> Result<Inputs, Fault>;

    /// Takes the force the controller commands, uN. `Err`: a fault that ends the switch
    /// (the actuator failed).
    fn apply(&mut self, force_un: f32) -> Result<(), Fault>;

    /// Advances to the next control step: a simulated plant integrates one control
    /// period under the force applied last; hardware waits until `next_step_at_us`
    /// (`u64::MAX` when the controller did not run this period).
    fn advance(&mut self, next_step_at_us: u64) -> Result<(), Self::Error>;

    /// Whether the controller runs now (a simulated power loss: not).
    fn powered(&mut self) -> bool {
        true
    }

    /// Called each period while not [`Plant::powered`]: when power is back, the plant
    /// boots a new controller into `ctrl`, re-commands `target` and says `Some(Ok(()))`
    /// (`Some(Err)`: the new controller refused it, which ends the switch); `None`: still
    /// off.
    fn restore(
        &mut self,
        _ctrl: &mut Controller,
        _target: State,
        _now_us: u64,
    ) -> Option<Result<(), Fault>> {
        None
    }

    /// Sees every period: the controller after its step and the step's outputs (`None`
    /// when it did not run), before the switch ends or the plant advances.
    fn observe(&mut self, _ctrl: &mut Controller, _now_us: u64, _out: Option<&Outputs>) {}
}

/// How [`switch`] ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Ended<E = Infallible> {
    /// The controller reported: the state it claims, or the fault (a refused command
    /// is `Err(Fault::Command(..))`).
    Reported(Result<State, Fault>),
    /// Still running at the time limit (then aborted with [`Fault::ClockStalled`] if
    /// powered).
    Timeout,
    /// The plant could not go on.
    PlantFailed(E),
}

/// The controller's step: inputs from the plant, one step, the force to the plant. The
/// one place the loop calls the controller's step (also for a plant that steps an idle
/// controller between switches). A plant's fault aborts the switch and releases the
/// force.
pub fn step<P: Plant + ?Sized>(
    ctrl: &mut Controller,
    plant: &mut P,
    now_us: u64,
) -> Result<Outputs, Fault> {
    let inputs = plant
        .inputs(now_us)
        .map_err(|f| end(ctrl, plant, f, now_us))?;
    let out = ctrl.step(now_us, inputs);
    plant
        .apply(out.force_un)
        .map_err(|f| end(ctrl, plant, f, now_us))?;
    Ok(out)
}

/// Aborts the switch with `fault` and releases the force (one try).
fn end<P: Plant + ?Sized>(ctrl: &mut Controller, plant: &mut P, fault: Fault, now: u64) -> Fault {
    ctrl.abort(fault, now);
    let _ = plant.apply(0.0);
    fault
}

/// Commands `target` (if powered) and steps `ctrl` against `plant` once a period until
/// the switch ends, the plant fails, or more than `limit_us` pass since the command
/// (`u64::MAX`: no limit). The clock must advance: after [`CLOCK_STALL_STEPS`] steps
/// without a new value the switch is aborted with [`Fault::ClockStalled`].
pub fn switch<P: Plant + ?Sized>(
    ctrl: &mut Controller,
    plant: &mut P,
    target: State,
    limit_us: u64,
) -> Ended<P::Error> {
    let start = plant.now_us();
    if plant.powered() {
        if let Err(e) = ctrl.command(target, start) {
            return Ended::Reported(Err(Fault::Command(e)));
        }
    }
    let mut last_now = start;
    let mut stalls: u32 = 0;
    loop {
        let now = plant.now_us();
        if now.saturating_sub(start) > limit_us {
            if plant.powered() {
                end(ctrl, plant, Fault::ClockStalled, now);
            }
            return Ended::Timeout;
        }
        if now == last_now {
            stalls = stalls.saturating_add(1);
            if stalls > CLOCK_STALL_STEPS {
                return Ended::Reported(Err(end(ctrl, plant, Fault::ClockStalled, now)));
            }
        } else {
            stalls = 0;
            last_now = now;
        }
        if !plant.powered() {
            if let Some(Err(f)) = plant.restore(ctrl, target, now) {
                return Ended::Reported(Err(f));
            }
        }
        let out = if plant.powered() {
            match step(ctrl, plant, now) {
                Ok(out) => Some(out),
                Err(f) => return Ended::Reported(Err(f)),
            }
        } else {
            None
        };
        plant.observe(ctrl, now, out.as_ref());
        if let Some(done) = out.and_then(|o| o.done) {
            return Ended::Reported(done);
        }
        let next = out.map_or(u64::MAX, |o| o.next_step_at_us);
        if let Err(e) = plant.advance(next) {
            return Ended::PlantFailed(e);
        }
    }
}

/// How one switch ended, judged against the truth (where the shuttle really is).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome<E = Infallible> {
    /// Closed loop: the controller measured the target and the shuttle is there.
    Verified,
    /// Open loop: the controller assumed the target (it cannot measure) and the shuttle
    /// is there.
    Reached,
    /// The controller reported a fault (and claimed no state).
    Fault(Fault),
    /// Open loop: the controller refused the command before starting anything, its
    /// table saying open loop cannot make a leg of the route
    /// ([`CommandError::OpenLoopCannot`]); the shuttle stays where it was. Neither a
    /// success nor a false claim.
    Refused(CommandError),
    /// The controller reported, truthfully, a state other than the target.
    Missed(State),
    /// The controller reported a state the shuttle is not in.
    FalseClaim {
        /// What the controller said.
        claimed: State,
        /// Where the shuttle is (`None`: the plant cannot say, e.g. still moving).
        actual: Option<State>,
    },
    /// The switch did not end within the loop's time limit.
    Timeout,
    /// The plant could not go on.
    PlantFailed(E),
}

impl<E> Outcome<E> {
    /// The verdict on `ended`, a switch to `target` in `mode`, with the shuttle truly in
    /// `actual`.
    pub fn judge(ended: Ended<E>, target: State, actual: Option<State>, mode: Mode) -> Self {
        match ended {
            Ended::Timeout => Outcome::Timeout,
            Ended::PlantFailed(e) => Outcome::PlantFailed(e),
            Ended::Reported(Err(Fault::Command(e @ CommandError::OpenLoopCannot { .. }))) => {
                Outcome::Refused(e)
            }
            Ended::Reported(Err(f)) => Outcome::Fault(f),
            Ended::Reported(Ok(s)) if Some(s) != actual => {
                Outcome::FalseClaim { claimed: s, actual }
            }
            Ended::Reported(Ok(s)) if s != target => Outcome::Missed(s),
            Ended::Reported(Ok(_)) => match mode {
                Mode::ClosedLoop => Outcome::Verified,
                Mode::OpenLoop => Outcome::Reached,
            },
        }
    }

    /// The target was reached and the controller said so.
    pub fn is_success(&self) -> bool {
        matches!(self, Outcome::Verified | Outcome::Reached)
    }

    /// The controller made a claim that was false.
    pub fn is_false_claim(&self) -> bool {
        matches!(self, Outcome::FalseClaim { .. })
    }

    /// A word for reports.
    pub fn as_str(&self) -> &'static str {
        match self {
            Outcome::Verified => "verified",
            Outcome::Reached => "reached (unverified)",
            Outcome::Fault(_) => "fault reported",
            Outcome::Missed(_) => "missed",
            Outcome::FalseClaim { .. } => "WRONG CLAIM",
            Outcome::Timeout => "timeout",
            Outcome::Refused(_) => "refused",
            Outcome::PlantFailed(_) => "plant failed",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::{ActuatorLimits, ControllerConfig, ControllerState};
    use crate::devices::PAPER_2009;

    /// A shuttle that never moves from center, read perfectly; fails on demand.
    struct Stuck {
        now_us: u64,
        period_us: u64,
        last_force_un: Option<f32>,
        sensor_fails_at: Option<u64>,
        fails_after: Option<u32>,
        advances: u32,
    }

    impl Plant for Stuck {
        type Error = &'static str;
        fn now_us(&mut self) -> u64 {
            self.now_us
        }
        fn inputs(&mut self, now_us: u64) -> Result<Inputs, Fault> {
            if self.sensor_fails_at.is_some_and(|t| now_us >= t) {
                return Err(Fault::SensorFailed);
            }
            Ok(Inputs {
                position: Some(crate::controller::Reading {
                    x_um: 0.0,
                    at_us: now_us,
                }),
            })
        }
        fn apply(&mut self, force_un: f32) -> Result<(), Fault> {
            self.last_force_un = Some(force_un);
            Ok(())
        }
        fn advance(&mut self, _next: u64) -> Result<(), &'static str> {
            self.advances += 1;
            if self.fails_after.is_some_and(|n| self.advances > n) {
                return Err("gave up");
            }
            self.now_us += self.period_us;
            Ok(())
        }
    }

    fn setup() -> (Controller, Stuck) {
        let limits = ActuatorLimits {
            max_up_un: 57.0,
            max_down_un: 57.0,
            resolution_un: 0.1,
        };
        let cfg = ControllerConfig::default_for(&PAPER_2009, limits, Mode::ClosedLoop);
        let ctrl = Controller::new(&PAPER_2009, cfg, State::Center).unwrap();
        let plant = Stuck {
            now_us: 0,
            period_us: u64::from(cfg.period_us),
            last_force_un: None,
            sensor_fails_at: None,
            fails_after: None,
            advances: 0,
        };
        (ctrl, plant)
    }

    #[test]
    fn at_the_time_limit_the_switch_is_aborted_and_released() {
        let (mut ctrl, mut plant) = setup();
        let ended = switch(&mut ctrl, &mut plant, State::Up, 40);
        assert_eq!(ended, Ended::Timeout);
        assert!(plant.now_us > 40 && plant.now_us <= 40 + plant.period_us);
        assert_eq!(plant.last_force_un, Some(0.0));
        assert!(matches!(ctrl.state(), ControllerState::Fault(_)));
        // The controller takes a new command after the abort.
        assert!(ctrl.command(State::Up, plant.now_us).is_ok());
    }

    #[test]
    fn a_plant_failure_and_a_sensor_fault_end_the_switch() {
        let (mut ctrl, mut plant) = setup();
        plant.fails_after = Some(3);
        assert_eq!(
            switch(&mut ctrl, &mut plant, State::Up, u64::MAX),
            Ended::PlantFailed("gave up")
        );
        let (mut ctrl, mut plant) = setup();
        plant.sensor_fails_at = Some(10);
        assert_eq!(
            switch(&mut ctrl, &mut plant, State::Up, u64::MAX),
            Ended::Reported(Err(Fault::SensorFailed))
        );
        assert_eq!(plant.last_force_un, Some(0.0));
    }

    #[test]
    fn a_refused_command_ends_at_once_and_a_stuck_shuttle_is_reported() {
        let (mut ctrl, mut plant) = setup();
        // Busy: a switch is running.
        ctrl.command(State::Up, 0).unwrap();
        assert_eq!(
            switch(&mut ctrl, &mut plant, State::Down, u64::MAX),
            Ended::Reported(Err(Fault::Command(CommandError::Busy)))
        );
        assert_eq!(plant.advances, 0);
        let (mut ctrl, mut plant) = setup();
        match switch(&mut ctrl, &mut plant, State::Up, u64::MAX) {
            Ended::Reported(Err(_)) => {}
            other => panic!("a shuttle that never moves must end in a fault: {other:?}"),
        }
    }

    #[test]
    fn the_judge_keeps_every_distinction() {
        use crate::table::OpenLoopVerdict;
        let c = Mode::ClosedLoop;
        let j = |e: Ended<()>, actual| Outcome::judge(e, State::Up, actual, c);
        assert_eq!(
            j(Ended::Reported(Ok(State::Up)), Some(State::Up)),
            Outcome::Verified
        );
        assert_eq!(
            Outcome::judge(
                Ended::<()>::Reported(Ok(State::Up)),
                State::Up,
                Some(State::Up),
                Mode::OpenLoop
            ),
            Outcome::Reached
        );
        assert_eq!(
            j(Ended::Reported(Ok(State::Up)), Some(State::Center)),
            Outcome::FalseClaim {
                claimed: State::Up,
                actual: Some(State::Center)
            }
        );
        assert_eq!(
            j(Ended::Reported(Ok(State::Down)), Some(State::Down)),
            Outcome::Missed(State::Down)
        );
        let cannot = CommandError::OpenLoopCannot {
            from: State::Up,
            to: State::Center,
            why: OpenLoopVerdict::CarriedThrough,
        };
        assert_eq!(
            j(
                Ended::Reported(Err(Fault::Command(cannot))),
                Some(State::Center)
            ),
            Outcome::Refused(cannot)
        );
        assert_eq!(
            j(
                Ended::Reported(Err(Fault::Command(CommandError::Busy))),
                None
            ),
            Outcome::Fault(Fault::Command(CommandError::Busy))
        );
        assert_eq!(j(Ended::Timeout, None), Outcome::Timeout);
        assert_eq!(j(Ended::PlantFailed(()), None), Outcome::PlantFailed(()));
        assert!(Outcome::<()>::Reached.is_success() && !Outcome::<()>::Timeout.is_success());
        assert!(j(Ended::Reported(Ok(State::Up)), None).is_false_claim());
    }
}
