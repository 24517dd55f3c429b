//! The report lines both QEMU images print over ARM semihosting (`metric NAME VALUE
//! UNIT`, `target NAME VALUE <= LIMIT UNIT met|MISSED`, `check NAME ok|FAIL`) and the
//! exit with a status. One file for both: `firmware/` declares it as a module, and
//! `firmware-stm32/` includes the same file by path (`#[path]`), so neither crate
//! depends on the other. Each image says how a line leaves (`Line::emit`, in its own
//! module): over semihosting's `SYS_WRITE0` ([`Line::write_semihosting`]), or, in
//! `firmware/`'s defmt mode, as a defmt frame.
//!
//! Nothing here can panic: lines are built in a fixed buffer whose writes are bounds
//! checked by `get_mut` and silently truncated.

const SYS_WRITE0: u32 = 0x04;
const SYS_EXIT: u32 = 0x18;
const ADP_STOPPED_APPLICATION_EXIT: u32 = 0x20026;
const ADP_STOPPED_RUN_TIME_ERROR: u32 = 0x20023;

/// # Safety
/// `arg` must be what semihosting operation `op` expects.
unsafe fn semihost(op: u32, arg: u32) -> u32 {
    let r: u32;
    core::arch::asm!("bkpt #0xab", inout("r0") op => r, in("r1") arg, options(nostack));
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

    /// The text of the line so far (`None` if it is not UTF-8).
    #[allow(dead_code)] // the defmt mode's `emit` reads it; the others write the bytes
    pub fn text(&self) -> Option<&str> {
        let end = self.len.min(self.buf.len());
        self.buf
            .get(..end)
            .and_then(|b| core::str::from_utf8(b).ok())
    }

    /// Clears the line.
    #[allow(dead_code)] // the defmt mode's `emit` clears it; `write_semihosting` does
    pub fn clear(&mut self) {
        self.len = 0;
    }

    /// Writes the line (with a newline) to the host's standard output over
    /// semihosting's `SYS_WRITE0` and clears it.
    #[allow(dead_code)] // firmware/'s defmt mode prints through defmt instead
    pub fn write_semihosting(&mut self) {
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

impl core::fmt::Write for Line {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        self.s(s);
        Ok(())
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
