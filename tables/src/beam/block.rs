//! The block Cholesky of a chain's tangent: block tridiagonal with 3x3 blocks (one per
//! node), factored and solved in O(nodes), with the smallest pivot over its diagonal
//! entry as the margin of stability.
//!
//! Written here rather than taken from nalgebra: nalgebra's dense Cholesky of the same
//! tangent (about 75 unknowns, O(n^3) against this O(nodes)) in Newton's loop made the
//! paper device's 601-point beam curve 5.1-5.7 times slower (53-58 ms -> 271-330 ms,
//! `cargo bench -p dttm-tables --bench beam`, 2026-12-17, back to back on a loaded
//! machine). The arclength continuation's dense LU and Cholesky are nalgebra's
//! (`crate::fold`).

// The 3x3 and 6x6 matrix code reads best with indices.
#![allow(clippy::needless_range_loop)]

use super::element::{Assembly, Block};

/// The tangent of the free degrees of freedom (nodes 1.., the tip's prescribed ones
/// replaced by identity rows), block tridiagonal with 3x3 blocks.
pub(super) struct System {
    diag: Vec<Block>,
    off: Vec<Block>,
    free_tip: [bool; 3],
}

impl System {
    pub(super) fn new(a: &Assembly, free_tip: [bool; 3]) -> System {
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

    pub(super) fn clear_prescribed(&self, rhs: &mut [[f64; 3]]) {
        let m = rhs.len() - 1;
        for (q, &f) in self.free_tip.iter().enumerate() {
            if !f {
                rhs[m][q] = 0.0;
            }
        }
    }

    /// The column of the full tangent belonging to the tip's vertical displacement,
    /// restricted to the free unknowns, and its diagonal entry.
    pub(super) fn control_column(&self, a: &Assembly) -> (Vec<[f64; 3]>, f64) {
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
    pub(super) fn factor(&self) -> Result<Factor, usize> {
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

pub(super) struct Factor {
    chol: Vec<Block>,
    w: Vec<Block>,
    pub(super) min_pivot_ratio: f64,
}

impl Factor {
    pub(super) fn solve(&self, mut r: Vec<[f64; 3]>) -> Vec<[f64; 3]> {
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
