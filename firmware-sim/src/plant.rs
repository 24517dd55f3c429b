//! The shuttle's dynamics: `m x'' + c x' + F_device(x) = f_actuator + f_disturbance`.
//!
//! # Units
//!
//! Lengths in um, time in us, force in uN, mass in ng, energy in pJ. These are
//! consistent with no conversion factor:
//! `1 ng * 1 um/us^2 = 1e-12 kg * 1e6 m/s^2 = 1e-6 N = 1 uN`, and
//! `1 ng * (1 um/us)^2 = 1e-12 kg * 1 (m/s)^2 = 1e-12 J = 1 pJ = 1 uN * 1 um`.
//! Stiffness in uN/um equals N/m; damping in uN*us/um is 1e-6 N*s/m.
//!
//! # Default parameters and why they are plausible
//!
//! - Mass 20 ng ([`PlantParams::DEFAULT_MASS_NG`]). A solid polysilicon plate of
//!   300 x 30 x 4.5 um (2330 kg/m^3 = 2.33e-3 ng/um^3) is 94 ng; real shuttles are
//!   perforated with release holes, and the beams and comb fingers add part of their
//!   mass: docs/switching.md says 10-50 ng. With the paper's center stiffness of
//!   2.69 uN/um this gives omega_0 = sqrt(k/m) = 0.367 rad/us,
//!   f_0 = 58 kHz ("tens of kHz").
//! - Damping 0.45 uN*us/um ([`PlantParams::couette_damping`]): Couette flow under the
//!   structure, c = mu A / g with air mu = 1.8e-5 Pa*s, A = 0.05 mm^2, g = 2 um gives
//!   c = 4.5e-7 N*s/m. At the center Q = sqrt(k m) / c = 16; in the up and down states
//!   (k = 0.73 uN/um) Q = 8.5: "of order 10", underdamped, a step overshoots.
//!
//! - Travel stops at +/-30 um, restitution 0.5 ([`PlantParams::DEFAULT_STOP_UM`]). Not
//!   in the paper. Beyond the up state the modelled curve barely rises (2.8 uN at 30 um,
//!   6.4 uN at 60 um), so without a stop a held force above the 35 uN threshold flings the
//!   shuttle tens of um away, where neither the model nor the comb drives (whose fingers
//!   bottom out after a stroke of this order) mean anything. A stop at 1.4 times the
//!   stable position, inside the sensor's range, is what a layout provides; the energy
//!   at 30 um (76.6 pJ) is far below the up basin's barrier (202 pJ at u+), so a shuttle
//!   resting on the stop returns to the up state. `stop_um: None` gives free travel.
//!
//! # Integrator and its step
//!
//! Classical fourth-order Runge-Kutta with a fixed step, default
//! [`DEFAULT_DT_US`] = 0.025 us. Two scales bound the step:
//!
//! - the fastest oscillation: the largest |dF/dx| of the paper's device on the travelled
//!   range is 12.6 uN/um near x = +/-2 um (and -10.9 uN/um at the unstable points), so
//!   omega_max = sqrt(12.6 / 20) = 0.79 rad/us and omega_max * dt = 0.02 (RK4 is stable
//!   up to 2.8, and accurate far below it);
//! - the shuttle's speed across the curve's features: after an overdriven switch it
//!   crosses the center region (where dF/dx goes from 2.7 to 12.6 to -0.3 uN/um within
//!   5 um) at up to ~3 um/us, i.e. a feature every ~0.3 us. This one decides.
//!
//! Measured by the tests of this module (a 40 uN, 25 us pulse from center that flings
//! the shuttle to 33 um, 200 us in all, the worst position difference on halving dt):
//! 2.6e-2 um at dt = 0.1, 2.6e-3 um at 0.05, 7.6e-5 um at 0.025, 1.1e-7 um at 0.0125;
//! the test requires < 2e-4 um at the default step. With c = 0 the total energy over
//! 1000 periods of the center well (amplitude 3.3 um) drifts by 4.6e-6 of the
//! oscillation energy (the test requires < 1e-5; RK4's drift goes as dt^5: 1.5e-4 at
//! dt = 0.05). The actuator's first-order lag (tau = 0.64 us) is applied in closed form
//! at the RK4 stages, so it does not limit the step. RK4 rather than velocity Verlet
//! because the forces depend on velocity (damping) and on time (actuator lag, shock
//! pulses), which Verlet handles only to second order. Cost: four table lookups per step,
//! 160 per simulated microsecond.

