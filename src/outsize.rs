//! The size of the tables a run will write, per file, estimated from the spec's row counts and
//! bytes per CSV row measured on real runs; `check` prints it and warns above
//! [`OUTPUT_WARN_BYTES`], naming the keys that shrink it.
//!
//! Each table is estimated as CSV text (every value at full precision) and as Parquet (zstd,
//! measured bytes per row plus a footer per column); [`written_bytes`] adds what
//! `output.format` writes. `manifest.json`, `jumps.csv`, `table2.*`, figures and `report.html`
//! are left out: they grow with the grid's edges or not at all.

use crate::format::{BASINS_CSV, POINCARE_CSV, POINTS_CSV, SPECTRA_CSV};
use crate::spec::{Formats, Spec, Spectra};

/// Bytes of one `points.csv` row (measured: `tests/fixtures/quick72.toml`, 72 rows, 30470 B
/// with the header: 423 B a row).
pub const POINTS_ROW_BYTES: u64 = 420;
/// Bytes the `[initial]` columns add to a `points.csv` row (measured: a 4 × 4 basin grid at one
/// speed, 16 rows, 463 B a row).
pub const POINTS_ENSEMBLE_ROW_BYTES: u64 = 40;
/// Bytes of one `poincare.csv` row (measured: quick72, 4608 rows, 490219 B: 106 B a row).
pub const POINCARE_ROW_BYTES: u64 = 106;
/// Bytes of one `spectra.csv` row of a full spectrum, the point's axes included (measured:
/// quick72 with `spectra = "full"`, 147456 rows, 9136433 B: 62 B a row).
pub const SPECTRUM_FULL_ROW_BYTES: u64 = 62;
/// Bytes of one `spectra.csv` row of the peaks (measured: quick72 with `spectra = "peaks"`,
/// 1152 rows, 64618 B: 56 B a row; peaks are seldom the tiny amplitudes in exponent form).
pub const SPECTRUM_PEAK_ROW_BYTES: u64 = 56;
/// Bytes of one `basins.csv` row (measured: the 4 × 4 basin grid, 16 rows, 1165 B: 73 B a row).
pub const BASINS_ROW_BYTES: u64 = 73;

/// Parquet bytes of one `points` row (measured: `sweeps/quick.toml`, 2000 rows, 335216 B, and
/// quick72, 72 rows, 25344 B: 161 B a row beyond the footer).
pub const POINTS_PARQUET_ROW_BYTES: u64 = 161;
/// Parquet bytes of one `poincare` row (measured: quick.toml, 128000 rows, 4885047 B: 38 B).
pub const POINCARE_PARQUET_ROW_BYTES: u64 = 38;
/// Parquet bytes of one `spectra` row, full or peaks (measured: quick.toml's peaks, 32000 rows,
/// 322539 B; quick72's full spectra, 147456 rows, 1435555 B: 10 B a row either way, the axes
/// columns included, which compress to almost nothing).
pub const SPECTRUM_PARQUET_ROW_BYTES: u64 = 10;
/// Parquet bytes of one `basins` row (not measured at scale: `basins.csv`'s ratio to its CSV
/// row taken as the poincaré table's, about 1/3).
pub const BASINS_PARQUET_ROW_BYTES: u64 = 25;
/// Parquet bytes per column of a file whatever its rows: footer, schema, column statistics
/// (quick72's `points.parquet`: 37 columns, about 13.8 kB beyond its rows).
pub const PARQUET_COLUMN_BYTES: u64 = 370;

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
    /// Estimated bytes of its Parquet twin: rows × the measured Parquet bytes per row, plus the
    /// footer ([`PARQUET_COLUMN_BYTES`] a column).
    pub parquet_bytes: u64,
}

/// Bytes the tables take in the formats written.
pub fn written_bytes(files: &[FileSize], formats: Formats) -> u64 {
    files.iter().fold(0u64, |t, f| {
        let csv = if formats.csv { f.csv_bytes } else { 0 };
        let parquet = if formats.parquet { f.parquet_bytes } else { 0 };
        t.saturating_add(csv).saturating_add(parquet)
    })
}

