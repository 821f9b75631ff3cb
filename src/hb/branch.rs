//! Pseudo-arclength continuation of harmonic-balance solutions along the shaft speed, with
//! step control, fold detection and refinement, and an exact solve at every grid speed the
//! branch passes (docs/model.md §10).
//!
//! The path is `z = (u / U, ω / W)` with `U` = 1 µm and `W` the speed scale, so that arclength
//! weighs a micrometre of any coefficient like `W` rad/s of speed.

use super::solve::{NoConvergence, Problem, Solution};
use crate::model::System;
use nalgebra::{DMatrix, DVector, Dyn, LU};

/// Coefficient scale of the arclength, m.
const COEFF_SCALE_M: f64 = 1e-6;

/// Chord iterations of a corrector below which the step grows, and above which it shrinks.
const CHORD_EASY: u32 = 7;
const CHORD_HARD: u32 = 14;

/// A corrector keeps its factorisation while each iteration leaves the residual below this
/// factor times the last (1: while the residual falls).
const CHORD_CONTRACTION: f64 = 1.0;

/// The cosine of the largest turn of the tangent accepted in one step (about 37°).
const MAX_TURN_COS: f64 = 0.8;

/// How a branch is traced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trace {
    /// Relative residual at which Newton stops.
    pub tol: f64,
    /// Newton iterations allowed per point.
    pub max_newton: u32,
    /// Speed scale `W` of the arclength, rad/s.
    pub speed_scale_rad_s: f64,
    /// First and largest arclength step, in units of the scaled path.
    pub first_step: f64,
    pub max_step: f64,
    /// The smallest step before the branch is given up.
    pub min_step: f64,
    /// Arclength points allowed per branch.
    pub max_points: usize,
    /// The largest speed change of one step, rad/s (the grid's spacing), so that no feature
    /// of the grid's resolution is stepped over.
    pub max_speed_step_rad_s: f64,
    /// The branch ends where a ball deforms more than this, m (the law's validity limit).
    pub max_deformation_m: f64,
}

impl Trace {
    /// The trace of `system` over `lo_rad_s`…`hi_rad_s` with speed steps of at most
    /// `spacing_rad_s`: the speed scale 1/100 of the range, arclength steps from 1 to 50
    /// (down to 1e-4), the branch ended at the law's validity limit (1 cm for any law).
    pub fn over(
        system: &System,
        range_rad_s: (f64, f64),
        spacing_rad_s: f64,
        tol: f64,
        max_newton: u32,
        max_points: usize,
    ) -> Self {
        Trace {
            tol,
            max_newton,
            speed_scale_rad_s: (range_rad_s.1 - range_rad_s.0) / 100.0,
            first_step: 1.0,
            max_step: 50.0,
            min_step: 1e-4,
            max_points,
            max_speed_step_rad_s: spacing_rad_s,
            max_deformation_m: system.law.validity_limit_m().min(crate::integrate::DIVERGENCE_LIMIT_M),
        }
    }
}

/// A fold (turning point) of the branch in speed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FoldKind {
    /// The branch turns back: a speed maximum, where a run-up leaves it.
    SpeedMax,
    /// The branch turns forward again: a speed minimum, where a run-down leaves it.
    SpeedMin,
}

impl FoldKind {
    pub const fn name(self) -> &'static str {
        match self {
            FoldKind::SpeedMax => "speed_max",
            FoldKind::SpeedMin => "speed_min",
        }
    }
}

/// One solution on a branch.
#[derive(Debug, Clone)]
pub struct BranchPoint {
    pub sol: Solution,
    /// Solved at exactly one of the grid's speeds (else an arclength point).
    pub on_grid: bool,
    /// Arclength position along the branch, scaled units.
    pub arclength: f64,
}

