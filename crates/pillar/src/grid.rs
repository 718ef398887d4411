//! The angular grid of the pseudo-image (paper Eq. 1) and its exact float64 bin rule.

use crate::error::PillarError;
use std::f64::consts::PI;

/// Most bins a grid takes: 100 M (a 400 MB image); a larger one would fail in an allocation.
pub const MAX_BINS: usize = 100_000_000;

/// Added before flooring the bin count so that spans that are an exact multiple of the step in
/// real numbers (pi / (pi/60) = 60) are not lost to rounding.
const BIN_COUNT_SLACK: f64 = 1e-9;

/// A spherical grid over the sensor's field of view.
///
/// Rows index the polar angle phi (from +Z) ascending from `phi_min`, columns the azimuth
/// theta = atan2(y, x) ascending from `theta_min`; angles in radians, ranges in metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PillarGrid {
    pub theta_min: f64,
    pub theta_max: f64,
    pub dtheta: f64,
    pub phi_min: f64,
    pub phi_max: f64,
    pub dphi: f64,
    pub r_min: f64,
    pub r_max: f64,
    n_theta: usize,
    n_phi: usize,
}

impl Default for PillarGrid {
    /// The paper's grid: azimuth [-pi/2, pi/2) in pi/60 steps, polar [35, 100) deg in pi/36
    /// steps (covers the Livox Mid-360's zenith 38..97 deg), ranges 0.1..10 m: 13 x 60 bins.
    fn default() -> Self {
        Self::new(
            -PI / 2.0,
            PI / 2.0,
            PI / 60.0,
            35f64.to_radians(),
            100f64.to_radians(),
            PI / 36.0,
            0.1,
            10.0,
        )
        .expect("the default grid is valid")
    }
}

fn bin_count(min: f64, max: f64, step: f64) -> usize {
    ((max - min) / step + BIN_COUNT_SLACK).floor() as usize
}

/// A pixel index, or `None` for a point outside the field of view, shared by every exact path.
pub(crate) type Bin = Option<usize>;

