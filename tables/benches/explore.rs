//! Design exploration costs (`cargo bench -p dttm-tables --bench explore`):
//! - one device analysed by the explorer's path (grid 0.25 um) against the full one;
//! - a 100 x 100 map of theta1o x theta2o around the paper design (target: under 5 s on
//!   the 2-core reference machine);
//! - a 10 000-sample Monte Carlo over process tolerances (target: under 10 s).
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use dttm_tables::analysis::{analyse, analyse_on_grid, default_range_um, COARSE_GRID_STEP_UM};
use dttm_tables::design::Design;
use dttm_tables::explore::map::{map_default, Axis};
use dttm_tables::explore::variation::{self, Tolerances, VariationOptions};
use dttm_tables::model::Device;
use std::time::Duration;

fn one_device(c: &mut Criterion) {
    let device = Device::new(&Design::paper_2009());
    let range = default_range_um(&device);
    c.bench_function("analysis, full grid 0.05 um", |b| {
        b.iter(|| analyse(black_box(&device)).unwrap())
    });
    c.bench_function("analysis, explorer grid 0.25 um", |b| {
        b.iter(|| analyse_on_grid(black_box(&device), range, COARSE_GRID_STEP_UM).unwrap())
    });
}

fn map_100x100(c: &mut Criterion) {
    let design = Design::paper_2009();
    let x = Axis::parse("theta1o_deg:2:6:100").unwrap();
    let y = Axis::parse("theta2o_deg:1:4:100").unwrap();
    let mut g = c.benchmark_group("map");
    g.sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(20));
    g.bench_function("100 x 100 theta1o x theta2o around paper-2009", |b| {
        b.iter(|| map_default(black_box(&design), &x, &y).unwrap())
    });
    g.finish();
}

/// A sensible tolerance set: over-etch 0.02 um, E 5 GPa, h_c and h_s 0.1 um,
/// theta1o and theta2o 0.05 deg (standard deviations; each part drawn on its own).
fn variation_10000(c: &mut Criterion) {
    let design = Design::paper_2009();
    let mut tol = Tolerances::default();
    for (k, v) in [
        ("over_etch_um", 0.02),
        ("youngs_modulus_gpa", 5.0),
        ("hc_um", 0.1),
        ("hs_um", 0.1),
        ("theta1o_deg", 0.05),
        ("theta2o_deg", 0.05),
    ] {
        tol.add(k, v).unwrap();
    }
    let opts = VariationOptions {
        samples: 10_000,
        seed: 42,
        ..VariationOptions::default()
    };
    let mut g = c.benchmark_group("variation");
    g.sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(30));
    g.bench_function("10 000 devices, 6 tolerances, paper-2009", |b| {
        b.iter(|| variation::run(black_box(&design), &tol, &opts, &|| {}).unwrap())
    });
    g.finish();
}

criterion_group!(benches, one_device, map_100x100, variation_10000);
criterion_main!(benches);
