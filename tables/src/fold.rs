//! Continuation of an equilibrium path through its folds, for any system that gives its
//! energy and exact derivatives ([`Equilibria`]).
//!
//! At a fixed control x a system rests at a minimum of its energy over its free
//! unknowns u. The set of stationary points g(u, x) = dE/du = 0 is a curve in (u, x);
//! where its tangent turns back in x (a fold, det d2E/du2 = 0) a branch of minima ends
//! and the system snaps to another one. A caller walks a branch its own way where
//! nothing folds; this module takes over where that stops:
//!
//! - [`follow_branch`]: pseudo-arclength continuation (Keller's bordered system, in
//!   coordinates scaled to lengths by [`Equilibria::weights`]) from a minimum, until a
//!   target x is reached or the minimum ends, the end located by bisection on the arclength
//!   to where the Hessian stops being positive definite;
//! - [`descend`]: from the end of a branch, the minimum the system falls into at that x
//!   (damped Newton with a Levenberg shift and a line search on the energy);
//! - [`trace_branch`]: a whole equilibrium curve over an x range, unstable stretches
//!   included, with every change of stability located.
//!
//! Promises: every point returned is a stationary point converged to the system's
//! gradient tolerance; a point called stable has a positive definite Hessian (dense
//! Cholesky); no function loops without bound (every walk has a step limit) or panics on
//! non-finite values (they are failures with a reason).
//!
//! Linear algebra is dense, nalgebra's LU with partial pivoting and Cholesky. This code
//! runs only near folds, on systems of a few to a few hundred unknowns.

// Dense matrix code reads best with indices.
#![allow(clippy::needless_range_loop)]

use nalgebra::{Cholesky as NaCholesky, DMatrix, DVector, Dyn, LU};

/// The energy of a system over its free unknowns u at control x, with what the
/// continuation needs of it.
pub(crate) trait Equilibria {
    /// Number of free unknowns.
    fn dim(&self) -> usize;
    /// Energy, gradient and Hessian at (u, x).
    fn eval(&self, u: &[f64], x: f64) -> Eval;
    /// Energy alone.
    fn energy_at(&self, u: &[f64], x: f64) -> f64;
    /// Length per unit of each unknown (an angle's lever arm; 1 for a displacement): the
    /// arclength metric.
    fn weights(&self) -> Vec<f64>;
    /// The gradient's infinity norm at which (u, x) counts as stationary.
    fn gradient_tol(&self, u: &[f64], x: f64, eval: &Eval) -> f64;
    /// Arclength steps one continuation over `dx` of control travel may take before it is
    /// given up: [`arc_step_budget`] of [`MAX_ARC_STEPS`] unless the system's steps are
    /// dear (many unknowns) and it sets a smaller base.
    fn arc_step_budget(&self, dx: f64) -> usize {
        arc_step_budget(MAX_ARC_STEPS, dx)
    }
}

/// Energy and derivatives of a system at (u, x).
#[derive(Debug, Clone)]
pub(crate) struct Eval {
    /// Energy.
    pub e: f64,
    /// dE/du.
    pub g: Vec<f64>,
    /// d2E/du2, row-major, dim x dim.
    pub k: Vec<f64>,
    /// d2E/du dx.
    pub kx: Vec<f64>,
}

impl Eval {
    fn finite(&self) -> bool {
        self.e.is_finite()
            && self.g.iter().all(|v| v.is_finite())
            && self.k.iter().all(|v| v.is_finite())
            && self.kx.iter().all(|v| v.is_finite())
    }
}

/// A point (u, x) of an equilibrium path.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Pt {
    /// The free unknowns.
    pub u: Vec<f64>,
    /// The control.
    pub x: f64,
}

/// The largest arclength step, um.
pub(crate) const MAX_ARC_STEP_UM: f64 = 0.25;
/// The first arclength step after the fast path stopped, um.
const FIRST_ARC_STEP_UM: f64 = 0.01;
/// The smallest arclength step before the continuation gives up, um.
const MIN_ARC_STEP_UM: f64 = 1e-9;
/// The base of a continuation's step budget for a system whose steps cost little (few
/// unknowns).
pub(crate) const MAX_ARC_STEPS: usize = 20_000;

