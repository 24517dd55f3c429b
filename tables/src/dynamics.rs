//! The shuttle's motion, and what it demands of a controller (the design file's
//! `[dynamics]`).
//!
//! The moving structure obeys `m x'' + c x' + F(x) = f(t)`: mass `m` (ng), viscous
//! damping `c` (uN us/um), the model's whole-device force curve `F` (the force that
//! holds the shuttle at `x`, uN) and an applied force `f`. In um, us, uN, ng and pJ
//! there is no conversion factor (`1 ng * 1 um/us^2 = 1 uN`, `1 ng (um/us)^2 = 1 pJ`).
//! From the analysis of a design and its [`DynamicsSpec`], [`compute`] works out:
//!
//! - per stable state ([`StateDynamics`]): the stiffness `k` there, the natural
//!   frequency `sqrt(k/m) / 2 pi`, the quality factor `Q = sqrt(k m) / c`, the ring-down
//!   time (the amplitude's 1/e time, `2 m / c` when underdamped) and the time to settle
//!   within 1 % of the amplitude (`ln(100)` ring-down times);
//! - the center-well crossing time ([`Crossing`]): the shuttle is released at rest just
//!   past a point of no return, where the closed-loop controller lets go (5 % of the
//!   distance from the unstable point to the center, [`PASS_FRACTION`]), with no
//!   applied force; the crossing time is the time from the release until the shuttle
//!   first turns around (v = 0) beyond the center. An overdamped shuttle that never
//!   passes the center crosses when it comes within [`NEAR_FRACTION`] of the center's
//!   basin half-width of it (the controller's default verify tolerance). The shorter of
//!   the two sides (in from up, in from down) is the device's: the fastest motion a
//!   closed loop has to follow;
//! - the longest control period the closed loop can work at,
//!   `center_crossing_us / SAMPLES_PER_CROSSING` ([`SAMPLES_PER_CROSSING`]);
//! - whether open-loop switching to center can work ([`OpenLoopToCenter`]): from rest
//!   in up (down), [`OPEN_LOOP_FORCES`] constant forces spread evenly across the
//!   up -> center (down -> center) window, less the margin the controller keeps at each
//!   edge ([`MARGIN_FRACTION`] of the narrowest window, as
//!   `ControllerConfig::default_for` does, with a perfect actuator), are each held for
//!   [`HOLD_RING_DOWNS`] ring-down times (at most [`MAX_HOLD_US`], and what the step
//!   budget below allows) and released. The switch can work if some force
//!   ends at rest in the center basin; when none does, [`OpenLoopToCenter::why`] says
//!   why in words.
//!
//! The motion is integrated ([`Integration`]) on a [`Curve`]: a cubic Hermite table of
//! the model's force and exact stiffness at [`CURVE_STEP_UM`] spacing (the simulator's
//! scheme), whose energy is the exact integral of its force, so that energy bookkeeping
//! is consistent with the motion. The scheme is classical fourth-order Runge-Kutta at a
//! fixed step ([`step_us`]: `0.02 / omega` at the curve's stiffest point, a tenth of the
//! damping time `m / c`, at most 0.025 us), the simulator's; for a strongly overdamped
//! shuttle, where that step would be set by `m / c` (RK4's stability, not the motion),
//! two-stage Radau IIA, L-stable, whose step follows the creep `|k| / c` instead
//! (1 ng with c = 100 uN us/um: 0.14 us where RK4 needs 0.001 us).
//!
//! The work is bounded on every accepted design (the step budget,
//! [`MAX_CROSSING_STEPS`], [`MAX_HOLD_STEPS`], [`MAX_FORCE_STEPS`]): where a hold at
//! the preferred step would take more than [`MAX_HOLD_STEPS`], the step is lengthened
//! (up to [`MAX_STEP_STRETCH`] times, still accurate) and beyond that the hold is
//! shortened; a crossing that does not end within its budget is an error that says so.
//! Nothing changes for designs within the budget (the paper's device among them). The
//! curve is the loading path out from center; for a design whose parts snap, a shuttle
//! coming in from an outer state follows the return path on that side (docs/model.md), so each side's crossing and open-loop sweep run on that side's curve
//! (the return path from its outer state to the center, the loading path beyond) and
//! are released past the return path's point of no return, where the controller lets
//! go in that direction.
//! A shuttle is "trapped" in a basin once its mechanical energy (kinetic plus the
//! curve's) lies below the energy of that basin's unstable edges: with no applied force
//! and c > 0 that energy only falls, so the basin is where it comes to rest.
//!
//! Promises: every time is finite and positive, or [`compute`] returns a
//! [`DynamicsError`] that says what failed (the solver, a non-tristable design, a
//! shuttle that leaves the model's range where it must not). Nothing here depends on
//! dttm-core; the table generator ([`crate::codegen`]) copies the figures into
//! `DeviceTable::dynamics`.
//!
//! ```
//! use dttm_tables::{analysis::analyse, design::Design, dynamics, model::Device};
//! let design = Design::paper_2009();
//! let device = Device::new(&design);
//! let a = analyse(&device).unwrap();
//! let d = dynamics::compute(&device, &a, &design.dynamics.unwrap()).unwrap();
//! assert!((d.state(dttm_tables::analysis::State::Center).quality_factor - 16.3).abs() < 0.1);
//! assert!(d.max_period_us > 1.0 && d.max_period_us < 10.0);
//! assert!(!d.open_loop_to_center[0].works); // underdamped: it snaps through center
//! ```

use crate::analysis::{Analysis, Stability, State, Transition, Tristable};
use crate::design::{Damping, DynamicsSpec};
use crate::force_model::{CurvePoint, ForceModel};
use crate::model::{linspace, SolveError};
use std::fmt;

/// Control periods per center-well crossing that the closed loop needs: the longest
/// period is `center_crossing_us / SAMPLES_PER_CROSSING`. Measured, not assumed: on the
/// paper's 20 ng device (crossing 8.6 us) dttm-core's closed loop switched every one of
/// thousands of random switches at 2 us on the simulator and on plants of other models
/// and designs, and failed a large share at 3 us (README, the period sweep), so four
/// samples per crossing (2.15 us) it is. Every time scale goes with sqrt(m / k), and so
/// does the period this allows.
pub const SAMPLES_PER_CROSSING: f64 = 4.0;

