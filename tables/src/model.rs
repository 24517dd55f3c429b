//! The pseudo-rigid-body model of the paper (section 3), solved as an energy minimum.
//!
//! Each part of the half model has two free angles. For a shuttle displacement `x`
//! (the paper's r9) the part rests where its potential energy is lowest; the force it
//! needs is the derivative of that energy with respect to `x` at the minimum, which is
//! what the virtual-work system (27) gives. Gradients and Hessians are exact (derived by
//! hand below and checked against finite differences in the tests).
//!
//! Promises: [`Part::relax`] returns a point only when Newton converged to a minimum whose
//! 2x2 Hessian is positive definite; otherwise an error saying why. [`Device`]'s `solve`
//! walks outward from `x = 0` (where the as-fabricated angles are the exact minimum),
//! warm-starting every point from the previous one, in steps no larger than
//! [`MAX_STEP_UM`], so it never jumps to another branch silently.
//!
//! Units: um, uN, pJ, radians. E is carried in uN/um^2 (1 GPa = 1000 uN/um^2).

use crate::design::{Design, ModelKind, PartGeometry};
use crate::device::{halving_walk, DevicePart, HalfPart, TwoPart, TwoPartPoint};
use crate::fold::{Equilibria, Eval};
use crate::path::{BranchModel, PartWalks, SolvedPath, Stop};
/// The solver's vocabulary, first named here ([`crate::solver`]).
pub use crate::solver::{linspace, PartName, SolveError};

/// How far a continuation step's angle change may lie from what the tangents at its two
/// ends predict before the step is halved (and, below 1e-6 um, the branch declared
/// lost), rad. On a smooth branch the mismatch is O(step^3), far below this.
pub const BRANCH_TOL_RAD: f64 = 1e-3;

/// The largest step between two solved points of a continuation, um.
pub const MAX_STEP_UM: f64 = 0.25;

/// The PRBM constants of one part, derived from its geometry (eqs. (1)-(11)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Part {
    /// r1 = gamma L_c, um.
    pub r1: f64,
    /// r2 = gamma L_s, um.
    pub r2: f64,
    /// l_m1 of eq. (4), um.
    pub lm: f64,
    /// l_n1 of eq. (5), um.
    pub ln: f64,
    /// theta_1o, rad.
    pub th1o: f64,
    /// theta_2o, rad.
    pub th2o: f64,
    /// theta_3o of eq. (7), rad.
    pub th3o: f64,
    /// r_3o of eq. (8), um.
    pub r3o: f64,
    /// K1 = K2 of eq. (9), pJ/rad^2.
    pub k1: f64,
    /// K3 = K4 of eq. (10), pJ/rad^2.
    pub k3: f64,
    /// K5 of eq. (11), uN/um.
    pub k5: f64,
}

/// A converged state of one part at a displacement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PartState {
    /// The displacement in the part's own frame, um (the lower part's is -x).
    pub x_um: f64,
    /// theta_1 and theta_2 at the minimum, rad.
    pub theta: [f64; 2],
    /// Energy of the part, pJ.
    pub energy_pj: f64,
    /// dE/dx at the minimum: the force the part needs, uN.
    pub force_un: f64,
    /// d2E/dx2 along the minimum (the Schur complement): the part's stiffness, uN/um.
    pub stiffness_un_per_um: f64,
    /// Smallest eigenvalue of the 2x2 Hessian in the angles, pJ/rad^2.
    pub min_hessian_eig: f64,
    /// The change of the minimum's angles per unit x, -H^-1 h_tx, rad/um: the predictor
    /// of the next continuation step.
    pub dtheta_dx: [f64; 2],
    /// The change of `dtheta_dx` per unit x over the continuation step that reached this
    /// state, rad/um^2 (zero at a state no step reached): the predictor's second-order
    /// term, so that Newton starts close enough to converge in one step.
    pub d2theta_dx2: [f64; 2],
    /// Newton iterations used.
    pub iterations: u32,
}

/// Energy, its gradient and Hessian in (theta1, theta2, x).
#[derive(Debug, Clone, Copy)]
pub struct EnergyDerivs {
    /// Energy, pJ.
    pub e: f64,
    /// Gradient [dE/dth1, dE/dth2, dE/dx].
    pub g: [f64; 3],
    /// Hessian, symmetric.
    pub h: [[f64; 3]; 3],
}

/// [`Part::derivs`] in the angles, and what its derivatives in x are made of.
#[derive(Debug, Clone, Copy)]
struct AngleDerivs {
    /// Energy, pJ.
    e: f64,
    /// dE/dth1, dE/dth2.
    g: [f64; 2],
    /// The Hessian in the angles: h11, h12, h22.
    h: [f64; 3],
    /// d th3 and d r3 over (theta1, theta2, x).
    t3: [f64; 3],
    q3: [f64; 3],
    /// The gradients of p1 - d3 and p2 - d3.
    u: [f64; 3],
    v: [f64; 3],
    /// d py over the angles.
    b: [f64; 2],
    /// k1 (p1 - d3), k3 (p2 - d3).
    w: [f64; 2],
    /// k1, k3, k5.
    k: [f64; 3],
    /// r3 - r3o.
    s: f64,
    inv_r3: f64,
}

