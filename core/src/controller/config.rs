//! How the controller is configured, and the configurations it refuses.
//!
//! [`ControllerConfig::default_for`] gives working defaults for a device's tables and an
//! actuator; [`check`] (called by [`super::Controller::new`]) refuses, naming the field or
//! the transition, a configuration in which a switch it needs is impossible: a bad number,
//! a threshold beyond the actuator's reach, a window narrower than the actuator's
//! resolution plus the margins, an empty robust window, or (closed loop) a control period
//! longer than the table's dynamics allow.

use core::fmt;

use crate::math;
use crate::table::{DeviceTable, Equilibria, State, SwitchWindow};

/// What the actuator can do, whole-device uN.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ActuatorLimits {
    /// Largest upward force, uN (> 0).
    pub max_up_un: f32,
    /// Largest downward force as a magnitude, uN (> 0).
    pub max_down_un: f32,
    /// Largest gap between two forces the actuator can make, uN (>= 0): a commanded force
    /// comes out within half of it.
    pub resolution_un: f32,
}

/// Whether the controller has a position sensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Mode {
    /// No sensor: timed force pulses, outcome assumed.
    OpenLoop,
    /// A position sensor: drive to the point of no return, release, verify at rest.
    ClosedLoop,
}

/// How to go between up and down.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Route {
    /// The safe route for an underdamped design: through center (see the module docs).
    Auto,
    /// One push beyond both thresholds (required to be possible).
    Direct,
    /// Two switches, through center.
    ThroughCenter,
}

/// How the controller switches.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ControllerConfig {
    /// The actuator's reach and resolution.
    pub limits: ActuatorLimits,
    /// With or without a position sensor.
    pub mode: Mode,
    /// Up <-> down route.
    pub route: Route,
    /// Distance kept from each edge of a force window, uN (>= 0).
    pub force_margin_un: f32,
    /// Open loop: how long each force is held, us (> 0).
    pub hold_us: u32,
    /// Wait after a release before the outcome is judged, us (> 0). Closed loop: the
    /// longest wait for the shuttle to come to rest (twice this when it is still ringing
    /// in the basin it should rest in at the end of the first); it ends as soon as the
    /// shuttle has been still for `settle_us / 5`.
    pub settle_us: u32,
    /// Closed loop: longest drive of one try before it counts as no progress, us (> 0).
    pub timeout_us: u32,
    /// Closed loop: failed tries of one leg before a fault (>= 1). A release that fell
    /// back and was moved later is not a failed try (see the module docs).
    pub max_tries: u8,
    /// Closed loop: a reading older than this is a fault, us (> 0).
    pub stale_after_us: u32,
    /// Closed loop: the shuttle is still when its readings stay within this spread for
    /// `settle_us / 5`, and a reading this close to a stable point the controller knows
    /// lets a switch start at once; um (> 0, less than the distance from any stable point
    /// to its basin's edge).
    pub verify_tolerance_um: f32,
    /// Closed loop: the control period the caller steps at, us (> 0); used for
    /// [`super::Outputs::next_step_at_us`] and refused when longer than the table's
    /// dynamics allow ([`crate::table::Dynamics::max_period_us`]).
    pub period_us: u32,
    /// Closed loop: braking gain while settling, uN per (um/us) (>= 0; 0 disables
    /// braking). The brake is `-gain * v`, capped (see the module docs); when the table
    /// knows the moving mass, the gain used is at most half the mass over the period, so
    /// that the sampled brake at most halves the speed in one period and cannot reverse
    /// the shuttle and pump energy in.
    pub brake_gain_un_us_per_um: f32,
    /// Closed loop: the drive force rises linearly to the leg's force over this time, us
    /// (0: a step). A step flings the underdamped shuttle through the point of no return
    /// with far more kinetic energy than the switch needs; a ramp of a few of its periods
    /// lets it follow its force curve up to the threshold and snap from there.
    pub ramp_us: u32,
}

/// The control period [`ControllerConfig::default_for`] picks for a table without
/// dynamics, us: the period that worked on every device tried at 20 ng (the lightest
/// shuttle docs/model.md expects is 10 ng, whose time scales are 0.7 times as long; a table
/// with dynamics gets the longest period they allow instead).
pub const DEFAULT_PERIOD_US: u32 = 1;

