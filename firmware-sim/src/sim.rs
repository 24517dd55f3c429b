//! The simulation: dttm-core's controller, stepped every control period over the
//! simulated actuator and sensor, with the plant integrated in between.
//!
//! [`Simulation::run_sequence`] commands one target after another and returns one
//! [`SwitchOutcome`] per switch: what the controller reported, where the shuttle truly is
//! (the basin of the *simulated* device, not of the firmware's table), and a
//! [`Verdict`] comparing the two.
//!
//! The firmware and the plant need not share a design or a model: the firmware's tables
//! come from [`SimConfig::nominal`] (as its build script would make them), the plant from
//! [`SimConfig::device_design`] (default: the same design) solved with
//! [`SimConfig::device_model`] (default: that design's `[model] kind`), drawn within the
//! process tolerances by [`SimConfig::variation`]. The truth that verdicts are judged
//! against (stable points, basins) is always the plant's own model analysis
//! ([`DenseForceTable::analysis`]), never the firmware's table. The plant's mass and
//! damping come from the device design's `[dynamics]` when it has one
//! ([`plant_dynamics`]), else from [`SimConfig::plant`]. The firmware-side loop ([`control_step`]) is the thin
//! layer the firmware itself has: read the sensor, step the controller, command the
//! force, through dttm-core's `ForceActuator` and `PositionSensor` traits. It differs
//! from `dttm_core::hardware::switch_to` in one way: a sensor error is a missing reading
//! (the controller's staleness check decides), not an immediate fault.

use crate::actuator::{ActuatorParams, CombDriveModel};
use crate::fault::{FaultKind, FaultSpec, FaultTime, G_UM_PER_US2};
use crate::force_table::{DenseForceTable, DeviceCurve};
use crate::plant::{Plant, PlantParams, DEFAULT_DT_US};
use crate::rng::Rng;
use crate::sensor::{CapacitiveSensor, SensorParams};
use crate::variation::{DeviceInstance, Variation};
use dttm_core::controller::{
    ActuatorLimits, CommandError, Controller, ControllerConfig, ControllerState, Event, Fault,
    Inputs, Mode, Outputs, Phase, Reading,
};
use dttm_core::hardware::{ForceActuator, PositionSensor};
use dttm_core::table::{DeviceTable, OpenLoopVerdict, State};
use dttm_tables::analysis::Tristable;
use dttm_tables::design::{Damping, Design, ModelKind};
use dttm_tables::force_model::{CurvePoint as _, ForceModel, Model};
use std::fmt;
use std::sync::Arc;

/// Everything a simulation run is made of.
#[derive(Debug, Clone)]
pub struct SimConfig {
    /// The firmware's design (its tables are made from it), and the simulated device's
    /// unless `device_design` names another.
    pub nominal: Design,
    /// The firmware's tables (those of `nominal`).
    pub firmware: &'static DeviceTable,
    /// The simulated device's design when it is not `nominal` (`dttm-sim
    /// --device-design`): the device that was fabricated, which the firmware's tables
    /// only approximate.
    pub device_design: Option<Design>,
    /// The model the simulated device is solved with; `None`: its design's `[model]
    /// kind` (`dttm-sim --device-model`).
    pub device_model: Option<ModelKind>,
    /// Which device is simulated, drawn around the device design.
    pub variation: Variation,
    /// Travel stops of the plant, and its mass and damping unless the device design has
    /// `[dynamics]` and `design_dynamics` is set (the mass scales with the film
    /// thickness of the draw either way).
    pub plant: PlantParams,
    /// Take the plant's mass and damping from the device design's `[dynamics]` when it
    /// has one (default); `false`: always from `plant`.
    pub design_dynamics: bool,
    /// The comb drives (their gain is set from the device's draw).
    pub actuator: ActuatorParams,
    /// The position readout.
    pub sensor: SensorParams,
    /// Open or closed loop.
    pub mode: Mode,
    /// The controller's configuration; `None`: `ControllerConfig::default_for` the
    /// firmware's table, the actuator's nominal limits and `mode`.
    pub controller: Option<ControllerConfig>,
    /// Faults to inject.
    pub faults: Vec<FaultSpec>,
    /// Seed of the sensor's offset and noise (the device draw has its own).
    pub seed: u64,
    /// Integration step, us.
    pub dt_us: f64,
    /// Control period, us; `None`: the controller's default
    /// (`ControllerConfig::default_for` the firmware's table). It must be a whole number
    /// of integration steps, and the controller may refuse it (`Simulation::new` then
    /// errs, naming the period).
    pub period_us: Option<u64>,
    /// Idle time between two switches, us.
    pub gap_us: u64,
    /// The simulation's watchdog: a switch still running after this long is ended, us.
    pub max_switch_us: u64,
    /// Record a trace point every control period.
    pub record_trace: bool,
}

impl SimConfig {
    /// The paper's device, nominal, with every default.
    pub fn paper(mode: Mode) -> SimConfig {
        SimConfig {
            nominal: Design::paper_2009(),
            firmware: &dttm_core::devices::PAPER_2009,
            device_design: None,
            device_model: None,
            variation: Variation::Nominal,
            plant: PlantParams::default(),
            design_dynamics: true,
            actuator: ActuatorParams::default(),
            sensor: SensorParams::default(),
            mode,
            controller: None,
            faults: Vec::new(),
            seed: 1,
            dt_us: DEFAULT_DT_US,
            period_us: None,
            gap_us: 20,
            max_switch_us: 20_000,
            record_trace: false,
        }
    }

