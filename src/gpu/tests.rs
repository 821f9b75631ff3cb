//! Tests of the GPU core against the crate's f64 reference integrator (observables, tangent vectors, log growths and exponents), plus layout, validation, sizing, lane retention and health checks.

use std::sync::Arc;

use super::batch::*;
use super::context::{GpuContext, GpuError};
use super::layout::*;
use super::shader::*;

use crate::model::{ContactLaw, Precision};

const KAPPA: f64 = 36.81 / (36.81 + 58.835);
const HERTZ: ContactLaw = ContactLaw::PAPER_HERTZ;
const CUBIC: ContactLaw = ContactLaw::PAPER_CUBIC;

// ---------------------------------------------------------------- reference

/// The crate's f64 reference integrator ([`crate::integrate::Trajectory`]) collecting what
/// the device collects.
mod reference {
    use super::super::batch::{CoordStats, GpuInstance, LaneResult};
    use crate::integrate::Trajectory;
    use crate::model::{Bearing, Rotor, System};

    /// Integrates from revolution `r0` (absolute), `transient` + `record` revolutions.
    pub fn run(
        p: &GpuInstance,
        kappa: f64,
        samples_per_rev: u32,
        state: [f64; 4],
        r0: u64,
        transient: u64,
        record: u64,
    ) -> LaneResult {
        run_with_tangents(p, kappa, samples_per_rev, state, Vec::new(), r0, transient, record).0
    }

    /// The system of an instance (SKF 6312 geometry with the instance's ball count).
    pub fn system(p: &GpuInstance) -> System {
        System {
            bearing: Bearing { n_balls: p.n_balls, ..Bearing::SKF_6312 },
            law: p.law,
            rotor: Rotor {
                mass_kg: p.mass_kg,
                damping_n_s_per_m: p.damping_n_s_per_m,
                eccentricity_m: p.eccentricity_m,
                gravity_m_s2: p.gravity_m_s2,
            },
            radial_clearance_m: 2.0 * p.half_clearance_m,
        }
    }

    /// The static equilibrium of an instance at rest (the engine's start state).
    pub fn equilibrium(p: &GpuInstance) -> [f64; 4] {
        let eq = crate::statics::equilibrium(&system(p), 0.0).expect("an equilibrium");
        [eq.x_m, eq.y_m, 0.0, 0.0]
    }

    /// [`run`] carrying the tangent vectors `tangents` (log growths of the record revolutions
    /// in `log_growth`), and the tangent vectors at the end.
    #[allow(clippy::too_many_arguments)]
    pub fn run_with_tangents(
        p: &GpuInstance,
        kappa: f64,
        samples_per_rev: u32,
        state: [f64; 4],
        tangents: Vec<[f64; 4]>,
        r0: u64,
        transient: u64,
        record: u64,
    ) -> (LaneResult, Vec<[f64; 4]>) {
        let system = system(p);
        assert_eq!(kappa, system.bearing.cage_ratio(), "the reference uses the SKF 6312 cage ratio");
        let mut t = Trajectory::new(&system, p.speed_rad_s, p.steps_per_rev, state);
        t.rev = r0;
        t.tangents = tangents;
        let empty = CoordStats { min_m: f64::MAX, max_m: -f64::MAX, ..Default::default() };
        let mut out = LaneResult { x: empty, y: empty, ..Default::default() };
        let stride = p.steps_per_rev.checked_div(samples_per_rev).unwrap_or(0);
        let result = t.run(transient, |_| {}).and_then(|()| {
            t.log_growth.clear();
            t.run(record, |v| {
                let st = *v.state;
                if v.step == 0 {
                    out.poincare.push(st);
                }
                if stride > 0 && v.step % stride == 0 {
                    out.record.push([st[0], st[1]]);
                }
                for (c, x) in [(&mut out.x, st[0]), (&mut out.y, st[1])] {
                    c.min_m = c.min_m.min(x);
                    c.max_m = c.max_m.max(x);
                    c.sum_m += x;
                    c.count += 1;
                }
                out.max_deformation_m = out.max_deformation_m.max(v.max_deformation_m);
            })
        });
        out.health.diverged = result.is_err();
        out.final_state = t.state;
        out.log_growth = std::mem::take(&mut t.log_growth);
        (out, t.tangents)
    }
}

// ---------------------------------------------------------------- helpers

/// The shared test device, or None (test skipped) when there is no adapter.
fn ctx() -> Option<Arc<GpuContext>> {
    super::context::test_context(false)
}

/// The shared test device if it has SHADER_F64, else None (test skipped).
fn ctx_f64() -> Option<Arc<GpuContext>> {
    super::context::test_context(true)
}

fn instance(law: ContactLaw, w: f64) -> GpuInstance {
    GpuInstance {
        law,
        mass_kg: 500.0,
        damping_n_s_per_m: 5000.0,
        eccentricity_m: 20e-6,
        gravity_m_s2: 9.81,
        half_clearance_m: 10e-6,
        speed_rad_s: w,
        n_balls: 8,
        steps_per_rev: 256,
    }
}

/// `count` instances alternating Hertz / cubic over 200–900 rad/s.
fn sweep(count: usize) -> Vec<GpuInstance> {
    (0..count)
        .map(|i| {
            let w = 200.0 + 700.0 * i as f64 / (count - 1).max(1) as f64;
            instance(if i % 2 == 0 { HERTZ } else { CUBIC }, w)
        })
        .collect()
}

fn start_states(n: usize) -> Vec<[f64; 4]> {
    vec![[0.0, 10e-6, 0.0, 0.0]; n]
}

fn config(p: Precision, s: u32) -> BatchConfig {
    BatchConfig::new(p, KAPPA, s)
}

