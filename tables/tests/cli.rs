//! The `dttm` tool end to end, through `cli::run` in-process (and once as a process):
//! exit statuses, messages, the JSON contract of docs/design-files.md, the CSV, the plot.
#![cfg(feature = "cli")]

use dttm_tables::design::PAPER_2009_TOML;
use serde_json::Value;
use std::path::PathBuf;

mod common;
use common::dttm;

fn temp_path(tag: &str, ext: &str) -> PathBuf {
    common::temp_path("cli", tag, ext)
}

/// Writes the paper's design with one textual replacement into a fresh temp file.
fn design_file(tag: &str, from: &str, to: &str) -> PathBuf {
    assert!(
        PAPER_2009_TOML.contains(from),
        "{from:?} is not in the paper design"
    );
    let path = temp_path(tag, "toml");
    std::fs::write(&path, PAPER_2009_TOML.replace(from, to)).unwrap();
    path
}

fn soft_frame_design() -> PathBuf {
    design_file("soft", "a_um = 5.0", "a_um = 20.0")
}

fn json(text: &str) -> Value {
    serde_json::from_str(text).unwrap_or_else(|e| panic!("not JSON ({e}): {text}"))
}

fn transition<'a>(doc: &'a Value, from: &str, to: &str) -> &'a Value {
    doc["transitions"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["from"] == from && t["to"] == to)
        .unwrap_or_else(|| panic!("no {from} -> {to} in {doc}"))
}

#[test]
fn check_json_on_the_paper_design() {
    let r = dttm(&["check", "--json"]);
    assert_eq!(r.code, 0, "{}", r.err);
    let doc = json(&r.out);
    assert_eq!(doc["tristable"], true);

    let eq = doc["equilibria"].as_array().unwrap();
    let kinds: Vec<&str> = eq.iter().map(|e| e["kind"].as_str().unwrap()).collect();
    assert_eq!(
        kinds,
        ["stable", "unstable", "stable", "unstable", "stable"],
        "{doc}"
    );
    let stable: Vec<f64> = eq
        .iter()
        .filter(|e| e["kind"] == "stable")
        .map(|e| e["x_um"].as_f64().unwrap())
        .collect();
    for (got, paper) in stable.iter().zip([-21.1, 0.0, 21.1]) {
        assert!((got - paper).abs() < 0.2, "stable at {got}, paper {paper}");
    }

    let ts = doc["transitions"].as_array().unwrap();
    assert_eq!(ts.len(), 6, "{doc}");
    let num = |v: &Value| {
        v.as_f64()
            .unwrap_or_else(|| panic!("expected a number, got {v}"))
    };

    let cu = transition(&doc, "center", "up");
    let threshold_up = num(&cu["force_min_uN"]);
    assert!(threshold_up > 0.0);
    assert!(cu["force_max_uN"].is_null());
    // The independent implementation's values (docs/validation.md): a peak of about 35.1 uN near +4.75 um.
    assert!((threshold_up - 35.1).abs() < 1.0, "{threshold_up}");

    let cd = transition(&doc, "center", "down");
    assert!(cd["force_min_uN"].is_null());
    let threshold_down = num(&cd["force_max_uN"]);
    assert!(threshold_down < 0.0);
    assert!(
        (threshold_down + threshold_up).abs() < 1e-6,
        "symmetric device"
    );

    let uc = transition(&doc, "up", "center");
    let (lo, hi) = (num(&uc["force_min_uN"]), num(&uc["force_max_uN"]));
    assert!(lo < hi && hi < 0.0, "up -> center window [{lo}, {hi}]");
    assert!(
        (lo - threshold_down).abs() < 1e-9,
        "far bound is the C -> D threshold"
    );

    let dc = transition(&doc, "down", "center");
    let (lo, hi) = (num(&dc["force_min_uN"]), num(&dc["force_max_uN"]));
    assert!(0.0 < lo && lo < hi, "down -> center window [{lo}, {hi}]");

    let ud = transition(&doc, "up", "down");
    assert!(ud["force_min_uN"].is_null() && num(&ud["force_max_uN"]) < 0.0);
    let du = transition(&doc, "down", "up");
    assert!(du["force_max_uN"].is_null() && num(&du["force_min_uN"]) > 0.0);
}

#[test]
fn check_text_on_the_paper_design() {
    let r = dttm(&["check"]);
    assert_eq!(r.code, 0, "{}", r.err);
    assert!(r.out.contains("tristable"), "{}", r.out);
    assert!(r.out.contains("up -> center"), "{}", r.out);
    assert!(r.err.is_empty(), "{}", r.err);
}

