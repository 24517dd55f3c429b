//! The beam model (`dttm_tables::beam`) against closed forms and published values, its
//! mesh convergence on the paper's device, and the consistency of its force and energy.

use dttm_host_tests::paper_with_frame_arm;
use dttm_tables::beam::{BeamChain, BeamDevice, BeamMesh, BeamPoint, Section, TipSupport};
use dttm_tables::design::Design;
use dttm_tables::model::linspace;

/// A straight cantilever along x, clamped at the origin, its tip's vertical displacement
/// prescribed and its tip otherwise free: the reaction is a vertical end load.
fn cantilever(len: f64, n: usize, section: Section) -> BeamChain {
    let (mut pts, mut secs) = (Vec::new(), Vec::new());
    BeamChain::push_member(&mut pts, &mut secs, [0.0, 0.0], [len, 0.0], n, section);
    BeamChain::new(&pts, &secs, TipSupport::VerticalLoad)
}

#[test]
fn small_deflection_cantilever_matches_p_l3_over_3ei() {
    // The paper's long segment as a cantilever: E = 164 GPa, w = 1.0 um, h = 4.65 um.
    let sec = Section::rectangle(164_000.0, 1.0, 4.65);
    let len = 247.0;
    for n in [1, 4, 16] {
        let c = cantilever(len, n, sec);
        let delta = 1e-3; // um: delta / L = 4e-6, geometric effects ~ 1e-11
        let s = c.march(&c.rest().unwrap(), delta).unwrap();
        let p_exact = 3.0 * sec.ei_un_um2 * delta / len.powi(3);
        let rel = (s.force_un - p_exact) / p_exact;
        println!(
            "{n} elements: P = {:.9e} uN, 3EI d/L^3 = {p_exact:.9e} uN, rel {rel:.2e}",
            s.force_un
        );
        // The cubic element is exact for an end load.
        assert!(rel.abs() < 1e-6, "{n} elements: relative error {rel:e}");
        // And the tip rotation is P L^2 / (2 E I).
        let th = s.displacement.last().unwrap()[2];
        let th_exact = p_exact * len * len / (2.0 * sec.ei_un_um2);
        assert!(
            (th - th_exact).abs() < 1e-6 * th_exact,
            "{th} vs {th_exact}"
        );
    }
}

/// Tip of a cantilever under a vertical end load alpha E I / L^2: (u / L, v / L, rotation).
fn elastica_tip(alpha: f64, n: usize) -> [f64; 3] {
    let len = 100.0;
    // Effectively inextensible, as in the elastica: EA = 1e5 EI / um^2.
    let sec = Section {
        ea_un: 1e9,
        ei_un_um2: 1e4,
    };
    let c = cantilever(len, n, sec);
    let target = alpha * sec.ei_un_um2 / (len * len);
    // March the tip downward until the load passes the target, then Newton on v.
    let mut s = c.rest().unwrap();
    while s.force_un < target {
        let next = s.x_um + 1.0;
        s = c.march(&s, next).unwrap();
    }
    for _ in 0..30 {
        let dv = (target - s.force_un) / s.stiffness_un_per_um;
        if dv.abs() < 1e-12 {
            break;
        }
        let next = s.x_um + dv;
        s = c.march(&s, next).unwrap();
    }
    let tip = s.displacement.last().unwrap();
    [-tip[0] / len, tip[1] / len, tip[2]]
}

#[test]
fn large_deflection_cantilever_matches_the_elastica() {
    // Mattiasson (1981), Int. J. Numer. Meth. Eng. 17, 145-153, table 1 (elliptic
    // integrals; also Bisshopp & Drucker 1945): end load P L^2 / EI against the tip's
    // horizontal and vertical deflection over L and its rotation in rad. The load stays
    // vertical, so the tip moves along +y here (upward load) with the same magnitudes.
    let published = [
        (1.0, [0.05643, 0.30172, 0.46135]),
        (2.0, [0.16064, 0.49346, 0.78175]),
        (5.0, [0.38763, 0.71379, 1.21537]),
        (10.0, [0.55500, 0.81061, 1.43029]),
    ];
    for (alpha, want) in published {
        let got = elastica_tip(alpha, 32);
        println!(
            "PL^2/EI = {alpha}: u/L {:.5} v/L {:.5} rot {:.5} (published {want:?})",
            got[0], got[1], got[2]
        );
        for k in 0..3 {
            assert!(
                (got[k] - want[k]).abs() < 2e-4,
                "PL^2/EI = {alpha}, component {k}: {:.6} against the published {:.5}",
                got[k],
                want[k]
            );
        }
    }
}