    /// The actuator's nominal limits, as the firmware is configured with them.
    pub fn actuator_limits(&self) -> ActuatorLimits {
        let [up, down] = self.actuator.max_force_un();
        ActuatorLimits {
            max_up_un: up as f32,
            max_down_un: down as f32,
            resolution_un: self.actuator.resolution_un() as f32,
        }
    }

    /// The controller configuration this run uses (`controller`, else the defaults for
    /// the firmware's table with `period_us` when given).
    pub fn controller_config(&self) -> ControllerConfig {
        self.controller.unwrap_or_else(|| {
            let mut c =
                ControllerConfig::default_for(self.firmware, self.actuator_limits(), self.mode);
            if let Some(p) = self.period_us {
                c.period_us = u32::try_from(p).unwrap_or(u32::MAX);
            }
            c
        })
    }

    /// The simulated device's design (before the variation's draw).
    pub fn device_design(&self) -> &Design {
        self.device_design.as_ref().unwrap_or(&self.nominal)
    }

    /// The model the simulated device is solved with.
    pub fn device_model(&self) -> ModelKind {
        self.device_model.unwrap_or(self.device_design().model_kind)
    }
}

/// Where the plant's mass and damping come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DynamicsSource {
    /// The device design's `[dynamics]`.
    DesignFile,
    /// [`SimConfig::plant`]: the device design has no `[dynamics]`.
    Defaults,
    /// [`SimConfig::plant`], because [`SimConfig::design_dynamics`] is off.
    Config,
}

impl DynamicsSource {
    /// A phrase for reports.
    pub fn describe(self) -> &'static str {
        match self {
            DynamicsSource::DesignFile => "from the device design's [dynamics]",
            DynamicsSource::Defaults => {
                "the simulator's defaults (the device design has no [dynamics])"
            }
            DynamicsSource::Config => "as configured",
        }
    }
}

/// The plant's mass and damping for a device design, before a draw scales the mass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantDynamics {
    /// Mass, damping and stops.
    pub params: PlantParams,
    /// Where mass and damping came from.
    pub source: DynamicsSource,
    /// The design's center stiffness under the device's model, uN/um (what a quality
    /// factor is converted with).
    pub center_stiffness_un_per_um: f64,
}

/// Mass and damping of the plant for `device` solved with `kind`: its `[dynamics]` when
/// it has one (a quality factor Q at center becomes the coefficient c = sqrt(k m) / Q
/// with the design's own center stiffness k under `kind`, not the firmware table's),
/// else the mass and damping of `defaults`. The stops are `defaults`' either way. The
/// coefficient is a property of the air film under the structure, so the draws of
/// [`Variation`] keep it and change only the mass.
pub fn plant_dynamics(
    device: &Design,
    kind: ModelKind,
    defaults: PlantParams,
) -> Result<PlantDynamics, SimError> {
    let k = Model::of_kind(device, kind)
        .at(0.0)
        .map_err(|e| SimError::Solve(e.to_string()))?
        .stiffness_un_per_um();
    let mut params = defaults;
    let source = match device.dynamics {
        None => DynamicsSource::Defaults,
        Some(d) => {
            if let Damping::QualityFactor(q) = d.damping {
                if k.is_nan() || k <= 0.0 {
                    return Err(SimError::Settings(format!(
                        "the quality factor {q} of design \"{}\" needs a stable center, but its center stiffness is {k} uN/um under the {kind} model",
                        device.name
                    )));
                }
            }
            params.mass_ng = d.mass_ng;
            params.damping_un_us_per_um = dttm_tables::dynamics::damping_coefficient(&d, k);
            DynamicsSource::DesignFile
        }
    };
    Ok(PlantDynamics {
        params,
        source,
        center_stiffness_un_per_um: k,
    })
}

/// Why a simulation could not be set up.
#[derive(Debug, Clone, PartialEq)]
pub enum SimError {
    /// The varied design is invalid.
    Design(String),
    /// The solver failed on the simulated device.
    Solve(String),
    /// The simulated device is not tristable.
    NotTristable(String),
    /// The controller refused its configuration.
    Config(String),
    /// A setting is unusable.
    Settings(String),
}

impl fmt::Display for SimError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SimError::Design(e) => write!(f, "{e}"),
            SimError::Solve(e) => write!(f, "the solver failed on the simulated device: {e}"),
            SimError::NotTristable(e) => write!(f, "the simulated device is not tristable: {e}"),
            SimError::Config(e) => write!(f, "the controller refused its configuration: {e}"),
            SimError::Settings(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for SimError {}

/// How a switch ended, judged against the truth.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Closed loop: the controller measured the target and the shuttle is there.
    Verified,
    /// Open loop: the controller assumed the target (it cannot measure) and the shuttle
    /// is there.
    Reached,
    /// The controller reported a fault (and claimed no state).
    FaultReported,
    /// The controller reported a state other than the target, truthfully.
    Missed,
    /// The controller reported a state the shuttle is not in.
    Wrong,
    /// The switch did not end within the simulation's watchdog time.
    Timeout,
    /// Open loop: the controller refused the command before starting anything, its
    /// table saying open loop cannot make a leg of the route
    /// ([`CommandError::OpenLoopCannot`]); the shuttle stays where it was. Neither a
    /// success nor a false claim.
    Refused,
}

impl Verdict {
    /// The target was reached and the controller said so.
    pub fn is_success(self) -> bool {
        matches!(self, Verdict::Verified | Verdict::Reached)
    }

    /// The controller made a claim that was false.
    pub fn is_false_claim(self) -> bool {
        self == Verdict::Wrong
    }

