//! The curve figure families over speed, one small-multiple figure per slice (one panel per
//! facet value, one shared y range): frequency–amplitude curves (paper Figs. 9–11; Hertz
//! solid, cubic dashed, colour = sweep direction, jumps marked), bifurcation diagrams
//! (run-up and run-down told apart by colour), and x–y Poincaré sections of chosen points.
//! The chart drawing itself is [`super::panel`].

use std::collections::{BTreeSet, HashMap};
use std::path::Path;

use plotters::prelude::*;

use super::data::{
    direction_words, index_of, law_name, same, sorted_laws, Balance, BranchRow, Coord, JumpRow, PoincareRow, PointRow,
    DIRECTIONS, SPEED,
};
use super::error::PlotError;
use super::heatmap::{saturation_note, Scale};
use super::options::PlotOptions;
use super::panel::{Line, Panel, PanelFig, Scatter, BAND_COLOR, GREY_DARK};
use super::select::{log_amplitudes, view, Family};
use super::style::{
    self, cols_for, direction_color, diverging, grid_size, law_color, robust_absmax, Drawn, Legend, Marker, GREY,
};

const DASH: (u32, u32) = (10, 6);
const DOT: (u32, u32) = (2, 5);

/// Line style of a contact law in curve figures: Hertz solid, cubic dashed, power (and any
/// other) dotted.
pub(crate) fn law_dash(law: &str) -> Option<(u32, u32)> {
    match law {
        "hertz" => None,
        "cubic" => Some(DASH),
        _ => Some(DOT),
    }
}

/// Colour of a law's hysteresis-band strip (colour means direction in these figures, so
/// the strips are greys: Hertz dark, cubic light).
fn band_strip_color(law: &str) -> RGBColor {
    match law {
        "hertz" => RGBColor(70, 70, 70),
        "cubic" => RGBColor(165, 165, 165),
        _ => RGBColor(210, 210, 210),
    }
}

/// "Hertz and cubic laws", "Hertz law", "Hertz, cubic and power laws".
fn laws_text(laws: &[String]) -> String {
    let names: Vec<String> = laws.iter().map(|l| law_name(l)).collect();
    match names.len() {
        0 => String::new(),
        1 => format!("{} law", names[0]),
        n => format!("{} and {} laws", names[..n - 1].join(", "), names[n - 1]),
    }
}

/// A shared y range over every panel, padded; for log axes over the positive values.
fn shared_range(panels: &[Panel], log: bool) -> Option<(f64, f64)> {
    let ys: Vec<f64> = panels.iter().flat_map(|p| p.points().map(|q| q.1)).filter(|y| y.is_finite()).collect();
    if log {
        let pos: Vec<f64> = ys.into_iter().filter(|y| *y > 0.0).collect();
        let (lo, hi) = pos.iter().fold((f64::INFINITY, 0.0f64), |(a, b), y| (a.min(*y), b.max(*y)));
        (hi > 0.0).then(|| (lo / 1.3, hi * 1.3))
    } else {
        let (lo, hi) = ys.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| (a.min(*y), b.max(*y)));
        (lo.is_finite() && hi > lo).then(|| (lo.min(0.0), hi + 0.06 * (hi - lo.min(0.0))))
    }
}

