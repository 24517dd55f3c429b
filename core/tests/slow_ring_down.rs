//! A device less damped than its table rings down more slowly than the controller's
//! `settle_us` expects: a shuttle still ringing in the basin it should rest in at the end
//! of the wait gets one more `settle_us` instead of a failed try (`NotAtRest`), and the
//! switches verify on the first try.
mod common;

use common::*;
use dttm_core::controller::{Controller, ControllerConfig, Event, Fault, Mode};
use dttm_core::devices::PAPER_2009;
use dttm_core::table::State;

/// The paper's device with Q `q` at center instead of the test plant's 10.
fn plant(s: State, q: f32) -> Plant {
    let mut p = Plant::at(s);
    let k = PAPER_2009.force.stiffness_un_per_um(0.0).unwrap();
    p.c = (k * p.m_ng).sqrt() / q;
    p
}

fn not_at_rest_retries(events: &[Event]) -> usize {
    events
        .iter()
        .filter(|e| {
            matches!(
                e,
                Event::Retry {
                    after: Fault::NotAtRest { .. },
                    ..
                }
            )
        })
        .count()
}

#[test]
fn a_slowly_ringing_shuttle_in_its_target_basin_is_waited_for() {
    // Q 60 at center: ring-down 2 m / c = 327 us, against the paper's 89 us that the
    // default 500 us settle is made for (a 1 um swing needs about 2.6 ring-downs to come
    // within the 0.95 um stillness band, and the band must then hold for 100 us).
    let cfg = ControllerConfig::default_for(&PAPER_2009, limits(), Mode::ClosedLoop);
    let cfg = ControllerConfig {
        period_us: PERIOD_US as u32,
        ..cfg
    };
    let mut ctrl = Controller::new(&PAPER_2009, cfg, State::Center).unwrap();
    let mut p = plant(State::Center, 60.0);
    let mut now = 0;
    let mut verified = 0;
    for (i, target) in [State::Up, State::Center, State::Down, State::Center]
        .into_iter()
        .enumerate()
    {
        let run = run_with(&mut ctrl, &mut p, &mut now, target, 20_000, perfect);
        assert_eq!(run.done, Some(Ok(target)), "switch {i} to {target:?}");
        assert_eq!(p.state(), target, "switch {i}: the plant is elsewhere");
        verified += 1;
        rest(&mut p, &mut now, 3_000);
    }
    let events: Vec<Event> = ctrl.events().iter().copied().collect();
    assert_eq!(
        not_at_rest_retries(&events),
        0,
        "{verified} verified; events {events:?}"
    );
}
