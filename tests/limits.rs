//! Limits before allocation (counts in checked arithmetic, the host-memory budget, a plan that
//! is counted and sampled instead of built, bounded `trace`/`bench` arguments) and the step
//! floor from the whole linearised system, damping and mass included.

mod common;

use assert_cmd::Command;
use nalgebra::Matrix4;
use predicates::prelude::*;
use predicates::str::contains;
use std::time::{Duration, Instant};
use sweep_gpu::engine::{self, simd::CpuSimdBackend, MAX_STEPS_PER_REV};
use sweep_gpu::integrate::{step_floor, step_size_s, FloorReason, RK4_REAL_STABILITY_BOUND, STEPS_PER_LINEAR_PERIOD};
use sweep_gpu::limits::{LimitSource, MemoryLimit};
use sweep_gpu::model::{ContactLaw, Rotor, System};
use sweep_gpu::spec::{parse, SpecError};
use sweep_gpu::statics::equilibrium_under;

fn bin() -> Command {
    Command::cargo_bin("sweep-gpu").unwrap()
}

/// `sweep-gpu ARGS` under a virtual-memory cap of `mib` MiB (`ulimit -v`): an attempt to
/// allocate past it fails (and aborts the process) instead of swapping the machine.
fn capped(mib: u64, args: &str) -> std::process::Command {
    let exe = assert_cmd::cargo::cargo_bin("sweep-gpu");
    let mut c = std::process::Command::new("sh");
    c.arg("-c").arg(format!("ulimit -v {}; exec \"$0\" {args}", mib * 1024)).arg(exe);
    c
}

fn write(dir: &tempfile::TempDir, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.path().join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn a_grid_whose_point_count_overflows_is_refused_naming_the_axes() {
    // 2 laws × 2^23 × 2^23 × 2^18 points: 2^65, which wraps to 0 in unchecked arithmetic.
    let text = "[axes]\nspeed_rad_s = { from = 100, to = 200, steps = 8388608 }\n\
                clearance_um = { from = 1, to = 200, steps = 8388608 }\n\
                eccentricity_um = { from = 1, to = 200, steps = 262144 }\n";
    let t0 = Instant::now();
    let err = parse(text, "big.toml").unwrap_err();
    assert!(t0.elapsed() < Duration::from_secs(2), "refused before the ranges are expanded");
    let msg = err.to_string();
    assert!(matches!(err, SpecError::Input { .. }), "{msg}");
    assert!(msg.contains("`axes`") && msg.contains("more than 2^64") && msg.contains("50000000"), "{msg}");
    // Through the CLI, under a 1 GiB cap: exit 2, not an abort on an allocation.
    let dir = tempfile::tempdir().unwrap();
    let spec = write(&dir, "big.toml", text);
    let out = capped(1024, &format!("check {}", spec.display())).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    // Just over the limit, without overflow: also refused.
    let over = "[axes]\nspeed_rad_s = { from = 100, to = 200, steps = 5000 }\nclearance_um = { from = 1, to = 200, steps = 5001 }\n";
    let msg = parse(over, "over.toml").unwrap_err().to_string();
    assert!(msg.contains("= 50010000") && msg.contains("at most 50000000"), "{msg}");
}

#[test]
fn check_on_fifty_million_points_takes_seconds_and_little_memory() {
    // 2 laws × 500 × 100 × 100 × 5 = 5e7 points, the documented limit.
    let dir = tempfile::tempdir().unwrap();
    let spec = write(
        &dir,
        "huge.toml",
        "backend = \"cpu\"\n[axes]\nspeed_rad_s = { from = 100, to = 1000, steps = 500 }\n\
         clearance_um = { from = 1, to = 100, steps = 100 }\neccentricity_um = { from = 1, to = 50, steps = 100 }\n\
         mass_kg = [250, 400, 500, 750, 1000]\n",
    );
    let t0 = Instant::now();
    let out = capped(1024, &format!("check --memory-limit 1T {}", spec.display())).output().unwrap();
    let took = t0.elapsed();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}{}", stdout, String::from_utf8_lossy(&out.stderr));
    assert!(took < Duration::from_secs(30), "check took {took:?}");
    assert!(stdout.contains("= 50000000 rows"), "{stdout}");
    assert!(stdout.contains("sampled points"), "says the totals are estimated: {stdout}");
    // The plan it describes would need gigabytes: the estimate says so, and the default limit
    // of a small machine refuses it.
    assert!(stdout.contains("GiB"), "{stdout}");
    bin().args(["check", "--memory-limit", "2G"]).arg(&spec).assert().code(2).stderr(
        contains("`axes` = 50000000 points").and(contains("the plan alone needs")).and(contains("--memory-limit")),
    );
}

