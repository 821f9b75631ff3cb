//! The `run` and `check` jobs: spec → plan → backend → observables → files and figures.

use crate::engine::{self, gpu::GpuBackend, simd::CpuSimdBackend, Backend};
use crate::error::InputError;
use crate::gpu::batch::memory_plan;
use crate::gpu::{measure_throughput_with, AdapterChoice, BatchConfig, GpuContext};
use crate::limits::{self, MemoryLimit};
use crate::lyapunov::LyapunovMode;
use crate::model::ContactLaw;
use crate::output::ensure_dir;
use crate::results::{Manifest, TableWriter};
use crate::spec::Spec;
use crate::spec::{BackendChoice, Direction, Precision};
use anyhow::Result;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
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
const LYAP_SPECTRUM_COST: f64 = 2.5;

/// Estimated CPU wall time of a plan, s, if every point settles at its minimum and if every
/// point runs to the cap: vectorised and scalar lanes at their rates, with no more cores busy
/// than there are lanes of each kind.
pub fn cpu_seconds(t: &PlanTotals, lyapunov: LyapunovMode, cores: usize) -> (f64, f64) {
    let f = lyapunov_cost_factor(lyapunov);
    let time = |steps: u64, n: u64, rate: f64| f * steps as f64 / (rate * (cores as u64).min(n).max(1) as f64);
    let summary = t.rows as f64 * SUMMARY_S_PER_POINT_PER_CORE / cores.max(1) as f64;
    (
        time(t.simd.0, t.simd.2, CPU_SIMD_STEPS_PER_S_PER_CORE)
            + time(t.scalar.0, t.scalar.2, CPU_SCALAR_STEPS_PER_S_PER_CORE)
            + summary,
        time(t.simd.1, t.simd.2, CPU_SIMD_STEPS_PER_S_PER_CORE)
            + time(t.scalar.1, t.scalar.2, CPU_SCALAR_STEPS_PER_S_PER_CORE)
            + summary,
    )
}

/// Most points `check` evaluates one by one (each a static equilibrium for its step floor); a
/// larger plan is estimated from a sample of about this many points.
pub const CHECK_SAMPLE_POINTS: u64 = 1 << 15;
/// Speeds sampled per continuation lane when the plan is sampled.
const CHECK_SAMPLE_SPEEDS: u64 = 64;

/// RK4 step totals of a plan on each CPU path, and the range of steps per revolution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PlanTotals {
    /// Lanes and rows (points over all directions).
    pub lanes: u64,
    pub rows: u64,
    /// (steps at least, steps at most, lanes) of the vectorised and of the scalar lanes.
    pub simd: (u64, u64, u64),
    pub scalar: (u64, u64, u64),
    /// Fewest and most steps per revolution of a point.
    pub min_steps_per_rev: u32,
    pub max_steps_per_rev: u32,
    /// Points evaluated, when the totals are estimated from a sample (`None`: every point).
    pub sampled_points: Option<u64>,
}

impl PlanTotals {
    /// Total RK4 steps·instances at least and at most.
    pub fn steps(&self) -> (u64, u64) {
        (self.simd.0.saturating_add(self.scalar.0), self.simd.1.saturating_add(self.scalar.1))
    }
}

