//! dttm-core's build-time table of the paper device against the solver it came from.

use dttm_core::devices::PAPER_2009;
use dttm_core::table::{State, TableError};
use dttm_tables::analysis::analyse;
use dttm_tables::design::Design;
use dttm_tables::model::{linspace, Device};

/// Points per table interval in the dense comparison.
const DENSE: usize = 40;

fn solver() -> Device {
    Device::new(&Design::paper_2009())
}

#[test]
fn table_belongs_to_the_paper_design() {
    let d = Design::paper_2009();
    assert_eq!(PAPER_2009.name, d.name);
    assert_eq!(PAPER_2009.fingerprint, d.fingerprint());
    assert!(
        PAPER_2009.force.size_bytes() <= 2048,
        "{} bytes",
        PAPER_2009.force.size_bytes()
    );
    println!(
        "paper-2009 table: {} bytes, {} intervals",
        PAPER_2009.force.size_bytes(),
        PAPER_2009.force.coeffs.len()
    );
}

#[test]
fn force_agrees_with_the_solver_within_a_tenth_of_a_percent_of_the_peak() {
    let t = &PAPER_2009.force;
    let n = t.coeffs.len() * DENSE + 1;
    let xs = linspace(f64::from(t.x_min_um), f64::from(t.x_max_um()), n);
    let pts = solver().solve(&xs).unwrap();
    let peak = pts.iter().map(|p| p.force_un.abs()).fold(0.0, f64::max);
    let limit = 1e-3 * peak;
    let mut worst = (0.0, 0.0, 0.0, 0.0);
    for p in &pts {
        let f = f64::from(
            t.force_un(p.x_um as f32)
                .unwrap_or_else(|e| panic!("no table value at x = {} um: {e}", p.x_um)),
        );
        let err = (f - p.force_un).abs();
        if err > worst.0 {
            worst = (err, p.x_um, f, p.force_un);
        }
    }
    println!(
        "{} points: worst |table - solver| = {:.4e} uN at x = {:.4} um ({:.4} % of the peak {:.3} uN); table {} bytes",
        pts.len(),
        worst.0,
        worst.1,
        100.0 * worst.0 / peak,
        peak,
        t.size_bytes()
    );
    assert!(
        worst.0 <= limit,
        "table and solver differ by {:.4e} uN (limit {:.4e}) at x = {:.6} um: table {:.6} uN, solver {:.6} uN",
        worst.0,
        limit,
        worst.1,
        worst.2,
        worst.3
    );
}

#[test]
fn energy_and_stiffness_agree_with_the_solver() {
    let t = &PAPER_2009.force;
    let xs = linspace(
        f64::from(t.x_min_um),
        f64::from(t.x_max_um()),
        t.coeffs.len() * 8 + 1,
    );
    let pts = solver().solve(&xs).unwrap();
    let e_peak = pts.iter().map(|p| p.energy_pj.abs()).fold(0.0, f64::max);
    let k_peak = pts
        .iter()
        .map(|p| p.stiffness_un_per_um.abs())
        .fold(0.0, f64::max);
    for p in &pts {
        let x = p.x_um as f32;
        let e = f64::from(t.energy_pj(x).unwrap());
        assert!(
            (e - p.energy_pj).abs() <= 1e-3 * e_peak,
            "energy differs at x = {} um: table {e} pJ, solver {} pJ",
            p.x_um,
            p.energy_pj
        );
        let k = f64::from(t.stiffness_un_per_um(x).unwrap());
        assert!(
            (k - p.stiffness_un_per_um).abs() <= 0.02 * k_peak,
            "stiffness differs at x = {} um: table {k} uN/um, solver {} uN/um",
            p.x_um,
            p.stiffness_un_per_um
        );
    }
}

