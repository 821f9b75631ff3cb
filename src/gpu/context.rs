//! GPU adapter discovery and selection, device creation (SHADER_F64 when present), and the error type `GpuError` of the whole `gpu` module.

use std::sync::{Arc, Mutex, OnceLock};

/// Everything that can go wrong on the GPU path, in words a user can act on.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error("no GPU adapter found: {0}")]
    NoAdapter(String),
    #[error("adapter `{0}` does not support 64-bit floats (SHADER_F64); use f32 or another adapter")]
    NoF64(String),
    #[error("could not open a device on adapter `{adapter}`: {reason}")]
    DeviceRequest { adapter: String, reason: String },
    #[error("shader error:\n{0}")]
    Shader(String),
    #[error("GPU validation error: {0}")]
    Validation(String),
    #[error("GPU out of memory: {0}")]
    OutOfMemory(String),
    #[error("GPU internal error: {0}")]
    Internal(String),
    #[error("GPU device lost: {0}")]
    DeviceLost(String),
    #[error("reading results back from the GPU failed: {0}")]
    Readback(String),
    #[error("invalid batch input: {0}")]
    InvalidInput(String),
    #[error("batch exceeds adapter limits: {0}")]
    Limits(String),
    #[error(
        "device step counter of lane {lane} is {got}, expected {expected}: the driver cut the \
         kernel's loops short (llvmpipe stops them after 65535 iterations); results discarded"
    )]
    StepCountMismatch { lane: usize, expected: u64, got: u64 },
}

impl GpuError {
    fn from_wgpu(e: wgpu::Error) -> Self {
        // The description is often just "Validation Error"; the cause chain has the words.
        fn chain(top: String, source: &(dyn std::error::Error + 'static)) -> String {
            let mut s = top;
            let mut cur: Option<&(dyn std::error::Error + 'static)> = Some(source);
            while let Some(c) = cur {
                let t = c.to_string();
                if !s.contains(&t) {
                    s.push_str(": ");
                    s.push_str(&t);
                }
                cur = c.source();
            }
            s
        }
        match e {
            wgpu::Error::OutOfMemory { source } => GpuError::OutOfMemory(chain(String::new(), source.as_ref())),
            wgpu::Error::Validation { description, source } => {
                GpuError::Validation(chain(description, source.as_ref()))
            }
            wgpu::Error::Internal { description, source } => GpuError::Internal(chain(description, source.as_ref())),
        }
    }
}

/// One adapter, as the `info` listing shows it.
#[derive(Clone, Debug)]
pub struct AdapterSummary {
    pub name: String,
    /// "DiscreteGpu", "IntegratedGpu", "Cpu", ...
    pub device_type: String,
    /// "Vulkan", "Metal", "Dx12", "Gl", ...
    pub backend: String,
    pub driver: String,
    pub driver_info: String,
    /// SHADER_F64 supported (needed by the f64 kernel).
    pub shader_f64: bool,
    /// The adapter's limits (buffer and binding sizes in bytes), which the device is opened
    /// with and `sizing::check_limits` judges.
    pub limits: wgpu::Limits,
}

impl AdapterSummary {
    fn of(adapter: &wgpu::Adapter) -> Self {
        let info = adapter.get_info();
        AdapterSummary {
            name: info.name,
            device_type: format!("{:?}", info.device_type),
            backend: format!("{:?}", info.backend),
            driver: info.driver,
            driver_info: info.driver_info,
            shader_f64: adapter.features().contains(wgpu::Features::SHADER_F64),
            limits: adapter.limits(),
        }
    }
}

impl std::fmt::Display for AdapterSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} [{} / {}] driver {} {} | f64: {} | max buffer {} MiB, max storage binding {} MiB, \
             {} storage buffers/stage, {} workgroups/dim, {} invocations/workgroup",
            self.name,
            self.device_type,
            self.backend,
            self.driver,
            self.driver_info,
            if self.shader_f64 { "yes" } else { "no" },
            self.limits.max_buffer_size >> 20,
            self.limits.max_storage_buffer_binding_size >> 20,
            self.limits.max_storage_buffers_per_shader_stage,
            self.limits.max_compute_workgroups_per_dimension,
            self.limits.max_compute_invocations_per_workgroup,
        )
    }
}

