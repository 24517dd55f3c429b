//! The generator of `dttm-core`'s lookup tables.
//!
//! [`generate`] solves a design with the full model, fits one cubic per table interval
//! (through the solver's force at both nodes, and by least squares to the
//! [`FIT_POINTS_PER_INTERVAL`] solver points of the interval; in Horner form), integrates
//! it for the energies, checks the result against the solver on
//! a dense grid, and returns the Rust source of a `dttm_core::table::DeviceTable`
//! static. [`write_table_for_build`] is the one call a build script makes.
//!
//! ```no_run
//! // build.rs of a firmware crate, with dttm-tables as a build-dependency
//! // (default-features = false):
//! let opts = dttm_tables::codegen::TableOptions { ident: "MY_DEVICE".into(), ..Default::default() };
//! dttm_tables::codegen::write_table_for_build("designs/my-device.toml", &opts).unwrap();
//! // src/main.rs: include!(concat!(env!("OUT_DIR"), "/my_device.rs"));
//! ```

use crate::analysis::{self, Analysis, State, Tristable};
use crate::design::ModelKind;
use crate::design::{Damping, Design, DesignError};
use crate::dynamics::{self, DeviceDynamics, DynamicsError};
use crate::explore::variation::{RobustWindow, RobustWindows};
use crate::force_model::{CurvePoint, ForceModel, Model};
use crate::model::SolveError;
use std::fmt::{self, Write as _};
use std::path::{Path, PathBuf};

/// Default number of table intervals: 100 cubics and 101 energies are 2004 bytes.
pub const DEFAULT_INTERVALS: usize = 100;
/// Solver points per interval that each cubic is fitted to.
pub const FIT_POINTS_PER_INTERVAL: usize = 24;
/// Dense check points per interval when the generator compares table and solver.
pub const CHECK_POINTS_PER_INTERVAL: usize = 16;

/// What to generate.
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
        }
    }
}

/// The generated tables of one device.
#[derive(Debug, Clone, PartialEq)]
pub struct GeneratedTable {
    /// The Rust source (a "generated, do not edit" header and one `pub static`).
    pub source: String,
    /// The identifier of the static (the options' `ident`, or [`ident_for`] the design's
    /// name).
    pub ident: String,
    /// Bytes of table data in the firmware (coefficients and energies, f32).
    pub bytes: usize,
    /// Worst |table - solver| force over the dense check, uN.
    pub max_error_un: f64,
    /// Where that worst error occurs, um.
    pub worst_x_um: f64,
    /// Largest |force| in the table's range, uN.
    pub peak_force_un: f64,
    /// The table's range, um.
    pub range_um: (f64, f64),
    /// The analysis whose equilibria and windows the metadata carries.
    pub analysis: Analysis,
    /// The f32 coefficients as emitted (per interval, Horner c0..c3).
    pub coeffs: Vec<[f32; 4]>,
    /// The f32 node energies as emitted, pJ.
    pub energies: Vec<f32>,
    /// Position of the first node, um (the nodes lie `step_um` apart).
    pub x_min_um: f64,
    /// Node spacing, um.
    pub step_um: f64,
    /// For a design whose parts snap between its outer stable states, the return path's
    /// table (`DeviceTable::return_path`), on the same nodes; `None` when the return path
    /// is the loading path.
    pub return_path: Option<GeneratedReturnPath>,
    /// Where a part snaps inside the table's range, um (either path): the intervals that
    /// hold one are left out of `max_error_un` (a cubic cannot follow a jump).
    pub snaps_um: Vec<f64>,
    /// The design's dynamics (`[dynamics]`) and what they demand of a controller, as
    /// emitted into `DeviceTable::dynamics` (mass, damping, center crossing, longest
    /// period); `None` when the design has no `[dynamics]`.
    pub dynamics: Option<DeviceDynamics>,
}

