//! Detected settling against fixed transients (issue "certified dynamics", item 2):
//!
//! 1. Every point of a speed × clearance grid (both laws, a `quick.toml`-like rotor) is run with
//!    settle detection on the vectorised CPU path.
//! 2. **4× test.** A point claimed settled after `r` revolutions is integrated again from its
//!    equilibrium, exactly as the detection ran it: its record (`record_revs` once-per-revolution
//!    states from revolution `r`) is compared with the same trajectory's section after `4r`
//!    revolutions: [`REFERENCE_REVS`] once-per-revolution states from revolution `4r` (8× as
//!    many where the change comes out within 10× above the tolerance), a reference curve dense enough
//!    that interpolating it in the forcing phases ([`section_residual`]) adds little. The largest deviation, relative to the reference's half peak-to-peak amplitude,
//!    is the change a 4× longer transient makes. It is the same trajectory, so it cannot land
//!    on another attractor: a change of O(1) is a transient that was still on its way (a slow
//!    passage near a fold) and counts as a failure like any other.
//!    (An earlier version started the short run at revolution `3r` to meet the same forcing
//!    phases; that compares two different transients, and near folds and on tori whose phase
//!    is free the second one had not settled, or settled elsewhere, while the first had.)
//! 3. The same test with a fixed transient `T` for every point, for `T` on a doubling ladder:
//!    the shortest `T` that passes at every point the detection calls settled is the fixed
//!    transient a user would need; its total revolutions are compared with the detected ones.
//!
//! `cargo bench --bench settle`; `SETTLE_BENCH_SPEEDS` (default 50) × `SETTLE_BENCH_CLEARANCES`
//! (default 10) × 2 laws points, `SETTLE_BENCH_WINDOW` revolutions per settle window (default:
//! the spec's for 64 recorded revolutions), `SETTLE_BENCH_ROTOR` extra `[axes]` lines for
//! another rotor (e.g. `"eccentricity_um = 40\nmass_kg = 250"`; default: the spec's
//! defaults), `SETTLE_BENCH_LADDER=0` to skip the fixed-transient ladder. Prints the lines
//! BENCHMARKS.md quotes.

use rayon::prelude::*;
use std::time::Instant;
use sweep_gpu::engine::check::{four_times_change, lyapunov_after};
use sweep_gpu::engine::simd::CpuSimdBackend;
use sweep_gpu::engine::{self, Backend, Job, SettleEnd};
use sweep_gpu::lyapunov::Estimate;

/// Revolutions λ1 is averaged over after the 4× transient of a chaotic verdict.
const CHAOS_CHECK_REVS: u32 = 512;

