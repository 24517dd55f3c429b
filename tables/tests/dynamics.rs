//! The design file's `[dynamics]` end to end: `dttm report`, `check --json` and `table`
//! with and without it, its refusals, and the paper's measured design.
#![cfg(feature = "cli")]

use dttm_tables::design::PAPER_2009_TOML;
use serde_json::Value;
use std::path::PathBuf;

mod common;
use common::dttm;

fn temp_path(tag: &str, ext: &str) -> PathBuf {
    common::temp_path("dynamics", tag, ext)
}

/// The paper's design up to (not including) its `[dynamics]` table and the comments
/// above it.
fn without_dynamics() -> String {
    let at = PAPER_2009_TOML
        .find("\n# The moving structure's dynamics")
        .expect("the paper's design documents its [dynamics]");
    assert!(!PAPER_2009_TOML[..at].contains("[dynamics]"));
    PAPER_2009_TOML[..at].to_string() + "\n"
}

fn write_design(tag: &str, text: &str) -> PathBuf {
    let path = temp_path(tag, "toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn json(text: &str) -> Value {
    serde_json::from_str(text).unwrap_or_else(|e| panic!("not JSON ({e}): {text}"))
}

fn num(v: &Value) -> f64 {
    v.as_f64()
        .unwrap_or_else(|| panic!("expected a number, got {v}"))
}

fn measured_design() -> String {
    concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../designs/paper-2009-measured.toml"
    )
    .to_string()
}

#[test]
fn check_json_carries_the_paper_dynamics() {
    let r = dttm(&["check", "--json"]);
    assert_eq!(r.code, 0, "{}", r.err);
    let doc = json(&r.out);
    let d = &doc["dynamics"];
    assert_eq!(num(&d["mass_ng"]), 20.0, "{d}");
    let c = num(&d["damping_uN_us_per_um"]);
    assert_eq!(c, 0.45);
    assert_eq!(d["damping_given_as"], "damping_un_us_per_um");
    // Each state's figures from its stiffness, recomputed here from the definitions,
    // the stiffness being the equilibrium's own.
    let eq = doc["equilibria"].as_array().unwrap();
    let states = d["states"].as_array().unwrap();
    assert_eq!(states.len(), 3);
    for (s, name) in states.iter().zip(["down", "center", "up"]) {
        assert_eq!(s["state"], name);
        let k = num(&s["stiffness_uN_per_um"]);
        let x = num(&s["x_um"]);
        let e = eq
            .iter()
            .find(|e| (num(&e["x_um"]) - x).abs() < 1e-9)
            .unwrap_or_else(|| panic!("{name} at {x} is no equilibrium of {doc}"));
        assert_eq!(num(&e["stiffness_uN_per_um"]), k, "{name}");
        let f_khz = (k / 20e-12_f64).sqrt() / (2.0 * std::f64::consts::PI) / 1e3;
        assert!(
            (num(&s["natural_frequency_kHz"]) - f_khz).abs() < 1e-9 * f_khz,
            "{name}: {s}"
        );
        let q = (k * 20.0_f64).sqrt() / c;
        assert!(
            (num(&s["quality_factor"]) - q).abs() < 1e-9 * q,
            "{name}: {s}"
        );
        assert!(
            (num(&s["ring_down_us"]) - 2.0 * 20.0 / c).abs() < 1e-9,
            "{name}"
        );
        assert!(num(&s["settle_1pct_us"]) > 4.6 * num(&s["ring_down_us"]));
    }
    // The simulator's Q 16 at center and 8.5 in the outer states.
    assert!((num(&states[1]["quality_factor"]) - 16.3).abs() < 0.05);
    assert!((num(&states[2]["quality_factor"]) - 8.5).abs() < 0.05);

    let crossing = num(&d["center_crossing_us"]);
    assert!(crossing > 3.0 && crossing < 20.0, "{crossing} us");
    let from_up = &d["crossing_in_from_up"];
    assert_eq!(
        num(&from_up["crossing_us"]),
        crossing,
        "symmetric: up side first"
    );
    // Released 5 % of the way from u+ to the center past u+.
    let u_high = num(&eq[3]["x_um"]);
    assert!((num(&from_up["release_um"]) - 0.95 * u_high).abs() < 1e-9);
    assert!(num(&from_up["turned_at_um"]) < 0.0 && from_up["passed_center"] == true);
    let samples = dttm_tables::dynamics::SAMPLES_PER_CROSSING;
    assert_eq!(num(&d["samples_per_crossing"]), samples);
    assert_eq!(num(&d["max_period_us"]), crossing / samples);

    let ol = d["open_loop_to_center"].as_array().unwrap();
    assert_eq!(ol.len(), 2);
    for (o, from, far) in [(&ol[0], "up", "down"), (&ol[1], "down", "up")] {
        assert_eq!(o["from"], from);
        assert_eq!(o["works"], false, "{o}");
        assert_eq!(o["forces_tried"], 41);
        assert_eq!(o["forces_that_work"], 0);
        assert!(o["working_force_weakest_uN"].is_null());
        let why = o["why"].as_str().unwrap();
        assert!(
            why.contains(&format!("through center into {far}")),
            "{from}: {why}"
        );
        assert!(
            why.contains("Q 8.5") && why.contains("16 at center"),
            "{why}"
        );
    }
}

