//! Throughput measurements shared by `sweep-gpu bench` and `benches/`: RK4 steps·instances/s
//! and points/s of each backend on the paper's 8-ball rotor, and the `bench` table of them.

use crate::engine::{
    cpu::CpuBackend,
    simd::{CpuSimdBackend, Isa},
    Backend, Job, Lane, Schedule,
};
use crate::error::InputError;
use crate::gpu::{measure_throughput_with, GpuContext};
use crate::integrate::MAX_STEPS_PER_REV;
use crate::lyapunov::LyapunovMode;
use crate::model::{ContactLaw, Precision, System};
use crate::spec::{Direction, Point, Start};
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
            let point = Point {
                law_index: 0,
                speed_rad_s,
                clearance_um: 20.0,
                eccentricity_um: 20.0,
                mass_kg: 500.0,
                start: Start::Equilibrium,
            };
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

/// The CPU backends measured: the scalar f64 reference, and the vectorised path with every
/// vector instruction set this CPU has, widest first (an AVX-512 machine measures its AVX2
/// path too, which is what most laptops and workstations run).
pub fn cpu_backends() -> Vec<Box<dyn Backend>> {
    let simd = CpuSimdBackend::new();
    let mut out: Vec<Box<dyn Backend>> = vec![Box::new(CpuBackend)];
    for isa in [Isa::Avx512, Isa::Avx2] {
        if let Some(b) = simd.clone().with_isa(isa) {
            out.push(Box::new(b));
        }
    }
    if out.len() == 1 {
        out.push(Box::new(simd));
    }
    out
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

/// Bounds of `bench`'s arguments: instance counts per list and per count, revolutions, and
/// RK4 steps·instances per measurement.
pub const MAX_BENCH_SIZES: usize = 16;
pub const MAX_BENCH_INSTANCES: usize = 1 << 22;
pub const MAX_BENCH_REVS: u32 = 100_000;
pub const MAX_BENCH_STEPS: f64 = 1e11;

/// `sweep-gpu bench`: checks the arguments, then measures `which` backends (`cpu`, `gpu` or
/// `all`) for every law, Lyapunov mode and instance count, handing the machine line, the
/// [`header`] and each [`row`] to `emit` as they are measured.
pub fn table(
    instances: &[usize],
    revs: u32,
    steps_per_rev: u32,
    which: &str,
    emit: &mut dyn FnMut(&str),
) -> anyhow::Result<()> {
    if !["cpu", "gpu", "all"].contains(&which) {
        return Err(InputError::new("--backend", which, "must be cpu, gpu or all").into());
    }
    if !(2..=MAX_BENCH_REVS).contains(&revs) {
        return Err(InputError::new("--revs", revs, format!("must be an integer from 2 to {MAX_BENCH_REVS}")).into());
    }
    if !(8..=MAX_STEPS_PER_REV).contains(&steps_per_rev) {
        let allowed = format!("must be an integer from 8 to {MAX_STEPS_PER_REV}");
        return Err(InputError::new("--steps-per-rev", steps_per_rev, allowed).into());
    }
    if instances.is_empty() || instances.len() > MAX_BENCH_SIZES {
        let allowed = format!("must list 1 to {MAX_BENCH_SIZES} instance counts");
        return Err(InputError::new("--instances", format!("{} counts", instances.len()), allowed).into());
    }
    for &n in instances {
        if !(1..=MAX_BENCH_INSTANCES).contains(&n) {
            let allowed = format!("each count must be an integer from 1 to {MAX_BENCH_INSTANCES}");
            return Err(InputError::new("--instances", n, allowed).into());
        }
        let steps = n as f64 * revs as f64 * steps_per_rev as f64;
        if steps > MAX_BENCH_STEPS {
            return Err(InputError::new(
                "--instances",
                n,
                format!(
                    "× --revs {revs} × --steps-per-rev {steps_per_rev} = {steps:.3e} RK4 steps·instances per \
                     measurement; at most {MAX_BENCH_STEPS:.0e} (minutes on the CPU)"
                ),
            )
            .into());
        }
    }
    emit(&format!(
        "machine: {} logical CPUs; sweep-gpu {}",
        std::thread::available_parallelism().map_or(1, |n| n.get()),
        env!("CARGO_PKG_VERSION")
    ));
    emit(&header());
    if which != "gpu" {
        for backend in cpu_backends() {
            for law in [ContactLaw::PAPER_HERTZ, ContactLaw::PAPER_CUBIC] {
                for lyap in [LyapunovMode::Off, LyapunovMode::Largest, LyapunovMode::Spectrum] {
                    for &n in instances {
                        emit(&row(&cpu(backend.as_ref(), law, lyap, n, revs, steps_per_rev)?));
                    }
                }
            }
        }
    }
    if which != "cpu" {
        match GpuContext::from_env() {
            Ok(ctx) => {
                let ctx = Arc::new(ctx);
                let mut precisions = vec![Precision::F32];
                if ctx.has_f64() {
                    precisions.push(Precision::F64);
                }
                for p in precisions {
                    for lyap in [LyapunovMode::Off, LyapunovMode::Largest, LyapunovMode::Spectrum] {
                        for &n in instances {
                            let m = gpu(ctx.clone(), p, lyap, n, revs as u64, steps_per_rev)?;
                            emit(&row(&m));
                        }
                    }
                }
            }
            Err(e) if which == "gpu" => {
                return Err(InputError::new("--backend", "gpu", format!("needs an adapter: {e}")).into())
            }
            Err(e) => emit(&format!("(no GPU measured: {e})")),
        }
    }
    Ok(())
}
