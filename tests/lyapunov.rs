//! Lyapunov exponents from the variational equations (docs/model.md §7) and the motion classes
//! built on them: identities that need no reference, the divergence of two nearby
//! trajectories, and the issue's misclassified torus.

use std::f64::consts::TAU;
use sweep_gpu::engine::cpu::CpuBackend;
use sweep_gpu::engine::{self, resolve_steps_per_rev, Backend, Job, Lane, Schedule};
use sweep_gpu::integrate::Trajectory;
use sweep_gpu::lyapunov::{estimate, initial_tangents, renormalize, LyapunovMode};
use sweep_gpu::model::{ContactLaw, System};
use sweep_gpu::observe::Motion;
use sweep_gpu::spec::{Direction, Point, Start};
use sweep_gpu::statics::equilibrium;

/// The paper's rotor (m = 500 kg, c = 5000 N·s/m) with clearance and offset in µm.
fn system(law: ContactLaw, clearance_um: f64, e_um: f64) -> System {
    let mut s = System::paper_default(law);
    s.radial_clearance_m = clearance_um * 1e-6;
    s.rotor.eccentricity_m = e_um * 1e-6;
    s.rotor.damping_n_s_per_m = 5000.0;
    s
}

/// A trajectory from the static equilibrium carrying `k` tangent vectors.
fn trajectory(s: &System, speed: f64, steps_per_rev: u32, k: usize) -> Trajectory {
    let eq = equilibrium(s, 0.0).expect("equilibrium");
    let mut t = Trajectory::new(s, speed, steps_per_rev, [eq.x_m, eq.y_m, 0.0, 0.0]);
    t.tangents = initial_tangents(k, speed);
    t
}

/// `−c/m`, 1/s.
fn c_over_m(s: &System) -> f64 {
    s.rotor.damping_n_s_per_m / s.rotor.mass_kg
}

#[test]
fn the_spectrum_sums_to_minus_2c_over_m() {
    // Liouville: trace J = −2c/m. The RK4 tangent map's determinant differs from exp(h trace J)
    // by O((ωn h)^5) per step: 2.5e-8 relative at 256 steps per revolution here.
    for (law, speed, clearance) in [(ContactLaw::PAPER_HERTZ, 300.0, 20.0), (ContactLaw::PAPER_CUBIC, 700.0, 40.0)] {
        let s = system(law, clearance, 20.0);
        let mut t = trajectory(&s, speed, 256, 4);
        t.run(16, |_| {}).unwrap();
        t.log_growth.clear();
        t.run(32, |_| {}).unwrap();
        let e = estimate(&t.log_growth, 4, TAU / speed).unwrap();
        let sum: f64 = e.exponents_per_s.iter().sum();
        let expected = -2.0 * c_over_m(&s);
        assert!(((sum - expected) / expected).abs() < 1e-6, "{}: sum {sum} vs {expected}", law.name());
        // Ordered as the Gram–Schmidt sweep makes them, each a rate in 1/s of the right size.
        assert!(e.exponents_per_s.iter().all(|l| l.is_finite() && l.abs() < 100.0), "{e:?}");
    }
}

#[test]
fn a_small_orbit_whose_contact_set_never_changes_has_lambda1_minus_c_over_2m() {
    // A 200 µm preload (2δ0 = −200 µm) keeps every ball in contact while the shaft centre
    // stays within 100 µm of the bearing centre; then ξ = e^(−ct/2m) z with z an elliptic
    // Hill equation, so every exponent is −c/(2m) = −5/s.
    let s = system(ContactLaw::PAPER_HERTZ, -200.0, 2.0);
    let speed = 300.0;
    let mut t = trajectory(&s, speed, 256, 4);
    t.run(64, |_| {}).unwrap();
    t.log_growth.clear();
    let mut radius: f64 = 0.0;
    t.run(512, |v| radius = radius.max(v.state[0].hypot(v.state[1]))).unwrap();
    assert!(radius < 0.5 * 100e-6, "every ball stays in contact only while r < 100 µm: {radius:e}");
    let e = estimate(&t.log_growth, 4, TAU / speed).unwrap();
    let expected = -0.5 * c_over_m(&s);
    for (l, se) in e.exponents_per_s.iter().zip(&e.stderr_per_s) {
        assert!((l - expected).abs() <= 3.0 * se + 0.05, "{l} ± {se} vs {expected}");
    }
    // The largest alone, from one vector, agrees.
    let mut t = trajectory(&s, speed, 256, 1);
    t.run(64, |_| {}).unwrap();
    t.log_growth.clear();
    t.run(512, |_| {}).unwrap();
    let (l1, se) = estimate(&t.log_growth, 1, TAU / speed).unwrap().largest().unwrap();
    assert!((l1 - expected).abs() <= 3.0 * se + 0.05, "{l1} ± {se}");
}

