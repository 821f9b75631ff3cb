//! What a parsed spec holds: its modes, choices, sections and points, with their defaults and
//! limits, and the check of a figure selection against the axes.

use crate::error::InputError;
use crate::lyapunov::LyapunovMode;
use crate::model::{Bearing, ContactLaw};
use serde::Serialize;
use std::path::PathBuf;

/// How the points of a sweep are started.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Every point from the static equilibrium at its own parameters.
    Independent,
    /// Along speed, each point from the state the previous one ended in.
    Continuation,
    /// No time integration: the branches of regular responses by harmonic balance along speed
    /// (`[harmonic_balance]`, src/hb).
    HarmonicBalance,
}

impl Mode {
    /// The mode as a spec writes it.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Independent => "independent",
            Mode::Continuation => "continuation",
            Mode::HarmonicBalance => "harmonic-balance",
        }
    }
}

/// The `[harmonic_balance]` section: truncation, tolerances and the stability integration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HarmonicBalance {
    /// Highest harmonic of the shaft angle `H1` and of the ball-pass angle `H2`.
    pub harmonics_shaft: u32,
    pub harmonics_vc: u32,
    /// Grid points per torus angle over the Nyquist count `2H + 1`.
    pub oversampling: u32,
    /// Relative residual at which Newton stops.
    pub tolerance: f64,
    /// Newton iterations allowed per solution.
    pub max_newton_iterations: u32,
    /// Revolutions of the variational equations along each torus for its λ1.
    pub stability_revs: u32,
    /// Re-solve some grid-speed points of each branch with `(H1 + 2, H2 + 1)` harmonics and
    /// report the change (`truncation_rel`).
    pub truncation_check: bool,
    /// With the check: raise the truncation by `(2, 1)` and trace again until every checked
    /// point's `truncation_rel` is below this (up to [`crate::hb::MAX_HARMONICS`]); `None`: the
    /// truncation as given.
    pub truncation_tol: Option<f64>,
}

impl Default for HarmonicBalance {
    /// The defaults of docs/model.md §10's truncation study.
    fn default() -> Self {
        HarmonicBalance {
            harmonics_shaft: crate::hb::DEFAULT_HARMONICS.0,
            harmonics_vc: crate::hb::DEFAULT_HARMONICS.1,
            oversampling: 4,
            tolerance: 1e-9,
            max_newton_iterations: 20,
            stability_revs: 256,
            truncation_check: true,
            truncation_tol: None,
        }
    }
}

/// Direction(s) of a continuation along speed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    /// Independent mode (no direction).
    None,
    /// Run-up: increasing speed.
    Up,
    /// Run-down: decreasing speed.
    Down,
}

impl Direction {
    /// Every direction, in the order the tables and figures list them.
    pub const ALL: [Direction; 3] = [Direction::None, Direction::Up, Direction::Down];

    /// The direction named `word` in a table (`none`, `up`, `down`).
    pub fn from_name(word: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|d| d.name() == word)
    }

    /// The word for it in the tables: `none`, `up` or `down`.
    pub const fn name(&self) -> &'static str {
        match self {
            Direction::None => "none",
            Direction::Up => "up",
            Direction::Down => "down",
        }
    }
}

/// The GPU kernel's precision a spec asks for (`precision`; the CPU path is always f64).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PrecisionChoice {
    /// The f32 kernel (the default: every adapter has it).
    F32,
    /// The f64 kernel: an adapter with SHADER_F64, else the CPU under `backend = "auto"`.
    F64,
    /// f64 where the adapter has SHADER_F64 and every law has an f64 kernel, else f32 with a
    /// note (`engine::select`).
    Auto,
}

impl PrecisionChoice {
    /// Every choice, in the order the spec's `precision` key lists them.
    pub const NAMES: [&'static str; 3] = ["f32", "f64", "auto"];
}

/// Which engine integrates the sweep.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum BackendChoice {
    /// A usable GPU adapter if there is one, else the CPU.
    Auto,
    /// WGSL compute shaders; an error if no adapter is usable.
    Gpu,
    /// The f64 CPU reference.
    Cpu,
}

