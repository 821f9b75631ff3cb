//! Sharded runs through the real binary, without a scheduler: `run --shard K/N` and `merge`
//! give the unsharded run's files byte for byte (1, 2, 4 shards; continuation with jumps;
//! ensembles with basins), a shard killed mid-run and resumed changes nothing, bad shard
//! values and bad merges are errors naming what is wrong, and the scripts `slurm` writes run a
//! sweep when Slurm's variables are set by hand. CPU backend: its output is deterministic.
#![cfg(unix)]

mod common;
use common::assert_same_run;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_sweep-gpu");

fn sweep(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().unwrap()
}

fn ok(args: &[&str]) -> String {
    let o = sweep(args);
    assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The error text of a command that must exit with code 2.
fn refused(args: &[&str]) -> String {
    let o = sweep(args);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(2), "{args:?} should exit 2: {err}");
    err
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// tests/fixtures/quick72.toml with figures.
fn quick(dir: &Path) -> PathBuf {
    let p = dir.join("quick.toml");
    std::fs::write(&p, std::fs::read_to_string("tests/fixtures/quick72.toml").unwrap() + "figures = true\n").unwrap();
    p
}

/// The whole run of `spec` into `dir/whole`.
fn whole(spec: &Path, dir: &Path) -> PathBuf {
    let out = dir.join("whole");
    ok(&["run", s(spec), "--backend", "cpu", "-q", "--out", s(&out)]);
    out
}

/// Runs every shard of `n` into `OUT.shards/` for the run directory `out`.
fn shards(spec: &Path, out: &Path, n: usize) -> Vec<PathBuf> {
    (1..=n)
        .map(|k| {
            ok(&["run", s(spec), "--backend", "cpu", "-q", "--out", s(out), "--shard", &format!("{k}/{n}")]);
            out.with_file_name(format!("{}.shards", out.file_name().unwrap().to_str().unwrap()))
                .join(format!("{k}-of-{n}"))
        })
        .collect()
}

fn merge(out: &Path, dirs: &[PathBuf]) -> Output {
    let mut c = Command::new(BIN);
    c.arg("merge").arg(out).args(dirs);
    c.output().unwrap()
}

fn merged(out: &Path, dirs: &[PathBuf]) {
    let o = merge(out, dirs);
    assert!(o.status.success(), "merge: {}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn merges_of_one_two_and_four_shards_are_the_single_run_and_a_killed_shard_resumes_to_it() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = quick(tmp.path());
    let single = whole(&spec, tmp.path());
    assert!(single.join("figures").read_dir().unwrap().count() > 10, "figures drawn");
    for n in [1, 2, 4] {
        let out = tmp.path().join(format!("by{n}"));
        let dirs = shards(&spec, &out, n);
        // A shard holds its rows only, numbered as in the whole run, and no figures.
        let m = common::manifest(&dirs[n - 1]);
        assert_eq!(m["shard"]["index"], n);
        assert_eq!(m["shard"]["rows"][1], 72);
        assert!(!dirs[n - 1].join("figures").exists());
        let rows = std::fs::read_to_string(dirs[n - 1].join("points.csv")).unwrap();
        assert_eq!(rows.lines().count() - 1, (72 - m["shard"]["rows"][0].as_u64().unwrap()) as usize);
        // `run --from` a shard's manifest runs that shard again.
        let from = tmp.path().join(format!("from{n}"));
        ok(&["run", "--from", s(&dirs[0].join("manifest.json")), "-q", "--out", s(&from)]);
        let again = from.with_file_name(format!("from{n}.shards")).join(format!("1-of-{n}"));
        assert_eq!(common::files(&again), common::files(&dirs[0]), "shard 1/{n} from its manifest");
        // Given in any order.
        let mut given = dirs.clone();
        given.reverse();
        merged(&out, &given);
        assert_same_run(&single, &out);
        let m = common::manifest(&out);
        assert_eq!(m["merged_from"].as_array().unwrap().len(), n);
        assert_eq!(m["rows"], 72);
    }

    // Shard 2 of 4 again, killed after two of its eighteen chunks, its journal then torn by
    // cutting its last line short: resumed, the merge is still the single run.
    let out = tmp.path().join("by4");
    let shard2 = out.with_file_name("by4.shards").join("2-of-4");
    let staging = shard2.with_file_name(".2-of-4.staging");
    let journal = staging.join("journal.jsonl");
    let args = |extra: &[&str]| {
        let mut a: Vec<String> = ["run", s(&spec), "--backend", "cpu", "-q", "--out", s(&out), "--shard", "2/4"]
            .iter()
            .map(|x| x.to_string())
            .collect();
        a.extend(["--chunk-lanes".to_string(), "1".to_string()]);
        a.extend(extra.iter().map(|x| x.to_string()));
        a
    };
    let mut child = Command::new(BIN).args(args(&[])).stderr(Stdio::null()).spawn().unwrap();
    let t0 = Instant::now();
    while std::fs::read_to_string(&journal).map_or(0, |t| t.lines().count()) < 2 {
        assert!(child.try_wait().unwrap().is_none(), "the shard ended before two chunks were journaled");
        assert!(t0.elapsed() < Duration::from_secs(60), "no journal after a minute");
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let text = std::fs::read(&journal).unwrap();
    let lines = text.iter().filter(|&&b| b == b'\n').count();
    assert!((2..18).contains(&lines), "killed mid-run: {lines} of 18 chunks journaled");
    std::fs::write(&journal, &text[..text.len() - 7]).unwrap();
    let o = Command::new(BIN).args(args(&["--resume"])).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains(&format!("{} of 18 chunks are done", lines - 1)), "{err}");
    assert!(!staging.exists());
    let dirs: Vec<PathBuf> = (1..=4).map(|k| out.with_file_name("by4.shards").join(format!("{k}-of-4"))).collect();
    let again = tmp.path().join("again");
    merged(&again, &dirs);
    assert_same_run(&single, &again);
    // A resubmitted shard that is complete does nothing.
    let o = Command::new(BIN).args(args(&["--resume"])).output().unwrap();
    assert!(String::from_utf8_lossy(&o.stdout).contains("nothing to resume"));
}

#[test]
fn continuation_and_ensemble_shards_merge_to_the_single_run_with_jumps_and_basins() {
    let tmp = tempfile::tempdir().unwrap();
    let cont = tmp.path().join("cont.toml");
    std::fs::write(
        &cont,
        "name = \"cont\"\nmode = \"continuation\"\ndirection = \"both\"\njump_tol_rad_s = 10\n[axes]\n\
         speed_rad_s = { from = 500, to = 1100, steps = 7 }\nclearance_um = [10, 40]\n\
         [integration]\nsteps_per_rev = 128\ntransient_revs = 32\nsettle_revs = 16\nrecord_revs = 32\n\
         [output]\nfigures = true\n",
    )
    .unwrap();
    let ens = tmp.path().join("ens.toml");
    std::fs::write(
        &ens,
        "name = \"ens\"\n[laws]\nenabled = [\"hertz\"]\n[axes]\nspeed_rad_s = [300, 800, 900]\n[initial]\n\
         states = [\"equilibrium\", \"orbit\"]\norbit_radius_um = 650\nbasin_x0_um = [-50, 50]\nbasin_y0_um = 0\n\
         [integration]\nsteps_per_rev = 128\ntransient_revs = 32\nrecord_revs = 32\n\
         [output]\nfigures = true\npoincare = false\nspectra = false\n",
    )
    .unwrap();
    for (spec, n, file) in [(&cont, 3, "jumps.csv"), (&ens, 3, "basins.csv")] {
        let dir = tmp.path().join(spec.file_stem().unwrap());
        let single = whole(spec, &dir);
        assert!(single.join(file).is_file(), "{file}");
        if file == "jumps.csv" {
            // Refined (refine_points, the last column, > 0): each shard refined its own lanes' jumps.
            let t = std::fs::read_to_string(single.join(file)).unwrap();
            assert!(t.lines().count() > 1 && t.lines().skip(1).all(|l| !l.ends_with(",0")), "{t}");
        }
        let out = dir.join("merged");
        let dirs = shards(spec, &out, n);
        assert!(!dirs[0].join("jumps.csv").exists(), "a shard has no jumps.csv");
        merged(&out, &dirs);
        assert_same_run(&single, &out);
    }
    // Three parameter points of four starts each: at most three shards, each of whole ensembles.
    let err = refused(&["run", s(&ens), "--backend", "cpu", "-q", "--shard", "1/4"]);
    assert!(err.contains("--shard") && err.contains("at most 3 shards") && err.contains("ensembles"), "{err}");
}

#[test]
fn bad_shard_values_are_refused_naming_the_flag_and_what_is_allowed() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("o");
    for (value, says) in [
        ("0/4", "numbered from 1"),
        ("5/4", "K must be from 1 to N = 4"),
        ("1/0", "shard count N must be from 1"),
        ("two/4", "must be K/N"),
        ("3", "must be K/N"),
    ] {
        let err = refused(&[
            "run",
            "tests/fixtures/quick72.toml",
            "--backend",
            "cpu",
            "-q",
            "--out",
            s(&out),
            "--shard",
            value,
        ]);
        assert!(err.contains("--shard") && err.contains(value) && err.contains(says), "{value}: {err}");
    }
    let err =
        refused(&["run", "tests/fixtures/quick72.toml", "--backend", "cpu", "-q", "--out", s(&out), "--shard", "1/73"]);
    assert!(err.contains("1/73") && err.contains("72 lanes") && err.contains("at most 72 shards"), "{err}");
    let err = refused(&["slurm", "tests/fixtures/quick72.toml", "--shards", "73", "--out", s(&out)]);
    assert!(err.contains("--shards") && err.contains("at most 72 shards"), "{err}");
    let err = refused(&["slurm", "tests/fixtures/quick72.toml", "--shards", "4", "--time", "1h", "--out", s(&out)]);
    assert!(err.contains("--time") && err.contains("HH:MM:SS"), "{err}");
    let err =
        refused(&["slurm", "tests/fixtures/quick72.toml", "--shards", "4", "--partition", "a;b", "--out", s(&out)]);
    assert!(err.contains("--partition"), "{err}");
    let o = Command::new(BIN)
        .args(["check", "tests/fixtures/quick72.toml"])
        .env("SWEEP_GPU_ADAPTER", "first")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("SWEEP_GPU_ADAPTER") && err.contains("first") && err.contains("sweep-gpu info"), "{err}");
    // An adapter number past wgpu's list (or no adapter at all) under `--backend gpu`.
    let err =
        refused(&["run", "tests/fixtures/quick72.toml", "--backend", "gpu", "-q", "--out", s(&out), "--adapter", "99"]);
    assert!(err.contains("needs a usable GPU adapter"), "{err}");
    assert!(
        err.contains("adapter number 99 (SWEEP_GPU_ADAPTER or --adapter) does not exist")
            || err.contains("no adapters"),
        "{err}"
    );
    assert!(!out.exists() && !tmp.path().join("o.shards").exists(), "nothing written");
}

