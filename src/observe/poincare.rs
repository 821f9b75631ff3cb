//! The geometry of a once-per-revolution (Poincaré) section, as the motion classifier
//! ([`super::classify`]) reads it: islands of a period, centroids, RMS spread, whitening and
//! the closed-curve metrics; and the integer helpers of periods.

use std::f64::consts::TAU;

/// Greatest common divisor (`gcd(a, 0) = a`).
pub(crate) const fn gcd(a: usize, b: usize) -> usize {
    if b == 0 {
        a
    } else {
        gcd(b, a % b)
    }
}

pub(crate) fn lcm(a: usize, b: usize) -> usize {
    a / gcd(a, b) * b
}

/// Island `j` of `k`: the points `p_j, p_{j+k}, …` with their revolution index.
pub(crate) fn island(points: &[(f64, f64)], k: usize, j: usize) -> Vec<(usize, (f64, f64))> {
    points.iter().copied().enumerate().skip(j).step_by(k).collect()
}

pub(crate) fn centroid(points: &[(f64, f64)]) -> (f64, f64) {
    let n = points.len() as f64;
    (points.iter().map(|p| p.0).sum::<f64>() / n, points.iter().map(|p| p.1).sum::<f64>() / n)
}

/// RMS distance of the points from `c`.
pub(crate) fn rms_spread(points: &[(f64, f64)], c: (f64, f64)) -> f64 {
    (points.iter().map(|&p| dist(p, c).powi(2)).sum::<f64>() / points.len() as f64).sqrt()
}

pub(crate) fn dist(a: (f64, f64), b: (f64, f64)) -> f64 {
    (a.0 - b.0).hypot(a.1 - b.1)
}

/// The points centred on `c` and mapped by `Σ^(-1/2)` (Σ their covariance) so that their
/// covariance becomes the identity; unchanged (only centred) when Σ is singular.
pub(crate) fn whiten(points: &[(f64, f64)], c: (f64, f64)) -> Vec<(f64, f64)> {
    let n = points.len() as f64;
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in points {
        let (u, v) = (p.0 - c.0, p.1 - c.1);
        sxx += u * u / n;
        sxy += u * v / n;
        syy += v * v / n;
    }
    // Eigen-decomposition of the symmetric 2×2 covariance.
    let half_tr = 0.5 * (sxx + syy);
    let disc = (0.25 * (sxx - syy).powi(2) + sxy * sxy).sqrt();
    let (l1, l2) = (half_tr + disc, half_tr - disc);
    let theta = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let (cs, sn) = (theta.cos(), theta.sin());
    let centred = points.iter().map(|p| (p.0 - c.0, p.1 - c.1));
    if l2.partial_cmp(&(1e-12 * l1)) != Some(std::cmp::Ordering::Greater) {
        return centred.collect();
    }
    let (a, b) = (l1.sqrt(), l2.sqrt());
    centred.map(|(u, v)| ((cs * u + sn * v) / a, (-sn * u + cs * v) / b)).collect()
}

/// Largest angular gap (rad) about `c`, and the mean absolute radial misfit (points' unit)
/// of each point against the linear-in-angle interpolation between its angular neighbours.
pub(crate) fn closed_curve_metrics(points: &[(f64, f64)], c: (f64, f64)) -> (f64, f64) {
    let mut polar: Vec<(f64, f64)> =
        points.iter().map(|p| ((p.1 - c.1).atan2(p.0 - c.0), (p.0 - c.0).hypot(p.1 - c.1))).collect();
    polar.sort_by(|a, b| a.0.total_cmp(&b.0));
    let n = polar.len();
    // Angle of the cyclic neighbour `j` (may be < 0 or ≥ n), unwrapped by whole turns.
    let at = |j: isize| {
        let (q, r) = (j.div_euclid(n as isize), j.rem_euclid(n as isize) as usize);
        (polar[r].0 + TAU * q as f64, polar[r].1)
    };
    let gap = (0..n as isize).map(|j| at(j + 1).0 - at(j).0).fold(0.0, f64::max);
    let misfit = (0..n as isize)
        .map(|j| {
            let ((ta, ra), (t, r), (tb, rb)) = (at(j - 1), at(j), at(j + 1));
            let fit = if tb > ta { ra + (rb - ra) * (t - ta) / (tb - ta) } else { 0.5 * (ra + rb) };
            (r - fit).abs()
        })
        .sum::<f64>()
        / n as f64;
    (gap, misfit)
}
