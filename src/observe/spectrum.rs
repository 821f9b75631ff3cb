//! One-sided amplitude spectrum of a recorded coordinate, with frequencies in shaft orders.
//!
//! Method (documented contract):
//! - the record is `samples_per_rev · revolutions` samples uniformly spaced over an integer
//!   number of shaft revolutions, so bin `k` is order `k / revolutions` (multiples of ω);
//! - the mean (DC) is removed (two-pass, compensated) and the record is multiplied by a
//!   periodic Hann window `w[n] = ½(1 − cos 2πn/N)`; amplitudes are scaled by the window's
//!   coherent gain, `A = 2|X| / Σw`, so `A cos(Ωt + φ)` shows as `A` (at the Nyquist bin the
//!   factor 2 is dropped); the DC bin is never reported;
//! - [`Spectrum::largest_peak`] takes the largest bin `k ≥ 1`, refines its position with the
//!   Hann two-bin interpolation (Grandke: with `α = |X_{k±1}|/|X_k|` for the larger
//!   neighbour, `δ = ±(2α − 1)/(α + 1)` bins, exact for an isolated tone), then measures the
//!   amplitude by a windowed DFT projection at the refined order;
//! - [`Spectrum::amplitude_at`] is that windowed projection at an arbitrary order (O(N)),
//!   so off-bin tones (e.g. the VC order 3.0789) have no scalloping loss.
//!
//! - [`top_peaks`] reduces a one-sided spectrum to its `k` largest peaks (the rows of
//!   `spectra.csv` under `output.spectra = "peaks"`). A **peak** is a local maximum of the
//!   one-sided amplitude spectrum without DC (bins `1..=N/2`, in order): a maximal run of
//!   consecutive bins of equal amplitude (one bin, or a plateau) whose amplitude is finite,
//!   positive and strictly larger than that of each neighbouring bin of the list (the first
//!   bin has only its right neighbour, DC being excluded; the Nyquist bin only its left). A
//!   plateau counts once, at its lowest-order bin. Peaks are ranked by amplitude, equal
//!   amplitudes by lower order first; the first `k` are returned in ascending order, exactly
//!   as the bins read (a subset of the full rows), fewer than `k` when there are fewer peaks.
//!
//! Accuracy: better than 1 % in amplitude and 1e-3 in order for a tone separated by
//! ≥ 4 bins (4/revolutions orders) from other tones of comparable size, from DC and from
//! Nyquist; the Hann side lobes (−31 dB, falling 18 dB/octave) bound the leakage beyond.
//! Amplitudes carry the unit of the samples (the sweep records metres).

use rustfft::{num_complex::Complex, Fft, FftPlanner};
use serde::Serialize;
use std::{f64::consts::TAU, fmt, sync::Arc};

/// Why a spectrum could not be computed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SpectrumError {
    /// `samples_per_rev < 2`, `revolutions == 0`, or their product overflows.
    BadLayout { samples_per_rev: usize, revolutions: usize },
    /// The signal length is not the analyzer's `samples_per_rev · revolutions`.
    LengthMismatch { expected: usize, got: usize },
    /// The signal contains NaN or ±inf (first offending index).
    NonFinite { index: usize },
}

impl fmt::Display for SpectrumError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BadLayout { samples_per_rev, revolutions } => {
                write!(f, "bad spectrum layout: {samples_per_rev} samples/rev × {revolutions} revolutions")
            }
            Self::LengthMismatch { expected, got } => {
                write!(f, "signal has {got} samples, analyzer expects {expected}")
            }
            Self::NonFinite { index } => write!(f, "non-finite sample at index {index}"),
        }
    }
}

impl std::error::Error for SpectrumError {}

/// A spectral peak: amplitude (unit of the samples) at a frequency in shaft orders (× ω).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Peak {
    /// Amplitude `A` of the component `A cos(order · ωt + φ)`, unit of the samples.
    pub amplitude: f64,
    /// Frequency as a multiple of the shaft speed ω (dimensionless order).
    pub order: f64,
}

