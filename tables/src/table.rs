//! The one builder of dttm-core's `DeviceTable` values.
//!
//! [`build`] solves a design with the full model, fits one cubic per table interval
//! (through the solver's force at both nodes, and by least squares to the
//! [`FIT_POINTS_PER_INTERVAL`] solver points of the interval; in Horner form), integrates
//! it for the energies, checks the result against the solver on a dense grid, and
//! returns a [`BuiltTable`]: every value of a `dttm_core::table::DeviceTable`, with the
//! data its slices point to owned here, and what the builder measured on the way
//! ([`BuildNotes`]). The code generator ([`crate::codegen`]) prints it as Rust source;
//! a tool or the simulator takes a `&'static DeviceTable` of it with
//! [`BuiltTable::leak`] (dttm-core's controller holds its table for `'static`).

use crate::analysis::{self, Analysis, State, Tristable};
use crate::design::{Design, DesignError, ModelKind};
use crate::dynamics::{self, shaped, DeviceDynamics, DynamicsError};
use crate::explore::variation::{RobustWindow, RobustWindows};
use crate::force_model::{CurvePoint, ForceModel, Model};
use crate::model::SolveError;
use dttm_core::table::{
    DeviceTable, Dynamics, Equilibria, ForceTable, OpenLoopVerdict, ReturnPath, ShapedPulses,
    SwitchWindow,
};
use std::fmt;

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

/// A `ForceTable`'s values, its coefficients and energies owned.
#[derive(Debug, Clone, PartialEq)]
pub struct BuiltForceTable {
    /// Position of the first node, um.
    pub x_min_um: f32,
    /// Node spacing, um.
    pub step_um: f32,
    /// 1 / `step_um`, per um (rounded from the `f64` spacing).
    pub inv_step: f32,
    /// Per interval: Horner coefficients c0..c3 of the force in uN.
    pub coeffs: Vec<[f32; 4]>,
    /// Whole-device energy at each node, pJ (`coeffs.len() + 1` values).
    pub energy_pj: Vec<f32>,
}

impl BuiltForceTable {
    /// The force at `x` as dttm-core's `ForceTable::force_un` evaluates it (f32
    /// arithmetic, the last node in the last interval); `None` outside the range.
    pub fn force_un(&self, x: f64) -> Option<f32> {
        let u = (x as f32 - self.x_min_um) * self.inv_step;
        if u.is_nan() || u < 0.0 {
            return None;
        }
        let n = self.coeffs.len();
        let mut i = u as usize;
        let mut t = u - i as f32;
        if i >= n {
            if u <= n as f32 + 1e-3 {
                i = n - 1;
                t = u - i as f32;
            } else {
                return None;
            }
        }
        let c = self.coeffs[i];
        Some(c[0] + t * (c[1] + t * (c[2] + t * c[3])))
    }

    /// A `ForceTable` on this data, leaked for the rest of the process.
    fn leak(&self) -> ForceTable {
        ForceTable {
            x_min_um: self.x_min_um,
            step_um: self.step_um,
            inv_step: self.inv_step,
            coeffs: Box::leak(self.coeffs.clone().into_boxed_slice()),
            energy_pj: Box::leak(self.energy_pj.clone().into_boxed_slice()),
        }
    }
}

/// A `ReturnPath`'s values, its table owned.
#[derive(Debug, Clone, PartialEq)]
pub struct BuiltReturnPath {
    /// The return path's force, on the loading path's nodes.
    pub force: BuiltForceTable,
    /// The point of no return on the way from down to center, um.
    pub unstable_low_um: f32,
    /// The point of no return on the way from up to center, um.
    pub unstable_high_um: f32,
}

/// Every value of a `dttm_core::table::DeviceTable` (field for field, in its order),
/// the data of its slices owned; and what the builder measured making it.
#[derive(Debug, Clone, PartialEq)]
pub struct BuiltTable {
    /// The design's name.
    pub name: String,
    /// `Design::fingerprint`.
    pub fingerprint: u64,
    /// The model the tables came from.
    pub model: ModelKind,
    /// Whole-device force, stiffness and energy.
    pub force: BuiltForceTable,
    /// The five equilibria.
    pub equilibria: Equilibria,
    /// The six transitions, in the order C->U, C->D, U->C, D->C, U->D, D->U.
    pub windows: [SwitchWindow; 6],
    /// Largest |force| of the four thresholds, uN.
    pub peak_force_un: f32,
    /// Worst |table - solver| force on the dense check, uN.
    pub max_table_error_un: f32,
    /// The robust windows, in the order of `windows`.
    pub robust_windows: Option<[SwitchWindow; 6]>,
    /// The shuttle's dynamics and the open-loop verdicts.
    pub dynamics: Option<Dynamics>,
    /// The return path, for a design whose parts snap.
    pub return_path: Option<BuiltReturnPath>,
    /// What the builder measured and worked out on the way (in `f64`).
    pub notes: BuildNotes,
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

impl BuiltTable {
    /// The return path's force at `x`, as dttm-core evaluates it; `None` outside the
    /// range or without a return path.
    pub fn return_force_un(&self, x: f64) -> Option<f32> {
        self.return_path.as_ref()?.force.force_un(x)
    }