fn instance() -> wgpu::Instance {
    wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env())
}

fn compute_capable(a: &wgpu::Adapter) -> bool {
    a.get_downlevel_capabilities().flags.contains(wgpu::DownlevelFlags::COMPUTE_SHADERS)
}

/// All adapters wgpu can see (for an `info` listing), compute-capable or not.
pub fn list_adapters() -> Vec<AdapterSummary> {
    let inst = instance();
    pollster::block_on(inst.enumerate_adapters(wgpu::Backends::all())).iter().map(AdapterSummary::of).collect()
}

/// How to pick an adapter.
#[derive(Clone, Debug, Default)]
pub struct AdapterChoice {
    /// Case-insensitive substring of the adapter name (e.g. from `WGPU_ADAPTER_NAME`).
    pub name_contains: Option<String>,
    /// Refuse adapters without SHADER_F64.
    pub require_f64: bool,
    /// This adapter of the list `sweep-gpu info` prints (numbered from 0), e.g. from
    /// [`ADAPTER_ENV`]: one GPU per process on a multi-GPU node.
    pub index: Option<usize>,
    /// The GPUs Slurm gave this job or step, by their numbers on the node
    /// (`SLURM_STEP_GPUS`, else `SLURM_JOB_GPUS`), when no adapter is named: the first of
    /// them is taken ([`slurm_position`] maps it to wgpu's list).
    pub slurm_gpus: Option<Vec<usize>>,
}

/// The GPU numbers in Slurm's `SLURM_STEP_GPUS` (else `SLURM_JOB_GPUS`): `Ok(None)` when
/// neither is set, an error naming the variable when it is not a list of numbers and ranges
/// (`0,2-3`).
pub fn slurm_gpus_from_env() -> Result<Option<Vec<usize>>, crate::error::InputError> {
    for var in ["SLURM_STEP_GPUS", "SLURM_JOB_GPUS"] {
        match std::env::var(var) {
            Ok(v) if !v.trim().is_empty() => return parse_slurm_gpus(var, &v).map(Some),
            _ => {}
        }
    }
    Ok(None)
}

/// The GPU numbers of `value`, Slurm's list of numbers and ranges (`0,2-3`) in variable `var`.
pub fn parse_slurm_gpus(var: &str, value: &str) -> Result<Vec<usize>, crate::error::InputError> {
    let bad = || {
        crate::error::InputError::new(
            var,
            format!("\"{value}\""),
            format!(
                "must be GPU numbers such as `0,2-3` as Slurm writes them; or set {ADAPTER_ENV} to the adapter number"
            ),
        )
    };
    let mut gpus = Vec::new();
    for part in value.split(',') {
        let part = part.trim();
        let (a, b) = part.split_once('-').unwrap_or((part, part));
        let (a, b): (usize, usize) = (a.parse().map_err(|_| bad())?, b.parse().map_err(|_| bad())?);
        if b < a {
            return Err(bad());
        }
        gpus.extend(a..=b);
    }
    Ok(gpus)
}

