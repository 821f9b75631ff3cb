//! The `trace` job: one trajectory per law from static equilibrium through a transient, with
//! the steady-state time history kept (the data behind paper Figs. 6–8), its `trace.csv`, and
//! for several speeds one directory per speed with its figures and `manifest.json`.

use crate::engine::{resolve_steps_per_rev, too_slow, CauseKeys};
use crate::error::{positive, InputError};
use crate::format::{TRACE_COLUMNS, TRACE_CSV};
use crate::integrate::{step_floor, MAX_STEPS_PER_REV};
use crate::integrate::{Failure, Trajectory};
use crate::model::{Bearing, ContactLaw, Rotor, System};
use crate::output::{ensure_dir, num, write_csv};
use crate::statics::{equilibrium, EquilibriumError};
use anyhow::Context;
use std::f64::consts::TAU;
use std::path::{Path, PathBuf};

/// Integration settings of a trace.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraceSettings {
    /// Shaft speed ω, rad/s.
    pub speed_rad_s: f64,
    /// Requested steps per revolution (raised to the stability floor if below it).
    pub steps_per_rev: u32,
    /// Revolutions discarded before recording.
    pub transient_revs: u64,
    /// Revolutions recorded.
    pub record_revs: u64,
}

/// Most samples a trace keeps per law (each a CSV row: about 0.5 GB of text at the limit).
pub const MAX_TRACE_SAMPLES: u64 = 1 << 22;
/// Most revolutions a trace records.
pub const MAX_TRACE_RECORD_REVS: u64 = 1_000_000;
/// Most revolutions of transient a trace integrates (the spec's `transient_revs` limit).
pub const MAX_TRACE_TRANSIENT_REVS: u64 = 10_000_000;

/// One sample of the recorded history: time in s since the recording started, state in SI.
pub type Sample = (f64, [f64; 4]);

/// A recorded steady state.
#[derive(Debug, Clone)]
pub struct Trace {
    /// Steps per revolution actually used.
    pub steps_per_rev: u32,
    /// One sample per step of the recording window.
    pub samples: Vec<Sample>,
}

impl Trace {
    /// Half peak-to-peak `(max − min)/2` of coordinate `i` (0 = x, 1 = y), m.
    pub fn half_peak_to_peak(&self, i: usize) -> f64 {
        let (lo, hi) = self
            .samples
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), (_, s)| (lo.min(s[i]), hi.max(s[i])));
        0.5 * (hi - lo)
    }
}

