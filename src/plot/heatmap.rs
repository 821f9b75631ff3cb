//! The heatmap widget: a grid of cells over two axes, in one panel or several small
//! multiples sharing one colour scale, with its colour bar or category legend, cell edges at
//! the midpoints between values, categorical axes for few unevenly spaced values, and log
//! ticks. The figure families that fill it live in [`super::maps`] and [`super::basins`].

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor;

use super::style::{
    self, diverging, draw_blank, draw_hatch, draw_legend, draw_stipple, fmt_num, font, grid_size, titled, viridis,
    DResult, Figure, Legend, DESC_PX, GREY, LABEL_PX, LEGEND_W, PANEL_TITLE_PX,
};

#[derive(Clone, Copy, Debug)]
pub(crate) enum Cell {
    /// No row for this cell.
    Missing,
    /// The run failed (nan / diverged).
    Failed,
    /// A value; the flag marks "validity range exceeded".
    Value(f64, bool),
    /// A category index into the categorical scale; flag as above.
    Cat(usize, bool),
    /// A value that does not decide its sign (e.g. |λ1| ≤ its standard error): drawn in
    /// its colour and stippled; flag as above.
    Inconclusive(f64, bool),
    /// The run succeeded but this quantity was not computed: left white, outlined, with a dash.
    Off,
}

pub(crate) enum Scale {
    Linear { min: f64, max: f64 },
    Log { min: f64, max: f64 },
    Diverging { absmax: f64 },
    Categorical(Vec<(String, RGBColor)>),
}

impl Scale {
    pub(crate) fn color(&self, v: f64) -> RGBColor {
        match self {
            Scale::Linear { min, max } => viridis((v - min) / (max - min)),
            Scale::Log { min, max } => {
                let v = v.max(*min);
                viridis((v.ln() - min.ln()) / (max.ln() - min.ln()))
            }
            Scale::Diverging { absmax } => diverging(v / absmax),
            Scale::Categorical(c) => c.get(v as usize).map(|x| x.1).unwrap_or(BLACK),
        }
    }

    /// A continuous scale spanning `vals` (linear or log).
    pub(crate) fn continuous(vals: impl Iterator<Item = f64> + Clone, log: bool) -> Scale {
        let (mut min, mut max) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in vals.clone() {
            min = min.min(v);
            max = max.max(v);
        }
        if !min.is_finite() {
            return Scale::Linear { min: 0.0, max: 1.0 };
        }
        if log {
            let pos_min = vals.filter(|v| *v > 0.0).fold(f64::INFINITY, f64::min);
            if pos_min.is_finite() {
                let (mut lo, mut hi) = (pos_min, max);
                if hi / lo < 1.0001 {
                    lo /= 1.5;
                    hi *= 1.5;
                }
                return Scale::Log { min: lo, max: hi };
            }
        }
        if max - min <= 1e-12 * max.abs().max(1e-12) {
            let d = (0.05 * max.abs()).max(1e-6);
            min -= d;
            max += d;
        }
        Scale::Linear { min, max }
    }
}

/// Cell boundaries for sorted centre values: midpoints, half a step beyond the ends.
pub(crate) fn edges(v: &[f64]) -> Vec<f64> {
    if v.len() == 1 {
        let d = (0.5 * v[0].abs()).max(0.5);
        return vec![v[0] - d, v[0] + d];
    }
    let mut e = Vec::with_capacity(v.len() + 1);
    e.push(v[0] - (v[1] - v[0]) / 2.0);
    for w in v.windows(2) {
        e.push((w[0] + w[1]) / 2.0);
    }
    let n = v.len();
    e.push(v[n - 1] + (v[n - 1] - v[n - 2]) / 2.0);
    e
}

/// How a heatmap axis places its values.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum AxisKind {
    /// Many values: true coordinates, automatic ticks.
    Continuous,
    /// Few evenly spaced values: true coordinates, a tick at each value.
    Values,
    /// Few unevenly spaced values (e.g. 10, 20, 40 µm): equal bands labelled with the values,
    /// and the axis label says they are not to scale.
    Categorical,
}

/// Most values for which an axis gets a tick at every value.
pub(crate) const FEW_VALUES: usize = 12;

