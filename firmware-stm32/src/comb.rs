//! The comb drives and their amplifiers: the constants that the chip's drives
//! (`io::Drives`) and the in-image plant (`plant`, which reads the force back from the
//! PWM registers) share, kept in one place so that neither module imports the other for
//! them.

/// Comb-drive constant of the whole device, uN/V^2: `k VMAX_V^2` = 45 uN each way.
pub const COMB_K_UN_PER_V2: f32 = 0.0045;
/// The high-voltage amplifier's full-scale output, V (at full duty).
pub const VMAX_V: f32 = 100.0;
/// Duty steps of each PWM channel: TIM3's auto-reload + 1. At the chip's 84 MHz APB1
/// timer clock that is a 500 kHz PWM (one PWM period within each 2 us control period).
pub const PWM_STEPS: u32 = 168;
