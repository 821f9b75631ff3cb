//! The `run` job: spec → plan → backend → observables → files and figures, staged and
//! published whole, resumable chunk by chunk.

use crate::engine::select::select_backend;
use crate::engine::{self, simd::CpuSimdBackend, Backend};
use crate::format::{HISTORY_JSONL, JOURNAL_JSONL, RUN_JSON};
use crate::limits::{self, MemoryLimit, CHUNK_BUDGET_BYTES};
use crate::provenance::{now_utc, Adapter, Build, Event, Host, SpecSource};
use crate::results::{digest_tree, ChunkPlan, ChunkStats, Manifest, Segment, TableWriter};
use crate::rundir::{Journal, RunDir, RunDirError, Verified};
use crate::shard::{Shard, ShardInfo, ShardPlan};
use crate::spec::BackendChoice;
use crate::spec::Spec;
use crate::stop::{signal_name, stopped, unless_stopped, Interrupted};
use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicUsize;
use std::sync::Arc;
use std::time::Instant;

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
    if spec.mode == crate::spec::Mode::HarmonicBalance {
        return run_balance(spec, opts);
    }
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

/// What the worker thread did with a chunk.
enum Outcome {
    /// The points, and the seconds their summaries took.
    Done(Result<Vec<engine::PointResult>>, f64),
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
    let rundir = RunDir::lock(&spec.output.dir, &holder(opts))?;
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

/// The figures of the tables staged in `staging` (none when the spec turns them off), drawn on a
/// thread a signal can leave behind: `Err(signal)` when a stop came first. A figure that cannot
/// be drawn is a note in `manifest` and a warning, not a failed run.
fn draw_staged(
    spec: &Spec,
    staging: &Path,
    opts: &RunOptions,
    manifest: &mut Manifest,
) -> Result<std::result::Result<crate::plot::Drawn, i32>> {
    if !spec.output.figures {
        return Ok(Ok(crate::plot::Drawn::default()));
    }
    let dir = staging.to_path_buf();
    let plot = crate::plot::PlotOptions {
        selection: spec.output.figure_selection.clone(),
        run_spectra: Some(crate::plot::RunSpectra::of_spec(spec)),
        memory_limit: Some(opts.memory_limit),
        ..crate::plot::PlotOptions::default()
    };
    Ok(unless_stopped(opts.stop.as_ref(), move || crate::plot::draw_dir(&dir, &plot).map_err(anyhow::Error::from))?
        .map(|drawn| {
            drawn.unwrap_or_else(|e| {
                let note = format!("figures could not be drawn: {e}");
                eprintln!("warning: {note}");
                manifest.notes.push(note);
                crate::plot::Drawn::default()
            })
        }))
}

/// Who holds a run directory's lock: this process, since when, and its command line.
fn holder(opts: &RunOptions) -> String {
    format!(
        "pid {}, since {}: {}",
        std::process::id(),
        now_utc(),
        if opts.source.command_line.is_empty() {
            "sweep_gpu::sweep".to_string()
        } else {
            opts.source.command_line.join(" ")
        }
    )
}

/// `mode = "harmonic-balance"`: the branches alone, no time integration, staged and published
/// whole like a sweep. It has no chunks, so `--resume` of an interrupted one starts it anew.
fn run_balance(spec: &Spec, opts: &RunOptions) -> Result<String> {
    if opts.shard.is_some() {
        return Err(crate::error::InputError::new(
            "--shard",
            "K/N",
            "is for time-integration sweeps; a harmonic-balance run is not sharded",
        )
        .into());
    }
    let started = Instant::now();
    let rundir = RunDir::lock(&spec.output.dir, &holder(opts))?;
    for n in &rundir.notes {
        eprintln!("note: {n}");
    }
    rundir.check_replaceable()?;
    let spec_toml = spec.to_toml();
    if opts.resume && completed_here(&rundir.dir, &spec_toml, None) {
        rundir.discard_staging()?;
        return Ok(format!(
            "{} already holds this run, complete (manifest.json); nothing to resume",
            rundir.shown.display()
        ));
    }
    let staging = rundir.fresh_staging()?;
    let started_utc = now_utc();
    let interrupted = |signal| Interrupted { signal, done: 0, total: 1, staging: rundir.staging_shown() };
    let owned = spec.clone();
    let balanced = match unless_stopped(opts.stop.as_ref(), move || crate::balance::compute(&owned))? {
        Ok(b) => b,
        Err(sig) => return Err(interrupted(sig).into()),
    };
    let tables = crate::balance::write(&staging, spec, &balanced)?;
    let mut manifest = Manifest::new(spec, ChunkPlan { lanes_per_chunk: balanced.branches.len(), chunks: 1 });
    manifest.backend = "harmonic balance (CPU)".into();
    manifest.precision = "f64".into();
    manifest.rows = balanced.branches.iter().map(|b| b.branch.points.len()).sum();
    manifest.notes.push(crate::balance::note(spec, &balanced));
    let drawn = draw_staged(spec, &staging, opts, &mut manifest)?.map_err(interrupted)?;
    manifest.run_id = format!("{}-{}", started_utc.replace([':', '-'], ""), std::process::id());
    manifest.record_source(&opts.source);
    manifest.started_utc = started_utc;
    manifest.history = vec![
        Event {
            command_line: Some(opts.source.command_line.clone()),
            host: Some(Host::detect()),
            ..Event::now("started")
        },
        Event { chunks_done: Some(1), ..Event::now("completed") },
    ];
    manifest.finished_utc = manifest.history.last().map(|e| e.utc.clone()).unwrap_or_default();
    for p in &tables {
        manifest.files.push(crate::provenance::FileDigest::of_top_level(p)?);
    }
    manifest.files.extend(digest_tree(&staging, crate::format::FIGURES_DIR)?);
    manifest.files.sort_by(|a, b| a.path.cmp(&b.path));
    manifest.wall_time_s = started.elapsed().as_secs_f64();
    manifest.write(&staging)?;
    crate::plot::page::write_report(&staging, &drawn)?;
    if let Some(sig) = stopped(opts.stop.as_ref()) {
        return Err(interrupted(sig).into());
    }
    publish_staged(&rundir, &staging)?;
    let mut s = format!(
        "{} harmonic-balance solutions on {} branches in {:.2} s (branches {:.2} s)\nwrote:",
        manifest.rows,
        balanced.branches.len(),
        manifest.wall_time_s,
        balanced.wall_s
    );
    for p in &tables {
        write!(s, "\n  {}", rundir.shown.join(p.file_name().expect("a file")).display())?;
    }
    write!(s, "\n  {}", rundir.shown.join(crate::format::MANIFEST_JSON).display())?;
    write!(s, "\n  {}", rundir.shown.join(crate::format::REPORT_HTML).display())?;
    if !drawn.files.is_empty() {
        write!(s, "\n  {} figures in {}", drawn.files.len(), rundir.shown.join(crate::format::FIGURES_DIR).display())?;
    }
    Ok(s)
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
        crate::stop::kill_point(&format!("publish:{f}"));
        let p = staging.join(f);
        match std::fs::remove_file(&p) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err(e).with_context(|| format!("removing {}", p.display()))
            }
            _ => {}
        }
    }
    let parts = staging.join(crate::format::STAGED_PARTS_DIR);
    crate::stop::kill_point("publish:parts");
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

    /// Runs the staged sweep to its published directory, phase by phase: the tables opened
    /// (or resumed), the chunks integrated, the derived tables, the figures, the manifest,
    /// then the publish. Returns the summary `run` prints.
    #[allow(clippy::too_many_arguments)]
    fn run(
        &mut self,
        rundir: &RunDir,
        staged: &StagedRun,
        lanes: Vec<engine::Lane>,
        backend: Box<dyn Backend + Send>,
        adapter: Option<Adapter>,
        notes: Vec<String>,
        journal: &mut Journal<ChunkRecord>,
        history: &Journal<Event>,
        started: Instant,
    ) -> Result<String> {
        let (spec, plan) = (self.spec, staged.chunks);
        let schedule = engine::schedule(spec);
        let mut tables = self.open_tables(staged.rows, journal)?;
        self.announce(staged.rows, &notes, backend.as_ref());
        let bar = self.progress_bar(staged.rows);
        let mut manifest = Manifest::new(spec, plan);
        for r in journal.records() {
            manifest.add(&r.stats);
        }
        bar.set_position(manifest.rows as u64);
        let chunks = self.integrate_chunks(lanes, backend, &schedule, plan, &mut tables, journal, &mut manifest, &bar);
        bar.finish_and_clear();
        let chunks = chunks?;
        self.check_stop()?;
        let t = Instant::now();
        let csv_files = tables.finish()?;
        let derived = self.derived_tables(&chunks, &schedule, &mut manifest)?;
        manifest.timings.push(("finish_tables".into(), t.elapsed().as_secs_f64()));
        if manifest.backend.is_empty() {
            manifest.backend = chunks.backend.describe();
            manifest.precision = chunks.backend.precision().wgsl().to_string();
        }
        manifest.finish_notes(spec);
        let t = Instant::now();
        let drawn = self.figures(&mut manifest)?;
        manifest.timings.push(("figures".into(), t.elapsed().as_secs_f64()));
        if let Some(p) = &self.shard {
            manifest.shard = Some(ShardInfo {
                index: p.shard.index,
                count: p.shard.count,
                spec_sha256: manifest.spec_sha256.clone(),
                lanes: p.lanes,
                total_lanes: p.total_lanes,
                rows: p.rows,
                total_rows: p.total_rows,
                selection_notes: notes.clone(),
                chunk_stats: journal.records().iter().map(|r| r.stats.clone()).collect(),
                jump_edges: derived
                    .found
                    .iter()
                    .map(|j| j.before.point_id)
                    .zip(derived.edges.iter().flatten().copied())
                    .collect(),
            });
        }
        manifest.notes = notes.into_iter().chain(std::mem::take(&mut manifest.notes)).collect();
        manifest.run_id = staged.run_id.clone();
        manifest.record_source(&staged.source);
        manifest.started_utc = staged.started_utc.clone();
        manifest.adapter = adapter;
        manifest.history = history.records().to_vec();
        manifest.history.push(Event { chunks_done: Some(plan.chunks), ..Event::now("completed") });
        manifest.finished_utc = manifest.history.last().map(|e| e.utc.clone()).unwrap_or_default();
        manifest.files = csv_files.iter().map(|(_, d)| d.clone()).collect();
        for p in derived.jumps.iter().chain(&derived.table2).chain(&derived.branches) {
            manifest.files.push(crate::provenance::FileDigest::of_top_level(p)?);
        }
        manifest.files.extend(digest_tree(&self.staging, crate::format::FIGURES_DIR)?);
        manifest.files.sort_by(|a, b| a.path.cmp(&b.path));
        manifest.wall_time_s = started.elapsed().as_secs_f64();
        manifest.write(&self.staging)?;
        // The page that shows the run, last: it reads the manifest and lists the figures (a
        // shard has none: `merge` writes the whole run's).
        if self.shard.is_none() {
            crate::plot::page::write_report(&self.staging, &drawn)?;
        }
        self.check_stop()?;
        // From here on the run completes. The bookkeeping goes first (a kill now leaves a
        // staging directory that a resume starts anew), then publishing is one rename.
        publish_staged(rundir, &self.staging)?;
        let written: Vec<&PathBuf> = csv_files
            .iter()
            .map(|(p, _)| p)
            .chain(&derived.jumps)
            .chain(&derived.table2)
            .chain(&derived.branches)
            .collect();
        self.summary(&rundir.shown, &manifest, &chunks, &written, drawn.files.len())
    }

    /// The tables of the run, new or (after an interruption) resumed at the last chunk whose
    /// files match the journal; the journal is cut back to it.
    fn open_tables(&mut self, n_jobs: u64, journal: &mut Journal<ChunkRecord>) -> Result<TableWriter> {
        let spec = self.spec;
        let segments: Vec<Vec<Segment>> = journal.records().iter().map(|r| r.files.clone()).collect();
        let rows_before = |k: usize| journal.records().iter().take(k).map(|r| r.stats.rows).sum::<usize>();
        // Row ids are the whole run's: a shard's start at its first row.
        let first_id = self.first_id();
        // The formats follow the whole sweep's rows, so that every shard writes the same files.
        let formats = spec.output.format.formats(self.shard.map_or(n_jobs, |p| p.total_rows) as usize);
        let (tables, kept) = if journal.records().is_empty() {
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
                self.total_chunks
            );
        }
        Ok(tables)
    }

    /// The first row id of this invocation's rows in the whole run (a shard's first row).
    fn first_id(&self) -> usize {
        self.shard.map_or(0, |p| p.rows[0] as usize)
    }

    /// Prints the notes on the backend and the sweep's header (not with `quiet`).
    fn announce(&self, n_jobs: u64, notes: &[String], backend: &(dyn Backend + Send)) {
        if self.opts.quiet {
            return;
        }
        for n in notes {
            eprintln!("note: {n}");
        }
        let spec = self.spec;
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

    /// The caller's progress bar, or a bar of the points on stderr (hidden with `quiet`).
    fn progress_bar(&self, n_jobs: u64) -> ProgressBar {
        if let Some(bar) = &self.opts.progress {
            bar.set_length(n_jobs);
            return bar.clone();
        }
        let target = if self.opts.quiet { ProgressDrawTarget::hidden() } else { ProgressDrawTarget::stderr() };
        let bar = ProgressBar::with_draw_target(Some(n_jobs), target);
        bar.set_style(
            ProgressStyle::with_template("{bar:40} {pos}/{len} points  {elapsed_precise} elapsed, ETA {eta}")
                .expect("static template"),
        );
        bar
    }

    /// Integrates the chunks not yet done, each written to the tables and journalled before
    /// the next starts. Under `backend = "auto"` a GPU fault moves the rest to the CPU.
    #[allow(clippy::too_many_arguments)]
    fn integrate_chunks(
        &mut self,
        lanes: Vec<engine::Lane>,
        mut backend: Box<dyn Backend + Send>,
        schedule: &engine::Schedule,
        plan: ChunkPlan,
        tables: &mut TableWriter,
        journal: &mut Journal<ChunkRecord>,
        manifest: &mut Manifest,
        bar: &ProgressBar,
    ) -> Result<Integrated> {
        let spec = self.spec;
        let first_id = self.first_id();
        let lanes = Arc::new(lanes);
        let stop = self.opts.stop.as_ref();
        let mut fell_back = false;
        let (mut integration_s, mut summaries_s, mut tables_s, mut steps) = (0.0, 0.0, 0.0, 0u64);
        // With `jump_tol_rad_s`: per row, the state a jump refinement continues from.
        let mut seeds: std::collections::HashMap<usize, [f64; 4]> = Default::default();
        for i in self.chunks_done..plan.chunks {
            self.check_stop()?;
            let range = (i * plan.lanes_per_chunk, ((i + 1) * plan.lanes_per_chunk).min(lanes.len()));
            let t0 = Instant::now();
            let done = bar.position();
            let mut chunk_notes = Vec::new();
            let results = loop {
                let (l, b, s, spectra) = (lanes.clone(), bar.clone(), *schedule, spec.output.spectra);
                let work = move || {
                    let chunk = &l[range.0..range.1];
                    let out = match backend.run(chunk, &s, &|n| b.inc(n)) {
                        Ok(raws) => {
                            let t = Instant::now();
                            let r = engine::summarize(chunk, raws, &s, spectra);
                            Outcome::Done(r, t.elapsed().as_secs_f64())
                        }
                        Err(e) => Outcome::BackendFailed(e),
                    };
                    (backend, out)
                };
                let (b, out) = match unless_stopped(stop, work)? {
                    Ok(v) => v,
                    Err(sig) => return Err(self.interrupted(sig)),
                };
                backend = b;
                match out {
                    Outcome::Done(r, t) => {
                        summaries_s += t;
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
            let mut stats = ChunkStats::of(
                &results,
                first_id + manifest.rows,
                backend.describe(),
                backend.precision().wgsl().to_string(),
            );
            stats.notes = chunk_notes;
            steps += stats.total_rk4_steps;
            if spec.jump_tol_rad_s.is_some() {
                for (k, r) in results.iter().enumerate() {
                    if let Some(seed) = crate::jumps::seed_of(r) {
                        // By the row id of the whole run, which the jumps carry (a shard's rows
                        // start at `first_id`).
                        seeds.insert(first_id + manifest.rows + k, seed);
                    }
                }
            }
            let t = Instant::now();
            tables.write(&results)?;
            let files = tables.checkpoint()?;
            journal.append(ChunkRecord { chunk: i, lanes: [range.0, range.1], files, stats: stats.clone() })?;
            tables_s += t.elapsed().as_secs_f64();
            manifest.add(&stats);
            self.chunks_done = i + 1;
        }
        // Where the time went ([`Manifest::timings`]): the backend's own phases, the rest of
        // its runs, the summaries and the chunks' table rows.
        let mut timings = backend.phase_seconds();
        let inner_s: f64 = timings.iter().map(|p| p.1).sum();
        timings.push(("backend_other", integration_s - summaries_s - inner_s));
        timings.extend([("summaries", summaries_s), ("tables", tables_s)]);
        manifest.timings.extend(timings.into_iter().map(|(k, v)| (k.to_string(), v.max(0.0))));
        Ok(Integrated { backend, integration_s, steps, seeds })
    }

    /// The tables derived from the staged points: the jumps of the continuation curves
    /// (refined where their lanes ran) and paper Table 2. A shard writes neither (`merge`
    /// makes them for the whole sweep, with the shards' refined edges).
    fn derived_tables(
        &self,
        chunks: &Integrated,
        schedule: &engine::Schedule,
        manifest: &mut Manifest,
    ) -> Result<Derived> {
        let spec = self.spec;
        let law_names: Vec<&str> = spec.laws.iter().map(|l| l.name).collect();
        let continuation = spec.mode == crate::spec::Mode::Continuation;
        let found = if continuation { crate::jumps::detect_in(&self.staging, &law_names)? } else { Vec::new() };
        let edges = match spec.jump_tol_rad_s {
            Some(tol) if continuation => {
                let edges = self.refine_jumps(&found, tol, &chunks.seeds, chunks.backend.as_ref(), schedule)?;
                manifest.notes.push(crate::jumps::refinement_note(&edges, tol));
                Some(edges)
            }
            _ => None,
        };
        let jumps = match continuation && self.shard.is_none() {
            true => Some(crate::jumps::write(&self.staging, &found, edges.as_deref(), &law_names)?),
            false => None,
        };
        let table2 = match spec.output.table2 && self.shard.is_none() {
            true => crate::table2::write(&self.staging, spec)?,
            false => Vec::new(),
        };
        // A continuation's harmonic-balance branches, drawn over its curves (a shard has its
        // lanes only, so `merge` leaves them to a run of the whole spec).
        let branches = match spec.harmonic_balance.is_some() && self.shard.is_none() {
            true => {
                let owned = spec.clone();
                let balanced = match unless_stopped(self.opts.stop.as_ref(), move || crate::balance::compute(&owned))? {
                    Ok(b) => b,
                    Err(sig) => return Err(self.interrupted(sig)),
                };
                manifest.notes.push(crate::balance::note(spec, &balanced));
                crate::balance::write(&self.staging, spec, &balanced)?
            }
            false => Vec::new(),
        };
        Ok(Derived { found, edges, jumps, table2, branches })
    }

    /// The figures of the staged tables (none for a shard); a figure that cannot be drawn is
    /// a note and a warning, not a failed run.
    fn figures(&self, manifest: &mut Manifest) -> Result<crate::plot::Drawn> {
        let spec = self.spec;
        let fig_dir = self.staging.join(crate::format::FIGURES_DIR);
        if fig_dir.exists() {
            std::fs::remove_dir_all(&fig_dir).with_context(|| format!("removing {}", fig_dir.display()))?;
        }
        if self.shard.is_some() {
            return Ok(crate::plot::Drawn::default());
        }
        draw_staged(spec, &self.staging, self.opts, manifest)?.map_err(|sig| self.interrupted(sig))
    }

    /// What `run` prints: rows, time, rate, and every file written.
    fn summary(
        &self,
        shown: &Path,
        manifest: &Manifest,
        chunks: &Integrated,
        written: &[&PathBuf],
        figures: usize,
    ) -> Result<String> {
        let mut s = String::new();
        write!(
            s,
            "{} rows ({} failed) in {:.2} s on {}; integration {:.2} s at {:.3e} RK4 steps·instances/s",
            manifest.rows,
            manifest.failures.len(),
            manifest.wall_time_s,
            manifest.backend,
            chunks.integration_s,
            chunks.steps as f64 / chunks.integration_s
        )?;
        if !manifest.timings.is_empty() {
            let phases: Vec<String> = manifest.timings.iter().map(|(k, v)| format!("{k} {v:.2}")).collect();
            write!(s, "\nphases (s): {}", phases.join(", "))?;
        }
        write!(s, "\nwrote:")?;
        for p in written {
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

/// What the chunks' integration leaves for the phases after it: the backend (after any
/// fallback), the time and steps integrated here, and the seeds of jump refinement by row.
struct Integrated {
    backend: Box<dyn Backend + Send>,
    integration_s: f64,
    steps: u64,
    seeds: std::collections::HashMap<usize, [f64; 4]>,
}

/// The derived tables: the jumps found and their refined edges, and the files written.
struct Derived {
    found: Vec<crate::jumps::Jump>,
    edges: Option<Vec<crate::jumps::Edge>>,
    jumps: Option<PathBuf>,
    table2: Vec<PathBuf>,
    /// `branches.csv` and `folds.csv` of a continuation with `[harmonic_balance]`.
    branches: Vec<PathBuf>,
}
