//! Ball-bearing geometry (SKF 6312 preset), cage ratio and ball-pass (VC) frequency.

use crate::error::{positive, InputError};
use serde::{Deserialize, Serialize};

/// Geometry of a deep-groove ball bearing with a fixed outer race.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bearing {
    /// Number of balls `Nb` (≥ 3).
    pub n_balls: u32,
    /// Ball diameter `Db` in mm.
    pub ball_diameter_mm: f64,
    /// Inner raceway radius `ri` in mm (half the raceway diameter).
    pub inner_race_radius_mm: f64,
    /// Outer raceway radius `ro` in mm (> `ri`).
    pub outer_race_radius_mm: f64,
}

impl Bearing {
    /// SKF 6312 (paper Table 1): 8 balls of 22.02 mm, raceway diameters 73.62 / 117.67 mm.
    pub const SKF_6312: Bearing =
        Bearing { n_balls: 8, ball_diameter_mm: 22.02, inner_race_radius_mm: 36.81, outer_race_radius_mm: 58.835 };

    /// Cage (ball-set) speed as a fraction of shaft speed: `κ = ri / (ri + ro)` (dimensionless).
    pub fn cage_ratio(&self) -> f64 {
        self.inner_race_radius_mm / (self.inner_race_radius_mm + self.outer_race_radius_mm)
    }

    /// Varying-compliance (ball-pass) frequency as a multiple of shaft speed: `Nb κ`.
    pub fn vc_order(&self) -> f64 {
        self.n_balls as f64 * self.cage_ratio()
    }

    /// Rejects geometry that cannot be a bearing.
    pub fn validate(&self, prefix: &str) -> Result<(), InputError> {
        if self.n_balls < 3 || self.n_balls > 64 {
            return Err(InputError::new(format!("{prefix}n_balls"), self.n_balls, "must be an integer from 3 to 64"));
        }
        positive(&format!("{prefix}ball_diameter_mm"), self.ball_diameter_mm)?;
        positive(&format!("{prefix}inner_race_radius_mm"), self.inner_race_radius_mm)?;
        positive(&format!("{prefix}outer_race_radius_mm"), self.outer_race_radius_mm)?;
        if self.inner_race_radius_mm >= self.outer_race_radius_mm {
            return Err(InputError::new(
                format!("{prefix}inner_race_radius_mm"),
                self.inner_race_radius_mm,
                format!("must be smaller than outer_race_radius_mm = {}", self.outer_race_radius_mm),
            ));
        }
        Ok(())
    }
}

impl Default for Bearing {
    fn default() -> Self {
        Self::SKF_6312
    }
}
