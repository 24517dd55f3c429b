//! What a simulation is made of ([`SimConfig`]), where the plant's mass and damping come
//! from ([`plant_dynamics`]), and why a simulation could not be set up ([`SimError`]).

use crate::actuator::ActuatorParams;
use crate::fault::FaultSpec;
use crate::plant::{PlantParams, DEFAULT_DT_US};
use crate::sensor::SensorParams;
use crate::variation::Variation;
use dttm_core::controller::{ActuatorLimits, ControllerConfig, Mode};
use dttm_core::table::DeviceTable;
use dttm_tables::design::{Damping, Design, ModelKind};
use dttm_tables::force_model::{CurvePoint as _, ForceModel, Model};
use std::fmt;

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
