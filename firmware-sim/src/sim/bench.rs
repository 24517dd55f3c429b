//! The simulated hardware around the controller ([`Bench`]): the plant, the comb drives,
//! the sensor, the injected faults and the power, and the simulation's clock; and the
//! bench seen by the drive loop for one switch ([`SwitchRun`], a
//! [`dttm_core::drive::Plant`]), which also keeps what the switch's outcome reports.

use super::{TracePoint, TraceState};
use crate::actuator::CombDriveModel;
use crate::fault::{FaultKind, FaultSpec, G_UM_PER_US2};
use crate::plant::Plant;
use crate::releases::ReleaseWatch;
use crate::sensor::CapacitiveSensor;
use dttm_core::commissioning::Commissioned;
use dttm_core::controller::{
    Controller, ControllerConfig, ControllerState, Event, Fault, Inputs, Mode, Outputs, Reading,
};
use dttm_core::drive;
use dttm_core::hardware::ForceActuator;
use dttm_core::table::{DeviceTable, State};
use dttm_tables::analysis::Tristable;
use std::convert::Infallible;

/// A fault of the run, and whether it has started and ended.
#[derive(Debug, Clone, Copy)]
pub(super) struct Scheduled {
    pub(super) spec: FaultSpec,
    start_us: f64,
    end_us: f64,
    pub(super) started: bool,
    ended: bool,
}

/// Per-switch accumulators of the integration.
#[derive(Debug, Default, Clone, Copy)]
pub(super) struct Work {
    pub(super) peak_force_un: f64,
    pub(super) work_pj: f64,
}

/// The simulated hardware and its clock.
pub(super) struct Bench {
    pub(super) firmware: &'static DeviceTable,
    pub(super) ctrl_cfg: ControllerConfig,
    pub(super) dt_us: f64,
    pub(super) record_trace: bool,
    pub(super) truth: Tristable,
    pub(super) plant: Plant,
    pub(super) actuator: CombDriveModel,
    pub(super) sensor: CapacitiveSensor,
    pub(super) now_us: u64,
    pub(super) powered: bool,
    pub(super) restart_at_us: Option<f64>,
    pub(super) schedule: Vec<Scheduled>,
    pub(super) pending_faults: Vec<FaultKind>,
    shocks: Vec<(f64, f64, f64)>, // (start, width, peak force)
    /// The switch running, for the trace.
    pub(super) in_switch: Option<usize>,
    /// The reading the last control step gave the controller (taken by the next trace
    /// point).
    last_reading: Option<f32>,
    pub(super) trace: Vec<TracePoint>,
    /// The device's commissioning once made ([`super::Simulation::commission`]): a
    /// controller rebuilt after a power loss is calibrated from it, as a firmware loads
    /// its stored record at start.
    pub(super) commissioned: Option<&'static Commissioned>,
}

