//! Typed rows of the input CSV files, the swept-axis metadata and small grouping helpers.

use std::path::Path;

use super::csvio::{Col, Table};
use super::error::PlotError;
use crate::format::{col, AXIS_COLUMNS, FIG3_COLUMNS, FIG4_COLUMNS};
use crate::model::ContactLaw;
use crate::spec::Direction;

/// One of the four swept parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) struct Axis(pub usize);

/// Speed, clearance, eccentricity, mass (index order = display order).
pub(crate) const SPEED: Axis = Axis(0);

pub(crate) struct AxisInfo {
    /// Key used in file names.
    pub key: &'static str,
    /// CSV column.
    pub column: &'static str,
    /// Axis label with unit.
    pub label: &'static str,
    /// Short symbol for titles.
    pub sym: &'static str,
    /// Unit for titles.
    pub unit: &'static str,
}

pub(crate) const AXES: [AxisInfo; 4] = [
    AxisInfo { key: "speed", column: AXIS_COLUMNS[0], label: "shaft speed ω [rad/s]", sym: "ω", unit: "rad/s" },
    AxisInfo {
        key: "clearance", column: AXIS_COLUMNS[1], label: "radial clearance 2δ₀ [µm]", sym: "2δ₀", unit: "µm"
    },
    AxisInfo { key: "eccentricity", column: AXIS_COLUMNS[2], label: "mass offset e [µm]", sym: "e", unit: "µm" },
    AxisInfo { key: "mass", column: AXIS_COLUMNS[3], label: "rotor mass m [kg]", sym: "m", unit: "kg" },
];

impl Axis {
    /// The axis named by its column (`clearance_um`).
    pub fn from_name(name: &str) -> Option<Axis> {
        AXES.iter().position(|a| a.column == name).map(Axis)
    }
    pub fn info(self) -> &'static AxisInfo {
        &AXES[self.0]
    }
    pub fn all() -> [Axis; 4] {
        [Axis(0), Axis(1), Axis(2), Axis(3)]
    }
}

/// One row of `points.csv`.
#[derive(Debug, Clone)]
pub(crate) struct PointRow {
    pub point_id: String,
    pub law: String,
    pub direction: String,
    /// speed, clearance, eccentricity, mass.
    pub p: [f64; 4],
    pub ok: bool,
    pub motion: String,
    pub x_amp: Option<f64>,
    pub y_amp: Option<f64>,
    pub validity_exceeded: bool,
    /// Largest Lyapunov exponent λ1 [1/s]; `None` when the column is absent (older files),
    /// empty (exponents off) or the run failed.
    pub lyap1: Option<f64>,
    /// Standard error of λ1 [1/s], when given.
    pub lyap1_stderr: Option<f64>,
    /// The `initial_state` label of an ensemble run (`None` without the column).
    pub initial_state: Option<String>,
    /// The `settled` column (steady state detected); `None` without it or when empty.
    pub settled: Option<bool>,
    /// The `verdict` column and its reason (`None` without them, as in older files, or when
    /// empty; the report then flags by `status` and `settled`).
    pub verdict: Option<(crate::verdict::Verdict, String)>,
}

impl PointRow {
    pub fn amp(&self, coord: Coord) -> Option<f64> {
        coord.pick(self.x_amp, self.y_amp)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Coord {
    X,
    Y,
}

impl Coord {
    pub fn both() -> [Coord; 2] {
        [Coord::X, Coord::Y]
    }
    /// `x` or `y`, whichever this coordinate is.
    pub fn pick<T>(self, x: T, y: T) -> T {
        match self {
            Coord::X => x,
            Coord::Y => y,
        }
    }
    pub fn key(self) -> &'static str {
        match self {
            Coord::X => "x",
            Coord::Y => "y",
        }
    }
    pub fn words(self) -> &'static str {
        match self {
            Coord::X => "horizontal x",
            Coord::Y => "vertical y",
        }
    }
}

