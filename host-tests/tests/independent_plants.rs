//! The closed-loop controller on a plant it was not built for (`host-tests/src/independent.rs`:
//! adaptive Dormand-Prince, a clamped spline of the model's curve, a 0.64 us actuator lag with
//! 0.11 uN steps, a sensor with a +0.1 um offset, 0.03 um rms noise and a 0.025 um LSB, a
//! hysteretic curve for a design whose parts snap, the truth from the plant's own zeros),
//! across devices unlike the tables (docs/model.md, issue 9).
//!
//! First the plant itself is checked against independent computation (the spline against
//! the solver point by point, the integrator against the closed form of a damped
//! oscillator and against energy balance, the lag, a stop, the snaps against the model's
//! two paths). Then every device gets a short run at the controller's default period: 0
//! false claims, no command beyond the actuator's limits, every switch ended within the
//! bound the configuration implies; success rates asserted only where issue 9 demands them
//! (the tables' own device 100 %, the beam model and the measured design >= 99.9 %), the
//! rest printed.
//!
//! The long survey (a few thousand switches per device, at the default period and at 1
//! us) is opt-in, in release:
//!
//! ```sh
//! cargo test --release -p dttm-host-tests --test independent_plants -- --ignored --nocapture
//! ```
//!
//! (`SURVEY_SWITCHES=N` sets the switches per device and period, default 2000.)
use dttm_core::controller::{ActuatorLimits, Controller, ControllerConfig, Mode};
use dttm_core::devices::PAPER_2009;
use dttm_core::table::{DeviceTable, State};
use dttm_firmware_sim::sim::firmware_table_for;
use dttm_host_tests::independent::{DeviceCurve, Plant, PlantParams, Rig, Sensor, Spline, Tally};
use dttm_tables::design::{Damping, Design, DynamicsSpec, ModelKind};
use dttm_tables::force_model::{CurvePoint, ForceModel, Model, ModelPoint};
use std::collections::HashMap;
use std::path::Path;
use std::sync::{Mutex, OnceLock};

// ---------------------------------------------------------------- devices

fn limits() -> ActuatorLimits {
    ActuatorLimits {
        max_up_un: 57.0,
        max_down_un: 57.0,
        resolution_un: 0.11,
    }
}

fn design_file(name: &str) -> Design {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../designs")
        .join(name);
    Design::from_file(&p).unwrap_or_else(|e| panic!("{e}"))
}

/// The paper's design at a process corner: `sign` +1 soft (more over-etch, lower E, a
/// thinner film), -1 stiff.
fn corner(sign: f64) -> Design {
    let mut d = Design::paper_2009();
    d.name = if sign > 0.0 {
        "soft-corner"
    } else {
        "stiff-corner"
    }
    .into();
    d.over_etch_um += sign * 0.03;
    d.youngs_modulus_gpa -= sign * 6.0;
    for part in [&mut d.upper, &mut d.lower] {
        part.hc_um -= sign * 0.15;
        part.hs_um -= sign * 0.15;
        part.hf_um -= sign * 0.15;
    }
    d
}

/// The paper's design with its lower part's theta1o at 4.5 degrees (3.87 in the upper):
/// up at +22.59 um, down at -20.92, points of no return +10.13 / -9.54 (PRBM).
///
/// Without `[dynamics]`: with the paper's the table generator refuses it (see
/// `the_asymmetric_design_with_the_papers_dynamics_gets_tables`), so its controller
/// defaults to 1 us; the plant has the paper's 20 ng and 0.45 uN us/um all the same.
fn asymmetric() -> Design {
    let mut d = asymmetric_with_dynamics();
    d.dynamics = None;
    d
}

fn asymmetric_with_dynamics() -> Design {
    let mut d = Design::paper_2009();
    d.name = "asymmetric-lower-theta1o-4.5".into();
    d.lower.theta1o_deg = 4.5;
    d.lower_is_mirror = false;
    d
}

/// The stiff-frame design (parts snap) as shipped: without `[dynamics]` (with the paper's
/// 20 ng and 0.45 uN us/um the table generator refuses it, see
/// `stiff_frame_with_the_papers_dynamics_gets_tables`), so its controller defaults to 1 us.
fn stiff_frame() -> Design {
    design_file("stiff-frame.toml")
}

/// The stiff frame with the paper's dynamics.
fn stiff_frame_with_dynamics() -> Design {
    let mut d = stiff_frame();
    d.dynamics = Some(DynamicsSpec {
        mass_ng: 20.0,
        damping: Damping::Coefficient(0.45),
    });
    d
}

