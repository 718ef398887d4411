//! The filter: obstacle points, the tracking model, path clearance and the candidate search.
//!
//! Arithmetic is f64 and follows the numpy reference (tests/shield_reference.py) operation for
//! operation, so the two agree to rounding of sin / cos.

use std::f64::consts::FRAC_PI_2;

use asyncnav_core::geometry;
use asyncnav_sim::state::{GOAL_OFFSET, QUATERNION, VELOCITY};

use crate::ShieldError;

/// Floats per state row (the simulator's observation, laid out as
/// [`asyncnav_sim::STATE_LAYOUT`] says) and per action.
pub use asyncnav_sim::STATE_DIM;
pub const ACTION_DIM: usize = 3;

/// Columns whose nearest return is within this of `r_max` are empty.
const EMPTY_TOLERANCE: f64 = 1e-3;
/// Bounds that keep one call's work finite: prediction steps, and candidates per env.
const MAX_STEPS: usize = 10_000;
const MAX_CANDIDATES: usize = 100_000;

/// Parameters of the filter (m, s, rad); see the Python `asyncnav.safety.SafetyShield`.
#[derive(Debug, Clone, PartialEq)]
pub struct ShieldParams {
    /// Least predicted distance from the vehicle's centre to any return.
    pub radius: f64,
    /// How far ahead a command's path is predicted, and the step of that prediction.
    pub horizon: f64,
    pub dt: f64,
    /// Tracking model: dead time (s), time constant (s), acceleration cap (m/s^2).
    pub delay: f64,
    pub tau: f64,
    pub a_max: f64,
    /// Candidate directions across the nose +- 90 deg, and fractions of the commanded speed.
    pub n_dirs: usize,
    pub speed_fractions: Vec<f64>,
    /// |y - y_goal| the path must stay inside; None: no band.
    pub half_width: Option<f64>,
    /// The image's azimuth grid (first column's lower edge, column width) and empty range.
    pub theta_min: f64,
    pub dtheta: f64,
    pub r_max: f64,
    /// Action scale (heading-frame m/s per unit action).
    pub v_max: [f64; 3],
}

impl ShieldParams {
    /// Every rule the parameters break, joined, or Ok.
    pub fn validate(&self) -> Result<(), ShieldError> {
        let finite = [
            self.radius,
            self.horizon,
            self.dt,
            self.delay,
            self.tau,
            self.a_max,
            self.theta_min,
            self.dtheta,
            self.r_max,
        ]
        .iter()
        .chain(&self.v_max)
        .chain(&self.speed_fractions)
        .chain(self.half_width.as_slice())
        .all(|x| x.is_finite());
        let rules = [
            ("every parameter finite", finite),
            ("radius > 0", self.radius > 0.0),
            (
                "0 < dt <= horizon",
                self.dt > 0.0 && self.dt <= self.horizon,
            ),
            (
                "horizon / dt <= 10000",
                self.horizon / self.dt <= MAX_STEPS as f64,
            ),
            (
                "delay >= 0, tau > 0, a_max > 0",
                self.delay >= 0.0 && self.tau > 0.0 && self.a_max > 0.0,
            ),
            // Each tracking step then moves v at most all the way to the command, which the
            // culling in `scene` relies on.
            ("dt <= tau", self.dt <= self.tau),
            ("n_dirs >= 2", self.n_dirs >= 2),
            (
                "speed_fractions in (0, 1]",
                !self.speed_fractions.is_empty()
                    && self.speed_fractions.iter().all(|&f| f > 0.0 && f <= 1.0),
            ),
            (
                "n_dirs * len(speed_fractions) <= 100000",
                self.n_dirs.saturating_mul(self.speed_fractions.len()) <= MAX_CANDIDATES,
            ),
            (
                "half_width is None or > radius",
                self.half_width.is_none_or(|w| w > self.radius),
            ),
            ("dtheta > 0", self.dtheta > 0.0),
            ("r_max > 0", self.r_max > 0.0),
            ("v_max > 0", self.v_max.iter().all(|&v| v > 0.0)),
        ];
        let broken: Vec<&str> = rules
            .iter()
            .filter(|(_, ok)| !ok)
            .map(|(name, _)| *name)
            .collect();
        if broken.is_empty() {
            Ok(())
        } else {
            Err(ShieldError::InvalidParams(broken.join(", ")))
        }
    }

    fn steps(&self) -> usize {
        // As Python's round(): ties to even.
        ((self.horizon / self.dt).round_ties_even() as usize).max(1)
    }