#[test]
fn a_merge_names_missing_duplicate_foreign_and_unfinished_shards() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = tmp.path().join("small.toml");
    let text = "name = \"small\"\n[laws]\nenabled = [\"hertz\"]\n[axes]\nspeed_rad_s = [400, 600, 800, 1000]\n\
                [integration]\nsteps_per_rev = 128\ntransient_revs = 32\nrecord_revs = 32\n[output]\nfigures = false\n";
    std::fs::write(&spec, text).unwrap();
    let other = tmp.path().join("other.toml");
    std::fs::write(&other, text.replace("1000]", "1100]")).unwrap();
    let out = tmp.path().join("run");
    let d = shards(&spec, &out, 4);
    let target = tmp.path().join("merged");
    let err_of = |dirs: &[PathBuf]| {
        let o = merge(&target, dirs);
        assert_eq!(o.status.code(), Some(2), "{dirs:?}");
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let o = merge(&d[0], &d);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.code() == Some(2) && err.contains("is shard 1/4 itself"), "{err}");
    let err = err_of(&[d[0].clone(), d[1].clone(), d[3].clone()]);
    assert!(err.contains("shard 3 of 4 missing") && err.contains("given: 1, 2, 4"), "{err}");
    let err = err_of(&[d[0].clone(), d[1].clone(), d[1].clone(), d[2].clone(), d[3].clone()]);
    assert!(err.contains("shard 2/4 is given 2 times"), "{err}");
    let o2 = tmp.path().join("two");
    let two = shards(&spec, &o2, 2);
    let err = err_of(&[d[0].clone(), d[1].clone(), two[1].clone()]);
    assert!(err.contains("shard 2/2") && err.contains("one split"), "{err}");
    let foreign = shards(&other, &tmp.path().join("other"), 4);
    let err = err_of(&[d[0].clone(), d[1].clone(), d[2].clone(), foreign[3].clone()]);
    assert!(err.contains("another spec"), "{err}");
    let single = whole(&spec, tmp.path());
    let err = err_of(&[single]);
    assert!(err.contains("a whole run, not a shard"), "{err}");
    // A shard whose table was changed after it ran.
    let mut rows = std::fs::read_to_string(d[2].join("points.csv")).unwrap();
    rows.push('\n');
    std::fs::write(d[2].join("points.csv"), &rows).unwrap();
    let err = err_of(&d);
    assert!(err.contains("points.csv") && err.contains("does not match"), "{err}");
    rows.pop();
    std::fs::write(d[2].join("points.csv"), &rows).unwrap();
    // A shard manifest without its files' checksums proves nothing about its tables.
    let mpath = d[1].join("manifest.json");
    let kept = std::fs::read_to_string(&mpath).unwrap();
    let mut m: serde_json::Value = serde_json::from_str(&kept).unwrap();
    m.as_object_mut().unwrap().remove("files");
    std::fs::write(&mpath, serde_json::to_string(&m).unwrap()).unwrap();
    let err = err_of(&d);
    assert!(err.contains("2-of-4") && err.contains("lists no `files`"), "{err}");
    std::fs::write(&mpath, kept).unwrap();
    // An unfinished shard: staged, not published.
    std::fs::remove_dir_all(&d[3]).unwrap();
    std::fs::create_dir(d[3].with_file_name(".4-of-4.staging")).unwrap();
    let err = err_of(&d);
    assert!(err.contains("4-of-4") && err.contains("unfinished") && err.contains("--resume"), "{err}");
    assert!(!target.exists(), "no failed merge leaves a run");
}

