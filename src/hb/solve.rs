//! The harmonic-balance residual of one rotor on the torus, its Jacobian, and Newton's method
//! at a fixed speed (docs/model.md §10).
//!
//! Unknowns `u` are the coefficients of `x` then of `y` in m ([`Basis`] order). The residual is
//! in m/s²: per harmonic of frequency `Ω = ν ω`, `−Ω² X + (c/m) i Ω X + F(X)/m − f`, with the
//! bearing force `F` evaluated on the grid by the model's own ball loop (alternating
//! frequency–time) and its Jacobian assembled from the spectrum of the same stiffness the
//! tangent equations use.

use super::basis::{Basis, Harmonic};
use crate::model::{Coeffs, System};
use nalgebra::{DMatrix, DVector};
use rustfft::num_complex::Complex;

/// The covers of the torus: base angles `θ1 = ω t / q1`, `θ2 = ωvc t / q2`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Cover {
    pub shaft: u32,
    pub vc: u32,
}

impl Default for Cover {
    fn default() -> Self {
        Cover { shaft: 1, vc: 1 }
    }
}

/// One rotor–bearing system on one truncation: everything of the residual but the speed.
#[derive(Debug, Clone)]
pub struct Problem {
    pub system: System,
    pub basis: Basis,
    pub cover: Cover,
    /// `ωvc / ω = Nb κ`.
    pub vc_order: f64,
    /// Per harmonic of the half set, its frequency over the shaft speed `ν = k1/q1 + k2 Nbκ/q2`.
    pub nu: Vec<f64>,
    /// `cos, sin` of the cage angle `q2 θ2 / Nb` at each grid column.
    cage: Vec<(f64, f64)>,
    /// Where the unbalance enters: the slot of harmonic `(q1, 0)` in the half set.
    unbalance_at: usize,
    /// For each pair of half-set harmonics `(k, j)` (row-major), the grid-spectrum slots of
    /// `k − j` and `k + j`: the Jacobian's convolution indices.
    pair_slots: Vec<(usize, usize)>,
}

/// Samples of one solution on the grid: displacements in m, force in N, stiffness in N/m.
pub struct Samples {
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub force: [Vec<f64>; 2],
    pub stiffness: [Vec<f64>; 3],
    /// Largest ball deformation anywhere on the grid, m.
    pub max_deformation_m: f64,
}

/// Why Newton's method stopped without a solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoConvergence {
    pub iterations: u32,
    pub rel_residual: f64,
}

/// A converged solution at one speed.
#[derive(Debug, Clone)]
pub struct Solution {
    /// Coefficients of `x` then `y`, m.
    pub u: Vec<f64>,
    pub speed_rad_s: f64,
    /// `‖R‖ / ‖f‖`: residual over the forcing, both in m/s².
    pub rel_residual: f64,
    pub iterations: u32,
}

impl Problem {
    /// The residual of `system` on `basis` with covers `cover` (the shaft cover must be at most
    /// `basis.h1`, or the unbalance has no harmonic).
    pub fn new(system: System, basis: Basis, cover: Cover) -> Self {
        let vc_order = system.bearing.vc_order();
        let nb = system.bearing.n_balls as f64;
        let nu = basis
            .harmonics
            .iter()
            .map(|&(k1, k2)| k1 as f64 / cover.shaft as f64 + k2 as f64 * vc_order / cover.vc as f64)
            .collect();
        let cage = (0..basis.n2)
            .map(|j| {
                let a = basis.angles(0, j).1 * cover.vc as f64 / nb;
                (a.cos(), a.sin())
            })
            .collect();
        let unbalance_at = basis
            .harmonics
            .iter()
            .position(|&k| k == (cover.shaft as i32, 0))
            .expect("the shaft cover is within the truncation");
        let h = &basis.harmonics;
        let pair_slots = h
            .iter()
            .flat_map(|k| h.iter().map(move |j| (*k, *j)))
            .map(|(k, j)| (basis.slot((k.0 - j.0, k.1 - j.1)), basis.slot((k.0 + j.0, k.1 + j.1))))
            .collect();
        Problem { system, basis, cover, vc_order, nu, cage, unbalance_at, pair_slots }
    }

    /// Unknowns: coefficients of `x` and `y`.
    pub fn len(&self) -> usize {
        2 * self.basis.per_dof()
    }

    /// The harmonic of the half set each unknown of one degree of freedom belongs to.
    pub fn harmonic_of(&self, index: usize) -> Harmonic {
        self.basis.harmonics[index.div_ceil(2)]
    }

    fn coeffs(&self, speed_rad_s: f64) -> Coeffs<f64> {
        Coeffs::new(&self.system, speed_rad_s)
    }

