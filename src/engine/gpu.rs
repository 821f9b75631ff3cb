//! The GPU backend: lanes of a plan integrated by the WGSL kernel, all lanes advancing one
//! speed step per pass with their state kept on the device.

use super::cpu::start_state;
use super::{Backend, FailureKind, Lane, Raw, Schedule};
use crate::gpu::{BatchConfig, GpuBatch, GpuContext, GpuInstance, LaneResult, Precision};
use crate::observe::Extremes;
use anyhow::{bail, Context, Result};
use std::sync::Arc;

/// Integrates lanes on a wgpu adapter in the chosen precision.
pub struct GpuBackend {
    pub ctx: Arc<GpuContext>,
    pub precision: Precision,
    /// Test hook: cap on lanes per sub-batch (None: the adapter's limits).
    pub max_lanes_per_sub_batch: Option<usize>,
}

impl GpuBackend {
    pub fn new(ctx: Arc<GpuContext>, precision: Precision) -> Self {
        GpuBackend { ctx, precision, max_lanes_per_sub_batch: None }
    }

    /// The label stored with every point this backend integrated.
    fn label(&self) -> String {
        format!("gpu:{}:{}", self.ctx.summary.name, self.precision.wgsl())
    }

    fn raw(&self, r: LaneResult) -> Raw {
        let failure = match (r.health.diverged, r.health.non_finite) {
            (_, true) => Some(FailureKind::NonFinite),
            (true, false) => Some(FailureKind::Diverged),
            _ => None,
        };
        Raw {
            x: Extremes::from_parts(r.x.min_m, r.x.max_m, r.x.sum_m, r.x.count),
            y: Extremes::from_parts(r.y.min_m, r.y.max_m, r.y.sum_m, r.y.count),
            max_deformation_m: r.max_deformation_m,
            strobe: r.poincare,
            record_x: r.record.iter().map(|p| p[0]).collect(),
            record_y: r.record.iter().map(|p| p[1]).collect(),
            final_state: r.final_state,
            failure,
            backend: self.label(),
        }
    }
}

impl Backend for GpuBackend {
    fn describe(&self) -> String {
        let s = &self.ctx.summary;
        format!(
            "gpu ({}, {} {}, driver {} {}, {} kernel)",
            s.name,
            s.device_type,
            s.backend,
            s.driver,
            s.driver_info,
            self.precision.wgsl()
        )
    }

    fn run(&self, lanes: &[Lane], s: &Schedule, progress: &(dyn Fn(u64) + Sync)) -> Result<Vec<Vec<Raw>>> {
        let Some(first) = lanes.first() else { return Ok(Vec::new()) };
        let n_steps = first.jobs.len();
        if lanes.iter().any(|l| l.jobs.len() != n_steps) {
            bail!("the GPU backend needs lanes of equal length");
        }
        let kappa = first.jobs[0].system.bearing.cage_ratio();
        let mut config = BatchConfig::new(self.precision, kappa, s.record_samples_per_rev);
        config.max_lanes_per_sub_batch = self.max_lanes_per_sub_batch;
        let instances = |i: usize| -> Vec<GpuInstance> {
            lanes
                .iter()
                .map(|l| {
                    let j = &l.jobs[i];
                    GpuInstance::new(&j.system, j.point.speed_rad_s, j.steps_per_rev)
                })
                .collect()
        };
        let starts: Vec<[f64; 4]> = lanes.iter().map(|l| start_state(&l.jobs[0])).collect();
        let mut batch = GpuBatch::new(self.ctx.clone(), &instances(0), &starts, config)
            .with_context(|| format!("setting up {} GPU lanes", lanes.len()))?;
        let mut out: Vec<Vec<Raw>> = lanes.iter().map(|_| Vec::with_capacity(n_steps)).collect();
        for i in 0..n_steps {
            if i > 0 {
                batch.set_instances(&instances(i))?;
                // A lane that failed restarts from the equilibrium at its new point (as on the CPU).
                if out.iter().any(|o| o[i - 1].failure.is_some()) {
                    let states: Vec<[f64; 4]> = lanes
                        .iter()
                        .zip(&out)
                        .map(|(l, o)| match o[i - 1].failure {
                            Some(_) => start_state(&l.jobs[i]),
                            None => o[i - 1].final_state,
                        })
                        .collect();
                    batch.set_states(&states)?;
                }
            }
            let pre = if i == 0 { s.transient_revs } else { s.settle_revs };
            let results = batch
                .run(pre as u64, s.record_revs as u64)
                .with_context(|| format!("GPU pass {} of {n_steps}", i + 1))?;
            for (o, r) in out.iter_mut().zip(results) {
                o.push(self.raw(r));
            }
            progress(lanes.len() as u64);
        }
        Ok(out)
    }
}
