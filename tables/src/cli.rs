//! The `dttm` command-line tool (docs/design-files.md), callable in-process through [`run`].
//!
//! Subcommands: `report` (a person's summary and an SVG plot), `curve` (CSV of the force
//! curve), `check` (equilibria and switching thresholds, text or JSON) and `table` (the
//! Rust source of dttm-core's tables). Without `--design` every subcommand uses the
//! paper's device, [`Design::paper_2009`].
//!
//! Exit status: [`EXIT_OK`] 0, [`EXIT_IO`] 1 (an output could not be written),
//! [`EXIT_USAGE`] 2 (bad arguments or a refused design file), [`EXIT_NOT_TRISTABLE`] 3
//! (a valid design that is not tristable; for `calibrate`, measurements its best fit
//! cannot explain), [`EXIT_SOLVER`] 4 (the model failed to converge). Promise: when the design or the arguments are refused, no file is written.

use crate::analysis::{analyse, Analysis, Extreme};
use crate::codegen::{generate, ident_for, TableGenError, TableOptions};
use crate::design::{Damping, Design, DesignError, ModelKind};
use crate::dynamics::{DeviceDynamics, DynamicsError};
use crate::force_model::{CurvePoint, ForceModel, Model};
use crate::model::SolveError;
use crate::report;
use clap::{Args, Parser, Subcommand};
use serde_json::{json, Value};
use std::ffi::OsString;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

mod explore_cmds;

/// Success (and, for `check` and `report`, the design is tristable).
pub const EXIT_OK: i32 = 0;
/// An output (plot, table file, stdout) could not be written.
pub const EXIT_IO: i32 = 1;
/// Bad arguments, or a design file that was refused.
pub const EXIT_USAGE: i32 = 2;
/// The design is valid but not tristable (for `calibrate`: its best fit does not explain
/// the measurements).
pub const EXIT_NOT_TRISTABLE: i32 = 3;
/// The model found no converged energy minimum somewhere on the way.
pub const EXIT_SOLVER: i32 = 4;

/// Largest `--points` accepted by `curve` (a 0.005 um spacing over its whole reach; the
/// beam model solves them in about 2 s).
pub const MAX_CURVE_POINTS: usize = 100_001;

/// Largest |`--from-um`| and |`--to-um`| accepted by `curve`, um: twice the widest range
/// any accepted design is analysed over (2.5 times the largest tip height, 100 um).
pub const MAX_CURVE_REACH_UM: f64 = 500.0;

/// Most `--intervals` of `dttm table` (a 20 KB table; dttm-core's default is 100).
pub const MAX_TABLE_INTERVALS: usize = 1000;

#[derive(Debug, Parser)]
#[command(
    name = "dttm",
    version,
    about = "Design tools for the double tensural tristable MEMS mechanism (Chen, Wilcox & Howell 2009)",
    long_about = "Design tools for the double tensural tristable MEMS mechanism (Chen, Wilcox & \
                  Howell 2009).\n\nAll forces are whole-device forces in uN, positive upwards; \
                  positions in um; energies in pJ. Without --design, the paper's device is used.\n\n\
                  Exit status: 0 ok, 1 output not written, 2 bad arguments or design file, \
                  3 valid design but not tristable (calibrate: measurements the fit cannot \
                  explain), 4 solver failure."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// A person's summary: equilibria, thresholds and windows against the paper's table 4,
    /// and an SVG plot of force and energy against displacement.
    Report(ReportArgs),
    /// The force curve as CSV on stdout: x_um,force_uN,energy_pJ,stiffness_uN_per_um.
    Curve(CurveArgs),
    /// The equilibria and switching thresholds (exit 0 tristable, 3 not).
    Check(CheckArgs),
    /// The Rust source of dttm-core's lookup tables for a design.
    Table(TableArgs),
    /// The paper's PRBM against the beam model: both curves on one plot, and a table of
    /// the differences in equilibria, thresholds and windows (the PRBM's error in %).
    Compare(CompareArgs),
    /// Tristability over a grid of two design parameters: CSV per cell, SVG and PNG heat map.
    Map(explore_cmds::MapArgs),
    /// Monte Carlo over process tolerances: distributions, tristable share, robust windows.
    Variation(explore_cmds::VariationArgs),
    /// Fits the unknown parameters (frame, E, over-etch) to a device's measured positions
    /// (exit 3 when the best fit leaves a residual beyond 5 measurement sds).
    Calibrate(explore_cmds::CalibrateArgs),
}

#[derive(Debug, Args)]
struct DesignArg {
    /// Design file (TOML, docs/design-files.md); default: the paper's device.
    #[arg(long, value_name = "FILE")]
    design: Option<PathBuf>,
    /// The model: `prbm` (the paper's pseudo-rigid-body model) or `beam` (co-rotational
    /// beam elements) [default: the design file's `[model] kind`, else prbm].
    #[arg(long, value_name = "MODEL", value_parser = parse_model_kind)]
    model: Option<ModelKind>,
}

fn parse_model_kind(s: &str) -> Result<ModelKind, String> {
    ModelKind::parse(s).ok_or_else(|| format!("must be `prbm` or `beam`, found {s:?}"))
}

#[derive(Debug, Args)]
struct ReportArgs {
    #[command(flatten)]
    design: DesignArg,
    /// Where to write the SVG plot [default: dttm-report-<name>.svg in the current directory].
    #[arg(long, value_name = "PATH")]
    plot: Option<PathBuf>,
}

