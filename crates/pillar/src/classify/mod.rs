//! Pass one of the kernel: for a chunk of points, the range and a proposed pixel.
//!
//! Every instruction set fills the same [`Compacted`] lists, which hold only the points that can
//! change the image: a pixel with its range (float32 of the float64 range), or [`EXACT_PATH`]
//! with the point's row in the chunk (as the bits of the value) for a point whose approximate
//! angles lie within the margin of a bin edge. Points that are invalid or outside the grid are
//! dropped here, so pass two never writes to a spare pixel (a store chain that cost a third of
//! the kernel when it did).

mod avx2;
mod avx512;
mod scalar;

use crate::fast_angle::ANGLE_MARGIN;
use crate::grid::PillarGrid;

/// Points classified per call; small enough that the lists stay in L1.
pub(crate) const CHUNK: usize = 256;
/// Code of a point that takes the exact float64 path.
pub(crate) const EXACT_PATH: u32 = u32::MAX;
/// Range beyond which the approximate angles are not trusted (squares and reciprocal estimates
/// of the coordinates stay far from float32's limits below it): such points take the exact path.
pub(crate) const FAST_PATH_MAX_RANGE: f32 = 1e15;

/// The instruction sets pass one has an implementation for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Isa {
    Scalar,
    Avx2,
    Avx512,
}

impl Isa {
    /// The fastest one this CPU runs.
    pub(crate) fn best() -> Self {
        Self::available().last().copied().unwrap_or(Self::Scalar)
    }

    /// Every implementation this CPU runs, slowest first (tests compare them all).
    pub(crate) fn available() -> Vec<Self> {
        let mut isas = vec![Self::Scalar];
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                isas.push(Self::Avx2);
            }
            if std::arch::is_x86_feature_detected!("avx512f") {
                isas.push(Self::Avx512);
            }
        }
        isas
    }
}

/// The grid's constants in the form pass one needs them.
#[derive(Clone, Copy)]
pub(crate) struct FastBins {
    pub theta_min: f32,
    pub inv_dtheta: f32,
    pub phi_min: f32,
    pub inv_dphi: f32,
    pub n_theta: f32,
    pub n_phi: f32,
    pub columns: u32,
    /// Distance to a bin edge, in bins, under which a point takes the exact path.
    pub margin_theta: f32,
    pub margin_phi: f32,
    pub r_min: f64,
    /// Marks a dropped point inside pass one; never reaches pass two.
    pub dropped: u32,
    pub isa: Isa,
}

impl FastBins {
    pub(crate) fn new(g: &PillarGrid, isa: Isa) -> Self {
        // Rounding of (angle - min) * (1 / step) in float32 is a few ulps of the bin
        // coordinate, which is at most 2 pi / step + 2.
        let rounding =
            |step: f64| 8.0 * f32::EPSILON * ((2.0 * std::f64::consts::PI / step) as f32 + 2.0);
        Self {
            theta_min: g.theta_min as f32,
            inv_dtheta: (1.0 / g.dtheta) as f32,
            phi_min: g.phi_min as f32,
            inv_dphi: (1.0 / g.dphi) as f32,
            n_theta: g.n_theta() as f32,
            n_phi: g.n_phi() as f32,
            columns: g.n_theta() as u32,
            margin_theta: ANGLE_MARGIN / g.dtheta as f32 + rounding(g.dtheta),
            margin_phi: ANGLE_MARGIN / g.dphi as f32 + rounding(g.dphi),
            r_min: g.r_min,
            dropped: g.len() as u32,
            isa,
        }
    }
}

/// Pass one's output for one chunk: `codes[..len]` with `values[..len]`.
pub(crate) struct Compacted {
    pub codes: [u32; CHUNK],
    pub values: [f32; CHUNK],
}

impl Compacted {
    pub(crate) fn new() -> Self {
        Self {
            codes: [0; CHUNK],
            values: [0.0; CHUNK],
        }
    }
}

