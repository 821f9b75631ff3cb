//! The output directory of a run, one run per directory view: a lock beside it, the run
//! staged beside it (tables, journal of finished chunks, figures, manifest) and published by
//! one atomic swap; the check of a directory's CSV files against its manifest.
//!
//! For an output directory `P/D` a run uses, in `P`:
//! * `.D.lock`: held (`flock`) for the whole run, so a second run into `P/D` fails at once;
//!   it names the holder and is removed when the run ends.
//! * `.D.staging/`: the run being made: `run.json` (the spec and the chunk plan),
//!   `journal.jsonl` (one line per finished chunk: its byte range and SHA-256 in each table,
//!   and its rows' accounting), `history.jsonl` (invocations), the tables, then `figures/`
//!   and `manifest.json`. It survives an interrupt for `run --resume`.
//! * `.D.old-PID/`: the previous run, only for a moment while it is swapped out, where the
//!   file system cannot exchange two directories atomically.
//!
//! A run replaces `P/D` only when it is empty or holds nothing but a sweep run's files, so
//! pointing `--out` at a directory of other files is refused instead of wiping it.

use crate::output::remove_stale_temporaries;
use crate::provenance::digest_file;
use crate::stop::kill_point;
use anyhow::{Context, Result};
use serde::{de::DeserializeOwned, Serialize};
use std::fs::{self, File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

pub use crate::format::RUN_FILES;
use crate::format::{FIGURES_DIR, MANIFEST_JSON, PLOT_INPUTS, STAGED_PARTS_DIR, STAGING_FILES};

/// Why a run directory cannot be used as asked. The binary exits with code 2 on it.
#[derive(Debug, thiserror::Error)]
pub enum RunDirError {
    #[error(
        "another sweep-gpu run is writing to {dir} ({holder}); wait for it to end or choose another output directory"
    )]
    Busy { dir: String, holder: String },
    #[error(
        "{dir} holds {entry}, which is not part of a sweep-gpu run; a run replaces the whole directory, \
         so choose another output directory (--out) or move that away"
    )]
    Foreign { dir: String, entry: String },
    #[error("output directory {dir}: {why}")]
    BadPath { dir: String, why: String },
    #[error(
        "{file} does not match {manifest}: {why}; the directory mixes files of different runs or was \
         edited after the run (rerun the sweep, or `plot --no-verify` to draw from the files as they are)"
    )]
    Mismatch { file: String, manifest: String, why: String },
    #[error("cannot resume the run staged in {staging}: {why}")]
    Resume { staging: String, why: String },
}

/// An output directory locked for one run.
#[derive(Debug)]
pub struct RunDir {
    /// The directory as the user named it (for messages).
    pub shown: PathBuf,
    /// Its real path (parent canonicalised, symbolic links followed).
    pub dir: PathBuf,
    parent: PathBuf,
    name: String,
    lock: Option<(File, PathBuf)>,
    /// Things done while opening that the user should hear about.
    pub notes: Vec<String>,
}

