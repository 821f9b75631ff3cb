//! Initial-condition ensembles (`[initial]`, src/ensemble.rs): coexisting attractors in the
//! hard-spring hysteresis band agree with run-up and run-down, one attractor and a uniform
//! basin below it, the same results on both CPU paths and thread counts, and the files.

mod common;
use common::{rel, spec};
use sweep_gpu::engine::cpu::CpuBackend;
use sweep_gpu::engine::simd::CpuSimdBackend;
use sweep_gpu::engine::{self, Backend, PointResult};
use sweep_gpu::spec::{Direction, Spec, Start};

/// Plans, runs and summarises `spec` on `backend` and assigns the attractors.
fn run(spec: &Spec, backend: &dyn Backend) -> Vec<PointResult> {
    let mut res = common::run(spec, backend);
    sweep_gpu::ensemble::assign(&mut res, spec);
    res
}

/// The larger half peak-to-peak of x and y, µm.
fn amp_um(r: &PointResult) -> f64 {
    let s = r.steady.as_ref().expect("a finished point");
    s.x.half_peak_to_peak.unwrap().max(s.y.half_peak_to_peak.unwrap()) * 1e6
}

/// The Hertz rotor at the paper's defaults (2δ0 = 20 µm, e = 20 µm, m = 500 kg): its
/// hysteresis band runs from about 550 to 950 rad/s (tests/jumps.rs).
fn hertz(top: &str, body: &str) -> Spec {
    spec(&format!("{top}\n[laws]\nenabled = [\"hertz\"]\n{body}\n[output]\ndir = \"unused\"\n"))
}

#[test]
fn a_speed_where_run_up_and_run_down_differ_has_two_coexisting_attractors() {
    // Run-up to 800 rad/s rides the large branch, run-down to it the small one.
    let up = hertz(
        "mode = \"continuation\"\ndirection = \"up\"",
        "[axes]\nspeed_rad_s = { from = 300, to = 800, steps = 11 }",
    );
    let down = hertz(
        "mode = \"continuation\"\ndirection = \"down\"",
        "[axes]\nspeed_rad_s = { from = 800, to = 1200, steps = 9 }",
    );
    let b = CpuSimdBackend::new();
    let at_800 = |res: &[PointResult], d: Direction| {
        amp_um(res.iter().find(|r| r.direction == d && r.job.point.speed_rad_s == 800.0).unwrap())
    };
    let (a_up, a_down) = (at_800(&run(&up, &b), Direction::Up), at_800(&run(&down, &b), Direction::Down));
    assert!(a_up > 4.0 * a_down, "run-up {a_up} µm, run-down {a_down} µm");
    // The ensemble at 800 rad/s: the equilibrium start falls to the small orbit, the in-phase
    // synchronous orbit of 650 µm settles on the large one.
    let ens =
        hertz("", "[axes]\nspeed_rad_s = 800\n[initial]\nstates = [\"equilibrium\", \"orbit\"]\norbit_radius_um = 650");
    let res = run(&ens, &b);
    assert_eq!(res.len(), 2);
    assert_eq!(res[0].job.point.start, Start::Equilibrium);
    assert_eq!(res[1].job.point.start, Start::Orbit { radius_um: 650.0 });
    for r in &res {
        assert!(r.settled(), "{:?}", r.job.point);
        assert_eq!(r.coexisting, Some(2));
    }
    // Ids by increasing amplitude; each attractor is the branch continuation finds.
    assert_eq!((res[0].attractor, res[1].attractor), (Some(0), Some(1)));
    let (small, large) = (amp_um(&res[0]), amp_um(&res[1]));
    assert!(rel(small, a_down) < 1e-2, "small attractor {small} µm, run-down {a_down} µm");
    assert!(rel(large, a_up) < 1e-2, "large attractor {large} µm, run-up {a_up} µm");
}

