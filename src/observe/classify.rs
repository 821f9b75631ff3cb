//! Motion classes (P1…P8, torus, torus/P2…P8, chaotic, unsettled, undetermined) from the
//! largest Lyapunov exponent, the x/y spectra and the once-per-revolution section.
//!
//! Input ([`Evidence`]): the shaft-centre positions `(x, y)` sampled once per shaft revolution
//! over the record window (any length unit, the same for both coordinates; point `i` belongs
//! to recorded revolution `i`), the largest Lyapunov exponent `λ1` with its standard error `σ`
//! (1/s, or `None` when exponents are off), the spectra of `x` and `y` over the record window,
//! whether the steady state was detected, and the non-integer forcing orders (× shaft speed;
//! `Nb κ` = 3.0789 for the SKF 6312). Physics the rule relies on (docs/model.md §7): the
//! variational equation is `ξ'' + (c/m) ξ' + K(t) ξ / m = 0` with `K` symmetric, so
//! `λ1 ≥ −c/(2m)`, a regular response has `λ1 = −c/(2m) < 0` and chaos has `λ1 > 0`; the forcing
//! has two incommensurate frequencies (1× and `Nb κ`), so regular non-periodic motion is a
//! torus, whose section is a closed curve (or `k` closed curves around a P-k orbit).
//!
//! The rule, applied by [`LabelRule::classify`] with the defaults of [`LabelRule::default`],
//! stops at the first step that gives a class:
//!
//! 0. **Undetermined** if the section has fewer than `min_points` (16) points, any coordinate
//!    is NaN/±inf, or `λ1`/`σ` is given but non-finite or `σ < 0`.
//! 1. **Chaotic** if `λ1 > chaos_sigmas·σ` (3σ; with `σ = 0` the sign alone decides) — also
//!    when the point did not settle: a positive exponent beyond its error is chaos whatever
//!    the record still does.
//! 2. **Unsettled** if the point did not settle (`settled == false`).
//! 3. Let `c` be the centroid and `S` the RMS distance of the points from `c`. The noise floor
//!    is `floor = max(floor_rel_magnitude·max(|c|, S), abs_floor)` = `max(1e-4·max(|c|, S), 0)`
//!    (a P1 cloud has `S ≈ 0`: noise below 1e-4 of the position, e.g. the f32 round-off of the
//!    static sag, is not motion; pass `abs_floor` in the points' unit when a physical scale is
//!    known, e.g. 1e-3·δ0), and the match tolerance is `tol = max(period_rel_tol·S, floor)` =
//!    `max(0.05·S, floor)`. **Period test**: the smallest `k ≤ 8` such that at least
//!    `match_fraction` (90 %) of the pairs `(p_i, p_{i+k})` are within `tol` of each other (the
//!    fraction tolerates a slowly settling head of the record and isolated glitches). When it
//!    passes, the `k` islands `p_j, p_{j+k}, …` are examined: if every island has at least
//!    `curve_min_island_points` (24) points, an RMS spread about its own centroid above
//!    `floor`, and traces a closed curve (the tests of step 4), the section is a small torus around the
//!    P-k orbit: **TorusAround(k)** (**Torus** for `k = 1`; `k` is combined with the spectral
//!    order of step 5 as there). Otherwise **Period(k)** — including when `λ1` is known but
//!    not below `−σ`: a finite section is strong evidence, and over a short record the
//!    finite-time `λ1` of a stable orbit can come out near or above 0 (docs/model.md §7).
//! 4. **Curve test** — `k_geo`, the smallest `k` in 1..=8 for which each of the `k` islands
//!    (with at least `curve_min_island_points` = 24 points each) traces one closed curve, by
//!    any of:
//!    - *forcing-phase order*: sorted by the phase `frac(i · order)` of a forcing order (a
//!      two-frequency torus maps that phase continuously onto its curve), consecutive points
//!      are (a) on average at most `curve_phase_step · s · 64 / m` apart (0.15; `s`, `m` the
//!      island's RMS spread and point count), or (b) on average at most
//!      `curve_phase_misfit · s` (0.05) from the linear-in-phase interpolation between their two
//!      phase neighbours (scale-free in the curve's length: passes long, strongly wiggling
//!      curves once the points are dense enough, while a cloud gives O(s));
//!    - *whitened closed curve* (for `k ≥ 2`, or `k = 1` with at least `curve_min_points` = 64
//!      points): the island is whitened (mapped by the inverse square root of its covariance,
//!      so an elongated curve becomes round; `s` is then the whitened spread) and, sorted by
//!      polar angle about its centroid, (a) no angular gap exceeds `curve_max_gap_rad` (π/3)
//!      and (b) the radius of each point differs from the radius interpolated linearly in
//!      angle between its two angular neighbours by at most `curve_roughness · s` (0.03) on
//!      average.
//! 5. **Spectral order** `k_spec`: the least common multiple of the denominators `k` (2..=8) of
//!    the orders `j/k` (`j` and `k` coprime, so `j` is not a multiple of `k`;
//!    `j/k ≤ sub_max_order` = 2) detected in the `x` or the `y` spectrum (1 when none). With
//!    `r` = the spectrum's order resolution (1/record revolutions) and `A(o)` =
//!    [`Spectrum::amplitude_at`], `j/k` is detected when all of:
//!    - *combination guard*: no combination tone `m + Σ nᵢ·oᵢ` (`m` integer, `oᵢ` the forcing
//!      orders, `Σ|nᵢ| ≤ combination_max_n` = 8, the integer orders included) lies within `combination_guard_bins · r`
//!      (0.5 r) of `j/k` — closer than that a combination tone cannot be told from a
//!      subharmonic;
//!    - *significant*: `A(j/k) > 0` and `A(j/k) ≥ sub_min_rel_peak` (0.05) × the amplitude of
//!      that spectrum's largest peak ([`Spectrum::largest_peak`]; no peak: nothing detected);
//!    - *located at j/k*: the parabola through `A(j/k − r/2)`, `A(j/k)`, `A(j/k + r/2)` is
//!      concave with its vertex within `sub_peak_tol_bins · r` (0.25 r) of `j/k`. This is the
//!      guard against the Hann main lobe of a nearby line: e.g. `4·3.0789 − 12 = 0.3156`, 1.1 r
//!      below 1/3 at 64 revolutions, leaves `A(1/3)` at ~40 % of its own amplitude, but on
//!      its flank (monotonic, no vertex near 1/3);
//!    - *above the spectrum around it*: `A(j/k) ≥ sub_min_background_ratio` (4) × the median
//!      amplitude of the spectrum's bins `b` with `2 < |b − (j/k)/r| ≤ sub_background_bins`
//!      (10), counted in bins (the line's own main lobe excluded).
//! 6. **Torus / TorusAround(k)**: if the curve test passed, `k = lcm(k_geo, k_spec)`; else,
//!    if `λ1 < −regular_sigmas·σ` (1σ: the motion is regular, so a non-periodic section is a
//!    torus even if the curve tests are inconclusive, e.g. too few points on a folded
//!    curve), `k = lcm(k_split, k_spec)`, where `k_split` is the smallest `k` in 2..=8 whose
//!    `k` islands (≥ 2 points each) have a pooled RMS spread about their own centroids of at
//!    most `island_rel_spread · S` (0.3), or 1. Then `k = 1` gives **Torus**, `2 ≤ k ≤ 8`
//!    **TorusAround(k)**, `k > 8` **Undetermined** (conflicting evidence).
//! 7. **Undetermined** otherwise: the section is neither finite nor a curve and `λ1` is off or
//!    inconclusive (`−σ ≤ λ1 ≤ 3σ`).
//!
//! So `λ1` decides chaos (step 1) and rescues tori the geometry cannot confirm (step 6); when
//! it is off the class rests on the section and the spectra alone.
//!
//! Known limits: the whitened test assumes the invariant curve is star-shaped about its
//! centroid (the phase tests do not); periods above 8 are not Periodic (they may read as a
//! torus when the points sit on closed curves); a torus whose rotation number is within
//! ~`period_rel_tol/(2πk)` of a rational `j/k`, `k ≤ 8`, cannot be told from P-k over a finite
//! record and is reported P-k unless its islands are resolved curves; a third frequency
//! within `sub_peak_tol_bins · r` of `j/k` reads as that subharmonic.