impl ControllerConfig {
    /// A configuration for `table` that suits the paper's device and similar ones: a
    /// margin of 10 % of the narrowest bounded window (at least four times the table's
    /// error), hold 300 us (about five ring-down times of a Q ~ 10, tens-of-kHz
    /// shuttle), settle 500 us, timeout 300 us, 3 tries, stale after 20 us, a tolerance
    /// of 10 % of the shortest distance from a stable point to its basin's edge, the
    /// longest whole period the table's dynamics allow (2 us for the paper's 20 ng
    /// device; [`DEFAULT_PERIOD_US`] when the table has no dynamics), a braking
    /// gain of 5 uN per um/us (a quarter of the velocity per period for a 20 ng shuttle
    /// at 1 us, on the first swing after the release only) and a 30 us ramp (about two of
    /// the paper device's periods at center).
    ///
    /// The period, gain and ramp were chosen on the host simulator (dttm-firmware-sim)
    /// and on plants of other models and designs (host-tests/src/foreign.rs).
    pub fn default_for(table: &DeviceTable, limits: ActuatorLimits, mode: Mode) -> Self {
        let mut narrowest = f32::INFINITY;
        for w in table.windows.iter() {
            let width = w.width_un();
            if width.is_finite() && width > 0.0 && width < narrowest {
                narrowest = width;
            }
        }
        let table_error = if table.max_table_error_un.is_finite() {
            math::abs(table.max_table_error_un)
        } else {
            0.0
        };
        let mut margin = 4.0 * table_error;
        if narrowest.is_finite() && 0.1 * narrowest > margin {
            margin = 0.1 * narrowest;
        }
        if !margin.is_finite() || margin <= 0.0 {
            margin = 1.0;
        }
        let basin = shortest_basin_half_width(table);
        let tolerance = if basin.is_finite() && basin > 0.0 {
            0.1 * basin
        } else {
            1.0
        };
        let mut cfg = ControllerConfig {
            limits,
            mode,
            route: Route::Auto,
            force_margin_un: margin,
            hold_us: 300,
            settle_us: 500,
            timeout_us: 300,
            max_tries: 3,
            stale_after_us: 20,
            verify_tolerance_um: tolerance,
            period_us: DEFAULT_PERIOD_US,
            brake_gain_un_us_per_um: 5.0,
            ramp_us: 30,
        };
        if let Some(d) = &table.dynamics {
            cfg.scale_to(table, d);
        }
        cfg
    }

    /// The times and the brake of a table with dynamics, from its own time scales (the
    /// paper's 20 ng device gets the figures above, a heavier shuttle longer ones):
    /// the longest whole period the dynamics allow; a ramp of 1.75 periods of the center
    /// well's small oscillations (at least 30 us); a settle of four ring-down times
    /// `2 m / c` (at least 500 us, at most 20 ms); a hold of three (at least 300 us); a
    /// drive timeout of ten ramps (at least 300 us); stale after four periods (at least
    /// 20 us); and a braking gain of `BRAKE_GAIN_PER_MASS_PERIOD` times the mass over the
    /// period (5 uN per um/us at 20 ng and 2 us).
    fn scale_to(&mut self, table: &DeviceTable, d: &crate::table::Dynamics) {
        self.period_us = crate::table::whole_period_us(d.max_period_us);
        let period = self.period_us as f32;
        let k_center = table
            .force
            .stiffness_un_per_um(table.equilibria.center_um)
            .unwrap_or(f32::NAN);
        let oscillation_us = 2.0 * core::f32::consts::PI * math::sqrtf(d.mass_ng / k_center);
        let ring_down_us = 2.0 * d.mass_ng / d.damping_un_us_per_um;
        // Each figure falls back to the default when its inputs are not finite numbers.
        let at_least = |x: f32, floor: u32, ceiling: u32| -> u32 {
            if x.is_finite() && x > floor as f32 {
                // `as` saturates at u32::MAX.
                math::min_u32(x as u32, ceiling)
            } else {
                floor
            }
        };
        self.ramp_us = at_least(1.75 * oscillation_us, 30, 100_000);
        self.settle_us = at_least(4.0 * ring_down_us, 500, 20_000);
        self.hold_us = at_least(3.0 * ring_down_us, 300, 20_000);
        self.timeout_us = at_least(10.0 * self.ramp_us as f32, 300, 1_000_000);
        self.stale_after_us = at_least(4.0 * period, 20, 1_000_000);
        let gain = super::BRAKE_GAIN_PER_MASS_PERIOD * d.mass_ng / period;
        if gain.is_finite() && gain > 0.0 {
            self.brake_gain_un_us_per_um = gain;
        }
    }
}

