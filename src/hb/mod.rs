//! Harmonic balance on the 2-torus of the shaft and ball-pass frequencies (docs/model.md §10):
//! whole branches of regular responses, unstable ones included, with their folds, stability
//! and the truncation's own convergence check.
//!
//! From the bottom: `basis` (harmonics, grid, FFTs), `solve` (residual, Jacobian, Newton),
//! `stability` (λ1 along the torus) and `branch` (continuation); this file ties them into the
//! branches of one system over a speed axis.

pub mod basis;
pub mod branch;
pub mod solve;
pub mod stability;

pub use basis::Basis;
pub use branch::{Branch, BranchPoint, FoldKind, Stop, Trace};
pub use solve::{Cover, NoConvergence, Problem, Solution};
pub use stability::Stability;

use crate::integrate::min_steps_per_rev;
use crate::model::{State, System};
use crate::statics::equilibrium;

/// The truncation `(H1, H2)` of the docs/model.md §10 study: the default of `[harmonic_balance]`
/// and of the `hb` start.
pub const DEFAULT_HARMONICS: (u32, u32) = (6, 6);

/// Steps of the unbalance ramp of a start where Newton does not converge at once.
const UNBALANCE_RAMP_STEPS: u32 = 16;

/// Period-doubled branches tried per system (at stability changes away from folds).
const MAX_COVER_SWITCHES: usize = 4;

/// Halvings of the first speed tried for a lead-in (see [`lead_in`]).
const LEAD_IN_HALVINGS: u32 = 4;

/// Grid-speed points of a branch re-solved with more harmonics (evenly spread over it).
pub const TRUNCATION_CHECKS: usize = 12;

/// Grid points per angle of the fine grid the observables are read on (at least).
const FINE_GRID: (usize, usize) = (512, 64);

/// The fine grid of `basis`'s harmonics that observables are read on: at least [`FINE_GRID`]
/// and four (two) times the residual's grid.
fn fine_basis(basis: &Basis) -> Basis {
    Basis::on_grid(basis.h1, basis.h2, FINE_GRID.0.max(basis.n1 * 4), FINE_GRID.1.max(basis.n2 * 2))
}

/// How the branches of one system are computed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    /// Highest harmonic of the shaft's and of the ball pass's base angle.
    pub harmonics_shaft: u32,
    pub harmonics_vc: u32,
    /// Grid points per angle over the Nyquist count `2H + 1`.
    pub oversampling: u32,
    pub cover: Cover,
    pub trace: Trace,
    /// RK4 steps per revolution of the stability integration (at least; the step floor at the
    /// speed may ask more) and its revolutions.
    pub steps_per_rev: u32,
    pub stability_revs: u32,
    /// Re-solve [`TRUNCATION_CHECKS`] grid-speed points of each branch with `(H1 + 2, H2 + 1)`
    /// harmonics and report the change.
    pub truncation_check: bool,
}

/// What a solution shows, in µm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observed {
    pub x_half_p2p_um: f64,
    pub y_half_p2p_um: f64,
    /// Amplitude of the shaft harmonic `ω` and of the ball pass `ωvc` in x.
    pub x_amp_1x_um: f64,
    pub x_amp_vc_um: f64,
    pub max_deformation_um: f64,
}

/// One solution with what it shows and its stability.
#[derive(Debug, Clone)]
pub struct Solved {
    pub point: BranchPoint,
    pub observed: Observed,
    pub stability: Stability,
    /// Relative change of `x_half_p2p_um` with `(H1 + 2, H2 + 1)` harmonics (NaN: not checked).
    pub truncation_rel: f64,
}

/// Where a branch's stability changes away from a fold: λ1 crosses zero between two of its
/// points (a period doubling, a torus bifurcation, or their reverse).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StabilityChange {
    /// Where λ1 = 0 by linear interpolation between the two points, rad/s and µm.
    pub speed_rad_s: f64,
    pub x_half_p2p_um: f64,
    pub y_half_p2p_um: f64,
    /// The index in `points` of the first grid-speed point on the unstable side.
    pub unstable_at: Option<usize>,
}

/// The branch of one system over a speed axis.
#[derive(Debug, Clone)]
pub struct SystemBranch {
    /// The torus's covers (2 for the shaft: a period-doubled branch).
    pub cover: Cover,
    /// The truncation `(H1, H2)` in harmonics of ω and ωvc (a doubled cover has `2·H1` of ω/2).
    pub truncation: (u32, u32),
    /// Arclength order.
    pub points: Vec<Solved>,
    pub folds: Vec<(FoldKind, Solution, Observed)>,
    pub changes: Vec<StabilityChange>,
    /// The speed it stopped at short of the axis, and why.
    pub failure: Option<(f64, Stop)>,
}