/// A traced branch: its points in arclength order, its folds, and where it ended.
#[derive(Debug, Clone)]
pub struct Branch {
    pub points: Vec<BranchPoint>,
    /// Each fold with its solution and its arclength.
    pub folds: Vec<(FoldKind, Solution, f64)>,
    /// The speed where it stopped short of the grid's end, and why.
    pub failure: Option<(f64, Stop)>,
}

/// Why a branch ended before the grid's end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Stop {
    /// Newton failed even at the smallest step (or at the first speed).
    NoConvergence(NoConvergence),
    /// A ball deformed more than the law's validity limit, m.
    Validity { max_deformation_m: f64 },
    /// The branch took its allowed number of points (`Trace::max_points`) inside the axis.
    PointCap { points: usize },
    /// The continuation came back to a fold it had passed (it turned round on its own path, or
    /// the branch is a closed curve).
    Retraced { fold_rad_s: f64 },
}

impl std::fmt::Display for Stop {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Stop::NoConvergence(e) => {
                write!(
                    f,
                    "Newton did not converge ({} iterations, relative residual {:.2e})",
                    e.iterations, e.rel_residual
                )
            }
            Stop::Validity { max_deformation_m } => {
                write!(f, "a ball deforms {:.1} µm, beyond the law's validity limit", max_deformation_m * 1e6)
            }
            Stop::PointCap { points } => write!(f, "the branch took its {points} allowed points inside the axis"),
            Stop::Retraced { fold_rad_s } => {
                write!(
                    f,
                    "the continuation came back to its fold at {fold_rad_s:.4} rad/s (a closed curve, or turned round)"
                )
            }
        }
    }
}

/// A point on the path with its unit tangent (scaled) and the factorised bordered Jacobian
/// `[∂R/∂u ∂R/∂ω; c]` there, `c` the tangent it was oriented by: the one factorisation of
/// the point, which gives its tangent and serves as the chord of the next corrector and of the
/// grid-speed solves after it.
struct PathPoint {
    sol: Solution,
    tangent: Vec<f64>,
    /// The constraint row `c`, scaled, and the factorisation.
    row: Vec<f64>,
    lu: LU<f64, Dyn, Dyn>,
    /// `B⁻¹ e_n`, unscaled: the unnormalised tangent.
    raw: DVector<f64>,
    /// The largest ball deformation on the point's grid, m (from the same evaluation).
    max_deformation_m: f64,
}

impl Problem {
    fn scaled(&self, t: &Trace, du: &[f64], dw: f64) -> Vec<f64> {
        du.iter().map(|v| v / COEFF_SCALE_M).chain(std::iter::once(dw / t.speed_scale_rad_s)).collect()
    }

    /// `c · (z − z_ref)` for the scaled row `c`.
    fn along(&self, t: &Trace, row: &[f64], u: &[f64], w: f64, u_ref: &[f64], w_ref: f64) -> f64 {
        let n = self.len();
        (0..n).map(|c| row[c] * (u[c] - u_ref[c]) / COEFF_SCALE_M).sum::<f64>()
            + row[n] * (w - w_ref) / t.speed_scale_rad_s
    }

    /// The path point at `sol`: its Jacobian bordered by `previous` (scaled), factorised, and
    /// its unit tangent oriented along `previous`.
    fn frame(&self, t: &Trace, sol: Solution, previous: &[f64]) -> Option<PathPoint> {
        let n = self.len();
        let (lu, max_deformation_m) = self.bordered(t, &sol.u, sol.speed_rad_s, previous);
        let mut rhs = DVector::zeros(n + 1);
        rhs[n] = 1.0;
        let raw = lu.solve(&rhs)?;
        let mut s = self.scaled(t, &raw.as_slice()[..n], raw[n]);
        let norm = s.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !norm.is_finite() || norm == 0.0 {
            return None;
        }
        let sign = if s.iter().zip(previous).map(|(a, b)| a * b).sum::<f64>() < 0.0 { -1.0 } else { 1.0 };
        s.iter_mut().for_each(|v| *v *= sign / norm);
        Some(PathPoint { sol, tangent: s, row: previous.to_vec(), lu, raw, max_deformation_m })
    }

