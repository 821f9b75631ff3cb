//! Jumps of continuation curves and the hysteresis band (src/jumps.rs) on the hard-spring
//! resonance of the paper's rotor.

mod common;
use common::{run, spec};
use sweep_gpu::engine::simd::CpuSimdBackend;
use sweep_gpu::engine::PointResult;
use sweep_gpu::jumps::{CurvePoint, JumpRule};
use sweep_gpu::observe::Motion;
use sweep_gpu::spec::Direction;

fn curve(res: &[PointResult]) -> Vec<CurvePoint> {
    res.iter().enumerate().map(|(i, r)| CurvePoint::of(r, i)).collect()
}

/// `dir/c.toml`: the Hertz run-up and run-down over 300–1200 rad/s in 50 rad/s steps, no
/// figures or sections, with the top-level keys `top` (one `key = value` a line) added.
fn coarse_spec(dir: &std::path::Path, top: &str) -> std::path::PathBuf {
    let p = dir.join("c.toml");
    std::fs::write(
        &p,
        format!(
            "name = \"c\"\nmode = \"continuation\"\n{top}[laws]\nenabled = [\"hertz\"]\n[axes]\n\
             speed_rad_s = {{ from = 300, to = 1200, steps = 19 }}\n[output]\nfigures = false\npoincare = false\n"
        ),
    )
    .unwrap();
    p
}

/// `sweep-gpu run SPEC --backend cpu --out OUT`, which must succeed.
fn run_cli(spec: &std::path::Path, out: &std::path::Path) {
    assert_cmd::Command::cargo_bin("sweep-gpu")
        .unwrap()
        .args(["run", spec.to_str().unwrap(), "--backend", "cpu", "--out", out.to_str().unwrap()])
        .assert()
        .success();
}

#[test]
fn run_up_drops_and_run_down_rises_at_the_edges_of_the_hysteresis_band() {
    let spec = spec(
        r#"
mode = "continuation"
direction = "both"
[laws]
enabled = ["hertz"]
[axes]
speed_rad_s = { from = 300, to = 1200, steps = 19 }
[output]
dir = "unused"
"#,
    );
    let res = run(&spec, &CpuSimdBackend::new());
    let jumps = JumpRule::default().detect(&curve(&res));
    let up: Vec<_> = jumps.iter().filter(|j| j.direction == Direction::Up).collect();
    let down: Vec<_> = jumps.iter().filter(|j| j.direction == Direction::Down).collect();
    assert_eq!((up.len(), down.len()), (1, 1), "{jumps:#?}");
    let (up, down) = (up[0], down[0]);
    let (lo, hi) = up.band_rad_s.expect("both directions were run");
    assert_eq!(down.band_rad_s, Some((lo, hi)));
    // Run-up falls off the large branch near the top of the band, run-down climbs onto it at
    // the bottom, each between two consecutive speeds of the grid (step 50 rad/s) and within a
    // step of the band's edge. (After its jump the run-up lands on a second torus/P2 branch,
    // y ≈ 165 µm at 1050 rad/s against the run-down's 64 µm, which joins the run-down at
    // 1100 rad/s: the band reaches one step past the jump, and the top edge is within two.)
    let step = 50.0;
    assert!(up.amplitude_after_m * 3.0 < up.amplitude_before_m, "{up:?}");
    assert!(down.amplitude_after_m > 2.0 * down.amplitude_before_m, "{down:?}");
    assert_eq!(up.speed_after_rad_s - up.speed_before_rad_s, step);
    assert_eq!(down.speed_before_rad_s - down.speed_after_rad_s, step);
    assert!(
        (up.speed_before_rad_s - hi).abs() <= 2.0 * step && (down.speed_after_rad_s - lo).abs() <= step,
        "{up:?} {down:?}"
    );
    // The band spans the disagreement of the two curves: every speed where their steady
    // amplitudes differ by more than 25 % lies in it, and both its edges are such speeds.
    let amp = |d: Direction, w: f64| {
        let r = res.iter().find(|r| r.direction == d && r.job.point.speed_rad_s == w).unwrap();
        let s = r.steady.unwrap();
        (s.motion != Motion::Unsettled).then(|| s.x.half_peak_to_peak.unwrap().max(s.y.half_peak_to_peak.unwrap()))
    };
    let disagree = |w: f64| match (amp(Direction::Up, w), amp(Direction::Down, w)) {
        (Some(a), Some(b)) => (a - b).abs() > 0.25 * a.max(b),
        _ => false,
    };
    for w in (0..19).map(|i| 300.0 + step * i as f64) {
        assert!(!disagree(w) || (lo..=hi).contains(&w), "{w} rad/s disagrees outside the band {lo}–{hi}");
    }
    assert!(disagree(lo) && disagree(hi));
    assert!((450.0..=650.0).contains(&lo) && (900.0..=1100.0).contains(&hi), "band {lo}–{hi} rad/s");
}

