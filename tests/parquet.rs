//! The Parquet tables (`output.format`): the same values as the CSV files, typed, with units,
//! dictionary-encoded words, zstd, fixed row groups that do not depend on the chunking,
//! figures from Parquet alone identical to those from CSV, and bad formats refused.

mod common;

use arrow_schema::DataType;
use assert_cmd::Command;
use parquet::basic::{Compression, Encoding};
use parquet::file::reader::{FileReader, SerializedFileReader};
use std::path::{Path, PathBuf};
use sweep_gpu::columnar::{csv_text, ROW_GROUP_ROWS, UNIT_KEY};

fn bin() -> Command {
    Command::cargo_bin("sweep-gpu").unwrap()
}

/// tests/fixtures/quick72.toml (spectra on) cut to 36 points (2 × 2048 rows of spectra each: more
/// than one row group), with `extra` appended to its `[output]` section.
fn spec(dir: &Path, name: &str, extra: &str) -> PathBuf {
    let text = std::fs::read_to_string("tests/fixtures/quick72.toml").unwrap().replace(
        "speed_rad_s = { from = 100, to = 1200, steps = 12 }",
        "speed_rad_s = { from = 100, to = 1200, steps = 6 }",
    );
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, text + extra).unwrap();
    p
}

fn run(spec: &Path, out: &Path, extra: &[&str]) {
    bin().args(["run", "--backend", "cpu", "-q", "--out"]).arg(out).arg(spec).args(extra).assert().success();
}

fn reader(p: &Path) -> SerializedFileReader<std::fs::File> {
    SerializedFileReader::new(std::fs::File::open(p).unwrap()).unwrap()
}

fn arrow_schema(p: &Path) -> arrow_schema::SchemaRef {
    parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(std::fs::File::open(p).unwrap())
        .unwrap()
        .schema()
        .clone()
}