    /// The bordered Jacobian `[∂R/∂u ∂R/∂ω; row]` at `(u, w)`, factorised, and the largest
    /// ball deformation there, m.
    fn bordered(&self, t: &Trace, u: &[f64], w: f64, row: &[f64]) -> (LU<f64, Dyn, Dyn>, f64) {
        let n = self.len();
        let (_, j, dw, samples) = self.linearize(u, w);
        let mut a = DMatrix::zeros(n + 1, n + 1);
        a.view_mut((0, 0), (n, n)).copy_from(&j);
        a.view_mut((0, n), (n, 1)).copy_from(&dw);
        for c in 0..n {
            a[(n, c)] = row[c] / COEFF_SCALE_M;
        }
        a[(n, n)] = row[n] / t.speed_scale_rad_s;
        (a.lu(), samples.max_deformation_m)
    }

    /// Quasi-Newton on the residual bordered by `c · (z − z_pred) = 0` from the predictor
    /// `z_pred`: `from`'s factorisation `B₀` with Broyden's updates (Kelley's `brsol`, in the
    /// scaled path coordinates, no matrix formed), so the chord's linear convergence becomes
    /// superlinear at the cost of a few dot products. A fresh factorisation at the iterate, and
    /// no updates, whenever the residual does not fall ([`CHORD_CONTRACTION`]).
    fn correct(&self, t: &Trace, from: &PathPoint, u_pred: &[f64], w_pred: f64) -> Result<Solution, NoConvergence> {
        let n = self.len();
        let (mut u, mut w) = (u_pred.to_vec(), w_pred);
        let mut rel = f64::INFINITY;
        let mut fresh: Option<LU<f64, Dyn, Dyn>> = None;
        // The steps since the factorisation in use, scaled, with their squared norms.
        let mut steps: Vec<(Vec<f64>, f64)> = Vec::new();
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        for it in 0..=t.max_newton {
            let r = self.residual(&u, w);
            let before = rel;
            rel = self.rel_residual(&r, w);
            if rel <= t.tol {
                return Ok(Solution { u, speed_rad_s: w, rel_residual: rel, iterations: it });
            }
            if it == t.max_newton || !rel.is_finite() {
                break;
            }
            if rel > CHORD_CONTRACTION * before {
                fresh = Some(self.bordered(t, &u, w, &from.row).0);
                steps.clear();
            }
            let lu = fresh.as_ref().unwrap_or(&from.lu);
            let rhs = DVector::from_vec(r).push(self.along(t, &from.row, &u, w, u_pred, w_pred));
            let Some(d) = lu.solve(&rhs) else { break };
            // z = −B₀⁻¹ F, then the updates: z += s_{j+1} (s_j·z)/|s_j|², s_new = z/(1 − s_n·z/|s_n|²).
            let mut z: Vec<f64> = self.scaled(t, &d.as_slice()[..n], d[n]).iter().map(|v| -v).collect();
            for j in 0..steps.len().saturating_sub(1) {
                let f = dot(&steps[j].0, &z) / steps[j].1;
                for (zi, si) in z.iter_mut().zip(&steps[j + 1].0) {
                    *zi += f * si;
                }
            }
            if let Some((last, norm2)) = steps.last() {
                let den = 1.0 - dot(last, &z) / norm2;
                if den.abs() < 1e-8 {
                    fresh = Some(self.bordered(t, &u, w, &from.row).0);
                    steps.clear();
                    continue;
                }
                z.iter_mut().for_each(|v| *v /= den);
            }
            for c in 0..n {
                u[c] += z[c] * COEFF_SCALE_M;
            }
            w += z[n] * t.speed_scale_rad_s;
            let norm2 = dot(&z, &z);
            steps.push((z, norm2));
        }
        Err(NoConvergence { iterations: t.max_newton, rel_residual: rel })
    }

