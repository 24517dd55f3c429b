//! Calibration: running means of verified settle positions, the bounded edge rule, the
//! refusal of NaN and out-of-bound measurements, and the controller classifying with the
//! calibrated edges.
mod common;

use common::limits;
use dttm_core::calibration::{Calibration, CalibrationError, MAX_SHIFT_FRACTION};
use dttm_core::controller::{
    CalibrateError, CommandError, Controller, ControllerConfig, Event, Mode,
};
use dttm_core::devices::PAPER_2009;
use dttm_core::table::State;

fn close(a: f32, b: f32) -> bool {
    (a - b).abs() < 1e-4
}

#[test]
fn stable_points_move_by_their_mean_offset_and_edges_by_the_interpolated_one() {
    let e = PAPER_2009.equilibria;
    let mut c = Calibration::new(&PAPER_2009);
    assert_eq!(c.equilibria(), Err(CalibrationError::NoMeasurements));
    for dx in [0.3, 0.5, 0.4] {
        c.record(State::Up, e.up_um + dx).unwrap();
    }
    c.record(State::Center, e.center_um + 0.1).unwrap();
    c.record(State::Center, e.center_um + 0.3).unwrap();
    assert_eq!(c.count(State::Up), 3);
    assert!(close(c.offset_um(State::Up).unwrap(), 0.4));
    assert!(close(c.offset_um(State::Center).unwrap(), 0.2));
    assert_eq!(c.offset_um(State::Down), None);
    let cal = c.equilibria().unwrap();
    let k = cal.equilibria;
    assert!(close(k.up_um, e.up_um + 0.4));
    assert!(close(k.center_um, e.center_um + 0.2));
    assert!(close(k.down_um, e.down_um));
    // u+ lies between C and U: the offsets interpolated at its position.
    let t = (e.unstable_high_um - e.center_um) / (e.up_um - e.center_um);
    assert!(close(
        k.unstable_high_um,
        e.unstable_high_um + 0.2 + t * 0.2
    ));
    let t = (e.unstable_low_um - e.down_um) / (e.center_um - e.down_um);
    assert!(close(k.unstable_low_um, e.unstable_low_um + t * 0.2));
    assert_eq!(cal.clamped, [false, false]);
}

#[test]
fn nan_infinite_and_out_of_bound_measurements_are_refused_and_not_counted() {
    let e = PAPER_2009.equilibria;
    let mut c = Calibration::new(&PAPER_2009);
    assert_eq!(
        c.record(State::Up, f32::NAN),
        Err(CalibrationError::NotFinite { state: State::Up })
    );
    assert_eq!(
        c.record(State::Down, f32::NEG_INFINITY),
        Err(CalibrationError::NotFinite { state: State::Down })
    );
    let bound = c.bound_um(State::Up);
    assert!(close(
        bound,
        MAX_SHIFT_FRACTION * (e.up_um - e.unstable_high_um)
    ));
    let far = e.up_um + 1.01 * bound;
    assert!(matches!(
        c.record(State::Up, far),
        Err(CalibrationError::OutOfBounds {
            state: State::Up,
            ..
        })
    ));
    // Reported as up while it sits in center's basin: refused.
    assert!(c.record(State::Up, e.center_um).is_err());
    assert_eq!(c.count(State::Up), 0);
    c.record(State::Up, e.up_um + 0.99 * bound).unwrap();
    assert_eq!(c.count(State::Up), 1);
    let center_bound = c.bound_um(State::Center);
    assert!(close(
        center_bound,
        MAX_SHIFT_FRACTION
            * (e.center_um - e.unstable_low_um).min(e.unstable_high_um - e.center_um)
    ));
}

#[test]
fn edge_shifts_are_clamped_to_a_quarter_of_the_distance_to_the_nearest_stable_point() {
    let e = PAPER_2009.equilibria;
    let mut c = Calibration::new(&PAPER_2009);
    // Both neighbours of u+ as far up as accepted: the interpolated shift is the center
    // bound (~2.4 um), beyond a quarter of min(u+ - C, U - u+) only if that is smaller.
    c.record(State::Up, e.up_um + 0.999 * c.bound_um(State::Up))
        .unwrap();
    c.record(
        State::Center,
        e.center_um + 0.999 * c.bound_um(State::Center),
    )
    .unwrap();
    let cal = c.equilibria().unwrap();
    let bound_hi =
        MAX_SHIFT_FRACTION * (e.unstable_high_um - e.center_um).min(e.up_um - e.unstable_high_um);
    let shift = cal.equilibria.unstable_high_um - e.unstable_high_um;
    assert!(
        shift <= bound_hi + 1e-5 && shift > 0.0,
        "{shift} vs {bound_hi}"
    );
    let bound_lo =
        MAX_SHIFT_FRACTION * (e.unstable_low_um - e.down_um).min(e.center_um - e.unstable_low_um);
    let shift_lo = cal.equilibria.unstable_low_um - e.unstable_low_um;
    assert!(shift_lo.abs() <= bound_lo + 1e-5);
    // Whatever is measured within the bounds, the order D < u- < C < u+ < U holds.
    for (d, cc, u) in [
        (1.0f32, -1.0f32, 1.0f32),
        (-1.0, 1.0, -1.0),
        (1.0, 1.0, -1.0),
    ] {
        let mut c = Calibration::new(&PAPER_2009);
        c.record(State::Down, e.down_um + d * 0.999 * c.bound_um(State::Down))
            .unwrap();
        c.record(
            State::Center,
            e.center_um + cc * 0.999 * c.bound_um(State::Center),
        )
        .unwrap();
        c.record(State::Up, e.up_um + u * 0.999 * c.bound_um(State::Up))
            .unwrap();
        let k = c.equilibria().unwrap().equilibria;
        assert!(
            k.down_um < k.unstable_low_um
                && k.unstable_low_um < k.center_um
                && k.center_um < k.unstable_high_um
                && k.unstable_high_um < k.up_um,
            "{k:?}"
        );
        for (new, old) in [
            (k.unstable_low_um, e.unstable_low_um),
            (k.unstable_high_um, e.unstable_high_um),
        ] {
            assert!((new - old).abs() <= bound_lo.max(bound_hi) + 1e-5);
        }
    }
}

