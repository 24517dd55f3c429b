//! The few floating-point functions the crate needs, in one place so that the backend of
//! the transcendental ones can be chosen by a feature without touching their callers.
//! None of them panics; NaN handling is stated per function.
//!
//! Backends (cargo features of dttm-core; see the crate docs):
//!
//! - `libm` (default): the correctly rounded square root of the `libm` crate (in
//!   software on a Cortex-M4F: `libm` has no arm32 hardware path).
//! - `micromath`: `micromath`'s bit-level approximation (a few instructions, a relative
//!   error of up to about 6 %: a comb-drive duty then comes out up to about 6 % off, its
//!   force up to about 12 %). With both features, `micromath` is used, so that a
//!   dependent can opt in although another part of its build keeps the default; with
//!   neither, the crate does not build.
//!
//! Only [`sqrtf`] and [`BACKEND`] are public, so that a firmware can measure the backend
//! it was built with; `abs`, `min` and `max` are exact in any backend and written here.

#[cfg(not(any(feature = "libm", feature = "micromath")))]
compile_error!(
    "dttm-core needs a math backend: enable the feature `libm` (the default) or `micromath`"
);

// Stand-ins so that a build without a backend stops at the message above alone.
/// No backend: the crate does not build (the `compile_error!` above says why).
#[cfg(not(any(feature = "libm", feature = "micromath")))]
pub const BACKEND: &str = "none";
#[cfg(not(any(feature = "libm", feature = "micromath")))]
fn backend_sqrtf(x: f32) -> f32 {
    x
}

/// The name of the math backend this build uses: `"libm"` or `"micromath"`.
#[cfg(feature = "micromath")]
pub const BACKEND: &str = "micromath";
/// The name of the math backend this build uses: `"libm"` or `"micromath"`.
#[cfg(all(feature = "libm", not(feature = "micromath")))]
pub const BACKEND: &str = "libm";

/// The square root the crate uses, from the selected backend: NaN for negative inputs
/// and NaN, +0 and -0 for themselves, infinity for infinity (in every backend); for
/// other inputs, correctly rounded with `libm`, within about 6 % with `micromath`.
#[inline]
pub fn sqrtf(x: f32) -> f32 {
    backend_sqrtf(x)
}

#[cfg(all(feature = "libm", not(feature = "micromath")))]
#[inline(always)]
fn backend_sqrtf(x: f32) -> f32 {
    libm::sqrtf(x)
}

#[cfg(feature = "micromath")]
#[inline(always)]
fn backend_sqrtf(x: f32) -> f32 {
    // micromath's approximation maps 0 to about 1e-19 and infinity to about 2e19: the
    // special values are answered here, the rest by micromath.
    // One unsigned compare: the bits of positive finite non-zero numbers (subnormals
    // included) are 1 ..= 0x7f7f_ffff.
    if x.to_bits().wrapping_sub(1) < 0x7f7f_ffff {
        micromath::F32(x).sqrt().0
    } else if x == 0.0 || x == f32::INFINITY {
        x
    } else {
        f32::NAN
    }
}

/// Absolute value (NaN stays NaN).
#[inline]
pub(crate) fn abs(x: f32) -> f32 {
    f32::from_bits(x.to_bits() & 0x7fff_ffff)
}

/// The smaller of two numbers; if one is NaN, the other.
#[inline]
pub(crate) fn min(a: f32, b: f32) -> f32 {
    if a.is_nan() || b < a {
        b
    } else {
        a
    }
}

/// The larger of two numbers; if one is NaN, the other.
#[inline]
pub(crate) fn max(a: f32, b: f32) -> f32 {
    if a.is_nan() || b > a {
        b
    } else {
        a
    }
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

/// The smaller of two `u32`.
#[inline]
pub(crate) fn min_u32(a: u32, b: u32) -> u32 {
    if a < b {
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
