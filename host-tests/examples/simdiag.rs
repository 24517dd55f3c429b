//! The simulator's random closed-loop runs at a given period (a development aid):
//! `simdiag PERIOD N [WATCH]`; `DYN=1` gives the firmware a paper table with dynamics.
use dttm_core::controller::Mode;
use dttm_core::table::State;
use dttm_firmware_sim::sim::{random_targets, SimConfig, Simulation};
use dttm_firmware_sim::variation::{default_tolerances, Variation};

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
    let period: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(2);
    let n: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1000);
    let t = default_tolerances();
    let kinds: Vec<(&str, Vec<Variation>)> = vec![
        ("nominal", vec![Variation::Nominal]),
        ("soft", vec![Variation::SoftCorner(t.clone())]),
        ("stiff", vec![Variation::StiffCorner(t.clone())]),
        (
            "random",
            (0..20)
                .map(|d| Variation::Random {
                    tolerances: t.clone(),
                    seed: 1,
                    index: d,
                })
                .collect(),
        ),
    ];
    for (name, vars) in kinds {
        let (mut ok, mut total, mut wrong) = (0, 0, 0);
        let mut shown = 0;
        for (d, v) in vars.iter().enumerate() {
            let mut cfg = SimConfig::paper(Mode::ClosedLoop);
            if std::env::var("DYN").is_ok() {
                cfg.firmware = &PAPER_DYN;
            }
            cfg.period_us = Some(period);
            cfg.variation = v.clone();
            cfg.seed = 1 + d as u64;
            cfg.record_trace = true;
            let mut sim = Simulation::new(cfg).unwrap();
            let share = n / vars.len();
            for (i, &target) in random_targets(share, 1001 + d as u64, State::Center)
                .iter()
                .enumerate()
            {
                if i > 0 {
                    sim.idle(20);
                }
                let n0 = sim.trace().len();
                let o = sim.switch_to(target);
                if std::env::var("WATCH").ok() == Some(format!("{name}:{d}:{i}")) {
                    for p in &sim.trace()[n0..] {
                        println!(
                            "{:8.1} x {:8.3} f {:7.2} cmd {:7.2} {}",
                            p.t_us, p.x_um, p.force_un, p.command_un, p.state
                        );
                    }
                }
                if sim.trace().len() > 100_000 { /* keep memory bounded */ }
                total += 1;
                if o.verdict.is_success() {
                    ok += 1;
                } else {
                    if o.verdict.is_false_claim() {
                        wrong += 1;
                    }
                    if shown < 4 {
                        shown += 1;
                        println!(
                            "  {name} device {d} switch {i}: {} -> {}: {:?} {:?} actual {} at {:.2}; learned {:?}",
                            o.from, o.to, o.verdict, o.reported, o.actual, o.actual_x_um,
                            sim.controller().learned().release_um
                        );
                    }
                }
            }
        }
        println!(
            "period {period} {name}: {ok}/{total} ({:.2} %), {wrong} false claims",
            100.0 * ok as f64 / total as f64
        );
    }
}
