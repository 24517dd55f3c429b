//! A device whose curve is its tables' curve warped in x, the truth of a curve worked out
//! from the curve alone, and the loops that commission a plant.
//!
//! The warp is a smooth monotone map (piecewise cubic Hermite with Fritsch-Carlson
//! slopes, so its derivative is continuous and positive): the warped curve at `x` is the
//! table's force at `u(x)`, with `u` taking the plant's equilibria to the table's. Its
//! zeros lie where the warp puts them, and its extreme forces (the switching thresholds)
//! keep the table's values, at the mapped positions. Unlike
//! [`crate::foreign::Curve::warped`] (piecewise linear), the stiffness has no steps.
//!
//! [`Truth`] is computed from a force function only: its zeros (bisection on a grid) and
//! its extremes between them (golden-section refinement), never from a table's analysis.

use dttm_core::commissioning::{CommissionConfig, CommissionError, Commissioner, Record};
use dttm_core::controller::Reading;
use dttm_core::table::DeviceTable;

use crate::foreign::Curve;

/// A monotone cubic Hermite map through knots `(to[i], from[i])`, linear beyond the
/// ends with slope 1.
#[derive(Debug, Clone)]
pub struct Warp {
    to: [f64; 5],
    from: [f64; 5],
    slope: [f64; 5],
}

impl Warp {
    /// The map taking `to` (the plant's D, u-, C, u+, U, increasing) to `from` (the
    /// table's, increasing).
    pub fn new(from: [f64; 5], to: [f64; 5]) -> Warp {
        let secant: Vec<f64> = (0..4)
            .map(|i| (from[i + 1] - from[i]) / (to[i + 1] - to[i]))
            .collect();
        let mut slope = [1.0; 5];
        for i in 1..4 {
            let (a, b) = (secant[i - 1], secant[i]);
            // Fritsch-Carlson: the harmonic mean keeps each segment monotone.
            slope[i] = 2.0 * a * b / (a + b);
        }
        // The outer knots meet the slope-1 continuation; kept below 3 secants.
        slope[0] = 1.0_f64.min(3.0 * secant[0]);
        slope[4] = 1.0_f64.min(3.0 * secant[3]);
        Warp { to, from, slope }
    }

    /// `u(x)` and `du/dx`.
    pub fn eval(&self, x: f64) -> (f64, f64) {
        let (t, f, m) = (&self.to, &self.from, &self.slope);
        if x <= t[0] {
            return (f[0] + m[0] * (x - t[0]), m[0]);
        }
        if x >= t[4] {
            return (f[4] + m[4] * (x - t[4]), m[4]);
        }
        let i = (0..4).find(|&i| x <= t[i + 1]).unwrap_or(3);
        let h = t[i + 1] - t[i];
        let s = (x - t[i]) / h;
        let (h00, h10, h01, h11) = (
            2.0 * s * s * s - 3.0 * s * s + 1.0,
            s * s * s - 2.0 * s * s + s,
            -2.0 * s * s * s + 3.0 * s * s,
            s * s * s - s * s,
        );
        let u = h00 * f[i] + h10 * h * m[i] + h01 * f[i + 1] + h11 * h * m[i + 1];
        let (d00, d10, d01, d11) = (
            6.0 * s * s - 6.0 * s,
            3.0 * s * s - 4.0 * s + 1.0,
            -6.0 * s * s + 6.0 * s,
            3.0 * s * s - 2.0 * s,
        );
        let du = (d00 * f[i] + d01 * f[i + 1]) / h + d10 * m[i] + d11 * m[i + 1];
        (u, du)
    }
}

/// The table's own curve (its cubics, and their derivative), as a plant curve on the
/// table's range (0.01 um nodes).
pub fn table_curve(table: &DeviceTable) -> Curve {
    let f = &table.force;
    let (lo, hi) = (f64::from(f.x_min_um), f64::from(f.x_max_um()));
    Curve::from_fn(lo, hi, 0.01, |x| {
        let xf = (x as f32).clamp(f.x_min_um, f.x_max_um());
        (
            f64::from(f.force_un(xf).unwrap_or(0.0)),
            f64::from(f.stiffness_un_per_um(xf).unwrap_or(0.0)),
        )
    })
}

/// The table's equilibria D, u-, C, u+, U.
pub fn table_equilibria(table: &DeviceTable) -> [f64; 5] {
    let e = &table.equilibria;
    [
        e.down_um,
        e.unstable_low_um,
        e.center_um,
        e.unstable_high_um,
        e.up_um,
    ]
    .map(f64::from)
}

/// `base` warped so that its equilibria `from` lie at `to`.
pub fn warped_curve(base: &Curve, from: [f64; 5], to: [f64; 5]) -> Curve {
    let w = Warp::new(from, to);
    let (lo, hi) = base.range_um();
    // The range whose image lies in the base's.
    let (lo, hi) = (
        to[0] - (from[0] - lo) / w.slope[0],
        to[4] + (hi - from[4]) / w.slope[4],
    );
    Curve::from_fn(lo, hi, 0.01, |x| {
        let (u, du) = w.eval(x);
        let (f, k) = base.eval(u);
        (f, k * du)
    })
}