/// The paper's design with a moving mass of 200 ng.
fn heavy() -> Design {
    let mut d = Design::paper_2009();
    d.name = "paper-2009-200ng".into();
    d.dynamics = Some(DynamicsSpec {
        mass_ng: 200.0,
        damping: Damping::Coefficient(0.45),
    });
    d
}

/// A device curve, made once per process (the beam model's take a second in debug).
fn curve(key: &str, design: &Design, kind: ModelKind) -> DeviceCurve {
    static MADE: OnceLock<Mutex<HashMap<String, DeviceCurve>>> = OnceLock::new();
    let made = MADE.get_or_init(|| Mutex::new(HashMap::new()));
    if let Some(c) = made.lock().unwrap().get(key) {
        return c.clone();
    }
    let c = DeviceCurve::from_model(design, kind, 44.0, 0.02).unwrap_or_else(|e| panic!("{e}"));
    made.lock().unwrap().insert(key.into(), c.clone());
    c
}

/// What issue 9 demands of a device at the default period.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Demand {
    /// The tables' own device: every switch.
    All,
    /// A device unlike the tables that the issue names: at least 99.9 %.
    Issue,
    /// Measured and reported only.
    Measure,
}

struct Case {
    name: &'static str,
    table: &'static DeviceTable,
    curve: DeviceCurve,
    params: PlantParams,
    demand: Demand,
}

fn paper_params(mass_ng: f64, damping: f64) -> PlantParams {
    PlantParams {
        mass_ng,
        damping_un_us_per_um: damping,
        ..PlantParams::paper()
    }
}

/// Damping for a quality factor `q` at the curve's center.
fn damping_for_q(c: &DeviceCurve, mass_ng: f64, q: f64) -> f64 {
    let k = c.branches[0].spline.eval(c.stable_um[1]).1;
    (k * mass_ng).sqrt() / q
}

fn case(name: &str) -> Case {
    let paper = Design::paper_2009();
    let prbm = || curve("paper prbm", &paper, ModelKind::Prbm);
    let p = PlantParams::paper();
    let (table, curve, params, demand): (&'static DeviceTable, _, _, _) = match name {
        "paper tables on paper PRBM" => (&PAPER_2009, prbm(), p, Demand::All),
        "paper tables on beam model" => (
            &PAPER_2009,
            curve("paper beam", &paper, ModelKind::Beam),
            p,
            Demand::Issue,
        ),
        "paper tables on beam soft corner" => (
            &PAPER_2009,
            curve("soft beam", &corner(1.0), ModelKind::Beam),
            paper_params(20.0 * 4.35 / 4.5, 0.45),
            Demand::Measure,
        ),
        "paper tables on beam stiff corner" => (
            &PAPER_2009,
            curve("stiff beam", &corner(-1.0), ModelKind::Beam),
            paper_params(20.0 * 4.65 / 4.5, 0.45),
            Demand::Measure,
        ),
        "paper tables on measured design" => (
            &PAPER_2009,
            curve(
                "measured",
                &design_file("paper-2009-measured.toml"),
                ModelKind::Prbm,
            ),
            p,
            Demand::Issue,
        ),
        "paper tables on PRBM Q 8" => {
            let c = prbm();
            let d = damping_for_q(&c, 20.0, 8.0);
            (&PAPER_2009, c, paper_params(20.0, d), Demand::Measure)
        }
        "paper tables on PRBM Q 30" => {
            let c = prbm();
            let d = damping_for_q(&c, 20.0, 30.0);
            (&PAPER_2009, c, paper_params(20.0, d), Demand::Measure)
        }
        "paper tables on PRBM 15 ng" => (
            &PAPER_2009,
            prbm(),
            paper_params(15.0, 0.45),
            Demand::Measure,
        ),
        "paper tables on PRBM 30 ng" => (
            &PAPER_2009,
            prbm(),
            paper_params(30.0, 0.45),
            Demand::Measure,
        ),
        "200 ng tables on 200 ng PRBM" => (
            firmware_table_for(&heavy()).unwrap(),
            prbm(),
            paper_params(200.0, 0.45),
            Demand::All,
        ),
        "stiff-frame tables on stiff-frame PRBM (hysteretic)" => (
            firmware_table_for(&stiff_frame()).unwrap(),
            curve("stiff-frame", &stiff_frame(), ModelKind::Prbm),
            p,
            Demand::All,
        ),
        "asymmetric tables on asymmetric PRBM" => (
            firmware_table_for(&asymmetric()).unwrap(),
            curve("asymmetric", &asymmetric(), ModelKind::Prbm),
            p,
            Demand::All,
        ),
        "paper tables on asymmetric PRBM" => (
            &PAPER_2009,
            curve("asymmetric", &asymmetric(), ModelKind::Prbm),
            p,
            Demand::Measure,
        ),
        other => panic!("no case {other}"),
    };
    let name: &'static str = Box::leak(name.to_string().into_boxed_str());
    Case {
        name,
        table,
        curve,
        params,
        demand,
    }
}

