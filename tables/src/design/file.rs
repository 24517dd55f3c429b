//! Reading a design file: the TOML text through serde into the tables' structs, then the
//! checks of [`Design::validate`] and the tolerances'. The one home of reading TOML text:
//! the tolerances of a file's text ([`Tolerances::from_design_text`]) are read here too.
//!
//! Every refusal is a [`DesignError`] naming the file and the key (dotted, `upper.wc_um`);
//! where the TOML parser or a table's type saw the fault (a syntax error, a duplicate key,
//! a string for a number), also its line and column. Unknown keys are refused in every
//! table (`deny_unknown_fields`), the top-level ones before any table is read.

use super::tolerances::Tolerances;
use super::{
    key_range, Damping, Design, DesignError, DynamicsSpec, ModelKind, PartGeometry, MAX_NAME_BYTES,
};
use serde::Deserialize;
use std::path::Path;

/// The top-level keys of a design file (`tolerances` is read by `dttm variation`, and
/// checked here).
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

/// The tables a design file must have.
const REQUIRED_TABLES: [&str; 4] = ["material", "model", "process", "upper"];

/// A design file as serde reads it; the field order is the order in which missing keys
/// are reported.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct DesignFile {
    name: String,
    material: MaterialTable,
    model: ModelTable,
    process: ProcessTable,
    upper: PartGeometry,
    lower: Option<PartGeometry>,
    tolerances: Option<toml::Table>,
    dynamics: Option<DynamicsTable>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MaterialTable {
    youngs_modulus_gpa: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelTable {
    gamma: f64,
    k_theta: f64,
    kind: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ProcessTable {
    over_etch_um: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct DynamicsTable {
    mass_ng: f64,
    quality_factor: Option<f64>,
    damping_un_us_per_um: Option<f64>,
}

/// A refusal before it is given its file: the dotted key, the reason, where.
type Refusal = (String, String, Option<(usize, usize)>);

/// Parses and validates a design from TOML text ([`Design::from_toml_str`]).
pub(super) fn read(text: &str, file: &Path) -> Result<Design, DesignError> {
    let err = |(key, reason, at): Refusal| DesignError {
        file: file.to_path_buf(),
        key,
        reason,
        at,
    };
    // Syntax first, and the top-level keys before any table's contents.
    let root: toml::Table = text.parse().map_err(|e| err(toml_refusal(text, e)))?;
    if root.is_empty() {
        return Err(err((
            String::new(),
            "the file is empty (no key): a design file gives name, [material], [model], \
             [process] and [upper] (docs/design-files.md)"
                .into(),
            None,
        )));
    }
    for key in root.keys() {
        if !SECTIONS.contains(&key.as_str()) {
            return Err(err((key.clone(), "unknown key".into(), None)));
        }
    }
    let doc: DesignFile = toml::from_str(text).map_err(|e| err(toml_refusal(text, e)))?;
    let no_at = |(key, reason): (String, String)| err((key, reason, None));
    let (design, tolerances) = doc.into_design().map_err(no_at)?;
    design.validate().map_err(no_at)?;
    if let Some(t) = tolerances {
        Tolerances::from_table(&t)
            .and_then(|tol| tol.check(&design))
            .map_err(no_at)?;
    }
    Ok(design)
}

impl Tolerances {
    /// The `[tolerances]` of a design file's text, if it has one (the design itself is
    /// read and checked by [`Design::from_toml_str`], which refuses bad tolerances too).
    pub fn from_design_text(text: &str, file: &Path) -> Result<Option<Tolerances>, DesignError> {
        let err = |key: String, reason: String| DesignError {
            file: file.to_path_buf(),
            key,
            reason,
            at: None,
        };
        let root: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            let (key, reason, at) = toml_refusal(text, e);
            DesignError {
                file: file.to_path_buf(),
                key,
                reason,
                at,
            }
        })?;
        match root.get("tolerances") {
            None => Ok(None),
            Some(toml::Value::Table(t)) => Tolerances::from_table(t)
                .map(Some)
                .map_err(|(k, r)| err(k, r)),
            Some(_) => Err(err("tolerances".into(), "must be a table".into())),
        }
    }
}

impl DesignFile {
    /// The design (not yet validated) and its `[tolerances]`; the checks serde's types do
    /// not make: the name's length, `model.kind`, the damping given exactly once.
    fn into_design(self) -> Result<(Design, Option<toml::Table>), (String, String)> {
        if self.name.len() > MAX_NAME_BYTES {
            return Err((
                "name".into(),
                format!(
                    "must be at most {MAX_NAME_BYTES} bytes (it names output files), found {}",
                    self.name.len()
                ),
            ));
        }
        let model_kind = match &self.model.kind {
            None => ModelKind::Prbm,
            Some(s) => ModelKind::parse(s).ok_or_else(|| {
                (
                    "model.kind".to_string(),
                    format!("must be \"prbm\" or \"beam\", found {s:?}"),
                )
            })?,
        };
        let dynamics = self.dynamics.map(DynamicsTable::spec).transpose()?;
        let (lower, lower_is_mirror) = match self.lower {
            Some(g) => (g, false),
            None => (self.upper, true),
        };
        let design = Design {
            name: self.name,
            youngs_modulus_gpa: self.material.youngs_modulus_gpa,
            gamma: self.model.gamma,
            k_theta: self.model.k_theta,
            model_kind,
            over_etch_um: self.process.over_etch_um,
            upper: self.upper,
            lower,
            lower_is_mirror,
            dynamics,
        };
        Ok((design, self.tolerances))
    }
}

impl DynamicsTable {
    fn spec(self) -> Result<DynamicsSpec, (String, String)> {
        let damping = match (self.quality_factor, self.damping_un_us_per_um) {
            (Some(q), None) => Damping::QualityFactor(q),
            (None, Some(c)) => Damping::Coefficient(c),
            (Some(_), Some(_)) => {
                return Err((
                    "dynamics".into(),
                    "both quality_factor and damping_un_us_per_um are given: give exactly one"
                        .into(),
                ))
            }
            (None, None) => {
                return Err((
                    "dynamics".into(),
                    "missing key: give quality_factor (Q of small oscillations about the \
                     center state) or damping_un_us_per_um"
                        .into(),
                ))
            }
        };
        let spec = DynamicsSpec {
            mass_ng: self.mass_ng,
            damping,
        };
        spec.validate()?;
        Ok(spec)
    }
}

/// Line and column (both from 1, the column in characters) of a byte offset of `text`.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let mut offset = offset.min(text.len());
    while !text.is_char_boundary(offset) {
        offset -= 1;
    }
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let start = before.rfind('\n').map_or(0, |i| i + 1);
    (line, text[start..offset].chars().count() + 1)
}

