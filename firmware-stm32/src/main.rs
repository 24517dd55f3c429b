//! dttm-core on an STM32F405RG, as a firmware engineer writes it: RTIC 2 over
//! stm32f4xx-hal.
//!
//! - **TIM2 update interrupt** (priority 2), at the controller's period (2 us for the
//!   paper's device): reads the position ADC1 converted, runs the controller's
//!   interrupt step ([`control_step`]: `isr_step`, the one place the interrupt calls
//!   the controller) and sets the comb drives' duty through dttm-core's `CombDrivePair`
//!   on TIM3's PWM channels.
//! - **ADC1** converts PA0 on every TIM2 update (TIM2's TRGO is its external trigger):
//!   the interrupt reads the conversion the previous update started, stamped with that
//!   update's time, and scales it to um (`io::SENSOR_UM_PER_COUNT`, `io::SENSOR_OFFSET_UM`).
//! - **idle** (the main loop, priority 0) runs the controller's service
//!   ([`serve_controller`]: `service` when the interrupt step left work, then the
//!   events) and serves a `TritMemory` of one cell: it takes write requests from a
//!   `WriteQueue`, journals each, commands the controller, verifies the cell by reading
//!   it back and closes the journal.
//!
//! With the `qemu-plant` feature the image runs on QEMU's netduinoplus2: an in-image
//! plant (`plant.rs`) stands in for the device and its sensor (QEMU's STM32F405 has no
//! analog front end), the timer's period is stretched in emulated time to leave the
//! plant room (each interrupt is still one 2 us control period of the device's time),
//! and the image measures its interrupt and prints `metric`/`check` lines over
//! semihosting (docs/firmware-stm32.md).
#![no_std]
#![no_main]

mod comb;
mod cycles;
mod io;
// SysTick's counting is firmware/'s, included by path.
#[path = "../../firmware/src/ticks.rs"]
mod ticks;
// The report's lines are firmware/'s, included by path (no crate dependency).
#[cfg(feature = "qemu-plant")]
#[path = "../../firmware/src/report.rs"]
mod lines;
#[cfg(feature = "qemu-plant")]
mod plant;
#[cfg(feature = "qemu-plant")]
mod report;

use core::sync::atomic::{AtomicU32, Ordering};
use dttm_core::controller::{Controller, Event, Fault, Inputs, Outputs, Reading};
use dttm_core::hardware::{ForceActuator, PositionSensor};
use dttm_core::memory::{CellBank, Journal, TritMemory, WriteRequest};
use dttm_core::table::State;

/// The controller's work of one control period: the only call of dttm-core's controller
/// in the interrupt, its interrupt step (the reading checked, the ramp, the release
/// point, the brake, the dwell: bounded, no loop, no planning, no log but a sensor
/// fault's). What it leaves (a first reading to locate, a rest to judge, the notes for
/// the log) waits for [`serve_controller`] in the main loop, the drives released.
#[inline(always)]
fn control_step(ctrl: &mut Controller, now_us: u64, position: Option<Reading>) -> Outputs {
    ctrl.isr_step(now_us, Inputs { position })
}

/// The controller's work of the main loop, called each time the main loop wakes during
/// a switch: the service (when the interrupt step left work: locating, judging,
/// learning, planning the next leg, logging), then the events, drained into `seen`. The
/// outcome of the switch if the service ended it.
fn serve_controller(
    ctrl: &mut Controller,
    now_us: u64,
    seen: &mut SwitchEvents,
) -> Option<Result<State, Fault>> {
    let done = if ctrl.needs_service() {
        ctrl.service(now_us)
    } else {
        None
    };
    while let Some(e) = ctrl.pop_event() {
        #[cfg(feature = "qemu-plant")]
        {
            use core::fmt::Write as _;
            let mut l = report::Line::new();
            let _ = write!(l, "event {:?}", e);
            l.emit();
        }
        seen.note(&e);
    }
    done
}

/// One memory cell.
pub const CELLS: usize = 1;

