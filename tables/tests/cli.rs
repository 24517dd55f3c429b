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

/// The paper's design with a stiff upper frame (a = 3 um: its parts snap) and a soft lower
/// one (a = 20 um): bistable, stable at about -21.15 um and at center, the upper part
/// snapping at -11.06 um going out and at about -7 um coming back.
fn bistable_snapping_design(tag: &str) -> PathBuf {
    let upper = PAPER_2009_TOML.replace("a_um = 5.0", "a_um = 3.0");
    let part = &upper[upper.find("\n[upper]\n").unwrap()..upper.find("\n[dynamics]").unwrap()];
    let lower = part
        .replace("[upper]", "[lower]")
        .replace("a_um = 3.0", "a_um = 20.0");
    let path = temp_path(tag, "toml");
    std::fs::write(&path, format!("{upper}\n{lower}")).unwrap();
    path
}

#[test]
fn a_bistable_design_gets_its_own_return_path_and_a_monostable_one_none() {
    let design = bistable_snapping_design("bistable");
    let d = design.to_str().unwrap();
    let r = dttm(&["check", "--design", d, "--json"]);
    assert_eq!(r.code, 3, "{}", r.err);
    let doc = json(&r.out);
    assert!(doc["not_tristable_because"]
        .as_str()
        .unwrap()
        .contains("bistable"));
    let unstable = |key: &str| -> Vec<f64> {
        doc[key]
            .as_array()
            .unwrap_or_else(|| panic!("{key} is not an array: {doc}"))
            .iter()
            .filter(|e| e["kind"] == "unstable")
            .map(|e| e["x_um"].as_f64().unwrap())
            .collect()
    };
    let (load, ret) = (unstable("equilibria"), unstable("return_equilibria"));
    assert_eq!((load.len(), ret.len()), (1, 1), "{doc}");
    // In from the down state the upper part is on its other branch: the point of no
    // return lies nearer center than the loading path's.
    assert!(ret[0] > load[0] + 1.0, "return {ret:?}, loading {load:?}");
    let from = doc["return_from_um"].as_array().unwrap();
    let down = from[0].as_f64().unwrap();
    assert!((down + 21.15).abs() < 0.1, "{doc}");
    assert_eq!(from[1].as_f64(), Some(0.0), "no state above center: {doc}");
    // It is a zero of the return path in from that state.
    let dev =
        dttm_tables::model::Device::new(&dttm_tables::design::Design::from_file(&design).unwrap());
    let p = dev.return_path(&[ret[0]], (down, 0.0)).unwrap();
    assert!(p.points[0].force_un.abs() < 1e-6, "{:?}", p.points[0]);
    assert!(doc["snaps"]
        .as_array()
        .unwrap()
        .iter()
        .any(|s| s["path"] == "return"));
    // The text names it too, and `curve --path return` follows it.
    let r = dttm(&["check", "--design", d]);
    assert_eq!(r.code, 3);
    assert!(r.out.contains("return-path equilibria"), "{}", r.out);
    let r = dttm(&["curve", "--design", d, "--path", "return", "--points", "5"]);
    assert_eq!(r.code, 0, "{}", r.err);
    assert!(r.out.contains("snaps"), "{}", r.out);
    // A monostable design has no stable state to return from: no return path.
    let soft = soft_frame_design();
    let r = dttm(&["check", "--design", soft.to_str().unwrap(), "--json"]);
    let doc = json(&r.out);
    assert!(doc["return_equilibria"].is_null(), "{doc}");
    assert!(doc["return_from_um"].is_null(), "{doc}");
    let _ = std::fs::remove_file(design);
    let _ = std::fs::remove_file(soft);
}

fn stiff_frame() -> &'static str {
    concat!(env!("CARGO_MANIFEST_DIR"), "/../designs/stiff-frame.toml")
}