    /// The initial guess at `speed_rad_s`: the static equilibrium, no motion.
    pub fn at_rest(&self, x_m: f64, y_m: f64) -> Vec<f64> {
        let mut u = vec![0.0; self.len()];
        u[0] = x_m;
        u[self.basis.per_dof()] = y_m;
        u
    }

    /// The initial guess at `speed_rad_s` off resonance: the static equilibrium `eq` with the
    /// linear response of its stiffness to the unbalance in the shaft harmonic.
    pub fn linear_response(&self, eq: &crate::statics::Equilibrium, speed_rad_s: f64) -> Vec<f64> {
        let r = &self.system.rotor;
        let w = speed_rad_s;
        let k = eq.stiffness_n_per_m;
        let m = r.mass_kg;
        let c = |re: f64, im: f64| Complex::new(re, im);
        // (K/m − ω² + i γ ω) X = e ω² (1, −i): x = Re(X e^{iωt}).
        let d = c(-w * w, r.damping_n_s_per_m / m * w);
        let a = [[d + k[0][0] / m, c(k[0][1] / m, 0.0)], [c(k[1][0] / m, 0.0), d + k[1][1] / m]];
        let f = [c(r.eccentricity_m * w * w, 0.0), c(0.0, -r.eccentricity_m * w * w)];
        let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
        let x = [(a[1][1] * f[0] - a[0][1] * f[1]) / det, (a[0][0] * f[1] - a[1][0] * f[0]) / det];
        let mut u = self.at_rest(eq.x_m, eq.y_m);
        let per = self.basis.per_dof();
        if det.norm() > 0.0 {
            for (dof, xd) in x.iter().enumerate() {
                u[dof * per + 2 * self.unbalance_at - 1] = xd.re;
                u[dof * per + 2 * self.unbalance_at] = -xd.im;
            }
        }
        u
    }

    /// Newton at `speed_rad_s` from `guess` with the unbalance ramped up from zero in `steps`
    /// equal steps, each solved from the last: a start for speeds where Newton from rest
    /// does not converge at once (a large response; without unbalance only the ball pass
    /// excites the rotor).
    pub fn solve_ramped(
        &self,
        guess: &[f64],
        speed_rad_s: f64,
        tol: f64,
        max_iter: u32,
        steps: u32,
    ) -> Result<Solution, NoConvergence> {
        let e = self.system.rotor.eccentricity_m;
        let mut u = guess.to_vec();
        let mut ramp = self.clone();
        for k in 0..=steps {
            ramp.system.rotor.eccentricity_m = e * k as f64 / steps as f64;
            u = ramp.solve(&u, speed_rad_s, tol, max_iter)?.u;
        }
        self.solve(&u, speed_rad_s, tol, max_iter)
    }

    /// Whether two solutions at one speed are the same to 1e-6 of their size.
    pub fn same(&self, a: &[f64], b: &[f64]) -> bool {
        let d = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt();
        let n = a.iter().map(|x| x * x).sum::<f64>().sqrt();
        d <= 1e-6 * n
    }

    /// Displacements, bearing force and stiffness of `u` on the grid.
    pub fn samples(&self, u: &[f64], speed_rad_s: f64) -> Samples {
        self.samples_with(u, speed_rad_s, true)
    }

    /// [`Problem::samples`], the stiffness left zero unless `stiffness`.
    fn samples_with(&self, u: &[f64], speed_rad_s: f64, stiffness: bool) -> Samples {
        let b = &self.basis;
        let m = b.per_dof();
        let n = b.grid_len();
        let (mut x, mut y) = (vec![0.0; n], vec![0.0; n]);
        b.synthesize_pair(&u[..m], &u[m..], &mut x, &mut y);
        let co = self.coeffs(speed_rad_s);
        let mut force = [vec![0.0; n], vec![0.0; n]];
        let mut k_grid = [vec![0.0; n], vec![0.0; n], vec![0.0; n]];
        let mut max_d = f64::NEG_INFINITY;
        for i in 0..b.n1 {
            for j in 0..b.n2 {
                let p = i * b.n2 + j;
                let (fx, fy, d) = if stiffness {
                    let (fx, fy, k, d) = co.force_and_stiffness(x[p], y[p], self.cage[j]);
                    for c in 0..3 {
                        k_grid[c][p] = k[c];
                    }
                    (fx, fy, d)
                } else {
                    co.bearing_force(x[p], y[p], self.cage[j])
                };
                force[0][p] = fx;
                force[1][p] = fy;
                max_d = max_d.max(d);
            }
        }
        Samples { x, y, force, stiffness: k_grid, max_deformation_m: max_d }
    }

