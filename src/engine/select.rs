//! Which backend runs a spec: `backend = auto | gpu | cpu` and `precision = f32 | f64 | auto`
//! resolved against the adapter present ([`decide`], pure, so that adapters this machine lacks
//! can be tried in tests), with the refusals and the adapter recorded in the manifest, and the
//! cost lines `check` prints for the backends a spec may run on ([`Backend::estimate`]).

use super::gpu::GpuBackend;
use super::simd::CpuSimdBackend;
use super::{Backend, PlanTotals};
use crate::error::InputError;
use crate::gpu::shader::unsupported_law;
use crate::gpu::sizing::check_limits;
use crate::gpu::{AdapterChoice, AdapterSummary, GpuContext, GpuError};
use crate::model::Precision;
use crate::provenance::Adapter;
use crate::spec::{BackendChoice, NamedLaw, PrecisionChoice, Spec};
use anyhow::Result;
use std::sync::Arc;

/// A backend chosen for a spec, with the adapter it runs on and notes on the choice.
pub struct Selected {
    pub backend: Box<dyn Backend + Send>,
    pub adapter: Option<Adapter>,
    /// How the backend was chosen, for the manifest (and the console unless `--quiet`).
    pub notes: Vec<String>,
    /// Where the run does less than the spec could have had, printed even under `--quiet`
    /// (and kept in the manifest with the notes).
    pub warnings: Vec<String>,
}

/// Where a spec runs, as [`decide`] settles it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Decision {
    /// The f64 CPU path.
    Cpu,
    /// The adapter offered, with the kernel's precision.
    Gpu(Precision),
}

/// A [`Decision`] with its notes and warnings (see [`Selected`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Decided {
    pub decision: Decision,
    pub notes: Vec<String>,
    pub warnings: Vec<String>,
}

/// The kernel precision of `choice` on `adapter` for `laws`, with a warning where `auto` had
/// to take f32. `f64` on an adapter without SHADER_F64, or for a law with no f64 kernel, is
/// an input error that names the adapter and the key.
pub fn gpu_precision(
    choice: PrecisionChoice,
    laws: &[NamedLaw],
    adapter: &AdapterSummary,
) -> Result<(Precision, Option<String>), InputError> {
    let no_f64_law = laws.iter().find_map(|l| unsupported_law(Precision::F64, &l.law).map(|why| (l.name, why)));
    let name = format!("`{}` ({})", adapter.name, adapter.backend);
    match choice {
        PrecisionChoice::F32 => Ok((Precision::F32, None)),
        PrecisionChoice::F64 => {
            if let Some((_, why)) = no_f64_law {
                return Err(InputError::new("precision", "\"f64\"", why));
            }
            if !adapter.shader_f64 {
                return Err(InputError::new(
                    "precision",
                    "\"f64\"",
                    format!(
                        "needs an adapter with SHADER_F64 (64-bit floats in shaders); adapter {name} has none \
                         (Metal never has it); use precision = \"f32\" or \"auto\", backend = \"cpu\" \
                         (the f64 reference), or another adapter (`sweep-gpu info`, --adapter)"
                    ),
                ));
            }
            Ok((Precision::F64, None))
        }
        PrecisionChoice::Auto => match (adapter.shader_f64, no_f64_law) {
            (true, None) => Ok((Precision::F64, None)),
            (false, _) => Ok((
                Precision::F32,
                Some(format!(
                    "precision \"auto\": f32 on adapter {name}, which has no SHADER_F64 (64-bit floats in \
                     shaders); for f64 use backend = \"cpu\" or an adapter with it"
                )),
            )),
            (true, Some((law, _))) => Ok((
                Precision::F32,
                Some(format!(
                    "precision \"auto\": f32, since law `{law}` has no f64 kernel (no pow() for f64 in WGSL)"
                )),
            )),
        },
    }
}

