//! Every kernel variant (f32 and f64, plain and with 1 or 4 tangent vectors, 3 to 64 balls)
//! translated by naga, the version wgpu 30 uses, to what each GPU API consumes: MSL (Metal),
//! HLSL (DX12) and SPIR-V (Vulkan), each validated with the capabilities that backend has.
//! Metal has no 64-bit floats, so an f64 kernel must fail validation there; DX12 and Vulkan
//! take it only from an adapter with SHADER_F64. The SPIR-V also goes through `spirv-val`
//! (Debian `spirv-tools`) where it is installed, and must when
//! `SWEEP_GPU_REQUIRE_SPIRV_VAL=1` (CI).

use naga::back::{hlsl, msl, spv};
use naga::valid::{Capabilities, ModuleInfo, ValidationFlags, Validator};
use std::collections::BTreeMap;
use sweep_gpu::gpu::shader::{assemble, validate, WORKGROUP_SIZE};
use sweep_gpu::model::Precision;

/// The ball counts tried: the smallest, the paper's bearing, an odd one, the largest allowed.
const BALL_COUNTS: [u32; 4] = [3, 8, 13, 64];
/// Tangent vectors a kernel carries (`LyapunovMode::vectors`).
const TANGENTS: [usize; 3] = [0, 1, 4];
/// The kernel's entry point.
const ENTRY: &str = "main";

fn variants() -> Vec<(Precision, u32, usize, naga::Module)> {
    let mut v = Vec::new();
    for p in [Precision::F32, Precision::F64] {
        for nb in BALL_COUNTS {
            for k in TANGENTS {
                let src = assemble(p, WORKGROUP_SIZE, nb, k).unwrap();
                let module = validate(&src, "rotor.wgsl").unwrap_or_else(|e| panic!("{p:?} nb={nb} k={k}: {e}"));
                v.push((p, nb, k, module));
            }
        }
    }
    v
}

/// Validation with exactly `caps`: what a device with those capabilities accepts.
fn validate_with(module: &naga::Module, caps: Capabilities) -> Result<ModuleInfo, String> {
    Validator::new(ValidationFlags::all(), caps).validate(module).map_err(|e| format!("{e:?}"))
}

/// The resource bindings of the module's globals, in binding order.
fn bindings(module: &naga::Module) -> Vec<(naga::ResourceBinding, naga::AddressSpace)> {
    let mut b: Vec<_> = module.global_variables.iter().filter_map(|(_, g)| g.binding.map(|r| (r, g.space))).collect();
    b.sort_by_key(|(r, _)| (r.group, r.binding));
    b
}

/// MSL 2.0 with an explicit buffer slot per binding (no fake bindings: a binding left out is
/// an error, as on a real Metal device).
fn to_msl(module: &naga::Module, info: &ModuleInfo) -> Result<String, String> {
    let mut resources = msl::BindingMap::new();
    for (slot, (rb, space)) in bindings(module).into_iter().enumerate() {
        let mutable =
            matches!(space, naga::AddressSpace::Storage { access } if access.contains(naga::StorageAccess::STORE));
        resources.insert(rb, msl::BindTarget { buffer: Some(slot as u8), mutable, ..Default::default() });
    }
    let map = BTreeMap::from([(
        ENTRY.to_string(),
        msl::EntryPointResources { resources, sizes_buffer: Some(30), ..Default::default() },
    )]);
    let options = msl::Options {
        lang_version: (2, 0),
        per_entry_point_map: map,
        fake_missing_bindings: false,
        ..Default::default()
    };
    let pipeline = msl::PipelineOptions {
        entry_point: Some((naga::ShaderStage::Compute, ENTRY.to_string())),
        ..Default::default()
    };
    msl::write_string(module, info, &options, &pipeline).map(|(s, _)| s).map_err(|e| format!("{e:?}"))
}

/// HLSL for `shader_model` (5.1 is FXC's, 6.0 DXC's), registers `u`/`t`/`b` per binding.
fn to_hlsl(module: &naga::Module, info: &ModuleInfo, shader_model: hlsl::ShaderModel) -> Result<String, String> {
    let mut binding_map = hlsl::BindingMap::new();
    for (rb, _) in bindings(module) {
        binding_map.insert(rb, hlsl::BindTarget { space: rb.group as u8, register: rb.binding, ..Default::default() });
    }
    let options = hlsl::Options { shader_model, binding_map, fake_missing_bindings: false, ..Default::default() };
    let pipeline = hlsl::PipelineOptions { entry_point: Some((naga::ShaderStage::Compute, ENTRY.to_string())) };
    let mut out = String::new();
    hlsl::Writer::new(&mut out, &options, &pipeline).write(module, info, None).map_err(|e| format!("{e:?}"))?;
    Ok(out)
}

