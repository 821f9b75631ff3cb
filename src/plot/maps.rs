//! The map figure families over two swept axes, each one small-multiple figure per slice
//! (panels: law × direction, one row per facet value; one colour scale): amplitude, the
//! relative Hertz − cubic difference in %, motion type, λ1, and the spectral cascade over
//! speed × order. The heatmap drawing itself is [`super::heatmap`].

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use plotters::prelude::RGBColor;

use super::data::{
    direction_words, index_of, law_name, sorted_laws, Axis, Coord, PointRow, SpectrumRow, DIRECTIONS, SPEED,
};
use super::error::PlotError;
use super::heatmap::{axis_kind, saturation_note, Cell, HeatmapFig, MapPanel, Scale};
use super::options::PlotOptions;
use super::select::{log_amplitudes, view, Family, View};
use super::style::{self, cols_for, motion_color, motion_rank, robust_absmax, Drawn};

/// The (law, direction) pairs present in `rows`, laws in display order.
fn combos(rows: &[PointRow]) -> Vec<(String, &'static str)> {
    let laws = sorted_laws(rows.iter().map(|r| r.law.as_str()));
    let mut v = Vec::new();
    for law in laws {
        for dir in DIRECTIONS {
            if rows.iter().any(|r| r.law == law && r.direction == dir) {
                v.push((law.clone(), dir));
            }
        }
    }
    v
}

/// "Hertz, run-up · 2δ₀ = 20 µm".
fn panel_title(law: &str, dir: &str, facet: &str) -> String {
    let mut t = format!("{}, {}", law_name(law), direction_words(dir));
    if !facet.is_empty() {
        t.push_str(" · ");
        t.push_str(facet);
    }
    t
}

/// The rows of `law`, `dir` in the slice at facet value `fv`, placed on the (a, b) grid;
/// the first row of a cell wins.
fn grid<'a>(rows: &'a [PointRow], v: &View, fv: Option<f64>, law: &str, dir: &str) -> Vec<Option<&'a PointRow>> {
    let (a, b) = (v.shown[0], v.shown[1]);
    let (nx, ny) = (v.values[a.0].len(), v.values[b.0].len());
    let mut g = vec![None; nx * ny];
    for r in rows.iter().filter(|r| r.law == law && r.direction == dir && v.keeps(&r.p, fv)) {
        if let (Some(ix), Some(iy)) = (index_of(&v.values[a.0], r.p[a.0]), index_of(&v.values[b.0], r.p[b.0])) {
            let k = iy * nx + ix;
            if g[k].is_none() {
                g[k] = Some(r);
            }
        }
    }
    g
}

fn amp_cell(r: Option<&PointRow>, c: Coord) -> Cell {
    match r {
        None => Cell::Missing,
        Some(r) if !r.ok => Cell::Failed,
        Some(r) => match r.amp(c) {
            Some(v) => Cell::Value(v, r.validity_exceeded),
            None => Cell::Failed,
        },
    }
}

/// The relative difference `(hertz − cubic) / hertz` in % of two amplitude cells; `Off`
/// where the Hertz amplitude is 0.
pub(crate) fn reldiff_cell(h: Cell, c: Cell) -> Cell {
    match (h, c) {
        (Cell::Value(x, f1), Cell::Value(y, f2)) if x != 0.0 => Cell::Value(100.0 * (x - y) / x, f1 || f2),
        (Cell::Value(..), Cell::Value(..)) => Cell::Off,
        (Cell::Missing, _) | (_, Cell::Missing) => Cell::Missing,
        _ => Cell::Failed,
    }
}

/// The relative Hertz − cubic difference [%] of amplitude `c` over the view's grid at facet
/// value `fv`, direction `dir` (see [`reldiff_cell`]).
pub(crate) fn reldiff_cells(rows: &[PointRow], v: &View, fv: Option<f64>, dir: &str, c: Coord) -> Vec<Cell> {
    let (gh, gc) = (grid(rows, v, fv, "hertz", dir), grid(rows, v, fv, "cubic", dir));
    gh.iter().zip(&gc).map(|(h, k)| reldiff_cell(amp_cell(*h, c), amp_cell(*k, c))).collect()
}

fn values_of(cells: &[Cell]) -> impl Iterator<Item = f64> + Clone + '_ {
    cells.iter().filter_map(|c| match c {
        Cell::Value(v, _) | Cell::Inconclusive(v, _) => Some(*v),
        _ => None,
    })
}

