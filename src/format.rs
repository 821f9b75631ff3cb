//! The on-disk format, in one place: every file name a command writes and every table's
//! columns in order (units in the names), used by the writers (`results`, `jumps`, `trace`,
//! `report`, `rundir`, `sweep`) and by `plot`'s readers. `sweeps/README.md` documents the same
//! lists; a test holds the two together.

/// `points.csv`: one row per point × law × direction.
pub const POINTS_CSV: &str = "points.csv";
/// `poincare.csv`: the stroboscopic samples of every point.
pub const POINCARE_CSV: &str = "poincare.csv";
/// `spectra.csv`: one-sided amplitude spectra of every point (optional).
pub const SPECTRA_CSV: &str = "spectra.csv";
/// `jumps.csv`: the jumps and hysteresis bands of continuation curves.
pub const JUMPS_CSV: &str = "jumps.csv";
/// Harmonic-balance branches and their folds (`mode = "harmonic-balance"`, or a continuation
/// with `[harmonic_balance]`).
pub const BRANCHES_CSV: &str = "branches.csv";
pub const FOLDS_CSV: &str = "folds.csv";
pub const BRANCHES_PARQUET: &str = "branches.parquet";
pub const FOLDS_PARQUET: &str = "folds.parquet";
/// `basins.csv`: the attractor of every cell of the basin grids (with `[initial]`).
pub const BASINS_CSV: &str = "basins.csv";
/// `table2.md`: the same as a markdown table, with the spectral convention.
pub const TABLE2_MD: &str = "table2.md";
/// `evaluations.csv`: every parameter set a `fit` evaluated, its objective and observables.
pub const FIT_EVALUATIONS_CSV: &str = "evaluations.csv";
/// `fit.json`: the best parameter set of a `fit`, its objective and the near-best set.
pub const FIT_JSON: &str = "fit.json";
/// `manifest.json`: provenance, accounting and every file's SHA-256.
pub const MANIFEST_JSON: &str = "manifest.json";
/// Time history written by the `trace` command.
pub const TRACE_CSV: &str = "trace.csv";
/// Static force–deformation table of the `static` command (paper Fig. 3).
pub const FIG3_CSV: &str = "fig3_force_deformation.csv";
/// `static`'s marker in its output directory: every file it wrote there, with its digest, so
/// that a later `static` replaces only those (and refuses a directory it did not make).
pub const STATIC_JSON: &str = "static.json";
/// Static stiffness–force table of the `static` command (paper Fig. 4).
pub const FIG4_CSV: &str = "fig4_stiffness_force.csv";
/// Sub-directory of an output directory that receives the figures.
pub const FIGURES_DIR: &str = "figures";
/// `report.html`: the page that shows a run (summary, flagged points, every figure).
pub const REPORT_HTML: &str = "report.html";
/// `table2.csv`: paper Table 2 beside this run's values (`output.table2`).
pub const TABLE2_CSV: &str = "table2.csv";

/// `points.parquet`, `poincare.parquet`, `spectra.parquet`, `basins.parquet`: the streamed
/// tables as Parquet (`output.format`), the same columns in the same order as their CSV twins,
/// typed by [`column_type`] ([`crate::columnar`] writes and reads them).
pub const POINTS_PARQUET: &str = "points.parquet";
pub const POINCARE_PARQUET: &str = "poincare.parquet";
pub const SPECTRA_PARQUET: &str = "spectra.parquet";
pub const BASINS_PARQUET: &str = "basins.parquet";

/// The streamed tables: each CSV file and its Parquet twin.
pub const STREAMED_TABLES: [(&str, &str); 4] = [
    (POINTS_CSV, POINTS_PARQUET),
    (POINCARE_CSV, POINCARE_PARQUET),
    (SPECTRA_CSV, SPECTRA_PARQUET),
    (BASINS_CSV, BASINS_PARQUET),
];

/// The directory of a run's staging that holds the Parquet parts, one per table and chunk
/// (`points.000003.parquet`), until the run's end assembles them (never published).
pub const STAGED_PARTS_DIR: &str = "parquet-parts";

/// The Parquet twin of a streamed table's CSV file name (`points.csv` → `points.parquet`).
pub fn parquet_twin(csv: &str) -> Option<&'static str> {
    STREAMED_TABLES.iter().find(|(c, _)| *c == csv).map(|(_, p)| *p)
}

