//! The files a sweep writes: `points`, `poincare`, `spectra`, `basins` as CSV and/or Parquet
//! (appended chunk by chunk, each chunk's byte range or part file and SHA-256 journaled) and
//! `manifest.json`; columns carry their units.

use crate::columnar::PartWriter;
use crate::engine::PointResult;
use crate::format::{
    parquet_twin, BASINS_COLUMNS, BASINS_CSV, ENSEMBLE_COLUMNS, ID_COLUMNS, MANIFEST_JSON, POINCARE_CSV, POINTS_CSV,
    SPECTRA_CSV, STAGED_PARTS_DIR,
};
use crate::observe::AxisObservables;
use crate::output::{num, write_atomic};
use crate::provenance::{hex, Adapter, Build, Event, FileDigest, Host, Overrides, SpecSource};
use crate::spec::{Formats, Spec};
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::fs::{self, File, OpenOptions};
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

pub use crate::format::{POINCARE_COLUMNS, POINTS_COLUMNS, SPECTRA_COLUMNS};

const UM: f64 = 1e6;

fn um(v: Option<f64>) -> String {
    v.map_or(String::new(), |v| num(v * UM))
}

fn axis_fields(a: Option<&AxisObservables>) -> [String; 7] {
    let Some(a) = a else {
        return Default::default();
    };
    [
        um(a.half_peak_to_peak),
        um(a.max_deviation_from_mean),
        um(a.mean),
        um(a.peak.map(|p| p.amplitude)),
        a.peak.map_or(String::new(), |p| num(p.order)),
        um(a.amplitude_1x),
        um(a.amplitude_vc),
    ]
}

/// The values of the [`ID_COLUMNS`] shared by every file.
fn id_fields(id: usize, r: &PointResult) -> [String; ID_COLUMNS.len()] {
    let p = &r.job.point;
    [
        id.to_string(),
        r.job.system.law.name().to_string(),
        r.direction.name().to_string(),
        num(p.speed_rad_s),
        num(p.clearance_um),
        num(p.eccentricity_um),
        num(p.mass_kg),
    ]
}

/// An optional count as a field (empty when `None`).
fn opt(v: Option<u32>) -> String {
    v.map_or(String::new(), |v| v.to_string())
}

/// The `motion` of a point whose integration failed (NaN or divergence).
pub const FAILED_MOTION: &str = "failed";

/// The `coord` values of `spectra`.
pub const COORDS: [&str; 2] = ["x", "y"];

/// Every value each categorical column of the tables can hold, in a fixed order, so that
/// readers can declare the full category set (a table holds only the values it met, in the
/// order it met them). Columns of open sets (`backend`, `verdict_reason`, `harmonics`) are
/// not listed.
pub fn declared_categories() -> Vec<(&'static str, Vec<String>)> {
    use crate::format::col;
    let owned = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let mut motion: Vec<String> = crate::observe::Motion::all().iter().map(|m| m.to_string()).collect();
    motion.push(FAILED_MOTION.to_string());
    vec![
        (col::LAW, owned(&crate::model::ContactLaw::NAMES)),
        (col::DIRECTION, crate::spec::Direction::ALL.iter().map(|d| d.name().to_string()).collect()),
        (col::MOTION, motion),
        (col::VERDICT, crate::verdict::Verdict::ALL.iter().map(|v| v.name().to_string()).collect()),
        (col::COORD, owned(&COORDS)),
        (col::KIND, crate::balance::FOLD_KINDS.iter().map(|k| k.to_string()).collect()),
    ]
}

/// The row of `basins.csv` for result `r` with id `id`, when it is a basin-grid cell.
fn basins_row(id: usize, r: &PointResult) -> Option<Vec<String>> {
    let crate::spec::Start::Grid { x_um, y_um, ix, iy } = r.job.point.start else { return None };
    let p = &r.job.point;
    let amplitude = r.steady.as_ref().and_then(|s| Some(s.x.half_peak_to_peak?.max(s.y.half_peak_to_peak?)));
    let motion = r.motion().map_or(FAILED_MOTION.to_string(), |m| m.to_string());
    Some(vec![
        id.to_string(),
        r.job.system.law.name().to_string(),
        num(p.speed_rad_s),
        num(p.clearance_um),
        num(p.eccentricity_um),
        num(p.mass_kg),
        ix.to_string(),
        iy.to_string(),
        num(x_um),
        num(y_um),
        r.status().to_string(),
        motion,
        opt(r.attractor),
        opt(r.coexisting),
        um(amplitude),
    ])
}

