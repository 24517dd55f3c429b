//! `dttm-sim`: switch a simulated DTTM with dttm-core's controller and report each switch.
//!
//! Exit status: 0 when every switch reached its target and the controller said so (closed
//! loop: verified by its sensor; open loop: the controller assumed it, the simulator
//! checked it); 1 when any switch failed, reported a fault or made a false claim; 2 when
//! the simulation could not be set up.

use clap::{Parser, ValueEnum};
use dttm_core::controller::Mode;
use dttm_core::table::State;
use dttm_firmware_sim::fault::FaultSpec;
use dttm_firmware_sim::sim::{
    firmware_table_for, firmware_table_with, random_targets, robust_spec_for, SimConfig,
    Simulation, Summary, SwitchOutcome,
};
use dttm_firmware_sim::trace;
use dttm_firmware_sim::variation::{Tolerances, Variation};
use dttm_tables::codegen::RobustSpec;
use dttm_tables::design::Design;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::OnceLock;
use std::time::Instant;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum ModeArg {
    Open,
    Closed,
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
    /// Open loop (timed pulses) or closed loop (position sensor).
    #[arg(long, value_enum, default_value_t = ModeArg::Closed)]
    mode: ModeArg,
    /// Which device to simulate around the nominal design.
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
    /// The nominal design file (default: the paper's device); the firmware's tables are
    /// made from it.
    #[arg(long)]
    design: Option<PathBuf>,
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

fn base_config(a: &Args) -> Result<SimConfig, String> {
    let mut cfg = SimConfig::paper(mode(a.mode));
    if let Some(path) = &a.design {
        let d = Design::from_file(path).map_err(|e| e.to_string())?;
        cfg.firmware = firmware_table_for(&d).map_err(|e| format!("{}: {e}", path.display()))?;
        cfg.nominal = d;
    }
    if a.robust {
        cfg.firmware = firmware_table_with(&cfg.nominal, Some(robust_spec(a)?))?;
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

fn base_nominal(a: &Args) -> Result<Design, String> {
    match &a.design {
        Some(path) => Design::from_file(path).map_err(|e| e.to_string()),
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
    let d = sim.device();
    let t = sim.truth();
    println!(
        "device: {} ({} loop); simulated stable points {:.3} / {:.3} / {:.3} um, unstable {:.3} / {:.3} um; comb gain {:.4}, mass {:.2} ng",
        d.design.name,
        if a.mode == ModeArg::Open { "open" } else { "closed" },
        t.down_um,
        t.center_um,
        t.up_um,
        t.unstable_low_um,
        t.unstable_high_um,
        d.comb_gain,
        sim.plant().params.mass_ng
    );
    let outcomes = sim.run_sequence(&states);
    for o in &outcomes {
        println!("{}", outcome_line(o));
    }
    let s = Summary::of(&outcomes);
    print_summary(&s);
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
            "{} loop, {}; seed {}",
            if a.mode == ModeArg::Open {
                "open"
            } else {
                "closed"
            },
            sim.device().design.name,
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

/// N random switches on one kind of device; returns the summary.
fn random_run(
    a: &Args,
    m: ModeArg,
    v: VaryArg,
    n: usize,
) -> Result<(Summary, u64, Vec<SwitchOutcome>), String> {
    let mut total = Vec::with_capacity(n);
    let mut violations = 0;
    let progress = progress_bar(n, m, v);
    let devices = if v == VaryArg::Random {
        a.devices.max(1)
    } else {
        1
    };
    for d in 0..devices {
        let share = n / devices + usize::from(d < n % devices);
        let mut cfg = base_config(a)?;
        cfg.mode = mode(m);
        cfg.variation = variation(v, tolerances(a), a.seed.wrapping_add(d as u64));
        cfg.seed = a.seed.wrapping_add(d as u64);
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
fn progress_bar(n: usize, m: ModeArg, v: VaryArg) -> Option<indicatif::ProgressBar> {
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
    pb.set_message(format!("{mode} loop, {dev} devices"));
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
    let combos: Vec<(ModeArg, VaryArg)> = if a.matrix {
        let mut v = Vec::new();
        for m in [ModeArg::Open, ModeArg::Closed] {
            for d in [
                VaryArg::None,
                VaryArg::Soft,
                VaryArg::Stiff,
                VaryArg::Random,
            ] {
                v.push((m, d));
            }
        }
        v
    } else {
        vec![(a.mode, a.vary)]
    };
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
        "{:<7} {:<8} {:>8} {:>10} {:>9} {:>7} {:>7} {:>8} {:>10} {:>8}",
        "mode",
        "device",
        "switches",
        "success %",
        "verified",
        "faults",
        "wrong",
        "timeouts",
        "mean us",
        "wall s"
    );
    for (m, v) in combos {
        let t0 = Instant::now();
        let (s, violations, outcomes) = random_run(a, m, v, n)?;
        let dev = match v {
            VaryArg::None => "nominal",
            VaryArg::Soft => "soft",
            VaryArg::Stiff => "stiff",
            VaryArg::Random => "random",
        };
        println!(
            "{:<7} {:<8} {:>8} {:>10.2} {:>9} {:>7} {:>7} {:>8} {:>10.0} {:>8.2}",
            if m == ModeArg::Open { "open" } else { "closed" },
            dev,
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
        if a.by_transition {
            print_by_transition(&outcomes);
        }
        all_ok &= s.successes == s.switches && violations == 0;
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
