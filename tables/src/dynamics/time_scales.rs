//! The time scales of a shuttle's small motions: quality factor, natural frequency,
//! ring-down and settling times, the rate an integrator has to follow, and RK4's step.

use super::{Curve, MAX_STEP_US, SETTLE_FRACTION};
use crate::design::{Damping, DynamicsSpec};

/// Quality factor of small oscillations where the stiffness is `k_un_per_um`:
/// `sqrt(k m) / c`.
pub fn quality_factor(k_un_per_um: f64, mass_ng: f64, damping_un_us_per_um: f64) -> f64 {
    (k_un_per_um * mass_ng).sqrt() / damping_un_us_per_um
}

/// The damping coefficient that gives quality factor `q` where the stiffness is
/// `k_un_per_um`: `sqrt(k m) / Q`, uN us/um.
pub fn damping_for_quality_factor(k_un_per_um: f64, mass_ng: f64, q: f64) -> f64 {
    (k_un_per_um * mass_ng).sqrt() / q
}

/// The damping coefficient of a `[dynamics]` table, uN us/um: given, or from its Q at
/// the center state, whose stiffness is `k_center_un_per_um`.
pub fn damping_coefficient(spec: &DynamicsSpec, k_center_un_per_um: f64) -> f64 {
    match spec.damping {
        Damping::Coefficient(c) => c,
        Damping::QualityFactor(q) => {
            damping_for_quality_factor(k_center_un_per_um, spec.mass_ng, q)
        }
    }
}

/// Undamped natural frequency `sqrt(k/m) / 2 pi`, kHz (sqrt(uN/um / ng) is rad/us).
pub fn natural_frequency_khz(k_un_per_um: f64, mass_ng: f64) -> f64 {
    (k_un_per_um / mass_ng).sqrt() / (2.0 * std::f64::consts::PI) * 1e3
}

/// The amplitude's 1/e time, us: `2 m / c` when underdamped (Q > 1/2); for an
/// overdamped state, the 1/e time of its slow mode, `2 m / (c - sqrt(c^2 - 4 k m))`.
pub fn ring_down_us(k_un_per_um: f64, mass_ng: f64, damping_un_us_per_um: f64) -> f64 {
    let (k, m, c) = (k_un_per_um, mass_ng, damping_un_us_per_um);
    let disc = c * c - 4.0 * k * m;
    if disc <= 0.0 {
        2.0 * m / c
    } else {
        // c - sqrt(c^2 - 4km) loses digits when 4km << c^2: use 4km / (c + sqrt(..)).
        let slow_rate = 4.0 * k * m / (c + disc.sqrt()) / (2.0 * m);
        1.0 / slow_rate
    }
}

/// The time for the amplitude to fall to [`SETTLE_FRACTION`] (1 %) of what it was, us:
/// `ln(100)` ring-down times.
pub fn settle_us(k_un_per_um: f64, mass_ng: f64, damping_un_us_per_um: f64) -> f64 {
    ring_down_us(k_un_per_um, mass_ng, damping_un_us_per_um) * (1.0 / SETTLE_FRACTION).ln()
}

/// The RK4 integration step for a shuttle on a curve, us: 2 % of `1 / omega` at the
/// curve's stiffest point (RK4 is accurate far below its stability limit of 2.8), a
/// tenth of the damping time `m / c`, and at most [`MAX_STEP_US`].
pub fn step_us(curve: &Curve, mass_ng: f64, damping_un_us_per_um: f64) -> f64 {
    oscillation_step_us(curve, mass_ng).min(0.1 * mass_ng / damping_un_us_per_um)
}

/// RK4's step without the damping limit: `0.02 / omega` at the stiffest point, at most
/// [`MAX_STEP_US`].
pub(super) fn oscillation_step_us(curve: &Curve, mass_ng: f64) -> f64 {
    let omega_max = (curve.max_abs_stiffness_un_per_um() / mass_ng).sqrt();
    let mut dt = MAX_STEP_US;
    if omega_max > 0.0 {
        dt = dt.min(0.02 / omega_max);
    }
    dt
}

/// The rate of the motion an integrator has to follow where the stiffness is `k`, 1/us:
/// `|k| / (c/2 + sqrt(c^2/4 + |k| m))`. Underdamped that is about `omega = sqrt(k/m)`;
/// strongly overdamped, the slow root `|k| / c` of `m s^2 + c s + k = 0` (the creep,
/// and at an unstable point its growth). The fast root, `c / m`, is the velocity's
/// relaxation, which an L-stable integrator damps without following it.
pub fn motion_rate_per_us(k_un_per_um: f64, mass_ng: f64, damping_un_us_per_um: f64) -> f64 {
    let (k, c) = (k_un_per_um.abs(), damping_un_us_per_um);
    k / (0.5 * c + (0.25 * c * c + k * mass_ng).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    use std::f64::consts::PI;

    #[test]
    fn formulas_agree_with_their_definitions() {
        let (k, m) = (2.6911, 20.0);
        // f = sqrt(k/m) / 2 pi: 2.6911 N/m on 20e-12 kg is 58.38 kHz.
        let f_si = (k / 20e-12_f64).sqrt() / (2.0 * PI) / 1e3;
        assert!((natural_frequency_khz(k, m) - f_si).abs() < 1e-9 * f_si);
        // Q from c and back.
        for q in [0.3, 0.5, 1.0, 16.0, 300.0] {
            let c = damping_for_quality_factor(k, m, q);
            assert!((quality_factor(k, m, c) - q).abs() < 1e-12 * q, "Q {q}");
        }
        // The simulator's Couette damping gives Q 16.3 at center.
        assert!((quality_factor(k, m, 0.45) - 16.3).abs() < 0.05);
        // Underdamped: 2m/c; settling to 1 % is ln 100 of those.
        assert!((ring_down_us(k, m, 0.45) - 2.0 * m / 0.45).abs() < 1e-12);
        assert!((settle_us(k, m, 0.45) / ring_down_us(k, m, 0.45) - 100f64.ln()).abs() < 1e-12);
        // Overdamped: the slow root of m s^2 + c s + k = 0.
        let c = 50.0;
        let slow = (-c + (c * c - 4.0 * k * m).sqrt()) / (2.0 * m);
        assert!((ring_down_us(k, m, c) + 1.0 / slow).abs() < 1e-9 / slow.abs());
    }
}
