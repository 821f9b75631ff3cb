//! End to end through the binary: the main job (on its 72-point fixture, tests/fixtures/quick72.toml), bad input, figures.

mod common;
use assert_cmd::Command;
use predicates::prelude::*;
use predicates::str::contains;
use std::path::Path;
use sweep_gpu::results::{POINCARE_COLUMNS, POINTS_COLUMNS, SPECTRA_COLUMNS};

fn bin() -> Command {
    Command::cargo_bin("sweep-gpu").unwrap()
}

#[test]
fn run_quick_writes_every_file_with_the_documented_columns_and_rows() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("quick");
    bin()
        .args(["run", "tests/fixtures/quick72.toml", "--backend", "cpu", "--quiet", "--out"])
        .arg(&out)
        .assert()
        .success()
        .stdout(contains("72 rows (0 failed)"));
    let (h, rows) = common::csv(&out.join("points.csv"));
    assert_eq!(h, POINTS_COLUMNS);
    assert_eq!(rows.len(), 12 * 3 * 2, "12 speeds × 3 clearances × 2 laws");
    let status = h.iter().position(|c| c == "status").unwrap();
    assert!(rows.iter().all(|r| &r[status] == "ok"));
    let amp = h.iter().position(|c| c == "x_half_p2p_um").unwrap();
    assert!(rows.iter().all(|r| r[amp].parse::<f64>().unwrap() > 0.0));
    let (h, rows) = common::csv(&out.join("poincare.csv"));
    assert_eq!(h, POINCARE_COLUMNS);
    assert_eq!(rows.len(), 72 * 64, "one sample per recorded revolution");
    let (h, rows) = common::csv(&out.join("spectra.csv"));
    assert_eq!(h, SPECTRA_COLUMNS);
    assert_eq!(rows.len(), 72 * 2 * (64 * 32 / 2), "one-sided bins of x and y");
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["rows"], 72);
    assert_eq!(manifest["spec"]["name"], "quick");
    assert_eq!(manifest["points_by_backend"]["cpu-simd"], 72, "independent points run vectorised");
    // Where the time went: the vectorised backend's kernels and settlers, and the phases
    // around them, each a real share of the wall time and together no more than it.
    let t = manifest["timings"].as_object().unwrap();
    let phases = ["kernels", "settling", "backend_other", "summaries", "tables", "finish_tables", "figures"];
    assert_eq!(t.keys().map(String::as_str).collect::<std::collections::BTreeSet<_>>(), phases.into_iter().collect());
    let sum: f64 = t.values().map(|v| v.as_f64().unwrap()).sum();
    assert!(t["kernels"].as_f64().unwrap() > 0.0 && t["figures"].as_f64().unwrap() > 0.0, "{t:?}");
    assert!(sum <= manifest["wall_time_s"].as_f64().unwrap(), "{t:?}");
    assert!(manifest["failures"].as_array().unwrap().is_empty());
    let figures = std::fs::read_dir(out.join("figures")).unwrap().count();
    assert!(figures >= 20, "{figures} figure files");
    // The report page lists every figure.
    let page = std::fs::read_to_string(out.join("report.html")).unwrap();
    for f in std::fs::read_dir(out.join("figures")).unwrap() {
        let name = f.unwrap().file_name().into_string().unwrap();
        assert!(page.contains(&format!("figures/{name}")), "report.html lacks {name}");
    }
    // `plot` with a chosen slice; a value the run does not have is an error naming it.
    bin().args(["plot", "--fix", "clearance_um=20"]).arg(&out).assert().success();
    assert!(out.join("figures/freq-amp_x_clearance-20.png").is_file(), "the slice's figure");
    bin()
        .args(["plot", "--fix", "clearance_um=30"])
        .arg(&out)
        .assert()
        .code(2)
        .stderr(contains("--fix clearance_um").and(contains("10, 20, 40")));
    bin()
        .args(["plot", "--facet", "speedy"])
        .arg(&out)
        .assert()
        .code(2)
        .stderr(contains("--facet").and(contains("speedy")));
    // No temporary file is left behind.
    assert!(std::fs::read_dir(&out).unwrap().all(|e| !e.unwrap().file_name().to_string_lossy().contains("partial")));
}

