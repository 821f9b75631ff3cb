//! The `run` and `check` jobs: spec → plan → backend → observables → files and figures.

use crate::engine::select::{estimates, select_backend};
use crate::engine::{self, simd::CpuSimdBackend, Backend, PlanTotals};
use crate::error::InputError;
use crate::format::{HISTORY_JSONL, JOURNAL_JSONL, RUN_JSON};
use crate::limits::{self, MemoryLimit};
use crate::provenance::{now_utc, Adapter, Build, Event, Host, SpecSource};
use crate::results::{digest_tree, ChunkPlan, ChunkStats, Manifest, Segment, TableWriter};
use crate::rundir::{Journal, RunDir, RunDirError, Verified};
use crate::shard::{Shard, ShardInfo, ShardPlan};
use crate::spec::Spec;
use crate::spec::{BackendChoice, Direction};
use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Most points `check` evaluates one by one (each a static equilibrium for its step floor); a
/// larger plan is estimated from a sample of about this many points.
pub const CHECK_SAMPLE_POINTS: u64 = 1 << 15;
/// Speeds sampled per continuation lane when the plan is sampled.
const CHECK_SAMPLE_SPEEDS: u64 = 64;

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
                    // The first initial state of the corner (the ensemble is fastest).
                    let ns = spec.starts().len() as u64;
                    ids.extend([(combo * n_speeds as u64 + slowest) * ns, (combo * n_speeds as u64 + fastest) * ns])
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
    // The record, or with detected settling and λ1 its extension's cap.
    let most_rec = (schedule.max_lyapunov_windows() * schedule.window_revs.max(1)) as i128;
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
                hi += (max_other + most_rec) * all + (max_first - max_other) * first;
            }
            // Continuation lanes join the vectorised wave as independent points do.
            let vectorised = CpuSimdBackend::vectorises(&engine::lane(Direction::None, jobs.clone()));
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

/// Host memory the raw records and results of one chunk of lanes may take, bytes: a sweep of
/// any size runs chunk by chunk, each written out before the next starts.
pub const CHUNK_BUDGET_BYTES: u64 = 4 << 30;

/// Host bytes one point holds between integration and writing (records, strobe, spectra).
fn bytes_per_point(spec: &Spec) -> u64 {
    limits::point_bytes(spec).unwrap_or(u64::MAX)
}

/// How to run a sweep (the options of `sweep-gpu run`).
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// No progress bar.
    pub quiet: bool,
    /// Continue the run staged for the output directory ([`crate::rundir`]) if there is one.
    pub resume: bool,
    /// Host memory one chunk of lanes may take, bytes.
    pub chunk_budget_bytes: u64,
    /// At most this many lanes per chunk: finer steps for interrupt and resume.
    pub chunk_lanes: Option<usize>,
    /// Set to a signal number (by a signal handler) to stop the run at the next chunk
    /// boundary: the chunk being integrated is abandoned, the finished ones stay staged.
    pub stop: Option<Arc<AtomicUsize>>,
    /// Where the spec came from, for the manifest.
    pub source: SpecSource,
    /// Host memory the run may hold ([`limits::fit`]); chunks shrink to fit it.
    pub memory_limit: MemoryLimit,
    /// Run only this shard of the plan ([`crate::shard`]): its tables and manifest, no jumps
    /// and no figures.
    pub shard: Option<Shard>,
    /// A progress bar the caller reads (and draws) itself, e.g. the Python package's tqdm; the
    /// run sets its length to the points planned and its position to the points integrated.
    pub progress: Option<ProgressBar>,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            quiet: false,
            resume: false,
            chunk_budget_bytes: CHUNK_BUDGET_BYTES,
            chunk_lanes: None,
            stop: None,
            source: SpecSource::default(),
            memory_limit: MemoryLimit::available(),
            shard: None,
            progress: None,
        }
    }
}

/// A run stopped by a signal; the finished chunks are staged for `run --resume`. The binary
/// exits with 128 + the signal number (130 for SIGINT, 143 for SIGTERM).
#[derive(Debug, thiserror::Error)]
#[error(
    "interrupted by {}: {done} of {total} chunks are finished and kept in {}; run the same command with --resume to finish the run",
    signal_name(*.signal),
    .staging.display()
)]
pub struct Interrupted {
    pub signal: i32,
    pub done: usize,
    pub total: usize,
    pub staging: PathBuf,
}

/// `SIGINT`, `SIGTERM` or `signal N`.
pub fn signal_name(signal: i32) -> String {
    match signal {
        2 => "SIGINT".into(),
        15 => "SIGTERM".into(),
        n => format!("signal {n}"),
    }
}

/// `run.json` in the staging directory: what is being run and how it is cut into chunks.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct StagedRun {
    format: u32,
    run_id: String,
    started_utc: String,
    build: Build,
    spec_toml: String,
    source: SpecSource,
    lanes: usize,
    rows: u64,
    chunks: ChunkPlan,
    /// The shard staged (`run --shard`); `lanes` and `rows` are then its own.
    #[serde(default)]
    shard: Option<Shard>,
}

