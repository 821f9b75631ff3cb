//! The files a sweep writes: `points.csv`, `poincare.csv`, `spectra.csv` and `manifest.json`
//! (each written atomically; columns carry their units).

use crate::engine::PointResult;
use crate::observe::AxisObservables;
use crate::output::{num, write_atomic, AtomicCsv};
use crate::spec::Spec;
use anyhow::Result;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Columns of `points.csv`, in order.
pub const POINTS_COLUMNS: &[&str] = &[
    "point_id",
    "law",
    "direction",
    "speed_rad_s",
    "clearance_um",
    "eccentricity_um",
    "mass_kg",
    "damping_n_s_per_m",
    "steps_per_rev",
    "status",
    "motion",
    "subharmonic_order",
    "settled",
    "settle_revs",
    "lyap1_per_s",
    "lyap1_stderr_per_s",
    "lyap2_per_s",
    "lyap3_per_s",
    "lyap4_per_s",
    "x_half_p2p_um",
    "y_half_p2p_um",
    "x_max_dev_um",
    "y_max_dev_um",
    "x_mean_um",
    "y_mean_um",
    "x_peak_amp_um",
    "x_peak_order",
    "y_peak_amp_um",
    "y_peak_order",
    "x_amp_1x_um",
    "y_amp_1x_um",
    "x_amp_vc_um",
    "y_amp_vc_um",
    "max_deformation_um",
    "validity_exceeded",
    "backend",
];

/// Columns of `poincare.csv`.
pub const POINCARE_COLUMNS: &[&str] = &[
    "point_id",
    "law",
    "direction",
    "speed_rad_s",
    "clearance_um",
    "eccentricity_um",
    "mass_kg",
    "rev",
    "x_um",
    "y_um",
    "vx_mm_s",
    "vy_mm_s",
];

/// Columns of `spectra.csv`.
pub const SPECTRA_COLUMNS: &[&str] = &["point_id", "law", "direction", "coord", "order", "amplitude_um"];

const UM: f64 = 1e6;

fn um(v: Option<f64>) -> String {
    v.map_or(String::new(), |v| num(v * UM))
}

fn axis_fields(a: Option<&AxisObservables>) -> [String; 7] {
    let Some(a) = a else {
        return Default::default();
    };
    [
        um(a.half_peak_to_peak),
        um(a.max_deviation_from_mean),
        um(a.mean),
        um(a.peak.map(|p| p.amplitude)),
        a.peak.map_or(String::new(), |p| num(p.order)),
        um(a.amplitude_1x),
        um(a.amplitude_vc),
    ]
}

/// The identifying columns shared by every file.
fn id_fields(id: usize, r: &PointResult) -> [String; 7] {
    let p = &r.job.point;
    [
        id.to_string(),
        r.job.system.law.name().to_string(),
        r.direction.name().to_string(),
        num(p.speed_rad_s),
        num(p.clearance_um),
        num(p.eccentricity_um),
        num(p.mass_kg),
    ]
}

/// The row of `points.csv` for result `r` with id `id`.
fn points_row(id: usize, r: &PointResult) -> Vec<String> {
    let x = axis_fields(r.steady.as_ref().map(|s| &s.x));
    let y = axis_fields(r.steady.as_ref().map(|s| &s.y));
    let mut row: Vec<String> = id_fields(id, r).to_vec();
    row.push(num(r.job.system.rotor.damping_n_s_per_m));
    row.push(r.job.steps_per_rev.to_string());
    row.push(r.status().to_string());
    let motion = r.motion();
    row.push(motion.map_or("failed".to_string(), |m| m.to_string()));
    row.push(motion.and_then(|m| m.subharmonic_order()).map_or(String::new(), |k| k.to_string()));
    row.push(r.settled.to_string());
    row.push(r.settle_revs.to_string());
    let lyap = r.lyapunov.as_ref().filter(|_| r.failure.is_none());
    let exponent = |j: usize| lyap.and_then(|l| l.exponents_per_s.get(j)).map_or(String::new(), |v| num(*v));
    row.push(exponent(0));
    row.push(lyap.and_then(|l| l.stderr_per_s.first()).filter(|v| v.is_finite()).map_or(String::new(), |v| num(*v)));
    for j in 1..4 {
        row.push(exponent(j));
    }
    // half_p2p, max_dev and mean alternate x/y; the peak columns are grouped per coordinate.
    for i in 0..3 {
        row.extend([x[i].clone(), y[i].clone()]);
    }
    row.extend([x[3].clone(), x[4].clone(), y[3].clone(), y[4].clone()]);
    for i in 5..7 {
        row.extend([x[i].clone(), y[i].clone()]);
    }
    row.push(num(r.max_deformation_m * UM));
    row.push(r.validity_exceeded.to_string());
    row.push(r.backend.clone());
    row
}

/// `points.csv`, `poincare.csv` and `spectra.csv` (as the spec asks), written as results come
/// in and renamed into place only by [`TableWriter::commit`].
pub struct TableWriter {
    points: AtomicCsv,
    poincare: Option<AtomicCsv>,
    spectra: Option<AtomicCsv>,
    next_id: usize,
}

