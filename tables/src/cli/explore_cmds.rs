//! The design-exploration subcommands of `dttm`: `map`, `variation` and `calibrate`
//! (the library side is [`crate::explore`]).
//!
//! A progress bar is drawn on the terminal (with indicatif) only when stderr is one; the
//! outputs and the exit statuses are those of the parent module.

use super::{check_outputs, default_path, load, write_file, DesignArg, Failure, Outcome, EXIT_OK};
use crate::analysis::{COARSE_GRID_STEP_UM, GRID_STEP_UM};
use crate::design::{Design, ModelKind};
use crate::explore::map::{map_design, Axis, DesignMap};
use crate::explore::variation::{Tolerances, Variation, VariationOptions};
use clap::Args;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// A progress bar on stderr when it is a terminal, else nothing.
struct Progress(Option<indicatif::ProgressBar>);

impl Progress {
    fn new(n: usize, what: &str) -> Progress {
        if !std::io::stderr().is_terminal() {
            return Progress(None);
        }
        let pb = indicatif::ProgressBar::new(n as u64);
        if let Ok(style) = indicatif::ProgressStyle::with_template(
            "{msg} [{bar:40.cyan/blue}] {pos}/{len} ({elapsed}, about {eta} left)",
        ) {
            pb.set_style(style.progress_chars("=> "));
        }
        pb.set_message(what.to_string());
        Progress(Some(pb))
    }
    fn tick(&self) {
        if let Some(pb) = &self.0 {
            pb.inc(1);
        }
    }
    fn done(self) {
        if let Some(pb) = self.0 {
            pb.finish_and_clear();
        }
    }
}

/// The grid of the root search lies between `dttm check`'s ([`GRID_STEP_UM`], finer
/// would only cost time: roots and extremes are refined on any grid) and the
/// continuation's largest step.
fn check_grid_step(step: f64) -> Result<(), Failure> {
    let max = crate::model::MAX_STEP_UM;
    if !(step.is_finite() && (GRID_STEP_UM..=max).contains(&step)) {
        return Err(Failure::Usage(format!(
            "--grid-step-um must be a number of um between {GRID_STEP_UM} and {max}, found {step}"
        )));
    }
    Ok(())
}

/// Most devices one study analyses with the PRBM (`map` cells; `variation` and `table
/// --robust` samples). The beam model costs about 40 times as much per device, so it gets
/// a fortieth.
pub(super) const MAX_MAP_CELLS_PRBM: usize = 40_000;
/// Most Monte Carlo samples with the PRBM.
pub(super) const MAX_SAMPLES_PRBM: usize = 100_000;
/// The beam model's share of those limits.
const BEAM_DIVISOR: usize = 40;

fn device_limit(prbm: usize, kind: ModelKind) -> usize {
    match kind {
        ModelKind::Prbm => prbm,
        ModelKind::Beam => prbm / BEAM_DIVISOR,
    }
}

fn limit_words(prbm: usize, kind: ModelKind) -> String {
    match kind {
        ModelKind::Prbm => format!(
            "{prbm} with the PRBM, {} with the beam model",
            prbm / BEAM_DIVISOR
        ),
        ModelKind::Beam => format!(
            "{} with the beam model, {prbm} with the PRBM",
            prbm / BEAM_DIVISOR
        ),
    }
}

/// `--samples` of `variation` and `table --robust`: between 1 and the model's limit.
pub(super) fn check_samples(n: usize, kind: ModelKind) -> Result<(), Failure> {
    let max = device_limit(MAX_SAMPLES_PRBM, kind);
    if n == 0 || n > max {
        return Err(Failure::Usage(format!(
            "--samples must be between 1 and {max} ({}), found {n}",
            limit_words(MAX_SAMPLES_PRBM, kind)
        )));
    }
    Ok(())
}

/// The range of `map --png-scale`: at 4 the map's 960 px wide figure is 3840 px, inside
/// the renderer's [`crate::explore::png::MAX_SIDE_PX`].
const MIN_PNG_SCALE: f32 = 0.25;
const MAX_PNG_SCALE: f32 = 4.0;

