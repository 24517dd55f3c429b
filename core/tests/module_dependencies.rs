//! The crate's modules depend on each other one way only: no module imports a module
//! that imports it, directly or through others. In particular calibration builds on the
//! tables alone, and the controller on calibration (not the other way round).
//!
//! A module's dependencies are the `crate::<module>` paths in its source files (every
//! file of a module directory), comments and docs left out.
use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::Path;

const MODULES: [&str; 6] = [
    "calibration",
    "controller",
    "hardware",
    "math",
    "memory",
    "table",
];

/// The source of module `m`, comment lines left out.
fn source(m: &str) -> String {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let file = src.join(format!("{m}.rs"));
    let mut files = Vec::new();
    if file.is_file() {
        files.push(file);
    }
    let dir = src.join(m);
    if dir.is_dir() {
        for entry in fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "rs") {
                files.push(path);
            }
        }
    }
    assert!(!files.is_empty(), "no source for module {m}");
    let mut text = String::new();
    for f in files {
        for line in fs::read_to_string(&f).unwrap().lines() {
            let code = line.split("//").next().unwrap_or("");
            text.push_str(code);
            text.push('\n');
        }
    }
    text
}

/// The first path segments after each `crate::` in `text` (`crate::{a::X, b}` gives both).
fn crate_paths(text: &str) -> BTreeSet<String> {
    let ident = |s: &str| -> String {
        s.trim_start()
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect()
    };
    let mut out = BTreeSet::new();
    for (at, _) in text.match_indices("crate::") {
        let rest = &text[at + "crate::".len()..];
        if let Some(group) = rest.strip_prefix('{') {
            // Top-level items of the group: split at commas outside nested braces.
            let mut depth = 0;
            let mut start = 0;
            for (i, c) in group.char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => {
                        out.insert(ident(&group[start..i]));
                        break;
                    }
                    '}' => depth -= 1,
                    ',' if depth == 0 => {
                        out.insert(ident(&group[start..i]));
                        start = i + 1;
                    }
                    _ => {}
                }
            }
        } else {
            out.insert(ident(rest));
        }
    }
    out
}

fn graph() -> BTreeMap<&'static str, BTreeSet<&'static str>> {
    MODULES
        .iter()
        .map(|&m| {
            let paths = crate_paths(&source(m));
            let deps = MODULES
                .iter()
                .copied()
                .filter(|&o| o != m && paths.contains(o))
                .collect();
            (m, deps)
        })
        .collect()
}

#[test]
fn the_path_reader_sees_plain_and_grouped_paths() {
    let text = "use crate::table::State;\nuse crate::{math, controller::{Event, Fault}};\nlet x = crate::memory::f();\n";
    let want: BTreeSet<String> = ["table", "math", "controller", "memory"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    assert_eq!(crate_paths(text), want);
    assert!(!source("calibration").contains("//"));
}

#[test]
fn no_module_depends_on_itself_through_others() {
    let g = graph();
    println!("{g:#?}");
    // Depth-first: a module met again while still on the path closes a circle.
    fn visit<'a>(
        m: &'a str,
        g: &BTreeMap<&'a str, BTreeSet<&'a str>>,
        path: &mut Vec<&'a str>,
        done: &mut BTreeSet<&'a str>,
    ) {
        if done.contains(m) {
            return;
        }
        if let Some(i) = path.iter().position(|&p| p == m) {
            panic!("import circle: {} -> {m}", path[i..].join(" -> "));
        }
        path.push(m);
        for &d in &g[m] {
            visit(d, g, path, done);
        }
        path.pop();
        done.insert(m);
    }
    let mut done = BTreeSet::new();
    for m in MODULES {
        visit(m, &g, &mut Vec::new(), &mut done);
    }
}

#[test]
fn calibration_builds_on_the_tables_alone_and_the_controller_on_it() {
    let g = graph();
    let calibration: Vec<_> = g["calibration"].iter().copied().collect();
    assert_eq!(calibration, ["math", "table"]);
    assert!(g["controller"].contains("calibration"));
    assert!(g["table"].is_empty(), "table imports {:?}", g["table"]);
}
