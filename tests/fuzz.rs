//! A spec fuzzer (proptest, a bounded number of cases, seconds): arbitrary TOML, spec-shaped
//! tables with wrong and extreme values, and mutations of the shipped `sweeps/*.toml`, by
//! value and by text. Properties: nothing panics; a rejection is a `SpecError` or an
//! `InputError` with a message that names the file, is bounded in length and says each thing
//! once; an accepted spec round-trips through `to_toml` and its plan can be counted, estimated
//! and (when small) checked and built with the same totals; through the CLI a sample exits 0
//! or 2, never anything else, and 2 exactly when the library rejects it.

mod common;

use proptest::collection::{btree_map, vec};
use proptest::prelude::*;
use proptest::test_runner::{Config, TestCaseError, TestRunner};
use std::cell::{Cell, RefCell};
use std::sync::OnceLock;
use sweep_gpu::check;
use sweep_gpu::engine;
use sweep_gpu::limits::{self, LimitSource, MemoryLimit};
use sweep_gpu::spec::{parse, BackendChoice, Spec, SpecError, RANGE_KEYS, SECTIONS};
use toml::{Table, Value};

const PATH: &str = "fuzz.toml";

/// Words the spec gives meaning to, so that generated strings sometimes hit them.
const WORDS: &[&str] = &[
    "independent",
    "continuation",
    "up",
    "down",
    "both",
    "auto",
    "gpu",
    "cpu",
    "f32",
    "f64",
    "skf6312",
    "hertz",
    "cubic",
    "power",
    "linear",
    "log",
    "detect",
    "fixed",
    "largest",
    "spectrum",
    "off",
    "..",
    "/abs/x",
    "out/fuzz",
    "",
];

fn all_keys() -> Vec<&'static str> {
    let mut k: Vec<&str> =
        SECTIONS.iter().flat_map(|(s, keys)| std::iter::once(*s).chain(keys.iter().copied())).collect();
    k.extend(RANGE_KEYS);
    k.retain(|s| !s.is_empty());
    k
}

fn key() -> impl Strategy<Value = String> {
    prop_oneof![4 => prop::sample::select(all_keys()).prop_map(str::to_string), 1 => "[a-z_]{1,10}"]
}

/// Integers and floats at and around every limit the spec has, and anywhere.
fn number() -> impl Strategy<Value = Value> {
    let ints = prop_oneof![
        any::<i64>(),
        prop::sample::select(vec![
            0i64,
            1,
            -1,
            2,
            3,
            4,
            7,
            8,
            16,
            32,
            63,
            64,
            65,
            1000,
            1024,
            1025,
            4096,
            1 << 20,
            (1 << 20) + 1,
            1_000_000,
            1_000_001,
            10_000_000,
            10_000_001,
            50_000_001,
            i64::MAX,
            i64::MIN,
        ]),
        -3i64..3000,
    ];
    let floats = prop_oneof![
        any::<f64>(),
        prop::sample::select(vec![
            0.0,
            -0.0,
            1e-9,
            1e-6,
            1e-3,
            0.5,
            1.0,
            9.81,
            20.0,
            300.0,
            500.0,
            1e4,
            1e5,
            1e7,
            1e8,
            1e300,
            -1.0,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MIN_POSITIVE,
        ]),
        1e-3..1e4f64,
    ];
    prop_oneof![ints.prop_map(Value::Integer), floats.prop_map(Value::Float)]
}

fn scalar() -> impl Strategy<Value = Value> {
    prop_oneof![
        4 => number(),
        2 => prop::sample::select(WORDS).prop_map(|w| Value::String(w.to_string())),
        1 => "[ -~]{0,12}".prop_map(Value::String),
        1 => ".{0,6}".prop_map(Value::String),
        1 => any::<bool>().prop_map(Value::Boolean),
    ]
}

/// A range table `{ from, to, steps, scale }` with values from anywhere.
fn range() -> impl Strategy<Value = Value> {
    btree_map(prop::sample::select(vec!["from", "to", "steps", "scale", "stepz"]), scalar(), 0..5)
        .prop_map(|m| Value::Table(m.into_iter().map(|(k, v)| (k.to_string(), v)).collect()))
}

