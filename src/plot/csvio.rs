//! Reading a table by column name, with errors that name the file, the column and the line:
//! a CSV file, or for a streamed table whose CSV file is absent its Parquet twin, read as the
//! same CSV text ([`crate::columnar::csv_text`]), so every figure family reads either format.

use std::path::{Path, PathBuf};

use super::error::PlotError;

/// A CSV file read whole: header and records, each record with its line number.
pub(crate) struct Table {
    pub file: PathBuf,
    header: Vec<String>,
    pub rows: Vec<(u64, csv::StringRecord)>,
}

/// Index of a column in a [`Table`], obtained with [`Table::col`].
#[derive(Clone, Copy)]
pub(crate) struct Col {
    idx: usize,
}

/// The file that holds the table `path` names: `path` itself when it is a file, else the
/// Parquet twin of a streamed table's CSV file (`points.csv` → `points.parquet`) when that is.
pub fn table_file(path: &Path) -> Option<PathBuf> {
    if path.is_file() {
        return Some(path.to_path_buf());
    }
    let name = path.file_name()?.to_str()?;
    let twin = path.with_file_name(crate::format::parquet_twin(name)?);
    twin.is_file().then_some(twin)
}

/// A CSV reader of the table `path` names ([`table_file`]).
pub fn open_table(path: &Path) -> Result<(PathBuf, csv::Reader<Box<dyn std::io::Read>>), PlotError> {
    let file = table_file(path).ok_or_else(|| PlotError::MissingFile { file: path.to_path_buf() })?;
    let source: Box<dyn std::io::Read> = if file.extension().is_some_and(|e| e == "parquet") {
        let text = crate::columnar::csv_text(&file)
            .map_err(|e| PlotError::Parquet { file: file.clone(), message: format!("{e:#}") })?;
        Box::new(std::io::Cursor::new(text))
    } else {
        Box::new(std::fs::File::open(&file).map_err(|e| PlotError::Io { file: file.clone(), source: e })?)
    };
    let rdr = csv::ReaderBuilder::new().has_headers(true).trim(csv::Trim::All).flexible(false).from_reader(source);
    Ok((file, rdr))
}

impl Table {
    /// The table `path` names ([`table_file`]).
    pub fn read(path: &Path) -> Result<Table, PlotError> {
        let (file, mut rdr) = open_table(path)?;
        let path = file.as_path();
        let header: Vec<String> = rdr
            .headers()
            .map_err(|e| csv_err(path, e))?
            .iter()
            .map(|s| s.trim_start_matches('\u{feff}').to_string())
            .collect();
        let mut rows = Vec::new();
        for rec in rdr.records() {
            let rec = rec.map_err(|e| csv_err(path, e))?;
            let line = rec.position().map(|p| p.line()).unwrap_or(0);
            // Skip completely empty lines.
            if rec.iter().all(|f| f.is_empty()) {
                continue;
            }
            rows.push((line, rec));
        }
        Ok(Table { file, header, rows })
    }

    /// The column names, in order.
    pub fn header(&self) -> &[String] {
        &self.header
    }

    /// The column called `name`, or a `MissingColumn` error.
    pub fn col(&self, name: &str) -> Result<Col, PlotError> {
        self.header.iter().position(|h| h == name).map(|idx| Col { idx }).ok_or_else(|| PlotError::MissingColumn {
            file: self.file.clone(),
            column: name.to_string(),
            header: self.header.join(","),
        })
    }

    /// The column called `name` if the header has it.
    pub fn opt_col(&self, name: &str) -> Option<Col> {
        self.header.iter().position(|h| h == name).map(|idx| Col { idx })
    }

    fn name(&self, c: Col) -> &str {
        &self.header[c.idx]
    }

    pub fn str<'a>(&self, rec: &'a csv::StringRecord, c: Col) -> &'a str {
        rec.get(c.idx).unwrap_or("")
    }

    fn bad(&self, line: u64, c: Col, value: &str, expected: &'static str) -> PlotError {
        PlotError::BadValue {
            file: self.file.clone(),
            line,
            column: self.name(c).to_string(),
            value: crate::error::elide(value, crate::error::MAX_VALUE_CHARS),
            expected,
        }
    }

    /// A required finite number.
    pub fn f64(&self, line: u64, rec: &csv::StringRecord, c: Col) -> Result<f64, PlotError> {
        let s = self.str(rec, c);
        match s.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(self.bad(line, c, s, "a finite number")),
        }
    }

    /// An optional number: empty, `nan`, `inf` give `None`; other text is an error.
    pub fn opt_f64(&self, line: u64, rec: &csv::StringRecord, c: Col) -> Result<Option<f64>, PlotError> {
        let s = self.str(rec, c);
        if s.is_empty() {
            return Ok(None);
        }
        match s.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(Some(v)),
            Ok(_) => Ok(None),
            Err(_) => Err(self.bad(line, c, s, "a number or empty")),
        }
    }

    /// A boolean (`true`/`false`, `1`/`0`; empty counts as false).
    pub fn bool(&self, line: u64, rec: &csv::StringRecord, c: Col) -> Result<bool, PlotError> {
        let s = self.str(rec, c);
        match s.to_ascii_lowercase().as_str() {
            "true" | "1" => Ok(true),
            "false" | "0" | "" => Ok(false),
            _ => Err(self.bad(line, c, s, "true or false")),
        }
    }

    /// One of a fixed set of words (case-insensitive); returned lower-cased.
    pub fn word(
        &self,
        line: u64,
        rec: &csv::StringRecord,
        c: Col,
        allowed: &[&str],
        expected: &'static str,
    ) -> Result<String, PlotError> {
        let s = self.str(rec, c);
        let l = s.to_ascii_lowercase();
        if allowed.iter().any(|a| a.eq_ignore_ascii_case(&l)) {
            Ok(l)
        } else {
            Err(self.bad(line, c, s, expected))
        }
    }

    /// A name that may become part of a file name (a law): 1 to 64 ASCII letters, digits, `_`
    /// or `-`; returned lower-cased. Anything else (a path, `..`) is an error.
    pub fn file_word(&self, line: u64, rec: &csv::StringRecord, c: Col) -> Result<String, PlotError> {
        let s = self.str(rec, c);
        let ok =
            (1..=64).contains(&s.len()) && s.chars().all(|ch| ch.is_ascii_alphanumeric() || ch == '_' || ch == '-');
        if ok {
            Ok(s.to_ascii_lowercase())
        } else {
            Err(self.bad(line, c, s, "a name of 1 to 64 letters, digits, `_` or `-`"))
        }
    }

    /// A non-empty free word (e.g. a point id).
    pub fn nonempty(&self, line: u64, rec: &csv::StringRecord, c: Col) -> Result<String, PlotError> {
        let s = self.str(rec, c);
        if s.is_empty() {
            Err(self.bad(line, c, s, "a non-empty value"))
        } else {
            Ok(s.to_string())
        }
    }
}

fn csv_err(path: &Path, e: csv::Error) -> PlotError {
    let line = e.position().map(|p| p.line()).unwrap_or(0);
    PlotError::Csv { file: path.to_path_buf(), line, source: e }
}
