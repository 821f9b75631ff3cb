//! Jumps of frequency–amplitude curves: where a run-up or run-down curve jumps between two
//! consecutive speeds, and the hysteresis band where the two directions disagree.
//!
//! A curve is the points of one (law, clearance, eccentricity, mass) and direction, in the
//! order the speeds were visited. Its amplitude at a point is the larger half peak-to-peak of
//! x and y. The rule, with the defaults of [`JumpRule::default`]:
//! - **Jump**: consecutive points of a curve whose amplitudes differ by a factor of at least
//!   `ratio` (2) and by at least `min_fraction` (10 %) of the curve's largest amplitude (so a
//!   tiny amplitude doubling far from resonance is not a jump). A failed point breaks the curve.
//! - **Hysteresis band** (with both directions): the speeds where the run-up and run-down
//!   amplitudes differ by more than `band_rel_diff` (25 %) of the larger, from the lowest to the
//!   highest such speed; its edges are known to the speed grid's step. Only speeds where both
//!   points reached a steady state count: an `unsettled` point has no amplitude to compare
//!   (right after a jump a point may still be on its way, and be stopped so).
//! - **Refinement** (`jump_tol_rad_s`): the grid says a curve jumps between two speeds, but
//!   a coarse speed step can itself knock a response off a branch whose basin shrinks
//!   towards its fold (on the paper's rotor a 50 rad/s step leaves the run-up branch 30 rad/s
//!   and more before its end). So a refinement level walks a short continuation lane per jump,
//!   in the curve's direction, from a state on the branch before the jump, in steps of
//!   1/[`REFINE_SECTIONS`] of the last one through twice the last bracket; the first speed
//!   whose amplitude is nearer (in log) the amplitude after the jump than the one before is
//!   the new far edge, the speed before it the near edge and its state the next seed; a lane
//!   that never jumps walks on at the same step. All jumps of a run go as one batch on the
//!   sweep's backend; levels repeat until the step that found the jump is within the
//!   tolerance (at most [`MAX_REFINE_POINTS`] points a jump). The edges are then the end of
//!   the branch for a quasi-static sweep at that speed step. The seed is the recorded
//!   once-per-revolution state whose ball-pass phase is nearest 0, the phase a lane starts
//!   with (the shaft's is 0 at every revolution), so the restart sees the forcing it had to
//!   within 1/(2·record revolutions) of a ball pass. A failed point stops its jump's
//!   refinement. The hysteresis band's edges are the jumps of the two directions, so they
//!   are known to the same tolerance from the refined jumps.
//!
//! Amplitudes are in m as the engine measures them (the CSV writer converts).

use crate::engine::PointResult;
use crate::observe::Motion;
use crate::spec::{Direction, Point, Start};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What the rule needs of one point: its parameters, direction, row and amplitude. Small, so
/// a sweep keeps one per continuation point while its rows stream to disk.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurvePoint {
    pub point: Point,
    pub direction: Direction,
    /// The point's `point_id` (row of `points.csv`).
    pub point_id: usize,
    /// The larger half peak-to-peak of x and y, m; `None` for a failed point.
    pub amplitude_m: Option<f64>,
    /// Whether the point reached a steady state (its motion is not `unsettled`).
    pub steady: bool,
}

impl CurvePoint {
    /// The curve point of result `r`, row `point_id`.
    pub fn of(r: &PointResult, point_id: usize) -> Self {
        let amplitude_m = r.steady.as_ref().and_then(|s| Some(s.x.half_peak_to_peak?.max(s.y.half_peak_to_peak?)));
        let steady = r.steady.as_ref().is_some_and(|s| s.motion != Motion::Unsettled);
        CurvePoint { point: r.job.point, direction: r.direction, point_id, amplitude_m, steady }
    }
}

/// Tolerances of the jump rule (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JumpRule {
    /// Smallest amplitude ratio between consecutive points that is a jump.
    pub ratio: f64,
    /// Smallest amplitude change, as a fraction of the curve's largest amplitude.
    pub min_fraction: f64,
    /// Relative difference of up and down amplitudes inside the hysteresis band.
    pub band_rel_diff: f64,
}

impl Default for JumpRule {
    fn default() -> Self {
        JumpRule { ratio: 2.0, min_fraction: 0.1, band_rel_diff: 0.25 }
    }
}

