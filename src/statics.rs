//! Statics (paper §2, docs/model.md §3): bearing-level fits to per-ball laws, the Aeroengine Design
//! Manual stiffness (paper Eq. 3), and the static equilibrium of the shaft.

use crate::error::InputError;
use crate::model::{Coeffs, ContactLaw, System};
use nalgebra::{Matrix2, SymmetricEigen, Vector2};

/// Paper Eq. (1): bearing-level Hertz fit `Fr = Cb δr^1.5`, `Cb` in N/m^1.5.
pub const PAPER_BEARING_HERTZ: ContactLaw = ContactLaw::Hertz { cb: 13.26e9 };
/// Paper Eq. (2): bearing-level cubic fit `Fr = a δr³ + b δr² + c δr` (N/m³, N/m², N/m).
pub const PAPER_BEARING_CUBIC: ContactLaw = ContactLaw::Cubic { a: -2.38e14, b: 5.86e11, c: 6.73e7 };

/// Load-share factor `S(p) = Σ cos^(p+1)(iθ)` over the balls with `|iθ| < 90°`, θ = 2π/Nb,
/// one ball on the load line: a per-ball term `k δ^p` sums to a bearing-level `S(p) k δr^p`.
pub fn load_share_factor(n_balls: u32, p: f64) -> f64 {
    let theta = std::f64::consts::TAU / n_balls as f64;
    (0..n_balls).map(|i| (i as f64 * theta).cos()).filter(|c| *c > 1e-12).map(|c| c.powf(p + 1.0)).sum()
}

/// Per-ball law whose zero-clearance bearing-level sum is `bearing_law` (each power term
/// divided by its own `S(p)`).
pub fn per_ball_law(bearing_law: &ContactLaw, n_balls: u32) -> ContactLaw {
    let s = |p| load_share_factor(n_balls, p);
    match *bearing_law {
        ContactLaw::Hertz { cb } => ContactLaw::Hertz { cb: cb / s(1.5) },
        ContactLaw::Cubic { a, b, c } => ContactLaw::Cubic { a: a / s(3.0), b: b / s(2.0), c: c / s(1.0) },
        ContactLaw::Power { k, n } => ContactLaw::Power { k: k / s(n), n },
    }
}

/// Aeroengine Design Manual radial stiffness (paper Eq. 3) in N/mm:
/// `Krr = 0.117e4 (Fr n² d cos⁵β)^(1/3)` with `Fr` in N, `n` balls, `d` in mm, `β` in rad.
pub fn adm_radial_stiffness_n_per_mm(force_n: f64, n_balls: f64, ball_diameter_mm: f64, contact_angle_rad: f64) -> f64 {
    0.117e4 * (force_n * n_balls * n_balls * ball_diameter_mm * contact_angle_rad.cos().powi(5)).cbrt()
}

/// Deformation `δr` in m at which a bearing-level law carries `force_n`, on its rising branch
/// (bisection; `None` if the law never reaches that force before its stiffness vanishes).
pub fn deformation_for_force_m(law: &ContactLaw, force_n: f64) -> Option<f64> {
    if force_n <= 0.0 {
        return Some(0.0);
    }
    // Upper end of the rising branch: where the stiffness first turns non-positive (cubic),
    // or a deformation large enough for any practical force (1 m).
    let mut hi = 1.0;
    if let ContactLaw::Cubic { .. } = law {
        let (mut a, mut b) = (0.0, 1.0);
        if law.stiffness(b) < 0.0 {
            for _ in 0..200 {
                let m = 0.5 * (a + b);
                if law.stiffness(m) > 0.0 {
                    a = m
                } else {
                    b = m
                }
            }
            hi = a;
        }
    }
    if law.force(hi) < force_n {
        return None;
    }
    let mut lo = 0.0;
    for _ in 0..200 {
        let m = 0.5 * (lo + hi);
        if law.force(m) < force_n {
            lo = m
        } else {
            hi = m
        }
    }
    Some(0.5 * (lo + hi))
}

/// Static equilibrium of the shaft and its linearisation there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Equilibrium {
    /// Shaft centre, m (y positive downward).
    pub x_m: f64,
    pub y_m: f64,
    /// Bearing stiffness matrix there, N/m.
    pub stiffness_n_per_m: [[f64; 2]; 2],
    /// Undamped linearised natural frequencies `√(λ(K)/m)`, rad/s, ascending.
    pub natural_freq_rad_s: [f64; 2],
    /// Norm of the force residual at the solution, N.
    pub residual_n: f64,
    /// Newton iterations used.
    pub iterations: u32,
}

