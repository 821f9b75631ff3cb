//! Lyapunov exponents from tangent vectors (docs/model.md §7): the initial basis, the
//! once-per-revolution renormalisation (Benettin; modified Gram–Schmidt QR for the spectrum)
//! and the estimate with its block-average standard error. Every backend renormalises with
//! these formulas (the WGSL kernel mirrors [`renormalize`]) and hands the log growths to
//! [`estimate`].
//!
//! Tangent vectors are `[δx, δy, δvx, δvy]` in m and m/s. Lengths are measured in the norm
//! `|ξ|² = δx² + δy² + (δvx² + δvy²)/ω²` (`ω` the shaft speed in rad/s), which weighs a
//! displacement and the velocity of a whirl of that size at `ω` alike. The exponents do not
//! depend on the norm; the finite-time values and the f32 round-off do.

use crate::model::{Real, State};
use serde::Serialize;

/// Which exponents a run computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum LyapunovMode {
    /// None (the cheapest run; motion classes then rest on the section alone).
    Off,
    /// The largest, λ1, from one tangent vector.
    Largest,
    /// All four, from four tangent vectors re-orthonormalised every revolution.
    Spectrum,
}

impl LyapunovMode {
    /// Tangent vectors carried: 0, 1 or 4.
    pub fn vectors(self) -> usize {
        match self {
            LyapunovMode::Off => 0,
            LyapunovMode::Largest => 1,
            LyapunovMode::Spectrum => 4,
        }
    }

    /// The spec spelling: `off`, `largest`, `spectrum`.
    pub fn name(self) -> &'static str {
        match self {
            LyapunovMode::Off => "off",
            LyapunovMode::Largest => "largest",
            LyapunovMode::Spectrum => "spectrum",
        }
    }
}

/// Standard errors by which an exponent must clear zero to be resolved: `λ1 > 3σ` is chaos,
/// `λ1 < −3σ` a contracting attractor (docs/model.md §7–8).
pub const RESOLVED_SIGMAS: f64 = 3.0;

/// Whether `λ1` with standard error `stderr` (1/s) has a resolved sign ([`RESOLVED_SIGMAS`]).
pub fn resolved(lyap1_per_s: f64, stderr_per_s: f64) -> bool {
    stderr_per_s.is_finite() && lyap1_per_s.abs() > RESOLVED_SIGMAS * stderr_per_s
}

/// Blocks the record window is cut into for the standard error (fewer when it is short).
pub const BLOCKS: usize = 8;

/// The starting tangent vectors for `k` (0, 1 or 4) at `speed_rad_s`: unit vectors in the
/// norm of the module docs. One vector has equal parts in every coordinate (it has a component
/// along every direction, so it aligns with the most unstable one); four are the coordinate axes.
pub fn initial_tangents(k: usize, speed_rad_s: f64) -> Vec<State<f64>> {
    let w = speed_rad_s;
    match k {
        0 => Vec::new(),
        1 => vec![[0.5, 0.5, 0.5 * w, 0.5 * w]],
        _ => (0..k.min(4))
            .map(|i| {
                let mut v = [0.0; 4];
                v[i] = if i < 2 { 1.0 } else { w };
                v
            })
            .collect(),
    }
}

/// The inner product of the module docs, `1/ω²` given as `inv_w2`.
#[inline(always)]
fn dot<T: Real>(a: &State<T>, b: &State<T>, inv_w2: T) -> T {
    a[0] * b[0] + a[1] * b[1] + (a[2] * b[2] + a[3] * b[3]) * inv_w2
}

/// Re-orthonormalises the tangent vectors `xi` by modified Gram–Schmidt in the norm of the
/// module docs (for one vector: normalises it) and writes `ln r_jj` into `growth[j]`: the log
/// of the growth of the volume each vector adds since the last call. Called once per revolution.
#[inline(always)]
pub fn renormalize<T: Real>(xi: &mut [State<T>], speed_rad_s: T, growth: &mut [T]) {
    let inv_w2 = T::one() / (speed_rad_s * speed_rad_s);
    for j in 0..xi.len() {
        for i in 0..j {
            let (done, rest) = xi.split_at_mut(j);
            let r = dot(&done[i], &rest[0], inv_w2);
            for c in 0..4 {
                rest[0][c] = rest[0][c] - r * done[i][c];
            }
        }
        let norm = dot(&xi[j], &xi[j], inv_w2).sqrt();
        growth[j] = norm.ln();
        let inv = T::one() / norm;
        for c in 0..4 {
            xi[j][c] = xi[j][c] * inv;
        }
    }
}

/// Lyapunov exponents of one point over its record window, 1/s.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Estimate {
    /// λ1 ≥ λ2 ≥ … (as many as tangent vectors), 1/s.
    pub exponents_per_s: Vec<f64>,
    /// Standard error of each, from the spread of block means, 1/s.
    pub stderr_per_s: Vec<f64>,
}

