//! The few floating-point functions the crate needs, in one place so that the backend
//! (today `libm`) can be swapped by a feature without touching their callers. None of
//! them panics; NaN handling is stated per function.

/// Square root; NaN for negative inputs and NaN.
#[inline]
pub(crate) fn sqrtf(x: f32) -> f32 {
    libm::sqrtf(x)
}

/// Absolute value.
#[inline]
pub(crate) fn abs(x: f32) -> f32 {
    libm::fabsf(x)
}

/// The smaller of two numbers; if one is NaN, the other.
#[inline]
pub(crate) fn min(a: f32, b: f32) -> f32 {
    libm::fminf(a, b)
}

/// The larger of two numbers; if one is NaN, the other.
#[inline]
pub(crate) fn max(a: f32, b: f32) -> f32 {
    libm::fmaxf(a, b)
}

/// The larger of two `u32`.
#[inline]
pub(crate) fn max_u32(a: u32, b: u32) -> u32 {
    if a > b {
        a
    } else {
        b
    }
}

/// The larger of two `u8`.
#[inline]
pub(crate) fn max_u8(a: u8, b: u8) -> u8 {
    if a > b {
        a
    } else {
        b
    }
}
