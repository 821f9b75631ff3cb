//! Shared drawing machinery: embedded font, colours and colour maps, number formatting,
//! titles, the legend column, figure sizes of small multiples, and atomic PNG/SVG output of
//! a [`Figure`] with its one-line caption.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor;

use super::error::PlotError;
use super::options::PlotOptions;
use crate::output::{replace_atomically, Temporary};

/// DejaVu Sans, embedded so that text renders the same without system fonts.
static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
/// Family name under which the embedded font is registered.
pub(crate) const FAMILY: &str = "sans-serif";

static FONT_INIT: Once = Once::new();

/// Registers the embedded font with plotters (idempotent).
pub(crate) fn init_font() {
    FONT_INIT.call_once(|| {
        for style in [FontStyle::Normal, FontStyle::Bold, FontStyle::Italic, FontStyle::Oblique] {
            // The font is a valid TrueType file compiled in: failure is impossible
            // short of a corrupted build, and then text simply would not render.
            let _ = plotters::style::register_font(FAMILY, style, FONT);
        }
    });
}

pub(crate) fn font(size: f64) -> TextStyle<'static> {
    (FAMILY, size).into_font().color(&BLACK)
}

pub(crate) const TITLE_PX: f64 = 26.0;
pub(crate) const SUBTITLE_PX: f64 = 19.0;
pub(crate) const LABEL_PX: f64 = 18.0;
pub(crate) const DESC_PX: f64 = 21.0;
pub(crate) const LEGEND_PX: f64 = 17.0;
/// Heading of one panel of small multiples.
pub(crate) const PANEL_TITLE_PX: f64 = 18.0;
/// Width of the legend column to the right of a chart.
pub(crate) const LEGEND_W: u32 = 270;
/// Pixel size of one panel of small multiples (width, height).
pub(crate) const SMALL_PANEL: (u32, u32) = (560, 400);
/// Most panels a row of small multiples holds.
pub(crate) const MAX_COLS: usize = 4;

/// Size of a figure of `n` panels laid out `cols` to a row: [`super::options::FIGURE_SIZE`] for one
/// panel, else [`SMALL_PANEL`] per panel plus the title and legend column.
pub(crate) fn grid_size(n: usize, cols: usize) -> (u32, u32) {
    if n <= 1 {
        return super::options::FIGURE_SIZE;
    }
    let cols = cols.clamp(1, n);
    let rows = n.div_ceil(cols);
    (LEGEND_W + 20 + cols as u32 * SMALL_PANEL.0, 80 + rows as u32 * SMALL_PANEL.1)
}

/// Columns for `n` small multiples: all in one row up to [`MAX_COLS`], else a near-square grid.
pub(crate) fn cols_for(n: usize) -> usize {
    if n <= MAX_COLS {
        n.max(1)
    } else {
        ((n as f64).sqrt().ceil() as usize).clamp(2, MAX_COLS)
    }
}

/// The one-line caption of a figure: its title, then its subtitle.
pub(crate) fn caption(title: &str, subtitle: &str) -> String {
    let mut rest = subtitle.chars();
    match rest.next() {
        None => title.to_string(),
        Some(first) => format!("{title}. {}{}", first.to_uppercase(), rest.as_str()),
    }
}

// Okabe–Ito colour-blind-safe palette.
pub(crate) const OI_BLUE: RGBColor = RGBColor(0, 114, 178);
pub(crate) const OI_VERMILION: RGBColor = RGBColor(213, 94, 0);
pub(crate) const OI_GREEN: RGBColor = RGBColor(0, 158, 115);
pub(crate) const OI_ORANGE: RGBColor = RGBColor(230, 159, 0);
pub(crate) const OI_SKY: RGBColor = RGBColor(86, 180, 233);
pub(crate) const OI_PURPLE: RGBColor = RGBColor(204, 121, 167);
pub(crate) const GREY: RGBColor = RGBColor(110, 110, 110);