use super::motion::Motion;
use super::poincare::{centroid, closed_curve_metrics, dist, gcd, island, lcm, rms_spread, whiten};
use super::spectrum::Spectrum;
use serde::Serialize;

/// What is known about one point's steady state (module docs give the rule that reads it).
#[derive(Debug, Clone, Copy)]
pub struct Evidence<'a> {
    /// (x, y) once per shaft revolution over the record window, any length unit.
    pub section: &'a [(f64, f64)],
    /// (λ1 in 1/s, its standard error in 1/s); None when Lyapunov exponents are off.
    pub lyap1: Option<(f64, f64)>,
    /// Spectra of x and y over the record window (None when not computable).
    pub spectra: [Option<&'a Spectrum>; 2],
    /// Whether the steady state was detected (else the record may still drift).
    pub settled: bool,
    /// Non-integer forcing orders (× shaft speed), e.g. [Nb κ].
    pub forcing_orders: &'a [f64],
}

/// Tolerances of the classification rule (module docs); lengths in the section's unit,
/// orders in multiples of the shaft speed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LabelRule {
    /// Fewer section points than this: Undetermined.
    pub min_points: usize,
    /// Period match tolerance as a fraction of the RMS spread `S`.
    pub period_rel_tol: f64,
    /// Noise floor (and floor of the match tolerance) as a fraction of `max(|centroid|, S)`.
    pub floor_rel_magnitude: f64,
    /// Absolute noise floor, in the section's length unit.
    pub abs_floor: f64,
    /// Fraction of the pairs `(p_i, p_{i+k})` that must match for Period(k).
    pub match_fraction: f64,
    /// Fewest points for the whitened closed-curve test of a whole (one-island) section.
    pub curve_min_points: usize,
    /// Largest angular gap (rad) about the centroid allowed on a whitened closed curve.
    pub curve_max_gap_rad: f64,
    /// Largest mean radial misfit against angular neighbours, as a fraction of `S`.
    pub curve_roughness: f64,
    /// Largest mean step, as a fraction of `S · 64 / n`, between points ordered by the phase
    /// of a forcing order.
    pub curve_phase_step: f64,
    /// Largest mean misfit against the linear-in-phase interpolation between phase
    /// neighbours, as a fraction of `S`.
    pub curve_phase_misfit: f64,
    /// Fewest points an island (or a one-island section) needs for the curve tests.
    pub curve_min_island_points: usize,
    /// Largest pooled within-island RMS spread, as a fraction of `S`, for a regular section
    /// to count as split into islands.
    pub island_rel_spread: f64,
    /// λ1 above this many standard errors: Chaotic.
    pub chaos_sigmas: f64,
    /// λ1 below minus this many standard errors: regular.
    pub regular_sigmas: f64,
    /// Highest subharmonic order `j/k` looked for in the spectra.
    pub sub_max_order: f64,
    /// Smallest subharmonic amplitude, as a fraction of the spectrum's largest peak.
    pub sub_min_rel_peak: f64,
    /// Smallest ratio of a subharmonic's amplitude to the median bin amplitude around it.
    pub sub_min_background_ratio: f64,
    /// Half-width, in bins, of the background window around a subharmonic order.
    pub sub_background_bins: usize,
    /// Largest distance, in bins, of the local amplitude maximum from `j/k`.
    pub sub_peak_tol_bins: f64,
    /// Largest `Σ|nᵢ|` of the combination tones `m + Σ nᵢ oᵢ` guarded against.
    pub combination_max_n: u32,
    /// A subharmonic order closer than this many bins to a combination tone is not tested.
    pub combination_guard_bins: f64,
}

