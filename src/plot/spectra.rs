//! The per-point spectrum figure from `spectra.csv`, `spectrum-point`: x and y of each chosen
//! point, laws overlaid, log amplitude with 1×, Nbκ, 2Nbκ and the subharmonics 1/2, 1/3, 1/4 marked. A
//! full spectrum is a connected line; the peaks of `output.spectra = "peaks"` are stems with a
//! marker at each peak (a line through them would invent the spectrum between).
//!
//! Which of the two a file holds, and the bearing's ball-pass order, come from the run's spec
//! (given by `run` and `merge`, else read from `manifest.json`'s `spec_toml`); without either a series counts as full when
//! its orders are `i · o₁` for `i = 1..n` with `n ≥` [`MIN_FULL_BINS`] (peaks are never
//! adjacent bins) and the ball-pass order is the SKF 6312's.

use std::collections::{HashMap, HashSet};
use std::path::Path;

use super::curves::{law_dash, MAX_SECTION_POINTS};
use super::data::{direction_words, law_name, sorted_laws, Coord, PointRow, SpectrumRow};
use super::error::PlotError;
use super::options::RunSpectra;
use super::options::{PlotOptions, TALL_FIGURE_SIZE};
use super::panel::{Line, Panel, PanelFig, Scatter};
use super::style::{self, fmt_num, law_color, Drawn, Legend, Marker};
use super::trace::{spectrum_marks, SPECTRUM_DECADES_FLOOR};
use crate::spec::Spectra;

/// Fewest bins of a full spectrum a spec allows (4 revolutions × 8 samples / 2).
pub(crate) const MIN_FULL_BINS: usize = 16;

/// Whether a series (one point and coordinate, ascending order) is a full spectrum by the data
/// rule of the module docs.
pub(crate) fn looks_full(orders: &[f64]) -> bool {
    let Some(&o1) = orders.first() else { return false };
    orders.len() >= MIN_FULL_BINS
        && o1 > 0.0
        && orders.iter().enumerate().all(|(i, &o)| (o - (i + 1) as f64 * o1).abs() <= 1e-9 * o.abs().max(1.0))
}

/// The (point_id, direction) pairs drawn: `opts.points` (each must be a `point_id` of
/// `points.csv`), else the point of the first law whose spectra have the most rows at 1 % or
/// more of their largest amplitude (the richest; the first in the file on a tie).
fn chosen<'a>(
    points: &'a [PointRow],
    spectra: &[SpectrumRow],
    opts: &PlotOptions,
) -> Result<Vec<&'a PointRow>, PlotError> {
    if !opts.points.is_empty() {
        let mut out = Vec::new();
        for id in opts.points.iter().take(MAX_SECTION_POINTS) {
            let Some(r) = points.iter().find(|r| &r.point_id == id) else {
                let shown: Vec<&str> = points.iter().take(10).map(|r| r.point_id.as_str()).collect();
                return Err(crate::error::InputError::new(
                    "--point",
                    id,
                    format!("must be a point_id of points.csv (e.g. {})", shown.join(", ")),
                )
                .into());
            };
            out.push(r);
        }
        return Ok(out);
    }
    let laws = sorted_laws(spectra.iter().map(|s| s.law.as_str()));
    let Some(law) = laws.first() else { return Ok(Vec::new()) };
    // (point_id, direction) → every amplitude of its x and y, the series in file order.
    let mut series: Vec<((&str, &str), Vec<f64>)> = Vec::new();
    let mut index: HashMap<(&str, &str), usize> = HashMap::new();
    // Only rows of points.csv as drawn (an ensemble's first initial state).
    let known: HashSet<&str> = points.iter().map(|r| r.point_id.as_str()).collect();
    for s in spectra.iter().filter(|s| &s.law == law && known.contains(s.point_id.as_str())) {
        let key = (s.point_id.as_str(), s.direction.as_str());
        let i = *index.entry(key).or_insert_with(|| {
            series.push((key, Vec::new()));
            series.len() - 1
        });
        series[i].1.push(s.amplitude);
    }
    let richness = |v: &[f64]| {
        let top = v.iter().copied().fold(0.0f64, f64::max);
        v.iter().filter(|&&a| top > 0.0 && a >= 0.01 * top).count()
    };
    let best = series
        .iter()
        .enumerate()
        .max_by(|(i, a), (j, b)| richness(&a.1).cmp(&richness(&b.1)).then(j.cmp(i)))
        .map(|(_, s)| s.0);
    Ok(best.and_then(|(id, dir)| points.iter().find(|r| r.point_id == id && r.direction == dir)).into_iter().collect())
}

