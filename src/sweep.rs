//! The `run` and `check` jobs: spec → plan → backend → observables → files and figures.

use crate::engine::{self, simd::CpuSimdBackend, Backend};
use crate::output::ensure_dir;
use crate::results::{write_tables, Manifest};
use crate::spec::Spec;
use anyhow::Result;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::fmt::Write as _;
use std::time::Instant;

/// Measured throughput of the CPU reference per core, RK4 steps·instances/s (8-ball model;
/// `sweep-gpu bench` measures it on this machine, see BENCHMARKS.md).
pub const CPU_STEPS_PER_S_PER_CORE: f64 = 4.0e6;

/// Bytes written per `points.csv` row, per Poincaré sample and per spectrum line (estimates).
const POINT_ROW_BYTES: u64 = 400;
const POINCARE_ROW_BYTES: u64 = 110;
const SPECTRUM_ROW_BYTES: u64 = 40;

/// The backend a spec asks for. On the CPU: the vectorised f64 backend, which integrates
/// independent Hertz/cubic lanes in chunks and hands everything else to the scalar reference
/// (`engine::cpu::CpuBackend`), with identical results.
pub fn select_backend(spec: &Spec) -> Result<Box<dyn Backend>> {
    let _ = spec.backend;
    Ok(Box::new(CpuSimdBackend::new()))
}

/// Runs a sweep and writes its files; returns a one-paragraph summary.
pub fn run(spec: &Spec, quiet: bool) -> Result<String> {
    let started = Instant::now();
    let backend = select_backend(spec)?;
    let lanes = engine::plan(spec);
    let schedule = engine::schedule(spec);
    let total_steps = engine::total_steps(&lanes, &schedule);
    let n_jobs: u64 = lanes.iter().map(|l| l.jobs.len() as u64).sum();
    if !quiet {
        eprintln!(
            "sweep `{}`: {n_jobs} points on {}",
            spec.name,
            backend.describe()
        );
    }
    let bar = ProgressBar::with_draw_target(
        Some(n_jobs),
        if quiet {
            ProgressDrawTarget::hidden()
        } else {
            ProgressDrawTarget::stderr()
        },
    );
    bar.set_style(
        ProgressStyle::with_template(
            "{bar:40} {pos}/{len} points  {elapsed_precise} elapsed, ETA {eta}",
        )
        .expect("static template"),
    );
    let raws = backend.run(&lanes, &schedule, &|n| bar.inc(n))?;
    bar.finish_and_clear();
    let results = engine::summarize(&lanes, raws, &schedule, spec.output.spectra)?;

    let dir = &spec.output.dir;
    ensure_dir(dir)?;
    let mut files = write_tables(dir, spec, &results)?;
    let mut manifest = Manifest::new(
        spec,
        backend.describe(),
        &results,
        total_steps,
        started.elapsed().as_secs_f64(),
    );
    if manifest.validity_exceeded_rows > 0 {
        let note = format!(
            "{} rows left their contact law's declared validity range (column validity_exceeded)",
            manifest.validity_exceeded_rows
        );
        eprintln!("warning: {note}");
        manifest.notes.push(note);
    }
    if !manifest.failures.is_empty() {
        eprintln!(
            "warning: {} points failed (NaN or divergence); see manifest.json",
            manifest.failures.len()
        );
    }
    manifest.wall_time_s = started.elapsed().as_secs_f64();
    files.push(manifest.write(dir)?);
    let mut s = String::new();
    write!(
        s,
        "{} rows ({} failed) in {:.2} s on {}, {:.3e} RK4 steps·instances/s\nwrote:",
        results.len(),
        manifest.failures.len(),
        manifest.wall_time_s,
        manifest.backend,
        total_steps as f64 / manifest.wall_time_s
    )?;
    for f in &files {
        write!(s, "\n  {}", f.display())?;
    }
    Ok(s)
}

/// The plan of a spec in words: points, steps, estimated time on each backend, output size.
pub fn check(spec: &Spec) -> String {
    let lanes = engine::plan(spec);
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
        bytes += rows
            * 2
            * (schedule.record_revs * schedule.record_samples_per_rev / 2) as u64
            * SPECTRUM_ROW_BYTES;
    }
    let cores = rayon::current_num_threads() as f64;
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
    let _ = writeln!(
        s,
        "  steps per revolution {min_n}–{max_n}; revolutions: transient {}, settle {}, record {}",
        schedule.transient_revs, schedule.settle_revs, schedule.record_revs
    );
    let _ = writeln!(s, "  total RK4 steps·instances: {total:.3e}");
    let _ = writeln!(
        s,
        "  estimated wall time: cpu {:.1} s ({} threads at {:.1e} steps/s each)",
        total as f64 / (CPU_STEPS_PER_S_PER_CORE * cores),
        cores,
        CPU_STEPS_PER_S_PER_CORE
    );
    let _ = writeln!(
        s,
        "  estimated output size: {:.1} MB in {}",
        bytes as f64 / 1e6,
        spec.output.dir.display()
    );
    s
}
