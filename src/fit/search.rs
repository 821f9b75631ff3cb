//! Batched minimisation over the unit box `[0, 1]^d`: a space-filling global stage
//! (Owen-scrambled Sobol points, `sobol_burley`), then a local stage by CMA-ES (Hansen's
//! (μ/μ_w, λ) rule with rank-one and rank-μ updates and cumulative step-size adaptation), each
//! generation one batch. The objective sees whole batches, so a caller can integrate a batch
//! as one sweep; it knows nothing about rotors.
//!
//! Bounds: a CMA-ES candidate outside the box is evaluated at its projection onto the box and
//! ranked by that value plus the squared distance to it, so the mean is pulled back inside.
//! A non-finite objective (an infeasible point) ranks last.

use nalgebra::{DMatrix, DVector, SymmetricEigen};
use rand::RngExt;
use rand::SeedableRng;
use rand_xorshift::XorShiftRng;

/// Which stage produced an evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    Global,
    Local,
}

impl Stage {
    pub fn name(&self) -> &'static str {
        match self {
            Stage::Global => "global",
            Stage::Local => "local",
        }
    }
}

/// Settings of the search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SearchSettings {
    /// Sobol points of the global stage (one batch).
    pub global_points: u32,
    /// CMA-ES population λ per generation (one batch each).
    pub population: u32,
    /// Most CMA-ES generations.
    pub generations: u32,
    /// Initial CMA-ES step size σ0, in unit-box coordinates.
    pub initial_step: f64,
    /// CMA-ES stops once σ·√(largest eigenvalue of C) falls below this (unit-box coordinates).
    pub x_tol: f64,
    /// Seed of the Sobol scrambling and of the CMA-ES samples.
    pub seed: u32,
}

/// One evaluated point: unit-box coordinates, objective, stage and batch number (0-based).
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluated {
    pub u: Vec<f64>,
    pub value: f64,
    pub stage: Stage,
    pub batch: usize,
}

/// An objective over batches: unit-box points (and the stage asking) → one value each.
pub type BatchObjective<'a, E> = dyn FnMut(&[Vec<f64>], Stage) -> Result<Vec<f64>, E> + 'a;

/// Runs the global and the local stage on `objective` (a batch of unit-box points → one value
/// each, in order); returns every evaluation in order. `objective` is also told the stage.
pub fn minimize<E>(dim: usize, s: &SearchSettings, objective: &mut BatchObjective<'_, E>) -> Result<Vec<Evaluated>, E> {
    let mut all = Vec::new();
    let mut batch = 0;
    let push = |us: Vec<Vec<f64>>, vals: Vec<f64>, stage: Stage, batch: usize, all: &mut Vec<Evaluated>| {
        for (u, value) in us.into_iter().zip(vals) {
            all.push(Evaluated { u, value, stage, batch });
        }
    };
    // Global: Sobol points in the box, one batch.
    let global: Vec<Vec<f64>> = (0..s.global_points)
        .map(|i| (0..dim as u32).map(|d| sobol_burley::sample(i, d, s.seed) as f64).collect())
        .collect();
    if !global.is_empty() {
        let vals = objective(&global, Stage::Global)?;
        push(global, vals, Stage::Global, batch, &mut all);
        batch += 1;
    }
    let start = best(&all).map_or(vec![0.5; dim], |e| e.u.clone());
    let mut cma = Cmaes::new(DVector::from_vec(start), s.initial_step, s.population.max(2) as usize, s.seed);
    for _ in 0..s.generations {
        if cma.spread() < s.x_tol {
            break;
        }
        let xs = cma.ask();
        let inside: Vec<Vec<f64>> = xs.iter().map(|x| x.iter().map(|v| v.clamp(0.0, 1.0)).collect()).collect();
        let vals = objective(&inside, Stage::Local)?;
        let ranked: Vec<f64> = xs
            .iter()
            .zip(&inside)
            .zip(&vals)
            .map(|((x, u), &v)| {
                let d2: f64 = x.iter().zip(u).map(|(a, b)| (a - b) * (a - b)).sum();
                if v.is_finite() {
                    v + d2
                } else {
                    f64::INFINITY
                }
            })
            .collect();
        cma.tell(&xs, &ranked);
        push(inside, vals, Stage::Local, batch, &mut all);
        batch += 1;
    }
    Ok(all)
}

