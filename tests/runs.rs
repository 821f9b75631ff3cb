//! The run directory through the real binary: one run per directory view, the lock,
//! interrupt (SIGINT, SIGTERM, SIGKILL) and resume to the same bytes, provenance and
//! `run --from`. Runs use the CPU backend, whose output is deterministic.
#![cfg(unix)]

mod common;
use assert_cmd::Command;
use common::{files, manifest};
use predicates::prelude::PredicateBooleanExt;
use predicates::str::contains;
use serde_json::Value;
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_sweep-gpu");

fn bin() -> Command {
    Command::cargo_bin("sweep-gpu").unwrap()
}

/// tests/fixtures/quick72.toml (72 points, about 2 s on two cores) with its figures as asked.
fn quick_spec(dir: &Path, figures: bool) -> PathBuf {
    let text = std::fs::read_to_string("tests/fixtures/quick72.toml").unwrap() + &format!("figures = {figures}\n");
    let p = dir.join(format!("quick-{figures}.toml"));
    std::fs::write(&p, text).unwrap();
    p
}

/// `sweep-gpu run SPEC --backend cpu -q --out OUT` plus `extra`, started in the background.
fn spawn(spec: &Path, out: &Path, extra: &[&str]) -> Child {
    std::process::Command::new(BIN)
        .args(["run", "--backend", "cpu", "-q", "--out"])
        .arg(out)
        .arg(spec)
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn stderr_of(child: Child) -> (std::process::ExitStatus, String) {
    let out = child.wait_with_output().unwrap();
    (out.status, String::from_utf8_lossy(&out.stderr).into_owned())
}

fn staging(out: &Path) -> PathBuf {
    out.parent().unwrap().join(format!(".{}.staging", out.file_name().unwrap().to_str().unwrap()))
}

/// Lines in the staged journal (0 while there is none).
fn journaled(out: &Path) -> usize {
    std::fs::read_to_string(staging(out).join("journal.jsonl")).map_or(0, |t| t.lines().count())
}

/// Waits (polling) until `ready` holds; panics after a minute or if `child` ends first.
fn wait_until(child: &mut Child, what: &str, ready: impl Fn() -> bool) {
    let t0 = Instant::now();
    while !ready() {
        if let Some(s) = child.try_wait().unwrap() {
            panic!("the run ended ({s}) before {what}");
        }
        assert!(t0.elapsed() < Duration::from_secs(60), "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn signal(child: &Child, sig: i32) {
    // SAFETY: sending a signal to our own child process.
    assert_eq!(unsafe { libc::kill(child.id() as i32, sig) }, 0);
}

/// The manifest less what differs between two runs of the same spec by nature
/// ([`common::stable_manifest`]), keeping the chunk plan and the spec's path: a resumed run
/// and `run --from` have both of the original.
fn stable(m: Value) -> Value {
    let (chunks, spec_path) = (m["chunks"].clone(), m["spec_path"].clone());
    let mut s = common::stable_manifest(m);
    s["chunks"] = chunks;
    s["spec_path"] = spec_path;
    s
}

/// `sweep-gpu run --backend cpu -q --out OUT SPEC` with `extra`, to assert on.
fn run_cpu(spec: &Path, out: &Path, extra: &[&str]) -> assert_cmd::assert::Assert {
    bin().args(["run", "--backend", "cpu", "-q", "--out"]).arg(out).arg(spec).args(extra).assert()
}

fn names_beside(out: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(out.parent().unwrap())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    v.sort();
    v
}

#[test]
fn runs_interrupted_by_sigint_sigterm_and_sigkill_resume_to_the_same_bytes() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = quick_spec(tmp.path(), true);
    let chunks = ["--chunk-lanes", "6"]; // 12 chunks
    let whole = tmp.path().join("whole");
    let (status, err) = stderr_of(spawn(&spec, &whole, &chunks));
    assert!(status.success(), "{err}");

    let out = tmp.path().join("cut");
    let lock = tmp.path().join(".cut.lock");
    // SIGINT once two chunks are journaled: exit 130, the chunks stay staged, no lock left.
    let mut run = spawn(&spec, &out, &chunks);
    wait_until(&mut run, "2 chunks", || journaled(&out) >= 2);
    signal(&run, libc::SIGINT);
    let (status, err) = stderr_of(run);
    assert_eq!(status.code(), Some(130), "{err}");
    assert!(err.contains("interrupted by SIGINT") && err.contains("--resume"), "{err}");
    let first = journaled(&out);
    assert!((2..12).contains(&first), "{first} chunks journaled");
    assert!(!out.exists(), "nothing is published before the run completes");
    assert!(!lock.exists(), "the lock goes with the run");

    // Resume, SIGKILL it mid-run: nothing can clean up, the journal must do.
    let mut run = spawn(&spec, &out, &["--resume", chunks[0], chunks[1]]);
    wait_until(&mut run, "2 more chunks", || journaled(&out) >= first + 2);
    run.kill().unwrap();
    let (status, _) = stderr_of(run);
    assert_eq!(status.signal(), Some(libc::SIGKILL));
    let second = journaled(&out);
    assert!(second >= first + 2 && second < 12, "{second} chunks journaled");
    // Damage the record of the second chunk in points.csv and tear the journal's tail, as a
    // kill during a write could: both must be redone.
    let st = staging(&out);
    let journal = std::fs::read_to_string(st.join("journal.jsonl")).unwrap();
    let rec: Value = serde_json::from_str(journal.lines().next().unwrap()).unwrap();
    let end0 = rec["files"][0]["end"].as_u64().unwrap() as usize;
    assert_eq!(rec["files"][0]["file"], "points.csv");
    let mut points = std::fs::read(st.join("points.csv")).unwrap();
    points[end0 + 5] ^= 1;
    std::fs::write(st.join("points.csv"), points).unwrap();
    std::fs::write(st.join("journal.jsonl"), journal + "{\"chunk\": 9, \"lan").unwrap();

    // Resume: chunk 2 on is integrated again; SIGTERM while the figures are drawn: 143.
    let mut run = spawn(&spec, &out, &["--resume"]);
    wait_until(&mut run, "the figures", || st.join("figures").exists());
    signal(&run, libc::SIGTERM);
    let (status, err) = stderr_of(run);
    assert_eq!(status.code(), Some(143), "{err}");
    assert!(err.contains("chunk 2 on do not match the journal"), "{err}");
    assert!(err.contains("interrupted by SIGTERM: 12 of 12 chunks"), "{err}");
    assert!(!out.exists());

    // The last resume finishes: the same bytes as the uninterrupted run.
    let (status, err) = stderr_of(spawn(&spec, &out, &["--resume"]));
    assert!(status.success(), "{err}");
    assert!(err.contains("12 of 12 chunks are done"), "{err}");
    common::assert_same_run(&whole, &out);
    let m = manifest(&out);
    assert_eq!(stable(m.clone()), stable(manifest(&whole)));
    let events: Vec<&str> = m["history"].as_array().unwrap().iter().map(|e| e["event"].as_str().unwrap()).collect();
    assert_eq!(events, ["started", "interrupted", "resumed", "resumed", "interrupted", "resumed", "completed"]);
    assert_eq!(names_beside(&out), ["cut", "quick-true.toml", "whole"], "no lock, staging or old run left");
}

#[test]
fn resume_refuses_another_spec_and_a_fresh_run_discards_the_staged_one() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = quick_spec(tmp.path(), false);
    let out = tmp.path().join("d");
    let mut run = spawn(&spec, &out, &["--chunk-lanes", "6"]);
    wait_until(&mut run, "a chunk", || journaled(&out) >= 1);
    signal(&run, libc::SIGINT);
    assert_eq!(run.wait().unwrap().code(), Some(130));
    let staged = std::fs::read(staging(&out).join("journal.jsonl")).unwrap();
    // Another record length is another run.
    let other = tmp.path().join("other.toml");
    std::fs::write(&other, std::fs::read_to_string(&spec).unwrap().replace("record_revs = 64", "record_revs = 32"))
        .unwrap();
    bin()
        .args(["run", "--backend", "cpu", "-q", "--resume", "--out"])
        .arg(&out)
        .arg(&other)
        .assert()
        .code(2)
        .stderr(contains("the spec differs from the staged one").and(contains("record_revs = 64")));
    // So is another backend.
    bin()
        .args(["run", "--backend", "auto", "-q", "--resume", "--out"])
        .arg(&out)
        .arg(&spec)
        .assert()
        .code(2)
        .stderr(contains("backend = \"cpu\""));
    assert_eq!(std::fs::read(staging(&out).join("journal.jsonl")).unwrap(), staged, "staging untouched");
    // Without --resume the staged run is discarded, and the new run completes.
    bin()
        .args(["run", "--backend", "cpu", "-q", "--out"])
        .arg(&out)
        .arg(&other)
        .assert()
        .success()
        .stderr(contains("discarding the interrupted run"));
    assert_eq!(manifest(&out)["spec"]["integration"]["record_revs"], 32);
    assert_eq!(names_beside(&out), ["d", "other.toml", "quick-false.toml"]);
    // --resume on a complete run of the same spec has nothing to do.
    bin()
        .args(["run", "--backend", "cpu", "-q", "--resume", "--out"])
        .arg(&out)
        .arg(&other)
        .assert()
        .success()
        .stdout(contains("already holds this run, complete"));
}

#[test]
fn a_second_run_into_a_busy_directory_fails_at_once_and_a_killed_one_is_cleared() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = quick_spec(tmp.path(), false);
    let out = tmp.path().join("busy");
    let mut first = spawn(&spec, &out, &["--chunk-lanes", "2"]);
    wait_until(&mut first, "a chunk", || journaled(&out) >= 1);
    let t0 = Instant::now();
    bin()
        .args(["run", "--backend", "cpu", "-q", "--out"])
        .arg(&out)
        .arg(&spec)
        .assert()
        .code(2)
        .stderr(contains("another sweep-gpu run is writing to").and(contains(format!("pid {}", first.id()))));
    assert!(t0.elapsed() < Duration::from_secs(10), "refused at once, not after waiting");
    assert!(first.try_wait().unwrap().is_none(), "the first run goes on");
    first.kill().unwrap();
    first.wait().unwrap();
    assert!(tmp.path().join(".busy.lock").exists() && staging(&out).exists(), "left by the kill");
    // The next run takes the free lock, clears the stale staging and leaves nothing beside.
    bin()
        .args(["run", "--backend", "cpu", "-q", "--out"])
        .arg(&out)
        .arg(&spec)
        .assert()
        .success()
        .stderr(contains("discarding"));
    assert_eq!(names_beside(&out), ["busy", "quick-false.toml"]);
}