#[test]
fn a_soft_frame_is_reported_monostable_with_status_3() {
    let design = soft_frame_design();
    let d = design.to_str().unwrap();

    let r = dttm(&["check", "--design", d]);
    assert_eq!(r.code, 3, "{} {}", r.out, r.err);
    assert!(r.err.contains("not tristable"), "{}", r.err);
    assert!(r.err.contains("monostable"), "{}", r.err);

    let r = dttm(&["check", "--design", d, "--json"]);
    assert_eq!(r.code, 3);
    let doc = json(&r.out);
    assert_eq!(doc["tristable"], false);
    assert_eq!(doc["transitions"].as_array().unwrap().len(), 0);
    assert!(doc["not_tristable_because"]
        .as_str()
        .unwrap()
        .contains("monostable"));
    let eq = doc["equilibria"].as_array().unwrap();
    assert_eq!(eq.len(), 1, "{doc}");
    assert_eq!(eq[0]["kind"], "stable");

    let plot = temp_path("soft-report", "svg");
    let r = dttm(&["report", "--design", d, "--plot", plot.to_str().unwrap()]);
    assert_eq!(r.code, 3, "{}", r.err);
    assert!(r.out.contains("NOT TRISTABLE: monostable"), "{}", r.out);
    assert!(
        r.out.contains("orientation only"),
        "not the paper's design: {}",
        r.out
    );
    // The curve of a failed design is still worth seeing.
    assert!(std::fs::read_to_string(&plot)
        .unwrap()
        .contains("<polyline"));

    let out = temp_path("soft-table", "rs");
    let r = dttm(&["table", "--design", d, "--out", out.to_str().unwrap()]);
    assert_eq!(r.code, 3, "{}", r.err);
    assert!(r.err.contains("not tristable"), "{}", r.err);
    assert!(!out.exists(), "no table file for a monostable design");
    let _ = std::fs::remove_file(plot);
    let _ = std::fs::remove_file(design);
}

#[test]
fn bad_design_files_exit_2_naming_the_key_and_write_nothing() {
    let cases = [
        (
            "missing",
            "hc_um = 4.65\n",
            "",
            "upper.hc_um",
            "missing key",
        ),
        (
            "negative",
            "ls_um = 19.3",
            "ls_um = -19.3",
            "upper.ls_um",
            "positive",
        ),
    ];
    for (tag, from, to, key, why) in cases {
        let design = design_file(tag, from, to);
        let d = design.to_str().unwrap();
        for sub in ["check", "curve", "table"] {
            let r = dttm(&[sub, "--design", d]);
            assert_eq!(r.code, 2, "{sub} {tag}: {}", r.err);
            assert!(r.err.contains(key), "{sub} {tag}: {}", r.err);
            assert!(r.err.contains(d), "names the file: {}", r.err);
            assert!(r.err.contains(why), "{sub} {tag}: {}", r.err);
            assert!(r.out.is_empty(), "{sub} {tag} printed: {}", r.out);
        }
        let plot = temp_path(tag, "svg");
        let r = dttm(&["report", "--design", d, "--plot", plot.to_str().unwrap()]);
        assert_eq!(r.code, 2, "{}", r.err);
        assert!(r.err.contains(key), "{}", r.err);
        assert!(!plot.exists(), "a plot was written for a bad design");
        let _ = std::fs::remove_file(design);
    }
    let r = dttm(&["check", "--design", "/nonexistent/dttm/x.toml"]);
    assert_eq!(r.code, 2);
    assert!(r.err.contains("/nonexistent/dttm/x.toml"), "{}", r.err);
}

#[test]
fn curve_prints_a_csv_with_the_contract_header() {
    let r = dttm(&["curve"]);
    assert_eq!(r.code, 0, "{}", r.err);
    let lines: Vec<&str> = r.out.lines().collect();
    assert!(
        lines[0].starts_with("x_um,force_uN,energy_pJ"),
        "{}",
        lines[0]
    );
    assert_eq!(lines.len(), 1 + 601);
    let row = |i: usize| -> Vec<f64> {
        lines[i]
            .split(',')
            .map(|v| v.parse::<f64>().unwrap())
            .collect()
    };
    assert_eq!(row(1)[0], -30.0);
    assert_eq!(row(601)[0], 30.0);
    let center = row(301);
    assert_eq!(center[0], 0.0);
    assert!(
        center[1].abs() < 1e-9 && center[2].abs() < 1e-9,
        "{center:?}"
    );
    assert_eq!(row(1).len(), lines[0].split(',').count());

    let r = dttm(&["curve", "--from-um", "-5", "--to-um", "5", "--points", "11"]);
    assert_eq!(r.code, 0, "{}", r.err);
    assert_eq!(r.out.lines().count(), 12);
    // Force is odd in x for the symmetric device and points up beside the center.
    let xs: Vec<Vec<f64>> = r
        .out
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert!(
        xs[6][1] > 0.0 && (xs[6][1] + xs[4][1]).abs() < 1e-6,
        "{xs:?}"
    );
}

#[test]
fn curve_refuses_bad_ranges_naming_the_option() {
    let cases: [(&[&str], &str); 5] = [
        (&["--points", "1"], "--points"),
        (&["--from-um", "5", "--to-um", "-5"], "--from-um"),
        (&["--from-um", "3", "--to-um", "3"], "--from-um"),
        (&["--to-um", "inf"], "--to-um"),
        (&["--from-um", "NaN"], "--from-um"),
    ];
    for (args, option) in cases {
        let mut argv = vec!["curve"];
        argv.extend_from_slice(args);
        let r = dttm(&argv);
        assert_eq!(r.code, 2, "{args:?}: {}", r.err);
        assert!(r.err.contains(option), "{args:?}: {}", r.err);
        assert!(r.out.is_empty(), "{args:?}: {}", r.out);
    }
    let r = dttm(&["curve", "--points", "many"]);
    assert_eq!(r.code, 2);
    assert!(r.err.contains("--points"), "{}", r.err);
}

