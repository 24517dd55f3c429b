//! The QEMU image's report (`qemu-plant`): `metric`, `target` and `check` lines over ARM
//! semihosting, and the exit status. A chip without a debugger attached has no
//! semihosting host (the `bkpt` would fault), so none of this is in the chip's image.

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

/// One line, built in a fixed buffer (writes past its end are dropped).
pub struct Line {
    buf: [u8; 160],
    len: usize,
}

impl Line {
    pub const fn new() -> Line {
        Line {
            buf: [0; 160],
            len: 0,
        }
    }

    fn byte(&mut self, b: u8) -> &mut Self {
        if self.len + 2 < self.buf.len() {
            if let Some(slot) = self.buf.get_mut(self.len) {
                *slot = b;
                self.len += 1;
            }
        }
        self
    }

    pub fn s(&mut self, text: &str) -> &mut Self {
        for &b in text.as_bytes() {
            self.byte(b);
        }
        self
    }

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

    /// A number with one decimal (NaN and large values spelled out).
    pub fn f(&mut self, v: f32) -> &mut Self {
        if v.is_nan() {
            return self.s("NaN");
        }
        if v < 0.0 {
            self.byte(b'-');
        }
        let a = if v < 0.0 { -v } else { v };
        if a > 4.0e8 {
            return self.s("inf");
        }
        let tenths = (a * 10.0 + 0.5) as u32;
        self.u(tenths / 10)
            .byte(b'.')
            .byte(b'0' + (tenths % 10) as u8)
    }

    /// Writes the line with a newline to the host and clears it.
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

/// `target NAME VALUE <= LIMIT UNIT met|MISSED` (a missed budget is reported, not failed).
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

pub fn check(name: &str, ok: bool) -> bool {
    Line::new()
        .s("check ")
        .s(name)
        .s(if ok { " ok" } else { " FAIL" })
        .emit();
    ok
}

pub fn note(text: &str) {
    Line::new().s(text).emit();
}

impl core::fmt::Write for Line {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        self.s(s);
        Ok(())
    }
}
