//! Detected settling against fixed transients (issue "certified dynamics", item 2):
//!
//! 1. Every point of a speed × clearance grid (both laws, a `quick.toml`-like rotor) is run with
//!    settle detection on the vectorised CPU path.
//! 2. **4× test.** A point claimed settled after `r` revolutions is integrated from its
//!    equilibrium twice: for `r` revolutions starting at revolution `3r` (so its record falls
//!    on the same forcing phases as the second run's), and for `4r` revolutions from
//!    revolution 0. Their records (`record_revs` once-per-revolution states, x and y, and the
//!    half peak-to-peak) are compared point for point, relative to the half peak-to-peak
//!    amplitude: the change a 4× longer transient makes, free of the windows' coverage.
//!    The shifted start can land on another attractor where two coexist (the hard-spring
//!    hysteresis band): a change above [`OTHER_ATTRACTOR`] is counted as that, not as drift
//!    (a transient contracting at λ1 ≈ −5/s cannot leave an O(1) drift after 4r revolutions),
//!    and such points are left out of both comparisons (which favours the fixed transient).
//! 3. The same test with a fixed transient `T` for every point, for `T` on a doubling ladder:
//!    the shortest `T` that passes at every point the detection calls settled is the fixed
//!    transient a user would need; its total revolutions are compared with the detected ones.
//!
//! `cargo bench --bench settle`; `SETTLE_BENCH_SPEEDS` (default 50) × `SETTLE_BENCH_CLEARANCES`
//! (default 10) × 2 laws points, `SETTLE_BENCH_WINDOW` revolutions per settle window (default:
//! the spec's for 64 recorded revolutions). Prints the lines BENCHMARKS.md quotes.

use rayon::prelude::*;
use std::time::Instant;
use sweep_gpu::engine::cpu::start_state;
use sweep_gpu::engine::simd::CpuSimdBackend;
use sweep_gpu::engine::{self, Backend, Job};
use sweep_gpu::integrate::Trajectory;

/// A relative change above this is another attractor, not drift (module docs).
const OTHER_ATTRACTOR: f64 = 0.1;

fn env(name: &str, default: usize) -> usize {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// The largest change of the record after `revs` revolutions against one after `4·revs`,
/// relative to the half peak-to-peak amplitude (module docs), and whether both runs finished.
fn four_times_change(job: &Job, revs: u64, record: u64) -> Option<f64> {
    let run = |start_rev: u64, transient: u64| -> Option<(Vec<[f64; 2]>, f64)> {
        let mut t = Trajectory::new(&job.system, job.point.speed_rad_s, job.steps_per_rev, start_state(job));
        t.rev = start_rev;
        t.run(transient, |_| {}).ok()?;
        let mut strobe = Vec::new();
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        t.run(record, |v| {
            if v.step == 0 {
                strobe.push([v.state[0], v.state[1]]);
            }
            for k in 0..2 {
                lo[k] = lo[k].min(v.state[k]);
                hi[k] = hi[k].max(v.state[k]);
            }
        })
        .ok()?;
        Some((strobe, (0.5 * (hi[0] - lo[0])).max(0.5 * (hi[1] - lo[1]))))
    };
    let (a, amp_a) = run(3 * revs, revs)?;
    let (b, amp_b) = run(0, 4 * revs)?;
    let scale = amp_b.max(sweep_gpu::engine::settle::SCALE_FLOOR_M);
    let sections = a.iter().zip(&b).map(|(p, q)| (p[0] - q[0]).abs().max((p[1] - q[1]).abs())).fold(0.0, f64::max);
    Some(sections.max((amp_a - amp_b).abs()) / scale)
}

/// The points of `pts` whose record still changes by more than `tol` under a 4× transient
/// after a fixed transient of `t` revolutions.
fn failing<'a>(
    pts: &[&'a (&'a Job, &'a engine::Raw)],
    t: u64,
    record: u64,
    tol: f64,
) -> Vec<&'a (&'a Job, &'a engine::Raw)> {
    let t0 = Instant::now();
    let out: Vec<_> = pts
        .par_iter()
        .copied()
        .filter(|(job, _)| four_times_change(job, t, record).is_none_or(|c| c > tol && c <= OTHER_ATTRACTOR))
        .collect();
    println!(
        "  fixed transient {t}: {} settled points change by more than settle_tol ({:.1} s)",
        out.len(),
        t0.elapsed().as_secs_f64()
    );
    out
}