impl Bench {
    /// A bench at time 0, powered, with no fault scheduled.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn new(
        firmware: &'static DeviceTable,
        ctrl_cfg: ControllerConfig,
        dt_us: f64,
        record_trace: bool,
        truth: Tristable,
        plant: Plant,
        actuator: CombDriveModel,
        sensor: CapacitiveSensor,
    ) -> Bench {
        Bench {
            firmware,
            ctrl_cfg,
            dt_us,
            record_trace,
            truth,
            plant,
            actuator,
            sensor,
            now_us: 0,
            powered: true,
            restart_at_us: None,
            schedule: Vec::new(),
            pending_faults: Vec::new(),
            shocks: Vec::new(),
            in_switch: None,
            last_reading: None,
            trace: Vec::new(),
            commissioned: None,
        }
    }

    /// The basin the shuttle is in, on the branch its parts are on.
    pub(super) fn true_state(&self) -> State {
        let x = self.plant.state.x_um;
        let on = self.plant.curve.path_at(x);
        crate::hysteresis::classify_on_branch(&self.truth, on, x)
    }

    pub(super) fn schedule_fault(&mut self, spec: FaultSpec, start_us: f64) {
        let end_us = spec
            .duration_us
            .map_or(f64::INFINITY, |d| start_us + d as f64);
        self.schedule.push(Scheduled {
            spec,
            start_us,
            end_us,
            started: false,
            ended: false,
        });
    }

    fn trace_state(&self, ctrl: &Controller) -> TraceState {
        if !self.powered {
            return TraceState::Off;
        }
        match ctrl.state() {
            ControllerState::Idle(s) => TraceState::Idle(s),
            ControllerState::Switching { from, to, phase } => {
                TraceState::Switching(from, to, phase)
            }
            ControllerState::Fault(_) => TraceState::Fault,
        }
    }

    /// Starts and ends the faults due in [t, t + dt).
    fn apply_faults(&mut self, t: f64, dt: f64) {
        for i in 0..self.schedule.len() {
            let s = self.schedule[i];
            if !s.started && s.start_us < t + dt {
                self.schedule[i].started = true;
                self.pending_faults.push(s.spec.kind);
                self.start_fault(s);
            }
            if s.started && !s.ended && s.end_us < t + dt {
                self.schedule[i].ended = true;
                match s.spec.kind {
                    FaultKind::Stuck => self.plant.stuck = false,
                    FaultKind::DeadActuator => self.actuator.dead = false,
                    FaultKind::SensorDropout => self.sensor.forced_dropout = false,
                    // Power returns at the next control step (see `SwitchRun::restore`).
                    FaultKind::PowerLoss | FaultKind::Shock => {}
                }
            }
        }
    }

    fn start_fault(&mut self, s: Scheduled) {
        match s.spec.kind {
            FaultKind::Stuck => self.plant.stuck = true,
            FaultKind::DeadActuator => self.actuator.dead = true,
            FaultKind::SensorDropout => self.sensor.forced_dropout = true,
            FaultKind::PowerLoss => {
                self.powered = false;
                self.actuator.powered = false;
                self.restart_at_us = Some(s.end_us);
            }
            FaultKind::Shock => {
                let f = s.spec.shock_g * G_UM_PER_US2 * self.plant.params.mass_ng;
                let w = s.spec.duration_us.unwrap_or(10).max(1) as f64;
                self.shocks.push((s.start_us, w, f));
            }
        }
    }

    #[inline]
    fn disturbance_un(&self, t: f64) -> f64 {
        let mut f = 0.0;
        for &(t0, w, peak) in &self.shocks {
            if t >= t0 && t <= t0 + w {
                f += peak * (std::f64::consts::PI * (t - t0) / w).sin();
            }
        }
        f
    }

    /// Integrates one control period.
    pub(super) fn integrate_period(&mut self, work: &mut Work) {
        let dt = self.dt_us;
        let period = u64::from(self.ctrl_cfg.period_us);
        let steps = (period as f64 / dt).round() as usize;
        let t0 = self.now_us as f64;
        let fault_due = self.schedule.iter().any(|s| {
            (!s.started && s.start_us < t0 + period as f64)
                || (s.started && !s.ended && s.end_us < t0 + period as f64)
        });
        self.shocks.retain(|&(s, w, _)| s + w >= t0);
        let shaking = !self.shocks.is_empty();
        for i in 0..steps {
            let t = t0 + i as f64 * dt;
            if fault_due {
                self.apply_faults(t, dt);
            }
            let mut f = self.actuator.advance(dt);
            let peak = f[0].abs().max(f[1].abs()).max(f[2].abs());
            if peak > work.peak_force_un {
                work.peak_force_un = peak;
            }
            let x_before = self.plant.state.x_um;
            let f_mid_act = f[1];
            if shaking {
                f[0] += self.disturbance_un(t);
                f[1] += self.disturbance_un(t + 0.5 * dt);
                f[2] += self.disturbance_un(t + dt);
            }
            self.plant.step(dt, f);
            work.work_pj += f_mid_act * (self.plant.state.x_um - x_before);
        }
        self.now_us += period;
    }

    /// A trace point of now (when recording); forgets the last reading either way.
    pub(super) fn record(&mut self, ctrl: &Controller) {
        if self.record_trace {
            let p = TracePoint {
                t_us: self.now_us as f64,
                x_um: self.plant.state.x_um,
                force_un: self.actuator.force_un(),
                command_un: if self.powered {
                    self.actuator.last_command_un
                } else {
                    0.0
                },
                state: self.trace_state(ctrl),
                sensor_um: self.last_reading.take(),
                switch: self.in_switch,
            };
            self.trace.push(p);
        }
        self.last_reading = None;
    }

    /// Power is back: the amplifiers come up released and the firmware boots a new
    /// controller that remembers only `believed`, the last state its journal holds.
    pub(super) fn reboot(&mut self, believed: State) -> Controller {
        self.powered = true;
        self.actuator.powered = true;
        self.restart_at_us = None;
        // The configuration was accepted at start-up; it is the same now.
        let mut ctrl = Controller::new(self.firmware, self.ctrl_cfg, believed)
            .expect("the configuration was accepted before");
        if let Some(c) = self.commissioned {
            // Accepted when it was made; the same tables and configuration now.
            ctrl.calibrate_from(c)
                .expect("the commissioning was accepted before");
        }
        ctrl
    }

    /// Whether power is due back now (after a power loss).
    pub(super) fn power_due(&self) -> bool {
        !self.powered && self.restart_at_us.is_some_and(|t| t <= self.now_us as f64)
    }
}