impl TableWriter {
    pub fn create(dir: &Path, spec: &Spec) -> Result<Self> {
        Ok(TableWriter {
            points: AtomicCsv::create(&dir.join("points.csv"), POINTS_COLUMNS)?,
            poincare: match spec.output.poincare {
                true => Some(AtomicCsv::create(&dir.join("poincare.csv"), POINCARE_COLUMNS)?),
                false => None,
            },
            spectra: match spec.output.spectra {
                true => Some(AtomicCsv::create(&dir.join("spectra.csv"), SPECTRA_COLUMNS)?),
                false => None,
            },
            next_id: 0,
        })
    }

    /// Appends `results`, numbering them on from the previous call.
    pub fn write(&mut self, results: &[PointResult]) -> Result<()> {
        for r in results {
            let id = self.next_id;
            self.next_id += 1;
            self.points.row(points_row(id, r))?;
            if let Some(f) = &mut self.poincare {
                for (rev, s) in r.strobe.iter().enumerate() {
                    let mut row = id_fields(id, r).to_vec();
                    row.extend([rev.to_string(), num(s[0] * UM), num(s[1] * UM), num(s[2] * 1e3), num(s[3] * 1e3)]);
                    f.row(row)?;
                }
            }
            if let (Some(f), Some((sx, sy))) = (&mut self.spectra, &r.spectra) {
                let ids = id_fields(id, r);
                for (coord, sp) in [("x", sx), ("y", sy)] {
                    for (order, amp) in sp {
                        f.row([ids[0].as_str(), &ids[1], &ids[2], coord, &num(*order), &num(amp * UM)])?;
                    }
                }
            }
        }
        Ok(())
    }

    /// Renames every file into place; returns their paths.
    pub fn commit(self) -> Result<Vec<PathBuf>> {
        let mut files = vec![self.points.commit()?];
        for f in [self.poincare, self.spectra].into_iter().flatten() {
            files.push(f.commit()?);
        }
        Ok(files)
    }
}

/// A failed point, as listed in the manifest.
#[derive(Debug, Serialize)]
pub struct FailedPoint {
    pub point_id: usize,
    pub law: &'static str,
    pub direction: &'static str,
    pub speed_rad_s: f64,
    pub clearance_um: f64,
    pub eccentricity_um: f64,
    pub mass_kg: f64,
    pub status: &'static str,
}

/// `manifest.json`: the spec as run, the backend, timing and failures.
#[derive(Debug, Serialize)]
pub struct Manifest<'a> {
    pub tool: &'static str,
    pub version: &'static str,
    pub spec: &'a Spec,
    pub backend: String,
    /// Number of points integrated by each backend label (e.g. `cpu`, `gpu:…`).
    pub points_by_backend: std::collections::BTreeMap<String, usize>,
    pub rows: usize,
    /// RK4 steps·instances integrated (settling and record).
    pub total_rk4_steps: u64,
    /// Rows whose steady state was not detected (column `settled`).
    pub unsettled_rows: usize,
    pub wall_time_s: f64,
    pub failures: Vec<FailedPoint>,
    /// Rows whose deformation left the law's declared validity range.
    pub validity_exceeded_rows: usize,
    pub notes: Vec<String>,
}

impl<'a> Manifest<'a> {
    pub fn new(spec: &'a Spec, backend: String) -> Self {
        Manifest {
            tool: "sweep-gpu",
            version: env!("CARGO_PKG_VERSION"),
            spec,
            backend,
            points_by_backend: Default::default(),
            rows: 0,
            total_rk4_steps: 0,
            unsettled_rows: 0,
            wall_time_s: 0.0,
            failures: Vec::new(),
            validity_exceeded_rows: 0,
            notes: Vec::new(),
        }
    }

    /// Accounts for `results`, the rows numbered from `self.rows` on.
    pub fn add(&mut self, results: &[PointResult]) {
        for r in results {
            let id = self.rows;
            self.rows += 1;
            *self.points_by_backend.entry(r.backend.clone()).or_insert(0) += 1;
            self.validity_exceeded_rows += r.validity_exceeded as usize;
            self.unsettled_rows += (r.failure.is_none() && !r.settled) as usize;
            self.total_rk4_steps += (r.settle_revs as u64 + r.strobe.len() as u64) * r.job.steps_per_rev as u64;
            if r.failure.is_some() {
                self.failures.push(FailedPoint {
                    point_id: id,
                    law: r.job.system.law.name(),
                    direction: r.direction.name(),
                    speed_rad_s: r.job.point.speed_rad_s,
                    clearance_um: r.job.point.clearance_um,
                    eccentricity_um: r.job.point.eccentricity_um,
                    mass_kg: r.job.point.mass_kg,
                    status: r.status(),
                });
            }
        }
    }

    /// Writes `manifest.json` into `dir`.
    pub fn write(&self, dir: &Path) -> Result<PathBuf> {
        let path = dir.join("manifest.json");
        write_atomic(&path, |w| {
            serde_json::to_writer_pretty(&mut *w, self)?;
            writeln!(w)?;
            Ok(())
        })?;
        Ok(path)
    }
}
