//! Fixed-step integration of a shuttle's motion: classical fourth-order Runge-Kutta for
//! `m x'' + c x' + F(x) = f(t)`, one step at a time.
//!
//! `F` is the force that holds the shuttle at `x` (a device's force curve, uN), `f` the
//! applied force, `m` the mass (ng) and `c` the viscous damping (uN us/um); in um, us,
//! uN and ng there is no conversion factor. The step knows nothing of where `F` comes
//! from: the caller passes it as a function of `x`, which may refuse a position (`None`,
//! e.g. outside a table's range) and so end the step. The dynamics analysis
//! ([`crate::dynamics`]) and the simulator's plant both step with [`rk4_step`].

/// Position and velocity.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Motion {
    /// Displacement, um.
    pub x_um: f64,
    /// Velocity, um/us (= m/s).
    pub v_um_per_us: f64,
}

/// One classical RK4 step of `h_us` from `s` for a mass `mass_ng` with damping
/// `damping_un_us_per_um`, under the applied force sampled at the start, the middle and
/// the end of the step (`f_ext_un`, uN; the two middle stages take the middle sample)
/// and the holding force `force_un(x)` at each stage's position. `None` when
/// `force_un` refuses a stage's position.
#[inline(always)]
pub fn rk4_step(
    s: Motion,
    h_us: f64,
    mass_ng: f64,
    damping_un_us_per_um: f64,
    f_ext_un: [f64; 3],
    mut force_un: impl FnMut(f64) -> Option<f64>,
) -> Option<Motion> {
    let mut accel = |x: f64, v: f64, f: f64| -> Option<f64> {
        Some((f - force_un(x)? - damping_un_us_per_um * v) / mass_ng)
    };
    let (x, v, h) = (s.x_um, s.v_um_per_us, h_us);
    let a1 = accel(x, v, f_ext_un[0])?;
    let (x2, v2) = (x + 0.5 * h * v, v + 0.5 * h * a1);
    let a2 = accel(x2, v2, f_ext_un[1])?;
    let (x3, v3) = (x + 0.5 * h * v2, v + 0.5 * h * a2);
    let a3 = accel(x3, v3, f_ext_un[1])?;
    let (x4, v4) = (x + h * v3, v + h * a3);
    let a4 = accel(x4, v4, f_ext_un[2])?;
    Some(Motion {
        x_um: x + h / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4),
        v_um_per_us: v + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_step_of_a_linear_oscillator_is_fourth_order() {
        // m x'' + c x' + k x = 0 from rest at 1: one step against the closed form.
        let (k, m, c): (f64, f64, f64) = (2.0, 1.0, 0.1);
        let exact = |t: f64| {
            let (a, w) = (c / (2.0 * m), (k / m - c * c / (4.0 * m * m)).sqrt());
            (-a * t).exp() * ((w * t).cos() + a / w * (w * t).sin())
        };
        let err = |h: f64| {
            let s = Motion {
                x_um: 1.0,
                v_um_per_us: 0.0,
            };
            let next = rk4_step(s, h, m, c, [0.0; 3], |x| Some(k * x)).unwrap();
            (next.x_um - exact(h)).abs()
        };
        // Local error O(h^5): halving the step cuts it about 32-fold.
        let ratio = err(0.1) / err(0.05);
        assert!(ratio > 25.0 && ratio < 40.0, "ratio {ratio}");
        assert!(err(0.05) < 1e-8, "{}", err(0.05));
    }

    #[test]
    fn a_refused_stage_ends_the_step() {
        let s = Motion {
            x_um: 0.9,
            v_um_per_us: 10.0,
        };
        let inside = |x: f64| (x <= 1.0).then_some(x);
        assert_eq!(rk4_step(s, 0.1, 1.0, 0.0, [0.0; 3], inside), None);
        assert!(rk4_step(s, 0.001, 1.0, 0.0, [0.0; 3], inside).is_some());
    }
}
