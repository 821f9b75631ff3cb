//! The vectorised CPU backend against the scalar f64 reference (issue 6, item 2).

use sweep_gpu::engine::cpu::CpuBackend;
use sweep_gpu::engine::simd::{CpuSimdBackend, Isa, WIDTHS};
use sweep_gpu::engine::{resolve_steps_per_rev, Backend, FailureKind, Job, Lane, Raw, Schedule};
use sweep_gpu::integrate::Trajectory;
use sweep_gpu::lyapunov::LyapunovMode;
use sweep_gpu::model::{ContactLaw, System};
use sweep_gpu::spec::{Direction, Point, Start};

/// Fixed transients of 4 windows of 40 revolutions, λ1 carried: the backends' equality does not
/// depend on where settling ends (`quick_sweep_plan_is_identical_on_both_backends` detects it).
const SCHEDULE: Schedule = Schedule {
    transient_revs: 160,
    settle_revs: 40,
    max_transient_revs: 160,
    window_revs: 40,
    settle_tol: None,
    record_revs: 40,
    max_lyapunov_revs: 40,
    record_samples_per_rev: 32,
    lyapunov: LyapunovMode::Largest,
};

fn job(law: ContactLaw, speed: f64, clearance_um: f64, e_um: f64, mass_kg: f64) -> Job {
    let mut system = System::paper_default(law);
    system.radial_clearance_m = clearance_um * 1e-6;
    system.rotor.eccentricity_m = e_um * 1e-6;
    system.rotor.mass_kg = mass_kg;
    system.rotor.damping_n_s_per_m = 5000.0;
    Job {
        point: Point {
            law_index: matches!(law, ContactLaw::Cubic { .. }) as usize,
            speed_rad_s: speed,
            clearance_um,
            eccentricity_um: e_um,
            mass_kg,
            start: Start::Equilibrium,
        },
        system,
        steps_per_rev: resolve_steps_per_rev(&system, speed, 256, SCHEDULE.record_samples_per_rev),
    }
}

fn independent(jobs: impl IntoIterator<Item = Job>) -> Vec<Lane> {
    jobs.into_iter().map(|j| Lane { direction: Direction::None, jobs: vec![j] }).collect()
}

/// Random points of both laws: speeds 200–1000 rad/s, clearance 10–40 µm, mass 250–1000 kg,
/// e 10–25 µm (xorshift, fixed seed).
fn random_jobs(n: usize, mut seed: u64) -> Vec<Job> {
    let mut u = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|i| {
            let law = if i % 2 == 0 { ContactLaw::PAPER_HERTZ } else { ContactLaw::PAPER_CUBIC };
            job(law, 200.0 + 800.0 * u(), 10.0 + 30.0 * u(), 10.0 + 15.0 * u(), 250.0 + 750.0 * u())
        })
        .collect()
}

fn run(b: &dyn Backend, lanes: &[Lane]) -> Vec<Vec<Raw>> {
    b.run(lanes, &SCHEDULE, &|_| {}).unwrap()
}

/// The raw result without the backend's name.
fn anon(mut r: Raw) -> Raw {
    r.backend.clear();
    r
}

/// Steady-state observables compared at 1e-12: means, half peak-to-peak, strobe points.
#[derive(Debug)]
struct Obs {
    mean: [f64; 2],
    hpp: [f64; 2],
    strobe: Vec<[f64; 4]>,
}

impl Obs {
    fn of(r: &Raw) -> Obs {
        Obs {
            mean: [r.x.sum / r.x.count as f64, r.y.sum / r.y.count as f64],
            hpp: [0.5 * (r.x.max - r.x.min), 0.5 * (r.y.max - r.y.min)],
            strobe: r.strobe.clone(),
        }
    }