/// The row of `points.csv` for result `r` with id `id` (`ensemble`: with the
/// [`ENSEMBLE_COLUMNS`]).
fn points_row(id: usize, r: &PointResult, ensemble: bool) -> Vec<String> {
    let x = axis_fields(r.steady.as_ref().map(|s| &s.x));
    let y = axis_fields(r.steady.as_ref().map(|s| &s.y));
    let mut row: Vec<String> = id_fields(id, r).to_vec();
    row.push(num(r.job.system.rotor.damping_n_s_per_m));
    row.push(r.job.steps_per_rev.to_string());
    row.push(r.status().to_string());
    let motion = r.motion();
    row.push(motion.map_or(FAILED_MOTION.to_string(), |m| m.to_string()));
    row.push(motion.and_then(|m| m.subharmonic_order()).map_or(String::new(), |k| k.to_string()));
    let (verdict, reason) = crate::verdict::of(r);
    row.extend([verdict.to_string(), reason.to_string()]);
    row.push(r.settled().to_string());
    row.push(r.settle_revs.to_string());
    row.push(r.revs_integrated().to_string());
    let lyap = r.lyapunov.as_ref().filter(|_| r.failure.is_none());
    let exponent = |j: usize| lyap.and_then(|l| l.exponents_per_s.get(j)).map_or(String::new(), |v| num(*v));
    row.push(exponent(0));
    row.push(lyap.and_then(|l| l.stderr_per_s.first()).filter(|v| v.is_finite()).map_or(String::new(), |v| num(*v)));
    row.push(if lyap.is_some() { r.lyap_window_revs.to_string() } else { String::new() });
    for j in 1..4 {
        row.push(exponent(j));
    }
    // half_p2p, max_dev and mean alternate x/y; the peak columns are grouped per coordinate.
    for i in 0..3 {
        row.extend([x[i].clone(), y[i].clone()]);
    }
    row.extend([x[3].clone(), x[4].clone(), y[3].clone(), y[4].clone()]);
    for i in 5..7 {
        row.extend([x[i].clone(), y[i].clone()]);
    }
    row.push(num(r.max_deformation_m * UM));
    row.push(if r.failure.is_some() { String::new() } else { num(r.max_contact_pressure_pa * 1e-6) });
    row.push(r.validity_exceeded.to_string());
    row.push(r.backend.clone());
    if ensemble {
        row.extend([r.job.point.start.label(), opt(r.attractor), opt(r.coexisting)]);
    }
    row
}

/// The tables a spec writes, in order: file name and columns (`points.csv` gains the
/// [`ENSEMBLE_COLUMNS`] and `basins.csv` is written with `[initial]`, the latter with a basin
/// grid only).
pub fn table_files(spec: &Spec) -> Vec<(&'static str, Vec<&'static str>)> {
    let points = match &spec.initial {
        Some(_) => POINTS_COLUMNS.iter().chain(ENSEMBLE_COLUMNS).copied().collect(),
        None => POINTS_COLUMNS.to_vec(),
    };
    let mut t = vec![(POINTS_CSV, points)];
    if spec.output.poincare {
        t.push((POINCARE_CSV, POINCARE_COLUMNS.to_vec()));
    }
    if spec.output.spectra.written() {
        t.push((SPECTRA_CSV, SPECTRA_COLUMNS.to_vec()));
    }
    if spec.initial.as_ref().is_some_and(|i| !i.basin_x0_um.is_empty()) {
        t.push((BASINS_CSV, BASINS_COLUMNS.to_vec()));
    }
    t
}

/// Where one chunk ends in one table, and the SHA-256 of its bytes (for the first chunk,
/// from the start of the file, header included).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Eq)]
pub struct Segment {
    pub file: String,
    pub end: u64,
    pub sha256: String,
}

