//! The CPU sweep engine: continuation branches and jumps, bit-identity with the
//! single-trajectory integrator, thread-count independence, failure isolation.

mod common;
use common::*;
use sweep_gpu::engine::cpu::CpuBackend;
use sweep_gpu::integrate::Trajectory;
use sweep_gpu::spec::Direction;
use sweep_gpu::statics::equilibrium;

const CONTINUATION: &str = r#"
mode = "continuation"
direction = "both"
[laws]
enabled = ["hertz"]
[axes]
speed_rad_s = { from = 300, to = 850, steps = 12 }
clearance_um = 20
[integration]
transient_revs = 300
settle_revs = 100
record_revs = 32
[output]
dir = "unused"
"#;

#[test]
fn run_up_and_run_down_agree_below_the_resonance_and_jump_above_it() {
    let spec = spec(CONTINUATION);
    let res = run(&spec, &CpuBackend);
    let branch = |d: Direction| {
        let mut v: Vec<(f64, f64)> =
            res.iter().filter(|r| r.direction == d).map(|r| (r.job.point.speed_rad_s, x_amp_um(r))).collect();
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
        v
    };
    let (up, down) = (branch(Direction::Up), branch(Direction::Down));
    assert_eq!(up.len(), 12);
    let mut agree = 0;
    let mut jump = 0;
    for ((w, a_up), (_, a_down)) in up.iter().zip(&down) {
        if *w <= 450.0 {
            assert!(rel(*a_up, *a_down) < 0.02, "{w} rad/s: up {a_up:.2} µm vs down {a_down:.2} µm");
            agree += 1;
        }
        if (650.0..=800.0).contains(w) {
            // Hard-spring hysteresis: run-up stays on the large branch, run-down on the small.
            assert!(a_up / a_down > 3.0, "{w} rad/s: up {a_up:.2} µm vs down {a_down:.2} µm");
            jump += 1;
        }
    }
    assert_eq!((agree, jump), (4, 4));
}

#[test]
fn independent_points_match_the_single_trajectory_integrator_bit_for_bit() {
    let spec = spec(
        r#"
[laws]
enabled = ["hertz", "cubic"]
[axes]
speed_rad_s = [350, 720]
[integration]
settle = "fixed"
transient_revs = 48
record_revs = 16
[output]
dir = "unused"
"#,
    );
    let res = run(&spec, &CpuBackend);
    assert_eq!(res.len(), 4);
    for r in &res {
        let sys = r.job.system;
        let eq = equilibrium(&sys, 0.0).unwrap();
        let mut t = Trajectory::new(&sys, r.job.point.speed_rad_s, r.job.steps_per_rev, [eq.x_m, eq.y_m, 0.0, 0.0]);
        t.run(48, |_| {}).unwrap();
        let mut strobe = Vec::new();
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        t.run(16, |v| {
            if v.step == 0 {
                strobe.push(*v.state);
            }
            lo = lo.min(v.state[0]);
            hi = hi.max(v.state[0]);
        })
        .unwrap();
        assert_eq!(r.strobe, strobe, "strobe points differ");
        let x = r.steady.unwrap().x;
        assert_eq!(x.half_peak_to_peak.unwrap().to_bits(), (0.5 * (hi - lo)).to_bits());
    }
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let spec = spec(CONTINUATION);
    let two = run(&spec, &CpuBackend);
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap().install(|| run(&spec, &CpuBackend));
    assert_eq!(one, two);
}