#[test]
fn a_shift_beyond_the_bound_is_clamped_and_reported() {
    // A table whose u+ sits close to U: the neighbours' interpolated offset exceeds a
    // quarter of U - u+.
    static NEAR: dttm_core::table::DeviceTable = dttm_core::table::DeviceTable {
        equilibria: dttm_core::table::Equilibria {
            unstable_high_um: 19.0,
            ..PAPER_2009.equilibria
        },
        ..PAPER_2009
    };
    let e = NEAR.equilibria;
    let mut c = Calibration::new(&NEAR);
    let up_bound = c.bound_um(State::Up); // a quarter of U - u+ (~0.5 um)
    c.record(State::Up, e.up_um + 0.999 * up_bound).unwrap();
    c.record(
        State::Center,
        e.center_um + 0.999 * c.bound_um(State::Center),
    )
    .unwrap();
    let cal = c.equilibria().unwrap();
    assert_eq!(cal.clamped, [false, true]);
    assert!(close(
        cal.equilibria.unstable_high_um,
        e.unstable_high_um + MAX_SHIFT_FRACTION * (e.up_um - e.unstable_high_um)
    ));
}

#[test]
fn verified_events_feed_it_and_others_are_ignored() {
    let e = PAPER_2009.equilibria;
    let mut c = Calibration::new(&PAPER_2009);
    let v = Event::Verified {
        state: State::Up,
        x_um: e.up_um + 0.25,
        at_us: 5,
    };
    assert_eq!(c.record_event(&v), Ok(true));
    let other = Event::Released {
        x_um: Some(3.0),
        at_us: 6,
    };
    assert_eq!(c.record_event(&other), Ok(false));
    let bad = Event::Verified {
        state: State::Up,
        x_um: f32::NAN,
        at_us: 7,
    };
    assert!(c.record_event(&bad).is_err());
    assert_eq!(c.count(State::Up), 1);
}

#[test]
fn the_controller_classifies_with_the_calibrated_edges() {
    let cfg = ControllerConfig::default_for(&PAPER_2009, limits(), Mode::ClosedLoop);
    let mut ctrl = Controller::new(&PAPER_2009, cfg, State::Center).unwrap();
    assert_eq!(*ctrl.equilibria(), PAPER_2009.equilibria);
    let e = PAPER_2009.equilibria;
    let mut c = Calibration::new(&PAPER_2009);
    c.record(State::Up, e.up_um + 1.0).unwrap();
    c.record(State::Center, e.center_um + 0.5).unwrap();
    let cal = c.equilibria().unwrap();
    ctrl.calibrate(&cal).unwrap();
    assert_eq!(*ctrl.equilibria(), cal.equilibria);
    assert!(ctrl.equilibria().unstable_high_um > e.unstable_high_um);
    ctrl.clear_calibration();
    assert_eq!(*ctrl.equilibria(), e);
    // Refused: out of order, not finite, or a basin too narrow to verify in.
    let mut bad = cal;
    bad.equilibria.unstable_high_um = f32::NAN;
    assert_eq!(
        ctrl.calibrate(&bad),
        Err(CalibrateError::Calibration(CalibrationError::Unusable))
    );
    let mut bad = cal;
    bad.equilibria.unstable_high_um = bad.equilibria.center_um + 0.5 * cfg.verify_tolerance_um;
    assert_eq!(
        ctrl.calibrate(&bad),
        Err(CalibrateError::Calibration(CalibrationError::Unusable))
    );
    // Refused while a switch runs.
    ctrl.command(State::Up, 0).unwrap();
    assert_eq!(
        ctrl.calibrate(&cal),
        Err(CalibrateError::Command(CommandError::Busy))
    );
}
