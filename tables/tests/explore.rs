//! Design exploration end to end: `dttm map`, `dttm variation`, `dttm calibrate`, through
//! `cli::run` in-process, and the library functions behind them.
#![cfg(feature = "cli")]

use dttm_tables::analysis::{analyse, analyse_on_grid, default_range_um, COARSE_GRID_STEP_UM};
use dttm_tables::design::{Design, PAPER_2009_TOML};
use dttm_tables::explore::calibrate::{calibrate, FitOptions, Measurements};
use dttm_tables::explore::map::{map_default, Axis, CellStatus};
use dttm_tables::explore::params::Param;
use dttm_tables::explore::variation::{self, Tolerances, VariationOptions};
use dttm_tables::model::Device;
use std::path::{Path, PathBuf};

mod common;
use common::dttm;

fn temp_path(tag: &str, ext: &str) -> PathBuf {
    common::temp_path("explore", tag, ext)
}

/// Writes the paper's design with some text appended into a fresh temp file.
fn design_with(tag: &str, extra: &str) -> PathBuf {
    let path = temp_path(tag, "toml");
    std::fs::write(&path, format!("{PAPER_2009_TOML}\n{extra}")).unwrap();
    path
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The rows of a CSV as maps from column name to text.
fn csv_rows(text: &str) -> Vec<std::collections::HashMap<String, String>> {
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .expect("a header")
        .split(',')
        .map(String::from)
        .collect();
    lines
        .map(|l| {
            // Quoted text only ever appears in the last column.
            let fields: Vec<&str> = l.splitn(header.len(), ',').collect();
            header
                .iter()
                .cloned()
                .zip(fields.iter().map(|f| f.to_string()))
                .collect()
        })
        .collect()
}

// ---- map ------------------------------------------------------------------------------

#[test]
fn map_paper_point_is_tristable_and_a_soft_frame_is_not() {
    let (csv, svg, png) = (
        temp_path("map", "csv"),
        temp_path("map", "svg"),
        temp_path("map", "png"),
    );
    let r = dttm(&[
        "map",
        "--x",
        "a_um:5:20:2",
        "--y",
        "over_etch_um:0.1:0.1:1",
        "--csv",
        s(&csv),
        "--plot",
        s(&svg),
        "--png",
        s(&png),
    ]);
    assert_eq!(r.code, 0, "{}", r.err);
    assert!(
        r.out.contains("tristable 1") && r.out.contains("monostable 1"),
        "{}",
        r.out
    );
    let rows = csv_rows(&std::fs::read_to_string(&csv).unwrap());
    assert_eq!(rows.len(), 2);
    assert_eq!(rows[0]["a_um"].parse::<f64>().unwrap(), 5.0);
    assert_eq!(rows[0]["status"], "tristable");
    let up: f64 = rows[0]["up_um"].parse().unwrap();
    assert!((up - 20.96).abs() < 0.05, "{up}");
    let window: f64 = rows[0]["up_center_window_uN"].parse().unwrap();
    assert!(window > 0.0);
    assert_eq!(rows[1]["status"], "monostable");
    assert_eq!(rows[1]["n_stable"], "1");
    assert!(rows[1]["message"].contains("monostable"), "{:?}", rows[1]);
    let svg = std::fs::read_to_string(&svg).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("paper-2009 (nominal)"));
    let png = std::fs::read(&png).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
}

#[test]
fn map_csv_goes_to_stdout_without_csv_file() {
    let (svg, png) = (temp_path("map2", "svg"), temp_path("map2", "png"));
    let r = dttm(&[
        "map",
        "--x=upper.theta1o_deg:3.5:4.0:2",
        "--y=upper.theta2o_deg:2.5:3.0:2",
        "--plot",
        s(&svg),
        "--png",
        s(&png),
    ]);
    assert_eq!(r.code, 0, "{}", r.err);
    let rows = csv_rows(&r.out);
    assert_eq!(rows.len(), 4);
    assert!(rows.iter().all(|r| r["status"] == "tristable"), "{rows:?}");
    assert!(r.err.contains("4 cells"), "{}", r.err);
}

