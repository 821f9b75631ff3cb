//! What a user is told of an error, the same for the binary and the Python package: its
//! one-line text, and whether it is the input's fault (exit code 2, Python `ValueError`) or the
//! run's (exit code 1, `RuntimeError`). It sits at the top of the stack because it names the
//! error types of the modules below it; [`crate::error`] stays at the bottom.

/// The error and its causes joined by `: `, each once: a cause whose text its parent's message
/// already ends with (a `SpecError` quoting its `InputError`, an I/O error quoted by its
/// context) is not repeated.
pub fn error_text(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let c = cause.to_string();
        if text.is_empty() {
            text = c;
        } else if !text.ends_with(&c) {
            text.push_str(": ");
            text.push_str(&c);
        }
    }
    text
}

/// Whether `e` is the input's fault (a bad spec value, spec file, run directory, shard set or
/// plot input): the binary exits with code 2 on it, and Python raises `ValueError` for it.
pub fn is_input_error(e: &anyhow::Error) -> bool {
    use std::io::ErrorKind::*;
    e.chain().any(|c| {
        // A path the user gave that cannot be used as given: missing, forbidden, of the wrong
        // kind (a link, a directory, a FIFO where a file goes). A full disk or a failing
        // device stays a run failure (exit 1).
        c.downcast_ref::<std::io::Error>().is_some_and(|io| {
            matches!(
                io.kind(),
                NotFound
                    | PermissionDenied
                    | AlreadyExists
                    | NotADirectory
                    | IsADirectory
                    | ReadOnlyFilesystem
                    | InvalidFilename
            ) || io.raw_os_error() == Some(libc::ELOOP)
        }) || c.is::<crate::error::InputError>()
            || c.is::<crate::spec::SpecError>()
            || c.is::<crate::shard::MergeError>()
            || c.is::<crate::rundir::RunDirError>()
            || c.downcast_ref::<crate::plot::PlotError>().is_some_and(crate::plot::PlotError::is_input_error)
    })
}