/// The memory's journal: one word that a product keeps in the STM32F405's backup SRAM
/// (BKPSRAM at 0x4002_4000, kept by VBAT; QEMU does not emulate it). Here a RAM word:
/// it survives the image's simulated power loss, in which the memory is rebuilt over it.
static NV_ENTRY: AtomicU32 = AtomicU32::new(0);

/// The journal's view of [`NV_ENTRY`]: 0 when no write is open, else bit 31 set, the
/// cell in bits 8..24 and the trit (0 down, 1 center, 2 up) in bits 0..8.
pub struct NvJournal;

impl NvJournal {
    /// Records `entry`; durable when it returns (one word store).
    pub fn put(entry: Option<WriteRequest>) {
        let word = match entry {
            None => 0,
            Some(w) => {
                let t = match w.target {
                    State::Down => 0,
                    State::Center => 1,
                    State::Up => 2,
                };
                (1 << 31) | (u32::from(w.cell) << 8) | t
            }
        };
        NV_ENTRY.store(word, Ordering::SeqCst);
    }

    fn get() -> Option<WriteRequest> {
        let word = NV_ENTRY.load(Ordering::SeqCst);
        if word & (1 << 31) == 0 {
            return None;
        }
        let target = match word & 0xFF {
            0 => State::Down,
            1 => State::Center,
            _ => State::Up,
        };
        Some(WriteRequest {
            cell: ((word >> 8) & 0xFFFF) as u16,
            target,
        })
    }
}

impl Journal for NvJournal {
    type Error = core::convert::Infallible;
    fn record(&mut self, entry: Option<WriteRequest>) -> Result<(), Self::Error> {
        NvJournal::put(entry);
        Ok(())
    }
    fn load(&self) -> Result<Option<WriteRequest>, Self::Error> {
        Ok(NvJournal::get())
    }
}

/// The latest position the interrupt read, as the memory's sensor of the cell.
pub struct LatestSample(Option<Reading>);

impl PositionSensor for LatestSample {
    type Error = ();
    fn read_um(&mut self) -> Result<f32, ()> {
        self.0.map(|r| r.x_um).ok_or(())
    }
}

/// The memory's actuator: none in the main loop (the drives belong to the interrupt;
/// the memory's reads, the only calls made here, never drive).
pub struct DrivesInInterrupt;

impl ForceActuator for DrivesInInterrupt {
    type Error = ();
    fn set_force_un(&mut self, _: f32) -> Result<(), ()> {
        Err(())
    }
}

/// The memory's cell bank as the main loop sees it.
pub struct MainLoopBank(DrivesInInterrupt, LatestSample);

impl CellBank for MainLoopBank {
    type Actuator = DrivesInInterrupt;
    type Sensor = LatestSample;
    fn cell(&mut self, index: usize) -> Option<(&mut DrivesInInterrupt, &mut LatestSample)> {
        (index < CELLS).then_some((&mut self.0, &mut self.1))
    }
}

/// What the interrupt and the main loop share (one RTIC resource).
pub struct Ctl {
    /// The memory, and in it the controller.
    pub mem: TritMemory<CELLS, NvJournal>,
    /// The controller's clock, us: one control period per interrupt.
    pub now_us: u64,
    /// The reading of the latest interrupt.
    pub sample: Option<Reading>,
    /// How the last switch ended, set by the interrupt.
    pub done: Option<Result<State, Fault>>,
    /// The interrupt's measurements.
    pub stats: Stats,
}

/// The interrupt's own costs in SysTick ticks (cycles on the chip).
pub struct Stats {
    pub interrupts: u32,
    /// From the handler's first instruction to the duty written (flag, ADC, step, PWM).
    pub body_sum: u64,
    pub body_worst: u32,
    /// The controller's interrupt step (`isr_step`) alone.
    pub step_sum: u64,
    pub step_worst: u32,
    /// Between the entries of consecutive interrupts (the timer's period).
    pub gap_sum: u64,
    pub gaps: u32,
    pub last_entry: Option<u32>,
    pub drive_errors: u32,
    pub peak_force_un: f32,
    /// The bodies' distribution: bin i counts bodies of 4 i ..= 4 i + 3 ticks (the last
    /// bin, all longer ones).
    pub body_bins: [u32; BINS],
}

