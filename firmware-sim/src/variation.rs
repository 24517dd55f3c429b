//! Device-to-device variation: the simulated device is drawn around the nominal design
//! that the firmware's tables come from, by the tools' one model of process variation
//! ([`dttm_tables::design::tolerances`]): its [`Tolerances`], their [`Distribution`], its
//! draw ([`sample_design`]: device `index` under `seed` draws from
//! `dttm_tables::random::stream(seed, index)`) and its parameters
//! ([`dttm_tables::design::params::Param`]), so that device `d` of `dttm-sim --vary random
//! --seed S` is sample `d` of `dttm variation --seed S` with the same tolerances.
//!
//! The simulator's tolerances ([`process_tolerances`]) are three uniform ones, each
//! parameter drawn once per device: the in-plane over-etch (every width loses 2x it),
//! Young's modulus, and the film thickness (`film_thickness_um`: one draw for every
//! out-of-plane thickness of the die, h_c, h_s, h_f). Both parts of the device get the
//! same draws (they sit on one die, tens of um apart). The same draws change what the
//! simulation derives from them: the comb drives' gaps widen by 2x the extra over-etch
//! and their fingers are as thick as the film (k ~ h / g), and the moving mass goes with
//! the thickness.
//!
//! Default tolerances and why: over-etch 0.1 +/- 0.03 um (SUMMiT V's nominal 0.1 um
//! per side varies by a few tens of nm across wafers); E 164 +/- 6 GPa (the measured
//! 155-170 GPa of Sandia polysilicon, docs/model.md); thickness +/- 0.15 um (a few
//! percent of a 4.5 um film). The paper device stays tristable over this whole box;
//! its center -> up threshold runs from ~30.5 uN (soft corner) to ~40 uN (stiff corner)
//! against 35.1 nominal, and the up -> center window moves with it.

use crate::rng::Rng;
use dttm_tables::design::params::{Param, Scalar};
pub use dttm_tables::design::tolerances::{sample_design, Distribution, Tolerances};
use dttm_tables::design::Design;

/// The default over-etch tolerance, +/- um (uniform).
pub const DEFAULT_OVER_ETCH_UM: f64 = 0.03;
/// The default Young's modulus tolerance, +/- GPa (uniform).
pub const DEFAULT_YOUNGS_MODULUS_GPA: f64 = 6.0;
/// The default film thickness tolerance, +/- um (uniform).
pub const DEFAULT_FILM_THICKNESS_UM: f64 = 0.15;

const OVER_ETCH: Param = Param::Scalar(Scalar::OverEtchUm);
const YOUNGS_MODULUS: Param = Param::Scalar(Scalar::YoungsModulusGpa);
const FILM_THICKNESS: Param = Param::Scalar(Scalar::FilmThicknessUm);

/// The simulator's tolerances: uniform half-widths of the over-etch (um), Young's modulus
/// (GPa) and the film thickness (um). Errs, naming the tolerance, on a negative or
/// non-finite half-width.
pub fn process_tolerances(
    over_etch_um: f64,
    youngs_modulus_gpa: f64,
    film_thickness_um: f64,
) -> Result<Tolerances, String> {
    let mut t = Tolerances {
        distribution: Distribution::Uniform,
        items: Vec::new(),
    };
    for (p, amount) in [
        (OVER_ETCH, over_etch_um),
        (YOUNGS_MODULUS, youngs_modulus_gpa),
        (FILM_THICKNESS, film_thickness_um),
    ] {
        t.add(&p.to_string(), amount)
            .map_err(|(key, why)| format!("{key}: {why}"))?;
    }
    Ok(t)
}

/// The simulator's default tolerances ([`process_tolerances`] of the defaults above).
pub fn default_tolerances() -> Tolerances {
    process_tolerances(
        DEFAULT_OVER_ETCH_UM,
        DEFAULT_YOUNGS_MODULUS_GPA,
        DEFAULT_FILM_THICKNESS_UM,
    )
    .expect("the default tolerances are finite and positive")
}

/// The tolerances in words: `over_etch_um +/-0.03 um, ...` (in the order they are drawn)
/// and what a tolerance means when the deviations are normal.
pub fn describe_tolerances(t: &Tolerances) -> String {
    let items: Vec<String> = t
        .targets()
        .iter()
        .map(|(p, a)| format!("{p} +/-{a} {}", p.unit()).trim_end().to_string())
        .collect();
    match t.distribution {
        Distribution::Uniform => items.join(", "),
        Distribution::Normal => format!("{} (normal: standard deviations)", items.join(", ")),
    }
}

/// Which device to simulate.
#[derive(Debug, Clone, PartialEq)]
pub enum Variation {
    /// Exactly the nominal design.
    Nominal,
    /// Device `index` of the tools' draw under `seed` ([`sample_design`]).
    Random {
        /// Tolerances.
        tolerances: Tolerances,
        /// Seed of the draw.
        seed: u64,
        /// Which device of the seed's draws (its stream).
        index: u64,
    },
    /// The corner where every parameter makes the device softer (most over-etch, lowest
    /// E, thinnest film): lowest thresholds. Each parameter at the extreme of its
    /// distribution (the half-width, or 4 sd).
    SoftCorner(Tolerances),
    /// The opposite corner: highest thresholds.
    StiffCorner(Tolerances),
    /// Exactly these deviations (a corner of the box, for instance).
    Fixed(Draw),
}