/// The directory of one speed's trace inside `trace --out`: `trace_300rad_s`, `trace_12p5rad_s`
/// (a value as in figure names: `.` → `p`).
pub fn trace_speed_dir(speed_rad_s: f64) -> String {
    let s = if speed_rad_s.fract() == 0.0 && speed_rad_s.abs() < 1e15 {
        format!("{}", speed_rad_s as i64)
    } else {
        let s = format!("{speed_rad_s:.6}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    };
    format!("trace_{}rad_s", s.replace('-', "m").replace('.', "p"))
}

/// Files a run directory (of `run`, `fit` or one speed of `trace`) holds (besides [`FIGURES_DIR`]).
pub const RUN_FILES: &[&str] = &[
    POINTS_CSV,
    POINCARE_CSV,
    SPECTRA_CSV,
    JUMPS_CSV,
    BRANCHES_CSV,
    FOLDS_CSV,
    BASINS_CSV,
    POINTS_PARQUET,
    BRANCHES_PARQUET,
    FOLDS_PARQUET,
    POINCARE_PARQUET,
    SPECTRA_PARQUET,
    BASINS_PARQUET,
    TABLE2_CSV,
    TABLE2_MD,
    FIT_EVALUATIONS_CSV,
    FIT_JSON,
    TRACE_CSV,
    MANIFEST_JSON,
    REPORT_HTML,
];
/// The files of a staging directory besides the run's own: the spec and chunk plan, the
/// journal of finished chunks, the invocations (`src/rundir.rs`).
pub const RUN_JSON: &str = "run.json";
pub const JOURNAL_JSONL: &str = "journal.jsonl";
pub const HISTORY_JSONL: &str = "history.jsonl";
pub const STAGING_FILES: &[&str] = &[RUN_JSON, JOURNAL_JSONL, HISTORY_JSONL];
/// The input files `plot` reads.
pub const PLOT_INPUTS: &[&str] = &[
    POINTS_CSV,
    POINCARE_CSV,
    SPECTRA_CSV,
    JUMPS_CSV,
    BRANCHES_CSV,
    FOLDS_CSV,
    BASINS_CSV,
    POINTS_PARQUET,
    POINCARE_PARQUET,
    SPECTRA_PARQUET,
    BASINS_PARQUET,
    TRACE_CSV,
    FIG3_CSV,
    FIG4_CSV,
    FIT_EVALUATIONS_CSV,
];

/// Column names that more than one file or reader uses.
pub mod col {
    pub const POINT_ID: &str = "point_id";
    pub const BRANCH: &str = "branch";
    pub const ON_GRID: &str = "on_grid";
    pub const ARCLENGTH: &str = "arclength";
    pub const CONVERGED: &str = "converged";
    pub const STABLE: &str = "stable";
    pub const KIND: &str = "kind";
    pub const LAW: &str = "law";
    pub const POINT_ID_BEFORE: &str = "point_id_before";
    pub const POINT_ID_AFTER: &str = "point_id_after";
    pub const BAND_FROM_RAD_S: &str = "band_from_rad_s";
    pub const BAND_TO_RAD_S: &str = "band_to_rad_s";
    pub const DIRECTION: &str = "direction";
    pub const SPEED_RAD_S: &str = "speed_rad_s";
    pub const CLEARANCE_UM: &str = "clearance_um";
    pub const ECCENTRICITY_UM: &str = "eccentricity_um";
    pub const MASS_KG: &str = "mass_kg";
    pub const STATUS: &str = "status";
    pub const MOTION: &str = "motion";
    pub const SETTLED: &str = "settled";
    pub const VERDICT: &str = "verdict";
    pub const VERDICT_REASON: &str = "verdict_reason";
    pub const LYAP1_PER_S: &str = "lyap1_per_s";
    pub const LYAP1_STDERR_PER_S: &str = "lyap1_stderr_per_s";
    pub const X_HALF_P2P_UM: &str = "x_half_p2p_um";
    pub const Y_HALF_P2P_UM: &str = "y_half_p2p_um";
    pub const MAX_CONTACT_PRESSURE_MPA: &str = "max_contact_pressure_mpa";
    pub const VALIDITY_EXCEEDED: &str = "validity_exceeded";
    pub const X_UM: &str = "x_um";
    pub const Y_UM: &str = "y_um";
    pub const COORD: &str = "coord";
    pub const ORDER: &str = "order";
    pub const AMPLITUDE_UM: &str = "amplitude_um";
    pub const T_S: &str = "t_s";
    pub const INITIAL_STATE: &str = "initial_state";
    pub const ATTRACTOR_ID: &str = "attractor_id";
    pub const COEXISTING: &str = "coexisting";
    pub const X0_UM: &str = "x0_um";
    pub const Y0_UM: &str = "y0_um";
}

/// A table's columns: the identifying ones ([`ID_COLUMNS`]), then `rest`.
macro_rules! after_ids {
    ($($rest:expr),* $(,)?) => {
        [
            col::POINT_ID,
            col::LAW,
            col::DIRECTION,
            col::SPEED_RAD_S,
            col::CLEARANCE_UM,
            col::ECCENTRICITY_UM,
            col::MASS_KG,
            $($rest),*
        ]
    };
}

/// The identifying columns `points.csv`, `poincare.csv` and `spectra.csv` start with: which
/// row, law and direction, and the point's four axis values.
pub const ID_COLUMNS: [&str; 7] = after_ids!();

/// The axis columns of [`ID_COLUMNS`]: speed, clearance, eccentricity, mass.
pub const AXIS_COLUMNS: [&str; 4] = [col::SPEED_RAD_S, col::CLEARANCE_UM, col::ECCENTRICITY_UM, col::MASS_KG];

/// Columns of `points.csv`, in order ([`ID_COLUMNS`] first).
pub const POINTS_COLUMNS: &[&str] = &after_ids!(
    "damping_n_s_per_m",
    "steps_per_rev",
    col::STATUS,
    col::MOTION,
    "subharmonic_order",
    col::VERDICT,
    col::VERDICT_REASON,
    col::SETTLED,
    "settle_revs",
    "revs_integrated",
    col::LYAP1_PER_S,
    col::LYAP1_STDERR_PER_S,
    "lyap_window_revs",
    "lyap2_per_s",
    "lyap3_per_s",
    "lyap4_per_s",
    col::X_HALF_P2P_UM,
    col::Y_HALF_P2P_UM,
    "x_max_dev_um",
    "y_max_dev_um",
    "x_mean_um",
    "y_mean_um",
    "x_peak_amp_um",
    "x_peak_order",
    "y_peak_amp_um",
    "y_peak_order",
    "x_amp_1x_um",
    "y_amp_1x_um",
    "x_amp_vc_um",
    "y_amp_vc_um",
    "max_deformation_um",
    col::MAX_CONTACT_PRESSURE_MPA,
    col::VALIDITY_EXCEEDED,
    "backend",
);

/// Columns `points.csv` has after [`POINTS_COLUMNS`] when the spec has `[initial]`: the
/// start's label, the attractor and the number of coexisting attractors ([`crate::ensemble`]).
pub const ENSEMBLE_COLUMNS: &[&str] = &[col::INITIAL_STATE, col::ATTRACTOR_ID, col::COEXISTING];

/// Columns of `basins.csv`: one row per basin-grid cell and parameter set.
pub const BASINS_COLUMNS: &[&str] = &[
    col::POINT_ID,
    col::LAW,
    col::SPEED_RAD_S,
    col::CLEARANCE_UM,
    col::ECCENTRICITY_UM,
    col::MASS_KG,
    "ix",
    "iy",
    col::X0_UM,
    col::Y0_UM,
    col::STATUS,
    col::MOTION,
    col::ATTRACTOR_ID,
    col::COEXISTING,
    "amplitude_um",
];

/// Columns of `poincare.csv` ([`ID_COLUMNS`], then the revolution and the state).
pub const POINCARE_COLUMNS: &[&str] = &after_ids!("rev", col::X_UM, col::Y_UM, "vx_mm_s", "vy_mm_s",);

/// Columns of `spectra.csv` ([`ID_COLUMNS`], then the coordinate and its spectrum), so that
/// a table of spectra is read by its axes without a join on `points`.
pub const SPECTRA_COLUMNS: &[&str] = &after_ids!(col::COORD, col::ORDER, col::AMPLITUDE_UM,);

/// Columns of `jumps.csv`.
pub const JUMPS_COLUMNS: &[&str] = &[
    col::LAW,
    col::CLEARANCE_UM,
    col::ECCENTRICITY_UM,
    col::MASS_KG,
    col::DIRECTION,
    col::POINT_ID_BEFORE,
    col::POINT_ID_AFTER,
    "speed_before_rad_s",
    "speed_after_rad_s",
    "amp_before_um",
    "amp_after_um",
    col::BAND_FROM_RAD_S,
    col::BAND_TO_RAD_S,
    "edge_before_rad_s",
    "edge_after_rad_s",
    "refine_points",
];

/// Columns of `branches.csv`: one row per harmonic-balance solution, in arclength order per
/// branch; `on_grid` rows are solved at exactly a speed of the spec's axis. A row with
/// `converged = false` is where the branch ended short of the axis (`end_reason`).
pub const BRANCHES_COLUMNS: &[&str] = &[
    col::LAW,
    col::BRANCH,
    col::SPEED_RAD_S,
    col::CLEARANCE_UM,
    col::ECCENTRICITY_UM,
    col::MASS_KG,
    col::ON_GRID,
    col::ARCLENGTH,
    col::CONVERGED,
    col::STABLE,
    col::LYAP1_PER_S,
    col::LYAP1_STDERR_PER_S,
    col::X_HALF_P2P_UM,
    col::Y_HALF_P2P_UM,
    "x_amp_1x_um",
    "x_amp_vc_um",
    "max_deformation_um",
    "harmonics",
    "rel_residual",
    "newton_iterations",
    "truncation_rel",
    "end_reason",
];

/// Columns of `folds.csv`: the turning points of each branch in speed.
pub const FOLDS_COLUMNS: &[&str] = &[
    col::LAW,
    col::BRANCH,
    col::SPEED_RAD_S,
    col::CLEARANCE_UM,
    col::ECCENTRICITY_UM,
    col::MASS_KG,
    col::KIND,
    col::X_HALF_P2P_UM,
    col::Y_HALF_P2P_UM,
];

/// Columns of `table2.csv`: the parameter point, then for each of the four amplitudes (x and y
/// of Hertz and cubic, µm) this run's value, the paper's and `(run/paper − 1)·100`, then for
/// the two Hertz-vs-cubic relative errors (%) this run's, the paper's and the difference in
/// percentage points. Paper fields are empty at speeds it did not print.
pub const TABLE2_COLUMNS: &[&str] = &[
    col::SPEED_RAD_S,
    col::CLEARANCE_UM,
    col::ECCENTRICITY_UM,
    col::MASS_KG,
    "damping_n_s_per_m",
    "x_hertz_um",
    "paper_x_hertz_um",
    "x_hertz_diff_pct",
    "y_hertz_um",
    "paper_y_hertz_um",
    "y_hertz_diff_pct",
    "x_cubic_um",
    "paper_x_cubic_um",
    "x_cubic_diff_pct",
    "y_cubic_um",
    "paper_y_cubic_um",
    "y_cubic_diff_pct",
    "x_rel_err_pct",
    "paper_x_rel_err_pct",
    "x_rel_err_diff_pp",
    "y_rel_err_pct",
    "paper_y_rel_err_pct",
    "y_rel_err_diff_pp",
];

/// Columns `evaluations.csv` starts with: the evaluation, its stage (`global`, `local`,
/// `slice`), batch and slice pair (`a:b`, empty outside slices), the four parameters and the
/// objective (empty when infinite); one column per target follows (see [`crate::fit`]).
pub const FIT_EVALUATIONS_COLUMNS: &[&str] = &[
    "eval_id",
    "stage",
    "batch",
    "slice",
    "damping_n_s_per_m",
    col::MASS_KG,
    col::ECCENTRICITY_UM,
    col::CLEARANCE_UM,
    "objective",
];

/// Columns of `trace.csv`.
pub const TRACE_COLUMNS: &[&str] = &[col::LAW, col::SPEED_RAD_S, col::T_S, col::X_UM, col::Y_UM, "vx_mm_s", "vy_mm_s"];

/// Columns of `fig3_force_deformation.csv`.
pub const FIG3_COLUMNS: [&str; 3] = ["deformation_um", "hertz_force_n", "cubic_force_n"];
/// Columns of `fig4_stiffness_force.csv`.
pub const FIG4_COLUMNS: [&str; 4] =
    ["force_n", "hertz_stiffness_n_per_mm", "cubic_stiffness_n_per_mm", "eq3_stiffness_n_per_mm"];

/// Columns of the `static --csv` table: the case, whether it has an equilibrium, the shaft
/// centre there, the stiffness matrix, the natural frequencies and the most loaded ball.
pub const STATIC_CASES_COLUMNS: &[&str] = &[
    col::LAW,
    col::MASS_KG,
    col::CLEARANCE_UM,
    "gravity_m_s2",
    "converged",
    "x_um",
    "y_um",
    "kxx_n_per_m",
    "kyy_n_per_m",
    "kxy_n_per_m",
    "omega1_rad_s",
    "omega2_rad_s",
    "max_deformation_um",
    "max_ball_load_n",
    col::MAX_CONTACT_PRESSURE_MPA,
];

/// How a column of a streamed table is typed in Parquet (its CSV text is the same value).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColumnKind {
    /// A count or an id: Int64 (signed, so that pandas arithmetic on it never wraps).
    Int,
    /// A measured or swept value: Float64 (the CSV text is its shortest round-trip form).
    Float,
    /// `true` / `false`: Boolean.
    Bool,
    /// One of a small set of words (`law`, `direction`, `motion`, …): dictionary-encoded Utf8
    /// (a pandas `category`).
    Category,
    /// Free text (`initial_state`): Utf8.
    Text,
}

/// A column's Parquet type and its unit (the field metadata `unit`; `None`: dimensionless or a
/// count). An empty CSV field is a null of any kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ColumnType {
    pub kind: ColumnKind,
    pub unit: Option<&'static str>,
}

