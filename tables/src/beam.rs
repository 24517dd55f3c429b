//! A planar finite-element model of each part of the half model, from geometrically
//! nonlinear (co-rotational) Euler-Bernoulli beam elements: the independent check of the
//! paper's pseudo-rigid-body model.
//!
//! One part is a chain of beams, walked from the substrate to the shuttle (figure 4 and
//! docs/model.md, in the part's own frame, the short segment's anchor at the origin):
//!
//! 1. the short segment L_s at theta2o, clamped to the substrate at its anchor;
//! 2. the frame of eq. (11) as its own elastic members: an arm of length a along the
//!    left-hand normal of the line from the short segment's frame end to the long one's
//!    (its upper side for the upper part; the lower part is solved in its mirrored
//!    frame, so that side is below it on the device), the member b along that line at
//!    distance a from it (its length follows from the geometry), and the second arm
//!    back to the line;
//! 3. the long segment L_c back to the shuttle, where it is clamped at theta1o; the
//!    shuttle end is guided: no rotation, no horizontal motion, vertical displacement x.
//!
//! The long segment's shuttle end is at (L_m, L_n) from the short segment's anchor, the
//! convention of eqs. (4)-(5) (the PRBM's pivots lie (1 - gamma)/2 of each segment in
//! from those ends). In-plane widths lose twice the over-etch, as in the PRBM.
//!
//! Each element is an Euler-Bernoulli element (cubic bending, linear elasticity) in a
//! frame that follows its chord: Crisfield's co-rotational formulation with the
//! shallow-arch local strain, whose chord strain includes the shortening of the cubic, so
//! that the segments' large axial forces stiffen bending inside every element and a
//! handful of elements per member is mesh-converged. Internal forces are the exact
//! gradient of the strain energy and the tangent is its exact Hessian, so Newton
//! converges quadratically and the force at the shuttle is dE/dx at every equilibrium.
//!
//! Promises, the same as [`crate::model`]'s: [`BeamChain::relax`] returns a state only
//! when Newton converged and the tangent stiffness of the free degrees of freedom is
//! positive definite (a minimum of the energy); [`BeamDevice`]'s `solve` walks outward from
//! `x = 0` in steps of at most [`MAX_STEP_UM`], halving a step where Newton fails or the
//! solution leaves the predicted path, and otherwise reports where it stopped.
//!
//! Units: um, uN, pJ, radians; E in uN/um^2 (1 GPa = 1000 uN/um^2).

// The 3x3 and 6x6 matrix code reads best with indices.
#![allow(clippy::needless_range_loop)]

use crate::design::{Design, ModelKind, PartGeometry};
use crate::device::{DevicePart, HalfPart, TwoPart, TwoPartPoint};
use crate::fold::{arc_step_budget, Equilibria, Eval, Lu};
use crate::path::{BranchModel, Stop};

/// The largest step between two solved points of a continuation, um.
pub const MAX_STEP_UM: f64 = 0.25;

/// Relative disagreement between a design's `b_um` and the frame member length that the
/// geometry implies, beyond which [`member_length_warnings`] warns.
pub const MEMBER_LENGTH_TOLERANCE: f64 = 0.01;

/// How many elements each member of a part is divided into.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BeamMesh {
    /// Elements along the long segment L_c.
    pub long_segment: usize,
    /// Elements along the short segment L_s.
    pub short_segment: usize,
    /// Elements along each frame arm a.
    pub arm: usize,
    /// Elements along the frame member b.
    pub member: usize,
}

impl BeamMesh {
    /// The mesh used by the tools: mesh-converged for the paper's device (doubling every
    /// count moves equilibria by less than 0.01 um and forces by less than 0.1 %).
    pub const DEFAULT: BeamMesh = BeamMesh {
        long_segment: 16,
        short_segment: 4,
        arm: 1,
        member: 4,
    };

    /// Every count multiplied by `k`.
    pub fn refined(&self, k: usize) -> BeamMesh {
        BeamMesh {
            long_segment: self.long_segment * k,
            short_segment: self.short_segment * k,
            arm: self.arm * k,
            member: self.member * k,
        }
    }
}

impl Default for BeamMesh {
    fn default() -> Self {
        BeamMesh::DEFAULT
    }
}

/// The axial and bending stiffness of a beam's cross-section.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Section {
    /// E A, uN.
    pub ea_un: f64,
    /// E I, uN um^2.
    pub ei_un_um2: f64,
}

impl Section {
    /// A rectangle of in-plane width `w_um` and thickness `h_um`, modulus `e` in uN/um^2.
    pub fn rectangle(e: f64, w_um: f64, h_um: f64) -> Section {
        Section {
            ea_un: e * w_um * h_um,
            ei_un_um2: e * h_um * w_um.powi(3) / 12.0,
        }
    }
}

/// How the last node of a chain is held. Its vertical displacement is always the
/// prescribed one (the control); the first node is always clamped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TipSupport {
    /// No rotation, no horizontal motion: the DTTM's shuttle.
    Guided,
    /// Free to rotate and to move horizontally: a vertical end load that stays vertical
    /// (the reaction is that load), as in the elastica of a tip-loaded cantilever.
    VerticalLoad,
}

