//! A point's verdict against a longer integration of the same trajectory (docs/model.md §8):
//! how far its record moves under a 4× longer transient, and its λ1 after one. The settle
//! bench and the verdict tests use these; the run does not.

use super::cpu::CpuBackend;
use super::settle::{section_residual, SCALE_FLOOR_M};
use super::{Backend, Job, Lane, Schedule};
use crate::integrate::Trajectory;
use crate::lyapunov::Estimate;
use crate::spec::Direction;

/// Once-per-revolution states of the reference section after the 4× transient.
pub const REFERENCE_REVS: u64 = 512;

/// The largest deviation of the `record` once-per-revolution states after `revs` revolutions
/// from the same trajectory's section after `4·revs`, relative to the reference's half
/// peak-to-peak amplitude: the change a 4× longer transient makes. The same trajectory, so it
/// cannot land on another attractor: a change of O(1) is a transient still on its way. Just
/// above `tol`, again against a reference 8× as dense (each is the change plus an
/// interpolation floor, so the smaller is the closer bound). `None` when the integration failed.
pub fn four_times_change(job: &Job, revs: u64, record: u64, tol: f64) -> Option<f64> {
    let coarse = change_against(job, revs, record, REFERENCE_REVS)?;
    if coarse > tol && coarse <= 10.0 * tol {
        return Some(coarse.min(change_against(job, revs, record, 8 * REFERENCE_REVS)?));
    }
    Some(coarse)
}

/// [`four_times_change`] against a reference of `reference_revs` once-per-revolution states.
fn change_against(job: &Job, revs: u64, record: u64, reference_revs: u64) -> Option<f64> {
    let mut t = Trajectory::new(&job.system, job.point.speed_rad_s, job.steps_per_rev, job.start_state());
    // The once-per-revolution states of the next `n` revolutions and their larger x/y half
    // peak-to-peak over every step, m.
    let strobe = |t: &mut Trajectory, n: u64| -> Option<(Vec<[f64; 4]>, f64)> {
        let (mut s, mut lo, mut hi) = (Vec::new(), [f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        t.run(n, |v| {
            if v.step == 0 {
                s.push(*v.state);
            }
            for k in 0..2 {
                lo[k] = lo[k].min(v.state[k]);
                hi[k] = hi[k].max(v.state[k]);
            }
        })
        .ok()?;
        Some((s, (0.5 * (hi[0] - lo[0])).max(0.5 * (hi[1] - lo[1]))))
    };
    t.run(revs, |_| {}).ok()?;
    let (rec, _) = strobe(&mut t, record)?;
    t.run((3 * revs).saturating_sub(record), |_| {}).ok()?;
    let (reference, amp) = strobe(&mut t, reference_revs)?;
    let dev = section_residual(&reference, 4 * revs, &rec, revs, job.system.bearing.vc_order(), job.point.speed_rad_s);
    Some(dev / amp.max(SCALE_FLOOR_M))
}

/// λ1 of `job` from its start after a fixed transient of `transient_revs` revolutions, over
/// `record_revs` more (the f64 reference; `None` when the integration failed).
pub fn lyapunov_after(job: &Job, transient_revs: u32, record_revs: u32) -> Option<Estimate> {
    let s = Schedule::new(transient_revs, transient_revs, record_revs, 8).fixed();
    let s = Schedule { window_revs: record_revs, ..s };
    let lanes = [Lane { direction: Direction::None, jobs: vec![*job] }];
    let raw = CpuBackend.run(&lanes, &s, &|_| {}).ok()?.pop()?.pop()?;
    raw.failure.is_none().then_some(raw.lyapunov?)
}
