//! The Slurm job scripts of `sweep-gpu slurm`: a job array running one shard of a sweep per
//! task (each with `--resume`, so a resubmitted task continues where it stopped), the merge job
//! that runs once every task has succeeded, and the script that submits both.
//!
//! For a merged run directory `OUT` the files are, beside it:
//! * `OUT.slurm/`: `spec.toml` (the spec's text, frozen, so every shard runs the same spec),
//!   `shards.sbatch`, `merge.sbatch`, `submit.sh` and `logs/` (one log per task, one for the
//!   merge);
//! * `OUT.shards/K-of-N/`: shard `K`'s directory ([`crate::shard`]).
//!
//! `submit.sh` submits the array with `sbatch --parsable` and the merge with
//! `--dependency=afterok:<array job id>`; `submit.sh 3` (any `--array` list) submits those
//! tasks alone and a new merge after them.

use crate::error::InputError;
use crate::shard::{shards_dir, MAX_SHARDS};
use crate::spec::{BackendChoice, Spec};
use anyhow::{Context, Result};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// What `sweep-gpu slurm` was asked for.
#[derive(Debug, Clone)]
pub struct SlurmJob {
    /// The spec's text (written to `spec.toml`).
    pub spec_text: String,
    pub shards: usize,
    pub partition: Option<String>,
    /// Time limit per task, in a form `sbatch --time` takes.
    pub time: Option<String>,
    pub gpus_per_shard: Option<u32>,
    pub cpus_per_shard: Option<u32>,
    /// Memory per shard, in a form `sbatch --mem` takes (`8G`, `16000M`).
    pub mem_per_shard: Option<String>,
    /// Slurm account and QOS of every job.
    pub account: Option<String>,
    pub qos: Option<String>,
    /// Partition of the merge job (a CPU job); default the shards' partition unless the
    /// shards ask for GPUs, else Slurm's default partition.
    pub merge_partition: Option<String>,
    /// More `sbatch` options for the shards' array, each one `#SBATCH` line (`--constraint=a100`).
    pub sbatch_extra: Vec<String>,
    pub backend: Option<BackendChoice>,
    /// The merged run directory (absolute or relative to `workdir`).
    pub out: PathBuf,
    /// Where the scripts go (default `OUT.slurm`).
    pub scripts: Option<PathBuf>,
    /// The `sweep-gpu` binary the tasks run.
    pub binary: PathBuf,
    /// The directory the tasks run in.
    pub workdir: PathBuf,
}

/// The scripts written.
#[derive(Debug, Clone)]
pub struct Written {
    pub dir: PathBuf,
    pub shards_sbatch: PathBuf,
    pub merge_sbatch: PathBuf,
    pub submit: PathBuf,
    pub out: PathBuf,
    pub shards_dir: PathBuf,
}

/// Checks an `sbatch --time` value: `M`, `M:S`, `H:M:S`, `D-H`, `D-H:M`, `D-H:M:S` (whole
/// numbers) or `UNLIMITED`.
pub fn check_time(t: &str) -> Result<(), InputError> {
    let bad = || {
        InputError::new(
            "--time",
            format!("\"{t}\""),
            "must be a Slurm time limit: minutes, MM:SS, HH:MM:SS, D-HH, D-HH:MM, D-HH:MM:SS or UNLIMITED",
        )
    };
    if t.eq_ignore_ascii_case("unlimited") || t.eq_ignore_ascii_case("infinite") {
        return Ok(());
    }
    let (days, rest) = match t.split_once('-') {
        Some((d, r)) => (Some(d), r),
        None => (None, t),
    };
    let fields: Vec<&str> = rest.split(':').collect();
    let numeric = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    let ok = days.is_none_or(numeric)
        && fields.iter().all(|f| numeric(f))
        && match days {
            Some(_) => (1..=3).contains(&fields.len()),
            None => (1..=3).contains(&fields.len()),
        };
    if ok {
        Ok(())
    } else {
        Err(bad())
    }
}

/// Checks a partition name (a comma-separated list of names of letters, digits, `_ . -`).
pub fn check_partition(p: &str) -> Result<(), InputError> {
    check_names("--partition", p, "partition")
}

