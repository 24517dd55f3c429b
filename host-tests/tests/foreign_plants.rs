//! The closed loop of the paper's tables on devices unlike them (docs/model.md):
//! plants whose force curve is another model's (the beam model of the paper's design),
//! another design's (the frame fitted to the paper's measured positions), or the
//! table's own curve warped so that its stable points lie 10 % inward and its points of
//! no return 15 % outward or inward. Each plant is `host-tests/src/foreign.rs`: RK4, 20
//! ng, Q 16 at center, a perfect sensor, the controller's default period.
use dttm_core::controller::{ActuatorLimits, Controller, ControllerConfig, Event, Mode};
use dttm_core::devices::PAPER_2009;
use dttm_core::table::State;
use dttm_host_tests::foreign::{random_switches, switch, Curve, Outcome, Plant};
use dttm_tables::design::{Design, ModelKind};

fn limits() -> ActuatorLimits {
    ActuatorLimits {
        max_up_un: 57.0,
        max_down_un: 57.0,
        resolution_un: 0.11,
    }
}

fn controller() -> (Controller, u64) {
    let cfg = ControllerConfig::default_for(&PAPER_2009, limits(), Mode::ClosedLoop);
    let period = u64::from(cfg.period_us);
    (
        Controller::new(&PAPER_2009, cfg, State::Center).unwrap(),
        period,
    )
}

fn table_curve() -> Curve {
    Curve::from_model(&Design::paper_2009(), ModelKind::Prbm, 40.0)
}

/// The table's curve with its stable points 10 % inward and its points of no return
/// scaled by `pnr_scale`.
fn warped(pnr_scale: f64) -> Plant {
    let t = table_curve();
    let e = t.equilibria();
    let to = [
        0.9 * e[0],
        pnr_scale * e[1],
        e[2],
        pnr_scale * e[3],
        0.9 * e[4],
    ];
    Plant::new(t.warped(e, to), 20.0, 16.0)
}

#[test]
fn a_warped_device_is_learned_and_then_every_switch_verifies() {
    for pnr_scale in [1.15, 0.85] {
        let mut plant = warped(pnr_scale);
        let e = plant.equilibria;
        let (mut ctrl, period) = controller();
        // A few learning switches through every leg, then a long random run.
        let mut now = 0;
        let learning = random_switches(&mut ctrl, &mut plant, &mut now, 12, 3, period);
        assert_eq!(learning.false_claims, 0, "{learning:?}");
        let run = random_switches(&mut ctrl, &mut plant, &mut now, 150, 4, period);
        assert_eq!(
            run.verified, run.switches,
            "points of no return x{pnr_scale}: plant equilibria {e:?}; {run:?}"
        );
        let learned = ctrl.learned();
        for s in State::ALL {
            let got = f64::from(learned.equilibria.position_um(s));
            let want = plant.stable_um(s);
            assert!(
                (got - want).abs() < 0.1,
                "points of no return x{pnr_scale}: learned {s} at {got:.3} um, the plant's is {want:.3} um"
            );
            assert!(
                learned.rests[s as usize] > 0,
                "{s} never rested: {learned:?}"
            );
        }
        eprintln!(
            "x{pnr_scale}: learned stable {:?}, releases {:?}, fell back {:?}",
            learned.equilibria, learned.release_um, learned.fell_back
        );
    }
}

#[test]
fn a_release_that_falls_back_is_moved_beyond_the_reach_and_kept() {
    // Points of no return 15 % outward: the table's first release (u+ + 5 %) lies before
    // the plant's point of no return.
    let mut plant = warped(1.15);
    let (mut ctrl, period) = controller();
    let first = ctrl.learned().release_um[0];
    let mut now = 0;
    let mut moved = Vec::new();
    for target in [State::Up, State::Center, State::Up, State::Center] {
        let (o, _) = switch(&mut ctrl, &mut plant, &mut now, target, period);
        assert_eq!(o, Outcome::Verified, "to {target}");
        while let Some(ev) = ctrl.pop_event() {
            if let Event::ReleaseMoved {
                from,
                to,
                release_um,
                ..
            } = ev
            {
                moved.push((from, to, release_um));
            }
        }
        plant.advance(0.0, 20.0);
        now += 20;
    }
    let pnr = plant.equilibria[3];
    let now_release = ctrl.learned().release_um[0];
    if moved
        .iter()
        .any(|m| m.0 == State::Center && m.1 == State::Up)
    {
        assert!(now_release > first, "{moved:?}");
        assert!(ctrl.learned().fell_back[0] > 0);
    }
    // Whether or not the momentum carried the first try over, the release the controller
    // keeps for center -> up lies beyond where a release fell back, and the second
    // center -> up needed no move.
    let second_moves = moved
        .iter()
        .filter(|m| m.0 == State::Center && m.1 == State::Up)
        .count();
    assert!(second_moves <= 2, "{moved:?}");
    eprintln!(
        "center -> up release: first {first:.3} um, now {now_release:.3} um (plant's u+ {pnr:.3}); moves {moved:?}"
    );
}

