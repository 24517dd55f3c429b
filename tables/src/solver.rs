//! The solver's shared vocabulary, beneath every model: what a solved point is
//! ([`CurvePoint`]), which part failed ([`PartName`]) and why ([`SolveError`]), and the
//! grid of displacements a curve is solved on ([`linspace`]).
//!
//! This module imports nothing of the models: the continuation (`fold`, private to the crate),
//! [`crate::path`] (the loading and return paths), [`crate::model`] (the PRBM) and
//! [`crate::beam`] (the beam model) all build on it. The models re-export its items
//! where they were first named (`model::SolveError`, `force_model::CurvePoint`, ...).

use std::fmt;

/// The whole device at one displacement, whichever model solved it.
pub trait CurvePoint: Clone {
    /// Shuttle displacement, um (positive upwards).
    fn x_um(&self) -> f64;
    /// Whole-device force needed to hold the shuttle there, uN.
    fn force_un(&self) -> f64;
    /// Whole-device stiffness dF/dx, uN/um.
    fn stiffness_un_per_um(&self) -> f64;
    /// Whole-device energy, pJ.
    fn energy_pj(&self) -> f64;
}

/// Which part of the half model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PartName {
    /// Part A, above the shuttle.
    Upper,
    /// Part B, below the shuttle.
    Lower,
}

impl fmt::Display for PartName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            PartName::Upper => "upper part",
            PartName::Lower => "lower part",
        })
    }
}

/// Why the model could not give a converged minimum at a displacement.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("the {part} has no converged energy minimum at x = {x_um:.6} um: {reason}")]
pub struct SolveError {
    /// The whole-device displacement at which it failed, um.
    pub x_um: f64,
    /// The part that failed.
    pub part: PartName,
    /// What went wrong.
    pub reason: String,
}

/// `n` evenly spaced values from `a` to `b` inclusive (`[a]` when n is 1).
pub fn linspace(a: f64, b: f64, n: usize) -> Vec<f64> {
    match n {
        0 => Vec::new(),
        1 => vec![a],
        _ => (0..n)
            .map(|i| a + (b - a) * i as f64 / (n - 1) as f64)
            .collect(),
    }
}

/// A displacement that is not a finite number is refused with a solver error.
pub(crate) fn check_finite(x: f64) -> Result<(), SolveError> {
    if x.is_finite() {
        Ok(())
    } else {
        Err(SolveError {
            x_um: x,
            part: PartName::Upper,
            reason: "the displacement is not a finite number".into(),
        })
    }
}

/// A part's failure at `x` in its own frame, as a whole-device solver error.
pub(crate) fn part_error(part: PartName, (x, reason): (f64, String)) -> SolveError {
    let x_um = match part {
        PartName::Upper => x,
        PartName::Lower => -x,
    };
    SolveError { x_um, part, reason }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linspace_includes_both_ends() {
        assert_eq!(linspace(0.0, 1.0, 0), Vec::<f64>::new());
        assert_eq!(linspace(2.0, 5.0, 1), vec![2.0]);
        assert_eq!(linspace(-1.0, 1.0, 5), vec![-1.0, -0.5, 0.0, 0.5, 1.0]);
    }

    #[test]
    fn a_lower_part_failure_is_reported_at_the_device_displacement() {
        let e = part_error(PartName::Lower, (3.0, "lost".into()));
        assert_eq!((e.x_um, e.part), (-3.0, PartName::Lower));
        assert_eq!(
            e.to_string(),
            "the lower part has no converged energy minimum at x = -3.000000 um: lost"
        );
        assert!(check_finite(f64::INFINITY).is_err() && check_finite(1.0).is_ok());
    }
}
