//! Random closed-loop switches of the paper's firmware tables on a plant of another
//! model or design: `cargo run --release -p dttm-host-tests --example foreign -- DEVICE
//! [PERIOD_US] [N] [SEED]`, DEVICE one of table, beam, measured, warp-out, warp-in.
//! `TRACE=up,center` prints those switches step by step instead; `GAIN` (braking gain
//! times the period) and `RAMP` (us) override the controller's defaults; `WATCH=i` prints
//! random switch i step by step.
use dttm_core::controller::{ActuatorLimits, Controller, ControllerConfig, Mode};
use dttm_core::devices::PAPER_2009;
use dttm_core::table::State;
use dttm_host_tests::foreign::{random_switches_traced, Curve, Plant};
use dttm_tables::design::{Design, ModelKind};

static PAPER_DYN: dttm_core::table::DeviceTable = dttm_core::table::DeviceTable {
    dynamics: Some(dttm_core::table::Dynamics {
        mass_ng: 20.0,
        damping_un_us_per_um: 0.45,
        center_crossing_us: 4.0,
        max_period_us: 6.0,
        // Made by hand: no open-loop verdicts (these runs are closed loop).
        open_loop: [dttm_core::table::OpenLoopVerdict::Unknown; 6],
        shaped_to_center: [None, None],
    }),
    ..dttm_core::devices::PAPER_2009
};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let device = args.get(1).map(String::as_str).unwrap_or("beam");
    let period: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let n: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(300);
    let seed: u64 = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(1);
    let paper = Design::paper_2009();
    let table = Curve::from_model(&paper, ModelKind::Prbm, 40.0);
    let curve = match device {
        "table" => table,
        "beam" => Curve::from_model(&paper, ModelKind::Beam, 32.0),
        "measured" => {
            let mut d = paper.clone();
            d.upper.a_um = 10.46;
            d.lower.a_um = 10.46;
            Curve::from_model(&d, ModelKind::Prbm, 40.0)
        }
        "warp-out" | "warp-in" => {
            let e = table.equilibria();
            let p = if device == "warp-out" { 1.15 } else { 0.85 };
            table.warped(e, [0.9 * e[0], p * e[1], e[2], p * e[3], 0.9 * e[4]])
        }
        other => panic!("unknown device {other}"),
    };
    let mut plant = Plant::new(curve, 20.0, 16.0);
    eprintln!("plant equilibria {:?}", plant.equilibria);
    let limits = ActuatorLimits {
        max_up_un: 57.0,
        max_down_un: 57.0,
        resolution_un: 0.11,
    };
    let table: &'static dttm_core::table::DeviceTable = if std::env::var("DYN").is_ok() {
        &PAPER_DYN
    } else {
        &PAPER_2009
    };
    let mut cfg = ControllerConfig::default_for(table, limits, Mode::ClosedLoop);
    cfg.period_us = period as u32;
    if let Some(g) = std::env::var("GAIN")
        .ok()
        .and_then(|s| s.parse::<f32>().ok())
    {
        cfg.brake_gain_un_us_per_um = g / period as f32;
    }
    if let Some(r) = std::env::var("RAMP")
        .ok()
        .and_then(|s| s.parse::<u32>().ok())
    {
        cfg.ramp_us = r;
    }
    let mut ctrl = match Controller::new(table, cfg, State::Center) {
        Ok(c) => c,
        Err(e) => {
            println!("{device} period {period}: refused: {e}");
            return;
        }
    };
    if let Ok(seq) = std::env::var("TRACE") {
        let mut now = 0u64;
        for name in seq.split(',') {
            let target = match name {
                "up" => State::Up,
                "down" => State::Down,
                _ => State::Center,
            };
            ctrl.command(target, now).unwrap();
            loop {
                let out = ctrl.step(
                    now,
                    dttm_core::controller::Inputs {
                        position: Some(dttm_core::controller::Reading {
                            x_um: plant.x_um as f32,
                            at_us: now,
                        }),
                    },
                );
                println!(
                    "{now:6} x {:8.3} v {:7.3} f {:7.2} {:?}",
                    plant.x_um,
                    plant.v_um_per_us,
                    out.force_un,
                    ctrl.state()
                );
                while let Some(e) = ctrl.pop_event() {
                    println!("       {e:?}");
                }
                if out.done.is_some() {
                    println!("done {:?}", out.done);
                    break;
                }
                plant.advance(f64::from(out.force_un), period as f64);
                now += period;
                if now > 20000 {
                    break;
                }
            }
        }
        return;
    }
    let watch = std::env::var("WATCH")
        .ok()
        .and_then(|s| s.parse::<usize>().ok());
    let t = random_switches_traced(&mut ctrl, &mut plant, &mut 0, n, seed, period, watch);
    println!(
        "{device} period {period} us: {}/{} verified ({:.2} %), {} faults, {} false claims, {} missed, {} timeouts",
        t.verified, t.switches, t.success_pct(), t.fault_count(), t.false_claims, t.missed, t.timeouts
    );
    for f in &t.first_failures {
        println!(
            "  switch {} {:?} -> {}: {}",
            f.switch, f.from, f.to, f.outcome
        );
    }
}