/// The directions of the tables, as the engine names them (`none`, `up`, `down`).
pub(crate) const DIRECTIONS: [&str; 3] = {
    let [a, b, c] = Direction::ALL;
    [a.name(), b.name(), c.name()]
};

pub(crate) fn direction_words(d: &str) -> &'static str {
    match d {
        "up" => "run-up",
        "down" => "run-down",
        _ => "independent",
    }
}

pub(crate) fn law_name(law: &str) -> String {
    match law {
        "hertz" => "Hertz".to_string(),
        other => other.to_string(),
    }
}

/// Laws in display order: hertz, cubic, power, then any other alphabetically.
pub(crate) fn law_rank(law: &str) -> (usize, String) {
    let r = ContactLaw::NAMES.iter().position(|n| *n == law).unwrap_or(ContactLaw::NAMES.len());
    (r, law.to_string())
}

pub(crate) fn sorted_laws<'a>(it: impl Iterator<Item = &'a str>) -> Vec<String> {
    let mut v: Vec<String> = it.map(|s| s.to_string()).collect();
    v.sort_by_key(|l| law_rank(l));
    v.dedup();
    v
}

fn is_motion(s: &str) -> bool {
    s.parse::<crate::observe::Motion>().is_ok()
}

/// The columns of the four axes (speed, clearance, eccentricity, mass) in `t`.
pub(crate) fn axis_cols(t: &Table) -> Result<[Col; 4], PlotError> {
    Ok([t.col(AXES[0].column)?, t.col(AXES[1].column)?, t.col(AXES[2].column)?, t.col(AXES[3].column)?])
}

/// The four axis values of record `rec` (line `line`) of `t`.
pub(crate) fn read_axes(t: &Table, line: u64, rec: &csv::StringRecord, c: &[Col; 4]) -> Result<[f64; 4], PlotError> {
    Ok([t.f64(line, rec, c[0])?, t.f64(line, rec, c[1])?, t.f64(line, rec, c[2])?, t.f64(line, rec, c[3])?])
}

pub(crate) fn load_points(path: &Path) -> Result<Vec<PointRow>, PlotError> {
    let t = Table::read(path)?;
    let c_id = t.col(col::POINT_ID)?;
    let c_law = t.col(col::LAW)?;
    let c_dir = t.col(col::DIRECTION)?;
    let c_p = axis_cols(&t)?;
    let c_status = t.col(col::STATUS)?;
    let c_motion = t.col(col::MOTION)?;
    let c_x = t.col(col::X_HALF_P2P_UM)?;
    let c_y = t.col(col::Y_HALF_P2P_UM)?;
    let c_val = t.col(col::VALIDITY_EXCEEDED)?;
    // Columns added with the Lyapunov exponents: optional, so that older files still plot.
    let c_l1 = t.opt_col(col::LYAP1_PER_S);
    let c_l1_err = t.opt_col(col::LYAP1_STDERR_PER_S);
    let c_initial = t.opt_col(col::INITIAL_STATE);
    let c_settled = t.opt_col(col::SETTLED);
    let c_verdict = t.opt_col(col::VERDICT).zip(t.opt_col(col::VERDICT_REASON));
    let mut out = Vec::with_capacity(t.rows.len());
    for (line, rec) in &t.rows {
        let line = *line;
        let status = t.word(line, rec, c_status, &["ok", "nan", "diverged"], "ok, nan or diverged")?;
        let ok = status == "ok";
        let p = read_axes(&t, line, rec, &c_p)?;
        let motion = t.str(rec, c_motion).to_string();
        if ok && !is_motion(&motion) {
            return Err(PlotError::BadValue {
                file: t.file.clone(),
                line,
                column: col::MOTION.into(),
                value: motion,
                expected: "a motion type (P1..P8, torus, torus/P2..torus/P8, chaotic, unsettled, undetermined)",
            });
        }
        let (x_amp, y_amp) = if ok { (t.opt_f64(line, rec, c_x)?, t.opt_f64(line, rec, c_y)?) } else { (None, None) };
        let opt = |c: Option<Col>| match c {
            Some(c) if ok => t.opt_f64(line, rec, c),
            _ => Ok(None),
        };
        let (lyap1, lyap1_stderr) = (opt(c_l1)?, opt(c_l1_err)?);
        let verdict = match c_verdict {
            Some((cv, _)) if t.str(rec, cv).is_empty() => None,
            Some((cv, cr)) => {
                let v = t.str(rec, cv);
                let v = v.parse().map_err(|()| PlotError::BadValue {
                    file: t.file.clone(),
                    line,
                    column: col::VERDICT.into(),
                    value: crate::error::elide(v, crate::error::MAX_VALUE_CHARS),
                    expected: "regular, chaotic, uncertified or failed",
                })?;
                Some((v, t.str(rec, cr).to_string()))
            }
            None => None,
        };
        out.push(PointRow {
            point_id: t.nonempty(line, rec, c_id)?,
            law: t.file_word(line, rec, c_law)?,
            direction: t.word(line, rec, c_dir, &DIRECTIONS, "none, up or down")?,
            p,
            ok,
            motion,
            x_amp,
            y_amp,
            validity_exceeded: ok && t.bool(line, rec, c_val)?,
            lyap1,
            lyap1_stderr,
            initial_state: c_initial.map(|c| t.str(rec, c).to_string()),
            settled: match c_settled.map(|c| t.str(rec, c)) {
                Some("true") => Some(true),
                Some("false") => Some(false),
                _ => None,
            },
            verdict,
        });
    }
    Ok(out)
}