#[test]
fn a_broken_spec_exits_2_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let spec = dir.path().join("bad.toml");
    std::fs::write(&spec, "[axes]\nspeed_rad_s = 300\nmass_kg = -5\n").unwrap();
    bin()
        .args(["run"])
        .arg(&spec)
        .assert()
        .code(2)
        .stderr(contains("axes.mass_kg").and(contains("-5")).and(contains("from 0.000001")));
    std::fs::write(&spec, "[axes]\nsped_rad_s = 300\n").unwrap();
    bin().args(["check"]).arg(&spec).assert().code(2).stderr(contains("did you mean `axes.speed_rad_s`?"));
    bin().args(["run", "no/such/spec.toml"]).assert().code(2).stderr(contains("no/such/spec.toml"));
    // [output.figures]: keys, axis names and values checked against the spec's axes.
    let figs =
        |body: &str| format!("[axes]\nspeed_rad_s = [300, 600]\nclearance_um = [10, 20]\n[output.figures]\n{body}\n");
    for (body, words) in [
        ("facett = \"clearance_um\"", &["output.figures.facett", "did you mean `output.figures.facet`?"][..]),
        ("fix = { clearance_um = 30 }", &["output.figures.fix.clearance_um", "30", "10, 20"][..]),
        ("fix = { clearance = 10 }", &["output.figures.fix.clearance", "speed_rad_s, clearance_um"][..]),
        ("facet = \"mass_kg\"", &["output.figures.facet", "mass_kg", "it has 1"][..]),
        ("amplitude_scale = \"loud\"", &["output.figures.amplitude_scale", "auto, linear, log"][..]),
    ] {
        std::fs::write(&spec, figs(body)).unwrap();
        let mut a = bin().args(["check"]).arg(&spec).assert().code(2);
        for w in words {
            a = a.stderr(contains(*w));
        }
    }
    std::fs::write(&spec, figs("fix = { clearance_um = 20 }\nfacet = \"speed_rad_s\"\namplitude_scale = \"log\""))
        .unwrap();
    bin().args(["check"]).arg(&spec).assert().success();
    // Valid on its face, but far too slow for a stable step at 256 steps per revolution.
    std::fs::write(&spec, "[axes]\nspeed_rad_s = [0.01, 300]\n").unwrap();
    bin().args(["check"]).arg(&spec).assert().code(2).stderr(contains("`axes.speed_rad_s` = 0.01: is too slow"));
    // The same limit reached by another cause names that cause's key: a damping no stable step
    // survives, a law with no equilibrium under the load.
    std::fs::write(&spec, "[rotor]\ndamping_n_s_per_m = 1e13\n[axes]\nspeed_rad_s = 30\n").unwrap();
    bin()
        .args(["check"])
        .arg(&spec)
        .assert()
        .code(2)
        .stderr(contains("`rotor.damping_n_s_per_m` = 1e13: is too heavy").and(contains("at axes.speed_rad_s = 30")));
    let soft = "[laws]\nenabled = [\"cubic\"]\ncubic_a_n_per_m3 = -1e22\ncubic_b_n_per_m2 = 0\ncubic_c_n_per_m = 1e3\n";
    std::fs::write(&spec, format!("{soft}[axes]\nspeed_rad_s = 300\n")).unwrap();
    bin().args(["check"]).arg(&spec).assert().code(2).stderr(
        contains("`laws` = ae [N/m^3] = -1e22").and(contains("gives no equilibrium")).and(contains("too slow").not()),
    );
}

#[test]
fn bad_trace_arguments_exit_2() {
    bin().args(["trace", "--speed-rad-s", "0.01"]).assert().code(2).stderr(contains("too slow"));
    bin().args(["trace", "--speed-rad-s", "-3"]).assert().code(2).stderr(contains("--speed-rad-s"));
    // Each value is named by its flag, as written (not in metres, not halved).
    for (flag, value, range) in [
        ("--mass-kg", "-1", "from 0.000001 to 10000000 kg"),
        ("--eccentricity-um", "-1", "from 0 to 10000 µm"),
        ("--clearance-um", "-5", "from 0 to 10000 µm"),
        ("--damping-n-s-per-m", "-2", ">= 0"),
    ] {
        bin().args(["trace", "--speed-rad-s", "300", &format!("{flag}={value}")]).assert().code(2).stderr(
            contains(format!("`{flag}` = {value}: must be")).and(contains(range)).and(contains("rotor.").not()),
        );
    }
}

