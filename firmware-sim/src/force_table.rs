//! The simulated device's force-deflection curve as a dense f64 table, from either model
//! of dttm-tables (the paper's PRBM or the beam model), on both of its paths.
//!
//! The plant needs F(x) four times per integration step, millions of times per run; a
//! solver costs microseconds (PRBM) to tens of microseconds (beam model) per point even
//! warm-started, so the curve is solved once per simulated device on a dense grid
//! (default 0.01 um over [-60, 60] um) and interpolated by the cubic Hermite polynomial
//! of the solver's force and its exact stiffness at the nodes. This is a *simulation*
//! table, independent of the firmware's f32 table (`dttm_core::table::ForceTable`, 100
//! fitted intervals): the point of the simulator is to run the firmware against a device
//! it does not know exactly, whose model may not even be the tables' one.
//!
//! A device whose parts snap (docs/model.md) has two paths: the loading path out
//! from center, and the return path in from an outer stable state, which differ between
//! the return path's snap (nearer center) and the loading path's on each side: a
//! hysteresis loop ([`SnapLoop`]). The table then holds both paths, and [`DeviceCurve`]
//! keeps, per side, which branch the parts are on: the loading path's until the shuttle
//! has been beyond the loop's outer edge (where the loading path's part has snapped onto
//! the branch the return path starts on), the return path's from then until it comes back
//! inside the inner edge (where that part snaps back). Outside the loops the two paths
//! are one curve (checked when the table is built). The simulator models one loop per
//! side; a device with more snaps is refused, naming them.
//!
//! Promises: inside its range the table's force is continuous with a continuous
//! derivative (the Hermite interpolant is C1) on every interval but one holding a snap,
//! which is split at the model's snap x into the old branch up to its fold and the new one
//! beyond ([`crate::hysteresis::SnapInterval`]: the force jumps there, as the model's);
//! its energy is exactly the integral of its force between snaps (node energies are
//! accumulated from the cubics, anchored at the solver's energy at x = 0, and on each
//! stretch beyond a snap at its middle: a snap releases energy), and the tests `matches_the_solver_between_nodes` (PRBM) and
//! `the_beam_table_matches_the_beam_solver_between_nodes` bound its error against the
//! solver at interval midpoints and quarter points: on the paper's device, force within
//! 1e-8 uN (PRBM, measured 3.9e-9 uN against a peak of 35 uN) and 2e-6 uN (beam model,
//! measured 4.5e-7 uN against a peak of 32.5 uN: the beam solver's own convergence floor),
//! stiffness within 1e-5 and 1e-4 uN/um, energy within 1e-8 and 2e-6 pJ;
//! `a_snapping_device_has_both_paths` does the same on both paths of a design that snaps.
//!
//! A model may stop solving short of the requested range (the beam model of some designs
//! does not follow its branch far beyond the stable points): [`DenseForceTable::shared_model`]
//! then shrinks that side of the range to what the model solves and says so
//! ([`DenseForceTable::range_um`], [`DenseForceTable::requested_range_um`]). Outside its
//! range [`DenseForceTable::lookup`] answers `None`; [`DeviceCurve`] then falls back to the
//! model itself (its loading path, which is the return path out there), continued from the
//! nearest table end, and extrapolates linearly (counted) where the model fails too; the
//! travel stops (+/-30 um) keep a shuttle inside the table in every run the simulator's
//! defaults make.

use crate::hysteresis::SnapInterval;
use dttm_tables::analysis::{self, Analysis};
use dttm_tables::curve::{cubic_interval_integral, hermite_cubic, HermiteCurve};
use dttm_tables::design::{Design, ModelKind};
use dttm_tables::force_model::{CurvePoint as _, ForceModel, Model, ModelPoint};
use dttm_tables::model::{PartName, SolveError};
use dttm_tables::path::{PathKind, SolvedPath};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

/// Default table range, um: three times the stable positions of the paper's device.
pub const DEFAULT_RANGE_UM: (f64, f64) = (-60.0, 60.0);
/// Default node spacing, um.
pub const DEFAULT_STEP_UM: f64 = 0.01;
/// A shared table shrunk because its model stopped solving must still reach this far on
/// each side, um: beyond the travel stops (30 um) with room for a bounce.
pub const MIN_RANGE_UM: f64 = 32.0;
/// Outside the snap loops the loading and the return path must agree to this, uN (the
/// beam solver's convergence floor is about 1e-6 uN): else the two paths are not one
/// curve there and the plant's model of them does not hold.
pub const PATHS_AGREE_UN: f64 = 1e-4;

/// Force, stiffness and energy of the device at one displacement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurvePoint {
    /// Whole-device force needed to hold the shuttle there, uN (positive upwards).
    pub force_un: f64,
    /// dF/dx, uN/um.
    pub stiffness_un_per_um: f64,
}

/// One side's hysteresis: between `inner_um` (the return path's snap) and `outer_um`
/// (the loading path's), both signed and on the same side of center, the force depends
/// on where the shuttle came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SnapLoop {
    /// The return path's snap, um (nearer center).
    pub inner_um: f64,
    /// The loading path's snap, um.
    pub outer_um: f64,
}

impl SnapLoop {
    /// Whether `x_um` is beyond the outer edge (away from center).
    #[inline]
    fn beyond_outer(&self, x_um: f64) -> bool {
        if self.outer_um > 0.0 {
            x_um >= self.outer_um
        } else {
            x_um <= self.outer_um
        }
    }

    /// Whether `x_um` is inside the inner edge (toward center).
    #[inline]
    fn inside_inner(&self, x_um: f64) -> bool {
        if self.inner_um > 0.0 {
            x_um <= self.inner_um
        } else {
            x_um >= self.inner_um
        }
    }
}

/// One path tabulated on the table's nodes.
#[derive(Debug, Clone)]
struct PathTable {
    /// The force's cubic Hermite table (Horner coefficients of F(t) per interval,
    /// t = (x - x_i) / step in [0, 1]), its antiderivative the energy at each node, pJ.
    curve: HermiteCurve,
    /// The intervals that hold a snap, each split at the model's snap x
    /// ([`SnapInterval`]; their cubics are the straight line between the nodes, unused
    /// by the lookups). Empty for a path without snaps.
    snapped: Vec<SnapInterval>,
}

