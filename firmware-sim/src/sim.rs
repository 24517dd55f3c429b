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
//! ([`plant_dynamics`]), else from [`SimConfig::plant`].
//!
//! A switch is dttm-core's one drive loop ([`dttm_core::drive::switch`]) over the
//! simulated hardware (`bench`): read the sensor, step the controller, command the
//! force, integrate a period, as the firmware does through dttm-core's `ForceActuator`
//! and `PositionSensor` traits. It differs from `dttm_core::hardware::switch_to` in one
//! way: a sensor error is a missing reading (the controller's staleness check decides),
//! not an immediate fault. The parts: `config` (what a run is made of), `outcome` (what a
//! switch gives back), `bench` (the simulated hardware and its faults), `summary` (the
//! totals), `commission` (commissioning the device before it switches,
//! [`Simulation::commission`]).

mod bench;
mod commission;
mod config;
mod outcome;
mod summary;

pub use commission::{CommissionFailure, Commissioning, Figure};
pub use config::{plant_dynamics, DynamicsSource, PlantDynamics, SimConfig, SimError};
pub use outcome::{SwitchOutcome, TracePoint, TraceState, Verdict};
pub use summary::Summary;

use crate::actuator::CombDriveModel;
use crate::fault::{FaultSpec, FaultTime};
use crate::force_table::{DenseForceTable, DeviceCurve};
use crate::plant::Plant;
use crate::rng::Rng;
use crate::sensor::CapacitiveSensor;
use crate::variation::{DeviceInstance, Variation};
use bench::{Bench, SwitchRun};
use dttm_core::controller::{Controller, ControllerConfig, Mode};
use dttm_core::drive::{self, Ended};
use dttm_core::hardware::ForceActuator;
use dttm_core::table::{DeviceTable, OpenLoopVerdict, State};
use dttm_tables::analysis::Tristable;
use dttm_tables::design::Design;
use std::sync::Arc;

/// A running simulation.
pub struct Simulation {
    cfg: SimConfig,
    ctrl_cfg: ControllerConfig,
    instance: DeviceInstance,
    dynamics: PlantDynamics,
    ctrl: Controller,
    bench: Bench,
    switch_index: usize,
}

/// Refuses an integration step or control period the simulation cannot run.
fn check_steps(dt_us: f64, period: u32) -> Result<(), SimError> {
    if !(dt_us > 0.0 && dt_us.is_finite()) {
        return Err(SimError::Settings(format!(
            "the integration step ({dt_us} us) must be positive"
        )));
    }
    if period == 0 {
        return Err(SimError::Settings(
            "the control period (0 us) must be positive".into(),
        ));
    }
    let steps = f64::from(period) / dt_us;
    if (steps - steps.round()).abs() > 1e-9 {
        return Err(SimError::Settings(format!(
            "the control period ({period} us) must be a whole number of integration steps ({dt_us} us)"
        )));
    }
    Ok(())
}

/// The drawn device, its table's truth and the plant on it.
fn device_plant(
    cfg: &SimConfig,
) -> Result<(DeviceInstance, Tristable, PlantDynamics, Plant), SimError> {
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
    Ok((instance, truth, dynamics, plant))
}

impl Simulation {
    /// Draws the device around the device design, solves its table with the device's
    /// model (shared between runs of the same device), takes its truth from that model's
    /// analysis, builds the controller on the firmware's table, and puts the shuttle at
    /// rest at center.
    pub fn new(cfg: SimConfig) -> Result<Simulation, SimError> {
        let ctrl_cfg = cfg.controller_config();
        let period = ctrl_cfg.period_us;
        check_steps(cfg.dt_us, period)?;
        let (instance, truth, dynamics, plant) = device_plant(&cfg)?;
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
        let mut bench = Bench::new(
            cfg.firmware,
            ctrl_cfg,
            cfg.dt_us,
            cfg.record_trace,
            truth,
            plant,
            actuator,
            sensor,
        );
        for spec in &cfg.faults {
            if let FaultTime::AtUs(t) = spec.at {
                bench.schedule_fault(*spec, t);
            }
        }
        Ok(Simulation {
            cfg,
            ctrl_cfg,
            instance,
            dynamics,
            ctrl,
            bench,
            switch_index: 0,
        })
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
        &self.bench.truth
    }

    /// The plant's mass and damping (before the draw's mass scale) and where they came
    /// from.
    pub fn dynamics(&self) -> &PlantDynamics {
        &self.dynamics
    }

    /// One line on the simulated device: design, model, stable and unstable points (its
    /// own analysis), mass, damping and Q at its center, and the table behind it.
    pub fn plant_summary(&self) -> String {
        let t = &self.bench.truth;
        let p = &self.bench.plant.params;
        let table = self.bench.plant.curve.table();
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
        self.bench.now_us
    }

    /// The shuttle's position, um.
    pub fn x_um(&self) -> f64 {
        self.bench.plant.state.x_um
    }

    /// The basin the shuttle is in (of the simulated device), on the branch its parts are
    /// on: for a device whose parts snap, between the two paths' points of no return a
    /// shuttle come in from an outer state belongs to that state, one come out from
    /// center to center ([`crate::hysteresis::classify_on_branch`]).
    pub fn true_state(&self) -> State {
        self.bench.true_state()
    }

