//! The vectorised CPU backend: independent f64 lanes integrated `width` instances side by side
//! (structure of arrays), sharing the shaft and cage phases; other lanes go to the scalar path.
//!
//! Every instance in a chunk takes exactly the floating-point operations of the scalar
//! reference ([`crate::integrate::rk4_step`] driven by [`crate::integrate::Trajectory`]), in
//! the same order, so its results are bit-for-bit those of [`CpuBackend`](super::cpu::CpuBackend):
//! Rust never contracts `a * b + c` into an FMA, `sqrt` is correctly rounded, and the phases come
//! from the same helpers. What changes is the layout: one cage sincos per stage and one set of
//! ball directions serve the whole chunk (the cage angle does not depend on the speed), and the
//! per-ball work runs across instances in SIMD registers (AVX-512 or AVX2 when the CPU has them,
//! chosen at run time).
//!
//! **Declared twin** of the right-hand side in `src/model/rhs.rs` (and of `shaders/rotor.wgsl`):
//! a change to the physics there is a change here, held bit-for-bit to it by
//! `simd_is_bit_identical_to_scalar_even_at_sensitive_points` in `tests/simd.rs`.

// Loops run over instance indices on purpose: that is the shape the vectoriser wants.
#![allow(clippy::needless_range_loop)]

use super::cpu::run_lane;
use super::settle::{Fed, Settler};
use super::{Backend, FailureKind, Job, Lane, PlanTotals, Raw, Schedule};
use crate::integrate::{shaft_table, step_size_s, CagePhase, DIVERGENCE_LIMIT_M};
use crate::lyapunov::{initial_tangents, renormalize, LyapunovMode};
use crate::model::rhs::next_ball;
use crate::model::{Coeffs, ContactLaw};
use crate::observe::Extremes;
use crate::spec::Spec;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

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
#[derive(Debug, Clone)]
pub struct CpuSimdBackend {
    width: usize,
    isa: Isa,
    /// The wall time of the waves' phases (shared by clones: [`Backend::phase_seconds`]).
    clock: Arc<WaveClock>,
}

/// Nanoseconds of wall time a wave spent in its chunk kernels and in its settlers.
#[derive(Debug, Default)]
struct WaveClock {
    kernels_ns: AtomicU64,
    settling_ns: AtomicU64,
}

impl WaveClock {
    fn add(counter: &AtomicU64, since: Instant) {
        counter.fetch_add(since.elapsed().as_nanos() as u64, Ordering::Relaxed);
    }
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
        CpuSimdBackend { width: DEFAULT_WIDTH, isa: Isa::best(), clock: Arc::default() }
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

    /// Whether `lane` is integrated in chunks (else on the scalar path).
    pub fn vectorises(lane: &Lane) -> bool {
        lane_fits(lane)
    }

    /// The instruction set the chunks run with.
    pub fn isa(&self) -> Isa {
        self.isa
    }
}

/// Cost model of `check` ([`Backend::estimate`] of this backend): RK4 steps·instances/s per core of the scalar f64 path (continuation
/// and power-law lanes) and of the vectorised path (independent Hertz/cubic points), 8-ball
/// rotor, measured with `sweep-gpu bench` (BENCHMARKS.md compares it with measured runs).
pub const CPU_SCALAR_STEPS_PER_S_PER_CORE: f64 = 7.5e6;
pub const CPU_SIMD_STEPS_PER_S_PER_CORE: f64 = 4.5e7;
/// Host time per point for spectra, labels and CSV rows, s per core (any backend).
pub const SUMMARY_S_PER_POINT_PER_CORE: f64 = 1.1e-4;

