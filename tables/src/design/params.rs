//! Names for the design parameters that a study moves, and how they read and write a
//! [`Design`].
//!
//! A name is one of:
//! - a key of a part table, `upper.KEY` or `lower.KEY` (`upper.theta1o_deg`);
//! - a bare part key (`a_um`): both parts, which must then be equal (a symmetric design,
//!   or a `[lower]` that repeats the value);
//! - a scalar of the design: `youngs_modulus_gpa`, `over_etch_um`, `gamma`, `k_theta`
//!   (with or without their table, `material.youngs_modulus_gpa`);
//! - `film_thickness_um`, the thickness of the die's structural film: every out-of-plane
//!   thickness of both parts (`hc_um`, `hs_um`, `hf_um`) moves with it, by the same
//!   amount. Its value is the upper part's `hc_um`; it has no key of its own in a design
//!   file.
//!
//! Promise: [`Param::set`] on a mirrored design changes only the part named, and then
//! marks the design as no longer mirrored, so the other part keeps its values.

use super::{Design, PART_KEYS};
use std::fmt;

/// Which part(s) a part key applies to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Parts {
    /// Both parts at once.
    Both,
    /// The upper part A.
    Upper,
    /// The lower part B.
    Lower,
}

/// A scalar of the design file outside the part tables.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Scalar {
    /// `material.youngs_modulus_gpa`.
    YoungsModulusGpa,
    /// `process.over_etch_um`.
    OverEtchUm,
    /// `model.gamma`.
    Gamma,
    /// `model.k_theta`.
    KTheta,
    /// The film's thickness: every `hc_um`, `hs_um`, `hf_um` of both parts at once.
    FilmThicknessUm,
}

/// The part keys that are the film's thickness ([`Scalar::FilmThicknessUm`]).
pub const FILM_THICKNESS_KEYS: [&str; 3] = ["hc_um", "hs_um", "hf_um"];

impl Scalar {
    /// Every scalar, in the order studies draw them.
    pub const ALL: [Scalar; 5] = [
        Scalar::YoungsModulusGpa,
        Scalar::OverEtchUm,
        Scalar::Gamma,
        Scalar::KTheta,
        Scalar::FilmThicknessUm,
    ];

    /// The key without its table.
    pub fn key(self) -> &'static str {
        match self {
            Scalar::YoungsModulusGpa => "youngs_modulus_gpa",
            Scalar::OverEtchUm => "over_etch_um",
            Scalar::Gamma => "gamma",
            Scalar::KTheta => "k_theta",
            Scalar::FilmThicknessUm => "film_thickness_um",
        }
    }

    /// The dotted key of the design file (the film's thickness, which has none, is named
    /// as itself).
    pub fn dotted(self) -> &'static str {
        match self {
            Scalar::YoungsModulusGpa => "material.youngs_modulus_gpa",
            Scalar::OverEtchUm => "process.over_etch_um",
            Scalar::Gamma => "model.gamma",
            Scalar::KTheta => "model.k_theta",
            Scalar::FilmThicknessUm => "film_thickness_um",
        }
    }
}

/// One parameter of a design.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Param {
    /// A scalar of the design.
    Scalar(Scalar),
    /// A key of [`PART_KEYS`] in one or both parts.
    Part {
        /// Which parts.
        parts: Parts,
        /// The key, one of [`PART_KEYS`].
        key: &'static str,
    },
}

impl fmt::Display for Param {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Param::Scalar(s) => f.write_str(s.key()),
            Param::Part {
                parts: Parts::Both,
                key,
            } => f.write_str(key),
            Param::Part {
                parts: Parts::Upper,
                key,
            } => write!(f, "upper.{key}"),
            Param::Part {
                parts: Parts::Lower,
                key,
            } => write!(f, "lower.{key}"),
        }
    }
}

/// Every name [`Param::parse`] accepts, for messages.
pub fn known_names() -> String {
    let mut v: Vec<String> = Scalar::ALL.iter().map(|s| s.key().to_string()).collect();
    v.extend(PART_KEYS.iter().map(|k| format!("[upper.|lower.]{k}")));
    v.join(", ")
}

impl Param {
    /// Parses a name (see the module docs).
    pub fn parse(name: &str) -> Result<Param, String> {
        let name = name.trim();
        for s in Scalar::ALL {
            if name == s.key() || name == s.dotted() {
                return Ok(Param::Scalar(s));
            }
        }
        let (parts, key) = match name.split_once('.') {
            Some(("upper", k)) => (Parts::Upper, k),
            Some(("lower", k)) => (Parts::Lower, k),
            Some(_) => {
                return Err(format!(
                    "unknown parameter `{name}`; known: {}",
                    known_names()
                ))
            }
            None => (Parts::Both, name),
        };
        match PART_KEYS.iter().find(|k| **k == key) {
            Some(k) => Ok(Param::Part { parts, key: k }),
            None => Err(format!(
                "unknown parameter `{name}`; known: {}",
                known_names()
            )),
        }
    }

    /// The dotted key of the design file that names this parameter in errors
    /// (`upper.a_um` for a bare part key).
    pub fn dotted(&self) -> String {
        match self {
            Param::Scalar(s) => s.dotted().to_string(),
            Param::Part {
                parts: Parts::Lower,
                key,
            } => format!("lower.{key}"),
            Param::Part { key, .. } => format!("upper.{key}"),
        }
    }

