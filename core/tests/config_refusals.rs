//! `Controller::new` refuses impossible configurations and names the transition.
mod common;

use common::limits;
use dttm_core::controller::{
    ActuatorLimits, ConfigError, ConfigReason, Controller, ControllerConfig, Mode, Route,
};
use dttm_core::devices::PAPER_2009;
use dttm_core::table::State;

fn cfg_with(l: ActuatorLimits, mode: Mode) -> ControllerConfig {
    ControllerConfig::default_for(&PAPER_2009, l, mode)
}

fn refuse(cfg: ControllerConfig) -> ConfigError {
    match Controller::new(&PAPER_2009, cfg, State::Center) {
        Ok(_) => panic!("accepted {cfg:?}"),
        Err(e) => e,
    }
}

#[test]
fn the_default_config_is_accepted_in_both_modes() {
    for mode in [Mode::OpenLoop, Mode::ClosedLoop] {
        assert!(Controller::new(&PAPER_2009, cfg_with(limits(), mode), State::Center).is_ok());
    }
}

#[test]
fn too_weak_upwards_names_center_to_up() {
    let mut l = limits();
    l.max_up_un = 30.0;
    let e = refuse(cfg_with(l, Mode::OpenLoop));
    assert_eq!(e.transition, Some((State::Center, State::Up)));
    match e.reason {
        ConfigReason::BeyondReach {
            needed_un,
            available_un,
        } => {
            assert!(needed_un > 35.0, "{needed_un}");
            assert_eq!(available_un, 30.0);
        }
        r => panic!("{r:?}"),
    }
    assert!(e.to_string().starts_with("center -> up:"), "{e}");
}

#[test]
fn too_weak_downwards_names_center_to_down() {
    let mut l = limits();
    l.max_down_un = 35.0;
    let e = refuse(cfg_with(l, Mode::ClosedLoop));
    assert_eq!(e.transition, Some((State::Center, State::Down)));
    assert!(
        matches!(e.reason, ConfigReason::BeyondReach { available_un, .. } if available_un == -35.0)
    );
}

#[test]
fn a_margin_that_fills_the_up_center_window_names_it() {
    // The up -> center window of the paper's device is about 10.2 uN wide.
    let mut cfg = cfg_with(limits(), Mode::OpenLoop);
    cfg.force_margin_un = 5.0;
    cfg.limits.max_up_un = 45.0;
    let e = refuse(cfg);
    assert_eq!(e.transition, Some((State::Up, State::Center)));
    match e.reason {
        ConfigReason::WindowTooNarrow {
            width_un,
            needed_un,
        } => {
            assert!((width_un - 10.17).abs() < 0.05, "{width_un}");
            assert!((needed_un - 10.2).abs() < 1e-4, "{needed_un}");
        }
        r => panic!("{r:?}"),
    }
    assert!(e.to_string().contains("up -> center"), "{e}");
}

#[test]
fn a_coarse_actuator_is_refused_for_the_narrow_window() {
    let mut l = limits();
    l.resolution_un = 9.0;
    let mut cfg = cfg_with(l, Mode::ClosedLoop);
    cfg.force_margin_un = 1.0;
    let e = refuse(cfg);
    assert_eq!(e.transition, Some((State::Up, State::Center)));
    assert!(matches!(e.reason, ConfigReason::WindowTooNarrow { .. }));
}

#[test]
fn direct_route_needs_the_direct_push() {
    // Reaches center -> down with 1 uN margin but not a direct push with 3 uN margin.
    let mut cfg = cfg_with(limits(), Mode::ClosedLoop);
    cfg.route = Route::Direct;
    cfg.limits.max_down_un = 36.5;
    cfg.force_margin_un = 1.0;
    assert!(Controller::new(&PAPER_2009, cfg, State::Up).is_ok());
    cfg.limits.max_down_un = 35.5;
    let e = refuse(cfg);
    assert_eq!(e.transition, Some((State::Center, State::Down)));
}

