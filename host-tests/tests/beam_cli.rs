//! `--model beam` and `[model] kind = "beam"` through the `dttm` tool: the same contract
//! as for the PRBM.

use dttm_tables::cli::run;
use serde_json::Value;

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

#[test]
fn check_json_under_the_beam_model_follows_the_contract() {
    let (code, out, err) = dttm(&["check", "--model", "beam", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["model"], "beam");
    assert_eq!(v["tristable"], true);
    let eq = v["equilibria"].as_array().unwrap();
    let kinds: Vec<&str> = eq.iter().map(|e| e["kind"].as_str().unwrap()).collect();
    assert_eq!(
        kinds,
        ["stable", "unstable", "stable", "unstable", "stable"]
    );
    let up = eq[4]["x_um"].as_f64().unwrap();
    assert!((up - 18.08).abs() < 0.05, "{up}");
    let ts = v["transitions"].as_array().unwrap();
    assert_eq!(ts.len(), 6);
    let cu = &ts[0];
    assert_eq!(
        (cu["from"].as_str(), cu["to"].as_str()),
        (Some("center"), Some("up"))
    );
    assert!(cu["force_max_uN"].is_null());
    let thr = cu["force_min_uN"].as_f64().unwrap();
    assert!((thr - 32.5).abs() < 0.2, "{thr}");
    let uc = &ts[2];
    assert_eq!(
        (uc["from"].as_str(), uc["to"].as_str()),
        (Some("up"), Some("center"))
    );
    assert!(uc["force_min_uN"].as_f64().unwrap() < uc["force_max_uN"].as_f64().unwrap());
    assert!(uc["force_max_uN"].as_f64().unwrap() < 0.0);
}

#[test]
fn the_design_file_can_name_the_model_and_the_flag_overrides_it() {
    let dir = std::env::temp_dir().join(format!("dttm-beam-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("beam.toml");
    let text = dttm_tables::design::PAPER_2009_TOML
        .replace("k_theta = 1.45", "k_theta = 1.45\nkind = \"beam\"");
    std::fs::write(&file, text).unwrap();
    let f = file.to_str().unwrap();
    let (code, out, _) = dttm(&["check", "--design", f, "--json"]);
    assert_eq!(code, 0);
    assert!(out.contains("\"model\": \"beam\""), "{out}");
    let (code, out, _) = dttm(&["check", "--design", f, "--json", "--model", "prbm"]);
    assert_eq!(code, 0);
    assert!(out.contains("\"model\": \"prbm\""), "{out}");
    let (code, _, err) = dttm(&["check", "--model", "fem"]);
    assert_eq!(code, 2, "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_member_length_that_disagrees_with_the_geometry_is_named_in_a_warning() {
    let dir = std::env::temp_dir().join(format!("dttm-beam-warn-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("b.toml");
    let text = dttm_tables::design::PAPER_2009_TOML.replace("b_um = 258.1", "b_um = 240.0");
    std::fs::write(&file, text).unwrap();
    let (_, _, err) = dttm(&[
        "check",
        "--model",
        "beam",
        "--design",
        file.to_str().unwrap(),
    ]);
    assert!(
        err.contains("warning") && err.contains("240") && err.contains("258.1"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_table_metadata_says_which_model() {
    let (code, out, err) = dttm(&["table", "--model", "beam", "--intervals", "20"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("ModelKind::Beam"), "{out}");
    let (code, out, _) = dttm(&["table", "--intervals", "20"]);
    assert_eq!(code, 0);
    assert!(out.contains("ModelKind::Prbm"));
}

#[test]
fn curve_under_the_beam_model() {
    let (code, out, _) = dttm(&[
        "curve",
        "--model",
        "beam",
        "--from-um",
        "-5",
        "--to-um",
        "5",
        "--points",
        "11",
    ]);
    assert_eq!(code, 0);
    let lines: Vec<&str> = out.lines().collect();
    assert!(lines[0].starts_with("x_um,force_uN,energy_pJ"));
    assert_eq!(lines.len(), 12);
}

#[test]
fn compare_reports_both_models_and_the_prbm_error() {
    let plot = std::env::temp_dir().join(format!("dttm-compare-{}.svg", std::process::id()));
    let (code, out, err) = dttm(&["compare", "--plot", plot.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("PRBM: tristable") && out.contains("beam: tristable"),
        "{out}"
    );
    let up = out.lines().find(|l| l.starts_with("stable up")).unwrap();
    assert!(
        up.contains("+20.95") && up.contains("+18.07") || up.contains("+18.08"),
        "{up}"
    );
    assert!(up.contains("+15.9 %"), "{up}");
    let svg = std::fs::read_to_string(&plot).unwrap();
    assert!(svg.contains("PRBM (paper)") && svg.contains("beam model"));
    std::fs::remove_file(&plot).ok();
}
