//! The output layer: atomic files, CSV and comparison rows, SVG plots, the closed loop's files and
//! the HTML report.

pub mod closed_loop;
pub mod files;
pub mod html;
pub mod plot;
pub mod study;

use thiserror::Error;

/// Failures of the output layer.
#[derive(Debug, Error)]
pub enum OutputError {
    /// A file could not be written.
    #[error("cannot write `{path}`: {source}")]
    Io {
        /// File path.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
}
