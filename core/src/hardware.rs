//! The thin layer between the pure controller and the hardware: one trait for the force,
//! one for the position, a comb-drive adapter over embedded-hal 1.0 PWM channels, and a
//! blocking driver that steps a [`Controller`] until its switch ends (the drive loop of
//! [`crate::drive`] over this hardware).
//!
//! Promises: nothing here panics; an actuator never receives a force beyond the limits
//! the controller was configured with, and [`CombDrivePair`] refuses (rather than
//! saturates) a force beyond its own reach.

use core::convert::Infallible;
use core::fmt;

use embedded_hal::delay::DelayNs;
use embedded_hal::pwm::SetDutyCycle;

use crate::controller::{ActuatorLimits, Controller, Fault, Inputs, Reading};
use crate::drive::{self, Ended, Plant};
use crate::math;
use crate::table::State;

/// One signed force for the whole device (an up/down pair of actuators behind it).
pub trait ForceActuator {
    /// Why a force could not be set.
    type Error: fmt::Debug;
    /// Command a whole-device force, uN, positive upwards; 0.0 releases.
    /// Implementations saturate nothing silently: the controller never asks beyond the
    /// limits it was configured with.
    fn set_force_un(&mut self, force_un: f32) -> Result<(), Self::Error>;
}

/// A shuttle position sensor.
pub trait PositionSensor {
    /// Why a reading failed.
    type Error: fmt::Debug;
    /// One reading of the shuttle position, um (may be NaN or garbage: the controller
    /// checks every reading).
    fn read_um(&mut self) -> Result<f32, Self::Error>;
}

impl<T: ForceActuator + ?Sized> ForceActuator for &mut T {
    type Error = T::Error;
    fn set_force_un(&mut self, force_un: f32) -> Result<(), Self::Error> {
        (**self).set_force_un(force_un)
    }
}

impl<T: PositionSensor + ?Sized> PositionSensor for &mut T {
    type Error = T::Error;
    fn read_um(&mut self) -> Result<f32, Self::Error> {
        (**self).read_um()
    }
}

/// The sensor of an open-loop setup: `switch_to(.., None::<&mut NoSensor>, ..)`.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoSensor;

impl PositionSensor for NoSensor {
    type Error = core::convert::Infallible;
    fn read_um(&mut self) -> Result<f32, Self::Error> {
        Ok(f32::NAN)
    }
}

/// Why a comb-drive pair could not be built or set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum CombDriveError<EU, ED> {
    /// The up channel failed.
    Up(EU),
    /// The down channel failed.
    Down(ED),
    /// The force is beyond k * Vmax^2 of its channel.
    BeyondReach,
    /// The force is NaN.
    NotFinite,
    /// A constructor number is not finite and positive, or a channel's max duty is 0.
    BadConfig,
}

/// An up/down pair of comb drives from two embedded-hal 1.0 `SetDutyCycle` channels.
///
/// Each drive pulls only: its force is `k V^2`, with `V = Vmax * duty` (the PWM drives
/// a high-voltage amplifier or an averaged supply). A positive force drives the up
/// channel and a negative one the down channel, the other channel at 0 (it is written
/// first, so the two never pull at once); the duty is `sqrt(|F| / k) / Vmax` rounded to
/// the nearest step of the channel's `max_duty_cycle`.
#[derive(Debug)]
pub struct CombDrivePair<U, D> {
    up: U,
    down: D,
    up_max_duty: u16,
    down_max_duty: u16,
    k_un_per_v2: f32,
    v_max_v: f32,
}

impl<U: SetDutyCycle, D: SetDutyCycle> CombDrivePair<U, D> {
    /// A pair with the same `k` (uN/V^2, whole device) and `Vmax` (V) on both drives.
    /// Reads each channel's `max_duty_cycle` once and sets both channels to 0.
    pub fn new(
        mut up: U,
        mut down: D,
        k_un_per_v2: f32,
        v_max_v: f32,
    ) -> Result<Self, CombDriveError<U::Error, D::Error>> {
        let ok = |x: f32| x.is_finite() && x > 0.0;
        if !ok(k_un_per_v2) || !ok(v_max_v) || !ok(k_un_per_v2 * v_max_v * v_max_v) {
            return Err(CombDriveError::BadConfig);
        }
        let up_max_duty = up.max_duty_cycle();
        let down_max_duty = down.max_duty_cycle();
        if up_max_duty == 0 || down_max_duty == 0 {
            return Err(CombDriveError::BadConfig);
        }
        down.set_duty_cycle(0).map_err(CombDriveError::Down)?;
        up.set_duty_cycle(0).map_err(CombDriveError::Up)?;
        Ok(CombDrivePair {
            up,
            down,
            up_max_duty,
            down_max_duty,
            k_un_per_v2,
            v_max_v,
        })
    }

    /// The largest force of one drive, `k Vmax^2`, uN.
    pub fn max_force_un(&self) -> f32 {
        self.k_un_per_v2 * self.v_max_v * self.v_max_v
    }

    /// The pair's limits: `k Vmax^2` each way; the resolution is the largest gap between
    /// two neighbouring duty steps, which lies at full duty: `k Vmax^2 (2m - 1) / m^2`
    /// for the coarser channel's `m = max_duty_cycle`.
    pub fn limits(&self) -> ActuatorLimits {
        let m = f32::from(if self.up_max_duty < self.down_max_duty {
            self.up_max_duty
        } else {
            self.down_max_duty
        });
        let f = self.max_force_un();
        ActuatorLimits {
            max_up_un: f,
            max_down_un: f,
            resolution_un: f * (2.0 * m - 1.0) / (m * m),
        }
    }

