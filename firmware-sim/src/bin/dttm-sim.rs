//! `dttm-sim`: switch a simulated DTTM with dttm-core's controller and report each switch.
//!
//! The firmware's tables come from `--design` (default: the paper's device, PRBM); the
//! simulated device (the plant) from `--device-design` (default: the same design) solved
//! with `--device-model` (default: that design's `[model] kind`), so that the firmware
//! can be run against a device its tables do not describe.
//!
//! Exit status: 0 when every switch reached its target and the controller said so (closed
//! loop: verified by its sensor; open loop: the controller assumed it, the simulator
//! checked it); 1 when any switch failed, reported a fault or made a false claim, or was
//! refused (open loop: the firmware's table says it cannot make a leg of the route, so
//! nothing started and the shuttle stayed where it was; not a false claim, but the
//! switch did not happen) (in a `--period-sweep`: at any period, or a period the
//! controller refused), or (`--commission`) the commissioning or the controller refused
//! the device; 2 when the
//! simulation could not be set up (a bad file, a device that is not tristable, a control
//! period the controller refuses or that is not a whole number of microseconds and of
//! integration steps, a fault scheduled in a switch the run does not make, an output
//! file that cannot be written, any other unusable option), each refused before anything
//! runs and named in the message; and 2 too when a fault at an absolute time was never
//! injected because the run ended first (after the run's report).

// The `///` comments on the options are their `--help` texts, where brackets are the
// command line's own syntax (`KIND[@WHEN]`), not links.
#![allow(rustdoc::broken_intra_doc_links)]

use clap::{Parser, ValueEnum};
use dttm_core::controller::{CommandError, Controller, ControllerConfig, Fault, Mode};
use dttm_core::table::{DeviceTable, OpenLoopVerdict, State};
use dttm_firmware_sim::fault::{FaultSpec, FaultTime};
use dttm_firmware_sim::releases::ReleaseTotals;
use dttm_firmware_sim::sim::{
    firmware_table_for, firmware_table_with, random_targets, robust_spec_for, SimConfig, SimError,
    Simulation, Summary, SwitchOutcome,
};
use dttm_firmware_sim::trace;
use dttm_firmware_sim::variation::{
    describe_tolerances, process_tolerances, Tolerances, Variation, DEFAULT_FILM_THICKNESS_UM,
    DEFAULT_OVER_ETCH_UM, DEFAULT_YOUNGS_MODULUS_GPA,
};
use dttm_tables::codegen::RobustSpec;
use dttm_tables::design::{Design, ModelKind};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::OnceLock;
use std::time::Instant;

