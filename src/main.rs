//! The `sweep-gpu` command line: a thin layer over the library.

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand, ValueEnum};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicUsize};
use std::sync::Arc;
use sweep_gpu::bounded::{read_text_bounded, MAX_MANIFEST_BYTES, MAX_SPEC_BYTES};
use sweep_gpu::error::{error_text, is_input_error, InputError};
use sweep_gpu::limits::MemoryLimit;
use sweep_gpu::model::{Bearing, ContactLaw};
use sweep_gpu::output::ensure_dir;
use sweep_gpu::plot::{AmplitudeScale, FigureSelection, PlotOptions};
use sweep_gpu::provenance::{Overrides, SpecSource};
use sweep_gpu::rundir::Verified;
use sweep_gpu::spec::{BackendChoice, Spec, SpecError};
use sweep_gpu::sweep::{Interrupted, RunOptions};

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
    Static(StaticArgs),
    /// Integrate one rotor per law at each speed and write its steady-state time history,
    /// figures and parameters (one directory per speed).
    Trace(TraceArgs),
    /// Run a sweep spec: integrate every point and write CSV tables, manifest and figures.
    ///
    /// The run is staged beside the output directory and replaces it as a whole at the end.
    /// SIGINT or SIGTERM stops it at the next chunk boundary (exit 130 or 143) with the
    /// finished chunks kept; `--resume` continues it. A second signal stops at once.
    Run(RunArgs),
    /// Identify rotor parameters from target observables: batched search (Sobol, then CMA-ES)
    /// through the sweep engine; writes fit.json, evaluations.csv, objective slices, manifest.
    Fit(FitArgs),
    /// Redraw every figure of an output directory from its CSV files alone.
    Plot {
        /// A directory written by `run`, `trace` or `static`.
        dir: PathBuf,
        /// Hold an axis at one of its values, e.g. `--fix clearance_um=40` (repeatable; the
        /// axes are speed_rad_s, clearance_um, eccentricity_um, mass_kg).
        #[arg(long, value_name = "AXIS=VALUE")]
        fix: Vec<String>,
        /// Draw one panel per value of this axis (small multiples), e.g. `--facet clearance_um`.
        #[arg(long, value_name = "AXIS")]
        facet: Option<String>,
        /// Amplitude axes and colour scales: log when the data span more than 30× (auto), or
        /// always linear or log.
        #[arg(long, value_enum, default_value = "auto")]
        amplitude_scale: AmplitudeScaleArg,
        /// Same as `--amplitude-scale log`.
        #[arg(long)]
        log_color: bool,
        /// A point_id whose x–y Poincaré section and spectra are drawn (repeatable; default:
        /// the point with the richest section, and the one with the richest spectrum). A point
        /// with no rows in spectra.csv (a failed one) is an error.
        #[arg(long = "point", value_name = "ID")]
        points: Vec<String>,
        /// Draw even if the CSV files do not match the sizes and SHA-256 in manifest.json.
        #[arg(long)]
        no_verify: bool,
    },
    /// List the GPU adapters wgpu can see, with type, backend, driver, limits and SHADER_F64.
    Info,
    /// Measure RK4 steps·instances/s and points/s of each backend on the 8-ball rotor.
    Bench {
        /// Instance counts to measure (comma-separated).
        #[arg(long, value_delimiter = ',', default_values_t = [1024usize, 16384])]
        instances: Vec<usize>,
        /// Revolutions per measurement.
        #[arg(long, default_value_t = 20)]
        revs: u32,
        /// Steps per revolution.
        #[arg(long, default_value_t = 256)]
        steps_per_rev: u32,
        /// Which backends: cpu, gpu or all.
        #[arg(long, default_value = "all")]
        backend: String,
    },
    /// Join the shard directories of a sharded run (`run --shard K/N`) into one run directory,
    /// byte for byte the files of an unsharded run (jumps.csv and figures made from the
    /// joined tables).
    Merge {
        /// The run directory to write (replaced whole, as `run` replaces its output).
        out: PathBuf,
        /// Every shard directory of the run, in any order, each once.
        #[arg(required = true, value_name = "SHARD_DIR")]
        shards: Vec<PathBuf>,
        /// Merge shards that ran in different arithmetic (CPU and GPU, f32 and f64, or a
        /// fallback part way), which is refused otherwise.
        #[arg(long)]
        allow_mixed: bool,
    },
    /// Write Slurm batch scripts for a sweep: a job array of N shards (`run --shard
    /// $SLURM_ARRAY_TASK_ID/N --resume`), a merge job after it (`--dependency=afterok`), and
    /// `submit.sh`, which submits both (`submit.sh K` resubmits shard K alone).
    Slurm(SlurmArgs),
    /// Validate a sweep spec and print its plan (points, steps, estimated time and output size).
    Check {
        /// The sweep spec (TOML).
        spec: PathBuf,
        /// Host memory the run may hold, as for `run`; a plan over it is an error.
        #[arg(long, value_parser = memory_size)]
        memory_limit: Option<u64>,
    },
}

