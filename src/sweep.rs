//! The `run` and `check` jobs: spec → plan → backend → observables → files and figures.

use crate::engine::{self, gpu::GpuBackend, simd::CpuSimdBackend, Backend};
use crate::error::InputError;
use crate::gpu::batch::memory_plan;
use crate::gpu::{measure_throughput_with, AdapterChoice, BatchConfig, GpuContext};
use crate::lyapunov::LyapunovMode;
use crate::model::ContactLaw;
use crate::output::ensure_dir;
use crate::results::{Manifest, TableWriter};
use crate::spec::Spec;
use crate::spec::{BackendChoice, Precision};
use anyhow::Result;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::fmt::Write as _;
use std::sync::Arc;
use std::time::Instant;

/// Cost model of `check`: RK4 steps·instances/s per core of the scalar f64 path (continuation
/// and power-law lanes) and of the vectorised path (independent Hertz/cubic points), 8-ball
/// rotor, measured with `sweep-gpu bench` (BENCHMARKS.md compares it with measured runs).
pub const CPU_SCALAR_STEPS_PER_S_PER_CORE: f64 = 7.5e6;
pub const CPU_SIMD_STEPS_PER_S_PER_CORE: f64 = 4.5e7;
/// Host time per point for spectra, labels and CSV rows, s per core (any backend).
pub const SUMMARY_S_PER_POINT_PER_CORE: f64 = 1.1e-4;

/// Cost of an RK4 step carrying the tangent vectors of `mode`, relative to a plain step, on the
/// vectorised CPU path (measured with `sweep-gpu bench`, BENCHMARKS.md).
pub fn lyapunov_cost_factor(mode: LyapunovMode) -> f64 {
    match mode {
        LyapunovMode::Off => 1.0,
        LyapunovMode::Largest => LYAP_LARGEST_COST,
        LyapunovMode::Spectrum => LYAP_SPECTRUM_COST,
    }
}
const LYAP_LARGEST_COST: f64 = 1.5;
const LYAP_SPECTRUM_COST: f64 = 2.3;

/// Estimated CPU wall time of a plan, s, if every point settles at its minimum and if every
/// point runs to the cap: vectorised and scalar lanes at their rates, with no more cores busy
/// than there are lanes of each kind.
pub fn cpu_seconds(lanes: &[engine::Lane], schedule: &engine::Schedule, cores: usize) -> (f64, f64) {
    // (steps at least, at most, lanes) of the vectorised and of the scalar lanes.
    let (mut simd, mut scalar) = ((0u64, 0u64, 0usize), (0u64, 0u64, 0usize));
    for l in lanes {
        let kind = if CpuSimdBackend::vectorises(l) { &mut simd } else { &mut scalar };
        let (lo, hi) = engine::lane_steps(l, schedule);
        kind.0 += lo;
        kind.1 += hi;
        kind.2 += 1;
    }
    let f = lyapunov_cost_factor(schedule.lyapunov);
    let t = |steps: u64, n: usize, rate: f64| f * steps as f64 / (rate * cores.min(n).max(1) as f64);
    let summary = summary_seconds(lanes, cores);
    (
        t(simd.0, simd.2, CPU_SIMD_STEPS_PER_S_PER_CORE)
            + t(scalar.0, scalar.2, CPU_SCALAR_STEPS_PER_S_PER_CORE)
            + summary,
        t(simd.1, simd.2, CPU_SIMD_STEPS_PER_S_PER_CORE)
            + t(scalar.1, scalar.2, CPU_SCALAR_STEPS_PER_S_PER_CORE)
            + summary,
    )
}

/// Host time to summarise and write every point of a plan, s.
pub fn summary_seconds(lanes: &[engine::Lane], cores: usize) -> f64 {
    let points: usize = lanes.iter().map(|l| l.jobs.len()).sum();
    points as f64 * SUMMARY_S_PER_POINT_PER_CORE / cores.max(1) as f64
}

/// Bytes written per `points.csv` row, per Poincaré sample and per spectrum line (estimates).
const POINT_ROW_BYTES: u64 = 400;
const POINCARE_ROW_BYTES: u64 = 110;
const SPECTRUM_ROW_BYTES: u64 = 40;