#[test]
fn static_and_trace_write_their_tables_and_figures() {
    let dir = tempfile::tempdir().unwrap();
    let st = dir.path().join("static");
    bin()
        .args(["static", "--out"])
        .arg(&st)
        .assert()
        .success()
        .stdout(contains("ce [N/m]").and(contains("n = 8 balls, d = 22.02 mm")));
    let (h, rows) = common::csv(&st.join("fig3_force_deformation.csv"));
    assert_eq!(h, ["deformation_um", "hertz_force_n", "cubic_force_n"]);
    assert_eq!(rows.len(), 101);
    let tr = dir.path().join("trace");
    bin()
        .args(["trace", "--speed-rad-s", "500", "--transient-revs", "50", "--record-revs", "4", "--out"])
        .arg(&tr)
        .assert()
        .success()
        .stdout(contains("hertz").and(contains("cubic")).and(contains("half peak-to-peak")));
    let tr = tr.join("trace_500rad_s");
    let (h, rows) = common::csv(&tr.join("trace.csv"));
    assert_eq!(h, ["law", "speed_rad_s", "t_s", "x_um", "y_um", "vx_mm_s", "vy_mm_s"]);
    assert_eq!(rows.len(), 2 * 4 * 256);
    for d in [&st, &tr] {
        assert!(std::fs::read_dir(d.join("figures")).unwrap().count() >= 4);
        assert!(std::fs::read_to_string(d.join("report.html")).unwrap().contains("figures/"), "{}", d.display());
    }
    assert!(tr.join("figures/trace-orbit_500rad_s.png").is_file(), "the x–y orbit of the trace");
}

/// `static` for any case: flags give the cases, the CSV one row each at full precision, and its
/// numbers are the library's equilibrium; a spec gives one case per (law, mass, clearance).
#[test]
fn static_solves_the_cases_of_its_flags_or_of_a_spec() {
    let dir = tempfile::tempdir().unwrap();
    let cases = dir.path().join("cases.csv");
    bin()
        .args(["static", "--law", "hertz", "--mass-kg", "250,1000", "--clearance-um", "0,40", "--out"])
        .arg(dir.path().join("st"))
        .arg("--csv")
        .arg(&cases)
        .assert()
        .success()
        .stdout(contains("Kxx = ").and(contains("ω2 = ")).and(contains("printed/derived = 0.5000")));
    let (h, rows) = common::csv(&cases);
    assert_eq!(h, sweep_gpu::format::STATIC_CASES_COLUMNS);
    assert_eq!(rows.len(), 4, "1 law × 2 masses × 2 clearances");
    let col = |name: &str| h.iter().position(|c| c == name).unwrap();
    let heavy_tight = rows.iter().find(|r| &r[col("mass_kg")] == "1000" && &r[col("clearance_um")] == "0").unwrap();
    let mut sys = sweep_gpu::model::System::paper_default(sweep_gpu::model::ContactLaw::PAPER_HERTZ);
    sys.rotor.mass_kg = 1000.0;
    sys.radial_clearance_m = 0.0;
    let eq = sweep_gpu::statics::equilibrium(&sys, 0.0).unwrap();
    let val = |name: &str| heavy_tight[col(name)].parse::<f64>().unwrap();
    assert_eq!(val("y_um"), eq.y_m * 1e6, "full precision round trip");
    assert_eq!(val("kyy_n_per_m"), eq.stiffness_n_per_m[1][1]);
    assert_eq!(val("omega2_rad_s"), eq.natural_freq_rad_s[1]);
    // Zero clearance, one ball on the load line: it carries m g / S(1.5)-ish, far below 4200 MPa.
    assert!(val("max_contact_pressure_mpa") > 1000.0 && val("max_contact_pressure_mpa") < 4200.0);
    // From a spec: its laws × masses × clearances (fig11: 2 laws × 4 masses × 1 clearance).
    bin()
        .args(["static", "--spec", "sweeps/fig11_mass.toml", "--out"])
        .arg(dir.path().join("st2"))
        .arg("--csv")
        .arg(&cases)
        .assert()
        .success()
        .stdout(contains("8 case(s)"));
    assert_eq!(common::csv(&cases).1.len(), 8);
}

