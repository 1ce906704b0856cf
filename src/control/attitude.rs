//! Attitude controller of the carrier: holds the spin axis on a commanded inertial direction and
//! damps nutation, with a torque limit.
//!
//! With the measured spin axis `b = R_aᵀ e_z`, inertial rate `ω = R_aᵀ Ω_a`, spin sense
//! `s = sign(Ω_a,z)` and commanded unit direction `n`, the torque (inertial axes) is
//!
//! ```text
//! τ = k_p s (n − (n·b) b) − k_d (ω − (ω·b) b),      τ ← τ · min(1, τ_max / |τ|).
//! ```
//!
//! The first term turns the angular momentum `h ≈ J_p Ω b` toward `n` (a spinner moves its axis
//! along the applied torque vector: `J_p Ω ḃ ≈ τ`); the second damps the transverse rate, i.e.
//! nutation, for major- and minor-axis spinners alike. The torque is perpendicular to `b`: the
//! spin rate is not controlled. The command is held in inertial axes between samples (a torque
//! actuator commutated by a fast inner loop); linearized about steady spin along `n = e_z` the
//! law is `τ_x = −k_p φy − k_d φ̇x`, `τ_y = k_p φx − k_d φ̇y` ([`super::analysis`]).

use super::sensor::{Measurement, SensorPoint};
use super::{Controller, StepInfo};
use crate::model::body::{BodyId, Kinematics};
use crate::model::system::ExternalWrench;
use nalgebra::Vector3;

/// Settings of the attitude controller.
#[derive(Clone, Debug, PartialEq)]
pub struct AttitudeSpec {
    /// Carrier body.
    pub carrier: BodyId,
    /// Commanded spin-axis direction, inertial, unit.
    pub direction: Vector3<f64>,
    /// Pointing gain `k_p`, N m (per unit of `|n − (n·b)b|`, ≈ per rad).
    pub kp_n_m: f64,
    /// Nutation-damping gain `k_d`, N m s/rad.
    pub kd_n_m_s: f64,
    /// Torque limit `|τ| ≤ τ_max`, N m (infinite: none).
    pub max_torque_n_m: f64,
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// Measurement delay, samples.
    pub delay_samples: usize,
}

impl AttitudeSpec {
    /// Holds the spin axis of `carrier` on the inertial `Z` axis with gains `kp_n_m` (N m) and
    /// `kd_n_m_s` (N m s/rad), sampled at `rate_hz` (Hz), the defaults of a config file's
    /// `[control.attitude]`: no torque limit, no delay.
    pub fn new(
        carrier: crate::model::body::BodyId,
        kp_n_m: f64,
        kd_n_m_s: f64,
        rate_hz: f64,
    ) -> Self {
        Self {
            carrier,
            direction: Vector3::z(),
            kp_n_m,
            kd_n_m_s,
            max_torque_n_m: f64::INFINITY,
            rate_hz,
            delay_samples: 0,
        }
    }

    /// The same controller pointing the spin axis along `direction` (inertial, normalized here).
    pub fn with_direction(self, direction: [f64; 3]) -> Self {
        Self {
            direction: Vector3::from(direction).normalize(),
            ..self
        }
    }

    /// The same controller with the torque limit `|τ| ≤ max_torque_n_m`, N m.
    pub fn with_max_torque_n_m(self, max_torque_n_m: f64) -> Self {
        Self {
            max_torque_n_m,
            ..self
        }
    }

    /// The same controller with a measurement delay, samples.
    pub fn with_delay_samples(self, delay_samples: usize) -> Self {
        Self {
            delay_samples,
            ..self
        }
    }
}

/// The attitude controller (a [`Controller`]).
#[derive(Clone, Debug)]
pub struct AttitudeController {
    /// Settings.
    pub spec: AttitudeSpec,
    torque: [f64; 3],
    /// Steps at which the torque limit was active.
    pub saturated_steps: u64,
}

impl AttitudeController {
    /// A controller holding zero torque until its first step.
    pub fn new(spec: AttitudeSpec) -> Self {
        Self {
            spec,
            torque: [0.0; 3],
            saturated_steps: 0,
        }
    }

    /// The control law (inertial torque, before the limit) for a measurement.
    pub fn law(&self, m: &Measurement) -> Vector3<f64> {
        let rt = m.attitude.transpose();
        let b = rt * Vector3::z();
        let w = rt * m.rate_body_rad_s;
        let s = if m.rate_body_rad_s.z < 0.0 { -1.0 } else { 1.0 };
        let n = self.spec.direction;
        let n_perp = n - b * n.dot(&b);
        let w_t = w - b * w.dot(&b);
        n_perp * (self.spec.kp_n_m * s) - w_t * self.spec.kd_n_m_s
    }
}

impl Controller for AttitudeController {
    fn name(&self) -> &str {
        "attitude"
    }
    fn rate_hz(&self) -> f64 {
        self.spec.rate_hz
    }
    fn delay_samples(&self) -> usize {
        self.spec.delay_samples
    }
    fn carrier(&self) -> BodyId {
        self.spec.carrier
    }
    fn sensor_points(&self) -> Vec<SensorPoint> {
        Vec::new()
    }
    fn step(&mut self, _t_s: f64, m: &Measurement) -> StepInfo {
        let mut tau = self.law(m);
        let mag = tau.norm();
        if !mag.is_finite() {
            tau = Vector3::zeros(); // a corrupt measurement: no torque rather than a wild one
        } else if mag > self.spec.max_torque_n_m {
            tau *= self.spec.max_torque_n_m / mag;
            self.saturated_steps += 1;
        }
        self.torque = [tau.x, tau.y, tau.z];
        StepInfo {
            qp: None,
            solve_time_s: 0.0,
        }
    }
    fn command(&self) -> &[f64] {
        &self.torque
    }
    fn command_names(&self) -> Vec<String> {
        ["x", "y", "z"]
            .iter()
            .map(|c| format!("attitude.torque_{c}_n_m"))
            .collect()
    }
    fn apply(&self, _kin: &[Kinematics<f64>], ext: &mut [ExternalWrench]) {
        ext[self.spec.carrier.index()].torque_n_m += Vector3::from(self.torque);
    }
    fn hold(&mut self, command: &[f64]) -> Result<(), String> {
        let t: [f64; 3] = command
            .try_into()
            .map_err(|_| format!("attitude torque: {} values, expected 3", command.len()))?;
        self.torque = t;
        Ok(())
    }
}