#[test]
fn the_slurm_scripts_run_the_shards_and_the_merge_when_slurm_sets_the_task_id() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = tmp.path().join("small.toml");
    std::fs::write(
        &spec,
        "name = \"small-map\"\n[laws]\nenabled = [\"hertz\", \"cubic\"]\n[axes]\nspeed_rad_s = [400, 700, 1000]\n\
         [integration]\nsteps_per_rev = 128\ntransient_revs = 32\nrecord_revs = 32\n[output]\nfigures = true\n",
    )
    .unwrap();
    let single = whole(&spec, tmp.path());
    let err = refused(&["slurm", s(&spec), "--shards", "3", "--out", s(&tmp.path().join("a b"))]);
    assert!(err.contains("--out") && err.contains("#SBATCH"), "{err}");
    // A shard given a GPU runs on it (`--backend gpu`), so one that cannot get it fails
    // instead of running on the CPU; `--backend cpu` with a GPU is a contradiction.
    let gpu_out = tmp.path().join("gpu");
    let gpu = ["slurm", s(&spec), "--shards", "3", "--gpus-per-shard", "1", "--out", s(&gpu_out)];
    ok(&gpu);
    let array = std::fs::read_to_string(tmp.path().join("gpu.slurm/shards.sbatch")).unwrap();
    for line in ["#SBATCH --gres=gpu:1", "SWEEP_GPU_ADAPTER", "--backend gpu"] {
        assert!(array.contains(line), "shards.sbatch lacks `{line}`:\n{array}");
    }
    // The binary maps Slurm's GPU to its adapter (numbered as on the node, or from 0 under
    // ConstrainDevices); the script does not guess a number.
    assert!(!array.contains("export SWEEP_GPU_ADAPTER"), "{array}");
    let err = refused(&[&gpu[..], &["--backend", "cpu"]].concat());
    assert!(err.contains("`--backend` = cpu") && err.contains("--gpus-per-shard 1"), "{err}");
    // Shell-special characters in paths are quoted in the scripts' bodies.
    let out = tmp.path().join("cluster$run&x");
    let o = sweep(&[
        "slurm",
        s(&spec),
        "--shards",
        "3",
        "--partition",
        "gpu",
        "--time",
        "0:30:00",
        "--backend",
        "cpu",
        "--out",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let dir = tmp.path().join("cluster$run&x.slurm");
    let array = std::fs::read_to_string(dir.join("shards.sbatch")).unwrap();
    for line in [
        "#SBATCH --array=1-3",
        "#SBATCH --partition=gpu",
        "#SBATCH --time=0:30:00",
        "#SBATCH --job-name=sweep-small-map",
        "--shard \"$k/3\" --resume",
        "--backend cpu",
    ] {
        assert!(array.contains(line), "shards.sbatch lacks `{line}`:\n{array}");
    }
    assert!(!array.contains("--gres") && !array.contains("SWEEP_GPU_ADAPTER"), "no GPU asked:\n{array}");
    let submit = std::fs::read_to_string(dir.join("submit.sh")).unwrap();
    assert!(submit.contains("sbatch --parsable --array=\"$array\""), "{submit}");
    assert!(submit.contains("--dependency=afterok:\"$shards\""), "{submit}");
    // The tasks as Slurm would start them, the last one first, then the merge.
    for k in [3, 1, 2] {
        let o = Command::new("bash")
            .arg(dir.join("shards.sbatch"))
            .env("SLURM_ARRAY_TASK_ID", k.to_string())
            .env("SLURM_JOB_GPUS", "")
            .output()
            .unwrap();
        assert!(o.status.success(), "task {k}: {}", String::from_utf8_lossy(&o.stderr));
    }
    let o = Command::new("bash").arg(dir.join("shards.sbatch")).env_remove("SLURM_ARRAY_TASK_ID").output().unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("SLURM_ARRAY_TASK_ID"));
    let o = Command::new("bash").arg(dir.join("merge.sbatch")).output().unwrap();
    assert!(o.status.success(), "merge: {}", String::from_utf8_lossy(&o.stderr));
    assert_same_run(&single, &out);
}