/// Deviations of one device from the nominal, each in its parameter's unit.
#[derive(Debug, Clone, PartialEq)]
pub struct Draw(pub Vec<(Param, f64)>);

impl Draw {
    /// The deviations of the simulator's three process quantities: extra over-etch (um),
    /// change of E (GPa), change of the film's thickness (um).
    pub fn process(d_over_etch_um: f64, d_youngs_modulus_gpa: f64, d_thickness_um: f64) -> Draw {
        Draw(vec![
            (OVER_ETCH, d_over_etch_um),
            (YOUNGS_MODULUS, d_youngs_modulus_gpa),
            (FILM_THICKNESS, d_thickness_um),
        ])
    }

    /// The deviation of `p` (0 when not drawn).
    pub fn of(&self, p: Param) -> f64 {
        self.0
            .iter()
            .find(|(q, _)| *q == p)
            .map_or(0.0, |(_, d)| *d)
    }
}

/// A simulated device: its design and what follows from the same process draws.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceInstance {
    /// The design the plant is solved from.
    pub design: Design,
    /// The draw that made it from the nominal design.
    pub draw: Draw,
    /// Actual / nominal comb constant (both drives).
    pub comb_gain: f64,
    /// Actual / nominal moving mass.
    pub mass_scale: f64,
}

/// Drawn comb gap, um (the finger gap of the comb drives, see the actuator module).
pub const COMB_GAP_UM: f64 = 2.0;

/// The direction that makes the device softer (lower thresholds), for the corners: more
/// over-etch, and less of E, of the film, of K_Theta, of any width or thickness.
fn softer(p: &Param) -> Option<f64> {
    match p {
        Param::Scalar(Scalar::OverEtchUm) => Some(1.0),
        Param::Scalar(Scalar::YoungsModulusGpa | Scalar::FilmThicknessUm | Scalar::KTheta) => {
            Some(-1.0)
        }
        Param::Part { key, .. } if key.starts_with('w') || key.starts_with('h') => Some(-1.0),
        _ => None,
    }
}

/// The corner of `t` in `direction` (+1 soft, -1 stiff): every target at the extreme of
/// its distribution.
fn corner(t: &Tolerances, direction: f64) -> Result<Draw, String> {
    let k = t.distribution.extreme();
    t.targets()
        .into_iter()
        .map(|(p, a)| {
            let s = softer(&p).ok_or_else(|| {
                format!("tolerances.{p}: no softer direction is known for it, so it has no corner")
            })?;
            Ok((p, direction * s * k * a))
        })
        .collect::<Result<Vec<_>, String>>()
        .map(Draw)
}

impl Variation {
    /// A short description for reports.
    pub fn describe(&self) -> String {
        match self {
            Variation::Nominal => "nominal".into(),
            Variation::Random {
                tolerances: t,
                seed,
                index,
            } => format!(
                "random within {} (seed {seed}, device {index})",
                describe_tolerances(t)
            ),
            Variation::SoftCorner(t) => format!("soft corner of {}", describe_tolerances(t)),
            Variation::StiffCorner(t) => format!("stiff corner of {}", describe_tolerances(t)),
            Variation::Fixed(d) => {
                let items: Vec<String> =
                    d.0.iter()
                        .map(|(p, v)| format!("{p} {v:+} {}", p.unit()).trim_end().to_string())
                        .collect();
                items.join(", ")
            }
        }
    }

    /// The population robust tables are made for (`dttm-sim --robust`): the corners of
    /// the tolerance box (each target at either extreme: 8 for the simulator's three),
    /// then `samples` devices drawn exactly as [`Variation::Random`] draws them, devices
    /// 0 .. `samples` of a seed of their own made from `seed` (so they are not the
    /// devices a run with small seeds simulates).
    pub fn population(tolerances: Tolerances, samples: usize, seed: u64) -> Vec<Variation> {
        let targets = tolerances.targets();
        let k = tolerances.distribution.extreme();
        let corners = 1usize << targets.len().min(16);
        let mut out = Vec::with_capacity(corners + samples);
        for corner in 0..corners {
            let sign = |i: usize| if corner & (1 << i) != 0 { 1.0 } else { -1.0 };
            out.push(Variation::Fixed(Draw(
                targets
                    .iter()
                    .enumerate()
                    .map(|(i, (p, a))| (*p, sign(i) * k * a))
                    .collect(),
            )));
        }
        let own_seed = Rng::fork(seed, 0x0b05_7000).next_u64();
        for index in 0..samples as u64 {
            out.push(Variation::Random {
                tolerances: tolerances.clone(),
                seed: own_seed,
                index,
            });
        }
        out
    }