/// Colour of a contact law wherever laws are overlaid.
pub(crate) fn law_color(law: &str) -> RGBColor {
    match law {
        "hertz" => OI_BLUE,
        "cubic" => OI_VERMILION,
        "power" => OI_GREEN,
        _ => OI_PURPLE,
    }
}

/// Colour of a continuation direction in bifurcation diagrams.
pub(crate) fn direction_color(dir: &str) -> RGBColor {
    match dir {
        "up" => OI_BLUE,
        "down" => OI_VERMILION,
        _ => BLACK,
    }
}

/// `n` distinct colours for the values of a grouping axis: Okabe–Ito for up to 6,
/// otherwise evenly spaced samples of viridis (dark to green-yellow).
pub(crate) fn group_colors(n: usize) -> Vec<RGBColor> {
    let oi = [OI_BLUE, OI_VERMILION, OI_GREEN, OI_PURPLE, OI_ORANGE, OI_SKY];
    if n <= oi.len() {
        oi[..n].to_vec()
    } else {
        (0..n).map(|i| viridis(0.9 * i as f64 / (n - 1) as f64)).collect()
    }
}

/// Viridis (matplotlib's default map), sampled at 10 evenly spaced points; linear
/// interpolation between them. (plotters' own `ViridisRGB` sits behind its `colormaps`
/// feature, which this crate does not enable.)
const VIRIDIS: [(u8, u8, u8); 10] = [
    (0x44, 0x01, 0x54),
    (0x48, 0x28, 0x78),
    (0x3e, 0x4a, 0x89),
    (0x31, 0x68, 0x8e),
    (0x26, 0x82, 0x8e),
    (0x1f, 0x9e, 0x89),
    (0x35, 0xb7, 0x79),
    (0x6d, 0xcd, 0x59),
    (0xb4, 0xde, 0x2c),
    (0xfd, 0xe7, 0x25),
];

