//! `static`: the paper's statics and the static equilibrium of any cases, from flags or a spec.

use super::{figures, load_spec, LawChoice};
use anyhow::{Context, Result};
use clap::Args;
use std::path::{Path, PathBuf};
use sweep_gpu::error::InputError;
use sweep_gpu::model::{Bearing, ContactLaw};
use sweep_gpu::output::ensure_dir;

/// `static`: the cases are every (law, mass, clearance) of the flags' lists, or of a spec's
/// laws and axes; the bearing is the SKF 6312 with any flag's value, or the spec's.
#[derive(Args)]
#[command(allow_negative_numbers = true)]
pub struct StaticArgs {
    /// Output directory for the Fig. 3/4 CSV files and figures: new, empty, or an earlier
    /// `static`'s (its static.json lists what it wrote; nothing else is ever written over).
    #[arg(long, default_value = "out/static")]
    pub out: PathBuf,
    /// Take bearing, laws, rotor gravity and the cases from this sweep spec: one case per
    /// (law, mass_kg, clearance_um) of its axes (speed and eccentricity do not enter statics).
    #[arg(long, value_name = "FILE", conflicts_with_all = ["mass_kg", "clearance_um", "law", "n_balls",
        "ball_diameter_mm", "inner_race_radius_mm", "outer_race_radius_mm", "inner_conformity",
        "outer_conformity", "elastic_modulus_gpa", "poisson_ratio", "contact_pressure_limit_mpa", "gravity_m_s2"])]
    pub spec: Option<PathBuf>,
    /// Write one row per case to this CSV file.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Rotor mass(es) in kg (comma-separated).
    #[arg(long, value_delimiter = ',', default_values_t = [500.0])]
    pub mass_kg: Vec<f64>,
    /// Radial internal clearance(s) 2δ0 in µm (comma-separated).
    #[arg(long, value_delimiter = ',', default_values_t = [20.0])]
    pub clearance_um: Vec<f64>,
    /// Contact law(s), with the paper's per-ball coefficients.
    #[arg(long, value_enum, default_value = "both")]
    pub law: LawChoice,
    /// Gravity along +y, m/s².
    #[arg(long, default_value_t = 9.81)]
    gravity_m_s2: f64,
    /// Number of balls (default: SKF 6312's 8).
    #[arg(long)]
    pub n_balls: Option<u32>,
    /// Ball diameter, mm (default 22.02).
    #[arg(long)]
    pub ball_diameter_mm: Option<f64>,
    /// Inner raceway radius at the groove bottom, mm (default 36.81).
    #[arg(long)]
    pub inner_race_radius_mm: Option<f64>,
    /// Outer raceway radius at the groove bottom, mm (default 58.835).
    #[arg(long)]
    pub outer_race_radius_mm: Option<f64>,
    /// Inner groove conformity, groove radius / ball diameter (default 0.52).
    #[arg(long)]
    pub inner_conformity: Option<f64>,
    /// Outer groove conformity (default 0.53).
    #[arg(long)]
    pub outer_conformity: Option<f64>,
    /// Young's modulus of balls and rings, GPa (default 207).
    #[arg(long)]
    pub elastic_modulus_gpa: Option<f64>,
    /// Poisson's ratio of balls and rings (default 0.3).
    #[arg(long)]
    pub poisson_ratio: Option<f64>,
    /// Contact pressure limit, MPa (default 4200, ISO 76).
    #[arg(long)]
    pub contact_pressure_limit_mpa: Option<f64>,
}

/// `static`: the bearing and cases from the flags or the spec, the report, the cases' CSV.
pub fn run(a: &StaticArgs) -> Result<()> {
    use sweep_gpu::statics::static_cases;
    let (bearing, laws, gravity, masses, clearances) = match &a.spec {
        Some(path) => {
            let spec = load_spec(path)?;
            let laws: Vec<ContactLaw> = spec.laws.iter().map(|l| l.law).collect();
            (spec.bearing, laws, spec.gravity_m_s2, spec.mass_kg, spec.clearance_um)
        }
        None => {
            let mut b = Bearing::SKF_6312;
            let set = |slot: &mut f64, v: Option<f64>| {
                if let Some(v) = v {
                    *slot = v
                }
            };
            if let Some(n) = a.n_balls {
                b.n_balls = n;
            }
            set(&mut b.ball_diameter_mm, a.ball_diameter_mm);
            set(&mut b.inner_race_radius_mm, a.inner_race_radius_mm);
            set(&mut b.outer_race_radius_mm, a.outer_race_radius_mm);
            set(&mut b.inner_conformity, a.inner_conformity);
            set(&mut b.outer_conformity, a.outer_conformity);
            set(&mut b.elastic_modulus_gpa, a.elastic_modulus_gpa);
            set(&mut b.poisson_ratio, a.poisson_ratio);
            set(&mut b.contact_pressure_limit_mpa, a.contact_pressure_limit_mpa);
            // The library names the field; the command line names its flag.
            b.validate("").map_err(|e| InputError { key: format!("--{}", e.key.replace('_', "-")), ..e })?;
            let laws = a.law.laws();
            (b, laws, a.gravity_m_s2, a.mass_kg.clone(), a.clearance_um.clone())
        }
    };
    let cases = static_cases(&bearing, &laws, gravity, &masses, &clearances).map_err(|e| {
        // The library names its argument; the command line names its flag (or the spec).
        let key = match (&a.spec, e.key.as_str()) {
            (Some(_), "cases") => "--spec".to_string(),
            (None, "cases") => "--mass-kg".to_string(),
            (_, k) => format!("--{}", k.replace('_', "-")),
        };
        InputError { key, ..e }
    })?;
    // Both targets are checked before anything is written, so a refusal leaves `--out` as it
    // was; a `--csv` inside `--out` is one of static's files there, marked like the others.
    if let Some(csv) = &a.csv {
        sweep_gpu::output::check_replaceable(csv).with_context(|| format!("writing {}", csv.display()))?;
    }
    claim(&a.out)?;
    ensure_dir(&a.out)?;
    print!("{}", sweep_gpu::report::static_report(&bearing, &cases, &a.out)?);
    if let Some(csv) = &a.csv {
        if let Some(parent) = csv.parent().filter(|p| !p.as_os_str().is_empty()) {
            ensure_dir(parent)?;
        }
        sweep_gpu::report::write_cases_csv(csv, &cases)?;
        println!("Wrote {} ({} cases)", csv.display(), cases.len());
    }
    figures(&a.out)?;
    mark(&a.out)
}

