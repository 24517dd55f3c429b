//! Design files: the TOML description of a DTTM (DESIGN.md section 5).
//!
//! A [`Design`] is always valid once constructed: every length is positive and finite,
//! every angle finite, the over-etch leaves every width positive. Reading a file either
//! yields such a design or a [`DesignError`] that names the file and the key at fault.
//! Nothing is ever written by this module.

use std::fmt;
use std::path::{Path, PathBuf};

/// Drawn geometry of one part (upper or lower) of the half model, as in the design file.
///
/// Lengths in micrometres, angles in degrees. For the lower part the values are given in
/// its own mirrored frame: the same numbers as the upper part describe a symmetric device
/// (so `theta1o_deg` of `[lower]` is `-theta5o`, `theta2o_deg` is `-theta6o`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PartGeometry {
    /// Long segment length L_c.
    pub lc_um: f64,
    /// Long segment drawn in-plane width w_c.
    pub wc_um: f64,
    /// Long segment out-of-plane thickness h_c.
    pub hc_um: f64,
    /// Long segment as-fabricated angle theta_1o.
    pub theta1o_deg: f64,
    /// Short segment length L_s.
    pub ls_um: f64,
    /// Short segment drawn width w_s.
    pub ws_um: f64,
    /// Short segment thickness h_s.
    pub hs_um: f64,
    /// Short segment as-fabricated angle theta_2o.
    pub theta2o_deg: f64,
    /// Horizontal offset L_m between the segments' frame ends.
    pub lm_um: f64,
    /// Vertical offset L_n between the segments' frame ends.
    pub ln_um: f64,
    /// Frame arm length a.
    pub a_um: f64,
    /// Frame member length b.
    pub b_um: f64,
    /// Frame drawn width w_f.
    pub wf_um: f64,
    /// Frame thickness h_f.
    pub hf_um: f64,
}

/// The keys of a `[upper]` or `[lower]` table, in file order.
pub const PART_KEYS: [&str; 14] = [
    "lc_um",
    "wc_um",
    "hc_um",
    "theta1o_deg",
    "ls_um",
    "ws_um",
    "hs_um",
    "theta2o_deg",
    "lm_um",
    "ln_um",
    "a_um",
    "b_um",
    "wf_um",
    "hf_um",
];

impl PartGeometry {
    /// The value of a key of [`PART_KEYS`].
    pub fn get(&self, key: &str) -> Option<f64> {
        Some(match key {
            "lc_um" => self.lc_um,
            "wc_um" => self.wc_um,
            "hc_um" => self.hc_um,
            "theta1o_deg" => self.theta1o_deg,
            "ls_um" => self.ls_um,
            "ws_um" => self.ws_um,
            "hs_um" => self.hs_um,
            "theta2o_deg" => self.theta2o_deg,
            "lm_um" => self.lm_um,
            "ln_um" => self.ln_um,
            "a_um" => self.a_um,
            "b_um" => self.b_um,
            "wf_um" => self.wf_um,
            "hf_um" => self.hf_um,
            _ => return None,
        })
    }

    /// A mutable reference to the value of a key of [`PART_KEYS`].
    pub fn get_mut(&mut self, key: &str) -> Option<&mut f64> {
        Some(match key {
            "lc_um" => &mut self.lc_um,
            "wc_um" => &mut self.wc_um,
            "hc_um" => &mut self.hc_um,
            "theta1o_deg" => &mut self.theta1o_deg,
            "ls_um" => &mut self.ls_um,
            "ws_um" => &mut self.ws_um,
            "hs_um" => &mut self.hs_um,
            "theta2o_deg" => &mut self.theta2o_deg,
            "lm_um" => &mut self.lm_um,
            "ln_um" => &mut self.ln_um,
            "a_um" => &mut self.a_um,
            "b_um" => &mut self.b_um,
            "wf_um" => &mut self.wf_um,
            "hf_um" => &mut self.hf_um,
            _ => return None,
        })
    }

    fn is_width(key: &str) -> bool {
        matches!(key, "wc_um" | "ws_um" | "wf_um")
    }

    fn is_angle(key: &str) -> bool {
        key.ends_with("_deg")
    }

    /// Whether a key may be zero or negative (the angles and the offset L_n).
    fn may_be_signed(key: &str) -> bool {
        Self::is_angle(key) || key == "ln_um"
    }
}

