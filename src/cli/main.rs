//! The `freerotor` command line: parses, dispatches to one module per command, prints the
//! error chain (a budget's refusal with the option that raises its limit). Exit status 0 on
//! success, 2 on an error, 3 when `report` finds a required margin failing.

use clap::{Parser, Subcommand};

/// mimalloc instead of the system's allocator: the large short-lived arrays of a long chain's
/// solve (the Krylov basis, the assembly's tiles) are reused instead of being returned to the
/// operating system and faulted in again (ARCHITECTURE.md, BENCHMARKS.md).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

mod closed_loop;
mod common;
mod design;
mod modes;
mod report;
mod reproduce;
mod ros;
mod shard;
mod simulate;
mod submit;

#[derive(Parser)]
#[command(
    name = "freerotor",
    version,
    about = "Attitude-vibration coupling of spinning spacecraft and rotors",
    long_about = "freerotor simulates and analyses rigid rotors joined by springs and dampers, fixed \
(on bearings) or free (spacecraft), in nonlinear, semi-linearized and linearized form, after \
Genta, Delprete & Busa, 'Some considerations on the basic assumptions in rotordynamics'.\n\n\
Units are SI throughout (m, kg, s, rad); speeds may be given in rpm where marked.",
    after_help = "Examples:\n  \
freerotor reproduce table1                 Table 1 of the paper, side by side\n  \
freerotor modes config/fixed_rotor.toml --speed 0 --speed 1000\n  \
freerotor simulate config/fixed_rotor.toml --model nonlinear --out out/fixed\n  \
freerotor reproduce fig2 --out out/fig2     Figure 2 as SVG + CSV\n  \
freerotor simulate config/closed_loop_case2.toml --compare-open-loop --out out/cl2   active damper: whirl open vs closed loop\n  \
freerotor report config/twin_case2_sweep.study.toml --out out/sweep   batch stability report\n  \
freerotor report submit config/twin_case2_sweep.study.toml --out /scratch/sweep --slurm --tasks 4   the same on a Slurm cluster\n  \
freerotor design config/design_case2.design.toml --out out/design2   design the loop from standstill\n  \
freerotor ros config/closed_loop_case2.toml --check    the plant as a ROS 2 node (dry run)"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    Modes(modes::ModesArgs),
    Design(design::DesignArgs),
    Ros(ros::RosArgs),
    Simulate(simulate::SimulateArgs),
    Report(report::ReportArgs),
    Reproduce(reproduce::ReproduceArgs),
}

fn main() {
    // like other Unix tools, end quietly when the reader of stdout goes away (`| head`)
    // instead of panicking on the broken pipe
    #[cfg(unix)]
    // SAFETY: restoring the default action of one signal before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let r = match Cli::parse().cmd {
        Cmd::Modes(a) => modes::run(a),
        Cmd::Design(a) => design::run(a),
        Cmd::Ros(a) => ros::run(a),
        Cmd::Simulate(a) => simulate::run(a),
        Cmd::Report(a) => report::run(a),
        Cmd::Reproduce(a) => reproduce::run(a),
    };
    match r {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            let mut chain = e.chain().map(common::message);
            let head = chain.next().unwrap_or_default();
            eprintln!("error: {head}");
            for c in chain {
                if !head.contains(&c) {
                    eprintln!("  caused by: {c}");
                }
            }
            std::process::exit(2);
        }
    }
}