const STAGED_FORMAT: u32 = 1;

impl StagedRun {
    fn read(staging: &Path) -> Option<StagedRun> {
        let text =
            crate::bounded::read_text_bounded(&staging.join(RUN_JSON), crate::bounded::MAX_MANIFEST_BYTES).ok()?;
        serde_json::from_str(&text).ok()
    }
}

/// A line of `journal.jsonl`: one finished chunk.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct ChunkRecord {
    chunk: usize,
    lanes: [usize; 2],
    files: Vec<Segment>,
    stats: ChunkStats,
}

/// Runs a sweep and writes its files; returns a one-paragraph summary.
pub fn run(spec: &Spec, quiet: bool) -> Result<String> {
    run_with(spec, &RunOptions { quiet, ..RunOptions::default() })
}

/// [`run`] with a chosen host-memory budget per chunk of lanes, bytes.
pub fn run_chunked(spec: &Spec, quiet: bool, chunk_budget_bytes: u64) -> Result<String> {
    run_with(spec, &RunOptions { quiet, chunk_budget_bytes, ..RunOptions::default() })
}

/// [`run`] with every option. The run's memory is estimated from the plan's counts before
/// anything is allocated: a run over `opts.memory_limit` is an input error, and chunks are
/// made smaller than `opts.chunk_budget_bytes` where the budget needs it.
pub fn run_with(spec: &Spec, opts: &RunOptions) -> Result<String> {
    let threads = rayon::current_num_threads() as u64;
    let memory = limits::fit(spec, &opts.memory_limit, opts.chunk_budget_bytes, threads)?;
    let budget = memory.chunk_points.saturating_mul(memory.point_bytes).min(opts.chunk_budget_bytes);
    let mut sel = select_backend(spec)?;
    for w in &sel.warnings {
        eprintln!("warning: {w}");
    }
    sel.notes.append(&mut sel.warnings);
    run_on_with(spec, sel.backend, sel.adapter, sel.notes, &RunOptions { chunk_budget_bytes: budget, ..opts.clone() })
}

/// Runs `spec` on `backend` (chosen by [`select_backend`], or given by a test).
pub fn run_on(
    spec: &Spec,
    backend: Box<dyn Backend + Send>,
    notes: Vec<String>,
    quiet: bool,
    chunk_budget_bytes: u64,
) -> Result<String> {
    run_on_with(spec, backend, None, notes, &RunOptions { quiet, chunk_budget_bytes, ..RunOptions::default() })
}

/// Which signal, if any, asked the run to stop.
fn stopped(stop: Option<&Arc<AtomicUsize>>) -> Option<i32> {
    stop.map(|s| s.load(Ordering::SeqCst) as i32).filter(|&s| s != 0)
}

/// Runs `f` on a thread of its own and waits for it, unless `stop` is raised first: then
/// the thread is left to itself (the binary exits, ending it) and the signal is returned.
fn unless_stopped<T: Send + 'static>(
    stop: Option<&Arc<AtomicUsize>>,
    f: impl FnOnce() -> T + Send + 'static,
) -> Result<std::result::Result<T, i32>> {
    let (tx, rx) = mpsc::channel();
    let handle = std::thread::Builder::new().name("sweep-chunk".into()).spawn(move || {
        let _ = tx.send(f());
    })?;
    loop {
        let got = match stop {
            Some(_) => rx.recv_timeout(Duration::from_millis(25)),
            None => rx.recv().map_err(|_| RecvTimeoutError::Disconnected),
        };
        match got {
            Ok(v) => {
                let _ = handle.join();
                return Ok(Ok(v));
            }
            Err(RecvTimeoutError::Timeout) => {
                if let Some(sig) = stopped(stop) {
                    return Ok(Err(sig));
                }
            }
            Err(RecvTimeoutError::Disconnected) => {
                return match handle.join() {
                    Err(panic) => std::panic::resume_unwind(panic),
                    Ok(()) => Err(anyhow::anyhow!("the worker thread ended without a result")),
                };
            }
        }
    }
}

/// What the worker thread did with a chunk.
enum Outcome {
    Done(Result<Vec<engine::PointResult>>),
    BackendFailed(anyhow::Error),
}

