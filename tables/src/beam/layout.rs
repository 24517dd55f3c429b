//! Where a part's members lie (figure 4, docs/model.md), the mesh they are divided into,
//! and the part as a beam chain.

use super::element::{BeamChain, Section, TipSupport};
use crate::design::{Design, PartGeometry};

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