/// `println!` that does not panic when standard output goes away: a reader that closes
/// the pipe (`dttm-sim --random 10000 | head`) ends the run quietly with status 0, as for
/// the `dttm` tool; any other write error ends it with status 2.
macro_rules! println {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        if let Err(e) = writeln!(std::io::stdout(), $($arg)*) {
            if e.kind() == std::io::ErrorKind::BrokenPipe {
                std::process::exit(0);
            }
            eprintln!("dttm-sim: cannot write to standard output: {e}");
            std::process::exit(2);
        }
    }};
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum ModeArg {
    Open,
    Closed,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum ModelArg {
    /// The paper's pseudo-rigid-body model.
    Prbm,
    /// The co-rotational beam model.
    Beam,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum VaryArg {
    /// The nominal design.
    None,
    /// Drawn within the tolerances (from --seed).
    Random,
    /// The soft corner of the tolerances.
    Soft,
    /// The stiff corner of the tolerances.
    Stiff,
}

/// Simulate switching a double tensural tristable mechanism with dttm-core's controller.
#[derive(Debug, Parser)]
#[command(
    name = "dttm-sim",
    version,
    allow_negative_numbers = true,
    after_help = "Exit status: 0 when every switch reached its target and the controller said so; \
1 when any switch failed, reported a fault, made a false claim or was refused (open loop: \
the firmware's table says open loop cannot make a leg of the route, so nothing started; \
a refusal is no false claim, but the switch did not happen), or the controller asked \
beyond the actuator's limits, or (--commission) the commissioning or the controller \
refused the device; 2 when the simulation could not be set up \
(docs/simulator.md)."
)]
struct Args {
    /// States to visit, comma-separated; the shuttle starts at center (a leading
    /// `center` is the starting point, not a switch).
    #[arg(
        long,
        default_value = "center,up,down,center,up",
        value_delimiter = ','
    )]
    sequence: Vec<String>,
    /// Seed of the sensor noise, the random device and the random sequence (a whole
    /// number, 0 to 18446744073709551615).
    #[arg(long, default_value_t = 1, value_parser = parse_seed)]
    seed: u64,
    /// Open loop (timed pulses) or closed loop (position sensor); default closed, and
    /// with --matrix both unless given.
    #[arg(long, value_enum)]
    mode: Option<ModeArg>,
    /// Which device to simulate around the device design.
    #[arg(long, value_enum, default_value_t = VaryArg::None)]
    vary: VaryArg,
    /// Over-etch tolerance, +/- um.
    #[arg(long, default_value_t = DEFAULT_OVER_ETCH_UM, value_parser = parse_tolerance)]
    tol_over_etch_um: f64,
    /// Young's modulus tolerance, +/- GPa.
    #[arg(long, default_value_t = DEFAULT_YOUNGS_MODULUS_GPA, value_parser = parse_tolerance)]
    tol_e_gpa: f64,
    /// Film thickness tolerance, +/- um.
    #[arg(long, default_value_t = DEFAULT_FILM_THICKNESS_UM, value_parser = parse_tolerance)]
    tol_thickness_um: f64,
    /// Inject a fault: KIND[@WHEN][:DURATION_US], KIND one of stuck, dead-actuator,
    /// dropout, power-loss, shock; WHEN `T` (absolute, us) or `sN[+T]` (T us into switch
    /// N, 0-based; default s0+20), DURATION at least 1. A fault in a switch the run does
    /// not make is refused. Repeatable.
    #[arg(long)]
    fault: Vec<FaultSpec>,
    /// Peak acceleration of a shock fault, g.
    #[arg(long, default_value_t = 150_000.0, value_parser = parse_finite)]
    shock_g: f64,
    /// The firmware's design file (default: the paper's device); the firmware's tables
    /// are made from it, and the simulated device too unless --device-design is given.
    #[arg(long)]
    design: Option<PathBuf>,
    /// The simulated device's design file (default: --design): the device that was
    /// fabricated, which the firmware's tables only approximate. Its `[dynamics]` (mass,
    /// damping) drive the plant when present; --vary draws around it.
    #[arg(long)]
    device_design: Option<PathBuf>,
    /// The model the simulated device is solved with (default: its design's `[model]`
    /// kind, PRBM for the paper's device); the firmware's tables keep their own.
    #[arg(long, value_enum)]
    device_model: Option<ModelArg>,
    /// Give the firmware its tables without the return path (as if they had been made
    /// before the loading and return paths were told apart): on a design whose parts
    /// snap, the closed loop then releases leaving an outer state at the loading path's
    /// point of no return. To measure what the direction-aware release buys.
    #[arg(long)]
    firmware_without_return_path: bool,
    /// The control period, us (default: the controller's default for the firmware's
    /// tables). The controller's clock counts whole microseconds, so it must be a whole
    /// number of them, and of integration steps (--dt-us); a period that is not, or that
    /// the controller refuses, exits 2 with the reason and the nearest periods that run.
    #[arg(
        long,
        conflicts_with = "period_sweep",
        value_parser = parse_period,
        allow_hyphen_values = true
    )]
    period_us: Option<f64>,
    /// With --random: run the same random experiment (same devices, targets and sensor
    /// noise) at each of these control periods, us, comma-separated (e.g. 1,2,3,5); one
    /// line per period, then the longest period that keeps 99.9 %. Each must be a whole
    /// number of microseconds and of integration steps; one the controller refuses is a
    /// line that says so.
    #[arg(
        long,
        value_delimiter = ',',
        requires = "random",
        value_parser = parse_period,
        allow_hyphen_values = true
    )]
    period_sweep: Vec<f64>,
    /// --period-us once checked: whole microseconds.
    #[arg(skip)]
    period_whole_us: Option<u64>,
    /// --period-sweep once checked.
    #[arg(skip)]
    sweep_whole_us: Vec<u64>,
    /// Give the firmware its tables without their dynamics (as a design file without
    /// `[dynamics]` builds them): the controller then refuses no period for its length
    /// (and defaults to 1 us), so that a sweep shows what a refused period would do.
    #[arg(long)]
    firmware_without_dynamics: bool,
    /// The plant's integration step (RK4), us (at least 0.001).
    #[arg(long, default_value_t = dttm_firmware_sim::plant::DEFAULT_DT_US, value_parser = parse_dt)]
    dt_us: f64,
    /// Run N random switches instead of --sequence and print the success rate (N from 1
    /// to 1000000).
    #[arg(long, value_parser = parse_switches)]
    random: Option<usize>,
    /// With --random: run every combination of open/closed loop and nominal, soft
    /// corner, stiff corner and randomly drawn devices.
    #[arg(long)]
    matrix: bool,
    /// With --random and random devices: how many devices to draw (at least 1, at most
    /// the number of switches: each device makes a share of them; default 20, or N when
    /// --random N is fewer).
    #[arg(long, value_parser = parse_devices)]
    devices: Option<usize>,
    /// Free travel (no stops at +/-30 um).
    #[arg(long)]
    no_stops: bool,
    /// Where to write the trace CSV and SVG (dttm-sim-trace.csv, dttm-sim-trace.svg),
    /// unless --trace or --plot names the file.
    #[arg(long, default_value = ".")]
    out_dir: PathBuf,
    /// The trace CSV's file (default: OUT_DIR/dttm-sim-trace.csv); its columns are
    /// described in docs/simulator-trace.md.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["no_trace", "random"])]
    trace: Option<PathBuf>,
    /// The plot's SVG file (default: OUT_DIR/dttm-sim-trace.svg).
    #[arg(long, value_name = "FILE", conflicts_with_all = ["no_trace", "random"])]
    plot: Option<PathBuf>,
    /// Write no trace files.
    #[arg(long)]
    no_trace: bool,
    /// Give the firmware a robust table: robust windows (used by open loop) made at start
    /// for the population the simulator draws from (the corners of the --tol-* box and
    /// --robust-samples uniform draws, each device's windows divided by its comb gain).
    #[arg(long)]
    robust: bool,
    /// With --robust: uniform draws besides the 8 corners.
    #[arg(long, default_value_t = 400)]
    robust_samples: usize,
    /// With --robust: seed of the population's draws.
    #[arg(long, default_value_t = 7)]
    robust_seed: u64,
    /// With --random: also print the success rate of each transition.
    #[arg(long)]
    by_transition: bool,
    /// Commission the simulated device before it switches (closed loop only): dttm-core's
    /// commissioning measures its stable points, stiffnesses, thresholds and points of no
    /// return through the simulator's drives and sensor, prints them beside the plant's
    /// truth, and the controller switches by what it measured. With --random, every
    /// closed-loop row is run twice, without and with commissioning (column `comm`).
    #[arg(long)]
    commission: bool,
    /// With --commission (a sequence run): write the commissioning record as JSON to
    /// FILE (what `dttm calibrate --record FILE` fits a design to).
    #[arg(
        long,
        value_name = "FILE",
        requires = "commission",
        conflicts_with = "random"
    )]
    commission_record: Option<PathBuf>,
    /// With --random: start every switch at rest in the state the random sequence's
    /// previous target names (the shuttle put there, the controller told so), so that a
    /// failed switch does not change which transitions the next ones make.
    #[arg(long)]
    from_rest: bool,
}

fn parse_state(s: &str) -> Result<State, String> {
    match s.trim() {
        "down" => Ok(State::Down),
        "center" | "centre" => Ok(State::Center),
        "up" => Ok(State::Up),
        other => Err(format!("unknown state `{other}` (down, center, up)")),
    }
}

/// The most switches one `--random` run makes: each row keeps every switch's outcome,
/// and 10 000 switches take about 20 s.
const MAX_SWITCHES: usize = 1_000_000;

fn parse_seed(s: &str) -> Result<u64, String> {
    s.trim()
        .parse::<u64>()
        .map_err(|_| format!("the seed is a whole number from 0 to {}", u64::MAX))
}

fn parse_switches(s: &str) -> Result<usize, String> {
    match s.trim().parse::<u64>() {
        Ok(0) => Err("no switch to run: give at least 1".into()),
        Ok(n) if n <= MAX_SWITCHES as u64 => Ok(n as usize),
        Ok(_) => Err(format!(
            "at most {MAX_SWITCHES} switches per run (10 000 take about 20 s)"
        )),
        Err(_) => Err(format!(
            "the number of switches is a whole number from 1 to {MAX_SWITCHES}"
        )),
    }
}

fn parse_devices(s: &str) -> Result<usize, String> {
    match s.trim().parse::<u64>() {
        Ok(0) => Err("no device to draw: give at least 1".into()),
        Ok(n) if n <= MAX_SWITCHES as u64 => Ok(n as usize),
        _ => Err(format!(
            "the number of devices is a whole number from 1 to {MAX_SWITCHES}"
        )),
    }
}

/// A decimal number of microseconds, positive and finite (whether the controller and
/// the plant can run it is [`check_period`]'s).
fn parse_period(s: &str) -> Result<f64, String> {
    let t = s.trim().trim_end_matches("us").trim_end();
    match t.parse::<f64>() {
        Ok(v) if v.is_nan() => Err("the control period must be a number of microseconds".into()),
        Ok(v) if v.is_infinite() => Err(format!("the control period ({t} us) must be finite")),
        Ok(v) if v <= 0.0 => Err(format!("the control period ({t} us) must be positive")),
        Ok(v) => Ok(v),
        Err(_) => Err(format!("`{t}` is not a number of microseconds")),
    }
}

/// The finest integration step a run takes, us (25 times finer than the default).
const MIN_DT_US: f64 = 0.001;

