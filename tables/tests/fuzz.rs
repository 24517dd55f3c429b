//! Fuzzing the design files: arbitrary bytes and arbitrary TOML values fed to
//! `Design::from_toml_str`, and the designs it accepts fed to every `dttm` command
//! in-process. Whatever the input, the outcome is a design or a refusal naming a key,
//! and every command ends with one of its documented exit statuses; nothing panics.
//!
//! Sized to seconds in CI; `PROPTEST_CASES=N` scales every property (the command
//! property runs a twentieth of N, at least 4: each case solves a device). A failure
//! proptest finds is written to `fuzz.proptest-regressions` beside this file and
//! replayed first on every later run; inputs worth keeping by name go into
//! `fuzz-corpus/` (replayed by `the_corpus_of_found_inputs_is_answered_as_it_says`, each
//! file saying in its first comment what the answer must be).
#![cfg(feature = "cli")]

use dttm_tables::design::{
    key_range, Design, DYNAMICS_RANGES, KEY_RANGES, PAPER_2009_TOML, PART_KEYS,
};
use proptest::prelude::*;
use proptest::test_runner::{Config, FileFailurePersistence, TestRunner};
use std::path::{Path, PathBuf};

mod common;
use common::dttm;

/// Cases of the cheap properties: `PROPTEST_CASES`, else a CI-sized default.
fn cases(default: u32) -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

fn config(cases: u32) -> Config {
    Config {
        cases,
        // Keep CI bounded even when a case fails: shrinking re-runs commands.
        max_shrink_iters: 256,
        // Failures persist beside this file and replay first (the path is the package's:
        // cargo runs integration tests in tables/).
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct(
            "tests/fuzz.proptest-regressions",
        ))),
        ..Config::default()
    }
}

/// Every dotted key a design file may hold, plus keys it must refuse.
fn keys() -> Vec<String> {
    let mut k: Vec<String> = KEY_RANGES[..4].iter().map(|r| r.key.to_string()).collect();
    for part in ["upper", "lower"] {
        for key in PART_KEYS {
            k.push(format!("{part}.{key}"));
        }
    }
    k.extend(
        [
            "name",
            "model.kind",
            "tolerances.over_etch_um",
            "tolerances.hc_um",
            "tolerances.upper.theta1o_deg",
            "tolerances.distribution",
            "dynamics.mass_ng",
            "dynamics.damping_un_us_per_um",
            "dynamics.quality_factor",
            "dynamics.stiffness",
            "dynamics",
            "upper.foo_um",
            "material.density",
            "extra",
            "upper",
            "material",
            "tolerances",
        ]
        .map(String::from),
    );
    k
}

/// Floats that stress a number: the class edges, the values the issue found, each
/// range's bounds and just beyond them.
fn interesting_floats() -> Vec<f64> {
    let mut v = vec![
        0.0,
        -0.0,
        1.0,
        -1.0,
        f64::MIN_POSITIVE,
        5e-324,
        1e-300,
        3e38,
        1e308,
        f64::MAX,
        f64::MIN,
        1e9,
        9_999_999.0,
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
    ];
    for r in KEY_RANGES.iter().chain(&DYNAMICS_RANGES) {
        let eps = (r.max - r.min) * 1e-9;
        v.extend([r.min, r.max, r.min - eps, r.max + eps]);
    }
    v
}

/// A TOML value of any type, floats weighted towards the ones that matter.
fn value() -> impl Strategy<Value = toml::Value> {
    let leaf = prop_oneof![
        4 => prop::sample::select(interesting_floats()).prop_map(toml::Value::Float),
        3 => (-3.0f64..3.0).prop_map(|e| toml::Value::Float(10f64.powf(e))),
        2 => any::<f64>().prop_map(toml::Value::Float),
        2 => any::<i64>().prop_map(toml::Value::Integer),
        1 => "[ -~]{0,12}".prop_map(toml::Value::String),
        1 => prop::sample::select(vec!["prbm", "beam", "normal", "uniform", "", "fem"])
            .prop_map(|s| toml::Value::String(s.into())),
        1 => any::<bool>().prop_map(toml::Value::Boolean),
    ];
    leaf.prop_recursive(2, 8, 3, |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..3).prop_map(toml::Value::Array),
            prop::collection::btree_map("[a-z_]{1,8}", inner, 0..3)
                .prop_map(|m| toml::Value::Table(m.into_iter().collect())),
        ]
    })
}

