//! Model, statics and reference-integrator properties (issue: model and f64 reference).

use std::f64::consts::TAU;
use sweep_gpu::integrate::rk4_step;
use sweep_gpu::integrate::Trajectory;
use sweep_gpu::model::{Bearing, Coeffs, ContactLaw, Phase, Rotor, System};
use sweep_gpu::statics::*;

fn sys(law: ContactLaw) -> System {
    System::paper_default(law)
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn load_share_factors_for_eight_balls() {
    for (p, s) in [(1.5, 1.8409), (3.0, 1.5), (2.0, 1.7071), (1.0, 2.0)] {
        let got = load_share_factor(8, p);
        assert!((got - s).abs() < 5e-5, "S({p}) = {got}, expected {s}");
    }
}

#[test]
fn per_ball_laws_recover_the_paper_to_three_figures_except_the_linear_term() {
    let three_sig = |a: f64, b: f64| rel(a, b) < 5e-3;
    match per_ball_law(&PAPER_BEARING_HERTZ, 8) {
        ContactLaw::Hertz { cb } => assert!(three_sig(cb, 7.20e9), "cb = {cb}"),
        l => panic!("wrong law {l:?}"),
    }
    match per_ball_law(&PAPER_BEARING_CUBIC, 8) {
        ContactLaw::Cubic { a, b, c } => {
            assert!(three_sig(a, -1.59e14), "ae = {a}");
            assert!(three_sig(b, 3.43e11), "be = {b}");
            // The linear term comes out c/2 = 3.365e7, not the printed 3.67e7 (docs/model.md §3).
            assert!((c - 3.365e7).abs() < 1e3, "c/S(1) = {c}");
            assert!(rel(3.67e7, c) > 0.09 && rel(3.67e7, c) < 0.091, "discrepancy {}", rel(3.67e7, c));
        }
        l => panic!("wrong law {l:?}"),
    }
}

#[test]
fn equilibrium_balances_gravity_and_sag_grows_with_mass() {
    for law in [ContactLaw::PAPER_HERTZ, ContactLaw::PAPER_CUBIC] {
        let mut last_sag = 0.0;
        for mass in [250.0, 500.0, 750.0, 1000.0] {
            let mut s = sys(law);
            s.rotor.mass_kg = mass;
            let eq = equilibrium(&s, 0.0).unwrap();
            let weight = mass * 9.81;
            assert!(eq.residual_n / weight < 1e-9, "residual {} N", eq.residual_n);
            // Independent check of the residual through the RHS: zero acceleration at rest.
            let co = Coeffs::new(&s, 0.0);
            let (fx, fy, _) = co.bearing_force(eq.x_m, eq.y_m, (1.0, 0.0));
            assert!(fx.abs() / weight < 1e-9 && (fy - weight).abs() / weight < 1e-9);
            // A ball sits on the load line at cage angle 0 (balls at 0°, 45°, 90°, ...).
            assert!(eq.x_m.abs() < 1e-15, "x = {}", eq.x_m);
            assert!(eq.y_m > s.half_clearance_m() && eq.y_m > last_sag, "sag {} after {}", eq.y_m, last_sag);
            last_sag = eq.y_m;
        }
    }
}

#[test]
fn equilibrium_converges_from_inside_the_clearance_at_any_cage_angle() {
    for law in [ContactLaw::PAPER_HERTZ, ContactLaw::PAPER_CUBIC] {
        let s = sys(law);
        let reference = equilibrium_under(&s, 0.3, [0.0, 500.0 * 9.81]).unwrap();
        for start in [[0.0, 0.0], [3e-6, -4e-6], [-9e-6, 0.0]] {
            let eq = equilibrium_from(&s, 0.3, [0.0, 500.0 * 9.81], start).unwrap();
            assert!(eq.residual_n < 1e-9 * 500.0 * 9.81);
            assert!((eq.x_m - reference.x_m).abs() < 1e-12 && (eq.y_m - reference.y_m).abs() < 1e-12);
        }
    }
}

/// Energy: kinetic + contact potential − m g y.
fn energy(co: &Coeffs<f64>, m: f64, g: f64, s: &[f64; 4], cage: (f64, f64)) -> f64 {
    0.5 * m * (s[2] * s[2] + s[3] * s[3]) + co.contact_potential(s[0], s[1], cage) - m * g * s[1]
}

#[test]
fn rk4_conserves_energy_without_damping_or_rotation() {
    for law in [ContactLaw::PAPER_HERTZ, ContactLaw::PAPER_CUBIC] {
        let mut s = sys(law);
        s.rotor.damping_n_s_per_m = 0.0;
        let eq = equilibrium(&s, 0.0).unwrap();
        let co = Coeffs::new(&s, 0.0);
        let ph = Phase { shaft: (1.0, 0.0), cage: (1.0, 0.0) };
        let period = TAU / eq.natural_freq_rad_s[1];
        // RK4's own dissipation is ~(ωh)^6/72 of the energy per step: 128 steps per period
        // give ~2e-5 over 1000 periods, so 5e-5 catches any real error.
        let h = period / 128.0;
        // 4 µm off equilibrium in x and y: the loaded balls stay loaded, the others free.
        let mut st = [eq.x_m + 4e-6, eq.y_m + 4e-6, 0.0, 0.0];
        let e0 = energy(&co, s.rotor.mass_kg, 9.81, &st, ph.cage);
        let e_rest = energy(&co, s.rotor.mass_kg, 9.81, &[eq.x_m, eq.y_m, 0.0, 0.0], ph.cage);
        let mut worst: f64 = 0.0;
        for _ in 0..1000 * 128 {
            st = rk4_step(&co, &st, h, &ph, &ph, &ph).0;
            let e = energy(&co, s.rotor.mass_kg, 9.81, &st, ph.cage);
            worst = worst.max((e - e0).abs() / (e0 - e_rest));
        }
        assert!(worst < 5e-5, "{}: relative energy drift {worst:.3e} over 1000 periods", law.name());
    }
}

#[test]
fn small_oscillation_runs_at_the_linearised_natural_frequency() {
    for law in [ContactLaw::PAPER_HERTZ, ContactLaw::PAPER_CUBIC] {
        let mut s = sys(law);
        s.rotor.damping_n_s_per_m = 0.0;
        let eq = equilibrium(&s, 0.0).unwrap();
        let co = Coeffs::new(&s, 0.0);
        let ph = Phase { shaft: (1.0, 0.0), cage: (1.0, 0.0) };
        // By symmetry y is a principal direction; its stiffness is the larger eigenvalue.
        let omega_y = eq.natural_freq_rad_s[1];
        assert!(rel(eq.stiffness_n_per_m[1][1], s.rotor.mass_kg * omega_y * omega_y) < 1e-9);
        let h = TAU / omega_y / 200.0;
        let mut st = [eq.x_m, eq.y_m + 1e-9, 0.0, 0.0];
        let (mut crossings, mut first, mut last) = (0u32, 0.0, 0.0);
        let mut prev = st[1] - eq.y_m;
        for i in 1..=200 * 50 {
            st = rk4_step(&co, &st, h, &ph, &ph, &ph).0;
            let d = st[1] - eq.y_m;
            if prev > 0.0 && d <= 0.0 {
                let t = (i as f64 - 1.0 + prev / (prev - d)) * h;
                if crossings == 0 {
                    first = t
                } else {
                    last = t
                }
                crossings += 1;
            }
            prev = d;
        }
        let measured = TAU * (crossings - 1) as f64 / (last - first);
        assert!(rel(measured, omega_y) < 5e-3, "{}: {measured} vs {omega_y} rad/s", law.name());
    }
}

#[test]
fn rk4_is_fourth_order_when_contact_never_changes() {
    // Preload (negative clearance, bypassing validation on purpose) keeps all 8 balls loaded,
    // so the cubic law is smooth along the whole trajectory, cage rotation and unbalance included.
    let mut s = sys(ContactLaw::PAPER_CUBIC);
    s.radial_clearance_m = -100e-6;
    let speed = 300.0;
    let end = |n: u32| {
        let mut t = Trajectory::new(&s, speed, n, [0.0, 0.0, 0.0, 0.0]);
        let mut min_d = f64::INFINITY;
        t.run(5, |_| {}).unwrap();
        t.run(1, |v| {
            // The smallest ball deformation over all directions bounds every ball's.
            let r = (v.state[0].powi(2) + v.state[1].powi(2)).sqrt();
            min_d = min_d.min(-r - s.half_clearance_m());
        })
        .unwrap();
        assert!(min_d > 0.0, "a ball may have left contact: {min_d}");
        t.state
    };
    let reference = end(4096);
    let err = |n| {
        let e = end(n);
        ((e[0] - reference[0]).powi(2) + (e[1] - reference[1]).powi(2)).sqrt()
    };
    let errs: Vec<f64> = [64, 128, 256].into_iter().map(err).collect();
    for w in errs.windows(2) {
        let ratio = w[0] / w[1];
        assert!((12.0..=20.0).contains(&ratio), "error ratio {ratio} (errors {errs:?})");
    }
}

/// A small deterministic generator for random states.
fn lcg(seed: &mut u64) -> f64 {
    *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    (*seed >> 11) as f64 / (1u64 << 53) as f64
}

#[test]
fn f32_and_f64_right_hand_sides_agree_to_f32_precision() {
    let mut seed = 7;
    for law in [ContactLaw::PAPER_HERTZ, ContactLaw::PAPER_CUBIC] {
        let co64 = Coeffs::new(&sys(law), 500.0);
        let co32: Coeffs<f32> = co64.cast();
        for _ in 0..1000 {
            let st = [
                (lcg(&mut seed) - 0.5) * 160e-6,
                (lcg(&mut seed) - 0.3) * 160e-6,
                (lcg(&mut seed) - 0.5) * 0.1,
                (lcg(&mut seed) - 0.5) * 0.1,
            ];
            let (a, b) = (lcg(&mut seed) * TAU, lcg(&mut seed) * TAU);
            let ph = Phase { shaft: (a.cos(), a.sin()), cage: (b.cos(), b.sin()) };
            let ph32 = Phase { shaft: (a.cos() as f32, a.sin() as f32), cage: (b.cos() as f32, b.sin() as f32) };
            let st32 = st.map(|v| v as f32);
            let (d64, _) = co64.derivative(&st, &ph);
            let (d32, _) = co32.derivative(&st32, &ph32);
            let (fx, fy, _) = co64.bearing_force(st[0], st[1], ph.cage);
            let scale = 9.81 + co64.unbalance + (fx.abs() + fy.abs() + 5000.0 * 0.1) * co64.inv_mass;
            for i in 2..4 {
                let e = (d32[i] as f64 - d64[i]).abs() / scale;
                assert!(e < 2e-6, "{}: component {i} differs by {e:.2e} of scale {scale}", law.name());
            }
        }
    }
}

#[test]
fn invalid_parameters_are_rejected_with_name_value_and_range() {
    let base = sys(ContactLaw::PAPER_HERTZ);
    let cases: Vec<(System, &str, &str)> = vec![
        (System { rotor: Rotor { mass_kg: -1.0, ..base.rotor }, ..base }, "rotor.mass_kg", "-1"),
        (System { rotor: Rotor { damping_n_s_per_m: -5.0, ..base.rotor }, ..base }, "rotor.damping_n_s_per_m", "-5"),
        (System { rotor: Rotor { eccentricity_m: f64::NAN, ..base.rotor }, ..base }, "rotor.eccentricity_m", "NaN"),
        (System { radial_clearance_m: -1e-6, ..base }, "radial_clearance_m", "-1e-6"),
        (System { radial_clearance_m: f64::INFINITY, ..base }, "radial_clearance_m", "inf"),
        (System { bearing: Bearing { n_balls: 2, ..Bearing::SKF_6312 }, ..base }, "bearing.n_balls", "2"),
        (
            System { bearing: Bearing { inner_race_radius_mm: 60.0, ..Bearing::SKF_6312 }, ..base },
            "bearing.inner_race_radius_mm",
            "60",
        ),
        (System { law: ContactLaw::Hertz { cb: 0.0 }, ..base }, "law.hertz_cb_n_per_m1_5", "0"),
    ];
    for (s, key, value) in cases {
        let e = s.validate().expect_err(key);
        let msg = e.to_string();
        assert_eq!(e.key, key);
        assert!(msg.contains(key) && msg.contains(value) && msg.contains("must be"), "message: {msg}");
    }
    assert!(base.validate().is_ok());
}
