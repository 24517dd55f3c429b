//! The in-image plant (`qemu-plant`): QEMU's STM32F405 has no analog front end, so a
//! small shuttle model stands in for the device. `m x'' + c x' + F(x) = f`, with F from
//! the paper's table (extended linearly beyond it), m = 20 ng, Q = 10 at the center
//! state, integrated by semi-implicit Euler in steps of 0.05 us (the shuttle's period is
//! about 17 us). The applied force f is read back from TIM3's compare registers (which
//! QEMU's timer model keeps): k (VMAX duty / steps)^2 up, minus the same down.
//!
//! Units: ng, um, us, uN (1 uN / 1 ng = 1 um/us^2). The host simulator
//! (dttm-firmware-sim) is the physics reference; this is a plausible, deterministic load.

use crate::comb::{COMB_K_UN_PER_V2, VMAX_V};
use dttm_core::table::{DeviceTable, State};
use stm32f4xx_hal::pac;

/// Moving mass, ng.
pub const MASS_NG: f32 = 20.0;
/// Quality factor at the center state.
pub const Q: f32 = 10.0;
const DT_US: f32 = 0.05;
const SUBSTEPS_PER_US: u32 = 20;

/// One shuttle.
pub struct Plant {
    table: &'static DeviceTable,
    x_um: f32,
    v_um_per_us: f32,
    c: f32,
}

impl Plant {
    /// At rest at the stable point of `s`.
    pub fn at(table: &'static DeviceTable, s: State) -> Plant {
        let k = table.force.stiffness_un_per_um(0.0).unwrap_or(2.7);
        Plant {
            table,
            x_um: table.equilibria.position_um(s),
            v_um_per_us: 0.0,
            c: newton_sqrt(k * MASS_NG) / Q,
        }
    }

    fn spring_un(&self, x: f32) -> f32 {
        let f = &self.table.force;
        let (lo, hi) = (f.x_min_um, f.x_max_um());
        let edge = x.clamp(lo, hi);
        let f0 = f.force_un(edge).unwrap_or(0.0);
        if edge == x {
            return f0;
        }
        f0 + f.stiffness_un_per_um(edge).unwrap_or(0.0) * (x - edge)
    }

    /// Moves the shuttle through `us` microseconds under the force `f_un`, and returns
    /// where it was `lead_us` before the end (where the ADC samples it).
    pub fn advance(&mut self, us: u32, f_un: f32, lead_us: u32) -> f32 {
        let (mut x, mut v) = (self.x_um, self.v_um_per_us);
        let steps = us.saturating_mul(SUBSTEPS_PER_US);
        let sample_at = steps.saturating_sub(lead_us.saturating_mul(SUBSTEPS_PER_US));
        let mut sampled = x;
        for i in 0..steps {
            if i == sample_at {
                sampled = x;
            }
            let a = (f_un - self.spring_un(x) - self.c * v) / MASS_NG;
            v += a * DT_US;
            x += v * DT_US;
        }
        self.x_um = x;
        self.v_um_per_us = v;
        if sample_at >= steps {
            sampled = x;
        }
        sampled
    }

    /// Position, um.
    pub fn x_um(&self) -> f32 {
        self.x_um
    }
}

/// The whole-device force that TIM3's duty registers command now, uN.
pub fn pwm_force_un() -> f32 {
    // SAFETY: reads of TIM3's registers only; the PWM channels own the writes.
    let tim = unsafe { &*pac::TIM3::ptr() };
    let steps = (tim.arr().read().bits() & 0xFFFF) as f32 + 1.0;
    let drive = |duty: u32| {
        let v = VMAX_V * (duty & 0xFFFF) as f32 / steps;
        COMB_K_UN_PER_V2 * v * v
    };
    drive(tim.ccr1().read().bits()) - drive(tim.ccr2().read().bits())
}

/// Newton's square root, enough for a damping constant.
fn newton_sqrt(v: f32) -> f32 {
    if !(v > 0.0) {
        return 0.0;
    }
    let mut r = if v > 1.0 { v } else { 1.0 };
    for _ in 0..30 {
        r = 0.5 * (r + v / r);
    }
    r
}
