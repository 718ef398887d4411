"""A classical mapping planner: a local map from the LiDAR frames, a path with clearance on it.

The baseline of the EGO-Planner-v2 / Fast-Planner class: it sees only what the learned policy
sees (the pseudo-image, the state and the AoI of a ForestNav observation; the mission's start
and goal from ``env.batch.start_goal``, as any planner is given its goal) and never the true
world.

- **Odometry.** Position = goal - R(q) p_rel from the state (p_rel body frame, q world from
  body). The pilot keeps each env's poses of the last ``history_s`` seconds.
- **Fusion.** A frame is new where ``env.new_frame`` says so; it was measured ``aoi`` seconds
  before the observation, so its points (:func:`~asyncnav.envs.nav.scan_points_world`, each
  return at its pixel's centre direction) are placed with the pose at t - aoi, interpolated
  from that history. The prisms are vertical, so the map is a 2-D log-odds grid at flight
  height over the episode's start-goal box (:meth:`GridPathPlanner.grid_frame`): a return
  above ``ground_cut`` marks its cell hit, and the near-horizontal rays (within
  ``carve_elevation`` of the horizon, and only where they stay within ``carve_dz`` of the
  sensor's height, below every prism's top) mark the cells they cross free up to
  ``carve_margin`` short of their return, as the grid maps of those planners raycast. A cell is
  occupied while its log-odds is above zero: one hit marks it and three misses clear a cell
  hit once (a cell seen hit again and again saturates at 3.5 and takes nine). The fusion runs
  in Rust (``asyncnav._core.fuse_frame``): a frame's rays cross tens of thousands of cells.
- **Planning.** The clearance grid is the Euclidean distance transform of the occupied cells
  (:func:`map_clearance`), and the path is :meth:`GridPathPlanner.cost_to_go`'s Dijkstra from the
  goal with the clearance cost that :class:`~asyncnav.pilots.ForestPlanner` uses on the true
  world. Dijkstra, not A*: EGO-Planner and Fast-Planner seed their optimiser with an A* path
  from the vehicle, but a cost-to-go field from the goal gives every cell its way on, so the
  tracker stays on a path wherever the vehicle drifts between two replans, and the Rust
  Dijkstra over the whole grid (about 22 000 cells, ``asyncnav._core.grid_cost_to_go``) takes
  under 2 ms. Unknown space is free, as those planners assume; cells never seen cost nothing
  extra.
- **Rates.** A frame is fused when it was measured at least ``fuse_interval_s`` (0.1 s) after
  the last fused one, and the plan is renewed at each fusion, at most every ``replan_s``
  (0.1 s). At the 10 Hz of async perception every frame is fused. With 100 Hz perception one
  frame in ten is: the log-odds steps are per frame, so at 100 Hz the misses clear a cell
  that a prism's edge hit in earlier frames ten times sooner, and the map loses the edges
  (every frame fused: 85.5 % against 92.2 % on 256 selection worlds at Table I's setting;
  91.4 % at 10 Hz).
  The replanning cap also bounds the cost: one replan costs about as much as ten control
  steps of the simulator for 64 envs.
- **Tracking** at the control rate along the plan (:meth:`GridPathPlanner._act_one`): the
  heading-frame velocity command towards the path look_ahead_s ahead at the state's v_des,
  slower at low clearance, divided by v_max.

The pilot's clock advances ``env.step_dt`` per step (the perception period in sync timing). A
new episode of an env (autoreset included) shows as a new ``env.episode_id``; its map, pose
history and plan are then dropped.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np
from scipy.ndimage import distance_transform_edt

from asyncnav import _core
from asyncnav.envs.nav import scan_points_world
from asyncnav.geometry import quaternion_matrix
from asyncnav.pilots.base import frame_is_new
from asyncnav.pilots.planner import GridPathPlanner, _Plan
from asyncnav.spec import DEFAULT_GRID, STATE


def map_clearance(occupied: np.ndarray, cell: float) -> np.ndarray:
    """Clearance (H, W) m of a 2-D occupancy grid ``occupied`` (H, W) bool of square cells of
    ``cell`` m: each cell centre's distance to the nearest occupied cell's centre (0 on one),
    +inf everywhere when none is occupied."""
    if not occupied.any():
        return np.full(occupied.shape, np.inf)
    return distance_transform_edt(~occupied) * cell


def interpolate_pose(
    times: np.ndarray, positions: np.ndarray, quaternions: np.ndarray, t: float
) -> tuple[np.ndarray, np.ndarray]:
    """(position (3,), unit quaternion (4,) w x y z) at time ``t`` s from a pose history of
    ascending ``times`` (K,), ``positions`` (K, 3), ``quaternions`` (K, 4): linear in position,
    normalised linear (nlerp, on the nearer hemisphere) in attitude, held at the ends."""
    k = int(np.searchsorted(times, t))
    if k == 0:
        return positions[0].copy(), quaternions[0] / np.linalg.norm(quaternions[0])
    if k == len(times):
        return positions[-1].copy(), quaternions[-1] / np.linalg.norm(quaternions[-1])
    s = (t - times[k - 1]) / (times[k] - times[k - 1])
    q0, q1 = quaternions[k - 1], quaternions[k]
    q1 = q1 if q0 @ q1 >= 0 else -q1
    q = (1 - s) * q0 + s * q1
    return (1 - s) * positions[k - 1] + s * positions[k], q / np.linalg.norm(q)


@dataclass
class _EnvMap:
    """One env's episode: its key (start and goal), log-odds grid, pose history, plan."""

    key: tuple[int | None, bytes]  # (episode id, start and goal)
    goal: np.ndarray  # (3,) world
    origin: np.ndarray  # (2,) world x, y of cell (0, 0)'s centre
    log_odds: np.ndarray  # (H + 2 border, W) float64
    border: int  # rows of the map beyond each side of the planning grid
    poses: deque  # (t s, position (3,), quaternion (4,)), oldest first
    t: float = 0.0  # time of the latest observation since the episode's first, s
    plan: _Plan | None = None
    planned_at: float = -np.inf
    fused_measured: float = -np.inf  # measurement time of the last fused frame, s
    stale: bool = True  # a frame was fused since the plan was made


