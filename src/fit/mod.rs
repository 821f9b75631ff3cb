//! The `fit` job: identifies rotor parameters (damping, mass, offset, clearance) from target
//! observables at given speeds and laws, by batched search through the sweep engine.
//!
//! A fit file names a base sweep spec (bearing, laws, integration, backend, and the values of
//! the parameters it does not fit), the free parameters with their ranges, and the targets.
//! The objective of a parameter set is the weighted RMS of the log ratios of the observed to
//! the target values, `J = √(Σ w ln²(o/t) / Σ w)` (0.01 ≈ 1 % RMS misfit); a point that fails,
//! is too slow for the step limit or has a non-positive observable has `J = ∞`.
//!
//! Stages ([`search`]): Sobol points over the box (one batch), CMA-ES generations from the best
//! of them (one batch each), then 2-D slices of the objective through the best point over
//! the whole range of every pair of free parameters (one batch). Each batch is one call of the
//! chosen [`Backend`]: every (parameter set, target speed, target law) is a lane of one point,
//! integrated from its static equilibrium as in an independent sweep.
//!
//! The near-best set is every evaluated point with `J ≤ J_best + tolerance`; its extent per
//! parameter says whether the targets fix a point or leave a valley.

pub mod file;
pub mod search;

use crate::engine::{self, Backend, Job, Lane, PointResult, Schedule};
use crate::format::{FIGURES_DIR, FIT_EVALUATIONS_CSV, FIT_JSON, MANIFEST_JSON};
use crate::integrate::MAX_STEPS_PER_REV;
use crate::observe::SteadyState;
use crate::output::{num, write_atomic};
use crate::provenance::{now_utc, Adapter, Build, FileDigest, Host};
use crate::rundir::RunDir;
use crate::spec::{Direction, Point, Spec, Start};
use anyhow::Result;
pub use file::{load, parse, FitSpec, Free, Param, Target};
use search::Evaluated;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// A named observable of a point: a positive length of `points.csv` (its column name), µm.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Observable(pub &'static str);

/// The observables a target may name: columns of `points.csv` that are positive lengths.
pub const OBSERVABLES: &[&str] = &[
    "x_peak_amp_um",
    "y_peak_amp_um",
    "x_half_p2p_um",
    "y_half_p2p_um",
    "x_max_dev_um",
    "y_max_dev_um",
    "x_amp_1x_um",
    "y_amp_1x_um",
    "x_amp_vc_um",
    "y_amp_vc_um",
];

impl Observable {
    /// The value of this observable at a steady state, µm.
    pub fn of(&self, s: &SteadyState) -> Option<f64> {
        let (axis, rest) = match self.0.split_at(2) {
            ("x_", rest) => (&s.x, rest),
            (_, rest) => (&s.y, rest),
        };
        let m = match rest {
            "peak_amp_um" => axis.peak.map(|p| p.amplitude),
            "half_p2p_um" => axis.half_peak_to_peak,
            "max_dev_um" => axis.max_deviation_from_mean,
            "amp_1x_um" => axis.amplitude_1x,
            "amp_vc_um" => axis.amplitude_vc,
            _ => None,
        }?;
        Some(m * 1e6)
    }
}

/// Physical values of the four parameters a fit may free.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Params {
    pub damping_n_s_per_m: f64,
    pub mass_kg: f64,
    pub eccentricity_um: f64,
    pub clearance_um: f64,
}

impl Params {
    pub fn get(&self, p: Param) -> f64 {
        match p {
            Param::Damping => self.damping_n_s_per_m,
            Param::Mass => self.mass_kg,
            Param::Eccentricity => self.eccentricity_um,
            Param::Clearance => self.clearance_um,
        }
    }

    pub fn set(&mut self, p: Param, v: f64) {
        match p {
            Param::Damping => self.damping_n_s_per_m = v,
            Param::Mass => self.mass_kg = v,
            Param::Eccentricity => self.eccentricity_um = v,
            Param::Clearance => self.clearance_um = v,
        }
    }
}

/// The outcome of one parameter set: its objective and the observed value of every target
/// (`None` where the point failed or was infeasible).
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    pub objective: f64,
    pub observed: Vec<Option<f64>>,
}

