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

/// How much a ball may exceed the radial gap `ro − ri` between the raceways, as a fraction of
/// the gap (rounding of catalogue dimensions); see [`Bearing::validate`].
pub const GAP_ALLOWANCE: f64 = 0.01;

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

    /// Rejects geometry that cannot be a bearing: besides counts and signs, a ball must fit
    /// between the raceways and the balls must not overlap around the pitch circle.
    ///
    /// The raceway radii are taken at the groove bottoms, so a ball fits when
    /// `Db ≤ ro − ri`; catalogue dimensions are rounded, so `Db` may exceed the gap by
    /// [`GAP_ALLOWANCE`] of it (the clearance the model integrates is `axes.clearance_um`, not
    /// this difference). Neighbouring ball centres on the pitch circle (radius `(ri + ro)/2`)
    /// are a chord `(ri + ro) sin(π/Nb)` apart, which must be at least `Db` (to first order
    /// `Nb · Db ≤ π (ri + ro)`).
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
        let gap = self.outer_race_radius_mm - self.inner_race_radius_mm;
        if self.ball_diameter_mm > gap * (1.0 + GAP_ALLOWANCE) {
            return Err(InputError::new(
                format!("{prefix}ball_diameter_mm"),
                self.ball_diameter_mm,
                format!(
                    "the ball must fit between the raceways: at most {prefix}outer_race_radius_mm − \
                     {prefix}inner_race_radius_mm = {gap} mm (+{}% for rounding)",
                    GAP_ALLOWANCE * 100.0
                ),
            ));
        }
        let chord = (self.inner_race_radius_mm + self.outer_race_radius_mm)
            * (std::f64::consts::PI / self.n_balls as f64).sin();
        if self.ball_diameter_mm > chord {
            let most = (1..=self.n_balls)
                .rev()
                .find(|&n| {
                    self.ball_diameter_mm
                        <= (self.inner_race_radius_mm + self.outer_race_radius_mm)
                            * (std::f64::consts::PI / n as f64).sin()
                })
                .unwrap_or(0);
            return Err(InputError::new(
                format!("{prefix}n_balls"),
                self.n_balls,
                format!(
                    "{} balls of {prefix}ball_diameter_mm = {} overlap around the pitch circle (neighbouring \
                     centres {chord:.4} mm apart, from {prefix}inner_race_radius_mm and \
                     {prefix}outer_race_radius_mm); at most {most} balls of that size fit",
                    self.n_balls, self.ball_diameter_mm
                ),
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
