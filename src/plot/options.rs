//! What every figure is drawn with: the pixel sizes and the options a caller passes
//! ([`PlotOptions`]), with what a run's spectra are ([`RunSpectra`]).

use crate::limits::MemoryLimit;
use crate::model::Bearing;
use crate::spec::{FigureSelection, Spectra};
use std::path::Path;

/// Pixel size of single-panel figures (width, height).
pub const FIGURE_SIZE: (u32, u32) = (1200, 800);
/// Pixel size of the two-panel (x above y) trace figures.
pub const TALL_FIGURE_SIZE: (u32, u32) = (1200, 1000);

/// Options shared by all figures.
#[derive(Debug, Clone, PartialEq)]
pub struct PlotOptions {
    /// The slices drawn (fixed axes, facet axis) and the amplitude scale (default: every
    /// swept axis free, facets chosen per figure, log amplitudes when they span > 30×).
    pub selection: FigureSelection,
    /// `point_id`s whose x–y Poincaré sections and spectra are drawn (empty: the richest
    /// section and the richest spectrum).
    pub points: Vec<String>,
    /// Also write an SVG beside each PNG (default true).
    pub svg: bool,
    /// Upper end of the order axis of spectra (frequency / shaft speed; default 8).
    pub max_order: f64,
    /// Revolutions shown in the trace time-history figure, counted back from the end of
    /// the record (default 5; 0 shows the whole record). The spectrum always uses the
    /// whole record.
    pub trace_revolutions: usize,
    /// What the run's `spectra.csv` holds and its ball-pass order, when the caller has the
    /// spec (`run`, `merge`); `None` (default): read from the directory's `manifest.json`.
    pub run_spectra: Option<RunSpectra>,
    /// The memory drawing may take (`plot --memory-limit`); `None` (default): the memory
    /// available. A table whose drawing would take more is refused ([`super::check_memory`]).
    pub memory_limit: Option<MemoryLimit>,
}

impl Default for PlotOptions {
    fn default() -> Self {
        PlotOptions {
            selection: FigureSelection::default(),
            points: Vec::new(),
            svg: true,
            max_order: 8.0,
            trace_revolutions: 5,
            run_spectra: None,
            memory_limit: None,
        }
    }
}

/// What a run's `spectra.csv` holds and its bearing's ball-pass order: from the spec when the
/// caller has it (`run`, `merge`: [`RunSpectra::of_spec`]), else from the manifest beside the
/// file ([`RunSpectra::of_dir`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunSpectra {
    /// `None`: no readable manifest (told from the data).
    pub kind: Option<Spectra>,
    /// Ball-pass order Nbκ of the run's bearing.
    pub vc_order: f64,
}

impl RunSpectra {
    /// Of the run of `spec`.
    pub fn of_spec(spec: &crate::spec::Spec) -> RunSpectra {
        RunSpectra { kind: Some(spec.output.spectra), vc_order: spec.bearing.vc_order() }
    }

    /// From `dir/manifest.json`'s `spec_toml`, when it is there and parses.
    pub fn of_dir(dir: &Path) -> RunSpectra {
        let spec = crate::bounded::read_text_bounded(
            &dir.join(crate::format::MANIFEST_JSON),
            crate::bounded::MAX_MANIFEST_BYTES,
        )
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|m| m["spec_toml"].as_str().and_then(|s| crate::spec::parse(s, "manifest.json").ok()));
        match spec {
            Some(s) => RunSpectra::of_spec(&s),
            None => RunSpectra { kind: None, vc_order: Bearing::SKF_6312.vc_order() },
        }
    }
}
