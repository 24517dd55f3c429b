//! One chain of co-rotational beam elements: its elements, its cross-sections and the
//! support of its tip, and the assembly of its strain energy, internal forces and
//! tangent stiffness (exact derivatives of the energy).

// The 3x3 and 6x6 matrix code reads best with indices.
#![allow(clippy::needless_range_loop)]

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
    pub(super) fn free(self) -> [bool; 3] {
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
    pub(super) nodes: Vec<[f64; 2]>,
    elems: Vec<Element>,
    pub(super) tip: TipSupport,
    /// Length scale for the step checks, um: the shortest element.
    pub(super) min_len: f64,
    /// The largest element axial stiffness EA / L, uN/um (sets the force round-off).
    pub(super) ka_max: f64,
    /// The largest reference coordinate, um.
    pub(super) size: f64,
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

pub(super) type Block = [[f64; 3]; 3];

/// The energy, internal force and tangent stiffness of a whole chain.
pub(super) struct Assembly {
    pub(super) energy: f64,
    pub(super) force: Vec<[f64; 3]>,
    pub(super) diag: Vec<Block>,
    /// off[i] couples node i (rows) with node i + 1 (columns).
    pub(super) off: Vec<Block>,
    /// Largest |axial force| over the elements, uN (the scale of force round-off).
    pub(super) max_axial: f64,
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

    /// Energy, internal forces and (when `tangent`) the tangent stiffness at `d`.
    pub(super) fn assemble(&self, d: &[[f64; 3]], tangent: bool) -> Assembly {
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
}
