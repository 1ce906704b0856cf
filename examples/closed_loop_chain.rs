//! The closed loop from Rust: a free chain of eight segments, an active damper between the first
//! two and an attitude controller on the first; the closed loop's Campbell diagram (both loops,
//! by the open loop's engine) with its least decay rate per speed and its thresholds.
use freerotor::prelude::*;

fn main() -> freerotor::Result<()> {
    let sys = freerotor::reference::chain::free_chain(8);
    let ids: Vec<BodyId> = sys.body_ids().collect();
    let damper = DamperSpec::new("joint1", ids[0], ids[1], 50.0, 1000.0)
        .with_weights(1e-3, 0.0)
        .actuator(ActuatorSpec::new("x", [0.0; 3], [1.0, 0.0, 0.0]))
        .actuator(ActuatorSpec::new("y", [0.0; 3], [0.0, 1.0, 0.0]));
    let spec = ControlSpec::new(ids[0])
        .with_attitude(AttitudeSpec::new(ids[0], 5.0, 0.5, 1000.0))
        .with_damper(damper);
    let speeds: Vec<f64> = (0..=10).map(|i| 100.0 * i as f64).collect();
    let c = ClosedLoop::new(&sys, &spec)?.campbell(&speeds, &[1.0], &CampbellOptions::default())?;
    println!("speed_rad_s,least_decay_continuous_1_s,least_decay_sampled_1_s");
    for (i, w) in speeds.iter().enumerate() {
        let (a, b) = (
            c.least_decay_continuous_1_s[i],
            c.least_decay_sampled_1_s[i],
        );
        println!("{w},{a:.6},{b:.6}");
    }
    for lp in [Loop::Continuous, Loop::Sampled] {
        for t in c.of(lp).map_or(&[][..], |d| &d.thresholds) {
            println!(
                "{}: branch {} turns at {:.3} rad/s",
                lp.name(),
                t.branch,
                t.speed_rad_s
            );
        }
    }
    Ok(())
}
