//! The plant of a device whose parts snap (`designs/stiff-frame.toml`, and the beam model
//! of a stiffer frame still): on each branch F = dE/dx, each branch the model's up to the
//! snap, the branch switching at the model's snap x, the energy a snap releases counted
//! by the integrator, and a device without snaps on exactly the curve it had before.
use dttm_firmware_sim::force_table::{DenseForceTable, DeviceCurve};
use dttm_firmware_sim::plant::{Plant, PlantParams, DEFAULT_DT_US};
use dttm_tables::design::{Design, ModelKind};
use dttm_tables::force_model::{ForceModel, Model};
use dttm_tables::model::Device;
use dttm_tables::path::{PathKind, Snap};
use std::path::Path;
use std::sync::Arc;

fn stiff_frame() -> Design {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../designs/stiff-frame.toml");
    Design::from_file(&path).unwrap()
}

/// The model's own snaps on both paths, solved here afresh (not through the table).
fn model_snaps<M: ForceModel>(m: &M, up_down: (f64, f64)) -> Vec<Snap<M::Point>> {
    // A point on each side between center and the inner snaps: each side's return path
    // is walked in to the points asked on that side.
    let xs = [-30.0, -15.0, -3.0, 0.0, 3.0, 15.0, 30.0];
    let mut v = m.loading_path(&xs).unwrap().snaps;
    v.extend(m.return_path(&xs, up_down).unwrap().snaps);
    v
}

/// The largest |dE/dx - F| on `path` over `xs`, by a central difference of at most `d`
/// um that stays on one side of every snap (a tenth of the distance to it: next to a fold
/// the force goes as a square root, and a wider difference would measure its curvature,
/// not the table); and where.
fn worst_slope_error(t: &DenseForceTable, path: PathKind, xs: &[f64], d: f64) -> (f64, f64) {
    let snaps: Vec<f64> = t.snap_intervals(path).iter().map(|s| s.s_um).collect();
    let mut worst = (0.0f64, f64::NAN);
    for &x in xs {
        let to_snap = snaps
            .iter()
            .map(|s| (x - s).abs())
            .fold(f64::INFINITY, f64::min);
        if to_snap < 1e-6 {
            continue;
        }
        let d = d.min(to_snap / 10.0);
        let de = (t.energy_pj_on(path, x + d).unwrap() - t.energy_pj_on(path, x - d).unwrap())
            / (2.0 * d);
        let err = (de - t.force_un_on(path, x).unwrap()).abs();
        if err > worst.0 {
            worst = (err, x);
        }
    }
    worst
}

#[test]
fn on_each_branch_the_force_is_the_slope_of_the_energy() {
    let t = DenseForceTable::shared_model(&stiff_frame(), ModelKind::Prbm).unwrap();
    for path in [PathKind::Loading, PathKind::Return] {
        let si = t.snap_intervals(path);
        assert_eq!(si.len(), 2, "{path} path: one snap each side of center");
        // Everywhere on a grid that is no multiple of the nodes, and densely through each
        // interval that holds a snap, on both sides of the snap.
        let mut xs: Vec<f64> = (-2900..2900).map(|i| i as f64 * 0.01 + 0.0037).collect();
        for s in si {
            xs.extend((1..100).map(|k| s.x0_um + (s.x1_um - s.x0_um) * k as f64 / 100.0));
        }
        let (err, at) = worst_slope_error(&t, path, &xs, 1e-5);
        eprintln!("{path} path: worst |dE/dx - F| {err:e} uN at {at} um");
        assert!(
            err < 1e-4,
            "{path} path: dE/dx - F = {err:e} uN at x = {at} um"
        );
    }
}

