//! The WGSL backend against the f64 CPU reference on steady-state observables (issue: GPU
//! backend). Runs on any adapter; on a machine without one the tests say they were skipped,
//! unless SWEEP_GPU_REQUIRE_ADAPTER=1 (CI) makes that a failure.

mod common;
use common::*;
use std::sync::{Arc, OnceLock};
use sweep_gpu::engine::cpu::CpuBackend;
use sweep_gpu::engine::gpu::GpuBackend;
use sweep_gpu::engine::PointResult;
use sweep_gpu::gpu::{GpuContext, Precision};
use sweep_gpu::observe::{AxisObservables, Motion};
use sweep_gpu::spec::Direction;

fn ctx() -> Option<Arc<GpuContext>> {
    static CTX: OnceLock<Result<Arc<GpuContext>, String>> = OnceLock::new();
    match CTX.get_or_init(|| GpuContext::from_env().map(Arc::new).map_err(|e| e.to_string())) {
        Ok(c) => Some(c.clone()),
        Err(e) if std::env::var("SWEEP_GPU_REQUIRE_ADAPTER").as_deref() == Ok("1") => {
            panic!("SWEEP_GPU_REQUIRE_ADAPTER=1 but no GPU adapter: {e}")
        }
        Err(e) => {
            eprintln!("GPU test skipped: no adapter ({e})");
            None
        }
    }
}

fn gpu(precision: Precision) -> Option<GpuBackend> {
    let c = ctx()?;
    if precision == Precision::F64 && !c.has_f64() {
        eprintln!("f64 GPU test skipped: {} lacks SHADER_F64", c.summary.name);
        return None;
    }
    Some(GpuBackend::new(c, precision))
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

/// Compares GPU with CPU results, skipping points labelled chaotic or undetermined and the
/// `sensitive` ones; returns (worst error, points compared, points skipped).
fn compare(gpu: &[PointResult], cpu: &[PointResult], sensitive: &[bool]) -> (f64, usize, usize) {
    assert_eq!(gpu.len(), cpu.len());
    let (mut worst, mut n, mut skipped) = (0.0f64, 0, 0);
    for ((g, c), &sens) in gpu.iter().zip(cpu).zip(sensitive) {
        assert_eq!(g.job.point, c.job.point);
        assert_eq!(g.failure, c.failure, "failure flags differ at {:?}", c.job.point);
        let (Some(gs), Some(cs)) = (g.steady, c.steady) else { continue };
        let unclear = |m: Motion| matches!(m, Motion::Chaotic | Motion::Undetermined);
        if unclear(cs.motion) || unclear(gs.motion) || sens {
            skipped += 1;
            continue;
        }
        worst = worst.max(axis_error(&gs.x, &cs.x).max(axis_error(&gs.y, &cs.y)));
        n += 1;
    }
    (worst, n, skipped)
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
    let (worst, n, skipped) = compare(&run(&spec, &g), &cpu, &sensitive);
    eprintln!(
        "f32 GPU vs f64 CPU: worst relative difference {worst:.2e} over {n} points; {skipped} excluded \
         (chaotic/undetermined, or sensitive to a 1e-7 change of g: {} of 256)",
        sensitive.iter().filter(|s| **s).count()
    );
    assert!(n >= 160, "too few comparable points: {n}");
    assert!(worst < 1e-3, "worst {worst:.3e}");
}

#[test]
fn f64_kernel_matches_the_f64_reference_to_1e_9() {
    let Some(g) = gpu(Precision::F64) else { return };
    let spec = spec(GRID);
    let (cpu, _) = reference(&spec);
    let (worst, n, skipped) = compare(&run(&spec, &g), &cpu, &vec![false; cpu.len()]);
    eprintln!(
        "f64 GPU vs f64 CPU: worst relative difference {worst:.2e} over {n} points; {skipped} chaotic/undetermined excluded"
    );
    assert!(worst < 1e-9, "worst {worst:.3e}");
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
