//! Steady-state observables computed from recorded samples.
pub mod poincare;
pub mod spectrum;
pub mod stats;