#[test]
fn each_branch_is_the_models_up_to_the_snap() {
    let d = stiff_frame();
    let dev = Device::new(&d);
    let t = DenseForceTable::shared_model(&d, ModelKind::Prbm).unwrap();
    let a = t.analysis().unwrap().tristable.unwrap();
    let snaps = model_snaps(&dev, (a.down_um, a.up_um));
    let mut worst = (0.0f64, f64::NAN, PathKind::Loading);
    for path in [PathKind::Loading, PathKind::Return] {
        for si in t.snap_intervals(path) {
            let snap = snaps
                .iter()
                .find(|s| s.path == path && (s.x_um - si.s_um).abs() < 1e-9)
                .unwrap_or_else(|| panic!("{path} path: no model snap at {} um", si.s_um));
            // The model's branches inside the interval, each on its own side of the
            // snap (the old branch does not reach beyond its fold): from the snap's
            // `before` state back along the old branch, from `after` on along the new.
            let old_low = is_old_low(path, si.s_um);
            for k in 1..20 {
                let frac = k as f64 / 20.0;
                let below = si.x0_um + (si.s_um - si.x0_um) * frac;
                let above = si.s_um + (si.x1_um - si.s_um) * frac;
                let (on_below, on_above) = if old_low {
                    (&snap.before, &snap.after)
                } else {
                    (&snap.after, &snap.before)
                };
                for (state, x) in [(on_below, below), (on_above, above)] {
                    let p = dev.solve_from(state, x).unwrap_or_else(|e| {
                        panic!("{path} path: the model's branch at {x} um: {e}")
                    });
                    let err = (t.force_un_on(path, x).unwrap() - p.force_un).abs();
                    if err > worst.0 {
                        worst = (err, x, path);
                    }
                }
            }
        }
    }
    eprintln!(
        "snap intervals: worst |table - model| {:e} uN at {} um ({} path)",
        worst.0, worst.1, worst.2
    );
    assert!(
        worst.0 < 1e-2,
        "{} path: table off the model by {:e} uN at x = {} um",
        worst.2,
        worst.0,
        worst.1
    );
}

/// Whether the old branch of a snap at `s` lies below it in x on `path` (the path runs
/// upwards through it).
fn is_old_low(path: PathKind, s: f64) -> bool {
    match path {
        PathKind::Loading => s > 0.0,
        PathKind::Return => s < 0.0,
    }
}

/// Walks `curve` quasi-statically through `xs` (observing each), returns the x after the
/// largest jump of force between two neighbours, the jump, and the energy the curve said
/// the snaps released on the way.
fn walk(curve: &mut DeviceCurve, xs: &[f64]) -> (f64, f64, f64, u32) {
    let mut released = 0.0;
    let mut flips = 0;
    let mut prev = curve.force_un(xs[0]);
    curve.follow(xs[0]);
    let mut jump = (0.0f64, f64::NAN);
    for &x in &xs[1..] {
        let f = curve.force_un(x);
        if (f - prev).abs() > jump.0 {
            jump = ((f - prev).abs(), x);
        }
        prev = f;
        if let Some(e) = curve.follow(x) {
            released += e;
            flips += 1;
        }
    }
    (jump.1, jump.0, released, flips)
}

