//! Whole runs: nominal switching, faults, device variation, the firmware table of a
//! design file. Fixed seeds; each test runs in well under a few seconds in debug mode.
use dttm_core::controller::{CommandError, Fault, Mode};
use dttm_core::table::{OpenLoopVerdict, State};
use dttm_firmware_sim::fault::{FaultKind, FaultSpec, FaultTime};
use dttm_firmware_sim::sim::{
    firmware_table_for, random_targets, SimConfig, Simulation, Summary, SwitchOutcome, Verdict,
};
use dttm_firmware_sim::variation::{default_tolerances, Variation};
use dttm_tables::design::Design;

fn consistent(o: &SwitchOutcome) {
    // The verdict follows from what was reported and where the shuttle is.
    match (&o.reported, o.verdict) {
        (None, Verdict::Timeout) => {}
        (Some(Err(_)), Verdict::Fault(_)) => {}
        (Some(Ok(s)), Verdict::FalseClaim { .. }) => assert_ne!(*s, o.actual),
        (Some(Ok(s)), Verdict::Verified | Verdict::Reached) => {
            assert_eq!(*s, o.actual);
            assert_eq!(*s, o.to);
        }
        (Some(Ok(s)), Verdict::Missed(_)) => assert_eq!(*s, o.actual),
        (Some(Err(Fault::Command(CommandError::OpenLoopCannot { .. }))), Verdict::Refused(_)) => {
            // Nothing started: the shuttle is where it was.
            assert_eq!(o.actual, o.from);
            assert!(o.events.is_empty() && o.duration_us == 0, "{o:?}");
        }
        other => panic!("inconsistent outcome {other:?}"),
    }
}

#[test]
fn closed_loop_switches_on_the_nominal_device_are_all_verified() {
    let mut sim = Simulation::new(SimConfig::paper(Mode::ClosedLoop)).unwrap();
    let out = sim.run_sequence(&random_targets(24, 3, State::Center));
    for o in &out {
        consistent(o);
        assert_eq!(o.verdict, Verdict::Verified, "{o:?}");
        assert_eq!(o.tries, 1, "{o:?}");
        assert!(o.peak_command_un <= 57.38, "{o:?}");
    }
    assert_eq!(sim.actuator().violations, 0);
    assert_eq!(
        sim.plant().curve.fallback_evals,
        0,
        "the shuttle stays inside the table"
    );
}

#[test]
fn open_loop_outcomes_are_judged_against_the_truth() {
    let mut sim = Simulation::new(SimConfig::paper(Mode::OpenLoop)).unwrap();
    let out = sim.run_sequence(&[State::Up, State::Center]);
    for o in &out {
        consistent(o);
        assert_ne!(o.verdict, Verdict::Verified, "open loop cannot verify");
    }
    // center -> up with a held force above the threshold is reached.
    assert_eq!(out[0].verdict, Verdict::Reached);
    // Whatever the controller assumed, the outcome says where the shuttle truly is.
    assert_eq!(out[1].actual, sim.true_state());
}

#[test]
fn open_loop_refuses_what_its_table_says_it_cannot_make_and_claims_nothing_false() {
    // The paper's tables without their shaped profiles (`dttm table --no-shaped`): the
    // constant-force verdicts alone.
    let opts = dttm_tables::table::TableOptions {
        shaped: false,
        ..Default::default()
    };
    let mut cfg = SimConfig::paper(Mode::OpenLoop);
    cfg.firmware = dttm_tables::table::build(&Design::paper_2009(), &opts)
        .unwrap()
        .table;
    let mut sim = Simulation::new(cfg).unwrap();
    let out = sim.run_sequence(&random_targets(12, 3, State::Center));
    for o in &out {
        consistent(o);
    }
    let s = Summary::of(&out).tally;
    assert_eq!(s.false_claims, 0, "{out:#?}");
    assert!(s.refused > 0, "{s:?}");
    assert_eq!(
        s.successes + s.refused + s.fault_count() + s.missed + s.timeouts,
        s.switches,
        "{s:?}"
    );
    // Only legs back to center are refused, as the paper's table says.
    assert!(!s.refused_legs.is_empty());
    for &(from, to, why) in &s.refused_legs {
        assert_eq!(to, State::Center, "{s:?}");
        assert_ne!(from, State::Center);
        assert_eq!(why, OpenLoopVerdict::CarriedThrough);
    }
    // The first switch (center -> up or down) is made and claimed truthfully.
    assert_eq!(out[0].verdict, Verdict::Reached, "{:?}", out[0]);
}