impl RunDir {
    /// Locks `dir` for a run: creates its parent, takes `.D.lock` (failing at once with
    /// [`RunDirError::Busy`] if another run holds it) and clears what an earlier run that
    /// was killed left behind (a swapped-out previous run, temporary files). `holder` is
    /// written into the lock for the message another run would show.
    pub fn lock(dir: &Path, holder: &str) -> Result<RunDir> {
        let shown = dir.to_path_buf();
        let bad = |why: String| RunDirError::BadPath { dir: dir.display().to_string(), why };
        let real = if let Ok(meta) = fs::symlink_metadata(dir) {
            if meta.file_type().is_symlink() {
                let target = fs::read_link(dir).map(|t| t.display().to_string()).unwrap_or_default();
                return Err(bad(format!(
                    "is a symbolic link (to {target}); the lock and staging go beside the run directory, so \
                     name the directory itself"
                ))
                .into());
            }
            fs::canonicalize(dir).map_err(|e| bad(e.to_string()))?
        } else {
            let name = match dir.components().next_back() {
                Some(std::path::Component::Normal(n)) => n.to_owned(),
                _ => return Err(bad("must end in a directory name".into()).into()),
            };
            let parent = dir.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
            fs::create_dir_all(parent).map_err(|e| bad(format!("creating {}: {e}", parent.display())))?;
            fs::canonicalize(parent).map_err(|e| bad(e.to_string()))?.join(name)
        };
        let (Some(parent), Some(name)) = (real.parent(), real.file_name()) else {
            return Err(bad("cannot be the root directory".into()).into());
        };
        if name.to_string_lossy().starts_with('.') {
            return Err(bad(format!(
                "its name {:?} starts with `.`: the names `.D.lock`, `.D.staging` and `.D.old-PID` beside a run \
                 directory D are sweep-gpu's own, so a run directory's name may not start with `.`",
                name.to_string_lossy()
            ))
            .into());
        }
        let mut rd = RunDir {
            shown,
            parent: parent.to_path_buf(),
            name: name.to_string_lossy().into_owned(),
            dir: real.clone(),
            lock: None,
            notes: Vec::new(),
        };
        let lock_path = rd.sibling("lock");
        let file = acquire(&lock_path, &rd.shown, holder)?;
        rd.lock = Some((file, lock_path));
        rd.clear_leftovers()?;
        Ok(rd)
    }

    /// `P/.D.{what}`.
    fn sibling(&self, what: &str) -> PathBuf {
        self.parent.join(format!(".{}.{what}", self.name))
    }

    /// Where this directory's run is staged.
    pub fn staging(&self) -> PathBuf {
        self.sibling("staging")
    }

    /// The staging directory as the user would name it (beside [`RunDir::shown`]).
    pub fn staging_shown(&self) -> PathBuf {
        let parent = self.shown.parent().unwrap_or(Path::new(""));
        parent.join(format!(".{}.staging", self.name))
    }

