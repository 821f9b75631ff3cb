//! Per-ball contact laws (docs/model.md §2): force, stiffness, potential and declared validity range.

use super::Real;
use crate::error::{finite, positive, InputError};

/// Paper Eq. (6): Hertz per-ball stiffness `cb`, N/m^1.5.
pub const PAPER_HERTZ_CB: f64 = 7.20e9;
/// Paper Eq. (7): cubic per-ball coefficients `ae` N/m³, `be` N/m², `ce` N/m.
pub const PAPER_CUBIC: [f64; 3] = [-1.59e14, 3.43e11, 3.67e7];
/// Deformation up to which the cubic fit was made (paper §2: 1000 µm), in m.
pub const CUBIC_FIT_RANGE_M: f64 = 1000e-6;

/// A per-ball contact law `Fe(δ)` for deformation `δ > 0` in m, force in N.
///
/// Adding a law touches: a variant here with its `NAMES` entry, `name`, `validity_limit_m`,
/// `coefficients`, `cast`, `force`, `stiffness` and `potential`; its keys in `src/spec/validate.rs`
/// (`laws.*`, parsing and the resolved coefficients); the per-bearing scaling in
/// `src/statics.rs`; the chunk key in `src/engine/simd.rs` (or it runs on the scalar path);
/// `LAW_CODES`, `law_code` and `scaled_coefficients` in `src/gpu/layout.rs`, `unsupported_law` in
/// `src/gpu/shader.rs`, and a branch in `contact_force` (`shaders/rotor.wgsl`) and
/// `contact_stiffness` (`shaders/rotor_tangent.wgsl`) with its helpers in
/// `shaders/rotor_phase_f32.wgsl` / `rotor_phase_f64.wgsl`; its colour (`law_color` in
/// `src/plot/style.rs`) and marker (`src/plot/curves.rs`) in the figures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ContactLaw<T = f64> {
    /// `Fe = cb δ^1.5`, `cb` in N/m^1.5.
    Hertz { cb: T },
    /// `Fe = a δ³ + b δ² + c δ`, `a` N/m³, `b` N/m², `c` N/m.
    Cubic { a: T, b: T, c: T },
    /// `Fe = k δ^n`, `k` in N/m^n, `n` dimensionless.
    Power { k: T, n: T },
}

impl ContactLaw<f64> {
    /// The paper's Hertz law (Eq. 6).
    pub const PAPER_HERTZ: Self = ContactLaw::Hertz { cb: PAPER_HERTZ_CB };
    /// The paper's cubic law (Eq. 7).
    pub const PAPER_CUBIC: Self = ContactLaw::Cubic { a: PAPER_CUBIC[0], b: PAPER_CUBIC[1], c: PAPER_CUBIC[2] };

    /// The paper's law(s) by the `trace`/`static` choice `hertz`, `cubic` or `both` (`None`
    /// for any other word).
    pub fn paper_laws(choice: &str) -> Option<Vec<Self>> {
        match choice {
            "hertz" => Some(vec![Self::PAPER_HERTZ]),
            "cubic" => Some(vec![Self::PAPER_CUBIC]),
            "both" => Some(vec![Self::PAPER_HERTZ, Self::PAPER_CUBIC]),
            _ => None,
        }
    }

    /// The names of the laws in files, in display order: `hertz`, `cubic`, `power`.
    pub const NAMES: [&'static str; 3] = ["hertz", "cubic", "power"];

    /// Short lowercase name used in files (one of [`Self::NAMES`]).
    pub fn name(&self) -> &'static str {
        match self {
            ContactLaw::Hertz { .. } => Self::NAMES[0],
            ContactLaw::Cubic { .. } => Self::NAMES[1],
            ContactLaw::Power { .. } => Self::NAMES[2],
        }
    }

    /// Largest per-ball deformation in m for which the law is declared valid.
    pub fn validity_limit_m(&self) -> f64 {
        match self {
            ContactLaw::Cubic { .. } => CUBIC_FIT_RANGE_M,
            ContactLaw::Hertz { .. } | ContactLaw::Power { .. } => f64::INFINITY,
        }
    }