/// A file being appended to, hashing what goes through: the current chunk and the whole.
struct Hashing {
    file: BufWriter<File>,
    /// Taken by [`TableWriter::checkpoint`] through `csv::Writer::get_ref`.
    segment: std::cell::RefCell<Sha256>,
    whole: Sha256,
    len: u64,
}

impl Write for Hashing {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.file.write(buf)?;
        self.segment.get_mut().update(&buf[..n]);
        self.whole.update(&buf[..n]);
        self.len += n as u64;
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
    }
}

struct Table {
    /// The CSV file's name (the table's name) and path in the staging directory.
    name: &'static str,
    path: PathBuf,
    csv: Option<csv::Writer<Hashing>>,
    parquet: Option<PartWriter>,
}

impl Table {
    /// Appends one row to the table's files.
    fn row<S: AsRef<str>>(&mut self, row: &[S]) -> Result<()> {
        if let Some(c) = &mut self.csv {
            c.write_record(row.iter().map(|f| f.as_ref().as_bytes()))
                .with_context(|| format!("writing {}", self.path.display()))?;
        }
        if let Some(p) = &mut self.parquet {
            p.push(row)?;
        }
        Ok(())
    }
}

/// The journal's name of a staged Parquet part (relative to the staging directory).
fn part_name(part: &Path) -> String {
    format!("{STAGED_PARTS_DIR}/{}", part.file_name().expect("a file").to_string_lossy())
}

/// The streamed tables of a spec (`points`, `poincare`, `spectra`, `basins`) in a staging
/// directory, as CSV and/or Parquet ([`Formats`]), appended as results come in;
/// [`TableWriter::checkpoint`] makes a chunk durable and says where it ends (CSV: the end of
/// the chunk's bytes; Parquet: the chunk's part file in [`STAGED_PARTS_DIR`]), so that an
/// interrupted run can be taken up again by [`TableWriter::resume`] with files byte-identical
/// to an uninterrupted run. [`TableWriter::finish`] assembles the Parquet files from the parts.
pub struct TableWriter {
    dir: PathBuf,
    tables: Vec<Table>,
    next_id: usize,
    /// Whether `points.csv` has the [`ENSEMBLE_COLUMNS`].
    ensemble: bool,
    /// The final Parquet files' metadata.
    meta: crate::columnar::FileMeta,
}

impl TableWriter {
    /// Starts the tables in `dir` (CSV files with their header rows); rows are numbered from
    /// `first_id` (0, or the first row of a shard: [`crate::shard`]).
    pub fn create(dir: &Path, spec: &Spec, formats: Formats, first_id: usize) -> Result<Self> {
        let parts = dir.join(STAGED_PARTS_DIR);
        if parts.exists() {
            fs::remove_dir_all(&parts).with_context(|| format!("removing {}", parts.display()))?;
        }
        let mut tables = Vec::new();
        for (name, columns) in table_files(spec) {
            let path = dir.join(name);
            let csv = match formats.csv {
                true => {
                    let file = File::create(&path).with_context(|| format!("creating {}", path.display()))?;
                    let h = Hashing {
                        file: BufWriter::new(file),
                        segment: Default::default(),
                        whole: Sha256::new(),
                        len: 0,
                    };
                    let mut csv = csv::Writer::from_writer(h);
                    csv.write_record(&columns).with_context(|| format!("writing {}", path.display()))?;
                    Some(csv)
                }
                false => None,
            };
            let parquet = match formats.parquet {
                true => Some(PartWriter::new(&parts, parquet_twin(name).expect("streamed"), &columns, 0)?),
                false => None,
            };
            tables.push(Table { name, path, csv, parquet });
        }
        Ok(TableWriter {
            dir: dir.to_path_buf(),
            tables,
            next_id: first_id,
            ensemble: spec.initial.is_some(),
            meta: spec.file_meta(),
        })
    }

