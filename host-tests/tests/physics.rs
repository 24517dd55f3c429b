//! The model against the paper (table 4, section 5) and against independent computation.

use dttm_host_tests::paper_with_frame_arm;
use dttm_tables::analysis::{analyse, Stability};
use dttm_tables::design::Design;
use dttm_tables::model::{linspace, Device, Part};

fn paper() -> Device {
    Device::new(&Design::paper_2009())
}

#[test]
fn table_4_stable_positions() {
    // Paper, table 4: predicted 0, +21.1, -21.1 um (measured 0, +19.6, -19.7 um).
    let t = analyse(&paper()).unwrap().tristable.expect("tristable");
    println!(
        "ours: down {:.4}, center {:.4}, up {:.4} um",
        t.down_um, t.center_um, t.up_um
    );
    assert!(t.center_um.abs() < 0.2);
    assert!((t.up_um - 21.1).abs() < 0.2, "up at {} um", t.up_um);
    assert!((t.down_um + 21.1).abs() < 0.2, "down at {} um", t.down_um);
}

#[test]
fn agrees_with_the_independent_implementation_quoted_in_the_design_notes() {
    // docs/model.md: stable about +/-20.96, unstable about +/-9.54 um, whole-device
    // peak about 35.1 uN near +/-4.75 um.
    let a = analyse(&paper()).unwrap();
    let t = a.tristable.unwrap();
    assert!(
        (t.up_um - 20.96).abs() < 0.02 && (t.down_um + 20.96).abs() < 0.02,
        "{t:?}"
    );
    assert!(
        (t.unstable_high_um - 9.54).abs() < 0.02 && (t.unstable_low_um + 9.54).abs() < 0.02,
        "{t:?}"
    );
    let peak = t.max_center_high;
    assert!((peak.force_un - 35.1).abs() < 0.1, "peak {peak:?}");
    assert!((peak.x_um - 4.75).abs() < 0.15, "peak {peak:?}");
    assert!((t.min_low_center.force_un + peak.force_un).abs() < 1e-6);
}

#[test]
fn force_is_the_derivative_of_energy_and_stiffness_that_of_force() {
    let d = paper();
    let h = 1e-4;
    for x in linspace(-29.0, 29.0, 59) {
        let p = d.solve(&[x - h, x, x + h]).unwrap();
        let de = (p[2].energy_pj - p[0].energy_pj) / (2.0 * h);
        assert!(
            (de - p[1].force_un).abs() < 1e-4,
            "x = {x} um: dE/dx = {de}, F = {}",
            p[1].force_un
        );
        let df = (p[2].force_un - p[0].force_un) / (2.0 * h);
        assert!(
            (df - p[1].stiffness_un_per_um).abs() < 1e-3 * (1.0 + df.abs()),
            "x = {x} um: dF/dx = {df}, stiffness = {}",
            p[1].stiffness_un_per_um
        );
    }
}

/// Gradient and Hessian of a part's energy in its angles by finite differences of the
/// energy alone: an independent check of the solver's minimum.
fn fd_gradient_hessian(part: &Part, th: [f64; 2], x: f64) -> ([f64; 2], [[f64; 2]; 2]) {
    let h = 1e-5;
    let e = |a: f64, b: f64| part.energy([th[0] + a, th[1] + b], x);
    let g = [
        (e(h, 0.0) - e(-h, 0.0)) / (2.0 * h),
        (e(0.0, h) - e(0.0, -h)) / (2.0 * h),
    ];
    let e0 = e(0.0, 0.0);
    let h00 = (e(h, 0.0) - 2.0 * e0 + e(-h, 0.0)) / (h * h);
    let h11 = (e(0.0, h) - 2.0 * e0 + e(0.0, -h)) / (h * h);
    let h01 = (e(h, h) - e(h, -h) - e(-h, h) + e(-h, -h)) / (4.0 * h * h);
    (g, [[h00, h01], [h01, h11]])
}

#[test]
fn every_point_is_a_minimum_with_a_positive_definite_hessian() {
    let d = paper();
    for p in d.curve(-30.0, 30.0, 241).unwrap() {
        for (part, state, x) in [(&d.upper, &p.upper, p.x_um), (&d.lower, &p.lower, -p.x_um)] {
            assert!(
                state.min_hessian_eig > 0.0,
                "x = {} um: eigenvalue {}",
                p.x_um,
                state.min_hessian_eig
            );
            let (g, h) = fd_gradient_hessian(part, state.theta, x);
            let scale = part.k1.max(part.k3);
            assert!(
                g[0].abs() < 1e-5 * scale && g[1].abs() < 1e-5 * scale,
                "x = {} um: gradient {g:?}",
                p.x_um
            );
            let det = h[0][0] * h[1][1] - h[0][1] * h[1][0];
            assert!(
                h[0][0] > 0.0 && det > 0.0,
                "x = {} um: finite-difference Hessian {h:?} is not positive definite",
                p.x_um
            );
        }
    }
}

#[test]
fn equilibria_are_zeros_with_the_stability_the_slope_gives() {
    let d = paper();
    let a = analyse(&d).unwrap();
    assert_eq!(a.equilibria.len(), 5);
    for e in &a.equilibria {
        let p = d.solve(&[e.x_um - 1e-3, e.x_um, e.x_um + 1e-3]).unwrap();
        assert!(
            p[1].force_un.abs() < 1e-6,
            "F = {} uN at equilibrium {} um",
            p[1].force_un,
            e.x_um
        );
        let slope = p[2].force_un - p[0].force_un;
        let expect = if slope > 0.0 {
            Stability::Stable
        } else {
            Stability::Unstable
        };
        assert_eq!(e.kind, expect, "at {} um", e.x_um);
    }
}

#[test]
fn positions_do_not_depend_on_youngs_modulus_and_forces_scale_with_it() {
    let base = analyse(&paper()).unwrap().tristable.unwrap();
    let mut d = Design::paper_2009();
    d.youngs_modulus_gpa *= 1.1;
    let t = analyse(&Device::new(&d)).unwrap().tristable.unwrap();
    assert!(
        (t.up_um - base.up_um).abs() < 1e-6
            && (t.unstable_low_um - base.unstable_low_um).abs() < 1e-6
    );
    let ratio = t.max_center_high.force_un / base.max_center_high.force_un;
    assert!((ratio - 1.1).abs() < 1e-6, "force ratio {ratio}");
}

#[test]
fn an_explicit_mirror_lower_part_equals_the_default() {
    let mut d = Design::paper_2009();
    d.lower_is_mirror = false;
    let a = paper().curve(-25.0, 25.0, 51).unwrap();
    let b = Device::new(&d).curve(-25.0, 25.0, 51).unwrap();
    for (p, q) in a.iter().zip(&b) {
        assert!((p.force_un - q.force_un).abs() < 1e-9, "x = {}", p.x_um);
    }
}

#[test]
fn a_non_symmetric_design_has_non_symmetric_positions() {
    let mut d = Design::paper_2009();
    d.lower_is_mirror = false;
    d.lower.theta1o_deg = 4.2;
    let t = analyse(&Device::new(&d))
        .unwrap()
        .tristable
        .expect("still tristable");
    assert!((t.up_um + t.down_um).abs() > 0.1, "{t:?}");
}

#[test]
fn a_soft_frame_makes_the_device_monostable() {
    let a = analyse(&Device::new(&paper_with_frame_arm(20.0))).unwrap();
    assert!(a.tristable.is_none());
    let why = a.not_tristable_because.unwrap();
    assert!(why.contains("monostable"), "{why}");
}
