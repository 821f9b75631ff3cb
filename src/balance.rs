//! The harmonic-balance branches of a spec: one branch per (law, clearance, eccentricity,
//! mass) over the speed axis, computed in parallel, and `branches.csv` / `folds.csv`
//! (docs/model.md §10).

use crate::columnar::write_table;
use crate::format::{BRANCHES_COLUMNS, BRANCHES_CSV, BRANCHES_PARQUET, FOLDS_COLUMNS, FOLDS_CSV, FOLDS_PARQUET};
use crate::hb::{self, Cover, FoldKind, Options, Stop, SystemBranch, Trace};
use crate::model::System;
use crate::output::{num, write_csv};
use crate::spec::{HarmonicBalance, Point, Spec};
use anyhow::Result;
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Fewest RK4 steps per revolution of the stability integration (the step floor may ask more).
const MIN_STABILITY_STEPS_PER_REV: u32 = 32;

/// Arclength points allowed per branch: per speed of the axis, and at least.
const POINTS_PER_SPEED: usize = 20;
const MIN_POINTS: usize = 2000;

/// The `kind` of a change of stability away from a fold in `folds.csv`.
pub const STABILITY_CHANGE: &str = "stability_change";

/// Every `kind` of `folds.csv`.
pub const FOLD_KINDS: [&str; 3] = [FoldKind::SpeedMax.name(), FoldKind::SpeedMin.name(), STABILITY_CHANGE];

/// One branch with the parameters it was computed for.
pub struct BranchOf {
    /// Index in sweep order (the spec's lanes: law, mass, eccentricity, clearance; within a
    /// parameter set from the first speed up, from the last down, then the doubled cover).
    pub id: usize,
    pub point: Point,
    pub branch: SystemBranch,
    /// Harmonics used, `H1xH2` (`H1xH2/P2` on the doubled cover: 2·H1 harmonics of ω/2).
    pub harmonics: String,
}

/// The branches of `spec` and the wall time they took, s.
pub struct Balanced {
    pub branches: Vec<BranchOf>,
    pub wall_s: f64,
}

/// The continuation options of `hb` for `system` over `speeds_rad_s` (ascending).
pub fn options(hb: &HarmonicBalance, system: &System, speeds_rad_s: &[f64]) -> Options {
    let (lo, hi) = (speeds_rad_s[0], speeds_rad_s[speeds_rad_s.len() - 1]);
    let spacing = speeds_rad_s.windows(2).map(|w| w[1] - w[0]).fold(f64::INFINITY, f64::min);
    Options {
        harmonics_shaft: hb.harmonics_shaft,
        harmonics_vc: hb.harmonics_vc,
        oversampling: hb.oversampling,
        cover: Cover::default(),
        trace: Trace::over(
            system,
            (lo, hi),
            spacing,
            hb.tolerance,
            hb.max_newton_iterations,
            (POINTS_PER_SPEED * speeds_rad_s.len()).max(MIN_POINTS),
        ),
        steps_per_rev: MIN_STABILITY_STEPS_PER_REV,
        stability_revs: hb.stability_revs,
        truncation_check: hb.truncation_check,
    }
}

/// The speeds of `spec`'s axis, ascending and without repeats.
fn speeds(spec: &Spec) -> Vec<f64> {
    let mut s = spec.speed_rad_s.clone();
    s.sort_by(f64::total_cmp);
    s.dedup();
    s
}

/// Every branch of `spec` (which has `[harmonic_balance]`), in sweep order.
pub fn compute(spec: &Spec) -> Balanced {
    let started = Instant::now();
    let hb = spec.harmonic_balance.unwrap_or_default();
    let speeds = speeds(spec);
    // One parameter set a lane of the spec (its continuation lanes, in sweep order).
    let points: Vec<Point> = spec.lanes().into_iter().map(|lane| Point { speed_rad_s: speeds[0], ..lane[0] }).collect();
    let traced: Vec<(Point, Vec<SystemBranch>)> = points
        .into_par_iter()
        .map(|point| {
            let system = spec.system(&point);
            let opts = options(&hb, &system, &speeds);
            let branches = match hb.truncation_tol {
                Some(tol) => hb::system_branches_to(&system, &speeds, &opts, tol),
                None => hb::system_branches(&system, &speeds, &opts),
            };
            (point, branches)
        })
        .collect();
    let branches = traced
        .into_iter()
        .flat_map(|(point, bs)| bs.into_iter().map(move |branch| (point, branch)))
        .enumerate()
        .map(|(id, (point, branch))| {
            // The truncation in harmonics of ω and ωvc; a doubled cover has twice as many of
            // its base angle ω/2.
            let (q, (h1, h2)) = (branch.cover.shaft, branch.truncation);
            let harmonics = match q {
                1 => format!("{h1}x{h2}"),
                _ => format!("{h1}x{h2}/P{q}"),
            };
            BranchOf { id, point, branch, harmonics }
        })
        .collect();
    Balanced { branches, wall_s: started.elapsed().as_secs_f64() }
}

