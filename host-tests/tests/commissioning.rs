//! Commissioning (docs/commissioning.md): dttm-core's `Commissioner` measures a device,
//! and the controller switches with what it measured.
//!
//! - A device whose stable points lie 25 % inward of the paper's tables (the tables'
//!   curve warped, host-tests/src/warped.rs, on host-tests' own plant): without
//!   commissioning the closed loop reports faults (never a false claim); commissioned
//!   once, it switches.
//! - The simulator's plant (its full-solver curve) for the nominal device, the two
//!   tolerance corners and random devices: the record against the curve's own truth
//!   (its zeros and extremes, host-tests/src/warped.rs).
//! - The record: bytes and back, a damaged record refused, JSON and back.
//! - What is not a measurement: a stuck shuttle, a saturated or NaN sensor, a device
//!   with no outer states.
//!
//! The long runs are `#[ignore]`d: `cargo test -p dttm-host-tests --test
//! commissioning -- --ignored`.

use std::sync::Arc;

use dttm_core::commissioning::{
    CommissionConfig, CommissionError, Commissioned, Record, RecordError,
};
use dttm_core::controller::{ActuatorLimits, Controller, ControllerConfig, Mode};
use dttm_core::devices::PAPER_2009;
use dttm_core::table::{DeviceTable, State};
use dttm_firmware_sim::actuator::{ActuatorParams, CombDriveModel};
use dttm_firmware_sim::force_table::{DenseForceTable, DeviceCurve};
use dttm_firmware_sim::plant::{Plant as SimPlant, PlantParams, DEFAULT_DT_US};
use dttm_firmware_sim::rng::Rng;
use dttm_firmware_sim::sensor::{CapacitiveSensor, SensorParams};
use dttm_firmware_sim::variation::{default_tolerances, Variation};
use dttm_host_tests::foreign::{random_switches, Curve, Plant};
use dttm_host_tests::warped::{
    commission, stable_points_inward, table_curve, table_equilibria, truth_of, warped_curve, Truth,
};
use dttm_tables::design::Design;

const LIMITS: ActuatorLimits = ActuatorLimits {
    max_up_un: 57.0,
    max_down_un: 57.0,
    resolution_un: 0.0,
};

/// The paper's 20 ng shuttle with its 0.45 uN us/um: Q 16.3 about the table's center.
const MASS_NG: f64 = 20.0;

fn q_center() -> f64 {
    let k = f64::from(
        PAPER_2009
            .force
            .stiffness_un_per_um(PAPER_2009.equilibria.center_um)
            .unwrap(),
    );
    (k * MASS_NG).sqrt() / 0.45
}

/// The tables' curve with its stable points 25 % inward.
fn inward_curve() -> Curve {
    let from = table_equilibria(&PAPER_2009);
    warped_curve(
        &table_curve(&PAPER_2009),
        from,
        stable_points_inward(from, 0.25),
    )
}

fn truth_of_curve(c: &Curve) -> Truth {
    let (lo, hi) = c.range_um();
    truth_of(|x| c.force_un(x), lo.max(-40.0), hi.min(40.0)).expect("tristable")
}

/// Commissions `plant` (host-tests' plant) against the paper's tables.
fn commission_plant(plant: &mut Plant) -> (Result<Record, CommissionError>, u64) {
    let cfg = CommissionConfig::default_for(&PAPER_2009, LIMITS);
    let p = std::cell::RefCell::new(plant);
    commission(
        &PAPER_2009,
        cfg,
        || p.borrow().x_um,
        |f, dt| p.borrow_mut().advance(f, dt),
    )
    .expect("the commissioning ends")
}

fn leaked(t: DeviceTable) -> &'static DeviceTable {
    Box::leak(Box::new(t))
}