    /// Removes a previous run left swapped out by a killed publish (putting it back when
    /// the directory itself is missing) and stale temporary files. Only what proves to be
    /// such a run is touched: named `.D.old-PID` exactly, a directory (not a link), holding
    /// nothing but a run's files; anything else is left alone with a note.
    fn clear_leftovers(&mut self) -> Result<()> {
        let prefix = format!(".{}.old-", self.name);
        let mut asides = Vec::new();
        for e in fs::read_dir(&self.parent).with_context(|| format!("listing {}", self.parent.display()))? {
            let Ok(e) = e else { continue };
            let name = e.file_name().to_string_lossy().into_owned();
            let Some(pid) = name.strip_prefix(&prefix) else { continue };
            let pid_named = !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit());
            let is_dir = e.file_type().is_ok_and(|t| t.is_dir());
            if pid_named && is_dir && foreign_entry(&e.path(), false)?.is_none() {
                asides.push(e.path());
            } else {
                self.notes.push(format!(
                    "left {} alone: it is not a run sweep-gpu swapped out of {}",
                    e.path().display(),
                    self.shown.display()
                ));
            }
        }
        asides.sort();
        if !self.dir.exists() && asides.len() == 1 {
            let a = asides.pop().expect("one");
            fs::rename(&a, &self.dir).with_context(|| format!("restoring {}", a.display()))?;
            self.notes.push(format!(
                "restored the previous run into {} (its replacement was interrupted)",
                self.shown.display()
            ));
        }
        for a in asides {
            fs::remove_dir_all(&a).with_context(|| format!("removing {}", a.display()))?;
        }
        if self.dir.is_dir() {
            remove_stale_temporaries(&self.dir);
            remove_stale_temporaries(&self.dir.join(FIGURES_DIR));
        }
        Ok(())
    }

    /// Checks that publishing a run may replace the directory: it is absent, empty, or holds
    /// only a sweep run's files ([`RUN_FILES`], `figures/` of PNG and SVG files, temporary
    /// files).
    pub fn check_replaceable(&self) -> Result<()> {
        let Ok(meta) = fs::symlink_metadata(&self.dir) else { return Ok(()) };
        if !meta.is_dir() {
            return Err(RunDirError::BadPath {
                dir: self.shown.display().to_string(),
                why: "is not a directory".into(),
            }
            .into());
        }
        match foreign_entry(&self.dir, false)? {
            Some(entry) => Err(RunDirError::Foreign { dir: self.shown.display().to_string(), entry }.into()),
            None => Ok(()),
        }
    }

    /// Removes the staging directory, only if it proves to be one: a directory (not a
    /// link) of a run's files and the staging's own ([`STAGING_FILES`]); else a
    /// [`RunDirError::Foreign`] naming what does not belong.
    pub fn discard_staging(&self) -> Result<()> {
        let staging = self.staging();
        let Ok(meta) = fs::symlink_metadata(&staging) else { return Ok(()) };
        let shown = self.staging_shown().display().to_string();
        let entry = if meta.is_dir() { foreign_entry(&staging, true)? } else { Some("(itself)".into()) };
        if let Some(entry) = entry {
            return Err(RunDirError::Foreign { dir: shown, entry }.into());
        }
        fs::remove_dir_all(&staging).with_context(|| format!("removing {shown}"))
    }

    /// An empty staging directory: the one left before discarded ([`RunDir::discard_staging`]).
    pub fn fresh_staging(&self) -> Result<PathBuf> {
        self.discard_staging()?;
        let staging = self.staging();
        fs::create_dir(&staging).with_context(|| format!("creating {}", self.staging_shown().display()))?;
        Ok(staging)
    }

    /// Publishes the complete run in `staging` as the directory, in one atomic step: on
    /// Linux the two directories are exchanged (`renameat2(RENAME_EXCHANGE)`), elsewhere the
    /// old run is renamed aside and the new one into place; the old run is then removed.
    /// Waits for `plot` commands reading the old run (they hold a shared lock on it).
    pub fn publish(&self, staging: &Path) -> Result<()> {
        // What a killed writer left in the staging (`.points.parquet.PID.partial`) is never
        // published.
        remove_stale_temporaries(staging);
        remove_stale_temporaries(&staging.join(FIGURES_DIR));
        self.check_replaceable()?;
        if self.dir.exists() {
            let d = File::open(&self.dir).with_context(|| format!("opening {}", self.shown.display()))?;
            if d.try_lock().is_err() {
                eprintln!("note: waiting for `sweep-gpu plot` to finish reading {}", self.shown.display());
                d.lock().with_context(|| format!("locking {}", self.shown.display()))?;
            }
            kill_point("publish:swap");
            if exchange(staging, &self.dir)? {
                kill_point("publish:old");
                fs::remove_dir_all(staging)
                    .with_context(|| format!("removing the previous run {}", staging.display()))?;
            } else {
                let aside = self.sibling(&format!("old-{}", std::process::id()));
                fs::rename(&self.dir, &aside).with_context(|| format!("moving {} aside", self.shown.display()))?;
                if let Err(e) = fs::rename(staging, &self.dir) {
                    let _ = fs::rename(&aside, &self.dir);
                    return Err(e)
                        .with_context(|| format!("renaming {} to {}", staging.display(), self.shown.display()));
                }
                kill_point("publish:old");
                fs::remove_dir_all(&aside).with_context(|| format!("removing {}", aside.display()))?;
            }
        } else {
            kill_point("publish:swap");
            fs::rename(staging, &self.dir)
                .with_context(|| format!("renaming {} to {}", staging.display(), self.shown.display()))?;
        }
        if let Ok(p) = File::open(&self.parent) {
            let _ = p.sync_all();
        }
        Ok(())
    }
}

impl Drop for RunDir {
    fn drop(&mut self) {
        if let Some((file, path)) = self.lock.take() {
            // Remove the name while still holding the lock; a run that opened the file in
            // the meantime sees that its inode is no longer the one named and retries.
            if same_file(&file, &path) {
                let _ = fs::remove_file(&path);
            }
            drop(file);
        }
    }
}

