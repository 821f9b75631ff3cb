//! `fit`: the fit file, with `--backend` and `--out` over it, then the search.

use super::{command_line, BackendArg};
use anyhow::Result;
use clap::Args;
use std::path::PathBuf;
use sweep_gpu::spec::BackendChoice;

/// `fit`: rotor parameters identified from target observables.
#[derive(Args)]
pub struct FitArgs {
    /// The fit file (TOML), e.g. sweeps/fit_table2.toml.
    pub fit: PathBuf,
    /// Backend; overrides the base spec's `backend`.
    #[arg(long, value_enum)]
    pub backend: Option<BackendArg>,
    /// Output directory; overrides the fit file's `output.dir`.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// No progress lines.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Loads the fit file, applies the flags and runs the fit.
pub fn run(a: FitArgs) -> Result<()> {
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
