//! Streaming extremes (min, max, mean) of one recorded coordinate.
//!
//! The GPU reduces only min, max and sum on the device, so every amplitude here is derived
//! from those three numbers plus the sample count. Values carry the unit of the samples
//! (the sweep records shaft-centre displacements in metres).

use serde::Serialize;

/// Streaming min/max/sum accumulator over one coordinate.
///
/// Non-finite values (NaN, ±inf) are counted in [`Extremes::non_finite`] and otherwise
/// ignored, so the finite statistics stay usable while the run is flagged unhealthy.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Extremes {
    /// Number of finite samples accumulated.
    pub count: u64,
    /// Sum of the finite samples (unit of the samples), accumulated in f64.
    pub sum: f64,
    /// Smallest finite sample (unit of the samples); `+inf` while `count == 0`.
    pub min: f64,
    /// Largest finite sample (unit of the samples); `-inf` while `count == 0`.
    pub max: f64,
    /// Number of non-finite samples seen (pushed or reported by [`Extremes::from_parts`]).
    pub non_finite: u64,
}

impl Default for Extremes {
    fn default() -> Self {
        Self { count: 0, sum: 0.0, min: f64::INFINITY, max: f64::NEG_INFINITY, non_finite: 0 }
    }
}

impl Extremes {
    /// An empty accumulator.
    pub fn new() -> Self {
        Self::default()
    }

    /// Rebuilds an accumulator from a device reduction of `count` samples (unit of the
    /// samples for `min`, `max`, `sum`). If any of the three is non-finite the result has
    /// no finite statistics and is flagged with `non_finite = 1`.
    pub fn from_parts(min: f64, max: f64, sum: f64, count: u64) -> Self {
        if count == 0 {
            return Self::default();
        }
        if !(min.is_finite() && max.is_finite() && sum.is_finite()) || min > max {
            return Self { non_finite: 1, ..Self::default() };
        }
        Self { count, sum, min, max, non_finite: 0 }
    }

    /// Adds one sample (unit of the samples).
    pub fn push(&mut self, v: f64) {
        if !v.is_finite() {
            self.non_finite += 1;
            return;
        }
        self.count += 1;
        self.sum += v;
        self.min = self.min.min(v);
        self.max = self.max.max(v);
    }

    /// Combines with another accumulator, as if its samples had been pushed here.
    pub fn merge(&mut self, other: &Self) {
        self.count += other.count;
        self.sum += other.sum;
        self.min = self.min.min(other.min);
        self.max = self.max.max(other.max);
        self.non_finite += other.non_finite;
    }

    /// Whether any non-finite value was seen.
    pub fn saw_non_finite(&self) -> bool {
        self.non_finite > 0
    }

    /// Smallest finite sample (unit of the samples), `None` if there is none.
    pub fn min(&self) -> Option<f64> {
        (self.count > 0).then_some(self.min)
    }

    /// Largest finite sample (unit of the samples), `None` if there is none.
    pub fn max(&self) -> Option<f64> {
        (self.count > 0).then_some(self.max)
    }

    /// Mean of the finite samples (unit of the samples), `None` if there is none.
    pub fn mean(&self) -> Option<f64> {
        (self.count > 0).then(|| self.sum / self.count as f64)
    }

    /// Half peak-to-peak amplitude `(max − min)/2` (unit of the samples).
    pub fn half_peak_to_peak(&self) -> Option<f64> {
        Some((self.max()? - self.min()?) / 2.0)
    }

    /// `max |v − mean|` over the samples (unit of the samples), computed from the
    /// extremes alone as `max(max − mean, mean − min)`: the farthest sample from the mean
    /// is always the min or the max.
    pub fn max_deviation_from_mean(&self) -> Option<f64> {
        let (lo, hi, mean) = (self.min()?, self.max()?, self.mean()?);
        Some((hi - mean).max(mean - lo).max(0.0))
    }
}

impl Extend<f64> for Extremes {
    fn extend<I: IntoIterator<Item = f64>>(&mut self, iter: I) {
        iter.into_iter().for_each(|v| self.push(v));
    }
}

impl FromIterator<f64> for Extremes {
    fn from_iter<I: IntoIterator<Item = f64>>(iter: I) -> Self {
        let mut e = Self::new();
        e.extend(iter);
        e
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn signal(n: usize) -> Vec<f64> {
        (0..n).map(|i| 4.0e-6 + 12.0e-6 * (0.37 * i as f64).sin() + 1.0e-6 * (1.9 * i as f64).cos()).collect()
    }

    #[test]
    fn empty_has_no_statistics() {
        let e = Extremes::new();
        assert_eq!(e.mean(), None);
        assert_eq!(e.half_peak_to_peak(), None);
        assert_eq!(e.max_deviation_from_mean(), None);
        assert!(!e.saw_non_finite());
    }

    #[test]
    fn merge_equals_sequential() {
        let s = signal(1000);
        let whole: Extremes = s.iter().copied().collect();
        let mut a: Extremes = s[..377].iter().copied().collect();
        let b: Extremes = s[377..].iter().copied().collect();
        a.merge(&b);
        assert_eq!(a.count, whole.count);
        assert_eq!(a.min, whole.min);
        assert_eq!(a.max, whole.max);
        assert!((a.sum - whole.sum).abs() <= 1e-12 * whole.sum.abs());
        let mut empty = Extremes::new();
        empty.merge(&whole);
        assert_eq!(empty, whole);
    }

    #[test]
    fn max_deviation_identity_matches_brute_force() {
        let s = signal(1000);
        let e: Extremes = s.iter().copied().collect();
        let mean = s.iter().sum::<f64>() / s.len() as f64;
        let brute = s.iter().map(|v| (v - mean).abs()).fold(0.0, f64::max);
        assert!((e.mean().unwrap() - mean).abs() < 1e-18);
        assert!((e.max_deviation_from_mean().unwrap() - brute).abs() < 1e-18);
        // Skewed signal: the deviation is not the half peak-to-peak.
        let skew: Extremes = [0.0, 0.0, 0.0, 4.0].into_iter().collect();
        assert_eq!(skew.half_peak_to_peak(), Some(2.0));
        assert_eq!(skew.max_deviation_from_mean(), Some(3.0));
    }

    #[test]
    fn half_peak_to_peak_of_single_tone() {
        // 12 µm tone on a 5 µm offset, 64 samples/rev (cos hits ±1 exactly on samples).
        let e: Extremes = (0..64 * 10).map(|i| 5.0 + 12.0 * (std::f64::consts::TAU * i as f64 / 64.0).cos()).collect();
        assert!((e.half_peak_to_peak().unwrap() - 12.0).abs() < 1e-12);
        assert!((e.mean().unwrap() - 5.0).abs() < 1e-12);
    }

    #[test]
    fn non_finite_is_flagged_not_absorbed() {
        let mut e: Extremes = [1.0, f64::NAN, 3.0, f64::INFINITY].into_iter().collect();
        assert_eq!(e.non_finite, 2);
        assert_eq!((e.min(), e.max(), e.mean()), (Some(1.0), Some(3.0), Some(2.0)));
        e.merge(&Extremes::from_parts(f64::NAN, 1.0, 0.0, 5));
        assert_eq!(e.non_finite, 3);
        assert_eq!(e.count, 2);
        let ok = Extremes::from_parts(-1.0, 2.0, 3.0, 6);
        assert_eq!(ok.mean(), Some(0.5));
        assert_eq!(ok.max_deviation_from_mean(), Some(1.5));
    }
}
