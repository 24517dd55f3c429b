//! The event log keeps the newest EVENT_CAPACITY events, drops the oldest when full and
//! counts what it dropped.
use dttm_core::controller::{
    ActuatorLimits, Controller, ControllerConfig, Event, Inputs, Mode, EVENT_CAPACITY,
};
use dttm_core::devices::PAPER_2009;
use dttm_core::table::{DeviceTable, State};

/// The paper's tables without their dynamics: no open-loop verdicts, so open loop makes
/// (unverified) the up -> center switches this log test cycles through.
static NO_DYNAMICS: DeviceTable = DeviceTable {
    dynamics: None,
    ..PAPER_2009
};

#[test]
fn a_full_log_drops_the_oldest_and_counts() {
    let limits = ActuatorLimits {
        max_up_un: 45.0,
        max_down_un: 45.0,
        resolution_un: 0.2,
    };
    let cfg = ControllerConfig::default_for(&NO_DYNAMICS, limits, Mode::OpenLoop);
    let mut ctrl = Controller::new(&NO_DYNAMICS, cfg, State::Center).unwrap();
    let mut now = 0;
    let mut switches = 0u64;
    // Each open-loop leg logs 3 events (started, released, unverified).
    for target in [State::Up, State::Center].iter().cycle().take(20) {
        ctrl.command(*target, now).unwrap();
        loop {
            let out = ctrl.step(now, Inputs::default());
            if out.done.is_some() {
                break;
            }
            now = out.next_step_at_us;
        }
        switches += 1;
    }
    assert_eq!(ctrl.events().len(), EVENT_CAPACITY);
    assert_eq!(
        u64::from(ctrl.events_dropped()),
        3 * switches - EVENT_CAPACITY as u64
    );
    // The newest is kept: the last switch ended unverified in center.
    assert!(matches!(
        ctrl.events().back(),
        Some(Event::Unverified { state: State::Center, at_us }) if *at_us == now
    ));
    let first = ctrl.pop_event().unwrap();
    assert!(
        !matches!(first, Event::SwitchStarted { at_us: 0, .. }),
        "the oldest was dropped"
    );
    assert_eq!(ctrl.events().len(), EVENT_CAPACITY - 1);
}
