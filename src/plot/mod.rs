//! Module `plot`: PNG (and SVG) figures regenerated from the CSV files a run leaves in a directory.
//!
//! It reads only the CSV files (never the integrator), through `csv`, draws with `plotters`
//! and an embedded font, and takes trace spectra from [`crate::observe`].
//!
//! # Entry points
//! * [`plot_dir`] looks at which CSV files exist in `dir` and writes every figure they
//!   support into `dir/figures/`; it returns the files written (PNG, plus SVG when
//!   [`PlotOptions::svg`] is set).
//! * [`plot_points`], [`plot_poincare`], [`plot_spectra`], [`plot_trace`], [`plot_static`]
//!   do one input file each (the binary calls them at the end of each command).
//!
//! # Slices and small multiples
//! Every family draws one figure per slice (file names are stable: they depend only on the
//! data and the selection, never on time or order). [`PlotOptions::selection`]
//! (`plot --fix AXIS=VALUE --facet AXIS --amplitude-scale`, or `[output.figures]` of the spec)
//! chooses the slice: axes named in `fix` are held at that value (which must be one of the
//! axis's values); the `facet` axis is drawn as small multiples, one panel per value; maps
//! show the first two remaining swept axes (in the order speed, clearance, eccentricity,
//! mass; the earlier one horizontal), speed figures show speed; without a `facet`, the next
//! remaining swept axis (2 to [`crate::spec::MAX_FACETS`] values) becomes the facet; any axis
//! still left is pinned at its *first* value. Every subtitle states what is fixed, and the
//! file name ends in `_by-FACET` and `_AXIS-VALUE` for each axis the user fixed
//! (`SUFFIX` below; decimal point written `p`). Panels of one figure share one colour scale
//! or one y range. Axes `A`, `B` are axis keys (`speed`, `clearance`, `eccentricity`,
//! `mass`), `C` ∈ {x, y}. Single-panel figures are [`FIGURE_SIZE`] (1200 × 800 px); small
//! multiples 560 × 400 px per panel plus the title and the 270 px legend column; the two-panel
//! trace and stiffness figures [`TALL_FIGURE_SIZE`] (1200 × 1000 px). The SVG has the same
//! size in px.
//!
//! Amplitude axes and colour scales are log when the values span more than
//! [`crate::spec::AUTO_LOG_SPAN`]× (`amplitude_scale = "auto"`), or always `linear` / `log`.
//! Map axes with few evenly spaced values are drawn at their coordinates with a tick per
//! value; few unevenly spaced ones (10, 20, 40 µm) as equal bands, the label saying
//! ", categorical" (equal bands, not to scale); many values at their coordinates. Cells end at the midpoints.
//!
//! From `points.csv` (panels: law × direction, one row per facet value):
//! * `amplitude_C_A-B[SUFFIX].png`: heatmap of the C half peak-to-peak amplitude, viridis
//!   colour bar in µm. Hatched grey cells: status nan/diverged; white: no row; small black
//!   cross: the deformation left the law's validity range.
//! * `amplitude-reldiff_C_A-B[SUFFIX].png`: (Hertz − cubic) / Hertz of the same amplitude in %,
//!   one panel per direction; diverging blue–white–red colour bar symmetric about 0, limits the
//!   98th percentile of |difference| (cells beyond take the end colours and are counted in a
//!   note); empty cells outlined grey; a zero Hertz amplitude blank with a dash.
//! * `motion_A-B[SUFFIX].png`: motion-type map (P1…P8, torus, torus/P2…P8, chaotic,
//!   unsettled, undetermined) with fixed categorical colours (the same in every figure;
//!   unsettled mid grey, undetermined light grey) and a legend of the classes present;
//!   failed runs (`status` nan/diverged, `motion` = `failed`) hatched. The class is read
//!   from `motion` alone (`subharmonic_order` is not needed).
//! * `lyap1_A-B[SUFFIX].png`: largest Lyapunov exponent λ1 (`lyap1_per_s`), diverging colour
//!   bar in 1/s (blue < 0 < red), symmetric limits at the 98th percentile of |λ1| (beyond:
//!   end colours, counted in a note). Dot-stippled cells: |λ1| ≤ its standard error
//!   (`lyap1_stderr_per_s`), sign inconclusive. White outlined cells with a dash: run ok but
//!   λ1 not computed. Only where some row has λ1 (files without the column or with it all
//!   empty get no λ1 map; a law/direction without any λ1 gets no panel).
//! * `freq-amp_C[SUFFIX].png`: frequency–amplitude curves (paper Figs. 9–11): C amplitude
//!   against speed, one panel per facet value on one y range; Hertz solid, cubic dashed,
//!   power dotted; colour = sweep direction (run-up blue, run-down vermilion, independent
//!   black) when there are several, else the law's colour; curves break at failed runs and
//!   missing speeds; black × = validity range exceeded; with `jumps.csv` beside it, each
//!   jump an arrow from the point before to the point after and the hysteresis band shaded
//!   (several bands: strips along the top, Hertz dark grey, cubic light grey).
//!
//! From `poincare.csv` (when more than one speed is present):
//! * `bifurcation_C[SUFFIX].png`: stroboscopic C against speed, one panel per law and facet
//!   value; run-up blue rings, run-down vermilion dots of the same size (inside the rings
//!   where the branches coincide), independent black dots. With a single direction and λ1
//!   in `points.csv` beside it (joined on `point_id`, `law`, `direction`), every sample is
//!   instead a disc coloured by its point's λ1 (diverging map, limits the 98th percentile of
//!   |λ1|, colour bar in 1/s; points without λ1 grey).
//! * `poincare-xy.png`: x–y Poincaré sections (one dot per revolution) of the points in
//!   [`PlotOptions::points`] (`plot --point ID`), or else of the point whose first law has
//!   the most distinct samples; one panel per point and law.
//!
//! From `spectra.csv` (optional):
//! * `spectrum-map_C[SUFFIX].png`: spectral cascade, amplitude (log viridis colour, µm,
//!   floor 10⁻³ of the maximum) over speed × frequency order (160 bins up to
//!   [`PlotOptions::max_order`], largest amplitude per bin), one panel per law and direction
//!   (only when ≥ 2 speeds; needs `points.csv` beside it for the speeds). With
//!   `output.spectra = "peaks"` (from `manifest.json`) a note says that the orders between
//!   the peaks are drawn at the floor.
//! * `spectrum-point.png`: the spectra of x and y of chosen points (one point: x above y;
//!   several: a row of x and y per point, titled by its parameters), every law at its
//!   parameters overlaid (Hertz solid, cubic dashed), log amplitude over four decades below
//!   the largest, dashed marks at 1×, Nbκ (the run's bearing, from `manifest.json`), 2Nbκ
//!   and 1/2, 1/3, 1/4. A full spectrum is a line; peaks (`output.spectra = "peaks"`) are
//!   stems with a marker at each peak. The points of [`PlotOptions::points`] (`plot --point
//!   ID`), or else the point of the first law with the most spectral rows at 1 % or more of
//!   its largest (`src/plot/spectra.rs`).
//!
//! From `trace.csv` (three figures per speed in the file):
//! * `trace-time_SPEED.png`: x and y time histories over the last
//!   [`PlotOptions::trace_revolutions`] revolutions, all laws overlaid (paper Figs. 6–8,
//!   left); `SPEED` is e.g. `300rad_s`.
//! * `trace-spectrum_SPEED.png`: one-sided amplitude spectra of x and y computed here with
//!   an FFT over the last whole number of shaft revolutions (rectangular window, mean
//!   removed, so `A cos(kωt)` shows as `A`; DC excluded), x axis in orders of shaft speed
//!   up to [`PlotOptions::max_order`], log amplitude axis over four decades below the
//!   largest peak, dashed marks at 1×, the ball-pass order Nbκ (of the SKF 6312, the trace
//!   command's bearing) and 2Nbκ, and the subharmonics 1/2, 1/3, 1/4.
//! * `trace-orbit_SPEED.png`: the x–y orbit over the revolutions shown (Hertz solid, cubic
//!   dashed) with the position once per revolution (the Poincaré section) as dots.
//!
//! From the `static` command:
//! * `static_force-deformation.png` (from `fig3_force_deformation.csv`): radial force
//!   against radial deformation, Hertz and cubic fits (paper Fig. 3).
//! * `static_stiffness-force.png` (from `fig4_stiffness_force.csv`): radial stiffness
//!   against radial force, Hertz, cubic and the design-manual Eq. 3 (paper Fig. 4), with
//!   a lower panel of the deviation of each model from Eq. 3 in %.
//!
//! Text is drawn with DejaVu Sans embedded in the binary (`assets/fonts/`, licence beside
//! it), so figures are identical on a machine without system fonts. Every file is written
//! to a temporary name in the same directory and then renamed.
//!
//! # The report page
//! [`page::write_report`] writes `report.html` beside the tables (`run` and `plot` call it):
//! run summary, the manifest's key facts and notes, the flagged points, the jumps and
//! Table 2 tables when present, and every figure of `figures/` with its one-line caption.
//!
//! # Modules
//! Widgets: `heatmap` (cells, colour bars, axes), `panel` (line/scatter charts); figure
//! families: `maps`, `curves`, `spectra`, `trace`, `statics`, `basins`; `select` the slice
//! a family draws; `data` and `csvio` the readers; `style` fonts, colours and output.