#[test]
fn a_design_without_dynamics_reports_them_unknown_and_nothing_else_changes() {
    let path = write_design("bare", &without_dynamics());
    let p = path.to_str().unwrap();
    let r = dttm(&["check", "--json", "--design", p]);
    assert_eq!(r.code, 0, "{}", r.err);
    let bare = json(&r.out);
    assert!(bare["dynamics"].is_null(), "{}", bare["dynamics"]);
    let mut full = json(&dttm(&["check", "--json"]).out);
    full.as_object_mut().unwrap().remove("dynamics");
    let mut b = bare.clone();
    b.as_object_mut().unwrap().remove("dynamics");
    assert_eq!(b, full, "only the dynamics differ");

    let plot = temp_path("bare", "svg");
    let r = dttm(&["report", "--design", p, "--plot", plot.to_str().unwrap()]);
    assert_eq!(r.code, 0, "{}", r.err);
    assert!(
        r.out
            .contains("\ndynamics: unknown (the design file has no [dynamics])\n"),
        "{}",
        r.out
    );
    assert!(!r.out.contains("Longest control period"), "{}", r.out);
    // The report of the paper's design is the same text with its dynamics in their place.
    let full_plot = temp_path("full", "svg");
    let full = dttm(&["report", "--plot", full_plot.to_str().unwrap()]);
    let before =
        |s: &str| s[..s.find("\nDynamics (").or(s.find("\ndynamics: ")).unwrap()].to_string();
    assert_eq!(before(&r.out), before(&full.out));

    let out = temp_path("bare", "rs");
    let r = dttm(&["table", "--design", p, "--out", out.to_str().unwrap()]);
    assert_eq!(r.code, 0, "{}", r.err);
    let src = std::fs::read_to_string(&out).unwrap();
    assert!(src.contains("    dynamics: None,\n"), "{src}");
    for f in [path, plot, full_plot, out] {
        let _ = std::fs::remove_file(f);
    }
}

#[test]
fn the_report_and_the_table_show_the_paper_dynamics() {
    let plot = temp_path("paper", "svg");
    let r = dttm(&["report", "--plot", plot.to_str().unwrap()]);
    assert_eq!(r.code, 0, "{}", r.err);
    for needle in [
        "Dynamics (m x'' + c x' + F(x) = f): mass 20 ng, damping c = 0.4500 uN us/um (as given)",
        "natural freq (kHz)",
        "Center-well crossing: released at rest at +9.060 um",
        "Longest control period for the closed loop: ",
        "up -> center: CANNOT WORK: every one of 41 constant forces",
        "down -> center: CANNOT WORK",
    ] {
        assert!(r.out.contains(needle), "no {needle:?} in:\n{}", r.out);
    }
    let r = dttm(&["table"]);
    assert_eq!(r.code, 0, "{}", r.err);
    assert!(
        r.out.contains(
            "    dynamics: Some(::dttm_core::table::Dynamics { mass_ng: 20.0, damping_un_us_per_um: 0.45, center_crossing_us: "
        ),
        "{}",
        r.out
    );
    let _ = std::fs::remove_file(plot);
}

