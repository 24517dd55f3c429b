//! Talking to the emulator: how the report's lines leave (`crate::report`, shared with
//! firmware-stm32), the SysTick timer as an instruction counter (under `-icount
//! shift=0` virtual time advances one nanosecond per instruction), and stack painting.

use core::arch::asm;

pub use crate::report::{check, exit, metric, metric_u, target, Line};

impl Line {
    /// The defmt mode: prints the line as a defmt frame (text written with SYS_WRITE0
    /// would land in the same semihosting stream as defmt-semihosting's binary frames)
    /// and clears it.
    #[cfg(feature = "defmt")]
    pub fn emit(&mut self) {
        defmt::println!("{=str}", self.text().unwrap_or("(line not UTF-8)"));
        self.clear();
    }

    /// Writes the line (with a newline) to the host's standard output and clears it.
    #[cfg(not(feature = "defmt"))]
    pub fn emit(&mut self) {
        self.write_semihosting();
    }
}

const SYST_CSR: *mut u32 = 0xE000_E010 as *mut u32;
const SYST_RVR: *mut u32 = 0xE000_E014 as *mut u32;
const SYST_CVR: *mut u32 = 0xE000_E018 as *mut u32;

/// Starts SysTick free-running on the processor clock (24 bits, counting down).
pub fn timer_start() {
    // SAFETY: SysTick's registers exist on every Cortex-M4.
    unsafe {
        SYST_RVR.write_volatile(0x00FF_FFFF);
        SYST_CVR.write_volatile(0);
        SYST_CSR.write_volatile(0b101);
    }
}

/// The current SysTick count.
#[inline(always)]
pub fn ticks() -> u32 {
    // SAFETY: a read of SysTick's current value register.
    unsafe { SYST_CVR.read_volatile() }
}

pub use crate::ticks::elapsed;

/// Instructions per SysTick tick, measured on a loop of known length.
pub fn instructions_per_tick() -> f32 {
    crate::ticks::instructions_per_tick(ticks)
}

/// The cost of reading the timer twice, ticks: taken out of every step's count.
pub fn pair_ticks() -> f32 {
    crate::ticks::pair_ticks(ticks)
}

extern "C" {
    static mut __sheap: u32;
    static _stack_start: u32;
}

const PAINT: u32 = 0x5AA5_C33C;

fn sp() -> u32 {
    let sp: u32;
    // SAFETY: reads the stack pointer.
    unsafe { asm!("mov {}, sp", out(reg) sp, options(nomem, nostack)) };
    sp
}

/// Fills the unused stack (from the end of static RAM up to just below the current
/// stack pointer) with a pattern.
pub fn paint_stack() {
    // SAFETY: the region between the end of .bss/.uninit and the live stack is unused.
    unsafe {
        let mut p = core::ptr::addr_of_mut!(__sheap);
        let stop = (sp() - 64) as *mut u32;
        while p < stop {
            p.write_volatile(PAINT);
            p = p.add(1);
        }
    }
}

/// The deepest stack use since [`paint_stack`], bytes.
pub fn stack_peak_bytes() -> u32 {
    // SAFETY: reads the region painted by `paint_stack`.
    unsafe {
        let top = core::ptr::addr_of!(_stack_start) as u32;
        let mut p = core::ptr::addr_of!(__sheap) as *const u32;
        while (p as u32) < top && p.read_volatile() == PAINT {
            p = p.add(1);
        }
        top - p as u32
    }
}

/// Static RAM of the image (.data + .bss + .uninit), bytes.
pub fn static_ram_bytes() -> u32 {
    extern "C" {
        static __sdata: u32;
    }
    // Only the linker symbols' addresses are taken: no unsafe needed.
    core::ptr::addr_of!(__sheap) as u32 - core::ptr::addr_of!(__sdata) as u32
}