impl BackendChoice {
    /// Every choice, in the order the spec's `backend` key lists them.
    pub const ALL: [BackendChoice; 3] = [BackendChoice::Auto, BackendChoice::Gpu, BackendChoice::Cpu];

    /// The spec's word for it: `auto`, `gpu` or `cpu`.
    pub fn name(&self) -> &'static str {
        match self {
            BackendChoice::Auto => "auto",
            BackendChoice::Gpu => "gpu",
            BackendChoice::Cpu => "cpu",
        }
    }

    /// The choice named `word` (case-insensitive, as the command line takes it).
    pub fn from_name(word: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name().eq_ignore_ascii_case(word))
    }
}

/// Whether the steady state is detected or a fixed transient assumed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SettleMode {
    /// Judge every `settle_window_revs` revolutions (engine::settle), between the minimum and the cap.
    Detect,
    /// Exactly `transient_revs` / `settle_revs` revolutions (in whole windows); never claims `settled`.
    Fixed,
}

/// Default `max_transient_revs`.
pub const DEFAULT_MAX_TRANSIENT_REVS: u32 = 4096;
/// Default `max_lyapunov_revs`: the λ1 window a record may be extended to while λ1 is
/// unresolved (docs/model.md §8).
pub const DEFAULT_MAX_LYAPUNOV_REVS: u32 = 1024;
/// Default `settle_tol`.
pub const DEFAULT_SETTLE_TOL: f64 = 1e-3;

/// Default `settle_window_revs` for `record_revs`: its largest divisor from 16 to 32 (32
/// revolutions judged the settle test best in `benches/settle.rs`: as few failures of the 4×
/// test as 64 and fewer revolutions), else `record_revs` up to 64, else its largest divisor
/// from 16 to 64, else `record_revs`.
pub fn default_window_revs(record_revs: u32) -> u32 {
    let divisor = |hi: u32| (16..=hi).rev().find(|w| record_revs.is_multiple_of(*w));
    divisor(32).or((record_revs <= 64).then_some(record_revs)).or_else(|| divisor(64)).unwrap_or(record_revs)
}

/// Integration settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Integration {
    /// Requested RK4 steps per shaft revolution; raised per point to the stability floor and
    /// rounded up to a multiple of `record_samples_per_rev`.
    pub steps_per_rev: u32,
    /// Fewest revolutions discarded before recording (the first speed of a continuation too).
    pub transient_revs: u32,
    /// Continuation: fewest revolutions to settle after each speed step before recording.
    pub settle_revs: u32,
    /// Most revolutions discarded before recording at any point (settle detection's cap).
    pub max_transient_revs: u32,
    /// Revolutions per settle window; divides `record_revs`.
    pub settle_window_revs: u32,
    /// Settle tolerance, relative to the half peak-to-peak amplitude.
    pub settle_tol: f64,
    /// Detected or fixed transients.
    pub settle: SettleMode,
    /// Lyapunov exponents computed per point.
    pub lyapunov: LyapunovMode,
    /// Revolutions recorded for the observables.
    pub record_revs: u32,
    /// Most revolutions the λ1 estimate spans: the record is extended, for λ1 alone, until
    /// `|λ1| > 3σ` or this many revolutions (detected settling only).
    pub max_lyapunov_revs: u32,
    /// Samples per revolution kept for the spectrum.
    pub record_samples_per_rev: u32,
}