/// Any TOML value, nested a few levels.
fn value() -> impl Strategy<Value = Value> {
    scalar().prop_recursive(3, 32, 6, |inner| {
        prop_oneof![
            vec(inner.clone(), 0..6).prop_map(Value::Array),
            btree_map(key(), inner, 0..6).prop_map(|m| Value::Table(m.into_iter().collect())),
        ]
    })
}

/// A value for a key of a section: mostly of a plausible shape, sometimes anything.
fn field() -> impl Strategy<Value = Value> {
    prop_oneof![
        4 => scalar(),
        2 => range(),
        2 => vec(scalar(), 0..5).prop_map(Value::Array),
        1 => vec(number(), 1..40).prop_map(Value::Array),
        1 => value(),
    ]
}

/// A value a key might well take: a small integer or number, or one of the spec's words.
fn plausible() -> impl Strategy<Value = Value> {
    prop_oneof![
        (1i64..300).prop_map(Value::Integer),
        (1e-3..1e3f64).prop_map(Value::Float),
        prop::sample::select(WORDS).prop_map(|w| Value::String(w.to_string())),
        any::<bool>().prop_map(Value::Boolean),
    ]
}

/// A table shaped like a spec: known sections with known (and a few unknown) keys, values
/// often plausible and otherwise anything; `axes.speed_rad_s` usually present.
fn spec_like() -> impl Strategy<Value = Table> {
    let sections: Vec<_> = SECTIONS
        .iter()
        .map(|&(name, keys)| {
            let k = prop_oneof![6 => prop::sample::select(keys.to_vec()).prop_map(str::to_string), 1 => key()];
            let v = prop_oneof![2 => plausible(), 1 => field()];
            (Just(name), btree_map(k, v, 0..=3), any::<bool>())
        })
        .collect();
    let speed = prop_oneof![
        3 => (1.0..2000.0f64).prop_map(Value::Float),
        1 => (1.0..2000.0f64, 1i64..5).prop_map(|(from, steps)| {
            let mut r = Table::new();
            r.insert("from".into(), Value::Float(from));
            r.insert("to".into(), Value::Float(from * 1.5));
            r.insert("steps".into(), Value::Integer(steps + 1));
            Value::Table(r)
        }),
        1 => field(),
    ];
    (sections, proptest::option::weighted(0.8, speed)).prop_map(|(sections, speed)| {
        let mut t = Table::new();
        for (name, fields, present) in sections {
            if name.is_empty() {
                t.extend(fields);
            } else if present || (name == "axes" && speed.is_some()) {
                t.insert(name.to_string(), Value::Table(fields.into_iter().collect()));
            }
        }
        if let (Some(v), Some(Value::Table(axes))) = (speed, t.get_mut("axes")) {
            axes.insert("speed_rad_s".into(), v);
        }
        t
    })
}

/// The shipped specs.
fn shipped() -> &'static [(String, String)] {
    static SPECS: OnceLock<Vec<(String, String)>> = OnceLock::new();
    SPECS.get_or_init(|| {
        let mut v: Vec<_> = std::fs::read_dir("sweeps")
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "toml"))
            // `fit_*.toml` are fit files (`sweep-gpu fit`), not sweep specs.
            .filter(|p| !p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("fit_")))
            .map(|p| (p.display().to_string(), std::fs::read_to_string(&p).unwrap()))
            .collect();
        v.sort();
        assert!(v.len() >= 5, "the sweeps/ specs");
        v
    })
}

/// One change to a parsed spec: at the `pick`-th (modulo) key path, by `op`.
#[derive(Debug, Clone)]
enum Mutation {
    Remove(usize),
    Replace(usize, Value),
    Scale(usize, f64),
    Insert(usize, String, Value),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        any::<usize>().prop_map(Mutation::Remove),
        (any::<usize>(), field()).prop_map(|(i, v)| Mutation::Replace(i, v)),
        (any::<usize>(), prop::sample::select(vec![-1.0, 0.0, 1e-9, 0.5, 2.0, 10.0, 1e3, 1e9, f64::NAN]))
            .prop_map(|(i, f)| Mutation::Scale(i, f)),
        (any::<usize>(), key(), field()).prop_map(|(i, k, v)| Mutation::Insert(i, k, v)),
    ]
}