fn parse_dt(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v >= MIN_DT_US => Ok(v),
        Ok(v) if v.is_finite() && v > 0.0 => Err(format!(
            "the integration step is at least {MIN_DT_US} us (the default is {} us; a step n times finer makes the run n times longer)",
            dttm_firmware_sim::plant::DEFAULT_DT_US
        )),
        _ => Err("the integration step is a positive number of microseconds".into()),
    }
}

fn parse_tolerance(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        _ => Err("a tolerance is a finite number, 0 or more (it is +/- that much)".into()),
    }
}

fn parse_finite(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err("a finite number is needed".into()),
    }
}

/// `--sequence`'s targets (a leading `center` is the start): refused when a state is
/// unknown, when nothing is left to switch to, or when a state repeats the one before
/// it (a switch to where the shuttle already is).
fn sequence_targets(a: &Args) -> Result<Vec<State>, String> {
    let given = a.sequence.join(",");
    if a.sequence.iter().all(|s| s.trim().is_empty()) {
        return Err(
            "--sequence is empty: name the states to visit, e.g. --sequence center,up,down".into(),
        );
    }
    let mut states = a
        .sequence
        .iter()
        .map(|s| parse_state(s).map_err(|e| format!("--sequence {given}: {e}")))
        .collect::<Result<Vec<_>, _>>()?;
    if states.first() == Some(&State::Center) {
        states.remove(0);
    }
    if states.is_empty() {
        return Err(format!(
            "--sequence {given}: the shuttle starts at center, so this makes no switch; name a state to switch to, e.g. --sequence center,up"
        ));
    }
    let mut at = State::Center;
    for (i, &s) in states.iter().enumerate() {
        if s == at {
            return Err(format!(
                "--sequence {given}: switch {i} would switch from {at} to {s}, where the shuttle already is"
            ));
        }
        at = s;
    }
    Ok(states)
}

/// Refuses a `--fault` in a switch the run does not make (`switches`: how many switches
/// one simulated device makes; `what`: the run, for the message).
fn check_fault_switches(a: &Args, switches: usize, what: &str) -> Result<(), String> {
    for f in &a.fault {
        if let FaultTime::InSwitch { index, .. } = f.at {
            if index >= switches {
                return Err(format!(
                    "--fault {}: there is no switch {index}: {what} makes {switches} switch{} (s0{})",
                    fault_name(f),
                    if switches == 1 { "" } else { "es" },
                    if switches > 1 {
                        format!(" to s{}", switches - 1)
                    } else {
                        String::new()
                    }
                ));
            }
        }
    }
    Ok(())
}

/// A fault as it is written on the command line.
fn fault_name(f: &FaultSpec) -> String {
    let when = match f.at {
        FaultTime::AtUs(t) => format!("{t}"),
        FaultTime::InSwitch {
            index,
            offset_us: 0.0,
        } => format!("s{index}"),
        FaultTime::InSwitch { index, offset_us } => format!("s{index}+{offset_us}"),
    };
    let dur = match (f.duration_us, f.kind.default_duration_us()) {
        (d, def) if d == def => String::new(),
        (Some(d), _) => format!(":{d}"),
        (None, _) => String::new(),
    };
    format!("{}@{when}{dur}", f.kind)
}

