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
//! # Figures (file names are stable: they depend only on the data, never on time or order)
//! Sizes: single-panel figures are [`FIGURE_SIZE`] (1200 × 800 px); the two-panel ones
//! (the trace figures, x above y, and the stiffness figure) are [`TALL_FIGURE_SIZE`]
//! (1200 × 1000 px). The SVG has
//! the same size in px. `LAW` ∈ {hertz, cubic, power}, `DIR` ∈ {none, up, down} (none =
//! independent mode, up/down = continuation run-up/run-down), `C` ∈ {x, y}, `A`, `B` are
//! axis keys (`speed`, `clearance`, `eccentricity`, `mass`; A is the earlier one in that
//! order and goes on the horizontal axis). Axes not shown are fixed at their *smallest*
//! value ("first value"), which every title states.
//!
//! From `points.csv` (swept axes = those with more than one distinct value):
//! * `amplitude_LAW_DIR_C_A-B.png`: heatmap of the C half peak-to-peak amplitude over
//!   axes A × B (when ≥ 2 axes are swept), viridis colour bar in µm (log colour with
//!   [`PlotOptions::log_color`]). Hatched grey cells: status nan/diverged; white: no row;
//!   small black cross: the deformation left the law's validity range.
//! * `amplitude-diff_hertz-cubic_DIR_C_A-B.png`: Hertz − cubic of the same quantity,
//!   diverging blue–white–red colour bar symmetric about 0 µm (on diverging maps empty
//!   cells are outlined grey, so that "no row" does not read as 0).
//! * `motion_LAW_DIR_A-B.png`: motion-type map (P1…P8, torus, torus/P2…P8, chaotic,
//!   unsettled, undetermined) with fixed categorical colours (the same in every figure;
//!   unsettled mid grey, undetermined light grey) and a legend of the classes present;
//!   failed runs (`status` nan/diverged, `motion` = `failed`) hatched. The class is read
//!   from `motion` alone (`subharmonic_order` is not needed).
//! * `lyap1_LAW_DIR_A-B.png`: largest Lyapunov exponent λ1 (`lyap1_per_s`) over A × B
//!   (when ≥ 2 axes are swept), diverging colour bar in 1/s (blue < 0 < red) with
//!   symmetric limits: the 98th percentile of the figure's |λ1| (cells beyond it take the
//!   end colours and are counted in a note). Dot-stippled cells: |λ1| ≤ its standard
//!   error (`lyap1_stderr_per_s`), sign inconclusive. White outlined cells with a dash:
//!   run ok but λ1 not computed (empty). Failed runs hatched, validity crosses as above.
//!   Only where some row has λ1: files without the column (older runs) or with it all
//!   empty (`lyapunov = "off"`) get no λ1 maps, nor does a law/direction without any λ1.
//! * `freq-amp_C_by-G.png`: frequency–amplitude curves (paper Figs. 9–11): C amplitude
//!   against speed, one colour per value of the swept axis G, run-up solid, run-down
//!   dashed, independent mode solid (dotted when drawn beside continuation runs); laws
//!   told apart by marker (Hertz ●, cubic ▲, power ■); curves break at failed runs and
//!   missing speeds; black × = validity range exceeded. When speed is the only swept
//!   axis the file is `freq-amp_C.png` (then colour = law).
//!
//! From `poincare.csv` (when more than one speed is present):
//! * `bifurcation_LAW_C[_K1-V1_K2-V2…].png`: stroboscopic C against speed; run-up blue
//!   rings, run-down vermilion dots drawn on top (coinciding branches show both),
//!   independent mode black dots. When `points.csv` beside it has λ1 for the points
//!   (joined on `point_id`, `law`, `direction`), every sample is instead a disc with a
//!   dark outline, coloured by its point's λ1 (the λ1 maps' diverging map, limits the
//!   98th percentile of |λ1| over the figure's points, colour bar in 1/s); run-up large
//!   discs, run-down small discs on top, independent small discs; points without λ1
//!   grey. With no λ1 for any point of a figure it looks as described first. One figure
//!   per combination of the other
//!   swept axes (suffix `_clearance-20_mass-500`, decimal point written `p`) when there are
//!   at most [`PlotOptions::max_groups`] combinations, otherwise only the combination at
//!   the first (smallest) values, still with its suffix.
//!
//! From `spectra.csv` (optional):
//! * `spectrum-map_LAW_DIR_C.png`: spectral cascade, amplitude (log viridis colour, µm,
//!   floor 10⁻³ of the maximum) over speed × frequency order (160 bins up to
//!   [`PlotOptions::max_order`], largest amplitude per bin), other axes at their first
//!   value (only when ≥ 2 speeds; needs `points.csv` beside it for the speeds).
//!
//! From `trace.csv` (one figure pair per speed in the file):
//! * `trace-time_SPEED.png`: x and y time histories over the last
//!   [`PlotOptions::trace_revolutions`] revolutions, all laws overlaid (paper Figs. 6–8,
//!   left); `SPEED` is e.g. `300rad_s`.
//! * `trace-spectrum_SPEED.png`: one-sided amplitude spectra of x and y computed here with
//!   an FFT over the last whole number of shaft revolutions (rectangular window, mean
//!   removed, so `A cos(kωt)` shows as `A`; DC excluded), x axis in orders of shaft speed
//!   up to [`PlotOptions::max_order`].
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