impl AngleDerivs {
    /// The part of -d2 th3 that is not on the diagonal's own term, (i, j).
    fn t33(&self, i: usize, j: usize) -> f64 {
        (self.t3[i] * self.q3[j] + self.t3[j] * self.q3[i]) * self.inv_r3
    }

    /// A Hessian entry from u_i u_j (+1 on theta1's diagonal), v_i v_j (+1 on theta2's),
    /// -d2 th3 and r3 d2 r3.
    fn entry(&self, i: usize, j: usize, uu: f64, vv: f64, t33: f64, r_q33: f64) -> f64 {
        let [k1, k3, k5] = self.k;
        let curv = self.w[0] + self.w[1]; // multiplies -d2 th3
        let ks = k5 * self.s * self.inv_r3; // multiplies r3 d2 r3
        k1 * uu + k3 * vv - curv * t33 + k5 * self.q3[i] * self.q3[j] + ks * r_q33
    }

    /// Everything of [`Part::derivs`]: the derivatives in x added.
    fn with_x(&self) -> EnergyDerivs {
        let (u, v, q3) = (&self.u, &self.v, &self.q3);
        let [w1, w2] = self.w;
        let g2 = w1 * u[2] + w2 * v[2] + self.k[2] * self.s * q3[2];
        let side = |i: usize| {
            self.entry(
                i,
                2,
                u[i] * u[2],
                v[i] * v[2],
                -self.t33(i, 2),
                self.b[i] - q3[i] * q3[2],
            )
        };
        let (h02, h12) = (side(0), side(1));
        let h22 = self.entry(
            2,
            2,
            u[2] * u[2],
            v[2] * v[2],
            -self.t33(2, 2),
            1.0 - q3[2] * q3[2],
        );
        let [h00, h01, h11] = self.h;
        EnergyDerivs {
            e: self.e,
            g: [self.g[0], self.g[1], g2],
            h: [[h00, h01, h02], [h01, h11, h12], [h02, h12, h22]],
        }
    }
}

impl Part {
    /// The constants of a part from its drawn geometry and the design's material, model
    /// and process values.
    pub fn new(g: &PartGeometry, design: &Design) -> Part {
        let gamma = design.gamma;
        let e = design.youngs_modulus_gpa * 1000.0; // uN/um^2
        let etch = 2.0 * design.over_etch_um;
        let (wc, ws, wf) = (g.wc_um - etch, g.ws_um - etch, g.wf_um - etch);
        let th1o = g.theta1o_deg.to_radians();
        let th2o = g.theta2o_deg.to_radians();
        let r1 = gamma * g.lc_um;
        let r2 = gamma * g.ls_um;
        let half = (1.0 - gamma) / 2.0;
        let lm = g.lm_um + half * g.lc_um * th1o.cos() - half * g.ls_um * th2o.cos();
        let ln = g.ln_um + half * g.lc_um * th1o.sin() - half * g.ls_um * th2o.sin();
        let x0 = r1 * th1o.cos() + lm - r2 * th2o.cos();
        let y0 = r1 * th1o.sin() + ln - r2 * th2o.sin();
        let th3o = y0.atan2(x0);
        let r3o = x0.hypot(y0);
        let ic = g.hc_um * wc.powi(3) / 12.0;
        let is = g.hs_um * ws.powi(3) / 12.0;
        let k1 = 2.0 * gamma * design.k_theta * e * ic / g.lc_um;
        let k3 = 2.0 * gamma * design.k_theta * e * is / g.ls_um;
        let i_f = g.hf_um * wf.powi(3) / 12.0;
        let a_f = g.hf_um * wf;
        let (a, b) = (g.a_um, g.b_um);
        let compliance = a * a * b / (e * i_f)
            + 2.0 * a.powi(3) / (3.0 * e * i_f)
            + b / (e * a_f)
            + g.lc_um / (e * g.hc_um * wc)
            + g.ls_um / (e * g.hs_um * ws);
        Part {
            r1,
            r2,
            lm,
            ln,
            th1o,
            th2o,
            th3o,
            r3o,
            k1,
            k3,
            k5: 1.0 / compliance,
        }
    }

    /// The angles of the as-fabricated position, the exact minimum at x = 0.
    pub fn rest_angles(&self) -> [f64; 2] {
        [self.th1o, self.th2o]
    }

    /// Energy and its exact first and second derivatives in (theta1, theta2, x).
    ///
    /// With r3 e^{i th3} = (px, py) the loop vector of (14)-(15), a = d px and b = d py
    /// over (theta1, theta2, x) (their second derivatives are diagonal in the angles and
    /// zero in x): d th3 = (px b - py a) / rho, d r3 = (px a + py b) / r3, and, symmetric,
    /// d2 th3 = delta (px d2py - py d2px) / rho - (dth3 (x) dr3 + dr3 (x) dth3) / r3,
    /// d2 r3 = (a (x) a + b (x) b + delta (px d2px + py d2py) - dr3 (x) dr3) / r3.
    pub fn derivs(&self, th: [f64; 2], x: f64) -> EnergyDerivs {
        self.angle_derivs(th, x).with_x()
    }

