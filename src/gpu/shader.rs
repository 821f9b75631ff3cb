//! Assembly of the kernel source (`shaders/rotor.wgsl` + per-precision phase snippet + generated structs + unrolled ball loop + optional unrolled tangent-vector code) and its validation by naga, with readable errors that quote the source line.

use super::context::GpuError;
use super::layout::{Ctrl, GpuStruct, LaneAccum, LaneParams, LaneState};
use crate::model::{ContactLaw, Precision};

/// The kernel template.
pub const ROTOR_WGSL: &str = include_str!("../../shaders/rotor.wgsl");
/// Phase snippet of the f32 kernel.
pub const PHASE_F32_WGSL: &str = include_str!("../../shaders/rotor_phase_f32.wgsl");
/// Phase snippet of the f64 kernel.
pub const PHASE_F64_WGSL: &str = include_str!("../../shaders/rotor_phase_f64.wgsl");
/// Tangent-vector snippet (bindings 7 and 8, stiffness, tangent rate, weighted inner product),
/// pasted only into kernels that carry tangent vectors.
pub const TANGENT_WGSL: &str = include_str!("../../shaders/rotor_tangent.wgsl");

/// Why the kernel of `precision` cannot integrate `law`, if it cannot: the one place that knows
/// the f64 kernel has no power law (WGSL has no `pow` for f64). Batch validation and backend
/// selection both ask it.
pub fn unsupported_law(precision: Precision, law: &ContactLaw) -> Option<&'static str> {
    match (precision, law) {
        (Precision::F64, ContactLaw::Power { .. }) => {
            Some("the f64 kernel has no pow() for the power law k δ^n; use precision = \"f32\"")
        }
        _ => None,
    }
}

/// Workgroup size of the kernel (invocations per workgroup, 1-D).
pub const WORKGROUP_SIZE: u32 = 64;

/// The ball loop for up to `max_balls` balls, unrolled (llvmpipe counts loop iterations):
/// calls of `add_ball` and `next_ball` in `shaders/rotor.wgsl`, where the body lives; balls 3..
/// guarded by `nb > j`.
fn ball_code(max_balls: u32) -> String {
    let mut s = String::from("    var b: Balls;\n");
    for j in 0..max_balls {
        let (open, ind, close) = if j >= 3 {
            (format!("    if (nb > {j}u) {{\n"), "        ", "    }\n")
        } else {
            (String::new(), "    ", "")
        };
        s.push_str(&open);
        s.push_str(&format!("{ind}add_ball(&b, lp, x, y, c, s); // ball {j}\n"));
        if j + 1 < max_balls {
            s.push_str(&format!("{ind}next_ball(&c, &s, cr, sr);\n"));
        }
        s.push_str(close);
    }
    s
}

