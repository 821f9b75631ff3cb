//! The raw TOML of a spec: syntax errors with the line shown, every key a section knows with
//! did-you-mean hints for the others, where a key stands in the file, and typed readers of
//! single values that name the key in their errors.

use crate::error::InputError;
use toml::{Table, Value};

/// A spec error: an invalid value, or a TOML syntax error with its line.
#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    /// A value not allowed; `line` is where the key stands in the file (when it does).
    #[error("{path}:{} {source}", line_prefix(*.line))]
    Input { path: String, line: Option<usize>, source: InputError },
    #[error("{path}: unknown key `{key}`{}{hint}", line.map_or(String::new(), |l| format!(" (line {l})")))]
    UnknownKey { path: String, key: String, line: Option<usize>, hint: String },
    /// A TOML syntax error at `line`, `column` (1-based), with the line shown around it.
    #[error("{path}: malformed TOML at line {line}, column {column}: {message}\n  | {snippet}\n  | {caret}")]
    Syntax { path: String, line: usize, column: usize, message: String, snippet: String, caret: String },
    #[error("cannot read spec {path}: {source}")]
    Io { path: String, source: std::io::Error },
}

/// The top level's value keys (its other keys are the sections of [`SECTIONS`]).
pub(super) const TOP_VALUE_KEYS: &[&str] =
    &["name", "description", "mode", "direction", "jump_tol_rad_s", "backend", "precision"];
pub(super) const BEARING_KEYS: &[&str] = &[
    "preset",
    "n_balls",
    "ball_diameter_mm",
    "inner_race_radius_mm",
    "outer_race_radius_mm",
    "inner_conformity",
    "outer_conformity",
    "elastic_modulus_gpa",
    "poisson_ratio",
    "contact_pressure_limit_mpa",
];
/// The keys of [`BEARING_KEYS`] that give the geometry (all four, or a preset).
pub(super) const BEARING_GEOMETRY_KEYS: &[&str] =
    &["n_balls", "ball_diameter_mm", "inner_race_radius_mm", "outer_race_radius_mm"];
/// The keys of [`BEARING_KEYS`] for the contacts, each optional with or without a preset.
pub(super) const BEARING_CONTACT_KEYS: &[&str] =
    &["inner_conformity", "outer_conformity", "elastic_modulus_gpa", "poisson_ratio", "contact_pressure_limit_mpa"];
pub(super) const LAW_KEYS: &[&str] = &[
    "enabled",
    "hertz_cb_n_per_m1_5",
    "cubic_a_n_per_m3",
    "cubic_b_n_per_m2",
    "cubic_c_n_per_m",
    "power_k_n_per_m_pow_n",
    "power_exponent",
];
pub(super) const ROTOR_KEYS: &[&str] = &["damping_n_s_per_m", "gravity_m_s2"];
pub(super) const AXIS_KEYS: &[&str] = &["speed_rad_s", "clearance_um", "eccentricity_um", "mass_kg"];
/// The keys of an axis range `{ from, to, steps, scale }`.
pub const RANGE_KEYS: &[&str] = &["from", "to", "steps", "scale"];
pub(super) const INTEGRATION_KEYS: &[&str] = &[
    "steps_per_rev",
    "transient_revs",
    "settle_revs",
    "max_transient_revs",
    "settle_window_revs",
    "settle_tol",
    "settle",
    "lyapunov",
    "record_revs",
    "max_lyapunov_revs",
    "record_samples_per_rev",
];
pub(super) const HARMONIC_BALANCE_KEYS: &[&str] = &[
    "harmonics_shaft",
    "harmonics_vc",
    "oversampling",
    "tolerance",
    "max_newton_iterations",
    "stability_revs",
    "truncation_check",
    "truncation_tol",
];
pub(super) const OUTPUT_KEYS: &[&str] = &["dir", "poincare", "spectra", "spectra_peaks", "figures", "table2", "format"];
pub(super) const INITIAL_KEYS: &[&str] = &[
    "states",
    "orbit_radius_um",
    "x0_um",
    "y0_um",
    "vx0_mm_s",
    "vy0_mm_s",
    "basin_x0_um",
    "basin_y0_um",
    "attractor_tol",
];
/// The named starts of `initial.states`.
pub const NAMED_STARTS: &[&str] = &["equilibrium", "orbit", "hb"];

