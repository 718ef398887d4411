"""The classical mapping planner: frame fusion at the pose of measurement time against a
trigonometric reference, clearance against brute force, paths that keep their clearance, and
flights through ForestNav worlds without the true world."""

from __future__ import annotations

import numpy as np
import pytest

from asyncnav.envs.nav import ForestNavVectorEnv
from asyncnav.evaluation.evaluate import evaluate
from asyncnav.pilots import SCRIPTED, make_pilot
from asyncnav.pilots.mapping import MappingPlanner, interpolate_pose, map_clearance
from asyncnav.spec import DEFAULT_GRID, DESIRED_SPEED, STATE, STATE_DIM


class _Batch:
    """What a pilot may read of a batch: the mission (start, goal) and the control period."""

    def __init__(self, start, goal, control_dt=0.01):
        self.start, self.goal, self.control_dt = start, goal, control_dt

    def start_goal(self, env):
        return self.start, self.goal

    def boxes(self, env):
        raise AssertionError("the mapping planner read the true world")


class _Env:
    def __init__(self, batch):
        self.batch, self.num_envs, self.new_frame = batch, 1, np.array([True])


def _yaw_quaternion(yaw: float) -> np.ndarray:
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def _state(position, yaw, goal) -> np.ndarray:
    """The state of a level vehicle at ``position`` with heading ``yaw``: the goal offset in
    its body frame (rotated by -yaw), written by hand rather than by the planner's maths."""
    state = np.zeros(STATE_DIM, np.float32)
    dx, dy, dz = np.asarray(goal) - np.asarray(position)
    c, s = np.cos(yaw), np.sin(yaw)
    state[STATE.goal_offset] = [c * dx + s * dy, -s * dx + c * dy, dz]
    state[STATE.quaternion] = _yaw_quaternion(yaw)
    state[DESIRED_SPEED] = 2.0
    return state


def _pixel_point(row: int, column: int, r: float, position, yaw) -> np.ndarray:
    """World point of pixel (row, column) at range r seen from a level pose: spherical
    coordinates of the pixel's centre, turned by yaw."""
    grid = DEFAULT_GRID
    phi = grid.phi_min + (row + 0.5) * grid.dphi
    theta = grid.theta_min + (column + 0.5) * grid.dtheta + yaw
    horizontal = r * np.sin(phi)
    return np.asarray(position) + [
        horizontal * np.cos(theta),
        horizontal * np.sin(theta),
        r * np.cos(phi),
    ]


def _cells(points: np.ndarray, origin: np.ndarray, cell: float) -> set[tuple[int, int]]:
    """(row, column) of the grid cells whose centres are nearest to points (K, >= 2)."""
    return {
        (int(round((p[1] - origin[1]) / cell)), int(round((p[0] - origin[0]) / cell)))
        for p in points
    }


def _occupied_cells(planner: MappingPlanner) -> set[tuple[int, int]]:
    _, occupied = planner.occupancy(0)
    return {(int(i), int(j)) for i, j in zip(*np.nonzero(occupied), strict=True)}


# (row, column, range m): returns near the horizon, one looking up (a prism's upper part,
# still its footprint) and, in the lowest row, the ground 9 m ahead (z = 0.33 m).
_RETURNS = [(10, 30, 4.0), (11, 12, 6.5), (9, 47, 3.0), (2, 25, 2.5), (12, 40, 9.0)]


def _image() -> np.ndarray:
    image = np.full(DEFAULT_GRID.shape, DEFAULT_GRID.r_max, np.float32)
    for row, column, r in _RETURNS:
        image[row, column] = r
    return image