/// |a − b| / max(|b|, scale).
fn rel(a: f64, b: f64, scale: f64) -> f64 {
    (a - b).abs() / b.abs().max(scale).max(1e-300)
}

struct Worst {
    minmax: f64,
    mean: f64,
    hpp: f64,
    poincare: f64,
}

/// Worst relative deviations of GPU observables from the reference; the scale of a coordinate
/// is max(|min|, |max|) (so means near zero are judged against the motion's size).
fn compare(gpu: &LaneResult, r: &LaneResult) -> Worst {
    let mut w = Worst { minmax: 0.0, mean: 0.0, hpp: 0.0, poincare: 0.0 };
    for (g, c) in [(&gpu.x, &r.x), (&gpu.y, &r.y)] {
        assert_eq!(g.count, c.count, "sample count");
        let scale = c.min_m.abs().max(c.max_m.abs());
        w.minmax = w.minmax.max(rel(g.min_m, c.min_m, scale)).max(rel(g.max_m, c.max_m, scale));
        w.mean = w.mean.max(rel(g.mean_m(), c.mean_m(), scale));
        w.hpp = w.hpp.max(rel(g.half_peak_to_peak_m(), c.half_peak_to_peak_m(), 0.0));
    }
    let scale = r.x.max_m.abs().max(r.y.max_m.abs());
    for (a, b) in gpu.poincare.iter().zip(&r.poincare) {
        for q in 0..2 {
            w.poincare = w.poincare.max(rel(a[q], b[q], scale));
        }
    }
    w
}

// ---------------------------------------------------------------- pure (no adapter)

#[test]
fn naga_validates_every_shader_variant() {
    for p in [Precision::F32, Precision::F64] {
        for nb in [3, 8, 13] {
            for k in [0, 1, 4] {
                let src = assemble(p, WORKGROUP_SIZE, nb, k).unwrap();
                validate(&src, "rotor.wgsl").unwrap_or_else(|e| panic!("{p:?} nb={nb} k={k}: {e}"));
                // One unrolled call of the ball body per ball; K = 0 carries no tangent code at
                // all, K > 0 the stiffness sum in the ball body, one set of RK4 stages per
                // vector, and no loop but the step loop.
                assert_eq!(src.matches("add_ball(&b, ").count(), nb as usize);
                assert_eq!(src.matches("add_ball_stiffness(b, ").count(), usize::from(k > 0));
                assert_eq!(src.contains("contact_stiffness("), k > 0);
                assert_eq!(src.matches("tangent_rate(lp, a4").count(), k);
                assert_eq!(src.matches("wdot(xi").count(), k * (k + 1) / 2);
                assert!(!src.contains("for (") && src.matches("loop {").count() == 1);
                assert!(!src.lines().any(|l| l.starts_with("//@")), "{p:?} k={k}: a marker was left");
            }
        }
    }
    assert!(assemble(Precision::F32, WORKGROUP_SIZE, 8, 2).is_err());
    // The snippets alone are not modules; the template must still carry every marker.
    assert!(ROTOR_WGSL.contains("//@STRUCTS") && ROTOR_WGSL.contains("//@BALLS"));
}

#[test]
fn wgsl_errors_are_readable_with_line() {
    let bad = "alias real = f32;\nfn f() -> real {\n    return undefined_name;\n}\n";
    let e = validate(bad, "bad.wgsl").unwrap_err().to_string();
    assert!(e.contains("undefined_name"), "{e}");
    assert!(e.contains("bad.wgsl:3"), "error should point at line 3: {e}");
}

#[test]
fn layout_matches_naga_reflection() {
    fn check<T: GpuStruct>(module: &naga::Module, real_bytes: usize) {
        let (_, ty) = module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some(T::NAME))
            .unwrap_or_else(|| panic!("struct {} not in shader", T::NAME));
        let naga::TypeInner::Struct { members, span } = &ty.inner else { panic!("{} is not a struct", T::NAME) };
        assert_eq!(*span as usize, T::rust_size(), "{} size", T::NAME);
        let rust = T::rust_offsets();
        assert_eq!(members.len(), T::FIELDS.len(), "{} member count", T::NAME);
        for ((m, (name, _)), off) in members.iter().zip(T::FIELDS).zip(rust.iter()) {
            assert_eq!(m.name.as_deref(), Some(*name));
            assert_eq!(m.offset as usize, *off, "{}.{} offset", T::NAME, name);
            let w = match module.types[m.ty].inner {
                naga::TypeInner::Scalar(s) => s.width as usize,
                _ => panic!("non-scalar member"),
            };
            let want =
                if T::FIELDS.iter().find(|f| f.0 == *name).unwrap().1 == FieldKind::Real { real_bytes } else { 4 };
            assert_eq!(w, want, "{}.{} width", T::NAME, name);
        }
        assert_eq!(T::offsets(real_bytes), rust, "{} generated offsets", T::NAME);
    }
    let m32 = validate(&assemble(Precision::F32, 64, 8, 4).unwrap(), "f32").unwrap();
    check::<LaneParams<f32>>(&m32, 4);
    check::<LaneState<f32>>(&m32, 4);
    check::<LaneAccum<f32>>(&m32, 4);
    check::<Ctrl>(&m32, 4);
    let m64 = validate(&assemble(Precision::F64, 64, 8, 4).unwrap(), "f64").unwrap();
    check::<LaneParams<f64>>(&m64, 8);
    check::<LaneState<f64>>(&m64, 8);
    check::<LaneAccum<f64>>(&m64, 8);
    check::<Ctrl>(&m64, 8);
    // Uniform blocks need a 16-byte multiple.
    assert_eq!(std::mem::size_of::<Ctrl>() % 16, 0);
}