/// Where the first of Slurm's `gpus` (numbers on the node) sits among the `visible` GPU
/// adapters wgpu lists, and why. With cgroup `ConstrainDevices` a job sees only its own GPUs,
/// so as many as it was given, numbered from 0; without it, the whole node, in node order.
/// Any other count fits neither numbering and is an error that says so.
pub fn slurm_position(gpus: &[usize], visible: usize) -> Result<(usize, String), String> {
    let Some(&first) = gpus.first() else { return Err("Slurm named no GPU".into()) };
    let max = gpus.iter().copied().max().unwrap_or(first);
    if visible == gpus.len() {
        Ok((0, format!("Slurm GPU {first}: the job sees only its {visible} GPU(s), numbered from 0")))
    } else if visible > max {
        Ok((first, format!("Slurm GPU {first}: numbered as on the node, {visible} GPUs visible")))
    } else {
        Err(format!(
            "Slurm gave this job GPU(s) {gpus:?} but wgpu sees {visible} GPU adapter(s), which fits \
             neither the node's numbering nor a cgroup-confined one (as many as given); set {ADAPTER_ENV} \
             to the adapter number `sweep-gpu info` lists"
        ))
    }
}

/// The environment variable naming the adapter by its number in `sweep-gpu info` (from 0);
/// `run --adapter N` sets it.
pub const ADAPTER_ENV: &str = "SWEEP_GPU_ADAPTER";

/// The adapter number in [`ADAPTER_ENV`]: `Ok(None)` when unset or empty, an error naming the
/// variable when it is not a whole number.
pub fn adapter_index_from_env() -> Result<Option<usize>, crate::error::InputError> {
    match std::env::var(ADAPTER_ENV) {
        Ok(v) if v.trim().is_empty() => Ok(None),
        Ok(v) => v.trim().parse().map(Some).map_err(|_| {
            crate::error::InputError::new(
                ADAPTER_ENV,
                format!("\"{v}\""),
                "must be an adapter number from `sweep-gpu info` (0, 1, ...)",
            )
        }),
        Err(_) => Ok(None),
    }
}

impl AdapterChoice {
    /// Name filter from the `WGPU_ADAPTER_NAME` environment variable and adapter number from
    /// [`ADAPTER_ENV`], if set (an unreadable number is left out here; the binary refuses it
    /// at start-up with [`adapter_index_from_env`]). Slurm's GPUs are not read here: a run
    /// adds them where it picks its backend, refusing unreadable ones ([`slurm_gpus_from_env`]).
    pub fn from_env() -> Self {
        AdapterChoice {
            name_contains: std::env::var("WGPU_ADAPTER_NAME").ok().filter(|s| !s.is_empty()),
            require_f64: false,
            index: adapter_index_from_env().ok().flatten(),
            slurm_gpus: None,
        }
    }
}

/// An open device with its queue and an error sink for uncaptured errors and device loss.
pub struct GpuContext {
    pub adapter: wgpu::Adapter,
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub summary: AdapterSummary,
    /// Why this adapter, when it was not the default pick (Slurm's GPU: [`slurm_position`]).
    pub chosen_by: Option<String>,
    errors: Arc<Mutex<Vec<GpuError>>>,
    /// The host-readable buffer every read-back copies into, kept between reads and grown to
    /// the largest read so far (`gpu::batch::read_back`).
    pub(crate) staging: Mutex<Option<wgpu::Buffer>>,
}

impl std::fmt::Debug for GpuContext {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuContext").field("adapter", &self.summary.name).finish()
    }
}

fn type_rank(t: wgpu::DeviceType) -> u32 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

/// The positions in `all` of the GPUs a Slurm number can mean: the compute-capable hardware
/// adapters of one API (Vulkan where it lists any, since a GPU may also appear under GL), in
/// wgpu's order. Where there is no hardware adapter, the software ones stand in (llvmpipe in
/// tests).
fn gpu_adapters(all: &[wgpu::Adapter]) -> Vec<usize> {
    let usable: Vec<(usize, wgpu::AdapterInfo)> =
        all.iter().enumerate().filter(|(_, a)| compute_capable(a)).map(|(i, a)| (i, a.get_info())).collect();
    let hardware = usable.iter().any(|(_, a)| a.device_type != wgpu::DeviceType::Cpu);
    let kind: Vec<&(usize, wgpu::AdapterInfo)> =
        usable.iter().filter(|(_, a)| (a.device_type != wgpu::DeviceType::Cpu) == hardware).collect();
    let api = if kind.iter().any(|(_, a)| a.backend == wgpu::Backend::Vulkan) {
        Some(wgpu::Backend::Vulkan)
    } else {
        kind.first().map(|(_, a)| a.backend)
    };
    kind.iter().filter(|(_, a)| Some(a.backend) == api).map(|(i, _)| *i).collect()
}