#[test]
fn the_branch_switches_where_the_model_snaps() {
    let d = stiff_frame();
    let dev = Device::new(&d);
    let t = DenseForceTable::shared_model(&d, ModelKind::Prbm).unwrap();
    let a = t.analysis().unwrap().tristable.unwrap();
    let snaps = model_snaps(&dev, (a.down_um, a.up_um));
    let find = |path: PathKind, positive: bool| {
        snaps
            .iter()
            .find(|s| s.path == path && (s.x_um > 0.0) == positive)
            .unwrap()
    };
    // At each snap the table's two pieces meet the model's forces on either side (as
    // located by this walk: its fold lies within 1e-12 um of the table's, where the old
    // branch's square root makes the force differ by a few 1e-9 uN).
    for path in [PathKind::Loading, PathKind::Return] {
        for si in t.snap_intervals(path) {
            let snap = snaps
                .iter()
                .find(|s| s.path == path && (s.x_um - si.s_um).abs() < 1e-9)
                .unwrap();
            let (old, new) = si.forces_at_snap_un();
            assert!(
                (old - snap.force_before_un()).abs() < 1e-6
                    && (new - snap.force_after_un()).abs() < 1e-6,
                "{path} path at {} um: {old} -> {new} uN, the model {} -> {} uN",
                si.s_um,
                snap.force_before_un(),
                snap.force_after_un()
            );
        }
    }
    // Walked through in steps of 1e-4 um, the force jumps where the model snaps (by the
    // jump plus what the old branch's square root climbs in the last step before its
    // fold, a few hundredths of a uN).
    let step = 1e-4;
    for positive in [true, false] {
        let sign = if positive { 1.0 } else { -1.0 };
        let out = find(PathKind::Loading, positive);
        let back = find(PathKind::Return, positive);
        let mut c = DeviceCurve::new(t.clone());
        // Out from center to beyond the outer state, in steps of 1e-4 um.
        let xs: Vec<f64> = (0..=250_000).map(|i| sign * i as f64 * step).collect();
        let at_out = walk_through_snap("out", &mut c, &xs, out);
        assert_eq!(c.path_at(sign * 9.0), PathKind::Return);
        // Back in to center.
        let xs: Vec<f64> = xs.into_iter().rev().collect();
        let at_back = walk_through_snap("back", &mut c, &xs, back);
        assert_eq!(c.path_at(sign * 9.0), PathKind::Loading);
        eprintln!(
            "{}: out at {at_out:.6} (model {:.6}), back at {at_back:.6} (model {:.6})",
            if positive { "up" } else { "down" },
            out.x_um,
            back.x_um
        );
    }
}

/// Walks `curve` along `xs` (`what`: "out" or "back") through the one snap `snap` of the
/// model: the force jumps once, where the model snaps, by the model's jump, and the
/// energy released is the model's. Returns where the force jumped, um.
fn walk_through_snap<P: dttm_tables::force_model::CurvePoint>(
    what: &str,
    curve: &mut DeviceCurve,
    xs: &[f64],
    snap: &Snap<P>,
) -> f64 {
    let (at, jump, released, flips) = walk(curve, xs);
    assert!(
        (at - snap.x_um).abs() < 1e-3,
        "{what}: the force jumps at {at} um, the model snaps at {} um",
        snap.x_um
    );
    let want = (snap.force_after_un() - snap.force_before_un()).abs();
    assert!(
        (jump - want).abs() < 0.05,
        "{what}: jump {jump} against {want} uN"
    );
    assert_eq!(flips, 1, "{what}: one snap");
    eprintln!(
        "{what}: {released} pJ released, the model {} pJ; jump {jump} uN, the model {want} uN",
        snap.energy_released_pj()
    );
    assert!(
        (released - snap.energy_released_pj()).abs() < 1e-3,
        "{what}: {released} pJ released against the model's {} pJ",
        snap.energy_released_pj()
    );
    at
}

/// Without damping or stops, kinetic plus device energy plus what the snaps released is
/// constant along a trajectory that snaps out and back in.
#[test]
fn the_energy_a_snap_releases_is_accounted_for() {
    let t = DenseForceTable::shared_model(&stiff_frame(), ModelKind::Prbm).unwrap();
    let params = PlantParams {
        damping_un_us_per_um: 0.0,
        stop_um: None,
        ..PlantParams::default()
    };
    // From center with enough energy to pass the outer snap (barrier 323.7 pJ at the
    // loading path's point of no return) and, on the way back, the inner one.
    let mut p = Plant::new(DeviceCurve::new(t.clone()), params, 0.0);
    p.state.v_um_per_us = (2.0 * 420.0 / params.mass_ng).sqrt();
    let e0 = p.mechanical_energy_pj();
    let mut worst = 0.0f64;
    for _ in 0..(200.0 / DEFAULT_DT_US) as usize {
        p.step(DEFAULT_DT_US, [0.0; 3]);
        let e = p.mechanical_energy_pj() + p.snap_released_pj;
        worst = worst.max((e - e0).abs());
    }
    eprintln!(
        "{} snaps, {:.3} pJ released; energy balance off by at most {worst:e} pJ of {e0:.1}",
        p.snaps, p.snap_released_pj
    );
    assert!(p.snaps >= 2, "it snaps out and back in: {} snaps", p.snaps);
    assert!(worst < 1e-4, "energy balance off by {worst:e} pJ");
}

