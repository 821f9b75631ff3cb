//! The sweep engine: plans lanes of rotor instances from a spec, hands them to a backend
//! (CPU or GPU) and turns what comes back into steady-state observables per point.

pub mod check;
pub mod cpu;
pub mod gpu;
pub mod select;
pub mod settle;
pub mod simd;

use crate::error::InputError;
/// The step limit lives with the step floor in the integrator; named here too for the engine's users.
pub use crate::integrate::MAX_STEPS_PER_REV;
use crate::integrate::{min_steps_per_rev, step_floor, FloorReason, StepFloor};
use crate::lyapunov::{Estimate, LyapunovMode};
use crate::model::contact::BallContacts;
use crate::model::System;
use crate::observe::{Extremes, LabelRule, Motion, SpectrumAnalyzer, SteadyState};
use crate::spec::{Direction, Mode, Point, Spec, Spectra, Start};
use crate::statics::equilibrium;
use rayon::prelude::*;
pub use settle::SettleEnd;

/// One point of a lane, ready to integrate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Job {
    pub point: Point,
    pub system: System,
    /// RK4 steps per revolution at this point (floor applied, a multiple of the record rate).
    pub steps_per_rev: u32,
}

impl Job {
    /// The state `[x, y, vx, vy]` (m, m/s) a lane starts from, on every backend: the job's
    /// [`Start`] (by default the static equilibrium at cage angle 0, at rest). A continuation lane
    /// and a restart after a failure start from the equilibrium (continuation jobs have no other).
    pub fn start_state(&self) -> [f64; 4] {
        let equilibrium = || match equilibrium(&self.system, 0.0) {
            Ok(eq) => [eq.x_m, eq.y_m, 0.0, 0.0],
            // No equilibrium (cannot happen for a validated system): start centred.
            Err(_) => [0.0; 4],
        };
        match self.point.start {
            Start::Equilibrium => equilibrium(),
            Start::Orbit { radius_um } => {
                let [x, y, _, _] = equilibrium();
                let r = radius_um * 1e-6;
                [x + r, y, 0.0, r * self.point.speed_rad_s]
            }
            Start::State { x_um, y_um, vx_mm_s, vy_mm_s } => [x_um * 1e-6, y_um * 1e-6, vx_mm_s * 1e-3, vy_mm_s * 1e-3],
            Start::Grid { x_um, y_um, .. } => [x_um * 1e-6, y_um * 1e-6, 0.0, 0.0],
            Start::Torus => crate::hb::torus_start(&self.system, self.point.speed_rad_s).unwrap_or_else(equilibrium),
        }
    }
}

/// A sequence of points integrated one after another from one state: a continuation branch,
/// or a single independent point.
#[derive(Debug, Clone, PartialEq)]
pub struct Lane {
    pub direction: Direction,
    pub jobs: Vec<Job>,
}

/// Revolution counts and settle rule of a run (the rule: [`settle`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Schedule {
    /// Fewest revolutions before the first recording of a lane (and after a restart).
    pub transient_revs: u32,
    /// Fewest revolutions before recording at every later point of a lane.
    pub settle_revs: u32,
    /// Most revolutions before recording at any point; a point not settled by then is flagged.
    pub max_transient_revs: u32,
    /// Revolutions per settle window (divides `record_revs`).
    pub window_revs: u32,
    /// Settle tolerance, relative to the window's half peak-to-peak; `None`: fixed transients
    /// (exactly the minimum, never judged).
    pub settle_tol: Option<f64>,
    /// Revolutions recorded.
    pub record_revs: u32,
    /// Most revolutions the λ1 estimate spans: the record, extended window by window while λ1
    /// is unresolved (detected settling with λ1 only; else the record alone).
    pub max_lyapunov_revs: u32,
    /// Samples per revolution kept in the decimated record.
    pub record_samples_per_rev: u32,
    /// Lyapunov exponents computed.
    pub lyapunov: LyapunovMode,
}