/// What the frequency–amplitude figures draw of one row of `jumps.csv`: the curve it belongs
/// to (law, direction; the points' rows identify the rest), the rows before and after the
/// jump, and the hysteresis band.
#[derive(Debug, Clone)]
pub(crate) struct JumpRow {
    pub law: String,
    pub direction: String,
    pub point_id_before: String,
    pub point_id_after: String,
    /// `(from, to)` in rad/s, when both directions were run.
    pub band_rad_s: Option<(f64, f64)>,
    /// The refined jump speed (between `edge_before_rad_s` and `edge_after_rad_s`), rad/s,
    /// when the run refined its jumps (`refine_points > 0`).
    pub refined_rad_s: Option<f64>,
}

/// Reads `jumps.csv` (columns of [`crate::format::JUMPS_COLUMNS`]).
pub(crate) fn load_jumps(path: &Path) -> Result<Vec<JumpRow>, PlotError> {
    let t = Table::read(path)?;
    let [c_law, c_dir, c_before, c_after, c_from, c_to] =
        [col::LAW, col::DIRECTION, col::POINT_ID_BEFORE, col::POINT_ID_AFTER, col::BAND_FROM_RAD_S, col::BAND_TO_RAD_S]
            .map(|n| t.col(n));
    let (c_law, c_dir, c_before, c_after, c_from, c_to) = (c_law?, c_dir?, c_before?, c_after?, c_from?, c_to?);
    // Absent from runs that predate refinement.
    let [c_e0, c_e1, c_np] = ["edge_before_rad_s", "edge_after_rad_s", "refine_points"].map(|n| t.opt_col(n));
    let mut out = Vec::with_capacity(t.rows.len());
    for (line, rec) in &t.rows {
        let line = *line;
        let band = match (t.opt_f64(line, rec, c_from)?, t.opt_f64(line, rec, c_to)?) {
            (Some(a), Some(b)) => Some((a, b)),
            _ => None,
        };
        out.push(JumpRow {
            law: t.file_word(line, rec, c_law)?,
            direction: t.word(line, rec, c_dir, &DIRECTIONS, "none, up or down")?,
            point_id_before: t.nonempty(line, rec, c_before)?,
            point_id_after: t.nonempty(line, rec, c_after)?,
            band_rad_s: band,
            refined_rad_s: match (c_np, c_e0, c_e1) {
                (Some(np), Some(e0), Some(e1)) => {
                    match (t.opt_f64(line, rec, np)?, t.opt_f64(line, rec, e0)?, t.opt_f64(line, rec, e1)?) {
                        (Some(n), Some(a), Some(b)) if n > 0.0 => Some(0.5 * (a + b)),
                        _ => None,
                    }
                }
                _ => None,
            },
        });
    }
    Ok(out)
}