/// `freq-amp_C[SUFFIX]`: C amplitude against speed, one panel per facet value.
pub(crate) fn freq_amp(
    rows: &[PointRow],
    jumps: &[JumpRow],
    hb: &Balance,
    out: &Path,
    opts: &PlotOptions,
    written: &mut Drawn,
) -> Result<(), PlotError> {
    // The axes of the time-integration points (their speed grid breaks curves at gaps), or of
    // the branches when there are none.
    let params: Vec<[f64; 4]> = match rows.is_empty() {
        false => rows.iter().map(|r| r.p).collect(),
        true => hb.branches.iter().map(|r| r.p).collect(),
    };
    let values = super::data::axis_values(&params);
    let Some(v) = view(&opts.selection, &values, Family::Speed)? else { return Ok(()) };
    let laws = sorted_laws(rows.iter().map(|r| r.law.as_str()).chain(hb.branches.iter().map(|r| r.law.as_str())));
    let overlay = !rows.is_empty();
    let dirs: Vec<&str> = DIRECTIONS.iter().copied().filter(|d| rows.iter().any(|r| r.direction == *d)).collect();
    // Colour: the sweep direction when there are several, else the law (redundant with dash).
    let by_dir = dirs.len() > 1;
    let fvals = v.facet_values();
    for c in Coord::both() {
        let mut panels = Vec::new();
        let mut any_flag = false;
        for fv in &fvals {
            let mut panel = Panel::new(SPEED.info().label, format!("{} half peak-to-peak [µm]", c.key()));
            panel.title = v.facet_title(*fv);
            panel.y_zero = true;
            for law in &laws {
                for dir in &dirs {
                    let mut pts: Vec<&PointRow> =
                        rows.iter().filter(|r| &r.law == law && r.direction == *dir && v.keeps(&r.p, *fv)).collect();
                    if pts.is_empty() {
                        continue;
                    }
                    pts.sort_by(|a, b| a.p[SPEED.0].total_cmp(&b.p[SPEED.0]));
                    // Break the curve at failed runs and at speeds with no row.
                    let mut segments = vec![Vec::new()];
                    let mut last_idx: Option<usize> = None;
                    for r in &pts {
                        let idx = index_of(&v.values[SPEED.0], r.p[SPEED.0]);
                        if let (Some(a), Some(b)) = (last_idx, idx) {
                            if b > a + 1 {
                                segments.push(Vec::new());
                            }
                        }
                        last_idx = idx;
                        match r.amp(c).filter(|_| r.ok) {
                            Some(y) => {
                                segments.last_mut().unwrap().push((r.p[SPEED.0], y));
                                if r.validity_exceeded {
                                    panel.crosses.push((r.p[SPEED.0], y));
                                    any_flag = true;
                                }
                            }
                            None => segments.push(Vec::new()),
                        }
                    }
                    segments.retain(|s| !s.is_empty());
                    let color = if by_dir { direction_color(dir) } else { law_color(law) };
                    // This curve's jumps: an arrow from the point before to the point after,
                    // and the hysteresis band.
                    let on_curve = |id: &str| pts.iter().copied().find(|r| r.point_id == id);
                    for j in jumps.iter().filter(|j| &j.law == law && j.direction == *dir) {
                        let (Some(b), Some(a)) = (on_curve(&j.point_id_before), on_curve(&j.point_id_after)) else {
                            continue;
                        };
                        if let (Some(vb), Some(va)) = (b.amp(c), a.amp(c)) {
                            panel.arrows.push(((b.p[SPEED.0], vb), (a.p[SPEED.0], va)));
                        }
                        // Where refinement (jump_tol_rad_s) put the jump: a labelled mark.
                        if let Some(w) = j.refined_rad_s {
                            panel.vlines.push((w, format!("{dir} {}", style::fmt_num(w))));
                        }
                        if let Some((from, to)) = j.band_rad_s {
                            let band_color = band_strip_color(law);
                            if !panel.bands.iter().any(|b| b.0 == from && b.1 == to && b.2 == band_color) {
                                panel.bands.push((from, to, band_color));
                            }
                        }
                    }
                    let mut line = Line::solid(Vec::new(), color, if law == "hertz" { 3 } else { 2 });
                    line.segments = segments;
                    line.dash = law_dash(law);
                    panel.lines.push(line);
                }
            }
            for law in &laws {
                hb_lines(&mut panel, hb, law, c, overlay, |p| v.keeps(p, *fv));
            }
            panels.push(panel);
        }
        let log = log_amplitudes(opts.selection.amplitude_scale, panels.iter().flat_map(|p| p.points().map(|q| q.1)));
        let range = shared_range(&panels, log);
        for p in &mut panels {
            p.log_y = log;
            p.y_range = range;
            if log {
                p.ylabel = format!("{} (log)", p.ylabel);
            }
        }
        let mut legend = vec![Legend::Heading("contact law".into())];
        for law in &laws {
            let color = if by_dir { GREY_DARK } else { law_color(law) };
            legend.push(Legend::Line(color, 3, law_dash(law), law_name(law)));
        }
        if by_dir {
            legend.push(Legend::Heading("speed sweep".into()));
            for dir in &dirs {
                legend.push(Legend::Line(direction_color(dir), 4, None, direction_words(dir).to_string()));
            }
        }
        if any_flag {
            legend.push(Legend::Marker(Marker::Cross, BLACK, "validity range exceeded".into()));
        }
        if !hb.branches.is_empty() {
            legend.push(Legend::Heading("harmonic balance (branches.csv)".into()));
            for law in &laws {
                legend.push(Legend::Line(hb_color(law, overlay), HB_WIDTH, None, format!("{} stable", law_name(law))));
            }
            legend.push(Legend::Line(GREY_DARK, HB_WIDTH, Some(DOT), "unstable".into()));
            legend.push(Legend::Marker(Marker::Ring, GREY_DARK, "fold (folds.csv)".into()));
        }
        if panels.iter().any(|p| !p.arrows.is_empty()) {
            legend.push(Legend::Heading("jumps (jumps.csv)".into()));
            legend.push(Legend::Line(GREY_DARK, 2, None, "arrow: before → after".into()));
            if jumps.iter().any(|j| j.refined_rad_s.is_some()) {
                legend.push(Legend::Note("dashed: refined jump speed (jump_tol_rad_s)".into()));
            }
        }
        if panels.iter().any(|p| p.bands.len() == 1) {
            legend.push(Legend::Swatch(BAND_COLOR, "hysteresis band".into()));
        } else if panels.iter().any(|p| p.bands.len() > 1) {
            legend.push(Legend::Heading("hysteresis bands (top)".into()));
            for law in &laws {
                legend.push(Legend::Line(band_strip_color(law), 6, None, format!("{} band", law_name(law))));
            }
        }
        let cols = cols_for(panels.len());
        let fig = PanelFig {
            title: format!("Frequency–amplitude curves, {} — {}", c.words(), laws_text(&laws)),
            subtitle: v.subtitle(
                &[if log { "log amplitude axis".into() } else { String::new() }]
                    .into_iter()
                    .filter(|s| !s.is_empty())
                    .collect::<Vec<_>>(),
            ),
            size: grid_size(panels.len(), cols),
            panels,
            cols,
            legend,
            colorbar: None,
        };
        style::render(&fig, out, &format!("freq-amp_{}{}", c.key(), v.suffix()), opts, written)?;
    }
    Ok(())
}