/// How one key of the paper's design is changed.
#[derive(Debug, Clone)]
enum Edit {
    /// Set to a value (creating its tables).
    Set(String, toml::Value),
    /// The part key scaled by a factor (a design near the paper's, mostly accepted).
    Scale(String, f64),
    /// Removed.
    Remove(String),
}

fn edit() -> impl Strategy<Value = Edit> {
    let k = prop::sample::select(keys());
    let part_key = prop::sample::select(
        PART_KEYS
            .iter()
            .flat_map(|k| [format!("upper.{k}"), format!("lower.{k}")])
            .collect::<Vec<_>>(),
    );
    prop_oneof![
        3 => (k.clone(), value()).prop_map(|(k, v)| Edit::Set(k, v)),
        4 => (part_key, 0.5f64..1.5).prop_map(|(k, f)| Edit::Scale(k, f)),
        1 => k.prop_map(Edit::Remove),
    ]
}

/// The paper's design as a TOML table, with `[lower]` written out when `split`.
fn paper_table(split: bool) -> toml::Table {
    let mut t: toml::Table = PAPER_2009_TOML.parse().expect("the paper's design is TOML");
    if split {
        let upper = t["upper"].clone();
        t.insert("lower".into(), upper);
    }
    t
}

fn apply(t: &mut toml::Table, e: &Edit) {
    let (path, action) = match e {
        Edit::Set(k, _) | Edit::Scale(k, _) | Edit::Remove(k) => (k, e),
    };
    let parts: Vec<&str> = path.split('.').collect();
    let mut cur = t;
    for p in &parts[..parts.len() - 1] {
        let entry = cur
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if !entry.is_table() {
            *entry = toml::Value::Table(toml::Table::new());
        }
        cur = entry.as_table_mut().expect("made a table above");
    }
    let last = parts[parts.len() - 1].to_string();
    match action {
        Edit::Set(_, v) => {
            cur.insert(last, v.clone());
        }
        Edit::Scale(_, f) => {
            if let Some(toml::Value::Float(x)) = cur.get_mut(&last) {
                *x *= f;
            }
        }
        Edit::Remove(_) => {
            cur.remove(&last);
        }
    }
}

/// A design file's text: the paper's with some edits.
fn design_text() -> impl Strategy<Value = String> {
    (any::<bool>(), prop::collection::vec(edit(), 0..6)).prop_map(|(split, edits)| {
        let mut t = paper_table(split);
        for e in &edits {
            apply(&mut t, e);
        }
        toml::to_string(&t).unwrap_or_else(|_| format!("{t}"))
    })
}

/// Reads a text as a design file named `fuzz.toml`: the design (`None` when refused);
/// a refusal must name that file and, for a number with a range, why.
fn read(text: &str) -> Result<Option<Design>, TestCaseError> {
    match Design::from_toml_str(text, Path::new("fuzz.toml")) {
        Ok(d) => {
            prop_assert!(d.validate().is_ok(), "accepted but invalid: {d:?}");
            Ok(Some(d))
        }
        Err(e) => {
            let msg = e.to_string();
            prop_assert!(msg.starts_with("fuzz.toml: "), "{msg}");
            prop_assert!(!e.reason.is_empty(), "{msg}");
            // A number refused where a design has it (not an unknown key that happens to
            // share a part key's name) says what is wrong with it: the range, or why
            // the value is not a number the range could hold.
            if let (Some(r), true) = (key_range(&e.key), e.key.contains('.')) {
                let said = [
                    r.describe().as_str(),
                    "unknown key",
                    "must be finite",
                    "must be a number",
                    "missing key",
                    "after an over-etch",
                    "frame member",
                    "tips stand",
                    "must be positive",
                    "widths (",
                    "wider in plane",
                ]
                .iter()
                .any(|w| msg.contains(w));
                prop_assert!(said, "a ranged key's refusal says why: {msg}");
            }
            Ok(None)
        }
    }
}

