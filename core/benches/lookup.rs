//! dttm-core's hot paths on the host: one force lookup, one stiffness lookup, one
//! position classification. `cargo bench -p dttm-core`.
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use dttm_core::devices::PAPER_2009;

fn lookup(c: &mut Criterion) {
    let t = &PAPER_2009;
    // A spread of positions so that the branch predictor does not learn one interval.
    let xs: Vec<f32> = (0..256)
        .map(|i| -30.0 + 60.0 * ((i * 97) % 256) as f32 / 256.0)
        .collect();
    let mut i = 0usize;
    c.bench_function("force lookup", |b| {
        b.iter(|| {
            i = (i + 1) & 255;
            t.force.force_un(black_box(xs[i]))
        })
    });
    c.bench_function("stiffness lookup", |b| {
        b.iter(|| {
            i = (i + 1) & 255;
            t.force.stiffness_un_per_um(black_box(xs[i]))
        })
    });
    c.bench_function("classify position", |b| {
        b.iter(|| {
            i = (i + 1) & 255;
            t.classify(black_box(xs[i]))
        })
    });
}

criterion_group!(benches, lookup);
criterion_main!(benches);
