//! dttm-core's shipped tables are checked in (core/src/tables/, so that dttm-core builds
//! without the solver); this test keeps them honest: it regenerates each one from its
//! design file and names the first entry that differs.

use dttm_tables::codegen::{generate, TableOptions};
use dttm_tables::design::Design;
use std::path::Path;

/// The command that rewrites the checked-in file, from the workspace root.
const REGENERATE: &str = "cargo run -p dttm-tables --bin dttm -- table --design designs/paper-2009.toml --ident PAPER_2009 --crate-path crate --out core/src/tables/paper_2009.rs";

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

/// The first line where `shipped` and `fresh` differ: its number and both lines.
fn first_difference(shipped: &str, fresh: &str) -> Option<(usize, String, String)> {
    let (mut a, mut b) = (shipped.lines(), fresh.lines());
    for n in 1.. {
        match (a.next(), b.next()) {
            (None, None) => return None,
            (x, y) if x == y => continue,
            (x, y) => {
                let show = |l: Option<&str>| l.map_or("(end of file)".to_string(), str::to_string);
                return Some((n, show(x), show(y)));
            }
        }
    }
    None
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
    let shipped = std::fs::read_to_string(&path).unwrap();
    if let Some((line, was, is)) = first_difference(&shipped, &fresh.source) {
        panic!(
            "{} is stale: line {line} is\n  {was}\nand the generator makes\n  {is}\nRegenerate it with\n  {REGENERATE}",
            path.display()
        );
    }
}