    /// The largest force in N the law gives on `[0, d]` for a deformation `d` in m: `Fe(d)` for
    /// a law whose force rises with `δ` (Hertz, power); for the cubic also its value at a
    /// stationary point inside (the force peak at 1.49 mm with the paper's coefficients), which
    /// a ball passes through on its way to `d`. 0 for `d ≤ 0`.
    pub fn peak_force_up_to(&self, d: f64) -> f64 {
        if !(d > 0.0) {
            return 0.0;
        }
        let at_end = self.force(d);
        match *self {
            ContactLaw::Cubic { a, b, c } => {
                // Stationary points: 3a δ² + 2b δ + c = 0.
                let disc = 4.0 * b * b - 12.0 * a * c;
                let mut best = at_end;
                if a != 0.0 && disc >= 0.0 {
                    for r in [(-2.0 * b + disc.sqrt()) / (6.0 * a), (-2.0 * b - disc.sqrt()) / (6.0 * a)] {
                        if r > 0.0 && r < d {
                            best = best.max(self.force(r));
                        }
                    }
                } else if a == 0.0 && b != 0.0 {
                    let r = -c / (2.0 * b);
                    if r > 0.0 && r < d {
                        best = best.max(self.force(r));
                    }
                }
                best.max(0.0)
            }
            ContactLaw::Hertz { .. } | ContactLaw::Power { .. } => at_end.max(0.0),
        }
    }

    /// The coefficients with their names and units, e.g. `("cb [N/m^1.5]", 7.2e9)`.
    pub fn coefficients(&self) -> Vec<(&'static str, f64)> {
        match *self {
            ContactLaw::Hertz { cb } => vec![("cb [N/m^1.5]", cb)],
            ContactLaw::Cubic { a, b, c } => {
                vec![("ae [N/m^3]", a), ("be [N/m^2]", b), ("ce [N/m]", c)]
            }
            ContactLaw::Power { k, n } => vec![("k [N/m^n]", k), ("n [-]", n)],
        }
    }

    /// Rejects coefficients that do not give a restoring contact.
    pub fn validate(&self, prefix: &str) -> Result<(), InputError> {
        match *self {
            ContactLaw::Hertz { cb } => positive(&format!("{prefix}hertz_cb_n_per_m1_5"), cb),
            ContactLaw::Cubic { a, b, c } => {
                finite(&format!("{prefix}cubic_a_n_per_m3"), a)?;
                finite(&format!("{prefix}cubic_b_n_per_m2"), b)?;
                positive(&format!("{prefix}cubic_c_n_per_m"), c)
            }
            ContactLaw::Power { k, n } => {
                positive(&format!("{prefix}power_k_n_per_m_pow_n"), k)?;
                if !(n.is_finite() && (1.0..=4.0).contains(&n)) {
                    return Err(InputError::new(format!("{prefix}power_exponent"), n, "must be in [1, 4]"));
                }
                Ok(())
            }
        }
    }
}

impl<T: Real> ContactLaw<T> {
    /// The same law in another precision.
    pub fn cast<U: Real>(&self) -> ContactLaw<U> {
        let c = |v: T| U::of(v.to64());
        match *self {
            ContactLaw::Hertz { cb } => ContactLaw::Hertz { cb: c(cb) },
            ContactLaw::Cubic { a, b, c: lin } => ContactLaw::Cubic { a: c(a), b: c(b), c: c(lin) },
            ContactLaw::Power { k, n } => ContactLaw::Power { k: c(k), n: c(n) },
        }
    }

    /// Contact force in N for a deformation `d > 0` in m (`δ^1.5 = δ·√δ`).
    #[inline(always)]
    pub fn force(&self, d: T) -> T {
        match *self {
            ContactLaw::Hertz { cb } => cb * d * d.sqrt(),
            ContactLaw::Cubic { a, b, c } => ((a * d + b) * d + c) * d,
            ContactLaw::Power { k, n } => k * d.powf(n),
        }
    }

    /// Contact stiffness `dFe/dδ` in N/m at deformation `d > 0` in m.
    #[inline(always)]
    pub fn stiffness(&self, d: T) -> T {
        match *self {
            ContactLaw::Hertz { cb } => T::of(1.5) * cb * d.sqrt(),
            ContactLaw::Cubic { a, b, c } => (T::of(3.0) * a * d + T::of(2.0) * b) * d + c,
            ContactLaw::Power { k, n } => k * n * d.powf(n - T::one()),
        }
    }

    /// Contact potential energy `∫₀^d Fe` in J at deformation `d > 0` in m.
    pub fn potential(&self, d: T) -> T {
        match *self {
            ContactLaw::Hertz { cb } => cb * d * d * d.sqrt() / T::of(2.5),
            ContactLaw::Cubic { a, b, c } => ((a / T::of(4.0) * d + b / T::of(3.0)) * d + c / T::of(2.0)) * d * d,
            ContactLaw::Power { k, n } => k * d.powf(n + T::one()) / (n + T::one()),
        }
    }
}