/// The same trajectory with the step not split at the snaps (the plain RK4 step over the
/// jump of force) balances far worse: the split is what keeps the account.
#[test]
fn a_step_over_a_snap_is_split_there() {
    let t = DenseForceTable::shared_model(&stiff_frame(), ModelKind::Prbm).unwrap();
    let params = PlantParams {
        damping_un_us_per_um: 0.0,
        stop_um: None,
        ..PlantParams::default()
    };
    // One step that crosses the outer snap at +11.0575 um, against 1000 steps a thousand
    // times shorter over the same time: the split step agrees with the fine ones.
    let start = |x: f64| {
        let mut p = Plant::new(DeviceCurve::new(t.clone()), params, x);
        p.state.v_um_per_us = 3.0;
        p
    };
    let mut coarse = start(11.0);
    coarse.step(0.05, [1.0, 1.5, 2.0]);
    let mut fine = start(11.0);
    for k in 0..1000 {
        let t0 = k as f64 / 1000.0;
        let f = |t: f64| 1.0 + t; // the same linear force within the step
        fine.step(0.05 / 1000.0, [f(t0), f(t0 + 0.0005), f(t0 + 0.001)]);
    }
    assert_eq!(coarse.snaps, 1);
    assert_eq!(fine.snaps, 1);
    let dx = (coarse.state.x_um - fine.state.x_um).abs();
    let dv = (coarse.state.v_um_per_us - fine.state.v_um_per_us).abs();
    eprintln!("split step against 1000 fine steps: dx {dx:e} um, dv {dv:e} um/us");
    assert!(dx < 5e-8 && dv < 2e-6, "dx {dx:e} um, dv {dv:e} um/us");
}

/// The paper's device has no snaps: its plant's curve is the plain Hermite table of the
/// solver's loading path, bit for bit as before the two paths existed, and the branch
/// state never leaves the loading path.
#[test]
fn a_device_without_snaps_keeps_exactly_its_curve() {
    let d = Design::paper_2009();
    let t = DenseForceTable::shared(&d).unwrap();
    assert!(t.snap_intervals(PathKind::Loading).is_empty());
    assert!(t.snap_intervals(PathKind::Return).is_empty());
    assert_eq!(t.snap_loops(), [None, None]);
    // Today's curve, rebuilt here from the solver as the table was built before: nodes
    // every 0.01 um over -60..60 um, the cubic Hermite of force and stiffness.
    let (n_lo, n_hi) = (6000i64, 6000i64);
    let xs: Vec<f64> = (-n_lo..=n_hi).map(|i| i as f64 * 0.01).collect();
    let pts = Device::new(&d).solve(&xs).unwrap();
    let h = 0.01;
    let mut c = DeviceCurve::new(t.clone());
    for k in (0..xs.len() - 1).step_by(13) {
        for frac in [0.0, 0.25, 0.5, 0.9] {
            let x = xs[k] + frac * h;
            // Located as the old table located it: the interval and the fraction in it.
            let u = (x - xs[0]) * (1.0 / h);
            let i = u as usize;
            let tt = u - i as f64;
            let (a, b) = (&pts[i], &pts[i + 1]);
            let (f0, k0) = (a.force_un, a.stiffness_un_per_um * h);
            let (f1, k1) = (b.force_un, b.stiffness_un_per_um * h);
            let cf = [
                f0,
                k0,
                3.0 * (f1 - f0) - 2.0 * k0 - k1,
                2.0 * (f0 - f1) + k0 + k1,
            ];
            let want = cf[0] + tt * (cf[1] + tt * (cf[2] + tt * cf[3]));
            let got = c.force_un(x);
            assert_eq!(got, want, "x = {x}: {got} against {want}");
            assert_eq!(t.force_un_on(PathKind::Return, x), Some(want), "x = {x}");
            assert_eq!(c.follow(x), None, "x = {x}");
            assert_eq!(c.path_at(x), PathKind::Loading);
        }
    }
    // A plant on it never snaps.
    let mut p = Plant::new(DeviceCurve::new(t), PlantParams::default(), 0.0);
    p.state.v_um_per_us = 6.0;
    for _ in 0..8000 {
        p.step(DEFAULT_DT_US, [0.0; 3]);
    }
    assert_eq!((p.snaps, p.snap_released_pj), (0, 0.0));
}

