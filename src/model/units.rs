//! Unit conversions shared by every layer: spin speeds in rpm and rad/s.

use std::f64::consts::PI;

/// rad/s of one rpm (`π / 30`).
pub const RAD_S_PER_RPM: f64 = PI / 30.0;

/// A speed in rpm as rad/s.
pub fn rpm_to_rad_s(rpm: f64) -> f64 {
    rpm * PI / 30.0
}

/// A speed in rad/s as rpm.
pub fn rad_s_to_rpm(rad_s: f64) -> f64 {
    rad_s * 30.0 / PI
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rpm_round_trip() {
        // one rounding in each of the product and the quotient
        assert!((rpm_to_rad_s(30.0) - PI).abs() <= 2.0 * f64::EPSILON * PI);
        assert!((rad_s_to_rpm(PI) - 30.0).abs() <= 2.0 * f64::EPSILON * 30.0);
        assert!((rpm_to_rad_s(9000.0) - 942.477_796_076_938).abs() < 1e-9);
        assert_eq!(RAD_S_PER_RPM, rpm_to_rad_s(1.0));
    }
}
