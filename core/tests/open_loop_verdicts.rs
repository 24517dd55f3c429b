//! Open loop says what it cannot do: the table carries, per transition, whether open
//! loop can make it (worked out from the dynamics when the table was generated), and
//! `Controller::command` refuses, before anything starts, a command whose route has a
//! leg open loop cannot make. A table without dynamics has no verdict: open loop tries
//! every switch, unverified, as before. Where a constant force cannot reach center but
//! the generator found a shaped profile (push, brake, release) that does on every corner
//! of its tolerance box, the verdict is `Shaped` and open loop plays that profile.
mod common;

use common::limits;
use dttm_core::controller::{
    CommandError, Controller, ControllerConfig, ControllerState, Event, Inputs, Mode,
};
use dttm_core::devices::PAPER_2009;
use dttm_core::table::{DeviceTable, Dynamics, OpenLoopVerdict, ShapedPulses, State};

fn controller(table: &'static DeviceTable, mode: Mode, initial: State) -> Controller {
    let cfg = ControllerConfig::default_for(table, limits(), mode);
    Controller::new(table, cfg, initial).expect("open loop accepts the configuration")
}

/// Steps an open-loop switch to its end; returns what it reported.
fn run(ctrl: &mut Controller, mut now: u64) -> State {
    loop {
        let out = ctrl.step(now, Inputs::default());
        if let Some(done) = out.done {
            return done.expect("open loop reports no fault");
        }
        now = out.next_step_at_us;
    }
}

static NO_DYNAMICS: DeviceTable = DeviceTable {
    dynamics: None,
    ..PAPER_2009
};

/// The paper's table as `dttm table --no-shaped` makes it: the constant-force verdicts
/// alone, no shaped profile.
static CONSTANT_ONLY: DeviceTable = DeviceTable {
    dynamics: match PAPER_2009.dynamics {
        Some(d) => Some(Dynamics {
            open_loop: [
                OpenLoopVerdict::Works,
                OpenLoopVerdict::Works,
                OpenLoopVerdict::CarriedThrough,
                OpenLoopVerdict::CarriedThrough,
                OpenLoopVerdict::Unknown,
                OpenLoopVerdict::Unknown,
            ],
            shaped_to_center: [None, None],
            ..d
        }),
        None => None,
    },
    ..PAPER_2009
};

/// The paper's table with a profile from down whose push (60 uN) no 45 uN actuator
/// gives.
static STRONG_PUSH: DeviceTable = DeviceTable {
    dynamics: match PAPER_2009.dynamics {
        Some(d) => Some(Dynamics {
            shaped_to_center: [
                d.shaped_to_center[0],
                Some(ShapedPulses {
                    push_un: 60.0,
                    push_us: 4,
                    brake_un: -20.0,
                    brake_us: 4,
                }),
            ],
            ..d
        }),
        None => None,
    },
    ..PAPER_2009
};

#[test]
fn the_paper_table_carries_the_verdicts_of_its_dynamics() {
    use OpenLoopVerdict::*;
    // The shipped table: both switches to center by a shaped profile, timed in whole
    // 2 us periods (the longest whole period its dynamics allow), push towards center.
    let v = |from, to| PAPER_2009.open_loop_verdict(from, to);
    assert_eq!(v(State::Up, State::Center), Shaped);
    assert_eq!(v(State::Down, State::Center), Shaped);
    assert!(Shaped.can_work());
    for (from, toward) in [(State::Up, -1.0), (State::Down, 1.0)] {
        let p = PAPER_2009.shaped_to_center(from).expect("a shaped profile");
        assert!(
            p.push_un * toward > 0.0 && p.brake_un * toward < 0.0,
            "{p:?}"
        );
        assert!(p.push_us > 0 && p.push_us % 2 == 0, "{p:?}");
        assert!(p.brake_us > 0 && p.brake_us % 2 == 0, "{p:?}");
    }
    assert_eq!(PAPER_2009.shaped_to_center(State::Center), None);
    // Without it, the constant-force verdicts.
    let v = |from, to| CONSTANT_ONLY.open_loop_verdict(from, to);
    assert_eq!(v(State::Center, State::Up), Works);
    assert_eq!(v(State::Center, State::Down), Works);
    assert_eq!(v(State::Up, State::Center), CarriedThrough);
    assert_eq!(v(State::Down, State::Center), CarriedThrough);
    assert_eq!(v(State::Up, State::Down), Unknown);
    assert_eq!(v(State::Down, State::Up), Unknown);
    assert_eq!(v(State::Up, State::Up), Unknown);
    assert!(!CarriedThrough.can_work() && Works.can_work() && Unknown.can_work());
    for from in State::ALL {
        for to in State::ALL {
            assert_eq!(NO_DYNAMICS.open_loop_verdict(from, to), Unknown);
        }
    }
}

