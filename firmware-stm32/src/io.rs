//! The chip's side of the control loop: the position sensor behind ADC1 (its gain and
//! offset), the comb drives behind TIM3's PWM channels, and (with `qemu-plant`) the
//! in-image plant that stands in for both under QEMU.
//!
//! Pins (LQFP64 STM32F405RG): PA0 = ADC123_IN0, the position sensor's output (0..3.3 V);
//! PA6 = TIM3_CH1, the up comb drive's PWM; PA7 = TIM3_CH2, the down comb drive's PWM.
//! Each PWM feeds a high-voltage amplifier whose output filter averages it (0..VMAX_V).

use dttm_core::controller::Reading;
use dttm_core::hardware::CombDrivePair;
use stm32f4xx_hal::pac;
use stm32f4xx_hal::timer::PwmChannel;

/// The position sensor's gain: the front end maps -40..+40 um onto the ADC's 12-bit
/// range, 80 um / 4096 counts = 0.01953 um per count.
pub const SENSOR_UM_PER_COUNT: f32 = 80.0 / 4096.0;
/// The position sensor's offset: the position at code 0, um.
pub const SENSOR_OFFSET_UM: f32 = -40.0;
/// Largest ADC code (12 bits).
pub const ADC_MAX: u16 = 4095;

/// The up and down drives: TIM3 channel 1 and channel 2.
pub type Drives = CombDrivePair<PwmChannel<pac::TIM3, 0>, PwmChannel<pac::TIM3, 1>>;

/// A reading from an ADC code, or `None` at either rail: a saturated front end says
/// only that the shuttle is beyond the sensor's span, which is no position.
#[inline(always)]
pub fn reading(code: u16, at_us: u64) -> Option<Reading> {
    if code == 0 || code >= ADC_MAX {
        return None;
    }
    Some(Reading {
        x_um: SENSOR_OFFSET_UM + SENSOR_UM_PER_COUNT * f32::from(code),
        at_us,
    })
}

/// The ADC code the sensor gives at `x_um` (rounded, clamped to the rails): what the
/// in-image plant hands the interrupt in place of ADC1's data register.
#[cfg(feature = "qemu-plant")]
pub fn code_at(x_um: f32) -> u16 {
    let c = (x_um - SENSOR_OFFSET_UM) / SENSOR_UM_PER_COUNT + 0.5;
    if !(c > 0.0) {
        0
    } else if c >= f32::from(ADC_MAX) {
        ADC_MAX
    } else {
        c as u16
    }
}

/// How long before each TIM2 update ADC1 samples the position, us: TIM2's channel 2
/// compare event (CCR2 = ARR + 1 - 1 us of timer ticks) triggers the conversion, which
/// ends (0.71 us at 21 MHz) before the update, so the interrupt reads a sample 1 us old.
pub const SAMPLE_LEAD_US: u32 = 1;

/// The position source of the control interrupt.
pub struct Sampler {
    /// ADC1, converting PA0 at TIM2's channel 2 compare, [`SAMPLE_LEAD_US`] before
    /// each update: the interrupt reads that conversion.
    #[cfg(not(feature = "qemu-plant"))]
    pub adc: stm32f4xx_hal::adc::Adc<pac::ADC1>,
    /// The in-image plant, and the code it latched at the previous period (as ADC1
    /// would have converted it then).
    #[cfg(feature = "qemu-plant")]
    pub plant: crate::plant::Plant,
    #[cfg(feature = "qemu-plant")]
    pub latched: u16,
}

impl Sampler {
    /// The code converted [`SAMPLE_LEAD_US`] before this update.
    #[inline(always)]
    pub fn code(&mut self) -> u16 {
        #[cfg(not(feature = "qemu-plant"))]
        {
            self.adc.current_sample()
        }
        #[cfg(feature = "qemu-plant")]
        {
            self.latched
        }
    }

    /// After the step: on the chip nothing (TIM2's compare starts the next conversion
    /// in hardware); under QEMU the plant moves through one control period under the
    /// force the PWM registers now hold, and latches the code of where it was
    /// [`SAMPLE_LEAD_US`] before the period's end, as ADC1 would convert it.
    #[inline(always)]
    pub fn after_step(&mut self, period_us: u32) {
        #[cfg(feature = "qemu-plant")]
        {
            let f = crate::plant::pwm_force_un();
            self.latched = code_at(self.plant.advance(period_us, f, SAMPLE_LEAD_US));
        }
        #[cfg(not(feature = "qemu-plant"))]
        let _ = period_us;
    }
}
