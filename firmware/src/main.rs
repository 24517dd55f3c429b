//! A Cortex-M4F image (mps2-an386 under QEMU) that runs dttm-core with the paper
//! device's build-time tables, checks it against the host solver, and measures it.
//!
//! It prints `metric NAME VALUE UNIT` and `check NAME ok|FAIL` lines over semihosting and
//! exits with status 1 if any check fails. Instruction counts come from SysTick under
//! `-icount shift=0` (one instruction per nanosecond of virtual time), calibrated on a
//! loop of known length, with the cost of the measuring loop itself subtracted.
//!
//! The panic handler calls a symbol that exists nowhere: if any panic path survives in
//! dttm-core or in this image, the image does not link.
//!
//! With the `defmt` feature (`FEATURES=defmt firmware/run.sh`) the image is built in its
//! defmt mode instead: it logs every controller event of the switching sequence with
//! `defmt::info!`, prints its `metric`/`target`/`check` lines with `defmt::println!`
//! (everything leaves as defmt frames over semihosting, which run.sh decodes with
//! defmt-print), and has an ordinary panic handler (defmt and defmt-semihosting keep
//! panic paths of their own): the link-time panic-freedom check is the default mode's.
#![no_std]
#![no_main]

mod host;
mod plant;
mod report;
mod ticks;

use core::cell::Cell;
use core::hint::black_box;
use cortex_m_rt::entry;
use dttm_core::controller::{
    ActuatorLimits, Controller, ControllerConfig, Fault, Inputs, Mode, Outputs, Reading,
};
use dttm_core::devices::PAPER_2009;
use dttm_core::hardware::ForceActuator;
use dttm_core::memory::{CellBank, Journal, TritMemory, WriteRequest};
use dttm_core::table::{DeviceTable, State};
use host::{check, metric, metric_u, Line};
use plant::{Actuator, Delay, Sensor, Shuttle, World};

mod reference {
    include!(concat!(env!("OUT_DIR"), "/reference.rs"));
}

// The defmt mode's global logger, and the critical section its lock takes.
#[cfg(feature = "defmt")]
use {cortex_m as _, defmt_semihosting as _};

/// The defmt mode's panic handler: logs where (once: a panic inside the logger ends the
/// run without logging again) and ends the emulation with a failure.
#[cfg(feature = "defmt")]
#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    use core::sync::atomic::{AtomicBool, Ordering};
    static PANICKED: AtomicBool = AtomicBool::new(false);
    if !PANICKED.swap(true, Ordering::Relaxed) {
        match info.location() {
            Some(l) => defmt::error!("panicked at {=str}:{=u32}", l.file(), l.line()),
            None => defmt::error!("panicked"),
        }
    }
    host::exit(false)
}

#[cfg(not(feature = "defmt"))]
#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    extern "C" {
        /// Deliberately undefined: a reachable panic is a link error.
        fn dttm_firmware_panic_path_is_reachable() -> !;
    }
    // SAFETY: never linked; the call only exists if a panic path survives optimisation.
    unsafe { dttm_firmware_panic_path_is_reachable() }
}

/// Positions spread over the table's range, in a scrambled order.
static XS: [f32; 256] = {
    let mut xs = [0.0f32; 256];
    let mut i = 0;
    while i < 256 {
        xs[i] = -31.0 + 62.0 * ((i * 97) % 256) as f32 / 256.0;
        i += 1;
    }
    xs
};

const REPEAT: u32 = 4096;

/// Instructions per call of `op`, less the cost of the same loop calling `baseline`.
/// Both are called through `black_box`ed function pointers, so neither is inlined into
/// the loop nor has its table loads hoisted out of it: the difference is what one call
/// of the operation costs inside a function of the firmware, loads of the table included.
fn per_op(
    ipt: f32,
    op: fn(&DeviceTable, f32) -> f32,
    baseline: fn(&DeviceTable, f32) -> f32,
) -> f32 {
    let run = |f: fn(&DeviceTable, f32) -> f32| {
        let f = black_box(f);
        let dev = black_box(&PAPER_2009);
        let t0 = host::ticks();
        let mut acc = 0.0f32;
        for i in 0..REPEAT {
            acc += f(dev, XS[(i & 255) as usize]);
        }
        let t1 = host::ticks();
        black_box(acc);
        host::elapsed(t0, t1) as f32 * ipt
    };
    let with = run(op);
    let without = run(baseline);
    (with - without) / REPEAT as f32
}

fn baseline(dev: &DeviceTable, x: f32) -> f32 {
    x + dev.peak_force_un
}