/// Zeros of the whole-device force on `[lo, hi]`: sign changes on a grid, refined by
/// Newton with the model's stiffness.
fn zeros(dev: &BeamDevice, lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let pts = dev.solve(&linspace(lo, hi, n)).unwrap();
    let mut out = Vec::new();
    for w in pts.windows(2) {
        if w[0].force_un == 0.0 {
            out.push(w[0].x_um);
            continue;
        }
        if (w[0].force_un > 0.0) == (w[1].force_un > 0.0) {
            continue;
        }
        let mut p: BeamPoint = w[0].clone();
        for _ in 0..40 {
            let dx = -p.force_un / p.stiffness_un_per_um;
            if dx.abs() < 1e-9 {
                break;
            }
            let next = p.x_um + dx;
            p = dev.solve_from(&p, next).unwrap();
        }
        out.push(p.x_um);
    }
    out
}

/// Largest force on `[lo, hi]`, refined where the stiffness vanishes.
fn peak(dev: &BeamDevice, lo: f64, hi: f64) -> (f64, f64) {
    let pts = dev.solve(&linspace(lo, hi, 81)).unwrap();
    let i = (0..pts.len())
        .max_by(|&i, &j| pts[i].force_un.total_cmp(&pts[j].force_un))
        .unwrap();
    let mut p = pts[i].clone();
    for _ in 0..40 {
        // Newton on dF/dx = 0 with a secant second derivative.
        let h = 1e-4;
        let q = dev.solve_from(&p, p.x_um + h).unwrap();
        let curv = (q.stiffness_un_per_um - p.stiffness_un_per_um) / h;
        let dx = -p.stiffness_un_per_um / curv;
        if dx.abs() < 1e-8 {
            break;
        }
        let next = p.x_um + dx.clamp(-0.2, 0.2);
        p = dev.solve_from(&p, next).unwrap();
    }
    (p.x_um, p.force_un)
}

#[test]
fn paper_device_positions_and_peak_force() {
    // The independent beam model quoted in the issue: stable positions about +/-18.1 um,
    // whole-device peak force about 32 uN.
    let dev = BeamDevice::new(&Design::paper_2009());
    let z = zeros(&dev, 0.05, 25.0, 100);
    println!("zeros above 0: {z:?}");
    assert_eq!(z.len(), 2, "{z:?}");
    assert!((z[1] - 18.1).abs() < 0.1, "stable at {} um", z[1]);
    let (x, f) = peak(&dev, 0.5, z[0]);
    println!("peak {f:.4} uN at {x:.4} um");
    assert!((f - 32.0).abs() < 1.0, "peak {f} uN at {x} um");
    // Symmetric: the mirrored lower part gives an odd force.
    let p = dev.solve(&[-11.0, 11.0]).unwrap();
    assert!((p[0].force_un + p[1].force_un).abs() < 1e-7);
}

