//! Fit figures: 2-D slices of a fit's objective through its best point, one heatmap per pair
//! of free parameters, from the `slice` rows of `evaluations.csv` (log colour scale).

use std::collections::BTreeMap;
use std::path::Path;

use super::csvio::Table;
use super::error::PlotError;
use super::heatmap::{Cell, HeatmapFig, Scale};
use super::options::PlotOptions;
use super::style::{self, fmt_num, Drawn, Legend};
use crate::format::FIT_EVALUATIONS_COLUMNS;

/// One heatmap per slice pair of `evaluations.csv`.
pub(crate) fn objective_slices(
    csv: &Path,
    out: &Path,
    opts: &PlotOptions,
    written: &mut Drawn,
) -> Result<(), PlotError> {
    let t = Table::read(csv)?;
    let c_stage = t.col(FIT_EVALUATIONS_COLUMNS[1])?;
    let c_slice = t.col(FIT_EVALUATIONS_COLUMNS[3])?;
    let c_obj = t.col("objective")?;
    // pair → (a, b, objective) rows.
    let mut pairs: BTreeMap<String, Vec<(f64, f64, Option<f64>)>> = BTreeMap::new();
    let mut best: Option<(f64, u64)> = None;
    for (line, rec) in &t.rows {
        let obj = t.opt_f64(*line, rec, c_obj)?;
        if let Some(o) = obj {
            if best.is_none_or(|(b, _)| o < b) {
                best = Some((o, *line));
            }
        }
        if t.str(rec, c_stage) != "slice" {
            continue;
        }
        let pair = t.str(rec, c_slice);
        let Some((a, b)) = pair.split_once(':') else { continue };
        let (ca, cb) = (t.col(a)?, t.col(b)?);
        pairs.entry(pair.to_string()).or_default().push((t.f64(*line, rec, ca)?, t.f64(*line, rec, cb)?, obj));
    }
    for (pair, rows) in &pairs {
        let (a, b) = pair.split_once(':').expect("split above");
        let distinct = |k: fn(&(f64, f64, Option<f64>)) -> f64| {
            let mut v: Vec<f64> = rows.iter().map(k).collect();
            v.sort_by(f64::total_cmp);
            v.dedup();
            v
        };
        let (xs, ys) = (distinct(|r| r.0), distinct(|r| r.1));
        let mut cells = vec![Cell::Missing; xs.len() * ys.len()];
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        for &(x, y, o) in rows {
            let ix = xs.partition_point(|v| *v < x);
            let iy = ys.partition_point(|v| *v < y);
            cells[iy * xs.len() + ix] = match o {
                Some(o) if o > 0.0 => {
                    lo = lo.min(o);
                    hi = hi.max(o);
                    Cell::Value(o, false)
                }
                Some(_) => Cell::Value(f64::MIN_POSITIVE, false),
                None => Cell::Failed,
            };
        }
        if !lo.is_finite() {
            continue;
        }
        if hi / lo < 1.0001 {
            hi = lo * 1.5;
        }
        let subtitle = format!(
            "other free parameters at the best point of the search stages; J = weighted RMS of ln(observed / target){}",
            best.map_or(String::new(), |(b, _)| format!("; least J of the fit {}", fmt_num(b)))
        );
        let mut fig = HeatmapFig::single(
            format!("Fit objective over {a} × {b}"),
            subtitle,
            xs,
            ys,
            cells,
            Scale::Log { min: lo, max: hi },
        );
        fig.xlabel = a.to_string();
        fig.ylabel = b.to_string();
        fig.bar_label = "objective (RMS log ratio)".into();
        fig.extra_notes = vec![Legend::Note("hatched: failed or infeasible".into())];
        style::render(&fig, out, &format!("fit-slice_{a}-{b}"), opts, written)?;
    }
    Ok(())
}
