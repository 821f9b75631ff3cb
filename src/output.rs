//! Writing output files so that an interrupted run never leaves a complete-looking partial
//! file: everything goes to a temporary name in the same directory and is renamed at the end.

use anyhow::{Context, Result};
use std::fs;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Temporary sibling of `path` used while it is being written.
fn temp_path(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.partial", std::process::id()))
}

/// Writes `path` atomically through `fill`, which receives a buffered writer.
pub fn write_atomic(path: &Path, fill: impl FnOnce(&mut dyn Write) -> Result<()>) -> Result<()> {
    let tmp = temp_path(path);
    let result = (|| {
        let file = fs::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        let mut w = BufWriter::new(file);
        fill(&mut w)?;
        w.flush()?;
        w.into_inner().map_err(|e| e.into_error())?.sync_all()?;
        fs::rename(&tmp, path).with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result.with_context(|| format!("writing {}", path.display()))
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
        let tmp = temp_path(path);
        let file = fs::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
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
        file.sync_all()?;
        fs::rename(&self.tmp, &self.path)
            .with_context(|| format!("renaming {} to {}", self.tmp.display(), self.path.display()))?;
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
}
