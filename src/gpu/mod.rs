//! GPU compute core: wgpu context, WGSL RK4 kernel (f32/f64, optional tangent vectors), host/device layout, batched runs with on-device observables and log growths.
//!
//! * [`context`]: adapters, device, [`GpuError`].
//! * [`layout`]: `#[repr(C)]` structs shared with `shaders/rotor.wgsl` (WGSL text generated from them), and their host→device encoding.
//! * [`shader`]: kernel assembly (precision, ball-loop and tangent unrolling) and naga validation.
//! * [`config`]: what a batch runs: [`GpuInstance`] and the batch-wide [`BatchConfig`].
//! * [`sizing`]: sub-batch and dispatch [`Sizing`], the device memory plan (what `check` needs).
//! * `pipeline`: the kernel's pipeline, bind-group layout and bind groups.
//! * `device`: one precision's sub-batch buffers, dispatch loop and read-back.
//! * [`lane`]: what a lane hands back, [`LaneResult`].
//! * [`batch`]: [`GpuBatch`], the precision-free batch: uploads, runs, lane retention.
//! * [`throughput`]: benchmark helper.

pub mod batch;
pub mod config;
pub mod context;
mod device;
pub mod lane;
pub mod layout;
mod pipeline;
pub mod shader;
pub mod sizing;
pub mod throughput;

#[cfg(test)]
mod tests;

pub use crate::model::Precision;
pub use batch::GpuBatch;
pub use config::{BatchConfig, GpuInstance};
pub use context::{
    adapter_index_from_env, list_adapters, slurm_gpus_from_env, slurm_position, AdapterChoice, AdapterSummary,
    GpuContext, GpuError, ADAPTER_ENV,
};
pub use lane::{CoordStats, Health, LaneResult};
pub use sizing::Sizing;
pub use throughput::{measure_throughput, measure_throughput_with, Throughput};

/// Mesa's Vulkan loader complains on stderr when XDG_RUNTIME_DIR is unset (headless
/// machines, CI): point it at one private directory per user, `$TMPDIR/sweep-gpu-xdg-UID`
/// (mode 0700), created once and reused; left unset if that path is not ours.
pub fn set_runtime_dir() {
    if std::env::var_os("XDG_RUNTIME_DIR").is_some() {
        return;
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
        // SAFETY: getuid has no preconditions.
        let uid = unsafe { libc::getuid() };
        let dir = std::env::temp_dir().join(format!("sweep-gpu-xdg-{uid}"));
        let _ = std::fs::DirBuilder::new().mode(0o700).create(&dir);
        let ours = std::fs::symlink_metadata(&dir)
            .is_ok_and(|m| m.is_dir() && m.uid() == uid && m.permissions().mode() & 0o077 == 0);
        if ours {
            std::env::set_var("XDG_RUNTIME_DIR", &dir);
        }
    }
}