#[derive(Debug, Args)]
pub(super) struct MapArgs {
    #[command(flatten)]
    design: DesignArg,
    /// Horizontal axis, NAME:FROM:TO:N, e.g. upper.theta1o_deg:2:6:100. NAME is a part key
    /// (upper.KEY, lower.KEY, or KEY for both parts of a symmetric design),
    /// youngs_modulus_gpa, over_etch_um, gamma or k_theta.
    #[arg(long = "x", value_name = "NAME:FROM:TO:N", allow_hyphen_values = true)]
    x: String,
    /// Vertical axis, NAME:FROM:TO:N.
    #[arg(long = "y", value_name = "NAME:FROM:TO:N", allow_hyphen_values = true)]
    y: String,
    /// Write the per-cell CSV to this file [default: stdout, with the summary on stderr].
    #[arg(long, value_name = "FILE")]
    csv: Option<PathBuf>,
    /// Where to write the SVG heat map [default: dttm-map-<name>.svg].
    #[arg(long, value_name = "PATH")]
    plot: Option<PathBuf>,
    /// Where to write the PNG heat map [default: the SVG's path with .png].
    #[arg(long, value_name = "PATH")]
    png: Option<PathBuf>,
    /// PNG pixels per SVG pixel: the PNG is the SVG heat map rendered (by resvg, text in
    /// the bundled DejaVu Sans) at this scale, 0.25 to 4.
    #[arg(
        long,
        value_name = "S",
        default_value_t = 2.0,
        allow_hyphen_values = true
    )]
    png_scale: f32,
    /// Grid step of the search for equilibria, um (roots and extremes are refined on any
    /// grid; 0.05 is `dttm check`'s).
    #[arg(long, value_name = "UM", default_value_t = COARSE_GRID_STEP_UM, allow_hyphen_values = true)]
    grid_step_um: f64,
}

pub(super) fn map_cmd(a: &MapArgs, out: &mut dyn Write, err: &mut dyn Write) -> Outcome {
    let x = Axis::parse(&a.x).map_err(|m| Failure::Usage(format!("--x: {m}")))?;
    let y = Axis::parse(&a.y).map_err(|m| Failure::Usage(format!("--y: {m}")))?;
    check_grid_step(a.grid_step_um)?;
    check_outputs(&[
        ("--csv", a.csv.as_ref()),
        ("--plot", a.plot.as_ref()),
        ("--png", a.png.as_ref()),
    ])?;
    if !(MIN_PNG_SCALE..=MAX_PNG_SCALE).contains(&a.png_scale) {
        return Err(Failure::Usage(format!(
            "--png-scale must lie between {MIN_PNG_SCALE} and {MAX_PNG_SCALE}, found {}",
            a.png_scale
        )));
    }
    let design = load(&a.design)?;
    let max_cells = device_limit(MAX_MAP_CELLS_PRBM, design.model_kind);
    if x.n * y.n > max_cells {
        return Err(Failure::Usage(format!(
            "--x and --y: a map of {} x {} = {} cells is more than {max_cells} ({})",
            x.n,
            y.n,
            x.n * y.n,
            limit_words(MAX_MAP_CELLS_PRBM, design.model_kind)
        )));
    }
    let started = Instant::now();
    let progress = Progress::new(x.n * y.n, "map");
    let m = map_design(&design, &x, &y, a.grid_step_um, &|| progress.tick());
    progress.done();
    let m = m.map_err(|e| Failure::Usage(format!("design \"{}\": {e}", design.name)))?;
    let elapsed = started.elapsed().as_secs_f64();

    let svg_path = a
        .plot
        .clone()
        .unwrap_or_else(|| default_path("dttm-map", &design, "svg"));
    let png_path = a
        .png
        .clone()
        .unwrap_or_else(|| svg_path.with_extension("png"));
    let svg = m.figure().to_svg();
    // The PNG is rendered on one core while the CSV is written out on the other.
    let (png, csv) = std::thread::scope(|scope| {
        let png = scope.spawn(|| crate::explore::png::svg_to_png(&svg, a.png_scale));
        let csv = a.csv.as_ref().map(|_| {
            let mut buf = Vec::new();
            m.write_csv(&mut buf).map(|()| buf)
        });
        (png.join(), csv)
    });
    let png = png
        .unwrap_or_else(|e| std::panic::resume_unwind(e))
        .map_err(|why| Failure::Io(format!("cannot make the PNG heat map: {why}")))?;
    write_file(&svg_path, svg.as_bytes(), "the SVG heat map")?;
    write_file(&png_path, &png, "the PNG heat map")?;

    let summary = map_summary(&m, elapsed, &svg_path, &png_path, a.csv.as_deref());
    match (&a.csv, csv) {
        (Some(path), Some(buf)) => {
            write_file(path, &buf?, "the CSV")?;
            out.write_all(summary.as_bytes())?;
        }
        _ => {
            let mut buf = std::io::BufWriter::new(&mut *out);
            m.write_csv(&mut buf)?;
            buf.flush()?;
            drop(buf);
            let _ = err.write_all(summary.as_bytes());
        }
    }
    Ok(EXIT_OK)
}

