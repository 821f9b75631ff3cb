//! A sharded sweep on a real Slurm: `scripts/slurm-local.sh up` brings up a one-node cluster,
//! `sweep-gpu slurm` writes the job array and merge job for tests/fixtures/quick72.toml (4 shards, CPU
//! backend), and the merged run is compared byte for byte with a single-process run. On the
//! way, one shard is killed mid-run and its array task fails; resubmitted alone, it resumes,
//! and the new merge job gives the same files. Last, a GPU sweep: the node declares two GPUs,
//! and each shard runs on the one Slurm gave it.
//!
//! Needs root and `slurm-wlm` + `munge` (Debian packages). Without them the test says why and
//! passes, unless `SWEEP_GPU_REQUIRE_SLURM=1` (`.ci/run`) makes that a failure.
#![cfg(unix)]

mod common;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_sweep-gpu");
const SCRIPT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/slurm-local.sh");
/// Longest wait for the jobs of one submission.
const JOB_WAIT: Duration = Duration::from_secs(300);

/// Why Slurm cannot be brought up here, if it cannot.
fn missing() -> Option<String> {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        return Some("not root (munged and slurmd need it)".into());
    }
    let path = std::env::var("PATH").unwrap_or_default() + ":/usr/sbin:/sbin";
    let absent: Vec<&str> = ["munged", "munge", "slurmctld", "slurmd", "sbatch", "squeue", "scancel", "srun"]
        .into_iter()
        .filter(|c| !path.split(':').any(|d| Path::new(d).join(c).is_file()))
        .collect();
    (!absent.is_empty()).then(|| {
        format!("{} not installed (apt-get install -y --no-install-recommends slurm-wlm munge)", absent.join(", "))
    })
}

/// The cluster `slurm-local.sh up` started; `down` when dropped, also after a failure.
struct Cluster {
    dir: PathBuf,
    port: u16,
    conf: PathBuf,
}

impl Cluster {
    fn script(&self, what: &str) -> std::process::Output {
        Command::new("bash")
            .arg(SCRIPT)
            .arg(what)
            .env("SLURM_LOCAL_DIR", &self.dir)
            .env("SLURM_LOCAL_PORT", self.port.to_string())
            .env("SLURM_LOCAL_GPUS", "2")
            .output()
            .unwrap()
    }

    fn up(dir: PathBuf) -> Cluster {
        // A port of its own, so that another local cluster (one left up by hand) is no bother.
        let port = 20000 + (std::process::id() % 5000) as u16 * 2;
        let c = Cluster { conf: dir.join("slurm.conf"), dir, port };
        let o = c.script("up");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "slurm-local.sh up failed: {err}");
        assert!(String::from_utf8_lossy(&o.stdout).contains(&format!("SLURM_CONF={}", c.conf.display())));
        eprintln!("{err}");
        c
    }

    fn cmd(&self, program: impl AsRef<std::ffi::OsStr>) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", &self.conf).env("RAYON_NUM_THREADS", "2");
        c
    }

    /// `(job id, state, reason)` of every job not yet ended.
    fn queue(&self) -> Vec<(String, String, String)> {
        let o = self.cmd("squeue").args(["-h", "-t", "PD,R,CG,CF,S", "-o", "%i|%T|%r"]).output().unwrap();
        assert!(o.status.success(), "squeue: {}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .filter_map(|l| {
                let f: Vec<&str> = l.trim().split('|').collect();
                (f.len() == 3).then(|| (f[0].to_string(), f[1].to_string(), f[2].to_string()))
            })
            .collect()
    }

    /// Waits until no job of `job` (an array's tasks included) is pending or running, or
    /// until `done` says the rest may wait; panics after [`JOB_WAIT`].
    fn wait(&self, job: &str, done: impl Fn(&[(String, String, String)]) -> bool) {
        let t0 = Instant::now();
        loop {
            let q = self.queue();
            let mine: Vec<_> =
                q.iter().filter(|(id, _, _)| id == job || id.starts_with(&format!("{job}_"))).cloned().collect();
            if mine.is_empty() || done(&mine) {
                return;
            }
            assert!(t0.elapsed() < JOB_WAIT, "job {job} still queued after {JOB_WAIT:?}: {mine:?}");
            std::thread::sleep(Duration::from_millis(200));
        }
    }

    /// Runs `submit.sh` (with `args`); returns the array's and the merge's job ids.
    fn submit(&self, submit: &Path, args: &[&str]) -> (String, String) {
        let o = self.cmd(submit).args(args).output().unwrap();
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success(), "submit.sh {args:?}: {}{out}", String::from_utf8_lossy(&o.stderr));
        let id = |k: &str| {
            out.split_whitespace()
                .find_map(|w| w.strip_prefix(k))
                .unwrap_or_else(|| panic!("submit.sh printed no {k}: {out}"))
                .to_string()
        };
        (id("shards="), id("merge="))
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let o = self.script("down");
        eprintln!("{}", String::from_utf8_lossy(&o.stderr));
    }
}

