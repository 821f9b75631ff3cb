//! Basin-of-attraction figures from `basins.csv`: its typed rows, and one x0–y0 map per
//! parameter set (law, speed, clearance, eccentricity, mass), coloured by attractor id.

use std::path::Path;

use plotters::prelude::RGBColor;

use super::csvio::Table;
use super::data::{axis_cols, distinct, index_of, law_name, read_axes, same};
use super::error::PlotError;
use super::heatmap::{Cell, HeatmapFig, Scale};
use super::options::PlotOptions;
use super::style::{self, fmt_file, fmt_num, group_colors, Drawn, Legend};
use crate::format::col;

/// One row of `basins.csv`.
#[derive(Debug, Clone)]
pub(crate) struct BasinRow {
    pub law: String,
    /// speed, clearance, eccentricity, mass.
    pub p: [f64; 4],
    pub x0_um: f64,
    pub y0_um: f64,
    pub ok: bool,
    pub attractor: Option<u32>,
    pub amplitude_um: Option<f64>,
}

pub(crate) fn load_basins(path: &Path) -> Result<Vec<BasinRow>, PlotError> {
    let t = Table::read(path)?;
    let c_law = t.col(col::LAW)?;
    let c_p = axis_cols(&t)?;
    let (c_x0, c_y0) = (t.col(col::X0_UM)?, t.col(col::Y0_UM)?);
    let c_status = t.col(col::STATUS)?;
    let c_id = t.col(col::ATTRACTOR_ID)?;
    let c_amp = t.col("amplitude_um")?;
    let mut out = Vec::with_capacity(t.rows.len());
    for (line, rec) in &t.rows {
        let line = *line;
        let p = read_axes(&t, line, rec, &c_p)?;
        let ok = t.word(line, rec, c_status, &["ok", "nan", "diverged"], "ok, nan or diverged")? == "ok";
        let attractor = match t.opt_f64(line, rec, c_id)? {
            None => None,
            Some(v) if v >= 0.0 && v.fract() == 0.0 && v < 1e9 => Some(v as u32),
            Some(_) => {
                return Err(PlotError::BadValue {
                    file: t.file.clone(),
                    line,
                    column: col::ATTRACTOR_ID.into(),
                    value: t.str(rec, c_id).into(),
                    expected: "an attractor id (a whole number from 0) or empty",
                })
            }
        };
        out.push(BasinRow {
            law: t.file_word(line, rec, c_law)?,
            p,
            x0_um: t.f64(line, rec, c_x0)?,
            y0_um: t.f64(line, rec, c_y0)?,
            ok,
            attractor: attractor.filter(|_| ok),
            amplitude_um: t.opt_f64(line, rec, c_amp)?.filter(|_| ok),
        });
    }
    Ok(out)
}

/// `basins_LAW_SPEEDrad_s_clearance-C_eccentricity-E_mass-M.png` per parameter set: the
/// x0–y0 grid of starts, each cell coloured by the attractor it settled on (legend: id and
/// mean amplitude of its cells, share of the grid); unsettled cells blank, failed hatched.
pub(crate) fn basin_maps(
    rows: &[BasinRow],
    out: &Path,
    opts: &PlotOptions,
    written: &mut Drawn,
) -> Result<(), PlotError> {
    // Parameter sets in order of first appearance.
    let mut sets: Vec<(String, [f64; 4])> = Vec::new();
    for r in rows {
        if !sets.iter().any(|(l, p)| *l == r.law && p.iter().zip(&r.p).all(|(a, b)| same(*a, *b))) {
            sets.push((r.law.clone(), r.p));
        }
    }
    for (law, p) in sets {
        let sel: Vec<&BasinRow> =
            rows.iter().filter(|r| r.law == law && r.p.iter().zip(&p).all(|(a, b)| same(*a, *b))).collect();
        let xs = distinct(sel.iter().map(|r| r.x0_um));
        let ys = distinct(sel.iter().map(|r| r.y0_um));
        let n_att = sel.iter().filter_map(|r| r.attractor).max().map_or(0, |m| m as usize + 1);
        let mut cells = vec![Cell::Missing; xs.len() * ys.len()];
        for r in &sel {
            if let (Some(ix), Some(iy)) = (index_of(&xs, r.x0_um), index_of(&ys, r.y0_um)) {
                cells[iy * xs.len() + ix] = match (r.ok, r.attractor) {
                    (false, _) => Cell::Failed,
                    (true, None) => Cell::Off,
                    (true, Some(a)) => Cell::Cat(a as usize, false),
                };
            }
        }
        let colors = group_colors(n_att.max(1));
        let cats: Vec<(String, RGBColor)> = (0..n_att)
            .map(|a| {
                let members: Vec<f64> =
                    sel.iter().filter(|r| r.attractor == Some(a as u32)).filter_map(|r| r.amplitude_um).collect();
                let mean = members.iter().sum::<f64>() / members.len().max(1) as f64;
                let share = 100.0 * members.len() as f64 / sel.len().max(1) as f64;
                (format!("{a}: {} µm, {:.0} %", fmt_num(mean), share), colors[a])
            })
            .collect();
        let mut fig = HeatmapFig::single(
            format!("Basins of attraction — {} law, ω = {} rad/s", law_name(&law), fmt_num(p[0])),
            format!(
                "2δ₀ = {} µm, e = {} µm, m = {} kg; starts at rest; {} attractor(s)",
                fmt_num(p[1]),
                fmt_num(p[2]),
                fmt_num(p[3]),
                n_att
            ),
            xs,
            ys,
            cells,
            Scale::Categorical(cats),
        );
        fig.xlabel = "initial x0 [µm]".into();
        fig.ylabel = "initial y0 [µm] (+y downward)".into();
        fig.off_label = "unsettled (no attractor)".into();
        fig.legend_heading = "attractor: amplitude, share".into();
        fig.extra_notes = vec![Legend::Note("amplitude: larger half p-p of x, y".into())];
        let stem = format!(
            "basins_{law}_{}rad_s_clearance-{}_eccentricity-{}_mass-{}",
            fmt_file(p[0]),
            fmt_file(p[1]),
            fmt_file(p[2]),
            fmt_file(p[3])
        );
        style::render(&fig, out, &stem, opts, written)?;
    }
    Ok(())
}
