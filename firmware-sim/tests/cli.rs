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
