//! Limits checked before anything large is allocated: the host memory a run will hold, from
//! counts in checked arithmetic, against a budget (`--memory-limit`, by default the memory
//! available), so that a spec too large for the machine is refused with the key to change
//! instead of aborting on an allocation.

use crate::engine::{Job, Lane, PlanShape};
use crate::error::InputError;
use crate::spec::Spec;
use std::fmt;

/// Bytes of a size written with a binary suffix.
const KIB: u64 = 1 << 10;

/// A host-memory budget and where it came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MemoryLimit {
    pub bytes: u64,
    pub source: LimitSource,
}

/// Where a [`MemoryLimit`] came from (named in messages).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LimitSource {
    /// `--memory-limit`.
    Flag,
    /// `MemAvailable` of /proc/meminfo.
    Available,
    /// The control group's `memory.max` less its `memory.current` (smaller than `MemAvailable`).
    Cgroup,
    /// Neither could be read: [`FALLBACK_LIMIT_BYTES`].
    Fallback,
}

/// The budget when the available memory cannot be read.
pub const FALLBACK_LIMIT_BYTES: u64 = 8 << 30;

impl fmt::Display for MemoryLimit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let from = match self.source {
            LimitSource::Flag => "--memory-limit",
            LimitSource::Available => "the memory available (MemAvailable); set --memory-limit to change it",
            LimitSource::Cgroup => "the control group's memory.max less its use; set --memory-limit to change it",
            LimitSource::Fallback => "a default, the available memory being unknown; set --memory-limit",
        };
        write!(f, "{} ({from})", bytes_text(self.bytes))
    }
}

impl MemoryLimit {
    /// `--memory-limit` if given, else the memory available now.
    pub fn from_flag(flag: Option<u64>) -> Self {
        match flag {
            Some(bytes) => MemoryLimit { bytes, source: LimitSource::Flag },
            None => Self::available(),
        }
    }

    /// The memory available now: `MemAvailable`, or less where a control group caps it.
    pub fn available() -> Self {
        let meminfo = std::fs::read_to_string("/proc/meminfo").ok().and_then(|t| {
            t.lines().find_map(|l| l.strip_prefix("MemAvailable:")).and_then(|v| {
                v.trim().trim_end_matches("kB").trim().parse::<u64>().ok().and_then(|k| k.checked_mul(KIB))
            })
        });
        let read = |p: &str| std::fs::read_to_string(p).ok().and_then(|t| t.trim().parse::<u64>().ok());
        let cgroup = read("/sys/fs/cgroup/memory.max")
            .map(|max| max.saturating_sub(read("/sys/fs/cgroup/memory.current").unwrap_or(0)));
        match (meminfo, cgroup) {
            (Some(m), Some(c)) if c < m => MemoryLimit { bytes: c, source: LimitSource::Cgroup },
            (Some(m), _) => MemoryLimit { bytes: m, source: LimitSource::Available },
            (None, Some(c)) => MemoryLimit { bytes: c, source: LimitSource::Cgroup },
            (None, None) => MemoryLimit { bytes: FALLBACK_LIMIT_BYTES, source: LimitSource::Fallback },
        }
    }
}

/// Parses a size: a number of bytes, optionally with a suffix `K`, `M`, `G` or `T` (powers of
/// 1024; `KB`, `KiB`, … are the same), e.g. `4G`, `512MiB`, `1.5T`, `1000000`.
pub fn parse_size(text: &str) -> Result<u64, String> {
    let t = text.trim();
    let split = t.trim_end_matches(|c: char| c.is_ascii_alphabetic()).len();
    let (number, suffix) = t.split_at(split);
    let scale = match suffix.to_ascii_lowercase().as_str() {
        "" | "b" => 1u64,
        "k" | "kb" | "kib" => KIB,
        "m" | "mb" | "mib" => KIB << 10,
        "g" | "gb" | "gib" => KIB << 20,
        "t" | "tb" | "tib" => KIB << 30,
        _ => return Err(format!("{text:?}: unknown unit {suffix:?}; use a number of bytes or K, M, G, T")),
    };
    let value: f64 = number.trim().parse().map_err(|_| format!("{text:?} is not a size such as 8G or 512M"))?;
    let bytes = value * scale as f64;
    if !(bytes.is_finite() && bytes >= 1.0 && bytes < u64::MAX as f64) {
        return Err(format!("{text:?} is not a size from 1 byte to 16 EiB"));
    }
    Ok(bytes as u64)
}