/// The return path's table as emitted (the layout of the loading path's: same nodes).
#[derive(Debug, Clone, PartialEq)]
pub struct GeneratedReturnPath {
    /// The f32 coefficients (per interval, Horner c0..c3).
    pub coeffs: Vec<[f32; 4]>,
    /// The f32 node energies, pJ.
    pub energies: Vec<f32>,
    /// The return path's point of no return between down and center, um.
    pub unstable_low_um: f64,
    /// The return path's point of no return between center and up, um.
    pub unstable_high_um: f64,
    /// Worst |table - solver| force of the return path over the dense check (intervals
    /// holding a snap left out), uN.
    pub max_error_un: f64,
}

impl fmt::Display for GeneratedTable {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.source)
    }
}

impl GeneratedTable {
    /// Evaluates the emitted f32 table at `x` exactly as dttm-core does (for tests and
    /// for the generator's own check). `None` outside the range.
    pub fn force_un(&self, x: f64) -> Option<f32> {
        self.eval(&self.coeffs, x)
    }

    /// The emitted return path's force at `x`, as dttm-core evaluates it; `None` outside
    /// the range or without a return path.
    pub fn return_force_un(&self, x: f64) -> Option<f32> {
        self.eval(&self.return_path.as_ref()?.coeffs, x)
    }