#[test]
fn map_refuses_invalid_geometry_and_bad_axes() {
    let r = dttm(&["map", "--x", "wc_um:0.1:1.2:3", "--y", "a_um:4:6:2"]);
    assert_eq!(r.code, 2);
    assert!(r.err.contains("upper.wc_um"), "{}", r.err);
    let r = dttm(&["map", "--x", "a_um:4:6", "--y", "b_um:200:300:2"]);
    assert_eq!(r.code, 2);
    assert!(r.err.contains("NAME:FROM:TO:N"), "{}", r.err);
    let r = dttm(&["map", "--x", "nope_um:4:6:2", "--y", "b_um:200:300:2"]);
    assert_eq!(r.code, 2);
    assert!(r.err.contains("nope_um"), "{}", r.err);
}

#[test]
fn explorer_analysis_agrees_with_the_full_one() {
    let design = Design::paper_2009();
    let x = Axis::parse("theta1o_deg:3.0:5.5:4").unwrap();
    let y = Axis::parse("a_um:4:16:4").unwrap();
    let m = map_default(&design, &x, &y).unwrap();
    let mut tristable = 0;
    for c in &m.cells {
        let mut d = design.clone();
        x.param.set(&mut d, c.x);
        y.param.set(&mut d, c.y);
        let device = Device::new(&d);
        let full = analyse(&device);
        assert_eq!(CellStatus::of(&full), c.status(), "at {} {}", c.x, c.y);
        let (Ok(full), Ok(coarse)) = (full, c.outcome.as_ref()) else {
            continue;
        };
        assert_eq!(full.equilibria.len(), coarse.equilibria.len());
        for (p, q) in full.equilibria.iter().zip(&coarse.equilibria) {
            assert!((p.x_um - q.x_um).abs() < 1e-6, "{p:?} {q:?}");
        }
        for (p, q) in full.transitions().iter().zip(coarse.transitions()) {
            for (a, b) in [
                (p.force_min_un(), q.force_min_un()),
                (p.force_max_un(), q.force_max_un()),
            ] {
                match (a, b) {
                    (Some(a), Some(b)) => assert!((a - b).abs() < 1e-6, "{a} {b}"),
                    (a, b) => assert_eq!(a, b),
                }
            }
        }
        tristable += usize::from(full.tristable.is_some());
    }
    assert!(tristable >= 8, "{tristable}");
    // And directly at the paper point.
    let device = Device::new(&design);
    let c = analyse_on_grid(&device, default_range_um(&device), COARSE_GRID_STEP_UM).unwrap();
    let f = analyse(&device).unwrap();
    assert!((c.tristable.unwrap().up_um - f.tristable.unwrap().up_um).abs() < 1e-6);
}

/// The same agreement over a 40 x 40 map that crosses the edges of the tristable region
/// (about 20 s in debug: run with `--ignored`, in release for speed).
#[test]
#[ignore = "slow in debug; run with --release -- --ignored"]
fn explorer_analysis_agrees_over_a_fine_map() {
    let design = Design::paper_2009();
    let x = Axis::parse("theta1o_deg:2:6.5:40").unwrap();
    let y = Axis::parse("a_um:2:25:40").unwrap();
    let m = map_default(&design, &x, &y).unwrap();
    let mut bad = Vec::new();
    for c in &m.cells {
        let mut d = design.clone();
        x.param.set(&mut d, c.x);
        y.param.set(&mut d, c.y);
        let full = analyse(&Device::new(&d));
        if CellStatus::of(&full) != c.status() {
            bad.push((c.x, c.y, CellStatus::of(&full), c.status()));
            continue;
        }
        if let (Ok(f), Ok(k)) = (&full, &c.outcome) {
            for (p, q) in f.transitions().iter().zip(k.transitions()) {
                let d = (p.width_un() - q.width_un()).abs();
                if d.is_finite() && d > 1e-6 {
                    bad.push((c.x, c.y, CellStatus::Tristable, CellStatus::Tristable));
                }
            }
        }
    }
    let counts = m.counts();
    let seen = counts.iter().filter(|(_, n)| *n > 0).count();
    assert!(seen >= 2, "the map crosses no edge: {counts:?}");
    assert!(bad.is_empty(), "{bad:?} of {counts:?}");
}

// ---- variation ------------------------------------------------------------------------