/// The shortest distance from a stable point to the nearest unstable one, um.
pub(super) fn shortest_basin_half_width(table: &DeviceTable) -> f32 {
    let e = &table.equilibria;
    let d = [
        e.unstable_low_um - e.down_um,
        e.center_um - e.unstable_low_um,
        e.unstable_high_um - e.center_um,
        e.up_um - e.unstable_high_um,
    ];
    let mut m = f32::INFINITY;
    for x in d {
        if x < m {
            m = x;
        }
    }
    m
}

/// Why a configuration was refused (displayed as [`ConfigError`] displays it, without
/// the transition).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum ConfigReason {
    /// A number is NaN, infinite, negative or zero where it must not be.
    #[error("{field} is not a finite number in its allowed range")]
    BadNumber {
        /// The offending field of [`ControllerConfig`], e.g. `"limits.max_up_un"` or
        /// `"settle_us"`.
        field: &'static str,
    },
    /// The switch needs more force than the actuator has.
    #[error("needs {needed_un} uN but the actuator reaches only {available_un} uN")]
    BeyondReach {
        /// Force the switch needs with margin and resolution, uN (signed).
        needed_un: f32,
        /// The actuator's largest force in that direction, uN (signed).
        available_un: f32,
    },
    /// The window is narrower than the actuator's resolution plus twice the margin.
    #[error(
        "force window is {width_un} uN wide, narrower than resolution + 2 * margin = {needed_un} uN"
    )]
    WindowTooNarrow {
        /// The window's width, uN.
        width_un: f32,
        /// Resolution + 2 * margin, uN.
        needed_un: f32,
    },
    /// The device table is inconsistent (equilibria out of order, a window that admits
    /// zero force, a missing transition).
    #[error("the device table is inconsistent")]
    BadTable,
    /// Open loop with robust windows: the transition's robust window is empty, so no
    /// single constant force switches every device of the population the table was made
    /// for (its bounds cross: `force_min_un >= force_max_un`).
    #[error(
        "the robust window is empty ({force_min_un} .. {force_max_un} uN): no single constant force switches every device of the table's population open-loop"
    )]
    RobustWindowEmpty {
        /// The largest lower bound over the population, uN.
        force_min_un: f32,
        /// The smallest upper bound, uN.
        force_max_un: f32,
    },
    /// Closed loop: the control period is longer than the device's dynamics allow (a
    /// released shuttle crosses the center well in
    /// [`crate::table::Dynamics::center_crossing_us`]; the loop must see it on the way).
    #[error(
        "a control period of {period_us} us is too long for this device: its dynamics need a period of at most {max_period_us} us"
    )]
    PeriodTooLong {
        /// The configured period, us.
        period_us: u32,
        /// The longest period the table's dynamics allow, us.
        max_period_us: f32,
    },
}

/// A refused configuration: which transition (if the reason concerns one) and why.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ConfigError {
    /// The transition `(from, to)` that cannot be made, or `None` for a number or a
    /// table fault that concerns no single transition.
    pub transition: Option<(State, State)>,
    /// What makes the configuration unusable.
    pub reason: ConfigReason,
}

/// Written by hand, not derived with thiserror: the `"{from} -> {to}: "` prefix appears
/// only when the error names a transition, and a derive's one format string has no
/// conditional text. The reason's own message is [`ConfigReason`]'s (derived).
impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some((from, to)) = self.transition {
            write!(f, "{from} -> {to}: ")?;
        }
        write!(f, "{}", self.reason)
    }
}

impl core::error::Error for ConfigError {}

/// The usable forces of one transition: `weak_un` is the edge nearest zero force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct ForceRange {
    pub(super) weak_un: f32,
    pub(super) strong_un: f32,
}

impl ForceRange {
    /// The force at `level` (0 weak ..= 1 strong).
    pub(super) fn at(&self, level: f32) -> f32 {
        self.weak_un + level * (self.strong_un - self.weak_un)
    }
}

fn finite_positive(x: f32) -> bool {
    x.is_finite() && x > 0.0
}

