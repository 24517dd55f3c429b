//! A small shuttle model inside the image, so that the controller can be run on the
//! target: m x'' + c x' + F(x) = f, with F from the device's own table (extended
//! linearly beyond it), integrated by semi-implicit Euler in steps of 0.05 us (the
//! shuttle's period is about 17 us). The host simulator (dttm-firmware-sim) is the
//! physics reference; this one only has to be a plausible, deterministic load.
//!
//! Units: ng, um, us, uN (1 uN / 1 ng = 1 um/us^2). State lives in `Cell`s so that the
//! actuator, the sensor and the delay can all reach it without a `RefCell` (whose borrow
//! checks could panic).

use core::cell::Cell;
use dttm_core::hardware::{ForceActuator, PositionSensor};
use dttm_core::table::{DeviceTable, State};

/// Moving mass, ng (docs/switching.md: 10-50 ng).
pub const MASS_NG: f32 = 20.0;
/// Quality factor at the center state.
pub const Q: f32 = 10.0;
const DT_US: f32 = 0.05;

/// One shuttle.
pub struct Shuttle {
    table: &'static DeviceTable,
    x_um: Cell<f32>,
    v_um_per_us: Cell<f32>,
    force_un: Cell<f32>,
    c: f32,
}

impl Shuttle {
    /// At rest at the stable point of `s`.
    pub fn at(table: &'static DeviceTable, s: State) -> Shuttle {
        let k = table.force.stiffness_un_per_um(0.0).unwrap_or(2.7);
        Shuttle {
            table,
            x_um: Cell::new(table.equilibria.position_um(s)),
            v_um_per_us: Cell::new(0.0),
            force_un: Cell::new(0.0),
            c: libm_sqrt(k * MASS_NG) / Q,
        }
    }

    fn spring_un(&self, x: f32) -> f32 {
        let f = &self.table.force;
        let lo = f.x_min_um;
        let hi = f.x_max_um();
        let edge = if x < lo {
            lo
        } else if x > hi {
            hi
        } else {
            x
        };
        let f0 = f.force_un(edge).unwrap_or(0.0);
        let k0 = f.stiffness_un_per_um(edge).unwrap_or(0.0);
        f0 + k0 * (x - edge)
    }

    /// Advances the shuttle by `us` microseconds under the commanded force.
    pub fn advance(&self, us: u32) {
        let steps = us.saturating_mul(20);
        let mut x = self.x_um.get();
        let mut v = self.v_um_per_us.get();
        let f = self.force_un.get();
        for _ in 0..steps {
            let a = (f - self.spring_un(x) - self.c * v) / MASS_NG;
            v += a * DT_US;
            x += v * DT_US;
        }
        self.x_um.set(x);
        self.v_um_per_us.set(v);
    }

    /// Position, um.
    pub fn x_um(&self) -> f32 {
        self.x_um.get()
    }
}

/// Newton's square root, enough for a damping constant (no libm in the image's own code).
fn libm_sqrt(v: f32) -> f32 {
    if !(v > 0.0) {
        return 0.0;
    }
    let mut r = if v > 1.0 { v } else { 1.0 };
    for _ in 0..30 {
        r = 0.5 * (r + v / r);
    }
    r
}

/// The shuttle's actuator: the commanded force is the force applied.
pub struct Actuator<'a>(pub &'a Shuttle);

impl ForceActuator for Actuator<'_> {
    type Error = ();
    fn set_force_un(&mut self, force_un: f32) -> Result<(), ()> {
        self.0.force_un.set(force_un);
        Ok(())
    }
}

/// The shuttle's position sensor: exact.
pub struct Sensor<'a>(pub &'a Shuttle);

impl PositionSensor for Sensor<'_> {
    type Error = ();
    fn read_um(&mut self) -> Result<f32, ()> {
        Ok(self.0.x_um())
    }
}

/// Virtual time for a set of shuttles: a delay advances every one of them.
pub struct World<'a> {
    /// The shuttles.
    pub shuttles: &'a [Shuttle],
    /// Virtual time, us.
    pub now_us: Cell<u64>,
}

impl World<'_> {
    /// Lets virtual time pass.
    pub fn pass(&self, us: u32) {
        for s in self.shuttles {
            s.advance(us);
        }
        self.now_us
            .set(self.now_us.get().saturating_add(u64::from(us)));
    }
}

/// `DelayNs` over virtual time (rounded up to whole microseconds).
pub struct Delay<'a, 'b>(pub &'a World<'b>);

impl embedded_hal::delay::DelayNs for Delay<'_, '_> {
    fn delay_ns(&mut self, ns: u32) {
        self.0.pass(ns.div_ceil(1000).max(1));
    }
}