// ---------------------------------------------------------------- device

#[test]
fn adapter_listing_and_context() {
    let Some(c) = ctx() else { return };
    let all = super::context::list_adapters();
    for a in &all {
        eprintln!("adapter: {a}");
    }
    assert!(!all.is_empty());
    assert!(all.iter().any(|a| a.name == c.summary.name));
    let none = GpuContext::new(&super::context::AdapterChoice {
        name_contains: Some("no-such-adapter-xyz".into()),
        ..Default::default()
    });
    assert!(matches!(none, Err(GpuError::NoAdapter(_))));
    // By number, as `info` lists them: each compute-capable one opens as itself.
    for (i, a) in all.iter().enumerate() {
        let choice = super::context::AdapterChoice { index: Some(i), ..Default::default() };
        if let Ok(ctx) = GpuContext::new(&choice) {
            assert_eq!(ctx.summary.name, a.name, "adapter {i}");
        }
    }
    let past = GpuContext::new(&super::context::AdapterChoice { index: Some(all.len()), ..Default::default() });
    match past {
        Err(GpuError::NoAdapter(m)) => assert!(m.contains(&format!("adapter number {}", all.len())), "{m}"),
        other => panic!("expected no adapter, got {other:?}"),
    }
}

#[test]
fn shader_validation_error_is_returned_not_panicked() {
    let Some(c) = ctx() else { return };
    let r = c.scoped(|| {
        c.device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("broken"),
            source: wgpu::ShaderSource::Wgsl("fn main( { nope".into()),
        })
    });
    match r {
        Err(GpuError::Validation(msg)) => eprintln!("got validation error: {msg}"),
        other => panic!("expected a validation error, got {other:?}"),
    }
}

#[test]
fn f64_matches_reference() {
    let Some(c) = ctx_f64() else { return };
    let inst = sweep(24);
    let st = start_states(inst.len());
    let (tr, rec, s) = (60, 12, 8);
    let mut b = GpuBatch::new(c, &inst, &st, config(Precision::F64, s)).unwrap();
    let g = b.run(tr, rec).unwrap();
    let mut worst = 0.0f64;
    for (i, p) in inst.iter().enumerate() {
        let r = reference::run(p, KAPPA, s, st[i], 0, tr, rec);
        assert!(!g[i].health.diverged && !r.health.diverged);
        let w = compare(&g[i], &r);
        let dscale = r.max_deformation_m.max(1e-12);
        let wd = rel(g[i].max_deformation_m, r.max_deformation_m, dscale);
        let scale = r.x.max_m.abs().max(r.y.max_m.abs());
        let wr = g[i]
            .record
            .iter()
            .zip(&r.record)
            .map(|(a, b)| rel(a[0], b[0], scale).max(rel(a[1], b[1], scale)))
            .fold(0.0, f64::max);
        assert_eq!(g[i].record.len(), r.record.len());
        assert_eq!(g[i].poincare.len(), rec as usize);
        let m = w.minmax.max(w.mean).max(w.poincare).max(wd).max(wr);
        assert!(m < 1e-9, "lane {i} ({p:?}): rel dev {m:e}");
        worst = worst.max(m);
    }
    eprintln!("f64 vs reference: worst relative deviation {worst:e}");
}

#[test]
fn f32_matches_reference() {
    let Some(c) = ctx() else { return };
    let inst = sweep(24);
    let st = start_states(inst.len());
    let (tr, rec) = (60, 12);
    let mut b = GpuBatch::new(c, &inst, &st, config(Precision::F32, 4)).unwrap();
    let g = b.run(tr, rec).unwrap();
    let (mut wh, mut wm) = (0.0f64, 0.0f64);
    for (i, p) in inst.iter().enumerate() {
        let r = reference::run(p, KAPPA, 4, st[i], 0, tr, rec);
        let w = compare(&g[i], &r);
        assert!(w.hpp < 1e-3 && w.mean < 1e-3, "lane {i}: hpp {:e} mean {:e}", w.hpp, w.mean);
        wh = wh.max(w.hpp);
        wm = wm.max(w.mean);
    }
    eprintln!("f32 vs reference: worst half-pp rel {wh:e}, worst mean rel {wm:e}");
}

#[test]
fn f32_long_run_has_no_phase_drift() {
    let Some(c) = ctx() else { return };
    let inst: Vec<GpuInstance> = [250.0, 480.0, 700.0, 880.0]
        .iter()
        .enumerate()
        .map(|(i, w)| instance(if i % 2 == 0 { HERTZ } else { CUBIC }, *w))
        .collect();
    let st = start_states(inst.len());
    let (tr, rec) = (2000, 40);
    let mut b = GpuBatch::new(c, &inst, &st, config(Precision::F32, 0)).unwrap();
    let g = b.run(tr, rec).unwrap();
    for (i, p) in inst.iter().enumerate() {
        let r = reference::run(p, KAPPA, 0, st[i], 0, tr, rec);
        let w = compare(&g[i], &r);
        eprintln!("long f32 lane {i}: hpp {:.2e} mean {:.2e} poincare {:.2e}", w.hpp, w.mean, w.poincare);
        // Poincaré samples depend on the absolute phase: an f32 phase carried in absolute
        // revolutions (ulp(2000) = 1.2e-4 rev) gives ~4e-4 here; the reduced phases give ~4e-6.
        assert!(w.hpp < 1e-3 && w.mean < 1e-3 && w.poincare < 1e-4, "lane {i}");
    }
}

