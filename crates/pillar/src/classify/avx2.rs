//! Pass one in AVX2 + FMA, eight points per step: the computation of `scalar::classify_point`
//! (the compiler does not vectorise that loop by itself: the mixed float64/float32 selects
//! defeat it).
#![cfg(target_arch = "x86_64")]

use super::scalar::push;
use super::{CHUNK, Compacted, EXACT_PATH, FAST_PATH_MAX_RANGE, FastBins};
use crate::fast_angle::coefficients as atan_c;
use std::arch::x86_64::*;
use std::f32::consts::{FRAC_PI_2, PI};

/// 1 / h to about 23 bits: the reciprocal estimate plus one Newton step, off the divider.
/// Wrong for |h| > 2^126, which the caller sends to the exact path.
#[inline]
#[target_feature(enable = "avx2,fma")]
fn recip(h: __m256) -> __m256 {
    let r = _mm256_rcp_ps(h);
    _mm256_mul_ps(r, _mm256_fnmadd_ps(h, r, _mm256_set1_ps(2.0)))
}

/// sqrt(s) to about 23 bits by the reciprocal square root and one Newton step; NaN for s = 0
/// or subnormal s, which then takes the exact path.
#[inline]
#[target_feature(enable = "avx2,fma")]
fn sqrt_fast(s: __m256) -> __m256 {
    let r = _mm256_rsqrt_ps(s);
    let half_s_r = _mm256_mul_ps(_mm256_mul_ps(_mm256_set1_ps(0.5), s), r);
    let r = _mm256_mul_ps(r, _mm256_fnmadd_ps(half_s_r, r, _mm256_set1_ps(1.5)));
    _mm256_mul_ps(s, r)
}

/// atan2(y, x) as `fast_angle::atan2_approx`, eight lanes.
#[inline]
#[target_feature(enable = "avx2,fma")]
pub(crate) fn atan2(y: __m256, x: __m256) -> __m256 {
    let sign = _mm256_set1_ps(-0.0);
    let ax = _mm256_andnot_ps(sign, x);
    let ay = _mm256_andnot_ps(sign, y);
    let hi = _mm256_max_ps(ax, ay);
    let lo = _mm256_min_ps(ax, ay);
    let t = _mm256_mul_ps(
        lo,
        recip(_mm256_max_ps(hi, _mm256_set1_ps(f32::MIN_POSITIVE))),
    );
    let s = _mm256_mul_ps(t, t);
    let mut p = _mm256_set1_ps(atan_c::C11);
    for c in [atan_c::C9, atan_c::C7, atan_c::C5, atan_c::C3, atan_c::C1] {
        p = _mm256_fmadd_ps(p, s, _mm256_set1_ps(c));
    }
    let p = _mm256_mul_ps(p, t);
    let steep = _mm256_cmp_ps::<_CMP_GT_OQ>(ay, ax);
    let a = _mm256_blendv_ps(p, _mm256_sub_ps(_mm256_set1_ps(FRAC_PI_2), p), steep);
    // blendv selects on the sign bit, so x = -0.0 counts as negative, as in libm.
    let a = _mm256_blendv_ps(a, _mm256_sub_ps(_mm256_set1_ps(PI), a), x);
    _mm256_xor_ps(a, _mm256_and_ps(y, sign))
}

/// Proposed bin along one axis: (bin, "far from an edge" mask, "inside the grid" mask).
#[inline]
#[target_feature(enable = "avx2,fma")]
fn axis(angle: __m256, min: f32, inv_step: f32, n: f32, margin: f32) -> (__m256, __m256, __m256) {
    let f = _mm256_mul_ps(
        _mm256_sub_ps(angle, _mm256_set1_ps(min)),
        _mm256_set1_ps(inv_step),
    );
    let bin = _mm256_floor_ps(f);
    let frac = _mm256_sub_ps(f, bin);
    let sure = _mm256_and_ps(
        _mm256_cmp_ps::<_CMP_GE_OQ>(frac, _mm256_set1_ps(margin)),
        _mm256_cmp_ps::<_CMP_LE_OQ>(frac, _mm256_set1_ps(1.0 - margin)),
    );
    let inside = _mm256_and_ps(
        _mm256_cmp_ps::<_CMP_GE_OQ>(bin, _mm256_setzero_ps()),
        _mm256_cmp_ps::<_CMP_LT_OQ>(bin, _mm256_set1_ps(n)),
    );
    (bin, sure, inside)
}

