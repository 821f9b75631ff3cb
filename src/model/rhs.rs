//! Right-hand side of the equations of motion (docs/model.md §1), generic over precision.
//!
//! **Declared twins.** This right-hand side exists three times, and a change to one is a change
//! to all three:
//! * here, generic over f32/f64 — the reference, stepped by [`crate::integrate::rk4_step`];
//! * [`crate::engine::simd`], the same operations in the same order across instances in f64
//!   (bound bit-for-bit by `simd_is_bit_identical_to_scalar_even_at_sensitive_points` and
//!   `simd_matches_scalar_within_1e_12_on_random_points_of_both_laws` in `tests/simd.rs`);
//! * `shaders/rotor.wgsl` (with `rotor_phase_*.wgsl`, `rotor_tangent.wgsl` and the ball loop
//!   unrolled by `src/gpu/shader.rs`), bound by `f64_matches_reference`,
//!   `f32_matches_reference` and `f64_log_growths_and_exponents_match_the_reference` in
//!   `src/gpu/tests.rs` and by `tests/gpu.rs`.

use super::{ContactLaw, Real, System};

/// State `[x, y, vx, vy]`: displacements in m (y positive downward), velocities in m/s.
pub type State<T> = [T; 4];

/// Per-instance constants of the equations of motion at one shaft speed, in SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coeffs<T> {
    pub law: ContactLaw<T>,
    /// Number of balls `Nb`.
    pub n_balls: u32,
    /// `cos(2π/Nb)`, `sin(2π/Nb)`: the fixed rotation from one ball to the next.
    pub ball_step: (T, T),
    /// Half clearance `δ0`, m.
    pub half_clearance: T,
    /// `1/m`, 1/kg.
    pub inv_mass: T,
    /// Viscous damping `c`, N·s/m.
    pub damping: T,
    /// Gravity `g`, m/s².
    pub gravity: T,
    /// Unbalance acceleration amplitude `e ω²`, m/s².
    pub unbalance: T,
}

/// Phases at one RHS evaluation, given as cosines and sines so that a kernel without
/// trigonometry (f64 WGSL) can be fed from the host.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Phase<T> {
    /// `cos ωt`, `sin ωt` of the shaft (unbalance) angle.
    pub shaft: (T, T),
    /// `cos θc`, `sin θc` of the cage angle (ball 1's position).
    pub cage: (T, T),
}

impl Coeffs<f64> {
    /// Constants for `system` turning at `speed_rad_s`.
    pub fn new(system: &System, speed_rad_s: f64) -> Self {
        let step = std::f64::consts::TAU / system.bearing.n_balls as f64;
        Coeffs {
            law: system.law,
            n_balls: system.bearing.n_balls,
            ball_step: (step.cos(), step.sin()),
            half_clearance: system.half_clearance_m(),
            inv_mass: 1.0 / system.rotor.mass_kg,
            damping: system.rotor.damping_n_s_per_m,
            gravity: system.rotor.gravity_m_s2,
            unbalance: system.rotor.eccentricity_m * speed_rad_s * speed_rad_s,
        }
    }
}

impl<T: Real> Coeffs<T> {
    /// The same constants in another precision.
    pub fn cast<U: Real>(&self) -> Coeffs<U> {
        let c = |v: T| U::of(v.to64());
        Coeffs {
            law: self.law.cast(),
            n_balls: self.n_balls,
            ball_step: (c(self.ball_step.0), c(self.ball_step.1)),
            half_clearance: c(self.half_clearance),
            inv_mass: c(self.inv_mass),
            damping: c(self.damping),
            gravity: c(self.gravity),
            unbalance: c(self.unbalance),
        }
    }

    /// Bearing force `(Fx, Fy)` in N on the shaft at `(x, y)` m, and the largest ball
    /// deformation `max δ_j` in m (negative when no ball touches).
    #[inline(always)]
    pub fn bearing_force(&self, x: T, y: T, cage: (T, T)) -> (T, T, T) {
        let (fx, fy, _, max_d) = self.contact(x, y, cage, false);
        (fx, fy, max_d)
    }

