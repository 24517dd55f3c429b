//! The full solver's costs: the paper device's 601-point curve from -30 to +30 um, and
//! one equilibria-and-thresholds analysis. `cargo bench -p dttm-tables`.
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use dttm_tables::{analysis::analyse, design::Design, model::Device};

fn solver(c: &mut Criterion) {
    let device = Device::new(&Design::paper_2009());
    c.bench_function("prbm curve 601 points -30..30 um", |b| {
        b.iter(|| {
            device
                .curve(black_box(-30.0), black_box(30.0), 601)
                .unwrap()
        })
    });
    c.bench_function("prbm equilibria and thresholds", |b| {
        b.iter(|| analyse(black_box(&device)).unwrap())
    });
}

criterion_group!(benches, solver);
criterion_main!(benches);