/// The weighted RMS of the log ratios of `observed` to the targets' values (∞ when one is
/// missing or not positive).
pub fn objective(targets: &[Target], observed: &[Option<f64>]) -> f64 {
    let (mut sum, mut wsum) = (0.0, 0.0);
    for (t, o) in targets.iter().zip(observed) {
        match o {
            Some(o) if *o > 0.0 && o.is_finite() => {
                sum += t.weight * (o / t.value).ln().powi(2);
                wsum += t.weight;
            }
            _ => return f64::INFINITY,
        }
    }
    (sum / wsum).sqrt()
}

/// Integrates batches of parameter sets for a fit on one backend.
pub struct Evaluator<'a> {
    pub fit: &'a FitSpec,
    backend: &'a dyn Backend,
    schedule: Schedule,
    /// The distinct (law index, speed) of the targets, and each target's case.
    cases: Vec<(usize, f64)>,
    case_of: Vec<usize>,
    /// RK4 steps·instances integrated so far.
    pub rk4_steps: u64,
}

impl<'a> Evaluator<'a> {
    pub fn new(fit: &'a FitSpec, backend: &'a dyn Backend) -> Self {
        let mut cases: Vec<(usize, f64)> = Vec::new();
        let case_of = fit
            .targets
            .iter()
            .map(|t| {
                let key = (t.law_index, t.speed_rad_s);
                cases.iter().position(|c| *c == key).unwrap_or_else(|| {
                    cases.push(key);
                    cases.len() - 1
                })
            })
            .collect();
        Evaluator { fit, backend, schedule: engine::schedule(&fit.base), cases, case_of, rk4_steps: 0 }
    }

    /// The job of case `c` at `p`, or `None` when its step floor exceeds the limit (or it has
    /// no static equilibrium).
    fn job(&self, p: &Params, c: usize) -> Option<Job> {
        let spec = &self.fit.base;
        let (law_index, speed_rad_s) = self.cases[c];
        let point = Point {
            law_index,
            speed_rad_s,
            clearance_um: p.clearance_um,
            eccentricity_um: p.eccentricity_um,
            mass_kg: p.mass_kg,
            start: Start::Equilibrium,
        };
        let mut system = spec.system(&point);
        system.rotor.damping_n_s_per_m = p.damping_n_s_per_m;
        let it = &spec.integration;
        let steps_per_rev =
            engine::resolve_steps_per_rev(&system, speed_rad_s, it.steps_per_rev, it.record_samples_per_rev);
        (steps_per_rev <= MAX_STEPS_PER_REV).then_some(Job { point, system, steps_per_rev })
    }

    /// The outcomes of `batch`, in order: one backend run for the whole batch.
    pub fn evaluate(&mut self, batch: &[Params]) -> Result<Vec<Outcome>> {
        let n = self.cases.len();
        let mut lanes = Vec::new();
        // For each parameter set: its lanes' indices per case, or None when one is infeasible.
        let mut slots: Vec<Option<usize>> = Vec::with_capacity(batch.len());
        for p in batch {
            let jobs: Option<Vec<Job>> = (0..n).map(|c| self.job(p, c)).collect();
            match jobs {
                Some(jobs) => {
                    slots.push(Some(lanes.len()));
                    lanes.extend(jobs.into_iter().map(|j| Lane { direction: Direction::None, jobs: vec![j] }));
                }
                None => slots.push(None),
            }
        }
        let results: Vec<PointResult> = if lanes.is_empty() {
            Vec::new()
        } else {
            let raws = self.backend.run(&lanes, &self.schedule, &|_| {})?;
            for l in &lanes {
                self.rk4_steps += engine::lane_steps(l, &self.schedule).0;
            }
            engine::summarize(&lanes, raws, &self.schedule, crate::spec::Spectra::Off)?
        };
        Ok(slots
            .iter()
            .map(|slot| {
                let observed: Vec<Option<f64>> = match slot {
                    None => vec![None; self.fit.targets.len()],
                    Some(first) => self
                        .fit
                        .targets
                        .iter()
                        .zip(&self.case_of)
                        .map(|(t, &c)| results[first + c].steady.as_ref().and_then(|s| t.observable.of(s)))
                        .collect(),
                };
                Outcome { objective: objective(&self.fit.targets, &observed), observed }
            })
            .collect())
    }
}