#[test]
fn a_quality_factor_sets_the_damping_from_the_center_stiffness() {
    let text = without_dynamics() + "[dynamics]\nmass_ng = 50.0\nquality_factor = 4.0\n";
    let path = write_design("q4", &text);
    let r = dttm(&["check", "--json", "--design", path.to_str().unwrap()]);
    assert_eq!(r.code, 0, "{}", r.err);
    let doc = json(&r.out);
    let d = &doc["dynamics"];
    assert_eq!(d["damping_given_as"], "quality_factor");
    assert_eq!(num(&d["quality_factor_given"]), 4.0);
    let center = &d["states"][1];
    assert!(
        (num(&center["quality_factor"]) - 4.0).abs() < 1e-12,
        "{center}"
    );
    let k = num(&center["stiffness_uN_per_um"]);
    let c = num(&d["damping_uN_us_per_um"]);
    assert!((c - (k * 50.0_f64).sqrt() / 4.0).abs() < 1e-12);
    // A heavier shuttle crosses more slowly than the paper's 20 ng.
    let paper = json(&dttm(&["check", "--json"]).out);
    assert!(
        num(&d["center_crossing_us"]) > num(&paper["dynamics"]["center_crossing_us"]),
        "{d}"
    );
    let _ = std::fs::remove_file(path);
}

#[test]
fn bad_dynamics_exit_2_naming_the_key_and_the_file_and_write_nothing() {
    let base = without_dynamics();
    let cases = [
        (
            "[dynamics]\ndamping_un_us_per_um = 0.45\n",
            "dynamics.mass_ng",
            "missing key",
        ),
        ("[dynamics]\nmass_ng = 20.0\n", "dynamics", "quality_factor"),
        (
            "[dynamics]\nmass_ng = 20.0\nquality_factor = 16.0\ndamping_un_us_per_um = 0.45\n",
            "dynamics",
            "exactly one",
        ),
        (
            "[dynamics]\nmass_ng = -20.0\nquality_factor = 16.0\n",
            "dynamics.mass_ng",
            "positive",
        ),
        (
            "[dynamics]\nmass_ng = 20.0\nquality_factor = 0\n",
            "dynamics.quality_factor",
            "positive",
        ),
        (
            "[dynamics]\nmass_ng = 20.0\ndamping_un_us_per_um = nan\n",
            "dynamics.damping_un_us_per_um",
            "finite",
        ),
        (
            "[dynamics]\nmass_ng = 20.0\nquality_factor = 16.0\nmass_kg = 1.0\n",
            "dynamics.mass_kg",
            "unknown key",
        ),
    ];
    for (i, (extra, key, why)) in cases.iter().enumerate() {
        let path = write_design(&format!("bad{i}"), &(base.clone() + extra));
        let p = path.to_str().unwrap();
        for sub in ["check", "table"] {
            let r = dttm(&[sub, "--design", p]);
            assert_eq!(r.code, 2, "{sub} {extra:?}: {}", r.err);
            assert!(
                r.err.contains(&format!("key `{key}`")),
                "{sub} {extra:?}: {}",
                r.err
            );
            assert!(r.err.contains(why), "{sub} {extra:?}: {}", r.err);
            assert!(r.err.contains(p), "names the file: {}", r.err);
            assert!(r.out.is_empty(), "{sub} printed: {}", r.out);
        }
        let plot = temp_path(&format!("bad{i}"), "svg");
        let r = dttm(&["report", "--design", p, "--plot", plot.to_str().unwrap()]);
        assert_eq!(r.code, 2, "{}", r.err);
        assert!(!plot.exists(), "a plot was written for a bad design");
        let _ = std::fs::remove_file(path);
    }
}