/// Equilibrium could not be found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("static equilibrium did not converge after {iterations} iterations (residual {residual_n:.3e} N of load {load_n:.3e} N)")]
pub struct EquilibriumError {
    pub iterations: u32,
    pub residual_n: f64,
    pub load_n: f64,
}

/// Relative force residual at which Newton's method stops.
pub const EQUILIBRIUM_REL_TOL: f64 = 1e-12;

/// Static equilibrium under gravity `m g` along +y, at cage angle `cage_angle_rad`.
pub fn equilibrium(system: &System, cage_angle_rad: f64) -> Result<Equilibrium, EquilibriumError> {
    let load = [0.0, system.rotor.mass_kg * system.rotor.gravity_m_s2];
    equilibrium_under(system, cage_angle_rad, load)
}

/// Position where the bearing force balances the external force `load_n` = (Fx, Fy) in N.
///
/// Damped Newton on nalgebra. A cold start inside the clearance (no ball touches, zero
/// stiffness) is first moved along the load to the clearance circle; each Newton step is
/// halved until the residual falls, which handles the vanishing Hertz stiffness at first touch.
pub fn equilibrium_under(
    system: &System,
    cage_angle_rad: f64,
    load_n: [f64; 2],
) -> Result<Equilibrium, EquilibriumError> {
    equilibrium_from(system, cage_angle_rad, load_n, [0.0, 0.0])
}

/// As [`equilibrium_under`], from the start position `start_m` (x, y) in m.
pub fn equilibrium_from(
    system: &System,
    cage_angle_rad: f64,
    load_n: [f64; 2],
    start_m: [f64; 2],
) -> Result<Equilibrium, EquilibriumError> {
    let co = Coeffs::new(system, 0.0);
    let cage = (cage_angle_rad.cos(), cage_angle_rad.sin());
    let load = Vector2::new(load_n[0], load_n[1]);
    let load_norm = load.norm();
    let residual = |p: &Vector2<f64>| {
        let (fx, fy, _) = co.bearing_force(p.x, p.y, cage);
        Vector2::new(fx, fy) - load
    };
    let stiffness = |p: &Vector2<f64>| {
        let k = co.stiffness_matrix(p.x, p.y, cage);
        Matrix2::new(k[0][0], k[0][1], k[1][0], k[1][1])
    };
    let finish = |p: Vector2<f64>, iterations: u32| {
        let k = stiffness(&p);
        let eig = SymmetricEigen::new(k).eigenvalues;
        let (l0, l1) = (eig[0].min(eig[1]).max(0.0), eig[0].max(eig[1]).max(0.0));
        Equilibrium {
            x_m: p.x,
            y_m: p.y,
            stiffness_n_per_m: [[k[(0, 0)], k[(0, 1)]], [k[(1, 0)], k[(1, 1)]]],
            natural_freq_rad_s: [(l0 / system.rotor.mass_kg).sqrt(), (l1 / system.rotor.mass_kg).sqrt()],
            residual_n: residual(&p).norm(),
            iterations,
        }
    };
    if load_norm == 0.0 {
        return Ok(finish(Vector2::zeros(), 0));
    }
    // A start where no ball touches (inside the clearance) first moves along the load until
    // the first ball is 1 nm into contact.
    let dir = load / load_norm;
    let mut p = Vector2::new(start_m[0], start_m[1]);
    let (_, _, max_d) = co.bearing_force(p.x, p.y, cage);
    if !(max_d > 0.0) {
        let step = std::f64::consts::TAU / system.bearing.n_balls as f64;
        p += dir
            * (0..system.bearing.n_balls)
                .map(|j| {
                    let n = Vector2::new(
                        (cage_angle_rad + j as f64 * step).cos(),
                        (cage_angle_rad + j as f64 * step).sin(),
                    );
                    let along = dir.dot(&n);
                    if along > 1e-12 {
                        (co.half_clearance + 1e-9 - p.dot(&n)) / along
                    } else {
                        f64::INFINITY
                    }
                })
                .fold(f64::INFINITY, f64::min);
    }
    let tol = EQUILIBRIUM_REL_TOL * load_norm;
    let mut r = residual(&p);
    for it in 1..=200 {
        if r.norm() <= tol {
            return Ok(finish(p, it - 1));
        }
        let k = stiffness(&p);
        // Regularise a (near-)singular stiffness: one ball touching, or none.
        let scale = k.norm().max(1.0);
        let step = (k + Matrix2::identity() * scale * 1e-9).lu().solve(&r).unwrap_or_else(|| -dir * 1e-7);
        let mut t = 1.0;
        loop {
            let trial = p - step * t;
            let rt = residual(&trial);
            if rt.norm() < r.norm() || t < 1e-12 {
                p = trial;
                r = rt;
                break;
            }
            t *= 0.5;
        }
    }
    if r.norm() <= tol {
        return Ok(finish(p, 200));
    }
    Err(EquilibriumError { iterations: 200, residual_n: r.norm(), load_n: load_norm })
}