impl Schedule {
    /// A schedule with the spec's defaults for everything but the revolution counts given.
    pub fn new(transient_revs: u32, settle_revs: u32, record_revs: u32, record_samples_per_rev: u32) -> Self {
        Schedule {
            transient_revs,
            settle_revs,
            max_transient_revs: transient_revs.max(settle_revs).max(crate::spec::DEFAULT_MAX_TRANSIENT_REVS),
            window_revs: crate::spec::default_window_revs(record_revs),
            settle_tol: Some(crate::spec::DEFAULT_SETTLE_TOL),
            record_revs,
            max_lyapunov_revs: record_revs.max(crate::spec::DEFAULT_MAX_LYAPUNOV_REVS),
            record_samples_per_rev,
            lyapunov: LyapunovMode::Largest,
        }
    }

    /// Windows of the record.
    pub fn record_windows(&self) -> u32 {
        (self.record_revs / self.window_revs.max(1)).max(1)
    }

    /// Most windows the λ1 estimate spans: the record, or the extension's cap when it applies
    /// (detected settling with λ1).
    pub fn max_lyapunov_windows(&self) -> u32 {
        match (self.settle_tol, self.lyapunov.vectors()) {
            (Some(_), 1..) => (self.max_lyapunov_revs / self.window_revs.max(1)).max(self.record_windows()),
            _ => self.record_windows(),
        }
    }

    /// Fixed transients: exactly `transient_revs` (or `settle_revs`) revolutions, in whole
    /// windows, then the record; `settled` is then never claimed.
    pub fn fixed(self) -> Self {
        Schedule { settle_tol: None, ..self }
    }
}

/// What a backend measured over one window of a point (lengths in m), and, once a
/// [`settle::Settler`] has gathered them, over the point's record: the raw material of the
/// observables.
#[derive(Debug, Clone, PartialEq)]
pub struct Raw {
    pub x: Extremes,
    pub y: Extremes,
    /// Largest ball deformation seen at step starts, m (0: never in contact).
    pub max_deformation_m: f64,
    /// Revolution (counted from the lane's start) of the first strobe point.
    pub first_rev: u64,
    /// State `[x, y, vx, vy]` (m, m/s) at the start of every revolution.
    pub strobe: Vec<[f64; 4]>,
    /// `x`, `y` in m at `record_samples_per_rev` evenly spaced steps of every revolution
    /// (record windows only).
    pub record_x: Vec<f64>,
    pub record_y: Vec<f64>,
    /// `ln` growth of each tangent vector over every revolution (revolution-major).
    pub log_growth: Vec<f64>,
    /// State at the end (m, m/s).
    pub final_state: [f64; 4],
    /// Why the point failed, if it did (its observables are then empty).
    pub failure: Option<FailureKind>,
    /// Which backend integrated it (e.g. `cpu`, `gpu:llvmpipe:f32`).
    pub backend: String,
    /// Revolutions integrated at the point before its record began.
    pub settle_revs: u32,
    /// How the settling ended (settled, or why not).
    pub settle_end: SettleEnd,
    /// Lyapunov exponents over the record and its extension (`log_growth`).
    pub lyapunov: Option<Estimate>,
}

impl Raw {
    /// Whether the settle test passed (else the record may still drift).
    pub fn settled(&self) -> bool {
        self.settle_end.settled()
    }

    /// An empty window starting at revolution `first_rev`.
    pub fn window(first_rev: u64, backend: &str) -> Self {
        Raw { first_rev, backend: backend.into(), ..Raw::empty_record() }
    }

