//! `hardware::switch_to`: the blocking driver over a `ForceActuator`, an optional
//! `PositionSensor` and an embedded-hal `DelayNs`, with the duties written to mocked
//! PWM channels checked (open loop) and a damped plant behind the traits (closed loop).
mod common;

use std::cell::{Cell, RefCell};
use std::rc::Rc;

use common::*;
use dttm_core::controller::{
    ActuatorLimits, Controller, ControllerConfig, ControllerState, Fault, Mode,
};
use dttm_core::devices::PAPER_2009;
use dttm_core::hardware::{switch_to, CombDrivePair, ForceActuator, NoSensor, PositionSensor};
use dttm_core::table::State;
use embedded_hal::delay::DelayNs;
use embedded_hal_mock::eh1::pwm::{Mock, Transaction as T};

/// A delay that advances a virtual clock (ns) and, if given, integrates a plant.
struct SimDelay {
    clock_ns: Rc<Cell<u64>>,
    world: Option<Rc<RefCell<(Plant, f32)>>>,
}

impl DelayNs for SimDelay {
    fn delay_ns(&mut self, ns: u32) {
        self.clock_ns.set(self.clock_ns.get() + u64::from(ns));
        if let Some(w) = &self.world {
            let mut w = w.borrow_mut();
            let f = w.1;
            w.0.advance(f, ns as f32 / 1000.0);
        }
    }
}

struct PlantActuator {
    world: Rc<RefCell<(Plant, f32)>>,
    limits: ActuatorLimits,
    fail_after: Option<usize>,
    calls: usize,
    last: f32,
}

impl ForceActuator for PlantActuator {
    type Error = &'static str;
    fn set_force_un(&mut self, force_un: f32) -> Result<(), Self::Error> {
        check_force(force_un, &self.limits);
        self.calls += 1;
        self.last = force_un;
        if self.fail_after.is_some_and(|n| self.calls > n) {
            return Err("driver fault");
        }
        self.world.borrow_mut().1 = force_un;
        Ok(())
    }
}

struct PlantSensor {
    world: Rc<RefCell<(Plant, f32)>>,
    fail: bool,
}

impl PositionSensor for PlantSensor {
    type Error = &'static str;
    fn read_um(&mut self) -> Result<f32, Self::Error> {
        if self.fail {
            return Err("no echo");
        }
        Ok(self.world.borrow().0.x_um)
    }
}

const K: f32 = 45.0 / (100.0 * 100.0);

#[test]
fn open_loop_writes_the_planned_duty_then_zero() {
    // Build once to learn the limits and the planned duty.
    let probe = CombDrivePair::new(
        Mock::new(&[T::max_duty_cycle(1000), T::set_duty_cycle(0)]),
        Mock::new(&[T::max_duty_cycle(1000), T::set_duty_cycle(0)]),
        K,
        100.0,
    )
    .unwrap();
    let limits = probe.limits();
    let cfg = ControllerConfig::default_for(&PAPER_2009, limits, Mode::OpenLoop);
    let mut ctrl = Controller::new(&PAPER_2009, cfg, State::Center).unwrap();
    let f = ctrl.planned_force_un(State::Center, State::Up).unwrap();
    let (duty, _) = probe.duties_for(f).unwrap();
    let expected = ((f / K).sqrt() / 100.0 * 1000.0).round() as u16;
    assert_eq!(duty, expected);
    let (mut a, mut b) = probe.release();
    a.done();
    b.done();

    let up = Mock::new(&[
        T::max_duty_cycle(1000),
        T::set_duty_cycle(0),
        T::set_duty_cycle(expected), // hold
        T::set_duty_cycle(0),        // release
        T::set_duty_cycle(0),        // done
    ]);
    let down = Mock::new(&[
        T::max_duty_cycle(1000),
        T::set_duty_cycle(0),
        T::set_duty_cycle(0),
        T::set_duty_cycle(0),
        T::set_duty_cycle(0),
    ]);
    let mut pair = CombDrivePair::new(up, down, K, 100.0).unwrap();
    let clock_ns = Rc::new(Cell::new(0u64));
    let mut delay = SimDelay {
        clock_ns: clock_ns.clone(),
        world: None,
    };
    let c = clock_ns.clone();
    let r = switch_to(
        &mut ctrl,
        &mut pair,
        None::<&mut NoSensor>,
        &mut delay,
        move || c.get() / 1000,
        State::Up,
    );
    assert_eq!(r, Ok(State::Up));
    assert_eq!(
        clock_ns.get() / 1000,
        u64::from(cfg.hold_us + cfg.settle_us)
    );
    let (mut up, mut down) = pair.release();
    up.done();
    down.done();
}

