//! A chain of N bodies built in code with the `SystemBuilder` (no TOML), and its modes at rest
//! and at one spin speed.
//!
//! `cargo run --release --example chain_in_code -- [N] [speed_rad_s]` (defaults 6 and 300).

use freerotor::analysis::linear::modes;
use freerotor::model::body::RigidBody;
use freerotor::model::builder::SystemBuilder;
use freerotor::model::joint::{Figure3Joint, JointFrame};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let n: usize = args.next().map_or(Ok(6), |a| a.parse())?;
    let speed_rad_s: f64 = args.next().map_or(Ok(300.0), |a| a.parse())?;
    if n < 2 {
        return Err("a chain needs at least two bodies".into());
    }

    // segments 0.1 m long, stacked on the spin axis, joined at their ends
    let (length_m, mass_kg, jt_kg_m2, jp_kg_m2) = (0.1, 2.0, 0.004, 0.005);
    let joint = Figure3Joint {
        frame: JointFrame::Lower,
        ..Figure3Joint::isotropic(1e5, 0.04, 2.0, 1.5)
    };
    let mut b = SystemBuilder::new();
    let segments: Vec<_> = (0..n)
        .map(|i| {
            let seg =
                RigidBody::axisymmetric(&format!("seg{}", i + 1), mass_kg, jt_kg_m2, jp_kg_m2);
            b.body_at(seg, [0.0, 0.0, i as f64 * length_m])
        })
        .collect();
    for (i, pair) in segments.windows(2).enumerate() {
        let half = length_m / 2.0;
        b.joint_at_points(
            pair[0],
            [0.0, 0.0, half],
            pair[1],
            [0.0, 0.0, -half],
            &joint,
            |pos| {
                (
                    format!("joint{i}.{}", pos.spring_suffix()),
                    format!("joint{i}.damper"),
                )
            },
        );
    }
    let sys = b.build()?;
    println!(
        "chain of {n} bodies: {} springs, {} dampers, {} state variables",
        sys.springs.len(),
        sys.dampers.len(),
        sys.state_len()
    );

    for speed in [0.0, speed_rad_s] {
        let set = modes(&sys, speed)?;
        println!("\nat {speed} rad/s: {} modes", set.modes.len());
        println!(
            "{:>14} {:>9} {:>14} {:>12} {:>8}",
            "kind", "direction", "frequency", "decay", "zeta"
        );
        for m in &set.modes {
            println!(
                "{:>14} {:>9} {:>14.4} {:>12.5} {:>8.4}",
                m.kind.name(),
                m.direction.name(),
                m.frequency_rad_s,
                m.decay_rate_1_s,
                m.damping_ratio
            );
        }
    }
    Ok(())
}
