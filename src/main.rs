//! The `sweep-gpu` command line: a thin layer over the library. The subcommands, each with its
//! arguments beside its handler, are in `src/cli/`.

mod cli;

use anyhow::Result;
use clap::{Parser, Subcommand};
use std::process::ExitCode;
use sweep_gpu::exit::{error_text, is_input_error};
use sweep_gpu::stop::Interrupted;

#[derive(Parser)]
#[command(name = "sweep-gpu", version, about = "Nonlinear rotor–ball-bearing dynamics over whole parameter grids")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Reproduce the paper's statics (§2): per-ball laws, Eq. 3 comparison, Hertz contacts,
    /// Fig. 3/4 data; and the static equilibrium (sag, stiffness, natural frequencies) of any
    /// cases, from flags or a spec.
    Static(cli::statics::StaticArgs),
    /// Integrate one rotor per law at each speed and write its steady-state time history,
    /// figures and parameters (one directory per speed).
    Trace(cli::trace::TraceArgs),
    /// Run a sweep spec: integrate every point and write CSV tables, manifest and figures.
    ///
    /// The run is staged beside the output directory and replaces it as a whole at the end.
    /// SIGINT or SIGTERM stops it at the next chunk boundary (exit 130 or 143) with the
    /// finished chunks kept; `--resume` continues it. A second signal stops at once.
    Run(cli::run::RunArgs),
    /// Identify rotor parameters from target observables: batched search (Sobol, then CMA-ES)
    /// through the sweep engine; writes fit.json, evaluations.csv, objective slices, manifest.
    Fit(cli::fit::FitArgs),
    /// Redraw every figure of an output directory from its CSV files alone.
    Plot(cli::plot::PlotArgs),
    /// List the GPU adapters wgpu can see, with type, backend, driver, limits and SHADER_F64.
    Info,
    /// Measure RK4 steps·instances/s and points/s of each backend on the 8-ball rotor.
    Bench(cli::tools::BenchArgs),
    /// Join the shard directories of a sharded run (`run --shard K/N`) into one run directory,
    /// byte for byte the files of an unsharded run (jumps.csv and figures made from the
    /// joined tables).
    Merge(cli::tools::MergeArgs),
    /// Write Slurm batch scripts for a sweep: a job array of N shards (`run --shard
    /// $SLURM_ARRAY_TASK_ID/N --resume`), a merge job after it (`--dependency=afterok`), and
    /// `submit.sh`, which submits both (`submit.sh K` resubmits shard K alone).
    Slurm(cli::slurm::SlurmArgs),
    /// Validate a sweep spec and print its plan (points, steps, estimated time and output size).
    Check(cli::tools::CheckArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    sweep_gpu::gpu::set_runtime_dir();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            if let Some(i) = e.downcast_ref::<Interrupted>() {
                eprintln!("{e:#}");
                return ExitCode::from((128 + i.signal).clamp(0, 255) as u8);
            }
            eprintln!("error: {}", error_text(&e));
            if is_input_error(&e) {
                ExitCode::from(2)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    cli::command_line()?;
    // A SWEEP_GPU_ADAPTER that is not a number is refused, never ignored.
    sweep_gpu::gpu::adapter_index_from_env()?;
    match cli.command {
        Command::Static(a) => cli::statics::run(&a),
        Command::Trace(a) => cli::trace::run(&a),
        Command::Run(a) => cli::run::run(a),
        Command::Fit(a) => cli::fit::run(a),
        Command::Plot(a) => cli::plot::run(a),
        Command::Info => cli::tools::info(),
        Command::Merge(a) => cli::tools::merge(&a),
        Command::Slurm(a) => cli::slurm::run(&a),
        Command::Bench(a) => cli::tools::bench(&a),
        Command::Check(a) => cli::tools::check(&a),
    }
}
