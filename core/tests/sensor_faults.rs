//! Closed loop: a NaN, implausible, stale or future reading ends the switch in a fault,
//! never a position; the force is released at once and stays within the limits.
mod common;

use common::*;
use dttm_core::controller::{
    Controller, ControllerConfig, ControllerState, Event, Fault, Inputs, Mode, Reading,
};
use dttm_core::devices::PAPER_2009;
use dttm_core::table::State;

fn controller() -> Controller {
    let cfg = ControllerConfig::default_for(&PAPER_2009, limits(), Mode::ClosedLoop);
    Controller::new(&PAPER_2009, cfg, State::Center).unwrap()
}

/// Drive a switch to up with a perfect sensor for `good_steps`, then feed `bad` readings.
fn fault_after(
    good_steps: usize,
    mut bad: impl FnMut(&Plant, u64) -> Inputs,
) -> (Fault, Controller) {
    let mut ctrl = controller();
    let limits = ctrl.config().limits;
    let mut plant = Plant::at(State::Center);
    ctrl.command(State::Up, 100).unwrap();
    for i in 0..10_000 {
        let now = 100 + i as u64 * PERIOD_US;
        let inputs = if i < good_steps {
            perfect(&plant, now)
        } else {
            bad(&plant, now)
        };
        let out = ctrl.step(now, inputs);
        check_force(out.force_un, &limits);
        if let Some(done) = out.done {
            assert_eq!(out.force_un, 0.0, "a fault releases the force");
            let fault = done.expect_err("a bad reading must end in a fault");
            assert_eq!(ctrl.state(), ControllerState::Fault(fault));
            assert!(
                matches!(ctrl.events().back(), Some(Event::Fault { fault: f, .. }) if *f == fault)
            );
            // Further steps command nothing.
            let out = ctrl.step(now + 2, perfect(&plant, now + 2));
            assert_eq!(out.force_un, 0.0);
            assert_eq!(out.done, None);
            return (fault, ctrl);
        }
        assert!(
            i < good_steps + 20,
            "no fault {} steps after the bad readings began",
            i - good_steps
        );
        plant.advance(out.force_un, PERIOD_US as f32);
    }
    unreachable!()
}

fn reading(x_um: f32, at_us: u64) -> Inputs {
    Inputs {
        position: Some(Reading { x_um, at_us }),
    }
}

#[test]
fn nan_is_a_fault_at_once_while_driving_and_while_settling() {
    for good in [1, 2, 4, 30] {
        let (f, _) = fault_after(good, |_, now| reading(f32::NAN, now));
        assert_eq!(f, Fault::SensorNotFinite, "after {good} good steps");
    }
}

#[test]
fn implausible_positions_are_faults() {
    for x in [1.0e3, -60.0, f32::INFINITY, f32::NEG_INFINITY, f32::MAX] {
        let (f, _) = fault_after(2, move |_, now| reading(x, now));
        assert_eq!(f, Fault::SensorOutOfRange, "x = {x}");
    }
}

#[test]
fn no_new_reading_for_longer_than_stale_after_is_a_fault() {
    let (f, ctrl) = fault_after(2, |_, _| Inputs::default());
    assert_eq!(f, Fault::SensorStale);
    assert!(ctrl.config().stale_after_us > 0);
}

#[test]
fn old_time_stamps_are_stale_and_future_ones_refused() {
    let (f, ctrl) = fault_after(3, |p, now| reading(p.x_um, now - 21));
    assert_eq!(ctrl.config().stale_after_us, 20);
    assert_eq!(f, Fault::SensorStale);
    let (f, _) = fault_after(3, |p, now| reading(p.x_um, now + 1));
    assert_eq!(f, Fault::SensorFromFuture);
}

#[test]
fn a_switch_without_any_reading_faults_stale() {
    let mut ctrl = controller();
    ctrl.command(State::Up, 0).unwrap();
    let mut fault = None;
    for now in (0..100).step_by(2) {
        let out = ctrl.step(now, Inputs::default());
        assert_eq!(
            out.force_un, 0.0,
            "no force before the start state is known"
        );
        if let Some(d) = out.done {
            fault = Some((d, now));
            break;
        }
    }
    assert_eq!(fault, Some((Err(Fault::SensorStale), 22)));
}

#[test]
fn after_a_sensor_fault_a_new_closed_loop_command_relocates() {
    let (_, mut ctrl) = fault_after(2, |_, now| reading(f32::NAN, now));
    assert_eq!(ctrl.known_state(), None);
    let mut plant = Plant::at(State::Center);
    rest(&mut plant, &mut 0, 3_000);
    let mut now = 50_000;
    let run = run_with(&mut ctrl, &mut plant, &mut now, State::Up, 20_000, perfect);
    assert_eq!(run.done, Some(Ok(State::Up)));
}

/// A caller whose clock restarts (without a new controller) gets the new readings taken:
/// the old ones, from its old time, are forgotten, not kept as the newest. Here the
/// shuttle rested in center at the old time and rests in up at the new one: the switch
/// to up finds it there and ends without a force, in the idle step that sees the restart
/// and in the switch's own.
#[test]
fn a_clock_that_goes_back_forgets_the_readings_of_its_old_time() {
    for idle_steps_after_restart in [0, 1, 3] {
        let mut ctrl = controller();
        let limits = ctrl.config().limits;
        let center = Plant::at(State::Center);
        for i in 0..10 {
            let now = 1_000_000 + i * PERIOD_US;
            ctrl.step(now, perfect(&center, now));
        }
        let up = Plant::at(State::Up);
        let mut now = 10;
        for _ in 0..idle_steps_after_restart {
            ctrl.step(now, perfect(&up, now));
            now += PERIOD_US;
        }
        ctrl.command(State::Up, now).unwrap();
        let mut done = None;
        for _ in 0..5_000 {
            let out = ctrl.step(now, perfect(&up, now));
            check_force(out.force_un, &limits);
            assert_eq!(
                out.force_un, 0.0,
                "a force at {now} us ({idle_steps_after_restart} idle steps after the restart)"
            );
            now += PERIOD_US;
            if out.done.is_some() {
                done = out.done;
                break;
            }
        }
        assert_eq!(
            done,
            Some(Ok(State::Up)),
            "{idle_steps_after_restart} idle steps"
        );
    }
}
