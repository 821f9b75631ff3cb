//! Stability of a harmonic-balance torus: the largest Lyapunov exponent of the variational
//! equations driven by the reconstructed trajectory `X(ω t / q1, ωvc t / q2)` itself, not by an
//! integrated state, so an unstable branch is measured where it is (docs/model.md §10).

use super::solve::{Problem, Solution};
use crate::integrate::step_size_s;
use crate::lyapunov::initial_tangents;
use crate::model::{Coeffs, Phase, State};

/// λ1 and its standard error, 1/s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stability {
    pub lyap1_per_s: f64,
    pub stderr_per_s: f64,
}

impl Stability {
    /// Stable: λ1 < 0.
    pub fn stable(&self) -> bool {
        self.lyap1_per_s < 0.0
    }
}

/// Harmonics whose amplitude is below this fraction of the largest are left out of the
/// trajectory that drives the stability integration (a change of that order in `x`, `y`).
const DRIVE_REL_CUTOFF: f64 = 1e-7;

/// A solution as a trajectory: its harmonics `(Ω/ω, [a_x, b_x, a_y, b_y])` above a cutoff.
pub struct Torus {
    mean: [f64; 2],
    harmonics: Vec<(f64, [f64; 4])>,
    speed_rad_s: f64,
    cage_ratio: f64,
}

impl Torus {
    /// The trajectory of `sol`, harmonics below `rel_cutoff` of the largest left out.
    pub fn new(p: &Problem, sol: &Solution, rel_cutoff: f64) -> Self {
        let m = p.basis.per_dof();
        let amp = |i: usize| (0..2).map(|d| sol.u[d * m + 2 * i - 1].hypot(sol.u[d * m + 2 * i])).fold(0.0, f64::max);
        let largest = (1..p.basis.harmonics.len()).map(amp).fold(0.0, f64::max);
        let harmonics = (1..p.basis.harmonics.len())
            .filter(|&i| amp(i) > rel_cutoff * largest)
            .map(|i| {
                let c = |d: usize, o: usize| sol.u[d * m + 2 * i - 1 + o];
                (p.nu[i], [c(0, 0), c(0, 1), c(1, 0), c(1, 1)])
            })
            .collect();
        Torus {
            mean: [sol.u[0], sol.u[m]],
            harmonics,
            speed_rad_s: sol.speed_rad_s,
            cage_ratio: p.system.bearing.cage_ratio(),
        }
    }

    /// The rates of every harmonic's phase, then of the shaft's and the cage's, rad/s.
    fn rates(&self) -> impl Iterator<Item = f64> + '_ {
        let w = self.speed_rad_s;
        self.harmonics.iter().map(move |h| h.0 * w).chain([w, self.cage_ratio * w])
    }

    /// The state `[x, y, ẋ, ẏ]` (m, m/s) and the phases where the `(cos, sin)` of the phases
    /// are `phases` (in the order of [`Torus::rates`]).
    fn state(&self, phases: &[(f64, f64)]) -> (State<f64>, Phase<f64>) {
        let w = self.speed_rad_s;
        let mut s = [self.mean[0], self.mean[1], 0.0, 0.0];
        for (&(nu, [ax, bx, ay, by]), &(cs, sn)) in self.harmonics.iter().zip(phases) {
            let om = nu * w;
            s[0] += ax * cs + bx * sn;
            s[1] += ay * cs + by * sn;
            s[2] += om * (bx * cs - ax * sn);
            s[3] += om * (by * cs - ay * sn);
        }
        let n = phases.len();
        (s, Phase { shaft: phases[n - 2], cage: phases[n - 1] })
    }

    /// The state `[x, y, ẋ, ẏ]` (m, m/s) at time `t_s`, and the phases there.
    pub fn at(&self, t_s: f64) -> (State<f64>, Phase<f64>) {
        let phases: Vec<(f64, f64)> = self.rates().map(|r| (r * t_s).sin_cos()).map(|(s, c)| (c, s)).collect();
        self.state(&phases)
    }
}

/// A walk along a [`Torus`] in equal time steps: every harmonic's phase, the shaft's and the
/// cage's turned by a fixed rotation per step, so a step costs one complex product per
/// harmonic and no trigonometry.
struct Walk<'a> {
    torus: &'a Torus,
    /// `(cos, sin)` of each phase now, in the order of [`Torus::rates`].
    now: Vec<(f64, f64)>,
    /// The rotation of each per step.
    step: Vec<(f64, f64)>,
}