/// Whether the run can use a control period of `p` us in each of `modes`: a whole
/// number of integration steps, and accepted by the controller (its reason otherwise).
fn runnable(cfg: &SimConfig, modes: &[Mode], p: u64) -> Result<(), String> {
    let steps = p as f64 / cfg.dt_us;
    if (steps - steps.round()).abs() > 1e-9 {
        return Err(format!(
            "{p} us is not a whole number of integration steps ({} us)",
            cfg.dt_us
        ));
    }
    let period =
        u32::try_from(p).map_err(|_| format!("{p} us is beyond the controller's clock"))?;
    for &m in modes {
        let mut c = ControllerConfig::default_for(cfg.firmware, cfg.actuator_limits(), m);
        c.period_us = period;
        Controller::new(cfg.firmware, c, State::Center).map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// The nearest periods at or below and at or above `p` that [`runnable`] accepts, with the
/// reason the whole period just above `p` is refused when none above it runs.
fn nearest_runnable(
    cfg: &SimConfig,
    modes: &[Mode],
    p: f64,
) -> (Option<u64>, Option<u64>, Option<String>) {
    const SEARCH: u64 = 1000;
    let lo = p.floor().min(u32::MAX as f64) as u64;
    // Below: from `p` down, or from the longest period the tables' dynamics allow the
    // closed loop when that is shorter (the controller checks it again).
    let cap = match (&cfg.firmware.dynamics, modes.contains(&Mode::ClosedLoop)) {
        (Some(d), true) if d.max_period_us.is_finite() && d.max_period_us >= 1.0 => {
            lo.min(d.max_period_us as u64)
        }
        _ => lo,
    };
    let below = (1..=cap)
        .rev()
        .take(SEARCH as usize)
        .find(|&q| runnable(cfg, modes, q).is_ok());
    // Above: the next whole period (after `p` itself when it is whole).
    let hi = if p.fract() == 0.0 {
        lo + 1
    } else {
        p.ceil().min(u32::MAX as f64) as u64
    };
    let above = (hi..hi.saturating_add(SEARCH)).find(|&q| runnable(cfg, modes, q).is_ok());
    let why = match above {
        Some(_) => None,
        None => runnable(cfg, modes, hi).err(),
    };
    (below, above, why)
}

/// "use 1 or 2 us", "use 2 us", ...: the nearest periods that run (`explain`: say why
/// none above `p` does).
fn suggest(cfg: &SimConfig, modes: &[Mode], p: f64, explain: bool) -> String {
    match nearest_runnable(cfg, modes, p) {
        (Some(b), Some(c), _) if b != c => format!("use {b} or {c} us"),
        (Some(b), Some(_), _) | (None, Some(b), _) => format!("use {b} us"),
        (Some(b), None, Some(why)) if explain => {
            format!("use {b} us, the longest that runs here ({why})")
        }
        (Some(b), None, _) => format!("use {b} us, the longest that runs here"),
        (None, None, _) => {
            let dt = cfg.dt_us;
            let first = (1..=1000u64).find(|&q| {
                let steps = q as f64 / dt;
                (steps - steps.round()).abs() <= 1e-9
            });
            match first {
                Some(q) => format!(
                    "no period runs with --dt-us {dt}: the shortest whole number of microseconds that is a whole number of its steps, {q} us, is refused ({}); pick an integration step that divides a shorter one (the default 0.025 us divides every whole microsecond)",
                    runnable(cfg, modes, q).err().unwrap_or_default()
                ),
                None => format!(
                    "no whole number of microseconds up to 1000 is a whole number of --dt-us {dt} steps; pick an integration step that divides one (the default 0.025 us divides every whole microsecond)"
                ),
            }
        }
    }
}

/// Checks a control period given as `flag` (`--period-us`, `--period-sweep`): a whole
/// number of microseconds (the controller's clock tick), no more than the controller's
/// clock holds, and a whole number of integration steps; with `controller`, also one the
/// controller accepts in each of `modes`. The message names the flag, the period and the
/// nearest periods that run.
fn check_period(
    cfg: &SimConfig,
    modes: &[Mode],
    flag: &str,
    p: f64,
    controller: bool,
) -> Result<u64, String> {
    if p.fract() != 0.0 {
        return Err(format!(
            "{flag} {p}: {p} us is not a whole number of microseconds, the controller's clock tick: {}",
            suggest(cfg, modes, p, true)
        ));
    }
    if p > f64::from(u32::MAX) {
        return Err(format!(
            "{flag} {p}: the controller's period is at most {} us: {}",
            u32::MAX,
            suggest(cfg, modes, p, false)
        ));
    }
    let whole = p as u64;
    let steps = p / cfg.dt_us;
    if (steps - steps.round()).abs() > 1e-9 {
        return Err(format!(
            "{flag} {whole}: the control period ({whole} us) must be a whole number of integration steps ({} us): {}",
            cfg.dt_us,
            suggest(cfg, modes, p, true)
        ));
    }
    if controller {
        if let Err(e) = runnable(cfg, modes, whole) {
            let e = if e.contains(&format!("{whole} us")) {
                e
            } else {
                format!("{e} (control period {whole} us)")
            };
            return Err(format!(
                "{flag} {whole}: the controller refused its configuration: {e}: {}",
                suggest(cfg, modes, p, false)
            ));
        }
    }
    Ok(whole)
}

/// How many devices a random run of `n` switches draws: --devices, default 20 or `n`
/// when fewer.
fn random_device_count(a: &Args, n: usize) -> usize {
    a.devices.unwrap_or(20.min(n)).max(1)
}

/// The modes a run uses.
fn run_modes(a: &Args) -> Vec<ModeArg> {
    match (a.random.is_some() && a.matrix, a.mode) {
        (true, None) => vec![ModeArg::Open, ModeArg::Closed],
        (_, m) => vec![m.unwrap_or(ModeArg::Closed)],
    }
}

/// The trace files a sequence run writes: (CSV, SVG).
fn output_paths(a: &Args) -> (PathBuf, PathBuf) {
    (
        a.trace
            .clone()
            .unwrap_or_else(|| a.out_dir.join("dttm-sim-trace.csv")),
        a.plot
            .clone()
            .unwrap_or_else(|| a.out_dir.join("dttm-sim-trace.svg")),
    )
}

/// Makes sure `path` can be written (`flag` names it in the message): its folder is made
/// when missing (as for --out-dir), an existing file is opened for writing, a new one is
/// created and removed again.
fn check_writable(flag: &str, path: &std::path::Path) -> Result<(), String> {
    let fail = |e: std::io::Error| format!("{flag} {}: cannot write there: {e}", path.display());
    if path.is_dir() {
        return Err(format!(
            "{flag} {}: is a folder, not a file",
            path.display()
        ));
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        // The nearest part of the folder that exists must be a folder.
        if let Some(file) = dir.ancestors().find(|d| d.exists()).filter(|d| !d.is_dir()) {
            return Err(format!(
                "{flag} {}: cannot write there: {} is a file, not a folder",
                path.display(),
                file.display()
            ));
        }
        std::fs::create_dir_all(dir).map_err(fail)?;
    }
    let existed = path.exists();
    std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .map_err(fail)?;
    if !existed {
        let _ = std::fs::remove_file(path);
    }
    Ok(())
}

/// Checks every option before anything runs, and fills in the checked periods.
fn check_args(a: &mut Args) -> Result<(), String> {
    match a.random {
        None => {
            let states = sequence_targets(a)?;
            check_fault_switches(
                a,
                states.len(),
                &format!("--sequence {}", a.sequence.join(",")),
            )?;
        }
        Some(n) => {
            let random_devices = a.vary == VaryArg::Random || a.matrix;
            if let Some(d) = a.devices.filter(|&d| random_devices && d > n) {
                return Err(format!(
                    "--devices {d}: more devices than the {n} switches of --random {n} (each device makes a share of them): give at most {n}"
                ));
            }
            let devices = random_device_count(a, n);
            // Each device makes its share of the switches; a fault counts switches per
            // device.
            let share = if random_devices {
                n.div_ceil(devices)
            } else {
                n
            };
            let what = if random_devices && devices > 1 {
                format!("--random {n} over {devices} random devices (each device)")
            } else {
                format!("--random {n}")
            };
            check_fault_switches(a, share, &what)?;
        }
    }
    if a.commission && a.mode == Some(ModeArg::Open) {
        return Err(
            "--commission: commissioning needs the position sensor, which --mode open does not use: closed loop only".into(),
        );
    }
    let cfg = base_config(a)?;
    let modes: Vec<Mode> = run_modes(a).into_iter().map(mode).collect();
    if let Some(p) = a.period_us {
        a.period_whole_us = Some(check_period(&cfg, &modes, "--period-us", p, true)?);
    }
    // A swept period the controller refuses is a line of the sweep, not an error.
    a.sweep_whole_us = a
        .period_sweep
        .iter()
        .map(|&p| check_period(&cfg, &modes, "--period-sweep", p, false))
        .collect::<Result<_, _>>()?;
    if let Some(p) = &a.commission_record {
        check_writable("--commission-record", p)?;
    }
    if a.random.is_none() && !a.no_trace {
        let (csv, svg) = output_paths(a);
        check_writable(
            if a.trace.is_some() {
                "--trace"
            } else {
                "--out-dir"
            },
            &csv,
        )?;
        check_writable(
            if a.plot.is_some() {
                "--plot"
            } else {
                "--out-dir"
            },
            &svg,
        )?;
    }
    Ok(())
}

/// The tolerances of the `--tol-*` flags (each already checked by `parse_tolerance`), in
/// the tools' model of process variation.
fn tolerances(a: &Args) -> Tolerances {
    process_tolerances(a.tol_over_etch_um, a.tol_e_gpa, a.tol_thickness_um)
        .expect("parse_tolerance takes finite, non-negative tolerances only")
}

/// Device `index` of `--vary v` under `seed`: a random one is sample `index` of the tools'
/// draw (`dttm variation --seed SEED`).
fn variation(v: VaryArg, t: Tolerances, seed: u64, index: u64) -> Variation {
    match v {
        VaryArg::None => Variation::Nominal,
        VaryArg::Random => Variation::Random {
            tolerances: t,
            seed,
            index,
        },
        VaryArg::Soft => Variation::SoftCorner(t),
        VaryArg::Stiff => Variation::StiffCorner(t),
    }
}

fn mode(m: ModeArg) -> Mode {
    match m {
        ModeArg::Open => Mode::OpenLoop,
        ModeArg::Closed => Mode::ClosedLoop,
    }
}

fn default_mode(a: &Args) -> ModeArg {
    a.mode.unwrap_or(ModeArg::Closed)
}

/// A design file, read once per process (every run of a matrix or sweep uses it).
fn design_file(path: &PathBuf) -> Result<Design, String> {
    static READ: OnceLock<std::sync::Mutex<Vec<(PathBuf, Design)>>> = OnceLock::new();
    let read = READ.get_or_init(Default::default);
    if let Some((_, d)) = read
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .iter()
        .find(|(p, _)| p == path)
    {
        return Ok(d.clone());
    }
    let d = Design::from_file(path).map_err(|e| e.to_string())?;
    read.lock()
        .unwrap_or_else(|p| p.into_inner())
        .push((path.clone(), d.clone()));
    Ok(d)
}

fn base_config(a: &Args) -> Result<SimConfig, String> {
    let mut cfg = SimConfig::paper(mode(default_mode(a)));
    if let Some(path) = &a.design {
        let d = design_file(path).map_err(|e| format!("--design {e}"))?;
        cfg.firmware =
            firmware_table_for(&d).map_err(|e| format!("--design {}: {e}", path.display()))?;
        cfg.nominal = d;
    }
    if let Some(path) = &a.device_design {
        cfg.device_design = Some(design_file(path).map_err(|e| format!("--device-design {e}"))?);
    }
    cfg.device_model = a.device_model.map(|m| match m {
        ModelArg::Prbm => ModelKind::Prbm,
        ModelArg::Beam => ModelKind::Beam,
    });
    cfg.period_us = a.period_whole_us;
    cfg.dt_us = a.dt_us;
    if a.robust {
        cfg.firmware = firmware_table_with(&cfg.nominal, Some(robust_spec(a)?))?;
    }
    if a.firmware_without_return_path {
        cfg.firmware = dttm_firmware_sim::hysteresis::without_return_path(cfg.firmware);
    }
    if a.firmware_without_dynamics {
        cfg.firmware = without_dynamics(cfg.firmware);
    }
    cfg.seed = a.seed;
    if a.no_stops {
        cfg.plant.stop_um = None;
    }
    cfg.faults = a
        .fault
        .iter()
        .map(|f| FaultSpec {
            shock_g: a.shock_g,
            ..*f
        })
        .collect();
    Ok(cfg)
}

/// `table` with `dynamics: None`, made once per table.
fn without_dynamics(table: &'static DeviceTable) -> &'static DeviceTable {
    type Made = std::sync::Mutex<Vec<(usize, &'static DeviceTable)>>;
    static MADE: OnceLock<Made> = OnceLock::new();
    let key = table as *const DeviceTable as usize;
    let mut made = MADE
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(|p| p.into_inner());
    if let Some((_, t)) = made.iter().find(|(k, _)| *k == key) {
        return t;
    }
    let t: &'static DeviceTable = Box::leak(Box::new(DeviceTable {
        dynamics: None,
        ..*table
    }));
    made.push((key, t));
    t
}

fn base_nominal(a: &Args) -> Result<Design, String> {
    match &a.design {
        Some(path) => design_file(path),
        None => Ok(Design::paper_2009()),
    }
}

/// The robust windows of `--robust`, made once per process.
fn robust_spec(a: &Args) -> Result<&'static RobustSpec, String> {
    static SPEC: OnceLock<Result<RobustSpec, String>> = OnceLock::new();
    SPEC.get_or_init(|| {
        robust_spec_for(
            &base_nominal(a)?,
            tolerances(a),
            a.robust_samples,
            a.robust_seed,
        )
    })
    .as_ref()
    .map_err(Clone::clone)
}

