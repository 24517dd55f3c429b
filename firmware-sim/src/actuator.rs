//! The simulated comb-drive pair: PWM duty -> voltage -> force `F = k V^2`.
//!
//! Two comb drives, one pulling up and one pulling down (a comb drive only pulls). The
//! firmware commands a signed whole-device force; [`CombDriveModel::set_force_un`] turns
//! it into a duty cycle exactly as the firmware's driver does for the nominal comb
//! constant (V = V_max * duty, duty quantized to the PWM's resolution), and the amplifier
//! behind the PWM follows with a first-order lag. The *actual* comb constant may differ
//! from the nominal one (over-etch widens the finger gaps), so the force the shuttle
//! feels is not exactly the force asked for: the firmware must live with that.
//!
//! Defaults ([`ActuatorParams::default`]) and why they are plausible:
//! - k = N eps0 h / g per drive with N = 200 finger pairs, h = 4.5 um, g = 2 um:
//!   200 * 8.854e-12 F/m * 4.5e-6 m / 2e-6 m = 3.98e-9 N/V^2 = 3.98e-3 uN/V^2.
//! - V_max = 120 V (comb drives in SUMMiT V run at tens to ~150 V): F_max = 57.4 uN per
//!   direction, 1.6 times the paper device's 35.1 uN threshold, room for devices at the
//!   stiff end of the tolerances (up to ~40 uN) with margin.
//! - 10-bit PWM: a duty step of 1/1023 is 0.117 V; near full scale one step is
//!   2 F_max / 1023 = 0.112 uN, the resolution reported to the controller.
//! - Amplifier bandwidth 250 kHz (tau = 0.64 us): several times the shuttle's 58 kHz, so
//!   the controller can act within a period; slow enough that the 1 us control period
//!   sees it.
//!
//! Promises: a command beyond the limits or not finite is refused with an error (and the
//! drive does the nearest thing it can: saturates, or releases for NaN), and counted, so
//! that tests can assert the controller never asks for it; nothing saturates silently.

/// Vacuum permittivity, F/m.
pub const EPS0_F_PER_M: f64 = 8.854_187_812_8e-12;

/// Constants of the comb-drive pair and its driver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuatorParams {
    /// Nominal comb constant of each drive (up, down), uN/V^2: what the firmware assumes.
    pub k_un_per_v2: [f64; 2],
    /// Full-scale voltage, V.
    pub v_max: f64,
    /// PWM resolution, bits.
    pub pwm_bits: u32,
    /// Amplifier bandwidth (first order), Hz.
    pub bandwidth_hz: f64,
    /// Actual / nominal comb constant of each drive (1.0: as designed).
    pub gain: [f64; 2],
}

impl ActuatorParams {
    /// Comb constant `N eps0 h / g` of a lateral comb drive, uN/V^2, from the number of
    /// finger pairs, the finger thickness and the gap in um.
    pub fn comb_constant_un_per_v2(fingers: f64, thickness_um: f64, gap_um: f64) -> f64 {
        fingers * EPS0_F_PER_M * thickness_um / gap_um * 1e6
    }

    /// Largest force upwards and downwards (magnitudes), uN, with the nominal constants.
    pub fn max_force_un(&self) -> [f64; 2] {
        self.k_un_per_v2.map(|k| k * self.v_max * self.v_max)
    }

    /// Number of PWM steps from 0 to full duty.
    pub fn pwm_levels(&self) -> f64 {
        ((1u64 << self.pwm_bits) - 1) as f64
    }

    /// Worst force step of the quantized drive (one duty step at full scale), uN.
    pub fn resolution_un(&self) -> f64 {
        let n = self.pwm_levels();
        let [up, down] = self.max_force_un();
        up.max(down) * (1.0 - (1.0 - 1.0 / n).powi(2))
    }

    /// The amplifier's time constant, us.
    pub fn tau_us(&self) -> f64 {
        1e6 / (std::f64::consts::TAU * self.bandwidth_hz)
    }
}

impl Default for ActuatorParams {
    fn default() -> Self {
        let k = Self::comb_constant_un_per_v2(200.0, 4.5, 2.0);
        ActuatorParams {
            k_un_per_v2: [k, k],
            v_max: 120.0,
            pwm_bits: 10,
            bandwidth_hz: 250e3,
            gain: [1.0, 1.0],
        }
    }
}

