//! Vector algebra on 3-vectors of any [`Real`] (f32 for one env, [`F`] for a block of lanes):
//! rotation matrices from quaternions, products, cross and dot. All `#[inline(always)]`.

use std::ops::{Add, Mul, Sub};

use crate::simd::F;

/// What the algebra needs of a number: f32 or a lane vector.
pub(crate) trait Real:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Mul<f32, Output = Self>
{
    /// `1 - x`.
    fn one_minus(self) -> Self;
}

impl Real for f32 {
    #[inline(always)]
    fn one_minus(self) -> f32 {
        1.0 - self
    }
}

impl Real for F {
    #[inline(always)]
    fn one_minus(self) -> F {
        1.0 - self
    }
}

/// A 3-vector.
pub(crate) type V3<T = f32> = [T; 3];
/// A row-major 3x3 matrix.
pub(crate) type M3<T = f32> = [[T; 3]; 3];

/// The rotation matrix of a unit quaternion (w, x, y, z), world-from-body: column j is body
/// axis j in the world frame.
#[inline(always)]
pub(crate) fn rotation<T: Real>(q: [T; 4]) -> M3<T> {
    let [w, x, y, z] = q;
    let (xx, yy, zz) = (x * x, y * y, z * z);
    let (xy, xz, yz) = (x * y, x * z, y * z);
    let (wx, wy, wz) = (w * x, w * y, w * z);
    [
        [
            ((yy + zz) * 2.0).one_minus(),
            (xy - wz) * 2.0,
            (xz + wy) * 2.0,
        ],
        [
            (xy + wz) * 2.0,
            ((xx + zz) * 2.0).one_minus(),
            (yz - wx) * 2.0,
        ],
        [
            (xz - wy) * 2.0,
            (yz + wx) * 2.0,
            ((xx + yy) * 2.0).one_minus(),
        ],
    ]
}

/// The third column of [`rotation`]: the body z axis in the world frame.
#[inline(always)]
pub(crate) fn body_z<T: Real>(q: [T; 4]) -> V3<T> {
    let [w, x, y, z] = q;
    [
        (x * z + w * y) * 2.0,
        (y * z - w * x) * 2.0,
        ((x * x + y * y) * 2.0).one_minus(),
    ]
}

/// R v.
#[inline(always)]
pub(crate) fn mul<T: Real>(r: &M3<T>, v: V3<T>) -> V3<T> {
    [
        r[0][0] * v[0] + r[0][1] * v[1] + r[0][2] * v[2],
        r[1][0] * v[0] + r[1][1] * v[1] + r[1][2] * v[2],
        r[2][0] * v[0] + r[2][1] * v[1] + r[2][2] * v[2],
    ]
}

/// R^T v.
#[inline(always)]
pub(crate) fn mul_t<T: Real>(r: &M3<T>, v: V3<T>) -> V3<T> {
    [
        r[0][0] * v[0] + r[1][0] * v[1] + r[2][0] * v[2],
        r[0][1] * v[0] + r[1][1] * v[1] + r[2][1] * v[2],
        r[0][2] * v[0] + r[1][2] * v[1] + r[2][2] * v[2],
    ]
}

/// a x b.
#[inline(always)]
pub(crate) fn cross<T: Real>(a: V3<T>, b: V3<T>) -> V3<T> {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// a . b.
#[inline(always)]
pub(crate) fn dot<T: Real>(a: V3<T>, b: V3<T>) -> T {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `x` clamped to [lo, hi] with min/max (NaN-free inputs assumed).
#[inline(always)]
pub(crate) fn clamp(x: f32, lo: f32, hi: f32) -> f32 {
    x.max(lo).min(hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_of_a_yaw_quarter_turn_maps_x_to_y() {
        let h = std::f32::consts::FRAC_PI_4;
        let r = rotation([h.cos(), 0.0, 0.0, h.sin()]);
        let v = mul(&r, [1.0, 0.0, 0.0]);
        assert!((v[0]).abs() < 1e-6 && (v[1] - 1.0).abs() < 1e-6);
        let back = mul_t(&r, v);
        assert!((back[0] - 1.0).abs() < 1e-6 && back[1].abs() < 1e-6);
        assert_eq!(cross([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]), [0.0, 0.0, 1.0]);
    }
}