mod basins;
mod csvio;
pub use csvio::{open_table, table_file};
mod curves;
mod data;
mod error;
mod heatmap;
mod maps;
mod objective;
mod options;
pub mod page;
mod panel;
mod select;
pub mod spectra;
mod statics;
mod style;
mod trace;

#[cfg(test)]
mod tests;

use crate::limits::MemoryLimit;
use std::path::{Path, PathBuf};

pub use crate::spec::{AmplitudeScale, FigureSelection};
/// The reader of `points.csv`, shared with [`crate::jumps`].
pub(crate) use data::load_points;
pub use error::PlotError;
pub use options::{PlotOptions, RunSpectra, FIGURE_SIZE, TALL_FIGURE_SIZE};
pub use style::Drawn;

/// The file names `plot_dir` looks for, and its figures directory (the on-disk format's).
pub use crate::format::{
    BASINS_CSV, FIG3_CSV, FIG4_CSV, FIGURES_DIR, POINCARE_CSV, POINTS_CSV, SPECTRA_CSV, TRACE_CSV,
};

/// Writes every figure that the CSV files present in `dir` support into `dir/figures/`.
///
/// Files that are absent are skipped silently; a file that is present but lacks a needed
/// column, or holds a malformed value, is an error naming the file and the column; a
/// selection the values do not allow is an input error naming the option.
/// Returns the paths written, in a deterministic order.
pub fn plot_dir(dir: &Path, opts: &PlotOptions) -> Result<Vec<PathBuf>, PlotError> {
    Ok(draw_dir(dir, opts)?.files)
}

