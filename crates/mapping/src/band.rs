//! The kinodynamic planner's elastic band: a path pulled smooth inside a clearance field.

use crate::MappingError;

/// A clearance grid (H, W) m, row-major, whose cell (0, 0) is centred on `origin` and whose row
/// i, column j lie at origin + cell (j, i); read bilinearly (held at the edge), its values
/// capped at 1000 m (+inf far from every prism).
pub struct ClearanceField<'a> {
    values: &'a [f64],
    height: usize,
    width: usize,
    origin: [f64; 2],
    cell: f64,
}

/// The four corner values of a point's bilinear cell and its fractions (fx, fy) in it.
struct Corners {
    c00: f64,
    c01: f64,
    c10: f64,
    c11: f64,
    fx: f64,
    fy: f64,
}

const CAP: f64 = 1e3;

impl<'a> ClearanceField<'a> {
    /// The field of `values` (height * width,) m; at least 2 x 2 cells, `cell` > 0.
    pub fn new(
        values: &'a [f64],
        height: usize,
        width: usize,
        origin: [f64; 2],
        cell: f64,
    ) -> Result<Self, MappingError> {
        if values.len() != height * width {
            return Err(MappingError::LengthMismatch {
                what: "clearance",
                expected: height * width,
                got: values.len(),
            });
        }
        if height < 2 || width < 2 || !(cell > 0.0 && cell.is_finite()) {
            return Err(MappingError::InvalidParams(format!(
                "the clearance grid needs at least 2 x 2 cells of a size > 0, got {height} x \
                 {width} of {cell}"
            )));
        }
        if values.iter().any(|v| v.is_nan()) || !origin.iter().all(|v| v.is_finite()) {
            return Err(MappingError::NonFinite {
                what: "clearance grid",
            });
        }
        Ok(Self {
            values,
            height,
            width,
            origin,
            cell,
        })
    }

    fn corners(&self, p: [f64; 2]) -> Corners {
        let u = [
            (p[0] - self.origin[0]) / self.cell,
            (p[1] - self.origin[1]) / self.cell,
        ];
        let top = [(self.width - 2) as f64, (self.height - 2) as f64];
        let j0 = u[0].floor().clamp(0.0, top[0]);
        let i0 = u[1].floor().clamp(0.0, top[1]);
        let at = |i: f64, j: f64| self.values[i as usize * self.width + j as usize].min(CAP);
        Corners {
            c00: at(i0, j0),
            c01: at(i0, j0 + 1.0),
            c10: at(i0 + 1.0, j0),
            c11: at(i0 + 1.0, j0 + 1.0),
            fx: (u[0] - j0).clamp(0.0, 1.0),
            fy: (u[1] - i0).clamp(0.0, 1.0),
        }
    }

    /// The clearance at `p` (world x, y), m.
    pub fn at(&self, p: [f64; 2]) -> f64 {
        let c = self.corners(p);
        (c.c00 * (1.0 - c.fx) + c.c01 * c.fx) * (1.0 - c.fy)
            + (c.c10 * (1.0 - c.fx) + c.c11 * c.fx) * c.fy
    }

    /// d clearance / d (x, y) at `p`.
    pub fn gradient(&self, p: [f64; 2]) -> [f64; 2] {
        let c = self.corners(p);
        [
            ((c.c01 - c.c00) * (1.0 - c.fy) + (c.c11 - c.c10) * c.fy) / self.cell,
            ((c.c10 - c.c00) * (1.0 - c.fx) + (c.c11 - c.c01) * c.fx) / self.cell,
        ]
    }
}

/// Smooth the path `points` (P x, y pairs) in place, its ends fixed: per iteration, every
/// inner point is pulled `smoothing` of the way towards the mean of its neighbours (all from
/// the same previous path) wherever that keeps it at least `floor` m from every prism or no
/// closer than it was; then each point closer than `clearance` m is pushed up the clearance
/// gradient by its shortfall, where that takes it farther. No point ends closer to a prism
/// than min(floor, where it started).
pub fn smooth_path(
    points: &mut [[f64; 2]],
    field: &ClearanceField<'_>,
    clearance: f64,
    floor: f64,
    iterations: usize,
    smoothing: f64,
) -> Result<(), MappingError> {
    if !(clearance.is_finite() && floor.is_finite() && smoothing.is_finite()) {
        return Err(MappingError::InvalidParams(format!(
            "clearance, floor and smoothing must be finite, got {clearance}, {floor}, {smoothing}"
        )));
    }
    if points.iter().flatten().any(|v| !v.is_finite()) {
        return Err(MappingError::NonFinite { what: "path" });
    }
    let n = points.len();
    if n < 3 {
        return Ok(());
    }
    let mut previous = points.to_vec();
    for _ in 0..iterations {
        previous.copy_from_slice(points);
        for k in 1..n - 1 {
            let mut p = previous[k];
            let mut here = field.at(p);
            let pulled = [
                p[0] + smoothing * (0.5 * (previous[k - 1][0] + previous[k + 1][0]) - p[0]),
                p[1] + smoothing * (0.5 * (previous[k - 1][1] + previous[k + 1][1]) - p[1]),
            ];
            let pulled_clearance = field.at(pulled);
            if pulled_clearance >= here.min(floor) {
                p = pulled;
                here = pulled_clearance;
            }
            let short = (clearance - here).max(0.0);
            let g = field.gradient(p);
            let norm = g[0].hypot(g[1]).max(1e-6);
            let pushed = [p[0] + short * g[0] / norm, p[1] + short * g[1] / norm];
            points[k] = if field.at(pushed) > here { pushed } else { p };
        }
    }
    Ok(())
}