/// One jump of one curve.
#[derive(Debug, Clone, PartialEq)]
pub struct Jump {
    /// The point before the jump (its law and parameters).
    pub before: CurvePoint,
    /// The point after the jump.
    pub after: CurvePoint,
    pub direction: Direction,
    /// Speeds before and after the jump, rad/s.
    pub speed_before_rad_s: f64,
    pub speed_after_rad_s: f64,
    /// Amplitudes (larger half peak-to-peak of x and y) before and after, m.
    pub amplitude_before_m: f64,
    pub amplitude_after_m: f64,
    /// The curve's hysteresis band `(from, to)` in rad/s, when both directions were run and
    /// they disagree somewhere.
    pub band_rad_s: Option<(f64, f64)>,
}

/// The curve a point belongs to: law, clearance, eccentricity and mass (as bits, for ordering).
type CurveKey = (usize, u64, u64, u64);

fn curve_key(p: &Point) -> CurveKey {
    (p.law_index, p.clearance_um.to_bits(), p.eccentricity_um.to_bits(), p.mass_kg.to_bits())
}

/// Whether two points lie on one curve (the same law, clearance, eccentricity and mass).
pub fn same_curve(a: &Point, b: &Point) -> bool {
    curve_key(a) == curve_key(b)
}

impl JumpRule {
    /// The jumps of every continuation curve among `points`, each curve's points in the order
    /// they were integrated (independent points have none).
    pub fn detect(&self, results: &[CurvePoint]) -> Vec<Jump> {
        let mut curves: BTreeMap<(CurveKey, u8), Vec<usize>> = BTreeMap::new();
        for (i, r) in results.iter().enumerate() {
            let d = match r.direction {
                Direction::None => continue,
                Direction::Up => 0,
                Direction::Down => 1,
            };
            curves.entry((curve_key(&r.point), d)).or_default().push(i);
        }
        let mut jumps = Vec::new();
        for ((key, d), idx) in &curves {
            let band = curves.get(&(*key, 1 - d)).and_then(|other| self.band(results, idx, other));
            let amps: Vec<Option<f64>> = idx.iter().map(|&i| results[i].amplitude_m).collect();
            let largest = amps.iter().flatten().copied().fold(0.0, f64::max);
            for (w, pair) in idx.windows(2).enumerate() {
                let (Some(a), Some(b)) = (amps[w], amps[w + 1]) else { continue };
                let (lo, hi) = (a.min(b), a.max(b));
                if hi >= self.ratio * lo && hi - lo >= self.min_fraction * largest && hi > 0.0 {
                    let (r0, r1) = (results[pair[0]], results[pair[1]]);
                    jumps.push(Jump {
                        before: r0,
                        after: r1,
                        direction: r0.direction,
                        speed_before_rad_s: r0.point.speed_rad_s,
                        speed_after_rad_s: r1.point.speed_rad_s,
                        amplitude_before_m: a,
                        amplitude_after_m: b,
                        band_rad_s: band,
                    });
                }
            }
        }
        jumps
    }

    /// The hysteresis band of a curve from its points `a` and the other direction's `b`.
    fn band(&self, results: &[CurvePoint], a: &[usize], b: &[usize]) -> Option<(f64, f64)> {
        let mut disagree = a.iter().filter_map(|&i| {
            let w = results[i].point.speed_rad_s;
            let j = b.iter().copied().find(|&j| results[j].point.speed_rad_s == w)?;
            if !(results[i].steady && results[j].steady) {
                return None;
            }
            let (x, y) = (results[i].amplitude_m?, results[j].amplitude_m?);
            ((x - y).abs() > self.band_rel_diff * x.max(y)).then_some(w)
        });
        let first = disagree.next()?;
        Some(disagree.fold((first, first), |(lo, hi), w| (lo.min(w), hi.max(w))))
    }
}

pub use crate::format::{JUMPS_COLUMNS, JUMPS_CSV};

/// The rows of `jumps.csv` for `jumps` (with their refined `edges`, if refined), laws named
/// by `law_names[law_index]`.
pub fn rows(jumps: &[Jump], edges: Option<&[Edge]>, law_names: &[&str]) -> Vec<Vec<String>> {
    use crate::output::num;
    jumps
        .iter()
        .enumerate()
        .map(|(i, j)| {
            let p = &j.before.point;
            let (from, to) = j.band_rad_s.map_or((String::new(), String::new()), |(a, b)| (num(a), num(b)));
            let e = edges.map_or_else(|| Edge::grid(j), |e| e[i]);
            vec![
                law_names.get(p.law_index).copied().unwrap_or("?").to_string(),
                num(p.clearance_um),
                num(p.eccentricity_um),
                num(p.mass_kg),
                j.direction.name().to_string(),
                j.before.point_id.to_string(),
                j.after.point_id.to_string(),
                num(j.speed_before_rad_s),
                num(j.speed_after_rad_s),
                num(j.amplitude_before_m * 1e6),
                num(j.amplitude_after_m * 1e6),
                from,
                to,
                num(e.before_rad_s),
                e.after_rad_s.map_or(String::new(), num),
                e.points.to_string(),
            ]
        })
        .collect()
}