/// Most static cases one `static` call solves (laws × masses × clearances).
pub const MAX_STATIC_CASES: usize = 100_000;

/// The static equilibrium of one case (a law, a mass and a clearance on a bearing, gravity
/// along +y, cage angle 0) with the largest ball load and contact pressure there.
#[derive(Debug, Clone, PartialEq)]
pub struct StaticCase {
    pub system: System,
    pub equilibrium: Result<Equilibrium, EquilibriumError>,
    /// Largest ball deformation at the equilibrium, m.
    pub max_deformation_m: f64,
    /// Load of that ball through the law, N.
    pub max_ball_load_n: f64,
    /// Hertz pressure at its more stressed contact, Pa (docs/model.md §2a).
    pub max_contact_pressure_pa: f64,
}

/// Solves every case of `laws` × `masses` (kg) × `clearances` (2δ0, µm) on `bearing` under
/// `gravity_m_s2` (in that order, clearance fastest). A value out of range, or a mass or
/// clearance given twice, is an error naming `mass_kg`, `clearance_um` or `gravity_m_s2`; more
/// than [`MAX_STATIC_CASES`] names `cases`.
pub fn static_cases(
    bearing: &crate::model::Bearing,
    laws: &[ContactLaw],
    gravity_m_s2: f64,
    masses_kg: &[f64],
    clearances_um: &[f64],
) -> Result<Vec<StaticCase>, InputError> {
    let (lo, hi) = crate::model::ranges::MASS_KG_RANGE;
    if let Some(&m) = masses_kg.iter().find(|m| !(m.is_finite() && **m >= lo && **m <= hi)) {
        return Err(InputError::new("mass_kg", m, format!("must be a mass from {lo} to {hi} kg")));
    }
    let (lo, hi) = crate::model::ranges::CLEARANCE_UM_RANGE;
    if let Some(&c) = clearances_um.iter().find(|c| !(c.is_finite() && **c >= lo && **c <= hi)) {
        return Err(InputError::new("clearance_um", c, format!("must be a clearance from {lo} to {hi} µm")));
    }
    for (key, values, unit) in [("mass_kg", masses_kg, "kg"), ("clearance_um", clearances_um, "µm")] {
        if let Some((i, v)) = values.iter().enumerate().find(|(i, v)| values[..*i].contains(v)) {
            return Err(InputError::new(
                key,
                values.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(","),
                format!("each value once: {v} {unit} is given again as value {}", i + 1),
            ));
        }
    }
    let (lo, hi) = crate::model::ranges::GRAVITY_M_S2_RANGE;
    if !(gravity_m_s2.is_finite() && (lo..=hi).contains(&gravity_m_s2)) {
        return Err(InputError::new("gravity_m_s2", gravity_m_s2, format!("must be from {lo} to {hi} m/s²")));
    }
    let n = laws.len().saturating_mul(masses_kg.len()).saturating_mul(clearances_um.len());
    if n > MAX_STATIC_CASES {
        return Err(InputError::new(
            "cases",
            format!(
                "{} laws × {} masses × {} clearances = {n} cases",
                laws.len(),
                masses_kg.len(),
                clearances_um.len()
            ),
            format!("at most {MAX_STATIC_CASES} static cases"),
        ));
    }
    let mut cases = Vec::with_capacity(n);
    for law in laws {
        for &mass_kg in masses_kg {
            for &clearance_um in clearances_um {
                let system = System {
                    bearing: *bearing,
                    law: *law,
                    rotor: crate::model::Rotor { mass_kg, gravity_m_s2, ..crate::model::Rotor::default() },
                    radial_clearance_m: clearance_um * 1e-6,
                };
                cases.push(static_case(&system));
            }
        }
    }
    Ok(cases)
}

/// Solves the static case of `system` (0 deformation, load and pressure when it has no equilibrium).
pub fn static_case(system: &System) -> StaticCase {
    let equilibrium = equilibrium(system, 0.0);
    let max_deformation_m = match &equilibrium {
        Ok(eq) => Coeffs::new(system, 0.0).bearing_force(eq.x_m, eq.y_m, (1.0, 0.0)).2.max(0.0),
        Err(_) => 0.0,
    };
    let max_ball_load_n = system.law.peak_force_up_to(max_deformation_m);
    let contacts = crate::model::contact::BallContacts::of(&system.bearing);
    StaticCase {
        system: *system,
        equilibrium,
        max_deformation_m,
        max_ball_load_n,
        max_contact_pressure_pa: contacts.max_pressure_pa(max_ball_load_n),
    }
}
