//! Equilibria, tristability and the switching thresholds of docs/switching.md.
//!
//! The force curve is sampled on a grid over the analysis range, every sign change of
//! the force is refined to 1e-6 um (safeguarded Newton with the exact stiffness), and
//! every extreme of the force between two equilibria is refined to where the stiffness
//! vanishes. All forces are whole-device forces in uN, positive upwards.
//!
//! Every function runs on either model through [`ForceModel`] (`analyse(&Device)` for the
//! paper's PRBM, `analyse(&BeamDevice)` or `analyse(&Model)` likewise).

use crate::force_model::{CurvePoint, ForceModel};
use crate::model::{PartName, SolveError, MAX_STEP_UM};
use crate::path::{PathKind, Snap, SolvedPath};

/// Grid spacing used to find sign changes of the force and its extremes, um.
pub const GRID_STEP_UM: f64 = 0.05;
/// Equilibria are located to this accuracy, um.
pub const ROOT_TOL_UM: f64 = 1e-6;

/// Stable or unstable, from the sign of dF/dx.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stability {
    /// dF/dx > 0: a restoring force on both sides.
    Stable,
    /// dF/dx < 0.
    Unstable,
}

impl Stability {
    /// `"stable"` or `"unstable"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Stability::Stable => "stable",
            Stability::Unstable => "unstable",
        }
    }
}

/// A zero of the force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Equilibrium {
    /// Position, um.
    pub x_um: f64,
    /// Whether it is a minimum of the energy along x.
    pub kind: Stability,
    /// dF/dx there, uN/um.
    pub stiffness_un_per_um: f64,
    /// Energy there, pJ.
    pub energy_pj: f64,
    /// Residual force there, uN.
    pub force_un: f64,
}

/// The three stable states (dttm-core's, shared with the firmware).
pub use dttm_core::table::State;
/// A switching window (dttm-core's); the analysis's are of `f64`.
pub use dttm_core::table::SwitchWindow;

/// An extreme of the force on an interval between equilibria.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Extreme {
    /// Where it occurs, um.
    pub x_um: f64,
    /// Its value, uN.
    pub force_un: f64,
}

/// One of the six switches of docs/switching.md: its window (the constant forces strictly
/// between the bounds make it; `None`: unbounded on that side) and where on the curve
/// each bound comes from. It reads as its window (`t.from`, `t.to`, `t.width_un()`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    /// From, to and the bounds, uN.
    pub window: SwitchWindow<f64>,
    /// Where on the curve the lower bound is the force, um.
    pub force_min_at_um: Option<f64>,
    /// Where on the curve the upper bound is the force, um.
    pub force_max_at_um: Option<f64>,
}

impl std::ops::Deref for Transition {
    type Target = SwitchWindow<f64>;
    fn deref(&self) -> &SwitchWindow<f64> {
        &self.window
    }
}

impl Transition {
    /// The lower bound, uN.
    pub fn force_min_un(&self) -> Option<f64> {
        self.window.force_min_un
    }
    /// The upper bound, uN.
    pub fn force_max_un(&self) -> Option<f64> {
        self.window.force_max_un
    }
    /// The lower bound and where it comes from.
    pub fn force_min(&self) -> Option<Extreme> {
        extreme(self.force_min_at_um, self.window.force_min_un)
    }
    /// The upper bound and where it comes from.
    pub fn force_max(&self) -> Option<Extreme> {
        extreme(self.force_max_at_um, self.window.force_max_un)
    }
    /// Whether some constant force makes this switch.
    pub fn is_possible(&self) -> bool {
        self.width_un() > 0.0
    }
}

fn extreme(x_um: Option<f64>, force_un: Option<f64>) -> Option<Extreme> {
    Some(Extreme {
        x_um: x_um?,
        force_un: force_un?,
    })
}

/// The positions and force extremes of a tristable device (D < u- < C < u+ < U).
///
/// Positions and the thresholds leaving center come from the loading path; the
/// extremes that bound a switch leaving an outer state come from the return path, which
/// is the loading path for a design whose parts do not snap (docs/model.md). A
/// point of no return is an unstable zero of its path's force, or a snap through which
/// the force changes sign.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tristable {
    /// Stable down position D, um.
    pub down_um: f64,
    /// Unstable position between D and C, um.
    pub unstable_low_um: f64,
    /// Stable center position C, um.
    pub center_um: f64,
    /// Unstable position between C and U, um.
    pub unstable_high_um: f64,
    /// Stable up position U, um.
    pub up_um: f64,
    /// Max F on [D, u-] (positive), on the return path: with u- the return path's.
    pub max_down_low: Extreme,
    /// Min F on [u-, C] (negative): the center -> down threshold.
    pub min_low_center: Extreme,
    /// Max F on [C, u+] (positive): the center -> up threshold.
    pub max_center_high: Extreme,
    /// Min F on [u+, U] (negative), on the return path: with u+ the return path's.
    pub min_high_up: Extreme,
    /// The return path's point of no return between D and C, um: where a shuttle coming
    /// in from down passes the point of no return (`unstable_low_um` when the two paths
    /// are one).
    pub return_unstable_low_um: f64,
    /// The return path's point of no return between C and U, um.
    pub return_unstable_high_um: f64,
}

