//! Test support: a damped shuttle driven by the table's force, and a stepping loop that
//! checks every commanded force against the limits.
#![allow(dead_code)]

use dttm_core::controller::{ActuatorLimits, Controller, Fault, Inputs, Outputs, Reading};
use dttm_core::devices::PAPER_2009;
use dttm_core::table::{DeviceTable, State};

/// Shuttle mass, ng (docs/model.md: 10-50 ng).
pub const MASS_NG: f32 = 20.0;
/// Quality factor at the center state.
pub const Q: f32 = 10.0;
/// Control period of the tests, us.
pub const PERIOD_US: u64 = 1;

pub fn limits() -> ActuatorLimits {
    ActuatorLimits {
        max_up_un: 45.0,
        max_down_un: 45.0,
        resolution_un: 0.2,
    }
}

/// m x'' + c x' + F(x) = f, in ng, um, us and uN (1 uN / 1 ng = 1 um/us^2).
#[derive(Debug, Clone)]
pub struct Plant {
    pub table: &'static DeviceTable,
    pub x_um: f32,
    pub v_um_per_us: f32,
    pub m_ng: f32,
    pub c: f32,
    /// A stuck shuttle does not move whatever the force.
    pub stuck: bool,
}

impl Plant {
    /// The paper's device at rest in `s`, Q = 10 at center.
    pub fn at(s: State) -> Plant {
        let table = &PAPER_2009;
        let k = table.force.stiffness_un_per_um(0.0).unwrap();
        Plant {
            table,
            x_um: table.equilibria.position_um(s),
            v_um_per_us: 0.0,
            m_ng: MASS_NG,
            c: (k * MASS_NG).sqrt() / Q,
            stuck: false,
        }
    }

    /// The device's force at `x`, extrapolated linearly beyond the table.
    pub fn spring_un(&self, x: f32) -> f32 {
        let f = &self.table.force;
        let (lo, hi) = (f.x_min_um, f.x_max_um());
        let edge = x.clamp(lo, hi);
        let f0 = f.force_un(edge).unwrap();
        let k0 = f.stiffness_un_per_um(edge).unwrap();
        f0 + k0 * (x - edge)
    }

    /// Integrate `dt_us` under a constant applied force.
    pub fn advance(&mut self, force_un: f32, dt_us: f32) {
        if self.stuck {
            return;
        }
        let n = (dt_us / 0.02).ceil().max(1.0) as usize;
        let h = dt_us / n as f32;
        for _ in 0..n {
            let a = (force_un - self.spring_un(self.x_um) - self.c * self.v_um_per_us) / self.m_ng;
            self.v_um_per_us += a * h;
            self.x_um += self.v_um_per_us * h;
        }
    }

    pub fn state(&self) -> State {
        self.table.classify(self.x_um).unwrap()
    }
}

/// Asserts a force is finite and within the limits.
pub fn check_force(f: f32, l: &ActuatorLimits) {
    assert!(f.is_finite(), "force {f} not finite");
    assert!(f <= l.max_up_un, "force {f} beyond max up {}", l.max_up_un);
    assert!(
        f >= -l.max_down_un,
        "force {f} beyond max down {}",
        l.max_down_un
    );
}

/// What a run saw.
#[derive(Debug, Default)]
pub struct Run {
    pub done: Option<Result<State, Fault>>,
    pub steps: usize,
    pub max_abs_force_un: f32,
    pub forces: Vec<(u64, f32)>,
}

/// Step `ctrl` every PERIOD_US over `plant` until the switch ends or `budget_us`
/// passes; `sense` turns the plant into the step's inputs. Every force is checked.
pub fn run_with(
    ctrl: &mut Controller,
    plant: &mut Plant,
    now: &mut u64,
    target: State,
    budget_us: u64,
    mut sense: impl FnMut(&Plant, u64) -> Inputs,
) -> Run {
    let limits = ctrl.config().limits;
    ctrl.command(target, *now).unwrap();
    let end = *now + budget_us;
    let mut run = Run::default();
    while *now < end {
        let out: Outputs = ctrl.step(*now, sense(plant, *now));
        check_force(out.force_un, &limits);
        run.steps += 1;
        run.max_abs_force_un = run.max_abs_force_un.max(out.force_un.abs());
        run.forces.push((*now, out.force_un));
        plant.advance(out.force_un, PERIOD_US as f32);
        *now += PERIOD_US;
        if out.done.is_some() {
            run.done = out.done;
            break;
        }
    }
    run
}

/// A perfect, fresh sensor.
pub fn perfect(p: &Plant, now: u64) -> Inputs {
    Inputs {
        position: Some(Reading {
            x_um: p.x_um,
            at_us: now,
        }),
    }
}

/// Let the plant ring out with no force for `us`.
pub fn rest(plant: &mut Plant, now: &mut u64, us: u64) {
    plant.advance(0.0, us as f32);
    *now += us;
}
