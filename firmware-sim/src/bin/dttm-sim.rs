//! `dttm-sim`: switch a simulated DTTM with dttm-core's controller and report each switch.
//!
//! The firmware's tables come from `--design` (default: the paper's device, PRBM); the
//! simulated device (the plant) from `--device-design` (default: the same design) solved
//! with `--device-model` (default: that design's `[model] kind`), so that the firmware
//! can be run against a device its tables do not describe.
//!
//! Exit status: 0 when every switch reached its target and the controller said so (closed
//! loop: verified by its sensor; open loop: the controller assumed it, the simulator
//! checked it); 1 when any switch failed, reported a fault or made a false claim (in a
//! `--period-sweep`: at any period, or a period the controller refused); 2 when the
//! simulation could not be set up (a bad file, a device that is not tristable, a control
//! period the controller refuses).

use clap::{Parser, ValueEnum};
use dttm_core::controller::Mode;
use dttm_core::table::{DeviceTable, State};
use dttm_firmware_sim::fault::FaultSpec;
use dttm_firmware_sim::releases::ReleaseTotals;
use dttm_firmware_sim::sim::{
    firmware_table_for, firmware_table_with, random_targets, robust_spec_for, SimConfig, SimError,
    Simulation, Summary, SwitchOutcome,
};
use dttm_firmware_sim::trace;
use dttm_firmware_sim::variation::{Tolerances, Variation};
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
#[command(name = "dttm-sim", version)]
struct Args {
    /// States to visit, comma-separated; the shuttle starts at center (a leading
    /// `center` is the starting point, not a switch).
    #[arg(
        long,
        default_value = "center,up,down,center,up",
        value_delimiter = ','
    )]
    sequence: Vec<String>,
    /// Seed of the sensor noise, the random device and the random sequence.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Open loop (timed pulses) or closed loop (position sensor); default closed, and
    /// with --matrix both unless given.
    #[arg(long, value_enum)]
    mode: Option<ModeArg>,
    /// Which device to simulate around the device design.
    #[arg(long, value_enum, default_value_t = VaryArg::None)]
    vary: VaryArg,
    /// Over-etch tolerance, +/- um.
    #[arg(long, default_value_t = Tolerances::default().over_etch_um)]
    tol_over_etch_um: f64,
    /// Young's modulus tolerance, +/- GPa.
    #[arg(long, default_value_t = Tolerances::default().youngs_modulus_gpa)]
    tol_e_gpa: f64,
    /// Film thickness tolerance, +/- um.
    #[arg(long, default_value_t = Tolerances::default().thickness_um)]
    tol_thickness_um: f64,
    /// Inject a fault: KIND[@WHEN][:DURATION_US], KIND one of stuck, dead-actuator,
    /// dropout, power-loss, shock; WHEN `T` (absolute, us) or `sN[+T]` (T us into switch
    /// N, 0-based; default s0+20). Repeatable.
    #[arg(long)]
    fault: Vec<FaultSpec>,
    /// Peak acceleration of a shock fault, g.
    #[arg(long, default_value_t = 150_000.0)]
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
    /// tables). It must be a whole number of integration steps; a period the controller
    /// refuses exits 2 with its reason.
    #[arg(long, conflicts_with = "period_sweep")]
    period_us: Option<u64>,
    /// With --random: run the same random experiment (same devices, targets and sensor
    /// noise) at each of these control periods, us, comma-separated (e.g. 1,2,3,5); one
    /// line per period, then the longest period that keeps 99.9 %.
    #[arg(long, value_delimiter = ',', requires = "random")]
    period_sweep: Vec<u64>,
    /// Give the firmware its tables without their dynamics (as a design file without
    /// `[dynamics]` builds them): the controller then refuses no period for its length
    /// (and defaults to 1 us), so that a sweep shows what a refused period would do.
    #[arg(long)]
    firmware_without_dynamics: bool,
    /// The plant's integration step (RK4), us.
    #[arg(long, default_value_t = dttm_firmware_sim::plant::DEFAULT_DT_US)]
    dt_us: f64,
    /// Run N random switches instead of --sequence and print the success rate.
    #[arg(long)]
    random: Option<usize>,
    /// With --random: run every combination of open/closed loop and nominal, soft
    /// corner, stiff corner and randomly drawn devices.
    #[arg(long)]
    matrix: bool,
    /// With --random and random devices: how many devices to draw.
    #[arg(long, default_value_t = 20)]
    devices: usize,
    /// Free travel (no stops at +/-30 um).
    #[arg(long)]
    no_stops: bool,
    /// Where to write the trace CSV and SVG.
    #[arg(long, default_value = ".")]
    out_dir: PathBuf,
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

