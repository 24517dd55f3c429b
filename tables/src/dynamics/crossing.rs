//! The center-well crossing ([`Crossing`]): a shuttle released at rest past a point of
//! no return, with no applied force, until it first turns around beyond the center (or,
//! overdamped, comes near it).

use super::{DynamicsError, Integration, Motion, Shuttle, MAX_CROSSING_STEPS};
use crate::curve::{cubic_value, hermite_cubic};

/// A released shuttle's crossing of the center well.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crossing {
    /// Where it was released at rest, um.
    pub release_um: f64,
    /// From the release until it first turns around beyond the center, us.
    pub crossing_us: f64,
    /// Where it turned around (or, overdamped, where it came near the center), um.
    pub turned_at_um: f64,
    /// False for an overdamped shuttle that came near the center without passing it.
    pub passed_center: bool,
    /// True when, past the center, it left the model's range before it turned around
    /// (`crossing_us` is then the time it left, and `turned_at_um` where).
    pub left_range: bool,
    /// Its largest speed on the way, um/us.
    pub peak_speed_um_per_us: f64,
    /// Integration steps taken.
    pub steps: usize,
}

impl Shuttle<'_> {
    /// Released at rest at `release_um`, no applied force: the time until the shuttle
    /// first turns around (v = 0) beyond `center_um`, or, if it never passes the center,
    /// until it comes within `near_um` of it (see the module docs).
    pub fn crossing_from(
        &self,
        release_um: f64,
        center_um: f64,
        near_um: f64,
        integration: Integration,
    ) -> Result<Crossing, DynamicsError> {
        let side = (release_um - center_um).signum();
        let mut s = Motion {
            x_um: release_um,
            v_um_per_us: 0.0,
        };
        let mut t = 0.0;
        let mut passed = false;
        let mut peak_speed: f64 = 0.0;
        // The first time it came within `near_um` (it counts only if it never passes).
        let mut near_at: Option<(f64, f64)> = None;
        let settled_um = 1e-4 * (release_um - center_um).abs();
        for (taken, dt_us) in integration
            .steps(f64::INFINITY)
            .take(MAX_CROSSING_STEPS)
            .enumerate()
        {
            let steps = taken + 1;
            let Some(next) = self.advance(&integration, s, 0.0, dt_us) else {
                if passed {
                    // Flung out of the model's range beyond the center before it turned:
                    // the crossing ends there, a shorter time than the true one, so the
                    // period it allows errs safe.
                    return Ok(Crossing {
                        release_um,
                        crossing_us: t,
                        turned_at_um: s.x_um,
                        passed_center: true,
                        left_range: true,
                        peak_speed_um_per_us: peak_speed,
                        steps,
                    });
                }
                return Err(DynamicsError::Motion(format!(
                    "released at rest at {release_um:+.3} um, the shuttle left the model's \
                         range near {:+.3} um before it crossed the center well",
                    s.x_um
                )));
            };
            peak_speed = peak_speed.max(next.v_um_per_us.abs());
            if !passed && (next.x_um - center_um) * side <= 0.0 {
                passed = true;
            }
            if next.v_um_per_us * side >= 0.0 && t > 0.0 {
                if !passed {
                    return Err(DynamicsError::Motion(format!(
                        "released at rest at {release_um:+.3} um, the shuttle turned back at \
                         {:+.3} um before it reached the center",
                        next.x_um
                    )));
                }
                // v = 0 between the two steps: interpolate linearly in v.
                let dv = s.v_um_per_us - next.v_um_per_us;
                let frac = if dv != 0.0 {
                    (s.v_um_per_us / dv).clamp(0.0, 1.0)
                } else {
                    1.0
                };
                return Ok(Crossing {
                    release_um,
                    crossing_us: t + frac * dt_us,
                    turned_at_um: s.x_um + frac * (next.x_um - s.x_um),
                    passed_center: true,
                    left_range: false,
                    peak_speed_um_per_us: peak_speed,
                    steps,
                });
            }
            if near_at.is_none() && (next.x_um - center_um).abs() <= near_um {
                near_at = Some(came_near(s, next, dt_us, t, center_um, side, near_um));
            }
            // Creeping into the center without passing it: overdamped, it never will.
            if let (false, Some((t_near, x_near))) = (passed, near_at) {
                if (next.x_um - center_um).abs() <= settled_um
                    && next.v_um_per_us.abs() <= 1e-2 * peak_speed
                {
                    return Ok(Crossing {
                        release_um,
                        crossing_us: t_near,
                        turned_at_um: x_near,
                        passed_center: false,
                        left_range: false,
                        peak_speed_um_per_us: peak_speed,
                        steps,
                    });
                }
            }
            s = next;
            t += dt_us;
        }
        Err(DynamicsError::Motion(format!(
            "released at rest at {release_um:+.3} um, the shuttle had not crossed the center \
             well after {t:.0} us ({MAX_CROSSING_STEPS} steps of {:.3e} us, the budget)",
            integration.step_us()
        )))
    }
}

