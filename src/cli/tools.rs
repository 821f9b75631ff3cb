//! The small subcommands: `info` (adapters), `bench` (throughput), `merge` (shards into one
//! run) and `check` (a spec's plan).

use super::{command_line, load_spec, memory_size};
use anyhow::Result;
use clap::Args;
use std::path::PathBuf;
use sweep_gpu::limits::MemoryLimit;

/// Lists the GPU adapters wgpu can see.
pub fn info() -> Result<()> {
    let adapters = sweep_gpu::gpu::list_adapters();
    if adapters.is_empty() {
        println!("no GPU adapters (install a Vulkan driver; mesa-vulkan-drivers gives llvmpipe)");
    }
    for (i, a) in adapters.iter().enumerate() {
        println!("{i}: {a}");
    }
    Ok(())
}

/// `bench`: instance counts, revolutions, steps and backends measured.
#[derive(Args)]
pub struct BenchArgs {
    /// Instance counts to measure (comma-separated).
    #[arg(long, value_delimiter = ',', default_values_t = [1024usize, 16384])]
    pub instances: Vec<usize>,
    /// Revolutions per measurement.
    #[arg(long, default_value_t = 20)]
    pub revs: u32,
    /// Steps per revolution.
    #[arg(long, default_value_t = 256)]
    pub steps_per_rev: u32,
    /// Which backends: cpu, gpu or all.
    #[arg(long, default_value = "all")]
    pub backend: String,
}

/// Prints the throughput table.
pub fn bench(a: &BenchArgs) -> Result<()> {
    sweep_gpu::bench::table(&a.instances, a.revs, a.steps_per_rev, &a.backend, &mut |line| println!("{line}"))
}

/// `merge`: the run directory and its shards.
#[derive(Args)]
pub struct MergeArgs {
    /// The run directory to write (replaced whole, as `run` replaces its output).
    pub out: PathBuf,
    /// Every shard directory of the run, in any order, each once.
    #[arg(required = true, value_name = "SHARD_DIR")]
    pub shards: Vec<PathBuf>,
    /// Merge shards that ran in different arithmetic (CPU and GPU, f32 and f64, or a
    /// fallback part way), which is refused otherwise.
    #[arg(long)]
    pub allow_mixed: bool,
}

/// Joins the shards into one run directory.
pub fn merge(a: &MergeArgs) -> Result<()> {
    println!("{}", sweep_gpu::shard::merge(&a.out, &a.shards, command_line()?, a.allow_mixed)?);
    Ok(())
}

/// `check`: the spec and the memory it may hold.
#[derive(Args)]
pub struct CheckArgs {
    /// The sweep spec (TOML).
    pub spec: PathBuf,
    /// Host memory the run may hold, as for `run`; a plan over it is an error.
    #[arg(long, value_parser = memory_size)]
    pub memory_limit: Option<u64>,
}

/// Validates the spec and prints its plan.
pub fn check(a: &CheckArgs) -> Result<()> {
    let spec = load_spec(&a.spec)?;
    print!("{}", sweep_gpu::check::check_limited(&spec, &MemoryLimit::from_flag(a.memory_limit))?);
    Ok(())
}