#[test]
fn solver_failures_exit_4_with_the_position_and_reason() {
    // A design near the paper's on which Newton does not converge at x = +42.86 um (found
    // by the bounds census): the analysis stops there and says so. Displacements beyond
    // reach are refused before anything is solved (exit 2, below).
    let design = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/newton-fails.toml");
    let r = dttm(&["check", "--design", design]);
    assert_eq!(r.code, 4, "{}", r.err);
    assert!(r.err.contains("solver failure"), "{}", r.err);
    assert!(r.err.contains("x = ") && r.err.contains(" um"), "{}", r.err);
    assert!(r.out.is_empty(), "no partial output: {}", r.out);

    let r = dttm(&[
        "curve",
        "--from-um",
        "-10000",
        "--to-um",
        "10000",
        "--points",
        "3",
    ]);
    assert_eq!(r.code, 2, "{}", r.err);
    assert!(
        r.err.contains("--from-um") && r.err.contains("500"),
        "{}",
        r.err
    );
    assert!(r.out.is_empty(), "{}", r.out);
}

#[test]
fn report_writes_an_svg_plot_and_compares_with_table_4() {
    let plot = temp_path("paper-report", "svg");
    let r = dttm(&["report", "--plot", plot.to_str().unwrap()]);
    assert_eq!(r.code, 0, "{}", r.err);
    for needle in [
        "paper-2009",
        &format!(
            "{:016x}",
            dttm_tables::design::Design::paper_2009().fingerprint()
        ),
        "whole-device",
        "TRISTABLE",
        "+21.1",
        "+19.6",
        "-19.7",
        "up -> center",
        "window 10.1",
        "unbounded above",
        "Peak force: +35.07",
        plot.to_str().unwrap(),
    ] {
        assert!(r.out.contains(needle), "no {needle:?} in:\n{}", r.out);
    }
    let svg = std::fs::read_to_string(&plot).unwrap();
    assert!(svg.starts_with("<svg"), "{}", &svg[..80.min(svg.len())]);
    assert!(svg.trim_end().ends_with("</svg>"));
    assert!(svg.contains("xmlns=\"http://www.w3.org/2000/svg\""));
    assert_eq!(svg.matches("<svg").count(), 1);
    assert!(svg.matches("<polyline").count() >= 2, "force and energy");
    assert!(!svg.contains("NaN") && !svg.contains("inf"));
    // XML-ish: every element opened is closed (self-closing or with its end tag).
    for tag in ["g", "text", "defs", "clipPath"] {
        let open =
            svg.matches(&format!("<{tag} ")).count() + svg.matches(&format!("<{tag}>")).count();
        let close = svg.matches(&format!("</{tag}>")).count();
        assert_eq!(open, close, "<{tag}> opened {open} times, closed {close}");
    }
    // Equilibria are marked: three stable (filled) and two unstable (open) per panel.
    assert!(svg.contains("center → up"), "threshold labelled");
    let _ = std::fs::remove_file(plot);
}

#[test]
fn table_prints_the_source_and_its_accuracy() {
    let r = dttm(&["table", "--intervals", "40"]);
    assert_eq!(r.code, 0, "{}", r.err);
    assert!(r.out.contains("pub static PAPER_2009"), "{}", &r.out[..400]);
    assert!(r.err.contains("bytes") && r.err.contains("uN"), "{}", r.err);
    let r = dttm(&["table", "--ident", "not an ident"]);
    assert_eq!(r.code, 2);
    assert!(r.err.contains("--ident"), "{}", r.err);
}

#[test]
fn usage_errors_exit_2_and_help_exits_0() {
    let r = dttm(&["frobnicate"]);
    assert_eq!(r.code, 2);
    assert!(r.err.contains("frobnicate"), "{}", r.err);
    let r = dttm(&["check", "--jsn"]);
    assert_eq!(r.code, 2);
    let r = dttm(&[]);
    assert_eq!(r.code, 2, "a subcommand is required");
    let r = dttm(&["report", "--help"]);
    assert_eq!(r.code, 0);
    assert!(r.out.contains("--plot"), "{}", r.out);
}

#[test]
fn the_binary_runs_and_exits_with_the_status() {
    let bin = env!("CARGO_BIN_EXE_dttm");
    let o = std::process::Command::new(bin)
        .args(["check", "--json"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0));
    assert_eq!(
        json(&String::from_utf8(o.stdout).unwrap())["tristable"],
        true
    );

    let design = soft_frame_design();
    let o = std::process::Command::new(bin)
        .args(["check", "--design"])
        .arg(&design)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(3));
    assert!(String::from_utf8(o.stderr).unwrap().contains("monostable"));
    let _ = std::fs::remove_file(design);
}