/// splitmix64: a fixed, well-spread sequence of sample indices.
fn spread(i: u64) -> u64 {
    let mut z = i.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The step totals of `spec`'s plan without building it: every point when there are at most
/// [`CHECK_SAMPLE_POINTS`], else a sample (spread over the grid, with every corner of it at
/// its lowest and highest speed, where the step floor is most and least demanding) scaled to
/// the whole. A sampled point whose step floor exceeds the limit is an input error.
pub fn plan_totals(spec: &Spec, schedule: &engine::Schedule) -> Result<PlanTotals, InputError> {
    let shape = engine::PlanShape::of(spec)?;
    let rows = shape.jobs().ok_or_else(engine::too_many_steps)?;
    let lanes = shape.lanes().ok_or_else(engine::too_many_steps)?;
    let (base, jpl) = (shape.base_lanes, shape.jobs_per_lane);
    let exact = base.checked_mul(jpl).is_some_and(|n| n <= CHECK_SAMPLE_POINTS);
    let n_speeds = spec.speed_rad_s.len();
    let by_speed = |better: fn(f64, f64) -> bool| {
        (0..n_speeds).fold(0, |b, i| if better(spec.speed_rad_s[i], spec.speed_rad_s[b]) { i } else { b }) as u64
    };
    let (slowest, fastest) = (by_speed(|a, b| a < b), by_speed(|a, b| a > b));
    let (lane_ids, speed_ids): (Vec<u64>, Vec<u64>) = if exact {
        ((0..base).collect(), (0..jpl).collect())
    } else {
        let n = jpl.min(CHECK_SAMPLE_SPEEDS);
        let mut speeds: Vec<u64> = (0..n).map(|k| if n == 1 { 0 } else { k * (jpl - 1) / (n - 1) }).collect();
        let mut ids: Vec<u64> = (0..(CHECK_SAMPLE_POINTS / n).min(base)).map(|i| spread(i) % base).collect();
        // The corners of the grid (first and last law, mass, eccentricity, clearance), at the
        // lowest and highest speed.
        let dims = [spec.laws.len(), spec.mass_kg.len(), spec.eccentricity_um.len(), spec.clearance_um.len()];
        for corner in 0..16u32 {
            let combo = dims
                .iter()
                .enumerate()
                .fold(0u64, |c, (d, &len)| c * len as u64 + if corner >> d & 1 == 1 { len as u64 - 1 } else { 0 });
            match spec.mode {
                crate::spec::Mode::Continuation => ids.push(combo),
                crate::spec::Mode::Independent => {
                    ids.extend([combo * n_speeds as u64 + slowest, combo * n_speeds as u64 + fastest])
                }
            }
        }
        if spec.mode == crate::spec::Mode::Continuation {
            speeds.extend([slowest, fastest]);
        }
        ids.sort_unstable();
        ids.dedup();
        speeds.sort_unstable();
        speeds.dedup();
        (ids, speeds)
    };
    let w = schedule.window_revs.max(1) as i128;
    let windows = |revs: u32| (revs as i128 + w - 1) / w * w;
    let (min_first, min_other) = (windows(schedule.transient_revs), windows(schedule.settle_revs));
    let cap = |min: i128| {
        if schedule.settle_tol.is_none() {
            min
        } else {
            (schedule.max_transient_revs as i128 / w * w).max(min)
        }
    };
    let (max_first, max_other) = (cap(min_first), cap(min_other));
    let rec = schedule.record_revs as i128;
    let directions = spec.directions.clone();
    struct LaneTotals {
        vectorised: bool,
        lo: i128,
        hi: i128,
        min_n: u32,
        max_n: u32,
    }
    let per_lane: Vec<Result<LaneTotals, (u64, InputError)>> = lane_ids
        .par_iter()
        .map(|&lane| {
            let points = engine::base_lane_points(spec, lane as usize, &speed_ids);
            let jobs: Vec<engine::Job> = points.into_iter().map(|p| engine::job(spec, p)).collect();
            if let Some(j) = jobs.iter().find(|j| j.steps_per_rev > engine::MAX_STEPS_PER_REV) {
                return Err((lane, engine::job_too_slow(j)));
            }
            let sum: i128 = jobs.iter().map(|j| j.steps_per_rev as i128).sum();
            // Every point of the lane, from the sampled ones.
            let all = sum * jpl as i128 / jobs.len() as i128;
            let (mut lo, mut hi) = (0, 0);
            for &d in &directions {
                let first = if d == Direction::Down { jobs.last() } else { jobs.first() };
                let first = first.map_or(0, |j| j.steps_per_rev as i128);
                lo += (min_other + rec) * all + (min_first - min_other) * first;
                hi += (max_other + rec) * all + (max_first - max_other) * first;
            }
            let vectorised = jpl == 1 && CpuSimdBackend::vectorises(&engine::lane(Direction::None, jobs.clone()));
            let min_n = jobs.iter().map(|j| j.steps_per_rev).min().unwrap_or(0);
            let max_n = jobs.iter().map(|j| j.steps_per_rev).max().unwrap_or(0);
            Ok(LaneTotals { vectorised, lo, hi, min_n, max_n })
        })
        .collect();
    if let Some(e) = per_lane.iter().filter_map(|r| r.as_ref().err()).min_by_key(|(lane, _)| *lane) {
        return Err(e.1.clone());
    }
    let sampled = lane_ids.len() as i128;
    let scale = |v: i128| v * base as i128 / sampled;
    let mut t = PlanTotals {
        lanes,
        rows,
        min_steps_per_rev: u32::MAX,
        sampled_points: (!exact).then_some(lane_ids.len() as u64 * speed_ids.len() as u64),
        ..PlanTotals::default()
    };
    let (mut simd, mut scalar) = ((0i128, 0i128, 0i128), (0i128, 0i128, 0i128));
    for l in per_lane.into_iter().flatten() {
        let kind = if l.vectorised { &mut simd } else { &mut scalar };
        kind.0 += l.lo;
        kind.1 += l.hi;
        kind.2 += directions.len() as i128;
        t.min_steps_per_rev = t.min_steps_per_rev.min(l.min_n);
        t.max_steps_per_rev = t.max_steps_per_rev.max(l.max_n);
    }
    let fit = |v: i128| u64::try_from(scale(v)).map_err(|_| engine::too_many_steps());
    t.simd = (fit(simd.0)?, fit(simd.1)?, fit(simd.2)?);
    t.scalar = (fit(scalar.0)?, fit(scalar.1)?, fit(scalar.2)?);
    if t.simd.1.checked_add(t.scalar.1).is_none() {
        return Err(engine::too_many_steps());
    }
    if t.min_steps_per_rev == u32::MAX {
        t.min_steps_per_rev = 0;
    }
    Ok(t)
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
    limits::point_bytes(spec).unwrap_or(u64::MAX)
}

/// Runs a sweep and writes its files; returns a one-paragraph summary.
pub fn run(spec: &Spec, quiet: bool) -> Result<String> {
    run_limited(spec, quiet, &MemoryLimit::available())
}

/// [`run`] within the host-memory budget `limit`: the run's memory is estimated from the
/// plan's counts before anything is allocated, a run over the budget is an input error, and
/// chunks are made smaller than [`CHUNK_BUDGET_BYTES`] where the budget needs it.
pub fn run_limited(spec: &Spec, quiet: bool, limit: &MemoryLimit) -> Result<String> {
    let threads = rayon::current_num_threads() as u64;
    let memory = limits::fit(spec, limit, CHUNK_BUDGET_BYTES, threads)?;
    let budget = memory.chunk_points.saturating_mul(memory.point_bytes);
    run_chunked(spec, quiet, budget)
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
    engine::validate_steps(&lanes, &schedule)?;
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
    let lanes_per_chunk =
        (chunk_budget_bytes / bytes_per_point(spec).saturating_mul(jobs_per_lane).max(1)).max(1) as usize;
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

/// The plan of a spec in words: points, steps, estimated time on each backend, host memory
/// (against the available memory) and output size.
pub fn check(spec: &Spec) -> Result<String> {
    check_limited(spec, &MemoryLimit::available())
}

/// [`check`] against the host-memory budget `limit`: a plan over it is an input error. The plan
/// is counted, estimated and sampled, not built, so a plan of any allowed size is checked in
/// seconds and little memory.
pub fn check_limited(spec: &Spec, limit: &MemoryLimit) -> Result<String> {
    let schedule = engine::schedule(spec);
    let totals = plan_totals(spec, &schedule)?;
    let cores = rayon::current_num_threads();
    let memory = limits::fit(spec, limit, CHUNK_BUDGET_BYTES, cores as u64)?;
    let total = totals.steps();
    let (min_n, max_n) = (totals.min_steps_per_rev, totals.max_steps_per_rev);
    let rows = totals.rows;
    let mut bytes = rows.saturating_mul(POINT_ROW_BYTES);
    if spec.output.poincare {
        bytes = bytes.saturating_add(rows.saturating_mul(schedule.record_revs as u64 * POINCARE_ROW_BYTES));
    }
    if spec.output.spectra {
        let lines = schedule.record_revs as u64 * schedule.record_samples_per_rev as u64;
        bytes = bytes.saturating_add(rows.saturating_mul(lines * SPECTRUM_ROW_BYTES));
    }
    let mut s = String::new();
    let _ = writeln!(s, "spec `{}`: {}", spec.name, spec.description);
    let _ = writeln!(
        s,
        "  {} parameter points × {} direction(s) = {rows} rows in {} lanes ({:?} mode)",
        spec.n_points(),
        spec.directions.len(),
        totals.lanes,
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
    if let Some(n) = totals.sampled_points {
        let _ = writeln!(
            s,
            "  (steps estimated from {n} sampled points of {rows}, the grid's corners among them; run checks every point)"
        );
    }
    let _ = writeln!(s, "  total RK4 steps·instances: {:.3e} to {:.3e}", total.0 as f64, total.1 as f64);
    let (lo, hi) = cpu_seconds(&totals, schedule.lyapunov, cores);
    let _ = writeln!(
        s,
        "  estimated wall time: cpu {lo:.1}–{hi:.1} s ({} threads; {:.1e} steps/s per thread vectorised, {:.1e} scalar, ×{} for the tangent vectors)",
        cores,
        CPU_SIMD_STEPS_PER_S_PER_CORE,
        CPU_SCALAR_STEPS_PER_S_PER_CORE,
        lyapunov_cost_factor(schedule.lyapunov)
    );
    let _ = writeln!(s, "  host memory: {memory}; limit {limit}");
    if spec.backend != BackendChoice::Cpu {
        let n_lanes = usize::try_from(totals.lanes).unwrap_or(usize::MAX);
        let _ = writeln!(s, "  {}", gpu_plan(spec, n_lanes, max_n, total));
    }
    let _ = writeln!(s, "  estimated output size: {:.1} MB in {}", bytes as f64 / 1e6, spec.output.dir.display());
    Ok(s)
}

/// The GPU part of a plan: adapter, sub-batches, device memory, and a time estimate from a
/// short probe run of as many lanes as the sweep has (capped at 65536).
fn gpu_plan(spec: &Spec, n_lanes: usize, max_steps_per_rev: u32, total_steps: (u64, u64)) -> String {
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