/// Where `spec`'s `backend` and `precision` run, given the adapter the environment yields
/// (`adapter`, or why there is none), whether the user named one (`named`: `--adapter`,
/// `SWEEP_GPU_ADAPTER`, `WGPU_ADAPTER_NAME`), and the tangent vectors the kernel carries
/// (`tangents`, for the adapter's limits: [`check_limits`]).
///
/// `auto` takes a hardware GPU adapter (discrete, integrated or virtual) when one is usable
/// for the spec's precision and laws, else the CPU; a software adapter such as llvmpipe is
/// used only when named or with `backend = "gpu"`, since the CPU path is as fast there.
/// `gpu` with no usable adapter, and `auto` with a named adapter that is not usable, are input
/// errors (exit code 2): a request the user made explicitly is never quietly dropped.
pub fn decide(
    backend: BackendChoice,
    precision: PrecisionChoice,
    laws: &[NamedLaw],
    adapter: Result<&AdapterSummary, &GpuError>,
    named: bool,
    tangents: usize,
) -> Result<Decided, InputError> {
    let cpu = |notes: Vec<String>| Decided { decision: Decision::Cpu, notes, warnings: Vec::new() };
    if backend == BackendChoice::Cpu {
        return Ok(cpu(Vec::new()));
    }
    let refusal = |why: String| -> Result<Decided, InputError> {
        match (backend, named) {
            (BackendChoice::Gpu, _) => Err(InputError::new(
                "backend",
                "\"gpu\"",
                format!("needs a usable GPU adapter: {why}; use \"cpu\" or \"auto\""),
            )),
            (_, true) => Err(InputError::new(
                "backend",
                "\"auto\"",
                format!(
                    "the adapter named by --adapter, SWEEP_GPU_ADAPTER, WGPU_ADAPTER_NAME or Slurm's GPUs is not usable: \
                     {why}; name another (`sweep-gpu info`), unset it to let auto choose, or use \"cpu\""
                ),
            )),
            _ => Ok(cpu(vec![format!("auto: using the CPU ({why})")])),
        }
    };
    if precision == PrecisionChoice::F64 {
        if let Some(why) = laws.iter().find_map(|l| unsupported_law(Precision::F64, &l.law)) {
            return refusal(why.into());
        }
    }
    let adapter = match adapter {
        Ok(a) => a,
        Err(e) => return refusal(format!("no usable GPU adapter: {e}")),
    };
    if backend == BackendChoice::Auto && adapter.device_type == "Cpu" && !named {
        return refusal(format!("only the software adapter `{}` was found", adapter.name));
    }
    if let Err(e) = check_limits(&adapter.limits, tangents) {
        return refusal(format!("adapter `{}`: {e}", adapter.name));
    }
    let (p, warning) = match gpu_precision(precision, laws, adapter) {
        Ok(p) => p,
        // auto with f64 asked: the CPU is f64, so it meets the request.
        Err(_) if backend == BackendChoice::Auto && !named => {
            return refusal(format!("adapter `{}` has no SHADER_F64 for precision = \"f64\"", adapter.name))
        }
        Err(e) => return Err(e),
    };
    Ok(Decided {
        decision: Decision::Gpu(p),
        notes: vec![format!("adapter: {}, precision {}", adapter.name, p.wgsl())],
        warnings: warning.into_iter().collect(),
    })
}

/// The adapter choice for `spec`: the environment's, restricted to SHADER_F64 adapters when
/// the spec asks for f64, and whether the user (or Slurm, with the GPUs it gave the job) named
/// an adapter. An unreadable `SLURM_*_GPUS` is an input error here, where a GPU is wanted.
fn adapter_choice(spec: &Spec) -> Result<(AdapterChoice, bool), InputError> {
    let slurm_gpus = crate::gpu::slurm_gpus_from_env()?;
    let env = AdapterChoice { slurm_gpus, ..AdapterChoice::from_env() };
    let named = env.name_contains.is_some() || env.index.is_some() || env.slurm_gpus.is_some();
    Ok((AdapterChoice { require_f64: spec.precision == PrecisionChoice::F64, ..env }, named))
}

