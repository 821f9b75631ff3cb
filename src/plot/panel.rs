//! The panel widget: line, scatter and arrow charts in one panel or several small multiples
//! sharing a title, a legend column and (optionally) one y range, with linear or log y axes,
//! marked orders (vertical lines with labels) and an optional colour bar. The figure families
//! that fill it live in [`super::curves`], [`super::trace`] and [`super::statics`].

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor;

use super::heatmap::{draw_colorbar, log_ticks, Scale};
use super::style::{
    self, draw_legend, draw_marker, fmt_num, font, titled, DResult, Figure, Legend, Marker, DESC_PX, DISC_EDGE,
    LABEL_PX, LEGEND_W, PANEL_TITLE_PX,
};

/// A polyline (possibly broken into segments) with optional markers.
pub(crate) struct Line {
    pub segments: Vec<Vec<(f64, f64)>>,
    pub color: RGBColor,
    pub width: u32,
    /// `None`: solid; `Some((dash, gap))` in px.
    pub dash: Option<(u32, u32)>,
    pub marker: Option<Marker>,
    /// Draw a marker every `marker_every` points, starting at `marker_offset`.
    pub marker_every: usize,
    pub marker_offset: usize,
}

impl Line {
    pub fn solid(points: Vec<(f64, f64)>, color: RGBColor, width: u32) -> Line {
        Line { segments: vec![points], color, width, dash: None, marker: None, marker_every: 1, marker_offset: 0 }
    }
}

/// A cloud of points.
pub(crate) struct Scatter {
    pub points: Vec<(f64, f64)>,
    pub color: RGBColor,
    pub radius: i32,
    /// Filled disc, or a ring of stroke width 2.
    pub filled: bool,
    /// One colour per point (then `color` is unused and every disc gets a dark 1 px
    /// outline so that pale colours show on white); empty: all `color`.
    pub colors: Vec<RGBColor>,
}

/// One chart inside a figure.
pub(crate) struct Panel {
    pub xlabel: String,
    pub ylabel: String,
    pub lines: Vec<Line>,
    pub scatter: Vec<Scatter>,
    /// Points marked with a black cross (validity range exceeded).
    pub crosses: Vec<(f64, f64)>,
    /// Speed ranges (x units) of hysteresis bands with their curve's colour: one band is shaded
    /// behind the data; several are drawn as strips along the top, one per curve.
    pub bands: Vec<(f64, f64, RGBColor)>,
    /// Arrows from a point to another (jumps), drawn dark over the lines.
    pub arrows: Vec<((f64, f64), (f64, f64))>,
    /// Fixed x range; otherwise the data range.
    pub x_range: Option<(f64, f64)>,
    /// Include y = 0 in the y range.
    pub y_zero: bool,
    /// Heading above the panel (small multiples); empty: none.
    pub title: String,
    /// Logarithmic y axis: values ≤ 0 are left out.
    pub log_y: bool,
    /// A fixed y range (data units, before any log), e.g. shared by small multiples.
    pub y_range: Option<(f64, f64)>,
    /// Vertical marks at these x values with a short label at the top (e.g. `1×`, `Nbκ`).
    pub vlines: Vec<(f64, String)>,
}

impl Panel {
    pub fn new(xlabel: impl Into<String>, ylabel: impl Into<String>) -> Panel {
        Panel {
            xlabel: xlabel.into(),
            ylabel: ylabel.into(),
            lines: Vec::new(),
            scatter: Vec::new(),
            crosses: Vec::new(),
            bands: Vec::new(),
            arrows: Vec::new(),
            x_range: None,
            y_zero: false,
            title: String::new(),
            log_y: false,
            y_range: None,
            vlines: Vec::new(),
        }
    }

