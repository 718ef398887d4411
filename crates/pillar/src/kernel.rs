//! The pillarize kernel: min range per angular bin (paper Eq. 2), exact to the float64 formula.
//!
//! Two passes per chunk of points. Pass one (vectorised, AVX2 when the CPU has it) computes the
//! range in float64 and proposes a bin from float32 approximate angles; a point whose proposed
//! angles lie within [`ANGLE_MARGIN`] of a bin edge is marked for the exact path. Pass two
//! scatters `min` into the image, re-binning the marked points with the float64 formula. The
//! image therefore equals the float64 reference's for every point, not only those far from edges.

use std::cell::RefCell;

use rayon::prelude::*;

use crate::error::PillarError;
use crate::fast_angle::{ANGLE_MARGIN, atan2_approx};
use crate::grid::PillarGrid;

/// Points handled per pass; small enough that the scratch stays in L1.
const CHUNK: usize = 256;
/// Code of a point that takes the exact float64 path.
const EXACT_PATH: u32 = u32::MAX;

/// A borrowed point cloud: `data` holds N rows of `stride` float32 values, x, y, z first
/// (body frame, metres); further columns are ignored.
#[derive(Debug, Clone, Copy)]
pub struct CloudView<'a> {
    data: &'a [f32],
    stride: usize,
}

impl<'a> CloudView<'a> {
    /// Check the layout: `stride >= 3` and `data.len()` a multiple of `stride`.
    pub fn new(data: &'a [f32], stride: usize) -> Result<Self, PillarError> {
        if stride < 3 {
            return Err(PillarError::BadCloud(format!("got {stride} columns")));
        }
        if data.len() % stride != 0 {
            return Err(PillarError::BadCloud(format!(
                "got {} values, not a multiple of {stride} columns",
                data.len()
            )));
        }
        Ok(Self { data, stride })
    }

    /// Number of points N.
    pub fn len(&self) -> usize {
        self.data.len() / self.stride
    }

    /// Whether the cloud has no point.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
}

/// The grid's constants in the form pass one needs them.
#[derive(Clone, Copy)]
struct FastBins {
    theta_min: f32,
    inv_dtheta: f32,
    phi_min: f32,
    inv_dphi: f32,
    n_theta: f32,
    n_phi: f32,
    columns: u32,
    /// Distance to a bin edge, in bins, under which a point takes the exact path.
    margin_theta: f32,
    margin_phi: f32,
    r_min: f64,
    /// Index of the spare pixel that collects ignored points without a branch.
    spare: u32,
}

impl FastBins {
    fn new(g: &PillarGrid) -> Self {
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
            spare: g.len() as u32,
        }
    }
}

/// Pass one for one point: its range and its pixel, the spare pixel, or [`EXACT_PATH`].
#[inline(always)]
fn classify_point(fb: &FastBins, x: f32, y: f32, z: f32) -> (u32, f32) {
    let (xd, yd, zd) = (f64::from(x), f64::from(y), f64::from(z));
    let r = (xd * xd + yd * yd + zd * zd).sqrt();
    // Comparisons are false for NaN, so a NaN coordinate is invalid.
    let valid = r >= fb.r_min && r > 0.0 && r < f64::INFINITY;
    let rho = (x * x + y * y).sqrt();
    let theta = atan2_approx(y, x);
    let phi = atan2_approx(rho, z);
    let fi = (theta - fb.theta_min) * fb.inv_dtheta;
    let fj = (phi - fb.phi_min) * fb.inv_dphi;
    let col = fi.floor();
    let row = fj.floor();
    let (frac_i, frac_j) = (fi - col, fj - row);
    let sure = frac_i >= fb.margin_theta
        && frac_i <= 1.0 - fb.margin_theta
        && frac_j >= fb.margin_phi
        && frac_j <= 1.0 - fb.margin_phi
        && rho < f32::INFINITY;
    let inside = col >= 0.0 && col < fb.n_theta && row >= 0.0 && row < fb.n_phi;
    let pixel = (row as u32)
        .wrapping_mul(fb.columns)
        .wrapping_add(col as u32);
    let code = if !valid {
        fb.spare
    } else if !sure {
        EXACT_PATH
    } else if inside {
        pixel
    } else {
        fb.spare
    };
    (code, r as f32)
}

