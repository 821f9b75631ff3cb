//! The floating-point abstraction the model is generic over (`f32` for the GPU mirror, `f64`
//! for the reference).

use num_traits::Float;
use std::fmt::Debug;

/// A real scalar the physics can be evaluated in.
pub trait Real: Float + Debug + Send + Sync + Default + 'static {
    /// Converts an `f64` constant (rounding for `f32`).
    fn of(v: f64) -> Self;
    /// Widens to `f64`.
    fn to64(self) -> f64;
}

impl Real for f64 {
    #[inline(always)]
    fn of(v: f64) -> Self {
        v
    }
    #[inline(always)]
    fn to64(self) -> f64 {
        self
    }
}

impl Real for f32 {
    #[inline(always)]
    fn of(v: f64) -> Self {
        v as f32
    }
    #[inline(always)]
    fn to64(self) -> f64 {
        self as f64
    }
}
