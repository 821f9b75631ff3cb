//! `run`: the spec from a file or a manifest, the command-line overrides, then the sweep.

use super::{command_line, memory_size, stop_on_signals, BackendArg};
use anyhow::Result;
use clap::Args;
use std::path::PathBuf;
use sweep_gpu::bounded::{read_text_bounded, MAX_MANIFEST_BYTES, MAX_SPEC_BYTES};
use sweep_gpu::error::InputError;
use sweep_gpu::limits::MemoryLimit;
use sweep_gpu::provenance::{Overrides, SpecSource};
use sweep_gpu::shard::Shard;
use sweep_gpu::spec::{BackendChoice, Spec, SpecError};
use sweep_gpu::sweep::RunOptions;

#[derive(Args)]
pub struct RunArgs {
    /// The sweep spec (TOML), e.g. sweeps/quick.toml.
    #[arg(required_unless_present = "from", conflicts_with = "from")]
    pub spec: Option<PathBuf>,
    /// Rerun the spec stored in a run's manifest.json (its text verbatim, with the
    /// `--backend`/`--out` it was run with unless given again here).
    #[arg(long, value_name = "MANIFEST")]
    pub from: Option<PathBuf>,
    /// Continue the interrupted run staged for the output directory (the spec and options
    /// must be the same); starts it when none is staged.
    #[arg(long)]
    pub resume: bool,
    /// Backend; overrides the spec's `backend`.
    #[arg(long, value_enum)]
    pub backend: Option<BackendArg>,
    /// Output directory; overrides the spec's `output.dir`.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// At most N lanes (independent points or continuation branches) per chunk: an
    /// interrupt loses at most one chunk. Default: as many as 4 GiB of records allow.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    pub chunk_lanes: Option<u64>,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
    /// Host memory the run may hold (e.g. 8G, 512M; K/M/G/T are powers of 1024); a run
    /// estimated over it is refused before it starts. Default: the memory available.
    #[arg(long, value_parser = memory_size)]
    pub memory_limit: Option<u64>,
    /// Run shard K of N (1 ≤ K ≤ N, numbered as `sbatch --array=1-N` numbers
    /// SLURM_ARRAY_TASK_ID): a contiguous run of whole lanes balanced by step count, written
    /// with its own manifest to OUT.shards/K-of-N beside the run's output directory OUT
    /// (`--out` or the spec's). `merge OUT OUT.shards/*` joins the shards.
    #[arg(long, value_name = "K/N", value_parser = shard_arg)]
    pub shard: Option<Shard>,
    /// The GPU adapter to run on, by its number in `sweep-gpu info` (from 0); the same as
    /// setting SWEEP_GPU_ADAPTER. One per process on a multi-GPU node.
    #[arg(long, value_name = "N")]
    pub adapter: Option<usize>,
}

/// `--shard K/N`.
pub fn shard_arg(s: &str) -> Result<Shard, String> {
    Shard::parse("--shard", s).map_err(|e| e.allowed)
}

