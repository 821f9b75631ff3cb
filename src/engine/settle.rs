//! Steady state detected instead of assumed: every backend integrates a point in windows of
//! `window_revs` revolutions and hands each window to a [`Settler`], which decides when the
//! transient is over, gathers the record windows that follow and estimates the Lyapunov
//! exponents over them. One rule for every backend (docs/model.md §8):
//!
//! - At least `transient_revs` (a lane's first point) or `settle_revs` (every later point of a
//!   continuation lane) are integrated, rounded up to whole windows; at most
//!   `max_transient_revs`, rounded down (at least the minimum).
//! - After each window, its Poincaré section (the state once per revolution) is compared with
//!   the previous window's: the **section residual** [`section_residual`] is the largest
//!   deviation of a new section point from the previous section's curve, interpolated in a
//!   forcing phase (the ball pass's, or a phase of a cover around a subharmonic). Window
//!   statistics such as the half peak-to-peak or the mean are not used: on a torus they differ
//!   between two windows of a settled response by the windows' incomplete coverage,
//!   O(1/window), far above any useful tolerance.
//! - The residual is the section's drift over the window plus an interpolation floor (a
//!   section with kinks, from contacts opening and closing, is not interpolated exactly by 32
//!   nodes; the floor was measured at 4e-4 to 5e-2 of the amplitude). λ1 separates the two: a
//!   transient contracts by `q = exp(λ1 · window duration)` per window, so the drift is
//!   bounded by `drift_k = min(residual_k, q · drift_(k−1))`, with λ1 a cautious rate (the
//!   larger of the last two windows' finite-time values and the mean of the last
//!   [`HISTORY_WINDOWS`] plus two standard errors: they scatter by ~1/s, by far more near
//!   chaos). Contraction may explain a residual away only where it can be a floor: against
//!   the last [`HISTORY_WINDOWS`] windows together (a denser curve, a lower floor) it must be
//!   within [`MAX_FLOOR_REL`] of the scale, and against the last window within
//!   [`MAX_COARSE_FLOOR_REL`]. Otherwise `drift_k = residual_k`: a section that no forcing
//!   phase describes (a third, slow frequency, intermittency) is not a floor, and such points
//!   had passed the contraction argument while still changing by up to 30 %.
//! - **Long λ1.** Once the latest half of the settling holds [`LONG_LYAP_MIN_WINDOWS`]
//!   windows, λ1 over that half and its standard error (of block means) decide more: resolved
//!   below zero (by [`RESOLVED_SIGMAS`] standard errors to start, by two to go on), the
//!   attractor contracts and `q` comes from `mean + 2σ`, far sharper than a few windows'
//!   values (slow tori; tori whose contact kinks keep the residual above `settle_tol`, where
//!   the drift still to come decides). The floor test stays: waiving it let points with
//!   λ1 < 0 over thousands of revolutions settle while they still moved by 0.01–0.6 of their
//!   amplitude.
//! - With `scale = max(x, y half peak-to-peak of the window, 1 nm)`, the point has settled
//!   once past the minimum when, in two consecutive windows, `drift ≤ settle_tol · scale` and
//!   the drift still to come, `drift · q/(1 − q)`, is within [`TO_COME_SHARE`] of that bound
//!   (a λ1 close to 0⁻ means a slow approach; `q ≥ 1` never settles); [`SettleEnd`] says
//!   which bound it was.
//! - Chaos must survive time: after [`CHAOS_STOP_REVS`] revolutions, a long λ1 above zero by
//!   [`RESOLVED_SIGMAS`] standard errors, still positive over the latest quarter, stops the
//!   settling. Without λ1 (`lyapunov = "off"`) `q = 1`, and a point whose drift bound has
//!   **stagnated** after [`STAGNANT_STOP_REVS`] (its smallest over the last
//!   [`HISTORY_WINDOWS`] windows at least [`STAGNANT_RATIO`] times the smallest over the ones
//!   before, no window passing) stops: without λ1 more time cannot change the verdict. With
//!   λ1 every other point integrates on to `max_transient_revs`.
//! - The record is the next `record_revs / window_revs` windows; with detected settling and
//!   λ1 the λ1 estimate goes on window by window while `|λ1| ≤ 3σ`, up to
//!   `max_lyapunov_revs` (those windows carry only their log growths).

