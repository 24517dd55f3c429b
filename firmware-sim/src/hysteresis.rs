//! A device whose parts snap, as the plant meets it: each branch exact up to the model's
//! snap, the step that crosses a snap split there, the energy a snap releases counted, and
//! the true state judged on the branch the parts are on.
//!
//! Where a part snaps (docs/model.md), the force of its path jumps at one x: the
//! part's branch of minima ends at a fold and the part falls onto another branch. The
//! plant's tables ([`crate::force_table`]) hold the loading and the return path on a grid
//! of 0.01 um; the grid interval that holds a snap is represented here by two pieces that
//! meet at the model's snap x ([`SnapInterval`]):
//!
//! - **before the snap**, the old branch from the node before it to the fold. Near a fold
//!   a branch's force goes as `F_fold + p sqrt(x_fold - x)` (the part's unknowns do, and
//!   the force is a smooth function of them and x), so its stiffness diverges there and a
//!   cubic cannot follow it: the piece is `F_fold + p sqrt(u) + q u`, u = x_fold - x,
//!   through the node's force and stiffness and the model's force at the fold;
//! - **after the snap**, the new branch from the fold to the node after it: the cubic
//!   Hermite polynomial of the model's force and stiffness at both ends (the new branch is
//!   regular there).
//!
//! Each piece's energy is its force's integral from its own node (whose energy the
//! table anchors), so on each branch F = dE/dx, and the energy drops at the snap by what
//! the model says the snap releases ([`SnapInterval::released_pj`]).
//!
//! The plant ([`crate::plant::Plant::step`]) splits an integration step that carries the
//! shuttle across a snap of the branch it is on at the snap's x, so that the work the
//! jump of force does is neither smeared nor misplaced (RK4 across a jump of 10 uN errs by
//! a fraction of a pJ per crossing); the energy released is counted in
//! [`crate::plant::Plant::snap_released_pj`]: without damping, kinetic plus device energy
//! plus what the snaps released stays constant.
//!
//! Promises: a [`SnapInterval`] answers for every x of its interval, finite; its force is
//! the old branch's for x below the snap (in the interval's own direction of travel) and
//! the new branch's beyond it, both ends matching the table's nodes; a device without
//! snaps never builds one, so its curve is the plain Hermite table, bit for bit.

use dttm_core::table::DeviceTable;
use dttm_tables::analysis::{State as TruthState, Tristable};
use dttm_tables::curve;
use dttm_tables::force_model::CurvePoint;
use dttm_tables::path::{PathKind, Snap};

/// One grid interval `[x0, x1]` of a path that holds a snap at `s_um`: the old branch on
/// `[x0, s]`, the new one on `[s, x1]` (the path runs upwards in x; on the return path
/// above center and the loading path below it, "old" is the branch the shuttle leaves
/// coming in, which in x lies on the other side, see [`SnapInterval::new`]).
#[derive(Debug, Clone, PartialEq)]
pub struct SnapInterval {
    /// The grid interval's index in its path table.
    pub index: usize,
    /// Its nodes, um.
    pub x0_um: f64,
    /// Its upper node, um.
    pub x1_um: f64,
    /// The model's snap, um.
    pub s_um: f64,
    /// The piece on `[x0, s]`.
    low: Piece,
    /// The piece on `[s, x1]`.
    high: Piece,
    /// Node energies, pJ (the table's, anchored per stretch).
    e0_pj: f64,
    e1_pj: f64,
}

/// A branch between a node and the fold or the snap's landing point.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Piece {
    /// The branch that ends at the fold at `s`: `f_s + p sqrt(|s - x|) + q |s - x|`.
    Fold { s: f64, f_s: f64, p: f64, q: f64 },
    /// A regular stretch from `a` over `h` um: Horner coefficients of F(t), t = (x - a) / h.
    Cubic { a: f64, h: f64, c: [f64; 4] },
}