/// The backend a spec asks for, and notes on how it was chosen.
///
/// `auto` takes a hardware GPU adapter (discrete, integrated or virtual) when one is usable
/// for the spec's precision and laws, else the CPU; a software adapter such as llvmpipe is
/// used only when named (`--backend gpu`, or `WGPU_ADAPTER_NAME`), since the CPU path is as
/// fast there. `gpu` with no usable adapter is an input error (exit code 2).
pub fn select_backend(spec: &Spec) -> Result<(Box<dyn Backend>, Vec<String>)> {
    let mut notes = Vec::new();
    if spec.backend == BackendChoice::Cpu {
        return Ok((Box::new(CpuSimdBackend::new()), notes));
    }
    let choice = AdapterChoice { require_f64: spec.precision == Precision::F64, ..AdapterChoice::from_env() };
    let refusal = |why: String| -> Result<(Box<dyn Backend>, Vec<String>)> {
        match spec.backend {
            BackendChoice::Gpu => Err(InputError::new(
                "backend",
                "\"gpu\"",
                format!("needs a usable GPU adapter: {why}; use \"cpu\" or \"auto\""),
            )
            .into()),
            _ => Ok((Box::new(CpuSimdBackend::new()), vec![format!("auto: using the CPU ({why})")])),
        }
    };
    if spec.precision == Precision::F64 && spec.laws.iter().any(|l| matches!(l.law, ContactLaw::Power { .. })) {
        return refusal("the f64 kernel has no pow for the power law; use precision = \"f32\"".into());
    }
    let ctx = match GpuContext::new(&choice) {
        Ok(c) => c,
        Err(e) => return refusal(format!("no usable GPU adapter: {e}")),
    };
    if spec.backend == BackendChoice::Auto && ctx.summary.device_type == "Cpu" && choice.name_contains.is_none() {
        return refusal(format!("only the software adapter `{}` was found", ctx.summary.name));
    }
    notes.push(format!("adapter: {}", ctx.summary.name));
    Ok((Box::new(GpuBackend::new(Arc::new(ctx), spec.precision)), notes))
}

/// Host memory the raw records and results of one chunk of lanes may take, bytes: a sweep of
/// any size runs chunk by chunk, each written out before the next starts.
pub const CHUNK_BUDGET_BYTES: u64 = 4 << 30;

/// Host bytes one point holds between integration and writing (records, strobe, spectra).
fn bytes_per_point(spec: &Spec) -> u64 {
    let it = &spec.integration;
    let (revs, s) = (it.record_revs as u64, it.record_samples_per_rev as u64);
    let spectra = if spec.output.spectra { revs * s * 16 } else { 0 };
    revs * (2 * s * 8 + 2 * 32) + spectra + 1024
}

/// Runs a sweep and writes its files; returns a one-paragraph summary.
pub fn run(spec: &Spec, quiet: bool) -> Result<String> {
    run_chunked(spec, quiet, CHUNK_BUDGET_BYTES)
}

/// [`run`] with a chosen host-memory budget per chunk of lanes, bytes.
pub fn run_chunked(spec: &Spec, quiet: bool, chunk_budget_bytes: u64) -> Result<String> {
    let (backend, notes) = select_backend(spec)?;
    run_on(spec, backend, notes, quiet, chunk_budget_bytes)
}

