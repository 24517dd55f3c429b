//! What the end-to-end tests of the `dttm` tool share: running it in-process and
//! unique temp paths.
#![allow(dead_code)]

use dttm_tables::cli;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

/// One run of the tool: exit status, stdout, stderr.
pub struct Ran {
    pub code: i32,
    pub out: String,
    pub err: String,
}

/// Runs `dttm ARGS` through `cli::run`.
pub fn dttm(args: &[&str]) -> Ran {
    let mut argv = vec!["dttm"];
    argv.extend_from_slice(args);
    let (mut out, mut err) = (Vec::new(), Vec::new());
    let code = cli::run(argv, &mut out, &mut err);
    Ran {
        code,
        out: String::from_utf8(out).expect("stdout is UTF-8"),
        err: String::from_utf8(err).expect("stderr is UTF-8"),
    }
}

/// A path in the temp directory that no other test (or test run) uses.
pub fn temp_path(suite: &str, tag: &str, ext: &str) -> PathBuf {
    static N: AtomicUsize = AtomicUsize::new(0);
    let n = N.fetch_add(1, Ordering::Relaxed);
    std::env::temp_dir().join(format!(
        "dttm-{suite}-test-{}-{n}-{tag}.{ext}",
        std::process::id()
    ))
}
