//! Issue 10: on a design whose parts snap (designs/stiff-frame.toml, the paper's device
//! with a = 3 um frame arms), what `dttm curve` (loading path), `curve --path return`,
//! `check --json` and `report` say agrees with an independent check of each path:
//!
//! - F = dE/dx along every stretch between snaps (central differences of the printed
//!   energy against the printed force);
//! - every loading and return point is a minimum over the parts' angles: a
//!   finite-difference Hessian of the part energy (not the model's own derivatives) is
//!   positive definite and the finite-difference gradient vanishes;
//! - each snap: the part's old branch really ends (just beyond the fold the state nearest
//!   the old angles is the new branch), the state after is a minimum, and the forces and
//!   the energy released printed by `check --json` are those of the curve's snap rows;
//! - `equilibria` and `return_equilibria` are zeros of their paths' force with the
//!   stability the slope gives.

use dttm_tables::cli::run;
use dttm_tables::design::Design;
use dttm_tables::model::{Device, Part, PartState};
use serde_json::Value;
use std::path::PathBuf;

fn stiff_frame_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../designs/stiff-frame.toml")
}

fn dttm(args: &[&str]) -> (i32, String, String) {
    let (mut o, mut e) = (Vec::new(), Vec::new());
    let mut argv = vec!["dttm"];
    argv.extend_from_slice(args);
    let code = run(argv, &mut o, &mut e);
    (
        code,
        String::from_utf8(o).unwrap(),
        String::from_utf8(e).unwrap(),
    )
}

/// A CSV row of `dttm curve`: x, F, E, K and the snap marker (empty on ordinary rows).
#[derive(Debug, Clone)]
struct Row {
    x: f64,
    f: f64,
    e: f64,
    snap: String,
}

fn curve(path: &str) -> Vec<Row> {
    let d = stiff_frame_path();
    let (code, out, err) = dttm(&[
        "curve",
        "--design",
        d.to_str().unwrap(),
        "--from-um",
        "-25",
        "--to-um",
        "25",
        "--points",
        "1001",
        "--path",
        path,
    ]);
    assert_eq!(code, 0, "{err}");
    let mut lines = out.lines();
    assert_eq!(
        lines.next().unwrap(),
        "x_um,force_uN,energy_pJ,stiffness_uN_per_um,snap"
    );
    lines
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            Row {
                x: c[0].parse().unwrap(),
                f: c[1].parse().unwrap(),
                e: c[2].parse().unwrap(),
                snap: c[4].to_string(),
            }
        })
        .collect()
}

/// F = dE/dx on every stretch between snap rows (central differences on the 0.05 um grid,
/// never across a snap).
fn force_is_the_energy_slope(what: &str, rows: &[Row]) {
    let mut checked = 0;
    for w in rows.windows(5) {
        if w.iter().any(|r| !r.snap.is_empty()) {
            continue;
        }
        let (a, m, b) = (&w[1], &w[2], &w[3]);
        let de = (b.e - a.e) / (b.x - a.x);
        // The central difference's own error is (h^2 / 6) F'', about a sixth of the
        // force's second difference: large only next to a fold, where F has a
        // square-root singularity.
        let own = (a.f - 2.0 * m.f + b.f).abs() / 6.0;
        assert!(
            (de - m.f).abs() < 1e-4 + 1e-5 * m.f.abs() + 2.0 * own,
            "{what}: at x = {} um, F = {} uN but dE/dx = {de}",
            m.x,
            m.f
        );
        checked += 1;
    }
    assert!(checked > 900, "{what}: only {checked} points checked");
}

/// Finite-difference gradient and Hessian of a part's energy in its angles.
fn fd_minimum(part: &Part, s: &PartState) -> Result<(), String> {
    let th = s.theta;
    let x = s.x_um;
    let e = |a: f64, b: f64| part.energy([th[0] + a, th[1] + b], x);
    let h = 1e-5;
    let g = [
        (e(h, 0.0) - e(-h, 0.0)) / (2.0 * h),
        (e(0.0, h) - e(0.0, -h)) / (2.0 * h),
    ];
    let e0 = e(0.0, 0.0);
    let haa = (e(h, 0.0) - 2.0 * e0 + e(-h, 0.0)) / (h * h);
    let hbb = (e(0.0, h) - 2.0 * e0 + e(0.0, -h)) / (h * h);
    let hab = (e(h, h) - e(h, -h) - e(-h, h) + e(-h, -h)) / (4.0 * h * h);
    let scale = part.k1.max(part.k3);
    if g[0].abs().max(g[1].abs()) > 1e-5 * scale {
        return Err(format!("gradient {g:?} at x = {x} um"));
    }
    if !(haa > 0.0 && haa * hbb - hab * hab > 0.0) {
        return Err(format!(
            "Hessian [[{haa}, {hab}], [{hab}, {hbb}]] not positive definite at x = {x} um"
        ));
    }
    Ok(())
}