    /// [`Part::derivs`] over the angles only (energy, gradient and Hessian in theta1,
    /// theta2), with what the derivatives in x need: a Newton step needs no more.
    ///
    /// Written out entry by entry: the terms of the general formula that are products
    /// with an exact 0 (the x-derivatives of px and py are 0 and 1, their second
    /// derivatives diagonal in the angles) are left out, the others summed in the same
    /// order, so the values are the general formula's, bit for bit (a test checks it
    /// against that formula).
    #[inline(always)]
    fn angle_derivs(&self, th: [f64; 2], x: f64) -> AngleDerivs {
        let (s1, c1) = th[0].sin_cos();
        let (s2, c2) = th[1].sin_cos();
        // The vector r3 of the loop (14)-(15): r3 e^{i th3} = r1 e^{i th1} + (lm, ln + x) - r2 e^{i th2}.
        let px = self.r1 * c1 + self.lm - self.r2 * c2;
        let py = self.r1 * s1 + self.ln + x - self.r2 * s2;
        // d px, d py over the angles (over x: 0 and 1).
        let a = [-self.r1 * s1, self.r2 * s2];
        let b = [self.r1 * c1, -self.r2 * c2];
        // Second derivatives of px, py: diagonal in the angles, zero in x.
        let ddx = [-self.r1 * c1, self.r2 * c2];
        let ddy = [-self.r1 * s1, self.r2 * s2];
        let rho = px * px + py * py;
        let r3 = rho.sqrt();
        let th3 = py.atan2(px);
        let (inv_rho, inv_r3) = (1.0 / rho, 1.0 / r3);
        let t3 = [
            (px * b[0] - py * a[0]) * inv_rho,
            (px * b[1] - py * a[1]) * inv_rho,
            px * inv_rho,
        ];
        let q3 = [
            (px * a[0] + py * b[0]) * inv_r3,
            (px * a[1] + py * b[1]) * inv_r3,
            py * inv_r3,
        ];

        let p1 = th[0] - self.th1o;
        let p2 = th[1] - self.th2o;
        let d3 = th3 - self.th3o;
        let s = r3 - self.r3o;
        let (k1, k3, k5) = (self.k1, self.k3, self.k5);
        let e = 0.5 * k1 * (p1 * p1 + (p1 - d3) * (p1 - d3))
            + 0.5 * k3 * (p2 * p2 + (p2 - d3) * (p2 - d3))
            + 0.5 * k5 * s * s;
        // E = k1/2 (p1^2 + (p1 - d3)^2) + k3/2 (p2^2 + (p2 - d3)^2) + k5/2 s^2, with
        // u = e1 - d th3 and v = e2 - d th3 the gradients of p1 - d3 and p2 - d3.
        let u = [1.0 - t3[0], 0.0 - t3[1], 0.0 - t3[2]];
        let v = [0.0 - t3[0], 1.0 - t3[1], 0.0 - t3[2]];
        let (w1, w2) = (k1 * (p1 - d3), k3 * (p2 - d3));
        let g = [
            k1 * p1 + w1 * u[0] + w2 * v[0] + k5 * s * q3[0],
            w1 * u[1] + k3 * p2 + w2 * v[1] + k5 * s * q3[1],
        ];
        let m = AngleDerivs {
            e,
            g,
            h: [0.0; 3],
            t3,
            q3,
            u,
            v,
            b,
            w: [w1, w2],
            k: [k1, k3, k5],
            s,
            inv_r3,
        };
        // -d2 th3 and r3 d2 r3 on the diagonal.
        let diag_t = |i: usize| (px * ddy[i] - py * ddx[i]) * inv_rho - m.t33(i, i);
        let diag_r =
            |i: usize| a[i] * a[i] + b[i] * b[i] + (px * ddx[i] + py * ddy[i]) - q3[i] * q3[i];
        let h00 = m.entry(0, 0, 1.0 + u[0] * u[0], v[0] * v[0], diag_t(0), diag_r(0));
        let h11 = m.entry(1, 1, u[1] * u[1], 1.0 + v[1] * v[1], diag_t(1), diag_r(1));
        let h01 = m.entry(
            0,
            1,
            u[0] * u[1],
            v[0] * v[1],
            -m.t33(0, 1),
            a[0] * a[1] + b[0] * b[1] - q3[0] * q3[1],
        );
        AngleDerivs {
            h: [h00, h01, h11],
            ..m
        }
    }

    /// Relaxes the angles at displacement `x`, starting from `guess`: damped Newton on the
    /// energy with the exact Hessian. Returns the converged minimum, or why it has none.
    pub fn relax(&self, guess: [f64; 2], x: f64) -> Result<PartState, String> {
        self.newton(guess, x).map_err(|why| why.to_string())
    }