#[test]
fn a_sampled_check_estimates_what_the_exact_count_gives() {
    // Above the sampling threshold, the sampled totals of a plan whose every point has the
    // same floor must agree with the exact ones of a smaller plan scaled by the point count.
    let base = "backend = \"cpu\"\nlaws.enabled = [\"hertz\"]\n[integration]\nsteps_per_rev = 4096\n[axes]\nspeed_rad_s = 500\n";
    let small = common::spec(&format!("{base}clearance_um = {{ from = 1, to = 100, steps = 10 }}\n"));
    let large = common::spec(&format!("{base}clearance_um = {{ from = 1, to = 100, steps = 100000 }}\n"));
    let s = engine::schedule(&small);
    let a = sweep_gpu::check::plan_totals(&small, &s).unwrap();
    let b = sweep_gpu::check::plan_totals(&large, &s).unwrap();
    assert_eq!(a.sampled_points, None);
    assert!(b.sampled_points.is_some_and(|n| n < 100000), "{b:?}");
    assert_eq!(b.rows, 100000);
    assert_eq!((a.min_steps_per_rev, a.max_steps_per_rev), (4096, 4096));
    assert_eq!((b.min_steps_per_rev, b.max_steps_per_rev), (4096, 4096));
    assert_eq!(b.steps().0, a.steps().0 * 10000);
    assert_eq!(b.steps().1, a.steps().1 * 10000);
    // And the exact totals are those of the built plan.
    let lanes = engine::plan(&small);
    assert_eq!(a.steps(), engine::total_steps(&lanes, &s));
    assert_eq!(a.lanes, lanes.len() as u64);
}

#[test]
fn the_lazy_lanes_are_the_built_ones() {
    for mode in ["mode = \"independent\"", "mode = \"continuation\"\ndirection = \"both\""] {
        let spec = common::spec(&format!(
            "{mode}\nlaws.enabled = [\"hertz\", \"cubic\"]\n[axes]\nspeed_rad_s = [300, 500, 400]\n\
             clearance_um = [10, 20]\neccentricity_um = [5, 15, 25]\nmass_kg = [250, 500]\n"
        ));
        let built = spec.lanes();
        assert_eq!(engine::base_lanes(&spec), built.len());
        for (i, lane) in built.iter().enumerate() {
            assert_eq!(&engine::base_lane(&spec, i), lane, "{mode}: lane {i}");
        }
        let shape = engine::PlanShape::of(&spec).unwrap();
        let plan = engine::plan(&spec);
        assert_eq!(shape.lanes(), Some(plan.len() as u64));
        assert_eq!(shape.jobs(), Some(plan.iter().map(|l| l.jobs.len() as u64).sum()));
    }
}

