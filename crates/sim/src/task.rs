//! The navigation task of one episode (paper Section V): a prism forest, a start at one end of
//! the path, the goal at the other, a desired speed and the limits that end the episode.

use std::sync::Arc;

use asyncnav_core::EnvRng;
use asyncnav_world::{Backend, ForestParams, Motion, Mover, Shape, ShapeKind, Trunk, World};

use crate::error::{SimError, invalid};

/// A world every episode flies instead of a drawn forest, from `start` to `goal` (world
/// frame, m). The route runs along +x like the forest's: the area's limits are the task's,
/// measured from `start` and `goal` (see [`Episode::out_of_limits`]).
#[derive(Debug, Clone)]
pub struct GivenWorld {
    pub world: Arc<World>,
    pub start: [f32; 3],
    pub goal: [f32; 3],
}

impl PartialEq for GivenWorld {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.world, &other.world)
            && self.start == other.start
            && self.goal == other.goal
    }
}

/// What every episode of a batch draws from. Lengths in m, speeds in m/s, times in s.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskConfig {
    /// Path length along x: start near x = 0, goal at x = path_length (the paper: 20 m).
    pub path_length: f32,
    /// Width of the forest across y (centred on y = 0). Wider than the flight area
    /// (`flight_half_width`) so that prisms stand everywhere a pilot may fly and beyond: no
    /// route runs round the forest, and the image near the limit looks like the forest.
    pub width: f32,
    /// Prisms per m^2 per episode, uniform in [lo, hi] (the paper's training: 0.1-0.3); fixed
    /// when lo == hi (its Table I: 0.2), and then no draw is taken from the episode's stream,
    /// so a fixed density deals the same worlds as before ranges existed.
    pub density: (f32, f32),
    /// Horizontal side lengths of the prisms (the paper: 0.4-0.6 m).
    pub side: (f32, f32),
    /// Prism heights; all taller than the height corridor so that no policy can fly over.
    pub height: (f32, f32),
    /// Desired speed per episode, uniform in [lo, hi] (the paper's training: [1, 4]); fixed
    /// when lo == hi (the paper's evaluation: 2.5).
    pub v_des: (f32, f32),
    /// Start and goal y are uniform in [-lateral, lateral] (2 lateral < flight_half_width, so
    /// the start lies inside the goal's band).
    pub lateral: f32,
    /// Flight height of start and goal.
    pub flight_height: f32,
    /// No prism footprint within this distance of the start or the goal.
    pub clear_radius: f32,
    /// The goal is reached within this distance (3-D).
    pub goal_radius: f32,
    /// The vehicle is a sphere of this radius for collisions (the Hummingbird's arm is 0.17 m;
    /// 0.3 m adds the propellers and a margin).
    pub vehicle_radius: f32,
    /// The vehicle's body as a box of these full sides (m, body frame: arms and guards) at its
    /// attitude for collisions; None: the sphere of `vehicle_radius`.
    pub vehicle_body: Option<[f32; 3]>,
    /// Flying more than this before x = 0 or beyond x = path_length ends the episode (a limit
    /// violation).
    pub area_margin: f32,
    /// Flying farther than this across the path from the goal (|y - y_goal| >
    /// flight_half_width) ends the episode (a limit violation): the paper's "designated flight
    /// area". Measured from the goal, so a policy knows where the limit is from the goal
    /// offset it observes; from the forest's centre line it would be uncertain by `lateral`.
    /// Keep lateral + flight_half_width <= width / 2, or the band reaches past the prisms (a
    /// narrow forest with no prisms, as in some tests, needs no such care).
    pub flight_half_width: f32,
    /// Flying above this ends the episode (a limit violation).
    pub ceiling: f32,
    /// Time limit = factor x path_length / v_des + slack (truncation, not failure).
    pub time_limit_factor: f32,
    pub time_limit_slack: f32,
    /// What the forest's trunks are.
    pub trunk: Trunk,
    /// Walkers per episode that cross the route ([`Walker`]), as rapier kinematic bodies.
    pub dynamic_obstacles: usize,
    /// The walkers' speeds, m/s, uniform per walker.
    pub dynamic_speed: (f32, f32),
    /// A world flown in every episode instead of a forest (None: draw forests).
    pub world: Option<GivenWorld>,
}

impl Default for TaskConfig {
    fn default() -> Self {
        Self {
            path_length: 20.0,
            width: 16.0,
            density: (0.2, 0.2),
            side: (0.4, 0.6),
            height: (3.0, 6.0),
            v_des: (1.0, 4.0),
            lateral: 2.0,
            flight_height: 1.5,
            clear_radius: 1.0,
            goal_radius: 1.0,
            vehicle_radius: 0.3,
            vehicle_body: None,
            area_margin: 3.0,
            flight_half_width: 5.0,
            ceiling: 4.0,
            time_limit_factor: 2.0,
            time_limit_slack: 2.0,
            trunk: Trunk::Prism,
            world: None,
            dynamic_obstacles: 0,
            dynamic_speed: (0.5, 1.5),
        }
    }
}