fn map_summary(
    m: &DesignMap,
    elapsed_s: f64,
    svg: &Path,
    png: &Path,
    csv: Option<&Path>,
) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "map of \"{}\": {} = {} .. {} ({} values) x {} = {} .. {} ({} values), {} cells in {:.2} s",
        m.design.name,
        m.x.param,
        m.x.from,
        m.x.to,
        m.x.n,
        m.y.param,
        m.y.from,
        m.y.to,
        m.y.n,
        m.cells.len(),
        elapsed_s
    );
    let counts: Vec<String> = m
        .counts()
        .iter()
        .filter(|(_, n)| *n > 0)
        .map(|(st, n)| format!("{} {n}", st.label()))
        .collect();
    let _ = writeln!(s, "cells: {}", counts.join("; "));
    let _ = writeln!(
        s,
        "heat map: {} (SVG), {} (PNG){}",
        svg.display(),
        png.display(),
        csv.map(|p| format!("; cells: {}", p.display()))
            .unwrap_or_default()
    );
    s
}

#[derive(Debug, Args)]
pub(super) struct VariationArgs {
    #[command(flatten)]
    design: DesignArg,
    /// A tolerance KEY=VALUE (repeatable; adds to or replaces the design file's
    /// [tolerances]): a standard deviation (normal, truncated at 4 sd) or, with
    /// --distribution uniform, a half-width, in the key's unit. A bare part key perturbs
    /// each part independently; upper.KEY or lower.KEY one part.
    #[arg(long = "tol", value_name = "KEY=VALUE")]
    tol: Vec<String>,
    /// Shape of the deviations [default: the file's, else normal].
    #[arg(long, value_name = "normal|uniform")]
    distribution: Option<String>,
    #[command(flatten)]
    sampling: SampleArgs,
    /// Write one CSV row per sampled device to this file.
    #[arg(long, value_name = "FILE")]
    csv: Option<PathBuf>,
    /// Where to write the SVG histograms [default: dttm-variation-<name>.svg].
    #[arg(long, value_name = "PATH")]
    plot: Option<PathBuf>,
    /// Grid step of the search for equilibria, um.
    #[arg(long, value_name = "UM", default_value_t = COARSE_GRID_STEP_UM, allow_hyphen_values = true)]
    grid_step_um: f64,
}

/// How many devices a Monte Carlo draws, and from which seed (`dttm variation`, `dttm
/// table --robust`).
#[derive(Args, Debug)]
pub(super) struct SampleArgs {
    /// Number of sampled devices of the Monte Carlo.
    #[arg(
        long,
        value_name = "N",
        default_value_t = 1000,
        allow_hyphen_values = true
    )]
    pub(super) samples: usize,
    /// Seed of the Monte Carlo's random streams (the same seed and N give the same
    /// output).
    #[arg(
        long,
        value_name = "S",
        default_value_t = 1,
        allow_hyphen_values = true
    )]
    pub(super) seed: u64,
}

/// A study's Monte Carlo before it runs: `--samples` checked for the design's model, its
/// tolerances ([`load_tolerances`]) and its options.
pub(super) fn monte_carlo(
    file: &DesignArg,
    design: &Design,
    tol_options: &[String],
    distribution: Option<&str>,
    sampling: &SampleArgs,
    grid_step_um: f64,
) -> Result<(Tolerances, VariationOptions), Failure> {
    check_samples(sampling.samples, design.model_kind)?;
    let tol = load_tolerances(file, tol_options, distribution)?;
    let options = VariationOptions {
        samples: sampling.samples,
        seed: sampling.seed,
        grid_step_um,
    };
    Ok((tol, options))
}