/// Whether `v` has few enough values for a tick at each.
pub(crate) fn few(v: &[f64]) -> bool {
    v.len() <= FEW_VALUES
}

/// The kind of axis sorted distinct values `v` get: [`AxisKind::Values`] when few and evenly
/// spaced (steps within 1 % of each other), [`AxisKind::Categorical`] when few and uneven,
/// [`AxisKind::Continuous`] otherwise (cells then still end at the midpoints).
pub(crate) fn axis_kind(v: &[f64]) -> AxisKind {
    if !few(v) {
        return AxisKind::Continuous;
    }
    let steps: Vec<f64> = v.windows(2).map(|w| w[1] - w[0]).collect();
    let (lo, hi) = steps.iter().fold((f64::INFINITY, 0.0f64), |(a, b), s| (a.min(*s), b.max(*s)));
    if steps.is_empty() || hi <= lo * 1.01 {
        AxisKind::Values
    } else {
        AxisKind::Categorical
    }
}

/// Axis label with the note a categorical axis needs (its bands are equal, not to scale).
pub(crate) fn axis_label(label: &str, kind: AxisKind) -> String {
    match kind {
        AxisKind::Categorical => format!("{label}, categorical"),
        _ => label.to_string(),
    }
}

/// One panel of a heatmap figure: its heading (empty for a single panel) and its cells.
pub(crate) struct MapPanel {
    pub title: String,
    /// Row-major, `cells[iy * xs.len() + ix]`.
    pub cells: Vec<Cell>,
}

pub(crate) struct HeatmapFig {
    pub title: String,
    pub subtitle: String,
    pub xlabel: String,
    pub ylabel: String,
    /// Cell centres, shared by every panel.
    pub xs: Vec<f64>,
    pub ys: Vec<f64>,
    /// The small multiples, laid out `cols` to a row.
    pub panels: Vec<MapPanel>,
    pub cols: usize,
    pub scale: Scale,
    /// Colour-bar label (with unit).
    pub bar_label: String,
    /// How each axis places its values (see [`axis_kind`]).
    pub axes: (AxisKind, AxisKind),
    /// Legend text of [`Cell::Inconclusive`] and [`Cell::Off`] cells (shown when present).
    pub inconclusive_label: String,
    pub off_label: String,
    /// Heading of a categorical legend (empty: "motion type").
    pub legend_heading: String,
    /// Further notes under the colour bar or legend.
    pub extra_notes: Vec<Legend>,
}

impl HeatmapFig {
    /// A figure of one panel of `cells`, with axis kinds chosen from the values.
    pub(crate) fn single(
        title: String,
        subtitle: String,
        xs: Vec<f64>,
        ys: Vec<f64>,
        cells: Vec<Cell>,
        scale: Scale,
    ) -> Self {
        HeatmapFig {
            title,
            subtitle,
            xlabel: String::new(),
            ylabel: String::new(),
            axes: (axis_kind(&xs), axis_kind(&ys)),
            xs,
            ys,
            panels: vec![MapPanel { title: String::new(), cells }],
            cols: 1,
            scale,
            bar_label: String::new(),
            inconclusive_label: String::new(),
            off_label: String::new(),
            legend_heading: String::new(),
            extra_notes: Vec::new(),
        }
    }

    fn rows(&self) -> usize {
        self.panels.len().div_ceil(self.cols.max(1)).max(1)
    }
}

/// What the cells of the panels hold, for the notes of the legend column.
#[derive(Default)]
struct Present {
    failed: bool,
    stippled: bool,
    off: bool,
    missing: bool,
    flagged: bool,
}

impl Figure for HeatmapFig {
    fn size(&self) -> (u32, u32) {
        grid_size(self.panels.len(), self.cols)
    }