    /// The one ball loop: bearing force `(Fx, Fy)` in N, with `stiffness` the stiffness
    /// `[Kxx, Kxy, Kyy]` in N/m (else zeros), and `max δ_j` in m, at `(x, y)` m.
    ///
    /// Ball `j` sits at `θc + 2π j/Nb`; its direction follows from ball `j−1`'s by the fixed
    /// rotation `ball_step`, so one sincos per evaluation serves all balls.
    #[inline(always)]
    fn contact(&self, x: T, y: T, cage: (T, T), stiffness: bool) -> (T, T, [T; 3], T) {
        let (cr, sr) = self.ball_step;
        let (mut c, mut s) = cage;
        let (mut fx, mut fy) = (T::zero(), T::zero());
        let mut k = [T::zero(); 3];
        let mut max_d = T::neg_infinity();
        for _ in 0..self.n_balls {
            let d = x * c + y * s - self.half_clearance;
            max_d = max_d.max(d);
            if d > T::zero() {
                let f = self.law.force(d);
                fx = fx + f * c;
                fy = fy + f * s;
                if stiffness {
                    let kb = self.law.stiffness(d);
                    k[0] = k[0] + kb * c * c;
                    k[1] = k[1] + kb * c * s;
                    k[2] = k[2] + kb * s * s;
                }
            }
            (c, s) = next_ball((c, s), (cr, sr));
        }
        (fx, fy, k, max_d)
    }

    /// Time derivative of `state` at phases `ph`, and the largest ball deformation in m.
    #[inline(always)]
    pub fn derivative(&self, state: &State<T>, ph: &Phase<T>) -> (State<T>, T) {
        let (d, _, max_d) = self.derivative_tangent::<0>(state, &[], ph);
        (d, max_d)
    }

    /// Time derivative of `state` and of `K` tangent vectors `ξ = [δx, δy, δvx, δvy]` (m, m/s)
    /// at phases `ph`, and the largest ball deformation in m (docs/model.md §7).
    ///
    /// The tangent obeys `ξ' = J ξ` with `J = [[0, I], [−K/m, −(c/m) I]]`, `K` the bearing
    /// stiffness at the state: `Σ Q'(δ_j) [cos², cos·sin; cos·sin, sin²]` over the balls in
    /// contact (`δ_j > 0`; `Q' = 0` out of contact). The force is formed exactly as with
    /// `K = 0`, so carrying tangents never changes the trajectory.
    #[inline(always)]
    pub fn derivative_tangent<const K: usize>(
        &self,
        state: &State<T>,
        tangents: &[State<T>; K],
        ph: &Phase<T>,
    ) -> (State<T>, [State<T>; K], T) {
        let [x, y, vx, vy] = *state;
        let (fx, fy, [kxx, kxy, kyy], max_d) = self.contact(x, y, ph.cage, K > 0);
        let ax = self.unbalance * ph.shaft.0 - (self.damping * vx + fx) * self.inv_mass;
        let ay = self.gravity + self.unbalance * ph.shaft.1 - (self.damping * vy + fy) * self.inv_mass;
        let dt = tangents.map(|[a, b, u, v]| {
            [
                u,
                v,
                -(self.damping * u + kxx * a + kxy * b) * self.inv_mass,
                -(self.damping * v + kxy * a + kyy * b) * self.inv_mass,
            ]
        });
        ([vx, vy, ax, ay], dt, max_d)
    }

    /// Bearing force `(Fx, Fy)` in N, stiffness `[Kxx, Kxy, Kyy]` in N/m and `max δ_j` in m at
    /// `(x, y)` m from the one ball loop: what the tangent equations and harmonic balance's
    /// Jacobian both use.
    #[inline(always)]
    pub fn force_and_stiffness(&self, x: T, y: T, cage: (T, T)) -> (T, T, [T; 3], T) {
        self.contact(x, y, cage, true)
    }

    /// Bearing stiffness matrix `∂F/∂(x, y)` in N/m at `(x, y)` m (balls in contact only).
    pub fn stiffness_matrix(&self, x: T, y: T, cage: (T, T)) -> [[T; 2]; 2] {
        let (_, _, [kxx, kxy, kyy], _) = self.contact(x, y, cage, true);
        [[kxx, kxy], [kxy, kyy]]
    }

    /// Contact potential energy of all balls in J at `(x, y)` m.
    pub fn contact_potential(&self, x: T, y: T, cage: (T, T)) -> T {
        let (cr, sr) = self.ball_step;
        let (mut c, mut s) = cage;
        let mut u = T::zero();
        for _ in 0..self.n_balls {
            let d = x * c + y * s - self.half_clearance;
            if d > T::zero() {
                u = u + self.law.potential(d);
            }
            (c, s) = next_ball((c, s), (cr, sr));
        }
        u
    }
}

/// The direction `(cos, sin)` of the next ball from ball `cs`, by the fixed rotation `step`
/// (`Coeffs::ball_step`).
#[inline(always)]
pub fn next_ball<T: Real>(cs: (T, T), step: (T, T)) -> (T, T) {
    let ((c, s), (cr, sr)) = (cs, step);
    (c * cr - s * sr, s * cr + c * sr)
}