/// One row of `poincare.csv`.
#[derive(Debug, Clone)]
pub(crate) struct PoincareRow {
    /// The row of `points.csv` the sample belongs to (with `law` and `direction`); `None`
    /// when the column is absent or empty.
    pub point_id: Option<String>,
    pub law: String,
    pub direction: String,
    pub p: [f64; 4],
    pub x: f64,
    pub y: f64,
}

pub(crate) fn load_poincare(path: &Path) -> Result<Vec<PoincareRow>, PlotError> {
    let t = Table::read(path)?;
    let c_id = t.opt_col(col::POINT_ID);
    let c_law = t.col(col::LAW)?;
    let c_dir = t.col(col::DIRECTION)?;
    let c_p = axis_cols(&t)?;
    let c_x = t.col(col::X_UM)?;
    let c_y = t.col(col::Y_UM)?;
    let mut out = Vec::with_capacity(t.rows.len());
    for (line, rec) in &t.rows {
        let line = *line;
        let p = read_axes(&t, line, rec, &c_p)?;
        let (x, y) = (t.opt_f64(line, rec, c_x)?, t.opt_f64(line, rec, c_y)?);
        let (Some(x), Some(y)) = (x, y) else {
            continue; // a non-finite sample of a failed run: nothing to draw
        };
        out.push(PoincareRow {
            point_id: c_id.map(|c| t.str(rec, c)).filter(|s| !s.is_empty()).map(str::to_string),
            law: t.file_word(line, rec, c_law)?,
            direction: t.word(line, rec, c_dir, &DIRECTIONS, "none, up or down")?,
            p,
            x,
            y,
        });
    }
    Ok(out)
}

/// One row of `spectra.csv`.
#[derive(Debug, Clone)]
pub(crate) struct SpectrumRow {
    pub point_id: String,
    pub law: String,
    pub direction: String,
    pub coord: Coord,
    pub order: f64,
    pub amplitude: f64,
}

pub(crate) fn load_spectra(path: &Path) -> Result<Vec<SpectrumRow>, PlotError> {
    let t = Table::read(path)?;
    let c_id = t.col(col::POINT_ID)?;
    let c_law = t.col(col::LAW)?;
    let c_dir = t.col(col::DIRECTION)?;
    let c_coord = t.col(col::COORD)?;
    let c_order = t.col(col::ORDER)?;
    let c_amp = t.col(col::AMPLITUDE_UM)?;
    let mut out = Vec::with_capacity(t.rows.len());
    for (line, rec) in &t.rows {
        let line = *line;
        let coord = match t.word(line, rec, c_coord, &["x", "y"], "x or y")?.as_str() {
            "x" => Coord::X,
            _ => Coord::Y,
        };
        let Some(amplitude) = t.opt_f64(line, rec, c_amp)? else {
            continue;
        };
        out.push(SpectrumRow {
            point_id: t.nonempty(line, rec, c_id)?,
            law: t.file_word(line, rec, c_law)?,
            direction: t.word(line, rec, c_dir, &DIRECTIONS, "none, up or down")?,
            coord,
            order: t.f64(line, rec, c_order)?,
            amplitude,
        });
    }
    Ok(out)
}

/// One row of `trace.csv`.
#[derive(Debug, Clone)]
pub(crate) struct TraceRow {
    pub law: String,
    pub speed: f64,
    pub t: f64,
    pub x: f64,
    pub y: f64,
}