#[test]
fn a_record_too_large_for_memory_is_refused_by_check_and_run_before_allocating() {
    let dir = tempfile::tempdir().unwrap();
    let spec = write(
        &dir,
        "rec.toml",
        "backend = \"cpu\"\n[axes]\nspeed_rad_s = 300\n[integration]\nrecord_revs = 1000000\nrecord_samples_per_rev = 1024\n",
    );
    for args in [
        format!("check --memory-limit 8G {}", spec.display()),
        format!("run --memory-limit 8G {} --out {}/o", spec.display(), dir.path().display()),
    ] {
        let out = capped(1024, &args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args}: {err}");
        assert!(err.contains("integration.record_revs") && err.contains("record_samples_per_rev"), "{err}");
        assert!(err.contains("over the memory limit 8.00 GiB (--memory-limit)"), "{err}");
    }
    assert!(!dir.path().join("o").exists(), "run refused before creating its directory");
    // The same spec with a shorter record fits and checks.
    let ok =
        write(&dir, "ok.toml", "backend = \"cpu\"\n[axes]\nspeed_rad_s = 300\n[integration]\nrecord_revs = 1000\n");
    bin().args(["check", "--memory-limit", "8G"]).arg(&ok).assert().success().stdout(contains("host memory"));
}

#[test]
fn the_memory_budget_is_named_and_bad_sizes_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let spec = write(&dir, "s.toml", "backend = \"cpu\"\n[axes]\nspeed_rad_s = 300\n");
    bin().args(["check", "--memory-limit", "1K"]).arg(&spec).assert().code(2).stderr(contains("--memory-limit"));
    for bad in ["12Q", "-3G", "0", "lots"] {
        bin()
            .arg("check")
            .arg(format!("--memory-limit={bad}"))
            .arg(&spec)
            .assert()
            .code(2)
            .stderr(contains("--memory-limit"));
    }
    let limit = MemoryLimit::available();
    assert!(limit.bytes > 0);
    if std::path::Path::new("/proc/meminfo").exists() {
        assert_ne!(limit.source, LimitSource::Fallback, "reads the available memory");
    }
    // Chunks shrink to fit a budget smaller than the default chunk budget.
    let spec = common::spec("backend = \"cpu\"\n[axes]\nspeed_rad_s = { from = 300, to = 600, steps = 64 }\n");
    let tight = MemoryLimit { bytes: 4 << 20, source: LimitSource::Flag };
    let e = sweep_gpu::limits::fit(&spec, &tight, sweep_gpu::limits::CHUNK_BUDGET_BYTES, 2).unwrap();
    assert!(e.total_bytes <= tight.bytes, "{e}");
    assert!(e.chunk_points < 128, "chunks cut to fit: {e}");
}

#[test]
fn trace_and_bench_arguments_are_bounded() {
    let t0 = Instant::now();
    let out = capped(1024, "trace --speed-rad-s 500 --transient-revs 0 --record-revs 1000000000").output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--record-revs"));
    assert!(t0.elapsed() < Duration::from_secs(10));
    bin()
        .args(["trace", "--speed-rad-s", "500", "--record-revs", "0"])
        .assert()
        .code(2)
        .stderr(contains("--record-revs"));
    // Within the revolution limit but over the samples kept per law.
    bin()
        .args(["trace", "--speed-rad-s", "500", "--transient-revs", "0", "--record-revs", "100000"])
        .assert()
        .code(2)
        .stderr(contains("samples per law"));
    bin()
        .args(["trace", "--speed-rad-s", "500", "--steps-per-rev", "4000000000"])
        .assert()
        .code(2)
        .stderr(contains("--steps-per-rev"));
    bin().args(["trace", "--speed-rad-s", "1e9"]).assert().code(2).stderr(contains("--speed-rad-s"));
    bin().args(["trace", "--speed-rad-s", "500", "--mass-kg", "inf"]).assert().code(2).stderr(contains("--mass-kg"));
    for args in [
        &["bench", "--instances", "0"][..],
        &["bench", "--instances", "99999999"],
        &["bench", "--revs", "1"],
        &["bench", "--revs", "1000000"],
        &["bench", "--steps-per-rev", "4"],
        &["bench", "--instances", "4000000", "--revs", "100000"],
    ] {
        bin().args(args).assert().code(2).stderr(contains(args[1]));
    }
}