/// Every key a spec knows, by section (`""`: the top level's values), for tools that generate
/// or check specs (the fuzzer in `tests/fuzz.rs`).
pub const SECTIONS: &[(&str, &[&str])] = &[
    ("", TOP_VALUE_KEYS),
    ("bearing", BEARING_KEYS),
    ("laws", LAW_KEYS),
    ("rotor", ROTOR_KEYS),
    ("axes", AXIS_KEYS),
    ("initial", INITIAL_KEYS),
    ("integration", INTEGRATION_KEYS),
    ("output", OUTPUT_KEYS),
    ("harmonic_balance", HARMONIC_BALANCE_KEYS),
];

/// `" line N:"` for an error at line `N`, nothing when the line is not known.
fn line_prefix(line: Option<usize>) -> String {
    line.map_or(String::new(), |l| format!(" line {l}:"))
}

/// Characters of the offending line shown on either side of a syntax error.
pub(super) const SNIPPET_CHARS: usize = 60;

/// A syntax error with its line and column, and at most `2 × SNIPPET_CHARS` characters of the
/// line around the column (a spec may hold a very long line).
pub(super) fn syntax_error(text: &str, path: &str, e: &toml::de::Error) -> SpecError {
    let at = e.span().map_or(text.len(), |s| s.start).min(text.len());
    let at = (0..=at).rev().find(|&i| text.is_char_boundary(i)).unwrap_or(0);
    let line_start = text[..at].rfind('\n').map_or(0, |i| i + 1);
    let line_end = text[at..].find('\n').map_or(text.len(), |i| at + i);
    let line_text = &text[line_start..line_end];
    let column = text[line_start..at].chars().count();
    let first = column.saturating_sub(SNIPPET_CHARS);
    let snippet: String = line_text.chars().skip(first).take(2 * SNIPPET_CHARS).collect();
    let lead = if first > 0 { "…" } else { "" };
    let trail = if line_text.chars().count() > first + 2 * SNIPPET_CHARS { "…" } else { "" };
    SpecError::Syntax {
        path: path.to_string(),
        line: text[..line_start].matches('\n').count() + 1,
        column: column + 1,
        message: crate::error::elide(e.message().trim_end(), 300).replace('\n', "; "),
        snippet: format!("{lead}{snippet}{trail}"),
        caret: format!("{}^", " ".repeat(lead.chars().count() + column - first)),
    }
}

/// The line (1-based) where the key of path `key` (e.g. `["axes", "speed_rad_s", "steps"]`) is
/// written, also inside inline tables and dotted keys; `None` when it is not in the text.
fn key_line<'k>(text: &str, key: impl IntoIterator<Item = &'k str>) -> Option<usize> {
    let doc = toml_edit::ImDocument::parse(text).ok()?;
    let mut item = doc.as_item();
    let mut span = None;
    for part in key {
        let (k, next) = item.as_table_like()?.get_key_value(part)?;
        span = k.span().or_else(|| next.span()).or(span);
        item = next;
    }
    let start = span?.start.min(text.len());
    Some(text.as_bytes()[..start].iter().filter(|&&b| b == b'\n').count() + 1)
}

/// Reads one spec's table; `text` and `path` place its errors.
pub(super) struct Parser<'a> {
    pub(super) text: &'a str,
    pub(super) path: &'a str,
    /// Whether errors cite lines of `text`: not when a program wrote it ([`super::parse_generated`]).
    pub(super) lines: bool,
}

