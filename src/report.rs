//! The `static` report (paper §2): per-ball laws from the bearing fits beside the printed ones,
//! the Eq. 3 stiffness comparison, the Hertz contacts and the load–deflection constant they
//! give beside the printed one, the static cases (sag, stiffness, natural frequencies), and the
//! CSV files behind Figs. 3 and 4 and of the cases.

use crate::format::{FIG3_COLUMNS, FIG3_CSV, FIG4_COLUMNS, FIG4_CSV, STATIC_CASES_COLUMNS};
use crate::model::contact::BallContacts;
use crate::model::{Bearing, ContactLaw};
use crate::output::{num, write_csv};
use crate::statics::{
    adm_radial_stiffness_n_per_mm, deformation_for_force_m, load_share_factor, per_ball_law, StaticCase,
    PAPER_BEARING_CUBIC, PAPER_BEARING_HERTZ,
};
use anyhow::Result;
use std::fmt::Write as _;
use std::path::Path;

/// Forces (N) at which the Eq. 3 comparison is tabulated: 1 kN to 400 kN in 1 kN steps.
fn comparison_forces_n() -> impl Iterator<Item = f64> {
    (1..=400).map(|i| i as f64 * 1000.0)
}

/// Bearing-level radial stiffness of a fit at radial force `force_n`, N/mm.
pub fn fit_stiffness_n_per_mm(law: &ContactLaw, force_n: f64) -> Option<f64> {
    deformation_for_force_m(law, force_n).map(|d| law.stiffness(d) / 1000.0)
}

/// Eq. 3 comparison of one bearing fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Eq3Comparison {
    /// Largest |K_fit − K_eq3| / K_eq3 over 1–400 kN, and the force (N) where it occurs.
    pub max_rel_error: f64,
    pub max_at_force_n: f64,
    /// Relative error (signed) at 300 kN and 400 kN.
    pub rel_error_300kn: f64,
    pub rel_error_400kn: f64,
}

/// Compares a bearing-level fit with Eq. 3 for `n_balls` balls of `ball_diameter_mm`, β = 0.
pub fn compare_eq3(law: &ContactLaw, n_balls: f64, ball_diameter_mm: f64) -> Eq3Comparison {
    let err = |f: f64| {
        let k3 = adm_radial_stiffness_n_per_mm(f, n_balls, ball_diameter_mm, 0.0);
        fit_stiffness_n_per_mm(law, f).map_or(f64::NAN, |k| (k - k3) / k3)
    };
    let (mut max_rel_error, mut max_at_force_n) = (0.0, 0.0);
    for f in comparison_forces_n() {
        let e = err(f).abs();
        if !(e <= max_rel_error * (1.0 + 1e-9)) {
            (max_rel_error, max_at_force_n) = (e, f);
        }
    }
    Eq3Comparison { max_rel_error, max_at_force_n, rel_error_300kn: err(300e3), rel_error_400kn: err(400e3) }
}

/// Ball count `n` that makes Eq. 3 equal the Hertz fit `Cb` exactly (both scale as `Fr^(1/3)`).
pub fn eq3_ball_count_matching_hertz(cb_bearing: f64, ball_diameter_mm: f64) -> f64 {
    // 1.5 Cb^(2/3) Fr^(1/3) / 1000 = 1170 (Fr n² d)^(1/3)  ⇒  n² d = (1.5 Cb^(2/3) / 1.17e6)³
    let k = 1.5 * cb_bearing.powf(2.0 / 3.0) / 1.17e6;
    (k.powi(3) / ball_diameter_mm).sqrt()
}

