//! The Parquet files of the streamed tables (`points`, `poincare`, `spectra`, `basins`): one
//! encoder fed the same text rows as the CSV files (each field parsed by its column's
//! [`ColumnKind`], so the two can never disagree), staged part files of one chunk each, the
//! final file assembled from the parts in row groups of [`ROW_GROUP_ROWS`] rows, and a reader
//! that gives a file back as the CSV text of the same table.
//!
//! A final file depends on the table's rows alone, not on how they were chunked: its row
//! groups start at every [`ROW_GROUP_ROWS`]-th row and each is written in one call. So a
//! resumed run, a run of other `--chunk-lanes` and the `merge` of shards give the same bytes.

use crate::format::{column_type, ColumnKind};
use crate::output::{num, replace_atomically, Temporary};
use anyhow::{anyhow, bail, Context, Result};
use arrow_array::builder::{BooleanBuilder, Float64Builder, Int64Builder, StringBuilder, StringDictionaryBuilder};
use arrow_array::cast::AsArray;
use arrow_array::types::{Float64Type, Int32Type, Int64Type};
use arrow_array::{Array, ArrayRef, RecordBatch, RecordBatchReader};
use arrow_cast::cast::cast;
use arrow_schema::{DataType, Field, Schema, SchemaRef};
use arrow_select::concat::concat_batches;
use parquet::arrow::arrow_reader::{ParquetRecordBatchReader, ParquetRecordBatchReaderBuilder};
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use std::collections::HashMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Rows per row group of a final Parquet file (the last one holds the rest): the unit a reader
/// can skip or read alone, and what the writer holds in memory at once.
pub const ROW_GROUP_ROWS: usize = 65_536;
/// The zstd level of every Parquet file (3, zstd's default: most of the gain of higher levels
/// on these tables at a fraction of their time).
pub const ZSTD_LEVEL: i32 = 3;
/// The field metadata key that holds a column's unit.
pub const UNIT_KEY: &str = "unit";
/// Rows per batch when a Parquet file is read back.
const READ_BATCH_ROWS: usize = 8192;

