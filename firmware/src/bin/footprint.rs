//! Footprint probe (built, never run): what a minimal firmware that uses dttm-core costs
//! in flash and RAM. It classifies a position, looks up a force and runs the switching
//! controller on values read from memory-mapped "registers". `bare.rs` is the same
//! skeleton without dttm-core; the difference of the two images is dttm-core's share
//! (its code, the paper device's tables and metadata).
#![no_std]
#![no_main]

use cortex_m_rt::entry;
use dttm_core::controller::{ActuatorLimits, Controller, ControllerConfig, Inputs, Mode, Reading};
use dttm_core::devices::PAPER_2009;
use dttm_core::table::State;

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    extern "C" {
        fn dttm_firmware_panic_path_is_reachable() -> !;
    }
    // SAFETY: never linked; see main.rs.
    unsafe { dttm_firmware_panic_path_is_reachable() }
}

const IN: *const u32 = 0x2000_F000 as *const u32;
const OUT: *mut u32 = 0x2000_F100 as *mut u32;

fn input(i: usize) -> u32 {
    // SAFETY: a read of an address in RAM (stands for a peripheral register).
    unsafe { IN.add(i).read_volatile() }
}

fn output(i: usize, v: u32) {
    // SAFETY: a write to an address in RAM (stands for a peripheral register).
    unsafe { OUT.add(i).write_volatile(v) }
}

#[entry]
fn main() -> ! {
    let limits = ActuatorLimits {
        max_up_un: 45.0,
        max_down_un: 45.0,
        resolution_un: 0.2,
    };
    let cfg = ControllerConfig::default_for(&PAPER_2009, limits, Mode::ClosedLoop);
    let Ok(mut ctrl) = Controller::new(&PAPER_2009, cfg, State::Center) else {
        loop {
            output(0, 0xDEAD);
        }
    };
    loop {
        let now = u64::from(input(0));
        let x = f32::from_bits(input(1));
        if input(2) != 0 {
            let target = match input(3) {
                0 => State::Down,
                1 => State::Center,
                _ => State::Up,
            };
            let _ = ctrl.command(target, now);
        }
        let out = ctrl.step(
            now,
            Inputs {
                position: Some(Reading {
                    x_um: x,
                    at_us: now,
                }),
            },
        );
        output(0, out.force_un.to_bits());
        output(1, PAPER_2009.force.force_un(x).unwrap_or(0.0).to_bits());
        output(2, PAPER_2009.classify(x).map_or(9, |s| s as u32));
        while ctrl.pop_event().is_some() {
            output(3, 1);
        }
    }
}