/// Samples between exact phases in [`Spectrum::amplitude_at`].
const PHASE_RESYNC: usize = 32;

/// Reusable FFT plan, Hann window and scratch for one record layout
/// (`samples_per_rev · revolutions` samples). Build once per sweep, call
/// [`SpectrumAnalyzer::analyze`] for every record.
pub struct SpectrumAnalyzer {
    samples_per_rev: usize,
    revolutions: usize,
    fft: Arc<dyn Fft<f64>>,
    window: Vec<f64>,
    window_sum: f64,
    scratch: Vec<Complex<f64>>,
}

impl fmt::Debug for SpectrumAnalyzer {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("SpectrumAnalyzer")
            .field("samples_per_rev", &self.samples_per_rev)
            .field("revolutions", &self.revolutions)
            .finish_non_exhaustive()
    }
}

impl SpectrumAnalyzer {
    /// Plans a forward FFT for records of `samples_per_rev · revolutions` samples.
    pub fn new(samples_per_rev: usize, revolutions: usize) -> Result<Self, SpectrumError> {
        Self::with_planner(&mut FftPlanner::new(), samples_per_rev, revolutions)
    }

    /// As [`SpectrumAnalyzer::new`], sharing a planner (and its cached twiddles) between
    /// analyzers of several layouts.
    pub fn with_planner(
        planner: &mut FftPlanner<f64>,
        samples_per_rev: usize,
        revolutions: usize,
    ) -> Result<Self, SpectrumError> {
        let bad = SpectrumError::BadLayout { samples_per_rev, revolutions };
        let n =
            samples_per_rev.checked_mul(revolutions).filter(|_| samples_per_rev >= 2 && revolutions >= 1).ok_or(bad)?;
        let fft = planner.plan_fft_forward(n);
        let window: Vec<f64> = (0..n).map(|i| 0.5 * (1.0 - (TAU * i as f64 / n as f64).cos())).collect();
        Ok(Self {
            samples_per_rev,
            revolutions,
            scratch: vec![Complex::default(); fft.get_inplace_scratch_len()],
            window_sum: window.iter().sum(),
            fft,
            window,
        })
    }

    /// Record length `N` this analyzer expects.
    pub fn len(&self) -> usize {
        self.window.len()
    }

    /// Always false (a layout has at least 2 samples); for clippy's `len_without_is_empty`.
    pub fn is_empty(&self) -> bool {
        self.window.is_empty()
    }

    /// Samples per shaft revolution of the expected record.
    pub fn samples_per_rev(&self) -> usize {
        self.samples_per_rev
    }

    /// Whole shaft revolutions covered by the expected record.
    pub fn revolutions(&self) -> usize {
        self.revolutions
    }

    /// Spectrum of one record (f32 or f64 samples, any length unit).
    pub fn analyze<T: Copy + Into<f64>>(&mut self, signal: &[T]) -> Result<Spectrum, SpectrumError> {
        let n = self.len();
        if signal.len() != n {
            return Err(SpectrumError::LengthMismatch { expected: n, got: signal.len() });
        }
        if let Some(index) = signal.iter().position(|&v| !v.into().is_finite()) {
            return Err(SpectrumError::NonFinite { index });
        }
        let mut mean = signal.iter().map(|&v| v.into()).sum::<f64>() / n as f64;
        mean += signal.iter().map(|&v| v.into() - mean).sum::<f64>() / n as f64;
        let scale = signal.iter().map(|&v| v.into().abs()).fold(0.0, f64::max);
        let windowed: Vec<f64> = signal.iter().zip(&self.window).map(|(&v, w)| w * (v.into() - mean)).collect();
        let mut bins: Vec<Complex<f64>> = windowed.iter().map(|&v| Complex::new(v, 0.0)).collect();
        self.fft.process_with_scratch(&mut bins, &mut self.scratch);
        Ok(Spectrum { revolutions: self.revolutions, mean, scale, window_sum: self.window_sum, windowed, bins })
    }
}