/// Runs `spec` on `backend` with `opts`: the run is staged beside its output directory,
/// journaled chunk by chunk, and published as a whole (see [`crate::rundir`]).
pub fn run_on_with(
    spec: &Spec,
    backend: Box<dyn Backend + Send>,
    adapter: Option<Adapter>,
    notes: Vec<String>,
    opts: &RunOptions,
) -> Result<String> {
    let started = Instant::now();
    // A shard holds its own lanes only (the others are built to be costed, then dropped).
    let (lanes, shard) = match opts.shard {
        Some(sh) => {
            let (p, lanes) = crate::shard::plan_lanes(spec, sh)?;
            (lanes, Some(p))
        }
        None => {
            let lanes = engine::plan(spec);
            engine::validate_plan(&lanes)?;
            engine::validate_steps(&lanes, &engine::schedule(spec))?;
            (lanes, None)
        }
    };
    let holder = format!(
        "pid {}, since {}: {}",
        std::process::id(),
        now_utc(),
        if opts.source.command_line.is_empty() {
            "sweep_gpu::sweep".to_string()
        } else {
            opts.source.command_line.join(" ")
        }
    );
    let rundir = RunDir::lock(&spec.output.dir, &holder)?;
    for n in &rundir.notes {
        eprintln!("note: {n}");
    }
    rundir.check_replaceable()?;
    let staging = rundir.staging();
    let spec_toml = spec.to_toml();
    let jobs_per_lane = lanes.first().map_or(1, |l| l.jobs.len()) as u64;
    let by_memory = (opts.chunk_budget_bytes / (bytes_per_point(spec) * jobs_per_lane)).max(1) as usize;
    let lanes_per_chunk = opts.chunk_lanes.map_or(by_memory, |n| n.clamp(1, by_memory));
    // A chunk holds whole ensembles (the attractors of a parameter point are told apart
    // within its chunk): a multiple of the initial states, at least one ensemble.
    let ensemble = crate::ensemble::ensemble_size(spec);
    let lanes_per_chunk = (lanes_per_chunk / ensemble).max(1) * ensemble;
    let n_rows: u64 = lanes.iter().map(|l| l.jobs.len() as u64).sum();
    let mut staged = None;
    if opts.resume {
        match StagedRun::read(&staging) {
            Some(s) => staged = Some(check_staged(s, &spec_toml, &lanes, n_rows, opts.shard, &rundir)?),
            // Nothing resumable (or a kill during a publish left the previous run there).
            None if completed_here(&rundir.dir, &spec_toml, opts.shard) => {
                rundir.discard_staging()?;
                return Ok(format!(
                    "{} already holds this run, complete (manifest.json); nothing to resume",
                    rundir.shown.display()
                ));
            }
            // A kill between dropping the bookkeeping and the swap: the staging holds the
            // complete run, checked against its manifest, so publishing it finishes the run.
            None if completed_here(&staging, &spec_toml, opts.shard) => {
                publish_staged(&rundir, &staging)?;
                return Ok(format!(
                    "published the complete run staged in {} into {} (its publishing was interrupted)",
                    rundir.staging_shown().display(),
                    rundir.shown.display()
                ));
            }
            None if staging.exists() => eprintln!(
                "note: {} holds no readable run.json; starting the run anew",
                rundir.staging_shown().display()
            ),
            None => eprintln!("note: no interrupted run is staged for {}; starting it", rundir.shown.display()),
        }
    } else if staging.exists() {
        eprintln!(
            "note: discarding the interrupted run staged in {} (`run --resume` would have continued it)",
            rundir.staging_shown().display()
        );
    }
    let fresh = staged.is_none();
    let staged = match staged {
        Some(s) => s,
        None => {
            rundir.fresh_staging()?;
            let started_utc = now_utc();
            let s = StagedRun {
                format: STAGED_FORMAT,
                run_id: format!("{}-{}", started_utc.replace([':', '-'], ""), std::process::id()),
                started_utc,
                build: Build::current(),
                spec_toml: spec_toml.clone(),
                source: opts.source.clone(),
                lanes: lanes.len(),
                rows: n_rows,
                chunks: ChunkPlan {
                    lanes_per_chunk: lanes_per_chunk.min(lanes.len()).max(1),
                    chunks: lanes.len().div_ceil(lanes_per_chunk),
                },
                shard: opts.shard,
            };
            crate::output::write_atomic(&staging.join(RUN_JSON), |w| {
                serde_json::to_writer_pretty(&mut *w, &s)?;
                Ok(())
            })?;
            s
        }
    };
    let mut history: Journal<Event> = Journal::open(&staging.join(HISTORY_JSONL))?;
    let mut journal: Journal<ChunkRecord> = Journal::open(&staging.join(JOURNAL_JSONL))?;
    check_plan(&staged.chunks, lanes.len(), crate::ensemble::ensemble_size(spec), journal.records()).map_err(
        |why| RunDirError::Resume {
            staging: rundir.staging_shown().display().to_string(),
            why: format!("{why}: run.json or journal.jsonl was edited; run without --resume to start over"),
        },
    )?;
    let mut session = Session {
        spec,
        opts,
        staging: staging.clone(),
        staging_shown: rundir.staging_shown(),
        total_chunks: staged.chunks.chunks,
        chunks_done: 0,
        shard,
    };
    history.append(Event {
        command_line: Some(opts.source.command_line.clone()),
        backend: Some(backend.describe()),
        host: Some(Host::detect()),
        build_commit: Some(Build::current().git_commit),
        chunks_done: Some(journal.records().len()),
        ..Event::now(if fresh { "started" } else { "resumed" })
    })?;
    let result = session.run(&rundir, &staged, lanes, backend, adapter, notes, &mut journal, &history, started);
    let end = match &result {
        Ok(_) => return result,
        Err(e) => match e.downcast_ref::<Interrupted>() {
            Some(i) => Event { detail: Some(signal_name(i.signal)), ..Event::now("interrupted") },
            None => Event { detail: Some(format!("{e:#}")), ..Event::now("failed") },
        },
    };
    let _ = history.append(Event { chunks_done: Some(session.chunks_done), ..end });
    match result {
        Err(e) if e.downcast_ref::<Interrupted>().is_none() => {
            if session.chunks_done == 0 {
                let _ = std::fs::remove_dir_all(&staging);
            } else {
                eprintln!(
                    "note: {} of {} chunks are finished and kept in {}; `run --resume` continues once the cause is fixed",
                    session.chunks_done,
                    session.total_chunks,
                    session.staging_shown.display()
                );
            }
            Err(e)
        }
        other => other,
    }
}

