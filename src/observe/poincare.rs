//! Motion labelling (P1…P8, quasi-periodic, irregular) from the once-per-revolution section.
//!
//! Input: the shaft-centre positions `(x, y)` sampled once per shaft revolution after the
//! transient, in any length unit (the same for both coordinates). The rule, applied by
//! [`LabelRule::label`] with the default tolerances of [`LabelRule::default`]:
//!
//! 0. **Undetermined** if there are fewer than `min_points` (16) points or any coordinate
//!    is NaN/±inf.
//! 1. Let `c` be the centroid and `S` the RMS distance of the points from `c` (the cloud's
//!    size). The match tolerance is
//!    `tol = max(period_rel_tol·S, floor_rel_magnitude·max(|c|, S), abs_floor)`
//!    = `max(0.05·S, 1e-4·max(|c|, S), 0)`: relative to the spread, with a floor relative to
//!    the coordinates' magnitude (a P1 cloud has `S ≈ 0`: noise below 1e-4 of the position,
//!    e.g. the f32 round-off of the static sag, is not motion). Pass `abs_floor` in the
//!    points' unit when a physical scale is known (e.g. 1e-3·δ0).
//! 2. **Period(k)**: the smallest `k ≤ 8` such that at least `match_fraction` (90 %) of the
//!    pairs `(p_i, p_{i+k})` are within `tol` of each other. The fraction, rather than
//!    "every pair", tolerates a slowly settling transient at the head of the record and
//!    isolated glitches.
//! 3. **QuasiPeriodic** (needs ≥ `qp_min_points` = 64 points, else Undetermined): the points
//!    lie on one closed curve around `c`. The points are first whitened (mapped by the
//!    inverse square root of their covariance, so an elongated curve becomes round; `S`
//!    below is then the whitened spread). Sorted by polar angle about `c`, (a) no angular
//!    gap exceeds `qp_max_gap_rad` (π/3), so the curve winds around `c`, and (b) the curve is
//!    thin: the radius of each point, compared with the radius interpolated linearly in
//!    angle between its two angular neighbours, differs on average by at most
//!    `qp_roughness` (0.03) of `S`. A smooth closed curve gives ~0 (the second difference
//!    vanishes as points fill it); a 2-D cloud or a fractal set gives O(S).
//! 4. **Irregular** otherwise (chaos, broad-band noise, or motions this rule does not cover).
//!
//! Known limits: the QP test assumes the invariant curve is star-shaped about its centroid
//! (true for the tori around the rotor's P1 orbit); a torus around a P-k orbit (k islands)
//! or a non-star-shaped curve is reported Irregular; periods above 8 are not Periodic
//! (they may read as QP when the points sit on a closed curve). A quasi-periodic sequence
//! whose rotation number is within ~`period_rel_tol/(2πk)` of a rational `j/k`, `k ≤ 8`,
//! cannot be told from P-k over a finite record and is reported P-k.

use serde::{Serialize, Serializer};
use std::{f64::consts::TAU, fmt, str::FromStr};

/// Kind of steady motion read from the stroboscopic section.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Motion {
    /// Period `k` shaft revolutions, `1 ≤ k ≤ 8` (`P1` is synchronous motion).
    Period(u8),
    /// Two-frequency motion: the section is a closed curve (`QP`).
    QuasiPeriodic,
    /// Neither periodic (≤ 8) nor on a closed curve: chaotic or noisy (`irregular`).
    Irregular,
    /// Too few points or non-finite data (`undetermined`).
    Undetermined,
}

impl fmt::Display for Motion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Period(k) => write!(f, "P{k}"),
            Self::QuasiPeriodic => f.write_str("QP"),
            Self::Irregular => f.write_str("irregular"),
            Self::Undetermined => f.write_str("undetermined"),
        }
    }
}

/// The string is not one of `P1`…`P8`, `QP`, `irregular`, `undetermined`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ParseMotionError(pub String);

impl fmt::Display for ParseMotionError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "unknown motion label {:?} (expected P1..P8, QP, irregular, undetermined)", self.0)
    }
}

impl std::error::Error for ParseMotionError {}

impl FromStr for Motion {
    type Err = ParseMotionError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "QP" => Ok(Self::QuasiPeriodic),
            "irregular" => Ok(Self::Irregular),
            "undetermined" => Ok(Self::Undetermined),
            _ => s
                .strip_prefix('P')
                .and_then(|k| k.parse::<u8>().ok())
                .filter(|k| (1..=8).contains(k) && s.len() == 2)
                .map(Self::Period)
                .ok_or_else(|| ParseMotionError(s.to_owned())),
        }
    }
}

