//! The two paths a shuttle takes, and where a part snaps on them (docs/model.md).
//!
//! At a fixed shuttle position a part's energy over its free unknowns can have two
//! minima; the one the part sits on can end at a fold, where the part snaps to the other.
//! So what the shuttle meets depends on where it comes from:
//!
//! - the **loading path** ([`PathKind::Loading`]): out from center, each part on the
//!   branch it is on until that branch ends, then on the branch it snaps to (what a probe
//!   pushing the shuttle outward sees);
//! - the **return path** ([`PathKind::Return`]): in from an outer stable state, each part
//!   starting on the branch it has there, snapping where that branch ends on the way in.
//!
//! For a design without folds the two are the same curve. Both models walk a part's
//! branch with their own fast path (Newton at fixed x from a predictor) and hand over to
//! the crate's arclength continuation (`fold`, private) where it stops; a fold it locates is a
//! [`Snap`]: the part's state just before and just after, at the fold's x.
//!
//! Promises: every point of a path is a minimum over the parts' unknowns (a positive
//! definite Hessian); a snap is a jump between two such minima at one x, never inferred
//! from a force; a part that has no minimum to fall into is an error naming it and x.

use crate::fold::{self, BranchEnd, Equilibria, Pt};
use crate::solver::{check_finite, part_error, CurvePoint, PartName, SolveError};
use std::fmt;

/// Which of the two paths.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PathKind {
    /// Out from center.
    Loading,
    /// In from an outer stable state.
    Return,
}

impl PathKind {
    /// `"loading"` or `"return"`.
    pub fn as_str(self) -> &'static str {
        match self {
            PathKind::Loading => "loading",
            PathKind::Return => "return",
        }
    }
}

impl fmt::Display for PathKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A part snapping on a path: at `x_um` its branch of minima ends (a fold) and it jumps to
/// another minimum. `before` and `after` are the whole device at that x, the other part
/// unchanged.
#[derive(Debug, Clone, PartialEq)]
pub struct Snap<P> {
    /// The part that snaps.
    pub part: PartName,
    /// Whole-device displacement of the fold, um.
    pub x_um: f64,
    /// The path it snaps on.
    pub path: PathKind,
    /// The whole device at the fold, the part still on its old branch.
    pub before: P,
    /// The whole device at the same x, the part on the branch it snapped to.
    pub after: P,
}

impl<P: CurvePoint> Snap<P> {
    /// Whole-device force just before the snap, uN.
    pub fn force_before_un(&self) -> f64 {
        self.before.force_un()
    }
    /// Whole-device force just after, uN.
    pub fn force_after_un(&self) -> f64 {
        self.after.force_un()
    }
    /// Energy the snap releases (dissipated as the part rings down), pJ, whole device.
    pub fn energy_released_pj(&self) -> f64 {
        self.before.energy_pj() - self.after.energy_pj()
    }
    /// Whether the force changes sign through the snap (then the snap is no equilibrium
    /// but itself a point of no return).
    pub fn crosses_zero(&self) -> bool {
        (self.force_before_un() > 0.0) != (self.force_after_un() > 0.0)
    }
}

/// A path solved at a set of displacements.
#[derive(Debug, Clone, PartialEq)]
pub struct SolvedPath<P> {
    /// The whole device at each displacement asked, in the order asked.
    pub points: Vec<P>,
    /// Every snap on the way, in increasing x.
    pub snaps: Vec<Snap<P>>,
}

/// A part as the path walker sees it: the energy ([`Equilibria`]) and the model's own
/// fast path over its converged states.
pub(crate) trait BranchModel: Equilibria {
    /// A converged state of the part at one x, carrying its predictor.
    type State: Clone;
    /// The as-fabricated state at x = 0.
    fn rest_state(&self) -> Result<Self::State, String>;
    /// Where a state is, um (part frame).
    fn x_of(s: &Self::State) -> f64;
    /// Its free unknowns.
    fn unknowns(s: &Self::State) -> Vec<f64>;
    /// The fast path: from `from` to `x` on one branch of minima. When it cannot go on,
    /// the last state it reached and why.
    fn march_fast(&self, from: &Self::State, x: f64) -> Result<Self::State, Stop<Self::State>>;
    /// The state at a converged stationary point (u, x), stable or not.
    fn state_at(&self, u: &[f64], x: f64) -> Result<Self::State, String>;
    /// The force a state needs, dE/dx in the part's frame, uN.
    fn force_un(s: &Self::State) -> f64;
    /// Its stiffness along the branch, uN/um.
    fn stiffness_un_per_um(s: &Self::State) -> f64;
    /// Its energy, pJ.
    fn energy_pj(s: &Self::State) -> f64;
}

/// Where and why a fast path stopped.
pub(crate) struct Stop<S> {
    /// The last converged state.
    pub last: S,
    /// Why it could not take the next step.
    pub reason: String,
}

/// A part snapping: its state at the fold on the old branch and on the new one.
#[derive(Debug, Clone)]
pub(crate) struct PartSnap<S> {
    pub before: S,
    pub after: S,
}

/// A part's states at the points asked and its snaps on the way, or the part-frame x and
/// reason of a failure.
pub(crate) type Walked<S> = Result<(Vec<S>, Vec<PartSnap<S>>), (f64, String)>;

/// How a device point is made of an upper state (at x) and a lower one (at -x).
pub(crate) type Combine<S, P> = fn(f64, &S, &S) -> P;