mod basins;
mod csvio;
mod curves;
mod data;
mod error;
mod heatmap;
mod objective;
mod statics;
mod style;
mod trace;

#[cfg(test)]
mod tests;

use std::path::{Path, PathBuf};

/// The reader of `points.csv`, shared with [`crate::jumps`].
pub(crate) use data::load_points;
pub use error::PlotError;

/// Pixel size of single-panel figures (width, height).
pub const FIGURE_SIZE: (u32, u32) = (1200, 800);
/// Pixel size of the two-panel (x above y) trace figures.
pub const TALL_FIGURE_SIZE: (u32, u32) = (1200, 1000);

/// The file names `plot_dir` looks for, and its figures directory (the on-disk format's).
pub use crate::format::{
    BASINS_CSV, FIG3_CSV, FIG4_CSV, FIGURES_DIR, POINCARE_CSV, POINTS_CSV, SPECTRA_CSV, TRACE_CSV,
};

/// Options shared by all figures.
#[derive(Debug, Clone, PartialEq)]
pub struct PlotOptions {
    /// Logarithmic colour scale for amplitude heatmaps and spectral cascades (default false).
    pub log_color: bool,
    /// Also write an SVG beside each PNG (default true).
    pub svg: bool,
    /// Upper end of the order axis of spectra (frequency / shaft speed; default 8).
    pub max_order: f64,
    /// Most parameter combinations that get their own bifurcation diagram before only
    /// the first combination is drawn (default 8).
    pub max_groups: usize,
    /// Revolutions shown in the trace time-history figure, counted back from the end of
    /// the record (default 5; 0 shows the whole record). The spectrum always uses the
    /// whole record.
    pub trace_revolutions: usize,
}

impl Default for PlotOptions {
    fn default() -> Self {
        PlotOptions { log_color: false, svg: true, max_order: 8.0, max_groups: 8, trace_revolutions: 5 }
    }
}