    fn caption(&self) -> String {
        style::caption(&self.title, &self.subtitle)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DResult {
        let body = titled(root, &self.title, &self.subtitle)?;
        let (w, _) = body.dim_in_pixel();
        let (main, side) = body.split_horizontally(w - LEGEND_W);
        let cols = self.cols.max(1);
        let areas = main.split_evenly((self.rows(), cols));
        let mut present = Present::default();
        for (panel, area) in self.panels.iter().zip(&areas) {
            let area = if self.panels.len() > 1 || !panel.title.is_empty() {
                let (_, ah) = area.dim_in_pixel();
                let f = style::fit_font(area, &panel.title, PANEL_TITLE_PX, area.dim_in_pixel().0.saturating_sub(20));
                area.draw_text(
                    &panel.title,
                    &f.pos(text_anchor::Pos::new(text_anchor::HPos::Center, text_anchor::VPos::Top)),
                    (area.dim_in_pixel().0 as i32 / 2, 4),
                )?;
                let (_, rest) = area.split_vertically((PANEL_TITLE_PX as u32 + 8).min(ah / 3));
                rest
            } else {
                area.clone()
            };
            self.draw_panel(root, &area, &panel.cells, &mut present)?;
        }

        // Right column: colour bar or category legend, then the notes.
        let mut notes = Vec::new();
        if present.failed {
            notes.push(Legend::Hatch("run failed (nan/diverged)".into()));
        }
        if present.stippled {
            notes.push(Legend::Stipple(self.inconclusive_label.clone()));
        }
        if present.off {
            notes.push(Legend::Blank(self.off_label.clone()));
        }
        if present.missing {
            notes.push(Legend::Empty("no data".into()));
        }
        if present.flagged {
            notes.push(Legend::Marker(style::Marker::Cross, BLACK, "validity range exceeded".into()));
        }
        notes.extend(self.extra_notes.iter().cloned());
        match &self.scale {
            Scale::Categorical(cats) => {
                let heading = if self.legend_heading.is_empty() { "motion type" } else { &self.legend_heading };
                let mut entries = vec![Legend::Heading(heading.into())];
                let used: std::collections::BTreeSet<usize> = self
                    .panels
                    .iter()
                    .flat_map(|p| p.cells.iter())
                    .filter_map(|c| match c {
                        Cell::Cat(i, _) => Some(*i),
                        _ => None,
                    })
                    .collect();
                for i in used {
                    if let Some(c) = cats.get(i) {
                        entries.push(Legend::Swatch(c.1, c.0.clone()));
                    }
                }
                entries.extend(notes);
                draw_legend(&side, &entries, 20)?;
            }
            scale => {
                let (_, sh) = side.dim_in_pixel();
                let notes_h = if notes.is_empty() { 0 } else { 27 * notes.len() as u32 + 30 };
                let (bar_area, notes_area) = side.split_vertically(sh.saturating_sub(notes_h).max(sh / 3));
                draw_colorbar(&bar_area, scale, &self.bar_label)?;
                if !notes.is_empty() {
                    draw_legend(&notes_area, &notes, 10)?;
                }
            }
        }
        Ok(())
    }
}

impl HeatmapFig {
    /// Draws one panel's cells into `area`; hatching, stipples and crosses in pixel space
    /// on `root`.
    fn draw_panel<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        area: &DrawingArea<DB, Shift>,
        cells: &[Cell],
        present: &mut Present,
    ) -> DResult {
        let index = |v: &[f64]| (0..v.len()).map(|i| i as f64).collect::<Vec<f64>>();
        let xc = if self.axes.0 == AxisKind::Categorical { index(&self.xs) } else { self.xs.clone() };
        let yc = if self.axes.1 == AxisKind::Categorical { index(&self.ys) } else { self.ys.clone() };
        let ticks = (self.axes.0 != AxisKind::Continuous, self.axes.1 != AxisKind::Continuous);
        let xe = edges(&xc);
        let ye = edges(&yc);
        let nx = self.xs.len();
        let small = self.panels.len() > 1;
        let mut chart = ChartBuilder::on(area)
            .margin(if small { 6 } else { 12 })
            .margin_right(if small { 12 } else { 20 })
            .x_label_area_size(if small { 58 } else { 70 })
            .y_label_area_size(if small { 90 } else { 105 })
            .build_cartesian_2d(xe[0]..xe[nx], ye[0]..ye[self.ys.len()])?;
        let fmt = |v: &f64| fmt_num(*v);
        let mut mesh = chart.configure_mesh();
        let (xlabel, ylabel) = (axis_label(&self.xlabel, self.axes.0), axis_label(&self.ylabel, self.axes.1));
        mesh.disable_mesh()
            .x_desc(xlabel.as_str())
            .y_desc(ylabel.as_str())
            .label_style(font(LABEL_PX))
            .axis_desc_style(font(if small { LABEL_PX - 2.0 } else { DESC_PX }))
            .x_label_formatter(&fmt)
            .y_label_formatter(&fmt)
            .x_labels(if ticks.0 {
                0
            } else if small {
                6
            } else {
                10
            })
            .y_labels(if ticks.1 {
                0
            } else if small {
                6
            } else {
                10
            });
        mesh.draw()?;

        let mut flagged = Vec::new();
        let mut failed = Vec::new();
        let mut missing = Vec::new();
        let mut off = Vec::new();
        let mut stippled = Vec::new();
        let mut rects = Vec::new();
        for (k, cell) in cells.iter().enumerate() {
            let (ix, iy) = (k % nx, k / nx);
            let r = [(xe[ix], ye[iy]), (xe[ix + 1], ye[iy + 1])];
            match *cell {
                Cell::Missing => missing.push(r),
                Cell::Failed => failed.push(r),
                Cell::Off => off.push(r),
                Cell::Inconclusive(v, f) => {
                    let c = self.scale.color(v);
                    rects.push(Rectangle::new(r, c.filled()));
                    stippled.push((r, c));
                    if f {
                        flagged.push(r);
                    }
                }
                Cell::Value(v, f) => {
                    rects.push(Rectangle::new(r, self.scale.color(v).filled()));
                    if f {
                        flagged.push(r);
                    }
                }
                Cell::Cat(c, f) => {
                    rects.push(Rectangle::new(r, self.scale.color(c as f64).filled()));
                    if f {
                        flagged.push(r);
                    }
                }
            }
        }
        chart.draw_series(rects)?;
        let base = root.get_base_pixel();
        let px = |p: (f64, f64)| {
            let (x, y) = chart.backend_coord(&p);
            (x - base.0, y - base.1)
        };
        let pix = |r: &[(f64, f64); 2]| {
            let (a, b) = (px(r[0]), px(r[1]));
            (a.0.min(b.0), a.1.min(b.1), a.0.max(b.0), a.1.max(b.1))
        };
        for r in &failed {
            draw_hatch(root, pix(r))?;
        }
        for (r, c) in &stippled {
            draw_stipple(root, pix(r), *c)?;
        }
        for r in &off {
            let p = pix(r);
            draw_blank(root, (p.0 + 1, p.1 + 1, p.2 - 1, p.3 - 1))?;
        }
        // On a diverging scale white means 0: outline the empty cells so they read as
        // "no data" (as their legend swatch), not as zero.
        if matches!(self.scale, Scale::Diverging { .. }) {
            for r in &missing {
                let p = pix(r);
                root.draw(&Rectangle::new([(p.0 + 1, p.1 + 1), (p.2 - 1, p.3 - 1)], GREY.stroke_width(1)))?;
            }
        }
        for r in &flagged {
            let (a, b) = (px(r[0]), px(r[1]));
            let c = ((a.0 + b.0) / 2, (a.1 + b.1) / 2);
            let s = ((a.0 - b.0).abs().min((a.1 - b.1).abs()) / 3).clamp(2, 6);
            root.draw(&Cross::new(c, s, WHITE.stroke_width(5)))?;
            root.draw(&Cross::new(c, s, BLACK.stroke_width(2)))?;
        }
        // A tick at each value (few values), labelled with the value.
        let tick = font(LABEL_PX);
        if ticks.0 {
            let every = if small { nx.div_ceil(6) } else { 1 };
            for (i, (&x, &label)) in xc.iter().zip(&self.xs).enumerate() {
                let (cx, cy) = px((x, ye[0]));
                root.draw(&PathElement::new(vec![(cx, cy), (cx, cy + 6)], BLACK))?;
                if i % every == 0 {
                    root.draw_text(
                        &fmt_num(label),
                        &tick.clone().pos(text_anchor::Pos::new(text_anchor::HPos::Center, text_anchor::VPos::Top)),
                        (cx, cy + 9),
                    )?;
                }
            }
        }
        if ticks.1 {
            for (&y, &label) in yc.iter().zip(&self.ys) {
                let (cx, cy) = px((xe[0], y));
                root.draw(&PathElement::new(vec![(cx - 6, cy), (cx, cy)], BLACK))?;
                root.draw_text(
                    &fmt_num(label),
                    &tick.clone().pos(text_anchor::Pos::new(text_anchor::HPos::Right, text_anchor::VPos::Center)),
                    (cx - 9, cy),
                )?;
            }
        }
        present.failed |= !failed.is_empty();
        present.stippled |= !stippled.is_empty();
        present.off |= !off.is_empty();
        present.missing |= !missing.is_empty();
        present.flagged |= !flagged.is_empty();
        Ok(())
    }
}