/// The Hann-windowed spectrum of one record; see the module docs for the method.
#[derive(Debug, Clone)]
pub struct Spectrum {
    revolutions: usize,
    mean: f64,
    scale: f64,
    window_sum: f64,
    windowed: Vec<f64>,
    bins: Vec<Complex<f64>>,
}

impl Spectrum {
    /// Mean of the record (unit of the samples): the removed DC component.
    pub fn mean(&self) -> f64 {
        self.mean
    }

    /// Bin spacing in shaft orders (`1 / revolutions`).
    pub fn order_resolution(&self) -> f64 {
        1.0 / self.revolutions as f64
    }

    /// Highest order represented (Nyquist), `samples_per_rev / 2`.
    pub fn nyquist_order(&self) -> f64 {
        self.order_of_bin(self.nyquist_bin() as f64)
    }

    fn nyquist_bin(&self) -> usize {
        self.bins.len() / 2
    }

    fn order_of_bin(&self, bin: f64) -> f64 {
        bin / self.revolutions as f64
    }

    fn bin_amplitude(&self, k: usize) -> f64 {
        let n = self.bins.len();
        let factor = if 2 * k == n { 1.0 } else { 2.0 };
        factor * self.bins[k % n].norm() / self.window_sum
    }

    /// The one-sided spectrum without DC: `(order, amplitude)` for bins `1..=N/2`,
    /// orders in multiples of ω, amplitudes in the unit of the samples. On-bin tones show
    /// their exact amplitude; off-bin tones are read with [`Spectrum::amplitude_at`].
    pub fn one_sided(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        (1..=self.nyquist_bin()).map(|k| (self.order_of_bin(k as f64), self.bin_amplitude(k)))
    }

    /// The largest non-DC component, refined off the bin grid (module docs), or `None` if
    /// the record has no non-DC content above rounding (constant signal).
    pub fn largest_peak(&self) -> Option<Peak> {
        let n = self.bins.len();
        let k = (1..=self.nyquist_bin()).max_by(|&a, &b| self.bins[a].norm().total_cmp(&self.bins[b].norm()))?;
        let (peak, left, right) = (self.bins[k].norm(), self.bins[k - 1].norm(), self.bins[(k + 1) % n].norm());
        if self.bin_amplitude(k) <= 1e-12 * self.scale || peak == 0.0 {
            return None;
        }
        let grandke = |alpha: f64| (2.0 * alpha - 1.0) / (alpha + 1.0);
        let delta = if right >= left { grandke(right / peak) } else { -grandke(left / peak) };
        let bin = (k as f64 + delta.clamp(-0.5, 0.5)).clamp(0.5, self.nyquist_bin() as f64);
        let order = self.order_of_bin(bin);
        Some(Peak { amplitude: self.amplitude_at(order)?, order })
    }

    /// Amplitude (unit of the samples) of the component at `order` (multiple of ω), by a
    /// Hann-windowed DFT projection; `None` for an order outside `(0, Nyquist]` or NaN.
    ///
    /// The phase of sample `i` is `2π (bin·i mod n) / n`, taken exactly every
    /// [`PHASE_RESYNC`] samples and advanced by one rotation in between: one `sin_cos` per
    /// block instead of per sample (the motion classifier asks this for dozens of orders per
    /// point, and it was 44 % of the main job's time), with a relative error of order
    /// `PHASE_RESYNC` ulps.
    pub fn amplitude_at(&self, order: f64) -> Option<f64> {
        let n = self.bins.len() as f64;
        let bin = order * self.revolutions as f64;
        if !(bin > 0.0 && bin <= n / 2.0) {
            return None;
        }
        let step = Complex::from_polar(1.0, -TAU * bin / n);
        let mut projection = Complex::new(0.0, 0.0);
        for (b, block) in self.windowed.chunks(PHASE_RESYNC).enumerate() {
            let (s, c) = (TAU * (bin * (b * PHASE_RESYNC) as f64).rem_euclid(n) / n).sin_cos();
            let mut phasor = Complex::new(c, -s);
            for &v in block {
                projection += phasor * v;
                phasor *= step;
            }
        }
        let factor = if 2.0 * bin == n { 1.0 } else { 2.0 };
        Some(factor * projection.norm() / self.window_sum)
    }
}