/// Why the drive refused a command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ActuatorError {
    /// The command exceeds the drive's limit in its direction (it was saturated).
    BeyondLimit {
        /// Requested force, uN.
        requested_un: f32,
        /// The limit in that direction (signed), uN.
        limit_un: f32,
    },
    /// The command was NaN or infinite (the drive released).
    NotFinite,
}

impl std::fmt::Display for ActuatorError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ActuatorError::BeyondLimit {
                requested_un,
                limit_un,
            } => write!(
                f,
                "force {requested_un} uN beyond the drive's limit {limit_un} uN"
            ),
            ActuatorError::NotFinite => f.write_str("force command is not a finite number"),
        }
    }
}

impl std::error::Error for ActuatorError {}

/// The comb-drive pair with its driver, as the plant sees it.
#[derive(Debug, Clone)]
pub struct CombDriveModel {
    /// Its constants.
    pub params: ActuatorParams,
    /// Voltages the amplifiers are heading to (up, down), V.
    target_v: [f64; 2],
    /// Voltages now, V.
    v: [f64; 2],
    /// Decay factors over half and a whole integration step, for the step they belong to.
    decay: (f64, f64, f64),
    /// A dead drive (broken amplifier, open wire) delivers nothing; its driver cannot tell.
    pub dead: bool,
    /// Without power the amplifiers' outputs decay to zero whatever the command.
    pub powered: bool,
    /// Commands received.
    pub commands: u64,
    /// Commands refused (beyond the limits or not finite).
    pub violations: u64,
    /// Largest |force| ever commanded, uN.
    pub peak_command_un: f64,
    /// The last command, uN.
    pub last_command_un: f64,
}

impl CombDriveModel {
    /// A released pair.
    pub fn new(params: ActuatorParams) -> CombDriveModel {
        CombDriveModel {
            params,
            target_v: [0.0; 2],
            v: [0.0; 2],
            decay: (f64::NAN, 0.0, 0.0),
            dead: false,
            powered: true,
            commands: 0,
            violations: 0,
            peak_command_un: 0.0,
            last_command_un: 0.0,
        }
    }

    /// Command a whole-device force, uN (positive up). Beyond the limits: saturated and
    /// refused; NaN: released and refused.
    pub fn set_force_un(&mut self, force_un: f32) -> Result<(), ActuatorError> {
        self.commands += 1;
        let f = f64::from(force_un);
        let [max_up, max_down] = self.params.max_force_un();
        let mut result = Ok(());
        let f = if !f.is_finite() {
            self.violations += 1;
            result = Err(ActuatorError::NotFinite);
            0.0
        } else if f > max_up * (1.0 + 1e-6) || f < -max_down * (1.0 + 1e-6) {
            self.violations += 1;
            let limit = if f > 0.0 { max_up } else { -max_down };
            result = Err(ActuatorError::BeyondLimit {
                requested_un: force_un,
                limit_un: limit as f32,
            });
            limit
        } else {
            f
        };
        self.peak_command_un = self.peak_command_un.max(f.abs());
        self.last_command_un = f;
        let (drive, other) = if f >= 0.0 { (0, 1) } else { (1, 0) };
        let n = self.params.pwm_levels();
        let duty = ((f.abs() / self.params.k_un_per_v2[drive]).sqrt() / self.params.v_max).min(1.0);
        let duty = (duty * n).round() / n;
        self.target_v[drive] = duty * self.params.v_max;
        self.target_v[other] = 0.0;
        result
    }

    /// The voltages the amplifiers head to now (zero when dead or unpowered).
    fn effective_target(&self) -> [f64; 2] {
        if self.dead || !self.powered {
            [0.0; 2]
        } else {
            self.target_v
        }
    }

    #[inline]
    fn force_of(&self, v: [f64; 2]) -> f64 {
        let p = &self.params;
        p.gain[0] * p.k_un_per_v2[0] * v[0] * v[0] - p.gain[1] * p.k_un_per_v2[1] * v[1] * v[1]
    }

    /// Force on the shuttle now, uN.
    pub fn force_un(&self) -> f64 {
        self.force_of(self.v)
    }