/// Runs `spec` on `backend` (chosen by [`select_backend`], or given by a test).
pub fn run_on(
    spec: &Spec,
    mut backend: Box<dyn Backend>,
    mut notes: Vec<String>,
    quiet: bool,
    chunk_budget_bytes: u64,
) -> Result<String> {
    let started = Instant::now();
    let lanes = engine::plan(spec);
    engine::validate_plan(&lanes)?;
    let schedule = engine::schedule(spec);
    let n_jobs: u64 = lanes.iter().map(|l| l.jobs.len() as u64).sum();
    if !quiet {
        for n in &notes {
            eprintln!("note: {n}");
        }
        eprintln!("sweep `{}`: {n_jobs} points on {}", spec.name, backend.describe());
    }
    let bar = ProgressBar::with_draw_target(
        Some(n_jobs),
        if quiet { ProgressDrawTarget::hidden() } else { ProgressDrawTarget::stderr() },
    );
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} points  {elapsed_precise} elapsed, ETA {eta}")
            .expect("static template"),
    );
    let dir = &spec.output.dir;
    ensure_dir(dir)?;
    let mut tables = TableWriter::create(dir, spec)?;
    let mut manifest = Manifest::new(spec, backend.describe());
    let jobs_per_lane = lanes.first().map_or(1, |l| l.jobs.len()) as u64;
    let lanes_per_chunk = (chunk_budget_bytes / (bytes_per_point(spec) * jobs_per_lane)).max(1) as usize;
    let mut fell_back = false;
    let mut integration_s = 0.0;
    for chunk in lanes.chunks(lanes_per_chunk) {
        let t0 = Instant::now();
        let done = bar.position();
        let raws = match backend.run(chunk, &schedule, &|n| bar.inc(n)) {
            Ok(r) => r,
            // Under `auto` a GPU fault (validation, out of memory, lost device) does not lose
            // the sweep: the CPU integrates this chunk and the rest; the manifest says so.
            Err(e) if spec.backend == BackendChoice::Auto && !fell_back => {
                fell_back = true;
                let note =
                    format!("GPU run failed ({e:#}); the CPU integrated the points from row {} on", manifest.rows);
                eprintln!("warning: {note}");
                notes.push(note);
                backend = Box::new(CpuSimdBackend::new());
                manifest.backend = format!("{} then {}", manifest.backend, backend.describe());
                bar.set_position(done);
                backend.run(chunk, &schedule, &|n| bar.inc(n))?
            }
            Err(e) => return Err(e),
        };
        integration_s += t0.elapsed().as_secs_f64();
        let results = engine::summarize(chunk, raws, &schedule, spec.output.spectra)?;
        tables.write(&results)?;
        manifest.add(&results);
    }
    bar.finish_and_clear();
    let mut files = tables.commit()?;
    manifest.notes.append(&mut notes);
    if manifest.validity_exceeded_rows > 0 {
        let note = format!(
            "{} rows left their contact law's declared validity range (column validity_exceeded)",
            manifest.validity_exceeded_rows
        );
        eprintln!("warning: {note}");
        manifest.notes.push(note);
    }
    if !manifest.failures.is_empty() {
        eprintln!("warning: {} points failed (NaN or divergence); see manifest.json", manifest.failures.len());
    }
    let mut figures = 0;
    if spec.output.figures {
        match crate::plot::plot_dir(dir, &crate::plot::PlotOptions::default()) {
            Ok(f) => figures = f.len(),
            Err(e) => {
                let note = format!("figures could not be drawn: {e}");
                eprintln!("warning: {note}");
                manifest.notes.push(note);
            }
        }
    }
    manifest.wall_time_s = started.elapsed().as_secs_f64();
    files.push(manifest.write(dir)?);
    let mut s = String::new();
    write!(
        s,
        "{} rows ({} failed) in {:.2} s on {}; integration {:.2} s at {:.3e} RK4 steps·instances/s\nwrote:",
        manifest.rows,
        manifest.failures.len(),
        manifest.wall_time_s,
        manifest.backend,
        integration_s,
        manifest.total_rk4_steps as f64 / integration_s
    )?;
    for f in &files {
        write!(s, "\n  {}", f.display())?;
    }
    if figures > 0 {
        write!(s, "\n  {} figures in {}", figures, dir.join(crate::plot::FIGURES_DIR).display())?;
    }
    Ok(s)
}