impl Tristable {
    /// Stable position of a state, um.
    pub fn position_um(&self, s: State) -> f64 {
        match s {
            State::Down => self.down_um,
            State::Center => self.center_um,
            State::Up => self.up_um,
        }
    }

    /// The six transitions of docs/switching.md.
    pub fn transitions(&self) -> Vec<Transition> {
        let t = |from, to, lo: Option<Extreme>, hi: Option<Extreme>| Transition {
            window: SwitchWindow {
                from,
                to,
                force_min_un: lo.map(|e| e.force_un),
                force_max_un: hi.map(|e| e.force_un),
            },
            force_min_at_um: lo.map(|e| e.x_um),
            force_max_at_um: hi.map(|e| e.x_um),
        };
        let lower_of = |a: Extreme, b: Extreme| if a.force_un <= b.force_un { a } else { b };
        let upper_of = |a: Extreme, b: Extreme| if a.force_un >= b.force_un { a } else { b };
        vec![
            t(State::Center, State::Up, Some(self.max_center_high), None),
            t(State::Center, State::Down, None, Some(self.min_low_center)),
            t(
                State::Up,
                State::Center,
                Some(self.min_low_center),
                Some(self.min_high_up),
            ),
            t(
                State::Down,
                State::Center,
                Some(self.max_down_low),
                Some(self.max_center_high),
            ),
            t(
                State::Up,
                State::Down,
                None,
                Some(lower_of(self.min_high_up, self.min_low_center)),
            ),
            t(
                State::Down,
                State::Up,
                Some(upper_of(self.max_down_low, self.max_center_high)),
                None,
            ),
        ]
    }

    /// The state whose basin holds position `x_um` (the unstable positions are the edges;
    /// an edge itself belongs to the center).
    pub fn classify(&self, x_um: f64) -> State {
        if x_um < self.unstable_low_um {
            State::Down
        } else if x_um > self.unstable_high_um {
            State::Up
        } else {
            State::Center
        }
    }
}

/// A part snapping, as the analysis reports it (whole-device values).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SnapEvent {
    /// The part that snaps.
    pub part: PartName,
    /// Where, um.
    pub x_um: f64,
    /// On which path.
    pub path: PathKind,
    /// Whole-device force just before, uN.
    pub force_before_un: f64,
    /// Whole-device force just after, uN.
    pub force_after_un: f64,
    /// Whole-device energy just before, pJ.
    pub energy_before_pj: f64,
    /// Energy released by the snap, pJ.
    pub energy_released_pj: f64,
}

impl SnapEvent {
    fn of<P: CurvePoint>(s: &Snap<P>) -> SnapEvent {
        SnapEvent {
            part: s.part,
            x_um: s.x_um,
            path: s.path,
            force_before_un: s.force_before_un(),
            force_after_un: s.force_after_un(),
            energy_before_pj: s.before.energy_pj(),
            energy_released_pj: s.energy_released_pj(),
        }
    }

    /// Whether the force changes sign through the snap: no equilibrium, the snap is a
    /// point of no return.
    pub fn crosses_zero(&self) -> bool {
        (self.force_before_un > 0.0) != (self.force_after_un > 0.0)
    }
}

/// Everything the tools report about one device.
#[derive(Debug, Clone, PartialEq)]
pub struct Analysis {
    /// The displacement range searched, um.
    pub range_um: (f64, f64),
    /// Every zero of the loading path's force in the range, in increasing x.
    pub equilibria: Vec<Equilibrium>,
    /// Every zero of the return path's force, in increasing x: the same as `equilibria`
    /// when the two paths are one (no part snaps between the outer stable states); empty
    /// when there is no return path (`return_from_um` is `None`).
    pub return_equilibria: Vec<Equilibrium>,
    /// The outer stable states the return path comes in from, (below, above) center: the
    /// loading path's stable zeros farthest out, 0 on a side with none (that side of the
    /// return path is the loading path). `None` when no stable zero lies off center (a
    /// monostable device): then there is no return path.
    pub return_from_um: Option<(f64, f64)>,
    /// Every snap on either path, loading first, each in increasing x.
    pub snaps: Vec<SnapEvent>,
    /// Present when the device is tristable.
    pub tristable: Option<Tristable>,
    /// Present when it is not: a plain statement why.
    pub not_tristable_because: Option<String>,
    /// Largest |force| on the loading path over the range, uN, and where.
    pub peak_force: Extreme,
}