use crate::force_table::DeviceCurve;
use dttm_tables::ode::{rk4_step, Motion};

/// Default integration step, us (see the module docs for why).
pub const DEFAULT_DT_US: f64 = 0.025;

/// Sub-steps of a step that comes near a snap ([`Plant::step`]).
pub const NEAR_SNAP_SUBSTEPS: usize = 64;

/// The external force at the fraction `t` of a step, from its samples at the start, the
/// middle and the end (the parabola through them).
#[inline]
fn within_step(f: [f64; 3], t: f64) -> f64 {
    f[0] + t * (-3.0 * f[0] + 4.0 * f[1] - f[2]) + t * t * (2.0 * (f[0] + f[2]) - 4.0 * f[1])
}

/// Mass and damping of the moving structure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantParams {
    /// Moving mass, ng.
    pub mass_ng: f64,
    /// Viscous damping coefficient, uN*us/um (1e-6 N*s/m).
    pub damping_un_us_per_um: f64,
    /// Travel stops at +/- this displacement, um (`None`: free travel).
    pub stop_um: Option<f64>,
    /// Coefficient of restitution at a stop (0: the shuttle stays, 1: elastic).
    pub restitution: f64,
}

impl PlantParams {
    /// Default moving mass, ng.
    pub const DEFAULT_MASS_NG: f64 = 20.0;
    /// Default travel stop, um.
    pub const DEFAULT_STOP_UM: f64 = 30.0;

    /// Couette damping `mu A / g` in uN*us/um, from the gas viscosity in Pa*s, the area
    /// of the structure in mm^2 and its gap to the substrate in um.
    pub fn couette_damping(viscosity_pa_s: f64, area_mm2: f64, gap_um: f64) -> f64 {
        let c_si = viscosity_pa_s * (area_mm2 * 1e-6) / (gap_um * 1e-6); // N*s/m
        c_si * 1e6
    }

    /// Quality factor of small oscillations where the stiffness is `k_un_per_um`.
    pub fn quality_factor(&self, k_un_per_um: f64) -> f64 {
        (k_un_per_um * self.mass_ng).sqrt() / self.damping_un_us_per_um
    }

    /// Natural angular frequency where the stiffness is `k_un_per_um`, rad/us.
    pub fn omega_rad_per_us(&self, k_un_per_um: f64) -> f64 {
        (k_un_per_um / self.mass_ng).sqrt()
    }
}

impl Default for PlantParams {
    /// 20 ng; Couette damping of air (1.8e-5 Pa*s) under 0.05 mm^2 over a 2 um gap;
    /// stops at +/-30 um with restitution 0.5.
    fn default() -> Self {
        PlantParams {
            mass_ng: Self::DEFAULT_MASS_NG,
            damping_un_us_per_um: Self::couette_damping(1.8e-5, 0.05, 2.0),
            stop_um: Some(Self::DEFAULT_STOP_UM),
            restitution: 0.5,
        }
    }
}

/// Position and velocity of the shuttle (displacement positive upwards): the one
/// [`dttm_tables::ode::Motion`] of the analysis and the plant.
pub type Shuttle = Motion;

/// The shuttle on its device, integrated in fixed steps.
#[derive(Debug, Clone)]
pub struct Plant {
    /// The device's force-deflection curve.
    pub curve: DeviceCurve,
    /// Mass and damping.
    pub params: PlantParams,
    /// Where the shuttle is.
    pub state: Shuttle,
    /// A stuck shuttle (stiction, a particle) does not move whatever the force.
    pub stuck: bool,
    /// Times the shuttle hit a stop.
    pub impacts: u64,
    /// Times a part snapped (a device whose parts snap; [`crate::hysteresis`]).
    pub snaps: u64,
    /// Energy the snaps released, pJ: taken from the shuttle's motion into the part's
    /// ringing (without damping, kinetic plus device energy plus this stays constant).
    pub snap_released_pj: f64,
}

impl Plant {
    /// A shuttle at rest at `x_um` (reached from center: for a device whose parts snap,
    /// on the branch the way out from center leads to).
    pub fn new(mut curve: DeviceCurve, params: PlantParams, x_um: f64) -> Plant {
        curve.observe(x_um);
        Plant {
            curve,
            params,
            state: Shuttle {
                x_um,
                v_um_per_us: 0.0,
            },
            stuck: false,
            impacts: 0,
            snaps: 0,
            snap_released_pj: 0.0,
        }
    }