/// Where the closed loop releases: this fraction of the distance from the point of no
/// return to the target's stable point beyond the point of no return (dttm-core's
/// controller, `PASS_FRACTION`).
pub const PASS_FRACTION: f64 = 0.05;

/// An overdamped shuttle that never passes the center has crossed when it is within
/// this fraction of the center's shorter basin half-width of it (the controller's
/// default verify tolerance is the same fraction of the shortest basin half-width).
pub const NEAR_FRACTION: f64 = 0.1;

/// Constant forces tried across each window to center.
pub const OPEN_LOOP_FORCES: usize = 41;

/// The margin open loop keeps from each edge of a window: this fraction of the
/// narrowest bounded window (`ControllerConfig::default_for`).
pub const MARGIN_FRACTION: f64 = 0.1;

/// A constant force is held for this many ring-down times (the longest of the three
/// states') before it is released: the amplitude of the swing it started is then
/// e^-5 = 0.7 % of what it was.
pub const HOLD_RING_DOWNS: f64 = 5.0;

/// The hold never lasts longer than this, us (a nearly undamped design would otherwise
/// take millions of steps per force; its `why` then says the shuttle still moved). The
/// step budget ([`MAX_HOLD_STEPS`]) may shorten it further.
pub const MAX_HOLD_US: f64 = 2_000.0;

/// After the release, the motion is followed for at most this long, us.
pub const MAX_SETTLE_US: f64 = 4_000.0;

/// Node spacing of the Hermite table of the model's curve, um (the analysis grid).
pub const CURVE_STEP_UM: f64 = 0.05;

/// Largest RK4 step, us (the simulator's default), unless the step budget lengthens it.
pub const MAX_STEP_US: f64 = 0.025;

/// Settling is to this fraction of the amplitude.
pub const SETTLE_FRACTION: f64 = 0.01;

/// The step budget, which bounds the time [`compute`] takes on any accepted design
/// (together at most `2 MAX_CROSSING_STEPS + 2 OPEN_LOOP_FORCES MAX_FORCE_STEPS`, 4.3
/// million steps). A crossing that takes more steps than this is given up (an error).
pub const MAX_CROSSING_STEPS: usize = 500_000;

/// Steps one held force (hold and release) may take: after the hold the motion is
/// followed for what is left of them (and at most [`MAX_SETTLE_US`]).
pub const MAX_FORCE_STEPS: usize = 40_000;

/// Steps a hold may take. Where [`HOLD_RING_DOWNS`] ring-down times at the preferred
/// step would take more, the step is lengthened, up to [`MAX_STEP_STRETCH`] times (still
/// accurate: RK4 at 10 % of `1 / omega`), and beyond that the hold is shortened to what
/// these steps cover (the report states the hold).
pub const MAX_HOLD_STEPS: usize = 25_000;

/// How far the budget may lengthen the preferred step ([`Integration::for_shuttle`]).
pub const MAX_STEP_STRETCH: f64 = 5.0;

/// Why the dynamics could not be worked out.
#[derive(Debug, Clone, PartialEq)]
pub enum DynamicsError {
    /// The design is not tristable: there is no center well to cross and no switch to
    /// center to judge.
    NotTristable(String),
    /// The model failed while its curve was tabulated.
    Solve(SolveError),
    /// The motion could not be followed (it left the model's range, or never crossed).
    Motion(String),
}

impl fmt::Display for DynamicsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DynamicsError::NotTristable(why) => {
                write!(f, "the design is not tristable ({why})")
            }
            DynamicsError::Solve(e) => write!(f, "{e}"),
            DynamicsError::Motion(why) => write!(f, "dynamics: {why}"),
        }
    }
}

impl std::error::Error for DynamicsError {}

impl From<SolveError> for DynamicsError {
    fn from(e: SolveError) -> Self {
        DynamicsError::Solve(e)
    }
}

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

/// A cubic Hermite table of a force curve on evenly spaced nodes, with the energy as the
/// exact integral of the tabulated force (zero at x = 0 when 0 lies in the range).
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    x0_um: f64,
    step_um: f64,
    force_un: Vec<f64>,
    stiffness_un_per_um: Vec<f64>,
    energy_pj: Vec<f64>,
}

impl Curve {
    /// The model's curve over `range_um` at nodes at most `step_um` apart.
    pub fn from_model<M: ForceModel + ?Sized>(
        model: &M,
        range_um: (f64, f64),
        step_um: f64,
    ) -> Result<Curve, SolveError> {
        let (lo, hi) = range_um;
        let n = ((hi - lo) / step_um).ceil().max(2.0) as usize;
        let pts = model.solve(&linspace(lo, hi, n + 1))?;
        Ok(Curve::from_nodes(
            lo,
            (hi - lo) / n as f64,
            pts.iter().map(|p| p.force_un()).collect(),
            pts.iter().map(|p| p.stiffness_un_per_um()).collect(),
        ))
    }

    /// A curve from `force(x) -> (F, dF/dx)` at `n + 1` nodes over `[lo, hi]` (for
    /// analytic test curves).
    pub fn from_fn(lo: f64, hi: f64, n: usize, force: impl Fn(f64) -> (f64, f64)) -> Curve {
        let n = n.max(1);
        let xs = linspace(lo, hi, n + 1);
        let (f, k): (Vec<f64>, Vec<f64>) = xs.iter().map(|&x| force(x)).unzip();
        Curve::from_nodes(lo, (hi - lo) / n as f64, f, k)
    }