/// Checks that a staged run can be continued with this spec and binary.
fn check_staged(
    s: StagedRun,
    spec_toml: &str,
    lanes: &[engine::Lane],
    rows: u64,
    shard: Option<Shard>,
    rundir: &RunDir,
) -> Result<StagedRun> {
    let refuse = |why: String| RunDirError::Resume { staging: rundir.staging_shown().display().to_string(), why };
    if s.format != STAGED_FORMAT {
        return Err(refuse(format!("it was staged in format {}, this binary reads {STAGED_FORMAT}", s.format)).into());
    }
    if s.spec_toml != spec_toml {
        let diff = s
            .spec_toml
            .lines()
            .zip(spec_toml.lines())
            .find(|(a, b)| a != b)
            .map_or("a different number of keys".to_string(), |(a, b)| format!("staged `{a}`, now `{b}`"));
        return Err(refuse(format!(
            "the spec differs from the staged one ({diff}); resume with the same spec and options, or run without --resume to start over"
        ))
        .into());
    }
    let build = Build::current();
    if (&s.build.version, &s.build.git_commit, &s.build.git_dirty)
        != (&build.version, &build.git_commit, &build.git_dirty)
    {
        return Err(refuse(format!(
            "it was staged by sweep-gpu {} (commit {}), this is {} (commit {}): the rest of the rows could differ; run without --resume to start over",
            s.build.version, s.build.git_commit, build.version, build.git_commit
        ))
        .into());
    }
    if s.shard != shard {
        let name = |s: Option<Shard>| s.map_or("the whole sweep".to_string(), |s| format!("shard {s}"));
        return Err(refuse(format!(
            "it holds {}, this is {}; resume with the same --shard, or run without --resume to start over",
            name(s.shard),
            name(shard)
        ))
        .into());
    }
    if s.lanes != lanes.len() || s.rows != rows {
        return Err(refuse(format!(
            "its plan has {} lanes and {} rows, the spec {} and {rows}",
            s.lanes,
            s.rows,
            lanes.len()
        ))
        .into());
    }
    Ok(s)
}

/// Checks a staged chunk plan (run.json, which a user can edit) against the lanes and the
/// journal: whole ensembles per chunk, the chunk count the lanes give, and every journaled
/// chunk holding exactly the lanes the plan gives it. Says what disagrees.
fn check_plan(plan: &ChunkPlan, n_lanes: usize, ensemble: usize, records: &[ChunkRecord]) -> Result<(), String> {
    let lpc = plan.lanes_per_chunk;
    if lpc == 0 || plan.chunks != n_lanes.div_ceil(lpc) || (lpc < n_lanes && lpc % ensemble.max(1) != 0) {
        return Err(format!(
            "its chunk plan ({lpc} lanes per chunk, {} chunks) does not fit the {n_lanes} lanes in whole ensembles of \
             {ensemble}",
            plan.chunks
        ));
    }
    for (i, r) in records.iter().enumerate() {
        let want = [i * lpc, ((i + 1) * lpc).min(n_lanes)];
        if r.chunk != i || r.lanes != want {
            return Err(format!(
                "journaled chunk {} holds lanes {}..{}, the plan gives chunk {i} lanes {}..{}",
                r.chunk, r.lanes[0], r.lanes[1], want[0], want[1]
            ));
        }
    }
    Ok(())
}

/// Publishes the complete run in `staging`: drops its bookkeeping (run.json first, so that a
/// kill from here on leaves a staging `--resume` publishes as it is) and the Parquet parts,
/// skipping what an interrupted publish already dropped, then swaps it in.
fn publish_staged(rundir: &RunDir, staging: &Path) -> Result<()> {
    for f in crate::format::STAGING_FILES {
        let p = staging.join(f);
        match std::fs::remove_file(&p) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err(e).with_context(|| format!("removing {}", p.display()))
            }
            _ => {}
        }
    }
    let parts = staging.join(crate::format::STAGED_PARTS_DIR);
    if parts.exists() {
        std::fs::remove_dir_all(&parts).with_context(|| format!("removing {}", parts.display()))?;
    }
    rundir.publish(staging)
}