#[test]
fn continuation_and_set_speeds_follow_the_reference() {
    let Some(c) = ctx_f64() else { return };
    let inst = sweep(6);
    let st = start_states(inst.len());
    let mut one = GpuBatch::new(c.clone(), &inst, &st, config(Precision::F64, 0)).unwrap();
    let a = one.run(40, 10).unwrap();
    let mut two = GpuBatch::new(c, &inst, &st, config(Precision::F64, 0)).unwrap();
    two.run(40, 0).unwrap();
    let b = two.run(0, 10).unwrap();
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.x, y.x);
        assert_eq!(x.poincare, y.poincare);
        assert_eq!(x.final_state, y.final_state);
    }
    // Speed step: continue from where the lanes ended at new speeds.
    let new_w: Vec<f64> = inst.iter().map(|p| p.speed_rad_s + 37.0).collect();
    two.set_speeds(&new_w).unwrap();
    let g = two.run(10, 5).unwrap();
    for (i, p) in inst.iter().enumerate() {
        let q = GpuInstance { speed_rad_s: new_w[i], ..*p };
        let r = reference::run(&q, KAPPA, 0, b[i].final_state, 50, 10, 5);
        let w = compare(&g[i], &r);
        assert!(w.minmax.max(w.mean) < 1e-9, "lane {i}: {:e}", w.minmax);
    }
    assert_eq!(two.revolutions_done(), 65);
}

#[test]
fn split_batches_equal_one_batch() {
    let Some(c) = ctx() else { return };
    let inst = sweep(11);
    let st = start_states(inst.len());
    let (tr, rec) = (20, 9);
    let mut one = GpuBatch::new(c.clone(), &inst, &st, config(Precision::F32, 8)).unwrap();
    assert_eq!(one.sizing().sub_batches, 1);
    let a = one.run(tr, rec).unwrap();
    let mut cfg = config(Precision::F32, 8);
    cfg.max_lanes_per_sub_batch = Some(3);
    // Record buffers too small for one run: forces several record flushes per sub-batch.
    cfg.record_budget_bytes = 3 * 4 * 2 * 8 * 4;
    let mut split = GpuBatch::new(c, &inst, &st, cfg).unwrap();
    let sz = split.sizing();
    assert_eq!(sz.sub_batches, 4, "{sz:?}");
    let b = split.run(tr, rec).unwrap();
    assert_eq!(a, b);
}

#[test]
fn small_dispatches_equal_large_dispatches() {
    let Some(c) = ctx() else { return };
    let inst = sweep(5);
    let st = start_states(inst.len());
    let mut big = GpuBatch::new(c.clone(), &inst, &st, config(Precision::F32, 4)).unwrap();
    let a = big.run(30, 7).unwrap();
    let mut cfg = config(Precision::F32, 4);
    cfg.max_steps_per_dispatch = 3 * 256;
    let mut small = GpuBatch::new(c, &inst, &st, cfg).unwrap();
    assert_eq!(small.sizing().revs_per_dispatch, 3);
    let b = small.run(30, 7).unwrap();
    assert_eq!(a, b);
}

#[test]
fn step_counter_mismatch_is_an_error() {
    let Some(c) = ctx() else { return };
    let inst = sweep(3);
    let st = start_states(inst.len());
    let mut cfg = config(Precision::F32, 0);
    cfg.debug_drop_steps = 1;
    let mut b = GpuBatch::new(c, &inst, &st, cfg).unwrap();
    match b.run(2, 1) {
        Err(GpuError::StepCountMismatch { expected, got, .. }) => {
            assert_eq!(expected, 3 * 256);
            assert_eq!(got, 3 * 256 - 1);
        }
        other => panic!("expected a step-count mismatch, got {other:?}"),
    }
}

#[test]
fn llvmpipe_loop_truncation_is_caught() {
    let Some(c) = ctx() else { return };
    let inst = sweep(2);
    let st = start_states(inst.len());
    let mut cfg = config(Precision::F32, 0);
    // 273 revolutions x 256 steps = 69888 iterations in one dispatch: past llvmpipe's 65535.
    cfg.max_steps_per_dispatch = 70_000;
    let mut b = GpuBatch::new(c.clone(), &inst, &st, cfg).unwrap();
    assert_eq!(b.sizing().revs_per_dispatch, 273);
    let r = b.run(273, 0);
    let llvmpipe = c.summary.name.to_lowercase().contains("llvmpipe");
    eprintln!("adapter {}: {:?}", c.summary.name, r.as_ref().map(|_| "ok"));
    if llvmpipe {
        match r {
            Err(GpuError::StepCountMismatch { expected, got, .. }) => {
                assert_eq!(expected, 69888);
                assert!(got < expected);
            }
            other => panic!("llvmpipe truncation went unnoticed: {other:?}"),
        }
    } else {
        r.unwrap();
    }
}

#[test]
fn diverging_lane_is_frozen_and_others_carry_on() {
    let Some(c) = ctx() else { return };
    let mut inst = sweep(4);
    let bad = GpuInstance { eccentricity_m: 1.0, damping_n_s_per_m: -1e6, ..inst[1] };
    let st = start_states(inst.len());
    let mut b0 = GpuBatch::new(c.clone(), &inst, &st, config(Precision::F32, 0)).unwrap();
    let a = b0.run(5, 5).unwrap();
    inst[1] = bad;
    let mut b1 = GpuBatch::new(c, &inst, &st, config(Precision::F32, 0)).unwrap();
    let g = b1.run(5, 5).unwrap();
    assert!(g[1].health.diverged, "{:?}", g[1].health);
    assert!(g[1].health.frozen_at.is_some());
    assert!(g[1].final_state.iter().all(|v| v.is_finite()));
    for i in [0, 2, 3] {
        assert!(!g[i].health.diverged);
        assert_eq!(g[i], a[i]);
    }
    // Still frozen (and still counted) in the next run.
    let g2 = b1.run(1, 1).unwrap();
    assert!(g2[1].health.diverged);
}