/// Compares a record with the truth: stable points within 0.1 um, thresholds within 2 %,
/// the record's points of no return (each side's unstable point,
/// `Record::equilibria`) within 0.3 um, and each leg's own figure (a one-sided bound:
/// the leg from center reaches the saddle from center's side) within `leg_um`.
fn check_against(r: &Record, t: &Truth, what: &str, leg_um: f64) -> Vec<String> {
    let mut bad = Vec::new();
    let e = t.equilibria;
    let s = [
        (State::Down, e[0]),
        (State::Center, e[2]),
        (State::Up, e[4]),
    ];
    for (st, x) in s {
        let m = f64::from(r.stable_um.get(st));
        if (m - x).abs() > 0.1 {
            bad.push(format!("{what}: {st} stable {m:.3} against {x:.3}"));
        }
    }
    let legs = [
        (State::Center, State::Up, e[3], t.thresholds_un[0]),
        (State::Center, State::Down, e[1], t.thresholds_un[1]),
        (State::Up, State::Center, e[3], t.thresholds_un[2]),
        (State::Down, State::Center, e[1], t.thresholds_un[3]),
    ];
    for (from, to, pnr, thr) in legs {
        let m = f64::from(r.threshold_un.get(from, to).unwrap());
        if ((m - thr) / thr).abs() > 0.02 {
            bad.push(format!(
                "{what}: {from}->{to} threshold {m:.3} against {thr:.3}"
            ));
        }
        let p = f64::from(r.point_of_no_return_um.get(from, to).unwrap());
        if (p - pnr).abs() > leg_um {
            bad.push(format!(
                "{what}: {from}->{to} point of no return {p:.3} against {pnr:.3}"
            ));
        }
    }
    let q = r.equilibria();
    for (m, x, side) in [
        (q.unstable_low_um, e[1], "u-"),
        (q.unstable_high_um, e[3], "u+"),
    ] {
        let m = f64::from(m);
        if (m - x).abs() > 0.3 {
            bad.push(format!("{what}: {side} {m:.3} against {x:.3}"));
        }
    }
    bad
}

#[test]
fn warped_device_is_measured_within_the_tolerances() {
    let curve = inward_curve();
    let truth = truth_of_curve(&curve);
    assert!((truth.equilibria[4] - 15.71).abs() < 0.05, "{truth:?}");
    let mut plant = Plant::new(curve, MASS_NG, q_center());
    let (r, us) = commission_plant(&mut plant);
    let r = r.expect("commissioned");
    eprintln!("record {r:?} in {us} us; truth {truth:?}");
    let bad = check_against(&r, &truth, "warped", 0.3);
    assert!(bad.is_empty(), "{bad:#?}");
    assert_eq!(plant.state(), State::Center, "ends in center");
}

/// The simulator's plant of `v` (its full-solver curve, the paper design's mass scaled
/// by the draw, its damping), at rest at center, and the curve's truth.
fn sim_device(v: Variation) -> (SimPlant, Truth) {
    let inst = v.apply(&Design::paper_2009()).expect("a valid device");
    let table: Arc<DenseForceTable> = DenseForceTable::shared(&inst.design).expect("solves");
    let (lo, hi) = table.range_um();
    let truth = truth_of(
        |x| table.force_un(x).unwrap_or(f64::NAN),
        lo.max(-40.0),
        hi.min(40.0),
    )
    .expect("tristable");
    let mut params = PlantParams::default();
    params.mass_ng *= inst.mass_scale;
    let plant = SimPlant::new(DeviceCurve::new(table), params, truth.equilibria[2]);
    (plant, truth)
}

fn commission_sim(plant: &mut SimPlant) -> (Result<Record, CommissionError>, u64) {
    let cfg = CommissionConfig::default_for(&PAPER_2009, LIMITS);
    let p = std::cell::RefCell::new(plant);
    commission(
        &PAPER_2009,
        cfg,
        || p.borrow().state.x_um,
        |f, dt| {
            let mut p = p.borrow_mut();
            let n = (dt / DEFAULT_DT_US).round() as usize;
            for _ in 0..n {
                p.step(DEFAULT_DT_US, [f; 3]);
            }
        },
    )
    .expect("the commissioning ends")
}

