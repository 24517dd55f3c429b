//! Bounded time on every accepted design: designs drawn across the whole plausible box
//! of `dttm_tables::design::KEY_RANGES` (each number at its minimum, its maximum, or
//! anywhere between, log-uniformly for the positive ones), each analysed as `dttm check`
//! does, with both models, and timed.
//!
//! The fast test (`accepted_designs_across_the_box_solve_or_fail_cleanly`) runs a few
//! designs in every `cargo test`: each ends in an analysis or a solver error, never a
//! panic. The slow census behind `--ignored` measures the worst time per model, the
//! figure the bounds of docs/benchmarks.md rest on (release mode, it takes minutes):
//!
//! ```text
//! DTTM_BOUNDS_DESIGNS=400 cargo test --release -p dttm-tables --test bounds -- --ignored --nocapture
//! ```

use dttm_tables::analysis::analyse;
use dttm_tables::design::{
    key_range, Damping, Design, DynamicsSpec, ModelKind, KEY_RANGES, PART_KEYS,
};
use dttm_tables::dynamics;
use dttm_tables::force_model::Model;
use dttm_tables::random::{stream, Distribution, StandardUniform, Xoshiro256PlusPlus};
use std::time::Instant;

/// A number of the range: its minimum, its maximum, or in between (log-uniform for a
/// positive range, uniform otherwise), a quarter, a quarter and a half of the time.
fn draw(rng: &mut Xoshiro256PlusPlus, min: f64, max: f64) -> f64 {
    let u = |rng: &mut Xoshiro256PlusPlus| -> f64 { StandardUniform.sample(rng) };
    let pick = u(rng);
    if pick < 0.25 {
        min
    } else if pick < 0.5 {
        max
    } else if min > 0.0 {
        (min.ln() + (max.ln() - min.ln()) * u(rng)).exp()
    } else {
        min + (max - min) * u(rng)
    }
}

/// A valid design drawn across the box, `i`-th of stream `seed` (redrawn until valid;
/// the over-etch and the widths are drawn together so most draws are).
fn design(seed: u64, i: u64) -> Design {
    let mut rng = stream(seed, i);
    let base = Design::paper_2009();
    for _ in 0..10_000 {
        let mut d = base.clone();
        let r = |k: &str| key_range(k).expect("a ranged key");
        let mut num = |k: &str| {
            let r = r(k);
            draw(&mut rng, r.min, r.max)
        };
        d.youngs_modulus_gpa = num("material.youngs_modulus_gpa");
        d.gamma = num("model.gamma");
        d.k_theta = num("model.k_theta");
        d.over_etch_um = num("process.over_etch_um");
        for g in [&mut d.upper, &mut d.lower] {
            for key in PART_KEYS {
                *g.get_mut(key).expect("part key") = num(key);
            }
        }
        let coin: f64 = StandardUniform.sample(&mut rng);
        if coin < 0.5 {
            d.lower = d.upper;
        } else {
            d.lower_is_mirror = false;
        }
        if d.validate().is_ok() {
            return d;
        }
    }
    panic!("no valid design in 10 000 draws of stream {i}");
}

/// A design near the paper's: every dimension and material number of each part scaled
/// by its own factor in [0.5, 1.5] (where parts snap, and continuation works hardest),
/// redrawn until valid.
fn near_paper(seed: u64, i: u64) -> Design {
    let mut rng = stream(seed ^ 0x9a9e_7000, i);
    let base = Design::paper_2009();
    loop {
        let mut d = base.clone();
        let mut f = || -> f64 {
            let u: f64 = StandardUniform.sample(&mut rng);
            0.5 + u
        };
        d.youngs_modulus_gpa *= f();
        d.over_etch_um *= f();
        for g in [&mut d.upper, &mut d.lower] {
            for key in PART_KEYS {
                *g.get_mut(key).expect("part key") *= f();
            }
        }
        d.lower_is_mirror = false;
        if d.validate().is_ok() {
            return d;
        }
    }
}

fn outcome(d: &Design, kind: ModelKind) -> (f64, String) {
    let m = Model::of_kind(d, kind);
    let t = Instant::now();
    let r = analyse(&m);
    let secs = t.elapsed().as_secs_f64();
    let what = match r {
        Ok(a) if a.tristable.is_some() => "tristable".to_string(),
        Ok(a) => format!(
            "not tristable: {}",
            a.not_tristable_because.unwrap_or_default()
        ),
        Err(e) => format!("solver error: {e}"),
    };
    (secs, what)
}

