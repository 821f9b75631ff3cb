//! Sharding a sweep over processes or cluster nodes: which lanes shard `K/N` runs, the spec
//! hash that ties shards together, and `merge`, which joins shard directories into the run an
//! unsharded sweep writes, byte for byte.
//!
//! **The rule.** Shards are numbered from 1 to N (`K/N`, as `sbatch --array=1-N` numbers
//! `SLURM_ARRAY_TASK_ID`). Shard `K` runs one contiguous range of the plan's lanes, cut only
//! between ensembles (an independent point with all its initial states, or a whole
//! continuation branch), so no lane and no ensemble is ever split. The cuts fall where the
//! running sum of the engine's step count ([`engine::lane_steps`], the midpoint of its least
//! and most RK4 steps, plus one per lane) crosses `K/N` of the total; each shard gets at least
//! one ensemble, so a spec of `E` ensembles has at most `E` shards. The rule reads the spec
//! only: every shard, on any machine, computes the same cuts.
//!
//! A shard directory holds the tables of its lanes (row ids as in the whole run) and a
//! `manifest.json` whose `shard` records `K/N`, the lanes and rows, the spec hash and each
//! chunk's accounting; it has no `jumps.csv` and no figures (both need the whole sweep).
//! Contiguous shards make the merge a concatenation: each table is the first shard's header
//! followed by every shard's rows in shard order, which are the whole run's rows in its order.
//! `jumps.csv` and the figures are then made from the merged tables exactly as a run makes
//! them from its own.

use crate::engine::{self, Lane, Schedule};
use crate::error::InputError;
use crate::provenance::{now_utc, Adapter, Build, Event, FileDigest, Host, Overrides};
pub use crate::results::ShardInfo;
use crate::results::{digest_tree, table_files, ChunkPlan, Manifest, MergedShard};
use crate::rundir::RunDir;
use crate::spec::Spec;
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// One shard of a sweep: number `index` (from 1) of `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// Most shards of one sweep (far above any job array a scheduler allows).
pub const MAX_SHARDS: usize = 1_000_000;

impl Shard {
    /// Parses `K/N` (1 ≤ K ≤ N) given for `key`.
    pub fn parse(key: &str, text: &str) -> Result<Shard, InputError> {
        let bad = |why: String| InputError::new(key, format!("\"{text}\""), why);
        let form = "must be K/N with whole numbers 1 ≤ K ≤ N, e.g. 2/4 (shards are numbered from 1, as \
                    `sbatch --array=1-N` numbers SLURM_ARRAY_TASK_ID)";
        let Some((k, n)) = text.trim().split_once('/') else { return Err(bad(form.into())) };
        let (Ok(index), Ok(count)) = (k.trim().parse::<usize>(), n.trim().parse::<usize>()) else {
            return Err(bad(form.into()));
        };
        if count == 0 || count > MAX_SHARDS {
            return Err(bad(format!("the shard count N must be from 1 to {MAX_SHARDS}")));
        }
        if index == 0 {
            return Err(bad(format!(
                "shards are numbered from 1: K must be from 1 to {count} (for a 0-based array index use \
                 `sbatch --array=1-{count}`)"
            )));
        }
        if index > count {
            return Err(bad(format!("K must be from 1 to N = {count}")));
        }
        Ok(Shard { index, count })
    }

    /// The directory name of this shard beside the others: `K-of-N`.
    pub fn dir_name(&self) -> String {
        format!("{}-of-{}", self.index, self.count)
    }
}

/// Where the shards of a run into `out` go by default: `OUT.shards/` beside it.
pub fn shards_dir(out: &Path) -> PathBuf {
    let mut name = out.file_name().map(|n| n.to_os_string()).unwrap_or_else(|| "out".into());
    name.push(".shards");
    out.with_file_name(name)
}

/// The cost of a lane for the balance: the midpoint of its least and most RK4 steps, plus one
/// for the work a point takes besides stepping.
fn lane_cost(lane: &Lane, s: &Schedule) -> u64 {
    let (lo, hi) = engine::lane_steps(lane, s);
    ((lo as u128 + hi as u128) / 2 + 1).min(u64::MAX as u128) as u64
}

/// The lane boundaries of `count` shards of `lanes`: see [`cuts`].
pub fn boundaries(lanes: &[Lane], s: &Schedule, unit: usize, count: usize) -> Result<Vec<usize>, usize> {
    let costs: Vec<u64> = lanes.iter().map(|l| lane_cost(l, s)).collect();
    cuts(&costs, unit, count)
}