fn check_sim(v: Variation) -> Vec<String> {
    let what = v.describe();
    let (mut plant, truth) = sim_device(v);
    let (r, us) = commission_sim(&mut plant);
    match r {
        Ok(r) => {
            eprintln!(
                "{what}: {us} us, {} pulses; record {r:?}; truth {truth:?}",
                r.pulses
            );
            check_against(&r, &truth, &what, 0.3)
        }
        Err(e) => vec![format!("{what}: {e}")],
    }
}

#[test]
fn simulator_nominal_device_is_measured_within_the_tolerances() {
    let bad = check_sim(Variation::Nominal);
    assert!(bad.is_empty(), "{bad:#?}");
}

/// The nominal device through the simulator's comb drives (10-bit PWM, a 250 kHz
/// amplifier) and capacitive sensor (0.02 um noise, a 12-bit ADC, an offset): the
/// tolerances hold with the offset included (the record is in the sensor's frame), each
/// leg's own point of no return within 0.5 um (the drive's duty steps, 0.07 uN near
/// 20 uN, bound the bisection).
#[test]
fn simulator_nominal_device_through_its_actuator_and_sensor() {
    let (mut plant, truth) = sim_device(Variation::Nominal);
    let act_params = ActuatorParams::default();
    let [up, down] = act_params.max_force_un();
    let limits = ActuatorLimits {
        max_up_un: up as f32,
        max_down_un: down as f32,
        resolution_un: act_params.resolution_un() as f32,
    };
    let cfg = CommissionConfig::default_for(&PAPER_2009, limits);
    let s = std::cell::RefCell::new((
        plant.clone(),
        CombDriveModel::new(act_params),
        CapacitiveSensor::new(SensorParams::default(), Rng::fork(3, 0x5e750)),
    ));
    let (r, us) = commission(
        &PAPER_2009,
        cfg,
        || {
            let mut s = s.borrow_mut();
            let (p, _, sensor) = &mut *s;
            sensor.truth_um = p.state.x_um;
            sensor.read_um().map_or(f64::NAN, f64::from)
        },
        |f, dt| {
            let mut s = s.borrow_mut();
            let (p, a, _) = &mut *s;
            a.set_force_un(f as f32)
                .expect("within the actuator's limits");
            for _ in 0..(dt / DEFAULT_DT_US).round() as usize {
                let fs = a.advance(DEFAULT_DT_US);
                p.step(DEFAULT_DT_US, fs);
            }
        },
    )
    .expect("ends");
    let r = r.expect("commissioned");
    plant = s.into_inner().0;
    eprintln!("with the simulator's drives and sensor: {us} us; {r:?}");
    let bad = check_against(
        &r,
        &truth,
        "nominal, the simulator's drives and sensor",
        0.5,
    );
    assert!(bad.is_empty(), "{bad:#?}");
    assert!(plant.state.x_um.abs() < 1.0, "ends in center");
}

#[test]
#[ignore = "long: 22 simulated devices (about 2 min in a debug build); run with --ignored"]
fn simulator_corners_and_random_devices_are_measured_within_the_tolerances() {
    let t = default_tolerances();
    let mut devices = vec![
        Variation::SoftCorner(t.clone()),
        Variation::StiffCorner(t.clone()),
    ];
    // The 20 random devices of `dttm-sim --seed 1 --devices 20`.
    devices.extend((0..20).map(|index| Variation::Random {
        tolerances: t.clone(),
        seed: 1,
        index,
    }));
    let bad: Vec<String> = devices.into_iter().flat_map(check_sim).collect();
    assert!(bad.is_empty(), "{bad:#?}");
}

fn controller_for(table: &'static DeviceTable) -> Controller {
    let cfg = ControllerConfig::default_for(table, LIMITS, Mode::ClosedLoop);
    Controller::new(table, cfg, State::Center).expect("a usable configuration")
}

