//! Harmonic balance (docs/model.md §10) against a closed form, the time integrator, a finer
//! truncation of itself and the refined jumps of a continuation; and its spec keys.

use std::path::Path;
use sweep_gpu::hb::{self, Basis, Cover, Problem, Solution};
use sweep_gpu::integrate::Trajectory;
use sweep_gpu::model::{ContactLaw, System};

/// The paper's rotor (Fig. 9's, 2δ0 = 20 µm) with `law`.
fn fig9_rotor(law: ContactLaw) -> System {
    System::paper_default(law)
}

/// Newton from the static equilibrium at `speed_rad_s` with `(h1, h2)` harmonics.
fn solve_from_rest(sys: &System, h: (u32, u32), speed_rad_s: f64) -> (Problem, Solution) {
    let p = Problem::new(*sys, Basis::new(h.0, h.1, 4), Cover::default());
    let eq = sweep_gpu::statics::equilibrium(sys, 0.0).unwrap();
    let s = p.solve(&p.at_rest(eq.x_m, eq.y_m), speed_rad_s, 1e-10, 40).unwrap();
    (p, s)
}

/// The half peak-to-peak of x and y (µm) on a fine grid of the torus.
fn torus_half_p2p(p: &Problem, s: &Solution) -> (f64, f64) {
    let o = hb::observe(p, &Basis::on_grid(p.basis.h1, p.basis.h2, 1024, 128), s);
    (o.x_half_p2p_um, o.y_half_p2p_um)
}

/// The time integrator started on the torus: after `skip` revolutions, the half peak-to-peak of
/// x and y over `record` revolutions (µm), and the largest distance from the torus (µm).
fn integrated(sys: &System, p: &Problem, s: &Solution, skip: u64, record: u64) -> (f64, f64, f64) {
    let (start, _) = hb::stability::state_at(p, s, 0.0);
    let mut tr = Trajectory::new(sys, s.speed_rad_s, 256, start);
    tr.run(skip, |_| {}).unwrap();
    let h = tr.step_s();
    let (mut lo, mut hi, mut dev) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2], 0.0f64);
    tr.run(record, |v| {
        let (on, _) = hb::stability::state_at(p, s, (v.rev as f64 * 256.0 + v.step as f64) * h);
        dev = dev.max((v.state[0] - on[0]).hypot(v.state[1] - on[1]));
        for d in 0..2 {
            lo[d] = lo[d].min(v.state[d]);
            hi[d] = hi[d].max(v.state[d]);
        }
    })
    .unwrap();
    (0.5e6 * (hi[0] - lo[0]), 0.5e6 * (hi[1] - lo[1]), 1e6 * dev)
}

#[test]
fn a_preloaded_linear_bearing_matches_the_closed_form() {
    // Per-ball force ce·δ with the balls preloaded by 200 µm: every ball stays in contact for
    // sag plus amplitude below that, and Σ cos² = Nb/2 makes the stiffness Nb·ce/2 in every direction,
    // so the rotor is the linear oscillator m ẍ + c ẋ + k x = m e ω² cos ωt (and + m g in y).
    let ce = 3.67e7;
    let mut sys = System::paper_default(ContactLaw::Cubic { a: 0.0, b: 0.0, c: ce });
    sys.radial_clearance_m = -400e-6;
    let (m, c, e, g) =
        (sys.rotor.mass_kg, sys.rotor.damping_n_s_per_m, sys.rotor.eccentricity_m, sys.rotor.gravity_m_s2);
    let k = sys.bearing.n_balls as f64 * ce / 2.0;
    for w in [150.0, 380.0, 700.0] {
        let p = Problem::new(sys, Basis::new(3, 2, 4), Cover::default());
        let s = p.solve(&vec![0.0; p.len()], w, 1e-12, 10).unwrap();
        let amp = e * w * w / ((k / m - w * w).powi(2) + (c / m * w).powi(2)).sqrt();
        let o = hb::observe(&p, &Basis::on_grid(3, 2, 64, 16), &s);
        assert!((o.x_amp_1x_um * 1e-6 / amp - 1.0).abs() < 1e-9, "{w}: |X| {} vs {amp}", o.x_amp_1x_um * 1e-6);
        // The mean sag m g / k, and no ball-pass response: the stiffness does not vary.
        let per = p.basis.per_dof();
        assert!((s.u[per] / (m * g / k) - 1.0).abs() < 1e-9, "{w}: sag {}", s.u[per]);
        assert!(o.x_amp_vc_um < 1e-9 * o.x_amp_1x_um, "{w}: VC amplitude {} µm", o.x_amp_vc_um);
        // The phase: x = Re(X e^{iωt}) with X = e ω² / (k/m − ω² + i c ω/m).
        let (re, im) = (k / m - w * w, c / m * w);
        let (xa, xb) = (e * w * w * re / (re * re + im * im), e * w * w * im / (re * re + im * im));
        let i = p.basis.harmonics.iter().position(|&h| h == (1, 0)).unwrap();
        assert!((s.u[2 * i - 1] - xa).abs() < 1e-9 * amp && (s.u[2 * i] - xb).abs() < 1e-9 * amp, "{w}: phase");
    }
}