    /// An empty record, to merge windows into.
    pub fn empty_record() -> Self {
        Raw {
            x: Extremes::new(),
            y: Extremes::new(),
            max_deformation_m: 0.0,
            first_rev: 0,
            strobe: Vec::new(),
            record_x: Vec::new(),
            record_y: Vec::new(),
            log_growth: Vec::new(),
            final_state: [0.0; 4],
            failure: None,
            backend: String::new(),
            settle_revs: 0,
            settle_end: SettleEnd::Fixed,
            lyapunov: None,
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
    /// The precision it integrates in (the CPU paths are f64).
    fn precision(&self) -> crate::model::Precision {
        crate::model::Precision::F64
    }
    /// Integrates every lane; `progress(n)` is called as `n` more points finish.
    fn run(
        &self,
        lanes: &[Lane],
        schedule: &Schedule,
        progress: &(dyn Fn(u64) + Sync),
    ) -> anyhow::Result<Vec<Vec<Raw>>>;
    /// What `spec`'s plan, counted as `totals`, would cost here: one line for `check` (time,
    /// and on a GPU the sub-batches and device memory). The cost model lives with the backend
    /// it models; by default nothing is known.
    fn estimate(&self, spec: &Spec, totals: &PlanTotals) -> String {
        let _ = (spec, totals);
        format!("{}: no cost estimate", self.describe())
    }
    /// Wall seconds of the phases inside [`run`](Self::run), summed over its calls, by name
    /// (the vectorised path: `kernels`, `settling`); empty where a backend keeps none.
    fn phase_seconds(&self) -> Vec<(&'static str, f64)> {
        Vec::new()
    }
}

/// Steps per revolution at a point: at least `requested` and the stability floor, rounded up
/// to a multiple of `record_samples_per_rev`.
pub fn resolve_steps_per_rev(system: &System, speed_rad_s: f64, requested: u32, record_samples_per_rev: u32) -> u32 {
    let n = requested.max(min_steps_per_rev(system, speed_rad_s)).min(MAX_STEPS_PER_REV + 1);
    n.div_ceil(record_samples_per_rev).saturating_mul(record_samples_per_rev)
}

/// The keys (spec keys or flags) a [`too_slow`] error may name: the one of its cause.
#[derive(Debug, Clone, Copy)]
pub struct CauseKeys<'a> {
    /// The speed (`axes.speed_rad_s`, `--speed-rad-s`).
    pub speed: &'a str,
    /// The damping (`rotor.damping_n_s_per_m`, `--damping-n-s-per-m`).
    pub damping: &'a str,
    /// The contact law (`laws`, `--law`).
    pub law: &'a str,
}

impl CauseKeys<'static> {
    /// The spec's keys.
    pub const SPEC: Self = CauseKeys { speed: "axes.speed_rad_s", damping: "rotor.damping_n_s_per_m", law: "laws" };
}

/// The error for a point of `system` at `speed_rad_s` whose step floor exceeds
/// [`MAX_STEPS_PER_REV`] steps per revolution, under the key of its cause: the speed where it
/// is far below the natural frequencies, the damping where it is too heavy for a stable step,
/// the law where it gives no equilibrium under the load.
pub fn too_slow(keys: CauseKeys, system: &System, speed_rad_s: f64, floor: &StepFloor) -> InputError {
    let needs = match floor.steps_per_rev {
        u32::MAX => format!("more than {MAX_STEPS_PER_REV}"),
        n => n.to_string(),
    };
    let why = format!(
        "a stable step needs {needs} steps per revolution, over the limit of {MAX_STEPS_PER_REV}, because {floor}"
    );
    let speed = crate::error::shown(speed_rad_s);
    match floor.reason {
        FloorReason::Oscillation { .. } => {
            InputError::new(keys.speed, &speed, format!("is too slow for this rotor: {why}; raise the lowest speed"))
        }
        FloorReason::Damping { .. } => InputError::new(
            keys.damping,
            crate::error::shown(system.rotor.damping_n_s_per_m),
            format!("is too heavy for this rotor at {} = {speed}: {why}; lower it or raise the mass", keys.speed),
        ),
        FloorReason::NoEquilibrium { .. } => {
            let law: Vec<String> =
                system.law.coefficients().iter().map(|(n, v)| format!("{n} = {}", crate::error::shown(*v))).collect();
            InputError::new(
                keys.law,
                law.join(", "),
                format!(
                    "gives no equilibrium under the load at {} = {speed}: {why}; change the law's coefficients or \
                     lower the load (speed, eccentricity or mass)",
                    keys.speed
                ),
            )
        }
    }
}

/// Rejects a plan with a point that is [`too_slow`].
pub fn validate_plan(lanes: &[Lane]) -> Result<(), InputError> {
    match lanes.iter().flat_map(|l| &l.jobs).find(|j| j.steps_per_rev > MAX_STEPS_PER_REV) {
        Some(j) => Err(job_too_slow(j)),
        None => Ok(()),
    }
}

/// [`too_slow`] for a job, with the reason recomputed.
pub fn job_too_slow(j: &Job) -> InputError {
    too_slow(CauseKeys::SPEC, &j.system, j.point.speed_rad_s, &step_floor(&j.system, j.point.speed_rad_s))
}

/// The job of `point`: its system and steps per revolution.
pub fn job(spec: &Spec, point: Point) -> Job {
    let it = &spec.integration;
    let system = spec.system(&point);
    let steps_per_rev = resolve_steps_per_rev(&system, point.speed_rad_s, it.steps_per_rev, it.record_samples_per_rev);
    Job { point, system, steps_per_rev }
}

