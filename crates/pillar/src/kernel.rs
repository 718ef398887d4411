//! The pillarize kernel: min range per angular bin (paper Eq. 2), exact to the float64 formula.
//!
//! Two passes per chunk of points. Pass one (`classify`: AVX-512 or AVX2 when the CPU has it)
//! computes the range in float64 and proposes a bin from float32 approximate angles; a point
//! whose proposed angles lie within [`crate::ANGLE_MARGIN`] of a bin edge is marked for the
//! exact path. Pass two scatters `min` into the image, re-binning the marked points with the
//! float64 formula. The image therefore equals the float64 reference's for every point, not only
//! for those far from edges.

use rayon::prelude::*;

use crate::classify::{CHUNK, Compacted, EXACT_PATH, FastBins, Isa, classify_chunk};
use crate::error::PillarError;
use crate::grid::PillarGrid;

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
        if !data.len().is_multiple_of(stride) {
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

/// Scatter one cloud into `img` (the grid's pixels, already initialised to r_max).
fn scatter_cloud(grid: &PillarGrid, fb: &FastBins, cloud: CloudView<'_>, img: &mut [f32]) {
    let mut lists = Compacted::new();
    let stride = cloud.stride;
    for rows in cloud.data.chunks(CHUNK * stride) {
        let len = classify_chunk(fb, rows, stride, &mut lists);
        for (&code, &value) in lists.codes[..len].iter().zip(&lists.values[..len]) {
            let (pixel, r) = if code == EXACT_PATH {
                let k = value.to_bits() as usize * stride;
                match grid.exact_bin_of_point([rows[k], rows[k + 1], rows[k + 2]]) {
                    Some(hit) => hit,
                    None => continue,
                }
            } else {
                (code as usize, value)
            };
            let v = &mut img[pixel];
            if r < *v {
                *v = r;
            }
        }
    }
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
        self.fill_image(&FastBins::new(self, Isa::best()), cloud, out);
        Ok(())
    }

    /// The pseudo-image of `cloud` as a new row-major (n_phi, n_theta) buffer.
    pub fn pillarize(&self, cloud: CloudView<'_>) -> Vec<f32> {
        let mut out = vec![0.0; self.len()];
        self.fill_image(&FastBins::new(self, Isa::best()), cloud, &mut out);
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
        let fb = FastBins::new(self, Isa::best());
        asyncnav_core::install(|| {
            out.par_chunks_mut(n)
                .zip(clouds.par_iter())
                .for_each(|(image, cloud)| self.fill_image(&fb, *cloud, image));
        });
        Ok(())
    }

    fn fill_image(&self, fb: &FastBins, cloud: CloudView<'_>, out: &mut [f32]) {
        out.fill(self.empty_value());
        scatter_cloud(self, fb, cloud, out);
    }

    /// The image computed with a given instruction set, for tests that compare them all.
    #[cfg(test)]
    pub(crate) fn pillarize_with_isa(&self, cloud: CloudView<'_>, isa: Isa) -> Vec<f32> {
        let mut out = vec![0.0; self.len()];
        self.fill_image(&FastBins::new(self, isa), cloud, &mut out);
        out
    }
}
