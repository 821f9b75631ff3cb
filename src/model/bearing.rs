//! Ball-bearing geometry (SKF 6312 preset), cage ratio and ball-pass (VC) frequency, and the
//! groove conformities, elastic constants and contact-pressure limit its Hertz contacts
//! (`model::contact`) are computed from.

use super::contact::{
    Material, BEARING_STEEL, DEFAULT_INNER_CONFORMITY, DEFAULT_OUTER_CONFORMITY, ISO76_BALL_PRESSURE_LIMIT_MPA,
};
use crate::error::{positive, shown, InputError};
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
    /// Inner groove conformity `fi = groove radius / Db` (0.5 < fi ≤ 1; the paper prints none,
    /// default ISO 76's 0.52).
    #[serde(default = "default_inner_conformity")]
    pub inner_conformity: f64,
    /// Outer groove conformity `fo` (0.5 < fo ≤ 1; default ISO 76's 0.53).
    #[serde(default = "default_outer_conformity")]
    pub outer_conformity: f64,
    /// Young's modulus of balls and rings, GPa (default 207, bearing steel as in ISO 76).
    #[serde(default = "default_elastic_modulus_gpa")]
    pub elastic_modulus_gpa: f64,
    /// Poisson's ratio of balls and rings (0 ≤ ν < 0.5; default 0.3).
    #[serde(default = "default_poisson_ratio")]
    pub poisson_ratio: f64,
    /// Hertz pressure at the most loaded contact above which a point is flagged, MPa
    /// (default 4200, the ISO 76 static limit for ball bearings).
    #[serde(default = "default_contact_pressure_limit_mpa")]
    pub contact_pressure_limit_mpa: f64,
}

fn default_inner_conformity() -> f64 {
    DEFAULT_INNER_CONFORMITY
}
fn default_outer_conformity() -> f64 {
    DEFAULT_OUTER_CONFORMITY
}
fn default_elastic_modulus_gpa() -> f64 {
    BEARING_STEEL.elastic_modulus_pa / 1e9
}
fn default_poisson_ratio() -> f64 {
    BEARING_STEEL.poisson_ratio
}
fn default_contact_pressure_limit_mpa() -> f64 {
    ISO76_BALL_PRESSURE_LIMIT_MPA
}

/// How much a ball may exceed the radial gap `ro − ri` between the raceways, as a fraction of
/// the gap (rounding of catalogue dimensions); see [`Bearing::validate`].
pub const GAP_ALLOWANCE: f64 = 0.01;

/// Allowed ball diameters and raceway radii, mm.
pub const GEOMETRY_MM_RANGE: (f64, f64) = (0.1, 5000.0);

impl Bearing {
    /// SKF 6312 (paper Table 1): 8 balls of 22.02 mm, raceway diameters 73.62 / 117.67 mm.
    /// Its conformities, material and pressure limit are the defaults above (the paper prints none).
    pub const SKF_6312: Bearing = Bearing {
        n_balls: 8,
        ball_diameter_mm: 22.02,
        inner_race_radius_mm: 36.81,
        outer_race_radius_mm: 58.835,
        inner_conformity: DEFAULT_INNER_CONFORMITY,
        outer_conformity: DEFAULT_OUTER_CONFORMITY,
        elastic_modulus_gpa: BEARING_STEEL.elastic_modulus_pa / 1e9,
        poisson_ratio: BEARING_STEEL.poisson_ratio,
        contact_pressure_limit_mpa: ISO76_BALL_PRESSURE_LIMIT_MPA,
    };

    /// A bearing of this geometry with the default conformities, material and pressure limit.
    pub fn with_geometry(
        n_balls: u32,
        ball_diameter_mm: f64,
        inner_race_radius_mm: f64,
        outer_race_radius_mm: f64,
    ) -> Self {
        Bearing { n_balls, ball_diameter_mm, inner_race_radius_mm, outer_race_radius_mm, ..Self::SKF_6312 }
    }

    /// The elastic constants of balls and rings.
    pub fn material(&self) -> Material {
        Material { elastic_modulus_pa: self.elastic_modulus_gpa * 1e9, poisson_ratio: self.poisson_ratio }
    }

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
        let (lo, hi) = GEOMETRY_MM_RANGE;
        for (key, v) in [
            ("ball_diameter_mm", self.ball_diameter_mm),
            ("inner_race_radius_mm", self.inner_race_radius_mm),
            ("outer_race_radius_mm", self.outer_race_radius_mm),
        ] {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                return Err(InputError::new(
                    format!("{prefix}{key}"),
                    shown(v),
                    format!("must be from {lo} to {hi} mm (a miniature bearing to a slewing ring)"),
                ));
            }
        }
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
        for (key, f) in [("inner_conformity", self.inner_conformity), ("outer_conformity", self.outer_conformity)] {
            if !(f.is_finite() && f > 0.5 && f <= 1.0) {
                return Err(InputError::new(
                    format!("{prefix}{key}"),
                    f,
                    "must be a groove radius / ball diameter in (0.5, 1] (typically 0.515–0.54)",
                ));
            }
        }
        if !(self.elastic_modulus_gpa.is_finite() && self.elastic_modulus_gpa > 0.0 && self.elastic_modulus_gpa <= 1e4)
        {
            return Err(InputError::new(
                format!("{prefix}elastic_modulus_gpa"),
                self.elastic_modulus_gpa,
                "must be a Young's modulus in (0, 10000] GPa",
            ));
        }
        if !(self.poisson_ratio.is_finite() && (0.0..0.5).contains(&self.poisson_ratio)) {
            return Err(InputError::new(format!("{prefix}poisson_ratio"), self.poisson_ratio, "must be in [0, 0.5)"));
        }
        positive(&format!("{prefix}contact_pressure_limit_mpa"), self.contact_pressure_limit_mpa)?;
        Ok(())
    }
}

impl Default for Bearing {
    fn default() -> Self {
        Self::SKF_6312
    }
}
