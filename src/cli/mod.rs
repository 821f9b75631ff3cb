//! The subcommands of the `sweep-gpu` binary, one file each: its arguments beside its
//! handler. Here, what several of them share: the names of `--backend` and `--law`, sizes,
//! the command line as manifests record it, signals, spec loading and figure drawing.

pub mod fit;
pub mod plot;
pub mod run;
pub mod slurm;
pub mod statics;
pub mod tools;
pub mod trace;

use anyhow::Result;
use clap::ValueEnum;
use std::sync::atomic::{AtomicBool, AtomicUsize};
use std::sync::Arc;
use sweep_gpu::error::InputError;
use sweep_gpu::model::ContactLaw;
use sweep_gpu::plot::PlotOptions;
use sweep_gpu::spec::{BackendChoice, Spec};

/// `--backend`: the command line's names for [`BackendChoice`] (the library's enum carries no
/// clap derive).
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BackendArg {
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

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LawChoice {
    Hertz,
    Cubic,
    Both,
}

impl LawChoice {
    /// The paper's law(s) this choice names.
    pub fn laws(self) -> Vec<ContactLaw> {
        let name = self.to_possible_value().expect("no variant is skipped");
        ContactLaw::paper_laws(name.get_name()).expect("the choices are the library's words")
    }
}

/// `--memory-limit`: a size such as `8G` (clap reports a bad one with exit code 2).
pub fn memory_size(s: &str) -> Result<u64, String> {
    sweep_gpu::limits::parse_size(s)
}

/// The command line as the manifests record it (UTF-8 text, JSON): an argument that is not
/// UTF-8 is an input error naming it, not a panic in `std::env::args`.
pub fn command_line() -> Result<Vec<String>, InputError> {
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

/// Makes SIGINT and SIGTERM ask a run to stop (the returned flag holds the signal number);
/// a second one ends the process at once with 128 + its number.
pub fn stop_on_signals() -> Result<Arc<AtomicUsize>> {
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

/// The spec at `path`, read and validated.
pub fn load_spec(path: &std::path::Path) -> Result<Spec> {
    Ok(sweep_gpu::spec::load(path)?)
}

/// Draws the figures of an output directory and its report.html, and says where they are.
pub fn figures(dir: &std::path::Path) -> Result<()> {
    sweep_gpu::output::remove_stale_temporaries(dir);
    sweep_gpu::output::remove_stale_temporaries(&dir.join(sweep_gpu::format::FIGURES_DIR));
    let drawn = sweep_gpu::plot::draw_dir(dir, &PlotOptions::default())?;
    println!("Wrote {} figures into {}", drawn.files.len(), dir.join(sweep_gpu::format::FIGURES_DIR).display());
    println!("Wrote {}", sweep_gpu::plot::page::write_report(dir, &drawn)?.display());
    Ok(())
}