#[test]
fn parquet_tables_hold_the_csv_values_typed_with_units_dictionaries_zstd_and_fixed_row_groups() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = spec(tmp.path(), "both", "format = \"both\"\nfigures = false\n");
    let a = tmp.path().join("a");
    run(&spec, &a, &["--chunk-lanes", "5"]);
    for (csv, parquet) in
        [("points.csv", "points.parquet"), ("poincare.csv", "poincare.parquet"), ("spectra.csv", "spectra.parquet")]
    {
        let (c, p) = (a.join(csv), a.join(parquet));
        // Value for value: the Parquet file read back is the CSV file's text, nulls as empty
        // fields.
        let text = csv_text(&p).unwrap();
        assert!(text == std::fs::read(&c).unwrap(), "{parquet} does not hold the values of {csv}");
        let (header, records) = common::csv(&c);
        let r = reader(&p);
        let meta = r.metadata();
        assert_eq!(meta.file_metadata().num_rows() as usize, records.len(), "{parquet} rows");
        // Row groups of ROW_GROUP_ROWS rows from the first row on, the rest in the last.
        let groups: Vec<usize> = meta.row_groups().iter().map(|g| g.num_rows() as usize).collect();
        let want = records.len().div_ceil(ROW_GROUP_ROWS);
        assert_eq!(groups.len(), want, "{parquet}: row groups {groups:?}");
        assert!(groups[..want - 1].iter().all(|&n| n == ROW_GROUP_ROWS), "{parquet}: row groups {groups:?}");
        for g in meta.row_groups() {
            for c in g.columns() {
                assert!(
                    matches!(c.compression(), Compression::ZSTD(_)),
                    "{parquet} {}: {:?}",
                    c.column_path(),
                    c.compression()
                );
            }
        }
        // Types and units by column; nulls where the CSV field is empty.
        let schema = arrow_schema(&p);
        let names: Vec<&str> = schema.fields().iter().map(|f| f.name().as_str()).collect();
        assert_eq!(names, header, "{parquet}: the columns of {csv} in order");
        for (i, f) in schema.fields().iter().enumerate() {
            let name = f.name().as_str();
            let want = match name {
                "law" | "direction" | "motion" | "verdict" | "verdict_reason" | "status" | "backend" | "coord" => {
                    DataType::Dictionary(Box::new(DataType::Int32), Box::new(DataType::Utf8))
                }
                "settled" | "validity_exceeded" => DataType::Boolean,
                "point_id" | "steps_per_rev" | "subharmonic_order" | "settle_revs" | "revs_integrated"
                | "lyap_window_revs" | "rev" => DataType::Int64,
                _ => DataType::Float64,
            };
            assert_eq!(f.data_type(), &want, "{parquet} {name}");
            let unit = f.metadata().get(UNIT_KEY).map(String::as_str);
            let want_unit = match name {
                "speed_rad_s" => Some("rad/s"),
                "mass_kg" => Some("kg"),
                "damping_n_s_per_m" => Some("N*s/m"),
                "max_contact_pressure_mpa" => Some("MPa"),
                "vx_mm_s" | "vy_mm_s" => Some("mm/s"),
                "settle_revs" | "revs_integrated" | "lyap_window_revs" | "rev" => Some("rev"),
                n if n.starts_with("lyap") => Some("1/s"),
                n if n.ends_with("_um") => Some("um"),
                _ => None,
            };
            assert_eq!(unit, want_unit, "{parquet} {name}: unit");
            let empty = records.iter().filter(|r| r[i].is_empty()).count();
            let nulls: i64 = meta
                .row_groups()
                .iter()
                .map(|g| g.column(i).statistics().and_then(|s| s.null_count_opt()).unwrap_or(0) as i64)
                .sum();
            assert_eq!(nulls as usize, empty, "{parquet} {name}: nulls");
            if ["law", "direction", "motion"].contains(&name) {
                for g in meta.row_groups() {
                    let c = g.column(i);
                    assert!(c.dictionary_page_offset().is_some(), "{parquet} {name}: no dictionary page");
                    let encodings: Vec<Encoding> = c.encodings().collect();
                    assert!(encodings.contains(&Encoding::RLE_DICTIONARY), "{parquet} {name}: {encodings:?}");
                }
            }
        }
        if parquet == "points.parquet" {
            // The lyapunov columns are off by default in this spec or empty somewhere; at least
            // one column has nulls, so the null test above tests something.
            assert!(records.iter().any(|r| r.iter().any(str::is_empty)), "no empty field in {csv}");
        }
    }
    // More rows of spectra than one row group holds, so the row groups above were cut.
    assert!(reader(&a.join("spectra.parquet")).metadata().num_row_groups() > 1);

    // The files depend on the rows alone: another chunking (one chunk) gives the same bytes.
    let b = tmp.path().join("b");
    run(&spec, &b, &[]);
    for f in ["points.parquet", "poincare.parquet", "spectra.parquet"] {
        assert!(std::fs::read(a.join(f)).unwrap() == std::fs::read(b.join(f)).unwrap(), "{f} depends on the chunking");
    }
    // The manifest lists them with size and SHA-256; `plot` refuses a changed one.
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("manifest.json")).unwrap()).unwrap();
    let listed: Vec<&str> = m["files"].as_array().unwrap().iter().map(|f| f["path"].as_str().unwrap()).collect();
    for f in ["points.parquet", "poincare.parquet", "spectra.parquet", "points.csv"] {
        assert!(listed.contains(&f), "{f} not in the manifest: {listed:?}");
    }
    let p = a.join("poincare.parquet");
    let mut bytes = std::fs::read(&p).unwrap();
    let k = bytes.len() / 2;
    bytes[k] ^= 1;
    std::fs::write(&p, bytes).unwrap();
    let out = bin().arg("plot").arg(&a).assert().code(2);
    let err = String::from_utf8_lossy(&out.get_output().stderr).into_owned();
    assert!(err.contains("poincare.parquet") && err.contains("SHA-256"), "{err}");
}

#[test]
fn figures_from_parquet_alone_are_those_from_csv() {
    let tmp = tempfile::tempdir().unwrap();
    let csv_spec = spec(tmp.path(), "csv", "format = \"csv\"\nfigures = true\n");
    let parquet_spec = spec(tmp.path(), "parquet", "format = \"parquet\"\nfigures = true\n");
    let (c, p) = (tmp.path().join("c"), tmp.path().join("p"));
    run(&csv_spec, &c, &[]);
    run(&parquet_spec, &p, &[]);
    let names = |d: &Path| -> Vec<String> {
        let mut v: Vec<String> =
            std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
        v.sort();
        v
    };
    let (cn, pn) = (names(&c), names(&p));
    assert!(cn.contains(&"points.csv".to_string()) && !cn.iter().any(|n| n.ends_with(".parquet")), "{cn:?}");
    assert!(pn.contains(&"points.parquet".to_string()) && !pn.iter().any(|n| n.ends_with(".csv")), "{pn:?}");
    let figures = |d: &Path| common::files(&d.join("figures"));
    let (fc, fp) = (figures(&c), figures(&p));
    assert!(fc.len() > 5, "figures: {:?}", fc.keys());
    assert_eq!(fc.keys().collect::<Vec<_>>(), fp.keys().collect::<Vec<_>>());
    for (k, v) in &fc {
        assert!(v == &fp[k], "figures/{k} differs between the CSV and the Parquet run");
    }
    // `plot` of the Parquet-only directory draws them again, the same.
    std::fs::remove_dir_all(p.join("figures")).unwrap();
    bin().arg("plot").arg(&p).assert().success();
    let again = figures(&p);
    for (k, v) in &fc {
        assert!(again.get(k) == Some(v), "plot from Parquet: figures/{k} differs");
    }
    // The report links the tables there are.
    let html = std::fs::read_to_string(p.join("report.html")).unwrap();
    assert!(html.contains("href=\"points.parquet\"") && !html.contains("href=\"points.csv\""));
}

