//! The error type of the `plot` module: every message names the file, and the column and
//! line where one is at fault.

use std::path::PathBuf;

/// What can go wrong while reading a CSV file or drawing a figure.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// A CSV file that was asked for does not exist.
    #[error("{}: file not found", file.display())]
    MissingFile {
        /// The file.
        file: PathBuf,
    },
    /// A file could not be read, a directory created, or a figure renamed into place.
    #[error("{}: {source}", file.display())]
    Io {
        /// The file or directory.
        file: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// A Parquet file could not be read (a row of one is named as the line of its CSV twin:
    /// the header is line 1, the first row line 2).
    #[error("{}: {message}", file.display())]
    Parquet {
        /// The file.
        file: PathBuf,
        /// The cause.
        message: String,
    },
    /// The header lacks a column the figure needs.
    #[error("{}: missing column `{column}` (header has: {header})", file.display())]
    MissingColumn {
        /// The file.
        file: PathBuf,
        /// The column looked for.
        column: String,
        /// The header as found, comma-separated.
        header: String,
    },
    /// A value could not be parsed.
    #[error("{}: line {line}, column `{column}`: {value:?} is not {expected}", file.display())]
    BadValue {
        /// The file.
        file: PathBuf,
        /// 1-based line number in the file (the header is line 1).
        line: u64,
        /// The column.
        column: String,
        /// The text found.
        value: String,
        /// What was expected, e.g. "a number".
        expected: &'static str,
    },
    /// The CSV reader failed (e.g. a row with the wrong number of fields).
    #[error("{}: line {line}: {source}", file.display())]
    Csv {
        /// The file.
        file: PathBuf,
        /// 1-based line number, 0 when unknown.
        line: u64,
        /// The cause.
        #[source]
        source: csv::Error,
    },
    /// A figure option (`--fix`, `--facet`, `[output.figures]`) that the run's values do not
    /// allow.
    #[error(transparent)]
    Selection(#[from] crate::error::InputError),
    /// A table too large to draw within the memory budget (`plot` reads each table whole).
    #[error(
        "{}: drawing it needs about {} of memory ({} on disk, read whole), over the budget of {limit}",
        file.display(),
        crate::limits::bytes_text(*need_bytes),
        crate::limits::bytes_text(*file_bytes)
    )]
    TooLarge {
        /// The table.
        file: PathBuf,
        /// Its size on disk and the memory drawing it takes, bytes.
        file_bytes: u64,
        need_bytes: u64,
        /// The budget, as [`crate::limits::MemoryLimit`] shows it (with where it came from).
        limit: String,
    },
    /// plotters failed while drawing a figure.
    #[error("{}: drawing failed: {message}", file.display())]
    Draw {
        /// The figure being written.
        file: PathBuf,
        /// plotters' message.
        message: String,
    },
}

impl PlotError {
    /// Whether the error is the input's fault (a missing or malformed CSV file), as opposed
    /// to a failure to draw or write.
    pub fn is_input_error(&self) -> bool {
        matches!(
            self,
            PlotError::MissingFile { .. }
                | PlotError::MissingColumn { .. }
                | PlotError::BadValue { .. }
                | PlotError::Csv { .. }
                | PlotError::Parquet { .. }
                | PlotError::Selection(_)
                | PlotError::TooLarge { .. }
        )
    }
}
