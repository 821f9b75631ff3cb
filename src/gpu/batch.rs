//! `GpuBatch`: thousands-to-millions of rotor instances integrated on the device (one lane
//! each, optionally with 1 or 4 tangent vectors), in the precision its [`BatchConfig`] names:
//! the sub-batches and dispatches [`super::sizing`] plans, run by [`super::device`]; returns
//! per-lane steady-state observables and log growths ([`super::lane`]), and can drop finished
//! lanes. Encoding lives with the structs in [`super::layout`], the kernel and bind groups in
//! [`super::pipeline`].

use std::sync::Arc;

use super::context::{GpuContext, GpuError};
use super::device::{Engine, EngineT};
use crate::model::Precision;

pub use super::config::{
    BatchConfig, GpuInstance, DEFAULT_MAX_STEPS_PER_DISPATCH, DEFAULT_RECORD_BUDGET_BYTES, MAX_REVS_PER_DISPATCH,
};
pub use super::lane::{CoordStats, Health, LaneResult};
pub use super::layout::law_code;
pub use super::sizing::{memory_plan, plan_sizing, Sizing};

/// Thousands to millions of instances integrated on the GPU; state persists between runs.
pub struct GpuBatch {
    engine: Box<dyn Engine>,
}

impl std::fmt::Debug for GpuBatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuBatch").field("sizing", &self.engine.sizing()).finish()
    }
}

impl GpuBatch {
    /// Uploads instances and initial states ((x, y, vx, vy) in m, m/s) and builds the kernel.
    pub fn new(
        ctx: Arc<GpuContext>,
        instances: &[GpuInstance],
        initial_states: &[[f64; 4]],
        config: BatchConfig,
    ) -> Result<Self, GpuError> {
        let engine: Box<dyn Engine> = match config.precision {
            Precision::F32 => Box::new(EngineT::<f32>::new(ctx, instances, initial_states, config)?),
            Precision::F64 => {
                if !ctx.has_f64() {
                    return Err(GpuError::NoF64(ctx.summary.name.clone()));
                }
                Box::new(EngineT::<f64>::new(ctx, instances, initial_states, config)?)
            }
        };
        Ok(GpuBatch { engine })
    }

    /// Number of lanes.
    pub fn len(&self) -> usize {
        self.engine.instances().len()
    }

    /// True when the batch has no lanes.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The instances as currently set.
    pub fn instances(&self) -> &[GpuInstance] {
        self.engine.instances()
    }

    /// Sub-batch and dispatch sizing.
    pub fn sizing(&self) -> Sizing {
        self.engine.sizing()
    }

    /// Sets every lane's shaft speed ω [rad/s] (continuation: states are kept).
    pub fn set_speeds(&mut self, speeds_rad_s: &[f64]) -> Result<(), GpuError> {
        if speeds_rad_s.len() != self.len() {
            return Err(GpuError::InvalidInput(format!("{} speeds for {} lanes", speeds_rad_s.len(), self.len())));
        }
        let mut inst = self.engine.instances().to_vec();
        for (i, w) in inst.iter_mut().zip(speeds_rad_s) {
            i.speed_rad_s = *w;
        }
        self.engine.set_instances(&inst)
    }

    /// Replaces the instances (same count; states are kept).
    pub fn set_instances(&mut self, instances: &[GpuInstance]) -> Result<(), GpuError> {
        self.engine.set_instances(instances)
    }

    /// Replaces the states ((x, y, vx, vy) in m, m/s) and clears health flags; the tangent
    /// vectors are kept ([`GpuBatch::restart_lanes`] resets them).
    pub fn set_states(&mut self, states: &[[f64; 4]]) -> Result<(), GpuError> {
        self.engine.set_states(states)
    }

    /// Tangent vectors carried per lane (0, 1 or 4).
    pub fn tangent_vectors(&self) -> usize {
        self.engine.config().lyapunov.vectors()
    }

    /// Replaces every lane's tangent vectors (`[δx m, δy m, δvx m/s, δvy m/s]`, as many per lane
    /// as [`GpuBatch::tangent_vectors`]).
    pub fn set_tangents(&mut self, tangents: &[Vec<[f64; 4]>]) -> Result<(), GpuError> {
        self.engine.set_tangents(tangents)
    }

    /// Reads every lane's tangent vectors back from the device.
    pub fn tangents(&self) -> Result<Vec<Vec<[f64; 4]>>, GpuError> {
        self.engine.tangents()
    }

    /// Restarts lanes `lanes[i]` from `states[i]`: the state replaced, the health cleared and
    /// the tangent vectors reset to `lyapunov::initial_tangents` at the lane's current speed
    /// (as the CPU starts a trajectory); other lanes are untouched.
    pub fn restart_lanes(&mut self, lanes: &[usize], states: &[[f64; 4]]) -> Result<(), GpuError> {
        self.engine.restart_lanes(lanes, states)
    }

    /// Keeps only the lanes `keep` (strictly increasing indices), in that order: lane `i` of the
    /// batch afterwards is lane `keep[i]` before, with its instance, state, health and tangent
    /// vectors. The dropped lanes cost nothing from then on (fewer invocations per dispatch,
    /// trailing sub-batches released); the revolution count is shared and goes on.
    pub fn retain(&mut self, keep: &[usize]) -> Result<(), GpuError> {
        self.engine.retain(keep)
    }

    /// Integrates `transient_revs` then `record_revs` revolutions and returns per-lane results
    /// (observables over the recording revolutions only), in instance order.
    pub fn run(&mut self, transient_revs: u64, record_revs: u64) -> Result<Vec<LaneResult>, GpuError> {
        self.engine.run(transient_revs, record_revs)
    }

    /// Revolutions integrated since creation (the absolute revolution count r of the cage phase).
    pub fn revolutions_done(&self) -> u64 {
        self.engine.revolutions_done()
    }
}
