//! [`Error`], the crate's one error type, and [`Result`].
//!
//! Every fallible public function of the library returns its layer's own error (a
//! [`LinearError`] from the linear analysis, a [`ConfigError`] from reading a file, …), which
//! names what went wrong in that layer's terms. Each converts into [`Error`] with `?`, so a
//! program that uses several layers needs one error type:
//!
//! ```
//! use freerotor::prelude::*;
//!
//! fn main() -> freerotor::Result<()> {
//!     let cfg = freerotor::config::load("config/twin_case1.toml".as_ref())?; // ConfigError
//!     let sys = cfg.system.expect("a system of bodies");
//!     let set = modes(&sys, 1000.0)?; // LinearError
//!     assert!(!set.modes.is_empty());
//!     Ok(())
//! }
//! ```
//!
//! The message of an [`Error`] is that of the error it holds: `{}` prints the same text the
//! layer's error prints, and [`std::error::Error::source`] goes on to that error's cause.

use crate::analysis::linear::LinearError;
use crate::config::study::SweptPointError;
use crate::config::ConfigError;
use crate::control::ControlError;
use crate::model::builder::ModelError;
use crate::numerics::arnoldi::KrylovError;
use crate::numerics::budget::BudgetError;
use crate::numerics::integrate::IntegrateError;
use crate::output::OutputError;
use crate::reference::eqs16_24::Eqs16To24Error;
use crate::reference::runs::RunError;
use crate::reproduce::figures::FigureError;
use crate::ros::{Reject, RosError};
use crate::study::design::DesignError;
use crate::study::StudyError;

/// Any error of the library: one variant per layer's error type, with `From` conversions so
/// that `?` turns each into this one.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A system that cannot be built ([`crate::model::builder::SystemBuilder::build`]).
    #[error(transparent)]
    Model(#[from] ModelError),
    /// An integration that could not go on.
    #[error(transparent)]
    Integrate(#[from] IntegrateError),
    /// A piece of work refused by its [`crate::numerics::budget::Budget`].
    #[error(transparent)]
    Budget(#[from] BudgetError),
    /// The Krylov–Schur eigensolver failed.
    #[error(transparent)]
    Krylov(#[from] KrylovError),
    /// A linear model or an eigen-analysis failed.
    #[error(transparent)]
    Linear(#[from] LinearError),
    /// Eqs. (16)–(24) as printed asked of a system they do not describe.
    #[error(transparent)]
    Eqs16To24(#[from] Eqs16To24Error),
    /// A controller or the closed loop failed.
    #[error(transparent)]
    Control(#[from] ControlError),
    /// A study failed (its file, a point, its folder).
    #[error(transparent)]
    Study(#[from] StudyError),
    /// A damper design failed.
    #[error(transparent)]
    Design(#[from] DesignError),
    /// A configuration file could not be read or is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A study point whose swept values make its base configuration invalid.
    #[error(transparent)]
    SweptPoint(#[from] SweptPointError),
    /// An output could not be written.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// A model's run in time failed.
    #[error(transparent)]
    Run(#[from] RunError),
    /// A figure of the paper could not be run.
    #[error(transparent)]
    Figure(#[from] FigureError),
    /// The ROS 2 node failed.
    #[error(transparent)]
    Ros(#[from] RosError),
    /// An incoming ROS 2 command was rejected ([`crate::ros::check_wrench`],
    /// [`crate::ros::check_array`]).
    #[error("command rejected: {}", .0.name())]
    Rejected(Reject),
    /// File access.
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// A check's reason for refusing a value, from the functions that return it as text
    /// ([`crate::study::uncertainty::Distribution::check`],
    /// [`crate::config::sweep::set_at`], [`crate::control::Controller::hold`]).
    #[error("{0}")]
    Refused(String),
}

impl From<Reject> for Error {
    fn from(r: Reject) -> Self {
        Error::Rejected(r)
    }
}

impl From<String> for Error {
    fn from(reason: String) -> Self {
        Error::Refused(reason)
    }
}

/// `Result` with the crate's [`Error`] by default.
pub type Result<T, E = Error> = std::result::Result<T, E>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_error_prints_the_message_of_the_error_it_holds() {
        let e = LinearError::NoConvergence;
        let text = e.to_string();
        assert_eq!(Error::from(e).to_string(), text);
        let e: Error = String::from("the ends must be finite").into();
        assert_eq!(e.to_string(), "the ends must be finite");
        assert_eq!(
            Error::from(Reject::WrongLength).to_string(),
            "command rejected: wrong_length"
        );
    }
}
