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

pub use crate::ticks::elapsed;

/// Instructions per tick (under QEMU's `-icount shift=0`; on the chip: cycles per tick, 1).
#[cfg(feature = "qemu-plant")]
pub fn instructions_per_tick() -> f32 {
    crate::ticks::instructions_per_tick(now)
}

/// The cost of reading SysTick twice, ticks.
#[cfg(feature = "qemu-plant")]
pub fn pair_ticks() -> f32 {
    crate::ticks::pair_ticks(now)
}