impl<'a> Walk<'a> {
    /// From `t = 0` in steps of `dt_s`.
    fn new(torus: &'a Torus, dt_s: f64) -> Self {
        let step: Vec<(f64, f64)> = torus.rates().map(|r| (r * dt_s).sin_cos()).map(|(s, c)| (c, s)).collect();
        Walk { torus, now: vec![(1.0, 0.0); step.len()], step }
    }

    /// The state and phases now, then one step on.
    fn next(&mut self) -> (State<f64>, Phase<f64>) {
        let now = self.torus.state(&self.now);
        for (z, r) in self.now.iter_mut().zip(&self.step) {
            *z = (z.0 * r.0 - z.1 * r.1, z.1 * r.0 + z.0 * r.1);
        }
        now
    }
}

/// The torus state `[x, y, ẋ, ẏ]` (m, m/s) of `sol` at time `t_s`, every harmonic kept.
pub fn state_at(p: &Problem, sol: &Solution, t_s: f64) -> (State<f64>, Phase<f64>) {
    Torus::new(p, sol, 0.0).at(t_s)
}

/// Seconds of tangent integration that λ1 aims at (at most `revs` revolutions, at least
/// [`MIN_STABILITY_REVS`]); the weighted average's error falls faster than any power of it.
pub const STABILITY_WINDOW_S: f64 = 1.0;
pub const MIN_STABILITY_REVS: u32 = 8;

/// λ1 of `sol` from two tangent vectors carried over [`STABILITY_WINDOW_S`] (at most `revs`
/// shaft revolutions, four times that where λ1's sign is not resolved) at `steps_per_rev`
/// RK4 steps, orthonormalised every revolution.
///
/// Along a torus `ln |ξ(t)|` is `λ1 t` plus a bounded quasi-periodic wobble (the vector turns
/// through the oscillation's phases), which an end-to-end quotient leaves at `O(1/T)`: λ1 is
/// instead the weighted Birkhoff average of its growth at every step ([`birkhoff`]), after a
/// first quarter that aligns the vector. Its error is the difference from the same average
/// over the second half of the window.
pub fn stability(p: &Problem, sol: &Solution, steps_per_rev: u32, revs: u32) -> Stability {
    let w = sol.speed_rad_s;
    let window = |revs: u32| {
        let want = (STABILITY_WINDOW_S * w / std::f64::consts::TAU).ceil() as u32;
        want.clamp(MIN_STABILITY_REVS, revs.max(MIN_STABILITY_REVS))
    };
    let first = exponent(p, sol, steps_per_rev, window(revs));
    // Unresolved (λ1 within twice its error of 0): once more over four times the window.
    if first.lyap1_per_s.abs() < 2.0 * first.stderr_per_s {
        return exponent(p, sol, steps_per_rev, 4 * window(revs));
    }
    first
}

