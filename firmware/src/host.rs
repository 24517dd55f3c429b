//! Talking to the emulator: ARM semihosting (write a line, exit with a status), the
//! SysTick timer as an instruction counter (under `-icount shift=0` virtual time advances
//! one nanosecond per instruction), and stack painting.
//!
//! Nothing here can panic: lines are built in a fixed buffer whose writes are bounds
//! checked by `get_mut` and silently truncated.

use core::arch::asm;

#[cfg(not(feature = "defmt"))]
const SYS_WRITE0: u32 = 0x04;
const SYS_EXIT: u32 = 0x18;
const ADP_STOPPED_APPLICATION_EXIT: u32 = 0x20026;
const ADP_STOPPED_RUN_TIME_ERROR: u32 = 0x20023;

/// # Safety
/// `arg` must be what semihosting operation `op` expects.
unsafe fn semihost(op: u32, arg: u32) -> u32 {
    let r: u32;
    asm!("bkpt #0xab", inout("r0") op => r, in("r1") arg, options(nostack));
    r
}

/// Ends the emulation: status 0 when `ok`, else 1.
pub fn exit(ok: bool) -> ! {
    let reason = if ok {
        ADP_STOPPED_APPLICATION_EXIT
    } else {
        ADP_STOPPED_RUN_TIME_ERROR
    };
    loop {
        // SAFETY: on 32-bit ARM, SYS_EXIT takes the reason code itself.
        unsafe {
            semihost(SYS_EXIT, reason);
        }
    }
}

/// One line of output, built in place.
pub struct Line {
    buf: [u8; 160],
    len: usize,
}

impl Line {
    /// An empty line.
    pub const fn new() -> Line {
        Line {
            buf: [0; 160],
            len: 0,
        }
    }

    fn byte(&mut self, b: u8) -> &mut Self {
        // Keep two bytes for the newline and the terminating NUL.
        if self.len + 2 < self.buf.len() {
            if let Some(slot) = self.buf.get_mut(self.len) {
                *slot = b;
                self.len += 1;
            }
        }
        self
    }

    /// Appends text.
    pub fn s(&mut self, text: &str) -> &mut Self {
        for &b in text.as_bytes() {
            self.byte(b);
        }
        self
    }

    /// Appends an unsigned integer.
    pub fn u(&mut self, mut v: u32) -> &mut Self {
        let mut digits = [0u8; 10];
        let mut n = 0;
        loop {
            if let Some(d) = digits.get_mut(n) {
                *d = b'0' + (v % 10) as u8;
            }
            n += 1;
            v /= 10;
            if v == 0 || n >= digits.len() {
                break;
            }
        }
        while n > 0 {
            n -= 1;
            let d = digits.get(n).copied().unwrap_or(b'?');
            self.byte(d);
        }
        self
    }

    /// Appends a number with three decimals (NaN and infinities spelled out).
    pub fn f(&mut self, v: f32) -> &mut Self {
        if v.is_nan() {
            return self.s("NaN");
        }
        if v < 0.0 {
            self.byte(b'-');
        }
        let a = if v < 0.0 { -v } else { v };
        if a > 4.0e6 {
            return self.s("inf");
        }
        let milli = (a * 1000.0 + 0.5) as u32;
        self.u(milli / 1000).byte(b'.');
        let frac = milli % 1000;
        self.byte(b'0' + (frac / 100) as u8);
        self.byte(b'0' + ((frac / 10) % 10) as u8);
        self.byte(b'0' + (frac % 10) as u8)
    }

    /// The defmt mode: prints the line as a defmt frame (text written with SYS_WRITE0
    /// would land in the same semihosting stream as defmt-semihosting's binary frames)
    /// and clears it.
    #[cfg(feature = "defmt")]
    pub fn emit(&mut self) {
        let end = self.len.min(self.buf.len());
        let text = self
            .buf
            .get(..end)
            .and_then(|b| core::str::from_utf8(b).ok());
        defmt::println!("{=str}", text.unwrap_or("(line not UTF-8)"));
        self.len = 0;
    }

    /// Writes the line (with a newline) to the host's standard output and clears it.
    #[cfg(not(feature = "defmt"))]
    pub fn emit(&mut self) {
        let end = self.len.min(self.buf.len() - 2);
        if let Some(nl) = self.buf.get_mut(end) {
            *nl = b'\n';
        }
        if let Some(nul) = self.buf.get_mut(end + 1) {
            *nul = 0;
        }
        // SAFETY: the buffer is NUL-terminated and lives across the call.
        unsafe {
            semihost(SYS_WRITE0, self.buf.as_ptr() as u32);
        }
        self.len = 0;
    }
}

/// Prints `metric NAME VALUE UNIT`.
pub fn metric(name: &str, value: f32, unit: &str) {
    Line::new()
        .s("metric ")
        .s(name)
        .s(" ")
        .f(value)
        .s(" ")
        .s(unit)
        .emit();
}

/// Prints `metric NAME VALUE UNIT` for an integer value.
pub fn metric_u(name: &str, value: u32, unit: &str) {
    Line::new()
        .s("metric ")
        .s(name)
        .s(" ")
        .u(value)
        .s(" ")
        .s(unit)
        .emit();
}

/// Prints `target NAME VALUE <= LIMIT UNIT met|MISSED` for a budget (a missed budget is
/// reported, not a failed check) and returns whether it was met.
pub fn target(name: &str, value: f32, limit: f32, unit: &str) -> bool {
    let met = value <= limit;
    Line::new()
        .s("target ")
        .s(name)
        .s(" ")
        .f(value)
        .s(" <= ")
        .f(limit)
        .s(" ")
        .s(unit)
        .s(if met { " met" } else { " MISSED" })
        .emit();
    met
}

/// Prints `check NAME ok|FAIL` and returns `ok`.
pub fn check(name: &str, ok: bool) -> bool {
    Line::new()
        .s("check ")
        .s(name)
        .s(if ok { " ok" } else { " FAIL" })
        .emit();
    ok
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

/// Ticks elapsed from `start` to `end` (the counter counts down and wraps at 24 bits).
#[inline(always)]
pub fn elapsed(start: u32, end: u32) -> u32 {
    start.wrapping_sub(end) & 0x00FF_FFFF
}

/// Instructions per SysTick tick, measured on a loop of known length.
pub fn instructions_per_tick() -> f32 {
    const ITER: u32 = 20_000;
    let t0 = ticks();
    // SAFETY: a register-only loop: 10 instructions per iteration.
    unsafe {
        asm!(
            "2:",
            "subs {n}, {n}, #1",
            "nop", "nop", "nop", "nop", "nop", "nop", "nop", "nop",
            "bne 2b",
            n = inout(reg) ITER => _,
            options(nostack, nomem),
        );
    }
    let t1 = ticks();
    let t = elapsed(t0, t1);
    if t == 0 {
        return 0.0;
    }
    (10 * ITER) as f32 / t as f32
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
