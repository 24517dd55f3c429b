//! Issue 11: a force that changes sign at a steep unstable equilibrium by a millionth of a
//! micronewton is rounding, not a part snapping. A snap is a jump of a part's angles
//! between branches (or a fold the continuation locates); a sign change without one has a
//! zero, refined like any other.
//!
//! Regression cases: samples 2890 and 3651 of the README's variation command and the
//! device of `dttm-sim --vary random --seed 1183`, written out as design files (their
//! values do not depend on the random generators that drew them), the seed-1183 device
//! also made through the simulator's own `Variation` (as the fixed draw it was: the
//! simulator's draws have since moved onto the tools' model, whose seed 1183 is another
//! device, simulated too); and a property test over random
//! devices within the simulator's tolerance box. The full sweep over seeds 1..=5000 is
//! opt-in: `cargo test --release -p dttm-host-tests --test rounding_is_no_snap -- --ignored`.

use dttm_core::controller::Mode;
use dttm_firmware_sim::sim::{SimConfig, Simulation};
use dttm_firmware_sim::variation::{
    default_tolerances, Draw, Variation, DEFAULT_FILM_THICKNESS_UM, DEFAULT_OVER_ETCH_UM,
    DEFAULT_YOUNGS_MODULUS_GPA,
};
use dttm_tables::analysis::{
    analyse, analyse_on_grid, default_range_um, Analysis, Stability, COARSE_GRID_STEP_UM,
};
use dttm_tables::design::Design;
use dttm_tables::force_model::{CurvePoint, ForceModel, Model};
use proptest::prelude::*;
use std::path::PathBuf;

fn design_file(name: &str) -> Design {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/designs")
        .join(name);
    Design::from_file(&path).unwrap_or_else(|e| panic!("{e}"))
}

/// Every equilibrium is a zero of the force with the stability its slope gives, and the
/// device is tristable; `what` names the device in a failure.
fn check_equilibria(what: &str, model: &Model, a: &Analysis) {
    assert!(
        a.tristable.is_some(),
        "{what}: not tristable: {:?}",
        a.not_tristable_because
    );
    for e in &a.equilibria {
        let h = 1e-3;
        let p = model
            .solve(&[e.x_um - h, e.x_um, e.x_um + h])
            .unwrap_or_else(|err| panic!("{what}: at {} um: {err}", e.x_um));
        assert!(
            p[1].force_un().abs() < 1e-6,
            "{what}: F = {} uN at the equilibrium {} um",
            p[1].force_un(),
            e.x_um
        );
        let slope = (p[2].force_un() - p[0].force_un()) / (2.0 * h);
        let expect = if slope > 0.0 {
            Stability::Stable
        } else {
            Stability::Unstable
        };
        assert_eq!(
            e.kind, expect,
            "{what}: at {} um the slope is {slope}",
            e.x_um
        );
    }
}

/// Both analyses the tools run (`dttm check`'s fine grid, the explorer's coarse one).
fn answers_on_both_grids(what: &str, d: &Design) {
    let model = Model::new(d);
    let fine = analyse(&model).unwrap_or_else(|e| panic!("{what}: dttm check's analysis: {e}"));
    check_equilibria(what, &model, &fine);
    let coarse = analyse_on_grid(&model, default_range_um(&model), COARSE_GRID_STEP_UM)
        .unwrap_or_else(|e| panic!("{what}: the explorer's analysis: {e}"));
    check_equilibria(what, &model, &coarse);
    // The two grids find the same equilibria: the zeros are refined, not sampled.
    assert_eq!(fine.equilibria.len(), coarse.equilibria.len(), "{what}");
    for (f, c) in fine.equilibria.iter().zip(&coarse.equilibria) {
        assert!(
            (f.x_um - c.x_um).abs() < 1e-5,
            "{what}: {} um (fine grid) against {} um (coarse grid)",
            f.x_um,
            c.x_um
        );
    }
}