/// How the controller takes the warped device's commissioning.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Taken {
    /// A controller built on the commissioned table (`Record::commissioned_table`).
    Table,
    /// A controller of the paper's tables, then `Controller::calibrate_from`.
    CalibrateFrom,
    /// A controller of the paper's tables, then `Controller::calibrate` with the
    /// record's equilibria alone.
    EquilibriaAlone,
}

/// Commissions the warped device once, then `n` random switches with the commissioning
/// taken as `how`.
fn warped_switches(n: usize, how: Taken) -> dttm_host_tests::foreign::Tally {
    let mut plant = Plant::new(inward_curve(), MASS_NG, q_center());
    let (r, _) = commission_plant(&mut plant);
    let r = r.expect("commissioned");
    let mut ctrl = match how {
        Taken::Table => controller_for(leaked(
            r.commissioned_table(&PAPER_2009)
                .expect("the paper's tables"),
        )),
        Taken::CalibrateFrom => {
            let c: &'static Commissioned = Box::leak(Box::new(
                Commissioned::new(r, &PAPER_2009).expect("the paper's tables"),
            ));
            let mut ctrl = controller_for(&PAPER_2009);
            ctrl.calibrate_from(c).expect("a usable commissioning");
            assert_eq!(ctrl.table().equilibria, r.equilibria());
            ctrl
        }
        Taken::EquilibriaAlone => {
            let mut ctrl = controller_for(&PAPER_2009);
            ctrl.calibrate(&r.calibrated_equilibria())
                .expect("usable equilibria");
            ctrl
        }
    };
    let period = u64::from(ctrl.config().period_us);
    assert_eq!(period, 2, "the default period");
    let mut now = 0;
    random_switches(&mut ctrl, &mut plant, &mut now, n, 7, period)
}

#[test]
fn warped_device_without_commissioning_reports_faults_and_no_false_claim() {
    let mut plant = Plant::new(inward_curve(), MASS_NG, q_center());
    let mut ctrl = controller_for(&PAPER_2009);
    let mut now = 0;
    let t = random_switches(&mut ctrl, &mut plant, &mut now, 40, 7, 2);
    eprintln!("without commissioning: {t:?}");
    assert_eq!(t.false_claims, 0, "{t:?}");
    assert_eq!(t.timeouts, 0, "{t:?}");
    assert!(t.fault_count() > 0 && t.success_pct() < 50.0, "{t:?}");
}

#[test]
fn warped_device_commissioned_switches() {
    let t = warped_switches(300, Taken::Table);
    eprintln!("commissioned: {t:?}");
    assert_eq!(t.false_claims, 0, "{t:?}");
    assert!(t.success_pct() >= 99.0, "{t:?}");
}

#[test]
#[ignore = "long: 10 000 switches (about 6 min in a debug build); run with --ignored"]
fn warped_device_commissioned_switches_ten_thousand() {
    let t = warped_switches(10_000, Taken::Table);
    eprintln!(
        "commissioned, 10 000 switches: {:.2} % {t:?}",
        t.success_pct()
    );
    assert_eq!(t.false_claims, 0, "{t:?}");
    assert!(t.success_pct() >= 99.9, "{t:?}");
}

/// The controller's entry point: a controller of the paper's tables takes the whole
/// measurement (`Controller::calibrate_from`) and switches as one built on the
/// commissioned table; the equilibria alone (`Controller::calibrate`) do not suffice.
#[test]
fn warped_device_calibrated_from_its_commissioning_switches() {
    let t = warped_switches(300, Taken::CalibrateFrom);
    eprintln!("calibrate_from: {:.2} % {t:?}", t.success_pct());
    assert_eq!(t.false_claims, 0, "{t:?}");
    assert!(t.success_pct() >= 99.0, "{t:?}");
    let e = warped_switches(300, Taken::EquilibriaAlone);
    eprintln!(
        "calibrate (equilibria alone): {:.2} % {e:?}",
        e.success_pct()
    );
    assert_eq!(e.false_claims, 0, "{e:?}");
    assert!(e.success_pct() < t.success_pct(), "{e:?} against {t:?}");
}