/// Refuses `out` unless it is absent, empty, or holds only what an earlier `static` wrote there,
/// unchanged (its `static.json` lists each file with its digest). A `run` directory (its
/// `manifest.json`) or a user's file is never written over.
fn claim(out: &Path) -> Result<()> {
    use sweep_gpu::format::{MANIFEST_JSON, STATIC_JSON};
    let refuse = |why: String| -> anyhow::Error { InputError::new("--out", out.display(), why).into() };
    let Ok(meta) = std::fs::symlink_metadata(out) else { return Ok(()) };
    if !meta.is_dir() {
        return Err(refuse("is not a directory".into()));
    }
    let (present, dirs) = files_of(out)?;
    if let Some(name) = dirs.first() {
        return Err(refuse(format!("holds the directory {name}/, which `static` did not write")));
    }
    if present.is_empty() {
        return Ok(());
    }
    if out.join(MANIFEST_JSON).exists() {
        return Err(refuse(format!(
            "is a run directory ({MANIFEST_JSON}); `static` writes a directory of its own, so choose another --out"
        )));
    }
    let marker = out.join(STATIC_JSON);
    let listed: Vec<sweep_gpu::provenance::FileDigest> = match std::fs::read_to_string(&marker) {
        Ok(text) => serde_json::from_str::<serde_json::Value>(&text)
            .ok()
            .and_then(|v| serde_json::from_value(v["files"].clone()).ok())
            .ok_or_else(|| refuse(format!("has a {STATIC_JSON} that does not list its files")))?,
        Err(_) => Vec::new(),
    };
    for f in &present {
        match listed.iter().find(|l| l.path == f.path) {
            Some(l) if l == f => {}
            Some(_) => {
                return Err(refuse(format!("holds {}, changed since `static` wrote it; move it away first", f.path)))
            }
            None => return Err(refuse(format!("holds {}, which no {STATIC_JSON} shows `static` wrote", f.path))),
        }
    }
    Ok(())
}

/// The digests of every file of `out` but its `static.json` (`figures/` included, sorted by
/// path), and the names of any other directories in it.
fn files_of(out: &Path) -> Result<(Vec<sweep_gpu::provenance::FileDigest>, Vec<String>)> {
    use sweep_gpu::format::{FIGURES_DIR, STATIC_JSON};
    let (mut files, mut dirs) = (Vec::new(), Vec::new());
    for e in std::fs::read_dir(out)? {
        let name = e?.file_name().to_string_lossy().into_owned();
        let p = out.join(&name);
        if name == FIGURES_DIR {
            files.extend(sweep_gpu::results::digest_tree(out, FIGURES_DIR)?);
        } else if std::fs::symlink_metadata(&p)?.is_dir() {
            dirs.push(name);
        } else if name != STATIC_JSON {
            files.push(sweep_gpu::provenance::FileDigest::of_top_level(&p)?);
        }
    }
    files.sort_by(|a, b| a.path.cmp(&b.path));
    dirs.sort();
    Ok((files, dirs))
}

/// Writes `out/static.json`: every file of `out` (static's own, all just written).
fn mark(out: &Path) -> Result<()> {
    let (files, _) = files_of(out)?;
    let marker =
        serde_json::json!({ "tool": "sweep-gpu static", "version": env!("CARGO_PKG_VERSION"), "files": files });
    sweep_gpu::output::write_atomic(&out.join(sweep_gpu::format::STATIC_JSON), |w| {
        serde_json::to_writer_pretty(&mut *w, &marker)?;
        Ok(())
    })
}
