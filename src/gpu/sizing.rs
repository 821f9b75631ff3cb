//! Sizing of a GPU batch, the one part of the GPU host the sweep's plan needs: sub-batches and revolutions per dispatch within an adapter's limits, and the
//! device memory one sub-batch takes (bytes).

use super::config::{BatchConfig, MAX_REVS_PER_DISPATCH};
use super::context::GpuError;
use super::layout::{LaneAccum, LaneParams, LaneState, Real};
use super::shader::WORKGROUP_SIZE;
use crate::model::Precision;

/// Sizing chosen for a batch (exposed for tests and logs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sizing {
    pub lanes_per_sub_batch: usize,
    pub sub_batches: usize,
    pub revs_per_dispatch: u32,
    pub record_buffer_bytes: u64,
}

/// Storage buffers the kernel with `tangents` tangent vectors binds in its one compute stage:
/// params, states, accums, the revolution phases and the two records (bindings 1–6), and the
/// tangent vectors and their growth record (7–8). `pipeline`'s reflected layout is tested
/// against it.
pub fn storage_buffers(tangents: usize) -> u32 {
    if tangents > 0 {
        8
    } else {
        6
    }
}

/// Whether an adapter with `limits` can run the kernel with `tangents` tangent vectors at
/// all: enough storage buffers per stage and bindings per group, and a workgroup of
/// [`WORKGROUP_SIZE`] invocations. The error names each limit short, the adapter's value and
/// the kernel's need (`downlevel_defaults` adapters have 4 storage buffers per stage).
pub fn check_limits(limits: &wgpu::Limits, tangents: usize) -> Result<(), GpuError> {
    let storage = storage_buffers(tangents);
    let needs = [
        ("max_storage_buffers_per_shader_stage", limits.max_storage_buffers_per_shader_stage, storage),
        ("max_uniform_buffers_per_shader_stage", limits.max_uniform_buffers_per_shader_stage, 1),
        ("max_bindings_per_bind_group", limits.max_bindings_per_bind_group, storage + 1),
        ("max_compute_workgroup_size_x", limits.max_compute_workgroup_size_x, WORKGROUP_SIZE),
        ("max_compute_invocations_per_workgroup", limits.max_compute_invocations_per_workgroup, WORKGROUP_SIZE),
        ("max_compute_workgroups_per_dimension", limits.max_compute_workgroups_per_dimension, 1),
    ];
    let short: Vec<String> = needs
        .iter()
        .filter(|(_, have, need)| have < need)
        .map(|(name, have, need)| format!("{name} is {have}, the kernel needs {need}"))
        .collect();
    if short.is_empty() {
        return Ok(());
    }
    let what = if tangents > 0 { format!(" with {tangents} tangent vector(s) (lyapunov)") } else { String::new() };
    Err(GpuError::Limits(format!(
        "the adapter's limits are too small for the kernel{what}: {}; use backend = \"cpu\" or another adapter",
        short.join(", ")
    )))
}

/// Sub-batch and dispatch sizing for `n_instances` lanes under the device `limits`.
///
/// Lanes per sub-batch = the largest count such that (a) one 1-D dispatch covers it
/// (`max_compute_workgroups_per_dimension × WORKGROUP_SIZE`), (b) every per-lane buffer
/// (`lane_struct_bytes`, and the lane's `4 K` reals of tangent vectors) fits
/// `max_storage_buffer_binding_size` and `max_buffer_size`, (c) one record slot per lane fits
/// the record budget (the growth record, K reals per slot, is at most the Poincaré record's 4),
/// (d) the optional forced cap. Revolutions per
/// dispatch = `max_steps_per_dispatch / max N`, clamped to 1..=MAX_REVS_PER_DISPATCH, so no
/// invocation runs more than `max_steps_per_dispatch` loop iterations in one dispatch.
pub fn plan_sizing(
    limits: &wgpu::Limits,
    n_instances: usize,
    config: &BatchConfig,
    max_steps_per_rev: u32,
    lane_struct_bytes: [usize; 3],
) -> Result<Sizing, GpuError> {
    check_limits(limits, config.lyapunov.vectors())?;
    if max_steps_per_rev == 0 || max_steps_per_rev > config.max_steps_per_dispatch {
        return Err(GpuError::Limits(format!(
            "steps_per_rev {max_steps_per_rev} must be in 1..={}",
            config.max_steps_per_dispatch
        )));
    }
    let rb = config.precision.bytes() as u64;
    let bind_cap = limits.max_storage_buffer_binding_size.min(limits.max_buffer_size);
    let tangent_bytes = 4 * config.lyapunov.vectors() as u64 * rb;
    let per_lane_max = (lane_struct_bytes.into_iter().max().unwrap_or(1) as u64).max(tangent_bytes);
    let record_bytes = config.record_budget_bytes.min(bind_cap).max(64);
    let s = config.record_samples_per_rev as u64;
    let rec_per_lane_slot = (4 * rb).max(2 * s * rb);
    let mut lanes = (limits.max_compute_workgroups_per_dimension as u64 * WORKGROUP_SIZE as u64)
        .min(bind_cap / per_lane_max)
        .min(record_bytes / rec_per_lane_slot);
    if let Some(m) = config.max_lanes_per_sub_batch {
        lanes = lanes.min(m as u64);
    }
    if lanes == 0 {
        return Err(GpuError::Limits(format!(
            "not even one lane fits: storage binding {bind_cap} B, record budget {record_bytes} B"
        )));
    }
    let lanes = (lanes as usize).min(n_instances.max(1));
    Ok(Sizing {
        lanes_per_sub_batch: lanes,
        sub_batches: n_instances.div_ceil(lanes),
        revs_per_dispatch: (config.max_steps_per_dispatch / max_steps_per_rev).clamp(1, MAX_REVS_PER_DISPATCH),
        record_buffer_bytes: record_bytes,
    })
}