#[test]
fn a_second_run_replaces_the_first_whole_and_plot_checks_the_files() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("d");
    let first = tmp.path().join("first.toml");
    std::fs::write(
        &first,
        "name = \"first\"\n[axes]\nspeed_rad_s = [300, 600, 900]\nclearance_um = [10, 20]\n\
         [integration]\ntransient_revs = 32\nrecord_revs = 32\n[output]\npoincare = true\nspectra = true\n",
    )
    .unwrap();
    bin().args(["run", "--backend", "cpu", "-q", "--out"]).arg(&out).arg(&first).assert().success();
    let figs = |d: &Path| -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d.join("figures"))
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        v.sort();
        v
    };
    assert!(figs(&out).iter().any(|f| f.starts_with("bifurcation_")));
    assert!(figs(&out).iter().any(|f| f.starts_with("spectrum-map_")));
    let old_poincare = std::fs::read(out.join("poincare.csv")).unwrap();
    let second = tmp.path().join("second.toml");
    std::fs::write(
        &second,
        "name = \"second\"\n[axes]\nspeed_rad_s = [400, 800]\nclearance_um = 30\n\
         [integration]\ntransient_revs = 32\nrecord_revs = 32\n[output]\npoincare = false\nspectra = false\n",
    )
    .unwrap();
    bin().args(["run", "--backend", "cpu", "-q", "--out"]).arg(&out).arg(&second).assert().success();
    let mut names: Vec<String> =
        std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    names.sort();
    assert_eq!(
        names,
        ["figures", "manifest.json", "points.csv", "points.parquet", "report.html"],
        "nothing of the first run is left"
    );
    let after = figs(&out);
    assert!(!after.iter().any(|f| f.starts_with("bifurcation_") || f.starts_with("spectrum-map_")), "{after:?}");
    assert!(after.iter().any(|f| f.starts_with("freq-amp_")), "{after:?}");
    assert_eq!(manifest(&out)["spec"]["name"], "second");
    // `plot` accepts the directory as it is, and redraws the same figures.
    bin().arg("plot").arg(&out).assert().success();
    assert_eq!(figs(&out), after);
    // A file of another run beside them is refused, naming it; --no-verify draws anyway.
    std::fs::write(out.join("poincare.csv"), &old_poincare).unwrap();
    bin()
        .arg("plot")
        .arg(&out)
        .assert()
        .code(2)
        .stderr(contains("poincare.csv").and(contains("not part of the run the manifest describes")));
    bin().args(["plot", "--no-verify"]).arg(&out).assert().success();
    std::fs::remove_file(out.join("poincare.csv")).unwrap();
    // So is an edited table.
    let p = out.join("points.csv");
    let text = std::fs::read_to_string(&p).unwrap();
    std::fs::write(&p, text.replacen(",ok,", ",nan,", 1)).unwrap();
    bin().arg("plot").arg(&out).assert().code(2).stderr(contains("points.csv does not match").and(contains("SHA-256")));
}