    /// A word for reports.
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Verified => "verified",
            Verdict::Reached => "reached (unverified)",
            Verdict::FaultReported => "fault reported",
            Verdict::Missed => "missed",
            Verdict::Wrong => "WRONG CLAIM",
            Verdict::Timeout => "timeout",
            Verdict::Refused => "refused",
        }
    }
}

/// One switch.
#[derive(Debug, Clone, PartialEq)]
pub struct SwitchOutcome {
    /// Its number in the run (0-based).
    pub index: usize,
    /// Where the shuttle truly was at the start.
    pub from: State,
    /// The target.
    pub to: State,
    /// What the controller reported (`None`: it had not finished at the watchdog).
    pub reported: Option<Result<State, Fault>>,
    /// Where the shuttle truly is at the end (the simulated device's basin).
    pub actual: State,
    /// Its position then, um.
    pub actual_x_um: f64,
    /// The verdict.
    pub verdict: Verdict,
    /// Start time, us.
    pub start_us: u64,
    /// Duration, us.
    pub duration_us: u64,
    /// Largest |actuator force| on the shuttle, uN.
    pub peak_force_un: f64,
    /// Largest |force| the controller commanded, uN.
    pub peak_command_un: f64,
    /// Work the actuator force did on the shuttle, pJ.
    pub actuator_work_pj: f64,
    /// Tries (1 + the retries the controller logged).
    pub tries: u32,
    /// Faults that started during this switch.
    pub faults: Vec<FaultKind>,
    /// Times power came back during this switch.
    pub restarts: u32,
    /// Closed loop: the settled reading of the last `Event::Verified` of this switch, um
    /// (what a calibration records).
    pub verified_x_um: Option<f32>,
    /// The controller's events during this switch, in order (its log, drained every
    /// step).
    pub events: Vec<Event>,
    /// Every closed-loop release of this switch and what it led to, judged by the truth
    /// ([`crate::releases`]).
    pub releases: Vec<crate::releases::Release>,
    /// Times a part of the device snapped during this switch (a device whose parts
    /// snap), and the energy those snaps released, pJ.
    pub snaps: (u64, f64),
}

/// One trace point (every control period).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TracePoint {
    /// Time, us.
    pub t_us: f64,
    /// Shuttle position, um.
    pub x_um: f64,
    /// Actuator force on the shuttle, uN.
    pub force_un: f64,
    /// The controller's commanded force, uN.
    pub command_un: f64,
    /// What the controller was doing.
    pub state: TraceState,
    /// The sensor reading the controller was given at this step, um: `None` when it had
    /// none (a dropout, open loop, no power), NaN for a corrupted sample.
    pub sensor_um: Option<f32>,
    /// The switch running (its [`SwitchOutcome::index`]); `None` between switches.
    pub switch: Option<usize>,
}

/// The controller's activity in a trace.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TraceState {
    /// At rest in a state.
    Idle(State),
    /// Switching: leg and phase.
    Switching(State, State, Phase),
    /// Ended in a fault.
    Fault,
    /// No power.
    Off,
}

impl fmt::Display for TraceState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TraceState::Idle(s) => write!(f, "idle-{s}"),
            TraceState::Switching(a, b, p) => {
                let p = match p {
                    Phase::Locating => "locating",
                    Phase::Driving => "driving",
                    Phase::Settling => "settling",
                };
                write!(f, "{a}->{b}-{p}")
            }
            TraceState::Fault => f.write_str("fault"),
            TraceState::Off => f.write_str("off"),
        }
    }
}

/// The firmware's loop body: read the sensor (closed loop), step the controller, command
/// the force. A sensor error is a missing reading; an actuator error aborts the switch
/// (as in `dttm_core::hardware::switch_to`).
pub fn control_step<A: ForceActuator, S: PositionSensor>(
    ctrl: &mut Controller,
    act: &mut A,
    sensor: Option<&mut S>,
    now_us: u64,
) -> Outputs {
    let position = sensor.and_then(|s| {
        s.read_um().ok().map(|x_um| Reading {
            x_um,
            at_us: now_us,
        })
    });
    let out = ctrl.step(now_us, Inputs { position });
    if act.set_force_un(out.force_un).is_err() {
        ctrl.abort(Fault::ActuatorFailed, now_us);
        let _ = act.set_force_un(0.0);
        return Outputs {
            force_un: 0.0,
            done: out.done.or(Some(Err(Fault::ActuatorFailed))),
            next_step_at_us: u64::MAX,
        };
    }
    out
}

/// The sensor, keeping the reading it gave (what the controller saw, for the trace).
struct Seen<'a> {
    sensor: &'a mut CapacitiveSensor,
    reading: Option<f32>,
}

impl PositionSensor for Seen<'_> {
    type Error = crate::sensor::SensorError;
    fn read_um(&mut self) -> Result<f32, Self::Error> {
        let r = self.sensor.read_um();
        self.reading = r.ok();
        r
    }
}

#[derive(Debug, Clone, Copy)]
struct Scheduled {
    spec: FaultSpec,
    start_us: f64,
    end_us: f64,
    started: bool,
    ended: bool,
}

/// Per-switch accumulators.
#[derive(Debug, Default, Clone, Copy)]
struct Tally {
    peak_force_un: f64,
    work_pj: f64,
}