@dataclass
class MappingPlanner(GridPathPlanner):
    """Parameters (m, s, rad) of :class:`~asyncnav.pilots.planner.GridPathPlanner` (grid,
    clearance cost, tracking) and the mapping ones below. Defaults suit ForestNav's default
    task and :data:`~asyncnav.spec.DEFAULT_GRID`."""

    #: Returns at or below this height (m) are the ground, not prisms.
    ground_cut: float = 0.6
    #: A return marks its cell and those up to this far (m) behind it along the ray.
    hit_depth: float = 0.0
    #: Rays whose pixel-centre elevation is within this of the horizon (rad) clear cells.
    carve_elevation: float = 0.14
    #: ... only while within this height (m) of the sensor: a ray climbing over a prism's top
    #: would clear the prism (the prisms stand at least 3 m, the flight is at 1.5 m).
    carve_dz: float = 0.8
    #: ... and up to this distance (m) short of their return.
    carve_margin: float = 0.2
    #: Log-odds change per frame of a hit cell and of a cleared one, and the bounds.
    hit: float = 0.85
    miss: float = -0.4
    log_odds_bounds: tuple[float, float] = (-2.0, 3.5)
    #: Shortest time (s) between the measurements of two fused frames of an env; a frame
    #: measured sooner after the last fused one is not fused (0 fuses every frame). The
    #: log-odds steps are per frame, tuned at 10 Hz (module docstring: Rates).
    fuse_interval_s: float = 0.1
    #: Seconds of pose history kept per env (frames older than this use its oldest pose).
    history_s: float = 0.5
    #: Shortest time between two replans of an env, s.
    replan_s: float = 0.1
    #: The plan leaves out the map's columns more than this (m) behind the vehicle.
    plan_behind: float = 2.0
    #: The map reaches this far (m) beyond the planning grid's sides (half_width), so that
    #: prisms just outside the flight band count in the clearance inside it.
    map_border: float = 1.0
    _maps: dict[int, _EnvMap] = field(default_factory=dict, repr=False)

    def reset(self) -> None:
        """Forget the maps, pose histories and plans of earlier flights."""
        self._maps.clear()

    def occupancy(self, env: int) -> tuple[np.ndarray, np.ndarray]:
        """(origin (2,) world x, y of cell (0, 0)'s centre, occupied (H, W) bool) of env
        ``env``'s map; row i, column j lie at origin + cell (j, i)."""
        m = self._maps[env]
        return m.origin.copy(), m.log_odds > 0.0

    def act(self, obs: Mapping[str, np.ndarray], env: Any) -> np.ndarray:
        """Actions (N, 3) float32 in [-1, 1] for a ForestNavVectorEnv ``env`` whose latest
        observation is ``obs`` (image, state, aoi); of the env it reads only
        ``env.new_frame``, ``env.episode_id``, ``env.step_dt`` (the time one step advances;
        the batch's control period for an env without it) and ``env.batch.start_goal``."""
        batch = env.batch
        state = np.asarray(obs["state"], np.float64)
        images = np.asarray(obs["image"])
        aoi = np.asarray(obs["aoi"], np.float64).reshape(-1)
        new = frame_is_new(env, len(state))
        episodes = getattr(env, "episode_id", None)
        dt = float(getattr(env, "step_dt", batch.control_dt))
        commands = np.zeros((len(state), 3))
        for n in range(len(state)):
            start, goal = (np.asarray(p, np.float64) for p in batch.start_goal(n))
            episode = None if episodes is None else int(episodes[n])
            m = self._map_for(n, episode, start, goal, dt)
            q = state[n, STATE.quaternion].copy()
            position = goal - quaternion_matrix(q) @ state[n, STATE.goal_offset]
            m.poses.append((m.t, position, q))
            measured = m.t - aoi[n]
            # The tolerance absorbs the float32 AoI's rounding of a period's multiple.
            if new[n] and measured - m.fused_measured >= self.fuse_interval_s - 1e-6:
                self._fuse(m, images[n, 0], measured)
                # The interval runs from the first sensor frame: an episode's first image (its
                # reset observation, AoI 0 by convention) is not on the sensor's clock.
                if m.t > 0.0:
                    m.fused_measured = measured
            if m.plan is None or (m.stale and m.t - m.planned_at >= self.replan_s - 1e-9):
                m.plan = self._replan(m, position)
                m.planned_at, m.stale = m.t, False
            commands[n] = self._act_one(m.plan, position, state[n])
            m.t += dt
        return self._action(commands)

    def _replan(self, m: _EnvMap, position: np.ndarray) -> _Plan:
        """The plan of map m's clearance over its columns from ``plan_behind`` m behind
        ``position`` (3,) on: the cells further behind, which the vehicle has passed, would
        only slow Dijkstra down."""
        clearance = map_clearance(m.log_odds > 0.0, self.cell)
        rows = clearance.shape[0] - 2 * m.border
        j0 = int(
            np.clip(
                np.rint((position[0] - self.plan_behind - m.origin[0]) / self.cell),
                0,
                clearance.shape[1] - 1,
            )
        )
        origin = m.origin + self.cell * np.array([j0, m.border])
        return self.cost_to_go(clearance[m.border : m.border + rows, j0:], origin, m.goal)

    def _map_for(
        self, n: int, episode: int | None, start: np.ndarray, goal: np.ndarray, dt: float
    ) -> _EnvMap:
        """Env n's map, a clear one at a new episode (a new episode id, or a new start and
        goal where the env has no ids): two episodes may share their start and goal."""
        key = (episode, start.tobytes() + goal.tobytes())
        m = self._maps.get(n)
        if m is None or m.key != key:
            origin, (height, width) = self.grid_frame(start, goal)
            border = round(self.map_border / self.cell)
            origin = origin - np.array([0.0, border * self.cell])
            history = max(2, round(self.history_s / dt) + 1)
            grid = np.zeros((height + 2 * border, width))
            m = _EnvMap(key, goal, origin, grid, border, deque(maxlen=history))
            self._maps[n] = m
        return m

    def _fuse(self, m: _EnvMap, image: np.ndarray, measured: float) -> None:
        """Add a pseudo-image (n_phi, n_theta) m measured at time ``measured`` s to map m."""
        times = np.array([p[0] for p in m.poses])
        positions = np.array([p[1] for p in m.poses])
        quaternions = np.array([p[2] for p in m.poses])
        position, q = interpolate_pose(times, positions, quaternions, measured)
        ends, returns, level = frame_rays(image, position, q, carve_elevation=self.carve_elevation)
        # The hits and the rays' sampling at half a cell, and the once-per-frame log-odds
        # update, in Rust (a frame crosses tens of thousands of cells).
        _core.fuse_frame(
            m.log_odds,
            ends,
            returns,
            level,
            position,
            origin=m.origin,
            cell=self.cell,
            ground_cut=self.ground_cut,
            hit_depth=self.hit_depth,
            carve_dz=self.carve_dz,
            carve_margin=self.carve_margin,
            hit=self.hit,
            miss=self.miss,
            bounds=self.log_odds_bounds,
        )
        m.stale = True