/// Runs a study's Monte Carlo; tolerances that make an invalid device are a usage error
/// naming the design and the key.
pub(super) fn run_monte_carlo(
    design: &Design,
    tol: &Tolerances,
    options: &VariationOptions,
    progress: &(dyn Fn() + Sync),
) -> Result<Variation, Failure> {
    crate::explore::variation::run(design, tol, options, progress).map_err(|(key, reason)| {
        Failure::Usage(format!("design \"{}\": key `{key}`: {reason}", design.name))
    })
}

/// The tolerances of a study: the design file's `[tolerances]`, then each `--tol`
/// (adding or replacing), then `--distribution`; at least one is required.
pub(super) fn load_tolerances(
    design: &DesignArg,
    tol_options: &[String],
    distribution: Option<&str>,
) -> Result<crate::explore::variation::Tolerances, Failure> {
    use crate::explore::variation::{Distribution, Tolerances};
    let mut tol = match &design.design {
        Some(path) => {
            let text = std::fs::read_to_string(path).map_err(|e| {
                Failure::Usage(format!("{}: cannot read the file: {e}", path.display()))
            })?;
            Tolerances::from_design_text(&text, path)?.unwrap_or_default()
        }
        None => Tolerances::default(),
    };
    for t in tol_options {
        tol.add_option(t)
            .map_err(|(key, reason)| Failure::Usage(format!("--tol: key `{key}`: {reason}")))?;
    }
    if let Some(d) = distribution {
        tol.distribution = Distribution::parse(d).ok_or_else(|| {
            Failure::Usage(format!(
                "--distribution must be normal or uniform, found {d:?}"
            ))
        })?;
    }
    if tol.items.is_empty() {
        return Err(Failure::Usage(
            "no tolerances: give a [tolerances] table in the design file or --tol KEY=VALUE \
             (e.g. --tol over_etch_um=0.02)"
                .to_string(),
        ));
    }
    Ok(tol)
}