/// The lane boundaries of `count` shards of lanes costing `costs`: `count + 1` increasing lane
/// indices from 0 to `costs.len()`, each a multiple of `unit` (the ensemble size) or the end, by
/// the rule of this module. `Err(units)` when there are fewer than `count` ensembles to share.
pub fn cuts(costs: &[u64], unit: usize, count: usize) -> Result<Vec<usize>, usize> {
    let unit = unit.max(1);
    let units = costs.len().div_ceil(unit);
    if count == 0 || count > units {
        return Err(units);
    }
    let mut prefix = Vec::with_capacity(units + 1);
    prefix.push(0u128);
    for u in costs.chunks(unit) {
        let c: u128 = u.iter().map(|&c| c as u128).sum();
        prefix.push(prefix.last().expect("non-empty") + c);
    }
    let total = prefix[units];
    let mut cuts = vec![0usize];
    for k in 1..count {
        let target = total * k as u128 / count as u128;
        let mut i = prefix.partition_point(|&p| p < target);
        if i > 0 && target - prefix[i - 1] < prefix[i].saturating_sub(target) {
            i -= 1;
        }
        let prev = *cuts.last().expect("non-empty");
        cuts.push(i.clamp(prev + 1, units - (count - k)));
    }
    cuts.push(units);
    Ok(cuts.into_iter().map(|u| (u * unit).min(costs.len())).collect())
}

/// What one shard runs of a plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ShardPlan {
    pub shard: Shard,
    /// Lanes `[first, end)` of the whole plan.
    pub lanes: [usize; 2],
    pub total_lanes: usize,
    /// Row ids `[first, end)` of the whole run.
    pub rows: [u64; 2],
    pub total_rows: u64,
}

/// The lanes and rows of `shard` in `lanes`, the whole plan of `spec`; an input error naming
/// `--shard` when the spec has fewer ensembles than shards.
pub fn plan(spec: &Spec, lanes: &[Lane], shard: Shard) -> Result<ShardPlan, InputError> {
    let costs: Vec<u64> = lanes.iter().map(|l| lane_cost(l, &engine::schedule(spec))).collect();
    let jobs: Vec<u64> = lanes.iter().map(|l| l.jobs.len() as u64).collect();
    plan_of(spec, &costs, &jobs, shard)
}

/// [`plan`] from each lane's cost and number of points.
fn plan_of(spec: &Spec, costs: &[u64], jobs: &[u64], shard: Shard) -> Result<ShardPlan, InputError> {
    let unit = crate::ensemble::ensemble_size(spec);
    let cuts = cuts(costs, unit, shard.count).map_err(|units| {
        InputError::new(
            "--shard",
            shard,
            format!(
                "the spec has {units} {} to share out, so at most {units} shards",
                if unit > 1 { "ensembles (parameter points with all their initial states)" } else { "lanes" }
            ),
        )
    })?;
    let (a, b) = (cuts[shard.index - 1], cuts[shard.index]);
    let rows = |r: std::ops::Range<usize>| jobs[r].iter().sum::<u64>();
    let before = rows(0..a);
    Ok(ShardPlan {
        shard,
        lanes: [a, b],
        total_lanes: costs.len(),
        rows: [before, before + rows(a..b)],
        total_rows: rows(0..costs.len()),
    })
}