#[test]
fn check_json_gives_its_errors_as_json_with_the_same_exit_status() {
    let error = |r: &common::Ran, status: i64, kind: &str| -> Value {
        let doc = json(&r.out);
        let e = doc["error"].clone();
        assert_eq!(e["exit_status"], status, "{doc}");
        assert_eq!(e["kind"], kind, "{doc}");
        assert!(!r.err.is_empty(), "the message is on stderr too");
        assert!(
            r.err.contains(e["message"].as_str().unwrap()),
            "{} / {}",
            r.err,
            e["message"]
        );
        e
    };
    // A file that is not there.
    let r = dttm(&["check", "--json", "--design", "/nonexistent/dttm/x.toml"]);
    assert_eq!(r.code, 2);
    let e = error(&r, 2, "design");
    assert_eq!(e["file"], "/nonexistent/dttm/x.toml");
    // A syntax error: file, key, line and column.
    let design = design_file("json-syntax", "wc_um = 1.2", "wc_um = 1,2");
    let r = dttm(&["check", "--json", "--design", design.to_str().unwrap()]);
    assert_eq!(r.code, 2);
    let e = error(&r, 2, "design");
    assert_eq!(e["key"], "upper.wc_um");
    let line = PAPER_2009_TOML[..PAPER_2009_TOML.find("wc_um = 1.2").unwrap()]
        .matches('\n')
        .count()
        + 1;
    assert_eq!(
        (e["line"].as_u64(), e["column"].as_u64()),
        (Some(line as u64), Some(10))
    );
    // The plain-text mode is unchanged: the message on stderr, nothing on stdout.
    let r = dttm(&["check", "--design", design.to_str().unwrap()]);
    assert_eq!(r.code, 2);
    assert!(
        r.out.is_empty() && r.err.contains("upper.wc_um"),
        "{}",
        r.err
    );
    // A solver failure: where and which part.
    let failing = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/newton-fails.toml");
    let r = dttm(&["check", "--json", "--design", failing]);
    assert_eq!(r.code, 4, "{}", r.err);
    let e = error(&r, 4, "solver");
    assert!(e["x_um"].is_number() && e["part"].is_string(), "{e}");
    // Not tristable: the whole document, `tristable` false.
    let soft = soft_frame_design();
    let r = dttm(&["check", "--json", "--design", soft.to_str().unwrap()]);
    assert_eq!(r.code, 3);
    assert_eq!(json(&r.out)["tristable"], false);
    let _ = std::fs::remove_file(design);
    let _ = std::fs::remove_file(soft);
}

#[test]
fn negative_numbers_with_exponents_are_numbers() {
    let r = dttm(&[
        "curve",
        "--from-um",
        "-5e0",
        "--to-um",
        "5e0",
        "--points",
        "3",
    ]);
    assert_eq!(r.code, 0, "{}", r.err);
    assert!(
        r.out.lines().nth(1).unwrap().starts_with("-5.000000,"),
        "{}",
        r.out
    );
    let r = dttm(&[
        "curve",
        "--from-um",
        "-2.5E+1",
        "--to-um",
        "-1e-1",
        "--points",
        "2",
    ]);
    assert_eq!(r.code, 0, "{}", r.err);
    // A negative value where a positive one is asked for is refused by the option's own
    // check, which names it (not "unexpected argument").
    let cases: [(&[&str], &str); 5] = [
        (&["curve", "--points", "-1"], "--points"),
        (
            &[
                "map",
                "--x",
                "a_um:4:6:2",
                "--y",
                "b_um:250:260:2",
                "--grid-step-um",
                "-2.5e-1",
            ],
            "--grid-step-um",
        ),
        (
            &["calibrate", "--up-um", "19.6", "--position-sd-um", "-1e-1"],
            "standard deviation",
        ),
        (
            &["calibrate", "--up-um", "-1.96e1"],
            "up position must be positive",
        ),
        (
            &["variation", "--tol", "over_etch_um=-2e-2"],
            "must not be negative",
        ),
    ];
    for (args, needle) in cases {
        let r = dttm(args);
        assert_eq!(r.code, 2, "{args:?}: {}", r.err);
        assert!(r.err.contains(needle), "{args:?}: {}", r.err);
        assert!(
            !r.err.contains("unexpected argument"),
            "{args:?}: {}",
            r.err
        );
    }
}