const CASES: [&str; 13] = [
    "paper tables on paper PRBM",
    "paper tables on beam model",
    "paper tables on beam soft corner",
    "paper tables on beam stiff corner",
    "paper tables on measured design",
    "paper tables on PRBM Q 8",
    "paper tables on PRBM Q 30",
    "paper tables on PRBM 15 ng",
    "paper tables on PRBM 30 ng",
    "200 ng tables on 200 ng PRBM",
    "stiff-frame tables on stiff-frame PRBM (hysteretic)",
    "asymmetric tables on asymmetric PRBM",
    "paper tables on asymmetric PRBM",
];

/// The longest a switch may take by the configuration: every try of the command (three
/// times `max_tries`) a drive to its timeout and a settle to its limit (twice
/// `settle_us`: a shuttle still ringing in its target's basin is given a second), and a
/// first settle to locate the shuttle.
fn switch_bound_us(cfg: &ControllerConfig) -> u64 {
    let tries = 3 * u64::from(cfg.max_tries) + 1;
    let settle = 2 * u64::from(cfg.settle_us);
    tries * (u64::from(cfg.timeout_us + cfg.ramp_us) + settle) + settle
}

/// `n` random switches of `case` at `period_us` (`None`: the default period), from seed.
fn run(case: &Case, period_us: Option<u32>, n: usize, seed: u64) -> (Tally, ControllerConfig) {
    run_with(case, period_us, n, seed, None)
}

/// [`run`] with travel stops at `+/-stops_um` (restitution 0.5) when given.
fn run_with(
    case: &Case,
    period_us: Option<u32>,
    n: usize,
    seed: u64,
    stops_um: Option<f64>,
) -> (Tally, ControllerConfig) {
    let mut cfg = ControllerConfig::default_for(case.table, limits(), Mode::ClosedLoop);
    if let Some(p) = period_us {
        cfg.period_us = p;
    }
    let ctrl = Controller::new(case.table, cfg, State::Center)
        .unwrap_or_else(|e| panic!("{}: {e}", case.name));
    let mut params = case.params;
    if let Ok(lag) = std::env::var("LAG_US") {
        params.lag_us = lag.parse().expect("LAG_US: a number");
    }
    if let Some(st) = stops_um {
        params.stops_um = Some((-st, st, 0.5));
    }
    if let Ok(stop) = std::env::var("STOPS_UM") {
        let s: f64 = stop.parse().expect("STOPS_UM: a number");
        params.stops_um = Some((-s, s, 0.5));
    }
    let plant = Plant::new(case.curve.clone(), params);
    let sensor = match std::env::var("SENSOR").as_deref() {
        Ok("perfect") => Sensor::perfect(),
        Ok("noise") => Sensor::new(0.0, 0.03, 0.0, seed),
        Ok("offset") => Sensor::new(0.1, 0.0, 0.0, seed),
        Ok("lsb") => Sensor::new(0.0, 0.0, 0.025, seed),
        _ => Sensor::rough(seed),
    };
    let mut rig = Rig::new(ctrl, plant, sensor, seed);
    rig.max_switch_us = 2 * switch_bound_us(&cfg);
    if let Ok(w) = std::env::var("WATCH") {
        rig.watch = w.split(',').filter_map(|s| s.parse().ok()).collect();
    }
    (rig.random_switches(n), cfg)
}

/// What must hold on every device and period.
fn assert_sound(case: &Case, period: u32, t: &Tally, cfg: &ControllerConfig) {
    let what = format!("{} at {period} us: {t}", case.name);
    assert_eq!(t.drive.false_claims, 0, "false claims: {what}");
    assert_eq!(t.limit_violations, 0, "commands beyond the limits: {what}");
    assert_eq!(t.drive.plant_failures, 0, "the plant failed: {what}");
    assert_eq!(t.drive.timeouts, 0, "switches that did not end: {what}");
    let bound = switch_bound_us(cfg);
    assert!(
        t.drive.longest_us <= bound,
        "a switch took {} us, beyond the configuration's bound {bound} us: {what}",
        t.drive.longest_us
    );
}

