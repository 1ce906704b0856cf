//! `freerotor ros`: the plant as a ROS 2 node; the command line of its settings
//! ([`freerotor::ros::RosOptions`]).

use crate::common::{check_system, plant_formulation};
use anyhow::{bail, Result};
use clap::{Args, ValueEnum};
use freerotor::config::control::load_with_control;
use freerotor::control::closed_loop::LoopOptions;
use freerotor::model::system::{Equations, Formulation};
use freerotor::ros::{plan, plant_channels, LimitAction, Mode, RosOptions, StampClock, StateQos};
use std::path::PathBuf;

/// Runs a free-rotor configuration as a ROS 2 node: state out, commands in.
///
/// Publishes per body sensor_msgs/Imu (<body>/imu) and nav_msgs/Odometry (<body>/odom),
/// sensor_msgs/JointState with the relative coordinates of connected bodies (joint_states)
/// and with the generalized state (state), rosgraph_msgs/Clock (/clock) and
/// diagnostic_msgs/DiagnosticArray (/diagnostics). With --external, takes the attitude
/// controller's wrench (geometry_msgs/WrenchStamped on cmd/wrench) and each damper's
/// actuator forces (std_msgs/Float64MultiArray on cmd/<damper>) from outside, in place of
/// the built-in controllers. Honours ROS_DOMAIN_ID, ROS_LOCALHOST_ONLY=1 and
/// ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST. Writes trajectory.csv and summary.json into
/// --out. See docs/ros2.md and launch_free/README.md.
#[derive(Args)]
#[command(after_help = "Examples:\n  \
freerotor ros config/closed_loop_case2.toml --check          the plan: topics, QoS, controllers\n  \
freerotor ros config/closed_loop_case2.toml --external all & freerotor-controller config/closed_loop_case2.toml\n  \
freerotor ros config/twin_case2.toml --mode realtime --rate 500 --duration inf\n\n\
DDS discovery uses UDP multicast: on shared machines run inside an isolated network namespace.")]
pub struct RosArgs {
    /// Configuration file (TOML) with [[body]] tables, optionally [control]
    config: PathBuf,
    /// Plant equations: nonlinear, semi-linear (frame-invariant) or semi-linear-paper (the
    /// paper's eqs. 16-24, derived in general)
    #[arg(long, value_enum, default_value_t = Equations::Formulation(Formulation::Nonlinear))]
    model: Equations,
    /// Lockstep (deterministic, waits for each period's commands) or real time (wall clock).
    #[arg(long, value_enum, default_value = "lockstep")]
    mode: ModeArg,
    /// Control rate, Hz: one state publication and one command per period
    /// [default: the fastest controller of the configuration, else 1000]
    #[arg(long)]
    rate: Option<f64>,
    /// Simulated time, s; `inf` runs until stopped [default: the configuration's duration]
    #[arg(long)]
    duration: Option<f64>,
    /// Node name.
    #[arg(long, default_value_t = RosOptions::default().node_name)]
    node_name: String,
    /// Namespace of the node's relative topics.
    #[arg(long, default_value_t = RosOptions::default().namespace)]
    namespace: String,
    /// Topic remapping FROM:=TO (repeatable), e.g. `--remap joint_states:=/sc/joints`.
    #[arg(long = "remap", value_name = "FROM:=TO")]
    remaps: Vec<String>,
    /// Switch a built-in controller off and take its commands over ROS 2: `attitude`, a
    /// damper's name, or `all` (repeatable).
    #[arg(long = "external", value_name = "CONTROLLER")]
    external: Vec<String>,
    /// QoS of the published state topics (the generalized `state` topic used by lockstep
    /// controllers stays reliable).
    #[arg(long, value_enum, default_value = "reliable")]
    state_qos: StateQosArg,
    /// Real time: a held external command older than this is zeroed (watchdog), s.
    #[arg(long, default_value_t = RosOptions::default().stale_after_s)]
    stale_after: f64,
    /// Reject command stamps older than this, s.
    #[arg(long, default_value_t = RosOptions::default().max_stamp_age_s)]
    max_stamp_age: f64,
    /// Reject command stamps ahead of the plant's clock by more than this, s.
    #[arg(long, default_value_t = RosOptions::default().max_stamp_lead_s)]
    max_stamp_lead: f64,
    /// Clock the command stamps are compared with.
    #[arg(long, value_enum, default_value = "sim")]
    stamp_clock: StampClockArg,
    /// Real time: stamp the published messages' headers with the simulated time (as /clock)
    /// or with the system clock (give controllers that stamp their commands with it
    /// --stamp-clock system); lockstep stamps simulated time.
    #[arg(long, value_enum, default_value = "sim")]
    header_stamps: StampClockArg,
    /// Commands outside their input's limits (the configuration's `max_torque_n_m`,
    /// actuator `min_n` / `max_n`, else ±--command-bound): clamped to them or refused; both
    /// counted in summary.json and /diagnostics.
    #[arg(long, value_enum, default_value = "clamp")]
    out_of_limits: LimitActionArg,
    /// Bound of every command component the configuration does not limit (the carrier's
    /// force, a torque or actuator side without a limit), N or N m.
    #[arg(long, default_value_t = RosOptions::default().command_bound)]
    command_bound: f64,
    /// Seconds to wait for the external controllers to be discovered, and (lockstep) for each
    /// period's commands.
    #[arg(long, default_value_t = RosOptions::default().timeout_s)]
    timeout: f64,
    /// Real time: run the stepping thread under SCHED_FIFO at this priority (1-99; needs
    /// CAP_SYS_NICE or `ulimit -r`), with memory locked when allowed; the DDS threads keep the
    /// normal policy.
    #[arg(long, value_name = "1-99")]
    rt_priority: Option<i32>,
    /// Real time: wait for each period by spinning instead of sleeping. Burns a core, and
    /// avoids the wake-up latency of an idle CPU (milliseconds, now and then, on virtual
    /// machines); use it without SCHED_FIFO (the kernel throttles a spinning real-time thread).
    /// summary.json counts the missed periods, and apart those the plant's own work (timed in
    /// the stepping thread's CPU time) does not explain.
    #[arg(long)]
    busy_wait: bool,
    /// Folder for the trajectory (CSV) and the run summary (JSON).
    #[arg(long, default_value = "out/ros")]
    out: PathBuf,
    /// Print the plan (topics, QoS, controllers) as JSON and exit without starting DDS.
    #[arg(long)]
    check: bool,
}

