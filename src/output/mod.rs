//! The output layer: atomic files, CSV and comparison rows, SVG plots (cargo feature
//! `svg`), the closed loop's files (and a spin-up's), the HTML report of a study and the page and
//! figure of a design, and the look they share.

pub mod closed_loop;
pub mod design;
pub(crate) mod figures;
pub mod files;
pub mod html;
mod number;
pub mod plot;
pub mod spin_up;
pub mod study;
pub mod style;
mod view;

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
    /// CSV text could not be formed.
    #[error("CSV: {0}")]
    Csv(#[from] csv::Error),
}