    /// [`Part::relax`], the reason for no minimum kept as numbers: a fast path that halves
    /// its step where Newton fails words only the reason it stops on.
    #[inline(always)]
    fn newton(&self, guess: [f64; 2], x: f64) -> Result<PartState, NoMinimum> {
        if !x.is_finite() {
            return Err(NoMinimum::NotFinite(x));
        }
        let mut th = guess;
        let scale = self.k1.max(self.k3);
        // Gradient tolerance: a torque of 1e-11 of the stiffest spring is far below the
        // f64 noise of the force it produces.
        let tol = 1e-11 * scale;
        for it in 0..MAX_ITER {
            // The derivatives in x only at the minimum (the state carries them).
            let d = self.angle_derivs(th, x);
            let (g0, g1) = (d.g[0], d.g[1]);
            if !(d.e.is_finite() && g0.is_finite() && g1.is_finite()) {
                return Err(NoMinimum::EnergyNotFinite(th));
            }
            let [a, b, c] = d.h;
            let (lmin, _) = eig2(a, b, c);
            if g0.abs().max(g1.abs()) <= tol {
                if lmin <= 0.0 {
                    return Err(NoMinimum::NotAMinimum(lmin));
                }
                return Ok(self.state(th, x, &d.with_x(), it));
            }
            // Levenberg shift where the Hessian is not positive definite.
            let shift = if lmin > 1e-9 * scale {
                0.0
            } else {
                1e-6 * scale - lmin
            };
            let (a, c) = (a + shift, c + shift);
            let det = a * c - b * b;
            let mut step = [-(c * g0 - b * g1) / det, -(a * g1 - b * g0) / det];
            // Keep steps physically small: no PRBM angle moves by more than 0.2 rad at once.
            let norm = step[0].abs().max(step[1].abs());
            if norm > 0.2 {
                step = [step[0] * 0.2 / norm, step[1] * 0.2 / norm];
            }
            // Near the solution (a small step on a positive definite Hessian) take the
            // full Newton step: energy differences are then below rounding. Farther away,
            // backtrack on the energy.
            if shift == 0.0 && step[0].abs().max(step[1].abs()) < 1e-3 {
                th = [th[0] + step[0], th[1] + step[1]];
                continue;
            }
            let mut alpha = 1.0;
            let slope = g0 * step[0] + g1 * step[1];
            loop {
                let trial = [th[0] + alpha * step[0], th[1] + alpha * step[1]];
                let et = self.energy(trial, x);
                if et.is_finite() && (et <= d.e + 1e-4 * alpha * slope || alpha < 1e-3) {
                    th = trial;
                    break;
                }
                if alpha < 1e-3 {
                    th = trial;
                    break;
                }
                alpha *= 0.5;
            }
        }
        let d = self.derivs(th, x);
        Err(NoMinimum::NoConvergence([d.g[0], d.g[1]]))
    }

    /// Energy alone, pJ.
    pub fn energy(&self, th: [f64; 2], x: f64) -> f64 {
        let (s1, c1) = th[0].sin_cos();
        let (s2, c2) = th[1].sin_cos();
        let px = self.r1 * c1 + self.lm - self.r2 * c2;
        let py = self.r1 * s1 + self.ln + x - self.r2 * s2;
        let r3 = px.hypot(py);
        let d3 = py.atan2(px) - self.th3o;
        let p1 = th[0] - self.th1o;
        let p2 = th[1] - self.th2o;
        let s = r3 - self.r3o;
        0.5 * self.k1 * (p1 * p1 + (p1 - d3) * (p1 - d3))
            + 0.5 * self.k3 * (p2 * p2 + (p2 - d3) * (p2 - d3))
            + 0.5 * self.k5 * s * s
    }

    fn state(&self, th: [f64; 2], x: f64, d: &EnergyDerivs, iterations: u32) -> PartState {
        let h = &d.h;
        let det = h[0][0] * h[1][1] - h[0][1] * h[0][1];
        // Schur complement: stiffness along the minimum, d2E/dx2 - h_xt H^-1 h_tx.
        let (u, v) = (h[0][2], h[1][2]);
        let quad = (h[1][1] * u * u - 2.0 * h[0][1] * u * v + h[0][0] * v * v) / det;
        let (lmin, _) = eig2(h[0][0], h[0][1], h[1][1]);
        PartState {
            x_um: x,
            theta: th,
            energy_pj: d.e,
            force_un: d.g[2],
            stiffness_un_per_um: h[2][2] - quad,
            min_hessian_eig: lmin,
            dtheta_dx: [
                -(h[1][1] * u - h[0][1] * v) / det,
                -(h[0][0] * v - h[0][1] * u) / det,
            ],
            d2theta_dx2: [0.0; 2],
            iterations,
        }
    }

    /// The first-order change of the minimum's angles per unit x: -H^-1 h_tx.
    pub fn tangent(&self, th: [f64; 2], x: f64) -> [f64; 2] {
        let h = self.derivs(th, x).h;
        let det = h[0][0] * h[1][1] - h[0][1] * h[0][1];
        let (u, v) = (h[0][2], h[1][2]);
        [
            -(h[1][1] * u - h[0][1] * v) / det,
            -(h[0][0] * v - h[0][1] * u) / det,
        ]
    }
}