/// A map figure over the view's two axes with `panels`: `per_row` panels to a row when
/// faceted, otherwise a near-square grid.
fn map_fig(
    v: &View,
    title: String,
    extra: &[String],
    panels: Vec<MapPanel>,
    per_row: usize,
    scale: Scale,
) -> HeatmapFig {
    let (a, b): (Axis, Axis) = (v.shown[0], v.shown[1]);
    let cols = if v.facet.is_some() { per_row.max(1) } else { cols_for(panels.len()) };
    HeatmapFig {
        title,
        subtitle: v.subtitle(extra),
        xlabel: a.info().label.into(),
        ylabel: b.info().label.into(),
        xs: v.values[a.0].clone(),
        ys: v.values[b.0].clone(),
        panels,
        cols,
        scale,
        bar_label: String::new(),
        axes: (axis_kind(&v.values[a.0]), axis_kind(&v.values[b.0])),
        inconclusive_label: String::new(),
        off_label: String::new(),
        legend_heading: String::new(),
        extra_notes: Vec::new(),
    }
}

fn pair_key(v: &View) -> String {
    format!("{}-{}", v.shown[0].info().key, v.shown[1].info().key)
}

/// `amplitude_C_A-B[SUFFIX]` and `amplitude-reldiff_C_A-B[SUFFIX]`.
pub(crate) fn amplitude_maps(
    rows: &[PointRow],
    out: &Path,
    opts: &PlotOptions,
    written: &mut Drawn,
) -> Result<(), PlotError> {
    let values = super::data::axis_values(&rows.iter().map(|r| r.p).collect::<Vec<_>>());
    let Some(v) = view(&opts.selection, &values, Family::Map)? else { return Ok(()) };
    let combos = combos(rows);
    let fvals = v.facet_values();
    for c in Coord::both() {
        let mut panels = Vec::new();
        for fv in &fvals {
            for (law, dir) in &combos {
                let cells: Vec<Cell> = grid(rows, &v, *fv, law, dir).iter().map(|r| amp_cell(*r, c)).collect();
                panels.push(MapPanel { title: panel_title(law, dir, &v.facet_title(*fv)), cells });
            }
        }
        let all: Vec<f64> = panels.iter().flat_map(|p| values_of(&p.cells)).collect();
        let log = log_amplitudes(opts.selection.amplitude_scale, all.iter().copied());
        let scale = Scale::continuous(all.iter().copied(), log);
        let mut fig = map_fig(
            &v,
            format!("{} half peak-to-peak amplitude — {}", capitalise(c.words()), laws_words(&combos)),
            &["one colour scale for all panels".into()],
            panels,
            combos.len(),
            scale,
        );
        fig.bar_label = format!("{} half peak-to-peak [µm]{}", c.key(), if log { " (log)" } else { "" });
        style::render(&fig, out, &format!("amplitude_{}_{}{}", c.key(), pair_key(&v), v.suffix()), opts, written)?;

        // (Hertz − cubic) / Hertz, per direction.
        let dirs: Vec<&str> = DIRECTIONS
            .iter()
            .copied()
            .filter(|d| {
                combos.iter().any(|(l, x)| l == "hertz" && x == d) && combos.iter().any(|(l, x)| l == "cubic" && x == d)
            })
            .collect();
        if dirs.is_empty() {
            continue;
        }
        let mut panels = Vec::new();
        for fv in &fvals {
            for dir in &dirs {
                let cells = reldiff_cells(rows, &v, *fv, dir, c);
                let mut title = direction_words(dir).to_string();
                let ft = v.facet_title(*fv);
                if !ft.is_empty() {
                    title = format!("{title} · {ft}");
                }
                panels.push(MapPanel { title, cells });
            }
        }
        let all: Vec<f64> = panels.iter().flat_map(|p| values_of(&p.cells)).collect();
        let absmax = robust_absmax(all.iter().copied());
        let mut fig = map_fig(
            &v,
            format!("Hertz vs cubic: relative difference of the {} amplitude", c.words()),
            &["(Hertz − cubic) / Hertz; red: Hertz larger".into()],
            panels,
            dirs.len(),
            Scale::Diverging { absmax },
        );
        fig.bar_label = format!("(H − C) / H of {} half p-p [%]", c.key());
        fig.off_label = "Hertz amplitude 0".into();
        fig.extra_notes = saturation_note(absmax, all.iter().copied(), "cell", "%").into_iter().collect();
        fig.extra_notes.push(style::Legend::Note("scale: ±98th percentile of |difference|".into()));
        style::render(
            &fig,
            out,
            &format!("amplitude-reldiff_{}_{}{}", c.key(), pair_key(&v), v.suffix()),
            opts,
            written,
        )?;
    }
    Ok(())
}

/// "Hertz and cubic laws" of the combos.
fn laws_words(combos: &[(String, &str)]) -> String {
    let mut laws: Vec<String> = combos.iter().map(|(l, _)| law_name(l)).collect();
    laws.dedup();
    match laws.len() {
        0 => String::new(),
        1 => format!("{} law", laws[0]),
        n => format!("{} and {} laws", laws[..n - 1].join(", "), laws[n - 1]),
    }
}