/// The table cells of the four axes of `p` at `speed_rad_s`.
fn axes(p: &Point, speed_rad_s: f64) -> [String; 4] {
    [num(speed_rad_s), num(p.clearance_um), num(p.eccentricity_um), num(p.mass_kg)]
}

/// `branches.csv` and `folds.csv` in `dir` (and their Parquet twins when `output.format` has
/// Parquet).
pub fn write(dir: &Path, spec: &Spec, b: &Balanced) -> Result<Vec<PathBuf>> {
    let mut rows = Vec::new();
    let mut folds = Vec::new();
    for br in &b.branches {
        let law = spec.laws[br.point.law_index].name.to_string();
        for s in &br.branch.points {
            let sol = &s.point.sol;
            let o = &s.observed;
            let mut r = vec![law.clone(), br.id.to_string()];
            r.extend(axes(&br.point, sol.speed_rad_s));
            r.extend([
                s.point.on_grid.to_string(),
                num(s.point.arclength),
                "true".into(),
                s.stability.stable().to_string(),
                num(s.stability.lyap1_per_s),
                num(s.stability.stderr_per_s),
                num(o.x_half_p2p_um),
                num(o.y_half_p2p_um),
                num(o.x_amp_1x_um),
                num(o.x_amp_vc_um),
                num(o.max_deformation_um),
                br.harmonics.clone(),
                num(sol.rel_residual),
                sol.iterations.to_string(),
                if s.truncation_rel.is_nan() { String::new() } else { num(s.truncation_rel) },
                String::new(),
            ]);
            rows.push(r);
        }
        if let Some((w, why)) = &br.branch.failure {
            let mut r = vec![law.clone(), br.id.to_string()];
            r.extend(axes(&br.point, *w));
            r.extend(["false".into(), String::new(), "false".into()]);
            r.extend(std::iter::repeat_n(String::new(), 8));
            r.push(br.harmonics.clone());
            let (res, it) = match why {
                Stop::NoConvergence(e) => (num(e.rel_residual), e.iterations.to_string()),
                Stop::Validity { .. } | Stop::PointCap { .. } | Stop::Retraced { .. } => (String::new(), String::new()),
            };
            r.extend([res, it, String::new(), why.to_string()]);
            rows.push(r);
        }
        for (kind, sol, o) in &br.branch.folds {
            let mut r = vec![law.clone(), br.id.to_string()];
            r.extend(axes(&br.point, sol.speed_rad_s));
            r.extend([kind.name().to_string(), num(o.x_half_p2p_um), num(o.y_half_p2p_um)]);
            folds.push(r);
        }
        for c in &br.branch.changes {
            let mut r = vec![law.clone(), br.id.to_string()];
            r.extend(axes(&br.point, c.speed_rad_s));
            r.extend([STABILITY_CHANGE.to_string(), num(c.x_half_p2p_um), num(c.y_half_p2p_um)]);
            folds.push(r);
        }
    }
    // CSV always (the tables are small, and `plot` reads them), Parquet beside them when the
    // run's format has it.
    let mut written = vec![dir.join(BRANCHES_CSV), dir.join(FOLDS_CSV)];
    write_csv(&written[0], BRANCHES_COLUMNS, rows.iter())?;
    write_csv(&written[1], FOLDS_COLUMNS, folds.iter())?;
    if spec.output.format.formats(rows.len()).parquet {
        let (bp, fp) = (dir.join(BRANCHES_PARQUET), dir.join(FOLDS_PARQUET));
        let meta = spec.file_meta();
        write_table(&bp, BRANCHES_COLUMNS, &rows, &meta)?;
        write_table(&fp, FOLDS_COLUMNS, &folds, &meta)?;
        written.extend([bp, fp]);
    }
    Ok(written)
}

/// The manifest's note on the branches: counts, folds, ends short of the axis, and the time.
pub fn note(spec: &Spec, b: &Balanced) -> String {
    let solutions: usize = b.branches.iter().map(|br| br.branch.points.len()).sum();
    let unstable: usize = b.branches.iter().flat_map(|br| &br.branch.points).filter(|s| !s.stability.stable()).count();
    let folds: usize = b.branches.iter().map(|br| br.branch.folds.len()).sum();
    let changes: usize = b.branches.iter().map(|br| br.branch.changes.len()).sum();
    let doubled = b.branches.iter().filter(|br| br.branch.cover.shaft > 1).count();
    let mut note = format!(
        "harmonic balance: {} branches ({doubled} period-doubled), {solutions} solutions ({unstable} unstable), \
         {folds} folds and {changes} changes of stability away from folds in {:.2} s",
        b.branches.len(),
        b.wall_s
    );
    for br in b.branches.iter().filter(|br| br.branch.failure.is_some()) {
        let (w, why) = br.branch.failure.as_ref().expect("filtered");
        let p = &br.point;
        note += &format!(
            "; branch {} ({}, 2δ0 = {} µm, e = {} µm, m = {} kg) ends at {w:.2} rad/s: {why}",
            br.id, spec.laws[p.law_index].name, p.clearance_um, p.eccentricity_um, p.mass_kg
        );
    }
    note
}