/// Every column of the streamed tables ([`STREAMED_TABLES`]) with its type and unit, once.
const COLUMN_TYPES: &[(&str, ColumnKind, Option<&str>)] = {
    use ColumnKind::*;
    &[
        (col::POINT_ID, Int, None),
        (col::LAW, Category, None),
        (col::DIRECTION, Category, None),
        (col::SPEED_RAD_S, Float, Some("rad/s")),
        (col::CLEARANCE_UM, Float, Some("um")),
        (col::ECCENTRICITY_UM, Float, Some("um")),
        (col::MASS_KG, Float, Some("kg")),
        ("damping_n_s_per_m", Float, Some("N*s/m")),
        ("steps_per_rev", Int, None),
        (col::STATUS, Category, None),
        (col::MOTION, Category, None),
        ("subharmonic_order", Int, None),
        (col::VERDICT, Category, None),
        (col::VERDICT_REASON, Category, None),
        (col::SETTLED, Bool, None),
        ("settle_revs", Int, Some("rev")),
        ("revs_integrated", Int, Some("rev")),
        (col::LYAP1_PER_S, Float, Some("1/s")),
        (col::LYAP1_STDERR_PER_S, Float, Some("1/s")),
        ("lyap_window_revs", Int, Some("rev")),
        ("lyap2_per_s", Float, Some("1/s")),
        ("lyap3_per_s", Float, Some("1/s")),
        ("lyap4_per_s", Float, Some("1/s")),
        (col::X_HALF_P2P_UM, Float, Some("um")),
        (col::Y_HALF_P2P_UM, Float, Some("um")),
        ("x_max_dev_um", Float, Some("um")),
        ("y_max_dev_um", Float, Some("um")),
        ("x_mean_um", Float, Some("um")),
        ("y_mean_um", Float, Some("um")),
        ("x_peak_amp_um", Float, Some("um")),
        ("x_peak_order", Float, None),
        ("y_peak_amp_um", Float, Some("um")),
        ("y_peak_order", Float, None),
        ("x_amp_1x_um", Float, Some("um")),
        ("y_amp_1x_um", Float, Some("um")),
        ("x_amp_vc_um", Float, Some("um")),
        ("y_amp_vc_um", Float, Some("um")),
        ("max_deformation_um", Float, Some("um")),
        (col::MAX_CONTACT_PRESSURE_MPA, Float, Some("MPa")),
        (col::VALIDITY_EXCEEDED, Bool, None),
        ("backend", Category, None),
        (col::INITIAL_STATE, Text, None),
        (col::ATTRACTOR_ID, Int, None),
        (col::COEXISTING, Int, None),
        ("rev", Int, Some("rev")),
        (col::X_UM, Float, Some("um")),
        (col::Y_UM, Float, Some("um")),
        ("vx_mm_s", Float, Some("mm/s")),
        ("vy_mm_s", Float, Some("mm/s")),
        (col::COORD, Category, None),
        (col::ORDER, Float, None),
        (col::AMPLITUDE_UM, Float, Some("um")),
        ("ix", Int, None),
        ("iy", Int, None),
        (col::X0_UM, Float, Some("um")),
        (col::Y0_UM, Float, Some("um")),
        (col::BRANCH, Int, None),
        (col::ON_GRID, Bool, None),
        (col::ARCLENGTH, Float, None),
        (col::CONVERGED, Bool, None),
        (col::STABLE, Bool, None),
        ("harmonics", Category, None),
        ("rel_residual", Float, None),
        ("newton_iterations", Int, None),
        ("truncation_rel", Float, None),
        ("end_reason", Text, None),
        (col::KIND, Category, None),
    ]
};