fn outcome_line(o: &SwitchOutcome) -> String {
    let reported = match &o.reported {
        Some(Ok(s)) => format!("controller: {s}"),
        Some(Err(Fault::Command(e @ CommandError::OpenLoopCannot { .. }))) => {
            format!("controller: refused, nothing started: {e}")
        }
        Some(Err(f)) => format!("controller: fault ({f})"),
        None => "controller: still running".into(),
    };
    let mut extra = String::new();
    if o.tries > 1 {
        extra.push_str(&format!(", {} tries", o.tries));
    }
    if !o.faults.is_empty() {
        let names: Vec<&str> = o.faults.iter().map(|k| k.as_str()).collect();
        extra.push_str(&format!(", injected {}", names.join("+")));
    }
    if o.restarts > 0 {
        extra.push_str(&format!(", {} restart(s)", o.restarts));
    }
    format!(
        "switch {:>3}: {:>6} -> {:<6} {:<20} {:>6} us  peak {:6.2} uN  actuator energy {:8.1} pJ  ({reported}; shuttle in {} at {:.2} um{extra})",
        o.index,
        o.from.as_str(),
        o.to.as_str(),
        o.verdict.as_str(),
        o.duration_us,
        o.peak_force_un,
        o.actuator_work_pj,
        o.actual,
        o.actual_x_um,
    )
}

/// What the closed loop's releases did, and what the device's parts did.
fn releases_line(outcomes: &[SwitchOutcome]) -> String {
    let t = ReleaseTotals::of(outcomes.iter().flat_map(|o| &o.releases));
    let moved = outcomes
        .iter()
        .flat_map(|o| &o.events)
        .filter(|e| matches!(e, dttm_core::controller::Event::ReleaseMoved { .. }))
        .count();
    let (snaps, released_pj) = outcomes
        .iter()
        .fold((0, 0.0), |(n, e), o| (n + o.snaps.0, e + o.snaps.1));
    let pct = |k: usize| {
        if t.releases == 0 {
            0.0
        } else {
            100.0 * k as f64 / t.releases as f64
        }
    };
    let mut line = format!(
        "releases: {}, {} on to the target, {} fell back ({:.2} %), {} through the target and back, {} beyond, {} unjudged; the controller moved a release {moved} times",
        t.releases,
        t.reached,
        t.fell_back,
        pct(t.fell_back),
        t.through_and_back,
        t.beyond,
        t.unjudged,
    );
    if snaps > 0 {
        line.push_str(&format!(
            "; the device's parts snapped {snaps} times, releasing {released_pj:.1} pJ"
        ));
    }
    line
}

/// The refused legs of a run and why, grouped by reason: "up -> center, down -> center:
/// open loop carries the shuttle through center".
fn refused_words(s: &Summary) -> String {
    let mut groups: Vec<(OpenLoopVerdict, State, Vec<String>)> = Vec::new();
    for &(from, to, why) in &s.tally.refused_legs {
        let leg = format!("{from} -> {to}");
        match groups.iter_mut().find(|g| g.0 == why && g.1 == to) {
            Some(g) => g.2.push(leg),
            None => groups.push((why, to, vec![leg])),
        }
    }
    let parts: Vec<String> = groups
        .iter()
        .map(|(why, to, legs)| {
            let words = match why {
                OpenLoopVerdict::CarriedThrough => {
                    format!("open loop carries the shuttle through {to}")
                }
                w => format!("open loop cannot: {w}"),
            };
            format!("{}: {words}", legs.join(", "))
        })
        .collect();
    parts.join("; ")
}

/// ", 1333 refused (up -> center, down -> center: open loop carries the shuttle through
/// center)", or nothing when none was.
fn refused_part(s: &Summary) -> String {
    if s.tally.refused == 0 {
        String::new()
    } else {
        format!(", {} refused ({})", s.tally.refused, refused_words(s))
    }
}

/// "; 600 of the switches were to where the shuttle already was", or nothing.
fn already_part(s: &Summary) -> String {
    match s.tally.already_there {
        0 => String::new(),
        1 => "; 1 switch was to where the shuttle already was".into(),
        k => format!("; {k} switches were to where the shuttle already was"),
    }
}