use super::{Job, Raw, Schedule};
use crate::lyapunov::{estimate, resolved, RESOLVED_SIGMAS};
use crate::observe::Extremes;
use std::collections::VecDeque;
use std::f64::consts::TAU;

/// Revolutions of settling before a resolved positive λ1 may end the settling as chaos
/// (module docs): a chaotic transient that ends on a torus must have had this long to end.
pub const CHAOS_STOP_REVS: u32 = 1024;

/// Fewest settling windows in the latest half of a point's settling for the long λ1 to count
/// (module docs).
pub const LONG_LYAP_MIN_WINDOWS: usize = 8;

/// Settling windows whose sections together form the denser reference curve (module docs).
pub const HISTORY_WINDOWS: usize = 4;

/// The largest section residual, relative to the settle scale, that contraction may explain as
/// an interpolation floor (module docs).
pub const MAX_FLOOR_REL: f64 = 1e-2;

/// The largest residual against the last window alone, relative to the settle scale, that may
/// still be an interpolation floor (module docs).
pub const MAX_COARSE_FLOOR_REL: f64 = 0.1;

/// Share of the settle bound the drift still to come may take (module docs).
pub const TO_COME_SHARE: f64 = 0.5;

/// A drift bound falling by less than this factor over [`HISTORY_WINDOWS`] windows has
/// stagnated (module docs).
pub const STAGNANT_RATIO: f64 = 0.8;

/// Revolutions after which a point without λ1 whose drift bound has stagnated stops settling
/// (module docs).
pub const STAGNANT_STOP_REVS: u32 = 256;

/// How a point's settling ended (docs/model.md §8): the evidence its verdict rests on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SettleEnd {
    /// Fixed transients: never judged.
    Fixed,
    /// Settled: the section residual itself within the bound in two consecutive windows.
    Section,
    /// Settled: the drift bound from contraction at λ1 within the bound.
    Contraction,
    /// Stopped: a long λ1 resolved above zero (chaos).
    Chaos,
    /// Stopped without λ1: the drift bound stagnated.
    Stagnant,
    /// Stopped at `max_transient_revs` with the verdict still open.
    Cap,
    /// The integration failed (NaN or divergence).
    Failed,
}

impl SettleEnd {
    /// Whether the steady state was detected.
    pub fn settled(self) -> bool {
        matches!(self, SettleEnd::Section | SettleEnd::Contraction)
    }
}

/// Amplitude floor of the settle scale, m (module docs).
pub const SCALE_FLOOR_M: f64 = 1e-9;

/// What a [`Settler`] says after a window.
#[derive(Debug)]
pub enum Fed {
    /// Integrate another window (`Settler::recording` says whether it is part of the record).
    More,
    /// The point is done: its record (or its failure).
    Done(Box<Raw>),
}

/// The settle state of one point (module docs).
#[derive(Debug, Clone)]
pub struct Settler {
    window_revs: u32,
    min_windows: u32,
    max_windows: u32,
    record_windows: u32,
    /// `None`: fixed transients.
    settle_tol: Option<f64>,
    vc_order: f64,
    speed_rad_s: f64,
    rev_s: f64,
    tangents: usize,
    /// Windows integrated while settling.
    windows: u32,
    /// Sections of the last [`HISTORY_WINDOWS`] settling windows, oldest first, each with the
    /// revolution of its first point (consecutive windows: one contiguous run of revolutions).
    history: VecDeque<(u64, Vec<[f64; 4]>)>,
    /// λ1 of the last [`HISTORY_WINDOWS`] settling windows after the first, newest first, 1/s.
    window_lyap: VecDeque<f64>,
    /// Bound on the drift of the section over the last window, m (module docs).
    drift: f64,
    /// λ1 of every settling window after the first, oldest first, 1/s.
    all_lyap: Vec<f64>,
    /// Drift bounds of the last `2 · HISTORY_WINDOWS` windows, newest first, m.
    drifts: VecDeque<f64>,
    /// Consecutive windows that passed the settle test.
    passes: u32,
    /// Whether the last window's drift bound came from contraction rather than its residual.
    contracted: bool,
    /// Whether the long λ1 was resolved below zero at the last window (module docs).
    contracting: bool,
    /// The record gathered so far (`Some` once settling is over), and windows still to record.
    record: Option<Raw>,
    record_left: u32,
    /// Most windows the λ1 estimate may span (the record and its extension).
    max_lyap_windows: u32,
    /// Windows the λ1 estimate spans so far.
    lyap_windows: u32,
}

