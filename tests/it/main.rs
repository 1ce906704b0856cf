//! freerotor's integration tests, one binary: a module per feature or reference.

mod chain;
mod closed_loop;
mod closed_loop_speed;
mod common;
mod config_errors;
mod config_one_pass;
mod config_systems;
mod fixed_rotor;
mod free_rotor;
mod lateral_paths;
mod launch_files;
mod layers;
mod linear_twin;
mod mechanics;
mod paper_tables34;
mod recorded_outputs;
#[cfg(feature = "ros2")]
mod ros;
mod semilinear_paper;
mod study_report;
mod study_tracking;
