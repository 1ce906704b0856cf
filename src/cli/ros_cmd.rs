//! `freerotor ros`: the plant as a ROS 2 node.

use anyhow::{bail, Result};
use freerotor::config::control::load_with_control;
use freerotor::control::closed_loop::LoopOptions;
use freerotor::model::system::Formulation;
use freerotor::ros::{plan, plant_channels, RosArgs};
use std::path::Path;

/// Runs (or, with `--check`, plans) the plant node for `config`.
pub fn ros(config: &Path, model: &str, args: &RosArgs) -> Result<()> {
    let (cfg, spec) = load_with_control(config)?;
    let Some(sys) = cfg.system.clone() else {
        bail!(
            "{}: the ROS 2 plant needs a system of [[body]] tables (a free rotor); \
             [fixed_rotor] files are not supported",
            config.display()
        );
    };
    let form = match model {
        "nonlinear" => Formulation::Nonlinear,
        "semi-linear" => Formulation::SemiLinear,
        m => bail!("--model {m}: the ROS 2 plant runs the nonlinear or semi-linear model"),
    };
    let spec = spec.filter(|s| s.enabled);
    let p = plan(&sys, spec.as_ref(), cfg.sim.duration_s, args)?;
    let (mut channels, external) = plant_channels(spec.as_ref(), &p)?;
    if args.check {
        let mut v = serde_json::to_value(&p)?;
        v["config"] = serde_json::json!(config.display().to_string());
        v["model"] = serde_json::json!(model);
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
        return Ok(());
    }
    let y0 = cfg
        .initial_state
        .clone()
        .unwrap_or_else(|| vec![0.0; sys.state_len()]);
    let opts = LoopOptions {
        duration_s: p.duration_s,
        ..cfg.loop_options(form)
    };
    run(&sys, &y0, &mut channels, &external, &p, &opts, args)
}

#[cfg(feature = "ros2")]
#[allow(clippy::too_many_arguments)]
fn run(
    sys: &freerotor::model::system::System,
    y0: &[f64],
    channels: &mut [freerotor::control::closed_loop::Channel],
    external: &[bool],
    p: &freerotor::ros::Plan,
    opts: &LoopOptions,
    args: &RosArgs,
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
        args.state_qos,
        std::time::Duration::from_secs_f64(args.timeout),
        args.rt_priority,
        &args.out,
    )
    .map_err(|e| anyhow::anyhow!("ROS 2 plant: {e}"))?;
    println!("{}", serde_json::to_string_pretty(&s)?);
    eprintln!("wrote {}", args.out.display());
    Ok(())
}

#[cfg(not(feature = "ros2"))]
#[allow(clippy::too_many_arguments)]
fn run(
    _sys: &freerotor::model::system::System,
    _y0: &[f64],
    _channels: &mut [freerotor::control::closed_loop::Channel],
    _external: &[bool],
    _p: &freerotor::ros::Plan,
    _opts: &LoopOptions,
    _args: &RosArgs,
) -> Result<()> {
    bail!("this freerotor was built without the `ros2` feature: rebuild with `cargo build --release` (the feature is on by default); `--check` works without it")
}