#[test]
fn a_directory_of_other_files_is_not_replaced() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("mine");
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join("notes.txt"), "keep me").unwrap();
    bin()
        .args(["run", "tests/fixtures/quick72.toml", "--backend", "cpu", "-q", "--out"])
        .arg(&out)
        .assert()
        .code(2)
        .stderr(contains("notes.txt").and(contains("not part of a sweep-gpu run")));
    assert_eq!(std::fs::read_to_string(out.join("notes.txt")).unwrap(), "keep me");
    assert_eq!(names_beside(&out), ["mine"], "no lock or staging left on the refusal");
}

#[test]
fn the_mesa_runtime_directory_is_one_per_user_not_one_per_invocation() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = tmp.path().join("s.toml");
    std::fs::write(&spec, "backend = \"cpu\"\n[axes]\nspeed_rad_s = 300\n").unwrap();
    let tmpdir = tmp.path().join("tmp");
    std::fs::create_dir(&tmpdir).unwrap();
    for _ in 0..3 {
        bin().env_remove("XDG_RUNTIME_DIR").env("TMPDIR", &tmpdir).arg("check").arg(&spec).assert().success();
    }
    let entries: Vec<_> = std::fs::read_dir(&tmpdir).unwrap().map(|e| e.unwrap()).collect();
    assert_eq!(entries.len(), 1, "{entries:?}");
    // SAFETY: getuid has no preconditions.
    let uid = unsafe { libc::getuid() };
    assert_eq!(entries[0].file_name().into_string().unwrap(), format!("sweep-gpu-xdg-{uid}"));
    use std::os::unix::fs::PermissionsExt;
    assert_eq!(entries[0].metadata().unwrap().permissions().mode() & 0o777, 0o700);
}

fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

#[test]
fn the_manifest_says_where_a_run_came_from_and_from_reproduces_it() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = tmp.path().join("prov.toml");
    let text = "# provenance test\nname = \"prov\"   # a comment kept verbatim\n[axes]\nspeed_rad_s = [300, 700]\n\
                clearance_um = [10, 20]\n[integration]\ntransient_revs = 32\nrecord_revs = 32\n\
                [output]\ndir = \"unused\"\npoincare = true\n";
    std::fs::write(&spec, text).unwrap();
    let a = tmp.path().join("a");
    bin().args(["run", "--backend", "cpu", "-q", "--out"]).arg(&a).arg(&spec).assert().success();
    let m = manifest(&a);
    assert_eq!(m["spec_text"], text);
    assert_eq!(m["spec_path"], spec.display().to_string());
    assert_eq!(m["overrides"]["backend"], "cpu");
    assert_eq!(m["overrides"]["out"], a.display().to_string());
    let cl: Vec<&str> = m["command_line"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
    assert_eq!(&cl[1..], ["run", "--backend", "cpu", "-q", "--out", a.to_str().unwrap(), spec.to_str().unwrap()]);
    assert_eq!(m["precision"], "f64", "the CPU ran in f64");
    assert_eq!(m["spec"]["precision"], "f32", "what the spec asked of a GPU kernel");
    assert!(m["backend"].as_str().unwrap().starts_with("cpu"));
    assert_eq!(m["adapter"], Value::Null);
    let b = &m["build"];
    assert_eq!(b["version"], env!("CARGO_PKG_VERSION"));
    let commit = b["git_commit"].as_str().unwrap();
    assert!(commit == "unknown" || (commit.len() == 40 && commit.chars().all(|c| c.is_ascii_hexdigit())), "{commit}");
    if let Ok(o) = std::process::Command::new("git").args(["rev-parse", "HEAD"]).output() {
        if o.status.success() {
            assert_eq!(commit, String::from_utf8_lossy(&o.stdout).trim(), "built from this checkout's HEAD");
        }
    }
    assert!(["debug", "release"].contains(&b["profile"].as_str().unwrap()), "{b}");
    assert!(b["wgpu"].as_str().unwrap().starts_with("30."), "{b}");
    assert!(b["rustc"].as_str().unwrap().starts_with("rustc "), "{b}");
    let rfc3339 = |s: &str| {
        let c: Vec<char> = s.chars().collect();
        c.len() == 20 && c[4] == '-' && c[10] == 'T' && c[19] == 'Z' && s[..4].parse::<u32>().is_ok_and(|y| y >= 2024)
    };
    let (t0, t1) = (m["started_utc"].as_str().unwrap(), m["finished_utc"].as_str().unwrap());
    assert!(rfc3339(t0) && rfc3339(t1) && t0 <= t1, "{t0} {t1}");
    assert!(!m["host"]["cpu_model"].as_str().unwrap().is_empty());
    assert!(m["host"]["logical_cpus"].as_u64().unwrap() >= 1);
    // Every file but the manifest is listed with its size and SHA-256.
    let listed: BTreeMap<String, (u64, String)> = m["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            (f["path"].as_str().unwrap().into(), (f["bytes"].as_u64().unwrap(), f["sha256"].as_str().unwrap().into()))
        })
        .collect();
    let on_disk = files(&a);
    assert_eq!(listed.keys().collect::<Vec<_>>(), on_disk.keys().collect::<Vec<_>>());
    for (k, v) in &on_disk {
        assert_eq!(listed[k], (v.len() as u64, sha256_hex(v)), "{k}");
    }
    assert!(listed.contains_key("poincare.csv") && listed.keys().any(|k| k.starts_with("figures/")));
    // `run --from` reruns the stored text, with the stored --backend, into another directory.
    let b_dir = tmp.path().join("b");
    let from = a.join("manifest.json");
    bin().args(["run", "-q", "--from"]).arg(&from).arg("--out").arg(&b_dir).assert().success();
    common::assert_same_run(&a, &b_dir);
    let mb = manifest(&b_dir);
    assert_eq!(mb["spec_text"], text);
    assert_eq!(mb["overrides"]["backend"], "cpu");
    assert_eq!(stable(mb), stable(m));
    bin().args(["run", "--from"]).arg(a.join("points.csv")).assert().code(2).stderr(contains("--from"));
    // The stored `out` is absolute (a temporary directory): a rerun goes there only by --out.
    bin()
        .args(["run", "-q", "--from"])
        .arg(&from)
        .assert()
        .code(2)
        .stderr(contains("`overrides.out`").and(contains("give --out")));
    // An edited spec_text (here one more revolution recorded) no longer gives the resolved
    // spec_toml beside it: refused, naming the manifest, before anything runs.
    let mut edited = manifest(&a);
    let spec_text = edited["spec_text"].as_str().unwrap().to_string();
    let changed = spec_text.replacen("record_revs = ", "record_revs = 1", 1);
    assert_ne!(changed, spec_text, "the spec sets record_revs");
    edited["spec_text"] = changed.into();
    let tampered = tmp.path().join("tampered.json");
    std::fs::write(&tampered, serde_json::to_string(&edited).unwrap()).unwrap();
    let c_dir = tmp.path().join("c");
    bin()
        .args(["run", "-q", "--from"])
        .arg(&tampered)
        .arg("--out")
        .arg(&c_dir)
        .assert()
        .code(2)
        .stderr(contains("`--from`").and(contains("does not give its spec_toml")));
    assert!(!c_dir.exists(), "nothing is run from an edited spec_text");
}

