//! The GPU backend: lanes of a plan integrated by the WGSL kernel window by window, state and
//! tangent vectors kept on the device, finished lanes dropped from the batch as they pile up.

use super::settle::{Fed, Settler};
use super::{Backend, FailureKind, Lane, PlanTotals, Raw, Schedule};
use crate::gpu::sizing::memory_plan;
use crate::gpu::{measure_throughput_with, BatchConfig, GpuBatch, GpuContext, GpuInstance, LaneResult};
use crate::model::Precision;
use crate::observe::Extremes;
use crate::spec::Spec;
use anyhow::{Context, Result};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// Compaction rule: after a window, when at least this fraction of the batch's lanes is done
/// (an independent lane after its record, a continuation lane after its last speed), the batch
/// is rewritten with the live lanes only ([`GpuBatch::retain`]). Done lanes would otherwise
/// keep integrating, idle, in every dispatch; a quarter bounds that waste below 25 % of a
/// dispatch, while the rewrite (a read-back and upload of the live lanes' states and tangent
/// vectors, no integration) happens at most about log(lanes)/log(4/3) times per run.
pub const COMPACT_IDLE_FRACTION: f64 = 0.25;

/// Integrates lanes on a wgpu adapter in the chosen precision.
pub struct GpuBackend {
    pub ctx: Arc<GpuContext>,
    pub precision: Precision,
    /// Test hook: cap on lanes per sub-batch (None: the adapter's limits).
    pub max_lanes_per_sub_batch: Option<usize>,
    /// Drop done lanes from the batch by [`COMPACT_IDLE_FRACTION`] (default; `false` is a test
    /// hook: the done lanes then ride along idle, as the results must not depend on it).
    pub compact: bool,
    /// Lane-windows dispatched (lanes in the batch, summed over windows) since creation: the
    /// work compaction saves.
    pub lane_windows: AtomicU64,
}

impl GpuBackend {
    pub fn new(ctx: Arc<GpuContext>, precision: Precision) -> Self {
        GpuBackend { ctx, precision, max_lanes_per_sub_batch: None, compact: true, lane_windows: AtomicU64::new(0) }
    }

    /// The label stored with every point this backend integrated.
    fn label(&self) -> String {
        format!("gpu:{}:{}", self.ctx.summary.name, self.precision.wgsl())
    }

    /// The window a lane result describes, from revolution `first_rev`.
    fn window(&self, r: LaneResult, first_rev: u64) -> Raw {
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
            log_growth: r.log_growth,
            final_state: r.final_state,
            failure,
            ..Raw::window(first_rev, &self.label())
        }
    }
}

impl Backend for GpuBackend {
    fn precision(&self) -> Precision {
        self.precision
    }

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