/// `run`: the spec from a file or a manifest, the command-line overrides, then the sweep.
pub fn run(a: RunArgs) -> Result<()> {
    // The text, its name in messages, the spec path recorded, the overrides so far, and for
    // a manifest the resolved spec it recorded.
    let (text, label, path, mut overrides, recorded) = match (&a.spec, &a.from) {
        (Some(p), _) => {
            let text = read_text_bounded(p, MAX_SPEC_BYTES)
                .map_err(|source| SpecError::Io { path: p.display().to_string(), source })?;
            (text, p.display().to_string(), Some(p.display().to_string()), Overrides::default(), None)
        }
        (None, Some(m)) => {
            let s = from_manifest(m)?;
            (s.text, s.label, s.spec_path, s.overrides, Some((m, s.spec_toml)))
        }
        (None, None) => unreachable!("clap requires one"),
    };
    let mut spec = sweep_gpu::spec::parse(&text, &label)?;
    // The spec text (a file anyone can edit) is trusted only when it, run with its stored
    // overrides, is the resolved spec the manifest recorded.
    if let Some((m, spec_toml)) = recorded {
        let mut rerun = spec.clone();
        apply(&mut rerun, &overrides)?;
        if rerun.to_toml() != spec_toml {
            return Err(InputError::new(
                "--from",
                m.display(),
                "holds a spec_text that, with its overrides, does not give its spec_toml (the manifest was \
                 edited, or written by another version of sweep-gpu); rerun the spec file itself",
            )
            .into());
        }
    }
    if let Some(b) = a.backend {
        overrides.backend = Some(BackendChoice::from(b).name().to_string());
    }
    match &a.out {
        Some(o) => overrides.out = Some(o.display().to_string()),
        // A manifest (a file anyone can edit) does not send a rerun outside the working
        // directory: its stored `out` must be relative and free of `..`.
        None => {
            if let Some(o) = overrides.out.as_deref().filter(|o| {
                let p = std::path::Path::new(o);
                p.is_absolute() || p.components().any(|c| c == std::path::Component::ParentDir)
            }) {
                return Err(InputError::new(
                    "overrides.out",
                    format!("{o:?}"),
                    "a manifest's stored output directory must be relative and without `..` to be taken by \
                     `run --from`; give --out to say where the rerun goes",
                )
                .into());
            }
        }
    }
    if let Some(sh) = a.shard {
        overrides.shard = Some(sh.to_string());
    }
    let shard = apply(&mut spec, &overrides)?;
    if let Some(n) = a.adapter {
        std::env::set_var(sweep_gpu::gpu::ADAPTER_ENV, n.to_string());
    }
    let opts = RunOptions {
        quiet: a.quiet,
        resume: a.resume,
        chunk_lanes: a.chunk_lanes.map(|n| usize::try_from(n).unwrap_or(usize::MAX)),
        stop: Some(stop_on_signals()?),
        source: SpecSource { text: Some(text), path, overrides, command_line: command_line()? },
        memory_limit: MemoryLimit::from_flag(a.memory_limit),
        shard,
        ..RunOptions::default()
    };
    let summary = sweep_gpu::sweep::run_with(&spec, &opts)?;
    println!("{summary}");
    Ok(())
}

/// Applies `overrides` to `spec`: the backend, the output directory, and for a shard its
/// directory beside the run's (which it returns).
fn apply(spec: &mut Spec, overrides: &Overrides) -> Result<Option<Shard>> {
    if let Some(b) = &overrides.backend {
        spec.backend = BackendChoice::from_name(b)
            .ok_or_else(|| InputError::new("overrides.backend", b, "must be auto, gpu or cpu"))?;
    }
    let shard = match &overrides.shard {
        Some(s) => Some(Shard::parse("overrides.shard", s)?),
        None => None,
    };
    if let Some(o) = &overrides.out {
        spec.output.dir = PathBuf::from(o);
    }
    if let Some(sh) = shard {
        // The output directory is the whole run's; its shards go beside it.
        spec.output.dir = sweep_gpu::shard::shards_dir(&spec.output.dir).join(sh.dir_name());
    }
    Ok(shard)
}

/// What `run --from` takes from a run's manifest.json.
struct Stored {
    /// The spec text as the run read it, and a name for it in messages.
    text: String,
    label: String,
    /// The original spec path, the overrides the run had, and the resolved spec it ran.
    spec_path: Option<String>,
    overrides: Overrides,
    spec_toml: String,
}

/// The spec of a run's manifest.json (its `spec_text`; `spec_toml` for manifests before
/// provenance), with the overrides it was run with.
fn from_manifest(path: &std::path::Path) -> Result<Stored> {
    let bad = |why: String| InputError::new("--from", path.display(), why);
    let text = read_text_bounded(path, MAX_MANIFEST_BYTES).map_err(|e| bad(format!("cannot be read: {e}")))?;
    let m: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| bad(format!("is not a manifest.json of `sweep-gpu run`: {e}")))?;
    let spec_toml = m["spec_toml"]
        .as_str()
        .ok_or_else(|| bad("holds no spec_toml: it is not a manifest.json of `sweep-gpu run`".into()))?;
    let spec = m["spec_text"].as_str().unwrap_or(spec_toml);
    let overrides: Overrides = serde_json::from_value(m["overrides"].clone()).unwrap_or_default();
    let spec_path = m["spec_path"].as_str().map(str::to_string);
    let label = format!("{} (spec_text of {})", spec_path.as_deref().unwrap_or("spec"), path.display());
    Ok(Stored { text: spec.to_string(), label, spec_path, overrides, spec_toml: spec_toml.to_string() })
}
