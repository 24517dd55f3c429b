//! The one builder of dttm-core's `DeviceTable` values.
//!
//! [`build`] solves a design with the full model, fits one cubic per table interval
//! (through the solver's force at both nodes, and by least squares to the
//! [`FIT_POINTS_PER_INTERVAL`] solver points of the interval; in Horner form), integrates
//! it for the energies, checks the result against the solver on a dense grid (with
//! dttm-core's own lookup, `ForceTable::force_un`: what the firmware will evaluate), and
//! returns a [`BuiltTable`]: the `&'static dttm_core::table::DeviceTable` itself and what
//! the builder measured on the way ([`BuildNotes`]). The code generator
//! ([`crate::codegen`]) prints it as Rust source; a tool or the simulator hands the table
//! to dttm-core's controller, which holds its table for `'static`.
//!
//! **Each build leaks its table once.** The table's data (the name, the coefficients and
//! energies of the force and return-path tables: 2 to 4 KB at the default 100 intervals)
//! and the `DeviceTable` itself are leaked when the build succeeds, after every solver
//! call has answered (a refused or failed build leaks nothing). So `DeviceTable`,
//! `ForceTable` and `ReturnPath` are defined once, in dttm-core, and the builder makes
//! them directly, rather than an owning copy of each field for field that a second step
//! converts. Nothing builds tables in a loop: the code generator builds once per file
//! it writes (`dttm table`, a build script), and the simulator once per design and
//! robust windows (`dttm_firmware_sim::sim::firmware_table_with` keeps what it made).
//! A lifetime on dttm-core's types (`DeviceTable<'a>`, borrowing the data from an owning
//! `BuiltTable`) was weighed and not taken: every firmware, the controller and
//! commissioning use the tables only as `'static`, and it would add a lifetime to the
//! signatures that name them in dttm-core, the simulator and both firmware crates for
//! the sake of a few KB per build.

use crate::analysis::{self, Analysis, State, Tristable};
use crate::design::{Design, DesignError};
use crate::dynamics::{self, shaped, DeviceDynamics, DynamicsError};
use crate::explore::variation::{RobustWindow, RobustWindows};
use crate::force_model::{CurvePoint, ForceModel, Model};
use crate::model::SolveError;
use dttm_core::table::{
    DeviceTable, Dynamics, Equilibria, ForceTable, OpenLoopVerdict, ReturnPath, ShapedPulses,
    SwitchWindow,
};
use std::fmt;
use std::ops::Deref;

/// Default number of table intervals: 100 cubics and 101 energies are 2004 bytes.
pub const DEFAULT_INTERVALS: usize = 100;
/// Solver points per interval that each cubic is fitted to.
pub const FIT_POINTS_PER_INTERVAL: usize = 24;
/// Dense check points per interval when the generator compares table and solver.
pub const CHECK_POINTS_PER_INTERVAL: usize = 16;

/// What to build (and, for the code generator, how to name it).
#[derive(Debug, Clone, PartialEq)]
pub struct TableOptions {
    /// Name of the generated static (`PAPER_2009`); empty: derived from the design name.
    pub ident: String,
    /// Path of the `dttm-core` crate as seen by the generated code (`::dttm_core`, or
    /// `crate` inside dttm-core itself).
    pub crate_path: String,
    /// Number of cubic intervals (2 ..= 65 536; [`DEFAULT_INTERVALS`] by default).
    pub intervals: usize,
    /// Table range, um; `None`: from the stable positions, half their distance beyond each.
    pub range_um: Option<(f64, f64)>,
    /// Robust windows to emit beside the nominal curve (`DeviceTable::robust_windows`),
    /// and what made them; `None`: a table of the nominal device only.
    pub robust: Option<RobustSpec>,
    /// Search a shaped open-loop profile to center where a constant force cannot make
    /// it ([`crate::dynamics::shaped`], on its default tolerance box), and emit it
    /// (`OpenLoopVerdict::Shaped`) where one works on every corner. On by default.
    pub shaped: bool,
}

/// Robust windows for a table, and the population they hold for.
#[derive(Debug, Clone, PartialEq)]
pub struct RobustSpec {
    /// The intersection of the windows of every sampled device
    /// ([`crate::explore::variation::robust_windows`]).
    pub windows: RobustWindows,
    /// Which tolerances, how many samples and which seed made them, in one line; the
    /// generated header repeats it.
    pub provenance: String,
}