/// Writes every figure that the CSV files present in `dir` support into `dir/figures/`.
///
/// Files that are absent are skipped silently; a file that is present but lacks a needed
/// column, or holds a malformed value, is an error naming the file and the column.
/// Returns the paths written, in a deterministic order.
pub fn plot_dir(dir: &Path, opts: &PlotOptions) -> Result<Vec<PathBuf>, PlotError> {
    let out = dir.join(FIGURES_DIR);
    let mut written = Vec::new();
    let p = dir.join(POINTS_CSV);
    if p.is_file() {
        written.extend(plot_points(&p, &out, opts)?);
    }
    let p = dir.join(POINCARE_CSV);
    if p.is_file() {
        written.extend(plot_poincare(&p, &out, opts)?);
    }
    let p = dir.join(SPECTRA_CSV);
    if p.is_file() {
        written.extend(plot_spectra(&p, &out, opts)?);
    }
    let p = dir.join(BASINS_CSV);
    if p.is_file() {
        written.extend(plot_basins(&p, &out, opts)?);
    }
    let p = dir.join(TRACE_CSV);
    if p.is_file() {
        written.extend(plot_trace(&p, &out, opts)?);
    }
    let p = dir.join(crate::format::FIT_EVALUATIONS_CSV);
    if p.is_file() {
        style::ensure_dir(&out)?;
        objective::objective_slices(&p, &out, opts, &mut written)?;
    }
    let f3 = dir.join(FIG3_CSV);
    let f4 = dir.join(FIG4_CSV);
    if f3.is_file() || f4.is_file() {
        written.extend(plot_static(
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
    let mut rows = data::load_points(points_csv)?;
    // An ensemble run: the maps and curves show its first initial state.
    if let Some(first) = rows.first().and_then(|r| r.initial_state.clone()) {
        rows.retain(|r| r.initial_state.as_deref() == Some(first.as_str()));
    }
    let mut written = Vec::new();
    style::ensure_dir(out_dir)?;
    heatmap::amplitude_maps(&rows, out_dir, opts, &mut written)?;
    heatmap::motion_maps(&rows, out_dir, opts, &mut written)?;
    heatmap::lyap_maps(&rows, out_dir, opts, &mut written)?;
    // The jumps of continuation curves, marked on the frequency–amplitude curves when the
    // run wrote them.
    let jumps_csv = points_csv.parent().unwrap_or_else(|| Path::new(".")).join(crate::format::JUMPS_CSV);
    let jumps = if jumps_csv.is_file() { data::load_jumps(&jumps_csv)? } else { Vec::new() };
    curves::freq_amp(&rows, &jumps, out_dir, opts, &mut written)?;
    Ok(written)
}

/// Bifurcation diagrams from a `poincare.csv` file, coloured by λ1 when `points.csv` in
/// the same directory has it (that file is then read too; without it the diagrams are
/// drawn by direction only).
pub fn plot_poincare(poincare_csv: &Path, out_dir: &Path, opts: &PlotOptions) -> Result<Vec<PathBuf>, PlotError> {
    let rows = data::load_poincare(poincare_csv)?;
    let points_csv = poincare_csv.parent().unwrap_or_else(|| Path::new(".")).join(POINTS_CSV);
    let lyap =
        if points_csv.is_file() { curves::lyap_by_point(&data::load_points(&points_csv)?) } else { Default::default() };
    let mut written = Vec::new();
    style::ensure_dir(out_dir)?;
    curves::bifurcation(&rows, &lyap, out_dir, opts, &mut written)?;
    Ok(written)
}

/// Spectral cascades (amplitude over speed × order) from a `spectra.csv` file. The speed
/// and the other parameters of each `point_id` are read from `points.csv` in the same
/// directory when it exists; without it no figure is drawn.
pub fn plot_spectra(spectra_csv: &Path, out_dir: &Path, opts: &PlotOptions) -> Result<Vec<PathBuf>, PlotError> {
    let spectra = data::load_spectra(spectra_csv)?;
    let points_csv = spectra_csv.parent().unwrap_or_else(|| Path::new(".")).join(POINTS_CSV);
    let mut written = Vec::new();
    if !points_csv.is_file() {
        return Ok(written);
    }
    let points = data::load_points(&points_csv)?;
    style::ensure_dir(out_dir)?;
    heatmap::spectrum_maps(&points, &spectra, out_dir, opts, &mut written)?;
    Ok(written)
}

/// Basin-of-attraction maps (x0–y0 plane coloured by attractor id), one per parameter set of
/// a `basins.csv` file.
pub fn plot_basins(basins_csv: &Path, out_dir: &Path, opts: &PlotOptions) -> Result<Vec<PathBuf>, PlotError> {
    let rows = basins::load_basins(basins_csv)?;
    let mut written = Vec::new();
    style::ensure_dir(out_dir)?;
    basins::basin_maps(&rows, out_dir, opts, &mut written)?;
    Ok(written)
}

/// Time-history and spectrum figures from a `trace.csv` file.
pub fn plot_trace(trace_csv: &Path, out_dir: &Path, opts: &PlotOptions) -> Result<Vec<PathBuf>, PlotError> {
    let rows = data::load_trace(trace_csv)?;
    let mut written = Vec::new();
    style::ensure_dir(out_dir)?;
    trace::trace_figures(&rows, out_dir, opts, &mut written)?;
    Ok(written)
}

/// Static figures (paper Figs. 3 and 4) from the tables of the `static` command; either
/// may be `None`.
pub fn plot_static(
    force_deformation_csv: Option<&Path>,
    stiffness_force_csv: Option<&Path>,
    out_dir: &Path,
    opts: &PlotOptions,
) -> Result<Vec<PathBuf>, PlotError> {
    let mut written = Vec::new();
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

/// Amplitude spectrum of a uniformly sampled signal with an integer number of samples per
/// shaft revolution, as used by the trace figure: `(order, amplitude)` pairs for bins 1..
/// (DC excluded), order = frequency / (speed_rad_s / 2π), over the last whole revolutions
/// in `samples` (empty if less than one), computed by [`crate::observe::SpectrumAnalyzer`],
/// so `A cos(k ω t)` shows as `A`.
pub fn amplitude_spectrum(samples: &[f64], dt_s: f64, speed_rad_s: f64) -> Vec<(f64, f64)> {
    trace::amplitude_spectrum(samples, dt_s, speed_rad_s)
}
