//! Scan patterns: unit ray directions in the sensor frame (FLU), one list per frame.
//!
//! # The Mid-360-like pattern and how it approximates the vendor's
//!
//! What Livox publishes about the Mid-360 (its specification sheet): 360 deg azimuth x -7..+52 deg
//! elevation (zenith 38..97 deg), 200,000 points/s in 10 Hz frames, four emitters firing
//! together, the azimuth advancing about 1.3 deg per firing, and a non-repetitive pattern
//! whose bundle drifts through the field of view, so that one frame leaves gaps and coverage
//! grows with integration time. Its scan table adds: the four rays of a firing form a bar
//! that rotates over a turn (0-8 deg apart in zenith, also spread in azimuth), the azimuth
//! turns clockwise, and the bundle sweeps up and down about once per frame, dwelling at the
//! field's top and bottom, so that one frame covers about 0.91-0.94 of the 13 x 60 pillar
//! grid and a single sweep can leave interior pillars empty. This generator rebuilds those
//! facts, firing by firing:
//!
//! * firing `g` (counted from t = 0 at points_per_second / 4 firings per second) points the
//!   bundle at azimuth `-g x 1.3 deg` (clockwise seen from above, as the vendor's scan table
//!   turns), so one 10 Hz frame turns about 18 times and successive turns shift by 0.1 deg;
//! * the bundle's centre zenith swings between 42 and 93 deg (so the outer emitters reach 38
//!   and 97 deg) on a sinusoid, which dwells at the top and bottom of the field as the
//!   vendor's scanner does, about once up and down per frame (1.05 swings per frame, so
//!   successive frames start at different phases): one frame covers the field in slanted
//!   bands, a band can leave interior cells of the pillar grid empty, and the next frames'
//!   bands fall between them;
//! * the four emitters form a bar 8 deg long (-4, -4/3, +4/3, +4 deg from the centre) that
//!   rotates about the bundle's centre 1.1 times per azimuth turn: emitters 0-8 deg apart in
//!   zenith, spread in azimuth where the bar lies across, and at a bearing that drifts from
//!   turn to turn.
//!
//! Where it differs: the real sensor's optics (a rotating scanner with its own rosette-like
//! trace) give a different local structure, and its zenith density is read here from the
//! shape of the scan table's sweep, not fitted to it point by point. The pattern
//! repeats exactly after [`MID360_CYCLE_FRAMES`] frames (4 s at 10 Hz) so that each frame's
//! directions and bound pillarizer are computed once; the vendor's repeats far less often.
//! All rays of a frame are cast from the pose at the frame's time (no motion distortion within
//! a frame), and there is no angular noise.

use crate::error::LidarError;

/// Frames after which the Mid-360-like pattern repeats.
pub const MID360_CYCLE_FRAMES: usize = 40;
/// Azimuth advance per firing (degrees).
const AZIMUTH_STEP_DEG: f64 = 1.3;
/// Positions of the four emitters along their bar, from the bundle's centre (degrees).
const EMITTER_OFFSET_DEG: [f64; 4] = [-4.0, -4.0 / 3.0, 4.0 / 3.0, 4.0];
/// Turns of the emitter bar about the bundle's centre per azimuth turn.
const BAR_TURNS_PER_AZIMUTH_TURN: f64 = 1.1;
/// Field of view in zenith (degrees from +z): elevation +52 .. -7.
const ZENITH_MIN_DEG: f64 = 38.0;
const ZENITH_MAX_DEG: f64 = 97.0;
/// Shape of the swing: the centre's zenith follows sign(c) |c|^DWELL of c = cos(phase), so
/// that the bundle lingers near the top and bottom of the field and crosses its middle fast.
const DWELL: f64 = 0.6;
/// Full up-and-down swings of the bundle over one cycle: 1.05 per frame, not a whole number,
/// so that successive frames start their swings at different phases.
const SWEEPS_PER_CYCLE: f64 = 42.0;

/// Which directions a sensor casts.
#[derive(Debug, Clone, PartialEq)]
pub enum Pattern {
    /// The Livox Mid-360-like non-repetitive pattern (module docs).
    Mid360,
    /// A fixed grid, the same every frame: azimuth and elevation (min, max, step) in radians,
    /// rays at the bin centres min + (i + 1/2) step, floor((max - min) / step + 1e-9) per axis;
    /// elevation is measured from the xy-plane (+ up). Row-major: elevation rows ascending,
    /// azimuth ascending within a row.
    Grid {
        azimuth: (f64, f64, f64),
        elevation: (f64, f64, f64),
    },
}

/// Azimuth (min, max, step) of [`Pattern::default_grid`], rad: -90..90 deg in 3 deg steps.
pub const DEFAULT_GRID_AZIMUTH: (f64, f64, f64) = (
    -std::f64::consts::FRAC_PI_2,
    std::f64::consts::FRAC_PI_2,
    std::f64::consts::PI / 60.0,
);
/// Elevation (min, max, step) of [`Pattern::default_grid`], rad from the xy-plane: -10..55 deg
/// in 5 deg steps (polar 35..100 deg).
pub const DEFAULT_GRID_ELEVATION: (f64, f64, f64) =
    (-10f64.to_radians(), 55f64.to_radians(), 5f64.to_radians());

