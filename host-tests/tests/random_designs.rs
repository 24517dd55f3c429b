//! Property tests over random valid designs near the paper's: whatever the solver reports
//! as an equilibrium is a zero of the force, with the stability the slope of the force
//! gives, and the equilibria alternate stable / unstable, but for a snap through which the
//! force changes sign (a point of no return that is no equilibrium) between two of them.

use dttm_tables::analysis::{analyse, Stability};
use dttm_tables::design::Design;
use dttm_tables::model::Device;
use proptest::prelude::*;

fn design() -> impl Strategy<Value = Design> {
    (
        (2.5f64..5.0, 1.5f64..4.0, 200.0f64..300.0, 15.0f64..25.0),
        (1.0f64..12.0, 1.0f64..1.4, 0.85f64..1.15, 150.0f64..170.0),
        (any::<bool>(), -0.4f64..0.4, 0.05f64..0.15),
    )
        .prop_map(|((t1, t2, lc, ls), (a, wc, ws, e), (asym, dt1, etch))| {
            let mut d = Design::paper_2009();
            d.youngs_modulus_gpa = e;
            d.over_etch_um = etch;
            for g in [&mut d.upper, &mut d.lower] {
                g.theta1o_deg = t1;
                g.theta2o_deg = t2;
                g.lc_um = lc;
                g.ls_um = ls;
                g.a_um = a;
                g.wc_um = wc;
                g.ws_um = ws;
            }
            if asym {
                d.lower_is_mirror = false;
                d.lower.theta1o_deg += dt1;
            }
            d.validate().expect("strategy makes valid designs");
            d
        })
}

/// A design whose part snaps under displacement control (once refused with "the branch of
/// minima is lost") is answered: its snaps are located on both paths, and it is tristable.
#[test]
fn a_part_that_snaps_is_followed_through_its_snap() {
    let mut d = Design::paper_2009();
    for g in [&mut d.upper, &mut d.lower] {
        g.lc_um = 200.0;
        g.theta1o_deg = 2.5;
        g.theta2o_deg = 1.5;
        g.ls_um = 24.85;
        g.a_um = 1.0;
        g.wc_um = 1.0;
        g.ws_um = 0.85;
    }
    d.over_etch_um = 0.05;
    d.youngs_modulus_gpa = 150.0;
    let a = analyse(&Device::new(&d)).unwrap();
    let t = a.tristable.expect("tristable");
    use dttm_tables::path::PathKind;
    let on = |k: PathKind| a.snaps.iter().filter(|s| s.path == k).count();
    assert_eq!(on(PathKind::Loading), 2, "{:?}", a.snaps);
    assert_eq!(on(PathKind::Return), 2, "{:?}", a.snaps);
    for s in &a.snaps {
        assert!(s.x_um.abs() > 1.0 && s.x_um.abs() < t.up_um, "{s:?}");
        assert!(s.energy_released_pj > 0.0, "{s:?}");
    }
    assert!(
        (t.return_unstable_high_um - t.unstable_high_um).abs() > 0.5,
        "{t:?}"
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]
    #[test]
    fn equilibria_are_zeros_with_the_stability_dfdx_gives(d in design()) {
        let dev = Device::new(&d);
        // Every design in this box is answered: a part that snaps is followed through its
        // snap; a failure is a bug.
        let a = analyse(&dev).map_err(|e| TestCaseError::fail(e.to_string()))?;
        prop_assert!(!a.equilibria.is_empty());
        for w in a.equilibria.windows(2) {
            let through_snap = a.snaps.iter().any(|s| {
                s.path == dttm_tables::path::PathKind::Loading
                    && s.crosses_zero()
                    && s.x_um > w[0].x_um
                    && s.x_um < w[1].x_um
            });
            prop_assert!(
                (w[0].kind != w[1].kind) != through_snap,
                "neighbours {:?} and {:?} (snaps {:?})",
                w[0],
                w[1],
                a.snaps
            );
        }
        for e in &a.equilibria {
            let h = 1e-3;
            let p = dev.solve(&[e.x_um - h, e.x_um, e.x_um + h]).map_err(|e| TestCaseError::fail(e.to_string()))?;
            prop_assert!(p[1].force_un.abs() < 1e-6, "F = {} uN at reported equilibrium {} um", p[1].force_un, e.x_um);
            let slope = (p[2].force_un - p[0].force_un) / (2.0 * h);
            let expect = if slope > 0.0 { Stability::Stable } else { Stability::Unstable };
            prop_assert_eq!(e.kind, expect, "at {} um the slope is {}", e.x_um, slope);
            prop_assert!(p[1].min_hessian_eig() > 0.0);
        }
        if let Some(t) = a.tristable {
            prop_assert!(t.down_um < t.unstable_low_um && t.unstable_low_um < t.center_um);
            prop_assert!(t.center_um < t.unstable_high_um && t.unstable_high_um < t.up_um);
            prop_assert!(t.max_center_high.force_un > 0.0 && t.min_low_center.force_un < 0.0);
        }
    }
}