impl TipSupport {
    /// Which of (u, v, rotation) of the tip are free unknowns.
    fn free(self) -> [bool; 3] {
        match self {
            TipSupport::Guided => [false, false, false],
            TipSupport::VerticalLoad => [true, false, true],
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Element {
    l0: f64,
    c0: f64,
    s0: f64,
    ea: f64,
    ei: f64,
}

/// A chain of co-rotational beam elements from a clamped first node to a tip whose
/// vertical displacement is prescribed.
#[derive(Debug, Clone, PartialEq)]
pub struct BeamChain {
    nodes: Vec<[f64; 2]>,
    elems: Vec<Element>,
    tip: TipSupport,
    /// Length scale for the step checks, um: the shortest element.
    min_len: f64,
    /// The largest element axial stiffness EA / L, uN/um (sets the force round-off).
    ka_max: f64,
    /// The largest reference coordinate, um.
    size: f64,
}

/// A converged equilibrium of a chain at one tip displacement.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainState {
    /// Prescribed vertical tip displacement, um.
    pub x_um: f64,
    /// Displacement of every node from the reference configuration: (u um, v um, rad).
    pub displacement: Vec<[f64; 3]>,
    /// Reaction at the tip along its vertical displacement (dE/dx), uN.
    pub force_un: f64,
    /// d(force)/dx along the equilibrium path (the condensed tangent), uN/um.
    pub stiffness_un_per_um: f64,
    /// Strain energy, pJ.
    pub energy_pj: f64,
    /// d(displacement)/dx along the path: the predictor of the next step.
    pub rate: Vec<[f64; 3]>,
    /// Smallest Cholesky pivot of the free tangent over its diagonal entry: positive at a
    /// minimum, the margin of stability; -1 at a stationary point that is not a minimum
    /// (an unstable equilibrium, as `dttm curve --path all` shows them).
    pub min_pivot_ratio: f64,
    /// Newton iterations used.
    pub iterations: u32,
    /// Which of the tip's (u, v, rotation) are free unknowns (the chain's support).
    pub tip_free: [bool; 3],
}

type Block = [[f64; 3]; 3];

/// The energy, internal force and tangent stiffness of a whole chain.
struct Assembly {
    energy: f64,
    force: Vec<[f64; 3]>,
    diag: Vec<Block>,
    /// off[i] couples node i (rows) with node i + 1 (columns).
    off: Vec<Block>,
    /// Largest |axial force| over the elements, uN (the scale of force round-off).
    max_axial: f64,
}

impl BeamChain {
    /// A chain through `points` (at least two), element `i` joining points `i` and
    /// `i + 1` with cross-section `sections[i]`.
    ///
    /// # Panics
    /// When the counts do not match or two consecutive points coincide.
    pub fn new(points: &[[f64; 2]], sections: &[Section], tip: TipSupport) -> BeamChain {
        assert!(points.len() >= 2 && sections.len() + 1 == points.len());
        let elems: Vec<Element> = points
            .windows(2)
            .zip(sections)
            .map(|(p, s)| {
                let (dx, dy) = (p[1][0] - p[0][0], p[1][1] - p[0][1]);
                let l0 = dx.hypot(dy);
                assert!(l0 > 0.0, "two consecutive nodes coincide");
                Element {
                    l0,
                    c0: dx / l0,
                    s0: dy / l0,
                    ea: s.ea_un,
                    ei: s.ei_un_um2,
                }
            })
            .collect();
        let min_len = elems.iter().map(|e| e.l0).fold(f64::INFINITY, f64::min);
        let ka_max = elems.iter().map(|e| e.ea / e.l0).fold(0.0, f64::max);
        let size = points
            .iter()
            .fold(0.0f64, |m, p| m.max(p[0].abs()).max(p[1].abs()));
        BeamChain {
            nodes: points.to_vec(),
            elems,
            tip,
            min_len,
            ka_max,
            size,
        }
    }

    /// A straight, uniform member from `a` to `b` in `n` elements, appended to `points`
    /// and `sections` (whose last point must be `a`, or empty).
    pub fn push_member(
        points: &mut Vec<[f64; 2]>,
        sections: &mut Vec<Section>,
        a: [f64; 2],
        b: [f64; 2],
        n: usize,
        section: Section,
    ) {
        let n = n.max(1);
        if points.is_empty() {
            points.push(a);
        }
        for i in 1..=n {
            let t = i as f64 / n as f64;
            points.push([a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t]);
            sections.push(section);
        }
    }

    /// Reference node positions, um.
    pub fn nodes(&self) -> &[[f64; 2]] {
        &self.nodes
    }

    /// Number of elements.
    pub fn element_count(&self) -> usize {
        self.elems.len()
    }

    /// The unloaded state at x = 0 (zero displacement is the exact equilibrium).
    pub fn rest(&self) -> Result<ChainState, String> {
        self.relax(&vec![[0.0; 3]; self.nodes.len()], 0.0)
    }

    /// Energy, internal forces and (when `tangent`) the tangent stiffness at `d`.
    fn assemble(&self, d: &[[f64; 3]], tangent: bool) -> Assembly {
        let n = self.nodes.len();
        let mut a = Assembly {
            energy: 0.0,
            force: vec![[0.0; 3]; n],
            diag: if tangent {
                vec![[[0.0; 3]; 3]; n]
            } else {
                Vec::new()
            },
            off: if tangent {
                vec![[[0.0; 3]; 3]; n - 1]
            } else {
                Vec::new()
            },
            max_axial: 0.0,
        };
        let mut k = [[0.0; 6]; 6];
        for (i, e) in self.elems.iter().enumerate() {
            let (da, db) = (d[i], d[i + 1]);
            let (du, dv) = (db[0] - da[0], db[1] - da[1]);
            let (x0, y0) = (e.l0 * e.c0, e.l0 * e.s0);
            let (dx, dy) = (x0 + du, y0 + dv);
            let ln = dx.hypot(dy);
            let (c, s) = (dx / ln, dy / ln);
            // ln - l0 without cancellation: the strains are small.
            let ul = (2.0 * (x0 * du + y0 * dv) + du * du + dv * dv) / (ln + e.l0);
            // Rigid rotation of the chord, from the reference direction to the current one.
            let alpha = (e.c0 * s - e.s0 * c).atan2(e.c0 * c + e.s0 * s);
            let (ta, tb) = (da[2] - alpha, db[2] - alpha);
            // The shallow-arch local element: the chord's strain includes the shortening
            // of the cubic between its ends, so the axial force stiffens the bending
            // inside each element (and an element converges like a beam-column).
            let kb = e.ei / e.l0;
            let (qa, qb) = (4.0 * ta - tb, 4.0 * tb - ta);
            let strain = ul / e.l0 + (2.0 * ta * ta - ta * tb + 2.0 * tb * tb) / 30.0;
            let nf = e.ea * strain;
            let arch = nf * e.l0 / 30.0;
            let ma = arch * qa + kb * (4.0 * ta + 2.0 * tb);
            let mb = arch * qb + kb * (2.0 * ta + 4.0 * tb);
            a.energy += 0.5 * nf * strain * e.l0 + kb * (2.0 * (ta * ta + ta * tb + tb * tb));
            a.max_axial = a.max_axial.max(nf.abs());
            let r = [-c, -s, 0.0, c, s, 0.0];
            let z = [s, -c, 0.0, -s, c, 0.0];
            // Rows of B: d(ul), d(theta_a local), d(theta_b local).
            let mut b2 = [0.0; 6];
            let mut b3 = [0.0; 6];
            for j in 0..6 {
                b2[j] = -z[j] / ln;
                b3[j] = -z[j] / ln;
            }
            b2[2] += 1.0;
            b3[5] += 1.0;
            for j in 0..6 {
                let f = r[j] * nf + b2[j] * ma + b3[j] * mb;
                if j < 3 {
                    a.force[i][j] += f;
                } else {
                    a.force[i + 1][j - 3] += f;
                }
            }
            if !tangent {
                continue;
            }
            // Local Hessian in (ul, theta_a, theta_b), then K = B^T H B plus the terms of
            // the chord's rotation and stretch (Crisfield's consistent tangent).
            let g = [1.0 / e.l0, qa / 30.0, qb / 30.0];
            let eal = e.ea * e.l0;
            let mut h = [[0.0; 3]; 3];
            for p in 0..3 {
                for q in 0..3 {
                    h[p][q] = eal * g[p] * g[q];
                }
            }
            h[1][1] += 4.0 * (arch + kb);
            h[2][2] += 4.0 * (arch + kb);
            h[1][2] += 2.0 * kb - arch;
            h[2][1] += 2.0 * kb - arch;
            let gz = nf / ln;
            let gm = (ma + mb) / (ln * ln);
            let rows = [r, b2, b3];
            for p in 0..6 {
                let hb: [f64; 3] = [
                    h[0][0] * rows[0][p] + h[0][1] * rows[1][p] + h[0][2] * rows[2][p],
                    h[1][0] * rows[0][p] + h[1][1] * rows[1][p] + h[1][2] * rows[2][p],
                    h[2][0] * rows[0][p] + h[2][1] * rows[1][p] + h[2][2] * rows[2][p],
                ];
                for q in p..6 {
                    let v = hb[0] * rows[0][q]
                        + hb[1] * rows[1][q]
                        + hb[2] * rows[2][q]
                        + gz * z[p] * z[q]
                        + gm * (r[p] * z[q] + z[p] * r[q]);
                    k[p][q] = v;
                    k[q][p] = v;
                }
            }
            for p in 0..3 {
                for q in 0..3 {
                    a.diag[i][p][q] += k[p][q];
                    a.diag[i + 1][p][q] += k[p + 3][q + 3];
                    a.off[i][p][q] += k[p][q + 3];
                }
            }
        }
        a
    }

    /// Energy alone at displacement `d`, pJ.
    pub fn energy(&self, d: &[[f64; 3]]) -> f64 {
        self.assemble(d, false).energy
    }

    /// Relaxes the free degrees of freedom at tip displacement `x`, starting from
    /// `guess` (one (u, v, rotation) per node; the clamped and prescribed values are
    /// overwritten). Newton with the consistent tangent; the result is a converged
    /// minimum, or an error that says why there is none.
    pub fn relax(&self, guess: &[[f64; 3]], x: f64) -> Result<ChainState, String> {
        if !x.is_finite() {
            return Err(format!("displacement {x} is not finite"));
        }
        let n = self.nodes.len();
        assert_eq!(guess.len(), n, "one guess per node");
        let free = self.tip.free();
        let mut d = guess.to_vec();
        d[0] = [0.0; 3];
        for (j, f) in free.iter().enumerate() {
            if !f {
                d[n - 1][j] = 0.0;
            }
        }
        d[n - 1][1] = x;
        // Newton stops when the out-of-balance forces are at the round-off of the
        // stiffest element's axial force (its stiffness times the ulp of a displacement),
        // or when an update moves no node by more than `TOL_STEP_UM` (um; rotations
        // over the shortest element).
        const TOL_STEP_UM: f64 = 1e-10;
        const MAX_ITER: u32 = 30;
        let mut last_move = f64::INFINITY;
        for it in 0..=MAX_ITER {
            let a = self.assemble(&d, true);
            if !a.energy.is_finite() {
                return Err("the strain energy is not finite".into());
            }
            let sys = System::new(&a, free);
            let fac = sys.factor().map_err(|node| {
                format!(
                    "the tangent stiffness is not positive definite (node {node} of {n}) \
                     after {it} Newton iterations: no minimum here"
                )
            })?;
            let mut res: f64 = 0.0;
            let mut reach: f64 = self.size;
            for (j, (f, dj)) in a.force.iter().zip(&d).enumerate().skip(1) {
                reach = reach.max(dj[0].abs()).max(dj[1].abs());
                for q in 0..3 {
                    if j < n - 1 || free[q] {
                        res = res.max(f[q].abs());
                    }
                }
            }
            let floor = 1e-10 * (1.0 + a.max_axial) + 64.0 * f64::EPSILON * self.ka_max * reach;
            if res <= floor || (last_move <= TOL_STEP_UM && res <= 1e3 * floor) {
                return Ok(self.state(x, d, &a, &sys, &fac, it));
            }
            if last_move <= TOL_STEP_UM || it == MAX_ITER {
                return Err(format!(
                    "Newton stalled after {it} iterations with an out-of-balance force of \
                     {res:.3e} uN"
                ));
            }
            let mut rhs: Vec<[f64; 3]> =
                a.force[1..].iter().map(|f| [-f[0], -f[1], -f[2]]).collect();
            sys.clear_prescribed(&mut rhs);
            let step = fac.solve(rhs);
            let move_max = step.iter().fold(0.0f64, |m, s| {
                m.max(s[0].abs())
                    .max(s[1].abs())
                    .max((s[2] * self.min_len).abs())
            });
            if !move_max.is_finite() {
                return Err("the Newton update is not finite".into());
            }
            // Keep updates physically small: a node moves by at most a tenth of the
            // shortest element, or 1 um, in one iteration.
            let cap = (0.1 * self.min_len).clamp(1e-3, 1.0);
            let scale = if move_max > cap { cap / move_max } else { 1.0 };
            for (dj, s) in d[1..].iter_mut().zip(&step) {
                for q in 0..3 {
                    dj[q] += scale * s[q];
                }
            }
            last_move = scale * move_max;
        }
        unreachable!("the loop returns by its last iteration")
    }

    /// The converged state: reaction, condensed stiffness and the path's rate.
    fn state(
        &self,
        x: f64,
        d: Vec<[f64; 3]>,
        a: &Assembly,
        sys: &System,
        fac: &Factor,
        iterations: u32,
    ) -> ChainState {
        let n = self.nodes.len();
        let (k_fc, k_cc) = sys.control_column(a);
        let rhs: Vec<[f64; 3]> = k_fc.iter().map(|c| [-c[0], -c[1], -c[2]]).collect();
        let z = fac.solve(rhs);
        let mut stiffness = k_cc;
        for (c, zz) in k_fc.iter().zip(&z) {
            stiffness += c[0] * zz[0] + c[1] * zz[1] + c[2] * zz[2];
        }
        let mut rate = vec![[0.0; 3]; n];
        rate[1..].copy_from_slice(&z);
        rate[n - 1][1] = 1.0;
        ChainState {
            x_um: x,
            displacement: d,
            force_un: a.force[n - 1][1],
            stiffness_un_per_um: stiffness,
            energy_pj: a.energy,
            rate,
            min_pivot_ratio: fac.min_pivot_ratio,
            iterations,
            tip_free: self.tip.free(),
        }
    }

    /// Advances a converged state to `x` in sub-steps of at most [`MAX_STEP_UM`], with a
    /// first-order predictor; halves a step where Newton fails or the corrector leaves
    /// the predicted path. An error carries the displacement where it stopped. (The
    /// models' paths hand over to the arclength continuation where this stops: see
    /// [`crate::path`].)
    pub fn march(&self, from: &ChainState, x: f64) -> Result<ChainState, (f64, String)> {
        self.march_until(from, x, 1e-6).map_err(|(cur, target, r)| {
            let snap = if cur.stiffness_un_per_um < 0.0 {
                format!(
                    "; the last converged point, x = {:+.6} um, has a stiffness of \
                     {:.4e} uN/um: the part snaps through here (a limit point of its \
                     equilibrium path)",
                    cur.x_um, cur.stiffness_un_per_um
                )
            } else {
                String::new()
            };
            (target, format!("{r}{snap}"))
        })
    }

    /// [`BeamChain::march`] that gives up below a step of `h_min` um, handing back the
    /// last converged state, the step's target and why.
    #[allow(clippy::result_large_err)] // one per failed walk, handed straight back
    fn march_until(
        &self,
        from: &ChainState,
        x: f64,
        h_min: f64,
    ) -> Result<ChainState, (ChainState, f64, String)> {
        if !x.is_finite() {
            return Err((from.clone(), x, format!("displacement {x} is not finite")));
        }
        if from.x_um == x {
            return Ok(from.clone());
        }
        let mut cur = from.clone();
        let mut h = MAX_STEP_UM;
        let mut guess = vec![[0.0; 3]; self.nodes.len()];
        loop {
            let remaining = x - cur.x_um;
            let target = if remaining.abs() <= h {
                x
            } else {
                cur.x_um + h * remaining.signum()
            };
            let dx = target - cur.x_um;
            for ((g, d), r) in guess.iter_mut().zip(&cur.displacement).zip(&cur.rate) {
                for q in 0..3 {
                    g[q] = d[q] + r[q] * dx;
                }
            }
            let why = match self.relax(&guess, target) {
                Ok(s) if self.on_path(&guess, &s, dx) => {
                    cur = s;
                    if target == x {
                        return Ok(cur);
                    }
                    h = (h * 2.0).min(MAX_STEP_UM);
                    continue;
                }
                Ok(_) => "the branch of minima is lost: the equilibrium jumps away from the path"
                    .to_string(),
                Err(r) => r,
            };
            if h > h_min {
                h *= 0.5;
            } else {
                return Err((cur, target, why));
            }
        }
    }

    /// Whether a corrected state stays near its first-order prediction (a jump to
    /// another branch does not shrink with the step; the predictor's error does).
    fn on_path(&self, guess: &[[f64; 3]], s: &ChainState, dx: f64) -> bool {
        let lim = 0.05 * self.min_len.min(10.0) + 2.0 * dx.abs();
        guess.iter().zip(&s.displacement).all(|(g, d)| {
            (g[0] - d[0]).abs() <= lim && (g[1] - d[1]).abs() <= lim && (g[2] - d[2]).abs() <= 0.05
        })
    }

    /// Solves at every x of `xs` (any order), walking outward from the rest state at 0
    /// on each side. Results in the order of `xs`; an error carries x and the reason.
    pub fn continuation(&self, xs: &[f64]) -> Result<Vec<ChainState>, (f64, String)> {
        let rest = self.rest().map_err(|r| (0.0, r))?;
        let mut order: Vec<usize> = (0..xs.len()).collect();
        order.sort_by(|&i, &j| xs[i].total_cmp(&xs[j]));
        let split = order.partition_point(|&i| xs[i] < 0.0);
        let (neg, pos) = order.split_at(split);
        let mut out: Vec<Option<ChainState>> = vec![None; xs.len()];
        for side in [pos.to_vec(), neg.iter().rev().copied().collect()] {
            let mut cur = rest.clone();
            for i in side {
                if cur.x_um != xs[i] {
                    cur = self.march(&cur, xs[i])?;
                }
                out[i] = Some(cur.clone());
            }
        }
        Ok(out
            .into_iter()
            .map(|s| s.expect("every index solved"))
            .collect())
    }
}

/// Where each free unknown of a chain sits: (node, dof) in order, nodes 1.. and the tip's
/// free dofs.
fn free_dofs(n: usize, tip: TipSupport) -> Vec<(usize, usize)> {
    let mut v = Vec::with_capacity(3 * n);
    for node in 1..n - 1 {
        for q in 0..3 {
            v.push((node, q));
        }
    }
    for (q, f) in tip.free().iter().enumerate() {
        if *f {
            v.push((n - 1, q));
        }
    }
    v
}

impl BeamChain {
    /// The nodal displacements of free unknowns `u` at tip displacement `x`.
    fn displacement_of(&self, u: &[f64], x: f64) -> Vec<[f64; 3]> {
        let n = self.nodes.len();
        let mut d = vec![[0.0; 3]; n];
        for (&(node, q), v) in free_dofs(n, self.tip).iter().zip(u) {
            d[node][q] = *v;
        }
        d[n - 1][1] = x;
        d
    }

    /// The dense tangent over the free unknowns and its column for the tip's x.
    fn dense(&self, a: &Assembly) -> (Vec<f64>, Vec<f64>) {
        let n = self.nodes.len();
        let dofs = free_dofs(n, self.tip);
        let m = dofs.len();
        let entry = |(i, p): (usize, usize), (j, q): (usize, usize)| -> f64 {
            if i == j {
                a.diag[i][p][q]
            } else if i + 1 == j {
                a.off[i][p][q]
            } else if j + 1 == i {
                a.off[j][q][p]
            } else {
                0.0
            }
        };
        let mut k = vec![0.0; m * m];
        let mut kx = vec![0.0; m];
        for (r, &a_) in dofs.iter().enumerate() {
            for (c, &b_) in dofs.iter().enumerate() {
                if a_.0.abs_diff(b_.0) <= 1 {
                    k[r * m + c] = entry(a_, b_);
                }
            }
            kx[r] = entry(a_, (n - 1, 1));
        }
        (k, kx)
    }
}

impl Equilibria for BeamChain {
    fn dim(&self) -> usize {
        free_dofs(self.nodes.len(), self.tip).len()
    }
    fn eval(&self, u: &[f64], x: f64) -> Eval {
        let d = self.displacement_of(u, x);
        let a = self.assemble(&d, true);
        let g = free_dofs(self.nodes.len(), self.tip)
            .iter()
            .map(|&(node, q)| a.force[node][q])
            .collect();
        let (k, kx) = self.dense(&a);
        Eval {
            e: a.energy,
            g,
            k,
            kx,
        }
    }
    fn energy_at(&self, u: &[f64], x: f64) -> f64 {
        self.energy(&self.displacement_of(u, x))
    }
    fn weights(&self) -> Vec<f64> {
        // A rotation's lever arm: the shortest element.
        free_dofs(self.nodes.len(), self.tip)
            .iter()
            .map(|&(_, q)| if q == 2 { self.min_len } else { 1.0 })
            .collect()
    }
    fn gradient_tol(&self, u: &[f64], x: f64, _: &Eval) -> f64 {
        // The same floor as Newton's in `relax`: the round-off of the stiffest element's
        // axial force.
        let d = self.displacement_of(u, x);
        let a = self.assemble(&d, false);
        let reach = d
            .iter()
            .fold(self.size, |m, v| m.max(v[0].abs()).max(v[1].abs()));
        1e-10 * (1.0 + a.max_axial) + 64.0 * f64::EPSILON * self.ka_max * reach
    }
    fn arc_step_budget(&self, dx_um: f64) -> usize {
        arc_step_budget(MAX_ARC_STEPS, dx_um)
    }
}

impl BranchModel for BeamChain {
    type State = ChainState;
    fn rest_state(&self) -> Result<ChainState, String> {
        self.rest()
    }
    fn x_of(s: &ChainState) -> f64 {
        s.x_um
    }
    fn unknowns(s: &ChainState) -> Vec<f64> {
        // The order of `free_dofs`: nodes 1.. in full, then the tip's free dofs.
        let n = s.displacement.len();
        let mut v = Vec::with_capacity(3 * n);
        for d in &s.displacement[1..n - 1] {
            v.extend_from_slice(d);
        }
        for (q, f) in s.tip_free.iter().enumerate() {
            if *f {
                v.push(s.displacement[n - 1][q]);
            }
        }
        v
    }
    fn march_fast(&self, from: &ChainState, x: f64) -> Result<ChainState, Stop<ChainState>> {
        self.march_until(from, x, FAST_MIN_STEP_UM)
            .map_err(|(last, _, reason)| Stop { last, reason })
    }
    fn state_at(&self, u: &[f64], x: f64) -> Result<ChainState, String> {
        let d = self.displacement_of(u, x);
        let a = self.assemble(&d, true);
        let (k, kx) = self.dense(&a);
        let m = kx.len();
        let lu = Lu::new(k, m)
            .ok_or_else(|| format!("the tangent stiffness is singular at x = {x:+.6} um"))?;
        let z = lu.solve(&kx);
        let n = self.nodes.len();
        let stiffness = a.diag[n - 1][1][1] - kx.iter().zip(&z).map(|(a, b)| a * b).sum::<f64>();
        let mut rate = vec![[0.0; 3]; n];
        for (&(node, q), v) in free_dofs(n, self.tip).iter().zip(&z) {
            rate[node][q] = -v;
        }
        rate[n - 1][1] = 1.0;
        let sys = System::new(&a, self.tip.free());
        let min_pivot_ratio = sys.factor().map_or(-1.0, |f| f.min_pivot_ratio);
        Ok(ChainState {
            x_um: x,
            displacement: d,
            force_un: a.force[n - 1][1],
            stiffness_un_per_um: stiffness,
            energy_pj: a.energy,
            rate,
            min_pivot_ratio,
            iterations: 0,
            tip_free: self.tip.free(),
        })
    }
    fn force_un(s: &ChainState) -> f64 {
        s.force_un
    }
    fn stiffness_un_per_um(s: &ChainState) -> f64 {
        s.stiffness_un_per_um
    }
    fn energy_pj(s: &ChainState) -> f64 {
        s.energy_pj
    }
}

/// The base of a continuation's step budget for the beam model (about 75 unknowns, a
/// step 0.1 ms; [`crate::fold`]'s own base, for systems of few unknowns, is 20 000). A
/// continuation that solves takes far fewer: at most 74 steps over 600 beam designs
/// across the whole box of ranges and within 50 % of the paper's
/// (`tables/tests/bounds.rs`), 9 on the paper's designs, `stiff-frame.toml` and a = 1 um.
/// One that crawls at a step of 1e-6 um where its corrector cannot converge further (an
/// extreme design of the box) reaches nothing in 20 000 steps either.
const MAX_ARC_STEPS: usize = 1_000;

/// The smallest step of the beam model's fast path, um, before the arclength
/// continuation takes over.
const FAST_MIN_STEP_UM: f64 = 1e-3;

/// The tangent of the free degrees of freedom (nodes 1.., the tip's prescribed ones
/// replaced by identity rows), block tridiagonal with 3x3 blocks.
struct System {
    diag: Vec<Block>,
    off: Vec<Block>,
    free_tip: [bool; 3],
}

impl System {
    fn new(a: &Assembly, free_tip: [bool; 3]) -> System {
        let mut diag: Vec<Block> = a.diag[1..].to_vec();
        let mut off: Vec<Block> = a.off[1..].to_vec();
        let m = diag.len() - 1;
        for (q, &f) in free_tip.iter().enumerate() {
            if f {
                continue;
            }
            for p in 0..3 {
                diag[m][p][q] = 0.0;
                diag[m][q][p] = 0.0;
                if m > 0 {
                    off[m - 1][p][q] = 0.0;
                }
            }
            diag[m][q][q] = 1.0;
        }
        System {
            diag,
            off,
            free_tip,
        }
    }

    fn clear_prescribed(&self, rhs: &mut [[f64; 3]]) {
        let m = rhs.len() - 1;
        for (q, &f) in self.free_tip.iter().enumerate() {
            if !f {
                rhs[m][q] = 0.0;
            }
        }
    }

    /// The column of the full tangent belonging to the tip's vertical displacement,
    /// restricted to the free unknowns, and its diagonal entry.
    fn control_column(&self, a: &Assembly) -> (Vec<[f64; 3]>, f64) {
        let n = a.diag.len();
        let m = self.diag.len() - 1;
        let mut col = vec![[0.0; 3]; m + 1];
        if m > 0 {
            for (p, c) in col[m - 1].iter_mut().enumerate() {
                *c = a.off[n - 2][p][1];
            }
        }
        for p in 0..3 {
            if self.free_tip[p] {
                col[m][p] = a.diag[n - 1][p][1];
            }
        }
        (col, a.diag[n - 1][1][1])
    }

    /// Block Cholesky; on failure the (1-based chain) node whose pivot is not positive.
    fn factor(&self) -> Result<Factor, usize> {
        let m = self.diag.len();
        let mut chol = Vec::with_capacity(m);
        let mut w = Vec::with_capacity(m);
        let mut s = self.diag[0];
        let mut min_ratio = f64::INFINITY;
        for j in 0..m {
            let (l, ratio) = chol3(&s).ok_or(j + 1)?;
            min_ratio = min_ratio.min(ratio);
            chol.push(l);
            if j + 1 < m {
                let b = &self.off[j];
                // W = S^-1 B, column by column.
                let mut wj = [[0.0; 3]; 3];
                for q in 0..3 {
                    let x = chol_solve(&l, [b[0][q], b[1][q], b[2][q]]);
                    for p in 0..3 {
                        wj[p][q] = x[p];
                    }
                }
                let mut next = self.diag[j + 1];
                for p in 0..3 {
                    for q in 0..3 {
                        next[p][q] -= b[0][p] * wj[0][q] + b[1][p] * wj[1][q] + b[2][p] * wj[2][q];
                    }
                }
                w.push(wj);
                s = next;
            }
        }
        Ok(Factor {
            chol,
            w,
            min_pivot_ratio: min_ratio,
        })
    }
}

struct Factor {
    chol: Vec<Block>,
    w: Vec<Block>,
    min_pivot_ratio: f64,
}

impl Factor {
    fn solve(&self, mut r: Vec<[f64; 3]>) -> Vec<[f64; 3]> {
        let m = r.len();
        for j in 1..m {
            let w = &self.w[j - 1];
            let y = r[j - 1];
            for p in 0..3 {
                r[j][p] -= w[0][p] * y[0] + w[1][p] * y[1] + w[2][p] * y[2];
            }
        }
        r[m - 1] = chol_solve(&self.chol[m - 1], r[m - 1]);
        for j in (0..m - 1).rev() {
            let mut z = chol_solve(&self.chol[j], r[j]);
            let w = &self.w[j];
            let nx = r[j + 1];
            for p in 0..3 {
                z[p] -= w[p][0] * nx[0] + w[p][1] * nx[1] + w[p][2] * nx[2];
            }
            r[j] = z;
        }
        r
    }
}

/// Cholesky factor of a symmetric 3x3 block and its smallest pivot over diagonal; `None`
/// when it is not positive definite.
fn chol3(a: &Block) -> Option<(Block, f64)> {
    let mut l = [[0.0; 3]; 3];
    let mut ratio = f64::INFINITY;
    for i in 0..3 {
        for j in 0..=i {
            let mut sum = a[i][j];
            for k in 0..j {
                sum -= l[i][k] * l[j][k];
            }
            if i == j {
                // Relative to the block's own diagonal: a pivot lost to round-off is not
                // a minimum.
                if !sum.is_finite() || sum <= 1e-13 * a[i][i].abs() {
                    return None;
                }
                ratio = ratio.min(sum / a[i][i]);
                l[i][i] = sum.sqrt();
            } else {
                l[i][j] = sum / l[j][j];
            }
        }
    }
    Some((l, ratio))
}

fn chol_solve(l: &Block, b: [f64; 3]) -> [f64; 3] {
    let y0 = b[0] / l[0][0];
    let y1 = (b[1] - l[1][0] * y0) / l[1][1];
    let y2 = (b[2] - l[2][0] * y0 - l[2][1] * y1) / l[2][2];
    let x2 = y2 / l[2][2];
    let x1 = (y1 - l[2][1] * x2) / l[1][1];
    let x0 = (y0 - l[1][0] * x1 - l[2][0] * x2) / l[0][0];
    [x0, x1, x2]
}

/// The layout of one part: the key points of its chain in the part's frame, um.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PartLayout {
    /// The short segment's anchor on the substrate (the origin).
    pub anchor: [f64; 2],
    /// The short segment's frame end.
    pub short_end: [f64; 2],
    /// The frame corner above the short segment's end.
    pub corner_short: [f64; 2],
    /// The frame corner above the long segment's end.
    pub corner_long: [f64; 2],
    /// The long segment's frame end.
    pub long_end: [f64; 2],
    /// The long segment's shuttle end, (L_m, L_n).
    pub shuttle: [f64; 2],
}

impl PartLayout {
    /// The layout of a part's drawn geometry.
    pub fn new(g: &PartGeometry) -> PartLayout {
        let (s1, c1) = g.theta1o_deg.to_radians().sin_cos();
        let (s2, c2) = g.theta2o_deg.to_radians().sin_cos();
        let anchor = [0.0, 0.0];
        let short_end = [g.ls_um * c2, g.ls_um * s2];
        let shuttle = [g.lm_um, g.ln_um];
        let long_end = [shuttle[0] + g.lc_um * c1, shuttle[1] + g.lc_um * s1];
        let (tx, ty) = (long_end[0] - short_end[0], long_end[1] - short_end[1]);
        let len = tx.hypot(ty);
        // Left-hand normal of the line walked from the short segment's end to the long one's.
        let nrm = [-ty / len, tx / len];
        let corner_short = [
            short_end[0] + g.a_um * nrm[0],
            short_end[1] + g.a_um * nrm[1],
        ];
        let corner_long = [long_end[0] + g.a_um * nrm[0], long_end[1] + g.a_um * nrm[1]];
        PartLayout {
            anchor,
            short_end,
            corner_short,
            corner_long,
            long_end,
            shuttle,
        }
    }