#[test]
fn below_the_band_every_start_ends_on_one_attractor_and_the_basin_is_uniform() {
    let dir = tempfile::tempdir().unwrap();
    let text = format!(
        "name = \"below\"\n[laws]\nenabled = [\"hertz\"]\n[axes]\nspeed_rad_s = 300\n[initial]\n\
         states = [\"equilibrium\", \"orbit\"]\norbit_radius_um = 650\n\
         basin_x0_um = {{ from = -100, to = 100, steps = 3 }}\nbasin_y0_um = [-100, 0, 100]\n\
         [output]\ndir = \"{}\"\nspectra = false\npoincare = false\n",
        dir.path().join("out").display()
    );
    let spec = spec(&text);
    assert_eq!(spec.starts().len(), 11);
    sweep_gpu::sweep::run_on(&spec, Box::new(CpuSimdBackend::new()), Vec::new(), true, 1 << 30).unwrap();
    let out = dir.path().join("out");
    let read = |f: &str| {
        let mut r = csv::Reader::from_path(out.join(f)).unwrap();
        let h: Vec<String> = r.headers().unwrap().iter().map(str::to_string).collect();
        let rows: Vec<Vec<String>> = r.records().map(|x| x.unwrap().iter().map(str::to_string).collect()).collect();
        (h, rows)
    };
    let (h, rows) = read("points.csv");
    let col = |name: &str| h.iter().position(|c| c == name).unwrap();
    assert_eq!(h[h.len() - 3..], ["initial_state", "attractor_id", "coexisting"]);
    assert_eq!(rows.len(), 11);
    assert_eq!(rows[0][col("initial_state")], "equilibrium");
    assert_eq!(rows[1][col("initial_state")], "orbit");
    assert_eq!(rows[2][col("initial_state")], "x0=-100;y0=-100");
    let amps: Vec<f64> = rows.iter().map(|r| r[col("x_half_p2p_um")].parse().unwrap()).collect();
    for r in &rows {
        assert_eq!((r[col("settled")].as_str(), r[col("attractor_id")].as_str()), ("true", "0"), "{r:?}");
        assert_eq!(r[col("coexisting")], "1");
    }
    // One orbit, the 27.6 µm of the continuation curve at 300 rad/s, from every start.
    assert!(amps.iter().all(|a| rel(*a, amps[0]) < 1e-2 && (25.0..30.0).contains(a)), "{amps:?}");
    let (h, cells) = read("basins.csv");
    assert_eq!(h, sweep_gpu::format::BASINS_COLUMNS);
    assert_eq!(cells.len(), 9);
    let at = |r: &Vec<String>, c: &str| r[h.iter().position(|x| x == c).unwrap()].clone();
    assert!(cells.iter().all(|r| at(r, "attractor_id") == "0" && at(r, "coexisting") == "1"));
    assert_eq!(
        (at(&cells[5], "ix"), at(&cells[5], "iy"), at(&cells[5], "x0_um")),
        ("2".into(), "1".into(), "100".into())
    );
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert!(manifest["files"].as_array().unwrap().iter().any(|f| f["path"] == "basins.csv"));
    // The Parquet twins (a small run: `output.format = "auto"` writes both) hold the same values,
    // the ensemble's columns and the basin grid's included.
    for (csv, parquet) in [("points.csv", "points.parquet"), ("basins.csv", "basins.parquet")] {
        let text = sweep_gpu::columnar::csv_text(&out.join(parquet)).unwrap();
        assert!(text == std::fs::read(out.join(csv)).unwrap(), "{parquet} does not hold the values of {csv}");
        assert!(manifest["files"].as_array().unwrap().iter().any(|f| f["path"] == parquet), "{parquet} not listed");
    }
    let figure = out.join("figures/basins_hertz_300rad_s_clearance-20_eccentricity-20_mass-500.png");
    assert!(figure.is_file(), "no basin figure");
}

/// Two speeds around the band's top, both laws, named starts and a 2 × 2 grid: fixed
/// transients keep the run short; the paths must agree bit for bit regardless.
const SMALL: &str = r#"
[laws]
enabled = ["hertz", "cubic"]
[axes]
speed_rad_s = [700, 800]
[initial]
states = ["equilibrium", "orbit"]
orbit_radius_um = 650
x0_um = [10]
y0_um = [-5]
vx0_mm_s = [20]
vy0_mm_s = [0]
basin_x0_um = [-200, 200]
basin_y0_um = [-200, 200]
[integration]
transient_revs = 128
[output]
dir = "unused"
"#;