fn interpolate(table: &[(u8, u8, u8)], t: f64) -> RGBColor {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let u = t * (table.len() - 1) as f64;
    let i = (u.floor() as usize).min(table.len() - 2);
    let f = u - i as f64;
    let (a, b) = (table[i], table[i + 1]);
    let mix = |x: u8, y: u8| (x as f64 + (y as f64 - x as f64) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// Viridis at `t` ∈ [0, 1].
pub(crate) fn viridis(t: f64) -> RGBColor {
    interpolate(&VIRIDIS, t)
}

/// ColorBrewer RdBu (reversed: blue for negative, red for positive), a perceptually
/// ordered diverging map with a neutral white centre.
const RDBU: [(u8, u8, u8); 11] = [
    (5, 48, 97),
    (33, 102, 172),
    (67, 147, 195),
    (146, 197, 222),
    (209, 229, 240),
    (247, 247, 247),
    (253, 219, 199),
    (244, 165, 130),
    (214, 96, 77),
    (178, 24, 43),
    (103, 0, 31),
];

/// Diverging colour at `t` ∈ [−1, 1] (0 = white).
pub(crate) fn diverging(t: f64) -> RGBColor {
    let t = if t.is_nan() { 0.0 } else { t.clamp(-1.0, 1.0) };
    interpolate(&RDBU, (t + 1.0) / 2.0)
}

/// Symmetric limit of a diverging colour scale robust to a few extreme values: the 98th
/// percentile of `|v|` over the finite `vals`, taken as the order statistic at or below
/// rank 0.98 (n − 1), so that the single largest value of a grid of fewer than ~50 cells
/// never sets the scale; the largest `|v|` when that is 0, and 1 when there are no
/// values or all are 0. Values beyond it saturate at the end colours.
pub(crate) fn robust_absmax(vals: impl Iterator<Item = f64>) -> f64 {
    let mut a: Vec<f64> = vals.filter(|v| v.is_finite()).map(f64::abs).collect();
    if a.is_empty() {
        return 1.0;
    }
    a.sort_by(f64::total_cmp);
    let v = a[(0.98 * (a.len() - 1) as f64).floor() as usize];
    let max = a[a.len() - 1];
    if v > 0.0 {
        v
    } else if max > 0.0 {
        max
    } else {
        1.0
    }
}

/// Perceived luminance (0–255) of a colour.
pub(crate) fn luminance(c: RGBColor) -> f64 {
    0.299 * c.0 as f64 + 0.587 * c.1 as f64 + 0.114 * c.2 as f64
}

/// Fixed categorical colour of a motion type (same in every figure): P-k blues and greens,
/// torus orange, torus/P-k lighter oranges, chaotic red, unsettled grey, undetermined light grey.
pub(crate) fn motion_color(m: &str) -> RGBColor {
    match m {
        "P1" => RGBColor(0, 114, 178),
        "P2" => RGBColor(86, 180, 233),
        "P3" => RGBColor(0, 158, 115),
        "P4" => RGBColor(120, 200, 110),
        "P5" => RGBColor(30, 60, 150),
        "P6" => RGBColor(0, 110, 70),
        "P7" => RGBColor(150, 200, 230),
        "P8" => RGBColor(170, 225, 170),
        "torus" => RGBColor(230, 120, 0),
        "torus/P2" => RGBColor(245, 160, 40),
        "torus/P3" => RGBColor(250, 185, 90),
        "torus/P4" => RGBColor(240, 200, 60),
        "torus/P5" => RGBColor(255, 205, 150),
        "torus/P6" => RGBColor(225, 170, 120),
        "torus/P7" => RGBColor(255, 225, 120),
        "torus/P8" => RGBColor(255, 230, 190),
        "chaotic" => RGBColor(200, 20, 30),
        "unsettled" => RGBColor(120, 120, 120),
        "undetermined" => RGBColor(200, 200, 200),
        _ => RGBColor(60, 60, 60),
    }
}

/// Display order of motion types: P1…P8, torus, torus/P2…P8, chaotic, unsettled,
/// undetermined.
pub(crate) fn motion_rank(m: &str) -> (usize, usize) {
    if let Some(n) = m.strip_prefix('P').and_then(|s| s.parse::<usize>().ok()) {
        return (0, n);
    }
    if let Some(n) = m.strip_prefix("torus/P").and_then(|s| s.parse::<usize>().ok()) {
        return (1, n);
    }
    match m {
        "torus" => (1, 1),
        "chaotic" => (2, 0),
        "unsettled" => (3, 0),
        "undetermined" => (4, 0),
        _ => (5, 0),
    }
}

/// A number for tick labels and titles: up to 4 significant digits, no trailing zeros,
/// scientific notation outside [1e-3, 1e6).
pub(crate) fn fmt_num(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return if v.is_finite() { "0".into() } else { format!("{v}") };
    }
    let a = v.abs();
    if !(1e-3..1e6).contains(&a) {
        let s = format!("{:.3e}", v);
        // trim mantissa zeros: 1.500e5 -> 1.5e5
        if let Some((m, e)) = s.split_once('e') {
            let m = if m.contains('.') { m.trim_end_matches('0').trim_end_matches('.') } else { m };
            return format!("{m}e{e}");
        }
        return s;
    }
    let digits = (4 - 1 - a.log10().floor() as i32).max(0) as usize;
    let s = format!("{:.*}", digits, v);
    let s = if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.').to_string() } else { s };
    if s == "-0" {
        "0".into()
    } else {
        s
    }
}

/// A value as it appears in a file name: `12.5` → `12p5`, `-3` → `m3`.
pub(crate) fn fmt_file(v: f64) -> String {
    let s = if v.fract() == 0.0 && v.abs() < 1e15 {
        format!("{}", v as i64)
    } else {
        let s = format!("{:.6}", v);
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    };
    s.replace('-', "m").replace('.', "p")
}

/// Error raised inside drawing code; converted from any plotters error.
pub(crate) struct DrawErr(pub String);

impl<E: std::error::Error> From<E> for DrawErr {
    fn from(e: E) -> Self {
        DrawErr(e.to_string())
    }
}

pub(crate) type DResult<T = ()> = Result<T, DrawErr>;

/// A figure that can be drawn on any plotters backend.
pub(crate) trait Figure {
    fn size(&self) -> (u32, u32) {
        super::options::FIGURE_SIZE
    }
    /// One line saying what the figure shows (the report page's caption).
    fn caption(&self) -> String;
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DResult;
}

/// The figures drawn so far: their files (PNG, then SVG when asked) and, per figure, the
/// PNG and its caption.
#[derive(Debug, Default, Clone)]
pub struct Drawn {
    /// Every file written, in drawing order.
    pub files: Vec<PathBuf>,
    /// Each figure's PNG and its one-line caption, in drawing order.
    pub figures: Vec<(PathBuf, String)>,
}

/// Creates the figures directory `dir` if needed; a symbolic link there is refused, so no
/// figure is written through one.
pub(crate) fn ensure_dir(dir: &Path) -> Result<(), PlotError> {
    if std::fs::symlink_metadata(dir).is_ok_and(|m| m.file_type().is_symlink()) {
        let why = "is a symbolic link; figures are written only into a real directory (remove the link)";
        return Err(PlotError::Io {
            file: dir.to_path_buf(),
            source: std::io::Error::new(std::io::ErrorKind::AlreadyExists, why),
        });
    }
    std::fs::create_dir_all(dir).map_err(|e| PlotError::Io { file: dir.to_path_buf(), source: e })
}

/// `stem` as one file name inside the figures directory: every character but ASCII letters,
/// digits, `_`, `-` and `.` becomes `_`, and a leading `.` gets a `_` before it (no separator,
/// no `..`, no hidden file). Stems are built from fixed words and validated CSV values; this is the last
/// guard that no figure is written outside its directory.
pub(crate) fn file_stem(stem: &str) -> String {
    let mut out: String =
        stem.chars().map(|c| if c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.') { c } else { '_' }).collect();
    if out.is_empty() || out.starts_with('.') {
        out.replace_range(0..0, "_");
    }
    out
}

/// Draws `fig` to `dir/stem.png` (and `dir/stem.svg` when `opts.svg`), each written to a
/// temporary name in `dir` first and renamed into place; pushes the paths to `written`.
pub(crate) fn render<F: Figure>(
    fig: &F,
    dir: &Path,
    stem: &str,
    opts: &PlotOptions,
    written: &mut Drawn,
) -> Result<(), PlotError> {
    init_font();
    let stem = &file_stem(stem);
    let size = fig.size();
    let png = dir.join(format!("{stem}.png"));
    let io = |file: &Path| {
        let file = file.to_path_buf();
        move |source| PlotError::Io { file, source }
    };
    replace_atomically(
        &png,
        Temporary::KeepExtension,
        |tmp| {
            let res = (|| -> DResult {
                let root = BitMapBackend::new(tmp, size).into_drawing_area();
                root.fill(&WHITE)?;
                fig.draw(&root)?;
                root.present()?;
                Ok(())
            })();
            res.map_err(|DrawErr(message)| PlotError::Draw { file: png.clone(), message })
        },
        io(&png),
    )?;
    written.figures.push((png.clone(), fig.caption()));
    written.files.push(png);

    if opts.svg {
        let svg = dir.join(format!("{stem}.svg"));
        let mut text = String::new();
        let res = (|| -> DResult {
            let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
            root.fill(&WHITE)?;
            fig.draw(&root)?;
            root.present()?;
            Ok(())
        })();
        if let Err(DrawErr(message)) = res {
            return Err(PlotError::Draw { file: svg, message });
        }
        replace_atomically(
            &svg,
            Temporary::KeepExtension,
            |tmp| std::fs::write(tmp, text.as_bytes()).map_err(io(tmp)),
            io(&svg),
        )?;
        written.files.push(svg);
    }
    Ok(())
}

/// Largest font size ≤ `px` at which `text` fits in `width` pixels.
pub(crate) fn fit_font<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    text: &str,
    px: f64,
    width: u32,
) -> TextStyle<'static> {
    let mut size = px;
    while size > 9.0 {
        let f = font(size);
        match area.estimate_text_size(text, &f) {
            Ok((w, _)) if w <= width => return f,
            Err(_) => return f,
            _ => size -= 1.0,
        }
    }
    font(size)
}