    /// Reopens the tables in `dir` of an interrupted run whose chunks were journaled with
    /// `journal` (one list of segments per chunk, in order) and keeps the leading chunks whose
    /// bytes still match in every table (a table cut short or changed, a part missing or
    /// changed ends it); the files are cut after them. Returns the writer and how many chunks
    /// were kept (0: started anew). Row ids continue from `first_id + rows(k)`, `rows(k)` the
    /// rows of the first `k` chunks.
    pub fn resume(
        dir: &Path,
        spec: &Spec,
        formats: Formats,
        journal: &[Vec<Segment>],
        first_id: usize,
        rows: impl Fn(usize) -> usize,
    ) -> Result<(Self, usize)> {
        let names = table_files(spec);
        let mut kept = journal.len();
        let parts = dir.join(STAGED_PARTS_DIR);
        if formats.parquet {
            for (name, columns) in &names {
                let w = PartWriter::new(&parts, parquet_twin(name).expect("streamed"), columns, usize::MAX)?;
                let good = (0..kept)
                    .take_while(|&k| {
                        let p = w.part(k);
                        let Some(seg) = journal[k].iter().find(|s| s.file == part_name(&p)) else { return false };
                        crate::provenance::digest_file(&p).is_ok_and(|(n, h)| n == seg.end && h == seg.sha256)
                    })
                    .count();
                kept = kept.min(good);
            }
        }
        // Per table: the whole-file hash after each verified chunk.
        let mut states: Vec<Vec<Sha256>> = Vec::new();
        for (name, _) in names.iter().filter(|_| formats.csv) {
            let path = dir.join(name);
            let mut st = Vec::new();
            if let Ok(mut f) = File::open(&path) {
                let (mut whole, mut pos) = (Sha256::new(), 0u64);
                let mut buf = vec![0u8; 1 << 16];
                for segs in journal.iter().take(kept) {
                    let Some(seg) = segs.iter().find(|s| s.file == *name).filter(|s| s.end >= pos) else { break };
                    let mut part = Sha256::new();
                    let mut left = seg.end - pos;
                    while left > 0 {
                        let k = f.read(&mut buf[..left.min(1 << 16) as usize])?;
                        if k == 0 {
                            break;
                        }
                        part.update(&buf[..k]);
                        whole.update(&buf[..k]);
                        left -= k as u64;
                    }
                    if left > 0 || hex(&part.finalize()) != seg.sha256 {
                        break;
                    }
                    pos = seg.end;
                    st.push(whole.clone());
                }
            }
            kept = kept.min(st.len());
            states.push(st);
        }
        if kept == 0 {
            return Ok((Self::create(dir, spec, formats, first_id)?, 0));
        }
        let mut tables = Vec::new();
        let mut states = states.into_iter();
        for (name, columns) in names {
            let path = dir.join(name);
            let csv = match formats.csv {
                true => {
                    let st = states.next().expect("one per table");
                    let end = journal[kept - 1].iter().find(|s| s.file == name).expect("verified above").end;
                    let mut file = OpenOptions::new()
                        .write(true)
                        .open(&path)
                        .with_context(|| format!("opening {}", path.display()))?;
                    file.set_len(end)?;
                    file.seek(SeekFrom::Start(end))?;
                    let whole = st[kept - 1].clone();
                    Some(csv::Writer::from_writer(Hashing {
                        file: BufWriter::new(file),
                        segment: Default::default(),
                        whole,
                        len: end,
                    }))
                }
                false => None,
            };
            let parquet = match formats.parquet {
                true => Some(PartWriter::new(&parts, parquet_twin(name).expect("streamed"), &columns, kept)?),
                false => None,
            };
            tables.push(Table { name, path, csv, parquet });
        }
        let w = TableWriter {
            dir: dir.to_path_buf(),
            tables,
            next_id: first_id + rows(kept),
            ensemble: spec.initial.is_some(),
            meta: spec.file_meta(),
        };
        Ok((w, kept))
    }

    fn table(&mut self, name: &str) -> Option<&mut Table> {
        self.tables.iter_mut().find(|t| t.name == name)
    }