/// The two panels (x, y) of one parameter set: every law's series among `spectra` at the
/// parameters `p` and direction `dir`, as a line (full) or as stems and markers (peaks).
/// Returns the panels and whether any series was drawn as peaks.
pub(crate) fn point_panels(
    points: &[PointRow],
    spectra: &[SpectrumRow],
    at: &PointRow,
    info: &RunSpectra,
    max_order: f64,
) -> (Vec<Panel>, bool) {
    let laws = sorted_laws(points.iter().map(|r| r.law.as_str()));
    // The rows of points.csv at these parameters (a row is its point_id, law and direction).
    let rows: HashSet<(&str, &str)> = points
        .iter()
        .filter(|r| r.p == at.p && r.direction == at.direction)
        .map(|r| (r.point_id.as_str(), r.law.as_str()))
        .collect();
    let mut panels = vec![
        Panel::new("frequency / shaft speed [order]", "x spectral amplitude [µm]"),
        Panel::new("frequency / shaft speed [order]", "y spectral amplitude [µm]"),
    ];
    let mut any_peaks = false;
    for (k, c) in Coord::both().into_iter().enumerate() {
        // Per law: the series of this coordinate, ascending in order.
        let mut by_law: Vec<(&str, Vec<(f64, f64)>)> = Vec::new();
        for law in &laws {
            let mut s: Vec<(f64, f64)> = spectra
                .iter()
                .filter(|s| {
                    s.coord == c
                        && &s.law == law
                        && s.direction == at.direction
                        && rows.contains(&(s.point_id.as_str(), s.law.as_str()))
                })
                .map(|s| (s.order, s.amplitude))
                .collect();
            s.sort_by(|a, b| a.0.total_cmp(&b.0));
            if !s.is_empty() {
                by_law.push((law.as_str(), s));
            }
        }
        let top = by_law.iter().flat_map(|(_, s)| s.iter().map(|q| q.1)).fold(0.0f64, f64::max);
        let floor = if top > 0.0 { top * SPECTRUM_DECADES_FLOOR } else { 1e-12 };
        let p = &mut panels[k];
        p.x_range = Some((0.0, max_order));
        p.log_y = true;
        p.vlines = spectrum_marks(info.vc_order, max_order);
        if top > 0.0 {
            p.y_range = Some((floor, top * 2.0));
        }
        for (i, (law, s)) in by_law.into_iter().enumerate() {
            let color = law_color(law);
            let shown: Vec<(f64, f64)> =
                s.iter().filter(|q| q.0 <= max_order * 1.02).map(|&(o, a)| (o, a.max(floor))).collect();
            let full = match info.kind {
                Some(kind) => kind == Spectra::Full,
                None => looks_full(&s.iter().map(|q| q.0).collect::<Vec<_>>()),
            };
            if full {
                let mut line = Line::solid(shown, color, if i == 0 { 3 } else { 2 });
                line.dash = law_dash(law);
                line.segments.retain(|s| s.len() >= 2);
                p.lines.push(line);
            } else {
                any_peaks = true;
                let mut stems = Line::solid(Vec::new(), color, 2);
                stems.dash = law_dash(law);
                stems.segments = shown.iter().map(|&(o, a)| vec![(o, floor), (o, a)]).collect();
                p.lines.push(stems);
                p.scatter.push(Scatter {
                    points: shown,
                    color,
                    radius: if i == 0 { 6 } else { 4 },
                    filled: i != 0,
                    colors: Vec::new(),
                });
            }
        }
    }
    (panels, any_peaks)
}