    /// The length of the frame member b that the geometry implies, um.
    pub fn member_length_um(&self) -> f64 {
        (self.long_end[0] - self.short_end[0]).hypot(self.long_end[1] - self.short_end[1])
    }
}

/// One part of the half model as a beam chain.
#[derive(Debug, Clone, PartialEq)]
pub struct BeamPart {
    /// Where its members lie.
    pub layout: PartLayout,
    /// The finite-element chain, anchor first, shuttle last.
    pub chain: BeamChain,
    /// How its members are divided into elements.
    pub mesh: BeamMesh,
}

impl BeamPart {
    /// A part from its drawn geometry and the design's material and process values.
    pub fn new(g: &PartGeometry, design: &Design, mesh: &BeamMesh) -> BeamPart {
        let e = design.youngs_modulus_gpa * 1000.0; // uN/um^2
        let etch = 2.0 * design.over_etch_um;
        let long = Section::rectangle(e, g.wc_um - etch, g.hc_um);
        let short = Section::rectangle(e, g.ws_um - etch, g.hs_um);
        let frame = Section::rectangle(e, g.wf_um - etch, g.hf_um);
        let l = PartLayout::new(g);
        let (mut pts, mut secs) = (Vec::new(), Vec::new());
        let mut push = |a, b, n, s| BeamChain::push_member(&mut pts, &mut secs, a, b, n, s);
        push(l.anchor, l.short_end, mesh.short_segment, short);
        push(l.short_end, l.corner_short, mesh.arm, frame);
        push(l.corner_short, l.corner_long, mesh.member, frame);
        push(l.corner_long, l.long_end, mesh.arm, frame);
        push(l.long_end, l.shuttle, mesh.long_segment, long);
        BeamPart {
            layout: l,
            chain: BeamChain::new(&pts, &secs, TipSupport::Guided),
            mesh: *mesh,
        }
    }
}

/// Warnings about a design as the beam model sees it: a `b_um` that disagrees with the
/// frame member length of the geometry by more than [`MEMBER_LENGTH_TOLERANCE`].
pub fn member_length_warnings(design: &Design) -> Vec<String> {
    let mut parts = vec![("upper", &design.upper)];
    if !design.lower_is_mirror {
        parts.push(("lower", &design.lower));
    }
    parts
        .into_iter()
        .filter_map(|(name, g)| {
            let b = PartLayout::new(g).member_length_um();
            let rel = (g.b_um - b).abs() / b;
            (rel > MEMBER_LENGTH_TOLERANCE).then(|| {
                format!(
                    "{name}.b_um = {} um disagrees with the frame member length of the geometry, \
                     {b:.2} um, by {:.1} %; the beam model uses {b:.2} um",
                    g.b_um,
                    100.0 * rel
                )
            })
        })
        .collect()
}

/// The whole device as two halves of beam chains (upper part, lower part mirrored); its
/// methods are [`TwoPart`]'s (`solve`, `loading_path`, `return_path`, `branches`,
/// `solve_from`, `at`, `curve`) and those below.
pub type BeamDevice = TwoPart<BeamPart>;

/// The whole device at one displacement, from the beam model: force, stiffness and
/// energy, and each part's [`ChainState`] (the lower one in its mirrored frame, at -x).
pub type BeamPoint = TwoPartPoint<ChainState>;

impl BeamDevice {
    /// The beam model of a validated design with the default mesh.
    pub fn new(design: &Design) -> BeamDevice {
        BeamDevice::with_mesh(design, BeamMesh::DEFAULT)
    }

