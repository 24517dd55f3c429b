//! The whole device as two parts of the half model, whichever model solves a part: the
//! one home of what the PRBM ([`crate::model::Device`]) and the beam model
//! ([`crate::beam::BeamDevice`]) share. Both are a [`TwoPart`] (of
//! [`crate::model::Part`]s or of [`crate::beam::BeamPart`]s), and their points are
//! [`TwoPartPoint`]s (of the parts' states).
//!
//! The upper part is solved at the shuttle displacement x, the lower part in its mirrored
//! frame at -x: the device's force is twice (upper minus lower) of the half model, its
//! stiffness and energy twice the sum. Paths, snaps and branches come from
//! [`crate::path`].

use crate::design::{Design, ModelKind};
use crate::path::{follow, BranchCurve, BranchModel, Halves, SolvedPath};
use crate::solver::{check_finite, linspace, part_error, CurvePoint, PartName, SolveError};

/// The walk of both models' fast paths from `from_x` to `x`: steps of at most
/// `max_step_um`, a step's length doubled (up to `max_step_um`) after it is taken and
/// halved after it is refused, until a refused step is no longer than `min_step_um`.
/// `step(target)` tries the step from the last point taken (which the caller keeps) to
/// `target` and gives its point, or why it is refused; the walk gives the last step's
/// point at `x`, or the target and reason of the step it gave up at.
pub(crate) fn halving_walk<T, W>(
    from_x: f64,
    x: f64,
    max_step_um: f64,
    min_step_um: f64,
    mut step: impl FnMut(f64) -> Result<T, W>,
) -> Result<T, (f64, W)> {
    let (mut at, mut h) = (from_x, max_step_um);
    loop {
        let remaining = x - at;
        let target = if remaining.abs() <= h {
            x
        } else {
            at + h * remaining.signum()
        };
        match step(target) {
            Ok(point) => {
                if target == x {
                    return Ok(point);
                }
                at = target;
                h = (h * 2.0).min(max_step_um);
            }
            Err(_) if h > min_step_um => h *= 0.5,
            Err(why) => return Err((target, why)),
        }
    }
}

/// A part of the half model, whichever model solves it: [`crate::model::Part`] or
/// [`crate::beam::BeamPart`].
pub trait DevicePart {
    /// A converged state of the part at one displacement ([`crate::model::PartState`],
    /// [`crate::beam::ChainState`]).
    type State: Clone;
}

/// A part as the device solves it: the model it belongs to and what the path walker
/// solves of it (the part itself, or its finite-element chain).
pub(crate) trait HalfPart: DevicePart {
    /// What the path walker solves.
    type Branch: BranchModel<State = Self::State> + PartialEq;
    /// The model the part belongs to.
    const KIND: ModelKind;
    /// The part as the path walker sees it.
    fn branch(&self) -> &Self::Branch;
}

/// The whole device: two halves, each of an upper and a lower part.
///
/// The lower part is evaluated in its mirrored frame: `E_B(x) = E_A'(-x)` and
/// `F_B(x) = -F_A'(-x)`, where A' is a part with the lower geometry.
#[derive(Debug, Clone, PartialEq)]
pub struct TwoPart<M> {
    /// The design it came from.
    pub design: Design,
    /// Part A.
    pub upper: M,
    /// Part B in its mirrored frame.
    pub lower: M,
}

/// The whole device at one displacement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwoPartPoint<S> {
    /// Shuttle displacement, um (positive upwards).
    pub x_um: f64,
    /// Whole-device force needed to hold the shuttle there, uN (twice the half model's).
    pub force_un: f64,
    /// Whole-device stiffness dF/dx, uN/um.
    pub stiffness_un_per_um: f64,
    /// Whole-device energy, pJ.
    pub energy_pj: f64,
    /// Upper part state (one half), at x.
    pub upper: S,
    /// Lower part state in its mirrored frame (one half), at -x.
    pub lower: S,
}

impl<S: Clone> TwoPartPoint<S> {
    /// Both parts of one half at `x` (the lower one solved at -x), as the whole device.
    fn combine<B: BranchModel<State = S>>(x: f64, u: &S, l: &S) -> TwoPartPoint<S> {
        TwoPartPoint {
            x_um: x,
            force_un: 2.0 * (B::force_un(u) - B::force_un(l)),
            stiffness_un_per_um: 2.0 * (B::stiffness_un_per_um(u) + B::stiffness_un_per_um(l)),
            energy_pj: 2.0 * (B::energy_pj(u) + B::energy_pj(l)),
            upper: u.clone(),
            lower: l.clone(),
        }
    }
}