/// The key paths of a table (a section and its keys; inline tables one level further).
fn paths(t: &Table) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    for (k, v) in t {
        out.push(vec![k.clone()]);
        if let Value::Table(s) = v {
            for (k2, v2) in s {
                out.push(vec![k.clone(), k2.clone()]);
                if let Value::Table(r) = v2 {
                    out.extend(r.keys().map(|k3| vec![k.clone(), k2.clone(), k3.clone()]));
                }
            }
        }
    }
    out
}

/// The table holding the last element of `path`.
fn parent<'t>(t: &'t mut Table, path: &[String]) -> Option<&'t mut Table> {
    let mut cur = t;
    for k in &path[..path.len() - 1] {
        cur = cur.get_mut(k)?.as_table_mut()?;
    }
    Some(cur)
}

fn mutate(t: &mut Table, m: &Mutation) {
    let ps = paths(t);
    if ps.is_empty() {
        return;
    }
    let pick = |i: usize| ps[i % ps.len()].clone();
    match m {
        Mutation::Remove(i) => {
            let p = pick(*i);
            if let Some(parent) = parent(t, &p) {
                parent.remove(p.last().unwrap());
            }
        }
        Mutation::Replace(i, v) => {
            let p = pick(*i);
            if let Some(parent) = parent(t, &p) {
                parent.insert(p.last().unwrap().clone(), v.clone());
            }
        }
        Mutation::Scale(i, f) => {
            let p = pick(*i);
            if let Some(slot) = parent(t, &p).and_then(|parent| parent.get_mut(p.last().unwrap())) {
                *slot = match &*slot {
                    Value::Integer(n) if f.fract() == 0.0 && f.abs() < 1e18 => {
                        Value::Integer(n.saturating_mul(*f as i64))
                    }
                    Value::Integer(n) => Value::Float(*n as f64 * f),
                    Value::Float(x) => Value::Float(*x * f),
                    other => other.clone(),
                };
            }
        }
        Mutation::Insert(i, k, v) => {
            let p = pick(*i);
            match parent(t, &p).and_then(|parent| parent.get_mut(p.last().unwrap())) {
                Some(Value::Table(s)) => {
                    s.insert(k.clone(), v.clone());
                }
                _ => {
                    t.insert(k.clone(), v.clone());
                }
            }
        }
    }
}

/// A text-level change: delete, duplicate or insert at character positions.
#[derive(Debug, Clone)]
enum Edit {
    Delete(usize, usize),
    DuplicateLine(usize),
    Insert(usize, String),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (any::<usize>(), 0usize..40).prop_map(|(a, n)| Edit::Delete(a, n)),
        any::<usize>().prop_map(Edit::DuplicateLine),
        (
            any::<usize>(),
            prop_oneof![
                ".{1,4}",
                prop::sample::select(vec!["=", "[", "]", "\"", "\n", "{", ","]).prop_map(String::from)
            ]
        )
            .prop_map(|(a, s)| Edit::Insert(a, s)),
    ]
}

fn apply(text: &str, e: &Edit) -> String {
    let chars: Vec<char> = text.chars().collect();
    let at = |i: usize| i % (chars.len() + 1);
    match e {
        Edit::Delete(a, n) => {
            let a = at(*a);
            let b = (a + n).min(chars.len());
            chars[..a].iter().chain(&chars[b..]).collect()
        }
        Edit::DuplicateLine(i) => {
            let lines: Vec<&str> = text.lines().collect();
            if lines.is_empty() {
                return text.to_string();
            }
            let i = i % lines.len();
            let mut out: Vec<&str> = lines[..=i].to_vec();
            out.extend(&lines[i..]);
            out.join("\n")
        }
        Edit::Insert(a, s) => {
            let a = at(*a);
            chars[..a].iter().copied().chain(s.chars()).chain(chars[a..].iter().copied()).collect()
        }
    }
}