/// [`plot_dir`], returning the figures with their captions too (for [`page::write_report`]).
pub fn draw_dir(dir: &Path, opts: &PlotOptions) -> Result<Drawn, PlotError> {
    check_memory(dir, &opts.memory_limit.unwrap_or_else(MemoryLimit::available))?;
    let out = dir.join(FIGURES_DIR);
    let mut written = Drawn::default();
    let mut add = |d: Drawn| {
        written.files.extend(d.files);
        written.figures.extend(d.figures);
    };
    let p = dir.join(POINTS_CSV);
    if table_file(&p).is_some() {
        add(draw_points(&p, &out, opts)?);
    }
    // Harmonic-balance branches without time-integration points (mode = "harmonic-balance");
    // with points, they are drawn over the points' curves.
    if table_file(&dir.join(POINTS_CSV)).is_none() && dir.join(crate::format::BRANCHES_CSV).is_file() {
        let hb = data::Balance::load(dir)?;
        let mut d = Drawn::default();
        style::ensure_dir(&out)?;
        curves::freq_amp(&[], &[], &hb, &out, opts, &mut d)?;
        add(d);
    }
    let p = dir.join(POINCARE_CSV);
    if table_file(&p).is_some() {
        add(draw_poincare(&p, &out, opts)?);
    }
    let p = dir.join(SPECTRA_CSV);
    if table_file(&p).is_some() {
        add(draw_spectra(&p, &out, opts)?);
    }
    let p = dir.join(BASINS_CSV);
    if table_file(&p).is_some() {
        let rows = basins::load_basins(&p)?;
        let mut d = Drawn::default();
        style::ensure_dir(&out)?;
        basins::basin_maps(&rows, &out, opts, &mut d)?;
        add(d);
    }
    let p = dir.join(TRACE_CSV);
    if p.is_file() {
        let rows = data::load_trace(&p)?;
        let mut d = Drawn::default();
        style::ensure_dir(&out)?;
        trace::trace_figures(&rows, &out, opts, &mut d)?;
        add(d);
    }
    let p = dir.join(crate::format::FIT_EVALUATIONS_CSV);
    if p.is_file() {
        let mut d = Drawn::default();
        style::ensure_dir(&out)?;
        objective::objective_slices(&p, &out, opts, &mut d)?;
        add(d);
    }
    let f3 = dir.join(FIG3_CSV);
    let f4 = dir.join(FIG4_CSV);
    if f3.is_file() || f4.is_file() {
        add(draw_static(
            Some(f3.as_path()).filter(|p| p.is_file()),
            Some(f4.as_path()).filter(|p| p.is_file()),
            &out,
            opts,
        )?);
    }
    Ok(written)
}

