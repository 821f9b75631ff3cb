//! The WGSL backend against the f64 CPU reference on steady-state observables and Lyapunov
//! exponents, and with and without compaction of done lanes (issue: GPU backend). Runs on any
//! adapter; on a machine without one the tests say they were skipped, unless
//! SWEEP_GPU_REQUIRE_ADAPTER=1 (CI) makes that a failure.

mod common;
use common::*;
use std::sync::OnceLock;
use sweep_gpu::engine::cpu::CpuBackend;
use sweep_gpu::engine::gpu::GpuBackend;
use sweep_gpu::engine::PointResult;
use sweep_gpu::gpu::context::test_context;
use sweep_gpu::gpu::Precision;
use sweep_gpu::observe::{AxisObservables, Motion};
use sweep_gpu::spec::Direction;

/// The shared adapter's backend in `precision`, or None (the test says it is skipped).
fn gpu(precision: Precision) -> Option<GpuBackend> {
    Some(GpuBackend::new(test_context(precision == Precision::F64)?, precision))
}

/// 256 points: both laws, 100–1200 rad/s (below the VC resonance to above the unbalance
/// resonance), four clearances, two masses. Some tori are approached slowly: 300 transient
/// revolutions leave 1e-3 of transient in a few points, where f32 and f64 then differ.
/// Fixed transients, so both backends record the same revolutions (a settle decision is a
/// threshold: a last-digit difference may move a record by a window, and a torus's
/// observables then differ by the window's coverage; `settle_decisions_agree` checks those).
const GRID: &str = r#"
[laws]
enabled = ["hertz", "cubic"]
[axes]
speed_rad_s = { from = 100, to = 1200, steps = 16 }
clearance_um = [10, 20, 40, 80]
mass_kg = [250, 1000]
[integration]
settle = "fixed"
transient_revs = 576
record_revs = 64
[output]
dir = "unused"
"#;

/// Worst relative differences of the observables one coordinate (means relative to
/// |mean| + half peak-to-peak, since a mean can sit at 0).
fn axis_error(a: &AxisObservables, b: &AxisObservables) -> f64 {
    let amp = b.half_peak_to_peak.unwrap();
    let r = |x: Option<f64>, y: Option<f64>, scale: f64| (x.unwrap() - y.unwrap()).abs() / scale;
    [
        r(a.half_peak_to_peak, b.half_peak_to_peak, amp),
        r(a.mean, b.mean, b.mean.unwrap().abs() + amp),
        r(a.amplitude_1x, b.amplitude_1x, b.amplitude_1x.unwrap()),
        r(a.peak.map(|p| p.amplitude), b.peak.map(|p| p.amplitude), b.peak.unwrap().amplitude),
    ]
    .into_iter()
    .fold(0.0, f64::max)
}

/// Whether a point has a steady state on both backends: labelled neither chaotic, undetermined
/// nor unsettled. An unsettled point at these settings is one whose running λ1 was positive
/// after 256 revolutions (a chaotic transient, or chaos): the 1e-16 differences of the two
/// backends' round-off grow there into different records (MODEL.md §6).
fn steady(g: &PointResult, c: &PointResult) -> bool {
    let unclear = |m: Motion| matches!(m, Motion::Chaotic | Motion::Undetermined | Motion::Unsettled);
    matches!((g.steady, c.steady), (Some(gs), Some(cs)) if !unclear(gs.motion) && !unclear(cs.motion))
}

/// Compares GPU with CPU results, skipping points without a steady state ([`steady`]) and the
/// `sensitive` ones; returns (worst error, points compared, points skipped).
fn compare(gpu: &[PointResult], cpu: &[PointResult], sensitive: &[bool]) -> (f64, usize, usize) {
    assert_eq!(gpu.len(), cpu.len());
    let (mut worst, mut n, mut skipped) = (0.0f64, 0, 0);
    for ((g, c), &sens) in gpu.iter().zip(cpu).zip(sensitive) {
        assert_eq!(g.job.point, c.job.point);
        assert_eq!(g.failure, c.failure, "failure flags differ at {:?}", c.job.point);
        let (Some(gs), Some(cs)) = (g.steady, c.steady) else { continue };
        if !steady(g, c) || sens {
            skipped += 1;
            continue;
        }
        worst = worst.max(axis_error(&gs.x, &cs.x).max(axis_error(&gs.y, &cs.y)));
        n += 1;
    }
    (worst, n, skipped)
}

