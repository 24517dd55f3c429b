//! How the motion is integrated ([`Integration`]): RK4 at a fixed step, or Radau IIA for
//! a strongly overdamped shuttle, and the steps of a stretch of motion.

use super::time_scales::{motion_rate_per_us, oscillation_step_us, step_us};
use super::{Curve, Motion, Shuttle};

/// How the motion is integrated: the scheme and its step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Integration {
    /// Classical fourth-order Runge-Kutta at a fixed step ([`step_us`]): every design but
    /// the strongly overdamped ones.
    Rk4 {
        /// The step, us.
        step_us: f64,
    },
    /// Two-stage Radau IIA (order 3, L-stable, stiffly accurate; one 2 x 2 Newton
    /// iteration per step) for a strongly overdamped shuttle, where RK4's step would be
    /// set by the damping time `m / c` (its stability limit), far below the time scales
    /// of the motion. Its step is 2 % of `1 / rate` at the curve's stiffest point
    /// ([`motion_rate_per_us`]), independent of `m / c`. After every abrupt change (a
    /// release, a force switched on or off) the steps start at `first_step_us` (a tenth
    /// of `m / c`, RK4's step, so that the velocity's relaxation is followed too) and
    /// double up to `step_us`.
    RadauIia {
        /// The largest step, us.
        step_us: f64,
        /// The first step after an abrupt change, us.
        first_step_us: f64,
    },
}

/// Radau IIA is used where its step is at least this many times RK4's (where RK4 would
/// be held to a tenth of `m / c` for stability, not accuracy).
const IMPLICIT_GAIN: f64 = 4.0;

impl Integration {
    /// The scheme and step for a shuttle of mass `mass_ng` and damping
    /// `damping_un_us_per_um` on `curve`: RK4 at [`step_us`] unless its step is set by
    /// the damping time and Radau IIA's step is more than 4 times longer.
    pub fn for_shuttle(curve: &Curve, mass_ng: f64, damping_un_us_per_um: f64) -> Integration {
        let rk4 = step_us(curve, mass_ng, damping_un_us_per_um);
        let rate = motion_rate_per_us(
            curve.max_abs_stiffness_un_per_um(),
            mass_ng,
            damping_un_us_per_um,
        );
        let implicit = 0.02 / rate;
        if rk4 < oscillation_step_us(curve, mass_ng) && implicit > IMPLICIT_GAIN * rk4 {
            Integration::RadauIia {
                step_us: implicit,
                first_step_us: rk4,
            }
        } else {
            Integration::Rk4 { step_us: rk4 }
        }
    }

    /// The same scheme with its (largest) step `factor` times longer.
    pub fn stretched(self, factor: f64) -> Integration {
        match self {
            Integration::Rk4 { step_us } => Integration::Rk4 {
                step_us: step_us * factor,
            },
            Integration::RadauIia {
                step_us,
                first_step_us,
            } => Integration::RadauIia {
                step_us: step_us * factor,
                first_step_us,
            },
        }
    }

    /// The (largest) step, us.
    pub fn step_us(&self) -> f64 {
        match *self {
            Integration::Rk4 { step_us } | Integration::RadauIia { step_us, .. } => step_us,
        }
    }

    /// The scheme's name, for reports.
    pub fn scheme(&self) -> &'static str {
        match self {
            Integration::Rk4 { .. } => "RK4",
            Integration::RadauIia { .. } => "Radau IIA",
        }
    }

    /// The steps of a stretch of motion of `duration_us` that starts at an abrupt change
    /// (infinite: as many as the caller takes). RK4: `round(duration / step)` steps, at
    /// least one; Radau IIA: the ramp from the first step, then the largest, the last
    /// one ending the stretch exactly.
    pub(super) fn steps(&self, duration_us: f64) -> Steps {
        match *self {
            Integration::Rk4 { step_us } => Steps::Fixed {
                step_us,
                left: (duration_us / step_us).round().max(1.0) as usize,
            },
            Integration::RadauIia {
                step_us,
                first_step_us,
            } => Steps::Ramp {
                next_us: first_step_us.min(step_us),
                step_us,
                left_us: duration_us,
            },
        }
    }
}

/// The step sizes of one stretch of motion ([`Integration::steps`]).
#[derive(Debug, Clone)]
pub(super) enum Steps {
    Fixed {
        step_us: f64,
        left: usize,
    },
    Ramp {
        next_us: f64,
        step_us: f64,
        left_us: f64,
    },
}

impl Iterator for Steps {
    type Item = f64;
    fn next(&mut self) -> Option<f64> {
        match self {
            Steps::Fixed { step_us, left } => {
                if *left == 0 {
                    return None;
                }
                *left -= 1;
                Some(*step_us)
            }
            Steps::Ramp {
                next_us,
                step_us,
                left_us,
            } => {
                if left_us.is_nan() || *left_us <= 0.0 {
                    return None;
                }
                let mut dt = *next_us;
                // The last step takes what is left rather than leave a sliver.
                if *left_us - dt < 0.5 * dt {
                    dt = *left_us;
                }
                *left_us -= dt;
                *next_us = (2.0 * *next_us).min(*step_us);
                Some(dt)
            }
        }
    }
}

impl Shuttle<'_> {
    /// One step of `dt_us` of `integration`'s scheme; `None` when the shuttle leaves the
    /// curve's range.
    #[inline]
    pub(super) fn advance(
        &self,
        integration: &Integration,
        s: Motion,
        f_ext_un: f64,
        dt_us: f64,
    ) -> Option<Motion> {
        match integration {
            Integration::Rk4 { .. } => self.step(s, f_ext_un, dt_us),
            Integration::RadauIia { .. } => self.implicit_step(s, f_ext_un, dt_us),
        }
    }
}
