//! A scenario's error, naming the key, and the checks many sections share; its echoes of the
//! input are bounded.

use std::fmt;

/// A scenario that failed to load: the key (dotted path) and what is wrong with it.
#[derive(Clone, Debug, PartialEq)]
pub struct ScenarioError {
    pub key: String,
    pub message: String,
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.key.is_empty() {
            write!(f, "scenario: {}", self.message)
        } else {
            write!(f, "scenario key `{}`: {}", self.key, self.message)
        }
    }
}

impl std::error::Error for ScenarioError {}

pub(crate) fn err(key: impl Into<String>, message: impl Into<String>) -> ScenarioError {
    ScenarioError {
        key: bounded(key.into(), MAX_KEY_ECHO),
        message: bounded(message.into(), MAX_MESSAGE_ECHO),
    }
}

/// The most of a key, of a message and of a line of the file an error repeats (bytes): a
/// file of one 10 MB line, or of nested arrays 100 000 deep, gets an error of a few lines.
pub(crate) const MAX_KEY_ECHO: usize = 200;
pub(crate) const MAX_MESSAGE_ECHO: usize = 600;
pub(crate) const MAX_LINE_ECHO: usize = 80;

/// `s` cut to at most `max` bytes (on a character boundary), saying how much was left out.
pub(crate) fn bounded(s: String, max: usize) -> String {
    if s.len() <= max {
        return s;
    }
    let mut end = max;
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    format!("{}... ({} more bytes)", &s[..end], s.len() - end)
}

pub(crate) fn positive(key: &str, v: f64) -> Result<(), ScenarioError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(err(key, format!("must be finite and positive, got {v}")))
    }
}

pub(crate) fn non_negative(key: &str, v: f64) -> Result<(), ScenarioError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(err(
            key,
            format!("must be finite and non-negative, got {v}"),
        ))
    }
}