#[test]
fn open_loop_with_the_shaped_profiles_makes_every_switch_and_claims_nothing_false() {
    // The shipped tables: both switches to center by a push and a brake.
    let mut sim = Simulation::new(SimConfig::paper(Mode::OpenLoop)).unwrap();
    let out = sim.run_sequence(&random_targets(12, 3, State::Center));
    for o in &out {
        consistent(o);
    }
    let s = Summary::of(&out).tally;
    assert_eq!(s.false_claims, 0, "{out:#?}");
    assert_eq!(s.refused, 0, "{s:?}");
    assert_eq!(s.successes, s.switches, "{s:?}");
    assert!(
        out.iter()
            .any(|o| o.to == State::Center && o.from != State::Center),
        "the sequence switches to center: {out:#?}"
    );
}

fn with_fault(kind: FaultKind, index: usize, offset_us: f64) -> (Vec<SwitchOutcome>, Simulation) {
    let mut cfg = SimConfig::paper(Mode::ClosedLoop);
    cfg.faults = vec![FaultSpec::new(
        kind,
        FaultTime::InSwitch { index, offset_us },
    )];
    let mut sim = Simulation::new(cfg).unwrap();
    let out = sim.run_sequence(&[State::Up, State::Center, State::Down]);
    (out, sim)
}

#[test]
fn under_every_fault_the_closed_loop_never_claims_a_false_state() {
    for kind in FaultKind::ALL {
        let (out, sim) = with_fault(kind, 1, 6.0);
        for o in &out {
            consistent(o);
            assert!(!o.verdict.is_false_claim(), "{kind}: {o:?}");
            assert_ne!(o.verdict, Verdict::Timeout, "{kind}: {o:?}");
        }
        assert!(
            out[1].faults.contains(&kind),
            "{kind} was injected in switch 1"
        );
        assert_eq!(sim.actuator().violations, 0, "{kind}");
        assert_eq!(
            out[0].verdict,
            Verdict::Verified,
            "{kind}: before the fault"
        );
    }
}

#[test]
fn a_stuck_shuttle_or_a_dead_actuator_is_reported_as_a_fault() {
    for kind in [FaultKind::Stuck, FaultKind::DeadActuator] {
        let (out, _) = with_fault(kind, 0, 0.0);
        assert!(
            matches!(out[0].verdict, Verdict::Fault(_)),
            "{kind}: {:?}",
            out[0]
        );
        assert_eq!(
            out[0].actual,
            State::Center,
            "{kind}: the shuttle never left"
        );
    }
}

#[test]
fn after_a_power_loss_mid_switch_the_rebuilt_controller_finishes_it() {
    let (out, _) = with_fault(FaultKind::PowerLoss, 0, 3.3);
    assert_eq!(out[0].restarts, 1);
    assert_eq!(out[0].verdict, Verdict::Verified, "{:?}", out[0]);
    assert!(out[0].duration_us >= 200, "power was off 200 us");
    assert!(out.iter().all(|o| !o.verdict.is_false_claim()));
}

#[test]
fn devices_at_the_tolerance_corners_switch_in_closed_loop() {
    let t = default_tolerances();
    for v in [Variation::SoftCorner(t.clone()), Variation::StiffCorner(t)] {
        let mut cfg = SimConfig::paper(Mode::ClosedLoop);
        cfg.variation = v.clone();
        let mut sim = Simulation::new(cfg).unwrap();
        let u = sim.truth().up_um;
        assert!((u - 20.95).abs() < 0.1, "{u}");
        let out = sim.run_sequence(&[State::Up, State::Center, State::Down, State::Center]);
        for o in &out {
            consistent(o);
            assert!(
                matches!(o.verdict, Verdict::Verified | Verdict::Fault(_)),
                "{}: {o:?}",
                v.describe()
            );
        }
        // Switches away from center work at both corners; the narrow windows back to
        // center may end in an honest fault at the soft corner.
        assert_eq!(out[0].verdict, Verdict::Verified, "{}", v.describe());
        assert_eq!(sim.actuator().violations, 0);
    }
}

#[test]
fn runs_are_deterministic_for_a_seed() {
    let run = |seed| {
        let mut cfg = SimConfig::paper(Mode::ClosedLoop);
        cfg.seed = seed;
        let mut sim = Simulation::new(cfg).unwrap();
        sim.run_sequence(&[State::Up, State::Center])
    };
    assert_eq!(run(5), run(5));
}

#[test]
fn the_runtime_firmware_table_of_the_paper_design_is_the_built_one() {
    let t = firmware_table_for(&Design::paper_2009()).unwrap();
    let p = &dttm_core::devices::PAPER_2009;
    assert_eq!(t.fingerprint, p.fingerprint);
    assert_eq!(t.force.coeffs, p.force.coeffs);
    assert_eq!(t.windows, p.windows);
    assert_eq!(t.equilibria, p.equilibria);
    assert_eq!(t.dynamics, p.dynamics);
    assert!(t.dynamics.is_some(), "the paper's design has [dynamics]");
    assert_eq!(t.model, p.model);
}
