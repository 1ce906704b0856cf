//! freerotor's integration tests, one binary: a module per feature or reference they check.
//!
//! Modules named `paper_*` check the paper (Genta, Delprete & Busa): its tables, figures and
//! equations; the others check one feature each. `common` holds the reference models and
//! helpers the modules share.

mod active_damper;
mod campbell_fast_paths;
mod chain_config;
mod closed_loop;
mod closed_loop_analysis;
mod closed_loop_fast_paths;
mod common;
mod config_errors;
mod config_one_pass;
mod control_config;
mod fixed_rotor;
mod free_rotor_invariants;
mod launch_files;
mod layers;
mod mode_tracking;
mod paper_eqs16_24;
mod paper_figures4_9;
mod paper_table1;
mod paper_table2_configs;
mod paper_tables3_4;
mod recorded_outputs;
mod rigid_body_mechanics;
#[cfg(feature = "ros2")]
mod ros_plant;
mod study_analysis;
mod study_errors;
mod study_report;
mod system_config;
mod twin_linearization;
