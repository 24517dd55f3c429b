//! Robust tables and calibration across the crates:
//!
//! - `dttm table --robust` emits the robust windows of `dttm variation`'s Monte Carlo
//!   beside the nominal curve, with their provenance in the header;
//! - the simulator's robust table (its own tolerance box, windows in commanded force)
//!   makes dttm-core's open loop plan forces inside every sampled device's windows, and
//!   switches a tolerance-corner device center -> up and center -> down;
//! - closed-loop calibration on a simulated corner device with a sensor offset moves the
//!   classification edges towards the device's true unstable points as its sensor sees
//!   them.

use dttm_core::calibration::Calibration;
use dttm_core::controller::{Controller, ControllerConfig, Mode};
use dttm_core::table::State;
use dttm_firmware_sim::sim::{
    firmware_table_with, robust_spec_for, SimConfig, Simulation, Verdict,
};
use dttm_firmware_sim::variation::{default_tolerances, Variation};
use dttm_tables::design::Design;
use dttm_tables::explore::variation::{run, VariationOptions};

#[test]
fn dttm_table_robust_emits_the_monte_carlo_windows() {
    let args = [
        "dttm",
        "table",
        "--robust",
        "--tol",
        "over_etch_um=0.01",
        "--tol",
        "youngs_modulus_gpa=2",
        "--samples",
        "40",
        "--seed",
        "42",
    ];
    let (mut out, mut err) = (Vec::new(), Vec::new());
    assert_eq!(dttm_tables::cli::run(args, &mut out, &mut err), 0);
    let src = String::from_utf8(out).unwrap();
    assert!(src.contains("    robust_windows: Some(["), "{src}");
    assert!(src.contains("40 samples, seed 42"), "{src}");
    assert!(src.contains("over_etch_um 0.01 um"), "{src}");
    // The same windows as the library's Monte Carlo.
    let mut tol = dttm_tables::explore::variation::Tolerances::default();
    tol.add("over_etch_um", 0.01).unwrap();
    tol.add("youngs_modulus_gpa", 2.0).unwrap();
    let v = run(
        &Design::paper_2009(),
        &tol,
        &VariationOptions {
            samples: 40,
            seed: 42,
            ..VariationOptions::default()
        },
        &|| {},
    )
    .unwrap();
    let uc = *v
        .robust_windows()
        .get(
            dttm_tables::analysis::State::Up,
            dttm_tables::analysis::State::Center,
        )
        .unwrap();
    let lit = format!("Some({:?})", uc.force_min_un.unwrap() as f32);
    let robust_part = &src[src.find("robust_windows: Some").unwrap()..];
    assert!(robust_part.contains(&lit), "{lit} not in {robust_part}");
    // Plain tables carry none.
    let (mut out, mut err) = (Vec::new(), Vec::new());
    assert_eq!(
        dttm_tables::cli::run(["dttm", "table"], &mut out, &mut err),
        0
    );
    assert!(String::from_utf8(out)
        .unwrap()
        .contains("robust_windows: None"));
}

#[test]
fn the_sims_robust_table_plans_inside_every_devices_window_and_switches_the_corners() {
    let nominal = Design::paper_2009();
    let tol = default_tolerances();
    let spec = robust_spec_for(&nominal, tol.clone(), 40, 7).unwrap();
    assert!(spec.windows.tristable >= 40, "{:?}", spec.windows);
    let table = firmware_table_with(&nominal, Some(&spec)).unwrap();
    let robust = table.robust_windows.expect("robust windows");
    let cfg = SimConfig::paper(Mode::OpenLoop);
    let ctrl_cfg = ControllerConfig::default_for(table, cfg.actuator_limits(), Mode::OpenLoop);
    let ctrl = Controller::new(table, ctrl_cfg, State::Center).unwrap();
    for (r, n) in robust.iter().zip(table.windows.iter()) {
        if let Some(f) = ctrl.planned_force_un(r.from, r.to) {
            assert!(
                r.admits(f) && n.admits(f),
                "{f}: robust {r:?} nominal {n:?}"
            );
        }
    }
    // The robust center -> up threshold is above the nominal one (the stiff devices).
    assert!(robust[0].force_min_un.unwrap() > table.windows[0].force_min_un.unwrap());
    for v in [
        Variation::SoftCorner(tol.clone()),
        Variation::StiffCorner(tol),
    ] {
        for target in [State::Up, State::Down] {
            let mut c = SimConfig::paper(Mode::OpenLoop);
            c.firmware = table;
            c.variation = v.clone();
            let mut sim = Simulation::new(c).unwrap();
            let o = sim.switch_to(target);
            assert_eq!(o.verdict, Verdict::Reached, "{v:?} -> {target}: {o:?}");
        }
    }
}