impl TaskConfig {
    /// Make the vehicle a sphere of radius `r` m, raising `clear_radius` to `r` where it is
    /// smaller: a prism within the vehicle's radius of the start would be a collision before the
    /// first step ([`Self::validate`] requires clear_radius >= vehicle_radius).
    pub fn set_vehicle_radius(&mut self, r: f32) {
        self.vehicle_radius = r;
        self.clear_radius = self.clear_radius.max(r);
    }

    /// Make the vehicle a box of full sides `size` (m) at its attitude; `vehicle_radius`
    /// becomes the box's half-diagonal, the sphere holding it, for the rules on start, goal and
    /// clearance ([`Self::set_vehicle_radius`]).
    pub fn set_vehicle_body(&mut self, size: [f32; 3]) {
        self.vehicle_body = Some(size);
        let r = 0.5 * (size[0] * size[0] + size[1] * size[1] + size[2] * size[2]).sqrt();
        self.set_vehicle_radius(r);
    }

    /// Check every field; the error names the rule broken.
    pub fn validate(&self) -> Result<(), SimError> {
        let rules = [
            ("path_length > 0", self.path_length > 0.0),
            ("width > 0", self.width > 0.0),
            (
                "0 <= density.0 <= density.1",
                0.0 <= self.density.0 && self.density.0 <= self.density.1,
            ),
            (
                "0 < side.0 <= side.1",
                0.0 < self.side.0 && self.side.0 <= self.side.1,
            ),
            (
                "0 < height.0 <= height.1",
                0.0 < self.height.0 && self.height.0 <= self.height.1,
            ),
            (
                "0 < v_des.0 <= v_des.1",
                0.0 < self.v_des.0 && self.v_des.0 <= self.v_des.1,
            ),
            (
                "0 <= lateral <= width / 2",
                0.0 <= self.lateral && self.lateral <= self.width / 2.0,
            ),
            (
                "2 lateral < flight_half_width",
                2.0 * self.lateral < self.flight_half_width,
            ),
            (
                "vehicle_radius < flight_height < ceiling",
                self.vehicle_radius < self.flight_height && self.flight_height < self.ceiling,
            ),
            (
                "clear_radius >= vehicle_radius",
                self.clear_radius >= self.vehicle_radius,
            ),
            ("goal_radius > 0", self.goal_radius > 0.0),
            ("vehicle_radius > 0", self.vehicle_radius > 0.0),
            (
                "vehicle_body sides > 0",
                self.vehicle_body
                    .is_none_or(|b| b.iter().all(|v| v.is_finite() && *v > 0.0)),
            ),
            ("area_margin >= 0", self.area_margin >= 0.0),
            ("time_limit_factor > 0", self.time_limit_factor > 0.0),
            ("time_limit_slack >= 0", self.time_limit_slack >= 0.0),
            (
                "0 < dynamic_speed.0 <= dynamic_speed.1",
                0.0 < self.dynamic_speed.0 && self.dynamic_speed.0 <= self.dynamic_speed.1,
            ),
            ("dynamic_obstacles <= 100", self.dynamic_obstacles <= 100),
        ];
        let finite = [
            self.path_length,
            self.width,
            self.density.0,
            self.density.1,
            self.side.0,
            self.side.1,
            self.height.0,
            self.height.1,
            self.v_des.0,
            self.v_des.1,
            self.lateral,
            self.flight_height,
            self.clear_radius,
            self.goal_radius,
            self.vehicle_radius,
            self.area_margin,
            self.flight_half_width,
            self.ceiling,
            self.time_limit_factor,
            self.time_limit_slack,
            self.dynamic_speed.0,
            self.dynamic_speed.1,
        ];
        if !finite.iter().all(|v| v.is_finite()) {
            return invalid("task: every value must be finite".into());
        }
        if let Some((rule, _)) = rules.iter().find(|(_, ok)| !ok) {
            return invalid(format!("task: {rule} is violated"));
        }
        match &self.world {
            Some(given) => self.validate_route(given),
            None => Ok(()),
        }
    }

