//! A plant whose physics is not the firmware's tables: another model (the beam model) or
//! another design (the paper's device as measured) than the tables, its truth from its
//! own model, its mass and damping from its own `[dynamics]`, the control period.
use dttm_core::controller::Mode;
use dttm_core::table::State;
use dttm_firmware_sim::plant::PlantParams;
use dttm_firmware_sim::sim::{
    plant_dynamics, random_targets, DynamicsSource, SimConfig, SimError, Simulation, Verdict,
};
use dttm_firmware_sim::variation::{default_tolerances, Variation};
use dttm_tables::analysis::{self, State as AState};
use dttm_tables::beam::BeamDevice;
use dttm_tables::design::{Damping, Design, DynamicsSpec, ModelKind};
use dttm_tables::model::Device;
use dttm_tables::path::PathKind;
use std::path::Path;

fn measured() -> Design {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../designs/paper-2009-measured.toml");
    Design::from_file(&path).unwrap()
}

fn beam_config() -> SimConfig {
    let mut cfg = SimConfig::paper(Mode::ClosedLoop);
    cfg.device_model = Some(ModelKind::Beam);
    cfg
}

#[test]
fn the_beam_plant_has_the_beam_models_truth_not_the_tables() {
    let sim = Simulation::new(beam_config()).unwrap();
    // The truth is the beam model's own analysis, computed here independently.
    let want = analysis::analyse(&BeamDevice::new(&Design::paper_2009()))
        .unwrap()
        .tristable
        .unwrap();
    let t = sim.truth();
    for (got, want, what) in [
        (t.down_um, want.down_um, "down"),
        (t.unstable_low_um, want.unstable_low_um, "u-"),
        (t.up_um, want.up_um, "up"),
        (t.unstable_high_um, want.unstable_high_um, "u+"),
    ] {
        assert!((got - want).abs() < 1e-9, "{what}: {got} against {want}");
    }
    assert!((t.up_um - 18.076).abs() < 1e-3, "beam up point {}", t.up_um);
    assert!(
        (t.unstable_high_um - 7.610).abs() < 1e-3,
        "{}",
        t.unstable_high_um
    );
    // The firmware still carries the PRBM tables, which put the states elsewhere.
    let fw = &sim.config().firmware.equilibria;
    assert!((f64::from(fw.up_um) - 20.953).abs() < 1e-3, "{}", fw.up_um);
    assert!(
        (f64::from(fw.up_um) - t.up_um).abs() > 2.8,
        "the plant's up point differs from the table's"
    );
    // Where the two disagree, the truth is the plant's: 8.5 um is past the beam device's
    // point of no return (up), inside the table's center basin.
    assert_eq!(t.classify(8.5), AState::Up);
    assert!(8.5 < fw.unstable_high_um);
    // The plant's curve is the beam model's: zero force at its own stable point, a
    // minimum there, and a restoring force at the table's up point.
    let table = sim.plant().curve.table();
    assert_eq!(table.kind(), ModelKind::Beam);
    let at_up = table.lookup(t.up_um).unwrap();
    assert!(at_up.force_un.abs() < 1e-6, "{}", at_up.force_un);
    assert!(at_up.stiffness_un_per_um > 0.0);
    let at_table_up = table.force_un(f64::from(fw.up_um)).unwrap();
    assert!(at_table_up > 0.5, "{at_table_up}");
    assert_eq!(sim.true_state(), State::Center);
    let s = sim.plant_summary();
    assert!(
        s.contains("beam model") && s.contains("18.076"),
        "plant summary: {s}"
    );
    let f = sim.firmware_summary();
    assert!(
        f.contains("PRBM model") && f.contains("20.953"),
        "firmware summary: {f}"
    );
}

#[test]
fn the_measured_design_as_plant_keeps_the_paper_tables_in_the_firmware() {
    let mut cfg = SimConfig::paper(Mode::ClosedLoop);
    cfg.device_design = Some(measured());
    let sim = Simulation::new(cfg).unwrap();
    let want = analysis::analyse(&Device::new(&measured()))
        .unwrap()
        .tristable
        .unwrap();
    let t = sim.truth();
    assert!((t.up_um - want.up_um).abs() < 1e-9);
    assert!((t.up_um - 19.650).abs() < 1e-3, "{}", t.up_um);
    assert!((t.unstable_high_um - 11.097).abs() < 1e-3);
    // The frame arm `dttm calibrate` fits to the measured positions, in both parts.
    let d = &sim.device().design;
    assert!((d.upper.a_um - 10.46).abs() < 0.01, "{}", d.upper.a_um);
    assert_eq!(d.lower.a_um, d.upper.a_um);
    assert_eq!(
        sim.config().firmware.fingerprint,
        Design::paper_2009().fingerprint()
    );
    assert_ne!(
        sim.device().design.fingerprint(),
        Design::paper_2009().fingerprint()
    );
    // Between the two unstable points (9.54 and 11.10 um) the table says up, the device
    // center.
    assert_eq!(t.classify(10.3), AState::Center);
}

