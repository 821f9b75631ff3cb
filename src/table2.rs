//! Paper Table 2 as a table: per speed, the largest spectral amplitude of x and y of each law,
//! the Hertz-vs-cubic relative errors, the paper's printed values beside them and the
//! difference; written as `table2.csv` and `table2.md` by a run with `output.table2 = true`.
//!
//! The amplitudes are `points.csv`'s `x_peak_amp_um` / `y_peak_amp_um`: the largest non-DC
//! peak of the one-sided amplitude spectrum of the record (`record_revs` whole revolutions at
//! `record_samples_per_rev`, mean removed, periodic Hann window, `A cos` shows as `A`, peak
//! refined off-bin; [`crate::observe::spectrum`]). The paper states none of its spectral
//! convention nor its rotor parameters (docs/model.md §4), so the printed values are what a
//! model run is compared with, not what it must reproduce.

use crate::format::{col, POINTS_CSV, TABLE2_COLUMNS, TABLE2_CSV, TABLE2_MD};
use crate::output::{num, write_atomic};
use crate::spec::Spec;
use anyhow::{anyhow, Context, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One row of the paper's Table 2 as printed: speed and the maximal spectral amplitudes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperRow {
    /// Shaft speed ω, rad/s.
    pub speed_rad_s: f64,
    /// Hertz law: largest spectral amplitude of x and of y, µm (printed in 10⁻⁶ m).
    pub x_hertz_um: f64,
    pub y_hertz_um: f64,
    /// Cubic ("polynomial") law: the same, µm.
    pub x_cubic_um: f64,
    pub y_cubic_um: f64,
    /// The printed relative errors `|x_h − x_p| / x_h` and `|y_h − y_p| / y_h`, %.
    pub x_rel_err_pct: f64,
    pub y_rel_err_pct: f64,
}

/// Paper Table 2, "Relative errors of the maximal amplitude of frequency spectrum", exactly as
/// printed (source paper `000_dc4b28a6437db59a.txt`, §4, Figs. 6–8). The one home of these
/// numbers: `table2.csv` and the `fit` targets `paper = "table2"` read them from here.
pub const PAPER_TABLE2: [PaperRow; 3] = [
    PaperRow {
        speed_rad_s: 300.0,
        x_hertz_um: 12.280,
        y_hertz_um: 6.491,
        x_cubic_um: 11.050,
        y_cubic_um: 7.003,
        x_rel_err_pct: 10.00,
        y_rel_err_pct: 7.89,
    },
    PaperRow {
        speed_rad_s: 500.0,
        x_hertz_um: 13.320,
        y_hertz_um: 11.980,
        x_cubic_um: 14.060,
        y_cubic_um: 12.540,
        x_rel_err_pct: 5.56,
        y_rel_err_pct: 4.67,
    },
    PaperRow {
        speed_rad_s: 700.0,
        x_hertz_um: 5.222,
        y_hertz_um: 7.527,
        x_cubic_um: 5.413,
        y_cubic_um: 6.705,
        x_rel_err_pct: 3.66,
        y_rel_err_pct: 10.92,
    },
];

impl PaperRow {
    /// The amplitude of `coord` (`"x"` or `"y"`) under `law` (`"hertz"` or `"cubic"`), µm.
    pub fn amplitude_um(&self, law: &str, coord: &str) -> Option<f64> {
        match (law, coord) {
            ("hertz", "x") => Some(self.x_hertz_um),
            ("hertz", "y") => Some(self.y_hertz_um),
            ("cubic", "x") => Some(self.x_cubic_um),
            ("cubic", "y") => Some(self.y_cubic_um),
            _ => None,
        }
    }
}

/// The paper's row at `speed_rad_s` (to 1e-9 relative), if it printed one.
pub fn paper_row(speed_rad_s: f64) -> Option<&'static PaperRow> {
    PAPER_TABLE2.iter().find(|r| (r.speed_rad_s - speed_rad_s).abs() <= 1e-9 * r.speed_rad_s)
}

/// `|h − c| / h` in %, the paper's relative error of the cubic against Hertz.
pub fn rel_err_pct(hertz: f64, cubic: f64) -> f64 {
    ((hertz - cubic) / hertz).abs() * 100.0
}

/// One computed row: a parameter point (speed, clearance, eccentricity, mass) with both laws.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    pub speed_rad_s: f64,
    pub clearance_um: f64,
    pub eccentricity_um: f64,
    pub mass_kg: f64,
    /// Largest spectral amplitudes, µm; NaN when the law's point failed.
    pub x_hertz_um: f64,
    pub y_hertz_um: f64,
    pub x_cubic_um: f64,
    pub y_cubic_um: f64,
}

