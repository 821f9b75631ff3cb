//! The sweep spec (TOML): parse, validate with errors that name key, value and range, and
//! expand into the list of rotor instances to integrate. `sweeps/README.md` documents each key.
//!
//! From the bottom: [`types`] (what a spec holds), [`raw`] (the TOML, its keys and errors),
//! `validate` (the spec built from its table), `expand` (points and lanes) and `print` (the
//! resolved spec as TOML). Here: [`load`] and [`parse`].

mod expand;
mod print;
pub mod raw;
pub mod types;
mod validate;

pub use raw::{SpecError, NAMED_STARTS, RANGE_KEYS, SECTIONS};
pub use types::*;

use raw::Parser;
use std::path::Path;
use toml::Table;

/// Reads, parses and validates a spec file.
pub fn load(path: &Path) -> Result<Spec, SpecError> {
    let text = crate::bounded::read_text_bounded(path, crate::bounded::MAX_SPEC_BYTES)
        .map_err(|source| SpecError::Io { path: path.display().to_string(), source })?;
    parse(&text, &path.display().to_string())
}

/// Parses and validates spec text; `path` is used in messages only.
pub fn parse(text: &str, path: &str) -> Result<Spec, SpecError> {
    parse_with(text, path, true)
}

/// Parses and validates spec text that a program wrote from a table the user gave (the Python
/// package's dict): as [`parse`], but the errors name keys, never a line of text the user did
/// not write.
pub fn parse_generated(text: &str, path: &str) -> Result<Spec, SpecError> {
    parse_with(text, path, false)
}

fn parse_with(text: &str, path: &str, lines: bool) -> Result<Spec, SpecError> {
    let table: Table = text.parse().map_err(|e: toml::de::Error| raw::syntax_error(text, path, &e))?;
    Parser { text, path, lines }.spec(&table)
}