#[derive(Debug, Args)]
struct CompareArgs {
    /// Design file (TOML, docs/design-files.md); default: the paper's device.
    #[arg(long, value_name = "FILE")]
    design: Option<PathBuf>,
    /// Where to write the SVG plot [default: dttm-compare-<name>.svg in the current directory].
    #[arg(long, value_name = "PATH")]
    plot: Option<PathBuf>,
}

#[derive(Debug, Args)]
struct CurveArgs {
    #[command(flatten)]
    design: DesignArg,
    /// First displacement, um.
    #[arg(long, value_name = "A", default_value_t = -30.0, allow_hyphen_values = true)]
    from_um: f64,
    /// Last displacement, um.
    #[arg(
        long,
        value_name = "B",
        default_value_t = 30.0,
        allow_hyphen_values = true
    )]
    to_um: f64,
    /// Number of evenly spaced points, from A to B inclusive (at least 2).
    #[arg(
        long,
        value_name = "N",
        default_value_t = 601,
        allow_hyphen_values = true
    )]
    points: usize,
    /// Which path: `loading` (out from center, each part snapping where its branch ends),
    /// `return` (in from the outer stable states, each part starting on the branch it has
    /// there), or `all` (every branch of equilibria, with its stability: columns `branch`
    /// and `stability` follow).
    ///
    /// When a part snaps on the path, a `snap` column follows and each snap adds two rows
    /// at its x: the state before (`upper snaps (before)`) and after. On the before row
    /// the stiffness is written `-inf`: that is the fold, where the part's branch ends and
    /// dF/dx along it diverges (the part's energy has a singular Hessian there).
    ///
    /// `--path all` labels each branch `U<i>L<j>`: the upper part on stretch i of its
    /// equilibrium curves and the lower part on stretch j. A stretch is a piece of one
    /// part's curve between two folds (one stability throughout); each part's stretches
    /// are numbered in the order they were traced, from 0, the stretch through the
    /// as-fabricated state first, so `U0L0` is the branch through center. `stability` is
    /// `stable` when both parts sit at a minimum of their energy (a state the device can
    /// hold under displacement control), else `unstable`.
    #[arg(long, value_name = "PATH", default_value = "loading", value_parser = ["loading", "return", "all"])]
    path: String,
}