/// Where in the step of `dt_us` from `s` (at `t_us`) to `next` the shuttle came within
/// `near_um` of `center_um` coming from `side`: on the cubic through both ends'
/// positions and velocities (exact to the step's fourth order), bisected; the time and
/// the position then, us and um.
fn came_near(
    s: Motion,
    next: Motion,
    dt_us: f64,
    t_us: f64,
    center_um: f64,
    side: f64,
    near_um: f64,
) -> (f64, f64) {
    let gap = |frac: f64| (hermite_um(s, next, dt_us, frac) - center_um) * side - near_um;
    let frac = if gap(0.0) > 0.0 {
        let (mut lo, mut hi) = (0.0, 1.0);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if gap(mid) > 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        hi
    } else {
        0.0
    };
    (t_us + frac * dt_us, hermite_um(s, next, dt_us, frac))
}

/// The position at `frac` (0..1) of a step of `dt_us` from `a` to `b`: the cubic Hermite
/// through both ends' positions and velocities ([`crate::curve::hermite_cubic`]), um.
fn hermite_um(a: Motion, b: Motion, dt_us: f64, frac: f64) -> f64 {
    let c = hermite_cubic(a.x_um, dt_us * a.v_um_per_us, b.x_um, dt_us * b.v_um_per_us);
    cubic_value(&c, frac)
}

#[cfg(test)]
mod tests {
    use super::super::test_support::paper;
    use super::super::*;
    use std::f64::consts::PI;

    #[test]
    fn a_crossing_flung_out_of_the_range_past_the_center_ends_there() {
        // An undamped quadratic well tabulated only down to -2 um: released at +5 um the
        // shuttle passes the center and would turn at -5 um; it leaves the table at -2
        // um first, at time asin(2/5)/omega past the quarter period.
        let (k, m) = (2.0, 20.0);
        let curve = Curve::from_fn(-2.0, 20.0, 220, |x| (k * x, k));
        let s = Shuttle {
            curve: &curve,
            mass_ng: m,
            damping_un_us_per_um: 0.0,
        };
        let x = s
            .crossing_from(5.0, 0.0, 0.5, Integration::Rk4 { step_us: 0.01 })
            .unwrap();
        assert!(x.left_range && x.passed_center, "{x:?}");
        let omega = (k / m).sqrt();
        let expected = (PI / 2.0 + (2.0f64 / 5.0).asin()) / omega;
        assert!(
            x.crossing_us <= expected && x.crossing_us > expected - 0.02,
            "{x:?} against {expected}"
        );
        assert!(x.turned_at_um > -2.0 && x.turned_at_um < -1.9, "{x:?}");
        // Released beyond the range's other end it fails: it never crossed.
        let short = Curve::from_fn(0.5, 20.0, 200, |x| (k * x, k));
        let s = Shuttle { curve: &short, ..s };
        assert!(s
            .crossing_from(5.0, 0.0, 0.5, Integration::Rk4 { step_us: 0.01 })
            .is_err());
    }

