//! One interface over the two models of a device: the paper's pseudo-rigid-body model
//! ([`crate::model::Device`]) and the beam model ([`crate::beam::BeamDevice`]).
//!
//! [`ForceModel`] is what [`crate::analysis`], the table generator and the tools need: the
//! whole-device force, stiffness and energy at a set of displacements on the branch of
//! minima continuous with the as-fabricated state, and a cheap continuation from a
//! solved point. Both models keep the same promise: every point is a converged minimum,
//! or the error says where the model stopped. [`Model`] picks one at run time, from a
//! design's `[model] kind` or from `--model`.

use crate::beam::{BeamDevice, BeamPoint};
use crate::design::Design;
pub use crate::design::ModelKind;
use crate::device::{DevicePart, HalfPart, TwoPart, TwoPartPoint};
use crate::model::{Device, DevicePoint, SharedLower};
use crate::path::{BranchCurve, Snap, SolvedPath};
/// The whole device at one displacement, whichever model solved it ([`crate::solver`]).
pub use crate::solver::CurvePoint;
use crate::solver::{linspace, PartName, SolveError};

/// A model of the whole device: force, stiffness and energy along the displacement.
pub trait ForceModel {
    /// A solved point, carrying what a continuation from it needs.
    type Point: CurvePoint;

    /// The design it models.
    fn design(&self) -> &Design;

    /// Which model it is.
    fn kind(&self) -> ModelKind;

    /// The whole device at each of `xs` (any order), on the loading path: out from the
    /// as-fabricated state at x = 0, each part snapping where its branch of minima ends.
    fn solve(&self, xs: &[f64]) -> Result<Vec<Self::Point>, SolveError> {
        Ok(self.loading_path(xs)?.points)
    }

    /// The loading path at `xs` (any order) and every snap on it ([`crate::path`]).
    fn loading_path(&self, xs: &[f64]) -> Result<SolvedPath<Self::Point>, SolveError>;

    /// The return path at `xs` (any order), in from the outer stable states at
    /// `from_um.0 < 0` and `from_um.1 > 0` (beyond them, the loading path).
    fn return_path(
        &self,
        xs: &[f64],
        from_um: (f64, f64),
    ) -> Result<SolvedPath<Self::Point>, SolveError>;

    /// [`ForceModel::return_path`] continuing `loading`, the loading path this model
    /// solved at the same `xs` (so that it is not solved again): beyond the starts its
    /// points, and each start reached from the nearest of them.
    fn return_path_after(
        &self,
        loading: &SolvedPath<Self::Point>,
        xs: &[f64],
        from_um: (f64, f64),
    ) -> Result<SolvedPath<Self::Point>, SolveError>;

    /// Every branch of equilibria at `xs` (increasing), stable or not
    /// ([`crate::path::BranchCurve`]); `starts`: the outer stable states, whose return
    /// paths' snaps may lead to further branches.
    fn branches(
        &self,
        xs: &[f64],
        starts: Option<(f64, f64)>,
    ) -> Result<Vec<BranchCurve<Self::Point>>, SolveError>;

    /// The whole device at `x`, continued from a point this model solved.
    fn solve_from(&self, from: &Self::Point, x: f64) -> Result<Self::Point, SolveError>;

    /// The whole device at one displacement.
    fn at(&self, x: f64) -> Result<Self::Point, SolveError> {
        let mut v = self.solve(&[x])?;
        Ok(v.remove(0))
    }

    /// `n` evenly spaced points from `from` to `to` inclusive.
    fn curve(&self, from: f64, to: f64, n: usize) -> Result<Vec<Self::Point>, SolveError> {
        self.solve(&linspace(from, to, n))
    }
}

// Both devices, once: the PRBM's and the beam model's are each a `TwoPart` of their parts.
#[allow(private_bounds)]
impl<M: HalfPart> ForceModel for TwoPart<M> {
    type Point = TwoPartPoint<<M as DevicePart>::State>;
    fn design(&self) -> &Design {
        &self.design
    }
    fn kind(&self) -> ModelKind {
        M::KIND
    }
    fn loading_path(&self, xs: &[f64]) -> Result<SolvedPath<Self::Point>, SolveError> {
        TwoPart::loading_path(self, xs)
    }
    fn return_path(
        &self,
        xs: &[f64],
        from_um: (f64, f64),
    ) -> Result<SolvedPath<Self::Point>, SolveError> {
        TwoPart::return_path(self, xs, from_um)
    }
    fn return_path_after(
        &self,
        loading: &SolvedPath<Self::Point>,
        xs: &[f64],
        from_um: (f64, f64),
    ) -> Result<SolvedPath<Self::Point>, SolveError> {
        TwoPart::return_path_after(self, loading, xs, from_um)
    }
    fn branches(
        &self,
        xs: &[f64],
        starts: Option<(f64, f64)>,
    ) -> Result<Vec<BranchCurve<Self::Point>>, SolveError> {
        TwoPart::branches(self, xs, starts)
    }
    fn solve_from(&self, from: &Self::Point, x: f64) -> Result<Self::Point, SolveError> {
        TwoPart::solve_from(self, from, x)
    }
}