impl Piece {
    /// A branch ending at the fold `s` (force `f_s` there), through the node `n` (force
    /// `f_n`, stiffness `k_n`).
    fn fold(s: f64, f_s: f64, n: f64, f_n: f64, k_n: f64) -> Piece {
        let d = (s - n).abs();
        if d < 1e-9 {
            // The node is the fold: nothing to follow.
            return Piece::Fold {
                s,
                f_s,
                p: 0.0,
                q: 0.0,
            };
        }
        // u = |s - x| grows from the fold towards the node; dF/du = -k_n * sign(s - n)
        // at the node, i.e. along u the slope is `g`.
        let g = if s > n { -k_n } else { k_n };
        // F(d) = f_n and dF/du(d) = p / (2 sqrt d) + q = g.
        let sd = d.sqrt();
        let p = 2.0 * (f_n - f_s - g * d) / sd;
        let q = g - p / (2.0 * sd);
        if p.is_finite() && q.is_finite() {
            Piece::Fold { s, f_s, p, q }
        } else {
            // Linear between the two: finite whatever the node's stiffness.
            Piece::Fold {
                s,
                f_s,
                p: 0.0,
                q: (f_n - f_s) / d,
            }
        }
    }

    /// The Hermite cubic from `(a, f_a, k_a)` to `(b, f_b, k_b)`: one interval of the
    /// production interpolant ([`dttm_tables::curve`]), on a stretch of its own length
    /// (from a table node to the snap), not on the table's even grid.
    fn cubic(a: f64, f_a: f64, k_a: f64, b: f64, f_b: f64, k_b: f64) -> Piece {
        let h = b - a;
        if h.abs() < 1e-12 {
            return Piece::Cubic {
                a,
                h: 1.0,
                c: [0.5 * (f_a + f_b), 0.0, 0.0, 0.0],
            };
        }
        Piece::Cubic {
            a,
            h,
            c: curve::hermite_cubic(f_a, k_a * h, f_b, k_b * h),
        }
    }

    fn force_un(&self, x: f64) -> f64 {
        match *self {
            Piece::Fold { s, f_s, p, q } => {
                let u = (s - x).abs();
                f_s + p * u.sqrt() + q * u
            }
            Piece::Cubic { a, h, c } => curve::cubic_value(&c, (x - a) / h),
        }
    }

    fn stiffness_un_per_um(&self, x: f64) -> f64 {
        match *self {
            Piece::Fold { s, p, q, .. } => {
                // dF/dx = dF/du du/dx, du/dx = -sign(s - x); finite a hair from the fold.
                let u = (s - x).abs().max(1e-12);
                let dfdu = p / (2.0 * u.sqrt()) + q;
                if s > x {
                    -dfdu
                } else {
                    dfdu
                }
            }
            Piece::Cubic { a, h, c } => curve::cubic_slope(&c, (x - a) / h) / h,
        }
    }

    /// The integral of the force from `from` to `x` along x, pJ.
    fn integral_pj(&self, from: f64, x: f64) -> f64 {
        match *self {
            Piece::Fold { s, f_s, p, q } => {
                // With u = |s - x|: dx = -sign(s - x) du, F(u) = f_s + p u^1/2 + q u.
                let prim = |u: f64| f_s * u + 2.0 / 3.0 * p * u * u.sqrt() + 0.5 * q * u * u;
                let (u0, u1) = ((s - from).abs(), (s - x).abs());
                let sign = if s >= from.max(x) { -1.0 } else { 1.0 };
                sign * (prim(u1) - prim(u0))
            }
            Piece::Cubic { a, h, c } => {
                // `curve::cubic_integral` times h, with the product in this order (h t
                // first) so that a snapping device's energies stay bit for bit.
                let prim = |x: f64| {
                    let t = (x - a) / h;
                    h * t * (c[0] + t * (c[1] / 2.0 + t * (c[2] / 3.0 + t * c[3] / 4.0)))
                };
                prim(x) - prim(from)
            }
        }
    }
}

impl SnapInterval {
    /// The interval `[n0, n1]` (the table's node points on either side, each on its own
    /// branch) of a path that snaps at `snap`. The path's direction of travel decides
    /// which branch is the old one: the loading path runs out from center (upwards above
    /// center, downwards below it), the return path in (downwards above center). The node
    /// the travel comes from is on the old branch, the one it goes to on the new.
    pub fn new<P: CurvePoint>(index: usize, n0: &P, n1: &P, snap: &Snap<P>) -> SnapInterval {
        let s = snap.x_um;
        let (x0, x1) = (n0.x_um(), n1.x_um());
        // Travels upwards in x: out above center on the loading path, in below center on
        // the return path.
        let upwards = match snap.path {
            PathKind::Loading => s > 0.0,
            PathKind::Return => s < 0.0,
        };
        let (old, new) = (&snap.before, &snap.after);
        let (low, high) = if upwards {
            (
                Piece::fold(
                    s,
                    old.force_un(),
                    x0,
                    n0.force_un(),
                    n0.stiffness_un_per_um(),
                ),
                Piece::cubic(
                    s,
                    new.force_un(),
                    new.stiffness_un_per_um(),
                    x1,
                    n1.force_un(),
                    n1.stiffness_un_per_um(),
                ),
            )
        } else {
            (
                Piece::cubic(
                    x0,
                    n0.force_un(),
                    n0.stiffness_un_per_um(),
                    s,
                    new.force_un(),
                    new.stiffness_un_per_um(),
                ),
                Piece::fold(
                    s,
                    old.force_un(),
                    x1,
                    n1.force_un(),
                    n1.stiffness_un_per_um(),
                ),
            )
        };
        SnapInterval {
            index,
            x0_um: x0,
            x1_um: x1,
            s_um: s.clamp(x0, x1),
            low,
            high,
            e0_pj: f64::NAN,
            e1_pj: f64::NAN,
        }
    }

