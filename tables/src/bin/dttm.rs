//! The `dttm` command-line tool; everything lives in [`dttm_tables::cli`].

fn main() {
    let code = dttm_tables::cli::run(
        std::env::args_os(),
        &mut std::io::stdout().lock(),
        &mut std::io::stderr().lock(),
    );
    std::process::exit(code);
}