    /// The simulated device made from `nominal`. Errs (naming the key) when the draw
    /// leaves a value the design refuses, such as a width etched away.
    pub fn apply(&self, nominal: &Design) -> Result<DeviceInstance, String> {
        let (mut design, draw) = match self {
            Variation::Nominal => (nominal.clone(), Draw(Vec::new())),
            Variation::Random {
                tolerances,
                seed,
                index,
            } => {
                let targets = tolerances.targets();
                let (d, values) =
                    sample_design(nominal, tolerances, &targets, *seed, *index as usize);
                let deviations = targets
                    .iter()
                    .zip(values)
                    .map(|((p, _), v)| (*p, v - p.get(nominal)))
                    .collect();
                (d, Draw(deviations))
            }
            Variation::SoftCorner(t) => with_draw(nominal, corner(t, 1.0)?),
            Variation::StiffCorner(t) => with_draw(nominal, corner(t, -1.0)?),
            Variation::Fixed(d) => with_draw(nominal, d.clone()),
        };
        if *self != Variation::Nominal {
            design.name = format!("{} ({})", nominal.name, self.describe());
        }
        design
            .validate()
            .map_err(|(key, why)| format!("the varied design is invalid: {key}: {why}"))?;
        let thickness_scale = FILM_THICKNESS.get(&design) / FILM_THICKNESS.get(nominal);
        let d_over_etch_um = design.over_etch_um - nominal.over_etch_um;
        let comb_gain = thickness_scale * (COMB_GAP_UM / (COMB_GAP_UM + 2.0 * d_over_etch_um));
        Ok(DeviceInstance {
            design,
            draw,
            comb_gain,
            mass_scale: thickness_scale,
        })
    }
}

/// `nominal` moved by the deviations of `draw`, parameter by parameter (not validated).
fn with_draw(nominal: &Design, draw: Draw) -> (Design, Draw) {
    let mut design = nominal.clone();
    for (p, dv) in &draw.0 {
        p.set(&mut design, p.get(nominal) + dv);
    }
    (design, draw)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_stay_within_tolerances_and_are_seeded() {
        let nominal = Design::paper_2009();
        let t = default_tolerances();
        let random = |seed, index| Variation::Random {
            tolerances: t.clone(),
            seed,
            index,
        };
        for seed in 0..50 {
            let v = random(seed, 0);
            let a = v.apply(&nominal).unwrap();
            assert_eq!(a, v.apply(&nominal).unwrap());
            assert!((a.design.over_etch_um - 0.1).abs() <= 0.03 + 1e-12);
            assert!((a.design.youngs_modulus_gpa - 164.0).abs() <= 6.0 + 1e-12);
            assert!((a.design.upper.hs_um - 4.5).abs() <= 0.15 + 1e-12);
            assert_eq!(a.design.upper.hs_um, a.design.lower.hs_um);
        }
        let a = random(1, 0).apply(&nominal).unwrap();
        let b = random(2, 0).apply(&nominal).unwrap();
        assert_ne!(a.draw, b.draw);
        assert_ne!(a.draw, random(1, 1).apply(&nominal).unwrap().draw);
        assert_eq!(Variation::Nominal.apply(&nominal).unwrap().design, nominal);
    }

    #[test]
    fn a_random_device_is_the_tools_sample_of_the_same_seed_and_index() {
        let nominal = Design::paper_2009();
        let t = default_tolerances();
        let a = Variation::Random {
            tolerances: t.clone(),
            seed: 5,
            index: 3,
        }
        .apply(&nominal)
        .unwrap();
        let (mut tools, _) = sample_design(&nominal, &t, &t.targets(), 5, 3);
        tools.name = a.design.name.clone();
        assert_eq!(a.design, tools);
        let h = a.design.upper.hc_um / nominal.upper.hc_um;
        assert!((a.mass_scale - h).abs() < 1e-15);
        let d_oe = a.draw.of(OVER_ETCH);
        assert!((a.comb_gain - h * COMB_GAP_UM / (COMB_GAP_UM + 2.0 * d_oe)).abs() < 1e-12);
    }

    #[test]
    fn corners_are_soft_and_stiff() {
        let nominal = Design::paper_2009();
        let t = default_tolerances();
        let soft = Variation::SoftCorner(t.clone()).apply(&nominal).unwrap();
        let stiff = Variation::StiffCorner(t).apply(&nominal).unwrap();
        assert!(soft.comb_gain < 1.0 && stiff.comb_gain > 1.0);
        assert!((soft.design.over_etch_um - 0.13).abs() < 1e-12);
        assert!((stiff.design.youngs_modulus_gpa - 170.0).abs() < 1e-12);
        assert!(soft.mass_scale < 1.0);
    }

    #[test]
    fn an_impossible_draw_is_refused_by_name() {
        let t =
            process_tolerances(0.5, DEFAULT_YOUNGS_MODULUS_GPA, DEFAULT_FILM_THICKNESS_UM).unwrap();
        let e = Variation::SoftCorner(t)
            .apply(&Design::paper_2009())
            .unwrap_err();
        assert!(e.contains("upper.wc_um"), "{e}");
    }
}