/// What to write besides `points.csv` and `manifest.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Output {
    /// Output directory (relative paths are relative to the working directory).
    pub dir: PathBuf,
    /// Write `poincare.csv`.
    pub poincare: bool,
    /// What `spectra.csv` holds: nothing (no file), every bin, or the largest peaks.
    pub spectra: Spectra,
    /// Draw figures at the end of the run (`figures = false`, or `[output.figures] enabled`).
    pub figures: bool,
    /// Write `table2.csv` and `table2.md`: paper Table 2 (per speed, the largest spectral
    /// amplitude of x and y of each law, the Hertz-vs-cubic errors, the paper's values beside
    /// them; [`crate::table2`]).
    pub table2: bool,
    /// Which slices and scales the figures show (`[output.figures]`).
    pub figure_selection: FigureSelection,
    /// The files the streamed tables are written as (`output.format`).
    pub format: OutputFormat,
}

/// `output.format`: the streamed tables (`points`, `poincare`, `spectra`, `basins`) as CSV,
/// as Parquet, or both; `auto` writes both up to [`AUTO_BOTH_MAX_ROWS`] rows of points and
/// Parquet alone above.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum OutputFormat {
    Csv,
    Parquet,
    Both,
    #[default]
    Auto,
}

/// Rows of `points` up to which `output.format = "auto"` writes CSV beside Parquet: 20 000
/// rows are about 7 MB of `points.csv` and 140 MB of `poincare.csv` (0.35 and 6.8 kB per row),
/// still easy to open in a spreadsheet or grep; above, the CSV set grows past what text is good
/// for and Parquet alone is written.
pub const AUTO_BOTH_MAX_ROWS: usize = 20_000;

/// Which of the two formats a run writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Formats {
    pub csv: bool,
    pub parquet: bool,
}

impl OutputFormat {
    /// The spec's names, in the order of the enum.
    pub const NAMES: [&'static str; 4] = ["csv", "parquet", "both", "auto"];

    pub fn name(self) -> &'static str {
        Self::NAMES[self as usize]
    }

    pub fn from_name(s: &str) -> Option<Self> {
        [Self::Csv, Self::Parquet, Self::Both, Self::Auto].into_iter().find(|f| f.name() == s)
    }

    /// The formats of a run of `rows` rows of points (the whole sweep's, also for a shard, so
    /// that every shard and the merge write the same files).
    pub fn formats(self, rows: usize) -> Formats {
        match self {
            Self::Csv => Formats { csv: true, parquet: false },
            Self::Parquet => Formats { csv: false, parquet: true },
            Self::Both => Formats { csv: true, parquet: true },
            Self::Auto => Formats { csv: rows <= AUTO_BOTH_MAX_ROWS, parquet: true },
        }
    }
}

/// `output.spectra` (with `output.spectra_peaks`): which rows of each point's one-sided
/// spectra of x and y `spectra.csv` holds ([`crate::observe::spectrum::top_peaks`] defines a
/// peak). Serialized as `"off"`, `"full"` or `{"peaks": k}`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Spectra {
    /// No `spectra.csv`.
    Off,
    /// Every bin of the one-sided spectrum (DC excluded): `record_revs · record_samples_per_rev / 2`
    /// rows per point and coordinate.
    Full,
    /// The `k` largest local maxima per point and coordinate (fewer where the spectrum has fewer).
    Peaks(u32),
}

/// Default `output.spectra_peaks`: peaks kept per point and coordinate.
pub const DEFAULT_SPECTRA_PEAKS: u32 = 8;
/// Most `output.spectra_peaks` allowed (beyond it, `"full"` is the compact choice anyway: a
/// 64-revolution record at 32 samples per revolution has at most 512 local maxima).
pub const MAX_SPECTRA_PEAKS: u32 = 1024;

impl Spectra {
    /// The spec spelling of `output.spectra`: `off`, `full` or `peaks`.
    pub fn name(self) -> &'static str {
        match self {
            Spectra::Off => "off",
            Spectra::Full => "full",
            Spectra::Peaks(_) => "peaks",
        }
    }

    /// Whether `spectra.csv` is written.
    pub fn written(self) -> bool {
        self != Spectra::Off
    }

    /// Rows kept per point and coordinate out of `bins` (the one-sided spectrum's length):
    /// `bins` for full spectra, at most `k` for peaks (a local maximum has two lower
    /// neighbours, so at most `⌈bins / 2⌉` of them), 0 when off.
    pub fn rows_per_coord(self, bins: u64) -> u64 {
        match self {
            Spectra::Off => 0,
            Spectra::Full => bins,
            Spectra::Peaks(k) => (k as u64).min(bins.div_ceil(2)),
        }
    }
}

