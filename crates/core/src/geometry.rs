//! Rotations and frames: unit quaternions (w, x, y, z), rotation matrices, products, and the
//! Euler angles read off a quaternion. One copy for the dynamics (on lane vectors), the LiDAR
//! and the simulator (f32) and the safety filter (f64).
//!
//! Every function is generic over [`Real`], so the dynamics' SIMD lane vectors run the same
//! code as the scalar callers. The arithmetic of each function is fixed here once (which
//! products, in which order, which of them fused): results depend only on the number type.
//!
//! Conventions: a quaternion (w, x, y, z) rotates body vectors into the world frame; its
//! rotation matrix is row-major, column j being body axis j in the world frame. Frames are
//! FLU (x forward, y left, z up). Euler angles are ZYX (yaw about z, then pitch, then roll).

use std::ops::{Add, Mul, Sub};

/// What the algebra needs of a number: f32, f64 or a vector of lanes.
pub trait Real: Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> {
    /// `self * b + c`: fused where the type's build has FMA (lane vectors), two roundings for
    /// f32 and f64.
    fn mul_add(self, b: Self, c: Self) -> Self;
    /// `self * b - c` (fused like [`Real::mul_add`]).
    fn mul_sub(self, b: Self, c: Self) -> Self;
    /// `v` in every lane, of the same type and build as `self`.
    fn splat_like(self, v: f32) -> Self;
}

/// The scalar functions the Euler angles need (f32 and f64).
pub trait Float: Real + PartialOrd {
    /// Four-quadrant arctangent of `self / x`, rad.
    fn atan2(self, x: Self) -> Self;
    /// Arcsine, rad.
    fn asin(self) -> Self;
    /// `self` clamped to [lo, hi].
    fn clamp(self, lo: Self, hi: Self) -> Self;
    /// (sin, cos) of `self` rad.
    fn sin_cos(self) -> (Self, Self);
}

macro_rules! scalar {
    ($t:ty) => {
        impl Real for $t {
            #[inline(always)]
            fn mul_add(self, b: $t, c: $t) -> $t {
                self * b + c
            }
            #[inline(always)]
            fn mul_sub(self, b: $t, c: $t) -> $t {
                self * b - c
            }
            #[inline(always)]
            fn splat_like(self, v: f32) -> $t {
                <$t>::from(v)
            }
        }

        impl Float for $t {
            #[inline(always)]
            fn atan2(self, x: $t) -> $t {
                <$t>::atan2(self, x)
            }
            #[inline(always)]
            fn asin(self) -> $t {
                <$t>::asin(self)
            }
            #[inline(always)]
            fn clamp(self, lo: $t, hi: $t) -> $t {
                <$t>::clamp(self, lo, hi)
            }
            #[inline(always)]
            fn sin_cos(self) -> ($t, $t) {
                <$t>::sin_cos(self)
            }
        }
    };
}

scalar!(f32);
scalar!(f64);

/// A 3-vector.
pub type V3<T = f32> = [T; 3];
/// A row-major 3x3 matrix.
pub type M3<T = f32> = [[T; 3]; 3];

/// The rotation matrix of a unit quaternion (w, x, y, z), world-from-body: column j is body
/// axis j in the world frame. The quaternion is used as given (not normalised).
///
/// Entries are formed from the doubled components, so each is one add or subtract of two
/// products; in binary floating point this equals the textbook 1 - 2 (y^2 + z^2),
/// 2 (x y - w z), ... exactly (doubling is exact), barring overflow and subnormal products.
#[inline(always)]
pub fn rotation<T: Real>(q: [T; 4]) -> M3<T> {
    let [w, x, y, z] = q;
    let two = w.splat_like(2.0);
    let (x2, y2, z2) = (x * two, y * two, z * two);
    let (xx, yy, zz) = (x * x2, y * y2, z * z2);
    let (xy, xz, yz) = (x * y2, x * z2, y * z2);
    let (wx, wy, wz) = (w * x2, w * y2, w * z2);
    let one = w.splat_like(1.0);
    [
        [one - (yy + zz), xy - wz, xz + wy],
        [xy + wz, one - (xx + zz), yz - wx],
        [xz - wy, yz + wx, one - (xx + yy)],
    ]
}

/// The third column of [`rotation`]: the body z axis in the world frame (two of its entries
/// fused where the type fuses).
#[inline(always)]
pub fn body_z<T: Real>(q: [T; 4]) -> V3<T> {
    let [w, x, y, z] = q;
    let two = w.splat_like(2.0);
    let (x2, y2) = (x * two, y * two);
    [
        x2.mul_add(z, w * y2),
        y2.mul_sub(z, w * x2),
        w.splat_like(1.0) - x.mul_add(x2, y * y2),
    ]
}

/// The unit quaternion of a rotation by `yaw` rad about +z (a level attitude).
#[inline(always)]
pub fn yaw_quaternion<T: Float>(yaw: T) -> [T; 4] {
    let (sin, cos) = (yaw.splat_like(0.5) * yaw).sin_cos();
    let zero = yaw.splat_like(0.0);
    [cos, zero, zero, sin]
}

/// a . b = a2 b2 + (a1 b1 + a0 b0) (fused where the type fuses).
#[inline(always)]
pub fn dot<T: Real>(a: V3<T>, b: V3<T>) -> T {
    a[2].mul_add(b[2], a[1].mul_add(b[1], a[0] * b[0]))
}

/// R v.
#[inline(always)]
pub fn mul<T: Real>(r: &M3<T>, v: V3<T>) -> V3<T> {
    [dot(r[0], v), dot(r[1], v), dot(r[2], v)]
}