/// Draws a centred title and an optional subtitle on top of `root`; returns the area
/// below them.
pub(crate) fn titled<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    subtitle: &str,
) -> DResult<DrawingArea<DB, Shift>> {
    let (w, _) = root.dim_in_pixel();
    let avail = w.saturating_sub(40);
    let tf = fit_font(root, title, TITLE_PX, avail);
    let mut y = 12;
    root.draw_text(
        title,
        &tf.clone().pos(text_anchor::Pos::new(text_anchor::HPos::Center, text_anchor::VPos::Top)),
        (w as i32 / 2, y),
    )?;
    y += TITLE_PX as i32 + 8;
    if !subtitle.is_empty() {
        let sf = fit_font(root, subtitle, SUBTITLE_PX, avail).color(&RGBColor(60, 60, 60));
        root.draw_text(
            subtitle,
            &sf.pos(text_anchor::Pos::new(text_anchor::HPos::Center, text_anchor::VPos::Top)),
            (w as i32 / 2, y),
        )?;
        y += SUBTITLE_PX as i32 + 8;
    }
    let (_, rest) = root.split_vertically(y + 4);
    Ok(rest)
}

/// A legend entry drawn in the legend column.
#[derive(Clone)]
pub(crate) enum Legend {
    /// Bold-ish heading line.
    Heading(String),
    /// A line sample: colour, width, dash (None = solid, Some((dash, gap))).
    Line(RGBColor, u32, Option<(u32, u32)>, String),
    /// A marker sample.
    Marker(Marker, RGBColor, String),
    /// A filled square.
    Swatch(RGBColor, String),
    /// A hatched grey square (failed runs).
    Hatch(String),
    /// A white square with a grey border (no data).
    Empty(String),
    /// A white square with a grey border and a dash (a value that was not computed).
    Blank(String),
    /// A pale square with a dot stipple (an inconclusive value).
    Stipple(String),
    /// A disc of the given radius, fill colour and dark outline (scatter colour-coded by
    /// a value).
    Disc(i32, RGBColor, String),
    /// A free line of text.
    Note(String),
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub(crate) enum Marker {
    Circle,
    /// Hollow circle.
    Ring,
    Cross,
}

/// Draws `m` centred at `c` (pixel coordinates of `area`).
pub(crate) fn draw_marker<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    m: Marker,
    c: (i32, i32),
    size: i32,
    color: RGBColor,
) -> DResult {
    match m {
        Marker::Circle => {
            area.draw(&Circle::new(c, size, color.filled()))?;
        }
        Marker::Ring => {
            area.draw(&Circle::new(c, size, color.stroke_width(2)))?;
        }
        Marker::Cross => {
            area.draw(&Cross::new(c, size, color.stroke_width(2)))?;
        }
    }
    Ok(())
}