/// `motion_A-B[SUFFIX]`.
pub(crate) fn motion_maps(
    rows: &[PointRow],
    out: &Path,
    opts: &PlotOptions,
    written: &mut Drawn,
) -> Result<(), PlotError> {
    let values = super::data::axis_values(&rows.iter().map(|r| r.p).collect::<Vec<_>>());
    let Some(v) = view(&opts.selection, &values, Family::Map)? else { return Ok(()) };
    // Categories in a fixed order, same colours in every figure.
    let mut names: Vec<String> = rows.iter().filter(|r| r.ok).map(|r| r.motion.clone()).collect();
    names.sort_by_key(|m| motion_rank(m));
    names.dedup();
    let cats: Vec<(String, RGBColor)> = names.iter().map(|m| (m.clone(), motion_color(m))).collect();
    let idx: HashMap<&str, usize> = names.iter().enumerate().map(|(i, m)| (m.as_str(), i)).collect();
    let combos = combos(rows);
    let mut panels = Vec::new();
    for fv in v.facet_values() {
        for (law, dir) in &combos {
            let cells = grid(rows, &v, fv, law, dir)
                .iter()
                .map(|r| match r {
                    None => Cell::Missing,
                    Some(r) if !r.ok => Cell::Failed,
                    Some(r) => Cell::Cat(idx[r.motion.as_str()], r.validity_exceeded),
                })
                .collect();
            panels.push(MapPanel { title: panel_title(law, dir, &v.facet_title(fv)), cells });
        }
    }
    let fig = map_fig(
        &v,
        format!("Motion type — {}", laws_words(&combos)),
        &[],
        panels,
        combos.len(),
        Scale::Categorical(cats),
    );
    style::render(&fig, out, &format!("motion_{}{}", pair_key(&v), v.suffix()), opts, written)
}

/// Legend text of stippled λ1 cells.
pub(crate) const LYAP_INCONCLUSIVE: &str = "|λ1| ≤ its std. error";
/// Legend text of λ1 cells of successful runs without an exponent.
pub(crate) const LYAP_OFF: &str = "λ1 not computed";

/// The λ1 cell of a grid position.
pub(crate) fn lyap_cell(r: Option<&PointRow>) -> Cell {
    match r {
        None => Cell::Missing,
        Some(r) if !r.ok => Cell::Failed,
        Some(r) => match (r.lyap1, r.lyap1_stderr) {
            (None, _) => Cell::Off,
            (Some(v), Some(e)) if v.abs() <= e => Cell::Inconclusive(v, r.validity_exceeded),
            (Some(v), _) => Cell::Value(v, r.validity_exceeded),
        },
    }
}

/// `lyap1_A-B[SUFFIX]`: nothing when no row has λ1 (older files, or exponents off); a
/// law and direction without any λ1 gets no panel.
pub(crate) fn lyap_maps(
    rows: &[PointRow],
    out: &Path,
    opts: &PlotOptions,
    written: &mut Drawn,
) -> Result<(), PlotError> {
    if rows.iter().all(|r| r.lyap1.is_none()) {
        return Ok(());
    }
    let values = super::data::axis_values(&rows.iter().map(|r| r.p).collect::<Vec<_>>());
    let Some(v) = view(&opts.selection, &values, Family::Map)? else { return Ok(()) };
    let combos: Vec<(String, &str)> = combos(rows)
        .into_iter()
        .filter(|(l, d)| rows.iter().any(|r| &r.law == l && r.direction == *d && r.lyap1.is_some()))
        .collect();
    let mut panels = Vec::new();
    for fv in v.facet_values() {
        for (law, dir) in &combos {
            let cells: Vec<Cell> = grid(rows, &v, fv, law, dir).iter().map(|r| lyap_cell(*r)).collect();
            panels.push(MapPanel { title: panel_title(law, dir, &v.facet_title(fv)), cells });
        }
    }
    if panels.is_empty() {
        return Ok(());
    }
    let all: Vec<f64> = panels.iter().flat_map(|p| values_of(&p.cells)).collect();
    let absmax = robust_absmax(all.iter().copied());
    let mut fig = map_fig(
        &v,
        format!("Largest Lyapunov exponent λ1 — {}", laws_words(&combos)),
        &[],
        panels,
        combos.len(),
        Scale::Diverging { absmax },
    );
    fig.bar_label = "largest Lyapunov exponent λ1 [1/s]".into();
    fig.inconclusive_label = LYAP_INCONCLUSIVE.into();
    fig.off_label = LYAP_OFF.into();
    fig.extra_notes = saturation_note(absmax, all.iter().copied(), "cell", "1/s").into_iter().collect();
    style::render(&fig, out, &format!("lyap1_{}{}", pair_key(&v), v.suffix()), opts, written)
}