/// The Hertz contacts of `bearing` and the load–deflection constant they give, beside the
/// paper's printed per-ball `cb` (Eq. 6) and bearing-level `Cb` (Eq. 1).
pub fn contact_section(bearing: &Bearing) -> Result<String> {
    let mut t = String::new();
    let c = BallContacts::of(bearing);
    let limit_pa = bearing.contact_pressure_limit_mpa * 1e6;
    writeln!(
        t,
        "\nHertz contacts (docs/model.md §2a): Db = {} mm, fi = {}, fo = {} (the paper prints no conformity), \
         E = {} GPa, ν = {}:",
        bearing.ball_diameter_mm,
        bearing.inner_conformity,
        bearing.outer_conformity,
        bearing.elastic_modulus_gpa,
        bearing.poisson_ratio
    )?;
    writeln!(
        t,
        "  {:<8} {:>13} {:>9} {:>9} {:>8} {:>8} {:>8} {:>13} {:>16}",
        "contact", "Σρ [1/m]", "F(ρ)", "k = a/b", "a*", "b*", "δ*", "K [N/m^1.5]", "Q at limit [N]"
    )?;
    for (name, k) in [("inner", &c.inner), ("outer", &c.outer)] {
        writeln!(
            t,
            "  {name:<8} {:>13.6} {:>9.6} {:>9.5} {:>8.5} {:>8.5} {:>8.5} {:>13.6e} {:>16.1}",
            k.curvature_sum_per_m,
            k.curvature_difference,
            k.ellipse.ellipticity,
            k.ellipse.a_star,
            k.ellipse.b_star,
            k.ellipse.delta_star,
            k.load_deflection_constant(),
            k.load_at_pressure_n(limit_pa)
        )?;
    }
    let derived = c.load_deflection_constant();
    let ContactLaw::Hertz { cb: printed } = ContactLaw::PAPER_HERTZ else { unreachable!("a Hertz law") };
    writeln!(
        t,
        "  Load–deflection constant of a ball, inner and outer contacts in series (Harris): K = {derived:.6e} \
         N/m^1.5 derived, cb = {printed:.4e} printed (Eq. 6): printed/derived = {:.4}",
        printed / derived
    )?;
    if let ContactLaw::Hertz { cb: bearing_cb } = PAPER_BEARING_HERTZ {
        let s = load_share_factor(bearing.n_balls, 1.5);
        writeln!(
            t,
            "  Bearing level, S(1.5) K = {:.6e} N/m^1.5 derived, Cb = {bearing_cb:.4e} fitted (Eq. 1): fitted/derived = {:.4}",
            s * derived,
            bearing_cb / (s * derived)
        )?;
    }
    let q = c.load_at_pressure_n(limit_pa);
    writeln!(
        t,
        "  p0 reaches the limit {} MPa at a ball load of {q:.1} N: a deformation of {:.2} µm under the printed cb, \
         {:.2} µm under the derived K",
        bearing.contact_pressure_limit_mpa,
        (q / printed).powf(2.0 / 3.0) * 1e6,
        (q / derived).powf(2.0 / 3.0) * 1e6
    )?;
    Ok(t)
}