/// The evaluation with the smallest finite value (the first of equals).
pub fn best(all: &[Evaluated]) -> Option<&Evaluated> {
    all.iter().filter(|e| e.value.is_finite()).min_by(|a, b| a.value.total_cmp(&b.value))
}

/// CMA-ES state (Hansen, "The CMA Evolution Strategy: A Tutorial", 2016, default parameters).
struct Cmaes {
    n: usize,
    lambda: usize,
    weights: Vec<f64>,
    mu_eff: f64,
    c_sigma: f64,
    d_sigma: f64,
    c_c: f64,
    c_1: f64,
    c_mu: f64,
    chi_n: f64,
    mean: DVector<f64>,
    sigma: f64,
    c: DMatrix<f64>,
    /// Eigenvectors and square roots of the eigenvalues of `c`.
    b: DMatrix<f64>,
    d: DVector<f64>,
    p_sigma: DVector<f64>,
    p_c: DVector<f64>,
    generation: u32,
    rng: XorShiftRng,
}

impl Cmaes {
    fn new(mean: DVector<f64>, sigma: f64, lambda: usize, seed: u32) -> Self {
        let n = mean.len();
        let mu = lambda / 2;
        let raw: Vec<f64> = (1..=mu).map(|i| ((mu as f64 + 0.5).ln() - (i as f64).ln()).max(0.0)).collect();
        let sum: f64 = raw.iter().sum();
        let weights: Vec<f64> = raw.iter().map(|w| w / sum).collect();
        let mu_eff = 1.0 / weights.iter().map(|w| w * w).sum::<f64>();
        let nf = n as f64;
        let c_sigma = (mu_eff + 2.0) / (nf + mu_eff + 5.0);
        let d_sigma = 1.0 + 2.0 * (((mu_eff - 1.0) / (nf + 1.0)).sqrt() - 1.0).max(0.0) + c_sigma;
        let c_c = (4.0 + mu_eff / nf) / (nf + 4.0 + 2.0 * mu_eff / nf);
        let c_1 = 2.0 / ((nf + 1.3).powi(2) + mu_eff);
        let c_mu = (1.0 - c_1).min(2.0 * (mu_eff - 2.0 + 1.0 / mu_eff) / ((nf + 2.0).powi(2) + mu_eff));
        let chi_n = nf.sqrt() * (1.0 - 1.0 / (4.0 * nf) + 1.0 / (21.0 * nf * nf));
        Cmaes {
            n,
            lambda,
            weights,
            mu_eff,
            c_sigma,
            d_sigma,
            c_c,
            c_1,
            c_mu,
            chi_n,
            mean,
            sigma,
            c: DMatrix::identity(n, n),
            b: DMatrix::identity(n, n),
            d: DVector::from_element(n, 1.0),
            p_sigma: DVector::zeros(n),
            p_c: DVector::zeros(n),
            generation: 0,
            rng: XorShiftRng::seed_from_u64(seed as u64 ^ 0x9e37_79b9_7f4a_7c15),
        }
    }

    /// σ times the largest standard deviation of the search distribution.
    fn spread(&self) -> f64 {
        self.sigma * self.d.max()
    }

