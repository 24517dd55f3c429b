//! Design files: the TOML description of a DTTM (docs/design-files.md).
//!
//! A [`Design`] is always valid once constructed: every number lies in its plausible
//! range ([`KEY_RANGES`]), and the geometry is one the models can solve: the over-etch
//! leaves every width at least [`MIN_ETCHED_WIDTH_UM`], the long segment's frame end lies
//! at least [`MIN_FRAME_SPAN_UM`] beyond the short one's, and the as-fabricated tips stand
//! at most [`MAX_TIP_HEIGHT_UM`] above their anchors. Reading a file (through serde, the
//! tables' structs refusing unknown keys) either yields such a design or a [`DesignError`]
//! that names the file, the key at fault, for a number its range, and, where the TOML
//! parser or a value's type placed the fault (a syntax error, a duplicate key, a string
//! for a number), the line and column. Nothing is ever written by this module.
//!
//! **Why ranges.** They are what real devices of this kind have (generously: the paper's
//! device and designs many times larger or smaller pass), and they are what keeps every
//! tool's cost bounded: the displacement range searched for equilibria is 2.5 times the
//! tip height, so with the tip height at most 100 um no analysis solves more than
//! 250 / 0.05 grid points a side, and no dimension is so small or so large next to
//! another that a model's mesh degenerates or its numbers overflow.
//!
//! | key | unit | range | why |
//! |---|---|---|---|
//! | `material.youngs_modulus_gpa` | GPa | 1 .. 1200 | polymers (SU-8, about 4 GPa) to diamond (about 1100 GPa); polysilicon is 155-170 |
//! | `model.gamma` | - | 0.5 .. 0.95 | PRBM characteristic radius factor: 0.65 in the paper, 0.74-0.86 in Howell's tables |
//! | `model.k_theta` | - | 0.5 .. 5 | PRBM stiffness coefficient: 1.45 in the paper, 2.0-2.7 in Howell's tables |
//! | `process.over_etch_um` | um | 0 .. 1 | removed from each side of every in-plane width: 0.1 in SUMMiT V |
//! | `lc_um` | um | 10 .. 2000 | long segment (paper: 247); longer flexures do not stay in plane |
//! | `wc_um` | um | 0.2 .. 20 | its drawn in-plane width (paper: 1.2); wider is no flexure at these lengths |
//! | `hc_um` | um | 0.1 .. 100 | its thickness (paper: 4.65): thin films to thick SOI device layers |
//! | `theta1o_deg` | deg | -30 .. 30 | its as-fabricated angle (paper: 3.87); the segments are shallow arches |
//! | `ls_um` | um | 1 .. 1000 | short segment (paper: 19.3) |
//! | `ws_um` | um | 0.2 .. 20 | its drawn width (paper: 1.0) |
//! | `hs_um` | um | 0.1 .. 100 | its thickness (paper: 4.5) |
//! | `theta2o_deg` | deg | -30 .. 30 | its as-fabricated angle (paper: 2.75) |
//! | `lm_um` | um | 1 .. 2000 | horizontal offset of the long segment's shuttle end from the short one's anchor (paper: 30) |
//! | `ln_um` | um | -1000 .. 1000 | vertical offset (paper: 6.3); either sign |
//! | `a_um` | um | 0.5 .. 1000 | frame arm (the paper's device: 5; 20 makes it monostable) |
//! | `b_um` | um | 1 .. 5000 | frame member (the paper's layout: 258.1) |
//! | `wf_um` | um | 0.2 .. 100 | frame drawn width (5) |
//! | `hf_um` | um | 0.1 .. 100 | frame thickness (4.5) |
//! | `dynamics.mass_ng` | ng | 1 .. 10000 | moving mass (the paper's device: about 20; docs/model.md: 10-50); a large comb-drive stage is a few ug |
//! | `dynamics.damping_un_us_per_um` | uN us/um | 0.001 .. 100 | viscous damping c (the simulator's 0.45 is Q 16 in air); near vacuum to squeeze-film damped |
//! | `dynamics.quality_factor` | - | 0.1 .. 10000 | Q of small oscillations about center: about 10 in air, thousands in vacuum |
//!
//! The part keys (`lc_um` ... `hf_um`) hold in `[upper]` and `[lower]` alike. Beyond the
//! single numbers: `name` is not blank and has no control character (it goes into file
//! names and generated source), and in a file it is at most [`MAX_NAME_BYTES`] bytes; `model.kind` is `"prbm"` or `"beam"`;
//! every width less twice the over-etch is at least [`MIN_ETCHED_WIDTH_UM`] = 0.1 um;
//! each flexible segment is at least [`MIN_SLENDERNESS`] = 5 drawn widths long and no wider
//! in plane than it is thick (else it is no in-plane flexure);
//! `lm_um + lc_um cos(theta1o) - ls_um cos(theta2o)` (how far the long segment's frame end
//! lies beyond the short one's, so the frame member has a length) is at least
//! [`MIN_FRAME_SPAN_UM`] = 1 um; and the tip height `lc_um |sin(theta1o)| + ls_um
//! |sin(theta2o)|` is at most [`MAX_TIP_HEIGHT_UM`] = 100 um (the paper's: 17.6 um).
//!
mod file;
pub mod params;
pub mod tolerances;

