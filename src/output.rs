//! Writing output files so that an interrupted run never leaves a complete-looking partial
//! file: everything goes to a temporary name in the same directory and is renamed at the end.

use anyhow::{Context, Result};
use std::fs;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Temporary sibling of `path` used while it is being written: `.NAME.PID.partial`.
fn temp_path(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.partial", std::process::id()))
}

/// Temporary sibling of `path` that keeps its extension, for writers that choose the format
/// from it (the figures): `.STEM.tmpPID.EXT`.
fn temp_path_keeping_extension(path: &Path) -> PathBuf {
    let stem = path.file_stem().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let ext = path.extension().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{stem}.tmp{}.{ext}", std::process::id()))
}

/// How the temporary file of [`replace_atomically`] is named (both kinds are known to
/// [`remove_stale_temporaries`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Temporary {
    /// `.NAME.PID.partial`.
    Partial,
    /// `.STEM.tmpPID.EXT`, for a writer that reads the format off the extension.
    KeepExtension,
}

/// Whether `path` may be replaced by a rename: absent, or a regular file. A symlink (never
/// followed where this crate writes), a directory, a FIFO or a device is an error that says
/// which it is.
pub fn check_replaceable(path: &Path) -> std::io::Result<()> {
    let kind = match fs::symlink_metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(e),
        Ok(m) if m.file_type().is_file() => return Ok(()),
        Ok(m) if m.file_type().is_symlink() => "a symbolic link",
        Ok(m) if m.is_dir() => "a directory",
        Ok(_) => "a FIFO, socket or device",
    };
    Err(std::io::Error::new(
        std::io::ErrorKind::AlreadyExists,
        format!(
            "{} is {kind}, not a regular file: sweep-gpu replaces only regular files and follows no link where \
             it writes; remove it or write elsewhere",
            path.display()
        ),
    ))
}

/// Creates the temporary `tmp` afresh: a stale one (a killed process of the same PID, or a
/// planted link) is removed first, and the new file is created exclusively (`O_EXCL`, so no
/// link is followed).
fn create_temporary(tmp: &Path) -> std::io::Result<fs::File> {
    if fs::symlink_metadata(tmp).is_ok() {
        fs::remove_file(tmp)?;
    }
    fs::OpenOptions::new().write(true).create_new(true).open(tmp)
}