/// SPIR-V 1.0 with `capabilities` allowed (the writer fails on any other it would need).
fn to_spirv(module: &naga::Module, info: &ModuleInfo, capabilities: &[spv::Capability]) -> Result<Vec<u32>, String> {
    let options = spv::Options {
        lang_version: (1, 0),
        capabilities: Some(capabilities.iter().copied().collect()),
        ..Default::default()
    };
    let pipeline = spv::PipelineOptions { shader_stage: naga::ShaderStage::Compute, entry_point: ENTRY.to_string() };
    spv::write_vec(module, info, &options, Some(&pipeline)).map_err(|e| format!("{e:?}"))
}

/// The operands of the module's `OpCapability` instructions (opcode 17), read from the
/// instruction stream after the 5-word header.
fn declared_capabilities(words: &[u32]) -> Vec<u32> {
    const OP_CAPABILITY: u32 = 17;
    let mut caps = Vec::new();
    let mut i = 5;
    while i < words.len() {
        let (count, opcode) = ((words[i] >> 16) as usize, words[i] & 0xffff);
        assert!(count > 0, "malformed SPIR-V at word {i}");
        if opcode == OP_CAPABILITY {
            caps.push(words[i + 1]);
        }
        i += count;
    }
    caps
}

/// `spirv-val` over `words`, if the tool is there: `Some(Ok)` valid, `Some(Err(why))` not,
/// `None` not installed.
fn spirv_val(words: &[u32], name: &str) -> Option<Result<(), String>> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(format!("{name}.spv"));
    std::fs::write(&path, words.iter().flat_map(|w| w.to_le_bytes()).collect::<Vec<u8>>()).unwrap();
    let out = std::process::Command::new("spirv-val").args(["--target-env", "vulkan1.0"]).arg(&path).output().ok()?;
    Some(if out.status.success() {
        Ok(())
    } else {
        Err(format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr)))
    })
}

#[test]
fn every_kernel_variant_translates_for_metal_dx12_and_vulkan() {
    let require_val = std::env::var("SWEEP_GPU_REQUIRE_SPIRV_VAL").is_ok_and(|v| v == "1");
    let mut checked = 0;
    let mut spirv_validated = 0;
    for (p, nb, k, module) in variants() {
        let name = format!("{p:?}-nb{nb}-k{k}");
        let f64_kernel = p == Precision::F64;
        // What a device without SHADER_F64 accepts (every Metal device; DX12 and Vulkan ones
        // without it): the f32 kernel, and never the f64 one.
        let plain = validate_with(&module, Capabilities::empty());
        assert_eq!(plain.is_ok(), !f64_kernel, "{name} without FLOAT64: {plain:?}");
        let info = validate_with(&module, if f64_kernel { Capabilities::FLOAT64 } else { Capabilities::empty() })
            .unwrap_or_else(|e| panic!("{name}: {e}"));

        if !f64_kernel {
            let msl = to_msl(&module, &info).unwrap_or_else(|e| panic!("{name} to MSL: {e}"));
            assert!(msl.contains("kernel void") && !msl.contains("double"), "{name}: MSL kernel, no double");
        }
        for sm in [hlsl::ShaderModel::V5_1, hlsl::ShaderModel::V6_0] {
            let hlsl = to_hlsl(&module, &info, sm).unwrap_or_else(|e| panic!("{name} to HLSL {sm:?}: {e}"));
            assert!(hlsl.contains("[numthreads(64, 1, 1)]"), "{name}: HLSL workgroup size");
            assert_eq!(hlsl.contains("double"), f64_kernel, "{name}: HLSL scalar width");
        }
        let mut caps = vec![spv::Capability::Shader];
        if f64_kernel {
            caps.push(spv::Capability::Float64);
        }
        let words = to_spirv(&module, &info, &caps).unwrap_or_else(|e| panic!("{name} to SPIR-V: {e}"));
        assert_eq!(words.first(), Some(&0x0723_0203), "{name}: SPIR-V magic number");
        // The module declares Float64 exactly when it is the f64 kernel: a Vulkan device
        // without shaderFloat64 refuses such a module, and must never be handed one otherwise.
        assert_eq!(
            declared_capabilities(&words).contains(&(spv::Capability::Float64 as u32)),
            f64_kernel,
            "{name}: OpCapability Float64"
        );
        match spirv_val(&words, &name) {
            Some(Ok(())) => spirv_validated += 1,
            Some(Err(why)) => panic!("{name}: spirv-val rejects the SPIR-V:\n{why}"),
            None => assert!(!require_val, "SWEEP_GPU_REQUIRE_SPIRV_VAL=1 but spirv-val is not installed"),
        }
        checked += 1;
    }
    assert_eq!(checked, 2 * BALL_COUNTS.len() * TANGENTS.len());
    if spirv_validated == 0 {
        eprintln!("spirv-val not installed (Debian spirv-tools): SPIR-V checked by naga's writer only");
    }
}