/// The beam model of a stiffer frame still (a = 1 um) snaps too (at +/-5.398 um out and
/// +/-5.393 um back in: a hysteresis of 4 nm); its plant switches branch there as well.
#[test]
fn the_beam_model_of_a_snapping_design_switches_branch_at_its_snaps() {
    let mut d = stiff_frame();
    d.upper.a_um = 1.0;
    d.lower.a_um = 1.0;
    let model = Model::of_kind(&d, ModelKind::Beam);
    let t = Arc::new(
        DenseForceTable::build_model(model.clone(), (-24.0, 24.0), 0.02)
            .unwrap()
            .with_return_path()
            .unwrap(),
    );
    let a = t.analysis().unwrap().tristable.unwrap();
    let Model::Beam(beam) = &model else {
        unreachable!()
    };
    let snaps = model_snaps(beam, (a.down_um, a.up_um));
    let [_, high] = t.snap_loops();
    let high = high.expect("a loop above center");
    eprintln!("beam loop above center: {high:?}");
    for path in [PathKind::Loading, PathKind::Return] {
        let mut xs: Vec<f64> = (-1100..1100).map(|i| i as f64 * 0.02 + 0.0071).collect();
        for s in t.snap_intervals(path) {
            xs.extend((1..50).map(|k| s.x0_um + (s.x1_um - s.x0_um) * k as f64 / 50.0));
        }
        let (err, at) = worst_slope_error(&t, path, &xs, 1e-5);
        eprintln!("beam {path} path: worst |dE/dx - F| {err:e} uN at {at} um");
        assert!(err < 1e-3, "beam {path}: dE/dx - F = {err:e} uN at {at} um");
    }
    let out = snaps
        .iter()
        .find(|s| s.path == PathKind::Loading && s.x_um > 0.0)
        .unwrap();
    let back = snaps
        .iter()
        .find(|s| s.path == PathKind::Return && s.x_um > 0.0)
        .unwrap();
    let mut c = DeviceCurve::new(t.clone());
    let xs: Vec<f64> = (0..=100_000).map(|i| i as f64 * 2e-4).collect();
    let (at, _, released, flips) = walk(&mut c, &xs);
    assert!(
        (at - out.x_um).abs() < 1e-3,
        "out: jump at {at}, model {}",
        out.x_um
    );
    assert_eq!(flips, 1);
    eprintln!(
        "beam: out at {at} um, {released:e} pJ released (model {:e} pJ, forces {} -> {} uN)",
        out.energy_released_pj(),
        out.force_before_un(),
        out.force_after_un()
    );
    // The model's folds on the two paths lie 4 nm apart, inside one 0.02 um interval of
    // this table: each branch is next to its fold at the other's, where a cubic through
    // the nodes follows its square-root shape only roughly; 1.2e-3 pJ measured.
    assert!(
        (released - out.energy_released_pj()).abs() < 2e-3,
        "out: {released} pJ released against the model's {} pJ",
        out.energy_released_pj()
    );
    let xs: Vec<f64> = (0..=100_000).rev().map(|i| i as f64 * 2e-4).collect();
    let (at, _, _, flips) = walk(&mut c, &xs);
    assert!(
        (at - back.x_um).abs() < 1e-3,
        "back: jump at {at}, model {}",
        back.x_um
    );
    assert_eq!(flips, 1);
}
