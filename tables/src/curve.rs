//! A curve tabulated on evenly spaced nodes and interpolated by the cubic Hermite
//! polynomial of its values and slopes there, with its antiderivative.
//!
//! Each interval `[x_i, x_i + h]` holds the cubic in `t = (x - x_i) / h` through both
//! nodes' values and slopes, stored as its Horner coefficients ([`hermite_cubic`]): the
//! interpolant is C1, exact for a cubic, and costs one multiply-add per degree. The
//! antiderivative is the exact integral of the interpolant, accumulated node to node
//! ([`HermiteCurve::node_antiderivative`]), so that a force curve's energy is consistent
//! with its force to rounding. The module knows nothing of what the curve is: the
//! dynamics analysis ([`crate::dynamics`]) tabulates a device's force and stiffness, and
//! the simulator its dense table of each path of a device.

/// The Horner coefficients `[c0, c1, c2, c3]` (`c0 + t (c1 + t (c2 + t c3))`, `t` in
/// `[0, 1]`) of the cubic Hermite polynomial with value `y0` and slope `d0` at `t = 0`
/// and `y1`, `d1` at `t = 1` (slopes per unit of `t`: the slope in `x` times the
/// interval's length).
#[inline]
pub fn hermite_cubic(y0: f64, d0: f64, y1: f64, d1: f64) -> [f64; 4] {
    [
        y0,
        d0,
        3.0 * (y1 - y0) - 2.0 * d0 - d1,
        2.0 * (y0 - y1) + d0 + d1,
    ]
}

/// The cubic `c` at `t`.
#[inline(always)]
pub fn cubic_value(c: &[f64; 4], t: f64) -> f64 {
    c[0] + t * (c[1] + t * (c[2] + t * c[3]))
}

/// The derivative in `t` of the cubic `c` at `t`.
#[inline(always)]
pub fn cubic_slope(c: &[f64; 4], t: f64) -> f64 {
    c[1] + t * (2.0 * c[2] + t * 3.0 * c[3])
}

/// The integral in `t` of the cubic `c` from 0 to `t`.
#[inline]
pub fn cubic_integral(c: &[f64; 4], t: f64) -> f64 {
    t * (c[0] + t * (c[1] / 2.0 + t * (c[2] / 3.0 + t * c[3] / 4.0)))
}

/// The integral in `t` of the cubic `c` over its whole interval, `[0, 1]`.
#[inline]
pub fn cubic_interval_integral(c: &[f64; 4]) -> f64 {
    c[0] + c[1] / 2.0 + c[2] / 3.0 + c[3] / 4.0
}

/// A cubic Hermite table on evenly spaced nodes, and its antiderivative.
#[derive(Debug, Clone, PartialEq)]
pub struct HermiteCurve {
    x0: f64,
    step: f64,
    inv_step: f64,
    /// Per interval, the Horner coefficients of its cubic in `t`.
    coeffs: Vec<[f64; 4]>,
    /// The antiderivative at each node.
    antiderivative: Vec<f64>,
}

impl HermiteCurve {
    /// The curve through `values` with `slopes` at the nodes `x0 + i step` (at least
    /// two, as many slopes as values), its antiderivative zero at `x = 0` when 0 lies in
    /// the range (else at the first node).
    pub fn from_nodes(x0: f64, step: f64, values: &[f64], slopes: &[f64]) -> HermiteCurve {
        assert!(
            values.len() >= 2 && values.len() == slopes.len(),
            "a Hermite curve needs at least two nodes, each with a value and a slope"
        );
        let coeffs: Vec<[f64; 4]> = values
            .windows(2)
            .zip(slopes.windows(2))
            .map(|(y, d)| hermite_cubic(y[0], d[0] * step, y[1], d[1] * step))
            .collect();
        let mut antiderivative = Vec::with_capacity(values.len());
        let mut e = 0.0;
        antiderivative.push(e);
        for c in &coeffs {
            e += step * cubic_interval_integral(c);
            antiderivative.push(e);
        }
        let mut curve = HermiteCurve::from_parts(x0, step, coeffs, antiderivative);
        if let Some(e0) = curve.antiderivative(0.0) {
            for e in &mut curve.antiderivative {
                *e -= e0;
            }
        }
        curve
    }

    /// The curve of the given cubics (one per interval, Horner coefficients in `t`) on
    /// the nodes `x0 + i step`, with the antiderivative at each node as given (one more
    /// than cubics): for a caller that builds its intervals, or anchors the
    /// antiderivative, its own way.
    pub fn from_parts(
        x0: f64,
        step: f64,
        coeffs: Vec<[f64; 4]>,
        node_antiderivative: Vec<f64>,
    ) -> HermiteCurve {
        assert!(
            !coeffs.is_empty() && node_antiderivative.len() == coeffs.len() + 1 && step > 0.0,
            "a Hermite curve needs at least one interval, a positive step and one antiderivative per node"
        );
        HermiteCurve {
            x0,
            step,
            inv_step: 1.0 / step,
            coeffs,
            antiderivative: node_antiderivative,
        }
    }

    /// Number of intervals (one less than the nodes).
    #[inline]
    pub fn intervals(&self) -> usize {
        self.coeffs.len()
    }