    /// A given world's start and goal: finite, the goal ahead along +x, the start inside the
    /// goal's band, both above the vehicle's radius and below the ceiling, and neither within
    /// the vehicle's radius of an obstacle.
    fn validate_route(&self, given: &GivenWorld) -> Result<(), SimError> {
        let (s, g) = (given.start, given.goal);
        if !s.iter().chain(&g).all(|v| v.is_finite()) {
            return invalid(format!(
                "world: start and goal must be finite, got {s:?} and {g:?}"
            ));
        }
        let rules = [
            ("goal.x > start.x (the route runs along +x)", g[0] > s[0]),
            (
                "|start.y - goal.y| < flight_half_width",
                (s[1] - g[1]).abs() < self.flight_half_width,
            ),
            (
                "vehicle_radius < start.z, goal.z < ceiling",
                [s[2], g[2]]
                    .iter()
                    .all(|z| *z > self.vehicle_radius && *z < self.ceiling),
            ),
        ];
        if let Some((rule, _)) = rules.iter().find(|(_, ok)| !ok) {
            return invalid(format!(
                "world: {rule} is violated (start {s:?}, goal {g:?})"
            ));
        }
        let mut clearance = [0.0f32; 2];
        given
            .world
            .distance(&[s, g], Backend::Kernel, &mut clearance)
            .map_err(|e| SimError::component("world", e))?;
        for (name, p, c) in [("start", s, clearance[0]), ("goal", g, clearance[1])] {
            if c <= self.vehicle_radius {
                return invalid(format!(
                    "world: the {name} {p:?} lies {c} m from an obstacle, within the vehicle \
                     radius {} m",
                    self.vehicle_radius
                ));
            }
        }
        Ok(())
    }
}

/// One drawn episode.
#[derive(Debug, Clone)]
pub struct Episode {
    pub world: World,
    pub start: [f32; 3],
    pub goal: [f32; 3],
    pub v_des: f32,
    /// Prisms per m^2 of this episode's forest (0 for a given world).
    pub density: f32,
    /// Seconds.
    pub time_limit: f64,
}

/// A person crossing the route: an upright capsule 1.7 m tall (radius 0.25 m) walking straight
/// across it at a drawn speed, timed to reach the route line about when a vehicle flying at the
/// episode's desired speed does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Walker {
    /// Where it is at time 0 (its centre, m).
    pub start: [f32; 3],
    /// m/s, world frame (across the route).
    pub velocity: [f32; 3],
}

impl Walker {
    pub const RADIUS: f32 = 0.25;
    pub const HEIGHT: f32 = 1.7;

    /// Draw one: where it crosses (20-80 % of the way along the route), when (the vehicle's
    /// arrival time at v_des, times 0.7-1.3), its speed and from which side.
    pub fn draw(cfg: &TaskConfig, episode: &Episode, rng: &mut EnvRng) -> Self {
        let (s, g) = (episode.start, episode.goal);
        let along = rng.uniform(0.2, 0.8) as f32;
        let x = s[0] + along * (g[0] - s[0]);
        let y_route = s[1] + along * (g[1] - s[1]);
        let speed = rng.uniform(
            f64::from(cfg.dynamic_speed.0),
            f64::from(cfg.dynamic_speed.1),
        ) as f32;
        let side = if rng.uniform(0.0, 1.0) < 0.5 {
            -1.0
        } else {
            1.0
        };
        let arrival = (x - s[0]) / episode.v_des * rng.uniform(0.7, 1.3) as f32;
        Self {
            start: [x, y_route - side * speed * arrival, 0.5 * Self::HEIGHT],
            velocity: [0.0, side * speed, 0.0],
        }
    }

    /// The walker as a mover: a capsule on a straight path.
    pub fn mover(&self) -> Mover {
        Mover {
            shape: Shape::upright(
                ShapeKind::Capsule {
                    radius: Self::RADIUS,
                    height: Self::HEIGHT - 2.0 * Self::RADIUS,
                },
                self.start,
            ),
            motion: Motion::Straight {
                velocity: self.velocity,
            },
        }
    }
}

impl Episode {
    /// Draw an episode from `rng`: the forest's own seed comes from the stream, so the same
    /// (seed, env, episode number) always gives the same world. A given world is flown from
    /// its start to its goal; only the desired speed is drawn.
    pub fn draw(cfg: &TaskConfig, rng: &mut EnvRng) -> Result<Self, SimError> {
        let mut episode = Self::draw_static(cfg, rng)?;
        if cfg.dynamic_obstacles > 0 {
            let walkers = (0..cfg.dynamic_obstacles)
                .map(|_| Walker::draw(cfg, &episode, rng).mover())
                .collect();
            episode.world = episode
                .world
                .with_movers(walkers)
                .map_err(|e| SimError::component("movers", e))?;
        }
        Ok(episode)
    }