/// A generous budget, so that the library's verdict does not depend on the machine.
const LIMIT: MemoryLimit = MemoryLimit { bytes: 1 << 40, source: LimitSource::Flag };

/// What the library says of `text`: parse, then (CPU backend) count, estimate and, for a small
/// plan, check and build it. Asserts the properties of both outcomes; `Err` carries the message.
fn judge(text: &str) -> Result<Result<Spec, String>, TestCaseError> {
    let spec = match parse(text, PATH) {
        Ok(s) => s,
        Err(e) => {
            let msg = e.to_string();
            prop_assert!(msg.starts_with(PATH) || msg.starts_with("cannot read"), "{msg}");
            prop_assert!(msg.len() < 1500, "{} characters: {msg}", msg.len());
            if let SpecError::Input { source, .. } = &e {
                prop_assert!(msg.contains(&format!("invalid `{}`", source.key)), "{msg}");
                prop_assert_eq!(msg.matches("invalid `").count(), 1, "{}", msg);
            }
            return Ok(Err(msg));
        }
    };
    let mut spec = spec;
    spec.backend = BackendChoice::Cpu;
    // Round trip: the resolved spec as TOML parses back to itself.
    let again =
        parse(&spec.to_toml(), "rt.toml").map_err(|e| TestCaseError::fail(format!("{e}\n{}", spec.to_toml())))?;
    let mut again = again;
    again.backend = BackendChoice::Cpu;
    prop_assert_eq!(&again, &spec);
    let shape = engine::PlanShape::of(&spec).map_err(|e| TestCaseError::fail(e.to_string()))?;
    prop_assert_eq!(shape.base_lanes, engine::base_lanes(&spec) as u64);
    prop_assert!(shape.jobs().is_some_and(|n| n <= 2 * sweep_gpu::spec::MAX_POINTS as u64));
    let estimate = limits::estimate(&spec, limits::CHUNK_BUDGET_BYTES, 2);
    if spec.n_points() <= 256 {
        let checked = check::check_limited(&spec, &LIMIT);
        if let Err(e) = &checked {
            let input = e.chain().any(|c| c.is::<sweep_gpu::error::InputError>());
            prop_assert!(input, "check failed with a non-input error: {e:#}");
            return Ok(Err(e.to_string()));
        }
        prop_assert!(estimate.is_ok());
        let schedule = engine::schedule(&spec);
        let totals = check::plan_totals(&spec, &schedule).unwrap();
        let lanes = engine::plan(&spec);
        prop_assert!(engine::validate_plan(&lanes).is_ok());
        prop_assert_eq!(totals.steps(), engine::total_steps(&lanes, &schedule));
        prop_assert_eq!(totals.rows, lanes.iter().map(|l| l.jobs.len() as u64).sum::<u64>());
    }
    Ok(Ok(spec))
}

/// A runner of `cases` cases (times `SWEEP_GPU_FUZZ_SCALE`, default 1) from a fixed seed, so
/// that the suite is repeatable; `SWEEP_GPU_FUZZ_RANDOM=1` draws a fresh seed each run.
fn runner(cases: u32) -> TestRunner {
    let scale = std::env::var("SWEEP_GPU_FUZZ_SCALE").ok().and_then(|s| s.parse::<u32>().ok()).unwrap_or(1);
    let config = Config {
        cases: cases.saturating_mul(scale.max(1)),
        failure_persistence: None,
        max_shrink_iters: 256,
        ..Config::default()
    };
    if std::env::var_os("SWEEP_GPU_FUZZ_RANDOM").is_some() {
        TestRunner::new(config)
    } else {
        let rng = proptest::test_runner::TestRng::deterministic_rng(config.rng_algorithm);
        TestRunner::new_with_rng(config, rng)
    }
}

#[test]
fn arbitrary_toml_is_accepted_or_rejected_with_an_input_error() {
    let strategy = btree_map(key(), value(), 0..8).prop_map(|m| m.into_iter().collect::<Table>());
    runner(400)
        .run(&strategy, |t| {
            let Ok(text) = toml::to_string(&t) else { return Ok(()) };
            judge(&text).map(|_| ())
        })
        .unwrap();
    // And text that is barely TOML at all.
    runner(300).run(&".{0,80}", |text| judge(&text).map(|_| ())).unwrap();
}