/// The plan of `shard` and its lanes, without holding the whole plan: every lane of the spec is
/// built to be costed (and checked, as [`engine::validate_plan`] and
/// [`engine::validate_steps`] check a whole plan, so every shard of a spec gives the same
/// verdict) and dropped; only the shard's own lanes are kept.
pub fn plan_lanes(spec: &Spec, shard: Shard) -> Result<(ShardPlan, Vec<Lane>), InputError> {
    use rayon::prelude::*;
    let s = engine::schedule(spec);
    let base = engine::base_lanes(spec);
    let dirs = spec.directions.clone();
    let lane_of = |d: usize, i: usize| {
        engine::lane(dirs[d], engine::base_lane(spec, i).into_iter().map(|p| engine::job(spec, p)).collect())
    };
    // Per base lane and direction: (cost, points, most steps), or the first job too slow.
    type Costed = Result<Vec<(u64, u64, Option<u64>)>, InputError>;
    let costed: Vec<Costed> = (0..base)
        .into_par_iter()
        .map(|i| {
            let jobs: Vec<engine::Job> = engine::base_lane(spec, i).into_iter().map(|p| engine::job(spec, p)).collect();
            if let Some(j) = jobs.iter().find(|j| j.steps_per_rev > engine::MAX_STEPS_PER_REV) {
                return Err(engine::job_too_slow(j));
            }
            Ok(dirs
                .iter()
                .map(|&d| {
                    let lane = engine::lane(d, jobs.clone());
                    let hi = engine::lane_steps_checked(&lane, &s).map(|(_, hi)| hi);
                    (lane_cost(&lane, &s), lane.jobs.len() as u64, hi)
                })
                .collect())
        })
        .collect();
    let n = base * dirs.len();
    let (mut costs, mut jobs, mut total) = (vec![0u64; n], vec![0u64; n], Some(0u64));
    for (i, c) in costed.into_iter().enumerate() {
        for (d, (cost, points, hi)) in c?.into_iter().enumerate() {
            costs[d * base + i] = cost;
            jobs[d * base + i] = points;
            total = total.and_then(|t| t.checked_add(hi?));
        }
    }
    if total.is_none() {
        return Err(engine::too_many_steps());
    }
    let p = plan_of(spec, &costs, &jobs, shard)?;
    let lanes = (p.lanes[0]..p.lanes[1]).into_par_iter().map(|l| lane_of(l / base, l % base)).collect();
    Ok((p, lanes))
}

impl From<&ShardInfo> for Shard {
    fn from(info: &ShardInfo) -> Shard {
        Shard { index: info.index, count: info.count }
    }
}

/// Why shards cannot be merged. The binary exits with code 2 on it.
#[derive(Debug, thiserror::Error)]
#[error("cannot merge: {0}")]
pub struct MergeError(pub String);

/// The fields of a shard's `manifest.json` the merge reads.
#[derive(Debug, Deserialize)]
struct ShardManifest {
    run_id: String,
    spec_path: Option<String>,
    spec_text: Option<String>,
    #[serde(default)]
    overrides: Overrides,
    started_utc: String,
    finished_utc: String,
    build: Build,
    host: Host,
    #[serde(default)]
    history: Vec<Event>,
    spec_toml: String,
    backend: String,
    #[serde(default)]
    precision: String,
    adapter: Option<Adapter>,
    wall_time_s: f64,
    chunks: ChunkPlan,
    shard: Option<ShardInfo>,
}

/// A shard directory given to `merge`, read and checked.
struct Given {
    dir: PathBuf,
    m: ShardManifest,
    info: ShardInfo,
}

fn read_shard(dir: &Path) -> Result<Given> {
    let bad = |why: String| MergeError(format!("{}: {why}", dir.display()));
    let mpath = dir.join(crate::format::MANIFEST_JSON);
    let text = match crate::bounded::read_text_bounded(&mpath, crate::bounded::MAX_MANIFEST_BYTES) {
        Ok(t) => t,
        Err(e) => {
            let staged = dir.file_name().map(|n| {
                let mut s = std::ffi::OsString::from(".");
                s.push(n);
                s.push(".staging");
                dir.with_file_name(s)
            });
            let why = if staged.is_some_and(|s| s.exists()) {
                "holds no manifest.json: the shard is unfinished (its run is staged beside it); run it again \
                 with `run --shard K/N --resume` (or resubmit its array task) to finish it"
                    .to_string()
            } else if e.kind() == std::io::ErrorKind::NotFound {
                format!("holds no manifest.json ({e}): not a finished shard; run or resubmit it")
            } else {
                format!("its manifest.json cannot be read: it {e}")
            };
            return Err(bad(why).into());
        }
    };
    let m: ShardManifest = serde_json::from_str(&text)
        .map_err(|e| bad(format!("manifest.json is not one of a `sweep-gpu run --shard` ({e})")))?;
    let Some(info) = m.shard.clone() else {
        return Err(bad("is a whole run, not a shard (its manifest.json has no `shard`)".into()).into());
    };
    // Every table is checked against the manifest's sizes and SHA-256; a manifest without
    // them proves nothing about the tables, so it is refused.
    if crate::rundir::verify(dir)? == crate::rundir::Verified::NoChecksums {
        return Err(bad(
            "its manifest.json lists no `files` with sizes and SHA-256, so its tables cannot be checked; run the \
             shard again"
                .into(),
        )
        .into());
    }
    Ok(Given { dir: dir.to_path_buf(), m, info })
}