impl Serialize for Motion {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

/// Tolerances of the labelling rule (module docs); lengths in the points' unit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LabelRule {
    /// Fewer points than this: Undetermined.
    pub min_points: usize,
    /// Period match tolerance as a fraction of the RMS spread `S`.
    pub period_rel_tol: f64,
    /// Floor of the match tolerance as a fraction of `max(|centroid|, S)`.
    pub floor_rel_magnitude: f64,
    /// Absolute floor of the match tolerance, in the points' length unit.
    pub abs_floor: f64,
    /// Fraction of the pairs `(p_i, p_{i+k})` that must match for Period(k).
    pub match_fraction: f64,
    /// Fewer points than this cannot be called quasi-periodic (Undetermined instead).
    pub qp_min_points: usize,
    /// Largest angular gap (rad) about the centroid allowed on a QP curve.
    pub qp_max_gap_rad: f64,
    /// Largest mean radial misfit against angular neighbours, as a fraction of `S`.
    pub qp_roughness: f64,
    /// Largest mean step, as a fraction of `S`, between points ordered by the phase of a known
    /// forcing order (see [`LabelRule::label_forced`]).
    pub qp_phase_step: f64,
    /// Fewest points an island of a multi-island torus needs for the forced test.
    pub qp_min_island_points: usize,
}

impl Default for LabelRule {
    fn default() -> Self {
        Self {
            min_points: 16,
            period_rel_tol: 0.05,
            floor_rel_magnitude: 1e-4,
            abs_floor: 0.0,
            match_fraction: 0.9,
            qp_min_points: 64,
            qp_max_gap_rad: std::f64::consts::FRAC_PI_3,
            qp_roughness: 0.03,
            qp_phase_step: 0.15,
            qp_min_island_points: 24,
        }
    }
}

/// Labels a stroboscopic section with the default [`LabelRule`].
pub fn label_motion(points: &[(f64, f64)]) -> Motion {
    LabelRule::default().label(points)
}

impl LabelRule {
    /// Labels a stroboscopic section of a response driven at the non-integer `orders` (× the
    /// strobe frequency), such as the ball-pass order `Nb κ`. Where [`LabelRule::label`] says
    /// Irregular, the section is still quasi-periodic when, for some `k` in 1..=8, each of the
    /// `k` sub-sequences `p_j, p_(j+k), …` (the islands of a torus around a P-k orbit, each
    /// with at least `qp_min_island_points` points) traces a closed curve: either sorted by the
    /// forcing phase `frac(i · order)` — which a two-frequency torus maps continuously onto its
    /// curve — its points follow each other in steps averaging at most
    /// `qp_phase_step · S · 64 / n` (S and n of that island), or it passes the whitened
    /// closed-curve test of the module docs. This catches folded, figure-eight and multi-island
    /// sections.
    pub fn label_forced(&self, points: &[(f64, f64)], orders: &[f64]) -> Motion {
        let plain = self.label(points);
        if plain != Motion::Irregular {
            return plain;
        }
        for k in 1..=8usize {
            if points.len() / k < self.qp_min_island_points {
                break;
            }
            let island = |j: usize| points.iter().copied().enumerate().skip(j).step_by(k).collect::<Vec<_>>();
            if (0..k).all(|j| self.traces_closed_curve(&island(j), orders, k > 1)) {
                return Motion::QuasiPeriodic;
            }
        }
        Motion::Irregular
    }

