//! The fit file (`FIT.toml`): parse and validate it into a [`FitSpec`], every bad value an
//! [`InputError`] naming its key (keys of `[[free]]` and `[[target]]` entries as `free[2].min`).

use super::search::SearchSettings;
use super::{Observable, Params, OBSERVABLES};
use crate::bounded::{read_text_bounded, MAX_SPEC_BYTES};
use crate::error::InputError;
use crate::model::ranges::{CLEARANCE_UM_RANGE, MASS_KG_RANGE};
use crate::spec::Spec;
use crate::table2::PAPER_TABLE2;
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use toml::{Table, Value};

/// A parameter a fit may free: a field the engine sets per point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Param {
    Damping,
    Mass,
    Eccentricity,
    Clearance,
}

impl Param {
    pub const ALL: [Param; 4] = [Param::Damping, Param::Mass, Param::Eccentricity, Param::Clearance];

    /// The name in fit files and `evaluations.csv` (the spec's key without its section).
    pub fn name(&self) -> &'static str {
        match self {
            Param::Damping => "damping_n_s_per_m",
            Param::Mass => "mass_kg",
            Param::Eccentricity => "eccentricity_um",
            Param::Clearance => "clearance_um",
        }
    }

    /// The key in a sweep spec.
    pub fn spec_key(&self) -> &'static str {
        match self {
            Param::Damping => "rotor.damping_n_s_per_m",
            Param::Mass => "axes.mass_kg",
            Param::Eccentricity => "axes.eccentricity_um",
            Param::Clearance => "axes.clearance_um",
        }
    }

    /// The values the spec allows.
    fn allowed(&self) -> (f64, f64) {
        match self {
            Param::Damping => (0.0, 1e9),
            Param::Mass => MASS_KG_RANGE,
            Param::Eccentricity => (0.0, 1e4),
            Param::Clearance => CLEARANCE_UM_RANGE,
        }
    }

    fn from_name(s: &str) -> Option<Param> {
        Param::ALL.into_iter().find(|p| p.name() == s || p.spec_key() == s)
    }
}

/// A free parameter and its search range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Free {
    pub param: Param,
    pub min: f64,
    pub max: f64,
    /// Searched in `ln` (both ends > 0) rather than linearly.
    pub log: bool,
}

impl Free {
    /// The value at unit coordinate `u ∈ [0, 1]`.
    pub fn at(&self, u: f64) -> f64 {
        if self.log {
            (self.min.ln() + u * (self.max.ln() - self.min.ln())).exp()
        } else {
            self.min + u * (self.max - self.min)
        }
    }

    /// The unit coordinate of value `v`.
    pub fn to_unit(&self, v: f64) -> f64 {
        if self.log {
            (v.ln() - self.min.ln()) / (self.max.ln() - self.min.ln())
        } else {
            (v - self.min) / (self.max - self.min)
        }
    }

    pub fn describe(&self) -> serde_json::Value {
        serde_json::json!({"parameter": self.param.name(), "min": self.min, "max": self.max,
            "scale": if self.log { "log" } else { "linear" }})
    }
}

/// One target: an observable of one law at one speed, its value and weight.
#[derive(Debug, Clone, PartialEq)]
pub struct Target {
    pub law: String,
    /// Index into the base spec's laws.
    pub law_index: usize,
    pub speed_rad_s: f64,
    pub observable: Observable,
    /// Target value, µm (> 0).
    pub value: f64,
    pub weight: f64,
}

impl Target {
    /// Its column in `evaluations.csv`: `LAW_SPEEDrad_s_OBSERVABLE`.
    pub fn column(&self) -> String {
        format!("{}_{}rad_s_{}", self.law, self.speed_rad_s, self.observable.0)
    }
}

/// A validated fit.
#[derive(Debug, Clone, PartialEq)]
pub struct FitSpec {
    pub name: String,
    pub description: String,
    /// The fit file and its text.
    pub path: PathBuf,
    pub text: String,
    /// The base spec (its `[integration]` overridden by the fit file's) and its file.
    pub base: Spec,
    pub base_path: PathBuf,
    /// Values of the parameters not fitted (and starting values of the rest): the base spec's.
    pub fixed: Params,
    pub free: Vec<Free>,
    pub targets: Vec<Target>,
    pub search: SearchSettings,
    /// Objective margin of the near-best set.
    pub tolerance: f64,
    /// Grid points per axis of each 2-D slice (0: no slices).
    pub slice_points: u32,
    pub out: PathBuf,
}

