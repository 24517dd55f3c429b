//! The QEMU image's report (`qemu-plant`): `metric`, `target` and `check` lines over ARM
//! semihosting, and the exit status. The lines are `firmware/`'s (`firmware/src/report.rs`,
//! included by path as `crate::lines`: the same format in both images, no crate
//! dependency between them); they leave over semihosting's `SYS_WRITE0`. A chip without
//! a debugger attached has no semihosting host (the `bkpt` would fault), so none of this
//! is in the chip's image.

pub use crate::lines::{check, exit, metric, metric_u, target, Line};

impl Line {
    /// Writes the line with a newline to the host and clears it.
    pub fn emit(&mut self) {
        self.write_semihosting();
    }
}

/// Prints `text` as a line of its own.
pub fn note(text: &str) {
    Line::new().s(text).emit();
}
