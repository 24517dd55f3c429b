//! Independent on purpose: this plant keeps its own integrator and curve, not
//! dttm-tables' `ode` and `curve` (a check must not share the code it checks).
//!
//! An independent plant for the closed-loop controller: a shuttle written apart from the
//! simulator (dttm-firmware-sim) and from [`crate::foreign`], so that a test of the
//! controller on it is a test against something the controller was not tuned on.
//!
//! What differs from both on purpose:
//!
//! - **The curve** is a clamped cubic spline through the model's force values
//!   ([`Spline`]; C2, slopes at the two ends from the model's stiffness), on a grid of its
//!   own, not a Hermite table of force and stiffness. Its energy is the spline's exact
//!   integral, anchored to the model's energy at the first node.
//! - **Hysteresis** ([`DeviceCurve`]): a design whose parts snap has more than one branch
//!   of equilibria over part of the travel. The plant keeps the branch it is on: the
//!   loading branch out from center, the snapped branch of each side on the way back in,
//!   switching where the branch it is on ends (the folds that the model's loading and
//!   return paths report). At a switch the shuttle keeps its position and speed; the
//!   energy of the snap is lost (the part rings down far faster than the shuttle moves).
//! - **The integrator** is an adaptive Dormand-Prince 5(4) pair with its continuous
//!   extension ([`Plant::advance`]); stops and folds are located on the continuous
//!   extension (an event inside a step), not at the end of a fixed step.
//! - **The actuator** is a first-order lag integrated with the shuttle (a third state),
//!   after the command is quantised to the actuator's resolution and multiplied by a gain
//!   error. **The sensor** ([`Sensor`]) adds a fixed offset and Gaussian noise and
//!   quantises to its LSB.
//! - **The truth** ([`Plant::fate`]): where the shuttle comes to rest if nothing more is
//!   commanded, found by running a copy of the plant on, released, until its mechanical
//!   energy lies below the barriers of the basin it is in on the branch it is on (the
//!   basin bounded by that branch's own unstable zeros). Never the firmware table's.
//!
//! Promises: [`Plant::advance`] keeps the local error of every step within its tolerances
//! (relative 1e-8, absolute 1e-9 in um, um/us and uN) or ends with
//! [`PlantError::StepTooSmall`]; a curve that the model cannot solve, or whose snaps are
//! not one fold out and one back per side, is an error naming the design and why.
//!
//! Why not an ODE crate: the command changes at every control period (a discontinuity the
//! integration must restart at), and stops and folds need event location on the
//! continuous extension. The Rust DOPRI5 crates offer a stop callback at best and carry
//! nalgebra; this is 150 lines, checked in `tests/independent_plants.rs` against the
//! closed form of a damped oscillator and against energy balance.

use dttm_core::controller::{
    ActuatorLimits, Controller, ControllerState, Event, Fault, Inputs, Outputs, Phase, Reading,
};
use dttm_core::drive;
use dttm_core::table::State;
use dttm_tables::design::{Design, ModelKind};
use dttm_tables::force_model::{CurvePoint, ForceModel, Model};
use dttm_tables::random::{stream, Distribution, Rng, StandardNormal, Xoshiro256PlusPlus};
use std::collections::BTreeMap;
use std::fmt;

/// A clamped cubic spline of force on a uniform grid, with its integral (the energy).
#[derive(Debug, Clone)]
pub struct Spline {
    x0_um: f64,
    h_um: f64,
    force_un: Vec<f64>,
    /// Second derivatives of the force at the nodes, uN/um^2.
    curvature: Vec<f64>,
    /// Energy at each node, pJ (the integral of the force from the first node, plus the
    /// first node's energy).
    energy_pj: Vec<f64>,
}

impl Spline {
    /// The spline through `force_un` at `x0_um + i h_um`, with the slopes at the two ends
    /// given (`slope_lo`, `slope_hi`, uN/um) and the energy `energy0_pj` at the first node.
    pub fn clamped(
        x0_um: f64,
        h_um: f64,
        force_un: Vec<f64>,
        (slope_lo, slope_hi): (f64, f64),
        energy0_pj: f64,
    ) -> Spline {
        let n = force_un.len();
        assert!(n >= 3 && h_um > 0.0, "a spline needs 3 nodes and a step");
        let f = &force_un;
        let h = h_um;
        // Tridiagonal system for the second derivatives (Thomas algorithm).
        let mut a = vec![h / 6.0; n];
        let mut b = vec![2.0 * h / 3.0; n];
        let mut c = vec![h / 6.0; n];
        let mut d = vec![0.0; n];
        for i in 1..n - 1 {
            d[i] = (f[i + 1] - 2.0 * f[i] + f[i - 1]) / h;
        }
        b[0] = h / 3.0;
        d[0] = (f[1] - f[0]) / h - slope_lo;
        a[0] = 0.0;
        b[n - 1] = h / 3.0;
        d[n - 1] = slope_hi - (f[n - 1] - f[n - 2]) / h;
        c[n - 1] = 0.0;
        for i in 1..n {
            let w = a[i] / b[i - 1];
            b[i] -= w * c[i - 1];
            d[i] -= w * d[i - 1];
        }
        let mut m = vec![0.0; n];
        m[n - 1] = d[n - 1] / b[n - 1];
        for i in (0..n - 1).rev() {
            m[i] = (d[i] - c[i] * m[i + 1]) / b[i];
        }
        let mut e = vec![energy0_pj; n];
        for i in 1..n {
            // The exact integral of the cubic over one cell.
            e[i] = e[i - 1] + h * (f[i - 1] + f[i]) / 2.0 - h * h * h * (m[i - 1] + m[i]) / 24.0;
        }
        Spline {
            x0_um,
            h_um,
            force_un: force_un.clone(),
            curvature: m,
            energy_pj: e,
        }
    }

    /// The range of the nodes, um.
    pub fn range_um(&self) -> (f64, f64) {
        let n = self.force_un.len() - 1;
        (self.x0_um, self.x0_um + n as f64 * self.h_um)
    }