impl Settler {
    /// The settler of `job`; `first`: the lane's first point (or a restart), whose minimum is
    /// `transient_revs`, else `settle_revs`.
    pub fn new(job: &Job, first: bool, s: &Schedule) -> Self {
        let w = s.window_revs.max(1);
        let min_revs = if first { s.transient_revs } else { s.settle_revs };
        let min_windows = min_revs.div_ceil(w);
        Settler {
            window_revs: w,
            min_windows,
            max_windows: match s.settle_tol {
                Some(_) => (s.max_transient_revs / w).max(min_windows),
                None => min_windows,
            },
            record_windows: s.record_windows(),
            max_lyap_windows: s.max_lyapunov_windows(),
            lyap_windows: 0,
            settle_tol: s.settle_tol,
            vc_order: job.system.bearing.vc_order(),
            speed_rad_s: job.point.speed_rad_s,
            rev_s: TAU / job.point.speed_rad_s,
            tangents: s.lyapunov.vectors(),
            windows: 0,
            history: VecDeque::new(),
            window_lyap: VecDeque::new(),
            drift: f64::INFINITY,
            all_lyap: Vec::new(),
            drifts: VecDeque::new(),
            passes: 0,
            contracted: false,
            contracting: false,
            record: None,
            record_left: 0,
        }
    }

    /// Revolutions per window.
    pub fn window_revs(&self) -> u32 {
        self.window_revs
    }

    /// Whether the next window belongs to the record (backends keep decimated samples only
    /// then; the windows that only extend the λ1 estimate are not part of it).
    pub fn recording(&self) -> bool {
        (self.record.is_some() && self.record_left > 0) || self.max_windows == 0
    }

    /// The long λ1 (1/s) and its standard error: over the latest half of the settling (the
    /// earlier half is the transient's), with the record's estimator (the mean, and the spread
    /// of [`crate::lyapunov::BLOCKS`] block means: a torus's finite-time values telescope, so
    /// blocks of many windows scatter far less than single windows); `None` before that half
    /// holds [`LONG_LYAP_MIN_WINDOWS`] windows.
    fn long_lyap(&self) -> Option<(f64, f64)> {
        let l = &self.all_lyap;
        let half = &l[l.len() / 2..];
        (half.len() >= LONG_LYAP_MIN_WINDOWS).then(|| estimate(half, 1, 1.0)?.largest()).flatten()
    }

    /// A cautious contraction rate, 1/s: the larger of the last two windows' λ1 and the mean
    /// of the last [`HISTORY_WINDOWS`] plus two standard errors (a finite-time λ1 scatters by
    /// ~1/s over 64 revolutions, by far more near chaos).
    fn cautious_lyap1(&self) -> Option<f64> {
        let l: Vec<f64> = self.window_lyap.iter().copied().collect();
        let last_two = l.iter().take(2).copied().reduce(f64::max)?;
        if l.len() < 2 {
            return Some(last_two);
        }
        let (mean, se) = mean_and_stderr(&l);
        Some(last_two.max(mean + 2.0 * se))
    }

    /// Whether the drift bound has stopped falling: the smallest of the last
    /// [`HISTORY_WINDOWS`] is at least [`STAGNANT_RATIO`] times the smallest of the ones before.
    fn stagnant(&self) -> bool {
        let d = &self.drifts;
        let min = |range: std::ops::Range<usize>| d.range(range).copied().fold(f64::INFINITY, f64::min);
        d.len() == 2 * HISTORY_WINDOWS
            && min(0..HISTORY_WINDOWS) >= STAGNANT_RATIO * min(HISTORY_WINDOWS..2 * HISTORY_WINDOWS)
    }