#[test]
fn invalid_input_is_an_error() {
    let Some(c) = ctx() else { return };
    let mut p = instance(ContactLaw::Power { k: 7.2e9, n: 1.5 }, 500.0);
    let st = start_states(1);
    if c.has_f64() {
        let e = GpuBatch::new(c.clone(), &[p], &st, config(Precision::F64, 0)).unwrap_err();
        assert!(matches!(e, GpuError::InvalidInput(_)), "{e}");
    }
    p.n_balls = 2;
    assert!(GpuBatch::new(c.clone(), &[p], &st, config(Precision::F32, 0)).is_err());
    p.n_balls = 8;
    assert!(GpuBatch::new(c, &[p], &st, config(Precision::F32, 3)).is_err()); // 256 % 3 != 0
}

#[test]
fn power_law_f32_equals_hertz_for_n_1_5() {
    let Some(c) = ctx() else { return };
    let h = instance(HERTZ, 600.0);
    let p = GpuInstance { law: ContactLaw::Power { k: 7.2e9, n: 1.5 }, ..h };
    let st = start_states(2);
    let mut b = GpuBatch::new(c, &[h, p], &st, config(Precision::F32, 0)).unwrap();
    let g = b.run(40, 10).unwrap();
    let r = reference::run(&h, KAPPA, 0, st[0], 0, 40, 10);
    let w = compare(&g[1], &r);
    assert!(w.hpp < 1e-3 && w.mean < 1e-3, "hpp {:e} mean {:e}", w.hpp, w.mean);
}

/// Measurement behind the f32 scaling decision: f32 error against the f64 reference for
/// several length units. `cargo test -- --ignored --nocapture f32_scaling`.
#[test]
#[ignore]
fn f32_scaling_measurement() {
    let Some(c) = ctx() else { return };
    let inst = sweep(24);
    let st = start_states(inst.len());
    let (tr, rec) = (100, 20);
    let refs: Vec<_> = inst.iter().enumerate().map(|(i, p)| reference::run(p, KAPPA, 0, st[i], 0, tr, rec)).collect();
    for l in [1.0, 1e-6, 10e-6, 2f64.powi(-17)] {
        let mut cfg = config(Precision::F32, 0);
        cfg.length_unit_m = l;
        let mut b = GpuBatch::new(c.clone(), &inst, &st, cfg).unwrap();
        let g = b.run(tr, rec).unwrap();
        let (mut hpp, mut mean, mut pc) = (Vec::new(), Vec::new(), Vec::new());
        for i in 0..inst.len() {
            let w = compare(&g[i], &refs[i]);
            hpp.push(w.hpp);
            mean.push(w.mean);
            pc.push(w.poincare);
        }
        let stats = |v: &Vec<f64>| {
            let mx = v.iter().cloned().fold(0.0, f64::max);
            let avg = v.iter().sum::<f64>() / v.len() as f64;
            format!("max {mx:.2e} mean {avg:.2e}")
        };
        eprintln!(
            "L = {l:e} m: half-pp rel [{}], mean rel [{}], poincare rel [{}]",
            stats(&hpp),
            stats(&mean),
            stats(&pc)
        );
    }
}

/// Throughput on the present adapter (`cargo test -- --ignored --nocapture throughput_report`;
/// the test profile is already optimized, and on llvmpipe the time is in the JIT-compiled kernel).
/// `SWEEP_GPU_BENCH_LANES` sets the lane count (default 16384).
#[test]
#[ignore]
fn throughput_report() {
    let Some(c) = ctx() else { return };
    let n = std::env::var("SWEEP_GPU_BENCH_LANES").ok().and_then(|s| s.parse().ok()).unwrap_or(16384);
    for (p, revs) in [(Precision::F32, 10), (Precision::F64, 10), (Precision::F32, 10), (Precision::F64, 10)] {
        if p == Precision::F64 && !c.has_f64() {
            continue;
        }
        let t = super::throughput::measure_throughput(c.clone(), p, n, revs, 256).unwrap();
        eprintln!(
            "{} {:?}: {} instances x {} revs x 256 steps in {:.3} s = {:.3e} steps*instances/s",
            c.summary.name, p, t.instances, t.revolutions, t.seconds, t.steps_instances_per_s
        );
    }
}

#[test]
fn sizing_respects_limits_for_millions_of_lanes() {
    let limits = wgpu::Limits::default(); // 128 MiB storage bindings, 65535 workgroups
    for (p, s) in [(Precision::F32, 0), (Precision::F64, 16), (Precision::F64, 0)] {
        let rb = p.bytes();
        let sizes = match p {
            Precision::F32 => [
                std::mem::size_of::<LaneParams<f32>>(),
                std::mem::size_of::<LaneState<f32>>(),
                std::mem::size_of::<LaneAccum<f32>>(),
            ],
            Precision::F64 => [
                std::mem::size_of::<LaneParams<f64>>(),
                std::mem::size_of::<LaneState<f64>>(),
                std::mem::size_of::<LaneAccum<f64>>(),
            ],
        };
        let n = 3_000_000;
        let cfg = config(p, s);
        let z = plan_sizing(&limits, n, &cfg, 256, sizes).unwrap();
        let lanes = z.lanes_per_sub_batch as u64;
        assert!(z.sub_batches * z.lanes_per_sub_batch >= n);
        assert!((z.sub_batches - 1) * z.lanes_per_sub_batch < n);
        for b in sizes {
            assert!(lanes * b as u64 <= limits.max_storage_buffer_binding_size);
        }
        assert!(lanes.div_ceil(WORKGROUP_SIZE as u64) <= limits.max_compute_workgroups_per_dimension as u64);
        let slot = (4 * rb as u64).max(2 * s as u64 * rb as u64);
        assert!(lanes * slot <= z.record_buffer_bytes);
        assert!(z.revs_per_dispatch as u64 * 256 <= DEFAULT_MAX_STEPS_PER_DISPATCH as u64);
        eprintln!("{p:?} S={s}: {z:?}");
    }
    // Forced cap and the steps-per-dispatch bound.
    let mut cfg = config(Precision::F32, 0);
    cfg.max_lanes_per_sub_batch = Some(1000);
    let z = plan_sizing(&limits, 2500, &cfg, 1000, [88, 48, 56]).unwrap();
    assert_eq!((z.lanes_per_sub_batch, z.sub_batches, z.revs_per_dispatch), (1000, 3, 16));
    assert!(plan_sizing(&limits, 10, &cfg, 20000, [88, 48, 56]).is_err());
}