impl Default for LabelRule {
    fn default() -> Self {
        Self {
            min_points: 16,
            period_rel_tol: 0.05,
            floor_rel_magnitude: 1e-4,
            abs_floor: 0.0,
            match_fraction: 0.9,
            curve_min_points: 64,
            curve_max_gap_rad: std::f64::consts::FRAC_PI_3,
            curve_roughness: 0.03,
            curve_phase_step: 0.15,
            curve_phase_misfit: 0.05,
            curve_min_island_points: 24,
            island_rel_spread: 0.3,
            chaos_sigmas: crate::lyapunov::RESOLVED_SIGMAS,
            regular_sigmas: 1.0,
            sub_max_order: 2.0,
            sub_min_rel_peak: 0.05,
            sub_min_background_ratio: 4.0,
            sub_background_bins: 10,
            sub_peak_tol_bins: 0.25,
            combination_max_n: 8,
            combination_guard_bins: 0.5,
        }
    }
}

/// What `λ1 ± σ` says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Lyapunov {
    Chaotic,
    Regular,
    Inconclusive,
}

/// RMS spread, noise floor and match tolerance of a section (step 3).
#[derive(Debug, Clone, Copy)]
struct Scale {
    spread: f64,
    floor: f64,
    tol: f64,
}

impl LabelRule {
    /// Classifies one point's steady motion (module docs give the rule).
    pub fn classify(&self, e: &Evidence) -> Motion {
        let points = e.section;
        let n = points.len();
        let finite_points = points.iter().all(|p| p.0.is_finite() && p.1.is_finite());
        let finite_lyap = e.lyap1.is_none_or(|(l, s)| l.is_finite() && s.is_finite() && s >= 0.0);
        if n < self.min_points.max(2) || !finite_points || !finite_lyap {
            return Motion::Undetermined;
        }
        let lyapunov = e.lyap1.map(|(l, s)| {
            if l > self.chaos_sigmas * s {
                Lyapunov::Chaotic
            } else if l < -self.regular_sigmas * s {
                Lyapunov::Regular
            } else {
                Lyapunov::Inconclusive
            }
        });
        if lyapunov == Some(Lyapunov::Chaotic) {
            return Motion::Chaotic;
        }
        if !e.settled {
            return Motion::Unsettled;
        }
        let orders: Vec<f64> = e.forcing_orders.iter().copied().filter(|o| o.is_finite() && o.fract() != 0.0).collect();
        let scale = self.scale(points);
        if let Some(k) = self.period(points, &scale) {
            return if self.islands_are_resolved_curves(points, k, &orders, scale.floor) {
                torus(lcm(k, self.spectral_order(e.spectra, &orders)))
            } else {
                Motion::Period(k as u8)
            };
        }
        let k = match (self.curve_islands(points, &orders), lyapunov) {
            (Some(k), _) => k,
            (None, Some(Lyapunov::Regular)) => self.island_split(points, scale.spread),
            _ => return Motion::Undetermined,
        };
        torus(lcm(k, self.spectral_order(e.spectra, &orders)))
    }

    fn scale(&self, points: &[(f64, f64)]) -> Scale {
        let c = centroid(points);
        let spread = rms_spread(points, c);
        let floor = (self.floor_rel_magnitude * c.0.hypot(c.1).max(spread)).max(self.abs_floor);
        Scale { spread, floor, tol: (self.period_rel_tol * spread).max(floor) }
    }

    /// Step 3: the smallest period `k ≤ 8` whose pairs match.
    fn period(&self, points: &[(f64, f64)], scale: &Scale) -> Option<usize> {
        let n = points.len();
        (1..=8usize.min(n - 1)).find(|&k| {
            let matches = (0..n - k).filter(|&i| dist(points[i], points[i + k]) <= scale.tol).count();
            matches as f64 >= self.match_fraction * (n - k) as f64
        })
    }

    /// Step 3: whether the `k` islands of a period-`k` section are resolved closed curves.
    fn islands_are_resolved_curves(&self, points: &[(f64, f64)], k: usize, orders: &[f64], floor: f64) -> bool {
        let n = points.len();
        n / k >= self.curve_min_island_points
            && (0..k).all(|j| {
                let isl = island(points, k, j);
                let pts: Vec<(f64, f64)> = isl.iter().map(|p| p.1).collect();
                rms_spread(&pts, centroid(&pts)) > floor
                    && self.traces_closed_curve(&isl, orders, k > 1 || n >= self.curve_min_points)
            })
    }

    /// Step 4: the smallest `k` whose islands each trace a closed curve.
    fn curve_islands(&self, points: &[(f64, f64)], orders: &[f64]) -> Option<usize> {
        let n = points.len();
        (1..=8usize).take_while(|&k| n / k >= self.curve_min_island_points).find(|&k| {
            (0..k).all(|j| self.traces_closed_curve(&island(points, k, j), orders, k > 1 || n >= self.curve_min_points))
        })
    }

