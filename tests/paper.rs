//! The paper's comparison as files: `trace` for several speeds (one directory and manifest per
//! speed), Table 2 from a run (`output.table2`), and `fit` recovering parameters it generated.

mod common;

use assert_cmd::Command;
use predicates::prelude::*;
use predicates::str::contains;
use std::path::Path;
use sweep_gpu::format::TABLE2_COLUMNS;
use sweep_gpu::table2::{paper_row, rel_err_pct, PAPER_TABLE2};

fn bin() -> Command {
    Command::cargo_bin("sweep-gpu").unwrap()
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
    let (ph, points) = common::csv(&out.join("points.csv"));
    let peak = |law: &str, speed: f64, c: &str| {
        let r = points
            .iter()
            .find(|r| field(&ph, r, "law") == law && f(&ph, r, "speed_rad_s") == speed)
            .expect("a row per law and speed");
        f(&ph, r, &format!("{c}_peak_amp_um"))
    };
    let (h, rows) = common::csv(&out.join("table2.csv"));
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
    // `plot` checks table2.csv against the manifest like the other tables.
    bin().arg("plot").arg(&out).assert().success();
    std::fs::write(out.join("table2.csv"), "edited\n").unwrap();
    bin().arg("plot").arg(&out).assert().code(2).stderr(contains("table2.csv"));
}

/// A small base spec: one law, two speeds' worth of short fixed records.
const FIT_BASE: &str = "name = \"fitbase\"\nbackend = \"cpu\"\n[laws]\nenabled = [\"hertz\"]\n[rotor]\ndamping_n_s_per_m = 3000\n\
    [axes]\nspeed_rad_s = 300\nclearance_um = 20\neccentricity_um = 10\nmass_kg = 500\n\
    [integration]\nsteps_per_rev = 128\ntransient_revs = 64\nrecord_revs = 16\nsettle = \"fixed\"\nlyapunov = \"off\"\n";

/// The fit file over damping (log) and offset, with `targets` as `[[target]]` tables.
fn fit_text(out: &Path, targets: &str) -> String {
    format!(
        "name = \"recover\"\nspec = \"base.toml\"\ntolerance = 0.001\n\
         [[free]]\nparameter = \"damping_n_s_per_m\"\nmin = 1000\nmax = 16000\nscale = \"log\"\n\
         [[free]]\nparameter = \"eccentricity_um\"\nmin = 5\nmax = 40\n\
         {targets}\n[search]\nglobal_points = 16\npopulation = 8\ngenerations = 40\nslice_points = 5\nseed = 7\n\
         [output]\ndir = {:?}\n",
        out.display().to_string()
    )
}