    /// Force (uN), stiffness dF/dx (uN/um) and energy (pJ) at `x`; beyond the nodes the
    /// end's tangent line continues (its energy the matching parabola).
    pub fn eval(&self, x: f64) -> (f64, f64, f64) {
        let n = self.force_un.len() - 1;
        let h = self.h_um;
        let u = (x - self.x0_um) / h;
        let (lo, hi) = self.range_um();
        if u < 0.0 || u > n as f64 {
            let (xe, i) = if u < 0.0 { (lo, 0) } else { (hi, n) };
            let (f, k, e) = self.eval_cell(if i == 0 { 0 } else { n - 1 }, xe);
            let dx = x - xe;
            return (f + k * dx, k, e + f * dx + 0.5 * k * dx * dx);
        }
        let i = (u.floor() as usize).min(n - 1);
        self.eval_cell(i, x)
    }

    fn eval_cell(&self, i: usize, x: f64) -> (f64, f64, f64) {
        let h = self.h_um;
        let xi = self.x0_um + i as f64 * h;
        let a = (xi + h - x) / h; // weight of node i
        let b = 1.0 - a;
        let (f0, f1) = (self.force_un[i], self.force_un[i + 1]);
        let (m0, m1) = (self.curvature[i], self.curvature[i + 1]);
        let f = a * f0 + b * f1 + ((a * a * a - a) * m0 + (b * b * b - b) * m1) * h * h / 6.0;
        let k = (f1 - f0) / h + (-(3.0 * a * a - 1.0) * m0 + (3.0 * b * b - 1.0) * m1) * h / 6.0;
        // Energy: the integral of f from node i to x (t = b h).
        let t = b * h;
        let int_lin = f0 * t + (f1 - f0) * t * t / (2.0 * h);
        // The integrals of (a^3 - a) and (b^3 - b) over dx = h db from 0 to b.
        let ia = h * ((1.0 - (1.0 - b).powi(4)) / 4.0 - (1.0 - (1.0 - b).powi(2)) / 2.0);
        let ib = h * (b.powi(4) / 4.0 - b * b / 2.0);
        let e = self.energy_pj[i] + int_lin + (ia * m0 + ib * m1) * h * h / 6.0;
        (f, k, e)
    }
}

/// One branch of the device's equilibria: a spline over the positions where the branch
/// exists (`lo_um ..= hi_um`; beyond, the branch has ended at a fold).
#[derive(Debug, Clone)]
pub struct Branch {
    /// Which branch, for messages.
    pub name: &'static str,
    /// The force along it.
    pub spline: Spline,
    /// Where it exists, um (infinite when it runs on).
    pub lo_um: f64,
    /// Where it exists, um.
    pub hi_um: f64,
    /// Its zeros within `lo_um ..= hi_um`, increasing, with whether each is stable.
    pub zeros: Vec<(f64, bool)>,
}

impl Branch {
    fn new(name: &'static str, spline: Spline, lo_um: f64, hi_um: f64) -> Branch {
        let (a, b) = spline.range_um();
        let zeros = zeros_of(&spline, lo_um.max(a), hi_um.min(b));
        Branch {
            name,
            spline,
            lo_um,
            hi_um,
            zeros,
        }
    }

    fn contains(&self, x: f64) -> bool {
        x >= self.lo_um && x <= self.hi_um
    }
}

/// The zeros of a spline on `[lo, hi]`, from sign changes at a fine sampling, refined by
/// bisection; each with its stability (a rising force is a stable zero).
fn zeros_of(s: &Spline, lo: f64, hi: f64) -> Vec<(f64, bool)> {
    let n = ((hi - lo) / (0.25 * s.h_um)).ceil().max(1.0) as usize;
    let dx = (hi - lo) / n as f64;
    let mut out = Vec::new();
    let mut xa = lo;
    let mut fa = s.eval(lo).0;
    for i in 1..=n {
        let xb = lo + i as f64 * dx;
        let fb = s.eval(xb).0;
        if fa == 0.0 {
            out.push((xa, s.eval(xa).1 > 0.0));
        } else if fb != 0.0 && (fa > 0.0) != (fb > 0.0) {
            let (mut l, mut r) = (xa, xb);
            for _ in 0..80 {
                let m = 0.5 * (l + r);
                if (s.eval(m).0 > 0.0) == (fa > 0.0) {
                    l = m;
                } else {
                    r = m;
                }
            }
            let x = 0.5 * (l + r);
            out.push((x, s.eval(x).1 > 0.0));
        }
        xa = xb;
        fa = fb;
    }
    out
}

/// The device's force as the plant meets it: one branch, or (a design whose parts snap)
/// the loading branch about center and one snapped branch on each side.
#[derive(Debug, Clone)]
pub struct DeviceCurve {
    /// What it is, for messages.
    pub name: String,
    /// The branches; index 0 is the one through center.
    pub branches: Vec<Branch>,
    /// The stable points D, C, U (over all branches), um.
    pub stable_um: [f64; 3],
}

/// Why a curve could not be built.
#[derive(Debug, Clone, PartialEq)]
pub struct CurveError(pub String);

impl fmt::Display for CurveError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for CurveError {}

/// `n + 1` points from `lo` to `hi`.
fn grid(lo: f64, hi: f64, step: f64) -> (Vec<f64>, f64) {
    let n = ((hi - lo) / step).ceil().max(2.0) as usize;
    let h = (hi - lo) / n as f64;
    ((0..=n).map(|i| lo + i as f64 * h).collect(), h)
}

/// The spline through the model's points; `folds`: whether the branch ends at a fold at
/// its low and its high end. There the force has a square-root singularity (its slope
/// runs to infinity at the fold), which no polynomial follows: the end is clamped to the
/// slope of the last cell instead of the model's slope there, and the spline is off the
/// branch within about one cell of the fold only (where the shuttle spends nanoseconds).
fn spline_of<P: CurvePoint>(xs: &[f64], h: f64, pts: &[P], folds: (bool, bool)) -> Spline {
    let f: Vec<f64> = pts.iter().map(|p| p.force_un()).collect();
    let n = f.len();
    let lo = if folds.0 {
        (f[1] - f[0]) / h
    } else {
        pts[0].stiffness_un_per_um()
    };
    let hi = if folds.1 {
        (f[n - 1] - f[n - 2]) / h
    } else {
        pts[n - 1].stiffness_un_per_um()
    };
    Spline::clamped(xs[0], h, f, (lo, hi), pts[0].energy_pj())
}

