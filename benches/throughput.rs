//! RK4 steps·instances/s of the CPU reference and the WGSL kernel on the paper's 8-ball rotor
//! (criterion reports "elements/s" = steps·instances/s). `sweep-gpu bench` prints the same
//! measurements as one table; BENCHMARKS.md records them.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use std::sync::Arc;
use sweep_gpu::bench;
use sweep_gpu::engine::cpu::CpuBackend;
use sweep_gpu::engine::Backend;
use sweep_gpu::gpu::{measure_throughput, GpuContext, Precision};
use sweep_gpu::lyapunov::LyapunovMode;
use sweep_gpu::model::ContactLaw;

const STEPS_PER_REV: u32 = 256;

fn cpu(c: &mut Criterion) {
    let mut g = c.benchmark_group("cpu_f64_reference");
    g.sample_size(10);
    let (instances, revs) = (64usize, 8u32);
    g.throughput(Throughput::Elements(instances as u64 * revs as u64 * STEPS_PER_REV as u64));
    for law in [ContactLaw::PAPER_HERTZ, ContactLaw::PAPER_CUBIC] {
        g.bench_function(law.name(), |b| {
            b.iter(|| {
                bench::cpu(&CpuBackend as &dyn Backend, law, LyapunovMode::Off, instances, revs, STEPS_PER_REV).unwrap()
            })
        });
    }
    g.finish();
}

fn gpu(c: &mut Criterion) {
    let ctx = match GpuContext::from_env() {
        Ok(ctx) => Arc::new(ctx),
        Err(e) => {
            eprintln!("GPU benchmarks skipped: {e}");
            return;
        }
    };
    let mut g = c.benchmark_group(format!("gpu_{}", ctx.summary.name.split_whitespace().next().unwrap_or("adapter")));
    g.sample_size(10);
    let (instances, revs) = (16384usize, 4u64);
    g.throughput(Throughput::Elements(instances as u64 * revs * STEPS_PER_REV as u64));
    let mut precisions = vec![Precision::F32];
    if ctx.has_f64() {
        precisions.push(Precision::F64);
    }
    for p in precisions {
        g.bench_function(format!("hertz_{}", p.wgsl()), |b| {
            b.iter(|| measure_throughput(ctx.clone(), p, instances, revs, STEPS_PER_REV).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, cpu, gpu);
criterion_main!(benches);
