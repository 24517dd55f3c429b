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

/// A unique scratch folder for one test.
fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("dttm-sim-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Exit 2, the message names `names`, and nothing ran (no switch line).
fn refused(args: &[&str], names: &[&str]) -> String {
    let (code, text, err) = sim(args);
    assert_eq!(code, Some(2), "{args:?}: {text}{err}");
    for n in names {
        assert!(err.contains(n), "{args:?}: `{n}` not in: {err}");
    }
    assert!(
        !text.lines().any(|l| l.starts_with("switch")),
        "{args:?} ran: {text}"
    );
    err
}

#[test]
fn a_control_period_is_decimal_and_refused_unless_whole_naming_the_nearest_that_run() {
    refused(
        &["--period-us", "1.5", "--no-trace"],
        &[
            "--period-us 1.5",
            "1.5 us is not a whole number of microseconds",
            "use 1 or 2 us",
        ],
    );
    // 3 us is beyond what the paper tables' dynamics allow (2.15 us): 2 is the nearest.
    let err = refused(
        &["--period-us", "2.01", "--no-trace"],
        &["--period-us 2.01"],
    );
    assert!(
        err.contains("use 2 us") || err.contains("use 2 or 3 us"),
        "{err}"
    );
    for bad in ["-2", "0", "nan", "inf", "-inf", "two"] {
        refused(&["--period-us", bad, "--no-trace"], &["--period-us"]);
    }
    refused(
        &["--period-us", "-2", "--no-trace"],
        &["control period (-2 us) must be positive"],
    );
    // A period the controller refuses names the nearest one it accepts.
    let err = refused(
        &["--period-us", "10", "--sequence", "center,up", "--no-trace"],
        &["--period-us 10", "10 us"],
    );
    assert!(err.contains("use 2 us") || err.contains("use "), "{err}");
    // The sweep's periods too, before any row runs.
    refused(
        &["--random", "2", "--period-sweep", "1,1.5", "--no-trace"],
        &["--period-sweep 1.5", "use 1 or 2 us"],
    );
    refused(
        &["--random", "2", "--period-sweep", "-2,1", "--no-trace"],
        &["--period-sweep"],
    );
    // A whole period that is no whole number of integration steps: the nearest that is.
    refused(
        &[
            "--period-us",
            "2",
            "--dt-us",
            "0.3",
            "--firmware-without-dynamics",
            "--no-trace",
        ],
        &["control period (2 us)", "0.3 us", "use 3 us"],
    );
}

#[test]
fn a_fault_beyond_the_run_and_a_run_of_nothing_are_refused() {
    refused(
        &["--fault", "stuck@s9", "--no-trace"],
        &["--fault stuck@s9", "there is no switch 9", "4 switches"],
    );
    refused(
        &["--random", "3", "--fault", "shock@s3+5", "--no-trace"],
        &["--fault shock@s3+5", "--random 3 makes 3 switches"],
    );
    refused(
        &["--random", "0", "--no-trace"],
        &["--random", "at least 1"],
    );
    refused(
        &[
            "--random",
            "10",
            "--devices",
            "0",
            "--vary",
            "random",
            "--no-trace",
        ],
        &["--devices", "at least 1"],
    );
    refused(
        &[
            "--random",
            "10",
            "--devices",
            "11",
            "--vary",
            "random",
            "--no-trace",
        ],
        &["--devices 11", "give at most 10"],
    );
    refused(
        &["--random", "99999999999999", "--no-trace"],
        &["--random", "at most 1000000"],
    );
    // A fault at an absolute time after the run's end is reported (after the run).
    let (code, _, err) = sim(&[
        "--sequence",
        "center,up",
        "--fault",
        "stuck@999999",
        "--no-trace",
    ]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("--fault stuck@999999") && err.contains("never injected"),
        "{err}"
    );
}

#[test]
fn inputs_a_user_mistypes_exit_2_naming_them_before_anything_runs() {
    refused(
        &["--sequence", "center,sideways", "--no-trace"],
        &["--sequence center,sideways", "unknown state `sideways`"],
    );
    refused(&["--sequence", "", "--no-trace"], &["--sequence is empty"]);
    refused(
        &["--sequence", "center", "--no-trace"],
        &["--sequence center", "makes no switch"],
    );
    refused(
        &["--sequence", "center,up,up", "--no-trace"],
        &["--sequence center,up,up", "from up to up"],
    );
    refused(
        &["--fault", "stuck@-5", "--no-trace"],
        &["stuck@-5", "`-5` is not a time in us"],
    );
    refused(
        &["--fault", "dropout@s0:0", "--no-trace"],
        &["dropout@s0:0", "at least 1 us"],
    );
    refused(&["--seed", "-1", "--no-trace"], &["--seed", "whole number"]);
    refused(
        &["--device-design", "/nonexistent/device.toml", "--no-trace"],
        &["--device-design /nonexistent/device.toml"],
    );
    refused(&["--dt-us", "-0.1", "--no-trace"], &["--dt-us"]);
    refused(
        &["--dt-us", "1e-9", "--no-trace"],
        &["--dt-us", "at least 0.001 us"],
    );
    refused(&["--tol-e-gpa", "nan", "--no-trace"], &["--tol-e-gpa"]);
    // Output files that cannot be written: under a file, or a folder.
    let dir = scratch("unwritable");
    let file = dir.join("a-file");
    std::fs::write(&file, "x").unwrap();
    let under = file.join("plot.svg");
    let under = under.to_str().unwrap();
    refused(&["--plot", under], &["--plot", "is a file, not a folder"]);
    refused(
        &["--trace", dir.to_str().unwrap()],
        &["--trace", "is a folder"],
    );
    refused(
        &["--out-dir", file.to_str().unwrap()],
        &["--out-dir", "is a file, not a folder"],
    );
    assert!(!std::path::Path::new(under).exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// The trace CSV of one run: header, rows of fields.
fn trace_rows(args: &[&str], name: &str) -> (String, Vec<Vec<String>>, String) {
    let dir = scratch(name);
    let csv = dir.join("t.csv");
    let svg = dir.join("t.svg");
    let mut all: Vec<&str> = args.to_vec();
    all.extend([
        "--trace",
        csv.to_str().unwrap(),
        "--plot",
        svg.to_str().unwrap(),
    ]);
    let (code, text, err) = sim(&all);
    assert!(matches!(code, Some(0 | 1)), "{text}{err}");
    assert!(text.contains(&format!("plot: {}", svg.display())), "{text}");
    let body = std::fs::read_to_string(&csv).unwrap();
    let plot = std::fs::read_to_string(&svg).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    let mut lines = body.lines();
    let header = lines.next().unwrap().to_string();
    let rows = lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    (header, rows, plot + "\n" + &text)
}

#[test]
fn the_trace_has_the_sensor_reading_and_the_switch_number_after_the_old_columns() {
    let (header, rows, _) = trace_rows(
        &[
            "--sequence",
            "center,up,center",
            "--fault",
            "dropout@s0+10:30",
        ],
        "csv",
    );
    assert_eq!(
        header,
        "time_us,x_um,force_uN,state,command_uN,sensor_um,switch"
    );
    assert_eq!(header, dttm_firmware_sim::trace::CSV_HEADER);
    assert!(rows.iter().all(|r| r.len() == 7), "{:?}", rows[0]);
    let t = |r: &Vec<String>| r[0].parse::<f64>().unwrap();
    // The dropout: 30 us of no reading from 10 us into switch 0 (which starts at 0).
    let dropped: Vec<&Vec<String>> = rows.iter().filter(|r| r[5].is_empty()).collect();
    assert!(!dropped.is_empty());
    assert!(
        dropped.iter().all(|r| (10.0..=42.0).contains(&t(r))),
        "{dropped:?}"
    );
    // Elsewhere the reading is the position to within the sensor's noise and offset.
    for r in rows.iter().filter(|r| !r[5].is_empty()) {
        let x: f64 = r[1].parse().unwrap();
        let s: f64 = r[5].parse().unwrap();
        assert!((x - s).abs() < 0.3, "{r:?}");
    }
    // Switch numbers: 0 then 1, empty in the gap between them.
    let switches: Vec<&str> = rows.iter().map(|r| r[6].as_str()).collect();
    assert_eq!(switches.first(), Some(&"0"));
    assert_eq!(switches.last(), Some(&"1"));
    assert!(switches.contains(&""), "the gap between the switches");
    assert!(switches.iter().all(|s| ["", "0", "1"].contains(s)));
    // Open loop reads no sensor: the column is empty throughout.
    let (_, rows, _) = trace_rows(&["--sequence", "center,up", "--mode", "open"], "csv-open");
    assert!(rows.iter().all(|r| r.len() == 7 && r[5].is_empty()));
}

/// The shuttle's true states, as the switch lines report them (start: center).
fn reached_path(text: &str) -> String {
    let mut path = vec!["center".to_string()];
    for l in text.lines().filter(|l| l.starts_with("switch")) {
        let target = l
            .split("->")
            .nth(1)
            .unwrap()
            .split_whitespace()
            .next()
            .unwrap();
        let actual = l
            .split("shuttle in ")
            .nth(1)
            .unwrap()
            .split_whitespace()
            .next()
            .unwrap();
        path.push(if actual == target {
            actual.to_string()
        } else {
            format!("{actual} (not {target})")
        });
    }
    path.join(" \u{2192} ")
}

#[test]
fn the_plot_marks_each_switch_and_its_title_says_what_happened() {
    // Open loop: the shuttle does not go where it is told on the way back to center
    // (tables without dynamics carry no open-loop verdicts, so open loop tries those
    // switches instead of refusing them).
    let (_, _, out) = trace_rows(
        &[
            "--sequence",
            "center,up,down,center,up",
            "--mode",
            "open",
            "--firmware-without-dynamics",
        ],
        "plot-open",
    );
    let title = out
        .split("<title>")
        .nth(1)
        .and_then(|t| t.split("</title>").next())
        .unwrap();
    assert_ne!(title, "dttm-sim: center → up → down → center → up");
    let wrong = out.lines().filter(|l| l.contains("WRONG CLAIM")).count();
    let reached = out
        .lines()
        .filter(|l| l.contains("reached (unverified)"))
        .count();
    assert!(
        title.contains(&reached_path(&out)) || title.contains(&format!("{reached} of 4 switches")),
        "{title}"
    );
    assert!(out.contains(&reached_path(&out)), "the states reached");
    assert!(out.contains("commanded center → up → down → center → up"));
    if wrong > 0 {
        assert!(title.contains("false claim"), "{title}");
        assert!(out.contains(">wrong claim</text>") && out.contains("claims "));
    }
    for legend in ["switch start", "release"] {
        assert!(out.contains(&format!(">{legend}</text>")), "{legend}");
    }
    for s in ["s0", "s1", "s2", "s3"] {
        assert!(out.contains(&format!(">{s}</text>")), "{s}");
    }
    // Closed loop with a dead actuator: retries, then a reported fault.
    let (_, _, out) = trace_rows(
        &["--sequence", "center,up", "--fault", "dead-actuator@s0"],
        "plot-dead",
    );
    for legend in ["switch start", "release", "retry", "fault reported"] {
        assert!(out.contains(&format!(">{legend}</text>")), "{legend}");
    }
    assert!(out.contains("1 fault reported"), "the counts");
    // The stiff frame's tables without their return path: a release falls back.
    let design = format!("{}/../designs/stiff-frame.toml", env!("CARGO_MANIFEST_DIR"));
    let (_, _, out) = trace_rows(
        &[
            "--design",
            &design,
            "--firmware-without-return-path",
            "--sequence",
            "up,center,down,center,up,center",
        ],
        "plot-fell-back",
    );
    let fell = out
        .lines()
        .find(|l| l.starts_with("releases:"))
        .and_then(|l| l.split(" fell back").next())
        .and_then(|l| l.rsplit(", ").next())
        .and_then(|n| n.parse::<usize>().ok())
        .unwrap();
    assert_eq!(fell > 0, out.contains(">fell back</text>"), "{fell}");
}

/// The figure rows of a commissioning: name -> (measured, plant).
fn commissioning_figures(text: &str) -> Vec<(String, f64, f64)> {
    text.lines()
        .filter(|l| {
            let t = l.trim_start();
            ["stable ", "stiffness ", "threshold ", "point of no return "]
                .iter()
                .any(|p| t.starts_with(p))
        })
        .map(|l| {
            let (name, rest) = l.trim().split_at(l.trim().find(')').unwrap() + 1);
            let v: Vec<f64> = rest
                .split_whitespace()
                .take(2)
                .map(|x| x.parse().unwrap())
                .collect();
            (name.to_string(), v[0], v[1])
        })
        .collect()
}

#[test]
fn commission_measures_the_soft_corner_beside_its_truth_and_switches_by_it() {
    let dir = scratch("commission");
    let record = dir.join("soft.json");
    let (code, text, err) = sim(&[
        "--commission",
        "--vary",
        "soft",
        "--sequence",
        "center,up,down,center",
        "--no-trace",
        "--commission-record",
        record.to_str().unwrap(),
    ]);
    assert_eq!(code, Some(0), "{text}{err}");
    let json = std::fs::read_to_string(&record).unwrap();
    for key in [
        "\"stable_um\"",
        "\"threshold_un\"",
        "\"point_of_no_return_um\"",
    ] {
        assert!(json.contains(key), "{key} in {json}");
    }
    let _ = std::fs::remove_dir_all(&dir);
    assert!(
        text.contains("commissioning: ") && text.contains("calibrate_from"),
        "{text}"
    );
    let figures = commissioning_figures(&text);
    assert_eq!(figures.len(), 14, "{text}");
    for (name, measured, plant) in &figures {
        let ok = if name.starts_with("stable") {
            // The sensor's offset (0.045 um at most) and noise.
            (measured - plant).abs() < 0.1
        } else if name.starts_with("point of no return") {
            (measured - plant).abs() < 0.6
        } else {
            ((measured - plant) / plant).abs() < 0.02
        };
        assert!(ok, "{name}: measured {measured} against {plant}: {text}");
    }
    // The soft corner's thresholds lie below the nominal 35.07 uN, and were measured so.
    let (_, thr, _) = figures
        .iter()
        .find(|f| f.0.starts_with("threshold center -> up"))
        .unwrap();
    assert!(*thr < 34.0, "{text}");
    exit_matches_summary(code, &text);
    // A run with commissioning: a row without and a row with, and the worst figures.
    let (code, text, err) = sim(&["--commission", "--random", "60", "--no-trace"]);
    assert_eq!(code, Some(0), "{text}{err}");
    let header = text.lines().find(|l| l.starts_with("mode")).unwrap();
    assert!(header.contains(" comm "), "{text}");
    let rows: Vec<&str> = text.lines().filter(|l| l.starts_with("closed")).collect();
    assert_eq!(rows.len(), 2, "{text}");
    assert!(
        rows[0].contains(" no ") && rows[1].contains(" yes "),
        "{text}"
    );
    assert!(
        text.contains("commissioned 1 device(s) (0 refused)"),
        "{text}"
    );
    // Without --commission the table keeps its columns.
    let (_, text, _) = sim(&["--random", "4", "--no-trace"]);
    let header = text.lines().find(|l| l.starts_with("mode")).unwrap();
    assert!(!header.contains("comm"), "{text}");
    // A drive that delivers nothing from the start: the commissioning reports a stuck
    // shuttle (a position sensor cannot tell the two apart), and nothing is switched.
    let (code, text, err) = sim(&[
        "--commission",
        "--fault",
        "dead-actuator@0",
        "--sequence",
        "center,up",
        "--no-trace",
    ]);
    assert_eq!(code, Some(1), "{text}{err}");
    assert!(
        text.contains("commissioning: the commissioning refused the device")
            && text.contains("no switch made"),
        "{text}"
    );
    assert!(!text.lines().any(|l| l.starts_with("switch")), "{text}");
    // Open loop has no sensor to commission with.
    refused(
        &["--commission", "--mode", "open", "--no-trace"],
        &["--commission", "closed loop only"],
    );
}