impl GpuContext {
    /// Picks an adapter and opens a device with the adapter's own limits and SHADER_F64 when
    /// the adapter has it: the one named by number; else, with Slurm's GPUs and no name, the
    /// first of them ([`slurm_position`]); else the best match of the name filter, discrete
    /// before integrated before CPU, f64-capable first.
    pub fn new(choice: &AdapterChoice) -> Result<Self, GpuError> {
        let inst = instance();
        let all = pollster::block_on(inst.enumerate_adapters(wgpu::Backends::all()));
        if all.is_empty() {
            return Err(GpuError::NoAdapter(
                "wgpu enumerated no adapters (is a Vulkan/Metal/DX12 driver installed? on Linux \
                 without a GPU install mesa-vulkan-drivers for llvmpipe)"
                    .into(),
            ));
        }
        let names: Vec<String> = all.iter().map(|a| a.get_info().name).collect();
        let (index, chosen_by) = match (choice.index, &choice.slurm_gpus, &choice.name_contains) {
            (None, Some(gpus), None) => {
                let gpu_adapters = gpu_adapters(&all);
                let (k, why) = slurm_position(gpus, gpu_adapters.len()).map_err(GpuError::NoAdapter)?;
                (Some(gpu_adapters[k]), Some(why))
            }
            (index, ..) => (index, None),
        };
        let all = match index {
            None => all,
            Some(i) if i < all.len() => all.into_iter().skip(i).take(1).collect(),
            Some(i) => {
                let listed: Vec<String> = names.iter().enumerate().map(|(k, n)| format!("{k}: {n}")).collect();
                return Err(GpuError::NoAdapter(format!(
                    "adapter number {i} ({ADAPTER_ENV} or --adapter) does not exist; wgpu sees {} ({})",
                    names.len(),
                    listed.join(", ")
                )));
            }
        };
        let mut cands: Vec<wgpu::Adapter> = all
            .into_iter()
            .filter(compute_capable)
            .filter(|a| match &choice.name_contains {
                Some(n) => a.get_info().name.to_lowercase().contains(&n.to_lowercase()),
                None => true,
            })
            .collect();
        if choice.require_f64 {
            let before = cands.len();
            cands.retain(|a| a.features().contains(wgpu::Features::SHADER_F64));
            if before > 0 && cands.is_empty() {
                return Err(GpuError::NoF64(choice.name_contains.clone().unwrap_or_else(|| names.join(", "))));
            }
        }
        cands.sort_by_key(|a| {
            (
                type_rank(a.get_info().device_type),
                !a.features().contains(wgpu::Features::SHADER_F64),
                a.get_info().backend != wgpu::Backend::Vulkan,
            )
        });
        let Some(adapter) = cands.into_iter().next() else {
            return Err(GpuError::NoAdapter(format!(
                "no compute-capable adapter matches{}{}; adapters seen: {}",
                choice.name_contains.as_ref().map(|n| format!(" name `{n}`")).unwrap_or_default(),
                index.map(|i| format!(" number {i}")).unwrap_or_default(),
                names.join(", ")
            )));
        };
        Ok(GpuContext { chosen_by, ..Self::with_adapter(adapter)? })
    }

