//! Generates the paper device's tables from `designs/paper-2009.toml` with the full
//! solver of dttm-tables (see `dttm_tables::codegen`).
fn main() {
    let design = concat!(env!("CARGO_MANIFEST_DIR"), "/../designs/paper-2009.toml");
    let opts = dttm_tables::codegen::TableOptions {
        ident: "PAPER_2009".into(),
        crate_path: "crate".into(),
        ..Default::default()
    };
    if let Err(e) = dttm_tables::codegen::write_table_for_build(design, &opts) {
        eprintln!("dttm-core: cannot generate the paper device's tables: {e}");
        std::process::exit(1);
    }
}