    #[test]
    fn crossing_a_quadratic_well_takes_half_a_period() {
        let (k, m) = (2.0, 20.0);
        let curve = Curve::from_fn(-20.0, 20.0, 400, |x| (k * x, k));
        let omega = (k / m).sqrt();
        for q in [f64::INFINITY, 16.0, 2.0] {
            let c = if q.is_finite() {
                damping_for_quality_factor(k, m, q)
            } else {
                0.0
            };
            let s = Shuttle {
                curve: &curve,
                mass_ng: m,
                damping_un_us_per_um: c,
            };
            let x = s
                .crossing_from(5.0, 0.0, 0.5, Integration::Rk4 { step_us: 0.01 })
                .unwrap();
            // Starting at rest, v ~ e^(-c t / 2m) sin(omega_d t): v = 0 at pi / omega_d.
            let omega_d = omega * (1.0 - 1.0 / (4.0 * q * q)).sqrt();
            let expected = PI / omega_d;
            assert!(
                (x.crossing_us - expected).abs() < 1e-4,
                "Q {q}: crossing {} us, expected {expected}",
                x.crossing_us
            );
            let amp = 5.0 * (-c / (2.0 * m) * expected).exp();
            assert!(
                (x.turned_at_um + amp).abs() < 1e-4,
                "Q {q}: turned at {}, expected {}",
                x.turned_at_um,
                -amp
            );
            assert!(x.passed_center);
        }
        // Overdamped: never passes the center; it arrives near it instead.
        let c = damping_for_quality_factor(k, m, 0.2);
        let s = Shuttle {
            curve: &curve,
            mass_ng: m,
            damping_un_us_per_um: c,
        };
        let x = s
            .crossing_from(5.0, 0.0, 0.5, Integration::Rk4 { step_us: 0.01 })
            .unwrap();
        assert!(!x.passed_center && x.turned_at_um > 0.0 && x.turned_at_um <= 0.5);
        // x(t) = A e^{s1 t} + B e^{s2 t}, at rest at 5: check the time it reaches 0.5.
        let (s1, s2) = {
            let d = (c * c - 4.0 * k * m).sqrt();
            ((-c + d) / (2.0 * m), (-c - d) / (2.0 * m))
        };
        let pos = |t: f64| 5.0 * (s2 * (s1 * t).exp() - s1 * (s2 * t).exp()) / (s2 - s1);
        assert!(pos(x.crossing_us - 0.01) > 0.5 && pos(x.crossing_us + 1e-9) <= 0.5 + 1e-6);
        // Within the step: the time it came within 0.5 um, from the cubic through both
        // ends of the step, to far less than the step.
        assert!(
            (pos(x.crossing_us) - 0.5).abs() < 1e-8,
            "at {} us it is at {} um",
            x.crossing_us,
            pos(x.crossing_us)
        );
    }

    #[test]
    fn halving_the_step_moves_the_crossing_by_little() {
        let (design, device, a) = paper();
        let spec = design.dynamics.unwrap();
        let tri = a.tristable.unwrap();
        let curve = Curve::from_model(&device, a.range_um, CURVE_STEP_UM).unwrap();
        let c = damping_coefficient(&spec, 2.6911);
        let s = Shuttle {
            curve: &curve,
            mass_ng: spec.mass_ng,
            damping_un_us_per_um: c,
        };
        let dt = step_us(&curve, spec.mass_ng, c);
        let release = 0.95 * tri.unstable_high_um;
        let rk4 = |step_us: f64| Integration::Rk4 { step_us };
        let coarse = s.crossing_from(release, 0.0, 1.0, rk4(dt)).unwrap();
        let fine = s.crossing_from(release, 0.0, 1.0, rk4(dt / 4.0)).unwrap();
        assert!(
            (coarse.crossing_us - fine.crossing_us).abs() < 2e-3,
            "{coarse:?} vs {fine:?}"
        );
        // A finer table of the same curve changes it by little too.
        let dense = Curve::from_model(&device, a.range_um, CURVE_STEP_UM / 2.0).unwrap();
        let s2 = Shuttle { curve: &dense, ..s };
        let dense_x = s2.crossing_from(release, 0.0, 1.0, rk4(dt / 4.0)).unwrap();
        assert!(
            (dense_x.crossing_us - fine.crossing_us).abs() < 2e-3,
            "{dense_x:?} vs {fine:?}"
        );
        // With no damping the energy at the turn equals the energy at the release.
        let free = Shuttle {
            damping_un_us_per_um: 0.0,
            ..s
        };
        let x = free
            .crossing_from(release, 0.0, 1.0, rk4(dt / 4.0))
            .unwrap();
        let (e0, e1) = (
            curve.energy_pj(release).unwrap(),
            curve.energy_pj(x.turned_at_um).unwrap(),
        );
        assert!((e0 - e1).abs() < 1e-3 * e0, "{e0} vs {e1} pJ");
    }
}