impl Analysis {
    /// The six transitions, empty when the device is not tristable.
    pub fn transitions(&self) -> Vec<Transition> {
        self.tristable.map(|t| t.transitions()).unwrap_or_default()
    }

    /// Whether the return path differs from the loading path (a part snaps between the
    /// outer stable states).
    pub fn has_return_path(&self) -> bool {
        self.snaps.iter().any(|s| s.path == PathKind::Return)
    }
}

/// The default displacement range searched for equilibria: two and a half times the
/// height of the as-fabricated tips above their anchors, at least 10 um.
pub fn default_range_um<M: ForceModel + ?Sized>(device: &M) -> (f64, f64) {
    let h = |g: &crate::design::PartGeometry| {
        g.lc_um * g.theta1o_deg.to_radians().sin().abs()
            + g.ls_um * g.theta2o_deg.to_radians().sin().abs()
    };
    let design = device.design();
    let span = (2.5 * h(&design.upper).max(h(&design.lower))).max(10.0);
    (-span, span)
}

/// Analyses a device over its default range.
pub fn analyse<M: ForceModel + ?Sized>(device: &M) -> Result<Analysis, SolveError> {
    analyse_range(device, default_range_um(device))
}

/// Analyses a device over `[lo, hi]` (which must contain 0).
pub fn analyse_range<M: ForceModel + ?Sized>(
    device: &M,
    range: (f64, f64),
) -> Result<Analysis, SolveError> {
    analyse_on_grid(device, range, GRID_STEP_UM)
}

/// Grid spacing of the cheaper analysis used by design exploration (maps, Monte Carlo),
/// um: five times [`GRID_STEP_UM`], with the same refinement of every root and extreme.
pub const COARSE_GRID_STEP_UM: f64 = 0.25;

/// The search grid of [`analyse_on_grid`]: 0, then `step_um` at most outward to each end.
pub fn search_grid(lo: f64, hi: f64, step_um: f64) -> Vec<f64> {
    let n_hi = (hi / step_um).ceil().max(1.0) as usize;
    let n_lo = (-lo / step_um).ceil().max(1.0) as usize;
    let mut xs = Vec::with_capacity(n_hi + n_lo + 1);
    for i in (1..=n_lo).rev() {
        xs.push(lo * i as f64 / n_lo as f64);
    }
    xs.push(0.0);
    for i in 1..=n_hi {
        xs.push(hi * i as f64 / n_hi as f64);
    }
    xs
}

/// [`analyse_range`] with the sign changes of the force searched on a grid of `step_um`
/// (at most [`MAX_STEP_UM`]); roots and extremes are refined exactly as there, so a
/// coarser grid changes no reported number, only the cost. On a grid coarser than
/// [`GRID_STEP_UM`], an interval whose cubic (Hermite, from the force and stiffness at its
/// ends) comes near zero is searched again at [`GRID_STEP_UM`], so that a close pair of
/// equilibria is not stepped over.
///
/// The loading path decides the equilibria and the thresholds leaving center; when a part
/// snaps between the outer stable states, the return path (solved on the same grid) gives
/// the points of no return and the window bounds of the switches leaving them.
pub fn analyse_on_grid<M: ForceModel + ?Sized>(
    device: &M,
    range: (f64, f64),
    step_um: f64,
) -> Result<Analysis, SolveError> {
    analyse_on_grid_by(device, range, step_um, |xs| device.loading_path(xs))
}

/// The step of the search grid that [`analyse_on_grid`] makes of `step_um` (at most
/// [`MAX_STEP_UM`]; [`GRID_STEP_UM`] for one that is not a positive number).
pub fn analysis_step(step_um: f64) -> f64 {
    if step_um.is_finite() && step_um > 0.0 {
        step_um.min(MAX_STEP_UM)
    } else {
        GRID_STEP_UM
    }
}

/// The displacements at which [`analyse_on_grid`] over `(lo, hi)` with `step_um` solves
/// the loading path.
pub fn analysis_grid((lo, hi): (f64, f64), step_um: f64) -> Vec<f64> {
    search_grid(lo, hi, analysis_step(step_um))
}

