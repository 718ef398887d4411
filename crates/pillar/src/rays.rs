//! The pillarizer bound to a fixed set of ray directions (a LiDAR pattern).
//!
//! A simulated LiDAR knows its ray directions before it casts, so the bin of every ray can be
//! computed once; a frame then costs one `min` per ray that lands in the grid, no angles at all.

use crate::error::PillarError;
use crate::grid::PillarGrid;

/// A pillarizer for ranges measured along fixed unit directions in the sensor frame.
#[derive(Debug, Clone)]
pub struct RayPillarizer {
    grid: PillarGrid,
    num_rays: usize,
    /// (ray index, pixel) of every ray whose direction lies in the grid, in ray order.
    in_view: Vec<(u32, u32)>,
}

impl RayPillarizer {
    /// Bin each direction (x, y, z; any non-zero length) by the grid's exact float64 rule.
    /// A zero or non-finite direction is an error naming its index.
    pub fn new(grid: PillarGrid, directions: &[[f32; 3]]) -> Result<Self, PillarError> {
        if directions.len() >= u32::MAX as usize {
            return Err(PillarError::BadCloud(format!(
                "got {} directions, more than this kernel indexes",
                directions.len()
            )));
        }
        let mut in_view = Vec::new();
        for (k, d) in directions.iter().enumerate() {
            let [x, y, z] = d.map(f64::from);
            let norm = (x * x + y * y + z * z).sqrt();
            if !(norm.is_finite() && norm > 0.0) {
                return Err(PillarError::BadCloud(format!(
                    "direction {k} must be finite and non-zero, got {d:?}"
                )));
            }
            if let Some(pixel) = grid.exact_bin_of_direction(x, y, z, norm) {
                in_view.push((k as u32, pixel as u32));
            }
        }
        Ok(Self {
            grid,
            num_rays: directions.len(),
            in_view,
        })
    }

    /// The grid this pillarizer fills.
    pub fn grid(&self) -> &PillarGrid {
        &self.grid
    }

    /// Number of directions it was built with.
    pub fn num_rays(&self) -> usize {
        self.num_rays
    }

    /// Indices of the rays that land in the grid, ascending: the only rays a simulator needs to
    /// cast to make the image.
    pub fn rays_in_view(&self) -> impl ExactSizeIterator<Item = usize> + '_ {
        self.in_view.iter().map(|&(k, _)| k as usize)
    }

    /// Write the image of `ranges` (metres along each direction, one per ray; inf or NaN for no
    /// return) into `out` of the grid's length. Ranges below r_min are ignored.
    pub fn image_into(&self, ranges: &[f32], out: &mut [f32]) -> Result<(), PillarError> {
        if ranges.len() != self.num_rays {
            return Err(PillarError::LengthMismatch {
                what: "ranges",
                expected: self.num_rays,
                got: ranges.len(),
            });
        }
        self.image_from(|k| ranges[k], out)
    }

    /// Like [`Self::image_into`] with `in_view_ranges[i]` the range of the i-th ray of
    /// [`Self::rays_in_view`]: what a simulator that cast only those rays holds.
    pub fn image_from_in_view_into(
        &self,
        in_view_ranges: &[f32],
        out: &mut [f32],
    ) -> Result<(), PillarError> {
        if in_view_ranges.len() != self.in_view.len() {
            return Err(PillarError::LengthMismatch {
                what: "in-view ranges",
                expected: self.in_view.len(),
                got: in_view_ranges.len(),
            });
        }
        let mut i = 0;
        // Ray indices ascend, so the i-th in-view entry pairs with in_view_ranges[i].
        self.image_from(
            |_| {
                let r = in_view_ranges[i];
                i += 1;
                r
            },
            out,
        )
    }

    fn image_from(
        &self,
        mut range_of: impl FnMut(usize) -> f32,
        out: &mut [f32],
    ) -> Result<(), PillarError> {
        if out.len() != self.grid.len() {
            return Err(PillarError::LengthMismatch {
                what: "the output image",
                expected: self.grid.len(),
                got: out.len(),
            });
        }
        out.fill(self.grid.empty_value());
        let r_min = self.grid.r_min;
        for &(k, pixel) in &self.in_view {
            let r = range_of(k as usize);
            // False for NaN; inf never lowers a pixel.
            if f64::from(r) >= r_min {
                let v = &mut out[pixel as usize];
                if r < *v {
                    *v = r;
                }
            }
        }
        Ok(())
    }
}
