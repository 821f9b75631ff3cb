//! Helpers shared by the integration tests.
#![allow(dead_code)]

use sweep_gpu::engine::{self, Backend, PointResult};
use sweep_gpu::spec::{parse, Spec};

/// Parses a spec from text (panics with the error: test setup).
pub fn spec(text: &str) -> Spec {
    parse(text, "test.toml").unwrap_or_else(|e| panic!("{e}"))
}

/// Plans, runs and summarises a spec on `backend`.
pub fn run(spec: &Spec, backend: &dyn Backend) -> Vec<PointResult> {
    let lanes = engine::plan(spec);
    let s = engine::schedule(spec);
    let raws = backend.run(&lanes, &s, &|_| {}).unwrap();
    engine::summarize(&lanes, raws, &s, false).unwrap()
}

/// x half peak-to-peak in µm of a result.
pub fn x_amp_um(r: &PointResult) -> f64 {
    r.steady.as_ref().and_then(|s| s.x.half_peak_to_peak).expect("a finished point") * 1e6
}

/// Relative difference `|a − b| / |b|`.
pub fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}