/// [`analyse_on_grid`], the loading path at the search grid solved by `loading` (which
/// must give what `device.loading_path` gives: a map shares a part's walk between
/// devices, [`crate::force_model::Model::loading_path_sharing`]).
pub fn analyse_on_grid_by<M: ForceModel + ?Sized>(
    device: &M,
    (lo, hi): (f64, f64),
    step_um: f64,
    loading: impl FnOnce(&[f64]) -> Result<SolvedPath<M::Point>, SolveError>,
) -> Result<Analysis, SolveError> {
    let step_um = analysis_step(step_um);
    let xs = search_grid(lo, hi, step_um);
    let coarse = step_um > GRID_STEP_UM * 1.5;
    let loading = loading(&xs)?;
    // The return path continues the loading path only where a part snaps on it.
    let kept = (!loading.snaps.is_empty()).then(|| loading.clone());
    let load = PathNodes::new(device, loading, PathKind::Loading, coarse)?;
    let load_f = load.features(device)?;

    let peak = load
        .nodes
        .iter()
        .max_by(|p, q| p.p.force_un().abs().total_cmp(&q.p.force_un().abs()))
        .expect("grid is not empty");
    let peak_force = Extreme {
        x_um: peak.p.x_um(),
        force_un: peak.p.force_un(),
    };
    let mut snaps: Vec<SnapEvent> = load.snaps.clone();
    // The return path, in from the outer stable states the device has.
    let return_from_um = outer_stable_states(&load_f.separators);
    let ret = match return_from_um {
        // It differs from the loading path only when a part snaps between those states.
        Some((d, u)) if load.snaps.iter().any(|s| s.x_um > d && s.x_um < u) => {
            let loading = kept.as_ref().expect("kept where a part snaps");
            let rp = device.return_path_after(loading, &xs, (d, u))?;
            let nodes = PathNodes::new(device, rp, PathKind::Return, coarse)?;
            let f = nodes.features(device)?;
            snaps.extend(nodes.snaps.iter().copied());
            Some((nodes, f))
        }
        _ => None,
    };
    let return_equilibria = match (&ret, return_from_um) {
        (Some((_, f)), _) => f.equilibria.clone(),
        (None, Some(_)) => load_f.equilibria.clone(),
        (None, None) => Vec::new(),
    };

    let (tristable, why) = match classify(&load_f.separators) {
        Ok([d, um, cc, up, u]) => {
            // The return path's points of no return: the separator nearest each outer state.
            let (rum, rup) = match &ret {
                None => (um, up),
                Some((_, f)) => {
                    let inner = |a: f64, b: f64, nearest_b: bool| {
                        let v = f
                            .separators
                            .iter()
                            .filter(|s| s.kind != 'S' && s.x_um > a && s.x_um < b)
                            .map(|s| s.x_um);
                        if nearest_b {
                            v.fold(None, |m: Option<f64>, x| Some(m.map_or(x, |m| m.max(x))))
                        } else {
                            v.fold(None, |m: Option<f64>, x| Some(m.map_or(x, |m| m.min(x))))
                        }
                    };
                    (
                        inner(d, cc, false).unwrap_or(um),
                        inner(cc, u, true).unwrap_or(up),
                    )
                }
            };
            let rnodes = ret.as_ref().map_or(&load, |(n, _)| n);
            let t = Tristable {
                down_um: d,
                unstable_low_um: um,
                center_um: cc,
                unstable_high_um: up,
                up_um: u,
                max_down_low: rnodes.extreme(device, d, rum, true)?,
                min_low_center: load.extreme(device, um, cc, false)?,
                max_center_high: load.extreme(device, cc, up, true)?,
                min_high_up: rnodes.extreme(device, rup, u, false)?,
                return_unstable_low_um: rum,
                return_unstable_high_um: rup,
            };
            (Some(t), None)
        }
        Err(why) => (None, Some(why)),
    };
    Ok(Analysis {
        range_um: (lo, hi),
        equilibria: load_f.equilibria,
        return_equilibria,
        return_from_um,
        snaps,
        tristable,
        not_tristable_because: why,
        peak_force,
    })
}

/// One point of a path in the analysis: a grid point, or one side of a snap.
struct Node<P> {
    p: P,
    /// Which stretch of the path between snaps it belongs to.
    seg: usize,
    /// One side of a snap (the end of a branch): an exact value of the path, not a point
    /// to continue from.
    snap_end: bool,
}

/// A solved path on the search grid, in increasing x, its snaps placed as two nodes.
struct PathNodes<P> {
    nodes: Vec<Node<P>>,
    snaps: Vec<SnapEvent>,
}

/// Where the force changes sign along a path.
struct Separator {
    x_um: f64,
    /// 'S' stable zero, 'U' unstable zero, 'X' a snap through which the force falls
    /// through zero (a point of no return), 'Y' one through which it rises.
    kind: char,
}

struct Features {
    equilibria: Vec<Equilibrium>,
    separators: Vec<Separator>,
}

