//! Closed loop with a shuttle that does not move: each try times out without passing the
//! point of no return, the force is stepped up within the window (never beyond the
//! limits), and after `max_tries` the switch ends in `TriesExhausted`.
mod common;

use common::*;
use dttm_core::controller::{Controller, ControllerConfig, Event, Fault, Mode};
use dttm_core::devices::PAPER_2009;
use dttm_core::table::State;

#[test]
fn a_stuck_shuttle_is_retried_with_more_force_then_faulted() {
    for max_tries in [1u8, 3, 5] {
        let mut cfg = ControllerConfig::default_for(&PAPER_2009, limits(), Mode::ClosedLoop);
        cfg.max_tries = max_tries;
        let mut ctrl = Controller::new(&PAPER_2009, cfg, State::Center).unwrap();
        let mut plant = Plant::at(State::Center);
        plant.stuck = true;
        let mut now = 0;
        let run = run_with(&mut ctrl, &mut plant, &mut now, State::Up, 100_000, perfect);
        assert_eq!(
            run.done,
            Some(Err(Fault::TriesExhausted {
                target: State::Up,
                found: State::Center,
                tries: max_tries
            }))
        );
        let events: Vec<Event> = ctrl.events().iter().copied().collect();
        let starts: Vec<f32> = events
            .iter()
            .filter_map(|e| match e {
                Event::SwitchStarted { force_un, .. } => Some(*force_un),
                _ => None,
            })
            .collect();
        assert_eq!(starts.len(), usize::from(max_tries), "{events:#?}");
        let retries: Vec<_> = events
            .iter()
            .filter_map(|e| match e {
                Event::Retry { try_no, after, .. } => Some((*try_no, *after)),
                _ => None,
            })
            .collect();
        assert_eq!(retries.len(), usize::from(max_tries) - 1);
        for (i, (try_no, after)) in retries.iter().enumerate() {
            assert_eq!(usize::from(*try_no), i + 2);
            assert_eq!(
                *after,
                Fault::NoProgress {
                    from: State::Center,
                    to: State::Up
                }
            );
        }
        // Stepped up within the window: strictly rising, above the threshold, within reach.
        let threshold = PAPER_2009
            .window(State::Center, State::Up)
            .unwrap()
            .force_min_un
            .unwrap();
        for pair in starts.windows(2) {
            assert!(pair[1] > pair[0], "{starts:?}");
        }
        for f in &starts {
            assert!(*f > threshold + cfg.force_margin_un && *f <= cfg.limits.max_up_un);
        }
        assert!(run.max_abs_force_un <= cfg.limits.max_up_un);
        // The whole thing took about max_tries * (timeout + settle).
        let per_try = u64::from(cfg.timeout_us + cfg.settle_us / 5);
        assert!(now <= u64::from(max_tries) * (u64::from(cfg.timeout_us + cfg.settle_us) + 10));
        assert!(now >= u64::from(max_tries) * per_try);
    }
}

#[test]
fn a_stuck_bounded_window_steps_towards_its_strong_edge() {
    let cfg = ControllerConfig::default_for(&PAPER_2009, limits(), Mode::ClosedLoop);
    let mut ctrl = Controller::new(&PAPER_2009, cfg, State::Up).unwrap();
    let mut plant = Plant::at(State::Up);
    plant.stuck = true;
    let mut now = 0;
    let run = run_with(
        &mut ctrl,
        &mut plant,
        &mut now,
        State::Center,
        100_000,
        perfect,
    );
    assert!(matches!(run.done, Some(Err(Fault::TriesExhausted { .. }))));
    let w = PAPER_2009.window(State::Up, State::Center).unwrap();
    let (weak, strong) = ctrl.force_range_un(State::Up, State::Center).unwrap();
    let starts: Vec<f32> = ctrl
        .events()
        .iter()
        .filter_map(|e| match e {
            Event::SwitchStarted { force_un, .. } => Some(*force_un),
            _ => None,
        })
        .collect();
    assert_eq!(starts.len(), 3);
    for f in &starts {
        assert!(w.admits(*f));
        assert!(*f <= weak && *f >= strong, "{f} outside [{strong}, {weak}]");
    }
    assert!(starts[1] < starts[0] && starts[2] < starts[1], "{starts:?}");
}