/// Nothing is written through a link, into a FIFO or onto a directory planted where the tool
/// writes: the lock, a table, `static --csv`. Each is refused (exit 2), the link's target and
/// the other thing are untouched, and no temporary is left behind.
#[test]
fn links_fifos_and_directories_where_a_file_goes_are_refused_and_left_alone() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = quick_spec(tmp.path(), false);
    let precious = tmp.path().join("precious.txt");
    std::fs::write(&precious, "mine").unwrap();
    // The lock of `out` is a link to a user file.
    let out = tmp.path().join("base");
    std::os::unix::fs::symlink(&precious, tmp.path().join(".base.lock")).unwrap();
    run_cpu(&spec, &out, &[]).code(2).stderr(contains(".base.lock").and(contains("symbolic link")));
    assert_eq!(std::fs::read_to_string(&precious).unwrap(), "mine");
    assert!(!out.exists());
    // `static --csv` onto a link, a FIFO and a directory.
    let fifo = tmp.path().join("fifo");
    let c = std::ffi::CString::new(fifo.as_os_str().as_encoded_bytes()).unwrap();
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    let link = tmp.path().join("link.csv");
    std::os::unix::fs::symlink(&precious, &link).unwrap();
    let dir = tmp.path().join("dir.csv");
    std::fs::create_dir(&dir).unwrap();
    let reports = tempfile::tempdir().unwrap();
    for (target, kind) in [(&link, "a symbolic link"), (&fifo, "a FIFO"), (&dir, "a directory")] {
        let before = names_beside(&precious);
        bin()
            .args(["static", "--law", "hertz", "--out"])
            .arg(reports.path().join("st"))
            .arg("--csv")
            .arg(target)
            .assert()
            .code(2)
            .stderr(contains(kind).and(contains("not a regular file")));
        assert_eq!(names_beside(&precious), before, "no temporary left beside {}", target.display());
    }
    assert_eq!(std::fs::read_to_string(&precious).unwrap(), "mine");
    assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
    assert!(std::fs::read_dir(&dir).unwrap().next().is_none());
}