/// How far a snapped state must lie from the fold (scaled, um) to be another branch.
const MIN_SNAP_DISTANCE_UM: f64 = 1e-4;
/// How far beyond a located fold the part is released, um.
const RELEASE_BEYOND_UM: f64 = 1e-7;
/// Snaps on one walk at most.
const MAX_SNAPS: usize = 64;

/// From `from`, the part's state at `x` on its branch of minima, snapping where the
/// branch ends when `snaps` is given (each snap pushed onto it), or failing there when
/// it is not. An error carries the part-frame x and the reason.
pub(crate) fn follow<M: BranchModel + ?Sized>(
    m: &M,
    from: &M::State,
    x: f64,
    mut snaps: Option<&mut Vec<PartSnap<M::State>>>,
) -> Result<M::State, (f64, String)> {
    let mut cur = from.clone();
    for _ in 0..=MAX_SNAPS {
        let stop = match m.march_fast(&cur, x) {
            Ok(s) => return Ok(s),
            Err(stop) => stop,
        };
        let last = stop.last;
        let start = Pt {
            u: M::unknowns(&last),
            x: M::x_of(&last),
        };
        match fold::follow_branch(m, &start, x) {
            Ok(BranchEnd::Reached(p)) => return m.state_at(&p.u, p.x).map_err(|r| (p.x, r)),
            Ok(BranchEnd::Ends { at, tangent }) => {
                let what = if tangent[tangent.len() - 1].abs() < 1e-3 {
                    "its branch of minima ends at a fold"
                } else {
                    "its branch of minima loses stability at a branch point"
                };
                let Some(list) = snaps.as_deref_mut() else {
                    return Err((
                        at.x,
                        format!("{what} at x = {:+.6} um: the part snaps here", at.x),
                    ));
                };
                let before = m.state_at(&at.u, at.x).map_err(|r| (at.x, r))?;
                let dir = if x >= at.x { 1.0 } else { -1.0 };
                let after = snap_destination(m, &at, &tangent, dir)
                    .map_err(|r| (at.x, format!("{what}: {r}")))?;
                list.push(PartSnap {
                    before,
                    after: after.clone(),
                });
                cur = after;
            }
            Err(r) => return Err((M::x_of(&last), format!("{}; {r}", stop.reason))),
        }
    }
    Err((
        M::x_of(&cur),
        format!("the part snaps more than {MAX_SNAPS} times on the way"),
    ))
}

/// The minimum a part falls into at the fold `at` (path tangent `tangent`, scaled),
/// travelling in direction `dir`: released just beyond the fold, a little way along the
/// snapping direction (the downhill side), let descend, then converged at the fold's own x.
fn snap_destination<M: BranchModel + ?Sized>(
    m: &M,
    at: &Pt,
    tangent: &[f64],
    dir: f64,
) -> Result<M::State, String> {
    let n = m.dim();
    let w = m.weights();
    let xr = at.x + dir * RELEASE_BEYOND_UM * (1.0 + at.x.abs());
    let mut last_err = String::from("no other minimum");
    // How far along the snapping direction to start, um (scaled): far enough for the
    // energy's fall to stand above rounding, near enough to stay in the fold's valley.
    for kick in [0.02, 0.1, 0.004, 0.5] {
        let side = |s: f64| -> Vec<f64> {
            at.u.iter()
                .zip(&w)
                .zip(tangent)
                .map(|((u, w), t)| u + s * kick * t / w)
                .collect()
        };
        let (a, b) = (side(1.0), side(-1.0));
        let start = if m.energy_at(&a, xr) <= m.energy_at(&b, xr) {
            a
        } else {
            b
        };
        let u = match fold::descend(m, &start, xr, 0.5) {
            Ok(u) => u,
            Err(e) => {
                last_err = e;
                continue;
            }
        };
        let dist = u
            .iter()
            .zip(&at.u)
            .zip(&w)
            .fold(0.0f64, |d, ((a, b), w)| d.max((w * (a - b)).abs()));
        if dist < MIN_SNAP_DISTANCE_UM {
            last_err = "the descent returns to the fold".into();
            continue;
        }
        let Some((u, ev)) = fold::stationary_at(m, &u, at.x) else {
            last_err = format!("the snapped state does not converge at x = {:+.6} um", at.x);
            continue;
        };
        if !fold::is_minimum(&ev, n) {
            last_err = format!(
                "the state it snaps to at x = {:+.6} um is not a minimum",
                at.x
            );
            continue;
        }
        return m.state_at(&u, at.x);
    }
    Err(format!(
        "it has no other minimum to snap to at x = {:+.6} um ({last_err})",
        at.x
    ))
}

/// Visits `xs` (monotone in the direction of travel) from `start`, snapping through folds:
/// the state at each and every snap on the way.
pub(crate) fn walk<M: BranchModel + ?Sized>(
    m: &M,
    start: &M::State,
    xs: &[f64],
) -> Walked<M::State> {
    let (states, snaps, failed) = walk_as_far(m, start, xs, None);
    match failed {
        Some(e) => Err(e),
        None => Ok((states, snaps)),
    }
}

/// A walk as far as it went: its states, its snaps, and where and why it failed.
type AsFar<S> = (Vec<S>, Vec<PartSnap<S>>, Option<(f64, String)>);