def _fly_to_a_late_frame(aoi: float, steps: int = 10):
    """A planner fed ``steps`` + 1 observations of a vehicle moving 0.1 m and turning 0.05 rad
    per 0.01 s step, an empty first frame and at the last step a frame of ``_image()``
    measured ``aoi`` s earlier. Returns the planner and the poses (position, yaw) per step."""
    start, goal = np.array([0.0, 0.0, 1.5]), np.array([20.0, 0.0, 1.5])
    env = _Env(_Batch(start, goal))
    planner = MappingPlanner(fuse_interval_s=0.0)  # frames 0.04 s apart are fused
    poses = [(np.array([0.1 * k, 0.02 * k, 1.5]), 0.05 * k) for k in range(steps + 1)]
    empty = np.full(DEFAULT_GRID.shape, DEFAULT_GRID.r_max, np.float32)
    for k, (position, yaw) in enumerate(poses):
        env.new_frame = np.array([k in (0, steps)])
        obs = {
            "image": (_image() if k == steps else empty)[None, None],
            "state": _state(position, yaw, goal)[None],
            "aoi": np.array([[aoi if k == steps else 0.01 * k]], np.float32),
        }
        planner.act(obs, env)
    return planner, poses


def test_a_late_frame_is_placed_with_the_pose_at_its_measurement_time():
    planner, poses = _fly_to_a_late_frame(aoi=0.06)
    origin, _ = planner.occupancy(0)
    at_measurement, now = poses[4], poses[10]  # 0.06 s before step 10 is step 4
    points = [_pixel_point(r, c, d, *at_measurement) for r, c, d in _RETURNS]
    expected = _cells(np.array([p for p in points if p[2] > planner.ground_cut]), origin, 0.1)
    assert len(expected) == 4  # the ground return is left out
    assert _occupied_cells(planner) == expected
    # The current pose (0.6 m and 0.3 rad on) would have put them elsewhere.
    current = _cells(
        np.array([_pixel_point(r, c, d, *now) for r, c, d in _RETURNS[:4]]), origin, 0.1
    )
    assert not current & expected


def test_a_frame_between_two_poses_uses_their_interpolation():
    times = np.array([0.0, 0.01, 0.02])
    positions = np.array([[0.0, 0.0, 1.5], [0.1, 0.0, 1.5], [0.3, 0.2, 1.5]])
    quaternions = np.array([_yaw_quaternion(y) for y in (0.0, 0.2, 0.6)])
    position, q = interpolate_pose(times, positions, quaternions, 0.015)
    np.testing.assert_allclose(position, [0.2, 0.1, 1.5])
    # Normalised lerp of two yaw rotations is a yaw rotation between them (0.4 at the middle:
    # the two quaternions are symmetric about it).
    np.testing.assert_allclose(q, _yaw_quaternion(0.4), atol=1e-12)
    # Outside the history the pose is held; a quaternion of the far hemisphere is flipped.
    np.testing.assert_allclose(
        interpolate_pose(times, positions, quaternions, -1.0)[0], positions[0]
    )
    flipped = quaternions * np.array([[1], [-1], [1]])
    np.testing.assert_allclose(
        interpolate_pose(times, positions, flipped, 0.005)[1], _yaw_quaternion(0.1), atol=1e-12
    )


def test_rays_clear_the_cells_they_cross():
    planner, poses = _fly_to_a_late_frame(aoi=0.0)
    assert len(_occupied_cells(planner)) == 4
    # Frames with no returns from the same pose: the near-horizontal rays of the returns'
    # columns cross their cells (the prisms are vertical: the upward return's too), and a cell
    # hit once is clear after at most three misses (log-odds 0.85 - 3 x 0.4 < 0).
    goal = np.array([20.0, 0.0, 1.5])
    env = _Env(_Batch(np.array([0.0, 0.0, 1.5]), goal))
    empty = np.full(DEFAULT_GRID.shape, DEFAULT_GRID.r_max, np.float32)
    obs = {
        "image": empty[None, None],
        "state": _state(*poses[-1], goal)[None],
        "aoi": np.zeros((1, 1), np.float32),
    }
    left = []
    for _ in range(3):
        planner.act(obs, env)
        left.append(len(_occupied_cells(planner)))
    assert left[0] > 0 and left[-1] == 0


