//! The vectorised CPU backend: independent f64 lanes integrated `width` instances side by side
//! (structure of arrays), sharing the shaft and cage phases; other lanes go to the scalar path.
//!
//! Every instance in a chunk takes exactly the floating-point operations of the scalar
//! reference ([`crate::model::rhs::rk4_step`] driven by [`crate::integrate::Trajectory`]), in
//! the same order, so its results are bit-for-bit those of [`CpuBackend`](super::cpu::CpuBackend):
//! Rust never contracts `a * b + c` into an FMA, `sqrt` is correctly rounded, and the phases come
//! from the same helpers. What changes is the layout: one cage sincos per stage and one set of
//! ball directions serve the whole chunk (the cage angle does not depend on the speed), and the
//! per-ball work runs across instances in SIMD registers (AVX-512 or AVX2 when the CPU has them,
//! chosen at run time).

// Loops run over instance indices on purpose: that is the shape the vectoriser wants.
#![allow(clippy::needless_range_loop)]

use super::cpu::{run_lane, start_state};
use super::{Backend, FailureKind, Job, Lane, Raw, Schedule};
use crate::integrate::{shaft_table, step_size_s, CagePhase, DIVERGENCE_LIMIT_M};
use crate::model::rhs::next_ball;
use crate::model::{Coeffs, ContactLaw};
use crate::observe::Extremes;
use rayon::prelude::*;
use std::collections::BTreeMap;

/// Instances per chunk by default.
pub const DEFAULT_WIDTH: usize = 16;
/// Chunk widths the backend is compiled for.
pub const WIDTHS: [usize; 3] = [4, 8, 16];
const _: () = assert!(16 % BLOCK == 0 && 8 % BLOCK == 0);
/// Instances per contact test: a ball no instance of a block touches is skipped for the block.
const BLOCK: usize = 8;
/// Most balls a chunk handles (the bearing validation allows up to 64).
const MAX_BALLS: usize = 64;

/// Integrates independent Hertz and cubic lanes in f64 in chunks of `width` instances with the
/// same steps per revolution and bearing, one chunk per rayon task; continuation lanes and
/// other laws run on the scalar reference.
#[derive(Debug, Clone, Copy)]
pub struct CpuSimdBackend {
    width: usize,
    isa: Isa,
}

/// The vector instructions a chunk is compiled for (picked at run time).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    /// x86-64 AVX-512F: 8 f64 per register.
    Avx512,
    /// x86-64 AVX2: 4 f64 per register.
    Avx2,
    /// Whatever the build targets (SSE2 on x86-64): 2 f64 per register.
    Baseline,
}

impl Isa {
    /// The widest this CPU has.
    pub fn best() -> Isa {
        [Isa::Avx512, Isa::Avx2].into_iter().find(|i| i.available()).unwrap_or(Isa::Baseline)
    }

    /// Whether this CPU has it.
    pub fn available(self) -> bool {
        match self {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => std::is_x86_feature_detected!("avx512f"),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => std::is_x86_feature_detected!("avx2"),
            #[cfg(not(target_arch = "x86_64"))]
            Isa::Avx512 | Isa::Avx2 => false,
            Isa::Baseline => true,
        }
    }

    /// Short name: `avx512f`, `avx2`, `baseline`.
    pub fn name(self) -> &'static str {
        match self {
            Isa::Avx512 => "avx512f",
            Isa::Avx2 => "avx2",
            Isa::Baseline => "baseline",
        }
    }
}

impl Default for CpuSimdBackend {
    fn default() -> Self {
        CpuSimdBackend { width: DEFAULT_WIDTH, isa: Isa::best() }
    }
}

impl CpuSimdBackend {
    /// The backend with chunks of [`DEFAULT_WIDTH`] instances.
    pub fn new() -> Self {
        Self::default()
    }

    /// The backend with chunks of `width` instances, one of [`WIDTHS`].
    pub fn with_width(width: usize) -> Option<Self> {
        WIDTHS.contains(&width).then_some(CpuSimdBackend { width, ..Self::default() })
    }