fn assert_demand(case: &Case, period: u32, t: &Tally) {
    let what = format!("{} at {period} us: {t}", case.name);
    match case.demand {
        Demand::All => assert_eq!(t.drive.verified, t.drive.switches, "{what}"),
        Demand::Issue => assert!(t.success_pct() >= 99.9, "{what}"),
        Demand::Measure => {}
    }
}

// ---------------------------------------------------------------- the plant itself

#[test]
fn the_spline_agrees_with_the_solver_between_its_nodes() {
    let paper = Design::paper_2009();
    for kind in [ModelKind::Prbm, ModelKind::Beam] {
        let c = curve(&format!("paper {}", kind.as_str()), &paper, kind);
        let s = &c.branches[0].spline;
        // Midpoints of the spline's cells, where its error is largest.
        let xs: Vec<f64> = (0..880).map(|i| -43.99 + 0.1 * i as f64 + 0.01).collect();
        let pts = Model::of_kind(&paper, kind).solve(&xs).unwrap();
        let (mut worst_f, mut at_f, mut worst_e, mut worst_k) = (0.0f64, 0.0, 0.0f64, 0.0f64);
        for (x, p) in xs.iter().zip(&pts) {
            let (f, k, e) = s.eval(*x);
            if (f - p.force_un()).abs() > worst_f {
                worst_f = (f - p.force_un()).abs();
                at_f = *x;
            }
            worst_e = worst_e.max((e - p.energy_pj()).abs());
            worst_k = worst_k.max((k - p.stiffness_un_per_um()).abs());
        }
        eprintln!(
            "{kind:?}: spline - solver: force {worst_f:.2e} uN (at {at_f:.2} um), energy {worst_e:.2e} pJ, stiffness {worst_k:.2e} uN/um"
        );
        assert!(
            worst_f < 2e-3,
            "{kind:?}: force off by {worst_f} uN at {at_f} um"
        );
        assert!(worst_e < 1e-2, "{kind:?}: energy off by {worst_e} pJ");
        assert!(worst_k < 0.1, "{kind:?}: stiffness off by {worst_k} uN/um");
    }
}

#[test]
fn the_spline_is_exact_on_a_cubic_and_its_energy_is_its_integral() {
    // A clamped spline reproduces a cubic exactly; its energy is the cubic's integral.
    let f = |x: f64| 0.3 * x * x * x - 2.0 * x * x + x - 4.0;
    let df = |x: f64| 0.9 * x * x - 4.0 * x + 1.0;
    let e = |x: f64| 0.075 * x.powi(4) - 2.0 / 3.0 * x.powi(3) + 0.5 * x * x - 4.0 * x;
    let xs: Vec<f64> = (0..=40).map(|i| -2.0 + 0.1 * i as f64).collect();
    let s = Spline::clamped(
        -2.0,
        0.1,
        xs.iter().map(|&x| f(x)).collect(),
        (df(-2.0), df(2.0)),
        e(-2.0),
    );
    for i in 0..=397 {
        let x = -2.0 + 0.01 * i as f64 + 0.003;
        let (fs, ks, es) = s.eval(x);
        assert!((fs - f(x)).abs() < 1e-9, "force at {x}: {fs} vs {}", f(x));
        assert!((ks - df(x)).abs() < 1e-8, "slope at {x}: {ks} vs {}", df(x));
        assert!((es - e(x)).abs() < 1e-9, "energy at {x}: {es} vs {}", e(x));
    }
}

/// A linear spring within +/-20 um (the closed form's), and beyond a cubic that gives the
/// curve the two outer wells a device curve must have (never reached by the test).
fn linear_curve(k: f64) -> DeviceCurve {
    DeviceCurve::from_fn("linear", (-40.0, 40.0), 0.05, |x| {
        if x.abs() <= 20.0 {
            (k * x, k, 0.5 * k * x * x)
        } else {
            let s = x.signum();
            let u = x.abs() - 20.0;
            let f = k * 20.0 - 8.0 * k * u + 0.1 * k * u * u * u;
            (
                s * f,
                -8.0 * k + 0.3 * k * u * u,
                0.5 * k * 400.0 + k * 20.0 * u - 4.0 * k * u * u + 0.025 * k * u.powi(4),
            )
        }
    })
    .unwrap()
}