fn force_lookup(dev: &DeviceTable, x: f32) -> f32 {
    dev.force.force_un(x).unwrap_or(0.0)
}

fn classification(dev: &DeviceTable, x: f32) -> f32 {
    match dev.classify(x) {
        Ok(s) => s as u8 as f32,
        Err(_) => -1.0,
    }
}

#[entry]
fn main() -> ! {
    host::paint_stack();
    host::timer_start();
    let ipt = host::instructions_per_tick();
    metric("instructions_per_systick_tick", ipt, "instr");
    let mut ok = ipt > 0.0;

    // Table against the host solver's values embedded at build time.
    let dev = black_box(&PAPER_2009);
    let limit = 1e-3 * reference::PEAK_FORCE_UN;
    let mut worst = 0.0f32;
    let mut all_answered = true;
    for &(x, f_solver) in reference::REFERENCE.iter() {
        match dev.force.force_un(x) {
            Ok(f) => {
                let e = (f - f_solver).abs();
                if e > worst {
                    worst = e;
                }
            }
            Err(_) => all_answered = false,
        }
    }
    metric_u(
        "table_reference_points",
        reference::REFERENCE.len() as u32,
        "points",
    );
    metric("table_worst_error", worst, "uN");
    metric(
        "table_worst_error_of_peak",
        100.0 * worst / reference::PEAK_FORCE_UN,
        "%",
    );
    ok &= check("table_matches_host_solver", all_answered && worst <= limit);
    ok &= check("table_rejects_nan", dev.force.force_un(f32::NAN).is_err());
    ok &= check("classify_rejects_nan", dev.classify(f32::NAN).is_err());
    ok &= check(
        "classify_states",
        dev.classify(dev.equilibria.up_um) == Ok(State::Up)
            && dev.classify(dev.equilibria.down_um) == Ok(State::Down)
            && dev.classify(0.0) == Ok(State::Center),
    );

    // Costs.
    let lookup = per_op(ipt, force_lookup, baseline);
    metric("instructions_per_force_lookup", lookup, "instr");
    host::target("instructions_per_force_lookup", lookup, 24.0, "instr");
    let classify = per_op(ipt, classification, baseline);
    metric("instructions_per_classification", classify, "instr");
    host::target("instructions_per_classification", classify, 16.0, "instr");

    ok &= switching(ipt);
    ok &= memory();
    ok &= math_backend(ipt);

    metric_u("table_bytes", dev.force.size_bytes() as u32, "bytes");
    // What a firmware keeps in static RAM to control one device.
    let ctrl_ram = core::mem::size_of::<Controller>() as u32;
    metric_u("controller_state_ram", ctrl_ram, "bytes");
    host::target("controller_state_ram", ctrl_ram as f32, 1024.0, "bytes");
    metric_u("static_ram_image", host::static_ram_bytes(), "bytes");
    let stack = host::stack_peak_bytes();
    metric_u("stack_peak", stack, "bytes");
    ok &= check("stack_under_8KiB", stack < 8192);
    ok &= check("all", ok);
    host::exit(ok)
}

/// The actuator of the image's plant: 45 uN each way, 0.2 uN steps.
const LIMITS: ActuatorLimits = ActuatorLimits {
    max_up_un: 45.0,
    max_down_un: 45.0,
    resolution_un: 0.2,
};

fn closed_loop_controller(start: State) -> Option<Controller> {
    let cfg = ControllerConfig::default_for(&PAPER_2009, LIMITS, Mode::ClosedLoop);
    Controller::new(&PAPER_2009, cfg, start).ok()
}

/// The phase a step starts in: 0 locating, 1 driving, 2 settling, 3 otherwise.
fn phase_index(ctrl: &Controller) -> usize {
    use dttm_core::controller::{ControllerState, Phase};
    match ctrl.state() {
        ControllerState::Switching { phase, .. } => match phase {
            Phase::Locating => 0,
            Phase::Driving => 1,
            Phase::Settling => 2,
        },
        _ => 3,
    }
}

/// Timed replays of each candidate for the worst interrupt step (and service call).
const REPLAYS: u32 = 16;

/// Ticks of `op` on a copy of `snapshot`, averaged over [`REPLAYS`] replays, each timed
/// from another phase of SysTick's tick.
fn replay(snapshot: &Controller, op: impl Fn(&mut Controller)) -> f32 {
    let mut sum = 0u32;
    for k in 0..REPLAYS {
        let mut c = snapshot.clone();
        for _ in 0..(k * 7) {
            black_box(k);
        }
        let a = host::ticks();
        op(&mut c);
        let b = host::ticks();
        sum += host::elapsed(a, b);
    }
    sum as f32 / REPLAYS as f32
}