#[test]
fn the_measured_design_rests_where_the_paper_measured() {
    let d = measured_design();
    let r = dttm(&["check", "--design", &d, "--json"]);
    assert_eq!(r.code, 0, "{}", r.err);
    let doc = json(&r.out);
    assert_eq!(doc["design"], "paper-2009-measured");
    let x: Vec<f64> = doc["equilibria"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| num(&e["x_um"]))
        .collect();
    assert_eq!(x.len(), 5, "{doc}");
    for (got, want) in x.iter().zip([-19.65, -11.10, 0.0, 11.10, 19.65]) {
        assert!(
            (got - want).abs() < 0.005,
            "equilibrium at {got}, expected {want}"
        );
    }
    // Same dynamics as the paper's design; a softer device crosses more slowly.
    let dy = &doc["dynamics"];
    assert_eq!(num(&dy["mass_ng"]), 20.0);
    assert_eq!(num(&dy["damping_uN_us_per_um"]), 0.45);
    let paper = json(&dttm(&["check", "--json"]).out);
    assert!(num(&dy["center_crossing_us"]) > num(&paper["dynamics"]["center_crossing_us"]));
    let r = dttm(&["check", "--design", &d]);
    assert!(r.out.contains("-19.650000  stable"), "{}", r.out);
    assert!(r.out.contains("+11.097803  unstable"), "{}", r.out);
}

#[test]
fn a_design_that_is_not_tristable_says_why_its_dynamics_are_not_worked_out() {
    let text = PAPER_2009_TOML.replace("a_um = 5.0", "a_um = 20.0");
    let path = write_design("soft", &text);
    let p = path.to_str().unwrap();
    let r = dttm(&["check", "--json", "--design", p]);
    assert_eq!(r.code, 3, "{}", r.err);
    let d = &json(&r.out)["dynamics"];
    assert_eq!(num(&d["mass_ng"]), 20.0, "{d}");
    assert!(d["error"].as_str().unwrap().contains("monostable"), "{d}");
    let plot = temp_path("soft", "svg");
    let r = dttm(&["report", "--design", p, "--plot", plot.to_str().unwrap()]);
    assert_eq!(r.code, 3, "{}", r.err);
    assert!(
        r.out
            .contains("dynamics: not worked out: the design is not tristable (monostable"),
        "{}",
        r.out
    );
    let _ = std::fs::remove_file(path);
    let _ = std::fs::remove_file(plot);
}

#[test]
fn the_slowest_corner_of_the_ranges_is_answered_within_the_step_budget() {
    // The lightest shuttle with the strongest damping the ranges accept (1 ng, 100 uN
    // us/um: Q 0.016 at center): RK4 would need a step of m / c / 10 = 0.001 us (57
    // million steps, 6 s in release); the implicit scheme follows the creep instead.
    let range = |k: &str| *dttm_tables::design::key_range(k).expect("a ranged key");
    let (m, c) = (
        range("dynamics.mass_ng").min,
        range("dynamics.damping_un_us_per_um").max,
    );
    let text = without_dynamics()
        + &format!("[dynamics]\nmass_ng = {m:?}\ndamping_un_us_per_um = {c:?}\n");
    let path = write_design("slowest", &text);
    let p = path.to_str().unwrap();
    let design = dttm_tables::design::Design::from_file(&path).expect("an accepted design");
    let device = dttm_tables::model::Device::new(&design);
    let a = dttm_tables::analysis::analyse(&device).unwrap();
    let d = dttm_tables::dynamics::compute(&device, &a, &design.dynamics.unwrap()).unwrap();
    assert_eq!(d.integration.scheme(), "Radau IIA", "{:?}", d.integration);
    // More than a hundred times RK4's step, m / c / 10.
    assert!(d.step_us > 100.0 * 0.1 * m / c, "step {} us", d.step_us);
    assert!(
        d.integration_steps < 500_000,
        "{} integration steps",
        d.integration_steps
    );
    let up = d.state(dttm_tables::analysis::State::Up);
    for ol in &d.open_loop_to_center {
        // The hold is the full five ring-downs (the budget did not shorten it).
        assert!(
            (ol.hold_us - 5.0 * up.ring_down_us).abs() < 1e-9,
            "{}",
            ol.hold_us
        );
        assert!(ol.works && ol.working_forces() == 41, "{}", ol.why);
    }

    let r = dttm(&["check", "--json", "--design", p]);
    assert_eq!(r.code, 0, "{}", r.err);
    let dy = &json(&r.out)["dynamics"];
    assert_eq!(num(&dy["center_crossing_us"]), d.center_crossing_us, "{dy}");
    assert_eq!(dy["crossing_in_from_up"]["passed_center"], false, "{dy}");
    let plot = temp_path("slowest", "svg");
    let r = dttm(&["report", "--design", p, "--plot", plot.to_str().unwrap()]);
    assert_eq!(r.code, 0, "{}", r.err);
    for needle in [
        "mass 1 ng, damping c = 100.0000 uN us/um (as given)",
        "the overdamped shuttle never passes center",
        "up -> center: CAN WORK: 41 of 41 constant forces",
    ] {
        assert!(r.out.contains(needle), "no {needle:?} in:\n{}", r.out);
    }
    let out = temp_path("slowest", "rs");
    let r = dttm(&["table", "--design", p, "--out", out.to_str().unwrap()]);
    assert_eq!(r.code, 0, "{}", r.err);
    for f in [path, plot, out] {
        let _ = std::fs::remove_file(f);
    }
}