#[derive(Debug, Args)]
struct CheckArgs {
    #[command(flatten)]
    design: DesignArg,
    /// Print JSON instead of text. A design that cannot be checked (a file missing or
    /// refused, a solver failure) gives `{"error": {"kind", "message", "exit_status", ...}}`
    /// on stdout (with `file`, `key`, `line`, `column` for a refused design file; `x_um`,
    /// `part` for a solver failure), the message on stderr, and the same exit status.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Args)]
struct TableArgs {
    #[command(flatten)]
    design: DesignArg,
    /// Name of the generated static [default: from the design name, upper case].
    #[arg(long, value_name = "NAME")]
    ident: Option<String>,
    /// Number of cubic intervals in the table [default: the generator's].
    #[arg(long, value_name = "N", allow_hyphen_values = true)]
    intervals: Option<usize>,
    /// Path of dttm-core as the generated code sees it [default: ::dttm_core].
    #[arg(long, value_name = "PATH")]
    crate_path: Option<String>,
    /// Write the source to this file instead of stdout.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Emit robust windows beside the nominal curve (`DeviceTable::robust_windows`, used
    /// by dttm-core's open loop): a Monte Carlo over the tolerances (the design file's
    /// [tolerances] and --tol, as for `dttm variation`) intersects the force windows of
    /// every sampled device (--samples and --seed set it).
    #[arg(long)]
    robust: bool,
    /// Emit no shaped open-loop profile: a switch to center that a constant force cannot
    /// make stays refused in open loop (by default the generator searches a push and a
    /// brake that reach center on every corner of its tolerance box, and emits it).
    #[arg(long)]
    no_shaped: bool,
    /// With --robust: a tolerance KEY=VALUE (repeatable; see `dttm variation --help`).
    #[arg(long = "tol", value_name = "KEY=VALUE", requires = "robust")]
    tol: Vec<String>,
    /// With --robust: shape of the deviations [default: the file's, else normal].
    #[arg(long, value_name = "normal|uniform", requires = "robust")]
    distribution: Option<String>,
    #[command(flatten)]
    sampling: explore_cmds::SampleArgs,
}

/// Why a subcommand stopped; each maps to one exit status.
#[derive(Debug)]
enum Failure {
    Usage(String),
    Design(DesignError),
    Solve(SolveError),
    NotTristable(String),
    Io(String),
    /// The dynamics could not be worked out (exit status 4, like the solver).
    Dynamics(String),
    /// `calibrate`: the fit does not explain the measurements (exit status 3).
    Unexplained(String),
    /// stdout was closed by the reader (`dttm curve | head`): stop quietly.
    BrokenPipe,
}

impl Failure {
    fn code(&self) -> i32 {
        match self {
            Failure::Usage(_) | Failure::Design(_) => EXIT_USAGE,
            Failure::NotTristable(_) | Failure::Unexplained(_) => EXIT_NOT_TRISTABLE,
            Failure::Solve(_) | Failure::Dynamics(_) => EXIT_SOLVER,
            Failure::Io(_) => EXIT_IO,
            Failure::BrokenPipe => EXIT_OK,
        }
    }
    fn message(&self) -> Option<String> {
        match self {
            Failure::Usage(m) | Failure::Io(m) | Failure::Dynamics(m) | Failure::Unexplained(m) => {
                Some(m.clone())
            }
            Failure::Design(e) => Some(e.to_string()),
            Failure::Solve(e) => Some(format!("solver failure: {e}")),
            Failure::NotTristable(m) => Some(m.clone()),
            Failure::BrokenPipe => None,
        }
    }
}

impl Failure {
    /// The error as `check --json` prints it: `{"error": {"kind", "message",
    /// "exit_status", ...}}`, with the file, key, line and column of a refused design file
    /// and the position and part of a solver failure; `None` for a closed stdout.
    fn json(&self) -> Option<Value> {
        let message = self.message()?;
        let mut e = json!({
            "kind": match self {
                Failure::Usage(_) => "usage",
                Failure::Design(_) => "design",
                Failure::Solve(_) => "solver",
                Failure::NotTristable(_) => "not_tristable",
                Failure::Io(_) => "io",
                Failure::Dynamics(_) => "dynamics",
                Failure::Unexplained(_) => "unexplained",
                Failure::BrokenPipe => return None,
            },
            "message": message,
            "exit_status": self.code(),
        });
        match self {
            Failure::Design(d) => {
                e["file"] = json!(d.file.display().to_string());
                e["key"] = json!((!d.key.is_empty()).then_some(&d.key));
                e["reason"] = json!(d.reason);
                e["line"] = json!(d.at.map(|a| a.0));
                e["column"] = json!(d.at.map(|a| a.1));
            }
            Failure::Solve(s) => {
                e["x_um"] = json!(s.x_um);
                e["part"] = json!(part_word(s.part));
                e["reason"] = json!(s.reason);
            }
            _ => {}
        }
        Some(json!({ "error": e }))
    }
}

impl From<DesignError> for Failure {
    fn from(e: DesignError) -> Self {
        Failure::Design(e)
    }
}

impl From<SolveError> for Failure {
    fn from(e: SolveError) -> Self {
        Failure::Solve(e)
    }
}

impl From<io::Error> for Failure {
    fn from(e: io::Error) -> Self {
        if e.kind() == io::ErrorKind::BrokenPipe {
            Failure::BrokenPipe
        } else {
            Failure::Io(format!("cannot write the output: {e}"))
        }
    }
}

type Outcome = Result<i32, Failure>;

/// Runs the tool on `args` (including argv\[0\]), writing to `out` and `err`; returns the
/// exit status (see the module docs).
pub fn run<I, T>(args: I, out: &mut dyn Write, err: &mut dyn Write) -> i32
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let cli = match Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(e) => {
            // Help and version go to stdout with status 0; usage errors to stderr with 2.
            let text = e.render().to_string();
            let sink: &mut dyn Write = if e.use_stderr() { err } else { out };
            let _ = sink.write_all(text.as_bytes());
            let _ = sink.flush();
            return e.exit_code();
        }
    };
    // `check --json` gives its errors as JSON on stdout too (the message also on stderr).
    let json_errors = matches!(&cli.command, Command::Check(a) if a.json);
    let result = match cli.command {
        Command::Report(a) => report_cmd(&a, out, err),
        Command::Curve(a) => curve_cmd(&a, out, err),
        Command::Check(a) => check_cmd(&a, out, err),
        Command::Table(a) => table_cmd(&a, out, err),
        Command::Compare(a) => compare_cmd(&a, out, err),
        Command::Map(a) => explore_cmds::map_cmd(&a, out, err),
        Command::Variation(a) => explore_cmds::variation_cmd(&a, out, err),
        Command::Calibrate(a) => explore_cmds::calibrate_cmd(&a, out),
    };
    let _ = out.flush();
    match result {
        Ok(code) => code,
        Err(f) => {
            if let (true, Some(doc)) = (json_errors, f.json()) {
                if let Ok(text) = serde_json::to_string_pretty(&doc) {
                    let _ = writeln!(out, "{text}");
                    let _ = out.flush();
                }
            }
            if let Some(m) = f.message() {
                let _ = writeln!(err, "dttm: {m}");
            }
            f.code()
        }
    }
}

/// The design of `--design` (or the paper's), its model set by `--model` when given.
fn load(d: &DesignArg) -> Result<Design, DesignError> {
    let mut design = match &d.design {
        Some(path) => Design::from_file(path)?,
        None => Design::paper_2009(),
    };
    if let Some(kind) = d.model {
        design.model_kind = kind;
    }
    Ok(design)
}

/// The model a loaded design names, its warnings written to `err`.
fn model_of(design: &Design, err: &mut dyn Write) -> Model {
    let model = Model::new(design);
    for w in model.warnings() {
        let _ = writeln!(err, "dttm: warning: {w}");
    }
    model
}

/// The sentence printed when a valid design is not tristable.
fn not_tristable_sentence(design: &Design, analysis: &Analysis) -> String {
    format!(
        "design \"{}\" is not tristable: {}",
        design.name,
        analysis
            .not_tristable_because
            .as_deref()
            .unwrap_or("its equilibria are not those of a tristable device")
    )
}

/// `PREFIX-NAME.EXT` in the current directory, from the design name with letters, digits,
/// `-`, `_` and `.` kept and anything else made `_`.
fn default_path(prefix: &str, design: &Design, ext: &str) -> PathBuf {
    let safe: String = design
        .name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') {
                c
            } else {
                '_'
            }
        })
        .collect();
    PathBuf::from(format!("{prefix}-{safe}.{ext}"))
}