    /// Takes the next window of the point.
    pub fn feed(&mut self, w: Raw) -> Fed {
        if let Some(rec) = &mut self.record {
            if self.record_left > 0 {
                merge(rec, w);
                self.record_left -= 1;
            } else {
                // A window that only extends the λ1 estimate (module docs).
                rec.log_growth.extend_from_slice(&w.log_growth);
                rec.final_state = w.final_state;
                rec.failure = rec.failure.or(w.failure);
            }
            self.lyap_windows += 1;
            if rec.failure.is_some() || (self.record_left == 0 && !self.extend_lyap()) {
                return Fed::Done(Box::new(self.finish()));
            }
            return Fed::More;
        }
        if self.max_windows == 0 {
            // No settling allowed: this window is the record's first.
            self.start_record(if self.settle_tol.is_some() { SettleEnd::Cap } else { SettleEnd::Fixed });
            return self.feed(w);
        }
        if w.failure.is_some() {
            let mut raw = w;
            raw.settle_revs = self.windows * self.window_revs;
            raw.settle_end = SettleEnd::Failed;
            return Fed::Done(Box::new(raw));
        }
        self.windows += 1;
        if self.tangents > 0 && self.windows > 1 {
            let growth = w.log_growth.iter().step_by(self.tangents).sum::<f64>();
            let lyap = growth / (self.window_revs as f64 * self.rev_s);
            self.window_lyap.push_front(lyap);
            self.window_lyap.truncate(HISTORY_WINDOWS);
            self.all_lyap.push(lyap);
        }
        let mut done = None;
        if let Some((prev_rev, prev)) = self.history.back() {
            let against = |rev: u64, sec: &[[f64; 4]]| {
                section_residual(sec, rev, &w.strobe, w.first_rev, self.vc_order, self.speed_rad_s)
            };
            let residual = against(*prev_rev, prev);
            // A long λ1 resolved below zero is a contracting attractor: its rate, far sharper
            // than a few windows' finite-time values, bounds the transient. It must clear zero
            // by RESOLVED_SIGMAS standard errors to start contracting, and by two to go on
            // (q < 1), so that a bound near the threshold does not flicker.
            let long = self.long_lyap();
            let sigmas = if self.contracting { 2.0 } else { RESOLVED_SIGMAS };
            let contracting = long.is_some_and(|(m, se)| m + sigmas * se < 0.0);
            self.contracting = contracting;
            let lyap = match long {
                Some((m, se)) if contracting => Some(m + 2.0 * se),
                _ => self.cautious_lyap1(),
            };
            // The contraction per window; without λ1 nothing is known (q = 1).
            let q = lyap.map_or(1.0, |l| (l * self.window_revs as f64 * self.rev_s).exp());
            let scale = scale(&w.x, &w.y);
            // Contraction may explain a residual away only where it is an interpolation floor:
            // small against the last windows together (a denser curve, so a lower floor), and
            // not too coarse against the last window. The denser residual is computed only
            // where it can change the bound.
            let floor = q * self.drift < residual && residual <= MAX_COARSE_FLOOR_REL * scale && {
                let dense = if self.history.len() > 1 {
                    let all: Vec<[f64; 4]> = self.history.iter().flat_map(|(_, s)| s.iter().copied()).collect();
                    against(self.history[0].0, &all)
                } else {
                    residual
                };
                dense <= MAX_FLOOR_REL * scale
            };
            self.drift = if floor { q * self.drift } else { residual };
            self.contracted = floor;
            self.drifts.push_front(self.drift);
            self.drifts.truncate(2 * HISTORY_WINDOWS);
            if self.windows >= self.min_windows {
                let to_come = if q < 1.0 { self.drift * q / (1.0 - q) } else { f64::INFINITY };
                let bound = self.settle_tol.map_or(f64::NEG_INFINITY, |t| t * scale);
                let revs = self.windows * self.window_revs;
                // Chaos that survives time: a long λ1 resolved above zero after
                // CHAOS_STOP_REVS, still positive over the latest quarter.
                let chaotic = revs >= CHAOS_STOP_REVS
                    && long.is_some_and(|(m, se)| m > RESOLVED_SIGMAS * se)
                    && mean_and_stderr(&self.all_lyap[3 * self.all_lyap.len() / 4..]).0 > 0.0;
                if self.drift <= bound && (to_come <= TO_COME_SHARE * bound || lyap.is_none()) {
                    self.passes += 1;
                } else {
                    self.passes = 0;
                }
                if self.passes >= 2 {
                    done = Some(if self.contracted { SettleEnd::Contraction } else { SettleEnd::Section });
                } else if chaotic {
                    done = Some(SettleEnd::Chaos);
                } else if self.tangents == 0 && revs >= STAGNANT_STOP_REVS && self.passes == 0 && self.stagnant() {
                    // Without λ1 nothing more time can teach: the drift bound is the residual.
                    done = Some(SettleEnd::Stagnant);
                }
            }
        }
        if done.is_none() && self.windows >= self.max_windows {
            done = Some(SettleEnd::Cap);
        }
        match done {
            Some(end) => self.start_record(end),
            None => {
                self.history.push_back((w.first_rev, w.strobe));
                if self.history.len() > HISTORY_WINDOWS {
                    self.history.pop_front();
                }
            }
        }
        Fed::More
    }