/// The fit recovers damping and offset to 1 % from targets the engine made at known values
/// (x and y spectral peaks at 300 and 700 rad/s), writes every evaluation, the best set, the
/// slices and a manifest, and calls the minimum a point.
#[test]
fn fit_recovers_damping_and_offset_from_its_own_targets() {
    use sweep_gpu::fit::{self, Evaluator, Params};
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("base.toml"), FIT_BASE).unwrap();
    let out = dir.path().join("fit");
    let obs = [(300.0, "x_peak_amp_um"), (300.0, "y_peak_amp_um"), (700.0, "x_peak_amp_um"), (700.0, "y_peak_amp_um")];
    let placeholder: String = obs
        .iter()
        .map(|(s, o)| format!("[[target]]\nlaw = \"hertz\"\nspeed_rad_s = {s}\nobservable = \"{o}\"\nvalue = 1\n"))
        .collect();
    let path = dir.path().join("fit.toml");
    let draft = fit::parse(&fit_text(&out, &placeholder), &path).unwrap();
    let truth = Params { damping_n_s_per_m: 4000.0, eccentricity_um: 15.0, ..draft.fixed };
    let cpu = sweep_gpu::engine::simd::CpuSimdBackend::new();
    let made = Evaluator::new(&draft, &cpu).evaluate(&[truth]).unwrap().remove(0);
    let targets: String = obs
        .iter()
        .zip(&made.observed)
        .map(|((s, o), v)| {
            let v = v.expect("the truth integrates");
            format!("[[target]]\nlaw = \"hertz\"\nspeed_rad_s = {s}\nobservable = \"{o}\"\nvalue = {v}\n")
        })
        .collect();
    std::fs::write(&path, fit_text(&out, &targets)).unwrap();
    let spec = fit::load(&path).unwrap();
    let summary = fit::run(&spec, vec!["test".into()], true).unwrap();
    let found: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("fit.json")).unwrap()).unwrap();
    let c = found["best"]["damping_n_s_per_m"].as_f64().unwrap();
    let e = found["best"]["eccentricity_um"].as_f64().unwrap();
    eprintln!("recovered c = {c} N·s/m (4000), e = {e} µm (15)");
    assert!(common::rel(c, 4000.0) < 0.01, "damping {c} N·s/m, not 4000 ± 1 %: {summary}");
    assert!(common::rel(e, 15.0) < 0.01, "offset {e} µm, not 15 ± 1 %: {summary}");
    assert!(found["objective"].as_f64().unwrap() < 1e-3, "{summary}");
    assert_eq!(found["verdict"], "point", "{summary}");
    // Every evaluation is a row: 16 global, 8 per generation run, 5 × 5 slice points.
    let (h, rows) = common::csv(&out.join("evaluations.csv"));
    assert_eq!(h[..9], sweep_gpu::format::FIT_EVALUATIONS_COLUMNS[..]);
    assert_eq!(h.len(), 9 + 4, "one column per target");
    let count = |stage: &str| rows.iter().filter(|r| field(&h, r, "stage") == stage).count();
    assert_eq!(count("global"), 16);
    assert_eq!(count("slice"), 25);
    assert_eq!(count("local") % 8, 0);
    assert_eq!(found["evaluations"].as_u64().unwrap() as usize, rows.len());
    // The best row's objective is the smallest in the file and equals fit.json's.
    let min = rows.iter().filter_map(|r| field(&h, r, "objective").parse::<f64>().ok()).fold(f64::INFINITY, f64::min);
    assert_eq!(min, found["objective"].as_f64().unwrap());
    assert!(out.join("figures/fit-slice_damping_n_s_per_m-eccentricity_um.png").is_file());
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["spec"]["integration"]["record_revs"], 16);
    assert!(manifest["fit_text"].as_str().unwrap().contains("eccentricity_um"));
    // `plot` redraws from evaluations.csv, checked against the manifest.
    bin().arg("plot").arg(&out).assert().success();
}

/// Bad fit files are errors naming the key, the value and what is allowed.
#[test]
fn bad_fit_files_name_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let base = FIT_BASE;
    std::fs::write(dir.path().join("base.toml"), base).unwrap();
    std::fs::write(dir.path().join("two.toml"), base.replace("mass_kg = 500", "mass_kg = [400, 500]")).unwrap();
    let path = dir.path().join("fit.toml");
    let one = "[[target]]\nlaw = \"hertz\"\nspeed_rad_s = 300\nobservable = \"x_peak_amp_um\"\nvalue = 3\n";
    let ok = fit_text(&dir.path().join("o"), one);
    assert!(sweep_gpu::fit::parse(&ok, &path).is_ok());
    for (text, key, words) in [
        (ok.replace("\"eccentricity_um\"", "\"offset\""), "free[1].parameter", "clearance_um"),
        (ok.replace("min = 5", "min = 50"), "free[1].max", "above min"),
        (format!("paper_targets = \"table2\"\n{ok}"), "paper_targets", "cubic"),
        (ok.replace("base.toml", "two.toml"), "spec", "axes.mass_kg"),
        (ok.replace("global_points", "global_pts"), "search.global_pts", "did you mean `search.global_points`"),
        (ok.replace("\"x_peak_amp_um\"", "\"x_mean_um\""), "target[0].observable", "x_peak_amp_um"),
        (ok.replace("value = 3", "value = -3"), "target[0].value", "> 0"),
    ] {
        let e = sweep_gpu::fit::parse(&text, &path).unwrap_err();
        let msg = format!("{e:#}");
        assert!(msg.contains(key) && msg.contains(words), "expected {key} / {words}: {msg}");
        assert!(e.chain().any(|c| c.is::<sweep_gpu::error::InputError>() || c.is::<sweep_gpu::spec::SpecError>()));
    }
    std::fs::write(&path, ok.replace("min = 5", "min = 50")).unwrap();
    bin().arg("fit").arg(&path).assert().code(2).stderr(contains("free[1].max"));
}