    fn from_nodes(x0_um: f64, step_um: f64, force_un: Vec<f64>, stiffness: Vec<f64>) -> Curve {
        let mut c = Curve {
            x0_um,
            step_um,
            force_un,
            stiffness_un_per_um: stiffness,
            energy_pj: Vec::new(),
        };
        let mut e = 0.0;
        c.energy_pj.push(e);
        for i in 0..c.intervals() {
            e += c.step_um * c.integral(i, 1.0);
            c.energy_pj.push(e);
        }
        if let Some(e0) = c.energy_pj(0.0) {
            for e in &mut c.energy_pj {
                *e -= e0;
            }
        }
        c
    }

    fn intervals(&self) -> usize {
        self.force_un.len() - 1
    }

    /// The tabulated range, um.
    pub fn range_um(&self) -> (f64, f64) {
        (
            self.x0_um,
            self.x0_um + self.step_um * self.intervals() as f64,
        )
    }

    /// Largest |dF/dx| at the nodes, uN/um.
    pub fn max_abs_stiffness_un_per_um(&self) -> f64 {
        self.stiffness_un_per_um
            .iter()
            .fold(0.0, |m, k| m.max(k.abs()))
    }

    #[inline]
    fn locate(&self, x: f64) -> Option<(usize, f64)> {
        let u = (x - self.x0_um) / self.step_um;
        let n = self.intervals();
        if !(u >= 0.0 && u <= n as f64) {
            return None;
        }
        let i = (u as usize).min(n - 1);
        Some((i, u - i as f64))
    }

    /// Whole-device force at `x`, uN; `None` outside the range (or NaN).
    #[inline]
    pub fn force_un(&self, x: f64) -> Option<f64> {
        let (i, t) = self.locate(x)?;
        let h = self.step_um;
        let (f0, f1) = (self.force_un[i], self.force_un[i + 1]);
        let (k0, k1) = (self.stiffness_un_per_um[i], self.stiffness_un_per_um[i + 1]);
        let (t2, t3) = (t * t, t * t * t);
        Some(
            (2.0 * t3 - 3.0 * t2 + 1.0) * f0
                + (t3 - 2.0 * t2 + t) * h * k0
                + (-2.0 * t3 + 3.0 * t2) * f1
                + (t3 - t2) * h * k1,
        )
    }

    /// Whole-device force and its derivative dF/dx (the tabulated cubic's own, so that an
    /// implicit integrator's Newton iteration converges quadratically) at `x`, uN and
    /// uN/um; `None` outside the range (or NaN).
    #[inline]
    pub fn force_and_stiffness(&self, x: f64) -> Option<(f64, f64)> {
        let (i, t) = self.locate(x)?;
        let h = self.step_um;
        let (f0, f1) = (self.force_un[i], self.force_un[i + 1]);
        let (k0, k1) = (self.stiffness_un_per_um[i], self.stiffness_un_per_um[i + 1]);
        let (t2, t3) = (t * t, t * t * t);
        let f = (2.0 * t3 - 3.0 * t2 + 1.0) * f0
            + (t3 - 2.0 * t2 + t) * h * k0
            + (-2.0 * t3 + 3.0 * t2) * f1
            + (t3 - t2) * h * k1;
        let df_dt = (6.0 * t2 - 6.0 * t) * (f0 - f1)
            + (3.0 * t2 - 4.0 * t + 1.0) * h * k0
            + (3.0 * t2 - 2.0 * t) * h * k1;
        Some((f, df_dt / h))
    }

    /// The integral of interval `i`'s cubic from its start to `t` (in units of the step).
    fn integral(&self, i: usize, t: f64) -> f64 {
        let h = self.step_um;
        let (f0, f1) = (self.force_un[i], self.force_un[i + 1]);
        let (k0, k1) = (self.stiffness_un_per_um[i], self.stiffness_un_per_um[i + 1]);
        let (t2, t3, t4) = (t * t, t * t * t, t * t * t * t);
        f0 * (t - t3 + 0.5 * t4)
            + h * k0 * (0.5 * t2 - 2.0 / 3.0 * t3 + 0.25 * t4)
            + f1 * (t3 - 0.5 * t4)
            + h * k1 * (0.25 * t4 - t3 / 3.0)
    }

    /// Energy at `x` (the integral of the tabulated force from the center), pJ.
    pub fn energy_pj(&self, x: f64) -> Option<f64> {
        let (i, t) = self.locate(x)?;
        Some(self.energy_pj.get(i).copied().unwrap_or(0.0) + self.step_um * self.integral(i, t))
    }
}

/// Position and velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    /// Displacement, um.
    pub x_um: f64,
    /// Velocity, um/us (= m/s).
    pub v_um_per_us: f64,
}

/// A shuttle of given mass and damping on a curve.
#[derive(Debug, Clone, Copy)]
pub struct Shuttle<'a> {
    /// The force curve.
    pub curve: &'a Curve,
    /// Moving mass, ng.
    pub mass_ng: f64,
    /// Damping coefficient, uN us/um.
    pub damping_un_us_per_um: f64,
}

/// The RK4 integration step for a shuttle on a curve, us: 2 % of `1 / omega` at the
/// curve's stiffest point (RK4 is accurate far below its stability limit of 2.8), a
/// tenth of the damping time `m / c`, and at most [`MAX_STEP_US`].
pub fn step_us(curve: &Curve, mass_ng: f64, damping_un_us_per_um: f64) -> f64 {
    oscillation_step_us(curve, mass_ng).min(0.1 * mass_ng / damping_un_us_per_um)
}