#[test]
fn a_diverging_point_is_flagged_and_the_others_finish() {
    // e = 2 mm at 1000 rad/s pushes the cubic law past 2.26 mm where its force turns
    // negative: the shaft leaves the bearing. Hertz keeps it.
    let spec = spec(
        r#"
[laws]
enabled = ["hertz", "cubic"]
[axes]
speed_rad_s = [300, 1000]
eccentricity_um = 2000
[integration]
transient_revs = 50
record_revs = 16
[output]
dir = "unused"
"#,
    );
    let res = run(&spec, &CpuBackend);
    let failed: Vec<_> = res.iter().filter(|r| r.failure.is_some()).collect();
    assert_eq!(failed.len(), 1, "statuses: {:?}", res.iter().map(|r| r.status()).collect::<Vec<_>>());
    assert_eq!((failed[0].job.system.law.name(), failed[0].job.point.speed_rad_s), ("cubic", 1000.0));
    assert_eq!(failed[0].status(), "diverged");
    assert!(failed[0].steady.is_none());
    for r in res.iter().filter(|r| r.failure.is_none()) {
        assert!(x_amp_um(r) > 0.0);
    }
    // The diverged point carries no deformation claim.
    assert!(!failed[0].validity_exceeded);
}

#[test]
fn leaving_the_cubic_fit_range_is_flagged() {
    // Without its negative cubic term the law stays monotonic, so the shaft survives 2 mm of
    // unbalance at 1000 rad/s while its balls deform far past the fit's 1000 µm.
    let spec = spec(
        r#"
[laws]
enabled = ["cubic"]
cubic_a_n_per_m3 = 0
[axes]
speed_rad_s = [200, 1000]
eccentricity_um = 2000
[integration]
transient_revs = 50
record_revs = 16
[output]
dir = "unused"
"#,
    );
    let res = run(&spec, &CpuBackend);
    let (slow, fast) = (&res[0], &res[1]);
    assert!(slow.failure.is_none() && fast.failure.is_none());
    assert!(slow.max_deformation_m < 1000e-6 && !slow.validity_exceeded, "{}", slow.max_deformation_m);
    assert!(fast.max_deformation_m > 1000e-6 && fast.validity_exceeded, "{}", fast.max_deformation_m);
}

/// Hertz has no deformation range, but its contact pressure is bounded: 2 mm of unbalance at
/// 1000 rad/s loads a ball far beyond ISO 76's 4200 MPa, and the row says so; raising
/// `bearing.contact_pressure_limit_mpa` clears the flag, the pressure itself unchanged.
#[test]
fn a_hertz_point_above_the_contact_pressure_limit_is_flagged_whatever_its_deformation() {
    let text = |limit: &str| {
        format!(
            r#"
[bearing]
contact_pressure_limit_mpa = {limit}
[laws]
enabled = ["hertz"]
[axes]
speed_rad_s = [200, 1000]
eccentricity_um = [20, 2000]
[integration]
transient_revs = 50
record_revs = 16
[output]
dir = "unused"
"#
        )
    };
    let res = run(&spec(&text("4200")), &CpuBackend);
    let contacts = sweep_gpu::model::contact::BallContacts::of(&sweep_gpu::model::Bearing::SKF_6312);
    for r in &res {
        assert!(r.failure.is_none());
        let q = r.job.system.law.force(r.max_deformation_m);
        assert_eq!(r.max_contact_pressure_pa, contacts.max_pressure_pa(q), "one law function, one contact model");
        assert!(!r.limits_exceeded.deformation_range, "Hertz declares no deformation range");
        assert_eq!(r.limits_exceeded.contact_pressure, r.max_contact_pressure_pa > 4200e6);
        assert_eq!(r.validity_exceeded, r.limits_exceeded.contact_pressure);
    }
    let gentle = res.iter().find(|r| r.job.point.speed_rad_s == 200.0 && r.job.point.eccentricity_um == 20.0).unwrap();
    let violent =
        res.iter().find(|r| r.job.point.speed_rad_s == 1000.0 && r.job.point.eccentricity_um == 2000.0).unwrap();
    assert!(
        gentle.max_contact_pressure_pa > 1e9 && gentle.max_contact_pressure_pa < 4200e6,
        "{}",
        gentle.max_contact_pressure_pa
    );
    assert!(
        violent.max_contact_pressure_pa > 4200e6 && violent.validity_exceeded,
        "{}",
        violent.max_contact_pressure_pa
    );
    let relaxed = run(&spec(&text("1e6")), &CpuBackend);
    let again = relaxed.iter().find(|r| r.job.point == violent.job.point).unwrap();
    assert_eq!(again.max_contact_pressure_pa, violent.max_contact_pressure_pa);
    assert!(!again.validity_exceeded);
}