pub(crate) fn load_trace(path: &Path) -> Result<Vec<TraceRow>, PlotError> {
    let t = Table::read(path)?;
    let c_law = t.col(col::LAW)?;
    let c_speed = t.col(col::SPEED_RAD_S)?;
    let c_t = t.col(col::T_S)?;
    let c_x = t.col(col::X_UM)?;
    let c_y = t.col(col::Y_UM)?;
    let mut out = Vec::with_capacity(t.rows.len());
    for (line, rec) in &t.rows {
        let line = *line;
        out.push(TraceRow {
            law: t.file_word(line, rec, c_law)?,
            speed: t.f64(line, rec, c_speed)?,
            t: t.f64(line, rec, c_t)?,
            x: t.f64(line, rec, c_x)?,
            y: t.f64(line, rec, c_y)?,
        });
    }
    Ok(out)
}

/// A table of named numeric columns (the static-command files).
pub(crate) struct NumTable {
    pub cols: Vec<Vec<Option<f64>>>,
}

fn load_numeric(path: &Path, names: &[&str]) -> Result<NumTable, PlotError> {
    let t = Table::read(path)?;
    let cols_idx = names.iter().map(|n| t.col(n)).collect::<Result<Vec<_>, _>>()?;
    let mut cols = vec![Vec::with_capacity(t.rows.len()); names.len()];
    for (line, rec) in &t.rows {
        for (k, c) in cols_idx.iter().enumerate() {
            cols[k].push(t.opt_f64(*line, rec, *c)?);
        }
    }
    Ok(NumTable { cols })
}

pub(crate) const FIG3_COLS: [&str; 3] = FIG3_COLUMNS;
pub(crate) const FIG4_COLS: [&str; 4] = FIG4_COLUMNS;

pub(crate) fn load_fig3(path: &Path) -> Result<NumTable, PlotError> {
    load_numeric(path, &FIG3_COLS)
}

pub(crate) fn load_fig4(path: &Path) -> Result<NumTable, PlotError> {
    load_numeric(path, &FIG4_COLS)
}

/// Relative equality used to group parameter values read back from text.
pub(crate) fn same(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1e-300)
}

/// Sorted distinct values.
pub(crate) fn distinct(vals: impl Iterator<Item = f64>) -> Vec<f64> {
    let mut v: Vec<f64> = vals.collect();
    v.sort_by(|a, b| a.total_cmp(b));
    v.dedup_by(|a, b| same(*a, *b));
    v
}

/// Index of `v` in the sorted distinct list `vals`.
pub(crate) fn index_of(vals: &[f64], v: f64) -> Option<usize> {
    let i = vals.partition_point(|&x| x < v && !same(x, v));
    (i < vals.len() && same(vals[i], v)).then_some(i)
}

/// The distinct values of each axis over `p`.
pub(crate) fn axis_values(params: &[[f64; 4]]) -> [Vec<f64>; 4] {
    let mut out: [Vec<f64>; 4] = Default::default();
    for (k, o) in out.iter_mut().enumerate() {
        *o = distinct(params.iter().map(|p| p[k]));
    }
    out
}

/// Swept axes: those with more than one distinct value.
pub(crate) fn swept(values: &[Vec<f64>; 4]) -> Vec<Axis> {
    Axis::all().into_iter().filter(|a| values[a.0].len() > 1).collect()
}

/// Human text for an axis held at a value, e.g. "2δ0 = 20 µm".
pub(crate) fn fixed_text(a: Axis, v: f64) -> String {
    format!("{} = {} {}", a.info().sym, super::style::fmt_num(v), a.info().unit)
}

/// One row of `branches.csv` (a harmonic-balance solution, or where its branch ended).
#[derive(Debug, Clone)]
pub(crate) struct BranchRow {
    pub law: String,
    pub branch: String,
    /// speed, clearance, eccentricity, mass.
    pub p: [f64; 4],
    /// Arclength along the branch (rows of one branch are drawn in its order).
    pub arclength: f64,
    pub converged: bool,
    pub stable: bool,
    pub x_amp: f64,
    pub y_amp: f64,
}