/// The dotted key that the line holding byte `offset` gives a value to (`upper.wc_um`),
/// from the line's `KEY =` and the last `[TABLE]` header above it; the table itself on
/// a header line; empty when the line names none.
fn key_at(text: &str, offset: usize) -> String {
    let (line_no, _) = line_col(text, offset);
    let lines: Vec<&str> = text.split('\n').collect();
    let header = |l: &str| -> Option<String> {
        let t = l.trim();
        t.starts_with('[').then(|| {
            let inner = t.trim_start_matches('[');
            let end = inner.find(']').unwrap_or(inner.len());
            inner[..end].trim().to_string()
        })
    };
    let line = lines.get(line_no - 1).copied().unwrap_or("");
    if let Some(h) = header(line) {
        return h;
    }
    let table = lines[..(line_no - 1).min(lines.len())]
        .iter()
        .rev()
        .find_map(|l| header(l));
    let key = line
        .split_once('=')
        .map(|(k, _)| k.trim().trim_matches('"').to_string())
        .filter(|k| !k.is_empty() && !k.starts_with('#'));
    match (table, key) {
        (Some(t), Some(k)) => format!("{t}.{k}"),
        (None, Some(k)) => k,
        (Some(t), None) => t,
        (None, None) => String::new(),
    }
}