/// The eigenvalues of the linearised first-order system `[[0, I], [−K/m, −(c/m) I]]`.
fn eigenvalues(system: &System, speed_rad_s: f64) -> Vec<nalgebra::Complex<f64>> {
    let r = &system.rotor;
    let load = r.mass_kg * (r.gravity_m_s2 + r.eccentricity_m * speed_rad_s * speed_rad_s);
    let k = equilibrium_under(system, 0.0, [0.0, load]).unwrap().stiffness_n_per_m;
    let (m, c) = (r.mass_kg, r.damping_n_s_per_m);
    #[rustfmt::skip]
    let a = Matrix4::new(
        0.0, 0.0, 1.0, 0.0,
        0.0, 0.0, 0.0, 1.0,
        -k[0][0] / m, -k[0][1] / m, -c / m, 0.0,
        -k[1][0] / m, -k[1][1] / m, 0.0, -c / m,
    );
    a.complex_eigenvalues().iter().copied().collect()
}

#[test]
fn the_step_floor_keeps_every_eigenvalue_of_the_linearised_system_inside_rk4s_region() {
    let accuracy = std::f64::consts::TAU / STEPS_PER_LINEAR_PERIOD;
    for law in [ContactLaw::PAPER_HERTZ, ContactLaw::PAPER_CUBIC] {
        for (mass, damping) in [(500.0, 5000.0), (500.0, 1e6), (500.0, 1e8), (50.0, 1e7), (1.0, 2e5), (2000.0, 0.0)] {
            for speed in [100.0, 300.0, 900.0] {
                let system = System {
                    rotor: Rotor { mass_kg: mass, damping_n_s_per_m: damping, ..Rotor::default() },
                    ..System::paper_default(law)
                };
                let floor = step_floor(&system, speed);
                let zeta = damping / (2.0 * mass);
                // Oscillatory eigenvalues and the slower root of each real pair (|μ| ≤ c/2m) are
                // held to 32 steps per period; the faster real root only to RK4's real-axis
                // stability.
                let bound = |z: &nalgebra::Complex<f64>| {
                    let real = z.im.abs() <= 1e-9 * z.norm();
                    if real && z.norm() > zeta * (1.0 + 1e-9) {
                        RK4_REAL_STABILITY_BOUND
                    } else {
                        accuracy
                    }
                };
                let worst = |steps: u32| {
                    let h = step_size_s(speed, steps);
                    eigenvalues(&system, speed).iter().map(|z| h * z.norm() / bound(z)).fold(0.0, f64::max)
                };
                let label = format!("{} m = {mass} c = {damping} ω = {speed}: {floor:?}", law.name());
                assert!(worst(floor.steps_per_rev) <= 1.0 + 1e-6, "{label}: |h μ| over its bound");
                // And it is not needlessly small: one step fewer breaks a bound.
                if floor.steps_per_rev > 1 {
                    assert!(worst(floor.steps_per_rev - 1) > 1.0 - 1e-6, "{label}: floor not tight");
                }
                if zeta >= 5e4 {
                    assert!(matches!(floor.reason, FloorReason::Damping { .. }), "{label}");
                }
            }
        }
    }
}

#[test]
fn the_floor_of_an_ordinary_rotor_is_the_undamped_rule_unchanged() {
    // Lightly damped (c/2m far below the natural frequency): 32 steps per fastest period.
    for law in [ContactLaw::PAPER_HERTZ, ContactLaw::PAPER_CUBIC] {
        let system = System::paper_default(law);
        for speed in [50.0, 300.0, 700.0, 2000.0] {
            let r = &system.rotor;
            let load = r.mass_kg * (r.gravity_m_s2 + r.eccentricity_m * speed * speed);
            let omega = equilibrium_under(&system, 0.0, [0.0, load]).unwrap().natural_freq_rad_s[1];
            let floor = step_floor(&system, speed);
            assert_eq!(floor.steps_per_rev, (STEPS_PER_LINEAR_PERIOD * omega / speed).ceil() as u32);
            assert!(matches!(floor.reason, FloorReason::Oscillation { .. }), "{floor:?}");
        }
    }
}

