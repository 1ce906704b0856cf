//! The errors of reading an input file (a configuration, a study or a design file): the file
//! cannot be read, its TOML does not parse, a value is out of range or a key is missing. Each
//! names the file, and the line and key where there is one.
//!
//! They depend on nothing of the crate, so this module sits in the bottom layer: the study
//! layer's errors wrap them ([`crate::study::StudyError::Config`]) although the readers of the
//! files are in the config layer above it.

use thiserror::Error;

/// Configuration errors.
#[derive(Debug, Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read `{path}`: {source}")]
    Io {
        /// File path.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// TOML syntax, unknown or missing key, wrong type.
    #[error("{path}: {message}")]
    Parse {
        /// File path.
        path: String,
        /// The parser's message (names the key and the line).
        message: String,
    },
    /// A value out of its allowed range.
    #[error("{0}")]
    Invalid(Box<Invalid>),
    /// A required key is absent (reported by validation, for keys optional in the raw form).
    #[error("{path}: missing key `{key}` ({hint})")]
    Missing {
        /// File path.
        path: String,
        /// Dotted key path.
        key: String,
        /// What to write.
        hint: String,
    },
}

/// Details of a value out of range: `path:line: key `key` = value: reason (allowed: …)`, without
/// the ` = value` when the value is not shown (a study file's entries, whose values are tables or
/// lists).
#[derive(Debug)]
pub struct Invalid {
    /// File path.
    pub path: String,
    /// Line number, 1-based.
    pub line: usize,
    /// Dotted key path.
    pub key: String,
    /// The value as written, when the message shows it.
    pub value: Option<String>,
    /// What is wrong.
    pub reason: String,
    /// The allowed range.
    pub allowed: String,
}

impl std::fmt::Display for Invalid {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{}: key `{}`", self.path, self.line, self.key)?;
        if let Some(v) = &self.value {
            write!(f, " = {v}")?;
        }
        write!(f, ": {} (allowed: {})", self.reason, self.allowed)
    }
}