/// `[output.figures]` (and `plot --fix/--facet/--amplitude-scale`): which slices of the run
/// the figures show and how amplitudes are scaled.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct FigureSelection {
    /// Axes held at one value: `(axis column, value)`, e.g. `("clearance_um", 40.0)`; the value
    /// is one of the axis's values.
    pub fix: Vec<(String, f64)>,
    /// The axis drawn as small multiples (one panel per value); `None`: chosen per figure.
    pub facet: Option<String>,
    /// Amplitude axes and colour scales: log when the data span more than
    /// [`AUTO_LOG_SPAN`]× (`auto`), or always `linear` / `log`.
    pub amplitude_scale: AmplitudeScale,
}

/// `[output.figures] amplitude_scale`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum AmplitudeScale {
    /// Log when the data span more than [`AUTO_LOG_SPAN`]×, else linear.
    #[default]
    Auto,
    Linear,
    Log,
}

impl AmplitudeScale {
    /// The spec's and the command line's names, in the order of the enum.
    pub const NAMES: [&'static str; 3] = ["auto", "linear", "log"];

    pub fn name(self) -> &'static str {
        Self::NAMES[self as usize]
    }

    pub fn from_name(s: &str) -> Option<Self> {
        [Self::Auto, Self::Linear, Self::Log].into_iter().find(|a| a.name() == s)
    }
}

/// Ratio of the largest to the smallest positive amplitude above which `amplitude_scale =
/// "auto"` draws a log axis.
pub const AUTO_LOG_SPAN: f64 = 30.0;
/// Most values a facet axis may have (one panel each).
pub const MAX_FACETS: usize = 12;
/// Keys of `[output.figures]`.
pub const FIGURE_KEYS: &[&str] = &["enabled", "fix", "facet", "amplitude_scale"];

/// Checks `sel` against the axes' values (`values[k]` for [`crate::format::AXIS_COLUMNS`]`[k]`):
/// known axis names, a fixed value among its axis's values, a facet axis with 2 to
/// [`MAX_FACETS`] values that is not also fixed. `key` prefixes the keys in errors:
/// `output.figures.` (keys `output.figures.fix.AXIS`, `output.figures.facet`) or `--` (the
/// command line's `--fix AXIS`, `--facet`).
pub fn check_figure_selection(sel: &FigureSelection, values: &[Vec<f64>; 4], key: &str) -> Result<(), InputError> {
    let axes = crate::format::AXIS_COLUMNS;
    let index = |name: &str, k: &str| {
        axes.iter()
            .position(|a| *a == name)
            .ok_or_else(|| InputError::new(k, name, format!("must name an axis: {}", axes.join(", "))))
    };
    let list = |v: &[f64]| v.iter().map(|x| format!("{x}")).collect::<Vec<_>>().join(", ");
    for (i, (name, v)) in sel.fix.iter().enumerate() {
        let k = if key == "--" { format!("--fix {name}") } else { format!("{key}fix.{name}") };
        let a = index(name, &k)?;
        if !values[a].iter().any(|x| (x - v).abs() <= 1e-9 * x.abs().max(v.abs()).max(1e-300)) {
            return Err(InputError::new(k, v, format!("must be one of the values of {name}: {}", list(&values[a]))));
        }
        if sel.fix[..i].iter().any(|(n, _)| n == name) {
            return Err(InputError::new(k, v, "fixes an axis already fixed; give each axis once"));
        }
    }
    if let Some(name) = &sel.facet {
        let k = format!("{key}facet");
        let a = index(name, &k)?;
        let n = values[a].len();
        if sel.fix.iter().any(|(f, _)| f == name) {
            return Err(InputError::new(k, name, "is also fixed; facet an axis that is not fixed"));
        }
        if !(2..=MAX_FACETS).contains(&n) {
            return Err(InputError::new(
                k,
                name,
                format!("must be an axis with 2 to {MAX_FACETS} values (it has {n}); fix it or pick another"),
            ));
        }
    }
    Ok(())
}

