//! Throughput measurements shared by `sweep-gpu bench` and `benches/`: RK4 steps·instances/s
//! and points/s of each backend on the paper's 8-ball rotor.

use crate::engine::{cpu::CpuBackend, simd::CpuSimdBackend, Backend, Job, Lane, Schedule};
use crate::gpu::{measure_throughput_with, GpuContext, Precision};
use crate::lyapunov::LyapunovMode;
use crate::model::{ContactLaw, System};
use crate::spec::{Direction, Point};
use std::sync::Arc;
use std::time::Instant;

/// One measured configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct Measurement {
    pub backend: String,
    pub law: &'static str,
    /// Lyapunov exponents carried: `off`, `largest`, `spectrum`.
    pub lyapunov: &'static str,
    pub instances: usize,
    pub steps_per_rev: u32,
    pub revolutions: u64,
    pub seconds: f64,
    pub steps_instances_per_s: f64,
    pub points_per_s: f64,
}

/// Independent lanes of the paper's rotor (2δ0 = 20 µm, m = 500 kg, e = 20 µm) with speeds
/// spread over 200–900 rad/s, all at `steps_per_rev`.
pub fn lanes(law: ContactLaw, instances: usize, steps_per_rev: u32) -> Vec<Lane> {
    let system = System::paper_default(law);
    (0..instances)
        .map(|i| {
            let speed_rad_s = 200.0 + 700.0 * i as f64 / instances.max(2) as f64;
            let point = Point { law_index: 0, speed_rad_s, clearance_um: 20.0, eccentricity_um: 20.0, mass_kg: 500.0 };
            Lane { direction: Direction::None, jobs: vec![Job { point, system, steps_per_rev }] }
        })
        .collect()
}

/// Times a CPU backend on `instances` points of `revolutions` (even) revolutions each, half
/// transient and half record, with fixed transients and the `lyapunov` tangent vectors.
pub fn cpu(
    backend: &dyn Backend,
    law: ContactLaw,
    lyapunov: LyapunovMode,
    instances: usize,
    revolutions: u32,
    steps_per_rev: u32,
) -> anyhow::Result<Measurement> {
    let lanes = lanes(law, instances, steps_per_rev);
    let half = (revolutions / 2).max(1);
    let schedule = Schedule { window_revs: half, lyapunov, ..Schedule::new(half, 0, half, 32) }.fixed();
    let revolutions = 2 * half;
    let t0 = Instant::now();
    backend.run(&lanes, &schedule, &|_| {})?;
    let seconds = t0.elapsed().as_secs_f64();
    let steps = instances as f64 * revolutions as f64 * steps_per_rev as f64;
    Ok(Measurement {
        backend: backend.describe(),
        law: law.name(),
        lyapunov: lyapunov.name(),
        instances,
        steps_per_rev,
        revolutions: revolutions as u64,
        seconds,
        steps_instances_per_s: steps / seconds,
        points_per_s: instances as f64 / seconds,
    })
}

/// Times the GPU kernel (Hertz) on `instances` lanes of `revolutions` revolutions, carrying the
/// `lyapunov` tangent vectors.
pub fn gpu(
    ctx: Arc<GpuContext>,
    precision: Precision,
    lyapunov: LyapunovMode,
    instances: usize,
    revolutions: u64,
    steps_per_rev: u32,
) -> anyhow::Result<Measurement> {
    let name = ctx.summary.name.clone();
    let t = measure_throughput_with(ctx, precision, lyapunov, instances, revolutions, steps_per_rev)?;
    Ok(Measurement {
        backend: format!("gpu {} {}", name, precision.wgsl()),
        law: "hertz",
        lyapunov: lyapunov.name(),
        instances,
        steps_per_rev,
        revolutions,
        seconds: t.seconds,
        steps_instances_per_s: t.steps_instances_per_s,
        points_per_s: instances as f64 / t.seconds,
    })
}

/// The CPU backends measured: the scalar f64 reference and the vectorised default.
pub fn cpu_backends() -> Vec<Box<dyn Backend>> {
    vec![Box::new(CpuBackend), Box::new(CpuSimdBackend::new())]
}

/// A table row.
pub fn row(m: &Measurement) -> String {
    format!(
        "{:<44} {:<6} {:<8} {:>9} {:>6} {:>6} {:>9.3} {:>12.3e} {:>11.1}",
        m.backend,
        m.law,
        m.lyapunov,
        m.instances,
        m.steps_per_rev,
        m.revolutions,
        m.seconds,
        m.steps_instances_per_s,
        m.points_per_s
    )
}

/// The table header matching [`row`].
pub fn header() -> String {
    format!(
        "{:<44} {:<6} {:<8} {:>9} {:>6} {:>6} {:>9} {:>12} {:>11}",
        "backend", "law", "lyapunov", "instances", "N/rev", "revs", "seconds", "steps·inst/s", "points/s"
    )
}
