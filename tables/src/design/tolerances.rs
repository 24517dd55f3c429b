//! Process tolerances: how far each parameter of a design may stray from its nominal
//! value, as a design file's `[tolerances]` table or `dttm variation --tol` gives them.
//!
//! **What a tolerance means.** A tolerance `KEY = t` is the standard deviation of a
//! normal deviation of the parameter from its nominal value, truncated at
//! ±[`TRUNCATION_SD`] standard deviations (redrawn beyond), or, with
//! `distribution = "uniform"`, the half-width of a uniform deviation on [-t, +t]. Units
//! are the key's (`over_etch_um` in um, `youngs_modulus_gpa` in GPa, `theta1o_deg` in
//! degrees). A bare part key (`hc_um`) perturbs the upper and the lower part
//! *independently*; `upper.KEY` or `lower.KEY` perturbs one part only and, given beside a
//! bare key, overrides it for that part. The scalars take one draw per device.
//!
//! Promise: [`Tolerances::check`] accepts a set of tolerances only if every device they
//! can produce (each parameter alone at both extremes, and all widths at their narrowest
//! with the over-etch at its largest) is a valid design; the error names the tolerance
//! and the design key.
//!
//! **Drawing.** Device `index` under `seed` ([`sample_design`]) draws from its own
//! stream, [`crate::random::stream`]`(seed, index)`, one deviation per target of
//! [`Tolerances::targets`] in that order: the one draw of every tool (`dttm variation`,
//! `dttm table --robust`, the simulator's devices). The Monte Carlo that analyses the
//! draws is [`crate::explore::variation`].

use super::params::{Param, Parts, Scalar};
use super::{Design, PART_KEYS};

/// Where a normal deviation is truncated, in standard deviations.
pub const TRUNCATION_SD: f64 = 4.0;

/// The shape of every deviation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Distribution {
    /// Normal; the tolerance is the standard deviation (truncated at ±4 sd).
    Normal,
    /// Uniform on [-t, +t]; the tolerance is the half-width.
    Uniform,
}

impl Distribution {
    /// Parses `normal` or `uniform`.
    pub fn parse(s: &str) -> Option<Distribution> {
        match s {
            "normal" => Some(Distribution::Normal),
            "uniform" => Some(Distribution::Uniform),
            _ => None,
        }
    }

    /// `normal` or `uniform`.
    pub fn as_str(self) -> &'static str {
        match self {
            Distribution::Normal => "normal",
            Distribution::Uniform => "uniform",
        }
    }

    /// The largest deviation, in tolerances.
    pub fn extreme(self) -> f64 {
        match self {
            Distribution::Normal => TRUNCATION_SD,
            Distribution::Uniform => 1.0,
        }
    }

    /// What a tolerance means, in words.
    pub fn meaning(self) -> String {
        match self {
            Distribution::Normal => format!(
                "tolerances are standard deviations of normal deviations, truncated at \u{b1}{TRUNCATION_SD} sd"
            ),
            Distribution::Uniform => {
                "tolerances are half-widths of uniform deviations".to_string()
            }
        }
    }
}

/// One tolerance: a parameter and its standard deviation (or half-width).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerance {
    /// The parameter, as named (a bare part key means each part independently).
    pub param: Param,
    /// Standard deviation or half-width, in the parameter's unit.
    pub amount: f64,
}

/// A set of tolerances.
#[derive(Debug, Clone, PartialEq)]
pub struct Tolerances {
    /// The shape of the deviations.
    pub distribution: Distribution,
    /// The tolerances in the order given; a later one of the same name replaces an
    /// earlier one.
    pub items: Vec<Tolerance>,
}

impl Default for Tolerances {
    fn default() -> Self {
        Tolerances {
            distribution: Distribution::Normal,
            items: Vec::new(),
        }
    }
}

/// An error of a tolerance: the dotted key (`tolerances.over_etch_um`) and the reason.
pub type TolError = (String, String);

fn tol_key(name: &str) -> String {
    format!("tolerances.{name}")
}

