//! Design exploration: what happens to a device when its parameters move.
//!
//! - [`params`]: names for the parameters a study moves (`upper.theta1o_deg`, `a_um` for
//!   both parts of a symmetric design, `youngs_modulus_gpa`, `over_etch_um`), read and
//!   written on a [`Design`](crate::design::Design).
//! - [`map`]: tristability, positions, thresholds and windows over a grid of two
//!   parameters (`dttm map`), drawn as a heat map.
//! - [`variation`]: Monte Carlo over process tolerances (`dttm variation`): distributions
//!   of positions, thresholds and windows, the share of tristable devices, and the
//!   robust windows (the forces that switch every sampled device).
//! - [`calibrate`]: the unknown parameters fitted to a real device's measured stable
//!   positions and thresholds (`dttm calibrate`).
//! - [`png`] (feature `png`, part of `cli`): PNG copies of the SVG figures, rendered by
//!   resvg with a bundled font.
//!
//! Every study analyses many devices with
//! [`analyse_on_grid`](crate::analysis::analyse_on_grid) at
//! [`COARSE_GRID_STEP_UM`](crate::analysis::COARSE_GRID_STEP_UM): the same refinement of
//! roots and extremes as [`analyse`](crate::analysis::analyse), on a grid five times
//! coarser (the tests check that the two agree).
//!
//! With the `parallel` feature (part of `cli`) the devices are analysed on every core with
//! rayon; without it, sequentially. The results are the same either way: every device
//! is analysed on its own, and the Monte Carlo draws each sample from its own stream.

pub mod calibrate;
pub mod map;
pub mod params;
#[cfg(feature = "png")]
pub mod png;
pub mod variation;

/// `f` applied to every item, in order, on every core when the `parallel` feature is on;
/// `progress` is called once after each item (from any thread).
pub(crate) fn par_map<T, R, F>(items: &[T], f: F, progress: &(dyn Fn() + Sync)) -> Vec<R>
where
    T: Sync,
    R: Send,
    F: Fn(&T) -> R + Sync + Send,
{
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        items
            .par_iter()
            .map(|t| {
                let r = f(t);
                progress();
                r
            })
            .collect()
    }
    #[cfg(not(feature = "parallel"))]
    {
        items
            .iter()
            .map(|t| {
                let r = f(t);
                progress();
                r
            })
            .collect()
    }
}
