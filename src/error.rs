//! Input errors: every rejected value names its key, the value and what is allowed. The bottom
//! of the stack: it imports nothing of the crate (how an error is told to a user, and whether it
//! is the input's fault, is [`crate::exit`]'s, at the top).

use std::fmt;

/// A parameter or spec value that is not allowed. The binary exits with code 2 on it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct InputError {
    /// The key or parameter name, e.g. `rotor.mass_kg`.
    pub key: String,
    /// The offending value as the user wrote it (or as it was computed).
    pub value: String,
    /// What would have been accepted.
    pub allowed: String,
}

impl fmt::Display for InputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "invalid `{}` = {}: {}", self.key, self.value, self.allowed)
    }
}

impl InputError {
    /// An error for `key`; a value longer than [`MAX_VALUE_CHARS`] is elided in the middle.
    pub fn new(key: impl Into<String>, value: impl fmt::Display, allowed: impl Into<String>) -> Self {
        Self { key: key.into(), value: elide(&value.to_string(), MAX_VALUE_CHARS), allowed: allowed.into() }
    }
}

/// Longest value text an error message repeats in full.
pub const MAX_VALUE_CHARS: usize = 120;

/// `text` if it has at most `max` characters, else its start and end around `… (N characters) …`.
pub fn elide(text: &str, max: usize) -> String {
    let n = text.chars().count();
    if n <= max {
        return text.to_string();
    }
    let head: String = text.chars().take(max * 2 / 3).collect();
    let tail: String = text.chars().skip(n - max / 4).collect();
    format!("{head} … ({n} characters) … {tail}")
}

/// `value` as a message shows it: the shorter of its decimal and exponent forms (`1e300`, not
/// 301 digits; `1e-6`, `22.02`).
pub fn shown(value: f64) -> String {
    let (plain, exp) = (format!("{value}"), format!("{value:e}"));
    if exp.len() < plain.len() {
        exp
    } else {
        plain
    }
}

/// Checks that `value` is finite and strictly positive.
pub fn positive(key: &str, value: f64) -> Result<(), InputError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(InputError::new(key, shown(value), "must be a finite number > 0"))
    }
}

/// Checks that `value` is finite and not negative.
pub fn non_negative(key: &str, value: f64) -> Result<(), InputError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(InputError::new(key, shown(value), "must be a finite number >= 0"))
    }
}

/// Checks that `value` is finite.
pub fn finite(key: &str, value: f64) -> Result<(), InputError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(InputError::new(key, shown(value), "must be a finite number"))
    }
}