impl Parser<'_> {
    /// The line of key path `key` in the text, when errors cite lines ([`key_line`]).
    fn line<'k>(&self, key: impl IntoIterator<Item = &'k str>) -> Option<usize> {
        self.lines.then(|| key_line(self.text, key)).flatten()
    }

    pub(super) fn err(&self, e: InputError) -> SpecError {
        // The key as written: its first word (`axes.mass_kg` of `axes.mass_kg × …`).
        let key = e.key.split([' ', ',']).next().unwrap_or_default();
        SpecError::Input { path: self.path.to_string(), line: self.line(key.split('.')), source: e }
    }

    pub(super) fn bad(&self, key: &str, v: impl std::fmt::Display, allowed: impl Into<String>) -> SpecError {
        self.err(InputError::new(key, v, allowed))
    }

    /// Rejects keys not in `allowed`, suggesting the closest one.
    pub(super) fn check_keys(&self, t: &Table, section: &str, allowed: &[&str]) -> Result<(), SpecError> {
        for key in t.keys() {
            if !allowed.contains(&key.as_str()) {
                let best =
                    allowed.iter().map(|a| (strsim::jaro_winkler(a, key), *a)).max_by(|a, b| a.0.total_cmp(&b.0));
                let hint = match best {
                    Some((score, a)) if score > 0.7 => {
                        format!("; did you mean `{}`?", qualified(section, a))
                    }
                    _ => format!("; allowed keys: {}", allowed.join(", ")),
                };
                let path = section.split('.').filter(|p| !p.is_empty()).chain([key.as_str()]);
                let line = self.line(path);
                return Err(SpecError::UnknownKey {
                    path: self.path.to_string(),
                    key: qualified(section, key),
                    line,
                    hint,
                });
            }
        }
        Ok(())
    }

    pub(super) fn section<'t>(
        &self,
        t: &'t Table,
        key: &str,
        allowed: &[&str],
    ) -> Result<Option<&'t Table>, SpecError> {
        match t.get(key) {
            None => Ok(None),
            Some(Value::Table(s)) => {
                self.check_keys(s, key, allowed)?;
                Ok(Some(s))
            }
            Some(v) => Err(self.bad(key, v, "must be a table ([section])")),
        }
    }

    pub(super) fn f64_or(&self, t: Option<&Table>, section: &str, key: &str, default: f64) -> Result<f64, SpecError> {
        match t.and_then(|t| t.get(key)) {
            None => Ok(default),
            Some(v) => number(v).ok_or_else(|| self.bad(&qualified(section, key), v, "must be a number")),
        }
    }

    pub(super) fn u32_or(
        &self,
        t: Option<&Table>,
        section: &str,
        key: &str,
        default: u32,
        min: u32,
        max: u32,
    ) -> Result<u32, SpecError> {
        match t.and_then(|t| t.get(key)) {
            None => Ok(default),
            Some(Value::Integer(i)) if (min as i64..=max as i64).contains(i) => Ok(*i as u32),
            Some(v) => Err(self.bad(&qualified(section, key), v, format!("must be an integer from {min} to {max}"))),
        }
    }

    pub(super) fn bool_or(
        &self,
        t: Option<&Table>,
        section: &str,
        key: &str,
        default: bool,
    ) -> Result<bool, SpecError> {
        match t.and_then(|t| t.get(key)) {
            None => Ok(default),
            Some(Value::Boolean(b)) => Ok(*b),
            Some(v) => Err(self.bad(&qualified(section, key), v, "must be true or false")),
        }
    }
    pub(super) fn str_or<'t>(&self, t: &'t Table, key: &str, default: &'t str) -> Result<&'t str, SpecError> {
        match t.get(key) {
            None => Ok(default),
            Some(Value::String(s)) => Ok(s),
            Some(v) => Err(self.bad(key, v, "must be a string")),
        }
    }

    pub(super) fn choice<'t>(
        &self,
        t: &'t Table,
        key: &str,
        default: &'t str,
        allowed: &[&str],
    ) -> Result<&'t str, SpecError> {
        let v = self.str_or(t, key, default)?;
        if allowed.contains(&v) {
            Ok(v)
        } else {
            Err(self.bad(key, format!("\"{v}\""), format!("must be one of {}", allowed.join(", "))))
        }
    }

    /// [`Parser::choice`] for a key of an optional section, named `section.key` in errors.
    pub(super) fn choice_in<'t>(
        &self,
        t: Option<&'t Table>,
        section: &str,
        key: &str,
        default: &'t str,
        allowed: &[&str],
    ) -> Result<&'t str, SpecError> {
        let q = qualified(section, key);
        match t.and_then(|t| t.get(key)) {
            None => Ok(default),
            Some(Value::String(v)) if allowed.contains(&v.as_str()) => Ok(v),
            Some(v) => Err(self.bad(&q, v, format!("must be one of {}", allowed.join(", ")))),
        }
    }
}

pub(super) fn qualified(section: &str, key: &str) -> String {
    if section.is_empty() {
        key.to_string()
    } else {
        format!("{section}.{key}")
    }
}

pub(super) fn number(v: &Value) -> Option<f64> {
    match v {
        Value::Float(f) => Some(*f),
        Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}