/// Newton iterations of [`Part::relax`] at most.
const MAX_ITER: u32 = 60;

/// Why [`Part::relax`] found no minimum.
#[derive(Debug, Clone, Copy, thiserror::Error)]
enum NoMinimum {
    /// The displacement is not finite.
    #[error("displacement {0} is not finite")]
    NotFinite(f64),
    /// The energy is not finite at these angles, rad.
    #[error("energy not finite at theta = ({:.6}, {:.6}) rad", .0[0], .0[1])]
    EnergyNotFinite([f64; 2]),
    /// Newton converged to a stationary point whose Hessian has this eigenvalue <= 0.
    #[error("stationary point is not a minimum (Hessian eigenvalue {0:.3e})")]
    NotAMinimum(f64),
    /// No convergence in [`MAX_ITER`] iterations; the last gradient, pJ/rad.
    #[error(
        "Newton did not converge in {MAX_ITER} iterations (gradient {:.3e}, {:.3e} pJ/rad)",
        .0[0], .0[1]
    )]
    NoConvergence([f64; 2]),
}

/// Why a step of the fast path was refused.
#[derive(Debug, thiserror::Error)]
enum StepRefused {
    /// Newton found no minimum there.
    #[error(transparent)]
    Newton(NoMinimum),
    /// A minimum on another branch: the angles jump by this much at x.
    #[error(
        "the angles jump by ({:.4}, {:.4}) rad at x = {target:+.6} um",
        .0[0], .0[1], target = .1
    )]
    Jump([f64; 2], f64),
}

/// Eigenvalues (smaller, larger) of the symmetric 2x2 matrix [[a, b], [b, c]].
fn eig2(a: f64, b: f64, c: f64) -> (f64, f64) {
    let m = 0.5 * (a + c);
    let r = (0.25 * (a - c) * (a - c) + b * b).sqrt();
    (m - r, m + r)
}

/// The whole device: two halves, each of an upper and a lower part (its methods are
/// [`TwoPart`]'s: `solve`, `loading_path`, `return_path`, `branches`, `solve_from`, `at`,
/// `curve`).
///
/// The lower part is evaluated in its mirrored frame: `E_B(x) = E_A'(-x)` and
/// `F_B(x) = -F_A'(-x)`, where A' is a part with the lower geometry.
pub type Device = TwoPart<Part>;

/// The whole device at one displacement: force, stiffness and energy, and each part's
/// [`PartState`] (the lower one in its mirrored frame).
pub type DevicePoint = TwoPartPoint<PartState>;

impl DevicePoint {
    /// Smallest Hessian eigenvalue over both parts.
    pub fn min_hessian_eig(&self) -> f64 {
        self.upper.min_hessian_eig.min(self.lower.min_hessian_eig)
    }
}

impl Device {
    /// The model of a validated design.
    pub fn new(design: &Design) -> Device {
        Device {
            design: design.clone(),
            upper: Part::new(&design.upper, design),
            lower: Part::new(&design.lower, design),
        }
    }
}

/// The lower part's loading walks over one grid, solved once for every device that has
/// that lower part and a grid whose points on each side of 0 are the first of these
/// ([`Device::lower_loading`], [`Device::loading_path_sharing`]): a map whose axes move
/// only the upper part solves it once per row.
#[derive(Debug, Clone)]
pub struct SharedLower {
    part: Part,
    walks: PartWalks<PartState>,
}

impl Part {
    /// The constants' bit patterns: two parts with the same bits solve alike, bit for bit.
    pub fn bits(&self) -> [u64; 11] {
        [
            self.r1, self.r2, self.lm, self.ln, self.th1o, self.th2o, self.th3o, self.r3o, self.k1,
            self.k3, self.k5,
        ]
        .map(f64::to_bits)
    }
}

impl Device {
    /// The lower part's loading walks at `-xs`, for [`Device::loading_path_sharing`] on
    /// any device with this lower part.
    pub fn lower_loading(&self, xs: &[f64]) -> SharedLower {
        SharedLower {
            part: self.lower,
            walks: self.halves().lower_loading(xs),
        }
    }

    /// [`TwoPart::loading_path`], the lower part's walk taken from `shared` when it was
    /// solved for this lower part (bit for bit) on a grid whose first points on each side
    /// of 0 are this one's, and the two parts differ (a mirrored pair is solved as one);
    /// otherwise solved here. The result is the same.
    pub fn loading_path_sharing(
        &self,
        xs: &[f64],
        shared: &SharedLower,
    ) -> Result<SolvedPath<DevicePoint>, SolveError> {
        let (up, lo) = (self.upper.bits(), self.lower.bits());
        if up != lo && shared.part.bits() == lo {
            if let Some(path) = self.halves().loading_sharing(xs, &shared.walks) {
                return path;
            }
        }
        self.loading_path(xs)
    }
}

impl DevicePart for Part {
    type State = PartState;
}

impl HalfPart for Part {
    type Branch = Part;
    const KIND: ModelKind = ModelKind::Prbm;
    fn branch(&self) -> &Part {
        self
    }
}