/// [`walk`], as far as it goes: the states up to the failure, the snaps, and the
/// failure's part-frame x and reason. `marks`, when given, gets how many snaps came on
/// the way to each state.
fn walk_as_far<M: BranchModel + ?Sized>(
    m: &M,
    start: &M::State,
    xs: &[f64],
    mut marks: Option<&mut Vec<usize>>,
) -> AsFar<M::State> {
    let mut states = Vec::with_capacity(xs.len());
    let mut snaps = Vec::new();
    let mut cur = start.clone();
    for &x in xs {
        if M::x_of(&cur) != x {
            match follow(m, &cur, x, Some(&mut snaps)) {
                Ok(s) => cur = s,
                Err(e) => return (states, snaps, Some(e)),
            }
        }
        states.push(cur.clone());
        if let Some(marks) = marks.as_deref_mut() {
            marks.push(snaps.len());
        }
    }
    (states, snaps, None)
}

/// A walk out from one state over points in the direction of travel, kept with what a
/// walk over a first part of those points needs: how many snaps came before each point,
/// and where it failed (its states stop there).
#[derive(Debug, Clone)]
struct SideWalk<S> {
    /// The points, in the order of travel.
    xs: Vec<f64>,
    /// The state at each point up to the failure (all of them when none).
    states: Vec<S>,
    /// The snaps on the way, in order.
    snaps: Vec<PartSnap<S>>,
    /// `marks[k]`: how many of `snaps` came on the way to `xs[k]`.
    marks: Vec<usize>,
    /// The part-frame x and reason of the failure at `xs[states.len()]`.
    failed: Option<(f64, String)>,
}

impl<S: Clone> SideWalk<S> {
    fn solve<M: BranchModel<State = S> + ?Sized>(m: &M, start: &S, xs: &[f64]) -> SideWalk<S> {
        let mut marks = Vec::with_capacity(xs.len());
        let (states, snaps, failed) = walk_as_far(m, start, xs, Some(&mut marks));
        SideWalk {
            xs: xs.to_vec(),
            states,
            snaps,
            marks,
            failed,
        }
    }

    /// The walk over `xs` (the same order of travel), when `xs` are this walk's first
    /// points, bit for bit: its states and snaps, or its failure (a walk is solved point
    /// after point, so the first points' walk is this one's beginning). `None` otherwise.
    fn first(&self, xs: &[f64]) -> Option<Walked<S>> {
        let n = xs.len();
        let same = n <= self.xs.len()
            && xs
                .iter()
                .zip(&self.xs)
                .all(|(p, q)| p.to_bits() == q.to_bits());
        if !same {
            return None;
        }
        if n > self.states.len() {
            return self.failed.clone().map(Err);
        }
        let snaps = n.checked_sub(1).map_or(0, |k| self.marks[k]);
        Some(Ok((
            self.states[..n].to_vec(),
            self.snaps[..snaps].to_vec(),
        )))
    }
}

/// The indices of `xs` (any order) on each side of rest, each in its order of travel:
/// out from 0 towards the negative end, and towards the positive end (0 itself there).
fn sides(xs: &[f64]) -> [Vec<usize>; 2] {
    let mut order: Vec<usize> = (0..xs.len()).collect();
    order.sort_by(|&i, &j| xs[i].total_cmp(&xs[j]));
    let split = order.partition_point(|&i| xs[i] < 0.0);
    let pos = order.split_off(split);
    order.reverse();
    [order, pos]
}

/// A part's loading path at `xs` (any order), each side of rest walked by `side` (its
/// index, 0 for the negative side, and its points in the order of travel): the negative
/// side first, the positive one (0 itself there) only when the negative one did not
/// fail. States come back in the order of `xs`; snaps of both sides in increasing x.
/// `None` when `side` gives none.
fn by_sides<M: BranchModel + ?Sized>(
    xs: &[f64],
    mut side: impl FnMut(usize, &[f64]) -> Option<Walked<M::State>>,
) -> Option<Walked<M::State>> {
    let sides = sides(xs);
    let points = |k: usize| -> Vec<f64> { sides[k].iter().map(|&i| xs[i]).collect() };
    let mut out: Vec<Option<M::State>> = vec![None; xs.len()];
    let mut snaps = Vec::new();
    for (k, indices) in sides.iter().enumerate() {
        let (states, s) = match side(k, &points(k))? {
            Ok(w) => w,
            Err(e) => return Some(Err(e)),
        };
        for (&i, st) in indices.iter().zip(states) {
            out[i] = Some(st);
        }
        snaps.extend(s);
    }
    snaps.sort_by(|a, b| M::x_of(&a.before).total_cmp(&M::x_of(&b.before)));
    Some(Ok((
        out.into_iter()
            .map(|s| s.expect("every index solved"))
            .collect(),
        snaps,
    )))
}

/// A part's loading path at `xs` (any order): out from rest on each side. States come back
/// in the order of `xs`; snaps of both sides in increasing x.
pub(crate) fn part_loading<M: BranchModel + ?Sized>(m: &M, xs: &[f64]) -> Walked<M::State> {
    let rest = m.rest_state().map_err(|r| (0.0, r))?;
    by_sides::<M>(xs, |_, points| Some(walk(m, &rest, points))).expect("every side walked")
}