    /// Sets the node energies (the table's, once its stretches are anchored).
    pub fn set_node_energies(&mut self, e0_pj: f64, e1_pj: f64) {
        self.e0_pj = e0_pj;
        self.e1_pj = e1_pj;
    }

    fn piece(&self, x_um: f64) -> &Piece {
        if x_um < self.s_um {
            &self.low
        } else {
            &self.high
        }
    }

    /// Force at `x_um` in the interval, uN.
    #[inline]
    pub fn force_un(&self, x_um: f64) -> f64 {
        self.piece(x_um).force_un(x_um)
    }

    /// Stiffness at `x_um` in the interval, uN/um (large next to the fold: a branch's
    /// stiffness diverges there).
    pub fn stiffness_un_per_um(&self, x_um: f64) -> f64 {
        self.piece(x_um).stiffness_un_per_um(x_um)
    }

    /// Energy at `x_um`, pJ: on each side of the snap, its node's energy plus the
    /// integral of the piece's force from there.
    pub fn energy_pj(&self, x_um: f64) -> f64 {
        if x_um < self.s_um {
            self.e0_pj + self.low.integral_pj(self.x0_um, x_um)
        } else {
            self.e1_pj - self.high.integral_pj(x_um, self.x1_um)
        }
    }

    /// Energy the snap releases, pJ: the branch the shuttle leaves less the branch it
    /// lands on, at the snap (positive: the part rings the difference away).
    pub fn released_pj(&self) -> f64 {
        let below = self.e0_pj + self.low.integral_pj(self.x0_um, self.s_um);
        let above = self.e1_pj - self.high.integral_pj(self.s_um, self.x1_um);
        // The old branch is below the snap when the path runs upwards through it.
        if matches!(self.low, Piece::Fold { .. }) {
            below - above
        } else {
            above - below
        }
    }

    /// The force on each side of the snap, uN: (old branch, new branch).
    pub fn forces_at_snap_un(&self) -> (f64, f64) {
        let (lo, hi) = (self.low.force_un(self.s_um), self.high.force_un(self.s_um));
        if matches!(self.low, Piece::Fold { .. }) {
            (lo, hi)
        } else {
            (hi, lo)
        }
    }
}