/// The `k` largest peaks of a one-sided spectrum `bins` (`(order, amplitude)` in ascending
/// order, DC excluded, as [`Spectrum::one_sided`] gives them), in ascending order; the module
/// docs define a peak and the ranking. Amplitudes carry the unit of the bins.
pub fn top_peaks(bins: &[(f64, f64)], k: usize) -> Vec<(f64, f64)> {
    let mut peaks: Vec<(f64, f64)> = Vec::new();
    let mut i = 0;
    while i < bins.len() {
        // The run of equal amplitudes starting at i.
        let a = bins[i].1;
        let mut end = i + 1;
        while end < bins.len() && bins[end].1 == a {
            end += 1;
        }
        let left_lower = i == 0 || bins[i - 1].1 < a;
        let right_lower = end == bins.len() || bins[end].1 < a;
        if a.is_finite() && a > 0.0 && left_lower && right_lower {
            peaks.push(bins[i]);
        }
        i = end;
    }
    // Largest first, equal amplitudes by lower order (a stable sort keeps the ascending order).
    peaks.sort_by(|p, q| q.1.total_cmp(&p.1));
    peaks.truncate(k);
    peaks.sort_by(|p, q| p.0.total_cmp(&q.0));
    peaks
}

#[cfg(test)]
mod tests {
    use super::*;

    const VC: f64 = 3.0789;

