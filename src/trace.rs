//! The `trace` job: one trajectory per law from static equilibrium through a transient, with
//! the steady-state time history kept (the data behind paper Figs. 6–8).

use crate::engine::{resolve_steps_per_rev, too_slow, MAX_STEPS_PER_REV};
use crate::error::InputError;
use crate::integrate::step_floor;
use crate::integrate::{Failure, Trajectory};
use crate::model::System;
use crate::statics::{equilibrium, EquilibriumError};
use std::f64::consts::TAU;

/// Integration settings of a trace.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraceSettings {
    /// Shaft speed ω, rad/s.
    pub speed_rad_s: f64,
    /// Requested steps per revolution (raised to the stability floor if below it).
    pub steps_per_rev: u32,
    /// Revolutions discarded before recording.
    pub transient_revs: u64,
    /// Revolutions recorded.
    pub record_revs: u64,
}

/// Most samples a trace keeps per law (each a CSV row: about 0.5 GB of text at the limit).
pub const MAX_TRACE_SAMPLES: u64 = 1 << 22;
/// Most revolutions a trace records.
pub const MAX_TRACE_RECORD_REVS: u64 = 1_000_000;
/// Most revolutions of transient a trace integrates (the spec's `transient_revs` limit).
pub const MAX_TRACE_TRANSIENT_REVS: u64 = 10_000_000;

/// One sample of the recorded history: time in s since the recording started, state in SI.
pub type Sample = (f64, [f64; 4]);

/// A recorded steady state.
#[derive(Debug, Clone)]
pub struct Trace {
    /// Steps per revolution actually used.
    pub steps_per_rev: u32,
    /// One sample per step of the recording window.
    pub samples: Vec<Sample>,
}

impl Trace {
    /// Half peak-to-peak `(max − min)/2` of coordinate `i` (0 = x, 1 = y), m.
    pub fn half_peak_to_peak(&self, i: usize) -> f64 {
        let (lo, hi) = self
            .samples
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), (_, s)| (lo.min(s[i]), hi.max(s[i])));
        0.5 * (hi - lo)
    }
}

/// Why a trace could not be produced.
#[derive(Debug, thiserror::Error)]
pub enum TraceError {
    #[error(transparent)]
    Equilibrium(#[from] EquilibriumError),
    #[error(transparent)]
    Integration(#[from] Failure),
    #[error("{0}")]
    Input(#[source] InputError),
}

/// Integrates `system` from its static equilibrium (cage angle 0, at rest) and records.
pub fn trace(system: &System, s: &TraceSettings) -> Result<Trace, TraceError> {
    let eq = equilibrium(system, 0.0)?;
    let steps = resolve_steps_per_rev(system, s.speed_rad_s, s.steps_per_rev, 1);
    if steps > MAX_STEPS_PER_REV {
        let floor = step_floor(system, s.speed_rad_s);
        return Err(TraceError::Input(too_slow("--speed-rad-s", s.speed_rad_s, &floor)));
    }
    if s.record_revs == 0 || s.record_revs > MAX_TRACE_RECORD_REVS {
        return Err(TraceError::Input(InputError::new(
            "--record-revs",
            s.record_revs,
            format!("must be an integer from 1 to {MAX_TRACE_RECORD_REVS}"),
        )));
    }
    if s.transient_revs > MAX_TRACE_TRANSIENT_REVS {
        return Err(TraceError::Input(InputError::new(
            "--transient-revs",
            s.transient_revs,
            format!("must be an integer from 0 to {MAX_TRACE_TRANSIENT_REVS}"),
        )));
    }
    let n_samples = s.record_revs.checked_mul(steps as u64).filter(|&n| n <= MAX_TRACE_SAMPLES);
    let Some(n_samples) = n_samples else {
        return Err(TraceError::Input(InputError::new(
            "--record-revs",
            s.record_revs,
            format!(
                "records {} steps per revolution (the stability floor applied to --steps-per-rev); at most \
                 {MAX_TRACE_SAMPLES} samples per law are kept, so at most {} revolutions",
                steps,
                MAX_TRACE_SAMPLES / steps as u64
            ),
        )));
    };
    let mut traj = Trajectory::new(system, s.speed_rad_s, steps, [eq.x_m, eq.y_m, 0.0, 0.0]);
    traj.run(s.transient_revs, |_| {})?;
    let h = traj.step_s();
    let rev_s = TAU / s.speed_rad_s;
    let start = s.transient_revs;
    let mut samples = Vec::with_capacity(n_samples as usize);
    traj.run(s.record_revs, |v| {
        let t = (v.rev - start) as f64 * rev_s + v.step as f64 * h;
        samples.push((t, *v.state));
    })?;
    Ok(Trace { steps_per_rev: steps, samples })
}
