//! The simulated device's force-deflection curve as a dense f64 table, from either model
//! of dttm-tables (the paper's PRBM or the beam model).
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
//! Promises: inside its range the table's force is continuous with a continuous
//! derivative (the Hermite interpolant is C1), its energy is exactly the integral of its
//! force (node energies are accumulated from the cubics, anchored at the solver's energy
//! at x = 0), and the tests `matches_the_solver_between_nodes` (PRBM) and
//! `the_beam_table_matches_the_beam_solver_between_nodes` bound its error against the
//! solver at interval midpoints and quarter points: on the paper's device, force within
//! 1e-8 uN (PRBM, measured 3.9e-9 uN against a peak of 35 uN) and 2e-6 uN (beam model,
//! measured 4.5e-7 uN against a peak of 32.5 uN: the beam solver's own convergence floor),
//! stiffness within 1e-5 and 1e-4 uN/um, energy within 1e-8 and 2e-6 pJ.
//!
//! A model may stop solving short of the requested range (the beam model of some designs
//! does not follow its branch far beyond the stable points): [`DenseForceTable::shared_model`]
//! then shrinks that side of the range to what the model solves and says so
//! ([`DenseForceTable::range_um`], [`DenseForceTable::requested_range_um`]). Outside its
//! range [`DenseForceTable::lookup`] answers `None`; [`DeviceCurve`] then falls back to the
//! model itself, continued from the nearest table end, and extrapolates linearly (counted)
//! where the model fails too; the travel stops (+/-30 um) keep a shuttle inside the table
//! in every run the simulator's defaults make.

use dttm_tables::analysis::{self, Analysis};
use dttm_tables::design::{Design, ModelKind};
use dttm_tables::force_model::{CurvePoint as _, ForceModel, Model, ModelPoint};
use dttm_tables::model::SolveError;
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

/// Default table range, um: three times the stable positions of the paper's device.
pub const DEFAULT_RANGE_UM: (f64, f64) = (-60.0, 60.0);
/// Default node spacing, um.
pub const DEFAULT_STEP_UM: f64 = 0.01;
/// A shared table shrunk because its model stopped solving must still reach this far on
/// each side, um: beyond the travel stops (30 um) with room for a bounce.
pub const MIN_RANGE_UM: f64 = 32.0;

/// Force, stiffness and energy of the device at one displacement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurvePoint {
    /// Whole-device force needed to hold the shuttle there, uN (positive upwards).
    pub force_un: f64,
    /// dF/dx, uN/um.
    pub stiffness_un_per_um: f64,
}

/// Cubic Hermite table of one device's whole-device force.
#[derive(Debug, Clone)]
pub struct DenseForceTable {
    x_min_um: f64,
    step_um: f64,
    inv_step: f64,
    /// Per interval, Horner coefficients of F(t), t = (x - x_i) / step in [0, 1].
    coeffs: Vec<[f64; 4]>,
    /// Energy at each node, pJ.
    energy_pj: Vec<f64>,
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

impl DenseForceTable {
    /// Solves `design` with the model its `[model] kind` names at every node of
    /// `[lo, hi]` (which must hold 0) spaced `step_um`.
    pub fn build(design: &Design, range: (f64, f64), step_um: f64) -> Result<Self, SolveError> {
        Self::build_model(Model::new(design), range, step_um)
    }