fn manifest(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap()
}

/// `trace` for several speeds writes one directory per speed (trace.csv of that speed only,
/// its figures, a manifest with every parameter and the files' checksums); a later trace at
/// one speed replaces that directory whole and leaves the others alone; files the tool cannot
/// prove it made (a single-speed trace's, a user's) are left alone, with a note.
#[test]
fn trace_writes_one_directory_and_manifest_per_speed() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("trace");
    // What an older single-speed trace left: trace.csv and its figures at the top.
    std::fs::create_dir_all(out.join("figures")).unwrap();
    std::fs::write(out.join("trace.csv"), "law,speed_rad_s\n").unwrap();
    std::fs::write(out.join("figures/trace-time_500rad_s.png"), "old").unwrap();
    let args = ["trace", "--transient-revs", "20", "--record-revs", "4", "--out"];
    bin()
        .args(args)
        .arg(&out)
        .args(["--speed-rad-s", "300,700", "--mass-kg", "400"])
        .assert()
        .success()
        .stdout(contains("trace.csv is not part of this trace").and(contains("left alone")));
    assert_eq!(std::fs::read_to_string(out.join("trace.csv")).unwrap(), "law,speed_rad_s\n");
    assert_eq!(std::fs::read_to_string(out.join("figures/trace-time_500rad_s.png")).unwrap(), "old");
    for speed in [300.0, 700.0] {
        let d = out.join(sweep_gpu::format::trace_speed_dir(speed));
        let (h, rows) = common::csv(&d.join("trace.csv"));
        assert!(rows.iter().all(|r| f(&h, r, "speed_rad_s") == speed), "only this speed's rows");
        assert_eq!(rows.iter().filter(|r| field(&h, r, "law") == "cubic").count(), 4 * 256);
        let m = manifest(&d);
        assert_eq!(m["speed_rad_s"], speed);
        assert_eq!(m["mass_kg"], 400.0);
        assert_eq!(m["damping_n_s_per_m"], 5000.0);
        assert_eq!(m["record_revs"], 4);
        assert_eq!(m["bearing"]["n_balls"], 8);
        assert_eq!(m["laws"].as_array().unwrap().len(), 2);
        assert!(m["command_line"].as_array().unwrap().iter().any(|a| a == "300,700"));
        let figures: Vec<String> = std::fs::read_dir(d.join("figures"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        let key = format!("{}rad_s", speed as i64);
        assert!(figures.iter().all(|n| n.contains(&key)), "only this speed's figures: {figures:?}");
        assert!(figures.len() >= 2);
        let listed = m["files"].as_array().unwrap().len();
        assert_eq!(listed, 1 + figures.len(), "trace.csv and every figure have a checksum");
    }
    // Again at 300 rad/s with another mass: that directory is replaced, 700 rad/s untouched.
    let before = std::fs::read(out.join("trace_700rad_s/trace.csv")).unwrap();
    bin().args(args).arg(&out).args(["--speed-rad-s", "300", "--mass-kg", "600"]).assert().success();
    assert_eq!(manifest(&out.join("trace_300rad_s"))["mass_kg"], 600.0);
    assert_eq!(std::fs::read(out.join("trace_700rad_s/trace.csv")).unwrap(), before);
    // `plot` redraws a speed's directory after checking trace.csv against its manifest.
    bin().arg("plot").arg(out.join("trace_300rad_s")).assert().success();
    // A repeated or bad speed fails before anything is written.
    bin().args(args).arg(&out).args(["--speed-rad-s", "300,300"]).assert().code(2).stderr(contains("each speed once"));
    bin().args(args).arg(&out).args(["--speed-rad-s", "900,-1"]).assert().code(2).stderr(contains("--speed-rad-s"));
    assert!(!out.join("trace_900rad_s").exists());
}

/// The shipped fit file loads: four free parameters, the twelve Table 2 targets, the base
/// spec's record convention with the fit's [integration] overrides.
#[test]
fn the_shipped_fit_file_loads_with_the_twelve_paper_targets() {
    let fit = sweep_gpu::fit::load(Path::new("sweeps/fit_table2.toml")).unwrap();
    assert_eq!(fit.free.len(), 4);
    assert_eq!(fit.targets.len(), 12);
    let sum: f64 = fit.targets.iter().map(|t| t.value).sum();
    let paper: f64 = PAPER_TABLE2.iter().map(|r| r.x_hertz_um + r.y_hertz_um + r.x_cubic_um + r.y_cubic_um).sum();
    assert_eq!(sum, paper);
    assert_eq!(fit.base.integration.record_revs, 128, "table2.toml's record");
    assert_eq!(fit.base.integration.steps_per_rev, 256, "the fit's override");
    assert_eq!(fit.base.integration.lyapunov, sweep_gpu::lyapunov::LyapunovMode::Off);
}

/// A fit batch is one run of whichever backend the fit chose: the same parameter sets give
/// the same objectives and observables on the WGSL f64 backend as on the CPU (to 1e-6
/// relative: the kernels round differently; short fixed records far from resonance).
#[test]
fn a_fit_batch_on_the_gpu_matches_the_cpu() {
    use sweep_gpu::fit::{self, Evaluator, Params};
    let Some(ctx) = sweep_gpu::gpu::context::test_context(true) else { return };
    let gpu = sweep_gpu::engine::gpu::GpuBackend::new(ctx, sweep_gpu::gpu::Precision::F64);
    let cpu = sweep_gpu::engine::simd::CpuSimdBackend::new();
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("base.toml"), FIT_BASE).unwrap();
    let targets = "[[target]]\nlaw = \"hertz\"\nspeed_rad_s = 300\nobservable = \"x_peak_amp_um\"\nvalue = 10\n\
                   [[target]]\nlaw = \"hertz\"\nspeed_rad_s = 700\nobservable = \"y_half_p2p_um\"\nvalue = 5\n";
    let spec = fit::parse(&fit_text(&dir.path().join("o"), targets), &dir.path().join("fit.toml")).unwrap();
    let batch: Vec<Params> = [(2000.0, 8.0), (4000.0, 15.0), (9000.0, 30.0)]
        .iter()
        .map(|&(c, e)| Params { damping_n_s_per_m: c, eccentricity_um: e, ..spec.fixed })
        .collect();
    let on_cpu = Evaluator::new(&spec, &cpu).evaluate(&batch).unwrap();
    let on_gpu = Evaluator::new(&spec, &gpu).evaluate(&batch).unwrap();
    for (a, b) in on_cpu.iter().zip(&on_gpu) {
        assert!(a.objective.is_finite());
        assert!(common::rel(b.objective, a.objective) < 1e-6, "{} vs {}", b.objective, a.objective);
        for (x, y) in a.observed.iter().zip(&b.observed) {
            assert!(common::rel(y.unwrap(), x.unwrap()) < 1e-6, "{y:?} vs {x:?}");
        }
    }
}
