//! The simulated device's force-deflection curve as a dense f64 table.
//!
//! The plant needs F(x) four times per integration step, millions of times per run; the
//! full solver costs microseconds per point even warm-started, so the curve is solved
//! once per simulated device on a dense grid (default 0.01 um over [-60, 60] um) and
//! interpolated by the cubic Hermite polynomial of the solver's force and its exact
//! stiffness at the nodes. This is a *simulation* table, independent of the firmware's
//! f32 table (`dttm_core::table::ForceTable`, 100 fitted intervals): the point of the
//! simulator is to run the firmware against a device it does not know exactly.
//!
//! Promises: inside its range the table's force is continuous with a continuous
//! derivative (the Hermite interpolant is C1), its energy is exactly the integral of its
//! force (node energies are accumulated from the cubics, anchored at the solver's energy
//! at x = 0), and the test `matches_the_solver_between_nodes` bounds its error against
//! the solver: on the paper's device, at interval midpoints and quarter points, force
//! within 1e-8 uN (measured 3.9e-9 uN against a peak of 35 uN), stiffness within 1e-5
//! uN/um, energy within 1e-8 pJ.
//! Outside its range [`DenseForceTable::lookup`] answers `None`; [`DeviceCurve`] then
//! falls back to the solver itself, continued from the nearest table end.

use dttm_tables::design::Design;
use dttm_tables::model::{Device, DevicePoint, SolveError};
use std::sync::{Arc, Mutex, OnceLock};

/// Default table range, um: three times the stable positions of the paper's device.
pub const DEFAULT_RANGE_UM: (f64, f64) = (-60.0, 60.0);
/// Default node spacing, um.
pub const DEFAULT_STEP_UM: f64 = 0.01;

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
    ends: [DevicePoint; 2],
    device: Device,
}

impl DenseForceTable {
    /// Solves `design` at every node of `[lo, hi]` (which must hold 0) spaced `step_um`.
    pub fn build(design: &Design, (lo, hi): (f64, f64), step_um: f64) -> Result<Self, SolveError> {
        assert!(
            lo < 0.0 && hi > 0.0 && step_um > 0.0,
            "the table range must hold 0"
        );
        let device = Device::new(design);
        // Nodes on a grid through 0, so that the anchor of the energies is a node.
        let n_lo = (-lo / step_um).round() as i64;
        let n_hi = (hi / step_um).round() as i64;
        let xs: Vec<f64> = (-n_lo..=n_hi).map(|i| i as f64 * step_um).collect();
        let pts = device.solve(&xs)?;
        let h = step_um;
        let coeffs: Vec<[f64; 4]> = pts
            .windows(2)
            .map(|w| {
                let (f0, k0) = (w[0].force_un, w[0].stiffness_un_per_um * h);
                let (f1, k1) = (w[1].force_un, w[1].stiffness_un_per_um * h);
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
        energy_pj[i0] = pts[i0].energy_pj;
        let integral = |c: &[f64; 4]| h * (c[0] + c[1] / 2.0 + c[2] / 3.0 + c[3] / 4.0);
        for i in i0..coeffs.len() {
            energy_pj[i + 1] = energy_pj[i] + integral(&coeffs[i]);
        }
        for i in (0..i0).rev() {
            energy_pj[i] = energy_pj[i + 1] - integral(&coeffs[i]);
        }
        Ok(DenseForceTable {
            x_min_um: xs[0],
            step_um: h,
            inv_step: 1.0 / h,
            coeffs,
            energy_pj,
            ends: [pts[0], pts[pts.len() - 1]],
            device,
        })
    }

    /// The table of `design` over the default range and spacing, built once per design
    /// (by fingerprint) and shared: a few switches or ten thousand on one device cost
    /// the same table.
    pub fn shared(design: &Design) -> Result<Arc<Self>, SolveError> {
        type Cache = Mutex<Vec<(u64, Arc<DenseForceTable>)>>;
        static CACHE: OnceLock<Cache> = OnceLock::new();
        let key = design.fingerprint();
        let cache = CACHE.get_or_init(|| Mutex::new(Vec::new()));
        if let Some((_, t)) = cache
            .lock()
            .expect("table cache")
            .iter()
            .find(|(k, _)| *k == key)
        {
            return Ok(t.clone());
        }
        let t = Arc::new(Self::build(design, DEFAULT_RANGE_UM, DEFAULT_STEP_UM)?);
        let mut c = cache.lock().expect("table cache");
        if c.len() >= 32 {
            c.remove(0);
        }
        c.push((key, t.clone()));
        Ok(t)
    }

    /// The table's range, um.
    pub fn range_um(&self) -> (f64, f64) {
        (
            self.x_min_um,
            self.x_min_um + self.step_um * self.coeffs.len() as f64,
        )
    }

    /// Node spacing, um.
    pub fn step_um(&self) -> f64 {
        self.step_um
    }

    /// The device model the table was solved from.
    pub fn device(&self) -> &Device {
        &self.device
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

/// A device's curve everywhere: the dense table inside its range, the solver (continued
/// from the nearest table end, warm-started from the last fallback point) outside it.
#[derive(Debug, Clone)]
pub struct DeviceCurve {
    table: Arc<DenseForceTable>,
    last_fallback: Option<DevicePoint>,
    /// Force evaluations that needed the solver.
    pub fallback_evals: u64,
    /// Fallback evaluations where the solver failed too and the force was extrapolated
    /// linearly from the table's end (reported by the simulation; never expected).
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
            None => self.fallback(x_um).force_un,
        }
    }

    /// Whole-device energy at `x_um`, pJ (relative to x = 0).
    pub fn energy_pj(&mut self, x_um: f64) -> f64 {
        match self.table.energy_pj(x_um) {
            Some(e) => e,
            None => {
                // The solver's energy is continuous with the table's at the ends (both
                // are the integral of the same force to within the table's error).
                self.fallback(x_um).energy_pj
            }
        }
    }

    #[cold]
    fn fallback(&mut self, x_um: f64) -> DevicePoint {
        self.fallback_evals += 1;
        let t = &self.table;
        let end = if x_um < 0.0 { t.ends[0] } else { t.ends[1] };
        let from = match self.last_fallback {
            Some(p)
                if (p.x_um < 0.0) == (x_um < 0.0)
                    && (p.x_um - x_um).abs() < (end.x_um - x_um).abs() =>
            {
                p
            }
            _ => end,
        };
        match t.device.solve_from(&from, x_um) {
            Ok(p) => {
                self.last_fallback = Some(p);
                p
            }
            Err(_) => {
                self.fallback_failures += 1;
                let mut p = end;
                p.force_un = end.force_un + end.stiffness_un_per_um * (x_um - end.x_um);
                p.energy_pj = end.energy_pj
                    + (end.force_un + 0.5 * end.stiffness_un_per_um * (x_um - end.x_um))
                        * (x_um - end.x_um);
                p.x_um = x_um;
                p
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
