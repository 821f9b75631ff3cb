//! Validation: the spec built from its raw table, section by section, every value checked
//! against what is allowed (ranges, choices, combinations), axes and ranges expanded into
//! their values.

use super::raw::*;
use super::types::*;
use crate::error::{non_negative, positive, shown};
use crate::lyapunov::LyapunovMode;
use crate::model::law::{PAPER_CUBIC, PAPER_HERTZ_CB};
use crate::model::ranges::{CLEARANCE_UM_RANGE, ECCENTRICITY_UM_RANGE, GRAVITY_M_S2_RANGE, MASS_KG_RANGE};
use crate::model::{Bearing, ContactLaw, Rotor};
use std::path::PathBuf;
use toml::{Table, Value};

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

impl Parser<'_> {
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

    pub(super) fn spec(&self, t: &Table) -> Result<Spec, SpecError> {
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
        let mode = match self.choice(t, "mode", "independent", &["independent", "continuation", "harmonic-balance"])? {
            "continuation" => Mode::Continuation,
            "harmonic-balance" => Mode::HarmonicBalance,
            _ => Mode::Independent,
        };
        let directions = match (mode, t.get("direction")) {
            (Mode::Independent, None) => vec![Direction::None],
            (Mode::Independent | Mode::HarmonicBalance, Some(v)) => {
                return Err(self.bad("direction", v, "is only allowed with mode = \"continuation\""))
            }
            (Mode::HarmonicBalance, None) => vec![Direction::None],
            (Mode::Continuation, _) => match self.choice(t, "direction", "both", &["up", "down", "both"])? {
                "up" => vec![Direction::Up],
                "down" => vec![Direction::Down],
                _ => vec![Direction::Up, Direction::Down],
            },
        };
        let jump_tol_rad_s = match (mode, t.get("jump_tol_rad_s")) {
            (_, None) => None,
            (Mode::Independent | Mode::HarmonicBalance, Some(v)) => {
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
        let harmonic_balance = self.harmonic_balance(t, mode, &speed_rad_s)?;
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
            harmonic_balance,
            output,
        };
        Ok(spec)
    }

    /// `[harmonic_balance]`: `Some` with `mode = "harmonic-balance"` (defaults without the
    /// section) and with a continuation that has the section (its branches are drawn over the
    /// run's curves); refused in independent mode.
    fn harmonic_balance(&self, t: &Table, mode: Mode, speeds: &[f64]) -> Result<Option<HarmonicBalance>, SpecError> {
        let s = self.section(t, "harmonic_balance", HARMONIC_BALANCE_KEYS)?;
        match (mode, s) {
            (Mode::Independent, Some(_)) => {
                return Err(self.bad(
                    "harmonic_balance",
                    "[harmonic_balance]",
                    "is only allowed with mode = \"harmonic-balance\" or \"continuation\"",
                ))
            }
            (Mode::Independent, None) | (Mode::Continuation, None) => return Ok(None),
            _ => {}
        }
        if speeds.len() < 2 {
            return Err(self.bad(
                "axes.speed_rad_s",
                speeds.len(),
                "must have at least 2 speeds for harmonic balance (a branch runs from the first to the last)",
            ));
        }
        let d = HarmonicBalance::default();
        let sec = "harmonic_balance";
        let tolerance = self.f64_or(s, sec, "tolerance", d.tolerance)?;
        if !(tolerance.is_finite() && (1e-14..=1e-3).contains(&tolerance)) {
            return Err(self.bad(
                "harmonic_balance.tolerance",
                shown(tolerance),
                "must be a relative residual from 1e-14 to 1e-3",
            ));
        }
        let truncation_check = self.bool_or(s, sec, "truncation_check", d.truncation_check)?;
        let truncation_tol = match s.and_then(|s| s.get("truncation_tol")) {
            None => None,
            Some(v) => match number(v) {
                Some(tol) if !truncation_check => {
                    return Err(self.bad("harmonic_balance.truncation_tol", tol, "needs truncation_check = true"))
                }
                Some(tol) if tol.is_finite() && tol > 0.0 && tol <= 0.1 => Some(tol),
                _ => {
                    return Err(self.bad(
                        "harmonic_balance.truncation_tol",
                        v,
                        "must be a relative change of the amplitude in (0, 0.1]",
                    ))
                }
            },
        };
        Ok(Some(HarmonicBalance {
            harmonics_shaft: self.u32_or(s, sec, "harmonics_shaft", d.harmonics_shaft, 1, 32)?,
            harmonics_vc: self.u32_or(s, sec, "harmonics_vc", d.harmonics_vc, 0, 32)?,
            oversampling: self.u32_or(s, sec, "oversampling", d.oversampling, 2, 16)?,
            tolerance,
            max_newton_iterations: self.u32_or(s, sec, "max_newton_iterations", d.max_newton_iterations, 1, 200)?,
            stability_revs: self.u32_or(s, sec, "stability_revs", d.stability_revs, 8, 100_000)?,
            truncation_check,
            truncation_tol,
        }))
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