#[test]
fn spec_shaped_tables_with_wrong_and_extreme_values() {
    let accepted = Cell::new(0);
    runner(600)
        .run(&spec_like(), |t| {
            let Ok(text) = toml::to_string(&t) else { return Ok(()) };
            if judge(&text)?.is_ok() {
                accepted.set(accepted.get() + 1);
            }
            Ok(())
        })
        .unwrap();
    // The generator reaches valid specs now and then (a spec needs only axes.speed_rad_s).
    assert!(accepted.get() > 0, "no generated spec was accepted");
}

#[test]
fn mutations_of_the_shipped_specs() {
    let specs = shipped();
    for (path, text) in specs {
        assert!(judge(text).unwrap().is_ok(), "{path} itself must pass");
    }
    let strategy = (0..specs.len(), vec(mutation(), 1..4));
    let outcomes = Cell::new((0, 0));
    runner(600)
        .run(&strategy, |(i, ms)| {
            let mut t: Table = specs[i].1.parse().unwrap();
            for m in &ms {
                mutate(&mut t, m);
            }
            let Ok(text) = toml::to_string(&t) else { return Ok(()) };
            let (ok, err) = outcomes.get();
            match judge(&text)? {
                Ok(_) => outcomes.set((ok + 1, err)),
                Err(_) => outcomes.set((ok, err + 1)),
            }
            Ok(())
        })
        .unwrap();
    let (ok, err) = outcomes.get();
    assert!(ok > 0 && err > 0, "both outcomes reached: {ok} accepted, {err} rejected");
    let strategy = (0..specs.len(), vec(edit(), 1..4));
    runner(400)
        .run(&strategy, |(i, edits)| {
            let text = edits.iter().fold(specs[i].1.clone(), |t, e| apply(&t, e));
            judge(&text).map(|_| ())
        })
        .unwrap();
}

#[test]
fn through_the_cli_a_sample_exits_0_or_2_as_the_library_decides() {
    let dir = tempfile::tempdir().unwrap();
    let specs = shipped();
    let file = dir.path().join("fuzz.toml");
    let exe = assert_cmd::cargo::cargo_bin("sweep-gpu");
    let strategy = (0..specs.len(), vec(mutation(), 1..3));
    let codes = RefCell::new(Vec::new());
    runner(16)
        .run(&strategy, |(i, ms)| {
            let mut t: Table = specs[i].1.parse().unwrap();
            for m in &ms {
                mutate(&mut t, m);
            }
            // The CLI's `check` uses the spec's backend: keep it on the CPU (no GPU probe).
            t.insert("backend".into(), Value::String("cpu".into()));
            let Ok(text) = toml::to_string(&t) else { return Ok(()) };
            std::fs::write(&file, &text).unwrap();
            let out =
                std::process::Command::new(&exe).args(["check", "--memory-limit", "1T"]).arg(&file).output().unwrap();
            let code = out.status.code();
            let err = String::from_utf8_lossy(&out.stderr);
            let library = match parse(&text, PATH) {
                Ok(spec) => check::check_limited(&spec, &LIMIT).map(|_| ()).map_err(|e| e.to_string()),
                Err(e) => Err(e.to_string()),
            };
            match &library {
                Ok(()) => prop_assert_eq!(code, Some(0), "{}", err),
                Err(msg) => {
                    prop_assert_eq!(code, Some(2), "{}", err);
                    prop_assert!(err.starts_with("error: ") && err.lines().count() <= 4, "{}", err);
                    let first = msg.lines().next().unwrap_or_default().replace(PATH, "");
                    prop_assert_eq!(err.matches(first.as_str()).count(), 1, "once: {}", err);
                }
            }
            codes.borrow_mut().push(code);
            Ok(())
        })
        .unwrap();
    let codes = codes.into_inner();
    assert!(codes.contains(&Some(2)), "the sample holds a rejection: {codes:?}");
}