#[test]
fn the_integrator_matches_a_damped_oscillator_in_closed_form() {
    let (k, m, c) = (2.0, 20.0, 0.45);
    let mut plant = Plant::new(
        linear_curve(k),
        PlantParams {
            mass_ng: m,
            damping_un_us_per_um: c,
            lag_us: 0.0,
            gain: 1.0,
            resolution_un: 0.0,
            stops_um: None,
        },
    );
    plant.x_um = 5.0;
    let w0 = (k / m).sqrt();
    let z = c / (2.0 * (k * m).sqrt());
    let wd = w0 * (1.0 - z * z).sqrt();
    let exact =
        |t: f64| 5.0 * (-z * w0 * t).exp() * ((wd * t).cos() + z * w0 / wd * (wd * t).sin());
    let mut worst = 0.0f64;
    for i in 1..=600 {
        // Periods of 1 and 2 us alternating: the integration restarts at each.
        plant.advance(if i % 2 == 0 { 2.0 } else { 1.0 }).unwrap();
        worst = worst.max((plant.x_um - exact(plant.t_us)).abs());
    }
    eprintln!(
        "900 us: worst |x - exact| {worst:.2e} um, {:?}",
        plant.counts
    );
    assert!(worst < 1e-6, "{worst} um off the closed form");
}

#[test]
fn without_damping_the_energy_is_kept_and_with_it_lost_as_damping_work() {
    let c = curve("paper prbm", &Design::paper_2009(), ModelKind::Prbm);
    let mut p = Plant::new(
        c,
        PlantParams {
            damping_un_us_per_um: 0.0,
            ..PlantParams::paper()
        },
    );
    // A large orbit in the up well and through the soft outer region.
    p.place_at(State::Up);
    p.x_um = 15.0;
    let e0 = p.mechanical_energy_pj();
    let mut drift = 0.0f64;
    for _ in 0..1000 {
        p.advance(1.0).unwrap();
        drift = drift.max((p.mechanical_energy_pj() - e0).abs());
    }
    assert!(drift < 1e-6 * e0.abs().max(1.0), "drift {drift} pJ of {e0}");
    // With damping: the energy lost equals the integral of c v^2 (trapezoid at 0.01 us).
    let mut p = Plant::new(p.curve.clone(), PlantParams::paper());
    p.place_at(State::Up);
    p.x_um = 15.0;
    let e0 = p.mechanical_energy_pj();
    let mut work = 0.0;
    let mut v_prev = 0.0;
    for _ in 0..20_000 {
        p.advance(0.01).unwrap();
        work += 0.45 * 0.005 * (v_prev * v_prev + p.v_um_per_us * p.v_um_per_us);
        v_prev = p.v_um_per_us;
    }
    let lost = e0 - p.mechanical_energy_pj();
    assert!(
        (lost - work).abs() < 1e-4 * lost,
        "lost {lost} pJ, damping work {work} pJ"
    );
}

#[test]
fn the_actuator_lags_and_quantises_and_a_stop_bounces() {
    let c = curve("paper prbm", &Design::paper_2009(), ModelKind::Prbm);
    let mut p = Plant::new(c.clone(), PlantParams::paper());
    p.command(10.04);
    assert!(
        (p.target_un - 10.01).abs() < 1e-9,
        "quantised to 0.11 uN steps: {}",
        p.target_un
    );
    p.advance(2.0).unwrap();
    let want = 10.01 * (1.0 - (-2.0 / p.params.lag_us).exp());
    assert!(
        (p.actuator_un - want).abs() < 1e-7,
        "{} vs {want}",
        p.actuator_un
    );
    // A shuttle flung upwards at a stop at 25 um, restitution 0.5.
    let mut p = Plant::new(
        c,
        PlantParams {
            stops_um: Some((-25.0, 25.0, 0.5)),
            lag_us: 0.0,
            damping_un_us_per_um: 0.0,
            ..PlantParams::paper()
        },
    );
    p.place_at(State::Up);
    p.x_um = 24.0;
    p.v_um_per_us = 2.0;
    let e_before = p.mechanical_energy_pj();
    let mut max_x = 0.0f64;
    for _ in 0..100 {
        p.advance(0.1).unwrap();
        max_x = max_x.max(p.x_um);
        if p.counts.impacts == 1 {
            break;
        }
    }
    assert_eq!(p.counts.impacts, 1);
    assert!(max_x <= 25.0, "beyond the stop: {max_x}");
    // Kinetic energy at the stop quartered (restitution 0.5), the device's kept.
    let (_, _, e_at) = p.device_at(25.0);
    let ke_before = e_before - e_at;
    // Energy is kept after the bounce too: its kinetic energy at the stop.
    let ke_after = p.mechanical_energy_pj() - e_at;
    assert!(
        (ke_after - 0.25 * ke_before).abs() < 1e-3 * ke_before,
        "{ke_after} vs a quarter of {ke_before}"
    );
}

