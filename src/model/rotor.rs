//! Rotor parameters and one complete rotor–bearing instance.

use super::{Bearing, ContactLaw};
use crate::error::{non_negative, positive, InputError};
use serde::{Deserialize, Serialize};

/// Standard gravity in m/s².
pub const STANDARD_GRAVITY_M_S2: f64 = 9.81;

/// The rigid rotor: mass, viscous damping, unbalance and gravity.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Rotor {
    /// Rotor mass `m` carried by the bearing, kg.
    pub mass_kg: f64,
    /// Viscous damping `c`, N·s/m (the paper prints none; 5000 is an assumption).
    pub damping_n_s_per_m: f64,
    /// Mass offset (eccentricity) `e`, m.
    pub eccentricity_m: f64,
    /// Gravity `g` along +y (downward), m/s².
    pub gravity_m_s2: f64,
}

impl Default for Rotor {
    /// docs/model.md §4 starting values: 500 kg, 5000 N·s/m, e = 20 µm, g = 9.81 m/s².
    fn default() -> Self {
        Rotor { mass_kg: 500.0, damping_n_s_per_m: 5000.0, eccentricity_m: 20e-6, gravity_m_s2: STANDARD_GRAVITY_M_S2 }
    }
}

/// One rotor on one bearing with one contact law and one clearance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct System {
    pub bearing: Bearing,
    pub law: ContactLaw,
    pub rotor: Rotor,
    /// Radial internal clearance `2δ0`, m.
    pub radial_clearance_m: f64,
}

impl System {
    /// The paper's bearing with docs/model.md §4 defaults and clearance `2δ0 = 20 µm`.
    pub fn paper_default(law: ContactLaw) -> Self {
        System { bearing: Bearing::SKF_6312, law, rotor: Rotor::default(), radial_clearance_m: 20e-6 }
    }

    /// Half the radial clearance `δ0`, m.
    pub fn half_clearance_m(&self) -> f64 {
        0.5 * self.radial_clearance_m
    }

    /// Rejects every parameter outside its physical range, naming it.
    pub fn validate(&self) -> Result<(), InputError> {
        self.bearing.validate("bearing.")?;
        self.law.validate("law.")?;
        positive("rotor.mass_kg", self.rotor.mass_kg)?;
        non_negative("rotor.damping_n_s_per_m", self.rotor.damping_n_s_per_m)?;
        non_negative("rotor.eccentricity_m", self.rotor.eccentricity_m)?;
        crate::error::finite("rotor.gravity_m_s2", self.rotor.gravity_m_s2)?;
        non_negative("radial_clearance_m", self.radial_clearance_m)
    }
}
