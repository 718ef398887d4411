//! Pass one in AVX-512F, sixteen points per step, with the (x, y, z) rows of a 3-column cloud
//! de-interleaved in registers and the kept points compress-stored into the lists.
#![cfg(target_arch = "x86_64")]

use super::{CHUNK, Compacted, EXACT_PATH, FAST_PATH_MAX_RANGE, FastBins};
use crate::fast_angle::coefficients as atan_c;
use std::arch::x86_64::*;
use std::f32::consts::{FRAC_PI_2, PI};

const SIGN: i32 = i32::MIN;

#[inline]
#[target_feature(enable = "avx512f")]
fn and_not_sign(v: __m512) -> __m512 {
    _mm512_castsi512_ps(_mm512_andnot_si512(
        _mm512_set1_epi32(SIGN),
        _mm512_castps_si512(v),
    ))
}

/// Lanes whose sign bit is set (so -0.0 counts as negative, as in libm's atan2).
#[inline]
#[target_feature(enable = "avx512f")]
fn sign_mask(v: __m512) -> __mmask16 {
    _mm512_cmplt_epi32_mask(_mm512_castps_si512(v), _mm512_setzero_si512())
}

/// 1 / h to about 28 bits (14-bit estimate, one Newton step); wrong for |h| > 2^126, which
/// the caller sends to the exact path.
#[inline]
#[target_feature(enable = "avx512f")]
fn recip(h: __m512) -> __m512 {
    let r = _mm512_rcp14_ps(h);
    _mm512_mul_ps(r, _mm512_fnmadd_ps(h, r, _mm512_set1_ps(2.0)))
}

/// sqrt(s) by the reciprocal square root and one Newton step; NaN for s = 0 (exact path).
#[inline]
#[target_feature(enable = "avx512f")]
fn sqrt_fast(s: __m512) -> __m512 {
    let r = _mm512_rsqrt14_ps(s);
    let half_s_r = _mm512_mul_ps(_mm512_mul_ps(_mm512_set1_ps(0.5), s), r);
    let r = _mm512_mul_ps(r, _mm512_fnmadd_ps(half_s_r, r, _mm512_set1_ps(1.5)));
    _mm512_mul_ps(s, r)
}

/// atan2(y, x) as `fast_angle::atan2_approx`, sixteen lanes.
#[inline]
#[target_feature(enable = "avx512f")]
pub(crate) fn atan2(y: __m512, x: __m512) -> __m512 {
    let ax = and_not_sign(x);
    let ay = and_not_sign(y);
    let hi = _mm512_max_ps(ax, ay);
    let lo = _mm512_min_ps(ax, ay);
    let t = _mm512_mul_ps(
        lo,
        recip(_mm512_max_ps(hi, _mm512_set1_ps(f32::MIN_POSITIVE))),
    );
    let s = _mm512_mul_ps(t, t);
    let mut p = _mm512_set1_ps(atan_c::C11);
    for c in [atan_c::C9, atan_c::C7, atan_c::C5, atan_c::C3, atan_c::C1] {
        p = _mm512_fmadd_ps(p, s, _mm512_set1_ps(c));
    }
    let p = _mm512_mul_ps(p, t);
    let steep = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(ay, ax);
    let a = _mm512_mask_blend_ps(steep, p, _mm512_sub_ps(_mm512_set1_ps(FRAC_PI_2), p));
    let a = _mm512_mask_blend_ps(sign_mask(x), a, _mm512_sub_ps(_mm512_set1_ps(PI), a));
    let y_sign = _mm512_and_si512(_mm512_castps_si512(y), _mm512_set1_epi32(SIGN));
    _mm512_castsi512_ps(_mm512_xor_si512(_mm512_castps_si512(a), y_sign))
}