use serde::Deserialize;
use std::fmt;
use std::path::{Path, PathBuf};

/// Drawn geometry of one part (upper or lower) of the half model, as in the design file.
///
/// Lengths in micrometres, angles in degrees. For the lower part the values are given in
/// its own mirrored frame: the same numbers as the upper part describe a symmetric device
/// (so `theta1o_deg` of `[lower]` is `-theta5o`, `theta2o_deg` is `-theta6o`).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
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

/// The plausible range of one number of a design file (the module docs give the table).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeyRange {
    /// The dotted key (`material.youngs_modulus_gpa`), or a part key (`lc_um`), which holds
    /// in `[upper]` and `[lower]`.
    pub key: &'static str,
    /// The unit (empty for a pure number).
    pub unit: &'static str,
    /// Smallest value accepted (inclusive).
    pub min: f64,
    /// Largest value accepted (inclusive).
    pub max: f64,
    /// Why, in a few words.
    pub why: &'static str,
}

impl KeyRange {
    /// `10 .. 2000 um`.
    pub fn describe(&self) -> String {
        let unit = if self.unit.is_empty() || self.unit == "-" {
            String::new()
        } else {
            format!(" {}", self.unit)
        };
        format!("{} .. {}{unit}", self.min, self.max)
    }

    /// Whether `v` lies in the range (NaN does not).
    pub fn contains(&self, v: f64) -> bool {
        v >= self.min && v <= self.max
    }

    /// The row of the README's (and these docs') table of ranges.
    pub fn markdown_row(&self) -> String {
        format!(
            "| `{}` | {} | {} .. {} | {} |",
            self.key,
            if self.unit.is_empty() { "-" } else { self.unit },
            self.min,
            self.max,
            self.why
        )
    }
}

const fn range(
    key: &'static str,
    unit: &'static str,
    min: f64,
    max: f64,
    why: &'static str,
) -> KeyRange {
    KeyRange {
        key,
        unit,
        min,
        max,
        why,
    }
}

