//! A spec printed back as TOML with every default resolved (`spec_toml` of a manifest):
//! parsing it gives the same spec. Its SHA-256, and the file-level metadata of the Parquet
//! files, come from that text.

use super::types::*;
use crate::model::ContactLaw;
use serde::Serialize;
use toml::Value;

impl Spec {
    /// The SHA-256 (hex) of the resolved spec without its output directory: equal for two runs
    /// (or shards) of one sweep wherever they write, different for any other sweep.
    pub fn sha256(&self) -> String {
        use sha2::{Digest, Sha256};
        let mut s = self.clone();
        s.output.dir = std::path::PathBuf::new();
        crate::provenance::hex(&Sha256::digest(s.to_toml().as_bytes()))
    }

    /// The file-level metadata of this sweep's Parquet files.
    pub fn file_meta(&self) -> crate::columnar::FileMeta {
        crate::columnar::FileMeta { spec_sha256: self.sha256(), spec_name: self.name.clone() }
    }

    /// The spec as TOML, defaults resolved: parsing it gives this spec back.
    pub fn to_toml(&self) -> String {
        let list = |v: &[f64]| format!("[{}]", v.iter().map(|x| format!("{x:?}")).collect::<Vec<_>>().join(", "));
        let quoted = |v: &[&str]| format!("[{}]", v.iter().map(|x| format!("\"{x}\"")).collect::<Vec<_>>().join(", "));
        let mut t = String::new();
        let mut line = |l: String| {
            t.push_str(&l);
            t.push('\n');
        };
        line(format!("name = {}", toml_string(&self.name)));
        line(format!("description = {}", toml_string(&self.description)));
        line(format!("mode = \"{}\"", self.mode.name()));
        if self.mode == Mode::Continuation {
            let d = match self.directions.as_slice() {
                [Direction::Up] => "up",
                [Direction::Down] => "down",
                _ => "both",
            };
            line(format!("direction = \"{d}\""));
            if let Some(tol) = self.jump_tol_rad_s {
                line(format!("jump_tol_rad_s = {tol:?}"));
            }
        }
        line(format!("backend = \"{}\"", enum_name(&self.backend)));
        line(format!("precision = \"{}\"", enum_name(&self.precision)));
        let b = &self.bearing;
        line("\n[bearing]".into());
        line(format!("n_balls = {}", b.n_balls));
        line(format!("ball_diameter_mm = {:?}", b.ball_diameter_mm));
        line(format!("inner_race_radius_mm = {:?}", b.inner_race_radius_mm));
        line(format!("outer_race_radius_mm = {:?}", b.outer_race_radius_mm));
        line(format!("inner_conformity = {:?}", b.inner_conformity));
        line(format!("outer_conformity = {:?}", b.outer_conformity));
        line(format!("elastic_modulus_gpa = {:?}", b.elastic_modulus_gpa));
        line(format!("poisson_ratio = {:?}", b.poisson_ratio));
        line(format!("contact_pressure_limit_mpa = {:?}", b.contact_pressure_limit_mpa));
        line("\n[laws]".into());
        line(format!("enabled = {}", quoted(&self.laws.iter().map(|l| l.name).collect::<Vec<_>>())));
        for l in &self.laws {
            match l.law {
                ContactLaw::Hertz { cb } => line(format!("hertz_cb_n_per_m1_5 = {cb:?}")),
                ContactLaw::Cubic { a, b, c } => {
                    line(format!("cubic_a_n_per_m3 = {a:?}"));
                    line(format!("cubic_b_n_per_m2 = {b:?}"));
                    line(format!("cubic_c_n_per_m = {c:?}"));
                }
                ContactLaw::Power { k, n } => {
                    line(format!("power_k_n_per_m_pow_n = {k:?}"));
                    line(format!("power_exponent = {n:?}"));
                }
            }
        }
        line("\n[rotor]".into());
        line(format!("damping_n_s_per_m = {:?}", self.damping_n_s_per_m));
        line(format!("gravity_m_s2 = {:?}", self.gravity_m_s2));
        line("\n[axes]".into());
        line(format!("speed_rad_s = {}", list(&self.speed_rad_s)));
        line(format!("clearance_um = {}", list(&self.clearance_um)));
        line(format!("eccentricity_um = {}", list(&self.eccentricity_um)));
        line(format!("mass_kg = {}", list(&self.mass_kg)));
        if let Some(e) = &self.initial {
            line("\n[initial]".into());
            line(format!("states = {}", quoted(&e.states.iter().map(String::as_str).collect::<Vec<_>>())));
            if let Some(r) = e.orbit_radius_um {
                line(format!("orbit_radius_um = {r:?}"));
            }
            if !e.x0_um.is_empty() {
                line(format!("x0_um = {}", list(&e.x0_um)));
                line(format!("y0_um = {}", list(&e.y0_um)));
                line(format!("vx0_mm_s = {}", list(&e.vx0_mm_s)));
                line(format!("vy0_mm_s = {}", list(&e.vy0_mm_s)));
            }
            if !e.basin_x0_um.is_empty() {
                line(format!("basin_x0_um = {}", list(&e.basin_x0_um)));
                line(format!("basin_y0_um = {}", list(&e.basin_y0_um)));
            }
            line(format!("attractor_tol = {:?}", e.attractor_tol));
        }
        let i = &self.integration;
        line("\n[integration]".into());
        line(format!("steps_per_rev = {}", i.steps_per_rev));
        line(format!("transient_revs = {}", i.transient_revs));
        line(format!("settle_revs = {}", i.settle_revs));
        line(format!("record_revs = {}", i.record_revs));
        line(format!("record_samples_per_rev = {}", i.record_samples_per_rev));
        line(format!("max_transient_revs = {}", i.max_transient_revs));
        line(format!("max_lyapunov_revs = {}", i.max_lyapunov_revs));
        line(format!("settle_window_revs = {}", i.settle_window_revs));
        line(format!("settle_tol = {:?}", i.settle_tol));
        line(format!("settle = \"{}\"", enum_name(&i.settle)));
        line(format!("lyapunov = \"{}\"", i.lyapunov.name()));
        if let Some(h) = &self.harmonic_balance {
            line("\n[harmonic_balance]".into());
            line(format!("harmonics_shaft = {}", h.harmonics_shaft));
            line(format!("harmonics_vc = {}", h.harmonics_vc));
            line(format!("oversampling = {}", h.oversampling));
            line(format!("tolerance = {:?}", h.tolerance));
            line(format!("max_newton_iterations = {}", h.max_newton_iterations));
            line(format!("stability_revs = {}", h.stability_revs));
            line(format!("truncation_check = {}", h.truncation_check));
            if let Some(tol) = h.truncation_tol {
                line(format!("truncation_tol = {tol:?}"));
            }
        }
        let o = &self.output;
        line("\n[output]".into());
        line(format!("dir = {}", toml_string(&o.dir.display().to_string())));
        line(format!("poincare = {}", o.poincare));
        line(format!("spectra = \"{}\"", o.spectra.name()));
        if let Spectra::Peaks(k) = o.spectra {
            line(format!("spectra_peaks = {k}"));
        }
        line(format!("table2 = {}", o.table2));
        line(format!("format = \"{}\"", o.format.name()));
        let f = &o.figure_selection;
        if *f == FigureSelection::default() {
            line(format!("figures = {}", o.figures));
        } else {
            line("\n[output.figures]".into());
            line(format!("enabled = {}", o.figures));
            if !f.fix.is_empty() {
                let items: Vec<String> = f.fix.iter().map(|(k, v)| format!("{k} = {v:?}")).collect();
                line(format!("fix = {{ {} }}", items.join(", ")));
            }
            if let Some(a) = &f.facet {
                line(format!("facet = {}", toml_string(a)));
            }
            line(format!("amplitude_scale = \"{}\"", f.amplitude_scale.name()));
        }
        t
    }
}

/// `s` as a TOML string literal (escapes as TOML has them, which Rust's `{:?}` does not).
fn toml_string(s: &str) -> String {
    Value::String(s.to_string()).to_string()
}

/// The serde (lowercase) name of a unit enum value.
fn enum_name<T: Serialize>(v: &T) -> String {
    serde_json::to_value(v).ok().and_then(|v| v.as_str().map(str::to_string)).unwrap_or_default()
}