    /// The same backend running `isa`, if this CPU has it (the results do not change).
    pub fn with_isa(self, isa: Isa) -> Option<Self> {
        isa.available().then_some(CpuSimdBackend { isa, ..self })
    }

    /// Instances per chunk.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Whether `lane` is integrated in a chunk (else on the scalar path).
    pub fn vectorises(lane: &Lane) -> bool {
        chunk_key(lane).is_some()
    }

    /// The instruction set the chunks run with.
    pub fn isa(&self) -> Isa {
        self.isa
    }
}

/// Which law kernel a chunk runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Kind {
    Hertz,
    Cubic,
}

/// Lanes with equal keys can share a chunk: same law kernel, steps per revolution, ball count
/// and cage ratio (hence the same shaft and cage phases and ball directions).
type Key = (Kind, u32, u32, u64);

fn chunk_key(lane: &Lane) -> Option<Key> {
    let [job] = lane.jobs.as_slice() else {
        return None;
    };
    let kind = match job.system.law {
        ContactLaw::Hertz { .. } => Kind::Hertz,
        ContactLaw::Cubic { .. } => Kind::Cubic,
        ContactLaw::Power { .. } => return None,
    };
    let b = &job.system.bearing;
    (b.n_balls as usize <= MAX_BALLS && job.steps_per_rev > 0).then_some((
        kind,
        job.steps_per_rev,
        b.n_balls,
        b.cage_ratio().to_bits(),
    ))
}

/// A unit of parallel work: a chunk of independent lanes (kernel, width, lane indices), or one
/// lane on the scalar path.
enum Work {
    Chunk(Kind, usize, Vec<usize>),
    Scalar(usize),
}

impl Backend for CpuSimdBackend {
    fn describe(&self) -> String {
        format!(
            "cpu (f64, up to {} instances per chunk, {}, {} threads)",
            self.width,
            self.isa.name(),
            rayon::current_num_threads()
        )
    }

    fn run(&self, lanes: &[Lane], s: &Schedule, progress: &(dyn Fn(u64) + Sync)) -> anyhow::Result<Vec<Vec<Raw>>> {
        let mut groups: BTreeMap<Key, Vec<usize>> = BTreeMap::new();
        let mut work = Vec::new();
        for (i, lane) in lanes.iter().enumerate() {
            match chunk_key(lane) {
                Some(key) => groups.entry(key).or_default().push(i),
                None => work.push(Work::Scalar(i)),
            }
        }
        let mut chunks: Vec<Work> = groups
            .into_iter()
            .flat_map(|(key, idx)| {
                idx.chunks(self.width)
                    .map(|c| {
                        // A short last chunk runs at the narrowest width that holds it.
                        let w = WIDTHS.into_iter().find(|&w| w >= c.len()).unwrap_or(self.width);
                        Work::Chunk(key.0, w.min(self.width), c.to_vec())
                    })
                    .collect::<Vec<_>>()
            })
            .collect();
        // Chunks first: they are the bulk of the work.
        chunks.append(&mut work);
        let done: Vec<Vec<(usize, Vec<Raw>)>> = chunks
            .par_iter()
            .map(|w| match w {
                Work::Scalar(i) => vec![(*i, run_lane(&lanes[*i], s, progress))],
                Work::Chunk(kind, width, idx) => {
                    let jobs: Vec<&Job> = idx.iter().map(|&i| &lanes[i].jobs[0]).collect();
                    let raws = run_chunk(self.isa, *width, *kind, &jobs, s);
                    progress(idx.len() as u64);
                    idx.iter().copied().zip(raws.into_iter().map(|r| vec![r])).collect()
                }
            })
            .collect();
        let mut out: Vec<Vec<Raw>> = vec![Vec::new(); lanes.len()];
        for (i, raws) in done.into_iter().flatten() {
            out[i] = raws;
        }
        Ok(out)
    }
}

