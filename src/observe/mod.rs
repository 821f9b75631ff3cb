//! Steady-state observables computed from recorded samples: extremes, spectra in shaft
//! orders, and the motion class from the stroboscopic section, the spectra and λ1.
//!
//! Depends only on `std`, `rustfft` and `serde`. Lengths carry the unit of the samples
//! given (the sweep records metres); frequencies are orders (multiples of the shaft speed ω).

pub mod classify;
pub mod motion;
pub mod poincare;
pub mod spectrum;
pub mod stats;

pub use classify::{Evidence, LabelRule};
pub use motion::{Motion, ParseMotionError};
pub use spectrum::{Peak, Spectrum, SpectrumAnalyzer, SpectrumError};
pub use stats::Extremes;

use serde::Serialize;

/// Steady-state observables of one coordinate; lengths in the unit of the samples.
/// `None` marks a quantity that could not be measured (no finite samples, constant signal,
/// non-finite record).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AxisObservables {
    /// Mean position (the static sag lives here), unit of the samples.
    pub mean: Option<f64>,
    /// Smallest sample, unit of the samples.
    pub min: Option<f64>,
    /// Largest sample, unit of the samples.
    pub max: Option<f64>,
    /// `(max − min)/2`, unit of the samples.
    pub half_peak_to_peak: Option<f64>,
    /// `max |v − mean|` = `max(max − mean, mean − min)`, unit of the samples.
    pub max_deviation_from_mean: Option<f64>,
    /// Largest non-DC spectral peak (amplitude in the unit of the samples, order × ω).
    pub peak: Option<Peak>,
    /// Spectral amplitude at order 1 (synchronous, unbalance), unit of the samples.
    pub amplitude_1x: Option<f64>,
    /// Spectral amplitude at the varying-compliance order, unit of the samples.
    pub amplitude_vc: Option<f64>,
    /// Whether NaN/±inf was seen in the extremes or the record.
    pub non_finite: bool,
}

impl AxisObservables {
    /// Observables from the full-rate `extremes` and the decimated `record` (laid out as
    /// `analyzer` expects); `vc_order` is the varying-compliance order `Nb·κ` (3.0789 for
    /// the SKF 6312). A non-finite record is flagged, not an error; a record of the wrong
    /// length is an error.
    pub fn compute<T: Copy + Into<f64>>(
        extremes: &Extremes,
        record: &[T],
        analyzer: &mut SpectrumAnalyzer,
        vc_order: f64,
    ) -> Result<Self, SpectrumError> {
        Ok(Self::from_spectrum(extremes, analyze_record(analyzer, record)?.as_ref(), vc_order))
    }

    /// Observables from the full-rate `extremes` and the record's spectrum (`None`: the
    /// record was non-finite).
    pub fn from_spectrum(extremes: &Extremes, spectrum: Option<&Spectrum>, vc_order: f64) -> Self {
        Self {
            mean: extremes.mean(),
            min: extremes.min(),
            max: extremes.max(),
            half_peak_to_peak: extremes.half_peak_to_peak(),
            max_deviation_from_mean: extremes.max_deviation_from_mean(),
            peak: spectrum.and_then(Spectrum::largest_peak),
            amplitude_1x: spectrum.and_then(|s| s.amplitude_at(1.0)),
            amplitude_vc: spectrum.and_then(|s| s.amplitude_at(vc_order)),
            non_finite: extremes.saw_non_finite() || spectrum.is_none(),
        }
    }
}

/// The spectrum of `record`, `None` when it is non-finite; a wrong length is an error.
fn analyze_record<T: Copy + Into<f64>>(
    analyzer: &mut SpectrumAnalyzer,
    record: &[T],
) -> Result<Option<Spectrum>, SpectrumError> {
    match analyzer.analyze(record) {
        Ok(s) => Ok(Some(s)),
        Err(SpectrumError::NonFinite { .. }) => Ok(None),
        Err(e) => Err(e),
    }
}

/// Everything measured at one parameter point in steady state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SteadyState {
    /// Horizontal coordinate.
    pub x: AxisObservables,
    /// Vertical coordinate (positive downward).
    pub y: AxisObservables,
    /// Motion class from the section, the spectra and λ1 ([`LabelRule::classify`]).
    pub motion: Motion,
}