/// The first entry of `dir` that is not part of a sweep-gpu run ([`RUN_FILES`], `figures/`
/// of PNG and SVG files, temporary files; and for a `staging` directory its own
/// [`STAGING_FILES`] and the Parquet parts in [`STAGED_PARTS_DIR`]), if any; a link is never
/// part of one.
fn foreign_entry(dir: &Path, staging: bool) -> Result<Option<String>> {
    for e in fs::read_dir(dir).with_context(|| format!("listing {}", dir.display()))? {
        let e = e?;
        let name = e.file_name().to_string_lossy().into_owned();
        let ty = e.file_type()?;
        let sub = match name.as_str() {
            FIGURES_DIR => Some([".png", ".svg"].as_slice()),
            STAGED_PARTS_DIR if staging => Some([".parquet"].as_slice()),
            _ => None,
        };
        if let (Some(kinds), true) = (sub, ty.is_dir()) {
            for f in fs::read_dir(e.path())? {
                let f = f?;
                let n = f.file_name().to_string_lossy().into_owned();
                let ours = kinds.iter().any(|k| n.ends_with(k)) || is_temporary(&n);
                if !f.file_type()?.is_file() || !ours {
                    return Ok(Some(format!("{name}/{n}")));
                }
            }
        } else if !(ty.is_file()
            && (RUN_FILES.contains(&name.as_str())
                || (staging && STAGING_FILES.contains(&name.as_str()))
                || is_temporary(&name)))
        {
            return Ok(Some(name));
        }
    }
    Ok(None)
}

/// Temporary names of [`crate::output`] (`.NAME.PID.partial`) and of the figures
/// (`.STEM.tmpPID.EXT`).
fn is_temporary(name: &str) -> bool {
    name.starts_with('.') && (name.ends_with(".partial") || name.contains(".tmp"))
}

/// Opens `path` to read and write, creating it, without following a symlink (`O_NOFOLLOW`)
/// and only if it is a regular file: the lock and the journal are files this crate makes, and a
/// link or FIFO planted at their names must never redirect a write.
fn open_no_follow(path: &Path) -> std::io::Result<File> {
    use std::os::unix::fs::OpenOptionsExt;
    crate::output::check_replaceable(path)?;
    let file = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .custom_flags(libc::O_NOFOLLOW | libc::O_NONBLOCK)
        .open(path)?;
    if !file.metadata()?.is_file() {
        return Err(std::io::Error::other(format!("{} is not a regular file", path.display())));
    }
    Ok(file)
}

/// Takes the lock file at `path` (created if needed) without waiting.
fn acquire(path: &Path, dir: &Path, holder: &str) -> Result<File> {
    loop {
        let file = open_no_follow(path).with_context(|| format!("opening the lock {}", path.display()))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(fs::TryLockError::WouldBlock) => {
                let mut text = String::new();
                let _ = (&file).read_to_string(&mut text);
                let holder = match text.trim() {
                    "" => format!("lock {} is held", path.display()),
                    t => t.to_string(),
                };
                return Err(RunDirError::Busy { dir: dir.display().to_string(), holder }.into());
            }
            Err(fs::TryLockError::Error(e)) => return Err(lock_error(e, path)),
        }
        if !same_file(&file, path) {
            continue; // its previous holder removed it after we opened it: take the new one
        }
        file.set_len(0)?;
        (&file).write_all(holder.as_bytes())?;
        return Ok(file);
    }
}

/// The error of a failed `flock` on `path`: where the file system has no such locks (Lustre
/// mounted without `-o flock`, some NFS setups: ENOLCK, EOPNOTSUPP, ENOSYS) it says so and
/// names the ways out, since a run without its lock could be overwritten by another.
fn lock_error(e: std::io::Error, path: &Path) -> anyhow::Error {
    let unsupported = [libc::ENOLCK, libc::EOPNOTSUPP, libc::ENOSYS].contains(&e.raw_os_error().unwrap_or(0));
    if !unsupported {
        return anyhow::Error::new(e).context(format!("locking {}", path.display()));
    }
    RunDirError::BadPath {
        dir: path.display().to_string(),
        why: format!(
            "its file system does not support file locks (flock: {e}), as on Lustre mounted without `-o flock`; \
             mount it with `-o flock` (or `-o localflock` on one node), or write the run to a local or other \
             file system with --out and copy it"
        ),
    }
    .into()
}