    /// Candidate commands (m/s) for a commanded speed: speed-fraction-major over directions,
    /// then a stop last; each clipped to the action box, so that what is checked is what flies.
    fn candidates(&self, speed: f64, unit: &[[f64; 2]], out: &mut Vec<[f64; 2]>) {
        out.clear();
        let (bx, by) = (self.v_max[0], self.v_max[1]);
        for &fraction in &self.speed_fractions {
            let s = speed * fraction;
            out.extend(
                unit.iter()
                    .map(|u| [(s * u[0]).clamp(-bx, bx), (s * u[1]).clamp(-by, by)]),
            );
        }
        out.push([0.0, 0.0]);
    }

    /// Unit vectors of the candidate directions, as numpy's linspace(-pi/2, pi/2, n_dirs).
    fn directions(&self) -> Vec<[f64; 2]> {
        let step = (FRAC_PI_2 - (-FRAC_PI_2)) / (self.n_dirs - 1) as f64;
        (0..self.n_dirs)
            .map(|i| {
                let a = if i + 1 == self.n_dirs {
                    FRAC_PI_2
                } else {
                    i as f64 * step + (-FRAC_PI_2)
                };
                [a.cos(), a.sin()]
            })
            .collect()
    }
}

/// One env's view: obstacle points and where it stands in the band.
struct Scene {
    points: Vec<[f64; 2]>,
    /// (y - y_goal, sin yaw, cos yaw, half width) when a band is given.
    band: Option<(f64, f64, f64, f64)>,
}

impl Scene {
    /// Least distance of the path flown under `command` from `v0` to any point and to the
    /// band's edges.
    fn clearance(&self, p: &ShieldParams, v0: [f64; 2], command: [f64; 2]) -> f64 {
        let mut v = v0;
        let mut pos = [0.0f64; 2];
        let mut least_sq = f64::INFINITY;
        let mut wall = f64::INFINITY;
        for t in 0..p.steps() {
            if t as f64 * p.dt >= p.delay {
                let acc = [(command[0] - v[0]) / p.tau, (command[1] - v[1]) / p.tau];
                let norm = (acc[0] * acc[0] + acc[1] * acc[1]).sqrt();
                let scale = 1.0f64.min(p.a_max / norm.max(1e-12));
                v = [v[0] + acc[0] * scale * p.dt, v[1] + acc[1] * scale * p.dt];
            }
            pos = [pos[0] + v[0] * p.dt, pos[1] + v[1] * p.dt];
            for q in &self.points {
                let (dx, dy) = (pos[0] - q[0], pos[1] - q[1]);
                least_sq = least_sq.min(dx * dx + dy * dy);
            }
            if let Some((lateral, s, c, half_width)) = self.band {
                let y = lateral + s * pos[0] + c * pos[1];
                wall = wall.min(half_width - y.abs());
            }
        }
        least_sq.sqrt().min(wall)
    }
}

/// The filter over a batch: `actions` (N, 3) in [-1, 1], `images` (N, n_phi, n_theta) ranges
/// (m), `states` (N, [`STATE_DIM`]), `aois` (N,) s. Writes the safe actions to `out` (N, 3) and whether
/// each was changed to `overridden` (N,). The vertical command always passes.
#[allow(clippy::too_many_arguments)]
pub fn filter_batch(
    p: &ShieldParams,
    actions: &[f32],
    images: &[f32],
    (n_phi, n_theta): (usize, usize),
    states: &[f32],
    aois: &[f32],
    out: &mut [f32],
    overridden: &mut [bool],
) -> Result<(), ShieldError> {
    p.validate()?;
    if n_phi == 0 || n_theta == 0 {
        return Err(ShieldError::EmptyImage { n_phi, n_theta });
    }
    let n = aois.len();
    let pixels = n_phi * n_theta;
    for (what, expected, got) in [
        ("actions", n * ACTION_DIM, actions.len()),
        ("images", n * pixels, images.len()),
        ("states", n * STATE_DIM, states.len()),
        ("out", n * ACTION_DIM, out.len()),
        ("overridden", n, overridden.len()),
    ] {
        if expected != got {
            return Err(ShieldError::LengthMismatch {
                what,
                expected,
                got,
            });
        }
    }
    for env in 0..n {
        for (what, values) in [
            ("action", &actions[env * ACTION_DIM..(env + 1) * ACTION_DIM]),
            ("image", &images[env * pixels..(env + 1) * pixels]),
            ("state", &states[env * STATE_DIM..(env + 1) * STATE_DIM]),
            ("aoi", &aois[env..env + 1]),
        ] {
            if !values.iter().all(|x| x.is_finite()) {
                return Err(ShieldError::NonFinite { what, env });
            }
        }
    }
    let unit = p.directions();
    let mut cands = Vec::new();
    let mut rooms = Vec::new();
    for env in 0..n {
        let action = &actions[env * ACTION_DIM..(env + 1) * ACTION_DIM];
        let state = &states[env * STATE_DIM..(env + 1) * STATE_DIM];
        let image = &images[env * pixels..(env + 1) * pixels];
        // As the simulator does, read the action inside [-1, 1].
        let command = [
            (action[0] as f64).clamp(-1.0, 1.0) * p.v_max[0],
            (action[1] as f64).clamp(-1.0, 1.0) * p.v_max[1],
        ];
        // The horizontal velocity, body frame (read as the heading frame's: the tilt is small).
        let v0 = [
            state[VELOCITY.start] as f64,
            state[VELOCITY.start + 1] as f64,
        ];
        let scene = scene(p, image, n_theta, state, aois[env] as f64, v0, command);
        let o = &mut out[env * ACTION_DIM..(env + 1) * ACTION_DIM];
        o.copy_from_slice(action);
        overridden[env] = scene.clearance(p, v0, command) < p.radius;
        if !overridden[env] {
            continue;
        }
        let speed = (command[0] * command[0] + command[1] * command[1]).sqrt();
        p.candidates(speed, &unit, &mut cands);
        rooms.clear();
        rooms.extend(cands.iter().map(|&c| scene.clearance(p, v0, c)));
        let chosen = cands[pick(&cands, &rooms, command, p.radius)];
        o[0] = (chosen[0] / p.v_max[0]).clamp(-1.0, 1.0) as f32;
        o[1] = (chosen[1] / p.v_max[1]).clamp(-1.0, 1.0) as f32;
    }
    Ok(())
}