#[test]
fn a_million_lanes_run_in_sub_batches() {
    let Some(c) = ctx_f64() else { return };
    let n = 1_000_000;
    let p = GpuInstance { steps_per_rev: 4, ..instance(HERTZ, 500.0) };
    let inst = vec![p; n];
    let st = start_states(n);
    let mut b = GpuBatch::new(c, &inst, &st, config(Precision::F64, 0)).unwrap();
    let z = b.sizing();
    eprintln!("1e6 f64 lanes: {z:?}");
    assert!(z.sub_batches >= 2, "{z:?}");
    let g = b.run(1, 1).unwrap();
    let r = reference::run(&p, KAPPA, 0, st[0], 0, 1, 1);
    for i in [0, z.lanes_per_sub_batch - 1, z.lanes_per_sub_batch, n - 1] {
        assert_eq!(g[i].device_steps, 8);
        assert!(rel(g[i].final_state[1], r.final_state[1], 1e-6) < 1e-9, "lane {i}");
    }
}

// ---------------------------------------------------------------- tangent vectors

use crate::lyapunov::{estimate, initial_tangents, LyapunovMode};

/// Regular points of both laws (m = 500 kg, c = 5000 N·s/m, e = 20 µm): Hertz at 500 rad/s
/// and cubic at 300 rad/s with 2δ0 = 20 µm settle on tori (λ1 ≈ −5/s).
fn regular_points() -> Vec<GpuInstance> {
    vec![instance(HERTZ, 500.0), instance(CUBIC, 300.0)]
}

/// Chaotic points of both laws: 1000 rad/s with 2δ0 = 40 µm (the 72-point quick sweep `tests/fixtures/quick72.toml` on the CPU:
/// λ1 = 27 ± 8/s and 22 ± 7/s over 64 revolutions).
fn chaotic_points() -> Vec<GpuInstance> {
    [HERTZ, CUBIC].map(|law| GpuInstance { half_clearance_m: 20e-6, ..instance(law, 1000.0) }).to_vec()
}

fn tangent_config(p: Precision, mode: LyapunovMode) -> BatchConfig {
    BatchConfig { lyapunov: mode, ..config(p, 0) }
}

/// The exponents (1/s) and their standard errors of a lane's log growths.
fn exponents(growth: &[f64], k: usize, p: &GpuInstance) -> (Vec<f64>, Vec<f64>) {
    let e = estimate(growth, k, std::f64::consts::TAU / p.speed_rad_s).expect("log growths");
    (e.exponents_per_s, e.stderr_per_s)
}

/// `|a − b| / max(|b|, floor)`, worst over pairs.
fn worst_rel(a: &[f64], b: &[f64], floor: f64) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs() / y.abs().max(floor)).fold(0.0, f64::max)
}

#[test]
fn f64_log_growths_and_exponents_match_the_reference() {
    let Some(c) = ctx_f64() else { return };
    // A chaotic point amplifies the 1e-16 differences of the phases by e^(λ1 t): 24 revolutions
    // (0.15 s) from the equilibrium keep them far below the tolerance.
    for (inst, tr, rec) in [(regular_points(), 16, 48), (chaotic_points(), 0, 24)] {
        let st: Vec<[f64; 4]> = inst.iter().map(reference::equilibrium).collect();
        for mode in [LyapunovMode::Largest, LyapunovMode::Spectrum] {
            let k = mode.vectors();
            let mut b = GpuBatch::new(c.clone(), &inst, &st, tangent_config(Precision::F64, mode)).unwrap();
            let g = b.run(tr, rec).unwrap();
            let tangents = b.tangents().unwrap();
            let (mut wg, mut wl, mut wt) = (0.0f64, 0.0f64, 0.0f64);
            for (i, p) in inst.iter().enumerate() {
                let t0 = initial_tangents(k, p.speed_rad_s);
                let (r, rt) = reference::run_with_tangents(p, KAPPA, 0, st[i], t0, 0, tr, rec);
                assert_eq!(g[i].log_growth.len(), rec as usize * k);
                // Per revolution: relative to the growth, floored at 0.01 (a growth rate of 1/s
                // over 10 ms), so growths near 0 are held to 1e-11 absolute.
                let dg = worst_rel(&g[i].log_growth, &r.log_growth, 1e-2);
                let (gl, gs) = exponents(&g[i].log_growth, k, p);
                let (cl, cs) = exponents(&r.log_growth, k, p);
                // Exponents and standard errors: relative, or 1e-9/s absolute.
                let dl = worst_rel(&gl, &cl, 1.0).max(worst_rel(&gs, &cs, 1.0));
                // End tangent vectors, relative to the weighted norm (1 after renormalising).
                let w = p.speed_rad_s;
                let dt = tangents[i]
                    .iter()
                    .flatten()
                    .zip(rt.iter().flatten())
                    .enumerate()
                    .map(|(q, (a, b))| (a - b).abs() / if q % 4 < 2 { 1.0 } else { w })
                    .fold(0.0, f64::max);
                eprintln!(
                "{mode:?} lane {i} ({} {} rad/s): λ = {cl:.4?} ± {cs:.3?} /s; gpu-cpu: growth {dg:.1e}, exponents {dl:.1e}, tangents {dt:.1e}",
                p.law.name(),
                p.speed_rad_s
            );
                assert!(dg < 1e-9 && dl < 1e-9 && dt < 1e-9, "lane {i}: {dg:e} {dl:e} {dt:e}");
                if k == 4 {
                    let (gsum, csum) = (gl.iter().sum::<f64>(), cl.iter().sum::<f64>());
                    assert!((gsum - csum).abs() < 1e-9, "lane {i}: sum {gsum} vs {csum}");
                    // Liouville: −2c/m = −20/s, up to the RK4 map's O(ωn (ωn h)^4) (MODEL.md §7).
                    assert!((csum + 20.0).abs() < 0.2, "lane {i}: sum of exponents {csum}");
                }
                (wg, wl, wt) = (wg.max(dg), wl.max(dl), wt.max(dt));
            }
            eprintln!("{mode:?}: worst gpu-cpu: growth {wg:.1e}, exponents {wl:.1e}, tangents {wt:.1e}");
        }
    }
}