impl FitSpec {
    /// The parameters at unit coordinates `u` (one per free parameter).
    pub fn params_at(&self, u: &[f64]) -> Params {
        let mut p = self.fixed;
        for (f, &v) in self.free.iter().zip(u) {
            p.set(f.param, f.at(v));
        }
        p
    }
}

const TOP_KEYS: &[&str] =
    &["name", "description", "spec", "paper_targets", "tolerance", "free", "target", "search", "integration", "output"];
const FREE_KEYS: &[&str] = &["parameter", "min", "max", "scale"];
const TARGET_KEYS: &[&str] = &["law", "speed_rad_s", "observable", "value", "weight"];
const SEARCH_KEYS: &[&str] =
    &["global_points", "population", "generations", "initial_step", "x_tol", "seed", "slice_points"];
const OUTPUT_KEYS: &[&str] = &["dir"];

/// CMA-ES's default population `4 + ⌊3 ln d⌋`, at least 8 (a batch that small costs little).
fn default_population(dim: u32) -> u32 {
    (4 + (3.0 * (dim as f64).ln()).floor() as u32).max(8)
}

fn bad(key: &str, v: impl std::fmt::Display, allowed: impl Into<String>) -> anyhow::Error {
    InputError::new(key, v, allowed).into()
}

fn check_keys(t: &Table, prefix: &str, allowed: &[&str]) -> Result<()> {
    for k in t.keys() {
        if !allowed.contains(&k.as_str()) {
            let best = allowed.iter().max_by(|a, b| strsim::jaro_winkler(k, a).total_cmp(&strsim::jaro_winkler(k, b)));
            let hint = best.map_or(String::new(), |b| format!("; did you mean `{prefix}{b}`?"));
            return Err(bad(&format!("{prefix}{k}"), "(a key)", format!("is not a key of a fit file{hint}")));
        }
    }
    Ok(())
}

fn number(t: &Table, key: &str, full: &str) -> Result<Option<f64>> {
    match t.get(key) {
        None => Ok(None),
        Some(Value::Integer(i)) => Ok(Some(*i as f64)),
        Some(Value::Float(f)) if f.is_finite() => Ok(Some(*f)),
        Some(v) => Err(bad(full, v, "must be a finite number")),
    }
}

fn uint(t: &Table, key: &str, full: &str, default: u32, lo: u32, hi: u32) -> Result<u32> {
    match t.get(key) {
        None => Ok(default),
        Some(Value::Integer(i)) if (lo as i64..=hi as i64).contains(i) => Ok(*i as u32),
        Some(v) => Err(bad(full, v, format!("must be an integer from {lo} to {hi}"))),
    }
}

fn string<'t>(t: &'t Table, key: &str, full: &str) -> Result<Option<&'t str>> {
    match t.get(key) {
        None => Ok(None),
        Some(Value::String(s)) => Ok(Some(s)),
        Some(v) => Err(bad(full, v, "must be a string")),
    }
}

fn tables<'t>(t: &'t Table, key: &str) -> Result<Vec<&'t Table>> {
    match t.get(key) {
        None => Ok(Vec::new()),
        Some(Value::Array(a)) => a
            .iter()
            .enumerate()
            .map(|(i, v)| {
                v.as_table().ok_or_else(|| bad(&format!("{key}[{i}]"), v, format!("must be a [[{key}]] table")))
            })
            .collect(),
        Some(v) => Err(bad(key, v, format!("must be an array of [[{key}]] tables"))),
    }
}

/// Reads and validates the fit file at `path` (its base spec too).
pub fn load(path: &Path) -> Result<FitSpec> {
    let text = read_text_bounded(path, MAX_SPEC_BYTES)
        .map_err(|e| bad("FIT", path.display(), format!("must be a readable fit file: {e}")))?;
    parse(&text, path)
}