    /// The solution at exactly `speed_rad_s` from `guess`, by chord iterations with `from`'s
    /// factorisation: each step is `B⁻¹ [R; 0]` with the tangent added that keeps `ω`; full
    /// Newton when the chord does not converge.
    fn solve_at(
        &self,
        t: &Trace,
        from: &PathPoint,
        guess: &[f64],
        speed_rad_s: f64,
    ) -> Result<Solution, NoConvergence> {
        let n = self.len();
        let mut u = guess.to_vec();
        for it in 0..=t.max_newton {
            let r = self.residual(&u, speed_rad_s);
            let rel = self.rel_residual(&r, speed_rad_s);
            if rel <= t.tol {
                return Ok(Solution { u, speed_rad_s, rel_residual: rel, iterations: it });
            }
            if it == t.max_newton || !rel.is_finite() || from.raw[n] == 0.0 {
                break;
            }
            let Some(d) = from.lu.solve(&DVector::from_vec(r).push(0.0)) else { break };
            let f = d[n] / from.raw[n];
            for c in 0..n {
                u[c] -= d[c] - f * from.raw[c];
            }
        }
        self.solve(guess, speed_rad_s, t.tol, t.max_newton)
    }

    /// The point `s` along the tangent of `from`, corrected.
    fn step_to(&self, t: &Trace, from: &PathPoint, s: f64) -> Result<Solution, NoConvergence> {
        let n = self.len();
        let u_pred: Vec<f64> = (0..n).map(|c| from.sol.u[c] + s * from.tangent[c] * COEFF_SCALE_M).collect();
        let w_pred = from.sol.speed_rad_s + s * from.tangent[n] * t.speed_scale_rad_s;
        self.correct(t, from, &u_pred, w_pred)
    }

    /// The fold between `a` and the next point `s_b` along `a`'s tangent, where the tangent's
    /// speed component changes sign: regula falsi on that component, each trial corrected.
    fn fold_between(&self, t: &Trace, a: &PathPoint, s_b: f64, tw_b: f64) -> Option<(Solution, f64)> {
        let n = self.len();
        let (mut lo, mut hi) = ((0.0, a.tangent[n]), (s_b, tw_b));
        let mut best = None;
        for _ in 0..12 {
            let s = lo.0 - lo.1 * (hi.0 - lo.0) / (hi.1 - lo.1);
            let sol = self.step_to(t, a, s).ok()?;
            let tw = self.frame(t, sol.clone(), &a.tangent)?.tangent[n];
            best = Some((sol, s));
            if tw.abs() < 1e-7 {
                break;
            }
            if tw.signum() == lo.1.signum() {
                lo = (s, tw);
            } else {
                hi = (s, tw);
            }
        }
        best
    }

    /// The branch through the grid's speeds `speeds_rad_s` (ascending) from the solution
    /// `start` at one end of them, run towards higher speeds (`up`) or lower ones, until it
    /// leaves the grid's speed range.
    pub fn trace(&self, t: &Trace, speeds_rad_s: &[f64], start: Solution, up: bool) -> Branch {
        self.trace_until(t, speeds_rad_s, start, up, |_| false)
    }