fn finite_non_negative(x: f32) -> bool {
    x.is_finite() && x >= 0.0
}

fn bad(field: &'static str) -> ConfigError {
    ConfigError {
        transition: None,
        reason: ConfigReason::BadNumber { field },
    }
}

fn bad_table() -> ConfigError {
    ConfigError {
        transition: None,
        reason: ConfigReason::BadTable,
    }
}

/// The numbers of `cfg`, the table's consistency and (closed loop) the period against the
/// table's dynamics.
pub(super) fn check(table: &DeviceTable, cfg: &ControllerConfig) -> Result<(), ConfigError> {
    let l = &cfg.limits;
    if !finite_positive(l.max_up_un) {
        return Err(bad("limits.max_up_un"));
    }
    if !finite_positive(l.max_down_un) {
        return Err(bad("limits.max_down_un"));
    }
    if !finite_non_negative(l.resolution_un) {
        return Err(bad("limits.resolution_un"));
    }
    if !finite_non_negative(cfg.force_margin_un) {
        return Err(bad("force_margin_un"));
    }
    if !finite_non_negative(cfg.brake_gain_un_us_per_um) {
        return Err(bad("brake_gain_un_us_per_um"));
    }
    let times: [(u32, &'static str); 5] = [
        (cfg.hold_us, "hold_us"),
        (cfg.settle_us, "settle_us"),
        (cfg.timeout_us, "timeout_us"),
        (cfg.stale_after_us, "stale_after_us"),
        (cfg.period_us, "period_us"),
    ];
    for (t, name) in times {
        if t == 0 {
            return Err(bad(name));
        }
    }
    if cfg.max_tries == 0 {
        return Err(bad("max_tries"));
    }
    let e = &table.equilibria;
    if !e.is_ordered(0.0) {
        return Err(bad_table());
    }
    let f = &table.force;
    if !f.x_min_um.is_finite() || !f.x_max_um().is_finite() {
        return Err(bad_table());
    }
    if let Some(r) = &table.return_path {
        // The return path's points of no return lie in the basins' gaps like the
        // loading path's.
        let ret = Equilibria {
            unstable_low_um: r.unstable_low_um,
            unstable_high_um: r.unstable_high_um,
            ..*e
        };
        if !ret.is_ordered(0.0) {
            return Err(bad_table());
        }
    }
    let basin = shortest_basin_half_width(table);
    if !finite_positive(cfg.verify_tolerance_um) || cfg.verify_tolerance_um >= basin {
        return Err(bad("verify_tolerance_um"));
    }
    if cfg.mode == Mode::ClosedLoop {
        if let Some(d) = &table.dynamics {
            let ok_dynamics = finite_positive(d.mass_ng)
                && finite_non_negative(d.damping_un_us_per_um)
                && finite_positive(d.max_period_us);
            if !ok_dynamics {
                return Err(bad_table());
            }
            if cfg.period_us as f32 > d.max_period_us {
                return Err(ConfigError {
                    transition: None,
                    reason: ConfigReason::PeriodTooLong {
                        period_us: cfg.period_us,
                        max_period_us: d.max_period_us,
                    },
                });
            }
        }
    }
    Ok(())
}

/// The usable force range of a window, or why there is none; `robust`: the window is a
/// robust one (an empty one is refused as such).
pub(super) fn usable_range(
    w: &SwitchWindow,
    cfg: &ControllerConfig,
    robust: bool,
) -> Result<ForceRange, ConfigReason> {
    let l = &cfg.limits;
    let lo = w.force_min_un;
    let hi = w.force_max_un;
    let finite_or_none = |b: Option<f32>| b.is_none_or(|x| x.is_finite());
    if !finite_or_none(lo) || !finite_or_none(hi) {
        return Err(ConfigReason::BadTable);
    }
    if let (true, Some(a), Some(b)) = (robust, lo, hi) {
        if a >= b {
            return Err(ConfigReason::RobustWindowEmpty {
                force_min_un: a,
                force_max_un: b,
            });
        }
    }
    // A stable state is never left at zero force.
    if lo.unwrap_or(f32::NEG_INFINITY) < 0.0 && hi.unwrap_or(f32::INFINITY) > 0.0 {
        return Err(ConfigReason::BadTable);
    }
    let keep = cfg.force_margin_un + 0.5 * l.resolution_un;
    if let (Some(a), Some(b)) = (lo, hi) {
        let needed = l.resolution_un + 2.0 * cfg.force_margin_un;
        if b - a < needed {
            return Err(ConfigReason::WindowTooNarrow {
                width_un: b - a,
                needed_un: needed,
            });
        }
    }
    let lo_k = lo.map(|a| a + keep);
    let hi_k = hi.map(|b| b - keep);
    let lo_u = math::max(lo_k.unwrap_or(f32::NEG_INFINITY), -l.max_down_un);
    let hi_u = math::min(hi_k.unwrap_or(f32::INFINITY), l.max_up_un);
    if lo_u > hi_u || !lo_u.is_finite() || !hi_u.is_finite() {
        return Err(match (lo_k, hi_k) {
            (Some(a), _) if a > l.max_up_un => ConfigReason::BeyondReach {
                needed_un: a,
                available_un: l.max_up_un,
            },
            (_, Some(b)) if b < -l.max_down_un => ConfigReason::BeyondReach {
                needed_un: b,
                available_un: -l.max_down_un,
            },
            _ => ConfigReason::BadTable,
        });
    }
    Ok(if lo_u >= 0.0 {
        ForceRange {
            weak_un: lo_u,
            strong_un: hi_u,
        }
    } else {
        ForceRange {
            weak_un: hi_u,
            strong_un: lo_u,
        }
    })
}

/// Whether the robust windows list the nominal windows' transitions in the same order
/// (the controller indexes both alike).
pub(super) fn robust_matches_nominal(table: &DeviceTable) -> bool {
    match &table.robust_windows {
        None => true,
        Some(r) => r
            .iter()
            .zip(table.windows.iter())
            .all(|(a, b)| a.from == b.from && a.to == b.to),
    }
}

/// The windows `cfg` switches with, and whether they are robust ones: open loop switches
/// with the robust windows when the table has them; closed loop drives by the nominal
/// curve and measures where the shuttle went.
fn windows_of<'t>(table: &'t DeviceTable, cfg: &ControllerConfig) -> (&'t [SwitchWindow; 6], bool) {
    match cfg.mode {
        Mode::OpenLoop => (table.open_loop_windows(), table.robust_windows.is_some()),
        Mode::ClosedLoop => (&table.windows, false),
    }
}

