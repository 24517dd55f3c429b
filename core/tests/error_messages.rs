//! Every error of dttm-core displays the message it always has (tests, the simulator and
//! the firmware image print them), and none reports a source: an error chain prints each
//! message once.
use core::error::Error;

use dttm_core::calibration::CalibrationError;
use dttm_core::controller::{CalibrateError, CommandError, ConfigError, ConfigReason, Fault};
use dttm_core::memory::MemoryError;
use dttm_core::table::{State, TableError};

/// `e` displays as `want` and has no source.
fn says<E: Error>(e: E, want: &str) {
    assert_eq!(e.to_string(), want, "{e:?}");
    assert!(e.source().is_none(), "{e:?} reports a source");
}

#[test]
fn table_errors() {
    says(TableError::NotFinite, "position is not a number");
    says(
        TableError::BelowRange,
        "position lies below the table's range",
    );
    says(
        TableError::AboveRange,
        "position lies above the table's range",
    );
}

#[test]
fn command_and_calibrate_errors() {
    says(CommandError::Busy, "a switch is running");
    says(
        CommandError::UnknownState,
        "the state is unknown after a fault",
    );
    // A refused calibration says what its cause says.
    says(
        CalibrateError::Command(CommandError::Busy),
        "a switch is running",
    );
    says(
        CalibrateError::Calibration(CalibrationError::Unusable),
        "the calibrated equilibria do not suit the controller",
    );
    assert_eq!(
        CalibrateError::from(CommandError::Busy),
        CalibrateError::Command(CommandError::Busy)
    );
    assert_eq!(
        CalibrateError::from(CalibrationError::Unusable),
        CalibrateError::Calibration(CalibrationError::Unusable)
    );
}

#[test]
fn calibration_errors() {
    says(
        CalibrationError::NotFinite { state: State::Up },
        "the up settle position is not a finite number",
    );
    says(
        CalibrationError::OutOfBounds {
            state: State::Down,
            x_um: -20.5,
            bound_um: 1.25,
        },
        "the down settle position -20.5 um lies more than 1.25 um from the table's",
    );
    says(
        CalibrationError::NoMeasurements,
        "no settle position was measured",
    );
    says(
        CalibrationError::Unusable,
        "the calibrated equilibria do not suit the controller",
    );
}

#[test]
fn faults() {
    says(Fault::SensorNotFinite, "position reading is not a number");
    says(Fault::SensorOutOfRange, "position reading is implausible");
    says(Fault::SensorStale, "position reading is stale");
    says(
        Fault::SensorFromFuture,
        "position reading is from the future",
    );
    says(Fault::SensorFailed, "position sensor failed");
    says(Fault::ActuatorFailed, "actuator failed");
    says(Fault::ClockStalled, "clock stopped advancing");
    says(
        Fault::Command(CommandError::Busy),
        "command refused: a switch is running",
    );
    says(
        Fault::NoProgress {
            from: State::Center,
            to: State::Up,
        },
        "center -> up: no release point within the timeout",
    );
    says(
        Fault::WrongState {
            expected: State::Up,
            found: State::Center,
        },
        "came to rest center, expected up",
    );
    says(
        Fault::NotAtStablePoint {
            state: State::Down,
            x_um: -3.5,
        },
        "came to rest at -3.5 um, too far from the down stable point",
    );
    says(
        Fault::TriesExhausted {
            target: State::Down,
            found: State::Up,
            tries: 3,
        },
        "3 tries to reach down failed; at up",
    );
    says(
        Fault::NotAtRest { x_um: 12.25 },
        "the shuttle did not come to rest (last at 12.25 um)",
    );
}

#[test]
fn config_errors_name_the_transition_only_when_they_have_one() {
    let cases = [
        (
            ConfigReason::BadNumber { field: "settle_us" },
            "settle_us is not a finite number in its allowed range",
        ),
        (
            ConfigReason::BeyondReach {
                needed_un: 50.5,
                available_un: 45.0,
            },
            "needs 50.5 uN but the actuator reaches only 45 uN",
        ),
        (
            ConfigReason::WindowTooNarrow {
                width_un: 1.5,
                needed_un: 2.25,
            },
            "force window is 1.5 uN wide, narrower than resolution + 2 * margin = 2.25 uN",
        ),
        (ConfigReason::BadTable, "the device table is inconsistent"),
        (
            ConfigReason::RobustWindowEmpty {
                force_min_un: 30.5,
                force_max_un: 29.75,
            },
            "the robust window is empty (30.5 .. 29.75 uN): no single constant force switches every device of the table's population open-loop",
        ),
        (
            ConfigReason::PeriodTooLong {
                period_us: 5,
                max_period_us: 2.5,
            },
            "a control period of 5 us is too long for this device: its dynamics need a period of at most 2.5 us",
        ),
    ];
    for (reason, text) in cases {
        says(reason, text);
        says(
            ConfigError {
                transition: None,
                reason,
            },
            text,
        );
        says(
            ConfigError {
                transition: Some((State::Up, State::Center)),
                reason,
            },
            &format!("up -> center: {text}"),
        );
    }
}

#[test]
fn memory_errors() {
    says(MemoryError::NoSuchCell { cell: 7 }, "no cell 7");
    says(MemoryError::Journal, "journal failed");
    says(MemoryError::Sensor { cell: 3 }, "sensor of cell 3 failed");
    says(
        MemoryError::Switch {
            cell: 2,
            target: State::Up,
            fault: Fault::SensorStale,
        },
        "writing up to cell 2 failed: position reading is stale",
    );
    says(
        MemoryError::Verify {
            cell: 1,
            target: State::Down,
            found: State::Center,
        },
        "cell 1 reads center after writing down",
    );
}
