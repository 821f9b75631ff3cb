//! `sweep-gpu`: steady-state dynamics of a rigid rotor on nonlinear ball bearings, swept over
//! parameter grids on the GPU (WGSL) with an f64 CPU reference.

pub mod error;
pub mod integrate;
pub mod model;
pub mod output;
pub mod report;
pub mod statics;
pub mod trace;
