//! The beam model's costs: the paper device's 601-point curve from -30 to +30 um (target:
//! under 50 ms), and one equilibria-and-thresholds analysis. `cargo bench -p dttm-tables
//! --bench beam`.
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use dttm_tables::{analysis::analyse, beam::BeamDevice, design::Design};

fn beam(c: &mut Criterion) {
    let device = BeamDevice::new(&Design::paper_2009());
    c.bench_function("beam curve 601 points -30..30 um", |b| {
        b.iter(|| {
            device
                .curve(black_box(-30.0), black_box(30.0), 601)
                .unwrap()
        })
    });
    c.bench_function("beam equilibria and thresholds", |b| {
        b.iter(|| analyse(black_box(&device)).unwrap())
    });
}

criterion_group!(benches, beam);
criterion_main!(benches);