#[test]
fn variation_with_zero_tolerances_reproduces_the_nominal_windows_exactly() {
    let design = Design::paper_2009();
    let mut tol = Tolerances::default();
    tol.add("over_etch_um", 0.0).unwrap();
    tol.add("youngs_modulus_gpa", 0.0).unwrap();
    tol.add("theta1o_deg", 0.0).unwrap();
    let opts = VariationOptions {
        samples: 8,
        ..VariationOptions::default()
    };
    let v = variation::run(&design, &tol, &opts, &|| {}).unwrap();
    let rw = v.robust_windows();
    assert!(rw.covers_every_device());
    assert_eq!(rw.tristable, 8);
    let nominal = v.nominal.as_ref().unwrap().transitions();
    assert_eq!(rw.windows.len(), 6);
    for (w, t) in rw.windows.iter().zip(&nominal) {
        assert_eq!((w.from, w.to), (t.from, t.to));
        assert_eq!(w.force_min_un, t.force_min_un(), "{w}");
        assert_eq!(w.force_max_un, t.force_max_un(), "{w}");
    }
    // And the nominal windows are those of the full analysis (`dttm check`).
    let full = analyse(&Device::new(&design)).unwrap().transitions();
    for (w, t) in rw.windows.iter().zip(&full) {
        for (a, b) in [
            (w.force_min_un, t.force_min_un()),
            (w.force_max_un, t.force_max_un()),
        ] {
            match (a, b) {
                (Some(a), Some(b)) => assert!((a - b).abs() < 1e-9, "{a} {b}"),
                (a, b) => assert_eq!(a, b),
            }
        }
    }
    let up_center = rw
        .get(
            dttm_tables::analysis::State::Up,
            dttm_tables::analysis::State::Center,
        )
        .unwrap();
    assert!(
        !up_center.is_empty() && up_center.width_un() > 5.0,
        "{up_center}"
    );
}

#[test]
fn variation_is_deterministic_with_a_seed_and_counts_every_sample() {
    let (svg, csv) = (temp_path("var", "svg"), temp_path("var", "csv"));
    let args = |seed: &str| {
        dttm(&[
            "variation",
            "--tol",
            "over_etch_um=0.02",
            "--tol",
            "youngs_modulus_gpa=5",
            "--tol",
            "theta1o_deg=0.05",
            "--samples",
            "24",
            "--seed",
            seed,
            "--plot",
            s(&svg),
            "--csv",
            s(&csv),
        ])
    };
    let a = args("7");
    assert_eq!(a.code, 0, "{}", a.err);
    let csv_a = std::fs::read_to_string(&csv).unwrap();
    let b = args("7");
    assert_eq!(a.out, b.out);
    assert_eq!(csv_a, std::fs::read_to_string(&csv).unwrap());
    let c = args("8");
    assert_ne!(a.out, c.out);
    assert!(a.out.contains("standard deviations"), "{}", a.out);
    assert!(a.out.contains("Robust windows"), "{}", a.out);
    let rows = csv_rows(&csv_a);
    assert_eq!(rows.len(), 24);
    // Every sample is in the count: tristable (a part snapping or not) plus the others
    // make 24.
    let tristable = rows
        .iter()
        .filter(|r| r["status"] == "tristable" || r["status"] == "tristable_part_snaps")
        .count();
    assert!(
        a.out.contains(&format!("Tristable: {tristable} of 24")),
        "{}",
        a.out
    );
    assert!(rows[0].contains_key("upper.theta1o_deg") && rows[0].contains_key("lower.theta1o_deg"));
    let svg = std::fs::read_to_string(&svg).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("window bounds"));
}

#[test]
fn tolerances_from_the_design_file() {
    let f = design_with(
        "tol",
        "[tolerances]\nover_etch_um = 0.01\n[tolerances.upper]\ntheta2o_deg = 0.02\n",
    );
    let r = dttm(&["check", "--design", s(&f)]);
    assert_eq!(r.code, 0, "{}", r.err);
    let plot = temp_path("tolf", "svg");
    let r = dttm(&[
        "variation",
        "--design",
        s(&f),
        "--samples",
        "6",
        "--plot",
        s(&plot),
    ]);
    assert_eq!(r.code, 0, "{}", r.err);
    assert!(
        r.out.contains("upper.theta2o_deg") && r.out.contains("over_etch_um"),
        "{}",
        r.out
    );
    // A uniform distribution is stated as such.
    let f = design_with(
        "tolu",
        "[tolerances]\ndistribution = \"uniform\"\nhc_um = 0.1\n",
    );
    let r = dttm(&[
        "variation",
        "--design",
        s(&f),
        "--samples",
        "4",
        "--plot",
        s(&plot),
    ]);
    assert_eq!(r.code, 0, "{}", r.err);
    assert!(r.out.contains("half-widths"), "{}", r.out);
}

