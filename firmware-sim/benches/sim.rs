//! Simulated switches per second: closed-loop center <-> up on the nominal paper device
//! (table solved once, outside the measurement), the plant's integration step, and the
//! cost of a plant's dense force table (12 001 nodes over +/-60 um) under each model.
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use dttm_core::controller::Mode;
use dttm_core::table::State;
use dttm_firmware_sim::force_table::{
    DenseForceTable, DeviceCurve, DEFAULT_RANGE_UM, DEFAULT_STEP_UM,
};
use dttm_firmware_sim::plant::{Plant, PlantParams, DEFAULT_DT_US};
use dttm_firmware_sim::sim::{random_targets, SimConfig, Simulation};
use dttm_tables::design::{Design, ModelKind};
use dttm_tables::force_model::Model;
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

fn plant_table(c: &mut Criterion) {
    let mut g = c.benchmark_group("plant_table");
    g.sample_size(10);
    let design = Design::paper_2009();
    for kind in ModelKind::ALL {
        g.bench_function(kind.as_str(), |b| {
            b.iter(|| {
                let t = DenseForceTable::build_model(
                    Model::of_kind(&design, kind),
                    DEFAULT_RANGE_UM,
                    DEFAULT_STEP_UM,
                )
                .expect("the paper device solves over the default range");
                black_box(t.nodes())
            })
        });
    }
    g.finish();
}

criterion_group!(benches, switches, plant_step, plant_table);
criterion_main!(benches);