/// Shards of one spec that ran in different arithmetic (here the f64 CPU and the f32 kernel on
/// the test adapter, as `backend = "auto"` gives on nodes with and without a GPU) are refused
/// by `merge`, naming each shard's; `--allow-mixed` merges them and the
/// manifest records both. Skipped without an adapter (SWEEP_GPU_REQUIRE_ADAPTER=1 makes that a
/// failure).
#[test]
fn merge_refuses_shards_of_mixed_arithmetic_unless_allowed() {
    if sweep_gpu::gpu::context::test_context(false).is_none() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let spec = tmp.path().join("small.toml");
    let text = "name = \"small\"\n[laws]\nenabled = [\"hertz\"]\n[axes]\nspeed_rad_s = [400, 600, 800, 1000]\n\
                [integration]\nsteps_per_rev = 128\ntransient_revs = 32\nrecord_revs = 32\n[output]\nfigures = false\n";
    std::fs::write(&spec, text).unwrap();
    let out = tmp.path().join("run");
    // One spec under `backend = "auto"`: shard 1 on a node without a GPU (the CPU), shard 2
    // on one whose adapter is named (the kernel).
    let dirs: Vec<PathBuf> = [("1/2", None), ("2/2", Some("0"))]
        .iter()
        .map(|(k, adapter)| {
            let mut c = Command::new(BIN);
            c.args(["run", s(&spec), "-q", "--out", s(&out), "--shard", k]).env_remove("WGPU_ADAPTER_NAME");
            match adapter {
                Some(n) => c.env("SWEEP_GPU_ADAPTER", n),
                None => c.env_remove("SWEEP_GPU_ADAPTER"),
            };
            let o = c.output().unwrap();
            assert!(o.status.success(), "{k}: {}", String::from_utf8_lossy(&o.stderr));
            tmp.path().join("run.shards").join(k.replace('/', "-of-"))
        })
        .collect();
    let target = tmp.path().join("merged");
    let o = merge(&target, &dirs);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("1/2 on cpu f64") && err.contains("2/2 on gpu f32") && err.contains("--allow-mixed"), "{err}");
    assert!(!target.exists(), "nothing written");
    let o = Command::new(BIN).arg("merge").arg("--allow-mixed").arg(&target).args(&dirs).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m = common::manifest(&target);
    let from = m["merged_from"].as_array().unwrap();
    assert_eq!((from[0]["precision"].as_str(), from[1]["precision"].as_str()), (Some("f64"), Some("f32")));
    assert_eq!(m["precision"], "f64 then f32");
}

