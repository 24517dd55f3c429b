//! The `dttm-sim` binary: per-switch lines, summary, trace files, exit status.
use std::process::Command;

#[test]
fn a_sequence_prints_each_switch_writes_the_trace_and_exits_0() {
    let dir = std::env::temp_dir().join(format!("dttm-sim-cli-{}", std::process::id()));
    let out = Command::new(env!("CARGO_BIN_EXE_dttm-sim"))
        .args(["--sequence", "center,up,down", "--seed", "1", "--out-dir"])
        .arg(&dir)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{text}");
    assert_eq!(
        text.lines().filter(|l| l.starts_with("switch")).count(),
        2,
        "{text}"
    );
    assert!(
        text.contains("center -> up") && text.contains("verified"),
        "{text}"
    );
    assert!(text.contains("summary: 2 switches, 2 reached"), "{text}");
    let csv = std::fs::read_to_string(dir.join("dttm-sim-trace.csv")).unwrap();
    assert!(csv.starts_with("time_us,x_um,force_uN,state"));
    assert!(csv.lines().count() > 100);
    let svg = std::fs::read_to_string(dir.join("dttm-sim-trace.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("<polyline"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_dead_actuator_exits_1_and_a_bad_state_exits_2() {
    let out = Command::new(env!("CARGO_BIN_EXE_dttm-sim"))
        .args([
            "--sequence",
            "up",
            "--fault",
            "dead-actuator@s0",
            "--no-trace",
        ])
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    let out = Command::new(env!("CARGO_BIN_EXE_dttm-sim"))
        .args(["--sequence", "sideways", "--no-trace"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown state"));
}

fn sim(args: &[&str]) -> (Option<i32>, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_dttm-sim"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn measured_path() -> String {
    format!(
        "{}/../designs/paper-2009-measured.toml",
        env!("CARGO_MANIFEST_DIR")
    )
}

/// Exit 0 exactly when the summary says every switch succeeded.
fn exit_matches_summary(code: Option<i32>, text: &str) {
    let line = text
        .lines()
        .find(|l| l.starts_with("summary:"))
        .unwrap_or_else(|| panic!("no summary line: {text}"));
    let all = line.contains("success rate 100.00 %");
    assert_eq!(code, Some(if all { 0 } else { 1 }), "{text}");
}

#[test]
fn the_plant_can_be_another_model_or_design_than_the_tables() {
    let (code, text, err) = sim(&[
        "--sequence",
        "center,up,center",
        "--device-model",
        "beam",
        "--no-trace",
    ]);
    let plant = text
        .lines()
        .find(|l| l.starts_with("plant:"))
        .unwrap_or_else(|| panic!("{text}{err}"));
    assert!(
        plant.contains("beam model") && plant.contains("18.076"),
        "{plant}"
    );
    // The paper's design file gives its [dynamics] (20 ng, 0.45 uN us/um) or the defaults
    // (the same values) stand in.
    let source = if dttm_tables::design::Design::paper_2009().dynamics.is_some() {
        "[dynamics]"
    } else {
        "defaults"
    };
    assert!(
        plant.contains("mass 20.00 ng, damping 0.450 uN us/um") && plant.contains(source),
        "{plant}"
    );
    let fw = text.lines().find(|l| l.starts_with("firmware:")).unwrap();
    assert!(
        fw.contains("\"paper-2009\" (PRBM model") && fw.contains("20.953"),
        "{fw}"
    );
    // The controller's default period for the paper's tables (from their dynamics).
    use dttm_core::controller::{ControllerConfig, Mode};
    let period = ControllerConfig::default_for(
        &dttm_core::devices::PAPER_2009,
        dttm_firmware_sim::sim::SimConfig::paper(Mode::ClosedLoop).actuator_limits(),
        Mode::ClosedLoop,
    )
    .period_us;
    assert!(fw.contains(&format!("control period {period} us")), "{fw}");
    exit_matches_summary(code, &text);
    assert!(!text.contains("WRONG CLAIM"), "{text}");

    let m = measured_path();
    let (code, text, _) = sim(&[
        "--sequence",
        "center,up,center",
        "--device-design",
        &m,
        "--no-trace",
    ]);
    let plant = text.lines().find(|l| l.starts_with("plant:")).unwrap();
    assert!(
        plant.contains("\"paper-2009-measured\", prbm model") && plant.contains("19.650"),
        "{plant}"
    );
    exit_matches_summary(code, &text);
}

#[test]
fn bad_device_options_and_refused_periods_exit_2_naming_them() {
    let (code, _, err) = sim(&["--device-design", "/nonexistent/device.toml", "--no-trace"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("/nonexistent/device.toml"), "{err}");
    let (code, _, err) = sim(&["--device-model", "wood", "--no-trace"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("wood"), "{err}");
    let (code, _, err) = sim(&["--period-us", "0", "--no-trace"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("control period (0 us)"), "{err}");
    let (code, _, err) = sim(&["--period-us", "1", "--dt-us", "0.3", "--no-trace"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("control period (1 us)") && err.contains("0.3 us"),
        "{err}"
    );
    // A 10 us period: longer than the paper table's dynamics allow (they say so once the
    // table carries them). The tool reports what dttm-core's `Controller::new` decides:
    // a refusal exits 2 naming the period; an accepted period runs (exit 0 or 1).
    use dttm_core::controller::{Controller, ControllerConfig, Mode};
    let table = &dttm_core::devices::PAPER_2009;
    let mut cfg = ControllerConfig::default_for(
        table,
        dttm_firmware_sim::sim::SimConfig::paper(Mode::ClosedLoop).actuator_limits(),
        Mode::ClosedLoop,
    );
    cfg.period_us = 10;
    let refused = Controller::new(table, cfg, dttm_core::table::State::Center).is_err();
    let (code, _, err) = sim(&["--period-us", "10", "--sequence", "center,up", "--no-trace"]);
    if refused {
        assert_eq!(code, Some(2), "{err}");
        assert!(err.contains("10 us"), "{err}");
    } else {
        assert!(matches!(code, Some(0 | 1)), "{err}");
    }
    // Without the tables' dynamics nothing refuses it: the run says so and runs.
    let (code, text, err) = sim(&[
        "--period-us",
        "10",
        "--firmware-without-dynamics",
        "--sequence",
        "center,up",
        "--no-trace",
    ]);
    assert!(matches!(code, Some(0 | 1)), "{err}");
    let fw = text.lines().find(|l| l.starts_with("firmware:")).unwrap();
    assert!(
        fw.contains("no dynamics") && fw.contains("control period 10 us"),
        "{fw}"
    );
    // A sweep needs --random, and takes no --period-us beside it.
    let (code, _, _) = sim(&["--period-sweep", "1,2", "--no-trace"]);
    assert_eq!(code, Some(2));
    let (code, _, _) = sim(&[
        "--random",
        "2",
        "--period-sweep",
        "1,2",
        "--period-us",
        "1",
        "--no-trace",
    ]);
    assert_eq!(code, Some(2));
}

#[test]
fn a_period_sweep_prints_one_line_per_period_and_the_longest_that_keeps_99_9() {
    let (code, text, err) = sim(&[
        "--random",
        "6",
        "--period-sweep",
        "1,2",
        "--seed",
        "1",
        "--no-trace",
    ]);
    let rows: Vec<&str> = text
        .lines()
        .filter(|l| l.starts_with("closed  nominal"))
        .collect();
    assert_eq!(rows.len(), 2, "{text}{err}");
    for (row, period) in rows.iter().zip(["1", "2"]) {
        let cols: Vec<&str> = row.split_whitespace().collect();
        assert_eq!(cols[2], period, "{row}");
        assert_eq!(cols[3], "6", "{row}");
    }
    assert!(
        text.contains("longest swept period keeping >= 99.9 %"),
        "{text}"
    );
    // Exit 0 only when every period kept every switch.
    let all = rows
        .iter()
        .all(|r| r.split_whitespace().nth(4) == Some("100.00"));
    assert_eq!(code, Some(if all { 0 } else { 1 }), "{text}");
}
