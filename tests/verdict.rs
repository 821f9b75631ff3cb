//! Verdicts on fixture points found with a sweep (`sweeps/quick.toml`'s grid, issue 24), each
//! checked against a longer integration of the same point (`engine::check`): a slow torus, a
//! chaotic transient that ends on a torus, sustained chaos, and a torus the section test
//! alone cannot settle.

mod common;
use common::*;
use sweep_gpu::engine::check::{four_times_change, lyapunov_after};
use sweep_gpu::engine::cpu::CpuBackend;
use sweep_gpu::engine::{self, PointResult, SettleEnd};
use sweep_gpu::lyapunov::Estimate;
use sweep_gpu::verdict::{self, Verdict};

/// One point of `sweeps/quick.toml` (its rotor, bearing and integration settings), at the
/// spec's defaults for settling and λ1 plus `extra` `[integration]` lines.
fn quick_point(law: &str, speed_rad_s: f64, clearance_um: f64, extra: &str) -> (engine::Job, PointResult) {
    let spec = spec(&format!(
        "name = \"verdict-fixture\"\n[bearing]\npreset = \"skf6312\"\n[laws]\nenabled = [\"{law}\"]\n\
         [rotor]\ndamping_n_s_per_m = 5000\n[axes]\nspeed_rad_s = [{speed_rad_s}]\nclearance_um = [{clearance_um}]\n\
         eccentricity_um = 20\nmass_kg = 500\n[integration]\nsteps_per_rev = 256\ntransient_revs = 64\n\
         record_revs = 64\n{extra}\n[output]\ndir = \"unused\"\n"
    ));
    let job = engine::plan(&spec)[0].jobs[0];
    (job, run(&spec, &CpuBackend).remove(0))
}

fn lyap(r: &PointResult) -> (f64, f64) {
    r.lyapunov.as_ref().and_then(Estimate::largest).expect("λ1 on")
}

/// Revolutions the check's λ1 spans: on a torus its standard error falls as 1/revolutions,
/// and a slow one (λ1 ≈ −0.4 /s) needs thousands to resolve.
const LONG_LYAP_REVS: u32 = 4096;

/// The settled record moves by at most `settle_tol` (1e-3 of its amplitude) under a 4×
/// longer transient, and λ1 after that transient is resolved below zero.
fn assert_settled_for_good(job: &engine::Job, r: &PointResult) {
    let change = four_times_change(job, r.settle_revs as u64, r.strobe.len() as u64, 1e-3).unwrap();
    assert!(change <= 1e-3, "{:?}: the record changes by {change:.2e} under a 4x transient", job.point);
    let later = lyapunov_after(job, 4 * r.settle_revs, LONG_LYAP_REVS).unwrap();
    assert!(later.contracting(), "{:?}: λ1 after 4x = {:?}", job.point, later.largest());
}

/// Hertz, 748.72 rad/s, 2δ0 = 10 µm: a torus contracting at λ1 ≈ −0.4 /s (−0.56 /s in the
/// issue's independent computation), once stopped unsettled after 288 revolutions with
/// λ1 = +1.6 ± 2.6 /s. It settles only by contraction, after thousands of revolutions.
#[test]
fn a_slow_torus_settles_by_its_resolved_contraction() {
    let (job, r) = quick_point("hertz", 748.7179487179487, 10.0, "");
    assert_eq!(verdict::of(&r), (Verdict::Regular, "contraction"), "{:?} after {}", r.settle_end, r.settle_revs);
    assert!(r.settle_revs >= 2048, "slow: settled after {} revolutions", r.settle_revs);
    let (l, se) = lyap(&r);
    assert!((-1.5..-0.1).contains(&l) && l < -3.0 * se, "λ1 = {l} ± {se}");
    // The record was extended until λ1 was resolved: more than the 64 recorded revolutions.
    assert!(r.lyap_window_revs > 64, "λ1 over {} revolutions", r.lyap_window_revs);
    assert_settled_for_good(&job, &r);
}

/// Cubic, 1058.97 rad/s, 2δ0 = 18.75 µm: chaotic for its first few hundred revolutions (the
/// earlier rule stopped at 256 and reported λ1 = +1.25 ± 0.21 /s), then a torus (−5 /s in
/// the independent computation).
#[test]
fn a_chaotic_transient_that_ends_on_a_torus_is_regular() {
    let (job, r) = quick_point("cubic", 1058.974358974359, 18.75, "");
    // The transient is chaotic: λ1 over revolutions 256–320, where the earlier rule looked.
    let early = lyapunov_after(&job, 256, 64).unwrap();
    assert!(early.expanding(), "early λ1 {:?}", early.largest());
    assert_eq!(verdict::of(&r).0, Verdict::Regular, "{:?}: {:?}", r.settle_end, r.lyapunov);
    assert!(r.settled() && r.motion().unwrap().subharmonic_order().is_some(), "{:?}", r.motion());
    assert_settled_for_good(&job, &r);
}

/// Hertz, 1030.77 rad/s, 2δ0 = 32.5 µm: λ1 ≈ +25 /s; chaotic after 1024 revolutions and
/// still chaotic after 4× as many.
#[test]
fn sustained_chaos_is_chaotic_and_stays_so() {
    let (job, r) = quick_point("hertz", 1030.7692307692307, 32.5, "");
    assert_eq!(verdict::of(&r), (Verdict::Chaotic, "lyapunov_positive"));
    assert_eq!(r.settle_end, SettleEnd::Chaos);
    assert!(r.settle_revs >= sweep_gpu::engine::settle::CHAOS_STOP_REVS, "{}", r.settle_revs);
    let (l, se) = lyap(&r);
    assert!(l > 5.0 && l > 3.0 * se, "λ1 = {l} ± {se}");
    let later = lyapunov_after(&job, 4 * r.settle_revs, 1024).unwrap();
    assert!(later.expanding(), "λ1 after 4x: {:?}", later.largest());
}

/// Cubic, 776.92 rad/s, 2δ0 = 12.5 µm: a torus contracting at λ1 ≈ −7 /s whose section has
/// kinks (contacts opening and closing) that keep the residual above `settle_tol`: a drift
/// contracting at that rate is gone by e^−20 after 400 revolutions, so what is left is the
/// interpolation floor. Without λ1 the point stops unsettled; with it, the resolved
/// contraction settles it.
#[test]
fn a_torus_with_contact_kinks_settles_by_contraction_not_by_its_section() {
    let (_, off) = quick_point("cubic", 776.9230769230769, 12.5, "lyapunov = \"off\"");
    assert!(!off.settled(), "the section alone settles it after {} revolutions", off.settle_revs);
    assert_eq!(verdict::of(&off), (Verdict::Uncertified, "lyapunov_off"));
    let (job, r) = quick_point("cubic", 776.9230769230769, 12.5, "");
    assert_eq!(verdict::of(&r), (Verdict::Regular, "contraction"), "{:?}", r.lyapunov);
    assert!(lyap(&r).0 < -3.0, "{:?}", lyap(&r));
    assert_settled_for_good(&job, &r);
}
