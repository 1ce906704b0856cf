//! The scalar type the mechanics is written over.
//!
//! Every right-hand side in freerotor is generic over [`Scalar`], implemented for `f64` (normal
//! use) and for `Complex<f64>` (the complex-step derivative, an exact numerical linearization:
//! `f'(x) = Im f(x + i h) / h` with `h = 1e-30`, free of cancellation error). Only analytic
//! operations (sums, products, quotients, sin, cos) appear in the mechanics, so the complex step
//! is exact to machine precision.

use nalgebra::{ComplexField, Matrix3, Vector3};
use num_complex::Complex64;

/// A field the equations of motion can be evaluated over (`f64` or `Complex<f64>`).
pub trait Scalar: ComplexField<RealField = f64> + Copy {
    /// Embeds a real constant.
    fn re(x: f64) -> Self;
    /// The real part (the value itself for `f64`).
    fn real_part(self) -> f64;
}

impl Scalar for f64 {
    #[inline(always)]
    fn re(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn real_part(self) -> f64 {
        self
    }
}

impl Scalar for Complex64 {
    #[inline(always)]
    fn re(x: f64) -> Self {
        Complex64::new(x, 0.0)
    }
    #[inline(always)]
    fn real_part(self) -> f64 {
        self.re
    }
}

/// Embeds a real vector.
#[inline(always)]
pub(crate) fn vre<T: Scalar>(v: &Vector3<f64>) -> Vector3<T> {
    Vector3::new(T::re(v.x), T::re(v.y), T::re(v.z))
}

/// The skew matrix `[v]×` with `[v]× w = v × w`.
#[inline(always)]
pub fn skew<T: Scalar>(v: &Vector3<T>) -> Matrix3<T> {
    let z = T::re(0.0);
    Matrix3::new(z, -v.z, v.y, v.z, z, -v.x, -v.y, v.x, z)
}

/// Cross product written out (nalgebra's `cross` needs a conjugation-free path for complex).
#[inline(always)]
pub fn cross<T: Scalar>(a: &Vector3<T>, b: &Vector3<T>) -> Vector3<T> {
    Vector3::new(
        a.y * b.z - a.z * b.y,
        a.z * b.x - a.x * b.z,
        a.x * b.y - a.y * b.x,
    )
}

/// Plain (non-conjugating) dot product.
#[inline(always)]
pub fn dot<T: Scalar>(a: &Vector3<T>, b: &Vector3<T>) -> T {
    a.x * b.x + a.y * b.y + a.z * b.z
}

/// Complex-step step size.
pub const COMPLEX_STEP: f64 = 1e-30;