impl Default for TableOptions {
    fn default() -> Self {
        TableOptions {
            ident: String::new(),
            crate_path: "::dttm_core".into(),
            intervals: DEFAULT_INTERVALS,
            range_um: None,
            robust: None,
            shaped: true,
        }
    }
}

/// Why no table was made.
#[derive(Debug, Clone, PartialEq)]
pub enum TableGenError {
    /// The design file was refused.
    Design(DesignError),
    /// The solver failed.
    Solve(SolveError),
    /// The design is valid but not tristable: dttm-core's tables describe three states.
    NotTristable(String),
    /// The options are unusable.
    Options(String),
    /// Writing the output failed.
    Io(String),
    /// The design's dynamics could not be worked out.
    Dynamics(DynamicsError),
}

impl fmt::Display for TableGenError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TableGenError::Design(e) => write!(f, "{e}"),
            TableGenError::Solve(e) => write!(f, "{e}"),
            TableGenError::NotTristable(why) => {
                write!(f, "the design is not tristable ({why}); no table was made")
            }
            TableGenError::Options(why) => write!(f, "bad table options: {why}"),
            TableGenError::Io(why) => write!(f, "{why}"),
            TableGenError::Dynamics(e) => write!(f, "{e}; no table was made"),
        }
    }
}

impl std::error::Error for TableGenError {}

impl From<DesignError> for TableGenError {
    fn from(e: DesignError) -> Self {
        TableGenError::Design(e)
    }
}

impl From<DynamicsError> for TableGenError {
    fn from(e: DynamicsError) -> Self {
        match e {
            DynamicsError::Solve(e) => TableGenError::Solve(e),
            e => TableGenError::Dynamics(e),
        }
    }
}

impl From<SolveError> for TableGenError {
    fn from(e: SolveError) -> Self {
        TableGenError::Solve(e)
    }
}

/// A built table: dttm-core's `DeviceTable`, its data leaked once for the rest of the
/// process (the module docs), and what the builder measured making it.
#[derive(Debug, Clone, PartialEq)]
pub struct BuiltTable {
    /// The table (its name, coefficients and energies leaked by [`build`]).
    pub table: &'static DeviceTable,
    /// What the builder measured and worked out on the way (in `f64`).
    pub notes: BuildNotes,
}

/// A built table reads as the table it holds (`b.force`, `b.windows`).
impl Deref for BuiltTable {
    type Target = DeviceTable;
    fn deref(&self) -> &DeviceTable {
        self.table
    }
}

/// What the builder knows of a table beyond its values: the generated header says it.
#[derive(Debug, Clone, PartialEq)]
pub struct BuildNotes {
    /// Bytes of table data in the firmware (coefficients and energies, f32).
    pub bytes: usize,
    /// Worst |table - solver| force over the dense check, uN.
    pub max_error_un: f64,
    /// Where that worst error occurs, um.
    pub worst_x_um: f64,
    /// Largest |force| in the table's range (dense check), uN.
    pub peak_force_un: f64,
    /// The table's range, um.
    pub range_um: (f64, f64),
    /// Position of the first node, um (the nodes lie `step_um` apart).
    pub x_min_um: f64,
    /// Node spacing, um.
    pub step_um: f64,
    /// The analysis whose equilibria and windows the table carries.
    pub analysis: Analysis,
    /// Its tristable part (`analysis.tristable`: a table exists only for one).
    pub tristable: Tristable,
    /// Where a part snaps inside the table's range, um (either path): the intervals that
    /// hold one are left out of `max_error_un` (a cubic cannot follow a jump).
    pub snaps_um: Vec<f64>,
    /// The return path's worst |table - solver| force (intervals holding a snap left
    /// out), uN; `None` without a return path.
    pub return_max_error_un: Option<f64>,
    /// The design's dynamics (`[dynamics]`) and what they demand of a controller;
    /// `None` when the design has no `[dynamics]`.
    pub dynamics: Option<DeviceDynamics>,
    /// The robust windows' spec, as given.
    pub robust: Option<RobustSpec>,
}

/// An identifier for a design name: ASCII letters and digits in upper case, every other
/// character `_`, and `DEVICE_` in front of a name that is empty or starts with a digit.
pub fn ident_for(name: &str) -> String {
    let mut s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_uppercase()
            } else {
                '_'
            }
        })
        .collect();
    if s.is_empty() || s.starts_with(|c: char| c.is_ascii_digit()) {
        s.insert_str(0, "DEVICE_");
    }
    s
}