/// Whether `path` still names the file `file` has open.
fn same_file(file: &File, path: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        match (file.metadata(), fs::metadata(path)) {
            (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
            _ => false,
        }
    }
    #[cfg(not(unix))]
    {
        let _ = (file, path);
        path.exists()
    }
}

/// Atomically exchanges two directories; `Ok(false)` where the system cannot.
fn exchange(a: &Path, b: &Path) -> Result<bool> {
    #[cfg(target_os = "linux")]
    {
        use std::ffi::CString;
        use std::os::unix::ffi::OsStrExt;
        let ca = CString::new(a.as_os_str().as_bytes())?;
        let cb = CString::new(b.as_os_str().as_bytes())?;
        // SAFETY: two valid NUL-terminated paths; the call reads them only.
        let r =
            unsafe { libc::renameat2(libc::AT_FDCWD, ca.as_ptr(), libc::AT_FDCWD, cb.as_ptr(), libc::RENAME_EXCHANGE) };
        if r == 0 {
            return Ok(true);
        }
        let e = std::io::Error::last_os_error();
        match e.raw_os_error() {
            Some(libc::EINVAL) | Some(libc::ENOSYS) | Some(libc::EOPNOTSUPP) => Ok(false),
            _ => Err(e).with_context(|| format!("exchanging {} and {}", a.display(), b.display())),
        }
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = (a, b);
        Ok(false)
    }
}

/// A shared lock on a run directory for a reader that writes into it (`plot`): a run
/// publishing over the directory waits until it is dropped. `None` if `dir` is absent.
pub fn read_lock(dir: &Path) -> Result<Option<File>> {
    loop {
        let Ok(d) = File::open(dir) else { return Ok(None) };
        d.lock_shared().map_err(|e| lock_error(e, dir))?;
        if same_file(&d, dir) {
            return Ok(Some(d));
        }
        // A run replaced the directory while we waited: lock the new one.
    }
}

/// What [`verify`] found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Verified {
    /// No `manifest.json` (a `trace` or `static` directory).
    NoManifest,
    /// A manifest from before checksums were recorded.
    NoChecksums,
    /// Every CSV file matches; the number checked.
    Files(usize),
}

/// Checks the CSV files of a run directory against its `manifest.json`: each listed one
/// present with its size and SHA-256, and no other input of `plot` present.
pub fn verify(dir: &Path) -> Result<Verified> {
    let mpath = dir.join(MANIFEST_JSON);
    let mismatch = |file: &str, why: String| RunDirError::Mismatch {
        file: dir.join(file).display().to_string(),
        manifest: mpath.display().to_string(),
        why,
    };
    let text = match crate::bounded::read_text_bounded(&mpath, crate::bounded::MAX_MANIFEST_BYTES) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Verified::NoManifest),
        Err(e) => return Err(mismatch(MANIFEST_JSON, format!("it {e}")).into()),
    };
    let m: serde_json::Value = serde_json::from_str(&text).map_err(|e| mismatch("manifest.json", e.to_string()))?;
    let Some(files) = m.get("files").and_then(|f| f.as_array()) else { return Ok(Verified::NoChecksums) };
    let mut listed = Vec::new();
    for f in files {
        let (Some(path), Some(bytes), Some(sha)) = (f["path"].as_str(), f["bytes"].as_u64(), f["sha256"].as_str())
        else {
            return Err(mismatch("manifest.json", format!("malformed entry {f} in `files`")).into());
        };
        if !path.ends_with(".csv") && !path.ends_with(".parquet") {
            continue; // figures: `plot` redraws them
        }
        if !PLOT_INPUTS.contains(&path) && !RUN_FILES.contains(&path) {
            return Err(mismatch("manifest.json", format!("unexpected file `{path}` in `files`")).into());
        }
        listed.push(path);
        let p = dir.join(path);
        if !p.is_file() {
            return Err(mismatch(path, "the file is missing".into()).into());
        }
        let (n, h) = digest_file(&p)?;
        if n != bytes || h != sha {
            return Err(mismatch(
                path,
                format!("it has {n} bytes, SHA-256 {}…; the manifest lists {bytes} bytes, {}…", &h[..12], short(sha)),
            )
            .into());
        }
    }
    for name in PLOT_INPUTS {
        if !listed.contains(name) && dir.join(name).exists() {
            return Err(mismatch(name, "it is not part of the run the manifest describes".into()).into());
        }
    }
    Ok(Verified::Files(listed.len()))
}