#[test]
fn independent_points_and_a_smooth_curve_have_no_jumps() {
    let smooth = spec(
        r#"
mode = "continuation"
direction = "up"
[laws]
enabled = ["hertz"]
[axes]
speed_rad_s = { from = 100, to = 400, steps = 7 }
[output]
dir = "unused"
"#,
    );
    assert!(JumpRule::default().detect(&curve(&run(&smooth, &CpuSimdBackend::new()))).is_empty());
    let independent = spec("[axes]\nspeed_rad_s = [300, 700, 1000]\n[output]\ndir = \"unused\"\n");
    assert!(JumpRule::default().detect(&curve(&run(&independent, &CpuSimdBackend::new()))).is_empty());
}

#[test]
fn a_continuation_run_writes_jumps_csv_and_lists_it_in_the_manifest() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    run_cli(&coarse_spec(dir.path(), ""), &out);
    let text = std::fs::read_to_string(out.join("jumps.csv")).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next().unwrap(), sweep_gpu::jumps::JUMPS_COLUMNS.join(","));
    let rows: Vec<Vec<String>> = lines.map(|l| l.split(',').map(str::to_string).collect()).collect();
    assert_eq!(rows.len(), 2, "{text}");
    let points = sweep_gpu::jumps::curve_points(&out.join("points.csv"), &["hertz"]).unwrap();
    for row in &rows {
        // Each jump joins two consecutive rows of one curve whose amplitudes differ by 2× or more.
        let (a, b): (usize, usize) = (row[5].parse().unwrap(), row[6].parse().unwrap());
        assert_eq!(b, a + 1);
        let (pa, pb) =
            (points.iter().find(|p| p.point_id == a).unwrap(), points.iter().find(|p| p.point_id == b).unwrap());
        assert_eq!((pa.direction.name(), pb.direction.name()), (row[4].as_str(), row[4].as_str()));
        let (x, y) = (pa.amplitude_m.unwrap(), pb.amplitude_m.unwrap());
        assert!(x.max(y) >= 2.0 * x.min(y));
    }
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    let listed = manifest["files"].as_array().unwrap().iter().find(|f| f["path"] == "jumps.csv").expect("listed");
    assert_eq!(listed["bytes"].as_u64().unwrap(), text.len() as u64);
}

/// A speed schedule: `coarse` then `fine`, in increasing order, without repeats.
fn speeds(coarse: impl Iterator<Item = f64>, fine: impl Iterator<Item = f64>) -> String {
    let mut v: Vec<f64> = coarse.chain(fine).collect();
    v.sort_by(f64::total_cmp);
    v.dedup();
    format!("{v:?}")
}

/// The first pair of consecutive points of a continuation curve (in visiting order), at most
/// `step` rad/s apart, whose amplitudes differ by 1.5× or more: where it left its branch in
/// the finely stepped part of its schedule.
fn branch_end(res: &[PointResult], step: f64) -> (f64, f64) {
    let c = curve(res);
    c.windows(2)
        .find(|w| {
            let (a, b) = (w[0].amplitude_m.unwrap(), w[1].amplitude_m.unwrap());
            (w[1].point.speed_rad_s - w[0].point.speed_rad_s).abs() <= step && a.max(b) >= 1.5 * a.min(b)
        })
        .map(|w| (w[0].point.speed_rad_s, w[1].point.speed_rad_s))
        .expect("the curve leaves its branch")
}

