//! `sweep_gpu._native`: the engine of `sweep-gpu` called from Python. It runs a sweep spec,
//! traces and statics exactly as the command line does (same library calls, same error text);
//! the pure-Python package `sweep_gpu` wraps it and builds DataFrames from the Parquet files.

use indicatif::{ProgressBar, ProgressDrawTarget};
use numpy::ndarray::Array2;
use numpy::IntoPyArray;
use pyo3::create_exception;
use pyo3::exceptions::{PyKeyboardInterrupt, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;
use sweep_gpu::error::InputError;
use sweep_gpu::exit::{error_text, is_input_error};
use sweep_gpu::model::ContactLaw;
use sweep_gpu::provenance::{Overrides, SpecSource};
use sweep_gpu::report::{case_values, CaseValue};
use sweep_gpu::spec::{BackendChoice, OutputFormat, Spec, SpecError as SpecErrorRs};
use sweep_gpu::stop::Interrupted;
use sweep_gpu::sweep::RunOptions;

// Named as the package exports them (`sweep_gpu.SpecError`), not by the extension module.
create_exception!(
    sweep_gpu,
    SpecError,
    PyValueError,
    "A bad sweep spec, parameter or run directory (the CLI's exit code 2)."
);
create_exception!(sweep_gpu, SweepError, PyRuntimeError, "A run that failed for a reason other than its input.");

/// How often the waiting Python thread looks at Ctrl-C and the progress, s.
const POLL_S: f64 = 0.1;

/// The signal number `run` records when Ctrl-C stops it (SIGINT).
const SIGINT: usize = 2;

/// A Rust error as the Python exception the CLI's exit code stands for, with the CLI's text;
/// a bad value also carries `key`, `value` and `allowed`.
fn to_py(e: anyhow::Error) -> PyErr {
    let text = error_text(&e);
    if !is_input_error(&e) {
        return SweepError::new_err(text);
    }
    let err = SpecError::new_err(text);
    // The key, the value and what is allowed: of a bad value, or of a key the spec does not
    // know (its value is the key as written, `allowed` the did-you-mean hint).
    let fields = e.chain().find_map(|c| match (c.downcast_ref::<InputError>(), c.downcast_ref::<SpecErrorRs>()) {
        (Some(i), _) => Some((i.key.clone(), i.value.clone(), i.allowed.clone())),
        (_, Some(SpecErrorRs::UnknownKey { key, hint, .. })) => {
            Some((key.clone(), key.clone(), format!("a key its section knows{hint}")))
        }
        _ => None,
    });
    if let Some((key, value, allowed)) = fields {
        Python::attach(|py| {
            let v = err.value(py);
            let _ = v.setattr("key", key);
            let _ = v.setattr("value", value);
            let _ = v.setattr("allowed", allowed);
        });
    }
    err
}

/// The label of a spec given as a dict (`sweep_gpu._native.DICT_LABEL`): its TOML text was
/// written by [`spec_toml_from_json`], so its errors cite keys and no lines.
const DICT_LABEL: &str = "<dict>";

fn parse_spec(text: &str, label: &str) -> PyResult<Spec> {
    let parsed = if label == DICT_LABEL {
        sweep_gpu::spec::parse_generated(text, label)
    } else {
        sweep_gpu::spec::parse(text, label)
    };
    parsed.map_err(|e| to_py(e.into()))
}

/// A spec given as a dict (its JSON text, from `json.dumps`) as TOML text.
#[pyfunction]
fn spec_toml_from_json(json: &str) -> PyResult<String> {
    let value: serde_json::Value =
        serde_json::from_str(json).map_err(|e| SpecError::new_err(format!("spec dict: {e}")))?;
    toml::to_string(&value).map_err(|e| SpecError::new_err(format!("spec dict cannot be written as TOML: {e}")))
}

/// Every value of each categorical column of the tables, in order (`results::declared_categories`).
#[pyfunction]
fn categories() -> std::collections::BTreeMap<&'static str, Vec<String>> {
    sweep_gpu::results::declared_categories().into_iter().collect()
}

/// `sweep-gpu check`: the plan, its memory and its cost, as text.
#[pyfunction]
fn check(text: &str, label: &str) -> PyResult<String> {
    let spec = parse_spec(text, label)?;
    sweep_gpu::check::check(&spec).map_err(to_py)
}