/// The identifier the options name (or the design's), or why it is not one.
pub fn ident_of(design: &Design, opts: &TableOptions) -> Result<String, TableGenError> {
    let ident = if opts.ident.is_empty() {
        ident_for(&design.name)
    } else {
        opts.ident.clone()
    };
    if !ident.starts_with(|c: char| c.is_ascii_alphabetic() || c == '_')
        || !ident.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
    {
        return Err(TableGenError::Options(format!(
            "`{ident}` is not a Rust identifier"
        )));
    }
    Ok(ident)
}

/// The default table range of a tristable device: half the stable positions' distance
/// from the center beyond each of them.
pub fn default_range_um(t: &Tristable) -> (f64, f64) {
    (
        t.down_um - 0.5 * (t.center_um - t.down_um),
        t.up_um + 0.5 * (t.up_um - t.center_um),
    )
}

/// The analysis of a design and the range of its table, or why no table is made: the
/// options are unusable (intervals, range, identifier, robust windows) or the design is
/// not tristable.
fn checked(
    design: &Design,
    device: &Model,
    opts: &TableOptions,
) -> Result<(Analysis, Tristable, (f64, f64)), TableGenError> {
    if opts.intervals < 2 || opts.intervals > 65_536 {
        return Err(TableGenError::Options(format!(
            "intervals must lie between 2 and 65536, found {}",
            opts.intervals
        )));
    }
    let analysis = analysis::analyse(device)?;
    let Some(tri) = analysis.tristable else {
        return Err(TableGenError::NotTristable(
            analysis.not_tristable_because.clone().unwrap_or_default(),
        ));
    };
    let (lo, hi) = opts.range_um.unwrap_or_else(|| default_range_um(&tri));
    if !(lo.is_finite() && hi.is_finite() && lo < tri.down_um && hi > tri.up_um) {
        return Err(TableGenError::Options(format!(
            "the range [{lo}, {hi}] um must be finite and hold both stable positions ({:.3} and {:.3} um)",
            tri.down_um, tri.up_um
        )));
    }
    if let Some(r) = &opts.robust {
        robust_in_table_order(&tri, &r.windows)?;
    }
    ident_of(design, opts)?;
    Ok((analysis, tri, (lo, hi)))
}

/// Builds the tables of a design with the model its `[model] kind` names. Refused when
/// the options are unusable (intervals, range, identifier, robust windows) or the design
/// is not tristable; the solver's and the dynamics' errors pass through. A table made is
/// leaked, once (the module docs).
pub fn build(design: &Design, opts: &TableOptions) -> Result<BuiltTable, TableGenError> {
    // The model the design names (`[model] kind`; `dttm table --model` sets it).
    let device = Model::new(design);
    let (analysis, tri, (lo, hi)) = checked(design, &device, opts)?;
    let dynamics = dynamics::of_design(&device, &analysis).transpose()?;

    let n = opts.intervals;
    let h = (hi - lo) / n as f64;
    let fit_xs = crate::model::linspace(lo, hi, n * FIT_POINTS_PER_INTERVAL + 1);
    let check_xs = crate::model::linspace(lo, hi, n * CHECK_POINTS_PER_INTERVAL + 1);
    let outer = (tri.down_um, tri.up_um);
    let loading = device.loading_path(&fit_xs)?;
    let mut snaps_um: Vec<f64> = loading.snaps.iter().map(|s| s.x_um).collect();
    let returning = if analysis.has_return_path() {
        let rp = device.return_path(&fit_xs, outer)?;
        snaps_um.extend(rp.snaps.iter().map(|s| s.x_um));
        Some(rp)
    } else {
        None
    };
    snaps_um.sort_by(f64::total_cmp);
    let robust_windows = match &opts.robust {
        Some(r) => Some(in_table_array(&robust_in_table_order(&tri, &r.windows)?)),
        None => None,
    };
    let windows: Vec<RobustWindow> = tri.transitions().iter().map(|t| t.window).collect();
    let table_dynamics = match dynamics.as_ref() {
        None => None,
        Some(d) => Some(table_dynamics(design, d, &tri, opts.shaped)?),
    };
    let dense = device.curve(lo, hi, check_xs.len())?;
    let return_check = match &returning {
        Some(_) => Some(device.return_path(&check_xs, outer)?),
        None => None,
    };

    // Every solver call has answered: nothing fails from here on, and the fitted data
    // is leaked once, into the table's `ForceTable`s.
    let force = fit_table(&loading.points, n, lo, h);
    let return_path = returning.map(|rp| ReturnPath {
        force: fit_table(&rp.points, n, lo, h),
        unstable_low_um: tri.return_unstable_low_um as f32,
        unstable_high_um: tri.return_unstable_high_um as f32,
    });
    let n_bytes = n * 16 + (n + 1) * 4;
    let mut notes = BuildNotes {
        bytes: n_bytes * if analysis.has_return_path() { 2 } else { 1 },
        max_error_un: 0.0,
        worst_x_um: lo,
        peak_force_un: 0.0,
        range_um: (lo, hi),
        x_min_um: lo,
        step_um: h,
        analysis,
        tristable: tri,
        snaps_um,
        return_max_error_un: None,
        dynamics,
        robust: opts.robust.clone(),
    };
    let (worst_x, worst) = worst_error(&force, &notes, &dense);
    notes.max_error_un = worst;
    notes.worst_x_um = worst_x;
    notes.peak_force_un = dense.iter().map(|p| p.force_un().abs()).fold(0.0, f64::max);
    if let (Some(r), Some(rp)) = (&return_path, &return_check) {
        notes.return_max_error_un = Some(worst_error(&r.force, &notes, &rp.points).1);
    }
    let tri = &notes.tristable;
    let table = DeviceTable {
        name: Box::leak(design.name.clone().into_boxed_str()),
        fingerprint: design.fingerprint(),
        model: design.model_kind,
        force,
        equilibria: Equilibria {
            down_um: tri.down_um as f32,
            unstable_low_um: tri.unstable_low_um as f32,
            center_um: tri.center_um as f32,
            unstable_high_um: tri.unstable_high_um as f32,
            up_um: tri.up_um as f32,
        },
        windows: in_table_array(&windows),
        peak_force_un: threshold_peak_un(tri) as f32,
        max_table_error_un: worst as f32,
        robust_windows,
        dynamics: table_dynamics,
        return_path,
    };
    Ok(BuiltTable {
        table: Box::leak(Box::new(table)),
        notes,
    })
}

