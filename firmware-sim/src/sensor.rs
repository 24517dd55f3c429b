//! The simulated position sensor: a capacitive readout of the shuttle's displacement.
//!
//! Each reading is the true position plus an offset (fixed per device), white noise,
//! clipped to the readout's range and quantized by its ADC; a reading may drop out (no
//! sample: an error) or come back as NaN (a corrupted sample), at given probabilities or
//! when a fault forces it.
//!
//! Defaults ([`SensorParams::default`]) and why they are plausible: a differential
//! capacitive readout resolves tens of nanometres over its bandwidth, so 0.02 um rms
//! noise; a 12-bit ADC over +/-40 um (LSB 0.0195 um); an offset of up to +/-0.05 um from
//! the electrode layout; no dropouts or NaNs unless asked for.

use crate::rng::Rng;

/// Constants of the readout.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorParams {
    /// White noise, um rms.
    pub noise_rms_um: f64,
    /// Offset bound: each device's offset is drawn in [-this, this], um.
    pub offset_max_um: f64,
    /// Readings clip to [-range, range], um.
    pub range_um: f64,
    /// ADC resolution, bits (over the whole range).
    pub adc_bits: u32,
    /// Probability that a reading drops out.
    pub dropout_probability: f64,
    /// Probability that a reading is NaN.
    pub nan_probability: f64,
}

impl Default for SensorParams {
    fn default() -> Self {
        SensorParams {
            noise_rms_um: 0.02,
            offset_max_um: 0.05,
            range_um: 40.0,
            adc_bits: 12,
            dropout_probability: 0.0,
            nan_probability: 0.0,
        }
    }
}

impl SensorParams {
    /// One ADC step, um.
    pub fn lsb_um(&self) -> f64 {
        2.0 * self.range_um / ((1u64 << self.adc_bits) - 1) as f64
    }
}

/// Why there is no reading.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SensorError {
    /// The readout returned no sample.
    Dropout,
}

impl std::fmt::Display for SensorError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("the position readout returned no sample")
    }
}

impl std::error::Error for SensorError {}

/// The readout, looking at the shuttle the simulation shows it.
#[derive(Debug, Clone)]
pub struct CapacitiveSensor {
    /// Its constants.
    pub params: SensorParams,
    /// This device's offset, um.
    pub offset_um: f64,
    /// Where the shuttle truly is (set by the simulation before each reading), um.
    pub truth_um: f64,
    /// While true every reading drops out (a fault, or no power).
    pub forced_dropout: bool,
    /// Readings taken, dropped, NaN.
    pub counts: SensorCounts,
    rng: Rng,
}

/// What the sensor has returned so far.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SensorCounts {
    /// Readings asked for.
    pub reads: u64,
    /// Of those, dropouts.
    pub dropouts: u64,
    /// Of those, NaN.
    pub nans: u64,
}

impl CapacitiveSensor {
    /// A readout whose offset and noise come from `rng`.
    pub fn new(params: SensorParams, mut rng: Rng) -> CapacitiveSensor {
        let offset_um = params.offset_max_um * rng.symmetric();
        CapacitiveSensor {
            params,
            offset_um,
            truth_um: 0.0,
            forced_dropout: false,
            counts: SensorCounts::default(),
            rng,
        }
    }

    /// One reading, um.
    pub fn read_um(&mut self) -> Result<f32, SensorError> {
        self.counts.reads += 1;
        let p = self.params;
        if self.forced_dropout || self.rng.chance(p.dropout_probability) {
            self.counts.dropouts += 1;
            return Err(SensorError::Dropout);
        }
        if self.rng.chance(p.nan_probability) {
            self.counts.nans += 1;
            return Ok(f32::NAN);
        }
        let x = self.truth_um + self.offset_um + p.noise_rms_um * self.rng.normal();
        let x = x.clamp(-p.range_um, p.range_um);
        let lsb = p.lsb_um();
        let code = ((x + p.range_um) / lsb).round();
        Ok((code * lsb - p.range_um) as f32)
    }
}

impl dttm_core::hardware::PositionSensor for CapacitiveSensor {
    type Error = SensorError;
    fn read_um(&mut self) -> Result<f32, SensorError> {
        CapacitiveSensor::read_um(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn readings_have_the_stated_offset_noise_and_resolution() {
        let mut s = CapacitiveSensor::new(SensorParams::default(), Rng::new(3));
        assert!(s.offset_um.abs() <= 0.05);
        s.truth_um = 12.345;
        let n = 20_000;
        let xs: Vec<f64> = (0..n).map(|_| f64::from(s.read_um().unwrap())).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!((mean - 12.345 - s.offset_um).abs() < 0.002, "mean {mean}");
        // Noise 0.02 rms plus quantization lsb^2/12.
        let want = (0.02f64.powi(2) + s.params.lsb_um().powi(2) / 12.0).sqrt();
        assert!((var.sqrt() - want).abs() < 0.1 * want, "rms {}", var.sqrt());
        let lsb = s.params.lsb_um();
        for x in &xs[..100] {
            let k = (x + 40.0) / lsb;
            assert!((k - k.round()).abs() < 1e-3, "{x} is on the ADC grid");
        }
        s.truth_um = 55.0;
        assert!(
            (s.read_um().unwrap() - 40.0).abs() < 1e-4,
            "clips to the range"
        );
    }

    #[test]
    fn dropouts_and_nans_at_their_rates_and_when_forced() {
        let params = SensorParams {
            dropout_probability: 0.1,
            nan_probability: 0.05,
            ..SensorParams::default()
        };
        let mut s = CapacitiveSensor::new(params, Rng::new(9));
        let (mut drop, mut nan) = (0, 0);
        for _ in 0..10_000 {
            match s.read_um() {
                Err(SensorError::Dropout) => drop += 1,
                Ok(x) if x.is_nan() => nan += 1,
                Ok(_) => {}
            }
        }
        assert!((900..1100).contains(&drop), "{drop}");
        assert!((380..520).contains(&nan), "{nan}");
        assert_eq!(s.counts.dropouts, drop);
        s.forced_dropout = true;
        assert!((0..50).all(|_| s.read_um().is_err()));
    }
}