    /// The beam model of a validated design with a given mesh.
    pub fn with_mesh(design: &Design, mesh: BeamMesh) -> BeamDevice {
        BeamDevice {
            design: design.clone(),
            upper: BeamPart::new(&design.upper, design, &mesh),
            lower: BeamPart::new(&design.lower, design, &mesh),
        }
    }

    /// The mesh.
    pub fn mesh(&self) -> BeamMesh {
        self.upper.mesh
    }

    /// The design's warnings under this model (see [`member_length_warnings`]).
    pub fn warnings(&self) -> Vec<String> {
        member_length_warnings(&self.design)
    }
}

impl DevicePart for BeamPart {
    type State = ChainState;
}

impl HalfPart for BeamPart {
    type Branch = BeamChain;
    const KIND: ModelKind = ModelKind::Beam;
    fn branch(&self) -> &BeamChain {
        &self.chain
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_layout_implies_the_documented_member_length() {
        let l = PartLayout::new(&Design::paper_2009().upper);
        assert!((l.member_length_um() - 258.1).abs() < 0.05, "{l:?}");
        // The frame lies on the upper side of the line for the upper part.
        assert!(l.corner_short[1] > l.short_end[1]);
        assert!(member_length_warnings(&Design::paper_2009()).is_empty());
    }

    #[test]
    fn a_wrong_member_length_is_named_in_a_warning() {
        let mut d = Design::paper_2009();
        d.upper.b_um = 240.0;
        d.lower.b_um = 240.0;
        let w = member_length_warnings(&d);
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(w[0].contains("240") && w[0].contains("258.1"), "{}", w[0]);
    }

    #[test]
    fn tangent_matches_finite_differences_of_the_forces() {
        let dev = BeamDevice::with_mesh(&Design::paper_2009(), BeamMesh::DEFAULT.refined(1));
        let chain = &dev.upper.chain;
        let n = chain.nodes().len();
        let d: Vec<[f64; 3]> = (0..n)
            .map(|i| {
                let t = i as f64;
                [
                    0.01 * (t * 0.7).sin(),
                    0.3 * (t * 0.3).cos(),
                    0.002 * (t * 1.1).sin(),
                ]
            })
            .collect();
        let a = chain.assemble(&d, true);
        let h = 1e-6;
        for node in [1, n / 2, n - 2] {
            for q in 0..3 {
                let (mut dp, mut dm) = (d.clone(), d.clone());
                dp[node][q] += h;
                dm[node][q] -= h;
                let (fp, fm) = (chain.assemble(&dp, false), chain.assemble(&dm, false));
                let de = (fp.energy - fm.energy) / (2.0 * h);
                assert!(
                    (de - a.force[node][q]).abs() < 1e-5 * (1.0 + a.force[node][q].abs()),
                    "force {node},{q}: fd {de} vs {}",
                    a.force[node][q]
                );
                for other in [node - 1, node, node + 1] {
                    for p in 0..3 {
                        let kfd = (fp.force[other][p] - fm.force[other][p]) / (2.0 * h);
                        let k = if other == node {
                            a.diag[node][p][q]
                        } else if other + 1 == node {
                            a.off[other][p][q]
                        } else {
                            a.off[node][q][p]
                        };
                        assert!(
                            (kfd - k).abs() < 1e-4 * (1.0 + k.abs()),
                            "K[{other},{p}][{node},{q}]: fd {kfd} vs {k}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn rest_state_has_zero_force_and_positive_stiffness() {
        let dev = BeamDevice::new(&Design::paper_2009());
        let p = dev.at(0.0).unwrap();
        assert!(p.force_un.abs() < 1e-9 && p.energy_pj.abs() < 1e-12);
        assert!(p.stiffness_un_per_um > 0.0);
    }
}