/// Largest |force| of the four thresholds (the curve's extremes between D and U), uN.
fn threshold_peak_un(tri: &Tristable) -> f64 {
    [
        tri.max_center_high,
        tri.min_low_center,
        tri.max_down_low,
        tri.min_high_up,
    ]
    .iter()
    .map(|e| e.force_un.abs())
    .fold(0.0, f64::max)
}

/// The first six of `v` as an array (a tristable device has six transitions), `or`
/// where one is missing.
fn in_order<T: Copy>(v: &[T], or: T) -> [T; 6] {
    std::array::from_fn(|i| v.get(i).copied().unwrap_or(or))
}

/// Six windows of the analysis as a table's (`f32`) array.
fn in_table_array(ws: &[RobustWindow]) -> [SwitchWindow; 6] {
    let empty = SwitchWindow {
        from: State::Center,
        to: State::Center,
        force_min_un: None,
        force_max_un: None,
    };
    let ws: Vec<SwitchWindow> = ws.iter().map(|w| w.map(|v| v as f32)).collect();
    in_order(&ws, empty)
}

/// The cubics of `n` intervals of width `h` from `lo` fitted to a path sampled at
/// [`FIT_POINTS_PER_INTERVAL`] points per interval, and the node energies: integrated
/// from the solver's energy at the first node, so that the table's energy is exactly the
/// integral of its force. The coefficients and energies are leaked (the module docs).
fn fit_table<P: CurvePoint>(samples: &[P], n: usize, lo: f64, h: f64) -> ForceTable {
    let coeffs: Vec<[f32; 4]> = samples
        .chunks(FIT_POINTS_PER_INTERVAL)
        .take(n)
        .enumerate()
        .map(|(i, chunk)| {
            let end = &samples[(i + 1) * FIT_POINTS_PER_INTERVAL];
            fit_interval(chunk, end)
        })
        .collect();
    let mut energies = Vec::with_capacity(n + 1);
    let mut e = samples[0].energy_pj();
    energies.push(e as f32);
    for c in &coeffs {
        let c: [f64; 4] = c.map(f64::from);
        e += h * (c[0] + c[1] / 2.0 + c[2] / 3.0 + c[3] / 4.0);
        energies.push(e as f32);
    }
    ForceTable {
        x_min_um: lo as f32,
        step_um: h as f32,
        inv_step: (1.0 / h) as f32,
        coeffs: Box::leak(coeffs.into_boxed_slice()),
        energy_pj: Box::leak(energies.into_boxed_slice()),
    }
}