impl Estimate {
    /// `(λ1, its standard error)` in 1/s.
    pub fn largest(&self) -> Option<(f64, f64)> {
        Some((*self.exponents_per_s.first()?, *self.stderr_per_s.first()?))
    }

    /// λ1 < 0, resolved ([`RESOLVED_SIGMAS`]): the attractor contracts.
    pub fn contracting(&self) -> bool {
        self.largest().is_some_and(|(l, se)| se.is_finite() && l < -RESOLVED_SIGMAS * se)
    }

    /// λ1 > 0, resolved ([`RESOLVED_SIGMAS`]): chaos.
    pub fn expanding(&self) -> bool {
        self.largest().is_some_and(|(l, se)| se.is_finite() && l > RESOLVED_SIGMAS * se)
    }
}

/// The exponents from per-revolution log growths `growth` (revolution-major, `k` per
/// revolution) with `rev_s` seconds per revolution: the mean growth rate over all revolutions,
/// and the standard error `sd(block means)/√B` over `B` = min([`BLOCKS`], revolutions/2)
/// contiguous blocks (none, NaN, with fewer than 4 revolutions).
pub fn estimate(growth: &[f64], k: usize, rev_s: f64) -> Option<Estimate> {
    if k == 0 || growth.is_empty() || growth.len() % k != 0 {
        return None;
    }
    let revs = growth.len() / k;
    let blocks = BLOCKS.min(revs / 2);
    let rate = |j: usize, from: usize, to: usize| {
        (from..to).map(|r| growth[r * k + j]).sum::<f64>() / ((to - from) as f64 * rev_s)
    };
    let mut exponents_per_s = Vec::with_capacity(k);
    let mut stderr_per_s = Vec::with_capacity(k);
    for j in 0..k {
        exponents_per_s.push(rate(j, 0, revs));
        stderr_per_s.push(if blocks < 2 {
            f64::NAN
        } else {
            let means: Vec<f64> = (0..blocks).map(|b| rate(j, b * revs / blocks, (b + 1) * revs / blocks)).collect();
            let m = means.iter().sum::<f64>() / blocks as f64;
            let var = means.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (blocks - 1) as f64;
            (var / blocks as f64).sqrt()
        });
    }
    Some(Estimate { exponents_per_s, stderr_per_s })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gram_schmidt_orthonormalises_in_the_weighted_norm_and_logs_the_volume() {
        let w = 300.0;
        let mut xi = vec![[2.0, 0.0, 0.0, 0.0], [1.0, 3.0, 0.0, 0.0], [0.0, 0.0, 5.0 * w, 0.0], [1.0, 1.0, w, 7.0 * w]];
        let mut g = [0.0; 4];
        renormalize(&mut xi, w, &mut g);
        for i in 0..4 {
            for j in 0..4 {
                let d = dot(&xi[i], &xi[j], 1.0 / (w * w));
                assert!((d - (i == j) as u8 as f64).abs() < 1e-12, "{i} {j} {d}");
            }
        }
        // The product of the r_jj is the volume: det = 2·3·5·7 in the weighted coordinates.
        assert!((g.iter().sum::<f64>() - (2.0f64 * 3.0 * 5.0 * 7.0).ln()).abs() < 1e-12);
        assert!((g[0] - 2f64.ln()).abs() < 1e-15);
    }

    #[test]
    fn estimate_is_the_mean_rate_with_a_block_standard_error() {
        // 64 revolutions of 0.01 s, growth alternating around −0.05 per revolution: −5/s.
        let growth: Vec<f64> = (0..64).map(|r| -0.05 + if r % 2 == 0 { 0.01 } else { -0.01 }).collect();
        let e = estimate(&growth, 1, 0.01).unwrap();
        assert!((e.exponents_per_s[0] + 5.0).abs() < 1e-12);
        // Every block holds whole pairs, so the blocks agree exactly.
        assert!(e.stderr_per_s[0].abs() < 1e-12);
        let noisy: Vec<f64> = (0..64).map(|r| -0.05 + 0.02 * ((r / 8) % 2) as f64).collect();
        let e = estimate(&noisy, 1, 0.01).unwrap();
        // Block means −5 and −3 alternate: sd = 1.069, stderr = sd/√8.
        assert!((e.exponents_per_s[0] + 4.0).abs() < 1e-12);
        assert!((e.stderr_per_s[0] - (8.0f64 / 7.0).sqrt() / 8f64.sqrt()).abs() < 1e-12);
        assert!(estimate(&growth[..3], 1, 0.01).unwrap().stderr_per_s[0].is_nan());
        assert!(estimate(&growth, 0, 0.01).is_none());
        assert!(estimate(&growth[..63], 2, 0.01).is_none());
    }
}