/// The plausible range of every number of a design file: the four scalars, then the part
/// keys in [`PART_KEYS`] order.
pub const KEY_RANGES: [KeyRange; 18] = [
    range("material.youngs_modulus_gpa", "GPa", 1.0, 1200.0, "polymers (SU-8, about 4 GPa) to diamond (about 1100 GPa); polysilicon is 155-170"),
    range("model.gamma", "", 0.5, 0.95, "PRBM characteristic radius factor: 0.65 in the paper, 0.74-0.86 in Howell's tables"),
    range("model.k_theta", "", 0.5, 5.0, "PRBM stiffness coefficient: 1.45 in the paper, 2.0-2.7 in Howell's tables"),
    range("process.over_etch_um", "um", 0.0, 1.0, "removed from each side of every in-plane width: 0.1 in SUMMiT V"),
    range("lc_um", "um", 10.0, 2000.0, "long segment (paper: 247); longer flexures do not stay in plane"),
    range("wc_um", "um", 0.2, 20.0, "its drawn in-plane width (paper: 1.2); wider is no flexure at these lengths"),
    range("hc_um", "um", 0.1, 100.0, "its thickness (paper: 4.65): thin films to thick SOI device layers"),
    range("theta1o_deg", "deg", -30.0, 30.0, "its as-fabricated angle (paper: 3.87); the segments are shallow arches"),
    range("ls_um", "um", 1.0, 1000.0, "short segment (paper: 19.3)"),
    range("ws_um", "um", 0.2, 20.0, "its drawn width (paper: 1.0)"),
    range("hs_um", "um", 0.1, 100.0, "its thickness (paper: 4.5)"),
    range("theta2o_deg", "deg", -30.0, 30.0, "its as-fabricated angle (paper: 2.75)"),
    range("lm_um", "um", 1.0, 2000.0, "horizontal offset of the long segment's shuttle end from the short one's anchor (paper: 30)"),
    range("ln_um", "um", -1000.0, 1000.0, "vertical offset (paper: 6.3); either sign"),
    range("a_um", "um", 0.5, 1000.0, "frame arm (the paper's device: 5; 20 makes it monostable)"),
    range("b_um", "um", 1.0, 5000.0, "frame member (the paper's layout: 258.1)"),
    range("wf_um", "um", 0.2, 100.0, "frame drawn width (5)"),
    range("hf_um", "um", 0.1, 100.0, "frame thickness (4.5)"),
];

/// The plausible range of every number of `[dynamics]`.
pub const DYNAMICS_RANGES: [KeyRange; 3] = [
    range("dynamics.mass_ng", "ng", 1.0, 10_000.0, "moving mass (the paper's device: about 20; docs/model.md: 10-50); a large comb-drive stage is a few ug"),
    range("dynamics.damping_un_us_per_um", "uN us/um", 0.001, 100.0, "viscous damping c (the simulator's 0.45 is Q 16 in air); near vacuum to squeeze-film damped"),
    range("dynamics.quality_factor", "-", 0.1, 10_000.0, "Q of small oscillations about center: about 10 in air, thousands in vacuum"),
];

/// The range of a dotted key (`model.gamma`, `upper.lc_um`, `lower.a_um`,
/// `dynamics.mass_ng`), if it has one.
pub fn key_range(dotted: &str) -> Option<&'static KeyRange> {
    let key = match dotted.split_once('.') {
        Some(("upper" | "lower", k)) => k,
        _ => dotted,
    };
    KEY_RANGES
        .iter()
        .chain(&DYNAMICS_RANGES)
        .find(|r| r.key == key)
}

/// Least in-plane width a segment or frame keeps after the over-etch, um: thinner than
/// this a polysilicon beam is a few grains across, and the stiffness (which goes with the
/// cube of the width) vanishes.
pub const MIN_ETCHED_WIDTH_UM: f64 = 0.1;

/// The rounding within which a width after the over-etch is compared with
/// [`MIN_ETCHED_WIDTH_UM`], um (0.3 - 2 x 0.1 is 0.09999999999999998 in floating point).
const ETCH_TOLERANCE_UM: f64 = 1e-9;

/// Least length of a flexible segment in drawn widths (`lc_um / wc_um`, `ls_um / ws_um`):
/// the PRBM's pivots and the beam model's Euler-Bernoulli elements describe slender
/// segments (the paper's short segment is 19 widths long).
pub const MIN_SLENDERNESS: f64 = 5.0;

/// Least distance, along x, from the short segment's frame end to the long segment's
/// (`lm_um + lc_um cos theta1o - ls_um cos theta2o`), um: the frame member must have a
/// length, and the PRBM's frame link r3 (eq. (8)) must point away from the anchor.
pub const MIN_FRAME_SPAN_UM: f64 = 1.0;