/// `eq` with its stable outer points moved `fraction` of the way to center (the
/// unstable points and center kept).
pub fn stable_points_inward(eq: [f64; 5], fraction: f64) -> [f64; 5] {
    let [d, ul, c, uh, u] = eq;
    [d + fraction * (c - d), ul, c, uh, u - fraction * (u - c)]
}

/// What a curve says of its device: equilibria and static thresholds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Truth {
    /// D, u-, C, u+, U, um.
    pub equilibria: [f64; 5],
    /// The thresholds in the commissioning's leg order (center -> up: max F on [C, u+];
    /// center -> down: min F on [u-, C]; up -> center: min F on [u+, U]; down -> center:
    /// max F on [D, u-]), uN.
    pub thresholds_un: [f64; 4],
}

/// The truth of the force curve `f` on `[lo, hi]`: its zeros on a 0.01 um grid refined
/// by bisection (the five around the stable zero nearest 0), and its extremes between
/// them (the grid's, refined by golden sections). `None` when not tristable there.
pub fn truth_of(mut f: impl FnMut(f64) -> f64, lo: f64, hi: f64) -> Option<Truth> {
    let step = 0.01;
    let n = ((hi - lo) / step) as usize;
    let xs: Vec<f64> = (0..=n).map(|i| lo + i as f64 * step).collect();
    let fs: Vec<f64> = xs.iter().map(|&x| f(x)).collect();
    let mut zeros = Vec::new();
    for i in 0..n {
        let (a, b) = (fs[i], fs[i + 1]);
        if a.signum() != b.signum() && a != 0.0 {
            let (mut l, mut h) = (xs[i], xs[i + 1]);
            let fl = f(l);
            for _ in 0..50 {
                let m = 0.5 * (l + h);
                if f(m).signum() == fl.signum() {
                    l = m;
                } else {
                    h = m;
                }
            }
            // Rising: stable.
            zeros.push((0.5 * (l + h), b > a));
        }
    }
    let c = zeros
        .iter()
        .enumerate()
        .filter(|(_, z)| z.1)
        .min_by(|a, b| a.1 .0.abs().total_cmp(&b.1 .0.abs()))?
        .0;
    if c < 2 || c + 2 >= zeros.len() {
        return None;
    }
    let eq = [
        zeros[c - 2].0,
        zeros[c - 1].0,
        zeros[c].0,
        zeros[c + 1].0,
        zeros[c + 2].0,
    ];
    let mut extreme = |a: f64, b: f64, max: bool| -> f64 {
        let sign = if max { 1.0 } else { -1.0 };
        let (mut best_x, mut best) = (a, f64::NEG_INFINITY);
        for (&x, &fx) in xs.iter().zip(&fs) {
            if x >= a && x <= b && sign * fx > best {
                best = sign * fx;
                best_x = x;
            }
        }
        let (mut l, mut h) = (best_x - step, best_x + step);
        let g = 0.5 * (5f64.sqrt() - 1.0);
        for _ in 0..60 {
            let (m1, m2) = (h - g * (h - l), l + g * (h - l));
            if sign * f(m1) > sign * f(m2) {
                h = m2;
            } else {
                l = m1;
            }
        }
        f(0.5 * (l + h))
    };
    let [d, ul, cc, uh, u] = eq;
    let thresholds_un = [
        extreme(cc, uh, true),
        extreme(ul, cc, false),
        extreme(uh, u, false),
        extreme(d, ul, true),
    ];
    Some(Truth {
        equilibria: eq,
        thresholds_un,
    })
}

/// Runs a commissioning to its end: every `period_us` the reading is `x_um()` (the
/// plant's position), and `advance(force, period)` moves the plant. Returns the result
/// and the simulated time. Gives up (`None`) after 10 s of simulated time.
pub fn commission(
    table: &DeviceTable,
    cfg: CommissionConfig,
    mut x_um: impl FnMut() -> f64,
    mut advance: impl FnMut(f64, f64),
) -> Option<(Result<Record, CommissionError>, u64)> {
    let mut c = Commissioner::new(table, cfg);
    let period = u64::from(cfg.period_us);
    let mut now = 0_u64;
    // DTTM_COMMISSION_TRACE=path writes every step (us, um, uN) there.
    let mut trace = std::env::var_os("DTTM_COMMISSION_TRACE")
        .and_then(|p| std::fs::File::create(p).ok())
        .map(std::io::BufWriter::new);
    while now < 10_000_000 {
        let reading = Reading {
            x_um: x_um() as f32,
            at_us: now,
        };
        let out = c.step(now, Some(reading));
        if let Some(w) = trace.as_mut() {
            use std::io::Write;
            let _ = writeln!(w, "{now},{:.4},{:.3}", reading.x_um, out.force_un);
        }
        assert!(out.force_un.is_finite());
        assert!(
            out.force_un <= cfg.limits.max_up_un && out.force_un >= -cfg.limits.max_down_un,
            "force {} beyond the limits",
            out.force_un
        );
        if let Some(done) = out.done {
            return Some((done, now));
        }
        advance(f64::from(out.force_un), period as f64);
        now += period;
    }
    None
}