/// `1.23 GiB`-style text of a byte count.
pub fn bytes_text(bytes: u64) -> String {
    let units = ["bytes", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
    let mut v = bytes as f64;
    let mut i = 0;
    while v >= 1024.0 && i + 1 < units.len() {
        v /= 1024.0;
        i += 1;
    }
    if i == 0 {
        format!("{bytes} bytes")
    } else {
        format!("{v:.2} {}", units[i])
    }
}

/// Host memory a run holds, bytes, from the counts of its plan (all in checked arithmetic).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MemoryEstimate {
    /// The plan: every job and lane, held for the whole run.
    pub plan_bytes: u64,
    /// One point between integration and writing: records, strobe, tangent growths, spectra.
    pub point_bytes: u64,
    /// One lane's points ([`MemoryEstimate::point_bytes`] × points per lane): the smallest chunk.
    pub lane_bytes: u64,
    /// Spectrum analysers, one per worker thread (window, scratch and output of the FFT).
    pub analyzer_bytes: u64,
    /// Points per chunk and the chunk's bytes, under the chunk budget.
    pub chunk_points: u64,
    pub chunk_bytes: u64,
    /// Plan + chunk + analysers.
    pub total_bytes: u64,
}

impl fmt::Display for MemoryEstimate {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "about {}: plan {}, chunks of {} points {} ({} per point), spectrum buffers {}",
            bytes_text(self.total_bytes),
            bytes_text(self.plan_bytes),
            self.chunk_points,
            bytes_text(self.chunk_bytes),
            bytes_text(self.point_bytes),
            bytes_text(self.analyzer_bytes)
        )
    }
}

/// Host bytes one point holds between integration and writing: the decimated record of x and
/// y, the strobe (in the raw result and in the point's result), the tangent vectors' log
/// growths and the one-sided spectra as `output.spectra` keeps them (16 bytes a row: every
/// bin of x and y for `"full"`, at most `spectra_peaks` of each for `"peaks"`).
pub fn point_bytes(spec: &Spec) -> Option<u64> {
    let it = &spec.integration;
    let (revs, s) = (it.record_revs as u64, it.record_samples_per_rev as u64);
    let vectors = it.lyapunov.vectors() as u64;
    let samples = revs.checked_mul(s)?;
    let records = samples.checked_mul(2 * 8)?;
    let strobe = revs.checked_mul(2 * 32)?;
    let growth = revs.checked_mul(vectors * 8)?;
    let spectra = spec.output.spectra.rows_per_coord(samples / 2).checked_mul(2 * 16)?;
    records.checked_add(strobe)?.checked_add(growth)?.checked_add(spectra)?.checked_add(1024)
}

/// Bytes of one spectrum analyser for a record of `samples` samples: the window, the FFT's
/// scratch, the transformed record and the twiddles (about 64 bytes a sample), and, when
/// spectra are written, the full one-sided spectrum a worker holds while it picks the peaks
/// (8 bytes a sample).
fn analyzer_bytes(samples: u64, spectra: crate::spec::Spectra) -> Option<u64> {
    samples.checked_mul(if spectra.written() { 72 } else { 64 })
}

/// The error for a count that overflows while estimating memory.
fn overflow(what: &str) -> InputError {
    InputError::new(what, "(overflows 2^64 bytes)", "the plan is too large to hold in memory")
}

/// The memory estimate of `spec`'s run with chunks of at most `chunk_budget` bytes (at least one
/// lane each) and `threads` worker threads.
pub fn estimate(spec: &Spec, chunk_budget: u64, threads: u64) -> Result<MemoryEstimate, InputError> {
    let shape = PlanShape::of(spec)?;
    let jobs = shape.jobs().ok_or_else(|| overflow("axes"))?;
    let lanes = shape.lanes().ok_or_else(|| overflow("axes"))?;
    let plan_bytes = jobs
        .checked_mul(std::mem::size_of::<Job>() as u64)
        .and_then(|j| j.checked_add(lanes.checked_mul(std::mem::size_of::<Lane>() as u64)?))
        .ok_or_else(|| overflow("axes"))?;
    let record_key = "integration.record_revs";
    let point_bytes = point_bytes(spec).ok_or_else(|| overflow(record_key))?;
    let lane_bytes = point_bytes.checked_mul(shape.jobs_per_lane).ok_or_else(|| overflow("axes.speed_rad_s"))?;
    let it = &spec.integration;
    let samples = (it.record_revs as u64).checked_mul(it.record_samples_per_rev as u64);
    let analyzer_bytes = samples
        .and_then(|n| analyzer_bytes(n, spec.output.spectra))
        .and_then(|b| b.checked_mul(threads.max(1)))
        .ok_or_else(|| overflow(record_key))?;
    // Whole ensembles of initial states per chunk (as `sweep` cuts them), at least one.
    let ensemble = crate::ensemble::ensemble_size(spec) as u64;
    let lanes_per_chunk = ((chunk_budget / lane_bytes.max(1)) / ensemble).max(1) * ensemble;
    let lanes_per_chunk = lanes_per_chunk.clamp(1, shape.lanes().unwrap_or(1).max(1));
    let chunk_points = lanes_per_chunk.checked_mul(shape.jobs_per_lane).ok_or_else(|| overflow("axes"))?;
    let chunk_bytes = chunk_points.checked_mul(point_bytes).ok_or_else(|| overflow("axes"))?;
    let total_bytes = plan_bytes
        .checked_add(chunk_bytes)
        .and_then(|t| t.checked_add(analyzer_bytes))
        .ok_or_else(|| overflow("axes"))?;
    Ok(MemoryEstimate { plan_bytes, point_bytes, lane_bytes, analyzer_bytes, chunk_points, chunk_bytes, total_bytes })
}

