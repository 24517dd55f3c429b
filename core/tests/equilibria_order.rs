//! The one ordering rule of the five equilibria (`Equilibria::is_ordered`), and its
//! three users refusing what it refuses: the controller's configuration check, a
//! calibration's equilibria and the controller's acceptance of calibrated equilibria.
mod common;

use common::limits;
use dttm_core::calibration::{CalibratedEquilibria, Calibration, CalibrationError};
use dttm_core::controller::{CalibrateError, ConfigReason, Controller, ControllerConfig, Mode};
use dttm_core::devices::PAPER_2009;
use dttm_core::table::{DeviceTable, Equilibria, ReturnPath, State};

const EVEN: Equilibria = Equilibria {
    down_um: -10.0,
    unstable_low_um: -5.0,
    center_um: 0.0,
    unstable_high_um: 5.0,
    up_um: 10.0,
};

/// `EVEN` with its `i`-th position (D, u-, C, u+, U) set to `x`.
fn with(i: usize, x: f32) -> Equilibria {
    let mut e = EVEN;
    let slot = match i {
        0 => &mut e.down_um,
        1 => &mut e.unstable_low_um,
        2 => &mut e.center_um,
        3 => &mut e.unstable_high_um,
        _ => &mut e.up_um,
    };
    *slot = x;
    e
}

#[test]
fn strictly_increasing_and_finite() {
    assert!(EVEN.is_ordered(0.0));
    assert!(PAPER_2009.equilibria.is_ordered(0.0));
    for i in 0..5 {
        for x in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            assert!(!with(i, x).is_ordered(0.0), "position {i} = {x}");
        }
    }
    // Equal neighbours, and each point moved past its upper neighbour.
    assert!(!with(1, -10.0).is_ordered(0.0));
    assert!(!with(2, 5.0).is_ordered(0.0));
    for (i, past) in [(0, -4.0), (1, 1.0), (2, 6.0), (3, 11.0)] {
        assert!(!with(i, past).is_ordered(0.0), "position {i} = {past}");
    }
}

#[test]
fn neighbours_more_than_the_gap_apart() {
    assert!(EVEN.is_ordered(4.9));
    assert!(!EVEN.is_ordered(5.0)); // 5 um apart is not more than 5 um
    assert!(!with(3, 0.5).is_ordered(1.0)); // u+ 0.5 um above C
    assert!(with(3, 1.5).is_ordered(1.0));
    assert!(!EVEN.is_ordered(f32::NAN));
}

/// A table like the paper's with other equilibria.
fn leak(equilibria: Equilibria) -> &'static DeviceTable {
    Box::leak(Box::new(DeviceTable {
        equilibria,
        ..PAPER_2009
    }))
}

#[test]
fn the_configuration_check_refuses_what_the_rule_refuses() {
    let cfg = ControllerConfig::default_for(&PAPER_2009, limits(), Mode::ClosedLoop);
    let e = PAPER_2009.equilibria;
    let swapped = Equilibria {
        center_um: e.unstable_high_um,
        unstable_high_um: e.center_um,
        ..e
    };
    assert!(!swapped.is_ordered(0.0));
    let err = Controller::new(leak(swapped), cfg, State::Center).unwrap_err();
    assert_eq!(err.reason, ConfigReason::BadTable);
    let nan = Equilibria {
        down_um: f32::NAN,
        ..e
    };
    let err = Controller::new(leak(nan), cfg, State::Center).unwrap_err();
    assert_eq!(err.reason, ConfigReason::BadTable);
    // The return path's points of no return lie in the basins' gaps by the same rule.
    let with_return = |unstable_low_um: f32| -> &'static DeviceTable {
        Box::leak(Box::new(DeviceTable {
            return_path: Some(ReturnPath {
                force: PAPER_2009.force,
                unstable_low_um,
                unstable_high_um: e.unstable_high_um,
            }),
            ..PAPER_2009
        }))
    };
    assert!(Controller::new(with_return(e.unstable_low_um), cfg, State::Center).is_ok());
    let err = Controller::new(with_return(e.center_um + 0.1), cfg, State::Center).unwrap_err();
    assert_eq!(err.reason, ConfigReason::BadTable);
}

#[test]
fn a_calibration_out_of_order_is_unusable_and_so_is_a_narrow_basin() {
    // Offsets that would carry center past u+ are out of bounds already; what the rule
    // refuses in a calibration is the table's own disorder.
    let e = PAPER_2009.equilibria;
    let swapped = Equilibria {
        down_um: e.unstable_low_um,
        unstable_low_um: e.down_um,
        ..e
    };
    let mut c = Calibration::new(leak(swapped));
    c.record(State::Up, swapped.up_um).unwrap();
    assert_eq!(c.equilibria(), Err(CalibrationError::Unusable));

    let cfg = ControllerConfig::default_for(&PAPER_2009, limits(), Mode::ClosedLoop);
    let mut ctrl = Controller::new(&PAPER_2009, cfg, State::Center).unwrap();
    let tol = cfg.verify_tolerance_um;
    let narrow = Equilibria {
        unstable_low_um: e.down_um + tol,
        ..e
    };
    assert!(narrow.is_ordered(0.0) && !narrow.is_ordered(tol));
    let refused = ctrl.calibrate(&CalibratedEquilibria {
        equilibria: narrow,
        clamped: [false; 2],
    });
    assert_eq!(
        refused,
        Err(CalibrateError::Calibration(CalibrationError::Unusable))
    );
    let wide = Equilibria {
        unstable_low_um: e.down_um + 2.0 * tol,
        ..e
    };
    let accepted = ctrl.calibrate(&CalibratedEquilibria {
        equilibria: wide,
        clamped: [false; 2],
    });
    assert_eq!(accepted, Ok(()));
}
