//! The sweep spec (TOML): parse, validate with errors that name key, value and range, and
//! expand into the list of rotor instances to integrate. `sweeps/README.md` documents each key.

use crate::error::{non_negative, positive, shown, InputError};
use crate::lyapunov::LyapunovMode;
use crate::model::law::{PAPER_CUBIC, PAPER_HERTZ_CB};
use crate::model::{Bearing, ContactLaw, Rotor, System};
use serde::Serialize;
use std::path::{Path, PathBuf};
use toml::{Table, Value};

/// How the points of a sweep are started.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Every point from the static equilibrium at its own parameters.
    Independent,
    /// Along speed, each point from the state the previous one ended in.
    Continuation,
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
    fn new(law: ContactLaw) -> Self {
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
}

impl Start {
    /// The label of `points.csv`'s `initial_state`: `equilibrium`, `orbit`, or the position
    /// (and, for an explicit state, the velocity) as `x0=12.5;y0=-3` in µm (and mm/s).
    pub fn label(&self) -> String {
        match self {
            Start::Equilibrium => "equilibrium".into(),
            Start::Orbit { .. } => "orbit".into(),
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
    /// Named starts, in the order written: `equilibrium`, `orbit`.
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
    fn expand(&mut self) {
        let mut v = Vec::new();
        for n in &self.states {
            v.push(match n.as_str() {
                "orbit" => Start::Orbit { radius_um: self.orbit_radius_um.unwrap_or(0.0) },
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

impl Spec {
    /// The physical system of `point`.
    pub fn system(&self, p: &Point) -> System {
        System {
            bearing: self.bearing,
            law: self.laws[p.law_index].law,
            rotor: Rotor {
                mass_kg: p.mass_kg,
                damping_n_s_per_m: self.damping_n_s_per_m,
                eccentricity_m: p.eccentricity_um * 1e-6,
                gravity_m_s2: self.gravity_m_s2,
            },
            radial_clearance_m: p.clearance_um * 1e-6,
        }
    }

    /// The starts of the ensemble: `[initial]`'s, or the static equilibrium alone.
    pub fn starts(&self) -> &[Start] {
        match &self.initial {
            Some(i) => &i.starts,
            None => &[Start::Equilibrium],
        }
    }

    /// Continuation lanes: every (law, clearance, eccentricity, mass), speeds in sweep order;
    /// in independent mode each point (and initial state) is its own lane of one speed. Order:
    /// law, mass, eccentricity, clearance, speed, initial state (the ensemble fastest).
    pub fn lanes(&self) -> Vec<Vec<Point>> {
        let mut lanes = Vec::new();
        for law_index in 0..self.laws.len() {
            for &mass_kg in &self.mass_kg {
                for &eccentricity_um in &self.eccentricity_um {
                    for &clearance_um in &self.clearance_um {
                        let lane = self.speed_rad_s.iter().map(|&speed_rad_s| Point {
                            law_index,
                            speed_rad_s,
                            clearance_um,
                            eccentricity_um,
                            mass_kg,
                            start: Start::Equilibrium,
                        });
                        match self.mode {
                            Mode::Continuation => lanes.push(lane.collect()),
                            Mode::Independent => {
                                for p in lane {
                                    lanes.extend(self.starts().iter().map(|&start| vec![Point { start, ..p }]))
                                }
                            }
                        }
                    }
                }
            }
        }
        lanes
    }

    /// The spec as TOML, defaults resolved: parsing it gives this spec back.
    pub fn to_toml(&self) -> String {
        let list = |v: &[f64]| format!("[{}]", v.iter().map(|x| format!("{x:?}")).collect::<Vec<_>>().join(", "));
        let quoted = |v: &[&str]| format!("[{}]", v.iter().map(|x| format!("\"{x}\"")).collect::<Vec<_>>().join(", "));
        let mut t = String::new();
        let mut line = |l: String| {
            t.push_str(&l);
            t.push('\n');
        };
        line(format!("name = {}", toml_string(&self.name)));
        line(format!("description = {}", toml_string(&self.description)));
        line(format!("mode = \"{}\"", if self.mode == Mode::Continuation { "continuation" } else { "independent" }));
        if self.mode == Mode::Continuation {
            let d = match self.directions.as_slice() {
                [Direction::Up] => "up",
                [Direction::Down] => "down",
                _ => "both",
            };
            line(format!("direction = \"{d}\""));
            if let Some(tol) = self.jump_tol_rad_s {
                line(format!("jump_tol_rad_s = {tol:?}"));
            }
        }
        line(format!("backend = \"{}\"", enum_name(&self.backend)));
        line(format!("precision = \"{}\"", enum_name(&self.precision)));
        let b = &self.bearing;
        line("\n[bearing]".into());
        line(format!("n_balls = {}", b.n_balls));
        line(format!("ball_diameter_mm = {:?}", b.ball_diameter_mm));
        line(format!("inner_race_radius_mm = {:?}", b.inner_race_radius_mm));
        line(format!("outer_race_radius_mm = {:?}", b.outer_race_radius_mm));
        line(format!("inner_conformity = {:?}", b.inner_conformity));
        line(format!("outer_conformity = {:?}", b.outer_conformity));
        line(format!("elastic_modulus_gpa = {:?}", b.elastic_modulus_gpa));
        line(format!("poisson_ratio = {:?}", b.poisson_ratio));
        line(format!("contact_pressure_limit_mpa = {:?}", b.contact_pressure_limit_mpa));
        line("\n[laws]".into());
        line(format!("enabled = {}", quoted(&self.laws.iter().map(|l| l.name).collect::<Vec<_>>())));
        for l in &self.laws {
            match l.law {
                ContactLaw::Hertz { cb } => line(format!("hertz_cb_n_per_m1_5 = {cb:?}")),
                ContactLaw::Cubic { a, b, c } => {
                    line(format!("cubic_a_n_per_m3 = {a:?}"));
                    line(format!("cubic_b_n_per_m2 = {b:?}"));
                    line(format!("cubic_c_n_per_m = {c:?}"));
                }
                ContactLaw::Power { k, n } => {
                    line(format!("power_k_n_per_m_pow_n = {k:?}"));
                    line(format!("power_exponent = {n:?}"));
                }
            }
        }
        line("\n[rotor]".into());
        line(format!("damping_n_s_per_m = {:?}", self.damping_n_s_per_m));
        line(format!("gravity_m_s2 = {:?}", self.gravity_m_s2));
        line("\n[axes]".into());
        line(format!("speed_rad_s = {}", list(&self.speed_rad_s)));
        line(format!("clearance_um = {}", list(&self.clearance_um)));
        line(format!("eccentricity_um = {}", list(&self.eccentricity_um)));
        line(format!("mass_kg = {}", list(&self.mass_kg)));
        if let Some(e) = &self.initial {
            line("\n[initial]".into());
            line(format!("states = {}", quoted(&e.states.iter().map(String::as_str).collect::<Vec<_>>())));
            if let Some(r) = e.orbit_radius_um {
                line(format!("orbit_radius_um = {r:?}"));
            }
            if !e.x0_um.is_empty() {
                line(format!("x0_um = {}", list(&e.x0_um)));
                line(format!("y0_um = {}", list(&e.y0_um)));
                line(format!("vx0_mm_s = {}", list(&e.vx0_mm_s)));
                line(format!("vy0_mm_s = {}", list(&e.vy0_mm_s)));
            }
            if !e.basin_x0_um.is_empty() {
                line(format!("basin_x0_um = {}", list(&e.basin_x0_um)));
                line(format!("basin_y0_um = {}", list(&e.basin_y0_um)));
            }
            line(format!("attractor_tol = {:?}", e.attractor_tol));
        }
        let i = &self.integration;
        line("\n[integration]".into());
        line(format!("steps_per_rev = {}", i.steps_per_rev));
        line(format!("transient_revs = {}", i.transient_revs));
        line(format!("settle_revs = {}", i.settle_revs));
        line(format!("record_revs = {}", i.record_revs));
        line(format!("record_samples_per_rev = {}", i.record_samples_per_rev));
        line(format!("max_transient_revs = {}", i.max_transient_revs));
        line(format!("max_lyapunov_revs = {}", i.max_lyapunov_revs));
        line(format!("settle_window_revs = {}", i.settle_window_revs));
        line(format!("settle_tol = {:?}", i.settle_tol));
        line(format!("settle = \"{}\"", enum_name(&i.settle)));
        line(format!("lyapunov = \"{}\"", i.lyapunov.name()));
        let o = &self.output;
        line("\n[output]".into());
        line(format!("dir = {}", toml_string(&o.dir.display().to_string())));
        line(format!("poincare = {}", o.poincare));
        line(format!("spectra = \"{}\"", o.spectra.name()));
        if let Spectra::Peaks(k) = o.spectra {
            line(format!("spectra_peaks = {k}"));
        }
        line(format!("table2 = {}", o.table2));
        line(format!("format = \"{}\"", o.format.name()));
        let f = &o.figure_selection;
        if *f == FigureSelection::default() {
            line(format!("figures = {}", o.figures));
        } else {
            line("\n[output.figures]".into());
            line(format!("enabled = {}", o.figures));
            if !f.fix.is_empty() {
                let items: Vec<String> = f.fix.iter().map(|(k, v)| format!("{k} = {v:?}")).collect();
                line(format!("fix = {{ {} }}", items.join(", ")));
            }
            if let Some(a) = &f.facet {
                line(format!("facet = {}", toml_string(a)));
            }
            line(format!("amplitude_scale = \"{}\"", f.amplitude_scale.name()));
        }
        t
    }

    /// Number of points (all laws and initial states, one direction); saturates at
    /// `usize::MAX` (a parsed spec holds at most [`MAX_POINTS`]).
    pub fn n_points(&self) -> usize {
        [
            self.speed_rad_s.len(),
            self.clearance_um.len(),
            self.eccentricity_um.len(),
            self.mass_kg.len(),
            self.starts().len(),
        ]
        .iter()
        .fold(self.laws.len(), |n, &k| n.saturating_mul(k))
    }
}

/// A spec error: an invalid value, or a TOML syntax error with its line.
#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    /// A value not allowed; `line` is where the key stands in the file (when it does).
    #[error("{path}:{} {source}", line_prefix(*.line))]
    Input { path: String, line: Option<usize>, source: InputError },
    #[error("{path}: unknown key `{key}` (line {line}){hint}")]
    UnknownKey { path: String, key: String, line: usize, hint: String },
    /// A TOML syntax error at `line`, `column` (1-based), with the line shown around it.
    #[error("{path}: malformed TOML at line {line}, column {column}: {message}\n  | {snippet}\n  | {caret}")]
    Syntax { path: String, line: usize, column: usize, message: String, snippet: String, caret: String },
    #[error("cannot read spec {path}: {source}")]
    Io { path: String, source: std::io::Error },
}

/// The top level's value keys (its other keys are the sections of [`SECTIONS`]).
const TOP_VALUE_KEYS: &[&str] = &["name", "description", "mode", "direction", "jump_tol_rad_s", "backend", "precision"];
const BEARING_KEYS: &[&str] = &[
    "preset",
    "n_balls",
    "ball_diameter_mm",
    "inner_race_radius_mm",
    "outer_race_radius_mm",
    "inner_conformity",
    "outer_conformity",
    "elastic_modulus_gpa",
    "poisson_ratio",
    "contact_pressure_limit_mpa",
];
/// The keys of [`BEARING_KEYS`] that give the geometry (all four, or a preset).
const BEARING_GEOMETRY_KEYS: &[&str] = &["n_balls", "ball_diameter_mm", "inner_race_radius_mm", "outer_race_radius_mm"];
/// The keys of [`BEARING_KEYS`] for the contacts, each optional with or without a preset.
const BEARING_CONTACT_KEYS: &[&str] =
    &["inner_conformity", "outer_conformity", "elastic_modulus_gpa", "poisson_ratio", "contact_pressure_limit_mpa"];
const LAW_KEYS: &[&str] = &[
    "enabled",
    "hertz_cb_n_per_m1_5",
    "cubic_a_n_per_m3",
    "cubic_b_n_per_m2",
    "cubic_c_n_per_m",
    "power_k_n_per_m_pow_n",
    "power_exponent",
];
const ROTOR_KEYS: &[&str] = &["damping_n_s_per_m", "gravity_m_s2"];
const AXIS_KEYS: &[&str] = &["speed_rad_s", "clearance_um", "eccentricity_um", "mass_kg"];
/// The keys of an axis range `{ from, to, steps, scale }`.
pub const RANGE_KEYS: &[&str] = &["from", "to", "steps", "scale"];
const INTEGRATION_KEYS: &[&str] = &[
    "steps_per_rev",
    "transient_revs",
    "settle_revs",
    "max_transient_revs",
    "settle_window_revs",
    "settle_tol",
    "settle",
    "lyapunov",
    "record_revs",
    "max_lyapunov_revs",
    "record_samples_per_rev",
];
const OUTPUT_KEYS: &[&str] = &["dir", "poincare", "spectra", "spectra_peaks", "figures", "table2", "format"];
const INITIAL_KEYS: &[&str] = &[
    "states",
    "orbit_radius_um",
    "x0_um",
    "y0_um",
    "vx0_mm_s",
    "vy0_mm_s",
    "basin_x0_um",
    "basin_y0_um",
    "attractor_tol",
];
/// The named starts of `initial.states`.
pub const NAMED_STARTS: &[&str] = &["equilibrium", "orbit"];

/// Every key a spec knows, by section (`""`: the top level's values), for tools that generate
/// or check specs (the fuzzer in `tests/fuzz.rs`).
pub const SECTIONS: &[(&str, &[&str])] = &[
    ("", TOP_VALUE_KEYS),
    ("bearing", BEARING_KEYS),
    ("laws", LAW_KEYS),
    ("rotor", ROTOR_KEYS),
    ("axes", AXIS_KEYS),
    ("initial", INITIAL_KEYS),
    ("integration", INTEGRATION_KEYS),
    ("output", OUTPUT_KEYS),
];

/// Allowed values of `axes.mass_kg`, kg (also `static --mass-kg`).
pub const MASS_KG_RANGE: (f64, f64) = (1e-6, 1e7);
/// Allowed values of `axes.clearance_um`, µm (also `static --clearance-um`).
pub const CLEARANCE_UM_RANGE: (f64, f64) = (0.0, 1e4);
/// Allowed values of `axes.eccentricity_um`, µm (also `trace --eccentricity-um`).
pub const ECCENTRICITY_UM_RANGE: (f64, f64) = (0.0, 1e4);
/// Allowed values of `rotor.gravity_m_s2`, m/s² (also `static --gravity-m-s2`): none to a
/// thousand g, the load a bearing test rig applies at most.
pub const GRAVITY_M_S2_RANGE: (f64, f64) = (0.0, 1e4);

/// Largest number of points a spec may expand to (a guard against typos like `steps = 1e9`).
pub const MAX_POINTS: usize = 50_000_000;
/// Most points of one range axis.
pub const MAX_AXIS_STEPS: usize = 10_000_000;

/// An axis as written: its values, or a range not yet expanded.
enum AxisDef {
    Values(Vec<f64>),
    Range { from: f64, to: f64, steps: usize, log: bool },
}

impl AxisDef {
    fn len(&self) -> usize {
        match self {
            AxisDef::Values(v) => v.len(),
            AxisDef::Range { steps, .. } => *steps,
        }
    }
}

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

/// Reads, parses and validates a spec file.
pub fn load(path: &Path) -> Result<Spec, SpecError> {
    let text = crate::bounded::read_text_bounded(path, crate::bounded::MAX_SPEC_BYTES)
        .map_err(|source| SpecError::Io { path: path.display().to_string(), source })?;
    parse(&text, &path.display().to_string())
}

/// Parses and validates spec text; `path` is used in messages only.
pub fn parse(text: &str, path: &str) -> Result<Spec, SpecError> {
    let table: Table = text.parse().map_err(|e: toml::de::Error| syntax_error(text, path, &e))?;
    let p = Parser { text, path };
    p.spec(&table)
}

/// `" line N:"` for an error at line `N`, nothing when the line is not known.
fn line_prefix(line: Option<usize>) -> String {
    line.map_or(String::new(), |l| format!(" line {l}:"))
}

/// Characters of the offending line shown on either side of a syntax error.
const SNIPPET_CHARS: usize = 60;

/// A syntax error with its line and column, and at most `2 × SNIPPET_CHARS` characters of the
/// line around the column (a spec may hold a very long line).
fn syntax_error(text: &str, path: &str, e: &toml::de::Error) -> SpecError {
    let at = e.span().map_or(text.len(), |s| s.start).min(text.len());
    let at = (0..=at).rev().find(|&i| text.is_char_boundary(i)).unwrap_or(0);
    let line_start = text[..at].rfind('\n').map_or(0, |i| i + 1);
    let line_end = text[at..].find('\n').map_or(text.len(), |i| at + i);
    let line_text = &text[line_start..line_end];
    let column = text[line_start..at].chars().count();
    let first = column.saturating_sub(SNIPPET_CHARS);
    let snippet: String = line_text.chars().skip(first).take(2 * SNIPPET_CHARS).collect();
    let lead = if first > 0 { "…" } else { "" };
    let trail = if line_text.chars().count() > first + 2 * SNIPPET_CHARS { "…" } else { "" };
    SpecError::Syntax {
        path: path.to_string(),
        line: text[..line_start].matches('\n').count() + 1,
        column: column + 1,
        message: crate::error::elide(e.message().trim_end(), 300).replace('\n', "; "),
        snippet: format!("{lead}{snippet}{trail}"),
        caret: format!("{}^", " ".repeat(lead.chars().count() + column - first)),
    }
}

/// The line (1-based) where the key of path `key` (e.g. `["axes", "speed_rad_s", "steps"]`) is
/// written, also inside inline tables and dotted keys; `None` when it is not in the text.
fn key_line<'k>(text: &str, key: impl IntoIterator<Item = &'k str>) -> Option<usize> {
    let doc = toml_edit::ImDocument::parse(text).ok()?;
    let mut item = doc.as_item();
    let mut span = None;
    for part in key {
        let (k, next) = item.as_table_like()?.get_key_value(part)?;
        span = k.span().or_else(|| next.span()).or(span);
        item = next;
    }
    let start = span?.start.min(text.len());
    Some(text.as_bytes()[..start].iter().filter(|&&b| b == b'\n').count() + 1)
}

struct Parser<'a> {
    text: &'a str,
    path: &'a str,
}

impl Parser<'_> {
    fn err(&self, e: InputError) -> SpecError {
        // The key as written: its first word (`axes.mass_kg` of `axes.mass_kg × …`).
        let key = e.key.split([' ', ',']).next().unwrap_or_default();
        SpecError::Input { path: self.path.to_string(), line: key_line(self.text, key.split('.')), source: e }
    }

    fn bad(&self, key: &str, v: impl std::fmt::Display, allowed: impl Into<String>) -> SpecError {
        self.err(InputError::new(key, v, allowed))
    }

    /// Rejects keys not in `allowed`, suggesting the closest one.
    fn check_keys(&self, t: &Table, section: &str, allowed: &[&str]) -> Result<(), SpecError> {
        for key in t.keys() {
            if !allowed.contains(&key.as_str()) {
                let best =
                    allowed.iter().map(|a| (strsim::jaro_winkler(a, key), *a)).max_by(|a, b| a.0.total_cmp(&b.0));
                let hint = match best {
                    Some((score, a)) if score > 0.7 => {
                        format!("; did you mean `{}`?", qualified(section, a))
                    }
                    _ => format!("; allowed keys: {}", allowed.join(", ")),
                };
                let path = section.split('.').filter(|p| !p.is_empty()).chain([key.as_str()]);
                let line = key_line(self.text, path).unwrap_or(0);
                return Err(SpecError::UnknownKey {
                    path: self.path.to_string(),
                    key: qualified(section, key),
                    line,
                    hint,
                });
            }
        }
        Ok(())
    }

    fn section<'t>(&self, t: &'t Table, key: &str, allowed: &[&str]) -> Result<Option<&'t Table>, SpecError> {
        match t.get(key) {
            None => Ok(None),
            Some(Value::Table(s)) => {
                self.check_keys(s, key, allowed)?;
                Ok(Some(s))
            }
            Some(v) => Err(self.bad(key, v, "must be a table ([section])")),
        }
    }

    fn f64_or(&self, t: Option<&Table>, section: &str, key: &str, default: f64) -> Result<f64, SpecError> {
        match t.and_then(|t| t.get(key)) {
            None => Ok(default),
            Some(v) => number(v).ok_or_else(|| self.bad(&qualified(section, key), v, "must be a number")),
        }
    }

    fn u32_or(
        &self,
        t: Option<&Table>,
        section: &str,
        key: &str,
        default: u32,
        min: u32,
        max: u32,
    ) -> Result<u32, SpecError> {
        match t.and_then(|t| t.get(key)) {
            None => Ok(default),
            Some(Value::Integer(i)) if (min as i64..=max as i64).contains(i) => Ok(*i as u32),
            Some(v) => Err(self.bad(&qualified(section, key), v, format!("must be an integer from {min} to {max}"))),
        }
    }

    fn bool_or(&self, t: Option<&Table>, section: &str, key: &str, default: bool) -> Result<bool, SpecError> {
        match t.and_then(|t| t.get(key)) {
            None => Ok(default),
            Some(Value::Boolean(b)) => Ok(*b),
            Some(v) => Err(self.bad(&qualified(section, key), v, "must be true or false")),
        }
    }

    /// `output.spectra` and `output.spectra_peaks`. The booleans of older specs are kept:
    /// `false` is `"off"`, `true` is `"full"` (what they wrote).
    fn spectra(&self, out: Option<&Table>) -> Result<Spectra, SpecError> {
        const ALLOWED: &str =
            "must be \"peaks\", \"full\" or \"off\" (or, as in older specs, true = \"full\", false = \"off\")";
        let mode = match out.and_then(|o| o.get("spectra")) {
            None => "peaks",
            Some(Value::Boolean(true)) => "full",
            Some(Value::Boolean(false)) => "off",
            Some(Value::String(v)) if ["peaks", "full", "off"].contains(&v.as_str()) => v.as_str(),
            Some(v) => return Err(self.bad("output.spectra", v, ALLOWED)),
        };
        let peaks = out.and_then(|o| o.get("spectra_peaks"));
        match (mode, peaks) {
            ("peaks", _) => Ok(Spectra::Peaks(self.u32_or(
                out,
                "output",
                "spectra_peaks",
                DEFAULT_SPECTRA_PEAKS,
                1,
                MAX_SPECTRA_PEAKS,
            )?)),
            (_, Some(v)) => Err(self.bad(
                "output.spectra_peaks",
                v,
                format!("is only used with output.spectra = \"peaks\" (output.spectra is \"{mode}\"); remove it"),
            )),
            ("full", None) => Ok(Spectra::Full),
            _ => Ok(Spectra::Off),
        }
    }

    fn str_or<'t>(&self, t: &'t Table, key: &str, default: &'t str) -> Result<&'t str, SpecError> {
        match t.get(key) {
            None => Ok(default),
            Some(Value::String(s)) => Ok(s),
            Some(v) => Err(self.bad(key, v, "must be a string")),
        }
    }

    fn choice<'t>(&self, t: &'t Table, key: &str, default: &'t str, allowed: &[&str]) -> Result<&'t str, SpecError> {
        let v = self.str_or(t, key, default)?;
        if allowed.contains(&v) {
            Ok(v)
        } else {
            Err(self.bad(key, format!("\"{v}\""), format!("must be one of {}", allowed.join(", "))))
        }
    }

    /// [`Parser::choice`] for a key of an optional section, named `section.key` in errors.
    fn choice_in<'t>(
        &self,
        t: Option<&'t Table>,
        section: &str,
        key: &str,
        default: &'t str,
        allowed: &[&str],
    ) -> Result<&'t str, SpecError> {
        let q = qualified(section, key);
        match t.and_then(|t| t.get(key)) {
            None => Ok(default),
            Some(Value::String(v)) if allowed.contains(&v.as_str()) => Ok(v),
            Some(v) => Err(self.bad(&q, v, format!("must be one of {}", allowed.join(", ")))),
        }
    }

    fn spec(&self, t: &Table) -> Result<Spec, SpecError> {
        let top: Vec<&str> = TOP_VALUE_KEYS.iter().copied().chain(SECTIONS[1..].iter().map(|s| s.0)).collect();
        self.check_keys(t, "", &top)?;
        let name = self.str_or(t, "name", "sweep")?.to_string();
        if !is_identifier(&name) {
            return Err(self.bad(
                "name",
                format!("{name:?}"),
                format!(
                    "must be an identifier of 1 to {MAX_NAME_CHARS} letters, digits, `_`, `-` or `.`, not starting \
                     with `.`: it names the default output directory out/<name>"
                ),
            ));
        }
        let description = self.str_or(t, "description", "")?.to_string();
        if description.len() > MAX_DESCRIPTION_BYTES {
            return Err(self.bad(
                "description",
                format!("({} bytes)", description.len()),
                format!("must be at most {MAX_DESCRIPTION_BYTES} bytes (it is copied into every manifest)"),
            ));
        }
        let mode = match self.choice(t, "mode", "independent", &["independent", "continuation"])? {
            "continuation" => Mode::Continuation,
            _ => Mode::Independent,
        };
        let directions = match (mode, t.get("direction")) {
            (Mode::Independent, None) => vec![Direction::None],
            (Mode::Independent, Some(v)) => {
                return Err(self.bad("direction", v, "is only allowed with mode = \"continuation\""))
            }
            (Mode::Continuation, _) => match self.choice(t, "direction", "both", &["up", "down", "both"])? {
                "up" => vec![Direction::Up],
                "down" => vec![Direction::Down],
                _ => vec![Direction::Up, Direction::Down],
            },
        };
        let jump_tol_rad_s = match (mode, t.get("jump_tol_rad_s")) {
            (_, None) => None,
            (Mode::Independent, Some(v)) => {
                return Err(self.bad("jump_tol_rad_s", v, "is only allowed with mode = \"continuation\""))
            }
            (Mode::Continuation, Some(v)) => match number(v) {
                Some(tol) if tol.is_finite() && tol > 0.0 => Some(tol),
                _ => return Err(self.bad("jump_tol_rad_s", v, "must be a positive number of rad/s")),
            },
        };
        let backend = match self.choice(t, "backend", "auto", &BackendChoice::ALL.map(|c| c.name()))? {
            "gpu" => BackendChoice::Gpu,
            "cpu" => BackendChoice::Cpu,
            _ => BackendChoice::Auto,
        };
        let precision = match self.choice(t, "precision", "f32", &PrecisionChoice::NAMES)? {
            "f64" => PrecisionChoice::F64,
            "auto" => PrecisionChoice::Auto,
            _ => PrecisionChoice::F32,
        };
        let bearing = self.bearing(self.section(t, "bearing", BEARING_KEYS)?)?;
        let laws = self.laws(self.section(t, "laws", LAW_KEYS)?)?;
        let rotor = self.section(t, "rotor", ROTOR_KEYS)?;
        let damping_n_s_per_m = self.f64_or(rotor, "rotor", "damping_n_s_per_m", Rotor::default().damping_n_s_per_m)?;
        non_negative("rotor.damping_n_s_per_m", damping_n_s_per_m).map_err(|e| self.err(e))?;
        let gravity_m_s2 = self.f64_or(rotor, "rotor", "gravity_m_s2", Rotor::default().gravity_m_s2)?;
        let (lo, hi) = GRAVITY_M_S2_RANGE;
        if !(gravity_m_s2.is_finite() && (lo..=hi).contains(&gravity_m_s2)) {
            return Err(self.bad("rotor.gravity_m_s2", shown(gravity_m_s2), format!("must be from {lo} to {hi} m/s²")));
        }

        let axes = self
            .section(t, "axes", AXIS_KEYS)?
            .ok_or_else(|| self.bad("axes", "(missing)", "a table [axes] with at least speed_rad_s is required"))?;
        let speed_rad_s = self.axis(axes, "speed_rad_s", None, 1e-3, 1e5)?;
        let clearance_um = self.axis(axes, "clearance_um", Some(20.0), CLEARANCE_UM_RANGE.0, CLEARANCE_UM_RANGE.1)?;
        let eccentricity_um =
            self.axis(axes, "eccentricity_um", Some(20.0), ECCENTRICITY_UM_RANGE.0, ECCENTRICITY_UM_RANGE.1)?;
        let mass_kg = self.axis(axes, "mass_kg", Some(500.0), MASS_KG_RANGE.0, MASS_KG_RANGE.1)?;
        let initial = self.initial(t, mode)?;
        let n_starts = match &initial {
            None => Some(1),
            Some((i, bx, by)) => {
                bx.len().checked_mul(by.len()).and_then(|g| g.checked_add(i.states.len() + i.x0_um.len()))
            }
        };
        // The grid's size, in checked arithmetic, before any range is expanded.
        let sizes = [laws.len(), speed_rad_s.len(), clearance_um.len(), eccentricity_um.len(), mass_kg.len()];
        let n_points =
            sizes.iter().try_fold(1usize, |n, &k| n.checked_mul(k)).zip(n_starts).and_then(|(n, k)| n.checked_mul(k));
        if n_points.is_none_or(|n| n > MAX_POINTS) {
            let starts = match n_starts {
                Some(1) if initial.is_none() => String::new(),
                Some(k) => format!(" × {k} initial states"),
                None => " × more than 2^64 initial states".to_string(),
            };
            return Err(self.bad(
                "axes",
                format!(
                    "{} laws × {} speeds × {} clearances × {} eccentricities × {} masses{starts} = {}",
                    sizes[0],
                    sizes[1],
                    sizes[2],
                    sizes[3],
                    sizes[4],
                    n_points.map_or("more than 2^64".to_string(), |n| n.to_string())
                ),
                format!("the grid may hold at most {MAX_POINTS} points"),
            ));
        }
        let speed_rad_s = self.axis_values("speed_rad_s", speed_rad_s)?;
        let clearance_um = self.axis_values("clearance_um", clearance_um)?;
        let eccentricity_um = self.axis_values("eccentricity_um", eccentricity_um)?;
        let mass_kg = self.axis_values("mass_kg", mass_kg)?;
        let initial = match initial {
            None => None,
            Some((mut i, bx, by)) => {
                i.basin_x0_um = self.axis_values_in("initial", "basin_x0_um", bx)?;
                i.basin_y0_um = self.axis_values_in("initial", "basin_y0_um", by)?;
                i.expand();
                Some(i)
            }
        };

        let it = self.section(t, "integration", INTEGRATION_KEYS)?;
        let record_samples_per_rev = self.u32_or(it, "integration", "record_samples_per_rev", 32, 8, 1024)?;
        let transient_revs = self.u32_or(it, "integration", "transient_revs", 64, 0, 10_000_000)?;
        let settle_revs = self.u32_or(it, "integration", "settle_revs", 32, 0, 10_000_000)?;
        let record_revs = self.u32_or(it, "integration", "record_revs", 64, 4, 1_000_000)?;
        let floor = transient_revs.max(settle_revs);
        let max_transient_revs = self.u32_or(
            it,
            "integration",
            "max_transient_revs",
            DEFAULT_MAX_TRANSIENT_REVS.max(floor),
            floor,
            10_000_000,
        )?;
        let settle_window_revs =
            self.u32_or(it, "integration", "settle_window_revs", default_window_revs(record_revs), 4, record_revs)?;
        if record_revs % settle_window_revs != 0 {
            return Err(self.bad(
                "integration.settle_window_revs",
                settle_window_revs,
                format!("must divide integration.record_revs = {record_revs} (the record is whole windows)"),
            ));
        }
        let max_lyapunov_revs = self.u32_or(
            it,
            "integration",
            "max_lyapunov_revs",
            DEFAULT_MAX_LYAPUNOV_REVS.max(record_revs),
            record_revs,
            10_000_000,
        )?;
        let settle_tol = self.f64_or(it, "integration", "settle_tol", DEFAULT_SETTLE_TOL)?;
        if !(settle_tol > 0.0 && settle_tol < 1.0) {
            return Err(self.bad("integration.settle_tol", settle_tol, "must be a number in (0, 1)"));
        }
        let settle = match self.choice_in(it, "integration", "settle", "detect", &["detect", "fixed"])? {
            "fixed" => SettleMode::Fixed,
            _ => SettleMode::Detect,
        };
        let lyapunov =
            match self.choice_in(it, "integration", "lyapunov", "largest", &["largest", "spectrum", "off"])? {
                "spectrum" => LyapunovMode::Spectrum,
                "off" => LyapunovMode::Off,
                _ => LyapunovMode::Largest,
            };
        let integration = Integration {
            steps_per_rev: self.u32_or(
                it,
                "integration",
                "steps_per_rev",
                256,
                8,
                crate::integrate::MAX_STEPS_PER_REV,
            )?,
            transient_revs,
            settle_revs,
            max_transient_revs,
            settle_window_revs,
            settle_tol,
            settle,
            lyapunov,
            record_revs,
            max_lyapunov_revs,
            record_samples_per_rev,
        };
        let out = self.section(t, "output", OUTPUT_KEYS)?;
        let dir = match out.and_then(|o| o.get("dir")) {
            None => PathBuf::from("out").join(&name),
            Some(Value::String(s)) if !s.is_empty() => PathBuf::from(s),
            Some(v) => return Err(self.bad("output.dir", v, "must be a non-empty path string")),
        };
        let output = Output {
            dir,
            poincare: self.bool_or(out, "output", "poincare", true)?,
            spectra: self.spectra(out)?,
            table2: self.bool_or(out, "output", "table2", false)?,
            figures: true,
            figure_selection: FigureSelection::default(),
            format: OutputFormat::from_name(self.choice_in(out, "output", "format", "auto", &OutputFormat::NAMES)?)
                .expect("one of the names"),
        };
        let mut output = output;
        match out.and_then(|o| o.get("figures")) {
            None => {}
            Some(Value::Boolean(b)) => output.figures = *b,
            Some(Value::Table(f)) => {
                self.check_keys(f, "output.figures", FIGURE_KEYS)?;
                output.figures = self.bool_or(Some(f), "output.figures", "enabled", true)?;
                let sel = &mut output.figure_selection;
                match f.get("fix") {
                    None => {}
                    Some(Value::Table(fix)) => {
                        for (k, v) in fix {
                            let v = number(v).ok_or_else(|| {
                                self.bad(
                                    &format!("output.figures.fix.{k}"),
                                    v,
                                    "must be a number (a value of the axis)",
                                )
                            })?;
                            sel.fix.push((k.clone(), v));
                        }
                    }
                    Some(v) => {
                        return Err(self.bad(
                            "output.figures.fix",
                            v,
                            "must be a table of axis = value, e.g. { clearance_um = 40 }",
                        ))
                    }
                }
                match f.get("facet") {
                    None => {}
                    Some(Value::String(a)) => sel.facet = Some(a.clone()),
                    Some(v) => return Err(self.bad("output.figures.facet", v, "must be an axis name string")),
                }
                match f.get("amplitude_scale") {
                    None => {}
                    Some(Value::String(a)) => {
                        sel.amplitude_scale = AmplitudeScale::from_name(a).ok_or_else(|| {
                            self.bad(
                                "output.figures.amplitude_scale",
                                format!("\"{a}\""),
                                format!("must be one of {}", AmplitudeScale::NAMES.join(", ")),
                            )
                        })?;
                    }
                    Some(v) => return Err(self.bad("output.figures.amplitude_scale", v, "must be a string")),
                }
                let values = [speed_rad_s.clone(), clearance_um.clone(), eccentricity_um.clone(), mass_kg.clone()];
                check_figure_selection(sel, &values, "output.figures.").map_err(|e| self.err(e))?;
            }
            Some(v) => return Err(self.bad("output.figures", v, "must be true, false or a table ([output.figures])")),
        }
        if output.table2 {
            let names: Vec<&str> = laws.iter().map(|l| l.name).collect();
            let why = if mode != Mode::Independent {
                Some("needs mode = \"independent\" (one row per speed, each from its static equilibrium)")
            } else if initial.is_some() {
                Some("cannot be combined with [initial] (Table 2 has one response per speed and law)")
            } else if !(names.contains(&"hertz") && names.contains(&"cubic")) {
                Some("needs both \"hertz\" and \"cubic\" in laws.enabled (it compares the two)")
            } else {
                None
            };
            if let Some(why) = why {
                return Err(self.bad("output.table2", true, why));
            }
        }
        let spec = Spec {
            name,
            description,
            mode,
            directions,
            jump_tol_rad_s,
            backend,
            precision,
            bearing,
            laws,
            damping_n_s_per_m,
            gravity_m_s2,
            speed_rad_s,
            clearance_um,
            eccentricity_um,
            mass_kg,
            initial,
            integration,
            output,
        };
        Ok(spec)
    }

    /// A list of numbers from `min` to `max` (repeats allowed), for `initial.KEY`.
    fn number_list(&self, t: &Table, key: &str, min: f64, max: f64) -> Result<Option<Vec<f64>>, SpecError> {
        let k = format!("initial.{key}");
        let allowed = format!("must be a non-empty list of numbers from {min} to {max}");
        match t.get(key) {
            None => Ok(None),
            Some(Value::Array(a)) if !a.is_empty() => a
                .iter()
                .map(|v| match number(v) {
                    Some(x) if x.is_finite() && (min..=max).contains(&x) => Ok(x),
                    _ => Err(self.bad(&k, v, allowed.clone())),
                })
                .collect::<Result<Vec<_>, _>>()
                .map(Some),
            Some(v) => Err(self.bad(&k, v, allowed)),
        }
    }

    /// The `[initial]` section (its basin axes not yet expanded), or `None` without one.
    fn initial(&self, t: &Table, mode: Mode) -> Result<Option<(Initial, AxisDef, AxisDef)>, SpecError> {
        let Some(s) = self.section(t, "initial", INITIAL_KEYS)? else { return Ok(None) };
        if mode == Mode::Continuation {
            return Err(self.bad(
                "initial",
                "(a table)",
                "is only allowed with mode = \"independent\": a continuation lane starts from the static \
                 equilibrium and carries its state from speed to speed",
            ));
        }
        let mut states: Vec<String> = Vec::new();
        match s.get("states") {
            None => {}
            Some(Value::Array(a)) => {
                for v in a {
                    match v {
                        Value::String(n) if NAMED_STARTS.contains(&n.as_str()) => {
                            if states.contains(n) {
                                return Err(self.bad(
                                    "initial.states",
                                    format!("\"{n}\""),
                                    "each state may appear once",
                                ));
                            }
                            states.push(n.clone());
                        }
                        v => {
                            return Err(self.bad(
                                "initial.states",
                                v,
                                format!(
                                    "entries must be one of {}",
                                    NAMED_STARTS.iter().map(|n| format!("\"{n}\"")).collect::<Vec<_>>().join(", ")
                                ),
                            ))
                        }
                    }
                }
            }
            Some(v) => {
                return Err(self.bad(
                    "initial.states",
                    v,
                    format!(
                        "must be a list of {}",
                        NAMED_STARTS.iter().map(|n| format!("\"{n}\"")).collect::<Vec<_>>().join(", ")
                    ),
                ))
            }
        }
        let orbit = states.iter().any(|n| n == "orbit");
        let orbit_radius_um = match (s.get("orbit_radius_um"), orbit) {
            (None, false) => None,
            (None, true) => {
                return Err(self.bad(
                    "initial.orbit_radius_um",
                    "(missing)",
                    "is required with \"orbit\" in initial.states: the whirl radius in µm",
                ))
            }
            (Some(v), false) => {
                return Err(self.bad("initial.orbit_radius_um", v, "is only allowed with \"orbit\" in initial.states"))
            }
            (Some(v), true) => match number(v) {
                Some(r) if r > 0.0 && r <= 1e4 => Some(r),
                _ => return Err(self.bad("initial.orbit_radius_um", v, "must be a number in (0, 10000] µm")),
            },
        };
        let x0 = self.number_list(s, "x0_um", -1e4, 1e4)?;
        let y0 = self.number_list(s, "y0_um", -1e4, 1e4)?;
        let vx0 = self.number_list(s, "vx0_mm_s", -1e6, 1e6)?;
        let vy0 = self.number_list(s, "vy0_mm_s", -1e6, 1e6)?;
        let (x0_um, y0_um) = match (x0, y0) {
            (None, None) => (Vec::new(), Vec::new()),
            (Some(x), Some(y)) if x.len() == y.len() => (x, y),
            (Some(x), Some(y)) => {
                return Err(self.bad(
                    "initial.y0_um",
                    format!("{} values", y.len()),
                    format!("must have as many values as initial.x0_um ({})", x.len()),
                ))
            }
            (Some(_), None) => {
                return Err(self.bad("initial.y0_um", "(missing)", "is required with initial.x0_um (as many values)"))
            }
            (None, Some(_)) => {
                return Err(self.bad("initial.x0_um", "(missing)", "is required with initial.y0_um (as many values)"))
            }
        };
        let velocity = |key: &str, v: Option<Vec<f64>>| match v {
            None => Ok(vec![0.0; x0_um.len()]),
            Some(_) if x0_um.is_empty() => {
                Err(self.bad(&format!("initial.{key}"), "(a list)", "is only allowed with initial.x0_um and y0_um"))
            }
            Some(v) if v.len() == x0_um.len() => Ok(v),
            Some(v) => Err(self.bad(
                &format!("initial.{key}"),
                format!("{} values", v.len()),
                format!("must have as many values as initial.x0_um ({})", x0_um.len()),
            )),
        };
        let vx0_mm_s = velocity("vx0_mm_s", vx0)?;
        let vy0_mm_s = velocity("vy0_mm_s", vy0)?;
        let (bx, by) = match (s.contains_key("basin_x0_um"), s.contains_key("basin_y0_um")) {
            (false, false) => (AxisDef::Values(Vec::new()), AxisDef::Values(Vec::new())),
            (true, true) => (
                self.axis_in(s, "initial", "basin_x0_um", None, -1e4, 1e4)?,
                self.axis_in(s, "initial", "basin_y0_um", None, -1e4, 1e4)?,
            ),
            (true, false) => {
                return Err(self.bad("initial.basin_y0_um", "(missing)", "is required with initial.basin_x0_um"))
            }
            (false, true) => {
                return Err(self.bad("initial.basin_x0_um", "(missing)", "is required with initial.basin_y0_um"))
            }
        };
        let attractor_tol = match s.get("attractor_tol") {
            None => DEFAULT_ATTRACTOR_TOL,
            Some(v) => match number(v) {
                Some(x) if x > 0.0 && x < 1.0 => x,
                _ => return Err(self.bad("initial.attractor_tol", v, "must be a number in (0, 1)")),
            },
        };
        if states.is_empty() && x0_um.is_empty() && bx.len() == 0 {
            return Err(self.bad(
                "initial",
                "(no initial state)",
                "needs at least one of initial.states, initial.x0_um / y0_um, initial.basin_x0_um / basin_y0_um",
            ));
        }
        let initial = Initial {
            states,
            orbit_radius_um,
            x0_um,
            y0_um,
            vx0_mm_s,
            vy0_mm_s,
            basin_x0_um: Vec::new(),
            basin_y0_um: Vec::new(),
            attractor_tol,
            starts: Vec::new(),
        };
        Ok(Some((initial, bx, by)))
    }

    fn bearing(&self, t: Option<&Table>) -> Result<Bearing, SpecError> {
        let Some(t) = t else {
            return Ok(Bearing::SKF_6312);
        };
        let base = match t.get("preset") {
            None => None,
            Some(Value::String(s)) if s.eq_ignore_ascii_case("skf6312") || s.eq_ignore_ascii_case("skf 6312") => {
                Some(Bearing::SKF_6312)
            }
            Some(v) => return Err(self.bad("bearing.preset", v, "must be \"skf6312\"")),
        };
        let explicit = BEARING_GEOMETRY_KEYS.iter().any(|k| t.contains_key(*k));
        let b = match (base, explicit) {
            (Some(b), false) => b,
            // Only contact keys: the default preset's geometry.
            (None, false) => Bearing::SKF_6312,
            (Some(_), true) => {
                return Err(self.bad(
                    "bearing.preset",
                    "with explicit geometry",
                    "give either a preset or all four geometry keys",
                ))
            }
            (None, _) => {
                let get = |k: &str| match t.get(k) {
                    Some(v) => number(v).ok_or_else(|| self.bad(&format!("bearing.{k}"), v, "must be a number")),
                    None => Err(self.bad(&format!("bearing.{k}"), "(missing)", "required when no preset is given")),
                };
                let n = get("n_balls")?;
                if n.fract() != 0.0 || !(3.0..=64.0).contains(&n) {
                    return Err(self.bad("bearing.n_balls", n, "must be an integer from 3 to 64"));
                }
                Bearing::with_geometry(
                    n as u32,
                    get("ball_diameter_mm")?,
                    get("inner_race_radius_mm")?,
                    get("outer_race_radius_mm")?,
                )
            }
        };
        let mut b = b;
        for key in BEARING_CONTACT_KEYS {
            let Some(v) = t.get(*key) else { continue };
            let v = number(v).ok_or_else(|| self.bad(&format!("bearing.{key}"), v, "must be a number"))?;
            match *key {
                "inner_conformity" => b.inner_conformity = v,
                "outer_conformity" => b.outer_conformity = v,
                "elastic_modulus_gpa" => b.elastic_modulus_gpa = v,
                "poisson_ratio" => b.poisson_ratio = v,
                _ => b.contact_pressure_limit_mpa = v,
            }
        }
        b.validate("bearing.").map_err(|e| self.err(e))?;
        Ok(b)
    }

    fn laws(&self, t: Option<&Table>) -> Result<Vec<NamedLaw>, SpecError> {
        let names: Vec<String> = match t.and_then(|t| t.get("enabled")) {
            None => vec!["hertz".into(), "cubic".into()],
            Some(Value::Array(a)) if !a.is_empty() => a
                .iter()
                .map(|v| match v {
                    Value::String(s) if ["hertz", "cubic", "power"].contains(&s.as_str()) => Ok(s.clone()),
                    v => Err(self.bad("laws.enabled", v, "entries must be \"hertz\", \"cubic\" or \"power\"")),
                })
                .collect::<Result<_, _>>()?,
            Some(v) => {
                return Err(self.bad("laws.enabled", v, "must be a non-empty list of \"hertz\", \"cubic\", \"power\""))
            }
        };
        // A law's coefficients, checked where given whether or not the law is enabled (a law
        // switched off keeps no unchecked numbers); a disabled power law's missing key stands
        // in as a valid value, since only an enabled one needs both.
        let law_of = |n: &str, enabled: bool| -> Result<ContactLaw, SpecError> {
            let law = match n {
                "hertz" => ContactLaw::Hertz { cb: self.f64_or(t, "laws", "hertz_cb_n_per_m1_5", PAPER_HERTZ_CB)? },
                "cubic" => ContactLaw::Cubic {
                    a: self.f64_or(t, "laws", "cubic_a_n_per_m3", PAPER_CUBIC[0])?,
                    b: self.f64_or(t, "laws", "cubic_b_n_per_m2", PAPER_CUBIC[1])?,
                    c: self.f64_or(t, "laws", "cubic_c_n_per_m", PAPER_CUBIC[2])?,
                },
                _ => {
                    let need = |k: &str, stand_in: f64| match t.and_then(|t| t.get(k)) {
                        Some(v) => number(v).ok_or_else(|| self.bad(&format!("laws.{k}"), v, "must be a number")),
                        None if !enabled => Ok(stand_in),
                        None => Err(self.bad(&format!("laws.{k}"), "(missing)", "required when \"power\" is enabled")),
                    };
                    ContactLaw::Power { k: need("power_k_n_per_m_pow_n", 1.0)?, n: need("power_exponent", 1.5)? }
                }
            };
            law.validate("laws.").map_err(|e| self.err(e))?;
            Ok(law)
        };
        let mut out: Vec<NamedLaw> = Vec::new();
        for n in &names {
            if out.iter().any(|l| l.name == n) {
                return Err(self.bad("laws.enabled", format!("\"{n}\""), "each law may appear once"));
            }
            out.push(NamedLaw::new(law_of(n, true)?));
        }
        for n in ["hertz", "cubic", "power"] {
            let given = LAW_KEYS.iter().any(|k| k.starts_with(n) && t.is_some_and(|t| t.contains_key(*k)));
            if given && !names.iter().any(|e| e == n) {
                law_of(n, false)?;
            }
        }
        Ok(out)
    }

    /// An axis: a number, a list of numbers, or `{ from, to, steps, scale = "linear"|"log" }`;
    /// a range is only checked here, its values made by [`Parser::axis_values`] once the
    /// grid's size is known to be allowed.
    fn axis(&self, t: &Table, key: &str, default: Option<f64>, min: f64, max: f64) -> Result<AxisDef, SpecError> {
        self.axis_in(t, "axes", key, default, min, max)
    }

    /// [`Parser::axis`] for a key of section `section`.
    fn axis_in(
        &self,
        t: &Table,
        section: &str,
        key: &str,
        default: Option<f64>,
        min: f64,
        max: f64,
    ) -> Result<AxisDef, SpecError> {
        let k = format!("{section}.{key}");
        let range_msg = format!("values must be numbers from {min} to {max}");
        let check = |v: f64| -> Result<f64, SpecError> {
            if v.is_finite() && v >= min && v <= max {
                Ok(v)
            } else {
                Err(self.bad(&k, v, range_msg.clone()))
            }
        };
        let def = match t.get(key) {
            None => match default {
                Some(d) => AxisDef::Values(vec![d]),
                None => return Err(self.bad(&k, "(missing)", "is required: a number, a list, or { from, to, steps }")),
            },
            Some(Value::Array(a)) if !a.is_empty() => AxisDef::Values(
                a.iter()
                    .map(|v| number(v).ok_or_else(|| self.bad(&k, v, range_msg.clone())).and_then(check))
                    .collect::<Result<_, _>>()?,
            ),
            Some(Value::Table(r)) => {
                self.check_keys(r, &k, RANGE_KEYS)?;
                let get = |f: &str| match r.get(f) {
                    Some(v) => number(v).ok_or_else(|| self.bad(&format!("{k}.{f}"), v, "must be a number")),
                    None => Err(self.bad(&format!("{k}.{f}"), "(missing)", "a range needs from, to and steps")),
                };
                let (from, to) = (check(get("from")?)?, check(get("to")?)?);
                let steps = match r.get("steps") {
                    Some(Value::Integer(n)) if *n >= 1 && *n <= MAX_AXIS_STEPS as i64 => *n as usize,
                    Some(v) => {
                        return Err(self.bad(
                            &format!("{k}.steps"),
                            v,
                            format!("must be an integer from 1 to {MAX_AXIS_STEPS}"),
                        ))
                    }
                    None => {
                        return Err(self.bad(&format!("{k}.steps"), "(missing)", "a range needs from, to and steps"))
                    }
                };
                let log = match r.get("scale") {
                    None => false,
                    Some(Value::String(s)) if s == "linear" => false,
                    Some(Value::String(s)) if s == "log" => true,
                    Some(v) => return Err(self.bad(&format!("{k}.scale"), v, "must be \"linear\" or \"log\"")),
                };
                if log && from.min(to) <= 0.0 {
                    return Err(self.bad(&format!("{k}.from"), from.min(to), "a log range needs from > 0 and to > 0"));
                }
                if steps == 1 && from != to {
                    return Err(self.bad(&format!("{k}.steps"), 1, "must be >= 2 when from != to"));
                }
                if steps > 1 && from == to {
                    return Err(self.bad(&format!("{k}.to"), to, format!("must differ from {k}.from when steps > 1")));
                }
                AxisDef::Range { from, to, steps, log }
            }
            Some(v) => match number(v) {
                Some(x) => AxisDef::Values(vec![check(x)?]),
                None => return Err(self.bad(&k, v, "must be a number, a non-empty list, or { from, to, steps }")),
            },
        };
        if let AxisDef::Values(values) = &def {
            if key == "speed_rad_s" {
                for &v in values {
                    positive(&k, v).map_err(|e| self.err(e))?;
                }
            }
            let mut sorted = values.clone();
            sorted.sort_by(f64::total_cmp);
            if let Some(w) = sorted.windows(2).find(|w| w[0] == w[1]) {
                return Err(self.bad(&k, w[0], "values must be distinct (this one appears more than once)"));
            }
        }
        Ok(def)
    }

    /// The values of an axis checked by [`Parser::axis`]: a range's values must come out
    /// distinct (a range too fine for f64 does not).
    fn axis_values(&self, key: &str, def: AxisDef) -> Result<Vec<f64>, SpecError> {
        self.axis_values_in("axes", key, def)
    }

    /// [`Parser::axis_values`] for a key of section `section`.
    fn axis_values_in(&self, section: &str, key: &str, def: AxisDef) -> Result<Vec<f64>, SpecError> {
        let (from, to, steps, log) = match def {
            AxisDef::Values(v) => return Ok(v),
            AxisDef::Range { from, to, steps, log } => (from, to, steps, log),
        };
        // The ends exactly as written (`from + 1 · (to − from)` or `exp(ln to)` may round past
        // `to`, out of the axis' range), the inside evenly spaced.
        let values: Vec<f64> = (0..steps)
            .map(|i| {
                let f = if steps == 1 { 0.0 } else { i as f64 / (steps - 1) as f64 };
                if i == 0 {
                    from
                } else if i + 1 == steps {
                    to
                } else if log {
                    (from.ln() + f * (to.ln() - from.ln())).exp()
                } else {
                    from + f * (to - from)
                }
            })
            .collect();
        let monotone = |w: &[f64]| if from < to { w[0] < w[1] } else { w[0] > w[1] };
        if let Some(w) = values.windows(2).find(|w| !monotone(w)) {
            return Err(self.bad(
                &format!("{section}.{key}.steps"),
                steps,
                format!("gives repeated values (near {}): the range is too fine for f64; use fewer steps", w[0]),
            ));
        }
        Ok(values)
    }
}

/// `s` as a TOML string literal (escapes as TOML has them, which Rust's `{:?}` does not).
fn toml_string(s: &str) -> String {
    Value::String(s.to_string()).to_string()
}

/// The serde (lowercase) name of a unit enum value.
fn enum_name<T: Serialize>(v: &T) -> String {
    serde_json::to_value(v).ok().and_then(|v| v.as_str().map(str::to_string)).unwrap_or_default()
}

fn qualified(section: &str, key: &str) -> String {
    if section.is_empty() {
        key.to_string()
    } else {
        format!("{section}.{key}")
    }
}

fn number(v: &Value) -> Option<f64> {
    match v {
        Value::Float(f) => Some(*f),
        Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}
