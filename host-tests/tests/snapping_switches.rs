//! Closed-loop switching of a device whose parts snap (`designs/stiff-frame.toml`: out
//! from center a part snaps at +/-11.058 um, coming back at +/-6.959 um, so the point of
//! no return is +/-10.241 um leaving center and +/-8.598 um leaving up or down), on the
//! simulator's hysteretic plant with the firmware tables of the same design (which carry
//! the return path): every transition switched and verified, no false claim, and each
//! release at the point of no return of the direction the leg travels, read from the
//! controller's own events. Without the return path in its tables the controller releases
//! leaving an outer state at the loading path's point of no return instead, and some of
//! those releases fall back.
use dttm_core::controller::{Event, Mode};
use dttm_core::table::State;
use dttm_firmware_sim::hysteresis::without_return_path;
use dttm_firmware_sim::releases::{ReleaseOutcome, ReleaseTotals};
use dttm_firmware_sim::sim::{firmware_table_for, SimConfig, Simulation, SwitchOutcome, Verdict};
use dttm_tables::design::Design;
use std::path::Path;

fn stiff_frame() -> Design {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../designs/stiff-frame.toml");
    Design::from_file(&path).unwrap()
}

/// From center: C->U, U->C, C->D, D->C, C->U, U->D, D->U, U->D, D->C (every transition;
/// up <-> down through center, two legs each).
const TOUR: [State; 9] = [
    State::Up,
    State::Center,
    State::Down,
    State::Center,
    State::Up,
    State::Down,
    State::Up,
    State::Down,
    State::Center,
];

fn run(seed: u64, return_path: bool) -> (Simulation, Vec<SwitchOutcome>) {
    let design = stiff_frame();
    let tables = firmware_table_for(&design).unwrap();
    assert!(
        tables.return_path.is_some(),
        "the tables carry the return path"
    );
    let mut cfg = SimConfig::paper(Mode::ClosedLoop);
    cfg.nominal = design;
    cfg.firmware = if return_path {
        tables
    } else {
        without_return_path(tables)
    };
    cfg.seed = seed;
    let mut sim = Simulation::new(cfg).unwrap();
    let out = sim.run_sequence(&TOUR);
    (sim, out)
}

/// The point of no return of a leg's direction (docs/model.md): leaving center the
/// loading path's, leaving up or down the return path's; the plant's truth, um.
fn device_pnr_um(sim: &Simulation, from: State, to: State) -> f64 {
    let t = sim.truth();
    match (from, to) {
        (State::Center, State::Up) => t.unstable_high_um,
        (State::Center, State::Down) => t.unstable_low_um,
        (State::Up, _) => t.return_unstable_high_um,
        (State::Down, _) => t.return_unstable_low_um,
        _ => unreachable!(),
    }
}

/// Whether `x` lies beyond `mark` on the way from `from` to `to`.
fn beyond(from: State, to: State, x: f64, mark: f64) -> bool {
    let up = matches!((from, to), (State::Center, State::Up) | (State::Down, _));
    if up {
        x > mark
    } else {
        x < mark
    }
}

/// One release, read from the controller's `PointOfNoReturn` event and the truth around
/// it: the controller's release point of the leg is its table's point of no return plus
/// 5 % of the way to the target (the return path's leaving an outer state when
/// `direction_aware`, else the loading path's); with the direction-aware tables it
/// released past that point or where the shuttle would pass it within the period, and a
/// period later the shuttle had passed it (within the sensor's noise) and the device's own
/// point of no return of the direction. (At the 1 us period the shuttle moves 2-4 um a period there, so the event's
/// x alone lies up to a period's travel before the release point.)
fn check_release(
    sim: &Simulation,
    r: &dttm_firmware_sim::releases::Release,
    direction_aware: bool,
) {
    let t = sim.truth();
    let target = t.position_um(r.to);
    let table_pnr = if direction_aware || r.from == State::Center {
        device_pnr_um(sim, r.from, r.to)
    } else if r.from == State::Up {
        t.unstable_high_um
    } else {
        t.unstable_low_um
    };
    let release = table_pnr + 0.05 * (target - table_pnr);
    let learned = sim
        .controller()
        .learned()
        .release_um
        .iter()
        .map(|&x| f64::from(x))
        .fold(f64::NAN, |best, x| {
            if best.is_nan() || (x - release).abs() < (best - release).abs() {
                x
            } else {
                best
            }
        });
    assert!(
        (learned - release).abs() < 1e-3,
        "{} -> {}: the controller's release point {learned} um, not {release} um",
        r.from,
        r.to
    );
    let x = f64::from(r.x_um);
    if !direction_aware {
        // Released early on a speed that the device's pull back out then took away, the
        // shuttle may be short even of the release point a period later: not checked.
        return;
    }
    let noise = 0.1;
    assert!(
        beyond(r.from, r.to, x, release)
            || beyond(
                r.from,
                r.to,
                r.next_x_um,
                release - noise * (target - release).signum()
            ),
        "{} -> {}: released at {x} um and a period later at {} um, short of the release point {release} um",
        r.from,
        r.to,
        r.next_x_um
    );
    if direction_aware {
        let pnr = device_pnr_um(sim, r.from, r.to);
        assert!(
            beyond(r.from, r.to, r.next_x_um, pnr),
            "{} -> {}: a period after the release at {x} um the shuttle was at {} um, short of the point of no return {pnr} um",
            r.from,
            r.to,
            r.next_x_um
        );
    }
}