/// A running simulation.
pub struct Simulation {
    cfg: SimConfig,
    ctrl_cfg: ControllerConfig,
    instance: DeviceInstance,
    truth: Tristable,
    dynamics: PlantDynamics,
    plant: Plant,
    actuator: CombDriveModel,
    sensor: CapacitiveSensor,
    ctrl: Controller,
    now_us: u64,
    powered: bool,
    restart_at_us: Option<f64>,
    schedule: Vec<Scheduled>,
    pending_faults: Vec<FaultKind>,
    shocks: Vec<(f64, f64, f64)>, // (start, width, peak force)
    switch_index: usize,
    /// The switch running, for the trace.
    in_switch: Option<usize>,
    /// The reading the last control step gave the controller (taken by the next trace
    /// point).
    last_reading: Option<f32>,
    trace: Vec<TracePoint>,
}

impl Simulation {
    /// Draws the device around the device design, solves its table with the device's
    /// model (shared between runs of the same device), takes its truth from that model's
    /// analysis, builds the controller on the firmware's table, and puts the shuttle at
    /// rest at center.
    pub fn new(cfg: SimConfig) -> Result<Simulation, SimError> {
        let ctrl_cfg = cfg.controller_config();
        let period = ctrl_cfg.period_us;
        if !(cfg.dt_us > 0.0 && cfg.dt_us.is_finite()) {
            return Err(SimError::Settings(format!(
                "the integration step ({} us) must be positive",
                cfg.dt_us
            )));
        }
        if period == 0 {
            return Err(SimError::Settings(
                "the control period (0 us) must be positive".into(),
            ));
        }
        let steps = f64::from(period) / cfg.dt_us;
        if (steps - steps.round()).abs() > 1e-9 {
            return Err(SimError::Settings(format!(
                "the control period ({period} us) must be a whole number of integration steps ({} us)",
                cfg.dt_us
            )));
        }
        let kind = cfg.device_model();
        let mut instance = cfg
            .variation
            .apply(cfg.device_design())
            .map_err(SimError::Design)?;
        instance.design.model_kind = kind;
        let table = DenseForceTable::shared_model(&instance.design, kind)
            .map_err(|e| SimError::Solve(format!("{kind} model: {e}")))?;
        let a = table
            .analysis()
            .map_err(|e| SimError::Solve(format!("{kind} model: {e}")))?;
        let truth = a.tristable.ok_or_else(|| {
            SimError::NotTristable(format!(
                "{} ({kind} model): {}",
                instance.design.name,
                a.not_tristable_because.clone().unwrap_or_default()
            ))
        })?;
        let (lo, hi) = table.range_um();
        if !(lo < truth.down_um && truth.up_um < hi) {
            return Err(SimError::Solve(format!(
                "the {kind} model solves {lo:.2} .. {hi:.2} um only, short of the stable points {:.3} / {:.3} um",
                truth.down_um, truth.up_um
            )));
        }
        let dynamics = if cfg.design_dynamics {
            plant_dynamics(cfg.device_design(), kind, cfg.plant)?
        } else {
            PlantDynamics {
                params: cfg.plant,
                source: DynamicsSource::Config,
                center_stiffness_un_per_um: f64::NAN,
            }
        };
        let mut plant_params = dynamics.params;
        plant_params.mass_ng *= instance.mass_scale;
        let plant = Plant::new(DeviceCurve::new(table), plant_params, truth.center_um);
        let mut act_params = cfg.actuator;
        act_params.gain = [instance.comb_gain; 2];
        let actuator = CombDriveModel::new(act_params);
        let sensor = CapacitiveSensor::new(cfg.sensor, Rng::fork(cfg.seed, 0x5e750));
        let ctrl = Controller::new(cfg.firmware, ctrl_cfg, State::Center).map_err(|e| {
            // Name the period unless the controller's reason does.
            let e = e.to_string();
            if e.contains(&format!("{period} us")) {
                SimError::Config(e)
            } else {
                SimError::Config(format!("{e} (control period {period} us)"))
            }
        })?;
        let mut sim = Simulation {
            ctrl_cfg,
            instance,
            truth,
            dynamics,
            plant,
            actuator,
            sensor,
            ctrl,
            now_us: 0,
            powered: true,
            restart_at_us: None,
            schedule: Vec::new(),
            pending_faults: Vec::new(),
            shocks: Vec::new(),
            switch_index: 0,
            in_switch: None,
            last_reading: None,
            trace: Vec::new(),
            cfg,
        };
        for spec in sim.cfg.faults.clone() {
            if let FaultTime::AtUs(t) = spec.at {
                sim.schedule_fault(spec, t);
            }
        }
        Ok(sim)
    }

    /// The configuration.
    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    /// The controller's configuration.
    pub fn controller_config(&self) -> &ControllerConfig {
        &self.ctrl_cfg
    }

    /// The simulated device.
    pub fn device(&self) -> &DeviceInstance {
        &self.instance
    }

    /// The simulated device's equilibria and thresholds (from the full solver).
    pub fn truth(&self) -> &Tristable {
        &self.truth
    }

    /// The plant's mass and damping (before the draw's mass scale) and where they came
    /// from.
    pub fn dynamics(&self) -> &PlantDynamics {
        &self.dynamics
    }