    /// Whether `island` (points with their revolution index) lies on one closed curve: by the
    /// forcing-phase order test, or (when `geometric`) by the whitened angular test.
    fn traces_closed_curve(&self, island: &[(usize, (f64, f64))], orders: &[f64], geometric: bool) -> bool {
        let n = island.len();
        let pts: Vec<(f64, f64)> = island.iter().map(|p| p.1).collect();
        let c = (pts.iter().map(|p| p.0).sum::<f64>() / n as f64, pts.iter().map(|p| p.1).sum::<f64>() / n as f64);
        let spread = (pts.iter().map(|p| (p.0 - c.0).powi(2) + (p.1 - c.1).powi(2)).sum::<f64>() / n as f64).sqrt();
        if !(spread > 0.0) {
            return false;
        }
        let limit = self.qp_phase_step * spread * 64.0 / n as f64;
        let by_phase = orders.iter().filter(|o| o.is_finite() && o.fract() != 0.0).any(|&order| {
            let mut idx: Vec<&(usize, (f64, f64))> = island.iter().collect();
            idx.sort_by(|a, b| (a.0 as f64 * order).fract().total_cmp(&(b.0 as f64 * order).fract()));
            let step = (0..n).map(|j| dist(idx[j].1, idx[(j + 1) % n].1)).sum::<f64>() / n as f64;
            step <= limit
        });
        by_phase
            || geometric && {
                let white = whiten(&pts, c);
                let white_spread = (white.iter().map(|p| p.0 * p.0 + p.1 * p.1).sum::<f64>() / n as f64).sqrt();
                let (gap, roughness) = closed_curve_metrics(&white, (0.0, 0.0));
                gap <= self.qp_max_gap_rad && roughness <= self.qp_roughness * white_spread
            }
    }

    /// Labels a stroboscopic section (module docs give the rule).
    pub fn label(&self, points: &[(f64, f64)]) -> Motion {
        let n = points.len();
        if n < self.min_points.max(2) || points.iter().any(|p| !(p.0.is_finite() && p.1.is_finite())) {
            return Motion::Undetermined;
        }
        let c =
            (points.iter().map(|p| p.0).sum::<f64>() / n as f64, points.iter().map(|p| p.1).sum::<f64>() / n as f64);
        let dist = |a: (f64, f64), b: (f64, f64)| (a.0 - b.0).hypot(a.1 - b.1);
        let spread = (points.iter().map(|&p| dist(p, c).powi(2)).sum::<f64>() / n as f64).sqrt();
        let tol = (self.period_rel_tol * spread)
            .max(self.floor_rel_magnitude * c.0.hypot(c.1).max(spread))
            .max(self.abs_floor);
        for k in 1..=8usize.min(n - 1) {
            let matches = (0..n - k).filter(|&i| dist(points[i], points[i + k]) <= tol).count();
            if matches as f64 >= self.match_fraction * (n - k) as f64 {
                return Motion::Period(k as u8);
            }
        }
        if n < self.qp_min_points {
            return Motion::Undetermined;
        }
        // Whiten first, so that a strongly elongated curve (a thin torus section, common at
        // low speed) is judged as the circle it is an affine image of.
        let white = whiten(points, c);
        let white_spread = (white.iter().map(|p| p.0 * p.0 + p.1 * p.1).sum::<f64>() / n as f64).sqrt();
        let (gap, roughness) = closed_curve_metrics(&white, (0.0, 0.0));
        if gap <= self.qp_max_gap_rad && roughness <= self.qp_roughness * white_spread {
            Motion::QuasiPeriodic
        } else {
            Motion::Irregular
        }
    }
}

fn dist(a: (f64, f64), b: (f64, f64)) -> f64 {
    (a.0 - b.0).hypot(a.1 - b.1)
}

/// The points centred on `c` and mapped by `Σ^(-1/2)` (Σ their covariance) so that their
/// covariance becomes the identity; unchanged (only centred) when Σ is singular.
fn whiten(points: &[(f64, f64)], c: (f64, f64)) -> Vec<(f64, f64)> {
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
    if !(l2 > 1e-12 * l1) {
        return centred.collect();
    }
    let (a, b) = (l1.sqrt(), l2.sqrt());
    centred.map(|(u, v)| ((cs * u + sn * v) / a, (-sn * u + cs * v) / b)).collect()
}