    /// Appends `results`, numbering them on from the previous call.
    pub fn write(&mut self, results: &[PointResult]) -> Result<()> {
        for r in results {
            let id = self.next_id;
            self.next_id += 1;
            let ensemble = self.ensemble;
            let t = self.table(POINTS_CSV).expect("always written");
            t.row(&points_row(id, r, ensemble))?;
            if let (Some(row), Some(t)) = (basins_row(id, r), self.table(BASINS_CSV)) {
                t.row(&row)?;
            }
            if let Some(t) = self.table(POINCARE_CSV) {
                for (rev, s) in r.strobe.iter().enumerate() {
                    let mut row = id_fields(id, r).to_vec();
                    row.extend([rev.to_string(), num(s[0] * UM), num(s[1] * UM), num(s[2] * 1e3), num(s[3] * 1e3)]);
                    t.row(&row)?;
                }
            }
            if let (Some(t), Some((sx, sy))) = (self.table(SPECTRA_CSV), &r.spectra) {
                let ids = id_fields(id, r);
                for (coord, sp) in COORDS.into_iter().zip([sx, sy]) {
                    for (order, amp) in sp {
                        let mut row = ids.to_vec();
                        row.extend([coord.to_string(), num(*order), num(amp * UM)]);
                        t.row(&row)?;
                    }
                }
            }
        }
        Ok(())
    }

    /// Writes out and syncs everything appended since the previous checkpoint; returns where
    /// each CSV table now ends and the SHA-256 of what was appended, and each Parquet table's
    /// part of this chunk with its size and SHA-256.
    pub fn checkpoint(&mut self) -> Result<Vec<Segment>> {
        let mut segs = Vec::new();
        for t in &mut self.tables {
            if let Some(c) = &mut t.csv {
                c.flush().with_context(|| format!("writing {}", t.path.display()))?;
                let h = c.get_ref();
                h.file.get_ref().sync_data().with_context(|| format!("syncing {}", t.path.display()))?;
                let sha256 = hex(&h.segment.borrow_mut().finalize_reset());
                segs.push(Segment { file: t.name.into(), end: h.len, sha256 });
            }
            if let Some(p) = &mut t.parquet {
                let part = p.checkpoint()?;
                let (end, sha256) = crate::provenance::digest_file(&part)?;
                segs.push(Segment { file: part_name(&part), end, sha256 });
            }
        }
        Ok(segs)
    }

    /// Finishes the tables (the Parquet files assembled from their parts, which are kept with
    /// the journal until the run is published); returns their paths, sizes and SHA-256.
    pub fn finish(self) -> Result<Vec<(PathBuf, FileDigest)>> {
        let mut out = Vec::new();
        for mut t in self.tables {
            if let Some(p) = t.parquet.as_mut().filter(|p| p.pending()) {
                p.checkpoint()?;
            }
            if let Some(mut c) = t.csv {
                c.flush().with_context(|| format!("writing {}", t.path.display()))?;
                let h = c.into_inner().map_err(|e| anyhow::anyhow!("writing {}: {}", t.path.display(), e.error()))?;
                h.file.get_ref().sync_all()?;
                let d = FileDigest { path: t.name.into(), bytes: h.len, sha256: hex(&h.whole.finalize()) };
                out.push((t.path.clone(), d));
            }
            if let Some(p) = &t.parquet {
                let name = parquet_twin(t.name).expect("streamed");
                let path = self.dir.join(name);
                crate::columnar::assemble(&p.parts(), &p.schema(), &path, &self.meta)?;
                out.push((path.clone(), FileDigest::of_top_level(&path)?));
            }
        }
        // The parts stay until the run is published ([`crate::sweep`] removes them with the
        // journal): an interrupt after this (while the figures are drawn) keeps every chunk.
        Ok(out)
    }
}

/// A failed point, as listed in the manifest.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct FailedPoint {
    pub point_id: usize,
    pub law: String,
    pub direction: String,
    pub speed_rad_s: f64,
    pub clearance_um: f64,
    pub eccentricity_um: f64,
    pub mass_kg: f64,
    pub status: String,
}

/// What the manifest counts of one chunk of results (journaled with the chunk, so that a
/// resumed run's manifest is the same as an uninterrupted one's).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct ChunkStats {
    pub rows: usize,
    pub points_by_backend: BTreeMap<String, usize>,
    pub total_rk4_steps: u64,
    pub unsettled_rows: usize,
    pub validity_exceeded_rows: usize,
    /// Of those, the rows above the contact pressure limit and beyond the law's fit range.
    #[serde(default)]
    pub contact_pressure_exceeded_rows: usize,
    #[serde(default)]
    pub deformation_range_exceeded_rows: usize,
    pub failures: Vec<FailedPoint>,
    /// The backend that integrated the chunk, and the precision it ran in.
    pub backend: String,
    pub precision: String,
    pub notes: Vec<String>,
}