fn print_summary(s: &Summary) {
    let t = &s.tally;
    println!(
        "summary: {} switches, {} reached ({} verified by the sensor), {} faults reported, {} missed, {} false claims, {} timeouts{}{}; success rate {:.2} %; {} us simulated, mean successful switch {:.0} us, actuator energy {:.1} pJ, peak force {:.2} uN",
        t.switches,
        t.successes,
        t.verified,
        t.fault_count(),
        t.missed,
        t.false_claims,
        t.timeouts,
        refused_part(s),
        already_part(s),
        100.0 * t.success_rate(),
        t.total_us,
        t.mean_success_us(),
        s.work_pj,
        s.peak_force_un
    );
}

/// Commissions `sim`'s device and prints what it measured beside the plant's truth;
/// false (after saying why) when the device was not commissioned.
fn commission_and_print(
    sim: &mut Simulation,
    record_to: Option<&std::path::Path>,
) -> Result<bool, String> {
    let c = match sim.commission().map_err(|e| e.to_string())? {
        Ok(c) => c,
        Err(e) => {
            println!("commissioning: {e}; no switch made");
            return Ok(false);
        }
    };
    println!(
        "commissioning: {:.1} ms simulated, {} pulses, through the simulator's drives and sensor; the controller switches by what it measured (Controller::calibrate_from)",
        c.duration_us as f64 / 1000.0,
        c.record.pulses
    );
    println!(
        "  {:<38} {:>10} {:>10} {:>10} {:>8}",
        "figure", "measured", "plant", "difference", "%"
    );
    for f in sim.figures(&c.record) {
        let rel = f.relative();
        println!(
            "  {:<38} {:>+10.3} {:>+10.3} {:>+10.3} {:>8}",
            f.name,
            f.measured,
            f.truth,
            f.difference(),
            if rel.is_finite() {
                format!("{:+.2}", 100.0 * rel)
            } else {
                "-".into()
            }
        );
    }
    println!(
        "  (forces commanded: the plant's over its comb gain {:.4}; stiffness the secant between the rests under the commissioning's step either way; positions in the sensor's frame)",
        sim.device().comb_gain
    );
    if let Some(path) = record_to {
        let json = serde_json::to_string_pretty(&c.record).map_err(|e| e.to_string())?;
        std::fs::write(path, json + "\n").map_err(|e| format!("{}: {e}", path.display()))?;
        println!("commissioning record: {}", path.display());
    }
    Ok(true)
}

/// The worst of the commissionings of a random row: per kind of figure, the largest
/// |measured - plant| (positions, um) or |relative| (thresholds, stiffness).
#[derive(Debug, Default, Clone, Copy)]
struct Worst {
    devices: usize,
    failed: usize,
    stable_um: f64,
    stiffness: f64,
    threshold: f64,
    no_return_um: f64,
    min_ms: f64,
    max_ms: f64,
}

impl Worst {
    fn add(&mut self, sim: &Simulation, c: &dttm_firmware_sim::sim::Commissioning) {
        let ms = c.duration_us as f64 / 1000.0;
        if self.devices == 0 {
            (self.min_ms, self.max_ms) = (ms, ms);
        }
        self.devices += 1;
        self.min_ms = self.min_ms.min(ms);
        self.max_ms = self.max_ms.max(ms);
        for f in sim.figures(&c.record) {
            let (slot, v) = if f.name.starts_with("stable") {
                (&mut self.stable_um, f.difference().abs())
            } else if f.name.starts_with("stiffness") {
                (&mut self.stiffness, f.relative().abs())
            } else if f.name.starts_with("threshold") {
                (&mut self.threshold, f.relative().abs())
            } else {
                (&mut self.no_return_um, f.difference().abs())
            };
            if v > *slot || v.is_nan() {
                *slot = v;
            }
        }
    }

    fn line(&self) -> String {
        format!(
            "commissioned {} device(s) ({} refused), {:.1} .. {:.1} ms each; worst against the plant: stable points {:.3} um, stiffness {:.1} %, thresholds {:.2} %, points of no return {:.3} um",
            self.devices,
            self.failed,
            self.min_ms,
            self.max_ms,
            self.stable_um,
            100.0 * self.stiffness,
            100.0 * self.threshold,
            self.no_return_um
        )
    }
}

fn run_sequence(a: &Args) -> Result<bool, String> {
    let states = sequence_targets(a)?;
    let mut cfg = base_config(a)?;
    cfg.variation = variation(a.vary, tolerances(a), a.seed, 0);
    cfg.record_trace = !a.no_trace;
    let mut sim = Simulation::new(cfg).map_err(|e| e.to_string())?;
    println!("{}", sim.plant_summary());
    println!("{}", sim.firmware_summary());
    if a.commission && !commission_and_print(&mut sim, a.commission_record.as_deref())? {
        return Ok(false);
    }
    let outcomes = sim.run_sequence(&states);
    for o in &outcomes {
        println!("{}", outcome_line(o));
    }
    let s = Summary::of(&outcomes);
    print_summary(&s);
    println!("{}", releases_line(&outcomes));
    if sim.actuator().violations > 0 {
        println!(
            "the controller asked the actuator beyond its limits {} times",
            sim.actuator().violations
        );
    }
    if !a.no_trace {
        let (csv, svg) = output_paths(a);
        std::fs::write(&csv, trace::to_csv(sim.trace()))
            .map_err(|e| format!("{}: {e}", csv.display()))?;
        let (title, mut lines) =
            trace::headline(State::Center, &outcomes, default_mode(a) == ModeArg::Open);
        lines.push(format!(
            "{} loop, {} us period; device {} ({} model), tables of {}; seed {}",
            if default_mode(a) == ModeArg::Open {
                "open"
            } else {
                "closed"
            },
            sim.controller_config().period_us,
            sim.device().design.name,
            sim.device().design.model_kind,
            sim.config().firmware.name,
            a.seed
        ));
        std::fs::write(
            &svg,
            trace::to_svg(
                &title,
                &lines.join("\n"),
                sim.trace(),
                sim.truth(),
                &outcomes,
            ),
        )
        .map_err(|e| format!("{}: {e}", svg.display()))?;
        println!("trace: {}", csv.display());
        println!("plot: {}", svg.display());
    }
    never_injected(&sim, "the run")?;
    Ok(s.tally.successes == s.tally.switches && sim.actuator().violations == 0)
}

/// Refuses a run whose faults did not all happen: one at an absolute time after the run
/// ended (the other kinds are refused before the run).
fn never_injected(sim: &Simulation, what: &str) -> Result<(), String> {
    let missed = sim.faults_not_started();
    match missed.first() {
        None => Ok(()),
        Some(f) => Err(format!(
            "--fault {}: never injected: {what} ended at {} us, before it was due; no fault was simulated there",
            fault_name(f),
            sim.now_us()
        )),
    }
}