    /// Whether the λ1 estimate over the record so far is unresolved (`|λ1| ≤ 3σ`) and may
    /// span another window.
    fn extend_lyap(&self) -> bool {
        let Some(rec) = &self.record else { return false };
        self.lyap_windows < self.max_lyap_windows
            && estimate(&rec.log_growth, self.tangents, self.rev_s)
                .and_then(|e| e.largest())
                .is_some_and(|(l, se)| !resolved(l, se))
    }

    fn start_record(&mut self, end: SettleEnd) {
        let mut rec = Raw::empty_record();
        rec.settle_revs = self.windows * self.window_revs;
        rec.settle_end = match (end, self.settle_tol) {
            (SettleEnd::Cap, None) => SettleEnd::Fixed,
            (end, _) => end,
        };
        self.record = Some(rec);
        self.record_left = self.record_windows;
        self.history.clear();
    }

    fn finish(&mut self) -> Raw {
        let mut rec = self.record.take().expect("recording");
        if rec.failure.is_none() {
            rec.lyapunov = estimate(&rec.log_growth, self.tangents, self.rev_s);
        }
        rec
    }
}

/// The mean of `v` and its standard error (`sd/√n`; 0 for fewer than two values).
fn mean_and_stderr(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    if v.len() < 2 {
        return (mean, 0.0);
    }
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}

/// `max(x, y half peak-to-peak, SCALE_FLOOR_M)`, m.
fn scale(x: &Extremes, y: &Extremes) -> f64 {
    let h = |e: &Extremes| e.half_peak_to_peak().filter(|v| v.is_finite()).unwrap_or(0.0);
    h(x).max(h(y)).max(SCALE_FLOOR_M)
}

/// Appends window `w` to the record `rec` (extremes merged, samples concatenated).
fn merge(rec: &mut Raw, w: Raw) {
    if rec.strobe.is_empty() {
        rec.first_rev = w.first_rev;
        rec.backend = w.backend.clone();
    }
    rec.x.merge(&w.x);
    rec.y.merge(&w.y);
    rec.max_deformation_m = rec.max_deformation_m.max(w.max_deformation_m);
    rec.strobe.extend_from_slice(&w.strobe);
    rec.record_x.extend_from_slice(&w.record_x);
    rec.record_y.extend_from_slice(&w.record_y);
    rec.log_growth.extend_from_slice(&w.log_growth);
    rec.final_state = w.final_state;
    rec.failure = rec.failure.or(w.failure);
}

/// The largest cover `k1 · k2` [`section_residual`] tries: the periods up to 8 that the motion
/// classes know (docs/model.md §8).
const MAX_COVER: u64 = 8;

/// The section parametrisations [`section_residual`] tries, simplest first: `(k1, k2, a)` with
/// `k1 · k2 ≤` [`MAX_COVER`] and `a < k2 / gcd(k1, k2)` (within a class `r mod k1` a larger
/// offset repeats a smaller one's phase steps): classes `r mod k1`, phase
/// `frac(r · (vc_order + a) / k2)`.
const PARAMETRISATIONS: [(u64, u64, u64); covers().0] = {
    let (_, padded) = covers();
    let mut table = [(0, 0, 0); covers().0];
    let mut i = 0;
    while i < table.len() {
        table[i] = padded[i];
        i += 1;
    }
    table
};

