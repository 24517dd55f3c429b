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

mod block;
mod element;
mod layout;
mod solve;

pub use element::{BeamChain, ChainState, Section, TipSupport};
pub use layout::{member_length_warnings, BeamMesh, BeamPart, PartLayout, MEMBER_LENGTH_TOLERANCE};
pub use solve::MAX_STEP_UM;

use crate::design::{Design, ModelKind};
use crate::device::{DevicePart, HalfPart, TwoPart, TwoPartPoint};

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