    /// The controller.
    pub fn controller(&self) -> &Controller {
        &self.ctrl
    }

    /// The actuator model (its command counters tell whether the controller ever asked
    /// beyond the limits).
    pub fn actuator(&self) -> &CombDriveModel {
        &self.bench.actuator
    }

    /// The sensor model.
    pub fn sensor(&self) -> &CapacitiveSensor {
        &self.bench.sensor
    }

    /// The plant (with its solver-fallback counters).
    pub fn plant(&self) -> &Plant {
        &self.bench.plant
    }

    /// The trace so far (empty unless `record_trace`).
    pub fn trace(&self) -> &[TracePoint] {
        &self.bench.trace
    }

    /// The faults of [`SimConfig::faults`] that have not started so far: one at an
    /// absolute time the run has not reached, one in a switch that has not started (or
    /// at an offset its switch, and the run, ended before).
    pub fn faults_not_started(&self) -> Vec<FaultSpec> {
        let mut out: Vec<FaultSpec> = self
            .bench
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

    /// Lets the simulation run idle for `us` (controller stepped, no command).
    pub fn idle(&mut self, us: u64) {
        let end = self.bench.now_us + us;
        let mut run = SwitchRun::new(&mut self.bench, State::Center);
        while run.bench.now_us < end {
            if run.bench.powered {
                let now = run.bench.now_us;
                let _ = drive::step(&mut self.ctrl, &mut run, now);
                while self.ctrl.pop_event().is_some() {}
            } else if run.bench.power_due() {
                let believed = self.ctrl.known_state().unwrap_or(State::Center);
                self.ctrl = run.bench.reboot(believed);
            }
            run.bench.record(&self.ctrl);
            run.bench.integrate_period(&mut run.work);
        }
    }

    /// Commands `target` and runs until the controller reports (or the watchdog ends it).
    pub fn switch_to(&mut self, target: State) -> SwitchOutcome {
        let index = self.switch_index;
        self.switch_index += 1;
        self.bench.in_switch = Some(index);
        let start = self.bench.now_us;
        for spec in &self.cfg.faults {
            if let FaultTime::InSwitch {
                index: i,
                offset_us,
            } = spec.at
            {
                if i == index {
                    self.bench.schedule_fault(*spec, start as f64 + offset_us);
                }
            }
        }
        self.bench.pending_faults.clear();
        let from = self.bench.true_state();
        let believed = self.ctrl.known_state().unwrap_or(from);
        let snaps_before = (self.bench.plant.snaps, self.bench.plant.snap_released_pj);
        let mut run = SwitchRun::new(&mut self.bench, believed);
        let ended = drive::switch(&mut self.ctrl, &mut run, target, self.cfg.max_switch_us);
        let SwitchRun {
            work,
            peak_command_un,
            tries,
            restarts,
            verified_x_um,
            events,
            watch,
            ..
        } = run;
        let b = &mut self.bench;
        let actual = b.true_state();
        let verdict = Verdict::judge(ended, target, Some(actual), self.ctrl_cfg.mode);
        b.in_switch = None;
        SwitchOutcome {
            index,
            from,
            to: target,
            reported: match ended {
                Ended::Reported(r) => Some(r),
                Ended::Timeout | Ended::PlantFailed(_) => None,
            },
            actual,
            actual_x_um: b.plant.state.x_um,
            verdict,
            start_us: start,
            duration_us: b.now_us - start,
            peak_force_un: work.peak_force_un,
            peak_command_un,
            actuator_work_pj: work.work_pj,
            tries,
            faults: std::mem::take(&mut b.pending_faults),
            restarts,
            verified_x_um,
            events,
            releases: watch.finish(),
            snaps: (
                b.plant.snaps - snaps_before.0,
                b.plant.snap_released_pj - snaps_before.1,
            ),
        }
    }

    /// Puts the shuttle at rest on the simulated device's stable point of `s`, releases
    /// the actuator and tells the controller it rests there (as after a verified switch),
    /// so that the next switch measures one transition alone. Ends any running switch.
    pub fn place_at_rest(&mut self, s: State) {
        let t = &self.bench.truth;
        let x = match s {
            State::Down => t.down_um,
            State::Center => t.center_um,
            State::Up => t.up_um,
        };
        self.bench.plant.place_at_rest(x);
        let _ = ForceActuator::set_force_un(&mut self.bench.actuator, 0.0);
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
    let t: &'static DeviceTable = built.table;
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
    let population = Variation::population(tolerances.clone(), samples, seed);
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
            "dttm-sim population: the corners and {samples} draws (seed {seed}) within {} (one draw per die), windows divided by each device's comb-drive gain",
            crate::variation::describe_tolerances(&tolerances)
        ),
    })
}

/// Shared table handle (for callers that want to pre-build a device's table), under the
/// model the design's `[model] kind` names.
pub fn shared_table(design: &Design) -> Result<Arc<DenseForceTable>, SimError> {
    DenseForceTable::shared(design).map_err(|e| SimError::Solve(e.to_string()))
}