impl PathTable {
    /// The table of `path` solved at the nodes `x_i = (i - i0) h`.
    fn of<P: dttm_tables::force_model::CurvePoint>(
        path: &SolvedPath<P>,
        grid_x0: f64,
        i0: usize,
        h: f64,
    ) -> Self {
        let pts = &path.points;
        let x0 = pts[0].x_um();
        // Interval i holds a snap when x_i <= s < x_{i+1}.
        let snapped = |i: usize| {
            let (a, b) = (x0 + i as f64 * h, x0 + (i + 1) as f64 * h);
            path.snaps.iter().any(|s| a <= s.x_um && s.x_um < b)
        };
        let coeffs: Vec<[f64; 4]> = pts
            .windows(2)
            .enumerate()
            .map(|(i, w)| {
                let (f0, k0) = (w[0].force_un(), w[0].stiffness_un_per_um() * h);
                let (f1, k1) = (w[1].force_un(), w[1].stiffness_un_per_um() * h);
                if snapped(i) {
                    [f0, f1 - f0, 0.0, 0.0]
                } else {
                    hermite_cubic(f0, k0, f1, k1)
                }
            })
            .collect();
        // Node energies: within each stretch between snaps, the integral of the cubics
        // from one anchor, the solver's energy at x = 0 for the stretch through center
        // and at the middle node for the others (the stiffness of a branch diverges at
        // its fold, so the cubics next to a fold are the least accurate: an anchor away
        // from both ends keeps their error from spreading along the stretch).
        let integral = |c: &[f64; 4]| h * cubic_interval_integral(c);
        let mut energy_pj = vec![0.0; pts.len()];
        let mut first = 0;
        for last in 0..pts.len() {
            if last + 1 < pts.len() && !snapped(last) {
                continue;
            }
            // Nodes first..=last are one stretch.
            let anchor = if (first..=last).contains(&i0) {
                i0
            } else {
                (first + last) / 2
            };
            energy_pj[anchor] = pts[anchor].energy_pj();
            for i in anchor..last {
                energy_pj[i + 1] = energy_pj[i] + integral(&coeffs[i]);
            }
            for i in (first..anchor).rev() {
                energy_pj[i] = energy_pj[i + 1] - integral(&coeffs[i]);
            }
            first = last + 1;
        }
        // Each interval that holds a snap: the old branch up to the snap, the new one
        // beyond (one snap per interval; a second in the same interval keeps the straight
        // line between the nodes).
        let mut snapped: Vec<SnapInterval> = Vec::new();
        for snap in &path.snaps {
            let Some(i) = (0..coeffs.len()).find(|&i| {
                let (a, b) = (x0 + i as f64 * h, x0 + (i + 1) as f64 * h);
                a <= snap.x_um && snap.x_um < b
            }) else {
                continue;
            };
            if snapped.iter().any(|s| s.index == i) {
                snapped.retain(|s| s.index != i);
                continue;
            }
            let mut si = SnapInterval::new(i, &pts[i], &pts[i + 1], snap);
            si.set_node_energies(energy_pj[i], energy_pj[i + 1]);
            snapped.push(si);
        }
        PathTable {
            curve: HermiteCurve::from_parts(grid_x0, h, coeffs, energy_pj),
            snapped,
        }
    }

    /// The split interval `i`, if it holds a snap.
    #[inline]
    fn snap_interval(&self, i: usize) -> Option<&SnapInterval> {
        if self.snapped.is_empty() {
            return None;
        }
        self.snapped.iter().find(|s| s.index == i)
    }

    /// The snap this path takes between `a_um` and `b_um` (either order; the nearer to
    /// `a_um` when there are two), um.
    #[inline]
    fn snap_between(&self, a_um: f64, b_um: f64) -> Option<&SnapInterval> {
        if self.snapped.is_empty() {
            return None;
        }
        let (lo, hi) = if a_um <= b_um {
            (a_um, b_um)
        } else {
            (b_um, a_um)
        };
        self.snapped
            .iter()
            .filter(|s| lo < s.s_um && s.s_um < hi)
            .min_by(|p, q| (p.s_um - a_um).abs().total_cmp(&(q.s_um - a_um).abs()))
    }
}

/// The return path where it differs from the loading path.
#[derive(Debug, Clone)]
struct ReturnPath {
    table: PathTable,
    /// Below center, above center.
    loops: [Option<SnapLoop>; 2],
}

/// Cubic Hermite table of one device's whole-device force, on its loading path and, for
/// a device whose parts snap, its return path.
#[derive(Debug, Clone)]
pub struct DenseForceTable {
    x_min_um: f64,
    step_um: f64,
    loading: PathTable,
    ret: Option<ReturnPath>,
    /// Every snap of either path, in the table's range.
    snaps: Vec<(PathKind, PartName, f64)>,
    /// The solver's points at the two ends (where a fallback continues from).
    ends: [ModelPoint; 2],
    model: Model,
    requested_um: (f64, f64),
    built_in: Duration,
    analysis: OnceLock<Result<Analysis, SolveError>>,
}

/// Node index range of `[lo, hi]` on the grid of `step_um` through 0.
fn node_span((lo, hi): (f64, f64), step_um: f64) -> (i64, i64) {
    (
        (-lo / step_um).round() as i64,
        (hi / step_um).round() as i64,
    )
}