/// Checks that `spec`'s run fits in `limit` and returns its estimate with chunks of at most
/// `max_chunk_budget` bytes, made smaller where the limit needs it (a chunk is at least one
/// lane); the error names what to change.
pub fn fit(
    spec: &Spec,
    limit: &MemoryLimit,
    max_chunk_budget: u64,
    threads: u64,
) -> Result<MemoryEstimate, InputError> {
    let smallest = estimate(spec, 0, threads)?;
    let fixed = smallest.plan_bytes.saturating_add(smallest.analyzer_bytes);
    if smallest.total_bytes > limit.bytes {
        let it = &spec.integration;
        let one_point = smallest.point_bytes.saturating_add(smallest.analyzer_bytes);
        let (key, value, what) = if one_point > limit.bytes / 2 {
            (
                "integration.record_revs".to_string(),
                format!(
                    "{} (× integration.record_samples_per_rev = {}{})",
                    it.record_revs,
                    it.record_samples_per_rev,
                    if spec.output.spectra == crate::spec::Spectra::Full { ", output.spectra = \"full\"" } else { "" }
                ),
                format!(
                    "one point's record needs {} of host memory ({} of records, {} of spectrum buffers); lower \
                     integration.record_revs or integration.record_samples_per_rev",
                    bytes_text(one_point),
                    bytes_text(smallest.point_bytes),
                    bytes_text(smallest.analyzer_bytes)
                ),
            )
        } else if spec.starts().len() > 1 && smallest.chunk_bytes > smallest.plan_bytes {
            (
                "initial".to_string(),
                format!("{} initial states per parameter point", spec.starts().len()),
                format!(
                    "one parameter point's ensemble, integrated in one chunk, needs {}; use a coarser basin grid \
                     or fewer initial states",
                    bytes_text(smallest.chunk_bytes)
                ),
            )
        } else if smallest.plan_bytes >= smallest.lane_bytes {
            (
                "axes".to_string(),
                match spec.directions.len() {
                    0 | 1 => format!("{} points", spec.n_points()),
                    d => format!("{} points × {d} directions", spec.n_points()),
                },
                format!("the plan alone needs {} of host memory; sweep fewer points", bytes_text(smallest.plan_bytes)),
            )
        } else {
            (
                "axes.speed_rad_s".to_string(),
                format!("{} speeds per continuation lane", spec.speed_rad_s.len()),
                format!(
                    "one lane's records need {}; use fewer speeds or a shorter record",
                    bytes_text(smallest.lane_bytes)
                ),
            )
        };
        return Err(InputError::new(
            key,
            value,
            format!("{what}: the run would hold {smallest}, over the memory limit {limit}"),
        ));
    }
    let budget = max_chunk_budget.min(limit.bytes - fixed);
    estimate(spec, budget, threads)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_with_binary_suffixes_and_reject_nonsense() {
        assert_eq!(parse_size("1000"), Ok(1000));
        assert_eq!(parse_size("1e9"), Ok(1_000_000_000));
        assert_eq!(parse_size("4G"), Ok(4 << 30));
        assert_eq!(parse_size("512MiB"), Ok(512 << 20));
        assert_eq!(parse_size("1.5k"), Ok(1536));
        assert_eq!(parse_size(" 2 TB "), Ok(2 << 40));
        for bad in ["", "G", "-1G", "0", "1e30T", "4Q", "nan", "inf"] {
            assert!(parse_size(bad).is_err(), "{bad:?} accepted");
        }
    }

    #[test]
    fn a_point_holds_its_full_spectra_or_only_its_peaks() {
        let spec = |out: &str| crate::spec::parse(&format!("[axes]\nspeed_rad_s = 300\n[output]\n{out}"), "t").unwrap();
        let off = point_bytes(&spec("spectra = \"off\"")).unwrap();
        // 64 revolutions × 32 samples: 1024 bins of x and of y, 16 bytes each.
        assert_eq!(point_bytes(&spec("spectra = \"full\"")).unwrap() - off, 2 * 1024 * 16);
        assert_eq!(point_bytes(&spec("")).unwrap() - off, 2 * 8 * 16, "the default 8 peaks");
        assert_eq!(point_bytes(&spec("spectra_peaks = 100")).unwrap() - off, 2 * 100 * 16);
    }

    #[test]
    fn byte_counts_read_in_binary_units() {
        assert_eq!(bytes_text(512), "512 bytes");
        assert_eq!(bytes_text(3 << 29), "1.50 GiB");
    }
}

/// Host memory the raw records and results of one chunk of lanes may take, bytes: a sweep of
/// any size runs chunk by chunk, each written out before the next starts.
pub const CHUNK_BUDGET_BYTES: u64 = 4 << 30;