/// Which model computes a design's force curve: `[model] kind` in a design file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum ModelKind {
    /// The paper's pseudo-rigid-body model ([`crate::model`]), the default.
    #[default]
    Prbm,
    /// The co-rotational beam model ([`crate::beam`]).
    Beam,
}

impl ModelKind {
    /// Both, the paper's first.
    pub const ALL: [ModelKind; 2] = [ModelKind::Prbm, ModelKind::Beam];

    /// `"prbm"` or `"beam"`, as in design files and on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            ModelKind::Prbm => "prbm",
            ModelKind::Beam => "beam",
        }
    }

    /// Parses `prbm` or `beam`.
    pub fn parse(s: &str) -> Option<ModelKind> {
        match s {
            "prbm" => Some(ModelKind::Prbm),
            "beam" => Some(ModelKind::Beam),
            _ => None,
        }
    }

    /// A person's name for it.
    pub fn describe(self) -> &'static str {
        match self {
            ModelKind::Prbm => "pseudo-rigid-body model (the paper's)",
            ModelKind::Beam => "co-rotational beam model",
        }
    }
}

impl fmt::Display for ModelKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A complete, validated device description.
#[derive(Debug, Clone, PartialEq)]
pub struct Design {
    /// The design's name (`name` in the file).
    pub name: String,
    /// Young's modulus in GPa.
    pub youngs_modulus_gpa: f64,
    /// Characteristic radius factor gamma of the PRBM.
    pub gamma: f64,
    /// Torsional stiffness coefficient K_Theta of the PRBM.
    pub k_theta: f64,
    /// The model the tools use unless told otherwise (`[model] kind`, default PRBM).
    pub model_kind: ModelKind,
    /// In-plane over-etch removed from each side of every width, um.
    pub over_etch_um: f64,
    /// The upper part A.
    pub upper: PartGeometry,
    /// The lower part B in its mirrored frame.
    pub lower: PartGeometry,
    /// True when the file had no `[lower]`: the lower part is the mirror of the upper.
    pub lower_is_mirror: bool,
    /// The moving structure's mass and damping (`[dynamics]`); `None` when the file
    /// gives none (the dynamics are then unknown). Not part of the fingerprint: they do
    /// not change the force-deflection curve.
    pub dynamics: Option<DynamicsSpec>,
}

/// The design file's `[dynamics]`: what the shuttle's motion needs beyond its force curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DynamicsSpec {
    /// Moving mass (shuttle, beams, comb fingers), ng.
    pub mass_ng: f64,
    /// How the file gives the damping.
    pub damping: Damping,
}

/// Viscous damping, as a design file may give it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Damping {
    /// A damping coefficient c (`damping_un_us_per_um`), uN us/um (1e-6 N s/m).
    Coefficient(f64),
    /// The quality factor of small oscillations about the center state
    /// (`quality_factor`): c = sqrt(k_center m) / Q.
    QualityFactor(f64),
}

/// The paper's device as shipped in `designs/paper-2009.toml` (compiled in, so that the
/// tool works with no file at hand).
pub const PAPER_2009_TOML: &str = include_str!("../../designs/paper-2009.toml");

/// Why a design file was refused.
#[derive(Debug, Clone, PartialEq)]
pub struct DesignError {
    /// The file (or `<built-in>`), as given.
    pub file: PathBuf,
    /// The key at fault, dotted (`upper.lc_um`), or empty for the file as a whole.
    pub key: String,
    /// What is wrong.
    pub reason: String,
}

impl fmt::Display for DesignError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.key.is_empty() {
            write!(f, "{}: {}", self.file.display(), self.reason)
        } else {
            write!(
                f,
                "{}: key `{}`: {}",
                self.file.display(),
                self.key,
                self.reason
            )
        }
    }
}

impl std::error::Error for DesignError {}

impl Design {
    /// The paper's device (Chen, Wilcox & Howell 2009), with the documented choices for
    /// the values the paper does not give.
    pub fn paper_2009() -> Design {
        Design::from_toml_str(PAPER_2009_TOML, Path::new("<built-in paper-2009>"))
            .expect("the built-in paper design is valid")
    }

    /// Reads and validates a design file.
    pub fn from_file(path: &Path) -> Result<Design, DesignError> {
        let text = std::fs::read_to_string(path).map_err(|e| DesignError {
            file: path.to_path_buf(),
            key: String::new(),
            reason: format!("cannot read the file: {e}"),
        })?;
        Design::from_toml_str(&text, path)
    }