#[test]
fn the_box_is_the_documented_one() {
    assert_eq!(KEY_RANGES.len(), 4 + PART_KEYS.len());
    let d = design(3, 0);
    d.validate().expect("drawn designs are valid");
}

#[test]
fn accepted_designs_across_the_box_solve_or_fail_cleanly() {
    // Debug builds are slow: a handful of designs, PRBM only (the beam model's corners
    // are in the census below and in the fuzz test's replayed corpus).
    for i in 0..6 {
        let d = design(11, i);
        let (secs, what) = outcome(&d, ModelKind::Prbm);
        assert!(!what.is_empty(), "design {i}");
        eprintln!("design {i}: {secs:.3} s, {what}");
    }
}

/// A census's designs per family (`DTTM_BOUNDS_DESIGNS`, default 100) and seed
/// (`DTTM_BOUNDS_SEED`, default 1).
fn census_size_and_seed() -> (u64, u64) {
    let var = |name: &str, default: u64| {
        std::env::var(name)
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(default)
    };
    (var("DTTM_BOUNDS_DESIGNS", 100), var("DTTM_BOUNDS_SEED", 1))
}

#[test]
#[ignore = "a census of minutes in release mode: DTTM_BOUNDS_DESIGNS=N cargo test --release ... -- --ignored"]
fn census_of_the_worst_time_per_model() {
    let (n, seed) = census_size_and_seed();
    let only: Option<String> = std::env::var("DTTM_BOUNDS_MODEL").ok();
    type Family = (&'static str, fn(u64, u64) -> Design);
    let families: [Family; 2] = [("whole box", design), ("paper +/-50 %", near_paper)];
    for ((family, make), kind) in families
        .iter()
        .flat_map(|f| [(*f, ModelKind::Prbm), (*f, ModelKind::Beam)])
        .filter(|(_, k)| only.as_deref().is_none_or(|m| m == k.as_str()))
    {
        let mut worst: Vec<(f64, u64, String)> = Vec::new();
        let mut total = 0.0;
        for i in 0..n {
            let d = make(seed, i);
            let (secs, what) = outcome(&d, kind);
            total += secs;
            worst.push((secs, i, what));
        }
        worst.sort_by(|a, b| b.0.total_cmp(&a.0));
        println!(
            "{kind}, {family}: {n} designs, mean {:.4} s, worst {:.4} s",
            total / n as f64,
            worst[0].0
        );
        let failed = worst.iter().filter(|w| w.2.starts_with("solver")).count();
        let tri = worst.iter().filter(|w| w.2 == "tristable").count();
        println!("  {tri} tristable, {failed} solver errors");
        if let Some((_, i, what)) = worst.iter().find(|w| w.2.starts_with("solver")) {
            println!("  a solver error, design {i}: {what}");
            println!("    {}", make(seed, *i).to_toml().replace('\n', "\n    "));
        }
        for (secs, i, what) in worst.iter().take(3) {
            println!("  {secs:.4} s  design {i}: {what}");
            println!("    {}", make(seed, *i).to_toml().replace('\n', "\n    "));
        }
    }
}

#[test]
fn the_design_file_reference_states_the_ranges_the_code_enforces() {
    let doc = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../docs/design-files.md"
    ))
    .expect("docs/design-files.md");
    for r in KEY_RANGES
        .iter()
        .chain(&dttm_tables::design::DYNAMICS_RANGES)
    {
        let row = r.markdown_row();
        assert!(
            doc.contains(&row),
            "docs/design-files.md lacks the row\n{row}"
        );
    }
    for rule in [
        format!(
            "keeps at least {} um",
            dttm_tables::design::MIN_ETCHED_WIDTH_UM
        ),
        format!(
            "at least {} um beyond",
            dttm_tables::design::MIN_FRAME_SPAN_UM
        ),
        format!(
            "at most {} um above their anchors",
            dttm_tables::design::MAX_TIP_HEIGHT_UM
        ),
        format!("at most {} bytes", dttm_tables::design::MAX_NAME_BYTES),
        format!(
            "at least {} drawn widths long",
            dttm_tables::design::MIN_SLENDERNESS
        ),
    ] {
        assert!(
            doc.contains(&rule),
            "docs/design-files.md does not say {rule:?}"
        );
    }
}