    /// One RK4 step of `h` us from `s` under the external force sampled at the start, the
    /// middle and the end of the step ([`dttm_tables::ode::rk4_step`]).
    #[inline]
    fn rk4(&mut self, s: Shuttle, h: f64, f_ext_un: [f64; 3]) -> Shuttle {
        let (m, c) = (self.params.mass_ng, self.params.damping_un_us_per_um);
        let curve = &mut self.curve;
        // The device's curve answers everywhere (beyond its table, the model): never None.
        rk4_step(s, h, m, c, f_ext_un, |x| Some(curve.force_un(x))).unwrap_or(s)
    }

    /// As [`Plant::rk4`], with the device's force taken at the stage's position clamped
    /// to `[lo, hi]`: on one branch of a snap only (a stage of the step up to the snap
    /// may land a hair beyond it, where the force has jumped to the new branch's).
    fn rk4_within(&mut self, s: Shuttle, h: f64, f_ext_un: [f64; 3], lo: f64, hi: f64) -> Shuttle {
        let (m, c) = (self.params.mass_ng, self.params.damping_un_us_per_um);
        let curve = &mut self.curve;
        rk4_step(s, h, m, c, f_ext_un, |x| {
            Some(curve.force_un(x.clamp(lo, hi)))
        })
        .unwrap_or(s)
    }

    /// One RK4 step of `dt_us` under the external force `f_ext_un` sampled at the start,
    /// the middle and the end of the step (actuator plus disturbance, uN). A step that
    /// carries the shuttle over a snap of the branch its parts are on is split at the
    /// snap ([`crate::hysteresis`]): the device's force jumps there.
    #[inline]
    pub fn step(&mut self, dt_us: f64, f_ext_un: [f64; 3]) {
        if self.stuck {
            self.state.v_um_per_us = 0.0;
            return;
        }
        let start = self.state;
        let mut end = self.rk4(start, dt_us, f_ext_un);
        if self.curve.snap_near(start.x_um, end.x_um) {
            end = self.step_near_snap(start, dt_us, f_ext_un);
        }
        self.state = end;
        if let Some(stop) = self.params.stop_um {
            let s = &mut self.state;
            if s.x_um.abs() > stop {
                s.x_um = stop.copysign(s.x_um);
                if s.v_um_per_us * s.x_um > 0.0 {
                    s.v_um_per_us *= -self.params.restitution;
                    self.impacts += 1;
                }
            }
        }
        // A part that reached its fold in this step has snapped: the next step's force is
        // its new branch's.
        if let Some(released) = self.curve.follow(self.state.x_um) {
            self.snaps += 1;
            self.snap_released_pj += released;
        }
    }

    /// A step that comes within four steps' length of a snap of the branch the parts are on:
    /// [`NEAR_SNAP_SUBSTEPS`] RK4 sub-steps, each split at the snap if it crosses it. Near
    /// its fold a branch's force goes as the square root of the distance to it, which an
    /// RK4 step integrates to a fraction of a pJ of work only; the sub-steps take that
    /// down by their number to the power 1.5.
    #[cold]
    fn step_near_snap(&mut self, start: Shuttle, dt_us: f64, f: [f64; 3]) -> Shuttle {
        let n = NEAR_SNAP_SUBSTEPS;
        let h = dt_us / n as f64;
        let mut s = start;
        for k in 0..n {
            let (a, b) = (k as f64 / n as f64, (k + 1) as f64 / n as f64);
            let sub = [
                within_step(f, a),
                within_step(f, 0.5 * (a + b)),
                within_step(f, b),
            ];
            let next = self.rk4(s, h, sub);
            s = match self.curve.snap_crossed(s.x_um, next.x_um) {
                Some(x_snap) => self.step_through_snap(s, h, sub, x_snap),
                None => next,
            };
        }
        s
    }

