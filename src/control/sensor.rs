//! The sensor model: what the controllers see of the plant.
//!
//! For a carrier body `a` (inertial→body rotation `R_a`, body rates `Ω_a = R_a ω_a`) and
//! relative-motion points `p` joining body `a` to body `b` (the same body coordinates on both,
//! like the springs of Figure 3), a sample holds
//!
//! * the attitude `R_a` and the spin angle `θ_a` (star tracker / encoder),
//! * the body rates `Ω_a` (gyro),
//! * the relative displacement in carrier axes `r = R_a (P_b − P_a)` and its rate as seen in the
//!   carrier, `ṙ = R_a (v_b − v_a) − Ω_a × r` (an eddy-current probe spinning with the carrier
//!   sees exactly these).
//!
//! Noise is white and Gaussian, from a seeded SplitMix64 generator: a small rotation vector of
//! standard deviation `attitude_rad` composed with `R_a`, and additive noise on the other
//! channels. A constant bias per channel ([`SensorBias`], carrier axes) is added after the
//! noise. A
//! delay of `d` whole samples returns, at sample `k`, the sample taken at `k − d` (the first
//! sample until `d` samples exist).

use super::rng::SplitMix64;
use crate::model::body::{BodyId, Kinematics};
use crate::model::element::{anchor_state, Anchor};
use nalgebra::{Matrix3, Vector3};

/// A relative-motion measurement point: body `other` relative to the carrier at body point
/// `point_m` (the same coordinates in both bodies).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorPoint {
    /// The body measured against the carrier.
    pub other: BodyId,
    /// Body coordinates of the point on the carrier, m.
    pub point_m: Vector3<f64>,
    /// Body coordinates of the same point on the other body, m.
    pub other_point_m: Vector3<f64>,
}

/// Constant sensor errors, carrier axes (0: none): added to every sample after the noise.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SensorBias {
    /// Attitude error (rotation vector, composed with `R_a` like the noise), rad.
    pub attitude_rad: Vector3<f64>,
    /// Body-rate error, rad/s.
    pub rate_rad_s: Vector3<f64>,
    /// Relative-displacement error at every sensor point, m.
    pub displacement_m: Vector3<f64>,
    /// Relative-velocity error at every sensor point, m/s.
    pub velocity_m_s: Vector3<f64>,
}

impl SensorBias {
    /// Whether every bias is zero.
    pub fn is_zero(&self) -> bool {
        *self == Self::default()
    }
}

/// Standard deviations of the sensor noise (0: noiseless), and the sensor's constant biases.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct NoiseSpec {
    /// Attitude error (rotation vector), rad.
    pub attitude_rad: f64,
    /// Body-rate error, rad/s.
    pub rate_rad_s: f64,
    /// Relative-displacement error, m.
    pub displacement_m: f64,
    /// Relative-velocity error, m/s.
    pub velocity_m_s: f64,
    /// Seed of the noise generator.
    pub seed: u64,
    /// Constant biases.
    pub bias: SensorBias,
}

/// One sensor sample.
#[derive(Clone, Debug, PartialEq)]
pub struct Measurement {
    /// Time of the sample, s.
    pub t_s: f64,
    /// Inertial → carrier rotation.
    pub attitude: Matrix3<f64>,
    /// Spin angle `θ` of the carrier, rad.
    pub spin_angle_rad: f64,
    /// Carrier angular velocity in carrier axes, rad/s.
    pub rate_body_rad_s: Vector3<f64>,
    /// Relative displacement `r` per sensor point, carrier axes, m.
    pub rel_disp_m: Vec<Vector3<f64>>,
    /// Relative velocity `ṙ` as seen in the carrier, per point, carrier axes, m/s.
    pub rel_vel_m_s: Vec<Vector3<f64>>,
}

impl Measurement {
    /// The relative velocity of point `i` as seen in the inertial frame, carrier axes:
    /// `ṙ + Ω × r = R_a (v_b − v_a)`.
    pub(crate) fn inertial_rel_vel(&self, i: usize) -> Vector3<f64> {
        self.rel_vel_m_s[i] + self.rate_body_rad_s.cross(&self.rel_disp_m[i])
    }
}