#[test]
fn bad_tolerances_are_refused_naming_the_key() {
    let plot = temp_path("bad", "svg");
    for (extra, key) in [
        ("[tolerances]\nhc_um = -0.1\n", "tolerances.hc_um"),
        ("[tolerances]\nws_um = 0.25\n", "tolerances.ws_um"),
        ("[tolerances]\nfoo_um = 0.1\n", "tolerances.foo_um"),
        (
            "[tolerances]\nover_etch_um = \"big\"\n",
            "tolerances.over_etch_um",
        ),
    ] {
        let f = design_with("badtol", extra);
        for cmd in ["check", "variation"] {
            let r = dttm(&[cmd, "--design", s(&f), "--plot", s(&plot)]);
            let r = if cmd == "check" {
                dttm(&[cmd, "--design", s(&f)])
            } else {
                r
            };
            assert_eq!(r.code, 2, "{cmd} {extra}: {}", r.err);
            assert!(r.err.contains(key), "{cmd} {extra}: {}", r.err);
        }
    }
    for (tol, key) in [
        ("youngs_modulus_gpa=-5", "tolerances.youngs_modulus_gpa"),
        ("over_etch_um=0.2", "tolerances.over_etch_um"),
        ("theta1o_deg=12", "tolerances.theta1o_deg"),
        ("over_etch_um", "over_etch_um"),
    ] {
        let r = dttm(&["variation", "--tol", tol, "--plot", s(&plot)]);
        assert_eq!(r.code, 2, "{tol}: {}", r.err);
        assert!(r.err.contains(key), "{tol}: {}", r.err);
    }
    let r = dttm(&["variation", "--plot", s(&plot)]);
    assert_eq!(r.code, 2);
    assert!(r.err.contains("no tolerances"), "{}", r.err);
}

// ---- calibrate ------------------------------------------------------------------------

/// Positions and thresholds of a design, from the full analysis.
fn measured(d: &Design) -> Measurements {
    let t = analyse(&Device::new(d)).unwrap().tristable.unwrap();
    Measurements {
        up_um: Some(t.up_um),
        down_um: Some(t.down_um),
        threshold_up_un: Some(t.max_center_high.force_un),
        threshold_down_un: Some(-t.min_low_center.force_un),
    }
}

#[test]
fn calibrate_recovers_the_frame_arm_from_positions() {
    let mut truth = Design::paper_2009();
    Param::parse("a_um").unwrap().set(&mut truth, 7.0);
    let m = Measurements {
        threshold_up_un: None,
        threshold_down_un: None,
        ..measured(&truth)
    };
    let fit = calibrate(&Design::paper_2009(), &m, &FitOptions::default()).unwrap();
    assert!(fit.converged);
    assert_eq!(fit.fitted.len(), 1);
    let a = fit.fitted[0].value;
    assert!((a - 7.0).abs() < 0.01, "{a}");
    for r in &fit.residuals {
        assert!(r.residual().abs() < 1e-3, "{r:?}");
    }
}

#[test]
fn calibrate_recovers_frame_and_modulus_from_positions_and_thresholds() {
    let mut truth = Design::paper_2009();
    Param::parse("a_um").unwrap().set(&mut truth, 6.5);
    truth.youngs_modulus_gpa = 150.0;
    let fit = calibrate(
        &Design::paper_2009(),
        &measured(&truth),
        &FitOptions::default(),
    )
    .unwrap();
    assert!(fit.converged && fit.fixed.is_empty(), "{}", fit.summary());
    let (a, e) = (fit.fitted[0].value, fit.fitted[1].value);
    assert!((a - 6.5).abs() < 0.01, "{a}");
    assert!((e - 150.0).abs() < 0.5, "{e}");
}

