//! The size of the tables a run will write, per file, estimated from the spec's row counts and
//! bytes per CSV row measured on real runs; `check` prints it and warns above
//! [`OUTPUT_WARN_BYTES`], naming the keys that shrink it.
//!
//! The estimate is of the CSV text (every value at full precision). A writer of another format
//! scales [`FileSize::csv_bytes`] by its own ratio. `manifest.json`, `jumps.csv`, `table2.*`,
//! figures and `report.html` are left out: they grow with the grid's edges or not at all.

use crate::format::{BASINS_CSV, POINCARE_CSV, POINTS_CSV, SPECTRA_CSV};
use crate::spec::{Spec, Spectra};

/// Bytes of one `points.csv` row (measured: `tests/fixtures/quick72.toml`, 72 rows, 30470 B
/// with the header: 423 B a row).
pub const POINTS_ROW_BYTES: u64 = 420;
/// Bytes the `[initial]` columns add to a `points.csv` row (measured: a 4 × 4 basin grid at one
/// speed, 16 rows, 463 B a row).
pub const POINTS_ENSEMBLE_ROW_BYTES: u64 = 40;
/// Bytes of one `poincare.csv` row (measured: quick72, 4608 rows, 490219 B: 106 B a row).
pub const POINCARE_ROW_BYTES: u64 = 106;
/// Bytes of one `spectra.csv` row of a full spectrum (measured: quick72 with
/// `spectra = "full"`, 147456 rows, 7032299 B: 48 B a row).
pub const SPECTRUM_FULL_ROW_BYTES: u64 = 48;
/// Bytes of one `spectra.csv` row of the peaks (measured: quick72 with `spectra = "peaks"`,
/// 1152 rows, 48135 B: 42 B a row; peaks are seldom the tiny amplitudes in exponent form).
pub const SPECTRUM_PEAK_ROW_BYTES: u64 = 42;
/// Bytes of one `basins.csv` row (measured: the 4 × 4 basin grid, 16 rows, 1165 B: 73 B a row).
pub const BASINS_ROW_BYTES: u64 = 73;

/// Total estimated table bytes above which `check` warns (10 GB).
pub const OUTPUT_WARN_BYTES: u64 = 10_000_000_000;

/// One table's estimate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FileSize {
    /// The file name ([`crate::format`]).
    pub file: &'static str,
    /// Rows the run writes (header excluded).
    pub rows: u64,
    /// Estimated CSV bytes: rows × the measured bytes per row.
    pub csv_bytes: u64,
}

/// The estimated size of every table `spec`'s run writes, in the order the run writes them
/// (files it does not write are absent). Counts saturate at `u64::MAX`.
pub fn estimate(spec: &Spec) -> Vec<FileSize> {
    let it = &spec.integration;
    let rows = (spec.n_points() as u64).saturating_mul(spec.directions.len() as u64);
    let file = |file, rows: u64, row_bytes: u64| FileSize { file, rows, csv_bytes: rows.saturating_mul(row_bytes) };
    let points_row = POINTS_ROW_BYTES + if spec.initial.is_some() { POINTS_ENSEMBLE_ROW_BYTES } else { 0 };
    let mut out = vec![file(POINTS_CSV, rows, points_row)];
    if spec.output.poincare {
        out.push(file(POINCARE_CSV, rows.saturating_mul(it.record_revs as u64), POINCARE_ROW_BYTES));
    }
    let bins = (it.record_revs as u64).saturating_mul(it.record_samples_per_rev as u64) / 2;
    let per_point = spec.output.spectra.rows_per_coord(bins).saturating_mul(2);
    match spec.output.spectra {
        Spectra::Off => {}
        Spectra::Full => out.push(file(SPECTRA_CSV, rows.saturating_mul(per_point), SPECTRUM_FULL_ROW_BYTES)),
        Spectra::Peaks(_) => out.push(file(SPECTRA_CSV, rows.saturating_mul(per_point), SPECTRUM_PEAK_ROW_BYTES)),
    }
    if let Some(i) = spec.initial.as_ref().filter(|i| !i.basin_x0_um.is_empty()) {
        // One row per parameter set and grid cell.
        let cells = (i.basin_x0_um.len() as u64).saturating_mul(i.basin_y0_um.len() as u64);
        let sets = rows / spec.starts().len().max(1) as u64;
        out.push(file(BASINS_CSV, sets.saturating_mul(cells), BASINS_ROW_BYTES));
    }
    out
}

/// The warning for a total over [`OUTPUT_WARN_BYTES`], naming the keys that shrink it; `None`
/// below it.
pub fn warning(files: &[FileSize]) -> Option<String> {
    let total = files.iter().fold(0u64, |t, f| t.saturating_add(f.csv_bytes));
    (total > OUTPUT_WARN_BYTES).then(|| {
        let largest = files.iter().max_by_key(|f| f.csv_bytes).map_or("", |f| f.file);
        format!(
            "the tables would be about {:.1} GB of CSV (over {:.0} GB; the largest is {largest}); to shrink them: \
             output.spectra = \"peaks\" (with a smaller output.spectra_peaks) or \"off\", output.poincare = false, \
             a shorter integration.record_revs, or a compact output.format",
            total as f64 / 1e9,
            OUTPUT_WARN_BYTES as f64 / 1e9
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(output: &str) -> Spec {
        crate::spec::parse(&format!("[axes]\nspeed_rad_s = [100, 200, 300]\n[output]\n{output}\n"), "t.toml").unwrap()
    }

    #[test]
    fn rows_follow_the_spectra_choice_and_the_record() {
        // 3 speeds × 2 laws = 6 rows; 64 revolutions × 32 samples: 1024 bins per coordinate.
        let rows = |s: &Spec| estimate(s).iter().map(|f| (f.file, f.rows)).collect::<Vec<_>>();
        assert_eq!(rows(&spec("")), vec![(POINTS_CSV, 6), (POINCARE_CSV, 6 * 64), (SPECTRA_CSV, 6 * 2 * 8)]);
        assert_eq!(
            rows(&spec("spectra = \"full\"\npoincare = false")),
            vec![(POINTS_CSV, 6), (SPECTRA_CSV, 6 * 2 * 1024)]
        );
        assert_eq!(rows(&spec("spectra = \"peaks\"\nspectra_peaks = 3"))[2], (SPECTRA_CSV, 6 * 2 * 3));
        assert_eq!(rows(&spec("spectra = false\npoincare = false")), vec![(POINTS_CSV, 6)]);
        // More peaks than a spectrum can have local maxima: at most every other bin.
        let many = spec("spectra_peaks = 1024\n[integration]\nrecord_revs = 4\nrecord_samples_per_rev = 8");
        assert_eq!(rows(&many)[2], (SPECTRA_CSV, 6 * 2 * 8));
    }

    #[test]
    fn the_warning_names_the_keys_only_above_the_threshold() {
        let small = estimate(&spec("spectra = \"full\""));
        assert_eq!(warning(&small), None);
        let big = [FileSize { file: SPECTRA_CSV, rows: 1, csv_bytes: OUTPUT_WARN_BYTES + 1 }];
        let w = warning(&big).unwrap();
        for key in
            ["output.spectra", "output.spectra_peaks", "output.poincare", "integration.record_revs", "output.format"]
        {
            assert!(w.contains(key), "{key} missing: {w}");
        }
        assert!(w.contains("spectra.csv") && w.contains("10.0 GB"), "{w}");
    }
}