/// A result as text without its backend name (NaN-safe equality).
fn text(mut r: PointResult) -> String {
    r.backend.clear();
    format!("{r:?}")
}

#[test]
fn ensembles_are_identical_on_both_cpu_paths_and_with_one_or_two_threads() {
    let spec = spec(SMALL);
    assert_eq!(spec.starts().len(), 7);
    let pool = |n| rayon::ThreadPoolBuilder::new().num_threads(n).build().unwrap();
    let scalar: Vec<String> = pool(2).install(|| run(&spec, &CpuBackend)).into_iter().map(text).collect();
    let simd1: Vec<String> = pool(1).install(|| run(&spec, &CpuSimdBackend::new())).into_iter().map(text).collect();
    let simd2: Vec<String> = pool(2).install(|| run(&spec, &CpuSimdBackend::new())).into_iter().map(text).collect();
    assert_eq!(scalar.len(), 28);
    for i in 0..scalar.len() {
        assert_eq!(scalar[i], simd1[i], "row {i}: scalar vs vectorised");
        assert_eq!(simd1[i], simd2[i], "row {i}: 1 vs 2 threads");
    }
    // The explicit start reached the backends: x0 = 10 µm, vx0 = 20 mm/s.
    let lanes = engine::plan(&spec);
    let j = &lanes[2].jobs[0];
    assert_eq!(j.start_state(), [10.0 * 1e-6, -5.0 * 1e-6, 20.0 * 1e-3, 0.0]);
}

#[test]
fn the_attractor_rule_tells_apart_motion_and_amplitude_and_skips_unsettled_points() {
    let spec = spec(SMALL);
    let mut res = run(&spec, &CpuSimdBackend::new());
    // Per parameter set: ids are 0.. by amplitude, shared by matching points only.
    for set in res.chunks(7) {
        let n = set[0].coexisting.unwrap();
        let ids: Vec<u32> = set.iter().filter_map(|r| r.attractor).collect();
        assert_eq!(ids.iter().max().map_or(0, |m| m + 1), n);
        for a in set.iter().filter(|r| r.attractor.is_some()) {
            for b in set.iter().filter(|r| r.attractor.is_some()) {
                let same = a.motion() == b.motion() && rel(amp_um(a), amp_um(b)) < 2e-2;
                if a.attractor == b.attractor {
                    assert!(same, "{:?} {:?}", a.job.point, b.job.point);
                }
            }
        }
        let first = |k: u32| set.iter().find(|r| r.attractor == Some(k)).map(amp_um).unwrap();
        for k in 1..n {
            assert!(first(k - 1) < first(k), "ids by increasing amplitude");
        }
    }
    // An unsettled point gets no id and does not count.
    res[0].settle_end = sweep_gpu::engine::SettleEnd::Cap;
    sweep_gpu::ensemble::assign(&mut res, &spec);
    assert_eq!(res[0].attractor, None);
}

#[test]
fn gpu_f64_ensembles_match_the_cpu_and_find_the_same_attractors() {
    let Some(ctx) = sweep_gpu::gpu::context::test_context(true) else { return };
    // Fixed transients: both backends record the same revolutions.
    let spec = spec(&SMALL.replace("transient_revs = 128", "transient_revs = 192\nsettle = \"fixed\""));
    let gpu = sweep_gpu::engine::gpu::GpuBackend::new(ctx, sweep_gpu::model::Precision::F64);
    let (g, c) = (run(&spec, &gpu), run(&spec, &CpuBackend));
    assert_eq!(g.len(), c.len());
    let mut worst = 0.0f64;
    for (g, c) in g.iter().zip(&c) {
        assert_eq!(g.job.point, c.job.point);
        assert!(g.backend.starts_with("gpu:") && g.failure.is_none() && c.failure.is_none());
        let (gs, cs) = (g.steady.unwrap(), c.steady.unwrap());
        let scale = amp_um(c) * 1e-6;
        for (a, b) in [(gs.x, cs.x), (gs.y, cs.y)] {
            worst = worst.max((a.half_peak_to_peak.unwrap() - b.half_peak_to_peak.unwrap()).abs() / scale);
            worst = worst.max((a.mean.unwrap() - b.mean.unwrap()).abs() / scale);
        }
        assert_eq!((g.attractor, g.coexisting), (c.attractor, c.coexisting), "{:?}", c.job.point);
    }
    assert!(worst < 1e-9, "worst relative difference {worst:.3e}");
    // The band's top speed is bistable for both laws on both backends.
    assert!(c.chunks(7).skip(1).step_by(2).all(|set| set[0].coexisting == Some(2)));
}