/// The Arrow schema of a table of `columns` (names of [`crate::format`]), typed and with units
/// by [`column_type`]; every field is nullable (an empty CSV field is a null).
pub fn schema(columns: &[&str]) -> Result<SchemaRef> {
    let fields = columns
        .iter()
        .map(|c| {
            let t = column_type(c).ok_or_else(|| anyhow!("column {c} has no Parquet type in format.rs"))?;
            let data_type = match t.kind {
                ColumnKind::Int => DataType::Int64,
                ColumnKind::Float => DataType::Float64,
                ColumnKind::Bool => DataType::Boolean,
                ColumnKind::Category => DataType::Dictionary(Box::new(DataType::Int32), Box::new(DataType::Utf8)),
                ColumnKind::Text => DataType::Utf8,
            };
            let metadata: HashMap<String, String> =
                t.unit.map(|u| (UNIT_KEY.to_string(), u.to_string())).into_iter().collect();
            Ok(Field::new(*c, data_type, true).with_metadata(metadata))
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(Arc::new(Schema::new(fields)))
}

/// What a final file says of itself in its file-level metadata (keys [`META_PREFIX`]`…`):
/// the table, the sweep's name and [`Spec::sha256`](crate::spec::Spec::sha256), and the
/// version of the tool. Nothing of one run alone (its run id, times, host) is in it, so a
/// resumed run and a merge of shards keep giving the single run's bytes; `manifest.json`
/// holds those, with each file's SHA-256.
#[derive(Debug, Clone, PartialEq)]
pub struct FileMeta {
    pub spec_sha256: String,
    pub spec_name: String,
}

/// The prefix of the file-level metadata keys ([`FileMeta`]).
pub const META_PREFIX: &str = "sweep_gpu.";

impl FileMeta {
    fn pairs(&self, table: &str) -> Vec<KeyValue> {
        [
            ("table", table),
            ("spec_name", &self.spec_name),
            ("spec_sha256", &self.spec_sha256),
            ("version", env!("CARGO_PKG_VERSION")),
        ]
        .into_iter()
        .map(|(k, v)| KeyValue::new(format!("{META_PREFIX}{k}"), v.to_string()))
        .collect()
    }
}

/// The table a final file holds: its name without `.parquet`.
fn table_of(out: &Path) -> String {
    out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()
}

/// The writer settings of every file: zstd, row groups of at most [`ROW_GROUP_ROWS`] rows,
/// and the final files' metadata (`meta`; none on the staged parts).
fn properties(meta: Option<Vec<KeyValue>>) -> Result<WriterProperties> {
    Ok(WriterProperties::builder()
        .set_compression(Compression::ZSTD(ZstdLevel::try_new(ZSTD_LEVEL)?))
        .set_max_row_group_row_count(Some(ROW_GROUP_ROWS))
        .set_max_row_group_bytes(None)
        .set_key_value_metadata(meta)
        .build())
}

enum Builder {
    Int(Int64Builder),
    Float(Float64Builder),
    Bool(BooleanBuilder),
    Category(StringDictionaryBuilder<Int32Type>),
    Text(StringBuilder),
}

/// Text rows in, Arrow batches out: each field parsed by its column's kind.
struct Encoder {
    schema: SchemaRef,
    columns: Vec<Builder>,
    rows: usize,
}

impl Encoder {
    fn new(schema: SchemaRef) -> Self {
        let columns = schema
            .fields()
            .iter()
            .map(|f| match f.data_type() {
                DataType::Int64 => Builder::Int(Int64Builder::new()),
                DataType::Float64 => Builder::Float(Float64Builder::new()),
                DataType::Boolean => Builder::Bool(BooleanBuilder::new()),
                DataType::Utf8 => Builder::Text(StringBuilder::new()),
                _ => Builder::Category(StringDictionaryBuilder::new()),
            })
            .collect();
        Encoder { schema, columns, rows: 0 }
    }

    fn push<S: AsRef<str>>(&mut self, row: &[S]) -> Result<()> {
        if row.len() != self.columns.len() {
            bail!("a row of {} fields for {} columns", row.len(), self.columns.len());
        }
        for ((b, field), f) in self.columns.iter_mut().zip(self.schema.fields()).zip(row) {
            let s = f.as_ref();
            let bad = |what: &str| anyhow!("column {}: {s:?} is not {what}", field.name());
            match b {
                _ if s.is_empty() => match b {
                    Builder::Int(b) => b.append_null(),
                    Builder::Float(b) => b.append_null(),
                    Builder::Bool(b) => b.append_null(),
                    Builder::Category(b) => b.append_null(),
                    Builder::Text(b) => b.append_null(),
                },
                Builder::Int(b) => b.append_value(s.parse().map_err(|_| bad("an integer"))?),
                Builder::Float(b) => b.append_value(s.parse().map_err(|_| bad("a number"))?),
                Builder::Bool(b) => b.append_value(match s {
                    "true" => true,
                    "false" => false,
                    _ => return Err(bad("true or false")),
                }),
                Builder::Category(b) => {
                    b.append(s)?;
                }
                Builder::Text(b) => b.append_value(s),
            }
        }
        self.rows += 1;
        Ok(())
    }

    /// The rows pushed since the last call, as a batch.
    fn take(&mut self) -> Result<RecordBatch> {
        let arrays: Vec<ArrayRef> = self
            .columns
            .iter_mut()
            .map(|b| -> ArrayRef {
                match b {
                    Builder::Int(b) => Arc::new(b.finish()),
                    Builder::Float(b) => Arc::new(b.finish()),
                    Builder::Bool(b) => Arc::new(b.finish()),
                    Builder::Category(b) => Arc::new(b.finish()),
                    Builder::Text(b) => Arc::new(b.finish()),
                }
            })
            .collect();
        self.rows = 0;
        Ok(RecordBatch::try_new(self.schema.clone(), arrays)?)
    }
}

/// One table's staged Parquet parts: rows are appended to the part of the current chunk
/// (flushed to disk every [`ROW_GROUP_ROWS`] rows), [`PartWriter::checkpoint`] closes it.
pub struct PartWriter {
    schema: SchemaRef,
    encoder: Encoder,
    /// The parts' directory and the final file's stem (`points`).
    dir: PathBuf,
    stem: String,
    /// The chunk the open part belongs to.
    chunk: usize,
    open: Option<ArrowWriter<File>>,
}

impl PartWriter {
    /// Parts of the final file `name` (`points.parquet`) with `columns` in `dir`; `chunk` is the
    /// first chunk still to write (parts of it and after are removed, those before are kept).
    pub fn new(dir: &Path, name: &str, columns: &[&str], chunk: usize) -> Result<Self> {
        let schema = schema(columns)?;
        let stem = name.trim_end_matches(".parquet").to_string();
        let w = PartWriter {
            encoder: Encoder::new(schema.clone()),
            schema,
            dir: dir.to_path_buf(),
            stem,
            chunk,
            open: None,
        };
        if dir.is_dir() {
            for e in std::fs::read_dir(dir).with_context(|| format!("listing {}", dir.display()))? {
                let p = e?.path();
                let later = w.index_of(&p).is_some_and(|k| k >= chunk);
                if later {
                    std::fs::remove_file(&p).with_context(|| format!("removing {}", p.display()))?;
                }
            }
        }
        Ok(w)
    }

    /// The part of chunk `k`.
    pub fn part(&self, k: usize) -> PathBuf {
        self.dir.join(format!("{}.{k:06}.parquet", self.stem))
    }

    fn index_of(&self, p: &Path) -> Option<usize> {
        let n = p.file_name()?.to_str()?;
        n.strip_prefix(&format!("{}.", self.stem))?.strip_suffix(".parquet")?.parse().ok()
    }

    fn writer(&mut self) -> Result<&mut ArrowWriter<File>> {
        if self.open.is_none() {
            std::fs::create_dir_all(&self.dir).with_context(|| format!("creating {}", self.dir.display()))?;
            let p = self.part(self.chunk);
            let f = File::create(&p).with_context(|| format!("creating {}", p.display()))?;
            self.open = Some(ArrowWriter::try_new(f, self.schema.clone(), Some(properties(None)?))?);
        }
        Ok(self.open.as_mut().expect("opened above"))
    }

    /// Appends a row of CSV fields (empty: null).
    pub fn push<S: AsRef<str>>(&mut self, row: &[S]) -> Result<()> {
        self.encoder.push(row).with_context(|| format!("encoding a row of {}.parquet", self.stem))?;
        if self.encoder.rows >= ROW_GROUP_ROWS {
            let b = self.encoder.take()?;
            self.writer()?.write(&b)?;
        }
        Ok(())
    }

    /// Closes the current chunk's part (an empty one when it had no rows) and syncs it;
    /// returns its path. The next row starts the next chunk's part.
    pub fn checkpoint(&mut self) -> Result<PathBuf> {
        let b = self.encoder.take()?;
        let w = self.writer()?;
        if b.num_rows() > 0 {
            w.write(&b)?;
        }
        let f = self.open.take().expect("opened above").into_inner()?;
        f.sync_all()?;
        let p = self.part(self.chunk);
        self.chunk += 1;
        Ok(p)
    }

    /// Whether rows were pushed since the last checkpoint.
    pub fn pending(&self) -> bool {
        self.open.is_some() || self.encoder.rows > 0
    }

    /// The parts of the chunks checkpointed so far, in order.
    pub fn parts(&self) -> Vec<PathBuf> {
        (0..self.chunk).map(|k| self.part(k)).collect()
    }

    pub fn schema(&self) -> SchemaRef {
        self.schema.clone()
    }
}

/// The Parquet file `path`, read in batches of [`READ_BATCH_ROWS`] rows.
fn batches(path: &Path) -> Result<ParquetRecordBatchReader> {
    let f = File::open(path).with_context(|| format!("opening {}", path.display()))?;
    Ok(ParquetRecordBatchReaderBuilder::try_new(f)
        .with_context(|| format!("reading {}", path.display()))?
        .with_batch_size(READ_BATCH_ROWS)
        .build()?)
}

/// Writes `out` (atomically: complete or not at all) from the rows of the Parquet files
/// `inputs` in order, which must all have `schema`: row groups of [`ROW_GROUP_ROWS`] rows from
/// the first row on, each written in one call, so the file depends on the rows alone.
pub fn assemble(inputs: &[PathBuf], schema: &SchemaRef, out: &Path, meta: &FileMeta) -> Result<()> {
    let write = |tmp: &Path| -> Result<()> {
        let f = File::create(tmp).with_context(|| format!("creating {}", tmp.display()))?;
        let props = properties(Some(meta.pairs(&table_of(out))))?;
        let mut w = ArrowWriter::try_new(f, schema.clone(), Some(props))?;
        let mut pending: Vec<RecordBatch> = Vec::new();
        let mut rows = 0;
        let emit = |w: &mut ArrowWriter<File>, batch: RecordBatch| -> Result<()> {
            w.write(&normalized(&batch, schema)?)?;
            w.flush()?;
            Ok(())
        };
        for p in inputs {
            let reader = batches(p)?;
            let theirs = reader.schema();
            if theirs.fields() != schema.fields() {
                bail!("{} has other columns or types than {}", p.display(), out.display());
            }
            for b in reader {
                let b = b.with_context(|| format!("reading {}", p.display()))?;
                rows += b.num_rows();
                pending.push(b);
                while rows >= ROW_GROUP_ROWS {
                    let all = concat_batches(schema, &pending)?;
                    emit(&mut w, all.slice(0, ROW_GROUP_ROWS))?;
                    pending = vec![all.slice(ROW_GROUP_ROWS, rows - ROW_GROUP_ROWS)];
                    rows -= ROW_GROUP_ROWS;
                }
            }
        }
        if rows > 0 {
            emit(&mut w, concat_batches(schema, &pending)?)?;
        }
        w.into_inner()?.sync_all()?;
        Ok(())
    };
    replace_atomically(out, Temporary::Partial, write, |e| {
        anyhow::Error::new(e).context(format!("renaming into {}", out.display()))
    })
    .with_context(|| format!("writing {}", out.display()))
}

/// A whole small table of `columns` from its CSV text rows into the Parquet file `out`, written
/// atomically (the tables that are not streamed chunk by chunk: `branches`, `folds`).
pub fn write_table<R: AsRef<[S]>, S: AsRef<str>>(
    out: &Path,
    columns: &[&str],
    rows: &[R],
    meta: &FileMeta,
) -> Result<()> {
    let schema = schema(columns)?;
    let mut enc = Encoder::new(schema.clone());
    for r in rows {
        enc.push(r.as_ref())?;
    }
    let batch = enc.take()?;
    let write = |tmp: &Path| -> Result<()> {
        let f = File::create(tmp).with_context(|| format!("creating {}", tmp.display()))?;
        let mut w = ArrowWriter::try_new(f, schema.clone(), Some(properties(Some(meta.pairs(&table_of(out))))?))?;
        w.write(&batch)?;
        w.into_inner()?.sync_all()?;
        Ok(())
    };
    replace_atomically(out, Temporary::Partial, write, |e| {
        anyhow::Error::new(e).context(format!("renaming into {}", out.display()))
    })
    .with_context(|| format!("writing {}", out.display()))
}

/// `batch` with its dictionary columns rebuilt from their values (so that how the rows were
/// batched before cannot show in the file).
fn normalized(batch: &RecordBatch, schema: &SchemaRef) -> Result<RecordBatch> {
    let columns = batch
        .columns()
        .iter()
        .map(|c| match c.data_type() {
            t @ DataType::Dictionary(..) => Ok(cast(&cast(c, &DataType::Utf8)?, t)?),
            _ => Ok(c.clone()),
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(RecordBatch::try_new(schema.clone(), columns)?)
}

/// The table in the Parquet file `path` as the CSV text its CSV twin holds: the header, then
/// every row, each value written as the CSV writer writes it (nulls as empty fields).
pub fn csv_text(path: &Path) -> Result<Vec<u8>> {
    let reader = batches(path)?;
    let schema = reader.schema();
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(schema.fields().iter().map(|f| f.name()))?;
    let mut row: Vec<String> = vec![String::new(); schema.fields().len()];
    for b in reader {
        let b = b.with_context(|| format!("reading {}", path.display()))?;
        let columns = b
            .columns()
            .iter()
            .map(|c| match c.data_type() {
                DataType::Dictionary(..) => Ok(cast(c, &DataType::Utf8)?),
                _ => Ok(c.clone()),
            })
            .collect::<Result<Vec<ArrayRef>>>()?;
        for i in 0..b.num_rows() {
            for (field, c) in row.iter_mut().zip(&columns) {
                field.clear();
                if c.is_null(i) {
                    continue;
                }
                *field = match c.data_type() {
                    DataType::Int64 => c.as_primitive::<Int64Type>().value(i).to_string(),
                    DataType::Float64 => num(c.as_primitive::<Float64Type>().value(i)),
                    DataType::Boolean => c.as_boolean().value(i).to_string(),
                    DataType::Utf8 => c.as_string::<i32>().value(i).to_string(),
                    t => bail!("{}: a column of type {t}, not one sweep-gpu writes", path.display()),
                };
            }
            w.write_record(&row)?;
        }
    }
    w.into_inner().map_err(|e| anyhow!("{}", e.error()))
}