/// The curve points of a `points.csv` (continuation rows only), laws indexed as in
/// `law_names`: the table is the one record every chunk, resumed or not, has written. It is
/// read by `plot`'s reader of the table, so the two cannot disagree about it.
pub fn curve_points(points_csv: &Path, law_names: &[&str]) -> anyhow::Result<Vec<CurvePoint>> {
    let mut out = Vec::new();
    for r in crate::plot::load_points(points_csv)? {
        let direction = match Direction::from_name(&r.direction) {
            Some(d @ (Direction::Up | Direction::Down)) => d,
            _ => continue,
        };
        let bad = || anyhow::anyhow!("{}: a malformed row (point_id {:?})", points_csv.display(), r.point_id);
        let law_index = law_names.iter().position(|n| *n == r.law).ok_or_else(bad)?;
        let [speed_rad_s, clearance_um, eccentricity_um, mass_kg] = r.p;
        let point = Point { law_index, speed_rad_s, clearance_um, eccentricity_um, mass_kg, start: Start::Equilibrium };
        let amplitude_m = match (r.x_amp, r.y_amp) {
            (Some(x), Some(y)) => Some(x.max(y) * 1e-6),
            _ => None,
        };
        let point_id = r.point_id.parse().map_err(|_| bad())?;
        let steady = r.motion.parse::<Motion>().is_ok_and(|m| m != Motion::Unsettled);
        out.push(CurvePoint { point, direction, point_id, amplitude_m, steady });
    }
    Ok(out)
}

/// The jumps of the continuation curves in `dir/points.csv` (laws named by `law_names`).
pub fn detect_in(dir: &Path, law_names: &[&str]) -> anyhow::Result<Vec<Jump>> {
    let points = curve_points(&dir.join(crate::format::POINTS_CSV), law_names)?;
    Ok(JumpRule::default().detect(&points))
}

/// Writes `dir/jumps.csv` for `jumps` (refined to `edges`, if given); returns its path.
pub fn write(dir: &Path, jumps: &[Jump], edges: Option<&[Edge]>, law_names: &[&str]) -> anyhow::Result<PathBuf> {
    let path = dir.join(JUMPS_CSV);
    crate::output::write_atomic(&path, |w| {
        let mut c = csv::Writer::from_writer(w);
        c.write_record(JUMPS_COLUMNS)?;
        for row in rows(jumps, edges, law_names) {
            c.write_record(&row)?;
        }
        c.flush()?;
        Ok(())
    })?;
    Ok(path)
}

/// Sections a refinement level cuts its step into (module docs).
pub const REFINE_SECTIONS: u32 = 8;

/// Most points one jump's refinement integrates (module docs).
pub const MAX_REFINE_POINTS: u32 = 256;

/// Where one jump happens after refinement (module docs), rad/s: the last speed still on the
/// branch before the jump and the first one after it, reached in steps within the tolerance.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Edge {
    pub before_rad_s: f64,
    /// `None`: no jump within [`MAX_REFINE_POINTS`] (the branch goes on past `before_rad_s`).
    pub after_rad_s: Option<f64>,
    /// Extra points integrated to find it.
    pub points: u32,
    /// Whether the edges are within the tolerance (a failed point, or the point cap, stops
    /// the refinement short of it).
    pub complete: bool,
}

impl Edge {
    /// The edges the speed grid gives `j` (nothing refined).
    pub fn grid(j: &Jump) -> Self {
        Edge { before_rad_s: j.speed_before_rad_s, after_rad_s: Some(j.speed_after_rad_s), points: 0, complete: false }
    }
}

/// One short continuation lane of a refinement level: from `seed` (a state on the branch
/// before the jump, m and m/s, at a revolution whose forcing phases are those of a lane's
/// start) through `speeds_rad_s` in order, at the parameters of `template`.
#[derive(Debug, Clone, PartialEq)]
pub struct Probe {
    pub template: Point,
    pub direction: Direction,
    pub seed: [f64; 4],
    pub speeds_rad_s: Vec<f64>,
}

/// What a probe found at one of its speeds: the amplitude (m; `None`: failed) and the state to
/// continue from (`None`: failed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Probed {
    pub amplitude_m: Option<f64>,
    pub seed: Option<[f64; 4]>,
}