/// Checks `value` of `flag` as Slurm names of `what` (letters, digits, `_ . -`; several
/// separated by commas).
fn check_names(flag: &str, value: &str, what: &str) -> Result<(), InputError> {
    let ok = !value.is_empty()
        && value
            .split(',')
            .all(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_alphanumeric() || b"_.-".contains(&b)));
    if ok {
        Ok(())
    } else {
        Err(InputError::new(
            flag,
            format!("\"{value}\""),
            format!("must be a {what} name (letters, digits, `_`, `.`, `-`; several separated by commas)"),
        ))
    }
}

/// Checks an `sbatch --mem` value: a whole number with an optional unit K, M, G or T.
fn check_mem(m: &str) -> Result<(), InputError> {
    let digits = m.strip_suffix(['K', 'M', 'G', 'T']).unwrap_or(m);
    if !digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit()) {
        Ok(())
    } else {
        Err(InputError::new(
            "--mem-per-shard",
            format!("\"{m}\""),
            "must be a whole number with K, M, G or T (sbatch --mem), e.g. 8G",
        ))
    }
}

/// Checks an extra `#SBATCH` option: one `--name` or `--name=value`, no whitespace (an
/// `#SBATCH` line takes no quoting) and none of the options the scripts set themselves.
fn check_extra(o: &str) -> Result<(), InputError> {
    const OWN: &[&str] = &["--array", "--output", "--job-name", "--dependency", "--ntasks"];
    let bad = |why: &str| InputError::new("--sbatch", format!("\"{o}\""), why.to_string());
    if !o.starts_with("--") || o.len() < 3 || o.chars().any(|c| c.is_whitespace() || c.is_control()) {
        return Err(bad("must be one sbatch option `--name` or `--name=value` without whitespace"));
    }
    let name = o.split('=').next().unwrap_or(o);
    if OWN.contains(&name) {
        return Err(bad("is set by the scripts themselves; use the slurm command's own flags"));
    }
    Ok(())
}

/// `s` quoted for a POSIX shell.
fn quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

fn quote_path(p: &Path) -> String {
    quote(&p.display().to_string())
}

/// `name` with anything but letters, digits, `_ . -` replaced by `_` (a job name).
fn job_name(name: &str) -> String {
    name.chars().map(|c| if c.is_ascii_alphanumeric() || "_.-".contains(c) { c } else { '_' }).collect()
}

/// `dir` + `suffix` as a sibling name: `a/b` → `a/b.suffix`.
fn beside(dir: &Path, suffix: &str) -> PathBuf {
    let mut name = dir.file_name().map(|n| n.to_os_string()).unwrap_or_else(|| "out".into());
    name.push(suffix);
    dir.with_file_name(name)
}

/// The backend the shards run on: `--gpus-per-shard` implies `gpu`, so that a shard that
/// cannot get its GPU fails loudly instead of running on the CPU; `--backend cpu` with it is
/// a contradiction, refused.
fn shard_backend(job: &SlurmJob) -> Result<Option<BackendChoice>, InputError> {
    match (job.gpus_per_shard, job.backend) {
        (Some(_), None | Some(BackendChoice::Auto)) => Ok(Some(BackendChoice::Gpu)),
        (Some(g), Some(BackendChoice::Cpu)) => Err(InputError::new(
            "--backend",
            "cpu",
            format!("contradicts --gpus-per-shard {g}: a shard given a GPU runs on it; drop one of the two"),
        )),
        (_, b) => Ok(b),
    }
}