/// λ1 of `revs` revolutions from the variational equations and from the separation of a
/// trajectory started `d0` away (Benettin with finite differences, renormalised to `d0`
/// every revolution in the same norm), over the same revolutions after `transient`.
fn variational_and_two_trajectory_lambda1(s: &System, speed: f64, transient: u64, revs: u64) -> (f64, f64, f64) {
    let n = resolve_steps_per_rev(s, speed, 256, 32);
    let mut a = trajectory(s, speed, n, 1);
    a.run(transient, |_| {}).unwrap();
    a.log_growth.clear();
    let d0 = 1e-10;
    // The same direction as the tangent vector (with degenerate exponents, as on a regular
    // point, the finite-time growth depends on it).
    let mut dir = a.tangents.clone();
    let mut b = a.clone();
    b.tangents.clear();
    let mut fd_sum = 0.0;
    for _ in 0..revs {
        b.state = std::array::from_fn(|i| a.state[i] + d0 * dir[0][i]);
        a.run(1, |_| {}).unwrap();
        b.run(1, |_| {}).unwrap();
        dir[0] = std::array::from_fn(|i| (b.state[i] - a.state[i]) / d0);
        let mut g = [0.0];
        renormalize(&mut dir, speed, &mut g);
        fd_sum += g[0];
    }
    let var = estimate(&a.log_growth, 1, TAU / speed).unwrap();
    let (l, se) = var.largest().unwrap();
    (l, fd_sum / (revs as f64 * TAU / speed), se)
}

#[test]
fn variational_lambda1_matches_two_nearby_trajectories_on_a_regular_point() {
    let s = system(ContactLaw::PAPER_HERTZ, 20.0, 20.0);
    let (var, fd, se) = variational_and_two_trajectory_lambda1(&s, 300.0, 128, 256);
    assert!(var < -3.0 * se && var < 0.0, "regular: λ1 = {var} ± {se}");
    assert!((var - fd).abs() < 1e-3, "variational {var} vs two trajectories {fd}");
}

/// Fixture found with a sweep (the 72-point quick sweep, `tests/fixtures/quick72.toml`, Hertz, 1000 rad/s, 2δ0 = 40 µm): λ1 ≈ +24/s
/// over 512 revolutions, a chaotic response.
#[test]
fn variational_lambda1_matches_two_nearby_trajectories_on_a_chaotic_point() {
    let s = system(ContactLaw::PAPER_HERTZ, 40.0, 20.0);
    let (var, fd, se) = variational_and_two_trajectory_lambda1(&s, 1000.0, 256, 512);
    assert!(var > 3.0 * se && var > 5.0, "chaotic: λ1 = {var} ± {se}");
    assert!((var - fd).abs() < 1e-3 * var.abs(), "variational {var} vs two trajectories {fd}");
}

/// One independent point at the spec's defaults (settle detection, λ1): its raw record and
/// its motion class.
fn run_point(law: ContactLaw, speed: f64, clearance_um: f64) -> (engine::Raw, Motion) {
    let s = system(law, clearance_um, 20.0);
    let point = Point {
        law_index: matches!(law, ContactLaw::Cubic { .. }) as usize,
        speed_rad_s: speed,
        clearance_um,
        eccentricity_um: 20.0,
        mass_kg: 500.0,
        start: Start::Equilibrium,
    };
    let job = Job { point, system: s, steps_per_rev: resolve_steps_per_rev(&s, speed, 256, 32) };
    let lanes = [Lane { direction: Direction::None, jobs: vec![job] }];
    let schedule = Schedule::new(64, 32, 64, 32);
    let raws = CpuBackend.run(&lanes, &schedule, &|_| {}).unwrap();
    let raw = raws[0][0].clone();
    let result = engine::summarize(&lanes, raws, &schedule, sweep_gpu::spec::Spectra::Off).unwrap().remove(0);
    (raw, result.motion().unwrap())
}

#[test]
fn the_issue_torus_is_a_torus_and_chaos_is_chaotic() {
    // Cubic, 700 rad/s, m = 500 kg, c = 5000 N·s/m, e = 20 µm, 2δ0 = 20 µm: a smooth stable
    // torus whose section wiggles with the ball-pass phase, once mislabelled by a section-only rule.
    let (raw, motion) = run_point(ContactLaw::PAPER_CUBIC, 700.0, 20.0);
    assert!(raw.settled(), "settles (after {} revolutions)", raw.settle_revs);
    let (l1, se) = raw.lyapunov.as_ref().unwrap().largest().unwrap();
    assert!(l1 < -se, "regular: λ1 = {l1} ± {se}");
    assert_eq!(motion, Motion::Torus);
    let (raw, motion) = run_point(ContactLaw::PAPER_HERTZ, 1000.0, 40.0);
    assert_eq!(motion, Motion::Chaotic, "{:?}", raw.lyapunov);
    assert!(!raw.settled(), "a chaotic point has no settled state");
    assert_eq!(LyapunovMode::Largest.vectors(), 1);
}