#[derive(Args)]
struct RunArgs {
    /// The sweep spec (TOML), e.g. sweeps/quick.toml.
    #[arg(required_unless_present = "from", conflicts_with = "from")]
    spec: Option<PathBuf>,
    /// Rerun the spec stored in a run's manifest.json (its text verbatim, with the
    /// `--backend`/`--out` it was run with unless given again here).
    #[arg(long, value_name = "MANIFEST")]
    from: Option<PathBuf>,
    /// Continue the interrupted run staged for the output directory (the spec and options
    /// must be the same); starts it when none is staged.
    #[arg(long)]
    resume: bool,
    /// Backend; overrides the spec's `backend`.
    #[arg(long, value_enum)]
    backend: Option<BackendArg>,
    /// Output directory; overrides the spec's `output.dir`.
    #[arg(long)]
    out: Option<PathBuf>,
    /// At most N lanes (independent points or continuation branches) per chunk: an
    /// interrupt loses at most one chunk. Default: as many as 4 GiB of records allow.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    chunk_lanes: Option<u64>,
    /// No progress bar.
    #[arg(long, short)]
    quiet: bool,
    /// Host memory the run may hold (e.g. 8G, 512M; K/M/G/T are powers of 1024); a run
    /// estimated over it is refused before it starts. Default: the memory available.
    #[arg(long, value_parser = memory_size)]
    memory_limit: Option<u64>,
    /// Run shard K of N (1 ≤ K ≤ N, numbered as `sbatch --array=1-N` numbers
    /// SLURM_ARRAY_TASK_ID): a contiguous run of whole lanes balanced by step count, written
    /// with its own manifest to OUT.shards/K-of-N beside the run's output directory OUT
    /// (`--out` or the spec's). `merge OUT OUT.shards/*` joins the shards.
    #[arg(long, value_name = "K/N", value_parser = shard_arg)]
    shard: Option<sweep_gpu::shard::Shard>,
    /// The GPU adapter to run on, by its number in `sweep-gpu info` (from 0); the same as
    /// setting SWEEP_GPU_ADAPTER. One per process on a multi-GPU node.
    #[arg(long, value_name = "N")]
    adapter: Option<usize>,
}

/// `slurm`: the job array and merge job of a sharded sweep.
#[derive(Args)]
struct SlurmArgs {
    /// The sweep spec (TOML); its text is copied beside the scripts.
    spec: PathBuf,
    /// Number of shards (array tasks).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    shards: u64,
    /// Slurm partition of every job.
    #[arg(long)]
    partition: Option<String>,
    /// Time limit of each job (sbatch --time: minutes, HH:MM:SS, D-HH:MM, ...).
    #[arg(long)]
    time: Option<String>,
    /// GPUs per shard (`--gres=gpu:G`); each task then takes the first GPU Slurm gave it
    /// (SWEEP_GPU_ADAPTER).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    gpus_per_shard: Option<u32>,
    /// CPUs per shard (`--cpus-per-task`).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    cpus_per_shard: Option<u32>,
    /// Memory per shard (`--mem`: 8G, 16000M).
    #[arg(long)]
    mem_per_shard: Option<String>,
    /// Slurm account of every job (`--account`).
    #[arg(long)]
    account: Option<String>,
    /// Quality of service of every job (`--qos`).
    #[arg(long)]
    qos: Option<String>,
    /// Partition of the merge job, a CPU job; default --partition unless the shards ask for
    /// GPUs (then Slurm's default partition).
    #[arg(long)]
    merge_partition: Option<String>,
    /// One more `#SBATCH` option for the shards' array, e.g. `--sbatch=--constraint=a100`;
    /// repeatable.
    #[arg(long = "sbatch", value_name = "OPTION", allow_hyphen_values = true)]
    sbatch_extra: Vec<String>,
    /// Backend of every shard; overrides the spec's `backend`.
    #[arg(long, value_enum)]
    backend: Option<BackendArg>,
    /// The merged run directory; default the spec's `output.dir`. Shards go to OUT.shards/,
    /// scripts and logs to OUT.slurm/.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Where to write the scripts (default OUT.slurm beside the output directory).
    #[arg(long)]
    scripts: Option<PathBuf>,
    /// Also submit: run submit.sh (sbatch --parsable) and print the job ids.
    #[arg(long)]
    submit: bool,
}