/// Draws a vertical legend column into `area`, starting `top` px from its top.
pub(crate) fn draw_legend<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, entries: &[Legend], top: i32) -> DResult {
    let (w, _) = area.dim_in_pixel();
    let x0 = 10;
    let sym_w = 36;
    let tx = x0 + sym_w + 10;
    let avail = (w as i32 - tx - 6).max(40) as u32;
    let row = 27;
    let mut y = top;
    let left = text_anchor::Pos::new(text_anchor::HPos::Left, text_anchor::VPos::Center);
    for e in entries {
        let cy = y + row / 2;
        match e {
            Legend::Heading(t) => {
                let f = fit_font(area, t, LEGEND_PX + 1.0, w - 2 * x0 as u32);
                area.draw_text(t, &f.pos(left), (x0, cy))?;
            }
            Legend::Note(t) => {
                let f = fit_font(area, t, LEGEND_PX - 2.0, w - 2 * x0 as u32).color(&RGBColor(70, 70, 70));
                area.draw_text(t, &f.pos(left), (x0, cy))?;
            }
            Legend::Line(c, width, dash, t) => {
                let pts = vec![(x0, cy), (x0 + sym_w, cy)];
                match dash {
                    None => {
                        area.draw(&PathElement::new(pts, c.stroke_width(*width)))?;
                    }
                    Some((d, g)) => {
                        area.draw(&DashedPathElement::new(pts, *d, *g, c.stroke_width(*width)))?;
                    }
                }
                area.draw_text(t, &fit_font(area, t, LEGEND_PX, avail).pos(left), (tx, cy))?;
            }
            Legend::Marker(m, c, t) => {
                draw_marker(area, *m, (x0 + sym_w / 2, cy), 5, *c)?;
                area.draw_text(t, &fit_font(area, t, LEGEND_PX, avail).pos(left), (tx, cy))?;
            }
            Legend::Swatch(c, t) => {
                area.draw(&Rectangle::new([(x0 + 6, cy - 9), (x0 + sym_w - 6, cy + 9)], c.filled()))?;
                area.draw(&Rectangle::new([(x0 + 6, cy - 9), (x0 + sym_w - 6, cy + 9)], GREY.stroke_width(1)))?;
                area.draw_text(t, &fit_font(area, t, LEGEND_PX, avail).pos(left), (tx, cy))?;
            }
            Legend::Hatch(t) => {
                let r = (x0 + 6, cy - 9, x0 + sym_w - 6, cy + 9);
                draw_hatch(area, r)?;
                area.draw(&Rectangle::new([(r.0, r.1), (r.2, r.3)], GREY.stroke_width(1)))?;
                area.draw_text(t, &fit_font(area, t, LEGEND_PX, avail).pos(left), (tx, cy))?;
            }
            Legend::Empty(t) => {
                area.draw(&Rectangle::new([(x0 + 6, cy - 9), (x0 + sym_w - 6, cy + 9)], GREY.stroke_width(1)))?;
                area.draw_text(t, &fit_font(area, t, LEGEND_PX, avail).pos(left), (tx, cy))?;
            }
            Legend::Blank(t) => {
                draw_blank(area, (x0 + 6, cy - 9, x0 + sym_w - 6, cy + 9))?;
                area.draw_text(t, &fit_font(area, t, LEGEND_PX, avail).pos(left), (tx, cy))?;
            }
            Legend::Stipple(t) => {
                let r = (x0 + 6, cy - 9, x0 + sym_w - 6, cy + 9);
                area.draw(&Rectangle::new([(r.0, r.1), (r.2, r.3)], diverging(0.0).filled()))?;
                draw_stipple(area, r, diverging(0.0))?;
                area.draw(&Rectangle::new([(r.0, r.1), (r.2, r.3)], GREY.stroke_width(1)))?;
                area.draw_text(t, &fit_font(area, t, LEGEND_PX, avail).pos(left), (tx, cy))?;
            }
            Legend::Disc(radius, c, t) => {
                draw_disc(area, (x0 + sym_w / 2, cy), *radius, *c)?;
                area.draw_text(t, &fit_font(area, t, LEGEND_PX, avail).pos(left), (tx, cy))?;
            }
        }
        y += row;
    }
    Ok(())
}