/// Parses a fit file's text; `path` locates its base spec and names it in messages.
pub fn parse(text: &str, path: &Path) -> Result<FitSpec> {
    let shown = path.display().to_string();
    let t: Table = text.parse().map_err(|e: toml::de::Error| bad("FIT", &shown, format!("is not valid TOML: {e}")))?;
    check_keys(&t, "", TOP_KEYS)?;
    let name = string(&t, "name", "name")?
        .map(str::to_string)
        .unwrap_or_else(|| path.file_stem().map_or("fit".into(), |s| s.to_string_lossy().into_owned()));
    let description = string(&t, "description", "description")?.unwrap_or("").to_string();
    let rel = string(&t, "spec", "spec")?.ok_or_else(|| bad("spec", "(missing)", "must name the base sweep spec"))?;
    let base_path = super::beside(path, rel);
    let base_text = read_text_bounded(&base_path, MAX_SPEC_BYTES)
        .map_err(|e| bad("spec", rel, format!("must be a readable sweep spec ({}: {e})", base_path.display())))?;
    // The fit file's [integration] keys replace the base spec's.
    let mut base_table: Table =
        base_text.parse().map_err(|e: toml::de::Error| bad("spec", rel, format!("is not valid TOML: {e}")))?;
    let label = match t.get("integration") {
        None => base_path.display().to_string(),
        Some(Value::Table(over)) => {
            let it = base_table.entry("integration").or_insert_with(|| Value::Table(Table::new()));
            let Value::Table(it) = it else { return Err(bad("spec", rel, "has an `integration` that is not a table")) };
            for (k, v) in over {
                it.insert(k.clone(), v.clone());
            }
            format!("{} with [integration] of {shown}", base_path.display())
        }
        Some(v) => return Err(bad("integration", v, "must be a table of the spec's [integration] keys")),
    };
    let merged = toml::to_string(&base_table).context("writing the merged base spec")?;
    let base = crate::spec::parse(&merged, &label)?;
    let one = |vals: &[f64], p: Param| -> Result<f64> {
        match vals {
            [v] => Ok(*v),
            _ => Err(bad(
                "spec",
                rel,
                format!("has {} values of {}; a fit takes one (the value when not free)", vals.len(), p.spec_key()),
            )),
        }
    };
    let fixed = Params {
        damping_n_s_per_m: base.damping_n_s_per_m,
        mass_kg: one(&base.mass_kg, Param::Mass)?,
        eccentricity_um: one(&base.eccentricity_um, Param::Eccentricity)?,
        clearance_um: one(&base.clearance_um, Param::Clearance)?,
    };
    let mut free: Vec<Free> = Vec::new();
    for (i, f) in tables(&t, "free")?.into_iter().enumerate() {
        let k = |key: &str| format!("free[{i}].{key}");
        check_keys(f, &format!("free[{i}]."), FREE_KEYS)?;
        let pname =
            string(f, "parameter", &k("parameter"))?.ok_or_else(|| bad(&k("parameter"), "(missing)", "required"))?;
        let names: Vec<&str> = Param::ALL.iter().map(|p| p.name()).collect();
        let param = Param::from_name(pname)
            .ok_or_else(|| bad(&k("parameter"), pname, format!("must be one of {}", names.join(", "))))?;
        if free.iter().any(|g| g.param == param) {
            return Err(bad(&k("parameter"), pname, "each parameter may be free once"));
        }
        let (lo, hi) = param.allowed();
        let min = number(f, "min", &k("min"))?.ok_or_else(|| bad(&k("min"), "(missing)", "required"))?;
        let max = number(f, "max", &k("max"))?.ok_or_else(|| bad(&k("max"), "(missing)", "required"))?;
        if !(lo..=hi).contains(&min) {
            return Err(bad(&k("min"), min, format!("must be from {lo} to {hi} (as {})", param.spec_key())));
        }
        if !(max > min && max <= hi) {
            return Err(bad(&k("max"), max, format!("must be above min = {min} and at most {hi}")));
        }
        let log = match string(f, "scale", &k("scale"))?.unwrap_or("linear") {
            "linear" => false,
            "log" if min > 0.0 => true,
            "log" => return Err(bad(&k("scale"), "\"log\"", "needs min > 0")),
            s => return Err(bad(&k("scale"), s, "must be \"linear\" or \"log\"")),
        };
        free.push(Free { param, min, max, log });
    }
    if free.is_empty() {
        return Err(bad("free", "(none)", "must list at least one [[free]] parameter"));
    }
    let law_index = |law: &str, key: &str| -> Result<usize> {
        base.laws.iter().position(|l| l.name == law).ok_or_else(|| {
            let names: Vec<&str> = base.laws.iter().map(|l| l.name).collect();
            bad(key, law, format!("must be a law enabled in the base spec ({})", names.join(", ")))
        })
    };
    let mut targets = Vec::new();
    match string(&t, "paper_targets", "paper_targets")? {
        None => {}
        Some("table2") => {
            for r in &PAPER_TABLE2 {
                for law in ["hertz", "cubic"] {
                    for c in ["x", "y"] {
                        targets.push(Target {
                            law: law.into(),
                            law_index: law_index(law, "paper_targets")?,
                            speed_rad_s: r.speed_rad_s,
                            observable: Observable(if c == "x" { "x_peak_amp_um" } else { "y_peak_amp_um" }),
                            value: r.amplitude_um(law, c).expect("hertz/cubic × x/y"),
                            weight: 1.0,
                        });
                    }
                }
            }
        }
        Some(s) => return Err(bad("paper_targets", s, "must be \"table2\" (the twelve amplitudes of paper Table 2)")),
    }
    for (i, g) in tables(&t, "target")?.into_iter().enumerate() {
        let k = |key: &str| format!("target[{i}].{key}");
        check_keys(g, &format!("target[{i}]."), TARGET_KEYS)?;
        let law = string(g, "law", &k("law"))?.ok_or_else(|| bad(&k("law"), "(missing)", "required"))?;
        let law_index = law_index(law, &k("law"))?;
        let speed = number(g, "speed_rad_s", &k("speed_rad_s"))?
            .ok_or_else(|| bad(&k("speed_rad_s"), "(missing)", "required"))?;
        if !(speed > 0.0 && speed <= 1e5) {
            return Err(bad(&k("speed_rad_s"), speed, "must be a speed from 0 to 1e5 rad/s (as axes.speed_rad_s)"));
        }
        let obs =
            string(g, "observable", &k("observable"))?.ok_or_else(|| bad(&k("observable"), "(missing)", "required"))?;
        let observable = OBSERVABLES
            .iter()
            .find(|o| **o == obs)
            .map(|o| Observable(o))
            .ok_or_else(|| bad(&k("observable"), obs, format!("must be one of {}", OBSERVABLES.join(", "))))?;
        let value = number(g, "value", &k("value"))?.ok_or_else(|| bad(&k("value"), "(missing)", "required"))?;
        if value <= 0.0 {
            return Err(bad(&k("value"), value, "must be > 0 µm (the objective takes its logarithm)"));
        }
        let weight = number(g, "weight", &k("weight"))?.unwrap_or(1.0);
        if weight < 0.0 {
            return Err(bad(&k("weight"), weight, "must be >= 0"));
        }
        targets.push(Target { law: law.into(), law_index, speed_rad_s: speed, observable, value, weight });
    }
    if targets.is_empty() {
        return Err(bad("target", "(none)", "must list at least one [[target]], or paper_targets = \"table2\""));
    }
    if targets.iter().all(|t| t.weight == 0.0) {
        return Err(bad("target", "(every weight 0)", "at least one target needs a weight > 0"));
    }
    let tolerance = number(&t, "tolerance", "tolerance")?.unwrap_or(0.01);
    if tolerance < 0.0 {
        return Err(bad("tolerance", tolerance, "must be >= 0 (an objective margin; 0.01 ≈ 1 % RMS)"));
    }
    let empty = Table::new();
    let s = match t.get("search") {
        None => &empty,
        Some(Value::Table(s)) => s,
        Some(v) => return Err(bad("search", v, "must be a table")),
    };
    check_keys(s, "search.", SEARCH_KEYS)?;
    let dim = free.len() as u32;
    let search = SearchSettings {
        global_points: uint(s, "global_points", "search.global_points", 16 * dim, 0, 1 << 20)?,
        population: uint(s, "population", "search.population", default_population(dim), 2, 4096)?,
        generations: uint(s, "generations", "search.generations", 30, 0, 100_000)?,
        initial_step: number(s, "initial_step", "search.initial_step")?.unwrap_or(0.15),
        x_tol: number(s, "x_tol", "search.x_tol")?.unwrap_or(1e-6),
        seed: uint(s, "seed", "search.seed", 1, 0, u32::MAX)?,
    };
    if !(search.initial_step > 0.0 && search.initial_step <= 1.0) {
        return Err(bad("search.initial_step", search.initial_step, "must be in (0, 1] (a fraction of each range)"));
    }
    if search.x_tol < 0.0 {
        return Err(bad("search.x_tol", search.x_tol, "must be >= 0"));
    }
    let slice_points = uint(s, "slice_points", "search.slice_points", 21, 0, 1000)?;
    if slice_points == 1 {
        return Err(bad("search.slice_points", 1, "must be 0 (no slices) or from 2 to 1000"));
    }
    let o = match t.get("output") {
        None => &empty,
        Some(Value::Table(o)) => o,
        Some(v) => return Err(bad("output", v, "must be a table")),
    };
    check_keys(o, "output.", OUTPUT_KEYS)?;
    let out = match string(o, "dir", "output.dir")? {
        Some("") => return Err(bad("output.dir", "\"\"", "must be a non-empty path")),
        Some(d) => PathBuf::from(d),
        None => PathBuf::from("out").join(&name),
    };
    Ok(FitSpec {
        name,
        description,
        path: path.to_path_buf(),
        text: text.to_string(),
        base,
        base_path,
        fixed,
        free,
        targets,
        search,
        tolerance,
        slice_points,
        out,
    })
}
