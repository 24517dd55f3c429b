//! Two-stage Radau IIA (order 3, L-stable, stiffly accurate) for a strongly overdamped
//! shuttle ([`super::Integration::RadauIia`]).

use super::{Motion, Shuttle};

/// Newton iterations of one Radau IIA step before it is split in two.
const RADAU_NEWTON_ITERATIONS: usize = 12;

/// How many times a Radau IIA step whose Newton iteration fails is halved before the
/// step is given up (the shuttle then left the curve's range).
const RADAU_MAX_SPLITS: u32 = 6;

impl Shuttle<'_> {
    /// One two-stage Radau IIA step of `dt_us` under the constant applied force
    /// `f_ext_un` (split in halves, up to 6 times, where its Newton
    /// iteration does not converge); `None` when the shuttle leaves the curve's range.
    pub fn implicit_step(&self, s: Motion, f_ext_un: f64, dt_us: f64) -> Option<Motion> {
        self.radau_split(s, f_ext_un, dt_us, RADAU_MAX_SPLITS)
    }

    fn radau_split(&self, s: Motion, f: f64, h: f64, splits: u32) -> Option<Motion> {
        if let Some(next) = self.radau(s, f, h) {
            return Some(next);
        }
        if splits == 0 {
            return None;
        }
        let mid = self.radau_split(s, f, 0.5 * h, splits - 1)?;
        self.radau_split(mid, f, 0.5 * h, splits - 1)
    }

    /// Radau IIA with two stages at `h/3` and `h`, A = [[5/12, -1/12], [3/4, 1/4]]. With
    /// the stage displacements `d = X - x` the stage velocities are `V = A^-1 d / h`, and
    /// the stages' equations of motion `m A^-1 (V - v) / h = f - F(X) - c V` become two
    /// equations in `d`:
    /// `m/h^2 A^-2 d + c/h A^-1 d - (m v / h) A^-1 1 + F(x + d) - f = 0`, with
    /// `A^-1 = [[3/2, 1/2], [-9/2, 5/2]]`, `A^-2 = [[0, 2], [-18, 4]]`, `A^-1 1 = [2, -2]`,
    /// solved by Newton on the curve's own stiffness. Stiffly accurate: the step ends at
    /// the second stage.
    fn radau(&self, s: Motion, f: f64, h: f64) -> Option<Motion> {
        let (m, c) = (self.mass_ng, self.damping_un_us_per_um);
        let (p, q, mv) = (m / (h * h), c / h, m * s.v_um_per_us / h);
        let x = s.x_um;
        let mut d = [h * s.v_um_per_us / 3.0, h * s.v_um_per_us];
        let tol = 1e-12 * (1.0 + x.abs());
        for _ in 0..RADAU_NEWTON_ITERATIONS {
            let (f1, k1) = self.curve.force_and_stiffness(x + d[0])?;
            let (f2, k2) = self.curve.force_and_stiffness(x + d[1])?;
            let r1 = p * (2.0 * d[1]) + q * (1.5 * d[0] + 0.5 * d[1]) - 2.0 * mv + f1 - f;
            let r2 =
                p * (-18.0 * d[0] + 4.0 * d[1]) + q * (-4.5 * d[0] + 2.5 * d[1]) + 2.0 * mv + f2
                    - f;
            let (j11, j12) = (1.5 * q + k1, 2.0 * p + 0.5 * q);
            let (j21, j22) = (-18.0 * p - 4.5 * q, 4.0 * p + 2.5 * q + k2);
            let det = j11 * j22 - j12 * j21;
            if !(det.is_finite() && det != 0.0) {
                return None;
            }
            let e1 = (-r1 * j22 + r2 * j12) / det;
            let e2 = (-r2 * j11 + r1 * j21) / det;
            if !(e1.is_finite() && e2.is_finite()) {
                return None;
            }
            d[0] += e1;
            d[1] += e2;
            if e1.abs().max(e2.abs()) <= tol {
                let next = Motion {
                    x_um: x + d[1],
                    v_um_per_us: (-4.5 * d[0] + 2.5 * d[1]) / h,
                };
                return self.curve.contains(next.x_um).then_some(next);
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_support::paper;
    use super::super::*;

    /// x(t) of `m x'' + c x' + k x = 0` released at rest at `x0`, overdamped: the two
    /// real roots of `m s^2 + c s + k`.
    fn overdamped_closed_form(k: f64, m: f64, c: f64, x0: f64) -> impl Fn(f64) -> f64 {
        let d = (c * c - 4.0 * k * m).sqrt();
        // The slow root without cancellation: 2k / (c + d).
        let (s1, s2) = (-2.0 * k / (c + d), (-c - d) / (2.0 * m));
        move |t: f64| x0 * (s2 * (s1 * t).exp() - s1 * (s2 * t).exp()) / (s2 - s1)
    }

    #[test]
    fn a_strongly_overdamped_shuttle_is_integrated_implicitly_and_exactly() {
        // The slowest corner of the accepted ranges: 1 ng, c = 100 uN us/um, Q = 0.014.
        let (k, m, c) = (2.0, 1.0, 100.0);
        let curve = Curve::from_fn(-20.0, 20.0, 400, |x| (k * x, k));
        let integration = Integration::for_shuttle(&curve, m, c);
        let Integration::RadauIia {
            step_us: step,
            first_step_us,
        } = integration
        else {
            panic!("RK4 for 1 ng and c = 100: {integration:?}")
        };
        // RK4 would be held to a tenth of m/c; Radau IIA follows the creep, |k| / c.
        assert_eq!(first_step_us, step_us(&curve, m, c));
        assert!((step - 0.02 * c / k).abs() < 1e-3 * step, "{step}");
        let s = Shuttle {
            curve: &curve,
            mass_ng: m,
            damping_un_us_per_um: c,
        };
        // Every step from rest, against the closed form (the velocity's relaxation in
        // the first 0.05 us included).
        let exact = overdamped_closed_form(k, m, c, 5.0);
        let mut state = Motion {
            x_um: 5.0,
            v_um_per_us: 0.0,
        };
        let mut t = 0.0;
        let mut worst: f64 = 0.0;
        for dt in integration.steps(200.0) {
            state = s.implicit_step(state, 0.0, dt).unwrap();
            t += dt;
            worst = worst.max((state.x_um - exact(t)).abs());
        }
        assert!((t - 200.0).abs() < 1e-9, "the steps cover the stretch: {t}");
        // Order 3 at 2 % of the creep time: 2e-6 of the release distance.
        assert!(worst < 1e-5, "worst position error {worst} um");
        // The crossing (never past center: within 0.5 um of it) against the closed form.
        let x = s.crossing_from(5.0, 0.0, 0.5, integration).unwrap();
        assert!(
            !x.passed_center && (x.turned_at_um - 0.5).abs() < 1e-9,
            "{x:?}"
        );
        let (mut lo, mut hi) = (0.0, 1e4);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if exact(mid) > 0.5 {
                lo = mid
            } else {
                hi = mid
            }
        }
        assert!(
            (x.crossing_us - lo).abs() < 1e-4,
            "crossing {} us, closed form {lo} us",
            x.crossing_us
        );
        // About 250 steps where RK4 at m/c / 10 takes 50 000 per 50 us.
        assert!(x.steps < 1_000, "{} steps", x.steps);
    }

    #[test]
    fn the_implicit_integration_agrees_with_rk4_on_the_paper_curve() {
        // The paper's curve with the slowest [dynamics] corner: Radau IIA at its step
        // against RK4 at a tenth of m/c (0.001 us), which takes 140 times as many steps.
        let (_, device, a) = paper();
        let tri = a.tristable.unwrap();
        let curve = Curve::from_model(&device, a.range_um, CURVE_STEP_UM).unwrap();
        let (m, c) = (1.0, 100.0);
        let s = Shuttle {
            curve: &curve,
            mass_ng: m,
            damping_un_us_per_um: c,
        };
        let implicit = Integration::for_shuttle(&curve, m, c);
        assert!(
            matches!(implicit, Integration::RadauIia { step_us, .. } if step_us > 0.1),
            "{implicit:?}"
        );
        let rk4 = Integration::Rk4 {
            step_us: step_us(&curve, m, c),
        };
        let release = 0.95 * tri.unstable_high_um;
        let near = NEAR_FRACTION * tri.unstable_high_um;
        let (xi, xr) = (
            s.crossing_from(release, 0.0, near, implicit).unwrap(),
            s.crossing_from(release, 0.0, near, rk4).unwrap(),
        );
        assert!(
            (xi.crossing_us - xr.crossing_us).abs() < 1e-3,
            "Radau IIA {xi:?}\nRK4 {xr:?}"
        );
        assert!(
            xr.steps > 100 * xi.steps,
            "{} vs {} steps",
            xr.steps,
            xi.steps
        );
        // Held forces (a short hold: RK4 is slow here) across the up -> center window
        // and beyond it end alike, and where they are at the end of the hold agrees.
        for f in [-20.0, -27.0, -31.0, -40.0] {
            let (hi, hr) = (
                s.hold_and_release(&tri, State::Up, f, 20.0, implicit),
                s.hold_and_release(&tri, State::Up, f, 20.0, rk4),
            );
            assert_eq!(hi.ending, hr.ending, "{f} uN: {hi:?} vs {hr:?}");
            assert_eq!(
                hi.far_barrier_spare_pj.is_some(),
                hr.far_barrier_spare_pj.is_some(),
                "{f} uN"
            );
            let at_end = |integration: Integration| {
                let mut st = Motion {
                    x_um: tri.position_um(State::Up),
                    v_um_per_us: 0.0,
                };
                for dt in integration.steps(20.0) {
                    st = s.advance(&integration, st, f, dt).unwrap();
                }
                st
            };
            let (ei, er) = (at_end(implicit), at_end(rk4));
            assert!(
                (ei.x_um - er.x_um).abs() < 1e-4 && (ei.v_um_per_us - er.v_um_per_us).abs() < 1e-4,
                "{f} uN after 20 us: Radau IIA {ei:?}, RK4 {er:?}"
            );
        }
    }
}