/// The backend a spec asks for, and notes on how it was chosen ([`decide`]).
pub fn select_backend(spec: &Spec) -> Result<Selected> {
    let cpu = |d: Decided| Selected {
        backend: Box::new(CpuSimdBackend::new()),
        adapter: None,
        notes: d.notes,
        warnings: d.warnings,
    };
    if spec.backend == BackendChoice::Cpu {
        return Ok(cpu(Decided { decision: Decision::Cpu, notes: Vec::new(), warnings: Vec::new() }));
    }
    let (choice, named) = adapter_choice(spec)?;
    let ctx = GpuContext::new(&choice);
    let tangents = spec.integration.lyapunov.vectors();
    let decided = decide(spec.backend, spec.precision, &spec.laws, ctx.as_ref().map(|c| &c.summary), named, tangents)?;
    let (Decision::Gpu(precision), Ok(ctx)) = (decided.decision, ctx) else { return Ok(cpu(decided)) };
    let s = &ctx.summary;
    let adapter = Adapter {
        name: s.name.clone(),
        device_type: s.device_type.clone(),
        api: s.backend.clone(),
        driver: s.driver.clone(),
        driver_info: s.driver_info.clone(),
    };
    let mut notes = decided.notes;
    notes.extend(ctx.chosen_by.as_ref().map(|why| format!("adapter chosen by {why}")));
    Ok(Selected {
        backend: Box::new(GpuBackend::new(Arc::new(ctx), precision)),
        adapter: Some(adapter),
        notes,
        warnings: decided.warnings,
    })
}

/// The cost lines of `check` for `spec`'s plan with `totals`: the CPU's, and the GPU's (on the
/// adapter the environment names, whether or not `auto` would take it) unless the spec asks
/// for the CPU.
pub fn estimates(spec: &Spec, totals: &PlanTotals) -> (String, Option<String>) {
    let cpu = CpuSimdBackend::new().estimate(spec, totals);
    let gpu = (spec.backend != BackendChoice::Cpu).then(|| {
        let ctx = adapter_choice(spec)
            .map_err(|e| e.to_string())
            .and_then(|(choice, _)| GpuContext::new(&choice).map_err(|e| e.to_string()));
        let opened = ctx.and_then(|c| {
            let (p, _) = gpu_precision(spec.precision, &spec.laws, &c.summary).map_err(|e| e.to_string())?;
            Ok(GpuBackend::new(Arc::new(c), p))
        });
        match opened {
            Ok(g) => g.estimate(spec, totals),
            Err(e) => format!("gpu: not available ({e})"),
        }
    });
    (cpu, gpu)
}

#[cfg(test)]
mod tests {
    //! [`decide`] over a table of adapters this machine does not have: their features and
    //! limits as wgpu reports them, mocked.
    use super::*;
    use crate::model::ContactLaw;

    fn adapter(name: &str, device_type: &str, backend: &str, shader_f64: bool, limits: wgpu::Limits) -> AdapterSummary {
        AdapterSummary {
            name: name.into(),
            device_type: device_type.into(),
            backend: backend.into(),
            driver: String::new(),
            driver_info: String::new(),
            shader_f64,
            limits,
        }
    }