/// The lanes of a spec, for every continuation direction (run-down reverses the speeds), in
/// the order of [`Spec::lanes`] within each direction.
pub fn plan(spec: &Spec) -> Vec<Lane> {
    let mut base: Vec<Vec<Job>> = (0..base_lanes(spec))
        .into_par_iter()
        .map(|i| base_lane(spec, i).into_iter().map(|p| job(spec, p)).collect())
        .collect();
    let n_dirs = spec.directions.len();
    let mut lanes = Vec::with_capacity(base.len() * n_dirs);
    for (i, &direction) in spec.directions.iter().enumerate() {
        if i + 1 == n_dirs {
            // The last direction takes the jobs themselves, so no copy outlives the plan.
            lanes.extend(std::mem::take(&mut base).into_iter().map(|jobs| lane(direction, jobs)));
        } else {
            lanes.extend(base.iter().map(|jobs| lane(direction, jobs.clone())));
        }
    }
    lanes
}

/// A lane of `jobs` in sweep order, run in `direction`.
pub fn lane(direction: Direction, mut jobs: Vec<Job>) -> Lane {
    if direction == Direction::Down {
        jobs.reverse();
    }
    Lane { direction, jobs }
}

/// Lanes of a spec per direction: every (law, mass, eccentricity, clearance), times the speeds
/// and the initial states in independent mode (saturating; a parsed spec has at most
/// [`crate::spec::MAX_POINTS`]).
pub fn base_lanes(spec: &Spec) -> usize {
    let combos = [spec.mass_kg.len(), spec.eccentricity_um.len(), spec.clearance_um.len()]
        .iter()
        .fold(spec.laws.len(), |n, &k| n.saturating_mul(k));
    match spec.mode {
        Mode::Continuation | Mode::HarmonicBalance => combos,
        Mode::Independent => combos.saturating_mul(spec.speed_rad_s.len()).saturating_mul(spec.starts().len()),
    }
}

/// The points of base lane `i` (`i < base_lanes(spec)`), in sweep order: `spec.lanes()[i]`
/// without building the others.
pub fn base_lane(spec: &Spec, i: usize) -> Vec<Point> {
    let speeds: Vec<u64> = match spec.mode {
        Mode::Continuation | Mode::HarmonicBalance => (0..spec.speed_rad_s.len() as u64).collect(),
        Mode::Independent => vec![0],
    };
    base_lane_points(spec, i, &speeds)
}

/// The points of base lane `i` at the positions `at` along it (in continuation, indices into
/// the speeds; an independent lane has the one position 0).
pub fn base_lane_points(spec: &Spec, i: usize, at: &[u64]) -> Vec<Point> {
    let n_speeds = spec.speed_rad_s.len();
    let starts = spec.starts();
    // Independent lanes run through the initial states fastest, so that the ensemble of one
    // parameter point is consecutive (one chunk holds it whole).
    let (combo, first_speed, start) = match spec.mode {
        Mode::Continuation | Mode::HarmonicBalance => (i, 0, Start::Equilibrium),
        Mode::Independent => {
            let (j, k) = (i / starts.len(), i % starts.len());
            (j / n_speeds, j % n_speeds, starts[k])
        }
    };
    let nc = spec.clearance_um.len();
    let ne = spec.eccentricity_um.len();
    let nm = spec.mass_kg.len();
    let clearance_um = spec.clearance_um[combo % nc];
    let eccentricity_um = spec.eccentricity_um[combo / nc % ne];
    let mass_kg = spec.mass_kg[combo / nc / ne % nm];
    let law_index = combo / nc / ne / nm;
    at.iter()
        .map(|&s| Point {
            law_index,
            speed_rad_s: spec.speed_rad_s[first_speed + s as usize],
            clearance_um,
            eccentricity_um,
            mass_kg,
            start,
        })
        .collect()
}

/// Lanes and points of a plan, counted without building it (checked arithmetic: an overflow
/// is an input error naming the axes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlanShape {
    /// Lanes per direction.
    pub base_lanes: u64,
    /// Directions (1, or 2 for a run-up and run-down).
    pub directions: u64,
    /// Points per lane (the speeds in continuation, else 1).
    pub jobs_per_lane: u64,
}

