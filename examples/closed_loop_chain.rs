//! The closed loop from Rust: a chain of eight bodies, an active damper, an attitude controller.
use freerotor::prelude::*;

fn main() -> freerotor::Result<()> {
    let sys = freerotor::reference::chain::free_chain(8);
    let b: Vec<BodyId> = sys.body_ids().collect();
    let damper = DamperSpec::new("joint1", b[0], b[1], 50.0, 1000.0)
        .actuator(ActuatorSpec::new("x", [0.0; 3], [1.0, 0.0, 0.0]))
        .actuator(ActuatorSpec::new("y", [0.0; 3], [0.0, 1.0, 0.0]));
    let att = AttitudeSpec::new(b[0], 5.0, 0.5, 1000.0);
    let spec = ControlSpec::new(b[0])
        .with_attitude(att)
        .with_damper(damper);
    let speeds: Vec<f64> = (0..=10).map(|i| 100.0 * i as f64).collect();
    let c = ClosedLoop::new(&sys, &spec)?.campbell(&speeds, &[1.0], &Default::default())?;
    println!("speed_rad_s,least_decay_continuous_1_s,least_decay_sampled_1_s");
    for (i, w) in speeds.iter().enumerate() {
        let (a, s) = (&c.least_decay_continuous_1_s, &c.least_decay_sampled_1_s);
        println!("{w},{:.6},{:.6}", a[i], s[i]);
    }
    for lp in [Loop::Continuous, Loop::Sampled] {
        for t in c.of(lp).map_or(&[][..], |d| &d.thresholds) {
            println!(
                "{}: branch {} at {:.3} rad/s",
                lp.name(),
                t.branch,
                t.speed_rad_s
            );
        }
    }
    Ok(())
}