#[test]
fn a_sharded_sweep_on_slurm_with_a_killed_shard_resubmitted_merges_to_the_single_run() {
    if let Some(why) = missing() {
        if std::env::var("SWEEP_GPU_REQUIRE_SLURM").as_deref() == Ok("1") {
            panic!("SWEEP_GPU_REQUIRE_SLURM=1 but Slurm cannot run here: {why}");
        }
        eprintln!("Slurm test skipped: {why}");
        return;
    }
    let t0 = Instant::now();
    let tmp = tempfile::tempdir().unwrap();
    let cluster = Cluster::up(tmp.path().join("slurm"));

    let single = tmp.path().join("single");
    let o = cluster
        .cmd(BIN)
        .args(["run", "tests/fixtures/quick72.toml", "--backend", "cpu", "-q", "--out"])
        .arg(&single)
        .output();
    assert!(o.as_ref().unwrap().status.success(), "{}", String::from_utf8_lossy(&o.unwrap().stderr));

    let out = tmp.path().join("cluster");
    let o = cluster
        .cmd(BIN)
        .args(["slurm", "tests/fixtures/quick72.toml", "--shards", "4", "--backend", "cpu", "--time", "10", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let scripts = tmp.path().join("cluster.slurm");
    let submit = scripts.join("submit.sh");
    let shards = tmp.path().join("cluster.shards");

    // Shard 3 killed mid-run, as by a node going down: its finished chunks stay staged.
    let staging = shards.join(".3-of-4.staging");
    let mut child = cluster
        .cmd(BIN)
        .args(["run", "--shard", "3/4", "--backend", "cpu", "-q", "--chunk-lanes", "1", "--out"])
        .arg(&out)
        .arg(scripts.join("spec.toml"))
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let journaled = || std::fs::read_to_string(staging.join("journal.jsonl")).map_or(0, |t| t.lines().count());
    let t = Instant::now();
    while journaled() < 2 {
        assert!(child.try_wait().unwrap().is_none(), "shard 3 ended before two chunks were journaled");
        assert!(t.elapsed() < Duration::from_secs(60), "no journal after a minute");
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let kept = journaled();
    assert!((2..18).contains(&kept), "killed mid-run: {kept} of 18 chunks");
    // And its array task fails: something foreign sits in its directory.
    let blocker = shards.join("3-of-4").join("notes.txt");
    std::fs::create_dir_all(blocker.parent().unwrap()).unwrap();
    std::fs::write(&blocker, "in the way").unwrap();

    // `slurm --submit` writes the same scripts again and submits them.
    let o = cluster
        .cmd(BIN)
        .args([
            "slurm",
            "tests/fixtures/quick72.toml",
            "--shards",
            "4",
            "--backend",
            "cpu",
            "--time",
            "10",
            "--submit",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let id = |k: &str| {
        said.split_whitespace().find_map(|w| w.strip_prefix(k)).unwrap_or_else(|| panic!("{said}")).to_string()
    };
    let (array, merge) = (id("shards="), id("merge="));
    // The merge waits on the array, which fails at task 3.
    cluster.wait(&array, |_| false);
    for k in [1, 2, 4] {
        assert!(shards.join(format!("{k}-of-4/manifest.json")).is_file(), "shard {k} finished");
    }
    // Logs are named by array and task (%A_%a): a resubmission keeps the failed attempt's.
    let failed_log = scripts.join(format!("logs/shard-{array}_3.out"));
    let log3 = std::fs::read_to_string(&failed_log).unwrap();
    assert!(log3.contains("notes.txt") && log3.contains("not part of a sweep-gpu run"), "{log3}");
    assert!(staging.join("journal.jsonl").is_file(), "the failed task left the staged chunks");
    // Slurm cancels the merge whose dependency can never be met (--kill-on-invalid-dep).
    cluster.wait(&merge, |_| false);
    assert!(!out.exists(), "no merge before every shard succeeded");

    // Shard 3 alone, resubmitted: it resumes, and the new merge runs after it.
    std::fs::remove_file(&blocker).unwrap();
    let (array2, merge2) = cluster.submit(&submit, &["3"]);
    cluster.wait(&array2, |_| false);
    cluster.wait(&merge2, |_| false);
    let log3 = std::fs::read_to_string(scripts.join(format!("logs/shard-{array2}_3.out"))).unwrap();
    assert!(log3.contains(&format!("{kept} of 18 chunks are done")), "shard 3 resumed: {log3}");
    assert!(std::fs::read_to_string(&failed_log).unwrap().contains("notes.txt"), "the failed attempt's log is kept");
    let merge_log = std::fs::read_to_string(scripts.join(format!("logs/merge-{merge2}.out"))).unwrap();
    assert!(merge_log.contains("merged 4 shards"), "{merge_log}");
    common::assert_same_run(&single, &out);
    let m = common::manifest(&out);
    assert_eq!(m["merged_from"].as_array().unwrap().len(), 4);

    // On the GPUs: the node declares two (gres/gpu), each array task is given one by Slurm
    // (SLURM_JOB_GPUS = 0 or 1), and sweep-gpu finds it among the adapters it sees, here the
    // one test adapter: as a job whose devices are confined to its own sees it, numbered 0.
    if sweep_gpu::gpu::context::test_context(false).is_some() {
        let out = tmp.path().join("gpu");
        let o = cluster
            .cmd(BIN)
            .args(["slurm", "tests/fixtures/quick72.toml", "--shards", "2", "--gpus-per-shard", "1", "--time", "10"])
            .args(["--submit", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        let said = String::from_utf8_lossy(&o.stdout).into_owned();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let id = |k: &str| said.split_whitespace().find_map(|w| w.strip_prefix(k)).unwrap().to_string();
        cluster.wait(&id("shards="), |_| false);
        cluster.wait(&id("merge="), |_| false);
        for k in 1..=2 {
            let m = common::manifest(&tmp.path().join(format!("gpu.shards/{k}-of-2")));
            let notes = m["notes"].to_string();
            assert!(m["backend"].as_str().unwrap().starts_with("gpu ("), "shard {k}: {}", m["backend"]);
            assert!(
                (notes.contains("Slurm GPU 0") || notes.contains("Slurm GPU 1")) && notes.contains("numbered from 0"),
                "shard {k}: {notes}"
            );
        }
        assert_eq!(common::manifest(&out)["merged_from"].as_array().unwrap().len(), 2);
    }
    eprintln!("Slurm test: {:.1} s (cluster up, 7 array tasks, 3 merges)", t0.elapsed().as_secs_f64());
}