/// A validated sweep.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Spec {
    pub name: String,
    pub description: String,
    pub mode: Mode,
    /// Continuation directions run (empty in independent mode).
    pub directions: Vec<Direction>,
    /// Continuation only: refine every detected jump until the speeds on either side of it
    /// are this close, rad/s (src/jumps.rs); `None`: the jumps are known to the speed grid.
    pub jump_tol_rad_s: Option<f64>,
    pub backend: BackendChoice,
    pub precision: PrecisionChoice,
    pub bearing: Bearing,
    pub laws: Vec<NamedLaw>,
    pub damping_n_s_per_m: f64,
    pub gravity_m_s2: f64,
    /// Axis values, in sweep order.
    pub speed_rad_s: Vec<f64>,
    pub clearance_um: Vec<f64>,
    pub eccentricity_um: Vec<f64>,
    pub mass_kg: Vec<f64>,
    /// The initial-condition ensemble (`[initial]`); `None`: every point from its equilibrium.
    pub initial: Option<Initial>,
    pub integration: Integration,
    /// `[harmonic_balance]`, with `mode = "harmonic-balance"` only.
    pub harmonic_balance: Option<HarmonicBalance>,
    pub output: Output,
}

/// A contact law with the coefficients used (for the manifest).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct NamedLaw {
    pub name: &'static str,
    #[serde(skip)]
    pub law: ContactLaw,
    /// Coefficients in SI units, in the order of [`ContactLaw::coefficients`].
    pub coefficients: [f64; 3],
}

impl NamedLaw {
    pub(super) fn new(law: ContactLaw) -> Self {
        let mut coefficients = [0.0; 3];
        for (slot, (_, v)) in coefficients.iter_mut().zip(law.coefficients()) {
            *slot = v;
        }
        NamedLaw { name: law.name(), law, coefficients }
    }
}

/// One rotor instance of the sweep (before the direction is applied): the parameters and
/// the state its integration starts from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    pub law_index: usize,
    pub speed_rad_s: f64,
    pub clearance_um: f64,
    pub eccentricity_um: f64,
    pub mass_kg: f64,
    /// Where the integration starts (`[initial]`; the static equilibrium without it).
    pub start: Start,
}

/// The state a point's integration starts from, at t = 0 (shaft and cage angle 0). Positions
/// are of the journal centre from the bearing centre (x horizontal, y down, as the model's).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum Start {
    /// The static equilibrium under gravity at cage angle 0, at rest (the default start).
    Equilibrium,
    /// A forward synchronous circular whirl of radius `radius_um` around the static
    /// equilibrium, in phase with the unbalance force at t = 0 (which points along +x):
    /// `x = x_eq + r`, `y = y_eq`, `vx = 0`, `vy = r ω`. The shape of the hard-spring upper
    /// branch, on which the orbit is large and lags the unbalance by less than 90°.
    Orbit { radius_um: f64 },
    /// An explicit state: position in µm, velocity in mm/s.
    State { x_um: f64, y_um: f64, vx_mm_s: f64, vy_mm_s: f64 },
    /// Cell `(ix, iy)` of the basin grid: at rest at (`x_um`, `y_um`).
    Grid { x_um: f64, y_um: f64, ix: u32, iy: u32 },
    /// On the point's harmonic-balance torus at t = 0 (docs/model.md §10): the one Newton finds
    /// from the static equilibrium at rest (in a hysteresis band the small-amplitude branch),
    /// else the one reached along speed from a lower speed; the static equilibrium where neither
    /// converges.
    Torus,
}