impl DeviceCurve {
    /// A single-branch curve of `f(x) -> (F, dF/dx, E)` sampled on `[lo, hi]`.
    pub fn from_fn(
        name: &str,
        (lo, hi): (f64, f64),
        step_um: f64,
        f: impl Fn(f64) -> (f64, f64, f64),
    ) -> Result<DeviceCurve, CurveError> {
        let (xs, h) = grid(lo, hi, step_um);
        let v: Vec<(f64, f64, f64)> = xs.iter().map(|&x| f(x)).collect();
        let force = v.iter().map(|p| p.0).collect();
        let s = Spline::clamped(lo, h, force, (v[0].1, v[v.len() - 1].1), v[0].2);
        let b = Branch::new("single", s, f64::NEG_INFINITY, f64::INFINITY);
        DeviceCurve::of(name.into(), vec![b])
    }

    /// `design`'s whole-device curve in model `kind` over `-range_um ..= range_um`, the
    /// spline's nodes about `step_um` apart; with the snapped branches when a part snaps.
    pub fn from_model(
        design: &Design,
        kind: ModelKind,
        range_um: f64,
        step_um: f64,
    ) -> Result<DeviceCurve, CurveError> {
        let name = format!("{} ({})", design.name, kind.as_str());
        let err = |what: &str, e: String| CurveError(format!("{name}: {what}: {e}"));
        let model = Model::of_kind(design, kind);
        let (xs, h) = grid(-range_um, range_um, step_um);
        let loading = model
            .loading_path(&xs)
            .map_err(|e| err("the loading path", e.to_string()))?;
        let whole = spline_of(&xs, h, &loading.points, (false, false));
        if loading.snaps.is_empty() {
            let b = Branch::new("loading", whole, f64::NEG_INFINITY, f64::INFINITY);
            return DeviceCurve::of(name, vec![b]);
        }
        // One fold out from center on each side.
        let out_lo: Vec<f64> = loading
            .snaps
            .iter()
            .map(|s| s.x_um)
            .filter(|&x| x < 0.0)
            .collect();
        let out_hi: Vec<f64> = loading
            .snaps
            .iter()
            .map(|s| s.x_um)
            .filter(|&x| x > 0.0)
            .collect();
        let [fold_out_lo] = out_lo[..] else {
            return Err(err("loading snaps below center", format!("{out_lo:?}")));
        };
        let [fold_out_hi] = out_hi[..] else {
            return Err(err("loading snaps above center", format!("{out_hi:?}")));
        };
        // The outer stable states, on the snapped side of each fold.
        let z = zeros_of(&whole, -range_um, range_um);
        let down = z.iter().find(|&&(x, s)| s && x < fold_out_lo).map(|p| p.0);
        let up = z
            .iter()
            .rev()
            .find(|&&(x, s)| s && x > fold_out_hi)
            .map(|p| p.0);
        let (Some(down), Some(up)) = (down, up) else {
            return Err(err(
                "outer stable states",
                format!("none beyond the folds: {z:?}"),
            ));
        };
        let ret = model
            .return_path(&xs, (down, up))
            .map_err(|e| err("the return path", e.to_string()))?;
        let back_lo: Vec<f64> = ret
            .snaps
            .iter()
            .map(|s| s.x_um)
            .filter(|&x| x < 0.0)
            .collect();
        let back_hi: Vec<f64> = ret
            .snaps
            .iter()
            .map(|s| s.x_um)
            .filter(|&x| x > 0.0)
            .collect();
        let [fold_back_lo] = back_lo[..] else {
            return Err(err("return snaps below center", format!("{back_lo:?}")));
        };
        let [fold_back_hi] = back_hi[..] else {
            return Err(err("return snaps above center", format!("{back_hi:?}")));
        };
        if !(fold_out_lo < fold_back_lo && fold_back_hi < fold_out_hi) {
            return Err(err(
                "folds",
                format!(
                    "out at {fold_out_lo} / {fold_out_hi}, back at {fold_back_lo} / {fold_back_hi}: no hysteresis"
                ),
            ));
        }
        // Each branch on its own grid, its nodes strictly inside where it exists (a node
        // on the fold itself would be on either branch).
        let eps = 1e-6;
        let (xi, hi_) = grid(fold_out_lo + eps, fold_out_hi - eps, step_um);
        let inner = model
            .loading_path(&xi)
            .map_err(|e| err("the loading branch", e.to_string()))?;
        let inner = Branch::new(
            "loading",
            spline_of(&xi, hi_, &inner.points, (true, true)),
            fold_out_lo,
            fold_out_hi,
        );
        let (xl, hl) = grid(-range_um, fold_back_lo - eps, step_um);
        let low = model
            .return_path(&xl, (down, up))
            .map_err(|e| err("the return branch below center", e.to_string()))?;
        let low = Branch::new(
            "snapped below center",
            spline_of(&xl, hl, &low.points, (false, true)),
            f64::NEG_INFINITY,
            fold_back_lo,
        );
        let (xh, hh) = grid(fold_back_hi + eps, range_um, step_um);
        let high = model
            .return_path(&xh, (down, up))
            .map_err(|e| err("the return branch above center", e.to_string()))?;
        let high = Branch::new(
            "snapped above center",
            spline_of(&xh, hh, &high.points, (true, false)),
            fold_back_hi,
            f64::INFINITY,
        );
        DeviceCurve::of(name, vec![inner, low, high])
    }

