//! Trace figures (paper Figs. 6–8): x and y time histories, their FFT amplitude spectra in
//! orders of shaft speed on a log axis with 1×, Nbκ and the subharmonic orders marked, and
//! the x–y orbit with its once-per-revolution section; all laws of `trace.csv` overlaid.

use std::path::Path;

use crate::model::Bearing;
use crate::observe::SpectrumAnalyzer;

use super::curves::law_dash;
use super::data::{distinct, law_name, same, sorted_laws, Coord, TraceRow};
use super::error::PlotError;
use super::options::{PlotOptions, TALL_FIGURE_SIZE};
use super::panel::{Line, Panel, PanelFig, Scatter};
use super::style::{self, fmt_file, fmt_num, law_color, Drawn, Legend, Marker};

/// See [`super::amplitude_spectrum`]: the crate's spectrum analyser over the last whole
/// revolutions (one-sided, Hann window, `A cos` shows as `A`, DC excluded).
pub(crate) fn amplitude_spectrum(samples: &[f64], dt: f64, speed: f64) -> Vec<(f64, f64)> {
    let (m, revs) = window_len(samples.len(), dt, speed);
    if revs == 0 || m % revs != 0 {
        return Vec::new();
    }
    let Ok(mut analyzer) = SpectrumAnalyzer::new(m / revs, revs) else { return Vec::new() };
    match analyzer.analyze(&samples[samples.len() - m..]) {
        Ok(spectrum) => spectrum.one_sided().collect(),
        Err(_) => Vec::new(),
    }
}

/// Number of trailing samples covering the largest whole number of revolutions, and that
/// number of revolutions (0 if the record is shorter than one revolution: then all).
fn window_len(n: usize, dt: f64, speed: f64) -> (usize, usize) {
    if n < 2 || !positive(dt) || !positive(speed) {
        return (n, 0);
    }
    let period = 2.0 * std::f64::consts::PI / speed;
    let revs = ((n as f64 * dt) / period + 1e-6).floor() as usize;
    if revs == 0 {
        return (n, 0);
    }
    let m = ((revs as f64 * period / dt).round() as usize).clamp(2, n);
    (m, revs)
}

/// Min/max decimation to about `buckets` buckets, keeping the envelope.
fn decimate(pts: &[(f64, f64)], buckets: usize) -> Vec<(f64, f64)> {
    if pts.len() <= 2 * buckets {
        return pts.to_vec();
    }
    let per = pts.len().div_ceil(buckets);
    let mut out = Vec::with_capacity(2 * buckets + 2);
    for chunk in pts.chunks(per) {
        let (mut lo, mut hi) = (chunk[0], chunk[0]);
        for p in chunk {
            if p.1 < lo.1 {
                lo = *p;
            }
            if p.1 > hi.1 {
                hi = *p;
            }
        }
        if lo.0 <= hi.0 {
            out.push(lo);
            out.push(hi);
        } else {
            out.push(hi);
            out.push(lo);
        }
    }
    out
}

/// Lower end of a log spectrum axis relative to its largest amplitude (four decades).
pub(crate) const SPECTRUM_DECADES_FLOOR: f64 = 1e-4;

/// Line width for a law when laws are overlaid: the first drawn widest, so that
/// coinciding curves stay visible.
fn width_for(i: usize) -> u32 {
    match i {
        0 => 4,
        1 => 2,
        _ => 1,
    }
}