fn short(s: &str) -> &str {
    s.get(..12).unwrap_or(s)
}

/// An append-only file of JSON lines, each synced before [`Journal::append`] returns. On
/// open, a line that does not parse (torn by a kill) ends it: it and anything after it are
/// cut off.
pub struct Journal<T> {
    file: File,
    path: PathBuf,
    /// Byte offset after each record.
    ends: Vec<u64>,
    records: Vec<T>,
}

impl<T: Serialize + DeserializeOwned> Journal<T> {
    /// Opens (creating) the journal at `path` and reads its whole records.
    pub fn open(path: &Path) -> Result<Self> {
        let mut file = open_no_follow(path).with_context(|| format!("opening {}", path.display()))?;
        let mut text = Vec::new();
        file.read_to_end(&mut text).with_context(|| format!("reading {}", path.display()))?;
        let (mut ends, mut records, mut pos) = (Vec::new(), Vec::new(), 0usize);
        while let Some(nl) = text[pos..].iter().position(|&b| b == b'\n') {
            match serde_json::from_slice::<T>(&text[pos..pos + nl]) {
                Ok(r) => records.push(r),
                Err(_) => break,
            }
            pos += nl + 1;
            ends.push(pos as u64);
        }
        let mut j = Journal { file, path: path.to_path_buf(), ends, records };
        j.truncate(j.records.len())?;
        Ok(j)
    }

    pub fn records(&self) -> &[T] {
        &self.records
    }

    /// Keeps the first `n` records.
    pub fn truncate(&mut self, n: usize) -> Result<()> {
        self.records.truncate(n);
        self.ends.truncate(n);
        let end = self.ends.last().copied().unwrap_or(0);
        self.file.set_len(end).with_context(|| format!("truncating {}", self.path.display()))?;
        self.file.seek(SeekFrom::Start(end))?;
        self.file.sync_data()?;
        Ok(())
    }

    /// Appends `record` as one line and syncs it.
    pub fn append(&mut self, record: T) -> Result<()> {
        let mut line = serde_json::to_vec(&record)?;
        line.push(b'\n');
        self.file.write_all(&line).with_context(|| format!("writing {}", self.path.display()))?;
        self.file.sync_data()?;
        self.ends.push(self.ends.last().copied().unwrap_or(0) + line.len() as u64);
        self.records.push(record);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_torn_journal_line_and_what_follows_it_are_cut_off() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("j.jsonl");
        {
            let mut j: Journal<Vec<u32>> = Journal::open(&p).unwrap();
            j.append(vec![1]).unwrap();
            j.append(vec![2, 3]).unwrap();
        }
        let mut text = fs::read(&p).unwrap();
        text.extend_from_slice(b"[4,\n[5]\n");
        fs::write(&p, &text).unwrap();
        let mut j: Journal<Vec<u32>> = Journal::open(&p).unwrap();
        assert_eq!(j.records(), &[vec![1], vec![2, 3]]);
        j.append(vec![6]).unwrap();
        assert_eq!(fs::read_to_string(&p).unwrap(), "[1]\n[2,3]\n[6]\n");
    }

    #[test]
    fn a_file_system_without_locks_is_named_with_the_ways_out() {
        for errno in [libc::ENOLCK, libc::EOPNOTSUPP, libc::ENOSYS] {
            let e = lock_error(std::io::Error::from_raw_os_error(errno), Path::new("/lustre/out/.run.lock"));
            let text = e.to_string();
            assert!(e.downcast_ref::<RunDirError>().is_some(), "an input error (exit 2)");
            assert!(
                text.contains("/lustre/out/.run.lock") && text.contains("-o flock") && text.contains("--out"),
                "{text}"
            );
        }
        let other = lock_error(std::io::Error::from_raw_os_error(libc::EIO), Path::new("x"));
        assert!(other.downcast_ref::<RunDirError>().is_none() && other.to_string().contains("locking x"));
    }