/// The number of [`PARAMETRISATIONS`] and the table, padded to 64 (a `const` array's length
/// must be known before it is filled).
const fn covers() -> (usize, [(u64, u64, u64); 64]) {
    let mut table = [(0, 0, 0); 64];
    let mut n = 0;
    let mut product = 1;
    while product <= MAX_COVER {
        let mut k2 = 1;
        while k2 <= product {
            if product % k2 == 0 {
                let k1 = product / k2;
                let offsets = k2 / crate::observe::poincare::gcd(k1 as usize, k2 as usize) as u64;
                let mut a = 0;
                while a < offsets {
                    table[n] = (k1, k2, a);
                    n += 1;
                    a += 1;
                }
            }
            k2 += 1;
        }
        product += 1;
    }
    (n, table)
}

/// Largest deviation of the section `cur` (states once per revolution from revolution
/// `cur_rev`) from the curve through the section `prev` (from revolution `prev_rev`), in m:
/// positions as they are, velocities divided by `speed_rad_s`.
///
/// A regular response is a function of the two forcing phases, the shaft's and the ball
/// pass's, on a cover of their torus where it has a subharmonic, so its section is a curve
/// parametrised by a phase `frac(r · (vc_order + a) / k2)` of revolution `r` in each class
/// `r mod k1` ([`PARAMETRISATIONS`]: `k1 = 2` is a torus around a period-2 orbit, `k2 = 2` a
/// period-doubled ball-pass modulation, whose section alternates between two branches with a
/// parity that slips every `1/(2·frac(vc_order))` revolutions; `k1 = 4, k2 = 2` a torus around
/// a period-2 orbit whose sidebands sit at `1/4 ± vc_order/2`, as at 1011 rad/s on the cubic
/// law in the hysteresis band, whose section no cover with `k1 · k2 ≤ 4` fits). Each new
/// point is compared with the cubic (4-point Lagrange) interpolation, in that phase, of the
/// previous points of its class; when the nodes' phases coincide (an integer order, or a phase-locked class) with
/// its nearest node. The result is the smallest over the parametrisations whose classes hold
/// at least 6 points.
pub fn section_residual(
    prev: &[[f64; 4]],
    prev_rev: u64,
    cur: &[[f64; 4]],
    cur_rev: u64,
    vc_order: f64,
    speed_rad_s: f64,
) -> f64 {
    residual_over(&PARAMETRISATIONS, prev, prev_rev, cur, cur_rev, vc_order, speed_rad_s)
}