/// λ1 of the points [`compare`] compares: (worst |Δλ1| in units of the CPU's standard error,
/// points within 1e-9 (relative, or 1e-9/s absolute), points compared).
fn lyapunov_agreement(gpu: &[PointResult], cpu: &[PointResult], sensitive: &[bool]) -> (f64, usize, usize) {
    let (mut worst, mut exact, mut n) = (0.0f64, 0, 0);
    for ((g, c), &sens) in gpu.iter().zip(cpu).zip(sensitive) {
        if !steady(g, c) || sens {
            continue;
        }
        let lambda = |r: &PointResult| r.lyapunov.as_ref().and_then(|e| e.largest()).expect("λ1 on both backends");
        let ((gl, _), (cl, cs)) = (lambda(g), lambda(c));
        worst = worst.max((gl - cl).abs() / cs);
        exact += ((gl - cl).abs() <= 1e-9 * cl.abs().max(1.0)) as usize;
        n += 1;
    }
    (worst, exact, n)
}

/// The CPU reference of `spec`, and for each point whether its observables move by more than
/// 1e-4 when gravity is changed by 1e-7 of itself (f32 round-off size): those points amplify
/// f32 round-off towards the tolerance (near-chaotic, or a free phase on a torus) and are not
/// compared.
fn reference(spec: &sweep_gpu::spec::Spec) -> (Vec<PointResult>, Vec<bool>) {
    if spec.n_points() == 256 {
        static GRID_REFERENCE: OnceLock<(Vec<PointResult>, Vec<bool>)> = OnceLock::new();
        return GRID_REFERENCE.get_or_init(|| sensitivity(spec)).clone();
    }
    sensitivity(spec)
}

fn sensitivity(spec: &sweep_gpu::spec::Spec) -> (Vec<PointResult>, Vec<bool>) {
    let base = run(spec, &CpuBackend);
    let mut nudged = spec.clone();
    nudged.gravity_m_s2 *= 1.0 + 1e-7;
    let probe = run(&nudged, &CpuBackend);
    let sensitive = base
        .iter()
        .zip(&probe)
        .map(|(a, b)| match (a.steady, b.steady) {
            (Some(x), Some(y)) => axis_error(&y.x, &x.x).max(axis_error(&y.y, &x.y)) > 1e-4,
            _ => true,
        })
        .collect();
    (base, sensitive)
}

#[test]
fn f32_kernel_matches_the_f64_reference_on_256_points() {
    let Some(g) = gpu(Precision::F32) else { return };
    let spec = spec(GRID);
    assert_eq!(spec.n_points(), 256);
    let (cpu, sensitive) = reference(&spec);
    let gpu = run(&spec, &g);
    let (worst, n, skipped) = compare(&gpu, &cpu, &sensitive);
    let (lw, _, _) = lyapunov_agreement(&gpu, &cpu, &sensitive);
    eprintln!(
        "f32 GPU vs f64 CPU: worst relative difference {worst:.2e} over {n} points; {skipped} excluded \
         (chaotic/undetermined/unsettled, or sensitive to a 1e-7 change of g: {} of 256); \
         worst |Δλ1| {lw:.3} CPU standard errors",
        sensitive.iter().filter(|s| **s).count()
    );
    assert!(n >= 160, "too few comparable points: {n}");
    assert!(worst < 1e-3, "worst {worst:.3e}");
    // The f32 λ1 is the f64 one within its standard error (measured: 0.6 of it at worst).
    assert!(lw < 1.0, "f32 λ1 off by {lw:.3} standard errors");
}

#[test]
fn f64_kernel_matches_the_f64_reference_to_1e_9() {
    let Some(g) = gpu(Precision::F64) else { return };
    let spec = spec(GRID);
    let (cpu, _) = reference(&spec);
    let gpu = run(&spec, &g);
    let all = vec![false; cpu.len()];
    let (worst, n, skipped) = compare(&gpu, &cpu, &all);
    let (lw, exact, ln) = lyapunov_agreement(&gpu, &cpu, &all);
    eprintln!(
        "f64 GPU vs f64 CPU: worst relative difference {worst:.2e} over {n} points; {skipped} \
         chaotic/undetermined/unsettled excluded; λ1 within 1e-9 at {exact} of {ln}, worst |Δλ1| {lw:.2e} CPU standard errors"
    );
    assert!(n >= 180, "too few comparable points: {n}");
    assert!(worst < 1e-9, "worst {worst:.3e}");
    for (g, c) in gpu.iter().zip(&cpu).filter(|(g, c)| steady(g, c)) {
        assert_eq!(g.settle_revs, c.settle_revs, "the settler decided alike at {:?}", c.job.point);
    }
    // λ1 to 1e-9 wherever the tangent direction remembers no chaotic transient: on a torus whose
    // exponents are degenerate (λ1 = λ2 = −c/2m) the direction does not converge, so one that a
    // chaotic transient scattered differently on the two backends stays different (measured: 6
    // of 189 points, up to 1.3e-4 relative). Everywhere within a small part of the CPU's error
    // (measured: 4e-4 of it with 64-revolution windows, 3.3e-2 with 32).
    assert!(exact as f64 >= 0.95 * ln as f64, "λ1 within 1e-9 at only {exact} of {ln} points");
    assert!(lw < 0.1, "λ1 off by {lw:.2e} standard errors");
}

