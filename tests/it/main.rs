//! freerotor's integration tests, one binary: a module per feature or reference. The modules
//! that run the `freerotor` binary need the cargo feature `cli`.

mod chain;
#[cfg(feature = "cli")]
mod cli_outputs;
mod closed_loop;
mod closed_loop_speed;
mod common;
#[cfg(feature = "cli")]
mod config_errors;
mod config_systems;
mod fixed_rotor;
mod free_rotor;
mod lateral_paths;
#[cfg(feature = "cli")]
mod launch_files;
mod linear_twin;
mod mechanics;
mod paper_tables34;
#[cfg(all(feature = "cli", feature = "ros2"))]
mod ros;
mod semilinear_paper;
#[cfg(feature = "cli")]
mod study_report;
mod study_tracking;
