//! Which backend runs a spec: `backend = auto | gpu | cpu` resolved against the adapters
//! present (with the refusals and the adapter recorded in the manifest), and the cost lines
//! `check` prints for the backends a spec may run on ([`Backend::estimate`]).

use super::gpu::GpuBackend;
use super::simd::CpuSimdBackend;
use super::{Backend, PlanTotals};
use crate::error::InputError;
use crate::gpu::shader::unsupported_law;
use crate::gpu::{AdapterChoice, GpuContext};
use crate::model::Precision;
use crate::provenance::Adapter;
use crate::spec::{BackendChoice, Spec};
use anyhow::Result;
use std::sync::Arc;

/// A backend chosen for a spec, with the adapter it runs on and notes on the choice.
pub struct Selected {
    pub backend: Box<dyn Backend + Send>,
    pub adapter: Option<Adapter>,
    pub notes: Vec<String>,
}

/// The backend a spec asks for, and notes on how it was chosen.
///
/// `auto` takes a hardware GPU adapter (discrete, integrated or virtual) when one is usable
/// for the spec's precision and laws, else the CPU; a software adapter such as llvmpipe is
/// used only when named (`--backend gpu`, `WGPU_ADAPTER_NAME`, or its number in
/// `SWEEP_GPU_ADAPTER` / `--adapter`), since the CPU path is as
/// fast there. `gpu` with no usable adapter is an input error (exit code 2).
pub fn select_backend(spec: &Spec) -> Result<Selected> {
    let cpu = |notes| Selected { backend: Box::new(CpuSimdBackend::new()), adapter: None, notes };
    if spec.backend == BackendChoice::Cpu {
        return Ok(cpu(Vec::new()));
    }
    let choice = AdapterChoice { require_f64: spec.precision == Precision::F64, ..AdapterChoice::from_env() };
    let refusal = |why: String| -> Result<Selected> {
        match spec.backend {
            BackendChoice::Gpu => Err(InputError::new(
                "backend",
                "\"gpu\"",
                format!("needs a usable GPU adapter: {why}; use \"cpu\" or \"auto\""),
            )
            .into()),
            _ => Ok(cpu(vec![format!("auto: using the CPU ({why})")])),
        }
    };
    if let Some(why) = spec.laws.iter().find_map(|l| unsupported_law(spec.precision, &l.law)) {
        return refusal(why.into());
    }
    let ctx = match GpuContext::new(&choice) {
        Ok(c) => c,
        Err(e) => return refusal(format!("no usable GPU adapter: {e}")),
    };
    let named = choice.name_contains.is_some() || choice.index.is_some();
    if spec.backend == BackendChoice::Auto && ctx.summary.device_type == "Cpu" && !named {
        return refusal(format!("only the software adapter `{}` was found", ctx.summary.name));
    }
    let s = &ctx.summary;
    let adapter = Adapter {
        name: s.name.clone(),
        device_type: s.device_type.clone(),
        api: s.backend.clone(),
        driver: s.driver.clone(),
        driver_info: s.driver_info.clone(),
    };
    let notes = vec![format!("adapter: {}", s.name)];
    Ok(Selected { backend: Box::new(GpuBackend::new(Arc::new(ctx), spec.precision)), adapter: Some(adapter), notes })
}

/// The cost lines of `check` for `spec`'s plan with `totals`: the CPU's, and the GPU's (on the
/// adapter the environment names, whether or not `auto` would take it) unless the spec asks
/// for the CPU.
pub fn estimates(spec: &Spec, totals: &PlanTotals) -> (String, Option<String>) {
    let cpu = CpuSimdBackend::new().estimate(spec, totals);
    let gpu = (spec.backend != BackendChoice::Cpu).then(|| match GpuBackend::open(spec.precision) {
        Ok(g) => g.estimate(spec, totals),
        Err(e) => format!("gpu: not available ({e})"),
    });
    (cpu, gpu)
}
