//! Open loop with robust windows: a table that carries them switches with them (the
//! middle of a bounded robust window, the robust threshold plus margin of an unbounded
//! one), closed loop keeps the nominal windows, and an empty robust window is refused by
//! name.
mod common;

use common::limits;
use dttm_core::controller::{ConfigReason, Controller, ControllerConfig, Mode};
use dttm_core::devices::PAPER_2009;
use dttm_core::table::{DeviceTable, State, SwitchWindow};

const fn window(from: State, to: State, lo: Option<f32>, hi: Option<f32>) -> SwitchWindow {
    SwitchWindow {
        from,
        to,
        force_min_un: lo,
        force_max_un: hi,
    }
}

/// The paper's device with robust windows a few uN inside its nominal ones (the nominal
/// up -> center window is about -35.1 .. -22.5 uN).
static ROBUST: DeviceTable = DeviceTable {
    robust_windows: Some([
        window(State::Center, State::Up, Some(37.0), None),
        window(State::Center, State::Down, None, Some(-37.0)),
        window(State::Up, State::Center, Some(-31.0), Some(-27.0)),
        window(State::Down, State::Center, Some(27.0), Some(31.0)),
        window(State::Up, State::Down, None, Some(-37.0)),
        window(State::Down, State::Up, Some(37.0), None),
    ]),
    ..PAPER_2009
};

/// The same with an empty up -> center robust window (bounds crossed).
static EMPTY_UP_CENTER: DeviceTable = DeviceTable {
    robust_windows: Some([
        window(State::Center, State::Up, Some(37.0), None),
        window(State::Center, State::Down, None, Some(-37.0)),
        window(State::Up, State::Center, Some(-28.0), Some(-29.5)),
        window(State::Down, State::Center, Some(27.0), Some(31.0)),
        window(State::Up, State::Down, None, Some(-37.0)),
        window(State::Down, State::Up, Some(37.0), None),
    ]),
    ..PAPER_2009
};

fn config(table: &DeviceTable, mode: Mode) -> ControllerConfig {
    let mut cfg = ControllerConfig::default_for(table, limits(), mode);
    cfg.force_margin_un = 0.5;
    cfg.limits.resolution_un = 0.2;
    cfg
}

#[test]
fn open_loop_switches_with_the_robust_windows() {
    let cfg = config(&ROBUST, Mode::OpenLoop);
    let ctrl = Controller::new(&ROBUST, cfg, State::Center).unwrap();
    let keep = cfg.force_margin_un + 0.5 * cfg.limits.resolution_un;
    let f = ctrl.planned_force_un(State::Center, State::Up).unwrap();
    assert!((f - (37.0 + keep)).abs() < 1e-4, "{f}");
    let f = ctrl.planned_force_un(State::Center, State::Down).unwrap();
    assert!((f + 37.0 + keep).abs() < 1e-4, "{f}");
    let f = ctrl.planned_force_un(State::Up, State::Center).unwrap();
    assert!((f + 29.0).abs() < 1e-4, "{f}");
    let f = ctrl.planned_force_un(State::Down, State::Center).unwrap();
    assert!((f - 29.0).abs() < 1e-4, "{f}");
    // Every planned force lies inside both the robust and the nominal window.
    for (r, n) in ROBUST
        .robust_windows
        .unwrap()
        .iter()
        .zip(PAPER_2009.windows.iter())
    {
        if let Some(f) = ctrl.planned_force_un(r.from, r.to) {
            assert!(r.admits(f) && n.admits(f), "{f}: {r:?} {n:?}");
        }
    }
    assert_eq!(
        ROBUST.robust_window(State::Up, State::Center),
        Some(&window(State::Up, State::Center, Some(-31.0), Some(-27.0)))
    );
    assert_eq!(PAPER_2009.robust_window(State::Up, State::Center), None);
}

#[test]
fn closed_loop_keeps_the_nominal_windows() {
    let robust =
        Controller::new(&ROBUST, config(&ROBUST, Mode::ClosedLoop), State::Center).unwrap();
    let plain = Controller::new(
        &PAPER_2009,
        config(&PAPER_2009, Mode::ClosedLoop),
        State::Center,
    )
    .unwrap();
    for w in PAPER_2009.windows.iter() {
        assert_eq!(
            robust.force_range_un(w.from, w.to),
            plain.force_range_un(w.from, w.to)
        );
    }
    // The empty robust window does not matter to closed loop either.
    assert!(Controller::new(
        &EMPTY_UP_CENTER,
        config(&EMPTY_UP_CENTER, Mode::ClosedLoop),
        State::Center
    )
    .is_ok());
}

#[test]
fn an_empty_robust_window_is_refused_by_name() {
    let e = Controller::new(
        &EMPTY_UP_CENTER,
        config(&EMPTY_UP_CENTER, Mode::OpenLoop),
        State::Center,
    )
    .unwrap_err();
    assert_eq!(e.transition, Some((State::Up, State::Center)));
    assert_eq!(
        e.reason,
        ConfigReason::RobustWindowEmpty {
            force_min_un: -28.0,
            force_max_un: -29.5
        }
    );
    let text = e.to_string();
    assert!(
        text.starts_with("up -> center: ") && text.contains("empty"),
        "{text}"
    );
}

#[test]
fn a_robust_window_narrower_than_margin_and_resolution_is_refused() {
    static NARROW: DeviceTable = DeviceTable {
        robust_windows: Some([
            window(State::Center, State::Up, Some(37.0), None),
            window(State::Center, State::Down, None, Some(-37.0)),
            window(State::Up, State::Center, Some(-29.0), Some(-28.5)),
            window(State::Down, State::Center, Some(27.0), Some(31.0)),
            window(State::Up, State::Down, None, Some(-37.0)),
            window(State::Down, State::Up, Some(37.0), None),
        ]),
        ..PAPER_2009
    };
    let e = Controller::new(&NARROW, config(&NARROW, Mode::OpenLoop), State::Center).unwrap_err();
    assert_eq!(e.transition, Some((State::Up, State::Center)));
    assert!(
        matches!(e.reason, ConfigReason::WindowTooNarrow { .. }),
        "{e}"
    );
}

#[test]
fn robust_windows_out_of_the_nominal_order_are_a_bad_table() {
    static SWAPPED: DeviceTable = DeviceTable {
        robust_windows: Some([
            window(State::Center, State::Down, None, Some(-37.0)),
            window(State::Center, State::Up, Some(37.0), None),
            window(State::Up, State::Center, Some(-31.0), Some(-27.0)),
            window(State::Down, State::Center, Some(27.0), Some(31.0)),
            window(State::Up, State::Down, None, Some(-37.0)),
            window(State::Down, State::Up, Some(37.0), None),
        ]),
        ..PAPER_2009
    };
    let e = Controller::new(&SWAPPED, config(&SWAPPED, Mode::OpenLoop), State::Center).unwrap_err();
    assert_eq!(e.reason, ConfigReason::BadTable);
}