    /// Step 6: the smallest `k` in 2..=8 that splits a regular section into compact islands,
    /// or 1.
    fn island_split(&self, points: &[(f64, f64)], spread: f64) -> usize {
        let n = points.len();
        (2..=8usize)
            .take_while(|&k| n / k >= 2)
            .find(|&k| {
                let within: f64 = (0..k)
                    .map(|j| {
                        let pts: Vec<(f64, f64)> = island(points, k, j).into_iter().map(|p| p.1).collect();
                        let c = centroid(&pts);
                        pts.iter().map(|&p| dist(p, c).powi(2)).sum::<f64>()
                    })
                    .sum();
                (within / n as f64).sqrt() <= self.island_rel_spread * spread
            })
            .unwrap_or(1)
    }

    /// Whether `island` (points with their revolution index) lies on one closed curve: by the
    /// forcing-phase order tests, or (when `geometric`) by the whitened angular test.
    fn traces_closed_curve(&self, island: &[(usize, (f64, f64))], orders: &[f64], geometric: bool) -> bool {
        let n = island.len();
        if n < self.curve_min_island_points.max(3) {
            return false;
        }
        let pts: Vec<(f64, f64)> = island.iter().map(|p| p.1).collect();
        let c = centroid(&pts);
        let spread = rms_spread(&pts, c);
        if spread.is_nan() || spread <= 0.0 {
            return false;
        }
        let step_limit = self.curve_phase_step * spread * 64.0 / n as f64;
        let by_phase = orders.iter().any(|&order| {
            let mut by: Vec<(f64, (f64, f64))> =
                island.iter().map(|&(i, p)| ((i as f64 * order).rem_euclid(1.0), p)).collect();
            by.sort_by(|a, b| a.0.total_cmp(&b.0));
            // Cyclic neighbour `j` (may be -1 or n), its phase unwrapped by a whole turn.
            let at = |j: isize| {
                let (q, r) = (j.div_euclid(n as isize), j.rem_euclid(n as isize) as usize);
                (by[r].0 + q as f64, by[r].1)
            };
            let (mut step, mut misfit) = (0.0, 0.0);
            for j in 0..n as isize {
                let ((ta, a), (t, p), (tb, b)) = (at(j - 1), at(j), at(j + 1));
                step += dist(p, b);
                let w = if tb > ta { (t - ta) / (tb - ta) } else { 0.5 };
                misfit += dist(p, (a.0 + w * (b.0 - a.0), a.1 + w * (b.1 - a.1)));
            }
            step / n as f64 <= step_limit || misfit / n as f64 <= self.curve_phase_misfit * spread
        });
        by_phase
            || geometric && {
                let white = whiten(&pts, c);
                let white_spread = rms_spread(&white, (0.0, 0.0));
                let (gap, roughness) = closed_curve_metrics(&white, (0.0, 0.0));
                gap <= self.curve_max_gap_rad && roughness <= self.curve_roughness * white_spread
            }
    }

    /// Step 5: the lcm of the denominators of the subharmonic orders detected in either
    /// spectrum (1 when none).
    fn spectral_order(&self, spectra: [Option<&Spectrum>; 2], orders: &[f64]) -> usize {
        let mut k_all = 1;
        for s in spectra.into_iter().flatten() {
            let Some(peak) = s.largest_peak() else { continue };
            let bins: Vec<f64> = s.one_sided().map(|b| b.1).collect();
            for k in 2..=8usize {
                let detected = (1..)
                    .map(|j| (j, j as f64 / k as f64))
                    .take_while(|&(_, o)| o <= self.sub_max_order)
                    .filter(|&(j, _)| gcd(j, k) == 1)
                    .any(|(_, o)| self.subharmonic_at(s, &bins, peak.amplitude, o, orders));
                if detected {
                    k_all = lcm(k_all, k);
                }
            }
        }
        k_all
    }

    /// Step 5: whether the spectrum `s` (bin amplitudes `bins`, largest peak `peak`) carries a
    /// line at order `o` that no combination tone of `orders` explains.
    fn subharmonic_at(&self, s: &Spectrum, bins: &[f64], peak: f64, o: f64, orders: &[f64]) -> bool {
        let r = s.order_resolution();
        let guard = self.combination_guard_bins * r;
        let mut near_combination = false;
        combinations(orders, self.combination_max_n as i64, 0.0, &mut |f| {
            let d = o - f;
            near_combination |= (d - d.round()).abs() < guard;
        });
        if near_combination {
            return false;
        }
        let Some(a0) = s.amplitude_at(o).filter(|&a| a >= self.sub_min_rel_peak * peak && a > 0.0) else {
            return false;
        };
        let (Some(lo), Some(hi)) = (s.amplitude_at(o - 0.5 * r), s.amplitude_at(o + 0.5 * r)) else {
            return false;
        };
        // Parabola through (−½, lo), (0, a0), (½, hi) in bins: a0 + bδ + cδ².
        let (b, c) = (hi - lo, 2.0 * (lo + hi - 2.0 * a0));
        let concave_peak_here = c < 0.0 && (-b / (2.0 * c)).abs() <= self.sub_peak_tol_bins;
        if !concave_peak_here {
            return false;
        }
        let centre = o / r;
        let half = self.sub_background_bins as f64;
        let mut around: Vec<f64> = (1..=bins.len())
            .filter(|&m| {
                let d = (m as f64 - centre).abs();
                d > 2.0 && d <= half
            })
            .map(|m| bins[m - 1])
            .collect();
        if around.is_empty() {
            return false;
        }
        // The median (the upper one of an even count), without sorting the rest.
        let mid = around.len() / 2;
        let median = *around.select_nth_unstable_by(mid, f64::total_cmp).1;
        a0 >= self.sub_min_background_ratio * median
    }
}