#[test]
fn doubling_the_elements_moves_equilibria_by_under_0_01_um_and_forces_by_under_0_1_percent() {
    for design in [Design::paper_2009(), paper_with_frame_arm(2.0)] {
        let coarse = BeamDevice::with_mesh(&design, BeamMesh::DEFAULT);
        let fine = BeamDevice::with_mesh(&design, BeamMesh::DEFAULT.refined(2));
        let (zc, zf) = (
            zeros(&coarse, -25.0, 25.0, 101),
            zeros(&fine, -25.0, 25.0, 101),
        );
        println!("a = {}: {zc:?}\n        {zf:?}", design.upper.a_um);
        assert_eq!(zc.len(), zf.len());
        for (a, b) in zc.iter().zip(&zf) {
            assert!((a - b).abs() < 0.01, "equilibrium {a} um against {b} um");
        }
        let (pc, pf) = (
            peak(&coarse, 0.5, zc[zc.len() / 2 + 1]),
            peak(&fine, 0.5, zf[zf.len() / 2 + 1]),
        );
        println!("peaks {pc:?} {pf:?}");
        assert!(
            ((pc.1 - pf.1) / pf.1).abs() < 1e-3,
            "peak {pc:?} against {pf:?}"
        );
        // Pointwise over the curve, against the peak force.
        let xs = linspace(-25.0, 25.0, 51);
        let (c, f) = (coarse.solve(&xs).unwrap(), fine.solve(&xs).unwrap());
        for (p, q) in c.iter().zip(&f) {
            assert!(
                (p.force_un - q.force_un).abs() < 1e-3 * pf.1,
                "x = {} um: {} uN against {} uN",
                p.x_um,
                p.force_un,
                q.force_un
            );
        }
    }
}

#[test]
fn force_is_the_derivative_of_energy_and_stiffness_that_of_force() {
    let dev = BeamDevice::new(&Design::paper_2009());
    let h = 1e-4;
    for x in linspace(-27.0, 27.0, 28) {
        let p = dev.solve(&[x - h, x, x + h]).unwrap();
        let de = (p[2].energy_pj - p[0].energy_pj) / (2.0 * h);
        assert!(
            (de - p[1].force_un).abs() < 1e-5 * (1.0 + p[1].force_un.abs()),
            "x = {x} um: dE/dx = {de}, F = {}",
            p[1].force_un
        );
        let df = (p[2].force_un - p[0].force_un) / (2.0 * h);
        assert!(
            (df - p[1].stiffness_un_per_um).abs() < 1e-4 * (1.0 + df.abs()),
            "x = {x} um: dF/dx = {df}, stiffness = {}",
            p[1].stiffness_un_per_um
        );
    }
}

#[test]
fn every_point_is_a_converged_minimum() {
    let dev = BeamDevice::new(&Design::paper_2009());
    for p in dev.curve(-30.0, 30.0, 61).unwrap() {
        assert!(p.upper.min_pivot_ratio > 0.0 && p.lower.min_pivot_ratio > 0.0);
    }
}

#[test]
fn a_stiff_frame_that_makes_a_part_snap_is_followed_through_the_snap() {
    // With a = 1 um the frame lets the bistable part's long segment take so much
    // compression that its equilibrium path folds near 5.4 um: the branch of minima ends
    // there and the part snaps to the other one (once an error that said where).
    let dev = BeamDevice::new(&paper_with_frame_arm(1.0));
    let path = dev
        .loading_path(&dttm_tables::model::linspace(-10.0, 10.0, 41))
        .unwrap();
    assert_eq!(
        path.snaps.len(),
        2,
        "{:?}",
        path.snaps.iter().map(|s| s.x_um).collect::<Vec<_>>()
    );
    for s in &path.snaps {
        assert!((s.x_um.abs() - 5.4).abs() < 0.1, "snap at {}", s.x_um);
        // The part jumps between two minima at one x: the force jumps, the energy drops.
        assert!(
            (s.before.force_un - s.after.force_un).abs() > 1.0,
            "{}",
            s.x_um
        );
        assert!(s.before.energy_pj > s.after.energy_pj, "{}", s.x_um);
    }
    // Short of it, the curve is the same branch, with a center -> up threshold near 99 uN.
    let pts = dev.curve(0.0, 5.3, 54).unwrap();
    let peak = pts.iter().map(|p| p.force_un).fold(0.0, f64::max);
    assert!(peak > 90.0 && peak < 110.0, "{peak}");
}

#[test]
fn a_non_finite_displacement_is_an_error_that_says_where() {
    let e = BeamDevice::new(&Design::paper_2009())
        .solve(&[1.0, f64::NAN])
        .unwrap_err();
    assert!(e.to_string().contains("NaN"), "{e}");
}