    fn of(name: String, branches: Vec<Branch>) -> Result<DeviceCurve, CurveError> {
        let stable: Vec<f64> = {
            let mut v: Vec<f64> = branches
                .iter()
                .flat_map(|b| b.zeros.iter().filter(|z| z.1).map(|z| z.0))
                .collect();
            v.sort_by(f64::total_cmp);
            v.dedup_by(|a, b| (*a - *b).abs() < 1e-6);
            v
        };
        let c = stable
            .iter()
            .position(|x| x.abs() < 3.0)
            .ok_or_else(|| CurveError(format!("{name}: no stable center in {stable:?}")))?;
        if c == 0 || c + 1 >= stable.len() {
            return Err(CurveError(format!(
                "{name}: not tristable: stable points {stable:?}"
            )));
        }
        let stable_um = [stable[c - 1], stable[c], stable[c + 1]];
        Ok(DeviceCurve {
            name,
            branches,
            stable_um,
        })
    }

    /// The state whose stable point is nearest `x`.
    pub fn nearest_state(&self, x: f64) -> State {
        let s = &self.stable_um;
        if x < 0.5 * (s[0] + s[1]) {
            State::Down
        } else if x > 0.5 * (s[1] + s[2]) {
            State::Up
        } else {
            State::Center
        }
    }

    /// The stable position of `s`, um.
    pub fn stable_of(&self, s: State) -> f64 {
        self.stable_um[s as usize]
    }

    /// The unstable zeros of the branch through center (the points of no return out from
    /// center), um.
    pub fn unstable_out_um(&self) -> (f64, f64) {
        let z = &self.branches[0].zeros;
        let lo = z
            .iter()
            .filter(|z| !z.1 && z.0 < 0.0)
            .map(|z| z.0)
            .fold(f64::NEG_INFINITY, f64::max);
        let hi = z
            .iter()
            .filter(|z| !z.1 && z.0 > 0.0)
            .map(|z| z.0)
            .fold(f64::INFINITY, f64::min);
        (lo, hi)
    }

    /// The index of a branch that exists at `x`, other than `not` (the first found).
    fn branch_at(&self, x: f64, not: usize) -> Option<usize> {
        (0..self.branches.len()).find(|&i| i != not && self.branches[i].contains(x))
    }
}

/// The plant's constants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantParams {
    /// Moving mass, ng.
    pub mass_ng: f64,
    /// Viscous damping, uN us/um.
    pub damping_un_us_per_um: f64,
    /// The actuator's time constant, us (a first-order lag; 0: none).
    pub lag_us: f64,
    /// Actual / commanded force.
    pub gain: f64,
    /// The actuator's force step, uN: a command is rounded to a multiple of it (0: none).
    pub resolution_un: f64,
    /// Travel stops (below, above), um, and the restitution at them.
    pub stops_um: Option<(f64, f64, f64)>,
}

impl PlantParams {
    /// 20 ng and 0.45 uN us/um (the paper design's `[dynamics]`), a 0.64 us lag of the
    /// force (the simulator's 250 kHz amplifier, but acting on the force itself, as in a
    /// biased push-pull drive whose force is linear in the drive voltage: the simulator's
    /// unbiased comb drive goes with V^2, so its force decays twice as fast on a release),
    /// no gain error, 0.11 uN steps, free travel.
    pub fn paper() -> PlantParams {
        PlantParams {
            mass_ng: 20.0,
            damping_un_us_per_um: 0.45,
            lag_us: 0.64,
            gain: 1.0,
            resolution_un: 0.11,
            stops_um: None,
        }
    }
}

/// Why the plant could not go on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PlantError {
    /// The step size fell below 1e-9 us at `t_us`.
    StepTooSmall {
        /// Where, us.
        t_us: f64,
    },
    /// The branch the shuttle was on ended at `x_um` and no other exists there.
    NoBranch {
        /// Where, um.
        x_um: f64,
    },
}

/// What the plant counted.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PlantCounts {
    /// Accepted and rejected steps.
    pub steps: u64,
    /// Rejected steps.
    pub rejected: u64,
    /// Impacts at a stop.
    pub impacts: u64,
    /// Branch switches (a part snapped).
    pub snaps: u64,
}

/// The shuttle on its device: `m x'' + c x' + F_branch(x) = f_a`, `tau f_a' = g q(u) - f_a`.
#[derive(Debug, Clone)]
pub struct Plant {
    /// The device.
    pub curve: DeviceCurve,
    /// Constants.
    pub params: PlantParams,
    /// Position, um.
    pub x_um: f64,
    /// Velocity, um/us.
    pub v_um_per_us: f64,
    /// The actuator's force now, uN.
    pub actuator_un: f64,
    /// The force the actuator heads for (the last command, quantised, times the gain), uN.
    pub target_un: f64,
    /// The branch the shuttle is on.
    pub branch: usize,
    /// Time, us.
    pub t_us: f64,
    /// Counts.
    pub counts: PlantCounts,
    /// Work the actuator has done on the shuttle since the start, pJ.
    pub actuator_work_pj: f64,
    /// The last accepted step, us (the next starts from it).
    h_us: f64,
}

/// Relative and absolute tolerances of a step.
const RTOL: f64 = 1e-8;
const ATOL: f64 = 1e-9;