#[test]
fn the_two_variation_samples_are_tristable() {
    for name in [
        "variation-seed42-sample2890.toml",
        "variation-seed42-sample3651.toml",
    ] {
        answers_on_both_grids(name, &design_file(name));
    }
}

#[test]
fn the_simulators_seed_1183_device_is_tristable_and_simulated() {
    let file = design_file("sim-random-seed1183.toml");
    answers_on_both_grids("sim-random-seed1183.toml", &file);
    // The file's device as the simulator's draw (its deviations from the paper's design),
    // and the device the simulator draws for seed 1183 now.
    let nominal = Design::paper_2009();
    let was = Draw::process(
        file.over_etch_um - nominal.over_etch_um,
        file.youngs_modulus_gpa - nominal.youngs_modulus_gpa,
        file.upper.hc_um - nominal.upper.hc_um,
    );
    let now = Variation::Random {
        tolerances: default_tolerances(),
        seed: 1183,
        index: 0,
    };
    for variation in [Variation::Fixed(was), now] {
        let mut cfg = SimConfig::paper(Mode::ClosedLoop);
        cfg.variation = variation;
        let drawn = cfg.variation.apply(&cfg.nominal).unwrap().design;
        answers_on_both_grids("dttm-sim --vary random --seed 1183", &drawn);
        if let Err(e) = Simulation::new(cfg) {
            panic!("dttm-sim refuses the seed-1183 device: {e}");
        }
    }
}

/// The simulator's device for the deviations `(e, y, h)` of over-etch, E and film
/// thickness (each in [-1, 1] of its default tolerance), and whether the analysis the
/// simulator runs on it answers with three states.
fn simulator_device_answers((e, y, h): (f64, f64, f64)) -> Result<(), String> {
    let v = Variation::Fixed(Draw::process(
        e * DEFAULT_OVER_ETCH_UM,
        y * DEFAULT_YOUNGS_MODULUS_GPA,
        h * DEFAULT_FILM_THICKNESS_UM,
    ));
    let d = v.apply(&Design::paper_2009())?.design;
    let a = analyse(&Model::new(&d)).map_err(|e| format!("{}: {e}", v.describe()))?;
    match a.tristable {
        Some(_) => Ok(()),
        None => Err(format!(
            "{}: not tristable: {:?}",
            v.describe(),
            a.not_tristable_because
        )),
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]
    /// No device within the simulator's tolerance box is refused.
    #[test]
    fn no_device_within_the_simulators_tolerances_is_refused(
        e in -1.0f64..=1.0, y in -1.0f64..=1.0, h in -1.0f64..=1.0,
    ) {
        if let Err(why) = simulator_device_answers((e, y, h)) {
            return Err(TestCaseError::fail(why));
        }
    }
}

/// `dttm-sim --vary random` with seeds 1 to 5000: every device builds its simulation.
/// About a minute in release mode on two cores; opt-in.
#[test]
#[ignore = "opt-in: 5000 simulated devices (run with --release -- --ignored)"]
fn no_seed_from_1_to_5000_is_refused() {
    let seeds: Vec<u64> = (1..=5000).collect();
    let refused: Vec<String> = std::thread::scope(|s| {
        let workers: Vec<_> = seeds
            .chunks(2500)
            .map(|chunk| {
                s.spawn(move || {
                    chunk
                        .iter()
                        .filter_map(|&seed| {
                            let mut cfg = SimConfig::paper(Mode::ClosedLoop);
                            cfg.variation = Variation::Random {
                                tolerances: default_tolerances(),
                                seed,
                                index: 0,
                            };
                            Simulation::new(cfg)
                                .err()
                                .map(|e| format!("seed {seed}: {e}"))
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|w| w.join().expect("worker"))
            .collect()
    });
    eprintln!("{} of {} devices refused", refused.len(), seeds.len());
    assert!(refused.is_empty(), "refused: {refused:#?}");
}