fn device() -> Device {
    Device::new(&Design::from_file(&stiff_frame_path()).unwrap())
}

#[test]
fn loading_and_return_curves_are_energy_slopes() {
    let load = curve("loading");
    let ret = curve("return");
    force_is_the_energy_slope("loading path", &load);
    force_is_the_energy_slope("return path", &ret);
    // Both snap, at different places: the paths differ.
    let snaps = |rows: &[Row]| -> Vec<f64> {
        rows.iter()
            .filter(|r| r.snap.ends_with("(before)"))
            .map(|r| r.x)
            .collect()
    };
    let (sl, sr) = (snaps(&load), snaps(&ret));
    assert_eq!(sl.len(), 2, "{sl:?}");
    assert_eq!(sr.len(), 2, "{sr:?}");
    for (a, b) in sl.iter().zip(&sr) {
        assert!(
            (a - b).abs() > 1.0,
            "loading {a} and return {b} snap in one place"
        );
    }
}

#[test]
fn every_point_of_both_paths_is_a_minimum_over_the_angles() {
    let dev = device();
    let xs: Vec<f64> = (0..=400).map(|i| -25.0 + 0.125 * i as f64).collect();
    let load = dev.loading_path(&xs).unwrap();
    let a = dttm_tables::analysis::analyse(&dev).unwrap();
    let t = a.tristable.unwrap();
    let ret = dev.return_path(&xs, (t.down_um, t.up_um)).unwrap();
    for (what, path) in [("loading", &load), ("return", &ret)] {
        for p in &path.points {
            fd_minimum(&dev.upper, &p.upper)
                .and_then(|_| fd_minimum(&dev.lower, &p.lower))
                .unwrap_or_else(|e| panic!("{what} path at x = {} um: {e}", p.x_um));
        }
        // The state after each snap is a minimum too; the state before is the end of its
        // branch: just beyond the fold, relaxing from the old angles finds no minimum
        // near them.
        for s in &path.snaps {
            let (b, af) = match s.part {
                dttm_tables::model::PartName::Upper => (&s.before.upper, &s.after.upper),
                dttm_tables::model::PartName::Lower => (&s.before.lower, &s.after.lower),
            };
            let part = match s.part {
                dttm_tables::model::PartName::Upper => &dev.upper,
                dttm_tables::model::PartName::Lower => &dev.lower,
            };
            fd_minimum(part, af).unwrap_or_else(|e| panic!("{what} snap at {}: {e}", s.x_um));
            // Travel direction in the part's frame: the loading path goes out from 0.
            let out = b.x_um.signum();
            let dir = if what == "loading" { out } else { -out };
            // The fold is located to better than 1e-4 um: a minimum on the old branch
            // 1e-4 um before it, none near the old angles 1e-4 um beyond.
            let beyond = b.x_um + dir * 1e-4;
            let back = b.x_um - dir * 1e-4;
            let jump = |st: &PartState| {
                (st.theta[0] - b.theta[0])
                    .abs()
                    .max((st.theta[1] - b.theta[1]).abs())
            };
            let on_old = part.relax(b.theta, back).unwrap();
            assert!(
                jump(&on_old) < 0.02,
                "{what} snap at {}: no old branch before it",
                s.x_um
            );
            // Relaxing from the old angles beyond the fold finds either no minimum or one
            // far from them: the branch ended.
            if let Ok(st) = part.relax(b.theta, beyond) {
                assert!(
                    jump(&st) > 0.05,
                    "{what} snap at {}: a minimum near the old angles beyond the fold ({:?})",
                    s.x_um,
                    st.theta
                );
            }
            // The part jumps between two different minima at the same x.
            assert!(jump(af) > 0.05, "{what} snap at {}: after = before", s.x_um);
        }
    }
}