impl PlanShape {
    /// The shape of `spec`'s plan.
    pub fn of(spec: &Spec) -> Result<Self, InputError> {
        let overflow = || InputError::new("axes", "(grid size overflows)", "the grid is too large to count");
        let combos = [spec.laws.len(), spec.mass_kg.len(), spec.eccentricity_um.len(), spec.clearance_um.len()]
            .iter()
            .try_fold(1u64, |n, &k| n.checked_mul(k as u64))
            .ok_or_else(overflow)?;
        let speeds = spec.speed_rad_s.len() as u64;
        let (base_lanes, jobs_per_lane) = match spec.mode {
            Mode::Continuation | Mode::HarmonicBalance => (combos, speeds),
            Mode::Independent => (
                combos
                    .checked_mul(speeds)
                    .and_then(|n| n.checked_mul(spec.starts().len() as u64))
                    .ok_or_else(overflow)?,
                1,
            ),
        };
        let shape = PlanShape { base_lanes, directions: spec.directions.len() as u64, jobs_per_lane };
        shape.jobs().ok_or_else(overflow)?;
        Ok(shape)
    }

    /// Lanes over all directions.
    pub fn lanes(&self) -> Option<u64> {
        self.base_lanes.checked_mul(self.directions)
    }

    /// Points (rows) over all directions.
    pub fn jobs(&self) -> Option<u64> {
        self.lanes()?.checked_mul(self.jobs_per_lane)
    }
}

/// RK4 step totals of a plan on each CPU path, and the range of steps per revolution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PlanTotals {
    /// Lanes and rows (points over all directions).
    pub lanes: u64,
    pub rows: u64,
    /// (steps at least, steps at most, lanes) of the vectorised and of the scalar lanes.
    pub simd: (u64, u64, u64),
    pub scalar: (u64, u64, u64),
    /// Fewest and most steps per revolution of a point.
    pub min_steps_per_rev: u32,
    pub max_steps_per_rev: u32,
    /// Points evaluated, when the totals are estimated from a sample (`None`: every point).
    pub sampled_points: Option<u64>,
}

impl PlanTotals {
    /// Total RK4 steps·instances at least and at most.
    pub fn steps(&self) -> (u64, u64) {
        (self.simd.0.saturating_add(self.scalar.0), self.simd.1.saturating_add(self.scalar.1))
    }
}

/// The schedule of a spec.
pub fn schedule(spec: &Spec) -> Schedule {
    let it = &spec.integration;
    Schedule {
        transient_revs: it.transient_revs,
        settle_revs: it.settle_revs,
        max_transient_revs: it.max_transient_revs,
        window_revs: it.settle_window_revs,
        settle_tol: (it.settle == crate::spec::SettleMode::Detect).then_some(it.settle_tol),
        record_revs: it.record_revs,
        max_lyapunov_revs: it.max_lyapunov_revs,
        record_samples_per_rev: it.record_samples_per_rev,
        lyapunov: it.lyapunov,
    }
}

/// RK4 steps one lane takes at least (every point settling at its minimum) and at most (every
/// point running to the cap), both in whole windows; saturating at `u64::MAX` (see
/// [`lane_steps_checked`]).
pub fn lane_steps(lane: &Lane, s: &Schedule) -> (u64, u64) {
    lane_steps_checked(lane, s).unwrap_or((u64::MAX, u64::MAX))
}

/// [`lane_steps`] in checked arithmetic: `None` when a count overflows `u64`.
pub fn lane_steps_checked(lane: &Lane, s: &Schedule) -> Option<(u64, u64)> {
    let w = s.window_revs.max(1) as u64;
    let fixed = s.settle_tol.is_none();
    lane.jobs.iter().enumerate().try_fold((0u64, 0u64), |(lo, hi), (i, j)| {
        let min = (if i == 0 { s.transient_revs } else { s.settle_revs }) as u64;
        let min = min.div_ceil(w) * w;
        let max = if fixed { min } else { (s.max_transient_revs as u64 / w * w).max(min) };
        let n = j.steps_per_rev as u64;
        let (rec, most_rec) = (s.record_revs as u64, (s.max_lyapunov_windows() * s.window_revs.max(1)) as u64);
        Some((lo.checked_add((min + rec).checked_mul(n)?)?, hi.checked_add((max + most_rec).checked_mul(n)?)?))
    })
}