fn tolerances(a: &Args) -> Tolerances {
    Tolerances {
        over_etch_um: a.tol_over_etch_um,
        youngs_modulus_gpa: a.tol_e_gpa,
        thickness_um: a.tol_thickness_um,
    }
}

fn variation(v: VaryArg, t: Tolerances, seed: u64) -> Variation {
    match v {
        VaryArg::None => Variation::Nominal,
        VaryArg::Random => Variation::Random {
            tolerances: t,
            seed,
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
        let d = design_file(path)?;
        cfg.firmware = firmware_table_for(&d).map_err(|e| format!("{}: {e}", path.display()))?;
        cfg.nominal = d;
    }
    if let Some(path) = &a.device_design {
        cfg.device_design = Some(design_file(path)?);
    }
    cfg.device_model = a.device_model.map(|m| match m {
        ModelArg::Prbm => ModelKind::Prbm,
        ModelArg::Beam => ModelKind::Beam,
    });
    cfg.period_us = a.period_us;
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

fn print_summary(s: &Summary) {
    println!(
        "summary: {} switches, {} reached ({} verified by the sensor), {} faults reported, {} missed, {} false claims, {} timeouts; success rate {:.2} %; {} us simulated, mean successful switch {:.0} us, actuator energy {:.1} pJ, peak force {:.2} uN",
        s.switches,
        s.successes,
        s.verified,
        s.faults,
        s.missed,
        s.wrong,
        s.timeouts,
        100.0 * s.success_rate(),
        s.total_us,
        s.mean_success_us,
        s.work_pj,
        s.peak_force_un
    );
}

fn run_sequence(a: &Args) -> Result<bool, String> {
    let mut states = a
        .sequence
        .iter()
        .map(|s| parse_state(s))
        .collect::<Result<Vec<_>, _>>()?;
    if states.first() == Some(&State::Center) {
        states.remove(0);
    }
    let mut cfg = base_config(a)?;
    cfg.variation = variation(a.vary, tolerances(a), a.seed);
    cfg.record_trace = !a.no_trace;
    let mut sim = Simulation::new(cfg).map_err(|e| e.to_string())?;
    println!("{}", sim.plant_summary());
    println!("{}", sim.firmware_summary());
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
        std::fs::create_dir_all(&a.out_dir).map_err(|e| format!("{}: {e}", a.out_dir.display()))?;
        let csv = a.out_dir.join("dttm-sim-trace.csv");
        let svg = a.out_dir.join("dttm-sim-trace.svg");
        std::fs::write(&csv, trace::to_csv(sim.trace()))
            .map_err(|e| format!("{}: {e}", csv.display()))?;
        let title = format!("dttm-sim: {}", a.sequence.join(" → "));
        let sub = format!(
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
        );
        std::fs::write(
            &svg,
            trace::to_svg(&title, &sub, sim.trace(), sim.truth(), &outcomes),
        )
        .map_err(|e| format!("{}: {e}", svg.display()))?;
        println!("trace: {}", csv.display());
        println!("plot: {}", svg.display());
    }
    Ok(s.successes == s.switches && sim.actuator().violations == 0)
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
    cfg.variation = variation(v, tolerances(a), a.seed.wrapping_add(d as u64));
    cfg.seed = a.seed.wrapping_add(d as u64);
    if period_us.is_some() {
        cfg.period_us = period_us;
    }
    Ok(cfg)
}

/// N random switches on one kind of device at one control period; returns the summary.
fn random_run(
    a: &Args,
    m: ModeArg,
    v: VaryArg,
    period_us: Option<u64>,
    n: usize,
) -> Result<(Summary, u64, Vec<SwitchOutcome>), String> {
    let mut total = Vec::with_capacity(n);
    let mut violations = 0;
    let progress = progress_bar(n, m, v, period_us);
    let devices = if v == VaryArg::Random {
        a.devices.max(1)
    } else {
        1
    };
    for d in 0..devices {
        let share = n / devices + usize::from(d < n % devices);
        let cfg = run_config(a, m, v, period_us, d)?;
        let mut sim = Simulation::new(cfg).map_err(|e| e.to_string())?;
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
    }
    if let Some(p) = progress {
        p.finish_and_clear();
    }
    Ok((Summary::of(&total), violations, total))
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
            println!(
                "  {:>6} -> {:<6} {:>6} switches {:>7.2} % reached",
                from.as_str(),
                to.as_str(),
                these.len(),
                100.0 * ok as f64 / these.len() as f64
            );
        }
    }
}

