//! Static figures: bearing force against deformation (paper Fig. 3) and radial stiffness
//! against force with the design-manual Eq. 3 (paper Fig. 4).

use std::path::Path;

use plotters::style::RGBColor;

use super::data::NumTable;
use super::error::PlotError;
use super::options::{PlotOptions, FIGURE_SIZE, TALL_FIGURE_SIZE};
use super::panel::{Line, Panel, PanelFig};
use super::style::{self, law_color, Drawn, Legend};

const EQ3_COLOR: RGBColor = RGBColor(0, 0, 0);

/// Points (x, y) of columns `xi`, `yi`, skipping empty cells, x scaled by `sx`, y by `sy`.
fn pairs(t: &NumTable, xi: usize, yi: usize, sx: f64, sy: f64) -> Vec<(f64, f64)> {
    let mut v: Vec<(f64, f64)> =
        t.cols[xi].iter().zip(&t.cols[yi]).filter_map(|(x, y)| Some((x.as_ref()? * sx, y.as_ref()? * sy))).collect();
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    v
}

pub(crate) fn force_deformation(
    t: &NumTable,
    out: &Path,
    opts: &PlotOptions,
    written: &mut Drawn,
) -> Result<(), PlotError> {
    let mut p = Panel::new("radial deformation δr [µm]", "radial force Fr [kN]");
    p.y_zero = true;
    let h = pairs(t, 0, 1, 1.0, 1e-3);
    let c = pairs(t, 0, 2, 1.0, 1e-3);
    p.lines.push(Line::solid(h, law_color("hertz"), 4));
    let mut lc = Line::solid(c, law_color("cubic"), 2);
    lc.dash = Some((10, 6));
    p.lines.push(lc);
    let fig = PanelFig {
        title: "Radial force against radial deformation — Hertz and cubic bearing fits".into(),
        subtitle: "bearing level, paper Eqs. 1–2 (Fig. 3)".into(),
        panels: vec![p],
        cols: 1,
        legend: vec![
            Legend::Heading("model".into()),
            Legend::Line(law_color("hertz"), 4, None, "Hertz  Fr = Cb δr^1.5".into()),
            Legend::Line(law_color("cubic"), 2, Some((10, 6)), "cubic polynomial".into()),
        ],
        colorbar: None,
        size: FIGURE_SIZE,
    };
    style::render(&fig, out, "static_force-deformation", opts, written)
}

pub(crate) fn stiffness_force(
    t: &NumTable,
    out: &Path,
    opts: &PlotOptions,
    written: &mut Drawn,
) -> Result<(), PlotError> {
    let mut top = Panel::new("radial force Fr [kN]", "radial stiffness [kN/mm]");
    top.y_zero = true;
    let h = pairs(t, 0, 1, 1e-3, 1e-3);
    let c = pairs(t, 0, 2, 1e-3, 1e-3);
    let e = pairs(t, 0, 3, 1e-3, 1e-3);
    top.lines.push(Line::solid(h.clone(), law_color("hertz"), 4));
    top.lines.push(Line::solid(c.clone(), law_color("cubic"), 2));
    let mut le = Line::solid(e.clone(), EQ3_COLOR, 2);
    le.dash = Some((10, 6));
    top.lines.push(le);

    // Relative deviation from Eq. 3 where both are present and Eq. 3 is non-zero.
    let mut bottom = Panel::new("radial force Fr [kN]", "deviation from Eq. 3 [%]");
    bottom.y_zero = true;
    let rel = |model: usize| -> Vec<(f64, f64)> {
        let mut v: Vec<(f64, f64)> = (0..t.cols[0].len())
            .filter_map(|i| {
                let f = t.cols[0][i]?;
                let k = t.cols[model][i]?;
                let k3 = t.cols[3][i]?;
                (k3 != 0.0).then(|| (f * 1e-3, 100.0 * (k - k3) / k3))
            })
            .collect();
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
        v
    };
    bottom.lines.push(Line::solid(rel(1), law_color("hertz"), 4));
    bottom.lines.push(Line::solid(rel(2), law_color("cubic"), 2));
    bottom.lines.push(Line::solid(
        vec![(h.first().map(|p| p.0).unwrap_or(0.0), 0.0), (h.last().map(|p| p.0).unwrap_or(1.0), 0.0)],
        RGBColor(150, 150, 150),
        1,
    ));
    let fig = PanelFig {
        title: "Radial stiffness against radial force — Hertz, cubic and Eq. 3".into(),
        subtitle: "bearing level (paper Fig. 4); Eq. 3: Krr = 0.117e4 (Fr n² d cos⁵β)^(1/3) N/mm".into(),
        panels: vec![top, bottom],
        cols: 1,
        legend: vec![
            Legend::Heading("model".into()),
            Legend::Line(law_color("hertz"), 4, None, "Hertz".into()),
            Legend::Line(law_color("cubic"), 2, None, "cubic polynomial".into()),
            Legend::Line(EQ3_COLOR, 2, Some((10, 6)), "Eq. 3 (design manual)".into()),
            Legend::Note("lower panel: 100 (K − K_Eq3) / K_Eq3".into()),
        ],
        colorbar: None,
        size: TALL_FIGURE_SIZE,
    };
    style::render(&fig, out, "static_stiffness-force", opts, written)
}