/// Fills pixel rectangle `(x0, y0, x1, y1)` of `area` light grey with dark diagonal
/// hatching (the mark of a failed run).
pub(crate) fn draw_hatch<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    (x0, y0, x1, y1): (i32, i32, i32, i32),
) -> DResult {
    area.draw(&Rectangle::new([(x0, y0), (x1, y1)], RGBColor(225, 225, 225).filled()))?;
    let spacing = 7;
    let (w, h) = (x1 - x0, y1 - y0);
    // lines x - x0 + (y - y0) = s, i.e. going up-right
    let mut s = spacing / 2;
    while s < w + h {
        // start on left edge or bottom... parametrise by u = x - x0, v = y - y0, u + v = s
        let (ua, va) = if s <= h { (0, s) } else { (s - h, h) };
        let (ub, vb) = if s <= w { (s, 0) } else { (w, s - w) };
        area.draw(&PathElement::new(
            vec![(x0 + ua, y0 + va), (x0 + ub, y0 + vb)],
            RGBColor(90, 90, 90).stroke_width(1),
        ))?;
        s += spacing;
    }
    Ok(())
}

/// Outline colour of colour-coded discs (a pale fill stays visible on white).
pub(crate) const DISC_EDGE: RGBColor = RGBColor(40, 40, 40);