pub(super) fn variation_cmd(
    a: &VariationArgs,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Outcome {
    check_grid_step(a.grid_step_um)?;
    check_outputs(&[("--csv", a.csv.as_ref()), ("--plot", a.plot.as_ref())])?;
    let design = load(&a.design)?;
    let (tol, options) = monte_carlo(
        &a.design,
        &design,
        &a.tol,
        a.distribution.as_deref(),
        &a.sampling,
        a.grid_step_um,
    )?;
    let started = Instant::now();
    let progress = Progress::new(options.samples, "variation");
    let v = run_monte_carlo(&design, &tol, &options, &|| progress.tick());
    progress.done();
    let v = v?;
    let elapsed = started.elapsed().as_secs_f64();

    let svg_path = a
        .plot
        .clone()
        .unwrap_or_else(|| default_path("dttm-variation", &design, "svg"));
    write_file(&svg_path, v.figure().to_svg().as_bytes(), "the histograms")?;
    if let Some(path) = &a.csv {
        let mut buf = Vec::new();
        v.write_csv(&mut buf)?;
        write_file(path, &buf, "the CSV")?;
    }
    out.write_all(v.summary().as_bytes())?;
    writeln!(out, "\nHistograms: {}", svg_path.display())?;
    if let Some(path) = &a.csv {
        writeln!(out, "Devices: {}", path.display())?;
    }
    let _ = writeln!(
        err,
        "dttm: {} devices analysed in {elapsed:.2} s",
        options.samples
    );
    match &v.nominal {
        Ok(n) if n.tristable.is_some() => Ok(EXIT_OK),
        Ok(n) => Err(Failure::NotTristable(format!(
            "the nominal design \"{}\" is not tristable: {}",
            design.name,
            n.not_tristable_because.as_deref().unwrap_or("")
        ))),
        Err(e) => Err(Failure::Solve(e.clone())),
    }
}

#[derive(Debug, Args)]
pub(super) struct CalibrateArgs {
    #[command(flatten)]
    design: DesignArg,
    /// A commissioning record (JSON, as dttm-core's `Record` serialises; `dttm-sim
    /// --commission-record` writes one): fit the design to all its figures (stable
    /// points, stiffnesses, thresholds, points of no return) instead of --up-um and the
    /// rest [default fit: over_etch_um, youngs_modulus_gpa].
    #[arg(long, value_name = "FILE", conflicts_with_all = ["up_um", "down_um", "threshold_up_un", "threshold_down_un"])]
    record: Option<PathBuf>,
    /// Measured up stable position, um (positive).
    #[arg(long, value_name = "UM", allow_hyphen_values = true)]
    up_um: Option<f64>,
    /// Measured down stable position, um (negative).
    #[arg(long, value_name = "UM", allow_hyphen_values = true)]
    down_um: Option<f64>,
    /// Measured force that switches center -> up, uN (whole device).
    #[arg(
        long = "threshold-up-un",
        value_name = "UN",
        allow_hyphen_values = true
    )]
    threshold_up_un: Option<f64>,
    /// Measured force that switches center -> down, uN (either sign: its magnitude).
    #[arg(
        long = "threshold-down-un",
        value_name = "UN",
        allow_hyphen_values = true
    )]
    threshold_down_un: Option<f64>,
    /// Parameters to fit, comma separated, by priority (1 to 3) [default: a_um, and
    /// youngs_modulus_gpa when a threshold is given].
    #[arg(long, value_name = "NAMES")]
    fit: Option<String>,
    /// Standard deviation of a position measurement, um.
    #[arg(
        long,
        value_name = "UM",
        default_value_t = 0.1,
        allow_hyphen_values = true
    )]
    position_sd_um: f64,
    /// Standard deviation of a force measurement, uN.
    #[arg(
        long,
        value_name = "UN",
        default_value_t = 1.0,
        allow_hyphen_values = true
    )]
    force_sd_un: f64,
    /// With --record: standard deviation of a leg's point of no return, um [default:
    /// 0.5].
    #[arg(long, value_name = "UM", allow_hyphen_values = true)]
    no_return_sd_um: Option<f64>,
    /// With --record: standard deviation of a stiffness, % of it [default: 2].
    #[arg(long, value_name = "PCT", allow_hyphen_values = true)]
    stiffness_sd_pct: Option<f64>,
    /// With --record: the commissioning's stiffness step, uN [default: dttm-core's, 5 %
    /// of the design's weakest threshold].
    #[arg(long, value_name = "UN", allow_hyphen_values = true)]
    stiffness_step_un: Option<f64>,
    /// Write the fitted design file here.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Grid step of the search for equilibria, um.
    #[arg(long, value_name = "UM", default_value_t = COARSE_GRID_STEP_UM, allow_hyphen_values = true)]
    grid_step_um: f64,
}