/// The obstacle points and band position of one env. Only points the paths can come within
/// `radius` of are kept: no path (command or candidate) flies faster than max(|v0|, |command|),
/// since each tracking step moves v a fraction of at most dt / tau <= 1 (a validated rule) of
/// the way to the command, and no candidate is faster than the command; so a point beyond
/// radius + steps * dt * that speed is farther than radius from every predicted position.
fn scene(
    p: &ShieldParams,
    image: &[f32],
    n_theta: usize,
    state: &[f32],
    aoi: f64,
    v0: [f64; 2],
    command: [f64; 2],
) -> Scene {
    let fastest = (v0[0] * v0[0] + v0[1] * v0[1])
        .sqrt()
        .max((command[0] * command[0] + command[1] * command[1]).sqrt());
    let reach = p.radius + p.steps() as f64 * p.dt * fastest + 1e-6;
    let moved = [v0[0] * aoi, v0[1] * aoi];
    let mut points = Vec::with_capacity(n_theta);
    for c in 0..n_theta {
        let r = image
            .iter()
            .skip(c)
            .step_by(n_theta)
            .fold(f32::INFINITY, |m, &x| m.min(x)) as f64;
        if r >= p.r_max - EMPTY_TOLERANCE {
            continue;
        }
        let theta = p.theta_min + (c as f64 + 0.5) * p.dtheta;
        let q = [r * theta.cos() - moved[0], r * theta.sin() - moved[1]];
        if (q[0] * q[0] + q[1] * q[1]).sqrt() < reach {
            points.push(q);
        }
    }
    let band = p.half_width.map(|half_width| {
        let (lateral, s, c) = band_position(state);
        (lateral, s, c, half_width)
    });
    Scene { points, band }
}

/// (y - y_goal, sin yaw, cos yaw) from the goal offset (body frame) and the attitude.
fn band_position(state: &[f32]) -> (f64, f64, f64) {
    let goal_offset: [f64; 3] = std::array::from_fn(|i| state[GOAL_OFFSET.start + i] as f64);
    let q: [f64; 4] = std::array::from_fn(|i| state[QUATERNION.start + i] as f64);
    let yaw = geometry::yaw(q);
    // World-frame y of the goal offset: the second row of the attitude's rotation.
    let goal_y = geometry::dot(geometry::rotation(q)[1], goal_offset);
    (-goal_y, yaw.sin(), yaw.cos())
}

/// Index of the candidate to fly: the safe one nearest the command (the stop only when no
/// moving candidate is safe), else the roomiest. Ties go to the lowest index.
fn pick(cands: &[[f64; 2]], rooms: &[f64], command: [f64; 2], radius: f64) -> usize {
    let stop = cands.len() - 1;
    let moving_safe = rooms[..stop].iter().any(|&r| r >= radius);
    let mut best: Option<(usize, f64)> = None;
    for (k, (c, &room)) in cands.iter().zip(rooms).enumerate() {
        let safe = room >= radius && (k < stop || !moving_safe);
        if !safe {
            continue;
        }
        let (dx, dy) = (c[0] - command[0], c[1] - command[1]);
        let cost = dx * dx + dy * dy;
        if best.is_none_or(|(_, b)| cost < b) {
            best = Some((k, cost));
        }
    }
    best.map(|(k, _)| k).unwrap_or_else(|| {
        let mut roomiest = 0;
        for (k, &room) in rooms.iter().enumerate() {
            if room > rooms[roomiest] {
                roomiest = k;
            }
        }
        roomiest
    })
}