/// Width of a harmonic-balance branch, px.
const HB_WIDTH: u32 = 2;

/// Colour of a law's harmonic-balance branches: the law's own alone, near-black (Hertz) or
/// grey (cubic) over time-integration curves, whose colours mean direction.
fn hb_color(law: &str, overlay: bool) -> RGBColor {
    match (overlay, law) {
        (false, _) => law_color(law),
        (true, "hertz") => RGBColor(20, 20, 20),
        (true, _) => RGBColor(120, 120, 120),
    }
}

/// The harmonic-balance branches of `law` that `keep` keeps, into `panel`: each branch in
/// arclength order, solid where stable and dotted where not, its folds as rings.
fn hb_lines(panel: &mut Panel, hb: &Balance, law: &str, c: Coord, overlay: bool, keep: impl Fn(&[f64; 4]) -> bool) {
    let color = hb_color(law, overlay);
    let mut ids: Vec<&str> =
        hb.branches.iter().filter(|r| r.law == law && keep(&r.p)).map(|r| r.branch.as_str()).collect();
    ids.sort_unstable();
    ids.dedup();
    for id in ids {
        let mut pts: Vec<&BranchRow> =
            hb.branches.iter().filter(|r| r.branch == id && r.converged && r.amp(c).is_finite()).collect();
        pts.sort_by(|a, b| a.arclength.total_cmp(&b.arclength));
        // Runs of equal stability; each run starts at the last point of the one before, so
        // the branch stays connected where its stability changes.
        let mut runs: Vec<(bool, Vec<(f64, f64)>)> = Vec::new();
        for r in pts {
            let xy = (r.p[SPEED.0], r.amp(c));
            match runs.last_mut() {
                Some((s, seg)) if *s == r.stable => seg.push(xy),
                Some((_, seg)) => {
                    let last = *seg.last().expect("a run holds a point");
                    runs.push((r.stable, vec![last, xy]));
                }
                None => runs.push((r.stable, vec![xy])),
            }
        }
        for (stable, seg) in runs {
            let mut line = Line::solid(seg, color, HB_WIDTH);
            line.dash = (!stable).then_some(DOT);
            panel.lines.push(line);
        }
    }
    let folds: Vec<(f64, f64)> =
        hb.folds.iter().filter(|f| f.law == law && keep(&f.p)).map(|f| (f.p[SPEED.0], f.amp(c))).collect();
    if !folds.is_empty() {
        panel.scatter.push(Scatter { points: folds, color, radius: 5, filled: false, colors: Vec::new() });
    }
}