/// A filled disc of radius `r` with a 1 px dark outline, centred at `c`.
pub(crate) fn draw_disc<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    c: (i32, i32),
    r: i32,
    fill: RGBColor,
) -> DResult {
    area.draw(&Circle::new(c, r + 1, DISC_EDGE.filled()))?;
    area.draw(&Circle::new(c, r, fill.filled()))?;
    Ok(())
}

/// Marks pixel rectangle `(x0, y0, x1, y1)` as "value not computed": a grey border and a
/// short grey dash in the middle, on white.
pub(crate) fn draw_blank<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    (x0, y0, x1, y1): (i32, i32, i32, i32),
) -> DResult {
    area.draw(&Rectangle::new([(x0, y0), (x1, y1)], WHITE.filled()))?;
    area.draw(&Rectangle::new([(x0, y0), (x1, y1)], GREY.stroke_width(1)))?;
    let (cx, cy) = ((x0 + x1) / 2, (y0 + y1) / 2);
    let h = ((x1 - x0).abs() / 5).clamp(3, 10);
    area.draw(&PathElement::new(vec![(cx - h, cy), (cx + h, cy)], GREY.stroke_width(2)))?;
    Ok(())
}

/// Stipples pixel rectangle `(x0, y0, x1, y1)` (drawn over a cell of colour `under`) with a
/// staggered grid of small dots: black on light colours, white on dark ones. A cell
/// narrower than two dot spacings gets one column of dots down its middle, so that the
/// thin cells of long sweeps are marked too.
pub(crate) fn draw_stipple<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    (x0, y0, x1, y1): (i32, i32, i32, i32),
    under: RGBColor,
) -> DResult {
    let dot = if luminance(under) < 110.0 { WHITE } else { BLACK };
    let spacing = 11;
    let (xa, xb, ya, yb) = (x0.min(x1), x0.max(x1), y0.min(y1), y0.max(y1));
    let narrow = xb - xa < 2 * spacing;
    let mut row = 0;
    let mut y = ya + spacing / 2;
    while y < yb - 1 {
        if narrow {
            let x = (xa + xb) / 2;
            area.draw(&Rectangle::new([(x - 1, y - 1), (x + 1, y + 1)], dot.filled()))?;
        } else {
            let mut x = xa + spacing / 2 + if row % 2 == 1 { spacing / 2 } else { 0 };
            while x < xb - 1 {
                area.draw(&Rectangle::new([(x - 1, y - 1), (x + 1, y + 1)], dot.filled()))?;
                x += spacing;
            }
        }
        y += spacing;
        row += 1;
    }
    Ok(())
}

#[cfg(test)]
mod file_stem_tests {
    use super::file_stem;

    #[test]
    fn a_stem_is_one_plain_file_name() {
        assert_eq!(
            file_stem("amplitude_hertz_none_x_speed_rad_s-clearance_um"),
            "amplitude_hertz_none_x_speed_rad_s-clearance_um"
        );
        for evil in ["../../etc/x", "/abs/x", "..", ".", "a\\b", "", "a/../../b", "x\0y"] {
            let s = file_stem(evil);
            assert!(!s.contains('/') && !s.contains('\\') && !s.contains('\0'), "{evil:?} -> {s:?}");
            assert!(!s.is_empty() && !s.starts_with('.'), "{evil:?} -> {s:?}");
            let p = std::path::Path::new("figs").join(format!("{s}.png"));
            assert_eq!(p.parent(), Some(std::path::Path::new("figs")), "{evil:?} -> {}", p.display());
        }
    }
}