    /// The forcing's norm in m/s² at `speed_rad_s` (gravity and unbalance), the scale of
    /// [`Solution::rel_residual`].
    pub fn forcing_norm(&self, speed_rad_s: f64) -> f64 {
        let r = &self.system.rotor;
        (r.gravity_m_s2.powi(2) + 2.0 * (r.eccentricity_m * speed_rad_s * speed_rad_s).powi(2)).sqrt()
    }

    /// `‖r‖ / ‖f‖` of a residual `r` at `speed_rad_s` ([`Solution::rel_residual`]).
    pub fn rel_residual(&self, r: &[f64], speed_rad_s: f64) -> f64 {
        r.iter().map(|v| v * v).sum::<f64>().sqrt() / self.forcing_norm(speed_rad_s)
    }

    /// The residual in m/s² of `u` at `speed_rad_s`.
    pub fn residual(&self, u: &[f64], speed_rad_s: f64) -> Vec<f64> {
        self.residual_with(u, speed_rad_s, &self.samples_with(u, speed_rad_s, false))
    }

    fn residual_with(&self, u: &[f64], w: f64, s: &Samples) -> Vec<f64> {
        let b = &self.basis;
        let m = b.per_dof();
        let r = &self.system.rotor;
        let (inv_m, gamma) = (1.0 / r.mass_kg, r.damping_n_s_per_m / r.mass_kg);
        let mut out = vec![0.0; 2 * m];
        let (mut fx, mut fy) = (vec![0.0; m], vec![0.0; m]);
        b.analyze_pair(&s.force[0], &s.force[1], &mut fx, &mut fy);
        for (d, f) in [(0, &fx), (1, &fy)] {
            let (ud, rd) = (&u[d * m..(d + 1) * m], &mut out[d * m..(d + 1) * m]);
            rd[0] = f[0] * inv_m;
            for i in 1..b.harmonics.len() {
                let om = self.nu[i] * w;
                let (a, bb) = (ud[2 * i - 1], ud[2 * i]);
                rd[2 * i - 1] = -om * om * a + gamma * om * bb + f[2 * i - 1] * inv_m;
                rd[2 * i] = -om * om * bb - gamma * om * a + f[2 * i] * inv_m;
            }
        }
        // Forcing: gravity into y's mean, the unbalance e ω² cos ωt into x, sin ωt into y.
        let e = r.eccentricity_m * w * w;
        out[m] -= r.gravity_m_s2;
        out[2 * self.unbalance_at - 1] -= e;
        out[m + 2 * self.unbalance_at] -= e;
        out
    }

    /// The Jacobian `∂R/∂u` (1/s²) from the stiffness samples, and `∂R/∂ω` (m/s).
    pub fn jacobian(&self, u: &[f64], w: f64, s: &Samples) -> (DMatrix<f64>, DVector<f64>) {
        let b = &self.basis;
        let m = b.per_dof();
        let r = &self.system.rotor;
        let (inv_m, gamma) = (1.0 / r.mass_kg, r.damping_n_s_per_m / r.mass_kg);
        let (kxx, kyy) = b.spectrum_pair(&s.stiffness[0], &s.stiffness[2]);
        let spectra = [kxx, b.spectrum(&s.stiffness[1]), kyy];
        let mut jac = DMatrix::zeros(2 * m, 2 * m);
        let h = &b.harmonics;
        for (d, e, which) in [(0, 0, 0), (0, 1, 1), (1, 0, 1), (1, 1, 2)] {
            let kh = &spectra[which];
            for row_h in 0..h.len() {
                for col_h in 0..h.len() {
                    // ∂F̂_k/∂a_j and ∂F̂_k/∂b_j, from K̂ at k − j and k + j.
                    let (minus, plus) = self.pair_slots[row_h * h.len() + col_h];
                    let (da, db) = if col_h == 0 {
                        (kh[minus], Complex::new(0.0, 0.0))
                    } else {
                        let (minus, plus) = (kh[minus], kh[plus]);
                        (0.5 * (minus + plus), Complex::new(0.0, 0.5) * (plus - minus))
                    };
                    let col_a = e * m + if col_h == 0 { 0 } else { 2 * col_h - 1 };
                    let put = |jac: &mut DMatrix<f64>, row: usize, v: f64, col: usize| jac[(row, col)] += v * inv_m;
                    if row_h == 0 {
                        put(&mut jac, d * m, da.re, col_a);
                        if col_h > 0 {
                            put(&mut jac, d * m, db.re, col_a + 1);
                        }
                    } else {
                        let (ra, rb) = (d * m + 2 * row_h - 1, d * m + 2 * row_h);
                        put(&mut jac, ra, 2.0 * da.re, col_a);
                        put(&mut jac, rb, -2.0 * da.im, col_a);
                        if col_h > 0 {
                            put(&mut jac, ra, 2.0 * db.re, col_a + 1);
                            put(&mut jac, rb, -2.0 * db.im, col_a + 1);
                        }
                    }
                }
            }
        }
        let mut dw = DVector::zeros(2 * m);
        for d in 0..2 {
            for i in 1..h.len() {
                let (nu, om) = (self.nu[i], self.nu[i] * w);
                let (ra, rb) = (d * m + 2 * i - 1, d * m + 2 * i);
                jac[(ra, ra)] += -om * om;
                jac[(ra, rb)] += gamma * om;
                jac[(rb, rb)] += -om * om;
                jac[(rb, ra)] += -gamma * om;
                let (a, bb) = (u[ra], u[rb]);
                dw[ra] = -2.0 * om * nu * a + gamma * nu * bb;
                dw[rb] = -2.0 * om * nu * bb - gamma * nu * a;
            }
        }
        let de = 2.0 * r.eccentricity_m * w;
        dw[2 * self.unbalance_at - 1] -= de;
        dw[m + 2 * self.unbalance_at] -= de;
        (jac, dw)
    }

