//! The sweep engine: plans lanes of rotor instances from a spec, hands them to a backend
//! (CPU or GPU) and turns what comes back into steady-state observables per point.

pub mod cpu;
pub mod gpu;
pub mod simd;

use crate::error::InputError;
use crate::integrate::min_steps_per_rev;
use crate::model::System;
use crate::observe::{Extremes, LabelRule, Motion, SpectrumAnalyzer, SteadyState};
use crate::spec::{Direction, Point, Spec};
use rayon::prelude::*;

/// One point of a lane, ready to integrate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Job {
    pub point: Point,
    pub system: System,
    /// RK4 steps per revolution at this point (floor applied, a multiple of the record rate).
    pub steps_per_rev: u32,
}

/// A sequence of points integrated one after another from one state: a continuation branch,
/// or a single independent point.
#[derive(Debug, Clone, PartialEq)]
pub struct Lane {
    pub direction: Direction,
    pub jobs: Vec<Job>,
}

/// Revolution counts of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Schedule {
    /// Revolutions before the first recording of a lane (and after a restart).
    pub transient_revs: u32,
    /// Revolutions before recording at every later point of a lane.
    pub settle_revs: u32,
    /// Revolutions recorded.
    pub record_revs: u32,
    /// Samples per revolution kept in the decimated record.
    pub record_samples_per_rev: u32,
}

/// What a backend measured at one point (lengths in m): the raw material of the observables.
#[derive(Debug, Clone, PartialEq)]
pub struct Raw {
    pub x: Extremes,
    pub y: Extremes,
    /// Largest ball deformation seen at step starts, m (0: never in contact).
    pub max_deformation_m: f64,
    /// State `[x, y, vx, vy]` (m, m/s) at the start of every recorded revolution.
    pub strobe: Vec<[f64; 4]>,
    /// `x`, `y` in m at `record_samples_per_rev` evenly spaced steps of every recorded revolution.
    pub record_x: Vec<f64>,
    pub record_y: Vec<f64>,
    /// State at the end of the point's run (m, m/s).
    pub final_state: [f64; 4],
    /// Why the point failed, if it did (its observables are then empty).
    pub failure: Option<FailureKind>,
    /// Which backend integrated it (e.g. `cpu`, `gpu:llvmpipe:f32`).
    pub backend: String,
}

impl Raw {
    /// Nothing measured yet, with room for the records of schedule `s`.
    pub fn empty(s: &Schedule, backend: &str) -> Self {
        let samples = (s.record_revs * s.record_samples_per_rev) as usize;
        Raw {
            x: Extremes::new(),
            y: Extremes::new(),
            max_deformation_m: 0.0,
            strobe: Vec::with_capacity(s.record_revs as usize),
            record_x: Vec::with_capacity(samples),
            record_y: Vec::with_capacity(samples),
            final_state: [0.0; 4],
            failure: None,
            backend: backend.into(),
        }
    }
}

/// How a point failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FailureKind {
    NonFinite,
    Diverged,
}

impl FailureKind {
    pub fn status(&self) -> &'static str {
        match self {
            FailureKind::NonFinite => "nan",
            FailureKind::Diverged => "diverged",
        }
    }
}

/// A backend integrates lanes and reports one [`Raw`] per job, in lane order.
pub trait Backend: Sync {
    /// Words for the manifest and the console: kind, adapter, precision.
    fn describe(&self) -> String;
    /// Integrates every lane; `progress(n)` is called as `n` more points finish.
    fn run(
        &self,
        lanes: &[Lane],
        schedule: &Schedule,
        progress: &(dyn Fn(u64) + Sync),
    ) -> anyhow::Result<Vec<Vec<Raw>>>;
}

/// Steps per revolution at a point: at least `requested` and the stability floor, rounded up
/// to a multiple of `record_samples_per_rev`.
pub fn resolve_steps_per_rev(system: &System, speed_rad_s: f64, requested: u32, record_samples_per_rev: u32) -> u32 {
    let n = requested.max(min_steps_per_rev(system, speed_rad_s)).min(MAX_STEPS_PER_REV + 1);
    n.div_ceil(record_samples_per_rev).saturating_mul(record_samples_per_rev)
}

/// Most RK4 steps per revolution a point may need (the spec's `steps_per_rev` limit).
pub const MAX_STEPS_PER_REV: u32 = 1 << 20;

/// The error for a speed whose stability floor exceeds [`MAX_STEPS_PER_REV`] steps per
/// revolution (a speed far below the natural frequencies), under the key `key`.
pub fn too_slow(key: &str, speed_rad_s: f64) -> InputError {
    InputError::new(
        key,
        speed_rad_s,
        format!(
            "is too slow for this rotor: a stable step needs more than {MAX_STEPS_PER_REV} steps per revolution \
             (the step is held below 1/32 of the fastest linearised period); raise the lowest speed"
        ),
    )
}

/// Rejects a plan with a point that is [`too_slow`].
pub fn validate_plan(lanes: &[Lane]) -> Result<(), InputError> {
    match lanes.iter().flat_map(|l| &l.jobs).find(|j| j.steps_per_rev > MAX_STEPS_PER_REV) {
        Some(j) => Err(too_slow("axes.speed_rad_s", j.point.speed_rad_s)),
        None => Ok(()),
    }
}