#[test]
fn tolerances_vary_the_device_design_not_the_firmwares() {
    let t = default_tolerances();
    let mut ups = Vec::new();
    for (v, over_etch) in [
        (Variation::SoftCorner(t.clone()), 0.13),
        (Variation::StiffCorner(t), 0.07),
    ] {
        let mut cfg = SimConfig::paper(Mode::ClosedLoop);
        cfg.device_design = Some(measured());
        cfg.variation = v.clone();
        let sim = Simulation::new(cfg).unwrap();
        let d = &sim.device().design;
        assert_eq!(d.upper.a_um, measured().upper.a_um, "{}", v.describe());
        assert!(
            (d.over_etch_um - over_etch).abs() < 1e-12,
            "{}",
            v.describe()
        );
        // The draw moves the device's own stable point (by 0.3 um at the soft corner of
        // this soft-framed design), not to the table's 20.953 um.
        let up = sim.truth().up_um;
        assert!((up - 19.65).abs() < 0.5, "{}: {up}", v.describe());
        ups.push(up);
        assert_eq!(
            sim.config().firmware.fingerprint,
            Design::paper_2009().fingerprint()
        );
    }
    assert!(
        ups[0] - ups[1] > 0.1,
        "soft {} against stiff {}",
        ups[0],
        ups[1]
    );
}

#[test]
fn mass_and_damping_come_from_the_device_designs_dynamics() {
    let defaults = PlantParams::default();
    // No [dynamics]: the defaults, said so.
    let mut bare = Design::paper_2009();
    bare.dynamics = None;
    let d = plant_dynamics(&bare, ModelKind::Prbm, defaults).unwrap();
    assert_eq!(d.source, DynamicsSource::Defaults);
    assert_eq!(d.params, defaults);
    // The paper's design file gives the simulator's values (20 ng, 0.45 uN us/um).
    let d = plant_dynamics(&Design::paper_2009(), ModelKind::Prbm, defaults).unwrap();
    assert_eq!(d.source, DynamicsSource::DesignFile);
    assert_eq!(d.params.mass_ng, 20.0);
    assert!((d.params.damping_un_us_per_um - 0.45).abs() < 1e-12);
    // A quality factor converts with the device's own center stiffness under its own
    // model: the beam model's 3.40 uN/um, not the PRBM table's 2.69.
    let mut dev = Design::paper_2009();
    dev.dynamics = Some(DynamicsSpec {
        mass_ng: 40.0,
        damping: Damping::QualityFactor(10.0),
    });
    let d = plant_dynamics(&dev, ModelKind::Beam, defaults).unwrap();
    assert_eq!(d.source, DynamicsSource::DesignFile);
    assert!((d.center_stiffness_un_per_um - 3.396).abs() < 1e-3);
    assert_eq!(d.params.mass_ng, 40.0);
    let k = BeamDevice::new(&dev).at(0.0).unwrap().stiffness_un_per_um;
    assert!((d.params.damping_un_us_per_um - (k * 40.0f64).sqrt() / 10.0).abs() < 1e-12);
    assert!((d.params.quality_factor(k) - 10.0).abs() < 1e-9);
    assert_eq!(d.params.stop_um, defaults.stop_um);
    // The simulation uses them, the mass scaled by the draw's thickness.
    let mut cfg = beam_config();
    cfg.device_design = Some(dev.clone());
    cfg.variation = Variation::StiffCorner(default_tolerances());
    let sim = Simulation::new(cfg).unwrap();
    let p = sim.plant().params;
    let scale = sim.device().mass_scale;
    assert!(scale > 1.0);
    assert!((p.mass_ng - 40.0 * scale).abs() < 1e-12);
    assert_eq!(p.damping_un_us_per_um, d.params.damping_un_us_per_um);
    assert!(
        sim.plant_summary().contains("[dynamics]"),
        "{}",
        sim.plant_summary()
    );
    // A coefficient is taken as it is; `design_dynamics = false` ignores the file.
    dev.dynamics = Some(DynamicsSpec {
        mass_ng: 30.0,
        damping: Damping::Coefficient(0.3),
    });
    let d = plant_dynamics(&dev, ModelKind::Prbm, defaults).unwrap();
    assert_eq!(
        (d.params.mass_ng, d.params.damping_un_us_per_um),
        (30.0, 0.3)
    );
    let mut cfg = SimConfig::paper(Mode::ClosedLoop);
    cfg.device_design = Some(dev);
    cfg.design_dynamics = false;
    let sim = Simulation::new(cfg).unwrap();
    assert_eq!(sim.plant().params, defaults);
    assert_eq!(sim.dynamics().source, DynamicsSource::Config);
}