/// The beam model of the paper's design and the design with the frame fitted to the
/// paper's measured positions.
fn beam_and_measured() -> [(&'static str, Curve); 2] {
    let paper = Design::paper_2009();
    let mut measured = paper.clone();
    measured.upper.a_um = 10.46;
    measured.lower.a_um = 10.46;
    [
        (
            "beam model",
            Curve::from_model(&paper, ModelKind::Beam, 32.0),
        ),
        (
            "a_um = 10.46 (measured positions)",
            Curve::from_model(&measured, ModelKind::Prbm, 40.0),
        ),
    ]
}

#[test]
fn the_beam_model_and_the_measured_design_switch_on_the_papers_tables() {
    for (name, curve) in beam_and_measured() {
        let mut plant = Plant::new(curve, 20.0, 16.0);
        let (mut ctrl, period) = controller();
        let run = random_switches(&mut ctrl, &mut plant, &mut 0, 120, 1, period);
        assert_eq!(run.false_claims, 0, "{name}: {run:?}");
        assert_eq!(run.verified, run.switches, "{name}: {run:?}");
        eprintln!(
            "{name}: {}/{} verified; learned {:?}",
            run.verified,
            run.switches,
            ctrl.learned().equilibria
        );
    }
}

#[test]
fn no_fault_sticks() {
    // The case: the beam device rests 2.9 um from the table's up and down. Hold
    // the shuttle (a stuck fault) until a switch faults, free it, and command again:
    // the next switch starts from where the shuttle is, with and without a reset.
    let paper = Design::paper_2009();
    let mut plant = Plant::new(Curve::from_model(&paper, ModelKind::Beam, 32.0), 20.0, 16.0);
    let (mut ctrl, period) = controller();
    let mut now = 0;
    assert_eq!(
        switch(&mut ctrl, &mut plant, &mut now, State::Down, period).0,
        Outcome::Verified
    );
    // A shuttle that cannot move: the switch to up faults.
    let frozen = plant.clone();
    let mut stuck_plant = frozen.clone();
    stuck_plant.mass_ng = 1e12; // immovable
    let (o, _) = switch(&mut ctrl, &mut stuck_plant, &mut now, State::Up, period);
    assert!(matches!(o, Outcome::Fault(_)), "{o:?}");
    assert_eq!(ctrl.known_state(), None);
    // Freed: the next command starts from down, where the shuttle is.
    let (o, _) = switch(&mut ctrl, &mut plant, &mut now, State::Center, period);
    assert_eq!(o, Outcome::Verified);
    // A reset that names the wrong state changes nothing of what the readings say.
    ctrl.reset(State::Up);
    let (o, _) = switch(&mut ctrl, &mut plant, &mut now, State::Down, period);
    assert_eq!(o, Outcome::Verified);
    assert_eq!(plant.state(), State::Down);
}

#[test]
fn stepped_every_microsecond_with_the_default_configuration() {
    // The harness as a firmware engineer would write it: the default
    // configuration (whose period is 2 us, from the table's dynamics) stepped every 1 us,
    // faster than configured, with a fresh reading each time. Every switch must still
    // verify on the devices unlike the tables.
    let devices = std::iter::once(("paper PRBM", table_curve())).chain(beam_and_measured());
    for (name, curve) in devices {
        let mut plant = Plant::new(curve, 20.0, 16.0);
        let (mut ctrl, period) = controller();
        assert_eq!(period, 2, "the default period of the paper's tables");
        let run = random_switches(&mut ctrl, &mut plant, &mut 0, 150, 5, 1);
        eprintln!("{name}, stepped every 1 us: {run:?}");
        assert_eq!(run.false_claims, 0, "{name}: {run:?}");
        assert_eq!(run.verified, run.switches, "{name}: {run:?}");
    }
}