#[test]
fn bad_static_flags_exit_2_naming_flag_value_and_range() {
    for (args, flag, value, range) in [
        (vec!["--mass-kg", "-3"], "--mass-kg", "-3", "from 0.000001 to 10000000 kg"),
        (vec!["--clearance-um", "20,nan"], "--clearance-um", "NaN", "from 0 to 10000"),
        (vec!["--inner-conformity", "0.4"], "--inner-conformity", "0.4", "(0.5, 1]"),
        (vec!["--n-balls", "2"], "--n-balls", "2", "from 3 to 64"),
        (vec!["--poisson-ratio", "0.5"], "--poisson-ratio", "0.5", "[0, 0.5)"),
        (vec!["--mass-kg", "250,250"], "--mass-kg", "250,250", "each value once: 250 kg is given again"),
    ] {
        bin()
            .arg("static")
            .args(&args)
            .args(["--out", "/nonexistent/never-written"])
            .assert()
            .code(2)
            .stderr(contains(flag).and(contains(value)).and(contains(range)));
    }
    bin().args(["static", "--spec", "tests/fixtures/quick72.toml", "--mass-kg", "5"]).assert().code(2);
}

#[test]
fn plot_redraws_from_csv_alone_and_names_a_broken_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    bin().args(["run", "tests/fixtures/quick72.toml", "--backend", "cpu", "-q", "--out"]).arg(&out).assert().success();
    let names = |d: &Path| {
        let mut v: Vec<String> = std::fs::read_dir(d.join("figures"))
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        v.sort();
        v
    };
    let first = names(&out);
    std::fs::remove_dir_all(out.join("figures")).unwrap();
    bin().arg("plot").arg(&out).assert().success();
    assert_eq!(names(&out), first);
    // A budget the largest table does not fit is refused before it is read, naming the
    // table, the memory it needs and the flag; the figures drawn before stay as they were.
    let (largest, bytes) = ["points.csv", "poincare.csv", "spectra.csv"]
        .map(|t| (t, std::fs::metadata(out.join(t)).unwrap().len()))
        .into_iter()
        .max_by_key(|&(_, b)| b)
        .unwrap();
    let need = bytes * sweep_gpu::plot::CSV_MEMORY_PER_BYTE + sweep_gpu::plot::FIGURES_BASE_MEMORY_BYTES;
    bin()
        .args(["plot", "--memory-limit"])
        .arg(format!("{}", need - 1))
        .arg(&out)
        .assert()
        .code(2)
        .stderr(contains(format!("{largest}: drawing it needs about")).and(contains("(--memory-limit)")));
    assert_eq!(names(&out), first);
    bin().args(["plot", "--memory-limit"]).arg(format!("{need}")).arg(&out).assert().success();
    // Break a column of points.csv.
    let p = out.join("points.csv");
    let text = std::fs::read_to_string(&p).unwrap().replacen("x_half_p2p_um", "x_half_um", 1);
    std::fs::write(&p, text).unwrap();
    // The edit no longer matches the manifest's checksum; past that check, the column is named.
    bin().arg("plot").arg(&out).assert().code(2).stderr(contains("points.csv does not match"));
    bin()
        .args(["plot", "--no-verify"])
        .arg(&out)
        .assert()
        .code(2)
        .stderr(contains("points.csv").and(contains("x_half_p2p_um")));
    bin().arg("plot").arg(dir.path().join("empty")).assert().code(2);
}

/// A small independent sweep (both laws; 1100 rad/s at 40 µm is off the 1× response, with
/// sub- and super-harmonics) with `[output]` `out` appended.
fn small_spectra_spec(dir: &Path, out: &str) -> std::path::PathBuf {
    let p = dir.join(format!("s{}.toml", out.len()));
    std::fs::write(
        &p,
        format!(
            "name = \"spectra\"\n[axes]\nspeed_rad_s = [300, 700, 1100]\nclearance_um = 40\n\
             [integration]\ntransient_revs = 32\nrecord_revs = 32\n[output]\npoincare = false\n{out}\n"
        ),
    )
    .unwrap();
    p
}

/// Rows of spectra.csv per (point_id, law, direction, coord): (order, amplitude) as written,
/// the order and amplitude text kept to compare rows exactly.
type Series = std::collections::BTreeMap<(String, String, String, String), Vec<(f64, f64, String)>>;

fn spectra_series(path: &Path) -> Series {
    let (h, rows) = common::csv(path);
    assert_eq!(h, SPECTRA_COLUMNS);
    let at = |name: &str| h.iter().position(|c| c == name).unwrap();
    let (coord, order, amp) = (at("coord"), at("order"), at("amplitude_um"));
    let mut out = Series::new();
    for r in &rows {
        let key = (r[0].to_string(), r[1].to_string(), r[2].to_string(), r[coord].to_string());
        let (o, a) = (r[order].parse::<f64>().unwrap(), r[amp].parse::<f64>().unwrap());
        out.entry(key).or_default().push((o, a, format!("{},{}", &r[order], &r[amp])));
    }
    out
}