/// A part's loading walks over a grid, kept so that the loading path at any grid that is
/// this one's first points on each side of rest (bit for bit) is taken from them
/// ([`PartWalks::loading`]): the same states, snaps and failures as [`part_loading`]
/// solves, without solving them again.
#[derive(Debug, Clone)]
pub(crate) struct PartWalks<S> {
    walks: Result<[SideWalk<S>; 2], (f64, String)>,
}

impl<S: Clone> PartWalks<S> {
    /// Both sides' walks at `xs` (any order), each as far as it goes.
    pub fn solve<M: BranchModel<State = S> + ?Sized>(m: &M, xs: &[f64]) -> PartWalks<S> {
        let walks = m.rest_state().map_err(|r| (0.0, r)).map(|rest| {
            // Both sides, the positive one also where the negative one fails: a grid with
            // fewer points on the negative side may not reach that failure.
            sides(xs).map(|side| {
                let points: Vec<f64> = side.iter().map(|&i| xs[i]).collect();
                SideWalk::solve(m, &rest, &points)
            })
        });
        PartWalks { walks }
    }

    /// [`part_loading`] at `xs`, when each side of `xs` is the first points of the same
    /// side of these walks; `None` otherwise.
    pub fn loading<M: BranchModel<State = S> + ?Sized>(&self, xs: &[f64]) -> Option<Walked<S>> {
        let walks = match &self.walks {
            Ok(w) => w,
            Err(e) => return Some(Err(e.clone())),
        };
        by_sides::<M>(xs, |k, points| walks[k].first(points))
    }
}

/// The device's two parts and how their states make a whole-device point.
pub(crate) struct Halves<'a, M: BranchModel, P> {
    pub upper: &'a M,
    pub lower: &'a M,
    /// The whole device at x from the upper state (at x) and the lower one (at -x).
    pub combine: Combine<M::State, P>,
}