/// A shard refines its jumps from the states of its own rows, looked up by the whole run's row
/// ids (a shard's rows start at its first row): with 16 continuation lanes in 7 shards, a later
/// shard's local row numbers overlap its global ones, and a lookup by the local number took
/// another point's state, so `jumps.csv` came out with other edges than the single run's.
#[test]
fn sharded_jump_refinement_gives_the_single_runs_edges() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = tmp.path().join("refine.toml");
    std::fs::write(
        &spec,
        "name = \"refine\"\nmode = \"continuation\"\ndirection = \"both\"\njump_tol_rad_s = 20\n\
         [laws]\nenabled = [\"hertz\", \"cubic\"]\n[axes]\nspeed_rad_s = { from = 500, to = 1200, steps = 15 }\n\
         clearance_um = [10, 40]\nmass_kg = [250, 500]\n\
         [integration]\nsteps_per_rev = 128\ntransient_revs = 32\nsettle_revs = 16\nrecord_revs = 32\n\
         [output]\nfigures = false\n",
    )
    .unwrap();
    let single = whole(&spec, tmp.path());
    let out = tmp.path().join("merged");
    merged(&out, &shards(&spec, &out, 7));
    let (a, b) = (
        std::fs::read_to_string(single.join("jumps.csv")).unwrap(),
        std::fs::read_to_string(out.join("jumps.csv")).unwrap(),
    );
    assert!(a.lines().count() > 2, "the spec has jumps to refine: {a}");
    assert_eq!(a, b, "jumps.csv of 7 shards");
    assert_same_run(&single, &out);
}