/// Proposed bin along one axis: (bin, "far from an edge" mask, "inside the grid" mask).
#[inline]
#[target_feature(enable = "avx512f")]
fn axis(
    angle: __m512,
    min: f32,
    inv_step: f32,
    n: f32,
    margin: f32,
) -> (__m512, __mmask16, __mmask16) {
    let f = _mm512_mul_ps(
        _mm512_sub_ps(angle, _mm512_set1_ps(min)),
        _mm512_set1_ps(inv_step),
    );
    let bin = _mm512_roundscale_ps::<{ _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC }>(f);
    let frac = _mm512_sub_ps(f, bin);
    let sure = _mm512_cmp_ps_mask::<_CMP_GE_OQ>(frac, _mm512_set1_ps(margin))
        & _mm512_cmp_ps_mask::<_CMP_LE_OQ>(frac, _mm512_set1_ps(1.0 - margin));
    let inside = _mm512_cmp_ps_mask::<_CMP_GE_OQ>(bin, _mm512_setzero_ps())
        & _mm512_cmp_ps_mask::<_CMP_LT_OQ>(bin, _mm512_set1_ps(n));
    (bin, sure, inside)
}

/// Float64 range (rounded to float32) of eight points and their validity mask.
#[inline]
#[target_feature(enable = "avx512f")]
fn range8(x: __m256, y: __m256, z: __m256, r_min: f64) -> (__m256, __mmask8) {
    let (x, y, z) = (_mm512_cvtps_pd(x), _mm512_cvtps_pd(y), _mm512_cvtps_pd(z));
    // Separate mul and add, no FMA: the same rounding as the float64 reference.
    let r2 = _mm512_add_pd(
        _mm512_add_pd(_mm512_mul_pd(x, x), _mm512_mul_pd(y, y)),
        _mm512_mul_pd(z, z),
    );
    let r = _mm512_sqrt_pd(r2);
    let valid = _mm512_cmp_pd_mask::<_CMP_GE_OQ>(r, _mm512_set1_pd(r_min))
        & _mm512_cmp_pd_mask::<_CMP_GT_OQ>(r, _mm512_setzero_pd())
        & _mm512_cmp_pd_mask::<_CMP_LT_OQ>(r, _mm512_set1_pd(f64::INFINITY));
    (_mm512_cvtpd_ps(r), valid)
}

#[inline]
#[target_feature(enable = "avx512f")]
fn halves(v: __m512) -> (__m256, __m256) {
    let lo = _mm512_castps512_ps256(v);
    let hi = _mm256_castpd_ps(_mm512_extractf64x4_pd::<1>(_mm512_castps_pd(v)));
    (lo, hi)
}

/// Append the kept lanes of sixteen points (base row `base`) to the lists.
#[inline]
#[target_feature(enable = "avx512f")]
fn classify16(
    fb: &FastBins,
    x: __m512,
    y: __m512,
    z: __m512,
    base: u32,
    out: &mut Compacted,
    len: &mut usize,
) {
    let (xl, xh) = halves(x);
    let (yl, yh) = halves(y);
    let (zl, zh) = halves(z);
    let (rl, vl) = range8(xl, yl, zl, fb.r_min);
    let (rh, vh) = range8(xh, yh, zh, fb.r_min);
    let r = _mm512_castpd_ps(_mm512_insertf64x4::<1>(
        _mm512_castps_pd(_mm512_castps256_ps512(rl)),
        _mm256_castps_pd(rh),
    ));
    let valid: __mmask16 = u16::from(vl) | (u16::from(vh) << 8);
    let rho = sqrt_fast(_mm512_fmadd_ps(x, x, _mm512_mul_ps(y, y)));
    let (col, sure_c, in_c) = axis(
        atan2(y, x),
        fb.theta_min,
        fb.inv_dtheta,
        fb.n_theta,
        fb.margin_theta,
    );
    let (row, sure_r, in_r) = axis(
        atan2(rho, z),
        fb.phi_min,
        fb.inv_dphi,
        fb.n_phi,
        fb.margin_phi,
    );
    // Far from the origin the reciprocal estimates fail (see `recip`): exact path.
    let sure =
        sure_c & sure_r & _mm512_cmp_ps_mask::<_CMP_LT_OQ>(r, _mm512_set1_ps(FAST_PATH_MAX_RANGE));
    let fast = valid & sure & in_c & in_r;
    let exact = valid & !sure;
    // row * columns + col is an exact small integer in float32 for pixels inside.
    let pixel = _mm512_cvttps_epi32(_mm512_fmadd_ps(row, _mm512_set1_ps(fb.columns as f32), col));
    let rows = _mm512_add_epi32(
        _mm512_set1_epi32(base as i32),
        _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15),
    );
    let code = _mm512_mask_blend_epi32(exact, pixel, _mm512_set1_epi32(EXACT_PATH as i32));
    let value = _mm512_mask_blend_ps(exact, r, _mm512_castsi512_ps(rows));
    let keep = fast | exact;
    let slots = &mut out.codes[*len..*len + 16];
    let values = &mut out.values[*len..*len + 16];
    // SAFETY: both destinations are 16 lanes long (len <= the block's first row <= CHUNK - 16,
    // so the slices exist); compress-store writes popcount(keep) <= 16 of them.
    unsafe {
        _mm512_mask_compressstoreu_epi32(slots.as_mut_ptr().cast(), keep, code);
        _mm512_mask_compressstoreu_ps(values.as_mut_ptr().cast(), keep, value);
    }
    *len += keep.count_ones() as usize;
}

