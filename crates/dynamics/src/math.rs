//! Vector algebra on 3-vectors of f32 (one env) or [`F`] (a block of lanes): the rotation and
//! frame algebra of [`asyncnav_core::geometry`], which [`F`] joins by implementing its
//! [`Real`] (fused multiply-adds in the AVX builds). All `#[inline(always)]`.

pub(crate) use asyncnav_core::geometry::{
    Real, V3, body_z, cross, dot, mul, mul_t, rotation, yaw_quaternion,
};

use crate::simd::{F, Isa};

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
    fn splat_like(self, v: f32) -> F<I> {
        F::splat(self.isa(), v)
    }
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

    #[test]
    fn lane_vectors_rotate_as_f32_does() {
        let isa = crate::simd::Scalar;
        let q = [0.9f32, 0.1, -0.3, 0.2];
        let lanes = q.map(|c| F::splat(isa, c));
        let (r, r1) = (rotation(lanes), rotation(q));
        for i in 0..3 {
            for j in 0..3 {
                assert!(r[i][j].lanes().iter().all(|&x| x == r1[i][j]));
            }
        }
    }
}