/// Total RK4 steps (per instance, summed over instances) a plan takes at least and at most
/// (saturating at `u64::MAX`).
pub fn total_steps(lanes: &[Lane], s: &Schedule) -> (u64, u64) {
    lanes.iter().map(|l| lane_steps(l, s)).fold((0, 0), |a, b| (a.0.saturating_add(b.0), a.1.saturating_add(b.1)))
}

/// The error for a plan whose RK4 step count overflows `u64` (centuries of computing: a typo).
pub fn too_many_steps() -> InputError {
    InputError::new(
        "integration",
        "(RK4 steps × points overflow 2^64)",
        "the plan needs more than 1.8e19 RK4 steps: lower integration.max_transient_revs, record_revs, \
         steps_per_rev or the number of points",
    )
}

/// Rejects a plan whose step count overflows (run counts every step it takes in a `u64`).
pub fn validate_steps(lanes: &[Lane], s: &Schedule) -> Result<(), InputError> {
    lanes
        .iter()
        .try_fold(0u64, |t, l| lane_steps_checked(l, s).and_then(|(_, hi)| t.checked_add(hi)))
        .map(|_| ())
        .ok_or_else(too_many_steps)
}

/// A one-sided amplitude spectrum: `(order, amplitude m)` per bin, DC excluded (every bin, or
/// the peaks [`crate::observe::spectrum::top_peaks`] keeps, in ascending order).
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
    /// Largest Hertz pressure at a ball–raceway contact over the record, Pa: the ball load of
    /// the largest deformation through the point's law ([`crate::model::ContactLaw::peak_force_up_to`]) at
    /// the more stressed of the inner and outer contacts ([`BallContacts`]); 0 when failed.
    pub max_contact_pressure_pa: f64,
    /// Which declared limits the point exceeded.
    pub limits_exceeded: LimitsExceeded,
    /// Whether any of them was exceeded (column `validity_exceeded`).
    pub validity_exceeded: bool,
    pub strobe: Vec<[f64; 4]>,
    /// Revolution of the lane's clock at `strobe[0]` (the forcing phases of each strobe state).
    pub strobe_first_rev: u64,
    /// One-sided spectra of x and y as `output.spectra` keeps them: every bin, or the largest
    /// peaks; `None` when off or failed.
    pub spectra: Option<(OneSided, OneSided)>,
    pub backend: String,
    /// Revolutions integrated at the point before its record.
    pub settle_revs: u32,
    /// How the settling ended (the evidence of the verdict).
    pub settle_end: SettleEnd,
    /// Revolutions the λ1 estimate spans: the record and its extension (0 without λ1).
    pub lyap_window_revs: u32,
    /// Lyapunov exponents over the record.
    pub lyapunov: Option<Estimate>,
    /// With `[initial]`: the attractor the point settled on (0-based per parameter set, by
    /// increasing amplitude; `None` when unsettled or failed) and how many distinct
    /// attractors its parameter set has ([`crate::ensemble`]); both `None` without it.
    pub attractor: Option<u32>,
    pub coexisting: Option<u32>,
}

impl PointResult {
    /// `ok`, `nan` or `diverged`.
    pub fn status(&self) -> &'static str {
        self.failure.map_or("ok", |f| f.status())
    }

    /// Whether the steady state was detected.
    pub fn settled(&self) -> bool {
        self.settle_end.settled()
    }

    /// Revolutions integrated at the point: its settling, and its record or the λ1 window,
    /// whichever is longer.
    pub fn revs_integrated(&self) -> u64 {
        self.settle_revs as u64 + (self.strobe.len() as u64).max(self.lyap_window_revs as u64)
    }

    /// The motion label, `failed` for a failed point.
    pub fn motion(&self) -> Option<Motion> {
        self.steady.map(|s| s.motion)
    }
}

/// The declared validity limits a point's record left (docs/model.md §2, §2a).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LimitsExceeded {
    /// The largest deformation exceeded the law's fit range (the cubic's 1000 µm).
    pub deformation_range: bool,
    /// The largest contact pressure exceeded `bearing.contact_pressure_limit_mpa`.
    pub contact_pressure: bool,
}