/// One evaluation of the fit, as `evaluations.csv` holds it.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    /// `global`, `local` or `slice`.
    pub stage: &'static str,
    pub batch: usize,
    /// For a slice: the pair of free parameters swept (`a:b`).
    pub slice: String,
    pub params: Params,
    pub outcome: Outcome,
}

/// The extent of the near-best set along one free parameter.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Extent {
    pub parameter: &'static str,
    pub min: f64,
    pub max: f64,
    /// `(max − min)` as a fraction of the search range (in its scale: log or linear).
    pub fraction_of_range: f64,
}

/// Fraction of a parameter's range above which the near-best set counts as a valley along it.
pub const VALLEY_FRACTION: f64 = 0.05;

/// What a fit found (`fit.json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Found {
    pub best: Params,
    pub objective: f64,
    /// Per target: law, speed, observable, target value, value at the best, ratio.
    pub targets: Vec<serde_json::Value>,
    pub tolerance: f64,
    pub near_best_count: usize,
    pub near_best: Vec<Extent>,
    /// `point` when the near-best set spans at most [`VALLEY_FRACTION`] of every free range,
    /// else `valley along …`.
    pub verdict: String,
    pub evaluations: usize,
    pub batches: usize,
}

/// Best evaluation, near-best set and verdict of `evals`.
pub fn summarize(fit: &FitSpec, evals: &[Evaluation]) -> Option<Found> {
    let best = evals
        .iter()
        .filter(|e| e.outcome.objective.is_finite())
        .min_by(|a, b| a.outcome.objective.total_cmp(&b.outcome.objective))?;
    let limit = best.outcome.objective + fit.tolerance;
    let near: Vec<&Evaluation> = evals.iter().filter(|e| e.outcome.objective <= limit).collect();
    let near_best: Vec<Extent> = fit
        .free
        .iter()
        .map(|f| {
            let vals = near.iter().map(|e| e.params.get(f.param));
            let (min, max) = vals.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
            Extent { parameter: f.param.name(), min, max, fraction_of_range: f.to_unit(max) - f.to_unit(min) }
        })
        .collect();
    let wide: Vec<&str> =
        near_best.iter().filter(|e| e.fraction_of_range > VALLEY_FRACTION).map(|e| e.parameter).collect();
    let verdict = if wide.is_empty() { "point".to_string() } else { format!("valley along {}", wide.join(", ")) };
    let targets = fit
        .targets
        .iter()
        .zip(&best.outcome.observed)
        .map(|(t, o)| {
            serde_json::json!({
                "law": t.law, "speed_rad_s": t.speed_rad_s, "observable": t.observable.0,
                "target": t.value, "weight": t.weight, "at_best": o, "ratio": o.map(|o| o / t.value),
            })
        })
        .collect();
    Some(Found {
        best: best.params,
        objective: best.outcome.objective,
        targets,
        tolerance: fit.tolerance,
        near_best_count: near.len(),
        near_best,
        verdict,
        evaluations: evals.len(),
        batches: evals.iter().map(|e| e.batch + 1).max().unwrap_or(0),
    })
}