fn run_random(a: &Args, n: usize) -> Result<bool, String> {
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
    let modes = match (a.matrix, a.mode) {
        (true, None) => vec![ModeArg::Open, ModeArg::Closed],
        (_, m) => vec![m.unwrap_or(ModeArg::Closed)],
    };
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
    let combos: Vec<(ModeArg, VaryArg)> = modes
        .iter()
        .flat_map(|&m| devices.iter().map(move |&d| (m, d)))
        .collect();
    let periods: Vec<Option<u64>> = if a.period_sweep.is_empty() {
        vec![a.period_us]
    } else {
        a.period_sweep.iter().map(|&p| Some(p)).collect()
    };
    // What is simulated against what: the first combination's device, undrawn.
    {
        let cfg = run_config(a, combos[0].0, VaryArg::None, None, 0)?;
        let sim = Simulation::new(cfg).map_err(|e| e.to_string())?;
        println!("{}", sim.plant_summary());
        println!("{}", sim.firmware_summary());
        if combos.iter().any(|c| c.1 != VaryArg::None) {
            println!(
                "devices drawn around the plant's design: {}",
                variation(VaryArg::Random, tolerances(a), a.seed).describe()
            );
        }
    }
    if a.by_transition {
        // The forces open loop plans with this firmware table (robust or nominal).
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
    }
    let mut all_ok = true;
    println!(
        "{:<7} {:<8} {:>6} {:>8} {:>10} {:>9} {:>7} {:>12} {:>8} {:>10} {:>8}",
        "mode",
        "device",
        "period",
        "switches",
        "success %",
        "verified",
        "faults",
        "false claims",
        "timeouts",
        "mean us",
        "wall s"
    );
    let mut kept: Vec<((ModeArg, VaryArg), u64, bool)> = Vec::new();
    let mut refusals = 0;
    for &p in &periods {
        for &(m, v) in &combos {
            let dev = match v {
                VaryArg::None => "nominal",
                VaryArg::Soft => "soft",
                VaryArg::Stiff => "stiff",
                VaryArg::Random => "random",
            };
            let mode_s = if m == ModeArg::Open { "open" } else { "closed" };
            // The period column: the one asked for, else the controller's default.
            let cfg = run_config(a, m, v, p, 0)?;
            let period = cfg.controller_config().period_us;
            if !a.period_sweep.is_empty() {
                // A period the controller refuses is a result of the sweep, not an error.
                match Simulation::new(cfg) {
                    Err(SimError::Config(e)) => {
                        println!("{mode_s:<7} {dev:<8} {period:>6} refused by the controller: {e}");
                        refusals += 1;
                        all_ok = false;
                        kept.push(((m, v), u64::from(period), false));
                        continue;
                    }
                    Err(e) => return Err(e.to_string()),
                    Ok(_) => {}
                }
            }
            let t0 = Instant::now();
            let (s, violations, outcomes) = random_run(a, m, v, p, n)?;
            println!(
                "{:<7} {:<8} {:>6} {:>8} {:>10.2} {:>9} {:>7} {:>12} {:>8} {:>10.0} {:>8.2}",
                mode_s,
                dev,
                period,
                s.switches,
                100.0 * s.success_rate(),
                s.verified,
                s.faults,
                s.wrong,
                s.timeouts,
                s.mean_success_us,
                t0.elapsed().as_secs_f64()
            );
            if violations > 0 {
                println!("  the controller asked beyond the actuator's limits {violations} times");
            }
            if m == ModeArg::Closed {
                println!("  {}", releases_line(&outcomes));
            }
            if a.by_transition {
                print_by_transition(&outcomes);
            }
            all_ok &= s.successes == s.switches && violations == 0;
            kept.push((
                (m, v),
                u64::from(period),
                s.success_rate() >= 0.999 && s.wrong == 0,
            ));
        }
    }
    if !a.period_sweep.is_empty() {
        if refusals == kept.len() {
            return Err("the controller refused every period of the sweep".into());
        }
        for &(m, v) in &combos {
            let mut these: Vec<(u64, bool)> = kept
                .iter()
                .filter(|k| k.0 == (m, v))
                .map(|k| (k.1, k.2))
                .collect();
            these.sort_unstable();
            // The longest period up to which every swept period keeps 99.9 %.
            let longest = these.iter().take_while(|k| k.1).last().map(|k| k.0);
            println!(
                "{} loop, {} device(s): longest swept period keeping >= 99.9 % with no false claim: {}",
                if m == ModeArg::Open { "open" } else { "closed" },
                match v {
                    VaryArg::None => "nominal",
                    VaryArg::Soft => "soft-corner",
                    VaryArg::Stiff => "stiff-corner",
                    VaryArg::Random => "random",
                },
                longest.map_or("none".to_string(), |p| format!("{p} us"))
            );
        }
    }
    Ok(all_ok)
}

fn main() -> ExitCode {
    let a = Args::parse();
    let result = match a.random {
        Some(n) => run_random(&a, n),
        None => run_sequence(&a),
    };
    match result {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(e) => {
            eprintln!("dttm-sim: {e}");
            ExitCode::from(2)
        }
    }
}