/// The sizing of a batch of `n_instances` lanes on `limits`, and the device memory one
/// sub-batch holds (lane buffers, tangent vectors, and the record buffers), bytes.
pub fn memory_plan(
    limits: &wgpu::Limits,
    n_instances: usize,
    config: &BatchConfig,
    max_steps_per_rev: u32,
) -> Result<(Sizing, u64), GpuError> {
    fn sizes<R: Real>() -> [usize; 3] {
        [std::mem::size_of::<LaneParams<R>>(), std::mem::size_of::<LaneState<R>>(), std::mem::size_of::<LaneAccum<R>>()]
    }
    let bytes = match config.precision {
        Precision::F32 => sizes::<f32>(),
        Precision::F64 => sizes::<f64>(),
    };
    let sizing = plan_sizing(limits, n_instances, config, max_steps_per_rev, bytes)?;
    let k = config.lyapunov.vectors() as u64;
    let tangent_bytes = 4 * k * config.precision.bytes() as u64;
    let lane_bytes = (bytes.iter().sum::<usize>() as u64 + tangent_bytes) * sizing.lanes_per_sub_batch as u64;
    Ok((sizing, lane_bytes + 2 * sizing.record_buffer_bytes + growth_buffer_bytes(sizing.record_buffer_bytes, k)))
}

/// Bytes of the growth record: K reals per (lane, slot) where the Poincaré record holds 4 in
/// `record_bytes` (0 when K = 0).
pub(crate) fn growth_buffer_bytes(record_bytes: u64, k: u64) -> u64 {
    (record_bytes / 4 * k).next_multiple_of(16)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lyapunov::LyapunovMode;

    const STRUCTS: [usize; 3] = [88, 48, 56];

    fn config(lyapunov: LyapunovMode) -> BatchConfig {
        BatchConfig { lyapunov, ..BatchConfig::new(Precision::F64, 0.38486, 16) }
    }

    #[test]
    fn wgpu_default_limits_fit_every_kernel_within_their_bindings() {
        let limits = wgpu::Limits::defaults();
        assert_eq!(limits.max_storage_buffer_binding_size, 128 << 20);
        for mode in [LyapunovMode::Off, LyapunovMode::Largest, LyapunovMode::Spectrum] {
            let z = plan_sizing(&limits, 5_000_000, &config(mode), 256, STRUCTS).unwrap();
            let lanes = z.lanes_per_sub_batch as u64;
            // Every per-lane buffer of a sub-batch, and each record, within the 128 MiB binding.
            let per_lane = (STRUCTS.into_iter().max().unwrap() as u64).max(4 * mode.vectors() as u64 * 8);
            assert!(lanes * per_lane <= 128 << 20, "{mode:?}: {z:?}");
            assert!(z.record_buffer_bytes <= 128 << 20);
            assert!(z.sub_batches * z.lanes_per_sub_batch >= 5_000_000);
            assert!(limits.max_storage_buffers_per_shader_stage >= storage_buffers(mode.vectors()));
        }
    }

    #[test]
    fn downlevel_limits_are_refused_with_the_limit_named() {
        // 4 storage buffers per stage: neither kernel fits, and the error says which limit.
        let limits = wgpu::Limits::downlevel_defaults();
        assert_eq!(limits.max_storage_buffers_per_shader_stage, 4);
        for (mode, need) in [(LyapunovMode::Off, 6), (LyapunovMode::Spectrum, 8)] {
            let e = plan_sizing(&limits, 1000, &config(mode), 256, STRUCTS).unwrap_err().to_string();
            assert!(e.contains(&format!("max_storage_buffers_per_shader_stage is 4, the kernel needs {need}")), "{e}");
            assert!(!e.contains("max_compute_workgroup_size_x"), "downlevel has 256 invocations: {e}");
        }
        // No compute at all (WebGL2): the compute limits are named too.
        let e = check_limits(&wgpu::Limits::downlevel_webgl2_defaults(), 0).unwrap_err().to_string();
        for name in ["max_storage_buffers_per_shader_stage", "max_compute_invocations_per_workgroup"] {
            assert!(e.contains(name), "{e}");
        }
        // Exactly enough is enough.
        let tight = wgpu::Limits { max_storage_buffers_per_shader_stage: 6, ..wgpu::Limits::defaults() };
        assert!(check_limits(&tight, 0).is_ok());
        assert!(check_limits(&tight, 1).unwrap_err().to_string().contains("is 6, the kernel needs 8"));
    }
}