/// Largest height of a part's as-fabricated tips above its anchor (`lc_um |sin theta1o| +
/// ls_um |sin theta2o|`), um. The tools search 2.5 times this on either side of center for
/// equilibria, so this bounds every analysis's cost; the paper's device has 17.6 um.
pub const MAX_TIP_HEIGHT_UM: f64 = 100.0;

/// Most bytes (UTF-8) of a design file's `name`: it goes into the tools' output file
/// names, which a file system limits to 255 bytes.
pub const MAX_NAME_BYTES: usize = 200;

/// What a number must be before its range is looked at: `Some("a length")` and
/// `Some("it")` ask for a positive value, with that plainer message first.
type MustBePositive = Option<&'static str>;

/// Checks one number against its range ([`KEY_RANGES`], [`DYNAMICS_RANGES`]).
fn check_number(dotted: &str, v: f64, positive: MustBePositive) -> Result<(), (String, String)> {
    if !v.is_finite() {
        return Err((dotted.into(), format!("must be finite, found {v}")));
    }
    if let (Some(what), true) = (positive, v <= 0.0) {
        let lead = if what == "it" {
            "must be positive".to_string()
        } else {
            format!("{what} must be positive")
        };
        return Err((
            dotted.into(),
            format!(
                "{lead}, found {} (plausible range {})",
                short_number(v),
                key_range(dotted).map_or_else(String::new, KeyRange::describe)
            ),
        ));
    }
    match key_range(dotted) {
        Some(r) if !r.contains(v) => Err((
            dotted.into(),
            format!(
                "must lie in the plausible range {}, found {}: {}",
                r.describe(),
                short_number(v),
                r.why
            ),
        )),
        _ => Ok(()),
    }
}

/// A number as a person reads it in a message: `1e9`, not a thousand digits.
fn short_number(v: f64) -> String {
    if v != 0.0 && !(1e-4..1e6).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// A length in um to the nanometre, without trailing zeros: `0.09`, not
/// `0.09000000000000001`.
fn to_nanometre(v: f64) -> String {
    let s = format!("{v:.9}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.into()
    }
}

/// Why a design name is refused, if it is (its length is checked where a file is read).
fn name_problem(name: &str) -> Option<String> {
    if name.trim().is_empty() {
        return Some("must be a non-empty string".into());
    }
    name.chars().find(|c| c.is_control()).map(|c| {
        format!(
            "must not contain control characters (it goes into file names and generated source), found {c:?}"
        )
    })
}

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

/// Which model computes a design's force curve: `[model] kind` in a design file
/// (dttm-core's, which a table names): the paper's PRBM ([`crate::model`], the default) or
/// the co-rotational beam model ([`crate::beam`]).
pub use dttm_core::table::ModelKind;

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
    /// Where in the file, when the TOML parser or a value's type placed it: line and
    /// column, both counted from 1 (the column in characters).
    pub at: Option<(usize, usize)>,
}

