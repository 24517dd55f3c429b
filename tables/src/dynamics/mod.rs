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

mod crossing;
mod integration;
mod open_loop;
mod radau;
pub mod shaped;
mod shuttle;
mod time_scales;

pub use crate::ode::Motion;
pub use crossing::Crossing;
pub use integration::Integration;
use open_loop::open_loop_to_center;
pub use open_loop::{open_loop_margin_un, Ending, HeldForce, OpenLoopToCenter};
pub use shuttle::{Curve, Shuttle};
pub use time_scales::{
    damping_coefficient, damping_for_quality_factor, motion_rate_per_us, natural_frequency_khz,
    quality_factor, ring_down_us, settle_us, step_us,
};

use crate::analysis::{Analysis, Stability, State, Tristable};
use crate::design::{Damping, DynamicsSpec};
use crate::force_model::{CurvePoint, ForceModel};
use crate::model::SolveError;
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
    let nodes = shuttle::model_nodes(model, analysis.range_um, CURVE_STEP_UM)?;
    let curve = Curve::from_nodes(&nodes.0, &nodes.1, &nodes.2);
    match analysis.tristable {
        Some(tri) if analysis.has_return_path() => {
            let (from_down, from_up) = inward_curves(model, &nodes, &tri)?;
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
    (xs, loading_f, loading_k): &shuttle::Nodes,
    tri: &Tristable,
) -> Result<(Curve, Curve), SolveError> {
    let ret = model.return_path(xs, (tri.down_um, tri.up_um))?.points;
    let side = |inside: &dyn Fn(f64) -> bool| {
        let (f, k): (Vec<f64>, Vec<f64>) = xs
            .iter()
            .enumerate()
            .map(|(i, &x)| {
                if inside(x) {
                    (ret[i].force_un(), ret[i].stiffness_un_per_um())
                } else {
                    (loading_f[i], loading_k[i])
                }
            })
            .unzip();
        Curve::from_nodes(xs, &f, &k)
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
    let (states, m, c) = state_dynamics(&tri, analysis, spec)?;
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
    let (integration, hold_us) =
        budgeted_integration(from_down_curve, from_up_curve, m, c, &states);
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

/// Each stable state's small-oscillation dynamics, with the mass and the damping
/// coefficient (given, or from the Q at center); an error unless both are positive and
/// finite.
fn state_dynamics(
    tri: &Tristable,
    analysis: &Analysis,
    spec: &DynamicsSpec,
) -> Result<([StateDynamics; 3], f64, f64), DynamicsError> {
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
    Ok((states, m, c))
}

/// The step budget: the scheme and step for both sides (the one the stiffer curve
/// needs), and how long each open-loop force is held, us.
fn budgeted_integration(
    from_down_curve: &Curve,
    from_up_curve: &Curve,
    m: f64,
    c: f64,
    states: &[StateDynamics; 3],
) -> (Integration, f64) {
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
    (integration, hold_us)
}

#[cfg(test)]
pub(super) mod test_support {
    use crate::analysis::{analyse, Analysis};
    use crate::design::Design;
    use crate::model::Device;

    /// The paper's design, its device and its analysis.
    pub(in crate::dynamics) fn paper() -> (Design, Device, Analysis) {
        let design = Design::paper_2009();
        let device = Device::new(&design);
        let a = analyse(&device).unwrap();
        (design, device, a)
    }
}

#[cfg(test)]
mod tests {
    use super::test_support::paper;
    use super::*;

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
}
