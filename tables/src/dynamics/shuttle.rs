//! The shuttle on its curve: the model's force as a cubic Hermite table
//! ([`crate::curve::HermiteCurve`]) whose energy is the exact integral of its force, and
//! one RK4 step of the motion on it ([`crate::ode::rk4_step`], the simulator's).

use super::Motion;
use crate::curve::HermiteCurve;
use crate::force_model::{CurvePoint, ForceModel};
use crate::model::{linspace, SolveError};

/// A cubic Hermite table of a force curve on evenly spaced nodes, with the energy as the
/// exact integral of the tabulated force (zero at x = 0 when 0 lies in the range).
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    table: HermiteCurve,
    /// Largest |dF/dx| at the nodes, as tabulated.
    max_abs_stiffness_un_per_um: f64,
}

/// The nodes of the model's curve over `range_um` at most `step_um` apart: positions,
/// forces and stiffnesses.
pub(super) type Nodes = (Vec<f64>, Vec<f64>, Vec<f64>);

/// The model's curve solved at the nodes of [`Curve::from_model`].
pub(super) fn model_nodes<M: ForceModel + ?Sized>(
    model: &M,
    range_um: (f64, f64),
    step_um: f64,
) -> Result<Nodes, SolveError> {
    let (lo, hi) = range_um;
    let n = ((hi - lo) / step_um).ceil().max(2.0) as usize;
    let xs = linspace(lo, hi, n + 1);
    let pts = model.solve(&xs)?;
    let (f, k) = pts
        .iter()
        .map(|p| (p.force_un(), p.stiffness_un_per_um()))
        .unzip();
    Ok((xs, f, k))
}

impl Curve {
    /// The model's curve over `range_um` at nodes at most `step_um` apart.
    pub fn from_model<M: ForceModel + ?Sized>(
        model: &M,
        range_um: (f64, f64),
        step_um: f64,
    ) -> Result<Curve, SolveError> {
        let (xs, f, k) = model_nodes(model, range_um, step_um)?;
        Ok(Curve::from_nodes(&xs, &f, &k))
    }

    /// A curve from `force(x) -> (F, dF/dx)` at `n + 1` nodes over `[lo, hi]` (for
    /// analytic test curves).
    pub fn from_fn(lo: f64, hi: f64, n: usize, force: impl Fn(f64) -> (f64, f64)) -> Curve {
        let n = n.max(1);
        let xs = linspace(lo, hi, n + 1);
        let (f, k): (Vec<f64>, Vec<f64>) = xs.iter().map(|&x| force(x)).unzip();
        Curve::from_nodes(&xs, &f, &k)
    }

    /// The curve through forces `f` and stiffnesses `k` at the evenly spaced nodes `xs`.
    pub(super) fn from_nodes(xs: &[f64], f: &[f64], k: &[f64]) -> Curve {
        let (lo, hi, n) = (xs[0], xs[xs.len() - 1], xs.len() - 1);
        Curve {
            table: HermiteCurve::from_nodes(lo, (hi - lo) / n as f64, f, k),
            max_abs_stiffness_un_per_um: k.iter().fold(0.0, |m, k| m.max(k.abs())),
        }
    }

    /// The tabulated range, um.
    pub fn range_um(&self) -> (f64, f64) {
        self.table.range()
    }

    /// Largest |dF/dx| at the nodes, uN/um.
    pub fn max_abs_stiffness_un_per_um(&self) -> f64 {
        self.max_abs_stiffness_un_per_um
    }

    /// Whether `x` lies in the tabulated range.
    #[inline]
    pub(super) fn contains(&self, x: f64) -> bool {
        self.table.locate(x).is_some()
    }

    /// Whole-device force at `x`, uN; `None` outside the range (or NaN).
    #[inline]
    pub fn force_un(&self, x: f64) -> Option<f64> {
        self.table.value(x)
    }

    /// Whole-device force and its derivative dF/dx (the tabulated cubic's own, so that an
    /// implicit integrator's Newton iteration converges quadratically) at `x`, uN and
    /// uN/um; `None` outside the range (or NaN).
    #[inline]
    pub fn force_and_stiffness(&self, x: f64) -> Option<(f64, f64)> {
        self.table.value_and_slope(x)
    }

    /// Energy at `x` (the integral of the tabulated force from the center), pJ.
    pub fn energy_pj(&self, x: f64) -> Option<f64> {
        self.table.antiderivative(x)
    }
}

/// A shuttle of given mass and damping on a curve.
#[derive(Debug, Clone, Copy)]
pub struct Shuttle<'a> {
    /// The force curve.
    pub curve: &'a Curve,
    /// Moving mass, ng.
    pub mass_ng: f64,
    /// Damping coefficient, uN us/um.
    pub damping_un_us_per_um: f64,
}

impl Shuttle<'_> {
    /// One RK4 step of `dt_us` under the constant applied force `f_ext_un`; `None` when
    /// the shuttle leaves the curve's range.
    #[inline]
    pub fn step(&self, s: Motion, f_ext_un: f64, dt_us: f64) -> Option<Motion> {
        let next = crate::ode::rk4_step(
            s,
            dt_us,
            self.mass_ng,
            self.damping_un_us_per_um,
            [f_ext_un; 3],
            |x| self.curve.force_un(x),
        )?;
        self.curve.contains(next.x_um).then_some(next)
    }

    /// Kinetic plus the curve's energy, pJ.
    pub fn energy_pj(&self, s: Motion) -> Option<f64> {
        Some(0.5 * self.mass_ng * s.v_um_per_us * s.v_um_per_us + self.curve.energy_pj(s.x_um)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_curve_energy_is_the_integral_of_its_force() {
        // A pure cubic force is represented exactly by the Hermite table.
        let curve = Curve::from_fn(-10.0, 10.0, 40, |x| {
            (x * x * x - 4.0 * x, 3.0 * x * x - 4.0)
        });
        for x in [-9.9, -3.3, 0.0, 1.7, 10.0] {
            let f = curve.force_un(x).unwrap();
            assert!((f - (x * x * x - 4.0 * x)).abs() < 1e-9, "F at {x}: {f}");
            let e = curve.energy_pj(x).unwrap();
            let exact = x.powi(4) / 4.0 - 2.0 * x * x;
            assert!((e - exact).abs() < 1e-9, "E at {x}: {e} vs {exact}");
        }
        assert_eq!(curve.force_un(10.01), None);
        assert_eq!(curve.force_un(f64::NAN), None);
    }
}