#[inline(always)]
fn classify_generic(fb: &FastBins, xyz: [&[f32]; 3], codes: &mut [u32], ranges: &mut [f32]) {
    let [xs, ys, zs] = xyz;
    let n = codes.len();
    let (xs, ys, zs, ranges) = (&xs[..n], &ys[..n], &zs[..n], &mut ranges[..n]);
    for k in 0..n {
        let (code, r) = classify_point(fb, xs[k], ys[k], zs[k]);
        codes[k] = code;
        ranges[k] = r;
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn classify_avx2(fb: &FastBins, xyz: [&[f32]; 3], codes: &mut [u32], ranges: &mut [f32]) {
    classify_generic(fb, xyz, codes, ranges)
}

fn classify(fb: &FastBins, xyz: [&[f32]; 3], codes: &mut [u32], ranges: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the CPU has AVX2 and FMA, checked just above.
        return unsafe { classify_avx2(fb, xyz, codes, ranges) };
    }
    classify_generic(fb, xyz, codes, ranges)
}

/// `img[pixel] = min(img[pixel], r)`; `img` has the grid's pixels plus the spare one.
#[inline(always)]
fn lower(img: &mut [f32], pixel: usize, r: f32) {
    let v = &mut img[pixel];
    if r < *v {
        *v = r;
    }
}

/// Scatter one cloud into `img` (the grid's pixels plus a spare one, already initialised).
fn scatter_cloud(grid: &PillarGrid, fb: &FastBins, cloud: CloudView<'_>, img: &mut [f32]) {
    let mut xs = [0f32; CHUNK];
    let mut ys = [0f32; CHUNK];
    let mut zs = [0f32; CHUNK];
    let mut codes = [0u32; CHUNK];
    let mut ranges = [0f32; CHUNK];
    let stride = cloud.stride;
    for chunk in cloud.data.chunks(CHUNK * stride) {
        let m = chunk.len() / stride;
        for (k, row) in chunk.chunks_exact(stride).enumerate() {
            xs[k] = row[0];
            ys[k] = row[1];
            zs[k] = row[2];
        }
        classify(fb, [&xs, &ys, &zs], &mut codes[..m], &mut ranges[..m]);
        for k in 0..m {
            let code = codes[k];
            if code == EXACT_PATH {
                if let Some((pixel, r)) = grid.exact_bin_of_point([xs[k], ys[k], zs[k]]) {
                    lower(img, pixel, r);
                }
            } else {
                lower(img, code as usize, ranges[k]);
            }
        }
    }
}

thread_local! {
    /// The image plus its spare pixel, reused across calls on this thread.
    static SCRATCH: RefCell<Vec<f32>> = const { RefCell::new(Vec::new()) };
}

impl PillarGrid {
    /// Write the pseudo-image of `cloud` into `out` (row-major (n_phi, n_theta), float32).
    ///
    /// Pixel = min(r over the points in its bin, r_max); an empty pixel is r_max. Points with a
    /// non-finite coordinate, with r < r_min, or outside the grid are ignored.
    pub fn pillarize_into(&self, cloud: CloudView<'_>, out: &mut [f32]) -> Result<(), PillarError> {
        if out.len() != self.len() {
            return Err(PillarError::LengthMismatch {
                what: "the output image",
                expected: self.len(),
                got: out.len(),
            });
        }
        self.fill_image(&FastBins::new(self), cloud, out);
        Ok(())
    }

    /// The pseudo-image of `cloud` as a new row-major (n_phi, n_theta) buffer.
    pub fn pillarize(&self, cloud: CloudView<'_>) -> Vec<f32> {
        let mut out = vec![0.0; self.len()];
        self.fill_image(&FastBins::new(self), cloud, &mut out);
        out
    }

    /// The pseudo-images of B clouds into `out` of length B x n_phi x n_theta, one cloud per
    /// task on the asyncnav worker pool.
    pub fn pillarize_batch_into(
        &self,
        clouds: &[CloudView<'_>],
        out: &mut [f32],
    ) -> Result<(), PillarError> {
        let n = self.len();
        if out.len() != clouds.len() * n {
            return Err(PillarError::LengthMismatch {
                what: "the output batch",
                expected: clouds.len() * n,
                got: out.len(),
            });
        }
        let fb = FastBins::new(self);
        asyncnav_core::install(|| {
            out.par_chunks_mut(n)
                .zip(clouds.par_iter())
                .for_each(|(image, cloud)| self.fill_image(&fb, *cloud, image));
        });
        Ok(())
    }

    fn fill_image(&self, fb: &FastBins, cloud: CloudView<'_>, out: &mut [f32]) {
        SCRATCH.with(|scratch| {
            let mut img = scratch.borrow_mut();
            img.clear();
            img.resize(self.len() + 1, self.empty_value());
            scatter_cloud(self, fb, cloud, &mut img);
            out.copy_from_slice(&img[..self.len()]);
        });
    }
}