/// Permutation indices that de-interleave a 3-column block: lane l takes float 3 l + offset,
/// first from the pair (a, b) (floats 0..32), then the lanes past b from c.
const fn deinterleave_indices(offset: i32) -> [[i32; 16]; 2] {
    let mut idx = [[0i32; 16]; 2];
    let mut lane = 0;
    while lane < 16 {
        let g = 3 * lane as i32 + offset;
        idx[0][lane] = if g < 32 { g } else { 0 };
        idx[1][lane] = if g < 32 { lane as i32 } else { 16 + g - 32 };
        lane += 1;
    }
    idx
}

const DEINTERLEAVE: [[[i32; 16]; 2]; 3] = [
    deinterleave_indices(0),
    deinterleave_indices(1),
    deinterleave_indices(2),
];

#[inline]
#[target_feature(enable = "avx512f")]
fn deinterleave(a: __m512, b: __m512, c: __m512, column: usize) -> __m512 {
    let [first, second] = &DEINTERLEAVE[column];
    // SAFETY: both index arrays hold 16 i32, one 512-bit unaligned load each.
    let (i1, i2) = unsafe {
        (
            _mm512_loadu_si512(first.as_ptr().cast()),
            _mm512_loadu_si512(second.as_ptr().cast()),
        )
    };
    _mm512_permutex2var_ps(_mm512_permutex2var_ps(a, i1, b), i2, c)
}

#[target_feature(enable = "avx512f")]
pub(super) fn classify_chunk(
    fb: &FastBins,
    rows: &[f32],
    stride: usize,
    out: &mut Compacted,
) -> usize {
    let m = rows.len() / stride;
    let mut len = 0;
    let mut k = 0;
    if stride == 3 {
        while k + 16 <= m {
            let block: &[f32; 48] = rows[3 * k..3 * k + 48].try_into().expect("48 floats");
            // SAFETY: `block` holds 48 floats, three 512-bit unaligned loads.
            let (a, b, c) = unsafe {
                let p = block.as_ptr();
                (
                    _mm512_loadu_ps(p),
                    _mm512_loadu_ps(p.add(16)),
                    _mm512_loadu_ps(p.add(32)),
                )
            };
            let (x, y, z) = (
                deinterleave(a, b, c, 0),
                deinterleave(a, b, c, 1),
                deinterleave(a, b, c, 2),
            );
            classify16(fb, x, y, z, k as u32, out, &mut len);
            k += 16;
        }
    }
    // Other strides and the tail: gather 16 rows at a time, zero-padded (a zero point is dropped).
    while k < m {
        let mut xyz = [[0f32; 16]; 3];
        for (lane, row) in rows[k * stride..].chunks_exact(stride).take(16).enumerate() {
            xyz[0][lane] = row[0];
            xyz[1][lane] = row[1];
            xyz[2][lane] = row[2];
        }
        // SAFETY: each array holds 16 floats, one 512-bit unaligned load.
        let (x, y, z) = unsafe {
            (
                _mm512_loadu_ps(xyz[0].as_ptr()),
                _mm512_loadu_ps(xyz[1].as_ptr()),
                _mm512_loadu_ps(xyz[2].as_ptr()),
            )
        };
        classify16(fb, x, y, z, k as u32, out, &mut len);
        k += 16;
    }
    debug_assert!(len <= CHUNK);
    len
}