    /// The first node.
    #[inline]
    pub fn x0(&self) -> f64 {
        self.x0
    }

    /// The node spacing.
    #[inline]
    pub fn step(&self) -> f64 {
        self.step
    }

    /// The tabulated range (first node, last node).
    pub fn range(&self) -> (f64, f64) {
        (self.x0, self.x0 + self.step * self.intervals() as f64)
    }

    /// The cubic of interval `i` (Horner coefficients in `t`).
    #[inline]
    pub fn coefficients(&self, i: usize) -> &[f64; 4] {
        &self.coeffs[i]
    }

    /// The antiderivative at node `i`.
    #[inline]
    pub fn node_antiderivative(&self, i: usize) -> f64 {
        self.antiderivative[i]
    }

    /// The interval that holds `x` and where in it (`t` in `[0, 1]`); `None` outside the
    /// range (or NaN). The last node belongs to the last interval.
    #[inline(always)]
    pub fn locate(&self, x: f64) -> Option<(usize, f64)> {
        let u = (x - self.x0) * self.inv_step;
        if u.is_nan() || u < 0.0 {
            return None; // below the range, or NaN
        }
        let n = self.coeffs.len();
        let i = u as usize;
        if i < n {
            Some((i, u - i as f64))
        } else if i == n && u == n as f64 {
            Some((n - 1, 1.0))
        } else {
            None
        }
    }

    /// The interpolant at `t` of interval `i`.
    #[inline(always)]
    pub fn value_at(&self, i: usize, t: f64) -> f64 {
        cubic_value(&self.coeffs[i], t)
    }

    /// The interpolant's slope (per unit of x) at `t` of interval `i`.
    #[inline(always)]
    pub fn slope_at(&self, i: usize, t: f64) -> f64 {
        cubic_slope(&self.coeffs[i], t) * self.inv_step
    }

    /// The antiderivative at `t` of interval `i`.
    #[inline]
    pub fn antiderivative_at(&self, i: usize, t: f64) -> f64 {
        self.antiderivative[i] + self.step * cubic_integral(&self.coeffs[i], t)
    }

    /// The interpolant at `x`; `None` outside the range (or NaN).
    #[inline(always)]
    pub fn value(&self, x: f64) -> Option<f64> {
        let (i, t) = self.locate(x)?;
        Some(self.value_at(i, t))
    }

    /// The interpolant and its slope at `x` (the cubic's own); `None` outside the range.
    #[inline]
    pub fn value_and_slope(&self, x: f64) -> Option<(f64, f64)> {
        let (i, t) = self.locate(x)?;
        Some((self.value_at(i, t), self.slope_at(i, t)))
    }

    /// The antiderivative at `x`; `None` outside the range.
    #[inline]
    pub fn antiderivative(&self, x: f64) -> Option<f64> {
        let (i, t) = self.locate(x)?;
        Some(self.antiderivative_at(i, t))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cubic_is_interpolated_exactly_with_its_integral() {
        let f = |x: f64| (x * x * x - 4.0 * x, 3.0 * x * x - 4.0);
        let n = 40;
        let xs: Vec<f64> = (0..=n)
            .map(|i| -10.0 + 20.0 * i as f64 / n as f64)
            .collect();
        let (v, d): (Vec<f64>, Vec<f64>) = xs.iter().map(|&x| f(x)).unzip();
        let c = HermiteCurve::from_nodes(-10.0, 0.5, &v, &d);
        assert_eq!(c.range(), (-10.0, 10.0));
        for x in [-10.0, -9.9, -3.3, 0.0, 1.7, 9.99, 10.0] {
            let (y, s) = c.value_and_slope(x).unwrap();
            assert!((y - f(x).0).abs() < 1e-9, "{x}: {y}");
            assert!((s - f(x).1).abs() < 1e-9, "{x}: {s}");
            let e = c.antiderivative(x).unwrap();
            assert!(
                (e - (x.powi(4) / 4.0 - 2.0 * x * x)).abs() < 1e-9,
                "{x}: {e}"
            );
        }
        assert_eq!(c.value(10.01), None);
        assert_eq!(c.value(-10.01), None);
        assert_eq!(c.value(f64::NAN), None);
        assert_eq!(c.locate(10.0), Some((39, 1.0)));
    }

    #[test]
    fn the_horner_forms_agree_with_the_hermite_basis() {
        let (y0, d0, y1, d1) = (1.5, -0.7, -2.25, 3.0);
        let c = hermite_cubic(y0, d0, y1, d1);
        for t in [0.0, 0.1, 0.5, 0.77, 1.0] {
            let (t2, t3) = (t * t, t * t * t);
            let basis = (2.0 * t3 - 3.0 * t2 + 1.0) * y0
                + (t3 - 2.0 * t2 + t) * d0
                + (-2.0 * t3 + 3.0 * t2) * y1
                + (t3 - t2) * d1;
            assert!((cubic_value(&c, t) - basis).abs() < 1e-14, "{t}");
        }
        assert!((cubic_slope(&c, 0.0) - d0).abs() < 1e-14);
        assert!((cubic_slope(&c, 1.0) - d1).abs() < 1e-14);
        assert!((cubic_integral(&c, 1.0) - cubic_interval_integral(&c)).abs() < 1e-14);
    }
}