    /// `offset + Σ A cos(order · 2π t + φ)` with t in revolutions.
    fn tones(spr: usize, revs: usize, offset: f64, parts: &[(f64, f64, f64)]) -> Vec<f64> {
        (0..spr * revs)
            .map(|i| {
                let t = i as f64 / spr as f64;
                offset + parts.iter().map(|&(a, o, p)| a * (TAU * o * t + p).cos()).sum::<f64>()
            })
            .collect()
    }

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs()
    }

    #[test]
    fn two_tone_peak_and_amplitudes() {
        // 12 µm at 1×, 3 µm at the VC order, on a 40 µm sag (values in µm).
        let mut an = SpectrumAnalyzer::new(64, 20).unwrap();
        let x = tones(64, 20, 40.0, &[(12.0, 1.0, 0.3), (3.0, VC, 1.1)]);
        let s = an.analyze(&x).unwrap();
        let p = s.largest_peak().unwrap();
        assert!(rel(p.amplitude, 12.0) < 1e-3, "{p:?}");
        assert!((p.order - 1.0).abs() < 1e-3, "{p:?}");
        assert!(rel(s.amplitude_at(1.0).unwrap(), 12.0) < 0.01);
        assert!(rel(s.amplitude_at(VC).unwrap(), 3.0) < 0.01);
        // The removed mean is the record's mean (the off-bin tone leaves ~0.01 µm in it).
        let mean = x.iter().sum::<f64>() / x.len() as f64;
        assert!((s.mean() - mean).abs() < 1e-12 && (s.mean() - 40.0).abs() < 0.02);
        // DC excluded: the one-sided spectrum starts at the first non-zero order and no
        // bin reports the 40 µm offset.
        let spec: Vec<_> = s.one_sided().collect();
        assert_eq!(spec.len(), 64 * 20 / 2);
        assert!((spec[0].0 - 0.05).abs() < 1e-12);
        assert!(spec.iter().all(|&(_, a)| a < 12.0 * 1.0001));
        assert!((spec[19].0 - 1.0).abs() < 1e-12 && rel(spec[19].1, 12.0) < 1e-4);
    }

    /// The projection with the phase advanced by rotations between exact ones is the direct
    /// sum with an exact phase per sample, to a few ulps of the record's scale.
    #[test]
    fn amplitude_at_matches_the_projection_with_an_exact_phase_per_sample() {
        let mut an = SpectrumAnalyzer::new(32, 64).unwrap();
        let x = tones(32, 64, 5.0, &[(7.0, 1.0, 0.2), (0.02, VC, 1.3), (1.5, 0.5, 2.0), (0.3, 2.37, 0.1)]);
        let s = an.analyze(&x).unwrap();
        let n = s.bins.len() as f64;
        for order in [1.0, VC, 0.5, 2.37, 1.0 / 3.0, 5.71, 15.9] {
            let bin = order * s.revolutions as f64;
            let direct: Complex<f64> = s
                .windowed
                .iter()
                .enumerate()
                .map(|(i, &v)| {
                    let (sn, c) = (TAU * (bin * i as f64).rem_euclid(n) / n).sin_cos();
                    Complex::new(v * c, -v * sn)
                })
                .sum();
            let want = 2.0 * direct.norm() / s.window_sum;
            let got = s.amplitude_at(order).unwrap();
            assert!((got - want).abs() < 1e-14 * 7.0, "order {order}: {got} vs {want}");
        }
    }

    #[test]
    fn off_bin_tone_is_refined() {
        // The VC tone alone, worst-ish case: few revolutions, plus a small 2× tone.
        for revs in [8, 13, 50] {
            let mut an = SpectrumAnalyzer::new(32, revs).unwrap();
            let x = tones(32, revs, -7.0, &[(3.0, VC, 2.0), (0.2, 2.0, 0.0)]);
            let p = an.analyze(&x).unwrap().largest_peak().unwrap();
            assert!(rel(p.amplitude, 3.0) < 0.01, "revs {revs}: {p:?}");
            assert!((p.order - VC).abs() < 1e-3, "revs {revs}: {p:?}");
        }
        // Sweep the fractional bin offset: amplitude and order stay within spec.
        let mut an = SpectrumAnalyzer::new(16, 10).unwrap();
        for j in 0..=20 {
            let order = 2.0 + j as f64 * 0.005;
            let x: Vec<f32> = tones(16, 10, 0.0, &[(1.0, order, 0.7)]).into_iter().map(|v| v as f32).collect();
            let p = an.analyze(&x).unwrap().largest_peak().unwrap();
            assert!(rel(p.amplitude, 1.0) < 0.01 && (p.order - order).abs() < 1e-3, "{p:?}");
        }
    }

    #[test]
    fn bad_inputs_are_errors_not_panics() {
        assert!(SpectrumAnalyzer::new(1, 10).is_err());
        assert!(SpectrumAnalyzer::new(64, 0).is_err());
        assert!(SpectrumAnalyzer::new(usize::MAX, 2).is_err());
        let mut an = SpectrumAnalyzer::new(8, 4).unwrap();
        assert_eq!(an.analyze(&[0.0f64; 31]).unwrap_err(), SpectrumError::LengthMismatch { expected: 32, got: 31 });
        let mut x = vec![1.0f64; 32];
        x[5] = f64::NAN;
        assert_eq!(an.analyze(&x).unwrap_err(), SpectrumError::NonFinite { index: 5 });
        // Constant signal: no peak, zero spectrum, amplitude_at defined.
        let s = an.analyze(&[0.1f64; 32]).unwrap();
        assert_eq!(s.largest_peak(), None);
        assert!(s.amplitude_at(1.0).unwrap() < 1e-15);
        assert_eq!(s.amplitude_at(0.0), None);
        assert_eq!(s.amplitude_at(f64::NAN), None);
        assert_eq!(s.amplitude_at(4.5), None);
        // Nyquist tone (order 4 at 8 samples/rev) shows with its amplitude.
        let s = an.analyze(&tones(8, 4, 0.0, &[(2.0, 4.0, 0.0)])).unwrap();
        let p = s.largest_peak().unwrap();
        assert!(rel(p.amplitude, 2.0) < 1e-9 && p.order == 4.0, "{p:?}");
        // Smallest layout does not panic.
        let mut tiny = SpectrumAnalyzer::new(2, 1).unwrap();
        assert!(tiny.analyze(&[1.0f64, -1.0]).unwrap().largest_peak().is_some());
    }

    /// Every local maximum of `bins` by brute force: a plateau's first bin whose run is
    /// bounded by lower neighbours.
    fn local_maxima(bins: &[(f64, f64)]) -> Vec<(f64, f64)> {
        (0..bins.len())
            .filter(|&i| {
                let a = bins[i].1;
                let start = i == 0 || bins[i - 1].1 != a;
                let mut j = i;
                while j + 1 < bins.len() && bins[j + 1].1 == a {
                    j += 1;
                }
                start && a > 0.0 && (i == 0 || bins[i - 1].1 < a) && (j + 1 == bins.len() || bins[j + 1].1 < a)
            })
            .map(|i| bins[i])
            .collect()
    }

    #[test]
    fn top_peaks_are_the_k_largest_local_maxima_in_ascending_order() {
        // Three tones on bins (20 revolutions: order 1 = bin 20) and leakage around them.
        let mut an = SpectrumAnalyzer::new(32, 20).unwrap();
        let x = tones(32, 20, 5.0, &[(12.0, 1.0, 0.3), (3.0, 2.0, 1.1), (0.5, 0.5, 0.2), (0.01, 7.025, 0.0)]);
        let bins: Vec<(f64, f64)> = an.analyze(&x).unwrap().one_sided().collect();
        let all = local_maxima(&bins);
        assert!(all.len() >= 4, "{all:?}");
        let top = top_peaks(&bins, 3);
        let orders: Vec<f64> = top.iter().map(|p| p.0).collect();
        assert_eq!(orders, vec![0.5, 1.0, 2.0]);
        assert!(rel(top[1].1, 12.0) < 1e-6 && rel(top[2].1, 3.0) < 1e-6 && rel(top[0].1, 0.5) < 1e-6, "{top:?}");
        // Each is a row of the full spectrum, and no local maximum left out is larger.
        assert!(top.iter().all(|p| bins.contains(p)));
        let smallest_kept = top.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
        assert!(all.iter().filter(|p| !top.contains(p)).all(|p| p.1 <= smallest_kept));
        // k beyond the number of peaks returns them all.
        assert_eq!(top_peaks(&bins, 10_000), all);
    }

    #[test]
    fn plateaus_ties_and_edges_are_deterministic() {
        let b = |a: &[f64]| a.iter().enumerate().map(|(i, &a)| ((i + 1) as f64 * 0.25, a)).collect::<Vec<_>>();
        // Edges: the first and the last bin are peaks when above their one neighbour.
        assert_eq!(top_peaks(&b(&[3.0, 1.0, 2.0]), 8), vec![(0.25, 3.0), (0.75, 2.0)]);
        // A plateau counts once, at its first bin; a shoulder (plateau then higher) is none.
        assert_eq!(top_peaks(&b(&[1.0, 4.0, 4.0, 4.0, 1.0, 2.0, 2.0, 5.0]), 8), vec![(0.5, 4.0), (2.0, 5.0)]);
        // Equal peaks: the lower order wins the last place.
        assert_eq!(top_peaks(&b(&[0.0, 2.0, 0.0, 2.0, 0.0, 2.0, 0.0]), 2), vec![(0.5, 2.0), (1.0, 2.0)]);
        // A flat or zero spectrum has no peaks beyond its one plateau; zero has none.
        assert_eq!(top_peaks(&b(&[0.0; 5]), 8), vec![]);
        assert_eq!(top_peaks(&b(&[1.0; 5]), 8), vec![(0.25, 1.0)]);
        assert_eq!(top_peaks(&[], 8), vec![]);
        // A non-finite bin is never a peak.
        assert_eq!(top_peaks(&b(&[1.0, f64::NAN, 1.0]), 8).len(), 0);
    }
}