impl ChunkStats {
    /// Accounts for `results`, numbered from `first_id` on.
    pub fn of(results: &[PointResult], first_id: usize, backend: String, precision: String) -> Self {
        let mut c = ChunkStats { backend, precision, ..Default::default() };
        for (i, r) in results.iter().enumerate() {
            c.rows += 1;
            *c.points_by_backend.entry(r.backend.clone()).or_insert(0) += 1;
            c.validity_exceeded_rows += r.validity_exceeded as usize;
            c.contact_pressure_exceeded_rows += r.limits_exceeded.contact_pressure as usize;
            c.deformation_range_exceeded_rows += r.limits_exceeded.deformation_range as usize;
            c.unsettled_rows += (r.failure.is_none() && !r.settled()) as usize;
            c.total_rk4_steps += r.revs_integrated() * r.job.steps_per_rev as u64;
            if r.failure.is_some() {
                c.failures.push(FailedPoint {
                    point_id: first_id + i,
                    law: r.job.system.law.name().into(),
                    direction: r.direction.name().into(),
                    speed_rad_s: r.job.point.speed_rad_s,
                    clearance_um: r.job.point.clearance_um,
                    eccentricity_um: r.job.point.eccentricity_um,
                    mass_kg: r.job.point.mass_kg,
                    status: r.status().into(),
                });
            }
        }
        c
    }
}

/// How the lanes were cut into chunks.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
pub struct ChunkPlan {
    pub lanes_per_chunk: usize,
    pub chunks: usize,
}

/// `manifest.json`: where the run came from (spec text, command line, build, host, times),
/// the spec as run, the backend and precision that ran, accounting, and every file's size
/// and SHA-256.
#[derive(Debug, Serialize)]
pub struct Manifest<'a> {
    pub tool: &'static str,
    pub version: &'static str,
    pub run_id: String,
    /// The spec file as named, and its text verbatim (`run --from` reruns this text).
    pub spec_path: Option<String>,
    pub spec_text: Option<String>,
    /// Command-line values that replaced the spec's.
    pub overrides: Overrides,
    /// The command line that started the run (resumptions are in `history`).
    pub command_line: Vec<String>,
    /// UTC, RFC 3339: when the run was first started, and when it was published.
    pub started_utc: String,
    pub finished_utc: String,
    pub build: Build,
    /// The machine of the invocation that finished the run.
    pub host: Host,
    /// Every invocation that worked on the run.
    pub history: Vec<Event>,
    /// The spec as run, every default filled in, and the same as TOML.
    pub spec: &'a Spec,
    pub spec_toml: String,
    /// [`Spec::sha256`](crate::spec::Spec::sha256): what each Parquet file carries in its
    /// file-level metadata (`sweep_gpu.spec_sha256`).
    pub spec_sha256: String,
    pub backend: String,
    /// The arithmetic that actually ran: `f64` on the CPU, the kernel's on the GPU.
    pub precision: String,
    /// The GPU adapter, when one ran.
    pub adapter: Option<Adapter>,
    /// Number of points integrated by each backend label (e.g. `cpu`, `gpu:…`).
    pub points_by_backend: BTreeMap<String, usize>,
    pub rows: usize,
    /// RK4 steps·instances integrated (settling and record).
    pub total_rk4_steps: u64,
    /// Rows whose steady state was not detected (column `settled`).
    pub unsettled_rows: usize,
    /// Wall time of the invocation that finished the run, s.
    pub wall_time_s: f64,
    /// Where that invocation's wall time went, s by phase: the backend's own (`kernels`,
    /// `settling` on the vectorised path) and the rest of its runs (`backend_other`), the
    /// points' `summaries` (spectra, labels), the chunks' `tables` rows, `finish_tables`
    /// (Parquet files, jumps, Table 2) and `figures`, in that order. Empty for a merge.
    #[serde(serialize_with = "in_order")]
    pub timings: Vec<(String, f64)>,
    pub failures: Vec<FailedPoint>,
    /// Rows that left a declared validity limit (column `validity_exceeded`): the sum over
    /// the limits below, a row counted once.
    pub validity_exceeded_rows: usize,
    /// Rows whose contact pressure exceeded `bearing.contact_pressure_limit_mpa`.
    pub contact_pressure_exceeded_rows: usize,
    /// Rows whose deformation left the law's fit range (the cubic's 1000 µm).
    pub deformation_range_exceeded_rows: usize,
    pub chunks: ChunkPlan,
    pub notes: Vec<String>,
    /// Every file of the run directory but this one and `report.html` (written after it, from
    /// it), sorted by path.
    pub files: Vec<FileDigest>,
    /// A shard's place in its sweep (`run --shard K/N` only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shard: Option<ShardInfo>,
    /// The shards a `merge` joined, in order (merged runs only).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub merged_from: Vec<MergedShard>,
}