/// The Dormand-Prince 5(4) tableau (the system is autonomous within a period: the nodes
/// c_i are not needed).
const A: [[f64; 6]; 7] = [
    [0.0; 6],
    [0.2, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
    [
        19372.0 / 6561.0,
        -25360.0 / 2187.0,
        64448.0 / 6561.0,
        -212.0 / 729.0,
        0.0,
        0.0,
    ],
    [
        9017.0 / 3168.0,
        -355.0 / 33.0,
        46732.0 / 5247.0,
        49.0 / 176.0,
        -5103.0 / 18656.0,
        0.0,
    ],
    [
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
    ],
];
/// The fifth-order solution minus the embedded fourth-order one.
const E: [f64; 7] = [
    71.0 / 57600.0,
    0.0,
    -71.0 / 16695.0,
    71.0 / 1920.0,
    -17253.0 / 339200.0,
    22.0 / 525.0,
    -1.0 / 40.0,
];
/// The continuous extension (Hairer, Norsett & Wanner, DOPRI5's `contd5`).
const D: [f64; 7] = [
    -12715105075.0 / 11282082432.0,
    0.0,
    87487479700.0 / 32700410799.0,
    -10690763975.0 / 1880347072.0,
    701980252875.0 / 199316789632.0,
    -1453857185.0 / 822651844.0,
    69997945.0 / 29380423.0,
];

/// x, v, the actuator's force, and the work the actuator has done on the shuttle (pJ; not
/// error-controlled: it is an output, not a state the motion depends on).
type Y = [f64; 4];
const NY: usize = 4;

/// One step's continuous extension: `y(theta)` for theta in 0..=1.
struct Dense {
    r: [Y; 5],
}

impl Dense {
    fn at(&self, th: f64) -> Y {
        let r = &self.r;
        let mut y = [0.0; NY];
        for (i, yi) in y.iter_mut().enumerate() {
            *yi = r[0][i]
                + th * (r[1][i] + (1.0 - th) * (r[2][i] + th * (r[3][i] + (1.0 - th) * r[4][i])));
        }
        y
    }
}

impl Plant {
    /// A plant at rest at the device's center.
    pub fn new(curve: DeviceCurve, params: PlantParams) -> Plant {
        let x = curve.stable_um[1];
        Plant {
            curve,
            params,
            x_um: x,
            v_um_per_us: 0.0,
            actuator_un: 0.0,
            target_un: 0.0,
            branch: 0,
            t_us: 0.0,
            counts: PlantCounts::default(),
            actuator_work_pj: 0.0,
            h_us: 0.05,
        }
    }

    /// Puts the shuttle at rest at the stable point of `s`, on a branch that holds it.
    pub fn place_at(&mut self, s: State) {
        let x = self.curve.stable_of(s);
        self.x_um = x;
        self.v_um_per_us = 0.0;
        self.actuator_un = 0.0;
        self.target_un = 0.0;
        self.branch = (0..self.curve.branches.len())
            .find(|&i| {
                let b = &self.curve.branches[i];
                b.contains(x) && b.zeros.iter().any(|z| z.1 && (z.0 - x).abs() < 1e-6)
            })
            .unwrap_or(0);
    }

    /// The force the actuator heads for after a command of `f_un`: rounded to the
    /// actuator's step, times its gain.
    pub fn command(&mut self, f_un: f32) {
        let p = &self.params;
        let f = f64::from(f_un);
        let q = if p.resolution_un > 0.0 {
            (f / p.resolution_un).round() * p.resolution_un
        } else {
            f
        };
        self.target_un = p.gain * q;
        if p.lag_us <= 0.0 {
            self.actuator_un = self.target_un;
        }
    }

    /// Device force (uN), stiffness and energy on the current branch at `x`.
    pub fn device_at(&self, x: f64) -> (f64, f64, f64) {
        self.curve.branches[self.branch].spline.eval(x)
    }

    /// Kinetic plus device energy, pJ.
    pub fn mechanical_energy_pj(&self) -> f64 {
        0.5 * self.params.mass_ng * self.v_um_per_us * self.v_um_per_us
            + self.device_at(self.x_um).2
    }

    fn deriv(&self, y: &Y) -> Y {
        let p = &self.params;
        let (f, _, _) = self.device_at(y[0]);
        let fa = if p.lag_us > 0.0 { y[2] } else { self.target_un };
        let dfa = if p.lag_us > 0.0 {
            (self.target_un - y[2]) / p.lag_us
        } else {
            0.0
        };
        [
            y[1],
            (fa - f - p.damping_un_us_per_um * y[1]) / p.mass_ng,
            dfa,
            fa * y[1],
        ]
    }

    /// Where an event happens along `y(theta)` of a step, if it does: `(theta, kind)` of
    /// the first, found by bisection on the continuous extension.
    fn first_event(&self, dense: &Dense) -> Option<(f64, EventKind)> {
        // Is there an event at y? (a stop passed while moving outwards, or the branch's
        // end passed).
        let test = |y: &Y| -> Option<EventKind> {
            let b = &self.curve.branches[self.branch];
            if let Some((lo, hi, _)) = self.params.stops_um {
                if (y[0] < lo && y[1] < 0.0) || (y[0] > hi && y[1] > 0.0) {
                    return Some(EventKind::Stop);
                }
            }
            if !b.contains(y[0]) {
                return Some(EventKind::Fold);
            }
            None
        };
        // Sampled inside the step too: a short excursion can begin and end within it.
        const SAMPLES: usize = 8;
        let mut prev = 0.0;
        for k in 1..=SAMPLES {
            let th = k as f64 / SAMPLES as f64;
            if let Some(kind) = test(&dense.at(th)) {
                let (mut a, mut b) = (prev, th);
                for _ in 0..60 {
                    let m = 0.5 * (a + b);
                    if test(&dense.at(m)).is_some() {
                        b = m;
                    } else {
                        a = m;
                    }
                }
                return Some((b, kind));
            }
            prev = th;
        }
        None
    }

    /// Integrates `dt_us` under the last command.
    pub fn advance(&mut self, dt_us: f64) -> Result<(), PlantError> {
        // Time within this call, us: an absolute clock of 1e5 us and more would leave a
        // remainder below any step size in its rounding.
        let mut t = 0.0;
        let mut y: Y = [
            self.x_um,
            self.v_um_per_us,
            self.actuator_un,
            self.actuator_work_pj,
        ];
        let mut k1 = self.deriv(&y);
        while t < dt_us * (1.0 - 1e-12) {
            // The remainder of the period may be tiny; the step control's own size may not.
            let h = self.h_us.min(dt_us - t);
            if self.h_us < 1e-9 {
                return Err(PlantError::StepTooSmall {
                    t_us: self.t_us + t,
                });
            }
            let mut k = [[0.0; NY]; 7];
            k[0] = k1;
            for s in 1..7 {
                let mut ys = y;
                for (j, kj) in k.iter().enumerate().take(s) {
                    for i in 0..NY {
                        ys[i] += h * A[s][j] * kj[i];
                    }
                }
                k[s] = self.deriv(&ys);
            }
            // k[6] was evaluated at the fifth-order solution (FSAL).
            let mut y1 = y;
            for (j, kj) in k.iter().enumerate().take(6) {
                for i in 0..NY {
                    y1[i] += h * A[6][j] * kj[i];
                }
            }
            let mut err2 = 0.0;
            for i in 0..3 {
                let e: f64 = (0..7).map(|j| E[j] * k[j][i]).sum::<f64>() * h;
                let sc = ATOL + RTOL * y[i].abs().max(y1[i].abs());
                err2 += (e / sc) * (e / sc);
            }
            let err = (err2 / 3.0).sqrt();
            self.counts.steps += 1;
            if err > 1.0 {
                self.counts.rejected += 1;
                self.h_us = h * (0.9 * err.powf(-0.2)).max(0.2);
                continue;
            }
            let mut r = [[0.0; NY]; 5];
            for i in 0..NY {
                r[0][i] = y[i];
                r[1][i] = y1[i] - y[i];
                r[2][i] = h * k[0][i] - r[1][i];
                r[3][i] = r[1][i] - h * k[6][i] - r[2][i];
                r[4][i] = h * (0..7).map(|j| D[j] * k[j][i]).sum::<f64>();
            }
            let dense = Dense { r };
            let grow = if err > 0.0 {
                (0.9 * err.powf(-0.2)).clamp(0.2, 5.0)
            } else {
                5.0
            };
            let next_h = (h * grow).min(0.5);
            match self.first_event(&dense) {
                None => {
                    y = y1;
                    k1 = k[6];
                    t += h;
                    // Only a full step sets the next: one cut short by the period's end
                    // says nothing of the scale.
                    if h >= self.h_us {
                        self.h_us = next_h;
                    }
                }
                Some((th, kind)) => {
                    y = dense.at(th);
                    t += th * h;
                    match kind {
                        EventKind::Stop => {
                            let (lo, hi, e) = self.params.stops_um.expect("a stop event");
                            y[0] = if y[0] < 0.5 * (lo + hi) { lo } else { hi };
                            y[1] *= -e;
                            self.counts.impacts += 1;
                        }
                        EventKind::Fold => {
                            let Some(nb) = self.curve.branch_at(y[0], self.branch) else {
                                return Err(PlantError::NoBranch { x_um: y[0] });
                            };
                            self.branch = nb;
                            self.counts.snaps += 1;
                        }
                    }
                    k1 = self.deriv(&y);
                    self.h_us = (th * h).max(1e-3);
                }
            }
        }
        self.t_us += dt_us;
        self.x_um = y[0];
        self.v_um_per_us = y[1];
        self.actuator_work_pj = y[3];
        self.actuator_un = if self.params.lag_us > 0.0 {
            y[2]
        } else {
            self.target_un
        };
        Ok(())
    }

    /// The state the shuttle is trapped in now, if it is: released (no force now or to
    /// come), its mechanical energy below the energy of both unstable zeros (or branch
    /// ends) that bound its basin on the branch it is on.
    pub fn trapped(&self) -> Option<State> {
        if self.target_un != 0.0 || self.actuator_un.abs() > 1e-6 {
            return None;
        }
        let b = &self.curve.branches[self.branch];
        let x = self.x_um;
        let below = b
            .zeros
            .iter()
            .filter(|z| !z.1 && z.0 < x)
            .map(|z| z.0)
            .fold(b.lo_um, f64::max);
        let above = b
            .zeros
            .iter()
            .filter(|z| !z.1 && z.0 > x)
            .map(|z| z.0)
            .fold(b.hi_um, f64::min);
        let stable = b
            .zeros
            .iter()
            .find(|z| z.1 && z.0 > below && z.0 < above)?
            .0;
        let e = self.mechanical_energy_pj();
        let barrier = |xb: f64| {
            if xb.is_finite() {
                b.spline.eval(xb).2
            } else {
                f64::INFINITY
            }
        };
        (e < barrier(below) && e < barrier(above)).then(|| self.curve.nearest_state(stable))
    }

    /// Where the shuttle ends if nothing more is commanded: a copy run on, released, in
    /// 5 us chunks until it is trapped (at most 20 ms). `None`: not trapped by then.
    pub fn fate(&self) -> Option<State> {
        let mut p = self.clone();
        p.command(0.0);
        for _ in 0..4000 {
            if let Some(s) = p.trapped() {
                return Some(s);
            }
            p.advance(5.0).ok()?;
        }
        None
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum EventKind {
    Stop,
    Fold,
}

/// The position readout: truth plus offset plus Gaussian noise, quantised.
#[derive(Debug, Clone)]
pub struct Sensor {
    /// Fixed offset, um.
    pub offset_um: f64,
    /// White noise, um rms.
    pub noise_um: f64,
    /// Quantisation step, um (0: none).
    pub lsb_um: f64,
    rng: Xoshiro256PlusPlus,
}

impl Sensor {
    /// A readout with the given offset, noise and LSB, its noise drawn from `seed`.
    pub fn new(offset_um: f64, noise_um: f64, lsb_um: f64, seed: u64) -> Sensor {
        Sensor {
            offset_um,
            noise_um,
            lsb_um,
            rng: stream(seed, SENSOR_STREAM),
        }
    }

    /// A harsher readout than the simulator's: +0.1 um offset, 0.03 um rms, 0.025 um LSB.
    pub fn rough(seed: u64) -> Sensor {
        Sensor::new(0.1, 0.03, 0.025, seed)
    }

    /// A perfect readout.
    pub fn perfect() -> Sensor {
        Sensor::new(0.0, 0.0, 0.0, 0)
    }

    /// One reading of a shuttle at `x_um`.
    pub fn read(&mut self, x_um: f64) -> f32 {
        let noise = if self.noise_um > 0.0 {
            let z: f64 = StandardNormal.sample(&mut self.rng);
            self.noise_um * z
        } else {
            0.0
        };
        let v = x_um + self.offset_um + noise;
        let q = if self.lsb_um > 0.0 {
            (v / self.lsb_um).round() * self.lsb_um
        } else {
            v
        };
        q as f32
    }
}

/// How one switch ended, judged by the plant's truth ([`Plant::fate`]): the drive loop's
/// one outcome, with this plant's failure.
pub type Outcome = dttm_core::drive::Outcome<PlantError>;

pub use dttm_firmware_sim::tally::fault_kind;

/// Counts over a run of switches: the one tally of the simulator and the host tests
/// ([`Tally::drive`]), and what this rig measures besides.
#[derive(Debug, Clone)]
pub struct Tally {
    /// Switches by outcome, faults by kind, durations (the first 6 failures kept).
    pub drive: dttm_firmware_sim::tally::Tally,
    /// The reasons of the retries (failed tries that did not end the switch, and those
    /// that did), by kind: what a `TriesExhausted` was made of.
    pub retries: BTreeMap<String, usize>,
    /// Releases moved on after a fall-back.
    pub releases_moved: usize,
    /// Settle phases (from a release until the controller leaves settling) in which the
    /// actuator did net positive work on the shuttle beyond 1 pJ: the brake, which only
    /// opposes the velocity it measured, pumped energy in.
    pub pumping_settles: usize,
    /// The most net work the actuator did in one settle phase, pJ.
    pub max_settle_work_pj: f64,
    /// Commands beyond the actuator's limits or not finite.
    pub limit_violations: usize,
    /// The largest |force| commanded, uN.
    pub peak_command_un: f64,
    /// The farthest the shuttle went from center, um.
    pub max_excursion_um: f64,
}

impl Default for Tally {
    fn default() -> Tally {
        Tally {
            drive: dttm_firmware_sim::tally::Tally::keeping(6),
            retries: BTreeMap::new(),
            releases_moved: 0,
            pumping_settles: 0,
            max_settle_work_pj: 0.0,
            limit_violations: 0,
            peak_command_un: 0.0,
            max_excursion_um: 0.0,
        }
    }
}

impl Tally {
    /// Verified share, %.
    pub fn success_pct(&self) -> f64 {
        100.0 * self.drive.verified as f64 / self.drive.switches.max(1) as f64
    }

    /// All faults.
    pub fn fault_count(&self) -> usize {
        self.drive.fault_count()
    }

    fn count_settle(&mut self, work_pj: f64) {
        if work_pj > 1.0 {
            self.pumping_settles += 1;
        }
        if work_pj > self.max_settle_work_pj || self.max_settle_work_pj == 0.0 {
            self.max_settle_work_pj = self.max_settle_work_pj.max(work_pj);
        }
    }
}

impl fmt::Display for Tally {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let d = &self.drive;
        write!(
            f,
            "{}/{} verified ({:.2} %), {} faults {:?}, retries {:?}, {} releases moved, {} settles pumped (max {:+.1} pJ), {} false claims, {} missed, {} timeouts, {} plant failures, {} limit violations, peak command {:.2} uN, longest switch {} us (mean {:.0}), max |x| {:.2} um",
            d.verified,
            d.switches,
            self.success_pct(),
            self.fault_count(),
            d.faults,
            self.retries,
            self.releases_moved,
            self.pumping_settles,
            self.max_settle_work_pj,
            d.false_claims,
            d.missed,
            d.timeouts,
            d.plant_failures,
            self.limit_violations,
            self.peak_command_un,
            d.longest_us,
            d.mean_us,
            self.max_excursion_um
        )?;
        if !d.first_failures.is_empty() {
            write!(f, "; first failures:{}", d.first_failures_words())?;
        }
        Ok(())
    }
}

/// The controller, the plant and the sensor, stepped together every control period.
pub struct Rig {
    /// The controller.
    pub ctrl: Controller,
    /// The plant.
    pub plant: Plant,
    /// The readout.
    pub sensor: Sensor,
    /// Now, us.
    pub now_us: u64,
    /// The control period, us.
    pub period_us: u64,
    /// A switch still running after this long ends the rig's wait, us.
    pub max_switch_us: u64,
    /// Print every step of these switch numbers to stderr.
    pub watch: Vec<usize>,
    switch_no: usize,
    rng: Xoshiro256PlusPlus,
}

/// The rig's plant and sensor as the drive loop sees them, counting into a [`Tally`].
struct Stepped<'a> {
    plant: &'a mut Plant,
    sensor: &'a mut Sensor,
    now_us: &'a mut u64,
    period_us: u64,
    limits: ActuatorLimits,
    t: &'a mut Tally,
    /// Net actuator work over the current settle phase, pJ (None: not settling).
    settle_work: Option<f64>,
    trace: bool,
}

impl drive::Plant for Stepped<'_> {
    type Error = PlantError;

    fn now_us(&mut self) -> u64 {
        *self.now_us
    }

    fn inputs(&mut self, now_us: u64) -> Result<Inputs, Fault> {
        Ok(Inputs {
            position: Some(Reading {
                x_um: self.sensor.read(self.plant.x_um),
                at_us: now_us,
            }),
        })
    }

    /// Checks a command against the limits (counted), then hands it to the plant.
    fn apply(&mut self, force_un: f32) -> Result<(), Fault> {
        let l = self.limits;
        if !force_un.is_finite() || force_un > l.max_up_un || force_un < -l.max_down_un {
            self.t.limit_violations += 1;
        }
        self.t.peak_command_un = self.t.peak_command_un.max(f64::from(force_un).abs());
        self.plant.command(force_un);
        Ok(())
    }

    fn advance(&mut self, _next_step_at_us: u64) -> Result<(), PlantError> {
        let w0 = self.plant.actuator_work_pj;
        self.plant.advance(self.period_us as f64)?;
        if let Some(w) = self.settle_work.as_mut() {
            *w += self.plant.actuator_work_pj - w0;
        }
        *self.now_us += self.period_us;
        Ok(())
    }

    fn observe(&mut self, ctrl: &mut Controller, now_us: u64, out: Option<&Outputs>) {
        let settling = matches!(
            ctrl.state(),
            ControllerState::Switching {
                phase: Phase::Settling,
                ..
            }
        );
        match (settling, self.settle_work) {
            (true, None) => self.settle_work = Some(0.0),
            (false, Some(w)) => {
                self.t.count_settle(w);
                self.settle_work = None;
            }
            _ => {}
        }
        self.t.max_excursion_um = self.t.max_excursion_um.max(self.plant.x_um.abs());
        if self.trace {
            self.print_step(ctrl, now_us, out);
        }
        while let Some(e) = ctrl.pop_event() {
            match e {
                Event::Retry { after, .. } => {
                    *self.t.retries.entry(fault_kind(&after)).or_insert(0) += 1
                }
                Event::ReleaseMoved { .. } => self.t.releases_moved += 1,
                _ => {}
            }
        }
    }
}