/// Calls `build` on `range`, and while it fails at some x, again on the range with the
/// side it failed on cut back to two nodes and 2 % short of that x (the continuation's
/// last steps before a failure are the least trustworthy), as long as each side still
/// reaches `min_reach_um` (or the requested range, if shorter); else its error.
fn cut_back_until_solved<T>(
    range: (f64, f64),
    step_um: f64,
    min_reach_um: f64,
    mut build: impl FnMut((f64, f64)) -> Result<T, SolveError>,
) -> Result<T, SolveError> {
    let (mut lo, mut hi) = range;
    let need_lo = (-min_reach_um).max(range.0);
    let need_hi = min_reach_um.min(range.1);
    loop {
        let e = match build((lo, hi)) {
            Ok(t) => return Ok(t),
            Err(e) => e,
        };
        let cut = 0.98 * e.x_um.abs() - 2.0 * step_um;
        let cut = (cut / step_um).floor() * step_um;
        // The side the error names; a mirrored lower part's failure may be named at its
        // mirror image, so the other side if that one is not reached.
        let up_side = if e.x_um > 0.0 {
            e.x_um <= hi || -e.x_um < lo
        } else {
            e.x_um < lo && -e.x_um <= hi
        };
        let shrunk = if up_side {
            let was = hi;
            hi = cut.min(hi - step_um);
            hi >= need_hi && hi < was
        } else {
            let was = lo;
            lo = (-cut).max(lo + step_um);
            lo <= need_lo && lo > was
        };
        if !shrunk {
            return Err(e);
        }
    }
}

/// The error that refuses a device the plant cannot model.
fn refuse(x_um: f64, part: PartName, reason: String) -> SolveError {
    SolveError { x_um, part, reason }
}

impl DenseForceTable {
    /// Solves `design` with the model its `[model] kind` names at every node of
    /// `[lo, hi]` (which must hold 0) spaced `step_um`: its loading path only.
    pub fn build(design: &Design, range: (f64, f64), step_um: f64) -> Result<Self, SolveError> {
        Self::build_model(Model::new(design), range, step_um)
    }

    /// Solves `model`'s loading path at every node of `[lo, hi]` (which must hold 0)
    /// spaced `step_um`; errs where the model fails. See
    /// [`DenseForceTable::with_return_path`] for a device whose parts snap.
    pub fn build_model(
        model: Model,
        (lo, hi): (f64, f64),
        step_um: f64,
    ) -> Result<Self, SolveError> {
        assert!(
            lo < 0.0 && hi > 0.0 && step_um > 0.0,
            "the table range must hold 0"
        );
        let started = Instant::now();
        // Nodes on a grid through 0, so that the anchor of the energies is a node.
        let (n_lo, n_hi) = node_span((lo, hi), step_um);
        let xs: Vec<f64> = (-n_lo..=n_hi).map(|i| i as f64 * step_um).collect();
        let path = model.loading_path(&xs)?;
        let loading = PathTable::of(&path, xs[0], n_lo as usize, step_um);
        let snaps = path
            .snaps
            .iter()
            .map(|s| (PathKind::Loading, s.part, s.x_um))
            .collect();
        let pts = path.points;
        let ends = [pts[0].clone(), pts[pts.len() - 1].clone()];
        drop(pts);
        Ok(DenseForceTable {
            x_min_um: xs[0],
            step_um,
            loading,
            ret: None,
            snaps,
            ends,
            model,
            requested_um: (lo, hi),
            built_in: started.elapsed(),
            analysis: OnceLock::new(),
        })
    }