/// The step budget of a continuation over `dx` of control travel: `base` steps, plus
/// four times the steps a straight walk at [`MAX_ARC_STEP_UM`] would take (a long walk
/// is allowed its length).
pub(crate) fn arc_step_budget(base: usize, dx: f64) -> usize {
    let walk = (4.0 * dx.abs() / MAX_ARC_STEP_UM).ceil();
    // A non-finite or absurd range adds nothing: the walk then has its base.
    base + if walk.is_finite() && walk < 1e9 {
        walk as usize
    } else {
        0
    }
}
/// Two consecutive tangents must agree to this cosine, or the step is halved: the
/// continuation never turns a corner in one step, so it cannot cross to another curve.
const MIN_TANGENT_COS: f64 = 0.95;
/// The arclength interval to which a change of stability is located, um. Near a fold x
/// varies with the square of the arclength, so the fold's x is far finer than this.
const LOCATE_TOL_UM: f64 = 1e-9;

/// LU factors of a dense square matrix with partial pivoting (nalgebra's).
pub(crate) struct Lu(LU<f64, Dyn, Dyn>);

impl Lu {
    /// Factors `a` (row-major, n x n); `None` when a pivot vanishes (at or below 1e-15 ulp
    /// of the largest entry) or an entry is not finite.
    pub fn new(a: Vec<f64>, n: usize) -> Option<Lu> {
        let scale = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        if !(scale.is_finite() && scale > 0.0) {
            return None;
        }
        let lu = DMatrix::from_row_slice(n, n, &a).lu();
        // The pivots are U's diagonal.
        let tiny = (1e-15 * scale * f64::EPSILON).max(1e-300);
        let f = lu.lu_internal();
        (0..n).all(|i| f[(i, i)].abs() > tiny).then_some(Lu(lu))
    }

    /// Solves A x = b.
    pub fn solve(&self, b: &[f64]) -> Vec<f64> {
        let mut x = DVector::from_column_slice(b);
        // Every pivot was checked non-zero when factoring.
        self.0.solve_mut(&mut x);
        x.data.into()
    }
}

/// Cholesky factors of a symmetric positive definite matrix (nalgebra's).
pub(crate) struct Cholesky(NaCholesky<f64, Dyn>);

impl Cholesky {
    /// Solves A x = b.
    fn solve(&self, b: &[f64]) -> Vec<f64> {
        let mut x = DVector::from_column_slice(b);
        self.0.solve_mut(&mut x);
        x.data.into()
    }
}

/// Cholesky factors of a symmetric matrix (row-major, n x n, its lower triangle read),
/// `None` when it is not positive definite (a pivot at or below rounding of its diagonal
/// entry, 1e-13 of it).
pub(crate) fn cholesky(a: &[f64], n: usize) -> Option<Cholesky> {
    // nalgebra reads the lower triangle; it refuses a pivot that is not positive, and the
    // one kept here must also stand above rounding of its diagonal entry.
    let c = NaCholesky::new(DMatrix::from_row_slice(n, n, a))?;
    let l = c.l_dirty();
    (0..n)
        .all(|i| {
            let p = l[(i, i)] * l[(i, i)];
            p.is_finite() && p > 1e-13 * a[i * n + i].abs()
        })
        .then_some(Cholesky(c))
}

/// Whether the Hessian of an evaluation is positive definite: a minimum over u.
pub(crate) fn is_minimum(ev: &Eval, n: usize) -> bool {
    cholesky(&ev.k, n).is_some()
}