/// The interrupt step's and the service's counts over a run, in SysTick ticks.
#[derive(Default)]
struct Costs {
    steps: u32,
    step_ticks: u64,
    worst_ticks: u32,
    worst_replayed: f32,
    worst_phase: usize,
    phase_steps: [u32; 4],
    phase_ticks: [u64; 4],
    services: u32,
    service_ticks: u64,
    worst_service_ticks: u32,
    worst_service: f32,
}

impl Costs {
    /// The interrupt step, as a timer interrupt runs it, timed.
    fn isr_step(&mut self, ctrl: &mut Controller, now: u64, inputs: Inputs) -> Outputs {
        let phase = phase_index(ctrl);
        let snapshot = ctrl.clone();
        let a = host::ticks();
        let out = ctrl.isr_step(now, inputs);
        let b = host::ticks();
        let t = host::elapsed(a, b);
        self.step_ticks += u64::from(t);
        self.steps += 1;
        if let (Some(n), Some(sum)) = (
            self.phase_steps.get_mut(phase),
            self.phase_ticks.get_mut(phase),
        ) {
            *n += 1;
            *sum += u64::from(t);
        }
        if t + 1 >= self.worst_ticks {
            // A candidate for the worst step: SysTick counts whole ticks of many
            // instructions, so the step is replayed on copies of the controller from
            // just before it, each timed from another phase of the tick, and the times
            // averaged.
            self.worst_ticks = self.worst_ticks.max(t);
            let replayed = replay(&snapshot, |c| {
                black_box(c.isr_step(now, inputs));
            });
            if replayed > self.worst_replayed {
                self.worst_replayed = replayed;
                self.worst_phase = phase;
            }
        }
        out
    }

    /// The main loop's share, when the interrupt step left any, timed.
    fn service(&mut self, ctrl: &mut Controller, now: u64) -> Option<Result<State, Fault>> {
        if !ctrl.needs_service() {
            return None;
        }
        let snapshot = ctrl.clone();
        let a = host::ticks();
        let served = ctrl.service(now);
        let b = host::ticks();
        let t = host::elapsed(a, b);
        self.services += 1;
        self.service_ticks += u64::from(t);
        if t + 1 >= self.worst_service_ticks {
            self.worst_service_ticks = self.worst_service_ticks.max(t);
            let replayed = replay(&snapshot, |c| {
                black_box(c.service(now));
            });
            if replayed > self.worst_service {
                self.worst_service = replayed;
            }
        }
        served
    }

    /// Prints the counts as instructions (`pair`: the timer's own ticks per count).
    fn report(&self, pair: f32, ipt: f32) {
        let per_step = if self.steps > 0 {
            (self.step_ticks as f32 / self.steps as f32 - pair) * ipt
        } else {
            0.0
        };
        // A firmware engineer budgets the worst interrupt step (it runs in the control
        // interrupt, every period); the service runs in the main loop, a few times a
        // switch.
        let worst_step = (self.worst_replayed - pair) * ipt;
        metric_u("controller_isr_steps", self.steps, "steps");
        metric("instructions_per_isr_step", per_step, "instr");
        host::target("instructions_per_isr_step", per_step, 100.0, "instr");
        metric("instructions_per_isr_step_worst", worst_step, "instr");
        host::target(
            "instructions_per_isr_step_worst",
            worst_step,
            150.0,
            "instr",
        );
        for (i, name) in [
            "instructions_per_isr_step_locating",
            "instructions_per_isr_step_driving",
            "instructions_per_isr_step_settling",
            "instructions_per_isr_step_other",
        ]
        .iter()
        .enumerate()
        {
            let n = self.phase_steps.get(i).copied().unwrap_or(0);
            let sum = self.phase_ticks.get(i).copied().unwrap_or(0);
            if n > 0 {
                metric(name, (sum as f32 / n as f32 - pair) * ipt, "instr");
            }
        }
        // 0 locating, 1 driving, 2 settling, 3 idle or faulted: the phase before the step.
        metric_u("isr_step_worst_phase", self.worst_phase as u32, "phase");
        let per_service = if self.services > 0 {
            (self.service_ticks as f32 / self.services as f32 - pair) * ipt
        } else {
            0.0
        };
        metric_u("controller_service_calls", self.services, "calls");
        metric("instructions_per_service_call", per_service, "instr");
        metric(
            "instructions_per_service_call_worst",
            (self.worst_service - pair) * ipt,
            "instr",
        );
    }
}

