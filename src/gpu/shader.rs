//! Assembly of the kernel source (`shaders/rotor.wgsl` + per-precision phase snippet + generated structs + unrolled ball loop) and its validation by naga, with readable errors that quote the source line.

use super::context::GpuError;
use super::layout::{Ctrl, GpuStruct, LaneAccum, LaneParams, LaneState};

/// The kernel template.
pub const ROTOR_WGSL: &str = include_str!("../../shaders/rotor.wgsl");
/// Phase snippet of the f32 kernel.
pub const PHASE_F32_WGSL: &str = include_str!("../../shaders/rotor_phase_f32.wgsl");
/// Phase snippet of the f64 kernel.
pub const PHASE_F64_WGSL: &str = include_str!("../../shaders/rotor_phase_f64.wgsl");

/// Floating-point precision of a kernel (the CPU reference is always f64).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    F32,
    F64,
}

impl Precision {
    /// WGSL scalar type.
    pub fn wgsl(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::F64 => "f64",
        }
    }
    /// Bytes per real.
    pub fn bytes(self) -> usize {
        match self {
            Precision::F32 => 4,
            Precision::F64 => 8,
        }
    }
}

/// Workgroup size of the kernel (invocations per workgroup, 1-D).
pub const WORKGROUP_SIZE: u32 = 64;

/// The unrolled ball loop for up to `max_balls` balls (balls 3.. guarded by `nb > j`).
fn ball_code(max_balls: u32) -> String {
    let mut s = String::new();
    for j in 0..max_balls {
        let ind = if j >= 3 { "        " } else { "    " };
        if j >= 3 {
            s.push_str(&format!("    if (nb > {j}u) {{\n"));
        }
        s.push_str(&format!("{ind}{{ // ball {j}\n"));
        s.push_str(&format!("{ind}    let d = x * c + y * s - d0;\n"));
        s.push_str(&format!("{ind}    if (d > real(0.0)) {{\n"));
        s.push_str(&format!("{ind}        let f = contact_force(law, d, lp.c0, lp.c1, lp.c2);\n"));
        s.push_str(&format!("{ind}        fx = fx + f * c;\n"));
        s.push_str(&format!("{ind}        fy = fy + f * s;\n"));
        s.push_str(&format!("{ind}        dmax = max(dmax, d);\n"));
        s.push_str(&format!("{ind}    }}\n"));
        if j + 1 < max_balls {
            s.push_str(&format!("{ind}    let cn = c * cr - s * sr;\n"));
            s.push_str(&format!("{ind}    s = s * cr + c * sr;\n"));
            s.push_str(&format!("{ind}    c = cn;\n"));
        }
        s.push_str(&format!("{ind}}}\n"));
        if j >= 3 {
            s.push_str("    }\n");
        }
    }
    s
}

/// The generated struct declarations.
pub fn wgsl_structs() -> String {
    [
        LaneParams::<f32>::wgsl_struct(),
        LaneState::<f32>::wgsl_struct(),
        LaneAccum::<f32>::wgsl_struct(),
        Ctrl::wgsl_struct(),
    ]
    .join("\n")
}

fn replace_once(src: &str, marker: &str, with: &str) -> Result<String, GpuError> {
    if src.matches(marker).count() != 1 {
        return Err(GpuError::Shader(format!("kernel template must contain `{marker}` exactly once")));
    }
    Ok(src.replacen(marker, with, 1))
}

/// Assembles the kernel for a precision, a workgroup size and a largest ball count.
pub fn assemble(precision: Precision, workgroup_size: u32, max_balls: u32) -> Result<String, GpuError> {
    if max_balls < 3 {
        return Err(GpuError::InvalidInput(format!("n_balls must be >= 3, got {max_balls}")));
    }
    let src = replace_once(ROTOR_WGSL, "alias real = f32;", &format!("alias real = {};", precision.wgsl()))?;
    let src = replace_once(&src, "const WG_SIZE: u32 = 64u;", &format!("const WG_SIZE: u32 = {workgroup_size}u;"))?;
    let src = replace_once(&src, "//@STRUCTS", &wgsl_structs())?;
    let phase = match precision {
        Precision::F32 => PHASE_F32_WGSL,
        Precision::F64 => PHASE_F64_WGSL,
    };
    let src = replace_once(&src, "//@PHASE", phase)?;
    replace_once(&src, "//@BALLS", &ball_code(max_balls))
}

/// Parses and validates WGSL with naga (FLOAT64 enabled); errors quote the offending line.
pub fn validate(src: &str, label: &str) -> Result<naga::Module, GpuError> {
    let module =
        naga::front::wgsl::parse_str(src).map_err(|e| GpuError::Shader(e.emit_to_string_with_path(src, label)))?;
    let mut validator =
        naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::FLOAT64);
    validator.validate(&module).map_err(|e| GpuError::Shader(e.emit_to_string_with_path(src, label)))?;
    Ok(module)
}