#[test]
#[ignore = "long: 10 000 switches (about 6 min in a debug build); run with --ignored"]
fn warped_device_calibrated_from_its_commissioning_ten_thousand() {
    let t = warped_switches(10_000, Taken::CalibrateFrom);
    eprintln!(
        "calibrate_from, 10 000 switches: {:.2} % {t:?}",
        t.success_pct()
    );
    assert_eq!(t.false_claims, 0, "{t:?}");
    assert!(t.success_pct() >= 99.9, "{t:?}");
}

fn sample_record() -> Record {
    let mut plant = Plant::new(table_curve_plant(), MASS_NG, q_center());
    commission_plant(&mut plant).0.expect("commissioned")
}

fn table_curve_plant() -> Curve {
    table_curve(&PAPER_2009)
}

#[test]
fn record_round_trips_through_bytes_and_json_and_damage_is_refused() {
    let r = sample_record();
    let bytes = r.to_bytes();
    assert_eq!(Record::from_bytes(&bytes), Ok(r));
    for i in [0, 5, 17, 50, 79, 82] {
        let mut b = bytes;
        b[i] ^= 0x10;
        assert!(Record::from_bytes(&b).is_err(), "byte {i} flipped");
    }
    let mut b = bytes;
    b[20] ^= 1;
    assert_eq!(Record::from_bytes(&b), Err(RecordError::BadCheck));
    assert_eq!(Record::from_bytes(&[0xff; 84]), Err(RecordError::NoRecord));
    assert_eq!(Record::from_bytes(&bytes[..83]), Err(RecordError::TooShort));
    let json = serde_json::to_string(&r).unwrap();
    for key in [
        "\"stable_um\"",
        "\"stiffness_un_per_um\"",
        "\"threshold_un\"",
        "\"point_of_no_return_um\"",
        "\"center_up\"",
        "\"table_fingerprint\"",
    ] {
        assert!(json.contains(key), "{key} in {json}");
    }
    let back: Record = serde_json::from_str(&json).unwrap();
    assert_eq!(back, r);
    // The table's own device: the commissioned table keeps the table's figures.
    let t = r.commissioned_table(&PAPER_2009).unwrap();
    let e = &PAPER_2009.equilibria;
    assert!((t.equilibria.up_um - e.up_um).abs() < 0.1, "{t:?}");
    assert!((t.equilibria.unstable_high_um - e.unstable_high_um).abs() < 0.3);
    let mut other = PAPER_2009;
    other.fingerprint ^= 1;
    assert_eq!(
        r.commissioned_table(&other),
        Err(CommissionError::OtherTables)
    );
}

/// Commissions with the readings `x_um()` and a plant that `advance`s.
fn commission_with(
    x_um: impl FnMut() -> f64,
    advance: impl FnMut(f64, f64),
) -> Result<Record, CommissionError> {
    let cfg = CommissionConfig::default_for(&PAPER_2009, LIMITS);
    commission(&PAPER_2009, cfg, x_um, advance)
        .expect("the commissioning ends")
        .0
}

#[test]
fn a_stuck_shuttle_is_reported_not_measured() {
    let r = commission_with(|| 0.0, |_, _| {});
    assert!(
        matches!(
            r,
            Err(CommissionError::Stuck {
                state: State::Center,
                ..
            })
        ),
        "{r:?}"
    );
}

#[test]
fn a_saturated_or_nan_sensor_is_reported_not_measured() {
    let r = commission_with(|| 70.0, |_, _| {});
    assert!(
        matches!(r, Err(CommissionError::SensorSaturated { .. })),
        "{r:?}"
    );
    let r = commission_with(|| f64::NAN, |_, _| {});
    assert_eq!(r, Err(CommissionError::SensorNotFinite));
    let r = commission_with(|| f64::INFINITY, |_, _| {});
    assert!(
        matches!(r, Err(CommissionError::SensorSaturated { .. })),
        "{r:?}"
    );
}