/// The `[dynamics]` of the census: the corners of the accepted ranges (mass at either
/// end, the damping coefficient at either end, Q at either end) and one drawn across
/// them.
fn dynamics_specs(seed: u64, i: u64) -> Vec<DynamicsSpec> {
    let r = |k: &str| *key_range(k).expect("a ranged key");
    let (m, c, q) = (
        r("dynamics.mass_ng"),
        r("dynamics.damping_un_us_per_um"),
        r("dynamics.quality_factor"),
    );
    let mut out = Vec::new();
    for mass_ng in [m.min, m.max] {
        for damping in [
            Damping::Coefficient(c.min),
            Damping::Coefficient(c.max),
            Damping::QualityFactor(q.min),
            Damping::QualityFactor(q.max),
        ] {
            out.push(DynamicsSpec { mass_ng, damping });
        }
    }
    let mut rng = stream(seed ^ 0xd1a_0000, i);
    let mass_ng = draw(&mut rng, m.min, m.max);
    let coin: f64 = StandardUniform.sample(&mut rng);
    let damping = if coin < 0.5 {
        Damping::Coefficient(draw(&mut rng, c.min, c.max))
    } else {
        Damping::QualityFactor(draw(&mut rng, q.min, q.max))
    };
    out.push(DynamicsSpec { mass_ng, damping });
    out
}

#[test]
#[ignore = "a census of minutes in release mode: DTTM_BOUNDS_DESIGNS=N cargo test --release ... -- --ignored"]
fn census_of_the_worst_dynamics_time() {
    // N tristable designs of each family (the whole box has few: up to 50 N draws).
    let (n, seed) = census_size_and_seed();
    type Family = (&'static str, fn(u64, u64) -> Design);
    let families: [Family; 2] = [("whole box", design), ("paper +/-50 %", near_paper)];
    for (family, make) in families {
        let mut worst: Vec<(f64, Design, String)> = Vec::new();
        let (mut total, mut runs, mut tristable, mut drawn) = (0.0, 0usize, 0u64, 0u64);
        let (mut most_steps, mut errors, mut budget) = (0usize, 0usize, 0usize);
        while tristable < n && drawn < 50 * n {
            let i = drawn;
            drawn += 1;
            let d = make(seed, i);
            let m = Model::of_kind(&d, ModelKind::Prbm);
            let Ok(a) = analyse(&m) else { continue };
            if a.tristable.is_none() {
                continue;
            }
            tristable += 1;
            for spec in dynamics_specs(seed, i) {
                let t = Instant::now();
                let r = dynamics::compute(&m, &a, &spec);
                let secs = t.elapsed().as_secs_f64();
                total += secs;
                runs += 1;
                let what = match r {
                    Ok(dd) => {
                        most_steps = most_steps.max(dd.integration_steps);
                        format!(
                            "crossing {:.3} us, {} at {:.2e} us, {} steps",
                            dd.center_crossing_us,
                            dd.integration.scheme(),
                            dd.step_us,
                            dd.integration_steps
                        )
                    }
                    Err(e) => {
                        errors += 1;
                        budget += usize::from(e.to_string().contains("the budget"));
                        format!("error: {e}")
                    }
                };
                let mut with = d.clone();
                with.dynamics = Some(spec);
                worst.push((secs, with, what));
            }
        }
        worst.sort_by(|a, b| b.0.total_cmp(&a.0));
        println!(
            "dynamics, {family}: {tristable} tristable designs of {drawn} drawn, {runs} runs, \
             mean {:.4} s, worst {:.4} s, most steps {most_steps}, {errors} errors \
             ({budget} of them the step budget)",
            total / runs.max(1) as f64,
            worst.first().map_or(0.0, |w| w.0)
        );
        if let Some((_, d, what)) = worst.iter().find(|w| w.2.starts_with("error")) {
            println!("  an error: {:?}: {what}", d.dynamics);
        }
        for (k, (secs, d, what)) in worst.iter().take(5).enumerate() {
            println!("  {secs:.4} s  {:?}: {what}", d.dynamics);
            if k == 0 {
                println!("    {}", d.to_toml().replace('\n', "\n    "));
            }
        }
    }
}

#[test]
fn a_beam_continuation_that_crawls_is_given_up_within_its_step_budget() {
    // The census's slowest beam design: its continuation crawled for 20 000 steps (1.8 s
    // in release) before the budget was bounded by the range it covers, 1 000 steps plus
    // four per 0.25 um (here 0.05 um: 1 001).
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/beam-continuation-crawls.toml"
    );
    let d = Design::from_file(std::path::Path::new(path)).expect("an accepted design");
    let (secs, what) = outcome(&d, ModelKind::Beam);
    eprintln!("{secs:.3} s: {what}");
    assert!(
        what.starts_with("solver error")
            && what.contains(
                "the arclength continuation did not reach x = +73.433032 um in 1001 steps"
            ),
        "{what}"
    );
    let (_, prbm) = outcome(&d, ModelKind::Prbm);
    assert!(!prbm.starts_with("solver error"), "{prbm}");
}