/// The one way this crate writes a file that must appear complete or not at all: `write`
/// creates the temporary sibling it is given, which is then renamed onto `path`; on any error
/// (of `write`, or of the rename, reported through `rename_error`) the temporary is removed.
/// A `path` that is not a regular file is refused before anything is written
/// ([`check_replaceable`], through `rename_error`).
pub fn replace_atomically<E>(
    path: &Path,
    temporary: Temporary,
    write: impl FnOnce(&Path) -> Result<(), E>,
    rename_error: impl FnOnce(std::io::Error) -> E,
) -> Result<(), E> {
    let tmp = match temporary {
        Temporary::Partial => temp_path(path),
        Temporary::KeepExtension => temp_path_keeping_extension(path),
    };
    if let Err(e) = check_replaceable(path) {
        return Err(rename_error(e));
    }
    if fs::symlink_metadata(&tmp).is_ok() {
        if let Err(e) = fs::remove_file(&tmp) {
            return Err(rename_error(e));
        }
    }
    let result = write(&tmp).and_then(|()| fs::rename(&tmp, path).map_err(rename_error));
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

/// Writes `path` atomically through `fill`, which receives a buffered writer; the file is
/// synced before it is renamed into place.
pub fn write_atomic(path: &Path, fill: impl FnOnce(&mut dyn Write) -> Result<()>) -> Result<()> {
    replace_atomically(
        path,
        Temporary::Partial,
        |tmp| {
            let file = create_temporary(tmp).with_context(|| format!("creating {}", tmp.display()))?;
            let mut w = BufWriter::new(file);
            fill(&mut w)?;
            w.flush()?;
            w.into_inner().map_err(|e| e.into_error())?.sync_all()?;
            Ok(())
        },
        anyhow::Error::new,
    )
    .with_context(|| format!("writing {}", path.display()))
}

/// A CSV file written under a temporary name and renamed into place by [`AtomicCsv::commit`];
/// dropped without a commit (an error, an interrupt), it removes its temporary file.
pub struct AtomicCsv {
    path: PathBuf,
    tmp: PathBuf,
    writer: Option<csv::Writer<BufWriter<fs::File>>>,
}

impl AtomicCsv {
    /// Starts `path` with its header row.
    pub fn create(path: &Path, header: &[&str]) -> Result<Self> {
        check_replaceable(path).with_context(|| format!("writing {}", path.display()))?;
        let tmp = temp_path(path);
        let file = create_temporary(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        let mut writer = csv::Writer::from_writer(BufWriter::new(file));
        writer.write_record(header).with_context(|| format!("writing {}", tmp.display()))?;
        Ok(AtomicCsv { path: path.to_path_buf(), tmp, writer: Some(writer) })
    }

    /// Appends one row of already-formatted fields.
    pub fn row<I: IntoIterator<Item = T>, T: AsRef<[u8]>>(&mut self, fields: I) -> Result<()> {
        let w = self.writer.as_mut().expect("not committed");
        w.write_record(fields).with_context(|| format!("writing {}", self.tmp.display()))
    }

    /// Flushes, syncs and renames the file into place; returns its path.
    pub fn commit(mut self) -> Result<PathBuf> {
        let w = self.writer.take().expect("not committed");
        let file = w.into_inner().map_err(|e| e.into_error())?.into_inner().map_err(|e| e.into_error())?;
        let renamed = file.sync_all().and_then(|()| {
            check_replaceable(&self.path)?;
            fs::rename(&self.tmp, &self.path)
        });
        if let Err(e) = renamed {
            let _ = fs::remove_file(&self.tmp);
            return Err(e).with_context(|| format!("writing {}", self.path.display()));
        }
        Ok(self.path.clone())
    }
}

impl Drop for AtomicCsv {
    fn drop(&mut self) {
        if self.writer.is_some() {
            let _ = fs::remove_file(&self.tmp);
        }
    }
}

/// Writes a CSV file atomically: a header and rows of already-formatted fields.
pub fn write_csv<R, I>(path: &Path, header: &[&str], rows: I) -> Result<()>
where
    I: IntoIterator<Item = R>,
    R: IntoIterator,
    R::Item: AsRef<[u8]>,
{
    let mut f = AtomicCsv::create(path, header)?;
    for r in rows {
        f.row(r)?;
    }
    f.commit().map(|_| ())
}

/// Removes temporary files that a killed process left in `dir`: `.NAME.PID.partial` (this
/// module) and `.STEM.tmpPID.EXT` (figures), where no process PID runs any more. Returns how
/// many were removed; a directory that cannot be read is left alone.
pub fn remove_stale_temporaries(dir: &Path) -> usize {
    let Ok(entries) = fs::read_dir(dir) else { return 0 };
    let mut removed = 0;
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if let Some(pid) = temporary_owner(&name) {
            if pid != std::process::id() && !process_alive(pid) && fs::remove_file(e.path()).is_ok() {
                removed += 1;
            }
        }
    }
    removed
}

/// The process id in a temporary file name of this crate, if `name` is one.
fn temporary_owner(name: &str) -> Option<u32> {
    let rest = name.strip_prefix('.')?;
    if let Some(stem) = rest.strip_suffix(".partial") {
        return stem.rsplit_once('.')?.1.parse().ok();
    }
    let (stem, _ext) = rest.rsplit_once('.')?;
    stem.rsplit_once(".tmp")?.1.parse().ok()
}

/// Whether a process with this id exists (conservatively `true` where that cannot be told).
fn process_alive(pid: u32) -> bool {
    #[cfg(unix)]
    {
        let Ok(pid) = i32::try_from(pid) else { return false };
        // SAFETY: signal 0 only checks that the process exists.
        let r = unsafe { libc::kill(pid, 0) };
        r == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
    }
    #[cfg(not(unix))]
    {
        let _ = pid;
        true
    }
}

/// Creates `dir` (and parents) if needed.
pub fn ensure_dir(dir: &Path) -> Result<()> {
    fs::create_dir_all(dir).with_context(|| format!("creating output directory {}", dir.display()))
}

/// Formats an `f64` for CSV: shortest round-trip representation, empty for NaN.
pub fn num(v: f64) -> String {
    if v.is_nan() {
        String::new()
    } else {
        format!("{v}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_uncommitted_csv_leaves_nothing_behind_and_a_committed_one_is_complete() {
        let dir = std::env::temp_dir().join(format!("sweep-gpu-atomic-{}", std::process::id()));
        ensure_dir(&dir).unwrap();
        let path = dir.join("t.csv");
        {
            let mut f = AtomicCsv::create(&path, &["a", "b"]).unwrap();
            f.row(["1", "2"]).unwrap();
            // Dropped here as an error or an interrupt would: no commit.
        }
        assert!(!path.exists());
        assert_eq!(fs::read_dir(&dir).unwrap().count(), 0, "temporary file removed");
        let mut f = AtomicCsv::create(&path, &["a", "b"]).unwrap();
        f.row(["1", "2"]).unwrap();
        assert!(!path.exists(), "not visible before the commit");
        f.commit().unwrap();
        assert_eq!(fs::read_to_string(&path).unwrap(), "a,b\n1,2\n");
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn temporaries_of_dead_processes_are_removed_and_others_kept() {
        let dir = tempfile::tempdir().unwrap();
        let me = std::process::id();
        // 4194305 is above Linux's largest pid, so no such process exists.
        let names = [
            ".points.csv.4194305.partial".to_string(),
            ".amplitude_hertz.tmp4194305.png".to_string(),
            format!(".points.csv.{me}.partial"),
            ".notes.partial".to_string(),
            "points.csv".to_string(),
        ];
        for n in &names {
            fs::write(dir.path().join(n), "x").unwrap();
        }
        assert_eq!(remove_stale_temporaries(dir.path()), 2);
        let mut left: Vec<String> =
            fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
        left.sort();
        let mut want = names[2..].to_vec();
        want.sort();
        assert_eq!(left, want);
    }
}