impl LimitsExceeded {
    /// The limits a point with this largest deformation (m) and contact pressure (Pa) left
    /// under `system`'s law and bearing.
    pub fn of(system: &System, max_deformation_m: f64, max_contact_pressure_pa: f64) -> Self {
        LimitsExceeded {
            deformation_range: max_deformation_m > system.law.validity_limit_m(),
            contact_pressure: max_contact_pressure_pa > system.bearing.contact_pressure_limit_mpa * 1e6,
        }
    }

    /// Whether any limit was exceeded.
    pub fn any(&self) -> bool {
        self.deformation_range || self.contact_pressure
    }
}

/// The largest contact pressure (Pa) of a point whose largest ball deformation is
/// `max_deformation_m`, with `contacts` those of `system.bearing`.
pub fn max_contact_pressure_pa(system: &System, contacts: &BallContacts, max_deformation_m: f64) -> f64 {
    contacts.max_pressure_pa(system.law.peak_force_up_to(max_deformation_m))
}

/// Turns the raw measurements of every lane into point results (in parallel). Every
/// observable and motion class comes from the full spectrum; `keep_spectra` only chooses which
/// of its bins are kept for `spectra.csv` (none, all, or the largest peaks).
pub fn summarize(
    lanes: &[Lane],
    raws: Vec<Vec<Raw>>,
    s: &Schedule,
    keep_spectra: Spectra,
) -> anyhow::Result<Vec<PointResult>> {
    let pairs: Vec<(&Lane, &Job, Raw)> = lanes
        .iter()
        .zip(raws)
        .flat_map(|(lane, raws)| lane.jobs.iter().zip(raws).map(move |(job, raw)| (lane, job, raw)))
        .collect();
    let rule = LabelRule::default();
    // The contacts of the plan's bearing, solved once (a spec has one bearing).
    let shared =
        lanes.iter().flat_map(|l| &l.jobs).next().map(|j| (j.system.bearing, BallContacts::of(&j.system.bearing)));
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
                            raw.lyapunov.as_ref().and_then(Estimate::largest),
                            // Fixed transients are assumed steady, and so is a resolved contraction
                            // (λ1 < −3σ) at the cap: its class is named, the `settled` column still
                            // says false (docs/model.md §8).
                            raw.settled()
                                || s.settle_tol.is_none()
                                || raw.lyapunov.as_ref().is_some_and(Estimate::contracting),
                            &rule,
                        )?)
                    }
                };
                // Reduced only here, after the observables above were taken from the full spectra.
                let spectra = match (keep_spectra, raw.failure) {
                    (Spectra::Off, _) | (_, Some(_)) => None,
                    (keep, None) => {
                        let mut kept = |record: &[f64]| -> anyhow::Result<OneSided> {
                            let full: OneSided = analyzer.analyze(record)?.one_sided().collect();
                            Ok(match keep {
                                Spectra::Peaks(k) => crate::observe::spectrum::top_peaks(&full, k as usize),
                                _ => full,
                            })
                        };
                        Some((kept(&raw.record_x)?, kept(&raw.record_y)?))
                    }
                };
                let contacts = match &shared {
                    Some((b, c)) if *b == job.system.bearing => *c,
                    _ => BallContacts::of(&job.system.bearing),
                };
                // A failed point makes no claim about its deformation or pressure (its
                // observables are empty).
                let (pressure, limits) = match raw.failure {
                    Some(_) => (0.0, LimitsExceeded::default()),
                    None => {
                        let p = max_contact_pressure_pa(&job.system, &contacts, raw.max_deformation_m);
                        (p, LimitsExceeded::of(&job.system, raw.max_deformation_m, p))
                    }
                };
                Ok(PointResult {
                    job: *job,
                    direction: lane.direction,
                    steady,
                    failure: raw.failure,
                    max_deformation_m: raw.max_deformation_m,
                    max_contact_pressure_pa: pressure,
                    limits_exceeded: limits,
                    validity_exceeded: limits.any(),
                    strobe: raw.strobe,
                    strobe_first_rev: raw.first_rev,
                    spectra,
                    backend: raw.backend,
                    settle_revs: raw.settle_revs,
                    settle_end: raw.settle_end,
                    lyap_window_revs: (raw.log_growth.len() / s.lyapunov.vectors().max(1)) as u32,
                    lyapunov: raw.lyapunov,
                    attractor: None,
                    coexisting: None,
                })
            },
        )
        .collect()
}
