//! Kernels of the classical mapping planner (`asyncnav.pilots.MappingPlanner`).
//!
//! - [`fuse_frame`]: one LiDAR frame, as world end points of its pixels, into a 2-D log-odds
//!   occupancy grid: returns above the ground mark their cells hit, near-horizontal rays mark
//!   the cells they cross cleared, each cell counted once per frame.
//! - [`smooth_path`]: the kinodynamic planner's elastic band on a clearance grid
//!   ([`ClearanceField`]).
//! - [`cost_to_go`]: every cell's next step towards a goal cell on an 8-connected grid with a
//!   per-cell cost, by Dijkstra from the goal.
//!
//! The grid is row-major (H, W): row i, column j is centred at origin + cell (j, i), world x
//! along the columns, y along the rows. Points map to the cell of the nearest centre.

mod band;
mod error;
mod fuse;
mod path;
#[cfg(test)]
mod tests;

pub use band::{ClearanceField, smooth_path};
pub use error::MappingError;
pub use fuse::{FuseParams, fuse_frame};
pub use path::{NO_CELL, cost_to_go};

/// The frame of a 2-D grid: cell (0, 0)'s centre `origin` (x, y) m, square cells of `cell` m,
/// `height` rows by `width` columns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid2 {
    pub origin: [f64; 2],
    pub cell: f64,
    pub height: usize,
    pub width: usize,
}

impl Grid2 {
    /// A grid frame, or an error when the cell is not a positive finite size, the origin is
    /// not finite or the grid holds no cell.
    pub fn new(
        origin: [f64; 2],
        cell: f64,
        height: usize,
        width: usize,
    ) -> Result<Self, MappingError> {
        if !(cell.is_finite() && cell > 0.0) {
            return Err(MappingError::InvalidParams(format!(
                "cell must be > 0 m, got {cell}"
            )));
        }
        if !origin.iter().all(|v| v.is_finite()) {
            return Err(MappingError::InvalidParams(format!(
                "origin must be finite, got {origin:?}"
            )));
        }
        if height == 0 || width == 0 {
            return Err(MappingError::InvalidParams(format!(
                "the grid must hold cells, got {height} x {width}"
            )));
        }
        Ok(Self {
            origin,
            cell,
            height,
            width,
        })
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.height * self.width
    }

    /// Always false: a grid holds at least one cell.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The flat index of the cell whose centre is nearest to (x, y), None off the grid. Ties
    /// round to even, as numpy's `rint` does.
    #[inline]
    pub fn cell_of(&self, x: f64, y: f64) -> Option<usize> {
        let j = round_ties_even((x - self.origin[0]) / self.cell);
        let i = round_ties_even((y - self.origin[1]) / self.cell);
        // NaN fails both comparisons and lands off the grid too.
        if j >= 0.0 && i >= 0.0 && j < self.width as f64 && i < self.height as f64 {
            Some(i as usize * self.width + j as usize)
        } else {
            None
        }
    }
}

/// `v` rounded to the nearest integer, ties to even, for |v| < 2^51 (larger values are off
/// any grid anyway). Adding and subtracting 1.5 x 2^52 rounds in the FPU's default mode,
/// where `f64::round_ties_even` is a library call on x86-64 without SSE4.1, and this kernel
/// rounds tens of thousands of samples per frame.
#[inline]
fn round_ties_even(v: f64) -> f64 {
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    if v.abs() < 2_251_799_813_685_248.0 {
        (v + SHIFT) - SHIFT
    } else {
        v
    }
}