    /// Opens a device on a given adapter.
    pub fn with_adapter(adapter: wgpu::Adapter) -> Result<Self, GpuError> {
        let summary = AdapterSummary::of(&adapter);
        let features = if summary.shader_f64 { wgpu::Features::SHADER_F64 } else { wgpu::Features::empty() };
        let desc = wgpu::DeviceDescriptor {
            label: Some("sweep-gpu"),
            required_features: features,
            required_limits: summary.limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        };
        let (device, queue) = pollster::block_on(adapter.request_device(&desc))
            .map_err(|e| GpuError::DeviceRequest { adapter: summary.name.clone(), reason: e.to_string() })?;
        let errors: Arc<Mutex<Vec<GpuError>>> = Arc::default();
        let sink = errors.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut v) = sink.lock() {
                v.push(GpuError::from_wgpu(e));
            }
        }));
        let sink = errors.clone();
        device.set_device_lost_callback(move |reason, msg| {
            if reason != wgpu::DeviceLostReason::Destroyed {
                if let Ok(mut v) = sink.lock() {
                    v.push(GpuError::DeviceLost(format!("{reason:?}: {msg}")));
                }
            }
        });
        Ok(GpuContext { adapter, device, queue, summary, chosen_by: None, errors, staging: Mutex::new(None) })
    }

    /// Adapter from `WGPU_ADAPTER_NAME` (if set), else the best one.
    pub fn from_env() -> Result<Self, GpuError> {
        Self::new(&AdapterChoice::from_env())
    }

    /// Does the device run f64 kernels?
    pub fn has_f64(&self) -> bool {
        self.device.features().contains(wgpu::Features::SHADER_F64)
    }

    /// Returns the first error reported asynchronously (uncaptured error, device loss), if any.
    pub fn take_error(&self) -> Result<(), GpuError> {
        let mut v = self.errors.lock().map_err(|_| GpuError::Internal("error sink poisoned".into()))?;
        if v.is_empty() {
            Ok(())
        } else {
            Err(v.remove(0))
        }
    }

    /// Runs `f` inside validation + out-of-memory error scopes and returns the first error.
    pub fn scoped<T>(&self, f: impl FnOnce() -> T) -> Result<T, GpuError> {
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let val = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let out = f();
        let e_val = pollster::block_on(val.pop());
        let e_oom = pollster::block_on(oom.pop());
        if let Some(e) = e_val.or(e_oom) {
            return Err(GpuError::from_wgpu(e));
        }
        self.take_error()?;
        Ok(out)
    }

    /// Blocks until all submitted work is done.
    pub fn wait(&self) -> Result<(), GpuError> {
        self.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| GpuError::DeviceLost(e.to_string()))?;
        self.take_error()
    }
}

/// The adapter the GPU tests share (one [`GpuContext::from_env`] per process), or `None` when a
/// test should say it is skipped: no adapter, or none with SHADER_F64 when `f64` is asked.
/// With `SWEEP_GPU_REQUIRE_ADAPTER=1` (CI) either is a panic instead. The one skip rule of
/// `src/gpu/tests.rs` and `tests/gpu.rs`.
#[doc(hidden)]
pub fn test_context(f64: bool) -> Option<Arc<GpuContext>> {
    static CTX: OnceLock<Result<Arc<GpuContext>, String>> = OnceLock::new();
    let required = std::env::var("SWEEP_GPU_REQUIRE_ADAPTER").as_deref() == Ok("1");
    let c = match CTX.get_or_init(|| GpuContext::from_env().map(Arc::new).map_err(|e| e.to_string())) {
        Ok(c) => c.clone(),
        Err(e) if required => panic!("SWEEP_GPU_REQUIRE_ADAPTER=1 but no GPU adapter: {e}"),
        Err(e) => {
            eprintln!("GPU test skipped: no adapter ({e})");
            return None;
        }
    };
    if f64 && !c.has_f64() {
        if required {
            panic!("SWEEP_GPU_REQUIRE_ADAPTER=1 but adapter {} lacks SHADER_F64", c.summary.name);
        }
        eprintln!("f64 GPU test skipped: {} lacks SHADER_F64", c.summary.name);
        return None;
    }
    Some(c)
}