    /// The residual with its Jacobians.
    pub fn linearize(&self, u: &[f64], w: f64) -> (Vec<f64>, DMatrix<f64>, DVector<f64>, Samples) {
        let s = self.samples(u, w);
        let r = self.residual_with(u, w, &s);
        let (j, dw) = self.jacobian(u, w, &s);
        (r, j, dw, s)
    }

    /// Newton's method at fixed `speed_rad_s` from `start`, each step halved (up to 8 times)
    /// until the residual falls, to `tol` relative residual within `max_iter` iterations.
    pub fn solve(&self, start: &[f64], speed_rad_s: f64, tol: f64, max_iter: u32) -> Result<Solution, NoConvergence> {
        let norm = |r: &[f64]| self.rel_residual(r, speed_rad_s);
        let mut u = start.to_vec();
        let mut r = self.residual(&u, speed_rad_s);
        let mut rel = norm(&r);
        for it in 0..=max_iter {
            if rel <= tol {
                return Ok(Solution { u, speed_rad_s, rel_residual: rel, iterations: it });
            }
            if it == max_iter || !rel.is_finite() {
                break;
            }
            let s = self.samples(&u, speed_rad_s);
            let (j, _) = self.jacobian(&u, speed_rad_s, &s);
            let Some(step) = j.lu().solve(&DVector::from_vec(r.clone())) else { break };
            let mut t = 1.0;
            loop {
                let trial: Vec<f64> = u.iter().zip(step.iter()).map(|(a, d)| a - t * d).collect();
                let rt = self.residual(&trial, speed_rad_s);
                let rel_t = norm(&rt);
                if rel_t < rel || t < 1.0 / 256.0 {
                    (u, r, rel) = (trial, rt, rel_t);
                    break;
                }
                t *= 0.5;
            }
        }
        Err(NoConvergence { iterations: max_iter, rel_residual: rel })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::ContactLaw;

    fn problem(law: ContactLaw) -> Problem {
        Problem::new(System::paper_default(law), Basis::new(3, 2, 4), Cover::default())
    }

    #[test]
    fn the_jacobian_is_the_derivative_of_the_residual() {
        for law in [ContactLaw::PAPER_HERTZ, ContactLaw::PAPER_CUBIC] {
            let p = problem(law);
            let w = 400.0;
            let mut u = p.at_rest(2e-6, 14e-6);
            for (i, v) in u.iter_mut().enumerate().skip(1) {
                *v += 1e-6 * (((i * 37) % 13) as f64 - 6.0) / 6.0;
            }
            let (r0, j, dw, _) = p.linearize(&u, w);
            for col in [0, 1, 4, p.basis.per_dof() + 2, p.len() - 1] {
                let h = 1e-11;
                let (mut up, mut dn) = (u.clone(), u.clone());
                up[col] += h;
                dn[col] -= h;
                let (rp, rm) = (p.residual(&up, w), p.residual(&dn, w));
                for row in 0..p.len() {
                    let fd = (rp[row] - rm[row]) / (2.0 * h);
                    let scale = j.column(col).amax().max(1.0);
                    assert!(
                        (fd - j[(row, col)]).abs() < 1e-4 * scale,
                        "{law:?} ({row},{col}): {fd} vs {}",
                        j[(row, col)]
                    );
                }
            }
            let hw = 1e-3;
            let (rp, rm) = (p.residual(&u, w + hw), p.residual(&u, w - hw));
            for row in 0..p.len() {
                let fd = (rp[row] - rm[row]) / (2.0 * hw);
                assert!((fd - dw[row]).abs() < 1e-6 * dw.amax().max(1.0), "∂R/∂ω row {row}: {fd} vs {}", dw[row]);
            }
            assert!(r0.iter().all(|v| v.is_finite()));
        }
    }
}
