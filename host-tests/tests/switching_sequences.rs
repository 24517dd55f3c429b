//! Switching sequences on the host simulator (dttm-firmware-sim), driven by dttm-core's
//! controller against physics it does not share (the full solver's force, RK4, comb-drive
//! and sensor models):
//!
//! - a state-machine test (proptest-state-machine) of the closed-loop controller against
//!   a reference model: after every commanded switch on a nominal device the shuttle is
//!   in the commanded state and the controller knows it; between switches it stays put;
//! - under every fault kind, at random instants, the controller ends in a verified state
//!   or a reported fault and never claims a state the shuttle is not in;
//! - no force command ever exceeds the actuator's limits.
//!
//! Seeds are fixed by proptest's deterministic default RNG in CI (no persistence needed).

use dttm_core::controller::Mode;
use dttm_core::table::State;
use dttm_firmware_sim::fault::{FaultKind, FaultSpec, FaultTime};
use dttm_firmware_sim::sim::{SimConfig, Simulation, Verdict};
use proptest::prelude::*;
use proptest::test_runner::Config;
use proptest_state_machine::{prop_state_machine, ReferenceStateMachine, StateMachineTest};

fn state() -> impl Strategy<Value = State> {
    prop_oneof![Just(State::Down), Just(State::Center), Just(State::Up)]
}

/// The reference: where the shuttle must be.
#[derive(Debug, Clone)]
struct Expected {
    state: State,
    seed: u64,
}

#[derive(Debug, Clone)]
enum Step {
    /// Command a switch and run it to its end.
    Switch(State),
    /// Leave the device alone for a while.
    Idle(u64),
}

struct Reference;

impl ReferenceStateMachine for Reference {
    type State = Expected;
    type Transition = Step;

    fn init_state() -> BoxedStrategy<Expected> {
        (0u64..1000)
            .prop_map(|seed| Expected {
                state: State::Center,
                seed,
            })
            .boxed()
    }

    fn transitions(_: &Expected) -> BoxedStrategy<Step> {
        prop_oneof![
            4 => state().prop_map(Step::Switch),
            1 => (10u64..400).prop_map(Step::Idle),
        ]
        .boxed()
    }

    fn apply(mut s: Expected, t: &Step) -> Expected {
        if let Step::Switch(target) = t {
            s.state = *target;
        }
        s
    }
}

struct ClosedLoopOnTheSimulator;

impl StateMachineTest for ClosedLoopOnTheSimulator {
    type SystemUnderTest = Simulation;
    type Reference = Reference;

    fn init_test(r: &Expected) -> Simulation {
        let mut cfg = SimConfig::paper(Mode::ClosedLoop);
        cfg.seed = r.seed;
        Simulation::new(cfg).expect("the paper device simulates")
    }

    fn apply(mut sim: Simulation, r: &Expected, t: Step) -> Simulation {
        match t {
            Step::Switch(target) => {
                let o = sim.switch_to(target);
                assert_eq!(o.verdict, Verdict::Verified, "{o:?}");
                assert_eq!(sim.true_state(), target, "{o:?}");
                assert_eq!(r.state, target);
                assert_eq!(sim.controller().known_state(), Some(target));
            }
            Step::Idle(us) => {
                sim.idle(us);
                assert_eq!(sim.true_state(), r.state);
            }
        }
        sim
    }

    fn check_invariants(sim: &Simulation, r: &Expected) {
        assert_eq!(sim.true_state(), r.state);
        assert_eq!(sim.actuator().violations, 0, "a command beyond the limits");
    }
}

prop_state_machine! {
    #![proptest_config(Config { cases: 32, failure_persistence: None, ..Config::default() })]
    #[test]
    fn closed_loop_controller_follows_the_reference(sequential 1..8 => ClosedLoopOnTheSimulator);
}

fn fault_kind() -> impl Strategy<Value = FaultKind> {
    prop::sample::select(FaultKind::ALL.to_vec())
}

proptest! {
    #![proptest_config(Config { cases: 32, failure_persistence: None, ..Config::default() })]
    #[test]
    fn under_any_fault_the_controller_never_claims_a_false_state(
        kind in fault_kind(),
        index in 0usize..3,
        offset_us in 0.0f64..300.0,
        targets in prop::collection::vec(state(), 3),
        seed in 0u64..1000,
    ) {
        let mut cfg = SimConfig::paper(Mode::ClosedLoop);
        cfg.seed = seed;
        cfg.faults = vec![FaultSpec::new(kind, FaultTime::InSwitch { index, offset_us })];
        let mut sim = Simulation::new(cfg).unwrap();
        let out = sim.run_sequence(&targets);
        for o in &out {
            prop_assert!(
                matches!(o.verdict, Verdict::Verified | Verdict::Fault(_)),
                "{kind}: {o:?}"
            );
            if o.verdict == Verdict::Verified {
                prop_assert_eq!(o.actual, o.to);
            }
        }
        prop_assert_eq!(sim.actuator().violations, 0);
    }
}
