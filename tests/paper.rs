//! The paper's comparison as files: `trace` for several speeds (one directory and manifest per
//! speed), Table 2 from a run (`output.table2`), and `fit` recovering parameters it generated.

mod common;

use assert_cmd::Command;
use predicates::str::contains;
use std::path::Path;
use sweep_gpu::format::TABLE2_COLUMNS;
use sweep_gpu::table2::{paper_row, rel_err_pct, PAPER_TABLE2};

fn bin() -> Command {
    Command::cargo_bin("sweep-gpu").unwrap()
}

fn csv(path: &Path) -> (Vec<String>, Vec<csv::StringRecord>) {
    let mut r = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let header = r.headers().unwrap().iter().map(str::to_string).collect();
    (header, r.records().map(Result::unwrap).collect())
}

fn field(h: &[String], row: &csv::StringRecord, name: &str) -> String {
    row[h.iter().position(|c| c == name).unwrap_or_else(|| panic!("no column {name}"))].to_string()
}

fn f(h: &[String], row: &csv::StringRecord, name: &str) -> f64 {
    field(h, row, name).parse().unwrap_or_else(|_| panic!("{name} is not a number"))
}

/// A short independent spec at 300 and 400 rad/s, both laws, with Table 2 on.
fn table2_spec(out: &Path) -> String {
    format!(
        "name = \"t2\"\n[axes]\nspeed_rad_s = [300, 400]\nclearance_um = 20\neccentricity_um = 20\nmass_kg = 500\n\
         [integration]\nsteps_per_rev = 128\ntransient_revs = 32\nrecord_revs = 16\nsettle = \"fixed\"\nlyapunov = \"off\"\n\
         [output]\ndir = {:?}\nfigures = false\npoincare = false\ntable2 = true\n",
        out.display().to_string()
    )
}

/// `table2.csv` holds, per speed, the spectral peaks of points.csv for each law, their relative
/// error by the paper's formula, the paper's printed values where it printed them (empty at
/// 400 rad/s) and the differences; `table2.md` names the convention; the manifest lists both.
#[test]
fn a_run_with_table2_writes_the_comparison_beside_the_paper() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t2");
    let spec = common::spec(&table2_spec(&out));
    sweep_gpu::sweep::run(&spec, true).unwrap();
    let (ph, points) = csv(&out.join("points.csv"));
    let peak = |law: &str, speed: f64, c: &str| {
        let r = points
            .iter()
            .find(|r| field(&ph, r, "law") == law && f(&ph, r, "speed_rad_s") == speed)
            .expect("a row per law and speed");
        f(&ph, r, &format!("{c}_peak_amp_um"))
    };
    let (h, rows) = csv(&out.join("table2.csv"));
    assert_eq!(h, TABLE2_COLUMNS);
    assert_eq!(rows.len(), 2, "one row per speed");
    for r in &rows {
        let speed = f(&h, r, "speed_rad_s");
        for law in ["hertz", "cubic"] {
            for c in ["x", "y"] {
                assert_eq!(f(&h, r, &format!("{c}_{law}_um")), peak(law, speed, c), "{law} {c} at {speed}");
            }
        }
        let err = rel_err_pct(peak("hertz", speed, "x"), peak("cubic", speed, "x"));
        assert!((f(&h, r, "x_rel_err_pct") - err).abs() < 1e-9);
        match paper_row(speed) {
            Some(p) => {
                assert_eq!(f(&h, r, "paper_y_cubic_um"), p.y_cubic_um);
                assert_eq!(f(&h, r, "paper_x_rel_err_pct"), p.x_rel_err_pct);
                let diff = (peak("hertz", speed, "x") / p.x_hertz_um - 1.0) * 100.0;
                assert!((f(&h, r, "x_hertz_diff_pct") - diff).abs() < 1e-9);
                assert!((f(&h, r, "y_rel_err_diff_pp") - (f(&h, r, "y_rel_err_pct") - p.y_rel_err_pct)).abs() < 1e-9);
            }
            None => {
                assert_eq!(speed, 400.0);
                assert_eq!(field(&h, r, "paper_x_hertz_um"), "", "the paper printed nothing at 400 rad/s");
            }
        }
    }
    let md = std::fs::read_to_string(out.join("table2.md")).unwrap();
    assert!(md.contains("16 whole shaft revolutions") && md.contains("Hann"), "{md}");
    assert!(md.contains(&format!("{:.3}", PAPER_TABLE2[0].x_hertz_um)), "{md}");
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("manifest.json")).unwrap()).unwrap();
    let files: Vec<&str> = manifest["files"].as_array().unwrap().iter().map(|f| f["path"].as_str().unwrap()).collect();
    assert!(files.contains(&"table2.csv") && files.contains(&"table2.md"), "{files:?}");
    // A second run replaces the directory (its files are a run's own).
    sweep_gpu::sweep::run(&spec, true).unwrap();
}

/// Table 2 compares the two laws point by point: a continuation, an ensemble or one law alone
/// is refused, naming `output.table2`.
#[test]
fn table2_needs_an_independent_run_of_both_laws() {
    let base = "[axes]\nspeed_rad_s = [300, 500]\n[output]\ntable2 = true\n";
    for (extra, why) in [
        ("mode = \"continuation\"\n", "independent"),
        ("[laws]\nenabled = [\"hertz\"]\n", "both"),
        ("[initial]\nstates = [\"equilibrium\", \"orbit\"]\norbit_radius_um = 30\n", "[initial]"),
    ] {
        let text = format!("{extra}{base}");
        let e = sweep_gpu::spec::parse(&text, "t.toml").unwrap_err().to_string();
        assert!(e.contains("output.table2") && e.contains(why), "{text}: {e}");
    }
}

#[test]
fn the_cli_runs_table2_and_reports_its_files() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t2");
    let spec = dir.path().join("t2.toml");
    std::fs::write(&spec, table2_spec(&out)).unwrap();
    bin().args(["run", "--quiet"]).arg(&spec).assert().success().stdout(contains("table2.md"));
}
