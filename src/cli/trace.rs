//! `trace`: one trajectory per law at each speed, with its figures.

use super::{command_line, LawChoice};
use anyhow::Result;
use clap::Args;
use std::path::PathBuf;

/// `trace`: the rotor, the speeds and the integration of each trace.
#[derive(Args)]
#[command(allow_negative_numbers = true)]
pub struct TraceArgs {
    /// Contact law(s), with the paper's per-ball coefficients.
    #[arg(long, value_enum, default_value = "both")]
    pub law: LawChoice,
    /// Shaft speed(s) ω in rad/s (comma-separated): one directory per speed,
    /// OUT/trace_<speed>rad_s/ with trace.csv, figures/ and manifest.json.
    #[arg(long, value_delimiter = ',', required = true)]
    pub speed_rad_s: Vec<f64>,
    /// Rotor mass in kg.
    #[arg(long, default_value_t = 500.0)]
    pub mass_kg: f64,
    /// Viscous damping in N·s/m.
    #[arg(long, default_value_t = 5000.0)]
    pub damping_n_s_per_m: f64,
    /// Mass offset (eccentricity) in µm.
    #[arg(long, default_value_t = 20.0)]
    pub eccentricity_um: f64,
    /// Radial internal clearance 2δ0 in µm.
    #[arg(long, default_value_t = 20.0)]
    pub clearance_um: f64,
    /// Steps per shaft revolution (raised to the stability floor when below it).
    #[arg(long, default_value_t = 256)]
    pub steps_per_rev: u32,
    /// Revolutions of transient discarded before recording.
    #[arg(long, default_value_t = 300)]
    pub transient_revs: u64,
    /// Revolutions recorded.
    #[arg(long, default_value_t = 20)]
    pub record_revs: u64,
    /// Output directory.
    #[arg(long, default_value = "out/trace")]
    pub out: PathBuf,
}

/// Writes one trace directory per speed.
pub fn run(a: &TraceArgs) -> Result<()> {
    let laws = a.law.laws();
    let request = sweep_gpu::trace::TraceRequest {
        laws,
        mass_kg: a.mass_kg,
        damping_n_s_per_m: a.damping_n_s_per_m,
        eccentricity_um: a.eccentricity_um,
        clearance_um: a.clearance_um,
        settings: sweep_gpu::trace::TraceSettings {
            speed_rad_s: a.speed_rad_s.first().copied().unwrap_or(f64::NAN),
            steps_per_rev: a.steps_per_rev,
            transient_revs: a.transient_revs,
            record_revs: a.record_revs,
        },
    };
    let dirs = sweep_gpu::trace::write_speeds(&request, &a.speed_rad_s, &a.out, command_line()?, &mut |line| {
        println!("{line}")
    })?;
    for d in dirs {
        println!("Wrote {} (trace.csv, manifest.json, figures/, report.html)", d.display());
    }
    Ok(())
}
