//! The `check` job: a spec's plan in words (points, steps, estimated time on each backend,
//! memory and output size), counted and sampled rather than built, so a plan of any allowed
//! size is checked in seconds; and the plan's step totals, which `run` reads too.

use crate::engine::select::estimates;
use crate::engine::{self, simd::CpuSimdBackend, PlanTotals};
use crate::error::InputError;
use crate::limits::{self, MemoryLimit, CHUNK_BUDGET_BYTES};
use crate::spec::{Direction, Spec};
use anyhow::Result;
use rayon::prelude::*;
use std::fmt::Write as _;

/// Most points `check` evaluates one by one (each a static equilibrium for its step floor); a
/// larger plan is estimated from a sample of about this many points.
pub const CHECK_SAMPLE_POINTS: u64 = 1 << 15;
/// Speeds sampled per continuation lane when the plan is sampled.
const CHECK_SAMPLE_SPEEDS: u64 = 64;

/// splitmix64: a fixed, well-spread sequence of sample indices.
fn spread(i: u64) -> u64 {
    let mut z = i.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The step totals of `spec`'s plan without building it: every point when there are at most
/// [`CHECK_SAMPLE_POINTS`], else a sample (spread over the grid, with every corner of it at
/// its lowest and highest speed, where the step floor is most and least demanding) scaled to
/// the whole. A sampled point whose step floor exceeds the limit is an input error.
pub fn plan_totals(spec: &Spec, schedule: &engine::Schedule) -> Result<PlanTotals, InputError> {
    let shape = engine::PlanShape::of(spec)?;
    let rows = shape.jobs().ok_or_else(engine::too_many_steps)?;
    let lanes = shape.lanes().ok_or_else(engine::too_many_steps)?;
    let (base, jpl) = (shape.base_lanes, shape.jobs_per_lane);
    let exact = base.checked_mul(jpl).is_some_and(|n| n <= CHECK_SAMPLE_POINTS);
    let n_speeds = spec.speed_rad_s.len();
    let by_speed = |better: fn(f64, f64) -> bool| {
        (0..n_speeds).fold(0, |b, i| if better(spec.speed_rad_s[i], spec.speed_rad_s[b]) { i } else { b }) as u64
    };
    let (slowest, fastest) = (by_speed(|a, b| a < b), by_speed(|a, b| a > b));
    let (lane_ids, speed_ids): (Vec<u64>, Vec<u64>) = if exact {
        ((0..base).collect(), (0..jpl).collect())
    } else {
        let n = jpl.min(CHECK_SAMPLE_SPEEDS);
        let mut speeds: Vec<u64> = (0..n).map(|k| if n == 1 { 0 } else { k * (jpl - 1) / (n - 1) }).collect();
        let mut ids: Vec<u64> = (0..(CHECK_SAMPLE_POINTS / n).min(base)).map(|i| spread(i) % base).collect();
        // The corners of the grid (first and last law, mass, eccentricity, clearance), at the
        // lowest and highest speed.
        let dims = [spec.laws.len(), spec.mass_kg.len(), spec.eccentricity_um.len(), spec.clearance_um.len()];
        for corner in 0..16u32 {
            let combo = dims
                .iter()
                .enumerate()
                .fold(0u64, |c, (d, &len)| c * len as u64 + if corner >> d & 1 == 1 { len as u64 - 1 } else { 0 });
            match spec.mode {
                crate::spec::Mode::Continuation | crate::spec::Mode::HarmonicBalance => ids.push(combo),
                crate::spec::Mode::Independent => {
                    // The first initial state of the corner (the ensemble is fastest).
                    let ns = spec.starts().len() as u64;
                    ids.extend([(combo * n_speeds as u64 + slowest) * ns, (combo * n_speeds as u64 + fastest) * ns])
                }
            }
        }
        if spec.mode == crate::spec::Mode::Continuation {
            speeds.extend([slowest, fastest]);
        }
        ids.sort_unstable();
        ids.dedup();
        speeds.sort_unstable();
        speeds.dedup();
        (ids, speeds)
    };
    let w = schedule.window_revs.max(1) as i128;
    let windows = |revs: u32| (revs as i128 + w - 1) / w * w;
    let (min_first, min_other) = (windows(schedule.transient_revs), windows(schedule.settle_revs));
    let cap = |min: i128| {
        if schedule.settle_tol.is_none() {
            min
        } else {
            (schedule.max_transient_revs as i128 / w * w).max(min)
        }
    };
    let (max_first, max_other) = (cap(min_first), cap(min_other));
    let rec = schedule.record_revs as i128;
    // The record, or with detected settling and λ1 its extension's cap.
    let most_rec = (schedule.max_lyapunov_windows() * schedule.window_revs.max(1)) as i128;
    let directions = spec.directions.clone();
    struct LaneTotals {
        vectorised: bool,
        lo: i128,
        hi: i128,
        min_n: u32,
        max_n: u32,
    }
    let per_lane: Vec<Result<LaneTotals, (u64, InputError)>> = lane_ids
        .par_iter()
        .map(|&lane| {
            let points = engine::base_lane_points(spec, lane as usize, &speed_ids);
            let jobs: Vec<engine::Job> = points.into_iter().map(|p| engine::job(spec, p)).collect();
            if let Some(j) = jobs.iter().find(|j| j.steps_per_rev > engine::MAX_STEPS_PER_REV) {
                return Err((lane, engine::job_too_slow(j)));
            }
            let sum: i128 = jobs.iter().map(|j| j.steps_per_rev as i128).sum();
            // Every point of the lane, from the sampled ones.
            let all = sum * jpl as i128 / jobs.len() as i128;
            let (mut lo, mut hi) = (0, 0);
            for &d in &directions {
                let first = if d == Direction::Down { jobs.last() } else { jobs.first() };
                let first = first.map_or(0, |j| j.steps_per_rev as i128);
                lo += (min_other + rec) * all + (min_first - min_other) * first;
                hi += (max_other + most_rec) * all + (max_first - max_other) * first;
            }
            // Continuation lanes join the vectorised wave as independent points do.
            let vectorised = CpuSimdBackend::vectorises(&engine::lane(Direction::None, jobs.clone()));
            let min_n = jobs.iter().map(|j| j.steps_per_rev).min().unwrap_or(0);
            let max_n = jobs.iter().map(|j| j.steps_per_rev).max().unwrap_or(0);
            Ok(LaneTotals { vectorised, lo, hi, min_n, max_n })
        })
        .collect();
    if let Some(e) = per_lane.iter().filter_map(|r| r.as_ref().err()).min_by_key(|(lane, _)| *lane) {
        return Err(e.1.clone());
    }
    let sampled = lane_ids.len() as i128;
    let scale = |v: i128| v * base as i128 / sampled;
    let mut t = PlanTotals {
        lanes,
        rows,
        min_steps_per_rev: u32::MAX,
        sampled_points: (!exact).then_some(lane_ids.len() as u64 * speed_ids.len() as u64),
        ..PlanTotals::default()
    };
    let (mut simd, mut scalar) = ((0i128, 0i128, 0i128), (0i128, 0i128, 0i128));
    for l in per_lane.into_iter().flatten() {
        let kind = if l.vectorised { &mut simd } else { &mut scalar };
        kind.0 += l.lo;
        kind.1 += l.hi;
        kind.2 += directions.len() as i128;
        t.min_steps_per_rev = t.min_steps_per_rev.min(l.min_n);
        t.max_steps_per_rev = t.max_steps_per_rev.max(l.max_n);
    }
    let fit = |v: i128| u64::try_from(scale(v)).map_err(|_| engine::too_many_steps());
    t.simd = (fit(simd.0)?, fit(simd.1)?, fit(simd.2)?);
    t.scalar = (fit(scalar.0)?, fit(scalar.1)?, fit(scalar.2)?);
    if t.simd.1.checked_add(t.scalar.1).is_none() {
        return Err(engine::too_many_steps());
    }
    if t.min_steps_per_rev == u32::MAX {
        t.min_steps_per_rev = 0;
    }
    Ok(t)
}

/// What `check` says of a harmonic-balance spec: its branches, unknowns and files (it
/// integrates nothing, so there is no plan of lanes to cost).
fn check_balance(spec: &Spec, hb: &crate::spec::HarmonicBalance) -> String {
    let branches = engine::base_lanes(spec);
    let harmonics = (2 * hb.harmonics_shaft + 1) * (2 * hb.harmonics_vc + 1);
    let mut s = String::new();
    let _ = writeln!(s, "spec `{}`: {}", spec.name, spec.description);
    let _ = writeln!(
        s,
        "  harmonic balance: {branches} parameter sets, each traced over {} speeds ({}–{} rad/s) from the first speed up (and from the last down where that end holds another solution)",
        spec.speed_rad_s.len(),
        spec.speed_rad_s.iter().copied().fold(f64::INFINITY, f64::min),
        spec.speed_rad_s.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    );
    let _ = writeln!(
        s,
        "  truncation H1 = {}, H2 = {}: {} unknowns a solution; Newton to a relative residual of {:e}; λ1 over at most {} revolutions a solution; no time integration",
        hb.harmonics_shaft,
        hb.harmonics_vc,
        2 * harmonics - 2,
        hb.tolerance,
        hb.stability_revs
    );
    let _ = writeln!(
        s,
        "  writes {} and {} (with figures, manifest.json and report.html) into {}",
        crate::format::BRANCHES_CSV,
        crate::format::FOLDS_CSV,
        spec.output.dir.display()
    );
    s
}

/// The plan of a spec in words: points, steps, estimated time on each backend, output size.
pub fn check(spec: &Spec) -> Result<String> {
    check_limited(spec, &MemoryLimit::available())
}

/// [`check`] against the host-memory budget `limit`: a plan over it is an input error. The plan
/// is counted, estimated and sampled, not built, so a plan of any allowed size is checked in
/// seconds and little memory.
pub fn check_limited(spec: &Spec, limit: &MemoryLimit) -> Result<String> {
    if let (crate::spec::Mode::HarmonicBalance, Some(hb)) = (spec.mode, &spec.harmonic_balance) {
        return Ok(check_balance(spec, hb));
    }
    let schedule = engine::schedule(spec);
    let totals = plan_totals(spec, &schedule)?;
    let cores = rayon::current_num_threads();
    let memory = limits::fit(spec, limit, CHUNK_BUDGET_BYTES, cores as u64)?;
    let total = totals.steps();
    let (min_n, max_n) = (totals.min_steps_per_rev, totals.max_steps_per_rev);
    let rows = totals.rows;
    let sizes = crate::outsize::estimate(spec);
    let mut s = String::new();
    let _ = writeln!(s, "spec `{}`: {}", spec.name, spec.description);
    let _ = writeln!(
        s,
        "  {} {} × {} direction(s) = {rows} rows in {} lanes ({:?} mode)",
        spec.n_points(),
        match &spec.initial {
            Some(_) => format!("points ({} initial states per parameter point)", spec.starts().len()),
            None => "parameter points".to_string(),
        },
        spec.directions.len(),
        totals.lanes,
        spec.mode
    );
    let settle = match schedule.settle_tol {
        Some(tol) => format!(
            "settled when consecutive {}-revolution windows agree to {tol:e}, transient {}–{} (continuation points from {})",
            schedule.window_revs, schedule.transient_revs, schedule.max_transient_revs, schedule.settle_revs
        ),
        None => format!("fixed transient {}, settle {}", schedule.transient_revs, schedule.settle_revs),
    };
    let _ = writeln!(
        s,
        "  steps per revolution {min_n}–{max_n}; revolutions: {settle}; record {}; Lyapunov exponents: {}",
        schedule.record_revs,
        schedule.lyapunov.name()
    );
    if let Some(n) = totals.sampled_points {
        let _ = writeln!(
            s,
            "  (steps estimated from {n} sampled points of {rows}, the grid's corners among them; run checks every point)"
        );
    }
    let _ = writeln!(s, "  total RK4 steps·instances: {:.3e} to {:.3e}", total.0 as f64, total.1 as f64);
    let (cpu_cost, gpu_cost) = estimates(spec, &totals);
    let _ = writeln!(s, "  {cpu_cost}");
    let _ = writeln!(s, "  host memory: {memory}; limit {limit}");
    if let Some(line) = gpu_cost {
        let _ = writeln!(s, "  {line}");
    }
    let formats = spec.output.format.formats(rows as usize);
    let bytes = crate::outsize::written_bytes(&sizes, formats);
    let per_file: Vec<String> = sizes
        .iter()
        .map(|f| {
            let mut files = Vec::new();
            if formats.csv {
                files.push(format!("{} {}", f.file, limits::bytes_text(f.csv_bytes)));
            }
            if formats.parquet {
                let twin = crate::format::parquet_twin(f.file).unwrap_or(f.file);
                files.push(format!("{twin} {}", limits::bytes_text(f.parquet_bytes)));
            }
            format!("{} ({} rows)", files.join(", "), f.rows)
        })
        .collect();
    let _ = writeln!(
        s,
        "  estimated output size: {} in {} (output.format = \"{}\"): {}",
        limits::bytes_text(bytes),
        spec.output.dir.display(),
        spec.output.format.name(),
        per_file.join("; ")
    );
    if let Some(w) = crate::outsize::warning(&sizes, formats) {
        let _ = writeln!(s, "warning: {w}");
    }
    Ok(s)
}