#[test]
fn stable_tori_match_the_time_integrator_for_both_laws() {
    for law in [ContactLaw::PAPER_HERTZ, ContactLaw::PAPER_CUBIC] {
        let sys = fig9_rotor(law);
        for w in [50.0, 200.0] {
            let (p, s) = solve_from_rest(&sys, (8, 8), w);
            let (hx, hy) = torus_half_p2p(&p, &s);
            let (ix, iy, dev) = integrated(&sys, &p, &s, 200, 64);
            let name = law.name();
            assert!((hx / ix - 1.0).abs() < 1e-3, "{name} {w}: x {hx} µm by HB, {ix} µm integrated");
            assert!((hy / iy - 1.0).abs() < 2e-3, "{name} {w}: y {hy} µm by HB, {iy} µm integrated");
            // Started on the torus, the integrated state stays on it (it is an attractor).
            assert!(dev < 5e-3 * hx, "{name} {w}: {dev} µm from the torus");
            let st = hb::stability::stability(&p, &s, 64, 256);
            assert!(st.stable() && st.lyap1_per_s > -20.0, "{name} {w}: λ1 {st:?}");
        }
    }
}

#[test]
fn the_truncation_converges() {
    let sys = fig9_rotor(ContactLaw::PAPER_HERTZ);
    let (p, s) = solve_from_rest(&sys, (10, 8), 200.0);
    let reference = torus_half_p2p(&p, &s).0;
    let errors: Vec<f64> = [(2, 2), (4, 4), (6, 6), (8, 8)]
        .into_iter()
        .map(|h| {
            let (p, s) = solve_from_rest(&sys, h, 200.0);
            (torus_half_p2p(&p, &s).0 / reference - 1.0).abs()
        })
        .collect();
    assert!(errors.windows(2).all(|e| e[1] < e[0]), "errors do not fall with the truncation: {errors:?}");
    assert!(errors[3] < 1e-4 && errors[0] > 1e-3, "{errors:?}");
}

/// Rows of a run's CSV file as maps from column to value.
fn rows(path: &Path) -> Vec<std::collections::HashMap<String, String>> {
    let mut r = csv::Reader::from_path(path).unwrap();
    let head = r.headers().unwrap().clone();
    r.records()
        .map(|rec| head.iter().zip(rec.unwrap().iter()).map(|(h, v)| (h.to_string(), v.to_string())).collect())
        .collect()
}

fn num(row: &std::collections::HashMap<String, String>, col: &str) -> f64 {
    row[col].parse().unwrap_or_else(|_| panic!("{col} = {:?}", row[col]))
}

/// Runs the spec `text` (without its `[output]`) into `dir/out` with `output` as the rest of
/// that section; the output directory and the parsed spec.
fn run_in(dir: &Path, text: &str, output: &str) -> (std::path::PathBuf, sweep_gpu::spec::Spec) {
    let out = dir.join("out");
    let text = format!("{text}[output]\ndir = {:?}\n{output}", out.display().to_string());
    let spec = sweep_gpu::spec::parse(&text, "test.toml").unwrap();
    sweep_gpu::sweep::run(&spec, true).unwrap();
    (out, spec)
}