/// Runs the spec `text` into `out` (`None`: the spec's `output.dir`; `figures` overrides
/// `output.figures`; `output.format = "csv"` becomes `"both"`) and returns
/// `(output directory, summary)`. The GIL is released while the sweep runs on a thread of its
/// own; every [`POLL_S`] the caller's `progress(done, total)` is called and Ctrl-C looked for:
/// Ctrl-C stops the run at the chunk being integrated (the finished chunks stay staged for
/// `resume=True`) and raises `KeyboardInterrupt`.
#[pyfunction]
#[pyo3(signature = (text, label, path=None, backend=None, out=None, resume=false, chunk_lanes=None, figures=None, progress=None))]
#[allow(clippy::too_many_arguments)]
fn run(
    py: Python<'_>,
    text: &str,
    label: &str,
    path: Option<String>,
    backend: Option<&str>,
    out: Option<PathBuf>,
    resume: bool,
    chunk_lanes: Option<usize>,
    figures: Option<bool>,
    progress: Option<Bound<'_, PyAny>>,
) -> PyResult<(String, String)> {
    let mut spec = parse_spec(text, label)?;
    let mut overrides = Overrides::default();
    if let Some(b) = backend {
        spec.backend = BackendChoice::from_name(b)
            .ok_or_else(|| to_py(InputError::new("backend", b, "must be auto, gpu or cpu").into()))?;
        overrides.backend = Some(b.to_string());
    }
    if let Some(o) = out {
        overrides.out = Some(o.display().to_string());
        spec.output.dir = o;
    }
    if let Some(f) = figures {
        spec.output.figures = f;
    }
    // The package reads the tables from Parquet: a CSV-only spec writes both.
    if spec.output.format == OutputFormat::Csv {
        spec.output.format = OutputFormat::Both;
    }
    let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::hidden());
    let stop = Arc::new(AtomicUsize::new(0));
    let opts = RunOptions {
        quiet: true,
        resume,
        chunk_lanes,
        stop: Some(stop.clone()),
        source: SpecSource {
            text: Some(text.to_string()),
            path,
            overrides,
            command_line: vec!["python".into(), "sweep_gpu.run".into(), label.to_string()],
        },
        progress: Some(bar.clone()),
        ..RunOptions::default()
    };
    let dir = spec.output.dir.display().to_string();
    let worker = std::thread::Builder::new()
        .name("sweep-gpu-run".into())
        .spawn(move || sweep_gpu::sweep::run_with(&spec, &opts))
        .map_err(|e| SweepError::new_err(format!("starting the run thread: {e}")))?;
    let mut shown = (u64::MAX, None);
    loop {
        let finished = py.detach(|| {
            let until = std::time::Instant::now() + Duration::from_secs_f64(POLL_S);
            while !worker.is_finished() && std::time::Instant::now() < until {
                std::thread::sleep(Duration::from_millis(5));
            }
            worker.is_finished()
        });
        let mut reported = Ok(());
        if let Some(cb) = &progress {
            let now = (bar.position(), bar.length());
            if now != shown {
                shown = now;
                reported = cb.call1((now.0, now.1)).map(drop);
            }
        }
        // Ctrl-C, or an exception in the progress callback: stop the run, then raise.
        if let Err(interrupt) = reported.and_then(|()| py.check_signals()) {
            stop.store(SIGINT, Ordering::SeqCst);
            let result = py.detach(|| worker.join());
            let staged = match &result {
                Ok(Err(e)) => e.downcast_ref::<Interrupted>().map(|i| {
                    format!(
                        "the run was interrupted: {} of {} chunks are finished and kept in {}; call run() again \
                         with the same spec and out and resume=True to finish it",
                        i.done,
                        i.total,
                        i.staging.display()
                    )
                }),
                _ => None,
            };
            return Err(match staged {
                Some(text) if interrupt.is_instance_of::<PyKeyboardInterrupt>(py) => PyKeyboardInterrupt::new_err(text),
                _ => interrupt,
            });
        }
        if finished {
            break;
        }
    }
    match worker.join() {
        Ok(Ok(summary)) => Ok((dir, summary)),
        Ok(Err(e)) => Err(to_py(e)),
        Err(_) => Err(SweepError::new_err("the run thread panicked (a bug: please report it)")),
    }
}

/// The paper's contact law(s) by name: `hertz`, `cubic` or `both`.
fn laws(name: &str, key: &str) -> PyResult<Vec<ContactLaw>> {
    ContactLaw::paper_laws(name).ok_or_else(|| to_py(InputError::new(key, name, "must be hertz, cubic or both").into()))
}