impl Row {
    pub fn x_rel_err_pct(&self) -> f64 {
        rel_err_pct(self.x_hertz_um, self.x_cubic_um)
    }
    pub fn y_rel_err_pct(&self) -> f64 {
        rel_err_pct(self.y_hertz_um, self.y_cubic_um)
    }
}

/// The rows of `points_csv` (an independent run with both laws): one per parameter point in
/// the order of the file's first law, the Hertz and cubic amplitudes side by side.
pub fn rows_from_points(points_csv: &Path) -> Result<Vec<Row>> {
    let file = points_csv.display();
    let (_, mut rdr) = crate::plot::open_table(points_csv).with_context(|| format!("reading {file}"))?;
    let header = rdr.headers()?.clone();
    let idx = |name: &str| header.iter().position(|h| h == name).ok_or_else(|| anyhow!("{file}: no column {name}"));
    let [c_law, c_status, c_s, c_c, c_e, c_m, c_x, c_y] = [
        idx(col::LAW)?,
        idx(col::STATUS)?,
        idx(col::SPEED_RAD_S)?,
        idx(col::CLEARANCE_UM)?,
        idx(col::ECCENTRICITY_UM)?,
        idx(col::MASS_KG)?,
        idx("x_peak_amp_um")?,
        idx("y_peak_amp_um")?,
    ];
    // Key: the four axis values' bits, in file order.
    let mut order: Vec<[u64; 4]> = Vec::new();
    let mut by: BTreeMap<[u64; 4], Row> = BTreeMap::new();
    for (i, rec) in rdr.records().enumerate() {
        let rec = rec.with_context(|| format!("reading {file}"))?;
        let f = |c: usize| -> Result<f64> {
            let s = &rec[c];
            if s.is_empty() {
                return Ok(f64::NAN);
            }
            s.parse().map_err(|_| anyhow!("{file} line {}: column {} is not a number: {s:?}", i + 2, &header[c]))
        };
        let p = [f(c_s)?, f(c_c)?, f(c_e)?, f(c_m)?];
        let key = p.map(f64::to_bits);
        let ok = &rec[c_status] == "ok";
        let (x, y) = if ok { (f(c_x)?, f(c_y)?) } else { (f64::NAN, f64::NAN) };
        let row = by.entry(key).or_insert_with(|| {
            order.push(key);
            Row {
                speed_rad_s: p[0],
                clearance_um: p[1],
                eccentricity_um: p[2],
                mass_kg: p[3],
                x_hertz_um: f64::NAN,
                y_hertz_um: f64::NAN,
                x_cubic_um: f64::NAN,
                y_cubic_um: f64::NAN,
            }
        });
        match &rec[c_law] {
            "hertz" => (row.x_hertz_um, row.y_hertz_um) = (x, y),
            "cubic" => (row.x_cubic_um, row.y_cubic_um) = (x, y),
            _ => {}
        }
    }
    Ok(order.iter().map(|k| by[k]).collect())
}

/// The spectral convention of `spec`'s records, in words (for `table2.md` and the docs).
pub fn convention(spec: &Spec) -> String {
    let it = &spec.integration;
    format!(
        "largest non-DC peak of the one-sided amplitude spectrum over the record of {} whole shaft revolutions \
         ({} samples per revolution, {} samples), mean removed, periodic Hann window, amplitudes scaled so that \
         A cos(kωt) shows as A, peak order refined between bins",
        it.record_revs,
        it.record_samples_per_rev,
        it.record_revs as u64 * it.record_samples_per_rev as u64
    )
}

/// The CSV fields of `r` in [`TABLE2_COLUMNS`] order (paper fields empty where it printed none).
fn csv_fields(r: &Row, damping: f64) -> Vec<String> {
    let p = paper_row(r.speed_rad_s);
    let pv = |f: fn(&PaperRow) -> f64| p.map_or(f64::NAN, f);
    let rel = |ours: f64, paper: f64| (ours / paper - 1.0) * 100.0;
    let mut v = vec![num(r.speed_rad_s), num(r.clearance_um), num(r.eccentricity_um), num(r.mass_kg), num(damping)];
    for (ours, paper) in [
        (r.x_hertz_um, pv(|p| p.x_hertz_um)),
        (r.y_hertz_um, pv(|p| p.y_hertz_um)),
        (r.x_cubic_um, pv(|p| p.x_cubic_um)),
        (r.y_cubic_um, pv(|p| p.y_cubic_um)),
    ] {
        v.extend([num(ours), num(paper), num(rel(ours, paper))]);
    }
    for (ours, paper) in [(r.x_rel_err_pct(), pv(|p| p.x_rel_err_pct)), (r.y_rel_err_pct(), pv(|p| p.y_rel_err_pct))] {
        v.extend([num(ours), num(paper), num(ours - paper)]);
    }
    v
}