/// [`Mode`] on the command line.
#[derive(Clone, Copy, ValueEnum)]
enum ModeArg {
    /// One control period only once the commands for it have arrived; `/clock` published.
    Lockstep,
    /// Paced by the wall clock, holding the last command; a watchdog zeroes stale commands.
    Realtime,
}

/// [`StateQos`] on the command line.
#[derive(Clone, Copy, ValueEnum)]
enum StateQosArg {
    /// Reliable, volatile, keep last 10 (ROS 2 default).
    Reliable,
    /// ROS 2 sensor-data QoS: best effort, volatile, keep last 5.
    SensorData,
}

/// [`LimitAction`] on the command line.
#[derive(Clone, Copy, ValueEnum)]
enum LimitActionArg {
    /// Clamped to the limits, then held.
    Clamp,
    /// Refused, never held.
    Refuse,
}

/// [`StampClock`] on the command line.
#[derive(Clone, Copy, ValueEnum)]
enum StampClockArg {
    /// The plant's simulated time (what it publishes on `/clock`; `use_sim_time` nodes).
    Sim,
    /// The system (wall) clock, nanoseconds since the Unix epoch.
    System,
}

impl RosArgs {
    /// The library's settings of the node.
    fn options(&self) -> RosOptions {
        RosOptions {
            mode: match self.mode {
                ModeArg::Lockstep => Mode::Lockstep,
                ModeArg::Realtime => Mode::Realtime,
            },
            rate_hz: self.rate,
            duration_s: self.duration,
            node_name: self.node_name.clone(),
            namespace: self.namespace.clone(),
            remaps: self.remaps.clone(),
            external: self.external.clone(),
            state_qos: match self.state_qos {
                StateQosArg::Reliable => StateQos::Reliable,
                StateQosArg::SensorData => StateQos::SensorData,
            },
            stale_after_s: self.stale_after,
            max_stamp_age_s: self.max_stamp_age,
            max_stamp_lead_s: self.max_stamp_lead,
            stamp_clock: match self.stamp_clock {
                StampClockArg::Sim => StampClock::Sim,
                StampClockArg::System => StampClock::System,
            },
            out_of_limits: match self.out_of_limits {
                LimitActionArg::Clamp => LimitAction::Clamp,
                LimitActionArg::Refuse => LimitAction::Refuse,
            },
            header_stamps: match self.header_stamps {
                StampClockArg::Sim => StampClock::Sim,
                StampClockArg::System => StampClock::System,
            },
            command_bound: self.command_bound,
            timeout_s: self.timeout,
            rt_priority: self.rt_priority,
            busy_wait: self.busy_wait,
            out: self.out.clone(),
        }
    }
}