    fn eval(&self, coeffs: &[[f32; 4]], x: f64) -> Option<f32> {
        let x_min = self.x_min_um as f32;
        let inv = (1.0 / self.step_um) as f32;
        let u = (x as f32 - x_min) * inv;
        if u.is_nan() || u < 0.0 {
            return None;
        }
        let n = coeffs.len();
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
        let c = coeffs[i];
        Some(c[0] + t * (c[1] + t * (c[2] + t * c[3])))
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

/// The default table range of a tristable device: half the stable positions' distance
/// from the center beyond each of them.
pub fn default_range_um(t: &Tristable) -> (f64, f64) {
    (
        t.down_um - 0.5 * (t.center_um - t.down_um),
        t.up_um + 0.5 * (t.up_um - t.center_um),
    )
}

/// Generates the tables of a design with the model its `[model] kind` names. Refused
/// when the options are unusable (intervals, range, identifier, robust windows) or the
/// design is not tristable; the solver's and the dynamics' errors pass through.
pub fn generate(design: &Design, opts: &TableOptions) -> Result<GeneratedTable, TableGenError> {
    if opts.intervals < 2 || opts.intervals > 65_536 {
        return Err(TableGenError::Options(format!(
            "intervals must lie between 2 and 65536, found {}",
            opts.intervals
        )));
    }
    // The model the design names (`[model] kind`; `dttm table --model` sets it).
    let device = Model::new(design);
    let analysis = analysis::analyse(&device)?;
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

    let dynamics = dynamics::of_design(&device, &analysis).transpose()?;

    let n = opts.intervals;
    let h = (hi - lo) / n as f64;
    let fit_xs = crate::model::linspace(lo, hi, n * FIT_POINTS_PER_INTERVAL + 1);
    let check_xs = crate::model::linspace(lo, hi, n * CHECK_POINTS_PER_INTERVAL + 1);
    let loading = device.loading_path(&fit_xs)?;
    let mut snaps_um: Vec<f64> = loading.snaps.iter().map(|s| s.x_um).collect();
    let (coeffs, energies) = fit_table(&loading.points, n, h);
    let return_path = if analysis.has_return_path() {
        let from = (tri.down_um, tri.up_um);
        let rp = device.return_path(&fit_xs, from)?;
        snaps_um.extend(rp.snaps.iter().map(|s| s.x_um));
        let (c, e) = fit_table(&rp.points, n, h);
        Some(GeneratedReturnPath {
            coeffs: c,
            energies: e,
            unstable_low_um: tri.return_unstable_low_um,
            unstable_high_um: tri.return_unstable_high_um,
            max_error_un: 0.0,
        })
    } else {
        None
    };
    snaps_um.sort_by(f64::total_cmp);
    let n_bytes = n * 16 + (n + 1) * 4;

    let mut table = GeneratedTable {
        source: String::new(),
        ident,
        bytes: n_bytes * if return_path.is_some() { 2 } else { 1 },
        max_error_un: 0.0,
        worst_x_um: lo,
        peak_force_un: 0.0,
        range_um: (lo, hi),
        analysis,
        coeffs,
        energies,
        x_min_um: lo,
        step_um: h,
        return_path,
        snaps_um,
        dynamics,
    };
    let dense = device.curve(lo, hi, check_xs.len())?;
    let (worst_x, worst) = worst_error(&table, &dense);
    table.max_error_un = worst;
    table.worst_x_um = worst_x;
    table.peak_force_un = dense.iter().map(|p| p.force_un().abs()).fold(0.0, f64::max);
    if table.return_path.is_some() {
        let rp = device.return_path(&check_xs, (tri.down_um, tri.up_um))?;
        let worst = worst_error_of(&table, &rp.points, |t, x| t.return_force_un(x)).1;
        if let Some(r) = table.return_path.as_mut() {
            r.max_error_un = worst;
        }
    }
    table.source = source(design, &table, &tri, &opts.crate_path, opts.robust.as_ref());
    Ok(table)
}

/// The cubics of `n` intervals of width `h` fitted to a path sampled at
/// [`FIT_POINTS_PER_INTERVAL`] points per interval, and the node energies: integrated
/// from the solver's energy at the first node, so that the table's energy is exactly the
/// integral of its force.
fn fit_table<P: CurvePoint>(samples: &[P], n: usize, h: f64) -> (Vec<[f32; 4]>, Vec<f32>) {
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
    (coeffs, energies)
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
pub fn worst_error<P: CurvePoint>(table: &GeneratedTable, points: &[P]) -> (f64, f64) {
    worst_error_of(table, points, |t, x| t.force_un(x))
}

fn worst_error_of<P: CurvePoint>(
    table: &GeneratedTable,
    points: &[P],
    eval: impl Fn(&GeneratedTable, f64) -> Option<f32>,
) -> (f64, f64) {
    let interval = |x: f64| ((x - table.x_min_um) / table.step_um).floor() as i64;
    let snapped: Vec<i64> = table.snaps_um.iter().map(|&x| interval(x)).collect();
    let mut worst = (table.range_um.0, 0.0);
    for p in points {
        let i = interval(p.x_um());
        if snapped.iter().any(|&k| {
            k == i || (k == i - 1 && p.x_um() == table.x_min_um + i as f64 * table.step_um)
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

fn lit(v: f64) -> String {
    let s = format!("{:?}", v as f32);
    if s.contains('.') || s.contains('e') || s.contains("inf") || s.contains("NaN") {
        s
    } else {
        format!("{s}.0")
    }
}

fn opt_lit(v: Option<f64>) -> String {
    match v {
        Some(v) => format!("Some({})", lit(v)),
        None => "None".into(),
    }
}

fn state_path(s: State) -> &'static str {
    match s {
        State::Down => "Down",
        State::Center => "Center",
        State::Up => "Up",
    }
}

fn source(
    design: &Design,
    t: &GeneratedTable,
    tri: &Tristable,
    krate: &str,
    robust: Option<&RobustSpec>,
) -> String {
    let mut s = String::new();
    let m = format!("{krate}::table");
    let _ = writeln!(
        s,
        "// @generated by dttm-tables {} from design `{}`: do not edit.",
        env!("CARGO_PKG_VERSION"),
        design.name
    );
    if let Some(r) = robust {
        let _ = writeln!(
            s,
            "// Robust windows (open loop switches with them): the constant forces that switch every one of the {} tristable sampled devices; {}.",
            r.windows.tristable, r.provenance
        );
        if !r.windows.covers_every_device() {
            let _ = writeln!(
                s,
                "// They hold for the tristable samples only: {} sampled devices are not tristable and {} failed to solve.",
                r.windows.not_tristable, r.windows.failed
            );
        }
        for w in r.windows.windows.iter().filter(|w| w.is_empty()) {
            let _ = writeln!(
                s,
                "// {} -> {}: the robust window is EMPTY (no single constant force switches every sampled device; open loop refuses it).",
                w.from, w.to
            );
        }
    }
    let _ = writeln!(
        s,
        "// {} intervals over [{:.4}, {:.4}] um, {} bytes; worst |table - solver| = {:.3e} uN at x = {:.4} um ({:.4} % of the peak {:.3} uN).",
        t.coeffs.len(),
        t.range_um.0,
        t.range_um.1,
        t.bytes,
        t.max_error_un,
        t.worst_x_um,
        100.0 * t.max_error_un / t.peak_force_un,
        t.peak_force_un
    );
    if !t.snaps_um.is_empty() {
        let xs: Vec<String> = t.snaps_um.iter().map(|x| format!("{x:+.4}")).collect();
        let _ = writeln!(
            s,
            "// A part snaps at x = {} um: the intervals holding a snap are left out of the error above (a cubic cannot follow the jump).",
            xs.join(", ")
        );
    }
    if let Some(r) = &t.return_path {
        let _ = writeln!(
            s,
            "// Return path (in from up / down): points of no return {:.4} / {:.4} um (loading path {:.4} / {:.4}); worst |table - solver| = {:.3e} uN.",
            r.unstable_low_um,
            r.unstable_high_um,
            tri.unstable_low_um,
            tri.unstable_high_um,
            r.max_error_un
        );
    }
    for line in dynamics_header(t.dynamics.as_ref()) {
        let _ = writeln!(s, "// {line}");
    }
    let _ = writeln!(
        s,
        "/// Tables of the `{}` device (model: {}; whole-device forces in uN).",
        design.name,
        design.model_kind.describe()
    );
    let _ = writeln!(
        s,
        "pub static {}: {m}::DeviceTable = {m}::DeviceTable {{",
        t.ident
    );
    let _ = writeln!(s, "    name: {:?},", design.name);
    let _ = writeln!(s, "    fingerprint: {:#018x},", design.fingerprint());
    let kind = match design.model_kind {
        ModelKind::Prbm => "Prbm",
        ModelKind::Beam => "Beam",
    };
    let _ = writeln!(s, "    model: {m}::ModelKind::{kind},");
    let _ = writeln!(s, "    force: {m}::ForceTable {{");
    force_table_body(&mut s, t, &t.coeffs, &t.energies, "    ");
    let _ = writeln!(s, "    }},");
    let _ = writeln!(s, "    equilibria: {m}::Equilibria {{");
    let _ = writeln!(s, "        down_um: {},", lit(tri.down_um));
    let _ = writeln!(s, "        unstable_low_um: {},", lit(tri.unstable_low_um));
    let _ = writeln!(s, "        center_um: {},", lit(tri.center_um));
    let _ = writeln!(
        s,
        "        unstable_high_um: {},",
        lit(tri.unstable_high_um)
    );
    let _ = writeln!(s, "        up_um: {},", lit(tri.up_um));
    let _ = writeln!(s, "    }},");
    let _ = writeln!(s, "    windows: [");
    for w in tri.transitions() {
        let _ = writeln!(
            s,
            "        {m}::SwitchWindow {{ from: {m}::State::{}, to: {m}::State::{}, force_min_un: {}, force_max_un: {} }},",
            state_path(w.from),
            state_path(w.to),
            opt_lit(w.force_min_un()),
            opt_lit(w.force_max_un())
        );
    }
    let _ = writeln!(s, "    ],");
    let peak = [
        tri.max_center_high,
        tri.min_low_center,
        tri.max_down_low,
        tri.min_high_up,
    ]
    .iter()
    .map(|e| e.force_un.abs())
    .fold(0.0, f64::max);
    let _ = writeln!(s, "    peak_force_un: {},", lit(peak));
    let _ = writeln!(s, "    max_table_error_un: {},", lit(t.max_error_un));
    // Checked by `generate`: the robust windows exist in the nominal transitions' order.
    match robust.and_then(|r| robust_in_table_order(tri, &r.windows).ok()) {
        None => {
            let _ = writeln!(s, "    robust_windows: None,");
        }
        Some(ws) => {
            let _ = writeln!(s, "    robust_windows: Some([");
            for w in ws {
                let _ = writeln!(
                    s,
                    "        {m}::SwitchWindow {{ from: {m}::State::{}, to: {m}::State::{}, force_min_un: {}, force_max_un: {} }},",
                    state_path(w.from),
                    state_path(w.to),
                    opt_lit(w.force_min_un),
                    opt_lit(w.force_max_un)
                );
            }
            let _ = writeln!(s, "    ]),");
        }
    }
    match &t.dynamics {
        None => {
            let _ = writeln!(s, "    dynamics: None,");
        }
        Some(d) => {
            let verdicts: Vec<String> = open_loop_verdicts(d, tri)
                .iter()
                .map(|v| format!("{m}::OpenLoopVerdict::{v:?}"))
                .collect();
            let _ = writeln!(
                s,
                "    dynamics: Some({m}::Dynamics {{ mass_ng: {}, damping_un_us_per_um: {}, center_crossing_us: {}, max_period_us: {}, open_loop: [{}] }}),",
                lit(d.mass_ng),
                lit(d.damping_un_us_per_um),
                lit(d.center_crossing_us),
                lit(d.max_period_us),
                verdicts.join(", ")
            );
        }
    }
    match &t.return_path {
        None => {
            let _ = writeln!(s, "    return_path: None,");
        }
        Some(r) => {
            let _ = writeln!(s, "    return_path: Some({m}::ReturnPath {{");
            let _ = writeln!(s, "        force: {m}::ForceTable {{");
            force_table_body(&mut s, t, &r.coeffs, &r.energies, "        ");
            let _ = writeln!(s, "        }},");
            let _ = writeln!(s, "        unstable_low_um: {},", lit(r.unstable_low_um));
            let _ = writeln!(s, "        unstable_high_um: {},", lit(r.unstable_high_um));
            let _ = writeln!(s, "    }}),");
        }
    }
    let _ = writeln!(s, "}};");
    s
}

/// The fields of a `ForceTable` literal on the table's nodes, indented by `ind`.
fn force_table_body(
    s: &mut String,
    t: &GeneratedTable,
    coeffs: &[[f32; 4]],
    energies: &[f32],
    ind: &str,
) {
    let _ = writeln!(s, "{ind}    x_min_um: {},", lit(t.x_min_um));
    let _ = writeln!(s, "{ind}    step_um: {},", lit(t.step_um));
    let _ = writeln!(s, "{ind}    inv_step: {},", lit(1.0 / t.step_um));
    let _ = writeln!(s, "{ind}    coeffs: &[");
    for c in coeffs {
        let c = c.map(f64::from);
        let _ = writeln!(
            s,
            "{ind}        [{}, {}, {}, {}],",
            lit(c[0]),
            lit(c[1]),
            lit(c[2]),
            lit(c[3])
        );
    }
    let _ = writeln!(s, "{ind}    ],");
    let _ = writeln!(s, "{ind}    energy_pj: &[");
    for chunk in energies.chunks(6) {
        let row: Vec<String> = chunk.iter().map(|e| lit(f64::from(*e))).collect();
        let _ = writeln!(s, "{ind}        {},", row.join(", "));
    }
    let _ = writeln!(s, "{ind}    ],");
}

/// Whether open loop can make a transition: dttm-core's, as a table carries it.
pub use dttm_core::table::OpenLoopVerdict;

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

/// The generated file's comment lines on the dynamics.
fn dynamics_header(d: Option<&DeviceDynamics>) -> Vec<String> {
    let Some(d) = d else {
        return vec![
            "Dynamics: unknown (the design file has no [dynamics]): `dynamics: None`.".into(),
        ];
    };
    let [down, center, up] = &d.states;
    let given = match d.damping_given {
        Damping::Coefficient(_) => "as given".to_string(),
        Damping::QualityFactor(q) => format!("from Q = {q} at center"),
    };
    let mut lines = vec![
        format!(
            "Dynamics ([dynamics]): mass {} ng, damping {:.4} uN us/um ({given}); Q {:.1} / {:.1} / {:.1} and natural frequencies {:.2} / {:.2} / {:.2} kHz in down / center / up; ring-down (1/e) {:.1} / {:.1} / {:.1} us.",
            d.mass_ng,
            d.damping_un_us_per_um,
            down.quality_factor,
            center.quality_factor,
            up.quality_factor,
            down.natural_frequency_khz,
            center.natural_frequency_khz,
            up.natural_frequency_khz,
            down.ring_down_us,
            center.ring_down_us,
            up.ring_down_us
        ),
        format!(
            "Released at rest 5 % past a point of no return, the shuttle crosses the center well in {:.3} us (in from {}): the closed loop's period must be at most {:.3} us ({} samples per crossing).",
            d.center_crossing_us,
            d.crossing_side(),
            d.max_period_us,
            dynamics::SAMPLES_PER_CROSSING
        ),
    ];
    for ol in &d.open_loop_to_center {
        lines.push(format!(
            "Open loop {} -> center: {}: {}.",
            ol.from,
            if ol.works { "can work" } else { "cannot work" },
            ol.why
        ));
    }
    lines
}

/// For build scripts: reads `design_path`, generates its tables and writes them to
/// `$OUT_DIR/<ident in lower case>.rs`, telling cargo to rerun when the file changes.
/// Returns the path written.
pub fn write_table_for_build(
    design_path: impl AsRef<Path>,
    opts: &TableOptions,
) -> Result<PathBuf, TableGenError> {
    let path = design_path.as_ref();
    println!("cargo:rerun-if-changed={}", path.display());
    let design = Design::from_file(path)?;
    let table = generate(&design, opts)?;
    let out_dir = std::env::var_os("OUT_DIR").ok_or_else(|| {
        TableGenError::Io("OUT_DIR is not set: call this from a build script".into())
    })?;
    let out = PathBuf::from(out_dir).join(format!("{}.rs", table.ident.to_ascii_lowercase()));
    std::fs::write(&out, table.source.as_bytes())
        .map_err(|e| TableGenError::Io(format!("cannot write {}: {e}", out.display())))?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_table_is_small_and_accurate() {
        let t = generate(&Design::paper_2009(), &TableOptions::default()).unwrap();
        assert!(t.bytes <= 2048, "{} bytes", t.bytes);
        assert!(
            t.max_error_un <= 1e-3 * t.peak_force_un,
            "worst error {} uN at x = {} um (peak {})",
            t.max_error_un,
            t.worst_x_um,
            t.peak_force_un
        );
        assert!(t.source.contains("pub static PAPER_2009"));
    }

    #[test]
    fn the_dynamics_travel_into_the_table() {
        let d = Design::paper_2009();
        let t = generate(&d, &TableOptions::default()).unwrap();
        let dy = t
            .dynamics
            .as_ref()
            .expect("the paper's design has [dynamics]");
        assert_eq!(dy.mass_ng, 20.0);
        assert_eq!(dy.damping_un_us_per_um, 0.45);
        let v = |name: &str| format!("::dttm_core::table::OpenLoopVerdict::{name}");
        let line = format!(
            "    dynamics: Some(::dttm_core::table::Dynamics {{ mass_ng: 20.0, damping_un_us_per_um: 0.45, center_crossing_us: {}, max_period_us: {}, open_loop: [{}] }}),\n",
            lit(dy.center_crossing_us),
            lit(dy.max_period_us),
            ["Works", "Works", "CarriedThrough", "CarriedThrough", "Unknown", "Unknown"]
                .map(v)
                .join(", ")
        );
        assert!(t.source.contains(&line), "no {line:?} in the source");
        assert!(t.source.contains("// Dynamics ([dynamics]): mass 20 ng"));
        assert!(t.source.contains("// Open loop up -> center: cannot work"));
        // The same curve without [dynamics]: unknown, and nothing else changes.
        let mut bare = d.clone();
        bare.dynamics = None;
        let u = generate(&bare, &TableOptions::default()).unwrap();
        assert!(u.dynamics.is_none());
        assert!(u.source.contains("    dynamics: None,\n"));
        assert!(u
            .source
            .contains("// Dynamics: unknown (the design file has no [dynamics])"));
        assert_eq!(u.coeffs, t.coeffs);
        let body = |s: &str| s[s.find("pub static").unwrap()..].replace(&line, "");
        assert_eq!(
            body(&u.source).replace("    dynamics: None,\n", ""),
            body(&t.source)
        );
    }

    #[test]
    fn the_paper_table_says_open_loop_cannot_switch_to_center() {
        let d = Design::paper_2009();
        let t = generate(&d, &TableOptions::default()).unwrap();
        let tri = t.analysis.tristable.unwrap();
        let v = open_loop_verdicts(t.dynamics.as_ref().unwrap(), &tri);
        let pairs: Vec<(State, State, OpenLoopVerdict)> = tri
            .transitions()
            .iter()
            .zip(&v)
            .map(|(t, v)| (t.from, t.to, *v))
            .collect();
        use OpenLoopVerdict::*;
        assert_eq!(
            pairs,
            [
                (State::Center, State::Up, Works),
                (State::Center, State::Down, Works),
                (State::Up, State::Center, CarriedThrough),
                (State::Down, State::Center, CarriedThrough),
                (State::Up, State::Down, Unknown),
                (State::Down, State::Up, Unknown),
            ]
        );
        // What dttm-core builds in (its `PAPER_2009`) is made the same way, in its crate.
        let mut opts = TableOptions {
            ident: "PAPER_2009".into(),
            crate_path: "crate".into(),
            ..Default::default()
        };
        let core = generate(&d, &opts).unwrap();
        assert!(core.source.contains(
            "open_loop: [crate::table::OpenLoopVerdict::Works, crate::table::OpenLoopVerdict::Works, crate::table::OpenLoopVerdict::CarriedThrough, crate::table::OpenLoopVerdict::CarriedThrough, crate::table::OpenLoopVerdict::Unknown, crate::table::OpenLoopVerdict::Unknown] }),"
        ));
        // A design whose shuttle is heavily damped comes to rest in center: it works.
        let mut damped = d.clone();
        if let Some(dy) = damped.dynamics.as_mut() {
            dy.damping = Damping::QualityFactor(0.3);
        }
        opts.crate_path = "::dttm_core".into();
        let g = generate(&damped, &opts).unwrap();
        let v = open_loop_verdicts(g.dynamics.as_ref().unwrap(), &tri);
        assert_eq!(&v[2..4], &[Works, Works], "{:?}", g.dynamics);
    }

    #[test]
    fn monostable_design_gets_no_table() {
        let mut d = Design::paper_2009();
        d.upper.a_um = 20.0;
        d.lower.a_um = 20.0;
        assert!(matches!(
            generate(&d, &TableOptions::default()),
            Err(TableGenError::NotTristable(_))
        ));
    }

    #[test]
    fn robust_windows_are_emitted_beside_the_nominal_curve() {
        use crate::explore::variation::{run, Tolerances, VariationOptions};
        let d = Design::paper_2009();
        let plain = generate(&d, &TableOptions::default()).unwrap();
        assert!(plain.source.contains("    robust_windows: None,\n"));
        let mut tol = Tolerances::default();
        tol.add("over_etch_um", 0.01).unwrap();
        tol.add("youngs_modulus_gpa", 2.0).unwrap();
        let opts = VariationOptions {
            samples: 24,
            seed: 42,
            ..VariationOptions::default()
        };
        let v = run(&d, &tol, &opts, &|| {}).unwrap();
        let windows = v.robust_windows();
        assert_eq!(windows.tristable, 24);
        let spec = RobustSpec {
            windows: windows.clone(),
            provenance: "over_etch_um 0.01 um, youngs_modulus_gpa 2 GPa; 24 samples, seed 42"
                .into(),
        };
        let t = generate(
            &d,
            &TableOptions {
                robust: Some(spec),
                ..TableOptions::default()
            },
        )
        .unwrap();
        assert!(
            t.source.contains("    robust_windows: Some(["),
            "{}",
            t.source
        );
        assert!(t.source.contains("24 samples, seed 42"));
        assert!(t
            .source
            .contains("every one of the 24 tristable sampled devices"));
        // The nominal curve and windows are unchanged; each robust window is emitted in
        // the table's order with its f32 bounds.
        assert!(t
            .source
            .starts_with(&plain.source[..plain.source.find('\n').unwrap()]));
        let tri = t.analysis.tristable.unwrap();
        let ordered = robust_in_table_order(&tri, &windows).unwrap();
        let robust_part = &t.source[t.source.find("robust_windows: Some").unwrap()..];
        for w in &ordered {
            let line = format!(
                "::dttm_core::table::SwitchWindow {{ from: ::dttm_core::table::State::{}, to: ::dttm_core::table::State::{}, force_min_un: {}, force_max_un: {} }},",
                state_path(w.from),
                state_path(w.to),
                opt_lit(w.force_min_un),
                opt_lit(w.force_max_un)
            );
            assert!(robust_part.contains(&line), "missing {line}");
        }
        // Robust windows lie inside the nominal ones.
        let up_center = windows.get(State::Up, State::Center).unwrap();
        let nominal = &tri.transitions()[2];
        assert!(up_center.force_min_un.unwrap() >= nominal.force_min_un().unwrap());
        assert!(up_center.force_max_un.unwrap() <= nominal.force_max_un().unwrap());
    }

    #[test]
    fn robust_windows_of_no_tristable_device_are_refused() {
        let d = Design::paper_2009();
        let spec = RobustSpec {
            windows: RobustWindows {
                windows: Vec::new(),
                tristable: 0,
                not_tristable: 3,
                failed: 0,
            },
            provenance: String::new(),
        };
        let e = generate(
            &d,
            &TableOptions {
                robust: Some(spec),
                ..TableOptions::default()
            },
        )
        .unwrap_err();
        assert!(matches!(e, TableGenError::Options(_)), "{e}");
    }

    #[test]
    fn a_design_whose_parts_snap_carries_its_return_path() {
        let plain = generate(&Design::paper_2009(), &TableOptions::default()).unwrap();
        assert!(plain.return_path.is_none() && plain.source.contains("    return_path: None,\n"));
        let mut d = Design::paper_2009();
        d.upper.a_um = 3.0;
        d.lower.a_um = 3.0;
        let t = generate(&d, &TableOptions::default()).unwrap();
        let tri = t.analysis.tristable.unwrap();
        let r = t.return_path.as_ref().expect("a return path");
        assert_eq!(r.unstable_high_um, tri.return_unstable_high_um);
        assert!(
            (r.unstable_high_um - tri.unstable_high_um).abs() > 1.0,
            "{tri:?}"
        );
        assert!(t
            .source
            .contains("    return_path: Some(::dttm_core::table::ReturnPath {"));
        assert!(t
            .source
            .contains(&format!("unstable_high_um: {},", lit(r.unstable_high_um))));
        // The emitted return table against the solver's return path, point by point, away
        // from the intervals that hold a snap.
        let device = Model::new(&d);
        let xs = crate::model::linspace(t.range_um.0, t.range_um.1, 801);
        let rp = device.return_path(&xs, (tri.down_um, tri.up_um)).unwrap();
        let lp = device.loading_path(&xs).unwrap();
        let near_snap = |x: f64| t.snaps_um.iter().any(|s| (s - x).abs() < 2.0 * t.step_um);
        let mut checked = 0;
        for (p, l) in rp.points.iter().zip(&lp.points) {
            if near_snap(p.x_um()) {
                continue;
            }
            let f = f64::from(t.return_force_un(p.x_um()).unwrap());
            assert!(
                (f - p.force_un()).abs() < 2e-3 * t.peak_force_un,
                "return table {f} against the solver's {} at x = {}",
                p.force_un(),
                p.x_um()
            );
            let g = f64::from(t.force_un(l.x_um()).unwrap());
            assert!(
                (g - l.force_un()).abs() < 2e-3 * t.peak_force_un,
                "at {}",
                l.x_um()
            );
            checked += 1;
        }
        assert!(checked > 600, "{checked}");
        // Between the two paths' points of no return the tables differ: the point of it.
        let x = 0.5 * (tri.unstable_high_um + tri.return_unstable_high_um);
        let (a, b) = (t.force_un(x).unwrap(), t.return_force_un(x).unwrap());
        assert!((a - b).abs() > 1.0, "at {x}: loading {a}, return {b}");
    }

    #[test]
    fn idents() {
        assert_eq!(ident_for("paper-2009"), "PAPER_2009");
        assert_eq!(ident_for("3way"), "DEVICE_3WAY");
    }
}
