//! `plot`: every figure of an output directory redrawn from its tables, after their checksums.

use super::memory_size;
use anyhow::Result;
use clap::{Args, ValueEnum};
use std::path::PathBuf;
use sweep_gpu::error::InputError;
use sweep_gpu::limits::MemoryLimit;
use sweep_gpu::plot::{AmplitudeScale, FigureSelection, PlotOptions};
use sweep_gpu::rundir::Verified;

/// `plot`: the directory, the slices drawn and the points shown.
#[derive(Args)]
pub struct PlotArgs {
    /// A directory written by `run`, `trace` or `static`.
    pub dir: PathBuf,
    /// Hold an axis at one of its values, e.g. `--fix clearance_um=40` (repeatable; the
    /// axes are speed_rad_s, clearance_um, eccentricity_um, mass_kg).
    #[arg(long, value_name = "AXIS=VALUE")]
    pub fix: Vec<String>,
    /// Draw one panel per value of this axis (small multiples), e.g. `--facet clearance_um`.
    #[arg(long, value_name = "AXIS")]
    pub facet: Option<String>,
    /// Amplitude axes and colour scales: log when the data span more than 30× (auto), or
    /// always linear or log.
    #[arg(long, value_enum, default_value = "auto")]
    pub amplitude_scale: AmplitudeScaleArg,
    /// Same as `--amplitude-scale log`.
    #[arg(long)]
    pub log_color: bool,
    /// A point_id whose x–y Poincaré section and spectra are drawn (repeatable; default:
    /// the point with the richest section, and the one with the richest spectrum). A point
    /// with no rows in spectra.csv (a failed one) is an error.
    #[arg(long = "point", value_name = "ID")]
    pub points: Vec<String>,
    /// Draw even if the CSV files do not match the sizes and SHA-256 in manifest.json.
    #[arg(long)]
    pub no_verify: bool,
    /// Memory drawing may take (e.g. 8G, 512M); each table is read whole, and a table whose
    /// drawing would take more is refused before it is read. Default: the memory available.
    #[arg(long, value_parser = memory_size)]
    pub memory_limit: Option<u64>,
}

/// `--amplitude-scale`: the command line's names for [`AmplitudeScale`].
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum AmplitudeScaleArg {
    Auto,
    Linear,
    Log,
}

impl From<AmplitudeScaleArg> for AmplitudeScale {
    fn from(a: AmplitudeScaleArg) -> Self {
        match a {
            AmplitudeScaleArg::Auto => AmplitudeScale::Auto,
            AmplitudeScaleArg::Linear => AmplitudeScale::Linear,
            AmplitudeScaleArg::Log => AmplitudeScale::Log,
        }
    }
}

/// `--fix AXIS=VALUE` as an axis column and a number.
fn parse_fix(text: &str) -> Result<(String, f64), InputError> {
    let (axis, value) = text
        .split_once('=')
        .ok_or_else(|| InputError::new("--fix", text, "must be AXIS=VALUE, e.g. clearance_um=40"))?;
    let v: f64 = value.trim().parse().map_err(|_| {
        InputError::new(format!("--fix {}", axis.trim()), value, "must be a number (a value of the axis)")
    })?;
    Ok((axis.trim().to_string(), v))
}

/// Draws the figures and the report page of `a.dir`.
pub fn run(a: PlotArgs) -> Result<()> {
    let PlotArgs { dir, fix, facet, amplitude_scale, log_color, points, no_verify, memory_limit } = a;
    let selection = FigureSelection {
        fix: fix.iter().map(|f| parse_fix(f)).collect::<Result<_, _>>()?,
        facet,
        amplitude_scale: if log_color { AmplitudeScale::Log } else { amplitude_scale.into() },
    };
    let memory_limit = Some(MemoryLimit::from_flag(memory_limit));
    let opts = PlotOptions { selection, points, memory_limit, ..PlotOptions::default() };
    // Held while drawing: a run replacing `dir` waits for it.
    let _reading = sweep_gpu::rundir::read_lock(&dir)?;
    sweep_gpu::output::remove_stale_temporaries(&dir.join(sweep_gpu::format::FIGURES_DIR));
    if !no_verify {
        match sweep_gpu::rundir::verify(&dir)? {
            Verified::NoChecksums => eprintln!(
                "note: {} predates checksums; the CSV files are not verified",
                dir.join(sweep_gpu::format::MANIFEST_JSON).display()
            ),
            // A run's tables without its manifest: drawn, but not silently.
            Verified::NoManifest
                if [sweep_gpu::format::POINTS_CSV, sweep_gpu::format::POINTS_PARQUET]
                    .iter()
                    .any(|t| dir.join(t).is_file()) =>
            {
                eprintln!(
                    "warning: {} has no manifest.json, so its tables are drawn unverified (they may be edited \
                         or of several runs)",
                    dir.display()
                )
            }
            Verified::NoManifest | Verified::Files(_) => {}
        }
    }
    let drawn = sweep_gpu::plot::draw_dir(&dir, &opts)?;
    let files = &drawn.files;
    if files.is_empty() {
        return Err(
            InputError::new("DIR", dir.display(), "must hold points.csv, trace.csv or the static CSV files").into()
        );
    }
    println!("wrote {} figures into {}", files.len(), dir.join(sweep_gpu::format::FIGURES_DIR).display());
    let page = sweep_gpu::plot::page::write_report(&dir, &drawn)?;
    println!("wrote {}", page.display());
    Ok(())
}