/// A run removes or adopts only what proves to be its own: a user's `.base.old-photos/`, a
/// `.base.old-7/` of other files with `base` absent, and a `.base.staging` that is no staging
/// are left alone; a run directory named with a leading `.` is refused.
#[test]
fn a_run_never_removes_or_adopts_directories_it_did_not_make() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = quick_spec(tmp.path(), false);
    let out = tmp.path().join("base");
    let photos = tmp.path().join(".base.old-photos");
    let mine = tmp.path().join(".base.old-7");
    for d in [&photos, &mine] {
        std::fs::create_dir(d).unwrap();
        std::fs::write(d.join("holiday.jpg"), "mine").unwrap();
    }
    run_cpu(&spec, &out, &[]).success().stderr(contains("left").and(contains(".base.old-7")).and(contains("alone")));
    for d in [&photos, &mine] {
        assert_eq!(std::fs::read_to_string(d.join("holiday.jpg")).unwrap(), "mine", "{}", d.display());
    }
    assert!(out.join("manifest.json").is_file(), "base is the new run, not the adopted folder");
    assert!(!out.join("holiday.jpg").exists());
    // A staging directory holding a user's file is not discarded by a fresh run.
    let staging = tmp.path().join(".base.staging");
    std::fs::create_dir(&staging).unwrap();
    std::fs::write(staging.join("notes.txt"), "mine").unwrap();
    run_cpu(&spec, &out, &[]).code(2).stderr(contains(".base.staging").and(contains("notes.txt")));
    assert_eq!(std::fs::read_to_string(staging.join("notes.txt")).unwrap(), "mine");
    // `--out` may not name one of those siblings.
    run_cpu(&spec, &tmp.path().join(".base.staging"), &[]).code(2).stderr(contains("starts with `.`"));
}