/// Heatmaps, difference maps, motion-type maps, λ1 maps and frequency–amplitude curves
/// from a `points.csv` file, written into `out_dir` (created if needed).
pub fn plot_points(points_csv: &Path, out_dir: &Path, opts: &PlotOptions) -> Result<Vec<PathBuf>, PlotError> {
    Ok(draw_points(points_csv, out_dir, opts)?.files)
}

/// An ensemble run's maps, curves and spectra show its first initial state: keeps its rows.
fn first_initial_state(rows: &mut Vec<data::PointRow>) {
    if let Some(first) = rows.first().and_then(|r| r.initial_state.clone()) {
        rows.retain(|r| r.initial_state.as_deref() == Some(first.as_str()));
    }
}

fn draw_points(points_csv: &Path, out_dir: &Path, opts: &PlotOptions) -> Result<Drawn, PlotError> {
    let mut rows = data::load_points(points_csv)?;
    first_initial_state(&mut rows);
    let mut written = Drawn::default();
    style::ensure_dir(out_dir)?;
    maps::amplitude_maps(&rows, out_dir, opts, &mut written)?;
    maps::motion_maps(&rows, out_dir, opts, &mut written)?;
    maps::lyap_maps(&rows, out_dir, opts, &mut written)?;
    // The jumps of continuation curves, marked on the frequency–amplitude curves when the
    // run wrote them.
    let jumps_csv = points_csv.parent().unwrap_or_else(|| Path::new(".")).join(crate::format::JUMPS_CSV);
    let jumps = if jumps_csv.is_file() { data::load_jumps(&jumps_csv)? } else { Vec::new() };
    let hb = data::Balance::load(points_csv.parent().unwrap_or_else(|| Path::new(".")))?;
    curves::freq_amp(&rows, &jumps, &hb, out_dir, opts, &mut written)?;
    Ok(written)
}