#[test]
fn curve_writes_the_stiffness_at_a_fold_as_infinite() {
    let r = dttm(&["curve", "--design", stiff_frame(), "--points", "61"]);
    assert_eq!(r.code, 0, "{}", r.err);
    let rows: Vec<Vec<&str>> = r
        .out
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    let before: Vec<_> = rows.iter().filter(|c| c[4].ends_with("(before)")).collect();
    assert_eq!(before.len(), 2, "{}", r.out);
    for c in before {
        assert_eq!(c[3], "-inf", "{c:?}");
    }
    for c in rows.iter().filter(|c| !c[4].ends_with("(before)")) {
        let k: f64 = c[3].parse().unwrap();
        assert!(k.abs() < 1e3, "{c:?}");
    }
    let r = dttm(&["curve", "--help"]);
    assert_eq!(r.code, 0);
    for needle in ["U<i>L<j>", "U0L0", "-inf", "stable"] {
        assert!(r.out.contains(needle), "no {needle:?} in\n{}", r.out);
    }
}

#[test]
fn the_return_path_sees_a_snap_between_its_innermost_point_and_center() {
    // -15 and 0 on the way in from down: the upper part snaps at -6.96 um between them.
    let r = dttm(&[
        "curve",
        "--design",
        stiff_frame(),
        "--path",
        "return",
        "--points",
        "5",
    ]);
    assert_eq!(r.code, 0, "{}", r.err);
    let snaps: Vec<&str> = r.out.lines().filter(|l| l.contains("snaps (")).collect();
    assert_eq!(snaps.len(), 4, "{}", r.out);
    assert!(
        snaps[0].starts_with("-6.9") && snaps[0].contains("upper"),
        "{}",
        r.out
    );
}

#[test]
fn inputs_a_user_gets_wrong_are_answered_with_status_2_naming_them() {
    let empty = temp_path("empty", "toml");
    std::fs::write(&empty, "").unwrap();
    let dir = std::env::temp_dir();
    let partial = temp_path("partial-lower", "toml");
    let lower = "\n[lower]\nlc_um = 247.0\nwc_um = 1.2\nhc_um = 4.65\n";
    std::fs::write(&partial, format!("{PAPER_2009_TOML}{lower}")).unwrap();
    let cases: [(&std::path::Path, &str); 3] = [
        (&empty, "the file is empty"),
        (&dir, "is a directory"),
        (&partial, "lower.theta1o_deg"),
    ];
    for (design, needle) in cases {
        let r = dttm(&["check", "--design", design.to_str().unwrap()]);
        assert_eq!(r.code, 2, "{design:?}: {}", r.err);
        assert!(r.err.contains(needle), "{design:?}: {}", r.err);
        assert!(r.err.contains(design.to_str().unwrap()), "{}", r.err);
        assert!(r.out.is_empty(), "{}", r.out);
    }
    // An output that cannot be written is refused before anything is solved or written.
    let missing_dir = dir.join(format!("dttm-no-such-dir-{}", std::process::id()));
    let nowhere = missing_dir.join("x.out");
    let nowhere = nowhere.to_str().unwrap();
    let written = temp_path("not-written", "svg");
    let w = written.to_str().unwrap();
    let cases: [&[&str]; 6] = [
        &["table", "--out", nowhere],
        &["report", "--plot", nowhere],
        &["compare", "--plot", nowhere],
        &["calibrate", "--up-um", "19.6", "--out", nowhere],
        &[
            "variation",
            "--tol",
            "over_etch_um=0.01",
            "--samples",
            "2",
            "--plot",
            w,
            "--csv",
            nowhere,
        ],
        &[
            "map",
            "--x",
            "a_um:4:6:2",
            "--y",
            "b_um:250:260:2",
            "--plot",
            w,
            "--png",
            nowhere,
        ],
    ];
    for args in cases {
        let r = dttm(args);
        assert_eq!(r.code, 2, "{args:?}: {}", r.err);
        assert!(
            r.err.contains(nowhere) && r.err.contains("does not exist"),
            "{args:?}: {}",
            r.err
        );
        assert!(r.out.is_empty(), "{args:?}: {}", r.out);
        assert!(!written.exists(), "{args:?} wrote {w}");
    }
    let r = dttm(&["table", "--out", dir.to_str().unwrap()]);
    assert_eq!(r.code, 2, "{}", r.err);
    assert!(
        r.err.contains("--out") && r.err.contains("is a directory"),
        "{}",
        r.err
    );
    let _ = std::fs::remove_file(empty);
    let _ = std::fs::remove_file(partial);
}