/// `spectrum-point`: the spectra of x and y of each chosen point ([`chosen`]), every law at its
/// parameters; one row of two panels per point (one point: x above y). Panels are titled by
/// the parameters, not the `point_id`, so an ensemble run draws the same figure as the run of
/// its first initial state.
pub(crate) fn point_spectra(
    points: &[PointRow],
    spectra: &[SpectrumRow],
    info: &RunSpectra,
    out: &Path,
    opts: &PlotOptions,
    written: &mut Drawn,
) -> Result<(), PlotError> {
    let max_order = opts.max_order.max(0.5);
    let mut panels = Vec::new();
    let mut peaks = false;
    let mut laws: Vec<String> = Vec::new();
    for at in chosen(points, spectra, opts)? {
        let (mut two, p) = point_panels(points, spectra, at, info, max_order);
        if two.iter().all(|p| p.lines.is_empty()) {
            if opts.points.is_empty() {
                continue;
            }
            // A point asked for by name is drawn or refused, never dropped without a word.
            return Err(crate::error::InputError::new(
                "--point",
                &at.point_id,
                "must have rows in spectra.csv for spectrum-point (a failed point has none; its status in points.csv is not ok)",
            )
            .into());
        }
        peaks |= p;
        for (panel, c) in two.iter_mut().zip(Coord::both()) {
            panel.title = format!(
                "{} · ω = {} rad/s, 2δ₀ = {} µm, e = {} µm, m = {} kg, {}",
                c.key(),
                fmt_num(at.p[0]),
                fmt_num(at.p[1]),
                fmt_num(at.p[2]),
                fmt_num(at.p[3]),
                direction_words(&at.direction)
            );
        }
        panels.extend(two);
        for l in sorted_laws(points.iter().filter(|r| r.p == at.p).map(|r| r.law.as_str())) {
            if !laws.contains(&l) {
                laws.push(l);
            }
        }
    }
    if panels.is_empty() {
        return Ok(());
    }
    let mut legend = vec![Legend::Heading("contact law".into())];
    for (i, law) in laws.iter().enumerate() {
        if peaks {
            // As drawn: the first law's markers hollow and larger, so coinciding peaks show both.
            let m = if i == 0 { Marker::Ring } else { Marker::Circle };
            legend.push(Legend::Marker(m, law_color(law), law_name(law)));
        } else {
            legend.push(Legend::Line(law_color(law), 2, law_dash(law), law_name(law)));
        }
    }
    legend.push(Legend::Heading("marked orders".into()));
    legend.push(Legend::Note(format!("1×: shaft; Nbκ = {}: ball pass", fmt_num(info.vc_order))));
    legend.push(Legend::Note("1/2, 1/3, 1/4: subharmonics".into()));
    let what = match (peaks, info.kind) {
        (true, Some(Spectra::Peaks(k))) => {
            format!("stems: the {k} largest peaks per coordinate (output.spectra = \"peaks\"), nothing drawn between")
        }
        (true, _) => "stems: the peaks spectra.csv holds, nothing drawn between".to_string(),
        (false, _) => "the full one-sided spectrum (Hann window, DC excluded)".to_string(),
    };
    let n = panels.len();
    let (cols, size) = if n <= 2 { (1, TALL_FIGURE_SIZE) } else { (2, style::grid_size(n, 2)) };
    let fig = PanelFig {
        title: "Amplitude spectra of x and y of chosen points".into(),
        subtitle: format!(
            "{what}; log amplitude, four decades below the largest; {}",
            if opts.points.is_empty() {
                "the point with the richest spectrum; choose with --point ID"
            } else {
                "the points asked for"
            }
        ),
        panels,
        cols,
        legend,
        colorbar: None,
        size,
    };
    style::render(&fig, out, "spectrum-point", opts, written)
}
