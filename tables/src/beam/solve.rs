//! Solving a chain: Newton at a fixed tip displacement ([`BeamChain::relax`]), its
//! march along the displacement, and the chain as the arclength continuation and the
//! path walker see it ([`crate::fold::Equilibria`], [`crate::path`]).

// The 3x3 and 6x6 matrix code reads best with indices.
#![allow(clippy::needless_range_loop)]

use super::block::{Factor, System};
use super::element::{Assembly, BeamChain, ChainState, TipSupport};
use crate::device::halving_walk;
use crate::fold::{arc_step_budget, Equilibria, Eval, Lu};
use crate::path::{BranchModel, Stop};

/// The largest step between two solved points of a continuation, um.
pub const MAX_STEP_UM: f64 = 0.25;

impl BeamChain {
    /// The unloaded state at x = 0 (zero displacement is the exact equilibrium).
    pub fn rest(&self) -> Result<ChainState, String> {
        self.relax(&vec![[0.0; 3]; self.nodes.len()], 0.0)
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
        let mut guess = vec![[0.0; 3]; self.nodes.len()];
        let walk = halving_walk(from.x_um, x, MAX_STEP_UM, h_min, |target| {
            let dx = target - cur.x_um;
            for ((g, d), r) in guess.iter_mut().zip(&cur.displacement).zip(&cur.rate) {
                for q in 0..3 {
                    g[q] = d[q] + r[q] * dx;
                }
            }
            match self.relax(&guess, target) {
                Ok(s) if self.on_path(&guess, &s, dx) => {
                    cur = s;
                    Ok(())
                }
                Ok(_) => Err(
                    "the branch of minima is lost: the equilibrium jumps away from the path"
                        .to_string(),
                ),
                Err(r) => Err(r),
            }
        });
        match walk {
            Ok(()) => Ok(cur),
            Err((target, why)) => Err((cur, target, why)),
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
