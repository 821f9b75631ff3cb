//! Throughput helper for benchmarks: RK4 steps·instances per second of a synthetic batch on the device.

use std::sync::Arc;
use std::time::Instant;

use super::batch::{BatchConfig, GpuBatch, GpuInstance};
use super::context::{GpuContext, GpuError};
use super::shader::Precision;
use crate::model::{Bearing, ContactLaw, System};

/// One throughput measurement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Throughput {
    pub precision: Precision,
    pub instances: usize,
    pub revolutions: u64,
    pub steps_per_rev: u32,
    /// Wall time of the timed run (pipeline already built and warmed) [s].
    pub seconds: f64,
    /// RK4 steps × instances per second.
    pub steps_instances_per_s: f64,
}

/// The paper's SKF 6312 rotor (docs/model.md §4 defaults, 2δ0 = 20 µm) with `law`.
pub fn reference_instance(law: ContactLaw, speed_rad_s: f64, steps_per_rev: u32) -> GpuInstance {
    GpuInstance::new(&System::paper_default(law), speed_rad_s, steps_per_rev)
}

/// Integrates `instances` lanes (Hertz, speeds spread over 200–900 rad/s) for `revolutions`
/// revolutions of `steps_per_rev` steps after a one-revolution warm-up, and times it.
pub fn measure_throughput(
    ctx: Arc<GpuContext>,
    precision: Precision,
    instances: usize,
    revolutions: u64,
    steps_per_rev: u32,
) -> Result<Throughput, GpuError> {
    let law = ContactLaw::PAPER_HERTZ;
    let inst: Vec<GpuInstance> = (0..instances)
        .map(|i| {
            let w = 200.0 + 700.0 * i as f64 / instances.max(2) as f64;
            reference_instance(law, w, steps_per_rev)
        })
        .collect();
    let states = vec![[0.0, 10e-6, 0.0, 0.0]; instances];
    let mut batch = GpuBatch::new(ctx, &inst, &states, BatchConfig::new(precision, Bearing::SKF_6312.cage_ratio(), 0))?;
    batch.run(1, 0)?;
    let t0 = Instant::now();
    batch.run(revolutions, 0)?;
    let seconds = t0.elapsed().as_secs_f64();
    let steps = instances as f64 * revolutions as f64 * steps_per_rev as f64;
    Ok(Throughput { precision, instances, revolutions, steps_per_rev, seconds, steps_instances_per_s: steps / seconds })
}