/// Cost of an RK4 step carrying the tangent vectors of `mode`, relative to a plain step, on the
/// vectorised CPU path (measured with `sweep-gpu bench`, BENCHMARKS.md).
pub fn lyapunov_cost_factor(mode: LyapunovMode) -> f64 {
    match mode {
        LyapunovMode::Off => 1.0,
        LyapunovMode::Largest => LYAP_LARGEST_COST,
        LyapunovMode::Spectrum => LYAP_SPECTRUM_COST,
    }
}
const LYAP_LARGEST_COST: f64 = 1.5;
const LYAP_SPECTRUM_COST: f64 = 2.3;

/// Estimated CPU wall time of a plan, s, if every point settles at its minimum and if every
/// point runs to the cap: vectorised and scalar lanes at their rates, with no more cores busy
/// than there are lanes of each kind.
pub fn cpu_seconds(t: &PlanTotals, lyapunov: LyapunovMode, cores: usize) -> (f64, f64) {
    let f = lyapunov_cost_factor(lyapunov);
    let time = |steps: u64, n: u64, rate: f64| f * steps as f64 / (rate * (cores as u64).min(n).max(1) as f64);
    let summary = t.rows as f64 * SUMMARY_S_PER_POINT_PER_CORE / cores.max(1) as f64;
    (
        time(t.simd.0, t.simd.2, CPU_SIMD_STEPS_PER_S_PER_CORE)
            + time(t.scalar.0, t.scalar.2, CPU_SCALAR_STEPS_PER_S_PER_CORE)
            + summary,
        time(t.simd.1, t.simd.2, CPU_SIMD_STEPS_PER_S_PER_CORE)
            + time(t.scalar.1, t.scalar.2, CPU_SCALAR_STEPS_PER_S_PER_CORE)
            + summary,
    )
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

/// The chunk key of a job: `None` for a law or bearing the chunks do not handle.
fn chunk_key(job: &Job) -> Option<Key> {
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

/// Whether every job of `lane` fits a chunk (then the lane joins the wave).
fn lane_fits(lane: &Lane) -> bool {
    lane.jobs.iter().all(|j| chunk_key(j).is_some())
}

/// A lane of the wave: its current point (`job`), that point's settler, and the integration
/// state.
struct Live {
    lane: usize,
    job: usize,
    settler: Settler,
    state: [f64; 4],
    tangents: Vec<[f64; 4]>,
}

/// What a chunk hands back per instance after a window: the window (its `final_state` is the
/// state it ended in) and the tangent vectors it ended with.
type Ended = (Raw, Vec<[f64; 4]>);

impl Backend for CpuSimdBackend {
    fn describe(&self) -> String {
        format!(
            "cpu (f64, up to {} instances per chunk, {}, {} threads)",
            self.width,
            self.isa.name(),
            rayon::current_num_threads()
        )
    }

    /// Lanes advance as one wave, window by window, all at the same revolution, so chunks share
    /// their phases whatever speed each lane is at; after each window the lanes still at work
    /// are regrouped into full chunks by their current point's key, so a point that is done
    /// frees its slot at once and a continuation lane moves to its next speed in place. Lanes
    /// with a law the chunks do not handle run on the scalar path beside the wave.
    fn run(&self, lanes: &[Lane], s: &Schedule, progress: &(dyn Fn(u64) + Sync)) -> anyhow::Result<Vec<Vec<Raw>>> {
        let (wave, scalar): (Vec<usize>, Vec<usize>) = (0..lanes.len()).partition(|&i| lane_fits(&lanes[i]));
        let (mut out, scalar_raws) = rayon::join(
            || self.run_wave(lanes, &wave, s, progress),
            || scalar.par_iter().map(|&i| (i, run_lane(&lanes[i], s, progress))).collect::<Vec<_>>(),
        );
        for (i, raws) in scalar_raws {
            out[i] = raws;
        }
        Ok(out)
    }

    fn phase_seconds(&self) -> Vec<(&'static str, f64)> {
        let s = |c: &AtomicU64| c.load(Ordering::Relaxed) as f64 * 1e-9;
        vec![("kernels", s(&self.clock.kernels_ns)), ("settling", s(&self.clock.settling_ns))]
    }

    /// Wall time from [`cpu_seconds`] on this machine's rayon threads.
    fn estimate(&self, spec: &Spec, totals: &PlanTotals) -> String {
        let cores = rayon::current_num_threads();
        let lyapunov = spec.integration.lyapunov;
        let (lo, hi) = cpu_seconds(totals, lyapunov, cores);
        format!(
            "estimated wall time: cpu {lo:.1}–{hi:.1} s ({} threads; {:.1e} steps/s per thread vectorised, {:.1e} scalar, ×{} for the tangent vectors)",
            cores,
            CPU_SIMD_STEPS_PER_S_PER_CORE,
            CPU_SCALAR_STEPS_PER_S_PER_CORE,
            lyapunov_cost_factor(lyapunov)
        )
    }
}

impl CpuSimdBackend {
    /// The `lanes[idx]`, settled and recorded window by window (see [`Backend::run`]).
    fn run_wave(&self, lanes: &[Lane], idx: &[usize], s: &Schedule, progress: &(dyn Fn(u64) + Sync)) -> Vec<Vec<Raw>> {
        let mut out: Vec<Vec<Raw>> = vec![Vec::new(); lanes.len()];
        let k = s.lyapunov.vectors();
        let mut live: Vec<Live> = idx
            .iter()
            .map(|&lane| {
                let job = &lanes[lane].jobs[0];
                Live {
                    lane,
                    job: 0,
                    settler: Settler::new(job, true, s),
                    state: job.start_state(),
                    tangents: initial_tangents(k, job.point.speed_rad_s),
                }
            })
            .collect();
        let mut rev = 0u64;
        while !live.is_empty() {
            let kernels = Instant::now();
            let revs = live[0].settler.window_revs();
            let mut groups: BTreeMap<Key, Vec<usize>> = BTreeMap::new();
            for (i, p) in live.iter().enumerate() {
                groups.entry(chunk_key(&lanes[p.lane].jobs[p.job]).expect("lane_fits")).or_default().push(i);
            }
            let chunks: Vec<(Kind, usize, Vec<usize>)> = groups
                .into_iter()
                .flat_map(|(key, members)| {
                    members
                        .chunks(self.width)
                        .map(|c| {
                            // A short last chunk runs at the narrowest width that holds it.
                            let w = WIDTHS.into_iter().find(|&w| w >= c.len()).unwrap_or(self.width);
                            (key.0, w.min(self.width), c.to_vec())
                        })
                        .collect::<Vec<_>>()
                })
                .collect();
            let ended: Vec<(usize, Ended)> = chunks
                .par_iter()
                .flat_map_iter(|(kind, width, members)| {
                    let starts: Vec<Start<'_>> = members
                        .iter()
                        .map(|&i| {
                            let p = &live[i];
                            Start {
                                job: &lanes[p.lane].jobs[p.job],
                                state: p.state,
                                tangents: &p.tangents,
                                record: p.settler.recording(),
                            }
                        })
                        .collect();
                    let ended = run_chunk(self.isa, *width, *kind, k, &starts, rev, revs, s.record_samples_per_rev);
                    members.clone().into_iter().zip(ended)
                })
                .collect();
            WaveClock::add(&self.clock.kernels_ns, kernels);
            let settling = Instant::now();
            rev += revs as u64;
            // Each lane's settler judges its window on its own (section residuals, the λ1
            // record, ...), in parallel: serial, this was a quarter of the main job's time.
            let mut windows: Vec<Option<Ended>> = (0..live.len()).map(|_| None).collect();
            for (i, e) in ended {
                windows[i] = Some(e);
            }
            let fed: Vec<Fed> = live
                .par_iter_mut()
                .zip(windows.into_par_iter())
                .map(|(p, w)| {
                    let (window, tangents) = w.expect("every live lane is in a chunk");
                    p.state = window.final_state;
                    p.tangents = tangents;
                    p.settler.feed(window)
                })
                .collect();
            let mut done = vec![false; live.len()];
            for (i, fed) in fed.into_iter().enumerate() {
                let p = &mut live[i];
                if let Fed::Done(raw) = fed {
                    let failed = raw.failure.is_some();
                    out[p.lane].push(*raw);
                    progress(1);
                    p.job += 1;
                    match lanes[p.lane].jobs.get(p.job) {
                        None => done[i] = true,
                        Some(next) => {
                            p.settler = Settler::new(next, false, s);
                            if failed {
                                // Restart from the equilibrium at the next speed, on the wave's clock.
                                p.state = next.start_state();
                                p.tangents = initial_tangents(k, next.point.speed_rad_s);
                            }
                        }
                    }
                }
            }
            let mut i = 0;
            live.retain(|_| {
                i += 1;
                !done[i - 1]
            });
            WaveClock::add(&self.clock.settling_ns, settling);
        }
        out
    }
}

/// Where one instance of a chunk starts a window.
struct Start<'a> {
    job: &'a Job,
    state: [f64; 4],
    tangents: &'a [[f64; 4]],
    /// Keep decimated samples (the window belongs to the record).
    record: bool,
}

#[allow(clippy::too_many_arguments)]
fn run_chunk(
    isa: Isa,
    width: usize,
    kind: Kind,
    tangents: usize,
    starts: &[Start<'_>],
    rev: u64,
    revs: u32,
    samples_per_rev: u32,
) -> Vec<Ended> {
    macro_rules! go {
        ($l:literal, $law:ident) => {
            match tangents {
                0 => dispatch::<$l, $law<$l>, 0>(isa, starts, rev, revs, samples_per_rev),
                1 => dispatch::<$l, $law<$l>, 1>(isa, starts, rev, revs, samples_per_rev),
                _ => dispatch::<$l, $law<$l>, 4>(isa, starts, rev, revs, samples_per_rev),
            }
        };
    }
    match (width, kind) {
        (4, Kind::Hertz) => go!(4, Hertz),
        (4, Kind::Cubic) => go!(4, Cubic),
        (8, Kind::Hertz) => go!(8, Hertz),
        (8, Kind::Cubic) => go!(8, Cubic),
        (16, Kind::Hertz) => go!(16, Hertz),
        (16, Kind::Cubic) => go!(16, Cubic),
        _ => unreachable!("width {width} is checked by with_width"),
    }
}

/// Runs a chunk window with the vector instructions `isa` (which this CPU has). The arithmetic
/// is the same IEEE operations whichever is taken (no FMA is enabled), so the results are too.
fn dispatch<const L: usize, F: LawLanes<L>, const K: usize>(
    isa: Isa,
    starts: &[Start<'_>],
    rev: u64,
    revs: u32,
    samples_per_rev: u32,
) -> Vec<Ended> {
    assert!(isa.available());
    match isa {
        // SAFETY: the CPU has AVX-512F (asserted above).
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => unsafe { chunk_avx512::<L, F, K>(starts, rev, revs, samples_per_rev) },
        // SAFETY: the CPU has AVX2 (asserted above).
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => unsafe { chunk_avx2::<L, F, K>(starts, rev, revs, samples_per_rev) },
        _ => Chunk::<L, F, K>::new(starts, rev, samples_per_rev).run(revs),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn chunk_avx512<const L: usize, F: LawLanes<L>, const K: usize>(
    starts: &[Start<'_>],
    rev: u64,
    revs: u32,
    samples_per_rev: u32,
) -> Vec<Ended> {
    Chunk::<L, F, K>::new(starts, rev, samples_per_rev).run(revs)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn chunk_avx2<const L: usize, F: LawLanes<L>, const K: usize>(
    starts: &[Start<'_>],
    rev: u64,
    revs: u32,
    samples_per_rev: u32,
) -> Vec<Ended> {
    Chunk::<L, F, K>::new(starts, rev, samples_per_rev).run(revs)
}

/// `s + f k` per instance (plain loops in an always-inlined function: closures and
/// `array::from_fn` are not always inlined, which costs the vectorisation).
#[inline(always)]
fn axpy<const L: usize>(s: &S<L>, k: &S<L>, f: &V<L>) -> S<L> {
    let mut a = [[0.0; L]; 4];
    for i in 0..4 {
        for l in 0..L {
            a[i][l] = s[i][l] + f[l] * k[i][l];
        }
    }
    a
}

/// `s + sixth (k1 + 2 k2 + 2 k3 + k4)` per instance, as `rk4_step_tangent` forms it.
#[inline(always)]
fn rk4_combine<const L: usize>(s: &S<L>, sixth: &V<L>, k: [&S<L>; 4]) -> S<L> {
    let mut out = [[0.0; L]; 4];
    for i in 0..4 {
        for l in 0..L {
            out[i][l] = s[i][l] + sixth[l] * (k[0][i][l] + 2.0 * k[1][i][l] + 2.0 * k[2][i][l] + k[3][i][l]);
        }
    }
    out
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
    /// The law's own [`ContactLaw::stiffness`] for instance `l`.
    fn stiffness(&self, l: usize, d: f64) -> f64;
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
    #[inline(always)]
    fn stiffness(&self, l: usize, d: f64) -> f64 {
        ContactLaw::Hertz { cb: self.cb[l] }.stiffness(d)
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
    #[inline(always)]
    fn stiffness(&self, l: usize, d: f64) -> f64 {
        ContactLaw::Cubic { a: self.a[l], b: self.b[l], c: self.c[l] }.stiffness(d)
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

/// `L` instances integrated together for one window, with `K` tangent vectors each, and what
/// is observed of each.
struct Chunk<const L: usize, F, const K: usize> {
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
    speed: V<L>,
    /// `h`, `h/2`, `h/6` as `rk4_step` forms them, s.
    h: V<L>,
    half: V<L>,
    sixth: V<L>,
    state: S<L>,
    /// Tangent vectors: `xi[j]` is vector `j` of every instance.
    xi: [S<L>; K],
    rev: u64,
    /// Instances still integrating (padding never is).
    alive: [bool; L],
    /// Instances whose decimated samples are kept.
    record: [bool; L],
    /// Steps observed, and the running min/max/sum of x and y and max δ over the window.
    count: u64,
    sum: [V<L>; 2],
    min: [V<L>; 2],
    max: [V<L>; 2],
    max_d: V<L>,
    raws: Vec<Raw>,
}

impl<const L: usize, F: LawLanes<L>, const K: usize> Chunk<L, F, K> {
    #[inline(always)]
    fn new(starts: &[Start<'_>], rev: u64, samples_per_rev: u32) -> Self {
        assert!(!starts.is_empty() && starts.len() <= L);
        let at = |l: usize| &starts[l.min(starts.len() - 1)];
        let job = |l: usize| at(l).job;
        let co: [Coeffs<f64>; L] = std::array::from_fn(|l| Coeffs::new(&job(l).system, job(l).point.speed_rad_s));
        let h: V<L> = std::array::from_fn(|l| step_size_s(job(l).point.speed_rad_s, job(l).steps_per_rev));
        let n = starts[0].job.steps_per_rev;
        let raws = starts.iter().map(|_| Raw::window(rev, "cpu-simd")).collect();
        Chunk {
            n_real: starts.len(),
            law: F::gather(&co.map(|c| c.law)),
            n_balls: co[0].n_balls as usize,
            ball_step: co[0].ball_step,
            cage_ratio: starts[0].job.system.bearing.cage_ratio(),
            steps_per_rev: n,
            decimation: n / samples_per_rev,
            shaft: shaft_table(n),
            half_clearance: co.map(|c| c.half_clearance),
            inv_mass: co.map(|c| c.inv_mass),
            damping: co.map(|c| c.damping),
            gravity: co.map(|c| c.gravity),
            unbalance: co.map(|c| c.unbalance),
            speed: std::array::from_fn(|l| job(l).point.speed_rad_s),
            h,
            half: h.map(|h| h * 0.5),
            sixth: h.map(|h| h / 6.0),
            state: std::array::from_fn(|i| std::array::from_fn(|l| at(l).state[i])),
            xi: std::array::from_fn(|j| std::array::from_fn(|i| std::array::from_fn(|l| at(l).tangents[j][i]))),
            rev,
            alive: std::array::from_fn(|l| l < starts.len()),
            record: std::array::from_fn(|l| l < starts.len() && starts[l].record),
            count: 0,
            sum: [[0.0; L]; 2],
            min: [[f64::INFINITY; L]; 2],
            max: [[f64::NEG_INFINITY; L]; 2],
            max_d: [0.0; L],
            raws,
        }
    }

    /// Integrates `revs` revolutions; returns the window (with its end state) and tangents of every
    /// real instance.
    #[inline(always)]
    fn run(mut self, revs: u32) -> Vec<Ended> {
        self.revolutions(revs as u64);
        for l in 0..self.n_real {
            if self.alive[l] {
                self.snapshot(l);
            }
        }
        let xi = self.xi;
        self.raws
            .into_iter()
            .enumerate()
            .map(|(l, raw)| (raw, (0..K).map(|j| std::array::from_fn(|i| xi[j][i][l])).collect()))
            .collect()
    }

    /// The observed statistics and end state of instance `l` into its `Raw`.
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

    /// The derivative of the state and of the tangent vectors, and the stage-1 max δ, of every
    /// instance: the formulas of `Coeffs::derivative_tangent`, per instance. A ball no instance
    /// touches is skipped (the scalar path adds nothing for it either).
    #[inline(always)]
    fn derivative(
        &self,
        st: &S<L>,
        xi: &[S<L>; K],
        balls: &[(f64, f64)],
        shaft: (f64, f64),
    ) -> (S<L>, [S<L>; K], V<L>) {
        let [x, y, vx, vy] = st;
        let mut fx = [0.0; L];
        let mut fy = [0.0; L];
        let mut kk = [[0.0; L]; 3];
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
                if (F::SKIP_UNTOUCHED || K > 0) && !touch {
                    continue;
                }
                // Out of contact: force(0) = +0 and a zero stiffness, and adding ±0 leaves the
                // sums as they are. Two loop bodies: with the stiffness folded into the force
                // loop, LLVM no longer vectorises the plain one (measured: 3× slower).
                if K == 0 {
                    for l in b..b + bw {
                        let dl = if d[l] > 0.0 { d[l] } else { 0.0 };
                        let f = self.law.force(l, dl);
                        fx[l] += f * c;
                        fy[l] += f * s;
                    }
                } else {
                    for l in b..b + bw {
                        let inside = d[l] > 0.0;
                        let dl = if inside { d[l] } else { 0.0 };
                        let f = self.law.force(l, dl);
                        fx[l] += f * c;
                        fy[l] += f * s;
                        let kb = if inside { self.law.stiffness(l, dl) } else { 0.0 };
                        kk[0][l] += kb * c * c;
                        kk[1][l] += kb * c * s;
                        kk[2][l] += kb * s * s;
                    }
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
        let mut dxi = [[[0.0; L]; 4]; K];
        for j in 0..K {
            let [a, b, u, v] = &xi[j];
            for l in 0..L {
                dxi[j][0][l] = u[l];
                dxi[j][1][l] = v[l];
                dxi[j][2][l] = -(self.damping[l] * u[l] + kk[0][l] * a[l] + kk[1][l] * b[l]) * self.inv_mass[l];
                dxi[j][3][l] = -(self.damping[l] * v[l] + kk[1][l] * a[l] + kk[2][l] * b[l]) * self.inv_mass[l];
            }
        }
        ([*vx, *vy, ax, ay], dxi, max_d)
    }

    /// One RK4 step of every instance and its tangents: `rk4_step_tangent`'s formulas, per instance.
    #[inline(always)]
    fn rk4(&self, balls: [&[(f64, f64)]; 3], shaft: [(f64, f64); 3]) -> (S<L>, [S<L>; K], V<L>) {
        let (add, combine) = (axpy::<L>, |s: &S<L>, k1: &S<L>, k2: &S<L>, k3: &S<L>, k4: &S<L>| {
            rk4_combine(s, &self.sixth, [k1, k2, k3, k4])
        });
        let add_k = |s: &[S<L>; K], k: &[S<L>; K], f: &V<L>| -> [S<L>; K] {
            let mut a = [[[0.0; L]; 4]; K];
            for j in 0..K {
                a[j] = axpy(&s[j], &k[j], f);
            }
            a
        };
        let (s, xi) = (&self.state, &self.xi);
        let (k1, t1, max_d) = self.derivative(s, xi, balls[0], shaft[0]);
        let (k2, t2, _) = self.derivative(&add(s, &k1, &self.half), &add_k(xi, &t1, &self.half), balls[1], shaft[1]);
        let (k3, t3, _) = self.derivative(&add(s, &k2, &self.half), &add_k(xi, &t2, &self.half), balls[1], shaft[1]);
        let (k4, t4, _) = self.derivative(&add(s, &k3, &self.h), &add_k(xi, &t3, &self.h), balls[2], shaft[2]);
        let mut xi_out = [[[0.0; L]; 4]; K];
        for j in 0..K {
            xi_out[j] = combine(&xi[j], &t1[j], &t2[j], &t3[j], &t4[j]);
        }
        (combine(s, &k1, &k2, &k3, &k4), xi_out, max_d)
    }

    /// Integrates `revs` revolutions, observing at every step start as the scalar backend's
    /// window does, and renormalising the tangents after every revolution.
    #[inline(always)]
    fn revolutions(&mut self, revs: u64) {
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
                let (mut next, next_xi, max_d) = self
                    .rk4([&start[..nb], &mid[..nb], &end[..nb]], [self.shaft[i], self.shaft[i + 1], self.shaft[i + 2]]);
                self.observe(k, &max_d);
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
                self.xi = next_xi;
                std::mem::swap(&mut start, &mut end);
            }
            if K > 0 {
                self.renormalize();
            }
            self.rev += 1;
        }
    }

    /// [`renormalize`] per live instance, its log growths appended to its window.
    #[cold]
    fn renormalize(&mut self) {
        for l in 0..self.n_real {
            if !self.alive[l] {
                continue;
            }
            let mut v: [[f64; 4]; K] = std::array::from_fn(|j| std::array::from_fn(|i| self.xi[j][i][l]));
            let mut g = [0.0; K];
            renormalize(&mut v, self.speed[l], &mut g);
            for j in 0..K {
                for i in 0..4 {
                    self.xi[j][i][l] = v[j][i];
                }
            }
            self.raws[l].log_growth.extend_from_slice(&g);
        }
    }

    /// What the scalar window's observer records at the start of step `k`.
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
        let sample = k.is_multiple_of(self.decimation);
        if strobe || sample {
            self.sample(strobe, sample);
        }
    }

    fn sample(&mut self, strobe: bool, sample: bool) {
        for l in 0..self.n_real {
            if self.alive[l] {
                let st = [self.state[0][l], self.state[1][l], self.state[2][l], self.state[3][l]];
                let raw = &mut self.raws[l];
                if strobe {
                    raw.strobe.push(st);
                }
                if sample && self.record[l] {
                    raw.record_x.push(st[0]);
                    raw.record_y.push(st[1]);
                }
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