    /// The episode's route, speed and static world; no draw is taken for walkers, so a
    /// batch without them deals the same worlds as before walkers existed.
    fn draw_static(cfg: &TaskConfig, rng: &mut EnvRng) -> Result<Self, SimError> {
        if let Some(given) = &cfg.world {
            let v_des = rng.uniform(f64::from(cfg.v_des.0), f64::from(cfg.v_des.1)) as f32;
            return Ok(Self {
                world: (*given.world).clone(),
                start: given.start,
                goal: given.goal,
                v_des,
                density: 0.0,
                time_limit: Self::time_limit(cfg, given.goal[0] - given.start[0], v_des),
            });
        }
        let lateral =
            |rng: &mut EnvRng| rng.uniform(-f64::from(cfg.lateral), f64::from(cfg.lateral)) as f32;
        let start = [0.0, lateral(rng), cfg.flight_height];
        let goal = [cfg.path_length, lateral(rng), cfg.flight_height];
        let v_des = rng.uniform(f64::from(cfg.v_des.0), f64::from(cfg.v_des.1)) as f32;
        let (lo, hi) = cfg.density;
        let density = if lo < hi {
            rng.uniform(f64::from(lo), f64::from(hi)) as f32
        } else {
            lo
        };
        let params = ForestParams {
            length: cfg.path_length,
            width: cfg.width,
            density,
            side: cfg.side,
            height: cfg.height,
            keep_clear: vec![
                [start[0], start[1], cfg.clear_radius],
                [goal[0], goal[1], cfg.clear_radius],
            ],
            seed: rng.next_u64(),
            trunk: cfg.trunk,
        };
        let world = World::forest(&params).map_err(|e| SimError::component("forest", e))?;
        Ok(Self {
            world,
            start,
            goal,
            v_des,
            density,
            time_limit: Self::time_limit(cfg, cfg.path_length, v_des),
        })
    }

    /// factor x path / v_des + slack, seconds, for a route of `path` m along x.
    fn time_limit(cfg: &TaskConfig, path: f32, v_des: f32) -> f64 {
        f64::from(cfg.time_limit_factor) * f64::from(path) / f64::from(v_des)
            + f64::from(cfg.time_limit_slack)
    }

    /// Whether `p` is outside the flight area or above the ceiling: more than `area_margin`
    /// before the start or beyond the goal along x, more than `flight_half_width` across from
    /// the goal.
    pub fn out_of_limits(&self, cfg: &TaskConfig, p: [f32; 3]) -> bool {
        let m = cfg.area_margin;
        p[0] < self.start[0] - m
            || p[0] > self.goal[0] + m
            || (p[1] - self.goal[1]).abs() > cfg.flight_half_width
            || p[2] > cfg.ceiling
    }

    /// Whether `p` is within the goal radius.
    pub fn reached(&self, cfg: &TaskConfig, p: [f32; 3]) -> bool {
        let d2: f32 = p
            .iter()
            .zip(self.goal)
            .map(|(a, b)| (a - b) * (a - b))
            .sum();
        d2 <= cfg.goal_radius * cfg.goal_radius
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn episode(cfg: &TaskConfig) -> Episode {
        Episode::draw(cfg, &mut EnvRng::for_episode(7, 0, 0)).expect("a valid task draws")
    }

    #[test]
    fn the_flight_area_is_narrower_than_the_forest() {
        let cfg = TaskConfig::default();
        let ep = episode(&cfg);
        let (x, y, z) = (10.0, ep.goal[1], cfg.flight_height);
        assert!(y != 0.0 && y.abs() <= cfg.lateral);
        assert!(!ep.out_of_limits(&cfg, [x, y + 4.9, z]));
        assert!(ep.out_of_limits(&cfg, [x, y + 5.1, z]));
        assert!(ep.out_of_limits(&cfg, [x, y - 5.1, z]));
        // Still inside the forest's width there: prisms stand beyond the limit.
        assert!(cfg.lateral + 5.1 < cfg.width / 2.0);
        assert!(ep.out_of_limits(&cfg, [-cfg.area_margin - 0.1, 0.0, z]));
        assert!(ep.out_of_limits(&cfg, [cfg.path_length + cfg.area_margin + 0.1, 0.0, z]));
        assert!(ep.out_of_limits(&cfg, [x, 0.0, cfg.ceiling + 0.1]));
        assert!(!ep.out_of_limits(&cfg, [cfg.path_length + 1.0, 0.0, z]));
    }

    #[test]
    fn starts_and_goals_lie_inside_the_flight_area() {
        let cfg = TaskConfig {
            lateral: 2.4,
            ..TaskConfig::default()
        };
        cfg.validate().expect("valid");
        for episode_number in 0..50 {
            let ep = Episode::draw(&cfg, &mut EnvRng::for_episode(3, 1, episode_number)).unwrap();
            assert!(!ep.out_of_limits(&cfg, ep.start) && !ep.out_of_limits(&cfg, ep.goal));
        }
        let bad = TaskConfig {
            flight_half_width: 4.0,
            ..cfg
        };
        let err = bad.validate().unwrap_err().to_string();
        assert!(err.contains("2 lateral < flight_half_width"), "{err}");
    }
}