    /// One line on the simulated device: design, model, stable and unstable points (its
    /// own analysis), mass, damping and Q at its center, and the table behind it.
    pub fn plant_summary(&self) -> String {
        let t = &self.truth;
        let p = &self.plant.params;
        let table = self.plant.curve.table();
        let (lo, hi) = table.range_um();
        let k_center = table
            .lookup(t.center_um)
            .map_or(f64::NAN, |c| c.stiffness_un_per_um);
        let loops: Vec<String> = table
            .snap_loops()
            .iter()
            .flatten()
            .map(|l| {
                format!(
                    "out at {:+.3} um, back in at {:+.3} um",
                    l.outer_um, l.inner_um
                )
            })
            .collect();
        let snaps = if loops.is_empty() {
            String::new()
        } else {
            format!("; parts snap ({}): both paths tabulated", loops.join("; "))
        };
        format!(
            "plant: \"{}\", {} model; stable {:.3} / {:.3} / {:.3} um, unstable {:.3} / {:.3} um; mass {:.2} ng, damping {:.3} uN us/um (Q {:.1} at center), {}; comb gain {:.4}; force table of {} nodes over {lo:.2} .. {hi:.2} um, solved in {:.2} s{snaps}",
            self.instance.design.name,
            table.kind(),
            t.down_um,
            t.center_um,
            t.up_um,
            t.unstable_low_um,
            t.unstable_high_um,
            p.mass_ng,
            p.damping_un_us_per_um,
            p.quality_factor(k_center),
            self.dynamics.source.describe(),
            self.instance.comb_gain,
            table.nodes(),
            table.built_in().as_secs_f64(),
        )
    }

    /// One line on what the firmware carries: its tables' design, model, fingerprint and
    /// stable and unstable points, and the controller's mode and period (open loop: also
    /// the transitions its tables say it cannot make, or that it is unverified).
    pub fn firmware_summary(&self) -> String {
        let f = self.cfg.firmware;
        let e = &f.equilibria;
        let model = match f.model {
            dttm_core::table::ModelKind::Prbm => "PRBM",
            dttm_core::table::ModelKind::Beam => "beam",
        };
        let ret = match &f.return_path {
            Some(r) => format!(
                "; return path: points of no return {:.3} / {:.3} um in from down / up",
                r.unstable_low_um, r.unstable_high_um
            ),
            None => String::new(),
        };
        let dynamics = match &f.dynamics {
            Some(d) => format!(
                "dynamics {} ng, longest period {:.2} us",
                d.mass_ng, d.max_period_us
            ),
            None => "no dynamics (no period refused for its length)".into(),
        };
        let open = if self.ctrl_cfg.mode == Mode::OpenLoop {
            let cannot: Vec<String> = f
                .windows
                .iter()
                .map(|w| (w.from, w.to, f.open_loop_verdict(w.from, w.to)))
                .filter(|(_, _, v)| !v.can_work())
                .map(|(from, to, v)| match v {
                    OpenLoopVerdict::CarriedThrough => {
                        format!("{from} -> {to} (carried through {to})")
                    }
                    v => format!("{from} -> {to} ({v})"),
                })
                .collect();
            match (&f.dynamics, cannot.is_empty()) {
                (None, _) => "; open loop unverified (no dynamics, no verdicts)".to_string(),
                (Some(_), true) => String::new(),
                (Some(_), false) => format!("; open loop refuses {}", cannot.join(", ")),
            }
        } else {
            String::new()
        };
        format!(
            "firmware: tables of \"{}\" ({model} model, fingerprint {:016x}); stable {:.3} / {:.3} / {:.3} um, unstable {:.3} / {:.3} um{ret}; {dynamics}; {} loop, control period {} us{open}",
            f.name,
            f.fingerprint,
            e.down_um,
            e.center_um,
            e.up_um,
            e.unstable_low_um,
            e.unstable_high_um,
            match self.ctrl_cfg.mode {
                Mode::ClosedLoop => "closed",
                Mode::OpenLoop => "open",
            },
            self.ctrl_cfg.period_us,
        )
    }

    /// Simulated time, us.
    pub fn now_us(&self) -> u64 {
        self.now_us
    }

    /// The shuttle's position, um.
    pub fn x_um(&self) -> f64 {
        self.plant.state.x_um
    }

    /// The basin the shuttle is in (of the simulated device), on the branch its parts are
    /// on: for a device whose parts snap, between the two paths' points of no return a
    /// shuttle come in from an outer state belongs to that state, one come out from
    /// center to center ([`crate::hysteresis::classify_on_branch`]).
    pub fn true_state(&self) -> State {
        let x = self.plant.state.x_um;
        let on = self.plant.curve.path_at(x);
        crate::hysteresis::classify_on_branch(&self.truth, on, x)
    }

    /// The controller.
    pub fn controller(&self) -> &Controller {
        &self.ctrl
    }

    /// The actuator model (its command counters tell whether the controller ever asked
    /// beyond the limits).
    pub fn actuator(&self) -> &CombDriveModel {
        &self.actuator
    }

    /// The sensor model.
    pub fn sensor(&self) -> &CapacitiveSensor {
        &self.sensor
    }

    /// The plant (with its solver-fallback counters).
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The trace so far (empty unless `record_trace`).
    pub fn trace(&self) -> &[TracePoint] {
        &self.trace
    }

    /// The faults of [`SimConfig::faults`] that have not started so far: one at an
    /// absolute time the run has not reached, one in a switch that has not started (or
    /// at an offset its switch, and the run, ended before).
    pub fn faults_not_started(&self) -> Vec<FaultSpec> {
        let mut out: Vec<FaultSpec> = self
            .schedule
            .iter()
            .filter(|s| !s.started)
            .map(|s| s.spec)
            .collect();
        for spec in &self.cfg.faults {
            if let FaultTime::InSwitch { index, .. } = spec.at {
                if index >= self.switch_index {
                    out.push(*spec);
                }
            }
        }
        out
    }