impl Default for Stats {
    fn default() -> Stats {
        Stats {
            interrupts: 0,
            body_sum: 0,
            body_worst: 0,
            step_sum: 0,
            step_worst: 0,
            gap_sum: 0,
            gaps: 0,
            last_entry: None,
            drive_errors: 0,
            peak_force_un: 0.0,
            body_bins: [0; BINS],
        }
    }
}

/// Bins of the interrupt bodies' distribution.
pub const BINS: usize = 64;

/// The events of one switch, in the order a verified closed-loop switch logs them.
#[derive(Default)]
pub struct SwitchEvents {
    started: bool,
    passed: bool,
    /// Some leg of the switch was released at its point of no return.
    released: bool,
    verified: Option<State>,
    events: u32,
}

impl SwitchEvents {
    fn note(&mut self, e: &Event) {
        self.events = self.events.saturating_add(1);
        match e {
            Event::SwitchStarted { .. } => self.started = true,
            Event::PointOfNoReturn { .. } => {
                self.passed |= self.started;
                self.released |= self.started;
            }
            Event::Verified { state, .. } => {
                if self.started && self.passed {
                    self.verified = Some(*state);
                }
                self.started = false;
                self.passed = false;
            }
            _ => {}
        }
    }
}

/// How one write went.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum WriteOutcome {
    /// Switched (a leg started and released at its point of no return), the controller
    /// verified the target, and the cell reads it back.
    Verified,
    /// As `Verified`, but the switch ended on a `Settled` rest in the target (its leg to
    /// center overshot into the final target), not on a `Verified` event.
    Settled,
    Refused,
    Failed,
    TimedOut,
    ReadBackWrong,
}

/// How long a write may take, us of the controller's clock.
const WRITE_TIMEOUT_US: u64 = 20_000;

/// Writes `req` with the step in the interrupt: journal, command, wait for the end of
/// the switch while draining the events, read the cell back, close the journal. (This is
/// `TritMemory::write_cell`'s sequence; that function steps the controller itself through
/// the blocking `switch_to`, whereas here the timer interrupt steps it.)
fn write_trit(ctl: &mut impl rtic::Mutex<T = Ctl>, req: WriteRequest) -> WriteOutcome {
    NvJournal::put(Some(req));
    let start = ctl.lock(|c| {
        c.done = None;
        let now = c.now_us;
        c.mem.controller().command(req.target, now).map(|_| now)
    });
    let Ok(start) = start else {
        return WriteOutcome::Refused;
    };
    let mut seen = SwitchEvents::default();
    let done = loop {
        let (done, now) = ctl.lock(|c| {
            let now = c.now_us;
            if let Some(d) = serve_controller(c.mem.controller(), now, &mut seen) {
                c.done = Some(d);
            }
            (c.done.take(), now)
        });
        if let Some(d) = done {
            break d;
        }
        if now > start + WRITE_TIMEOUT_US {
            return WriteOutcome::TimedOut;
        }
        cortex_m::asm::wfi();
    };
    ctl.lock(|c| serve_controller(c.mem.controller(), c.now_us, &mut seen));
    // A switch is done when the controller says it reached the target and the cell reads
    // it back. Its last leg's rest usually logs `Verified`; a leg to center that
    // overshoots into the final target ends the switch on a `Settled` rest instead.
    if done != Ok(req.target) || !seen.released {
        return WriteOutcome::Failed;
    }
    let read = ctl.lock(|c| {
        let mut bank = MainLoopBank(DrivesInInterrupt, LatestSample(c.sample));
        c.mem.read_cell(&mut bank, req.cell)
    });
    if read != Ok(req.target) {
        return WriteOutcome::ReadBackWrong;
    }
    NvJournal::put(None);
    // The write the memory reported as cut short at its start is done now.
    ctl.lock(|c| {
        if c.mem.interrupted().map(|w| w.cell) == Some(req.cell) {
            let _ = c.mem.forget_interrupted();
        }
    });
    if seen.verified == Some(req.target) {
        WriteOutcome::Verified
    } else {
        WriteOutcome::Settled
    }
}