#[test]
fn the_s_curve_has_an_unstable_middle_branch_whose_fold_is_the_refined_jump() {
    let dir = tempfile::tempdir().unwrap();
    let (out, _) = run_in(
        dir.path(),
        "name = \"s_curve\"\nmode = \"continuation\"\ndirection = \"down\"\njump_tol_rad_s = 1.0\nbackend = \"cpu\"\n\
         [laws]\nenabled = [\"hertz\"]\n[axes]\nspeed_rad_s = { from = 480, to = 720, steps = 13 }\nclearance_um = [20]\n\
         [integration]\nsteps_per_rev = 128\n[harmonic_balance]\nstability_revs = 128\n",
        "figures = false\n",
    );
    // The run-down falls off the lower branch at its fold.
    let jumps = rows(&out.join("jumps.csv"));
    assert_eq!(jumps.len(), 1, "{jumps:?}");
    let jump = 0.5 * (num(&jumps[0], "edge_before_rad_s") + num(&jumps[0], "edge_after_rad_s"));
    let folds = rows(&out.join("folds.csv"));
    let fold = folds
        .iter()
        .filter(|f| f["kind"] == "speed_min")
        .map(|f| num(f, "speed_rad_s"))
        .min_by(|a, b| a.total_cmp(b))
        .unwrap();
    assert!((fold / jump - 1.0).abs() < 5e-3, "fold {fold} rad/s, refined jump {jump} rad/s");
    // At 600 rad/s three solutions: the lower and upper stable, the middle one unstable.
    let branches = rows(&out.join("branches.csv"));
    let mut at: Vec<(f64, bool, f64)> = branches
        .iter()
        .filter(|r| r["on_grid"] == "true" && num(r, "speed_rad_s") == 600.0)
        .map(|r| (num(r, "x_half_p2p_um"), r["stable"] == "true", num(r, "lyap1_per_s")))
        .collect();
    at.sort_by(|a, b| a.0.total_cmp(&b.0));
    assert!(at.len() >= 3, "{at:?}");
    let (lower, upper) = (at[0], at[at.len() - 1]);
    assert!(lower.1 && upper.1 && lower.2 < -1.0 && upper.2 < -1.0, "{at:?}");
    assert!(at[1..at.len() - 1].iter().any(|m| !m.1 && m.2 > 1.0), "no unstable middle solution: {at:?}");
    // Every speed of the axis is solved exactly on the branches that pass it.
    for w in [480.0, 540.0, 720.0] {
        assert!(branches.iter().any(|r| r["on_grid"] == "true" && num(r, "speed_rad_s") == w), "{w}");
    }
    assert!(branches.iter().all(|r| r["converged"] == "true"), "a branch ended early");
}

#[test]
fn a_harmonic_balance_run_publishes_its_tables_and_figures_listed_in_the_manifest() {
    let dir = tempfile::tempdir().unwrap();
    let (out, spec) = run_in(
        dir.path(),
        "name = \"hb\"\nmode = \"harmonic-balance\"\n[laws]\nenabled = [\"cubic\"]\n\
         [axes]\nspeed_rad_s = { from = 100, to = 400, steps = 7 }\nclearance_um = [40]\n\
         [harmonic_balance]\nharmonics_shaft = 4\nharmonics_vc = 3\nstability_revs = 32\n",
        "",
    );
    assert!(!out.join("points.csv").exists(), "a harmonic-balance run integrates nothing");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    let files: Vec<&str> = m["files"].as_array().unwrap().iter().map(|f| f["path"].as_str().unwrap()).collect();
    for f in ["branches.csv", "folds.csv", "branches.parquet", "folds.parquet", "figures/freq-amp_x.png"] {
        assert!(files.contains(&f), "{f} not in the manifest: {files:?}");
    }
    // The Parquet twins hold the CSV tables value for value.
    for t in ["branches", "folds"] {
        let csv = std::fs::read(out.join(format!("{t}.csv"))).unwrap();
        assert_eq!(sweep_gpu::columnar::csv_text(&out.join(format!("{t}.parquet"))).unwrap(), csv, "{t}");
    }
    assert_ne!(sweep_gpu::rundir::verify(&out).unwrap(), sweep_gpu::rundir::Verified::NoChecksums);
    let page = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(
        page.contains("id=\"folds\"") && page.contains("freq-amp_x.png"),
        "report.html lacks the folds or the figure"
    );
    let branches = rows(&out.join("branches.csv"));
    let on_grid: Vec<f64> = branches.iter().filter(|r| r["on_grid"] == "true").map(|r| num(r, "speed_rad_s")).collect();
    for w in [100.0, 150.0, 200.0, 250.0, 300.0, 350.0, 400.0] {
        assert!(on_grid.contains(&w), "{w} not solved on the grid: {on_grid:?}");
    }
    // The truncation check ran on some of them, with a finite relative change.
    assert!(branches.iter().any(|r| r["truncation_rel"].parse::<f64>().is_ok_and(|v| v.is_finite() && v < 0.1)));
    // The spec printed back parses to itself ([harmonic_balance] included).
    let again = sweep_gpu::spec::parse(m["spec_toml"].as_str().unwrap(), "again.toml").unwrap();
    assert_eq!(again, spec);
}

