//! Closed loop over a damped (Q = 10) shuttle: center -> up -> down -> center -> up
//! ends verified at each step, within the tolerance of the stable point, with the
//! force inside the limits at every step.
mod common;

use common::*;
use dttm_core::controller::{Controller, ControllerConfig, Event, Mode, Route};
use dttm_core::devices::PAPER_2009;
use dttm_core::table::State;

fn sequence(route: Route, brake: bool) -> (Vec<Event>, Plant) {
    let mut cfg = ControllerConfig::default_for(&PAPER_2009, limits(), Mode::ClosedLoop);
    cfg.route = route;
    if !brake {
        cfg.brake_gain_un_us_per_um = 0.0;
    }
    let mut ctrl = Controller::new(&PAPER_2009, cfg, State::Center).unwrap();
    let mut plant = Plant::at(State::Center);
    let mut now = 1_000;
    let mut events = Vec::new();
    for target in [State::Up, State::Down, State::Center, State::Up] {
        let run = run_with(&mut ctrl, &mut plant, &mut now, target, 20_000, perfect);
        while let Some(e) = ctrl.pop_event() {
            events.push(e);
        }
        assert_eq!(
            run.done,
            Some(Ok(target)),
            "switch to {target} did not end verified: {events:#?}"
        );
        assert_eq!(plant.state(), target);
        let xs = PAPER_2009.equilibria.position_um(target);
        assert!(
            (plant.x_um - xs).abs() <= 2.0 * cfg.verify_tolerance_um,
            "ended at {} um, stable point {xs}",
            plant.x_um
        );
        assert!(matches!(
            events.iter().rev().find(|e| matches!(e, Event::Verified { .. })),
            Some(Event::Verified { state, .. }) if *state == target
        ));
        rest(&mut plant, &mut now, 2_000);
        assert_eq!(plant.state(), target, "did not stay in {target}");
    }
    (events, plant)
}

#[test]
fn center_up_down_center_up_verified_with_braking() {
    let (events, _) = sequence(Route::Auto, true);
    assert!(events
        .iter()
        .any(|e| matches!(e, Event::PointOfNoReturn { .. })));
    // With braking, no try fails.
    let retries = events
        .iter()
        .filter(|e| matches!(e, Event::Retry { .. }))
        .count();
    assert_eq!(retries, 0, "{events:#?}");
    assert!(!events.iter().any(|e| matches!(e, Event::Unverified { .. })));
}

#[test]
fn through_center_route_makes_two_legs() {
    let (events, _) = sequence(Route::ThroughCenter, true);
    let legs: Vec<(State, State)> = events
        .iter()
        .filter_map(|e| match e {
            Event::SwitchStarted { from, to, .. } => Some((*from, *to)),
            _ => None,
        })
        .collect();
    assert!(legs.contains(&(State::Up, State::Center)));
    assert!(legs.contains(&(State::Center, State::Down)));
    assert!(!legs.contains(&(State::Up, State::Down)));
}

#[test]
fn auto_route_goes_through_center() {
    let cfg = ControllerConfig::default_for(&PAPER_2009, limits(), Mode::ClosedLoop);
    let ctrl = Controller::new(&PAPER_2009, cfg, State::Center).unwrap();
    assert!(!ctrl.goes_direct());
    let (events, _) = sequence(Route::Auto, true);
    assert!(!events.iter().any(|e| matches!(
        e,
        Event::SwitchStarted {
            from: State::Up,
            to: State::Down,
            ..
        }
    )));
}