#[test]
fn the_hysteretic_plant_follows_the_loading_path_out_and_the_return_path_in() {
    let d = stiff_frame();
    let c = curve("stiff-frame", &d, ModelKind::Prbm);
    assert_eq!(c.branches.len(), 3, "the stiff frame has snapped branches");
    let model = Model::new(&d);
    let xs: Vec<f64> = (0..=2500).map(|i| i as f64 * 0.01).collect(); // 0 .. 25 um
    let loading = model.loading_path(&xs).unwrap();
    let (down, up) = (c.stable_um[0], c.stable_um[2]);
    let ret = model.return_path(&xs, (down, up)).unwrap();
    // Drive the plant quasi-statically: place it at each x in turn, walking out then in,
    // letting the branch logic decide (the plant's own event handling through advance).
    let mut p = Plant::new(
        c.clone(),
        PlantParams {
            lag_us: 0.0,
            ..PlantParams::paper()
        },
    );
    let folds: Vec<f64> = loading
        .snaps
        .iter()
        .chain(&ret.snaps)
        .map(|s| s.x_um)
        .collect();
    let walk = |p: &mut Plant, order: Vec<usize>, want: &[ModelPoint], name: &str| {
        let mut worst = (0.0f64, 0.0);
        for i in order {
            // Carried there in a tiny step at constant speed (a huge mass, no damping):
            // the plant's own event handling meets any fold on the way.
            let x = xs[i];
            p.v_um_per_us = (x - p.x_um) / 1e-3;
            p.command(0.0);
            let saved = p.params;
            p.params.mass_ng = 1e12;
            p.params.damping_un_us_per_um = 0.0;
            p.advance(1e-3).unwrap();
            p.params = saved;
            p.v_um_per_us = 0.0;
            let f = p.device_at(p.x_um).0;
            if folds.iter().any(|&xf: &f64| (x - xf).abs() < 0.05) {
                continue; // the spline's one cell at a fold (see `spline_of`)
            }
            let err = (f - want[i].force_un()).abs();
            if err > worst.0 {
                worst = (err, x);
            }
        }
        assert!(
            worst.0 < 0.02,
            "{name}: force off the model's path by {} uN at {} um",
            worst.0,
            worst.1
        );
    };
    walk(
        &mut p,
        (0..xs.len()).collect(),
        &loading.points,
        "out along the loading path",
    );
    assert_eq!(p.counts.snaps, 1, "one snap on the way out");
    walk(
        &mut p,
        (0..xs.len()).rev().collect(),
        &ret.points,
        "in along the return path",
    );
    assert_eq!(p.counts.snaps, 2, "one snap on the way back");
    // The snap's energy: the model's energy released at the loading fold.
    let s = &loading.snaps[0];
    let (_, _, e_before) = c.branches[0].spline.eval(s.x_um);
    let (_, _, e_after) = c.branches[2].spline.eval(s.x_um);
    assert!(
        ((e_before - e_after) - s.energy_released_pj()).abs() < 0.05,
        "snap at {} um releases {} pJ in the plant, {} pJ in the model",
        s.x_um,
        e_before - e_after,
        s.energy_released_pj()
    );
}

#[test]
fn the_truth_is_the_basin_of_the_plants_own_zeros() {
    let c = curve("paper beam", &Design::paper_2009(), ModelKind::Beam);
    let (lo, hi) = c.unstable_out_um();
    // The beam device's points of no return, not the table's 9.54.
    assert!(
        (hi - 7.61).abs() < 0.05 && (lo + 7.61).abs() < 0.05,
        "{lo} {hi}"
    );
    for (x, want) in [
        (hi - 0.05, State::Center),
        (hi + 0.05, State::Up),
        (lo + 0.05, State::Center),
        (lo - 0.05, State::Down),
    ] {
        let mut p = Plant::new(c.clone(), PlantParams::paper());
        p.x_um = x;
        assert_eq!(p.fate(), Some(want), "released at rest at {x} um");
    }
}