#[test]
fn bad_numbers_are_refused_by_field() {
    let base = cfg_with(limits(), Mode::ClosedLoop);
    type Breaker = Box<dyn Fn(&mut ControllerConfig)>;
    let cases: Vec<(&str, Breaker)> = vec![
        (
            "limits.max_up_un",
            Box::new(|c| c.limits.max_up_un = f32::NAN),
        ),
        (
            "limits.max_up_un",
            Box::new(|c| c.limits.max_up_un = f32::INFINITY),
        ),
        (
            "limits.max_down_un",
            Box::new(|c| c.limits.max_down_un = -1.0),
        ),
        (
            "limits.max_down_un",
            Box::new(|c| c.limits.max_down_un = 0.0),
        ),
        (
            "limits.resolution_un",
            Box::new(|c| c.limits.resolution_un = -0.1),
        ),
        (
            "limits.resolution_un",
            Box::new(|c| c.limits.resolution_un = f32::NAN),
        ),
        (
            "force_margin_un",
            Box::new(|c| c.force_margin_un = f32::NAN),
        ),
        ("force_margin_un", Box::new(|c| c.force_margin_un = -1.0)),
        (
            "verify_tolerance_um",
            Box::new(|c| c.verify_tolerance_um = 0.0),
        ),
        (
            "verify_tolerance_um",
            Box::new(|c| c.verify_tolerance_um = 50.0),
        ),
        (
            "verify_tolerance_um",
            Box::new(|c| c.verify_tolerance_um = f32::NEG_INFINITY),
        ),
        (
            "brake_gain_un_us_per_um",
            Box::new(|c| c.brake_gain_un_us_per_um = f32::NAN),
        ),
        ("hold_us", Box::new(|c| c.hold_us = 0)),
        ("settle_us", Box::new(|c| c.settle_us = 0)),
        ("timeout_us", Box::new(|c| c.timeout_us = 0)),
        ("max_tries", Box::new(|c| c.max_tries = 0)),
        ("stale_after_us", Box::new(|c| c.stale_after_us = 0)),
        ("period_us", Box::new(|c| c.period_us = 0)),
    ];
    for (field, break_it) in cases {
        let mut cfg = base;
        break_it(&mut cfg);
        let e = refuse(cfg);
        assert_eq!(e.transition, None);
        assert_eq!(e.reason, ConfigReason::BadNumber { field }, "{cfg:?}");
        assert!(e.to_string().contains(field));
    }
}

#[test]
fn a_period_longer_than_the_dynamics_allow_is_refused_with_the_period_needed() {
    use dttm_core::controller::ConfigReason;
    use dttm_core::table::DeviceTable;
    let d = PAPER_2009
        .dynamics
        .expect("the paper's design has [dynamics]");
    let mut cfg = ControllerConfig::default_for(&PAPER_2009, limits(), Mode::ClosedLoop);
    assert!(cfg.period_us as f32 <= d.max_period_us, "{cfg:?}");
    assert!(Controller::new(&PAPER_2009, cfg, State::Center).is_ok());
    cfg.period_us = 10;
    let err = Controller::new(&PAPER_2009, cfg, State::Center).unwrap_err();
    assert_eq!(err.transition, None);
    match err.reason {
        ConfigReason::PeriodTooLong {
            period_us,
            max_period_us,
        } => {
            assert_eq!(period_us, 10);
            assert_eq!(max_period_us, d.max_period_us);
        }
        other => panic!("refused for {other:?}, not the period"),
    }
    let text = err.to_string();
    assert!(
        text.contains("10 us") && text.contains(&format!("{}", d.max_period_us)),
        "{text}"
    );
    // Open loop does not step at the period: not refused for it.
    let mut open = ControllerConfig::default_for(&PAPER_2009, limits(), Mode::OpenLoop);
    open.period_us = 10;
    assert!(Controller::new(&PAPER_2009, open, State::Center).is_ok());
    // A table without dynamics: no period is refused for its length.
    static UNKNOWN: DeviceTable = DeviceTable {
        dynamics: None,
        ..PAPER_2009
    };
    let mut cfg = ControllerConfig::default_for(&UNKNOWN, limits(), Mode::ClosedLoop);
    assert_eq!(cfg.period_us, dttm_core::controller::DEFAULT_PERIOD_US);
    cfg.period_us = 10;
    assert!(Controller::new(&UNKNOWN, cfg, State::Center).is_ok());
}
