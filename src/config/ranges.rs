//! The allowed range of every kind of number a configuration holds, in one table (the ranges
//! docs/config.md lists): wide enough for any rotor or spacecraft from a gyroscope to a space
//! station, narrow enough that no product of two of them overflows or vanishes in the models.
//! What a combination of values costs (samples, steps, memory) is checked apart, by
//! [`crate::numerics::budget`], before the work starts.

/// A kind of number in a configuration, with its unit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quantity {
    /// Mass, kg.
    Mass,
    /// Moment of inertia, kg m².
    Inertia,
    /// A positive length (bearing distances, chain length, joint lever arms), m.
    Length,
    /// A coordinate of a point or a position, m (either sign).
    Coordinate,
    /// Stiffness of a spring, N/m (zero: no spring).
    Stiffness,
    /// A bearing's stiffness, N/m (the fixed rotor needs one).
    BearingStiffness,
    /// Viscous damping, N s/m (zero: none).
    Damping,
    /// A spin speed or any angular rate, rad/s (either sign).
    AngularRate,
    /// A translational velocity, m/s (either sign).
    Velocity,
    /// An initial angle, rad (either sign).
    Angle,
    /// Unbalance eccentricity, m (zero: balanced).
    Eccentricity,
    /// Simulated time, s.
    Duration,
    /// Output sampling interval, s.
    SampleInterval,
    /// Relative tolerance of the integrator.
    RelTol,
    /// Absolute tolerance of the integrator (SI units of each state component).
    AbsTol,
    /// Rate of a sampled controller, Hz.
    ControlRate,
    /// A controller gain (N m, N m s/rad) or a torque, N m (zero: off).
    Gain,
    /// A spin rate over which a controller gain ramps in, rad/s (zero: no ramp).
    SpinRamp,
    /// A weight of a damper's QP (its effort and smoothing weights `rho`, `sigma`, relative to
    /// the unit weight of the target; zero: none).
    QpWeight,
    /// A torque of either sign, N m (a spin-up's torque: negative spins down).
    Torque,
    /// A force or a force limit, N (either sign).
    Force,
    /// The standard deviation of sensor noise (rad, rad/s, m, m/s; zero: none).
    Noise,
}

/// An allowed range: `min ..= max`, and 0 besides when `zero` is set.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Range {
    /// Smallest allowed value (of the magnitude when `min > 0` and `zero`).
    pub min: f64,
    /// Largest allowed value.
    pub max: f64,
    /// Whether 0 is allowed besides `min ..= max`.
    pub zero: bool,
    /// Unit, as written in docs/config.md.
    pub unit: &'static str,
}

impl Quantity {
    /// The allowed range of this kind of number.
    pub const fn range(self) -> Range {
        use Quantity::*;
        let (min, max, zero, unit) = match self {
            Mass => (1e-6, 1e9, false, "kg"),
            Inertia => (1e-12, 1e12, false, "kg m²"),
            Length => (1e-6, 1e4, false, "m"),
            Coordinate => (-1e4, 1e4, false, "m"),
            Stiffness => (1e-6, 1e12, true, "N/m"),
            BearingStiffness => (1e-6, 1e12, false, "N/m"),
            Damping => (1e-9, 1e9, true, "N s/m"),
            AngularRate => (-1e6, 1e6, false, "rad/s"),
            Velocity => (-1e4, 1e4, false, "m/s"),
            Angle => (-1e3, 1e3, false, "rad"),
            Eccentricity => (1e-12, 1.0, true, "m"),
            Duration => (1e-9, 1e6, false, "s"),
            SampleInterval => (1e-12, 1e6, false, "s"),
            RelTol => (1e-14, 0.1, false, ""),
            AbsTol => (1e-300, 1.0, false, ""),
            ControlRate => (1e-3, 1e6, false, "Hz"),
            Gain => (1e-12, 1e12, true, "N m"),
            SpinRamp => (1e-6, 1e6, true, "rad/s"),
            QpWeight => (1e-12, 1e6, true, ""),
            Torque => (-1e12, 1e12, false, "N m"),
            Force => (-1e9, 1e9, false, "N"),
            Noise => (1e-15, 1e3, true, ""),
        };
        Range {
            min,
            max,
            zero,
            unit,
        }
    }
}

impl Range {
    /// Whether `x` is allowed (never for NaN or an infinity).
    pub fn contains(&self, x: f64) -> bool {
        (self.zero && x == 0.0) || (self.min..=self.max).contains(&x)
    }

    /// The range as docs/config.md writes it, e.g. `0 or 1e-6 ..= 1e12 N/m`.
    pub fn describe(&self) -> String {
        let unit = if self.unit.is_empty() {
            String::new()
        } else {
            format!(" {}", self.unit)
        };
        let zero = if self.zero { "0 or " } else { "" };
        format!("{zero}{:e} ..= {:e}{unit}", self.min, self.max)
    }
}

/// A number as an error message shows it: as written for ordinary magnitudes, in exponent form
/// for huge or tiny ones (not 309 digits).
pub fn show(x: f64) -> String {
    let a = x.abs();
    if x == 0.0 || !x.is_finite() || (1e-4..1e15).contains(&a) {
        x.to_string()
    } else {
        format!("{x:e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_hold_their_ends_and_zero_only_where_allowed() {
        let k = Quantity::Stiffness.range();
        assert!(k.contains(0.0) && k.contains(1e-6) && k.contains(1e12));
        assert!(!k.contains(5e-324) && !k.contains(1.1e12) && !k.contains(-1.0));
        assert!(!k.contains(f64::NAN) && !k.contains(f64::INFINITY));
        let m = Quantity::Mass.range();
        assert!(!m.contains(0.0) && !m.contains(1e-300));
        assert_eq!(k.describe(), "0 or 1e-6 ..= 1e12 N/m");
        assert_eq!(show(1e308), "1e308");
        assert_eq!(show(20.5), "20.5");
        assert_eq!(show(5e-324), "5e-324");
    }

    #[test]
    fn no_product_of_two_extremes_overflows() {
        // the models multiply and divide pairs of these (k/m, c r²/J, m r² ω², ...)
        use Quantity::*;
        let all = [
            Mass,
            Inertia,
            Length,
            Coordinate,
            Stiffness,
            Damping,
            AngularRate,
            Velocity,
        ];
        for a in all {
            for b in all {
                for x in [a.range().min, a.range().max] {
                    for y in [b.range().min, b.range().max] {
                        for v in [x * y * y, x * x * y] {
                            assert!(
                                v.is_finite() && (v == 0.0 || v.abs() > 1e-200),
                                "{a:?} {b:?}"
                            );
                        }
                        if y != 0.0 {
                            assert!((x / y).is_finite());
                        }
                    }
                }
            }
        }
    }
}
