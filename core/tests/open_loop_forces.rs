//! Open loop: every leg's force lies strictly inside its window by the margin (plus half
//! the resolution), within the actuator's limits; a switch ends after hold + settle and is
//! logged as unverified; up <-> down goes through center.
mod common;

use common::{check_force, limits};
use dttm_core::controller::{
    Controller, ControllerConfig, ControllerState, Event, Inputs, Mode, Phase,
};
use dttm_core::devices::PAPER_2009;
use dttm_core::table::{DeviceTable, State};

/// The paper's tables without their dynamics: no open-loop verdicts, so open loop makes
/// (unverified) every switch, the ones back to center too, whose forces these tests
/// check (with the dynamics it refuses those: tests/open_loop_verdicts.rs).
static NO_DYNAMICS: DeviceTable = DeviceTable {
    dynamics: None,
    ..PAPER_2009
};

fn controller(initial: State) -> Controller {
    let mut cfg = ControllerConfig::default_for(&NO_DYNAMICS, limits(), Mode::OpenLoop);
    cfg.limits.resolution_un = 0.4;
    Controller::new(&NO_DYNAMICS, cfg, initial).unwrap()
}

#[test]
fn planned_forces_are_inside_every_window_with_margin() {
    let ctrl = controller(State::Center);
    let cfg = *ctrl.config();
    let keep = cfg.force_margin_un + 0.5 * cfg.limits.resolution_un;
    let mut checked = 0;
    for w in PAPER_2009.windows.iter() {
        let Some(f) = ctrl.planned_force_un(w.from, w.to) else {
            // Only the direct pushes may be absent (Auto goes through center).
            assert!(matches!(
                (w.from, w.to),
                (State::Up, State::Down) | (State::Down, State::Up)
            ));
            continue;
        };
        assert!(w.admits(f), "{f} outside {w:?}");
        if let Some(lo) = w.force_min_un {
            assert!(f - lo >= keep - 1e-4, "{f} too close to {lo} ({w:?})");
        }
        if let Some(hi) = w.force_max_un {
            assert!(hi - f >= keep - 1e-4, "{f} too close to {hi} ({w:?})");
        }
        check_force(f, &cfg.limits);
        checked += 1;
    }
    assert!(checked >= 4);
    // Bounded windows: the middle; unbounded: threshold + margin + half resolution.
    let c_u = PAPER_2009.window(State::Center, State::Up).unwrap();
    let f = ctrl.planned_force_un(State::Center, State::Up).unwrap();
    assert!((f - (c_u.force_min_un.unwrap() + keep)).abs() < 1e-4);
    let u_c = PAPER_2009.window(State::Up, State::Center).unwrap();
    let mid = 0.5 * (u_c.force_min_un.unwrap() + u_c.force_max_un.unwrap());
    let f = ctrl.planned_force_un(State::Up, State::Center).unwrap();
    assert!((f - mid).abs() < 1e-3, "{f} vs {mid}");
}

#[test]
fn a_threshold_near_the_limit_is_capped_by_the_actuator() {
    let mut cfg = ControllerConfig::default_for(&PAPER_2009, limits(), Mode::OpenLoop);
    cfg.limits.max_up_un = 35.07 + cfg.force_margin_un + 0.2;
    let ctrl = Controller::new(&PAPER_2009, cfg, State::Center).unwrap();
    let (weak, strong) = ctrl.force_range_un(State::Center, State::Up).unwrap();
    assert!(strong <= cfg.limits.max_up_un && weak <= strong);
}

/// Run the open-loop command to `target`, checking each step's force against the
/// window of the leg it belongs to; returns the events and the end time.
fn run(ctrl: &mut Controller, now: &mut u64, target: State) -> Vec<Event> {
    let cfg = *ctrl.config();
    let keep = cfg.force_margin_un + 0.5 * cfg.limits.resolution_un;
    let start = *now;
    ctrl.command(target, *now).unwrap();
    loop {
        let out = ctrl.step(*now, Inputs::default());
        let state = ctrl.state();
        check_force(out.force_un, &cfg.limits);
        if out.force_un != 0.0 {
            let ControllerState::Switching { from, to, phase } = state else {
                panic!("force {} while {state:?}", out.force_un);
            };
            assert_eq!(phase, Phase::Driving);
            let w = PAPER_2009.window(from, to).unwrap();
            assert!(w.admits(out.force_un));
            assert!(w
                .force_min_un
                .is_none_or(|lo| out.force_un - lo >= keep - 1e-4));
            assert!(w
                .force_max_un
                .is_none_or(|hi| hi - out.force_un >= keep - 1e-4));
        }
        if let Some(done) = out.done {
            assert_eq!(done, Ok(target));
            break;
        }
        assert!(out.next_step_at_us > *now);
        // Step at the deadline the controller asks for.
        *now = out.next_step_at_us;
        assert!(*now - start < 10_000, "open loop did not end");
    }
    let mut events = Vec::new();
    while let Some(e) = ctrl.pop_event() {
        events.push(e);
    }
    events
}

#[test]
fn every_switch_ends_after_hold_and_settle_unverified() {
    let mut ctrl = controller(State::Center);
    let cfg = *ctrl.config();
    let leg_us = u64::from(cfg.hold_us + cfg.settle_us);
    let mut now = 10;
    for target in [
        State::Up,
        State::Center,
        State::Down,
        State::Center,
        State::Up,
    ] {
        let t0 = now;
        let events = run(&mut ctrl, &mut now, target);
        assert_eq!(now - t0, leg_us, "one leg to {target}");
        assert!(matches!(events.last(), Some(Event::Unverified { state, .. }) if *state == target));
        assert!(!events.iter().any(|e| matches!(e, Event::Verified { .. })));
        assert_eq!(ctrl.state(), ControllerState::Idle(target));
    }
}

#[test]
fn up_to_down_goes_through_center_in_open_loop() {
    let mut ctrl = controller(State::Up);
    assert!(!ctrl.goes_direct());
    let cfg = *ctrl.config();
    let mut now = 0;
    let events = run(&mut ctrl, &mut now, State::Down);
    assert_eq!(now, 2 * u64::from(cfg.hold_us + cfg.settle_us));
    let legs: Vec<_> = events
        .iter()
        .filter_map(|e| match e {
            Event::SwitchStarted { from, to, .. } => Some((*from, *to)),
            _ => None,
        })
        .collect();
    assert_eq!(
        legs,
        [(State::Up, State::Center), (State::Center, State::Down)]
    );
    let unverified = events
        .iter()
        .filter(|e| matches!(e, Event::Unverified { .. }))
        .count();
    assert_eq!(unverified, 2);
}

#[test]
fn a_command_to_the_current_state_ends_at_once_and_busy_is_refused() {
    let mut ctrl = controller(State::Center);
    ctrl.command(State::Center, 5).unwrap();
    let out = ctrl.step(5, Inputs::default());
    assert_eq!(out.force_un, 0.0);
    assert_eq!(out.done, Some(Ok(State::Center)));
    ctrl.command(State::Up, 6).unwrap();
    assert!(ctrl.command(State::Down, 7).is_err());
}