#[test]
fn check_json_and_report_agree_with_the_curves() {
    let d = stiff_frame_path();
    let (code, out, err) = dttm(&["check", "--design", d.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{err}");
    let doc: Value = serde_json::from_str(&out).unwrap();
    let dev = device();
    let load = curve("loading");
    let ret = curve("return");
    let snaps = doc["snaps"].as_array().unwrap();
    assert_eq!(snaps.len(), 4, "{snaps:?}");
    for s in snaps {
        let x = s["x_um"].as_f64().unwrap();
        let rows = if s["path"] == "loading" { &load } else { &ret };
        let before = rows
            .iter()
            .find(|r| (r.x - x).abs() < 1e-5 && r.snap.ends_with("(before)"))
            .unwrap_or_else(|| panic!("no curve row for the snap at {x}"));
        let after = rows
            .iter()
            .find(|r| (r.x - x).abs() < 1e-5 && r.snap.ends_with("(after)"))
            .unwrap();
        assert!(before.snap.starts_with(s["part"].as_str().unwrap()), "{s}");
        let fb = s["force_before_uN"].as_f64().unwrap();
        let fa = s["force_after_uN"].as_f64().unwrap();
        assert!(
            (fb - before.f).abs() < 1e-6 && (fa - after.f).abs() < 1e-6,
            "{s}"
        );
        let released = s["energy_released_pJ"].as_f64().unwrap();
        assert!(
            (released - (before.e - after.e)).abs() < 1e-6 && released > 0.0,
            "{s}: released {released}, curve {} -> {}",
            before.e,
            after.e
        );
    }
    // Zeros of each path's force, stable where its slope is positive.
    let a = dttm_tables::analysis::analyse(&dev).unwrap();
    let t = a.tristable.unwrap();
    for (key, ret_path) in [("equilibria", false), ("return_equilibria", true)] {
        let eq = doc[key].as_array().unwrap();
        assert_eq!(eq.len(), 5, "{key}: {eq:?}");
        for e in eq {
            let x = e["x_um"].as_f64().unwrap();
            let h = 1e-3;
            let xs = [x - h, x, x + h];
            let p = if ret_path {
                dev.return_path(&xs, (t.down_um, t.up_um)).unwrap().points
            } else {
                dev.loading_path(&xs).unwrap().points
            };
            assert!(
                p[1].force_un.abs() < 1e-6,
                "{key} at {x}: F = {}",
                p[1].force_un
            );
            let slope = (p[2].force_un - p[0].force_un) / (2.0 * h);
            let kind = if slope > 0.0 { "stable" } else { "unstable" };
            assert_eq!(e["kind"], kind, "{key} at {x}: slope {slope}");
        }
    }
    let pnr = &doc["points_of_no_return"];
    let l = pnr["loading_um"][1].as_f64().unwrap();
    let r = pnr["return_um"][1].as_f64().unwrap();
    assert!(
        (l - r).abs() > 1.0,
        "the two paths' points of no return: {l}, {r}"
    );
    // The report says it in words.
    let plot = std::env::temp_dir().join(format!("dttm-stiff-{}.svg", std::process::id()));
    let (code, text, err) = dttm(&[
        "report",
        "--design",
        d.to_str().unwrap(),
        "--plot",
        plot.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(text.contains("A part snaps"), "{text}");
    assert!(
        text.contains(&format!(
            "snaps at x = {:+.3} um",
            snaps[0]["x_um"].as_f64().unwrap()
        )),
        "{text}"
    );
    assert!(
        text.contains(&format!(
            "{:.3} and {:.3} um apart",
            (l - r).abs(),
            (l - r).abs()
        )),
        "{text}"
    );
    let svg = std::fs::read_to_string(&plot).unwrap();
    assert!(svg.contains("return path"), "the plot draws both paths");
    let _ = std::fs::remove_file(&plot);
}

/// The beam model follows its parts through their snaps too: with a = 1 um frame arms a
/// part snaps near |x| = 5.40 um (once a "the part snaps through here" refusal); both
/// paths are energy slopes and every point's free tangent is positive definite.
#[test]
fn the_beam_model_follows_a_snap_on_both_paths() {
    use dttm_tables::beam::BeamDevice;
    let mut d = Design::paper_2009();
    d.upper.a_um = 1.0;
    d.lower.a_um = 1.0;
    let dev = BeamDevice::new(&d);
    let a = dttm_tables::analysis::analyse(&dev).unwrap();
    let t = a.tristable.expect("tristable");
    assert!(a.snaps.len() >= 2, "{:?}", a.snaps);
    for s in &a.snaps {
        assert!((s.x_um.abs() - 5.40).abs() < 0.05, "{s:?}");
        assert!(s.energy_released_pj > 0.0, "{s:?}");
    }
    let xs: Vec<f64> = (0..=160).map(|i| 3.0 + 0.025 * i as f64).collect();
    for (what, path) in [
        ("loading", dev.loading_path(&xs).unwrap()),
        (
            "return",
            dev.return_path(&xs, (t.down_um, t.up_um)).unwrap(),
        ),
    ] {
        for p in &path.points {
            assert!(
                p.upper.min_pivot_ratio > 0.0 && p.lower.min_pivot_ratio > 0.0,
                "{what} path at {} um: not a minimum",
                p.x_um
            );
        }
        let mut checked = 0;
        for w in path.points.windows(3) {
            let snap_between = path
                .snaps
                .iter()
                .any(|s| s.x_um > w[0].x_um && s.x_um < w[2].x_um);
            if snap_between {
                continue;
            }
            let de = (w[2].energy_pj - w[0].energy_pj) / (w[2].x_um - w[0].x_um);
            let own = (w[0].force_un - 2.0 * w[1].force_un + w[2].force_un).abs() / 6.0;
            assert!(
                (de - w[1].force_un).abs() < 1e-4 + 1e-5 * w[1].force_un.abs() + 2.0 * own,
                "{what} path at {} um: F = {} but dE/dx = {de}",
                w[1].x_um,
                w[1].force_un
            );
            checked += 1;
        }
        assert!(checked > 150, "{what}: {checked}");
    }
}