/// `--shard K/N`.
fn shard_arg(s: &str) -> Result<sweep_gpu::shard::Shard, String> {
    sweep_gpu::shard::Shard::parse("--shard", s).map_err(|e| e.allowed)
}

#[derive(Args)]
struct FitArgs {
    /// The fit file (TOML), e.g. sweeps/fit_table2.toml.
    fit: PathBuf,
    /// Backend; overrides the base spec's `backend`.
    #[arg(long, value_enum)]
    backend: Option<BackendArg>,
    /// Output directory; overrides the fit file's `output.dir`.
    #[arg(long)]
    out: Option<PathBuf>,
    /// No progress lines.
    #[arg(long, short)]
    quiet: bool,
}

/// `--backend`: the command line's names for [`BackendChoice`] (the library's enum carries no
/// clap derive).
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum BackendArg {
    /// A usable GPU adapter if there is one, else the CPU.
    Auto,
    /// WGSL compute shaders; an error if no adapter is usable.
    Gpu,
    /// The f64 CPU reference.
    Cpu,
}

impl From<BackendArg> for BackendChoice {
    fn from(b: BackendArg) -> Self {
        match b {
            BackendArg::Auto => BackendChoice::Auto,
            BackendArg::Gpu => BackendChoice::Gpu,
            BackendArg::Cpu => BackendChoice::Cpu,
        }
    }
}

/// `--amplitude-scale`: the command line's names for [`AmplitudeScale`].
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum AmplitudeScaleArg {
    Auto,
    Linear,
    Log,
}

impl From<AmplitudeScaleArg> for AmplitudeScale {
    fn from(a: AmplitudeScaleArg) -> Self {
        match a {
            AmplitudeScaleArg::Auto => AmplitudeScale::Auto,
            AmplitudeScaleArg::Linear => AmplitudeScale::Linear,
            AmplitudeScaleArg::Log => AmplitudeScale::Log,
        }
    }
}

