//! `freerotor-controller`: an external controller for the ROS 2 plant (`freerotor ros`), and a
//! template for your own.
//!
//! It runs freerotor's attitude controller and active dampers (the `[control]` section of the
//! same configuration file) out of process: it subscribes to the plant's generalized state
//! (`state`, `sensor_msgs/msg/JointState`), measures it with the same sensor model (noise and
//! delay, same seeds) and publishes the attitude torque as `geometry_msgs/msg/WrenchStamped`
//! on `cmd/wrench` (stamped with the state's stamp, frame `world`) and each damper's actuator
//! forces as `std_msgs/msg/Float64MultiArray` on `cmd/<damper>`. Start the plant with
//! `--external all` (or `--external attitude`, `--external <damper>`) so that these commands
//! take the place of its built-in controllers.
//!
//! To write your own controller, keep the loop of [`main`]: wait for discovery, take each
//! state once, compute, publish the commands with the state's stamp.

use anyhow::{bail, Context, Result};
use clap::Parser;
use freerotor::config::control::load_with_control;
use freerotor::control::closed_loop::{channels, fill_kinematics, Channel};
use freerotor::ros::client::{publish, reliable_qos, RosNode, Waker};
use freerotor::ros::{keys, msg, parse_remaps, resolve, ros_env};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// External attitude controller and active dampers for `freerotor ros`, over ROS 2.
///
/// Example (inside an isolated network namespace, see launch_free/README.md):
///   freerotor ros config/closed_loop_case2.toml --external all &
///   freerotor-controller config/closed_loop_case2.toml
#[derive(Parser)]
#[command(version, about, long_about = None, verbatim_doc_comment)]
struct Args {
    /// Configuration file with a `[control]` section (the plant's).
    config: PathBuf,
    /// Node name.
    #[arg(long, default_value = "freerotor_controller")]
    node_name: String,
    /// Namespace of the plant's topics.
    #[arg(long, default_value = "/")]
    namespace: String,
    /// Topic remapping FROM:=TO (repeatable), as given to the plant.
    #[arg(long = "remap", value_name = "FROM:=TO")]
    remaps: Vec<String>,
    /// Controllers to run: `attitude`, a damper's name, or `all` (repeatable).
    #[arg(long = "run", default_value = "all")]
    run: Vec<String>,
    /// Exit after this many seconds without a state message (once one has arrived).
    #[arg(long, default_value_t = 3.0)]
    idle_timeout: f64,
    /// Seconds to wait for the plant to be discovered.
    #[arg(long, default_value_t = 30.0)]
    timeout: f64,
    /// Print the topics and controllers as JSON and exit without starting DDS.
    #[arg(long)]
    check: bool,
    /// Test hook: before some valid commands, also send malformed ones (NaN, infinite,
    /// wrong length, stamps from the future and the far past, an unknown frame) that the
    /// plant must reject. Prints how many of each it sent.
    #[arg(long, hide = true)]
    inject_malformed: bool,
}

fn main() {
    if let Err(e) = run() {
        eprintln!("error: {e:#}");
        std::process::exit(2);
    }
}