/// Runs (or, with `--check`, plans) the plant node.
pub fn run(a: RosArgs) -> Result<i32> {
    let form = plant_formulation(a.model, "the ROS 2 plant")?;
    let options = a.options();
    let config = &a.config;
    let (cfg, spec) = load_with_control(config)?;
    let Some(sys) = cfg.system.clone() else {
        bail!(
            "{}: the ROS 2 plant needs a system of [[body]] tables (a free rotor); \
             [fixed_rotor] files are not supported",
            config.display()
        );
    };
    check_system(a.model, &sys)?;
    let spec = spec.filter(|s| s.enabled);
    let p = plan(&sys, spec.as_ref(), cfg.sim.duration_s, &options)?;
    let (mut channels, mut external) = plant_channels(spec.as_ref(), &p)?;
    // a [spin_up] section: its torque an input of the plant's loop after the controllers (so
    // that their noise streams are those of `simulate`), stepped by the plant itself
    if let Some(s) = &cfg.spin_up {
        channels.push(freerotor::control::spin_up::channel(s, &sys)?);
        external.push(false);
    }
    if a.check {
        let mut v = serde_json::to_value(&p)?;
        v["config"] = serde_json::json!(config.display().to_string());
        v["model"] = serde_json::json!(a.model.name());
        v["channels"] = channels
            .iter()
            .zip(&external)
            .map(|(c, e)| {
                serde_json::json!({
                    "name": c.controller.name(),
                    "rate_hz": c.controller.rate_hz(),
                    "external": e,
                })
            })
            .collect();
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(0);
    }
    let y0 = cfg
        .initial_state
        .clone()
        .unwrap_or_else(|| vec![0.0; sys.state_len()]);
    let opts = LoopOptions {
        duration_s: p.duration_s,
        // a plant serves for as long as it is asked to: no evaluation budget
        max_rhs_evaluations: u64::MAX,
        ..cfg.loop_options(form)
    };
    node(&sys, &y0, &mut channels, &external, &p, &opts, &options)?;
    Ok(0)
}

#[cfg(feature = "ros2")]
fn node(
    sys: &freerotor::model::system::System,
    y0: &[f64],
    channels: &mut [freerotor::control::closed_loop::Channel],
    external: &[bool],
    p: &freerotor::ros::Plan,
    opts: &LoopOptions,
    options: &RosOptions,
) -> Result<()> {
    eprintln!(
        "freerotor ros: node {}{} ({} mode, {} Hz, domain {}{}); external: {}",
        if p.namespace == "/" {
            "/"
        } else {
            &p.namespace
        },
        p.node_name,
        format!("{:?}", p.mode).to_lowercase(),
        p.rate_hz,
        p.domain_id,
        if p.localhost_only {
            ", localhost only"
        } else {
            ""
        },
        if p.external.is_empty() {
            "none".to_string()
        } else {
            p.external.join(", ")
        }
    );
    let s = freerotor::ros::node::run_plant(
        sys,
        y0,
        channels,
        external,
        p,
        opts,
        options.state_qos,
        std::time::Duration::from_secs_f64(options.timeout_s),
        options.rt_priority,
        &options.out,
    )
    .map_err(|e| anyhow::anyhow!("ROS 2 plant: {e}"))?;
    println!("{}", serde_json::to_string_pretty(&s)?);
    eprintln!("wrote {}", options.out.display());
    Ok(())
}

#[cfg(not(feature = "ros2"))]
fn node(
    _sys: &freerotor::model::system::System,
    _y0: &[f64],
    _channels: &mut [freerotor::control::closed_loop::Channel],
    _external: &[bool],
    _p: &freerotor::ros::Plan,
    _opts: &LoopOptions,
    _options: &RosOptions,
) -> Result<()> {
    bail!("this freerotor was built without the `ros2` feature: rebuild with `cargo build --release` (the feature is on by default); `--check` works without it")
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cmd {
        #[command(flatten)]
        ros: RosArgs,
    }

    #[test]
    fn the_command_line_defaults_are_the_librarys() {
        let c = Cmd::try_parse_from(["ros", "x.toml"]).unwrap();
        assert_eq!(c.ros.options(), RosOptions::default());
        let c = Cmd::try_parse_from([
            "ros",
            "x.toml",
            "--mode",
            "realtime",
            "--state-qos",
            "sensor-data",
            "--stamp-clock",
            "system",
        ])
        .unwrap();
        let o = c.ros.options();
        assert_eq!(
            (o.mode, o.state_qos, o.stamp_clock),
            (Mode::Realtime, StateQos::SensorData, StampClock::System)
        );
    }
}