/// The arithmetic a shard ran in, each part of a fallback once: `cpu f64`, `gpu f32`, or
/// `gpu f32 then cpu f64`.
fn arithmetic(m: &ShardManifest) -> String {
    let kinds = m.backend.split(" then ").map(|b| b.split([' ', ':']).next().unwrap_or(b));
    kinds.zip(m.precision.split(" then ")).map(|(k, p)| format!("{k} {p}")).collect::<Vec<_>>().join(" then ")
}

/// Refuses shards that ran in different arithmetic (a CPU and a GPU, f32 and f64, or a shard
/// that fell back part way): their values differ at the round-off of the coarser one, and a
/// merged table would mix them without a word. `merge --allow-mixed` takes them.
fn check_one_arithmetic(given: &[Given]) -> Result<()> {
    let mut by: std::collections::BTreeMap<String, Vec<String>> = Default::default();
    for g in given {
        by.entry(arithmetic(&g.m)).or_default().push(Shard::from(&g.info).to_string());
    }
    let mixed_within = by.keys().find(|a| a.contains(" then "));
    if by.len() == 1 && mixed_within.is_none() {
        return Ok(());
    }
    let list: Vec<String> = by.iter().map(|(a, s)| format!("{} on {a}", s.join(", "))).collect();
    Err(MergeError(format!(
        "the shards ran in different arithmetic ({}); their values differ at the round-off of the coarser, so \
         the merged tables would mix them: rerun the odd shards with the others' --backend (and the spec's \
         precision), or pass --allow-mixed to merge them as they are (merged_from records each shard's)",
        list.join("; ")
    ))
    .into())
}

/// Checks that `given` are the shards of one sweep, each once, all of them; returns them in
/// shard order.
fn check_cover(mut given: Vec<Given>) -> Result<Vec<Given>> {
    let first = &given[0];
    let (count, hash, build) = (first.info.count, first.info.spec_sha256.clone(), first.m.build.clone());
    for g in &given[1..] {
        let (a, b) = (first.dir.display(), g.dir.display());
        if g.info.spec_sha256 != hash {
            return Err(MergeError(format!(
                "{b} is a shard of another spec than {a} (spec_sha256 {}… and {}…); merge the shards of one spec",
                &g.info.spec_sha256[..12.min(g.info.spec_sha256.len())],
                &hash[..12.min(hash.len())]
            ))
            .into());
        }
        if g.info.count != count {
            return Err(MergeError(format!(
                "{b} is shard {} but {a} is shard {}: the shards must be of one split",
                Shard::from(&g.info),
                Shard::from(&first.info)
            ))
            .into());
        }
        if (&g.m.build.version, &g.m.build.git_commit, &g.m.build.git_dirty)
            != (&build.version, &build.git_commit, &build.git_dirty)
        {
            return Err(MergeError(format!(
                "{b} was run by sweep-gpu {} (commit {}), {a} by {} (commit {}): the rows could differ; run \
                 every shard with one build",
                g.m.build.version, g.m.build.git_commit, build.version, build.git_commit
            ))
            .into());
        }
    }
    given.sort_by_key(|g| g.info.index);
    let mut missing = Vec::new();
    let mut k = 0;
    for index in 1..=count {
        let same: Vec<&Given> = given[k..].iter().take_while(|g| g.info.index == index).collect();
        match same.len() {
            0 => missing.push(index.to_string()),
            1 => {}
            _ => {
                let dirs: Vec<String> = same.iter().map(|g| g.dir.display().to_string()).collect();
                return Err(MergeError(format!(
                    "shard {index}/{count} is given {} times: {}",
                    dirs.len(),
                    dirs.join(", ")
                ))
                .into());
            }
        }
        k += same.len();
    }
    if !missing.is_empty() {
        return Err(MergeError(format!(
            "shard{} {} of {count} missing (given: {}); run or resubmit {} and merge all {count}",
            if missing.len() > 1 { "s" } else { "" },
            missing.join(", "),
            given.iter().map(|g| g.info.index.to_string()).collect::<Vec<_>>().join(", "),
            if missing.len() > 1 { "them" } else { "it" },
        ))
        .into());
    }
    // The cuts are the spec's; shards that disagree on them were made by another rule.
    let (mut lane, mut row) = (0, 0);
    for g in &given {
        if g.info.lanes[0] != lane
            || g.info.rows[0] != row
            || g.info.total_lanes != first_total(&given).0
            || g.info.total_rows != first_total(&given).1
        {
            return Err(MergeError(format!(
                "{} holds lanes {}..{} (rows {}..{}), where lane {lane} (row {row}) was expected next",
                g.dir.display(),
                g.info.lanes[0],
                g.info.lanes[1],
                g.info.rows[0],
                g.info.rows[1]
            ))
            .into());
        }
        (lane, row) = (g.info.lanes[1], g.info.rows[1]);
    }
    let (lanes, rows) = first_total(&given);
    if lane != lanes || row != rows {
        return Err(MergeError(format!("the shards cover {lane} of {lanes} lanes ({row} of {rows} rows)")).into());
    }
    Ok(given)
}