#[test]
fn arbitrary_bytes_are_a_design_or_a_refusal() {
    let mut runner = TestRunner::new(config(cases(2000)));
    let fragments = prop::sample::select(vec![
        "name = \"x\"\n",
        "[material]\n",
        "youngs_modulus_gpa = ",
        "[upper]\n",
        "[lower]\n",
        "[tolerances]\n",
        "lc_um = ",
        "1e308",
        "nan",
        "-inf",
        "0x7f",
        "\"\\u0000\"",
        "[[upper]]\n",
        "= = =",
        "\n",
        "\u{feff}",
    ]);
    let text = prop_oneof![
        prop::collection::vec(any::<u8>(), 0..300)
            .prop_map(|b| String::from_utf8_lossy(&b).into_owned()),
        prop::collection::vec(fragments, 0..20).prop_map(|f| f.concat()),
        (prop::collection::vec(any::<u8>(), 0..40), 0usize..2000).prop_map(|(b, at)| {
            let mut t = PAPER_2009_TOML.to_string();
            let at = (0..=at.min(t.len()))
                .rev()
                .find(|&i| t.is_char_boundary(i))
                .unwrap_or(0);
            t.insert_str(at, &String::from_utf8_lossy(&b));
            t
        }),
    ];
    runner.run(&text, |t| read(&t).map(|_| ())).unwrap();
}

#[test]
fn arbitrary_values_are_a_design_or_a_refusal_naming_the_key() {
    let mut runner = TestRunner::new(config(cases(1000)));
    let accepted = std::cell::Cell::new(0u32);
    runner
        .run(&design_text(), |t| match read(&t)? {
            Some(d) => {
                accepted.set(accepted.get() + 1);
                // The accepted design goes through its own TOML unchanged.
                let back = Design::from_toml_str(&d.to_toml(), Path::new("again.toml"))
                    .map_err(|e| TestCaseError::fail(format!("{e}\n{}", d.to_toml())))?;
                prop_assert_eq!(back.fingerprint(), d.fingerprint());
                Ok(())
            }
            None => Ok(()),
        })
        .unwrap();
    eprintln!(
        "arbitrary values: {} cases, {} designs accepted",
        runner.config().cases,
        accepted.get()
    );
    // The generator is worth its cases only if it reaches both answers.
    assert!(accepted.get() > 0, "no generated design was accepted");
}

/// A temp path this run owns.
fn temp(tag: &str, ext: &str) -> PathBuf {
    common::temp_path("fuzz", tag, ext)
}

/// One `dttm` command on a design file, with small arguments.
fn command(which: usize, design: &str, u: f64) -> (Vec<String>, Vec<PathBuf>) {
    let plot = temp("plot", "svg");
    let out = temp("out", "rs");
    let csv = temp("cells", "csv");
    let png = temp("map", "png");
    let p = |p: &PathBuf| p.to_str().expect("UTF-8 temp path").to_string();
    let args: Vec<String> = match which {
        0 => vec!["check".into(), "--json".into()],
        1 => vec![
            "curve".into(),
            "--from-um".into(),
            format!("{}", -40.0 * u),
            "--to-um".into(),
            format!("{}", 40.0 * u + 1e-3),
            "--points".into(),
            "7".into(),
        ],
        2 => vec!["report".into(), "--plot".into(), p(&plot)],
        3 => vec![
            "table".into(),
            "--intervals".into(),
            "6".into(),
            "--out".into(),
            p(&out),
        ],
        4 => vec!["compare".into(), "--plot".into(), p(&plot)],
        5 => vec![
            "map".into(),
            "--x".into(),
            format!("a_um:{}:{}:2", 1.0 + 4.0 * u, 6.0 + 4.0 * u),
            "--y".into(),
            "over_etch_um:0.05:0.1:2".into(),
            "--csv".into(),
            p(&csv),
            "--plot".into(),
            p(&plot),
            "--png".into(),
            p(&png),
        ],
        6 => vec![
            "variation".into(),
            "--tol".into(),
            "over_etch_um=0.005".into(),
            "--samples".into(),
            "3".into(),
            "--plot".into(),
            p(&plot),
        ],
        _ => vec![
            "calibrate".into(),
            "--up-um".into(),
            format!("{}", 15.0 + 10.0 * u),
            "--down-um".into(),
            format!("{}", -15.0 - 10.0 * u),
        ],
    };
    let mut all = vec![args[0].clone(), "--design".into(), design.to_string()];
    all.extend_from_slice(&args[1..]);
    (all, vec![plot, out, csv, png])
}