impl Tolerances {
    /// Reads the `[tolerances]` table of a design file (values must be finite, not
    /// negative numbers; `distribution` is `"normal"` or `"uniform"`).
    pub fn from_table(t: &toml::Table) -> Result<Tolerances, TolError> {
        let mut out = Tolerances::default();
        let mut flat: Vec<(String, &toml::Value)> = Vec::new();
        for (k, v) in t {
            match v {
                toml::Value::Table(inner) if k != "distribution" => {
                    for (ik, iv) in inner {
                        flat.push((format!("{k}.{ik}"), iv));
                    }
                }
                v => flat.push((k.clone(), v)),
            }
        }
        for (name, v) in flat {
            if name == "distribution" {
                out.distribution = match v.as_str().and_then(Distribution::parse) {
                    Some(d) => d,
                    None => {
                        return Err((
                            tol_key(&name),
                            format!("must be \"normal\" or \"uniform\", found {v}"),
                        ))
                    }
                };
                continue;
            }
            let amount = match v {
                toml::Value::Float(f) => *f,
                toml::Value::Integer(i) => *i as f64,
                other => {
                    return Err((
                        tol_key(&name),
                        format!("must be a number, found {}", other.type_str()),
                    ))
                }
            };
            out.add(&name, amount)?;
        }
        Ok(out)
    }

    /// Adds (or replaces) the tolerance of parameter `name`.
    pub fn add(&mut self, name: &str, amount: f64) -> Result<(), TolError> {
        let param = Param::parse(name).map_err(|r| (tol_key(name), r))?;
        if !amount.is_finite() {
            return Err((tol_key(name), format!("must be finite, found {amount}")));
        }
        if amount < 0.0 {
            return Err((
                tol_key(name),
                format!(
                    "a tolerance must not be negative, found {amount} (it is a standard deviation or a half-width)"
                ),
            ));
        }
        self.items.retain(|t| t.param != param);
        self.items.push(Tolerance { param, amount });
        Ok(())
    }

    /// Parses and adds an option `KEY=VALUE` (`over_etch_um=0.02`).
    pub fn add_option(&mut self, s: &str) -> Result<(), TolError> {
        let Some((k, v)) = s.split_once('=') else {
            return Err((
                tol_key(s),
                format!("`{s}` is not KEY=VALUE (e.g. over_etch_um=0.02)"),
            ));
        };
        let amount: f64 = v
            .trim()
            .parse()
            .map_err(|_| (tol_key(k.trim()), format!("`{}` is not a number", v.trim())))?;
        self.add(k.trim(), amount)
    }

    /// The parameters actually drawn, each part separately, in a fixed order (scalars in
    /// the order of [`Scalar::ALL`], then the upper part's keys, then the lower part's, in file order), with their
    /// tolerance; a part-specific tolerance overrides a bare one.
    pub fn targets(&self) -> Vec<(Param, f64)> {
        let mut out = Vec::new();
        for s in Scalar::ALL {
            if let Some(t) = self.items.iter().find(|t| t.param == Param::Scalar(s)) {
                out.push((t.param, t.amount));
            }
        }
        for parts in [Parts::Upper, Parts::Lower] {
            for key in PART_KEYS {
                let specific = Param::Part { parts, key };
                let bare = Param::Part {
                    parts: Parts::Both,
                    key,
                };
                let t = self
                    .items
                    .iter()
                    .find(|t| t.param == specific)
                    .or_else(|| self.items.iter().find(|t| t.param == bare));
                if let Some(t) = t {
                    out.push((specific, t.amount));
                }
            }
        }
        out
    }

