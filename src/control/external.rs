//! A wrench on the carrier commanded from outside (an external attitude controller over
//! ROS 2, `geometry_msgs/msg/WrenchStamped`).

use super::sensor::SensorPoint;
use super::{Controller, StepInfo};
use crate::model::body::BodyId;
use crate::model::body::Kinematics;
use crate::model::system::ExternalWrench;
use nalgebra::Vector3;

/// Holds a force and a torque on one body, inertial axes, commanded from outside. Its
/// [`Controller::step`] keeps the held command; [`Controller::hold`] sets it.
#[derive(Clone, Debug)]
pub struct HeldWrench {
    name: String,
    rate_hz: f64,
    carrier: BodyId,
    /// `[F_x, F_y, F_z, T_x, T_y, T_z]`, N and N m, inertial axes.
    wrench: [f64; 6],
}

impl HeldWrench {
    /// A zero wrench on body `carrier`, sampled at `rate_hz`.
    pub fn new(name: &str, rate_hz: f64, carrier: BodyId) -> Self {
        Self {
            name: name.to_string(),
            rate_hz,
            carrier,
            wrench: [0.0; 6],
        }
    }
}

impl Controller for HeldWrench {
    fn name(&self) -> &str {
        &self.name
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
    fn step(&mut self, _t_s: f64, _m: &super::sensor::Measurement) -> StepInfo {
        StepInfo {
            qp: None,
            solve_time_s: 0.0,
        }
    }
    fn command(&self) -> &[f64] {
        &self.wrench
    }
    fn command_names(&self) -> Vec<String> {
        [
            "force_x_n",
            "force_y_n",
            "force_z_n",
            "torque_x_n_m",
            "torque_y_n_m",
            "torque_z_n_m",
        ]
        .iter()
        .map(|c| format!("{}.{c}", self.name))
        .collect()
    }
    fn apply(&self, _kin: &[Kinematics<f64>], ext: &mut [ExternalWrench]) {
        let w = &self.wrench;
        ext[self.carrier.index()].force_n += Vector3::new(w[0], w[1], w[2]);
        ext[self.carrier.index()].torque_n_m += Vector3::new(w[3], w[4], w[5]);
    }
    fn hold(&mut self, command: &[f64]) -> Result<(), String> {
        self.wrench = command
            .try_into()
            .map_err(|_| format!("wrench: {} values, expected 6", command.len()))?;
        Ok(())
    }
}