    /// Parses and validates a design from TOML text; `file` names it in errors.
    pub fn from_toml_str(text: &str, file: &Path) -> Result<Design, DesignError> {
        let err = |key: &str, reason: String| DesignError {
            file: file.to_path_buf(),
            key: key.to_string(),
            reason,
        };
        let root: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| err("", format!("not valid TOML: {}", e.message())))?;

        // `tolerances` is read by `dttm variation` (explore::variation), checked here.
        const SECTIONS: [&str; 8] = [
            "name",
            "material",
            "model",
            "process",
            "upper",
            "lower",
            "tolerances",
            "dynamics",
        ];
        for key in root.keys() {
            if !SECTIONS.contains(&key.as_str()) {
                return Err(err(key, "unknown key".into()));
            }
        }
        let name = match root.get("name") {
            None => return Err(err("name", "missing key".into())),
            Some(toml::Value::String(s)) if !s.trim().is_empty() => s.clone(),
            Some(_) => return Err(err("name", "must be a non-empty string".into())),
        };
        let section = |name: &str, required: bool| -> Result<Option<&toml::Table>, DesignError> {
            match root.get(name) {
                None if required => Err(err(name, "missing table".into())),
                None => Ok(None),
                Some(toml::Value::Table(t)) => Ok(Some(t)),
                Some(_) => Err(err(name, "must be a table".into())),
            }
        };
        let number = |table: &toml::Table, sect: &str, key: &str| -> Result<f64, DesignError> {
            let dotted = format!("{sect}.{key}");
            let v = match table.get(key) {
                None => return Err(err(&dotted, "missing key".into())),
                Some(toml::Value::Float(f)) => *f,
                Some(toml::Value::Integer(i)) => *i as f64,
                Some(other) => {
                    return Err(err(
                        &dotted,
                        format!("must be a number, found {}", other.type_str()),
                    ))
                }
            };
            if !v.is_finite() {
                return Err(err(&dotted, format!("must be finite, found {v}")));
            }
            Ok(v)
        };
        let only_keys = |table: &toml::Table, sect: &str, keys: &[&str]| {
            for key in table.keys() {
                if !keys.contains(&key.as_str()) {
                    return Err(err(&format!("{sect}.{key}"), "unknown key".into()));
                }
            }
            Ok(())
        };

        let material = section("material", true)?.expect("required");
        only_keys(material, "material", &["youngs_modulus_gpa"])?;
        let youngs_modulus_gpa = number(material, "material", "youngs_modulus_gpa")?;
        if youngs_modulus_gpa <= 0.0 {
            return Err(err(
                "material.youngs_modulus_gpa",
                format!("must be positive, found {youngs_modulus_gpa}"),
            ));
        }
        let model = section("model", true)?.expect("required");
        only_keys(model, "model", &["gamma", "k_theta", "kind"])?;
        let model_kind = match model.get("kind") {
            None => ModelKind::Prbm,
            Some(toml::Value::String(s)) => ModelKind::parse(s).ok_or_else(|| {
                err(
                    "model.kind",
                    format!("must be \"prbm\" or \"beam\", found {s:?}"),
                )
            })?,
            Some(other) => {
                return Err(err(
                    "model.kind",
                    format!("must be \"prbm\" or \"beam\", found {}", other.type_str()),
                ))
            }
        };
        let gamma = number(model, "model", "gamma")?;
        if !(gamma > 0.0 && gamma < 1.0) {
            return Err(err(
                "model.gamma",
                format!("must lie strictly between 0 and 1, found {gamma}"),
            ));
        }
        let k_theta = number(model, "model", "k_theta")?;
        if k_theta <= 0.0 {
            return Err(err(
                "model.k_theta",
                format!("must be positive, found {k_theta}"),
            ));
        }
        let process = section("process", true)?.expect("required");
        only_keys(process, "process", &["over_etch_um"])?;
        let over_etch_um = number(process, "process", "over_etch_um")?;
        if over_etch_um < 0.0 {
            return Err(err(
                "process.over_etch_um",
                format!("must not be negative, found {over_etch_um}"),
            ));
        }