/// RK4's step without the damping limit: `0.02 / omega` at the stiffest point, at most
/// [`MAX_STEP_US`].
fn oscillation_step_us(curve: &Curve, mass_ng: f64) -> f64 {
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
    fn steps(&self, duration_us: f64) -> Steps {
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
enum Steps {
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

/// Newton iterations of one Radau IIA step before it is split in two.
const RADAU_NEWTON_ITERATIONS: usize = 12;

/// How many times a Radau IIA step whose Newton iteration fails is halved before the
/// step is given up (the shuttle then left the curve's range).
const RADAU_MAX_SPLITS: u32 = 6;

impl Shuttle<'_> {
    #[inline]
    fn accel(&self, x: f64, v: f64, f_ext: f64) -> Option<f64> {
        Some((f_ext - self.curve.force_un(x)? - self.damping_un_us_per_um * v) / self.mass_ng)
    }

    /// One RK4 step of `dt_us` under the constant applied force `f_ext_un`; `None` when
    /// the shuttle leaves the curve's range.
    #[inline]
    pub fn step(&self, s: Motion, f_ext_un: f64, dt_us: f64) -> Option<Motion> {
        let (x, v, h) = (s.x_um, s.v_um_per_us, dt_us);
        let a1 = self.accel(x, v, f_ext_un)?;
        let (x2, v2) = (x + 0.5 * h * v, v + 0.5 * h * a1);
        let a2 = self.accel(x2, v2, f_ext_un)?;
        let (x3, v3) = (x + 0.5 * h * v2, v + 0.5 * h * a2);
        let a3 = self.accel(x3, v3, f_ext_un)?;
        let (x4, v4) = (x + h * v3, v + h * a3);
        let a4 = self.accel(x4, v4, f_ext_un)?;
        let next = Motion {
            x_um: x + h / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4),
            v_um_per_us: v + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4),
        };
        self.curve.locate(next.x_um)?;
        Some(next)
    }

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
                self.curve.locate(next.x_um)?;
                return Some(next);
            }
        }
        None
    }

    /// One step of `dt_us` of `integration`'s scheme; `None` when the shuttle leaves the
    /// curve's range.
    #[inline]
    fn advance(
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

    /// Kinetic plus the curve's energy, pJ.
    pub fn energy_pj(&self, s: Motion) -> Option<f64> {
        Some(0.5 * self.mass_ng * s.v_um_per_us * s.v_um_per_us + self.curve.energy_pj(s.x_um)?)
    }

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
                // Where in the step it came within `near_um`: on the cubic through both
                // ends' positions and velocities (exact to the step's fourth order).
                let gap =
                    |frac: f64| (hermite_um(s, next, dt_us, frac) - center_um) * side - near_um;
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
                near_at = Some((t + frac * dt_us, hermite_um(s, next, dt_us, frac)));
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

    /// From rest at `from`'s stable point, `force_un` held for `hold_us`, then released:
    /// where the shuttle ends (see [`HeldForce`]). `far_um` is the far barrier (the
    /// unstable point beyond the center, seen from `from`).
    pub fn hold_and_release(
        &self,
        tri: &Tristable,
        from: State,
        force_un: f64,
        hold_us: f64,
        integration: Integration,
    ) -> HeldForce {
        let far_um = match from {
            State::Up => tri.unstable_low_um,
            _ => tri.unstable_high_um,
        };
        let away = if from == State::Up { -1.0 } else { 1.0 };
        let mut s = Motion {
            x_um: tri.position_um(from),
            v_um_per_us: 0.0,
        };
        let mut out = HeldForce {
            force_un,
            ending: Ending::StillMoving,
            far_barrier_spare_pj: None,
            steps: 0,
        };
        let hold_steps = integration.steps(hold_us).count();
        let held = integration.steps(hold_us).map(|dt| (true, dt));
        let released = integration
            .steps(MAX_SETTLE_US)
            .take(MAX_FORCE_STEPS.saturating_sub(hold_steps))
            .map(|dt| (false, dt));
        let barrier = |u: f64| self.curve.energy_pj(u).unwrap_or(f64::INFINITY);
        let (e_low, e_high) = (barrier(tri.unstable_low_um), barrier(tri.unstable_high_um));
        for (held, dt_us) in held.chain(released) {
            if !held {
                let e = self.energy_pj(s).unwrap_or(f64::INFINITY);
                let basin = tri.classify(s.x_um);
                let edge = match basin {
                    State::Down => e_low,
                    State::Center => e_low.min(e_high),
                    State::Up => e_high,
                };
                if e < edge {
                    out.ending = Ending::Rests(basin);
                    return out;
                }
            }
            let f = if held { force_un } else { 0.0 };
            out.steps += 1;
            let Some(next) = self.advance(&integration, s, f, dt_us) else {
                out.ending = Ending::LeftRange {
                    x_um: s.x_um,
                    while_held: held,
                };
                return out;
            };
            if out.far_barrier_spare_pj.is_none()
                && (s.x_um - far_um) * away < 0.0
                && (next.x_um - far_um) * away >= 0.0
            {
                let frac = (far_um - s.x_um) / (next.x_um - s.x_um);
                let v = s.v_um_per_us + frac * (next.v_um_per_us - s.v_um_per_us);
                out.far_barrier_spare_pj = Some(0.5 * self.mass_ng * v * v);
            }
            s = next;
        }
        out
    }
}

/// The position at `frac` (0..1) of a step of `dt_us` from `a` to `b`: the cubic Hermite
/// through both ends' positions and velocities, um.
fn hermite_um(a: Motion, b: Motion, dt_us: f64, frac: f64) -> f64 {
    let (t, t2, t3) = (frac, frac * frac, frac * frac * frac);
    (2.0 * t3 - 3.0 * t2 + 1.0) * a.x_um
        + (t3 - 2.0 * t2 + t) * dt_us * a.v_um_per_us
        + (-2.0 * t3 + 3.0 * t2) * b.x_um
        + (t3 - t2) * dt_us * b.v_um_per_us
}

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

/// Where a shuttle ends after a held force and its release.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Ending {
    /// Trapped in a basin with no applied force: it comes to rest there.
    Rests(State),
    /// It left the model's range (it was flung far beyond an outer state).
    LeftRange {
        /// The last position inside, um.
        x_um: f64,
        /// Whether the force was still held.
        while_held: bool,
    },
    /// Still above a barrier when the simulation gave up.
    StillMoving,
}

/// One constant force of the open-loop sweep and its outcome.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeldForce {
    /// The force held, uN.
    pub force_un: f64,
    /// Where the shuttle ended.
    pub ending: Ending,
    /// Kinetic energy when the shuttle first crossed the far barrier (the unstable point
    /// beyond the center), pJ; `None` if it never did.
    pub far_barrier_spare_pj: Option<f64>,
    /// Integration steps taken.
    pub steps: usize,
}

