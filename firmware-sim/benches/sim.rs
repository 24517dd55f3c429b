//! Simulated switches per second: closed-loop center <-> up on the nominal paper device
//! (table solved once, outside the measurement), and the plant's integration step.
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use dttm_core::controller::Mode;
use dttm_core::table::State;
use dttm_firmware_sim::force_table::{DenseForceTable, DeviceCurve};
use dttm_firmware_sim::plant::{Plant, PlantParams, DEFAULT_DT_US};
use dttm_firmware_sim::sim::{random_targets, SimConfig, Simulation};
use dttm_tables::design::Design;
use std::hint::black_box;

fn switches(c: &mut Criterion) {
    let mut g = c.benchmark_group("switches");
    for (name, mode) in [
        ("closed_loop", Mode::ClosedLoop),
        ("open_loop", Mode::OpenLoop),
    ] {
        let targets = random_targets(20, 7, State::Center);
        g.throughput(Throughput::Elements(targets.len() as u64));
        g.sample_size(10);
        let mut sim = Simulation::new(SimConfig::paper(mode)).expect("paper device");
        g.bench_function(name, |b| {
            b.iter(|| {
                let out = sim.run_sequence(black_box(&targets));
                black_box(out.len())
            })
        });
    }
    g.finish();
}

fn plant_step(c: &mut Criterion) {
    let t = DenseForceTable::shared(&Design::paper_2009()).expect("paper device");
    let mut p = Plant::new(DeviceCurve::new(t), PlantParams::default(), 0.0);
    c.bench_function("plant_rk4_step", |b| {
        b.iter(|| {
            if p.state.x_um.abs() < 1e-3 {
                p.state.v_um_per_us = 2.0;
            }
            p.step(DEFAULT_DT_US, black_box([1.0; 3]));
            black_box(p.state.x_um)
        })
    });
}

criterion_group!(benches, switches, plant_step);
criterion_main!(benches);