/// Learns where the shuttle rests from the interrupt's latest reading, once the drives
/// have been idle `settle_us`, and tells the controller (at power-up, its state is not
/// known). Whether a rest was found.
fn learn_rest(ctl: &mut impl rtic::Mutex<T = Ctl>, settle_us: u64) -> bool {
    wait_us(ctl, settle_us);
    ctl.lock(|c| {
        let table = c.mem.controller().table();
        match c.sample.and_then(|r| table.classify(r.x_um).ok()) {
            Some(rest) => {
                c.mem.controller().reset(rest);
                true
            }
            None => false,
        }
    })
}

/// Waits (sleeping between interrupts) until the controller's clock has advanced `us`.
fn wait_us(ctl: &mut impl rtic::Mutex<T = Ctl>, us: u64) {
    let end = ctl.lock(|c| c.now_us) + us;
    while ctl.lock(|c| c.now_us) < end {
        cortex_m::asm::wfi();
    }
}

/// The word the image writes at start, one trit after another into its cell: through
/// center to up, down, center and up again (a product's command interface, a UART or
/// SPI interrupt, would own the queue's producer instead).
const DEMO: [State; 4] = [State::Up, State::Down, State::Center, State::Up];

#[cfg(not(feature = "qemu-plant"))]
#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    release_drives();
    loop {
        cortex_m::asm::wfi();
    }
}

#[cfg(feature = "qemu-plant")]
#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    release_drives();
    report::note("firmware-stm32: panicked");
    report::exit(false)
}

/// Both comb drives to 0 (a fault path: the channels' owner is gone).
fn release_drives() {
    // SAFETY: two register writes that set both duties to 0, whoever owns TIM3.
    unsafe {
        let tim = &*stm32f4xx_hal::pac::TIM3::ptr();
        tim.ccr1().write(|w| w.bits(0));
        tim.ccr2().write(|w| w.bits(0));
    }
}

/// Stops where nothing can go on (a configuration dttm-core refused).
fn halt(_why: &str) -> ! {
    release_drives();
    #[cfg(feature = "qemu-plant")]
    {
        report::note(_why);
        report::exit(false)
    }
    #[cfg(not(feature = "qemu-plant"))]
    loop {
        cortex_m::asm::wfi();
    }
}

#[rtic::app(device = stm32f4xx_hal::pac, peripherals = true)]
mod app {
    use super::*;
    use dttm_core::controller::{ControllerConfig, Mode};
    use dttm_core::devices::PAPER_2009;
    use dttm_core::memory::WriteQueue;
    use stm32f4xx_hal::pac;
    use stm32f4xx_hal::prelude::*;
    use stm32f4xx_hal::rcc::Config;
    use stm32f4xx_hal::timer::{CounterHz, Event as TimerEvent, Flag, PwmHzManager, Timer};

    #[shared]
    struct Shared {
        ctl: Ctl,
    }

    #[local]
    struct Local {
        tick: CounterHz<pac::TIM2>,
        drives: io::Drives,
        sampler: io::Sampler,
        period_us: u32,
        _pwm: PwmHzManager<pac::TIM3>,
    }