/// The plan of a spec in words: points, steps, estimated time on each backend, output size.
pub fn check(spec: &Spec) -> Result<String> {
    let lanes = engine::plan(spec);
    engine::validate_plan(&lanes)?;
    let schedule = engine::schedule(spec);
    let total = engine::total_steps(&lanes, &schedule);
    let jobs: Vec<&engine::Job> = lanes.iter().flat_map(|l| &l.jobs).collect();
    let min_n = jobs.iter().map(|j| j.steps_per_rev).min().unwrap_or(0);
    let max_n = jobs.iter().map(|j| j.steps_per_rev).max().unwrap_or(0);
    let rows = jobs.len() as u64;
    let mut bytes = rows * POINT_ROW_BYTES;
    if spec.output.poincare {
        bytes += rows * schedule.record_revs as u64 * POINCARE_ROW_BYTES;
    }
    if spec.output.spectra {
        bytes += rows * 2 * (schedule.record_revs * schedule.record_samples_per_rev / 2) as u64 * SPECTRUM_ROW_BYTES;
    }
    let cores = rayon::current_num_threads();
    let mut s = String::new();
    let _ = writeln!(s, "spec `{}`: {}", spec.name, spec.description);
    let _ = writeln!(
        s,
        "  {} parameter points × {} direction(s) = {rows} rows in {} lanes ({:?} mode)",
        spec.n_points(),
        spec.directions.len(),
        lanes.len(),
        spec.mode
    );
    let settle = match schedule.settle_tol {
        Some(tol) => format!(
            "settled when consecutive {}-revolution windows agree to {tol:e}, transient {}–{} (continuation points from {})",
            schedule.window_revs, schedule.transient_revs, schedule.max_transient_revs, schedule.settle_revs
        ),
        None => format!("fixed transient {}, settle {}", schedule.transient_revs, schedule.settle_revs),
    };
    let _ = writeln!(
        s,
        "  steps per revolution {min_n}–{max_n}; revolutions: {settle}; record {}; Lyapunov exponents: {}",
        schedule.record_revs,
        schedule.lyapunov.name()
    );
    let _ = writeln!(s, "  total RK4 steps·instances: {:.3e} to {:.3e}", total.0, total.1);
    let (lo, hi) = cpu_seconds(&lanes, &schedule, cores);
    let _ = writeln!(
        s,
        "  estimated wall time: cpu {lo:.1}–{hi:.1} s ({} threads; {:.1e} steps/s per thread vectorised, {:.1e} scalar, ×{} for the tangent vectors)",
        cores,
        CPU_SIMD_STEPS_PER_S_PER_CORE,
        CPU_SCALAR_STEPS_PER_S_PER_CORE,
        lyapunov_cost_factor(schedule.lyapunov)
    );
    if spec.backend != BackendChoice::Cpu {
        let _ = writeln!(s, "  {}", gpu_plan(spec, &lanes, max_n, total));
    }
    let _ = writeln!(s, "  estimated output size: {:.1} MB in {}", bytes as f64 / 1e6, spec.output.dir.display());
    Ok(s)
}

/// The GPU part of a plan: adapter, sub-batches, device memory, and a time estimate from a
/// short probe run of as many lanes as the sweep has (capped at 65536).
fn gpu_plan(spec: &Spec, lanes: &[engine::Lane], max_steps_per_rev: u32, total_steps: (u64, u64)) -> String {
    let n_lanes = lanes.len();
    let choice = AdapterChoice { require_f64: spec.precision == Precision::F64, ..AdapterChoice::from_env() };
    let ctx = match GpuContext::new(&choice) {
        Ok(c) => Arc::new(c),
        Err(e) => return format!("gpu: not available ({e})"),
    };
    let lyapunov = spec.integration.lyapunov;
    let config = BatchConfig {
        lyapunov,
        ..BatchConfig::new(spec.precision, spec.bearing.cage_ratio(), spec.integration.record_samples_per_rev)
    };
    let limits = ctx.device.limits();
    let (sizing, bytes) = match memory_plan(&limits, n_lanes, &config, max_steps_per_rev) {
        Ok(p) => p,
        Err(e) => return format!("gpu {}: cannot run this plan ({e})", ctx.summary.name),
    };
    let probe = measure_throughput_with(ctx.clone(), spec.precision, lyapunov, n_lanes.clamp(64, 65536), 2, 64);
    let estimate = match probe {
        Ok(t) => format!(
            "estimated {:.1}–{:.1} s at {:.2e} steps/s (probe, lyapunov = {})",
            total_steps.0 as f64 / t.steps_instances_per_s,
            total_steps.1 as f64 / t.steps_instances_per_s,
            t.steps_instances_per_s,
            lyapunov.name()
        ),
        Err(e) => format!("probe failed: {e}"),
    };
    format!(
        "gpu {} ({} kernel): {} sub-batch(es) of {} lanes, {:.1} MB device memory each, {} revolutions per dispatch; {}",
        ctx.summary.name,
        spec.precision.wgsl(),
        sizing.sub_batches,
        sizing.lanes_per_sub_batch,
        bytes as f64 / 1e6,
        sizing.revs_per_dispatch,
        estimate
    )
}