/// The fine grid's observables of `sol`.
pub fn observe(p: &Problem, fine: &Basis, sol: &Solution) -> Observed {
    let m = p.basis.per_dof();
    let um = |v: f64| v * 1e6;
    let half_p2p = |c: &[f64]| {
        let mut s = vec![0.0; fine.grid_len()];
        fine.synthesize(&fine.carry(&p.basis, c), &mut s);
        let (lo, hi) = s.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
        um(0.5 * (hi - lo))
    };
    let amp = |k: (i32, i32)| {
        p.basis.harmonics.iter().position(|&h| h == k).map_or(0.0, |i| um(sol.u[2 * i - 1].hypot(sol.u[2 * i])))
    };
    Observed {
        x_half_p2p_um: half_p2p(&sol.u[..m]),
        y_half_p2p_um: half_p2p(&sol.u[m..]),
        x_amp_1x_um: amp((p.cover.shaft as i32, 0)),
        x_amp_vc_um: amp((0, p.cover.vc as i32)),
        max_deformation_um: um(p.samples(&sol.u, sol.speed_rad_s).max_deformation_m),
    }
}

/// The problem of `system` on `opts`' truncation.
pub fn problem(system: &System, opts: &Options, extra: (u32, u32)) -> Problem {
    let basis = Basis::new(opts.harmonics_shaft + extra.0, opts.harmonics_vc + extra.1, opts.oversampling);
    Problem::new(*system, basis, opts.cover)
}

/// The branches of `system` through the ascending `speeds_rad_s`: one from the static
/// equilibrium at the first speed, run up; and one from the linear response at the last speed,
/// run down, unless the first already holds that solution (a hard-spring curve whose fold lies
/// beyond the axis has its lower branch reached from that end only).
pub fn system_branches(system: &System, speeds_rad_s: &[f64], opts: &Options) -> Vec<SystemBranch> {
    let p = problem(system, opts, (0, 0));
    let fine = fine_basis(&p.basis);
    let check = opts.truncation_check.then(|| {
        let big = problem(system, opts, (2, 1));
        let fine = Basis::on_grid(big.basis.h1, big.basis.h2, fine.n1, fine.n2);
        (big, fine)
    });
    let (lo, hi) = (speeds_rad_s[0], speeds_rad_s[speeds_rad_s.len() - 1]);
    let (tol, iters) = (opts.trace.tol, opts.trace.max_newton);
    let traced = |start: Result<Solution, NoConvergence>, at: f64, up: bool| match start {
        Ok(sol) => p.trace(&opts.trace, speeds_rad_s, sol, up),
        Err(e) => Branch { points: Vec::new(), folds: Vec::new(), failure: Some((at, Stop::NoConvergence(e))) },
    };
    let Ok(eq) = equilibrium(system, 0.0) else {
        let e = NoConvergence { iterations: 0, rel_residual: f64::NAN };
        return vec![finish(&p, &fine, &check, opts, traced(Err(e), lo, true))];
    };
    let rest = p.at_rest(eq.x_m, eq.y_m);
    let low = p.solve(&rest, lo, tol, iters).or_else(|e| lead_in(&p, &opts.trace, &rest, lo).ok_or(e));
    let first = traced(low, lo, true);
    let mut out = vec![first];
    let top = p
        .solve(&p.linear_response(&eq, hi), hi, tol, iters)
        .or_else(|_| p.solve_ramped(&rest, hi, tol, iters, UNBALANCE_RAMP_STEPS));
    if let Ok(top) = top {
        let known = out[0].points.iter().any(|q| q.on_grid && q.sol.speed_rad_s == hi && p.same(&q.sol.u, &top.u));
        if !known {
            out.push(traced(Ok(top), hi, false));
        }
    }
    let mut done: Vec<SystemBranch> = out.into_iter().map(|b| finish(&p, &fine, &check, opts, b)).collect();
    let doubled = period_doubled(system, speeds_rad_s, opts, &p, &done);
    done.extend(doubled);
    done
}