fn closed_rig(
    start: State,
    fail_after: Option<usize>,
    sensor_fails: bool,
) -> (
    Controller,
    PlantActuator,
    PlantSensor,
    SimDelay,
    Rc<Cell<u64>>,
) {
    let cfg = ControllerConfig::default_for(&PAPER_2009, limits(), Mode::ClosedLoop);
    let ctrl = Controller::new(&PAPER_2009, cfg, start).unwrap();
    let world = Rc::new(RefCell::new((Plant::at(start), 0.0f32)));
    let clock_ns = Rc::new(Cell::new(0u64));
    (
        ctrl,
        PlantActuator {
            world: world.clone(),
            limits: limits(),
            fail_after,
            calls: 0,
            last: 0.0,
        },
        PlantSensor {
            world: world.clone(),
            fail: sensor_fails,
        },
        SimDelay {
            clock_ns: clock_ns.clone(),
            world: Some(world),
        },
        clock_ns,
    )
}

#[test]
fn closed_loop_over_a_plant_verifies_each_switch() {
    let (mut ctrl, mut act, mut sensor, mut delay, clock) = closed_rig(State::Center, None, false);
    for target in [State::Up, State::Down, State::Center, State::Up] {
        let c = clock.clone();
        let r = switch_to(
            &mut ctrl,
            &mut act,
            Some(&mut sensor),
            &mut delay,
            move || c.get() / 1000,
            target,
        );
        assert_eq!(r, Ok(target));
        assert_eq!(act.last, 0.0, "released at the end");
        assert_eq!(sensor.world.borrow().0.state(), target);
    }
}

#[test]
fn a_failing_sensor_or_actuator_aborts_and_releases() {
    let (mut ctrl, mut act, mut sensor, mut delay, clock) = closed_rig(State::Center, None, true);
    let c = clock.clone();
    let r = switch_to(
        &mut ctrl,
        &mut act,
        Some(&mut sensor),
        &mut delay,
        move || c.get() / 1000,
        State::Up,
    );
    assert_eq!(r, Err(Fault::SensorFailed));
    assert_eq!(ctrl.state(), ControllerState::Fault(Fault::SensorFailed));
    assert_eq!(act.last, 0.0);

    let (mut ctrl, mut act, mut sensor, mut delay, clock) =
        closed_rig(State::Center, Some(2), false);
    let c = clock.clone();
    let r = switch_to(
        &mut ctrl,
        &mut act,
        Some(&mut sensor),
        &mut delay,
        move || c.get() / 1000,
        State::Up,
    );
    assert_eq!(r, Err(Fault::ActuatorFailed));
    assert_eq!(ctrl.state(), ControllerState::Fault(Fault::ActuatorFailed));
    assert_eq!(act.last, 0.0, "one last try to release");
}

#[test]
fn a_stopped_clock_is_a_fault_not_a_hang() {
    let (mut ctrl, mut act, _, _, _) = closed_rig(State::Center, None, false);
    ctrl = {
        let cfg = ControllerConfig::default_for(&PAPER_2009, limits(), Mode::OpenLoop);
        let _ = ctrl;
        Controller::new(&PAPER_2009, cfg, State::Center).unwrap()
    };
    struct NoDelay;
    impl DelayNs for NoDelay {
        fn delay_ns(&mut self, _: u32) {}
    }
    let r = switch_to(
        &mut ctrl,
        &mut act,
        None::<&mut NoSensor>,
        &mut NoDelay,
        || 7,
        State::Up,
    );
    assert_eq!(r, Err(Fault::ClockStalled));
    assert_eq!(act.last, 0.0);
}