/// Why a trace could not be produced.
#[derive(Debug, thiserror::Error)]
pub enum TraceError {
    #[error(transparent)]
    Equilibrium(#[from] EquilibriumError),
    #[error(transparent)]
    Integration(#[from] Failure),
    #[error("{0}")]
    Input(#[source] InputError),
}

/// Integrates `system` from its static equilibrium (cage angle 0, at rest) and records.
pub fn trace(system: &System, s: &TraceSettings) -> Result<Trace, TraceError> {
    let eq = equilibrium(system, 0.0)?;
    let steps = resolve_steps_per_rev(system, s.speed_rad_s, s.steps_per_rev, 1);
    if steps > MAX_STEPS_PER_REV {
        let floor = step_floor(system, s.speed_rad_s);
        let keys = CauseKeys { speed: "--speed-rad-s", damping: "--damping-n-s-per-m", law: "--law" };
        return Err(TraceError::Input(too_slow(keys, system, s.speed_rad_s, &floor)));
    }
    if s.record_revs == 0 || s.record_revs > MAX_TRACE_RECORD_REVS {
        return Err(TraceError::Input(InputError::new(
            "--record-revs",
            s.record_revs,
            format!("must be an integer from 1 to {MAX_TRACE_RECORD_REVS}"),
        )));
    }
    if s.transient_revs > MAX_TRACE_TRANSIENT_REVS {
        return Err(TraceError::Input(InputError::new(
            "--transient-revs",
            s.transient_revs,
            format!("must be an integer from 0 to {MAX_TRACE_TRANSIENT_REVS}"),
        )));
    }
    let n_samples = s.record_revs.checked_mul(steps as u64).filter(|&n| n <= MAX_TRACE_SAMPLES);
    let Some(n_samples) = n_samples else {
        return Err(TraceError::Input(InputError::new(
            "--record-revs",
            s.record_revs,
            format!(
                "records {} steps per revolution (the stability floor applied to --steps-per-rev); at most \
                 {MAX_TRACE_SAMPLES} samples per law are kept, so at most {} revolutions",
                steps,
                MAX_TRACE_SAMPLES / steps as u64
            ),
        )));
    };
    let mut traj = Trajectory::new(system, s.speed_rad_s, steps, [eq.x_m, eq.y_m, 0.0, 0.0]);
    traj.run(s.transient_revs, |_| {})?;
    let h = traj.step_s();
    let rev_s = TAU / s.speed_rad_s;
    let start = s.transient_revs;
    let mut samples = Vec::with_capacity(n_samples as usize);
    traj.run(s.record_revs, |v| {
        let t = (v.rev - start) as f64 * rev_s + v.step as f64 * h;
        samples.push((t, *v.state));
    })?;
    Ok(Trace { steps_per_rev: steps, samples })
}

/// Fastest speed `trace` accepts, rad/s (the spec's `axes.speed_rad_s` limit).
pub const MAX_TRACE_SPEED_RAD_S: f64 = 1e5;

/// What `sweep-gpu trace` integrates: one trajectory per law of the SKF 6312 rotor with these
/// parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct TraceRequest {
    pub laws: Vec<ContactLaw>,
    pub mass_kg: f64,
    pub damping_n_s_per_m: f64,
    /// Mass offset, µm.
    pub eccentricity_um: f64,
    /// Radial internal clearance 2δ0, µm.
    pub clearance_um: f64,
    pub settings: TraceSettings,
}

impl TraceRequest {
    /// The rotor traced with `law` (checked: an impossible system is an input error).
    pub fn system(&self, law: ContactLaw) -> Result<System, InputError> {
        let system = System {
            bearing: Bearing::SKF_6312,
            law,
            rotor: Rotor {
                mass_kg: self.mass_kg,
                damping_n_s_per_m: self.damping_n_s_per_m,
                eccentricity_m: self.eccentricity_um * 1e-6,
                ..Rotor::default()
            },
            radial_clearance_m: self.clearance_um * 1e-6,
        };
        system.validate()?;
        Ok(system)
    }

    /// Checks the values against the limits of the command line, naming its flags.
    pub fn validate(&self) -> Result<(), InputError> {
        let s = &self.settings;
        positive("--speed-rad-s", s.speed_rad_s)?;
        if s.speed_rad_s > MAX_TRACE_SPEED_RAD_S {
            let allowed = format!("must be a number from 0.001 to {MAX_TRACE_SPEED_RAD_S:e} (as axes.speed_rad_s)");
            return Err(InputError::new("--speed-rad-s", s.speed_rad_s, allowed));
        }
        if !(4..=MAX_STEPS_PER_REV).contains(&s.steps_per_rev) {
            let allowed = format!("must be an integer from 4 to {MAX_STEPS_PER_REV}");
            return Err(InputError::new("--steps-per-rev", s.steps_per_rev, allowed));
        }
        if !(1..=MAX_TRACE_RECORD_REVS).contains(&s.record_revs) {
            let allowed = format!("must be an integer from 1 to {MAX_TRACE_RECORD_REVS}");
            return Err(InputError::new("--record-revs", s.record_revs, allowed));
        }
        if s.transient_revs > MAX_TRACE_TRANSIENT_REVS {
            let allowed = format!("must be an integer from 0 to {MAX_TRACE_TRANSIENT_REVS}");
            return Err(InputError::new("--transient-revs", s.transient_revs, allowed));
        }
        use crate::model::ranges::{CLEARANCE_UM_RANGE, ECCENTRICITY_UM_RANGE, MASS_KG_RANGE};
        for (flag, v, (lo, hi), unit) in [
            ("--mass-kg", self.mass_kg, MASS_KG_RANGE, "kg"),
            ("--eccentricity-um", self.eccentricity_um, ECCENTRICITY_UM_RANGE, "µm"),
            ("--clearance-um", self.clearance_um, CLEARANCE_UM_RANGE, "µm"),
        ] {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                let axis = flag[2..].replace('-', "_");
                return Err(InputError::new(
                    flag,
                    crate::error::shown(v),
                    format!("must be from {lo} to {hi} {unit} (as axes.{axis})"),
                ));
            }
        }
        crate::error::non_negative("--damping-n-s-per-m", self.damping_n_s_per_m)
    }
}

/// Validates `request`, traces every law (handing one summary line per law to `emit`) and
/// writes `out/trace.csv` (µm, mm/s); returns its path.
pub fn write_traces(request: &TraceRequest, out: &Path, emit: &mut dyn FnMut(&str)) -> anyhow::Result<PathBuf> {
    write_traces_with(request, out, emit, &mut |_, _| {})
}

/// [`write_traces`], handing each law's trace to `on_trace` as well.
pub fn write_traces_with(
    request: &TraceRequest,
    out: &Path,
    emit: &mut dyn FnMut(&str),
    on_trace: &mut dyn FnMut(ContactLaw, &Trace),
) -> anyhow::Result<PathBuf> {
    request.validate()?;
    let s = &request.settings;
    ensure_dir(out)?;
    let mut rows = Vec::new();
    for &law in &request.laws {
        let system = request.system(law)?;
        let tr = trace(&system, s).with_context(|| format!("tracing the {} law", law.name()))?;
        emit(&format!(
            "{:<6} ω = {} rad/s, {} steps/rev: half peak-to-peak x = {:.4} µm, y = {:.4} µm",
            law.name(),
            s.speed_rad_s,
            tr.steps_per_rev,
            tr.half_peak_to_peak(0) * 1e6,
            tr.half_peak_to_peak(1) * 1e6
        ));
        on_trace(law, &tr);
        for (t, x) in &tr.samples {
            rows.push([
                law.name().to_string(),
                num(s.speed_rad_s),
                num(*t),
                num(x[0] * 1e6),
                num(x[1] * 1e6),
                num(x[2] * 1e3),
                num(x[3] * 1e3),
            ]);
        }
    }
    let path = out.join(TRACE_CSV);
    write_csv(&path, TRACE_COLUMNS, rows)?;
    Ok(path)
}

/// `manifest.json` of one speed's trace directory: every parameter the trace used, where it
/// came from, what it measured per law, and each file's size and SHA-256.
#[derive(Debug, serde::Serialize)]
pub struct TraceManifest {
    pub tool: &'static str,
    pub version: &'static str,
    pub command_line: Vec<String>,
    pub started_utc: String,
    pub finished_utc: String,
    pub build: crate::provenance::Build,
    pub host: crate::provenance::Host,
    /// Shaft speed ω, rad/s.
    pub speed_rad_s: f64,
    /// Laws and their coefficients (SI, in the order of [`ContactLaw::coefficients`]).
    pub laws: Vec<serde_json::Value>,
    pub bearing: Bearing,
    pub mass_kg: f64,
    pub damping_n_s_per_m: f64,
    /// Mass offset, µm.
    pub eccentricity_um: f64,
    /// Radial internal clearance 2δ0, µm.
    pub clearance_um: f64,
    pub gravity_m_s2: f64,
    /// Steps per revolution asked for, and used per law (the stability floor may raise it).
    pub steps_per_rev_requested: u32,
    pub steps_per_rev_used: Vec<u32>,
    pub transient_revs: u64,
    pub record_revs: u64,
    /// Integrator and start: RK4 in f64 from the static equilibrium at rest, cage angle 0.
    pub method: &'static str,
    /// Per law: half peak-to-peak of x and y over the record, µm.
    pub summary: Vec<serde_json::Value>,
    pub files: Vec<crate::provenance::FileDigest>,
}

/// Traces every speed of `speeds` with `base`'s other parameters, one directory each:
/// `out/trace_<speed>rad_s/` with `trace.csv`, `figures/` and `manifest.json`, staged beside
/// it and swapped in whole (so no file of an earlier trace at that speed is left beside the new
/// ones; other speeds' directories are not touched). Every speed is validated before any is
/// integrated. A `trace.csv` directly in `out` (an older single-speed trace's, or a user's)
/// is left alone with a note. Returns the directories written.
pub fn write_speeds(
    base: &TraceRequest,
    speeds: &[f64],
    out: &Path,
    command_line: Vec<String>,
    emit: &mut dyn FnMut(&str),
) -> anyhow::Result<Vec<PathBuf>> {
    if speeds.is_empty() {
        return Err(InputError::new("--speed-rad-s", "(none)", "must list at least one speed").into());
    }
    let mut requests = Vec::with_capacity(speeds.len());
    for (i, &speed_rad_s) in speeds.iter().enumerate() {
        if speeds[..i].iter().any(|&s| crate::format::trace_speed_dir(s) == crate::format::trace_speed_dir(speed_rad_s))
        {
            return Err(InputError::new("--speed-rad-s", speed_rad_s, "must list each speed once").into());
        }
        let r = TraceRequest { settings: TraceSettings { speed_rad_s, ..base.settings }, ..base.clone() };
        r.validate()?;
        requests.push(r);
    }
    ensure_dir(out)?;
    note_single_speed_leftovers(out, emit);
    let mut dirs = Vec::with_capacity(requests.len());
    for r in &requests {
        dirs.push(write_speed_dir(r, out, &command_line, emit)?);
    }
    Ok(dirs)
}

/// Says so when `out` holds a `trace.csv` directly (what a single-speed `trace` of an older
/// version wrote, or a user's file): it is not part of this trace's output, and is left alone,
/// since nothing proves the tool made it.
fn note_single_speed_leftovers(out: &Path, emit: &mut dyn FnMut(&str)) {
    let old = out.join(TRACE_CSV);
    if old.exists() {
        emit(&format!(
            "note: {} is not part of this trace (each speed has its own directory, trace_<speed>rad_s/); left alone",
            old.display()
        ));
    }
}

/// One speed's directory, staged and published whole.
fn write_speed_dir(
    r: &TraceRequest,
    out: &Path,
    command_line: &[String],
    emit: &mut dyn FnMut(&str),
) -> anyhow::Result<PathBuf> {
    use crate::provenance::{now_utc, Build, FileDigest, Host};
    let started_utc = now_utc();
    let dir = out.join(crate::format::trace_speed_dir(r.settings.speed_rad_s));
    let rundir = crate::rundir::RunDir::lock(&dir, &format!("pid {}: sweep-gpu trace", std::process::id()))?;
    rundir.check_replaceable()?;
    let staging = rundir.fresh_staging()?;
    let mut summary = Vec::new();
    let mut steps_used = Vec::new();
    let csv = write_traces_with(r, &staging, emit, &mut |law, tr| {
        steps_used.push(tr.steps_per_rev);
        summary.push(serde_json::json!({
            "law": law.name(),
            "steps_per_rev": tr.steps_per_rev,
            "x_half_p2p_um": tr.half_peak_to_peak(0) * 1e6,
            "y_half_p2p_um": tr.half_peak_to_peak(1) * 1e6,
        }));
    })?;
    let drawn = crate::plot::draw_dir(&staging, &crate::plot::PlotOptions::default())?;
    let mut files = vec![FileDigest::of_top_level(&csv)?];
    files.extend(crate::results::digest_tree(&staging, crate::format::FIGURES_DIR)?);
    let s = &r.settings;
    let manifest = TraceManifest {
        tool: "sweep-gpu trace",
        version: env!("CARGO_PKG_VERSION"),
        command_line: command_line.to_vec(),
        started_utc,
        finished_utc: now_utc(),
        build: Build::current(),
        host: Host::detect(),
        speed_rad_s: s.speed_rad_s,
        laws: r.laws.iter().map(|l| serde_json::json!({"name": l.name(), "coefficients": l.coefficients()})).collect(),
        bearing: Bearing::SKF_6312,
        mass_kg: r.mass_kg,
        damping_n_s_per_m: r.damping_n_s_per_m,
        eccentricity_um: r.eccentricity_um,
        clearance_um: r.clearance_um,
        gravity_m_s2: Rotor::default().gravity_m_s2,
        steps_per_rev_requested: s.steps_per_rev,
        steps_per_rev_used: steps_used,
        transient_revs: s.transient_revs,
        record_revs: s.record_revs,
        method: "RK4 in f64 from the static equilibrium at rest, cage angle 0 (crate::trace)",
        summary,
        files,
    };
    crate::output::write_atomic(&staging.join(crate::format::MANIFEST_JSON), |w| {
        serde_json::to_writer_pretty(&mut *w, &manifest)?;
        writeln!(w)?;
        Ok(())
    })?;
    // The page that shows this speed's trace, last (it reads the manifest).
    crate::plot::page::write_report(&staging, &drawn)?;
    rundir.publish(&staging)?;
    Ok(dir)
}