/// The lanes of a spec, for every continuation direction (run-down reverses the speeds).
pub fn plan(spec: &Spec) -> Vec<Lane> {
    let it = &spec.integration;
    let base: Vec<Vec<Job>> = spec
        .lanes()
        .into_par_iter()
        .map(|points| {
            points
                .into_iter()
                .map(|point| {
                    let system = spec.system(&point);
                    let steps_per_rev =
                        resolve_steps_per_rev(&system, point.speed_rad_s, it.steps_per_rev, it.record_samples_per_rev);
                    Job { point, system, steps_per_rev }
                })
                .collect()
        })
        .collect();
    let mut lanes = Vec::with_capacity(base.len() * spec.directions.len());
    for &direction in &spec.directions {
        for jobs in &base {
            let mut jobs = jobs.clone();
            if direction == Direction::Down {
                jobs.reverse();
            }
            lanes.push(Lane { direction, jobs });
        }
    }
    lanes
}

/// The schedule of a spec.
pub fn schedule(spec: &Spec) -> Schedule {
    let it = &spec.integration;
    Schedule {
        transient_revs: it.transient_revs,
        settle_revs: it.settle_revs,
        record_revs: it.record_revs,
        record_samples_per_rev: it.record_samples_per_rev,
    }
}

/// RK4 steps one lane takes: transient, then settle at every later point, and recording.
pub fn lane_steps(lane: &Lane, s: &Schedule) -> u64 {
    lane.jobs
        .iter()
        .enumerate()
        .map(|(i, j)| {
            let pre = if i == 0 { s.transient_revs } else { s.settle_revs };
            (pre + s.record_revs) as u64 * j.steps_per_rev as u64
        })
        .sum()
}

/// Total RK4 steps (per instance, summed over instances) a plan will take.
pub fn total_steps(lanes: &[Lane], s: &Schedule) -> u64 {
    lanes.iter().map(|l| lane_steps(l, s)).sum()
}

/// A one-sided amplitude spectrum: `(order, amplitude m)` per bin, DC excluded.
pub type OneSided = Vec<(f64, f64)>;

/// The observables of one point, ready to write.
#[derive(Debug, Clone, PartialEq)]
pub struct PointResult {
    pub job: Job,
    pub direction: Direction,
    /// `None` when the point failed.
    pub steady: Option<SteadyState>,
    pub failure: Option<FailureKind>,
    pub max_deformation_m: f64,
    /// Whether the deformation left the law's declared validity range.
    pub validity_exceeded: bool,
    pub strobe: Vec<[f64; 4]>,
    /// One-sided spectra of x and y, when asked for.
    pub spectra: Option<(OneSided, OneSided)>,
    pub backend: String,
}

impl PointResult {
    /// `ok`, `nan` or `diverged`.
    pub fn status(&self) -> &'static str {
        self.failure.map_or("ok", |f| f.status())
    }

    /// The motion label, `failed` for a failed point.
    pub fn motion(&self) -> Option<Motion> {
        self.steady.map(|s| s.motion)
    }
}

/// Turns the raw measurements of every lane into point results (in parallel).
pub fn summarize(
    lanes: &[Lane],
    raws: Vec<Vec<Raw>>,
    s: &Schedule,
    keep_spectra: bool,
) -> anyhow::Result<Vec<PointResult>> {
    let pairs: Vec<(&Lane, &Job, Raw)> = lanes
        .iter()
        .zip(raws)
        .flat_map(|(lane, raws)| lane.jobs.iter().zip(raws).map(move |(job, raw)| (lane, job, raw)))
        .collect();
    let rule = LabelRule::default();
    pairs
        .into_par_iter()
        .map_init(
            || SpectrumAnalyzer::new(s.record_samples_per_rev as usize, s.record_revs as usize),
            |analyzer, (lane, job, raw)| {
                let analyzer = analyzer.as_mut().map_err(|e| anyhow::anyhow!("spectrum setup: {e}"))?;
                let vc = job.system.bearing.vc_order();
                let steady = match raw.failure {
                    Some(_) => None,
                    None => {
                        let strobe: Vec<(f64, f64)> = raw.strobe.iter().map(|s| (s[0], s[1])).collect();
                        Some(SteadyState::compute(
                            analyzer,
                            vc,
                            (&raw.x, &raw.record_x),
                            (&raw.y, &raw.record_y),
                            &strobe,
                            None, // λ1: to be wired by the engine
                            true, // settled: to be wired by the engine
                            &rule,
                        )?)
                    }
                };
                let spectra = match (keep_spectra, raw.failure) {
                    (true, None) => {
                        let sx = analyzer.analyze(&raw.record_x)?.one_sided().collect();
                        let sy = analyzer.analyze(&raw.record_y)?.one_sided().collect();
                        Some((sx, sy))
                    }
                    _ => None,
                };
                Ok(PointResult {
                    job: *job,
                    direction: lane.direction,
                    steady,
                    failure: raw.failure,
                    max_deformation_m: raw.max_deformation_m,
                    validity_exceeded: raw.max_deformation_m > job.system.law.validity_limit_m(),
                    strobe: raw.strobe,
                    spectra,
                    backend: raw.backend,
                })
            },
        )
        .collect()
}