fn first_total(given: &[Given]) -> (usize, u64) {
    (given[0].info.total_lanes, given[0].info.total_rows)
}

/// Writes table `name` of every shard into `out`: the first shard's header once, then every
/// shard's rows in order (a shard with another header is refused).
fn concatenate(name: &str, given: &[Given], out: &Path) -> Result<()> {
    let file = std::fs::File::create(out).with_context(|| format!("creating {}", out.display()))?;
    let mut w = BufWriter::new(file);
    let mut header: Option<Vec<u8>> = None;
    for g in given {
        let p = g.dir.join(name);
        let f = std::fs::File::open(&p)
            .map_err(|e| MergeError(format!("{}: {e} (the spec writes {name})", p.display())))?;
        let mut r = BufReader::with_capacity(1 << 20, f);
        let mut h = Vec::new();
        r.read_until(b'\n', &mut h).with_context(|| format!("reading {}", p.display()))?;
        match &header {
            None => {
                w.write_all(&h)?;
                header = Some(h);
            }
            Some(first) if *first != h => {
                return Err(MergeError(format!(
                    "{} has another header than {}",
                    p.display(),
                    given[0].dir.join(name).display()
                ))
                .into())
            }
            Some(_) => {}
        }
        std::io::copy(&mut r, &mut w).with_context(|| format!("copying {} into {}", p.display(), out.display()))?;
    }
    let file = w.into_inner().map_err(|e| anyhow::anyhow!("writing {}: {}", out.display(), e.error()))?;
    file.sync_all().with_context(|| format!("syncing {}", out.display()))?;
    Ok(())
}

