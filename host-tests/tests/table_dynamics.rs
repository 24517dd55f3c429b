//! The dynamics in dttm-core's built tables against a fresh computation, and the
//! center-well crossing against the simulator's own plant (its 0.01 um table of the
//! solver and its RK4), released the same way: a separate integration of the same physics.

use dttm_core::devices::PAPER_2009;
use dttm_firmware_sim::force_table::{DenseForceTable, DeviceCurve};
use dttm_firmware_sim::plant::{Plant, PlantParams};
use dttm_tables::analysis::analyse;
use dttm_tables::design::Design;
use dttm_tables::dynamics::{self, PASS_FRACTION, SAMPLES_PER_CROSSING};
use dttm_tables::model::Device;

#[test]
fn the_built_paper_table_carries_the_computed_dynamics() {
    let design = Design::paper_2009();
    let device = Device::new(&design);
    let a = analyse(&device).unwrap();
    let d = dynamics::compute(&device, &a, &design.dynamics.unwrap()).unwrap();
    let t = PAPER_2009
        .dynamics
        .expect("designs/paper-2009.toml has [dynamics]");
    for (name, built, fresh) in [
        ("mass_ng", t.mass_ng, d.mass_ng),
        (
            "damping_un_us_per_um",
            t.damping_un_us_per_um,
            d.damping_un_us_per_um,
        ),
        (
            "center_crossing_us",
            t.center_crossing_us,
            d.center_crossing_us,
        ),
        ("max_period_us", t.max_period_us, d.max_period_us),
    ] {
        assert_eq!(built, fresh as f32, "{name}");
    }
    assert_eq!(
        f64::from(t.max_period_us),
        (d.center_crossing_us / SAMPLES_PER_CROSSING) as f32 as f64
    );
}

#[test]
fn the_crossing_agrees_with_the_simulators_plant() {
    let design = Design::paper_2009();
    let device = Device::new(&design);
    let a = analyse(&device).unwrap();
    let spec = design.dynamics.unwrap();
    let d = dynamics::compute(&device, &a, &spec).unwrap();
    let tri = a.tristable.unwrap();
    let params = PlantParams {
        mass_ng: spec.mass_ng,
        damping_un_us_per_um: d.damping_un_us_per_um,
        stop_um: None,
        restitution: 0.5,
    };
    let curve = DeviceCurve::new(DenseForceTable::shared(&design).unwrap());
    let release = tri.unstable_high_um - PASS_FRACTION * (tri.unstable_high_um - tri.center_um);
    let mut plant = Plant::new(curve, params, release);
    let dt = 0.005;
    let (mut t, mut passed) = (0.0, false);
    let crossing = loop {
        let before = plant.state;
        plant.step(dt, [0.0; 3]);
        let now = plant.state;
        passed |= now.x_um <= tri.center_um;
        if passed && now.v_um_per_us >= 0.0 {
            let frac = before.v_um_per_us / (before.v_um_per_us - now.v_um_per_us);
            break t + frac * dt;
        }
        t += dt;
        assert!(t < 1_000.0, "no crossing within 1 ms");
    };
    assert!(
        (crossing - d.center_crossing_us).abs() < 1e-4,
        "simulator plant: {crossing} us, dynamics: {} us",
        d.center_crossing_us
    );
}
