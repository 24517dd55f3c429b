//! Commissioning the simulated device before it switches ([`Simulation::commission`]):
//! dttm-core's [`Commissioner`] stepped every control period through the simulator's
//! comb drives and capacitive sensor, as a firmware would run it, and the controller then
//! calibrated from what it measured ([`Controller::calibrate_from`]).
//!
//! What it measured is set beside the plant's truth ([`Commissioning::figures`]): the
//! stable points and the points of no return from the plant's own analysis, the
//! thresholds as *commanded* forces (the plant's extremes divided by the device's
//! comb-drive gain: the commissioner knows only what it commands), the stiffness as the
//! secant the commissioning measures (the step force over the span between the plant's
//! rests under the stiffness step either way, in commanded force).
//! The record is in the sensor's frame: a sensor offset moves every position by it.
//!
//! [`Controller::calibrate_from`]: dttm_core::controller::Controller::calibrate_from

use super::{SimError, Simulation};
use crate::sim::bench::Work;
use dttm_core::commissioning::{
    CommissionConfig, CommissionError, Commissioned, Commissioner, Record, LEGS,
};
use dttm_core::controller::Reading;
use dttm_core::hardware::ForceActuator;
use dttm_core::table::State;

/// One measured figure beside the plant's truth.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// What it is, with its unit.
    pub name: String,
    /// What the commissioning measured.
    pub measured: f64,
    /// The plant's own value.
    pub truth: f64,
}

impl Figure {
    /// measured - truth.
    pub fn difference(&self) -> f64 {
        self.measured - self.truth
    }

    /// The difference as a fraction of |truth| (NaN for a zero truth).
    pub fn relative(&self) -> f64 {
        if self.truth == 0.0 {
            f64::NAN
        } else {
            self.difference() / self.truth.abs()
        }
    }
}

/// A finished commissioning of the simulated device.
#[derive(Debug, Clone, Copy)]
pub struct Commissioning {
    /// What was measured (also `commissioned.record()`).
    pub record: Record,
    /// The record and the table made from it, which the controller now switches by.
    pub commissioned: &'static Commissioned,
    /// The simulated time it took, us (from its first step to its last).
    pub duration_us: u64,
    /// The simulation's clock when it ended, us.
    pub ended_at_us: u64,
}

/// Why the simulated device was not commissioned.
#[derive(Debug, Clone, PartialEq)]
pub enum CommissionFailure {
    /// The commissioner refused the device ([`CommissionError`]).
    Refused(CommissionError),
    /// The controller refused the measured device (its configuration does not suit it).
    Controller(String),
}

impl std::fmt::Display for CommissionFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CommissionFailure::Refused(e) => write!(f, "the commissioning refused the device: {e}"),
            CommissionFailure::Controller(e) => {
                write!(f, "the controller refused the measured device: {e}")
            }
        }
    }
}

fn leg_word(from: State, to: State) -> String {
    format!("{from} -> {to}")
}

impl Simulation {
    /// The commissioning's configuration for this simulation: dttm-core's defaults for
    /// the firmware's tables and the controller's actuator limits, at the controller's
    /// control period.
    pub fn commission_config(&self) -> CommissionConfig {
        let limits = self.ctrl_cfg.limits;
        CommissionConfig {
            period_us: self.ctrl_cfg.period_us,
            pulse_us: 2 * self.ctrl_cfg.period_us,
            ..CommissionConfig::default_for(self.cfg.firmware, limits)
        }
    }

    /// Commissions the simulated device, from where it rests, through the simulator's
    /// drives and sensor (a sensor error is a missing reading; an actuator that refuses
    /// a command is reported to the commissioner as an actuator fault), then calibrates
    /// the controller from the record ([`dttm_core::controller::Controller::calibrate_from`];
    /// a controller rebuilt after a power loss takes it again). The plant's clock runs on:
    /// faults due at absolute times happen during it too. Not traced.
    ///
    /// `Err(SimError)` only for a run that cannot commission at all (open loop: no
    /// sensor); a device that the commissioning or the controller refuses is
    /// `Ok(Err(..))`.
    pub fn commission(&mut self) -> Result<Result<Commissioning, CommissionFailure>, SimError> {
        if self.ctrl_cfg.mode != dttm_core::controller::Mode::ClosedLoop {
            return Err(SimError::Settings(
                "commissioning needs the position sensor: closed loop only".into(),
            ));
        }
        let cfg = self.commission_config();
        let table = self.cfg.firmware;
        let mut c = Commissioner::new(table, cfg);
        let b = &mut self.bench;
        let start = b.now_us;
        let mut work = Work::default();
        // The commissioner ends itself within `max_duration_us`; this is a guard only.
        let limit = start + u64::from(cfg.max_duration_us) + 1_000_000;
        let done = loop {
            let now = b.now_us;
            b.sensor.truth_um = b.plant.state.x_um;
            let reading = if b.powered {
                b.sensor
                    .read_um()
                    .ok()
                    .map(|x_um| Reading { x_um, at_us: now })
            } else {
                None
            };
            let out = c.step(now, reading);
            if let Some(done) = out.done {
                let _ = ForceActuator::set_force_un(&mut b.actuator, 0.0);
                break done;
            }
            if ForceActuator::set_force_un(&mut b.actuator, out.force_un).is_err() {
                c.actuator_fault();
            }
            b.integrate_period(&mut work);
            if b.now_us > limit {
                break Err(CommissionError::Timeout);
            }
        };
        let ended = b.now_us;
        let record = match done {
            Ok(r) => r,
            Err(e) => return Ok(Err(CommissionFailure::Refused(e))),
        };
        let commissioned = match Commissioned::new(record, table) {
            Ok(c) => &*Box::leak(Box::new(c)),
            Err(e) => return Ok(Err(CommissionFailure::Refused(e))),
        };
        if let Err(e) = self.ctrl.calibrate_from(commissioned) {
            return Ok(Err(CommissionFailure::Controller(e.to_string())));
        }
        self.bench.commissioned = Some(commissioned);
        Ok(Ok(Commissioning {
            record,
            commissioned,
            duration_us: ended - start,
            ended_at_us: ended,
        }))
    }