/// The period-doubled branches (cover `q1 = 2`) that start where a branch of `p` loses its
/// stability away from a fold: at the first grid speed past the change, the branch's torus
/// with a subharmonic `ω/2` part added is solved on the doubled cover, and a solution whose
/// subharmonic part does not vanish is traced both ways along speed, up to where that part
/// vanishes again (the bifurcation on the other side). At most [`MAX_COVER_SWITCHES`] tries,
/// the changes with the most unstable side first.
fn period_doubled(
    system: &System,
    speeds_rad_s: &[f64],
    opts: &Options,
    p: &Problem,
    branches: &[SystemBranch],
) -> Vec<SystemBranch> {
    if p.cover.shaft != 1 {
        return Vec::new();
    }
    let cover = Cover { shaft: 2, vc: p.cover.vc };
    let basis = Basis::new(2 * opts.harmonics_shaft, opts.harmonics_vc, opts.oversampling);
    let p2 = Problem::new(*system, basis, cover);
    let fine = fine_basis(&p2.basis);
    // The most unstable first: past a period doubling λ1 grows fast (the ω/2 mode), past a
    // torus bifurcation slowly.
    let mut starts: Vec<&Solved> =
        branches.iter().flat_map(|b| b.changes.iter().filter_map(|c| c.unstable_at.map(|i| &b.points[i]))).collect();
    starts.sort_by(|a, b| b.stability.lyap1_per_s.total_cmp(&a.stability.lyap1_per_s));
    let starts: Vec<&Solution> = starts.into_iter().take(MAX_COVER_SWITCHES).map(|s| &s.point.sol).collect();
    let mut out: Vec<SystemBranch> = Vec::new();
    for sol in starts {
        // A branch already found passes this speed with a subharmonic part: nothing new.
        let w = sol.speed_rad_s;
        if out.iter().any(|b| b.points.iter().any(|q| q.point.on_grid && q.point.sol.speed_rad_s == w)) {
            continue;
        }
        let Some(start) = subharmonic_start(&p2, p, sol, opts) else { continue };
        // Through the single-cover torus (the pitchfork's vertex) the odd part changes sign:
        // past it the doubled cover retraces this branch shifted by one revolution.
        let odd0 = odd_part(&p2, &start.u);
        let back = |s: &Solution| odd_part(&p2, &s.u).iter().zip(&odd0).map(|(a, b)| a * b).sum::<f64>() <= 0.0;
        let up = p2.trace_until(&opts.trace, speeds_rad_s, start.clone(), true, back);
        let down = p2.trace_until(&opts.trace, speeds_rad_s, start, false, back);
        let merged = joined(&p2, down, up);
        out.push(finish(&p2, &fine, &None, opts, merged));
    }
    out
}

/// The share of the coefficients' energy (the mean aside) in odd harmonics of the doubled
/// shaft angle: 0 on a torus of the single cover written on the doubled one.
fn odd_share(p2: &Problem, u: &[f64]) -> f64 {
    let m = p2.basis.per_dof();
    let squares = |v: &[f64]| v.iter().enumerate().filter(|(c, _)| c % m > 0).map(|(_, x)| x * x).sum::<f64>();
    let all = squares(u);
    if all > 0.0 {
        squares(&odd_part(p2, u)) / all
    } else {
        0.0
    }
}

/// Below this odd share a doubled-cover solution is the single-cover torus again.
const MIN_ODD_SHARE: f64 = 1e-6;

/// The coefficients of `u` in odd harmonics of the doubled shaft angle (the others zero): the
/// part that one revolution's shift negates.
fn odd_part(p2: &Problem, u: &[f64]) -> Vec<f64> {
    let m = p2.basis.per_dof();
    (0..u.len())
        .map(|c| {
            let i = (c % m).div_ceil(2);
            if c % m > 0 && p2.basis.harmonics[i].0 % 2 != 0 {
                u[c]
            } else {
                0.0
            }
        })
        .collect()
}

/// A doubled-cover solution at `sol`'s speed with a subharmonic part, from `sol` (of `p`)
/// written on the doubled cover with each of four `ω/2` perturbations (x or y, cos or sin)
/// of a third of its shaft harmonic.
fn subharmonic_start(p2: &Problem, p: &Problem, sol: &Solution, opts: &Options) -> Option<Solution> {
    let (m1, m2) = (p.basis.per_dof(), p2.basis.per_dof());
    let mut u = vec![0.0; p2.len()];
    for d in 0..2 {
        u[d * m2] = sol.u[d * m1];
        for (i, &(k1, k2)) in p.basis.harmonics.iter().enumerate().skip(1) {
            if let Some(j) = p2.basis.harmonics.iter().position(|&h| h == (2 * k1, k2)) {
                u[d * m2 + 2 * j - 1] = sol.u[d * m1 + 2 * i - 1];
                u[d * m2 + 2 * j] = sol.u[d * m1 + 2 * i];
            }
        }
    }
    let shaft = p2.basis.harmonics.iter().position(|&h| h == (2, 0))?;
    let half = p2.basis.harmonics.iter().position(|&h| h == (1, 0))?;
    let amp = u[2 * shaft - 1].hypot(u[2 * shaft]) / 3.0;
    (0..4).find_map(|k| {
        let mut guess = u.clone();
        guess[(k / 2) * m2 + 2 * half - 1 + k % 2] = amp;
        let s = p2.solve(&guess, sol.speed_rad_s, opts.trace.tol, opts.trace.max_newton).ok()?;
        (odd_share(p2, &s.u) > MIN_ODD_SHARE).then_some(s)
    })
}