/// Whether open-loop switching from an outer state to center can work.
#[derive(Debug, Clone, PartialEq)]
pub struct OpenLoopToCenter {
    /// Up or down.
    pub from: State,
    /// The forces tried, evenly spread across the window less the margin at each edge
    /// (empty when the window is empty or narrower than twice the margin).
    pub forces: Vec<HeldForce>,
    /// The margin kept at each edge, uN.
    pub margin_un: f64,
    /// How long each force was held, us.
    pub hold_us: f64,
    /// Some force ends at rest in the center basin.
    pub works: bool,
    /// The verdict in words (why not, when it cannot work).
    pub why: String,
}

impl OpenLoopToCenter {
    /// The forces that end at rest in center, as (weakest, strongest) by magnitude.
    pub fn working_range_un(&self) -> Option<(f64, f64)> {
        let ok: Vec<f64> = self
            .forces
            .iter()
            .filter(|f| f.ending == Ending::Rests(State::Center))
            .map(|f| f.force_un)
            .collect();
        let first = *ok.first()?;
        let last = *ok.last()?;
        Some(if first.abs() <= last.abs() {
            (first, last)
        } else {
            (last, first)
        })
    }

    /// How many of the forces tried end at rest in center.
    pub fn working_forces(&self) -> usize {
        self.forces
            .iter()
            .filter(|f| f.ending == Ending::Rests(State::Center))
            .count()
    }
}

/// One stable state's small-oscillation dynamics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateDynamics {
    /// Which state.
    pub state: State,
    /// Its position, um.
    pub x_um: f64,
    /// Stiffness dF/dx there, uN/um.
    pub stiffness_un_per_um: f64,
    /// Undamped natural frequency, kHz.
    pub natural_frequency_khz: f64,
    /// Quality factor `sqrt(k m) / c`.
    pub quality_factor: f64,
    /// The amplitude's 1/e time, us.
    pub ring_down_us: f64,
    /// The time to settle within 1 % of the amplitude, us.
    pub settle_us: f64,
}

/// A design's dynamics and what they demand of a controller.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceDynamics {
    /// Moving mass, ng.
    pub mass_ng: f64,
    /// Damping coefficient, uN us/um (given, or from the Q at center).
    pub damping_un_us_per_um: f64,
    /// How the design file gave the damping.
    pub damping_given: Damping,
    /// Down, center, up.
    pub states: [StateDynamics; 3],
    /// Released in from up (just below u+).
    pub crossing_from_up: Crossing,
    /// Released in from down (just above u-).
    pub crossing_from_down: Crossing,
    /// The shorter of the two crossing times (up's when they agree to 1e-9), us.
    pub center_crossing_us: f64,
    /// `center_crossing_us / SAMPLES_PER_CROSSING`, us.
    pub max_period_us: f64,
    /// Up -> center, then down -> center.
    pub open_loop_to_center: [OpenLoopToCenter; 2],
    /// The integration step used (the largest, for Radau IIA), us.
    pub step_us: f64,
    /// The integration scheme and its step.
    pub integration: Integration,
    /// Integration steps taken in all (both crossings and every held force).
    pub integration_steps: usize,
}

impl DeviceDynamics {
    /// The dynamics of one stable state.
    pub fn state(&self, s: State) -> &StateDynamics {
        &self.states[match s {
            State::Down => 0,
            State::Center => 1,
            State::Up => 2,
        }]
    }

    /// The side (up or down) whose crossing is the shorter.
    pub fn crossing_side(&self) -> State {
        if self.center_crossing_us == self.crossing_from_up.crossing_us {
            State::Up
        } else {
            State::Down
        }
    }
}

/// The dynamics of a design (see the module docs), on the model's own curve.
pub fn compute<M: ForceModel + ?Sized>(
    model: &M,
    analysis: &Analysis,
    spec: &DynamicsSpec,
) -> Result<DeviceDynamics, DynamicsError> {
    if analysis.tristable.is_none() {
        return Err(DynamicsError::NotTristable(
            analysis
                .not_tristable_because
                .clone()
                .unwrap_or_else(|| "not three stable states".into()),
        ));
    }
    let curve = Curve::from_model(model, analysis.range_um, CURVE_STEP_UM)?;
    match analysis.tristable {
        Some(tri) if analysis.has_return_path() => {
            let (from_down, from_up) = inward_curves(model, analysis.range_um, &curve, &tri)?;
            compute_on_sides(&from_down, &from_up, analysis, spec)
        }
        _ => compute_on_curve(&curve, analysis, spec),
    }
}

/// For a design whose parts snap, the curves a shuttle coming in from down and from up
/// follows (docs/model.md): the return path on the side it comes from (between
/// its outer state and the center), the loading path everywhere else (past the center
/// its parts are on the branches they have there leaving center). A shuttle that turns
/// back outward before the center is then taken to retrace the return path, which is
/// exact up to the return path's own snaps (the stiff-frame design's lie inside its
/// points of no return, where the motion only goes on inward).
fn inward_curves<M: ForceModel + ?Sized>(
    model: &M,
    range_um: (f64, f64),
    loading: &Curve,
    tri: &Tristable,
) -> Result<(Curve, Curve), SolveError> {
    let n = loading.intervals();
    let xs = linspace(range_um.0, range_um.1, n + 1);
    let ret = model.return_path(&xs, (tri.down_um, tri.up_um))?.points;
    let side = |inside: &dyn Fn(f64) -> bool| {
        let (f, k): (Vec<f64>, Vec<f64>) = xs
            .iter()
            .enumerate()
            .map(|(i, &x)| {
                if inside(x) {
                    (ret[i].force_un(), ret[i].stiffness_un_per_um())
                } else {
                    (loading.force_un[i], loading.stiffness_un_per_um[i])
                }
            })
            .unzip();
        Curve::from_nodes(loading.x0_um, loading.step_um, f, k)
    };
    let c = tri.center_um;
    Ok((side(&|x| x <= c), side(&|x| x >= c)))
}