    #[init]
    fn init(cx: init::Context) -> (Shared, Local) {
        let dp = cx.device;
        let mut core = cx.core;
        // The chip: 168 MHz from the HSI through the PLL; the HAL sets 5 flash wait
        // states with prefetch and the instruction and data caches (the ART
        // accelerator); APB1 at 42 MHz (timers 84 MHz), APB2 at 84 MHz.
        #[cfg(not(feature = "qemu-plant"))]
        let mut rcc = dp.RCC.freeze(Config::hsi().sysclk(168.MHz()));
        // QEMU models no RCC (its registers read 0), so the PLL would never report
        // ready: the HSI's 16 MHz, which needs no wait.
        #[cfg(feature = "qemu-plant")]
        let mut rcc = dp.RCC.freeze(Config::hsi());
        cycles::start(&mut core.SYST);

        let gpioa = dp.GPIOA.split(&mut rcc);
        let pwm_hz = rcc.clocks.timclk1().raw() / comb::PWM_STEPS;
        let (pwm, (ch1, ch2, ..)) = dp.TIM3.pwm_hz(pwm_hz.Hz(), &mut rcc);
        let mut up = ch1.with(gpioa.pa6);
        let mut down = ch2.with(gpioa.pa7);
        up.enable();
        down.enable();
        let drives = match io::Drives::new(up, down, comb::COMB_K_UN_PER_V2, comb::VMAX_V) {
            Ok(d) => d,
            Err(_) => halt("firmware-stm32: the comb drives refused their configuration"),
        };

        let cfg = ControllerConfig::default_for(&PAPER_2009, drives.limits(), Mode::ClosedLoop);
        let period_us = cfg.period_us;
        let ctrl = match Controller::new(&PAPER_2009, cfg, State::Center) {
            Ok(c) => c,
            Err(_) => halt("firmware-stm32: the controller refused its configuration"),
        };
        // An interrupted write is in `mem.interrupted()`; the main loop rewrites it.
        let (mem, _) = match TritMemory::start(ctrl, NvJournal) {
            Ok(m) => m,
            Err(_) => halt("firmware-stm32: the journal cannot be read"),
        };

        #[cfg(not(feature = "qemu-plant"))]
        let sampler = {
            use stm32f4xx_hal::adc::config::{
                AdcConfig, Clock, ExternalTrigger, Resolution, SampleTime, Sequence, TriggerMode,
            };
            use stm32f4xx_hal::adc::Adc;
            let pa0 = gpioa.pa0.into_analog();
            let config = AdcConfig::default()
                .clock(Clock::Pclk2_div_4) // 21 MHz: 15 ADC cycles = 0.71 us per conversion
                .resolution(Resolution::Twelve)
                .external_trigger(TriggerMode::RisingEdge, ExternalTrigger::Tim_2_cc_2);
            let mut adc = Adc::new(dp.ADC1, true, config, &mut rcc);
            adc.configure_channel(&pa0, Sequence::One, SampleTime::Cycles_3);
            adc.enable();
            io::Sampler { adc }
        };
        #[cfg(feature = "qemu-plant")]
        let sampler = {
            let plant = plant::Plant::at(&PAPER_2009, State::Center);
            let latched = io::code_at(plant.x_um());
            io::Sampler { plant, latched }
        };

        // TIM2: an update every control period.
        let mut tick = Timer::new(dp.TIM2, &mut rcc).counter_hz();
        #[cfg(not(feature = "qemu-plant"))]
        let tick_hz = 1_000_000 / period_us.max(1);
        // Under QEMU the interrupt also moves the plant through the period (some 2 000
        // instructions, one per nanosecond of emulated time): the timer runs slower in
        // emulated time, each interrupt still one period of the controller's clock.
        #[cfg(feature = "qemu-plant")]
        let tick_hz = QEMU_TICK_HZ;
        if tick.start(tick_hz.Hz()).is_err() {
            halt("firmware-stm32: TIM2 cannot make the control period");
        }
        tick.listen(TimerEvent::Update);
        // ADC1's trigger: TIM2 channel 2 in PWM mode 2 (its reference rises at the
        // compare), SAMPLE_LEAD_US before each update. No pin is connected to it.
        #[cfg(not(feature = "qemu-plant"))]
        {
            let lead = rcc.clocks.timclk1().raw() / 1_000_000 * io::SAMPLE_LEAD_US;
            // SAFETY: TIM2's channel 2, which nothing else uses; the counter keeps the
            // update interrupt and the period.
            unsafe {
                let tim2 = &*pac::TIM2::ptr();
                let arr = tim2.arr().read().bits();
                tim2.ccr2()
                    .write(|w| w.bits(arr.saturating_add(1).saturating_sub(lead)));
                tim2.ccmr1_output().modify(|_, w| w.oc2m().bits(0b111));
                tim2.ccer().modify(|_, w| w.cc2e().set_bit());
            }
        }

        (
            Shared {
                ctl: Ctl {
                    mem,
                    now_us: 0,
                    sample: None,
                    done: None,
                    stats: Stats::default(),
                },
            },
            Local {
                tick,
                drives,
                sampler,
                period_us,
                _pwm: pwm,
            },
        )
    }