    /// Solves `model` at every node of `[lo, hi]` (which must hold 0) spaced `step_um`;
    /// errs where the model fails.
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
        let pts = model.solve(&xs)?;
        let h = step_um;
        let coeffs: Vec<[f64; 4]> = pts
            .windows(2)
            .map(|w| {
                let (f0, k0) = (w[0].force_un(), w[0].stiffness_un_per_um() * h);
                let (f1, k1) = (w[1].force_un(), w[1].stiffness_un_per_um() * h);
                [
                    f0,
                    k0,
                    3.0 * (f1 - f0) - 2.0 * k0 - k1,
                    2.0 * (f0 - f1) + k0 + k1,
                ]
            })
            .collect();
        let i0 = n_lo as usize;
        let mut energy_pj = vec![0.0; pts.len()];
        energy_pj[i0] = pts[i0].energy_pj();
        let integral = |c: &[f64; 4]| h * (c[0] + c[1] / 2.0 + c[2] / 3.0 + c[3] / 4.0);
        for i in i0..coeffs.len() {
            energy_pj[i + 1] = energy_pj[i] + integral(&coeffs[i]);
        }
        for i in (0..i0).rev() {
            energy_pj[i] = energy_pj[i + 1] - integral(&coeffs[i]);
        }
        let ends = [pts[0].clone(), pts[pts.len() - 1].clone()];
        drop(pts);
        Ok(DenseForceTable {
            x_min_um: xs[0],
            step_um: h,
            inv_step: 1.0 / h,
            coeffs,
            energy_pj,
            ends,
            model,
            requested_um: (lo, hi),
            built_in: started.elapsed(),
            analysis: OnceLock::new(),
        })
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
        let (mut lo, mut hi) = range;
        let need_lo = (-min_reach_um).max(range.0);
        let need_hi = min_reach_um.min(range.1);
        let started = Instant::now();
        loop {
            match Self::build_model(model.clone(), (lo, hi), step_um) {
                Ok(mut t) => {
                    t.requested_um = range;
                    t.built_in = started.elapsed();
                    return Ok(t);
                }
                Err(e) => {
                    // Two nodes and 2 % inward of where it failed: the continuation's
                    // last steps before a failure are the least trustworthy.
                    let cut = 0.98 * e.x_um.abs() - 2.0 * step_um;
                    let cut = (cut / step_um).floor() * step_um;
                    // The side the error names; a mirrored lower part's failure may be
                    // named at its mirror image, so the other side if that one is not
                    // reached.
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
        }
    }

    /// The table of `design` under the model its `[model] kind` names, over the default
    /// range and spacing; see [`DenseForceTable::shared_model`].
    pub fn shared(design: &Design) -> Result<Arc<Self>, SolveError> {
        Self::shared_model(design, design.model_kind)
    }

    /// The table of `design` under `kind`, over the default range (shrunk where the
    /// model stops solving, [`DenseForceTable::build_within`]) and spacing, built once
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
            )
            .map(Arc::new)
        })
        .clone()
    }

    /// The table's range, um.
    pub fn range_um(&self) -> (f64, f64) {
        (
            self.x_min_um,
            self.x_min_um + self.step_um * self.coeffs.len() as f64,
        )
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
        self.coeffs.len() + 1
    }

    /// Wall time its solve took (all tries of [`DenseForceTable::build_within`]).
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

    /// The model's own analysis of the tabulated device (equilibria, basins, thresholds:
    /// the simulated device's truth), over the analysis' default range; made once.
    pub fn analysis(&self) -> Result<&Analysis, SolveError> {
        self.analysis
            .get_or_init(|| analysis::analyse(&self.model))
            .as_ref()
            .map_err(Clone::clone)
    }

    #[inline]
    fn locate(&self, x_um: f64) -> Option<(usize, f64)> {
        let u = (x_um - self.x_min_um) * self.inv_step;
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

    /// Force and stiffness at `x_um`; `None` outside the range.
    #[inline]
    pub fn lookup(&self, x_um: f64) -> Option<CurvePoint> {
        let (i, t) = self.locate(x_um)?;
        let c = &self.coeffs[i];
        Some(CurvePoint {
            force_un: c[0] + t * (c[1] + t * (c[2] + t * c[3])),
            stiffness_un_per_um: (c[1] + t * (2.0 * c[2] + t * 3.0 * c[3])) * self.inv_step,
        })
    }

    /// Force only, uN; `None` outside the range (the integrator's hot path).
    #[inline]
    pub fn force_un(&self, x_um: f64) -> Option<f64> {
        let (i, t) = self.locate(x_um)?;
        let c = &self.coeffs[i];
        Some(c[0] + t * (c[1] + t * (c[2] + t * c[3])))
    }

    /// Energy at `x_um`, pJ: the integral of the table's force from x = 0.
    pub fn energy_pj(&self, x_um: f64) -> Option<f64> {
        let (i, t) = self.locate(x_um)?;
        let c = &self.coeffs[i];
        let integral = t * (c[0] + t * (c[1] / 2.0 + t * (c[2] / 3.0 + t * c[3] / 4.0)));
        Some(self.energy_pj[i] + self.step_um * integral)
    }
}

/// A device's curve everywhere: the dense table inside its range, the model (continued
/// from the nearest table end, warm-started from the last fallback point) outside it.
#[derive(Debug, Clone)]
pub struct DeviceCurve {
    table: Arc<DenseForceTable>,
    last_fallback: Option<ModelPoint>,
    /// Force evaluations that needed the solver.
    pub fallback_evals: u64,
    /// Fallback evaluations where the model failed too and the force was extrapolated
    /// linearly from the table's end (reported by the simulation).
    pub fallback_failures: u64,
}

impl DeviceCurve {
    /// The curve of the device tabulated in `table`.
    pub fn new(table: Arc<DenseForceTable>) -> DeviceCurve {
        DeviceCurve {
            table,
            last_fallback: None,
            fallback_evals: 0,
            fallback_failures: 0,
        }
    }

    /// The table behind the curve.
    pub fn table(&self) -> &Arc<DenseForceTable> {
        &self.table
    }

    /// Whole-device force at `x_um`, uN.
    #[inline]
    pub fn force_un(&mut self, x_um: f64) -> f64 {
        match self.table.force_un(x_um) {
            Some(f) => f,
            None => self.fallback(x_um).0,
        }
    }

    /// Whole-device energy at `x_um`, pJ (relative to x = 0).
    pub fn energy_pj(&mut self, x_um: f64) -> f64 {
        match self.table.energy_pj(x_um) {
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

    #[test]
    fn a_model_that_stops_short_gets_a_shorter_table_or_an_error_naming_where() {
        // The PRBM of a stiff frame (a = 1 um) loses its branch at |x| = 13.66 um.
        let mut d = Design::paper_2009();
        d.upper.a_um = 1.0;
        d.lower.a_um = 1.0;
        // Reaching 10 um is enough: both sides are cut back to just short of the failure.
        let t = DenseForceTable::build_within(Model::new(&d), (-20.0, 20.0), 0.05, 10.0).unwrap();
        let (lo, hi) = t.range_um();
        assert!(
            hi > 13.0 && hi < 13.66 && lo < -13.0 && lo > -13.66,
            "{lo} .. {hi}"
        );
        assert_eq!(t.requested_range_um(), (-20.0, 20.0));
        let solved = Device::new(&d).at(hi - 0.005).unwrap();
        assert!((t.force_un(hi - 0.005).unwrap() - solved.force_un).abs() < 1e-6);
        // Needing 30 um (a plant with stops at 30 um), the table is refused where the
        // model failed.
        let e =
            DenseForceTable::build_within(Model::new(&d), (-20.0, 20.0), 0.05, 30.0).unwrap_err();
        assert!(e.x_um.abs() > 13.0 && e.x_um.abs() < 14.0, "{e}");
    }
}