#[test]
fn f32_exponents_agree_with_the_reference_within_its_standard_error() {
    let Some(c) = ctx() else { return };
    let (tr, rec) = (32, 128);
    // λ1 on the regular points, and the spectrum's sum (a property of the RK4 map alone, so
    // round-off cannot move it far even where the trajectory itself is chaotic) on all.
    for (inst, mode) in [(regular_points(), LyapunovMode::Largest), (chaotic_points(), LyapunovMode::Spectrum)] {
        let k = mode.vectors();
        let st: Vec<[f64; 4]> = inst.iter().map(reference::equilibrium).collect();
        let mut b = GpuBatch::new(c.clone(), &inst, &st, tangent_config(Precision::F32, mode)).unwrap();
        let g = b.run(tr, rec).unwrap();
        for (i, p) in inst.iter().enumerate() {
            let t0 = initial_tangents(k, p.speed_rad_s);
            let (r, _) = reference::run_with_tangents(p, KAPPA, 0, st[i], t0, 0, tr, rec);
            let (gl, _) = exponents(&g[i].log_growth, k, p);
            let (cl, cs) = exponents(&r.log_growth, k, p);
            let (gsum, csum) = (gl.iter().sum::<f64>(), cl.iter().sum::<f64>());
            eprintln!(
                "f32 {mode:?} {} {} rad/s: λ1 gpu {:.5} cpu {:.5} ± {:.3} (|Δ| = {:.2e} = {:.3} stderr); sum gpu {gsum:.6} cpu {csum:.6}",
                p.law.name(),
                p.speed_rad_s,
                gl[0],
                cl[0],
                cs[0],
                (gl[0] - cl[0]).abs(),
                (gl[0] - cl[0]).abs() / cs[0]
            );
            if mode == LyapunovMode::Largest {
                // Within the CPU's standard error plus 0.05/s; on these tori f32 is in fact
                // within 1e-5/s (measured 2e-6/s), held here to 1e-3/s.
                assert!((gl[0] - cl[0]).abs() < cs[0] + 0.05, "{i}: λ1 {} vs {} ± {}", gl[0], cl[0], cs[0]);
                assert!((gl[0] - cl[0]).abs() < 1e-3, "{i}: λ1 {} vs {}", gl[0], cl[0]);
            } else {
                // Measured 3e-5/s.
                assert!((gsum - csum).abs() < 1e-3, "{i}: sum {gsum} vs {csum}");
            }
        }
    }
}

#[test]
fn tangents_carry_over_a_speed_change_and_restarted_lanes_start_afresh() {
    let Some(c) = ctx_f64() else { return };
    let inst = regular_points();
    let st: Vec<[f64; 4]> = inst.iter().map(reference::equilibrium).collect();
    let mut b = GpuBatch::new(c, &inst, &st, tangent_config(Precision::F64, LyapunovMode::Largest)).unwrap();
    let g1 = b.run(20, 4).unwrap();
    let t1 = b.tangents().unwrap();
    // Continuation: new speeds, the state and the tangent vectors carry on.
    let new_w: Vec<f64> = inst.iter().map(|p| p.speed_rad_s + 37.0).collect();
    b.set_speeds(&new_w).unwrap();
    let g2 = b.run(0, 10).unwrap();
    for (i, p) in inst.iter().enumerate() {
        let q = GpuInstance { speed_rad_s: new_w[i], ..*p };
        let (r, _) = reference::run_with_tangents(&q, KAPPA, 0, g1[i].final_state, t1[i].clone(), 24, 0, 10);
        let d = worst_rel(&g2[i].log_growth, &r.log_growth, 1e-2);
        assert!(d < 1e-9, "lane {i}: {d:e}");
        // Fresh tangents would give another first growth: the carried ones were used.
        let (fresh, _) = reference::run_with_tangents(
            &q,
            KAPPA,
            0,
            g1[i].final_state,
            initial_tangents(1, q.speed_rad_s),
            24,
            0,
            10,
        );
        assert!((fresh.log_growth[0] - r.log_growth[0]).abs() > 1e-3);
    }
    // Restart lane 1 from its equilibrium: fresh tangents at its speed, lane 0 untouched.
    let before = b.tangents().unwrap();
    b.restart_lanes(&[1], &[st[1]]).unwrap();
    let after = b.tangents().unwrap();
    assert_eq!(after[0], before[0]);
    assert_eq!(after[1], initial_tangents(1, new_w[1]));
    let g3 = b.run(0, 6).unwrap();
    let q = GpuInstance { speed_rad_s: new_w[1], ..inst[1] };
    let (r, _) = reference::run_with_tangents(&q, KAPPA, 0, st[1], initial_tangents(1, q.speed_rad_s), 34, 0, 6);
    assert!(worst_rel(&g3[1].log_growth, &r.log_growth, 1e-2) < 1e-9);
    assert!(worst_rel(&g3[1].final_state, &r.final_state, 1e-6) < 1e-9);
    assert!(b.restart_lanes(&[2], &[st[0]]).is_err());
    assert!(b.set_tangents(&[vec![[1.0; 4]; 2], vec![[1.0; 4]]]).is_err());
}