/// `--out` naming a symlink is refused (its lock and staging would go beside the target), and
/// `plot` writes no figure through a symlinked `figures/`.
#[test]
fn a_symlinked_output_directory_or_figures_directory_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = quick_spec(tmp.path(), false);
    let elsewhere = tmp.path().join("elsewhere");
    std::fs::create_dir(&elsewhere).unwrap();
    let link = tmp.path().join("link");
    std::os::unix::fs::symlink(&elsewhere, &link).unwrap();
    run_cpu(&spec, &link, &[])
        .code(2)
        .stderr(contains("is a symbolic link").and(contains("name the directory itself")));
    assert_eq!(std::fs::read_dir(&elsewhere).unwrap().count(), 0);
    assert_eq!(names_beside(&link), ["elsewhere", "link", "quick-false.toml"], "no lock or staging beside");
    // A finished run whose figures/ is then a link to a directory of the user's.
    let out = tmp.path().join("run");
    run_cpu(&spec, &out, &[]).success();
    // Its tables without their manifest: drawn, with a warning.
    std::fs::remove_file(out.join("manifest.json")).unwrap();
    bin().arg("plot").arg(&out).assert().success().stderr(contains("has no manifest.json").and(contains("unverified")));
    let _ = std::fs::remove_dir_all(out.join("figures"));
    std::os::unix::fs::symlink(&elsewhere, out.join("figures")).unwrap();
    bin()
        .args(["plot", "--no-verify"])
        .arg(&out)
        .assert()
        .code(2)
        .stderr(contains("figures").and(contains("is a symbolic link")));
    assert_eq!(std::fs::read_dir(&elsewhere).unwrap().count(), 0, "nothing drawn into the link's target");
}

/// `--resume` trusts no edited plan: a run.json whose lanes per chunk no longer match its
/// journal is refused, naming both (it gave duplicated rows before).
#[test]
fn resume_refuses_an_edited_chunk_plan() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = quick_spec(tmp.path(), false);
    let out = tmp.path().join("plan");
    let mut child = spawn(&spec, &out, &["--chunk-lanes", "2"]);
    wait_until(&mut child, "a chunk", || journaled(&out) >= 1);
    child.kill().unwrap();
    child.wait().unwrap();
    let run_json = staging(&out).join("run.json");
    let mut plan: Value = serde_json::from_str(&std::fs::read_to_string(&run_json).unwrap()).unwrap();
    assert_eq!(plan["chunks"]["lanes_per_chunk"], 2, "{plan}");
    let chunks = plan["chunks"]["chunks"].as_u64().unwrap();
    // Three per chunk with the chunk count adjusted to match: the journal still says two.
    plan["chunks"]["lanes_per_chunk"] = 3.into();
    plan["chunks"]["chunks"] = (chunks * 2).div_ceil(3).into();
    std::fs::write(&run_json, serde_json::to_string(&plan).unwrap()).unwrap();
    run_cpu(&spec, &out, &["--resume"]).code(2).stderr(
        contains("journaled chunk 0 holds lanes 0..2, the plan gives chunk 0 lanes 0..3").and(contains("edited")),
    );
    // A plan whose chunk count does not fit its lanes.
    plan["chunks"]["lanes_per_chunk"] = 2.into();
    plan["chunks"]["chunks"] = (chunks + 5).into();
    std::fs::write(&run_json, serde_json::to_string(&plan).unwrap()).unwrap();
    run_cpu(&spec, &out, &["--resume"]).code(2).stderr(contains("does not fit the"));
}

/// Fault injection at every step of publishing ([`sweep_gpu::stop::KILL_POINTS`]): a run
/// SIGKILLed there is finished by `run --resume` to the bytes of a run never killed, with
/// nothing of the staging (or of the earlier run it replaced) left. The swap and the removal
/// of the earlier run are also tried over one.
#[test]
fn a_kill_at_every_step_of_publishing_is_finished_by_resume() {
    let tmp = tempfile::tempdir().unwrap();
    // Quick72 cut to 8 points: publishing, not integration, is under test.
    let small = |figures: bool| {
        let text = std::fs::read_to_string(quick_spec(tmp.path(), figures)).unwrap();
        let p = tmp.path().join(format!("small-{figures}.toml"));
        std::fs::write(&p, text.replace("steps = 12", "steps = 4").replace("[10, 20, 40]", "[10, 40]")).unwrap();
        p
    };
    let (spec, earlier) = (small(true), small(false));
    let whole = tmp.path().join("whole");
    run_cpu(&spec, &whole, &[]).success();
    let over_a_run = ["publish:swap", "publish:old"];
    let cases = sweep_gpu::stop::KILL_POINTS
        .iter()
        .filter(|p| **p != "publish:old")
        .map(|p| (*p, false))
        .chain(over_a_run.iter().map(|p| (*p, true)));
    for (i, (point, over)) in cases.enumerate() {
        let out = tmp.path().join(format!("k{i}")).join("out");
        std::fs::create_dir_all(out.parent().unwrap()).unwrap();
        if over {
            run_cpu(&earlier, &out, &[]).success();
        }
        let killed = bin()
            .args(["run", "--backend", "cpu", "-q", "--out"])
            .arg(&out)
            .arg(&spec)
            .env(sweep_gpu::stop::KILL_AT_ENV, point)
            .output()
            .unwrap();
        assert_eq!(killed.status.signal(), Some(libc::SIGKILL), "killed at {point}, over a run: {over}");
        run_cpu(&spec, &out, &["--resume"]).success();
        common::assert_same_run(&whole, &out);
        assert_eq!(names_beside(&out), ["out"], "{point}, over a run: {over}");
    }
}