/// Calls `f` with every `Σ nᵢ oᵢ`, `Σ|nᵢ| ≤ budget`, over `orders` (plus `acc`).
fn combinations(orders: &[f64], budget: i64, acc: f64, f: &mut impl FnMut(f64)) {
    match orders.split_first() {
        None => f(acc),
        Some((&o, rest)) => {
            for n in -budget..=budget {
                combinations(rest, budget - n.abs(), acc + n as f64 * o, f);
            }
        }
    }
}

/// Torus (k = 1), TorusAround(k) (2..=8), else Undetermined.
fn torus(k: usize) -> Motion {
    match k {
        1 => Motion::Torus,
        2..=8 => Motion::TorusAround(k as u8),
        _ => Motion::Undetermined,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::observe::SpectrumAnalyzer;
    use std::f64::consts::TAU;

    /// Ball-pass (varying-compliance) order of the SKF 6312, `Nb κ`.
    const VC: f64 = 3.0789;
    const ORDERS: [f64; 1] = [VC];
    /// λ1 of a regular response of the reference rotor: −c/(2m) = −5/s, stderr 0.3/s.
    const REGULAR: Option<(f64, f64)> = Some((-5.0, 0.3));
    /// A clearly positive exponent: chaos.
    const CHAOS: Option<(f64, f64)> = Some((3.0, 0.2));

    /// Deterministic uniform noise in [-1, 1) (splitmix64), so tests need no rand crate.
    fn noise(state: &mut u64) -> f64 {
        *state = state.wrapping_add(0x9e3779b97f4a7c15);
        let mut z = *state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58476d1ce4e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d049bb133111eb);
        (z ^ (z >> 31)) as f64 / 2f64.powi(63) - 1.0
    }

    /// Settled evidence with no spectra, forced at the VC order.
    fn evidence(section: &[(f64, f64)], lyap1: Option<(f64, f64)>) -> Evidence<'_> {
        Evidence { section, lyap1, spectra: [None, None], settled: true, forcing_orders: &ORDERS }
    }

    fn classify(section: &[(f64, f64)], lyap1: Option<(f64, f64)>) -> Motion {
        LabelRule::default().classify(&evidence(section, lyap1))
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

    /// A tilted ellipse turning by `rho` of a turn per revolution.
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

    /// A closed curve that wiggles strongly with the ball-pass phase (harmonics 9 and 11 of
    /// it), sampled once per revolution: a smooth torus section, neither star-shaped nor short.
    fn wiggling(n: usize) -> Vec<(f64, f64)> {
        (0..n)
            .map(|i| {
                let t = TAU * (i as f64 * VC).fract();
                (5.0 * t.sin() + 1.5 * (9.0 * t).sin(), 40.0 + 2.0 * (2.0 * t).sin() + 1.5 * (11.0 * t).cos())
            })
            .collect()
    }

    /// `k` islands on a circle of radius 30, each a `a × b` ellipse traced by the VC phase.
    fn islands(k: usize, n: usize, a: f64, b: f64) -> Vec<(f64, f64)> {
        (0..n)
            .map(|i| {
                let t = TAU * (i as f64 * VC).fract();
                let at = TAU * (i % k) as f64 / k as f64;
                (30.0 * at.cos() + a * t.cos(), 50.0 + 30.0 * at.sin() + b * t.sin())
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

    /// `Σ A cos(order · 2π t + φ)` sampled at 16/rev over 64 revolutions (t in revolutions).
    fn record(parts: &[(f64, f64, f64)]) -> Vec<f64> {
        (0..16 * 64)
            .map(|i| {
                let t = i as f64 / 16.0;
                parts.iter().map(|&(a, o, p)| a * (TAU * o * t + p).cos()).sum::<f64>()
            })
            .collect()
    }

    /// Lines of a torus around P1 driven at 1× and VC: the orders and their combination
    /// tones, among them `4 VC − 12 = 0.3156` and `13 − 4 VC = 0.6844`, 1.1 bins from 1/3 and
    /// 2/3 at 64 revolutions.
    fn torus_lines(comb: f64) -> Vec<(f64, f64, f64)> {
        vec![
            (10.0, 1.0, 0.2),
            (2.5, VC, 0.3),
            (0.8, VC - 1.0, 1.1),
            (0.6, VC + 1.0, 2.0),
            (0.4, 3.0 * VC - 9.0, 0.7),
            (comb, 4.0 * VC - 12.0, 0.1),
            (0.6 * comb, 13.0 - 4.0 * VC, 1.9),
        ]
    }

    #[test]
    fn names_period_1_to_8_with_noise() {
        let mut s = 11;
        // A k-cycle of distinct points around (10, 30) µm, spread ~2 µm, noise 0.02 µm.
        for k in 1..=8u8 {
            let orbit: Vec<_> = (0..k).map(|_| (10.0 + 2.0 * noise(&mut s), 30.0 + 2.0 * noise(&mut s))).collect();
            let eps = if k == 1 { 1e-4 } else { 0.02 };
            let pts = cycle(&orbit, 300, eps);
            for lyap in [None, REGULAR, Some((0.5, 0.3))] {
                assert_eq!(classify(&pts, lyap), Motion::Period(k), "k = {k}, {lyap:?}");
            }
        }
        let p3 = [(1.0, 2.0), (3.0, 1.5), (2.0, 4.0)];
        assert_eq!(classify(&cycle(&p3, 16, 0.01), None), Motion::Period(3));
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
        assert_eq!(classify(&settling(0.95, 2.0, &p2, 0.005), REGULAR), Motion::Period(2));
        assert_eq!(classify(&settling(0.9, 0.5, &[(10.0, 30.0)], 1e-4), REGULAR), Motion::Period(1));
        // A strict "every pair matches" rule would not call this P2.
        let strict = LabelRule { match_fraction: 1.0, ..LabelRule::default() };
        assert_ne!(strict.classify(&evidence(&settling(0.95, 2.0, &p2, 0.005), None)), Motion::Period(2));
    }

    #[test]
    fn ellipse_sections_are_tori() {
        // Cage ratio 0.38486 of a turn per revolution, elongated and tilted ellipse.
        for lyap in [None, REGULAR, Some((0.1, 0.3))] {
            assert_eq!(classify(&ellipse(500, 0.38486, 0.0), lyap), Motion::Torus);
            assert_eq!(classify(&ellipse(64, 0.38486, 0.0), lyap), Motion::Torus);
            assert_eq!(classify(&ellipse(500, 0.38486, 0.02), lyap), Motion::Torus);
        }
        // Slight settling of the curve's size.
        let settling: Vec<_> = ellipse(500, 0.38486, 0.0)
            .into_iter()
            .enumerate()
            .map(|(i, p)| {
                let f = 1.0 + 0.02 * (-(i as f64) / 100.0).exp();
                (20.0 + f * (p.0 - 20.0), 35.0 + f * (p.1 - 35.0))
            })
            .collect();
        assert_eq!(classify(&settling, None), Motion::Torus);
        // Too few points to call a curve by geometry; a regular λ1 still makes it a torus.
        assert_eq!(classify(&ellipse(40, 0.38486, 0.0), None), Motion::Undetermined);
        assert_eq!(classify(&ellipse(40, 0.38486, 0.0), REGULAR), Motion::Torus);
        // A rational rotation number is periodic.
        assert_eq!(classify(&ellipse(500, 3.0 / 8.0, 0.0), REGULAR), Motion::Period(8));
        // A thin (60:1), tilted section as seen at low speed where the VC response dominates.
        let thin: Vec<(f64, f64)> = (0..64)
            .map(|i| {
                let t = TAU * 0.0789 * i as f64;
                let (u, v) = (3.0 * t.cos(), 0.05 * t.sin());
                (0.2 + 0.99 * u - 0.14 * v, 57.0 + 0.14 * u + 0.99 * v)
            })
            .collect();
        assert_eq!(classify(&thin, None), Motion::Torus);
    }

    #[test]
    fn strongly_wiggling_ball_pass_curve_is_a_torus() {
        // 64 points on the wiggling curve: no geometric test can confirm a curve (the old
        // geometry-only rule could not name it), but λ1 = −c/(2m) says the motion is regular.
        let rule = LabelRule::default();
        let short = wiggling(64);
        assert_eq!(rule.curve_islands(&short, &ORDERS), None);
        assert_eq!(rule.period(&short, &rule.scale(&short)), None);
        assert_eq!(classify(&short, REGULAR), Motion::Torus);
        assert_eq!(classify(&short, None), Motion::Undetermined);
        assert_eq!(classify(&short, Some((0.1, 0.3))), Motion::Undetermined);
        // Dense enough, the phase-interpolation test sees the curve without λ1; the step
        // test alone (misfit test off) does not, nor does the whitened test.
        let long = wiggling(1024);
        assert_eq!(classify(&long, None), Motion::Torus);
        let no_misfit = LabelRule { curve_phase_misfit: 0.0, ..rule };
        assert_eq!(no_misfit.classify(&evidence(&long, None)), Motion::Undetermined);
        // Without the forcing order only λ1 can tell.
        let unforced = Evidence { forcing_orders: &[], ..evidence(&long, None) };
        assert_eq!(rule.classify(&unforced), Motion::Undetermined);
        assert_eq!(rule.classify(&Evidence { lyap1: REGULAR, ..unforced }), Motion::Torus);
        // A figure-eight traced at the ball-pass order (not star-shaped about its centre).
        let eight: Vec<(f64, f64)> = (0..64)
            .map(|i| {
                let t = TAU * (i as f64 * VC).fract();
                (5.0 * t.sin(), 40.0 + 2.0 * (2.0 * t).sin())
            })
            .collect();
        assert_eq!(classify(&eight, None), Motion::Torus);
    }

    #[test]
    fn multi_island_tori() {
        // Two and three islands, each a thin ellipse traced by the VC phase.
        assert_eq!(classify(&islands(2, 128, 8.0, 0.5), None), Motion::TorusAround(2));
        assert_eq!(classify(&islands(2, 128, 8.0, 0.5), REGULAR), Motion::TorusAround(2));
        assert_eq!(classify(&islands(3, 192, 6.0, 1.0), None), Motion::TorusAround(3));
        assert_eq!(classify(&islands(3, 192, 6.0, 1.0), Some((0.2, 0.3))), Motion::TorusAround(3));
        // Small islands pass the period-2 test (the old rule said P2), but each is a
        // resolved closed curve: a torus around the P2 orbit.
        let small = islands(2, 128, 1.0, 0.3);
        let rule = LabelRule::default();
        assert_eq!(rule.period(&small, &rule.scale(&small)), Some(2));
        assert_eq!(classify(&small, None), Motion::TorusAround(2));
        assert_eq!(classify(&islands(3, 192, 1.0, 0.3), REGULAR), Motion::TorusAround(3));
        // Islands below the noise floor, or noise clouds, are a plain P2.
        assert_eq!(classify(&islands(2, 128, 1e-4, 1e-4), None), Motion::Period(2));
        assert_eq!(classify(&cycle(&[(-30.0, 50.0), (30.0, 50.0)], 128, 0.5), None), Motion::Period(2));
        // With 64 points the three islands (21 points each) are too small for the curve
        // tests: only a regular λ1 makes them a torus, and the split gives k = 3.
        let few = islands(3, 64, 6.0, 1.0);
        assert_eq!(rule.curve_islands(&few, &ORDERS), None);
        assert_eq!(classify(&few, None), Motion::Undetermined);
        assert_eq!(classify(&few, REGULAR), Motion::TorusAround(3));
    }

    #[test]
    fn spectral_subharmonics_reveal_a_torus_around_p3() {
        // One closed curve in the section (the islands have merged), but the record carries
        // orders 1/3 and 2/3 besides 1×, VC and their combination tones.
        let section = ellipse(64, VC, 0.0);
        let mut an = SpectrumAnalyzer::new(16, 64).unwrap();
        let mut lines = torus_lines(0.5);
        lines.extend([(3.0, 1.0 / 3.0, 0.5), (2.0, 2.0 / 3.0, 1.0), (0.3, VC - 1.0 / 3.0, 0.4)]);
        let sx = an.analyze(&record(&lines)).unwrap();
        let sy = an.analyze(&record(&torus_lines(0.5))).unwrap();
        let rule = LabelRule::default();
        let with = |spectra| rule.classify(&Evidence { spectra, ..evidence(&section, REGULAR) });
        assert_eq!(with([None, None]), Motion::Torus);
        assert_eq!(with([Some(&sy), None]), Motion::Torus);
        assert_eq!(with([Some(&sx), Some(&sy)]), Motion::TorusAround(3));
        assert_eq!(with([Some(&sy), Some(&sx)]), Motion::TorusAround(3));
        assert_eq!(
            rule.classify(&Evidence { spectra: [Some(&sx), None], ..evidence(&section, None) }),
            Motion::TorusAround(3)
        );
        // A 1/2 line makes it a torus around P2; 1/2 and 1/3 together around P6.
        let mut half = torus_lines(0.5);
        half.push((1.5, 0.5, 0.0));
        let sh = an.analyze(&record(&half)).unwrap();
        assert_eq!(with([Some(&sh), None]), Motion::TorusAround(2));
        assert_eq!(with([Some(&sh), Some(&sx)]), Motion::TorusAround(6));
        // Below 5 % of the largest peak a line is not significant.
        let mut faint = torus_lines(0.5);
        faint.push((0.3, 1.0 / 3.0, 0.5));
        let sf = an.analyze(&record(&faint)).unwrap();
        assert_eq!(with([Some(&sf), None]), Motion::Torus);
    }

    #[test]
    fn combination_tone_near_a_third_is_not_a_subharmonic() {
        // No subharmonics, but strong 4·VC − 12 = 0.3156 and 13 − 4·VC = 0.6844 lines.
        let section = ellipse(64, VC, 0.0);
        let mut an = SpectrumAnalyzer::new(16, 64).unwrap();
        let s = an.analyze(&record(&torus_lines(1.5))).unwrap();
        // A bare amplitude test at 1/3 would fire: the 0.3156 main lobe leaks there.
        let peak = s.largest_peak().unwrap().amplitude;
        let leak = s.amplitude_at(1.0 / 3.0).unwrap();
        assert!(leak > 0.05 * peak, "{leak} vs {peak}");
        let rule = LabelRule::default();
        assert_eq!(rule.spectral_order([Some(&s), Some(&s)], &ORDERS), 1);
        let e = Evidence { spectra: [Some(&s), Some(&s)], ..evidence(&section, REGULAR) };
        assert_eq!(rule.classify(&e), Motion::Torus);
        // Over 16 revolutions 0.3156 is 0.28 bins from 1/3: the guard skips 1/3 altogether,
        // so even a true 1/3 line is not claimed.
        let mut short = SpectrumAnalyzer::new(16, 16).unwrap();
        let third: Vec<f64> = (0..16 * 16)
            .map(|i| {
                let t = i as f64 / 16.0;
                10.0 * (TAU * t).cos() + 3.0 * (TAU * t / 3.0).cos()
            })
            .collect();
        let s16 = short.analyze(&third).unwrap();
        assert_eq!(rule.spectral_order([Some(&s16), None], &ORDERS), 1);
        assert_eq!(rule.spectral_order([Some(&s16), None], &[]), 3);
    }

    #[test]
    fn broadband_noise_is_not_a_subharmonic() {
        // 1× and VC lines on a noise floor whose bins are ~7 % of the peak (uniform ±16 per
        // sample: bin RMS 2·9.2·√(3N/8)/(N/2) ≈ 0.7 for N = 1024).
        let mut an = SpectrumAnalyzer::new(16, 64).unwrap();
        let rule = LabelRule::default();
        let loose = LabelRule { sub_min_background_ratio: 0.0, ..rule };
        let mut loose_found = 0;
        for seed in 0..8u64 {
            let mut st = seed;
            let x: Vec<f64> =
                record(&[(10.0, 1.0, 0.0), (2.5, VC, 0.3)]).into_iter().map(|v| v + 16.0 * noise(&mut st)).collect();
            let s = an.analyze(&x).unwrap();
            assert_eq!(rule.spectral_order([Some(&s), None], &ORDERS), 1, "seed {seed}");
            loose_found += usize::from(loose.spectral_order([Some(&s), None], &ORDERS) > 1);
        }
        // Without the background test the noise would be read as subharmonics.
        assert!(loose_found >= 4, "{loose_found}");
    }

    #[test]
    fn chaos_needs_a_positive_exponent_beyond_three_sigma() {
        for pts in [henon(500), henon(3000), logistic(500)] {
            assert_eq!(classify(&pts, CHAOS), Motion::Chaotic);
            // λ1 off or within its error of 0: the geometry fits no class.
            assert_eq!(classify(&pts, None), Motion::Undetermined);
            assert_eq!(classify(&pts, Some((0.1, 0.3))), Motion::Undetermined);
            // Between 1 and 3 σ above 0: not enough for chaos.
            assert_eq!(classify(&pts, Some((0.8, 0.3))), Motion::Undetermined);
        }
        // The exponent wins over geometry, and over an unsettled record.
        assert_eq!(classify(&ellipse(500, 0.38486, 0.0), CHAOS), Motion::Chaotic);
        assert_eq!(classify(&[(1.0, 2.0); 64], CHAOS), Motion::Chaotic);
        let h = henon(500);
        let e = Evidence { settled: false, ..evidence(&h, CHAOS) };
        assert_eq!(LabelRule::default().classify(&e), Motion::Chaotic);
        // Broad-band noise cloud with λ1 off.
        assert_eq!(classify(&cycle(&[(5.0, 5.0)], 500, 1.0), None), Motion::Undetermined);
        // Hénon winds around its centroid (gap test passes) but is not thin.
        let (gap, misfit) = closed_curve_metrics(&h, centroid(&h));
        assert!(gap < 0.6 && misfit > 0.05, "Hénon must fail on thinness: {gap} {misfit}");
        // A regular λ1 over a section no test confirms is still a torus (rule step 6).
        assert_eq!(classify(&h, REGULAR), Motion::Torus);
    }

    #[test]
    fn unsettled_points() {
        let rule = LabelRule::default();
        for pts in [ellipse(500, 0.38486, 0.0), vec![(1.0, 2.0); 64], henon(500)] {
            for lyap in [None, REGULAR, Some((0.5, 0.3))] {
                let e = Evidence { settled: false, ..evidence(&pts, lyap) };
                assert_eq!(rule.classify(&e), Motion::Unsettled, "{lyap:?}");
            }
        }
        // Too few points stays undetermined.
        let e = Evidence { settled: false, ..evidence(&[(1.0, 2.0); 10], None) };
        assert_eq!(rule.classify(&e), Motion::Undetermined);
    }

    #[test]
    fn degenerate_inputs() {
        assert_eq!(classify(&[], None), Motion::Undetermined);
        assert_eq!(classify(&[], CHAOS), Motion::Undetermined);
        assert_eq!(classify(&[(1.0, 2.0); 10], None), Motion::Undetermined);
        assert_eq!(classify(&[(1.0, 2.0); 16], None), Motion::Period(1));
        assert_eq!(classify(&[(0.0, 0.0); 500], REGULAR), Motion::Period(1));
        let mut p = ellipse(500, 0.38486, 0.0);
        p[123].1 = f64::NAN;
        assert_eq!(classify(&p, REGULAR), Motion::Undetermined);
        p[123].1 = f64::INFINITY;
        assert_eq!(classify(&p, None), Motion::Undetermined);
        let p = ellipse(500, 0.38486, 0.0);
        for bad in [(f64::NAN, 0.1), (1.0, f64::NAN), (f64::INFINITY, 0.1), (-5.0, -0.3)] {
            assert_eq!(classify(&p, Some(bad)), Motion::Undetermined, "{bad:?}");
        }
        // σ = 0 is allowed: the sign alone decides.
        assert_eq!(classify(&p, Some((1e-3, 0.0))), Motion::Chaotic);
        assert_eq!(classify(&p, Some((-1e-3, 0.0))), Motion::Torus);
    }

    #[test]
    fn display_and_parse_round_trip() {
        let all: Vec<Motion> = (1..=8)
            .map(Motion::Period)
            .chain([Motion::Torus])
            .chain((2..=8).map(Motion::TorusAround))
            .chain([Motion::Chaotic, Motion::Unsettled, Motion::Undetermined])
            .collect();
        let names: Vec<String> = all.iter().map(|m| m.to_string()).collect();
        assert_eq!(names[..2], ["P1", "P2"]);
        assert_eq!(names[7..11], ["P8", "torus", "torus/P2", "torus/P3"]);
        assert_eq!(names[15..], ["torus/P8", "chaotic", "unsettled", "undetermined"]);
        for m in &all {
            assert_eq!(m.to_string().parse::<Motion>(), Ok(*m));
            assert_eq!(serde_json::to_string(m).unwrap(), format!("\"{m}\""));
        }
        for bad in [
            "QP",
            "qp",
            "irregular",
            "torus/P1",
            "torus/P9",
            "torus/P0",
            "torus/P10",
            "torus/P02",
            "torus/",
            "torus/P",
            "torus/p2",
            "torus/P+2",
            "Torus",
            "torusP2",
            "torus/torus",
            "P0",
            "P9",
            "P10",
            "P01",
            "p1",
            "",
            "P+1",
            "chaotic ",
            "Chaotic",
            "failed",
        ] {
            assert!(bad.parse::<Motion>().is_err(), "{bad:?}");
        }
        let err = "QP".parse::<Motion>().unwrap_err().to_string();
        assert!(err.contains("\"QP\"") && err.contains("torus/P2"), "{err}");
    }

    #[test]
    fn subharmonic_orders() {
        assert_eq!(Motion::Period(1).subharmonic_order(), Some(1));
        assert_eq!(Motion::Period(5).subharmonic_order(), Some(5));
        assert_eq!(Motion::Torus.subharmonic_order(), Some(1));
        assert_eq!(Motion::TorusAround(3).subharmonic_order(), Some(3));
        for m in [Motion::Chaotic, Motion::Unsettled, Motion::Undetermined] {
            assert_eq!(m.subharmonic_order(), None);
        }
    }
}