#[test]
fn bad_harmonic_balance_keys_are_named() {
    let base = "[axes]\nspeed_rad_s = [100, 200]\n";
    let cases = [
        ("mode = \"harmonic-balance\"\n[harmonic_balance]\nharmonics = 4\n", "harmonic_balance.harmonics"),
        ("mode = \"harmonic-balance\"\n[harmonic_balance]\nharmonics_shaft = 0\n", "harmonic_balance.harmonics_shaft"),
        ("mode = \"harmonic-balance\"\n[harmonic_balance]\ntolerance = 0.5\n", "harmonic_balance.tolerance"),
        (
            "mode = \"harmonic-balance\"\n[harmonic_balance]\ntruncation_check = 1\n",
            "harmonic_balance.truncation_check",
        ),
        ("[harmonic_balance]\nharmonics_vc = 2\n", "harmonic_balance"),
        ("mode = \"harmonic-balance\"\ndirection = \"up\"\n", "direction"),
    ];
    for (head, key) in cases {
        let text = format!("{head}{base}");
        // Sections after the top-level keys: put [axes] first when the case opens a section.
        let text = if head.starts_with('[') || head.contains("\n[") {
            let (top, rest) = head.split_at(head.find('[').unwrap());
            format!("{top}{base}{rest}")
        } else {
            text
        };
        let e = sweep_gpu::spec::parse(&text, "bad.toml").unwrap_err().to_string();
        assert!(e.contains(key), "{text:?}: {e}");
    }
    let one_speed = "mode = \"harmonic-balance\"\n[axes]\nspeed_rad_s = 300\n";
    let e = sweep_gpu::spec::parse(one_speed, "bad.toml").unwrap_err().to_string();
    assert!(e.contains("axes.speed_rad_s") && e.contains("at least 2"), "{e}");
}

#[test]
fn a_point_started_on_its_torus_settles_sooner_on_the_same_attractor() {
    // Hertz, 2δ0 = 20 µm, 600 rad/s: the lower branch of the hysteresis band, a slowly
    // contracting torus from the static equilibrium (1216 revolutions measured).
    let dir = tempfile::tempdir().unwrap();
    let (out, _) = run_in(
        dir.path(),
        "name = \"start\"\nbackend = \"cpu\"\n[laws]\nenabled = [\"hertz\"]\n[axes]\nspeed_rad_s = 600\nclearance_um = [20]\n\
         [initial]\nstates = [\"equilibrium\", \"hb\"]\n",
        "figures = false\n",
    );
    let points = rows(&out.join("points.csv"));
    let of = |s: &str| points.iter().find(|r| r["initial_state"] == s).unwrap();
    let (eq, hb) = (of("equilibrium"), of("hb"));
    assert_eq!(eq["attractor_id"], hb["attractor_id"], "{eq:?}\n{hb:?}");
    assert!(eq["settled"] == "true" && hb["settled"] == "true");
    let (a, b) = (num(eq, "revs_integrated"), num(hb, "revs_integrated"));
    assert!(b < 0.5 * a, "from the torus {b} revolutions, from the equilibrium {a}");
}