#[test]
fn open_loop_refuses_up_to_center_and_accepts_center_to_up() {
    let mut ctrl = controller(&CONSTANT_ONLY, Mode::OpenLoop, State::Up);
    let e = ctrl.command(State::Center, 0).unwrap_err();
    assert_eq!(
        e,
        CommandError::OpenLoopCannot {
            from: State::Up,
            to: State::Center,
            why: OpenLoopVerdict::CarriedThrough,
        }
    );
    let words = e.to_string();
    assert!(words.contains("up -> center"), "{words}");
    assert!(words.contains("through the target"), "{words}");
    // Nothing started: still at rest in up, nothing logged, no force.
    assert_eq!(ctrl.state(), ControllerState::Idle(State::Up));
    assert!(ctrl.pop_event().is_none());
    assert_eq!(ctrl.step(10, Inputs::default()).force_un, 0.0);
    // Up -> down goes through center: its first leg is the one refused.
    assert_eq!(
        ctrl.command(State::Down, 20),
        Err(CommandError::OpenLoopCannot {
            from: State::Up,
            to: State::Center,
            why: OpenLoopVerdict::CarriedThrough,
        })
    );
    assert_eq!(ctrl.state(), ControllerState::Idle(State::Up));
    // Down -> center too.
    let mut ctrl = controller(&CONSTANT_ONLY, Mode::OpenLoop, State::Down);
    assert!(matches!(
        ctrl.command(State::Center, 0),
        Err(CommandError::OpenLoopCannot {
            from: State::Down,
            to: State::Center,
            ..
        })
    ));

    // Center -> up is accepted, started and (assumed) done.
    let mut ctrl = controller(&CONSTANT_ONLY, Mode::OpenLoop, State::Center);
    ctrl.command(State::Up, 0).unwrap();
    assert!(matches!(
        ctrl.pop_event(),
        Some(Event::SwitchStarted {
            from: State::Center,
            to: State::Up,
            ..
        })
    ));
    assert_eq!(run(&mut ctrl, 0), State::Up);
    assert_eq!(ctrl.state(), ControllerState::Idle(State::Up));
}

#[test]
fn without_dynamics_open_loop_still_tries_and_closed_loop_is_unchanged() {
    // No verdict: unverified, tried as before.
    let mut ctrl = controller(&NO_DYNAMICS, Mode::OpenLoop, State::Up);
    ctrl.command(State::Center, 0).unwrap();
    assert_eq!(run(&mut ctrl, 0), State::Center);
    // Closed loop on the paper's table: accepted (the sensor tells).
    let mut ctrl = controller(&PAPER_2009, Mode::ClosedLoop, State::Up);
    assert_eq!(ctrl.command(State::Center, 0), Ok(()));
}

#[test]
fn open_loop_plays_the_shaped_profile_push_then_brake_then_release() {
    let p = PAPER_2009.shaped_to_center(State::Up).unwrap();
    let mut ctrl = controller(&PAPER_2009, Mode::OpenLoop, State::Up);
    assert_eq!(ctrl.config().period_us, 2);
    ctrl.command(State::Center, 0).unwrap();
    // Sample every period: the force commanded over each.
    let mut forces = Vec::new();
    let mut now = 0;
    let done = loop {
        let out = ctrl.step(now, Inputs::default());
        if let Some(done) = out.done {
            break done;
        }
        forces.push((now, out.force_un));
        now += 2;
    };
    assert_eq!(done, Ok(State::Center));
    let force_at = |t: u64| forces.iter().find(|(at, _)| *at == t).map(|(_, f)| *f);
    let (push, brake) = (u64::from(p.push_us), u64::from(p.brake_us));
    for t in (0..push).step_by(2) {
        assert_eq!(force_at(t), Some(p.push_un), "at {t} us: {forces:?}");
    }
    for t in (push..push + brake).step_by(2) {
        assert_eq!(force_at(t), Some(p.brake_un), "at {t} us: {forces:?}");
    }
    // Then released for the settle, and center assumed (logged as unverified).
    let after: Vec<f32> = forces
        .iter()
        .filter(|(at, _)| *at >= push + brake)
        .map(|(_, f)| *f)
        .collect();
    assert!(
        !after.is_empty() && after.iter().all(|f| *f == 0.0),
        "{forces:?}"
    );
    let mut unverified = false;
    while let Some(e) = ctrl.pop_event() {
        unverified |= matches!(
            e,
            Event::Unverified {
                state: State::Center,
                ..
            }
        );
    }
    assert!(unverified);
}

#[test]
fn a_shaped_profile_the_controller_cannot_play_is_refused() {
    // A period that does not divide the profile's durations.
    let mut cfg = ControllerConfig::default_for(&PAPER_2009, limits(), Mode::OpenLoop);
    cfg.period_us = 3;
    let mut ctrl = Controller::new(&PAPER_2009, cfg, State::Up).unwrap();
    let e = ctrl.command(State::Center, 0).unwrap_err();
    assert_eq!(
        e,
        CommandError::ShapedNotPlayable {
            from: State::Up,
            to: State::Center
        }
    );
    assert!(e.to_string().contains("whole control periods"), "{e}");
    assert_eq!(ctrl.state(), ControllerState::Idle(State::Up));
    // A push beyond the actuator's limit (45 uN): a table whose profile from down
    // pushes with 60 uN.
    let mut ctrl = controller(&STRONG_PUSH, Mode::OpenLoop, State::Down);
    assert_eq!(
        ctrl.command(State::Center, 0),
        Err(CommandError::ShapedNotPlayable {
            from: State::Down,
            to: State::Center
        })
    );
    assert_eq!(ctrl.state(), ControllerState::Idle(State::Down));
}
