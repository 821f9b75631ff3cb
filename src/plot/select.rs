//! Which slice of a run a figure family shows: the axes held at one value (`--fix AXIS=VALUE`,
//! `[output.figures] fix`), the axis drawn as small multiples (`--facet AXIS`, or chosen per
//! family), the axes on the figure, and the rest pinned at their first value — checked against
//! the values the files hold, and said in every subtitle and file name.

use super::data::{fixed_text, same, swept, Axis, SPEED};
use super::error::PlotError;
use super::style::fmt_file;
use crate::spec::{check_figure_selection, AmplitudeScale, FigureSelection, AUTO_LOG_SPAN, MAX_FACETS};

/// What a figure family puts on its axes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Family {
    /// A map over the first two free swept axes.
    Map,
    /// Curves or diagrams over speed.
    Speed,
}

/// How an axis that is not shown is held.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Pin {
    /// Fixed by the user at this value.
    User(f64),
    /// Pinned at its first (smallest) value of this many.
    First(f64, usize),
    /// A single-valued axis.
    Constant(f64),
}

impl Pin {
    pub fn value(self) -> f64 {
        match self {
            Pin::User(v) | Pin::First(v, _) | Pin::Constant(v) => v,
        }
    }
}

/// The slice one figure family draws.
pub(crate) struct View {
    /// Every axis's distinct values.
    pub values: [Vec<f64>; 4],
    /// The axes on the figure (x, then y for maps).
    pub shown: Vec<Axis>,
    /// The axis of the small multiples.
    pub facet: Option<Axis>,
    /// The other axes and how each is held.
    pub pinned: Vec<(Axis, Pin)>,
}

impl View {
    /// The facet values, or `[None]` without a facet.
    pub fn facet_values(&self) -> Vec<Option<f64>> {
        match self.facet {
            Some(a) => self.values[a.0].iter().map(|v| Some(*v)).collect(),
            None => vec![None],
        }
    }

    /// Whether a point with axis values `p` is in the slice, in facet `fv`.
    pub fn keeps(&self, p: &[f64; 4], fv: Option<f64>) -> bool {
        self.pinned.iter().all(|(a, pin)| same(p[a.0], pin.value()))
            && match (self.facet, fv) {
                (Some(a), Some(v)) => same(p[a.0], v),
                _ => true,
            }
    }

    /// Whether a point is in the slice in any facet.
    pub fn keeps_any(&self, p: &[f64; 4]) -> bool {
        self.pinned.iter().all(|(a, pin)| same(p[a.0], pin.value()))
    }

    /// "fixed: 2δ₀ = 40 µm, m = 500 kg (first of 3 values)", or empty.
    pub fn fixed_text(&self) -> String {
        let parts: Vec<String> = self
            .pinned
            .iter()
            .map(|(a, pin)| match pin {
                Pin::First(v, n) => format!("{} (first of {n} values)", fixed_text(*a, *v)),
                Pin::User(v) | Pin::Constant(v) => fixed_text(*a, *v),
            })
            .collect();
        if parts.is_empty() {
            String::new()
        } else {
            format!("fixed: {}", parts.join(", "))
        }
    }

    /// The subtitle: what the panels are, then what is fixed.
    pub fn subtitle(&self, extra: &[String]) -> String {
        let mut parts: Vec<String> = extra.to_vec();
        if let Some(a) = self.facet {
            parts.push(format!("one panel per value of {}", a.info().sym));
        }
        let f = self.fixed_text();
        if !f.is_empty() {
            parts.push(f);
        }
        parts.join("; ")
    }

    /// File-name suffix: `_by-FACET`, then `_AXIS-VALUE` of each axis the user fixed.
    pub fn suffix(&self) -> String {
        let mut s = String::new();
        if let Some(a) = self.facet {
            s.push_str(&format!("_by-{}", a.info().key));
        }
        for (a, pin) in &self.pinned {
            if let Pin::User(v) = pin {
                s.push_str(&format!("_{}-{}", a.info().key, fmt_file(*v)));
            }
        }
        s
    }

    /// The heading part of a facet value, e.g. "2δ₀ = 20 µm"; empty without a facet.
    pub fn facet_title(&self, fv: Option<f64>) -> String {
        match (self.facet, fv) {
            (Some(a), Some(v)) => fixed_text(a, v),
            _ => String::new(),
        }
    }
}

/// The slice `family` draws from a run with axis values `values`, or `None` when the
/// swept axes left free do not give the family its axes (a map needs two, a speed figure
/// needs speed). An error when the selection does not fit the values.
pub(crate) fn view(sel: &FigureSelection, values: &[Vec<f64>; 4], family: Family) -> Result<Option<View>, PlotError> {
    check_figure_selection(sel, values, "--")?;
    let user: Vec<(Axis, f64)> = sel
        .fix
        .iter()
        .filter_map(|(n, v)| {
            Axis::from_name(n).map(|a| (a, values[a.0].iter().copied().find(|x| same(*x, *v)).unwrap_or(*v)))
        })
        .collect();
    let user_facet = sel.facet.as_deref().and_then(Axis::from_name);
    let free: Vec<Axis> =
        swept(values).into_iter().filter(|a| !user.iter().any(|(u, _)| u == a) && Some(*a) != user_facet).collect();
    let shown: Vec<Axis> = match family {
        Family::Map if free.len() >= 2 => free[..2].to_vec(),
        Family::Speed if free.contains(&SPEED) => vec![SPEED],
        _ => return Ok(None),
    };
    let rest: Vec<Axis> = free.iter().copied().filter(|a| !shown.contains(a)).collect();
    let facet = user_facet.or_else(|| rest.first().copied().filter(|a| (2..=MAX_FACETS).contains(&values[a.0].len())));
    let pinned = Axis::all()
        .into_iter()
        .filter(|a| !shown.contains(a) && Some(*a) != facet && !values[a.0].is_empty())
        .map(|a| {
            let pin = match user.iter().find(|(u, _)| *u == a) {
                Some((_, v)) => Pin::User(*v),
                None if values[a.0].len() > 1 => Pin::First(values[a.0][0], values[a.0].len()),
                None => Pin::Constant(values[a.0][0]),
            };
            (a, pin)
        })
        .collect();
    Ok(Some(View { values: values.clone(), shown, facet, pinned }))
}

/// Whether amplitudes `vals` get a log axis under `scale`: always, never, or (auto) when
/// the largest positive value exceeds the smallest by more than [`AUTO_LOG_SPAN`]×.
pub(crate) fn log_amplitudes(scale: AmplitudeScale, vals: impl Iterator<Item = f64>) -> bool {
    match scale {
        AmplitudeScale::Linear => false,
        AmplitudeScale::Log => true,
        AmplitudeScale::Auto => {
            let (lo, hi) = vals
                .filter(|v| v.is_finite() && *v > 0.0)
                .fold((f64::INFINITY, 0.0f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
            hi > 0.0 && hi / lo > AUTO_LOG_SPAN
        }
    }
}
