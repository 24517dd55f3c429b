//! Device-to-device variation: the simulated device is drawn around the nominal design
//! that the firmware's tables come from.
//!
//! Three process quantities vary, each uniformly within its tolerance ([`Tolerances`]):
//! the in-plane over-etch (every width loses 2x it), Young's modulus, and the film
//! thickness (one draw for every out-of-plane thickness of the die: h_c, h_s, h_f). Both
//! parts of the device get the same draws (they sit on one die, tens of um apart). The
//! same draws change what the simulation derives from them: the comb drives' gaps widen
//! by 2x the extra over-etch and their fingers are as thick as the film (k ~ h / g), and
//! the moving mass goes with the thickness.
//!
//! Default tolerances and why: over-etch 0.1 +/- 0.03 um (SUMMiT V's nominal 0.1 um
//! per side varies by a few tens of nm across wafers); E 164 +/- 6 GPa (the measured
//! 155-170 GPa of Sandia polysilicon, docs/model.md); thickness +/- 0.15 um (a few
//! percent of a 4.5 um film). The paper device stays tristable over this whole box;
//! its center -> up threshold runs from ~30.5 uN (soft corner) to ~40 uN (stiff corner)
//! against 35.1 nominal, and the up -> center window moves with it.

use crate::rng::Rng;
use dttm_tables::design::Design;

/// Half-widths of the variation around the nominal design.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerances {
    /// Over-etch per side, um.
    pub over_etch_um: f64,
    /// Young's modulus, GPa.
    pub youngs_modulus_gpa: f64,
    /// Film thickness, um.
    pub thickness_um: f64,
}

impl Default for Tolerances {
    fn default() -> Self {
        Tolerances {
            over_etch_um: 0.03,
            youngs_modulus_gpa: 6.0,
            thickness_um: 0.15,
        }
    }
}

/// Which device to simulate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Variation {
    /// Exactly the nominal design.
    Nominal,
    /// Drawn uniformly within the tolerances from `seed`.
    Random {
        /// Tolerances.
        tolerances: Tolerances,
        /// Seed of the draw.
        seed: u64,
    },
    /// The corner where every quantity makes the device softer (most over-etch, lowest
    /// E, thinnest film): lowest thresholds.
    SoftCorner(Tolerances),
    /// The opposite corner: highest thresholds.
    StiffCorner(Tolerances),
    /// Exactly these deviations (a corner of the box, for instance).
    Fixed(Draw),
}

/// Deviations of one device from the nominal, each in [-1, 1] of its tolerance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Draw {
    /// Extra over-etch, um.
    pub d_over_etch_um: f64,
    /// Change of E, GPa.
    pub d_youngs_modulus_gpa: f64,
    /// Change of thickness, um.
    pub d_thickness_um: f64,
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

impl Variation {
    /// A short description for reports.
    pub fn describe(&self) -> String {
        match self {
            Variation::Nominal => "nominal".into(),
            Variation::Random {
                tolerances: t,
                seed,
            } => format!(
                "random within over-etch +/-{} um, E +/-{} GPa, thickness +/-{} um (seed {seed})",
                t.over_etch_um, t.youngs_modulus_gpa, t.thickness_um
            ),
            Variation::SoftCorner(t) => format!(
                "soft corner (over-etch +{} um, E -{} GPa, thickness -{} um)",
                t.over_etch_um, t.youngs_modulus_gpa, t.thickness_um
            ),
            Variation::StiffCorner(t) => format!(
                "stiff corner (over-etch -{} um, E +{} GPa, thickness +{} um)",
                t.over_etch_um, t.youngs_modulus_gpa, t.thickness_um
            ),
            Variation::Fixed(d) => format!(
                "over-etch {:+} um, E {:+} GPa, thickness {:+} um",
                d.d_over_etch_um, d.d_youngs_modulus_gpa, d.d_thickness_um
            ),
        }
    }

    /// The deviations of this variation.
    pub fn draw(&self) -> Draw {
        match *self {
            Variation::Nominal => Draw {
                d_over_etch_um: 0.0,
                d_youngs_modulus_gpa: 0.0,
                d_thickness_um: 0.0,
            },
            Variation::Random {
                tolerances: t,
                seed,
            } => {
                let mut r = Rng::fork(seed, 0xde71ce);
                Draw {
                    d_over_etch_um: t.over_etch_um * r.symmetric(),
                    d_youngs_modulus_gpa: t.youngs_modulus_gpa * r.symmetric(),
                    d_thickness_um: t.thickness_um * r.symmetric(),
                }
            }
            Variation::SoftCorner(t) => Draw {
                d_over_etch_um: t.over_etch_um,
                d_youngs_modulus_gpa: -t.youngs_modulus_gpa,
                d_thickness_um: -t.thickness_um,
            },
            Variation::StiffCorner(t) => Draw {
                d_over_etch_um: -t.over_etch_um,
                d_youngs_modulus_gpa: t.youngs_modulus_gpa,
                d_thickness_um: t.thickness_um,
            },
            Variation::Fixed(d) => d,
        }
    }

