//! What a GPU batch hands back per lane: the statistics of x and y, the lane's health, its
//! records and the log growths of its tangent vectors.

/// Statistics of one coordinate over the step-start states of the recording revolutions.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CoordStats {
    pub min_m: f64,
    pub max_m: f64,
    pub sum_m: f64,
    pub count: u64,
}

impl CoordStats {
    /// Mean [m].
    pub fn mean_m(&self) -> f64 {
        self.sum_m / self.count as f64
    }
    /// Half peak-to-peak (max − min)/2 [m].
    pub fn half_peak_to_peak_m(&self) -> f64 {
        0.5 * (self.max_m - self.min_m)
    }
}

/// Lane health.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Health {
    /// The lane froze (non-finite state or |x|, |y| > 1e-2 m); its observables are not valid.
    pub diverged: bool,
    /// The freezing state was non-finite (else: out of bounds).
    pub non_finite: bool,
    /// (revolution counted from the start of the run that froze it, step) of the freeze.
    pub frozen_at: Option<(u64, u32)>,
}

/// What one lane returns from [`GpuBatch::run`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LaneResult {
    /// (x [m], y [m], vx [m/s], vy [m/s]) after the run (last healthy state if diverged).
    pub final_state: [f64; 4],
    pub x: CoordStats,
    pub y: CoordStats,
    /// Largest ball deformation δ > 0 at stage-1 evaluations while recording [m] (0: no contact).
    pub max_deformation_m: f64,
    /// Full state at k = 0 of every recording revolution (m, m/s).
    pub poincare: Vec<[f64; 4]>,
    /// (x, y) [m] at k = j·N/S, j = 0..S, of every recording revolution, revolution-major.
    pub record: Vec<[f64; 2]>,
    pub health: Health,
    /// RK4 step slots the device counted for this lane in this run (checked = (transient+record)·N).
    pub device_steps: u64,
    /// `ln r_jj` of each tangent vector at the end of every recording revolution
    /// (revolution-major, K per revolution; empty when the batch carries none): what
    /// `lyapunov::renormalize` writes on the CPU. The f32 kernel takes the log on the device,
    /// the f64 kernel hands back `r_jj` and the host takes it in f64.
    pub log_growth: Vec<f64>,
}