/// Refines every jump of `jumps` until it is known to `tol_rad_s` (module docs): `seeds[i]` is
/// the state on the branch before jump `i` (at its speed before), and `probe` integrates one
/// level's lanes (one batch on the sweep's backend). A jump without a seed keeps its grid
/// speeds (`complete = false`).
pub fn refine(
    jumps: &[Jump],
    seeds: &[Option<[f64; 4]>],
    tol_rad_s: f64,
    mut probe: impl FnMut(&[Probe]) -> anyhow::Result<Vec<Vec<Probed>>>,
) -> anyhow::Result<Vec<Edge>> {
    /// A jump still being refined: its seed (at `Edge::before_rad_s`) and signed step, rad/s.
    struct Open {
        jump: usize,
        seed: [f64; 4],
        step: f64,
    }
    let within = |step: f64| step.abs() <= tol_rad_s * (1.0 + 1e-12);
    let mut edges: Vec<Edge> = jumps
        .iter()
        .map(|j| Edge { complete: within(j.speed_after_rad_s - j.speed_before_rad_s), ..Edge::grid(j) })
        .collect();
    let mut open: Vec<Open> = seeds
        .iter()
        .enumerate()
        .filter_map(|(i, s)| {
            let j = &jumps[i];
            let step = (j.speed_after_rad_s - j.speed_before_rad_s) / REFINE_SECTIONS as f64;
            Some(Open { jump: i, seed: (*s)?, step })
        })
        .filter(|o| !edges[o.jump].complete)
        .collect();
    while !open.is_empty() {
        // Each level walks twice the last bracket in its new step: a branch that a coarse step
        // fell off may go on under finer steps.
        let probes: Vec<Probe> = open
            .iter()
            .map(|o| {
                let (j, from) = (&jumps[o.jump], edges[o.jump].before_rad_s);
                Probe {
                    template: j.before.point,
                    direction: j.direction,
                    seed: o.seed,
                    speeds_rad_s: (1..=2 * REFINE_SECTIONS).map(|k| from + k as f64 * o.step).collect(),
                }
            })
            .collect();
        let found = probe(&probes)?;
        let mut next = Vec::new();
        for ((mut o, p), got) in open.into_iter().zip(&probes).zip(found) {
            let j = &jumps[o.jump];
            let e = &mut edges[o.jump];
            e.points += got.len() as u32;
            // Which branch a probe point is on: the nearer of the two amplitudes, in log.
            let (lb, la) = (j.amplitude_before_m.ln(), j.amplitude_after_m.ln());
            let (mut failed, mut after) = (false, None);
            for (&speed, g) in p.speeds_rad_s.iter().zip(&got) {
                let (Some(a), Some(seed)) = (g.amplitude_m, g.seed) else {
                    failed = true;
                    break;
                };
                if (a.ln() - la).abs() < (a.ln() - lb).abs() {
                    after = Some(speed);
                    break;
                }
                e.before_rad_s = speed;
                o.seed = seed;
            }
            e.after_rad_s = after;
            match after {
                Some(_) if within(o.step) => e.complete = true,
                Some(_) => o.step /= REFINE_SECTIONS as f64,
                None => {}
            }
            if !failed && !e.complete && e.points < MAX_REFINE_POINTS {
                next.push(o);
            }
        }
        open = next;
    }
    Ok(edges)
}

/// The manifest's note on a refinement to `tol_rad_s` that gave `edges` (a warning is printed
/// when some stopped short of it).
pub fn refinement_note(edges: &[Edge], tol_rad_s: f64) -> String {
    let points: u32 = edges.iter().map(|e| e.points).sum();
    let mut note = format!(
        "{} jumps refined to jump_tol_rad_s = {tol_rad_s} with {points} extra points (jumps.csv edge_*)",
        edges.len()
    );
    let open = edges.iter().filter(|e| !e.complete).count();
    if open > 0 {
        note.push_str(&format!(
            "; {open} stopped short of it (a failed point, or no jump within {MAX_REFINE_POINTS} points)"
        ));
        eprintln!("warning: {note}");
    }
    note
}

/// The seed a refinement lane starts from (module docs): the recorded once-per-revolution state
/// of `r` whose ball-pass phase is nearest a lane's start (phase 0); `None` for a failed point.
pub fn seed_of(r: &PointResult) -> Option<[f64; 4]> {
    if r.failure.is_some() {
        return None;
    }
    let vc_order = r.job.system.bearing.vc_order();
    let off = |i: usize| {
        let f = ((r.strobe_first_rev + i as u64) as f64 * vc_order).rem_euclid(1.0);
        f.min(1.0 - f)
    };
    (0..r.strobe.len()).min_by(|&a, &b| off(a).total_cmp(&off(b))).map(|i| r.strobe[i])
}