/// Bifurcation diagrams from a `poincare.csv` file, coloured by λ1 when `points.csv` in
/// the same directory has it (that file is then read too; without it the diagrams are
/// drawn by direction only).
pub fn plot_poincare(poincare_csv: &Path, out_dir: &Path, opts: &PlotOptions) -> Result<Vec<PathBuf>, PlotError> {
    Ok(draw_poincare(poincare_csv, out_dir, opts)?.files)
}

fn draw_poincare(poincare_csv: &Path, out_dir: &Path, opts: &PlotOptions) -> Result<Drawn, PlotError> {
    let rows = data::load_poincare(poincare_csv)?;
    let points_csv = poincare_csv.parent().unwrap_or_else(|| Path::new(".")).join(POINTS_CSV);
    let lyap = if table_file(&points_csv).is_some() {
        curves::lyap_by_point(&data::load_points(&points_csv)?)
    } else {
        Default::default()
    };
    let mut written = Drawn::default();
    style::ensure_dir(out_dir)?;
    curves::bifurcation(&rows, &lyap, out_dir, opts, &mut written)?;
    curves::poincare_sections(&rows, out_dir, opts, &mut written)?;
    Ok(written)
}

/// Spectral cascades (amplitude over speed × order) and the per-point spectrum figure from a
/// `spectra.csv` file. The speed and the other parameters of each `point_id` are read from
/// `points.csv` in the same directory when it exists (without it no figure is drawn), whether
/// the file holds full spectra or peaks from `manifest.json` there ([`spectra`]).
pub fn plot_spectra(spectra_csv: &Path, out_dir: &Path, opts: &PlotOptions) -> Result<Vec<PathBuf>, PlotError> {
    Ok(draw_spectra(spectra_csv, out_dir, opts)?.files)
}

fn draw_spectra(spectra_csv: &Path, out_dir: &Path, opts: &PlotOptions) -> Result<Drawn, PlotError> {
    let spectra = data::load_spectra(spectra_csv)?;
    let points_csv = spectra_csv.parent().unwrap_or_else(|| Path::new(".")).join(POINTS_CSV);
    let mut written = Drawn::default();
    if table_file(&points_csv).is_none() {
        return Ok(written);
    }
    let mut points = data::load_points(&points_csv)?;
    first_initial_state(&mut points);
    style::ensure_dir(out_dir)?;
    let info =
        opts.run_spectra.unwrap_or_else(|| RunSpectra::of_dir(spectra_csv.parent().unwrap_or_else(|| Path::new("."))));
    let peaks_note = match info.kind {
        Some(crate::spec::Spectra::Peaks(k)) => {
            Some(format!("spectra.csv holds the {k} largest peaks per point and coordinate: other orders at the floor"))
        }
        _ => None,
    };
    maps::spectrum_maps(&points, &spectra, peaks_note, out_dir, opts, &mut written)?;
    spectra::point_spectra(&points, &spectra, &info, out_dir, opts, &mut written)?;
    Ok(written)
}

/// Basin-of-attraction maps (x0–y0 plane coloured by attractor id), one per parameter set of
/// a `basins.csv` file.
pub fn plot_basins(basins_csv: &Path, out_dir: &Path, opts: &PlotOptions) -> Result<Vec<PathBuf>, PlotError> {
    let rows = basins::load_basins(basins_csv)?;
    let mut written = Drawn::default();
    style::ensure_dir(out_dir)?;
    basins::basin_maps(&rows, out_dir, opts, &mut written)?;
    Ok(written.files)
}

/// Time-history and spectrum figures from a `trace.csv` file.
pub fn plot_trace(trace_csv: &Path, out_dir: &Path, opts: &PlotOptions) -> Result<Vec<PathBuf>, PlotError> {
    let rows = data::load_trace(trace_csv)?;
    let mut written = Drawn::default();
    style::ensure_dir(out_dir)?;
    trace::trace_figures(&rows, out_dir, opts, &mut written)?;
    Ok(written.files)
}

