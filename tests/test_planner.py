"""The privileged forest planner: clearance against brute force, paths around prisms, the
heading-frame command, and flights through real ForestNav worlds."""

from __future__ import annotations

import numpy as np
import pytest

from asyncnav.envs.nav import ForestNavVectorEnv
from asyncnav.evaluation.evaluate import evaluate
from asyncnav.pilots.planner import ForestPlanner, box_clearance, grid_clearance, visible_boxes
from asyncnav.spec import DESIRED_SPEED, STATE, STATE_DIM


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(((p - a) @ ab) / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def _reference_clearance(box: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Signed distance to one footprint from its four corners: distance to the nearest edge,
    negative where the point is inside (every edge's cross product has the same sign)."""
    cx, cy, _, sx, sy, _, yaw = box
    c, s = np.cos(yaw), np.sin(yaw)
    local = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * 0.5 * np.array([sx, sy])
    corners = local @ np.array([[c, s], [-s, c]]) + np.array([cx, cy])
    edges = [(corners[k], corners[(k + 1) % 4]) for k in range(4)]
    distance = np.min([_segment_distance(points, a, b) for a, b in edges], axis=0)
    cross = np.stack(
        [
            (b[0] - a[0]) * (points[:, 1] - a[1]) - (b[1] - a[1]) * (points[:, 0] - a[0])
            for a, b in edges
        ]
    )
    inside = (cross > 0).all(axis=0) | (cross < 0).all(axis=0)
    return np.where(inside, -distance, distance)


def test_clearance_equals_a_corner_and_edge_brute_force():
    rng = np.random.default_rng(3)
    boxes = np.column_stack(
        [
            rng.uniform(0, 8, 6),
            rng.uniform(-3, 3, 6),
            np.full(6, 2.0),
            rng.uniform(0.3, 1.5, 6),
            rng.uniform(0.3, 1.5, 6),
            np.full(6, 4.0),
            rng.uniform(-np.pi, np.pi, 6),
        ]
    )
    points = np.column_stack([rng.uniform(-1, 9, 4000), rng.uniform(-4, 4, 4000)])
    reference = np.min([_reference_clearance(b, points) for b in boxes], axis=0)
    np.testing.assert_allclose(box_clearance(boxes, points), reference, atol=1e-9)
    assert (reference < 0).any() and (reference > 0).any()
    assert np.isinf(box_clearance(np.zeros((0, 7)), points)).all()


def test_grid_clearance_is_exact_below_its_reach():
    rng = np.random.default_rng(4)
    boxes = np.column_stack(
        [
            rng.uniform(0, 10, 8),
            rng.uniform(-3, 3, 8),
            np.full(8, 2.0),
            rng.uniform(0.3, 0.8, 8),
            rng.uniform(0.3, 0.8, 8),
            np.full(8, 4.0),
            rng.uniform(-np.pi, np.pi, 8),
        ]
    )
    origin, cell, shape, reach = np.array([-1.0, -4.0]), 0.1, (81, 121), 1.2
    jj, ii = np.meshgrid(np.arange(shape[1]), np.arange(shape[0]))
    centres = origin + cell * np.stack([jj.ravel(), ii.ravel()], axis=1)
    exact = box_clearance(boxes, centres).reshape(shape)
    windowed = grid_clearance(boxes, origin, cell, shape, reach)
    below = exact < reach
    np.testing.assert_allclose(windowed[below], exact[below], atol=1e-12)
    assert (windowed[~below] >= reach).all() and below.mean() > 0.2 and (~below).any()


def _box(x, y, side=0.5):
    return [x, y, 2.0, side, side, 4.0, 0.0]


def test_visible_boxes_are_those_in_range_ahead_or_near():
    boxes = np.array(
        [
            _box(5.0, 0.0),  # ahead, in range
            _box(0.0, 6.0),  # beside (on the half-plane's edge), in range
            _box(-5.0, 0.0),  # behind
            _box(-1.0, 0.5),  # behind but within the memory radius
            _box(12.0, 0.0),  # ahead, out of range
        ]
    )
    kept = visible_boxes(boxes, np.array([0.0, 0.0, 1.5]), 0.0, 10.0, nearby=2.0)
    np.testing.assert_array_equal(kept[:, 0], [5.0, 0.0, -1.0])
    # Turned round (yaw pi), the vehicle sees the box behind and loses the one ahead.
    turned = visible_boxes(boxes, np.array([0.0, 0.0, 1.5]), np.pi, 10.0)
    np.testing.assert_array_equal(turned[:, 0], [0.0, -5.0, -1.0])


def test_a_sensing_planner_replans_on_schedule_and_knows_only_what_is_in_view():
    env = ForestNavVectorEnv(2, seed=5, v_des=2.5)
    obs, _ = env.reset(seed=5)
    planner = ForestPlanner(sensor_range=4.0, replan_s=0.05)
    planner.act(obs, env)
    first = planner._views[0][1]
    # A plan knows fewer prisms than the forest has: its grid is clear far ahead.
    full = ForestPlanner().plan(env.batch.boxes(0), *map(np.asarray, env.batch.start_goal(0)))
    assert (first.clearance < 0).sum() < (full.clearance < 0).sum()
    plans = [first]
    for _ in range(10):
        obs, *_ = env.step(planner.act(obs, env))
        plans.append(planner._views[0][1])
    # 0.05 s = 5 control steps at 100 Hz: a new plan at the 5th and the 10th call after.
    renewed = [k for k in range(1, 11) if plans[k] is not plans[k - 1]]
    assert renewed == [5, 10]
    env.close()


def _follow(planner: ForestPlanner, plan, start: np.ndarray) -> np.ndarray:
    """The cell centres (K, 2) of the planned path from start to the goal's cell."""
    height, width = plan.clearance.shape
    cell = planner._cell_of(plan.origin, start[:2], height, width)
    path = []
    for _ in range(height * width):
        path.append(plan.origin + planner.cell * np.array([cell % width, cell // width]))
        cell = plan.next_cell[cell]
        if cell < 0:
            break
    return np.array(path)


def test_the_path_goes_around_a_prism_on_the_line_with_the_wanted_clearance():
    planner = ForestPlanner()
    start, goal = np.array([0.0, 0.0, 1.5]), np.array([10.0, 0.0, 1.5])
    boxes = np.array([[5.0, 0.0, 2.0, 1.0, 1.0, 4.0, 0.3]])
    plan = planner.plan(boxes, start, goal)
    path = _follow(planner, plan, start)
    assert np.linalg.norm(path[-1] - goal[:2]) <= planner.cell
    # Never closer than vehicle radius + margin to the prism (a cell's half-diagonal of slack
    # for the raster), and it really detours: some point is well off the straight line.
    assert box_clearance(boxes, path).min() >= planner.vehicle_radius + planner.margin - 0.08
    assert np.abs(path[:, 1]).max() > 0.8
    # Path length: longer than the straight 10 m, shorter than going round a 5 m wide detour.
    length = np.linalg.norm(np.diff(path, axis=0), axis=1).sum()
    assert 10.0 < length < 12.0


def test_open_space_commands_the_goal_direction_at_the_desired_speed_in_the_heading_frame():
    planner = ForestPlanner()
    start, goal = np.array([0.0, 0.0, 1.5]), np.array([10.0, 0.0, 1.5])
    plan = planner.plan(np.zeros((0, 7)), start, goal)
    state = np.zeros(STATE_DIM)
    state[DESIRED_SPEED] = 2.0
    for yaw in (0.0, np.pi / 2, -2.0):
        state[STATE.quaternion] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
        command = planner._act_one(plan, np.array([2.0, 0.0, 1.2]), state)
        # World +x at speed 2, rotated into the heading frame (x forward, y left).
        expected = 2.0 * np.array([np.cos(-yaw), np.sin(-yaw)])
        np.testing.assert_allclose(command[:2], expected, atol=1e-9)
        assert command[2] == pytest.approx(planner.height_gain * 0.3)


def test_act_gives_one_bounded_action_per_env_and_replans_each_episode():
    env = ForestNavVectorEnv(4, seed=5, v_des=2.5)
    obs, _ = env.reset(seed=5)
    planner = ForestPlanner()
    actions = planner.act(obs, env)
    assert actions.shape == (4, 3) and actions.dtype == np.float32
    assert np.all(np.abs(actions) <= 1.0)
    first = {n: planner._plans[n][0] for n in range(4)}
    env.reset(seed=6)
    planner.act(obs, env)
    assert all(planner._plans[n][0] != first[n] for n in range(4))
    env.close()


def test_the_planner_flies_through_forests():
    result = evaluate(ForestPlanner(), trials=16, seed=9, num_envs=16)
    # The planner fails about 2 % of these worlds (BENCHMARKS.md); 16 worlds leave room for two
    # failures (at 2 % a third comes with probability under 1 %).
    assert result["success_rate"] >= 14 / 16
    assert result["mean_speed"] > 2.0


class _Sideways:
    """A scripted pilot that flies forward and to the left, whatever it sees."""

    def reset(self):
        pass

    def act(self, obs, env):
        return np.tile(np.float32([0.3, 0.6, 0.0]), (env.num_envs, 1))


def test_no_pilot_can_fly_round_the_forest():
    # A pilot that veers off the start-goal axis ends at the flight area's edge (a limit
    # violation), not round the prisms; the planner flies the same empty worlds to the goal.
    empty = dict(trials=4, num_envs=4, seed=1, density=0.0, lateral=0.0)
    sideways = evaluate(_Sideways(), **empty)
    assert sideways["limit_rate"] == 1.0
    straight = evaluate(ForestPlanner(), **empty)
    assert straight["success_rate"] == 1.0