impl SteadyState {
    /// Gathers the observables of `x` and `y` (each: full-rate extremes and decimated
    /// record) and classifies the motion with `rule` from the stroboscopic points `strobe`
    /// (one per recorded revolution), the largest Lyapunov exponent `lyap1` (1/s, with its
    /// standard error; `None` when exponents are off), whether the point `settled`, and the
    /// spectra of the two records (forcing order `vc_order`).
    #[allow(clippy::too_many_arguments)] // the evidence of one point, all needed here
    pub fn compute<T: Copy + Into<f64>>(
        analyzer: &mut SpectrumAnalyzer,
        vc_order: f64,
        x: (&Extremes, &[T]),
        y: (&Extremes, &[T]),
        strobe: &[(f64, f64)],
        lyap1: Option<(f64, f64)>,
        settled: bool,
        rule: &LabelRule,
    ) -> Result<Self, SpectrumError> {
        let sx = analyze_record(analyzer, x.1)?;
        let sy = analyze_record(analyzer, y.1)?;
        let evidence = Evidence {
            section: strobe,
            lyap1,
            spectra: [sx.as_ref(), sy.as_ref()],
            settled,
            forcing_orders: &[vc_order],
        };
        Ok(Self {
            x: AxisObservables::from_spectrum(x.0, sx.as_ref(), vc_order),
            y: AxisObservables::from_spectrum(y.0, sy.as_ref(), vc_order),
            motion: rule.classify(&evidence),
        })
    }

    /// Whether either coordinate saw NaN/±inf.
    pub fn non_finite(&self) -> bool {
        self.x.non_finite || self.y.non_finite
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::TAU;

    const VC: f64 = 3.0789;

    #[test]
    fn steady_state_of_two_tone_orbit() {
        // x, y in µm: 12 µm whirl at 1×, 3 µm at VC, y sagged by 25 µm; 200 revolutions,
        // 32 samples/rev full rate, decimated record = last 50 revolutions at 16/rev.
        let (spr, revs) = (32usize, 200usize);
        let at = |t: f64| {
            let (a, b) = ((TAU * t).sin_cos(), (TAU * VC * t + 0.4).sin_cos());
            (12.0 * a.1 + 3.0 * b.1, 25.0 + 12.0 * a.0 + 3.0 * b.0)
        };
        let (mut ex, mut ey) = (Extremes::new(), Extremes::new());
        for i in 0..spr * revs {
            let (x, y) = at(i as f64 / spr as f64);
            ex.push(x);
            ey.push(y);
        }
        let rec: Vec<(f64, f64)> = (0..16 * 50).map(|i| at(150.0 + i as f64 / 16.0)).collect();
        let (xr, yr): (Vec<f64>, Vec<f64>) = rec.into_iter().unzip();
        let strobe: Vec<_> = (0..revs).map(|i| at(i as f64)).collect();
        let mut an = SpectrumAnalyzer::new(16, 50).unwrap();
        let rule = LabelRule::default();
        let ss = SteadyState::compute(&mut an, VC, (&ex, &xr), (&ey, &yr), &strobe, None, true, &rule).unwrap();
        for a in [ss.x, ss.y] {
            let p = a.peak.unwrap();
            assert!((p.amplitude - 12.0).abs() < 0.12 && (p.order - 1.0).abs() < 1e-3);
            assert!((a.amplitude_1x.unwrap() - 12.0).abs() < 0.12);
            assert!((a.amplitude_vc.unwrap() - 3.0).abs() < 0.03);
            // The tones add up to at most 15 µm and come close to it over 200 revolutions.
            let h = a.half_peak_to_peak.unwrap();
            assert!(h <= 15.0 + 1e-9 && h > 14.9, "{h}");
            assert!(!a.non_finite);
        }
        assert!((ss.y.mean.unwrap() - 25.0).abs() < 0.01);
        // The section is one circle traced by the VC phase; no subharmonic in the spectra.
        assert_eq!(ss.motion, Motion::Torus);
        // The exponent and the settling flag reach the classifier.
        let mut motion = |lyap1, settled| {
            SteadyState::compute(&mut an, VC, (&ex, &xr), (&ey, &yr), &strobe, lyap1, settled, &rule).unwrap().motion
        };
        assert_eq!(motion(Some((-5.0, 0.3)), true), Motion::Torus);
        assert_eq!(motion(Some((3.0, 0.2)), true), Motion::Chaotic);
        assert_eq!(motion(Some((3.0, 0.2)), false), Motion::Chaotic);
        assert_eq!(motion(Some((-5.0, 0.3)), false), Motion::Unsettled);
        // A wrong record length is an error; a NaN record is flagged.
        assert!(SteadyState::compute(&mut an, VC, (&ex, &xr[1..]), (&ey, &yr), &strobe, None, true, &rule).is_err());
        let mut bad = xr.clone();
        bad[3] = f64::NAN;
        let ss = SteadyState::compute(&mut an, VC, (&ex, &bad), (&ey, &yr), &strobe[..3], None, true, &rule).unwrap();
        assert!(ss.non_finite() && ss.x.peak.is_none() && ss.y.peak.is_some());
        assert_eq!(ss.motion, Motion::Undetermined);
    }
}