// ---------------------------------------------------------------- the controller

/// Every device, a short run at its default period and at 1 us: what must hold whatever
/// the success rate (no false claim, no command beyond the actuator, every switch ended
/// within the configuration's bound). The rates are printed; issue 9's demands on them
/// are `issue_9_success_rates_at_the_default_period` (opt-in: they fail).
#[test]
fn every_device_switches_soundly() {
    let n = 15;
    let mut failures = Vec::new();
    for name in CASES {
        let c = case(name);
        for period in [None, Some(1)] {
            let (t, cfg) = run(&c, period, n, 1);
            eprintln!("{name} at {} us: {t}", cfg.period_us);
            let r = std::panic::catch_unwind(|| assert_sound(&c, cfg.period_us, &t, &cfg));
            if let Err(e) = r {
                failures.push(e.downcast_ref::<String>().cloned().unwrap_or_default());
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// Issue 9's demands at the default period: the tables' own devices every switch, the
/// beam model and the measured design at least 99.9 %; free travel and with the
/// simulator's travel stops (+/-30 um, restitution 0.5). The 200 ng device has its own
/// test (`the_heavy_device_switches_at_its_default_period`).
///
/// Opt-in for its length (2000 switches per row and travel mode: 41 s in release, far
/// longer in the debug build `cargo test` makes); it passes with the current controller
/// (`cargo test --release -p dttm-host-tests --test independent_plants -- --ignored
/// issue_9`). Earlier controllers failed it on the beam model with stops (99.35 %).
#[test]
#[ignore = "long: 2000 switches a row; run in release with --ignored (see the doc)"]
fn issue_9_success_rates_at_the_default_period() {
    let mut failures = Vec::new();
    for name in CASES {
        let c = case(name);
        if c.demand == Demand::Measure || name.starts_with("200 ng") {
            continue;
        }
        for stops in [None, Some(30.0)] {
            let (t, cfg) = run_with(&c, None, 2000, 7, stops);
            eprintln!("{name} at {} us, stops {stops:?}: {t}", cfg.period_us);
            if let Err(e) = std::panic::catch_unwind(|| assert_demand(&c, cfg.period_us, &t)) {
                let msg = e.downcast_ref::<String>().cloned().unwrap_or_default();
                failures.push(format!("stops {stops:?}: {msg}"));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// A device less damped than its tables (Q 30 at center, damping 0.245 against the
/// tables' 0.45 uN us/um) at the default 2 us. The center well's restoring force turns
/// the shuttle within a period; a brake held through that turn, and the actuator's lag
/// after it, pushed it back over the barrier it came from or on over the far one (86.55 %
/// of 2000 switches before the brake gave way to the turn the table's force foretells).
#[test]
fn a_less_damped_device_switches_at_the_default_period() {
    let c = case("paper tables on PRBM Q 30");
    let (t, cfg) = run(&c, None, 200, 7);
    assert_eq!(cfg.period_us, 2);
    assert_sound(&c, cfg.period_us, &t, &cfg);
    assert_eq!(t.drive.verified, t.drive.switches, "{t}");
}

#[test]
fn the_heavy_device_gets_a_three_times_longer_period_and_the_controller_takes_it() {
    let heavy = firmware_table_for(&heavy()).unwrap();
    let d20 = PAPER_2009
        .dynamics
        .expect("the paper's tables carry dynamics");
    let d200 = heavy.dynamics.expect("the 200 ng tables carry dynamics");
    assert_eq!(d200.mass_ng, 200.0, "the tables are the 200 ng design's");
    let ratio = d200.max_period_us / d20.max_period_us;
    eprintln!(
        "longest period: {} us at 200 ng, {} us at 20 ng (x{ratio:.2})",
        d200.max_period_us, d20.max_period_us
    );
    assert!(
        (2.7..3.6).contains(&ratio),
        "longest period {} us against {} us at 20 ng: x{ratio}",
        d200.max_period_us,
        d20.max_period_us
    );
    let cfg = ControllerConfig::default_for(heavy, limits(), Mode::ClosedLoop);
    assert_eq!(cfg.period_us, d200.max_period_us as u32);
    let cfg20 = ControllerConfig::default_for(&PAPER_2009, limits(), Mode::ClosedLoop);
    assert!(cfg.period_us >= 3 * cfg20.period_us, "{} us", cfg.period_us);
    assert!(Controller::new(heavy, cfg, State::Center).is_ok());
    // One whole us longer is refused, naming the period the dynamics allow.
    let mut long = cfg;
    long.period_us = d200.max_period_us.ceil() as u32 + 1;
    let e = Controller::new(heavy, long, State::Center).unwrap_err();
    assert!(e.to_string().contains("too long"), "{e}");
}

/// The 200 ng device (Q 52 at center with the paper's 0.45 uN us/um) at its own
/// default period (7 us, from its tables' dynamics): settle, hold and braking follow the
/// table's time scales (`ControllerConfig::default_for`). Earlier controllers, with
/// fixed 1 us-scale defaults, verified 3-5 % here: the shuttle was flung beyond the
/// plausible readings (`SensorOutOfRange`) or had not rung down when verified.
#[test]
fn the_heavy_device_switches_at_its_default_period() {
    let c = case("200 ng tables on 200 ng PRBM");
    let (t, cfg) = run(&c, None, 50, 2);
    eprintln!("200 ng at {} us: {t}", cfg.period_us);
    assert_sound(&c, cfg.period_us, &t, &cfg);
    assert_demand(&c, cfg.period_us, &t);
}

/// The stiff frame with the paper's `[dynamics]` gets tables. Its center-well crossing
/// (`dttm_tables::dynamics`) once ran on the loading path, released 5 % inside the
/// loading path's point of no return (+9.621 um): the shuttle ran over the far barrier
/// and out of the model's range before it turned, and the generator refused the whole
/// design. A shuttle in from up is on the return path and is released inside that
/// path's point of no return now, and a crossing that leaves the range past the center
/// ends there instead of failing.
#[test]
fn stiff_frame_with_the_papers_dynamics_gets_tables() {
    let t = firmware_table_for(&stiff_frame_with_dynamics());
    assert!(t.is_ok(), "{t:?}");
    let d = t.unwrap().dynamics.expect("the tables carry the dynamics");
    assert!(
        d.max_period_us > 1.0 && d.max_period_us.is_finite(),
        "{d:?}"
    );
}

/// Likewise the asymmetric design (lower theta1o 4.5 degrees): released 5 % inside its
/// upper point of no return, the shuttle crosses center and leaves the model's range
/// below (its up barrier is higher than its down barrier); the crossing ends where it
/// leaves, and the tables are made.
#[test]
fn the_asymmetric_design_with_the_papers_dynamics_gets_tables() {
    let t = firmware_table_for(&asymmetric_with_dynamics());
    assert!(t.is_ok(), "{t:?}");
}

// ---------------------------------------------------------------- the survey

#[test]
#[ignore = "long: a few thousand switches per device; run in release (see the module docs)"]
fn survey() {
    let n: usize = std::env::var("SURVEY_SWITCHES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(2000);
    let only = std::env::var("SURVEY_ONLY").ok();
    let seed: u64 = std::env::var("SURVEY_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(7);
    let periods: Vec<Option<u32>> = match std::env::var("SURVEY_PERIODS") {
        Ok(s) => s.split(',').map(|p| p.parse().ok()).collect(),
        Err(_) => vec![None, Some(1)],
    };
    let mut failures = Vec::new();
    for name in CASES {
        if only.as_deref().is_some_and(|o| !name.contains(o)) {
            continue;
        }
        let c = case(name);
        let default_us =
            ControllerConfig::default_for(c.table, limits(), Mode::ClosedLoop).period_us;
        for &period in &periods {
            if period == Some(default_us) {
                continue; // the default's row already
            }
            let t0 = std::time::Instant::now();
            let (t, cfg) = run(&c, period, n, seed);
            println!(
                "{name} | {} us{} | {t} | {:.1} s",
                cfg.period_us,
                if period.is_none() { " (default)" } else { "" },
                t0.elapsed().as_secs_f64()
            );
            let sound = std::panic::catch_unwind(|| assert_sound(&c, cfg.period_us, &t, &cfg));
            if sound.is_err() {
                failures.push(format!("{name} at {} us: unsound", cfg.period_us));
            }
            if period.is_none() {
                let ok = std::panic::catch_unwind(|| assert_demand(&c, cfg.period_us, &t));
                if ok.is_err() {
                    failures.push(format!(
                        "{name} at {} us: below issue 9's demand",
                        cfg.period_us
                    ));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