    /// Every data point of the panel (lines, scatter, crosses).
    pub fn points(&self) -> impl Iterator<Item = &(f64, f64)> + '_ {
        self.lines
            .iter()
            .flat_map(|l| l.segments.iter().flatten())
            .chain(self.scatter.iter().flat_map(|s| s.points.iter()))
            .chain(self.crosses.iter())
    }

    /// The panel drawn with log10(y) as its y coordinate (points with y ≤ 0 left out).
    fn to_log(&self) -> Panel {
        let lg = |pts: &[(f64, f64)]| pts.iter().filter(|p| p.1 > 0.0).map(|p| (p.0, p.1.log10())).collect::<Vec<_>>();
        Panel {
            xlabel: self.xlabel.clone(),
            ylabel: self.ylabel.clone(),
            lines: self
                .lines
                .iter()
                .map(|l| Line {
                    segments: l.segments.iter().map(|s| lg(s)).collect(),
                    color: l.color,
                    width: l.width,
                    dash: l.dash,
                    marker: l.marker,
                    marker_every: l.marker_every,
                    marker_offset: l.marker_offset,
                })
                .collect(),
            scatter: self
                .scatter
                .iter()
                .map(|s| Scatter {
                    points: lg(&s.points),
                    color: s.color,
                    radius: s.radius,
                    filled: s.filled,
                    colors: s.colors.clone(),
                })
                .collect(),
            crosses: lg(&self.crosses),
            bands: self.bands.clone(),
            arrows: self
                .arrows
                .iter()
                .filter(|(a, b)| a.1 > 0.0 && b.1 > 0.0)
                .map(|(a, b)| ((a.0, a.1.log10()), (b.0, b.1.log10())))
                .collect(),
            x_range: self.x_range,
            y_zero: false,
            title: self.title.clone(),
            log_y: true,
            y_range: self.y_range.map(|(a, b)| (a.max(1e-300).log10(), b.max(1e-300).log10())),
            vlines: self.vlines.clone(),
        }
    }

    fn ranges(&self) -> ((f64, f64), (f64, f64)) {
        let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        let pts = self
            .lines
            .iter()
            .flat_map(|l| l.segments.iter().flatten())
            .chain(self.scatter.iter().flat_map(|s| s.points.iter()))
            .chain(self.crosses.iter());
        for &(x, y) in pts {
            if self.x_range.map(|(a, b)| x < a.min(b) || x > a.max(b)).unwrap_or(false) {
                continue;
            }
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        if !x0.is_finite() {
            (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
        }
        if let Some(r) = self.x_range {
            (x0, x1) = r;
        }
        if self.y_zero {
            y0 = y0.min(0.0);
            y1 = y1.max(0.0);
        }
        let pad = |a: f64, b: f64, frac: f64| {
            let d = b - a;
            if d <= 1e-12 * a.abs().max(b.abs()).max(1e-12) {
                let h = (0.05 * a.abs()).max(1e-3);
                (a - h, b + h)
            } else {
                (a - frac * d, b + frac * d)
            }
        };
        let (x0, x1) = if self.x_range.is_some() { (x0, x1) } else { pad(x0, x1, 0.02) };
        if let Some((a, b)) = self.y_range {
            return ((x0, x1), pad(a, b, 0.0));
        }
        let (mut y0, y1) = pad(y0, y1, 0.06);
        if self.y_zero && y0 < 0.0 {
            // keep a zero baseline flush when all data are non-negative
            let all_nonneg = self
                .lines
                .iter()
                .flat_map(|l| l.segments.iter().flatten())
                .chain(self.scatter.iter().flat_map(|s| s.points.iter()))
                .all(|p| p.1 >= 0.0);
            if all_nonneg {
                y0 = 0.0;
            }
        }
        ((x0, x1), (y0, y1))
    }
}

/// Panels laid out `cols` to a row (1: stacked vertically), sharing a title and a legend column.
pub(crate) struct PanelFig {
    pub title: String,
    pub subtitle: String,
    pub panels: Vec<Panel>,
    /// Panels per row.
    pub cols: usize,
    pub legend: Vec<Legend>,
    /// A colour bar below the legend: its scale and label.
    pub colorbar: Option<(Scale, String)>,
    pub size: (u32, u32),
}

impl Figure for PanelFig {
    fn size(&self) -> (u32, u32) {
        self.size
    }

    fn caption(&self) -> String {
        style::caption(&self.title, &self.subtitle)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DResult {
        let body = titled(root, &self.title, &self.subtitle)?;
        let (w, _) = body.dim_in_pixel();
        let (main, side) = body.split_horizontally(w - LEGEND_W);
        let cols = self.cols.max(1);
        let rows = self.panels.len().div_ceil(cols).max(1);
        let areas = main.split_evenly((rows, cols));
        for (panel, area) in self.panels.iter().zip(&areas) {
            let area = if panel.title.is_empty() {
                area.clone()
            } else {
                let (aw, ah) = area.dim_in_pixel();
                let f = style::fit_font(area, &panel.title, PANEL_TITLE_PX, aw.saturating_sub(20));
                area.draw_text(
                    &panel.title,
                    &f.pos(text_anchor::Pos::new(text_anchor::HPos::Center, text_anchor::VPos::Top)),
                    (aw as i32 / 2, 4),
                )?;
                area.split_vertically((PANEL_TITLE_PX as u32 + 8).min(ah / 3)).1
            };
            if panel.log_y {
                draw_panel(root, &area, &panel.to_log())?;
            } else {
                draw_panel(root, &area, panel)?;
            }
        }
        match &self.colorbar {
            None => draw_legend(&side, &self.legend, 20)?,
            Some((scale, label)) => {
                let (_, sh) = side.dim_in_pixel();
                let legend_h = (20 + 27 * self.legend.len() as u32 + 10).min(sh / 2);
                let (top, bar) = side.split_vertically(legend_h);
                draw_legend(&top, &self.legend, 20)?;
                draw_colorbar(&bar, scale, label)?;
            }
        }
        Ok(())
    }
}

fn draw_panel<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, area: &DrawingArea<DB, Shift>, p: &Panel) -> DResult {
    let ((x0, x1), (y0, y1)) = p.ranges();
    let mut chart = ChartBuilder::on(area)
        .margin(12)
        .margin_right(25)
        .x_label_area_size(62)
        .y_label_area_size(100)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    let fmt = |v: &f64| fmt_num(*v);
    chart
        .configure_mesh()
        .light_line_style(TRANSPARENT)
        .bold_line_style(RGBColor(225, 225, 225).stroke_width(1))
        .x_desc(p.xlabel.as_str())
        .y_desc(p.ylabel.as_str())
        .label_style(font(LABEL_PX))
        .axis_desc_style(font(DESC_PX))
        .x_label_formatter(&fmt)
        .y_label_formatter(&fmt)
        .x_labels(10)
        .y_labels(if p.log_y { 0 } else { 8 })
        .draw()?;
    let base = root.get_base_pixel();
    if p.log_y {
        // y is log10 of the value: ticks at 1-2-5 values, labelled with the value.
        let tick = font(LABEL_PX).pos(text_anchor::Pos::new(text_anchor::HPos::Right, text_anchor::VPos::Center));
        for v in log_ticks(10f64.powf(y0), 10f64.powf(y1)) {
            let (x, y) = chart.backend_coord(&(x0, v.log10()));
            let (xr, _) = chart.backend_coord(&(x1, v.log10()));
            let (x, y, xr) = (x - base.0, y - base.1, xr - base.0);
            root.draw(&PathElement::new(vec![(x, y), (xr, y)], RGBColor(225, 225, 225).stroke_width(1)))?;
            root.draw(&PathElement::new(vec![(x - 6, y), (x, y)], BLACK))?;
            root.draw_text(&fmt_num(v), &tick, (x - 9, y))?;
        }
    }
    // Bands first: the marks and their labels stay visible over them.
    if let [(a, b, _)] = p.bands[..] {
        let rect = Rectangle::new([(a.max(x0), y0), (b.min(x1), y1)], BAND_COLOR.filled());
        chart.draw_series(std::iter::once(rect))?;
    } else {
        let h = (y1 - y0) * 0.012;
        for (i, &(a, b, color)) in p.bands.iter().enumerate() {
            let lo = y1 - h * (1.5 * i as f64 + 1.0);
            let rect = Rectangle::new([(a.max(x0), lo), (b.min(x1), lo + h)], color.mix(0.8).filled());
            chart.draw_series(std::iter::once(rect))?;
        }
    }
    // Labels of marks closer than this many pixels go one row lower.
    const LABEL_GAP_PX: i32 = 40;
    let (mut last_x, mut row) = (i32::MIN / 2, 0);
    for (x, label) in &p.vlines {
        if *x < x0 || *x > x1 {
            continue;
        }
        let (cx, top) = chart.backend_coord(&(*x, y1));
        let (_, bottom) = chart.backend_coord(&(*x, y0));
        let (cx, top, bottom) = (cx - base.0, top - base.1, bottom - base.1);
        root.draw(&plotters::element::DashedPathElement::new(
            vec![(cx, top), (cx, bottom)],
            4,
            4,
            RGBColor(150, 150, 150).stroke_width(1),
        ))?;
        row = if cx - last_x < LABEL_GAP_PX { row + 1 } else { 0 };
        last_x = cx;
        let f = font(LABEL_PX - 3.0).pos(text_anchor::Pos::new(text_anchor::HPos::Center, text_anchor::VPos::Top));
        root.draw_text(label, &f, (cx, top + 2 + 15 * row))?;
    }
    for s in &p.scatter {
        let r = s.radius;
        if s.colors.is_empty() {
            let style = if s.filled { s.color.mix(0.85).filled() } else { s.color.stroke_width(2) };
            chart.draw_series(s.points.iter().map(move |&pt| Circle::new(pt, r, style)))?;
        } else {
            // Outlines first, then the fills: overlapping discs keep their colours.
            chart.draw_series(s.points.iter().map(move |&pt| Circle::new(pt, r + 1, DISC_EDGE.filled())))?;
            chart.draw_series(s.points.iter().zip(&s.colors).map(move |(&pt, c)| Circle::new(pt, r, c.filled())))?;
        }
    }
    for l in &p.lines {
        for seg in &l.segments {
            if seg.len() < 2 {
                continue;
            }
            let style = l.color.stroke_width(l.width);
            match l.dash {
                None => {
                    chart.draw_series(LineSeries::new(seg.iter().copied(), style))?;
                }
                Some((d, g)) => {
                    chart.draw_series(DashedLineSeries::new(seg.iter().copied(), d, g, style))?;
                }
            }
        }
    }
    let px = |pt: (f64, f64)| {
        let (x, y) = chart.backend_coord(&pt);
        (x - base.0, y - base.1)
    };
    for l in &p.lines {
        if let Some(m) = l.marker {
            let every = l.marker_every.max(1);
            let mut k = 0usize;
            for seg in &l.segments {
                for &pt in seg {
                    if k % every == l.marker_offset % every && pt.0 >= x0 && pt.0 <= x1 {
                        draw_marker(root, m, px(pt), 5, l.color)?;
                    }
                    k += 1;
                }
            }
        }
    }
    for &pt in &p.crosses {
        root.draw(&Cross::new(px(pt), 5, BLACK.stroke_width(2)))?;
    }
    for &(from, to) in &p.arrows {
        draw_arrow(root, px(from), px(to), GREY_DARK)?;
    }
    Ok(())
}

pub(crate) const GREY_DARK: RGBColor = RGBColor(60, 60, 60);
/// Shading of a hysteresis band.
pub(crate) const BAND_COLOR: RGBColor = RGBColor(243, 231, 205);

/// An arrow from pixel `from` to pixel `to`: a shaft and a filled head.
fn draw_arrow<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    from: (i32, i32),
    to: (i32, i32),
    color: RGBColor,
) -> DResult {
    let (dx, dy) = ((to.0 - from.0) as f64, (to.1 - from.1) as f64);
    let len = dx.hypot(dy);
    if len < 1.0 {
        return Ok(());
    }
    let (ux, uy) = (dx / len, dy / len);
    let (head, half) = (14.0_f64.min(0.5 * len), 7.0);
    let base = (to.0 as f64 - head * ux, to.1 as f64 - head * uy);
    let corner = |s: f64| ((base.0 - s * half * uy).round() as i32, (base.1 + s * half * ux).round() as i32);
    let shaft_end = (base.0.round() as i32, base.1.round() as i32);
    root.draw(&PathElement::new(vec![from, shaft_end], color.stroke_width(2)))?;
    root.draw(&Polygon::new(vec![to, corner(1.0), corner(-1.0)], color.filled()))?;
    Ok(())
}