impl Pattern {
    /// The grid with one ray through the centre of every pillar of the default image grid
    /// (`PillarGrid::default()`, 13 x 60).
    pub fn default_grid() -> Self {
        Pattern::Grid {
            azimuth: DEFAULT_GRID_AZIMUTH,
            elevation: DEFAULT_GRID_ELEVATION,
        }
    }
}

fn bins(what: &str, (lo, hi, step): (f64, f64, f64)) -> Result<usize, LidarError> {
    if !(lo.is_finite() && hi.is_finite() && step.is_finite() && step > 0.0 && lo < hi) {
        return Err(LidarError::BadConfig(format!(
            "{what} must be (min, max, step) with min < max and step > 0, got ({lo}, {hi}, {step})"
        )));
    }
    let n = ((hi - lo) / step + 1e-9).floor() as usize;
    if n == 0 {
        return Err(LidarError::BadConfig(format!(
            "{what} has no bins: step {step} is larger than the span {}",
            hi - lo
        )));
    }
    Ok(n)
}

fn unit_from_zenith_azimuth(zenith: f64, azimuth: f64) -> [f32; 3] {
    let (sz, cz) = zenith.sin_cos();
    let (sa, ca) = azimuth.sin_cos();
    [(sz * ca) as f32, (sz * sa) as f32, cz as f32]
}

/// The frames of one pattern cycle: `frames[j]` are the directions of frame j (mod the cycle).
pub fn pattern_frames(
    pattern: &Pattern,
    rays_per_frame: usize,
) -> Result<Vec<Vec<[f32; 3]>>, LidarError> {
    match pattern {
        Pattern::Grid { azimuth, elevation } => {
            let (na, ne) = (bins("azimuth", *azimuth)?, bins("elevation", *elevation)?);
            if na.saturating_mul(ne) > 10_000_000 {
                return Err(LidarError::BadConfig(format!(
                    "the grid has {ne} x {na} rays, more than 1e7"
                )));
            }
            if elevation.0 < -std::f64::consts::FRAC_PI_2
                || elevation.1 > std::f64::consts::FRAC_PI_2
            {
                return Err(LidarError::BadConfig(format!(
                    "elevation must lie in [-pi/2, pi/2], got ({}, {})",
                    elevation.0, elevation.1
                )));
            }
            let mut dirs = Vec::with_capacity(na * ne);
            for i in 0..ne {
                let el = elevation.0 + (i as f64 + 0.5) * elevation.2;
                for k in 0..na {
                    let az = azimuth.0 + (k as f64 + 0.5) * azimuth.2;
                    dirs.push(unit_from_zenith_azimuth(
                        std::f64::consts::FRAC_PI_2 - el,
                        az,
                    ));
                }
            }
            Ok(vec![dirs])
        }
        Pattern::Mid360 => {
            if rays_per_frame == 0 || rays_per_frame > 10_000_000 {
                return Err(LidarError::BadConfig(format!(
                    "points_per_second / rate_hz must give 1 to 1e7 rays per frame, got {rays_per_frame}"
                )));
            }
            let firings_per_frame = rays_per_frame.div_ceil(4);
            let cycle_firings = (firings_per_frame * MID360_CYCLE_FRAMES) as f64;
            let reach = EMITTER_OFFSET_DEG[3];
            let (centre_lo, centre_hi) = (ZENITH_MIN_DEG + reach, ZENITH_MAX_DEG - reach);
            let (middle, swing) = (0.5 * (centre_lo + centre_hi), 0.5 * (centre_hi - centre_lo));
            let frames = (0..MID360_CYCLE_FRAMES)
                .map(|j| {
                    let mut dirs = Vec::with_capacity(rays_per_frame);
                    for f in 0..firings_per_frame {
                        let g = (j * firings_per_frame + f) as f64;
                        // Clockwise seen from above, as the vendor's scan table turns.
                        let azimuth = (-g * AZIMUTH_STEP_DEG).rem_euclid(360.0);
                        let phase = (g * SWEEPS_PER_CYCLE / cycle_firings).fract();
                        let wave = (std::f64::consts::TAU * phase).cos();
                        let centre = middle - swing * wave.signum() * wave.abs().powf(DWELL);
                        let bar = (g * AZIMUTH_STEP_DEG / 360.0 * BAR_TURNS_PER_AZIMUTH_TURN)
                            .fract()
                            * std::f64::consts::TAU;
                        let (along_azimuth, along_zenith) = bar.sin_cos();
                        for off in EMITTER_OFFSET_DEG {
                            if dirs.len() < rays_per_frame {
                                let zenith = (centre + off * along_zenith)
                                    .clamp(ZENITH_MIN_DEG, ZENITH_MAX_DEG);
                                // An angle across the bar is wider in azimuth off the horizon.
                                let spread = off * along_azimuth / zenith.to_radians().sin();
                                dirs.push(unit_from_zenith_azimuth(
                                    zenith.to_radians(),
                                    (azimuth + spread).to_radians(),
                                ));
                            }
                        }
                    }
                    dirs
                })
                .collect();
            Ok(frames)
        }
    }
}
