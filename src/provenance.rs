//! Where a run came from, for `manifest.json`: the build (version, git commit, profile), the
//! host (CPU model, cores), UTC times in RFC 3339, and the size and SHA-256 of files.

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::io::Read;
use std::path::Path;
use std::time::{SystemTime, UNIX_EPOCH};

/// The build of this binary (from `build.rs`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Build {
    pub version: String,
    /// `git rev-parse HEAD` at build time, or `unknown` outside a git checkout (or the
    /// value of `SWEEP_GPU_GIT_COMMIT` when that was set for the build).
    pub git_commit: String,
    /// Whether tracked sources differed from that commit: `true`, `false` or `unknown`.
    pub git_dirty: String,
    /// Cargo profile family (`debug` or `release`) and optimisation level.
    pub profile: String,
    pub opt_level: String,
    pub target: String,
    pub rustc: String,
    pub wgpu: String,
}

impl Build {
    pub fn current() -> Self {
        Build {
            version: env!("CARGO_PKG_VERSION").into(),
            git_commit: env!("SWEEP_GPU_GIT_COMMIT").into(),
            git_dirty: env!("SWEEP_GPU_GIT_DIRTY").into(),
            profile: env!("SWEEP_GPU_BUILD_PROFILE").into(),
            opt_level: env!("SWEEP_GPU_OPT_LEVEL").into(),
            target: env!("SWEEP_GPU_TARGET").into(),
            rustc: env!("SWEEP_GPU_RUSTC").into(),
            wgpu: env!("SWEEP_GPU_WGPU_VERSION").into(),
        }
    }
}

/// The machine a run ran on.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Host {
    /// `model name` from /proc/cpuinfo (`unknown` where there is none).
    pub cpu_model: String,
    /// Logical CPUs available to the process.
    pub logical_cpus: usize,
    /// Threads of the CPU worker pool.
    pub threads: usize,
    pub os: String,
    pub arch: String,
}

impl Host {
    pub fn detect() -> Self {
        let cpu_model = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|t| {
                t.lines()
                    .find(|l| l.starts_with("model name") || l.starts_with("Model") || l.starts_with("Hardware"))
                    .and_then(|l| l.split_once(':'))
                    .map(|(_, v)| v.trim().to_string())
            })
            .filter(|s| !s.is_empty())
            .unwrap_or_else(|| "unknown".into());
        Host {
            cpu_model,
            logical_cpus: std::thread::available_parallelism().map_or(1, |n| n.get()),
            threads: rayon::current_num_threads(),
            os: std::env::consts::OS.into(),
            arch: std::env::consts::ARCH.into(),
        }
    }
}

/// The GPU adapter a run used (from wgpu's adapter info).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Adapter {
    pub name: String,
    /// `DiscreteGpu`, `IntegratedGpu`, `Cpu` (software), ...
    pub device_type: String,
    /// Graphics API: `Vulkan`, `Metal`, `Dx12`, `Gl`.
    pub api: String,
    pub driver: String,
    pub driver_info: String,
}

/// Command-line values that replaced the spec's `backend` and `output.dir`, and the shard
/// (`K/N`) a `run --shard` ran.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct Overrides {
    pub backend: Option<String>,
    pub out: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<String>,
}

/// Where a run's spec came from.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct SpecSource {
    /// The spec file's text, verbatim (`None` for a spec built in code).
    pub text: Option<String>,
    /// The spec file as named on the command line.
    pub path: Option<String>,
    pub overrides: Overrides,
    /// The command line of the invocation, program name first.
    pub command_line: Vec<String>,
}

/// One entry of a run's history: an invocation started (`started`, `resumed`) or ended
/// (`interrupted`, `failed`, `completed`). A run killed outright (SIGKILL, power loss) shows
/// as a start with no end.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct Event {
    pub event: String,
    pub utc: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub command_line: Option<Vec<String>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub backend: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub host: Option<Host>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub build_commit: Option<String>,
    /// Chunks finished so far (end events).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chunks_done: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detail: Option<String>,
}

impl Event {
    /// An event of this invocation, now.
    pub fn now(event: &str) -> Self {
        Event { event: event.into(), utc: now_utc(), ..Default::default() }
    }
}

/// `t` as an RFC 3339 UTC timestamp with whole seconds, e.g. `2026-05-01T12:34:56Z`.
pub fn rfc3339(t: SystemTime) -> String {
    let secs = t.duration_since(UNIX_EPOCH).map_or(0, |d| d.as_secs()) as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    let (y, m, d) = civil_from_days(days);
    format!("{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z", rem / 3600, rem % 3600 / 60, rem % 60)
}

/// The current time as [`rfc3339`].
pub fn now_utc() -> String {
    rfc3339(SystemTime::now())
}

/// Proleptic Gregorian (year, month, day) of a day count from 1970-01-01 (H. Hinnant's
/// `civil_from_days`).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (yoe + era * 400 + (m <= 2) as i64, m, d)
}

/// Size and SHA-256 of a file.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Eq)]
pub struct FileDigest {
    /// Path relative to the run directory, `/`-separated.
    pub path: String,
    pub bytes: u64,
    /// Lower-case hex.
    pub sha256: String,
}

impl FileDigest {
    /// The digest of `file`, a file directly in its run directory, recorded by its name.
    pub fn of_top_level(file: &Path) -> Result<Self> {
        let (bytes, sha256) = digest_file(file)?;
        let path = file.file_name().with_context(|| format!("{} names no file", file.display()))?;
        Ok(FileDigest { path: path.to_string_lossy().into_owned(), bytes, sha256 })
    }
}

/// Lower-case hex of a digest.
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Reads `path` once: its size and SHA-256.
pub fn digest_file(path: &Path) -> Result<(u64, String)> {
    let mut f = std::fs::File::open(path).with_context(|| format!("reading {}", path.display()))?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    let mut n = 0u64;
    loop {
        let k = f.read(&mut buf).with_context(|| format!("reading {}", path.display()))?;
        if k == 0 {
            break;
        }
        h.update(&buf[..k]);
        n += k as u64;
    }
    Ok((n, hex(&h.finalize())))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn rfc3339_matches_known_dates() {
        let at = |s: u64| rfc3339(UNIX_EPOCH + Duration::from_secs(s));
        assert_eq!(at(0), "1970-01-01T00:00:00Z");
        assert_eq!(at(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(at(1_709_251_199), "2024-02-29T23:59:59Z");
        assert_eq!(at(4_102_444_800), "2100-01-01T00:00:00Z");
    }

    #[test]
    fn sha256_of_a_file_matches_the_standard_vector() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("abc");
        std::fs::write(&p, "abc").unwrap();
        let (n, h) = digest_file(&p).unwrap();
        assert_eq!(n, 3);
        assert_eq!(h, "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
    }
}