pub(super) fn calibrate_cmd(a: &CalibrateArgs, out: &mut dyn Write) -> Outcome {
    use crate::explore::calibrate::{
        calibrate, calibrate_record, CalibrateError, FitOptions, Measurements,
    };
    use crate::explore::params::Param;
    check_grid_step(a.grid_step_um)?;
    if a.record.is_none() {
        let only_with_record = [
            ("--no-return-sd-um", a.no_return_sd_um.is_some()),
            ("--stiffness-sd-pct", a.stiffness_sd_pct.is_some()),
            ("--stiffness-step-un", a.stiffness_step_un.is_some()),
        ];
        if let Some((flag, _)) = only_with_record.iter().find(|f| f.1) {
            return Err(Failure::Usage(format!(
                "{flag}: a figure of a commissioning record: give --record FILE"
            )));
        }
    }
    check_outputs(&[("--out", a.out.as_ref())])?;
    let params = match &a.fit {
        None => Vec::new(),
        Some(list) => list
            .split(',')
            .filter(|s| !s.trim().is_empty())
            .map(Param::parse)
            .collect::<Result<Vec<_>, _>>()
            .map_err(|m| Failure::Usage(format!("--fit: {m}")))?,
    };
    // The record is read before anything is solved; a bad one names the file.
    let record = match &a.record {
        None => None,
        Some(path) => {
            let text = std::fs::read_to_string(path).map_err(|e| {
                Failure::Usage(format!(
                    "--record {}: cannot read the file: {e}",
                    path.display()
                ))
            })?;
            let r: dttm_core::commissioning::Record = serde_json::from_str(&text).map_err(|e| {
                Failure::Usage(format!(
                    "--record {}: not a commissioning record (the JSON of dttm-core's Record): {e}",
                    path.display()
                ))
            })?;
            Some(r)
        }
    };
    let design = load(&a.design)?;
    let m = Measurements {
        up_um: a.up_um,
        down_um: a.down_um,
        threshold_up_un: a.threshold_up_un,
        threshold_down_un: a.threshold_down_un.map(f64::abs),
    };
    let opts = FitOptions {
        params,
        position_sd_um: a.position_sd_um,
        force_sd_un: a.force_sd_un,
        no_return_sd_um: a
            .no_return_sd_um
            .unwrap_or(FitOptions::default().no_return_sd_um),
        stiffness_sd_fraction: a
            .stiffness_sd_pct
            .map_or(FitOptions::default().stiffness_sd_fraction, |p| p / 100.0),
        stiffness_step_un: a.stiffness_step_un,
        grid_step_um: a.grid_step_um,
        ..FitOptions::default()
    };
    let result = match &record {
        Some(r) => calibrate_record(&design, r, &opts).map_err(|e| match e {
            CalibrateError::Input(m) => {
                let file = a.record.as_ref().map(|p| p.display().to_string());
                CalibrateError::Input(format!("--record {}: {m}", file.unwrap_or_default()))
            }
            e => e,
        }),
        None => calibrate(&design, &m, &opts),
    };
    let fit = match result {
        Ok(fit) => fit,
        Err(CalibrateError::Unexplained { why, fit }) => {
            // The refused fit is shown; no design file is written.
            out.write_all(fit.summary().as_bytes())?;
            return Err(Failure::Unexplained(format!(
                "calibration refused: {why}{}",
                a.out
                    .as_ref()
                    .map(|p| format!("; {} was not written", p.display()))
                    .unwrap_or_default()
            )));
        }
        Err(e) => {
            return Err(match e {
                CalibrateError::Input(m) => Failure::Usage(m),
                CalibrateError::Start(m) => Failure::NotTristable(m),
                e => Failure::Usage(e.to_string()),
            })
        }
    };
    if let Some(path) = &a.out {
        write_file(path, fit.design_file().as_bytes(), "the fitted design")?;
    }
    out.write_all(fit.summary().as_bytes())?;
    if let Some(path) = &a.out {
        writeln!(out, "Fitted design written to {}", path.display())?;
    }
    Ok(EXIT_OK)
}

#[cfg(test)]
mod tests {
    use crate::cli::{run, EXIT_USAGE};

    fn dttm(args: &[&str]) -> (i32, String, String) {
        let (mut out, mut err) = (Vec::new(), Vec::new());
        let code = run(
            std::iter::once("dttm").chain(args.iter().copied()),
            &mut out,
            &mut err,
        );
        (
            code,
            String::from_utf8_lossy(&out).into_owned(),
            String::from_utf8_lossy(&err).into_owned(),
        )
    }

    #[test]
    fn a_bad_record_is_refused_naming_it_and_writes_nothing() {
        let dir = std::env::temp_dir().join(format!("dttm-record-cli-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("fitted.toml");
        let out_s = out.to_str().unwrap();
        let missing = dir.join("missing.json");
        let (code, _, err) = dttm(&[
            "calibrate",
            "--record",
            missing.to_str().unwrap(),
            "--out",
            out_s,
        ]);
        assert_eq!(code, EXIT_USAGE, "{err}");
        assert!(
            err.contains("--record") && err.contains("missing.json"),
            "{err}"
        );
        let garbled = dir.join("garbled.json");
        std::fs::write(&garbled, "{\"version\": 1, \"stable_um\": 3}").unwrap();
        let (code, _, err) = dttm(&[
            "calibrate",
            "--record",
            garbled.to_str().unwrap(),
            "--out",
            out_s,
        ]);
        assert_eq!(code, EXIT_USAGE, "{err}");
        assert!(err.contains("not a commissioning record"), "{err}");
        let (code, _, err) = dttm(&[
            "calibrate",
            "--record",
            garbled.to_str().unwrap(),
            "--up-um",
            "19.6",
        ]);
        assert_eq!(code, EXIT_USAGE, "{err}");
        let (code, _, err) = dttm(&["calibrate", "--up-um", "19.6", "--no-return-sd-um", "1"]);
        assert_eq!(code, EXIT_USAGE, "{err}");
        assert!(
            err.contains("--no-return-sd-um") && err.contains("--record"),
            "{err}"
        );
        assert!(!out.exists(), "nothing written");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