/// The configuration of device `d` of a random run (`period_us`: the sweep's period, or
/// `None` for --period-us or the default).
fn run_config(
    a: &Args,
    m: ModeArg,
    v: VaryArg,
    period_us: Option<u64>,
    d: usize,
) -> Result<SimConfig, String> {
    let mut cfg = base_config(a)?;
    cfg.mode = mode(m);
    cfg.variation = variation(v, tolerances(a), a.seed, d as u64);
    cfg.seed = a.seed.wrapping_add(d as u64);
    if period_us.is_some() {
        cfg.period_us = period_us;
    }
    Ok(cfg)
}

/// Set when a random run's fault was never injected on some device.
static NOT_INJECTED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// N random switches on one kind of device at one control period; returns the summary.
fn random_run(
    a: &Args,
    m: ModeArg,
    v: VaryArg,
    period_us: Option<u64>,
    n: usize,
    comm: bool,
) -> Result<(Summary, u64, Vec<SwitchOutcome>, Worst), String> {
    let mut worst = Worst::default();
    let mut total = Vec::with_capacity(n);
    let mut violations = 0;
    let mut not_injected: Option<(String, usize)> = None;
    let progress = progress_bar(n, m, v, period_us);
    let devices = if v == VaryArg::Random {
        random_device_count(a, n)
    } else {
        1
    };
    for d in 0..devices {
        let share = n / devices + usize::from(d < n % devices);
        let cfg = run_config(a, m, v, period_us, d)?;
        let mut sim = Simulation::new(cfg).map_err(|e| e.to_string())?;
        if comm {
            // A device that is not commissioned switches by the tables, and is counted.
            match sim.commission().map_err(|e| e.to_string())? {
                Ok(c) => worst.add(&sim, &c),
                Err(e) => {
                    worst.failed += 1;
                    println!("  device {d}: {e}; it switches by the tables");
                }
            }
        }
        let targets = random_targets(share, a.seed.wrapping_add(1000 + d as u64), State::Center);
        // As `Simulation::run_sequence`, a switch at a time for the progress bar.
        let mut at = State::Center;
        for (i, &t) in targets.iter().enumerate() {
            if i > 0 && sim.config().gap_us > 0 {
                sim.idle(sim.config().gap_us);
            }
            if a.from_rest {
                sim.place_at_rest(at);
            }
            total.push(sim.switch_to(t));
            at = t;
            if let Some(p) = &progress {
                p.inc(1);
            }
        }
        violations += sim.actuator().violations;
        if let Some(f) = sim.faults_not_started().first() {
            let e = not_injected.get_or_insert((fault_name(f), 0));
            e.1 += 1;
        }
    }
    if let Some((f, k)) = not_injected {
        println!(
            "  --fault {f}: never injected on {k} of {devices} device(s): their runs ended before it was due"
        );
        NOT_INJECTED.store(true, std::sync::atomic::Ordering::Relaxed);
    }
    if let Some(p) = progress {
        p.finish_and_clear();
    }
    Ok((Summary::of(&total), violations, total, worst))
}

/// A progress bar on standard error when it is a terminal (random runs take minutes).
fn progress_bar(
    n: usize,
    m: ModeArg,
    v: VaryArg,
    period_us: Option<u64>,
) -> Option<indicatif::ProgressBar> {
    use std::io::IsTerminal;
    if !std::io::stderr().is_terminal() {
        return None;
    }
    let pb = indicatif::ProgressBar::new(n as u64);
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{msg} [{bar:40.cyan/blue}] {pos}/{len} switches ({elapsed}, about {eta} left)",
    ) {
        pb.set_style(style.progress_chars("=> "));
    }
    let dev = match v {
        VaryArg::None => "nominal",
        VaryArg::Soft => "soft-corner",
        VaryArg::Stiff => "stiff-corner",
        VaryArg::Random => "random",
    };
    let mode = if m == ModeArg::Open { "open" } else { "closed" };
    let period = period_us.map_or(String::new(), |p| format!(", {p} us period"));
    pb.set_message(format!("{mode} loop, {dev} devices{period}"));
    Some(pb)
}

/// Success rate of each transition (from the true start state to the target).
fn print_by_transition(outcomes: &[SwitchOutcome]) {
    for from in State::ALL {
        for to in State::ALL {
            let these: Vec<&SwitchOutcome> = outcomes
                .iter()
                .filter(|o| o.from == from && o.to == to)
                .collect();
            if these.is_empty() || from == to {
                continue;
            }
            let ok = these.iter().filter(|o| o.verdict.is_success()).count();
            let refused = these
                .iter()
                .filter(|o| matches!(o.verdict, dttm_firmware_sim::sim::Verdict::Refused(_)))
                .count();
            println!(
                "  {:>6} -> {:<6} {:>6} switches {:>7.2} % reached{}",
                from.as_str(),
                to.as_str(),
                these.len(),
                100.0 * ok as f64 / these.len() as f64,
                if refused > 0 {
                    format!(", {refused} refused")
                } else {
                    String::new()
                }
            );
        }
    }
}

/// With `--robust`: the robust windows the firmware is given, first.
fn print_robust(a: &Args) -> Result<(), String> {
    if a.robust {
        let spec = robust_spec(a)?;
        println!(
            "robust table: {} of {} devices tristable; {}",
            spec.windows.tristable,
            a.robust_samples + 8,
            spec.provenance
        );
        for w in &spec.windows.windows {
            println!("  {w}");
        }
    }
    Ok(())
}

/// One row kind of a random run: mode, device, and whether it is commissioned.
type Combo = (ModeArg, VaryArg, bool);

/// The (mode, device, commissioned) rows of a random run: with --commission every
/// closed-loop row without and with commissioning.
fn random_combos(a: &Args) -> Vec<Combo> {
    let modes = run_modes(a);
    let devices = if a.matrix {
        vec![
            VaryArg::None,
            VaryArg::Soft,
            VaryArg::Stiff,
            VaryArg::Random,
        ]
    } else {
        vec![a.vary]
    };
    let comms = |m: ModeArg| {
        if a.commission && m == ModeArg::Closed {
            vec![false, true]
        } else {
            vec![false]
        }
    };
    modes
        .iter()
        .flat_map(|&m| {
            devices
                .iter()
                .flat_map(move |&d| comms(m).into_iter().map(move |c| (m, d, c)))
        })
        .collect()
}

/// What is simulated against what: the first combination's device, undrawn.
fn print_setup(a: &Args, combos: &[Combo]) -> Result<(), String> {
    let cfg = run_config(a, combos[0].0, VaryArg::None, None, 0)?;
    let sim = Simulation::new(cfg).map_err(|e| e.to_string())?;
    println!("{}", sim.plant_summary());
    println!("{}", sim.firmware_summary());
    if combos.iter().any(|c| c.1 != VaryArg::None) {
        println!(
            "devices drawn around the plant's design: random within {} (seed {}; device d is sample d of its draws)",
            describe_tolerances(&tolerances(a)),
            a.seed
        );
    }
    Ok(())
}