/// The dynamics of a design that has `[dynamics]` (`None` when it has none: unknown).
pub fn of_design<M: ForceModel + ?Sized>(
    model: &M,
    analysis: &Analysis,
) -> Option<Result<DeviceDynamics, DynamicsError>> {
    let spec = model.design().dynamics?;
    Some(compute(model, analysis, &spec))
}

/// [`compute`] on a given curve (which must hold the analysis's equilibria), the same
/// curve both ways.
pub fn compute_on_curve(
    curve: &Curve,
    analysis: &Analysis,
    spec: &DynamicsSpec,
) -> Result<DeviceDynamics, DynamicsError> {
    compute_on_sides(curve, curve, analysis, spec)
}

/// [`compute`] on the curves a shuttle follows coming in from down and from up: each
/// side's crossing and open-loop sweep run on its own curve, released past (and
/// trapped behind) the point of no return of that direction (the return path's,
/// `Tristable::return_unstable_*_um`, which are the loading path's when the two paths
/// are one).
pub fn compute_on_sides(
    from_down_curve: &Curve,
    from_up_curve: &Curve,
    analysis: &Analysis,
    spec: &DynamicsSpec,
) -> Result<DeviceDynamics, DynamicsError> {
    let tri = analysis.tristable.ok_or_else(|| {
        DynamicsError::NotTristable(
            analysis
                .not_tristable_because
                .clone()
                .unwrap_or_else(|| "not three stable states".into()),
        )
    })?;
    let stiffness = |s: State| -> f64 {
        let x = tri.position_um(s);
        analysis
            .equilibria
            .iter()
            .filter(|e| e.kind == Stability::Stable)
            .min_by(|a, b| (a.x_um - x).abs().total_cmp(&(b.x_um - x).abs()))
            .map_or(f64::NAN, |e| e.stiffness_un_per_um)
    };
    let m = spec.mass_ng;
    let c = damping_coefficient(spec, stiffness(State::Center));
    if !(c.is_finite() && c > 0.0 && m.is_finite() && m > 0.0) {
        return Err(DynamicsError::Motion(format!(
            "mass {m} ng and damping {c} uN us/um must be positive and finite"
        )));
    }
    let states = State::ALL.map(|s| {
        let k = stiffness(s);
        StateDynamics {
            state: s,
            x_um: tri.position_um(s),
            stiffness_un_per_um: k,
            natural_frequency_khz: natural_frequency_khz(k, m),
            quality_factor: quality_factor(k, m, c),
            ring_down_us: ring_down_us(k, m, c),
            settle_us: settle_us(k, m, c),
        }
    });
    let shuttle = Shuttle {
        curve: from_up_curve,
        mass_ng: m,
        damping_un_us_per_um: c,
    };
    let shuttle_down = Shuttle {
        curve: from_down_curve,
        ..shuttle
    };
    // Each direction's points of no return: the return path's on the side it comes from.
    let tri_up = Tristable {
        unstable_high_um: tri.return_unstable_high_um,
        ..tri
    };
    let tri_down = Tristable {
        unstable_low_um: tri.return_unstable_low_um,
        ..tri
    };
    // The step budget: a hold of HOLD_RING_DOWNS ring-downs in at most MAX_HOLD_STEPS
    // steps, the preferred step stretched (up to MAX_STEP_STRETCH times) where needed,
    // the hold shortened beyond that.
    let ring_down_max = states.iter().map(|s| s.ring_down_us).fold(0.0, f64::max);
    let hold_wanted_us = (HOLD_RING_DOWNS * ring_down_max).min(MAX_HOLD_US);
    // One step for both sides: the one the stiffer curve needs.
    let stiffer = if from_down_curve.max_abs_stiffness_un_per_um()
        > from_up_curve.max_abs_stiffness_un_per_um()
    {
        from_down_curve
    } else {
        from_up_curve
    };
    let preferred = Integration::for_shuttle(stiffer, m, c);
    let stretch = hold_wanted_us / (MAX_HOLD_STEPS as f64 * preferred.step_us());
    let integration = if stretch > 1.0 {
        preferred.stretched(stretch.min(MAX_STEP_STRETCH))
    } else {
        preferred
    };
    let hold_us = hold_wanted_us.min(MAX_HOLD_STEPS as f64 * integration.step_us());
    let cc = tri.center_um;
    let near = NEAR_FRACTION * (tri.unstable_high_um - cc).min(cc - tri.unstable_low_um);
    let from_up = shuttle.crossing_from(
        tri_up.unstable_high_um - PASS_FRACTION * (tri_up.unstable_high_um - cc),
        cc,
        near,
        integration,
    )?;
    let from_down = shuttle_down.crossing_from(
        tri_down.unstable_low_um + PASS_FRACTION * (cc - tri_down.unstable_low_um),
        cc,
        near,
        integration,
    )?;
    // The shorter side; a symmetric device's two sides agree to rounding: call it up.
    let center_crossing_us = if from_up.crossing_us <= from_down.crossing_us * (1.0 + 1e-9) {
        from_up.crossing_us
    } else {
        from_down.crossing_us
    };

    let transitions = tri.transitions();
    let margin = open_loop_margin_un(&transitions);
    let sweep = |from: State| {
        let t = transitions
            .iter()
            .find(|t| t.from == from && t.to == State::Center)
            .expect("a tristable device has both transitions to center");
        let (shuttle, tri) = if from == State::Up {
            (&shuttle, &tri_up)
        } else {
            (&shuttle_down, &tri_down)
        };
        open_loop_to_center(shuttle, tri, t, margin, hold_us, integration, &states)
    };
    let open_loop_to_center = [sweep(State::Up), sweep(State::Down)];
    let integration_steps = from_up.steps
        + from_down.steps
        + open_loop_to_center
            .iter()
            .flat_map(|o| &o.forces)
            .map(|f| f.steps)
            .sum::<usize>();
    Ok(DeviceDynamics {
        mass_ng: m,
        damping_un_us_per_um: c,
        damping_given: spec.damping,
        states,
        crossing_from_up: from_up,
        crossing_from_down: from_down,
        center_crossing_us,
        max_period_us: center_crossing_us / SAMPLES_PER_CROSSING,
        open_loop_to_center,
        step_us: integration.step_us(),
        integration,
        integration_steps,
    })
}