/// Closed-loop switching through center, up, down, center, up on the in-image plant,
/// every switch verified: each sample the interrupt step, and the service when it left
/// work (as a timer interrupt and a main loop run them), each measured.
fn switching(ipt: f32) -> bool {
    let Some(mut ctrl) = closed_loop_controller(State::Center) else {
        return check("controller_configures", false);
    };
    let shuttles = [Shuttle::at(&PAPER_2009, State::Center)];
    let world = World {
        shuttles: &shuttles,
        now_us: Cell::new(0),
    };
    let mut act = Actuator(&shuttles[0]);
    let period = ctrl.config().period_us;
    let pair = host::pair_ticks();
    let mut costs = Costs::default();
    let mut all = true;
    let mut max_force = 0.0f32;
    for target in [State::Up, State::Down, State::Center, State::Up] {
        if ctrl.command(target, world.now_us.get()).is_err() {
            all = false;
            break;
        }
        let mut verified = false;
        let deadline = world.now_us.get() + 20_000;
        while world.now_us.get() < deadline {
            let now = world.now_us.get();
            let inputs = Inputs {
                position: Some(Reading {
                    x_um: shuttles[0].x_um(),
                    at_us: now,
                }),
            };
            let out = costs.isr_step(&mut ctrl, now, inputs);
            let done = out.done.or(costs.service(&mut ctrl, now));
            let f = out.force_un;
            if f.abs() > max_force {
                max_force = f.abs();
            }
            let _ = act.set_force_un(f);
            log_events(&mut ctrl);
            if let Some(done) = done {
                verified =
                    done == Ok(target) && PAPER_2009.classify(shuttles[0].x_um()) == Ok(target);
                break;
            }
            world.pass(period);
        }
        let name = match target {
            State::Up => "switch_to_up_verified",
            State::Down => "switch_to_down_verified",
            State::Center => "switch_to_center_verified",
        };
        all &= check(name, verified);
    }
    log_events(&mut ctrl);
    #[cfg(feature = "defmt")]
    if ctrl.events_dropped() > 0 {
        defmt::warn!("{=u32} controller events dropped", ctrl.events_dropped());
    }
    costs.report(pair, ipt);
    metric(
        "switching_virtual_time",
        world.now_us.get() as f32 / 1000.0,
        "ms",
    );
    metric("switching_peak_force", max_force, "uN");
    all &= check(
        "forces_within_limits",
        max_force <= LIMITS.max_up_un && max_force <= LIMITS.max_down_un,
    );
    all
}

/// The defmt mode: logs (and so takes out of the controller's queue) every event the
/// controller has recorded. Nothing in the default mode, where the events stay queued.
#[inline(always)]
fn log_events(ctrl: &mut Controller) {
    #[cfg(feature = "defmt")]
    while let Some(e) = ctrl.pop_event() {
        defmt::info!("{}", e);
    }
    #[cfg(not(feature = "defmt"))]
    let _ = ctrl;
}

/// A non-volatile journal kept in RAM (it survives the simulated power loss below
/// because the memory is rebuilt over the same journal).
struct RamJournal<'a>(&'a Cell<Option<WriteRequest>>);

impl Journal for RamJournal<'_> {
    type Error = ();
    fn record(&mut self, entry: Option<WriteRequest>) -> Result<(), ()> {
        self.0.set(entry);
        Ok(())
    }
    fn load(&self) -> Result<Option<WriteRequest>, ()> {
        Ok(self.0.get())
    }
}

const CELLS: usize = 6;