/// `--fix AXIS=VALUE` as an axis column and a number.
fn parse_fix(text: &str) -> Result<(String, f64), InputError> {
    let (axis, value) = text
        .split_once('=')
        .ok_or_else(|| InputError::new("--fix", text, "must be AXIS=VALUE, e.g. clearance_um=40"))?;
    let v: f64 = value.trim().parse().map_err(|_| {
        InputError::new(format!("--fix {}", axis.trim()), value, "must be a number (a value of the axis)")
    })?;
    Ok((axis.trim().to_string(), v))
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum LawChoice {
    Hertz,
    Cubic,
    Both,
}

impl LawChoice {
    /// The paper's law(s) this choice names.
    fn laws(self) -> Vec<ContactLaw> {
        let name = self.to_possible_value().expect("no variant is skipped");
        ContactLaw::paper_laws(name.get_name()).expect("the choices are the library's words")
    }
}

/// `static`: the cases are every (law, mass, clearance) of the flags' lists, or of a spec's
/// laws and axes; the bearing is the SKF 6312 with any flag's value, or the spec's.
#[derive(Args)]
#[command(allow_negative_numbers = true)]
struct StaticArgs {
    /// Output directory for the Fig. 3/4 CSV files and figures.
    #[arg(long, default_value = "out/static")]
    out: PathBuf,
    /// Take bearing, laws, rotor gravity and the cases from this sweep spec: one case per
    /// (law, mass_kg, clearance_um) of its axes (speed and eccentricity do not enter statics).
    #[arg(long, value_name = "FILE", conflicts_with_all = ["mass_kg", "clearance_um", "law", "n_balls",
        "ball_diameter_mm", "inner_race_radius_mm", "outer_race_radius_mm", "inner_conformity",
        "outer_conformity", "elastic_modulus_gpa", "poisson_ratio", "contact_pressure_limit_mpa", "gravity_m_s2"])]
    spec: Option<PathBuf>,
    /// Write one row per case to this CSV file.
    #[arg(long, value_name = "FILE")]
    csv: Option<PathBuf>,
    /// Rotor mass(es) in kg (comma-separated).
    #[arg(long, value_delimiter = ',', default_values_t = [500.0])]
    mass_kg: Vec<f64>,
    /// Radial internal clearance(s) 2δ0 in µm (comma-separated).
    #[arg(long, value_delimiter = ',', default_values_t = [20.0])]
    clearance_um: Vec<f64>,
    /// Contact law(s), with the paper's per-ball coefficients.
    #[arg(long, value_enum, default_value = "both")]
    law: LawChoice,
    /// Gravity along +y, m/s².
    #[arg(long, default_value_t = 9.81)]
    gravity_m_s2: f64,
    /// Number of balls (default: SKF 6312's 8).
    #[arg(long)]
    n_balls: Option<u32>,
    /// Ball diameter, mm (default 22.02).
    #[arg(long)]
    ball_diameter_mm: Option<f64>,
    /// Inner raceway radius at the groove bottom, mm (default 36.81).
    #[arg(long)]
    inner_race_radius_mm: Option<f64>,
    /// Outer raceway radius at the groove bottom, mm (default 58.835).
    #[arg(long)]
    outer_race_radius_mm: Option<f64>,
    /// Inner groove conformity, groove radius / ball diameter (default 0.52).
    #[arg(long)]
    inner_conformity: Option<f64>,
    /// Outer groove conformity (default 0.53).
    #[arg(long)]
    outer_conformity: Option<f64>,
    /// Young's modulus of balls and rings, GPa (default 207).
    #[arg(long)]
    elastic_modulus_gpa: Option<f64>,
    /// Poisson's ratio of balls and rings (default 0.3).
    #[arg(long)]
    poisson_ratio: Option<f64>,
    /// Contact pressure limit, MPa (default 4200, ISO 76).
    #[arg(long)]
    contact_pressure_limit_mpa: Option<f64>,
}

#[derive(Args)]
#[command(allow_negative_numbers = true)]
struct TraceArgs {
    /// Contact law(s), with the paper's per-ball coefficients.
    #[arg(long, value_enum, default_value = "both")]
    law: LawChoice,
    /// Shaft speed(s) ω in rad/s (comma-separated): one directory per speed,
    /// OUT/trace_<speed>rad_s/ with trace.csv, figures/ and manifest.json.
    #[arg(long, value_delimiter = ',', required = true)]
    speed_rad_s: Vec<f64>,
    /// Rotor mass in kg.
    #[arg(long, default_value_t = 500.0)]
    mass_kg: f64,
    /// Viscous damping in N·s/m.
    #[arg(long, default_value_t = 5000.0)]
    damping_n_s_per_m: f64,
    /// Mass offset (eccentricity) in µm.
    #[arg(long, default_value_t = 20.0)]
    eccentricity_um: f64,
    /// Radial internal clearance 2δ0 in µm.
    #[arg(long, default_value_t = 20.0)]
    clearance_um: f64,
    /// Steps per shaft revolution (raised to the stability floor when below it).
    #[arg(long, default_value_t = 256)]
    steps_per_rev: u32,
    /// Revolutions of transient discarded before recording.
    #[arg(long, default_value_t = 300)]
    transient_revs: u64,
    /// Revolutions recorded.
    #[arg(long, default_value_t = 20)]
    record_revs: u64,
    /// Output directory.
    #[arg(long, default_value = "out/trace")]
    out: PathBuf,
}