impl<P: CurvePoint> PathNodes<P> {
    fn new<M: ForceModel<Point = P> + ?Sized>(
        device: &M,
        path: SolvedPath<P>,
        kind: PathKind,
        coarse: bool,
    ) -> Result<PathNodes<P>, SolveError> {
        let node = |p: P, snap_end: bool| Node {
            p,
            seg: 0,
            snap_end,
        };
        let mut nodes: Vec<Node<P>> = Vec::with_capacity(path.points.len() + 2 * path.snaps.len());
        nodes.extend(path.points.into_iter().map(|p| node(p, false)));
        let events: Vec<SnapEvent> = path.snaps.iter().map(SnapEvent::of).collect();
        for s in path.snaps {
            // The branch covering x < x_s sits left of the one covering x > x_s: the
            // state before the snap lies on the side the path comes from.
            let outward = match kind {
                PathKind::Loading => s.x_um > 0.0,
                PathKind::Return => s.x_um < 0.0,
            };
            let (l, r) = if outward {
                (s.before, s.after)
            } else {
                (s.after, s.before)
            };
            nodes.push(node(l, true));
            nodes.push(node(r, true));
        }
        // Stable sort: the two sides of a snap stay in order (left, right).
        nodes.sort_by(|a, b| a.p.x_um().total_cmp(&b.p.x_um()));
        let mut seg = 0;
        let mut prev_snap_x = f64::NAN;
        let mut left_side = false;
        for n in &mut nodes {
            if n.snap_end {
                if !(left_side && n.p.x_um() == prev_snap_x) {
                    // The left side of a snap: the stretch goes on to it.
                    left_side = true;
                    prev_snap_x = n.p.x_um();
                } else {
                    // The right side starts the next stretch.
                    seg += 1;
                    left_side = false;
                }
            }
            n.seg = seg;
        }
        let mut out = PathNodes {
            nodes,
            snaps: events,
        };
        if coarse {
            out.densify_near_zeros(device)?;
        }
        Ok(out)
    }

    /// Inserts points at [`GRID_STEP_UM`] into every interval of a coarse grid whose
    /// Hermite cubic comes within a tenth of the smaller end force of zero (or crosses
    /// it), where a close pair of zeros could hide; never across a snap.
    fn densify_near_zeros<M: ForceModel<Point = P> + ?Sized>(
        &mut self,
        device: &M,
    ) -> Result<(), SolveError> {
        let wanted = |a: &Node<P>, b: &Node<P>| {
            b.seg == a.seg && !a.snap_end && !b.snap_end && suspicious_interval(&a.p, &b.p)
        };
        if !self.nodes.windows(2).any(|w| wanted(&w[0], &w[1])) {
            return Ok(());
        }
        let old = std::mem::take(&mut self.nodes);
        // Room for a few intervals' extra points without growing.
        let mut out = Vec::with_capacity(old.len() + 32);
        let mut it = old.into_iter().peekable();
        while let Some(a) = it.next() {
            let extra = match it.peek() {
                Some(b) if wanted(&a, b) => {
                    let (pa, pb) = (&a.p, &b.p);
                    let h = pb.x_um() - pa.x_um();
                    let mut extra = Vec::new();
                    let n = (h.abs() / GRID_STEP_UM).ceil() as usize;
                    let mut cur = pa.clone();
                    for k in 1..n {
                        let x = pa.x_um() + h * k as f64 / n as f64;
                        if x == 0.0 {
                            continue;
                        }
                        cur = device.solve_from(&cur, x)?;
                        extra.push(Node {
                            p: cur.clone(),
                            seg: a.seg,
                            snap_end: false,
                        });
                    }
                    extra
                }
                _ => Vec::new(),
            };
            out.push(a);
            out.extend(extra);
        }
        self.nodes = out;
        Ok(())
    }

    /// The zeros of the force and the snaps through which it changes sign.
    fn features<M: ForceModel<Point = P> + ?Sized>(
        &self,
        device: &M,
    ) -> Result<Features, SolveError> {
        let mut equilibria = Vec::new();
        let mut separators = Vec::new();
        for w in self.nodes.windows(2) {
            let (a, b) = (&w[0], &w[1]);
            if a.seg != b.seg {
                // The two sides of a snap.
                let (fa, fb) = (a.p.force_un(), b.p.force_un());
                if (fa > 0.0) != (fb > 0.0) {
                    separators.push(Separator {
                        x_um: a.p.x_um(),
                        kind: if fa > 0.0 { 'X' } else { 'Y' },
                    });
                }
                continue;
            }
            if a.p.x_um() == 0.0 || b.p.x_um() == 0.0 {
                continue; // the zero at center is taken on its own below
            }
            if a.p.force_un() == 0.0 || (a.p.force_un() > 0.0) != (b.p.force_un() > 0.0) {
                let e = refine_root(device, a, b)?;
                separators.push(Separator {
                    x_um: e.x_um,
                    kind: if e.kind == Stability::Stable {
                        'S'
                    } else {
                        'U'
                    },
                });
                equilibria.push(e);
            }
        }
        if let Some(c) = self.nodes.iter().find(|n| n.p.x_um() == 0.0 && !n.snap_end) {
            let kind = if c.p.stiffness_un_per_um() > 0.0 {
                Stability::Stable
            } else {
                Stability::Unstable
            };
            // A path that comes back to center on another branch has no zero there.
            if c.p.force_un().abs() <= 1e-9 * (1.0 + c.p.stiffness_un_per_um().abs()) {
                equilibria.push(Equilibrium {
                    x_um: 0.0,
                    kind,
                    stiffness_un_per_um: c.p.stiffness_un_per_um(),
                    energy_pj: c.p.energy_pj(),
                    force_un: c.p.force_un(),
                });
                separators.push(Separator {
                    x_um: 0.0,
                    kind: if kind == Stability::Stable { 'S' } else { 'U' },
                });
            }
        }
        equilibria.sort_by(|p, q| p.x_um.total_cmp(&q.x_um));
        separators.sort_by(|p, q| p.x_um.total_cmp(&q.x_um));
        Ok(Features {
            equilibria,
            separators,
        })
    }