/// The bench for one switch, as the drive loop sees it, with what the switch's outcome
/// reports.
pub(super) struct SwitchRun<'a> {
    pub(super) bench: &'a mut Bench,
    /// The state the firmware's journal holds at the switch's start (what a restarted
    /// controller believes).
    pub(super) believed: State,
    pub(super) work: Work,
    pub(super) peak_command_un: f64,
    pub(super) tries: u32,
    pub(super) restarts: u32,
    pub(super) verified_x_um: Option<f32>,
    pub(super) events: Vec<Event>,
    pub(super) watch: ReleaseWatch,
}

impl<'a> SwitchRun<'a> {
    pub(super) fn new(bench: &'a mut Bench, believed: State) -> SwitchRun<'a> {
        let t = &bench.truth;
        let watch = ReleaseWatch::new([t.down_um, t.center_um, t.up_um]);
        SwitchRun {
            bench,
            believed,
            work: Work::default(),
            peak_command_un: 0.0,
            tries: 1,
            restarts: 0,
            verified_x_um: None,
            events: Vec::new(),
            watch,
        }
    }
}

impl drive::Plant for SwitchRun<'_> {
    type Error = Infallible;

    fn now_us(&mut self) -> u64 {
        self.bench.now_us
    }

    /// Closed loop: a reading of the capacitive sensor (an error is a missing reading:
    /// the controller's staleness check decides); open loop: none.
    fn inputs(&mut self, now_us: u64) -> Result<Inputs, Fault> {
        let b = &mut *self.bench;
        b.sensor.truth_um = b.plant.state.x_um;
        let reading = match b.ctrl_cfg.mode {
            Mode::ClosedLoop => b.sensor.read_um().ok(),
            Mode::OpenLoop => None,
        };
        b.last_reading = reading;
        Ok(Inputs {
            position: reading.map(|x_um| Reading {
                x_um,
                at_us: now_us,
            }),
        })
    }

    fn apply(&mut self, force_un: f32) -> Result<(), Fault> {
        ForceActuator::set_force_un(&mut self.bench.actuator, force_un)
            .map_err(|_| Fault::ActuatorFailed)
    }

    fn advance(&mut self, _next_step_at_us: u64) -> Result<(), Infallible> {
        self.bench.integrate_period(&mut self.work);
        Ok(())
    }

    fn powered(&mut self) -> bool {
        self.bench.powered
    }

    /// Power is back: a new controller, which re-commands the target.
    fn restore(
        &mut self,
        ctrl: &mut Controller,
        target: State,
        now_us: u64,
    ) -> Option<Result<(), Fault>> {
        if !self.bench.power_due() {
            return None;
        }
        self.restarts += 1;
        let rebooted = self.bench.reboot(self.believed);
        let _ = ForceActuator::set_force_un(&mut self.bench.actuator, 0.0);
        *ctrl = rebooted;
        Some(ctrl.command(target, now_us).map_err(Fault::Command))
    }

    /// The peak command, the releases, the controller's events; then the trace point.
    fn observe(&mut self, ctrl: &mut Controller, _now_us: u64, out: Option<&Outputs>) {
        if let Some(out) = out {
            self.peak_command_un = self.peak_command_un.max(f64::from(out.force_un).abs());
            let x = self.bench.plant.state.x_um;
            self.watch.period(x);
            while let Some(ev) = ctrl.pop_event() {
                self.events.push(ev);
                self.watch.event(&ev, x, self.bench.true_state());
                match ev {
                    Event::Retry { .. } => self.tries += 1,
                    Event::Verified { x_um, .. } => self.verified_x_um = Some(x_um),
                    _ => {}
                }
            }
        }
        self.bench.record(ctrl);
    }
}
