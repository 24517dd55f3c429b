//! The switching controller's step on the host: ns per `Controller::step` over a whole
//! closed-loop switch center -> up -> center of the paper device, on a small damped plant
//! driven by the table (20 ng, Q = 10; the plant's own cost is measured apart and is not
//! in the figure). `cargo bench -p dttm-core --bench controller`.
use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use dttm_core::controller::{
    ActuatorLimits, Controller, ControllerConfig, Inputs, Mode, Outputs, Reading,
};
use dttm_core::devices::PAPER_2009;
use dttm_core::table::State;

const LIMITS: ActuatorLimits = ActuatorLimits {
    max_up_un: 45.0,
    max_down_un: 45.0,
    resolution_un: 0.2,
};

/// (time, reading) pairs of two recorded switches, replayed into a fresh controller.
fn record() -> Vec<(u64, f32)> {
    let cfg = ControllerConfig::default_for(&PAPER_2009, LIMITS, Mode::ClosedLoop);
    let mut ctrl = Controller::new(&PAPER_2009, cfg, State::Center).unwrap();
    let k = PAPER_2009.force.stiffness_un_per_um(0.0).unwrap();
    let (m, c) = (20.0f32, (k * 20.0f32).sqrt() / 10.0);
    let (mut x, mut v, mut now) = (0.0f32, 0.0f32, 0u64);
    let mut log = Vec::new();
    for target in [State::Up, State::Center] {
        ctrl.command(target, now).unwrap();
        loop {
            log.push((now, x));
            let out: Outputs = ctrl.step(
                now,
                Inputs {
                    position: Some(Reading {
                        x_um: x,
                        at_us: now,
                    }),
                },
            );
            // 0.02 us steps over one control period.
            for _ in 0..(50 * cfg.period_us) {
                let f = PAPER_2009.force.force_un(x.clamp(-31.0, 31.0)).unwrap();
                v += (out.force_un - f - c * v) / m * 0.02;
                x += v * 0.02;
            }
            now += u64::from(cfg.period_us);
            if out.done.is_some() {
                break;
            }
        }
    }
    log
}

fn step(c: &mut Criterion) {
    let log = record();
    let mut g = c.benchmark_group("controller");
    g.throughput(Throughput::Elements(log.len() as u64));
    g.bench_function(
        "closed-loop step (replayed switch center->up->center)",
        |b| {
            b.iter(|| {
                let cfg = ControllerConfig::default_for(&PAPER_2009, LIMITS, Mode::ClosedLoop);
                let mut ctrl = Controller::new(&PAPER_2009, cfg, State::Center).unwrap();
                let mut targets = [State::Up, State::Center].into_iter();
                let mut sum = 0.0f32;
                let _ = ctrl.command(targets.next().unwrap(), 0);
                for &(now, x) in &log {
                    let out = ctrl.step(
                        now,
                        black_box(Inputs {
                            position: Some(Reading {
                                x_um: x,
                                at_us: now,
                            }),
                        }),
                    );
                    sum += out.force_un;
                    if out.done.is_some() {
                        if let Some(t) = targets.next() {
                            let _ = ctrl.command(t, now);
                        }
                    }
                }
                black_box(sum)
            })
        },
    );
    g.finish();
}

criterion_group!(benches, step);
criterion_main!(benches);