#[test]
fn continuation_on_the_gpu_reproduces_both_branches_and_the_jump() {
    let Some(g) = gpu(Precision::F32) else { return };
    let spec = spec(
        r#"
mode = "continuation"
[laws]
enabled = ["hertz", "cubic"]
[axes]
speed_rad_s = { from = 300, to = 850, steps = 12 }
[integration]
settle = "fixed"
transient_revs = 320
settle_revs = 96
record_revs = 32
[output]
dir = "unused"
"#,
    );
    let (gr, cr) = (run(&spec, &g), run(&spec, &CpuBackend));
    let mut jumps = 0;
    for (a, b) in gr.iter().zip(&cr) {
        assert_eq!((a.direction, a.job.point), (b.direction, b.job.point));
        let (ga, ca) = (x_amp_um(a), x_amp_um(b));
        assert!(rel(ga, ca) < 1e-3, "{:?} {} rad/s: gpu {ga} µm, cpu {ca} µm", b.direction, b.job.point.speed_rad_s);
        if b.direction == Direction::Up {
            let down = cr.iter().find(|d| d.direction == Direction::Down && d.job.point == b.job.point).unwrap();
            if ca / x_amp_um(down) > 3.0 {
                jumps += 1;
            }
        }
    }
    assert!(jumps >= 4, "the hysteresis window is there on both backends ({jumps} speeds)");
}

#[test]
fn a_long_f32_run_still_agrees() {
    let Some(g) = gpu(Precision::F32) else { return };
    let spec = spec(
        r#"
[laws]
enabled = ["hertz", "cubic"]
[axes]
speed_rad_s = [250, 450, 900]
[integration]
settle = "fixed"
transient_revs = 2432
record_revs = 64
[output]
dir = "unused"
"#,
    );
    let (cpu, sensitive) = reference(&spec);
    let (worst, n, _) = compare(&run(&spec, &g), &cpu, &sensitive);
    eprintln!("2464-revolution f32 run: worst relative difference {worst:.2e} over {n} points");
    assert!(n >= 3 && worst < 1e-3, "worst {worst:.3e} over {n}");
}

#[test]
fn settle_decisions_agree() {
    // Detected settling on both backends (f64 kernel): the same points settle, most after the
    // same number of windows, and their λ1 agree within the CPU's standard error.
    let Some(g) = gpu(Precision::F64) else { return };
    let spec = spec(
        r#"
[laws]
enabled = ["hertz", "cubic"]
[axes]
speed_rad_s = { from = 200, to = 900, steps = 8 }
[integration]
transient_revs = 64
record_revs = 32
[output]
dir = "unused"
"#,
    );
    let (gr, cr) = (run(&spec, &g), run(&spec, &CpuBackend));
    let same = gr.iter().zip(&cr).filter(|(a, b)| a.settle_revs == b.settle_revs).count();
    assert!(same * 10 >= cr.len() * 8, "{same} of {} settle after the same revolutions", cr.len());
    for (a, b) in gr.iter().zip(&cr).filter(|(a, b)| a.settle_revs == b.settle_revs) {
        let (la, lb) =
            (a.lyapunov.as_ref().unwrap().largest().unwrap(), b.lyapunov.as_ref().unwrap().largest().unwrap());
        assert!((la.0 - lb.0).abs() <= lb.1.max(1e-6), "λ1 gpu {la:?} cpu {lb:?}");
    }
}

#[test]
fn a_batch_split_into_sub_batches_gives_the_same_answers() {
    let Some(mut g) = gpu(Precision::F32) else { return };
    let spec = spec(
        r#"
[laws]
enabled = ["hertz", "cubic"]
[axes]
speed_rad_s = { from = 200, to = 900, steps = 15 }
[integration]
transient_revs = 40
record_revs = 16
[output]
dir = "unused"
"#,
    );
    let whole = run(&spec, &g);
    g.max_lanes_per_sub_batch = Some(7);
    let split = run(&spec, &g);
    assert_eq!(whole, split);
}