impl BranchRow {
    pub fn amp(&self, coord: Coord) -> f64 {
        coord.pick(self.x_amp, self.y_amp)
    }
}

/// The harmonic-balance tables of a run directory (empty when it has none).
#[derive(Debug, Clone, Default)]
pub(crate) struct Balance {
    pub branches: Vec<BranchRow>,
    pub folds: Vec<FoldRow>,
}

impl Balance {
    /// `branches.csv` and `folds.csv` in `dir`, when it holds them.
    pub fn load(dir: &Path) -> Result<Self, PlotError> {
        let (b, f) = (dir.join(crate::format::BRANCHES_CSV), dir.join(crate::format::FOLDS_CSV));
        Ok(Balance {
            branches: if b.is_file() { load_branches(&b)? } else { Vec::new() },
            folds: if f.is_file() { load_folds(&f)? } else { Vec::new() },
        })
    }
}

/// One row of `folds.csv`.
#[derive(Debug, Clone)]
pub(crate) struct FoldRow {
    pub law: String,
    pub p: [f64; 4],
    pub x_amp: f64,
    pub y_amp: f64,
}

impl FoldRow {
    pub fn amp(&self, coord: Coord) -> f64 {
        coord.pick(self.x_amp, self.y_amp)
    }
}

/// Reads `branches.csv` (columns of [`crate::format::BRANCHES_COLUMNS`]); the rows where a
/// branch ended (`converged = false`) are kept, without amplitudes.
pub(crate) fn load_branches(path: &Path) -> Result<Vec<BranchRow>, PlotError> {
    let t = Table::read(path)?;
    let c_p = axis_cols(&t)?;
    let [c_law, c_branch, c_s, c_conv, c_stable, c_x, c_y] =
        [col::LAW, col::BRANCH, col::ARCLENGTH, col::CONVERGED, col::STABLE, col::X_HALF_P2P_UM, col::Y_HALF_P2P_UM]
            .map(|n| t.col(n));
    let (c_law, c_branch, c_s, c_conv, c_stable, c_x, c_y) = (c_law?, c_branch?, c_s?, c_conv?, c_stable?, c_x?, c_y?);
    let mut out = Vec::with_capacity(t.rows.len());
    for (line, rec) in &t.rows {
        let line = *line;
        let converged = t.bool(line, rec, c_conv)?;
        let value = |c| if converged { t.f64(line, rec, c) } else { Ok(f64::NAN) };
        out.push(BranchRow {
            law: t.file_word(line, rec, c_law)?,
            branch: t.nonempty(line, rec, c_branch)?,
            p: read_axes(&t, line, rec, &c_p)?,
            arclength: value(c_s)?,
            converged,
            stable: converged && t.bool(line, rec, c_stable)?,
            x_amp: value(c_x)?,
            y_amp: value(c_y)?,
        });
    }
    Ok(out)
}

/// Reads `folds.csv` (columns of [`crate::format::FOLDS_COLUMNS`]).
pub(crate) fn load_folds(path: &Path) -> Result<Vec<FoldRow>, PlotError> {
    let t = Table::read(path)?;
    let c_p = axis_cols(&t)?;
    let (c_law, c_x, c_y) = (t.col(col::LAW)?, t.col(col::X_HALF_P2P_UM)?, t.col(col::Y_HALF_P2P_UM)?);
    let mut out = Vec::with_capacity(t.rows.len());
    for (line, rec) in &t.rows {
        let line = *line;
        out.push(FoldRow {
            law: t.file_word(line, rec, c_law)?,
            p: read_axes(&t, line, rec, &c_p)?,
            x_amp: t.f64(line, rec, c_x)?,
            y_amp: t.f64(line, rec, c_y)?,
        });
    }
    Ok(out)
}