/// The estimated size of every table `spec`'s run writes, in the order the run writes them
/// (files it does not write are absent). Counts saturate at `u64::MAX`.
pub fn estimate(spec: &Spec) -> Vec<FileSize> {
    let it = &spec.integration;
    let rows = (spec.n_points() as u64).saturating_mul(spec.directions.len() as u64);
    let columns = crate::results::table_files(spec);
    let file = |file: &'static str, rows: u64, row_bytes: u64, parquet_row_bytes: u64| {
        let n_columns = columns.iter().find(|(name, _)| *name == file).map_or(0, |(_, c)| c.len()) as u64;
        FileSize {
            file,
            rows,
            csv_bytes: rows.saturating_mul(row_bytes),
            parquet_bytes: rows.saturating_mul(parquet_row_bytes).saturating_add(n_columns * PARQUET_COLUMN_BYTES),
        }
    };
    let points_row = POINTS_ROW_BYTES + if spec.initial.is_some() { POINTS_ENSEMBLE_ROW_BYTES } else { 0 };
    let mut out = vec![file(POINTS_CSV, rows, points_row, POINTS_PARQUET_ROW_BYTES)];
    if spec.output.poincare {
        let n = rows.saturating_mul(it.record_revs as u64);
        out.push(file(POINCARE_CSV, n, POINCARE_ROW_BYTES, POINCARE_PARQUET_ROW_BYTES));
    }
    let bins = (it.record_revs as u64).saturating_mul(it.record_samples_per_rev as u64) / 2;
    let n = rows.saturating_mul(spec.output.spectra.rows_per_coord(bins).saturating_mul(2));
    match spec.output.spectra {
        Spectra::Off => {}
        Spectra::Full => out.push(file(SPECTRA_CSV, n, SPECTRUM_FULL_ROW_BYTES, SPECTRUM_PARQUET_ROW_BYTES)),
        Spectra::Peaks(_) => out.push(file(SPECTRA_CSV, n, SPECTRUM_PEAK_ROW_BYTES, SPECTRUM_PARQUET_ROW_BYTES)),
    }
    if let Some(i) = spec.initial.as_ref().filter(|i| !i.basin_x0_um.is_empty()) {
        // One row per parameter set and grid cell.
        let cells = (i.basin_x0_um.len() as u64).saturating_mul(i.basin_y0_um.len() as u64);
        let sets = rows / spec.starts().len().max(1) as u64;
        out.push(file(BASINS_CSV, sets.saturating_mul(cells), BASINS_ROW_BYTES, BASINS_PARQUET_ROW_BYTES));
    }
    out
}

/// The warning for tables over [`OUTPUT_WARN_BYTES`] in the formats written, naming the keys
/// that shrink them; `None` below it.
pub fn warning(files: &[FileSize], formats: Formats) -> Option<String> {
    let total = written_bytes(files, formats);
    (total > OUTPUT_WARN_BYTES).then(|| {
        let largest = files.iter().max_by_key(|f| f.csv_bytes).map_or("", |f| f.file);
        format!(
            "the tables would be about {:.1} GB (over {:.0} GB; the largest is {largest}); to shrink them: \
             output.spectra = \"peaks\" (with a smaller output.spectra_peaks) or \"off\", output.poincare = false, \
             a shorter integration.record_revs, or output.format = \"parquet\" (no CSV twins)",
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
        let both = Formats { csv: true, parquet: true };
        let small = estimate(&spec("spectra = \"full\""));
        assert_eq!(warning(&small, both), None);
        let big = [FileSize { file: SPECTRA_CSV, rows: 1, csv_bytes: OUTPUT_WARN_BYTES + 1, parquet_bytes: 1 }];
        // Written as Parquet alone the same table is far below the threshold.
        assert_eq!(warning(&big, Formats { csv: false, parquet: true }), None);
        let w = warning(&big, both).unwrap();
        for key in
            ["output.spectra", "output.spectra_peaks", "output.poincare", "integration.record_revs", "output.format"]
        {
            assert!(w.contains(key), "{key} missing: {w}");
        }
        assert!(w.contains("spectra.csv") && w.contains("10.0 GB"), "{w}");
    }
}