fn run_chunk(isa: Isa, width: usize, kind: Kind, jobs: &[&Job], s: &Schedule) -> Vec<Raw> {
    match (width, kind) {
        (4, Kind::Hertz) => dispatch::<4, Hertz<4>>(isa, jobs, s),
        (4, Kind::Cubic) => dispatch::<4, Cubic<4>>(isa, jobs, s),
        (8, Kind::Hertz) => dispatch::<8, Hertz<8>>(isa, jobs, s),
        (8, Kind::Cubic) => dispatch::<8, Cubic<8>>(isa, jobs, s),
        (16, Kind::Hertz) => dispatch::<16, Hertz<16>>(isa, jobs, s),
        (16, Kind::Cubic) => dispatch::<16, Cubic<16>>(isa, jobs, s),
        _ => unreachable!("width {width} is checked by with_width"),
    }
}

/// Runs a chunk with the vector instructions `isa` (which this CPU has). The arithmetic is the
/// same IEEE operations whichever is taken (no FMA is enabled), so the results are too.
fn dispatch<const L: usize, F: LawLanes<L>>(isa: Isa, jobs: &[&Job], s: &Schedule) -> Vec<Raw> {
    assert!(isa.available());
    match isa {
        // SAFETY: the CPU has AVX-512F (asserted above).
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => unsafe { chunk_avx512::<L, F>(jobs, s) },
        // SAFETY: the CPU has AVX2 (asserted above).
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => unsafe { chunk_avx2::<L, F>(jobs, s) },
        _ => Chunk::<L, F>::new(jobs, s).run(s),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn chunk_avx512<const L: usize, F: LawLanes<L>>(jobs: &[&Job], s: &Schedule) -> Vec<Raw> {
    Chunk::<L, F>::new(jobs, s).run(s)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn chunk_avx2<const L: usize, F: LawLanes<L>>(jobs: &[&Job], s: &Schedule) -> Vec<Raw> {
    Chunk::<L, F>::new(jobs, s).run(s)
}

/// One value per instance of a chunk.
type V<const L: usize> = [f64; L];
/// The state `[x, y, vx, vy]` of every instance (m, m/s).
type S<const L: usize> = [V<L>; 4];

/// A contact law's coefficients for every instance of a chunk; `force` is the law's own
/// [`ContactLaw::force`] for instance `l` (its variant is fixed, so the match folds away).
trait LawLanes<const L: usize>: Copy {
    /// Whether the force costs enough (a square root) that a ball no instance of a block
    /// touches is worth a branch to skip.
    const SKIP_UNTOUCHED: bool;
    fn gather(laws: &[ContactLaw; L]) -> Self;
    fn force(&self, l: usize, d: f64) -> f64;
}

#[derive(Clone, Copy)]
struct Hertz<const L: usize> {
    cb: V<L>,
}

impl<const L: usize> LawLanes<L> for Hertz<L> {
    const SKIP_UNTOUCHED: bool = true;
    fn gather(laws: &[ContactLaw; L]) -> Self {
        Hertz {
            cb: laws.map(|l| match l {
                ContactLaw::Hertz { cb } => cb,
                _ => unreachable!("grouped by law"),
            }),
        }
    }
    #[inline(always)]
    fn force(&self, l: usize, d: f64) -> f64 {
        ContactLaw::Hertz { cb: self.cb[l] }.force(d)
    }
}

#[derive(Clone, Copy)]
struct Cubic<const L: usize> {
    a: V<L>,
    b: V<L>,
    c: V<L>,
}

impl<const L: usize> LawLanes<L> for Cubic<L> {
    const SKIP_UNTOUCHED: bool = false;
    fn gather(laws: &[ContactLaw; L]) -> Self {
        let abc = laws.map(|l| match l {
            ContactLaw::Cubic { a, b, c } => [a, b, c],
            _ => unreachable!("grouped by law"),
        });
        Cubic { a: abc.map(|v| v[0]), b: abc.map(|v| v[1]), c: abc.map(|v| v[2]) }
    }
    #[inline(always)]
    fn force(&self, l: usize, d: f64) -> f64 {
        ContactLaw::Cubic { a: self.a[l], b: self.b[l], c: self.c[l] }.force(d)
    }
}

/// Ball directions `(cos, sin)` for one cage phase, shared by the chunk.
type Balls = [(f64, f64); MAX_BALLS];

/// Fills `out` with the ball directions from ball 1 at `cage`, as `Coeffs::bearing_force` walks them.
#[inline(always)]
fn ball_directions(cage: (f64, f64), step: (f64, f64), out: &mut [(f64, f64)]) {
    let mut cs = cage;
    for o in out {
        *o = cs;
        cs = next_ball(cs, step);
    }
}

/// `L` instances integrated together, and what is observed of each.
struct Chunk<const L: usize, F> {
    /// Instances that are real lanes (the rest pad the chunk and are discarded).
    n_real: usize,
    law: F,
    n_balls: usize,
    ball_step: (f64, f64),
    cage_ratio: f64,
    steps_per_rev: u32,
    decimation: u32,
    shaft: Vec<(f64, f64)>,
    half_clearance: V<L>,
    inv_mass: V<L>,
    damping: V<L>,
    gravity: V<L>,
    unbalance: V<L>,
    /// `h`, `h/2`, `h/6` as `rk4_step` forms them, s.
    h: V<L>,
    half: V<L>,
    sixth: V<L>,
    state: S<L>,
    rev: u64,
    /// Instances still integrating (padding never is).
    alive: [bool; L],
    /// Steps observed, and the running min/max/sum of x and y and max δ since recording began.
    count: u64,
    sum: [V<L>; 2],
    min: [V<L>; 2],
    max: [V<L>; 2],
    max_d: V<L>,
    raws: Vec<Raw>,
}

impl<const L: usize, F: LawLanes<L>> Chunk<L, F> {
    #[inline(always)]
    fn new(jobs: &[&Job], s: &Schedule) -> Self {
        assert!(!jobs.is_empty() && jobs.len() <= L);
        let job = |l: usize| jobs[l.min(jobs.len() - 1)];
        let co: [Coeffs<f64>; L] = std::array::from_fn(|l| Coeffs::new(&job(l).system, job(l).point.speed_rad_s));
        let h: V<L> = std::array::from_fn(|l| step_size_s(job(l).point.speed_rad_s, job(l).steps_per_rev));
        let starts: [[f64; 4]; L] = std::array::from_fn(|l| start_state(job(l)));
        let n = jobs[0].steps_per_rev;
        let raws = jobs.iter().map(|_| Raw::empty(s, "cpu-simd")).collect();
        Chunk {
            n_real: jobs.len(),
            law: F::gather(&co.map(|c| c.law)),
            n_balls: co[0].n_balls as usize,
            ball_step: co[0].ball_step,
            cage_ratio: jobs[0].system.bearing.cage_ratio(),
            steps_per_rev: n,
            decimation: n / s.record_samples_per_rev,
            shaft: shaft_table(n),
            half_clearance: co.map(|c| c.half_clearance),
            inv_mass: co.map(|c| c.inv_mass),
            damping: co.map(|c| c.damping),
            gravity: co.map(|c| c.gravity),
            unbalance: co.map(|c| c.unbalance),
            h,
            half: h.map(|h| h * 0.5),
            sixth: h.map(|h| h / 6.0),
            state: std::array::from_fn(|i| starts.map(|st| st[i])),
            rev: 0,
            alive: std::array::from_fn(|l| l < jobs.len()),
            count: 0,
            sum: [[0.0; L]; 2],
            min: [[f64::INFINITY; L]; 2],
            max: [[f64::NEG_INFINITY; L]; 2],
            max_d: [0.0; L],
            raws,
        }
    }

    /// Transient, then recording; returns one `Raw` per real instance.
    #[inline(always)]
    fn run(mut self, s: &Schedule) -> Vec<Raw> {
        self.revolutions::<false>(s.transient_revs as u64);
        self.revolutions::<true>(s.record_revs as u64);
        for l in 0..self.n_real {
            if self.alive[l] {
                self.snapshot(l);
            }
        }
        self.raws
    }

    /// The observed statistics of instance `l` into its `Raw`.
    fn snapshot(&mut self, l: usize) {
        let ext = |k: usize| Extremes {
            count: self.count,
            sum: self.sum[k][l],
            min: self.min[k][l],
            max: self.max[k][l],
            non_finite: 0,
        };
        let (x, y) = if self.count == 0 { (Extremes::new(), Extremes::new()) } else { (ext(0), ext(1)) };
        let raw = &mut self.raws[l];
        raw.x = x;
        raw.y = y;
        raw.max_deformation_m = self.max_d[l];
        raw.final_state = std::array::from_fn(|i| self.state[i][l]);
    }

    /// The bearing force, acceleration and stage-1 max δ of every instance at `st`: the
    /// formulas of `Coeffs::derivative` and `Coeffs::bearing_force`, per instance. A ball no
    /// instance touches is skipped (the scalar path adds nothing for it either).
    #[inline(always)]
    fn derivative(&self, st: &S<L>, balls: &[(f64, f64)], shaft: (f64, f64)) -> (S<L>, V<L>) {
        let [x, y, vx, vy] = st;
        let mut fx = [0.0; L];
        let mut fy = [0.0; L];
        let mut max_d = [f64::NEG_INFINITY; L];
        for &(c, s) in balls {
            let mut d = [0.0; L];
            for l in 0..L {
                d[l] = x[l] * c + y[l] * s - self.half_clearance[l];
                max_d[l] = if d[l] > max_d[l] { d[l] } else { max_d[l] };
            }
            // In blocks of one vector register: a block where no instance touches skips the ball.
            let bw = BLOCK.min(L);
            for b in (0..L).step_by(bw) {
                let mut touch = false;
                for &d in &d[b..b + bw] {
                    touch |= d > 0.0;
                }
                if F::SKIP_UNTOUCHED && !touch {
                    continue;
                }
                for l in b..b + bw {
                    // Out of contact: force(0) = +0, and adding ±0 leaves fx, fy as they are.
                    let dl = if d[l] > 0.0 { d[l] } else { 0.0 };
                    let f = self.law.force(l, dl);
                    fx[l] += f * c;
                    fy[l] += f * s;
                }
            }
        }
        let mut ax = [0.0; L];
        let mut ay = [0.0; L];
        for l in 0..L {
            ax[l] = self.unbalance[l] * shaft.0 - (self.damping[l] * vx[l] + fx[l]) * self.inv_mass[l];
            ay[l] =
                self.gravity[l] + self.unbalance[l] * shaft.1 - (self.damping[l] * vy[l] + fy[l]) * self.inv_mass[l];
        }
        ([*vx, *vy, ax, ay], max_d)
    }

    /// One RK4 step of every instance: `rk4_step`'s formulas, per instance.
    #[inline(always)]
    fn rk4(&self, balls: [&[(f64, f64)]; 3], shaft: [(f64, f64); 3]) -> (S<L>, V<L>) {
        let s = &self.state;
        // Plain loops rather than `array::from_fn`, whose closures are not always inlined.
        let add = |k: &S<L>, f: &V<L>| -> S<L> {
            let mut a = [[0.0; L]; 4];
            for i in 0..4 {
                for l in 0..L {
                    a[i][l] = s[i][l] + f[l] * k[i][l];
                }
            }
            a
        };
        let (k1, max_d) = self.derivative(s, balls[0], shaft[0]);
        let (k2, _) = self.derivative(&add(&k1, &self.half), balls[1], shaft[1]);
        let (k3, _) = self.derivative(&add(&k2, &self.half), balls[1], shaft[1]);
        let (k4, _) = self.derivative(&add(&k3, &self.h), balls[2], shaft[2]);
        let mut out = [[0.0; L]; 4];
        for i in 0..4 {
            for l in 0..L {
                out[i][l] = s[i][l] + self.sixth[l] * (k1[i][l] + 2.0 * k2[i][l] + 2.0 * k3[i][l] + k4[i][l]);
            }
        }
        (out, max_d)
    }

    /// Integrates `revs` revolutions; with `OBSERVE`, records at every step start as the
    /// scalar backend's observer does.
    #[inline(always)]
    fn revolutions<const OBSERVE: bool>(&mut self, revs: u64) {
        let n = self.steps_per_rev;
        let nb = self.n_balls;
        let mut bufs: [Balls; 3] = [[(0.0, 0.0); MAX_BALLS]; 3];
        for _ in 0..revs {
            if !self.alive.iter().any(|&a| a) {
                return;
            }
            let cage = CagePhase::new(self.cage_ratio, n, self.rev);
            let [start, mid, end] = &mut bufs;
            let (mut start, mut end) = (start, end);
            ball_directions(cage.at(0), self.ball_step, &mut start[..nb]);
            for k in 0..n {
                let i = 2 * k as usize;
                ball_directions(cage.at(2 * k + 1), self.ball_step, &mut mid[..nb]);
                ball_directions(cage.at(2 * k + 2), self.ball_step, &mut end[..nb]);
                let (mut next, max_d) = self
                    .rk4([&start[..nb], &mid[..nb], &end[..nb]], [self.shaft[i], self.shaft[i + 1], self.shaft[i + 2]]);
                if OBSERVE {
                    self.observe(k, &max_d);
                }
                let mut bad = false;
                for l in 0..L {
                    let ok = next[0][l].abs() <= DIVERGENCE_LIMIT_M
                        && next[1][l].abs() <= DIVERGENCE_LIMIT_M
                        && next[2][l].abs() < f64::INFINITY
                        && next[3][l].abs() < f64::INFINITY;
                    bad |= !ok;
                }
                if bad {
                    self.fail(&mut next);
                }
                self.state = next;
                std::mem::swap(&mut start, &mut end);
            }
            self.rev += 1;
        }
    }

    /// What `CpuBackend`'s observer records at the start of step `k`.
    #[inline(always)]
    fn observe(&mut self, k: u32, max_d: &V<L>) {
        self.count += 1;
        for c in 0..2 {
            let v = &self.state[c];
            for l in 0..L {
                self.sum[c][l] += v[l];
                self.min[c][l] = self.min[c][l].min(v[l]);
                self.max[c][l] = self.max[c][l].max(v[l]);
            }
        }
        for l in 0..L {
            self.max_d[l] = self.max_d[l].max(max_d[l]);
        }
        let strobe = k == 0;
        if strobe || k.is_multiple_of(self.decimation) {
            self.record(strobe);
        }
    }

    fn record(&mut self, strobe: bool) {
        for l in 0..self.n_real {
            if self.alive[l] {
                let st = [self.state[0][l], self.state[1][l], self.state[2][l], self.state[3][l]];
                let raw = &mut self.raws[l];
                if strobe {
                    raw.strobe.push(st);
                }
                raw.record_x.push(st[0]);
                raw.record_y.push(st[1]);
            }
        }
    }

    /// Flags every live instance whose next state is non-finite or beyond the divergence
    /// limit (classified as `Trajectory::run` does), freezes what it observed, and parks it:
    /// state zero, no unbalance, so it stays finite while its neighbours go on.
    #[cold]
    #[inline(never)]
    fn fail(&mut self, next: &mut S<L>) {
        for l in 0..L {
            let st: [f64; 4] = std::array::from_fn(|i| next[i][l]);
            let kind = if !st.iter().all(|v| v.is_finite()) {
                FailureKind::NonFinite
            } else if st[0].abs() > DIVERGENCE_LIMIT_M || st[1].abs() > DIVERGENCE_LIMIT_M {
                FailureKind::Diverged
            } else {
                continue;
            };
            if self.alive[l] {
                self.snapshot(l);
                self.raws[l].failure = Some(kind);
                self.alive[l] = false;
            }
            for v in next.iter_mut() {
                v[l] = 0.0;
            }
            self.unbalance[l] = 0.0;
        }
    }
}
