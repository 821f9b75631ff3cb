//! The ranges of the physical parameters the tool accepts, in one place: the spec's axes,
//! `static`, `trace` and `fit` all check against these.

/// Allowed values of `axes.mass_kg`, kg (also `static --mass-kg`).
pub const MASS_KG_RANGE: (f64, f64) = (1e-6, 1e7);
/// Allowed values of `axes.clearance_um`, µm (also `static --clearance-um`).
pub const CLEARANCE_UM_RANGE: (f64, f64) = (0.0, 1e4);
/// Allowed values of `axes.eccentricity_um`, µm (also `trace --eccentricity-um`).
pub const ECCENTRICITY_UM_RANGE: (f64, f64) = (0.0, 1e4);
/// Allowed values of `rotor.gravity_m_s2`, m/s² (also `static --gravity-m-s2`): none to a
/// thousand g, the load a bearing test rig applies at most.
pub const GRAVITY_M_S2_RANGE: (f64, f64) = (0.0, 1e4);