/// The margin open loop keeps at each edge of a window, uN: [`MARGIN_FRACTION`] of the
/// narrowest non-empty bounded window (1 uN when there is none, as the controller).
pub fn open_loop_margin_un(transitions: &[Transition]) -> f64 {
    let narrowest = transitions
        .iter()
        .map(|t| t.width_un())
        .filter(|w| w.is_finite() && *w > 0.0)
        .fold(f64::INFINITY, f64::min);
    if narrowest.is_finite() {
        MARGIN_FRACTION * narrowest
    } else {
        1.0
    }
}

fn fmt_q(q: f64) -> String {
    if q >= 10.0 {
        format!("{q:.0}")
    } else {
        format!("{q:.1}")
    }
}

/// The sweep of constant forces across the window of `t` (an outer state to center).
fn open_loop_to_center(
    shuttle: &Shuttle<'_>,
    tri: &Tristable,
    t: &Transition,
    margin_un: f64,
    hold_us: f64,
    integration: Integration,
    states: &[StateDynamics; 3],
) -> OpenLoopToCenter {
    let from = t.from;
    let far = if from == State::Up {
        State::Down
    } else {
        State::Up
    };
    let mut result = OpenLoopToCenter {
        from,
        forces: Vec::new(),
        margin_un,
        hold_us,
        works: false,
        why: String::new(),
    };
    let (Some(lo), Some(hi)) = (t.force_min_un(), t.force_max_un()) else {
        result.why = format!("the {from} -> center window is unbounded: not a tristable window");
        return result;
    };
    if hi - lo <= 2.0 * margin_un {
        result.why = if hi <= lo {
            format!(
                "the {from} -> center window is empty (its bounds cross by {:.3} uN): no \
                 constant force makes this switch",
                lo - hi
            )
        } else {
            format!(
                "the {from} -> center window ({:.3} uN) is narrower than twice the margin \
                 open loop keeps from its edges ({margin_un:.3} uN)",
                hi - lo
            )
        };
        return result;
    }
    let (a, b) = (lo + margin_un, hi - margin_un);
    for i in 0..OPEN_LOOP_FORCES {
        let f = a + (b - a) * i as f64 / (OPEN_LOOP_FORCES - 1) as f64;
        result
            .forces
            .push(shuttle.hold_and_release(tri, from, f, hold_us, integration));
    }
    let n = result.forces.len();
    let ok = result.working_forces();
    let q = |s: State| {
        fmt_q(states[State::ALL.iter().position(|x| *x == s).unwrap_or(1)].quality_factor)
    };
    let damped = |s: State| {
        if states[State::ALL.iter().position(|x| *x == s).unwrap_or(1)].quality_factor > 0.5 {
            "underdamped"
        } else {
            "overdamped"
        }
    };
    let sweep_words = format!(
        "{n} constant forces from {a:+.3} to {b:+.3} uN ({margin_un:.3} uN kept from each edge), \
         each held {hold_us:.0} us then released,"
    );
    if ok > 0 {
        let (w, s) = result.working_range_un().unwrap_or((a, b));
        result.works = true;
        result.why = format!("{ok} of {sweep_words} end at rest in center ({w:+.3} .. {s:+.3} uN)");
        return result;
    }
    let through: Vec<&HeldForce> = result
        .forces
        .iter()
        .filter(|f| {
            matches!(f.ending, Ending::Rests(s) if s == far)
                || matches!(f.ending, Ending::LeftRange { x_um, .. } if tri.classify(x_um) == far)
        })
        .collect();
    let spare = through
        .iter()
        .filter_map(|f| f.far_barrier_spare_pj)
        .fold(f64::INFINITY, f64::min);
    let stayed = result
        .forces
        .iter()
        .filter(|f| matches!(f.ending, Ending::Rests(s) if s == from))
        .count();
    let moving = n - through.len() - stayed;
    let through_words = {
        let mut s = format!(
            "carries the {} shuttle (Q {} in {from}, {} at center) through center into {far}",
            damped(from),
            q(from),
            q(State::Center)
        );
        if spare.is_finite() {
            s.push_str(&format!(
                ": {} at the far barrier ({:+.3} um) with {spare:.1} pJ of kinetic energy to spare",
                if through.len() == 1 {
                    "it arrives"
                } else {
                    "even the closest call arrives"
                },
                if far == State::Down {
                    tri.unstable_low_um
                } else {
                    tri.unstable_high_um
                }
            ));
        }
        let flung = through
            .iter()
            .filter_map(|f| match f.ending {
                Ending::LeftRange {
                    x_um,
                    while_held: true,
                } => Some(x_um),
                _ => None,
            })
            .count();
        if flung == through.len() && flung > 0 {
            let (lo, hi) = shuttle.curve.range_um();
            s.push_str(&format!(
                "; the held force then pulls it on beyond {far}, out of the model's range \
                 ({:+.1} um)",
                if far == State::Down { lo } else { hi }
            ));
        }
        s
    };
    result.why = if through.len() == n {
        format!("every one of {sweep_words} {through_words}")
    } else {
        let mut parts = Vec::new();
        if !through.is_empty() {
            parts.push(format!("{} {through_words}", through.len()));
        }
        if stayed > 0 {
            parts.push(format!("{stayed} leave it in {from}"));
        }
        if moving > 0 {
            parts.push(format!(
                "{moving} leave it still moving or out of the model's range"
            ));
        }
        format!(
            "none of {sweep_words} ends at rest in center: {}",
            parts.join("; ")
        )
    };
    result
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::analyse;
    use crate::design::Design;
    use crate::model::Device;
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

    #[test]
    fn the_curve_energy_is_the_integral_of_its_force() {
        // A pure cubic force is represented exactly by the Hermite table.
        let curve = Curve::from_fn(-10.0, 10.0, 40, |x| {
            (x * x * x - 4.0 * x, 3.0 * x * x - 4.0)
        });
        for x in [-9.9, -3.3, 0.0, 1.7, 10.0] {
            let f = curve.force_un(x).unwrap();
            assert!((f - (x * x * x - 4.0 * x)).abs() < 1e-9, "F at {x}: {f}");
            let e = curve.energy_pj(x).unwrap();
            let exact = x.powi(4) / 4.0 - 2.0 * x * x;
            assert!((e - exact).abs() < 1e-9, "E at {x}: {e} vs {exact}");
        }
        assert_eq!(curve.force_un(10.01), None);
        assert_eq!(curve.force_un(f64::NAN), None);
    }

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

    #[test]
    fn the_step_budget_lengthens_the_step_then_shortens_the_hold() {
        let (_, device, a) = paper();
        let curve = Curve::from_model(&device, a.range_um, CURVE_STEP_UM).unwrap();
        let bound = 2 * MAX_CROSSING_STEPS + 2 * OPEN_LOOP_FORCES * MAX_FORCE_STEPS;
        // 10 ug, c = 0.001: a 2 ms hold at RK4's 0.025 us is 80 000 steps; a step 3.2
        // times longer (0.08 us, still 0.3 % of 1 / omega) keeps the whole hold.
        let heavy = DynamicsSpec {
            mass_ng: 10_000.0,
            damping: Damping::Coefficient(0.001),
        };
        let d = compute(&device, &a, &heavy).unwrap();
        let preferred = Integration::for_shuttle(&curve, heavy.mass_ng, 0.001);
        assert_eq!(
            preferred,
            Integration::Rk4 {
                step_us: MAX_STEP_US
            }
        );
        let stretch = d.step_us / MAX_STEP_US;
        assert!((stretch - 3.2).abs() < 1e-9, "{d:?}");
        assert!(d
            .open_loop_to_center
            .iter()
            .all(|o| o.hold_us == MAX_HOLD_US));
        assert!(d.integration_steps <= bound, "{}", d.integration_steps);
        // 1 ng, c = 0.001: RK4's step is 0.0053 us (the stiffest point), a 2 ms hold
        // 380 000 steps: five times the step and the hold 25 000 of them.
        let light = DynamicsSpec {
            mass_ng: 1.0,
            damping: Damping::Coefficient(0.001),
        };
        let d = compute(&device, &a, &light).unwrap();
        let preferred = Integration::for_shuttle(&curve, 1.0, 0.001);
        assert!(
            (d.step_us - MAX_STEP_STRETCH * preferred.step_us()).abs() < 1e-12,
            "{d:?}"
        );
        for o in &d.open_loop_to_center {
            assert!(
                (o.hold_us - MAX_HOLD_STEPS as f64 * d.step_us).abs() < 1e-9 && o.hold_us < 700.0,
                "{}",
                o.hold_us
            );
            assert!(
                o.why.contains(&format!("each held {:.0} us", o.hold_us)),
                "{}",
                o.why
            );
            assert!(o.forces.iter().all(|f| f.steps <= MAX_FORCE_STEPS));
        }
        assert!(d.integration_steps <= bound, "{}", d.integration_steps);
        // A crossing that would take more than its budget is given up, and says so.
        let well = Curve::from_fn(-20.0, 20.0, 400, |x| (2.0 * x, 2.0));
        let s = Shuttle {
            curve: &well,
            mass_ng: 20.0,
            damping_un_us_per_um: 0.45,
        };
        let e = s
            .crossing_from(5.0, 0.0, 0.5, Integration::Rk4 { step_us: 1e-5 })
            .unwrap_err();
        assert!(
            e.to_string().contains("500000 steps") && e.to_string().contains("the budget"),
            "{e}"
        );
    }

    fn paper() -> (Design, Device, Analysis) {
        let design = Design::paper_2009();
        let device = Device::new(&design);
        let a = analyse(&device).unwrap();
        (design, device, a)
    }

    #[test]
    fn the_paper_device_in_numbers() {
        let (design, device, a) = paper();
        let d = compute(&device, &a, &design.dynamics.unwrap()).unwrap();
        let center = d.state(State::Center);
        assert!(
            (center.stiffness_un_per_um - 2.6911).abs() < 1e-3,
            "{center:?}"
        );
        assert!(
            (center.natural_frequency_khz - 58.4).abs() < 0.1,
            "{center:?}"
        );
        assert!((center.quality_factor - 16.3).abs() < 0.05, "{center:?}");
        let up = d.state(State::Up);
        assert!((up.quality_factor - 8.5).abs() < 0.05, "{up:?}");
        assert!((up.ring_down_us - 88.9).abs() < 0.1, "{up:?}");
        // Symmetric device: both sides cross alike.
        assert!(
            (d.crossing_from_up.crossing_us - d.crossing_from_down.crossing_us).abs() < 1e-6,
            "{:?} {:?}",
            d.crossing_from_up,
            d.crossing_from_down
        );
        assert_eq!(d.max_period_us, d.center_crossing_us / SAMPLES_PER_CROSSING);
        // The underdamped shuttle snaps through center whatever constant force is held.
        for ol in &d.open_loop_to_center {
            assert!(!ol.works, "{}", ol.why);
            assert_eq!(ol.forces.len(), OPEN_LOOP_FORCES);
            assert!(ol.why.contains("through center"), "{}", ol.why);
        }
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

    #[test]
    fn a_heavily_damped_shuttle_can_switch_to_center_open_loop() {
        let (design, device, a) = paper();
        let spec = DynamicsSpec {
            mass_ng: design.dynamics.unwrap().mass_ng,
            damping: Damping::QualityFactor(0.7),
        };
        let d = compute(&device, &a, &spec).unwrap();
        for ol in &d.open_loop_to_center {
            assert!(ol.works, "{}", ol.why);
            let (w, s) = ol.working_range_un().unwrap();
            assert!(w.abs() <= s.abs());
        }
        // Slower than the paper's Q 16, and it still crosses (Q 0.7 > 1/2 at center).
        assert!(d.crossing_from_up.passed_center);
    }
}