/// A kill after the bookkeeping is dropped but before the swap leaves the complete run in the
/// staging: `--resume` publishes it as it is (no integration again), and no temporary a killed
/// writer left there is published with it.
#[test]
fn resume_after_a_kill_during_publishing_publishes_the_staged_run() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = quick_spec(tmp.path(), false);
    let out = tmp.path().join("pub");
    run_cpu(&spec, &out, &[]).success();
    let made = common::files(&out);
    let manifest_made = std::fs::read(out.join("manifest.json")).unwrap();
    // The state such a kill leaves: the run complete in the staging, nothing at `pub`, and a
    // temporary of a process that is gone (no PID is this large).
    std::fs::rename(&out, staging(&out)).unwrap();
    std::fs::write(staging(&out).join(".points.parquet.4194305.partial"), "half").unwrap();
    // Killed after run.json went, before the journal did.
    std::fs::write(staging(&out).join("journal.jsonl"), "{}\n").unwrap();
    let t0 = Instant::now();
    run_cpu(&spec, &out, &["--resume"]).success().stdout(contains("published the complete run staged in"));
    assert!(t0.elapsed() < Duration::from_secs(20));
    assert_eq!(std::fs::read(out.join("manifest.json")).unwrap(), manifest_made);
    assert!(!staging(&out).exists());
    assert_eq!(common::files(&out), made, "the staged run, published as it was");
    assert_eq!(names_beside(&out), ["pub", "quick-false.toml"]);
}

/// `static --out` writes only into a directory that is new, empty or its own (its
/// `static.json` lists every file unchanged): a run directory, a user's same-named CSV or a file
/// edited since are refused (exit 2) and left as they were; a rerun into its own directory,
/// `--csv` inside it included, replaces its files.
#[test]
fn static_writes_only_into_its_own_directory() {
    let tmp = tempfile::tempdir().unwrap();
    let st = tmp.path().join("st");
    let statics = |out: &std::path::Path| {
        let mut c = bin();
        c.args(["static", "--law", "hertz", "--out"]).arg(out).arg("--csv").arg(out.join("cases.csv"));
        c
    };
    statics(&st).assert().success();
    statics(&st).assert().success();
    assert!(st.join("static.json").is_file() && st.join("cases.csv").is_file());
    // A run directory.
    let spec = quick_spec(tmp.path(), false);
    let run = tmp.path().join("run");
    run_cpu(&spec, &run, &[]).success();
    let manifest = std::fs::read(run.join("manifest.json")).unwrap();
    let names = |d: &std::path::Path| {
        let mut v: Vec<_> = std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name()).collect();
        v.sort();
        v
    };
    let before = names(&run);
    statics(&run).assert().code(2).stderr(contains("--out").and(contains("run directory")));
    assert_eq!(names(&run), before);
    assert_eq!(std::fs::read(run.join("manifest.json")).unwrap(), manifest);
    // A user's file of the same name.
    let user = tmp.path().join("user");
    std::fs::create_dir(&user).unwrap();
    std::fs::write(user.join("fig3_force_deformation.csv"), "mine").unwrap();
    statics(&user).assert().code(2).stderr(contains("fig3_force_deformation.csv").and(contains("static.json")));
    assert_eq!(std::fs::read_to_string(user.join("fig3_force_deformation.csv")).unwrap(), "mine");
    // A file static wrote, edited since.
    let fig4 = st.join("fig4_stiffness_force.csv");
    let mut edited = std::fs::read(&fig4).unwrap();
    edited.extend_from_slice(b"1,2\n");
    std::fs::write(&fig4, &edited).unwrap();
    statics(&st).assert().code(2).stderr(contains("fig4_stiffness_force.csv").and(contains("changed")));
    assert_eq!(std::fs::read(&fig4).unwrap(), edited);
}