/// Either model, chosen at run time.
#[derive(Debug, Clone, PartialEq)]
#[allow(clippy::large_enum_variant)] // one per tool run: size does not matter
pub enum Model {
    /// The paper's pseudo-rigid-body model.
    Prbm(Device),
    /// The co-rotational beam model.
    Beam(BeamDevice),
}

/// A point solved by a [`Model`].
#[derive(Debug, Clone, PartialEq)]
// The PRBM's points, the many (maps, Monte Carlo), stay unboxed: one allocation each
// would cost more than their size; the beam model's are boxed.
#[allow(clippy::large_enum_variant)]
pub enum ModelPoint {
    /// From the PRBM.
    Prbm(DevicePoint),
    /// From the beam model.
    Beam(Box<BeamPoint>),
}

impl Model {
    /// The model that a design's `[model] kind` names.
    pub fn new(design: &Design) -> Model {
        Model::of_kind(design, design.model_kind)
    }

    /// A given model of a design.
    pub fn of_kind(design: &Design, kind: ModelKind) -> Model {
        match kind {
            ModelKind::Prbm => Model::Prbm(Device::new(design)),
            ModelKind::Beam => Model::Beam(BeamDevice::new(design)),
        }
    }

    /// The lower part's constants (bit patterns) when a walk of it can be shared between
    /// devices ([`Model::lower_loading`]): the PRBM's, when its two parts differ.
    pub fn lower_key(&self) -> Option<[u64; 11]> {
        match self {
            Model::Prbm(d) if d.upper.bits() != d.lower.bits() => Some(d.lower.bits()),
            _ => None,
        }
    }

    /// The lower part's loading walks at `-xs`, for [`Model::loading_path_sharing`] on
    /// every device with the same [`Model::lower_key`], at `xs` or at any grid whose
    /// points on each side of 0 are the first of `xs` (`None`: nothing to share).
    pub fn lower_loading(&self, xs: &[f64]) -> Option<SharedLower> {
        match self {
            Model::Prbm(d) => Some(d.lower_loading(xs)),
            Model::Beam(_) => None,
        }
    }

    /// [`ForceModel::loading_path`], the lower part's walk taken from `shared` where it
    /// applies ([`Device::loading_path_sharing`]): the same path.
    pub fn loading_path_sharing(
        &self,
        xs: &[f64],
        shared: Option<&SharedLower>,
    ) -> Result<SolvedPath<ModelPoint>, SolveError> {
        match (self, shared) {
            (Model::Prbm(d), Some(s)) => {
                Ok(map_path(d.loading_path_sharing(xs, s)?, OwnPoint::wrap))
            }
            _ => self.loading_path(xs),
        }
    }

    /// What a person should know about the design under this model (for the beam model,
    /// a `b_um` that disagrees with the geometry).
    pub fn warnings(&self) -> Vec<String> {
        match self {
            Model::Prbm(_) => Vec::new(),
            Model::Beam(b) => b.warnings(),
        }
    }
}

impl CurvePoint for ModelPoint {
    fn x_um(&self) -> f64 {
        match self {
            ModelPoint::Prbm(p) => p.x_um,
            ModelPoint::Beam(p) => p.x_um,
        }
    }
    fn force_un(&self) -> f64 {
        match self {
            ModelPoint::Prbm(p) => p.force_un,
            ModelPoint::Beam(p) => p.force_un,
        }
    }
    fn stiffness_un_per_um(&self) -> f64 {
        match self {
            ModelPoint::Prbm(p) => p.stiffness_un_per_um,
            ModelPoint::Beam(p) => p.stiffness_un_per_um,
        }
    }
    fn energy_pj(&self) -> f64 {
        match self {
            ModelPoint::Prbm(p) => p.energy_pj,
            ModelPoint::Beam(p) => p.energy_pj,
        }
    }
}

/// How a model's own points stand among [`ModelPoint`]s: the one difference between the
/// two arms of every method of [`Model`].
trait OwnPoint: Sized {
    /// The point as a [`ModelPoint`].
    fn wrap(self) -> ModelPoint;
    /// The point, when `p` is this model's.
    fn own(p: &ModelPoint) -> Option<&Self>;
}

impl OwnPoint for DevicePoint {
    fn wrap(self) -> ModelPoint {
        ModelPoint::Prbm(self)
    }
    fn own(p: &ModelPoint) -> Option<&Self> {
        match p {
            ModelPoint::Prbm(p) => Some(p),
            ModelPoint::Beam(_) => None,
        }
    }
}