#[test]
fn refined_jumps_are_the_branch_ends_a_fine_continuation_meets() {
    // The coarse grid (50 rad/s) of the test above, refined to 2 rad/s.
    let tol = 2.0;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    run_cli(&coarse_spec(dir.path(), &format!("jump_tol_rad_s = {tol}\n")), &out);
    let text = std::fs::read_to_string(out.join("jumps.csv")).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let row = |d: &str| -> Vec<String> {
        let l = text.lines().find(|l| l.split(',').nth(col("direction")) == Some(d)).expect("a jump each way");
        l.split(',').map(str::to_string).collect()
    };
    let edges = |d: &str| {
        let r = row(d);
        let f = |c: &str| r[col(c)].parse::<f64>().unwrap();
        (f("speed_before_rad_s"), f("speed_after_rad_s"), f("edge_before_rad_s"), f("edge_after_rad_s"))
    };
    // Fine continuations (2 rad/s run-up, 1 rad/s run-down) past where the grid saw each jump.
    let fine = |direction: &str, schedule: String, step: f64| {
        let s = spec(&format!(
            "mode = \"continuation\"\ndirection = \"{direction}\"\n[laws]\nenabled = [\"hertz\"]\n[axes]\n\
             speed_rad_s = {schedule}\n[output]\ndir = \"unused\"\n"
        ));
        branch_end(&run(&s, &CpuSimdBackend::new()), step)
    };
    let up_fine =
        fine("up", speeds((0..=13).map(|i| 300.0 + 50.0 * i as f64), (1..=100).map(|i| 950.0 + 2.0 * i as f64)), 2.0);
    let down_fine =
        fine("down", speeds((0..=12).map(|i| 600.0 + 50.0 * i as f64), (0..=120).map(|i| 480.0 + i as f64)), 1.0);
    for ((before, after, e0, e1), (f0, f1), what) in
        [(edges("up"), up_fine, "run-up"), (edges("down"), down_fine, "run-down")]
    {
        // The refined edges are a step of at most the tolerance apart, on the curve's side of
        // the grid's speed before the jump ...
        assert!((e1 - e0).abs() <= tol * (1.0 + 1e-9), "{what}: {e0} {e1}");
        assert!((e0 - before) * (after - before) >= 0.0, "{what}: {before} {e0}");
        // ... and where the fine continuation leaves the branch, to the tolerance plus its step.
        let fine_step = (f1 - f0).abs();
        assert!(
            (0.5 * (e0 + e1) - 0.5 * (f0 + f1)).abs() <= tol + fine_step,
            "{what}: refined {e0}..{e1}, fine {f0}..{f1}"
        );
    }
    // The coarse run-up fell off its branch early: the 50 rad/s step from 950 rad/s knocked it
    // off at 1000 rad/s, where a finer walk stays on the branch.
    let (_, up_after, up_edge, _) = edges("up");
    assert!(up_edge > up_after, "{up_edge} {up_after}");
}

#[test]
fn jump_tol_is_refused_outside_continuation_and_when_not_positive() {
    let base = "[laws]\nenabled = [\"hertz\"]\n[axes]\nspeed_rad_s = [300, 400]\n[output]\ndir = \"unused\"\n";
    let err = sweep_gpu::spec::parse(&format!("jump_tol_rad_s = 1\n{base}"), "t.toml").unwrap_err().to_string();
    assert!(err.contains("jump_tol_rad_s") && err.contains("only allowed with mode = \"continuation\""), "{err}");
    for bad in ["0", "-1", "\"fine\""] {
        let text = format!("mode = \"continuation\"\njump_tol_rad_s = {bad}\n{base}");
        let err = sweep_gpu::spec::parse(&text, "t.toml").unwrap_err().to_string();
        assert!(
            err.contains("jump_tol_rad_s") && err.contains(bad) && err.contains("positive number of rad/s"),
            "{err}"
        );
    }
}

#[test]
fn a_resumed_run_refines_its_jumps_to_the_same_bytes() {
    // Run-up and run-down in one chunk each; the run is stopped once the first is journaled,
    // so the resumed process has no seeds for that chunk's jumps and integrates its lane again.
    let dir = tempfile::tempdir().unwrap();
    let spec_path = coarse_spec(dir.path(), "jump_tol_rad_s = 5\n");
    let run = |out: &std::path::Path, extra: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_sweep-gpu"))
            .args(["run", "--backend", "cpu", "-q", "--chunk-lanes", "1", "--out"])
            .arg(out)
            .arg(&spec_path)
            .args(extra)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap()
    };
    let whole = dir.path().join("whole");
    assert!(run(&whole, &[]).wait().unwrap().success());
    let cut = dir.path().join("cut");
    let journal = dir.path().join(".cut.staging").join("journal.jsonl");
    let mut child = run(&cut, &[]);
    let t0 = std::time::Instant::now();
    while std::fs::read_to_string(&journal).map_or(0, |t| t.lines().count()) < 1 {
        assert!(child.try_wait().unwrap().is_none(), "the run ended before its first chunk was journaled");
        assert!(t0.elapsed().as_secs() < 120, "timed out waiting for the first chunk");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    // SAFETY: sending a signal to our own child process.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGINT) }, 0);
    assert_eq!(child.wait().unwrap().code(), Some(130));
    assert!(run(&cut, &["--resume"]).wait().unwrap().success());
    let jumps = |d: &std::path::Path| std::fs::read_to_string(d.join("jumps.csv")).unwrap();
    let refined = jumps(&whole);
    assert!(refined.lines().skip(1).all(|l| !l.ends_with(",0")), "every jump refined: {refined}");
    assert_eq!(jumps(&cut), refined);
}