/// λ1 [1/s] of each row of `points.csv`, keyed by `(point_id, law, direction)`, the
/// columns a Poincaré sample shares with its point.
pub(crate) type LyapByPoint = HashMap<(String, String, String), f64>;

pub(crate) fn lyap_by_point(points: &[PointRow]) -> LyapByPoint {
    points
        .iter()
        .filter_map(|r| r.lyap1.map(|l| ((r.point_id.clone(), r.law.clone(), r.direction.clone()), l)))
        .collect()
}

fn lyap_of<'a>(lyap: &'a LyapByPoint, r: &PoincareRow) -> Option<&'a f64> {
    let id = r.point_id.as_ref()?;
    lyap.get(&(id.clone(), r.law.clone(), r.direction.clone()))
}

/// `bifurcation_C[SUFFIX]`: stroboscopic C against speed, one panel per law and facet value.
/// Run-up blue rings, run-down vermilion dots of the same size drawn inside them; with one
/// direction only and λ1 in `lyap`, the samples are instead discs coloured by their point's λ1.
pub(crate) fn bifurcation(
    rows: &[PoincareRow],
    lyap: &LyapByPoint,
    out: &Path,
    opts: &PlotOptions,
    written: &mut Drawn,
) -> Result<(), PlotError> {
    let values = super::data::axis_values(&rows.iter().map(|r| r.p).collect::<Vec<_>>());
    let Some(v) = view(&opts.selection, &values, Family::Speed)? else { return Ok(()) };
    let laws = sorted_laws(rows.iter().map(|r| r.law.as_str()));
    let dirs: Vec<&str> = DIRECTIONS.iter().copied().filter(|d| rows.iter().any(|r| r.direction == *d)).collect();
    let sel: Vec<&PoincareRow> = rows.iter().filter(|r| v.keeps_any(&r.p)).collect();
    let coloured = dirs.len() == 1 && sel.iter().any(|r| lyap_of(lyap, r).is_some());
    let (absmax, lyap_note) = if coloured {
        let per_point: BTreeSet<(&str, &str, &str)> = sel
            .iter()
            .filter(|r| lyap_of(lyap, r).is_some())
            .map(|r| (r.point_id.as_deref().unwrap_or(""), r.law.as_str(), r.direction.as_str()))
            .collect();
        let vals: Vec<f64> = per_point
            .iter()
            .filter_map(|(id, l, d)| lyap.get(&(id.to_string(), l.to_string(), d.to_string())).copied())
            .collect();
        let absmax = robust_absmax(vals.iter().copied());
        (absmax, saturation_note(absmax, vals.iter().copied(), "point", "1/s"))
    } else {
        (1.0, None)
    };
    let fvals = v.facet_values();
    let per_speed = sel.len() / (v.values[SPEED.0].len() * laws.len().max(1) * fvals.len()).max(1);
    let radius = if per_speed > 150 { 2 } else { 3 };
    for c in Coord::both() {
        let mut panels = Vec::new();
        let mut any_off = false;
        for fv in &fvals {
            for law in &laws {
                let mut panel = Panel::new(SPEED.info().label, format!("stroboscopic {} [µm]", c.key()));
                let ft = v.facet_title(*fv);
                panel.title = if ft.is_empty() { law_name(law) } else { format!("{} · {ft}", law_name(law)) };
                for dir in ["none", "up", "down"] {
                    let (pts, colors): (Vec<(f64, f64)>, Vec<RGBColor>) = sel
                        .iter()
                        .filter(|r| &r.law == law && r.direction == dir && v.keeps(&r.p, *fv))
                        .map(|r| {
                            let y = c.pick(r.x, r.y);
                            let l = lyap_of(lyap, r).copied();
                            any_off |= coloured && l.is_none();
                            ((r.p[SPEED.0], y), l.map_or(GREY, |l| diverging(l / absmax)))
                        })
                        .unzip();
                    if pts.is_empty() {
                        continue;
                    }
                    let scatter = if coloured {
                        Scatter { points: pts, color: BLACK, radius, filled: true, colors }
                    } else {
                        Scatter {
                            points: pts,
                            color: direction_color(dir),
                            radius,
                            filled: dir != "up",
                            colors: Vec::new(),
                        }
                    };
                    panel.scatter.push(scatter);
                }
                panels.push(panel);
            }
        }
        // One y range over the data (not from 0: a section sits far from it).
        let (lo, hi) = panels
            .iter()
            .flat_map(|p| p.points().map(|q| q.1))
            .filter(|y| y.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| (a.min(y), b.max(y)));
        let range = (lo.is_finite() && hi > lo).then_some((lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo)));
        for p in &mut panels {
            p.y_range = range;
        }
        let mut legend = vec![Legend::Heading("speed sweep".into())];
        for dir in &dirs {
            if coloured {
                legend.push(Legend::Disc(radius, WHITE, direction_words(dir).to_string()));
            } else {
                let m = if *dir == "up" { Marker::Ring } else { Marker::Circle };
                let words = match *dir {
                    "up" => "run-up (ring)".to_string(),
                    "down" => "run-down (dot, on top)".to_string(),
                    d => direction_words(d).to_string(),
                };
                legend.push(Legend::Marker(m, direction_color(dir), words));
            }
        }
        if any_off {
            legend.push(Legend::Disc(radius, GREY, "λ1 not computed".into()));
        }
        legend.extend(lyap_note.clone());
        let extra: Vec<String> = if coloured { vec!["colour: λ1 of the point".into()] } else { Vec::new() };
        let cols = if v.facet.is_some() { laws.len() } else { cols_for(panels.len()) };
        let fig = PanelFig {
            title: format!("Bifurcation diagram (once per revolution), {} — {}", c.words(), laws_text(&laws)),
            subtitle: v.subtitle(&extra),
            size: grid_size(panels.len(), cols),
            panels,
            cols,
            legend,
            colorbar: coloured.then(|| (Scale::Diverging { absmax }, "largest Lyapunov exponent λ1 [1/s]".to_string())),
        };
        style::render(&fig, out, &format!("bifurcation_{}{}", c.key(), v.suffix()), opts, written)?;
    }
    Ok(())
}