impl PillarGrid {
    /// Validate and build a grid. Every value must be finite; steps > 0; min < max;
    /// 0 <= phi_min < phi_max <= pi; theta_max - theta_min <= 2 pi; 0 <= r_min < r_max; and the
    /// grid must have at least one bin along each axis.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        theta_min: f64,
        theta_max: f64,
        dtheta: f64,
        phi_min: f64,
        phi_max: f64,
        dphi: f64,
        r_min: f64,
        r_max: f64,
    ) -> Result<Self, PillarError> {
        let named = [
            ("theta_min", theta_min),
            ("theta_max", theta_max),
            ("dtheta", dtheta),
            ("phi_min", phi_min),
            ("phi_max", phi_max),
            ("dphi", dphi),
            ("r_min", r_min),
            ("r_max", r_max),
        ];
        if let Some((name, v)) = named.iter().find(|(_, v)| !v.is_finite()) {
            return Err(PillarError::InvalidGrid(format!(
                "{name} must be finite, got {v}"
            )));
        }
        let bad = |msg: String| Err(PillarError::InvalidGrid(msg));
        if dtheta <= 0.0 {
            return bad(format!("dtheta must be > 0, got {dtheta}"));
        }
        if dphi <= 0.0 {
            return bad(format!("dphi must be > 0, got {dphi}"));
        }
        if theta_min >= theta_max {
            return bad(format!(
                "theta_min must be < theta_max, got {theta_min} >= {theta_max}"
            ));
        }
        if theta_max - theta_min > 2.0 * PI + BIN_COUNT_SLACK {
            return bad(format!(
                "the azimuth span theta_max - theta_min must be <= 2 pi, got {}",
                theta_max - theta_min
            ));
        }
        if phi_min >= phi_max {
            return bad(format!(
                "phi_min must be < phi_max, got {phi_min} >= {phi_max}"
            ));
        }
        if phi_min < 0.0 || phi_max > PI {
            return bad(format!(
                "the polar range must lie in [0, pi], got [{phi_min}, {phi_max}]"
            ));
        }
        if r_min < 0.0 {
            return bad(format!("r_min must be >= 0, got {r_min}"));
        }
        if r_min >= r_max {
            return bad(format!("r_min must be < r_max, got {r_min} >= {r_max}"));
        }
        let n_theta = bin_count(theta_min, theta_max, dtheta);
        let n_phi = bin_count(phi_min, phi_max, dphi);
        if n_theta == 0 || n_phi == 0 {
            return bad(format!(
                "the grid has no bins ({n_phi} x {n_theta}): a step is larger than its span"
            ));
        }
        if n_theta.checked_mul(n_phi).is_none_or(|n| n > MAX_BINS) {
            return bad(format!(
                "the grid is too large: {n_phi} x {n_theta} bins, at most {MAX_BINS} (an image \
                 of 4 bytes a bin)"
            ));
        }
        Ok(Self {
            theta_min,
            theta_max,
            dtheta,
            phi_min,
            phi_max,
            dphi,
            r_min,
            r_max,
            n_theta,
            n_phi,
        })
    }

    /// Number of azimuth bins (image columns).
    pub fn n_theta(&self) -> usize {
        self.n_theta
    }

    /// Number of polar bins (image rows).
    pub fn n_phi(&self) -> usize {
        self.n_phi
    }

    /// Image shape (rows, columns) = (n_phi, n_theta).
    pub fn shape(&self) -> (usize, usize) {
        (self.n_phi, self.n_theta)
    }

    /// Number of pixels.
    pub fn len(&self) -> usize {
        self.n_phi * self.n_theta
    }

    /// A grid always has at least one pixel; present for clippy's `len` convention.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The value of an empty pixel, as stored in the float32 image.
    pub fn empty_value(&self) -> f32 {
        self.r_max as f32
    }

    /// The pixel of a direction whose norm is `r` (> 0), by the paper's formulas in float64:
    /// theta = atan2(y, x), phi = arccos(z / r), column = floor((theta - theta_min) / dtheta),
    /// row = floor((phi - phi_min) / dphi). `None` outside the grid or for an undefined angle.
    pub(crate) fn exact_bin_of_direction(&self, x: f64, y: f64, z: f64, r: f64) -> Bin {
        let theta = y.atan2(x);
        let phi = (z / r).acos();
        let col = ((theta - self.theta_min) / self.dtheta).floor();
        let row = ((phi - self.phi_min) / self.dphi).floor();
        // NaN fails every comparison and so lands outside.
        let inside =
            col >= 0.0 && col < self.n_theta as f64 && row >= 0.0 && row < self.n_phi as f64;
        inside.then(|| row as usize * self.n_theta + col as usize)
    }

    /// The pixel and range of a point, exactly as the float64 reference computes them: `None`
    /// for a non-finite coordinate, r < r_min, r = 0, or a point outside the field of view.
    pub(crate) fn exact_bin_of_point(&self, p: [f32; 3]) -> Option<(usize, f32)> {
        let [x, y, z] = p.map(f64::from);
        let r = (x * x + y * y + z * z).sqrt();
        if !(r.is_finite() && r >= self.r_min && r > 0.0) {
            return None;
        }
        self.exact_bin_of_direction(x, y, z, r)
            .map(|bin| (bin, r as f32))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(
        theta: (f64, f64, f64),
        phi: (f64, f64, f64),
        r: (f64, f64),
    ) -> Result<PillarGrid, PillarError> {
        PillarGrid::new(theta.0, theta.1, theta.2, phi.0, phi.1, phi.2, r.0, r.1)
    }

    #[test]
    fn default_grid_is_the_papers_13_by_60() {
        let g = PillarGrid::default();
        assert_eq!(g.shape(), (13, 60));
        assert_eq!(g.empty_value(), 10.0);
    }

    #[test]
    fn bad_parameters_are_refused_with_their_name() {
        let ok_t = (-1.0, 1.0, 0.1);
        let ok_p = (0.5, 1.5, 0.1);
        let cases = [
            grid((-1.0, 1.0, 0.0), ok_p, (0.1, 10.0)),
            grid((1.0, -1.0, 0.1), ok_p, (0.1, 10.0)),
            grid((-4.0, 4.0, 0.1), ok_p, (0.1, 10.0)),
            grid(ok_t, (-0.1, 1.0, 0.1), (0.1, 10.0)),
            grid(ok_t, (0.1, 3.5, 0.1), (0.1, 10.0)),
            grid(ok_t, (1.0, 0.5, 0.1), (0.1, 10.0)),
            grid(ok_t, (0.5, 1.0, -0.1), (0.1, 10.0)),
            grid(ok_t, ok_p, (10.0, 1.0)),
            grid(ok_t, ok_p, (-1.0, 1.0)),
            grid(ok_t, ok_p, (0.1, f64::NAN)),
            grid((-1.0, 1.0, 5.0), ok_p, (0.1, 10.0)),
        ];
        for c in cases {
            assert!(matches!(c, Err(PillarError::InvalidGrid(_))), "{c:?}");
        }
        let msg = grid((-1.0, 1.0, 0.0), ok_p, (0.1, 10.0))
            .unwrap_err()
            .to_string();
        assert!(msg.contains("dtheta"), "{msg}");
    }

    #[test]
    fn bin_count_tolerates_rounding_of_exact_multiples() {
        let g = grid((0.0, 1.0, 0.1), (0.0, 0.3, 0.1), (0.0, 1.0)).unwrap();
        // 1.0 / 0.1 is 9.999999999999998 in float64; the slack restores 10.
        assert_eq!(g.shape(), (3, 10));
    }

    #[test]
    fn exact_bin_follows_the_formulas() {
        let g = PillarGrid::default();
        // Straight ahead at phi = 90 deg: column 30 (theta = 0 is the left edge of bin 30),
        // row floor((90 - 35) / 5) = 11.
        assert_eq!(
            g.exact_bin_of_point([1.0, 0.0, 0.0]),
            Some((11 * 60 + 30, 1.0))
        );
        // Behind the sensor, straight up, too close, non-finite: ignored.
        assert_eq!(g.exact_bin_of_point([-1.0, 0.0, 0.0]), None);
        assert_eq!(g.exact_bin_of_point([0.0, 0.0, 1.0]), None);
        assert_eq!(g.exact_bin_of_point([0.05, 0.0, 0.0]), None);
        assert_eq!(g.exact_bin_of_point([f32::NAN, 0.0, 0.0]), None);
        assert_eq!(g.exact_bin_of_point([f32::INFINITY, 0.0, 0.0]), None);
    }
}