    /// What `record` measured beside this plant's truth: stable points (um), stiffness
    /// at each (uN/um; the truth the same secant of the plant's curve, between its rests
    /// under the commissioning's stiffness step either way), each leg's static threshold
    /// (commanded uN: the plant's extreme over its comb gain) and point of no return (um;
    /// the truth the plant's unstable point on the leg's path).
    pub fn figures(&self, record: &Record) -> Vec<Figure> {
        let t = &self.bench.truth;
        let gain = self.instance.comb_gain;
        let curve = self.bench.plant.curve.table();
        let force = |x: f64| curve.lookup(x).map_or(f64::NAN, |c| c.force_un);
        // The secant the commissioning measures: the plant's rests under the stiffness
        // step either way (the step times the comb gain on the shuttle).
        let step = f64::from(self.commission_config().stiffness_step_un);
        let k = |x: f64| {
            let f = gain * step;
            match (rest_under(&force, x, f), rest_under(&force, x, -f)) {
                (Some(hi), Some(lo)) if hi > lo => 2.0 * step / (hi - lo),
                _ => f64::NAN,
            }
        };
        let mut out = Vec::new();
        for s in State::ALL {
            out.push(Figure {
                name: format!("stable {s} (um)"),
                measured: f64::from(record.stable_um.get(s)),
                truth: t.position_um(s),
            });
        }
        for s in State::ALL {
            out.push(Figure {
                name: format!("stiffness {s} (uN/um)"),
                measured: f64::from(record.stiffness_un_per_um.get(s)),
                truth: k(t.position_um(s)),
            });
        }
        for (from, to) in LEGS {
            let thr = match (from, to) {
                (State::Center, State::Up) => t.max_center_high.force_un,
                (State::Center, State::Down) => t.min_low_center.force_un,
                (State::Up, State::Center) => t.min_high_up.force_un,
                _ => t.max_down_low.force_un,
            };
            out.push(Figure {
                name: format!("threshold {} (uN)", leg_word(from, to)),
                measured: record
                    .threshold_un
                    .get(from, to)
                    .map_or(f64::NAN, f64::from),
                truth: thr / gain,
            });
        }
        for (from, to) in LEGS {
            let pnr = match (from, to) {
                (State::Center, State::Up) => t.unstable_high_um,
                (State::Center, State::Down) => t.unstable_low_um,
                (State::Up, State::Center) => t.return_unstable_high_um,
                _ => t.return_unstable_low_um,
            };
            out.push(Figure {
                name: format!("point of no return {} (um)", leg_word(from, to)),
                measured: record
                    .point_of_no_return_um
                    .get(from, to)
                    .map_or(f64::NAN, f64::from),
                truth: pnr,
            });
        }
        out
    }
}

/// Where the shuttle rests under the constant force `f` near the stable point `x0`: the
/// first crossing of `force(x) = f` from `x0` in the direction of `f` (0.01 um steps, then
/// bisection), within 10 um.
fn rest_under(force: &impl Fn(f64) -> f64, x0: f64, f: f64) -> Option<f64> {
    let dir = f.signum();
    let h = 0.01 * dir;
    let g = |x: f64| force(x) - f;
    let (mut a, mut ga) = (x0, g(x0));
    for i in 1..=1000 {
        let b = x0 + f64::from(i) * h;
        let gb = g(b);
        if !gb.is_finite() {
            return None;
        }
        if ga.signum() != gb.signum() {
            let (mut lo, mut hi) = (a, b);
            for _ in 0..50 {
                let m = 0.5 * (lo + hi);
                if g(m).signum() == ga.signum() {
                    lo = m;
                } else {
                    hi = m;
                }
            }
            return Some(0.5 * (lo + hi));
        }
        (a, ga) = (b, gb);
    }
    None
}
