//! Vector algebra on 3-vectors of any [`Real`] (f32 for one env, [`F`] for a block of lanes):
//! rotation matrices from quaternions, products, cross and dot. All `#[inline(always)]`.

use std::ops::{Add, Mul, Sub};

use crate::simd::{F, Isa};

/// What the algebra needs of a number: f32 or a lane vector.
pub(crate) trait Real:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Mul<f32, Output = Self>
{
    /// `self * b + c` (fused where the lane vector's build has FMA; plain for f32).
    fn mul_add(self, b: Self, c: Self) -> Self;
    /// `self * b - c` (fused like `mul_add`).
    fn mul_sub(self, b: Self, c: Self) -> Self;
    /// `v` in every lane.
    fn splat(v: f32) -> Self;
}

impl Real for f32 {
    #[inline(always)]
    fn mul_add(self, b: f32, c: f32) -> f32 {
        self * b + c
    }
    #[inline(always)]
    fn mul_sub(self, b: f32, c: f32) -> f32 {
        self * b - c
    }
    #[inline(always)]
    fn splat(v: f32) -> f32 {
        v
    }
}

impl<I: Isa> Real for F<I> {
    #[inline(always)]
    fn mul_add(self, b: F<I>, c: F<I>) -> F<I> {
        F::mul_add(self, b, c)
    }
    #[inline(always)]
    fn mul_sub(self, b: F<I>, c: F<I>) -> F<I> {
        F::mul_sub(self, b, c)
    }
    #[inline(always)]
    fn splat(v: f32) -> F<I> {
        F::splat(v)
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
    // Products with the doubled components: every entry is then one add or subtract of two.
    let (x2, y2, z2) = (x * 2.0, y * 2.0, z * 2.0);
    let (xx, yy, zz) = (x * x2, y * y2, z * z2);
    let (xy, xz, yz) = (x * y2, x * z2, y * z2);
    let (wx, wy, wz) = (w * x2, w * y2, w * z2);
    let one = T::splat(1.0);
    [
        [one - (yy + zz), xy - wz, xz + wy],
        [xy + wz, one - (xx + zz), yz - wx],
        [xz - wy, yz + wx, one - (xx + yy)],
    ]
}

/// The third column of [`rotation`]: the body z axis in the world frame.
#[inline(always)]
pub(crate) fn body_z<T: Real>(q: [T; 4]) -> V3<T> {
    let [w, x, y, z] = q;
    let (x2, y2) = (x * 2.0, y * 2.0);
    [
        x2.mul_add(z, w * y2),
        y2.mul_sub(z, w * x2),
        T::splat(1.0) - x.mul_add(x2, y * y2),
    ]
}

/// R v.
#[inline(always)]
pub(crate) fn mul<T: Real>(r: &M3<T>, v: V3<T>) -> V3<T> {
    [dot(r[0], v), dot(r[1], v), dot(r[2], v)]
}

/// R^T v.
#[inline(always)]
pub(crate) fn mul_t<T: Real>(r: &M3<T>, v: V3<T>) -> V3<T> {
    [
        dot([r[0][0], r[1][0], r[2][0]], v),
        dot([r[0][1], r[1][1], r[2][1]], v),
        dot([r[0][2], r[1][2], r[2][2]], v),
    ]
}

/// a x b.
#[inline(always)]
pub(crate) fn cross<T: Real>(a: V3<T>, b: V3<T>) -> V3<T> {
    [
        a[1].mul_sub(b[2], a[2] * b[1]),
        a[2].mul_sub(b[0], a[0] * b[2]),
        a[0].mul_sub(b[1], a[1] * b[0]),
    ]
}

/// a . b.
#[inline(always)]
pub(crate) fn dot<T: Real>(a: V3<T>, b: V3<T>) -> T {
    a[2].mul_add(b[2], a[1].mul_add(b[1], a[0] * b[0]))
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