/// The robust windows in the order of the nominal device's transitions (the order of
/// `DeviceTable::windows`), or why they cannot go into its table.
pub fn robust_in_table_order(
    tri: &Tristable,
    robust: &RobustWindows,
) -> Result<Vec<RobustWindow>, TableGenError> {
    if robust.tristable == 0 {
        return Err(TableGenError::Options(
            "no sampled device is tristable: there are no robust windows".into(),
        ));
    }
    tri.transitions()
        .iter()
        .map(|t| {
            robust.get(t.from, t.to).copied().ok_or_else(|| {
                TableGenError::Options(format!(
                    "the robust windows lack the transition {} -> {}",
                    t.from, t.to
                ))
            })
        })
        .collect()
}

/// The cubic of one interval: it passes through the solver's force at both nodes (so
/// the table is continuous) and fits the points in between by least squares, which
/// on this curve's sharp centre region is several times closer than the Hermite cubic.
/// `chunk` starts at the interval's first node; `end` is its last node.
fn fit_interval<P: CurvePoint>(chunk: &[P], end: &P) -> [f32; 4] {
    let (x0, f0) = (chunk[0].x_um(), chunk[0].force_un());
    let (x1, f1) = (end.x_um(), end.force_un());
    // p(t) = f0 + (f1 - f0) t + t (1 - t) (alpha + beta t): normal equations in alpha, beta.
    let (mut saa, mut sab, mut sbb, mut sa, mut sb) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for p in &chunk[1..] {
        let t = (p.x_um() - x0) / (x1 - x0);
        let r = p.force_un() - f0 - (f1 - f0) * t;
        let u = t * (1.0 - t);
        let v = u * t;
        saa += u * u;
        sab += u * v;
        sbb += v * v;
        sa += u * r;
        sb += v * r;
    }
    let det = saa * sbb - sab * sab;
    let (alpha, beta) = if det.abs() > 1e-300 {
        ((sa * sbb - sb * sab) / det, (saa * sb - sab * sa) / det)
    } else {
        (0.0, 0.0)
    };
    [
        f0 as f32,
        (f1 - f0 + alpha) as f32,
        (beta - alpha) as f32,
        (-beta) as f32,
    ]
}

/// The largest |table - solver| force of `force` over `points`, and where: the table
/// evaluated by dttm-core's own lookup (`ForceTable::force_un`, at the point's position
/// rounded to `f32`, as a firmware evaluates it; the last node's slack of a thousandth
/// of an interval is that lookup's), a point outside the table's range an infinite
/// error. The intervals (of `notes`' grid) that hold a snap are left out (a cubic cannot
/// follow a jump).
pub fn worst_error<P: CurvePoint>(
    force: &ForceTable,
    notes: &BuildNotes,
    points: &[P],
) -> (f64, f64) {
    let interval = |x: f64| ((x - notes.x_min_um) / notes.step_um).floor() as i64;
    let snapped: Vec<i64> = notes.snaps_um.iter().map(|&x| interval(x)).collect();
    let mut worst = (notes.range_um.0, 0.0);
    for p in points {
        let i = interval(p.x_um());
        if snapped.iter().any(|&k| {
            k == i || (k == i - 1 && p.x_um() == notes.x_min_um + i as f64 * notes.step_um)
        }) {
            continue;
        }
        let err = match force.force_un(p.x_um() as f32) {
            Ok(f) => (f64::from(f) - p.force_un()).abs(),
            Err(_) => f64::INFINITY,
        };
        if err > worst.1 || err.is_nan() {
            worst = (p.x_um(), err);
        }
    }
    worst
}

