//! `static`: the paper's statics and the static equilibrium of any cases, from flags or a spec.

use super::{figures, load_spec, LawChoice};
use anyhow::Result;
use clap::Args;
use std::path::PathBuf;
use sweep_gpu::error::InputError;
use sweep_gpu::model::{Bearing, ContactLaw};
use sweep_gpu::output::ensure_dir;

/// `static`: the cases are every (law, mass, clearance) of the flags' lists, or of a spec's
/// laws and axes; the bearing is the SKF 6312 with any flag's value, or the spec's.
#[derive(Args)]
#[command(allow_negative_numbers = true)]
pub struct StaticArgs {
    /// Output directory for the Fig. 3/4 CSV files and figures.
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
    ensure_dir(&a.out)?;
    print!("{}", sweep_gpu::report::static_report(&bearing, &cases, &a.out)?);
    if let Some(csv) = &a.csv {
        if let Some(parent) = csv.parent().filter(|p| !p.as_os_str().is_empty()) {
            ensure_dir(parent)?;
        }
        sweep_gpu::report::write_cases_csv(csv, &cases)?;
        println!("Wrote {} ({} cases)", csv.display(), cases.len());
    }
    figures(&a.out)
}
