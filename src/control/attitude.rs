//! Attitude controller of the carrier: holds the spin axis on a commanded inertial direction and
//! damps nutation, with a torque limit, at every spin rate from standstill.
//!
//! With the measured spin axis `b = R_aᵀ e_z`, inertial rate `ω = R_aᵀ Ω_a`, measured spin rate
//! `Ω = Ω_a,z` (body axes), spin sense `s = sign Ω` and commanded unit direction `n`, the torque
//! (inertial axes) is
//!
//! ```text
//! τ = β(|Ω|) k_p s (n − (n·b) b) + k_r (b × n) − k_d (ω − (ω·b) b),
//! β(|Ω|) = min(1, |Ω| / Ω_b)   (β = 1 when Ω_b = 0),
//! τ ← τ · min(1, τ_max / |τ|).
//! ```
//!
//! * The *precession* term turns the angular momentum `h ≈ J_p Ω b` toward `n`: a spinner moves
//!   its axis along the applied torque vector, `J_p Ω ḃ ≈ τ`. It is a circulatory torque: it
//!   needs the gyroscopic stiffness of the spin to point, and alone it is unstable at low spin.
//! * The *restoring* term `k_r (b × n)` turns the body about `b × n`, as a PD law on a body that
//!   does not spin: it holds the axis at standstill.
//! * The *rate* term damps the transverse rate, i.e. nutation, for major- and minor-axis
//!   spinners alike.
//!
//! Every term is perpendicular to `b`: the spin rate is not controlled. The command is held in
//! inertial axes between samples (a torque actuator commutated by a fast inner loop).
//!
//! **Linearized** about steady spin along `n = e_z` (carrier tilt `φ = (φx, φy)`, complex
//! `θ = φx + i φy`), the law is `τ_x = −k_p' s φy − k_r φx − k_d φ̇x`,
//! `τ_y = k_p' s φx − k_r φy − k_d φ̇y` with `k_p' = β k_p` ([`super::analysis`]).
//!
//! **Stability** (rigid axisymmetric carrier, transverse inertia `J_t`, polar `J_p`): the tilt
//! obeys `J_t θ̈ + (k_d − i J_p Ω) θ̇ + (k_r − i s k_p') θ = 0`. By the Hurwitz criterion of a
//! complex quadratic `λ² + (a₁ + i b₁) λ + (a₂ + i b₂)` (stable iff `a₁ > 0` and
//! `a₁² a₂ + a₁ b₁ b₂ − b₂² > 0`) the pointing loop is stable iff `k_d > 0` and
//!
//! ```text
//! k_d² k_r + k_d J_p |Ω| k_p' − J_t k_p'² > 0.
//! ```
//!
//! The precession law alone (`k_r = 0`, `β = 1`) therefore holds only above
//! `|Ω| = k_p J_t / (k_d J_p)` (about 167 rad/s for case 2's gains). With `k_r > 0` and the ramp
//! `Ω_b ≥ k_p J_t / (k_d J_p)` the middle term outweighs the last at every speed
//! (`k_d J_p |Ω| k_p' ≥ J_t k_p'²` since `k_p' ≤ k_p |Ω| / Ω_b`), and the rigid loop is stable from
//! standstill up. The flexible bodies, the damper and the sampling are then checked by the
//! linearized closed loop ([`super::plant::ClosedLoop`]), not assumed. `docs/control.md` derives
//! the tilt equation.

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
    /// Restoring pointing gain `k_r`, N m (per unit of `|b × n|`, ≈ per rad; 0: none).
    pub kr_n_m: f64,
    /// Spin rate `Ω_b` from which the precession term has its full gain `k_p`, rad/s: the gain
    /// ramps linearly from 0 at standstill (0: full gain at every speed).
    pub blend_rad_s: f64,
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
    /// `[control.attitude]`: the precession law alone (no restoring term, full precession gain
    /// at every speed), no torque limit, no delay.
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
            kr_n_m: 0.0,
            blend_rad_s: 0.0,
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

    /// The same controller with the restoring term `k_r (b × n)` (N m) and the precession gain
    /// ramped in up to `blend_rad_s` (rad/s): the law that holds from standstill (see the module
    /// documentation for the gains that make it so).
    pub fn with_restoring(self, kr_n_m: f64, blend_rad_s: f64) -> Self {
        Self {
            kr_n_m,
            blend_rad_s,
            ..self
        }
    }

    /// The share `β(|Ω|)` of the precession gain at spin rate `omega_rad_s`.
    pub fn precession_share(&self, omega_rad_s: f64) -> f64 {
        if self.blend_rad_s > 0.0 {
            (omega_rad_s.abs() / self.blend_rad_s).min(1.0)
        } else {
            1.0
        }
    }

    /// The precession gain `k_p' = β(|Ω|) k_p` at spin rate `omega_rad_s`, N m.
    pub fn precession_gain(&self, omega_rad_s: f64) -> f64 {
        self.kp_n_m * self.precession_share(omega_rad_s)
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
        let spin = m.rate_body_rad_s.z;
        let s = if spin < 0.0 { -1.0 } else { 1.0 };
        let n = self.spec.direction;
        let n_perp = n - b * n.dot(&b);
        let w_t = w - b * w.dot(&b);
        let mut tau = n_perp * (self.spec.precession_gain(spin) * s) - w_t * self.spec.kd_n_m_s;
        if self.spec.kr_n_m != 0.0 {
            tau += b.cross(&n) * self.spec.kr_n_m;
        }
        tau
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