#[test]
fn a_snapping_design_crosses_in_on_its_return_path() {
    // designs/stiff-frame.toml: the parts snap, so a shuttle in from up is on the return
    // path (point of no return +8.598 um, not the loading path's +10.241): the crossing
    // is released 5 % inside the return path's point, and on the loading path it
    // would have been released where the return path still pulls it back to up.
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let text = std::fs::read_to_string(root.join("designs/stiff-frame.toml")).unwrap();
    assert!(!text.contains("[dynamics]"));
    let text = text + "\n[dynamics]\nmass_ng = 20.0\ndamping_un_us_per_um = 0.45\n";
    let path = write_design("stiff-frame", &text);
    let design = dttm_tables::design::Design::from_file(&path).expect("an accepted design");
    let device = dttm_tables::model::Device::new(&design);
    let a = dttm_tables::analysis::analyse(&device).unwrap();
    assert!(a.has_return_path());
    let tri = a.tristable.unwrap();
    assert!(
        tri.return_unstable_high_um < tri.unstable_high_um - 1.0,
        "{tri:?}"
    );
    let d = dttm_tables::dynamics::compute(&device, &a, &design.dynamics.unwrap()).unwrap();
    let expect_up = 0.95 * tri.return_unstable_high_um;
    let expect_down = 0.95 * tri.return_unstable_low_um;
    assert!(
        (d.crossing_from_up.release_um - expect_up).abs() < 1e-9,
        "released at {} um in from up, the return path's point of no return is {} um",
        d.crossing_from_up.release_um,
        tri.return_unstable_high_um
    );
    assert!(
        (d.crossing_from_down.release_um - expect_down).abs() < 1e-9,
        "released at {} um in from down",
        d.crossing_from_down.release_um
    );
    // On the return path the force at the loading path's release point pushes the
    // shuttle back out (towards up): released there it would never have crossed.
    let loading_release = 0.95 * tri.unstable_high_um;
    let pts = device
        .return_path(&[loading_release], (tri.down_um, tri.up_um))
        .unwrap()
        .points;
    use dttm_tables::force_model::CurvePoint;
    assert!(
        pts[0].force_un() < 0.0,
        "return-path force {} uN at {loading_release} um",
        pts[0].force_un()
    );
    // The symmetric design crosses alike both ways, and both passed the center.
    assert!(d.crossing_from_up.passed_center && d.crossing_from_down.passed_center);
    let (u, w) = (
        d.crossing_from_up.crossing_us,
        d.crossing_from_down.crossing_us,
    );
    assert!((u - w).abs() < 1e-6 * u, "{u} against {w} us");
    assert!((d.max_period_us - d.center_crossing_us / 4.0).abs() < 1e-12);
    let _ = std::fs::remove_file(path);
}