struct Bank<'a> {
    acts: [Actuator<'a>; CELLS],
    sensors: [Sensor<'a>; CELLS],
}

impl<'a> CellBank for Bank<'a> {
    type Actuator = Actuator<'a>;
    type Sensor = Sensor<'a>;
    fn cell(&mut self, index: usize) -> Option<(&mut Actuator<'a>, &mut Sensor<'a>)> {
        match (self.acts.get_mut(index), self.sensors.get_mut(index)) {
            (Some(a), Some(s)) => Some((a, s)),
            _ => None,
        }
    }
}

/// A six-trit word written, verified and read back; a write cut by power loss reported
/// at the next start.
fn memory() -> bool {
    let s = || Shuttle::at(&PAPER_2009, State::Center);
    let shuttles = [s(), s(), s(), s(), s(), s()];
    let world = World {
        shuttles: &shuttles,
        now_us: Cell::new(0),
    };
    let [s0, s1, s2, s3, s4, s5] = &shuttles;
    let mut bank = Bank {
        acts: [
            Actuator(s0),
            Actuator(s1),
            Actuator(s2),
            Actuator(s3),
            Actuator(s4),
            Actuator(s5),
        ],
        sensors: [
            Sensor(s0),
            Sensor(s1),
            Sensor(s2),
            Sensor(s3),
            Sensor(s4),
            Sensor(s5),
        ],
    };
    let nv = Cell::new(None);
    let Some(ctrl) = closed_loop_controller(State::Center) else {
        return check("memory_controller_configures", false);
    };
    let Ok((mut mem, interrupted)) = TritMemory::<CELLS, _>::start(ctrl, RamJournal(&nv)) else {
        return check("memory_starts", false);
    };
    let mut ok = check("memory_starts_clean", interrupted.is_none());
    let word = [
        State::Up,
        State::Down,
        State::Center,
        State::Up,
        State::Down,
        State::Up,
    ];
    let mut delay = Delay(&world);
    let mut clock = || world.now_us.get();
    let written = mem
        .write_word(&mut bank, &word, &mut delay, &mut clock)
        .is_ok();
    ok &= check("memory_word_written", written);
    let read = mem.read_word(&mut bank);
    ok &= check("memory_word_read_back", read == Ok(word));
    metric(
        "memory_word_virtual_time",
        world.now_us.get() as f32 / 1000.0,
        "ms",
    );

    // Power lost in the middle of a write: the journal holds the open entry, the
    // shuttles keep their positions; the next start reports the write as interrupted.
    nv.set(Some(WriteRequest {
        cell: 2,
        target: State::Down,
    }));
    let Some(ctrl) = closed_loop_controller(State::Center) else {
        return check("memory_restart", false);
    };
    let restarted = TritMemory::<CELLS, _>::start(ctrl, RamJournal(&nv));
    let reported = matches!(
        restarted,
        Ok((_, Some(w))) if w.cell == 2 && w.target == State::Down
    );
    ok &= check("memory_reports_interrupted_write", reported);
    if let Ok((mut mem, _)) = restarted {
        ok &= check(
            "memory_word_survives_restart",
            mem.read_word(&mut bank) == Ok(word),
        );
    }
    ok
}

/// Instructions per call of `op` over the reference inputs, less the same loop calling
/// `baseline` (as in `per_op`).
fn per_input(ipt: f32, xs: &[(f32, f32)], op: fn(f32) -> f32, baseline: fn(f32) -> f32) -> f32 {
    let run = |f: fn(f32) -> f32| {
        let f = black_box(f);
        let t0 = host::ticks();
        let mut acc = 0.0f32;
        for _ in 0..16 {
            for &(x, _) in xs.iter() {
                acc += f(black_box(x));
            }
        }
        let t1 = host::ticks();
        black_box(acc);
        host::elapsed(t0, t1) as f32 * ipt
    };
    let with = run(op);
    let without = run(baseline);
    (with - without) / (16 * xs.len()) as f32
}

fn backend_sqrt(x: f32) -> f32 {
    dttm_core::math::sqrtf(x)
}

fn sqrt_baseline(x: f32) -> f32 {
    x + 1.0
}

/// dttm-core's math backend: which one, its square root's cost per call and its largest
/// relative error against correctly rounded roots computed at build time; its special
/// values (NaN for negatives and NaN, 0 for 0, infinity for infinity).
fn math_backend(ipt: f32) -> bool {
    let backend = dttm_core::math::BACKEND;
    let xs = &reference::SQRT_REFERENCE;
    let mut worst = 0.0f32;
    for &(x, r) in xs.iter() {
        let e = ((backend_sqrt(black_box(x)) - r) / r).abs();
        if !(e <= worst) {
            worst = e;
        }
    }
    // The backend's name is part of the metrics' names: `sqrt_libm_...`, `sqrt_micromath_...`.
    let named = |what: &str, v: f32, unit: &str| {
        Line::new()
            .s("metric sqrt_")
            .s(backend)
            .s("_")
            .s(what)
            .s(" ")
            .f(v)
            .s(" ")
            .s(unit)
            .emit();
    };
    metric_u("sqrt_reference_points", xs.len() as u32, "points");
    named("max_relative_error", 100.0 * worst, "%");
    let cost = per_input(ipt, xs, backend_sqrt, sqrt_baseline);
    named("instructions_per_call", cost, "instr");
    let sq = |x: f32| backend_sqrt(black_box(x));
    let specials = sq(-1.0).is_nan()
        && sq(f32::NAN).is_nan()
        && sq(0.0) == 0.0
        && sq(f32::INFINITY) == f32::INFINITY;
    // Correctly rounded for libm; within 7 % for micromath (its documented ~5 % deviation
    // on average, about 6 % at worst).
    let bound = if backend == "libm" { 0.0 } else { 0.07 };
    check("sqrt_special_values", specials) & check("sqrt_within_backend_bound", worst <= bound)
}