    /// The extreme (max when `max`, else min) of F on [a, b] along the path, refined
    /// where dF/dx = 0 inside a stretch; a snap's sides are values the path takes.
    fn extreme<M: ForceModel<Point = P> + ?Sized>(
        &self,
        device: &M,
        a: f64,
        b: f64,
        max: bool,
    ) -> Result<Extreme, SolveError> {
        let sign = if max { 1.0 } else { -1.0 };
        let nodes = &self.nodes;
        let inside = nodes.iter().enumerate().filter(|(_, n)| {
            let x = n.p.x_um();
            x > a && x < b
        });
        let best = inside
            .max_by(|(_, p), (_, q)| (sign * p.p.force_un()).total_cmp(&(sign * q.p.force_un())));
        let Some((i, bn)) = best else {
            // No point inside: the interval is narrower than the grid; take its middle.
            let from = nodes
                .iter()
                .filter(|n| !n.snap_end)
                .min_by(|p, q| {
                    (p.p.x_um() - 0.5 * (a + b))
                        .abs()
                        .total_cmp(&(q.p.x_um() - 0.5 * (a + b)).abs())
                })
                .expect("grid is not empty");
            let mid = device.solve_from(&from.p, 0.5 * (a + b))?;
            return Ok(Extreme {
                x_um: mid.x_um(),
                force_un: mid.force_un(),
            });
        };
        let at = |n: &Node<P>| Extreme {
            x_um: n.p.x_um(),
            force_un: n.p.force_un(),
        };
        if bn.snap_end {
            return Ok(at(bn));
        }
        // Bracket the zero of the stiffness between the neighbours of the grid extreme,
        // both on its stretch and neither a snap's side.
        let same = |j: usize| nodes[j].seg == bn.seg && !nodes[j].snap_end;
        let l = if i > 0 && same(i - 1) { i - 1 } else { i };
        let r = if i + 1 < nodes.len() && same(i + 1) {
            i + 1
        } else {
            i
        };
        let (mut lo, mut hi) = (nodes[l].p.clone(), nodes[r].p.clone());
        if (lo.stiffness_un_per_um() > 0.0) == (hi.stiffness_un_per_um() > 0.0) {
            return Ok(at(bn));
        }
        // The zero by regula falsi with the Illinois rule (the stiffness is nearly linear
        // across an extreme: a few solves where bisection takes thirty), kept in the
        // bracket; until the bracket or the step is below 1e-9 um.
        let mut cur = bn.p.clone();
        let (mut k_lo, mut k_hi) = (lo.stiffness_un_per_um(), hi.stiffness_un_per_um());
        let mut kept = 0i8; // which end was kept last time (-1 lo, 1 hi)
        for _ in 0..80 {
            let (xl, xh) = (lo.x_um(), hi.x_um());
            if (xh - xl).abs() < 1e-9 {
                break;
            }
            let secant = (xl * k_hi - xh * k_lo) / (k_hi - k_lo);
            let inside = secant.is_finite() && (secant - xl) * (secant - xh) < 0.0;
            let x = if inside { secant } else { 0.5 * (xl + xh) };
            let p = device.solve_from(&cur, x)?;
            let k = p.stiffness_un_per_um();
            let step = (x - cur.x_um()).abs();
            if (k > 0.0) == (lo.stiffness_un_per_um() > 0.0) {
                lo = p.clone();
                k_lo = k;
                if kept == 1 {
                    k_hi *= 0.5;
                }
                kept = 1;
            } else {
                hi = p.clone();
                k_hi = k;
                if kept == -1 {
                    k_lo *= 0.5;
                }
                kept = -1;
            }
            cur = p;
            if step < 1e-9 || k == 0.0 {
                break;
            }
        }
        let best = [lo, hi, cur, bn.p.clone()]
            .into_iter()
            .max_by(|p, q| (sign * p.force_un()).total_cmp(&(sign * q.force_un())))
            .expect("non-empty");
        Ok(Extreme {
            x_um: best.x_um(),
            force_un: best.force_un(),
        })
    }
}

