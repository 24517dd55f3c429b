//! A Cortex-M4F image (mps2-an386 under QEMU) that runs dttm-core with the paper
//! device's build-time tables, checks it against the host solver, and measures it.
//!
//! It prints `metric NAME VALUE UNIT` and `check NAME ok|FAIL` lines over semihosting and
//! exits with status 1 if any check fails. Instruction counts come from SysTick under
//! `-icount shift=0` (one instruction per nanosecond of virtual time), calibrated on a
//! loop of known length, with the cost of the measuring loop itself subtracted.
//!
//! The panic handler calls a symbol that exists nowhere: if any panic path survives in
//! dttm-core or in this image, the image does not link.
#![no_std]
#![no_main]

mod host;

use core::hint::black_box;
use cortex_m_rt::entry;
use dttm_core::devices::PAPER_2009;
use dttm_core::table::DeviceTable;
use host::{check, metric, metric_u};

mod reference {
    include!(concat!(env!("OUT_DIR"), "/reference.rs"));
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    extern "C" {
        /// Deliberately undefined: a reachable panic is a link error.
        fn dttm_firmware_panic_path_is_reachable() -> !;
    }
    // SAFETY: never linked; the call only exists if a panic path survives optimisation.
    unsafe { dttm_firmware_panic_path_is_reachable() }
}

/// Positions spread over the table's range, in a scrambled order.
static XS: [f32; 256] = {
    let mut xs = [0.0f32; 256];
    let mut i = 0;
    while i < 256 {
        xs[i] = -31.0 + 62.0 * ((i * 97) % 256) as f32 / 256.0;
        i += 1;
    }
    xs
};

const REPEAT: u32 = 4096;

/// Instructions per call of `op`, less the cost of the same loop calling `baseline`.
/// Both are called through `black_box`ed function pointers, so neither is inlined into
/// the loop nor has its table loads hoisted out of it: the difference is what one call
/// of the operation costs inside a function of the firmware, loads of the table included.
fn per_op(ipt: f32, op: fn(&DeviceTable, f32) -> f32, baseline: fn(&DeviceTable, f32) -> f32) -> f32 {
    let run = |f: fn(&DeviceTable, f32) -> f32| {
        let f = black_box(f);
        let dev = black_box(&PAPER_2009);
        let t0 = host::ticks();
        let mut acc = 0.0f32;
        for i in 0..REPEAT {
            acc += f(dev, XS[(i & 255) as usize]);
        }
        let t1 = host::ticks();
        black_box(acc);
        host::elapsed(t0, t1) as f32 * ipt
    };
    let with = run(op);
    let without = run(baseline);
    (with - without) / REPEAT as f32
}

fn baseline(dev: &DeviceTable, x: f32) -> f32 {
    x + dev.peak_force_un
}

fn force_lookup(dev: &DeviceTable, x: f32) -> f32 {
    dev.force.force_un(x).unwrap_or(0.0)
}

fn classification(dev: &DeviceTable, x: f32) -> f32 {
    match dev.classify(x) {
        Ok(s) => s as u8 as f32,
        Err(_) => -1.0,
    }
}

#[entry]
fn main() -> ! {
    host::paint_stack();
    host::timer_start();
    let ipt = host::instructions_per_tick();
    metric("instructions_per_systick_tick", ipt, "instr");
    let mut ok = ipt > 0.0;

    // Table against the host solver's values embedded at build time.
    let dev = black_box(&PAPER_2009);
    let limit = 1e-3 * reference::PEAK_FORCE_UN;
    let mut worst = 0.0f32;
    let mut all_answered = true;
    for &(x, f_solver) in reference::REFERENCE.iter() {
        match dev.force.force_un(x) {
            Ok(f) => {
                let e = (f - f_solver).abs();
                if e > worst {
                    worst = e;
                }
            }
            Err(_) => all_answered = false,
        }
    }
    metric_u("table_reference_points", reference::REFERENCE.len() as u32, "points");
    metric("table_worst_error", worst, "uN");
    metric("table_worst_error_of_peak", 100.0 * worst / reference::PEAK_FORCE_UN, "%");
    ok &= check("table_matches_host_solver", all_answered && worst <= limit);
    ok &= check("table_rejects_nan", dev.force.force_un(f32::NAN).is_err());
    ok &= check("classify_rejects_nan", dev.classify(f32::NAN).is_err());
    ok &= check(
        "classify_states",
        dev.classify(dev.equilibria.up_um) == Ok(dttm_core::table::State::Up)
            && dev.classify(dev.equilibria.down_um) == Ok(dttm_core::table::State::Down)
            && dev.classify(0.0) == Ok(dttm_core::table::State::Center),
    );

    // Costs.
    let lookup = per_op(ipt, force_lookup, baseline);
    metric("instructions_per_force_lookup", lookup, "instr");
    let classify = per_op(ipt, classification, baseline);
    metric("instructions_per_classification", classify, "instr");

    metric_u("table_bytes", dev.force.size_bytes() as u32, "bytes");
    metric_u("static_ram_image", host::static_ram_bytes(), "bytes");
    let stack = host::stack_peak_bytes();
    metric_u("stack_peak", stack, "bytes");
    ok &= check("stack_under_8KiB", stack < 8192);
    ok &= check("all", ok);
    host::exit(ok)
}