/// The forces open loop plans with this firmware table (robust or nominal).
fn print_planned_forces(a: &Args) -> Result<(), String> {
    let mut cfg = base_config(a)?;
    cfg.mode = Mode::OpenLoop;
    let planned = dttm_core::controller::Controller::new(
        cfg.firmware,
        cfg.controller_config(),
        State::Center,
    );
    match planned {
        Ok(c) => {
            let f = |from, to| {
                c.planned_force_un(from, to)
                    .map_or("-".to_string(), |f| format!("{f:+.3}"))
            };
            println!(
                "open-loop forces ({} windows): center->up {} uN, center->down {} uN, up->center {} uN, down->center {} uN",
                if cfg.firmware.robust_windows.is_some() { "robust" } else { "nominal" },
                f(State::Center, State::Up),
                f(State::Center, State::Down),
                f(State::Up, State::Center),
                f(State::Down, State::Center)
            );
        }
        Err(e) => println!("open loop refuses this table: {e}"),
    }
    Ok(())
}

fn print_header(a: &Args) {
    println!(
        "{:<7} {:<8} {}{:>6} {:>8} {:>10} {:>9} {:>7} {:>12} {:>8} {:>8} {:>10} {:>8}",
        "mode",
        "device",
        if a.commission { "comm " } else { "" },
        "period",
        "switches",
        "success %",
        "verified",
        "faults",
        "false claims",
        "timeouts",
        "refused",
        "mean us",
        "wall s"
    );
}

/// The row's device word.
fn device_word(v: VaryArg) -> &'static str {
    match v {
        VaryArg::None => "nominal",
        VaryArg::Soft => "soft",
        VaryArg::Stiff => "stiff",
        VaryArg::Random => "random",
    }
}

fn mode_word(m: ModeArg) -> &'static str {
    if m == ModeArg::Open {
        "open"
    } else {
        "closed"
    }
}

/// How one row of a random run ended.
struct Row {
    /// The control period, us.
    period: u64,
    /// The controller refused the period (a sweep's row).
    refused: bool,
    /// Every switch succeeded within the actuator's limits.
    all_ok: bool,
    /// At least 99.9 % and no false claim.
    keeps: bool,
}

/// One row: the random switches of mode `m` on devices `v` at period `p`, printed.
fn random_row(a: &Args, (m, v, comm): Combo, p: Option<u64>, n: usize) -> Result<Row, String> {
    let (dev, mode_s) = (device_word(v), mode_word(m));
    // The commissioning column, with --commission only.
    let comm_s = match (a.commission, comm) {
        (false, _) => "",
        (true, false) => "no   ",
        (true, true) => "yes  ",
    };
    // The period column: the one asked for, else the controller's default.
    let cfg = run_config(a, m, v, p, 0)?;
    let period = cfg.controller_config().period_us;
    if !a.period_sweep.is_empty() {
        // A period the controller refuses is a result of the sweep, not an error.
        match Simulation::new(cfg) {
            Err(SimError::Config(e)) => {
                println!("{mode_s:<7} {dev:<8} {comm_s}{period:>6} refused by the controller: {e}");
                return Ok(Row {
                    period: u64::from(period),
                    refused: true,
                    all_ok: false,
                    keeps: false,
                });
            }
            Err(e) => return Err(e.to_string()),
            Ok(_) => {}
        }
    }
    let t0 = Instant::now();
    let (s, violations, outcomes, worst) = random_run(a, m, v, p, n, comm)?;
    let t = &s.tally;
    println!(
        "{:<7} {:<8} {}{:>6} {:>8} {:>10.2} {:>9} {:>7} {:>12} {:>8} {:>8} {:>10.0} {:>8.2}",
        mode_s,
        dev,
        comm_s,
        period,
        t.switches,
        100.0 * t.success_rate(),
        t.verified,
        t.fault_count(),
        t.false_claims,
        t.timeouts,
        t.refused,
        t.mean_success_us(),
        t0.elapsed().as_secs_f64()
    );
    if t.refused > 0 {
        println!(
            "  refused {} ({}), nothing started{}",
            t.refused,
            refused_words(&s),
            already_part(&s)
        );
    }
    if violations > 0 {
        println!("  the controller asked beyond the actuator's limits {violations} times");
    }
    if comm {
        println!("  {}", worst.line());
    }
    if m == ModeArg::Closed {
        println!("  {}", releases_line(&outcomes));
    }
    if a.by_transition {
        print_by_transition(&outcomes);
    }
    Ok(Row {
        period: u64::from(period),
        refused: false,
        all_ok: t.successes == t.switches && violations == 0 && worst.failed == 0,
        keeps: t.success_rate() >= 0.999 && t.false_claims == 0,
    })
}

/// A sweep's verdict per combination: the longest period up to which every swept period
/// keeps 99.9 % with no false claim.
fn print_sweep_verdicts(combos: &[Combo], kept: &[(Combo, Row)]) {
    for &(m, v, comm) in combos {
        let mut these: Vec<(u64, bool)> = kept
            .iter()
            .filter(|k| k.0 == (m, v, comm))
            .map(|k| (k.1.period, k.1.keeps))
            .collect();
        these.sort_unstable();
        let longest = these.iter().take_while(|k| k.1).last().map(|k| k.0);
        println!(
            "{} loop, {} device(s){}: longest swept period keeping >= 99.9 % with no false claim: {}",
            mode_word(m),
            match v {
                VaryArg::None => "nominal",
                VaryArg::Soft => "soft-corner",
                VaryArg::Stiff => "stiff-corner",
                VaryArg::Random => "random",
            },
            if comm { ", commissioned" } else { "" },
            longest.map_or("none".to_string(), |p| format!("{p} us"))
        );
    }
}

fn run_random(a: &Args, n: usize) -> Result<bool, String> {
    print_robust(a)?;
    let combos = random_combos(a);
    let periods: Vec<Option<u64>> = if a.sweep_whole_us.is_empty() {
        vec![a.period_whole_us]
    } else {
        a.sweep_whole_us.iter().map(|&p| Some(p)).collect()
    };
    print_setup(a, &combos)?;
    if a.by_transition {
        print_planned_forces(a)?;
    }
    print_header(a);
    let mut kept: Vec<(Combo, Row)> = Vec::new();
    for &p in &periods {
        for &c in &combos {
            kept.push((c, random_row(a, c, p, n)?));
        }
    }
    let all_ok = kept.iter().all(|k| k.1.all_ok);
    if !a.period_sweep.is_empty() {
        if kept.iter().all(|k| k.1.refused) {
            return Err("the controller refused every period of the sweep".into());
        }
        print_sweep_verdicts(&combos, &kept);
    }
    Ok(all_ok)
}

fn main() -> ExitCode {
    let mut a = Args::parse();
    if let Err(e) = check_args(&mut a) {
        eprintln!("dttm-sim: {e}");
        return ExitCode::from(2);
    }
    let result = match a.random {
        Some(n) => run_random(&a, n),
        None => run_sequence(&a),
    };
    if result.is_ok() && NOT_INJECTED.load(std::sync::atomic::Ordering::Relaxed) {
        eprintln!(
            "dttm-sim: a --fault was never injected (see above): no fault was simulated there"
        );
        return ExitCode::from(2);
    }
    match result {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(e) => {
            eprintln!("dttm-sim: {e}");
            ExitCode::from(2)
        }
    }
}
