//! Faults the simulation can inject, and when.
//!
//! - [`FaultKind::Stuck`]: the shuttle stops where it is (stiction, a particle) and
//!   moves no more for `duration_us` (default: the rest of the run).
//! - [`FaultKind::DeadActuator`]: the drive delivers no force; its driver cannot tell
//!   (every command still returns Ok).
//! - [`FaultKind::SensorDropout`]: every reading drops out for `duration_us` (default
//!   100 us, five times the controller's default staleness limit).
//! - [`FaultKind::PowerLoss`]: at the instant (any instant, not only a control step) the
//!   controller stops and the amplifiers' outputs decay to zero; after `duration_us`
//!   (default 200 us) power returns, a new controller is built (the old one's memory is
//!   gone; the mechanism kept its position) and the interrupted switch is commanded again.
//! - [`FaultKind::Shock`]: a half-sine pulse of disturbance force `m a` of width
//!   `duration_us` (default 10 us), with `a` given in g; it is what a drop or a hit does to
//!   the die. With 20 ng a 100 000 g shock is a 19.6 uN pulse.

use std::fmt;
use std::str::FromStr;

/// What goes wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultKind {
    /// The shuttle sticks.
    Stuck,
    /// The actuator delivers nothing.
    DeadActuator,
    /// The sensor returns no readings.
    SensorDropout,
    /// Power is lost, then restored.
    PowerLoss,
    /// A mechanical shock.
    Shock,
}

impl FaultKind {
    /// The name on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            FaultKind::Stuck => "stuck",
            FaultKind::DeadActuator => "dead-actuator",
            FaultKind::SensorDropout => "dropout",
            FaultKind::PowerLoss => "power-loss",
            FaultKind::Shock => "shock",
        }
    }

    /// Every kind.
    pub const ALL: [FaultKind; 5] = [
        FaultKind::Stuck,
        FaultKind::DeadActuator,
        FaultKind::SensorDropout,
        FaultKind::PowerLoss,
        FaultKind::Shock,
    ];

    /// Default duration, us (`None`: the rest of the run).
    pub fn default_duration_us(self) -> Option<u64> {
        match self {
            FaultKind::Stuck | FaultKind::DeadActuator => None,
            FaultKind::SensorDropout => Some(100),
            FaultKind::PowerLoss => Some(200),
            FaultKind::Shock => Some(10),
        }
    }
}

impl fmt::Display for FaultKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// When a fault starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FaultTime {
    /// At an absolute simulated time, us (may fall between control steps).
    AtUs(f64),
    /// `offset_us` after the start of switch number `index` (0-based).
    InSwitch {
        /// Which switch.
        index: usize,
        /// Time after its start, us.
        offset_us: f64,
    },
}

/// One fault to inject.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultSpec {
    /// What.
    pub kind: FaultKind,
    /// When it starts.
    pub at: FaultTime,
    /// How long it lasts, us (`None`: the rest of the run; for a shock, the pulse width).
    pub duration_us: Option<u64>,
    /// Shock only: peak acceleration, g.
    pub shock_g: f64,
}

impl FaultSpec {
    /// A fault of `kind` at `at` with its default duration (and a 150 000 g shock).
    pub fn new(kind: FaultKind, at: FaultTime) -> FaultSpec {
        FaultSpec {
            kind,
            at,
            duration_us: kind.default_duration_us(),
            shock_g: 150_000.0,
        }
    }
}

/// Standard gravity in um/us^2 (9.80665 m/s^2).
pub const G_UM_PER_US2: f64 = 9.80665e-6;

impl FromStr for FaultSpec {
    type Err = String;

    /// `KIND[@WHEN][:DURATION_US]` with KIND one of stuck, dead-actuator, dropout,
    /// power-loss, shock; WHEN either `T` (absolute time, us) or `sN[+T]` (T us after the
    /// start of switch N, 0-based; default `s0+20`). Example: `power-loss@s1+7.5`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (head, duration) = match s.split_once(':') {
            Some((h, d)) => (
                h,
                Some(match d.trim_end_matches("us").parse::<u64>() {
                    Ok(0) => return Err(format!("`{d}`: a fault lasts at least 1 us")),
                    Ok(v) => v,
                    Err(_) => return Err(format!("`{d}` is not a duration in whole us")),
                }),
            ),
            None => (s, None),
        };
        let (kind_s, when) = match head.split_once('@') {
            Some((k, w)) => (k, Some(w)),
            None => (head, None),
        };
        let kind = FaultKind::ALL
            .into_iter()
            .find(|k| k.as_str() == kind_s)
            .ok_or_else(|| {
                format!(
                    "unknown fault `{kind_s}` (stuck, dead-actuator, dropout, power-loss, shock)"
                )
            })?;
        let num = |t: &str| -> Result<f64, String> {
            let t = t.trim_end_matches("us");
            match t.parse::<f64>() {
                Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
                _ => Err(format!("`{t}` is not a time in us")),
            }
        };
        let at = match when {
            None => FaultTime::InSwitch {
                index: 0,
                offset_us: 20.0,
            },
            Some(w) if w.starts_with('s') => {
                let (i, off) = match w[1..].split_once('+') {
                    Some((i, off)) => (i, num(off)?),
                    None => (&w[1..], 0.0),
                };
                let index = i
                    .parse::<usize>()
                    .map_err(|_| format!("`{i}` is not a switch index"))?;
                FaultTime::InSwitch {
                    index,
                    offset_us: off,
                }
            }
            Some(w) => FaultTime::AtUs(num(w)?),
        };
        let mut spec = FaultSpec::new(kind, at);
        if duration.is_some() {
            spec.duration_us = duration;
        }
        Ok(spec)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_kinds_times_and_durations() {
        let f: FaultSpec = "power-loss@s1+7.5".parse().unwrap();
        assert_eq!(f.kind, FaultKind::PowerLoss);
        assert_eq!(
            f.at,
            FaultTime::InSwitch {
                index: 1,
                offset_us: 7.5
            }
        );
        assert_eq!(f.duration_us, Some(200));
        let f: FaultSpec = "dropout@350:40".parse().unwrap();
        assert_eq!((f.at, f.duration_us), (FaultTime::AtUs(350.0), Some(40)));
        let f: FaultSpec = "stuck".parse().unwrap();
        assert_eq!(f.duration_us, None);
        assert!("melt"
            .parse::<FaultSpec>()
            .unwrap_err()
            .contains("unknown fault"));
        assert!("shock@sx".parse::<FaultSpec>().is_err());
        assert!("shock@-3".parse::<FaultSpec>().is_err());
    }

    #[test]
    fn refuses_a_fault_of_no_duration_and_a_time_before_the_start() {
        let e = "dropout@s0:0".parse::<FaultSpec>().unwrap_err();
        assert!(e.contains("at least 1 us"), "{e}");
        let e = "stuck@s1+-5".parse::<FaultSpec>().unwrap_err();
        assert!(e.contains("`-5` is not a time in us"), "{e}");
        let e = "stuck@s-1".parse::<FaultSpec>().unwrap_err();
        assert!(e.contains("`-1` is not a switch index"), "{e}");
        assert_eq!(
            "dropout@s0:40us".parse::<FaultSpec>().unwrap().duration_us,
            Some(40)
        );
    }
}
