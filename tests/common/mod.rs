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
    engine::summarize(&lanes, raws, &s, sweep_gpu::spec::Spectra::Off).unwrap()
}

/// x half peak-to-peak in µm of a result.
pub fn x_amp_um(r: &PointResult) -> f64 {
    r.steady.as_ref().and_then(|s| s.x.half_peak_to_peak).expect("a finished point") * 1e6
}

/// Relative difference `|a − b| / |b|`.
pub fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// Every file under `dir` but manifest.json and report.html (both carry the run's id and
/// times), relative path → bytes.
pub fn files(dir: &std::path::Path) -> std::collections::BTreeMap<String, Vec<u8>> {
    let mut out = std::collections::BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display())) {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().to_str().unwrap().to_string();
                if rel != "manifest.json" && rel != "report.html" {
                    out.insert(rel, std::fs::read(&p).unwrap());
                }
            }
        }
    }
    out
}

/// `dir/manifest.json` as JSON.
pub fn manifest(dir: &std::path::Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap()
}

/// A manifest less what differs between two runs of one spec by nature: when, where, from
/// which command, into which directory, in how many chunks or shards.
pub fn stable_manifest(mut m: serde_json::Value) -> serde_json::Value {
    let o = m.as_object_mut().unwrap();
    for k in [
        "run_id",
        "command_line",
        "started_utc",
        "finished_utc",
        "host",
        "history",
        "wall_time_s",
        "timings",
        "overrides",
        "spec_toml",
        "spec_path",
        "chunks",
    ] {
        assert!(o.remove(k).is_some(), "manifest has `{k}`");
    }
    o.remove("merged_from");
    o["spec"]["output"].as_object_mut().unwrap().remove("dir");
    m
}

/// Asserts that run directories `a` and `b` hold the same files byte for byte (the manifests
/// equal but for [`stable_manifest`]'s fields), figures included.
pub fn assert_same_run(a: &std::path::Path, b: &std::path::Path) {
    let (fa, fb) = (files(a), files(b));
    assert_eq!(
        fa.keys().collect::<Vec<_>>(),
        fb.keys().collect::<Vec<_>>(),
        "same files in {} and {}",
        a.display(),
        b.display()
    );
    for (k, v) in &fa {
        assert!(v == &fb[k], "{k} differs between {} and {}", a.display(), b.display());
    }
    assert!(fa.contains_key("points.csv"));
    // The tests' runs are small, so `output.format = "auto"` writes Parquet beside the CSV: every
    // byte-identity of a resumed, merged or rerun run holds for the Parquet files too.
    assert!(fa.contains_key("points.parquet"), "no points.parquet in {}", a.display());
    assert_eq!(
        stable_manifest(manifest(a)),
        stable_manifest(manifest(b)),
        "manifests of {} and {}",
        a.display(),
        b.display()
    );
}

/// The header and records of the CSV file `path`.
pub fn csv(path: &std::path::Path) -> (Vec<String>, Vec<csv::StringRecord>) {
    let mut r = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let header = r.headers().unwrap().iter().map(str::to_string).collect();
    (header, r.records().map(Result::unwrap).collect())
}