fn main() {
    let (speeds, clearances) = (env("SETTLE_BENCH_SPEEDS", 50), env("SETTLE_BENCH_CLEARANCES", 10));
    let window = env("SETTLE_BENCH_WINDOW", sweep_gpu::spec::default_window_revs(64) as usize);
    let spec = sweep_gpu::spec::parse(
        &format!(
            "name = \"settle-bench\"\n[axes]\nspeed_rad_s = {{ from = 100, to = 1200, steps = {speeds} }}\n\
             clearance_um = {{ from = 10, to = 40, steps = {clearances} }}\n[integration]\nsettle_window_revs = {window}\n\
             [output]\ndir = \"unused\"\n"
        ),
        "settle-bench",
    )
    .expect("bench spec");
    let lanes = engine::plan(&spec);
    let s = engine::schedule(&spec);
    let tol = s.settle_tol.expect("detection on");
    let t0 = Instant::now();
    let raws = CpuSimdBackend::new().run(&lanes, &s, &|_| {}).expect("run");
    let detect_s = t0.elapsed().as_secs_f64();
    let points: Vec<(&Job, &engine::Raw)> = lanes.iter().zip(&raws).map(|(l, r)| (&l.jobs[0], &r[0])).collect();
    let settled: Vec<&(&Job, &engine::Raw)> = points.iter().filter(|(_, r)| r.settled).collect();
    let record = s.record_revs as u64;
    let detected_revs: u64 = points.iter().map(|(_, r)| r.settle_revs as u64 + record).sum();
    println!(
        "grid: {} points ({} settled, {} unsettled or chaotic, {} failed); detection ran in {detect_s:.1} s",
        points.len(),
        settled.len(),
        points.iter().filter(|(_, r)| !r.settled && r.failure.is_none()).count(),
        points.iter().filter(|(_, r)| r.failure.is_some()).count()
    );
    // 4× test of the detected settle points.
    let changes: Vec<f64> = settled
        .par_iter()
        .map(|(job, raw)| four_times_change(job, raw.settle_revs as u64, record).unwrap_or(f64::INFINITY))
        .collect();
    let worse = changes.iter().filter(|c| **c > tol && **c <= OTHER_ATTRACTOR).count();
    let other = changes.iter().filter(|c| **c > OTHER_ATTRACTOR).count();
    let bins = [tol, 1e-2, 1e-1, f64::INFINITY];
    let mut lo = 0.0;
    for hi in bins {
        let n = changes.iter().filter(|c| **c > lo && **c <= hi).count();
        println!("  change in ({lo:.0e}, {hi:.0e}]: {n}");
        lo = hi;
    }
    for ((job, raw), c) in settled.iter().zip(&changes).filter(|(_, c)| **c > tol && **c <= OTHER_ATTRACTOR) {
        println!(
            "    {} {:.0} rad/s {:.1} µm: settled after {} revolutions, λ1 {:?}, change {c:.2e}",
            job.system.law.name(),
            job.point.speed_rad_s,
            job.point.clearance_um,
            raw.settle_revs,
            raw.lyapunov.as_ref().and_then(|l| l.largest())
        );
    }
    if std::env::var("SETTLE_BENCH_LADDER").as_deref() == Ok("0") {
        return;
    }
    let worst = changes.iter().copied().filter(|c| *c <= OTHER_ATTRACTOR).fold(0.0, f64::max);
    println!(
        "detected: {worse} of {} settled points change by more than settle_tol = {tol:e} under a 4x transient \
         (worst {worst:.2e}; {other} more reach another attractor from the shifted start); revolutions integrated \
         {detected_revs} ({:.0} per point)",
        settled.len() - other,
        detected_revs as f64 / points.len() as f64
    );
    // The shortest fixed transient that passes at every settled point: a doubling ladder, then
    // bisection to 32 revolutions (testing again only the points that failed at the low end).
    let comparable: Vec<_> =
        settled.iter().zip(&changes).filter(|(_, c)| **c <= OTHER_ATTRACTOR).map(|(p, _)| *p).collect();
    let (mut lo, mut lo_failing) = (0u64, comparable);
    let mut hi = 64u64;
    loop {
        let f = failing(&lo_failing, hi, record, tol);
        if f.is_empty() || hi >= 1 << 16 {
            break;
        }
        (lo, lo_failing, hi) = (hi, f, 2 * hi);
    }
    while hi - lo > 32 {
        let mid = (lo + hi) / 2;
        let f = failing(&lo_failing, mid, record, tol);
        if f.is_empty() {
            hi = mid;
        } else {
            (lo, lo_failing) = (mid, f);
        }
    }
    let t_fixed = hi;
    let fixed_revs = points.len() as u64 * (t_fixed + record);
    println!(
        "fixed: the shortest fixed transient (to 32 revolutions) that passes everywhere is {t_fixed} revolutions: {fixed_revs} \
         revolutions in all, {:.2}x the detected total",
        fixed_revs as f64 / detected_revs as f64
    );
}