fn norm_inf(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

fn normalize(mut v: Vec<f64>) -> Option<Vec<f64>> {
    let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    if !(n.is_finite() && n > 0.0) {
        return None;
    }
    v.iter_mut().for_each(|x| *x /= n);
    Some(v)
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// The bordered matrix [K W^-1, kx; t^T] of the scaled unknowns (s = w u, x).
fn bordered(ev: &Eval, w: &[f64], t: &[f64]) -> Vec<f64> {
    let n = w.len();
    let m = n + 1;
    let mut a = vec![0.0; m * m];
    for i in 0..n {
        for j in 0..n {
            a[i * m + j] = ev.k[i * n + j] / w[j];
        }
        a[i * m + n] = ev.kx[i];
    }
    a[n * m..].copy_from_slice(t);
    a
}

/// The unit tangent (scaled) of the path at an evaluated point, oriented along `reference`.
fn tangent(ev: &Eval, w: &[f64], reference: &[f64]) -> Option<Vec<f64>> {
    let n = w.len();
    let lu = Lu::new(bordered(ev, w, reference), n + 1)?;
    let mut rhs = vec![0.0; n + 1];
    rhs[n] = 1.0;
    normalize(lu.solve(&rhs))
}

/// The unit tangent of a branch of minima at a stable point, pointing to increasing x
/// when `dir > 0`.
fn tangent_along_x(ev: &Eval, w: &[f64], dir: f64) -> Option<Vec<f64>> {
    let n = w.len();
    let dudx = cholesky(&ev.k, n)?.solve(&ev.kx);
    let mut t: Vec<f64> = dudx.iter().zip(w).map(|(d, w)| -d * w * dir).collect();
    t.push(dir);
    normalize(t)
}

fn scaled_step(p: &Pt, w: &[f64], t: &[f64], ds: f64) -> Pt {
    Pt {
        u: p.u
            .iter()
            .zip(w)
            .zip(t)
            .map(|((u, w), t)| u + ds * t / w)
            .collect(),
        x: p.x + ds * t[w.len()],
    }
}

/// Newton on {g = 0, t . (s - s_pred) = 0} from the predictor `pred`; `None` when it does
/// not converge or a correction is larger than `max_move` (scaled, um): the corrector
/// then left the neighbourhood of the predicted point.
fn correct<S: Equilibria + ?Sized>(
    sys: &S,
    pred: &Pt,
    t: &[f64],
    max_move: f64,
) -> Option<(Pt, Eval)> {
    let w = sys.weights();
    let n = w.len();
    let mut z = pred.clone();
    let mut moved = 0.0;
    for _ in 0..25 {
        let ev = sys.eval(&z.u, z.x);
        if !ev.finite() {
            return None;
        }
        let mut c = (z.x - pred.x) * t[n];
        for i in 0..n {
            c += t[i] * w[i] * (z.u[i] - pred.u[i]);
        }
        let tol = sys.gradient_tol(&z.u, z.x, &ev);
        if norm_inf(&ev.g) <= tol && c.abs() <= 1e-9 * (1.0 + max_move) {
            return Some((z, ev));
        }
        let lu = Lu::new(bordered(&ev, &w, t), n + 1)?;
        let mut r: Vec<f64> = ev.g.iter().map(|g| -g).collect();
        r.push(-c);
        let d = lu.solve(&r);
        let step = norm_inf(&d);
        if !step.is_finite() {
            return None;
        }
        moved += step;
        if moved > max_move {
            return None;
        }
        for i in 0..n {
            z.u[i] += d[i] / w[i];
        }
        z.x += d[n];
        if step <= 1e-13 * (1.0 + z.x.abs()) {
            // At rounding: accept if the gradient is near its tolerance.
            let ev = sys.eval(&z.u, z.x);
            let tol = sys.gradient_tol(&z.u, z.x, &ev);
            return (norm_inf(&ev.g) <= 1e3 * tol).then_some((z, ev));
        }
    }
    None
}

/// Newton at fixed x on g(u, x) = 0 from `u0`: a stationary point, stable or not.
pub(crate) fn stationary_at<S: Equilibria + ?Sized>(
    sys: &S,
    u0: &[f64],
    x: f64,
) -> Option<(Vec<f64>, Eval)> {
    let n = sys.dim();
    let w = sys.weights();
    let mut u = u0.to_vec();
    for _ in 0..30 {
        let ev = sys.eval(&u, x);
        if !ev.finite() {
            return None;
        }
        if norm_inf(&ev.g) <= sys.gradient_tol(&u, x, &ev) {
            return Some((u, ev));
        }
        let lu = Lu::new(ev.k.clone(), n)?;
        let d = lu.solve(&ev.g);
        let mv = d
            .iter()
            .zip(&w)
            .fold(0.0f64, |m, (d, w)| m.max((d * w).abs()));
        if !mv.is_finite() || mv > 1.0 {
            return None;
        }
        u.iter_mut().zip(&d).for_each(|(u, d)| *u -= d);
        if mv <= 1e-13 {
            let ev = sys.eval(&u, x);
            return (norm_inf(&ev.g) <= 1e3 * sys.gradient_tol(&u, x, &ev)).then_some((u, ev));
        }
    }
    None
}

/// How a walk along a branch of minima ended.
#[derive(Debug, Clone)]
pub(crate) enum BranchEnd {
    /// The branch reaches the target x; the minimum there.
    Reached(Pt),
    /// The minimum ends before the target: the last stable point (the fold, located to
    /// [`LOCATE_TOL_UM`] of arclength), and the x-component of the path's unit tangent
    /// there (near zero at a fold; not at a branch point).
    Ends {
        /// The end of the branch.
        at: Pt,
        /// The path's unit tangent there (scaled unknowns, then x): at a fold its
        /// x-component is near zero and the rest is the direction the system snaps along.
        tangent: Vec<f64>,
    },
}

/// One pseudo-arclength step of length `ds` (scaled) from `z` along its unit tangent
/// `t`: the predictor along the tangent, the corrector back onto the curve, and the new
/// point's unit tangent, oriented along `t`. `None` when the corrector fails or the
/// tangent turns by more than [`MIN_TANGENT_COS`] allows (a corner: the step may have
/// crossed to another curve); the caller then halves the step.
fn arc_step<S: Equilibria + ?Sized>(
    sys: &S,
    w: &[f64],
    z: &Pt,
    t: &[f64],
    ds: f64,
) -> Option<(Pt, Eval, Vec<f64>)> {
    let (zn, evn) = correct(sys, &scaled_step(z, w, t, ds), t, 0.5 * ds + 1e-6)?;
    let tn = tangent(&evn, w, t)?;
    (dot(t, &tn) >= MIN_TANGENT_COS).then_some((zn, evn, tn))
}

/// From a minimum `start`, walks the branch by pseudo-arclength towards `x_target`
/// (direction `dir` = sign of x_target - start.x) until it gets there or the minimum
/// ends.
pub(crate) fn follow_branch<S: Equilibria + ?Sized>(
    sys: &S,
    start: &Pt,
    x_target: f64,
) -> Result<BranchEnd, String> {
    let w = sys.weights();
    let n = w.len();
    let dir = if x_target >= start.x { 1.0 } else { -1.0 };
    let ev0 = sys.eval(&start.u, start.x);
    let mut t = tangent_along_x(&ev0, &w, dir).ok_or_else(|| {
        format!(
            "the continuation cannot start at x = {:+.6} um: the point is not a minimum",
            start.x
        )
    })?;
    let mut z = start.clone();
    let mut ds = FIRST_ARC_STEP_UM;
    let budget = sys.arc_step_budget(x_target - start.x);
    for _ in 0..budget {
        let Some((zn, evn, tn)) = arc_step(sys, &w, &z, &t, ds) else {
            ds *= 0.5;
            if ds < MIN_ARC_STEP_UM {
                return Err(format!(
                    "the arclength continuation stalls at x = {:+.6} um",
                    z.x
                ));
            }
            continue;
        };
        if !is_minimum(&evn, n) {
            let (at, tx) = locate_loss(sys, &z, &t, ds)?;
            // A target before the end of the branch is still reached on it.
            if (x_target - at.x) * dir <= 0.0 {
                return reach(sys, &z, &at, x_target).map(BranchEnd::Reached);
            }
            return Ok(BranchEnd::Ends { at, tangent: tx });
        }
        if (zn.x - x_target) * dir >= 0.0 {
            return reach(sys, &z, &zn, x_target).map(BranchEnd::Reached);
        }
        z = zn;
        t = tn;
        ds = (ds * 1.5).min(MAX_ARC_STEP_UM);
    }
    Err(format!(
        "the arclength continuation did not reach x = {x_target:+.6} um in {budget} steps"
    ))
}

/// The stable point at `x` between two stable points `a` and `b` of one branch (x
/// between theirs), by Newton at fixed x from the linear interpolation.
fn reach<S: Equilibria + ?Sized>(sys: &S, a: &Pt, b: &Pt, x: f64) -> Result<Pt, String> {
    let f = if b.x != a.x {
        ((x - a.x) / (b.x - a.x)).clamp(0.0, 1.0)
    } else {
        1.0
    };
    let guess: Vec<f64> = a.u.iter().zip(&b.u).map(|(p, q)| p + f * (q - p)).collect();
    match stationary_at(sys, &guess, x) {
        Some((u, ev)) if is_minimum(&ev, sys.dim()) => Ok(Pt { u, x }),
        _ => Err(format!(
            "no converged minimum at x = {x:+.6} um between two points of its branch"
        )),
    }
}

/// Bisection on the arclength from the stable point `z` (tangent `t`) to where the
/// minimum ends, at most `ds` on: the last stable point and its unit tangent.
fn locate_loss<S: Equilibria + ?Sized>(
    sys: &S,
    z: &Pt,
    t: &[f64],
    ds: f64,
) -> Result<(Pt, Vec<f64>), String> {
    let (best, best_ev) = locate(sys, z, t, ds, true);
    let tn = tangent(&best_ev, &sys.weights(), t).unwrap_or_else(|| t.to_vec());
    Ok((best, tn))
}

/// The minimum a system falls into at `x` when released from `u0` (the end of a branch):
/// a modified Newton descent. Where the Hessian is positive definite, Newton steps;
/// where it is not, a step along its most negative curvature (found by shifted inverse
/// iteration), which is how the system leaves the flat ground of a vanished minimum; a
/// line search on the energy either way.
pub(crate) fn descend<S: Equilibria + ?Sized>(
    sys: &S,
    u0: &[f64],
    x: f64,
    max_move_um: f64,
) -> Result<Vec<f64>, String> {
    let n = sys.dim();
    let w = sys.weights();
    let mut u = u0.to_vec();
    let mut mu_memory = 0.0f64;
    for _ in 0..500 {
        let ev = sys.eval(&u, x);
        if !ev.finite() {
            return Err(format!(
                "the energy is not finite while the part snaps at x = {x:+.6} um"
            ));
        }
        let tol = sys.gradient_tol(&u, x, &ev);
        let chol = cholesky(&ev.k, n);
        if norm_inf(&ev.g) <= tol && chol.is_some() {
            return Ok(u);
        }
        let scaled = |d: &[f64]| {
            d.iter()
                .zip(&w)
                .fold(0.0f64, |m, (s, w)| m.max((s * w).abs()))
        };
        let mut step: Vec<f64> = match &chol {
            Some(l) => l.solve(&ev.g).iter().map(|v| -v).collect(),
            None => {
                // The smallest shift that makes K + mu I positive definite.
                let diag = (0..n).fold(0.0f64, |m, i| m.max(ev.k[i * n + i].abs()));
                let mut mu = (mu_memory * 0.25).max(1e-10 * diag.max(1e-300));
                let l = loop {
                    let mut a = ev.k.clone();
                    for i in 0..n {
                        a[i * n + i] += mu;
                    }
                    if let Some(l) = cholesky(&a, n) {
                        break l;
                    }
                    mu *= 4.0;
                    if !mu.is_finite() {
                        return Err("no descent direction while the part snaps".into());
                    }
                };
                mu_memory = mu;
                // Inverse iteration on K + mu I: its smallest eigenvector is K's most
                // negative curvature.
                let mut y: Vec<f64> = (0..n).map(|i| 1.0 + 0.1 * (i as f64).sin()).collect();
                for _ in 0..12 {
                    y = normalize(l.solve(&y)).unwrap_or(y);
                }
                let ky: Vec<f64> = (0..n)
                    .map(|i| (0..n).map(|j| ev.k[i * n + j] * y[j]).sum())
                    .collect();
                if dot(&y, &ky) < 0.0 {
                    let sign = if dot(&ev.g, &y) > 0.0 { -1.0 } else { 1.0 };
                    let len = max_move_um / scaled(&y).max(1e-300);
                    y.iter().map(|v| sign * v * len).collect()
                } else {
                    l.solve(&ev.g).iter().map(|v| -v).collect()
                }
            }
        };
        let mv = scaled(&step);
        if !mv.is_finite() {
            return Err("the descent step is not finite while the part snaps".into());
        }
        if mv > max_move_um {
            step.iter_mut().for_each(|s| *s *= max_move_um / mv);
        }
        let slope = dot(&ev.g, &step);
        let mut alpha = 1.0;
        loop {
            let trial: Vec<f64> = u.iter().zip(&step).map(|(u, s)| u + alpha * s).collect();
            let et = sys.energy_at(&trial, x);
            if et.is_finite() && et < ev.e && et <= ev.e + 1e-4 * alpha * slope.min(0.0) {
                u = trial;
                break;
            }
            alpha *= 0.5;
            if alpha < 1e-10 {
                // No decrease along a descent direction: at rounding of a minimum.
                if chol.is_some() && norm_inf(&ev.g) <= 1e3 * tol {
                    return Ok(u);
                }
                return Err(format!(
                    "the descent stalls while the part snaps at x = {x:+.6} um"
                ));
            }
        }
    }
    Err(format!(
        "no minimum found in 500 descent steps while the part snaps at x = {x:+.6} um"
    ))
}

/// One point of a traced equilibrium curve.
#[derive(Debug, Clone)]
pub(crate) struct TracedPoint {
    /// Where.
    pub pt: Pt,
    /// Whether it is a minimum over u.
    pub stable: bool,
}

/// The equilibrium curve through the stationary point `start`, traced by arclength both
/// ways until it leaves `[lo, hi]`, closes on itself or `max_steps` are taken per
/// direction; in order along the curve. Every change of stability is located (to
/// [`LOCATE_TOL_UM`] of arclength) and appears as a point of both stabilities' stretches:
/// the last point of one stretch, then (the same point) the first of the next.
pub(crate) fn trace_branch<S: Equilibria + ?Sized>(
    sys: &S,
    start: &Pt,
    (lo, hi): (f64, f64),
    max_steps: usize,
) -> Result<Vec<TracedPoint>, String> {
    let w = sys.weights();
    let n = w.len();
    let ev0 = sys.eval(&start.u, start.x);
    let t0 = match tangent_along_x(&ev0, &w, 1.0) {
        Some(t) => t,
        None => {
            // An unstable start: any null vector of [K W^-1, kx], oriented to +x.
            let mut r = vec![0.0; n + 1];
            r[n] = 1.0;
            tangent(&ev0, &w, &r).ok_or("the curve has no tangent at its start")?
        }
    };
    let mut halves = Vec::new();
    for sign in [-1.0, 1.0] {
        let mut t: Vec<f64> = t0.iter().map(|v| v * sign).collect();
        let mut z = start.clone();
        let mut stable = is_minimum(&ev0, n);
        let mut out = Vec::new();
        let mut ds = FIRST_ARC_STEP_UM;
        let mut travelled = 0.0;
        for _ in 0..max_steps {
            if z.x < lo || z.x > hi {
                break;
            }
            let Some((zn, evn, tn)) = arc_step(sys, &w, &z, &t, ds) else {
                ds *= 0.5;
                if ds < MIN_ARC_STEP_UM {
                    break;
                }
                continue;
            };
            let s_n = is_minimum(&evn, n);
            if s_n != stable {
                let at = locate_change(sys, &z, &t, ds, stable)?;
                out.push(TracedPoint {
                    pt: at.clone(),
                    stable,
                });
                out.push(TracedPoint {
                    pt: at,
                    stable: s_n,
                });
                stable = s_n;
            }
            out.push(TracedPoint {
                pt: zn.clone(),
                stable: s_n,
            });
            travelled += ds;
            // An isola: back where it started.
            let back =
                zn.u.iter()
                    .zip(&start.u)
                    .zip(&w)
                    .fold((zn.x - start.x).abs(), |m, ((a, b), w)| {
                        m.max((w * (a - b)).abs())
                    });
            z = zn;
            t = tn;
            if travelled > 10.0 * MAX_ARC_STEP_UM && back < ds {
                break;
            }
            ds = (ds * 1.5).min(MAX_ARC_STEP_UM);
        }
        halves.push(out);
    }
    // The half walked backwards, reversed, is in curve order (a located change reads
    // (far stretch's end, near stretch's start), as it should).
    let back = halves.remove(0);
    let mut all: Vec<TracedPoint> = back.into_iter().rev().collect();
    all.push(TracedPoint {
        pt: start.clone(),
        stable: is_minimum(&ev0, n),
    });
    all.extend(halves.remove(0));
    Ok(all)
}

/// Bisection on the arclength from `z` for the point where stability changes from
/// `stable`: the last point that still has it.
fn locate_change<S: Equilibria + ?Sized>(
    sys: &S,
    z: &Pt,
    t: &[f64],
    ds: f64,
    stable: bool,
) -> Result<Pt, String> {
    Ok(locate(sys, z, t, ds, stable).0)
}

/// Bisection on the arclength from `z` (tangent `t`, stability `stable`), at most `ds`
/// on, to [`LOCATE_TOL_UM`]: the last point that still has that stability, and its
/// evaluation. A corrector that fails counts as past the change (it fails close to a
/// fold).
fn locate<S: Equilibria + ?Sized>(sys: &S, z: &Pt, t: &[f64], ds: f64, stable: bool) -> (Pt, Eval) {
    let w = sys.weights();
    let n = w.len();
    let (mut lo, mut hi) = (0.0, ds);
    let mut best = z.clone();
    let mut best_ev = sys.eval(&z.u, z.x);
    while hi - lo > LOCATE_TOL_UM {
        let mid = 0.5 * (lo + hi);
        match correct(sys, &scaled_step(z, &w, t, mid), t, 0.5 * ds + 1e-6) {
            Some((p, ev)) if is_minimum(&ev, n) == stable => {
                lo = mid;
                best = p;
                best_ev = ev;
            }
            _ => hi = mid,
        }
    }
    (best, best_ev)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A cusp catastrophe: E = u^4/4 - u^2/2 - x u, two minima for |x| < 2/(3 sqrt 3),
    /// folds at x = +/-0.3849: the energy of every [`CuspLike`] test system.
    pub(crate) trait CuspLike {
        /// Its own arclength step budget, if not the default.
        fn step_budget(&self) -> Option<usize> {
            None
        }
    }

    impl<T: CuspLike> Equilibria for T {
        fn dim(&self) -> usize {
            1
        }
        fn eval(&self, u: &[f64], x: f64) -> Eval {
            let u = u[0];
            Eval {
                e: self.energy_at(&[u], x),
                g: vec![u * u * u - u - x],
                k: vec![3.0 * u * u - 1.0],
                kx: vec![-1.0],
            }
        }
        fn energy_at(&self, u: &[f64], x: f64) -> f64 {
            let u = u[0];
            0.25 * u.powi(4) - 0.5 * u * u - x * u
        }
        fn weights(&self) -> Vec<f64> {
            vec![1.0]
        }
        fn gradient_tol(&self, _: &[f64], _: f64, _: &Eval) -> f64 {
            1e-13
        }
        fn arc_step_budget(&self, dx: f64) -> usize {
            self.step_budget()
                .unwrap_or_else(|| arc_step_budget(MAX_ARC_STEPS, dx))
        }
    }

    /// The cusp itself.
    pub(crate) struct Cusp;
    impl CuspLike for Cusp {}

    #[test]
    fn a_fold_is_located_and_the_part_falls_to_the_other_minimum() {
        let fold_x = 2.0 / (3.0 * 3f64.sqrt());
        // The left minimum at x = 0 is u = -1; walking up in x it ends at the fold.
        let start = Pt {
            u: vec![-1.0],
            x: 0.0,
        };
        let end = follow_branch(&Cusp, &start, 1.0).unwrap();
        let BranchEnd::Ends { at, tangent } = end else {
            panic!("the branch should end: {end:?}")
        };
        let tangent_x = tangent[1];
        assert!(
            (at.x - fold_x).abs() < 1e-8,
            "fold at {} not {fold_x}",
            at.x
        );
        assert!((at.u[0] + 1.0 / 3f64.sqrt()).abs() < 1e-4, "{at:?}");
        assert!(tangent_x.abs() < 1e-3, "{tangent_x}");
        let u = descend(&Cusp, &at.u, at.x + 1e-9, 0.5).unwrap();
        // The right minimum at the fold: u^3 - u - x = 0 with u > 0, a double root at -1/sqrt 3.
        assert!((u[0] - 2.0 / 3f64.sqrt()).abs() < 1e-6, "{u:?}");
        // Before the fold the target is reached on the branch.
        let BranchEnd::Reached(p) = follow_branch(&Cusp, &start, 0.3).unwrap() else {
            panic!()
        };
        assert!((p.u[0].powi(3) - p.u[0] - 0.3).abs() < 1e-12 && p.u[0] < 0.0);
    }

    /// The cusp with a step budget of its own.
    struct Budgeted(usize);
    impl CuspLike for Budgeted {
        fn step_budget(&self) -> Option<usize> {
            Some(self.0)
        }
    }

    #[test]
    fn a_continuation_keeps_to_its_step_budget() {
        // The budget grows with the range: the base, plus four steps per largest step.
        assert_eq!(arc_step_budget(1_000, 0.05), 1_001);
        assert_eq!(arc_step_budget(1_000, -250.0), 5_000);
        assert_eq!(arc_step_budget(1_000, f64::NAN), 1_000);
        assert_eq!(Cusp.arc_step_budget(0.05), MAX_ARC_STEPS + 1);
        // From u = -1 at x = 0 to x = 0.3 on the left branch takes a few steps from the
        // first, short one; with fewer allowed the walk is given up, and says so.
        let start = Pt {
            u: vec![-1.0],
            x: 0.0,
        };
        assert!(matches!(
            follow_branch(&Budgeted(50), &start, 0.3),
            Ok(BranchEnd::Reached(_))
        ));
        let e = follow_branch(&Budgeted(3), &start, 0.3).unwrap_err();
        assert!(
            e.contains("did not reach x = +0.300000 um in 3 steps"),
            "{e}"
        );
    }

    #[test]
    fn the_whole_curve_is_traced_with_its_unstable_stretch() {
        let start = Pt {
            u: vec![-1.0],
            x: 0.0,
        };
        let pts = trace_branch(&Cusp, &start, (-1.0, 1.0), 1000).unwrap();
        let unstable: Vec<&TracedPoint> = pts.iter().filter(|p| !p.stable).collect();
        assert!(!unstable.is_empty());
        for p in &pts {
            let u = p.pt.u[0];
            assert!((u * u * u - u - p.pt.x).abs() < 1e-10, "{p:?}");
            let curvature = 3.0 * u * u - 1.0;
            if curvature.abs() > 1e-6 {
                assert_eq!(p.stable, curvature > 0.0, "{p:?}");
            }
        }
        // Both folds appear, each as the end of one stretch and the start of the next.
        let fold_x = 2.0 / (3.0 * 3f64.sqrt());
        let changes: Vec<f64> = pts
            .windows(2)
            .filter(|w| w[0].stable != w[1].stable)
            .map(|w| w[0].pt.x)
            .collect();
        assert_eq!(changes.len(), 2, "{changes:?}");
        assert!(
            changes.iter().any(|x| (x - fold_x).abs() < 1e-7),
            "{changes:?}"
        );
        assert!(
            changes.iter().any(|x| (x + fold_x).abs() < 1e-7),
            "{changes:?}"
        );
    }
}