/// Static figures (paper Figs. 3 and 4) from the tables of the `static` command; either
/// may be `None`.
pub fn plot_static(
    force_deformation_csv: Option<&Path>,
    stiffness_force_csv: Option<&Path>,
    out_dir: &Path,
    opts: &PlotOptions,
) -> Result<Vec<PathBuf>, PlotError> {
    Ok(draw_static(force_deformation_csv, stiffness_force_csv, out_dir, opts)?.files)
}

fn draw_static(
    force_deformation_csv: Option<&Path>,
    stiffness_force_csv: Option<&Path>,
    out_dir: &Path,
    opts: &PlotOptions,
) -> Result<Drawn, PlotError> {
    let mut written = Drawn::default();
    style::ensure_dir(out_dir)?;
    if let Some(p) = force_deformation_csv {
        let rows = data::load_fig3(p)?;
        statics::force_deformation(&rows, out_dir, opts, &mut written)?;
    }
    if let Some(p) = stiffness_force_csv {
        let rows = data::load_fig4(p)?;
        statics::stiffness_force(&rows, out_dir, opts, &mut written)?;
    }
    Ok(written)
}

/// Memory drawing takes per byte of a table, as it reads each whole: CSV text and its parsed
/// rows, and Parquet (zstd) decoded to them. Measured on `sweeps/quick.toml`'s tables (peak
/// RSS less that without the table: 4.5 per CSV byte at 63 MB of poincare.csv, 12 per
/// Parquet byte), with a margin.
pub const CSV_MEMORY_PER_BYTE: u64 = 6;
pub const PARQUET_MEMORY_PER_BYTE: u64 = 16;
/// Memory the figures take besides their tables (fonts, bitmaps), bytes (measured: 30 MB).
pub const FIGURES_BASE_MEMORY_BYTES: u64 = 64 << 20;

/// Refuses a directory with a table too large to draw within `limit`: the tables are drawn
/// one after another, each read whole, so the largest one decides
/// ([`PlotError::TooLarge`], an input error naming the table).
pub fn check_memory(dir: &Path, limit: &MemoryLimit) -> Result<(), PlotError> {
    let tables = [POINTS_CSV, POINCARE_CSV, SPECTRA_CSV, BASINS_CSV, TRACE_CSV, crate::format::FIT_EVALUATIONS_CSV];
    for file in tables.iter().filter_map(|t| table_file(&dir.join(t))) {
        let file_bytes = std::fs::metadata(&file).map_err(|source| PlotError::Io { file: file.clone(), source })?.len();
        let per_byte = if file.extension().is_some_and(|e| e == "parquet") {
            PARQUET_MEMORY_PER_BYTE
        } else {
            CSV_MEMORY_PER_BYTE
        };
        let need_bytes = file_bytes.saturating_mul(per_byte).saturating_add(FIGURES_BASE_MEMORY_BYTES);
        if need_bytes > limit.bytes {
            return Err(PlotError::TooLarge { file, file_bytes, need_bytes, limit: limit.to_string() });
        }
    }
    Ok(())
}

/// Amplitude spectrum of a uniformly sampled signal with an integer number of samples per
/// shaft revolution, as used by the trace figure: `(order, amplitude)` pairs for bins 1..
/// (DC excluded), order = frequency / (speed_rad_s / 2π), over the last whole revolutions
/// in `samples` (empty if less than one), computed by [`crate::observe::SpectrumAnalyzer`],
/// so `A cos(k ω t)` shows as `A`.
pub fn amplitude_spectrum(samples: &[f64], dt_s: f64, speed_rad_s: f64) -> Vec<(f64, f64)> {
    trace::amplitude_spectrum(samples, dt_s, speed_rad_s)
}