#[test]
fn a_heavily_damped_valid_rotor_integrates_instead_of_diverging() {
    // c = 1e8 N·s/m on 500 kg: c/m = 2e5/s, overdamped; the old floor (stiffness only) gave
    // |h μ| ≈ 40 and every point `diverged`.
    let spec = common::spec(
        "backend = \"cpu\"\n[rotor]\ndamping_n_s_per_m = 1e8\n[axes]\nspeed_rad_s = [300, 600]\n\
         [integration]\nsettle = \"fixed\"\ntransient_revs = 8\nrecord_revs = 16\nlyapunov = \"off\"\n",
    );
    let lanes = engine::plan(&spec);
    for j in lanes.iter().flat_map(|l| &l.jobs) {
        let floor = step_floor(&j.system, j.point.speed_rad_s);
        assert!(matches!(floor.reason, FloorReason::Damping { .. }), "{floor:?}");
        assert!(step_size_s(j.point.speed_rad_s, j.steps_per_rev) * 2e5 <= RK4_REAL_STABILITY_BOUND + 1e-9);
    }
    let results = common::run(&spec, &CpuSimdBackend::new());
    assert_eq!(results.len(), 4);
    for r in &results {
        assert_eq!(r.status(), "ok", "{:?}", r.failure);
        let amp = common::x_amp_um(r);
        // So much damping leaves almost no unbalance response (static deflection only).
        assert!(amp.is_finite() && amp < 1.0, "x half peak-to-peak {amp} µm");
    }
}

#[test]
fn a_floor_over_the_cap_is_refused_with_its_reason() {
    let dir = tempfile::tempdir().unwrap();
    let damped = write(
        &dir,
        "damped.toml",
        "backend = \"cpu\"\n[rotor]\ndamping_n_s_per_m = 1e8\n[axes]\nspeed_rad_s = [0.5, 300]\n",
    );
    for cmd in ["check", "run"] {
        bin()
            .arg(cmd)
            .arg(&damped)
            .args(["--memory-limit", "8G"])
            .assert()
            .code(2)
            .stderr(contains("axes.speed_rad_s").and(contains("0.5")).and(contains("damping")));
    }
    // The undamped floor at 0.5 rad/s is within the cap: the damping is what needs the steps.
    let light = System::paper_default(ContactLaw::PAPER_HERTZ);
    assert!(step_floor(&light, 0.5).steps_per_rev < MAX_STEPS_PER_REV);
    let slow = write(&dir, "slow.toml", "backend = \"cpu\"\n[axes]\nspeed_rad_s = [0.01, 300]\n");
    bin().arg("check").arg(&slow).assert().code(2).stderr(contains("fastest linearised period"));
}

/// The factor within which `check`'s output-size estimate must match a real run's tables.
const OUTPUT_ESTIMATE_FACTOR: f64 = 1.5;