fn env(name: &str, default: usize) -> usize {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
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
        .filter(|(job, _)| four_times_change(job, t, record, tol).is_none_or(|c| c > tol))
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
    let rotor = std::env::var("SETTLE_BENCH_ROTOR").unwrap_or_default();
    let spec = sweep_gpu::spec::parse(
        &format!(
            "name = \"settle-bench\"\n[axes]\nspeed_rad_s = {{ from = 100, to = 1200, steps = {speeds} }}\n\
             clearance_um = {{ from = 10, to = 40, steps = {clearances} }}\n{rotor}\n[integration]\nsettle_window_revs = {window}\n\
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
    let settled: Vec<&(&Job, &engine::Raw)> = points.iter().filter(|(_, r)| r.settled()).collect();
    let record = s.record_revs as u64;
    let detected_revs: u64 = points.iter().map(|(_, r)| r.settle_revs as u64 + record).sum();
    println!(
        "grid: {} points ({} settled, {} unsettled or chaotic, {} failed); detection ran in {detect_s:.1} s",
        points.len(),
        settled.len(),
        points.iter().filter(|(_, r)| !r.settled() && r.failure.is_none()).count(),
        points.iter().filter(|(_, r)| r.failure.is_some()).count()
    );
    // Where the revolutions go: settled, chaotic or unsettled points, and those at the cap.
    let cap = s.max_transient_revs / s.window_revs.max(1) * s.window_revs.max(1);
    for (what, keep) in [
        ("settled", &(|r: &engine::Raw| r.settled()) as &dyn Fn(&engine::Raw) -> bool),
        ("not settled, stopped before the cap", &|r: &engine::Raw| {
            !r.settled() && r.failure.is_none() && r.settle_revs < cap
        }),
        ("not settled, at the cap", &|r: &engine::Raw| !r.settled() && r.failure.is_none() && r.settle_revs >= cap),
    ] {
        let revs: Vec<u64> = points.iter().filter(|(_, r)| keep(r)).map(|(_, r)| r.settle_revs as u64).collect();
        println!(
            "  {what}: {} points, {:.0} settle revolutions per point, {:.0} per grid point",
            revs.len(),
            revs.iter().sum::<u64>() as f64 / revs.len().max(1) as f64,
            revs.iter().sum::<u64>() as f64 / points.len() as f64
        );
    }
    if std::env::var_os("SETTLE_BENCH_SHOW_CAPPED").is_some() {
        for (job, raw) in points.iter().filter(|(_, r)| !r.settled() && r.failure.is_none() && r.settle_revs >= cap) {
            println!(
                "    at the cap: {} {:.4} rad/s {:.4} µm, λ1 {:?}",
                job.system.law.name(),
                job.point.speed_rad_s,
                job.point.clearance_um,
                raw.lyapunov.as_ref().and_then(|l| l.largest())
            );
        }
    }
    // 4× test of the detected settle points.
    let changes: Vec<f64> = settled
        .par_iter()
        .map(|(job, raw)| four_times_change(job, raw.settle_revs as u64, record, tol).unwrap_or(f64::INFINITY))
        .collect();
    let worse = changes.iter().filter(|c| **c > tol).count();
    let bins = [tol, 1e-2, 1e-1, f64::INFINITY];
    let mut lo = 0.0;
    for hi in bins {
        let n = changes.iter().filter(|c| **c > lo && **c <= hi).count();
        println!("  change in ({lo:.0e}, {hi:.0e}]: {n}");
        lo = hi;
    }
    for ((job, raw), c) in settled.iter().zip(&changes).filter(|(_, c)| **c > tol) {
        println!(
            "    {} {:.0} rad/s {:.1} µm: settled after {} revolutions, λ1 {:?}, change {c:.2e}",
            job.system.law.name(),
            job.point.speed_rad_s,
            job.point.clearance_um,
            raw.settle_revs,
            raw.lyapunov.as_ref().and_then(|l| l.largest())
        );
    }
    let worst = changes.iter().copied().fold(0.0, f64::max);
    println!(
        "detected: {worse} of {} settled points change by more than settle_tol = {tol:e} under a 4x transient \
         (worst {worst:.2e}); revolutions integrated \
         {detected_revs} ({:.0} per point)",
        settled.len(),
        detected_revs as f64 / points.len() as f64
    );
    // 4× test of the chaotic verdicts (the settling stopped for chaos, λ1 > 3σ over the
    // record: docs/model.md §8): λ1 over CHAOS_CHECK_REVS after a transient 4× as long as the
    // detection's; a resolved λ1 < 0 there was a chaotic transient.
    let chaotic: Vec<&(&Job, &engine::Raw)> = points
        .iter()
        .filter(|(_, r)| r.settle_end == SettleEnd::Chaos && r.lyapunov.as_ref().is_some_and(Estimate::expanding))
        .collect();
    let later: Vec<Option<Estimate>> =
        chaotic.par_iter().map(|(job, raw)| lyapunov_after(job, 4 * raw.settle_revs, CHAOS_CHECK_REVS)).collect();
    let regular = later.iter().filter(|l| l.as_ref().is_some_and(Estimate::contracting)).count();
    let still = later.iter().filter(|l| l.as_ref().is_some_and(Estimate::expanding)).count();
    for ((job, raw), l) in chaotic.iter().zip(&later).filter(|(_, l)| l.as_ref().is_some_and(Estimate::contracting)) {
        println!(
            "    chaotic after {} revolutions, regular after 4x: {} {:.0} rad/s {:.2} µm, λ1 {:?} then {:?}",
            raw.settle_revs,
            job.system.law.name(),
            job.point.speed_rad_s,
            job.point.clearance_um,
            raw.lyapunov.as_ref().and_then(Estimate::largest),
            l.as_ref().and_then(Estimate::largest)
        );
    }
    println!(
        "chaotic: {regular} of {} chaotic verdicts turn regular (λ1 < -3σ over {CHAOS_CHECK_REVS} revolutions) after a 4x \
         transient ({:.2} %); {still} stay chaotic, the rest unresolved",
        chaotic.len(),
        100.0 * regular as f64 / chaotic.len().max(1) as f64
    );
    if std::env::var("SETTLE_BENCH_LADDER").as_deref() == Ok("0") {
        return;
    }
    // The shortest fixed transient that passes at every settled point: a doubling ladder, then
    // bisection to 32 revolutions (testing again only the points that failed at the low end).
    let (mut lo, mut lo_failing) = (0u64, settled.clone());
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