impl fmt::Display for DesignError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: ", self.file.display())?;
        if !self.key.is_empty() {
            write!(f, "key `{}`", self.key)?;
        }
        if let Some((line, column)) = self.at {
            let sep = if self.key.is_empty() { "" } else { " " };
            write!(f, "{sep}at line {line}, column {column}")?;
        }
        if !self.key.is_empty() || self.at.is_some() {
            write!(f, ": ")?;
        }
        f.write_str(&self.reason)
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
        let refused = |reason: String| DesignError {
            file: path.to_path_buf(),
            key: String::new(),
            reason,
            at: None,
        };
        if path.is_dir() {
            return Err(refused(
                "is a directory, not a design file (give the path of a TOML file)".into(),
            ));
        }
        let text = std::fs::read_to_string(path)
            .map_err(|e| refused(format!("cannot read the file: {e}")))?;
        Design::from_toml_str(&text, path)
    }

    /// Parses and validates a design from TOML text; `file` names it in errors (with the
    /// key, and where the TOML parser placed it, the line and column).
    pub fn from_toml_str(text: &str, file: &Path) -> Result<Design, DesignError> {
        file::read(text, file)
    }

    /// Checks every value against its range and the geometry against what the models
    /// need (see the module docs); on failure returns the dotted key and the reason, which
    /// names the range.
    ///
    /// Called by the parser; call it again after changing a design's fields by hand.
    pub fn validate(&self) -> Result<(), (String, String)> {
        if let Some(why) = name_problem(&self.name) {
            return Err(("name".into(), why));
        }
        let scalars = [
            ("material.youngs_modulus_gpa", self.youngs_modulus_gpa),
            ("model.gamma", self.gamma),
            ("model.k_theta", self.k_theta),
            ("process.over_etch_um", self.over_etch_um),
        ];
        for (key, v) in scalars {
            check_number(key, v, None)?;
        }
        if let Some(d) = &self.dynamics {
            d.validate()?;
        }
        for (sect, g) in [("upper", &self.upper), ("lower", &self.lower)] {
            for key in PART_KEYS {
                let v = g.get(key).expect("known key");
                let dotted = format!("{sect}.{key}");
                let positive = (!PartGeometry::may_be_signed(key)).then_some("a length");
                check_number(&dotted, v, positive)?;
                if PartGeometry::is_width(key) {
                    let etched = v - 2.0 * self.over_etch_um;
                    // Compared within rounding: 0.3 - 2 x 0.1 keeps 0.1 um, which is enough.
                    if etched < MIN_ETCHED_WIDTH_UM - ETCH_TOLERANCE_UM {
                        return Err((
                            dotted,
                            format!(
                                "width {v} um keeps {} um after an over-etch of {} um per side \
                                 ({v} - 2 x {}), less than the {MIN_ETCHED_WIDTH_UM} um that must remain",
                                to_nanometre(etched),
                                self.over_etch_um,
                                self.over_etch_um
                            ),
                        ));
                    }
                }
            }
            for (seg, l, l_key, w, w_key, h, h_key) in [
                ("long", g.lc_um, "lc_um", g.wc_um, "wc_um", g.hc_um, "hc_um"),
                (
                    "short", g.ls_um, "ls_um", g.ws_um, "ws_um", g.hs_um, "hs_um",
                ),
            ] {
                if l < MIN_SLENDERNESS * w {
                    return Err((
                        format!("{sect}.{w_key}"),
                        format!(
                            "the {seg} segment ({l_key} = {l} um) is shorter than {MIN_SLENDERNESS} \
                             widths ({w_key} = {w} um): no flexure, and the models' pivots and \
                             beam elements need a slender segment"
                        ),
                    ));
                }
                if w > h {
                    return Err((
                        format!("{sect}.{w_key}"),
                        format!(
                            "the {seg} segment is wider in plane ({w_key} = {w} um) than it is \
                             thick ({h_key} = {h} um): it would bend out of plane first, which the \
                             planar models do not describe"
                        ),
                    ));
                }
            }
            let (s1, c1) = g.theta1o_deg.to_radians().sin_cos();
            let (s2, c2) = g.theta2o_deg.to_radians().sin_cos();
            let span = g.lm_um + g.lc_um * c1 - g.ls_um * c2;
            if span < MIN_FRAME_SPAN_UM {
                return Err((
                    format!("{sect}.lm_um"),
                    format!(
                        "the long segment's frame end lies {span:.4} um beyond the short one's \
                         (lm_um + lc_um cos theta1o - ls_um cos theta2o); it must be at least \
                         {MIN_FRAME_SPAN_UM} um, or the frame member has no length"
                    ),
                ));
            }
            let tip = g.lc_um * s1.abs() + g.ls_um * s2.abs();
            if tip > MAX_TIP_HEIGHT_UM {
                return Err((
                    format!("{sect}.lc_um"),
                    format!(
                        "the as-fabricated tips stand {tip:.4} um above their anchors \
                         (lc_um |sin theta1o| + ls_um |sin theta2o|); at most {MAX_TIP_HEIGHT_UM} um \
                         is accepted (the tools search 2.5 times this for equilibria)"
                    ),
                ));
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
    /// Checks that every value is positive, finite and in its range ([`DYNAMICS_RANGES`]);
    /// on failure returns the dotted key and the reason.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let (damping_key, damping) = match self.damping {
            Damping::Coefficient(c) => ("dynamics.damping_un_us_per_um", c),
            Damping::QualityFactor(q) => ("dynamics.quality_factor", q),
        };
        for (key, v) in [("dynamics.mass_ng", self.mass_ng), (damping_key, damping)] {
            check_number(key, v, Some("it"))?;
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
    fn the_documented_table_of_ranges_is_the_one_enforced() {
        let src = include_str!("design.rs");
        for r in KEY_RANGES.iter().chain(&DYNAMICS_RANGES) {
            let row = format!("//! {}", r.markdown_row());
            assert!(src.contains(&row), "module docs lack the row\n{row}");
        }
        let keys: Vec<&str> = KEY_RANGES[4..].iter().map(|r| r.key).collect();
        assert_eq!(keys, PART_KEYS, "part ranges in PART_KEYS order");
        // The paper's device lies well inside every range.
        let d = Design::paper_2009();
        for r in &KEY_RANGES[..4] {
            let v = params::Param::parse(r.key).unwrap().get(&d);
            assert!(r.contains(v), "{} = {v} outside {}", r.key, r.describe());
        }
        for key in PART_KEYS {
            let r = key_range(key).unwrap();
            let v = d.upper.get(key).unwrap();
            assert!(r.contains(v), "{key} = {v} outside {}", r.describe());
        }
    }

    #[test]
    fn refuses_values_outside_their_range_naming_key_and_range() {
        let good = PAPER_2009_TOML;
        for (from, to, key, range) in [
            (
                "lc_um = 247.0",
                "lc_um = 1e9",
                "upper.lc_um",
                "10 .. 2000 um",
            ),
            (
                "ls_um = 19.3",
                "ls_um = 1e308",
                "upper.ls_um",
                "1 .. 1000 um",
            ),
            (
                "a_um = 5.0",
                "a_um = 1e-300",
                "upper.a_um",
                "0.5 .. 1000 um",
            ),
            ("a_um = 5.0", "a_um = 3e38", "upper.a_um", "0.5 .. 1000 um"),
            (
                "lc_um = 247.0",
                "lc_um = 9999999",
                "upper.lc_um",
                "10 .. 2000 um",
            ),
            ("gamma = 0.65", "gamma = 0.2", "model.gamma", "0.5 .. 0.95"),
            (
                "theta1o_deg = 3.87",
                "theta1o_deg = 44",
                "upper.theta1o_deg",
                "-30 .. 30 deg",
            ),
            (
                "over_etch_um = 0.1",
                "over_etch_um = 2",
                "process.over_etch_um",
                "0 .. 1 um",
            ),
        ] {
            let e = refused(&good.replace(from, to));
            assert_eq!(e.key, key, "{to}: {e}");
            let msg = e.to_string();
            assert!(
                msg.contains(range) && msg.contains("bad.toml"),
                "{to}: {msg}"
            );
        }
        // The same in a [lower] table names the lower part.
        let upper = &good[good.find("lc_um").unwrap()..];
        let upper = &upper[..upper.find("\n[").unwrap_or(upper.len())];
        let lower = format!(
            "{good}\n[lower]\n{}",
            upper.replace("hf_um = 4.5", "hf_um = 500")
        );
        assert_eq!(refused(&lower).key, "lower.hf_um");
    }

    #[test]
    fn refuses_geometry_the_models_cannot_solve() {
        let good = PAPER_2009_TOML;
        // The short segment reaching past the long one's frame end: no frame member.
        let e = refused(&good.replace("ls_um = 19.3", "ls_um = 300"));
        assert_eq!(e.key, "upper.lm_um", "{e}");
        assert!(e.reason.contains("frame member"), "{e}");
        // Tips far above their anchors: the searched range would be huge.
        let e = refused(
            &good
                .replace("lc_um = 247.0", "lc_um = 1900")
                .replace("theta1o_deg = 3.87", "theta1o_deg = 20"),
        );
        assert_eq!(e.key, "upper.lc_um", "{e}");
        assert!(e.reason.contains("100 um"), "{e}");
        // A width the over-etch leaves a sliver of.
        let e = refused(&good.replace("wc_um = 1.2", "wc_um = 0.25"));
        assert_eq!(e.key, "upper.wc_um", "{e}");
        // Names that would break a file name or the generated source.
        let e = refused(&good.replace("name = \"paper-2009\"", "name = \"a\\nb\""));
        assert_eq!(e.key, "name", "{e}");
        let long = format!("name = \"{}\"", "x".repeat(MAX_NAME_BYTES + 1));
        assert_eq!(
            refused(&good.replace("name = \"paper-2009\"", &long)).key,
            "name"
        );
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
    fn toml_and_type_errors_name_the_line_column_and_key() {
        let good = PAPER_2009_TOML;
        let line_of =
            |text: &str, needle: &str| text[..text.find(needle).unwrap()].matches('\n').count() + 1;
        let wc = line_of(good, "wc_um = 1.2");
        for (to, col, why) in [
            ("wc_um = 1,2", 10, "not valid TOML"),
            ("wc_um = 1.2\nwc_um = 1.3", 1, "duplicate key"),
            (
                "wc_um = \"wide\"",
                9,
                "must be a number, found string \"wide\"",
            ),
            ("wc_um = [1.2]", 9, "must be a number"),
        ] {
            let e = refused(&good.replace("wc_um = 1.2", to));
            let line = if to.contains("1.3") { wc + 1 } else { wc };
            assert_eq!(e.key, "upper.wc_um", "{to}: {e}");
            assert_eq!(e.at, Some((line, col)), "{to}: {e}");
            let msg = e.to_string();
            let at = format!("bad.toml: key `upper.wc_um` at line {line}, column {col}: ");
            assert!(msg.starts_with(&at) && msg.contains(why), "{to}: {msg}");
        }
        // Unknown and missing keys in a table are placed too, and named as before.
        let e = refused(&good.replace("wc_um = 1.2", "wc_uum = 1.2"));
        assert_eq!(
            (e.key.as_str(), e.reason.as_str()),
            ("upper.wc_uum", "unknown key")
        );
        assert_eq!(e.at, Some((wc, 1)), "{e}");
        let e = refused(&good.replace("\n[upper]\n", "\n[[upper]]\n"));
        assert_eq!(e.key, "upper", "{e}");
        assert!(e.reason.contains("must be a table"), "{e}");
        let e = refused(&good.replace("k_theta = 1.45", "k_theta = 1.45\nkind = 3"));
        assert_eq!(e.key, "model.kind", "{e}");
        assert!(e.reason.contains("\"prbm\" or \"beam\""), "{e}");
    }

    #[test]
    fn the_over_etch_check_says_the_comparison_it_makes() {
        let good = PAPER_2009_TOML;
        // 0.3 - 2 x 0.1 keeps the 0.1 um that must remain (within rounding).
        let d = Design::from_toml_str(&good.replace("wc_um = 1.2", "wc_um = 0.3"), Path::new("x"));
        assert_eq!(d.unwrap().upper.wc_um, 0.3);
        let e = refused(&good.replace("wc_um = 1.2", "wc_um = 0.29"));
        assert_eq!(e.key, "upper.wc_um");
        assert!(
            e.reason.contains("keeps 0.09 um") && e.reason.contains("less than the 0.1 um"),
            "{e}"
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