#[test]
fn a_device_with_one_state_is_reported_not_tristable() {
    // A linear spring of the center's stiffness, damped like the paper's device.
    let x = std::cell::Cell::new((0.0_f64, 0.0_f64));
    let r = commission_with(
        || x.get().0,
        |f, dt| {
            let (mut p, mut v) = x.get();
            let h = 0.01;
            for _ in 0..(dt / h).round() as usize {
                v += (f - 2.69 * p - 0.45 * v) / MASS_NG * h;
                p += v * h;
            }
            x.set((p, v));
        },
    );
    assert!(
        matches!(
            r,
            Err(CommissionError::NotTristable {
                from: State::Center,
                ..
            })
        ),
        "{r:?}"
    );
}

#[test]
fn a_bad_configuration_is_refused() {
    let mut cfg = CommissionConfig::default_for(&PAPER_2009, LIMITS);
    cfg.ramp_rate_un_per_us = f32::NAN;
    let r = commission(&PAPER_2009, cfg, || 0.0, |_, _| {}).unwrap();
    assert_eq!(r.0, Err(CommissionError::BadConfig));
    assert_eq!(r.1, 0);
}

/// `dttm calibrate --record`: a record taken on the simulator's soft tolerance corner
/// (through its comb drives and sensor, `Simulation::commission`, as `dttm-sim
/// --commission --vary soft` takes it) gives back the corner's over-etch within a third
/// of the tolerance it was drawn from, and the report sets every one of the 13 figures
/// against the fitted design.
#[test]
fn calibrate_on_a_soft_corner_record_recovers_its_over_etch() {
    use dttm_firmware_sim::sim::{SimConfig, Simulation};
    let t = default_tolerances();
    let mut cfg = SimConfig::paper(Mode::ClosedLoop);
    cfg.variation = Variation::SoftCorner(t);
    let mut sim = Simulation::new(cfg).expect("the soft corner");
    let c = sim
        .commission()
        .expect("closed loop")
        .expect("commissioned");
    let dir = std::env::temp_dir().join(format!("dttm-calibrate-record-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let record = dir.join("soft.json");
    let fitted = dir.join("fitted.toml");
    std::fs::write(&record, serde_json::to_string_pretty(&c.record).unwrap()).unwrap();
    let (mut out, mut err) = (Vec::new(), Vec::new());
    let code = dttm_tables::cli::run(
        [
            "dttm",
            "calibrate",
            "--record",
            record.to_str().unwrap(),
            "--out",
            fitted.to_str().unwrap(),
        ],
        &mut out,
        &mut err,
    );
    let (out, err) = (
        String::from_utf8_lossy(&out).into_owned(),
        String::from_utf8_lossy(&err).into_owned(),
    );
    eprintln!("{out}{err}");
    assert_eq!(code, 0, "{out}{err}");
    assert!(
        out.contains("fitted to 13 measurement(s), converged"),
        "{out}"
    );
    for figure in [
        "up position (um)",
        "up->center threshold, magnitude (uN)",
        "point of no return down->center (um)",
        "stiffness at center (uN/um)",
    ] {
        assert!(out.contains(figure), "{figure}: {out}");
    }
    let design = Design::from_file(&fitted).expect("the fitted design");
    let _ = std::fs::remove_dir_all(&dir);
    let truth =
        Design::paper_2009().over_etch_um + dttm_firmware_sim::variation::DEFAULT_OVER_ETCH_UM;
    assert!(
        (design.over_etch_um - truth).abs()
            < dttm_firmware_sim::variation::DEFAULT_OVER_ETCH_UM / 3.0,
        "over-etch {} against the corner's {truth}: {out}",
        design.over_etch_um
    );
}