    /// A `DeviceTable` of these values, its data leaked for the rest of the process
    /// (dttm-core's tables are `'static`): for tools and the simulator, which keep the
    /// table they take. Each call leaks a copy: take it once.
    pub fn leak(&self) -> &'static DeviceTable {
        let table = DeviceTable {
            name: Box::leak(self.name.clone().into_boxed_str()),
            fingerprint: self.fingerprint,
            model: self.model,
            force: self.force.leak(),
            equilibria: self.equilibria,
            windows: self.windows,
            peak_force_un: self.peak_force_un,
            max_table_error_un: self.max_table_error_un,
            robust_windows: self.robust_windows,
            dynamics: self.dynamics,
            return_path: self.return_path.as_ref().map(|r| ReturnPath {
                force: r.force.leak(),
                unstable_low_um: r.unstable_low_um,
                unstable_high_um: r.unstable_high_um,
            }),
        };
        Box::leak(Box::new(table))
    }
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
/// is not tristable; the solver's and the dynamics' errors pass through.
pub fn build(design: &Design, opts: &TableOptions) -> Result<BuiltTable, TableGenError> {
    // The model the design names (`[model] kind`; `dttm table --model` sets it).
    let device = Model::new(design);
    let (analysis, tri, (lo, hi)) = checked(design, &device, opts)?;
    let dynamics = dynamics::of_design(&device, &analysis).transpose()?;

    let n = opts.intervals;
    let h = (hi - lo) / n as f64;
    let fit_xs = crate::model::linspace(lo, hi, n * FIT_POINTS_PER_INTERVAL + 1);
    let check_xs = crate::model::linspace(lo, hi, n * CHECK_POINTS_PER_INTERVAL + 1);
    let loading = device.loading_path(&fit_xs)?;
    let mut snaps_um: Vec<f64> = loading.snaps.iter().map(|s| s.x_um).collect();
    let force = fit_table(&loading.points, n, lo, h);
    let return_path = if analysis.has_return_path() {
        let rp = device.return_path(&fit_xs, (tri.down_um, tri.up_um))?;
        snaps_um.extend(rp.snaps.iter().map(|s| s.x_um));
        Some(BuiltReturnPath {
            force: fit_table(&rp.points, n, lo, h),
            unstable_low_um: tri.return_unstable_low_um as f32,
            unstable_high_um: tri.return_unstable_high_um as f32,
        })
    } else {
        None
    };
    snaps_um.sort_by(f64::total_cmp);
    let n_bytes = n * 16 + (n + 1) * 4;
    let robust_windows = match &opts.robust {
        Some(r) => Some(in_table_array(&robust_in_table_order(&tri, &r.windows)?)),
        None => None,
    };
    let windows: Vec<RobustWindow> = tri.transitions().iter().map(|t| t.window).collect();
    let mut table = BuiltTable {
        name: design.name.clone(),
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
        peak_force_un: threshold_peak_un(&tri) as f32,
        max_table_error_un: 0.0,
        robust_windows,
        dynamics: match dynamics.as_ref() {
            None => None,
            Some(d) => Some(table_dynamics(design, d, &tri, opts.shaped)?),
        },
        return_path,
        notes: BuildNotes {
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
        },
    };
    let dense = device.curve(lo, hi, check_xs.len())?;
    let (worst_x, worst) = worst_error(&table, &dense);
    table.notes.max_error_un = worst;
    table.notes.worst_x_um = worst_x;
    table.max_table_error_un = worst as f32;
    table.notes.peak_force_un = dense.iter().map(|p| p.force_un().abs()).fold(0.0, f64::max);
    if table.return_path.is_some() {
        let rp = device.return_path(&check_xs, (tri.down_um, tri.up_um))?;
        let worst = worst_error_of(&table, &rp.points, |t, x| t.return_force_un(x)).1;
        table.notes.return_max_error_un = Some(worst);
    }
    Ok(table)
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
/// integral of its force.
fn fit_table<P: CurvePoint>(samples: &[P], n: usize, lo: f64, h: f64) -> BuiltForceTable {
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
    BuiltForceTable {
        x_min_um: lo as f32,
        step_um: h as f32,
        inv_step: (1.0 / h) as f32,
        coeffs,
        energy_pj: energies,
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

/// The largest |table - solver| force over `points`, and where; the intervals that hold
/// a snap are left out (a cubic cannot follow a jump).
pub fn worst_error<P: CurvePoint>(table: &BuiltTable, points: &[P]) -> (f64, f64) {
    worst_error_of(table, points, |t, x| t.force.force_un(x))
}

fn worst_error_of<P: CurvePoint>(
    table: &BuiltTable,
    points: &[P],
    eval: impl Fn(&BuiltTable, f64) -> Option<f32>,
) -> (f64, f64) {
    let notes = &table.notes;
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
        let err = match eval(table, p.x_um()) {
            Some(f) => (f64::from(f) - p.force_un()).abs(),
            None => f64::INFINITY,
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
    fn the_leaked_table_holds_the_built_values_and_evaluates_alike() {
        let b = build(&Design::paper_2009(), &TableOptions::default()).unwrap();
        let t = b.leak();
        assert_eq!(t.name, b.name);
        assert_eq!(t.force.coeffs, &b.force.coeffs[..]);
        assert_eq!(t.force.energy_pj, &b.force.energy_pj[..]);
        assert_eq!(
            (t.windows, t.equilibria, t.dynamics),
            (b.windows, b.equilibria, b.dynamics)
        );
        assert_eq!(t.window(State::Center, State::Up), Some(&b.windows[0]));
        // The builder's own evaluation (its error check) is dttm-core's lookup, bit for bit,
        // nodes and the range's ends included.
        let (lo, hi) = b.notes.range_um;
        for i in 0..=1000 {
            let x = lo + (hi - lo) * f64::from(i) / 1000.0;
            assert_eq!(
                b.force.force_un(x),
                t.force.force_un(x as f32).ok(),
                "x = {x}"
            );
        }
        assert_eq!(b.force.force_un(hi + 0.1), None);
        assert_eq!(b.force.force_un(f64::NAN), None);
    }
}