/// How far the angle change of a step lies from what the tangents at its two ends
/// predict, rad.
fn branch_mismatch(cur: &PartState, s: &PartState, dx: f64) -> f64 {
    let m = |i: usize| {
        (s.theta[i] - cur.theta[i] - 0.5 * (cur.dtheta_dx[i] + s.dtheta_dx[i]) * dx).abs()
    };
    m(0).max(m(1))
}

/// The smallest step of the fast path, um: below it the arclength continuation takes
/// over (near a fold the branch turns and Newton at fixed x cannot follow it).
const FAST_MIN_STEP_UM: f64 = 1e-3;

/// Advances a converged state `cur` (where the continuation is and, by its tangent and
/// the tangent's change, where it heads) to `x`, in sub-steps of at most [`MAX_STEP_UM`]
/// with a second-order predictor, halving a step where Newton fails or the angles jump;
/// stops (`cur` at the last converged point) when the step gets below
/// [`FAST_MIN_STEP_UM`].
fn march(part: &Part, cur: &mut PartState, x: f64) -> Result<PartState, String> {
    if cur.x_um == x {
        let s = part.relax(cur.theta, x)?;
        *cur = s;
        return Ok(s);
    }
    halving_walk(cur.x_um, x, MAX_STEP_UM, FAST_MIN_STEP_UM, |target| {
        let dx = target - cur.x_um;
        // Second order: the tangent, and its change over the step that reached `cur`.
        let guess: [f64; 2] = std::array::from_fn(|i| {
            cur.theta[i] + (cur.dtheta_dx[i] + 0.5 * cur.d2theta_dx2[i] * dx) * dx
        });
        match part.newton(guess, target) {
            // The step must be consistent with the tangents at both of its ends (the
            // trapezoid rule): on one smooth branch the mismatch is O(step^3) and
            // vanishes as the step is halved; a minimum on another branch (a part
            // snapping) keeps it however small the step, and is refused.
            Ok(mut s) if branch_mismatch(cur, &s, dx) < BRANCH_TOL_RAD => {
                s.d2theta_dx2 = std::array::from_fn(|i| (s.dtheta_dx[i] - cur.dtheta_dx[i]) / dx);
                *cur = s;
                Ok(s)
            }
            Ok(s) => Err(StepRefused::Jump(
                [s.theta[0] - cur.theta[0], s.theta[1] - cur.theta[1]],
                target,
            )),
            Err(r) => Err(StepRefused::Newton(r)),
        }
    })
    .map_err(|(_, why)| why.to_string())
}

impl Equilibria for Part {
    fn dim(&self) -> usize {
        2
    }
    fn eval(&self, u: &[f64], x: f64) -> Eval {
        let d = self.derivs([u[0], u[1]], x);
        let h = d.h;
        Eval {
            e: d.e,
            g: vec![d.g[0], d.g[1]],
            k: vec![h[0][0], h[0][1], h[1][0], h[1][1]],
            kx: vec![h[0][2], h[1][2]],
        }
    }
    fn energy_at(&self, u: &[f64], x: f64) -> f64 {
        self.energy([u[0], u[1]], x)
    }
    fn weights(&self) -> Vec<f64> {
        // An angle's lever arm: the pivot-to-pivot length of its segment.
        vec![self.r1, self.r2]
    }
    fn gradient_tol(&self, _: &[f64], _: f64, _: &Eval) -> f64 {
        1e-11 * self.k1.max(self.k3)
    }
}

