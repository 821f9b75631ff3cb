//! What a GPU batch is asked to run: its rotor instances (SI units) and the batch-wide
//! settings, with their defaults. The bottom of the GPU host: layout, sizing and the batch
//! runner all read it.

use crate::lyapunov::LyapunovMode;
use crate::model::{ContactLaw, Precision, System};

/// Default bound on RK4 steps (= loop iterations) per invocation per dispatch. llvmpipe stops
/// every loop of an invocation after 65535 iterations in total; the kernel's only loop is the
/// step loop (the ball and tangent loops are unrolled), so 16384 leaves a 4x margin.
pub const DEFAULT_MAX_STEPS_PER_DISPATCH: u32 = 16384;
/// Largest number of revolutions one dispatch integrates (bounds the phase table).
pub const MAX_REVS_PER_DISPATCH: u32 = 4096;
/// Default byte budget of each record buffer (Poincaré, decimated) of a sub-batch.
pub const DEFAULT_RECORD_BUDGET_BYTES: u64 = 64 << 20;

/// Batch-wide settings.
#[derive(Clone, Debug)]
pub struct BatchConfig {
    pub precision: Precision,
    /// κ = ri/(ri+ro) (0.38486 for SKF 6312).
    pub cage_ratio: f64,
    /// S: decimated x, y samples per recording revolution (0 = none). Divides every N.
    pub record_samples_per_rev: u32,
    /// Test/tuning hook: cap on lanes per sub-batch (None = adapter limits only).
    pub max_lanes_per_sub_batch: Option<usize>,
    /// Bound on steps per invocation per dispatch (see [`DEFAULT_MAX_STEPS_PER_DISPATCH`]).
    pub max_steps_per_dispatch: u32,
    /// Byte budget of each record buffer.
    pub record_budget_bytes: u64,
    /// Length unit L of the device state [m] (1.0 = SI metres). See the module report on scaling.
    pub length_unit_m: f64,
    /// Test hook: the device step counter under-reports by this many steps per dispatch.
    pub debug_drop_steps: u32,
    /// Tangent vectors each lane carries (`LyapunovMode::vectors`: 0, 1 or 4; docs/model.md §7).
    /// With `Off` the kernel holds no tangent code at all.
    pub lyapunov: LyapunovMode,
}

impl BatchConfig {
    /// Defaults for a precision, κ and S.
    pub fn new(precision: Precision, cage_ratio: f64, record_samples_per_rev: u32) -> Self {
        BatchConfig {
            precision,
            cage_ratio,
            record_samples_per_rev,
            max_lanes_per_sub_batch: None,
            max_steps_per_dispatch: DEFAULT_MAX_STEPS_PER_DISPATCH,
            record_budget_bytes: DEFAULT_RECORD_BUDGET_BYTES,
            length_unit_m: 1.0,
            debug_drop_steps: 0,
            lyapunov: LyapunovMode::Off,
        }
    }
}

/// One rotor/bearing instance (SI units).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GpuInstance {
    pub law: ContactLaw,
    pub mass_kg: f64,
    pub damping_n_s_per_m: f64,
    pub eccentricity_m: f64,
    pub gravity_m_s2: f64,
    /// δ0, half the radial internal clearance.
    pub half_clearance_m: f64,
    /// ω > 0.
    pub speed_rad_s: f64,
    /// Nb ≥ 3.
    pub n_balls: u32,
    /// N, a multiple of the batch's `record_samples_per_rev`.
    pub steps_per_rev: u32,
}

impl GpuInstance {
    /// The instance of `system` turning at `speed_rad_s` with `steps_per_rev` steps.
    pub fn new(system: &System, speed_rad_s: f64, steps_per_rev: u32) -> Self {
        GpuInstance {
            law: system.law,
            mass_kg: system.rotor.mass_kg,
            damping_n_s_per_m: system.rotor.damping_n_s_per_m,
            eccentricity_m: system.rotor.eccentricity_m,
            gravity_m_s2: system.rotor.gravity_m_s2,
            half_clearance_m: system.half_clearance_m(),
            speed_rad_s,
            n_balls: system.bearing.n_balls,
            steps_per_rev,
        }
    }
}