/// A shard under Slurm runs on the GPU Slurm gave it, read from `SLURM_STEP_GPUS` /
/// `SLURM_JOB_GPUS` by the binary: node GPU 3 of a job whose devices are confined by cgroup is
/// the one adapter the job sees (here the test adapter), numbered 0; GPUs that fit neither the
/// node's numbering nor the confined one are refused (exit 2) with the way out, and
/// `SWEEP_GPU_ADAPTER` overrides Slurm. Skipped without an adapter (SWEEP_GPU_REQUIRE_ADAPTER=1
/// makes that a failure).
#[test]
fn a_shard_takes_the_gpu_slurm_gave_it_whether_or_not_devices_are_confined() {
    if sweep_gpu::gpu::context::test_context(false).is_none() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let spec = tmp.path().join("small.toml");
    std::fs::write(
        &spec,
        "name = \"small\"\n[laws]\nenabled = [\"hertz\"]\n[axes]\nspeed_rad_s = [400, 600]\n\
         [integration]\nsteps_per_rev = 128\ntransient_revs = 32\nrecord_revs = 32\n[output]\nfigures = false\n",
    )
    .unwrap();
    let shard = |k: &str, env: &[(&str, &str)]| {
        let mut c = Command::new(BIN);
        c.args(["run", s(&spec), "--backend", "gpu", "-q", "--out", s(&tmp.path().join("run")), "--shard", k])
            .env_remove("WGPU_ADAPTER_NAME")
            .env_remove("SWEEP_GPU_ADAPTER")
            .env_remove("SLURM_STEP_GPUS")
            .env_remove("SLURM_JOB_GPUS");
        c.envs(env.iter().copied());
        c.output().unwrap()
    };
    let o = shard("1/2", &[("SLURM_JOB_GPUS", "3")]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m = common::manifest(&tmp.path().join("run.shards/1-of-2"));
    let notes = m["notes"].to_string();
    assert!(notes.contains("Slurm GPU 3") && notes.contains("numbered from 0"), "{notes}");
    for (env, says) in [
        (("SLURM_JOB_GPUS", "3,4"), "fits neither the node's numbering nor a cgroup-confined one"),
        (("SLURM_STEP_GPUS", "GPU-5f1c"), "SLURM_STEP_GPUS"),
    ] {
        let o = shard("2/2", &[env]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{env:?}: {err}");
        assert!(err.contains(says) && err.contains("SWEEP_GPU_ADAPTER"), "{env:?}: {err}");
    }
    let o = shard("2/2", &[("SLURM_JOB_GPUS", "3,4"), ("SWEEP_GPU_ADAPTER", "0")]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let notes = common::manifest(&tmp.path().join("run.shards/2-of-2"))["notes"].to_string();
    assert!(!notes.contains("Slurm"), "{notes}");
}