def frame_rays(
    image: np.ndarray,
    position: np.ndarray,
    quaternion: np.ndarray,
    *,
    carve_elevation: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ends (K, 3) world m, returns (K,) bool, level (K,) bool) of one pseudo-image (n_phi,
    n_theta) of :data:`~asyncnav.spec.DEFAULT_GRID` taken from ``position`` (3,) with
    attitude ``quaternion`` (4,), K = n_phi n_theta in pixel order: every pixel's end point
    along its centre direction (its return, or the sensor's range where none); which are
    returns (range < r_max; the kernel leaves out the ground's); which rays lie within
    ``carve_elevation`` rad of the horizon (they clear the cells they cross)."""
    grid = DEFAULT_GRID
    ends = scan_points_world(image, position, quaternion, r_max=np.inf)
    returns = image.reshape(-1) < grid.r_max
    level = level_rays(image.shape, carve_elevation)
    return np.ascontiguousarray(ends, np.float64), returns, level


@lru_cache(maxsize=8)
def level_rays(shape: tuple[int, int], carve_elevation: float) -> np.ndarray:
    """(n_phi n_theta,) bool, read-only: the pixels of an image of ``shape`` on
    :data:`~asyncnav.spec.DEFAULT_GRID` whose centre ray lies within ``carve_elevation`` rad
    of the horizon; the same for every frame, so computed once."""
    grid = DEFAULT_GRID
    phi = grid.phi_min + (np.arange(shape[0]) + 0.5) * grid.dphi
    level = np.repeat(np.abs(0.5 * np.pi - phi) <= carve_elevation, shape[1])
    level.flags.writeable = False
    return level