    /// Checks that every device the tolerances can produce is valid: each parameter
    /// alone at both extremes, and all widths at their narrowest with the over-etch at
    /// its largest. The error names the tolerance and the design key.
    pub fn check(&self, design: &Design) -> Result<(), TolError> {
        let k = self.distribution.extreme();
        let name_of = |p: &Param| -> String {
            // The name as the user gave it (bare or part-specific).
            self.items
                .iter()
                .find(|t| t.param == *p)
                .map(|t| t.param.to_string())
                .unwrap_or_else(|| match p {
                    Param::Part { key, .. } => key.to_string(),
                    p => p.to_string(),
                })
        };
        let targets = self.targets();
        for (p, t) in &targets {
            for sign in [-1.0, 1.0] {
                let v = p.get(design) + sign * k * t;
                if let Err((key, reason)) = p.with(design, v) {
                    return Err((
                        tol_key(&name_of(p)),
                        format!(
                            "a deviation of {}{} {} makes an invalid device ({key}: {reason})",
                            if sign < 0.0 { "-" } else { "+" },
                            k * t,
                            p.unit()
                        ),
                    ));
                }
            }
        }
        let mut worst = design.clone();
        let mut involved = Vec::new();
        for (p, t) in &targets {
            let narrow = match p {
                Param::Scalar(Scalar::OverEtchUm) => 1.0,
                Param::Part { key, .. } if matches!(*key, "wc_um" | "ws_um" | "wf_um") => -1.0,
                _ => continue,
            };
            p.set(&mut worst, p.get(design) + narrow * k * t);
            involved.push(name_of(p));
        }
        if let Err((key, reason)) = worst.validate() {
            involved.dedup();
            return Err((
                tol_key(involved.first().map(String::as_str).unwrap_or("")),
                format!(
                    "together ({}), the narrowest widths and the largest over-etch make an invalid device ({key}: {reason})",
                    involved.join(", ")
                ),
            ));
        }
        Ok(())
    }
}

/// The random stream of one Monte Carlo sample: [`crate::random::stream`]`(seed, index)`,
/// with the two deviations a tolerance can ask for.
#[derive(Debug, Clone)]
pub struct Rng(crate::random::Xoshiro256PlusPlus);

impl Rng {
    /// The stream of sample `index` under `seed`.
    pub fn for_sample(seed: u64, index: u64) -> Rng {
        Rng(crate::random::stream(seed, index))
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        use crate::random::Rng as _;
        self.0.next_u64()
    }

    /// Standard normal (rand_distr's ziggurat), redrawn beyond ±`limit`.
    pub fn normal_truncated(&mut self, limit: f64) -> f64 {
        crate::random::normal_truncated(&mut self.0, limit)
    }

    /// One deviation in tolerances: normal (truncated at ±[`TRUNCATION_SD`]) or uniform
    /// on [-1, 1).
    pub fn deviation(&mut self, d: Distribution) -> f64 {
        use crate::random::Distribution as _;
        match d {
            Distribution::Normal => self.normal_truncated(TRUNCATION_SD),
            Distribution::Uniform => {
                let u: f64 = crate::random::StandardUniform.sample(&mut self.0);
                2.0 * u - 1.0
            }
        }
    }
}

/// The design of sample `index`, and the values drawn.
pub fn sample_design(
    design: &Design,
    tolerances: &Tolerances,
    targets: &[(Param, f64)],
    seed: u64,
    index: usize,
) -> (Design, Vec<f64>) {
    let mut rng = Rng::for_sample(seed, index as u64);
    let mut d = design.clone();
    let mut values = Vec::with_capacity(targets.len());
    for (p, t) in targets {
        let z = rng.deviation(tolerances.distribution);
        let v = p.get(design) + t * z;
        p.set(&mut d, v);
        values.push(v);
    }
    (d, values)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tolerances_from_a_table_and_their_checks() {
        let t: toml::Table =
            "over_etch_um = 0.02\ntheta1o_deg = 0.05\n[upper]\ntheta1o_deg = 0.1\n"
                .parse()
                .unwrap();
        let tol = Tolerances::from_table(&t).unwrap();
        let targets = tol.targets();
        assert_eq!(targets.len(), 3);
        assert_eq!(
            targets[1],
            (Param::parse("upper.theta1o_deg").unwrap(), 0.1)
        );
        assert_eq!(
            targets[2],
            (Param::parse("lower.theta1o_deg").unwrap(), 0.05)
        );
        let d = Design::paper_2009();
        tol.check(&d).unwrap();
        let mut bad = Tolerances::default();
        assert_eq!(bad.add("hc_um", -1.0).unwrap_err().0, "tolerances.hc_um");
        bad.add("ws_um", 0.2).unwrap();
        let (key, reason) = bad.check(&d).unwrap_err();
        assert_eq!(key, "tolerances.ws_um");
        assert!(reason.contains("upper.ws_um"), "{reason}");
    }
}