    /// The unit, from the key's suffix.
    pub fn unit(&self) -> &'static str {
        let key = match self {
            Param::Scalar(s) => s.key(),
            Param::Part { key, .. } => key,
        };
        if key.ends_with("_um") {
            "um"
        } else if key.ends_with("_deg") {
            "deg"
        } else if key.ends_with("_gpa") {
            "GPa"
        } else {
            ""
        }
    }

    /// Whether the design can take this parameter: a bare part key needs both parts equal.
    pub fn applies_to(&self, design: &Design) -> Result<(), String> {
        if let Param::Part {
            parts: Parts::Both,
            key,
        } = self
        {
            let (u, l) = (
                design.upper.get(key).expect("known key"),
                design.lower.get(key).expect("known key"),
            );
            if !design.lower_is_mirror && u != l {
                return Err(format!(
                    "design \"{}\" has upper.{key} = {u} and lower.{key} = {l}: name the part \
                     (upper.{key} or lower.{key})",
                    design.name
                ));
            }
        }
        Ok(())
    }

    /// The parameter's value (the upper part's for a bare part key).
    pub fn get(&self, design: &Design) -> f64 {
        match *self {
            Param::Scalar(Scalar::YoungsModulusGpa) => design.youngs_modulus_gpa,
            Param::Scalar(Scalar::OverEtchUm) => design.over_etch_um,
            Param::Scalar(Scalar::Gamma) => design.gamma,
            Param::Scalar(Scalar::KTheta) => design.k_theta,
            Param::Scalar(Scalar::FilmThicknessUm) => design.upper.hc_um,
            Param::Part {
                parts: Parts::Lower,
                key,
            } => design.lower.get(key).expect("known key"),
            Param::Part { key, .. } => design.upper.get(key).expect("known key"),
        }
    }

    /// Sets the parameter (not validated: call [`Design::validate`] after).
    pub fn set(&self, design: &mut Design, v: f64) {
        match *self {
            Param::Scalar(Scalar::YoungsModulusGpa) => design.youngs_modulus_gpa = v,
            Param::Scalar(Scalar::OverEtchUm) => design.over_etch_um = v,
            Param::Scalar(Scalar::Gamma) => design.gamma = v,
            Param::Scalar(Scalar::KTheta) => design.k_theta = v,
            Param::Scalar(Scalar::FilmThicknessUm) => {
                let shift = v - design.upper.hc_um;
                for g in [&mut design.upper, &mut design.lower] {
                    for key in FILM_THICKNESS_KEYS {
                        *g.get_mut(key).expect("known key") += shift;
                    }
                }
            }
            Param::Part { parts, key } => {
                if parts != Parts::Lower {
                    *design.upper.get_mut(key).expect("known key") = v;
                }
                if parts != Parts::Upper {
                    *design.lower.get_mut(key).expect("known key") = v;
                }
                if parts != Parts::Both && design.upper != design.lower {
                    design.lower_is_mirror = false;
                }
            }
        }
    }

    /// The design with this parameter at `v`, validated; the error names the key.
    pub fn with(&self, design: &Design, v: f64) -> Result<Design, (String, String)> {
        let mut d = design.clone();
        self.set(&mut d, v);
        d.validate()?;
        Ok(d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_and_print_back() {
        for name in [
            "upper.theta1o_deg",
            "lower.a_um",
            "a_um",
            "youngs_modulus_gpa",
            "over_etch_um",
        ] {
            assert_eq!(Param::parse(name).unwrap().to_string(), name);
        }
        assert_eq!(
            Param::parse("process.over_etch_um").unwrap(),
            Param::Scalar(Scalar::OverEtchUm)
        );
        assert!(Param::parse("upper.foo").unwrap_err().contains("foo"));
        assert!(Param::parse("middle.a_um").is_err());
        assert_eq!(
            Param::parse("film_thickness_um").unwrap(),
            Param::Scalar(Scalar::FilmThicknessUm)
        );
    }

    #[test]
    fn the_film_thickness_moves_every_thickness_of_both_parts() {
        let d = Design::paper_2009();
        let p = Param::Scalar(Scalar::FilmThicknessUm);
        assert_eq!(p.get(&d), d.upper.hc_um);
        let e = p.with(&d, d.upper.hc_um + 0.15).unwrap();
        for (g, n) in [(&e.upper, &d.upper), (&e.lower, &d.lower)] {
            assert!((g.hc_um - n.hc_um - 0.15).abs() < 1e-12);
            assert!((g.hs_um - n.hs_um - 0.15).abs() < 1e-12);
            assert!((g.hf_um - n.hf_um - 0.15).abs() < 1e-12);
            assert_eq!(g.wc_um, n.wc_um);
        }
        assert!(e.lower_is_mirror);
    }

    #[test]
    fn setting_one_part_breaks_the_mirror() {
        let d = Design::paper_2009();
        let p = Param::parse("upper.a_um").unwrap();
        let e = p.with(&d, 7.0).unwrap();
        assert!(!e.lower_is_mirror);
        assert_eq!((e.upper.a_um, e.lower.a_um), (7.0, 5.0));
        let both = Param::parse("a_um").unwrap();
        let f = both.with(&d, 7.0).unwrap();
        assert!(f.lower_is_mirror && f.lower.a_um == 7.0);
        assert!(both.applies_to(&e).is_err());
        let (key, _) = both.with(&d, -1.0).unwrap_err();
        assert_eq!(key, "upper.a_um");
    }
}