    /// A standard normal sample (Box–Muller).
    fn normal(&mut self) -> f64 {
        let u1: f64 = 1.0 - self.rng.random::<f64>(); // in (0, 1]
        let u2: f64 = self.rng.random::<f64>();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// λ candidates `m + σ B D z`.
    fn ask(&mut self) -> Vec<Vec<f64>> {
        (0..self.lambda)
            .map(|_| {
                let z = DVector::from_iterator(self.n, (0..self.n).map(|_| self.normal()));
                let y = &self.b * z.component_mul(&self.d);
                (&self.mean + y * self.sigma).iter().copied().collect()
            })
            .collect()
    }

    /// Updates mean, paths, covariance and step size from the candidates and their values.
    fn tell(&mut self, xs: &[Vec<f64>], values: &[f64]) {
        let mut order: Vec<usize> = (0..xs.len()).collect();
        order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
        let n = self.n;
        let old = self.mean.clone();
        let ys: Vec<DVector<f64>> = order
            .iter()
            .take(self.weights.len())
            .map(|&i| (DVector::from_column_slice(&xs[i]) - &old) / self.sigma)
            .collect();
        let y_w = ys.iter().zip(&self.weights).fold(DVector::zeros(n), |acc, (y, w)| acc + y * *w);
        self.mean = &old + &y_w * self.sigma;
        // C^{-1/2} y_w = B D^{-1} Bᵀ y_w.
        let inv_sqrt = &self.b * (self.b.transpose() * &y_w).component_div(&self.d);
        let cs = self.c_sigma;
        self.p_sigma = &self.p_sigma * (1.0 - cs) + inv_sqrt * (cs * (2.0 - cs) * self.mu_eff).sqrt();
        self.generation += 1;
        let norm_ps = self.p_sigma.norm();
        let h_sigma = norm_ps / (1.0 - (1.0 - cs).powi(2 * self.generation as i32)).sqrt()
            < (1.4 + 2.0 / (n as f64 + 1.0)) * self.chi_n;
        let h = if h_sigma { 1.0 } else { 0.0 };
        let cc = self.c_c;
        self.p_c = &self.p_c * (1.0 - cc) + &y_w * (h * (cc * (2.0 - cc) * self.mu_eff).sqrt());
        let rank_one = &self.p_c * self.p_c.transpose();
        let rank_mu =
            ys.iter().zip(&self.weights).fold(DMatrix::zeros(n, n), |acc, (y, w)| acc + y * y.transpose() * *w);
        let keep = 1.0 - self.c_1 - self.c_mu;
        self.c = &self.c * keep + (rank_one + &self.c * ((1.0 - h) * cc * (2.0 - cc))) * self.c_1 + rank_mu * self.c_mu;
        self.sigma *= ((cs / self.d_sigma) * (norm_ps / self.chi_n - 1.0)).exp();
        // Symmetrise and decompose; eigenvalues floored to keep D invertible.
        let sym = (&self.c + self.c.transpose()) * 0.5;
        let eig = SymmetricEigen::new(sym.clone());
        self.c = sym;
        self.b = eig.eigenvectors;
        self.d = eig.eigenvalues.map(|l| l.max(1e-300).sqrt());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings() -> SearchSettings {
        SearchSettings { global_points: 16, population: 8, generations: 80, initial_step: 0.2, x_tol: 1e-9, seed: 3 }
    }

    /// A rotated, badly scaled quadratic with its minimum inside the box: CMA-ES finds it to
    /// 1e-5 in every coordinate, starting from the best Sobol point.
    #[test]
    fn finds_the_minimum_of_an_ill_conditioned_quadratic() {
        let target = [0.31, 0.72, 0.55];
        let mut f = |batch: &[Vec<f64>], _: Stage| -> Result<Vec<f64>, ()> {
            Ok(batch
                .iter()
                .map(|u| {
                    let (a, b, c) = (u[0] - target[0], u[1] - target[1], u[2] - target[2]);
                    (a + b).powi(2) * 100.0 + (a - b).powi(2) + c * c * 10.0
                })
                .collect())
        };
        let all = minimize(3, &settings(), &mut f).unwrap();
        assert_eq!(all.iter().filter(|e| e.stage == Stage::Global).count(), 16);
        let b = best(&all).unwrap();
        for (u, t) in b.u.iter().zip(target) {
            assert!((u - t).abs() < 1e-5, "{:?} vs {target:?}", b.u);
        }
    }

    /// A minimum on the boundary (u0 = 0) is reached from inside; every evaluated point is in
    /// the box; infeasible (NaN) points do not stop the search.
    #[test]
    fn respects_the_box_and_survives_infeasible_points() {
        let mut f = |batch: &[Vec<f64>], _: Stage| -> Result<Vec<f64>, ()> {
            Ok(batch
                .iter()
                .map(|u| if u[1] > 0.9 { f64::NAN } else { (u[0] + 0.3).powi(2) + (u[1] - 0.5).powi(2) })
                .collect())
        };
        let all = minimize(2, &settings(), &mut f).unwrap();
        assert!(all.iter().all(|e| e.u.iter().all(|v| (0.0..=1.0).contains(v))));
        let b = best(&all).unwrap();
        assert!(b.u[0] < 1e-6 && (b.u[1] - 0.5).abs() < 1e-4, "{:?}", b.u);
    }
}