pub(crate) fn trace_figures(
    rows: &[TraceRow],
    out: &Path,
    opts: &PlotOptions,
    written: &mut Drawn,
) -> Result<(), PlotError> {
    let speeds = distinct(rows.iter().map(|r| r.speed));
    for &speed in &speeds {
        let at: Vec<&TraceRow> = rows.iter().filter(|r| same(r.speed, speed)).collect();
        let laws = sorted_laws(at.iter().map(|r| r.law.as_str()));
        let names: Vec<String> = laws.iter().map(|l| law_name(l)).collect();
        let laws_txt = names.join(" and ");
        let speed_key = format!("{}rad_s", fmt_file(speed));

        let mut time_panels = vec![
            Panel::new("time t [s]", "horizontal displacement x [µm]"),
            Panel::new("time t [s]", "vertical displacement y [µm]"),
        ];
        let mut spec_panels = vec![
            Panel::new("frequency / shaft speed [order]", "x spectral amplitude [µm]"),
            Panel::new("frequency / shaft speed [order]", "y spectral amplitude [µm]"),
        ];
        // The trace command's bearing (trace.csv does not name one): its ball-pass order.
        let vc = Bearing::SKF_6312.vc_order();
        for p in &mut spec_panels {
            p.x_range = Some((0.0, opts.max_order.max(0.5)));
            p.log_y = true;
            p.vlines = spectrum_marks(vc, opts.max_order.max(0.5));
        }
        let mut orbit = Panel::new("horizontal displacement x [µm]", "vertical displacement y [µm] (+y downward)");
        let mut legend_time = vec![Legend::Heading("contact law".into())];
        let mut legend_spec = vec![Legend::Heading("contact law".into())];
        let mut peaks = Vec::new();
        let mut window_note = String::new();
        let t_end = at.iter().map(|r| r.t).fold(f64::NEG_INFINITY, f64::max);
        let t_start = at.iter().map(|r| r.t).fold(f64::INFINITY, f64::min);
        let period = 2.0 * std::f64::consts::PI / speed;
        let shown_revs = opts.trace_revolutions;
        let t_from =
            if shown_revs > 0 && speed > 0.0 { (t_end - shown_revs as f64 * period).max(t_start) } else { t_start };
        let time_note = if t_from > t_start {
            format!("last {shown_revs} revolutions of the record shown ({} to {} s)", fmt_num(t_from), fmt_num(t_end))
        } else {
            "whole record shown".to_string()
        };
        for (li, law) in laws.iter().enumerate() {
            let mut pts: Vec<&TraceRow> = at.iter().copied().filter(|r| &r.law == law).collect();
            pts.sort_by(|a, b| a.t.total_cmp(&b.t));
            let n = pts.len();
            let color = law_color(law);
            let w = width_for(li);
            legend_time.push(Legend::Line(color, w, None, law_name(law)));
            legend_spec.push(Legend::Line(color, w, None, law_name(law)));
            if n < 2 {
                continue;
            }
            let dt = (pts[n - 1].t - pts[0].t) / (n - 1) as f64;
            let (m, revs) = window_len(n, dt, speed);
            if window_note.is_empty() {
                window_note = if revs > 0 {
                    format!("FFT over the last {revs} revolutions ({m} samples, Δt = {} s)", fmt_num(dt))
                } else {
                    format!("FFT over all {m} samples (less than one revolution)")
                };
            }
            for (k, c) in Coord::both().into_iter().enumerate() {
                let get = |r: &TraceRow| c.pick(r.x, r.y);
                let series: Vec<(f64, f64)> =
                    pts.iter().filter(|r| r.t >= t_from - 1e-12 * t_end.abs()).map(|r| (r.t, get(r))).collect();
                time_panels[k].lines.push(Line::solid(decimate(&series, 2500), color, w));
                let samples: Vec<f64> = pts.iter().map(|r| get(r)).collect();
                let spec = amplitude_spectrum(&samples, dt, speed);
                let shown: Vec<(f64, f64)> =
                    spec.iter().copied().filter(|p| p.0 <= opts.max_order.max(0.5) * 1.02).collect();
                if let Some(pk) = spec.iter().copied().max_by(|a, b| a.1.total_cmp(&b.1)) {
                    peaks.push(format!("{} {}: {} µm at {}×", c.key(), law_name(law), fmt_num(pk.1), fmt_num(pk.0)));
                }
                let mut line = Line::solid(shown, color, w);
                line.segments.retain(|s| s.len() >= 2);
                spec_panels[k].lines.push(line);
            }
            // The orbit over the revolutions shown, and one dot per revolution counted back
            // from the end of the record.
            let shown: Vec<&TraceRow> = pts.iter().copied().filter(|r| r.t >= t_from - 1e-12 * t_end.abs()).collect();
            let mut line = Line::solid(shown.iter().map(|r| (r.x, r.y)).collect(), color, w.min(2));
            line.dash = law_dash(law);
            orbit.lines.push(line);
            let mut section = Vec::new();
            if speed > 0.0 && dt > 0.0 {
                let per_rev = (period / dt).round().max(1.0) as usize;
                let mut i = n - 1;
                loop {
                    section.push((pts[i].x, pts[i].y));
                    if i < per_rev || section.len() >= 400 {
                        break;
                    }
                    i -= per_rev;
                }
            }
            orbit.scatter.push(Scatter { points: section, color, radius: 4, filled: true, colors: Vec::new() });
        }
        // Log spectra: four decades below the largest peak, smaller amplitudes drawn at the floor.
        for p in &mut spec_panels {
            let top = p.points().map(|q| q.1).fold(0.0f64, f64::max);
            if top > 0.0 {
                let floor = top * SPECTRUM_DECADES_FLOOR;
                for l in &mut p.lines {
                    for seg in &mut l.segments {
                        for q in seg.iter_mut() {
                            q.1 = q.1.max(floor);
                        }
                    }
                }
                p.y_range = Some((floor, top * 2.0));
            }
        }
        let fixed = format!("ω = {} rad/s", fmt_num(speed));
        let fig = PanelFig {
            title: format!("Displacement response in x and y at {fixed} — {laws_txt}"),
            subtitle: format!("{time_note}; x horizontal, y vertical (positive downward), mean included"),
            panels: time_panels,
            cols: 1,
            legend: legend_time,
            colorbar: None,
            size: TALL_FIGURE_SIZE,
        };
        style::render(&fig, out, &format!("trace-time_{speed_key}"), opts, written)?;
        legend_spec.push(Legend::Heading("marked orders".into()));
        legend_spec.push(Legend::Note(format!("1×: shaft; Nbκ = {}: ball pass", fmt_num(vc))));
        legend_spec.push(Legend::Note("1/2, 1/3, 1/4: subharmonics".into()));
        legend_spec.push(Legend::Heading("largest peak".into()));
        legend_spec.extend(peaks.into_iter().map(Legend::Note));
        let fig = PanelFig {
            title: format!("Amplitude spectra of x and y at {fixed} — {laws_txt}"),
            subtitle: format!("{window_note}; mean removed; A cos(kωt) shows as A"),
            panels: spec_panels,
            cols: 1,
            legend: legend_spec,
            colorbar: None,
            size: TALL_FIGURE_SIZE,
        };
        style::render(&fig, out, &format!("trace-spectrum_{speed_key}"), opts, written)?;
        let mut legend = vec![Legend::Heading("contact law".into())];
        for law in &laws {
            legend.push(Legend::Line(law_color(law), 2, law_dash(law), law_name(law)));
        }
        legend.push(Legend::Marker(Marker::Circle, style::GREY, "once per revolution".into()));
        let fig = PanelFig {
            title: format!("Orbit in the x–y plane at {fixed} — {laws_txt}"),
            subtitle: format!("{time_note}; dots: the position once per revolution (Poincaré section)"),
            panels: vec![orbit],
            cols: 1,
            legend,
            colorbar: None,
            size: super::options::FIGURE_SIZE,
        };
        style::render(&fig, out, &format!("trace-orbit_{speed_key}"), opts, written)?;
    }
    Ok(())
}

/// The orders marked on a spectrum up to `max_order`: 1×, the ball-pass order `vc` (Nbκ) and
/// its double, and the subharmonics 1/2, 1/3, 1/4.
pub(crate) fn spectrum_marks(vc: f64, max_order: f64) -> Vec<(f64, String)> {
    [
        (0.25, "1/4".to_string()),
        (1.0 / 3.0, "1/3".into()),
        (0.5, "1/2".into()),
        (1.0, "1×".into()),
        (vc, "Nbκ".into()),
        (2.0 * vc, "2Nbκ".into()),
    ]
    .into_iter()
    .filter(|(x, _)| *x <= max_order)
    .collect()
}

/// True for a finite number > 0 (false for NaN).
fn positive(v: f64) -> bool {
    v.is_finite() && v > 0.0
}