impl<M: BranchModel + PartialEq, P: CurvePoint> Halves<'_, M, P> {
    /// Both parts' loading paths at `xs`: the upper part at x, the lower at -x (one
    /// continuation when the lower part is the upper one mirrored). `lower`: the lower
    /// part's loading walk at -xs, already solved ([`Halves::loading_sharing`]).
    fn loading_states(
        &self,
        xs: &[f64],
        lower: Option<Walked<M::State>>,
    ) -> Result<PartPaths<M::State>, SolveError> {
        let neg: Vec<f64> = xs.iter().map(|x| -x).collect();
        if self.upper == self.lower {
            let mut both = xs.to_vec();
            both.extend_from_slice(&neg);
            let (mut all, snaps) = part_loading(self.upper, &both).map_err(|(x, r)| {
                let r = format!(
                    "{r} (the lower part, its mirror, fails likewise at x = {:+.6} um)",
                    -x
                );
                part_error(PartName::Upper, (x, r))
            })?;
            let lo = all.split_off(xs.len());
            Ok(PartPaths {
                upper: all,
                lower: lo,
                upper_snaps: snaps.clone(),
                lower_snaps: snaps,
            })
        } else {
            let (up, us) =
                part_loading(self.upper, xs).map_err(|e| part_error(PartName::Upper, e))?;
            let (lo, ls) = match lower {
                Some(walked) => walked,
                None => part_loading(self.lower, &neg),
            }
            .map_err(|e| part_error(PartName::Lower, e))?;
            Ok(PartPaths {
                upper: up,
                lower: lo,
                upper_snaps: us,
                lower_snaps: ls,
            })
        }
    }

    /// The lower part's loading walks at `-xs` (what [`Halves::loading_sharing`] takes):
    /// the same for every device of the same lower part, and for every grid whose points
    /// on each side of 0 are the first of these.
    pub fn lower_loading(&self, xs: &[f64]) -> PartWalks<M::State> {
        let neg: Vec<f64> = xs.iter().map(|x| -x).collect();
        PartWalks::solve(self.lower, &neg)
    }

    /// [`Halves::loading`] with the lower part's walk at `-xs` taken from `lower`, when
    /// `-xs` are its first points on each side (else `None`): `lower` must be
    /// [`Halves::lower_loading`] on a device whose lower part is this one's (the caller
    /// checks), and the walk taken is then the one `loading` would solve. Not used when
    /// the lower part is the upper one mirrored (one continuation solves both).
    pub fn loading_sharing(
        &self,
        xs: &[f64],
        lower: &PartWalks<M::State>,
    ) -> Option<Result<SolvedPath<P>, SolveError>> {
        let neg: Vec<f64> = xs.iter().map(|x| -x).collect();
        let walked = lower.loading::<M>(&neg)?;
        Some(self.loading_given(xs, Some(walked)))
    }

    /// The loading path at `xs` (any order).
    pub fn loading(&self, xs: &[f64]) -> Result<SolvedPath<P>, SolveError> {
        self.loading_given(xs, None)
    }

    fn loading_given(
        &self,
        xs: &[f64],
        lower: Option<Walked<M::State>>,
    ) -> Result<SolvedPath<P>, SolveError> {
        for &x in xs {
            check_finite(x)?;
        }
        let pp = self.loading_states(xs, lower)?;
        let points: Vec<P> = xs
            .iter()
            .zip(pp.upper.iter().zip(&pp.lower))
            .map(|(&x, (u, l))| (self.combine)(x, u, l))
            .collect();
        if pp.upper_snaps.is_empty() && pp.lower_snaps.is_empty() {
            return Ok(SolvedPath {
                points,
                snaps: Vec::new(),
            });
        }
        let (lo, hi) = xs
            .iter()
            .fold((0.0f64, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
        let mut snaps = Vec::new();
        for (part, list) in [
            (PartName::Upper, &pp.upper_snaps),
            (PartName::Lower, &pp.lower_snaps),
        ] {
            for s in list {
                let xp = M::x_of(&s.before);
                let x = if part == PartName::Upper { xp } else { -xp };
                if x < lo || x > hi || x == 0.0 {
                    continue; // beyond what was asked (a mirrored part's other side)
                }
                snaps.push(self.device_snap(part, x, s, PathKind::Loading, None)?);
            }
        }
        snaps.sort_by(|a, b| a.x_um.total_cmp(&b.x_um));
        Ok(SolvedPath { points, snaps })
    }

    /// The whole device at a part's snap: the other part's state at that x on its own
    /// loading path (or, on the return path, continued from `other_from`).
    fn device_snap(
        &self,
        part: PartName,
        x: f64,
        s: &PartSnap<M::State>,
        path: PathKind,
        other_from: Option<&M::State>,
    ) -> Result<Snap<P>, SolveError> {
        let (other, ox, oname) = match part {
            PartName::Upper => (self.lower, -x, PartName::Lower),
            PartName::Lower => (self.upper, x, PartName::Upper),
        };
        let o = match other_from {
            Some(from) => follow(other, from, ox, Some(&mut Vec::new())),
            None => {
                let rest = other
                    .rest_state()
                    .map_err(|r| part_error(oname, (0.0, r)))?;
                walk(other, &rest, &[ox]).map(|(mut v, _)| v.remove(0))
            }
        }
        .map_err(|e| part_error(oname, e))?;
        let (b, a) = match part {
            PartName::Upper => (
                (self.combine)(x, &s.before, &o),
                (self.combine)(x, &s.after, &o),
            ),
            PartName::Lower => (
                (self.combine)(x, &o, &s.before),
                (self.combine)(x, &o, &s.after),
            ),
        };
        Ok(Snap {
            part,
            x_um: x,
            path,
            before: b,
            after: a,
        })
    }

    /// The return path at `xs` (any order), in from `from_low_um` (< 0) and `from_high_um`
    /// (> 0): between each start and 0, each part walked inward from its loading state at
    /// the start; beyond a start, the loading path.
    pub fn returning(
        &self,
        xs: &[f64],
        (from_low_um, from_high_um): (f64, f64),
    ) -> Result<SolvedPath<P>, SolveError> {
        for &x in xs.iter().chain([&from_low_um, &from_high_um]) {
            check_finite(x)?;
        }
        // The loading path at the points beyond the starts and at the starts themselves.
        let mut lx: Vec<f64> = xs
            .iter()
            .copied()
            .filter(|&x| x > from_high_um || x < from_low_um)
            .collect();
        let n_beyond = lx.len();
        lx.push(from_low_um);
        lx.push(from_high_um);
        let mut pp = self.loading_states(&lx, None)?;
        let starts = [
            (pp.upper[n_beyond].clone(), pp.lower[n_beyond].clone()),
            (
                pp.upper[n_beyond + 1].clone(),
                pp.lower[n_beyond + 1].clone(),
            ),
        ];
        pp.upper.truncate(n_beyond);
        pp.lower.truncate(n_beyond);
        let mut beyond = pp.upper.into_iter().zip(pp.lower);
        let mut points: Vec<Option<P>> = vec![None; xs.len()];
        for (i, &x) in xs.iter().enumerate() {
            if x > from_high_um || x < from_low_um {
                let (u, l) = beyond.next().expect("one loading state per point beyond");
                points[i] = Some((self.combine)(x, &u, &l));
            }
        }
        self.inward(xs, (from_low_um, from_high_um), points, &starts)
    }

    /// [`Halves::returning`] after the loading path: `upper[i]` and `lower[i]` are the
    /// parts' loading states at `xs[i]` (the lower one at -xs[i]), so that the loading path
    /// is not solved again. Beyond a start the return path is those states; each start is
    /// reached from the loading state at the nearest point of `xs` between it and 0 (from
    /// rest when there is none).
    pub fn returning_after(
        &self,
        xs: &[f64],
        (from_low_um, from_high_um): (f64, f64),
        upper: &[M::State],
        lower: &[M::State],
    ) -> Result<SolvedPath<P>, SolveError> {
        for &x in xs.iter().chain([&from_low_um, &from_high_um]) {
            check_finite(x)?;
        }
        if upper.len() != xs.len() || lower.len() != xs.len() {
            return Err(SolveError {
                x_um: 0.0,
                part: PartName::Upper,
                reason: "the loading path given does not match the points asked".into(),
            });
        }
        let mut points: Vec<Option<P>> = vec![None; xs.len()];
        for (i, &x) in xs.iter().enumerate() {
            if x > from_high_um || x < from_low_um {
                points[i] = Some((self.combine)(x, &upper[i], &lower[i]));
            }
        }
        let mut starts = Vec::with_capacity(2);
        for start in [from_low_um, from_high_um] {
            // The point of `xs` nearest the start on its side of 0, not beyond it.
            let inner = (0..xs.len())
                .filter(|&i| {
                    let x = xs[i];
                    if start >= 0.0 {
                        x >= 0.0 && x <= start
                    } else {
                        x <= 0.0 && x >= start
                    }
                })
                .max_by(|&i, &j| xs[i].abs().total_cmp(&xs[j].abs()));
            let reach = |m: &M, from: Option<&M::State>, x: f64, name: PartName| {
                let from = match from {
                    Some(s) => s.clone(),
                    None => m.rest_state().map_err(|r| part_error(name, (0.0, r)))?,
                };
                follow(m, &from, x, Some(&mut Vec::new())).map_err(|e| part_error(name, e))
            };
            let u = reach(self.upper, inner.map(|i| &upper[i]), start, PartName::Upper)?;
            let l = reach(
                self.lower,
                inner.map(|i| &lower[i]),
                -start,
                PartName::Lower,
            )?;
            starts.push((u, l));
        }
        self.inward(xs, (from_low_um, from_high_um), points, &starts)
    }

    /// The return path between each start and 0: each part walked inward from its state
    /// at the start (`starts`: below center, then above), on to center; `points` has the
    /// points beyond the starts already.
    fn inward(
        &self,
        xs: &[f64],
        (from_low_um, from_high_um): (f64, f64),
        mut points: Vec<Option<P>>,
        starts: &[(M::State, M::State)],
    ) -> Result<SolvedPath<P>, SolveError> {
        let mut snaps = Vec::new();
        for (side, (start_u, start_l)) in starts.iter().enumerate() {
            // Inward: from the start towards 0, the points of this side in that order.
            let mut idx: Vec<usize> = (0..xs.len())
                .filter(|&i| {
                    let x = xs[i];
                    if side == 1 {
                        x >= 0.0 && x <= from_high_um
                    } else {
                        x < 0.0 && x >= from_low_um
                    }
                })
                .collect();
            idx.sort_by(|&i, &j| xs[i].abs().total_cmp(&xs[j].abs()).reverse());
            let mut ux: Vec<f64> = idx.iter().map(|&i| xs[i]).collect();
            // On to center (its state unused), so that a snap between the innermost point
            // asked and center is seen.
            if ux.last().is_some_and(|&x| x != 0.0) {
                ux.push(0.0);
            }
            let lxs: Vec<f64> = ux.iter().map(|x| -x).collect();
            let (us, usn) =
                walk(self.upper, start_u, &ux).map_err(|e| part_error(PartName::Upper, e))?;
            let (ls, lsn) =
                walk(self.lower, start_l, &lxs).map_err(|e| part_error(PartName::Lower, e))?;
            for ((&i, u), l) in idx.iter().zip(&us).zip(&ls) {
                points[i] = Some((self.combine)(xs[i], u, l));
            }
            for (part, list) in [(PartName::Upper, usn), (PartName::Lower, lsn)] {
                for s in &list {
                    let xp = M::x_of(&s.before);
                    let x = if part == PartName::Upper { xp } else { -xp };
                    let other_from = match part {
                        PartName::Upper => start_l,
                        PartName::Lower => start_u,
                    };
                    snaps.push(self.device_snap(part, x, s, PathKind::Return, Some(other_from))?);
                }
            }
        }
        snaps.sort_by(|a, b| a.x_um.total_cmp(&b.x_um));
        Ok(SolvedPath {
            points: points
                .into_iter()
                .map(|p| p.expect("every index solved"))
                .collect(),
            snaps,
        })
    }
}

struct PartPaths<S> {
    upper: Vec<S>,
    lower: Vec<S>,
    upper_snaps: Vec<PartSnap<S>>,
    lower_snaps: Vec<PartSnap<S>>,
}

/// One branch of the whole device's equilibria at fixed x: each part on one stretch of
/// one of its equilibrium curves (between two changes of stability, so a graph over x).
#[derive(Debug, Clone, PartialEq)]
pub struct BranchCurve<P> {
    /// `U<i>L<j>`: the upper part's stretch i and the lower part's stretch j, numbered
    /// along each part's curves in the order they were traced (the branch through the
    /// as-fabricated state first).
    pub label: String,
    /// Whether both parts are at a minimum over their unknowns (a state the device can
    /// hold under displacement control).
    pub stable: bool,
    /// The whole device at the displacements asked that the branch reaches, increasing.
    pub points: Vec<P>,
}

/// A stretch of one part's equilibrium curve with one stability.
struct Stretch {
    pts: Vec<Pt>,
    stable: bool,
    lo: f64,
    hi: f64,
}

/// Most arclength steps per direction when a part's curve is traced for `--path all`.
const MAX_TRACE_STEPS: usize = 20_000;

impl<M: BranchModel + PartialEq, P: CurvePoint> Halves<'_, M, P> {
    /// Every branch of equilibria at `xs` (increasing): the curves through the
    /// as-fabricated state and through every state a part snaps to on the loading path
    /// and, given the outer stable states `starts`, on the return path.
    pub fn branches(
        &self,
        xs: &[f64],
        starts: Option<(f64, f64)>,
    ) -> Result<Vec<BranchCurve<P>>, SolveError> {
        for &x in xs {
            check_finite(x)?;
        }
        let (lo, hi) = xs
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            });
        if xs.is_empty() {
            return Ok(Vec::new());
        }
        let mut per_part = Vec::new();
        for (part, m, sign) in [
            (PartName::Upper, self.upper, 1.0),
            (PartName::Lower, self.lower, -1.0),
        ] {
            let range = if sign > 0.0 { (lo, hi) } else { (-hi, -lo) };
            let stretches = part_stretches(m, range, starts.map(|(d, u)| (sign * d, sign * u)))
                .map_err(|e| part_error(part, e))?;
            per_part.push(stretches);
        }
        let (ups, los) = (&per_part[0], &per_part[1]);
        let mut out = Vec::new();
        for (i, su) in ups.iter().enumerate() {
            for (j, sl) in los.iter().enumerate() {
                // The upper part at x, the lower at -x.
                let (a, b) = (su.lo.max(-sl.hi), su.hi.min(-sl.lo));
                if a > b {
                    continue;
                }
                let mut points = Vec::new();
                for &x in xs.iter().filter(|&&x| x >= a && x <= b) {
                    let (Some(u), Some(l)) =
                        (state_on(self.upper, su, x), state_on(self.lower, sl, -x))
                    else {
                        continue;
                    };
                    points.push((self.combine)(x, &u, &l));
                }
                if !points.is_empty() {
                    out.push(BranchCurve {
                        label: format!("U{i}L{j}"),
                        stable: su.stable && sl.stable,
                        points,
                    });
                }
            }
        }
        Ok(out)
    }
}

