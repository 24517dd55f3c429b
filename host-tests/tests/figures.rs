//! Every figure the tools write, laid out as the renderer sets it: no text leaves the
//! canvas and no two legend entries overlap (`dttm_tables::explore::png::layout_faults`,
//! text measured in the bundled DejaVu Sans).
//!
//! The figures: `dttm report` of the paper's design and of `designs/stiff-frame.toml`
//! (whose parts snap), `dttm map` on a small grid (SVG and PNG), `dttm variation` with a
//! few samples, `dttm compare`, and dttm-sim's trace plot of a short sequence in closed
//! and in open loop (through `dttm_firmware_sim::trace::to_svg`).
//!
//! Each figure is written to a fresh folder under the system's temporary folder, or to
//! `DTTM_FIGURES_DIR` when set, there with a PNG of each SVG beside it (2 PNG pixels per
//! SVG pixel) to look at.

use dttm_core::controller::Mode;
use dttm_core::table::State;
use dttm_firmware_sim::sim::{SimConfig, Simulation};
use dttm_firmware_sim::trace;
use dttm_tables::cli::run;
use dttm_tables::explore::png::{layout_faults, svg_to_png};
use std::path::PathBuf;

/// The folder the figures go to: `DTTM_FIGURES_DIR`, else a fresh one per test run.
fn out_dir() -> PathBuf {
    let dir = match std::env::var_os("DTTM_FIGURES_DIR") {
        Some(d) => PathBuf::from(d),
        None => std::env::temp_dir().join(format!("dttm-figures-{}", std::process::id())),
    };
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn design(name: &str) -> String {
    format!("{}/../designs/{name}", env!("CARGO_MANIFEST_DIR"))
}

/// Runs `dttm` with `args`; panics with its output unless it exits with one of `ok`.
fn dttm(args: &[&str], ok: &[i32]) {
    let (mut o, mut e) = (Vec::new(), Vec::new());
    let mut argv = vec!["dttm"];
    argv.extend_from_slice(args);
    let code = run(argv, &mut o, &mut e);
    assert!(
        ok.contains(&code),
        "dttm {args:?} exited {code}\n{}\n{}",
        String::from_utf8_lossy(&o),
        String::from_utf8_lossy(&e)
    );
}

/// Fails naming `figure` and every text at fault in `svg`; writes a PNG beside it when
/// `DTTM_FIGURES_DIR` is set.
fn check(figure: &str, svg: &str) {
    if let Some(d) = std::env::var_os("DTTM_FIGURES_DIR") {
        let png = svg_to_png(svg, 2.0).unwrap();
        std::fs::write(PathBuf::from(d).join(format!("{figure}.png")), png).unwrap();
    }
    let faults = layout_faults(svg).unwrap_or_else(|e| panic!("{figure}: {e}"));
    assert!(
        faults.is_empty(),
        "figure {figure}: {} layout faults:\n  {}",
        faults.len(),
        faults.join("\n  ")
    );
}

/// Runs `dttm` writing its SVG to `<figure>.svg` (`args` take `{svg}` for the path), then
/// checks it.
fn tool_figure(figure: &str, args: &[&str], ok: &[i32]) {
    let path = out_dir().join(format!("{figure}.svg"));
    let p = path.to_str().unwrap().to_string();
    let args: Vec<String> = args.iter().map(|a| a.replace("{svg}", &p)).collect();
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    dttm(&args, ok);
    let svg = std::fs::read_to_string(&path).unwrap();
    check(figure, &svg);
}

#[test]
fn report_of_the_papers_design() {
    tool_figure("report-paper-2009", &["report", "--plot", "{svg}"], &[0]);
}

#[test]
fn report_of_a_design_whose_parts_snap() {
    let d = design("stiff-frame.toml");
    tool_figure(
        "report-stiff-frame",
        &["report", "--design", &d, "--plot", "{svg}"],
        &[0],
    );
}

#[test]
fn map_on_a_small_grid_svg_and_png() {
    // Over this grid: tristable cells (windows up to 11 uN: six bands), cells whose parts
    // snap, bistable and monostable ones: every class in the legend.
    let dir = out_dir();
    let png = dir.join("map-tool.png");
    let csv = dir.join("map.csv");
    tool_figure(
        "map",
        &[
            "map",
            "--x",
            "upper.theta1o_deg:1.85:4.85:4",
            "--y",
            "a_um:2:20:4",
            "--plot",
            "{svg}",
            "--png",
            png.to_str().unwrap(),
            "--png-scale",
            "0.5",
            "--csv",
            csv.to_str().unwrap(),
        ],
        &[0],
    );
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "the map's PNG");
}

#[test]
fn variation_with_a_few_samples() {
    tool_figure(
        "variation",
        &[
            "variation",
            "--tol",
            "over_etch_um=0.02",
            "--tol",
            "youngs_modulus_gpa=8",
            "--samples",
            "24",
            "--plot",
            "{svg}",
        ],
        &[0],
    );
}

#[test]
fn compare_of_the_papers_design() {
    tool_figure("compare", &["compare", "--plot", "{svg}"], &[0]);
}

/// dttm-sim's trace plot of a short sequence in `mode`.
fn sim_figure(figure: &str, mode: Mode) {
    let mut cfg = SimConfig::paper(mode);
    cfg.record_trace = true;
    let mut sim = Simulation::new(cfg).unwrap();
    let outcomes = sim.run_sequence(&[State::Up, State::Center, State::Down, State::Center]);
    // The title and subtitle dttm-sim itself writes: what the shuttle did.
    let (title, mut lines) = trace::headline(State::Center, &outcomes, mode == Mode::OpenLoop);
    lines.push("a short sequence on the paper's device; seed 1".to_string());
    let svg = trace::to_svg(
        &title,
        &lines.join("\n"),
        sim.trace(),
        sim.truth(),
        &outcomes,
    );
    std::fs::write(out_dir().join(format!("{figure}.svg")), &svg).unwrap();
    check(figure, &svg);
}

#[test]
fn simulator_sequence_plot_closed_loop() {
    sim_figure("sim-sequence-closed-loop", Mode::ClosedLoop);
}

#[test]
fn simulator_sequence_plot_open_loop() {
    sim_figure("sim-sequence-open-loop", Mode::OpenLoop);
}