#[test]
fn every_transition_switches_verified_releasing_at_its_directions_point_of_no_return() {
    let (loading_pnr, return_pnr) = (10.241, 8.598);
    for seed in [1, 2, 3] {
        let (sim, out) = run(seed, true);
        let t = sim.truth();
        assert!((t.unstable_high_um - loading_pnr).abs() < 1e-3);
        assert!((t.return_unstable_high_um - return_pnr).abs() < 1e-3);
        assert_eq!(sim.plant().curve.table().snap_loops().len(), 2);
        let mut seen = Vec::new();
        for o in &out {
            assert_eq!(
                o.verdict,
                Verdict::Verified,
                "seed {seed}, switch {} {} -> {}: {o:?}",
                o.index,
                o.from,
                o.to
            );
            assert!(!o.verdict.is_false_claim());
            assert_eq!(o.actual, o.to, "seed {seed}, switch {}", o.index);
            // Every leg verified (a leg through center logs a Verified for center), and
            // nothing tried twice.
            let legs = if (o.from == State::Center) == (o.to == State::Center) {
                2
            } else {
                1
            };
            let verified = o
                .events
                .iter()
                .filter(|e| matches!(e, Event::Verified { .. }))
                .count();
            assert_eq!(
                verified, legs,
                "seed {seed}, switch {}: {:?}",
                o.index, o.events
            );
            assert_eq!(
                o.tries, 1,
                "seed {seed}, switch {}: {:?}",
                o.index, o.events
            );
            assert!(
                o.events
                    .iter()
                    .all(|e| !matches!(e, Event::ReleaseMoved { .. } | Event::Retry { .. })),
                "seed {seed}, switch {}: {:?}",
                o.index,
                o.events
            );
            // The controller's PointOfNoReturn events, one per leg.
            let pnr: Vec<f32> = o
                .events
                .iter()
                .filter_map(|e| match e {
                    Event::PointOfNoReturn { x_um, .. } => Some(*x_um),
                    _ => None,
                })
                .collect();
            assert_eq!(pnr.len(), legs, "seed {seed}, switch {}", o.index);
            assert_eq!(o.releases.len(), legs);
            for r in &o.releases {
                assert_eq!(r.outcome, ReleaseOutcome::Reached, "seed {seed}: {r:?}");
                check_release(&sim, r, true);
                seen.push((r.from, r.to));
            }
        }
        for leg in [
            (State::Center, State::Up),
            (State::Up, State::Center),
            (State::Center, State::Down),
            (State::Down, State::Center),
        ] {
            assert!(seen.contains(&leg), "seed {seed}: no leg {leg:?}");
        }
        // Every leg out of center passed its outer snap and every leg in its inner one.
        let snaps: u64 = out.iter().map(|o| o.snaps.0).sum();
        assert_eq!(snaps, seen.len() as u64, "seed {seed}");
        assert_eq!(sim.actuator().violations, 0);
    }
}

#[test]
fn without_the_return_path_the_release_leaving_an_outer_state_is_the_loading_paths() {
    let mut releases = Vec::new();
    let mut short = 0;
    for seed in [1, 2, 3] {
        let (sim, out) = run(seed, false);
        // Never a false claim: the controller verifies by the rest, whatever its tables.
        for o in &out {
            assert!(!o.verdict.is_false_claim(), "seed {seed}: {o:?}");
            assert_eq!(o.actual, o.to, "seed {seed}: {o:?}");
        }
        let moved = out
            .iter()
            .flat_map(|o| &o.events)
            .any(|e| matches!(e, Event::ReleaseMoved { .. }));
        for r in out.iter().flat_map(|o| &o.releases) {
            if !moved {
                // The release point leaving up or down is the loading path's.
                check_release(&sim, r, false);
            }
            // A period after such a release the shuttle can still be short of the
            // device's point of no return of that direction: what falls back.
            if r.from != State::Center
                && !beyond(r.from, r.to, r.next_x_um, device_pnr_um(&sim, r.from, r.to))
            {
                short += 1;
            }
            releases.push(*r);
        }
    }
    let t = ReleaseTotals::of(releases.iter());
    eprintln!(
        "without the return path: {} releases, {short} of them leaving up or down with the shuttle short of the return path's point of no return a period later; {t:?}",
        releases.len()
    );
    assert!(
        short > 0,
        "every release leaving an outer state passed the return path's point of no return within a period"
    );
}