/// Largest angular gap (rad) about `c`, and the mean absolute radial misfit (points' unit)
/// of each point against the linear-in-angle interpolation between its angular neighbours.
fn closed_curve_metrics(points: &[(f64, f64)], c: (f64, f64)) -> (f64, f64) {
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic uniform noise in [-1, 1) (splitmix64), so tests need no rand crate.
    fn noise(state: &mut u64) -> f64 {
        *state = state.wrapping_add(0x9e3779b97f4a7c15);
        let mut z = *state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58476d1ce4e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d049bb133111eb);
        (z ^ (z >> 31)) as f64 / 2f64.powi(63) - 1.0
    }

    fn cycle(orbit: &[(f64, f64)], n: usize, eps: f64) -> Vec<(f64, f64)> {
        let mut s = 0x9e3779b97f4a7c15;
        (0..n)
            .map(|i| {
                let p = orbit[i % orbit.len()];
                (p.0 + eps * noise(&mut s), p.1 + eps * noise(&mut s))
            })
            .collect()
    }

    fn ellipse(n: usize, rho: f64, eps: f64) -> Vec<(f64, f64)> {
        let mut s = 7;
        (0..n)
            .map(|i| {
                let t = TAU * rho * i as f64;
                let (u, v) = (3.0 * t.cos(), 1.2 * t.sin());
                (20.0 + 0.8 * u - 0.6 * v + eps * noise(&mut s), 35.0 + 0.6 * u + 0.8 * v + eps * noise(&mut s))
            })
            .collect()
    }

    fn henon(n: usize) -> Vec<(f64, f64)> {
        let mut p = (0.1, 0.1);
        (0..n + 100)
            .map(|_| {
                p = (1.0 - 1.4 * p.0 * p.0 + p.1, 0.3 * p.0);
                p
            })
            .skip(100)
            .collect()
    }

    fn logistic(n: usize) -> Vec<(f64, f64)> {
        let mut x = 0.123;
        let mut xs: Vec<f64> = (0..n + 101)
            .map(|_| {
                x = 4.0 * x * (1.0 - x);
                x
            })
            .collect();
        xs.drain(..100);
        xs.windows(2).map(|w| (w[0], w[1])).collect()
    }

    #[test]
    fn names_period_1_to_8_with_noise() {
        let mut s = 11;
        // A k-cycle of distinct points around (10, 30) µm, spread ~2 µm, noise 0.02 µm.
        for k in 1..=8u8 {
            let orbit: Vec<_> = (0..k).map(|_| (10.0 + 2.0 * noise(&mut s), 30.0 + 2.0 * noise(&mut s))).collect();
            let eps = if k == 1 { 1e-4 } else { 0.02 };
            assert_eq!(label_motion(&cycle(&orbit, 300, eps)), Motion::Period(k), "k = {k}");
        }
        let p3 = [(1.0, 2.0), (3.0, 1.5), (2.0, 4.0)];
        assert_eq!(label_motion(&cycle(&p3, 16, 0.01)), Motion::Period(3));
    }

    #[test]
    fn settling_transients_do_not_break_periodicity() {
        let p2 = [(10.0, 30.0), (13.0, 31.0)];
        let settling = |lambda: f64, amp: f64, orbit: &[(f64, f64)], eps| -> Vec<(f64, f64)> {
            cycle(orbit, 400, eps)
                .into_iter()
                .enumerate()
                .map(|(i, p)| (p.0 + amp * lambda.powi(i as i32), p.1 - amp * lambda.powi(i as i32)))
                .collect()
        };
        assert_eq!(label_motion(&settling(0.95, 2.0, &p2, 0.005)), Motion::Period(2));
        assert_eq!(label_motion(&settling(0.9, 0.5, &[(10.0, 30.0)], 1e-4)), Motion::Period(1));
        // A strict "every pair matches" rule would call this irregular.
        let strict = LabelRule { match_fraction: 1.0, ..LabelRule::default() };
        assert_ne!(strict.label(&settling(0.95, 2.0, &p2, 0.005)), Motion::Period(2));
    }

    #[test]
    fn names_quasi_periodic_ellipse() {
        // Cage ratio 0.38486 of a turn per revolution, elongated and tilted ellipse.
        assert_eq!(label_motion(&ellipse(500, 0.38486, 0.0)), Motion::QuasiPeriodic);
        assert_eq!(label_motion(&ellipse(64, 0.38486, 0.0)), Motion::QuasiPeriodic);
        assert_eq!(label_motion(&ellipse(500, 0.38486, 0.02)), Motion::QuasiPeriodic);
        // Slight settling of the curve's size.
        let settling: Vec<_> = ellipse(500, 0.38486, 0.0)
            .into_iter()
            .enumerate()
            .map(|(i, p)| {
                let f = 1.0 + 0.02 * (-(i as f64) / 100.0).exp();
                (20.0 + f * (p.0 - 20.0), 35.0 + f * (p.1 - 35.0))
            })
            .collect();
        assert_eq!(label_motion(&settling), Motion::QuasiPeriodic);
        // Too few points to call a curve.
        assert_eq!(label_motion(&ellipse(40, 0.38486, 0.0)), Motion::Undetermined);
        // A rational rotation number is periodic, not QP.
        assert_eq!(label_motion(&ellipse(500, 3.0 / 8.0, 0.0)), Motion::Period(8));
    }

    #[test]
    fn names_a_thin_elongated_torus_section_quasi_periodic() {
        // 60:1 aspect, tilted, as seen at low speed where the VC response dominates.
        let pts: Vec<(f64, f64)> = (0..64)
            .map(|i| {
                let t = TAU * 0.0789 * i as f64;
                let (u, v) = (3.0 * t.cos(), 0.05 * t.sin());
                (0.2 + 0.99 * u - 0.14 * v, 57.0 + 0.14 * u + 0.99 * v)
            })
            .collect();
        assert_eq!(label_motion(&pts), Motion::QuasiPeriodic);
    }

    #[test]
    fn a_folded_torus_section_is_quasi_periodic_when_its_forcing_order_is_known() {
        // A figure-eight traced at the ball-pass order 3.0789: not star-shaped about its centre.
        let order = 3.0789;
        let pts: Vec<(f64, f64)> = (0..64)
            .map(|i| {
                let t = TAU * (i as f64 * order).fract();
                (5.0 * t.sin(), 40.0 + 2.0 * (2.0 * t).sin())
            })
            .collect();
        assert_eq!(LabelRule::default().label(&pts), Motion::Irregular);
        assert_eq!(LabelRule::default().label_forced(&pts, &[order]), Motion::QuasiPeriodic);
        // Two islands (a torus around a P2 orbit), each a thin tilted ellipse.
        let two: Vec<(f64, f64)> = (0..128)
            .map(|i| {
                let t = TAU * (i as f64 * order).fract();
                let side = if i % 2 == 0 { -40.0 } else { 20.0 };
                (side + 8.0 * t.cos(), 50.0 + 0.5 * t.sin() + 0.1 * side)
            })
            .collect();
        assert_eq!(LabelRule::default().label_forced(&two, &[order]), Motion::QuasiPeriodic);
        // Chaos stays irregular whatever order is offered.
        assert_eq!(LabelRule::default().label_forced(&henon(200), &[order]), Motion::Irregular);
    }

    #[test]
    fn names_irregular_sequences() {
        assert_eq!(label_motion(&henon(500)), Motion::Irregular);
        assert_eq!(label_motion(&henon(3000)), Motion::Irregular);
        // Logistic map at r = 4 embedded as (x_n, x_{n+1}): a thin but open curve.
        assert_eq!(label_motion(&logistic(500)), Motion::Irregular);
        // Broad-band noise cloud.
        assert_eq!(label_motion(&cycle(&[(5.0, 5.0)], 500, 1.0)), Motion::Irregular);
        // Hénon winds around its centroid (gap test passes) but is not thin.
        let h = henon(500);
        let c = (h.iter().map(|p| p.0).sum::<f64>() / 500.0, h.iter().map(|p| p.1).sum::<f64>() / 500.0);
        let (gap, misfit) = closed_curve_metrics(&h, c);
        assert!(gap < 0.6 && misfit > 0.05, "Hénon must fail on thinness: {gap} {misfit}");
    }

    #[test]
    fn degenerate_inputs() {
        assert_eq!(label_motion(&[]), Motion::Undetermined);
        assert_eq!(label_motion(&[(1.0, 2.0); 10]), Motion::Undetermined);
        assert_eq!(label_motion(&[(1.0, 2.0); 16]), Motion::Period(1));
        assert_eq!(label_motion(&[(0.0, 0.0); 500]), Motion::Period(1));
        let mut p = ellipse(500, 0.38486, 0.0);
        p[123].1 = f64::NAN;
        assert_eq!(label_motion(&p), Motion::Undetermined);
        p[123].1 = f64::INFINITY;
        assert_eq!(label_motion(&p), Motion::Undetermined);
    }

    #[test]
    fn display_and_parse_round_trip() {
        let all = (1..=8).map(Motion::Period).chain([Motion::QuasiPeriodic, Motion::Irregular, Motion::Undetermined]);
        let names: Vec<String> = all.clone().map(|m| m.to_string()).collect();
        assert_eq!(names[0], "P1");
        assert_eq!(names[7..], ["P8", "QP", "irregular", "undetermined"]);
        for m in all {
            assert_eq!(m.to_string().parse::<Motion>(), Ok(m));
        }
        for bad in ["P0", "P9", "P10", "P01", "p1", "qp", "", "P+1"] {
            assert!(bad.parse::<Motion>().is_err(), "{bad:?}");
        }
    }
}