/// `sweep-gpu trace` at one speed, without files: per law its steps per revolution and the
/// recorded samples as an array of rows `t_s, x_um, y_um, vx_mm_s, vy_mm_s`.
#[pyfunction]
#[pyo3(signature = (law, speed_rad_s, mass_kg, damping_n_s_per_m, eccentricity_um, clearance_um, steps_per_rev, transient_revs, record_revs))]
#[allow(clippy::too_many_arguments)]
fn trace<'py>(
    py: Python<'py>,
    law: &str,
    speed_rad_s: f64,
    mass_kg: f64,
    damping_n_s_per_m: f64,
    eccentricity_um: f64,
    clearance_um: f64,
    steps_per_rev: u32,
    transient_revs: u64,
    record_revs: u64,
) -> PyResult<Bound<'py, PyDict>> {
    use sweep_gpu::trace::{TraceRequest, TraceSettings};
    let request = TraceRequest {
        laws: laws(law, "law")?,
        mass_kg,
        damping_n_s_per_m,
        eccentricity_um,
        clearance_um,
        settings: TraceSettings { speed_rad_s, steps_per_rev, transient_revs, record_revs },
    };
    // The library names the command line's flags; Python names its arguments.
    let named = |e: InputError| InputError { key: e.key.trim_start_matches("--").replace('-', "_"), ..e };
    request.validate().map_err(|e| to_py(named(e).into()))?;
    let out = PyDict::new(py);
    for &law in &request.laws {
        let system = request.system(law).map_err(|e| to_py(e.into()))?;
        let traced = py.detach(|| sweep_gpu::trace::trace(&system, &request.settings));
        let tr = traced.map_err(|e| match e {
            sweep_gpu::trace::TraceError::Input(i) => to_py(named(i).into()),
            other => to_py(anyhow::Error::new(other).context(format!("tracing the {} law", law.name()))),
        })?;
        let mut flat = Vec::with_capacity(tr.samples.len() * 5);
        for (t, s) in &tr.samples {
            flat.extend([*t, s[0] * 1e6, s[1] * 1e6, s[2] * 1e3, s[3] * 1e3]);
        }
        let rows = Array2::from_shape_vec((tr.samples.len(), 5), flat).expect("5 values per sample");
        out.set_item(law.name(), (tr.steps_per_rev, rows.into_pyarray(py)))?;
    }
    Ok(out)
}

/// `sweep-gpu static`: `(columns, rows)` of the static cases, from a spec's bearing, laws,
/// masses and clearances or from the SKF 6312 with the given ones.
#[pyfunction]
#[pyo3(signature = (law, mass_kg, clearance_um, gravity_m_s2, spec_text=None, spec_label=None))]
fn static_cases<'py>(
    py: Python<'py>,
    law: &str,
    mass_kg: Vec<f64>,
    clearance_um: Vec<f64>,
    gravity_m_s2: f64,
    spec_text: Option<&str>,
    spec_label: Option<&str>,
) -> PyResult<(Vec<&'static str>, Bound<'py, PyList>)> {
    let (bearing, laws, gravity, masses, clearances) = match spec_text {
        Some(t) => {
            let spec = parse_spec(t, spec_label.unwrap_or("spec"))?;
            (
                spec.bearing,
                spec.laws.iter().map(|l| l.law).collect(),
                spec.gravity_m_s2,
                spec.mass_kg,
                spec.clearance_um,
            )
        }
        None => (sweep_gpu::model::Bearing::SKF_6312, laws(law, "law")?, gravity_m_s2, mass_kg, clearance_um),
    };
    let cases = py
        .detach(|| sweep_gpu::statics::static_cases(&bearing, &laws, gravity, &masses, &clearances))
        .map_err(|e| to_py(e.into()))?;
    let rows = PyList::empty(py);
    for c in &cases {
        let mut values: Vec<Bound<'py, PyAny>> = Vec::new();
        for v in case_values(c) {
            values.push(match v {
                CaseValue::Text(t) => t.into_pyobject(py)?.into_any(),
                CaseValue::Flag(b) => b.into_pyobject(py)?.to_owned().into_any(),
                CaseValue::Number(n) => n.unwrap_or(f64::NAN).into_pyobject(py)?.into_any(),
            });
        }
        rows.append(PyTuple::new(py, values)?)?;
    }
    Ok((sweep_gpu::format::STATIC_CASES_COLUMNS.to_vec(), rows))
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    sweep_gpu::gpu::set_runtime_dir();
    m.add("SpecError", m.py().get_type::<SpecError>())?;
    m.add("DICT_LABEL", DICT_LABEL)?;
    m.add("SweepError", m.py().get_type::<SweepError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(spec_toml_from_json, m)?)?;
    m.add_function(wrap_pyfunction!(check, m)?)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(trace, m)?)?;
    m.add_function(wrap_pyfunction!(static_cases, m)?)?;
    m.add_function(wrap_pyfunction!(categories, m)?)?;
    Ok(())
}