/// One branch from a trace run down and one run up from the same start: the down one reversed,
/// then the up one, each cut where its subharmonic part vanishes (the single-cover torus it
/// bifurcated from, which the doubled cover also solves). Arclength runs along the whole.
fn joined(p2: &Problem, down: Branch, up: Branch) -> Branch {
    let cut = |b: Branch| -> Branch {
        let end = b.points.iter().position(|q| odd_share(p2, &q.sol.u) < MIN_ODD_SHARE).unwrap_or(b.points.len());
        let last_s = b.points.get(end.saturating_sub(1)).map_or(0.0, |q| q.arclength);
        let folds = b.folds.into_iter().filter(|f| f.2 <= last_s).collect();
        let failure = if end < b.points.len() { None } else { b.failure };
        Branch { points: b.points.into_iter().take(end).collect(), folds, failure }
    };
    let (down, up) = (cut(down), cut(up));
    let mut points: Vec<BranchPoint> = down
        .points
        .into_iter()
        .rev()
        .map(|mut q| {
            q.arclength = -q.arclength;
            q
        })
        .collect();
    // The start is the first point of both.
    points.extend(up.points.into_iter().skip(1));
    let folds = down.folds.into_iter().map(|(k, s, a)| (k, s, -a)).chain(up.folds).collect();
    Branch { points, folds, failure: up.failure.or(down.failure) }
}

/// The largest truncation [`system_branches_to`] raises to, `(H1, H2)`.
pub const MAX_HARMONICS: (u32, u32) = (16, 11);

/// [`system_branches`], traced again with `(H1 + 2, H2 + 1)` harmonics while some checked
/// point's `truncation_rel` exceeds `tol` (the check must be on), up to [`MAX_HARMONICS`]: the
/// truncation chosen by its convergence check.
pub fn system_branches_to(system: &System, speeds_rad_s: &[f64], opts: &Options, tol: f64) -> Vec<SystemBranch> {
    let mut o = *opts;
    loop {
        let branches = system_branches(system, speeds_rad_s, &o);
        let worst = branches
            .iter()
            .flat_map(|b| b.points.iter().map(|q| q.truncation_rel))
            .filter(|v| v.is_finite())
            .fold(0.0, f64::max);
        let (h1, h2) = (o.harmonics_shaft + 2, o.harmonics_vc + 1);
        if worst <= tol || !o.truncation_check || h1 > MAX_HARMONICS.0 || h2 > MAX_HARMONICS.1 {
            return branches;
        }
        (o.harmonics_shaft, o.harmonics_vc) = (h1, h2);
    }
}

/// The solution at `speed_rad_s` reached along speed from rest at a lower speed where Newton
/// from rest converges (halving down to 1/16 of it): the start of a branch whose first speed
/// already has a large response.
fn lead_in(p: &Problem, t: &Trace, rest: &[f64], speed_rad_s: f64) -> Option<Solution> {
    (1..=LEAD_IN_HALVINGS).find_map(|k| {
        let from = speed_rad_s / f64::from(1u32 << k);
        let start = p.solve(rest, from, t.tol, t.max_newton).ok()?;
        let branch = p.trace(t, &[from, speed_rad_s], start, true);
        branch.points.into_iter().rev().find(|q| q.on_grid && q.sol.speed_rad_s == speed_rad_s).map(|q| q.sol)
    })
}