/// Number of points the report's curves are drawn with.
const REPORT_CURVE_POINTS: usize = 801;

fn report_cmd(a: &ReportArgs, out: &mut dyn Write, err: &mut dyn Write) -> Outcome {
    check_outputs(&[("--plot", a.plot.as_ref())])?;
    let design = load(&a.design)?;
    let device = model_of(&design, err);
    let analysis = analyse(&device)?;
    let (lo, hi) = report::plot_range_um(&analysis);
    let xs = crate::model::linspace(lo, hi, REPORT_CURVE_POINTS);
    let loading = device.loading_path(&xs)?;
    let ret = match &analysis.tristable {
        Some(t) if analysis.has_return_path() => {
            Some(device.return_path(&xs, (t.down_um, t.up_um))?)
        }
        _ => None,
    };
    let svg = report::figure_paths(&design, &analysis, &loading, ret.as_ref()).to_svg();
    let path = a
        .plot
        .clone()
        .unwrap_or_else(|| default_path("dttm-report", &design, "svg"));
    write_file(&path, svg.as_bytes(), "the plot")?;

    out.write_all(report::summary(&design, &analysis).as_bytes())?;
    writeln!(out)?;
    let dynamics = crate::dynamics::of_design(&device, &analysis);
    out.write_all(report::dynamics_summary(dynamics.as_ref()).as_bytes())?;
    out.write_all(report::shaped_summary(&design, dynamics.as_ref()).as_bytes())?;
    writeln!(out)?;
    writeln!(
        out,
        "Plot (force and energy against displacement): {}",
        path.display()
    )?;
    Ok(if analysis.tristable.is_some() {
        EXIT_OK
    } else {
        EXIT_NOT_TRISTABLE
    })
}

fn compare_cmd(a: &CompareArgs, out: &mut dyn Write, err: &mut dyn Write) -> Outcome {
    check_outputs(&[("--plot", a.plot.as_ref())])?;
    let design = load(&DesignArg {
        design: a.design.clone(),
        model: None,
    })?;
    let prbm = Model::of_kind(&design, ModelKind::Prbm);
    let beam = Model::of_kind(&design, ModelKind::Beam);
    for w in beam.warnings() {
        let _ = writeln!(err, "dttm: warning: {w}");
    }
    let solve = |m: &Model| -> Result<_, Failure> {
        let analysis = analyse(m).map_err(|e| {
            Failure::Solve(SolveError {
                reason: format!("{} (the {} model)", e.reason, m.kind()),
                ..e
            })
        })?;
        Ok(analysis)
    };
    let (pa, ba) = (solve(&prbm)?, solve(&beam)?);
    let (l1, h1) = report::plot_range_um(&pa);
    let (l2, h2) = report::plot_range_um(&ba);
    let (lo, hi) = (l1.min(l2), h1.max(h2));
    let pc = prbm.curve(lo, hi, REPORT_CURVE_POINTS)?;
    let bc = beam.curve(lo, hi, REPORT_CURVE_POINTS)?;
    let subtitle = match (&pa.tristable, &ba.tristable) {
        (Some(p), Some(b)) => format!(
            "Stable up/down: PRBM {:+.2}/{:+.2} µm, beam {:+.2}/{:+.2} µm. Center -> up \
             threshold: PRBM {:.2} µN, beam {:.2} µN.",
            p.up_um,
            p.down_um,
            b.up_um,
            b.down_um,
            p.max_center_high.force_un,
            b.max_center_high.force_un
        ),
        _ => "At least one model finds the design not tristable.".to_string(),
    };
    let svg = crate::compare::figure(&design, &pc, &bc, &subtitle).to_svg();
    let path = a
        .plot
        .clone()
        .unwrap_or_else(|| default_path("dttm-compare", &design, "svg"));
    write_file(&path, svg.as_bytes(), "the plot")?;
    out.write_all(crate::compare::table_text(&design, &pa, &ba).as_bytes())?;
    writeln!(out)?;
    writeln!(
        out,
        "Plot (both models' force and energy against displacement): {}",
        path.display()
    )?;
    Ok(if pa.tristable.is_some() && ba.tristable.is_some() {
        EXIT_OK
    } else {
        EXIT_NOT_TRISTABLE
    })
}

/// Refuses (exit 2, before anything is solved or written) an output path that cannot be
/// a file: an existing directory, or one whose directory does not exist. A write that
/// fails later all the same (permissions, a full disk) is exit 1.
fn check_outputs(paths: &[(&str, Option<&PathBuf>)]) -> Result<(), Failure> {
    for (flag, path) in paths {
        let Some(path) = path else { continue };
        if path.as_os_str().is_empty() {
            return Err(Failure::Usage(format!(
                "{flag} must name a file, found an empty path"
            )));
        }
        if path.is_dir() {
            return Err(Failure::Usage(format!(
                "{flag} {}: is a directory, give the path of a file to write",
                path.display()
            )));
        }
        match path.parent() {
            Some(dir) if !dir.as_os_str().is_empty() && !dir.is_dir() => {
                return Err(Failure::Usage(format!(
                    "{flag} {}: the directory {} does not exist; nothing was written",
                    path.display(),
                    dir.display()
                )))
            }
            _ => {}
        }
    }
    Ok(())
}