impl Start {
    /// The label of `points.csv`'s `initial_state`: `equilibrium`, `orbit`, or the position
    /// (and, for an explicit state, the velocity) as `x0=12.5;y0=-3` in µm (and mm/s).
    pub fn label(&self) -> String {
        match self {
            Start::Equilibrium => "equilibrium".into(),
            Start::Orbit { .. } => "orbit".into(),
            Start::Torus => "hb".into(),
            Start::State { x_um, y_um, vx_mm_s, vy_mm_s } => {
                format!("x0={x_um};y0={y_um};vx0={vx_mm_s};vy0={vy_mm_s}")
            }
            Start::Grid { x_um, y_um, .. } => format!("x0={x_um};y0={y_um}"),
        }
    }
}

/// Default `initial.attractor_tol`.
pub const DEFAULT_ATTRACTOR_TOL: f64 = 1e-2;

/// The `[initial]` section: an ensemble of starts integrated at every parameter point
/// (independent mode only), and the tolerance that tells their attractors apart.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Initial {
    /// Named starts, in the order written: `equilibrium`, `orbit`, `hb`.
    pub states: Vec<String>,
    /// Radius of the `orbit` start, µm.
    pub orbit_radius_um: Option<f64>,
    /// Explicit starts: positions in µm, velocities in mm/s (equal lengths).
    pub x0_um: Vec<f64>,
    pub y0_um: Vec<f64>,
    pub vx0_mm_s: Vec<f64>,
    pub vy0_mm_s: Vec<f64>,
    /// The basin grid's x0 and y0 values, µm (both empty: no grid).
    pub basin_x0_um: Vec<f64>,
    pub basin_y0_um: Vec<f64>,
    /// Relative tolerance under which two settled points share an attractor.
    pub attractor_tol: f64,
    /// Every start of the ensemble, in order: named, explicit, then the grid (y0 outer, x0 inner).
    #[serde(skip)]
    pub starts: Vec<Start>,
}

impl Initial {
    /// The ensemble of the keys above, in order: named, explicit, then the grid (x0 fastest).
    pub(super) fn expand(&mut self) {
        let mut v = Vec::new();
        for n in &self.states {
            v.push(match n.as_str() {
                "orbit" => Start::Orbit { radius_um: self.orbit_radius_um.unwrap_or(0.0) },
                "hb" => Start::Torus,
                _ => Start::Equilibrium,
            });
        }
        for i in 0..self.x0_um.len() {
            v.push(Start::State {
                x_um: self.x0_um[i],
                y_um: self.y0_um[i],
                vx_mm_s: self.vx0_mm_s[i],
                vy_mm_s: self.vy0_mm_s[i],
            });
        }
        for (iy, &y_um) in self.basin_y0_um.iter().enumerate() {
            for (ix, &x_um) in self.basin_x0_um.iter().enumerate() {
                v.push(Start::Grid { x_um, y_um, ix: ix as u32, iy: iy as u32 });
            }
        }
        self.starts = v;
    }
}

/// Largest number of points a spec may expand to (a guard against typos like `steps = 1e9`).
pub const MAX_POINTS: usize = 50_000_000;
/// Most points of one range axis.
pub const MAX_AXIS_STEPS: usize = 10_000_000;

/// Longest `name` accepted.
pub const MAX_NAME_CHARS: usize = 100;
/// Longest `description` accepted, bytes.
pub const MAX_DESCRIPTION_BYTES: usize = 64 << 10;

/// Whether `name` may name a run: 1 to [`MAX_NAME_CHARS`] ASCII letters, digits, `_`, `-` or
/// `.`, not starting with `.`, so that `out/<name>` is one directory inside `out/` and never
/// one of the names a run keeps beside its directory (`.D.lock`, `.D.staging`, `.D.old-PID`).
pub fn is_identifier(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= MAX_NAME_CHARS
        && !name.starts_with('.')
        && name.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'))
}