impl BranchModel for Part {
    type State = PartState;
    fn rest_state(&self) -> Result<PartState, String> {
        self.relax(self.rest_angles(), 0.0)
    }
    fn x_of(s: &PartState) -> f64 {
        s.x_um
    }
    fn unknowns(s: &PartState) -> Vec<f64> {
        s.theta.to_vec()
    }
    fn march_fast(&self, from: &PartState, x: f64) -> Result<PartState, Stop<PartState>> {
        let mut cur = *from;
        march(self, &mut cur, x).map_err(|reason| Stop { last: cur, reason })
    }
    fn state_at(&self, u: &[f64], x: f64) -> Result<PartState, String> {
        let th = [u[0], u[1]];
        let d = self.derivs(th, x);
        let det = d.h[0][0] * d.h[1][1] - d.h[0][1] * d.h[0][1];
        if !(det.is_finite() && det != 0.0 && d.e.is_finite()) {
            return Err(format!(
                "the Hessian is singular at theta = ({:.6}, {:.6}) rad, x = {x:+.6} um",
                th[0], th[1]
            ));
        }
        Ok(self.state(th, x, &d, 0))
    }
    fn force_un(s: &PartState) -> f64 {
        s.force_un
    }
    fn stiffness_un_per_um(s: &PartState) -> f64 {
        s.stiffness_un_per_um
    }
    fn energy_pj(s: &PartState) -> f64 {
        s.energy_pj
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> Device {
        Device::new(&Design::paper_2009())
    }

    /// The derivatives as the general formula gives them (every entry of the loop, zero
    /// terms included): what `Part::derivs` wrote out by hand must equal, bit for bit.
    fn derivs_reference(p: &Part, th: [f64; 2], x: f64) -> EnergyDerivs {
        let (s1, c1) = th[0].sin_cos();
        let (s2, c2) = th[1].sin_cos();
        // The vector r3 of the loop (14)-(15): r3 e^{i th3} = r1 e^{i th1} + (lm, ln + x) - r2 e^{i th2}.
        let px = p.r1 * c1 + p.lm - p.r2 * c2;
        let py = p.r1 * s1 + p.ln + x - p.r2 * s2;
        let a = [-p.r1 * s1, p.r2 * s2, 0.0];
        let b = [p.r1 * c1, -p.r2 * c2, 1.0];
        // Second derivatives of px, py: diagonal in the angles, zero in x.
        let ddx = [-p.r1 * c1, p.r2 * c2, 0.0];
        let ddy = [-p.r1 * s1, p.r2 * s2, 0.0];
        let rho = px * px + py * py;
        let r3 = rho.sqrt();
        let th3 = py.atan2(px);
        let (inv_rho, inv_r3) = (1.0 / rho, 1.0 / r3);
        let t3: [f64; 3] = std::array::from_fn(|i| (px * b[i] - py * a[i]) * inv_rho);
        let q3: [f64; 3] = std::array::from_fn(|i| (px * a[i] + py * b[i]) * inv_r3);

        let p1 = th[0] - p.th1o;
        let p2 = th[1] - p.th2o;
        let d3 = th3 - p.th3o;
        let s = r3 - p.r3o;
        let (k1, k3, k5) = (p.k1, p.k3, p.k5);
        let e = 0.5 * k1 * (p1 * p1 + (p1 - d3) * (p1 - d3))
            + 0.5 * k3 * (p2 * p2 + (p2 - d3) * (p2 - d3))
            + 0.5 * k5 * s * s;
        // E = k1/2 (p1^2 + (p1 - d3)^2) + k3/2 (p2^2 + (p2 - d3)^2) + k5/2 s^2, with
        // u = e1 - d th3 and v = e2 - d th3 the gradients of p1 - d3 and p2 - d3.
        let e1 = [1.0, 0.0, 0.0];
        let e2 = [0.0, 1.0, 0.0];
        let u: [f64; 3] = std::array::from_fn(|i| e1[i] - t3[i]);
        let v: [f64; 3] = std::array::from_fn(|i| e2[i] - t3[i]);
        let (w1, w2) = (k1 * (p1 - d3), k3 * (p2 - d3));
        let g: [f64; 3] = std::array::from_fn(|i| {
            k1 * p1 * e1[i] + w1 * u[i] + k3 * p2 * e2[i] + w2 * v[i] + k5 * s * q3[i]
        });
        let curv = w1 + w2; // multiplies -d2 th3
        let ks = k5 * s * inv_r3; // multiplies r3 d2 r3
        let mut h = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in i..3 {
                let diag = if i == j { 1.0 } else { 0.0 };
                let t33 = diag * (px * ddy[i] - py * ddx[i]) * inv_rho
                    - (t3[i] * q3[j] + t3[j] * q3[i]) * inv_r3;
                let r_q33 =
                    a[i] * a[j] + b[i] * b[j] + diag * (px * ddx[i] + py * ddy[i]) - q3[i] * q3[j];
                let hij = k1 * (e1[i] * e1[j] + u[i] * u[j]) + k3 * (e2[i] * e2[j] + v[i] * v[j])
                    - curv * t33
                    + k5 * q3[i] * q3[j]
                    + ks * r_q33;
                h[i][j] = hij;
                h[j][i] = hij;
            }
        }
        EnergyDerivs { e, g, h }
    }

    #[test]
    fn derivs_are_the_general_formula_bit_for_bit() {
        let mut designs = vec![Design::paper_2009()];
        for (t1, a) in [(2.0, 2.0), (6.0, 20.0), (3.2, 9.5), (0.5, 5.0)] {
            let mut d = Design::paper_2009();
            d.upper.theta1o_deg = t1;
            d.upper.a_um = a;
            designs.push(d);
        }
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let bits = |d: &EnergyDerivs| {
            let mut v = vec![d.e.to_bits()];
            v.extend(d.g.iter().map(|g| g.to_bits()));
            v.extend(d.h.iter().flatten().map(|h| h.to_bits()));
            v
        };
        for design in &designs {
            let p = Part::new(&design.upper, design);
            let rest = p.rest_angles();
            assert_eq!(
                bits(&p.derivs(rest, 0.0)),
                bits(&derivs_reference(&p, rest, 0.0))
            );
            for _ in 0..20_000 {
                let th = [rest[0] + 0.3 * next(), rest[1] + 0.6 * next()];
                let x = 100.0 * next();
                assert_eq!(
                    bits(&p.derivs(th, x)),
                    bits(&derivs_reference(&p, th, x)),
                    "at {th:?}, {x}"
                );
            }
        }
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let d = paper();
        let p = d.upper;
        let th = [p.th1o - 0.03, p.th2o + 0.05];
        let x = 7.3;
        let v = [th[0], th[1], x];
        let f = |v: [f64; 3]| p.derivs([v[0], v[1]], v[2]);
        let base = f(v);
        assert!((base.e - p.energy(th, x)).abs() < 1e-9 * base.e.abs().max(1.0));
        for i in 0..3 {
            let hstep = 1e-6;
            let mut vp = v;
            let mut vm = v;
            vp[i] += hstep;
            vm[i] -= hstep;
            let (ep, em) = (f(vp), f(vm));
            let g_fd = (ep.e - em.e) / (2.0 * hstep);
            assert!(
                (g_fd - base.g[i]).abs() <= 1e-5 * base.g[i].abs().max(1.0),
                "gradient {i}: fd {g_fd} vs exact {}",
                base.g[i]
            );
            for j in 0..3 {
                let h_fd = (ep.g[j] - em.g[j]) / (2.0 * hstep);
                assert!(
                    (h_fd - base.h[i][j]).abs() <= 1e-5 * base.h[i][j].abs().max(1.0),
                    "hessian {i}{j}: fd {h_fd} vs exact {}",
                    base.h[i][j]
                );
            }
        }
    }