pub(crate) fn draw_colorbar<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, scale: &Scale, label: &str) -> DResult {
    let steps = 200;
    // The bar is drawn in "position" space: the value itself (linear, diverging) or its
    // log10 (log), with hand-placed 1-2-5 ticks for the log case.
    let (lo, hi, log) = match *scale {
        Scale::Linear { min, max } => (min, max, false),
        Scale::Diverging { absmax } => (-absmax, absmax, false),
        Scale::Log { min, max } => (min.log10(), max.log10(), true),
        Scale::Categorical(_) => return Ok(()),
    };
    let value = |p: f64| if log { 10f64.powf(p) } else { p };
    let fmt = |v: &f64| fmt_num(*v);
    let mut c = ChartBuilder::on(area)
        .margin_top(12)
        .margin_bottom(82)
        .margin_left(70)
        .margin_right(8)
        .set_label_area_size(LabelAreaPosition::Right, 115)
        .build_cartesian_2d(0f64..1f64, lo..hi)?;
    c.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(label)
        .label_style(font(LABEL_PX))
        .axis_desc_style(font(DESC_PX))
        .y_label_formatter(&fmt)
        .y_labels(if log { 0 } else { 8 })
        .draw()?;
    let ps: Vec<f64> = (0..=steps).map(|i| lo + (hi - lo) * i as f64 / steps as f64).collect();
    c.draw_series(
        ps.windows(2)
            .map(|w| Rectangle::new([(0.0, w[0]), (1.0, w[1])], scale.color(value((w[0] + w[1]) / 2.0)).filled())),
    )?;
    c.draw_series(std::iter::once(Rectangle::new([(0.0, lo), (1.0, hi)], BLACK.stroke_width(1))))?;
    if log {
        let base = area.get_base_pixel();
        let tick = font(LABEL_PX).pos(text_anchor::Pos::new(text_anchor::HPos::Left, text_anchor::VPos::Center));
        for v in log_ticks(value(lo), value(hi)) {
            let (x, y) = c.backend_coord(&(1.0, v.log10()));
            let (x, y) = (x - base.0, y - base.1);
            area.draw(&PathElement::new(vec![(x, y), (x + 6, y)], BLACK))?;
            area.draw_text(&fmt_num(v), &tick, (x + 9, y))?;
        }
    }
    Ok(())
}

