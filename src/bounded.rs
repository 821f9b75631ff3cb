//! Bounded reads of the text files a user can hand the tool (specs, fit files, manifests, run
//! plans): a file too large to be one, or one that never ends, is refused before it is held in
//! memory. A leaf: it imports nothing of the crate, so every layer may read through it.

/// Bytes of a mebibyte, for the messages.
const MIB: f64 = (1u64 << 20) as f64;

/// Most bytes of a spec or fit file read (a spec is kilobytes; lists of ten thousand values
/// fit many times over).
pub const MAX_SPEC_BYTES: u64 = 4 << 20;
/// Most bytes of a `manifest.json` or `run.json` read.
pub const MAX_MANIFEST_BYTES: u64 = 64 << 20;

/// The text of the file at `path`, read only up to `max_bytes`: a larger file, or one that
/// never ends (`/dev/zero`, a FIFO), is an error saying so before more is held in memory; text
/// that is not UTF-8 is an error too.
pub fn read_text_bounded(path: &std::path::Path, max_bytes: u64) -> std::io::Result<String> {
    use std::io::Read;
    let too_big = || {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("is larger than {:.2} MiB, the most read from such a file", max_bytes as f64 / MIB),
        )
    };
    let file = std::fs::File::open(path)?;
    if file.metadata().is_ok_and(|m| m.is_file() && m.len() > max_bytes) {
        return Err(too_big());
    }
    let mut bytes = Vec::new();
    file.take(max_bytes + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > max_bytes {
        return Err(too_big());
    }
    String::from_utf8(bytes).map_err(|_| std::io::Error::new(std::io::ErrorKind::InvalidData, "is not UTF-8 text"))
}
