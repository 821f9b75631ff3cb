//! The truncated Fourier basis of harmonic balance on the 2-torus and its transforms between
//! coefficients and samples on an `N1 × N2` grid of the torus angles, by `rustfft`
//! (docs/model.md §10).
//!
//! A real function on the torus is `f(θ1, θ2) = a₀ + Σ_k (a_k cos(k·θ) + b_k sin(k·θ))` over
//! the half set of harmonics `k = (k1, k2)` with `|k1| ≤ H1`, `|k2| ≤ H2` and `k1 > 0`, or
//! `k1 = 0` and `k2 > 0`. Its coefficient vector is `[a₀, a_1, b_1, a_2, b_2, …]` in the order
//! of [`Basis::harmonics`].

use rustfft::{num_complex::Complex, Fft, FftPlanner};
use std::f64::consts::TAU;
use std::sync::Arc;

/// A harmonic `(k1, k2)` of the torus angles `(θ1, θ2)`.
pub type Harmonic = (i32, i32);

/// A rectangular truncation and the grid its nonlinear terms are evaluated on.
#[derive(Clone)]
pub struct Basis {
    /// Highest harmonic of `θ1` (the shaft's base angle).
    pub h1: u32,
    /// Highest harmonic of `θ2` (the ball pass's base angle).
    pub h2: u32,
    /// Grid points along `θ1` and along `θ2`.
    pub n1: usize,
    pub n2: usize,
    /// The half set, `(0, 0)` first.
    pub harmonics: Vec<Harmonic>,
    fft1: [Arc<dyn Fft<f64>>; 2],
    fft2: [Arc<dyn Fft<f64>>; 2],
}

impl std::fmt::Debug for Basis {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Basis {{ h1: {}, h2: {}, grid: {}×{} }}", self.h1, self.h2, self.n1, self.n2)
    }
}

/// The smallest power of two with at least `oversampling · (2h + 1)` points, and at least 8.
pub fn grid_points(h: u32, oversampling: u32) -> usize {
    ((oversampling as usize) * (2 * h as usize + 1)).next_power_of_two().max(8)
}

impl Basis {
    /// Harmonics up to `h1`, `h2` on a grid `oversampling` times the Nyquist count per angle.
    pub fn new(h1: u32, h2: u32, oversampling: u32) -> Self {
        Self::on_grid(h1, h2, grid_points(h1, oversampling), grid_points(h2, oversampling))
    }

    /// Harmonics up to `h1`, `h2` on an `n1 × n2` grid (each more than `2h`).
    pub fn on_grid(h1: u32, h2: u32, n1: usize, n2: usize) -> Self {
        assert!(n1 > 2 * h1 as usize && n2 > 2 * h2 as usize, "grid {n1}×{n2} aliases harmonics {h1}, {h2}");
        let mut harmonics = vec![(0, 0)];
        for k2 in 1..=h2 as i32 {
            harmonics.push((0, k2));
        }
        for k1 in 1..=h1 as i32 {
            for k2 in -(h2 as i32)..=h2 as i32 {
                harmonics.push((k1, k2));
            }
        }
        let mut planner = FftPlanner::new();
        let fft1 = [planner.plan_fft_forward(n1), planner.plan_fft_inverse(n1)];
        let fft2 = [planner.plan_fft_forward(n2), planner.plan_fft_inverse(n2)];
        Basis { h1, h2, n1, n2, harmonics, fft1, fft2 }
    }

    /// Coefficients of one real function: `1 + 2 (harmonics − 1)`.
    pub fn per_dof(&self) -> usize {
        2 * self.harmonics.len() - 1
    }

    /// Grid points, `n1 · n2`; sample `(i, j)` is at index `i · n2 + j`.
    pub fn grid_len(&self) -> usize {
        self.n1 * self.n2
    }

    /// `θ1` of grid row `i` and `θ2` of grid column `j`, rad.
    pub fn angles(&self, i: usize, j: usize) -> (f64, f64) {
        (TAU * i as f64 / self.n1 as f64, TAU * j as f64 / self.n2 as f64)
    }

    /// Index of harmonic `k` in a grid spectrum (negative indices wrap).
    pub fn slot(&self, k: Harmonic) -> usize {
        let w = |k: i32, n: usize| k.rem_euclid(n as i32) as usize;
        w(k.0, self.n1) * self.n2 + w(k.1, self.n2)
    }

    /// The samples on the grid of the function with coefficients `c` (`per_dof` long).
    pub fn synthesize(&self, c: &[f64], out: &mut [f64]) {
        let mut s = vec![Complex::new(0.0, 0.0); self.grid_len()];
        self.scatter(c, Complex::new(1.0, 0.0), &mut s);
        self.transform(&mut s, 1, self.h2);
        for (o, v) in out.iter_mut().zip(&s) {
            *o = v.re;
        }
    }