/// `fit.json`, `evaluations.csv` and the figures into a fresh staging directory, then
/// published as the fit's output directory whole; returns the summary lines.
pub fn run(fit: &FitSpec, command_line: Vec<String>, quiet: bool) -> Result<String> {
    let started = Instant::now();
    let started_utc = now_utc();
    let selected = engine::select::select_backend(&fit.base)?;
    let backend = selected.backend;
    let rundir = RunDir::lock(&fit.out, &format!("pid {}: sweep-gpu fit", std::process::id()))?;
    rundir.check_replaceable()?;
    let staging = rundir.fresh_staging()?;
    let mut log = |line: &str| {
        if !quiet {
            eprintln!("{line}");
        }
    };
    if !quiet {
        eprintln!(
            "fit `{}`: {} free parameters, {} targets, on {}",
            fit.name,
            fit.free.len(),
            fit.targets.len(),
            backend.describe()
        );
    }
    let (evals, rk4_steps) = search_all(fit, backend.as_ref(), &mut log)?;
    let found = summarize(fit, &evals).ok_or_else(|| {
        anyhow::anyhow!("no parameter set of the fit could be evaluated (every point failed or was too slow)")
    })?;
    write_evaluations(&staging.join(FIT_EVALUATIONS_CSV), fit, &evals)?;
    let fit_json = staging.join(FIT_JSON);
    write_atomic(&fit_json, |w| {
        serde_json::to_writer_pretty(&mut *w, &found)?;
        writeln!(w)?;
        Ok(())
    })?;
    let mut files = Vec::new();
    for name in [FIT_EVALUATIONS_CSV, FIT_JSON] {
        files.push(FileDigest::of_top_level(&staging.join(name))?);
    }
    let figures = crate::plot::plot_dir(&staging, &crate::plot::PlotOptions::default())?;
    files.extend(crate::results::digest_tree(&staging, FIGURES_DIR)?);
    files.sort_by(|a, b| a.path.cmp(&b.path));
    let manifest = FitManifest {
        tool: "sweep-gpu fit",
        version: env!("CARGO_PKG_VERSION"),
        fit_path: fit.path.display().to_string(),
        fit_text: fit.text.clone(),
        base_spec_path: fit.base_path.display().to_string(),
        spec: &fit.base,
        spec_toml: fit.base.to_toml(),
        free: fit.free.iter().map(|f| f.describe()).collect(),
        search: serde_json::json!({
            "global_points": fit.search.global_points, "population": fit.search.population,
            "generations": fit.search.generations, "initial_step": fit.search.initial_step,
            "x_tol": fit.search.x_tol, "seed": fit.search.seed, "slice_points": fit.slice_points,
            "tolerance": fit.tolerance,
        }),
        command_line,
        started_utc,
        finished_utc: now_utc(),
        build: Build::current(),
        host: Host::detect(),
        backend: backend.describe(),
        adapter: selected.adapter,
        notes: selected.notes,
        total_rk4_steps: rk4_steps,
        wall_time_s: started.elapsed().as_secs_f64(),
        files,
    };
    write_atomic(&staging.join(MANIFEST_JSON), |w| {
        serde_json::to_writer_pretty(&mut *w, &manifest)?;
        writeln!(w)?;
        Ok(())
    })?;
    rundir.publish(&staging)?;
    let shown = &rundir.shown;
    let p = &found.best;
    let mut s = format!(
        "best objective {:.6} (RMS log ratio) at damping {} N·s/m, mass {} kg, offset {} µm, clearance {} µm\n\
         {} evaluations in {} batches, {:.1} s on {}\nnear-best set (objective ≤ best + {}): {} points, {}\n",
        found.objective,
        p.damping_n_s_per_m,
        p.mass_kg,
        p.eccentricity_um,
        p.clearance_um,
        found.evaluations,
        found.batches,
        manifest.wall_time_s,
        manifest.backend,
        fit.tolerance,
        found.near_best_count,
        found.verdict
    );
    for e in &found.near_best {
        s.push_str(&format!(
            "  {}: {} … {} ({:.1} % of its range)\n",
            e.parameter,
            e.min,
            e.max,
            e.fraction_of_range * 100.0
        ));
    }
    s.push_str(&format!(
        "wrote:\n  {}\n  {}\n  {}\n  {} figures in {}",
        shown.join(FIT_JSON).display(),
        shown.join(FIT_EVALUATIONS_CSV).display(),
        shown.join(MANIFEST_JSON).display(),
        figures.len(),
        shown.join(FIGURES_DIR).display()
    ));
    Ok(s)
}