    /// The control period.
    #[task(binds = TIM2, priority = 2, shared = [ctl], local = [tick, drives, sampler, period_us])]
    fn control_period(mut cx: control_period::Context) {
        let entry = cycles::now();
        cx.local.tick.clear_flags(Flag::Update);
        let code = cx.local.sampler.code();
        let period = *cx.local.period_us;
        let drives = &mut *cx.local.drives;
        cx.shared.ctl.lock(|c| {
            // Converted SAMPLE_LEAD_US before this update; `now_us` is this update's time.
            let now = c.now_us + u64::from(period);
            let position = io::reading(code, now - u64::from(io::SAMPLE_LEAD_US));
            let t0 = cycles::now();
            let out = control_step(c.mem.controller(), now, position);
            let t1 = cycles::now();
            let driven = drives.set_force_un(out.force_un).is_ok();
            let t2 = cycles::now();

            c.sample = position;
            if out.done.is_some() {
                c.done = out.done;
            }
            c.now_us = now;
            let s = &mut c.stats;
            s.interrupts = s.interrupts.wrapping_add(1);
            let body = cycles::elapsed(entry, t2);
            let step = cycles::elapsed(t0, t1);
            s.body_sum += u64::from(body);
            s.body_worst = s.body_worst.max(body);
            let bin = ((body / 4) as usize).min(BINS - 1);
            if let Some(b) = s.body_bins.get_mut(bin) {
                *b += 1;
            }
            s.step_sum += u64::from(step);
            s.step_worst = s.step_worst.max(step);
            if let Some(last) = s.last_entry {
                s.gap_sum += u64::from(cycles::elapsed(last, entry));
                s.gaps += 1;
            }
            s.last_entry = Some(entry);
            if !driven {
                s.drive_errors += 1;
            }
            let f = if out.force_un < 0.0 {
                -out.force_un
            } else {
                out.force_un
            };
            if f > s.peak_force_un {
                s.peak_force_un = f;
            }
        });
        cx.local.sampler.after_step(period);
    }

    /// The main loop.
    #[idle(shared = [ctl], local = [queue: WriteQueue<8> = WriteQueue::new()])]
    fn idle(cx: idle::Context) -> ! {
        let mut ctl = cx.shared.ctl;
        let (mut producer, mut consumer) = cx.local.queue.split();
        // Power-up: where does the shuttle rest (a few periods of readings), and was a
        // write cut short? That one is rewritten first.
        let _ = learn_rest(&mut ctl, 20);
        if let Some(w) = ctl.lock(|c| c.mem.interrupted()) {
            let _ = producer.enqueue(WriteRequest {
                cell: w.cell,
                target: w.target,
            });
        }
        for target in DEMO {
            let _ = producer.enqueue(WriteRequest { cell: 0, target });
        }
        let mut outcomes = [WriteOutcome::Failed; DEMO.len()];
        let mut n = 0;
        while let Some(req) = consumer.dequeue() {
            let o = write_trit(&mut ctl, req);
            if let Some(slot) = outcomes.get_mut(n) {
                *slot = o;
            }
            n += 1;
        }
        #[cfg(feature = "qemu-plant")]
        {
            let lost = power_loss(&mut ctl);
            report_and_exit(&mut ctl, &outcomes, lost)
        }
        #[cfg(not(feature = "qemu-plant"))]
        {
            let _ = outcomes;
            loop {
                while let Some(req) = consumer.dequeue() {
                    let _ = write_trit(&mut ctl, req);
                }
                let mut seen = SwitchEvents::default();
                ctl.lock(|c| serve_controller(c.mem.controller(), c.now_us, &mut seen));
                cortex_m::asm::wfi();
            }
        }
    }
}