/// Whether the interval between two points of one stretch of a coarse grid is one
/// where a close pair of zeros could hide: the force has one sign at both ends, and the
/// Hermite cubic from the ends' forces and stiffnesses comes within a tenth of the
/// smaller end force of zero (or crosses it) at one of 15 inner samples.
fn suspicious_interval<P: CurvePoint>(pa: &P, pb: &P) -> bool {
    let h = pb.x_um() - pa.x_um();
    (pa.force_un() > 0.0) == (pb.force_un() > 0.0) && {
        let (fa, fb) = (pa.force_un(), pb.force_un());
        let (sa, sb) = (pa.stiffness_un_per_um() * h, pb.stiffness_un_per_um() * h);
        let floor = 0.1 * fa.abs().min(fb.abs());
        !hermite_stays_clear(fa, fb, sa, sb, floor)
            && (1..16).any(|k| {
                let t = k as f64 / 16.0;
                let (t2, t3) = (t * t, t * t * t);
                let f = (2.0 * t3 - 3.0 * t2 + 1.0) * fa
                    + (t3 - 2.0 * t2 + t) * sa
                    + (-2.0 * t3 + 3.0 * t2) * fb
                    + (t3 - t2) * sb;
                (f > 0.0) != (fa > 0.0) || f.abs() < floor
            })
    }
}

/// Whether the Hermite cubic from (`fa`, slope `sa`) to (`fb`, `sb`) on [0, 1], `fa` and
/// `fb` of one sign, surely keeps that sign and stays above `floor` in size: its two
/// value weights are in [0, 1] and sum to 1, its slope weights are at most 4/27 in size,
/// so it is at least min(|fa|, |fb|) - 4/27 (|sa| + |sb|) from zero. The margin (1e-9 of
/// the terms' size) is far above the rounding of the cubic's evaluation, so where this
/// holds, no sample of `densify_near_zeros`'s test can come out near zero: the test is
/// skipped without changing its answer.
fn hermite_stays_clear(fa: f64, fb: f64, sa: f64, sb: f64, floor: f64) -> bool {
    let size = fa.abs() + fb.abs() + sa.abs() + sb.abs();
    let least = fa.abs().min(fb.abs()) - (4.0 / 27.0) * (sa.abs() + sb.abs());
    size.is_finite() && least - floor > 1e-9 * size
}

/// The outer stable states the return path starts from: the stable zeros of the loading
/// path farthest below and above center, 0 on a side that has none (no shuttle comes in
/// from there: that side of the return path is the loading path); `None` when no stable
/// zero lies off center.
fn outer_stable_states(seps: &[Separator]) -> Option<(f64, f64)> {
    let stable = || seps.iter().filter(|s| s.kind == 'S').map(|s| s.x_um);
    let down = stable().filter(|&x| x < 0.0).reduce(f64::min);
    let up = stable().filter(|&x| x > 0.0).reduce(f64::max);
    (down.is_some() || up.is_some()).then(|| (down.unwrap_or(0.0), up.unwrap_or(0.0)))
}

/// The five positions D, u-, C, u+, U (a point of no return may be a snap through which
/// the force falls through zero), or a plain statement why the zeros are not those of a
/// tristable device.
fn classify(seps: &[Separator]) -> Result<[f64; 5], String> {
    let pattern: String = seps
        .iter()
        .map(|s| if s.kind == 'X' { 'U' } else { s.kind })
        .collect();
    if pattern == "SUSUS" && seps[2].x_um == 0.0 {
        let x: Vec<f64> = seps.iter().map(|e| e.x_um).collect();
        return Ok([x[0], x[1], x[2], x[3], x[4]]);
    }
    let stable: Vec<f64> = seps
        .iter()
        .filter(|e| e.kind == 'S')
        .map(|e| e.x_um)
        .collect();
    let list = stable
        .iter()
        .map(|x| format!("{x:+.3} um"))
        .collect::<Vec<_>>()
        .join(", ");
    if let Some(y) = seps.iter().find(|s| s.kind == 'Y') {
        return Err(format!(
            "the force rises through zero by a snap at {:+.3} um: a shuttle released there has no \
             equilibrium to rest in (stable positions: {})",
            y.x_um,
            if list.is_empty() { "none".into() } else { list }
        ));
    }
    Err(match stable.len() {
        0 => "no stable position was found".to_string(),
        1 => format!("monostable: the only stable position is at {list}"),
        2 => format!("bistable: the only stable positions are at {list}"),
        3 => format!("the stable positions ({list}) are not separated by unstable ones"),
        n => format!("{n} stable positions ({list}), not three"),
    })
}