    /// Two functions at once, `a` into `out_a` and `b` into `out_b`: one complex transform of
    /// `a + i b`.
    pub fn synthesize_pair(&self, a: &[f64], b: &[f64], out_a: &mut [f64], out_b: &mut [f64]) {
        let mut s = vec![Complex::new(0.0, 0.0); self.grid_len()];
        self.scatter(a, Complex::new(1.0, 0.0), &mut s);
        self.scatter(b, Complex::new(0.0, 1.0), &mut s);
        self.transform(&mut s, 1, self.h2);
        for ((oa, ob), v) in out_a.iter_mut().zip(out_b.iter_mut()).zip(&s) {
            *oa = v.re;
            *ob = v.im;
        }
    }

    /// Adds `f` times the (Hermitian) grid spectrum of coefficients `c` to `s`.
    fn scatter(&self, c: &[f64], f: Complex<f64>, s: &mut [Complex<f64>]) {
        s[0] += f * c[0];
        for (i, &k) in self.harmonics.iter().enumerate().skip(1) {
            let (a, b) = (c[2 * i - 1], c[2 * i]);
            s[self.slot(k)] += f * Complex::new(0.5 * a, -0.5 * b);
            s[self.slot((-k.0, -k.1))] += f * Complex::new(0.5 * a, 0.5 * b);
        }
    }

    /// The spectrum `f̂_k = (1/N) Σ f e^{−i k·θ}` of grid samples, indexed by [`Basis::slot`],
    /// at `|k2| ≤ 2 H2` (the range of the Jacobian's `k ± j`; other columns are not computed).
    pub fn spectrum(&self, samples: &[f64]) -> Vec<Complex<f64>> {
        self.spectra_of(samples, None, 2 * self.h2).0
    }

    /// The spectra of two real sample sets from one complex transform of `a + i b`, at
    /// `|k2| ≤ cols`.
    fn spectra_of(&self, a: &[f64], b: Option<&[f64]>, cols: u32) -> (Vec<Complex<f64>>, Vec<Complex<f64>>) {
        let inv_n = 1.0 / self.grid_len() as f64;
        let mut z: Vec<Complex<f64>> = match b {
            Some(b) => a.iter().zip(b).map(|(&x, &y)| Complex::new(x * inv_n, y * inv_n)).collect(),
            None => a.iter().map(|&x| Complex::new(x * inv_n, 0.0)).collect(),
        };
        self.transform(&mut z, 0, cols);
        if b.is_none() {
            return (z, Vec::new());
        }
        // Z = A + i B with A, B Hermitian: A_k = (Z_k + conj Z_−k)/2, B_k = (Z_k − conj Z_−k)/(2i).
        let (n1, n2) = (self.n1, self.n2);
        let mut sa = vec![Complex::new(0.0, 0.0); z.len()];
        let mut sb = vec![Complex::new(0.0, 0.0); z.len()];
        for j in self.columns(cols) {
            let jm = (n2 - j) % n2;
            for i in 0..n1 {
                let im = (n1 - i) % n1;
                let (zk, zm) = (z[i * n2 + j], z[im * n2 + jm].conj());
                sa[i * n2 + j] = 0.5 * (zk + zm);
                sb[i * n2 + j] = Complex::new(0.0, -0.5) * (zk - zm);
            }
        }
        (sa, sb)
    }

    /// The spectra of `a` and `b` at `|k2| ≤ 2 H2` (see [`Basis::spectrum`]), by one transform.
    pub fn spectrum_pair(&self, a: &[f64], b: &[f64]) -> (Vec<Complex<f64>>, Vec<Complex<f64>>) {
        self.spectra_of(a, Some(b), 2 * self.h2)
    }

    /// The coefficients (`per_dof` long, into `out`) of the truncation of grid samples.
    pub fn analyze(&self, samples: &[f64], out: &mut [f64]) {
        let s = self.spectra_of(samples, None, self.h2).0;
        self.gather(&s, out);
    }

    /// [`Basis::analyze`] of two sample sets by one transform.
    pub fn analyze_pair(&self, a: &[f64], b: &[f64], out_a: &mut [f64], out_b: &mut [f64]) {
        let (sa, sb) = self.spectra_of(a, Some(b), self.h2);
        self.gather(&sa, out_a);
        self.gather(&sb, out_b);
    }

    /// The half set's coefficients of spectrum `s`.
    fn gather(&self, s: &[Complex<f64>], out: &mut [f64]) {
        out[0] = s[0].re;
        for (i, &k) in self.harmonics.iter().enumerate().skip(1) {
            let v = s[self.slot(k)];
            out[2 * i - 1] = 2.0 * v.re;
            out[2 * i] = -2.0 * v.im;
        }
    }

    /// The grid columns of `|k2| ≤ h` (all of them when that covers the grid).
    fn columns(&self, h: u32) -> Vec<usize> {
        let n2 = self.n2 as i32;
        if 2 * h as i32 + 1 >= n2 {
            return (0..self.n2).collect();
        }
        (-(h as i32)..=h as i32).map(|k| k.rem_euclid(n2) as usize).collect()
    }