impl<S: Clone> CurvePoint for TwoPartPoint<S> {
    fn x_um(&self) -> f64 {
        self.x_um
    }
    fn force_un(&self) -> f64 {
        self.force_un
    }
    fn stiffness_un_per_um(&self) -> f64 {
        self.stiffness_un_per_um
    }
    fn energy_pj(&self) -> f64 {
        self.energy_pj
    }
}

// The bound names the crate's own solver traits: a caller needs only the devices
// (`model::Device`, `beam::BeamDevice`), whose parts implement them.
#[allow(private_bounds)]
impl<M: HalfPart> TwoPart<M> {
    /// The two parts as the path walker takes them (and how their states combine).
    pub(crate) fn halves(&self) -> Halves<'_, M::Branch, TwoPartPoint<M::State>> {
        Halves {
            upper: self.upper.branch(),
            lower: self.lower.branch(),
            combine: TwoPartPoint::combine::<M::Branch>,
        }
    }

    /// The whole device at each of the displacements `xs` (in any order), on the loading
    /// path: out from the as-fabricated state at x = 0, each part snapping where its
    /// branch of minima ends ([`crate::path`]).
    pub fn solve(&self, xs: &[f64]) -> Result<Vec<TwoPartPoint<M::State>>, SolveError> {
        Ok(self.loading_path(xs)?.points)
    }

    /// The loading path at `xs` (any order) and every snap on it.
    pub fn loading_path(
        &self,
        xs: &[f64],
    ) -> Result<SolvedPath<TwoPartPoint<M::State>>, SolveError> {
        self.halves().loading(xs)
    }

    /// The return path at `xs` (any order): in from `from_um.0` (below center) and
    /// `from_um.1` (above), the outer stable states, each part starting on its loading
    /// branch there; beyond them the loading path.
    pub fn return_path(
        &self,
        xs: &[f64],
        from_um: (f64, f64),
    ) -> Result<SolvedPath<TwoPartPoint<M::State>>, SolveError> {
        self.halves().returning(xs, from_um)
    }

    /// [`TwoPart::return_path`] continuing `loading`, the loading path this device solved
    /// at the same `xs`: its points beyond the starts are the return path's there, and
    /// each start is reached from the nearest of its points, so the loading path is not
    /// solved again.
    pub fn return_path_after(
        &self,
        loading: &SolvedPath<TwoPartPoint<M::State>>,
        xs: &[f64],
        from_um: (f64, f64),
    ) -> Result<SolvedPath<TwoPartPoint<M::State>>, SolveError> {
        let (upper, lower): (Vec<M::State>, Vec<M::State>) = loading
            .points
            .iter()
            .map(|p| (p.upper.clone(), p.lower.clone()))
            .unzip();
        self.halves().returning_after(xs, from_um, &upper, &lower)
    }

    /// Every branch of equilibria at `xs` (increasing), stable or not
    /// ([`crate::path::BranchCurve`]); `starts`: the outer stable states, whose return
    /// paths' snaps may lead to further branches.
    pub fn branches(
        &self,
        xs: &[f64],
        starts: Option<(f64, f64)>,
    ) -> Result<Vec<BranchCurve<TwoPartPoint<M::State>>>, SolveError> {
        self.halves().branches(xs, starts)
    }

    /// The whole device at `x`, continued from a converged point `from` on the same
    /// branches (the fast path, then the arclength continuation where it stops): cheap
    /// when `x` is near `from`. An error when a part's branch ends on the way.
    pub fn solve_from(
        &self,
        from: &TwoPartPoint<M::State>,
        x: f64,
    ) -> Result<TwoPartPoint<M::State>, SolveError> {
        check_finite(x)?;
        let u = follow(self.upper.branch(), &from.upper, x, None)
            .map_err(|e| part_error(PartName::Upper, e))?;
        let l = follow(self.lower.branch(), &from.lower, -x, None)
            .map_err(|e| part_error(PartName::Lower, e))?;
        Ok(TwoPartPoint::combine::<M::Branch>(x, &u, &l))
    }

    /// The whole device at one displacement.
    pub fn at(&self, x: f64) -> Result<TwoPartPoint<M::State>, SolveError> {
        Ok(self.solve(&[x])?.swap_remove(0))
    }

    /// `n` evenly spaced points from `from` to `to` inclusive.
    pub fn curve(
        &self,
        from: f64,
        to: f64,
        n: usize,
    ) -> Result<Vec<TwoPartPoint<M::State>>, SolveError> {
        self.solve(&linspace(from, to, n))
    }
}