/// The Parquet type and unit of column `name` of a streamed table (`None`: not one of theirs).
pub fn column_type(name: &str) -> Option<ColumnType> {
    COLUMN_TYPES.iter().find(|(n, _, _)| *n == name).map(|&(_, kind, unit)| ColumnType { kind, unit })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_column_of_a_streamed_table_has_one_type() {
        for columns in [
            POINTS_COLUMNS,
            ENSEMBLE_COLUMNS,
            POINCARE_COLUMNS,
            SPECTRA_COLUMNS,
            BASINS_COLUMNS,
            BRANCHES_COLUMNS,
            FOLDS_COLUMNS,
        ] {
            for c in columns {
                assert!(column_type(c).is_some(), "no Parquet type for column {c}");
            }
        }
        for (i, (a, _, _)) in COLUMN_TYPES.iter().enumerate() {
            assert!(COLUMN_TYPES[i + 1..].iter().all(|(b, _, _)| a != b), "{a} is typed twice");
        }
        // A unit in the name is a unit in the metadata.
        for (name, _, unit) in COLUMN_TYPES {
            if name.ends_with("_um") {
                assert_eq!(*unit, Some("um"), "{name}");
            }
        }
    }

    #[test]
    fn the_tables_of_a_point_start_with_the_identifying_columns() {
        assert_eq!(POINTS_COLUMNS[..7], ID_COLUMNS);
        assert_eq!(POINCARE_COLUMNS[..7], ID_COLUMNS);
        assert_eq!(SPECTRA_COLUMNS[..7], ID_COLUMNS);
        assert_eq!(ID_COLUMNS[3..], AXIS_COLUMNS);
    }

    /// `sweeps/README.md` lists every column the code writes, in order, and no other: in the
    /// bullet of each table, with the parenthesised notes and backticks taken out, the columns
    /// joined by `, ` appear as one list, with nothing more on either end.
    #[test]
    fn the_spec_readme_lists_exactly_the_columns_written() {
        let readme = include_str!("../sweeps/README.md");
        for (file, columns) in [
            (POINTS_CSV, POINTS_COLUMNS),
            (POINCARE_CSV, POINCARE_COLUMNS),
            (SPECTRA_CSV, SPECTRA_COLUMNS),
            (JUMPS_CSV, JUMPS_COLUMNS),
            (BRANCHES_CSV, BRANCHES_COLUMNS),
            (FOLDS_CSV, FOLDS_COLUMNS),
            (BASINS_CSV, BASINS_COLUMNS),
            (TABLE2_CSV, TABLE2_COLUMNS),
        ] {
            let start = readme.find(&format!("\n- `{file}`")).unwrap_or_else(|| panic!("no bullet for {file}"));
            let rest = &readme[start + 3..];
            let bullet = &rest[..rest.find("\n- ").unwrap_or(rest.len())];
            let mut text = String::new();
            let mut depth = 0;
            for c in bullet.chars() {
                match c {
                    '(' => depth += 1,
                    ')' => depth -= 1,
                    '`' => {}
                    c if depth == 0 => text.push(c),
                    _ => {}
                }
            }
            let text = text.split_whitespace().collect::<Vec<_>>().join(" ").replace(" ,", ",");
            let list = columns.join(", ");
            assert!(text.contains(&list), "sweeps/README.md does not list the columns of {file} as {list:?}: {text:?}");
            assert!(
                !text.contains(&format!("{list},")) && !text.contains(&format!(", {list}")),
                "sweeps/README.md lists more columns for {file} than {list:?}"
            );
            if file == POINTS_CSV {
                // With `[initial]`, the ensemble's columns follow, as one list too.
                let more = ENSEMBLE_COLUMNS.join(", ");
                assert!(text.contains(&more), "sweeps/README.md does not list {more:?} for {file}: {text:?}");
                assert!(!text.contains(&format!("{more},")) && !text.contains(&format!(", {more}")));
            }
        }
    }
}