#[test]
fn table_energy_derivative_is_its_force() {
    let t = &PAPER_2009.force;
    let h = 1e-2_f32;
    let mut x = t.x_min_um + 0.05;
    while x < t.x_max_um() - 0.05 {
        let de = (t.energy_pj(x + h).unwrap() - t.energy_pj(x - h).unwrap()) / (2.0 * h);
        let f = t.force_un(x).unwrap();
        assert!(
            (de - f).abs() < 0.05,
            "at x = {x} um: dE/dx = {de} uN, F = {f} uN"
        );
        x += 0.173;
    }
}

#[test]
fn metadata_matches_a_fresh_analysis() {
    let a = analyse(&solver()).unwrap();
    let tri = a.tristable.unwrap();
    let eq = &PAPER_2009.equilibria;
    let pairs = [
        (eq.down_um, tri.down_um),
        (eq.unstable_low_um, tri.unstable_low_um),
        (eq.center_um, tri.center_um),
        (eq.unstable_high_um, tri.unstable_high_um),
        (eq.up_um, tri.up_um),
    ];
    for (table, solver) in pairs {
        assert!(
            (f64::from(table) - solver).abs() < 1e-5,
            "table {table} vs solver {solver}"
        );
    }
    for w in tri.transitions() {
        let (from, to) = (w.from, w.to);
        let tw = PAPER_2009.window(from, to).unwrap();
        for (a, b) in [
            (tw.force_min_un, w.force_min_un()),
            (tw.force_max_un, w.force_max_un()),
        ] {
            match (a, b) {
                (Some(a), Some(b)) => {
                    assert!((f64::from(a) - b).abs() < 1e-4, "{from}->{to}: {a} vs {b}")
                }
                (None, None) => {}
                other => panic!("{from}->{to}: boundedness differs: {other:?}"),
            }
        }
    }
    // The table's force vanishes at every equilibrium (to its own accuracy).
    for x in [
        eq.down_um,
        eq.unstable_low_um,
        eq.center_um,
        eq.unstable_high_um,
        eq.up_um,
    ] {
        let f = PAPER_2009.force.force_un(x).unwrap();
        assert!(
            f.abs() < 0.02,
            "table force {f} uN at equilibrium x = {x} um"
        );
    }
}

#[test]
fn classification_uses_the_unstable_equilibria_as_basin_edges() {
    let eq = PAPER_2009.equilibria;
    assert_eq!(PAPER_2009.classify(eq.down_um), Ok(State::Down));
    assert_eq!(
        PAPER_2009.classify(eq.unstable_low_um - 1e-3),
        Ok(State::Down)
    );
    assert_eq!(
        PAPER_2009.classify(eq.unstable_low_um + 1e-3),
        Ok(State::Center)
    );
    assert_eq!(
        PAPER_2009.classify(eq.unstable_high_um - 1e-3),
        Ok(State::Center)
    );
    assert_eq!(
        PAPER_2009.classify(eq.unstable_high_um + 1e-3),
        Ok(State::Up)
    );
    assert_eq!(PAPER_2009.classify(f32::INFINITY), Ok(State::Up));
    assert_eq!(PAPER_2009.classify(f32::NEG_INFINITY), Ok(State::Down));
    assert_eq!(PAPER_2009.classify(f32::NAN), Err(TableError::NotFinite));
}

#[test]
fn lookups_outside_the_range_or_nan_are_errors() {
    let t = &PAPER_2009.force;
    assert_eq!(t.force_un(f32::NAN), Err(TableError::NotFinite));
    assert_eq!(t.force_un(t.x_min_um - 0.01), Err(TableError::BelowRange));
    assert_eq!(t.force_un(t.x_max_um() + 0.01), Err(TableError::AboveRange));
    assert_eq!(t.force_un(f32::INFINITY), Err(TableError::AboveRange));
    assert_eq!(t.force_un(f32::NEG_INFINITY), Err(TableError::BelowRange));
    assert!(t.force_un(t.x_min_um).is_ok());
    assert!(t.force_un(t.x_max_um()).is_ok());
    assert_eq!(t.energy_pj(f32::NAN), Err(TableError::NotFinite));
    assert_eq!(t.stiffness_un_per_um(f32::MAX), Err(TableError::AboveRange));
}