@pytest.mark.parametrize(("interval", "fused"), [(0.0, 4), (0.02, 3), (0.05, 2)])
def test_frames_within_the_fusion_interval_are_not_fused(interval, fused):
    # A hovering vehicle sees the same return in a new frame every 0.01 s step, t = 0 .. 0.03
    # s; each fused frame adds the hit's log-odds to its cell. Fused: the episode's first image
    # (t = 0, not on the sensor's clock), the first sensor frame (0.01 s) and those measured
    # at least the interval after the last fused one: all four; 0, 0.01, 0.03; 0, 0.01.
    start, goal = np.array([0.0, 0.0, 1.5]), np.array([20.0, 0.0, 1.5])
    env = _Env(_Batch(start, goal))
    planner = MappingPlanner(fuse_interval_s=interval)
    image = np.full(DEFAULT_GRID.shape, DEFAULT_GRID.r_max, np.float32)
    image[10, 30] = 4.0
    obs = {
        "image": image[None, None],
        "state": _state(start, 0.0, goal)[None],
        "aoi": np.zeros((1, 1), np.float32),
    }
    for _ in range(4):
        planner.act(obs, env)
    origin, _ = planner.occupancy(0)
    (cell,) = _cells(np.array([_pixel_point(10, 30, 4.0, start, 0.0)]), origin, 0.1)
    assert planner._maps[0].log_odds[cell] == pytest.approx(fused * planner.hit)


def test_map_clearance_is_the_distance_to_the_nearest_occupied_centre():
    rng = np.random.default_rng(2)
    occupied = rng.random((30, 40)) < 0.02
    ii, jj = np.nonzero(occupied)
    gi, gj = np.mgrid[:30, :40]
    brute = np.min(np.hypot(gi[..., None] - ii, gj[..., None] - jj), axis=-1) * 0.1
    np.testing.assert_allclose(map_clearance(occupied, 0.1), brute, atol=1e-12)
    assert np.isinf(map_clearance(np.zeros((3, 4), bool), 0.1)).all()