    #[test]
    fn rest_state_is_a_minimum_with_zero_force() {
        let p = paper().at(0.0).unwrap();
        assert!(p.force_un.abs() < 1e-9);
        assert!(p.energy_pj.abs() < 1e-12);
        assert!(p.min_hessian_eig() > 0.0);
        assert!(p.stiffness_un_per_um > 0.0);
    }

    #[test]
    fn symmetric_device_has_odd_force() {
        let d = paper();
        let pts = d.solve(&[-12.0, 12.0, -25.0, 25.0]).unwrap();
        assert!((pts[0].force_un + pts[1].force_un).abs() < 1e-7);
        assert!((pts[2].force_un + pts[3].force_un).abs() < 1e-7);
        assert!((pts[0].energy_pj - pts[1].energy_pj).abs() < 1e-7);
    }

    #[test]
    fn a_shared_lower_walk_gives_the_same_path() {
        let mut design = Design::paper_2009();
        design.lower = design.upper;
        design.upper.theta1o_deg = 3.2; // the upper part snaps on its way in and out
        let d = Device::new(&design);
        let xs = crate::analysis::search_grid(-44.0, 44.0, 0.25);
        let shared = d.lower_loading(&xs);
        assert_eq!(d.loading_path_sharing(&xs, &shared), d.loading_path(&xs));
        // Another lower part or grid: solved as without.
        let other = Device::new(&Design::paper_2009());
        assert_eq!(
            other.loading_path_sharing(&xs, &shared),
            other.loading_path(&xs)
        );
        let fewer = &xs[1..];
        assert_eq!(
            d.loading_path_sharing(fewer, &shared),
            d.loading_path(fewer)
        );
    }

    #[test]
    fn a_wider_shared_lower_walk_gives_the_same_path_on_its_first_points() {
        // The lower part snaps (theta1o 6 deg) in one device, the upper in the other.
        for snapping_lower in [true, false] {
            let mut design = Design::paper_2009();
            let mut snapping = design.upper;
            snapping.theta1o_deg = 6.0;
            if snapping_lower {
                design.lower = snapping;
            } else {
                design.lower = design.upper;
                design.upper = snapping;
            }
            let d = Device::new(&design);
            let wide = crate::analysis::search_grid(-50.0, 60.0, 0.25);
            let shared = d.lower_loading(&wide);
            // Whole steps of a power of two: the first points of `wide` on each side.
            for (lo, hi) in [(-44.0, 44.0), (-50.0, 10.0), (-3.0, 60.0), (-50.0, 60.0)] {
                let xs = crate::analysis::search_grid(lo, hi, 0.25);
                let taken = d.halves().loading_sharing(&xs, &shared.walks);
                assert!(
                    taken.is_some(),
                    "({lo}, {hi}): not taken from the wide walk"
                );
                assert_eq!(
                    d.loading_path_sharing(&xs, &shared),
                    d.loading_path(&xs),
                    "({lo}, {hi}), lower part snapping: {snapping_lower}"
                );
            }
            if snapping_lower {
                // The lower part snaps at x = +13.8 um: within the first points of one
                // range, beyond those of another.
                let snaps = |lo: f64, hi: f64| {
                    let xs = crate::analysis::search_grid(lo, hi, 0.25);
                    d.loading_path_sharing(&xs, &shared).unwrap().snaps.len()
                };
                assert_eq!(snaps(-44.0, 44.0), 1);
                assert_eq!(snaps(-50.0, 10.0), 0);
            }
            // Not the first points on a side (another step): solved as without.
            let xs = crate::analysis::search_grid(-44.1, 44.0, 0.25);
            assert!(d.halves().loading_sharing(&xs, &shared.walks).is_none());
            assert_eq!(d.loading_path_sharing(&xs, &shared), d.loading_path(&xs));
        }
    }

    #[test]
    fn non_finite_displacement_is_an_error() {
        let e = paper().solve(&[1.0, f64::NAN]).unwrap_err();
        assert!(e.to_string().contains("NaN"), "{e}");
    }
}