/// A traced branch with what its solutions show, their stability and the truncation check.
fn finish(p: &Problem, fine: &Basis, check: &Option<(Problem, Basis)>, opts: &Options, branch: Branch) -> SystemBranch {
    // The truncation check on every `every`-th grid-speed point: at most TRUNCATION_CHECKS.
    let on_grid = branch.points.iter().filter(|q| q.on_grid).count();
    let every = on_grid.div_ceil(TRUNCATION_CHECKS).max(1);
    let mut grid_index = 0;
    let points = branch
        .points
        .into_iter()
        .map(|point| {
            let checked = point.on_grid && grid_index % every == 0;
            grid_index += point.on_grid as usize;
            let observed = observe(p, fine, &point.sol);
            let steps = min_steps_per_rev(&p.system, point.sol.speed_rad_s).max(opts.steps_per_rev);
            let stability = stability::stability(p, &point.sol, steps, opts.stability_revs);
            let truncation_rel = match (check, checked) {
                (Some((big, fine_big)), true) => {
                    let m = p.basis.per_dof();
                    let u: Vec<f64> =
                        [big.basis.carry(&p.basis, &point.sol.u[..m]), big.basis.carry(&p.basis, &point.sol.u[m..])]
                            .concat();
                    match big.solve(&u, point.sol.speed_rad_s, opts.trace.tol, opts.trace.max_newton) {
                        Ok(s) => {
                            let o = observe(big, fine_big, &s);
                            (o.x_half_p2p_um - observed.x_half_p2p_um).abs() / o.x_half_p2p_um
                        }
                        Err(_) => f64::NAN,
                    }
                }
                _ => f64::NAN,
            };
            Solved { point, observed, stability, truncation_rel }
        })
        .collect();
    let points: Vec<Solved> = points;
    let changes = stability_changes(&points, &branch.folds);
    let folds = branch.folds.into_iter().map(|(k, s, _)| (k, s.clone(), observe(p, fine, &s))).collect();
    let truncation = (p.basis.h1 / p.cover.shaft, p.basis.h2 / p.cover.vc);
    SystemBranch { cover: p.cover, truncation, points, folds, changes, failure: branch.failure }
}

/// The changes of stability between consecutive points of `points` that no fold of `folds`
/// (with its arclength) lies between.
fn stability_changes(points: &[Solved], folds: &[(FoldKind, Solution, f64)]) -> Vec<StabilityChange> {
    let mut out = Vec::new();
    for (i, w) in points.windows(2).enumerate() {
        let (a, b) = (&w[0], &w[1]);
        let (la, lb) = (a.stability.lyap1_per_s, b.stability.lyap1_per_s);
        if a.stability.stable() == b.stability.stable() || !la.is_finite() || !lb.is_finite() {
            continue;
        }
        let (sa, sb) = (a.point.arclength, b.point.arclength);
        if folds.iter().any(|f| f.2 >= sa.min(sb) && f.2 <= sa.max(sb)) {
            continue;
        }
        let f = la / (la - lb);
        let lerp = |x: f64, y: f64| x + f * (y - x);
        let unstable_side: Box<dyn Iterator<Item = usize>> =
            if a.stability.stable() { Box::new(i + 1..points.len()) } else { Box::new((0..=i).rev()) };
        let unstable_at =
            unstable_side.take_while(|&j| !points[j].stability.stable()).find(|&j| points[j].point.on_grid);
        out.push(StabilityChange {
            speed_rad_s: lerp(a.point.sol.speed_rad_s, b.point.sol.speed_rad_s),
            x_half_p2p_um: lerp(a.observed.x_half_p2p_um, b.observed.x_half_p2p_um),
            y_half_p2p_um: lerp(a.observed.y_half_p2p_um, b.observed.y_half_p2p_um),
            unstable_at,
        });
    }
    out
}

/// The state `[x, y, ẋ, ẏ]` (m, m/s) at t = 0 on the torus of `system` at `speed_rad_s`, with the
/// default truncation: Newton from the static equilibrium at rest, else a lead-in along speed
/// from a lower one (`None` where neither converges). The start of `initial.states = ["hb"]`.
pub fn torus_start(system: &System, speed_rad_s: f64) -> Option<State<f64>> {
    let p = Problem::new(*system, Basis::new(DEFAULT_HARMONICS.0, DEFAULT_HARMONICS.1, 4), Cover::default());
    let eq = equilibrium(system, 0.0).ok()?;
    let rest = p.at_rest(eq.x_m, eq.y_m);
    // The lead-in runs from a fraction of the speed to it, in steps of a twentieth of it.
    let t = Trace::over(system, (0.0, speed_rad_s), speed_rad_s / 20.0, 1e-9, 20, 2000);
    let sol = p.solve(&rest, speed_rad_s, t.tol, t.max_newton).ok().or_else(|| lead_in(&p, &t, &rest, speed_rad_s))?;
    Some(stability::state_at(&p, &sol, 0.0).0)
}
