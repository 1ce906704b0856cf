//! A controller written by the user: a rate-feedback nutation damper implementing the
//! `Controller` trait, run through a `Scenario` on the Table 2 case 2 twin rotor (unstable
//! supercritical whirl under its rotating damping), printing the whirl amplitude (relative tilt of the two bodies) per tenth of the run.
//!
//! `cargo run --release --example closed_loop_custom_controller -- [gain_n_m_s]` (default 2).

use freerotor::control::scenario::Scenario;
use freerotor::control::sensor::{Measurement, SensorPoint};
use freerotor::control::{Controller, StepInfo};
use freerotor::model::body::{BodyId, Kinematics};
use freerotor::model::state::{Coord, StateView};
use freerotor::model::system::ExternalWrench;
use freerotor::reference::twin::TABLE2;
use nalgebra::Vector3;

/// Torque on the carrier against its transverse body rate, `τ = −k_d Rᵀ (Ω − Ω_z e_z)`, held in
/// inertial axes between samples.
struct RateDamper {
    carrier: BodyId,
    gain_n_m_s: f64,
    rate_hz: f64,
    torque_n_m: [f64; 3],
}

impl Controller for RateDamper {
    fn name(&self) -> &str {
        "rate_damper"
    }
    fn rate_hz(&self) -> f64 {
        self.rate_hz
    }
    fn delay_samples(&self) -> usize {
        0
    }
    fn carrier(&self) -> BodyId {
        self.carrier
    }
    fn sensor_points(&self) -> Vec<SensorPoint> {
        Vec::new()
    }
    fn step(&mut self, _t_s: f64, m: &Measurement) -> StepInfo {
        let w = m.rate_body_rad_s;
        let transverse_body = Vector3::new(w.x, w.y, 0.0);
        let tau = m.attitude.transpose() * (-self.gain_n_m_s * transverse_body);
        self.torque_n_m = [tau.x, tau.y, tau.z];
        StepInfo {
            qp: None,
            solve_time_s: 0.0,
        }
    }
    fn command(&self) -> &[f64] {
        &self.torque_n_m
    }
    fn command_names(&self) -> Vec<String> {
        ["x", "y", "z"]
            .map(|a| format!("rate_damper.torque_{a}_n_m"))
            .to_vec()
    }
    fn apply(&self, _kin: &[Kinematics<f64>], ext: &mut [ExternalWrench]) {
        ext[self.carrier.index()].torque_n_m += Vector3::from(self.torque_n_m);
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let gain_n_m_s: f64 = std::env::args().nth(1).map_or(Ok(2.0), |a| a.parse())?;
    let sys = TABLE2[1].system();
    let (b1, b2) = (sys.body_id("body1").unwrap(), sys.body_id("body2").unwrap());

    let mut s = Scenario::new(sys);
    s.initial_mut()
        .set(b1, Coord::PhiY, 0.02)
        .set(b2, Coord::PhiY, 0.01);
    for b in [b1, b2] {
        s.initial_mut().set(b, Coord::ThetaDot, 1000.0);
    }
    s.options.duration_s = 1.0;
    s.controller(RateDamper {
        carrier: b1,
        gain_n_m_s,
        rate_hz: 2000.0,
        torque_n_m: [0.0; 3],
    });
    let run = s.run()?;

    // largest relative tilt of the two bodies (the whirl) in each tenth of the run
    println!("gain {gain_n_m_s} N m s/rad, {} samples", run.traj.t.len());
    println!("{:>10} {:>16}", "until_s", "max_rel_tilt_rad");
    let windows = 10;
    let dt = s.options.duration_s / windows as f64;
    for w in 0..windows {
        let until = (w + 1) as f64 * dt;
        let tilt = run
            .traj
            .t
            .iter()
            .zip(&run.traj.y)
            .filter(|(t, _)| **t > w as f64 * dt && **t <= until)
            .filter_map(|(_, y)| StateView::new(s.system(), y))
            .map(|v| {
                let dx = v.get(b2, Coord::PhiX) - v.get(b1, Coord::PhiX);
                let dy = v.get(b2, Coord::PhiY) - v.get(b1, Coord::PhiY);
                dx.hypot(dy)
            })
            .fold(0.0_f64, f64::max);
        println!("{until:>10.2} {tilt:>16.6e}");
    }
    if let Some((t, why)) = &run.stopped {
        println!("stopped at {t} s: {why}");
    }
    Ok(())
}