    /// The largest relative difference: means and amplitudes against themselves, strobe
    /// coordinates against the largest magnitude of that coordinate over the section.
    fn rel_diff(&self, o: &Obs) -> f64 {
        let rel = |a: f64, b: f64, scale: f64| (a - b).abs() / scale.max(f64::MIN_POSITIVE);
        let mut worst: f64 = 0.0;
        for k in 0..2 {
            worst = worst.max(rel(self.mean[k], o.mean[k], o.mean[k].abs()));
            worst = worst.max(rel(self.hpp[k], o.hpp[k], o.hpp[k].abs()));
        }
        if self.strobe.len() != o.strobe.len() {
            return f64::INFINITY;
        }
        for i in 0..4 {
            let scale = o.strobe.iter().map(|s| s[i].abs()).fold(0.0, f64::max);
            for (a, b) in self.strobe.iter().zip(&o.strobe) {
                worst = worst.max(rel(a[i], b[i], scale));
            }
        }
        worst
    }
}

/// The scalar reference's observables with the start state moved by `dx` m in x.
fn scalar_perturbed(job: &Job, dx: f64) -> Option<Obs> {
    let mut start = job.start_state();
    start[0] += dx;
    let mut t = Trajectory::new(&job.system, job.point.speed_rad_s, job.steps_per_rev, start);
    t.run(SCHEDULE.transient_revs as u64, |_| {}).ok()?;
    let (mut sum, mut min, mut max) = ([0.0; 2], [f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    let (mut count, mut strobe) = (0u64, Vec::new());
    t.run(SCHEDULE.record_revs as u64, |v| {
        count += 1;
        for k in 0..2 {
            sum[k] += v.state[k];
            min[k] = min[k].min(v.state[k]);
            max[k] = max[k].max(v.state[k]);
        }
        if v.step == 0 {
            strobe.push(*v.state);
        }
    })
    .ok()?;
    Some(Obs { mean: sum.map(|s| s / count as f64), hpp: std::array::from_fn(|k| 0.5 * (max[k] - min[k])), strobe })
}

#[test]
fn simd_matches_scalar_within_1e_12_on_random_points_of_both_laws() {
    let jobs = random_jobs(240, 0x9e37_79b9_7f4a_7c15);
    let lanes = independent(jobs.iter().copied());
    assert!(lanes.iter().all(CpuSimdBackend::vectorises));
    let scalar = run(&CpuBackend, &lanes);
    let simd = run(&CpuSimdBackend::new(), &lanes);
    let (mut skipped, mut compared, mut worst) = (0, 0, 0.0f64);
    for ((job, s), v) in jobs.iter().zip(&scalar).zip(&simd) {
        let (s, v) = (&s[0], &v[0]);
        assert_eq!(s.failure, None, "{:?}", job.point);
        assert_eq!(v.failure, None, "{:?}", job.point);
        let reference = Obs::of(s);
        // A point whose scalar observables move by more than 1e-10 under a 1e-15 m nudge is
        // too sensitive for a tight comparison.
        let nudged = scalar_perturbed(job, 1e-15).expect("nudged run finishes");
        if nudged.rel_diff(&reference) > 1e-10 {
            skipped += 1;
            continue;
        }
        compared += 1;
        let d = Obs::of(v).rel_diff(&reference);
        worst = worst.max(d);
        assert!(d <= 1e-12, "{:?}: relative difference {d:e}", job.point);
        assert_eq!(v.record_x.len(), s.record_x.len());
        for (a, b) in v.record_x.iter().zip(&s.record_x) {
            assert!((a - b).abs() <= 1e-12 * reference.hpp[0].max(reference.mean[0].abs()));
        }
        for (a, b) in v.record_y.iter().zip(&s.record_y) {
            assert!((a - b).abs() <= 1e-12 * reference.hpp[1].max(reference.mean[1].abs()));
        }
        assert_eq!(v.x.count, s.x.count);
        assert_eq!(v.max_deformation_m, s.max_deformation_m);
    }
    println!(
        "{compared} points compared (worst relative difference {worst:e}), {skipped} skipped as \
         sensitive to a 1e-15 m nudge"
    );
    assert!(compared >= jobs.len() * 2 / 3, "too many skipped: {skipped}");
}

/// The chunked path takes the scalar path's floating-point operations in the same order, so
/// it agrees bit for bit, sensitive points included.
#[test]
fn simd_is_bit_identical_to_scalar_even_at_sensitive_points() {
    let jobs = random_jobs(96, 0x2545_f491_4f6c_dd1d);
    let lanes = independent(jobs);
    let scalar = run(&CpuBackend, &lanes);
    let mut isas = 0;
    for isa in [Isa::Avx512, Isa::Avx2, Isa::Baseline] {
        let Some(b) = CpuSimdBackend::new().with_isa(isa) else {
            continue;
        };
        isas += 1;
        let simd = run(&b, &lanes);
        for (s, v) in scalar.iter().zip(simd) {
            assert_eq!(v[0].backend, "cpu-simd");
            assert_eq!(anon(v[0].clone()), anon(s[0].clone()), "{}", isa.name());
        }
    }
    println!("{isas} instruction sets checked");
}

#[test]
fn chunk_widths_that_do_not_divide_the_number_of_points() {
    // 13 points, one group: no width in {4, 8, 16} divides 13.
    let jobs: Vec<Job> = (0..13)
        .map(|i| {
            let mut j = job(ContactLaw::PAPER_HERTZ, 300.0 + 40.0 * i as f64, 20.0, 20.0, 500.0);
            j.steps_per_rev = 256;
            j
        })
        .collect();
    let lanes = independent(jobs);
    let scalar = run(&CpuBackend, &lanes);
    for w in WIDTHS {
        let b = CpuSimdBackend::with_width(w).unwrap();
        assert_eq!(b.width(), w);
        let simd = run(&b, &lanes);
        assert_eq!(simd.len(), 13);
        for (s, v) in scalar.iter().zip(simd) {
            assert_eq!(v.len(), 1);
            assert_eq!(anon(v[0].clone()), anon(s[0].clone()), "width {w}");
        }
    }
    assert!(CpuSimdBackend::with_width(5).is_none());
}

#[test]
fn diverging_point_is_flagged_while_its_chunk_neighbours_finish() {
    // A 5 mm mass offset at 1000 rad/s on 1000 kg pushes the cubic law past the point where its
    // force turns negative (≈2.26 mm per ball): that point diverges; the others are ordinary.
    let jobs: Vec<Job> = (0..8)
        .map(|i| {
            let e_um = if i == 2 { 5000.0 } else { 15.0 };
            let speed = if i == 2 { 1000.0 } else { 300.0 + 50.0 * i as f64 };
            let mut j = job(ContactLaw::PAPER_CUBIC, speed, 20.0, e_um, 1000.0);
            j.steps_per_rev = 256;
            j
        })
        .collect();
    let lanes = independent(jobs);
    let scalar = run(&CpuBackend, &lanes);
    let simd = run(&CpuSimdBackend::with_width(8).unwrap(), &lanes);
    for (i, (s, v)) in scalar.iter().zip(&simd).enumerate() {
        let (s, v) = (&s[0], &v[0]);
        if i == 2 {
            assert!(matches!(v.failure, Some(FailureKind::Diverged | FailureKind::NonFinite)), "{v:?}");
        } else {
            assert_eq!(v.failure, None, "point {i}");
            assert_eq!(v.strobe.len(), SCHEDULE.record_revs as usize);
        }
        assert_eq!(anon(v.clone()), anon(s.clone()), "point {i}");
    }
}

#[test]
fn continuation_lanes_join_the_wave_and_power_law_lanes_take_the_scalar_path() {
    let mut lanes = independent(random_jobs(6, 7));
    lanes.push(Lane {
        direction: Direction::Up,
        jobs: [400.0, 450.0, 500.0].map(|w| job(ContactLaw::PAPER_HERTZ, w, 20.0, 20.0, 500.0)).to_vec(),
    });
    // A continuation lane whose middle point diverges (5 mm offset on the cubic law at
    // 1000 rad/s): the next point restarts from its equilibrium on the lane's clock.
    let diverging = |w: f64| job(ContactLaw::PAPER_CUBIC, w, 20.0, if w == 1000.0 { 5000.0 } else { 15.0 }, 1000.0);
    lanes.push(Lane { direction: Direction::Down, jobs: [1100.0, 1000.0, 900.0].map(diverging).to_vec() });
    lanes.extend(independent([job(ContactLaw::Power { k: 7.2e9, n: 1.5 }, 500.0, 20.0, 20.0, 500.0)]));
    assert!(CpuSimdBackend::vectorises(&lanes[6]));
    assert!(CpuSimdBackend::vectorises(&lanes[7]));
    assert!(!CpuSimdBackend::vectorises(&lanes[8]));
    let scalar = run(&CpuBackend, &lanes);
    let simd = run(&CpuSimdBackend::new(), &lanes);
    assert_eq!(simd[6].len(), 3);
    assert!(simd[7][1].failure.is_some() && simd[7][2].failure.is_none(), "{:?}", simd[7][1].failure);
    assert_eq!(simd[6][0].backend, "cpu-simd");
    for (s, v) in scalar.into_iter().zip(simd) {
        let v: Vec<Raw> = v.into_iter().map(anon).collect();
        let s: Vec<Raw> = s.into_iter().map(anon).collect();
        assert_eq!(v, s);
    }
}

#[test]
fn a_continuation_sweep_is_bit_identical_on_both_backends_with_detected_settling() {
    let spec = sweep_gpu::spec::parse(
        "mode = \"continuation\"\n[axes]\nspeed_rad_s = { from = 300, to = 850, steps = 8 }\n\
         clearance_um = [10, 40]\n[output]\ndir = \"unused\"\n",
        "cont",
    )
    .unwrap();
    let lanes = sweep_gpu::engine::plan(&spec);
    let s = sweep_gpu::engine::schedule(&spec);
    assert!(lanes.iter().all(CpuSimdBackend::vectorises) && lanes.len() == 8);
    let scalar = CpuBackend.run(&lanes, &s, &|_| {}).unwrap();
    let simd = CpuSimdBackend::new().run(&lanes, &s, &|_| {}).unwrap();
    for (a, b) in scalar.into_iter().zip(simd) {
        assert_eq!(a.len(), 8);
        let a: Vec<Raw> = a.into_iter().map(anon).collect();
        let b: Vec<Raw> = b.into_iter().map(anon).collect();
        assert_eq!(a, b);
    }
}

#[test]
fn quick_sweep_plan_is_identical_on_both_backends() {
    let spec = sweep_gpu::spec::load(std::path::Path::new("tests/fixtures/quick72.toml")).unwrap();
    let lanes = sweep_gpu::engine::plan(&spec);
    let mut s = sweep_gpu::engine::schedule(&spec);
    s.transient_revs = 32;
    s.record_revs = 16;
    s.window_revs = 16;
    s.max_transient_revs = 512;
    assert!(s.settle_tol.is_some() && s.lyapunov == LyapunovMode::Largest);
    assert!(lanes.iter().all(CpuSimdBackend::vectorises));
    let scalar = CpuBackend.run(&lanes, &s, &|_| {}).unwrap();
    let simd = CpuSimdBackend::new().run(&lanes, &s, &|_| {}).unwrap();
    assert_eq!(scalar.len(), simd.len());
    // Points settle after different numbers of windows, so chunks are refilled as they retire.
    let settle: std::collections::BTreeSet<u32> = scalar.iter().map(|r| r[0].settle_revs).collect();
    assert!(settle.len() >= 3, "settle revolutions {settle:?}");
    assert!(scalar.iter().all(|r| r[0].lyapunov.is_some()));
    for (a, b) in scalar.into_iter().zip(simd) {
        let a: Vec<Raw> = a.into_iter().map(anon).collect();
        let b: Vec<Raw> = b.into_iter().map(anon).collect();
        assert_eq!(a, b);
    }
}

#[test]
fn the_lyapunov_spectrum_is_bit_identical_too() {
    let s = Schedule { lyapunov: LyapunovMode::Spectrum, ..SCHEDULE };
    let lanes = independent(random_jobs(20, 99));
    let scalar = CpuBackend.run(&lanes, &s, &|_| {}).unwrap();
    let simd = CpuSimdBackend::new().run(&lanes, &s, &|_| {}).unwrap();
    for (a, b) in scalar.into_iter().zip(simd) {
        assert_eq!(a[0].lyapunov.as_ref().map(|l| l.exponents_per_s.len()), Some(4));
        assert_eq!(anon(a[0].clone()), anon(b[0].clone()));
    }
}
