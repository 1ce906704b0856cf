//! freerotor's integration tests, one binary: a module per feature or reference they check.
//!
//! Modules named `paper_*` check the paper (Genta, Delprete & Busa): its tables, figures and
//! equations; the others check one feature each. `common` holds the reference models and
//! helpers the modules share. The modules that run the `freerotor` binary need the cargo
//! feature `cli`. The ROS 2 plant's tests are the other test binary, `tests/ros/`: run on their
//! own, their DDS discovery and lockstep periods never share the two cores with the numerical
//! tests of this binary (which made discovery time out under load).

mod active_damper;
mod actuator_lag;
mod attitude_from_rest;
mod campbell_fast_paths;
mod chain_config;
#[cfg(feature = "cli")]
mod cli_outputs;
mod closed_loop;
mod closed_loop_analysis;
mod closed_loop_campbell;
mod closed_loop_fast_paths;
mod common;
#[cfg(feature = "cli")]
mod config_errors;
#[cfg(feature = "cli")]
mod config_one_pass;
mod control_config;
mod controller_ids;
mod damper_design;
mod design_constraints;
#[cfg(feature = "cli")]
mod design_report;
mod fixed_rotor;
mod free_rotor_invariants;
#[cfg(feature = "cli")]
mod input_fuzz;
#[cfg(feature = "cli")]
mod input_limits;
#[cfg(feature = "cli")]
mod launch_files;
mod layers;
mod library_use;
mod loop_sensitivity;
mod mode_tracking;
mod modes_of_interest;
mod paper_eqs16_24;
mod paper_figures4_9;
mod paper_table1;
mod paper_table2_configs;
mod paper_tables3_4;
#[cfg(feature = "cli")]
mod recorded_outputs;
mod report_browser;
mod report_margins;
mod rigid_body_mechanics;
mod sampled_blocks;
mod semi_linear_paper;
mod sensor_realism;
#[cfg(feature = "cli")]
mod slurm_array;
mod spin_up;
#[cfg(feature = "cli")]
mod spin_up_study;
mod study_analysis;
#[cfg(feature = "cli")]
mod study_errors;
mod study_folders;
#[cfg(feature = "cli")]
mod study_report;
mod system_config;
mod twin_linearization;
mod uncertainty_study;
