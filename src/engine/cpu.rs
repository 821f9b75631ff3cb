//! The CPU backend: the f64 reference integrator over lanes, in parallel with rayon.

use super::settle::{Fed, Settler};
use super::{Backend, FailureKind, Job, Lane, Raw, Schedule};
use crate::integrate::{Failure, StepView, Trajectory};
use crate::lyapunov::initial_tangents;
use rayon::prelude::*;

/// Integrates lanes on the CPU in f64, one lane per rayon task.
#[derive(Debug, Default, Clone, Copy)]
pub struct CpuBackend;

impl Backend for CpuBackend {
    fn describe(&self) -> String {
        format!("cpu (f64 reference, {} threads)", rayon::current_num_threads())
    }

    fn run(&self, lanes: &[Lane], s: &Schedule, progress: &(dyn Fn(u64) + Sync)) -> anyhow::Result<Vec<Vec<Raw>>> {
        Ok(lanes.par_iter().map(|lane| run_lane(lane, s, progress)).collect())
    }
}

/// Integrates the jobs of one lane in order with the scalar reference, calling `progress(1)`
/// after each.
pub(crate) fn run_lane(lane: &Lane, s: &Schedule, progress: &(dyn Fn(u64) + Sync)) -> Vec<Raw> {
    let mut traj: Option<Trajectory> = None;
    let mut clock = 0;
    lane.jobs
        .iter()
        .enumerate()
        .map(|(i, job)| {
            let raw = run_job(&mut traj, &mut clock, job, i == 0, s);
            progress(1);
            raw
        })
        .collect()
}

/// Integrates one job, continuing `traj` if there is one, window by window until its
/// [`Settler`] has the record. A failure drops the trajectory, so the next job restarts from
/// its static equilibrium (with the minimum `settle_revs`, like any later job; only a lane's
/// `first` job gets `transient_revs`) on the lane's clock: at `clock`, the revolution where
/// the failed window would have ended, as the vectorised and GPU backends restart a lane.
fn run_job(traj: &mut Option<Trajectory>, clock: &mut u64, job: &Job, first: bool, s: &Schedule) -> Raw {
    let speed = job.point.speed_rad_s;
    match traj {
        Some(t) => t.set_speed(&job.system, speed, job.steps_per_rev),
        None => {
            let mut t = start_trajectory(job, s);
            t.rev = *clock;
            *traj = Some(t);
        }
    }
    let t = traj.as_mut().expect("set above");
    let mut settler = Settler::new(job, first, s);
    loop {
        let start = t.rev;
        let w = window(t, settler.window_revs(), settler.recording(), s.record_samples_per_rev);
        if let Fed::Done(raw) = settler.feed(w) {
            if raw.failure.is_some() {
                *traj = None;
                *clock = start + settler.window_revs() as u64;
            }
            return *raw;
        }
    }
}

/// A trajectory of `job` from its static equilibrium, with the schedule's tangent vectors.
pub fn start_trajectory(job: &Job, s: &Schedule) -> Trajectory {
    let speed = job.point.speed_rad_s;
    let mut t = Trajectory::new(&job.system, speed, job.steps_per_rev, job.start_state());
    t.tangents = initial_tangents(s.lyapunov.vectors(), speed);
    t
}

/// Integrates one window of `revs` revolutions of `t` and what is observed of it: extremes and
/// largest deformation at every step start, the state at every revolution start, the log
/// growths, and (when `record`) `samples_per_rev` samples of x and y per revolution.
pub fn window(t: &mut Trajectory, revs: u32, record: bool, samples_per_rev: u32) -> Raw {
    let mut raw = Raw::window(t.rev, "cpu");
    let decimation = t.steps_per_rev() / samples_per_rev;
    let result = t.run(revs as u64, |v: StepView<'_>| {
        let st = v.state;
        raw.x.push(st[0]);
        raw.y.push(st[1]);
        raw.max_deformation_m = raw.max_deformation_m.max(v.max_deformation_m);
        if v.step == 0 {
            raw.strobe.push(*st);
        }
        if record && v.step.is_multiple_of(decimation) {
            raw.record_x.push(st[0]);
            raw.record_y.push(st[1]);
        }
    });
    raw.log_growth = std::mem::take(&mut t.log_growth);
    raw.final_state = t.state;
    if let Err(f) = result {
        raw.failure = Some(match f {
            Failure::NonFinite { .. } => FailureKind::NonFinite,
            Failure::Diverged { .. } => FailureKind::Diverged,
        });
    }
    raw
}
