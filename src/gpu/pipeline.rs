//! The compute pipeline of a batch: the kernel assembled and validated for a precision, ball
//! count and tangent-vector count, its bind-group layout reflected from the validated module
//! (bindings 0–6, and 7–8 with tangent vectors, as `shaders/rotor.wgsl` and
//! `rotor_tangent.wgsl` declare them), and the bind group of one sub-batch's buffers.

use super::context::{GpuContext, GpuError};
use super::shader::{assemble, validate, WORKGROUP_SIZE};
use crate::model::Precision;

/// The bind-group layout entries of `module`, read from its resource declarations (naga's
/// reflection of the assembled kernel): one per bound global, uniform or storage buffer with
/// the access it declares, in binding order. The layout cannot then disagree with the WGSL.
fn reflected_entries(module: &naga::Module) -> Result<Vec<wgpu::BindGroupLayoutEntry>, GpuError> {
    let mut entries = Vec::new();
    for (_, var) in module.global_variables.iter() {
        let Some(rb) = &var.binding else { continue };
        let name = var.name.as_deref().unwrap_or("?");
        if rb.group != 0 {
            return Err(GpuError::Shader(format!(
                "`{name}` is in bind group {}; the kernel uses group 0 only",
                rb.group
            )));
        }
        let ty = match var.space {
            naga::AddressSpace::Uniform => wgpu::BufferBindingType::Uniform,
            naga::AddressSpace::Storage { access } => {
                wgpu::BufferBindingType::Storage { read_only: !access.contains(naga::StorageAccess::STORE) }
            }
            other => return Err(GpuError::Shader(format!("`{name}`: no buffer binding for address space {other:?}"))),
        };
        entries.push(wgpu::BindGroupLayoutEntry {
            binding: rb.binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer { ty, has_dynamic_offset: false, min_binding_size: None },
            count: None,
        });
    }
    entries.sort_by_key(|e| e.binding);
    Ok(entries)
}

/// The kernel for `precision`, up to `max_balls` balls and `k` tangent vectors (0, 1 or 4),
/// validated by naga, as a pipeline with its bind-group layout.
pub(crate) fn build(
    ctx: &GpuContext,
    precision: Precision,
    max_balls: u32,
    k: usize,
) -> Result<(wgpu::ComputePipeline, wgpu::BindGroupLayout), GpuError> {
    let src = assemble(precision, WORKGROUP_SIZE, max_balls, k)?;
    let label = format!("rotor.wgsl ({})", precision.wgsl());
    let bgl_entries = reflected_entries(&validate(&src, &label)?)?;
    let dev = &ctx.device;
    let module = ctx.scoped(|| {
        dev.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(&label),
            source: wgpu::ShaderSource::Wgsl(src.clone().into()),
        })
    })?;
    let (pipeline, bgl) = ctx.scoped(|| {
        let bgl = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("rotor bgl"),
            entries: &bgl_entries,
        });
        let layout = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("rotor layout"),
            bind_group_layouts: &[Some(&bgl)],
            immediate_size: 0,
        });
        let pipeline = dev.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("rotor pipeline"),
            layout: Some(&layout),
            module: &module,
            entry_point: Some("main"),
            compilation_options: Default::default(),
            cache: None,
        });
        (pipeline, bgl)
    })?;
    Ok((pipeline, bgl))
}

/// The bind group of one sub-batch: `buffers` in binding order (ctrl, params, states, accums,
/// phases, poincare, decimated, tangents, growth); the last two are bound only when the
/// kernel carries `k > 0` tangent vectors.
pub(crate) fn bind_group(
    dev: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    buffers: [&wgpu::Buffer; 9],
    k: usize,
) -> wgpu::BindGroup {
    let bound = if k > 0 { 9 } else { 7 };
    let entries: Vec<wgpu::BindGroupEntry> = buffers[..bound]
        .iter()
        .enumerate()
        .map(|(i, b)| wgpu::BindGroupEntry { binding: i as u32, resource: b.as_entire_binding() })
        .collect();
    dev.create_bind_group(&wgpu::BindGroupDescriptor { label: Some("rotor bind group"), layout, entries: &entries })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reflected_layout_has_the_bindings_bind_group_binds_with_their_access() {
        for precision in [Precision::F32, Precision::F64] {
            for k in [0, 1, 4] {
                let src = assemble(precision, WORKGROUP_SIZE, 12, k).unwrap();
                let entries = reflected_entries(&validate(&src, "test").unwrap()).unwrap();
                // bind_group binds buffers 0..7, and 7..9 with tangent vectors.
                let bound = if k > 0 { 9 } else { 7 };
                assert_eq!(entries.iter().map(|e| e.binding).collect::<Vec<_>>(), (0..bound).collect::<Vec<u32>>());
                let storage = entries
                    .iter()
                    .filter(|e| {
                        matches!(e.ty, wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Storage { .. }, .. })
                    })
                    .count();
                // What the limits are checked against is what the kernel binds.
                assert_eq!(storage as u32, crate::gpu::sizing::storage_buffers(k), "{precision:?} k = {k}");
                let read_only: Vec<bool> = entries
                    .iter()
                    .map(|e| match e.ty {
                        wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Uniform, .. } => true,
                        wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Storage { read_only }, .. } => {
                            read_only
                        }
                        _ => panic!("not a buffer: {e:?}"),
                    })
                    .collect();
                // ctrl, params and the revolution phases are inputs; everything else is written.
                let inputs: Vec<usize> = (0..bound as usize).filter(|&i| read_only[i]).collect();
                assert_eq!(inputs, [0, 1, 4], "{precision:?} k = {k}");
                assert!(matches!(
                    entries[0].ty,
                    wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Uniform, .. }
                ));
            }
        }
    }

    #[test]
    fn the_law_codes_reach_the_kernel_as_constants() {
        for k in [0, 4] {
            let src = assemble(Precision::F32, WORKGROUP_SIZE, 8, k).unwrap();
            for (name, code) in crate::gpu::layout::LAW_CODES {
                assert!(src.contains(&format!("const {name}: u32 = {code}u;")), "{name}");
            }
            assert!(src.contains(&format!("const WG_SIZE: u32 = {WORKGROUP_SIZE}u;")));
            assert!(!src.contains("law == 0u") && !src.contains("law == 1u"), "no literal law code in the kernel");
        }
    }
}