/// The usable force range of the transition at `index` in the table's window order
/// (C->U, C->D, U->C, D->C, U->D, D->U), `None` where it cannot be made: what
/// [`ranges`] checked, worked out again when a leg is planned.
pub(super) fn range(
    table: &DeviceTable,
    cfg: &ControllerConfig,
    index: usize,
) -> Option<ForceRange> {
    let (windows, robust) = windows_of(table, cfg);
    usable_range(windows.get(index)?, cfg, robust).ok()
}

/// Checks the usable force ranges of every transition in the table's window order (C->U,
/// C->D, U->C, D->C, U->D, D->U): refuses the first needed one that is impossible (the
/// four switches to and from center always, up <-> down with [`Route::Direct`]).
pub(super) fn ranges(table: &DeviceTable, cfg: &ControllerConfig) -> Result<(), ConfigError> {
    let mut possible = [false; 6];
    let (windows, robust) = windows_of(table, cfg);
    if robust && !robust_matches_nominal(table) {
        return Err(bad_table());
    }
    let direct = cfg.route == Route::Direct;
    for (slot, w) in possible.iter_mut().zip(windows.iter()) {
        let needed = match (w.from, w.to) {
            (State::Up, State::Down) | (State::Down, State::Up) => direct,
            _ => true,
        };
        match usable_range(w, cfg, robust) {
            Ok(_) => *slot = true,
            Err(reason) if needed => {
                return Err(ConfigError {
                    transition: Some((w.from, w.to)),
                    reason,
                })
            }
            Err(_) => {}
        }
    }
    // Every needed transition must be present in the table, in its slot.
    let all = &crate::table::TRANSITIONS;
    let required = if direct { &all[..] } else { &all[..4] };
    for &(from, to) in required {
        let present = table.window(from, to).is_some()
            && crate::table::transition_index(from, to)
                .and_then(|i| possible.get(i))
                .is_some_and(|p| *p);
        if !present {
            return Err(ConfigError {
                transition: Some((from, to)),
                reason: ConfigReason::BadTable,
            });
        }
    }
    Ok(())
}