/// Makes SIGINT and SIGTERM ask a run to stop (the returned flag holds the signal number);
/// a second one ends the process at once with 128 + its number.
fn stop_on_signals() -> Result<Arc<AtomicUsize>> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let stop = Arc::new(AtomicUsize::new(0));
    let armed = Arc::new(AtomicBool::new(false));
    for sig in [SIGINT, SIGTERM] {
        // Registered first, so it sees the flag as it was before this signal.
        signal_hook::flag::register_conditional_shutdown(sig, 128 + sig, armed.clone())?;
        signal_hook::flag::register(sig, armed.clone())?;
        signal_hook::flag::register_usize(sig, stop.clone(), sig as usize)?;
    }
    Ok(stop)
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

/// `--memory-limit`: a size such as `8G` (clap reports a bad one with exit code 2).
fn memory_size(s: &str) -> Result<u64, String> {
    sweep_gpu::limits::parse_size(s)
}

/// The command line as the manifests record it (UTF-8 text, JSON): an argument that is not
/// UTF-8 is an input error naming it, not a panic in `std::env::args`.
fn command_line() -> Result<Vec<String>, InputError> {
    std::env::args_os()
        .enumerate()
        .map(|(i, a)| {
            a.into_string().map_err(|a| {
                InputError::new(
                    format!("argument {i}"),
                    format!("{:?}", a.to_string_lossy()),
                    "is not valid UTF-8; the manifest records the command line as UTF-8 text, so paths and \
                     values must be UTF-8 (rename the directory or file)",
                )
            })
        })
        .collect()
}

fn run(cli: Cli) -> Result<()> {
    command_line()?;
    // A SWEEP_GPU_ADAPTER that is not a number is refused, never ignored.
    sweep_gpu::gpu::adapter_index_from_env()?;
    match cli.command {
        Command::Static(a) => static_cmd(&a),
        Command::Trace(a) => trace_cmd(&a),
        Command::Run(a) => run_cmd(a),
        Command::Fit(a) => {
            let mut fit = sweep_gpu::fit::load(&a.fit)?;
            if let Some(b) = a.backend {
                fit.base.backend = BackendChoice::from(b);
            }
            if let Some(o) = a.out {
                fit.out = o;
            }
            println!("{}", sweep_gpu::fit::run(&fit, command_line()?, a.quiet)?);
            Ok(())
        }
        Command::Plot { dir, fix, facet, amplitude_scale, log_color, points, no_verify } => {
            let selection = FigureSelection {
                fix: fix.iter().map(|f| parse_fix(f)).collect::<Result<_, _>>()?,
                facet,
                amplitude_scale: if log_color { AmplitudeScale::Log } else { amplitude_scale.into() },
            };
            let opts = PlotOptions { selection, points, ..PlotOptions::default() };
            // Held while drawing: a run replacing `dir` waits for it.
            let _reading = sweep_gpu::rundir::read_lock(&dir)?;
            sweep_gpu::output::remove_stale_temporaries(&dir.join(sweep_gpu::format::FIGURES_DIR));
            if !no_verify {
                match sweep_gpu::rundir::verify(&dir)? {
                    Verified::NoChecksums => eprintln!(
                        "note: {} predates checksums; the CSV files are not verified",
                        dir.join(sweep_gpu::format::MANIFEST_JSON).display()
                    ),
                    // A run's tables without its manifest: drawn, but not silently.
                    Verified::NoManifest
                        if [sweep_gpu::format::POINTS_CSV, sweep_gpu::format::POINTS_PARQUET]
                            .iter()
                            .any(|t| dir.join(t).is_file()) =>
                    {
                        eprintln!(
                            "warning: {} has no manifest.json, so its tables are drawn unverified (they may be edited \
                             or of several runs)",
                            dir.display()
                        )
                    }
                    Verified::NoManifest | Verified::Files(_) => {}
                }
            }
            let drawn = sweep_gpu::plot::draw_dir(&dir, &opts)?;
            let files = &drawn.files;
            if files.is_empty() {
                return Err(InputError::new(
                    "DIR",
                    dir.display(),
                    "must hold points.csv, trace.csv or the static CSV files",
                )
                .into());
            }
            println!("wrote {} figures into {}", files.len(), dir.join(sweep_gpu::format::FIGURES_DIR).display());
            let page = sweep_gpu::plot::page::write_report(&dir, &drawn)?;
            println!("wrote {}", page.display());
            Ok(())
        }
        Command::Info => {
            let adapters = sweep_gpu::gpu::list_adapters();
            if adapters.is_empty() {
                println!("no GPU adapters (install a Vulkan driver; mesa-vulkan-drivers gives llvmpipe)");
            }
            for (i, a) in adapters.iter().enumerate() {
                println!("{i}: {a}");
            }
            Ok(())
        }
        Command::Merge { out, shards, allow_mixed } => {
            println!("{}", sweep_gpu::shard::merge(&out, &shards, command_line()?, allow_mixed)?);
            Ok(())
        }
        Command::Slurm(a) => slurm_cmd(&a),
        Command::Bench { instances, revs, steps_per_rev, backend } => {
            bench_cmd(&instances, revs, steps_per_rev, &backend)
        }
        Command::Check { spec, memory_limit } => {
            let spec = load_spec(&spec)?;
            print!("{}", sweep_gpu::sweep::check_limited(&spec, &MemoryLimit::from_flag(memory_limit))?);
            Ok(())
        }
    }
}