/// Number of order bins of the spectral cascade.
const ORDER_BINS: usize = 160;

/// `spectrum-map_C[SUFFIX]`: amplitude over speed × order, one panel per law and direction.
pub(crate) fn spectrum_maps(
    points: &[PointRow],
    spectra: &[SpectrumRow],
    peaks_note: Option<String>,
    out: &Path,
    opts: &PlotOptions,
    written: &mut Drawn,
) -> Result<(), PlotError> {
    let values = super::data::axis_values(&points.iter().map(|r| r.p).collect::<Vec<_>>());
    let Some(v) = view(&opts.selection, &values, Family::Speed)? else { return Ok(()) };
    let max_order = opts.max_order.max(1.0);
    let bw = max_order / ORDER_BINS as f64;
    let ys: Vec<f64> = (0..ORDER_BINS).map(|i| (i as f64 + 0.5) * bw).collect();
    let speeds = &v.values[SPEED.0];
    let nx = speeds.len();
    let combos = combos(points);
    for c in Coord::both() {
        // Per panel: title, largest amplitude per cell, columns with data, failed columns.
        type Binned = (String, BTreeMap<usize, f64>, Vec<bool>, Vec<bool>);
        let mut raw: Vec<Binned> = Vec::new();
        for fv in v.facet_values() {
            for (law, dir) in &combos {
                // point_id -> (column, failed)
                let col: HashMap<&str, (usize, bool)> = points
                    .iter()
                    .filter(|r| &r.law == law && r.direction == *dir && v.keeps(&r.p, fv))
                    .filter_map(|r| index_of(speeds, r.p[SPEED.0]).map(|i| (r.point_id.as_str(), (i, !r.ok))))
                    .collect();
                let mut best: BTreeMap<usize, f64> = BTreeMap::new();
                let mut have_col = vec![false; nx];
                for s in spectra.iter().filter(|s| &s.law == law && s.direction == *dir && s.coord == c) {
                    let Some(&(ix, _)) = col.get(s.point_id.as_str()) else { continue };
                    if s.order <= 0.0 || s.order >= max_order {
                        continue;
                    }
                    let iy = ((s.order / bw) as usize).min(ORDER_BINS - 1);
                    let e = best.entry(iy * nx + ix).or_insert(0.0);
                    *e = e.max(s.amplitude);
                    have_col[ix] = true;
                }
                let failed_cols: Vec<bool> = (0..nx).map(|ix| col.values().any(|&(i, f)| i == ix && f)).collect();
                raw.push((panel_title(law, dir, &v.facet_title(fv)), best, have_col, failed_cols));
            }
        }
        let maxv = raw.iter().flat_map(|r| r.1.values()).fold(0.0f64, |a, b| a.max(*b));
        if maxv <= 0.0 {
            continue;
        }
        let floor = (maxv * 1e-3).max(1e-12);
        let panels: Vec<MapPanel> = raw
            .into_iter()
            .map(|(title, best, have_col, failed_cols)| MapPanel {
                title,
                cells: (0..nx * ORDER_BINS)
                    .map(|k| {
                        let ix = k % nx;
                        match best.get(&k) {
                            Some(v) => Cell::Value(v.max(floor), false),
                            None if failed_cols[ix] && !have_col[ix] => Cell::Failed,
                            None if have_col[ix] => Cell::Value(floor, false),
                            None => Cell::Missing,
                        }
                    })
                    .collect(),
            })
            .collect();
        let cols = if v.facet.is_some() { combos.len() } else { cols_for(panels.len()) };
        let fig = HeatmapFig {
            title: format!("Spectral cascade of {} — {}", c.words(), laws_words(&combos)),
            subtitle: v.subtitle(&[]),
            xlabel: SPEED.info().label.into(),
            ylabel: "frequency / shaft speed [order]".into(),
            axes: (axis_kind(speeds), super::heatmap::AxisKind::Continuous),
            xs: speeds.clone(),
            ys: ys.clone(),
            panels,
            cols,
            scale: Scale::Log { min: floor, max: maxv.max(floor * 10.0) },
            bar_label: format!("{} spectral amplitude [µm] (log)", c.key()),
            inconclusive_label: String::new(),
            off_label: String::new(),
            legend_heading: String::new(),
            extra_notes: peaks_note.iter().cloned().map(style::Legend::Note).collect(),
        };
        style::render(&fig, out, &format!("spectrum-map_{}{}", c.key(), v.suffix()), opts, written)?;
    }
    Ok(())
}

fn capitalise(s: &str) -> String {
    let mut c = s.chars();
    match c.next() {
        Some(f) => f.to_uppercase().collect::<String>() + c.as_str(),
        None => String::new(),
    }
}