/// Tick values for a log axis on [lo, hi]: powers of ten, then 1-2-5, then 1..9 steps,
/// whichever first gives at least three ticks (at most ~12).
pub(crate) fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    if lo.is_nan() || hi.is_nan() || lo <= 0.0 || hi <= lo {
        return Vec::new();
    }
    let (k0, k1) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
    let within = |v: f64| v >= lo * (1.0 - 1e-9) && v <= hi * (1.0 + 1e-9);
    let mut best = Vec::new();
    for mantissas in [&[1.0][..], &[1.0, 2.0, 5.0][..], &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0][..]] {
        let mut v = Vec::new();
        for k in k0..=k1 {
            for m in mantissas {
                let t = m * 10f64.powi(k);
                if within(t) {
                    v.push(t);
                }
            }
        }
        if v.len() > 12 && !best.is_empty() {
            break;
        }
        best = v;
        if best.len() >= 3 {
            break;
        }
    }
    best
}

/// Colour-scale note for a robust diverging limit that some values exceed.
pub(crate) fn saturation_note(absmax: f64, vals: impl Iterator<Item = f64>, noun: &str, unit: &str) -> Option<Legend> {
    let over = vals.filter(|v| v.abs() > absmax * (1.0 + 1e-9)).count();
    (over > 0).then(|| {
        let noun = if over == 1 { noun.to_string() } else { format!("{noun}s") };
        Legend::Note(format!("{over} {noun} beyond ±{} {unit} (end colours)", fmt_num(absmax)))
    })
}