    /// The table with the device's return path beside its loading path, when its
    /// analysis finds one (a part snaps between the outer stable states); the table as it
    /// is otherwise. Errs when the analysis fails, and refuses (naming the snaps) a device
    /// whose paths are not one loop per side ([`SnapLoop`]).
    pub fn with_return_path(mut self) -> Result<Self, SolveError> {
        let started = Instant::now();
        let a = self.analysis()?.clone();
        if !a.has_return_path() {
            return Ok(self);
        }
        let Some(tri) = a.tristable else {
            // Not tristable: no outer states to return from; the simulation refuses it.
            return Ok(self);
        };
        let n = self.loading.curve.intervals();
        let xs: Vec<f64> = (0..=n)
            .map(|i| self.x_min_um + i as f64 * self.step_um)
            .collect();
        let i0 = (-self.x_min_um / self.step_um).round() as usize;
        let path = self.model.return_path(&xs, (tri.down_um, tri.up_um))?;
        let table = PathTable::of(&path, self.x_min_um, i0, self.step_um);
        self.snaps.extend(
            path.snaps
                .iter()
                .map(|s| (PathKind::Return, s.part, s.x_um)),
        );
        let mut loops = [None, None];
        for (side, positive) in [(0, false), (1, true)] {
            let on = |k: PathKind| -> Vec<(PartName, f64)> {
                self.snaps
                    .iter()
                    .filter(|s| s.0 == k && (s.2 > 0.0) == positive)
                    .map(|s| (s.1, s.2))
                    .collect()
            };
            let (l, r) = (on(PathKind::Loading), on(PathKind::Return));
            let list = |v: &[(PartName, f64)]| {
                v.iter()
                    .map(|(p, x)| format!("{p} part at {x:+.4} um"))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            match (l.as_slice(), r.as_slice()) {
                (_, []) => {}
                ([(_, outer)], [(_, inner)]) if inner.abs() < outer.abs() => {
                    loops[side] = Some(SnapLoop {
                        inner_um: *inner,
                        outer_um: *outer,
                    });
                }
                _ => {
                    let (part, x) = r[0];
                    return Err(refuse(
                        x,
                        part,
                        format!(
                            "the simulator's plant models one snap loop per side (a loading-path snap beyond a return-path snap); this device snaps on the loading path at [{}] and on the return path at [{}]",
                            list(&l),
                            list(&r)
                        ),
                    ));
                }
            }
        }
        // Outside the loops the two paths must be one curve.
        for (i, (p, q)) in path
            .points
            .iter()
            .zip(&self.loading_node_forces()?)
            .enumerate()
        {
            let x = xs[i];
            let inside = loops.iter().flatten().any(|l| {
                let (a, b) = if l.inner_um < l.outer_um {
                    (l.inner_um, l.outer_um)
                } else {
                    (l.outer_um, l.inner_um)
                };
                x >= a - self.step_um && x <= b + self.step_um
            });
            if !inside && (p.force_un() - q).abs() > PATHS_AGREE_UN {
                return Err(refuse(
                    x,
                    PartName::Upper,
                    format!(
                        "the loading and return paths differ by {:.3e} uN outside the snap loops; the simulator's plant cannot model this device's paths",
                        (p.force_un() - q).abs()
                    ),
                ));
            }
        }
        self.ret = Some(ReturnPath { table, loops });
        self.built_in += started.elapsed();
        Ok(self)
    }

    /// The loading path's force at every node (to compare the return path with).
    fn loading_node_forces(&self) -> Result<Vec<f64>, SolveError> {
        let curve = &self.loading.curve;
        let n = curve.intervals();
        Ok((0..=n)
            .map(|i| {
                if i < n {
                    curve.coefficients(i)[0]
                } else {
                    let c = curve.coefficients(n - 1);
                    c[0] + c[1] + c[2] + c[3]
                }
            })
            .collect())
    }

    /// As [`DenseForceTable::build_model`], but where the model stops solving, the side
    /// of the range it stopped on is cut back to a node short of the failure and the
    /// table is solved again, as long as each side still reaches `min_reach_um` (or the
    /// requested range, if shorter). Errs with the model's own error otherwise.
    pub fn build_within(
        model: Model,
        range: (f64, f64),
        step_um: f64,
        min_reach_um: f64,
    ) -> Result<Self, SolveError> {
        let started = Instant::now();
        let mut t = cut_back_until_solved(range, step_um, min_reach_um, |r| {
            Self::build_model(model.clone(), r, step_um)
        })?;
        t.requested_um = range;
        t.built_in = started.elapsed();
        Ok(t)
    }

    /// The table of `design` under the model its `[model] kind` names, over the default
    /// range and spacing; see [`DenseForceTable::shared_model`].
    pub fn shared(design: &Design) -> Result<Arc<Self>, SolveError> {
        Self::shared_model(design, design.model_kind)
    }

    /// The table of `design` under `kind`, over the default range (shrunk where the
    /// model stops solving, [`DenseForceTable::build_within`]) and spacing, with its
    /// return path when its parts snap ([`DenseForceTable::with_return_path`]), built once
    /// per design (by fingerprint) and model and shared: a few switches or ten thousand
    /// on one device cost the same table. Concurrent callers for one device wait for one
    /// build.
    pub fn shared_model(design: &Design, kind: ModelKind) -> Result<Arc<Self>, SolveError> {
        type Slot = Arc<OnceLock<Result<Arc<DenseForceTable>, SolveError>>>;
        type Cache = Mutex<Vec<((u64, ModelKind), Slot)>>;
        static CACHE: OnceLock<Cache> = OnceLock::new();
        let key = (design.fingerprint(), kind);
        let slot = {
            let mut cache = CACHE
                .get_or_init(|| Mutex::new(Vec::new()))
                .lock()
                .unwrap_or_else(|p| p.into_inner());
            match cache.iter().find(|(k, _)| *k == key) {
                Some((_, s)) => s.clone(),
                None => {
                    if cache.len() >= 32 {
                        cache.remove(0);
                    }
                    let s: Slot = Arc::new(OnceLock::new());
                    cache.push((key, s.clone()));
                    s
                }
            }
        };
        slot.get_or_init(|| {
            Self::build_within(
                Model::of_kind(design, kind),
                DEFAULT_RANGE_UM,
                DEFAULT_STEP_UM,
                MIN_RANGE_UM,
            )?
            .with_return_path()
            .map(Arc::new)
        })
        .clone()
    }

    /// The table's range, um.
    pub fn range_um(&self) -> (f64, f64) {
        self.loading.curve.range()
    }

    /// The range it was asked for, um (wider than [`DenseForceTable::range_um`] when the
    /// model stopped solving short of it).
    pub fn requested_range_um(&self) -> (f64, f64) {
        self.requested_um
    }

    /// Node spacing, um.
    pub fn step_um(&self) -> f64 {
        self.step_um
    }

    /// Number of nodes.
    pub fn nodes(&self) -> usize {
        self.loading.curve.intervals() + 1
    }

    /// Wall time its solve took (all tries of [`DenseForceTable::build_within`], and the
    /// return path).
    pub fn built_in(&self) -> Duration {
        self.built_in
    }

    /// The device model the table was solved from.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// Which model that is.
    pub fn kind(&self) -> ModelKind {
        self.model.kind()
    }

    /// The model's own analysis of the tabulated device (equilibria, basins, thresholds,
    /// snaps: the simulated device's truth), over the analysis' default range; made once.
    pub fn analysis(&self) -> Result<&Analysis, SolveError> {
        self.analysis
            .get_or_init(|| analysis::analyse(&self.model))
            .as_ref()
            .map_err(Clone::clone)
    }

    /// The hysteresis loops below and above center (`None` on a side without one, and
    /// both for a table without its return path).
    pub fn snap_loops(&self) -> [Option<SnapLoop>; 2] {
        self.ret.as_ref().map_or([None, None], |r| r.loops)
    }

    /// Every snap in the table's range: path, part, x (um).
    pub fn snaps(&self) -> &[(PathKind, PartName, f64)] {
        &self.snaps
    }

    /// The grid intervals of `path` that hold a snap, each split at the model's snap x
    /// (empty for a device whose parts do not snap, and for the return path of a table
    /// without one).
    pub fn snap_intervals(&self, path: PathKind) -> &[SnapInterval] {
        match (path, &self.ret) {
            (PathKind::Return, None) => &[],
            _ => &self.path(path).snapped,
        }
    }

    #[inline]
    fn path(&self, path: PathKind) -> &PathTable {
        match (path, &self.ret) {
            (PathKind::Return, Some(r)) => &r.table,
            _ => &self.loading,
        }
    }

    /// Force and stiffness at `x_um` on the loading path; `None` outside the range.
    #[inline]
    pub fn lookup(&self, x_um: f64) -> Option<CurvePoint> {
        self.lookup_on(PathKind::Loading, x_um)
    }

    /// Force and stiffness at `x_um` on `path` (the loading path's for a device whose
    /// paths are one); `None` outside the range.
    #[inline]
    pub fn lookup_on(&self, path: PathKind, x_um: f64) -> Option<CurvePoint> {
        let p = self.path(path);
        let (i, t) = p.curve.locate(x_um)?;
        if let Some(si) = p.snap_interval(i) {
            return Some(CurvePoint {
                force_un: si.force_un(x_um),
                stiffness_un_per_um: si.stiffness_un_per_um(x_um),
            });
        }
        Some(CurvePoint {
            force_un: p.curve.value_at(i, t),
            stiffness_un_per_um: p.curve.slope_at(i, t),
        })
    }

    /// Force on the loading path only, uN; `None` outside the range.
    #[inline]
    pub fn force_un(&self, x_um: f64) -> Option<f64> {
        self.force_un_on(PathKind::Loading, x_um)
    }

    /// Force on `path`, uN; `None` outside the range (the integrator's hot path).
    #[inline]
    pub fn force_un_on(&self, path: PathKind, x_um: f64) -> Option<f64> {
        let p = self.path(path);
        let (i, t) = p.curve.locate(x_um)?;
        if let Some(si) = p.snap_interval(i) {
            return Some(si.force_un(x_um));
        }
        Some(p.curve.value_at(i, t))
    }

    /// Energy at `x_um` on the loading path, pJ: the integral of the table's force from
    /// x = 0 (less what each snap on the way releases).
    pub fn energy_pj(&self, x_um: f64) -> Option<f64> {
        self.energy_pj_on(PathKind::Loading, x_um)
    }

    /// Energy at `x_um` on `path`, pJ.
    pub fn energy_pj_on(&self, path: PathKind, x_um: f64) -> Option<f64> {
        let p = self.path(path);
        let (i, t) = p.curve.locate(x_um)?;
        if let Some(si) = p.snap_interval(i) {
            return Some(si.energy_pj(x_um));
        }
        Some(p.curve.antiderivative_at(i, t))
    }
}

/// A device's curve everywhere: the dense table inside its range, on the branch each side
/// of the device is on (see the module docs), the model (continued from the nearest table
/// end, warm-started from the last fallback point) outside it.
#[derive(Debug, Clone)]
pub struct DeviceCurve {
    table: Arc<DenseForceTable>,
    /// Below center, above center: the parts there are on the return path's branch.
    returning: [bool; 2],
    last_fallback: Option<ModelPoint>,
    /// Force evaluations that needed the solver.
    pub fallback_evals: u64,
    /// Fallback evaluations where the model failed too and the force was extrapolated
    /// linearly from the table's end (reported by the simulation).
    pub fallback_failures: u64,
}

impl DeviceCurve {
    /// The curve of the device tabulated in `table`, with the shuttle at center (the
    /// parts on their loading branches).
    pub fn new(table: Arc<DenseForceTable>) -> DeviceCurve {
        DeviceCurve {
            table,
            returning: [false; 2],
            last_fallback: None,
            fallback_evals: 0,
            fallback_failures: 0,
        }
    }

