//! What a modal analysis returns: a mode's kind, family and whirl direction, [`Mode`],
//! [`ModeSet`] and the counts of rigid-body zeros, the whirl speed of an eigenvalue and the
//! modal assurance criterion.

use num_complex::Complex64 as C64;

/// The kind of a mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ModeKind {
    /// Lateral translation of the centres of mass (in complex coordinates).
    Translational,
    /// Tilt of the spin axes (in complex coordinates).
    Rotational,
    /// Motion along the spin axis.
    Axial,
    /// Twist about the spin axis.
    Torsional,
}

/// The coordinates a mode moves: lateral (translation and tilt, coupled by the gyroscopic
/// terms), axial or torsional; the linearized model about steady spin keeps the three apart
/// for axisymmetric systems.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Family {
    /// `X, Y, φx, φy`: translational and rotational whirl.
    Lateral,
    /// `Z`: motion along the spin axis.
    Axial,
    /// `θ`: twist about the spin axis.
    Torsional,
}

impl ModeKind {
    /// The family of modes of this kind.
    pub fn family(self) -> Family {
        match self {
            ModeKind::Translational | ModeKind::Rotational => Family::Lateral,
            ModeKind::Axial => Family::Axial,
            ModeKind::Torsional => Family::Torsional,
        }
    }

    /// Lower-case name, as written in reports.
    pub fn name(self) -> &'static str {
        match self {
            ModeKind::Translational => "translational",
            ModeKind::Rotational => "rotational",
            ModeKind::Axial => "axial",
            ModeKind::Torsional => "torsional",
        }
    }
}

/// Whirl direction.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Direction {
    /// Same sense as the spin.
    Forward,
    /// Against the spin.
    Backward,
    /// Axial and torsional modes (no whirl).
    None,
}

impl Direction {
    /// Lower-case name, as written in reports (`none` for axial and torsional modes).
    pub fn name(self) -> &'static str {
        match self {
            Direction::Forward => "forward",
            Direction::Backward => "backward",
            Direction::None => "none",
        }
    }
}

/// One mode of the linearized system.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Mode {
    /// Whirl speed `λ`: frequency (rad/s; sign = direction for lateral modes).
    pub frequency_rad_s: f64,
    /// Decay rate (1/s); negative grows (unstable).
    pub decay_rate_1_s: f64,
    /// Damping ratio `Im λ / |λ|`.
    pub damping_ratio: f64,
    /// Kind.
    pub kind: ModeKind,
    /// Direction.
    pub direction: Direction,
    /// Share of the mode's kinetic energy in relative motion between bodies (0: the bodies move
    /// as one rigid body).
    pub relative_share: f64,
    /// Complex mode shape (displacement part) in the mode's own coordinates
    /// (`z_i` and `φ_i` per body for lateral modes; `Z_i` or `ψ_i` otherwise).
    #[serde(skip)]
    pub shape: Vec<C64>,
}

/// All modes at one speed, rigid-body (zero) eigenvalues apart.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct ModeSet {
    /// Spin speed, rad/s.
    pub speed_rad_s: f64,
    /// Modes with non-zero eigenvalue, sorted by kind then frequency.
    pub modes: Vec<Mode>,
    /// Count of zero (rigid-body) eigenvalues per kind: lateral (complex), axial, torsional.
    pub rigid_body: RigidCounts,
}

/// Numbers of zero eigenvalues.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct RigidCounts {
    /// Lateral (complex formulation: each counts one complex zero).
    pub lateral: usize,
    /// Axial.
    pub axial: usize,
    /// Torsional.
    pub torsional: usize,
}

/// Converts an eigenvalue `s` of `ẋ = A x` to the paper's whirl speed `λ = Im s − i Re s`.
pub(crate) fn whirl_speed(s: C64) -> C64 {
    C64::new(s.im, -s.re)
}

/// Modal assurance criterion of two complex shapes, `|aᴴ b|² / (|a|² |b|²)`: 1 for parallel
/// vectors, 0 for orthogonal ones (and for shapes of different lengths).
pub fn mac(a: &[C64], b: &[C64]) -> f64 {
    if a.len() != b.len() {
        return 0.0;
    }
    let dot: C64 = a.iter().zip(b).map(|(x, y)| x.conj() * y).sum();
    let na: f64 = a.iter().map(|x| x.norm_sqr()).sum();
    let nb: f64 = b.iter().map(|x| x.norm_sqr()).sum();
    if na == 0.0 || nb == 0.0 {
        0.0
    } else {
        dot.norm_sqr() / (na * nb)
    }
}