    /// The step from `start` that crosses the snap at `s_um`: up to the snap (the
    /// fraction of the step found by bisection, to 1e-12 us), then the rest of the step
    /// from there on the branch the part snapped to. The external force within the step
    /// is the parabola through its three samples.
    #[cold]
    fn step_through_snap(&mut self, start: Shuttle, dt_us: f64, f: [f64; 3], s_um: f64) -> Shuttle {
        let sub = |a: f64, b: f64| {
            [
                within_step(f, a),
                within_step(f, 0.5 * (a + b)),
                within_step(f, b),
            ]
        };
        let dir = s_um - start.x_um;
        // Up to the snap every stage sees the old branch, from it on the new one (a
        // hair, 1e-12 um, from the snap: the branch's own side of it).
        let eps = 1e-12 * s_um.abs().max(1.0);
        let (old, new) = if dir > 0.0 {
            ((f64::NEG_INFINITY, s_um - eps), (s_um + eps, f64::INFINITY))
        } else {
            ((s_um + eps, f64::INFINITY), (f64::NEG_INFINITY, s_um - eps))
        };
        let (mut lo, mut hi) = (0.0f64, 1.0f64);
        while (hi - lo) * dt_us > 1e-12 {
            let mid = 0.5 * (lo + hi);
            let x = self
                .rk4_within(start, mid * dt_us, sub(0.0, mid), old.0, old.1)
                .x_um;
            if (x - s_um) * dir < 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let there = self.rk4_within(start, hi * dt_us, sub(0.0, hi), old.0, old.1);
        self.rk4_within(there, (1.0 - hi) * dt_us, sub(hi, 1.0), new.0, new.1)
    }

    /// Puts the shuttle at rest at `x_um` (the parts on the branch that a slow way there
    /// from where it was leads to).
    pub fn place_at_rest(&mut self, x_um: f64) {
        self.state = Shuttle {
            x_um,
            v_um_per_us: 0.0,
        };
        self.curve.observe(x_um);
    }

    /// Kinetic plus device energy, pJ (the device's energy is zero at x = 0).
    pub fn mechanical_energy_pj(&mut self) -> f64 {
        let s = self.state;
        0.5 * self.params.mass_ng * s.v_um_per_us * s.v_um_per_us + self.curve.energy_pj(s.x_um)
    }

    /// Whole-device force at the shuttle's position, uN.
    pub fn device_force_un(&mut self) -> f64 {
        let x = self.state.x_um;
        self.curve.force_un(x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::force_table::DenseForceTable;
    use dttm_tables::design::Design;

    fn plant(params: PlantParams, x: f64) -> Plant {
        let t = DenseForceTable::shared(&Design::paper_2009()).unwrap();
        Plant::new(DeviceCurve::new(t), params, x)
    }

    #[test]
    fn default_parameters_are_those_documented() {
        let p = PlantParams::default();
        assert!((p.damping_un_us_per_um - 0.45).abs() < 1e-12);
        let q_center = p.quality_factor(2.691);
        let q_up = p.quality_factor(0.727);
        assert!((15.0..18.0).contains(&q_center), "Q at center {q_center}");
        assert!((7.0..10.0).contains(&q_up), "Q at up {q_up}");
        let f0_khz = p.omega_rad_per_us(2.691) / std::f64::consts::TAU * 1e3;
        assert!((55.0..61.0).contains(&f0_khz), "{f0_khz} kHz");
    }

    /// Free oscillation with c = 0 and no force: energy is conserved by the physics, so
    /// any drift is the integrator's.
    fn energy_drift(x0: f64, v0: f64, periods: f64, dt: f64) -> (f64, f64) {
        let params = PlantParams {
            damping_un_us_per_um: 0.0,
            stop_um: None,
            ..PlantParams::default()
        };
        let mut p = plant(params, x0);
        p.state.v_um_per_us = v0;
        let e0 = p.mechanical_energy_pj();
        let period = std::f64::consts::TAU / params.omega_rad_per_us(2.691);
        let steps = (periods * period / dt) as usize;
        let mut worst = 0.0f64;
        for _ in 0..steps {
            p.step(dt, [0.0; 3]);
            worst = worst.max((p.mechanical_energy_pj() - e0).abs());
        }
        (worst, e0)
    }

    #[test]
    fn energy_is_conserved_without_damping() {
        // In the center well through its stiffening region (|x| up to ~3.3 um, where
        // dF/dx reaches 12.6 uN/um), 1000 periods of the small-signal frequency.
        let (drift, e0) = energy_drift(0.0, 1.0, 1000.0, DEFAULT_DT_US);
        assert!(e0 > 9.9 && e0 < 10.1);
        assert!(drift < 1e-5 * e0, "drift {drift:e} pJ of {e0} pJ");
        // A large orbit in the up well (18 to ~27 um, soft and asymmetric): 300 periods.
        let (drift, e0) = energy_drift(18.0, 0.0, 300.0, DEFAULT_DT_US);
        assert!(drift < 1e-5 * (e0 - 60.94), "drift {drift:e} pJ");
    }

    #[test]
    fn small_oscillations_have_the_linear_frequency_and_q() {
        let params = PlantParams::default();
        let mut p = plant(params, 0.0);
        p.state.v_um_per_us = 0.004; // amplitude ~0.011 um: linear
        let dt = DEFAULT_DT_US;
        // Zero crossings of x going up give the damped period; peaks give the decay.
        let (mut last_up, mut periods, mut first_peak, mut last_peak) =
            (None, Vec::new(), None, 0.0);
        let mut prev = p.state;
        for i in 1..40_000 {
            p.step(dt, [0.0; 3]);
            let s = p.state;
            if prev.x_um < 0.0 && s.x_um >= 0.0 {
                let t = i as f64 * dt;
                if let Some(t0) = last_up {
                    periods.push(t - t0);
                }
                last_up = Some(t);
            }
            if prev.v_um_per_us > 0.0 && s.v_um_per_us <= 0.0 {
                if first_peak.is_none() {
                    first_peak = Some((i as f64 * dt, s.x_um));
                }
                last_peak = s.x_um;
            }
            prev = s;
        }
        let k0 = 2.691066720890717;
        let w0 = params.omega_rad_per_us(k0);
        let q = params.quality_factor(k0);
        let wd = w0 * (1.0 - 1.0 / (4.0 * q * q)).sqrt();
        let period = periods[..5].iter().sum::<f64>() / 5.0;
        assert!(
            (period - std::f64::consts::TAU / wd).abs() < 1e-3 * period,
            "{period}"
        );
        // Amplitude decays as exp(-w0 t / 2Q): check over the peaks seen.
        let (_, a0) = first_peak.unwrap();
        assert!(last_peak < a0 && last_peak > 0.0);
        let n = periods.len() as f64; // number of full periods between first and last peak (approx.)
        let measured = (a0 / last_peak).ln() / (n * period);
        let want = w0 / (2.0 * q);
        assert!(
            (measured - want).abs() < 0.05 * want,
            "decay {measured} vs {want}"
        );
    }

    /// A switch-like trajectory: 40 uN for 25 us from the center (over the 35 uN
    /// threshold), then release, 200 us in all; positions every 1 us.
    /// Free travel: an impact at a stop is a discontinuity no fixed step resolves.
    fn trajectory(dt: f64) -> Vec<f64> {
        let params = PlantParams {
            stop_um: None,
            ..PlantParams::default()
        };
        let mut p = plant(params, 0.0);
        let steps_per_us = (1.0 / dt).round() as usize;
        let mut xs = Vec::new();
        for us in 0..200 {
            let f = if us < 25 { 40.0 } else { 0.0 };
            for _ in 0..steps_per_us {
                p.step(dt, [f; 3]);
            }
            xs.push(p.state.x_um);
        }
        xs
    }

    #[test]
    fn halving_the_step_changes_a_switch_by_less_than_2e4_um() {
        let a = trajectory(2.0 * DEFAULT_DT_US);
        let b = trajectory(DEFAULT_DT_US);
        let c = trajectory(DEFAULT_DT_US / 2.0);
        assert!(b[199] > 15.0, "the pulse switches to up: {}", b[199]);
        let d_bc = b
            .iter()
            .zip(&c)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        let d_ab = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(d_bc < 2e-4, "dt 0.025 vs 0.0125: {d_bc:e} um");
        // At least fourth order: halving the step cuts the difference > 16-fold.
        assert!(d_ab / d_bc > 16.0, "ratio {}", d_ab / d_bc);
    }

    #[test]
    fn a_stop_bounces_the_shuttle_back_with_the_restitution() {
        let mut p = plant(PlantParams::default(), 29.0);
        p.state.v_um_per_us = 2.0;
        let mut v_back = None;
        for _ in 0..200 {
            p.step(DEFAULT_DT_US, [0.0; 3]);
            assert!(p.state.x_um <= 30.0);
            if p.impacts == 1 && v_back.is_none() {
                v_back = Some(p.state.v_um_per_us);
            }
        }
        let v = v_back.expect("it hits the stop");
        assert!((-1.05..-0.9).contains(&v), "{v}");
        assert_eq!(p.impacts, 1);
    }

    #[test]
    fn a_stuck_shuttle_does_not_move() {
        let mut p = plant(PlantParams::default(), 1.0);
        p.stuck = true;
        for _ in 0..100 {
            p.step(DEFAULT_DT_US, [50.0; 3]);
        }
        assert_eq!(p.state.x_um, 1.0);
        assert_eq!(p.state.v_um_per_us, 0.0);
    }
}