    /// The table behind the curve.
    pub fn table(&self) -> &Arc<DenseForceTable> {
        &self.table
    }

    /// Tells the curve where the shuttle now is, so that each side's parts take the
    /// branch the way there leads to: call after every integration step and wherever the
    /// shuttle is put.
    #[inline]
    pub fn observe(&mut self, x_um: f64) {
        if let Some(r) = &self.table.ret {
            for (side, l) in r.loops.iter().enumerate() {
                if let Some(l) = l {
                    if l.beyond_outer(x_um) {
                        self.returning[side] = true;
                    } else if l.inside_inner(x_um) {
                        self.returning[side] = false;
                    }
                }
            }
        }
    }

    /// As [`DeviceCurve::observe`] after an integration step: when the shuttle's move
    /// to `x_um` took a part over a snap (the branch of a side changed), the energy the
    /// snaps released, pJ (the old branch's energy at the snap less the new one's).
    #[inline]
    pub fn follow(&mut self, x_um: f64) -> Option<f64> {
        let was = self.returning;
        self.observe(x_um);
        if was == self.returning {
            return None;
        }
        Some(self.released_by(was))
    }

    #[cold]
    fn released_by(&self, was: [bool; 2]) -> f64 {
        let Some(r) = &self.table.ret else {
            return 0.0;
        };
        let mut released = 0.0;
        for ((l, was), now) in r.loops.iter().zip(was).zip(self.returning) {
            let (Some(l), true) = (l, was != now) else {
                continue;
            };
            // Out past the outer edge: the loading path's snap there; in past the inner
            // edge: the return path's.
            let (table, at) = if now {
                (&self.table.loading, l.outer_um)
            } else {
                (&r.table, l.inner_um)
            };
            if let Some(si) = table.snapped.iter().find(|s| (s.s_um - at).abs() < 1e-9) {
                released += si.released_pj();
            }
        }
        released
    }

    /// Where a move from `from_um` to `to_um` takes a part over a snap of the branch it is
    /// on (the snap's x, um), if it does: where an integration step must be split.
    #[inline]
    pub fn snap_crossed(&self, from_um: f64, to_um: f64) -> Option<f64> {
        let path = self.table.path(self.path_at(from_um));
        let si = path.snap_between(from_um, to_um)?;
        // Only a snap on the side the shuttle starts on (the other side's parts are on
        // a branch of their own; no step crosses the center and a snap at once).
        ((si.s_um > 0.0) == (from_um > 0.0)).then_some(si.s_um)
    }

    /// Whether a move from `from_um` to `to_um` comes within four of its lengths of a snap
    /// of the branch the parts are on (where the plant sub-steps).
    #[inline]
    pub fn snap_near(&self, from_um: f64, to_um: f64) -> bool {
        let path = self.table.path(self.path_at(from_um));
        if path.snapped.is_empty() {
            return false;
        }
        let m = 4.0 * (to_um - from_um).abs();
        path.snap_between(from_um.min(to_um) - m, from_um.max(to_um) + m)
            .is_some()
    }

    /// The path whose force holds at `x_um` now.
    #[inline]
    pub fn path_at(&self, x_um: f64) -> PathKind {
        if self.returning[usize::from(x_um > 0.0)] {
            PathKind::Return
        } else {
            PathKind::Loading
        }
    }