    /// Every lane on the device at once, window by window: after each window the host feeds
    /// every live lane's [`Settler`] (its log growths included, so λ1 is the CPU's); a lane
    /// whose point is done moves on to its next speed (continuation: from the state and tangent
    /// vectors reached, or after a failure from the equilibrium with fresh tangents) or, at the
    /// end of its lane, is done; done lanes are dropped by [`COMPACT_IDLE_FRACTION`].
    fn run(&self, lanes: &[Lane], s: &Schedule, progress: &(dyn Fn(u64) + Sync)) -> Result<Vec<Vec<Raw>>> {
        let Some(first) = lanes.first() else { return Ok(Vec::new()) };
        let kappa = first.jobs[0].system.bearing.cage_ratio();
        let mut config = BatchConfig::new(self.precision, kappa, s.record_samples_per_rev);
        config.max_lanes_per_sub_batch = self.max_lanes_per_sub_batch;
        config.lyapunov = s.lyapunov;
        let instance = |l: &Lane, i: usize| {
            let j = &l.jobs[i];
            GpuInstance::new(&j.system, j.point.speed_rad_s, j.steps_per_rev)
        };
        // Batch lane `b` integrates `lanes[slots[b]]`; `instances` is in batch order.
        let mut slots: Vec<usize> = (0..lanes.len()).collect();
        let mut instances: Vec<GpuInstance> = lanes.iter().map(|l| instance(l, 0)).collect();
        let starts: Vec<[f64; 4]> = lanes.iter().map(|l| l.jobs[0].start_state()).collect();
        let mut batch = GpuBatch::new(self.ctx.clone(), &instances, &starts, config)
            .with_context(|| format!("setting up {} GPU lanes", lanes.len()))?;
        let mut out: Vec<Vec<Raw>> = lanes.iter().map(|l| Vec::with_capacity(l.jobs.len())).collect();
        let mut settlers: Vec<Option<Settler>> =
            lanes.iter().map(|l| Some(Settler::new(&l.jobs[0], true, s))).collect();
        let window = s.window_revs.max(1) as u64;
        let mut pass = 0;
        while settlers.iter().any(Option::is_some) {
            pass += 1;
            let first_rev = batch.revolutions_done();
            let results = batch.run(0, window).with_context(|| format!("GPU window {pass}"))?;
            self.lane_windows.fetch_add(slots.len() as u64, Ordering::Relaxed);
            let (mut moved, mut restart) = (false, Vec::new());
            for (b, r) in results.into_iter().enumerate() {
                let li = slots[b];
                let Some(settler) = settlers[li].as_mut() else { continue };
                let Fed::Done(raw) = settler.feed(self.window(r, first_rev)) else { continue };
                let failed = raw.failure.is_some();
                out[li].push(*raw);
                progress(1);
                let next = out[li].len();
                settlers[li] = (next < lanes[li].jobs.len()).then(|| {
                    instances[b] = instance(&lanes[li], next);
                    moved = true;
                    if failed {
                        restart.push(b);
                    }
                    Settler::new(&lanes[li].jobs[next], false, s)
                });
            }
            if moved {
                batch.set_instances(&instances)?;
            }
            if !restart.is_empty() {
                // A lane that failed restarts from the equilibrium at its new point with fresh
                // tangent vectors at its new speed (as on the CPU).
                let states: Vec<[f64; 4]> =
                    restart.iter().map(|&b| lanes[slots[b]].jobs[out[slots[b]].len()].start_state()).collect();
                batch.restart_lanes(&restart, &states)?;
            }
            let live: Vec<usize> = (0..slots.len()).filter(|&b| settlers[slots[b]].is_some()).collect();
            let idle = slots.len() - live.len();
            if self.compact && !live.is_empty() && idle as f64 >= COMPACT_IDLE_FRACTION * slots.len() as f64 {
                batch.retain(&live)?;
                slots = live.iter().map(|&b| slots[b]).collect();
                instances = live.iter().map(|&b| instances[b]).collect();
            }
        }
        Ok(out)
    }

    /// The adapter and sub-batches `spec`'s plan would get, the device memory of one
    /// sub-batch ([`memory_plan`]), and a time from a short probe run of as many lanes as the
    /// plan has (capped at 65536).
    fn estimate(&self, spec: &Spec, totals: &PlanTotals) -> String {
        let n_lanes = usize::try_from(totals.lanes).unwrap_or(usize::MAX);
        let (max_steps_per_rev, total_steps) = (totals.max_steps_per_rev, totals.steps());
        let lyapunov = spec.integration.lyapunov;
        let config = BatchConfig {
            lyapunov,
            ..BatchConfig::new(self.precision, spec.bearing.cage_ratio(), spec.integration.record_samples_per_rev)
        };
        let limits = self.ctx.device.limits();
        let (sizing, bytes) = match memory_plan(&limits, n_lanes, &config, max_steps_per_rev) {
            Ok(p) => p,
            Err(e) => return format!("gpu {}: cannot run this plan ({e})", self.ctx.summary.name),
        };
        let probe =
            measure_throughput_with(self.ctx.clone(), self.precision, lyapunov, n_lanes.clamp(64, 65536), 2, 64);
        let estimate = match probe {
            Ok(t) => format!(
                "estimated {:.1}–{:.1} s at {:.2e} steps/s (probe, lyapunov = {})",
                total_steps.0 as f64 / t.steps_instances_per_s,
                total_steps.1 as f64 / t.steps_instances_per_s,
                t.steps_instances_per_s,
                lyapunov.name()
            ),
            Err(e) => format!("probe failed: {e}"),
        };
        format!(
            "gpu {} ({} kernel): {} sub-batch(es) of {} lanes, {:.1} MB device memory each, {} revolutions per dispatch; {}",
            self.ctx.summary.name,
            self.precision.wgsl(),
            sizing.sub_batches,
            sizing.lanes_per_sub_batch,
            bytes as f64 / 1e6,
            sizing.revs_per_dispatch,
            estimate
        )
    }
}