#[test]
fn f64_kernel_gives_the_cpu_lyapunov_spectrum() {
    let Some(g) = gpu(Precision::F64) else { return };
    // Tori of both laws reached without a chaotic transient.
    let spec = spec(
        r#"
[laws]
enabled = ["hertz", "cubic"]
[axes]
speed_rad_s = [200, 350, 500]
[integration]
transient_revs = 128
record_revs = 64
lyapunov = "spectrum"
[output]
dir = "unused"
"#,
    );
    let (gr, cr) = (run(&spec, &g), run(&spec, &CpuBackend));
    let mut worst = 0.0f64;
    for (a, b) in gr.iter().zip(&cr) {
        assert_eq!(a.settle_revs, b.settle_revs, "{:?}", b.job.point);
        assert!(b.settled(), "{:?} settles", b.job.point);
        let (ga, ca) = (a.lyapunov.as_ref().unwrap(), b.lyapunov.as_ref().unwrap());
        assert_eq!(ca.exponents_per_s.len(), 4);
        let pairs =
            ga.exponents_per_s.iter().zip(&ca.exponents_per_s).chain(ga.stderr_per_s.iter().zip(&ca.stderr_per_s));
        for (x, y) in pairs {
            // Relative, or 1e-9/s absolute.
            let d = (x - y).abs() / y.abs().max(1.0);
            assert!(d < 1e-9, "{:?}: {x} vs {y}", b.job.point);
            worst = worst.max(d);
        }
        // Liouville: the four sum to −2c/m = −20/s (up to the RK4 map's error, MODEL.md §7).
        let sum: f64 = ga.exponents_per_s.iter().sum();
        assert!((sum + 20.0).abs() < 0.05, "{:?}: sum {sum}", b.job.point);
        eprintln!(
            "{} {} rad/s: λ = {:.4?} /s, sum {sum:.5}",
            b.job.system.law.name(),
            b.job.point.speed_rad_s,
            ca.exponents_per_s
        );
    }
    eprintln!("f64 GPU vs CPU spectrum: worst relative difference {worst:.1e} over {} points", cr.len());
}

/// Runs `spec` on `g` with and without compaction: the results, and the lane-windows each run
/// dispatched.
fn with_and_without_compaction(spec: &sweep_gpu::spec::Spec, g: &mut GpuBackend) -> [(Vec<PointResult>, u64); 2] {
    [true, false].map(|compact| {
        g.compact = compact;
        let before = g.lane_windows.load(std::sync::atomic::Ordering::Relaxed);
        let r = run(spec, g);
        (r, g.lane_windows.load(std::sync::atomic::Ordering::Relaxed) - before)
    })
}

#[test]
fn dropping_done_lanes_changes_nothing_but_the_work() {
    let Some(mut g) = gpu(Precision::F32) else { return };
    // Independent points settle after 128 to 512 revolutions (windows of 32), and both
    // continuation branches of both laws take their own time at each speed.
    let independent = spec(
        r#"
[laws]
enabled = ["hertz", "cubic"]
[axes]
speed_rad_s = { from = 300, to = 1000, steps = 8 }
[integration]
transient_revs = 128
max_transient_revs = 512
record_revs = 32
[output]
dir = "unused"
"#,
    );
    let continuation = spec(
        r#"
mode = "continuation"
[laws]
enabled = ["hertz", "cubic"]
[axes]
speed_rad_s = { from = 400, to = 700, steps = 4 }
[integration]
transient_revs = 128
settle_revs = 64
max_transient_revs = 512
record_revs = 32
[output]
dir = "unused"
"#,
    );
    for (name, spec) in [("independent", independent), ("continuation", continuation)] {
        let [(packed, packed_work), (idle, idle_work)] = with_and_without_compaction(&spec, &mut g);
        let mut ends: Vec<u32> = packed.iter().map(|r| r.settle_revs).collect();
        ends.sort();
        ends.dedup();
        eprintln!(
            "{name}: {} points, settle revolutions {ends:?}; {packed_work} lane-windows with compaction, {idle_work} without",
            packed.len()
        );
        assert!(ends.len() >= 3, "{name}: the points finish at different windows");
        assert_eq!(packed, idle, "{name}: compaction changed a result");
        assert!(packed_work < idle_work, "{name}: compaction saved nothing");
    }
}