    /// The coefficients of harmonic set `from` carried into this basis (missing ones zero).
    pub fn carry(&self, from: &Basis, c: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; self.per_dof()];
        out[0] = c[0];
        for (i, k) in from.harmonics.iter().enumerate().skip(1) {
            if let Some(j) = self.harmonics.iter().position(|h| h == k) {
                out[2 * j - 1] = c[2 * i - 1];
                out[2 * j] = c[2 * i];
            }
        }
        out
    }

    /// 2-D DFT in place (`dir` 0 forward, 1 inverse; unnormalised) of a spectrum or samples
    /// whose spectrum lives in the columns `|k2| ≤ cols`: forward, rows by `fft2` then only
    /// those columns by `fft1`; inverse, those columns first, then every row.
    fn transform(&self, s: &mut [Complex<f64>], dir: usize, cols: u32) {
        let (n1, n2) = (self.n1, self.n2);
        let columns = self.columns(cols);
        let mut col = vec![Complex::new(0.0, 0.0); n1];
        let mut by_column = |s: &mut [Complex<f64>]| {
            for &j in &columns {
                for i in 0..n1 {
                    col[i] = s[i * n2 + j];
                }
                self.fft1[dir].process(&mut col);
                for i in 0..n1 {
                    s[i * n2 + j] = col[i];
                }
            }
        };
        if dir == 0 {
            self.fft2[dir].process(s);
            by_column(s);
        } else {
            by_column(s);
            self.fft2[dir].process(s);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn synthesis_and_analysis_are_inverse_and_match_the_series() {
        let b = Basis::new(3, 2, 2);
        let c: Vec<f64> = (0..b.per_dof()).map(|i| ((i * 7 + 3) % 11) as f64 - 5.0).collect();
        let mut samples = vec![0.0; b.grid_len()];
        b.synthesize(&c, &mut samples);
        // One sample against the series written out.
        let (i, j) = (3, 5);
        let (t1, t2) = b.angles(i, j);
        let mut direct = c[0];
        for (n, &(k1, k2)) in b.harmonics.iter().enumerate().skip(1) {
            let phi = k1 as f64 * t1 + k2 as f64 * t2;
            direct += c[2 * n - 1] * phi.cos() + c[2 * n] * phi.sin();
        }
        assert!((samples[i * b.n2 + j] - direct).abs() < 1e-12, "{} vs {direct}", samples[i * b.n2 + j]);
        let mut back = vec![0.0; b.per_dof()];
        b.analyze(&samples, &mut back);
        for (x, y) in c.iter().zip(&back) {
            assert!((x - y).abs() < 1e-12, "{x} vs {y}");
        }
        assert_eq!(b.per_dof(), 7 * 5);
        assert_eq!((b.n1, b.n2), (16, 16));
    }

    #[test]
    fn pairs_match_single_transforms() {
        let b = Basis::new(4, 2, 4);
        let ca: Vec<f64> = (0..b.per_dof()).map(|i| ((i * 5 + 1) % 7) as f64 - 3.0).collect();
        let cb: Vec<f64> = (0..b.per_dof()).map(|i| ((i * 3 + 2) % 5) as f64 - 2.0).collect();
        let (mut xa, mut xb, mut ya, mut yb) =
            (vec![0.0; b.grid_len()], vec![0.0; b.grid_len()], vec![0.0; b.grid_len()], vec![0.0; b.grid_len()]);
        b.synthesize(&ca, &mut xa);
        b.synthesize(&cb, &mut xb);
        b.synthesize_pair(&ca, &cb, &mut ya, &mut yb);
        assert!(xa.iter().zip(&ya).chain(xb.iter().zip(&yb)).all(|(p, q)| (p - q).abs() < 1e-12));
        // A product has harmonics beyond the set: the pair's spectra still equal the singles'.
        let prod: Vec<f64> = xa.iter().zip(&xb).map(|(p, q)| p * q + p.abs()).collect();
        let (sa, sb) = b.spectrum_pair(&prod, &xb);
        let (s1, s2) = (b.spectrum(&prod), b.spectrum(&xb));
        for k in [(0, 0), (1, 2), (-3, -4), (8, 3)] {
            let i = b.slot(k);
            assert!((sa[i] - s1[i]).norm() < 1e-12 && (sb[i] - s2[i]).norm() < 1e-12, "{k:?}");
        }
        let (mut oa, mut ob) = (vec![0.0; b.per_dof()], vec![0.0; b.per_dof()]);
        b.analyze_pair(&xa, &xb, &mut oa, &mut ob);
        assert!(oa.iter().zip(&ca).chain(ob.iter().zip(&cb)).all(|(p, q)| (p - q).abs() < 1e-12));
    }

    #[test]
    fn carrying_keeps_shared_harmonics_and_zeros_new_ones() {
        let small = Basis::new(1, 1, 2);
        let big = Basis::new(2, 1, 2);
        let c: Vec<f64> = (0..small.per_dof()).map(|i| i as f64 + 1.0).collect();
        let up = big.carry(&small, &c);
        let down = small.carry(&big, &up);
        assert_eq!(down, c);
        assert_eq!(up.iter().filter(|v| **v != 0.0).count(), c.len());
    }
}