/// Safeguarded Newton on F between two points of one stretch of a path whose forces
/// differ in sign.
///
/// Both ends lie on one branch of each part (a snap between them would have made two
/// stretches), and every trial point is continued from a grid point or an earlier trial,
/// so the parts stay on that branch: a force that changes sign here does so through
/// zero, and the zero is refined like any other, to [`ROOT_TOL_UM`]. (A part that snaps is
/// a jump of its state between branches, which the continuation reports as a snap; it is
/// never judged by the size of a force residual, which at a steep unstable zero is
/// rounding.)
fn refine_root<M: ForceModel + ?Sized>(
    device: &M,
    a: &Node<M::Point>,
    b: &Node<M::Point>,
) -> Result<Equilibrium, SolveError> {
    let (pa, pb) = (&a.p, &b.p);
    let (mut lo, mut hi) = if pa.force_un() <= 0.0 {
        (pa.clone(), pb.clone())
    } else {
        (pb.clone(), pa.clone())
    };
    // lo has F <= 0, hi has F > 0 (positions in either order). Continue from a grid
    // point, never from a snap's side (a branch's degenerate end).
    let mut cur = match (a.snap_end, b.snap_end) {
        (false, true) => pa.clone(),
        (true, false) => pb.clone(),
        _ if pa.force_un().abs() < pb.force_un().abs() => pa.clone(),
        _ => pb.clone(),
    };
    let mut dx_old = f64::INFINITY;
    for _ in 0..200 {
        let width = (hi.x_um() - lo.x_um()).abs();
        if cur.force_un() == 0.0 || width < ROOT_TOL_UM * 0.01 {
            break;
        }
        let newton = cur.x_um() - cur.force_un() / cur.stiffness_un_per_um();
        let (l, h) = (lo.x_um().min(hi.x_um()), lo.x_um().max(hi.x_um()));
        // Newton while it stays inside the bracket and its steps shrink; bisection
        // otherwise (rtsafe's rule).
        let dx_newton = (newton - cur.x_um()).abs();
        let next = if newton.is_finite() && newton > l && newton < h && dx_newton < 0.5 * dx_old {
            newton
        } else {
            0.5 * (l + h)
        };
        dx_old = (next - cur.x_um()).abs();
        let converged = dx_old < ROOT_TOL_UM * 0.01;
        let p = near(device, &cur, next)?;
        if p.force_un() <= 0.0 {
            lo = p.clone();
        } else {
            hi = p.clone();
        }
        cur = p;
        if converged {
            break;
        }
    }
    // The bracket end or Newton iterate nearest to zero force.
    let best = [lo, hi, cur]
        .into_iter()
        .min_by(|p, q| p.force_un().abs().total_cmp(&q.force_un().abs()))
        .expect("non-empty");
    Ok(Equilibrium {
        x_um: best.x_um(),
        kind: if best.stiffness_un_per_um() > 0.0 {
            Stability::Stable
        } else {
            Stability::Unstable
        },
        stiffness_un_per_um: best.stiffness_un_per_um(),
        energy_pj: best.energy_pj(),
        force_un: best.force_un(),
    })
}

/// The device at `x`, continued from a nearby converged point.
fn near<M: ForceModel + ?Sized>(
    device: &M,
    from: &M::Point,
    x: f64,
) -> Result<M::Point, SolveError> {
    debug_assert!((x - from.x_um()).abs() <= 2.0 * MAX_STEP_UM + 1.0);
    device.solve_from(from, x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::beam::BeamDevice;
    use crate::design::Design;
    use crate::model::Device;

    #[test]
    fn paper_device_is_tristable_near_the_paper_positions() {
        let d = Device::new(&Design::paper_2009());
        let a = analyse(&d).unwrap();
        let t = a.tristable.expect("tristable");
        assert!((t.up_um - 21.1).abs() < 0.2, "{t:?}");
        assert!((t.down_um + 21.1).abs() < 0.2, "{t:?}");
        assert!(t.center_um.abs() < 1e-9);
        for e in &a.equilibria {
            assert!(e.force_un.abs() < 1e-6, "{e:?}");
        }
    }

    #[test]
    fn the_beam_model_runs_through_the_same_analysis() {
        let a = analyse(&BeamDevice::new(&Design::paper_2009())).unwrap();
        let t = a.tristable.expect("tristable under the beam model too");
        assert!(
            (t.up_um - 18.08).abs() < 0.05 && (t.down_um + 18.08).abs() < 0.05,
            "{t:?}"
        );
        assert!((t.max_center_high.force_un - 32.5).abs() < 0.2, "{t:?}");
        for e in &a.equilibria {
            assert!(e.force_un.abs() < 1e-6, "{e:?}");
        }
    }

    #[test]
    fn soft_frame_is_monostable() {
        let mut design = Design::paper_2009();
        design.upper.a_um = 20.0;
        design.lower.a_um = 20.0;
        let a = analyse(&Device::new(&design)).unwrap();
        assert!(a.tristable.is_none());
        assert!(a.not_tristable_because.unwrap().contains("monostable"));
    }
}