impl OwnPoint for BeamPoint {
    fn wrap(self) -> ModelPoint {
        ModelPoint::Beam(Box::new(self))
    }
    fn own(p: &ModelPoint) -> Option<&Self> {
        match p {
            ModelPoint::Beam(p) => Some(p),
            ModelPoint::Prbm(_) => None,
        }
    }
}

/// `$body` with `$d` bound to the model's device, whichever it is: each method of
/// [`Model`] is written once, for both.
macro_rules! on_device {
    ($model:expr, $d:ident => $body:expr) => {
        match $model {
            Model::Prbm($d) => $body,
            Model::Beam($d) => $body,
        }
    };
}

/// The refusal to continue a point or path of the other model.
fn other_model(x_um: f64, what: &str) -> SolveError {
    SolveError {
        x_um,
        part: PartName::Upper,
        reason: format!("a {what} of the other model cannot be continued"),
    }
}

impl ForceModel for Model {
    type Point = ModelPoint;
    fn design(&self) -> &Design {
        on_device!(self, d => d.design())
    }
    fn kind(&self) -> ModelKind {
        on_device!(self, d => d.kind())
    }
    fn loading_path(&self, xs: &[f64]) -> Result<SolvedPath<ModelPoint>, SolveError> {
        on_device!(self, d => Ok(map_path(d.loading_path(xs)?, OwnPoint::wrap)))
    }
    fn return_path(
        &self,
        xs: &[f64],
        from_um: (f64, f64),
    ) -> Result<SolvedPath<ModelPoint>, SolveError> {
        on_device!(self, d => Ok(map_path(d.return_path(xs, from_um)?, OwnPoint::wrap)))
    }
    fn return_path_after(
        &self,
        loading: &SolvedPath<ModelPoint>,
        xs: &[f64],
        from_um: (f64, f64),
    ) -> Result<SolvedPath<ModelPoint>, SolveError> {
        on_device!(self, d => {
            let own = unmap_path(loading, OwnPoint::own).ok_or_else(|| other_model(0.0, "path"))?;
            Ok(map_path(d.return_path_after(&own, xs, from_um)?, OwnPoint::wrap))
        })
    }
    fn branches(
        &self,
        xs: &[f64],
        starts: Option<(f64, f64)>,
    ) -> Result<Vec<BranchCurve<ModelPoint>>, SolveError> {
        on_device!(self, d => Ok(d
            .branches(xs, starts)?
            .into_iter()
            .map(|b| BranchCurve {
                label: b.label,
                stable: b.stable,
                points: b.points.into_iter().map(OwnPoint::wrap).collect(),
            })
            .collect()))
    }
    fn solve_from(&self, from: &ModelPoint, x: f64) -> Result<ModelPoint, SolveError> {
        on_device!(self, d => {
            let from = OwnPoint::own(from).ok_or_else(|| other_model(x, "point"))?;
            Ok(d.solve_from(from, x)?.wrap())
        })
    }
}

/// A path of one model's points as a path of [`ModelPoint`]s.
fn map_path<P>(p: SolvedPath<P>, f: impl Fn(P) -> ModelPoint) -> SolvedPath<ModelPoint> {
    SolvedPath {
        points: p.points.into_iter().map(&f).collect(),
        snaps: p
            .snaps
            .into_iter()
            .map(|s| Snap {
                part: s.part,
                x_um: s.x_um,
                path: s.path,
                before: f(s.before),
                after: f(s.after),
            })
            .collect(),
    }
}

/// The points of a path of [`ModelPoint`]s as one model's (`None` when one is the other
/// model's); its snaps are not needed to continue it and are left out.
fn unmap_path<P: Clone>(
    p: &SolvedPath<ModelPoint>,
    f: impl Fn(&ModelPoint) -> Option<&P>,
) -> Option<SolvedPath<P>> {
    Some(SolvedPath {
        points: p
            .points
            .iter()
            .map(|q| f(q).cloned())
            .collect::<Option<Vec<P>>>()?,
        snaps: Vec::new(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_models_through_one_interface() {
        let mut design = Design::paper_2009();
        for kind in [ModelKind::Prbm, ModelKind::Beam] {
            design.model_kind = kind;
            let m = Model::new(&design);
            assert_eq!(m.kind(), kind);
            let p = m.solve(&[-3.0, 3.0]).unwrap();
            assert!((p[0].force_un() + p[1].force_un()).abs() < 1e-7);
            let q = m.solve_from(&p[1], 3.5).unwrap();
            assert!(q.force_un() > 0.0 && q.x_um() == 3.5);
        }
        let other = Model::of_kind(&design, ModelKind::Prbm).at(1.0).unwrap();
        assert!(Model::of_kind(&design, ModelKind::Beam)
            .solve_from(&other, 1.5)
            .is_err());
    }
}