/// The error message of spec `text` (it must be rejected).
fn rejected(text: &str) -> String {
    match sweep_gpu::spec::parse(text, "t.toml") {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn bad_initial_sections_are_errors_naming_key_value_and_what_is_allowed() {
    let with = |top: &str, initial: &str| format!("{top}\n[axes]\nspeed_rad_s = 500\n[initial]\n{initial}\n");
    for (text, key, says) in [
        (
            with("mode = \"continuation\"", "states = [\"orbit\"]"),
            "initial",
            "only allowed with mode = \"independent\"",
        ),
        (with("", "states = [\"run-up\"]"), "initial.states", "\"equilibrium\", \"orbit\""),
        (with("", "states = [\"orbit\"]"), "initial.orbit_radius_um", "required with \"orbit\""),
        (with("", "states = [\"orbit\"]\norbit_radius_um = -3"), "initial.orbit_radius_um", "(0, 10000]"),
        (with("", "states = [\"equilibrium\"]\norbit_radius_um = 3"), "initial.orbit_radius_um", "only allowed"),
        (with("", "x0_um = [1, 2]\ny0_um = [1]"), "initial.y0_um", "as many values as initial.x0_um (2)"),
        (with("", "x0_um = [1]"), "initial.y0_um", "required with initial.x0_um"),
        (with("", "x0_um = [1]\ny0_um = [1]\nvx0_mm_s = [1, 2]"), "initial.vx0_mm_s", "as many values"),
        (with("", "basin_x0_um = { from = -10, to = 10, steps = 3 }"), "initial.basin_y0_um", "required"),
        (with("", "basin_x0_um = [1, 1]\nbasin_y0_um = [0]"), "initial.basin_x0_um", "distinct"),
        (with("", "basin_x0_um = [1]\nbasin_y0_um = [2e4]"), "initial.basin_y0_um", "from -10000 to 10000"),
        (with("", "states = [\"equilibrium\"]\nattractor_tol = 2"), "initial.attractor_tol", "(0, 1)"),
        (with("", "attractor_tol = 0.1"), "initial", "needs at least one of"),
        (with("", "orbit_radius = 3"), "initial.orbit_radius", "did you mean `initial.orbit_radius_um`"),
    ] {
        let msg = rejected(&text);
        assert!(msg.contains(key) && msg.contains(says), "{msg}\n---\n{text}");
    }
    // The grid counts towards the size limit.
    let msg = rejected(&with(
        "",
        "basin_x0_um = { from = -1, to = 1, steps = 10000 }\nbasin_y0_um = { from = -1, to = 1, steps = 10000 }",
    ));
    assert!(msg.contains("10000 initial states") || msg.contains("100000000 initial states"), "{msg}");
}

#[test]
fn an_initial_section_round_trips_through_the_resolved_toml() {
    let s = spec(SMALL);
    let again = sweep_gpu::spec::parse(&s.to_toml(), "rt.toml").unwrap();
    assert_eq!(again, s);
    assert_eq!(again.starts(), s.starts());
    assert_eq!(s.starts()[3], Start::Grid { x_um: -200.0, y_um: -200.0, ix: 0, iy: 0 });
    assert_eq!(s.starts()[4], Start::Grid { x_um: 200.0, y_um: -200.0, ix: 1, iy: 0 });
}

#[test]
fn chunks_hold_whole_ensembles_so_small_chunks_change_no_byte() {
    let dir = tempfile::tempdir().unwrap();
    let files = |chunk_lanes: Option<usize>, name: &str| {
        let out = dir.path().join(name);
        let text = format!(
            "name = \"{name}\"\n[laws]\nenabled = [\"hertz\"]\n[axes]\nspeed_rad_s = [300, 800]\n[initial]\n\
             states = [\"equilibrium\", \"orbit\"]\norbit_radius_um = 650\nbasin_x0_um = [-300, 300]\nbasin_y0_um = 0\n\
             [output]\ndir = \"{}\"\nfigures = false\npoincare = false\n",
            out.display()
        );
        let opts = sweep_gpu::sweep::RunOptions { quiet: true, chunk_lanes, ..Default::default() };
        sweep_gpu::sweep::run_on_with(&spec(&text), Box::new(CpuSimdBackend::new()), None, Vec::new(), &opts).unwrap();
        let manifest: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
        let read = |f: &str| std::fs::read_to_string(out.join(f)).unwrap();
        (read("points.csv"), read("basins.csv"), manifest["chunks"].clone())
    };
    let (points, basins, chunks) = files(None, "whole");
    let (points3, basins3, chunks3) = files(Some(3), "small");
    // Three lanes per chunk become one ensemble of four.
    assert_eq!((chunks["chunks"].as_u64(), chunks3["lanes_per_chunk"].as_u64()), (Some(1), Some(4)));
    assert_eq!(chunks3["chunks"].as_u64(), Some(2));
    assert_eq!(points, points3);
    assert_eq!(basins, basins3);
    // 800 rad/s is bistable, 300 rad/s is not.
    let coexisting: Vec<&str> = points.lines().skip(1).map(|l| l.rsplit(',').next().unwrap()).collect();
    assert_eq!(coexisting, ["1", "1", "1", "1", "2", "2", "2", "2"]);
}

#[test]
fn an_ensemble_too_large_for_one_chunk_in_memory_is_an_input_error_naming_initial() {
    use sweep_gpu::limits::{fit, LimitSource, MemoryLimit};
    let text = "[axes]\nspeed_rad_s = [500, 800]\n[initial]\nbasin_x0_um = { from = -500, to = 500, steps = 100 }\n\
                basin_y0_um = { from = -500, to = 500, steps = 100 }\n[output]\ndir = \"unused\"\n";
    let s = spec(text);
    // 10^4 starts of about 37 KiB each: 380 MiB per ensemble, over a 64 MiB limit.
    let tight = MemoryLimit { bytes: 64 << 20, source: LimitSource::Flag };
    let e = fit(&s, &tight, 4 << 30, 2).unwrap_err();
    assert_eq!(e.key, "initial", "{e}");
    assert!(e.value.contains("10000 initial states"), "{e}");
    // With room, a chunk is whole ensembles.
    let roomy = MemoryLimit { bytes: 1 << 40, source: LimitSource::Flag };
    let m = fit(&s, &roomy, 500 << 20, 2).unwrap();
    assert_eq!(m.chunk_points % 10_000, 0, "{m:?}");
}

#[test]
fn the_maps_of_an_ensemble_run_are_those_of_its_first_initial_state() {
    let dir = tempfile::tempdir().unwrap();
    let figures = |name: &str, initial: &str| {
        let out = dir.path().join(name);
        let text = format!(
            "name = \"{name}\"\n[laws]\nenabled = [\"hertz\"]\n[axes]\nspeed_rad_s = [300, 800]\nclearance_um = [20, 40]\n\
             {initial}\n[output]\ndir = \"{}\"\npoincare = false\n",
            out.display()
        );
        sweep_gpu::sweep::run_on(&spec(&text), Box::new(CpuSimdBackend::new()), Vec::new(), true, 1 << 30).unwrap();
        let mut files: Vec<(String, Vec<u8>)> = std::fs::read_dir(out.join("figures"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .map(|p| (p.file_name().unwrap().to_string_lossy().into_owned(), std::fs::read(&p).unwrap()))
            .collect();
        files.sort();
        files
    };
    let plain = figures("plain", "");
    let ensemble = figures("ensemble", "[initial]\nstates = [\"equilibrium\", \"orbit\"]\norbit_radius_um = 650");
    let names = |v: &[(String, Vec<u8>)]| v.iter().map(|(f, _)| f.clone()).collect::<Vec<_>>();
    assert!(plain.iter().any(|(f, _)| f.starts_with("amplitude_x_speed-clearance")), "{:?}", names(&plain));
    assert_eq!(names(&plain), names(&ensemble));
    for ((f, a), (_, b)) in plain.iter().zip(&ensemble) {
        assert!(a == b, "{f} differs");
    }
}