    fn schedule_fault(&mut self, spec: FaultSpec, start_us: f64) {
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

    fn trace_state(&self) -> TraceState {
        if !self.powered {
            return TraceState::Off;
        }
        match self.ctrl.state() {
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
            if s.started && !s.ended && s.end_us < t + dt {
                self.schedule[i].ended = true;
                match s.spec.kind {
                    FaultKind::Stuck => self.plant.stuck = false,
                    FaultKind::DeadActuator => self.actuator.dead = false,
                    FaultKind::SensorDropout => self.sensor.forced_dropout = false,
                    // Power returns at the next control step (see `restart`).
                    FaultKind::PowerLoss | FaultKind::Shock => {}
                }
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
    fn integrate_period(&mut self, tally: &mut Tally) {
        let dt = self.cfg.dt_us;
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
            if peak > tally.peak_force_un {
                tally.peak_force_un = peak;
            }
            let x_before = self.plant.state.x_um;
            let f_mid_act = f[1];
            if shaking {
                f[0] += self.disturbance_un(t);
                f[1] += self.disturbance_un(t + 0.5 * dt);
                f[2] += self.disturbance_un(t + dt);
            }
            self.plant.step(dt, f);
            tally.work_pj += f_mid_act * (self.plant.state.x_um - x_before);
        }
        self.now_us += period;
    }

    fn record(&mut self) {
        if self.cfg.record_trace {
            let p = TracePoint {
                t_us: self.now_us as f64,
                x_um: self.plant.state.x_um,
                force_un: self.actuator.force_un(),
                command_un: if self.powered {
                    self.actuator.last_command_un
                } else {
                    0.0
                },
                state: self.trace_state(),
                sensor_um: self.last_reading.take(),
                switch: self.in_switch,
            };
            self.trace.push(p);
        }
        self.last_reading = None;
    }

    /// One control step (when powered).
    fn firmware_step(&mut self) -> Outputs {
        self.sensor.truth_um = self.plant.state.x_um;
        let mut seen = Seen {
            sensor: &mut self.sensor,
            reading: None,
        };
        let sensor = match self.ctrl_cfg.mode {
            Mode::ClosedLoop => Some(&mut seen),
            Mode::OpenLoop => None,
        };
        let out = control_step(&mut self.ctrl, &mut self.actuator, sensor, self.now_us);
        self.last_reading = seen.reading;
        out
    }

    /// Power is back: the firmware boots, builds a new controller (it remembers only
    /// `believed`, the last state its journal holds) and re-commands `target`.
    fn restart(&mut self, believed: State, target: State) -> Result<(), Fault> {
        self.powered = true;
        self.actuator.powered = true;
        self.restart_at_us = None;
        let _ = ForceActuator::set_force_un(&mut self.actuator, 0.0);
        // The configuration was accepted at start-up; it is the same now.
        self.ctrl = Controller::new(self.cfg.firmware, self.ctrl_cfg, believed)
            .expect("the configuration was accepted before");
        self.ctrl
            .command(target, self.now_us)
            .map_err(Fault::Command)
    }

    /// Lets the simulation run idle for `us` (controller stepped, no command).
    pub fn idle(&mut self, us: u64) {
        let mut tally = Tally::default();
        let end = self.now_us + us;
        while self.now_us < end {
            if self.powered {
                self.firmware_step();
                while self.ctrl.pop_event().is_some() {}
            } else if self.restart_at_us.is_some_and(|t| t <= self.now_us as f64) {
                self.powered = true;
                self.actuator.powered = true;
                self.restart_at_us = None;
                let believed = self.ctrl.known_state().unwrap_or(State::Center);
                self.ctrl = Controller::new(self.cfg.firmware, self.ctrl_cfg, believed)
                    .expect("the configuration was accepted before");
            }
            self.record();
            self.integrate_period(&mut tally);
        }
    }

    /// Commands `target` and runs until the controller reports (or the watchdog ends it).
    pub fn switch_to(&mut self, target: State) -> SwitchOutcome {
        let index = self.switch_index;
        self.switch_index += 1;
        self.in_switch = Some(index);
        let start = self.now_us;
        for spec in self.cfg.faults.clone() {
            if let FaultTime::InSwitch {
                index: i,
                offset_us,
            } = spec.at
            {
                if i == index {
                    self.schedule_fault(spec, start as f64 + offset_us);
                }
            }
        }
        self.pending_faults.clear();
        let from = self.true_state();
        let believed = self.ctrl.known_state().unwrap_or(from);
        let mut tally = Tally::default();
        let mut peak_command: f64 = 0.0;
        let mut tries = 1u32;
        let mut restarts = 0u32;
        let mut verified_event = false;
        let mut verified_x_um = None;
        let mut events = Vec::new();
        let t = &self.truth;
        let mut watch = crate::releases::ReleaseWatch::new([t.down_um, t.center_um, t.up_um]);
        let snaps_before = (self.plant.snaps, self.plant.snap_released_pj);
        let mut reported: Option<Result<State, Fault>> = None;
        if !self.powered {
            // Still off from a power loss before this switch: wait for power.
        } else if let Err(e) = self.ctrl.command(target, self.now_us) {
            reported = Some(Err(Fault::Command(e)));
        }
        while reported.is_none() {
            if self.now_us - start > self.cfg.max_switch_us {
                break;
            }
            if !self.powered && self.restart_at_us.is_some_and(|t| t <= self.now_us as f64) {
                restarts += 1;
                if let Err(f) = self.restart(believed, target) {
                    reported = Some(Err(f));
                    break;
                }
            }
            if self.powered {
                let out = self.firmware_step();
                peak_command = peak_command.max(f64::from(out.force_un).abs());
                watch.period(self.plant.state.x_um);
                while let Some(ev) = self.ctrl.pop_event() {
                    events.push(ev);
                    watch.event(&ev, self.plant.state.x_um, self.true_state());
                    match ev {
                        Event::Retry { .. } => tries += 1,
                        Event::Verified { x_um, .. } => {
                            verified_event = true;
                            verified_x_um = Some(x_um);
                        }
                        _ => {}
                    }
                }
                if let Some(done) = out.done {
                    reported = Some(done);
                }
            }
            self.record();
            if reported.is_some() {
                break;
            }
            self.integrate_period(&mut tally);
        }
        if reported.is_none() && self.powered {
            // The watchdog: end the switch the way a supervisor would.
            self.ctrl.abort(Fault::ClockStalled, self.now_us);
            let _ = ForceActuator::set_force_un(&mut self.actuator, 0.0);
        }
        let actual = self.true_state();
        let verdict = match reported {
            None => Verdict::Timeout,
            Some(Err(Fault::Command(CommandError::OpenLoopCannot { .. }))) => Verdict::Refused,
            Some(Err(_)) => Verdict::FaultReported,
            Some(Ok(s)) if s != actual => Verdict::Wrong,
            Some(Ok(s)) if s != target => Verdict::Missed,
            Some(Ok(_)) if verified_event && self.ctrl_cfg.mode == Mode::ClosedLoop => {
                Verdict::Verified
            }
            Some(Ok(_)) if self.ctrl_cfg.mode == Mode::ClosedLoop => Verdict::Verified,
            Some(Ok(_)) => Verdict::Reached,
        };
        self.in_switch = None;
        SwitchOutcome {
            index,
            from,
            to: target,
            reported,
            actual,
            actual_x_um: self.plant.state.x_um,
            verdict,
            start_us: start,
            duration_us: self.now_us - start,
            peak_force_un: tally.peak_force_un,
            peak_command_un: peak_command,
            actuator_work_pj: tally.work_pj,
            tries,
            faults: std::mem::take(&mut self.pending_faults),
            restarts,
            verified_x_um,
            events,
            releases: watch.finish(),
            snaps: (
                self.plant.snaps - snaps_before.0,
                self.plant.snap_released_pj - snaps_before.1,
            ),
        }
    }

    /// Puts the shuttle at rest on the simulated device's stable point of `s`, releases
    /// the actuator and tells the controller it rests there (as after a verified switch),
    /// so that the next switch measures one transition alone. Ends any running switch.
    pub fn place_at_rest(&mut self, s: State) {
        let x = match s {
            State::Down => self.truth.down_um,
            State::Center => self.truth.center_um,
            State::Up => self.truth.up_um,
        };
        self.plant.place_at_rest(x);
        let _ = ForceActuator::set_force_un(&mut self.actuator, 0.0);
        self.ctrl.reset(s);
        while self.ctrl.pop_event().is_some() {}
    }

    /// Switches to each target in turn, idling `gap_us` between switches. After a
    /// refused switch the run goes on from where the shuttle really is (a later target
    /// may then be where it already rests: a switch that moves nothing).
    pub fn run_sequence(&mut self, targets: &[State]) -> Vec<SwitchOutcome> {
        let mut out = Vec::with_capacity(targets.len());
        for (i, &t) in targets.iter().enumerate() {
            if i > 0 && self.cfg.gap_us > 0 {
                self.idle(self.cfg.gap_us);
            }
            out.push(self.switch_to(t));
        }
        out
    }
}

/// `n` random targets: each one of the two states other than the one before it
/// (starting from `start`), from `seed`.
pub fn random_targets(n: usize, seed: u64, start: State) -> Vec<State> {
    let mut r = Rng::fork(seed, 0x7a26e7);
    let mut cur = start;
    (0..n)
        .map(|_| {
            let others: Vec<State> = State::ALL.iter().copied().filter(|&s| s != cur).collect();
            cur = others[r.below(2) as usize];
            cur
        })
        .collect()
}

/// Totals over a run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Summary {
    /// Switches.
    pub switches: usize,
    /// Verified (closed loop) or reached (open loop) and claimed.
    pub successes: usize,
    /// Of which verified by the controller's sensor.
    pub verified: usize,
    /// Faults reported.
    pub faults: usize,
    /// Honest misses.
    pub missed: usize,
    /// False claims.
    pub wrong: usize,
    /// Watchdog timeouts.
    pub timeouts: usize,
    /// Commands refused before they started (open loop: a leg the table says it cannot
    /// make).
    pub refused: usize,
    /// The legs those refusals named, each once, in the order first refused: (from, to,
    /// why).
    pub refused_legs: Vec<(State, State, OpenLoopVerdict)>,
    /// Switches whose target was where the shuttle already was at their start (after a
    /// switch that did not go where asked, e.g. a refused one): a success among them
    /// moved nothing.
    pub already_there: usize,

    /// Simulated time, us.
    pub total_us: u64,
    /// Actuator work, pJ.
    pub work_pj: f64,
    /// Largest actuator force, uN.
    pub peak_force_un: f64,
    /// Mean switch duration of the successful switches, us.
    pub mean_success_us: f64,
}

impl Summary {
    /// The totals of `outcomes`.
    pub fn of(outcomes: &[SwitchOutcome]) -> Summary {
        let mut s = Summary {
            switches: outcomes.len(),
            ..Summary::default()
        };
        let mut dur = 0u64;
        for o in outcomes {
            match o.verdict {
                Verdict::Verified => s.verified += 1,
                Verdict::Reached => {}
                Verdict::FaultReported => s.faults += 1,
                Verdict::Missed => s.missed += 1,
                Verdict::Wrong => s.wrong += 1,
                Verdict::Timeout => s.timeouts += 1,
                Verdict::Refused => s.refused += 1,
            }
            if let Some(Err(Fault::Command(CommandError::OpenLoopCannot { from, to, why }))) =
                o.reported
            {
                if !s.refused_legs.contains(&(from, to, why)) {
                    s.refused_legs.push((from, to, why));
                }
            }
            if o.from == o.to {
                s.already_there += 1;
            }

            if o.verdict.is_success() {
                s.successes += 1;
                dur += o.duration_us;
            }
            s.total_us += o.duration_us;
            s.work_pj += o.actuator_work_pj;
            s.peak_force_un = s.peak_force_un.max(o.peak_force_un);
        }
        if s.successes > 0 {
            s.mean_success_us = dur as f64 / s.successes as f64;
        }
        s
    }

    /// Successes / switches (1 for no switch).
    pub fn success_rate(&self) -> f64 {
        if self.switches == 0 {
            1.0
        } else {
            self.successes as f64 / self.switches as f64
        }
    }
}

/// The firmware tables of `design`, made at run time by the builder a firmware build
/// script's generator prints (`dttm_tables::table::build`: the loading path, the return path of a design
/// whose parts snap, the dynamics of its `[dynamics]`), and kept for the rest of the
/// process (the controller holds `&'static` tables). Made once per design.
pub fn firmware_table_for(design: &Design) -> Result<&'static DeviceTable, String> {
    firmware_table_with(design, None)
}

/// As [`firmware_table_for`], with the robust windows of `robust` beside the nominal
/// curve (as `dttm table --robust` emits them). Made once per design and provenance.
pub fn firmware_table_with(
    design: &Design,
    robust: Option<&dttm_tables::codegen::RobustSpec>,
) -> Result<&'static DeviceTable, String> {
    use std::sync::{Mutex, OnceLock};
    type Made = Mutex<Vec<(String, String, &'static DeviceTable)>>;
    static MADE: OnceLock<Made> = OnceLock::new();
    // Keyed by the whole design as its file would say it: the fingerprint leaves out the
    // model, the name and `[dynamics]`, and each of them changes the table (the model its
    // curve, the name its `name`, the dynamics its period limit).
    let key = design.to_toml();
    let prov = robust.map(|r| r.provenance.clone()).unwrap_or_default();
    let made = MADE.get_or_init(|| Mutex::new(Vec::new()));
    if let Some((_, _, t)) = made
        .lock()
        .expect("table list")
        .iter()
        .find(|(k, p, _)| *k == key && *p == prov)
    {
        return Ok(t);
    }
    let opts = dttm_tables::table::TableOptions {
        robust: robust.cloned(),
        ..dttm_tables::table::TableOptions::default()
    };
    let built = dttm_tables::table::build(design, &opts).map_err(|e| e.to_string())?;
    let t: &'static DeviceTable = built.leak();
    made.lock().expect("table list").push((key, prov, t));
    Ok(t)
}

/// The robust windows of the simulator's own population ([`Variation::population`]: the
/// corners of `tolerances` and `samples` uniform draws from `seed`), in *commanded*
/// force: each device's windows divided by its comb-drive gain (the same draws make its
/// comb gap and finger thickness, so a command `f` puts `gain * f` on that shuttle). The
/// force curves are analysed by the same coarse-grid analysis as `dttm variation`, and
/// intersected by `dttm_tables::explore::variation::robust_windows`.
pub fn robust_spec_for(
    nominal: &Design,
    tolerances: crate::variation::Tolerances,
    samples: usize,
    seed: u64,
) -> Result<dttm_tables::codegen::RobustSpec, String> {
    use dttm_tables::analysis::{analyse_on_grid, default_range_um, COARSE_GRID_STEP_UM};
    use dttm_tables::force_model::Model;
    use dttm_tables::model::{PartName, SolveError};
    let population = Variation::population(tolerances, samples, seed);
    // A device the solver fails on (or an invalid draw) is kept and counted as failed,
    // as `dttm variation` does: the windows then hold for the solved devices only.
    let outcomes: Vec<_> = population
        .iter()
        .map(|v| {
            let inst = v.apply(nominal).map_err(|reason| SolveError {
                x_um: 0.0,
                part: PartName::Upper,
                reason,
            })?;
            let device = Model::new(&inst.design);
            let mut a = analyse_on_grid(&device, default_range_um(&device), COARSE_GRID_STEP_UM)?;
            if let Some(t) = a.tristable.as_mut() {
                for e in [
                    &mut t.max_down_low,
                    &mut t.min_low_center,
                    &mut t.max_center_high,
                    &mut t.min_high_up,
                ] {
                    e.force_un /= inst.comb_gain;
                }
            }
            Ok(a)
        })
        .collect();
    let windows = dttm_tables::explore::variation::robust_windows(outcomes.iter());
    Ok(dttm_tables::codegen::RobustSpec {
        windows,
        provenance: format!(
            "dttm-sim population: the 8 corners and {samples} uniform draws (seed {seed}) within over-etch +/-{} um, E +/-{} GPa, film thickness +/-{} um (one draw per die), windows divided by each device's comb-drive gain",
            tolerances.over_etch_um, tolerances.youngs_modulus_gpa, tolerances.thickness_um
        ),
    })
}

/// Shared table handle (for callers that want to pre-build a device's table), under the
/// model the design's `[model] kind` names.
pub fn shared_table(design: &Design) -> Result<Arc<DenseForceTable>, SimError> {
    DenseForceTable::shared(design).map_err(|e| SimError::Solve(e.to_string()))
}