    /// The duty cycles `(up, down)` that make `force_un`.
    pub fn duties_for(
        &self,
        force_un: f32,
    ) -> Result<(u16, u16), CombDriveError<U::Error, D::Error>> {
        if force_un.is_nan() {
            return Err(CombDriveError::NotFinite);
        }
        let magnitude = math::abs(force_un);
        // A hair of slack so that exactly k Vmax^2 (and its rounding) is in reach.
        if magnitude > self.max_force_un() * (1.0 + 1e-6) {
            return Err(CombDriveError::BeyondReach);
        }
        let fraction = math::min(
            math::sqrtf(magnitude / self.k_un_per_v2) / self.v_max_v,
            1.0,
        );
        let duty = |max: u16| -> u16 {
            let d = fraction * f32::from(max) + 0.5;
            // `as` saturates and maps NaN to 0; `fraction` is in [0, 1] here.
            let d = d as u16;
            if d > max {
                max
            } else {
                d
            }
        };
        Ok(if force_un > 0.0 {
            (duty(self.up_max_duty), 0)
        } else if force_un < 0.0 {
            (0, duty(self.down_max_duty))
        } else {
            (0, 0)
        })
    }

    /// The two channels back.
    pub fn release(self) -> (U, D) {
        (self.up, self.down)
    }
}

impl<U: SetDutyCycle, D: SetDutyCycle> ForceActuator for CombDrivePair<U, D> {
    type Error = CombDriveError<U::Error, D::Error>;

    fn set_force_un(&mut self, force_un: f32) -> Result<(), Self::Error> {
        let (up, down) = self.duties_for(force_un)?;
        // The idle channel goes to 0 first: the drives never pull against each other.
        if up > 0 {
            self.down.set_duty_cycle(0).map_err(CombDriveError::Down)?;
            self.up.set_duty_cycle(up).map_err(CombDriveError::Up)
        } else {
            self.up.set_duty_cycle(0).map_err(CombDriveError::Up)?;
            self.down.set_duty_cycle(down).map_err(CombDriveError::Down)
        }
    }
}

/// Steps without a new clock value before [`switch_to`] gives up with
/// [`Fault::ClockStalled`] (the drive loop's, [`crate::drive::CLOCK_STALL_STEPS`]).
pub const CLOCK_STALL_STEPS: u32 = drive::CLOCK_STALL_STEPS;

/// The hardware as the drive loop's [`Plant`]: an actuator, an optional sensor (a
/// failed reading is [`Fault::SensorFailed`]), the caller's clock and delay.
struct Hardware<'a, A: ?Sized, S: ?Sized, D: ?Sized, C> {
    act: &'a mut A,
    sensor: Option<&'a mut S>,
    delay: &'a mut D,
    clock: C,
}

impl<A, S, D, C> Plant for Hardware<'_, A, S, D, C>
where
    A: ForceActuator + ?Sized,
    S: PositionSensor + ?Sized,
    D: DelayNs + ?Sized,
    C: FnMut() -> u64,
{
    type Error = Infallible;

    fn now_us(&mut self) -> u64 {
        (self.clock)()
    }

    fn inputs(&mut self, now_us: u64) -> Result<Inputs, Fault> {
        let position = match self.sensor.as_deref_mut() {
            Some(s) => match s.read_um() {
                Ok(x_um) => Some(Reading {
                    x_um,
                    at_us: now_us,
                }),
                Err(_) => return Err(Fault::SensorFailed),
            },
            None => None,
        };
        Ok(Inputs { position })
    }

    fn apply(&mut self, force_un: f32) -> Result<(), Fault> {
        self.act
            .set_force_un(force_un)
            .map_err(|_| Fault::ActuatorFailed)
    }

    fn advance(&mut self, next_step_at_us: u64) -> Result<(), Infallible> {
        let wait = next_step_at_us.saturating_sub((self.clock)());
        if wait > 0 {
            self.delay.delay_us(u32::try_from(wait).unwrap_or(u32::MAX));
        }
        Ok(())
    }
}

/// Blocking: command `target` and step `ctrl` over `act` (and `sensor`, read once per
/// step and time-stamped with `clock()`) until the switch ends, sleeping on `delay`
/// until each next step is due. Returns the state reached or the fault. This is the
/// drive loop ([`drive::switch`]) over the hardware, without a time limit.
///
/// `clock` is the caller's monotonic microsecond clock; it must advance (after
/// [`CLOCK_STALL_STEPS`] steps without a change the switch is aborted). A sensor or
/// actuator error aborts the switch ([`Fault::SensorFailed`], [`Fault::ActuatorFailed`])
/// after one try to release the force. On every exit the last force commanded is 0.
pub fn switch_to<A, S, D, C>(
    ctrl: &mut Controller,
    act: &mut A,
    sensor: Option<&mut S>,
    delay: &mut D,
    clock: C,
    target: State,
) -> Result<State, Fault>
where
    A: ForceActuator + ?Sized,
    S: PositionSensor + ?Sized,
    D: DelayNs + ?Sized,
    C: FnMut() -> u64,
{
    let mut hw = Hardware {
        act,
        sensor,
        delay,
        clock,
    };
    match drive::switch(ctrl, &mut hw, target, u64::MAX) {
        Ended::Reported(r) => r,
        // No time limit: only a stalled clock ends a switch that does not report.
        Ended::Timeout => Err(Fault::ClockStalled),
        Ended::PlantFailed(never) => match never {},
    }
}