/// λ1 over exactly `revs` revolutions (see [`stability`]).
fn exponent(p: &Problem, sol: &Solution, steps_per_rev: u32, revs: u32) -> Stability {
    let w = sol.speed_rad_s;
    let torus = Torus::new(p, sol, DRIVE_REL_CUTOFF);
    let co = Coeffs::new(&p.system, w);
    let h = step_size_s(w, steps_per_rev);
    let tangent = |at: &(State<f64>, Phase<f64>), v: &[State<f64>; 2]| co.derivative_tangent::<2>(&at.0, v, &at.1).1;
    let add = |a: &[State<f64>; 2], k: &[State<f64>; 2], f: f64| -> [State<f64>; 2] {
        std::array::from_fn(|j| std::array::from_fn(|i| a[j][i] + f * k[j][i]))
    };
    // The energy inner product of the mean bearing stiffness: for an oscillator of that
    // stiffness a vector's norm changes only by the damping as it turns through the
    // oscillation's phases (the norm of ω alone wobbles by the natural frequency over ω).
    let k0 = {
        let s = p.samples(&sol.u, w);
        let n = s.stiffness[0].len() as f64;
        let mean = |k: &[f64]| k.iter().sum::<f64>() / n;
        let m = p.system.rotor.mass_kg;
        let k = [mean(&s.stiffness[0]) / m, mean(&s.stiffness[1]) / m, mean(&s.stiffness[2]) / m];
        if k[0] > 0.0 && k[2] > 0.0 && k[0] * k[2] > k[1] * k[1] {
            k
        } else {
            [w * w, 0.0, w * w]
        }
    };
    let dot = |x: &State<f64>, y: &State<f64>| {
        k0[0] * x[0] * y[0] + k0[1] * (x[0] * y[1] + x[1] * y[0]) + k0[2] * x[1] * y[1] + x[2] * y[2] + x[3] * y[3]
    };
    // |ξ1| and the area |ξ1 ∧ ξ2|, and ξ2's part orthogonal to ξ1.
    let measure = |xi: &[State<f64>; 2]| {
        let n1 = dot(&xi[0], &xi[0]).sqrt();
        let f = dot(&xi[1], &xi[0]) / (n1 * n1);
        let perp: State<f64> = std::array::from_fn(|i| xi[1][i] - f * xi[0][i]);
        (n1, n1 * dot(&perp, &perp).sqrt(), perp)
    };
    let init = initial_tangents(4, w);
    let mut xi = [init[0], init[1]];
    let (mut logged1, mut logged2) = (0.0, 0.0);
    let cap = (revs * steps_per_rev) as usize;
    let (mut one, mut two): (Vec<(f64, f64)>, Vec<(f64, f64)>) = (Vec::with_capacity(cap), Vec::with_capacity(cap));
    let mut walk = Walk::new(&torus, 0.5 * h);
    let mut start = walk.next();
    for rev in 0..revs {
        for k in 0..steps_per_rev {
            let t = (rev as f64 * steps_per_rev as f64 + k as f64) * h;
            let (mid, end) = (walk.next(), walk.next());
            let v = xi;
            let k1 = tangent(&start, &v);
            let k2 = tangent(&mid, &add(&v, &k1, 0.5 * h));
            let k3 = tangent(&mid, &add(&v, &k2, 0.5 * h));
            let k4 = tangent(&end, &add(&v, &k3, h));
            xi = std::array::from_fn(|j| {
                std::array::from_fn(|i| v[j][i] + h / 6.0 * (k1[j][i] + 2.0 * k2[j][i] + 2.0 * k3[j][i] + k4[j][i]))
            });
            start = end;
            if rev >= revs / 4 {
                let (n1, area, _) = measure(&xi);
                one.push((t + h, logged1 + n1.ln()));
                two.push((t + h, logged2 + area.ln()));
            }
        }
        // Gram–Schmidt in the energy inner product, once a revolution.
        let (n1, area, perp) = measure(&xi);
        let n2 = area / n1;
        xi = [xi[0].map(|v| v / n1), perp.map(|v| v / n2)];
        logged1 += n1.ln();
        logged2 += area.ln();
    }
    // λ1 from the first vector; where the leading exponents are a complex pair (equal) the
    // first vector turns inside their plane and its growth wobbles, while the plane's area
    // grows at exactly 2 λ1: λ1 is the larger of the two estimates.
    let half = one.len() / 2;
    let first = (birkhoff(&one), birkhoff(&one[half..]));
    let plane = (0.5 * birkhoff(&two), 0.5 * birkhoff(&two[half..]));
    let (all, late) = if first.0 >= plane.0 { first } else { plane };
    Stability { lyap1_per_s: all, stderr_per_s: (all - late).abs() }
}

/// The weighted Birkhoff average of the growth rate of `(t, ln |ξ|)` samples at a fixed step:
/// the increments weighted by `exp(−1/(s (1 − s)))` over the window's fraction `s`. For the
/// quasi-periodic increments along a torus it converges faster than any power of the window
/// (Das, Sander & Yorke 2017), where a plain average or slope leaves the wobble at `O(1/T)`
/// or `O(1/T²)`. NaN for fewer than three samples.
fn birkhoff(s: &[(f64, f64)]) -> f64 {
    if s.len() < 3 {
        return f64::NAN;
    }
    let n = (s.len() - 1) as f64;
    let (mut num, mut den) = (0.0, 0.0);
    for (i, w) in s.windows(2).enumerate() {
        let x = (i as f64 + 0.5) / n;
        let weight = (-1.0 / (x * (1.0 - x))).exp();
        num += weight * (w[1].1 - w[0].1);
        den += weight * (w[1].0 - w[0].0);
    }
    num / den
}