#[test]
fn a_bad_output_format_is_refused_naming_the_key_the_value_and_the_formats() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = spec(tmp.path(), "bad", "format = \"feather\"\n");
    let out = bin().arg("check").arg(&spec).assert().code(2);
    let err = String::from_utf8_lossy(&out.get_output().stderr).into_owned();
    for want in ["output.format", "feather", "csv", "parquet", "both", "auto"] {
        assert!(err.contains(want), "{want} not in {err}");
    }
}

/// `auto` writes both formats up to the threshold of rows and Parquet alone above it: the
/// choice is the spec's, checked here through the library (a run of 20 001 rows is too long).
#[test]
fn auto_writes_both_formats_for_small_runs_and_parquet_alone_for_large_ones() {
    use sweep_gpu::spec::{OutputFormat, AUTO_BOTH_MAX_ROWS};
    let small = OutputFormat::Auto.formats(AUTO_BOTH_MAX_ROWS);
    assert!(small.csv && small.parquet);
    let large = OutputFormat::Auto.formats(AUTO_BOTH_MAX_ROWS + 1);
    assert!(!large.csv && large.parquet);
    let s = sweep_gpu::spec::parse("[axes]\nspeed_rad_s = 100\n", "t").unwrap();
    assert_eq!(s.output.format, OutputFormat::Auto, "the default");
    let back = sweep_gpu::spec::parse(&s.to_toml(), "t").unwrap();
    assert_eq!(back, s);
    let p = sweep_gpu::spec::parse("[axes]\nspeed_rad_s = 100\n[output]\nformat = \"parquet\"\n", "t").unwrap();
    assert_eq!(sweep_gpu::spec::parse(&p.to_toml(), "t").unwrap().output.format, OutputFormat::Parquet);
}

/// Lines in the staged journal of the run into `out` (0 while there is none).
fn journaled(staging: &Path) -> usize {
    std::fs::read_to_string(staging.join("journal.jsonl")).map_or(0, |t| t.lines().count())
}

#[test]
fn a_parquet_only_run_killed_and_resumed_over_a_damaged_part_gives_the_same_bytes() {
    let tmp = tempfile::tempdir().unwrap();
    // The whole 72-point fixture, in 12 chunks, so that the kill lands between chunks.
    let text = std::fs::read_to_string("tests/fixtures/quick72.toml").unwrap();
    let spec = tmp.path().join("pq.toml");
    std::fs::write(&spec, text + "format = \"parquet\"\nfigures = false\n").unwrap();
    let chunks = ["--chunk-lanes", "6"];
    let whole = tmp.path().join("whole");
    run(&spec, &whole, &chunks);

    let out = tmp.path().join("cut");
    let staging = tmp.path().join(".cut.staging");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_sweep-gpu"))
        .args(["run", "--backend", "cpu", "-q", "--chunk-lanes", "6", "--out"])
        .arg(&out)
        .arg(&spec)
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    while journaled(&staging) < 3 {
        assert!(child.try_wait().unwrap().is_none(), "the run ended before 3 chunks were journaled");
        assert!(t0.elapsed().as_secs() < 60, "timed out");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(!out.exists(), "nothing is published before the run completes");
    // Only parts, no table file that could pass for a whole one.
    let staged: Vec<String> =
        std::fs::read_dir(&staging).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    assert!(!staged.iter().any(|n| n.ends_with(".parquet") || n.ends_with(".csv")), "{staged:?}");
    // Damage the second chunk's part of poincare: it and every later chunk are redone.
    let part = staging.join("parquet-parts/poincare.000001.parquet");
    let mut bytes = std::fs::read(&part).unwrap();
    let k = bytes.len() / 2;
    bytes[k] ^= 1;
    std::fs::write(&part, bytes).unwrap();
    let o = bin().args(["run", "--backend", "cpu", "-q", "--resume", "--out"]).arg(&out).arg(&spec).assert().success();
    let err = String::from_utf8_lossy(&o.get_output().stderr).into_owned();
    assert!(err.contains("chunk 2 on do not match the journal"), "{err}");
    let (a, b) = (common::files(&whole), common::files(&out));
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    assert!(a.contains_key("points.parquet") && !a.contains_key("points.csv"), "{:?}", a.keys());
    for (k, v) in &a {
        assert!(v == &b[k], "{k} differs between the whole run and the resumed one");
    }
    assert!(!staging.exists(), "the staging (and its parts) went with the publish");
}