#[test]
fn calibration_moves_the_edges_towards_the_corner_devices_unstable_points() {
    // The soft corner, and a sensor whose offset is drawn within +/-0.4 um: the seed is
    // the first whose offset exceeds 0.25 um in size.
    let mut found = None;
    for seed in 1..200u64 {
        let mut c = SimConfig::paper(Mode::ClosedLoop);
        c.variation = Variation::SoftCorner(default_tolerances());
        c.sensor.offset_max_um = 0.4;
        c.seed = seed;
        let sim = Simulation::new(c).unwrap();
        if sim.sensor().offset_um.abs() > 0.25 {
            found = Some(sim);
            break;
        }
    }
    let mut sim = found.expect("a seed with a large sensor offset");
    let offset = sim.sensor().offset_um;
    let truth = *sim.truth();
    let table = sim.config().firmware;
    let mut cal = Calibration::new(table);
    let outcomes = sim.run_sequence(&[
        State::Up,
        State::Center,
        State::Down,
        State::Center,
        State::Up,
        State::Center,
    ]);
    for o in &outcomes {
        assert_eq!(o.verdict, Verdict::Verified, "{o:?}");
        cal.record(o.to, o.verified_x_um.unwrap()).unwrap();
    }
    let c = cal.equilibria().unwrap();
    // Where the sensor sees the device's unstable points.
    let seen_low = truth.unstable_low_um + offset;
    let seen_high = truth.unstable_high_um + offset;
    let e = table.equilibria;
    let before = (f64::from(e.unstable_low_um) - seen_low).abs()
        + (f64::from(e.unstable_high_um) - seen_high).abs();
    let after = (f64::from(c.equilibria.unstable_low_um) - seen_low).abs()
        + (f64::from(c.equilibria.unstable_high_um) - seen_high).abs();
    assert!(
        after < before,
        "edges {:?} -> {:?}; seen unstable points {seen_low} / {seen_high} (offset {offset})",
        (e.unstable_low_um, e.unstable_high_um),
        (c.equilibria.unstable_low_um, c.equilibria.unstable_high_um)
    );
    eprintln!(
        "sensor offset {offset:+.3} um; u-: table {:.3}, calibrated {:.3}, seen {seen_low:.3}; u+: table {:.3}, calibrated {:.3}, seen {seen_high:.3}",
        e.unstable_low_um, c.equilibria.unstable_low_um, e.unstable_high_um, c.equilibria.unstable_high_um
    );
    eprintln!(
        "center: calibrated {:.3}, seen {:.3}; up: calibrated {:.3}, seen {:.3}",
        c.equilibria.center_um,
        truth.center_um + offset,
        c.equilibria.up_um,
        truth.up_um + offset
    );
    // The stable points found are where the sensor sees them, within the settle
    // dwell's spread (the controller calls a shuttle settled while it still rings
    // within `verify_tolerance_um`).
    assert!((f64::from(c.equilibria.center_um) - (truth.center_um + offset)).abs() < 0.5);
    assert!((f64::from(c.equilibria.up_um) - (truth.up_um + offset)).abs() < 0.5);
}