/// The three stages, each evaluation kept with its observables.
pub fn search_all(fit: &FitSpec, backend: &dyn Backend, emit: &mut dyn FnMut(&str)) -> Result<(Vec<Evaluation>, u64)> {
    let mut ev = Evaluator::new(fit, backend);
    let mut evals: Vec<Evaluation> = Vec::new();
    let mut batch_no = 0usize;
    let all: Vec<Evaluated> = search::minimize(fit.free.len(), &fit.search, &mut |batch: &[Vec<f64>], stage| {
        let ps: Vec<Params> = batch.iter().map(|u| fit.params_at(u)).collect();
        let out = ev.evaluate(&ps)?;
        let best = out.iter().map(|o| o.objective).fold(f64::INFINITY, f64::min);
        emit(&format!("{} batch {batch_no}: {} points, best objective {best:.6}", stage.name(), ps.len()));
        let values = out.iter().map(|o| o.objective).collect();
        for (params, outcome) in ps.into_iter().zip(out) {
            evals.push(Evaluation { stage: stage.name(), batch: batch_no, slice: String::new(), params, outcome });
        }
        batch_no += 1;
        Ok::<_, anyhow::Error>(values)
    })?;
    debug_assert_eq!(all.len(), evals.len());
    // Slices through the best point, every pair of free parameters over its whole range.
    let best_u = search::best(&all).map(|e| e.u.clone());
    if let (Some(best_u), true) = (best_u, fit.slice_points >= 2 && fit.free.len() >= 2) {
        let n = fit.slice_points as usize;
        let mut us = Vec::new();
        let mut names = Vec::new();
        for a in 0..fit.free.len() {
            for b in a + 1..fit.free.len() {
                let pair = format!("{}:{}", fit.free[a].param.name(), fit.free[b].param.name());
                for j in 0..n {
                    for i in 0..n {
                        let mut u = best_u.clone();
                        u[a] = i as f64 / (n - 1) as f64;
                        u[b] = j as f64 / (n - 1) as f64;
                        us.push(u);
                        names.push(pair.clone());
                    }
                }
            }
        }
        let ps: Vec<Params> = us.iter().map(|u| fit.params_at(u)).collect();
        let out = ev.evaluate(&ps)?;
        emit(&format!("slice batch {batch_no}: {} points", ps.len()));
        for ((params, outcome), slice) in ps.into_iter().zip(out).zip(names) {
            evals.push(Evaluation { stage: "slice", batch: batch_no, slice, params, outcome });
        }
    }
    Ok((evals, ev.rk4_steps))
}

/// Writes `evaluations.csv`: [`crate::format::FIT_EVALUATIONS_COLUMNS`], then one column per
/// target, `LAW_SPEEDrad_s_OBSERVABLE` (the observed value, µm).
pub fn write_evaluations(path: &Path, fit: &FitSpec, evals: &[Evaluation]) -> Result<()> {
    let mut header: Vec<String> = crate::format::FIT_EVALUATIONS_COLUMNS.iter().map(|s| s.to_string()).collect();
    header.extend(fit.targets.iter().map(|t| t.column()));
    let rows = evals.iter().enumerate().map(|(i, e)| {
        let p = &e.params;
        let mut r = vec![
            i.to_string(),
            e.stage.to_string(),
            e.batch.to_string(),
            e.slice.clone(),
            num(p.damping_n_s_per_m),
            num(p.mass_kg),
            num(p.eccentricity_um),
            num(p.clearance_um),
            if e.outcome.objective.is_finite() { num(e.outcome.objective) } else { String::new() },
        ];
        r.extend(e.outcome.observed.iter().map(|o| o.map_or(String::new(), num)));
        r
    });
    let header: Vec<&str> = header.iter().map(String::as_str).collect();
    crate::output::write_csv(path, &header, rows)
}

/// `manifest.json` of a fit directory.
#[derive(Debug, Serialize)]
struct FitManifest<'a> {
    tool: &'static str,
    version: &'static str,
    fit_path: String,
    fit_text: String,
    base_spec_path: String,
    /// The base spec as run (its `[integration]` overridden by the fit file's), and as TOML.
    spec: &'a Spec,
    spec_toml: String,
    free: Vec<serde_json::Value>,
    search: serde_json::Value,
    command_line: Vec<String>,
    started_utc: String,
    finished_utc: String,
    build: Build,
    host: Host,
    backend: String,
    adapter: Option<Adapter>,
    notes: Vec<String>,
    total_rk4_steps: u64,
    wall_time_s: f64,
    files: Vec<FileDigest>,
}

/// The path a fit file's relative `spec` names: relative to the fit file's directory.
pub fn beside(fit_path: &Path, rel: &str) -> PathBuf {
    let p = Path::new(rel);
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        fit_path.parent().unwrap_or(Path::new("")).join(p)
    }
}
