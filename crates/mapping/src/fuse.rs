//! One LiDAR frame into a 2-D log-odds occupancy grid.

use crate::{Grid2, MappingError};

/// How a frame changes the grid (m, log-odds).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FuseParams {
    /// Returns at or below this height are the ground, not obstacles.
    pub ground_cut: f64,
    /// A return marks its cell and those up to this far behind it along its ray (the
    /// obstacle's unseen back).
    pub hit_depth: f64,
    /// A clearing ray stops where it leaves this band about the sensor's height ...
    pub carve_dz: f64,
    /// ... and this far short of its end point.
    pub carve_margin: f64,
    /// Log-odds change of a hit cell and of a cleared one (once per frame each).
    pub hit: f64,
    pub miss: f64,
    /// Bounds the log-odds are clipped to.
    pub bounds: (f64, f64),
}

impl FuseParams {
    fn validate(&self) -> Result<(), MappingError> {
        let finite = [
            self.ground_cut,
            self.hit_depth,
            self.carve_dz,
            self.carve_margin,
            self.hit,
            self.miss,
            self.bounds.0,
            self.bounds.1,
        ];
        if !finite.iter().all(|v| v.is_finite()) {
            return Err(MappingError::InvalidParams(format!(
                "parameters must be finite, got {self:?}"
            )));
        }
        if self.hit_depth < 0.0 || self.carve_dz < 0.0 || self.carve_margin < 0.0 {
            // A negative margin would clear cells beyond a return, inside the obstacle.
            return Err(MappingError::InvalidParams(format!(
                "hit_depth, carve_dz and carve_margin must be >= 0 m, got {}, {} and {}",
                self.hit_depth, self.carve_dz, self.carve_margin
            )));
        }
        if self.hit < 0.0 || self.miss > 0.0 {
            return Err(MappingError::InvalidParams(format!(
                "hit must be >= 0 and miss <= 0 (log-odds), got {} and {}",
                self.hit, self.miss
            )));
        }
        if self.bounds.0 > self.bounds.1 {
            return Err(MappingError::InvalidParams(format!(
                "bounds must be (low, high) with low <= high, got {:?}",
                self.bounds
            )));
        }
        Ok(())
    }
}

const UNTOUCHED: u8 = 0;
const CLEARED: u8 = 1;
const HIT: u8 = 2;

/// Fuse one frame into `log_odds` (H * W, row-major on `grid`).
///
/// `ends` (K, 3) are the world end points of the frame's K pixels (a return's point, or the
/// ray's end at the sensor's range where none), taken from `position` (3,) world m.
/// `returns` (K,) says which pixels saw something; `level` (K,) which rays clear cells.
///
/// Hit: a return above `ground_cut`, and the cells every half cell up to `hit_depth` further
/// along its horizontal direction. Cleared: the cells of the samples every half cell along a
/// level ray, from the sensor up to `carve_margin` short of its end and while within
/// `carve_dz` of the sensor's height; a cell hit in the same frame is not cleared. Each hit
/// cell gains `hit`, each cleared one `miss`, then both are clipped to `bounds`. Points off
/// the grid are dropped.
pub fn fuse_frame(
    log_odds: &mut [f64],
    grid: &Grid2,
    position: [f64; 3],
    ends: &[[f64; 3]],
    returns: &[bool],
    level: &[bool],
    params: &FuseParams,
) -> Result<(), MappingError> {
    params.validate()?;
    check_len("log_odds", grid.len(), log_odds.len())?;
    check_len("returns", ends.len(), returns.len())?;
    check_len("level", ends.len(), level.len())?;
    if !position.iter().all(|v| v.is_finite()) {
        return Err(MappingError::NonFinite { what: "position" });
    }
    if !ends.iter().flatten().all(|v| v.is_finite()) {
        return Err(MappingError::NonFinite { what: "ends" });
    }
    let half = 0.5 * grid.cell;
    let mut marks = vec![UNTOUCHED; grid.len()];
    let mut touched = Vec::new();
    let mut mark = |index: Option<usize>, how: u8| {
        if let Some(i) = index {
            if marks[i] == UNTOUCHED {
                touched.push(i);
            }
            marks[i] = marks[i].max(how);
        }
    };

    let depth_samples = ((params.hit_depth + 1e-9) / half).ceil() as usize;
    for (end, _) in ends
        .iter()
        .zip(returns)
        .filter(|(e, r)| **r && e[2] > params.ground_cut)
    {
        let (hx, hy) = (end[0] - position[0], end[1] - position[1]);
        let norm = hx.hypot(hy).max(1e-9);
        let (hx, hy) = (hx / norm, hy / norm);
        for n in 0..depth_samples {
            let d = n as f64 * half;
            mark(grid.cell_of(end[0] + d * hx, end[1] + d * hy), HIT);
        }
    }

    for (end, _) in ends.iter().zip(level).filter(|(_, l)| **l) {
        let offset = [
            end[0] - position[0],
            end[1] - position[1],
            end[2] - position[2],
        ];
        let length = (offset[0] * offset[0] + offset[1] * offset[1] + offset[2] * offset[2])
            .sqrt()
            .max(1e-9);
        let climb = offset[2].abs() / length;
        let reach = (length - params.carve_margin).min(params.carve_dz / climb.max(1e-9));
        let samples = ((reach / half).floor() + 1.0).max(0.0) as usize;
        // Consecutive samples (half a cell apart) mostly share a cell: mark each run once.
        let mut last = None;
        for n in 0..samples {
            let s = n as f64 * half / length;
            let index = grid.cell_of(position[0] + s * offset[0], position[1] + s * offset[1]);
            if index != last {
                mark(index, CLEARED);
                last = index;
            }
        }
    }

    let (low, high) = params.bounds;
    for &i in &touched {
        let change = if marks[i] == HIT {
            params.hit
        } else {
            params.miss
        };
        log_odds[i] = (log_odds[i] + change).clamp(low, high);
    }
    Ok(())
}

fn check_len(what: &'static str, expected: usize, got: usize) -> Result<(), MappingError> {
    if expected == got {
        Ok(())
    } else {
        Err(MappingError::LengthMismatch {
            what,
            expected,
            got,
        })
    }
}