/// Writes the scripts of `job` for `spec` (parsed from `job.spec_text`); refuses more shards
/// than the spec has ensembles, a bad `--time` or `--partition`.
pub fn write(job: &SlurmJob, spec: &Spec) -> Result<Written> {
    if spec.mode == crate::spec::Mode::HarmonicBalance {
        return Err(InputError::new(
            "mode",
            "\"harmonic-balance\"",
            "runs in one process (`sweep-gpu run`, its branches in parallel on the node's cores), not in shards",
        )
        .into());
    }
    let backend = shard_backend(job)?;
    if let Some(t) = &job.time {
        check_time(t)?;
    }
    if let Some(p) = &job.partition {
        check_partition(p)?;
    }
    if let Some(p) = &job.merge_partition {
        check_names("--merge-partition", p, "partition")?;
    }
    if let Some(a) = &job.account {
        check_names("--account", a, "account")?;
    }
    if let Some(q) = &job.qos {
        check_names("--qos", q, "QOS")?;
    }
    if let Some(m) = &job.mem_per_shard {
        check_mem(m)?;
    }
    for o in &job.sbatch_extra {
        check_extra(o)?;
    }
    let n = job.shards;
    if n == 0 || n > MAX_SHARDS {
        return Err(InputError::new("--shards", n, format!("must be from 1 to {MAX_SHARDS}")).into());
    }
    let shape = crate::engine::PlanShape::of(spec)?;
    let lanes = shape.lanes().ok_or_else(crate::engine::too_many_steps)?;
    let units = lanes.div_ceil(crate::ensemble::ensemble_size(spec) as u64);
    if n as u64 > units {
        return Err(InputError::new(
            "--shards",
            n,
            format!("the spec has {units} lanes (or ensembles) to share out, so at most {units} shards"),
        )
        .into());
    }
    let abs = |p: &Path| if p.is_absolute() { p.to_path_buf() } else { job.workdir.join(p) };
    let out = abs(&job.out);
    let shards = shards_dir(&out);
    let dir = abs(&job.scripts.clone().unwrap_or_else(|| beside(&out, ".slurm")));
    let logs = dir.join("logs");
    // `#SBATCH` lines take no shell quoting, and `%` starts one of Slurm's file name patterns.
    if let Some(c) = logs.to_string_lossy().chars().find(|c| c.is_whitespace() || "\"'\\%".contains(*c)) {
        let key = if job.scripts.is_some() { "--scripts" } else { "--out" };
        return Err(InputError::new(
            key,
            format!("\"{}\"", dir.display()),
            format!("the scripts' directory is named in #SBATCH lines, so it may not hold {c:?} (whitespace, quotes, `\\` or `%`); choose another --scripts or --out"),
        )
        .into());
    }
    std::fs::create_dir_all(&logs).with_context(|| format!("creating {}", logs.display()))?;
    let spec_path = dir.join("spec.toml");
    crate::output::write_atomic(&spec_path, |w| Ok(w.write_all(job.spec_text.as_bytes())?))?;
    let name = job_name(&spec.name);
    let bin = quote_path(&job.binary);
    let head = |s: &mut String, what: &str, job_name: &str, log: &str, partition: Option<&String>| {
        let _ = writeln!(s, "#!/usr/bin/env bash");
        let _ = writeln!(s, "# Written by `sweep-gpu slurm` for spec `{}` ({n} shards): {what}.", spec.name);
        let _ = writeln!(s, "# Submit with submit.sh beside it.");
        let _ = writeln!(s, "#SBATCH --job-name={job_name}");
        let _ = writeln!(s, "#SBATCH --output={}", logs.join(log).display());
        let _ = writeln!(s, "#SBATCH --ntasks=1");
        for (option, value) in [
            ("partition", partition),
            ("time", job.time.as_ref()),
            ("account", job.account.as_ref()),
            ("qos", job.qos.as_ref()),
        ] {
            if let Some(v) = value {
                let _ = writeln!(s, "#SBATCH --{option}={v}");
            }
        }
    };
    // The merge is a CPU job: it goes where the shards go only if they ask for no GPU.
    let merge_partition =
        job.merge_partition.as_ref().or(job.partition.as_ref().filter(|_| job.gpus_per_shard.is_none()));
    let mut sh = String::new();
    // %A_%a: a resubmitted task writes a new log beside its failed attempt's.
    head(&mut sh, "one shard per array task", &format!("sweep-{name}"), "shard-%A_%a.out", job.partition.as_ref());
    let _ = writeln!(sh, "#SBATCH --array=1-{n}");
    if let Some(c) = job.cpus_per_shard {
        let _ = writeln!(sh, "#SBATCH --cpus-per-task={c}");
    }
    if let Some(g) = job.gpus_per_shard {
        let _ = writeln!(sh, "#SBATCH --gres=gpu:{g}");
    }
    if let Some(m) = &job.mem_per_shard {
        let _ = writeln!(sh, "#SBATCH --mem={m}");
    }
    for o in &job.sbatch_extra {
        let _ = writeln!(sh, "#SBATCH {o}");
    }
    let _ = writeln!(sh, "set -euo pipefail");
    let _ = writeln!(sh, "cd {}", quote_path(&job.workdir));
    let _ = writeln!(
        sh,
        "k=${{SLURM_ARRAY_TASK_ID:?submit this script with sbatch (submit.sh), which sets SLURM_ARRAY_TASK_ID}}"
    );
    if job.gpus_per_shard.is_some() {
        let _ = writeln!(
            sh,
            "# Each task runs on the first GPU Slurm gave it: sweep-gpu reads SLURM_STEP_GPUS or\n\
             # SLURM_JOB_GPUS and finds that GPU among the adapters it sees, numbered as on the\n\
             # node or, under cgroup ConstrainDevices, from 0. Set {env} to override.",
            env = crate::gpu::ADAPTER_ENV
        );
    }
    let backend = backend.map(|b| format!(" --backend {}", b.name())).unwrap_or_default();
    let _ = writeln!(
        sh,
        "exec {bin} run {} --shard \"$k/{n}\" --resume --quiet --out {}{backend}",
        quote_path(&spec_path),
        quote_path(&out)
    );
    let mut merge = String::new();
    head(&mut merge, "the merge of the shards", &format!("sweep-{name}-merge"), "merge-%j.out", merge_partition);
    let _ = writeln!(merge, "set -euo pipefail");
    let _ = writeln!(merge, "cd {}", quote_path(&job.workdir));
    let _ = writeln!(merge, "shards=()");
    let _ = writeln!(merge, "for k in $(seq 1 {n}); do shards+=({}/\"$k-of-{n}\"); done", quote_path(&shards));
    let _ = writeln!(merge, "exec {bin} merge {} \"${{shards[@]}}\"", quote_path(&out));
    let submit = format!(
        "#!/usr/bin/env bash\n\
         # Submits the shards of `{spec}` as a job array (all {n}, or the array indices given, e.g.\n\
         # `submit.sh 3` or `submit.sh 2,5-7`: a resubmitted shard resumes) and the merge job after\n\
         # them; prints `shards=<job id> merge=<job id>`. A merge whose array failed is cancelled by\n\
         # Slurm (--kill-on-invalid-dep), so a resubmission brings its own.\n\
         set -euo pipefail\n\
         here=$(cd \"$(dirname \"$0\")\" && pwd)\n\
         array=${{1:-1-{n}}}\n\
         shards=$(sbatch --parsable --array=\"$array\" \"$here/shards.sbatch\")\n\
         shards=${{shards%%;*}}\n\
         merge=$(sbatch --parsable --kill-on-invalid-dep=yes --dependency=afterok:\"$shards\" \"$here/merge.sbatch\")\n\
         merge=${{merge%%;*}}\n\
         echo \"shards=$shards merge=$merge\"\n",
        spec = spec.name
    );
    let w = Written {
        shards_sbatch: dir.join("shards.sbatch"),
        merge_sbatch: dir.join("merge.sbatch"),
        submit: dir.join("submit.sh"),
        dir,
        out,
        shards_dir: shards,
    };
    for (p, text) in [(&w.shards_sbatch, sh), (&w.merge_sbatch, merge), (&w.submit, submit)] {
        crate::output::write_atomic(p, |f| Ok(f.write_all(text.as_bytes())?))?;
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(p, std::fs::Permissions::from_mode(0o755))
                .with_context(|| format!("making {} executable", p.display()))?;
        }
    }
    Ok(w)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_limits_and_partitions_are_checked() {
        for t in ["30", "10:00", "1:00:00", "2-0", "2-12:00", "1-00:00:00", "UNLIMITED"] {
            check_time(t).unwrap_or_else(|e| panic!("{t}: {e}"));
        }
        for t in ["", "1h", "1:2:3:4", "-5", "1-", "a:00", "1-2:3:4:5", "10 00"] {
            let e = check_time(t).unwrap_err().to_string();
            assert!(e.contains("--time") && e.contains("HH:MM:SS"), "{t}: {e}");
        }
        check_partition("gpu").unwrap();
        check_partition("gpu,debug").unwrap();
        for p in ["", "a b", "x;rm", "a,,b", "p\n"] {
            assert!(check_partition(p).unwrap_err().to_string().contains("--partition"), "{p:?}");
        }
    }

    fn job(dir: &Path) -> SlurmJob {
        SlurmJob {
            spec_text: std::fs::read_to_string("tests/fixtures/quick72.toml").unwrap(),
            shards: 3,
            partition: Some("gpu".into()),
            time: None,
            gpus_per_shard: Some(1),
            cpus_per_shard: None,
            mem_per_shard: Some("8G".into()),
            account: Some("proj-42".into()),
            qos: Some("normal".into()),
            merge_partition: None,
            sbatch_extra: vec!["--constraint=a100".into(), "--exclusive".into()],
            backend: None,
            out: dir.join("out"),
            scripts: None,
            binary: "/usr/bin/sweep-gpu".into(),
            workdir: dir.to_path_buf(),
        }
    }

    #[test]
    fn the_scripts_carry_account_qos_memory_and_extra_options_and_the_merge_asks_no_gpu() {
        let tmp = tempfile::tempdir().unwrap();
        let job = job(tmp.path());
        let spec = crate::spec::parse(&job.spec_text, "quick72.toml").unwrap();
        let w = write(&job, &spec).unwrap();
        let array = std::fs::read_to_string(&w.shards_sbatch).unwrap();
        let merge = std::fs::read_to_string(&w.merge_sbatch).unwrap();
        let submit = std::fs::read_to_string(&w.submit).unwrap();
        for line in [
            "#SBATCH --partition=gpu",
            "#SBATCH --account=proj-42",
            "#SBATCH --qos=normal",
            "#SBATCH --gres=gpu:1",
            "#SBATCH --mem=8G",
            "#SBATCH --constraint=a100",
            "#SBATCH --exclusive",
            "shard-%A_%a.out",
            "--backend gpu",
        ] {
            assert!(array.contains(line), "shards.sbatch lacks `{line}`:\n{array}");
        }
        // The merge: same account and QOS, not the GPU partition, no GPU, no memory ask.
        assert!(merge.contains("#SBATCH --account=proj-42") && merge.contains("#SBATCH --qos=normal"), "{merge}");
        for absent in ["--partition", "--gres", "--mem", "--constraint"] {
            assert!(!merge.contains(absent), "merge.sbatch has `{absent}`:\n{merge}");
        }
        assert!(submit.contains("--kill-on-invalid-dep=yes --dependency=afterok:"), "{submit}");
        // A merge partition given is used.
        let w = write(&SlurmJob { merge_partition: Some("cpu".into()), ..job.clone() }, &spec).unwrap();
        assert!(std::fs::read_to_string(&w.merge_sbatch).unwrap().contains("#SBATCH --partition=cpu"));
        // Without GPUs the merge goes where the shards go.
        let cpu = SlurmJob { gpus_per_shard: None, ..job.clone() };
        let w = write(&cpu, &spec).unwrap();
        assert!(std::fs::read_to_string(&w.merge_sbatch).unwrap().contains("#SBATCH --partition=gpu"));
        // Bad values name their flag.
        for (bad, flag) in [
            (SlurmJob { account: Some("a b".into()), ..job.clone() }, "--account"),
            (SlurmJob { qos: Some("q;x".into()), ..job.clone() }, "--qos"),
            (SlurmJob { mem_per_shard: Some("8GB".into()), ..job.clone() }, "--mem-per-shard"),
            (SlurmJob { sbatch_extra: vec!["--constraint a100".into()], ..job.clone() }, "--sbatch"),
            (SlurmJob { sbatch_extra: vec!["--array=1-9".into()], ..job.clone() }, "--sbatch"),
            (SlurmJob { merge_partition: Some("".into()), ..job.clone() }, "--merge-partition"),
            (SlurmJob { backend: Some(BackendChoice::Cpu), ..job.clone() }, "--backend"),
        ] {
            let e = write(&bad, &spec).unwrap_err().to_string();
            assert!(e.contains(&format!("`{flag}`")), "{flag}: {e}");
        }
    }

    #[test]
    fn shell_quoting_survives_quotes() {
        assert_eq!(quote("a b"), "'a b'");
        assert_eq!(quote("it's"), r"'it'\''s'");
        assert_eq!(job_name("quick map/2"), "quick_map_2");
    }
}
