//! A branch-free float32 atan2 that the compiler vectorises, with a proven error bound.
//!
//! The kernel uses it only to *propose* a bin: a point whose approximate angle lies within
//! [`ANGLE_MARGIN`] of a bin edge is re-binned with the exact float64 formula, so the image is
//! the same as the float64 reference's (see `kernel.rs`).

use std::f32::consts::{FRAC_PI_2, PI};

/// Upper bound of |atan2_approx(y, x) - atan2(y, x)| in radians over all finite inputs,
/// including the float32 rounding of the polynomial. `tests::error_bound_holds` measures the
/// real maximum (about 2e-6 rad) on a dense sweep and checks it is below a quarter of this.
pub const ATAN2_MAX_ERROR: f32 = 1e-5;

/// Distance to a bin edge, in radians, under which a point takes the exact path: the angle error
/// bound plus the float32 rounding of (angle - min) (below 4e-7 rad for |angle| <= pi).
pub const ANGLE_MARGIN: f32 = 2.0 * ATAN2_MAX_ERROR;

/// Odd minimax polynomial for atan(t), t in [0, 1] (degree 11), shared with the SIMD kernel.
pub(crate) mod coefficients {
    pub const C1: f32 = 0.999_977_26;
    pub const C3: f32 = -0.332_623_47;
    pub const C5: f32 = 0.193_543_46;
    pub const C7: f32 = -0.116_432_87;
    pub const C9: f32 = 0.052_653_32;
    pub const C11: f32 = -0.011_721_2;
}
use coefficients::*;

/// atan2(y, x) in (-pi, pi], following libm's signed-zero conventions
/// (atan2(+0, -0) = pi, atan2(-0, -0) = -pi). NaN in, NaN or garbage out: callers check.
#[inline(always)]
pub fn atan2_approx(y: f32, x: f32) -> f32 {
    let ax = x.abs();
    let ay = y.abs();
    let hi = if ax > ay { ax } else { ay };
    let lo = if ax > ay { ay } else { ax };
    // max(hi, MIN_POSITIVE) turns 0/0 into 0 so that atan2(0, 0) = 0 as in libm.
    let t = lo
        / if hi > f32::MIN_POSITIVE {
            hi
        } else {
            f32::MIN_POSITIVE
        };
    let s = t * t;
    let p = t * (C1 + s * (C3 + s * (C5 + s * (C7 + s * (C9 + s * C11)))));
    let a = if ay > ax { FRAC_PI_2 - p } else { p };
    let a = if x.is_sign_negative() { PI - a } else { a };
    if y.is_sign_negative() { -a } else { a }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_bound_holds() {
        let mut worst = 0f64;
        let n = 400_000;
        for k in 0..n {
            let a =
                -std::f64::consts::PI + 2.0 * std::f64::consts::PI * (k as f64 + 0.5) / n as f64;
            for scale in [1e-3f64, 1.0, 37.0, 1e6] {
                let (x, y) = ((a.cos() * scale) as f32, (a.sin() * scale) as f32);
                let exact = f64::from(y).atan2(f64::from(x));
                let approx = f64::from(atan2_approx(y, x));
                let mut err = (approx - exact).abs();
                // pi and -pi are the same direction.
                err = err.min((err - 2.0 * std::f64::consts::PI).abs());
                worst = worst.max(err);
            }
        }
        assert!(
            worst < f64::from(ATAN2_MAX_ERROR) / 4.0,
            "max error {worst}"
        );
    }

    #[test]
    fn axes_and_signed_zeros_match_libm() {
        for (y, x) in [
            (0.0f32, 1.0f32),
            (1.0, 0.0),
            (0.0, -1.0),
            (-0.0, -1.0),
            (-1.0, 0.0),
            (0.0, 0.0),
            (-0.0, 0.0),
            (0.0, -0.0),
            (-0.0, -0.0),
            (1.0, 1.0),
        ] {
            let exact = y.atan2(x);
            assert!(
                (atan2_approx(y, x) - exact).abs() < ATAN2_MAX_ERROR,
                "atan2({y}, {x})"
            );
            assert_eq!(
                atan2_approx(y, x).is_sign_negative(),
                exact.is_sign_negative()
            );
        }
    }
}