fn write_file(path: &Path, bytes: &[u8], what: &str) -> Result<(), Failure> {
    std::fs::write(path, bytes)
        .map_err(|e| Failure::Io(format!("cannot write {what} to {}: {e}", path.display())))
}

fn curve_cmd(a: &CurveArgs, out: &mut dyn Write, err: &mut dyn Write) -> Outcome {
    check_curve_args(a)?;
    let design = load(&a.design)?;
    let model = model_of(&design, err);
    let xs = crate::model::linspace(a.from_um, a.to_um, a.points);
    let mut buf = io::BufWriter::new(out);
    if a.path == "all" {
        let starts = outer_states(&design, &model)?;
        write_branches_csv(&mut buf, &model.branches(&xs, starts)?)?;
    } else {
        let path = curve_path(a, &design, &model, &xs)?;
        write_path_csv(&mut buf, &path, (a.from_um, a.to_um))?;
    }
    buf.flush()?;
    Ok(EXIT_OK)
}

/// The refusals of `dttm curve`'s range and point count.
fn check_curve_args(a: &CurveArgs) -> Result<(), Failure> {
    if !a.from_um.is_finite() {
        return Err(Failure::Usage(format!(
            "--from-um must be a finite number of um, found {}",
            a.from_um
        )));
    }
    if !a.to_um.is_finite() {
        return Err(Failure::Usage(format!(
            "--to-um must be a finite number of um, found {}",
            a.to_um
        )));
    }
    for (flag, v) in [("--from-um", a.from_um), ("--to-um", a.to_um)] {
        if v.abs() > MAX_CURVE_REACH_UM {
            return Err(Failure::Usage(format!(
                "{flag} must lie between -{MAX_CURVE_REACH_UM} and {MAX_CURVE_REACH_UM} um, found {v}"
            )));
        }
    }
    if a.from_um >= a.to_um {
        return Err(Failure::Usage(format!(
            "--from-um ({}) must be less than --to-um ({})",
            a.from_um, a.to_um
        )));
    }
    if a.points < 2 {
        return Err(Failure::Usage(format!(
            "--points must be at least 2, found {}",
            a.points
        )));
    }
    if a.points > MAX_CURVE_POINTS {
        return Err(Failure::Usage(format!(
            "--points must be at most {MAX_CURVE_POINTS}, found {}",
            a.points
        )));
    }
    Ok(())
}

/// `--path all`: every branch, one row per point with its branch and stability.
fn write_branches_csv(
    buf: &mut dyn Write,
    branches: &[crate::path::BranchCurve<crate::force_model::ModelPoint>],
) -> Result<(), Failure> {
    writeln!(
        buf,
        "x_um,force_uN,energy_pJ,stiffness_uN_per_um,branch,stability"
    )?;
    for b in branches {
        for p in &b.points {
            writeln!(
                buf,
                "{:.6},{:.9},{:.9},{:.9},{},{}",
                p.x_um(),
                p.force_un(),
                p.energy_pj(),
                p.stiffness_un_per_um(),
                b.label,
                if b.stable { "stable" } else { "unstable" }
            )?;
        }
    }
    Ok(())
}

/// The loading path, or with `--path return` the return path (refused on a device with
/// no outer stable states).
fn curve_path(
    a: &CurveArgs,
    design: &Design,
    model: &Model,
    xs: &[f64],
) -> Result<crate::path::SolvedPath<crate::force_model::ModelPoint>, Failure> {
    if a.path != "return" {
        return Ok(model.loading_path(xs)?);
    }
    match outer_states(design, model)? {
        Some(starts) => Ok(model.return_path(xs, starts)?),
        None => {
            let analysis = analyse(model)?;
            Err(Failure::NotTristable(format!(
                "{}; the return path starts at the outer stable states, and it has none \
                 off center",
                not_tristable_sentence(design, &analysis)
            )))
        }
    }
}

/// One path as CSV: with a `snap` column, and each snap within `range` as its before
/// and after rows, when it has any.
fn write_path_csv(
    buf: &mut dyn Write,
    path: &crate::path::SolvedPath<crate::force_model::ModelPoint>,
    (from_um, to_um): (f64, f64),
) -> Result<(), Failure> {
    let snaps: Vec<_> = path
        .snaps
        .iter()
        .filter(|s| s.x_um >= from_um && s.x_um <= to_um)
        .collect();
    let row = |buf: &mut dyn Write, p: &crate::force_model::ModelPoint| {
        write!(
            buf,
            "{:.6},{:.9},{:.9},{:.9}",
            p.x_um(),
            p.force_un(),
            p.energy_pj(),
            p.stiffness_un_per_um()
        )
    };
    // At the fold (a snap's before row) dF/dx along the old branch diverges: written as
    // the infinity it is, not as the rounding the solver ends with there.
    let fold_row = |buf: &mut dyn Write, p: &crate::force_model::ModelPoint| {
        let k = if p.stiffness_un_per_um() > 0.0 {
            "inf"
        } else {
            "-inf"
        };
        write!(
            buf,
            "{:.6},{:.9},{:.9},{k}",
            p.x_um(),
            p.force_un(),
            p.energy_pj()
        )
    };
    if snaps.is_empty() {
        writeln!(buf, "x_um,force_uN,energy_pJ,stiffness_uN_per_um")?;
        for p in &path.points {
            row(buf, p)?;
            writeln!(buf)?;
        }
    } else {
        writeln!(buf, "x_um,force_uN,energy_pJ,stiffness_uN_per_um,snap")?;
        let mut k = 0;
        for p in &path.points {
            while k < snaps.len() && snaps[k].x_um < p.x_um() {
                fold_row(buf, &snaps[k].before)?;
                writeln!(buf, ",{} snaps (before)", part_word(snaps[k].part))?;
                row(buf, &snaps[k].after)?;
                writeln!(buf, ",{} snaps (after)", part_word(snaps[k].part))?;
                k += 1;
            }
            row(buf, p)?;
            writeln!(buf, ",")?;
        }
        for s in &snaps[k..] {
            fold_row(buf, &s.before)?;
            writeln!(buf, ",{} snaps (before)", part_word(s.part))?;
            row(buf, &s.after)?;
            writeln!(buf, ",{} snaps (after)", part_word(s.part))?;
        }
    }
    Ok(())
}