/// Range in float64 (as the reference computes it) rounded to float32, or -1 where the point
/// is invalid (non-finite, r < r_min or r = 0).
#[inline]
#[target_feature(enable = "avx2,fma")]
fn range_or_invalid(x: __m128, y: __m128, z: __m128, r_min: f64) -> __m128 {
    let (x, y, z) = (_mm256_cvtps_pd(x), _mm256_cvtps_pd(y), _mm256_cvtps_pd(z));
    // Separate mul and add, no FMA: the same rounding as the float64 reference.
    let r2 = _mm256_add_pd(
        _mm256_add_pd(_mm256_mul_pd(x, x), _mm256_mul_pd(y, y)),
        _mm256_mul_pd(z, z),
    );
    let r = _mm256_sqrt_pd(r2);
    let valid = _mm256_and_pd(
        _mm256_and_pd(
            _mm256_cmp_pd::<_CMP_GE_OQ>(r, _mm256_set1_pd(r_min)),
            _mm256_cmp_pd::<_CMP_GT_OQ>(r, _mm256_setzero_pd()),
        ),
        _mm256_cmp_pd::<_CMP_LT_OQ>(r, _mm256_set1_pd(f64::INFINITY)),
    );
    _mm256_cvtpd_ps(_mm256_blendv_pd(_mm256_set1_pd(-1.0), r, valid))
}

/// Codes and ranges of eight points.
#[inline]
#[target_feature(enable = "avx2,fma")]
fn classify8(fb: &FastBins, x: __m256, y: __m256, z: __m256) -> (__m256, __m256) {
    let lo = |v: __m256| _mm256_castps256_ps128(v);
    let hi = |v: __m256| _mm256_extractf128_ps::<1>(v);
    let r = _mm256_set_m128(
        range_or_invalid(hi(x), hi(y), hi(z), fb.r_min),
        range_or_invalid(lo(x), lo(y), lo(z), fb.r_min),
    );
    let valid = _mm256_cmp_ps::<_CMP_GE_OQ>(r, _mm256_setzero_ps());
    let rho = sqrt_fast(_mm256_fmadd_ps(x, x, _mm256_mul_ps(y, y)));
    let theta = atan2(y, x);
    let phi = atan2(rho, z);
    let (col, sure_c, in_c) = axis(
        theta,
        fb.theta_min,
        fb.inv_dtheta,
        fb.n_theta,
        fb.margin_theta,
    );
    let (row, sure_r, in_r) = axis(phi, fb.phi_min, fb.inv_dphi, fb.n_phi, fb.margin_phi);
    // Far from the origin the reciprocal estimates fail (see `recip`): exact path.
    let sure = _mm256_and_ps(
        _mm256_and_ps(sure_c, sure_r),
        _mm256_cmp_ps::<_CMP_LT_OQ>(r, _mm256_set1_ps(FAST_PATH_MAX_RANGE)),
    );
    let inside = _mm256_and_ps(in_c, in_r);
    // row * columns + col is an exact small integer in float32 for pixels inside.
    let pixel = _mm256_castsi256_ps(_mm256_cvttps_epi32(_mm256_fmadd_ps(
        row,
        _mm256_set1_ps(fb.columns as f32),
        col,
    )));
    let dropped = _mm256_castsi256_ps(_mm256_set1_epi32(fb.dropped as i32));
    let exact = _mm256_castsi256_ps(_mm256_set1_epi32(EXACT_PATH as i32));
    let code = _mm256_blendv_ps(dropped, pixel, inside);
    let code = _mm256_blendv_ps(exact, code, sure);
    (_mm256_blendv_ps(dropped, code, valid), r)
}

#[target_feature(enable = "avx2,fma")]
pub(super) fn classify_chunk(
    fb: &FastBins,
    rows: &[f32],
    stride: usize,
    out: &mut Compacted,
) -> usize {
    // Structure of arrays, zero-padded to a multiple of 8: a zero point is invalid and dropped.
    let mut xyz = [[0f32; CHUNK]; 3];
    let m = rows.len() / stride;
    for (k, row) in rows.chunks_exact(stride).take(CHUNK).enumerate() {
        xyz[0][k] = row[0];
        xyz[1][k] = row[1];
        xyz[2][k] = row[2];
    }
    let mut len = 0;
    for k in (0..m.div_ceil(8) * 8).step_by(8) {
        let lanes = |a: &[f32; CHUNK]| -> __m256 {
            let eight: &[f32; 8] = a[k..k + 8].try_into().expect("CHUNK is a multiple of 8");
            // SAFETY: `eight` holds exactly the 8 floats an unaligned 256-bit load reads.
            unsafe { _mm256_loadu_ps(eight.as_ptr()) }
        };
        let (code, r) = classify8(fb, lanes(&xyz[0]), lanes(&xyz[1]), lanes(&xyz[2]));
        let mut codes = [0u32; 8];
        let mut ranges = [0f32; 8];
        // SAFETY: each destination holds exactly 8 lanes of 4 bytes.
        unsafe {
            _mm256_storeu_ps(codes.as_mut_ptr().cast::<f32>(), code);
            _mm256_storeu_ps(ranges.as_mut_ptr(), r);
        }
        for lane in 0..8 {
            push(out, &mut len, fb, k + lane, codes[lane], ranges[lane]);
        }
    }
    len
}
