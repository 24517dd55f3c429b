//! The interrupt step and the service (docs/firmware.md): `step` is `isr_step` followed
//! by `service`; a firmware that runs the service late (many samples after the interrupt
//! left work) still switches, every switch verified, with nothing lost from the log; and
//! while a request waits, the interrupt holds the force released.
mod common;

use common::*;
use dttm_core::controller::{Controller, ControllerConfig, Event, Inputs, Mode, Outputs};
use dttm_core::devices::PAPER_2009;
use dttm_core::table::State;

const SEQUENCE: [State; 4] = [State::Up, State::Down, State::Center, State::Up];

fn controller() -> Controller {
    let cfg = ControllerConfig::default_for(&PAPER_2009, limits(), Mode::ClosedLoop);
    Controller::new(&PAPER_2009, cfg, State::Center).unwrap()
}

/// The interrupt step and, when it left work, the service at the same time: the
/// outputs `step` gives, and whether the service had work.
fn split_step(ctrl: &mut Controller, now: u64, inputs: Inputs) -> (Outputs, bool) {
    let out = ctrl.isr_step(now, inputs);
    if !ctrl.needs_service() {
        return (out, false);
    }
    let out = match ctrl.service(now) {
        Some(done) => {
            assert!(out.done.is_none(), "an outcome reported twice");
            Outputs {
                force_un: 0.0,
                done: Some(done),
                next_step_at_us: u64::MAX,
            }
        }
        None => out,
    };
    (out, true)
}

#[test]
fn step_is_the_interrupt_step_then_the_service() {
    let (mut a, mut b) = (controller(), controller());
    let (mut pa, mut pb) = (Plant::at(State::Center), Plant::at(State::Center));
    let mut now = 1_000;
    let mut serviced = 0;
    for target in SEQUENCE {
        a.command(target, now).unwrap();
        b.command(target, now).unwrap();
        let end = now + 20_000;
        let mut done = None;
        while now < end && done.is_none() {
            let oa = a.step(now, perfect(&pa, now));
            let (ob, had_work) = split_step(&mut b, now, perfect(&pb, now));
            serviced += usize::from(had_work);
            assert_eq!(oa, ob, "at {now} us");
            pa.advance(oa.force_un, PERIOD_US as f32);
            pb.advance(ob.force_un, PERIOD_US as f32);
            now += PERIOD_US;
            done = oa.done;
        }
        assert_eq!(done, Some(Ok(target)));
    }
    assert!(serviced > 0, "the interrupt step never left work");
    let ea: Vec<Event> = core::iter::from_fn(|| a.pop_event()).collect();
    let eb: Vec<Event> = core::iter::from_fn(|| b.pop_event()).collect();
    assert_eq!(ea, eb);
    assert_eq!(a.learned(), b.learned());
}

/// The service every `every` samples only: a main loop busy with other work.
fn late_service_sequence(every: u64) -> Vec<Event> {
    let mut ctrl = controller();
    let limits = ctrl.config().limits;
    let mut plant = Plant::at(State::Center);
    let mut now = 1_000;
    let mut events = Vec::new();
    let mut held = 0;
    for target in SEQUENCE {
        ctrl.command(target, now).unwrap();
        let end = now + 40_000;
        let mut done = None;
        let mut k = 0u64;
        while now < end && done.is_none() {
            let waiting = ctrl.needs_service();
            let out = ctrl.isr_step(now, perfect(&plant, now));
            check_force(out.force_un, &limits);
            if waiting && !ctrl.needs_service() {
                panic!("a request vanished without the service");
            }
            if ctrl.needs_service() && out.force_un == 0.0 {
                held += 1;
            }
            done = out.done;
            k += 1;
            if k % every == 0 {
                if let Some(d) = ctrl.service(now) {
                    assert!(done.is_none(), "an outcome reported twice");
                    done = Some(d);
                }
                while let Some(e) = ctrl.pop_event() {
                    events.push(e);
                }
            }
            plant.advance(out.force_un, PERIOD_US as f32);
            now += PERIOD_US;
        }
        assert_eq!(
            done,
            Some(Ok(target)),
            "late service ({every} samples): {events:#?}"
        );
        assert_eq!(plant.state(), target);
        // The outcome came from the service or the interrupt; what is left to log, the
        // next call logs.
        ctrl.service(now);
        while let Some(e) = ctrl.pop_event() {
            events.push(e);
        }
        assert!(!ctrl.needs_service());
    }
    assert!(held > 0, "no request ever waited");
    assert_eq!(ctrl.events_dropped(), 0);
    events
}

#[test]
fn a_late_service_still_switches_and_loses_no_event() {
    for every in [1, 7, 50, 400] {
        let events = late_service_sequence(every);
        // Each leg logs its start, its release at the point of no return and its
        // verification, in that order (up -> down goes through center: five legs).
        let mut legs = 0;
        let mut open: Option<(bool, bool)> = None;
        for e in &events {
            match e {
                Event::SwitchStarted { .. } => open = Some((true, false)),
                Event::PointOfNoReturn { .. } => {
                    if let Some(o) = &mut open {
                        o.1 = true;
                    }
                }
                Event::Verified { .. } => {
                    if open == Some((true, true)) {
                        legs += 1;
                    }
                    open = None;
                }
                _ => {}
            }
        }
        assert!(
            legs >= 5,
            "service every {every}: {legs} legs logged whole: {events:#?}"
        );
        // Times never go back in the log.
        let times: Vec<u64> = events
            .iter()
            .filter_map(|e| match e {
                Event::SwitchStarted { at_us, .. }
                | Event::PointOfNoReturn { at_us, .. }
                | Event::Verified { at_us, .. } => Some(*at_us),
                _ => None,
            })
            .collect();
        assert!(times.windows(2).all(|w| w[0] <= w[1]), "{times:?}");
    }
}

#[test]
fn a_waiting_request_holds_the_force_released_and_still_checks_readings() {
    let mut ctrl = controller();
    let mut plant = Plant::at(State::Center);
    let mut now = 1_000;
    ctrl.command(State::Up, now).unwrap();
    // The first reading: a request to locate the shuttle, which no service takes.
    let out = ctrl.isr_step(now, perfect(&plant, now));
    assert!(ctrl.needs_service());
    assert_eq!(out.force_un, 0.0);
    for _ in 0..200 {
        now += PERIOD_US;
        plant.advance(0.0, PERIOD_US as f32);
        let out = ctrl.isr_step(now, perfect(&plant, now));
        assert_eq!(out.force_un, 0.0);
        assert!(out.done.is_none());
        assert!(ctrl.needs_service());
    }
    // A bad reading while the request waits ends the switch at once, from the interrupt.
    now += PERIOD_US;
    let bad = Inputs {
        position: Some(dttm_core::controller::Reading {
            x_um: f32::NAN,
            at_us: now,
        }),
    };
    let out = ctrl.isr_step(now, bad);
    assert_eq!(
        out.done,
        Some(Err(dttm_core::controller::Fault::SensorNotFinite))
    );
    // Logged by the service (or the next main-loop call), once.
    assert_eq!(ctrl.service(now), None);
    let faults = core::iter::from_fn(|| ctrl.pop_event())
        .filter(|e| matches!(e, Event::Fault { .. }))
        .count();
    assert_eq!(faults, 1);
}
