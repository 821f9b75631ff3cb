//! Host/device memory layout: the `#[repr(C)]` bytemuck structs shared with `shaders/rotor.wgsl`, and the WGSL struct text generated from them (the single source of truth).
//!
//! Every struct is declared once, through [`gpu_struct!`]; the macro emits the Rust struct,
//! a field list, and [`GpuStruct::wgsl_struct`], which the shader assembler pastes into the
//! kernel in place of the `//@STRUCTS` marker. Real-valued fields use the WGSL alias `real`
//! (`f32` or `f64`, chosen by the host), so one declaration serves both precisions. Reals come
//! first and the number of `u32` fields is even, so neither precision has padding; the
//! const assertions below prove it, and a unit test checks every offset against naga's
//! reflection of the parsed shader.

use bytemuck::{Pod, Zeroable};

/// Floating-point type of a kernel variant (`f32` or `f64`).
pub trait Real: Pod + Zeroable + Copy + Default + PartialOrd + std::fmt::Debug + 'static {
    /// WGSL spelling of the scalar type.
    const WGSL: &'static str;
    /// Largest finite value (initial value of running minima).
    const MAX: Self;
    fn from_f64(v: f64) -> Self;
    fn to_f64(self) -> f64;
}

impl Real for f32 {
    const WGSL: &'static str = "f32";
    const MAX: Self = f32::MAX;
    fn from_f64(v: f64) -> Self {
        v as f32
    }
    fn to_f64(self) -> f64 {
        self as f64
    }
}

impl Real for f64 {
    const WGSL: &'static str = "f64";
    const MAX: Self = f64::MAX;
    fn from_f64(v: f64) -> Self {
        v
    }
    fn to_f64(self) -> f64 {
        self
    }
}

/// Kind of a struct member, as the WGSL generator sees it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FieldKind {
    /// The precision-dependent scalar (`real` in WGSL).
    Real,
    /// `u32`.
    U32,
}

/// A struct shared with the kernel.
pub trait GpuStruct {
    /// WGSL struct name.
    const NAME: &'static str;
    /// Members in declaration order.
    const FIELDS: &'static [(&'static str, FieldKind)];
    /// Byte offset of every member (same order as `FIELDS`) for the given real width in bytes.
    fn offsets(real_bytes: usize) -> Vec<usize> {
        let mut off = 0;
        Self::FIELDS
            .iter()
            .map(|(_, k)| {
                let o = off;
                off += match k {
                    FieldKind::Real => real_bytes,
                    FieldKind::U32 => 4,
                };
                o
            })
            .collect()
    }
    /// Byte offsets of the members in the Rust struct (`offset_of!`), same order as `FIELDS`.
    fn rust_offsets() -> Vec<usize>;
    /// Size of the Rust struct in bytes.
    fn rust_size() -> usize;
    /// The WGSL declaration of this struct.
    fn wgsl_struct() -> String {
        let mut s = format!("struct {} {{\n", Self::NAME);
        for (name, kind) in Self::FIELDS {
            let ty = match kind {
                FieldKind::Real => "real",
                FieldKind::U32 => "u32",
            };
            s.push_str(&format!("    {name}: {ty},\n"));
        }
        s.push_str("}\n");
        s
    }
}

macro_rules! field_kind {
    (R) => {
        FieldKind::Real
    };
    (u32) => {
        FieldKind::U32
    };
}

macro_rules! field_bytes {
    (R, $r:ty) => {
        core::mem::size_of::<$r>()
    };
    (u32, $r:ty) => {
        4usize
    };
}