impl Stepped<'_> {
    fn print_step(&self, ctrl: &mut Controller, now_us: u64, out: Option<&Outputs>) {
        let (f, _, _) = self.plant.device_at(self.plant.x_um);
        eprintln!(
            "{:8} x {:8.3} v {:7.3} cmd {:7.2} act {:7.2} dev {:7.2} br {} {:?}",
            now_us,
            self.plant.x_um,
            self.plant.v_um_per_us,
            out.map_or(f32::NAN, |o| o.force_un),
            self.plant.actuator_un,
            f,
            self.plant.branch,
            ctrl.state()
        );
        for e in ctrl.events().iter() {
            eprintln!("           {e:?}");
        }
    }
}

impl Rig {
    /// A rig at `now_us = 0`, stepping at the controller's configured period.
    pub fn new(ctrl: Controller, plant: Plant, sensor: Sensor, seed: u64) -> Rig {
        let period_us = u64::from(ctrl.config().period_us);
        Rig {
            ctrl,
            plant,
            sensor,
            now_us: 0,
            period_us,
            max_switch_us: 20_000,
            watch: Vec::new(),
            switch_no: 0,
            rng: stream(seed, TARGET_STREAM),
        }
    }

    /// The controller apart from the rest, the rest as the drive loop's plant.
    fn split<'a>(&'a mut self, t: &'a mut Tally, trace: bool) -> (&'a mut Controller, Stepped<'a>) {
        let limits = self.ctrl.config().limits;
        (
            &mut self.ctrl,
            Stepped {
                plant: &mut self.plant,
                sensor: &mut self.sensor,
                now_us: &mut self.now_us,
                period_us: self.period_us,
                limits,
                t,
                settle_work: None,
                trace,
            },
        )
    }

    /// `us` of idling: the controller stepped with readings, the plant released.
    pub fn idle(&mut self, us: u64, t: &mut Tally) -> Result<(), PlantError> {
        let end = self.now_us + us;
        let (ctrl, mut p) = self.split(t, false);
        while *p.now_us < end {
            let now = *p.now_us;
            let _ = drive::step(ctrl, &mut p, now);
            drive::Plant::advance(&mut p, u64::MAX)?;
        }
        Ok(())
    }

    /// One switch to `target`, judged by the plant's truth; counts go into `t`.
    pub fn switch(&mut self, target: State, t: &mut Tally) -> Outcome {
        let no = self.switch_no;
        self.switch_no += 1;
        let trace = self.watch.contains(&no);
        let start = self.now_us;
        let from = self.plant.fate();
        if trace {
            eprintln!(
                "switch #{no}: {from:?} -> {target} at {} us; plant stable points {:?}, learned {:?}",
                self.now_us,
                self.plant.curve.stable_um,
                self.ctrl.learned()
            );
        }
        let limit = self.max_switch_us;
        let (ctrl, mut p) = self.split(t, trace);
        let ended = drive::switch(ctrl, &mut p, target, limit);
        if let Some(w) = p.settle_work {
            p.t.count_settle(w);
        }
        let fate = match ended {
            drive::Ended::Reported(_) => p.plant.fate(),
            _ => None,
        };
        let outcome = Outcome::judge(ended, target, fate, ctrl.config().mode);
        if trace {
            eprintln!("switch #{no} ended: {outcome:?}");
        }
        let took = self.now_us - start;
        t.drive.add(no, from, target, &outcome, took);
        // Drain the log (a long run would only count drops).
        while self.ctrl.pop_event().is_some() {}
        outcome
    }

    /// `n` switches to random targets: another state than where the shuttle ends (one in
    /// twenty: the state it is in, which must verify at once), each followed by 0-40 us
    /// of idling.
    pub fn random_switches(&mut self, n: usize) -> Tally {
        let mut t = Tally::default();
        for _ in 0..n {
            let here = self.plant.fate();
            let draw = next_u64(&mut self.rng);
            let target = match here {
                Some(h) if draw % 20 == 0 => h,
                Some(h) => {
                    let others: Vec<State> =
                        State::ALL.iter().copied().filter(|&s| s != h).collect();
                    others[((draw >> 8) % 2) as usize]
                }
                None => State::ALL[((draw >> 8) % 3) as usize],
            };
            if matches!(self.switch(target, &mut t), Outcome::PlantFailed(_)) {
                break;
            }
            let gap = (next_u64(&mut self.rng) >> 16) % 41;
            if self.idle(gap, &mut t).is_err() {
                t.drive.plant_failures += 1;
                break;
            }
        }
        t
    }

    /// The controller's state (for messages).
    pub fn controller_state(&self) -> ControllerState {
        self.ctrl.state()
    }
}

fn next_u64(r: &mut Xoshiro256PlusPlus) -> u64 {
    r.next_u64()
}

/// The ids of this module's random streams ([`dttm_tables::random::stream`]).
const SENSOR_STREAM: u64 = 0x1d_5e50;
const TARGET_STREAM: u64 = 0x1d_7a46;

/// The events of a controller's log, drained (for a test that looks at them).
pub fn drain_events(ctrl: &mut Controller) -> Vec<Event> {
    let mut v = Vec::new();
    while let Some(e) = ctrl.pop_event() {
        v.push(e);
    }
    v
}