/// A copy of `table` without its return path (kept for the rest of the process, as the
/// controller holds `&'static` tables): the tables a generator that did not tell the two
/// paths apart would have made, for measuring what the direction-aware release buys.
/// `table` itself when it has none.
pub fn without_return_path(table: &'static DeviceTable) -> &'static DeviceTable {
    if table.return_path.is_none() {
        return table;
    }
    Box::leak(Box::new(DeviceTable {
        return_path: None,
        ..*table
    }))
}

/// The state whose basin holds `x_um` on the branch the parts are on: `on` is the path
/// whose force holds at `x_um` (the plant's [`crate::force_table::DeviceCurve::path_at`]).
/// On the return path's branch the basin edge is the return path's point of no return
/// (a shuttle at rest between it and the loading path's falls back out, not in); on the
/// loading path's, the loading path's. For a device without snaps the two are one and
/// this is [`Tristable::classify`].
pub fn classify_on_branch(truth: &Tristable, on: PathKind, x_um: f64) -> TruthState {
    let (low, high) = match on {
        PathKind::Loading => (truth.unstable_low_um, truth.unstable_high_um),
        PathKind::Return => (truth.return_unstable_low_um, truth.return_unstable_high_um),
    };
    if x_um < truth.center_um {
        if x_um < low {
            TruthState::Down
        } else {
            TruthState::Center
        }
    } else if x_um > high {
        TruthState::Up
    } else {
        TruthState::Center
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fold_piece_meets_its_node_in_force_and_slope() {
        // A branch that is exactly F = 3 + 2 sqrt(s - x) - 0.5 (s - x) near a fold at s.
        let s = 11.0575;
        let exact = |x: f64| 3.0 + 2.0 * (s - x).sqrt() - 0.5 * (s - x);
        let dexact = |x: f64| -(1.0 / (s - x).sqrt()) + 0.5;
        let n = 11.05;
        let p = Piece::fold(s, exact(s), n, exact(n), dexact(n));
        for x in [11.05, 11.052, 11.055, 11.0574, 11.057_499_9] {
            assert!(
                (p.force_un(x) - exact(x)).abs() < 1e-9,
                "x = {x}: {} against {}",
                p.force_un(x),
                exact(x)
            );
        }
        // Its energy is its force's integral: a central difference of it is the force.
        for x in [11.051, 11.056] {
            let d = 1e-5;
            let de = (p.integral_pj(n, x + d) - p.integral_pj(n, x - d)) / (2.0 * d);
            assert!((de - p.force_un(x)).abs() < 1e-6, "x = {x}: {de}");
            assert!((p.stiffness_un_per_um(x) - dexact(x)).abs() < 1e-6);
        }
        // Mirrored: a fold below its node (a branch that ends coming down in x).
        let exact_m = |x: f64| 3.0 + 2.0 * (x + s).sqrt();
        let q = Piece::fold(-s, 3.0, -n, exact_m(-n), 1.0 / (-n + s).sqrt());
        for x in [-11.05, -11.053, -11.0575] {
            assert!((q.force_un(x) - exact_m(x)).abs() < 1e-9, "x = {x}");
        }
        let d = 1e-5;
        let x = -11.052;
        let de = (q.integral_pj(-n, x + d) - q.integral_pj(-n, x - d)) / (2.0 * d);
        assert!((de - q.force_un(x)).abs() < 1e-6, "{de}");
    }

    #[test]
    fn a_cubic_piece_is_the_hermite_interpolant() {
        // Exact for a cubic: F = x^3 - 2x.
        let f = |x: f64| x * x * x - 2.0 * x;
        let k = |x: f64| 3.0 * x * x - 2.0;
        let (a, b) = (1.3, 1.31);
        let p = Piece::cubic(a, f(a), k(a), b, f(b), k(b));
        for x in [1.3, 1.303, 1.309, 1.31] {
            assert!((p.force_un(x) - f(x)).abs() < 1e-12, "x = {x}");
            assert!((p.stiffness_un_per_um(x) - k(x)).abs() < 1e-9, "x = {x}");
        }
        let prim = |x: f64| x.powi(4) / 4.0 - x * x;
        assert!((p.integral_pj(a, 1.307) - (prim(1.307) - prim(a))).abs() < 1e-13);
    }

    fn tri() -> Tristable {
        let e = dttm_tables::analysis::Extreme {
            x_um: 0.0,
            force_un: 0.0,
        };
        Tristable {
            down_um: -21.162,
            unstable_low_um: -10.241,
            center_um: 0.0,
            unstable_high_um: 10.241,
            up_um: 21.162,
            max_down_low: e,
            min_low_center: e,
            max_center_high: e,
            min_high_up: e,
            return_unstable_low_um: -8.598,
            return_unstable_high_um: 8.598,
        }
    }

    #[test]
    fn between_the_two_points_of_no_return_the_branch_decides() {
        let t = tri();
        // At 9.5 um a part on the loading branch falls back to center; one on the return
        // branch (come in from up) falls back out to up.
        assert_eq!(
            classify_on_branch(&t, PathKind::Loading, 9.5),
            TruthState::Center
        );
        assert_eq!(
            classify_on_branch(&t, PathKind::Return, 9.5),
            TruthState::Up
        );
        assert_eq!(
            classify_on_branch(&t, PathKind::Return, -9.5),
            TruthState::Down
        );
        assert_eq!(
            classify_on_branch(&t, PathKind::Loading, -9.5),
            TruthState::Center
        );
        // Outside the gap both agree with the plain basins.
        for x in [-20.0, -11.0, -8.0, 0.0, 8.0, 11.0, 20.0] {
            for on in [PathKind::Loading, PathKind::Return] {
                assert_eq!(classify_on_branch(&t, on, x), t.classify(x), "{on} at {x}");
            }
        }
    }
}