/// Most points [`poincare_sections`] draws.
pub(crate) const MAX_SECTION_POINTS: usize = 8;

/// The parameter points (axis values and direction) the x–y sections show: those of the
/// point ids `chosen` when given (each must be in `rows`), else that of the point whose
/// Hertz samples — or the first law's — have the most distinct positions (0.01 µm), the
/// richest section of the run; ties to the first. Every law is shown at the same parameters
/// (point ids differ between laws).
fn section_points(rows: &[PoincareRow], chosen: &[String]) -> Result<Vec<([f64; 4], String)>, PlotError> {
    if !chosen.is_empty() {
        let mut out = Vec::new();
        for id in chosen {
            let Some(r) = rows.iter().find(|r| r.point_id.as_deref() == Some(id.as_str())) else {
                let mut known: Vec<&str> = rows.iter().filter_map(|r| r.point_id.as_deref()).collect();
                known.dedup();
                let shown: Vec<&str> = known.iter().take(10).copied().collect();
                return Err(crate::error::InputError::new(
                    "--point",
                    id,
                    format!("must be a point_id of poincare.csv (e.g. {})", shown.join(", ")),
                )
                .into());
            };
            out.push((r.p, r.direction.clone()));
        }
        out.truncate(MAX_SECTION_POINTS);
        return Ok(out);
    }
    let laws = sorted_laws(rows.iter().map(|r| r.law.as_str()));
    let Some(law) = laws.first() else { return Ok(Vec::new()) };
    // (point id, direction) → its distinct positions at 0.01 µm, in order of appearance.
    type Positions = ((String, String), BTreeSet<(i64, i64)>);
    let mut distinct: Vec<Positions> = Vec::new();
    for r in rows.iter().filter(|r| &r.law == law) {
        let Some(id) = &r.point_id else { continue };
        let key = (id.clone(), r.direction.clone());
        let cell = ((r.x * 100.0).round() as i64, (r.y * 100.0).round() as i64);
        match distinct.iter_mut().find(|(k, _)| *k == key) {
            Some((_, s)) => {
                s.insert(cell);
            }
            None => distinct.push((key, BTreeSet::from([cell]))),
        }
    }
    let best = distinct.iter().enumerate().max_by(|(i, a), (j, b)| a.1.len().cmp(&b.1.len()).then(j.cmp(i)));
    let Some((_, ((id, dir), _))) = best else { return Ok(Vec::new()) };
    let p = rows.iter().find(|r| r.point_id.as_deref() == Some(id.as_str()) && &r.law == law).map(|r| r.p);
    Ok(p.map(|p| vec![(p, dir.clone())]).unwrap_or_default())
}