    /// Metal (Apple M2, no f64), DX12 with and without f64, Vulkan NVIDIA, llvmpipe (software,
    /// f64), and a downlevel GL adapter with 4 storage buffers per stage.
    fn table() -> Vec<AdapterSummary> {
        let d = wgpu::Limits::defaults;
        vec![
            adapter("Apple M2", "IntegratedGpu", "Metal", false, d()),
            adapter("NVIDIA GeForce RTX 4090", "DiscreteGpu", "Dx12", true, d()),
            adapter("Intel(R) UHD Graphics 770", "IntegratedGpu", "Dx12", false, d()),
            adapter("NVIDIA H100 80GB HBM3", "DiscreteGpu", "Vulkan", true, d()),
            adapter("llvmpipe (LLVM 19.1.7, 256 bits)", "Cpu", "Vulkan", true, d()),
            adapter("ANGLE (old GL)", "IntegratedGpu", "Gl", false, wgpu::Limits::downlevel_defaults()),
        ]
    }

    fn law(name: &'static str, law: ContactLaw) -> NamedLaw {
        NamedLaw { name, law, coefficients: [0.0; 3] }
    }

    #[test]
    fn precision_follows_the_adapter_and_the_laws() {
        let hertz = [law("hertz", ContactLaw::PAPER_HERTZ)];
        let power = [law("hertz", ContactLaw::PAPER_HERTZ), law("p", ContactLaw::Power { k: 1e9, n: 1.4 })];
        use Decision::{Cpu, Gpu};
        use Precision::{F32, F64};
        // (adapter, backend, precision, laws) -> decision, or the key of the input error.
        let auto = BackendChoice::Auto;
        let gpu = BackendChoice::Gpu;
        let cases: Vec<(usize, BackendChoice, PrecisionChoice, &[NamedLaw], Result<Decision, &str>)> = vec![
            // Metal: f32 always; f64 never on the GPU.
            (0, auto, PrecisionChoice::Auto, &hertz, Ok(Gpu(F32))),
            (0, gpu, PrecisionChoice::Auto, &hertz, Ok(Gpu(F32))),
            (0, gpu, PrecisionChoice::F32, &hertz, Ok(Gpu(F32))),
            (0, gpu, PrecisionChoice::F64, &hertz, Err("precision")),
            (0, auto, PrecisionChoice::F64, &hertz, Ok(Cpu)), // the CPU is f64
            // DX12 with SHADER_F64: f64 where every law has an f64 kernel.
            (1, auto, PrecisionChoice::Auto, &hertz, Ok(Gpu(F64))),
            (1, auto, PrecisionChoice::Auto, &power, Ok(Gpu(F32))),
            (1, gpu, PrecisionChoice::F64, &power, Err("backend")),
            (1, auto, PrecisionChoice::F64, &power, Ok(Cpu)),
            (1, gpu, PrecisionChoice::F64, &hertz, Ok(Gpu(F64))),
            // DX12 without it.
            (2, auto, PrecisionChoice::Auto, &hertz, Ok(Gpu(F32))),
            (2, gpu, PrecisionChoice::F64, &hertz, Err("precision")),
            // Vulkan NVIDIA.
            (3, auto, PrecisionChoice::Auto, &power, Ok(Gpu(F32))),
            (3, auto, PrecisionChoice::F32, &hertz, Ok(Gpu(F32))),
            (3, auto, PrecisionChoice::Auto, &hertz, Ok(Gpu(F64))),
            // llvmpipe: auto leaves the software adapter for the CPU path; gpu takes it, in f64.
            (4, auto, PrecisionChoice::Auto, &hertz, Ok(Cpu)),
            (4, gpu, PrecisionChoice::Auto, &hertz, Ok(Gpu(F64))),
            // Too few storage buffers: auto goes to the CPU, gpu is refused.
            (5, auto, PrecisionChoice::F32, &hertz, Ok(Cpu)),
            (5, gpu, PrecisionChoice::F32, &hertz, Err("backend")),
        ];
        let adapters = table();
        for (i, (a, backend, precision, laws, want)) in cases.into_iter().enumerate() {
            let got = decide(backend, precision, laws, Ok(&adapters[a]), false, 0);
            let what = format!("case {i}: {} {backend:?} {precision:?} {} laws", adapters[a].name, laws.len());
            match (got, want) {
                (Ok(d), Ok(w)) => {
                    assert_eq!(d.decision, w, "{what}: {d:?}");
                    // auto precision that had to take f32 says so, in a warning (not a note).
                    let fell_back = precision == PrecisionChoice::Auto && w == Gpu(F32);
                    assert_eq!(d.warnings.len(), fell_back as usize, "{what}: {d:?}");
                    if w == Cpu && backend == auto {
                        assert!(d.notes[0].starts_with("auto: using the CPU"), "{what}: {d:?}");
                    }
                }
                (Err(e), Err(key)) => {
                    let msg = e.to_string();
                    assert_eq!(e.key, key, "{what}: {msg}");
                    if key == "precision" {
                        assert!(msg.contains(&adapters[a].name) && msg.contains("SHADER_F64"), "{what}: {msg}");
                    }
                }
                (got, want) => panic!("{what}: got {got:?}, want {want:?}"),
            }
        }
    }