#[test]
fn peak_spectra_are_the_largest_local_maxima_of_the_full_ones_and_change_no_observable() {
    let dir = tempfile::tempdir().unwrap();
    let (full_dir, peaks_dir) = (dir.path().join("full"), dir.path().join("peaks"));
    for (out, spec) in [
        (&full_dir, small_spectra_spec(dir.path(), "spectra = \"full\"")),
        (&peaks_dir, small_spectra_spec(dir.path(), "spectra = \"peaks\"\nspectra_peaks = 5")),
    ] {
        bin().args(["run", "--backend", "cpu", "--quiet", "--out"]).arg(out).arg(&spec).assert().success();
    }
    // Every observable and motion class comes from the full spectrum either way.
    assert_eq!(
        std::fs::read(full_dir.join("points.csv")).unwrap(),
        std::fs::read(peaks_dir.join("points.csv")).unwrap(),
        "points.csv must not depend on output.spectra"
    );
    let full = spectra_series(&full_dir.join("spectra.csv"));
    let peaks = spectra_series(&peaks_dir.join("spectra.csv"));
    assert_eq!(full.len(), 3 * 2 * 2, "3 speeds × 2 laws × x and y");
    assert_eq!(peaks.keys().collect::<Vec<_>>(), full.keys().collect::<Vec<_>>());
    let mut several = 0;
    for (key, bins) in &full {
        assert_eq!(bins.len(), 32 * 32 / 2, "{key:?}: every one-sided bin");
        // The local maxima by brute force: a run of equal bins above both neighbours.
        let amps: Vec<f64> = bins.iter().map(|b| b.1).collect();
        let mut maxima = Vec::new();
        let mut i = 0;
        while i < amps.len() {
            let mut j = i;
            while j + 1 < amps.len() && amps[j + 1] == amps[i] {
                j += 1;
            }
            if amps[i] > 0.0 && (i == 0 || amps[i - 1] < amps[i]) && (j + 1 == amps.len() || amps[j + 1] < amps[i]) {
                maxima.push(&bins[i]);
            }
            i = j + 1;
        }
        let kept = &peaks[key];
        assert_eq!(kept.len(), maxima.len().min(5), "{key:?}");
        // Ascending order, each row exactly a row of the full spectrum, each a local maximum.
        assert!(kept.windows(2).all(|w| w[0].0 < w[1].0), "{key:?}: ascending order");
        for k in kept {
            assert!(bins.iter().any(|b| b.2 == k.2), "{key:?}: {} is not a row of the full spectrum", k.2);
            assert!(maxima.iter().any(|m| m.2 == k.2), "{key:?}: {} is not a local maximum", k.2);
        }
        // None left out is larger than the smallest kept.
        let smallest = kept.iter().map(|k| k.1).fold(f64::INFINITY, f64::min);
        for m in maxima.iter().filter(|m| !kept.iter().any(|k| k.2 == m.2)) {
            assert!(m.1 <= smallest, "{key:?}: peak {} left out, larger than {smallest}", m.2);
        }
        // The largest kept is the spectrum's largest bin.
        let top = amps.iter().copied().fold(0.0, f64::max);
        assert_eq!(kept.iter().map(|k| k.1).fold(0.0, f64::max), top, "{key:?}");
        several += (kept.len() >= 3) as usize;
    }
    assert!(several > 0, "some spectrum has three peaks or more: the test compares rankings");
    // The figures: a per-point spectrum figure in either run, and the cascade.
    for d in [&full_dir, &peaks_dir] {
        let names: Vec<String> = std::fs::read_dir(d.join("figures"))
            .unwrap()
            .map(|f| f.unwrap().file_name().into_string().unwrap())
            .collect();
        assert!(names.iter().any(|n| n == "spectrum-point.png"), "{names:?}");
        assert!(names.iter().any(|n| n.starts_with("spectrum-map_x")), "{names:?}");
    }
    let page = std::fs::read_to_string(peaks_dir.join("report.html")).unwrap();
    assert!(page.contains("the 5 largest peaks per coordinate"), "the figure says it shows peaks");
}
