//! SysTick as a free-running counter of the core clock: on the chip it counts cycles;
//! under QEMU with `-icount shift=0` (one instruction per nanosecond of virtual time) it
//! counts the 168 MHz clock QEMU gives netduinoplus2's core, so one tick is about 5.95
//! instructions; [`instructions_per_tick`] measures that on a loop of known length.
//! (QEMU implements no DWT cycle counter.)

/// Starts SysTick free-running on the processor clock (24 bits, counting down).
pub fn start(syst: &mut cortex_m::peripheral::SYST) {
    syst.disable_interrupt();
    syst.set_clock_source(cortex_m::peripheral::syst::SystClkSource::Core);
    syst.set_reload(0x00FF_FFFF);
    syst.clear_current();
    syst.enable_counter();
}

/// The current count.
#[inline(always)]
pub fn now() -> u32 {
    cortex_m::peripheral::SYST::get_current()
}

/// Ticks from `start` to `end` (the counter counts down and wraps at 24 bits).
#[inline(always)]
pub fn elapsed(start: u32, end: u32) -> u32 {
    start.wrapping_sub(end) & 0x00FF_FFFF
}

/// Instructions per tick, measured on a register-only loop of 10 instructions per
/// iteration (under QEMU's `-icount shift=0`; on the chip: cycles per tick, 1).
#[cfg(feature = "qemu-plant")]
pub fn instructions_per_tick() -> f32 {
    const ITER: u32 = 20_000;
    let t0 = now();
    // SAFETY: a register-only loop.
    unsafe {
        core::arch::asm!(
            "2:",
            "subs {n}, {n}, #1",
            "nop", "nop", "nop", "nop", "nop", "nop", "nop", "nop",
            "bne 2b",
            n = inout(reg) ITER => _,
            options(nostack, nomem),
        );
    }
    let t = elapsed(t0, now());
    if t == 0 {
        return 0.0;
    }
    (10 * ITER) as f32 / t as f32
}