fn run() -> Result<()> {
    let args = Args::parse();
    let (cfg, spec) = load_with_control(&args.config)?;
    let sys = cfg
        .system
        .context("the configuration describes no [[body]] system")?;
    let spec = spec.context("the configuration has no [control] section")?;
    let mut all = channels(&spec)?;
    // the channels in the order the plant builds them: attitude first, then the dampers
    let names: Vec<String> = all
        .iter()
        .map(|c| c.controller.name().to_string())
        .collect();
    let wanted = |n: &str| args.run.iter().any(|r| r == "all" || r == n);
    for r in &args.run {
        if r != "all" && !names.contains(r) {
            bail!(
                "--run {r}: names no controller; allowed: all, {}",
                names.join(", ")
            );
        }
    }
    let ns = freerotor::ros::check_namespace(&args.namespace)?;
    let remaps = parse_remaps(&args.remaps)?;
    let (domain, localhost) = ros_env()?;
    if args.check {
        let topics: Vec<serde_json::Value> = all
            .iter()
            .filter(|c| wanted(c.controller.name()))
            .map(|c| {
                let key = if c.controller.sensor_points().is_empty() {
                    keys::WRENCH.to_string()
                } else {
                    keys::damper(c.controller.name())
                };
                serde_json::json!({
                    "controller": c.controller.name(),
                    "publishes": resolve(&key, &ns, &remaps),
                })
            })
            .collect();
        let v = serde_json::json!({
            "node": args.node_name,
            "namespace": ns,
            "domain_id": domain,
            "localhost_only": localhost,
            "subscribes": resolve(keys::STATE, &ns, &remaps),
            "controllers": topics,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    let mut node = RosNode::open(&args.node_name, &ns, domain, localhost)?;
    let q = reliable_qos();
    let state_topic = resolve(keys::STATE, &ns, &remaps);
    let mut state = node.subscription::<msg::JointState>(&state_topic, &q)?;
    let mut waker = Waker::new()?;
    waker.register(&mut state, 0)?;

    // one publisher per controller run here
    enum Out {
        Wrench(ros2_client::Publisher<msg::WrenchStamped>),
        Array(ros2_client::Publisher<msg::Float64MultiArray>),
    }
    let mut run: Vec<(Channel, Out, String)> = Vec::new();
    for c in all.drain(..) {
        let name = c.controller.name().to_string();
        if !wanted(&name) {
            continue;
        }
        if c.controller.sensor_points().is_empty() {
            let t = resolve(keys::WRENCH, &ns, &remaps);
            run.push((c, Out::Wrench(node.publisher(&t, &q)?), t));
        } else {
            let t = resolve(&keys::damper(&name), &ns, &remaps);
            run.push((c, Out::Array(node.publisher(&t, &q)?), t));
        }
    }
    if run.is_empty() {
        bail!("no controller to run");
    }
    let timeout = Duration::from_secs_f64(args.timeout);
    node.wait_until(timeout, "the plant", |n| {
        n.publisher_count(&state_topic) > 0
            && run.iter().all(|(_, _, t)| n.subscription_count(t) > 0)
    })?;

    let nd = sys.n_dof();
    let mut kin =
        vec![freerotor::model::body::Kinematics::new(&[0.0; 6], &[0.0; 6]); sys.n_bodies()];
    let mut y = vec![0.0; sys.state_len()];
    let mut last_stamp: Option<i64> = None;
    let mut last_seen = Instant::now();
    let mut steps = 0u64;
    let mut injected = std::collections::BTreeMap::<&str, u64>::new();
    loop {
        let mut got = Vec::new();
        loop {
            match state.take() {
                Ok(Some((m, _))) => got.push(m),
                Ok(None) => break,
                Err(e) => bail!("reading {state_topic}: {e:?}"),
            }
        }
        for m in got {
            let stamp = m.header.stamp;
            if last_stamp.is_some_and(|s| stamp.nanos() <= s) {
                continue; // each state is acted on once
            }
            if m.position.len() != nd || m.velocity.len() != nd {
                bail!(
                    "{state_topic}: {} coordinates, expected {nd}",
                    m.position.len()
                );
            }
            last_stamp = Some(stamp.nanos());
            y[..nd].copy_from_slice(&m.position);
            y[nd..2 * nd].copy_from_slice(&m.velocity);
            fill_kinematics(&sys, &y, &mut kin);
            let t = stamp.secs_f64();
            for (c, out, topic) in run.iter_mut() {
                let carrier = c.controller.carrier().index();
                let meas = c.sensor.sample(t, &y[6 * carrier..6 * carrier + 6], &kin);
                c.controller.step(t, meas);
                let cmd = c.controller.command().to_vec();
                match out {
                    Out::Wrench(p) => {
                        let good = wrench(stamp, &cmd);
                        if args.inject_malformed {
                            for (kind, bad) in malformed_wrenches(steps, &good) {
                                publish(p, bad, topic)?;
                                *injected.entry(kind).or_default() += 1;
                            }
                        }
                        publish(p, good, topic)?;
                    }
                    Out::Array(p) => {
                        if args.inject_malformed {
                            for (kind, bad) in malformed_arrays(steps, &cmd) {
                                publish(p, bad, topic)?;
                                *injected.entry(kind).or_default() += 1;
                            }
                        }
                        publish(p, msg::Float64MultiArray::vector("actuator", cmd), topic)?;
                    }
                }
            }
            steps += 1;
            last_seen = Instant::now();
        }
        if last_stamp.is_some() && last_seen.elapsed().as_secs_f64() > args.idle_timeout {
            break;
        }
        if last_stamp.is_none() && last_seen.elapsed() > timeout {
            bail!(
                "no state on {state_topic} within {:.1} s",
                timeout.as_secs_f64()
            );
        }
        waker.wait(Duration::from_millis(5))?;
    }
    println!(
        "{}",
        serde_json::json!({ "steps": steps, "injected": injected })
    );
    Ok(())
}

fn wrench(stamp: msg::Time, torque: &[f64]) -> msg::WrenchStamped {
    msg::WrenchStamped {
        header: msg::Header {
            stamp,
            frame_id: "world".into(),
        },
        wrench: msg::Wrench {
            force: msg::Vector3::default(),
            torque: msg::Vector3 {
                x: torque[0],
                y: torque[1],
                z: torque[2],
            },
        },
    }
}

/// Malformed wrenches sent before the valid one at a few steps (test hook).
fn malformed_wrenches(
    step: u64,
    good: &msg::WrenchStamped,
) -> Vec<(&'static str, msg::WrenchStamped)> {
    let mut v = Vec::new();
    let ns = good.header.stamp.nanos();
    let mut b = good.clone();
    match step {
        3 => {
            b.wrench.torque.x = f64::NAN;
            v.push(("wrench.non_finite", b));
        }
        4 => {
            b.wrench.force.y = f64::INFINITY;
            v.push(("wrench.non_finite", b));
        }
        5 => {
            b.header.stamp = msg::Time::from_nanos(ns + 1_000_000_000);
            v.push(("wrench.from_future", b));
        }
        1200 => {
            b.header.stamp = msg::Time::from_nanos(ns - 1_000_000_000);
            v.push(("wrench.too_old", b));
        }
        6 => {
            b.header.frame_id = "elsewhere".into();
            v.push(("wrench.unknown_frame", b));
        }
        _ => {}
    }
    v
}

/// Malformed actuator arrays sent before the valid one at a few steps (test hook).
fn malformed_arrays(step: u64, good: &[f64]) -> Vec<(&'static str, msg::Float64MultiArray)> {
    let mut v = Vec::new();
    match step {
        3 => {
            let mut d = good.to_vec();
            d.push(0.0);
            v.push((
                "array.wrong_length",
                msg::Float64MultiArray::vector("actuator", d),
            ));
        }
        4 => {
            let d = good[..good.len().saturating_sub(1)].to_vec();
            v.push((
                "array.wrong_length",
                msg::Float64MultiArray::vector("actuator", d),
            ));
        }
        5 => {
            let mut d = good.to_vec();
            d[0] = f64::NAN;
            v.push((
                "array.non_finite",
                msg::Float64MultiArray::vector("actuator", d),
            ));
        }
        7 => {
            let mut d = good.to_vec();
            d[0] = f64::NEG_INFINITY;
            v.push((
                "array.non_finite",
                msg::Float64MultiArray::vector("actuator", d),
            ));
        }
        _ => {}
    }
    v
}