/// The timer's rate as the HAL computes it for the QEMU image (HSI, 16 MHz: ARR 9 999).
/// QEMU 7.2's timer model counts at 1 GHz of emulated time whatever the RCC says, so
/// that is a 10 us period there: some 10 000 instructions, room for the plant.
#[cfg(feature = "qemu-plant")]
const QEMU_TICK_HZ: u32 = 1_600;

/// How the simulated power loss went.
#[cfg(feature = "qemu-plant")]
pub struct PowerLoss {
    reported: bool,
    rewritten: bool,
}

/// A write cut short: the memory is rebuilt (a new controller, the same journal) in the
/// middle of a switch; its start must report the open write, which is then rewritten.
#[cfg(feature = "qemu-plant")]
fn power_loss(ctl: &mut impl rtic::Mutex<T = Ctl>) -> PowerLoss {
    use dttm_core::controller::{ControllerConfig, Mode};
    use dttm_core::devices::PAPER_2009;
    let req = WriteRequest {
        cell: 0,
        target: State::Down,
    };
    let limits = ctl.lock(|c| c.mem.controller().config().limits);
    NvJournal::put(Some(req));
    let started = ctl.lock(|c| {
        let now = c.now_us;
        c.mem.controller().command(req.target, now).is_ok()
    });
    wait_us(ctl, 20);
    // Power comes back: the firmware starts again over the same journal.
    let cfg = ControllerConfig::default_for(&PAPER_2009, limits, Mode::ClosedLoop);
    let Ok(fresh) = Controller::new(&PAPER_2009, cfg, State::Center) else {
        return PowerLoss {
            reported: false,
            rewritten: false,
        };
    };
    let reported = match TritMemory::start(fresh, NvJournal) {
        Ok((mem, interrupted)) => {
            ctl.lock(|c| c.mem = mem);
            started
                && interrupted
                    == Some(dttm_core::memory::InterruptedWrite {
                        cell: req.cell,
                        target: req.target,
                    })
        }
        Err(_) => false,
    };
    // The new controller drives nothing; once the shuttle rests, it learns where, and
    // the interrupted write is rewritten (which closes the memory's report of it).
    let rewritten = learn_rest(ctl, 3_000)
        && matches!(
            write_trit(ctl, req),
            WriteOutcome::Verified | WriteOutcome::Settled
        )
        && ctl.lock(|c| c.mem.interrupted().is_none());
    PowerLoss {
        reported,
        rewritten,
    }
}