/// The state of a part at `x` on a stretch (Newton at fixed x from the stretch's
/// interpolated point); `None` where it does not converge (at a stretch's very end).
fn state_on<M: BranchModel + ?Sized>(m: &M, s: &Stretch, x: f64) -> Option<M::State> {
    let k = s.pts.partition_point(|p| p.x < x);
    let guess: Vec<f64> = match (k.checked_sub(1).and_then(|i| s.pts.get(i)), s.pts.get(k)) {
        (Some(a), Some(b)) if b.x > a.x => {
            let f = (x - a.x) / (b.x - a.x);
            a.u.iter().zip(&b.u).map(|(p, q)| p + f * (q - p)).collect()
        }
        (Some(a), _) => a.u.clone(),
        (_, Some(b)) => b.u.clone(),
        _ => return None,
    };
    let (u, ev) = fold::stationary_at(m, &guess, x)?;
    (fold::is_minimum(&ev, m.dim()) == s.stable).then_some(())?;
    m.state_at(&u, x).ok()
}

/// A part's equilibrium curves over `range` (part frame), cut into stretches of one
/// stability, each sorted by x: the curve through rest and through every state the part
/// snaps to on its loading path (and, from `starts`, its return path).
fn part_stretches<M: BranchModel + ?Sized>(
    m: &M,
    range: (f64, f64),
    starts: Option<(f64, f64)>,
) -> Result<Vec<Stretch>, (f64, String)> {
    let rest = m.rest_state().map_err(|r| (0.0, r))?;
    let mut seeds = vec![rest.clone()];
    let grid: Vec<f64> = [range.0, range.1]
        .into_iter()
        .filter(|x| *x != 0.0)
        .collect();
    let (_, snaps) = part_loading(m, &grid)?;
    seeds.extend(snaps.into_iter().map(|s| s.after));
    if let Some((d, u)) = starts {
        let (at, _) = part_loading(m, &[d, u])?;
        for st in &at {
            let (_, sn) = walk(m, st, &[0.0])?;
            seeds.extend(sn.into_iter().map(|s| s.after));
        }
    }
    let w = m.weights();
    let margin = 1.0;
    let mut curves: Vec<Vec<fold::TracedPoint>> = Vec::new();
    for seed in seeds {
        let p = Pt {
            u: M::unknowns(&seed),
            x: M::x_of(&seed),
        };
        // A seed on a curve already traced starts no new one: it lies (to 0.02 um,
        // scaled) on the chord between two consecutive traced points that straddle its x.
        let known = curves.iter().any(|c| {
            c.windows(2).any(|ab| {
                let (a, b) = (&ab[0].pt, &ab[1].pt);
                let (l, h) = (a.x.min(b.x), a.x.max(b.x));
                if p.x < l || p.x > h {
                    return false;
                }
                let f = if h > l {
                    (p.x - a.x) / (b.x - a.x)
                } else {
                    0.0
                };
                a.u.iter()
                    .zip(&b.u)
                    .zip(&p.u)
                    .zip(&w)
                    .all(|(((ua, ub), up), w)| (w * (ua + f * (ub - ua) - up)).abs() < 0.02)
            })
        });
        if known {
            continue;
        }
        let c = fold::trace_branch(m, &p, (range.0 - margin, range.1 + margin), MAX_TRACE_STEPS)
            .map_err(|r| (p.x, r))?;
        curves.push(c);
    }
    let mut out = Vec::new();
    for c in curves {
        let mut cur: Vec<fold::TracedPoint> = Vec::new();
        for tp in c {
            if let Some(last) = cur.last() {
                if last.stable != tp.stable {
                    out.push(stretch_of(std::mem::take(&mut cur)));
                }
            }
            cur.push(tp);
        }
        if !cur.is_empty() {
            out.push(stretch_of(cur));
        }
    }
    Ok(out)
}