/// `shard` in a shard's `manifest.json`: its place in the sweep and what the merge needs to
/// write the whole run's manifest.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ShardInfo {
    /// `K` (from 1) and `N`.
    pub index: usize,
    pub count: usize,
    /// [`Spec::sha256`](crate::spec::Spec::sha256) of the spec it ran.
    pub spec_sha256: String,
    /// Lanes `[first, end)` of the whole plan, and the plan's lanes.
    pub lanes: [usize; 2],
    pub total_lanes: usize,
    /// Row ids `[first, end)` of the whole run, and the run's rows.
    pub rows: [u64; 2],
    pub total_rows: u64,
    /// The notes on how the backend was chosen (the run's first notes).
    pub selection_notes: Vec<String>,
    /// Each chunk's accounting, in order.
    pub chunk_stats: Vec<ChunkStats>,
    /// With `jump_tol_rad_s`: the refined edges of the jumps of this shard's lanes, by the
    /// row id of the point before each jump (merge writes them into `jumps.csv`).
    #[serde(default)]
    pub jump_edges: Vec<(usize, crate::jumps::Edge)>,
}

/// `pairs` as a JSON object whose keys keep their order.
fn in_order<S: serde::Serializer>(pairs: &[(String, f64)], s: S) -> Result<S::Ok, S::Error> {
    s.collect_map(pairs.iter().map(|(k, v)| (k, v)))
}

/// One entry of a merged run's `merged_from`: where and when a shard ran.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct MergedShard {
    /// `K/N`.
    pub shard: String,
    /// The shard directory as given to `merge`.
    pub dir: String,
    pub run_id: String,
    pub lanes: [usize; 2],
    pub rows: [u64; 2],
    pub started_utc: String,
    pub finished_utc: String,
    /// Wall time of the invocation that finished the shard, s.
    pub wall_time_s: f64,
    pub host: Host,
    pub backend: String,
    /// The arithmetic it ran in (`f64` on the CPU; `… then …` after a fallback).
    #[serde(default)]
    pub precision: String,
    pub adapter: Option<Adapter>,
    pub chunks: ChunkPlan,
    pub history: Vec<Event>,
}

impl<'a> Manifest<'a> {
    /// Adds the notes a run's manifest ends with, from its accounting: which rows left a declared
    /// validity limit (also printed as a warning), and a warning on failed points.
    pub fn finish_notes(&mut self, spec: &Spec) {
        if self.validity_exceeded_rows > 0 {
            let mut limits = Vec::new();
            if self.contact_pressure_exceeded_rows > 0 {
                limits.push(format!(
                    "{} above the contact pressure limit bearing.contact_pressure_limit_mpa = {} MPa (column \
                     max_contact_pressure_mpa)",
                    self.contact_pressure_exceeded_rows, spec.bearing.contact_pressure_limit_mpa
                ));
            }
            if self.deformation_range_exceeded_rows > 0 {
                let ranges: Vec<String> = spec
                    .laws
                    .iter()
                    .filter(|l| l.law.validity_limit_m().is_finite())
                    .map(|l| format!("{} {} µm", l.name, l.law.validity_limit_m() * 1e6))
                    .collect();
                limits.push(format!(
                    "{} beyond their law's fit range of deformation ({}; column max_deformation_um)",
                    self.deformation_range_exceeded_rows,
                    ranges.join(", ")
                ));
            }
            let note = format!(
                "{} rows left a declared validity limit (column validity_exceeded): {}",
                self.validity_exceeded_rows,
                limits.join("; ")
            );
            eprintln!("warning: {note}");
            self.notes.push(note);
        }
        if !self.failures.is_empty() {
            eprintln!("warning: {} points failed (NaN or divergence); see self.json", self.failures.len());
        }
    }