#[test]
fn a_period_doubling_switches_to_the_doubled_cover_whose_torus_the_integrator_keeps() {
    // Hertz, 2δ0 = 20 µm: the lower branch's 1-cover torus loses stability near 667 rad/s,
    // where the run-down finds period-doubled tori (75 µm at 800 rad/s).
    let sys = fig9_rotor(ContactLaw::PAPER_HERTZ);
    let speeds: Vec<f64> = (0..=13).map(|i| 640.0 + 20.0 * i as f64).collect();
    let mut hbopt = sweep_gpu::spec::HarmonicBalance::default();
    hbopt.stability_revs = 128;
    let opts = sweep_gpu::balance::options(&hbopt, &sys, &speeds);
    let branches = hb::system_branches(&sys, &speeds, &opts);
    let single = branches.iter().find(|b| b.cover.shaft == 1 && !b.changes.is_empty()).expect("a stability change");
    let change = single.changes.iter().map(|c| c.speed_rad_s).find(|w| (650.0..690.0).contains(w));
    assert!(change.is_some(), "no loss of stability near 667 rad/s: {:?}", single.changes);
    let doubled = branches.iter().find(|b| b.cover.shaft == 2).expect("a period-doubled branch");
    let at = doubled
        .points
        .iter()
        .filter(|q| q.point.on_grid && q.point.sol.speed_rad_s == 800.0 && q.stability.stable())
        .min_by(|a, b| a.observed.x_half_p2p_um.total_cmp(&b.observed.x_half_p2p_um))
        .expect("a stable doubled torus at 800 rad/s");
    let p2 =
        Problem::new(sys, Basis::new(2 * opts.harmonics_shaft, opts.harmonics_vc, opts.oversampling), doubled.cover);
    let (hx, _) = torus_half_p2p(&p2, &at.point.sol);
    let (ix, _, dev) = integrated(&sys, &p2, &at.point.sol, 200, 64);
    assert!((hx / ix - 1.0).abs() < 2e-2, "x {hx} µm on the doubled torus, {ix} µm integrated from it");
    assert!(dev < 0.05 * hx, "{dev} µm from the doubled torus");
    // The 1-cover torus at that speed is unstable: the run-down does not stay on it.
    let one = single.points.iter().find(|q| q.point.on_grid && q.point.sol.speed_rad_s == 800.0).unwrap();
    assert!(!one.stability.stable() && one.stability.lyap1_per_s > 5.0, "{:?}", one.stability);
}

#[test]
fn truncation_tol_raises_the_harmonics_until_the_check_passes() {
    let dir = tempfile::tempdir().unwrap();
    let (out, _) = run_in(
        dir.path(),
        "name = \"tol\"\nmode = \"harmonic-balance\"\n[laws]\nenabled = [\"cubic\"]\n\
         [axes]\nspeed_rad_s = { from = 150, to = 250, steps = 5 }\nclearance_um = [20]\n\
         [harmonic_balance]\nharmonics_shaft = 2\nharmonics_vc = 1\nstability_revs = 16\ntruncation_tol = 5e-3\n",
        "figures = false\n",
    );
    let branches = rows(&out.join("branches.csv"));
    let label = &branches[0]["harmonics"];
    assert_ne!(label, "2x1", "the truncation was not raised");
    let worst = branches.iter().filter_map(|r| r["truncation_rel"].parse::<f64>().ok()).fold(0.0, f64::max);
    assert!(worst <= 5e-3 || label == "16x11", "{label}: truncation_rel up to {worst}");
    let e = sweep_gpu::spec::parse(
        "mode = \"harmonic-balance\"\n[axes]\nspeed_rad_s = [1, 2]\n[harmonic_balance]\ntruncation_check = false\ntruncation_tol = 1e-3\n",
        "bad.toml",
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("harmonic_balance.truncation_tol") && e.contains("truncation_check"), "{e}");
}

#[test]
fn a_harmonic_balance_spec_is_not_sharded() {
    let dir = tempfile::tempdir().unwrap();
    let exe = env!("CARGO_BIN_EXE_sweep-gpu");
    let out = dir.path().join("s");
    let slurm = std::process::Command::new(exe)
        .args(["slurm", "sweeps/fig9_harmonic_balance.toml", "--shards", "2", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(slurm.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&slurm.stderr).contains("`mode`"));
    assert!(std::fs::read_dir(dir.path()).unwrap().next().is_none(), "nothing is written");
    let shard = std::process::Command::new(exe)
        .args(["run", "sweeps/fig9_harmonic_balance.toml", "--shard", "1/2", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(shard.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&shard.stderr).contains("--shard"));
}