/// The table's dynamics: the constant-force verdicts ([`open_loop_verdicts`]) and,
/// with `shaped`, where a switch to center cannot be made with a constant force, the
/// shaped profile that works on every corner of [`shaped::default_box`] (its verdict
/// then [`OpenLoopVerdict::Shaped`]), timed in the table's default control period.
fn table_dynamics(
    design: &Design,
    d: &DeviceDynamics,
    tri: &Tristable,
    shaped: bool,
) -> Result<Dynamics, TableGenError> {
    let mut open_loop = in_order(&open_loop_verdicts(d, tri), OpenLoopVerdict::Unknown);
    let mut shaped_to_center = [None; 2];
    let to_center = [(2, State::Up), (3, State::Down)];
    if shaped && to_center.iter().any(|(i, _)| !open_loop[*i].can_work()) {
        let tick = shaped::default_tick_us(d.max_period_us);
        let sides = shaped::shaped_to_center(design, &shaped::default_box(), tick)?;
        for (k, (i, from)) in to_center.iter().enumerate() {
            let Some(side) = sides.iter().find(|p| p.from == *from) else {
                continue;
            };
            if open_loop[*i].can_work() || side.verdict != shaped::ShapedVerdict::Robust {
                continue;
            }
            if let Some([push, brake]) = side.pulses {
                open_loop[*i] = OpenLoopVerdict::Shaped;
                shaped_to_center[k] = Some(ShapedPulses {
                    push_un: push.force_un as f32,
                    push_us: push.duration_us.round() as u32,
                    brake_un: brake.force_un as f32,
                    brake_us: brake.duration_us.round() as u32,
                });
            }
        }
    }
    Ok(Dynamics {
        mass_ng: d.mass_ng as f32,
        damping_un_us_per_um: d.damping_un_us_per_um as f32,
        center_crossing_us: d.center_crossing_us as f32,
        max_period_us: d.max_period_us as f32,
        open_loop,
        shaped_to_center,
    })
}

/// The open-loop verdicts of a tristable device (`tri`) with dynamics `d`, in the order
/// of `tri.transitions()` (a table's `windows`): up -> center and down -> center from
/// the analysis's open-loop sweep to center ([`dynamics::OpenLoopToCenter`]): works when
/// some held force ends at rest in center; else carried through when some force ends in
/// (or is flung out of the model's range towards) the opposite outer state; else an
/// empty window when no force fitted it; else no rest. The switches away from center
/// work with any force beyond the threshold; the direct up <-> down push is not
/// simulated (unknown).
pub fn open_loop_verdicts(d: &DeviceDynamics, tri: &Tristable) -> Vec<OpenLoopVerdict> {
    let to_center = |from: State| {
        let Some(ol) = d.open_loop_to_center.iter().find(|o| o.from == from) else {
            return OpenLoopVerdict::Unknown;
        };
        if ol.works {
            return OpenLoopVerdict::Works;
        }
        if ol.forces.is_empty() {
            return OpenLoopVerdict::EmptyWindow;
        }
        let far = if from == State::Up {
            State::Down
        } else {
            State::Up
        };
        let through = ol.forces.iter().any(|f| match f.ending {
            dynamics::Ending::Rests(s) => s == far,
            dynamics::Ending::LeftRange { x_um, .. } => tri.classify(x_um) == far,
            dynamics::Ending::StillMoving => false,
        });
        if through {
            OpenLoopVerdict::CarriedThrough
        } else {
            OpenLoopVerdict::NoRest
        }
    };
    tri.transitions()
        .iter()
        .map(|t| match (t.from, t.to) {
            (State::Center, _) => OpenLoopVerdict::Works,
            (from, State::Center) => to_center(from),
            _ => OpenLoopVerdict::Unknown,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_built_table_holds_the_built_values_and_is_checked_by_dttm_cores_lookup() {
        let d = Design::paper_2009();
        let b = build(&d, &TableOptions::default()).unwrap();
        let t: &'static DeviceTable = b.table;
        assert_eq!(t.name, d.name);
        assert_eq!(t.force.coeffs.len(), DEFAULT_INTERVALS);
        assert_eq!(t.force.energy_pj.len(), DEFAULT_INTERVALS + 1);
        assert_eq!(t.max_table_error_un, b.notes.max_error_un as f32);
        assert_eq!(t.window(State::Center, State::Up), Some(&t.windows[0]));
        // The builder's error check evaluates the table with dttm-core's lookup: over the
        // whole range, both ends included (the last node within the lookup's slack), and
        // nothing beyond it.
        let (lo, hi) = b.notes.range_um;
        for i in 0..=1000 {
            let x = lo + (hi - lo) * f64::from(i) / 1000.0;
            assert!(t.force.force_un(x as f32).is_ok(), "x = {x}");
        }
        assert!(t.force.force_un((hi + 0.1) as f32).is_err());
        assert!(t.force.force_un(f32::NAN).is_err());
        let dense = Model::new(&d).curve(lo, hi, 1601).unwrap();
        assert_eq!(
            worst_error(&t.force, &b.notes, &dense).1,
            b.notes.max_error_un
        );
    }
}