/// A TOML error (syntax, or a value of the wrong type for its key) as a refusal: the key
/// toml's deserializer was in (else the key of the faulty line), what is wrong in words,
/// and the line and column.
fn toml_refusal(text: &str, mut e: toml::de::Error) -> Refusal {
    let at = e.span().map(|s| line_col(text, s.start));
    let message = e.message().to_string();
    // Without its input the error displays the keys it was raised in (`in `a.b``).
    e.set_input(None);
    let shown = e.to_string();
    let path = shown
        .lines()
        .filter_map(|l| l.strip_prefix("in `").and_then(|l| l.strip_suffix('`')))
        .next_back()
        .map(str::to_string);
    let quoted = |prefix: &str| {
        message
            .strip_prefix(prefix)
            .and_then(|rest| rest.split('`').next())
            .map(str::to_string)
    };
    let join = |field: String| match &path {
        Some(p) => format!("{p}.{field}"),
        None => field,
    };
    if let Some(field) = quoted("missing field `") {
        let key = join(field);
        let reason = if REQUIRED_TABLES.contains(&key.as_str()) {
            "missing table"
        } else if key.starts_with("lower.") {
            "missing key ([lower], when given, gives every key of a part; without it the \
             lower part is the mirror of [upper])"
        } else {
            "missing key"
        };
        return (key, reason.into(), at);
    }
    if let Some(field) = quoted("unknown field `") {
        return (join(field), "unknown key".into(), at);
    }
    if let Some(rest) = message.strip_prefix("invalid type: ") {
        let key = path.unwrap_or_else(|| e.span().map_or(String::new(), |s| key_at(text, s.start)));
        let (found, expected) = rest.split_once(", expected ").unwrap_or((rest, ""));
        return (key.clone(), type_reason(&key, found, expected), at);
    }
    // A syntax error: the key of its line, and what the key takes.
    let key = path.unwrap_or_else(|| e.span().map_or(String::new(), |s| key_at(text, s.start)));
    let wants = match key_range(&key) {
        Some(r) if key.contains('.') => {
            format!(
                " (`{key}` takes a number, plausible range {})",
                r.describe()
            )
        }
        _ => String::new(),
    };
    (key, format!("not valid TOML: {message}{wants}"), at)
}

/// Why a value of the wrong type is refused, in the words of the key's kind.
fn type_reason(key: &str, found: &str, expected: &str) -> String {
    if SECTIONS[1..].contains(&key) {
        // `[[upper]]` is an array of tables; `upper = 5` a value.
        let found = if found == "map" {
            "an array of tables"
        } else {
            found
        };
        return format!("must be a table ([{key}]), found {found}");
    }
    let want = match (key, expected) {
        ("name", _) => "must be a non-empty string".to_string(),
        ("model.kind", _) => "must be \"prbm\" or \"beam\"".to_string(),
        (_, "f64") => "must be a number".to_string(),
        (_, e) if e.starts_with("struct ") || e == "a map" => "must be a table".to_string(),
        (_, e) => format!("must be {e}"),
    };
    format!("{want}, found {found}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_columns_and_the_key_of_a_line() {
        let text = "name = \"x\"\n\n[upper]\nwc_um = 1,2\n";
        assert_eq!(line_col(text, 0), (1, 1));
        let at = text.find("1,2").unwrap();
        assert_eq!(line_col(text, at), (4, 9));
        assert_eq!(key_at(text, at), "upper.wc_um");
        assert_eq!(key_at(text, 2), "name");
        assert_eq!(key_at(text, text.find("[upper]").unwrap()), "upper");
    }
}