/// Joins the shard directories `dirs` into the run directory `out` (staged beside it and
/// published whole, as a run is): the tables concatenated, `jumps.csv` and the figures made
/// from them, and a manifest equal to an unsharded run's but for its times, hosts, command
/// line, history, chunk plan and `merged_from`. `command_line` is recorded in the manifest.
pub fn merge(out: &Path, dirs: &[PathBuf], command_line: Vec<String>, allow_mixed: bool) -> Result<String> {
    let started = Instant::now();
    if dirs.is_empty() {
        return Err(MergeError("no shard directories given".into()).into());
    }
    let given = check_cover(dirs.iter().map(|d| read_shard(d)).collect::<Result<Vec<_>>>()?)?;
    if !allow_mixed {
        check_one_arithmetic(&given)?;
    }
    let same =
        |a: &Path, b: &Path| matches!((std::fs::canonicalize(a), std::fs::canonicalize(b)), (Ok(x), Ok(y)) if x == y);
    if let Some(g) = given.iter().find(|g| same(&g.dir, out)) {
        return Err(MergeError(format!(
            "the output directory {} is shard {} itself; merge into another directory",
            out.display(),
            Shard::from(&g.info)
        ))
        .into());
    }
    let first = &given[0];
    let label = format!("spec_toml of {}", first.dir.join(crate::format::MANIFEST_JSON).display());
    let mut spec = crate::spec::parse(&first.m.spec_toml, &label)?;
    if spec.sha256() != first.info.spec_sha256 {
        return Err(MergeError(format!(
            "the spec stored in {} does not hash to its spec_sha256; the manifest was edited or written by another \
             build",
            first.dir.display()
        ))
        .into());
    }
    spec.output.dir = out.to_path_buf();
    let holder = format!("pid {}, since {}: {}", std::process::id(), now_utc(), command_line.join(" "));
    let rundir = RunDir::lock(out, &holder)?;
    for n in &rundir.notes {
        eprintln!("note: {n}");
    }
    rundir.check_replaceable()?;
    let staging = rundir.fresh_staging()?;
    let made = (|| -> Result<Manifest> {
        let mut files = Vec::new();
        // The formats of the whole sweep's rows, as every shard chose them.
        let formats = spec.output.format.formats(first_total(&given).1 as usize);
        let meta = spec.file_meta();
        for (name, columns) in table_files(&spec) {
            if formats.csv {
                let p = staging.join(name);
                concatenate(name, &given, &p)?;
                files.push(FileDigest::of_top_level(&p)?);
            }
            if formats.parquet {
                let twin = crate::format::parquet_twin(name).expect("a streamed table");
                let p = staging.join(twin);
                let inputs: Vec<PathBuf> = given.iter().map(|g| g.dir.join(twin)).collect();
                if let Some(missing) = inputs.iter().find(|i| !i.is_file()) {
                    return Err(
                        MergeError(format!("{}: no such file (the spec writes {twin})", missing.display())).into()
                    );
                }
                crate::columnar::assemble(&inputs, &crate::columnar::schema(&columns)?, &p, &meta)?;
                files.push(FileDigest::of_top_level(&p)?);
            }
        }
        let law_names: Vec<&str> = spec.laws.iter().map(|l| l.name).collect();
        let continuation = spec.mode == crate::spec::Mode::Continuation;
        let found = if continuation { crate::jumps::detect_in(&staging, &law_names)? } else { Vec::new() };
        // Each jump was refined by the shard that ran its lane.
        let edges = match spec.jump_tol_rad_s {
            Some(_) if continuation => {
                let by_row: std::collections::HashMap<usize, crate::jumps::Edge> =
                    given.iter().flat_map(|g| g.info.jump_edges.iter().copied()).collect();
                let edges = found
                    .iter()
                    .map(|j| {
                        by_row.get(&j.before.point_id).copied().ok_or_else(|| {
                            MergeError(format!(
                                "no shard holds the refined edges of the {} jump after row {}",
                                j.direction.name(),
                                j.before.point_id
                            ))
                        })
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                Some(edges)
            }
            _ => None,
        };
        let jumps = match continuation {
            true => Some(crate::jumps::write(&staging, &found, edges.as_deref(), &law_names)?),
            false => None,
        };
        let table2 = if spec.output.table2 { crate::table2::write(&staging, &spec)? } else { Vec::new() };
        let chunks = ChunkPlan {
            lanes_per_chunk: given.iter().map(|g| g.m.chunks.lanes_per_chunk).max().unwrap_or(1),
            chunks: given.iter().map(|g| g.m.chunks.chunks).sum(),
        };
        let mut manifest = Manifest::new(&spec, chunks);
        for g in &given {
            for c in &g.info.chunk_stats {
                manifest.add(c);
            }
        }
        if let (Some(tol), Some(e)) = (spec.jump_tol_rad_s, &edges) {
            manifest.notes.push(crate::jumps::refinement_note(e, tol));
        }
        manifest.finish_notes(&spec);
        // The figures as the run draws them (its `[output.figures]` selection).
        let mut drawn = crate::plot::Drawn::default();
        if spec.output.figures {
            let opts = crate::plot::PlotOptions {
                selection: spec.output.figure_selection.clone(),
                run_spectra: Some(crate::plot::RunSpectra::of_spec(&spec)),
                ..crate::plot::PlotOptions::default()
            };
            match crate::plot::draw_dir(&staging, &opts) {
                Ok(d) => drawn = d,
                Err(e) => {
                    let note = format!("figures could not be drawn: {e}");
                    eprintln!("warning: {note}");
                    manifest.notes.push(note);
                }
            }
        }
        let mut notes: Vec<String> = Vec::new();
        for n in given.iter().flat_map(|g| &g.info.selection_notes) {
            if !notes.contains(n) {
                notes.push(n.clone());
            }
        }
        notes.append(&mut manifest.notes);
        manifest.notes = notes;
        let first = &given[0];
        let started_utc = given.iter().map(|g| g.m.started_utc.clone()).min().unwrap_or_default();
        manifest.run_id = format!("{}-{}", now_utc().replace([':', '-'], ""), std::process::id());
        manifest.spec_path = first.m.spec_path.clone();
        manifest.spec_text = first.m.spec_text.clone();
        manifest.overrides =
            Overrides { out: Some(out.display().to_string()), shard: None, ..first.m.overrides.clone() };
        manifest.command_line = command_line.clone();
        manifest.started_utc = started_utc;
        let adapter = first.m.adapter.clone();
        manifest.adapter = adapter.filter(|a| given.iter().all(|g| g.m.adapter.as_ref() == Some(a)));
        let merged = Event {
            command_line: Some(command_line.clone()),
            host: Some(Host::detect()),
            build_commit: Some(Build::current().git_commit),
            detail: Some(format!("{} shards", given.len())),
            ..Event::now("merged")
        };
        manifest.finished_utc = merged.utc.clone();
        manifest.history = vec![merged];
        manifest.merged_from = given
            .iter()
            .map(|g| MergedShard {
                shard: Shard::from(&g.info).to_string(),
                dir: g.dir.display().to_string(),
                run_id: g.m.run_id.clone(),
                lanes: g.info.lanes,
                rows: g.info.rows,
                started_utc: g.m.started_utc.clone(),
                finished_utc: g.m.finished_utc.clone(),
                wall_time_s: g.m.wall_time_s,
                host: g.m.host.clone(),
                backend: g.m.backend.clone(),
                precision: g.m.precision.clone(),
                adapter: g.m.adapter.clone(),
                chunks: g.m.chunks,
                history: g.m.history.clone(),
            })
            .collect();
        manifest.files = files;
        for p in jumps.iter().chain(&table2) {
            manifest.files.push(FileDigest::of_top_level(p)?);
        }
        manifest.files.extend(digest_tree(&staging, crate::format::FIGURES_DIR)?);
        manifest.files.sort_by(|a, b| a.path.cmp(&b.path));
        manifest.wall_time_s = started.elapsed().as_secs_f64();
        manifest.write(&staging)?;
        crate::plot::page::write_report(&staging, &drawn)?;
        Ok(manifest)
    })();
    let manifest = match made {
        Ok(m) => m,
        Err(e) => {
            let _ = std::fs::remove_dir_all(&staging);
            return Err(e);
        }
    };
    rundir.publish(&staging)?;
    let figures = manifest.files.iter().filter(|f| f.path.starts_with(crate::format::FIGURES_DIR)).count();
    Ok(format!(
        "merged {} shards into {}: {} rows ({} failed), {} files and {figures} figures in {:.2} s",
        given.len(),
        rundir.shown.display(),
        manifest.rows,
        manifest.failures.len(),
        manifest.files.len() - figures,
        manifest.wall_time_s
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A merge reads the shards' records (jump edges, accounting) back from JSON, and the
    /// merged files must be the single run's: every f64 comes back exactly. serde_json's
    /// default float parser is off by an ulp on some values (the first here, an objective of
    /// `fit`, checked against a build without the feature); the crate enables `float_roundtrip`.
    #[test]
    fn floats_read_back_from_json_are_the_floats_written() {
        for text in
            ["0.00019115788785334966", "0.0001911578878533497", "812.3456789012345", "2.2250738585072014e-308", "1e300"]
        {
            let v: f64 = text.parse().unwrap();
            let back: f64 = serde_json::from_str(&serde_json::to_string(&v).unwrap()).unwrap();
            assert_eq!(back.to_bits(), v.to_bits(), "{text}");
            assert_eq!(serde_json::from_str::<f64>(text).unwrap().to_bits(), v.to_bits(), "{text}");
        }
    }

    #[test]
    fn shard_numbers_are_one_based_and_bad_ones_are_named() {
        assert_eq!(Shard::parse("--shard", "2/4").unwrap(), Shard { index: 2, count: 4 });
        assert_eq!(Shard::parse("--shard", " 4 / 4 ").unwrap(), Shard { index: 4, count: 4 });
        for (text, says) in [
            ("0/4", "numbered from 1"),
            ("5/4", "from 1 to N = 4"),
            ("1/0", "from 1 to"),
            ("2", "must be K/N"),
            ("a/4", "must be K/N"),
            ("-1/4", "must be K/N"),
            ("1/4/2", "must be K/N"),
        ] {
            let e = Shard::parse("--shard", text).unwrap_err();
            let msg = e.to_string();
            assert!(msg.contains("--shard") && msg.contains(text) && msg.contains(says), "{text}: {msg}");
        }
    }

    fn spec_text(extra: &str) -> String {
        format!(
            "name = \"t\"\n[axes]\nspeed_rad_s = {{ from = 100, to = 1200, steps = 12 }}\n\
             clearance_um = [10, 20, 40]\neccentricity_um = 20\nmass_kg = 500\n[integration]\nsteps_per_rev = 256\n\
             transient_revs = 64\nrecord_revs = 64\n{extra}"
        )
    }

    fn spec(extra: &str) -> Spec {
        crate::spec::parse(&spec_text(extra), "t.toml").unwrap()
    }

    #[test]
    fn shards_cover_the_plan_once_in_whole_ensembles_balanced_by_steps() {
        let s = spec("");
        let lanes = engine::plan(&s);
        let sched = engine::schedule(&s);
        let cost = |r: std::ops::Range<usize>| lanes[r].iter().map(|l| lane_cost(l, &sched) as u128).sum::<u128>();
        let total = cost(0..lanes.len());
        let biggest = lanes.iter().map(|l| lane_cost(l, &sched)).max().unwrap();
        for n in [1, 2, 3, 4, 7, lanes.len()] {
            let cuts = boundaries(&lanes, &sched, 1, n).unwrap();
            assert_eq!((cuts.len(), cuts[0], cuts[n]), (n + 1, 0, lanes.len()));
            for k in 0..n {
                assert!(cuts[k] < cuts[k + 1], "shard {} of {n} is empty: {cuts:?}", k + 1);
                // Each shard within one lane of its share.
                let share = cost(cuts[k]..cuts[k + 1]) as f64;
                assert!((share - total as f64 / n as f64).abs() <= 1.5 * biggest as f64, "{n}: {cuts:?}");
            }
        }
        assert_eq!(boundaries(&lanes, &sched, 1, lanes.len() + 1), Err(lanes.len()));
        // Ensembles of 3 lanes: cuts at multiples of 3.
        let cuts = boundaries(&lanes, &sched, 3, 5).unwrap();
        assert!(cuts.iter().all(|c| c % 3 == 0), "{cuts:?}");
        assert_eq!(boundaries(&lanes, &sched, 3, lanes.len() / 3 + 1), Err(lanes.len() / 3));
    }

    #[test]
    fn a_shard_built_alone_is_its_slice_of_the_whole_plan() {
        for extra in ["", "mode = \"continuation\"\ndirection = \"both\"\n"] {
            let s = crate::spec::parse(&format!("{extra}{}", spec_text("")), "t.toml").unwrap();
            let lanes = engine::plan(&s);
            for n in [1, 3, 5] {
                for k in 1..=n {
                    let sh = Shard { index: k, count: n };
                    let whole = plan(&s, &lanes, sh).unwrap();
                    let (alone, own) = plan_lanes(&s, sh).unwrap();
                    assert_eq!(alone, whole, "{sh} {extra}");
                    assert_eq!(own, lanes[whole.lanes[0]..whole.lanes[1]], "{sh} {extra}");
                }
            }
        }
    }

    #[test]
    fn too_many_shards_is_an_error_naming_the_lanes() {
        let s = spec("");
        let lanes = engine::plan(&s);
        let e = plan(&s, &lanes, Shard { index: 1, count: 100 }).unwrap_err();
        assert!(e.to_string().contains("--shard") && e.to_string().contains("at most 72 shards"), "{e}");
        let p = plan(&s, &lanes, Shard { index: 4, count: 4 }).unwrap();
        assert_eq!((p.lanes[1], p.rows[1], p.total_rows), (72, 72, 72));
    }

    #[test]
    fn the_spec_hash_ignores_the_output_directory_only() {
        let a = spec("[output]\ndir = \"x\"\n");
        let b = spec("[output]\ndir = \"y/z\"\n");
        let c = spec("[output]\ndir = \"x\"\nspectra = true\n");
        assert_eq!(a.sha256(), b.sha256());
        assert_ne!(a.sha256(), c.sha256());
    }

    #[test]
    fn the_resolved_toml_parses_back_to_itself() {
        // The merge rebuilds the spec from a shard's spec_toml.
        let a = spec("[output]\ndir = \"x\"\npoincare = true\n");
        let b = crate::spec::parse(&a.to_toml(), "again").unwrap();
        assert_eq!(a.to_toml(), b.to_toml());
        assert_eq!(a.sha256(), b.sha256());
    }
}