def test_the_path_on_a_map_keeps_its_clearance_and_reaches_the_goal():
    planner = MappingPlanner()
    start, goal = np.array([0.0, 0.0, 1.5]), np.array([10.0, 0.0, 1.5])
    origin, (height, width) = planner.grid_frame(start, goal)
    occupied = np.zeros((height, width), bool)

    def centre(x: float, y: float) -> tuple[int, int]:
        return round((y - origin[1]) / planner.cell), round((x - origin[0]) / planner.cell)

    # A wall across the band at x = 5 m with a 2 m gap at y in (1, 3), and a post on the
    # straight line at x = 2.5 m.
    for y in np.arange(origin[1], origin[1] + 2 * planner.half_width + 1e-9, planner.cell):
        if not 1.0 < y < 3.0:
            occupied[centre(5.0, y)] = True
    occupied[centre(2.5, 0.0)] = True
    plan = planner.cost_to_go(map_clearance(occupied, planner.cell), origin, goal)
    cell, path = planner._cell_of(origin, start[:2], height, width), []
    for _ in range(height * width):
        path.append(origin + planner.cell * np.array([cell % width, cell // width]))
        cell = plan.next_cell[cell]
        if cell < 0:
            break
    path = np.array(path)
    assert np.linalg.norm(path[-1] - goal[:2]) <= planner.cell
    walls = origin + planner.cell * np.column_stack(np.nonzero(occupied)[::-1])
    gaps = np.min(np.linalg.norm(path[:, None] - walls[None], axis=-1), axis=1)
    assert gaps.min() >= planner.vehicle_radius + planner.margin
    assert path[:, 1].max() > 1.3  # through the gap


def _wrapped(env: ForestNavVectorEnv):
    """``env`` as the planner should see it: its batch without boxes."""

    class Batch:
        def __getattr__(self, name):
            if name == "boxes":
                raise AssertionError("the mapping planner read the true world")
            return getattr(env.batch, name)

    class Env:
        batch = Batch()
        num_envs = env.num_envs

        @property
        def new_frame(self):
            return env.new_frame

        @property
        def episode_id(self):
            return env.episode_id

        @property
        def step_dt(self):
            return env.step_dt

    return Env()


def test_it_flies_short_episodes_without_the_true_world_and_forgets_each_map():
    env = ForestNavVectorEnv(4, seed=8, v_des=2.0, density=0.15, path_length=5.0, lidar="grid")
    obs, _ = env.reset(seed=8)
    planner, seen = MappingPlanner(), _wrapped(env)
    maps, ended = [], np.zeros(4, int)
    for _ in range(700):
        actions = planner.act(obs, seen)
        assert actions.shape == (4, 3) and actions.dtype == np.float32
        assert np.all(np.abs(actions) <= 1.0)
        maps.append(planner._maps[0])
        obs, _, terminated, truncated, _ = env.step(actions)
        ended += terminated | truncated
    env.close()
    assert ended.min() >= 1 and ended[0] >= 2
    # Env 0's map was replaced once per new episode, never otherwise.
    replaced = sum(a is not b for a, b in zip(maps, maps[1:], strict=False))
    assert replaced in (ended[0], ended[0] - 1)


def test_episodes_that_share_their_start_and_goal_each_get_a_new_map():
    # lateral = 0: every episode flies from (0, 0) to (path_length, 0).
    env = ForestNavVectorEnv(1, seed=3, v_des=2.0, density=0.2, path_length=4.0, lateral=0.0)
    obs, _ = env.reset(seed=3)
    planner, episodes, maps = MappingPlanner(), [], []
    for _ in range(600):
        actions = planner.act(obs, _wrapped(env))
        episodes.append(int(env.episode_id[0]))
        maps.append(planner._maps[0])
        obs, *_ = env.step(actions)
    env.close()
    assert len(set(episodes)) >= 2
    for k in range(1, len(maps)):
        assert (maps[k] is maps[k - 1]) == (episodes[k] == episodes[k - 1]), k


@pytest.mark.parametrize("timing", ["async", "ideal"])
def test_it_fuses_every_10_hz_frame_and_one_100_hz_frame_in_ten(timing):
    # Frames of a 10 Hz sensor come 0.1 s apart whatever their latency: all are fused. Of
    # 100 Hz frames over 1.5 s, each env fuses its first image (t = 0), the first sensor frame
    # (0.01 s) and those 0.1 s apart after it (0.11 .. 1.41 s): 16.
    hz = 10.0 if timing == "async" else 100.0
    env = ForestNavVectorEnv(2, seed=5, timing=timing, perception_hz=hz, v_des=2.0)
    obs, _ = env.reset(seed=5)
    planner, seen = MappingPlanner(), _wrapped(env)
    fused, fuse = [], planner._fuse
    planner._fuse = lambda *args: (fused.append(args[-1]), fuse(*args))
    new_frames = 0
    for _ in range(150):
        new_frames += int(np.sum(env.new_frame))
        obs, _, terminated, truncated, _ = env.step(planner.act(obs, seen))
        assert not np.any(terminated | truncated)  # one episode each: the counts below hold
    env.close()
    assert len(fused) == (new_frames if timing == "async" else 2 * 16)


def test_its_clock_runs_at_the_envs_step_in_sync_timing():
    # A sync step lasts one perception period (0.1 s at 10 Hz), ten control periods: the
    # planner's clock (and with it the pose it places a frame with) must advance as much.
    env = ForestNavVectorEnv(1, seed=4, timing="sync", perception_hz=10.0, v_des=2.0)
    obs, _ = env.reset(seed=4)
    planner = MappingPlanner()
    for _ in range(5):
        obs, *_ = env.step(planner.act(obs, _wrapped(env)))
    env.close()
    assert env.step_dt == pytest.approx(0.1)
    assert planner._maps[0].t == pytest.approx(0.5)


def test_it_is_the_scripted_pilot_named_mapping():
    assert SCRIPTED["mapping"][0] is MappingPlanner
    assert isinstance(make_pilot("mapping"), MappingPlanner)


@pytest.mark.slow
def test_the_mapping_planner_flies_easy_forests():
    result = evaluate(MappingPlanner(), trials=16, seed=9, num_envs=16, density=0.1, speed=1.5)
    assert result["success_rate"] >= 14 / 16
    assert result["mean_speed"] > 1.2