    /// Whole-device force at `x_um`, uN.
    #[inline]
    pub fn force_un(&mut self, x_um: f64) -> f64 {
        let t = &*self.table;
        // The integrator's hot path: a device whose paths are one needs no branch state.
        let f = if t.ret.is_none() {
            t.force_un(x_um)
        } else {
            t.force_un_on(self.path_at(x_um), x_um)
        };
        match f {
            Some(f) => f,
            None => self.fallback(x_um).0,
        }
    }

    /// Whole-device energy at `x_um`, pJ (relative to x = 0).
    pub fn energy_pj(&mut self, x_um: f64) -> f64 {
        match self.table.energy_pj_on(self.path_at(x_um), x_um) {
            Some(e) => e,
            // The solver's energy is continuous with the table's at the ends (both are
            // the integral of the same force to within the table's error).
            None => self.fallback(x_um).1,
        }
    }

    /// Force (uN) and energy (pJ) beyond the table.
    #[cold]
    fn fallback(&mut self, x_um: f64) -> (f64, f64) {
        self.fallback_evals += 1;
        let t = &self.table;
        let end = if x_um < 0.0 { &t.ends[0] } else { &t.ends[1] };
        let from = match &self.last_fallback {
            Some(p)
                if (p.x_um() < 0.0) == (x_um < 0.0)
                    && (p.x_um() - x_um).abs() < (end.x_um() - x_um).abs() =>
            {
                p
            }
            _ => end,
        };
        match t.model.solve_from(from, x_um) {
            Ok(p) => {
                let out = (p.force_un(), p.energy_pj());
                self.last_fallback = Some(p);
                out
            }
            Err(_) => {
                self.fallback_failures += 1;
                let (f, k, e, d) = (
                    end.force_un(),
                    end.stiffness_un_per_um(),
                    end.energy_pj(),
                    x_um - end.x_um(),
                );
                (f + k * d, e + (f + 0.5 * k * d) * d)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dttm_tables::beam::BeamDevice;
    use dttm_tables::model::Device;

    fn paper() -> Arc<DenseForceTable> {
        DenseForceTable::shared(&Design::paper_2009()).unwrap()
    }

    #[test]
    fn matches_the_solver_between_nodes() {
        // Midpoints (and quarter points) of intervals are where a Hermite cubic is worst.
        let t = paper();
        let dev = Device::new(&Design::paper_2009());
        let xs: Vec<f64> = (-5900..5900)
            .step_by(7)
            .map(|i| i as f64 * 0.01 + 0.005 + 0.0025 * (i % 2) as f64)
            .collect();
        let pts = dev.solve(&xs).unwrap();
        let (mut worst_f, mut worst_k, mut worst_e) = (0.0f64, 0.0f64, 0.0f64);
        for p in &pts {
            let q = t.lookup(p.x_um).unwrap();
            worst_f = worst_f.max((q.force_un - p.force_un).abs());
            worst_k = worst_k.max((q.stiffness_un_per_um - p.stiffness_un_per_um).abs());
            worst_e = worst_e.max((t.energy_pj(p.x_um).unwrap() - p.energy_pj).abs());
        }
        eprintln!("table vs solver: force {worst_f:e} uN, stiffness {worst_k:e} uN/um, energy {worst_e:e} pJ");
        assert!(worst_f < 1e-8, "worst force error {worst_f:e} uN");
        assert!(worst_k < 1e-5, "worst stiffness error {worst_k:e} uN/um");
        assert!(worst_e < 1e-8, "worst energy error {worst_e:e} pJ");
    }

    #[test]
    fn table_is_c1_and_its_energy_is_the_integral_of_its_force() {
        let t = paper();
        for x in [-21.0, -4.68, 0.0, 3.333, 9.5, 20.95] {
            // Across a node: both sides agree in force and slope.
            let a = t.lookup(x - 1e-9).unwrap();
            let b = t.lookup(x + 1e-9).unwrap();
            assert!((a.force_un - b.force_un).abs() < 1e-6);
            assert!((a.stiffness_un_per_um - b.stiffness_un_per_um).abs() < 1e-3);
            // dE/dx = F by central difference.
            let d = 1e-4;
            let de = (t.energy_pj(x + d).unwrap() - t.energy_pj(x - d).unwrap()) / (2.0 * d);
            assert!((de - t.force_un(x).unwrap()).abs() < 1e-5, "x = {x}");
        }
        assert_eq!(t.energy_pj(0.0), Some(0.0));
        assert_eq!(t.lookup(f64::NAN), None);
        let (lo, hi) = t.range_um();
        assert!(t.lookup(lo).is_some() && t.lookup(hi).is_some());
        assert!(t.lookup(hi + 1e-6).is_none() && t.lookup(lo - 1e-6).is_none());
    }

    #[test]
    fn beyond_the_range_the_solver_answers() {
        let t =
            Arc::new(DenseForceTable::build(&Design::paper_2009(), (-25.0, 25.0), 0.05).unwrap());
        let dev = Device::new(&Design::paper_2009());
        let mut c = DeviceCurve::new(t);
        for x in [26.0, 27.5, -30.0, 25.2] {
            let want = dev.at(x).unwrap();
            assert!((c.force_un(x) - want.force_un).abs() < 1e-9, "x = {x}");
            assert!((c.energy_pj(x) - want.energy_pj).abs() < 1e-6, "x = {x}");
        }
        assert_eq!(c.fallback_evals, 8);
        assert_eq!(c.fallback_failures, 0);
        // Inside, no solver call.
        let _ = c.force_un(3.0);
        assert_eq!(c.fallback_evals, 8);
    }

    fn beam_paper() -> Arc<DenseForceTable> {
        DenseForceTable::shared_model(&Design::paper_2009(), ModelKind::Beam).unwrap()
    }

    #[test]
    fn the_beam_table_matches_the_beam_solver_between_nodes() {
        let t = beam_paper();
        assert_eq!(t.kind(), ModelKind::Beam);
        assert_eq!(
            t.range_um(),
            DEFAULT_RANGE_UM,
            "the beam model solves +/-60 um"
        );
        eprintln!(
            "beam table: {} nodes over {:?} um in {:.2} s",
            t.nodes(),
            t.range_um(),
            t.built_in().as_secs_f64()
        );
        // Midpoints and quarter points, where a Hermite cubic is worst, every 0.37 um
        // over the travelled range and into the soft outer branches.
        let dev = BeamDevice::new(&Design::paper_2009());
        let xs: Vec<f64> = (-5900..5900)
            .step_by(37)
            .map(|i| i as f64 * 0.01 + 0.005 + 0.0025 * (i % 2) as f64)
            .collect();
        let pts = dev.solve(&xs).unwrap();
        let (mut worst_f, mut worst_k, mut worst_e) = ((0.0f64, 0.0), (0.0f64, 0.0), 0.0f64);
        for p in &pts {
            let q = t.lookup(p.x_um).unwrap();
            let df = (q.force_un - p.force_un).abs();
            if df > worst_f.0 {
                worst_f = (df, p.x_um);
            }
            let dk = (q.stiffness_un_per_um - p.stiffness_un_per_um).abs();
            if dk > worst_k.0 {
                worst_k = (dk, p.x_um);
            }
            worst_e = worst_e.max((t.energy_pj(p.x_um).unwrap() - p.energy_pj).abs());
        }
        eprintln!(
            "beam table vs solver: force {:e} uN at {} um, stiffness {:e} uN/um at {} um, energy {worst_e:e} pJ",
            worst_f.0, worst_f.1, worst_k.0, worst_k.1
        );
        // The beam solver's own round-off floor: Newton stops at an out-of-balance force of
        // 64 eps EA/L times the reach (about 1e-6 uN on this mesh), so two solves of one
        // x along different continuation paths differ by that much. The interpolation's
        // own error is far below it: the PRBM's table at the same spacing interpolates to
        // 4e-9 uN, and here the stiffness, the force's derivative, agrees to 1e-6 uN/um.
        assert!(
            worst_f.0 < 2e-6,
            "worst force error {:e} uN at x = {} um",
            worst_f.0,
            worst_f.1
        );
        assert!(
            worst_k.0 < 1e-4,
            "worst stiffness error {:e} uN/um at x = {} um",
            worst_k.0,
            worst_k.1
        );
        assert!(worst_e < 2e-6, "worst energy error {worst_e:e} pJ");
        // Not the PRBM's curve: the beam device's center is stiffer (3.40 against 2.69
        // uN/um) and its force at the PRBM's up point is far from zero.
        let prbm = paper();
        let k0 = t.lookup(0.0).unwrap().stiffness_un_per_um;
        assert!((k0 - 3.396).abs() < 0.01, "beam center stiffness {k0}");
        assert!((prbm.lookup(0.0).unwrap().stiffness_un_per_um - 2.691).abs() < 0.01);
        assert!(t.force_un(20.953).unwrap() > 0.5);
    }

    #[test]
    fn the_beam_plant_falls_back_to_the_beam_solver() {
        let model = Model::of_kind(&Design::paper_2009(), ModelKind::Beam);
        let t = Arc::new(DenseForceTable::build_model(model, (-25.0, 25.0), 0.05).unwrap());
        let dev = BeamDevice::new(&Design::paper_2009());
        let mut c = DeviceCurve::new(t);
        for x in [26.0, 27.5, -30.0, 25.2] {
            let want = dev.at(x).unwrap();
            assert!((c.force_un(x) - want.force_un).abs() < 1e-8, "x = {x}");
            assert!((c.energy_pj(x) - want.energy_pj).abs() < 1e-5, "x = {x}");
        }
        assert_eq!(c.fallback_evals, 8);
        assert_eq!(c.fallback_failures, 0);
    }

    /// A stand-in for a model that solves `[-lo_ok, hi_ok]` only, failing at the first
    /// side it walks past its limit (above center first) and naming the x of the failure,
    /// or with `mirrored`, the failure below center at its mirror image as a mirrored
    /// lower part reports it; records the ranges it was asked for.
    fn stops_at(
        lo_ok: f64,
        hi_ok: f64,
        mirrored: bool,
        asked: &mut Vec<(f64, f64)>,
    ) -> impl FnMut((f64, f64)) -> Result<(f64, f64), SolveError> + '_ {
        move |(lo, hi)| {
            asked.push((lo, hi));
            let fail = |x_um| {
                Err(SolveError {
                    x_um,
                    part: PartName::Upper,
                    reason: "stand-in".into(),
                })
            };
            if hi > hi_ok {
                fail(hi_ok)
            } else if lo < -lo_ok {
                fail(if mirrored { lo_ok } else { -lo_ok })
            } else {
                Ok((lo, hi))
            }
        }
    }

    #[test]
    fn a_range_is_cut_back_to_where_the_model_solves_or_refused_naming_where() {
        for mirrored in [false, true] {
            // Each side 2 % and two nodes short of its failure, on the grid.
            let mut asked = Vec::new();
            let (lo, hi) = cut_back_until_solved(
                (-60.0, 60.0),
                0.01,
                32.0,
                stops_at(45.0, 45.0, mirrored, &mut asked),
            )
            .unwrap();
            assert!(
                (hi - 44.08).abs() < 1e-9 && (lo + 44.08).abs() < 1e-9,
                "{mirrored}: {lo} .. {hi}"
            );
            assert_eq!(asked.len(), 3, "{asked:?}");
        }
        let mut asked = Vec::new();
        let (lo, hi) = cut_back_until_solved(
            (-60.0, 60.0),
            0.01,
            32.0,
            stops_at(45.0, 50.0, false, &mut asked),
        )
        .unwrap();
        assert!(
            (hi - 48.98).abs() < 1e-9 && (lo + 44.08).abs() < 1e-9,
            "{lo} .. {hi}"
        );
        // Needing 46 um on each side, the failure at -45 is the answer.
        let mut asked = Vec::new();
        let e = cut_back_until_solved(
            (-60.0, 60.0),
            0.01,
            46.0,
            stops_at(45.0, 50.0, false, &mut asked),
        )
        .unwrap_err();
        assert_eq!(e.x_um, -45.0);
        // Asked for less than the reach on one side: that side is not needed beyond it.
        let mut asked = Vec::new();
        let (lo, hi) = cut_back_until_solved(
            (-20.0, 60.0),
            0.01,
            32.0,
            stops_at(45.0, 40.0, false, &mut asked),
        )
        .unwrap();
        assert_eq!(lo, -20.0);
        assert!((hi - 39.18).abs() < 1e-9, "{hi}");
    }

    /// The same on a real model's limit: the beam model of the paper's device stops near
    /// |x| = 1537 um, the long segment pulled past its length (about 7 s in a debug
    /// build: `cargo test -p dttm-firmware-sim -- --ignored`).
    #[test]
    #[ignore = "slow in a debug build; the logic is tested by a stand-in above"]
    fn the_beam_models_limit_cuts_the_table_back() {
        let model = Model::of_kind(&Design::paper_2009(), ModelKind::Beam);
        let t =
            DenseForceTable::build_within(model.clone(), (-1700.0, 1700.0), 10.0, 1000.0).unwrap();
        let (lo, hi) = t.range_um();
        assert!(
            hi > 1400.0 && hi < 1537.0 && lo < -1400.0 && lo > -1537.0,
            "{lo} .. {hi}"
        );
        assert_eq!(t.requested_range_um(), (-1700.0, 1700.0));
        let x = hi - 5.0;
        let solved = BeamDevice::new(&Design::paper_2009()).at(x).unwrap();
        assert!((t.force_un(x).unwrap() - solved.force_un).abs() < 1e-6 * solved.force_un.abs());
        let e = DenseForceTable::build_within(model, (-1700.0, 1700.0), 10.0, 1600.0).unwrap_err();
        assert!(e.x_um.abs() > 1500.0 && e.x_um.abs() < 1600.0, "{e}");
    }

    fn stiff_frame() -> Design {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../designs/stiff-frame.toml");
        Design::from_file(&path).unwrap()
    }

    #[test]
    fn a_snapping_device_has_both_paths() {
        // designs/stiff-frame.toml: the lower part snaps at +11.0575 um on the way out and
        // at +6.9587 um on the way back in (the upper part likewise below center).
        let d = stiff_frame();
        let t = DenseForceTable::shared_model(&d, ModelKind::Prbm).unwrap();
        let [low, high] = t.snap_loops();
        let (low, high) = (low.unwrap(), high.unwrap());
        assert!((high.outer_um - 11.0575).abs() < 1e-3, "{high:?}");
        assert!((high.inner_um - 6.9587).abs() < 1e-3, "{high:?}");
        assert!(
            (low.outer_um + high.outer_um).abs() < 1e-9
                && (low.inner_um + high.inner_um).abs() < 1e-9
        );
        // Each path against its own solver between nodes, away from the snap intervals.
        let dev = Device::new(&d);
        let a = t.analysis().unwrap().tristable.unwrap();
        let xs: Vec<f64> = (-2900..2900)
            .step_by(7)
            .map(|i| i as f64 * 0.01 + 0.005 + 0.0025 * (i % 2) as f64)
            .filter(|x| t.snaps().iter().all(|s| (x - s.2).abs() > 0.1))
            .collect();
        for (kind, path) in [
            (PathKind::Loading, dev.loading_path(&xs).unwrap()),
            (
                PathKind::Return,
                dev.return_path(&xs, (a.down_um, a.up_um)).unwrap(),
            ),
        ] {
            let mut worst = (0.0f64, 0.0);
            for p in &path.points {
                let q = t.lookup_on(kind, p.x_um).unwrap();
                let df = (q.force_un - p.force_un).abs();
                if df > worst.0 {
                    worst = (df, p.x_um);
                }
                let de = (t.energy_pj_on(kind, p.x_um).unwrap() - p.energy_pj).abs();
                assert!(
                    de < 1e-6,
                    "{kind} path: energy off by {de:e} pJ at x = {} um",
                    p.x_um
                );
            }
            eprintln!(
                "{kind} path table vs solver: worst {:e} uN at {} um",
                worst.0, worst.1
            );
            assert!(
                worst.0 < 1e-6,
                "{kind} path: force off by {:e} uN at x = {} um",
                worst.0,
                worst.1
            );
        }
        // Inside a loop the two paths differ; outside they are one.
        let (fl, fr) = (
            t.lookup_on(PathKind::Loading, 9.0).unwrap(),
            t.lookup_on(PathKind::Return, 9.0).unwrap(),
        );
        assert!((fl.force_un - fr.force_un).abs() > 5.0, "{fl:?} {fr:?}");
        for x in [3.0, 15.0, -20.0] {
            let (l, r) = (
                t.force_un_on(PathKind::Loading, x).unwrap(),
                t.force_un_on(PathKind::Return, x).unwrap(),
            );
            assert!((l - r).abs() < PATHS_AGREE_UN, "x = {x}: {l} against {r}");
        }
    }

    #[test]
    fn the_curve_follows_the_branch_the_shuttle_came_by() {
        let d = stiff_frame();
        let t = DenseForceTable::shared_model(&d, ModelKind::Prbm).unwrap();
        let loading = t.force_un_on(PathKind::Loading, 9.0).unwrap();
        let returning = t.force_un_on(PathKind::Return, 9.0).unwrap();
        let mut c = DeviceCurve::new(t.clone());
        // Out from center to 9 um: inside the loop, still on the loading branch.
        for x in [0.0, 5.0, 8.0, 9.0] {
            c.observe(x);
        }
        assert_eq!(c.path_at(9.0), PathKind::Loading);
        assert_eq!(c.force_un(9.0), loading);
        // On to 12 um (past the lower part's fold at 11.06) and back to 9: the part has
        // snapped, the force is the return path's; below center nothing changed.
        c.observe(12.0);
        c.observe(9.0);
        assert_eq!(c.path_at(9.0), PathKind::Return);
        assert_eq!(c.force_un(9.0), returning);
        assert_eq!(c.path_at(-9.0), PathKind::Loading);
        // In past the return fold at 6.96 um and out to 9 again: loading branch.
        c.observe(6.0);
        c.observe(9.0);
        assert_eq!(c.force_un(9.0), loading);
        // A device without snaps has no loops and one path.
        assert_eq!(paper().snap_loops(), [None, None]);
    }
}