    /// [`Problem::trace`], ended before the first point where `ends` holds (a doubled-cover
    /// branch back at the single-cover torus it came from).
    pub fn trace_until(
        &self,
        t: &Trace,
        speeds_rad_s: &[f64],
        start: Solution,
        up: bool,
        ends: impl Fn(&Solution) -> bool,
    ) -> Branch {
        let n = self.len();
        let (lo, hi) = (speeds_rad_s[0], *speeds_rad_s.last().expect("a speed axis"));
        let mut orientation = vec![0.0; n + 1];
        orientation[n] = if up { 1.0 } else { -1.0 };
        let mut branch = Branch { points: Vec::new(), folds: Vec::new(), failure: None };
        let start_speed = start.speed_rad_s;
        let Some(mut here) = self.frame(t, start, &orientation) else {
            let e = NoConvergence { iterations: 0, rel_residual: f64::NAN };
            branch.failure = Some((start_speed, Stop::NoConvergence(e)));
            return branch;
        };
        let mut arclength = 0.0;
        branch.points.push(BranchPoint { sol: here.sol.clone(), on_grid: true, arclength });
        let mut step = t.first_step;
        loop {
            if branch.points.len() >= t.max_points {
                branch.failure = Some((here.sol.speed_rad_s, Stop::PointCap { points: branch.points.len() }));
                break;
            }
            let ds_w = t.max_speed_step_rad_s / (t.speed_scale_rad_s * here.tangent[n].abs());
            let ds = step.min(ds_w);
            let next = match self.step_to(t, &here, ds) {
                Ok(sol) => self.frame(t, sol, &here.tangent),
                Err(_) => None,
            };
            // A tangent that turned by more than MAX_TURN in one step may have lost its
            // orientation (a tight S): take a shorter step.
            let turned =
                |p: &PathPoint| p.tangent.iter().zip(&here.tangent).map(|(a, b)| a * b).sum::<f64>() < MAX_TURN_COS;
            let next = next.filter(|p| !turned(p) || ds < 4.0 * t.min_step);
            let Some(next) = next else {
                step = ds * 0.5;
                if step < t.min_step {
                    let e = self.step_to(t, &here, ds * 2.0).err();
                    let e = e.unwrap_or(NoConvergence { iterations: t.max_newton, rel_residual: f64::NAN });
                    branch.failure = Some((here.sol.speed_rad_s, Stop::NoConvergence(e)));
                    break;
                }
                continue;
            };
            if ends(&next.sol) {
                break;
            }
            let (w0, w1) = (here.sol.speed_rad_s, next.sol.speed_rad_s);
            // Exact solves at the grid speeds strictly between the two points.
            for &g in speeds_rad_s.iter().filter(|&&g| (w0 - g) * (w1 - g) < 0.0) {
                let f = (g - w0) / (w1 - w0);
                let guess: Vec<f64> = (0..n).map(|c| here.sol.u[c] + f * (next.sol.u[c] - here.sol.u[c])).collect();
                if let Ok(sol) = self.solve_at(t, &here, &guess, g) {
                    branch.points.push(BranchPoint { sol, on_grid: true, arclength: arclength + f * ds });
                }
            }
            if here.tangent[n] * next.tangent[n] < 0.0 {
                let kind = if here.tangent[n] > 0.0 { FoldKind::SpeedMax } else { FoldKind::SpeedMin };
                if let Some((sol, s)) = self.fold_between(t, &here, ds, next.tangent[n]) {
                    let w = sol.speed_rad_s;
                    if branch.folds.iter().any(|f| f.0 == kind && (f.1.speed_rad_s - w).abs() <= 1e-7 * w) {
                        branch.failure = Some((w, Stop::Retraced { fold_rad_s: w }));
                        break;
                    }
                    branch.folds.push((kind, sol, arclength + s));
                }
            }
            arclength += ds;
            let iterations = next.sol.iterations;
            here = next;
            if w1 > hi || w1 < lo {
                break;
            }
            branch.points.push(BranchPoint { sol: here.sol.clone(), on_grid: false, arclength });
            step = if iterations <= CHORD_EASY {
                (ds * 1.5).min(t.max_step)
            } else if iterations > CHORD_HARD {
                ds * 0.5
            } else {
                ds
            };
            let max_deformation_m = here.max_deformation_m;
            if max_deformation_m > t.max_deformation_m {
                branch.failure = Some((w1, Stop::Validity { max_deformation_m }));
                break;
            }
        }
        branch
    }
}
