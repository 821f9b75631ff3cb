//! `slurm`: the job array and merge job of a sharded sweep, written (and submitted).

use super::BackendArg;
use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;
use sweep_gpu::bounded::{read_text_bounded, MAX_SPEC_BYTES};
use sweep_gpu::spec::{BackendChoice, SpecError};

/// `slurm`: the job array and merge job of a sharded sweep.
#[derive(Args)]
pub struct SlurmArgs {
    /// The sweep spec (TOML); its text is copied beside the scripts.
    pub spec: PathBuf,
    /// Number of shards (array tasks).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub shards: u64,
    /// Slurm partition of every job.
    #[arg(long)]
    pub partition: Option<String>,
    /// Time limit of each job (sbatch --time: minutes, HH:MM:SS, D-HH:MM, ...).
    #[arg(long)]
    pub time: Option<String>,
    /// GPUs per shard (`--gres=gpu:G`); each task then takes the first GPU Slurm gave it
    /// (SWEEP_GPU_ADAPTER).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub gpus_per_shard: Option<u32>,
    /// CPUs per shard (`--cpus-per-task`).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub cpus_per_shard: Option<u32>,
    /// Memory per shard (`--mem`: 8G, 16000M).
    #[arg(long)]
    pub mem_per_shard: Option<String>,
    /// Slurm account of every job (`--account`).
    #[arg(long)]
    pub account: Option<String>,
    /// Quality of service of every job (`--qos`).
    #[arg(long)]
    pub qos: Option<String>,
    /// Partition of the merge job, a CPU job; default --partition unless the shards ask for
    /// GPUs (then Slurm's default partition).
    #[arg(long)]
    pub merge_partition: Option<String>,
    /// One more `#SBATCH` option for the shards' array, e.g. `--sbatch=--constraint=a100`;
    /// repeatable.
    #[arg(long = "sbatch", value_name = "OPTION", allow_hyphen_values = true)]
    pub sbatch_extra: Vec<String>,
    /// Backend of every shard; overrides the spec's `backend`.
    #[arg(long, value_enum)]
    pub backend: Option<BackendArg>,
    /// The merged run directory; default the spec's `output.dir`. Shards go to OUT.shards/,
    /// scripts and logs to OUT.slurm/.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Where to write the scripts (default OUT.slurm beside the output directory).
    #[arg(long)]
    pub scripts: Option<PathBuf>,
    /// Also submit: run submit.sh (sbatch --parsable) and print the job ids.
    #[arg(long)]
    pub submit: bool,
}

/// `slurm`: writes the scripts (and submits them with `--submit`).
pub fn run(a: &SlurmArgs) -> Result<()> {
    let text = read_text_bounded(&a.spec, MAX_SPEC_BYTES)
        .map_err(|source| SpecError::Io { path: a.spec.display().to_string(), source })?;
    let mut spec = sweep_gpu::spec::parse(&text, &a.spec.display().to_string())?;
    if let Some(b) = a.backend {
        spec.backend = b.into();
    }
    let job = sweep_gpu::slurm::SlurmJob {
        spec_text: text,
        shards: usize::try_from(a.shards).unwrap_or(usize::MAX),
        partition: a.partition.clone(),
        time: a.time.clone(),
        gpus_per_shard: a.gpus_per_shard,
        cpus_per_shard: a.cpus_per_shard,
        mem_per_shard: a.mem_per_shard.clone(),
        account: a.account.clone(),
        qos: a.qos.clone(),
        merge_partition: a.merge_partition.clone(),
        sbatch_extra: a.sbatch_extra.clone(),
        backend: a.backend.map(BackendChoice::from),
        out: a.out.clone().unwrap_or_else(|| spec.output.dir.clone()),
        scripts: a.scripts.clone(),
        binary: std::env::current_exe().context("locating the sweep-gpu binary")?,
        workdir: std::env::current_dir().context("reading the working directory")?,
    };
    let w = sweep_gpu::slurm::write(&job, &spec)?;
    println!("wrote {}, {} and {}", w.shards_sbatch.display(), w.merge_sbatch.display(), w.submit.display());
    println!("shards go to {}/K-of-{}, the merged run to {}", w.shards_dir.display(), job.shards, w.out.display());
    if a.submit {
        let out = std::process::Command::new(&w.submit)
            .output()
            .with_context(|| format!("running {}", w.submit.display()))?;
        if !out.status.success() {
            anyhow::bail!(
                "{} failed ({}): {}",
                w.submit.display(),
                out.status,
                String::from_utf8_lossy(&out.stderr).trim()
            );
        }
        print!("{}", String::from_utf8_lossy(&out.stdout));
    } else {
        println!("submit with: {}", w.submit.display());
    }
    Ok(())
}