/// The interrupt's and the controller step's costs, the budgets at the chip's clocks and
/// the state's sizes, as metric and target lines; the emulated timer period (instructions
/// between two interrupts), which the checks use.
#[cfg(feature = "qemu-plant")]
fn report_costs(stats: &Stats, ipt: f32, pair: f32, now_us: u64) -> f32 {
    use report::{metric, metric_u, target};
    let n = stats.interrupts.max(1) as f32;
    metric("instructions_per_systick_tick", ipt, "instr");
    metric_u("control_interrupts", stats.interrupts, "interrupts");
    metric("controller_clock", now_us as f32 / 1000.0, "ms");
    let gap = if stats.gaps > 0 {
        stats.gap_sum as f32 / stats.gaps as f32 * ipt
    } else {
        0.0
    };
    metric("timer_period_emulated", gap, "instr");
    let body_mean = stats.body_sum as f32 / n * ipt;
    let body_worst = stats.body_worst as f32 * ipt;
    let step_mean = (stats.step_sum as f32 / n - pair) * ipt;
    let step_worst = (stats.step_worst as f32 - pair) * ipt;
    metric("instructions_per_interrupt", body_mean, "instr");
    metric("instructions_per_interrupt_worst", body_worst, "instr");
    // The controller's interrupt step alone (`isr_step`; the service runs in idle).
    metric("instructions_per_isr_step", step_mean, "instr");
    target("instructions_per_isr_step", step_mean, 100.0, "instr");
    metric("instructions_per_isr_step_worst", step_worst, "instr");
    target(
        "instructions_per_isr_step_worst",
        step_worst,
        150.0,
        "instr",
    );
    metric("instructions_resolution", ipt, "instr");
    // The period's cycles at 168 MHz: an instruction a cycle is the best a Cortex-M4F
    // does out of flash with the ART accelerator (docs/firmware-stm32.md).
    let budget = 168.0 * 2.0;
    // How many interrupts would have overrun a 2 us period, at an instruction a cycle.
    let over = |instr: f32| -> u32 {
        let mut n = 0;
        for (i, b) in stats.body_bins.iter().enumerate() {
            // A bin counts when its shortest body is over the limit.
            if (4 * i) as f32 * ipt > instr {
                n += *b;
            }
        }
        n
    };
    metric_u("interrupts_over_336_instr", over(336.0), "interrupts");
    metric_u("interrupts_over_168_instr", over(168.0), "interrupts");
    target(
        "instructions_per_interrupt_worst_at_168MHz_2us",
        body_worst,
        budget,
        "instr",
    );
    target(
        "instructions_per_interrupt_worst_at_84MHz_2us",
        body_worst,
        84.0 * 2.0,
        "instr",
    );
    metric_u(
        "controller_state_ram",
        core::mem::size_of::<Controller>() as u32,
        "bytes",
    );
    metric_u(
        "trit_memory_ram",
        core::mem::size_of::<TritMemory<CELLS, NvJournal>>() as u32,
        "bytes",
    );
    metric("peak_force", stats.peak_force_un, "uN");
    gap
}

#[cfg(feature = "qemu-plant")]
fn report_and_exit(
    ctl: &mut impl rtic::Mutex<T = Ctl>,
    outcomes: &[WriteOutcome; DEMO.len()],
    lost: PowerLoss,
) -> ! {
    use report::{check, metric_u};
    // Stop the control interrupt: what follows only reads what it measured.
    cortex_m::peripheral::NVIC::mask(stm32f4xx_hal::pac::Interrupt::TIM2);
    let ipt = cycles::instructions_per_tick();
    // The cost of reading SysTick twice, taken out of the step's count.
    let pair = cycles::pair_ticks();
    let (stats, now_us) = ctl.lock(|c| (core::mem::take(&mut c.stats), c.now_us));
    let gap = report_costs(&stats, ipt, pair, now_us);
    let mut ok = ipt > 0.0;
    ok &= check("timer_interrupt_fires", stats.interrupts > 100 && gap > 0.0);
    let names = [
        "write_up_verified",
        "write_down_verified",
        "write_center_verified",
        "write_up_again_verified",
    ];
    let mut on_verified = 0;
    for (o, name) in outcomes.iter().zip(names) {
        on_verified += u32::from(*o == WriteOutcome::Verified);
        if !check(
            name,
            matches!(o, WriteOutcome::Verified | WriteOutcome::Settled),
        ) {
            ok = false;
            report::note(match o {
                WriteOutcome::Verified | WriteOutcome::Settled => "",
                WriteOutcome::Refused => "  the controller refused the command",
                WriteOutcome::Failed => "  the switch ended in a fault or without its events",
                WriteOutcome::TimedOut => "  the switch did not end in time",
                WriteOutcome::ReadBackWrong => "  the cell reads another trit",
            });
        }
    }
    metric_u("writes_ending_on_verified_event", on_verified, "of 4");
    ok &= check("interrupted_write_reported", lost.reported);
    ok &= check("interrupted_write_rewritten", lost.rewritten);
    ok &= check("drives_never_refused", stats.drive_errors == 0);
    ok &= check(
        "forces_within_reach",
        stats.peak_force_un <= 45.0 * (1.0 + 1e-6),
    );
    ok &= check("all", ok);
    report::exit(ok)
}