    #[test]
    fn the_warning_names_the_adapter_and_the_cause() {
        let hertz = [law("hertz", ContactLaw::PAPER_HERTZ)];
        let metal = &table()[0];
        let d = decide(BackendChoice::Auto, PrecisionChoice::Auto, &hertz, Ok(metal), false, 0).unwrap();
        assert!(d.warnings[0].contains("f32 on adapter `Apple M2` (Metal)") && d.warnings[0].contains("SHADER_F64"));
        assert_eq!(d.notes, ["adapter: Apple M2, precision f32"]);
        let power = [law("p", ContactLaw::Power { k: 1e9, n: 1.4 })];
        let (p, w) = gpu_precision(PrecisionChoice::Auto, &power, &table()[3]).unwrap();
        assert_eq!(p, Precision::F32);
        assert!(w.unwrap().contains("law `p` has no f64 kernel"));
    }

    #[test]
    fn a_named_adapter_is_never_dropped_for_the_cpu() {
        let hertz = [law("hertz", ContactLaw::PAPER_HERTZ)];
        let t = table();
        // Named llvmpipe: auto takes it.
        let d = decide(BackendChoice::Auto, PrecisionChoice::F64, &hertz, Ok(&t[4]), true, 4).unwrap();
        assert_eq!(d.decision, Decision::Gpu(Precision::F64));
        // Named Metal with f64: the input error names the adapter, not a quiet CPU run.
        let e = decide(BackendChoice::Auto, PrecisionChoice::F64, &hertz, Ok(&t[0]), true, 0).unwrap_err();
        assert!(e.to_string().contains("Apple M2"), "{e}");
        // Named, but no adapter matched.
        let none = GpuError::NoAdapter("no compute-capable adapter matches name `quadro`".into());
        let e = decide(BackendChoice::Auto, PrecisionChoice::F32, &hertz, Err(&none), true, 0).unwrap_err();
        assert!(e.to_string().contains("quadro") && e.to_string().contains("--adapter"), "{e}");
        // Not named, none there: the CPU, with the reason noted.
        let d = decide(BackendChoice::Auto, PrecisionChoice::F32, &hertz, Err(&none), false, 0).unwrap();
        assert_eq!(d.decision, Decision::Cpu);
        // Tangent vectors need 8 storage buffers: an adapter with 6 runs plain sweeps only.
        let six = adapter(
            "six",
            "DiscreteGpu",
            "Vulkan",
            true,
            wgpu::Limits { max_storage_buffers_per_shader_stage: 6, ..wgpu::Limits::defaults() },
        );
        assert!(decide(BackendChoice::Gpu, PrecisionChoice::F32, &hertz, Ok(&six), false, 0).is_ok());
        let e = decide(BackendChoice::Gpu, PrecisionChoice::F32, &hertz, Ok(&six), false, 1).unwrap_err();
        assert!(e.to_string().contains("max_storage_buffers_per_shader_stage is 6, the kernel needs 8"), "{e}");
    }
}