/// Whether `dir` holds a complete run of this spec (its manifest's `spec_toml`) and shard.
fn completed_here(dir: &Path, spec_toml: &str, shard: Option<Shard>) -> bool {
    let Ok(text) =
        crate::bounded::read_text_bounded(&dir.join(crate::format::MANIFEST_JSON), crate::bounded::MAX_MANIFEST_BYTES)
    else {
        return false;
    };
    let Ok(m) = serde_json::from_str::<serde_json::Value>(&text) else { return false };
    let held = serde_json::from_value::<Option<ShardInfo>>(m["shard"].clone()).ok().flatten().map(|i| Shard::from(&i));
    m["spec_toml"].as_str() == Some(spec_toml)
        && held == shard
        && crate::rundir::verify(dir).is_ok_and(|v| v != Verified::NoChecksums)
}

/// The state of one invocation of a staged run.
struct Session<'a> {
    spec: &'a Spec,
    opts: &'a RunOptions,
    staging: PathBuf,
    staging_shown: PathBuf,
    total_chunks: usize,
    chunks_done: usize,
    shard: Option<ShardPlan>,
}

impl Session<'_> {
    fn interrupted(&self, signal: i32) -> anyhow::Error {
        Interrupted { signal, done: self.chunks_done, total: self.total_chunks, staging: self.staging_shown.clone() }
            .into()
    }

    /// Refines the jumps `found` to `tol_rad_s` with short continuation lanes on `backend`
    /// ([`crate::jumps::refine`]), each starting from the seed of its jump's point before
    /// (`seeds`, by row). A resumed run integrated some chunks in another process: their seeds
    /// come from their lanes again, integrated up to the point before the jump (the same
    /// deterministic trajectory).
    fn refine_jumps(
        &self,
        found: &[crate::jumps::Jump],
        tol_rad_s: f64,
        seeds: &std::collections::HashMap<usize, [f64; 4]>,
        backend: &(dyn Backend + Send),
        schedule: &engine::Schedule,
    ) -> Result<Vec<crate::jumps::Edge>> {
        use crate::jumps::{seed_of, Probed};
        let spec = self.spec;
        // One batch of lanes on the backend, each lane's results in order.
        let integrate = |lanes: Vec<engine::Lane>| -> Result<Vec<Vec<engine::PointResult>>> {
            self.check_stop()?;
            let raws = backend.run(&lanes, schedule, &|_| {})?;
            let mut res = engine::summarize(&lanes, raws, schedule, crate::spec::Spectra::Off)?.into_iter();
            Ok(lanes.iter().map(|l| res.by_ref().take(l.jobs.len()).collect()).collect())
        };
        let mut seed: Vec<Option<[f64; 4]>> = found.iter().map(|j| seeds.get(&j.before.point_id).copied()).collect();
        let missing: Vec<usize> = (0..found.len()).filter(|&i| seed[i].is_none()).collect();
        if !missing.is_empty() {
            let plan = engine::plan(spec);
            // Each missing jump's lane up to its point before (a jump whose lane is not in the
            // plan keeps its grid edges).
            let (which, lanes): (Vec<usize>, Vec<engine::Lane>) = missing
                .iter()
                .filter_map(|&i| {
                    let j = &found[i];
                    let lane = plan.iter().find(|l| {
                        l.direction == j.direction
                            && l.jobs.first().is_some_and(|x| crate::jumps::same_curve(&x.point, &j.before.point))
                    })?;
                    let n = lane.jobs.iter().position(|x| x.point.speed_rad_s == j.speed_before_rad_s)? + 1;
                    Some((i, engine::Lane { direction: lane.direction, jobs: lane.jobs[..n].to_vec() }))
                })
                .unzip();
            if !lanes.is_empty() {
                for (i, res) in which.into_iter().zip(integrate(lanes)?) {
                    seed[i] = res.last().and_then(seed_of);
                }
            }
        }
        let probe = |probes: &[crate::jumps::Probe]| -> Result<Vec<Vec<Probed>>> {
            let lanes = probes
                .iter()
                .map(|p| {
                    let [x, y, vx, vy] = p.seed;
                    let start = crate::spec::Start::State {
                        x_um: x * 1e6,
                        y_um: y * 1e6,
                        vx_mm_s: vx * 1e3,
                        vy_mm_s: vy * 1e3,
                    };
                    let jobs = p
                        .speeds_rad_s
                        .iter()
                        .map(|&w| engine::job(spec, crate::spec::Point { speed_rad_s: w, start, ..p.template }))
                        .collect();
                    engine::Lane { direction: p.direction, jobs }
                })
                .collect();
            Ok(integrate(lanes)?
                .into_iter()
                .map(|res| {
                    res.iter()
                        .map(|r| Probed {
                            amplitude_m: crate::jumps::CurvePoint::of(r, 0).amplitude_m,
                            seed: seed_of(r),
                        })
                        .collect()
                })
                .collect())
        };
        crate::jumps::refine(found, &seed, tol_rad_s, probe)
    }

    fn check_stop(&self) -> Result<()> {
        match stopped(self.opts.stop.as_ref()) {
            Some(sig) => Err(self.interrupted(sig)),
            None => Ok(()),
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn run(
        &mut self,
        rundir: &RunDir,
        staged: &StagedRun,
        lanes: Vec<engine::Lane>,
        mut backend: Box<dyn Backend + Send>,
        adapter: Option<Adapter>,
        mut notes: Vec<String>,
        journal: &mut Journal<ChunkRecord>,
        history: &Journal<Event>,
        started: Instant,
    ) -> Result<String> {
        let (spec, opts) = (self.spec, self.opts);
        let schedule = engine::schedule(spec);
        let n_jobs = staged.rows;
        let plan = staged.chunks;
        let segments: Vec<Vec<Segment>> = journal.records().iter().map(|r| r.files.clone()).collect();
        let rows_before = |k: usize| journal.records().iter().take(k).map(|r| r.stats.rows).sum::<usize>();
        // Row ids are the whole run's: a shard's start at its first row.
        let first_id = self.shard.map_or(0, |p| p.rows[0] as usize);
        // The formats follow the whole sweep's rows, so that every shard writes the same files.
        let formats = spec.output.format.formats(self.shard.map_or(n_jobs, |p| p.total_rows) as usize);
        let (mut tables, kept) = if journal.records().is_empty() {
            (TableWriter::create(&self.staging, spec, formats, first_id)?, 0)
        } else {
            TableWriter::resume(&self.staging, spec, formats, &segments, first_id, rows_before)?
        };
        if kept < journal.records().len() {
            eprintln!("note: the tables of chunk {} on do not match the journal; integrating them again", kept + 1);
        }
        journal.truncate(kept)?;
        self.chunks_done = kept;
        if kept > 0 {
            eprintln!(
                "resuming the run staged in {}: {kept} of {} chunks are done",
                self.staging_shown.display(),
                plan.chunks
            );
        }
        if !opts.quiet {
            for n in &notes {
                eprintln!("note: {n}");
            }
            match &self.shard {
                Some(p) => eprintln!(
                    "sweep `{}`, shard {}: lanes {}..{} of {}, {n_jobs} of {} points on {}",
                    spec.name,
                    p.shard,
                    p.lanes[0],
                    p.lanes[1],
                    p.total_lanes,
                    p.total_rows,
                    backend.describe()
                ),
                None => eprintln!("sweep `{}`: {n_jobs} points on {}", spec.name, backend.describe()),
            }
        }
        let bar = match &opts.progress {
            Some(bar) => {
                bar.set_length(n_jobs);
                bar.clone()
            }
            None => {
                let target = if opts.quiet { ProgressDrawTarget::hidden() } else { ProgressDrawTarget::stderr() };
                let bar = ProgressBar::with_draw_target(Some(n_jobs), target);
                bar.set_style(
                    ProgressStyle::with_template("{bar:40} {pos}/{len} points  {elapsed_precise} elapsed, ETA {eta}")
                        .expect("static template"),
                );
                bar
            }
        };
        let mut manifest = Manifest::new(spec, plan);
        for r in journal.records() {
            manifest.add(&r.stats);
        }
        bar.set_position(manifest.rows as u64);
        let lanes = Arc::new(lanes);
        let stop = opts.stop.as_ref();
        let mut fell_back = false;
        let mut integration_s = 0.0;
        let mut steps_here = 0u64;
        // With `jump_tol_rad_s`: per row, the state a jump refinement continues from.
        let mut seeds: std::collections::HashMap<usize, [f64; 4]> = Default::default();
        for i in kept..plan.chunks {
            if let Err(e) = self.check_stop() {
                bar.finish_and_clear();
                return Err(e);
            }
            let range = (i * plan.lanes_per_chunk, ((i + 1) * plan.lanes_per_chunk).min(lanes.len()));
            let t0 = Instant::now();
            let done = bar.position();
            let mut chunk_notes = Vec::new();
            let results = loop {
                let (l, b, s, spectra) = (lanes.clone(), bar.clone(), schedule, spec.output.spectra);
                let work = move || {
                    let chunk = &l[range.0..range.1];
                    let out = match backend.run(chunk, &s, &|n| b.inc(n)) {
                        Ok(raws) => Outcome::Done(engine::summarize(chunk, raws, &s, spectra)),
                        Err(e) => Outcome::BackendFailed(e),
                    };
                    (backend, out)
                };
                let (b, out) = match unless_stopped(stop, work)? {
                    Ok(v) => v,
                    Err(sig) => {
                        bar.finish_and_clear();
                        return Err(self.interrupted(sig));
                    }
                };
                backend = b;
                match out {
                    Outcome::Done(r) => {
                        let mut r = r?;
                        crate::ensemble::assign(&mut r, spec);
                        break r;
                    }
                    // Under `auto` a GPU fault (validation, out of memory, lost device) does
                    // not lose the sweep: the CPU integrates this chunk and the rest; the
                    // manifest says so.
                    Outcome::BackendFailed(e) if spec.backend == BackendChoice::Auto && !fell_back => {
                        fell_back = true;
                        let note = format!(
                            "GPU run failed ({e:#}); the CPU integrated the points from row {} on",
                            manifest.rows
                        );
                        eprintln!("warning: {note}");
                        chunk_notes.push(note);
                        backend = Box::new(CpuSimdBackend::new());
                        bar.set_position(done);
                    }
                    Outcome::BackendFailed(e) => return Err(e),
                }
            };
            integration_s += t0.elapsed().as_secs_f64();
            let describe = backend.describe();
            let mut stats = ChunkStats::of(
                &results,
                first_id + manifest.rows,
                describe.clone(),
                backend.precision().wgsl().to_string(),
            );
            stats.notes = chunk_notes;
            steps_here += stats.total_rk4_steps;
            if spec.jump_tol_rad_s.is_some() {
                for (k, r) in results.iter().enumerate() {
                    if let Some(seed) = crate::jumps::seed_of(r) {
                        // By the row id of the whole run, which the jumps carry (a shard's rows
                        // start at `first_id`).
                        seeds.insert(first_id + manifest.rows + k, seed);
                    }
                }
            }
            tables.write(&results)?;
            let files = tables.checkpoint()?;
            journal.append(ChunkRecord { chunk: i, lanes: [range.0, range.1], files, stats: stats.clone() })?;
            manifest.add(&stats);
            self.chunks_done = i + 1;
        }
        bar.finish_and_clear();
        self.check_stop()?;
        let csv_files = tables.finish()?;
        // Jumps and hysteresis bands of the continuation curves, from the staged points table.
        let law_names: Vec<&str> = spec.laws.iter().map(|l| l.name).collect();
        // Jumps are refined where their lanes ran (a shard refines its own, whole lanes);
        // jumps.csv and the bands need the whole sweep, so a shard writes none: `merge` makes
        // it, with the shards' refined edges.
        let continuation = spec.mode == crate::spec::Mode::Continuation;
        let found = if continuation { crate::jumps::detect_in(&self.staging, &law_names)? } else { Vec::new() };
        let edges = match spec.jump_tol_rad_s {
            Some(tol) if continuation => {
                let edges = self.refine_jumps(&found, tol, &seeds, backend.as_ref(), &schedule)?;
                manifest.notes.push(crate::jumps::refinement_note(&edges, tol));
                Some(edges)
            }
            _ => None,
        };
        let jumps = match continuation && self.shard.is_none() {
            true => Some(crate::jumps::write(&self.staging, &found, edges.as_deref(), &law_names)?),
            false => None,
        };
        // Paper Table 2 beside this run's spectral peaks, from the staged points table (of the
        // whole sweep: a shard's is made by `merge`).
        let table2 = match spec.output.table2 && self.shard.is_none() {
            true => crate::table2::write(&self.staging, spec)?,
            false => Vec::new(),
        };
        if manifest.backend.is_empty() {
            manifest.backend = backend.describe();
            manifest.precision = backend.precision().wgsl().to_string();
        }
        manifest.finish_notes(spec);
        // Figures from this run's staged tables alone.
        let fig_dir = self.staging.join(crate::format::FIGURES_DIR);
        if fig_dir.exists() {
            std::fs::remove_dir_all(&fig_dir).with_context(|| format!("removing {}", fig_dir.display()))?;
        }
        let mut figures = 0;
        let mut drawn_figures = crate::plot::Drawn::default();
        if spec.output.figures && self.shard.is_none() {
            let dir = self.staging.clone();
            let opts = crate::plot::PlotOptions {
                selection: spec.output.figure_selection.clone(),
                run_spectra: Some(crate::plot::RunSpectra::of_spec(spec)),
                ..crate::plot::PlotOptions::default()
            };
            let drawn =
                match unless_stopped(stop, move || crate::plot::draw_dir(&dir, &opts).map_err(anyhow::Error::from))? {
                    Ok(d) => d,
                    Err(sig) => return Err(self.interrupted(sig)),
                };
            match drawn {
                Ok(d) => {
                    figures = d.files.len();
                    drawn_figures = d;
                }
                Err(e) => {
                    let note = format!("figures could not be drawn: {e}");
                    eprintln!("warning: {note}");
                    manifest.notes.push(note);
                }
            }
        }
        if let Some(p) = &self.shard {
            manifest.shard = Some(ShardInfo {
                index: p.shard.index,
                count: p.shard.count,
                spec_sha256: crate::shard::spec_sha256(spec),
                lanes: p.lanes,
                total_lanes: p.total_lanes,
                rows: p.rows,
                total_rows: p.total_rows,
                selection_notes: notes.clone(),
                chunk_stats: journal.records().iter().map(|r| r.stats.clone()).collect(),
                jump_edges: found.iter().map(|j| j.before.point_id).zip(edges.iter().flatten().copied()).collect(),
            });
        }
        let mut all_notes = std::mem::take(&mut notes);
        all_notes.append(&mut manifest.notes);
        manifest.notes = all_notes;
        manifest.run_id = staged.run_id.clone();
        manifest.spec_path = staged.source.path.clone();
        manifest.spec_text = staged.source.text.clone();
        manifest.overrides = staged.source.overrides.clone();
        manifest.command_line = staged.source.command_line.clone();
        manifest.started_utc = staged.started_utc.clone();
        manifest.adapter = adapter;
        manifest.history = history.records().to_vec();
        manifest.history.push(Event { chunks_done: Some(plan.chunks), ..Event::now("completed") });
        manifest.finished_utc = manifest.history.last().map(|e| e.utc.clone()).unwrap_or_default();
        manifest.files = csv_files.iter().map(|(_, d)| d.clone()).collect();
        for p in jumps.iter().chain(&table2) {
            manifest.files.push(crate::provenance::FileDigest::of_top_level(p)?);
        }
        manifest.files.extend(digest_tree(&self.staging, crate::format::FIGURES_DIR)?);
        manifest.files.sort_by(|a, b| a.path.cmp(&b.path));
        manifest.wall_time_s = started.elapsed().as_secs_f64();
        manifest.write(&self.staging)?;
        // The page that shows the run, last: it reads the manifest and lists the figures (a
        // shard has none: `merge` writes the whole run's).
        if self.shard.is_none() {
            crate::plot::page::write_report(&self.staging, &drawn_figures)?;
        }
        self.check_stop()?;
        // From here on the run completes. The bookkeeping goes first (a kill now leaves a
        // staging directory that a resume starts anew), then publishing is one rename.
        publish_staged(rundir, &self.staging)?;
        let shown = &rundir.shown;
        let mut s = String::new();
        write!(
            s,
            "{} rows ({} failed) in {:.2} s on {}; integration {:.2} s at {:.3e} RK4 steps·instances/s\nwrote:",
            manifest.rows,
            manifest.failures.len(),
            manifest.wall_time_s,
            manifest.backend,
            integration_s,
            steps_here as f64 / integration_s
        )?;
        for p in csv_files.iter().map(|(p, _)| p).chain(&jumps).chain(&table2) {
            write!(s, "\n  {}", shown.join(p.file_name().expect("a file")).display())?;
        }
        write!(s, "\n  {}", shown.join(crate::format::MANIFEST_JSON).display())?;
        if self.shard.is_none() {
            write!(s, "\n  {}", shown.join(crate::format::REPORT_HTML).display())?;
        }
        if figures > 0 {
            write!(s, "\n  {} figures in {}", figures, shown.join(crate::format::FIGURES_DIR).display())?;
        }
        Ok(s)
    }
}

/// The plan of a spec in words: points, steps, estimated time on each backend, output size.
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
    let sizes = crate::outsize::estimate(spec);
    let mut s = String::new();
    let _ = writeln!(s, "spec `{}`: {}", spec.name, spec.description);
    let _ = writeln!(
        s,
        "  {} {} × {} direction(s) = {rows} rows in {} lanes ({:?} mode)",
        spec.n_points(),
        match &spec.initial {
            Some(_) => format!("points ({} initial states per parameter point)", spec.starts().len()),
            None => "parameter points".to_string(),
        },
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
    let (cpu_cost, gpu_cost) = estimates(spec, &totals);
    let _ = writeln!(s, "  {cpu_cost}");
    let _ = writeln!(s, "  host memory: {memory}; limit {limit}");
    if let Some(line) = gpu_cost {
        let _ = writeln!(s, "  {line}");
    }
    let formats = spec.output.format.formats(rows as usize);
    let bytes = crate::outsize::written_bytes(&sizes, formats);
    let per_file: Vec<String> = sizes
        .iter()
        .map(|f| {
            let mut files = Vec::new();
            if formats.csv {
                files.push(format!("{} {}", f.file, limits::bytes_text(f.csv_bytes)));
            }
            if formats.parquet {
                let twin = crate::format::parquet_twin(f.file).unwrap_or(f.file);
                files.push(format!("{twin} {}", limits::bytes_text(f.parquet_bytes)));
            }
            format!("{} ({} rows)", files.join(", "), f.rows)
        })
        .collect();
    let _ = writeln!(
        s,
        "  estimated output size: {} in {} (output.format = \"{}\"): {}",
        limits::bytes_text(bytes),
        spec.output.dir.display(),
        spec.output.format.name(),
        per_file.join("; ")
    );
    if let Some(w) = crate::outsize::warning(&sizes, formats) {
        let _ = writeln!(s, "warning: {w}");
    }
    Ok(s)
}
