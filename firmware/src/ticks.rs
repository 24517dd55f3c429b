//! Counting instructions with SysTick, counting down over 24 bits on the core clock:
//! under QEMU's `-icount shift=0` virtual time advances one nanosecond per instruction,
//! so a tick is a fixed number of instructions, measured on a loop of known length.
//! Shared by both images (firmware-stm32 includes this file by path); each reads the
//! counter its own way (`now`), inlined where it times.

/// Ticks from `start` to `end` (the counter counts down and wraps at 24 bits).
#[inline(always)]
pub fn elapsed(start: u32, end: u32) -> u32 {
    start.wrapping_sub(end) & 0x00FF_FFFF
}

/// Instructions per tick, measured on a register-only loop of 10 instructions per
/// iteration (on a chip rather than QEMU: cycles per tick).
#[allow(dead_code)] // firmware-stm32's image for the chip measures nothing
pub fn instructions_per_tick(now: impl Fn() -> u32) -> f32 {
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

/// The cost of reading the counter twice, ticks (the mean of 1 024 pairs): taken out of
/// every count of a timed call.
#[allow(dead_code)] // firmware-stm32's image for the chip measures nothing
pub fn pair_ticks(now: impl Fn() -> u32) -> f32 {
    let mut sum = 0u32;
    for _ in 0..1024 {
        let a = now();
        let b = now();
        sum += elapsed(a, b);
    }
    sum as f32 / 1024.0
}