/// Declares a struct generic over the real type `R` (instantiated for f32 and f64).
macro_rules! gpu_struct {
    ($(#[$meta:meta])* pub struct $name:ident<R> { $( $(#[$fm:meta])* pub $f:ident : $t:ident ),* $(,)? }) => {
        $(#[$meta])*
        #[repr(C)]
        #[derive(Clone, Copy, Debug, Default, PartialEq)]
        pub struct $name<R: Real> { $( $(#[$fm])* pub $f: $t ),* }

        // SAFETY: repr(C), all fields Pod; the const assertions below prove there is no padding.
        unsafe impl Zeroable for $name<f32> {}
        unsafe impl Pod for $name<f32> {}
        unsafe impl Zeroable for $name<f64> {}
        unsafe impl Pod for $name<f64> {}
        const _: () = {
            assert!(core::mem::size_of::<$name<f32>>() == 0 $( + field_bytes!($t, f32) )*);
            assert!(core::mem::size_of::<$name<f64>>() == 0 $( + field_bytes!($t, f64) )*);
        };

        impl<R: Real> GpuStruct for $name<R> {
            const NAME: &'static str = stringify!($name);
            const FIELDS: &'static [(&'static str, FieldKind)] = &[ $( (stringify!($f), field_kind!($t)) ),* ];
            fn rust_offsets() -> Vec<usize> {
                vec![ $( core::mem::offset_of!(Self, $f) ),* ]
            }
            fn rust_size() -> usize {
                core::mem::size_of::<Self>()
            }
        }
    };
    ($(#[$meta:meta])* pub struct $name:ident { $( $(#[$fm:meta])* pub $f:ident : u32 ),* $(,)? }) => {
        $(#[$meta])*
        #[repr(C)]
        #[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
        pub struct $name { $( $(#[$fm])* pub $f: u32 ),* }

        impl GpuStruct for $name {
            const NAME: &'static str = stringify!($name);
            const FIELDS: &'static [(&'static str, FieldKind)] = &[ $( (stringify!($f), FieldKind::U32) ),* ];
            fn rust_offsets() -> Vec<usize> {
                vec![ $( core::mem::offset_of!(Self, $f) ),* ]
            }
            fn rust_size() -> usize {
                core::mem::size_of::<Self>()
            }
        }
    };
}

gpu_struct! {
    /// Per-lane parameters (read-only on the device). Lengths are in the batch's length
    /// unit `L` (SI metres when `L = 1 m`), forces divided by `L` (N/L), times in seconds.
    pub struct LaneParams<R> {
        /// Contact-law coefficient 0 (Hertz `cb`, cubic `a`, power `k`), scaled to the length unit.
        pub c0: R,
        /// Contact-law coefficient 1 (cubic `b`, power exponent `n`).
        pub c1: R,
        /// Contact-law coefficient 2 (cubic `c`).
        pub c2: R,
        /// Rotor mass [kg].
        pub mass_kg: R,
        /// Viscous damping [N·s/m].
        pub damping_n_s_per_m: R,
        /// Mass eccentricity [L].
        pub eccentricity: R,
        /// Gravity [L/s²].
        pub gravity: R,
        /// Half radial clearance δ0 [L].
        pub half_clearance: R,
        /// Shaft speed ω [rad/s].
        pub speed_rad_s: R,
        /// Step h = 2π/(ωN) [s].
        pub step_s: R,
        /// Divergence bound on |x|, |y| [L] (1e-2 m).
        pub bound: R,
        /// cos(2π/Nb): ball-to-ball rotation.
        pub cos_ball: R,
        /// sin(2π/Nb).
        pub sin_ball: R,
        /// cos(π/N): shaft phase advance per half step (f64 kernel).
        pub shaft_half_cos: R,
        /// sin(π/N).
        pub shaft_half_sin: R,
        /// cos(πκ/N): cage angle advance per half step (f64 kernel).
        pub cage_half_cos: R,
        /// sin(πκ/N).
        pub cage_half_sin: R,
        /// κ/(2N): cage advance per half step in revolutions (f32 kernel).
        pub cage_half_rev: R,
        /// Contact law code: 0 Hertz, 1 cubic, 2 power (f32 only).
        pub law: u32,
        /// Number of balls Nb (≥ 3).
        pub n_balls: u32,
        /// Steps per revolution N.
        pub steps_per_rev: u32,
        /// N / S: steps between decimated record samples.
        pub record_stride: u32,
    }
}

gpu_struct! {
    /// Per-lane integration state (read-write, persists across dispatches and runs).
    /// Position in L, velocity in L/s.
    pub struct LaneState<R> {
        pub x: R,
        pub y: R,
        pub vx: R,
        pub vy: R,
        /// 0 = healthy; bit 0 = non-finite state, bit 1 = |x| or |y| beyond the bound. Non-zero freezes the lane.
        pub health: u32,
        /// Revolution (counted from the start of the run that froze it) at which the lane froze.
        pub fail_rev: u32,
        /// Step within that revolution.
        pub fail_step: u32,
        pub _pad: u32,
    }
}

gpu_struct! {
    /// Per-lane observables of one run (reset by the host at the start of every run).
    pub struct LaneAccum<R> {
        /// Minimum of x over step-start states of recording revolutions [L].
        pub min_x: R,
        pub max_x: R,
        /// Kahan-compensated sum of x [L] and its compensation term.
        pub sum_x: R,
        pub comp_x: R,
        pub min_y: R,
        pub max_y: R,
        pub sum_y: R,
        pub comp_y: R,
        /// Largest ball deformation δ > 0 seen at stage-1 evaluations of recording revolutions [L].
        pub max_deformation: R,
        pub _pad_r: R,
        /// Number of samples in the sums.
        pub samples: u32,
        /// Device step counter (loop iterations executed, frozen lanes included), low/high words.
        pub steps_lo: u32,
        pub steps_hi: u32,
        pub _pad: u32,
    }
}

gpu_struct! {
    /// Per-dispatch control block (uniform).
    pub struct Ctrl {
        /// Lanes in this sub-batch.
        pub lane_count: u32,
        /// Revolutions integrated by this dispatch.
        pub n_revs: u32,
        /// First revolution (local to the dispatch) that records; ≥ n_revs: none.
        pub record_from: u32,
        /// Record slot of local revolution `record_from`.
        pub rec_slot0: u32,
        /// Record slots per lane in the record buffers.
        pub rec_cap: u32,
        /// Decimated samples per revolution S (0 = no decimated record).
        pub samples_per_rev: u32,
        /// Test hook: the step counter under-reports by this many steps (simulated truncation).
        pub debug_drop_steps: u32,
        /// Revolution index of this dispatch's first revolution, counted from the start of the run.
        pub rev_base: u32,
    }
}

// ---------------------------------------------------------------- host → device encoding

use super::config::{BatchConfig, GpuInstance};
use crate::integrate::DIVERGENCE_LIMIT_M;
use crate::model::ContactLaw;

/// The kernel's law codes, by the name of the WGSL constant each is emitted as (the `law`
/// branch of `contact_force` in `shaders/rotor.wgsl`): the one home of the numbering.
pub const LAW_CODES: [(&str, u32); 3] = [("LAW_HERTZ", 0), ("LAW_CUBIC", 1), ("LAW_POWER", 2)];

/// WGSL law code of a contact law ([`LAW_CODES`]).
pub fn law_code(law: &ContactLaw) -> u32 {
    match law {
        ContactLaw::Hertz { .. } => LAW_CODES[0].1,
        ContactLaw::Cubic { .. } => LAW_CODES[1].1,
        ContactLaw::Power { .. } => LAW_CODES[2].1,
    }
}

/// Kernel coefficients (c0, c1, c2) for a length unit `l` m: the force divided by `l`.
fn scaled_coefficients(law: &ContactLaw, l: f64) -> [f64; 3] {
    match *law {
        ContactLaw::Hertz { cb } => [cb * l.sqrt(), 0.0, 0.0],
        ContactLaw::Cubic { a, b, c } => [a * l * l, b * l, c],
        ContactLaw::Power { k, n } => [k * l.powf(n - 1.0), n, 0.0],
    }
}

pub(crate) fn lane_params<R: Real>(p: &GpuInstance, config: &BatchConfig) -> LaneParams<R> {
    let l = config.length_unit_m;
    let n = p.steps_per_rev as f64;
    let kappa = config.cage_ratio;
    let [c0, c1, c2] = scaled_coefficients(&p.law, l);
    let tau = std::f64::consts::TAU;
    let pi = std::f64::consts::PI;
    let ball = tau / p.n_balls as f64;
    let r = R::from_f64;
    LaneParams {
        c0: r(c0),
        c1: r(c1),
        c2: r(c2),
        mass_kg: r(p.mass_kg),
        damping_n_s_per_m: r(p.damping_n_s_per_m),
        eccentricity: r(p.eccentricity_m / l),
        gravity: r(p.gravity_m_s2 / l),
        half_clearance: r(p.half_clearance_m / l),
        speed_rad_s: r(p.speed_rad_s),
        step_s: r(tau / (p.speed_rad_s * n)),
        bound: r(DIVERGENCE_LIMIT_M / l),
        cos_ball: r(ball.cos()),
        sin_ball: r(ball.sin()),
        shaft_half_cos: r((pi / n).cos()),
        shaft_half_sin: r((pi / n).sin()),
        cage_half_cos: r((pi * kappa / n).cos()),
        cage_half_sin: r((pi * kappa / n).sin()),
        cage_half_rev: r(kappa / (2.0 * n)),
        law: law_code(&p.law),
        n_balls: p.n_balls,
        steps_per_rev: p.steps_per_rev,
        record_stride: p.steps_per_rev.checked_div(config.record_samples_per_rev).unwrap_or(0),
    }
}

pub(crate) fn lane_state<R: Real>(s: &[f64; 4], l: f64) -> LaneState<R> {
    LaneState {
        x: R::from_f64(s[0] / l),
        y: R::from_f64(s[1] / l),
        vx: R::from_f64(s[2] / l),
        vy: R::from_f64(s[3] / l),
        ..Default::default()
    }
}

pub(crate) fn fresh_accum<R: Real>() -> LaneAccum<R> {
    let mut a = LaneAccum::<R>::default();
    a.min_x = R::MAX;
    a.min_y = R::MAX;
    a.max_x = R::from_f64(-R::MAX.to_f64());
    a.max_y = a.max_x;
    a
}