#[test]
fn the_output_size_estimate_is_within_a_factor_of_a_real_runs_files() {
    let dir = tempfile::tempdir().unwrap();
    let base = "[axes]\nspeed_rad_s = [300, 700, 1100]\nclearance_um = [20, 40]\n\
                [integration]\ntransient_revs = 32\nrecord_revs = 32\n";
    let basins = "[laws]\nenabled = [\"hertz\"]\n[axes]\nspeed_rad_s = 300\n[initial]\nstates = [\"equilibrium\"]\n\
                  basin_x0_um = [-50, 50]\nbasin_y0_um = [-50, 0, 50]\n[integration]\ntransient_revs = 32\nrecord_revs = 32\n";
    let cases = [
        ("peaks", format!("{base}[output]\nfigures = false\n")),
        ("full", format!("{base}[output]\nfigures = false\nspectra = \"full\"\n")),
        ("basins", format!("{basins}[output]\nfigures = false\nspectra = \"peaks\"\nspectra_peaks = 3\n")),
    ];
    for (name, text) in cases {
        let path = write(&dir, &format!("{name}.toml"), &text);
        let out = dir.path().join(name);
        bin().args(["run", "--backend", "cpu", "--quiet", "--out"]).arg(&out).arg(&path).assert().success();
        let spec = parse(&text, "s.toml").unwrap();
        let sizes = sweep_gpu::outsize::estimate(&spec);
        let files: Vec<&str> = sizes.iter().map(|f| f.file).collect();
        let want: &[&str] = if name == "basins" {
            &["points.csv", "poincare.csv", "spectra.csv", "basins.csv"]
        } else {
            &["points.csv", "poincare.csv", "spectra.csv"]
        };
        assert_eq!(files, want, "{name}: the tables the run writes");
        // A small run writes both formats (`output.format = "auto"`).
        for f in &sizes {
            let twin = sweep_gpu::format::parquet_twin(f.file).unwrap();
            for (file, estimated) in [(f.file, f.csv_bytes), (twin, f.parquet_bytes)] {
                let real = std::fs::metadata(out.join(file)).unwrap().len() as f64;
                let ratio = estimated as f64 / real;
                assert!(
                    (1.0 / OUTPUT_ESTIMATE_FACTOR..=OUTPUT_ESTIMATE_FACTOR).contains(&ratio),
                    "{name}/{file}: estimated {estimated} bytes, written {real} (ratio {ratio:.2})"
                );
            }
        }
        // `check` prints the same estimate per file, without a warning at this size.
        let text = String::from_utf8(bin().arg("check").arg(&path).output().unwrap().stdout).unwrap();
        for f in &sizes {
            let line = format!(
                "{} {}, {} {} ({} rows)",
                f.file,
                sweep_gpu::limits::bytes_text(f.csv_bytes),
                sweep_gpu::format::parquet_twin(f.file).unwrap(),
                sweep_gpu::limits::bytes_text(f.parquet_bytes),
                f.rows
            );
            assert!(text.contains(&line), "{line} not in {text}");
        }
        assert!(!text.contains("warning"), "{text}");
    }
}

#[test]
fn check_warns_above_ten_gigabytes_naming_the_keys_that_shrink_it() {
    let dir = tempfile::tempdir().unwrap();
    // 200 × 300 × 2 laws = 120 000 points of 2048 full-spectrum rows each: about 12 GB of
    // CSV (and 2.5 GB of Parquet beside it).
    let text = "[axes]\nspeed_rad_s = { from = 100, to = 1200, steps = 200 }\n\
                clearance_um = { from = 5, to = 80, steps = 300 }\n[output]\nspectra = \"full\"\nformat = \"both\"\n";
    let path = write(&dir, "big.toml", text);
    let out = bin().arg("check").arg(&path).output().unwrap();
    assert_eq!(out.status.code(), Some(0), "a warning, not an error");
    let stdout = String::from_utf8(out.stdout).unwrap();
    let warning = stdout.lines().find(|l| l.starts_with("warning:")).unwrap_or_else(|| panic!("no warning: {stdout}"));
    for key in ["output.spectra", "output.spectra_peaks", "output.poincare", "integration.record_revs", "output.format"]
    {
        assert!(warning.contains(key), "{key} not named: {warning}");
    }
    assert!(warning.contains("largest is spectra.csv"), "{warning}");
    // The same grid with the default peaks is far below the threshold.
    // The same grid with the default peaks, or as Parquet alone (what `auto` writes for it), is
    // below the threshold.
    for (name, other) in [
        ("peaks", text.replace("spectra = \"full\"", "spectra = \"peaks\"")),
        ("auto", text.replace("format = \"both\"", "format = \"auto\"")),
    ] {
        let path = write(&dir, &format!("{name}.toml"), &other);
        let stdout = String::from_utf8(bin().arg("check").arg(&path).output().unwrap().stdout).unwrap();
        assert!(stdout.contains("estimated output size") && !stdout.contains("warning:"), "{name}: {stdout}");
    }
}