/// R^T v (for a rotation: the inverse rotation).
#[inline(always)]
pub fn mul_t<T: Real>(r: &M3<T>, v: V3<T>) -> V3<T> {
    [
        dot([r[0][0], r[1][0], r[2][0]], v),
        dot([r[0][1], r[1][1], r[2][1]], v),
        dot([r[0][2], r[1][2], r[2][2]], v),
    ]
}

/// The product A B (apply B, then A).
#[inline(always)]
pub fn compose<T: Real>(a: &M3<T>, b: &M3<T>) -> M3<T> {
    let column = |j: usize| [b[0][j], b[1][j], b[2][j]];
    let (c0, c1, c2) = (column(0), column(1), column(2));
    a.map(|row| [dot(row, c0), dot(row, c1), dot(row, c2)])
}

/// a x b (fused where the type fuses).
#[inline(always)]
pub fn cross<T: Real>(a: V3<T>, b: V3<T>) -> V3<T> {
    [
        a[1].mul_sub(b[2], a[2] * b[1]),
        a[2].mul_sub(b[0], a[0] * b[2]),
        a[0].mul_sub(b[1], a[1] * b[0]),
    ]
}

/// Roll and pitch (rad, ZYX Euler angles) of a unit quaternion (w, x, y, z), world-from-body;
/// the pitch's sine is clamped to [-1, 1] against rounding.
#[inline(always)]
pub fn roll_pitch<T: Float>(q: [T; 4]) -> (T, T) {
    let [w, x, y, z] = q;
    let (one, two) = (w.splat_like(1.0), w.splat_like(2.0));
    let roll = (two * (w * x + y * z)).atan2(one - two * (x * x + y * y));
    let pitch = Float::clamp(two * (w * y - z * x), w.splat_like(-1.0), one).asin();
    (roll, pitch)
}

/// Yaw (rad, ZYX Euler angle: the heading of the body x axis about +z) of a unit quaternion
/// (w, x, y, z), world-from-body.
#[inline(always)]
pub fn yaw<T: Float>(q: [T; 4]) -> T {
    let [w, x, y, z] = q;
    let (one, two) = (w.splat_like(1.0), w.splat_like(2.0));
    (two * (w * z + x * y)).atan2(one - two * (y * y + z * z))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The textbook matrix of a unit quaternion, in f64.
    fn textbook(q: [f64; 4]) -> M3<f64> {
        let [w, x, y, z] = q;
        [
            [
                1.0 - 2.0 * (y * y + z * z),
                2.0 * (x * y - w * z),
                2.0 * (x * z + w * y),
            ],
            [
                2.0 * (x * y + w * z),
                1.0 - 2.0 * (x * x + z * z),
                2.0 * (y * z - w * x),
            ],
            [
                2.0 * (x * z - w * y),
                2.0 * (y * z + w * x),
                1.0 - 2.0 * (x * x + y * y),
            ],
        ]
    }

    fn unit(q: [f64; 4]) -> [f64; 4] {
        let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        q.map(|v| v / n)
    }

    #[test]
    fn rotation_equals_the_textbook_formula_bit_for_bit() {
        for q in [
            [1.0, 0.0, 0.0, 0.0],
            [0.3, -0.2, 0.9, 0.1],
            [-0.7, 0.1, 0.1, 0.7],
            [0.5, 0.5, -0.5, 0.5],
            [1e-3, 0.999, 2e-7, -0.04],
        ] {
            let q = unit(q);
            assert_eq!(rotation(q), textbook(q), "q {q:?}");
            let m = rotation(q);
            assert_eq!(body_z(q), [m[0][2], m[1][2], m[2][2]]);
        }
    }

    #[test]
    fn a_yaw_quarter_turn_maps_x_to_y_and_back() {
        let q = yaw_quaternion(std::f32::consts::FRAC_PI_2);
        let r = rotation(q);
        let v = mul(&r, [1.0, 0.0, 0.0]);
        assert!(v[0].abs() < 1e-6 && (v[1] - 1.0).abs() < 1e-6 && v[2] == 0.0);
        let back = mul_t(&r, v);
        assert!((back[0] - 1.0).abs() < 1e-6 && back[1].abs() < 1e-6);
        assert!((yaw(q) - std::f32::consts::FRAC_PI_2).abs() < 1e-6);
        assert_eq!(roll_pitch(q), (0.0, 0.0));
    }

    #[test]
    fn compose_applies_the_right_factor_first() {
        let a = rotation(unit([0.9, 0.1, -0.3, 0.2]));
        let b = rotation(unit([0.2, 0.7, 0.1, -0.4]));
        let v = [0.3, -1.2, 2.0];
        let ab = mul(&compose(&a, &b), v);
        let a_of_b = mul(&a, mul(&b, v));
        for k in 0..3 {
            assert!((ab[k] - a_of_b[k]).abs() < 1e-12);
        }
    }

    #[test]
    fn euler_angles_of_known_rotations() {
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let (r, p) = roll_pitch([h, h, 0.0, 0.0]); // 90 deg about x
        assert!((r - std::f64::consts::FRAC_PI_2).abs() < 1e-12 && p.abs() < 1e-12);
        let (c, s) = (0.2f64.cos(), 0.2f64.sin()); // 0.4 rad about y
        let (r, p) = roll_pitch([c, 0.0, s, 0.0]);
        assert!(r.abs() < 1e-12 && (p - 0.4).abs() < 1e-12);
        assert!((yaw([c, 0.0, 0.0, -s]) + 0.4).abs() < 1e-12);
    }

    #[test]
    fn cross_and_dot_of_the_axes() {
        assert_eq!(cross([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]), [0.0, 0.0, 1.0]);
        assert_eq!(dot([1.0, 2.0, 3.0], [4.0, -5.0, 6.0]), 12.0);
    }
}
