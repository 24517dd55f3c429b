//! dttm-core's shipped tables are checked in (core/src/tables/, so that dttm-core builds
//! without the solver); this test keeps them honest. It rebuilds each one from its design
//! file with the builder the generator prints, compares every value with what dttm-core
//! compiled in and names the first entry that differs (field, index, both values), then
//! compares the text (the header comments too) line by line.

use dttm_core::table::{DeviceTable, ForceTable, SwitchWindow};
use dttm_tables::codegen::{generate, TableOptions};
use dttm_tables::design::Design;
use std::path::Path;

/// The command that rewrites the checked-in file, from the workspace root.
const REGENERATE: &str = "cargo run -p dttm-tables --bin dttm -- table --design designs/paper-2009.toml --ident PAPER_2009 --crate-path crate --out core/src/tables/paper_2009.rs";

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

/// Every value of a table as (entry, value) in the order of its fields; `f32`s by their
/// exact decimal (`{:?}` round-trips), so that equal text means equal bits.
fn entries(t: &DeviceTable) -> Vec<(String, String)> {
    let mut v = Vec::new();
    let mut put = |k: String, x: String| v.push((k, x));
    put("name".into(), format!("{:?}", t.name));
    put("fingerprint".into(), format!("{:#018x}", t.fingerprint));
    put("model".into(), format!("{:?}", t.model));
    force_entries(&mut put, "force", &t.force);
    let e = &t.equilibria;
    for (k, x) in [
        ("down_um", e.down_um),
        ("unstable_low_um", e.unstable_low_um),
        ("center_um", e.center_um),
        ("unstable_high_um", e.unstable_high_um),
        ("up_um", e.up_um),
    ] {
        put(format!("equilibria.{k}"), format!("{x:?}"));
    }
    window_entries(&mut put, "windows", Some(&t.windows));
    put("peak_force_un".into(), format!("{:?}", t.peak_force_un));
    put(
        "max_table_error_un".into(),
        format!("{:?}", t.max_table_error_un),
    );
    window_entries(&mut put, "robust_windows", t.robust_windows.as_ref());
    put("dynamics".into(), format!("{:?}", t.dynamics));
    match &t.return_path {
        None => put("return_path".into(), "None".into()),
        Some(r) => {
            force_entries(&mut put, "return_path.force", &r.force);
            put(
                "return_path.unstable_low_um".into(),
                format!("{:?}", r.unstable_low_um),
            );
            put(
                "return_path.unstable_high_um".into(),
                format!("{:?}", r.unstable_high_um),
            );
        }
    }
    v
}

fn force_entries(put: &mut impl FnMut(String, String), at: &str, f: &ForceTable) {
    put(format!("{at}.x_min_um"), format!("{:?}", f.x_min_um));
    put(format!("{at}.step_um"), format!("{:?}", f.step_um));
    put(format!("{at}.inv_step"), format!("{:?}", f.inv_step));
    put(format!("{at}.coeffs.len()"), f.coeffs.len().to_string());
    for (i, c) in f.coeffs.iter().enumerate() {
        for (j, x) in c.iter().enumerate() {
            put(format!("{at}.coeffs[{i}][{j}]"), format!("{x:?}"));
        }
    }
    put(
        format!("{at}.energy_pj.len()"),
        f.energy_pj.len().to_string(),
    );
    for (i, x) in f.energy_pj.iter().enumerate() {
        put(format!("{at}.energy_pj[{i}]"), format!("{x:?}"));
    }
}

fn window_entries(put: &mut impl FnMut(String, String), at: &str, ws: Option<&[SwitchWindow; 6]>) {
    let Some(ws) = ws else {
        return put(at.into(), "None".into());
    };
    for (i, w) in ws.iter().enumerate() {
        put(format!("{at}[{i}]"), format!("{w:?}"));
    }
}

/// The first entry whose values differ, with both (`(missing)` past the end of one).
fn first_difference(
    shipped: &[(String, String)],
    fresh: &[(String, String)],
) -> Option<(String, String, String)> {
    let missing = || ("(missing)".to_string(), "(missing)".to_string());
    (0..shipped.len().max(fresh.len())).find_map(|i| {
        let (ka, a) = shipped.get(i).cloned().unwrap_or_else(missing);
        let (kb, b) = fresh.get(i).cloned().unwrap_or_else(missing);
        (ka != kb || a != b).then(|| {
            let k = if ka == "(missing)" { kb } else { ka };
            (k, a, b)
        })
    })
}

/// The first line where two texts differ: its number and both lines.
fn first_line_difference(shipped: &str, fresh: &str) -> Option<(usize, String, String)> {
    let (a, b): (Vec<&str>, Vec<&str>) = (shipped.lines().collect(), fresh.lines().collect());
    let show = |l: Option<&&str>| l.map_or("(end of file)".to_string(), |l| l.to_string());
    (0..a.len().max(b.len()))
        .find(|&i| a.get(i) != b.get(i))
        .map(|i| (i + 1, show(a.get(i)), show(b.get(i))))
}

#[test]
fn the_paper_table_in_dttm_core_is_what_the_generator_makes() {
    let design = Design::from_file(&root().join("designs/paper-2009.toml")).unwrap();
    let opts = TableOptions {
        ident: "PAPER_2009".into(),
        crate_path: "crate".into(),
        ..TableOptions::default()
    };
    let fresh = generate(&design, &opts).unwrap();
    let path = root().join("core/src/tables/paper_2009.rs");
    if let Some((entry, was, is)) = first_difference(
        &entries(&dttm_core::devices::PAPER_2009),
        &entries(fresh.table.table),
    ) {
        panic!(
            "{} is stale: PAPER_2009.{entry} is {was} in dttm-core and {is} from the generator. Regenerate it with\n  {REGENERATE}",
            path.display()
        );
    }
    let shipped = std::fs::read_to_string(&path).unwrap();
    if let Some((line, was, is)) = first_line_difference(&shipped, &fresh.source) {
        panic!(
            "{} is stale: line {line} is\n  {was}\nand the generator makes\n  {is}\nRegenerate it with\n  {REGENERATE}",
            path.display()
        );
    }
}

#[test]
fn a_difference_is_named_by_its_entry() {
    let a = entries(&dttm_core::devices::PAPER_2009);
    let mut b = a.clone();
    assert_eq!(first_difference(&a, &b), None);
    b[40].1 = "1.5".into();
    let (entry, was, is) = first_difference(&a, &b).unwrap();
    assert_eq!((entry.as_str(), is.as_str()), (a[40].0.as_str(), "1.5"));
    assert_eq!(was, a[40].1);
    assert!(entry.starts_with("force.coeffs["), "{entry}");
    assert_eq!(
        first_line_difference("a\nb\n", "a\nc\nd\n"),
        Some((2, "b".into(), "c".into()))
    );
}