#[test]
fn calibrate_on_the_papers_measured_positions() {
    let out = temp_path("cal", "toml");
    let r = dttm(&[
        "calibrate",
        "--up-um",
        "19.6",
        "--down-um",
        "-19.7",
        "--out",
        s(&out),
    ]);
    assert_eq!(r.code, 0, "{}", r.err);
    assert!(r.out.contains("converged"), "{}", r.out);
    // The symmetric model cannot split 19.6 from 19.7: both residuals are 0.05 um.
    let fitted = Design::from_file(&out).unwrap();
    assert_eq!(fitted.name, "paper-2009-calibrated");
    let t = analyse(&Device::new(&fitted)).unwrap().tristable.unwrap();
    assert!((t.up_um - 19.6).abs() < 0.06, "{t:?}");
    assert!((t.down_um + 19.7).abs() < 0.06, "{t:?}");
    assert!(fitted.upper.a_um > 5.0 && fitted.upper.a_um < 20.0);
    assert!(fitted.lower_is_mirror);
    let fit = calibrate(
        &Design::paper_2009(),
        &Measurements {
            up_um: Some(19.6),
            down_um: Some(-19.7),
            ..Measurements::default()
        },
        &FitOptions::default(),
    )
    .unwrap();
    for r in &fit.residuals {
        assert!(r.residual().abs() < 0.06, "{r:?}");
    }
}

#[test]
fn calibrate_reports_what_it_cannot_identify() {
    let r = dttm(&[
        "calibrate",
        "--up-um",
        "19.6",
        "--down-um",
        "-19.7",
        "--fit",
        "a_um,over_etch_um,youngs_modulus_gpa",
    ]);
    assert_eq!(r.code, 0, "{}", r.err);
    assert!(r.out.contains("Fixed"), "{}", r.out);
    assert!(r.out.contains("not identifiable"), "{}", r.out);
    assert!(r.out.contains("positions do not depend on E"), "{}", r.out);
    // E alone from positions: nothing to fit.
    let r = dttm(&[
        "calibrate",
        "--up-um",
        "19.6",
        "--fit",
        "youngs_modulus_gpa",
    ]);
    assert_eq!(r.code, 2);
    assert!(r.err.contains("no parameter can be fitted"), "{}", r.err);
}

#[test]
fn calibrate_refuses_bad_input() {
    for (args, needle) in [
        (vec!["calibrate"], "no measurement"),
        (vec!["calibrate", "--up-um", "-3"], "positive"),
        (vec!["calibrate", "--down-um", "3"], "negative"),
        (
            vec!["calibrate", "--up-um", "19", "--fit", "nope_um"],
            "nope_um",
        ),
        (
            vec!["calibrate", "--up-um", "19", "--position-sd-um", "0"],
            "standard deviation",
        ),
    ] {
        let r = dttm(&args);
        assert_eq!(r.code, 2, "{args:?}: {}", r.err);
        assert!(r.err.contains(needle), "{args:?}: {}", r.err);
    }
}

#[test]
fn calibrate_refuses_a_fit_the_uncertainty_cannot_explain_naming_the_unit() {
    let out = temp_path("cal-metres", "toml");
    let r = dttm(&[
        "calibrate",
        "--up-um",
        "19.6e-6",
        "--down-um=-19.7e-6",
        "--out",
        s(&out),
    ]);
    assert_eq!(r.code, 3, "{}\n{}", r.out, r.err);
    assert!(r.err.contains("calibration refused"), "{}", r.err);
    assert!(
        r.err.contains("155 standard deviations of 0.1 um"),
        "{}",
        r.err
    );
    assert!(r.err.contains("looks like metres"), "{}", r.err);
    assert!(!out.exists(), "a refused fit writes no design file");
    // Nanometres, and forces in nN.
    let r = dttm(&["calibrate", "--up-um", "19600", "--down-um", "-19700"]);
    assert_eq!(r.code, 3, "{}", r.err);
    assert!(r.err.contains("looks like nanometres"), "{}", r.err);
    let r = dttm(&["calibrate", "--up-um", "21", "--threshold-up-un", "35e3"]);
    assert_eq!(r.code, 3, "{}", r.err);
    assert!(r.err.contains("looks like nanonewtons"), "{}", r.err);
    // Numbers that cannot be stable positions are refused before any fit.
    for args in [
        ["--up-um", "0"],
        ["--down-um", "1e-1"],
        ["--up-um", "NaN"],
        ["--down-um", "-inf"],
    ] {
        let mut argv = vec!["calibrate"];
        argv.extend_from_slice(&args);
        let r = dttm(&argv);
        assert_eq!(r.code, 2, "{args:?}: {}", r.err);
        assert!(r.out.is_empty(), "{args:?}: {}", r.out);
    }
}
