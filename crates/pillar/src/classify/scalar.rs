//! Pass one in plain Rust: the definition the SIMD versions follow, and the fallback.

use super::{CHUNK, Compacted, EXACT_PATH, FAST_PATH_MAX_RANGE, FastBins};
use crate::fast_angle::atan2_approx;

/// Range and code of one point: a pixel, [`EXACT_PATH`], or `fb.dropped`.
#[inline(always)]
pub(crate) fn classify_point(fb: &FastBins, x: f32, y: f32, z: f32) -> (u32, f32) {
    let (xd, yd, zd) = (f64::from(x), f64::from(y), f64::from(z));
    // Separate mul and add as in the float64 reference; comparisons are false for NaN.
    let r = (xd * xd + yd * yd + zd * zd).sqrt();
    let valid = (r >= fb.r_min) & (r > 0.0) & (r < f64::INFINITY);
    let rho = (x * x + y * y).sqrt();
    let theta = atan2_approx(y, x);
    let phi = atan2_approx(rho, z);
    let fi = (theta - fb.theta_min) * fb.inv_dtheta;
    let fj = (phi - fb.phi_min) * fb.inv_dphi;
    let (col, row) = (fi.floor(), fj.floor());
    let (frac_i, frac_j) = (fi - col, fj - row);
    let sure = (frac_i >= fb.margin_theta)
        & (frac_i <= 1.0 - fb.margin_theta)
        & (frac_j >= fb.margin_phi)
        & (frac_j <= 1.0 - fb.margin_phi)
        & (r < f64::from(FAST_PATH_MAX_RANGE));
    let inside = (col >= 0.0) & (col < fb.n_theta) & (row >= 0.0) & (row < fb.n_phi);
    let pixel = (row as u32)
        .wrapping_mul(fb.columns)
        .wrapping_add(col as u32);
    let code = if inside { pixel } else { fb.dropped };
    let code = if sure { code } else { EXACT_PATH };
    let code = if valid { code } else { fb.dropped };
    (code, r as f32)
}

pub(super) fn classify_chunk(
    fb: &FastBins,
    rows: &[f32],
    stride: usize,
    out: &mut Compacted,
) -> usize {
    let mut len = 0;
    for (k, row) in rows.chunks_exact(stride).take(CHUNK).enumerate() {
        let (code, r) = classify_point(fb, row[0], row[1], row[2]);
        push(out, &mut len, fb, k, code, r);
    }
    len
}

/// Append (code, value) unless the point is dropped, without a branch: the slot is always
/// written and the length only advances for a kept point.
#[inline(always)]
pub(super) fn push(
    out: &mut Compacted,
    len: &mut usize,
    fb: &FastBins,
    k: usize,
    code: u32,
    r: f32,
) {
    out.codes[*len] = code;
    out.values[*len] = if code == EXACT_PATH {
        f32::from_bits(k as u32)
    } else {
        r
    };
    *len += usize::from(code != fb.dropped);
}