#[test]
fn retained_lanes_go_on_bit_for_bit() {
    let Some(c) = ctx() else { return };
    let inst = sweep(7);
    let st = start_states(inst.len());
    let mut cfg = tangent_config(Precision::F32, LyapunovMode::Largest);
    cfg.record_samples_per_rev = 4;
    cfg.max_lanes_per_sub_batch = Some(3);
    let mut whole = GpuBatch::new(c.clone(), &inst, &st, cfg.clone()).unwrap();
    let mut part = GpuBatch::new(c, &inst, &st, cfg).unwrap();
    assert_eq!(part.sizing().sub_batches, 3);
    assert_eq!(whole.run(10, 3).unwrap(), part.run(10, 3).unwrap());
    let keep = [0, 2, 5, 6];
    part.retain(&keep).unwrap();
    assert_eq!((part.len(), part.sizing().sub_batches), (4, 2));
    assert_eq!(part.instances(), keep.map(|i| inst[i]).as_slice());
    let a = whole.run(0, 5).unwrap();
    let b = part.run(0, 5).unwrap();
    assert_eq!(b.len(), keep.len());
    for (j, &i) in keep.iter().enumerate() {
        assert_eq!(b[j], a[i], "kept lane {j} (was {i})");
        assert_eq!(b[j].log_growth.len(), 5);
    }
    let (ta, tb) = (whole.tangents().unwrap(), part.tangents().unwrap());
    assert_eq!(tb, keep.map(|i| ta[i].clone()).to_vec());
    assert_eq!(part.revolutions_done(), whole.revolutions_done());
    // Down to one lane, then to none.
    part.retain(&[3]).unwrap();
    assert_eq!(part.run(0, 2).unwrap()[0], whole.run(0, 2).unwrap()[6]);
    assert!(part.retain(&[1]).is_err());
    part.retain(&[]).unwrap();
    assert!(part.run(0, 1).unwrap().is_empty());
    assert!(whole.retain(&[2, 1]).is_err());
}

#[test]
fn memory_plan_counts_the_tangent_buffers() {
    let limits = wgpu::Limits::default();
    let plan = |mode| memory_plan(&limits, 100_000, &tangent_config(Precision::F64, mode), 256).unwrap();
    let (z0, b0) = plan(LyapunovMode::Off);
    for mode in [LyapunovMode::Largest, LyapunovMode::Spectrum] {
        let k = mode.vectors() as u64;
        let (z, b) = plan(mode);
        assert_eq!(z, z0);
        // 4 K reals per lane, and K reals per (lane, record slot) where the Poincaré record holds 4.
        let lanes = z.lanes_per_sub_batch as u64;
        assert_eq!(b - b0, lanes * 4 * k * 8 + (z.record_buffer_bytes / 4 * k).next_multiple_of(16));
    }
}

// ---------------------------------------------------------------- Slurm's GPU numbers

#[test]
fn slurm_gpu_lists_are_read_as_slurm_writes_them_and_refused_otherwise() {
    use super::context::parse_slurm_gpus;
    assert_eq!(parse_slurm_gpus("SLURM_JOB_GPUS", "3").unwrap(), vec![3]);
    assert_eq!(parse_slurm_gpus("SLURM_JOB_GPUS", "0,2-4").unwrap(), vec![0, 2, 3, 4]);
    for bad in ["GPU-5f1c", "2-1", "1,,2"] {
        let e = parse_slurm_gpus("SLURM_STEP_GPUS", bad).unwrap_err().to_string();
        assert!(e.contains("SLURM_STEP_GPUS") && e.contains(bad) && e.contains("SWEEP_GPU_ADAPTER"), "{e}");
    }
}

#[test]
fn a_slurm_gpu_maps_to_the_node_numbering_or_the_confined_one() {
    use super::context::slurm_position;
    // cgroup ConstrainDevices: the job sees only its own GPUs, numbered from 0.
    let (k, why) = slurm_position(&[3], 1).unwrap();
    assert_eq!(k, 0);
    assert!(why.contains("GPU 3") && why.contains("numbered from 0"), "{why}");
    assert_eq!(slurm_position(&[2, 3], 2).unwrap().0, 0);
    // The whole node visible: the node's own number.
    let (k, why) = slurm_position(&[3], 4).unwrap();
    assert_eq!(k, 3);
    assert!(why.contains("as on the node"), "{why}");
    // Neither: fewer visible than given, or too few for the node's numbers.
    for (gpus, visible) in [(vec![3, 4], 1), (vec![5], 3), (vec![], 2)] {
        assert!(slurm_position(&gpus, visible).is_err(), "{gpus:?} with {visible} visible");
    }
    let e = slurm_position(&[5], 3).unwrap_err();
    assert!(e.contains("[5]") && e.contains("sees 3") && e.contains("SWEEP_GPU_ADAPTER"), "{e}");
}