#[test]
fn the_control_period_is_configurable_and_checked() {
    let mut cfg = SimConfig::paper(Mode::ClosedLoop);
    cfg.period_us = Some(2);
    let mut sim = Simulation::new(cfg).unwrap();
    assert_eq!(sim.controller_config().period_us, 2);
    let o = sim.switch_to(State::Up);
    assert_eq!(o.duration_us % 2, 0, "{o:?}");
    sim.idle(7);
    assert_eq!(sim.now_us() % 2, 0, "time advances a period at a time");
    // The default is the controller's own.
    let sim = Simulation::new(SimConfig::paper(Mode::ClosedLoop)).unwrap();
    let default = dttm_core::controller::ControllerConfig::default_for(
        &dttm_core::devices::PAPER_2009,
        SimConfig::paper(Mode::ClosedLoop).actuator_limits(),
        Mode::ClosedLoop,
    );
    assert_eq!(sim.controller_config().period_us, default.period_us);
    // Refusals name the period.
    let mut cfg = SimConfig::paper(Mode::ClosedLoop);
    cfg.period_us = Some(0);
    match Simulation::new(cfg) {
        Err(SimError::Settings(e)) => assert!(e.contains("(0 us)"), "{e}"),
        other => panic!("period 0 accepted: {:?}", other.err()),
    }
    let mut cfg = SimConfig::paper(Mode::ClosedLoop);
    cfg.period_us = Some(1);
    cfg.dt_us = 0.3;
    match Simulation::new(cfg) {
        Err(SimError::Settings(e)) => assert!(e.contains("(1 us)") && e.contains("0.3"), "{e}"),
        other => panic!("1 us on 0.3 us steps accepted: {:?}", other.err()),
    }
}

#[test]
fn on_a_device_unlike_its_tables_the_closed_loop_never_claims_a_false_state() {
    // Whatever the controller manages on these devices, what it claims is true: the
    // verdicts are judged by the plant's own basins.
    for cfg in [beam_config(), {
        let mut c = SimConfig::paper(Mode::ClosedLoop);
        c.device_design = Some(measured());
        c
    }] {
        let mut sim = Simulation::new(cfg).unwrap();
        let out = sim.run_sequence(&random_targets(6, 11, State::Center));
        for o in &out {
            assert!(!o.verdict.is_false_claim(), "{o:?}");
            assert_ne!(o.verdict, Verdict::Timeout, "{o:?}");
            assert_eq!(
                o.actual,
                match sim.truth().classify(o.actual_x_um) {
                    AState::Down => State::Down,
                    AState::Center => State::Center,
                    AState::Up => State::Up,
                },
                "{o:?}"
            );
            if o.verdict == Verdict::Verified {
                assert_eq!(o.actual, o.to, "{o:?}");
            }
        }
        assert_eq!(sim.actuator().violations, 0);
        assert_eq!(sim.plant().curve.fallback_failures, 0);
    }
}

#[test]
fn a_device_whose_parts_snap_is_simulated_on_both_its_paths() {
    // designs/stiff-frame.toml: out from center a part snaps at +/-11.06 um, on the way
    // back at +/-6.96 um; the firmware carries both paths too.
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../designs/stiff-frame.toml");
    let design = Design::from_file(&path).unwrap();
    let fw = dttm_firmware_sim::sim::firmware_table_for(&design).unwrap();
    let rp = fw.return_path.expect("the tables carry the return path");
    assert!(
        (f64::from(rp.unstable_high_um) - 8.598).abs() < 1e-3,
        "{}",
        rp.unstable_high_um
    );
    let mut cfg = SimConfig::paper(Mode::ClosedLoop);
    cfg.firmware = fw;
    cfg.nominal = design;
    let mut sim = Simulation::new(cfg).unwrap();
    let [_, high] = sim.plant().curve.table().snap_loops();
    let high = high.expect("a loop above center");
    let between = 0.5 * (high.inner_um + high.outer_um);
    assert_eq!(sim.plant().curve.path_at(between), PathKind::Loading);
    let up = sim.switch_to(State::Up);
    assert!(!up.verdict.is_false_claim(), "{up:?}");
    assert_eq!(up.actual, State::Up, "{up:?}");
    // Past the fold and resting at up: the way back in is the return path.
    assert_eq!(sim.plant().curve.path_at(between), PathKind::Return);
    assert_eq!(sim.plant().curve.path_at(-between), PathKind::Loading);
    sim.idle(20);
    let back = sim.switch_to(State::Center);
    assert!(!back.verdict.is_false_claim(), "{back:?}");
    assert_eq!(back.actual, State::Center, "{back:?}");
    assert_eq!(sim.plant().curve.path_at(between), PathKind::Loading);
    // The truth's points of no return are the loading path's; the device rests at its
    // stable points either way.
    assert!((sim.truth().unstable_high_um - 10.241).abs() < 1e-3);
}