    /// The population robust tables are made for (`dttm-sim --robust`): the eight
    /// corners of the tolerance box, then `samples` devices drawn uniformly within it
    /// exactly as [`Variation::Random`] draws them, from seeds of their own stream of
    /// `seed` (so they are not the devices a run with small seeds simulates).
    pub fn population(tolerances: Tolerances, samples: usize, seed: u64) -> Vec<Variation> {
        let t = tolerances;
        let mut out = Vec::with_capacity(8 + samples);
        for corner in 0..8u8 {
            let sign = |bit: u8| if corner & bit != 0 { 1.0 } else { -1.0 };
            out.push(Variation::Fixed(Draw {
                d_over_etch_um: sign(1) * t.over_etch_um,
                d_youngs_modulus_gpa: sign(2) * t.youngs_modulus_gpa,
                d_thickness_um: sign(4) * t.thickness_um,
            }));
        }
        let mut seeds = Rng::fork(seed, 0x0b05_7000);
        for _ in 0..samples {
            out.push(Variation::Random {
                tolerances: t,
                seed: seeds.next_u64(),
            });
        }
        out
    }

    /// The simulated device made from `nominal`. Errs (naming the key) when the draw
    /// leaves a value the design refuses, such as a width etched away.
    pub fn apply(&self, nominal: &Design) -> Result<DeviceInstance, String> {
        let d = self.draw();
        let mut design = nominal.clone();
        design.over_etch_um += d.d_over_etch_um;
        design.youngs_modulus_gpa += d.d_youngs_modulus_gpa;
        // Drawn thicknesses: the film of the nominal design, thicker or thinner.
        let h_nominal = nominal.upper.hc_um;
        for g in [&mut design.upper, &mut design.lower] {
            g.hc_um += d.d_thickness_um;
            g.hs_um += d.d_thickness_um;
            g.hf_um += d.d_thickness_um;
        }
        if *self != Variation::Nominal {
            design.name = format!("{} ({})", nominal.name, self.describe());
        }
        design
            .validate()
            .map_err(|(key, why)| format!("the varied design is invalid: {key}: {why}"))?;
        let comb_gain = ((h_nominal + d.d_thickness_um) / h_nominal)
            * (COMB_GAP_UM / (COMB_GAP_UM + 2.0 * d.d_over_etch_um));
        Ok(DeviceInstance {
            design,
            draw: d,
            comb_gain,
            mass_scale: (h_nominal + d.d_thickness_um) / h_nominal,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_stay_within_tolerances_and_are_seeded() {
        let nominal = Design::paper_2009();
        let t = Tolerances::default();
        for seed in 0..50 {
            let v = Variation::Random {
                tolerances: t,
                seed,
            };
            let a = v.apply(&nominal).unwrap();
            assert_eq!(a, v.apply(&nominal).unwrap());
            assert!((a.design.over_etch_um - 0.1).abs() <= 0.03 + 1e-12);
            assert!((a.design.youngs_modulus_gpa - 164.0).abs() <= 6.0 + 1e-12);
            assert!((a.design.upper.hs_um - 4.5).abs() <= 0.15 + 1e-12);
            assert_eq!(a.design.upper.hs_um, a.design.lower.hs_um);
        }
        let a = Variation::Random {
            tolerances: t,
            seed: 1,
        }
        .apply(&nominal)
        .unwrap();
        let b = Variation::Random {
            tolerances: t,
            seed: 2,
        }
        .apply(&nominal)
        .unwrap();
        assert_ne!(a.draw, b.draw);
        assert_eq!(Variation::Nominal.apply(&nominal).unwrap().design, nominal);
    }

    #[test]
    fn corners_are_soft_and_stiff() {
        let nominal = Design::paper_2009();
        let t = Tolerances::default();
        let soft = Variation::SoftCorner(t).apply(&nominal).unwrap();
        let stiff = Variation::StiffCorner(t).apply(&nominal).unwrap();
        assert!(soft.comb_gain < 1.0 && stiff.comb_gain > 1.0);
        assert!((soft.design.over_etch_um - 0.13).abs() < 1e-12);
        assert!((stiff.design.youngs_modulus_gpa - 170.0).abs() < 1e-12);
        assert!(soft.mass_scale < 1.0);
    }

    #[test]
    fn an_impossible_draw_is_refused_by_name() {
        let t = Tolerances {
            over_etch_um: 0.5,
            ..Tolerances::default()
        };
        let e = Variation::SoftCorner(t)
            .apply(&Design::paper_2009())
            .unwrap_err();
        assert!(e.contains("upper.wc_um"), "{e}");
    }
}
