//! Open loop says what it cannot do: the table carries, per transition, whether open
//! loop can make it (worked out from the dynamics when the table was generated), and
//! `Controller::command` refuses, before anything starts, a command whose route has a
//! leg open loop cannot make. A table without dynamics has no verdict: open loop tries
//! every switch, unverified, as before.
mod common;

use common::limits;
use dttm_core::controller::{
    CommandError, Controller, ControllerConfig, ControllerState, Event, Inputs, Mode,
};
use dttm_core::devices::PAPER_2009;
use dttm_core::table::{DeviceTable, OpenLoopVerdict, State};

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

#[test]
fn the_paper_table_carries_the_verdicts_of_its_dynamics() {
    use OpenLoopVerdict::*;
    let v = |from, to| PAPER_2009.open_loop_verdict(from, to);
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
    let mut ctrl = controller(&PAPER_2009, Mode::OpenLoop, State::Up);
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
    let mut ctrl = controller(&PAPER_2009, Mode::OpenLoop, State::Down);
    assert!(matches!(
        ctrl.command(State::Center, 0),
        Err(CommandError::OpenLoopCannot {
            from: State::Down,
            to: State::Center,
            ..
        })
    ));

    // Center -> up is accepted, started and (assumed) done.
    let mut ctrl = controller(&PAPER_2009, Mode::OpenLoop, State::Center);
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