/// `dttm check`'s list of equilibria under its title: one line each, x, kind, stiffness.
fn write_equilibria(
    out: &mut dyn Write,
    title: &str,
    equilibria: &[crate::analysis::Equilibrium],
) -> io::Result<()> {
    writeln!(out, "{title} (x um, kind, stiffness uN/um):")?;
    for e in equilibria {
        writeln!(
            out,
            "  {:+12.6}  {:<8}  {:+.4}",
            e.x_um,
            e.kind.as_str(),
            e.stiffness_un_per_um
        )?;
    }
    Ok(())
}

/// `upper` or `lower`.
fn part_word(p: crate::model::PartName) -> &'static str {
    match p {
        crate::model::PartName::Upper => "upper",
        crate::model::PartName::Lower => "lower",
    }
}

/// The outer stable states (below, above center; 0 on a side with none) the return path
/// starts from, `None` when the design has no stable state off center
/// ([`Analysis::return_from_um`]).
fn outer_states(_design: &Design, model: &Model) -> Result<Option<(f64, f64)>, Failure> {
    let analysis = analyse(model)?;
    Ok(analysis.return_from_um)
}

/// The JSON document of `check --json` (docs/design-files.md, with extra fields).
pub fn check_json(
    design: &Design,
    analysis: &Analysis,
    dynamics: Option<&Result<DeviceDynamics, DynamicsError>>,
) -> Value {
    let at = |e: Option<Extreme>| e.map(|e| e.x_um);
    let transitions: Vec<Value> = analysis
        .transitions()
        .iter()
        .map(|t| {
            json!({
                "from": t.from.as_str(),
                "to": t.to.as_str(),
                "force_min_uN": t.force_min_un(),
                "force_max_uN": t.force_max_un(),
                "force_min_at_um": at(t.force_min()),
                "force_max_at_um": at(t.force_max()),
                "window_uN": if t.width_un().is_finite() { Some(t.width_un()) } else { None },
                "possible": t.is_possible(),
            })
        })
        .collect();
    let equilibria_json = |list: &[crate::analysis::Equilibrium]| -> Vec<Value> {
        list.iter()
            .map(|e| {
                json!({
                    "x_um": e.x_um,
                    "kind": e.kind.as_str(),
                    "stiffness_uN_per_um": e.stiffness_un_per_um,
                    "energy_pJ": e.energy_pj,
                })
            })
            .collect()
    };
    let equilibria = equilibria_json(&analysis.equilibria);
    // No return path (no stable state off center): null, never the loading path's.
    let return_equilibria = analysis
        .return_from_um
        .map(|_| equilibria_json(&analysis.return_equilibria));
    let snaps: Vec<Value> = analysis
        .snaps
        .iter()
        .map(|s| {
            json!({
                "part": part_word(s.part),
                "x_um": s.x_um,
                "path": s.path.as_str(),
                "force_before_uN": s.force_before_un,
                "force_after_uN": s.force_after_un,
                "energy_released_pJ": s.energy_released_pj,
                "force_changes_sign": s.crosses_zero(),
            })
        })
        .collect();
    let no_return = analysis.tristable.map(|t| {
        json!({
            "loading_um": [t.unstable_low_um, t.unstable_high_um],
            "return_um": [t.return_unstable_low_um, t.return_unstable_high_um],
        })
    });
    json!({
        "design": design.name,
        "model": design.model_kind.as_str(),
        "fingerprint": format!("{:016x}", design.fingerprint()),
        "forces": "whole device, uN, positive upwards",
        "tristable": analysis.tristable.is_some(),
        "not_tristable_because": analysis.not_tristable_because,
        "equilibria": equilibria,
        "return_equilibria": return_equilibria,
        "return_from_um": analysis.return_from_um.map(|(d, u)| [d, u]),
        "snaps": snaps,
        "points_of_no_return": no_return,
        "transitions": transitions,
        "peak_force_uN": analysis.peak_force.force_un,
        "peak_force_at_um": analysis.peak_force.x_um,
        "range_um": [analysis.range_um.0, analysis.range_um.1],
        "dynamics": dynamics_json(design, dynamics),
    })
}