#[test]
fn a_sweep_run_in_small_chunks_writes_the_same_tables() {
    let dir = tempfile::tempdir().unwrap();
    let mut spec = spec(CONTINUATION);
    spec.output.figures = false;
    spec.output.dir = dir.path().join("one");
    sweep_gpu::sweep::run_chunked(&spec, true, u64::MAX).unwrap();
    spec.output.dir = dir.path().join("many");
    // A budget below one lane's records: every lane is its own chunk.
    sweep_gpu::sweep::run_chunked(&spec, true, 1).unwrap();
    for f in ["points.csv", "poincare.csv"] {
        let a = std::fs::read(dir.path().join("one").join(f)).unwrap();
        let b = std::fs::read(dir.path().join("many").join(f)).unwrap();
        assert!(a == b, "{f} differs");
    }
}

/// A backend whose device is lost after its first chunk.
struct LostDevice(std::sync::atomic::AtomicUsize);

impl sweep_gpu::engine::Backend for LostDevice {
    fn describe(&self) -> String {
        "gpu (test device)".into()
    }
    fn precision(&self) -> sweep_gpu::model::Precision {
        sweep_gpu::model::Precision::F32
    }
    fn run(
        &self,
        lanes: &[sweep_gpu::engine::Lane],
        s: &sweep_gpu::engine::Schedule,
        progress: &(dyn Fn(u64) + Sync),
    ) -> anyhow::Result<Vec<Vec<sweep_gpu::engine::Raw>>> {
        if self.0.fetch_add(1, std::sync::atomic::Ordering::SeqCst) > 0 {
            anyhow::bail!("device lost");
        }
        let mut raws = CpuBackend.run(lanes, s, progress)?;
        raws.iter_mut().flatten().for_each(|r| r.backend = "gpu:test".into());
        Ok(raws)
    }
}

#[test]
fn under_auto_a_gpu_fault_moves_the_remaining_work_to_the_cpu() {
    let dir = tempfile::tempdir().unwrap();
    let mut spec = spec(CONTINUATION);
    spec.output.figures = false;
    // A directory inside the temporary one: a run stages beside its output directory.
    spec.output.dir = dir.path().join("run");
    let backend = Box::new(LostDevice(Default::default()));
    // One lane per chunk: the first (run-up) lane runs on the "GPU", the run-down on the CPU.
    let summary = sweep_gpu::sweep::run_on(&spec, backend, vec![], true, 1).unwrap();
    assert!(summary.contains("24 rows (0 failed)"), "{summary}");
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(spec.output.dir.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["points_by_backend"]["gpu:test"], 12);
    // The fallback is the vectorised CPU path, which now takes continuation lanes too.
    assert_eq!(m["points_by_backend"]["cpu-simd"], 12, "{}", m["points_by_backend"]);
    assert!(m["notes"][0].as_str().unwrap().contains("device lost"), "{}", m["notes"]);
    assert!(m["backend"].as_str().unwrap().starts_with("gpu (test device) then cpu"), "{}", m["backend"]);
    assert_eq!(m["precision"], "f32 then f64");
    let mut spec_gpu = spec.clone();
    spec_gpu.backend = sweep_gpu::spec::BackendChoice::Gpu;
    let err = sweep_gpu::sweep::run_on(&spec_gpu, Box::new(LostDevice(Default::default())), vec![], true, 1);
    assert!(err.unwrap_err().to_string().contains("device lost"), "backend = gpu does not fall back");
    // The chunk finished before the fault stays staged for `run --resume`.
    let journal = std::fs::read_to_string(dir.path().join(".run.staging/journal.jsonl")).unwrap();
    assert_eq!(journal.lines().count(), 1);
}