/// `poincare-xy`: the x–y Poincaré section (once per revolution) of chosen points, one
/// panel per point and law on shared axes.
pub(crate) fn poincare_sections(
    rows: &[PoincareRow],
    out: &Path,
    opts: &PlotOptions,
    written: &mut Drawn,
) -> Result<(), PlotError> {
    let chosen = section_points(rows, &opts.points)?;
    if chosen.is_empty() {
        return Ok(());
    }
    let laws = sorted_laws(rows.iter().map(|r| r.law.as_str()));
    let mut panels = Vec::new();
    for (p, dir) in &chosen {
        for law in &laws {
            let pts: Vec<&PoincareRow> = rows
                .iter()
                .filter(|r| &r.law == law && &r.direction == dir && r.p.iter().zip(p).all(|(a, b)| same(*a, *b)))
                .collect();
            let Some(first) = pts.first() else { continue };
            let id = first.point_id.as_deref().unwrap_or("?");
            let mut panel = Panel::new("x [µm]", "y [µm] (+y downward)");
            panel.title = format!(
                "{} · point {id}, {}: ω = {} rad/s, 2δ₀ = {} µm",
                law_name(law),
                direction_words(dir),
                style::fmt_num(first.p[0]),
                style::fmt_num(first.p[1])
            );
            panel.scatter.push(Scatter {
                points: pts.iter().map(|r| (r.x, r.y)).collect(),
                color: law_color(law),
                radius: 3,
                filled: true,
                colors: Vec::new(),
            });
            panels.push(panel);
        }
    }
    if panels.is_empty() {
        return Ok(());
    }
    let n = panels.len();
    let cols = if laws.len() > 1 && n > 1 { laws.len() } else { cols_for(n) };
    let mut legend = vec![Legend::Heading("contact law".into())];
    for law in &laws {
        legend.push(Legend::Marker(Marker::Circle, law_color(law), law_name(law)));
    }
    legend.push(Legend::Note("one dot per revolution".into()));
    let how = if opts.points.is_empty() {
        "the point with the richest section (most distinct samples)"
    } else {
        "the points asked for"
    };
    let fig = PanelFig {
        title: "Poincaré sections in the x–y plane (once per revolution)".into(),
        subtitle: format!("{how}; choose with --point ID"),
        size: grid_size(n, cols),
        panels,
        cols,
        legend,
        colorbar: None,
    };
    style::render(&fig, out, "poincare-xy", opts, written)
}