/// `run`: the spec from a file or a manifest, the command-line overrides, then the sweep.
fn run_cmd(a: RunArgs) -> Result<()> {
    // The text, its name in messages, the spec path recorded, the overrides so far.
    let (text, label, path, mut overrides) = match (&a.spec, &a.from) {
        (Some(p), _) => {
            let text = read_text_bounded(p, MAX_SPEC_BYTES)
                .map_err(|source| SpecError::Io { path: p.display().to_string(), source })?;
            (text, p.display().to_string(), Some(p.display().to_string()), Overrides::default())
        }
        (None, Some(m)) => from_manifest(m)?,
        (None, None) => unreachable!("clap requires one"),
    };
    let mut spec = sweep_gpu::spec::parse(&text, &label)?;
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
    if let Some(b) = &overrides.backend {
        spec.backend = BackendChoice::from_name(b)
            .ok_or_else(|| InputError::new("overrides.backend", b, "must be auto, gpu or cpu"))?;
    }
    if let Some(sh) = a.shard {
        overrides.shard = Some(sh.to_string());
    }
    let shard = match &overrides.shard {
        Some(s) => Some(sweep_gpu::shard::Shard::parse("overrides.shard", s)?),
        None => None,
    };
    if let Some(o) = &overrides.out {
        spec.output.dir = PathBuf::from(o);
    }
    if let Some(sh) = shard {
        // The output directory is the whole run's; its shards go beside it.
        spec.output.dir = sweep_gpu::shard::shards_dir(&spec.output.dir).join(sh.dir_name());
    }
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

/// The spec text stored in a run's manifest.json, a name for it in messages, the original
/// spec path and the overrides it was run with.
fn from_manifest(path: &std::path::Path) -> Result<(String, String, Option<String>, Overrides)> {
    let bad = |why: String| InputError::new("--from", path.display(), why);
    let text = read_text_bounded(path, MAX_MANIFEST_BYTES).map_err(|e| bad(format!("cannot be read: {e}")))?;
    let m: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| bad(format!("is not a manifest.json of `sweep-gpu run`: {e}")))?;
    let spec = m["spec_text"].as_str().or(m["spec_toml"].as_str()).ok_or_else(|| {
        bad("holds no spec_text (it was written by a sweep-gpu before 0.1 provenance); rerun its spec file".into())
    })?;
    let overrides: Overrides = serde_json::from_value(m["overrides"].clone()).unwrap_or_default();
    let original = m["spec_path"].as_str().map(str::to_string);
    let label = format!("{} (spec_text of {})", original.as_deref().unwrap_or("spec"), path.display());
    Ok((spec.to_string(), label, original, overrides))
}