#[test]
fn every_command_answers_every_accepted_design() {
    let n = (cases(320) / 20).max(4);
    let mut runner = TestRunner::new(config(n));
    let accepted = design_text().prop_filter_map("refused designs reach no command", |t| {
        Design::from_toml_str(&t, Path::new("fuzz.toml")).ok()
    });
    let strategy = (accepted, 0usize..8, 0.0f64..1.0, 0u8..8);
    let ran = std::cell::RefCell::new(std::collections::BTreeMap::<(String, i32), u32>::new());
    runner
        .run(&strategy, |(mut d, which, u, beam)| {
            // The beam model, dearer in a debug build, for one case in eight.
            d.model_kind = if beam == 0 {
                dttm_tables::design::ModelKind::Beam
            } else {
                dttm_tables::design::ModelKind::Prbm
            };
            let file = temp("design", "toml");
            let text = d.to_toml();
            std::fs::write(&file, &text).expect("temp file");
            let (args, outputs) = command(which, file.to_str().expect("UTF-8"), u);
            let argv: Vec<&str> = args.iter().map(String::as_str).collect();
            let r = dttm(&argv);
            *ran.borrow_mut()
                .entry((format!("{} {}", argv[0], d.model_kind), r.code))
                .or_default() += 1;
            for o in &outputs {
                let _ = std::fs::remove_file(o);
            }
            let _ = std::fs::remove_file(&file);
            prop_assert!(
                [0, 2, 3, 4].contains(&r.code),
                "dttm {:?} exited {}: {}\n{}",
                argv,
                r.code,
                r.err,
                text
            );
            if r.code == 2 {
                // The design was accepted, so only an argument the design makes
                // impossible (a map axis beyond a range) can be refused, and it is named.
                prop_assert!(r.err.contains("dttm: "), "{}", r.err);
            }
            if which == 0 && r.code != 4 {
                let v: serde_json::Value = serde_json::from_str(&r.out)
                    .map_err(|e| TestCaseError::fail(format!("not JSON: {e}\n{}", r.out)))?;
                prop_assert_eq!(v["tristable"].as_bool(), Some(r.code == 0));
            }
            Ok(())
        })
        .unwrap();
    eprintln!(
        "commands run (command model, exit status: count): {:?}",
        ran.borrow()
    );
}

/// The first comment line of a corpus file: `# expect: refused KEY [TEXT...]` or
/// `# expect: accepted`.
fn expectation(text: &str) -> Option<Vec<String>> {
    text.lines()
        .find_map(|l| l.strip_prefix("# expect:"))
        .map(|rest| rest.split_whitespace().map(String::from).collect())
}

#[test]
fn the_corpus_of_found_inputs_is_answered_as_it_says() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz-corpus");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("tests/fuzz-corpus")
        .map(|e| e.expect("dir entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 4, "the corpus is {} files", files.len());
    for file in &files {
        let bytes = std::fs::read(file).expect("corpus file");
        let text = String::from_utf8_lossy(&bytes);
        let exp =
            expectation(&text).unwrap_or_else(|| panic!("{}: no `# expect:` line", file.display()));
        let name = file.to_str().expect("UTF-8 path");
        let r = dttm(&["check", "--design", name]);
        match exp.first().map(String::as_str) {
            Some("refused") => {
                assert_eq!(r.code, 2, "{name}: {}", r.err);
                assert!(r.err.contains(name), "{name}: names the file: {}", r.err);
                for needle in &exp[1..] {
                    assert!(
                        r.err.contains(needle.as_str()),
                        "{name}: lacks {needle:?}: {}",
                        r.err
                    );
                }
                assert!(r.out.is_empty(), "{name}: printed {}", r.out);
            }
            Some("accepted") => {
                assert!([0, 3, 4].contains(&r.code), "{name}: {} {}", r.code, r.err);
                for which in 0..8 {
                    let (args, outputs) = command(which, name, 0.5);
                    let argv: Vec<&str> = args.iter().map(String::as_str).collect();
                    let r = dttm(&argv);
                    for o in &outputs {
                        let _ = std::fs::remove_file(o);
                    }
                    assert!(
                        [0, 2, 3, 4].contains(&r.code),
                        "{argv:?}: {} {}",
                        r.code,
                        r.err
                    );
                }
            }
            other => panic!("{name}: unknown expectation {other:?}"),
        }
    }
}