/// `v` at full precision (shortest round-trip digits), in scientific notation when very
/// small or large.
fn full(v: f64) -> String {
    if v == 0.0 || (1e-3..1e15).contains(&v.abs()) || !v.is_finite() {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// The static cases at full precision: equilibrium, stiffness matrix, natural frequencies,
/// the largest ball load and contact pressure.
pub fn cases_section(cases: &[StaticCase]) -> Result<String> {
    let mut t = String::new();
    writeln!(t, "\nStatic equilibrium under gravity (cage angle 0), {} case(s):", cases.len())?;
    for c in cases {
        let s = &c.system;
        writeln!(
            t,
            "  {:<6} m = {} kg, 2δ0 = {} µm, g = {} m/s², {} balls of {} mm:",
            s.law.name(),
            s.rotor.mass_kg,
            s.radial_clearance_m * 1e6,
            s.rotor.gravity_m_s2,
            s.bearing.n_balls,
            s.bearing.ball_diameter_mm
        )?;
        match &c.equilibrium {
            Ok(eq) => {
                let k = eq.stiffness_n_per_m;
                writeln!(t, "    x = {} µm, y = {} µm (static sag)", full(eq.x_m * 1e6), full(eq.y_m * 1e6))?;
                writeln!(
                    t,
                    "    Kxx = {} N/m, Kyy = {} N/m, Kxy = {} N/m",
                    full(k[0][0]),
                    full(k[1][1]),
                    full(k[0][1])
                )?;
                writeln!(
                    t,
                    "    ω1 = {} rad/s, ω2 = {} rad/s (undamped, linearised)",
                    full(eq.natural_freq_rad_s[0]),
                    full(eq.natural_freq_rad_s[1])
                )?;
                writeln!(
                    t,
                    "    most loaded ball: δ = {} µm, Q = {} N, p0 = {} MPa (limit {} MPa{})",
                    full(c.max_deformation_m * 1e6),
                    full(c.max_ball_load_n),
                    full(c.max_contact_pressure_pa * 1e-6),
                    s.bearing.contact_pressure_limit_mpa,
                    if c.max_contact_pressure_pa > s.bearing.contact_pressure_limit_mpa * 1e6 {
                        ": exceeded"
                    } else {
                        ""
                    }
                )?;
            }
            Err(e) => writeln!(t, "    {e}")?,
        }
    }
    Ok(t)
}

/// One value of a static case's row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CaseValue {
    Text(&'static str),
    Flag(bool),
    /// `None`: the case has no equilibrium.
    Number(Option<f64>),
}

/// The values of `c` in the order of [`STATIC_CASES_COLUMNS`] (the CSV rows and the Python
/// package's `static` both take them from here).
pub fn case_values(c: &StaticCase) -> [CaseValue; STATIC_CASES_COLUMNS.len()] {
    use CaseValue::{Flag, Number, Text};
    let s = &c.system;
    let eq = c.equilibrium.as_ref().ok();
    let v = |f: &dyn Fn(&crate::statics::Equilibrium) -> f64| Number(eq.map(f));
    [
        Text(s.law.name()),
        Number(Some(s.rotor.mass_kg)),
        Number(Some(s.radial_clearance_m * 1e6)),
        Number(Some(s.rotor.gravity_m_s2)),
        Flag(eq.is_some()),
        v(&|e| e.x_m * 1e6),
        v(&|e| e.y_m * 1e6),
        v(&|e| e.stiffness_n_per_m[0][0]),
        v(&|e| e.stiffness_n_per_m[1][1]),
        v(&|e| e.stiffness_n_per_m[0][1]),
        v(&|e| e.natural_freq_rad_s[0]),
        v(&|e| e.natural_freq_rad_s[1]),
        Number(Some(c.max_deformation_m * 1e6)),
        Number(Some(c.max_ball_load_n)),
        Number(Some(c.max_contact_pressure_pa * 1e-6)),
    ]
}

/// Writes the cases as a CSV table (columns [`STATIC_CASES_COLUMNS`]; a case without an
/// equilibrium has empty values).
pub fn write_cases_csv(path: &Path, cases: &[StaticCase]) -> Result<()> {
    write_csv(
        path,
        STATIC_CASES_COLUMNS,
        cases.iter().map(|c| {
            case_values(c).map(|v| match v {
                CaseValue::Text(t) => t.to_string(),
                CaseValue::Flag(b) => b.to_string(),
                CaseValue::Number(n) => n.map_or(String::new(), num),
            })
        }),
    )
}

/// Builds the report text for `bearing` and `cases` and writes `fig3_force_deformation.csv`
/// and `fig4_stiffness_force.csv` into `out_dir`.
pub fn static_report(bearing: &Bearing, cases: &[StaticCase], out_dir: &Path) -> Result<String> {
    let nb = bearing.n_balls;
    let mut t = String::new();
    writeln!(t, "Statics of {nb} balls (paper §2, docs/model.md §3)")?;
    writeln!(t, "\nLoad-share factors S(p) = Σ cos^(p+1)(iθ), θ = 360°/{nb}:")?;
    for p in [1.0, 1.5, 2.0, 3.0] {
        writeln!(t, "  S({p}) = {:.4}", load_share_factor(nb, p))?;
    }
    writeln!(t, "\nPer-ball coefficients derived from the bearing-level fits (Eqs. 1–2) vs printed (Eqs. 6–7):")?;
    writeln!(t, "  {:<24} {:>13} {:>13} {:>13} {:>9}", "coefficient", "bearing fit", "derived", "printed", "diff %")?;
    let mut rows = Vec::new();
    for (fit, printed) in
        [(PAPER_BEARING_HERTZ, ContactLaw::PAPER_HERTZ), (PAPER_BEARING_CUBIC, ContactLaw::PAPER_CUBIC)]
    {
        let derived = per_ball_law(&fit, nb);
        for ((name, fit_v), ((_, derived_v), (_, printed_v))) in
            fit.coefficients().into_iter().zip(derived.coefficients().into_iter().zip(printed.coefficients()))
        {
            rows.push((name, fit_v, derived_v, printed_v));
        }
    }
    for (name, bearing_v, derived, printed) in rows {
        let diff = 100.0 * (printed - derived) / derived;
        writeln!(t, "  {name:<24} {bearing_v:>13.4e} {derived:>13.4e} {printed:>13.4e} {diff:>+9.2}")?;
    }
    writeln!(
        t,
        "  The printed linear term ce differs from c/S(1) = c/2; the engine keeps the printed value by default."
    )?;

    let (n, d) = (nb as f64, bearing.ball_diameter_mm);
    writeln!(t, "\nAeroengine Design Manual stiffness (Eq. 3) with n = {n} balls, d = {d} mm, β = 0°:")?;
    writeln!(
        t,
        "  {:<8} {:>12} {:>14} {:>14} {:>14}",
        "fit", "max |err| %", "at force kN", "err @300kN %", "err @400kN %"
    )?;
    for (name, law) in [("hertz", PAPER_BEARING_HERTZ), ("cubic", PAPER_BEARING_CUBIC)] {
        let c = compare_eq3(&law, n, d);
        writeln!(
            t,
            "  {name:<8} {:>12.2} {:>14.0} {:>+14.2} {:>+14.2}",
            100.0 * c.max_rel_error,
            c.max_at_force_n / 1000.0,
            100.0 * c.rel_error_300kn,
            100.0 * c.rel_error_400kn
        )?;
    }
    if let ContactLaw::Hertz { cb } = PAPER_BEARING_HERTZ {
        writeln!(
            t,
            "  The paper states agreement within 1.1 % (Hertz); Eq. 3 equals the Hertz fit for n = {:.2}.",
            eq3_ball_count_matching_hertz(cb, d)
        )?;
    }

    t.push_str(&contact_section(bearing)?);
    t.push_str(&cases_section(cases)?);

    let fig3 = out_dir.join(FIG3_CSV);
    write_csv(
        &fig3,
        &FIG3_COLUMNS,
        (0..=100).map(|i| {
            let d = i as f64 * 10e-6;
            [num(d * 1e6), num(PAPER_BEARING_HERTZ.force(d)), num(PAPER_BEARING_CUBIC.force(d))]
        }),
    )?;
    let fig4 = out_dir.join(FIG4_CSV);
    write_csv(
        &fig4,
        &FIG4_COLUMNS,
        comparison_forces_n().map(|f| {
            [
                num(f),
                num(fit_stiffness_n_per_mm(&PAPER_BEARING_HERTZ, f).unwrap_or(f64::NAN)),
                num(fit_stiffness_n_per_mm(&PAPER_BEARING_CUBIC, f).unwrap_or(f64::NAN)),
                num(adm_radial_stiffness_n_per_mm(f, n, d, 0.0)),
            ]
        }),
    )?;
    writeln!(t, "\nWrote {} and {}", fig3.display(), fig4.display())?;
    Ok(t)
}