/// The code pasted at each tangent marker of the template for `k` tangent vectors (0, 1 or 4):
/// `(marker, code)`, every loop over the vectors unrolled (llvmpipe counts loop iterations).
/// With `k = 0` every marker is replaced by nothing, so the kernel is the plain one.
fn tangent_code(k: usize) -> Vec<(&'static str, String)> {
    let markers = [
        "//@TANGENT",
        "//@BALL_K_FIELDS",
        "//@BALL_K_ADD",
        "//@ACC_K_FIELDS",
        "//@ACC_K_SET",
        "//@XI_LOAD",
        "//@XI_STEP",
        "//@XI_ACCEPT",
        "//@XI_REV_END",
        "//@XI_STORE",
    ];
    if k == 0 {
        return markers.iter().map(|m| (*m, String::new())).collect();
    }
    let mut load = format!(
        "    // {k} tangent vector(s) (docs/model.md §7) and the weight 1/ω² of their norm.\n    let tb = lane * {}u;\n    let inv_w2 = real(1.0) / (lp.speed_rad_s * lp.speed_rad_s);\n",
        4 * k
    );
    let (mut step, mut accept, mut store) = (String::new(), String::new(), String::new());
    let mut renorm = String::from(
        "            // End of revolution `rev`: renormalise the tangent vectors (modified Gram–Schmidt in\n            // the weighted norm, as lyapunov::renormalize) and record their growth.\n",
    );
    for j in 0..k {
        let b = 4 * j;
        load.push_str(&format!(
            "    var xi{j} = vec4<real>(tangents[tb + {b}u], tangents[tb + {}u], tangents[tb + {}u], tangents[tb + {}u]);\n",
            b + 1,
            b + 2,
            b + 3
        ));
        // The same RK4 stages as the state, J evaluated at each stage state.
        let stages = [
            format!("let t1_{j} = tangent_rate(lp, a1, xi{j});"),
            format!("let t2_{j} = tangent_rate(lp, a2, xi{j} + hh * t1_{j});"),
            format!("let t3_{j} = tangent_rate(lp, a3, xi{j} + hh * t2_{j});"),
            format!("let t4_{j} = tangent_rate(lp, a4, xi{j} + h * t3_{j});"),
            format!("let nxi{j} = xi{j} + h6 * (t1_{j} + real(2.0) * t2_{j} + real(2.0) * t3_{j} + t4_{j});"),
        ];
        for line in stages {
            step.push_str(&format!("            {line}\n"));
        }
        accept.push_str(&format!("                xi{j} = nxi{j};\n"));
        for i in 0..j {
            renorm.push_str(&format!(
                "            let r{i}_{j} = wdot(xi{i}, xi{j}, inv_w2);\n            xi{j} = xi{j} - r{i}_{j} * xi{i};\n"
            ));
        }
        renorm.push_str(&format!(
            "            let norm{j} = sqrt(wdot(xi{j}, xi{j}, inv_w2));\n            xi{j} = xi{j} * (real(1.0) / norm{j});\n"
        ));
        for (q, c) in ["x", "y", "z", "w"].iter().enumerate() {
            store.push_str(&format!("    tangents[tb + {}u] = xi{j}.{c};\n", b + q));
        }
    }
    renorm.push_str(&format!(
        "            if (rev >= ctrl.record_from) {{\n                let gb = (lane * ctrl.rec_cap + ctrl.rec_slot0 + (rev - ctrl.record_from)) * {k}u;\n"
    ));
    for j in 0..k {
        renorm.push_str(&format!("                growth[gb + {j}u] = growth_value(norm{j});\n"));
    }
    renorm.push_str("            }\n");
    let fields = "    kxx: real,\n    kxy: real,\n    kyy: real,\n";
    let code = [
        TANGENT_WGSL.to_string(),
        fields.to_string(),
        "        add_ball_stiffness(b, lp, d, c, s);\n".to_string(),
        fields.to_string(),
        "    a.kxx = b.kxx;\n    a.kxy = b.kxy;\n    a.kyy = b.kyy;\n".to_string(),
        load,
        step,
        accept,
        renorm,
        store,
    ];
    markers.into_iter().zip(code).collect()
}

/// The generated constants: the workgroup size and the law codes ([`super::layout::LAW_CODES`]).
pub fn wgsl_consts(workgroup_size: u32) -> String {
    let mut c = format!("const WG_SIZE: u32 = {workgroup_size}u;\n");
    for (name, code) in super::layout::LAW_CODES {
        c.push_str(&format!("const {name}: u32 = {code}u;\n"));
    }
    c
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

/// Assembles the kernel for a precision, a workgroup size, a largest ball count and a number
/// of tangent vectors (0, 1 or 4: `LyapunovMode::vectors`).
pub fn assemble(
    precision: Precision,
    workgroup_size: u32,
    max_balls: u32,
    tangents: usize,
) -> Result<String, GpuError> {
    if max_balls < 3 {
        return Err(GpuError::InvalidInput(format!("n_balls must be >= 3, got {max_balls}")));
    }
    if ![0, 1, 4].contains(&tangents) {
        return Err(GpuError::InvalidInput(format!("tangent vectors must be 0, 1 or 4, got {tangents}")));
    }
    let src = replace_once(ROTOR_WGSL, "alias real = f32;", &format!("alias real = {};", precision.wgsl()))?;
    let src = replace_once(&src, "//@CONSTS", &wgsl_consts(workgroup_size))?;
    let src = replace_once(&src, "//@STRUCTS", &wgsl_structs())?;
    let phase = match precision {
        Precision::F32 => PHASE_F32_WGSL,
        Precision::F64 => PHASE_F64_WGSL,
    };
    let mut src = replace_once(&src, "//@PHASE", phase)?;
    for (marker, code) in tangent_code(tangents) {
        src = replace_once(&src, marker, &code)?;
    }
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