/// The `"dynamics"` object of `check --json`: `null` when the design has no
/// `[dynamics]`; `{"mass_ng", "error"}` when they could not be worked out.
pub fn dynamics_json(
    design: &Design,
    dynamics: Option<&Result<DeviceDynamics, DynamicsError>>,
) -> Value {
    let d = match dynamics {
        None => return Value::Null,
        Some(Err(e)) => {
            return json!({
                "mass_ng": design.dynamics.map(|d| d.mass_ng),
                "error": e.to_string(),
            })
        }
        Some(Ok(d)) => d,
    };
    let states: Vec<Value> = d
        .states
        .iter()
        .map(|s| {
            json!({
                "state": s.state.as_str(),
                "x_um": s.x_um,
                "stiffness_uN_per_um": s.stiffness_un_per_um,
                "natural_frequency_kHz": s.natural_frequency_khz,
                "quality_factor": s.quality_factor,
                "ring_down_us": s.ring_down_us,
                "settle_1pct_us": s.settle_us,
            })
        })
        .collect();
    let crossing = |c: &crate::dynamics::Crossing| {
        json!({
            "release_um": c.release_um,
            "crossing_us": c.crossing_us,
            "turned_at_um": c.turned_at_um,
            "passed_center": c.passed_center,
            "left_range": c.left_range,
            "peak_speed_um_per_us": c.peak_speed_um_per_us,
        })
    };
    let open_loop: Vec<Value> = d
        .open_loop_to_center
        .iter()
        .map(|o| {
            let range = o.working_range_un();
            json!({
                "from": o.from.as_str(),
                "to": "center",
                "works": o.works,
                "why": o.why,
                "forces_tried": o.forces.len(),
                "forces_that_work": o.working_forces(),
                "working_force_weakest_uN": range.map(|r| r.0),
                "working_force_strongest_uN": range.map(|r| r.1),
                "margin_uN": o.margin_un,
                "hold_us": o.hold_us,
            })
        })
        .collect();
    let (given, q_given) = match d.damping_given {
        Damping::Coefficient(_) => ("damping_un_us_per_um", None),
        Damping::QualityFactor(q) => ("quality_factor", Some(q)),
    };
    json!({
        "mass_ng": d.mass_ng,
        "damping_uN_us_per_um": d.damping_un_us_per_um,
        "damping_given_as": given,
        "quality_factor_given": q_given,
        "states": states,
        "center_crossing_us": d.center_crossing_us,
        "center_crossing_side": d.crossing_side().as_str(),
        "crossing_in_from_up": crossing(&d.crossing_from_up),
        "crossing_in_from_down": crossing(&d.crossing_from_down),
        "samples_per_crossing": crate::dynamics::SAMPLES_PER_CROSSING,
        "max_period_us": d.max_period_us,
        "open_loop_to_center": open_loop,
        "integration_step_us": d.step_us,
    })
}

fn check_cmd(a: &CheckArgs, out: &mut dyn Write, err: &mut dyn Write) -> Outcome {
    let design = load(&a.design)?;
    let device = model_of(&design, err);
    let analysis = analyse(&device)?;
    if a.json {
        let dynamics = crate::dynamics::of_design(&device, &analysis);
        let doc = check_json(&design, &analysis, dynamics.as_ref());
        let text = serde_json::to_string_pretty(&doc)
            .map_err(|e| Failure::Io(format!("cannot format the JSON: {e}")))?;
        writeln!(out, "{text}")?;
    } else {
        let tri = if analysis.tristable.is_some() {
            "tristable"
        } else {
            "NOT tristable"
        };
        writeln!(
            out,
            "design \"{}\" (fingerprint {:016x}, {} model): {tri}",
            design.name,
            design.fingerprint(),
            design.model_kind
        )?;
        write_equilibria(out, "equilibria", &analysis.equilibria)?;
        if !analysis.snaps.is_empty() {
            writeln!(
                out,
                "snaps (a part's branch of minima ends at a fold and it jumps to another; whole device):"
            )?;
            for sn in &analysis.snaps {
                writeln!(
                    out,
                    "  {:<7}  {} part at {:+.6} um: force {:+.4} -> {:+.4} uN{}, releases {:.4} pJ",
                    sn.path.as_str(),
                    part_word(sn.part),
                    sn.x_um,
                    sn.force_before_un,
                    sn.force_after_un,
                    if sn.crosses_zero() {
                        " (through zero: a point of no return)"
                    } else {
                        ""
                    },
                    sn.energy_released_pj
                )?;
            }
        }
        if analysis.has_return_path() {
            write_equilibria(out, "return-path equilibria", &analysis.return_equilibria)?;
            if let Some(t) = &analysis.tristable {
                writeln!(
                    out,
                    "points of no return: loading {:+.6} / {:+.6} um, return {:+.6} / {:+.6} um",
                    t.unstable_low_um,
                    t.unstable_high_um,
                    t.return_unstable_low_um,
                    t.return_unstable_high_um
                )?;
            }
        }
        let ts = analysis.transitions();
        if !ts.is_empty() {
            writeln!(
                out,
                "switching forces (whole device, uN; switches for forces strictly between):"
            )?;
        }
        let b = |v: Option<f64>| v.map_or("none".to_string(), |v| format!("{v:+.4}"));
        for t in &ts {
            writeln!(
                out,
                "  {:<15} {:>9} .. {:<9}  {}",
                format!("{} -> {}", t.from, t.to),
                b(t.force_min_un()),
                b(t.force_max_un()),
                report::window_words(t)
            )?;
        }
    }
    if analysis.tristable.is_some() {
        Ok(EXIT_OK)
    } else {
        let _ = writeln!(err, "dttm: {}", not_tristable_sentence(&design, &analysis));
        Ok(EXIT_NOT_TRISTABLE)
    }
}