    /// Force at the start, middle and end of the next `dt_us`, then advances the
    /// amplifiers by `dt_us`.
    #[inline]
    pub fn advance(&mut self, dt_us: f64) -> [f64; 3] {
        if self.decay.0 != dt_us {
            let tau = self.params.tau_us();
            self.decay = (dt_us, (-0.5 * dt_us / tau).exp(), (-dt_us / tau).exp());
        }
        let target = self.effective_target();
        let at = |e: f64| -> [f64; 2] {
            [
                target[0] + (self.v[0] - target[0]) * e,
                target[1] + (self.v[1] - target[1]) * e,
            ]
        };
        let (mid, end) = (at(self.decay.1), at(self.decay.2));
        let f = [
            self.force_of(self.v),
            self.force_of(mid),
            self.force_of(end),
        ];
        self.v = end;
        f
    }

    /// Electrostatic energy stored in the drives is not tracked; this is the voltage now.
    pub fn voltages(&self) -> [f64; 2] {
        self.v
    }
}

impl dttm_core::hardware::ForceActuator for CombDriveModel {
    type Error = ActuatorError;
    fn set_force_un(&mut self, force_un: f32) -> Result<(), ActuatorError> {
        CombDriveModel::set_force_un(self, force_un)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_constants_are_those_documented() {
        let p = ActuatorParams::default();
        assert!((p.k_un_per_v2[0] - 3.984e-3).abs() < 1e-5);
        let [up, down] = p.max_force_un();
        assert!((up - 57.37).abs() < 0.05 && up == down);
        assert!((p.resolution_un() - 0.112).abs() < 0.001);
        assert!((p.tau_us() - 1.0 / (std::f64::consts::TAU * 0.25)).abs() < 1e-9);
    }

    #[test]
    fn force_follows_the_command_with_a_first_order_lag_and_quantization() {
        let mut a = CombDriveModel::new(ActuatorParams::default());
        a.set_force_un(30.0).unwrap();
        let tau = a.params.tau_us();
        let dt = 0.025;
        let steps = (tau / dt).round() as usize;
        for _ in 0..steps {
            a.advance(dt);
        }
        // After one tau the voltage is 63 % of the way: the force (V^2) is 0.632^2 of it.
        let f_tau = a.force_un();
        let want = 30.0 * (1.0 - (-(steps as f64 * dt) / tau).exp()).powi(2);
        assert!((f_tau - want).abs() < 0.1, "{f_tau} vs {want}");
        for _ in 0..2000 {
            a.advance(dt);
        }
        let f = a.force_un();
        assert!(
            (f - 30.0).abs() <= a.params.resolution_un(),
            "settles to {f}"
        );
        assert!(f != 30.0, "quantized: {f}");
        // Down drive, and the up drive released.
        a.set_force_un(-20.0).unwrap();
        for _ in 0..2000 {
            a.advance(dt);
        }
        assert!((a.force_un() + 20.0).abs() < 0.1);
        assert!(a.voltages()[0].abs() < 1e-9);
    }

    #[test]
    fn beyond_the_limits_is_refused_and_counted_never_silent() {
        let mut a = CombDriveModel::new(ActuatorParams::default());
        let e = a.set_force_un(80.0).unwrap_err();
        assert!(matches!(e, ActuatorError::BeyondLimit { .. }));
        assert_eq!(a.set_force_un(f32::NAN), Err(ActuatorError::NotFinite));
        assert!(a.set_force_un(-57.0).is_ok());
        assert_eq!((a.commands, a.violations), (3, 2));
        assert!((a.peak_command_un - 57.37).abs() < 0.05);
    }

    #[test]
    fn a_dead_or_unpowered_drive_delivers_nothing() {
        let mut a = CombDriveModel::new(ActuatorParams::default());
        a.dead = true;
        a.set_force_un(40.0).unwrap();
        for _ in 0..100 {
            a.advance(0.025);
        }
        assert_eq!(a.force_un(), 0.0);
        a.dead = false;
        for _ in 0..1000 {
            a.advance(0.025);
        }
        assert!(a.force_un() > 39.0);
        a.powered = false;
        for _ in 0..1000 {
            a.advance(0.025);
        }
        assert!(a.force_un() < 1e-6);
    }

    #[test]
    fn actual_gain_scales_the_force() {
        let mut a = CombDriveModel::new(ActuatorParams {
            gain: [0.95, 1.0],
            ..ActuatorParams::default()
        });
        a.set_force_un(40.0).unwrap();
        for _ in 0..2000 {
            a.advance(0.025);
        }
        assert!((a.force_un() - 38.0).abs() < 0.1);
    }
}