/// Exact (noiseless) measurement of a state's kinematics.
pub fn measure_exact(
    t_s: f64,
    q_carrier: &[f64],
    kin: &[Kinematics<f64>],
    carrier: BodyId,
    points: &[SensorPoint],
    out: &mut Measurement,
) {
    let ka = &kin[carrier.index()];
    out.t_s = t_s;
    out.attitude = ka.r;
    out.spin_angle_rad = q_carrier[5];
    let wb = ka.r * ka.omega;
    out.rate_body_rad_s = wb;
    out.rel_disp_m.resize(points.len(), Vector3::zeros());
    out.rel_vel_m_s.resize(points.len(), Vector3::zeros());
    for (i, p) in points.iter().enumerate() {
        let a = anchor_state(&Anchor::Body(carrier, p.point_m), kin);
        let b = anchor_state(&Anchor::Body(p.other, p.other_point_m), kin);
        let r = ka.r * (b.pos - a.pos);
        out.rel_disp_m[i] = r;
        out.rel_vel_m_s[i] = ka.r * (b.vel - a.vel) - wb.cross(&r);
    }
}

/// A sensor channel: exact sampling, then noise, then the delay line.
#[derive(Clone, Debug)]
pub struct Sensor {
    /// The carrier body.
    pub carrier: BodyId,
    /// Relative-motion points.
    pub points: Vec<SensorPoint>,
    /// Noise levels.
    pub noise: NoiseSpec,
    /// Delay, whole samples.
    pub delay_samples: usize,
    rng: SplitMix64,
    ring: Vec<Measurement>,
    count: usize,
}

impl Sensor {
    /// A sensor for `carrier` and `points`.
    pub fn new(
        carrier: BodyId,
        points: Vec<SensorPoint>,
        noise: NoiseSpec,
        delay_samples: usize,
    ) -> Self {
        let n = points.len();
        let blank = Measurement {
            t_s: 0.0,
            attitude: Matrix3::identity(),
            spin_angle_rad: 0.0,
            rate_body_rad_s: Vector3::zeros(),
            rel_disp_m: vec![Vector3::zeros(); n],
            rel_vel_m_s: vec![Vector3::zeros(); n],
        };
        Self {
            carrier,
            points,
            noise,
            delay_samples,
            rng: SplitMix64::new(noise.seed),
            ring: vec![blank; delay_samples + 1],
            count: 0,
        }
    }

    fn gauss3(&mut self, s: f64) -> Vector3<f64> {
        if s == 0.0 {
            return Vector3::zeros();
        }
        Vector3::new(self.rng.normal(), self.rng.normal(), self.rng.normal()) * s
    }

    /// Takes a sample of the state (coordinates of the carrier and kinematics of all bodies)
    /// and returns the measurement the controller sees now (delayed).
    pub fn sample(&mut self, t_s: f64, q_carrier: &[f64], kin: &[Kinematics<f64>]) -> &Measurement {
        let slot = self.count % self.ring.len();
        let mut m = std::mem::take(&mut self.ring[slot]);
        measure_exact(t_s, q_carrier, kin, self.carrier, &self.points, &mut m);
        let nz = self.noise;
        if nz.attitude_rad > 0.0 {
            let dv = self.gauss3(nz.attitude_rad);
            m.attitude = rotation(&dv) * m.attitude;
            m.spin_angle_rad += dv.z;
        }
        m.rate_body_rad_s += self.gauss3(nz.rate_rad_s);
        for i in 0..self.points.len() {
            m.rel_disp_m[i] += self.gauss3(nz.displacement_m);
            m.rel_vel_m_s[i] += self.gauss3(nz.velocity_m_s);
        }
        let b = &nz.bias;
        if !b.is_zero() {
            if b.attitude_rad != Vector3::zeros() {
                m.attitude = rotation(&b.attitude_rad) * m.attitude;
                m.spin_angle_rad += b.attitude_rad.z;
            }
            m.rate_body_rad_s += b.rate_rad_s;
            for i in 0..self.points.len() {
                m.rel_disp_m[i] += b.displacement_m;
                m.rel_vel_m_s[i] += b.velocity_m_s;
            }
        }
        self.ring[slot] = m;
        self.count += 1;
        // the sample taken `delay` samples ago, or the first one
        let age = self.delay_samples.min(self.count - 1);
        let idx = (self.count - 1 - age) % self.ring.len();
        &self.ring[idx]
    }
}

impl Default for Measurement {
    fn default() -> Self {
        Self {
            t_s: 0.0,
            attitude: Matrix3::identity(),
            spin_angle_rad: 0.0,
            rate_body_rad_s: Vector3::zeros(),
            rel_disp_m: Vec::new(),
            rel_vel_m_s: Vec::new(),
        }
    }
}

/// Rotation matrix `exp([v]×)` (Rodrigues).
pub fn rotation(v: &Vector3<f64>) -> Matrix3<f64> {
    let th = v.norm();
    let k = crate::model::scalar::skew(v);
    if th < 1e-12 {
        return Matrix3::identity() + k;
    }
    Matrix3::identity() + k * (th.sin() / th) + k * k * ((1.0 - th.cos()) / (th * th))
}