#[test]
fn both_kernels_give_the_cpu_verdicts_on_the_72_point_fixture() {
    // Detected settling, λ1 and its extension as the main job runs them: the verdict of a
    // point (docs/model.md §8) rests on thresholds, so a last-digit difference may flip one
    // near a boundary; at least 98 % must agree (71 of 72).
    let spec = sweep_gpu::spec::load(std::path::Path::new("tests/fixtures/quick72.toml")).unwrap();
    let cpu = run(&spec, &CpuBackend);
    let verdicts = |r: &[PointResult]| r.iter().map(sweep_gpu::verdict::of).collect::<Vec<_>>();
    let reference = verdicts(&cpu);
    assert!(reference.iter().any(|v| v.0 == sweep_gpu::verdict::Verdict::Chaotic), "{reference:?}");
    for precision in [Precision::F64, Precision::F32] {
        let Some(g) = gpu(precision) else { continue };
        let got = verdicts(&run(&spec, &g));
        let same = got.iter().zip(&reference).filter(|(a, b)| a.0 == b.0).count();
        let differ: Vec<_> = got
            .iter()
            .zip(&reference)
            .zip(&cpu)
            .filter(|((a, b), _)| a.0 != b.0)
            .map(|((a, b), c)| (c.job.point.speed_rad_s, c.job.point.clearance_um, a.1, b.1))
            .collect();
        assert!(same * 100 >= 98 * reference.len(), "{precision:?}: {same} of {} agree: {differ:?}", reference.len());
    }
}

/// `precision = "auto"` through the binary: the f64 kernel on an adapter with SHADER_F64
/// (llvmpipe here), recorded in the manifest with the choice; `precision = "f64"` under
/// `backend = "auto"` with only a software adapter runs on the f64 CPU path and says why.
/// (Adapters without SHADER_F64 are tried in `engine::select`'s tests, mocked.)
#[test]
fn precision_auto_takes_f64_where_the_adapter_has_it_and_the_manifest_says_so() {
    let Some(c) = test_context(true) else { return };
    let tmp = tempfile::tempdir().unwrap();
    let spec = tmp.path().join("p.toml");
    std::fs::write(
        &spec,
        "name = \"p\"\nprecision = \"auto\"\n[laws]\nenabled = [\"hertz\"]\n[axes]\nspeed_rad_s = [400, 800]\n\
         [integration]\nsteps_per_rev = 128\ntransient_revs = 16\nrecord_revs = 16\n[output]\nfigures = false\n",
    )
    .unwrap();
    let run = |out: &str, backend: &str| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_sweep-gpu"))
            .args(["run", "-q", "--backend", backend, "--out"])
            .arg(tmp.path().join(out))
            .arg(&spec)
            .env_remove("WGPU_ADAPTER_NAME")
            .env_remove("SWEEP_GPU_ADAPTER")
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        (manifest(&tmp.path().join(out)), String::from_utf8_lossy(&o.stderr).into_owned())
    };
    let (m, stderr) = run("gpu", "gpu");
    assert_eq!(m["precision"], "f64", "{}", m["backend"]);
    assert_eq!(m["spec"]["precision"], "auto");
    assert!(m["backend"].as_str().unwrap().ends_with("f64 kernel)"), "{}", m["backend"]);
    let note = format!("adapter: {}, precision f64", c.summary.name);
    assert!(m["notes"].as_array().unwrap().iter().any(|n| n == &note), "{}", m["notes"]);
    assert!(!stderr.contains("warning"), "no fallback, no warning: {stderr}");
    // A power law has no f64 kernel: auto takes f32 and says so on stderr despite `-q`.
    let text = std::fs::read_to_string(&spec).unwrap();
    let power = "enabled = [\"hertz\", \"power\"]\npower_k_n_per_m_pow_n = 3.3e9\npower_exponent = 1.4";
    std::fs::write(&spec, text.replace("enabled = [\"hertz\"]", power)).unwrap();
    let (m, stderr) = run("power", "gpu");
    assert_eq!(m["precision"], "f32");
    let warning = "precision \"auto\": f32, since law `power` has no f64 kernel";
    assert!(stderr.contains(&format!("warning: {warning}")), "{stderr}");
    assert!(m["notes"].as_array().unwrap().iter().any(|n| n.as_str().unwrap().starts_with(warning)), "{}", m["notes"]);
    std::fs::write(&spec, text).unwrap();
    if c.summary.device_type == "Cpu" {
        std::fs::write(&spec, std::fs::read_to_string(&spec).unwrap().replace("\"auto\"", "\"f64\"")).unwrap();
        let (m, _) = run("auto", "auto");
        assert_eq!(m["precision"], "f64");
        assert!(m["backend"].as_str().unwrap().starts_with("cpu"), "{}", m["backend"]);
        let why = m["notes"][0].as_str().unwrap();
        assert!(why.starts_with("auto: using the CPU") && why.contains(&c.summary.name), "{why}");
    }
}