/// Whether `s` is a Rust identifier usable as a static's name.
fn is_identifier(s: &str) -> bool {
    let mut cs = s.chars();
    match cs.next() {
        Some(c) if c.is_ascii_alphabetic() || c == '_' => {}
        _ => return false,
    }
    s != "_" && cs.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

fn table_cmd(a: &TableArgs, out: &mut dyn Write, err: &mut dyn Write) -> Outcome {
    check_outputs(&[("--out", a.out.as_ref())])?;
    if let Some(id) = &a.ident {
        if !is_identifier(id) {
            return Err(Failure::Usage(format!(
                "--ident must be a Rust identifier (letters, digits, `_`, not starting with a digit), found {id:?}"
            )));
        }
    }
    if let Some(n) = a.intervals {
        if !(2..=MAX_TABLE_INTERVALS).contains(&n) {
            return Err(Failure::Usage(format!(
                "--intervals must lie between 2 and {MAX_TABLE_INTERVALS}, found {n}"
            )));
        }
    }
    let design = load(&a.design)?;
    // The generator solves the model the design names (here set by --model).
    let _ = model_of(&design, err);
    let defaults = TableOptions::default();
    let robust = if a.robust {
        Some(robust_spec(a, &design, err)?)
    } else {
        None
    };
    let opts = TableOptions {
        ident: a.ident.clone().unwrap_or_else(|| ident_for(&design.name)),
        crate_path: a.crate_path.clone().unwrap_or(defaults.crate_path),
        intervals: a.intervals.unwrap_or(defaults.intervals),
        range_um: None,
        robust,
        shaped: !a.no_shaped,
    };
    let table = generate(&design, &opts).map_err(|e| match e {
        TableGenError::Design(e) => Failure::Design(e),
        TableGenError::Solve(e) => Failure::Solve(e),
        TableGenError::NotTristable(why) => Failure::NotTristable(format!(
            "design \"{}\" is not tristable: {why}; no table was made",
            design.name
        )),
        TableGenError::Options(why) => Failure::Usage(format!("bad table options: {why}")),
        TableGenError::Io(why) => Failure::Io(why),
        TableGenError::Dynamics(e) => Failure::Dynamics(format!(
            "design \"{}\": {e}; no table was made",
            design.name
        )),
    })?;
    match &a.out {
        Some(path) => write_file(path, table.source.as_bytes(), "the table")?,
        None => out.write_all(table.source.as_bytes())?,
    }
    let _ = writeln!(
        err,
        "dttm: table {} for \"{}\": {} intervals over {:+.3} .. {:+.3} um, {} bytes of data; \
         max |table - solver| = {:.3e} uN at x = {:+.3} um{}",
        table.ident,
        design.name,
        opts.intervals,
        table.notes.range_um.0,
        table.notes.range_um.1,
        table.notes.bytes,
        table.notes.max_error_un,
        table.notes.worst_x_um,
        a.out
            .as_ref()
            .map(|p| format!("; written to {}", p.display()))
            .unwrap_or_default()
    );
    Ok(EXIT_OK)
}

/// `dttm table --robust`: the Monte Carlo behind the robust windows.
fn robust_spec(
    a: &TableArgs,
    design: &Design,
    err: &mut dyn Write,
) -> Result<crate::codegen::RobustSpec, Failure> {
    let (tol, options) = explore_cmds::monte_carlo(
        &a.design,
        design,
        &a.tol,
        a.distribution.as_deref(),
        &a.sampling,
        crate::explore::variation::VariationOptions::default().grid_step_um,
    )?;
    let v = explore_cmds::run_monte_carlo(design, &tol, &options, &|| {})?;
    let windows = v.robust_windows();
    let items: Vec<String> = tol
        .items
        .iter()
        .map(|t| format!("{} {} {}", t.param, t.amount, t.param.unit()))
        .collect();
    let provenance = format!(
        "tolerances ({}): {}; {} samples, seed {}",
        tol.distribution.meaning(),
        items.join(", "),
        options.samples,
        options.seed
    );
    let _ = writeln!(
        err,
        "dttm: robust windows over {} of {} sampled devices (tristable); {provenance}",
        windows.tristable, options.samples
    );
    for w in &windows.windows {
        let _ = writeln!(err, "dttm:   {w}");
    }
    Ok(crate::codegen::RobustSpec {
        windows,
        provenance,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identifiers() {
        assert!(is_identifier("PAPER_2009"));
        assert!(is_identifier("_X"));
        assert!(!is_identifier("2009"));
        assert!(!is_identifier("A-B"));
        assert!(!is_identifier("_"));
        assert!(!is_identifier(""));
    }

    #[test]
    fn plot_path_is_made_of_the_name() {
        let mut d = Design::paper_2009();
        assert_eq!(
            default_path("dttm-report", &d, "svg"),
            PathBuf::from("dttm-report-paper-2009.svg")
        );
        d.name = "a/b c".into();
        assert_eq!(
            default_path("dttm-report", &d, "svg"),
            PathBuf::from("dttm-report-a_b_c.svg")
        );
    }

    #[test]
    fn help_goes_to_stdout_with_status_zero() {
        let (mut o, mut e) = (Vec::new(), Vec::new());
        assert_eq!(run(["dttm", "--help"], &mut o, &mut e), 0);
        let o = String::from_utf8(o).unwrap();
        assert!(o.contains("report") && o.contains("curve"), "{o}");
        assert!(e.is_empty());
    }
}