fn stretch_of(tps: Vec<fold::TracedPoint>) -> Stretch {
    let stable = tps[0].stable;
    let mut pts: Vec<Pt> = tps.into_iter().map(|t| t.pt).collect();
    pts.sort_by(|a, b| a.x.total_cmp(&b.x));
    Stretch {
        lo: pts[0].x,
        hi: pts[pts.len() - 1].x,
        pts,
        stable,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fold::tests::{Cusp, CuspLike};

    /// A part with one unknown and the cusp's energy, E = u^4/4 - u^2/2 - x u: at rest in
    /// its left minimum (u = -1 at x = 0), it snaps to the right one at the fold
    /// x = +0.3849 on its way up and never on its way down; it has no states beyond
    /// `reach`.
    struct Toy {
        reach: (f64, f64),
    }

    #[derive(Debug, Clone)]
    struct ToyState {
        u: f64,
        x: f64,
    }

    /// The cusp's energy.
    impl CuspLike for Toy {}

    impl BranchModel for Toy {
        type State = ToyState;
        fn rest_state(&self) -> Result<ToyState, String> {
            Ok(ToyState { u: -1.0, x: 0.0 })
        }
        fn x_of(s: &ToyState) -> f64 {
            s.x
        }
        fn unknowns(s: &ToyState) -> Vec<f64> {
            vec![s.u]
        }
        /// Newton from the state before, if it stays on a branch of minima (else the
        /// continuation in `follow` takes over, or the point is beyond reach).
        fn march_fast(&self, from: &ToyState, x: f64) -> Result<ToyState, Stop<ToyState>> {
            let stop = |reason: &str| Stop {
                last: from.clone(),
                reason: reason.into(),
            };
            if x < self.reach.0 || x > self.reach.1 {
                return Err(stop("beyond the toy's reach"));
            }
            let mut u = from.u;
            for _ in 0..50 {
                let k = 3.0 * u * u - 1.0;
                if k <= 0.1 {
                    return Err(stop("near a fold"));
                }
                let step = (u * u * u - u - x) / k;
                u -= step;
                if step.abs() < 1e-15 {
                    break;
                }
            }
            // The same branch: no crossing of the fold's u = -1/sqrt 3.
            let fold_u = -3f64.sqrt().recip();
            if (u - fold_u).signum() != (from.u - fold_u).signum() {
                return Err(stop("left its branch"));
            }
            Ok(ToyState { u, x })
        }
        fn state_at(&self, u: &[f64], x: f64) -> Result<ToyState, String> {
            if x < self.reach.0 || x > self.reach.1 {
                return Err(format!("no state at x = {x:+.6} um"));
            }
            Ok(ToyState { u: u[0], x })
        }
        fn force_un(s: &ToyState) -> f64 {
            -s.u
        }
        fn stiffness_un_per_um(s: &ToyState) -> f64 {
            3.0 * s.u * s.u - 1.0
        }
        fn energy_pj(s: &ToyState) -> f64 {
            Cusp.energy_at(&[s.u], s.x)
        }
    }

    /// Grid points k / 16 for k in lo..=hi: a narrower grid is a wider one's first
    /// points on each side of rest, bit for bit.
    fn grid(lo: i32, hi: i32) -> Vec<f64> {
        (lo..=hi).map(|k| f64::from(k) / 16.0).collect()
    }

    /// A walk's states and snaps as (x, u) pairs, or its failure.
    type Plain = Result<(Vec<(f64, f64)>, Vec<(f64, f64, f64)>), (f64, String)>;

    fn plain(w: Walked<ToyState>) -> Plain {
        w.map(|(states, snaps)| {
            (
                states.iter().map(|s| (s.x, s.u)).collect(),
                snaps
                    .iter()
                    .map(|s| (s.before.x, s.before.u, s.after.u))
                    .collect(),
            )
        })
    }

    #[test]
    fn a_wide_walk_that_fails_gives_each_first_points_walk_its_own_answer() {
        // Out of reach above +0.7 and below -0.9: the wide walk fails on both sides.
        let toy = Toy { reach: (-0.9, 0.7) };
        let walks = PartWalks::solve(&toy, &grid(-16, 16));
        let cases = [
            // (grid, snaps, fails at)
            ((-14, 8), 1, None),          // within reach, past the fold at +0.385
            ((-8, 4), 0, None),           // short of the fold
            ((-14, 16), 1, Some(0.75)),   // beyond reach above, not below
            ((-16, 4), 0, Some(-0.9375)), // beyond reach below
            ((-16, 16), 0, Some(-0.9375)), // both: the negative side's, walked first
        ];
        for ((lo, hi), snaps, fails_at) in cases {
            let xs = grid(lo, hi);
            let alone = plain(part_loading(&toy, &xs));
            let taken = walks
                .loading::<Toy>(&xs)
                .unwrap_or_else(|| panic!("({lo}, {hi}) / 16: not taken from the wide walk"));
            assert_eq!(plain(taken), alone, "({lo}, {hi}) / 16");
            match (&alone, fails_at) {
                (Ok((states, s)), None) => {
                    assert_eq!(states.len(), xs.len(), "({lo}, {hi}) / 16");
                    assert_eq!(s.len(), snaps, "({lo}, {hi}) / 16: snaps");
                }
                (Err((x, _)), Some(at)) => assert_eq!(*x, at, "({lo}, {hi}) / 16: fails at"),
                (got, want) => panic!("({lo}, {hi}) / 16: {got:?}, expected a failure at {want:?}"),
            }
        }
        // A grid that is not the first points (another step): not taken.
        let xs: Vec<f64> = (-8..=8).map(|k| f64::from(k) / 10.0).collect();
        assert!(walks.loading::<Toy>(&xs).is_none());
    }
}