        let part = |sect: &str, table: &toml::Table| -> Result<PartGeometry, DesignError> {
            only_keys(table, sect, &PART_KEYS)?;
            let mut g = PartGeometry {
                lc_um: 0.0,
                wc_um: 0.0,
                hc_um: 0.0,
                theta1o_deg: 0.0,
                ls_um: 0.0,
                ws_um: 0.0,
                hs_um: 0.0,
                theta2o_deg: 0.0,
                lm_um: 0.0,
                ln_um: 0.0,
                a_um: 0.0,
                b_um: 0.0,
                wf_um: 0.0,
                hf_um: 0.0,
            };
            for key in PART_KEYS {
                let v = number(table, sect, key)?;
                *g.get_mut(key).expect("known key") = v;
            }
            Ok(g)
        };
        let upper = part("upper", section("upper", true)?.expect("required"))?;
        let (lower, lower_is_mirror) = match section("lower", false)? {
            Some(t) => (part("lower", t)?, false),
            None => (upper, true),
        };
        let dynamics =
            match section("dynamics", false)? {
                None => None,
                Some(t) => {
                    only_keys(t, "dynamics", &DYNAMICS_KEYS)?;
                    let mass_ng = number(t, "dynamics", "mass_ng")?;
                    let damping = match (
                    t.contains_key("quality_factor"),
                    t.contains_key("damping_un_us_per_um"),
                ) {
                    (true, false) => {
                        Damping::QualityFactor(number(t, "dynamics", "quality_factor")?)
                    }
                    (false, true) => {
                        Damping::Coefficient(number(t, "dynamics", "damping_un_us_per_um")?)
                    }
                    (true, true) => return Err(err(
                        "dynamics",
                        "both quality_factor and damping_un_us_per_um are given: give exactly one"
                            .into(),
                    )),
                    (false, false) => return Err(err(
                        "dynamics",
                        "missing key: give quality_factor (Q of small oscillations about the \
                         center state) or damping_un_us_per_um"
                            .into(),
                    )),
                };
                    let spec = DynamicsSpec { mass_ng, damping };
                    spec.validate().map_err(|(key, reason)| err(&key, reason))?;
                    Some(spec)
                }
            };
        let design = Design {
            name,
            youngs_modulus_gpa,
            gamma,
            k_theta,
            model_kind,
            over_etch_um,
            upper,
            lower,
            lower_is_mirror,
            dynamics,
        };
        design
            .validate()
            .map_err(|(key, reason)| err(&key, reason))?;
        if let Some(t) = section("tolerances", false)? {
            crate::explore::variation::Tolerances::from_table(t)
                .and_then(|tol| tol.check(&design))
                .map_err(|(key, reason)| err(&key, reason))?;
        }
        Ok(design)
    }

    /// Checks the ranges of every value; on failure returns the dotted key and the reason.
    ///
    /// Called by the parser; call it again after changing a design's fields by hand.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let scalars = [
            ("material.youngs_modulus_gpa", self.youngs_modulus_gpa, true),
            ("model.gamma", self.gamma, true),
            ("model.k_theta", self.k_theta, true),
            ("process.over_etch_um", self.over_etch_um, false),
        ];
        for (key, v, positive) in scalars {
            if !v.is_finite() {
                return Err((key.into(), format!("must be finite, found {v}")));
            }
            if (positive && v <= 0.0) || v < 0.0 {
                return Err((key.into(), format!("must be positive, found {v}")));
            }
        }
        if self.gamma >= 1.0 {
            return Err((
                "model.gamma".into(),
                format!("must lie strictly between 0 and 1, found {}", self.gamma),
            ));
        }
        if let Some(d) = &self.dynamics {
            d.validate()?;
        }
        for (sect, g) in [("upper", &self.upper), ("lower", &self.lower)] {
            for key in PART_KEYS {
                let v = g.get(key).expect("known key");
                let dotted = format!("{sect}.{key}");
                if !v.is_finite() {
                    return Err((dotted, format!("must be finite, found {v}")));
                }
                if PartGeometry::is_angle(key) && v.abs() >= 45.0 {
                    return Err((
                        dotted,
                        format!("must lie strictly between -45 and 45 degrees, found {v}"),
                    ));
                }
                if !PartGeometry::may_be_signed(key) && v <= 0.0 {
                    return Err((dotted, format!("a length must be positive, found {v}")));
                }
                if PartGeometry::is_width(key) && v - 2.0 * self.over_etch_um <= 0.0 {
                    return Err((
                        dotted,
                        format!(
                            "width {v} um leaves nothing after an over-etch of {} um per side",
                            self.over_etch_um
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    /// A 64-bit FNV-1a fingerprint of every parameter that enters the model (not the
    /// name), so that firmware can tell which device a table belongs to.
    pub fn fingerprint(&self) -> u64 {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let mut eat = |v: f64| {
            for b in v.to_bits().to_le_bytes() {
                h ^= u64::from(b);
                h = h.wrapping_mul(0x0100_0000_01b3);
            }
        };
        eat(self.youngs_modulus_gpa);
        eat(self.gamma);
        eat(self.k_theta);
        eat(self.over_etch_um);
        for g in [&self.upper, &self.lower] {
            for key in PART_KEYS {
                eat(g.get(key).expect("known key"));
            }
        }
        h
    }

    /// The design as TOML text in the file format (a `[lower]` table only when the lower
    /// part is not the mirror of the upper one).
    pub fn to_toml(&self) -> String {
        let mut s = format!(
            "name = {:?}\n\n[material]\nyoungs_modulus_gpa = {:?}\n\n[model]\ngamma = {:?}\nk_theta = {:?}\n\n[process]\nover_etch_um = {:?}\n",
            self.name, self.youngs_modulus_gpa, self.gamma, self.k_theta, self.over_etch_um
        );
        if self.model_kind != ModelKind::Prbm {
            let at = s.find("\n\n[process]").expect("written above");
            s.insert_str(at, &format!("\nkind = {:?}", self.model_kind.as_str()));
        }
        let mut part = |sect: &str, g: &PartGeometry| {
            s.push_str(&format!("\n[{sect}]\n"));
            for key in PART_KEYS {
                s.push_str(&format!("{key} = {:?}\n", g.get(key).expect("known key")));
            }
        };
        part("upper", &self.upper);
        if !self.lower_is_mirror {
            part("lower", &self.lower);
        }
        if let Some(d) = &self.dynamics {
            s.push_str(&format!("\n[dynamics]\nmass_ng = {:?}\n", d.mass_ng));
            match d.damping {
                Damping::Coefficient(c) => s.push_str(&format!("damping_un_us_per_um = {c:?}\n")),
                Damping::QualityFactor(q) => s.push_str(&format!("quality_factor = {q:?}\n")),
            }
        }
        s
    }
}

/// The keys of `[dynamics]`: `mass_ng` and exactly one of the two damping keys.
pub const DYNAMICS_KEYS: [&str; 3] = ["mass_ng", "quality_factor", "damping_un_us_per_um"];

impl DynamicsSpec {
    /// Checks that every value is positive and finite; on failure returns the dotted key
    /// and the reason.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let (damping_key, damping) = match self.damping {
            Damping::Coefficient(c) => ("dynamics.damping_un_us_per_um", c),
            Damping::QualityFactor(q) => ("dynamics.quality_factor", q),
        };
        for (key, v) in [("dynamics.mass_ng", self.mass_ng), (damping_key, damping)] {
            if !v.is_finite() {
                return Err((key.into(), format!("must be finite, found {v}")));
            }
            if v <= 0.0 {
                return Err((key.into(), format!("must be positive, found {v}")));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_design_parses() {
        let d = Design::paper_2009();
        assert_eq!(d.name, "paper-2009");
        assert!(d.lower_is_mirror);
        assert_eq!(d.upper.lc_um, 247.0);
    }

    #[test]
    fn round_trip_through_toml() {
        let mut d = Design::paper_2009();
        d.lower.a_um = 7.0;
        d.lower_is_mirror = false;
        d.model_kind = ModelKind::Beam;
        let back = Design::from_toml_str(&d.to_toml(), Path::new("x.toml")).unwrap();
        assert_eq!(back, d);
        assert_ne!(back.fingerprint(), Design::paper_2009().fingerprint());
    }

    fn refused(text: &str) -> DesignError {
        Design::from_toml_str(text, Path::new("bad.toml")).unwrap_err()
    }

    #[test]
    fn refuses_missing_negative_unknown_and_nonfinite() {
        let good = PAPER_2009_TOML;
        let e = refused(&good.replace("lc_um = 247.0", ""));
        assert_eq!(e.key, "upper.lc_um");
        assert!(e.to_string().contains("bad.toml"), "{e}");
        let e = refused(&good.replace("ls_um = 19.3", "ls_um = -19.3"));
        assert_eq!(e.key, "upper.ls_um");
        let e = refused(&good.replace("ls_um = 19.3", "ls_um = 19.3\nfoo_um = 1.0"));
        assert_eq!(e.key, "upper.foo_um");
        let e = refused(&good.replace("ls_um = 19.3", "ls_um = nan"));
        assert_eq!(e.key, "upper.ls_um");
        let e = refused(&good.replace("ws_um = 1.0", "ws_um = 0.2"));
        assert_eq!(e.key, "upper.ws_um");
        let e = refused(&good.replace("youngs_modulus_gpa = 164.0", "youngs_modulus_gpa = inf"));
        assert_eq!(e.key, "material.youngs_modulus_gpa");
        let e = refused(&good.replace("k_theta = 1.45", "k_theta = 1.45\nkind = \"fem\""));
        assert_eq!(e.key, "model.kind");
        assert!(e.to_string().contains("\"fem\""), "{e}");
        let e = refused("name = \"x\"\n");
        assert_eq!(e.key, "material");
    }

    #[test]
    fn dynamics_are_read_and_written_back_outside_the_fingerprint() {
        let d = Design::paper_2009();
        assert_eq!(
            d.dynamics,
            Some(DynamicsSpec {
                mass_ng: 20.0,
                damping: Damping::Coefficient(0.45),
            })
        );
        // The README's fingerprint of the paper's device: the dynamics do not enter it.
        assert_eq!(format!("{:016x}", d.fingerprint()), "5439427cd595b218");
        let mut q = d.clone();
        q.dynamics = Some(DynamicsSpec {
            mass_ng: 35.5,
            damping: Damping::QualityFactor(12.0),
        });
        assert_eq!(q.fingerprint(), d.fingerprint());
        for design in [d.clone(), q] {
            let back = Design::from_toml_str(&design.to_toml(), Path::new("x.toml")).unwrap();
            assert_eq!(back, design);
        }
        let mut none = d;
        none.dynamics = None;
        let text = none.to_toml();
        assert!(!text.contains("[dynamics]"), "{text}");
        assert_eq!(
            Design::from_toml_str(&text, Path::new("x.toml")).unwrap(),
            none
        );
    }

    #[test]
    fn dynamics_refusals_name_the_key() {
        let good = PAPER_2009_TOML;
        let c = "damping_un_us_per_um = 0.45";
        let cases = [
            (good.replace(c, ""), "dynamics", "missing key"),
            (
                good.replace(c, &format!("{c}\nquality_factor = 16.0")),
                "dynamics",
                "exactly one",
            ),
            (
                good.replace("mass_ng = 20.0", ""),
                "dynamics.mass_ng",
                "missing key",
            ),
            (
                good.replace("mass_ng = 20.0", "mass_ng = 0.0"),
                "dynamics.mass_ng",
                "positive",
            ),
            (
                good.replace("mass_ng = 20.0", "mass_ng = -3"),
                "dynamics.mass_ng",
                "positive",
            ),
            (
                good.replace("mass_ng = 20.0", "mass_ng = inf"),
                "dynamics.mass_ng",
                "finite",
            ),
            (
                good.replace("mass_ng = 20.0", "mass_ng = \"heavy\""),
                "dynamics.mass_ng",
                "number",
            ),
            (
                good.replace(c, "damping_un_us_per_um = nan"),
                "dynamics.damping_un_us_per_um",
                "finite",
            ),
            (
                good.replace(c, "damping_un_us_per_um = 0"),
                "dynamics.damping_un_us_per_um",
                "positive",
            ),
            (
                good.replace(c, "quality_factor = -16"),
                "dynamics.quality_factor",
                "positive",
            ),
            (
                good.replace(c, "quality_fator = 16"),
                "dynamics.quality_fator",
                "unknown key",
            ),
            (
                good.replace("[dynamics]", "dynamics = 3\n[nothing]"),
                "nothing",
                "unknown key",
            ),
        ];
        for (text, key, why) in cases {
            let e = refused(&text);
            assert_eq!(e.key, key, "{e}");
            assert!(e.to_string().contains(why), "{e}");
            assert!(e.to_string().contains("bad.toml"), "{e}");
        }
        let without = &good[..good.find("\n[dynamics]").expect("the paper has [dynamics]")];
        let e = refused(&format!("dynamics = 3\n{without}"));
        assert_eq!(e.key, "dynamics");
        assert!(e.to_string().contains("must be a table"), "{e}");
    }
}
