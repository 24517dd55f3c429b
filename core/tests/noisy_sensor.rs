//! Closed loop with a noisy sensor (uniform +/-0.1 um, fixed seed): every basic switch
//! still ends verified in the right state.
mod common;

use common::*;
use dttm_core::controller::{Controller, ControllerConfig, Inputs, Mode, Reading};
use dttm_core::devices::PAPER_2009;
use dttm_core::table::State;

#[test]
fn noise_of_a_tenth_of_a_micron_does_not_break_switching() {
    let cfg = ControllerConfig::default_for(&PAPER_2009, limits(), Mode::ClosedLoop);
    let mut ctrl = Controller::new(&PAPER_2009, cfg, State::Center).unwrap();
    let mut plant = Plant::at(State::Center);
    let mut now = 0;
    let mut seed: u32 = 0x1234_5678;
    let mut noisy = move |p: &Plant, t: u64| {
        seed ^= seed << 13;
        seed ^= seed >> 17;
        seed ^= seed << 5;
        let u = seed as f32 / u32::MAX as f32 - 0.5;
        Inputs {
            position: Some(Reading {
                x_um: p.x_um + 0.2 * u,
                at_us: t,
            }),
        }
    };
    for target in [
        State::Up,
        State::Center,
        State::Down,
        State::Center,
        State::Up,
    ] {
        let run = run_with(&mut ctrl, &mut plant, &mut now, target, 50_000, &mut noisy);
        assert_eq!(run.done, Some(Ok(target)));
        rest(&mut plant, &mut now, 2_000);
        assert_eq!(plant.state(), target);
    }
}
