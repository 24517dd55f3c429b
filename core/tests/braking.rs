//! Closed-loop braking: in the Q = 10 plant, up -> center driven by a step of force and
//! released at the point of no return alone runs on through center into down on every
//! try (and the retries end in a fault); with the default ramp and braking it verifies on
//! the first try. The brake never
//! exceeds 80 % of the threshold that would pull the target state away.
mod common;

use common::*;
use dttm_core::controller::{Controller, ControllerConfig, Event, Fault, Mode};
use dttm_core::devices::PAPER_2009;
use dttm_core::table::State;

fn up_to_center(gain: f32, ramp_us: u32) -> (Run, Vec<Event>, Plant) {
    let mut cfg = ControllerConfig::default_for(&PAPER_2009, limits(), Mode::ClosedLoop);
    cfg.brake_gain_un_us_per_um = gain;
    cfg.ramp_us = ramp_us;
    let mut ctrl = Controller::new(&PAPER_2009, cfg, State::Up).unwrap();
    let mut plant = Plant::at(State::Up);
    let mut now = 0;
    let run = run_with(
        &mut ctrl,
        &mut plant,
        &mut now,
        State::Center,
        50_000,
        perfect,
    );
    let events = ctrl.events().iter().copied().collect();
    (run, events, plant)
}

#[test]
fn a_step_without_braking_up_to_center_overshoots_into_down() {
    let (run, events, _) = up_to_center(0.0, 0);
    // It never ends verified in center: the overshoot carries the shuttle into down
    // (a retry after `WrongState { found: Down }`) or on beyond the plausible range.
    assert!(matches!(run.done, Some(Err(_))), "{:?}", run.done);
    let first_trouble = events.iter().find_map(|e| match e {
        Event::Retry { after, .. } => Some(*after),
        Event::Fault { fault, .. } => Some(*fault),
        _ => None,
    });
    assert!(
        matches!(
            first_trouble,
            Some(Fault::WrongState {
                expected: State::Center,
                found: State::Down
            }) | Some(Fault::SensorOutOfRange)
        ),
        "{first_trouble:?}"
    );
}

#[test]
fn with_braking_up_to_center_verifies_first_time() {
    let d = ControllerConfig::default_for(&PAPER_2009, limits(), Mode::ClosedLoop);
    let (run, events, plant) = up_to_center(d.brake_gain_un_us_per_um, d.ramp_us);
    assert_eq!(run.done, Some(Ok(State::Center)));
    assert_eq!(plant.state(), State::Center);
    assert!(!events.iter().any(|e| matches!(e, Event::Retry { .. })));
    // After the release, the forces are brakes: up (against the overshoot towards down)
    // or down, never more than 80 % of the 35.07 uN that would pull center away.
    let release_at = events
        .iter()
        .find_map(|e| match e {
            Event::PointOfNoReturn { at_us, .. } => Some(*at_us),
            _ => None,
        })
        .unwrap();
    let brakes: Vec<f32> = run
        .forces
        .iter()
        .filter(|(t, f)| *t > release_at && *f != 0.0)
        .map(|(_, f)| *f)
        .collect();
    assert!(!brakes.is_empty(), "no braking");
    let cap = 0.8 * 35.07 + 1e-3;
    assert!(brakes.iter().all(|f| f.abs() <= cap), "{brakes:?}");
    assert!(
        brakes.iter().any(|f| *f > 0.0),
        "never braked the overshoot"
    );
}

#[test]
fn braking_gains_from_one_to_six_all_verify_every_basic_switch() {
    for gain in [1.0, 2.0, 3.0, 6.0] {
        for (from, to) in [
            (State::Center, State::Up),
            (State::Up, State::Center),
            (State::Center, State::Down),
            (State::Down, State::Center),
        ] {
            let mut cfg = ControllerConfig::default_for(&PAPER_2009, limits(), Mode::ClosedLoop);
            cfg.brake_gain_un_us_per_um = gain;
            let mut ctrl = Controller::new(&PAPER_2009, cfg, from).unwrap();
            let mut plant = Plant::at(from);
            let mut now = 0;
            let run = run_with(&mut ctrl, &mut plant, &mut now, to, 50_000, perfect);
            assert_eq!(run.done, Some(Ok(to)), "gain {gain}, {from} -> {to}");
        }
    }
}