    pub fn new(spec: &'a Spec, chunks: ChunkPlan) -> Self {
        Manifest {
            tool: "sweep-gpu",
            version: env!("CARGO_PKG_VERSION"),
            run_id: String::new(),
            spec_path: None,
            spec_text: None,
            overrides: Overrides::default(),
            command_line: Vec::new(),
            started_utc: String::new(),
            finished_utc: String::new(),
            build: Build::current(),
            host: Host::detect(),
            history: Vec::new(),
            spec,
            spec_toml: spec.to_toml(),
            spec_sha256: spec.sha256(),
            backend: String::new(),
            precision: String::new(),
            adapter: None,
            points_by_backend: Default::default(),
            rows: 0,
            total_rk4_steps: 0,
            unsettled_rows: 0,
            wall_time_s: 0.0,
            timings: Vec::new(),
            failures: Vec::new(),
            validity_exceeded_rows: 0,
            contact_pressure_exceeded_rows: 0,
            deformation_range_exceeded_rows: 0,
            chunks,
            notes: Vec::new(),
            files: Vec::new(),
            shard: None,
            merged_from: Vec::new(),
        }
    }

    /// Adds a chunk's accounting (chunks in order).
    pub fn add(&mut self, c: &ChunkStats) {
        self.rows += c.rows;
        for (k, v) in &c.points_by_backend {
            *self.points_by_backend.entry(k.clone()).or_insert(0) += v;
        }
        self.total_rk4_steps += c.total_rk4_steps;
        self.unsettled_rows += c.unsettled_rows;
        self.validity_exceeded_rows += c.validity_exceeded_rows;
        self.contact_pressure_exceeded_rows += c.contact_pressure_exceeded_rows;
        self.deformation_range_exceeded_rows += c.deformation_range_exceeded_rows;
        self.failures.extend(c.failures.iter().cloned());
        for (field, v) in [(&mut self.backend, &c.backend), (&mut self.precision, &c.precision)] {
            if field.is_empty() {
                *field = v.clone();
            } else if !field.ends_with(v.as_str()) {
                *field = format!("{field} then {v}");
            }
        }
        self.notes.extend(c.notes.iter().cloned());
    }

    /// Records where the run came from: the spec file, its text, the overrides and the command line.
    pub fn record_source(&mut self, source: &SpecSource) {
        self.spec_path = source.path.clone();
        self.spec_text = source.text.clone();
        self.overrides = source.overrides.clone();
        self.command_line = source.command_line.clone();
    }

    /// Writes `manifest.json` into `dir`.
    pub fn write(&self, dir: &Path) -> Result<PathBuf> {
        let path = dir.join(MANIFEST_JSON);
        write_atomic(&path, |w| {
            serde_json::to_writer_pretty(&mut *w, self)?;
            writeln!(w)?;
            Ok(())
        })?;
        Ok(path)
    }
}

/// Sizes and SHA-256 of every file under `dir/sub` (recursively), paths relative to `dir`.
pub fn digest_tree(dir: &Path, sub: &str) -> Result<Vec<FileDigest>> {
    let mut out = Vec::new();
    let root = dir.join(sub);
    if !root.is_dir() {
        return Ok(out);
    }
    let mut stack = vec![root];
    while let Some(d) = stack.pop() {
        for e in fs::read_dir(&d).with_context(|| format!("listing {}", d.display()))? {
            let p = e?.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let (bytes, sha256) = crate::provenance::digest_file(&p)?;
                let rel = p.strip_prefix(dir).expect("under dir");
                let path = rel.components().map(|c| c.as_os_str().to_string_lossy()).collect::<Vec<_>>().join("/");
                out.push(FileDigest { path, bytes, sha256 });
            }
        }
    }
    out.sort_by(|a, b| a.path.cmp(&b.path));
    Ok(out)
}