/// [`section_residual`] over the parametrisations `params` only.
fn residual_over(
    params: &[(u64, u64, u64)],
    prev: &[[f64; 4]],
    prev_rev: u64,
    cur: &[[f64; 4]],
    cur_rev: u64,
    vc_order: f64,
    speed_rad_s: f64,
) -> f64 {
    let inv_w = 1.0 / speed_rad_s;
    let dev = |a: &[f64; 4], b: &[f64; 4]| {
        ((a[0] - b[0]).abs().max((a[1] - b[1]).abs())).max(((a[2] - b[2]).abs().max((a[3] - b[3]).abs())) * inv_w)
    };
    // r · vc_order split once per point into its whole part and its fraction, so that each
    // parametrisation's phase is integer arithmetic plus one division.
    let split = |rev0: u64, n: usize| -> Vec<(u64, u64, f64)> {
        (rev0..rev0 + n as u64)
            .map(|r| {
                let x = r as f64 * vc_order;
                (r, x.floor() as u64, x - x.floor())
            })
            .collect()
    };
    let (prev_at, cur_at) = (split(prev_rev, prev.len()), split(cur_rev, cur.len()));
    let mut nodes: Vec<(f64, usize)> = Vec::with_capacity(prev.len());
    let mut best = f64::INFINITY;
    for &(k, k2, a) in params {
        if (prev.len() as u64) < 6 * k {
            continue;
        }
        // frac(r · (vc + a) / k2) = ((whole + (r mod k2) · a) mod k2 + fraction) / k2: exact up
        // to the division, for r up to 2^32 revolutions.
        let phase = |&(r, whole, fraction): &(u64, u64, f64)| {
            let t = (((whole % k2) + (r % k2) * a) % k2) as f64 + fraction;
            let t = t / k2 as f64;
            if t >= 1.0 {
                t - 1.0
            } else {
                t
            }
        };
        // The first index of `class` in a run of revolutions from `rev0`.
        let first = |rev0: u64, class: u64| ((class + k - rev0 % k) % k) as usize;
        let mut worst: f64 = 0.0;
        for class in 0..k {
            // Nodes of this class sorted by phase (ties in revolution order).
            nodes.clear();
            nodes.extend((first(prev_rev, class)..prev.len()).step_by(k as usize).map(|i| (phase(&prev_at[i]), i)));
            nodes.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let n = nodes.len();
            for i in (first(cur_rev, class)..cur.len()).step_by(k as usize) {
                let (p, t) = (&cur[i], phase(&cur_at[i]));
                let pos = nodes.partition_point(|q| q.0 < t);
                // Four cyclic neighbours around t, phases unwrapped by whole turns.
                let node = |j: isize| {
                    let (q, m) = (j.div_euclid(n as isize), j.rem_euclid(n as isize) as usize);
                    (nodes[m].0 + q as f64, &prev[nodes[m].1])
                };
                let quad = [-2isize, -1, 0, 1].map(|o| node(pos as isize + o));
                let span = quad[3].0 - quad[0].0;
                let fit: [f64; 4] = if span < 1e-9 {
                    let near = quad.iter().min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs())).expect("4 nodes");
                    *near.1
                } else {
                    let mut f = [0.0; 4];
                    for (a, (ta, pa)) in quad.iter().enumerate() {
                        let mut wgt = 1.0;
                        for (b, (tb, _)) in quad.iter().enumerate() {
                            if a != b {
                                wgt *= (t - tb) / (ta - tb);
                            }
                        }
                        for c in 0..4 {
                            f[c] += wgt * pa[c];
                        }
                    }
                    f
                };
                worst = worst.max(dev(p, &fit));
                if worst >= best {
                    break;
                }
            }
            if worst >= best {
                break;
            }
        }
        best = best.min(worst);
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A smooth section `F(phase)` plus a decaying offset `a·q^r`.
    fn section(from: u64, n: usize, order: f64, a: f64, q: f64) -> Vec<[f64; 4]> {
        (0..n as u64)
            .map(|i| {
                let r = from + i;
                let t = TAU * (r as f64 * order);
                let off = a * q.powi(r as i32);
                [10e-6 * t.cos() + 2e-6 * (2.0 * t).sin() + off, 60e-6 + 4e-6 * t.sin(), 0.0, 300.0 * 1e-6 * t.cos()]
            })
            .collect()
    }

    #[test]
    fn a_settled_torus_section_matches_its_previous_window() {
        let (order, w) = (3.0789, 700.0);
        let prev = section(100, 32, order, 0.0, 1.0);
        let cur = section(132, 32, order, 0.0, 1.0);
        let r = section_residual(&prev, 100, &cur, 132, order, w);
        // Cubic interpolation of a two-harmonic curve sampled at 32 phases: ~1e-3 of its size.
        assert!(r < 2e-8, "{r}");
        // A transient offset of 1 µm decaying slowly is seen at about its window-to-window change.
        let prev = section(100, 32, order, 1e-6, 0.99);
        let cur = section(132, 32, order, 1e-6, 0.99);
        let r = section_residual(&prev, 100, &cur, 132, order, w);
        let change = 1e-6 * (0.99f64.powi(100) - 0.99f64.powi(163));
        assert!(r > 0.5 * change && r < 2.0 * change, "{r} vs {change}");
    }

    #[test]
    fn a_period_2_section_is_matched_per_class() {
        let order = 3.0789;
        let p2 = |from: u64| -> Vec<[f64; 4]> {
            (0..32u64)
                .map(|i| {
                    let r = from + i;
                    let t = TAU * r as f64 * order;
                    let side = if r % 2 == 0 { -20e-6 } else { 20e-6 };
                    [side + 1e-6 * t.cos(), 50e-6 + 1e-6 * t.sin(), 0.0, 0.0]
                })
                .collect()
        };
        let r = section_residual(&p2(0), 0, &p2(32), 32, order, 500.0);
        assert!(r < 1e-8, "{r}: 1 % of the 1 µm islands");
        // Without the classes the two islands would be interpolated into each other.
        let mixed = section_residual(&p2(0), 0, &p2(33), 33, order, 500.0);
        assert!(mixed < 1e-8, "{mixed}: the class is the revolution mod 2, not the index");
    }

    #[test]
    fn a_period_doubled_ball_pass_modulation_is_matched_on_its_cover() {
        // x alternates between two branches, a smooth function of frac(r · order / 2): the
        // parity of the alternation slips every ~6 revolutions, so classes r mod 2 do not fit.
        let order = 3.0789;
        let half = |from: u64| -> Vec<[f64; 4]> {
            (0..32u64)
                .map(|i| {
                    let psi = TAU * ((from + i) as f64 * order / 2.0);
                    [20e-6 * psi.cos() + 1e-6 * (2.0 * psi).sin(), 50e-6 + 3e-6 * psi.sin(), 0.0, 0.0]
                })
                .collect()
        };
        let r = section_residual(&half(100), 100, &half(132), 132, order, 500.0);
        assert!(r < 2e-8, "{r}: 1e-3 of the 20 µm branches");
        // Classes r mod k with the phase frac(r · order) alone see the branches swap.
        let plain: Vec<_> = PARAMETRISATIONS.iter().copied().filter(|p| p.1 == 1).collect();
        let classes = residual_over(&plain, &half(100), 100, &half(132), 132, order, 500.0);
        assert!(classes > 1e-6, "{classes}");
    }

    #[test]
    fn a_torus_on_the_eightfold_cover_is_one_curve() {
        // Cubic law, 1011 rad/s, 2δ0 = 29.59 µm (the settle bench's grid): a torus around a
        // period-2 orbit with sidebands at 1/4 ± vc_order/2. 2048 revolutions of its section
        // are a curve only on the k1 = 4, k2 = 2 cover: the next 64 lie on it to 2.5e-5 of the
        // amplitude, and 6e-3 off it on the best cover with k1 · k2 ≤ 4.
        let spec = crate::spec::parse(
            "name = \"cover\"\n[laws]\nenabled = [\"cubic\"]\n[axes]\nspeed_rad_s = 1011.111111111111\n\
             clearance_um = 29.591836734693878\n[output]\ndir = \"unused\"\n",
            "cover",
        )
        .expect("spec");
        let job = &super::super::plan(&spec)[0].jobs[0];
        let w = job.point.speed_rad_s;
        let mut t = crate::integrate::Trajectory::new(&job.system, w, job.steps_per_rev, job.start_state());
        t.run(1344, |_| {}).expect("transient");
        let mut s = Vec::new();
        t.run(2048 + 64, |v| {
            if v.step == 0 {
                s.push(*v.state)
            }
        })
        .expect("record");
        let amp =
            0.5 * (s.iter().map(|p| p[1]).fold(f64::MIN, f64::max) - s.iter().map(|p| p[1]).fold(f64::MAX, f64::min));
        let vc = job.system.bearing.vc_order();
        let (nodes, next) = s.split_at(2048);
        let all = section_residual(nodes, 1344, next, 1344 + 2048, vc, w) / amp;
        let small: Vec<_> = PARAMETRISATIONS.iter().copied().filter(|p| p.0 * p.1 <= 4).collect();
        let coarse = residual_over(&small, nodes, 1344, next, 1344 + 2048, vc, w) / amp;
        assert!(all < 1e-4 && coarse > 1e-3, "{all:e} on every cover, {coarse:e} on k1 · k2 ≤ 4");
    }

    #[test]
    fn the_covers_are_distinct_and_simplest_first() {
        let products: Vec<u64> = PARAMETRISATIONS.iter().map(|p| p.0 * p.1).collect();
        assert!(products.windows(2).all(|w| w[0] <= w[1]) && products.last() == Some(&MAX_COVER));
        // Two offsets of one (k1, k2) are the same parametrisation when k2 divides k1 · (a − a').
        for (i, p) in PARAMETRISATIONS.iter().enumerate() {
            for q in &PARAMETRISATIONS[..i] {
                assert!(!(p.0 == q.0 && p.1 == q.1 && (p.0 * p.2.abs_diff(q.2)) % p.1 == 0), "{p:?} repeats {q:?}");
            }
        }
        assert_eq!(PARAMETRISATIONS.len(), 52);
    }

    #[test]
    fn an_integer_order_compares_with_the_nearest_node() {
        let p1: Vec<[f64; 4]> = (0..32).map(|_| [1e-6, 2e-6, 0.0, 0.0]).collect();
        assert_eq!(section_residual(&p1, 0, &p1, 32, 8.0, 100.0), 0.0);
    }
}