/// Classify `rows` (m <= CHUNK rows of `stride` floats) into `out`; returns the list length.
pub(crate) fn classify_chunk(
    fb: &FastBins,
    rows: &[f32],
    stride: usize,
    out: &mut Compacted,
) -> usize {
    debug_assert!(rows.len() <= CHUNK * stride && rows.len().is_multiple_of(stride));
    match fb.isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `avx512::classify_chunk` needs AVX-512F. Every `FastBins` of the crate gets
        // its `isa` from `Isa::best()` or an element of `Isa::available()`, which hold
        // `Isa::Avx512` only when `is_x86_feature_detected!("avx512f")` said this CPU has it.
        Isa::Avx512 => unsafe { avx512::classify_chunk(fb, rows, stride, out) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `avx2::classify_chunk` needs AVX2 and FMA; `fb.isa` is `Isa::Avx2` only when
        // it came from `Isa::best()` / `Isa::available()`, after both were detected (as above).
        Isa::Avx2 => unsafe { avx2::classify_chunk(fb, rows, stride, out) },
        _ => scalar::classify_chunk(fb, rows, stride, out),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud(n: usize) -> Vec<f32> {
        let mut s = 0x9E37_79B9_u64;
        (0..3 * n)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                ((s >> 40) as f32 / (1u64 << 24) as f32) * 24.0 - 12.0
            })
            .collect()
    }

    /// Every kept point has the exact pixel, none is lost, and the exact path stays rare, so
    /// that the image tests exercise the fast path and not only the fallback.
    #[test]
    fn every_isa_proposes_exact_pixels_and_rarely_falls_back() {
        let grid = PillarGrid::default();
        let data = cloud(CHUNK * 40);
        for isa in Isa::available() {
            let fb = FastBins::new(&grid, isa);
            let mut lists = Compacted::new();
            let (mut fast, mut exact, mut in_view) = (0, 0, 0);
            for rows in data.chunks(CHUNK * 3) {
                let len = classify_chunk(&fb, rows, 3, &mut lists);
                let mut expected: Vec<_> = rows
                    .chunks_exact(3)
                    .enumerate()
                    .filter_map(|(k, p)| {
                        grid.exact_bin_of_point([p[0], p[1], p[2]]).map(|b| (k, b))
                    })
                    .collect();
                in_view += expected.len();
                for (&code, &value) in lists.codes[..len].iter().zip(&lists.values[..len]) {
                    if code == EXACT_PATH {
                        exact += 1;
                        let k = value.to_bits() as usize;
                        expected.retain(|&(row, _)| row != k);
                    } else {
                        fast += 1;
                        let pos = expected
                            .iter()
                            .position(|&(_, (pixel, r))| pixel == code as usize && r == value)
                            .unwrap_or_else(|| {
                                panic!("{isa:?}: pixel {code} range {value} is not exact")
                            });
                        expected.remove(pos);
                    }
                }
                assert!(
                    expected.is_empty(),
                    "{isa:?} lost in-view points {expected:?}"
                );
            }
            assert!(in_view > 1000);
            assert!(
                exact * 100 < fast,
                "{isa:?}: {exact} exact-path points of {fast}"
            );
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn simd_atan2_stays_within_the_bound() {
        use std::arch::x86_64::*;
        let n = 1 << 16;
        let angles: Vec<f64> = (0..n)
            .map(|k| -std::f64::consts::PI + std::f64::consts::TAU * (k as f64 + 0.5) / n as f64)
            .collect();
        let ys: Vec<f32> = angles.iter().map(|a| (3.0 * a.sin()) as f32).collect();
        let xs: Vec<f32> = angles.iter().map(|a| (3.0 * a.cos()) as f32).collect();
        let check = |got: &[f32]| {
            for ((&y, &x), &g) in ys.iter().zip(&xs).zip(got) {
                let e = (f64::from(g) - f64::from(y).atan2(f64::from(x))).abs();
                let e = e.min((e - std::f64::consts::TAU).abs());
                assert!(
                    e < f64::from(crate::ATAN2_MAX_ERROR) / 4.0,
                    "atan2({y}, {x}) error {e}"
                );
            }
        };
        let isas = Isa::available();
        if isas.contains(&Isa::Avx2) {
            let mut got = vec![0f32; n];
            for k in (0..n).step_by(8) {
                // SAFETY: AVX2 + FMA are available (checked above); slices hold 8 floats at k.
                unsafe {
                    let v = avx2::atan2(
                        _mm256_loadu_ps(ys[k..].as_ptr()),
                        _mm256_loadu_ps(xs[k..].as_ptr()),
                    );
                    _mm256_storeu_ps(got[k..].as_mut_ptr(), v);
                }
            }
            check(&got);
        }
        if isas.contains(&Isa::Avx512) {
            let mut got = vec![0f32; n];
            for k in (0..n).step_by(16) {
                // SAFETY: AVX-512F is available (checked above); slices hold 16 floats at k.
                unsafe {
                    let v = avx512::atan2(
                        _mm512_loadu_ps(ys[k..].as_ptr()),
                        _mm512_loadu_ps(xs[k..].as_ptr()),
                    );
                    _mm512_storeu_ps(got[k..].as_mut_ptr(), v);
                }
            }
            check(&got);
        }
    }
}