/// Writes `dir/table2.csv` and `dir/table2.md` from `dir/points.csv`; returns their paths.
pub fn write(dir: &Path, spec: &Spec) -> Result<Vec<PathBuf>> {
    let rows = rows_from_points(&dir.join(POINTS_CSV))?;
    let csv_path = dir.join(TABLE2_CSV);
    write_atomic(&csv_path, |w| {
        let mut c = csv::Writer::from_writer(w);
        c.write_record(TABLE2_COLUMNS)?;
        for r in &rows {
            c.write_record(csv_fields(r, spec.damping_n_s_per_m))?;
        }
        c.flush()?;
        Ok(())
    })?;
    let md_path = dir.join(TABLE2_MD);
    let md = markdown(&rows, spec);
    write_atomic(&md_path, |w| Ok(w.write_all(md.as_bytes())?))?;
    Ok(vec![csv_path, md_path])
}

/// `table2.md`: the parameters and convention, then one table row per parameter point, each
/// value as "model (paper)" with the paper's printed value where it has one.
pub fn markdown(rows: &[Row], spec: &Spec) -> String {
    let f = |v: f64| if v.is_nan() { "—".to_string() } else { format!("{v:.3}") };
    let f2 = |v: f64| if v.is_nan() { "—".to_string() } else { format!("{v:.2}") };
    let mut s = String::new();
    s.push_str(&format!("# Table 2: `{}`\n\n", spec.name));
    s.push_str(&format!(
        "Maximal amplitude of the frequency spectrum, µm: {}. Damping c = {} N·s/m, gravity {} m/s². \
         Each cell: this model, then (the paper's printed value; the difference, model − paper, as % of \
         the paper's value for amplitudes and in percentage points for the errors). The paper prints no \
         mass, offset, clearance, damping nor spectral convention (docs/model.md §4).\n\n",
        convention(spec),
        spec.damping_n_s_per_m,
        spec.gravity_m_s2
    ));
    s.push_str(
        "| ω rad/s | 2δ0 µm | e µm | m kg | x_h | y_h | x_p | y_p | \\|x_h−x_p\\|/x_h % | \\|y_h−y_p\\|/y_h % |\n",
    );
    s.push_str("|---|---|---|---|---|---|---|---|---|---|\n");
    for r in rows {
        let p = paper_row(r.speed_rad_s);
        let amp = |ours: f64, paper: Option<f64>| match paper {
            Some(pv) => format!("{} ({}; {:+.1} %)", f(ours), f(pv), (ours / pv - 1.0) * 100.0),
            None => f(ours),
        };
        let err = |ours: f64, paper: Option<f64>| match paper {
            Some(pv) => format!("{} ({}; {:+.2})", f2(ours), f2(pv), ours - pv),
            None => f2(ours),
        };
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            r.speed_rad_s,
            r.clearance_um,
            r.eccentricity_um,
            r.mass_kg,
            amp(r.x_hertz_um, p.map(|p| p.x_hertz_um)),
            amp(r.y_hertz_um, p.map(|p| p.y_hertz_um)),
            amp(r.x_cubic_um, p.map(|p| p.x_cubic_um)),
            amp(r.y_cubic_um, p.map(|p| p.y_cubic_um)),
            err(r.x_rel_err_pct(), p.map(|p| p.x_rel_err_pct)),
            err(r.y_rel_err_pct(), p.map(|p| p.y_rel_err_pct)),
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The printed errors follow from the printed amplitudes (to the printed 2 decimals): the
    /// table was transcribed consistently, and `rel_err_pct` is the paper's formula.
    #[test]
    fn the_paper_errors_follow_from_its_amplitudes() {
        for r in &PAPER_TABLE2 {
            assert!((rel_err_pct(r.x_hertz_um, r.x_cubic_um) - r.x_rel_err_pct).abs() < 0.02, "{r:?}");
            assert!((rel_err_pct(r.y_hertz_um, r.y_cubic_um) - r.y_rel_err_pct).abs() < 0.02, "{r:?}");
        }
        assert_eq!(paper_row(500.0).map(|r| r.y_cubic_um), Some(12.540));
        assert!(paper_row(400.0).is_none());
    }
}