/// `slurm`: writes the scripts (and submits them with `--submit`).
fn slurm_cmd(a: &SlurmArgs) -> Result<()> {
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

fn bench_cmd(instances: &[usize], revs: u32, steps_per_rev: u32, which: &str) -> Result<()> {
    sweep_gpu::bench::table(instances, revs, steps_per_rev, which, &mut |line| println!("{line}"))
}

fn load_spec(path: &std::path::Path) -> Result<Spec> {
    Ok(sweep_gpu::spec::load(path)?)
}

fn trace_cmd(a: &TraceArgs) -> Result<()> {
    let laws = a.law.laws();
    let request = sweep_gpu::trace::TraceRequest {
        laws,
        mass_kg: a.mass_kg,
        damping_n_s_per_m: a.damping_n_s_per_m,
        eccentricity_um: a.eccentricity_um,
        clearance_um: a.clearance_um,
        settings: sweep_gpu::trace::TraceSettings {
            speed_rad_s: a.speed_rad_s.first().copied().unwrap_or(f64::NAN),
            steps_per_rev: a.steps_per_rev,
            transient_revs: a.transient_revs,
            record_revs: a.record_revs,
        },
    };
    let dirs = sweep_gpu::trace::write_speeds(&request, &a.speed_rad_s, &a.out, command_line()?, &mut |line| {
        println!("{line}")
    })?;
    for d in dirs {
        println!("Wrote {} (trace.csv, manifest.json, figures/, report.html)", d.display());
    }
    Ok(())
}

/// `static`: the bearing and cases from the flags or the spec, the report, the cases' CSV.
fn static_cmd(a: &StaticArgs) -> Result<()> {
    use sweep_gpu::statics::static_cases;
    let (bearing, laws, gravity, masses, clearances) = match &a.spec {
        Some(path) => {
            let spec = load_spec(path)?;
            let laws: Vec<ContactLaw> = spec.laws.iter().map(|l| l.law).collect();
            (spec.bearing, laws, spec.gravity_m_s2, spec.mass_kg, spec.clearance_um)
        }
        None => {
            let mut b = Bearing::SKF_6312;
            let set = |slot: &mut f64, v: Option<f64>| {
                if let Some(v) = v {
                    *slot = v
                }
            };
            if let Some(n) = a.n_balls {
                b.n_balls = n;
            }
            set(&mut b.ball_diameter_mm, a.ball_diameter_mm);
            set(&mut b.inner_race_radius_mm, a.inner_race_radius_mm);
            set(&mut b.outer_race_radius_mm, a.outer_race_radius_mm);
            set(&mut b.inner_conformity, a.inner_conformity);
            set(&mut b.outer_conformity, a.outer_conformity);
            set(&mut b.elastic_modulus_gpa, a.elastic_modulus_gpa);
            set(&mut b.poisson_ratio, a.poisson_ratio);
            set(&mut b.contact_pressure_limit_mpa, a.contact_pressure_limit_mpa);
            // The library names the field; the command line names its flag.
            b.validate("").map_err(|e| InputError { key: format!("--{}", e.key.replace('_', "-")), ..e })?;
            let laws = a.law.laws();
            (b, laws, a.gravity_m_s2, a.mass_kg.clone(), a.clearance_um.clone())
        }
    };
    let cases = static_cases(&bearing, &laws, gravity, &masses, &clearances).map_err(|e| {
        // The library names its argument; the command line names its flag (or the spec).
        let key = match (&a.spec, e.key.as_str()) {
            (Some(_), "cases") => "--spec".to_string(),
            (None, "cases") => "--mass-kg".to_string(),
            (_, k) => format!("--{}", k.replace('_', "-")),
        };
        InputError { key, ..e }
    })?;
    ensure_dir(&a.out)?;
    print!("{}", sweep_gpu::report::static_report(&bearing, &cases, &a.out)?);
    if let Some(csv) = &a.csv {
        if let Some(parent) = csv.parent().filter(|p| !p.as_os_str().is_empty()) {
            ensure_dir(parent)?;
        }
        sweep_gpu::report::write_cases_csv(csv, &cases)?;
        println!("Wrote {} ({} cases)", csv.display(), cases.len());
    }
    figures(&a.out)
}

/// Draws the figures of an output directory and its report.html, and says where they are.
fn figures(dir: &std::path::Path) -> Result<()> {
    sweep_gpu::output::remove_stale_temporaries(dir);
    sweep_gpu::output::remove_stale_temporaries(&dir.join(sweep_gpu::format::FIGURES_DIR));
    let drawn = sweep_gpu::plot::draw_dir(dir, &PlotOptions::default())?;
    println!("Wrote {} figures into {}", drawn.files.len(), dir.join(sweep_gpu::format::FIGURES_DIR).display());
    println!("Wrote {}", sweep_gpu::plot::page::write_report(dir, &drawn)?.display());
    Ok(())
}