    #[test]
    fn a_second_lock_fails_at_once_and_the_lock_file_goes_with_the_first() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path().join("run");
        let first = RunDir::lock(&d, "pid 1: test").unwrap();
        let err = RunDir::lock(&d, "pid 2: test").unwrap_err();
        let msg = format!("{err:#}");
        assert!(msg.contains("another sweep-gpu run") && msg.contains("pid 1: test"), "{msg}");
        assert!(dir.path().join(".run.lock").exists());
        drop(first);
        assert!(!dir.path().join(".run.lock").exists());
        let again = RunDir::lock(&d, "pid 3").unwrap();
        assert_eq!(again.staging(), fs::canonicalize(dir.path()).unwrap().join(".run.staging"));
    }

    #[test]
    fn only_an_empty_or_run_directory_may_be_replaced() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path().join("run");
        let rd = RunDir::lock(&d, "t").unwrap();
        rd.check_replaceable().unwrap();
        fs::create_dir_all(d.join("figures")).unwrap();
        for f in ["points.csv", "manifest.json", ".points.csv.99999999.partial", "figures/a.png", "figures/a.svg"] {
            fs::write(d.join(f), "x").unwrap();
        }
        rd.check_replaceable().unwrap();
        fs::write(d.join("notes.txt"), "mine").unwrap();
        let msg = format!("{:#}", rd.check_replaceable().unwrap_err());
        assert!(msg.contains("notes.txt") && msg.contains("not part of a sweep-gpu run"), "{msg}");
        fs::remove_file(d.join("notes.txt")).unwrap();
        fs::write(d.join("figures/data.csv"), "x").unwrap();
        assert!(format!("{:#}", rd.check_replaceable().unwrap_err()).contains("figures/data.csv"));
    }

    #[test]
    fn publishing_swaps_the_whole_directory() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path().join("run");
        fs::create_dir_all(d.join("figures")).unwrap();
        fs::write(d.join("spectra.csv"), "old").unwrap();
        fs::write(d.join("figures/old.png"), "old").unwrap();
        let rd = RunDir::lock(&d, "t").unwrap();
        let s = rd.staging();
        fs::create_dir_all(&s).unwrap();
        fs::write(s.join("points.csv"), "new").unwrap();
        rd.publish(&s).unwrap();
        let names: Vec<String> =
            fs::read_dir(&d).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
        assert_eq!(names, ["points.csv"]);
        assert!(!s.exists());
        drop(rd);
        let left: Vec<String> =
            fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
        assert_eq!(left, ["run"], "no lock, staging or old run left beside it");
    }

    #[test]
    fn a_publish_waits_for_a_reader_of_the_old_run() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path().join("run");
        fs::create_dir_all(&d).unwrap();
        fs::write(d.join("points.csv"), "old").unwrap();
        let rd = RunDir::lock(&d, "t").unwrap();
        let s = rd.staging();
        fs::create_dir_all(&s).unwrap();
        fs::write(s.join("points.csv"), "new").unwrap();
        let reader = read_lock(&d).unwrap().expect("the directory exists");
        let publisher = std::thread::spawn(move || {
            rd.publish(&s).unwrap();
            std::time::Instant::now()
        });
        std::thread::sleep(std::time::Duration::from_millis(300));
        assert_eq!(fs::read_to_string(d.join("points.csv")).unwrap(), "old", "not replaced under a reader");
        let released = std::time::Instant::now();
        drop(reader);
        let published = publisher.join().unwrap();
        assert!(published >= released);
        assert_eq!(fs::read_to_string(d.join("points.csv")).unwrap(), "new");
        // A reader now locks the new directory.
        assert!(read_lock(&d).unwrap().is_some());
    }
}
